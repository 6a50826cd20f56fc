// libFuzzer harness: the bytes are a .nrrd file, opened as a dataset (format=nrrd). Detached
// headers can name `data file: detached.raw` or `detached.raw.gz` (8x8x8 bytes, made at start-up
// in the scratch folder), so that the detached path is reached too.
#include <vector>

#include "kernel/data/io/gzip.h"
#include "kernel/util/error.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  sortlast::fuzz::initialise();
  std::vector<uint8_t> voxels(512);
  for (size_t i = 0; i < voxels.size(); ++i) voxels[i] = uint8_t(i * 7);
  sortlast::fuzz::write_scratch("detached.raw", voxels.data(), voxels.size());
  const std::string gz_path = sortlast::fuzz::scratch_dir() + "/detached.raw.gz";
  sortlast::GzFile gz(gz_path, "wb", sortlast::SourceLocation{gz_path, 0, ""});
  gz.write_all(reinterpret_cast<const std::byte*>(voxels.data()), voxels.size());
  gz.close();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  sortlast::fuzz::open_input("input.nrrd", data, size, {"format=nrrd"});
  return 0;
}
