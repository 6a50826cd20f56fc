#include "kernel/data/generators/procedural.h"

#include <cmath>
#include <vector>

namespace sortlast {

VolumeInfo procedural_info(const std::string& generator, const Index3& dims,
                           const std::array<double, 3>& spacing, ScalarType type,
                           double value_max, uint64_t seed) {
  validate_volume_shape(dims, spacing, SourceLocation{"", 0, generator});
  VolumeInfo info;
  info.dims = dims;
  info.spacing = spacing;
  info.type = type;
  info.value_min = 0.0;
  info.value_max = value_max;
  info.name = generator + "(" + std::to_string(dims[0]) + "x" + std::to_string(dims[1]) + "x" +
              std::to_string(dims[2]) + ", seed " + std::to_string(seed) + ")";
  return info;
}

ProceduralSource::ProceduralSource(VolumeInfo info) : info_(std::move(info)) {
  for (int a = 0; a < 3; ++a)
    inv_extent_[a] = info_.dims[a] > 1 ? float(1.0 / double(info_.dims[a] - 1)) : 0.0f;
  info_.window = {info_.value_min, info_.value_max};
}

void ProceduralSource::set_window(const ValueWindow& window, const SourceLocation& where) {
  if (!(std::isfinite(window.lo) && std::isfinite(window.hi) && window.hi > window.lo))
    throw UserError(where, "value window [" + std::to_string(window.lo) + ", " +
                               std::to_string(window.hi) + "] must be finite with hi > lo");
  info_.window = window;
}

void ProceduralSource::read_values(const Box3i& region, float* out) const {
  SL_CHECK(info_.voxel_box().intersect(region) == region);
  const int64_t nx = region.extent(0);
  for (int64_t z = region.lo[2]; z < region.hi[2]; ++z)
    for (int64_t y = region.lo[1]; y < region.hi[1]; ++y) {
      generate_row(y, z, region.lo[0], region.hi[0], out);
      out += nx;
    }
}

void ProceduralSource::read_normalised(const Box3i& region, float* out) const {
  read_values(region, out);
  const int64_t n = region.count();
  const ValueWindow w = info_.window;
  for (int64_t i = 0; i < n; ++i) out[i] = w.normalise(double(out[i]));
}

}  // namespace sortlast
