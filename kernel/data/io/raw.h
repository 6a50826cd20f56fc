// Headerless raw volumes: the layout (dims, type, byte order, header bytes to skip, spacing) is
// given by the user, since the file holds only voxels (x fastest, then y, then z).
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "kernel/data/io/io_util.h"
#include "kernel/render/volume.h"

namespace sortlast {

struct RawLayout {
  Index3 dims{0, 0, 0};                    // voxels per axis
  ScalarType type = ScalarType::UInt8;
  bool big_endian = false;                 // byte order of the file
  uint64_t header_bytes = 0;               // bytes before the first voxel, skipped
  std::array<double, 3> spacing{1, 1, 1};  // mm
};

// Reads `path`. The file must hold exactly header_bytes + voxels * type size bytes; otherwise the
// error gives both numbers. Errors name `where` (the option or element that named the file).
VolumeData read_raw(const std::string& path, const RawLayout& layout, const SourceLocation& where);

// A raw file read region by region with pread, for streamed bricks (render@bricks=streamed):
// nothing volume-sized is held. Opening checks the file's size as read_raw does (not the
// memory: the voxels are never loaded) and reads the voxels once, in chunks of
// kScanChunkBytes, for the value range; float data's non-finite voxels are refused or (with
// allow_nonfinite) replaced when read, by check_finite's rules. Reads give exactly the floats
// a Volume loaded from the same file gives. Thread-safe (pread has no shared offset).
class RawFileSource final : public VolumeSource {
 public:
  static constexpr size_t kScanChunkBytes = size_t(16) << 20;

  // `window` as for Volume (null: the data range). Errors name `where`.
  RawFileSource(const std::string& path, const RawLayout& layout, const ValueWindow* window,
                bool allow_nonfinite, const SourceLocation& where);
  ~RawFileSource() override;
  RawFileSource(const RawFileSource&) = delete;
  RawFileSource& operator=(const RawFileSource&) = delete;

  const VolumeInfo& info() const override { return info_; }
  void read_normalised(const Box3i& region, float* out) const override;
  int64_t replaced() const { return replaced_; }  // non-finite voxels replaced when read

 private:
  void scan_range(bool allow_nonfinite);
  // Exactly n bytes at `offset` of the file; UserError on a short read.
  void read_bytes(uint64_t offset, std::byte* out, size_t n) const;
  // Byte order and non-finite replacement of n voxels just read.
  void to_host(std::byte* voxels, int64_t n) const;

  int fd_ = -1;  // owned
  std::string path_;
  RawLayout layout_;
  SourceLocation where_;
  VolumeInfo info_;
  bool swap_ = false;
  int64_t replaced_ = 0;
  float finite_lo_ = 0, finite_hi_ = 0;  // what NaN/-Inf and +Inf become
};

// Writes the voxels of `volume` in the given byte order after `header_bytes` zero bytes.
void write_raw(const std::string& path, const Volume& volume, bool big_endian = false,
               uint64_t header_bytes = 0);

}  // namespace sortlast
