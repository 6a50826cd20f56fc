#include "kernel/data/dataset.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <sstream>

#include "kernel/data/generators/beetle.h"
#include "kernel/data/generators/procedural.h"
#include "kernel/data/generators/supernova.h"
#include "kernel/data/io/dat.h"
#include "kernel/data/io/inv3.h"
#include "kernel/data/io/dicom.h"
#include "kernel/data/io/nifti.h"
#include "kernel/data/io/nrrd.h"
#include "kernel/data/io/raw.h"
#include "kernel/render/brick.h"

namespace sortlast {

namespace {

namespace fs = std::filesystem;

const std::vector<std::string> kNames = {"head-ct", "head-ct-256"};
const std::vector<std::string> kGenerators = {"supernova", "beetle"};
const std::vector<std::string> kFormats = {"auto", "raw",  "nrrd",  "nifti",
                                           "dat",  "inv3", "dicom"};

bool contains(const std::vector<std::string>& list, const std::string& s) {
  return std::find(list.begin(), list.end(), s) != list.end();
}

std::string join(const std::vector<std::string>& list, const std::string& sep = ", ") {
  std::string out;
  for (const std::string& s : list) out += (out.empty() ? "" : sep) + s;
  return out;
}

std::string one_of(const std::string& key, const std::string& value,
                   const std::vector<std::string>& choices, const SourceLocation& where) {
  if (contains(choices, value)) return value;
  throw UserError(where, "'" + value + "' is not a valid " + key + " (expected one of: " +
                             join(choices) + ")");
}

// Splits at whitespace and commas; with `x_too`, also at 'x' (so dims=256x256x108 works).
std::vector<std::string> tokens(const std::string& value, bool x_too) {
  std::vector<std::string> out;
  std::string cur;
  for (char c : value) {
    const bool sep = std::isspace(static_cast<unsigned char>(c)) || c == ',' || (x_too && c == 'x');
    if (sep) {
      if (!cur.empty()) out.push_back(cur);
      cur.clear();
    } else {
      cur += c;
    }
  }
  if (!cur.empty()) out.push_back(cur);
  return out;
}

// One integer (a cube) or three, each >= min_value.
Index3 parse_int3(const std::string& value, const SourceLocation& where, int64_t min_value,
                  bool allow_one) {
  const std::vector<std::string> t = tokens(value, true);
  if (!(t.size() == 3 || (allow_one && t.size() == 1)))
    throw UserError(where, "expected " + std::string(allow_one ? "one or three" : "three") +
                               " integers, got '" + value + "'");
  Index3 out{};
  for (int a = 0; a < 3; ++a) {
    out[a] = parse_integer(t[t.size() == 1 ? 0 : size_t(a)], where);
    if (out[a] < min_value)
      throw UserError(where, std::string("dimension ") + "xyz"[a] + " is " +
                                 std::to_string(out[a]) + "; it must be >= " +
                                 std::to_string(min_value));
  }
  return out;
}

std::vector<double> parse_numbers(const std::string& value, const SourceLocation& where) {
  std::vector<double> out;
  for (const std::string& t : tokens(value, false)) out.push_back(parse_number(t, where));
  return out;
}

bool parse_bool(const std::string& v, const SourceLocation& where) {
  if (v == "on" || v == "true" || v == "1" || v == "yes") return true;
  if (v == "off" || v == "false" || v == "0" || v == "no") return false;
  throw UserError(where, "'" + v + "' is not a boolean (use on/off)");
}

ScalarType parse_type(const std::string& v, const SourceLocation& where) {
  if (v == "uchar" || v == "u8") return ScalarType::UInt8;
  if (v == "ushort" || v == "u16") return ScalarType::UInt16;
  if (v == "short" || v == "i16") return ScalarType::Int16;
  if (v == "float" || v == "f32") return ScalarType::Float32;
  return parse_scalar_type(v, where);
}

void set_kind(DatasetSpec& spec, DatasetSpec::Kind kind, const SourceLocation& where) {
  if (spec.kind != DatasetSpec::Kind::Unset)
    throw UserError(where, "the dataset is already given (as '" + spec.label() +
                               "'); use only one of name=, file= and generator=");
  spec.kind = kind;
}

std::string lower(std::string s) {
  for (char& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

void forbid(const DatasetSpec& spec, const std::vector<std::string>& keys, const std::string& why) {
  for (const std::string& k : keys)
    if (spec.given.count(k)) throw UserError(spec.where(k), "'" + k + "' " + why);
}

RawLayout raw_layout(const DatasetSpec& spec) {
  RawLayout layout;
  layout.dims = *spec.dims;
  layout.type = *spec.type;
  layout.big_endian = spec.big_endian;
  layout.header_bytes = spec.header_bytes;
  layout.spacing = spec.spacing.value_or(std::array<double, 3>{1, 1, 1});
  return layout;
}

SourceLocation raw_where(const DatasetSpec& spec) {
  return spec.given.count("dims") ? spec.where("dims") : spec.where("file");
}

// A file that exists and is not a directory (UserError at file= otherwise).
void check_regular_file(const DatasetSpec& spec) {
  const SourceLocation where = spec.where("file");
  if (!fs::exists(spec.file)) throw UserError(where, "'" + spec.file + "' does not exist");
  if (fs::is_directory(spec.file)) throw UserError(where, "'" + spec.file + "' is a directory");
}

// Streamed bricks over a raw file: regions read from the file, never the whole volume.
std::unique_ptr<VolumeSource> open_raw_stream(const DatasetSpec& spec) {
  check_regular_file(spec);
  const ValueWindow* window = spec.window ? &*spec.window : nullptr;
  return std::make_unique<RawFileSource>(spec.file, raw_layout(spec), window,
                                         spec.allow_nonfinite, raw_where(spec));
}

VolumeData load_file(const DatasetSpec& spec) {
  if (spec.kind == DatasetSpec::Kind::Named) {
    const SourceLocation where = spec.where("name");
    if (!fs::exists(kHeadCtPath))
      throw UserError(where, std::string("'") + kHeadCtPath +
                                 "' is missing: install the Debian package invesalius-examples "
                                 "(bash bootstrap.sh does)");
    VolumeData data = read_inv3(kHeadCtPath, where);
    data.info.name = spec.name;
    return data;
  }
  const SourceLocation where = spec.where("file");
  if (!fs::exists(spec.file)) throw UserError(where, "'" + spec.file + "' does not exist");
  const std::string format = resolved_format(spec);
  // A directory is a DICOM series (format auto or dicom); a series is never a single file.
  if (format == "dicom") {
    if (!fs::is_directory(spec.file))
      throw UserError(where, "'" + spec.file + "' is not a directory (format=dicom reads a "
                                               "directory of slices)");
    return read_dicom_series(spec.file, where);
  }
  if (fs::is_directory(spec.file)) throw UserError(where, "'" + spec.file + "' is a directory");
  if (format == "raw") return read_raw(spec.file, raw_layout(spec), raw_where(spec));
  if (format == "nrrd") return read_nrrd(spec.file, where);
  if (format == "nifti") return read_nifti(spec.file, where);
  if (format == "dat") return read_dat(spec.file, where);
  if (format == "inv3") return read_inv3(spec.file, where);
  throw InternalError("unhandled format " + format);
}

// The beetle's fill=, checked against what its body plan (a function of the seed) allows.
std::optional<double> beetle_fill(const DatasetSpec& spec) {
  if (!spec.fill) return std::nullopt;
  const double most = BeetleSource::max_fill(spec.seed);
  if (*spec.fill > most) {
    char buf[256];
    std::snprintf(buf, sizeof buf, "fill %g stretches the insect out of the box: at seed %llu "
                  "it may span at most %.4f of the z edge (its own height is %.4f)",
                  *spec.fill, (unsigned long long)spec.seed, most,
                  BeetleSource::natural_fill(spec.seed));
    throw UserError(spec.where("fill"), buf);
  }
  return spec.fill;
}

std::unique_ptr<VolumeSource> open_generator(const DatasetSpec& spec, BrickStorage storage) {
  const bool nova = spec.generator == "supernova";
  const int64_t n = nova ? SupernovaSource::kDefaultSize : BeetleSource::kDefaultSize;
  Index3 dims = spec.size.value_or(Index3{n, n, n});
  std::array<double, 3> spacing = spec.spacing.value_or(std::array<double, 3>{1, 1, 1});
  SourceLocation where = spec.given.count("size") ? spec.where("size") : spec.where("generator");
  if (spec.resample) {
    // The field is continuous: "resampling" evaluates it on the new grid, same extent.
    for (int a = 0; a < 3; ++a)
      if (dims[a] > 1 && (*spec.resample)[a] > 1)
        spacing[a] = spacing[a] * double(dims[a] - 1) / double((*spec.resample)[a] - 1);
    dims = *spec.resample;
    where = spec.where("resample");
  }
  // Nothing is allocated here, but a resident render keeps at least 9 B per voxel of bricks
  // (octahedral16 gradients; 17 B with float32): refuse sizes that could never be rendered,
  // saying what they would need. The bricks themselves are checked as they are built
  // (BrickedVolume), with the scene's gradient encoding.
  const int fewest = brick_bytes_per_voxel(GradientEncoding::Octahedral16);
  if (storage == BrickStorage::Resident)
    check_memory(double(dims[0]) * double(dims[1]) * double(dims[2]) * fewest,
                 spec.generator + " " + dims_string(dims) + ": rendering it (" +
                     std::to_string(fewest) +
                     " B per voxel of bricks with render@gradient=octahedral16, 17 B with "
                     "float32; render@bricks=streamed holds only the bricks in flight)",
                 where);
  validate_volume_shape(dims, spacing, where);
  std::unique_ptr<ProceduralSource> source;
  if (nova)
    source = std::make_unique<SupernovaSource>(dims, spec.seed, spec.octaves, spacing);
  else
    source = std::make_unique<BeetleSource>(dims, spec.seed, spacing, beetle_fill(spec));
  if (spec.window) source->set_window(*spec.window, spec.where("window"));
  return source;
}

template <typename T>
void resample_typed(const T* src, const Index3& sd, T* dst, const Index3& dd) {
  // Per axis: the lower source index and the weight of the upper one, for every target index.
  std::array<std::vector<int64_t>, 3> i0;
  std::array<std::vector<float>, 3> w;
  for (int a = 0; a < 3; ++a) {
    i0[a].resize(size_t(dd[a]));
    w[a].resize(size_t(dd[a]));
    for (int64_t i = 0; i < dd[a]; ++i) {
      const double pos = dd[a] > 1 ? double(i) * double(sd[a] - 1) / double(dd[a] - 1)
                                   : 0.5 * double(sd[a] - 1);
      int64_t k = int64_t(std::floor(pos));
      k = std::clamp<int64_t>(k, 0, std::max<int64_t>(0, sd[a] - 2));
      i0[a][size_t(i)] = k;
      w[a][size_t(i)] = sd[a] > 1 ? float(pos - double(k)) : 0.0f;
    }
  }
  const int64_t sx = sd[0], sxy = sd[0] * sd[1];
  const int64_t step_x = sd[0] > 1 ? 1 : 0, step_y = sd[1] > 1 ? sx : 0, step_z = sd[2] > 1 ? sxy : 0;
  for (int64_t z = 0; z < dd[2]; ++z) {
    const float wz = w[2][size_t(z)];
    for (int64_t y = 0; y < dd[1]; ++y) {
      const float wy = w[1][size_t(y)];
      const T* base = src + i0[2][size_t(z)] * sxy + i0[1][size_t(y)] * sx;
      for (int64_t x = 0; x < dd[0]; ++x) {
        const float wx = w[0][size_t(x)];
        const T* p = base + i0[0][size_t(x)];
        const float c00 = float(p[0]) + wx * (float(p[step_x]) - float(p[0]));
        const float c10 = float(p[step_y]) + wx * (float(p[step_y + step_x]) - float(p[step_y]));
        const float c01 = float(p[step_z]) + wx * (float(p[step_z + step_x]) - float(p[step_z]));
        const float c11 = float(p[step_z + step_y]) +
                          wx * (float(p[step_z + step_y + step_x]) - float(p[step_z + step_y]));
        const float c0 = c00 + wy * (c10 - c00), c1 = c01 + wy * (c11 - c01);
        const float v = c0 + wz * (c1 - c0);
        if constexpr (std::is_integral_v<T>) {
          const float r = std::round(v);
          *dst++ = T(std::clamp(r, float(std::numeric_limits<T>::min()),
                                float(std::numeric_limits<T>::max())));
        } else {
          *dst++ = v;
        }
      }
    }
  }
}

}  // namespace

SourceLocation DatasetSpec::where(const std::string& key) const {
  auto it = given.find(key);
  if (it != given.end()) return it->second;
  SourceLocation w = origin;
  if (!key.empty()) w.field = w.field.empty() ? key : w.field + "@" + key;
  return w;
}

std::string DatasetSpec::label() const {
  switch (kind) {
    case Kind::Named: return name;
    case Kind::File: return file;
    case Kind::Generator: return generator;
    case Kind::Unset: break;
  }
  return "(no dataset)";
}

const std::vector<std::string>& dataset_keys() {
  static const std::vector<std::string> keys = {
      "name",    "file", "generator", "format",  "dims",   "type",     "endian",         "header",
      "spacing", "size", "seed",      "octaves", "fill",   "window",   "resample",
      "allow_nonfinite"};
  return keys;
}

const std::vector<std::string>& dataset_source_keys(const std::string& way) {
  static const std::vector<std::string> file = {"format", "dims", "type", "endian", "header"};
  static const std::vector<std::string> generator = {"size", "seed", "octaves", "fill"};
  static const std::vector<std::string> none;
  if (way == "file") return file;
  if (way == "generator") return generator;
  if (way == "name") return none;
  throw InternalError("dataset_source_keys: '" + way + "' is not name, file or generator");
}

void apply_dataset_option(DatasetSpec& spec, const std::string& key, const std::string& value,
                          const SourceLocation& where) {
  if (!contains(dataset_keys(), key))
    throw UserError(where, "unknown dataset key '" + key + "' (known: " + join(dataset_keys()) +
                               ")");
  if (spec.given.count(key)) throw UserError(where, "'" + key + "' is given twice");
  using Kind = DatasetSpec::Kind;
  if (key == "name") {
    set_kind(spec, Kind::Named, where);
    spec.name = one_of("dataset name", value, kNames, where);
  } else if (key == "file") {
    if (value.empty()) throw UserError(where, "file name is empty");
    set_kind(spec, Kind::File, where);
    spec.file = value;
  } else if (key == "generator") {
    set_kind(spec, Kind::Generator, where);
    spec.generator = one_of("generator", value, kGenerators, where);
  } else if (key == "format") {
    spec.format = one_of("format", value, kFormats, where);
  } else if (key == "dims") {
    spec.dims = parse_int3(value, where, 1, false);
  } else if (key == "type") {
    spec.type = parse_type(value, where);
  } else if (key == "endian") {
    spec.big_endian = one_of("endian", value, {"little", "big"}, where) == "big";
  } else if (key == "header") {
    const int64_t h = parse_integer(value, where);
    if (h < 0) throw UserError(where, "header bytes must be >= 0, got " + value);
    spec.header_bytes = uint64_t(h);
  } else if (key == "spacing") {
    const std::vector<double> s = parse_numbers(value, where);
    if (s.size() != 1 && s.size() != 3)
      throw UserError(where, "expected one or three spacings (mm), got '" + value + "'");
    std::array<double, 3> sp{};
    for (int a = 0; a < 3; ++a) {
      sp[a] = s[s.size() == 1 ? 0 : size_t(a)];
      if (!(sp[a] > 0)) throw UserError(where, "spacing must be > 0, got '" + value + "'");
    }
    spec.spacing = sp;
  } else if (key == "size") {
    spec.size = parse_int3(value, where, 1, true);
  } else if (key == "seed") {
    const int64_t s = parse_integer(value, where);
    if (s < 0) throw UserError(where, "seed must be >= 0, got " + value);
    spec.seed = uint64_t(s);
  } else if (key == "octaves") {
    const int64_t o = parse_integer(value, where);
    if (o < 1 || o > 8) throw UserError(where, "octaves must be 1 to 8, got " + value);
    spec.octaves = int(o);
  } else if (key == "fill") {
    const double f = parse_number(value, where);
    if (!(f > 0.0 && f <= 1.0))
      throw UserError(where, "fill is a fraction of the volume's z edge, in (0, 1]; got " + value);
    spec.fill = f;
  } else if (key == "window") {
    const std::vector<double> w = parse_numbers(value, where);
    if (w.size() != 2) throw UserError(where, "expected two numbers \"lo hi\", got '" + value + "'");
    if (!(w[1] > w[0])) throw UserError(where, "window needs lo < hi, got '" + value + "'");
    spec.window = ValueWindow{w[0], w[1]};
  } else if (key == "resample") {
    spec.resample = parse_int3(value, where, 1, true);
  } else if (key == "allow_nonfinite") {
    spec.allow_nonfinite = parse_bool(value, where);
  }
  spec.given[key] = where;
}

std::string resolved_format(const DatasetSpec& spec) {
  if (spec.format != "auto") return spec.format;
  if (fs::is_directory(spec.file)) return "dicom";
  const std::string f = lower(fs::path(spec.file).filename().string());
  if (ends_with(f, ".raw")) return "raw";
  if (ends_with(f, ".nrrd") || ends_with(f, ".nhdr")) return "nrrd";
  if (ends_with(f, ".nii") || ends_with(f, ".nii.gz")) return "nifti";
  if (ends_with(f, ".dat")) return "dat";
  if (ends_with(f, ".inv3")) return "inv3";
  // Any other name with a layout given by hand is a raw file.
  if (spec.given.count("dims") || spec.given.count("type")) return "raw";
  throw UserError(spec.where("file"), "cannot tell the format of '" + spec.file +
                                          "' from its extension; give format=raw|nrrd|nifti|"
                                          "dat|inv3|dicom (raw also needs dims= and type=)");
}

void validate_dataset_spec(const DatasetSpec& spec) {
  using Kind = DatasetSpec::Kind;
  const std::vector<std::string> raw_keys = {"dims", "type", "endian", "header"};
  const std::vector<std::string>& generator_keys = dataset_source_keys("generator");
  switch (spec.kind) {
    case Kind::Unset:
      throw UserError(spec.origin, "no dataset: give name= (" + join(kNames) + "), file= or "
                                   "generator= (" + join(kGenerators) + ")");
    case Kind::Named:
      forbid(spec, {"format"}, "applies only to file= datasets");
      forbid(spec, raw_keys, "applies only to raw files");
      forbid(spec, generator_keys, "applies only to generators");
      break;
    case Kind::File: {
      forbid(spec, generator_keys, "applies only to generators");
      const std::string format = resolved_format(spec);
      if (format != "raw") {
        forbid(spec, raw_keys, "applies only to format=raw (a " + format +
                                   " file describes its own layout)");
      } else {
        if (!spec.dims)
          throw UserError(spec.where("dims"), "a raw file needs dims=\"nx ny nz\"");
        if (!spec.type)
          throw UserError(spec.where("type"), "a raw file needs type=uint8|uint16|int16|float32");
      }
      break;
    }
    case Kind::Generator:
      forbid(spec, {"format"}, "applies only to file= datasets");
      forbid(spec, raw_keys, "applies only to raw files");
      if (spec.generator != "supernova") forbid(spec, {"octaves"}, "applies only to supernova");
      if (spec.generator != "beetle") forbid(spec, {"fill"}, "applies only to beetle");
      break;
  }
}

DatasetSpec dataset_from_xml(const XmlElement& element) {
  DatasetSpec spec;
  spec.origin = element.where();
  for (const std::string& key : dataset_keys()) {
    if (!element.has(key)) continue;
    std::string value = element.string(key);
    if (key == "file") {
      // Scenes name their data relative to themselves, so they work from any directory.
      const std::string xml_path = element.where().file;
      fs::path p(value);
      if (p.is_relative() && !xml_path.empty() && xml_path[0] != '<')
        value = (fs::path(xml_path).parent_path() / p).lexically_normal().string();
    }
    apply_dataset_option(spec, key, value, element.where(key));
  }
  validate_dataset_spec(spec);
  return spec;
}

DatasetSpec dataset_from_options(const std::string& dataset,
                                 const std::vector<std::string>& key_equals_value) {
  DatasetSpec spec;
  spec.origin = SourceLocation{"<command line>", 0, ""};
  const SourceLocation dw{"<command line>", 0, "dataset"};
  if (contains(kNames, dataset))
    apply_dataset_option(spec, "name", dataset, dw);
  else if (contains(kGenerators, dataset))
    apply_dataset_option(spec, "generator", dataset, dw);
  else
    apply_dataset_option(spec, "file", dataset, dw);
  for (const std::string& kv : key_equals_value) {
    const size_t eq = kv.find('=');
    if (eq == std::string::npos || eq == 0)
      throw UserError(SourceLocation{"<command line>", 0, kv},
                      "expected key=value, got '" + kv + "'");
    const std::string key = kv.substr(0, eq);
    apply_dataset_option(spec, key, kv.substr(eq + 1), SourceLocation{"<command line>", 0, key});
  }
  validate_dataset_spec(spec);
  return spec;
}

VolumeData resample_volume_data(const VolumeData& data, const Index3& dims,
                                const SourceLocation& where) {
  VolumeData out;
  out.info = data.info;
  out.suggested_window = data.suggested_window;
  out.info.dims = dims;
  for (int a = 0; a < 3; ++a)
    if (dims[a] > 1 && data.info.dims[a] > 1)
      out.info.spacing[a] = data.info.spacing[a] * double(data.info.dims[a] - 1) /
                            double(dims[a] - 1);
  out.bytes = allocate_voxels(dims, out.info.spacing, data.info.type, where);
  const Index3& sd = data.info.dims;
  with_scalar_type(data.info.type, [&]<class T>(T) {
    resample_typed(reinterpret_cast<const T*>(data.bytes.data()), sd,
                   reinterpret_cast<T*>(out.bytes.data()), dims);
  });
  return out;
}

std::unique_ptr<VolumeSource> open_dataset(const DatasetSpec& spec, BrickStorage storage) {
  validate_dataset_spec(spec);
  if (spec.kind == DatasetSpec::Kind::Generator) return open_generator(spec, storage);
  if (storage == BrickStorage::Streamed && spec.kind == DatasetSpec::Kind::File &&
      resolved_format(spec) == "raw" && !spec.resample)
    return open_raw_stream(spec);
  VolumeData data = load_file(spec);
  const SourceLocation where =
      spec.kind == DatasetSpec::Kind::Named ? spec.where("name") : spec.where("file");
  if (spec.spacing) {
    data.info.spacing = *spec.spacing;
    validate_volume_shape(data.info.dims, data.info.spacing, spec.where("spacing"));
  }
  const int64_t replaced = check_finite(data, spec.allow_nonfinite, where);
  std::optional<Index3> target = spec.resample;
  if (!target && spec.kind == DatasetSpec::Kind::Named && spec.name == "head-ct-256")
    target = Index3{256, 256, 256};
  if (target && *target != data.info.dims) {
    const std::string from = dims_string(data.info.dims);
    data = resample_volume_data(data, *target,
                                spec.given.count("resample") ? spec.where("resample") : where);
    if (spec.kind == DatasetSpec::Kind::File || spec.given.count("resample"))
      data.info.name += " (resampled from " + from + ")";
  }
  if (replaced)
    data.info.name += " (" + std::to_string(replaced) + " non-finite voxels replaced)";
  const ValueWindow* window = spec.window ? &*spec.window
                                          : (data.suggested_window ? &*data.suggested_window
                                                                   : nullptr);
  return std::make_unique<Volume>(data.info, std::move(data.bytes), window);
}

std::string describe_dataset(const VolumeSource& source, int brick_size,
                             GradientEncoding gradient) {
  const VolumeInfo& info = source.info();
  std::ostringstream out;
  char buf[256];
  out << "dataset      " << info.name << "\n";
  std::snprintf(buf, sizeof buf, "dims         %lld x %lld x %lld voxels (%.2f M voxels)\n",
                (long long)info.dims[0], (long long)info.dims[1], (long long)info.dims[2],
                double(info.voxel_count()) / 1e6);
  out << buf;
  const double bytes = double(info.voxel_count()) * double(scalar_size(info.type));
  out << "type         " << to_string(info.type) << " (" << scalar_size(info.type)
      << " B per voxel; ";
  if (dynamic_cast<const ProceduralSource*>(&source))
    out << "procedural: generated on demand, " << format_bytes(bytes) << " if stored)\n";
  else
    out << format_bytes(bytes) << " in memory)\n";
  const std::array<double, 3> ext = info.extent_mm();
  std::snprintf(buf, sizeof buf, "spacing      %.6g x %.6g x %.6g mm (extent %.1f x %.1f x %.1f mm)\n",
                info.spacing[0], info.spacing[1], info.spacing[2], ext[0], ext[1], ext[2]);
  out << buf;
  std::snprintf(buf, sizeof buf, "value range  %.6g .. %.6g%s\n", info.value_min, info.value_max,
                dynamic_cast<const ProceduralSource*>(&source) ? " (documented bounds)" : "");
  out << buf;
  std::snprintf(buf, sizeof buf, "window       %.6g .. %.6g\n", info.window.lo, info.window.hi);
  out << buf;
  const BrickMemoryEstimate e = estimate_brick_memory(info.dims, brick_size, 1, gradient);
  std::snprintf(buf, sizeof buf, "bricks       %lld x %lld x %lld = %lld at brick size %d\n",
                (long long)e.counts[0], (long long)e.counts[1], (long long)e.counts[2],
                (long long)e.bricks, brick_size);
  out << buf;
  std::snprintf(buf, sizeof buf,
                "render       %s for all bricks (%d B per stored voxel incl. 1-voxel ghosts, "
                "%.1f B per volume voxel, %s gradients)\n",
                format_bytes(e.bytes).c_str(), e.bytes_per_stored_voxel, e.bytes_per_voxel,
                to_string(gradient).c_str());
  out << buf;
  const uint64_t mem = machine_memory_bytes();
  if (mem) {
    out << "machine      " << format_bytes(double(mem)) << " of memory";
    if (e.bytes > double(mem)) out << " (all bricks would not fit: only culling can save it)";
    out << "\n";
  }
  return out.str();
}

}  // namespace sortlast
