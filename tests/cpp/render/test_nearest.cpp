// Nearest-neighbour interpolation: the counters of its segments (which the cost model prices by
// coefficients of their own) and its image against a straightforward nearest ray caster written
// here, which shares none of the marchers' shortcuts (the scalar one's segment memo and masked
// nearest index, the AVX-512 one's lanes, both's empty-space skipping).
#include <catch2/catch.hpp>

#include <algorithm>
#include <random>

#include "kernel/render/renderer.h"
#include "tests/cpp/test_support.h"

using namespace sortlast;

namespace {

// The homogeneous slab of test_render.cpp: 9^3 voxels of 1 mm, an orthographic 8x8 camera
// along z, step 0.5 mm, so each of the 64 rays owns exactly 16 segments, every one visible.
struct Slab {
  std::unique_ptr<Volume> volume;
  TransferFunction tf{{{0.0, 1.0f, 0.5f, 0.25f, 0.2f}}, 1.0};
  Camera camera = Camera::look_at(Projection::Orthographic, {4, 4, -4}, {4, 4, 4}, {0, 1, 0},
                                  30, 4, 8, 8);
  Slab() {
    const ValueWindow w{0, 1};
    volume = Volume::from_floats({9, 9, 9}, {1, 1, 1}, std::vector<float>(9 * 9 * 9, 0.5f), &w);
  }
  WorkCounters render(Interpolation interpolation, bool shading, bool shading_skip) const {
    RendererOptions o = test::reference_options(0.5, 4);
    o.params.interpolation = interpolation;
    o.params.shading.enabled = shading;
    o.params.shading_skip = shading_skip;
    WorkCounters wc;
    Renderer(*volume, tf, o).render(camera, 1, &wc);
    return wc;
  }
};

// First lattice index k >= 0 with k * step >= t (the marchers' lattice).
int64_t first_index(double t, double step) {
  if (t <= 0) return 0;
  int64_t k = int64_t(std::ceil(t / step));
  while (k > 0 && double(k - 1) * step >= t) --k;
  while (double(k) * step < t) ++k;
  return k;
}

// Blinn-Phong with a headlight (ShadingParams) on a visible segment's colour, from the gradient
// g of its front sample's voxel; a vanishing gradient leaves it unshaded.
void plain_shade(const ShadingParams& sh, const float g[3], const Ray& ray, Rgba& c) {
  const float g2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
  if (!(g2 > 1e-20f)) return;
  const float l[3] = {float(-ray.direction.x), float(-ray.direction.y), float(-ray.direction.z)};
  const float cosine = std::abs(g[0] * l[0] + g[1] * l[1] + g[2] * l[2]) / std::sqrt(g2);
  const float gain = sh.ambient + sh.diffuse * cosine;
  const float spec = sh.specular * std::pow(cosine, sh.power) * c.a;
  c.r = gain * c.r + spec;
  c.g = gain * c.g + spec;
  c.b = gain * c.b + spec;
}

// Nearest interpolation done the plain way, one brick covering the volume (1 mm voxels, domain
// [0, n - 1] per axis), no empty-space skipping, no termination: every segment [k, k + 1) of
// the lattice t = k step owned by the domain is classified from the values of the voxels
// nearest its two samples (rounding half up), shaded with the front voxel's gradient (the
// brick's, `gradient`, indexed as the volume; null: shading off) and composited under the pixel.
FloatImage plain_nearest(const Volume& volume, const PreintegrationTable& table,
                         const Camera& camera, double step, const float* gradient,
                         const ShadingParams& shading) {
  const Index3 n = volume.info().dims;
  std::vector<float> v(size_t(n[0] * n[1] * n[2]));
  volume.read_normalised(Box3i{{0, 0, 0}, n}, v.data());
  FloatImage out(camera.width(), camera.height());
  for (int y = 0; y < camera.height(); ++y)
    for (int x = 0; x < camera.width(); ++x) {
      const Ray ray = camera.ray(x, y);
      const double o[3] = {ray.origin.x, ray.origin.y, ray.origin.z};
      const double d[3] = {ray.direction.x, ray.direction.y, ray.direction.z};
      double t_in = -1e300, t_out = 1e300;
      bool misses = false;
      for (int a = 0; a < 3; ++a) {
        if (d[a] == 0.0) {
          misses = misses || !(o[a] >= 0 && o[a] < double(n[a] - 1));
          continue;
        }
        double t0 = (0 - o[a]) / d[a], t1 = (double(n[a] - 1) - o[a]) / d[a];
        if (t0 > t1) std::swap(t0, t1);
        t_in = std::max(t_in, t0);
        t_out = std::min(t_out, t1);
      }
      RgbT& px = out.at(x, y);
      px = RgbT{0, 0, 0, 1};
      if (misses || !(t_in < t_out)) continue;
      const int64_t k0 = first_index(t_in, step), k_end = first_index(t_out, step);
      // Positions stepped as the marcher steps them (double, one increment per sample).
      double p[3];
      for (int a = 0; a < 3; ++a) p[a] = o[a] + double(k0) * step * d[a];
      auto nearest = [&] {
        int64_t index = 0, stride = 1;
        for (int a = 0; a < 3; ++a) {
          const float q = std::clamp(float(p[a]), 0.0f, float(n[a] - 1));
          const int i = std::min(int(q), int(n[a]) - 2);
          index += stride * (i + (q - float(i) >= 0.5f ? 1 : 0));
          stride *= n[a];
        }
        return size_t(index);
      };
      size_t front = nearest();
      for (int64_t k = k0; k < k_end; ++k) {
        for (int a = 0; a < 3; ++a) p[a] += step * d[a];
        const size_t back = nearest();
        Rgba c = table.lookup(v[front], v[back]);
        if (gradient && c.a > 0) plain_shade(shading, gradient + 3 * front, ray, c);
        px.r += px.t * c.r;
        px.g += px.t * c.g;
        px.b += px.t * c.b;
        px.t *= 1.0f - c.a;
        front = back;
      }
    }
  return out;
}

}  // namespace

