cmake_minimum_required(VERSION 3.25)
# C only for FindMPI (its C component); the project is C++.
project(sortlast VERSION 0.1.0 LANGUAGES C CXX)

# C++20, warnings on and clean. Release by default: the kernel is judged by its speed.
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
option(SORTLAST_WERROR "Treat warnings as errors" ON)
option(SORTLAST_NATIVE "Optimise for the build machine (-march=native)" OFF)
option(SORTLAST_TESTS "Build the tests" ON)
include(cmake/sanitizers.cmake)

add_library(sortlast_warnings INTERFACE)
# -Wno-restrict: GCC 12 reports false positives inside std::string at -O3 (GCC bug 105329).
target_compile_options(sortlast_warnings INTERFACE -Wall -Wextra -Wpedantic -Wshadow
  -Wnon-virtual-dtor -Wconversion -Wno-sign-conversion $<$<CXX_COMPILER_ID:GNU>:-Wno-restrict>
  $<$<BOOL:${SORTLAST_WERROR}>:-Werror>)
set(SORTLAST_ARCH_FLAGS "")
if(SORTLAST_NATIVE)
  set(SORTLAST_ARCH_FLAGS -march=native)
endif()

find_package(PkgConfig REQUIRED)
find_package(Threads REQUIRED)
find_package(glm CONFIG REQUIRED)
find_package(OpenEXR 3.1 CONFIG REQUIRED)
find_package(PNG REQUIRED)
find_package(ZLIB REQUIRED)
find_package(LibArchive REQUIRED)
find_package(pugixml CONFIG REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
pkg_check_modules(LZO2 REQUIRED IMPORTED_TARGET lzo2)

add_subdirectory(kernel)
# Python module (sim/python): built when an interpreter with pybind11 >= 3 is found (AUTO), or on
# demand (ON: then missing pieces are an error). Python before pybind11, and pybind11 from that
# interpreter, so that neither Debian's pybind11 2.x nor another Python on PATH wins. AUTO is
# decided at every configure, so a build dir configured before the venv existed picks it up.
set(SORTLAST_PYTHON AUTO CACHE STRING "Build the Python module _sortlast: AUTO, ON or OFF")
set_property(CACHE SORTLAST_PYTHON PROPERTY STRINGS AUTO ON OFF)
set(SORTLAST_PYTHON_MODULE OFF)
string(TOUPPER "${SORTLAST_PYTHON}" _python_choice)
if(_python_choice STREQUAL "AUTO" OR SORTLAST_PYTHON)
  set(_python_required "")
  if(NOT _python_choice STREQUAL "AUTO")
    set(_python_required REQUIRED)
  endif()
  find_package(Python 3.8 ${_python_required} COMPONENTS Interpreter Development.Module)
  if(Python_FOUND)
    execute_process(COMMAND "${Python_EXECUTABLE}" -m pybind11 --cmakedir
      OUTPUT_VARIABLE _pybind11_cmakedir OUTPUT_STRIP_TRAILING_WHITESPACE
      RESULT_VARIABLE _pybind11_status ERROR_QUIET)
    if(_pybind11_status EQUAL 0)
      set(pybind11_DIR "${_pybind11_cmakedir}" CACHE PATH "pybind11 of the chosen Python" FORCE)
      find_package(pybind11 3 CONFIG)
    endif()
  endif()
  if(pybind11_FOUND)
    set(SORTLAST_PYTHON_MODULE ON)
  elseif(_python_required)
    message(FATAL_ERROR "SORTLAST_PYTHON=${SORTLAST_PYTHON} needs pybind11 >= 3 installed for "
      "the Python found (${Python_EXECUTABLE}): pip install -r requirements.txt")
  endif()
endif()

find_package(Boost REQUIRED)
pkg_check_modules(SimGrid REQUIRED IMPORTED_TARGET simgrid>=3.32)
add_subdirectory(sim)

if(SORTLAST_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(SORTLAST_FUZZ)
  enable_testing()
  add_subdirectory(tests/fuzz)
endif()

message(STATUS "sortlast ${PROJECT_VERSION}: build type ${CMAKE_BUILD_TYPE}, "
  "Werror ${SORTLAST_WERROR}, native ${SORTLAST_NATIVE}, tests ${SORTLAST_TESTS}, "
  "Python module ${SORTLAST_PYTHON_MODULE}, MPI backend ${SORTLAST_MPI_BACKEND}")
message(STATUS "  OpenEXR ${OpenEXR_VERSION}, glm ${glm_VERSION}, pugixml ${pugixml_VERSION}, "
  "LZO ${LZO2_VERSION}, PNG ${PNG_VERSION_STRING}")
