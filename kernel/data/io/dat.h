// The stag-beetle ".dat" format (TU Wien, Groeller et al.): three little-endian uint16 dims
// (x, y, z), then dims product little-endian uint16 voxels, x fastest. The scanner's data are
// 12-bit (0..4095), though the format does not enforce it. No spacing is stored: 1 mm unless
// overridden.
#pragma once

#include <string>

#include "kernel/data/io/io_util.h"
#include "kernel/render/volume.h"

namespace sortlast {

VolumeData read_dat(const std::string& path, const SourceLocation& where);

// Requires a uint16 volume with every dim <= 65535.
void write_dat(const std::string& path, const Volume& volume);

}  // namespace sortlast
