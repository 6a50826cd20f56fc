#include "kernel/data/io/inv3.h"

#include <archive.h>
#include <archive_entry.h>

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <map>
#include <memory>

#include <pugixml.hpp>

#include "kernel/util/xml.h"

namespace sortlast {

namespace {

namespace fs = std::filesystem;

struct ArchiveCloser {
  void operator()(archive* a) const { archive_read_free(a); }
};
using ArchivePtr = std::unique_ptr<archive, ArchiveCloser>;

// libarchive's message for the last error, or a fallback: archive_error_string returns null when
// no message was set (e.g. opening an empty file), and a null char* must not reach a std::string.
std::string error_text(archive* a) {
  const char* text = archive_error_string(a);
  return text ? text : "unknown libarchive error";
}

ArchivePtr open_archive(const std::string& path, const SourceLocation& where) {
  ArchivePtr a(archive_read_new());
  if (!a) throw UserError(where, "libarchive: out of memory");
  archive_read_support_filter_all(a.get());
  // Tar only, as InVesalius writes: libarchive's other formats include mtree, whose entries name
  // files on disk that libarchive would then read (any path, e.g. /dev/zero as matrix.dat), and
  // formats whose entries may have no size to check before allocating.
  archive_read_support_format_tar(a.get());
  if (archive_read_open_filename(a.get(), path.c_str(), 1 << 16) != ARCHIVE_OK)
    throw UserError(where, "cannot open '" + path + "' as an InVesalius project (a gzip tar): " +
                               error_text(a.get()));
  return a;
}

std::string base_name(const char* entry_path) {
  return entry_path ? fs::path(entry_path).filename().string() : std::string();
}

// Reads the current entry's data into out (exactly `size` bytes expected when size >= 0).
void read_entry(archive* a, std::byte* out, size_t size, const std::string& what,
                const SourceLocation& where) {
  size_t done = 0;
  while (done < size) {
    const la_ssize_t got = archive_read_data(a, out + done, size - done);
    if (got < 0)
      throw UserError(where, what + ": " + error_text(a) +
                                 " (truncated or corrupt project file?)");
    if (got == 0)
      throw UserError(where, what + " ends after " + std::to_string(done) + " of " +
                                 std::to_string(size) + " bytes (truncated project file?)");
    done += size_t(got);
  }
}

std::string read_entry_text(archive* a, archive_entry* e, const std::string& what,
                            const SourceLocation& where) {
  const la_int64_t size = archive_entry_size(e);
  if (size < 0 || size > (1 << 24))
    throw UserError(where, what + " has an implausible size " + std::to_string(size));
  std::string text(size_t(size), '\0');
  read_entry(a, reinterpret_cast<std::byte*>(text.data()), text.size(), what, where);
  return text;
}

// The value node following <key>name</key> in a plist <dict>, or null.
pugi::xml_node dict_value(const pugi::xml_node& dict, const char* name) {
  for (pugi::xml_node k = dict.child("key"); k; k = k.next_sibling("key"))
    if (std::strcmp(k.child_value(), name) == 0) {
      pugi::xml_node v = k.next_sibling();
      while (v && v.type() != pugi::node_element) v = v.next_sibling();
      return v;
    }
  return {};
}

std::vector<double> plist_numbers(const pugi::xml_node& array, const SourceLocation& where) {
  std::vector<double> out;
  for (pugi::xml_node c = array.first_child(); c; c = c.next_sibling()) {
    if (c.type() != pugi::node_element) continue;
    if (std::strcmp(c.name(), "integer") != 0 && std::strcmp(c.name(), "real") != 0)
      throw UserError(where, std::string("expected numbers, found <") + c.name() + ">");
    out.push_back(parse_number(c.child_value(), where));
  }
  return out;
}

struct Plist {
  Index3 dims{0, 0, 0};
  std::array<double, 3> spacing{1, 1, 1};
  ScalarType type = ScalarType::Int16;
  std::string matrix_name = "matrix.dat";
  std::optional<ValueWindow> range;
};

Plist parse_main_plist(const std::string& text, const std::string& path) {
  const SourceLocation where{path, 0, "main.plist"};
  pugi::xml_document doc;
  const pugi::xml_parse_result r = doc.load_buffer(text.data(), text.size());
  if (!r) throw UserError(where, std::string("malformed plist: ") + r.description());
  const pugi::xml_node root = doc.child("plist").child("dict");
  if (!root) throw UserError(where, "no <plist><dict> at the top");
  const pugi::xml_node matrix = dict_value(root, "matrix");
  if (!matrix || std::strcmp(matrix.name(), "dict") != 0)
    throw UserError(SourceLocation{path, 0, "main.plist matrix"}, "no 'matrix' dict");
  Plist p;
  const SourceLocation shape_where{path, 0, "main.plist matrix.shape"};
  const std::vector<double> shape = plist_numbers(dict_value(matrix, "shape"), shape_where);
  if (shape.size() != 3)
    throw UserError(shape_where, "expected 3 numbers [nz, ny, nx], got " +
                                     std::to_string(shape.size()));
  // numpy order [nz, ny, nx] -> (x, y, z).
  for (int a = 0; a < 3; ++a) {
    const double n = shape[size_t(2 - a)];
    // Refused before the conversion, which is undefined beyond int64's range (and would
    // silently truncate a fraction); whether the whole number is a usable size is judged later.
    if (!(n == std::floor(n) && std::fabs(n) < 9.0e18)) {
      char shown[32];
      std::snprintf(shown, sizeof shown, "%g", n);
      throw UserError(shape_where, std::string("shape entry ") + shown +
                                       " is not a voxel count (a whole number below 2^63)");
    }
    p.dims[a] = int64_t(n);
  }

  const SourceLocation dtype_where{path, 0, "main.plist matrix.dtype"};
  const std::string dtype = dict_value(matrix, "dtype").child_value();
  static const std::map<std::string, ScalarType> kTypes = {
      {"int16", ScalarType::Int16},     {"<i2", ScalarType::Int16},
      {"uint16", ScalarType::UInt16},   {"<u2", ScalarType::UInt16},
      {"uint8", ScalarType::UInt8},     {"|u1", ScalarType::UInt8},
      {"float32", ScalarType::Float32}, {"<f4", ScalarType::Float32}};
  auto it = kTypes.find(dtype);
  if (it == kTypes.end())
    throw UserError(dtype_where, "dtype '" + dtype + "' is not supported (int16, uint16, uint8, "
                                                     "float32)");
  p.type = it->second;
  if (pugi::xml_node fn = dict_value(matrix, "filename")) p.matrix_name = fn.child_value();

  const SourceLocation spacing_where{path, 0, "main.plist spacing"};
  if (pugi::xml_node sp = dict_value(root, "spacing")) {
    const std::vector<double> s = plist_numbers(sp, spacing_where);
    if (s.size() != 3)
      throw UserError(spacing_where, "expected 3 numbers, got " + std::to_string(s.size()));
    p.spacing = {s[0], s[1], s[2]};  // VTK order (x, y, z)
  }
  if (pugi::xml_node sr = dict_value(root, "scalar_range")) {
    const std::vector<double> s = plist_numbers(sr, SourceLocation{path, 0, "main.plist scalar_range"});
    if (s.size() == 2 && s[1] > s[0]) p.range = ValueWindow{s[0], s[1]};
  }
  return p;
}

}  // namespace

VolumeData read_inv3(const std::string& path, const SourceLocation& where) {
  if (!fs::exists(path)) throw UserError(where, "'" + path + "' does not exist");
  std::optional<Plist> plist;
  VolumeData data;
  data.info.name = fs::path(path).filename().string();
  bool have_matrix = false;
  // main.plist comes first in InVesalius' archives; when the matrix comes first (or has another
  // name than the default) a second pass reads it.
  for (int pass = 0; pass < 2 && !have_matrix; ++pass) {
    if (pass == 1 && !plist) break;
    ArchivePtr a = open_archive(path, where);
    archive_entry* e = nullptr;
    int rc;
    while ((rc = archive_read_next_header(a.get(), &e)) == ARCHIVE_OK) {
      const std::string name = base_name(archive_entry_pathname(e));
      if (!plist && name == "main.plist") {
        plist = parse_main_plist(read_entry_text(a.get(), e, "main.plist", where), path);
      } else if (plist && name == plist->matrix_name) {
        const SourceLocation mw{path, 0, "main.plist matrix.shape"};
        const size_t bytes = checked_volume_bytes(plist->dims, plist->spacing, plist->type, mw);
        const la_int64_t size = archive_entry_size(e);
        if (uint64_t(size) != bytes)
          throw UserError(mw, name + " holds " + std::to_string(size) +
                                  " bytes, but the plist's shape and dtype need " +
                                  expected_size_text(plist->dims, plist->type));
        data.bytes = allocate_voxels(plist->dims, plist->spacing, plist->type, mw);
        read_entry(a.get(), data.bytes.data(), bytes, name, where);
        have_matrix = true;
        break;
      }
    }
    if (rc != ARCHIVE_OK && rc != ARCHIVE_EOF)
      throw UserError(where, "'" + path + "': " + error_text(a.get()) +
                                 " (truncated or corrupt project file?)");
  }
  if (!plist) throw UserError(where, "'" + path + "' holds no main.plist: not an InVesalius 3 project");
  if (!have_matrix)
    throw UserError(where, "'" + path + "' holds no " + plist->matrix_name);
  data.info.dims = plist->dims;
  data.info.spacing = plist->spacing;
  data.info.type = plist->type;
  data.suggested_window = plist->range;
  if (!host_is_little_endian())
    swap_bytes(data.bytes.data(), size_t(data.info.voxel_count()), scalar_size(data.info.type));
  return data;
}

}  // namespace sortlast
