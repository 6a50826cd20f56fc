# The cluster simulator: SimGrid actors around the render kernel. SimGrid is linked here and
# nowhere below kernel/ (kernel/CMakeLists.txt checks that).
file(GLOB SORTLAST_SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(sortlast_sim STATIC ${SORTLAST_SIM_SOURCES})
target_compile_options(sortlast_sim PRIVATE ${SORTLAST_ARCH_FLAGS})
set_target_properties(sortlast_sim PROPERTIES POSITION_INDEPENDENT_CODE ON)
# SimGrid's public headers include Boost ones, hence Boost::headers as a public dependency.
target_link_libraries(sortlast_sim
  PUBLIC sortlast_kernel PkgConfig::SimGrid Boost::headers
  PRIVATE sortlast_warnings)

# The command line: the kernel's commands (kernel/cli) and the simulator's (sim/cli).
file(GLOB SORTLAST_CLI_SOURCES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/kernel/cli/*.cpp
  ${CMAKE_CURRENT_SOURCE_DIR}/cli/*.cpp)
add_executable(sortlast ${SORTLAST_CLI_SOURCES})
target_link_libraries(sortlast PRIVATE sortlast_sim sortlast_warnings CLI11::CLI11)
set_target_properties(sortlast PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})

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
  target_link_libraries(sortlast_sim_tests PRIVATE sortlast_sim sortlast_warnings
    Catch2::Catch2WithMain)
  target_compile_definitions(sortlast_sim_tests PRIVATE
    SORTLAST_SOURCE_DIR="${PROJECT_SOURCE_DIR}" SORTLAST_BINARY_DIR="${PROJECT_BINARY_DIR}")
  catch_discover_tests(sortlast_sim_tests TEST_PREFIX "sim:" PROPERTIES TIMEOUT 300 LABELS sim)
  # The run tests start the real executable.
  add_dependencies(sortlast_sim_tests sortlast)
endif()

add_subdirectory(python)
