// The shading's cosine on the AVX-512 marcher (shading@normalisation, docs/numerics.md "The
// shading's cosine"): where ShadingParams::approximate_cosine allows, c = |g.l| / |g| comes from
// an approximate reciprocal square root refined by one Newton step. Opacity is never shaded, so
// work counters and transmittance are those of the exact quotient bit for bit, and every colour
// channel within ShadingParams::cosine_error_bound of it; a highlight too sharp for the budget
// gets the exact quotient. The scalar marcher always divides.
#include <catch2/catch.hpp>
#include <cmath>
#include <cstring>
#include <fstream>
#include <memory>
#include <string>

#include "kernel/data/dataset.h"
#include "kernel/render/node_renderer.h"
#include "kernel/render/renderer.h"
#include "kernel/scene/scene.h"
#include "kernel/util/error.h"
#include "tests/cpp/test_support.h"

using namespace sortlast;

namespace {

struct Frame {
  FloatImage image;
  WorkCounters work;
};

// One thread, the AVX-512 marcher, the given shading.
Frame render(const Renderer& r, const Camera& camera, const ShadingParams& shading) {
  FrameContext ctx = r.context(camera);
  ctx.params.marcher = MarcherChoice::Vector;
  ctx.params.shading = shading;
  Frame f{FloatImage(camera.width(), camera.height()), {}};
  f.work = render_node(ctx, r.visible_order(camera), f.image, 1);
  return f;
}

using test::colour_error;
using test::same_transmittance;

// True, with the message CTest reports as skipped (tests/CMakeLists.txt), where this host has
// no AVX-512 marcher to test.
bool skipped_without_vector_marcher() {
  if (vector_marcher_available()) return false;
  WARN("SKIPPED: this host has no AVX-512 marcher");
  return true;
}

bool same_image(const FloatImage& a, const FloatImage& b) {
  return std::memcmp(a.pixels().data(), b.pixels().data(), a.pixels().size() * sizeof(RgbT)) == 0;
}

ShadingParams with(Normalisation n, float power = 20.0f, float specular = 0.2f) {
  ShadingParams sh;
  sh.normalisation = n;
  sh.power = power;
  sh.specular = specular;
  return sh;
}

// The Debian head CT under its tents, and a supernova field with experiments/scenes/
// supernova.xml's isosurfaces and view, each at half a voxel's step.
struct Scenes {
  std::unique_ptr<VolumeSource> head = open_dataset(dataset_from_options("head-ct", {}));
  SceneSpec supernova_scene = load_scene(std::string(SORTLAST_SOURCE_DIR) +
                                         "/experiments/scenes/supernova.xml");
  std::unique_ptr<VolumeSource> supernova =
      open_dataset(dataset_from_options("supernova", {"size=64", "seed=3"}));

  static RendererOptions options(const VolumeSource& v) {
    RendererOptions o;
    o.params.step_mm = 0.5 * v.info().min_spacing();
    o.brick_size = 16;
    return o;
  }
  Renderer head_renderer() const {
    return Renderer(*head, *transfer_function_preset("head-tents"), options(*head));
  }
  Renderer supernova_renderer() const {
    return Renderer(*supernova, supernova_scene.transfer_function, options(*supernova));
  }
};

}  // namespace

TEST_CASE("shading cosine: the approximation is taken only within its error budget",
          "[render][shading]") {
  const ShadingParams defaults;
  CHECK(defaults.normalisation == Normalisation::Auto);
  // 2^-21 (0.7 + 20 * 0.2 (1 + 20 * 2^-21)): 2.2e-6, a 0.0006th of an 8-bit step.
  CHECK(defaults.cosine_error_bound() ==
        Approx(0x1p-21 * (0.7 + 4.0 * (1.0 + 20.0 * 0x1p-21))).epsilon(1e-6));
  CHECK(defaults.approximate_cosine());
  CHECK_FALSE(with(Normalisation::Exact).approximate_cosine());
  ShadingParams off;
  off.enabled = false;
  CHECK_FALSE(off.approximate_cosine());
  // The budget is 0.05/255: diffuse + power * specular up to about 410.
  CHECK(with(Normalisation::Auto, 400.0f, 1.0f).approximate_cosine());
  CHECK_FALSE(with(Normalisation::Auto, 1024.0f, 1.0f).approximate_cosine());
  CHECK(with(Normalisation::Auto, 1024.0f, 1.0f).cosine_error_bound() > kCosineErrorBudget);
}

