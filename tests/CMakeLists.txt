find_package(Catch2 2 CONFIG REQUIRED)
include(Catch)

# One executable; catch_discover_tests gives one CTest entry (one process) per test case.
file(GLOB SORTLAST_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cpp/*.cpp)
add_executable(sortlast_tests ${SORTLAST_TEST_SOURCES})
sortlast_sanitizer_defaults(sortlast_tests)
target_link_libraries(sortlast_tests PRIVATE sortlast_kernel sortlast_warnings Catch2::Catch2WithMain
  OpenEXR::OpenEXR)
target_compile_definitions(sortlast_tests PRIVATE
  SORTLAST_SOURCE_DIR="${PROJECT_SOURCE_DIR}" SORTLAST_BINARY_DIR="${PROJECT_BINARY_DIR}")
catch_discover_tests(sortlast_tests PROPERTIES TIMEOUT 600)
# The CLI tests ([cli]) run the real executable. The TSan build runs the other tests only
# (bootstrap.sh tsan): building the simulator and the command line there would double its time.
if(NOT SORTLAST_SANITIZE STREQUAL "thread")
  add_dependencies(sortlast_tests sortlast)
endif()
