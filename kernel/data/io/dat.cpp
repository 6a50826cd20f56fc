#include "kernel/data/io/dat.h"

#include <filesystem>
#include <fstream>

namespace sortlast {

namespace {

uint16_t le16(const std::byte* b) {
  return uint16_t(unsigned(std::to_integer<uint8_t>(b[0])) |
                  (unsigned(std::to_integer<uint8_t>(b[1])) << 8));
}

}  // namespace

VolumeData read_dat(const std::string& path, const SourceLocation& where) {
  std::error_code ec;
  const uint64_t file_size = std::filesystem::file_size(path, ec);
  if (ec) throw UserError(where, "cannot read '" + path + "': " + ec.message());
  std::ifstream in(path, std::ios::binary);
  if (!in) throw UserError(where, "cannot open '" + path + "'");
  std::byte head[6];
  read_exact(in, head, 6, "the .dat header of '" + path + "'", where);
  VolumeData data;
  data.info.name = std::filesystem::path(path).filename().string();
  data.info.type = ScalarType::UInt16;
  for (int a = 0; a < 3; ++a) data.info.dims[a] = le16(head + 2 * a);
  const size_t bytes =
      checked_volume_bytes(data.info.dims, data.info.spacing, data.info.type, where);
  if (file_size != 6 + bytes)
    throw UserError(where, "'" + path + "' holds " + std::to_string(file_size) +
                               " bytes, but its header's dims need 6 + " +
                               expected_size_text(data.info.dims, data.info.type) + ", " +
                               std::to_string(6 + bytes) + " bytes in all");
  data.bytes = allocate_voxels(data.info.dims, data.info.spacing, data.info.type, where);
  read_exact(in, data.bytes.data(), bytes, "'" + path + "'", where);
  if (!host_is_little_endian()) swap_bytes(data.bytes.data(), size_t(data.info.voxel_count()), 2);
  return data;
}

void write_dat(const std::string& path, const Volume& volume) {
  const SourceLocation where{path, 0, ""};
  const VolumeInfo& info = volume.info();
  if (info.type != ScalarType::UInt16)
    throw UserError(where, ".dat holds uint16 voxels; this volume is " + to_string(info.type));
  std::byte head[6];
  for (int a = 0; a < 3; ++a) {
    if (info.dims[a] > 65535)
      throw UserError(where, ".dat dims are 16-bit: " + dims_string(info.dims) + " is too big");
    head[2 * a] = std::byte(info.dims[a] & 0xff);
    head[2 * a + 1] = std::byte((info.dims[a] >> 8) & 0xff);
  }
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw UserError(where, "cannot create file");
  out.write(reinterpret_cast<const char*>(head), 6);
  if (host_is_little_endian()) {
    out.write(reinterpret_cast<const char*>(volume.bytes()), std::streamsize(volume.byte_size()));
  } else {
    std::vector<std::byte> copy(volume.bytes(), volume.bytes() + volume.byte_size());
    swap_bytes(copy.data(), size_t(info.voxel_count()), 2);
    out.write(reinterpret_cast<const char*>(copy.data()), std::streamsize(copy.size()));
  }
  out.close();
  if (!out) throw UserError(where, "writing failed (disk full?)");
}

}  // namespace sortlast
