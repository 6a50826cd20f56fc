// Default options of the sanitizer runtimes, compiled into every executable of an instrumented
// build (cmake/sanitizers.cmake), so that `ctest --test-dir build-asan` behaves as
// `bash bootstrap.sh test` does without any environment. (Ranks under mpirun run without leak
// detection: tests/mpi/test_mpi.cpp says why.) The runtimes call these functions at
// start-up; ASAN_OPTIONS, UBSAN_OPTIONS, LSAN_OPTIONS and TSAN_OPTIONS still override them.

extern "C" {

// A report is a failure: UBSan already aborts (-fno-sanitize-recover), ASan and TSan stop at the
// first report. No detect_stack_use_after_return: SimGrid switches actor stacks by hand, which
// ASan's fake stacks take for returns (false reports in every simulation).
const char* __asan_default_options() {
  return "detect_leaks=1:strict_string_checks=1:check_initialization_order=1";
}

const char* __ubsan_default_options() { return "print_stacktrace=1:halt_on_error=1"; }

const char* __tsan_default_options() { return "halt_on_error=1:second_deadlock_stack=1"; }

}  // extern "C"
