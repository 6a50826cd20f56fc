// Small geometric value types shared by the kernel. Voxel index space: voxel (i, j, k) sits
// at world position (i*sx, j*sy, k*sz) mm; the volume's domain is [0, n-1] per axis
// (node-centred, as VTK). Integer boxes are half-open [lo, hi).
#pragma once

#include <algorithm>
#include <array>
#include <cstdint>
#include <string>

namespace sortlast {

using Index3 = std::array<int64_t, 3>;

// Half-open integer box [lo, hi) in voxel or brick index space.
struct Box3i {
  Index3 lo{0, 0, 0};
  Index3 hi{0, 0, 0};

  int64_t extent(int axis) const { return hi[axis] - lo[axis]; }
  int64_t count() const {
    return empty() ? 0 : extent(0) * extent(1) * extent(2);
  }
  bool empty() const { return hi[0] <= lo[0] || hi[1] <= lo[1] || hi[2] <= lo[2]; }
  bool contains(const Index3& p) const {
    for (int a = 0; a < 3; ++a)
      if (p[a] < lo[a] || p[a] >= hi[a]) return false;
    return true;
  }
  Box3i intersect(const Box3i& o) const {
    Box3i r;
    for (int a = 0; a < 3; ++a) {
      r.lo[a] = std::max(lo[a], o.lo[a]);
      r.hi[a] = std::min(hi[a], o.hi[a]);
    }
    return r;
  }
  bool operator==(const Box3i&) const = default;
  std::string to_string() const;
};

// Half-open pixel rectangle [x0, x1) x [y0, y1); y grows downwards (row 0 is the top row).
struct Rect {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;

  int width() const { return std::max(0, x1 - x0); }
  int height() const { return std::max(0, y1 - y0); }
  int64_t area() const { return int64_t(width()) * height(); }
  bool empty() const { return x1 <= x0 || y1 <= y0; }
  bool contains(int x, int y) const { return x >= x0 && x < x1 && y >= y0 && y < y1; }
  Rect intersect(const Rect& o) const {
    return {std::max(x0, o.x0), std::max(y0, o.y0), std::min(x1, o.x1), std::min(y1, o.y1)};
  }
  bool overlaps(const Rect& o) const { return !intersect(o).empty(); }
  Rect unite(const Rect& o) const {
    if (empty()) return o;
    if (o.empty()) return *this;
    return {std::min(x0, o.x0), std::min(y0, o.y0), std::max(x1, o.x1), std::max(y1, o.y1)};
  }
  bool operator==(const Rect&) const = default;
  std::string to_string() const;
};

}  // namespace sortlast
