#include "kernel/render/volume.h"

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
  lo = double(mn);
  hi = double(mx);
}

template <typename T>
void normalise_region(const T* v, const VolumeInfo& info, const Box3i& r, float* out) {
  const double scale = 1.0 / (info.window.hi - info.window.lo), lo = info.window.lo;
  const int64_t nx = info.dims[0], ny = info.dims[1];
  for (int64_t z = r.lo[2]; z < r.hi[2]; ++z)
    for (int64_t y = r.lo[1]; y < r.hi[1]; ++y) {
      const T* row = v + (z * ny + y) * nx;
      for (int64_t x = r.lo[0]; x < r.hi[0]; ++x) {
        double u = (double(row[x]) - lo) * scale;
        *out++ = float(u < 0.0 ? 0.0 : (u > 1.0 ? 1.0 : u));
      }
    }
}

}  // namespace

Volume::Volume(VolumeInfo info, std::vector<std::byte> bytes, const ValueWindow* window)
    : info_(std::move(info)), bytes_(std::move(bytes)) {
  SL_CHECK_EQ(bytes_.size(), size_t(info_.voxel_count()) * scalar_size(info_.type));
  const int64_t n = info_.voxel_count();
  with_scalar_type(info_.type, [&]<class T>(T) {
    range_of<T>(bytes_.data(), n, info_.value_min, info_.value_max);
  });
  if (window) {
    set_window(*window);
  } else {
    info_.window = {info_.value_min, info_.value_max > info_.value_min ? info_.value_max
                                                                       : info_.value_min + 1.0};
  }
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

void Volume::set_window(const ValueWindow& w) {
  if (!(std::isfinite(w.lo) && std::isfinite(w.hi) && w.hi > w.lo))
    throw UserError(SourceLocation{"", 0, "window"},
                    "value window [" + std::to_string(w.lo) + ", " + std::to_string(w.hi) +
                        "] must be finite with hi > lo");
  info_.window = w;
}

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
