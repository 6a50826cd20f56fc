// libFuzzer harness: the bytes are a .dat file, opened as a dataset (format=dat).
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  sortlast::fuzz::initialise();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  sortlast::fuzz::open_input("input.dat", data, size, {"format=dat"});
  return 0;
}