TEST_CASE("nearest counters: the segments and shaded segments of nearest renders, none else",
          "[render][nearest][counters]") {
  const Slab slab;
  constexpr uint64_t kSegments = 64 * 16;  // 64 rays of 16 segments (test_render.cpp)
  for (const bool shading : {false, true})
    for (const bool skip : {false, true}) {
      INFO("shading " << shading << ", shading skip " << skip);
      const WorkCounters n = slab.render(Interpolation::Nearest, shading, skip);
      const WorkCounters t = slab.render(Interpolation::Trilinear, shading, skip);
      CHECK(n.segments == kSegments);
      CHECK(n.nearest_segments == kSegments);
      // Every segment is visible, so shaded (with shading on) whether or not skipped.
      CHECK(n.shaded_segments == (shading ? kSegments : 0));
      CHECK(n.nearest_shaded_segments == n.shaded_segments);
      CHECK(t.segments == kSegments);
      CHECK(t.nearest_segments == 0);
      CHECK(t.nearest_shaded_segments == 0);
      // Nothing else tells the kinds apart, but empty_leaps, each marcher's own unit (left out
      // so that the comparison holds whichever marcher auto picks for each).
      WorkCounters same = n, trilinear = t;
      same.nearest_segments = same.nearest_shaded_segments = 0;
      same.empty_leaps = trilinear.empty_leaps = 0;
      INFO(same.to_string() << "\n" << trilinear.to_string());
      CHECK(same == trilinear);
    }
  // A sum keeps each kind's share.
  WorkCounters sum = slab.render(Interpolation::Nearest, true, true);
  sum += slab.render(Interpolation::Trilinear, true, true);
  CHECK(sum.segments == 2 * kSegments);
  CHECK(sum.nearest_segments == kSegments);
  CHECK(sum.nearest_shaded_segments == kSegments);
}

TEST_CASE("nearest image: each marcher's equals a plain nearest ray caster's",
          "[render][nearest]") {
  // Random voxels (no two neighbours alike, so a wrong voxel shows), oblique orthographic rays,
  // a step of a quarter voxel (four segments share a voxel pair: the memo's case) and a third.
  const Index3 dims{12, 11, 13};
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(0, 1);
  std::vector<float> values(size_t(dims[0] * dims[1] * dims[2]));
  for (float& x : values) x = u(rng);
  const ValueWindow w{0, 1};
  auto volume = Volume::from_floats(dims, {1, 1, 1}, std::move(values), &w);
  const TransferFunction tf = test::shells_tf();
  const Camera camera = Camera::look_at(Projection::Orthographic, {-20, -14, -25}, {6, 5, 6},
                                        {0, 1, 0}, 30, 9, 40, 36);
  // The scalar marcher everywhere, the AVX-512 one where the CPU has it.
  std::vector<MarcherChoice> marchers{MarcherChoice::Scalar};
  if (vector_marcher_available()) marchers.push_back(MarcherChoice::Vector);
  for (const MarcherChoice marcher : marchers)
    for (const bool shading : {false, true})
      for (const double step : {0.25, 1.0 / 3}) {
        INFO(to_string(marcher) << " marcher, step " << step << ", shading " << shading);
        RendererOptions o = test::reference_options(step, 64);  // one brick
        o.params.interpolation = Interpolation::Nearest;
        o.params.shading.enabled = shading;
        o.params.termination = Termination::Off;
        o.params.skip_opaque = false;
        o.params.marcher = marcher;
        const Renderer renderer(*volume, tf, o);
        REQUIRE(renderer.volume().layout().brick_count() == 1);
        const Brick& brick = renderer.volume().brick(0);
        REQUIRE(brick.stored.lo == Index3{0, 0, 0});  // storage indices are the volume's
        REQUIRE(brick.storage_dims == dims);
        WorkCounters wc;
        const FloatImage image = renderer.render(camera, 1, &wc);
        const FloatImage plain =
            plain_nearest(*volume, *renderer.table(), camera, step,
                          shading ? brick.gradient() : nullptr, o.params.shading);
        REQUIRE(wc.visible_segments > 1000);
        REQUIRE(wc.lit_segments == (shading ? wc.visible_segments : 0));
        // Float rounding only: the specular power is squared there, std::pow here.
        CHECK(max_abs_difference(image, plain) <= 1e-5);
        // Empty-space leaps change the work, not the image.
        o.params.empty_skip = !o.params.empty_skip;
        CHECK(max_abs_difference(Renderer(*volume, tf, o).render(camera, 1), plain) <= 1e-5);
      }
}
