// libFuzzer harness: the bytes are a .nii file, opened as a dataset (format=nifti); named .nii.gz
// when they start with the gzip magic, since the reader treats a .gz name differently.
#include "kernel/util/error.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  sortlast::fuzz::initialise();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const bool gzip = size >= 2 && data[0] == 0x1f && data[1] == 0x8b;
  const std::string path =
      sortlast::fuzz::write_scratch(gzip ? "input.nii.gz" : "input.nii", data, size);
  try {
    sortlast::fuzz::open_volume(path, {"format=nifti"});
  } catch (const sortlast::UserError&) {
    // Refused with a message: the expected outcome for bad input. Anything else escapes and
    // libFuzzer reports it.
  }
  return 0;
}
