#include "kernel/render/volume.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

#include "kernel/util/error.h"

namespace sortlast {

std::string to_string(ScalarType t) {
  switch (t) {
    case ScalarType::UInt8: return "uint8";
    case ScalarType::UInt16: return "uint16";
    case ScalarType::Int16: return "int16";
    case ScalarType::Float32: return "float32";
  }
  return "?";
}

ScalarType parse_scalar_type(const std::string& name, const SourceLocation& where) {
  if (name == "uint8") return ScalarType::UInt8;
  if (name == "uint16") return ScalarType::UInt16;
  if (name == "int16") return ScalarType::Int16;
  if (name == "float32") return ScalarType::Float32;
  throw UserError(where, "unknown scalar type '" + name +
                             "' (expected uint8, uint16, int16 or float32)");
}

size_t scalar_size(ScalarType t) {
  switch (t) {
    case ScalarType::UInt8: return 1;
    case ScalarType::UInt16: return 2;
    case ScalarType::Int16: return 2;
    case ScalarType::Float32: return 4;
  }
  return 0;
}

double VolumeInfo::min_spacing() const {
  return std::min(spacing[0], std::min(spacing[1], spacing[2]));
}

std::array<double, 3> VolumeInfo::extent_mm() const {
  return {double(dims[0] - 1) * spacing[0], double(dims[1] - 1) * spacing[1],
          double(dims[2] - 1) * spacing[2]};
}

void validate_volume_shape(const Index3& dims, const std::array<double, 3>& spacing,
                           const SourceLocation& where) {
  const char* axis = "xyz";
  for (int a = 0; a < 3; ++a) {
    if (dims[a] < 1)
      throw UserError(where, std::string("dimension ") + axis[a] + " is " +
                                 std::to_string(dims[a]) + "; every dimension must be >= 1");
    if (!(std::isfinite(spacing[a]) && spacing[a] > 0))
      throw UserError(where, std::string("spacing ") + axis[a] + " is " +
                                 std::to_string(spacing[a]) + "; spacing must be finite and > 0");
  }
  // 2^40 voxels is far beyond any machine this runs on, and keeps products from overflowing.
  const double voxels = double(dims[0]) * double(dims[1]) * double(dims[2]);
  if (voxels > double(int64_t(1) << 40))
    throw UserError(where, "volume of " + std::to_string(dims[0]) + "x" + std::to_string(dims[1]) +
                               "x" + std::to_string(dims[2]) + " voxels is absurdly large");
}

namespace {

template <typename T>
void range_of(const std::byte* bytes, int64_t n, double& lo, double& hi) {
  T mn = std::numeric_limits<T>::max(), mx = std::numeric_limits<T>::lowest();
  const T* v = reinterpret_cast<const T*>(bytes);
  for (int64_t i = 0; i < n; ++i) {
    mn = std::min(mn, v[i]);
    mx = std::max(mx, v[i]);
  }
  if (n == 0) return;
  lo = std::min(lo, double(mn));
  hi = std::max(hi, double(mx));
}

template <typename T>
void normalise_row(const T* v, int64_t n, const ValueWindow& w, float* out) {
  const double scale = 1.0 / (w.hi - w.lo), lo = w.lo;
  for (int64_t x = 0; x < n; ++x) {
    const double u = (double(v[x]) - lo) * scale;
    out[x] = float(u < 0.0 ? 0.0 : (u > 1.0 ? 1.0 : u));
  }
}

template <typename T>
void normalise_region(const T* v, const VolumeInfo& info, const Box3i& r, float* out) {
  const int64_t nx = info.dims[0], ny = info.dims[1], width = r.extent(0);
  for (int64_t z = r.lo[2]; z < r.hi[2]; ++z)
    for (int64_t y = r.lo[1]; y < r.hi[1]; ++y, out += width)
      normalise_row(v + (z * ny + y) * nx + r.lo[0], width, info.window, out);
}

}  // namespace

Volume::Volume(VolumeInfo info, std::vector<std::byte> bytes, const ValueWindow* window)
    : info_(std::move(info)), bytes_(std::move(bytes)) {
  SL_CHECK_EQ(bytes_.size(), size_t(info_.voxel_count()) * scalar_size(info_.type));
  info_.value_min = std::numeric_limits<double>::infinity();
  info_.value_max = -std::numeric_limits<double>::infinity();
  widen_value_range(info_.type, bytes_.data(), info_.voxel_count(), info_.value_min,
                    info_.value_max);
  info_.window = window_or_range(window, info_.value_min, info_.value_max);
}

void normalise_voxels(ScalarType type, const std::byte* voxels, int64_t n,
                      const ValueWindow& window, float* out) {
  with_scalar_type(type, [&]<class T>(T) {
    normalise_row(reinterpret_cast<const T*>(voxels), n, window, out);
  });
}

void widen_value_range(ScalarType type, const std::byte* voxels, int64_t n, double& lo,
                       double& hi) {
  with_scalar_type(type, [&]<class T>(T) { range_of<T>(voxels, n, lo, hi); });
}

ValueWindow window_or_range(const ValueWindow* window, double lo, double hi) {
  if (!window) return {lo, hi > lo ? hi : lo + 1.0};
  if (!(std::isfinite(window->lo) && std::isfinite(window->hi) && window->hi > window->lo))
    throw UserError(SourceLocation{"", 0, "window"},
                    "value window [" + std::to_string(window->lo) + ", " +
                        std::to_string(window->hi) + "] must be finite with hi > lo");
  return *window;
}

std::unique_ptr<Volume> Volume::from_floats(Index3 dims, std::array<double, 3> spacing,
                                            std::vector<float> values, const ValueWindow* window) {
  VolumeInfo info;
  info.dims = dims;
  info.spacing = spacing;
  info.type = ScalarType::Float32;
  std::vector<std::byte> bytes(values.size() * sizeof(float));
  std::memcpy(bytes.data(), values.data(), bytes.size());
  return std::make_unique<Volume>(info, std::move(bytes), window);
}

void Volume::set_window(const ValueWindow& w) { info_.window = window_or_range(&w, 0, 0); }

void Volume::read_normalised(const Box3i& region, float* out) const {
  SL_CHECK(info_.voxel_box().intersect(region) == region);
  with_scalar_type(info_.type, [&]<class T>(T) {
    normalise_region(reinterpret_cast<const T*>(bytes_.data()), info_, region, out);
  });
}

double Volume::value_at(const Index3& p) const {
  SL_CHECK(info_.voxel_box().contains(p));
  const int64_t i = (p[2] * info_.dims[1] + p[1]) * info_.dims[0] + p[0];
  return with_scalar_type(info_.type, [&]<class T>(T) {
    return double(reinterpret_cast<const T*>(bytes_.data())[i]);
  });
}

}  // namespace sortlast
