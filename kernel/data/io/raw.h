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

// Writes the voxels of `volume` in the given byte order after `header_bytes` zero bytes.
void write_raw(const std::string& path, const Volume& volume, bool big_endian = false,
               uint64_t header_bytes = 0);

}  // namespace sortlast
