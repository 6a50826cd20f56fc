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

# Optimisation level of code no measured speed depends on, after the build type's flags (README,
# "Developer notes"): the test executables' own sources (SORTLAST_TEST_OPT) and the simulator
# library and command line (SORTLAST_HOST_OPT; the kernel keeps the build type's level). Empty:
# the build type's level. bootstrap.sh lowers them where it only checks correctness, which about
# halves the compile time of that code: tests at -O1 in the main build, and tests, simulator and
# command line at -O0 in the instrumented builds (the kernel, whose loops every render runs,
# stays at their -O1).
set(SORTLAST_TEST_OPT "" CACHE STRING "Optimisation flag for the tests' sources (e.g. -O1)")
set(SORTLAST_HOST_OPT "" CACHE STRING
  "Optimisation flag for the simulator library and the command line (e.g. -O0)")
# Unity batches (SORTLAST_UNITY) for the simulator library, the command line and the test
# executables: their sources include the same heavy headers (SimGrid, CLI11, Catch2, pugixml), whose
# inline code every source would compile again; five CLI sources take 21 s of CPU in one batch
# against 71 s one by one. The kernel's libraries stay one object per source, so that no inlining
# or floating-point contraction of their loops depends on which files share a batch. The TSan
# build (bootstrap.sh) turns it off: there every kernel and kernel-test source compiles alone, so
# a missing include fails somewhere.
option(SORTLAST_UNITY "Compile the simulator, command line and tests in unity batches" ON)
function(sortlast_unity target batch_size)
  if(SORTLAST_UNITY)
    set_target_properties(${target} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE ${batch_size})
  endif()
endfunction()
foreach(_opt_var SORTLAST_TEST_OPT SORTLAST_HOST_OPT)
  if(NOT "${${_opt_var}}" MATCHES "^(-O[0-3gs]?)?$")
    message(FATAL_ERROR "${_opt_var}=${${_opt_var}}: expected one optimisation flag such as -O0, "
      "-O1 or -O2, or empty")
  endif()
endforeach()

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
