find_package(Catch2 2 CONFIG REQUIRED)
include(Catch)

# One executable; catch_discover_tests gives one CTest entry (one process) per test case.
# tests/cpp/<stage>/ mirrors kernel/<stage>/ (tests/cpp/cli: the executable's kernel commands).
file(GLOB_RECURSE SORTLAST_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cpp/*.cpp)
add_executable(sortlast_tests ${SORTLAST_TEST_SOURCES})
target_compile_options(sortlast_tests PRIVATE ${SORTLAST_TEST_OPT})
sortlast_unity(sortlast_tests 6)
sortlast_sanitizer_defaults(sortlast_tests)
target_link_libraries(sortlast_tests PRIVATE sortlast_kernel sortlast_warnings Catch2::Catch2WithMain
  OpenEXR::OpenEXR)
target_compile_definitions(sortlast_tests PRIVATE
  SORTLAST_SOURCE_DIR="${PROJECT_SOURCE_DIR}" SORTLAST_BINARY_DIR="${PROJECT_BINARY_DIR}")
# A case that cannot run on this host says so (tests/cpp/render/test_marchers.cpp): CTest lists it
# as skipped, not passed.
catch_discover_tests(sortlast_tests PROPERTIES TIMEOUT 600
  SKIP_REGULAR_EXPRESSION "SKIPPED: this host has no AVX-512 marcher")
# The CLI tests ([cli]) run the real executable. The TSan build runs the other tests only
# (bootstrap.sh tsan): building the simulator and the command line there would double its time.
if(NOT SORTLAST_SANITIZE STREQUAL "thread")
  add_dependencies(sortlast_tests sortlast)
endif()

# The repository's layout (label layout): the kernel's allowed dependencies (kernel/layout.cmake)
# hold, and the configure-time check does fail on a forbidden include; every document a file
# names exists.
add_test(NAME layout:kernel-includes
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${PROJECT_SOURCE_DIR}
          -DWORK_DIR=${CMAKE_CURRENT_BINARY_DIR}/layout-check
          -P ${CMAKE_CURRENT_SOURCE_DIR}/layout/layout_check.cmake)
find_program(SORTLAST_PYTHON3 python3)
if(SORTLAST_PYTHON3)
  add_test(NAME layout:doc-references COMMAND ${SORTLAST_PYTHON3}
    ${CMAKE_CURRENT_SOURCE_DIR}/layout/check_doc_references.py ${PROJECT_SOURCE_DIR})
  add_test(NAME layout:doc-references-self-test COMMAND ${SORTLAST_PYTHON3}
    ${CMAKE_CURRENT_SOURCE_DIR}/layout/check_doc_references.py --self-test)
  set_tests_properties(layout:doc-references layout:doc-references-self-test
    PROPERTIES LABELS layout)
endif()
set_tests_properties(layout:kernel-includes PROPERTIES LABELS layout)

# `sortlast compare` runs the Python package (sim/python/sortlast/_compare.py), so these cases
# need the module; tests/python/test_compare.py covers the join on simulated results.
if(SORTLAST_PYTHON_MODULE)
  set(_compare_data ${CMAKE_CURRENT_SOURCE_DIR}/sim/compare)
  add_test(NAME cli:compare-joins-and-lists-one-sided-keys
    COMMAND sortlast compare ${_compare_data}/measured.csv ${_compare_data}/results
            --on nodes,compression,occlusion --out ${CMAKE_CURRENT_BINARY_DIR}/compare-out --force)
  set_tests_properties(cli:compare-joins-and-lists-one-sided-keys PROPERTIES
    PASS_REGULAR_EXPRESSION
    "4 keys on both sides: median \\|error\\| 3.5 %, max \\|error\\| 9.1 %\n\
simulated only: nodes=4, compression=none, occlusion=off\n\
measured only: nodes=8, compression=none, occlusion=off\nwrote")
  add_test(NAME cli:compare-refuses-a-bad-value-at-its-line
    COMMAND sortlast compare ${_compare_data}/measured-bad.csv ${_compare_data}/results
            --on nodes,compression,occlusion --out ${CMAKE_CURRENT_BINARY_DIR}/compare-bad)
  set_tests_properties(cli:compare-refuses-a-bad-value-at-its-line PROPERTIES
    PASS_REGULAR_EXPRESSION "measured-bad.csv:8: column 'frame_time_s': 'n/a' is not a number")
endif()
