// NRRD volumes (teem's "nearly raw raster data", versions NRRD0001..NRRD0005): 3-D scalar data,
// attached (header then a blank line then the data, usually .nrrd) or detached (a header,
// usually .nhdr, whose `data file:` names the data file, relative to the header's folder).
// Read: fields `type` (uint8/uchar/unsigned char, int16/short/..., uint16/ushort/..., float and
// their other teem aliases), `dimension` (must be 3), `sizes`, `spacings` or `space directions`
// (axis spacing = length of each direction vector; orientation is not kept), `endian`,
// `encoding` (raw, gzip/gz; ascii, hex and bzip2 are refused clearly), `byte skip` (-1 allowed
// for raw). Other fields and key:=value pairs are ignored.
#pragma once

#include <string>

#include "kernel/data/io/io_util.h"
#include "kernel/render/volume.h"

namespace sortlast {

// Errors about the header name the NRRD file, the header line and the field; size errors name
// both the size found and the size the header implies.
VolumeData read_nrrd(const std::string& path, const SourceLocation& where);

struct NrrdWriteOptions {
  bool detached = false;    // header at path; data in <stem>.raw or <stem>.raw.gz beside it
  bool gzip = false;        // encoding gzip instead of raw
  bool big_endian = false;  // byte order of the data
};

// Writes `volume` (type, sizes, spacings, endian, encoding). Returns nothing; throws UserError
// naming the path on I/O failure.
void write_nrrd(const std::string& path, const Volume& volume, const NrrdWriteOptions& options = {});

}  // namespace sortlast
