# libFuzzer harnesses (tests/fuzz/README.md), built with -DSORTLAST_FUZZ=ON and clang.
add_library(sortlast_fuzz_util STATIC fuzz_util.cpp)
target_include_directories(sortlast_fuzz_util PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(sortlast_fuzz_util PUBLIC sortlast_kernel PRIVATE sortlast_warnings)

# Seconds of fuzzing per harness in the CTest run (bootstrap.sh test); the seeds are run first.
set(SORTLAST_FUZZ_SECONDS 10 CACHE STRING "Seconds each fuzzer runs under CTest")
# Inputs are a few KiB: an allocation above -malloc_limit_mb means a reader believed a header's
# sizes before checking the file (fuzz_util.h). -timeout: a hang is a finding too.
set(SORTLAST_FUZZ_OPTIONS -rss_limit_mb=2048 -malloc_limit_mb=512 -timeout=30)

set(SORTLAST_FUZZERS dat gzip inv3 nifti nrrd raw experiment)
# All harnesses and nothing else (`cmake --build DIR --target sortlast_fuzzers`, for a campaign
# in a build dir of its own with -DSORTLAST_TESTS=OFF).
add_custom_target(sortlast_fuzzers)
foreach(name IN LISTS SORTLAST_FUZZERS)
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  sortlast_sanitizer_defaults(fuzz_${name})
  add_dependencies(sortlast_fuzzers fuzz_${name})
  target_link_libraries(fuzz_${name} PRIVATE sortlast_fuzz_util sortlast_warnings)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  set_target_properties(fuzz_${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
  # New inputs go to a corpus in the build dir: the committed seeds stay as they are.
  set(corpus ${CMAKE_CURRENT_BINARY_DIR}/corpus/${name})
  file(MAKE_DIRECTORY ${corpus} ${CMAKE_CURRENT_BINARY_DIR}/artifacts)
  add_test(NAME fuzz:${name}
    COMMAND fuzz_${name} ${SORTLAST_FUZZ_OPTIONS} -max_total_time=${SORTLAST_FUZZ_SECONDS}
            -print_final_stats=1 -artifact_prefix=${CMAKE_CURRENT_BINARY_DIR}/artifacts/${name}-
            ${corpus} ${CMAKE_CURRENT_SOURCE_DIR}/seeds/${name})
  set_tests_properties(fuzz:${name} PROPERTIES LABELS fuzz TIMEOUT 300)
endforeach()
target_link_libraries(fuzz_experiment PRIVATE sortlast_sim)
target_compile_definitions(fuzz_experiment PRIVATE SORTLAST_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
