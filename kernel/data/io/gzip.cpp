#include "kernel/data/io/gzip.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <vector>

namespace sortlast {

namespace {

// gzread/gzwrite take unsigned int lengths: work in chunks well below that limit.
constexpr size_t kChunk = size_t(1) << 30;

}  // namespace

GzFile::GzFile(const std::string& path, const char* mode, const SourceLocation& where)
    : path_(path), where_(where) {
  file_ = gzopen(path.c_str(), mode);
  if (!file_)
    throw UserError(where, "cannot open '" + path + "'" +
                               (errno ? std::string(": ") + std::strerror(errno) : ""));
  gzbuffer(file_, 1 << 17);
}

GzFile::GzFile(const std::string& path, uint64_t offset, const SourceLocation& where)
    : path_(path), where_(where) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) throw UserError(where, "cannot open '" + path + "': " + std::strerror(errno));
  // gzdopen starts decoding at the descriptor's current position.
  if (::lseek(fd, off_t(offset), SEEK_SET) != off_t(offset)) {
    ::close(fd);
    throw UserError(where, "cannot seek to byte " + std::to_string(offset) + " of '" + path + "'");
  }
  file_ = gzdopen(fd, "rb");
  if (!file_) {
    ::close(fd);
    throw UserError(where, "cannot open gzip stream in '" + path + "'");
  }
  gzbuffer(file_, 1 << 17);
}

GzFile::~GzFile() {
  if (file_) gzclose(file_);
}

void GzFile::fail(const std::string& message) const {
  throw UserError(where_, "'" + path_ + "': " + message);
}

void GzFile::read_exact(std::byte* out, size_t n, const std::string& what) {
  size_t done = 0;
  while (done < n) {
    const unsigned want = unsigned(std::min(kChunk, n - done));
    const int got = gzread(file_, out + done, want);
    if (got < 0) {
      int code = 0;
      const char* msg = gzerror(file_, &code);
      fail(what + " is corrupt after " + std::to_string(done) + " of " + std::to_string(n) +
           " bytes: " + (msg ? msg : "gzip error"));
    }
    if (got == 0) {
      int code = 0;
      const char* msg = gzerror(file_, &code);
      std::string detail = (code != Z_OK && msg && *msg) ? std::string(" (") + msg + ")" : "";
      fail(what + " ends after " + std::to_string(done) + " of " + std::to_string(n) +
           " bytes: truncated gzip data or dims too large" + detail);
    }
    done += size_t(got);
  }
}

void GzFile::skip(uint64_t n, const std::string& what) {
  std::vector<std::byte> scratch(size_t(std::min<uint64_t>(n, 1 << 20)));
  uint64_t left = n;
  while (left > 0) {
    const size_t step = size_t(std::min<uint64_t>(left, scratch.size()));
    read_exact(scratch.data(), step, what);
    left -= step;
  }
}

uint64_t GzFile::count_rest() {
  std::vector<std::byte> scratch(1 << 20);
  uint64_t total = 0;
  for (;;) {
    const int got = gzread(file_, scratch.data(), unsigned(scratch.size()));
    if (got <= 0) break;  // errors past the expected data only matter as "more data": stop here
    total += uint64_t(got);
  }
  return total;
}

void check_gzip_can_hold(const std::string& path, uint64_t offset, uint64_t needed,
                         const std::string& what, const SourceLocation& where) {
  std::error_code ec;
  const uint64_t size = std::filesystem::file_size(path, ec);
  // Strict: the caller allocates next, so "cannot tell" must not pass as "fits".
  if (ec) throw UserError(where, "cannot read '" + path + "': " + ec.message());
  const uint64_t compressed = size > offset ? size - offset : 0;
  // compressed * kMaxGzipExpansion < needed, without overflowing.
  if (compressed < (needed + kMaxGzipExpansion - 1) / kMaxGzipExpansion)
    throw UserError(where, what + " need " + std::to_string(needed) + " bytes, but the " +
                               std::to_string(compressed) + " bytes of gzip data in '" + path +
                               "' decompress to at most " +
                               std::to_string(compressed * kMaxGzipExpansion) +
                               " (deflate expands at most 1032:1): truncated data or sizes too "
                               "large");
}

void GzFile::write_all(const std::byte* data, size_t n) {
  size_t done = 0;
  while (done < n) {
    const unsigned want = unsigned(std::min(kChunk, n - done));
    const int put = gzwrite(file_, data + done, want);
    if (put <= 0) {
      int code = 0;
      const char* msg = gzerror(file_, &code);
      fail(std::string("write failed: ") + (msg ? msg : "gzip error"));
    }
    done += size_t(put);
  }
}

void GzFile::close() {
  if (!file_) return;
  const int rc = gzclose(file_);
  file_ = nullptr;
  if (rc != Z_OK) fail("closing failed (disk full?)");
}

}  // namespace sortlast
