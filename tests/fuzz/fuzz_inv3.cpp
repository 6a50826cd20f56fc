// libFuzzer harness: the bytes are a .inv3 file, opened as a dataset (format=inv3).
#include "kernel/util/error.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  sortlast::fuzz::initialise();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = sortlast::fuzz::write_scratch("input.inv3", data, size);
  try {
    sortlast::fuzz::open_volume(path, {"format=inv3"});
  } catch (const sortlast::UserError&) {
    // Refused with a message: the expected outcome for bad input. Anything else escapes and
    // libFuzzer reports it.
  }
  return 0;
}
