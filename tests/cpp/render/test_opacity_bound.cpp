// The opacity bound (kernel/render/opacity_bound.h): it must never claim "no opaque pixel" for
// a scene whose render makes one, and it proves so for a faint scene.
#include "kernel/render/opacity_bound.h"

#include <algorithm>
#include <cmath>
#include <catch2/catch.hpp>

#include "tests/cpp/test_support.h"

namespace sortlast {
namespace {

// Opaque from 0.2 up, reaching `opacity` per mm at 0.6, over the smooth volume's values.
TransferFunction ramp_tf(float opacity) {
  return TransferFunction({{0.20, 1.0f, 0.8f, 0.6f, 0.0f}, {0.60, 1.0f, 0.8f, 0.6f, opacity}},
                          1.0);
}

struct Case {
  OpacityBound bound;
  float opaque_t = 0;
  float min_transmittance = 1;  // over the rendered frame's pixels
};

Case render_case(const Volume& volume, float opacity, Classification classification) {
  RendererOptions options = test::renderer_options(0.5, 16, true);
  options.params.classification = classification;
  const Renderer renderer(volume, ramp_tf(opacity), options);
  Case c;
  c.bound = opacity_bound(renderer);
  c.opaque_t = options.params.opaque_transmittance();
  for (const double azimuth : {0.0, 37.0}) {
    const FloatImage image =
        renderer.render(test::orbit_camera(volume.info(), azimuth, 20, 48, 48), 1);
    for (const RgbT& p : image.pixels()) c.min_transmittance = std::min(c.min_transmittance, p.t);
  }
  return c;
}

TEST_CASE("the opacity bound never hides an opaque pixel", "[render][opacity_bound]") {
  const auto volume = test::smooth_volume({32, 32, 32}, {1, 1, 1});
  int proven = 0, opaque = 0;
  for (const Classification k : {Classification::Preintegrated,
                                 Classification::PostClassification})
    for (const float opacity : {0.0005f, 0.002f, 0.01f, 0.05f, 0.3f, 0.9f}) {
      const Case c = render_case(*volume, opacity, k);
      INFO("opacity " << opacity << ", classification " << to_string(k) << ": bound "
                      << c.bound.min_transmittance << ", rendered " << c.min_transmittance);
      CHECK(float(c.bound.min_transmittance) <= c.min_transmittance);  // float: as rendered
      const bool rendered_opaque = c.min_transmittance <= c.opaque_t;
      if (rendered_opaque) CHECK(c.bound.may_become_opaque(c.opaque_t));
      proven += !c.bound.may_become_opaque(c.opaque_t);
      opaque += rendered_opaque;
    }
  CHECK(proven >= 2);  // the faint scenes are proven clear (the bound is of use)
  CHECK(opaque >= 2);  // and the dense ones do go opaque (the check above is exercised)
}

TEST_CASE("the opacity bound counts the segments of the longest ray", "[render][opacity_bound]") {
  const auto volume = test::smooth_volume({32, 32, 32}, {1, 1, 1});
  const Renderer renderer(*volume, ramp_tf(0.05f), test::renderer_options(0.5, 16, true));
  const OpacityBound b = opacity_bound(renderer);
  // Diagonal sqrt(3) * 31 mm at 0.5 mm: 108 segments, 2 ends, 2 x 3 bricks crossed.
  CHECK(b.max_segments == 108 + 2 + 6);
  CHECK(b.max_segment_alpha > 0.0);
  CHECK(b.max_segment_alpha <= 1.0);
  // Never looser than every segment at the densest brick's opacity.
  CHECK(b.min_transmittance >=
        Approx(std::pow(1 - b.max_segment_alpha, double(b.max_segments))).epsilon(1e-9));
  CHECK_FALSE(OpacityBound{0.5, 10, 0.5}.may_become_opaque(-1.0f));  // never opaque
}

}  // namespace
}  // namespace sortlast
