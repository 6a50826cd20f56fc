// libFuzzer harness: the bytes are a .nii file, opened as a dataset (format=nifti); named .nii.gz
// when they start with the gzip magic, since the reader treats a .gz name differently.
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  sortlast::fuzz::initialise();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const bool gzip = size >= 2 && data[0] == 0x1f && data[1] == 0x8b;
  sortlast::fuzz::open_input(gzip ? "input.nii.gz" : "input.nii", data, size, {"format=nifti"});
  return 0;
}
