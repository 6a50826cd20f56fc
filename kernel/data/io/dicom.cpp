#include "kernel/data/io/dicom.h"

#include <gdcmImage.h>
#include <gdcmImageReader.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <type_traits>

namespace sortlast {

namespace {

namespace fs = std::filesystem;

using Vec3 = std::array<double, 3>;

double dot(const Vec3& a, const Vec3& b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

Vec3 cross(const Vec3& a, const Vec3& b) {
  return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

// One slice's geometry and decoded pixels (stored values, before the rescale).
struct Slice {
  std::string file;
  unsigned columns = 0, rows = 0;
  std::array<double, 6> cosines{};
  Vec3 origin{};
  double column_spacing = 0, row_spacing = 0;
  double slope = 1, intercept = 0;
  gdcm::PixelFormat::ScalarType type = gdcm::PixelFormat::UNKNOWN;
  std::vector<char> pixels;
  double position = 0;  // along the series' normal, mm
};

[[noreturn]] void refuse(const std::string& file, const std::string& message) {
  throw UserError(SourceLocation{file, 0, ""}, message);
}

Slice read_slice(const std::string& file) {
  gdcm::ImageReader reader;
  reader.SetFileName(file.c_str());
  if (!reader.Read()) refuse(file, "not a DICOM image GDCM can read");
  const gdcm::Image& image = reader.GetImage();
  const unsigned* dims = image.GetDimensions();
  if (image.GetNumberOfDimensions() > 2 && dims[2] > 1)
    refuse(file, "a multi-frame image (" + std::to_string(dims[2]) +
                     " frames); a series needs one slice per file");
  const gdcm::PixelFormat& pf = image.GetPixelFormat();
  if (pf.GetSamplesPerPixel() != 1) refuse(file, "a colour image; a series needs grey values");
  Slice s;
  s.file = file;
  s.columns = dims[0];
  s.rows = dims[1];
  for (int i = 0; i < 6; ++i) s.cosines[size_t(i)] = image.GetDirectionCosines(unsigned(i));
  for (int i = 0; i < 3; ++i) s.origin[size_t(i)] = image.GetOrigin(unsigned(i));
  s.column_spacing = image.GetSpacing(0);
  s.row_spacing = image.GetSpacing(1);
  s.slope = image.GetSlope();
  s.intercept = image.GetIntercept();
  s.type = pf.GetScalarType();
  if (s.type != gdcm::PixelFormat::UINT8 && s.type != gdcm::PixelFormat::INT16 &&
      s.type != gdcm::PixelFormat::UINT16)
    refuse(file, std::string("pixel type ") + pf.GetScalarTypeAsString() +
                     " is not supported (8-bit unsigned or 16-bit)");
  s.pixels.resize(image.GetBufferLength());
  if (s.pixels.size() != size_t(s.columns) * s.rows * pf.GetPixelSize() ||
      !image.GetBuffer(s.pixels.data()))
    refuse(file, "GDCM could not decode the pixel data");
  return s;
}

bool close(double a, double b, double tolerance) { return std::abs(a - b) <= tolerance; }

// Every slice like the first: size, orientation, pixel spacing, pixel type, rescale.
void check_alike(const Slice& first, const Slice& s) {
  if (s.columns != first.columns || s.rows != first.rows)
    refuse(s.file, std::to_string(s.columns) + "x" + std::to_string(s.rows) + " pixels, " +
                       first.file + " has " + std::to_string(first.columns) + "x" +
                       std::to_string(first.rows));
  for (size_t i = 0; i < 6; ++i)
    if (!close(s.cosines[i], first.cosines[i], 1e-4))
      refuse(s.file, "ImageOrientationPatient differs from " + first.file + "'s");
  if (!close(s.column_spacing, first.column_spacing, 1e-6) ||
      !close(s.row_spacing, first.row_spacing, 1e-6))
    refuse(s.file, "PixelSpacing differs from " + first.file + "'s");
  if (s.type != first.type) refuse(s.file, "pixel type differs from " + first.file + "'s");
  if (s.slope != first.slope || s.intercept != first.intercept)
    refuse(s.file, "RescaleSlope/RescaleIntercept differ from " + first.file + "'s");
}

// Sorts along the normal and checks that the slices are stacked along it, evenly; returns the
// slice spacing (mm).
double stack(std::vector<Slice>& slices) {
  const Vec3 row{slices[0].cosines[0], slices[0].cosines[1], slices[0].cosines[2]};
  const Vec3 column{slices[0].cosines[3], slices[0].cosines[4], slices[0].cosines[5]};
  const Vec3 normal = cross(row, column);
  for (Slice& s : slices) s.position = dot(s.origin, normal);
  std::sort(slices.begin(), slices.end(),
            [](const Slice& a, const Slice& b) { return a.position < b.position; });
  std::vector<double> gaps;
  for (size_t i = 1; i < slices.size(); ++i) {
    const double gap = slices[i].position - slices[i - 1].position;
    if (gap < 1e-6) refuse(slices[i].file, "at the same position as " + slices[i - 1].file);
    // The step between origins must be along the normal: in-plane drift is a tilted gantry.
    Vec3 step;
    for (size_t k = 0; k < 3; ++k) step[k] = slices[i].origin[k] - slices[i - 1].origin[k];
    const double drift = std::sqrt(std::max(0.0, dot(step, step) - gap * gap));
    if (drift > 1e-3 * gap + 1e-4)
      refuse(slices[i].file, "not stacked along the slices' normal (moved " +
                                 std::to_string(drift) + " mm in plane from " + slices[i - 1].file +
                                 "): a tilted series is not supported");
    gaps.push_back(gap);
  }
  if (gaps.empty()) return 1.0;
  std::vector<double> sorted = gaps;
  std::nth_element(sorted.begin(), sorted.begin() + std::ptrdiff_t(sorted.size() / 2),
                   sorted.end());
  const double median = sorted[sorted.size() / 2];
  for (size_t i = 0; i < gaps.size(); ++i)
    if (!close(gaps[i], median, 0.01 * median))
      refuse(slices[i + 1].file, "unevenly spaced: " + std::to_string(gaps[i]) + " mm after " +
                                     slices[i].file + ", the series' spacing is " +
                                     std::to_string(median) + " mm (a missing slice?)");
  return median;
}

template <typename Stored>
void rescale_into(const Slice& s, float* out) {
  const size_t n = size_t(s.columns) * s.rows;
  for (size_t i = 0; i < n; ++i) {
    Stored v;
    std::memcpy(&v, s.pixels.data() + i * sizeof(Stored), sizeof(Stored));
    out[i] = float(s.slope * double(v) + s.intercept);
  }
}

template <typename Stored>
void shift_into(const Slice& s, int16_t* out, const std::string& file) {
  const size_t n = size_t(s.columns) * s.rows;
  for (size_t i = 0; i < n; ++i) {
    Stored v;
    std::memcpy(&v, s.pixels.data() + i * sizeof(Stored), sizeof(Stored));
    const double hu = double(v) + s.intercept;
    if (hu < std::numeric_limits<int16_t>::min() || hu > std::numeric_limits<int16_t>::max())
      refuse(file, "value " + std::to_string(hu) + " after the rescale does not fit int16");
    out[i] = int16_t(hu);
  }
}

template <typename Out>
void fill(const std::vector<Slice>& slices, std::vector<std::byte>& bytes) {
  const size_t plane = size_t(slices[0].columns) * slices[0].rows;
  for (size_t z = 0; z < slices.size(); ++z) {
    const Slice& s = slices[z];
    Out* out = reinterpret_cast<Out*>(bytes.data()) + z * plane;
    if constexpr (std::is_same_v<Out, float>) {
      if (s.type == gdcm::PixelFormat::UINT8) rescale_into<uint8_t>(s, out);
      if (s.type == gdcm::PixelFormat::INT16) rescale_into<int16_t>(s, out);
      if (s.type == gdcm::PixelFormat::UINT16) rescale_into<uint16_t>(s, out);
    } else {
      if (s.type == gdcm::PixelFormat::UINT8) shift_into<uint8_t>(s, out, s.file);
      if (s.type == gdcm::PixelFormat::INT16) shift_into<int16_t>(s, out, s.file);
      if (s.type == gdcm::PixelFormat::UINT16) shift_into<uint16_t>(s, out, s.file);
    }
  }
}

}  // namespace

VolumeData read_dicom_series(const std::string& directory, const SourceLocation& where) {
  std::vector<std::string> files;
  std::error_code ec;
  for (const fs::directory_entry& e : fs::directory_iterator(directory, ec))
    if (e.is_regular_file(ec)) files.push_back(e.path().string());
  if (ec) throw UserError(where, "cannot list '" + directory + "': " + ec.message());
  if (files.empty()) throw UserError(where, "'" + directory + "' holds no files");
  std::sort(files.begin(), files.end());
  std::vector<Slice> slices;
  for (const std::string& f : files) slices.push_back(read_slice(f));
  for (const Slice& s : slices) check_alike(slices[0], s);
  const double slice_spacing = stack(slices);
  const Slice& first = slices[0];
  // CT's usual rescale (slope 1, whole intercept) keeps HU as int16; anything else is float.
  const bool integral = first.slope == 1.0 && first.intercept == std::round(first.intercept);
  VolumeData data;
  data.info.dims = {int64_t(first.columns), int64_t(first.rows), int64_t(slices.size())};
  data.info.spacing = {first.column_spacing, first.row_spacing, slice_spacing};
  data.info.type = integral ? ScalarType::Int16 : ScalarType::Float32;
  data.info.name = fs::path(directory).filename().string();
  data.bytes = allocate_voxels(data.info.dims, data.info.spacing, data.info.type, where);
  if (integral)
    fill<int16_t>(slices, data.bytes);
  else
    fill<float>(slices, data.bytes);
  return data;
}

}  // namespace sortlast
