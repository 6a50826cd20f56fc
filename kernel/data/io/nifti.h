// NIfTI-1 single-file volumes (.nii, and .nii.gz through zlib's gzread), either byte order (told
// apart by sizeof_hdr == 348). Reads dim (3-D; trailing dimensions of size 1 allowed), pixdim[1..3]
// as spacing (converted to mm from xyzt_units), datatype 2/4/512/16 -> uint8/int16/uint16/float32,
// and applies scl_slope/scl_inter: when slope != 0 and (slope, inter) != (1, 0) the data become
// float32 = slope * stored + inter. The qform/sform orientation is not applied: voxel (i, j, k)
// of the file is voxel (x, y, z) of the volume.
#pragma once

#include <string>

#include "kernel/data/io/io_util.h"
#include "kernel/render/volume.h"

namespace sortlast {

VolumeData read_nifti(const std::string& path, const SourceLocation& where);

struct NiftiWriteOptions {
  bool big_endian = false;  // byte order of header and data
  float scl_slope = 0.0f;   // stored as is (0 = no scaling); the voxels are written unscaled
  float scl_inter = 0.0f;
};

// Writes a single-file NIfTI-1 (gzip-compressed when path ends in ".gz"), spacing in mm.
void write_nifti(const std::string& path, const Volume& volume,
                 const NiftiWriteOptions& options = {});

}  // namespace sortlast
