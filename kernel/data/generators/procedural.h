// Base of the procedural volumes: a VolumeSource whose voxels are computed on demand, row by
// row, from their global index alone. Nothing volume-sized is ever allocated; memory follows the
// regions asked for. Subclasses are immutable after construction, so read_normalised is safe to
// call from any number of threads.
#pragma once

#include <cstdint>
#include <string>

#include "kernel/render/volume.h"

namespace sortlast {

// The description every generator starts from: validated dims and spacing, its type, the
// documented value range [0, value_max], and a name "generator(NXxNYxNZ, seed S)".
VolumeInfo procedural_info(const std::string& generator, const Index3& dims,
                           const std::array<double, 3>& spacing, ScalarType type,
                           double value_max, uint64_t seed);

class ProceduralSource : public VolumeSource {
 public:
  const VolumeInfo& info() const override { return info_; }
  void read_normalised(const Box3i& region, float* out) const override;
  // Data values (data units, before the window) of `region`, x fastest.
  void read_values(const Box3i& region, float* out) const;
  // Throws UserError(where) unless the window is finite with hi > lo.
  void set_window(const ValueWindow& window, const SourceLocation& where);

  // Data values of voxels x0..x1-1 of row (y, z) into out[0 .. x1-x0).
  virtual void generate_row(int64_t y, int64_t z, int64_t x0, int64_t x1, float* out) const = 0;

 protected:
  // info.value_min/max are the generator's documented bounds; the window defaults to them.
  explicit ProceduralSource(VolumeInfo info);
  // Normalised coordinate of voxel i on an axis of n voxels: i / (n - 1), 0.5 when n == 1.
  float unit(int axis, int64_t i) const {
    return info_.dims[axis] > 1 ? float(i) * inv_extent_[axis] : 0.5f;
  }

  VolumeInfo info_;

 private:
  std::array<float, 3> inv_extent_{};
};

}  // namespace sortlast
