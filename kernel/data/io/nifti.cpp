#include "kernel/data/io/nifti.h"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "kernel/data/io/gzip.h"

namespace sortlast {

namespace {

namespace fs = std::filesystem;

constexpr size_t kHeaderSize = 348;
// Byte offsets of the NIfTI-1 header fields used here (nifti1.h).
constexpr size_t kSizeofHdr = 0, kDim = 40, kDatatype = 70, kBitpix = 72, kPixdim = 76,
                 kVoxOffset = 108, kSclSlope = 112, kSclInter = 116, kXyztUnits = 123,
                 kMagic = 344;

// Reads fields of a header in the file's byte order.
class HeaderView {
 public:
  HeaderView(const std::byte* h, bool swap) : h_(h), swap_(swap) {}
  template <typename T>
  T get(size_t offset) const {
    std::byte b[sizeof(T)];
    std::memcpy(b, h_ + offset, sizeof(T));
    if (swap_) swap_bytes(b, 1, sizeof(T));
    T v;
    std::memcpy(&v, b, sizeof(T));
    return v;
  }

 private:
  const std::byte* h_;
  bool swap_;
};

class HeaderWriter {
 public:
  explicit HeaderWriter(bool swap) : swap_(swap) {}
  template <typename T>
  void put(size_t offset, T v) {
    std::byte b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    if (swap_) swap_bytes(b, 1, sizeof(T));
    std::memcpy(bytes_.data() + offset, b, sizeof(T));
  }
  std::byte* data() { return bytes_.data(); }

