// DICOM series: a directory of single-frame slices (CT, MR) read through GDCM (Debian's
// libgdcm-dev), which decodes the compressed transfer syntaxes (JPEG lossless and baseline,
// JPEG-LS, JPEG 2000, RLE) as well as the uncompressed ones. Slices are sorted by their
// position along the series' normal (ImagePositionPatient projected on the row x column
// direction cosines), not by file name. Spacing: PixelSpacing in the plane (column spacing,
// row spacing, mm) and the distance between consecutive positions. The rescale slope and
// intercept are applied: with slope 1 and an integral intercept the voxels stay int16 (HU of a
// CT), otherwise float32 = slope * stored + intercept. Voxel (x, y, z) is column x of row y of
// the z-th slice; the patient orientation is not applied (as for NIfTI).
//
// Refused with the file named: a file that is not a DICOM image GDCM can read, a multi-frame or
// colour image, slices of different size, orientation, pixel spacing or pixel type, slices not
// stacked along their normal (a tilted gantry), two slices at one position, and uneven spacing
// (a missing slice is a gap twice as wide): gaps must agree within 1 % of the median.
#pragma once

#include <string>

#include "kernel/data/io/io_util.h"

namespace sortlast {

VolumeData read_dicom_series(const std::string& directory, const SourceLocation& where);

}  // namespace sortlast
