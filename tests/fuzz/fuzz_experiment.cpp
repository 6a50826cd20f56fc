// libFuzzer harness for the XML inputs: the bytes are loaded as an experiment file
// (load_experiment: the scene elements, transfer function, cluster, sweep, paper values), as a
// `sortlast render` scene (load_scene) and as a transfer-function file (load_transfer_function).
// A file passes the root-element check of at most one of them, so the other two cost little.
// The scratch folder holds platform.xml (a copy of platforms/paper-cluster-32.xml) for
// <cluster platform="platform.xml"/> to name; the platform itself is read by SimGrid at run
// time, not by the loader.
#include <filesystem>

#include "kernel/scene/scene.h"
#include "kernel/util/error.h"
#include "sim/experiment.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  sortlast::fuzz::initialise();
  std::filesystem::copy_file(SORTLAST_SOURCE_DIR "/platforms/paper-cluster-32.xml",
                             sortlast::fuzz::scratch_dir() + "/platform.xml",
                             std::filesystem::copy_options::overwrite_existing);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = sortlast::fuzz::write_scratch("input.xml", data, size);
  // Each loader on its own: a UserError from one must not hide a crash in the next.
  try {
    sortlast::sim::load_experiment(path);
  } catch (const sortlast::UserError&) {
  }
  try {
    sortlast::load_scene(path);
  } catch (const sortlast::UserError&) {
  }
  try {
    sortlast::load_transfer_function(path);
  } catch (const sortlast::UserError&) {
  }
  return 0;
}
