// InVesalius 3 projects (.inv3): a gzip-compressed tar holding main.plist (an XML property list)
// and the image matrix as raw voxels (matrix.dat, a numpy memmap dump). main.plist's "matrix"
// dict gives "dtype" (int16, uint8, uint16, float32), "filename" and "shape" in numpy order
// [nz, ny, nx]; "spacing" is [sx, sy, sz] in mm; "scalar_range" [lo, hi] is taken as the
// suggested default window.
//
// Axes: matrix.dat is C-ordered over shape [nz, ny, nx], so its last index (x) varies fastest,
// which is sortlast's layout; bytes are little-endian (InVesalius runs on x86). No axis is
// flipped. Checked on the Debian package invesalius-examples' Cranium.inv3 (256x256x108 int16,
// 0.957x0.957x1.5 mm): the face lies towards +y (in the mid-sagittal plane the nose reaches
// y = 243 of 255 around z = 20, while the back of the skull stays near y = 12..18 at every
// height) and the vertex is at +z (slice 107 holds no tissue, slice 0 cuts the skull base),
// which is what sortlast's (x, y, z) convention asks for (relative to DICOM's usual row order,
// row 0 anterior, InVesalius stored the rows flipped). Left and right cannot be told apart from
// the data; x is left as stored.
#pragma once

#include <string>

#include "kernel/data/io/io_util.h"
#include "kernel/render/volume.h"

namespace sortlast {

VolumeData read_inv3(const std::string& path, const SourceLocation& where);

}  // namespace sortlast
