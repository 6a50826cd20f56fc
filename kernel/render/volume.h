// Volumes: where scalar data comes from.
//
// A VolumeSource describes a scalar field (dims, spacing, source type, value range and the value
// window) and fills any box of it with window-normalised float32 values in [0, 1]. Bricks are
// built from a source region by region, so a generator never needs the whole volume in memory.
// Volume is the in-memory source: it owns typed voxels (x fastest, then y, then z).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "kernel/render/geometry.h"
#include "kernel/util/error.h"

namespace sortlast {

enum class ScalarType { UInt8, UInt16, Int16, Float32 };

std::string to_string(ScalarType t);
// Parses "uint8", "uint16", "int16", "float32"; throws UserError(where) otherwise.
ScalarType parse_scalar_type(const std::string& name, const SourceLocation& where);
size_t scalar_size(ScalarType t);  // bytes per voxel

// f(T{}) for T the voxel type of `type` (uint8_t, uint16_t, int16_t, float): the one switch over
// the types, for code written once as a template of T.
template <class F>
decltype(auto) with_scalar_type(ScalarType type, F&& f) {
  switch (type) {
    case ScalarType::UInt8: return f(uint8_t{});
    case ScalarType::UInt16: return f(uint16_t{});
    case ScalarType::Int16: return f(int16_t{});
    case ScalarType::Float32: return f(float{});
  }
  throw InternalError("unknown ScalarType " + std::to_string(int(type)));
}

// Maps data values to [0, 1]: (v - lo) / (hi - lo), clamped. hi > lo required.
struct ValueWindow {
  double lo = 0.0;
  double hi = 1.0;

  float normalise(double v) const {
    double u = (v - lo) / (hi - lo);
    return float(u < 0.0 ? 0.0 : (u > 1.0 ? 1.0 : u));
  }
  double denormalise(double u) const { return lo + u * (hi - lo); }
};

struct VolumeInfo {
  Index3 dims{0, 0, 0};             // voxels per axis, each >= 1
  std::array<double, 3> spacing{1, 1, 1};  // mm between voxel centres, each > 0
  ScalarType type = ScalarType::Float32;
  double value_min = 0.0;  // smallest data value present (data units)
  double value_max = 1.0;  // largest data value present (data units)
  ValueWindow window;      // defaults to [value_min, value_max]
  std::string name;        // for messages and reports

  int64_t voxel_count() const { return dims[0] * dims[1] * dims[2]; }
  double min_spacing() const;
  // World extent of the domain [0, (n-1)*spacing] per axis, in mm.
  std::array<double, 3> extent_mm() const;
  Box3i voxel_box() const { return {{0, 0, 0}, dims}; }
};

class VolumeSource {
 public:
  virtual ~VolumeSource() = default;
  virtual const VolumeInfo& info() const = 0;
  // Writes the window-normalised values of the voxels of `region` (must lie inside the volume)
  // into out[], x fastest; out holds region.count() floats. Must be safe to call concurrently.
  virtual void read_normalised(const Box3i& region, float* out) const = 0;
};

// In-memory volume with typed storage. Owns its voxels.
class Volume final : public VolumeSource {
 public:
  // Takes ownership of `bytes` (voxel_count * scalar_size bytes, native endianness). Computes
  // value_min/value_max; if `window` is null the window is set to the data range (or [v, v+1]
  // for a constant volume).
  Volume(VolumeInfo info, std::vector<std::byte> bytes, const ValueWindow* window = nullptr);

  static std::unique_ptr<Volume> from_floats(Index3 dims, std::array<double, 3> spacing,
                                             std::vector<float> values,
                                             const ValueWindow* window = nullptr);

  const VolumeInfo& info() const override { return info_; }
  void read_normalised(const Box3i& region, float* out) const override;
  void set_window(const ValueWindow& w);

  const std::byte* bytes() const { return bytes_.data(); }
  std::byte* mutable_bytes() { return bytes_.data(); }
  size_t byte_size() const { return bytes_.size(); }
  double value_at(const Index3& p) const;  // data units

 private:
  VolumeInfo info_;
  std::vector<std::byte> bytes_;
};

// Window-normalises `n` typed voxels of `type` (host byte order) into out[]: the arithmetic of
// Volume::read_normalised, shared so that every source of typed voxels gives the same floats.
void normalise_voxels(ScalarType type, const std::byte* voxels, int64_t n,
                      const ValueWindow& window, float* out);
// Widens [lo, hi] (data units) to hold the `n` typed voxels: start from lo = +inf, hi = -inf
// and fold chunks in any order; gives Volume's value_min/value_max over all of them.
void widen_value_range(ScalarType type, const std::byte* voxels, int64_t n, double& lo,
                       double& hi);
// The window a source of data range [lo, hi] uses: `window` if given (UserError unless finite
// with hi > lo), else the data range, or [lo, lo + 1] for a constant volume.
ValueWindow window_or_range(const ValueWindow* window, double lo, double hi);

// Validates dims and spacing of a volume about to be created (each dim >= 1, product below
// the addressable limit, spacing finite and > 0). Throws UserError naming `where`.
void validate_volume_shape(const Index3& dims, const std::array<double, 3>& spacing,
                           const SourceLocation& where);

}  // namespace sortlast
