// The reference solver against closed forms (a homogeneous slab, a ramp through a constant
// transfer function: T = exp(-tau d) to 1e-9), its own convergence under halving, and the kernel
// converging to it as the step shrinks.
#include <catch2/catch.hpp>

#include <cmath>

#include "kernel/render/renderer.h"
#include "kernel/verify/reference.h"
#include "tests/cpp/test_support.h"

using namespace sortlast;
using test::volume_of;

namespace {

// Looking down -z at the middle of the volume, orthographic: every central ray crosses the whole
// z extent perpendicularly.
Camera top_view(const VolumeInfo& info, int size) {
  const auto e = info.extent_mm();
  const glm::dvec3 centre(e[0] / 2, e[1] / 2, e[2] / 2);
  return Camera::look_at(Projection::Orthographic, centre + glm::dvec3(0, 0, 100), centre,
                         glm::dvec3(0, 1, 0), 30, std::min(e[0], e[1]) / 2, size, size);
}

// The centre pixel against the closed form of a homogeneous slab, in double.
void check_slab(const ReferenceSolver& solver, const Camera& camera, double tau, double depth_mm,
                const TfSample& c) {
  const ReferencePixel p = solver.pixel(camera, camera.width() / 2, camera.height() / 2);
  const double T = std::exp(-tau * depth_mm);
  CHECK_THAT(p.t, Catch::Matchers::WithinAbs(T, 1e-9));
  CHECK_THAT(p.r, Catch::Matchers::WithinAbs(c.r * (1 - T), 1e-9));
  CHECK_THAT(p.g, Catch::Matchers::WithinAbs(c.g * (1 - T), 1e-9));
  CHECK_THAT(p.b, Catch::Matchers::WithinAbs(c.b * (1 - T), 1e-9));
}

}  // namespace

TEST_CASE("reference: a homogeneous slab gives 1 - exp(-tau d)", "[reference]") {
  const auto vol = volume_of({9, 9, 17}, {1.0, 1.0, 0.75}, [](auto...) { return 0.5; });
  const TransferFunction tf({{0.0, 0.8f, 0.4f, 0.2f, 0.3f}, {1.0, 0.8f, 0.4f, 0.2f, 0.3f}}, 2.0);
  ReferenceOptions o;
  o.shading.enabled = false;
  const ReferenceSolver solver(*vol, tf, o);
  // Per mm (opacity 0.3 per 2 mm); the transfer function holds its values as float.
  const double tau = -std::log(1 - double(0.3f)) / 2.0;
  check_slab(solver, top_view(vol->info(), 9), tau, 16 * 0.75, {0.8f, 0.4f, 0.2f, 0.3f});
}

TEST_CASE("reference: a linear ramp through a constant transfer function is the same slab",
          "[reference]") {
  // The scalar varies along every axis, the transfer function does not: only the path counts.
  const auto vol = volume_of({11, 13, 21}, {0.5, 1.0, 1.25}, [](int64_t x, int64_t y, int64_t z) {
    return 0.1 + 0.02 * double(x) + 0.01 * double(y) + 0.03 * double(z);
  });
  const TransferFunction tf({{0.0, 0.3f, 0.9f, 0.6f, 0.05f}, {1.0, 0.3f, 0.9f, 0.6f, 0.05f}}, 1.0);
  ReferenceOptions o;
  o.shading.enabled = false;
  o.threads = 3;
  const ReferenceSolver solver(*vol, tf, o);
  check_slab(solver, top_view(vol->info(), 7), -std::log(1 - double(0.05f)), 20 * 1.25,
             {0.3f, 0.9f, 0.6f, 0.05f});
}

TEST_CASE("reference: halving the step changes the image by less than 1e-4", "[reference]") {
  const auto vol = test::smooth_volume({24, 20, 18}, {1.0, 1.0, 1.0});
  const Camera camera = test::orbit_camera(vol->info(), 30, 15, 40, 30);
  ReferenceOptions o;
  o.threads = 2;
  double change = 1;
  const FloatImage image = render_reference_checked(*vol, test::shells_tf(), camera, o, change);
  CHECK(change < 1e-4);
  double sum_alpha = 0;
  for (const RgbT& p : image.pixels()) {
    REQUIRE(std::isfinite(p.r));
    REQUIRE(p.t >= 0);
    REQUIRE(p.t <= 1);
    sum_alpha += 1 - p.t;
  }
  CHECK(sum_alpha > 10);  // the scene is not empty
  ReferenceOptions zero;
  zero.step_voxels = 0;
  CHECK_THROWS_AS(render_reference(*vol, test::shells_tf(), camera, zero), UserError);
}

