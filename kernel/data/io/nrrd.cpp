#include "kernel/data/io/nrrd.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "kernel/data/io/gzip.h"
#include "kernel/util/xml.h"

namespace sortlast {

namespace {

namespace fs = std::filesystem;

struct Field {
  std::string value;
  int line = 0;
};

struct Header {
  std::string path;
  std::map<std::string, Field> fields;
  uint64_t data_offset = 0;  // attached: first byte after the blank line
  bool has_blank_line = false;

  SourceLocation where(const std::string& field) const {
    auto it = fields.find(field);
    return SourceLocation{path, it == fields.end() ? 0 : it->second.line, "nrrd " + field};
  }
  const Field* find(const std::string& field) const {
    auto it = fields.find(field);
    return it == fields.end() ? nullptr : &it->second;
  }
  const std::string& require(const std::string& field) const {
    const Field* f = find(field);
    if (!f) throw UserError(SourceLocation{path, 0, "nrrd header"}, "required field '" + field +
                                                                        ": ' is missing");
    return f->value;
  }
};

std::string trim(const std::string& s) {
  const size_t b = s.find_first_not_of(" \t\r");
  if (b == std::string::npos) return "";
  const size_t e = s.find_last_not_of(" \t\r");
  return s.substr(b, e - b + 1);
}

std::vector<std::string> words(const std::string& s) {
  std::istringstream in(s);
  std::vector<std::string> out;
  std::string w;
  while (in >> w) out.push_back(w);
  return out;
}

Header read_header(const std::string& path, const SourceLocation& where) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw UserError(where, "cannot open '" + path + "'");
  Header h;
  h.path = path;
  std::string line;
  // Check the magic before reading a line: a binary file may have no newline for gigabytes.
  char magic[8] = {};
  in.read(magic, 7);
  if (std::string(magic) != "NRRD000" || !std::getline(in, line))
    throw UserError(SourceLocation{path, 1, "nrrd magic"},
                    "not a NRRD file: the first line must be NRRD0001 ... NRRD0005");
  // A header is text of modest size; a binary file without a blank line must not be read whole.
  constexpr uint64_t kMaxHeader = 1 << 20;
  int line_no = 1;
  while (std::getline(in, line)) {
    ++line_no;
    if (in.tellg() >= 0 && uint64_t(in.tellg()) > kMaxHeader)
      throw UserError(SourceLocation{path, line_no, "nrrd header"},
                      "no blank line ends the header within its first 1 MiB");
    const std::string t = trim(line);
    // A header is text; a NUL would silently cut a value short where it reaches the C library
    // (a data file name, a number), making the reader act on something the file does not say.
    if (t.find('\0') != std::string::npos)
      throw UserError(SourceLocation{path, line_no, "nrrd header"},
                      "NUL byte in a header line (binary data before the blank line?)");
    if (t.empty()) {
      h.has_blank_line = true;
      h.data_offset = uint64_t(in.tellg());
      break;
    }
    if (t[0] == '#') continue;
    if (t.find(":=") != std::string::npos && t.find(":=") < t.find(": ")) continue;  // key/value
    const size_t colon = t.find(": ");
    if (colon == std::string::npos)
      throw UserError(SourceLocation{path, line_no, "nrrd header"},
                      "malformed header line '" + t + "' (expected 'field: value')");
    std::string name = t.substr(0, colon);
    if (name == "datafile") name = "data file";
    if (name == "centerings") name = "centers";
    if (name == "lineskip") name = "line skip";
    if (name == "byteskip") name = "byte skip";
    if (h.fields.count(name))
      throw UserError(SourceLocation{path, line_no, "nrrd " + name}, "field given twice");
    h.fields[name] = Field{trim(t.substr(colon + 2)), line_no};
  }
  return h;
}

ScalarType nrrd_type(const Header& h) {
  const std::string t = h.require("type");
  static const std::map<std::string, ScalarType> kTypes = {
      {"uchar", ScalarType::UInt8},           {"unsigned char", ScalarType::UInt8},
      {"uint8", ScalarType::UInt8},           {"uint8_t", ScalarType::UInt8},
      {"short", ScalarType::Int16},           {"short int", ScalarType::Int16},
      {"signed short", ScalarType::Int16},    {"signed short int", ScalarType::Int16},
      {"int16", ScalarType::Int16},           {"int16_t", ScalarType::Int16},
      {"ushort", ScalarType::UInt16},         {"unsigned short", ScalarType::UInt16},
      {"unsigned short int", ScalarType::UInt16}, {"uint16", ScalarType::UInt16},
      {"uint16_t", ScalarType::UInt16},       {"float", ScalarType::Float32},
  };
  auto it = kTypes.find(t);
  if (it == kTypes.end())
    throw UserError(h.where("type"), "NRRD type '" + t +
                                         "' is not supported (sortlast reads uint8, int16, "
                                         "uint16 and float, with their aliases)");
  return it->second;
}

std::array<double, 3> nrrd_spacing(const Header& h) {
  std::array<double, 3> s{1, 1, 1};
  if (const Field* f = h.find("space directions")) {
    // "(a,b,c) (d,e,f) (g,h,i)": one vector per axis; "none" for non-spatial axes.
    std::vector<std::string> vecs;
    std::string v = f->value;
    size_t pos = 0;
    while (pos < v.size()) {
      while (pos < v.size() && std::isspace(static_cast<unsigned char>(v[pos]))) ++pos;
      if (pos >= v.size()) break;
      if (v[pos] == '(') {
        const size_t close = v.find(')', pos);
        if (close == std::string::npos)
          throw UserError(h.where("space directions"), "unbalanced '(' in '" + v + "'");
        vecs.push_back(v.substr(pos + 1, close - pos - 1));
        pos = close + 1;
      } else {
        const size_t end = v.find_first_of(" \t", pos);
        vecs.push_back(v.substr(pos, end == std::string::npos ? std::string::npos : end - pos));
        pos = end == std::string::npos ? v.size() : end;
      }
    }
    if (vecs.size() != 3)
      throw UserError(h.where("space directions"),
                      "expected 3 direction vectors, got " + std::to_string(vecs.size()));
    for (int a = 0; a < 3; ++a) {
      if (vecs[a] == "none")
        throw UserError(h.where("space directions"), "axis " + std::to_string(a) +
                                                         " has no direction; all three axes "
                                                         "must be spatial");
      std::string comps = vecs[a];
      for (char& c : comps)
        if (c == ',') c = ' ';
      double len2 = 0;
      int count = 0;
      for (const std::string& w : words(comps)) {
        const double x = parse_number(w, h.where("space directions"));
        len2 += x * x;
        ++count;
      }
      if (count == 0 || len2 <= 0)
        throw UserError(h.where("space directions"),
                        "direction '(" + vecs[a] + ")' has zero length");
      s[a] = std::sqrt(len2);
    }
  } else if (const Field* sp = h.find("spacings")) {
    const std::vector<std::string> w = words(sp->value);
    if (w.size() != 3)
      throw UserError(h.where("spacings"), "expected 3 spacings, got " + std::to_string(w.size()));
    for (int a = 0; a < 3; ++a) {
      if (w[a] == "nan" || w[a] == "NaN") continue;  // unknown: keep 1 mm
      s[a] = std::fabs(parse_number(w[a], h.where("spacings")));
    }
  }
  return s;
}

// dimension, sizes and spacing into `info`.
void read_geometry(const Header& h, VolumeInfo& info) {
  const std::string dim_text = h.require("dimension");
  const int64_t dimension = parse_integer(dim_text, h.where("dimension"));
  if (dimension != 3)
    throw UserError(h.where("dimension"), "sortlast reads 3-D scalar volumes; dimension is " +
                                              dim_text);
  const std::vector<std::string> sizes = words(h.require("sizes"));
  if (sizes.size() != 3)
    throw UserError(h.where("sizes"), "expected 3 sizes, got " + std::to_string(sizes.size()));
  for (int a = 0; a < 3; ++a) info.dims[a] = parse_integer(sizes[a], h.where("sizes"));
  info.spacing = nrrd_spacing(h);
}

// The encoding by its canonical name, "raw" or "gzip" (the others are refused at the field).
std::string read_encoding(const Header& h) {
  std::string encoding = h.require("encoding");
  if (encoding == "gz") encoding = "gzip";
  if (encoding == "txt" || encoding == "text") encoding = "ascii";
  if (encoding == "bz2") encoding = "bzip2";
  if (encoding == "ascii" || encoding == "hex" || encoding == "bzip2")
    throw UserError(h.where("encoding"), "NRRD encoding '" + encoding +
                                             "' is not supported (sortlast reads raw and gzip)");
  if (encoding != "raw" && encoding != "gzip")
    throw UserError(h.where("encoding"), "unknown NRRD encoding '" + encoding +
                                             "' (NRRD defines raw, ascii, hex, gzip and bzip2; "
                                             "sortlast reads raw and gzip)");
  return encoding;
}

// Whether the data are big-endian; the field is required for types wider than a byte.
bool read_big_endian(const Header& h, const std::string& path, ScalarType type) {
  if (const Field* e = h.find("endian")) {
    if (e->value == "big") return true;
    if (e->value != "little")
      throw UserError(h.where("endian"), "'" + e->value + "' is not 'little' or 'big'");
    return false;
  }
  if (scalar_size(type) > 1)
    throw UserError(SourceLocation{path, 0, "nrrd header"},
                    "field 'endian: ' is required for " + to_string(type) + " data");
  return false;
}

// byte skip (>= 0, or -1 with raw encoding: the data are the file's last bytes); line skip
// must be 0.
int64_t read_byte_skip(const Header& h, const std::string& encoding) {
  if (const Field* ls = h.find("line skip"))
    if (parse_integer(ls->value, h.where("line skip")) != 0)
      throw UserError(h.where("line skip"), "line skip is not supported (use byte skip)");
  int64_t byte_skip = 0;
  if (const Field* bs = h.find("byte skip")) {
    byte_skip = parse_integer(bs->value, h.where("byte skip"));
    if (byte_skip < -1 || (byte_skip == -1 && encoding != "raw"))
      throw UserError(h.where("byte skip"), "byte skip must be >= 0 (or -1 with raw encoding)");
  }
  return byte_skip;
}

// Where the data live: the header's own file after its blank line, or a detached data file.
struct DataPlace {
  std::string path;
  uint64_t offset = 0;  // bytes before the (encoded) data in `path`
  SourceLocation where;
};

DataPlace data_place(const Header& h, const std::string& path) {
  DataPlace place{path, h.data_offset, h.where("data file")};
  if (const Field* df = h.find("data file")) {
    const std::string name = df->value;
    if (name.rfind("LIST", 0) == 0 || name.find('%') != std::string::npos)
      throw UserError(place.where, "multi-file NRRD data ('" + name + "') is not supported");
    fs::path p(name);
    if (p.is_relative()) p = fs::path(path).parent_path() / p;
    place.path = p.string();
    place.offset = 0;
    return place;
  }
  if (!h.has_blank_line)
    throw UserError(SourceLocation{path, 0, "nrrd header"},
                    "no blank line after the header and no 'data file:' field: where is the "
                    "data?");
  place.where = SourceLocation{path, 0, "nrrd data"};
  return place;
}

// The raw data: exactly `bytes` after the byte skip (or the file's last `bytes` for -1).
void read_raw_data(const Header& h, const DataPlace& place, int64_t byte_skip, size_t bytes,
                   VolumeData& data) {
  const std::string needed = expected_size_text(data.info.dims, data.info.type);
  std::error_code ec;
  const uint64_t file_size = fs::file_size(place.path, ec);
  if (ec) throw UserError(place.where, "cannot read '" + place.path + "': " + ec.message());
  uint64_t offset = place.offset;
  if (byte_skip == -1) {
    if (file_size < offset + bytes)
      throw UserError(place.where, "'" + place.path + "' holds " + std::to_string(file_size) +
                                       " bytes, fewer than the " + needed);
    offset = file_size - bytes;
  } else {
    offset += uint64_t(byte_skip);
    if (file_size < offset || file_size - offset != bytes)
      throw UserError(place.where, "the data in '" + place.path + "' is " +
                                       std::to_string(file_size < offset ? 0 : file_size - offset) +
                                       " bytes, but the header's sizes and type need " + needed);
  }
  data.bytes =
      allocate_voxels(data.info.dims, data.info.spacing, data.info.type, h.where("sizes"));
  std::ifstream in(place.path, std::ios::binary);
  if (!in) throw UserError(place.where, "cannot open '" + place.path + "'");
  in.seekg(std::streamoff(offset));
  read_exact(in, data.bytes.data(), bytes, "'" + place.path + "'", place.where);
}

// The gzip data: after the byte skip, exactly `bytes` decompressed and nothing more.
void read_gzip_data(const Header& h, const DataPlace& place, int64_t byte_skip, size_t bytes,
                    VolumeData& data) {
  const std::string needed = expected_size_text(data.info.dims, data.info.type);
  // Opened first: a missing data file is reported as such (at its field), not as sizes.
  GzFile gz(place.path, place.offset, place.where);
  const uint64_t skipped = uint64_t(std::max<int64_t>(byte_skip, 0));
  check_gzip_can_hold(place.path, place.offset, skipped + bytes, "the header's sizes and type",
                      h.where("sizes"));
  data.bytes =
      allocate_voxels(data.info.dims, data.info.spacing, data.info.type, h.where("sizes"));
  if (byte_skip > 0) gz.skip(uint64_t(byte_skip), "the gzip data");
  gz.read_exact(data.bytes.data(), bytes, "the gzip data (header needs " + needed + ")");
  const uint64_t extra = gz.count_rest();
  if (extra)
    throw UserError(place.where, "the gzip data in '" + place.path + "' decompresses to " +
                                     std::to_string(bytes + extra) +
                                     " bytes, but the header's sizes and type need " + needed);
}

}  // namespace