 private:
  bool swap_;
  std::array<std::byte, 352> bytes_{};  // header + the 4-byte extension flag (all zero)
};

template <typename T>
void scale_to_float(const std::byte* in, float* out, int64_t n, double slope, double inter) {
  for (int64_t i = 0; i < n; ++i) {
    T v;
    std::memcpy(&v, in + size_t(i) * sizeof(T), sizeof(T));
    out[i] = float(slope * double(v) + inter);
  }
}

// The header's byte order, told by sizeof_hdr (348 in the file's order): true when it is not
// the host's. UserError for any other sizeof_hdr (naming NIfTI-2's 540).
bool header_needs_swap(const std::string& path, const std::array<std::byte, kHeaderSize>& raw) {
  int32_t sizeof_hdr = 0;
  std::memcpy(&sizeof_hdr, raw.data() + kSizeofHdr, 4);
  if (sizeof_hdr == int32_t(kHeaderSize)) return false;
  std::byte b[4];
  std::memcpy(b, &sizeof_hdr, 4);
  swap_bytes(b, 1, 4);
  int32_t swapped = 0;
  std::memcpy(&swapped, b, 4);
  if (swapped != int32_t(kHeaderSize))
    throw UserError(SourceLocation{path, 0, "nifti sizeof_hdr"},
                    "not a NIfTI-1 file: sizeof_hdr is " + std::to_string(sizeof_hdr) +
                        " in either byte order, expected 348" +
                        (sizeof_hdr == 540 || swapped == 540 ? " (NIfTI-2 is not supported)"
                                                             : ""));
  return true;
}

// The magic of a single-file NIfTI-1 volume, "n+1\0"; UserError otherwise (a .hdr/.img pair's
// "ni1\0" named as such, anything else shown with its unprintable bytes escaped).
void check_magic(const std::string& path, const std::array<std::byte, kHeaderSize>& raw) {
  const char* magic = reinterpret_cast<const char*>(raw.data() + kMagic);
  if (std::memcmp(magic, "ni1\0", 4) == 0)
    throw UserError(SourceLocation{path, 0, "nifti magic"},
                    "this is the header of a .hdr/.img pair; sortlast reads single-file .nii");
  if (std::memcmp(magic, "n+1\0", 4) == 0) return;
  std::string shown;
  for (int i = 0; i < 4; ++i) {
    const unsigned char c = static_cast<unsigned char>(magic[i]);
    char hex[8];
    std::snprintf(hex, sizeof hex, "\\x%02x", unsigned(c));
    shown += (c >= 32 && c < 127) ? std::string(1, char(c)) : std::string(hex);
  }
  throw UserError(SourceLocation{path, 0, "nifti magic"},
                  "bad magic '" + shown + "' (expected \"n+1\"): not a NIfTI-1 file");
}

// dim[1..3] into info.dims; dim[0] must be 1 to 7 and every dimension past the third 1.
void read_dims(const std::string& path, const HeaderView& h, VolumeInfo& info) {
  const int16_t ndim = h.get<int16_t>(kDim);
  if (ndim < 1 || ndim > 7)
    throw UserError(SourceLocation{path, 0, "nifti dim[0]"},
                    "dim[0] is " + std::to_string(ndim) + ", expected 1 to 7");
  for (int a = 0; a < 3; ++a)
    info.dims[a] = a < ndim ? int64_t(h.get<int16_t>(kDim + 2 * size_t(a + 1))) : 1;
  for (int a = 3; a < ndim; ++a) {
    const int16_t d = h.get<int16_t>(kDim + 2 * size_t(a + 1));
    if (d > 1)
      throw UserError(SourceLocation{path, 0, "nifti dim"},
                      "dim[" + std::to_string(a + 1) + "] is " + std::to_string(d) +
                          ": sortlast reads single 3-D volumes");
  }
}

// datatype into info.type (uint8, int16, uint16, float32), checked against bitpix.
void read_datatype(const std::string& path, const HeaderView& h, VolumeInfo& info) {
  const int16_t datatype = h.get<int16_t>(kDatatype);
  int bits = 0;
  switch (datatype) {
    case 2: info.type = ScalarType::UInt8; bits = 8; break;
    case 4: info.type = ScalarType::Int16; bits = 16; break;
    case 512: info.type = ScalarType::UInt16; bits = 16; break;
    case 16: info.type = ScalarType::Float32; bits = 32; break;
    default:
      throw UserError(SourceLocation{path, 0, "nifti datatype"},
                      "datatype " + std::to_string(datatype) +
                          " is not supported (sortlast reads 2 uint8, 4 int16, 512 uint16 and "
                          "16 float32)");
  }
  const int16_t bitpix = h.get<int16_t>(kBitpix);
  if (bitpix != bits)
    throw UserError(SourceLocation{path, 0, "nifti bitpix"},
                    "bitpix is " + std::to_string(bitpix) + " but datatype " +
                        std::to_string(datatype) + " has " + std::to_string(bits) + " bits");
}

// pixdim[1..3] in the file's spatial unit into info.spacing in mm.
void read_spacing(const std::string& path, const std::array<std::byte, kHeaderSize>& raw,
                  const HeaderView& h, VolumeInfo& info) {
  // Spatial units: xyzt_units & 7 is 1 metre, 2 mm, 3 micron (0 unknown: taken as mm).
  const int units = int(static_cast<unsigned char>(raw[kXyztUnits])) & 7;
  const double to_mm = units == 1 ? 1000.0 : (units == 3 ? 0.001 : 1.0);
  for (int a = 0; a < 3; ++a) {
    const float p = h.get<float>(kPixdim + 4 * size_t(a + 1));
    if (!(std::isfinite(p) && p != 0.0f))
      throw UserError(SourceLocation{path, 0, "nifti pixdim"},
                      "pixdim[" + std::to_string(a + 1) + "] is " + std::to_string(p) +
                          "; voxel spacing must be finite and non-zero");
    info.spacing[a] = std::fabs(double(p)) * to_mm;
  }
}

// vox_offset, the voxels' byte offset in the (uncompressed) file: at least the header's size.
float read_vox_offset(const std::string& path, const HeaderView& h) {
  const float vox_offset = h.get<float>(kVoxOffset);
  if (!(std::isfinite(vox_offset) && vox_offset >= float(kHeaderSize)))
    throw UserError(SourceLocation{path, 0, "nifti vox_offset"},
                    "vox_offset is " + std::to_string(vox_offset) + ", expected >= 348");
  // No file reaches 2^62 bytes; refused here because converting a float beyond 2^64 to an
  // integer (below) is undefined.
  if (vox_offset > 4.6e18f) {
    char shown[32];
    std::snprintf(shown, sizeof shown, "%g", double(vox_offset));
    throw UserError(SourceLocation{path, 0, "nifti vox_offset"},
                    std::string("vox_offset is ") + shown + ", beyond any file's end");
  }
  return vox_offset;
}

// The voxels after the header (data.info complete): the file's size (or the gzip stream's
// capacity) checked against vox_offset and dims before anything is allocated, then read exactly,
// with nothing after them, in the host's byte order.
void read_voxels(GzFile& gz, const std::string& path, float vox_offset, bool swap,
                 VolumeData& data) {
  const SourceLocation hw{path, 0, "nifti header"};
  const size_t bytes = checked_volume_bytes(data.info.dims, data.info.spacing, data.info.type,
                                            SourceLocation{path, 0, "nifti dim"});
  const std::string needed = expected_size_text(data.info.dims, data.info.type);
  const bool compressed = path.size() > 3 && path.compare(path.size() - 3, 3, ".gz") == 0;
  if (!compressed) {
    std::error_code ec;
    const uint64_t file_size = fs::file_size(path, ec);
    const uint64_t expected = uint64_t(vox_offset) + bytes;
    if (!ec && file_size != expected)
      throw UserError(hw, "'" + path + "' holds " + std::to_string(file_size) +
                              " bytes, but vox_offset " + std::to_string(uint64_t(vox_offset)) +
                              " + " + needed + " = " + std::to_string(expected) + " bytes");
  }
  if (compressed)
    check_gzip_can_hold(path, 0, uint64_t(vox_offset) + bytes, "vox_offset and dims",
                        SourceLocation{path, 0, "nifti dim"});
  gz.skip(uint64_t(vox_offset) - kHeaderSize, "the NIfTI extensions");
  data.bytes = allocate_voxels(data.info.dims, data.info.spacing, data.info.type, hw);
  gz.read_exact(data.bytes.data(), bytes, "the NIfTI voxel data (dims need " + needed + ")");
  if (const uint64_t extra = gz.count_rest())
    throw UserError(hw, "'" + path + "' holds " + std::to_string(bytes + extra) +
                            " bytes of voxel data, but dims and datatype need " + needed);
  if (swap)
    swap_bytes(data.bytes.data(), size_t(data.info.voxel_count()), scalar_size(data.info.type));
}

// scl_slope and scl_inter: unless they are the identity (or the slope is 0 or not finite: no
// scaling, as NIfTI says), the voxels become float32 slope * v + inter.
void apply_scaling(const std::string& path, const HeaderView& h, VolumeData& data) {
  const float slope = h.get<float>(kSclSlope), inter = h.get<float>(kSclInter);
  if (!(std::isfinite(slope) && slope != 0.0f && !(slope == 1.0f && inter == 0.0f))) return;
  if (!std::isfinite(inter))
    throw UserError(SourceLocation{path, 0, "nifti scl_inter"}, "scl_inter is not finite");
  const int64_t n = data.info.voxel_count();
  std::vector<std::byte> scaled = allocate_voxels(data.info.dims, data.info.spacing,
                                                  ScalarType::Float32,
                                                  SourceLocation{path, 0, "nifti header"});
  float* out = reinterpret_cast<float*>(scaled.data());
  const std::byte* in = data.bytes.data();
  with_scalar_type(data.info.type, [&]<class T>(T) {
    scale_to_float<T>(in, out, n, slope, inter);
  });
  data.bytes = std::move(scaled);
  data.info.type = ScalarType::Float32;
}

}  // namespace

VolumeData read_nifti(const std::string& path, const SourceLocation& where) {
  GzFile gz(path, "rb", where);
  std::array<std::byte, kHeaderSize> raw{};
  gz.read_exact(raw.data(), kHeaderSize, "the NIfTI header");
  const bool swap = header_needs_swap(path, raw);
  const HeaderView h(raw.data(), swap);
  check_magic(path, raw);
  VolumeData data;
  data.info.name = fs::path(path).filename().string();
  read_dims(path, h, data.info);
  read_datatype(path, h, data.info);
  read_spacing(path, raw, h, data.info);
  const float vox_offset = read_vox_offset(path, h);
  read_voxels(gz, path, vox_offset, swap, data);
  apply_scaling(path, h, data);
  return data;
}

void write_nifti(const std::string& path, const Volume& volume, const NiftiWriteOptions& options) {
  const VolumeInfo& info = volume.info();
  const SourceLocation where{path, 0, ""};
  for (int a = 0; a < 3; ++a)
    if (info.dims[a] > 32767)
      throw UserError(where, "NIfTI-1 dims are 16-bit: " + dims_string(info.dims) + " is too big");
  const bool swap = options.big_endian == host_is_little_endian();
  HeaderWriter w(swap);
  w.put<int32_t>(kSizeofHdr, int32_t(kHeaderSize));
  w.put<int16_t>(kDim, 3);
  for (int a = 0; a < 3; ++a) w.put<int16_t>(kDim + 2 * size_t(a + 1), int16_t(info.dims[a]));
  for (int a = 3; a < 7; ++a) w.put<int16_t>(kDim + 2 * size_t(a + 1), 1);
  int16_t datatype = 16, bitpix = 32;
  switch (info.type) {
    case ScalarType::UInt8: datatype = 2; bitpix = 8; break;
    case ScalarType::Int16: datatype = 4; bitpix = 16; break;
    case ScalarType::UInt16: datatype = 512; bitpix = 16; break;
    case ScalarType::Float32: datatype = 16; bitpix = 32; break;
  }
  w.put<int16_t>(kDatatype, datatype);
  w.put<int16_t>(kBitpix, bitpix);
  w.put<float>(kPixdim, 1.0f);  // qfac
  for (int a = 0; a < 3; ++a) w.put<float>(kPixdim + 4 * size_t(a + 1), float(info.spacing[a]));
  w.put<float>(kVoxOffset, 352.0f);
  w.put<float>(kSclSlope, options.scl_slope);
  w.put<float>(kSclInter, options.scl_inter);
  w.data()[kXyztUnits] = std::byte{2};  // mm
  std::memcpy(w.data() + kMagic, "n+1\0", 4);

  std::vector<std::byte> swapped;
  const std::byte* bytes = volume.bytes();
  if (swap && scalar_size(info.type) > 1) {
    swapped.assign(volume.bytes(), volume.bytes() + volume.byte_size());
    swap_bytes(swapped.data(), size_t(info.voxel_count()), scalar_size(info.type));
    bytes = swapped.data();
  }
  const bool compressed = path.size() > 3 && path.compare(path.size() - 3, 3, ".gz") == 0;
  // "wbT" makes zlib write plain (transparent) output for .nii.
  GzFile gz(path, compressed ? "wb" : "wbT", where);
  gz.write_all(w.data(), 352);
  gz.write_all(bytes, volume.byte_size());
  gz.close();
}

}  // namespace sortlast
