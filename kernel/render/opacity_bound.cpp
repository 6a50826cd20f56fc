#include "kernel/render/opacity_bound.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <functional>
#include <limits>
#include <optional>
#include <utility>
#include <vector>

#include "kernel/util/error.h"

namespace sortlast {

namespace {

// The table indices a value range reads: floor(lo * (N-1)) .. ceil(hi * (N-1)), clamped.
std::pair<int, int> index_range(float lo, float hi, int n) {
  const float scale = float(n - 1);
  const int i0 = std::clamp(int(std::floor(std::min(lo, hi) * scale)), 0, n - 1);
  const int i1 = std::clamp(int(std::ceil(std::max(lo, hi) * scale)), 0, n - 1);
  return {i0, i1};
}

// The largest entry opacity of the pre-integrated table over blocks of `block` x `block`
// entries, so that a brick's square of indices costs at most (N / block + 1)^2 looks (a whole
// square per brick would cost up to N^2, 65536 at the default 256, for thousands of bricks).
// A brick takes every block its square meets: a few entries more at the edges, still an upper
// bound.
class BlockMax {
 public:
  explicit BlockMax(const PreintegrationTable& t)
      : n_(t.resolution()), block_(std::max(1, n_ / 64)), blocks_((n_ + block_ - 1) / block_),
        max_(size_t(blocks_) * size_t(blocks_), 0.0f) {
    for (int i = 0; i < n_; ++i)
      for (int j = 0; j < n_; ++j) {
        float& m = max_[size_t(i / block_) * size_t(blocks_) + size_t(j / block_)];
        m = std::max(m, t.alpha_plane()[size_t(i) * size_t(n_) + size_t(j)]);
      }
  }
  // Largest opacity with both indices in [i0, i1] (front and back), or a little more.
  double over(int i0, int i1) const {
    float a = 0;
    for (int p = i0 / block_; p <= i1 / block_; ++p)
      for (int q = i0 / block_; q <= i1 / block_; ++q)
        a = std::max(a, max_[size_t(p) * size_t(blocks_) + size_t(q)]);
    return double(a);
  }

 private:
  int n_, block_, blocks_;
  std::vector<float> max_;
};

double max_alpha(const PostClassificationTable& t, int i0, int i1) {
  double a = 0;
  for (int i = i0; i <= i1; ++i) a = std::max(a, double(t.entries()[i].a));
  return a;
}

// The greatest optical depth -ln T a ray can gather: each of its segments takes at most its
// brick's largest opacity; `bricks` holds (that opacity, the most segments one ray takes in the
// brick); the ray takes `total` segments at most, through at most `crossed` bricks (a line
// crosses at most cx + cy + cz - 2 cells of a grid). Greedy over the bricks, densest first,
// maximizes that relaxation, so the depth bounds every ray's.
double max_optical_depth(std::vector<std::pair<double, int64_t>> bricks, int64_t total,
                         int64_t crossed) {
  std::sort(bricks.begin(), bricks.end(), std::greater<>());
  double depth = 0;
  for (const auto& [alpha, segments] : bricks) {
    if (total <= 0 || crossed-- <= 0 || alpha <= 0) break;
    if (alpha >= 1) return std::numeric_limits<double>::infinity();
    const int64_t taken = std::min(total, segments);
    depth += -std::log1p(-alpha) * double(taken);
    total -= taken;
  }
  return depth;
}

}  // namespace

bool OpacityBound::may_become_opaque(float opaque_t) const {
  if (opaque_t < 0) return false;
  const double rounding = double(max_segments) * 1e-6;  // >> 2^-24 per float product
  return min_transmittance * (1.0 - rounding) <= double(opaque_t);
}

OpacityBound opacity_bound(const Renderer& renderer) {
  const BrickedVolume& volume = renderer.volume();
  const PreintegrationTable* pre = renderer.table();
  const PostClassificationTable* post = renderer.post_table();
  SL_CHECK(pre || post);
  const double step = renderer.options().params.step_mm;
  SL_CHECK_GT(step, 0.0);
  const std::array<double, 3>& spacing = volume.info().spacing;
  const auto segments_across = [&](const std::array<double, 3>& extent_mm) {
    const double d = std::sqrt(extent_mm[0] * extent_mm[0] + extent_mm[1] * extent_mm[1] +
                               extent_mm[2] * extent_mm[2]);
    return int64_t(std::ceil(d / step)) + 2;  // and a partial segment at either end
  };
  OpacityBound b;
  std::optional<BlockMax> blocks;
  if (pre) blocks.emplace(*pre);
  std::vector<std::pair<double, int64_t>> bricks;  // opacity, segments across
  for (const Brick& brick : volume.bricks()) {
    if (brick.culled) continue;
    const int n = pre ? pre->resolution() : post->resolution();
    const auto [i0, i1] = index_range(brick.value_min, brick.value_max, n);
    const double a = pre ? blocks->over(i0, i1) : max_alpha(*post, i0, i1);
    b.max_segment_alpha = std::max(b.max_segment_alpha, a);
    std::array<double, 3> extent{};
    for (int k = 0; k < 3; ++k)
      extent[size_t(k)] =
          (brick.domain_hi[size_t(k)] - brick.domain_lo[size_t(k)]) * spacing[size_t(k)];
    bricks.emplace_back(a, segments_across(extent));
  }
  const Index3 counts = volume.layout().counts();
  const int64_t crossed = std::max<int64_t>(1, counts[0] + counts[1] + counts[2] - 2);
  // Every brick crossed may cut a segment in two.
  b.max_segments = segments_across(volume.info().extent_mm()) + counts[0] + counts[1] + counts[2];
  b.min_transmittance = std::exp(-max_optical_depth(std::move(bricks), b.max_segments, crossed));
  return b;
}

}  // namespace sortlast