TEST_CASE("reference: the pre-integrated kernel converges to it as the step shrinks",
          "[reference]") {
  const auto vol = test::smooth_volume({32, 28, 24}, {1.0, 1.0, 1.0});
  const Camera camera = test::orbit_camera(vol->info(), 20, 10, 48, 36);
  ReferenceOptions o;
  o.threads = 2;
  const FloatImage reference = render_reference(*vol, test::shells_tf(), camera, o);
  double previous = 1e9;
  for (const double step : {1.0, 0.5, 0.25}) {
    const Renderer renderer(*vol, test::shells_tf(), test::reference_options(step, 16));
    const double error = max_abs_difference(renderer.render(camera, 2), reference);
    INFO("step " << step << ": max abs error " << error);
    CHECK(error < previous);
    previous = error;
  }
  CHECK(previous < 0.02);
}

TEST_CASE("reference: a step in the transfer function inside a cell is integrated exactly, "
          "even at a coarse step",
          "[reference]") {
  // The scalar runs from 0 to 1 along z; the transfer function jumps from nothing to opacity 0.4
  // per mm at 0.5 (two knots 1e-12 apart). Only the path where the scalar is above 0.5 absorbs:
  // z from 10 to 20 mm. The step falls at z = 10 exactly here, so move it off the lattice too.
  for (const double edge : {0.5, 0.5 + 0.37 / 20}) {
    INFO("edge " << edge);
    const auto vol = volume_of({9, 9, 21}, {1.0, 1.0, 1.0},
                               [](int64_t, int64_t, int64_t z) { return double(z) / 20; });
    const TransferFunction tf({{0.0, 0.6f, 0.3f, 0.9f, 0.0f},
                               {edge, 0.6f, 0.3f, 0.9f, 0.0f},
                               {edge + 1e-12, 0.6f, 0.3f, 0.9f, 0.4f},
                               {1.0, 0.6f, 0.3f, 0.9f, 0.4f}},
                              1.0);
    ReferenceOptions o;
    o.shading.enabled = false;
    o.step_voxels = 1.0;  // a whole voxel: only the split at the knot makes this exact
    const ReferenceSolver solver(*vol, tf, o);
    const double depth = (1.0 - edge) * 20;
    check_slab(solver, top_view(vol->info(), 9), -std::log(1 - double(0.4f)), depth,
               {0.6f, 0.3f, 0.9f, 0.4f});
  }
}

// Opacity per sample (unit_length="sample", docs/numerics.md): alpha_tf is what one render step
// takes, so a slab of depth d rendered at step s keeps T = (1 - alpha)^(d / s) whatever s is,
// and the reference, whose own step is much finer, integrates that same extinction.
TEST_CASE("reference: opacity per sample keeps (1 - alpha)^(d / s) at every render step",
          "[reference]") {
  const auto vol = volume_of({9, 9, 17}, {1.0, 1.0, 0.75}, [](auto...) { return 0.5; });
  const TransferFunction per_sample = TransferFunction::opacity_per_sample(
      TransferFunction({{0.0, 0.8f, 0.4f, 0.2f, 0.05f}, {1.0, 0.8f, 0.4f, 0.2f, 0.05f}}, 1.0));
  const double depth_mm = 16 * 0.75, alpha = double(0.05f);
  ReferenceOptions o;
  o.shading.enabled = false;
  for (const double step_mm : {0.75, 0.375}) {
    INFO("render step " << step_mm << " mm");
    const TransferFunction tf = per_sample.for_step(step_mm);
    REQUIRE(tf.unit_length_mm() == step_mm);
    const ReferenceSolver solver(*vol, tf, o);
    check_slab(solver, top_view(vol->info(), 9), -std::log(1 - alpha) / step_mm, depth_mm,
               {0.8f, 0.4f, 0.2f, 0.05f});
    RendererOptions r = test::reference_options(step_mm, 8);
    r.params.shading.enabled = false;
    const Camera camera = top_view(vol->info(), 9);
    const FloatImage image = Renderer(*vol, per_sample, r).render(camera, 1);
    const RgbT& centre = image.at(camera.width() / 2, camera.height() / 2);
    CHECK_THAT(centre.t, Catch::Matchers::WithinAbs(std::pow(1 - alpha, depth_mm / step_mm), 1e-5));
  }
}

