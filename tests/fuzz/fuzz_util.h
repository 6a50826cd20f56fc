// Shared by the libFuzzer harnesses (tests/fuzz/README.md). The readers take paths, so each input
// is written to a file first, in a folder of this process's own: `-jobs=N` or two fuzzers run at
// once must not overwrite each other's inputs.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace sortlast::fuzz {

// Removes SORTLAST_MEMORY_LIMIT_MIB, so that the readers plan against the machine's whole memory
// as a user's run does, and creates the scratch folder; call from LLVMFuzzerInitialize. The
// fuzzers run with -malloc_limit_mb=512 (CMakeLists.txt): inputs are a few KiB, so a header that
// gets the reader to allocate more than that before the file shows the data exist is a finding.
void initialise();
// This process's scratch folder (under $TMPDIR or /tmp), removed at normal exit.
const std::string& scratch_dir();
// Writes `size` bytes to scratch_dir()/name, replacing it; returns the file's path.
std::string write_scratch(const std::string& name, const uint8_t* data, size_t size);

// Opens `path` as a dataset the way `sortlast render` does (dataset_from_options, then
// open_dataset: the reader, the finiteness scan with allow_nonfinite=on, the value range) and
// normalises a corner of up to 8^3 voxels. `options` are the command line's key=value strings.
// UserError propagates: the harness catches exactly that.
void open_volume(const std::string& path, const std::vector<std::string>& options);

// One fuzz input as a file: writes `size` bytes to scratch_dir()/name and opens it with
// open_volume. A UserError (bad input refused with a message) is the expected outcome and is
// swallowed; anything else escapes, and libFuzzer reports it.
void open_input(const std::string& name, const uint8_t* data, size_t size,
                const std::vector<std::string>& options);

}  // namespace sortlast::fuzz
