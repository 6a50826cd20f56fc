#include "kernel/render/visibility.h"

namespace sortlast {

ViewSide ViewSide::of(const Camera& camera, const std::array<double, 3>& spacing) {
  ViewSide v;
  v.orthographic = camera.projection() == Projection::Orthographic;
  const glm::dvec3 inv{1.0 / spacing[0], 1.0 / spacing[1], 1.0 / spacing[2]};
  v.eye = camera.eye() * inv;
  v.direction = camera.forward() * inv;
  return v;
}

bool ViewSide::low_side_first(int axis, double plane) const {
  if (orthographic) return direction[axis] >= 0;
  return eye[axis] < plane;
}

namespace {

void traverse(const BrickLayout& layout, const ViewSide& view, Index3 lo, Index3 hi,
              std::vector<int64_t>& out) {
  int axis = 0;
  for (int a = 1; a < 3; ++a)
    if (hi[a] - lo[a] > hi[axis] - lo[axis]) axis = a;
  const int64_t n = hi[axis] - lo[axis];
  if (n <= 1) {
    out.push_back(layout.id_of(lo));
    return;
  }
  const int64_t mid = lo[axis] + n / 2;
  Index3 a_hi = hi, b_lo = lo;
  a_hi[axis] = mid;
  b_lo[axis] = mid;
  const double plane = double(mid * layout.brick_size());
  if (view.low_side_first(axis, plane)) {
    traverse(layout, view, lo, a_hi, out);
    traverse(layout, view, b_lo, hi, out);
  } else {
    traverse(layout, view, b_lo, hi, out);
    traverse(layout, view, lo, a_hi, out);
  }
}

}  // namespace

std::vector<int64_t> brick_visibility_order(const BrickLayout& layout, const ViewSide& view) {
  std::vector<int64_t> out;
  out.reserve(size_t(layout.brick_count()));
  traverse(layout, view, {0, 0, 0}, layout.counts(), out);
  return out;
}

}  // namespace sortlast