TEST_CASE("shading cosine: the AVX-512 marcher's approximate cosine stays within its bound",
          "[render][shading]") {
  if (skipped_without_vector_marcher()) return;
  const Scenes s;
  const ShadingParams approximate = with(Normalisation::Auto);
  REQUIRE(approximate.approximate_cosine());
  // The exact quotient's own float rounding (a division and a square root, each within half an
  // ulp) comes on top of the bound, which is against the real-number cosine.
  const double slack = 4.0 * 0x1p-24 * (approximate.diffuse + approximate.power *
                                                                   approximate.specular);
  const Renderer head = s.head_renderer(), supernova = s.supernova_renderer();
  const Camera head_camera = make_camera(CameraSpec{}, s.head->info(), 160, 120);
  const Camera supernova_camera =
      make_camera(s.supernova_scene.camera, s.supernova->info(), 160, 120);
  for (const auto& [name, renderer, camera] :
       {std::tuple{"head CT", &head, &head_camera},
        std::tuple{"supernova", &supernova, &supernova_camera}}) {
    INFO(name);
    const Frame exact = render(*renderer, *camera, with(Normalisation::Exact));
    const Frame fast = render(*renderer, *camera, approximate);
    REQUIRE(exact.work.lit_segments > 10000);
    CHECK(fast.work == exact.work);
    CHECK(same_transmittance(fast.image, exact.image));
    const double err = colour_error(fast.image, exact.image);
    UNSCOPED_INFO(name << ": largest colour difference " << err << " against a bound of "
                       << approximate.cosine_error_bound());
    CHECK(err > 0);  // the approximation is in use
    // A reciprocal square root without its Newton step reached 2.5e-5 on the head CT (ten
    // times the bound); with it, 1.2e-7.
    CHECK(err <= approximate.cosine_error_bound() + slack);
  }
}

TEST_CASE("shading cosine: a highlight too sharp for the budget is shaded exactly",
          "[render][shading]") {
  if (skipped_without_vector_marcher()) return;
  const Scenes s;
  const Renderer r = s.head_renderer();
  const Camera camera = make_camera(CameraSpec{}, s.head->info(), 96, 72);
  const ShadingParams sharp = with(Normalisation::Auto, 1024.0f, 1.0f);
  REQUIRE_FALSE(sharp.approximate_cosine());
  const Frame exact = render(r, camera, with(Normalisation::Exact, 1024.0f, 1.0f));
  const Frame auto_frame = render(r, camera, sharp);
  REQUIRE(exact.work.lit_segments > 1000);
  CHECK(same_image(auto_frame.image, exact.image));
  // And the default budget does take the approximation on the same scene.
  CHECK_FALSE(same_image(render(r, camera, with(Normalisation::Auto)).image,
                         render(r, camera, with(Normalisation::Exact)).image));
}

TEST_CASE("shading cosine: shading@normalisation is read from a scene, a bad value located",
          "[render][shading]") {
  const test::TempDir dir;
  auto scene_with = [&](const std::string& value) {
    const std::string path = dir.file("scene-" + value + ".xml");
    std::ofstream(path) << "<scene>\n  <dataset name=\"head-ct\"/>\n"
                           "  <transfer_function preset=\"head-tents\"/>\n"
                           "  <shading normalisation=\"" << value << "\"/>\n</scene>\n";
    return path;
  };
  CHECK(load_scene(scene_with("exact")).renderer.params.shading.normalisation ==
        Normalisation::Exact);
  CHECK(load_scene(scene_with("auto")).renderer.params.shading.normalisation ==
        Normalisation::Auto);
  try {
    load_scene(scene_with("fast"));
    FAIL("a bad normalisation was accepted");
  } catch (const UserError& e) {
    const std::string what = e.what();
    INFO(what);
    CHECK(what.find("normalisation") != std::string::npos);
    CHECK(what.find(":4") != std::string::npos);  // the line of <shading>
  }
}
