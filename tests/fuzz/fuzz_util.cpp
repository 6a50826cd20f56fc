#include "tests/fuzz/fuzz_util.h"

#include <algorithm>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <stdexcept>
#include <system_error>

#include "kernel/data/dataset.h"
#include "kernel/util/error.h"

namespace sortlast::fuzz {

namespace {

namespace fs = std::filesystem;

std::string make_scratch_dir() {
  const char* tmp = std::getenv("TMPDIR");
  std::string pattern = std::string(tmp && *tmp ? tmp : "/tmp") + "/sortlast-fuzz-XXXXXX";
  if (!mkdtemp(pattern.data()))
    throw std::runtime_error("fuzz: cannot create a scratch folder from " + pattern);
  return pattern;
}

// Removes the folder when the process ends normally (a crash leaves it, with the input that
// crashed, which libFuzzer also saves as crash-*).
struct ScratchDir {
  std::string path = make_scratch_dir();
  ~ScratchDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

}  // namespace

const std::string& scratch_dir() {
  static const ScratchDir dir;
  return dir.path;
}

void initialise() {
  unsetenv("SORTLAST_MEMORY_LIMIT_MIB");
  scratch_dir();
}

std::string write_scratch(const std::string& name, const uint8_t* data, size_t size) {
  const std::string path = scratch_dir() + "/" + name;
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(reinterpret_cast<const char*>(data), std::streamsize(size));
  out.close();
  // A harness that silently reads a stale file would fuzz nothing.
  if (!out) throw std::runtime_error("fuzz: cannot write " + path);
  return path;
}

}  // namespace sortlast::fuzz

namespace sortlast::fuzz {

void open_volume(const std::string& path, const std::vector<std::string>& options) {
  std::vector<std::string> all = options;
  // "on" replaces NaN/Inf, which runs more of the reader's code than failing at the first one.
  all.push_back("allow_nonfinite=on");
  const DatasetSpec spec = dataset_from_options(path, all);
  const std::unique_ptr<VolumeSource> source = open_dataset(spec);
  Box3i corner;
  for (int a = 0; a < 3; ++a) corner.hi[a] = std::min<int64_t>(8, source->info().dims[a]);
  std::vector<float> values(size_t(corner.count()));
  source->read_normalised(corner, values.data());
}

void open_input(const std::string& name, const uint8_t* data, size_t size,
                const std::vector<std::string>& options) {
  const std::string path = write_scratch(name, data, size);
  try {
    open_volume(path, options);
  } catch (const UserError&) {
  }
}

}  // namespace sortlast::fuzz