TEST_CASE("reference: a per-sample function renders as the same points per step length",
          "[reference]") {
  const auto vol = test::smooth_volume({24, 20, 18}, {1.0, 1.0, 1.0});
  const Camera camera = make_camera(CameraSpec{}, vol->info(), 32, 24);
  const RendererOptions r = test::reference_options(0.5, 8);
  const FloatImage per_sample =
      Renderer(*vol, TransferFunction::opacity_per_sample(test::shells_tf()), r).render(camera, 1);
  const TransferFunction per_half_mm(test::shells_tf().points(), 0.5);
  CHECK(max_abs_difference(per_sample, Renderer(*vol, per_half_mm, r).render(camera, 1)) == 0);
  // Its unit length is the step: asking for it before the step is known is a bug, not a guess.
  CHECK_THROWS_AS(TransferFunction::opacity_per_sample(test::shells_tf()).unit_length_mm(),
                  InternalError);
  CHECK_THROWS_AS(ReferenceSolver(*vol, TransferFunction::opacity_per_sample(test::shells_tf()),
                                  ReferenceOptions{}),
                  InternalError);
  CHECK(TransferFunction::opacity_per_sample(test::shells_tf()).to_string() ==
        "8 points, opacity per sample");
}

TEST_CASE("reference: leaving out transparent cells and pieces changes no bit of the pixels",
          "[reference]") {
  // Voxels on a coarse grid of values with noise between, a slab at an edge of a transparent
  // interval and one a millionth inside the opaque side, and transfer functions whose
  // transparent intervals end exactly on some of those values, on either side of an opaque
  // band: cells whose corners touch an interval's edge, and monotone pieces that end on it.
  const auto vol = volume_of({19, 17, 21}, {1.0, 0.8, 1.2}, [](int64_t x, int64_t y, int64_t z) {
    const uint64_t h = uint64_t(x * 73856093 ^ y * 19349663 ^ z * 83492791) % 1000;
    if (x >= 3 && x <= 5) return 0.5;
    if (x >= 12 && x <= 13) return 0.5 + 1e-6;
    return (x + y + z) % 3 == 0 ? double(h % 5) / 4 : double(h) / 999;
  });
  const std::vector<TransferFunction> tfs = {
      TransferFunction({{0.0, 0.2f, 0.5f, 0.9f, 0.0f},
                        {0.5, 0.2f, 0.5f, 0.9f, 0.0f},
                        {0.6, 0.9f, 0.5f, 0.2f, 0.3f},
                        {0.75, 0.9f, 0.5f, 0.2f, 0.0f},
                        {1.0, 0.9f, 0.5f, 0.2f, 0.0f}},
                       1.0),
      // A step at a voxel value: opaque from 0.25 on, nothing below.
      TransferFunction({{0.0, 0.7f, 0.7f, 0.7f, 0.0f},
                        {0.25, 0.7f, 0.7f, 0.7f, 0.0f},
                        {0.25, 0.7f, 0.7f, 0.7f, 0.2f},
                        {1.0, 0.7f, 0.7f, 0.7f, 0.2f}},
                       2.0)};
  const Camera camera = test::orbit_camera(vol->info(), 35, 20, 40, 32);
  for (size_t i = 0; i < tfs.size(); ++i) {
    INFO("transfer function " << i);
    ReferenceOptions all;
    all.step_voxels = 1.0 / 8;
    all.skip_transparent = false;
    ReferenceOptions skipping = all;
    skipping.skip_transparent = true;
    const ReferenceSolver every(*vol, tfs[i], all), fewer(*vol, tfs[i], skipping);
    int differing = 0, absorbing = 0;
    for (int y = 0; y < camera.height(); ++y)
      for (int x = 0; x < camera.width(); ++x) {
        const ReferencePixel a = every.pixel(camera, x, y), b = fewer.pixel(camera, x, y);
        if (a.r != b.r || a.g != b.g || a.b != b.b || a.t != b.t) ++differing;
        if (a.t < 1) ++absorbing;
      }
    CHECK(absorbing > 200);  // the scene is not empty
    CHECK(differing == 0);
  }
}