VolumeData read_nrrd(const std::string& path, const SourceLocation& where) {
  const Header h = read_header(path, where);
  VolumeData data;
  data.info.name = fs::path(path).filename().string();
  data.info.type = nrrd_type(h);
  read_geometry(h, data.info);
  const std::string encoding = read_encoding(h);
  const bool big_endian = read_big_endian(h, path, data.info.type);
  const int64_t byte_skip = read_byte_skip(h, encoding);
  const DataPlace place = data_place(h, path);
  const size_t bytes = checked_volume_bytes(data.info.dims, data.info.spacing, data.info.type,
                                            h.where("sizes"));
  if (encoding == "raw")
    read_raw_data(h, place, byte_skip, bytes, data);
  else
    read_gzip_data(h, place, byte_skip, bytes, data);
  if (big_endian == host_is_little_endian())
    swap_bytes(data.bytes.data(), size_t(data.info.voxel_count()), scalar_size(data.info.type));
  return data;
}

void write_nrrd(const std::string& path, const Volume& volume, const NrrdWriteOptions& options) {
  const SourceLocation where{path, 0, ""};
  const VolumeInfo& info = volume.info();
  const char* type = "float";
  switch (info.type) {
    case ScalarType::UInt8: type = "uint8"; break;
    case ScalarType::UInt16: type = "uint16"; break;
    case ScalarType::Int16: type = "int16"; break;
    case ScalarType::Float32: type = "float"; break;
  }
  std::ostringstream h;
  h.precision(17);
  h << "NRRD0004\n# written by sortlast\n"
    << "type: " << type << "\ndimension: 3\n"
    << "sizes: " << info.dims[0] << " " << info.dims[1] << " " << info.dims[2] << "\n"
    << "spacings: " << info.spacing[0] << " " << info.spacing[1] << " " << info.spacing[2] << "\n";
  if (scalar_size(info.type) > 1) h << "endian: " << (options.big_endian ? "big" : "little") << "\n";
  h << "encoding: " << (options.gzip ? "gzip" : "raw") << "\n";
  fs::path data_path(path);
  if (options.detached) {
    const std::string name =
        fs::path(path).stem().string() + (options.gzip ? ".raw.gz" : ".raw");
    data_path = fs::path(path).parent_path() / name;
    h << "data file: " << name << "\n";
  } else {
    h << "\n";
  }
  {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    if (!out) throw UserError(where, "cannot create file");
    const std::string text = h.str();
    out.write(text.data(), std::streamsize(text.size()));
    if (!out) throw UserError(where, "writing failed");
  }
  std::vector<std::byte> swapped;
  const std::byte* bytes = volume.bytes();
  if (options.big_endian == host_is_little_endian() && scalar_size(info.type) > 1) {
    swapped.assign(volume.bytes(), volume.bytes() + volume.byte_size());
    swap_bytes(swapped.data(), size_t(info.voxel_count()), scalar_size(info.type));
    bytes = swapped.data();
  }
  if (options.gzip) {
    // Attached gzip data follows the header in the same file: append a gzip stream to it.
    GzFile gz(data_path.string(), options.detached ? "wb" : "ab", where);
    gz.write_all(bytes, volume.byte_size());
    gz.close();
  } else {
    std::ofstream out(data_path, std::ios::binary |
                                     (options.detached ? std::ios::trunc : std::ios::app));
    if (!out) throw UserError(where, "cannot create '" + data_path.string() + "'");
    out.write(reinterpret_cast<const char*>(bytes), std::streamsize(volume.byte_size()));
    out.close();
    if (!out) throw UserError(where, "writing failed (disk full?)");
  }
}

}  // namespace sortlast
