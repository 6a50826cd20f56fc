// Internals of the ray caster shared by its scalar marcher (raycaster.cpp) and its AVX-512
// marcher (march_avx512.cpp): the brick and table views, the lattice and slab arithmetic. Not a
// public interface.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "kernel/render/raycaster.h"

namespace sortlast::detail {

// First lattice index k >= 0 with k * step >= t (exact under the same double arithmetic anywhere).
// inv_step only guesses; the two corrections make the result exact whatever its rounding.
inline int64_t first_index_at_or_after(double t, double step, double inv_step) {
  if (t <= 0) return 0;
  int64_t k = int64_t(std::ceil(t * inv_step));
  while (k > 0 && double(k - 1) * step >= t) --k;
  while (double(k) * step < t) ++k;
  return k;
}

// The first multiple of `factor` at or after k >= 0 (the level of detail's next coarse point).
inline int64_t round_up(int64_t k, int64_t factor) { return (k + factor - 1) / factor * factor; }

// The ray interval inside the box [lo, hi) in voxel coordinates: t in [t_in, t_out). Each face
// plane's t is computed by the same expression for every brick sharing it, so neighbouring
// bricks' intervals meet exactly and every lattice point belongs to one brick.
inline bool slab_interval(const double o[3], const double d[3], const std::array<double, 3>& lo,
                          const std::array<double, 3>& hi, double& t_in, double& t_out) {
  t_in = -1e300;
  t_out = 1e300;
  for (int a = 0; a < 3; ++a) {
    if (d[a] == 0.0) {
      if (!(o[a] >= lo[a] && o[a] < hi[a])) return false;
      continue;
    }
    double t0 = (lo[a] - o[a]) / d[a], t1 = (hi[a] - o[a]) / d[a];
    if (t0 > t1) std::swap(t0, t1);
    t_in = std::max(t_in, t0);
    t_out = std::min(t_out, t1);
  }
  return t_in < t_out;
}

// The work of one brick's rays as a marcher sums it, ray by ray, and adds it to the brick's
// WorkCounters once at the end: both marchers count alike this way.
struct MarchTotals {
  uint64_t rays = 0, skipped = 0, segments = 0, empty = 0, leaps = 0, shaded = 0, visible = 0,
           terminated = 0, coarse = 0;

  // `ray`: a marcher's per-ray state with these counts (segments ... terminated).
  template <typename Ray>
  void add_ray(const Ray& ray) {
    ++rays;
    segments += ray.segments;
    empty += ray.empty;
    leaps += ray.leaps;
    shaded += ray.shaded;
    visible += ray.visible;
    terminated += ray.terminated ? 1 : 0;
  }

  // `shade`: whether the march shaded (then every visible segment was lit); `nearest`: whether
  // it interpolated nearest-neighbour (then every segment counts as a nearest one too); `post`:
  // whether it post-classified (then every segment and visible segment counts as a post one).
  void add_to(WorkCounters& wc, bool shade, bool nearest, bool post) const {
    wc.rays_cast += rays;
    wc.rays_skipped_occluded += skipped;
    wc.rays_coarse += coarse;
    wc.segments += segments;
    wc.empty_segments += empty;
    wc.empty_leaps += leaps;
    wc.shaded_segments += shaded;
    wc.visible_segments += visible;
    if (shade) wc.lit_segments += visible;
    if (nearest) {
      wc.nearest_segments += segments;
      wc.nearest_shaded_segments += shaded;
    }
    if (post) {
      wc.post_segments += segments;
      wc.post_visible_segments += visible;
    }
    wc.early_terminations += terminated;
  }
};

struct BrickView {
  const float* scalar;
  const float* gradient;  // Float32 gradients, else null
  const int16_t* gradient_codes;  // compact gradients (Brick::gradient_codes), else null
  float gradient_scale;  // Int16: Brick::gradient_scale
  int sx, sy, sz;
  int64_t sxy;
  float lo[3], hi[3];  // clamp bounds for sample positions (local voxel coordinates)
  bool at_border;  // the brick's storage reaches a face of the volume
  const uint8_t* empty;  // Brick::empty_distance, or null: no empty-space skipping
};

// Integer powers by squaring (the usual Phong exponents); std::pow otherwise.
[[gnu::always_inline]] inline float specular_power(float c, float p, int ip) {
  if (ip < 0) return std::pow(c, p);
  float result = 1.0f, base = c;
  for (int e = ip; e; e >>= 1) {
    if (e & 1) result *= base;
    base *= base;
  }
  return result;
}

struct Classifier {
  const uint8_t* cells;  // pre-integration non-zero cells
  const uint32_t* cell_bits;  // the same as bits (pre-integration only)
  const uint8_t* cell_reach;  // the same as value intervals (256 bytes), or null
  const float* alpha;  // pre-integration alpha plane
  const Rgba* rgba;
  int n;
  float scale;  // n - 1
  const PostClassificationTable* post;  // post-classification's table, else null
};

struct Marcher {
  const FrameContext& ctx;
  const Brick& brick;
  BrickView view;
  Classifier cls;
  double origin_shift[3];  // subtract from voxel coordinates to get brick-local coordinates
  double inv_spacing[3];
  float opaque_t;
  int power_int;
  bool approximate_cosine = false;  // ShadingParams::approximate_cosine (the AVX-512 marcher's)
  // The same brick's marcher for the coarse step (level of detail), or null.
  const Marcher* coarse = nullptr;
  // Pixels reported dark by nodes in front (render_brick), or null.
  const PixelFlags* dark = nullptr;
};

using MarchFn = void (*)(const Marcher&, const TileImage*, TileImage&, WorkCounters&);

// One pixel's ray (x, y: frame pixel) through m's brick with the level of detail, marched as the
// scalar marcher marches it (raycaster.cpp) on the shared transmittance `shared_t` read before
// it: its pixel written to `out` (untouched when the ray owns no lattice point of the brick)
// and its work added to `totals`. The vector marcher hands it the rays it leaves undecided.
using LodRayFn = void (*)(const Marcher& m, int x, int y, float shared_t, RgbT& out,
                          MarchTotals& totals);
LodRayFn pick_lod_ray(const Marcher& m);

// The vector marcher for this configuration (any interpolation and classification), or null
// when it does not apply (a brick too large for 32-bit indices, or a CPU without AVX-512).
MarchFn pick_vector_march(const Marcher& m);
// Why pick_vector_march(m) is null, for a user who asked for the vector marcher; null when it
// is not.
const char* vector_march_refusal(const Marcher& m);
// Whether this build has the vector marcher and this CPU runs it.
bool vector_march_supported();
inline constexpr const char* kNoAvx512 =
    "it needs a CPU with AVX-512 (F, BW, VL, DQ, VBMI), FMA and BMI2, and a GCC build for "
    "x86-64, which this host lacks";

}  // namespace sortlast::detail
