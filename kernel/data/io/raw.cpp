#include "kernel/data/io/raw.h"

#include <filesystem>
#include <fstream>

namespace sortlast {

VolumeData read_raw(const std::string& path, const RawLayout& layout, const SourceLocation& where) {
  VolumeData data;
  data.info.dims = layout.dims;
  data.info.spacing = layout.spacing;
  data.info.type = layout.type;
  data.info.name = std::filesystem::path(path).filename().string();
  std::error_code ec;
  const uint64_t file_size = std::filesystem::file_size(path, ec);
  if (ec) throw UserError(where, "cannot read '" + path + "': " + ec.message());
  // Shape and memory first: absurd dims are reported with what they would need.
  const uint64_t expected =
      layout.header_bytes + checked_volume_bytes(layout.dims, layout.spacing, layout.type, where);
  if (file_size != expected) {
    const std::string needed =
        layout.header_bytes == 0
            ? expected_size_text(layout.dims, layout.type)
            : "header " + std::to_string(layout.header_bytes) + " B + " +
                  expected_size_text(layout.dims, layout.type) + ", " +
                  std::to_string(expected) + " bytes in all";
    throw UserError(where, "'" + path + "' holds " + std::to_string(file_size) +
                               " bytes, but dims and type need " + needed +
                               (file_size > expected ? " (is there a header? set header=)" : ""));
  }
  data.bytes = allocate_voxels(layout.dims, layout.spacing, layout.type, where);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw UserError(where, "cannot open '" + path + "'");
  in.seekg(std::streamoff(layout.header_bytes));
  read_exact(in, data.bytes.data(), data.bytes.size(), "'" + path + "'", where);
  if (layout.big_endian == host_is_little_endian())
    swap_bytes(data.bytes.data(), size_t(data.info.voxel_count()), scalar_size(layout.type));
  return data;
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
