// Datasets: what a scene or `sortlast info` renders, named in one of three ways.
//   by name:      head-ct      the CT head of the Debian package invesalius-examples
//                              (Cranium.inv3: 256x256x108 int16 HU, 0.957x0.957x1.5 mm)
//                 head-ct-256  the same resampled to 256^3 over the same physical extent
//                              (trilinear; spacing = extent / 255), the paper's head experiments
//   by file:      file=PATH format=raw|nrrd|nifti|dat|inv3|dicom|auto (auto: a directory is
//                 a DICOM series (io/dicom.h), else by extension: .raw .nrrd .nhdr .nii .nii.gz
//                 .dat .inv3, any other name with dims=/type= is raw); raw needs dims= (three
//                 integers, "256 256 108" or 256x256x108) and type=,
//                 optionally endian=little|big, header=BYTES, spacing=
//   by generator: generator=supernova|beetle size=N or "NX NY NZ" seed=S (octaves= for the
//                 supernova, fill= for the beetle); see kernel/data/generators/README.md
// Common keys: window="lo hi" (data units; default: the data range, the range a file declares,
// or a generator's documented range), resample="nx ny nz" (trilinear over the same physical
// extent; for generators the field is evaluated on the new grid instead), allow_nonfinite=on|off
// (off: NaN/Inf in float data is an error naming the first bad voxel; on: they are replaced by
// finite values), spacing="sx sy sz" (mm; overrides the file's).
//
// The XML element <dataset .../> and the command line's key=value options go through one
// function, apply_dataset_option, so both accept exactly the same keys and values. In XML, a
// relative file= is taken relative to the folder of the XML file.
#pragma once

#include <array>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "kernel/data/io/io_util.h"
#include "kernel/render/brick.h"
#include "kernel/render/geometry.h"
#include "kernel/render/volume.h"
#include "kernel/util/error.h"
#include "kernel/util/xml.h"

namespace sortlast {

// Where the head-ct data come from (installed by bootstrap.sh).
inline constexpr const char* kHeadCtPath =
    "/usr/share/doc/invesalius-examples/examples/Cranium.inv3";

struct DatasetSpec {
  enum class Kind { Unset, Named, File, Generator };
  Kind kind = Kind::Unset;
  std::string name;       // Kind::Named: head-ct, head-ct-256
  std::string file;       // Kind::File: path (XML: resolved against the XML file's folder)
  std::string generator;  // Kind::Generator: supernova, beetle
  std::string format = "auto";  // raw, nrrd, nifti, dat, inv3 or auto

  // raw layout (format raw only)
  std::optional<Index3> dims;
  std::optional<ScalarType> type;
  bool big_endian = false;
  uint64_t header_bytes = 0;

  // generators
  std::optional<Index3> size;  // default: the generator's reference size
  uint64_t seed = 1;
  int octaves = 4;             // supernova only
  std::optional<double> fill;  // beetle only: fraction of the z edge the insect spans

  // common
  std::optional<std::array<double, 3>> spacing;  // mm; raw: its spacing (default 1 1 1)
  std::optional<ValueWindow> window;             // data units
  std::optional<Index3> resample;
  bool allow_nonfinite = false;

  SourceLocation origin;                         // the element, or "<command line>"
  std::map<std::string, SourceLocation> given;   // each key given, and where

  // Location of a key as given, else the origin with the key as field.
  SourceLocation where(const std::string& key) const;
  // "head-ct", "supernova", or the file path: for messages and reports.
  std::string label() const;
};

// The keys every dataset accepts (name, file, generator, format, dims, type, endian, header,
// spacing, size, seed, octaves, fill, window, resample, allow_nonfinite).
const std::vector<std::string>& dataset_keys();

// The keys that belong to one way of giving a dataset and to no other: for "file", format and
// the raw layout (format dims type endian header); for "generator", size seed octaves fill; for
// "name", none. The other keys (spacing window resample allow_nonfinite) apply to every dataset.
// An experiment's --set dataset@file=... over a generator drops the generator's (sim/experiment).
const std::vector<std::string>& dataset_source_keys(const std::string& way);

// Parses `value` for `key` into spec. Unknown keys, malformed values and a key given twice are
// UserErrors at `where`.
void apply_dataset_option(DatasetSpec& spec, const std::string& key, const std::string& value,
                          const SourceLocation& where);

// <dataset name="head-ct"/>, <dataset file="x.raw" format="raw" dims="256 256 256"
// type="uint8" endian="little" header="0" spacing="1 1 1"/>, <dataset generator="supernova"
// size="256" seed="1"/>. Reads the known attributes; an unknown attribute is reported by the
// document's finish() ("unknown or unused attribute 'x'"). Validates the result.
DatasetSpec dataset_from_xml(const XmlElement& element);

// `dataset` is a name (head-ct, head-ct-256), a generator (supernova, beetle) or a file path;
// options are "key=value" strings with the same keys as the XML. Validates the result.
DatasetSpec dataset_from_options(const std::string& dataset,
                                 const std::vector<std::string>& key_equals_value);

// Checks that the keys given fit the kind of dataset (e.g. dims only with format raw), that a
// raw file has dims and type, and that the format can be told. Throws UserError naming the key.
void validate_dataset_spec(const DatasetSpec& spec);

// Opens the dataset: reads a file (checking size, magic, finiteness and memory first) or sets
// up a generator (lazy: no volume-sized allocation). The caller owns the source. `storage` is
// how the bricks will be held (render@bricks): Streamed skips the generators' check that all
// bricks fit in memory (the streamed store checks what it holds) and reads a raw file region
// by region instead of loading it (RawFileSource; other formats, and resampled raw files,
// still load whole).
std::unique_ptr<VolumeSource> open_dataset(const DatasetSpec& spec,
                                           BrickStorage storage = BrickStorage::Resident);

// The format a file would be read with: spec.format, or from the extension for auto.
std::string resolved_format(const DatasetSpec& spec);

// Several lines: name, dims, type, spacing and extent, value range, window, bricks at
// brick_size and the memory they need (all bricks kept), and the machine's memory.
std::string describe_dataset(const VolumeSource& source, int brick_size,
                             GradientEncoding gradient = GradientEncoding::Float32);

// Trilinear resampling of in-memory voxels onto `dims` over the same physical extent:
// new spacing = extent / (n - 1) per axis (the old spacing where n == 1). Integer types are
// rounded to the nearest value; the type is kept. Checks memory before allocating.
VolumeData resample_volume_data(const VolumeData& data, const Index3& dims,
                                const SourceLocation& where);

}  // namespace sortlast
