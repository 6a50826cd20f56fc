# Instrumented builds (README, "Developer notes"; bootstrap.sh test builds both), each in a build
# dir of its own, with clang:
#   -DSORTLAST_SANITIZE=address,undefined   ASan + UBSan over every target; UB aborts the test
#   -DSORTLAST_SANITIZE=thread              TSan (bootstrap.sh runs the threaded kernel tests)
#   -DSORTLAST_FUZZ=ON                      libFuzzer harnesses in tests/fuzz; implies
#                                           address,undefined and adds coverage to every target,
#                                           so one build dir holds the sanitized test suite and
#                                           the fuzzers (bootstrap.sh test does that)
# Flags go to every target (add_compile_options), so the kernel, the simulator, the executable
# and the tests are instrumented alike; SimGrid and the other system libraries are not.
set(SORTLAST_SANITIZE "" CACHE STRING
  "Sanitizers for every target: address,undefined or thread (empty: none)")
option(SORTLAST_FUZZ "Build the libFuzzer harnesses in tests/fuzz (needs clang)" OFF)

if(SORTLAST_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "SORTLAST_FUZZ=ON needs clang (libFuzzer): "
      "-DCMAKE_CXX_COMPILER=clang++-14 in a build dir of its own")
  endif()
  if(SORTLAST_SANITIZE STREQUAL "")
    set(SORTLAST_SANITIZE address,undefined)
  elseif(NOT SORTLAST_SANITIZE MATCHES "^(address,undefined|undefined,address)$")
    message(FATAL_ERROR "SORTLAST_FUZZ=ON runs under address,undefined, not "
      "SORTLAST_SANITIZE=${SORTLAST_SANITIZE}")
  endif()
endif()

if(SORTLAST_SANITIZE)
  if(NOT SORTLAST_SANITIZE MATCHES "^(address,undefined|undefined,address|address|undefined|thread)$")
    message(FATAL_ERROR "SORTLAST_SANITIZE=${SORTLAST_SANITIZE}: expected address,undefined or "
      "thread")
  endif()
  # Frame pointers keep the reports' stacks complete at -O1.
  add_compile_options(-fsanitize=${SORTLAST_SANITIZE} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${SORTLAST_SANITIZE})
  if(SORTLAST_SANITIZE MATCHES "undefined")
    # UBSan only prints by default; aborting makes undefined behaviour fail the test.
    add_compile_options(-fno-sanitize-recover=undefined)
  endif()
endif()

if(SORTLAST_FUZZ)
  # Coverage instrumentation (fuzzer-no-link) for the libraries; the harnesses add
  # -fsanitize=fuzzer, which links libFuzzer's main (tests/fuzz/CMakeLists.txt). Executables
  # without libFuzzer (the tests) get the coverage hooks' no-op defaults from the ASan runtime.
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

# The runtimes' default options (tests/sanitizers/sanitizer_defaults.cpp) for an executable of an
# instrumented build; nothing in other builds.
function(sortlast_sanitizer_defaults target)
  if(SORTLAST_SANITIZE)
    target_sources(${target} PRIVATE ${PROJECT_SOURCE_DIR}/tests/sanitizers/sanitizer_defaults.cpp)
  endif()
endfunction()
