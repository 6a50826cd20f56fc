#include "kernel/data/io/raw.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>

namespace sortlast {

namespace {

// The file must hold exactly `expected` bytes (header and voxels); otherwise the error gives
// both numbers.
void check_raw_size(const std::string& path, const RawLayout& layout, uint64_t expected,
                    const SourceLocation& where) {
  std::error_code ec;
  const uint64_t file_size = std::filesystem::file_size(path, ec);
  if (ec) throw UserError(where, "cannot read '" + path + "': " + ec.message());
  if (file_size == expected) return;
  const std::string needed =
      layout.header_bytes == 0
          ? expected_size_text(layout.dims, layout.type)
          : "header " + std::to_string(layout.header_bytes) + " B + " +
                expected_size_text(layout.dims, layout.type) + ", " + std::to_string(expected) +
                " bytes in all";
  throw UserError(where, "'" + path + "' holds " + std::to_string(file_size) +
                             " bytes, but dims and type need " + needed +
                             (file_size > expected ? " (is there a header? set header=)" : ""));
}

}  // namespace

VolumeData read_raw(const std::string& path, const RawLayout& layout, const SourceLocation& where) {
  VolumeData data;
  data.info.dims = layout.dims;
  data.info.spacing = layout.spacing;
  data.info.type = layout.type;
  data.info.name = std::filesystem::path(path).filename().string();
  // Shape and memory first: absurd dims are reported with what they would need.
  const uint64_t expected =
      layout.header_bytes + checked_volume_bytes(layout.dims, layout.spacing, layout.type, where);
  check_raw_size(path, layout, expected, where);
  data.bytes = allocate_voxels(layout.dims, layout.spacing, layout.type, where);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw UserError(where, "cannot open '" + path + "'");
  in.seekg(std::streamoff(layout.header_bytes));
  read_exact(in, data.bytes.data(), data.bytes.size(), "'" + path + "'", where);
  if (layout.big_endian == host_is_little_endian())
    swap_bytes(data.bytes.data(), size_t(data.info.voxel_count()), scalar_size(layout.type));
  return data;
}

RawFileSource::RawFileSource(const std::string& path, const RawLayout& layout,
                             const ValueWindow* window, bool allow_nonfinite,
                             const SourceLocation& where)
    : path_(path), layout_(layout), where_(where),
      swap_(layout.big_endian == host_is_little_endian()) {
  info_.dims = layout.dims;
  info_.spacing = layout.spacing;
  info_.type = layout.type;
  info_.name = std::filesystem::path(path).filename().string();
  validate_volume_shape(layout.dims, layout.spacing, where);
  check_raw_size(path, layout,
                 layout.header_bytes + uint64_t(info_.voxel_count()) * scalar_size(layout.type),
                 where);
  fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) throw UserError(where, "cannot open '" + path + "': " + std::strerror(errno));
  try {
    scan_range(allow_nonfinite);
    info_.window = window_or_range(window, info_.value_min, info_.value_max);
  } catch (...) {
    ::close(fd_);
    throw;
  }
}

RawFileSource::~RawFileSource() { ::close(fd_); }

void RawFileSource::read_bytes(uint64_t offset, std::byte* out, size_t n) const {
  for (size_t done = 0; done < n;) {
    const ssize_t got = ::pread(fd_, out + done, n - done, off_t(offset + done));
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0)
      throw UserError(where_, "'" + path_ + "' ends or fails after " +
                                  std::to_string(offset + done) + " bytes" +
                                  (got < 0 ? std::string(": ") + std::strerror(errno) : ""));
    done += size_t(got);
  }
}

void RawFileSource::to_host(std::byte* voxels, int64_t n) const {
  if (swap_) swap_bytes(voxels, size_t(n), scalar_size(info_.type));
  if (replaced_ > 0) replace_nonfinite(reinterpret_cast<float*>(voxels), n, finite_lo_, finite_hi_);
}

// One pass in bounded chunks: the value range, and for float data the non-finite voxels
// (check_finite's rules: refused, or replaced by the finite range when read).
void RawFileSource::scan_range(bool allow_nonfinite) {
  const size_t size = scalar_size(info_.type);
  const int64_t total = info_.voxel_count(), chunk = int64_t(kScanChunkBytes / size);
  std::vector<std::byte> buffer(size_t(std::min(total, chunk)) * size);
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  float finite_lo = std::numeric_limits<float>::max(), finite_hi = -finite_lo;
  int64_t bad = 0, first = -1;
  float first_value = 0;
  for (int64_t start = 0; start < total; start += chunk) {
    const int64_t n = std::min(chunk, total - start);
    read_bytes(layout_.header_bytes + uint64_t(start) * size, buffer.data(), size_t(n) * size);
    to_host(buffer.data(), n);
    if (info_.type != ScalarType::Float32) {
      widen_value_range(info_.type, buffer.data(), n, lo, hi);
      continue;
    }
    const float* v = reinterpret_cast<const float*>(buffer.data());
    for (int64_t i = 0; i < n; ++i) {
      if (std::isfinite(v[i])) {
        finite_lo = std::min(finite_lo, v[i]);
        finite_hi = std::max(finite_hi, v[i]);
      } else if (bad++ == 0) {
        first = start + i;
        first_value = v[i];
      }
    }
  }
  if (bad > 0 && !allow_nonfinite)
    throw nonfinite_error(bad, first, first_value, info_.dims, where_);
  if (info_.type == ScalarType::Float32) {
    if (finite_lo > finite_hi) finite_lo = finite_hi = 0.0f;  // nothing finite at all
    lo = finite_lo;
    hi = finite_hi;
  }
  info_.value_min = lo;
  info_.value_max = hi;
  finite_lo_ = finite_lo;
  finite_hi_ = finite_hi;
  replaced_ = bad;
  // Named as open_dataset names a loaded volume, so that the replacement shows in reports.
  if (bad > 0) info_.name += " (" + std::to_string(bad) + " non-finite voxels replaced)";
}

void RawFileSource::read_normalised(const Box3i& region, float* out) const {
  SL_CHECK(info_.voxel_box().intersect(region) == region);
  const size_t size = scalar_size(info_.type);
  const int64_t width = region.extent(0), nx = info_.dims[0], ny = info_.dims[1];
  std::vector<std::byte> row(size_t(width) * size);
  for (int64_t z = region.lo[2]; z < region.hi[2]; ++z)
    for (int64_t y = region.lo[1]; y < region.hi[1]; ++y, out += width) {
      const uint64_t voxel = uint64_t((z * ny + y) * nx + region.lo[0]);
      read_bytes(layout_.header_bytes + voxel * size, row.data(), row.size());
      to_host(row.data(), width);
      normalise_voxels(info_.type, row.data(), width, info_.window, out);
    }
}

void write_raw(const std::string& path, const Volume& volume, bool big_endian,
               uint64_t header_bytes) {
  const SourceLocation where{path, 0, ""};
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw UserError(where, "cannot create file");
  const std::vector<char> header(header_bytes, 0);
  out.write(header.data(), std::streamsize(header.size()));
  if (big_endian == host_is_little_endian()) {
    std::vector<std::byte> copy(volume.bytes(), volume.bytes() + volume.byte_size());
    swap_bytes(copy.data(), size_t(volume.info().voxel_count()), scalar_size(volume.info().type));
    out.write(reinterpret_cast<const char*>(copy.data()), std::streamsize(copy.size()));
  } else {
    out.write(reinterpret_cast<const char*>(volume.bytes()), std::streamsize(volume.byte_size()));
  }
  out.close();
  if (!out) throw UserError(where, "writing failed (disk full?)");
}

}  // namespace sortlast
