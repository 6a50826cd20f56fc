# The cluster simulator: SimGrid actors around the render kernel. SimGrid is linked here and
# nowhere below kernel/ (kernel/CMakeLists.txt checks that). The transports of the kernel's
# Communicator live in transport/ (SimGrid always, MPI when built), the MPI backend in mpi/.
file(GLOB SORTLAST_SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(sortlast_sim STATIC ${SORTLAST_SIM_SOURCES} transport/simgrid_communicator.cpp
  transport/flow_queues.cpp)
target_compile_options(sortlast_sim PRIVATE ${SORTLAST_ARCH_FLAGS} ${SORTLAST_HOST_OPT})
set_target_properties(sortlast_sim PROPERTIES POSITION_INDEPENDENT_CODE ON)
sortlast_unity(sortlast_sim 5)
# SimGrid's public headers include Boost ones, hence Boost::headers as a public dependency.
target_link_libraries(sortlast_sim
  PUBLIC sortlast_kernel PkgConfig::SimGrid Boost::headers
  PRIVATE sortlast_warnings)

# The MPI backend (sim/mpi, `sortlast run --backend mpi`, `sortlast calibrate-network`): built
# when MPI is found (AUTO) or on demand (ON: then a missing MPI is an error). Without it,
# sim/mpi/without_mpi.cpp makes those commands refuse with a message.
set(SORTLAST_MPI AUTO CACHE STRING "Build the MPI backend: AUTO, ON or OFF")
set_property(CACHE SORTLAST_MPI PROPERTY STRINGS AUTO ON OFF)
string(TOUPPER "${SORTLAST_MPI}" _mpi_choice)
set(SORTLAST_MPI_BACKEND OFF PARENT_SCOPE)
set(SORTLAST_MPI_BACKEND OFF)
if(_mpi_choice STREQUAL "AUTO" OR SORTLAST_MPI)
  if(_mpi_choice STREQUAL "AUTO")
    find_package(MPI COMPONENTS C)
  else()
    find_package(MPI REQUIRED COMPONENTS C)
  endif()
  if(MPI_C_FOUND)
    set(SORTLAST_MPI_BACKEND ON)
    set(SORTLAST_MPI_BACKEND ON PARENT_SCOPE)
  endif()
endif()
if(SORTLAST_MPI_BACKEND)
  target_sources(sortlast_sim PRIVATE transport/mpi_communicator.cpp mpi/mpi_backend.cpp
    mpi/network_calibration.cpp)
  target_link_libraries(sortlast_sim PUBLIC MPI::MPI_C)
  # The C API only: no deprecated C++ bindings (their headers are not warning-clean).
  target_compile_definitions(sortlast_sim PUBLIC OMPI_SKIP_MPICXX=1 MPICH_SKIP_MPICXX=1)
else()
  target_sources(sortlast_sim PRIVATE mpi/without_mpi.cpp)
endif()

# The command line: main and every subcommand (sim/cli), the kernel's (render, info) included.
file(GLOB SORTLAST_CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp)
add_executable(sortlast ${SORTLAST_CLI_SOURCES})
target_compile_options(sortlast PRIVATE ${SORTLAST_HOST_OPT})
sortlast_unity(sortlast 5)
sortlast_sanitizer_defaults(sortlast)
target_link_libraries(sortlast PRIVATE sortlast_sim sortlast_warnings CLI11::CLI11)
if(SORTLAST_MPI_BACKEND)
  # Debian's libsimgrid also defines MPI_* (SimGrid's SMPI): the real MPI library must come
  # first among the executable's shared libraries so that the dynamic linker binds MPI_* to it.
  # The link options put it first on the command line; tests/sim checks the order.
  target_link_options(sortlast BEFORE PRIVATE "-Wl,--no-as-needed" ${MPI_C_LIBRARIES})
endif()
set_target_properties(sortlast PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
# `sortlast compare` runs the package's Python: the interpreter the module is built for (a
# wheel's executable finds the venv's python3 beside it first; sim/cli/compare_command.cpp).
# Only that source gets the path, so the wheel's build reuses the other objects (ccache).
if(SORTLAST_PYTHON_MODULE AND NOT SKBUILD)
  set_source_files_properties(cli/compare_command.cpp PROPERTIES
    COMPILE_DEFINITIONS "SORTLAST_CONFIGURED_PYTHON=\"${Python_EXECUTABLE}\"")
endif()
# `pip install .`: the same executable as the console command, in the environment's bin/.
if(SKBUILD)
  install(TARGETS sortlast RUNTIME DESTINATION ${SKBUILD_SCRIPTS_DIR})
endif()

if(SORTLAST_TESTS)
  # tests/ is added after sim/, so its find_package(Catch2) is not visible here yet.
  if(NOT TARGET Catch2::Catch2)
    find_package(Catch2 2 CONFIG REQUIRED)
  endif()
  include(Catch)
  # The top level enables testing only after this directory is added; CTest needs it here too.
  enable_testing()

  # One executable; catch_discover_tests gives one CTest entry (one process) per test case,
  # which SimGrid needs: one Engine per process.
  file(GLOB SORTLAST_SIM_TEST_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tests/sim/*.cpp)
  add_executable(sortlast_sim_tests ${SORTLAST_SIM_TEST_SOURCES})
  target_compile_options(sortlast_sim_tests PRIVATE ${SORTLAST_TEST_OPT})
  sortlast_unity(sortlast_sim_tests 6)
  sortlast_sanitizer_defaults(sortlast_sim_tests)
  target_link_libraries(sortlast_sim_tests PRIVATE sortlast_sim sortlast_warnings
    Catch2::Catch2WithMain)
  target_compile_definitions(sortlast_sim_tests PRIVATE
    SORTLAST_SOURCE_DIR="${PROJECT_SOURCE_DIR}" SORTLAST_BINARY_DIR="${PROJECT_BINARY_DIR}")
  catch_discover_tests(sortlast_sim_tests TEST_PREFIX "sim:" PROPERTIES TIMEOUT 300 LABELS sim)
  # The run tests start the real executable.
  add_dependencies(sortlast_sim_tests sortlast)

  if(SORTLAST_MPI_BACKEND)
    # The MPI backend's tests start the executable under mpirun (MPIEXEC_EXECUTABLE).
    add_executable(sortlast_mpi_tests ${PROJECT_SOURCE_DIR}/tests/mpi/test_mpi.cpp)
    target_compile_options(sortlast_mpi_tests PRIVATE ${SORTLAST_TEST_OPT})
    sortlast_sanitizer_defaults(sortlast_mpi_tests)
    target_link_libraries(sortlast_mpi_tests PRIVATE sortlast_sim sortlast_warnings
      Catch2::Catch2WithMain)
    target_compile_definitions(sortlast_mpi_tests PRIVATE
      SORTLAST_SOURCE_DIR="${PROJECT_SOURCE_DIR}" SORTLAST_BINARY_DIR="${PROJECT_BINARY_DIR}"
      SORTLAST_MPIEXEC="${MPIEXEC_EXECUTABLE}")
    catch_discover_tests(sortlast_mpi_tests TEST_PREFIX "mpi:" PROPERTIES TIMEOUT 180
      LABELS mpi)
    add_dependencies(sortlast_mpi_tests sortlast)
  endif()
endif()

add_subdirectory(python)
