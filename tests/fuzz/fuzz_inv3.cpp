// libFuzzer harness: the bytes are a .inv3 file, opened as a dataset (format=inv3).
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  sortlast::fuzz::initialise();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  sortlast::fuzz::open_input("input.inv3", data, size, {"format=inv3"});
  return 0;
}
