// libFuzzer harness for the gzip streams under NIfTI (.nii.gz) and NRRD (encoding gzip): the
// bytes are a file read through GzFile as the readers do: the whole stream (count_rest), then
// from an offset (an attached NRRD header's end) with skip and read_exact of what was counted.
#include <algorithm>
#include <vector>

#include "kernel/data/io/gzip.h"
#include "kernel/util/error.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  sortlast::fuzz::initialise();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = sortlast::fuzz::write_scratch("input.gz", data, size);
  const sortlast::SourceLocation where{path, 0, "fuzz"};
  try {
    uint64_t total = 0;
    {
      sortlast::GzFile whole(path, "rb", where);
      total = whole.count_rest();
    }
    // The offset is taken from the data so that it varies with the input, as a header's would.
    const uint64_t offset = size == 0 ? 0 : data[0] % (size + 1);
    sortlast::GzFile part(path, offset, where);
    const uint64_t skipped = std::min<uint64_t>(total / 3, 1 << 16);
    part.skip(skipped, "the skipped bytes");
    // Ask for what the whole stream held after the skip: reading from an offset sees less (or a
    // different stream), which must be a UserError ("ends after K of N bytes"), not a crash.
    std::vector<std::byte> out(size_t(std::min<uint64_t>(total - skipped, 1 << 20)));
    part.read_exact(out.data(), out.size(), "the data");
  } catch (const sortlast::UserError&) {
    // Refused with a message: expected for data that are not (complete) gzip.
  }
  return 0;
}
