// Post-classification's counters (post_segments, post_visible_segments), which the cost model
// prices by coefficients of their own: counted on every post-classified segment and visible
// segment, whatever the interpolation, and on no pre-integrated one.
#include <catch2/catch.hpp>

#include "kernel/render/renderer.h"
#include "tests/cpp/test_support.h"

using namespace sortlast;

namespace {

// The homogeneous slab's geometry (test_render.cpp, test_nearest.cpp): 9^3 voxels of 1 mm, an
// orthographic 8x8 camera along z, step 0.5 mm, so each of the 64 rays owns exactly 16 segments,
// their front samples at z = 0, 0.5, ..., 7.5. Here the voxels are 0 for z <= 4 and 1 for
// z >= 5, and only values above 0.25 are opaque: a post-classified segment is visible when its
// front sample is (z >= 4.5, where trilinear gives 0.5 and nearest rounds up to 1), 7 per ray.
// Empty skipping is off, so the transparent segments are classified too.
struct Step {
  std::unique_ptr<Volume> volume;
  TransferFunction tf{{{0.0, 1.0f, 0.5f, 0.25f, 0.0f},
                       {0.25, 1.0f, 0.5f, 0.25f, 0.0f},
                       {0.75, 1.0f, 0.5f, 0.25f, 0.3f}},
                      1.0};
  Camera camera = Camera::look_at(Projection::Orthographic, {4, 4, -4}, {4, 4, 4}, {0, 1, 0},
                                  30, 4, 8, 8);
  Step() {
    std::vector<float> v(9 * 9 * 9);
    for (size_t i = 0; i < v.size(); ++i) v[i] = i / (9 * 9) >= 5 ? 1.0f : 0.0f;
    const ValueWindow w{0, 1};
    volume = Volume::from_floats({9, 9, 9}, {1, 1, 1}, std::move(v), &w);
  }
  WorkCounters render(Classification classification, Interpolation interpolation,
                      bool shading) const {
    RendererOptions o = test::reference_options(0.5, 4);
    o.params.classification = classification;
    o.params.interpolation = interpolation;
    o.params.shading.enabled = shading;
    o.params.empty_skip = false;
    WorkCounters wc;
    Renderer(*volume, tf, o).render(camera, 1, &wc);
    return wc;
  }
};

constexpr uint64_t kRays = 64, kSegments = kRays * 16;
constexpr auto kPost = Classification::PostClassification, kPre = Classification::Preintegrated;

}  // namespace

TEST_CASE("post counters: the segments and visible segments of post-classified renders only",
          "[render][post][counters]") {
  const Step scene;
  for (const Interpolation interpolation : {Interpolation::Trilinear, Interpolation::Nearest})
    for (const bool shading : {false, true}) {
      INFO("nearest " << (interpolation == Interpolation::Nearest) << ", shading " << shading);
      const WorkCounters post = scene.render(kPost, interpolation, shading);
      CHECK(post.segments == kSegments);
      CHECK(post.post_segments == kSegments);
      CHECK(post.visible_segments == 7 * kRays);
      CHECK(post.post_visible_segments == 7 * kRays);
      // The interpolation's counts are its own, whatever the classification.
      const bool nearest = interpolation == Interpolation::Nearest;
      CHECK(post.nearest_segments == (nearest ? kSegments : 0));
      const WorkCounters pre = scene.render(kPre, interpolation, shading);
      CHECK(pre.segments == kSegments);
      CHECK(pre.post_segments == 0);
      CHECK(pre.post_visible_segments == 0);
      // Pre-integration sees the segment [4, 4.5) reach the opaque values too: 8 per ray.
      CHECK(pre.visible_segments == 8 * kRays);
    }
  // A sum keeps each kind's share.
  WorkCounters sum = scene.render(kPost, Interpolation::Trilinear, true);
  sum += scene.render(kPre, Interpolation::Trilinear, true);
  CHECK(sum.segments == 2 * kSegments);
  CHECK(sum.post_segments == kSegments);
  CHECK(sum.visible_segments == 15 * kRays);
  CHECK(sum.post_visible_segments == 7 * kRays);
}
