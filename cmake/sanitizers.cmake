# Instrumented builds (README, "Developer notes"), each in a build dir of its own:
#   -DSORTLAST_SANITIZE=address,undefined   ASan + UBSan over every target; UB aborts the test
#   -DSORTLAST_SANITIZE=thread              TSan (bootstrap.sh runs only the threaded tests)
#   -DSORTLAST_FUZZ=ON                      libFuzzer harnesses in tests/fuzz (clang only)
# Flags go to every target (add_compile_options), so the kernel, the simulator, the executable
# and the tests are instrumented alike; SimGrid and the other system libraries are not.
set(SORTLAST_SANITIZE "" CACHE STRING
  "Sanitizers for every target: address,undefined or thread (empty: none)")
option(SORTLAST_FUZZ "Build the libFuzzer harnesses in tests/fuzz (needs clang)" OFF)

if(SORTLAST_SANITIZE AND SORTLAST_FUZZ)
  message(FATAL_ERROR "SORTLAST_FUZZ brings its own sanitizers; leave SORTLAST_SANITIZE empty")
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
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "SORTLAST_FUZZ=ON needs clang (libFuzzer): "
      "-DCMAKE_CXX_COMPILER=clang++-14 in a build dir of its own")
  endif()
  # Coverage instrumentation (fuzzer-no-link) for the libraries; the harnesses add
  # -fsanitize=fuzzer, which links libFuzzer's main (tests/fuzz/CMakeLists.txt).
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
    -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()
