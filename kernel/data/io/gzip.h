// gzip streams through zlib's gz* API, with errors that say what went wrong and where.
// gzread also reads uncompressed files transparently, which the NIfTI reader relies on.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include <zlib.h>

#include "kernel/util/error.h"

namespace sortlast {

// Owns one gzFile; closes it on destruction.
class GzFile {
 public:
  // mode "rb" or "wb". Throws UserError(where) when the file cannot be opened.
  GzFile(const std::string& path, const char* mode, const SourceLocation& where);
  // Reads from `offset` bytes into the file (for gzip data after an attached NRRD header).
  GzFile(const std::string& path, uint64_t offset, const SourceLocation& where);
  ~GzFile();
  GzFile(const GzFile&) = delete;
  GzFile& operator=(const GzFile&) = delete;

  // Reads exactly n decompressed bytes. A stream that ends early throws "<what> ends after K of
  // N bytes (truncated gzip data?)"; corrupt data throws with zlib's message.
  void read_exact(std::byte* out, size_t n, const std::string& what);
  // Skips n decompressed bytes (same errors as read_exact).
  void skip(uint64_t n, const std::string& what);
  // Decompresses the rest of the stream and returns its length in bytes (0 at the end).
  uint64_t count_rest();
  void write_all(const std::byte* data, size_t n);
  // Flushes and closes; throws when the final write fails. The destructor closes silently.
  void close();

 private:
  void fail(const std::string& message) const;
  gzFile file_ = nullptr;
  std::string path_;
  SourceLocation where_;
};

// Deflate expands data at most 1032:1 (zlib's documented limit); data that are not gzip, which
// gzread passes through, 1:1.
inline constexpr uint64_t kMaxGzipExpansion = 1032;

// Throws UserError(where) when the file at `path`, from byte `offset` on, is too small to
// decompress to `needed` bytes ("<what> need N bytes, but the C bytes of gzip data ... give at
// most M"). The readers call it before allocating for a header's sizes: the decompressed size is
// not known in advance, and a few bytes with a header claiming gigabytes must not get gigabytes
// allocated and zeroed before the stream runs out. A size that cannot be read is an error too.
void check_gzip_can_hold(const std::string& path, uint64_t offset, uint64_t needed,
                         const std::string& what, const SourceLocation& where);

}  // namespace sortlast
