// The two marchers against each other, as kernel/render/march_avx512.cpp's header states them:
// the AVX-512 marcher's image agrees with the scalar marcher's to at most kMarcherUlps float
// ulps in every channel of every pixel, and their work counters are equal but for empty_leaps,
// which counts each marcher's own unit of skipping (WorkCounters). Scenes: the Debian
// head CT (the fixture of tests/cpp/data/test_head_ct.cpp) and a supernova, each with the
// default settings and with the optional work savings off.
//
// The scalar marcher runs on every host: render@marcher = scalar forces it where auto would
// pick the AVX-512 marcher. On a host without AVX-512 the agreement cases print kSkipped and
// stop, which CTest reports as skipped (tests/CMakeLists.txt); auto must then be the scalar
// marcher, and asking for the vector one a located user error.
#include <catch2/catch.hpp>

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "kernel/data/dataset.h"
#include "kernel/render/node_renderer.h"
#include "kernel/render/renderer.h"
#include "kernel/scene/scene.h"
#include "kernel/util/error.h"

using namespace sortlast;

namespace {

// The bound of march_avx512.cpp's header.
constexpr int64_t kMarcherUlps = 4;

// Distance of two floats in units in the last place: how many floats lie between them.
int64_t ulp_distance(float a, float b) {
  auto ordered = [](float f) {
    const int32_t i = std::bit_cast<int32_t>(f);
    return i < 0 ? int64_t(std::numeric_limits<int32_t>::min()) - i : int64_t(i);
  };
  return std::abs(ordered(a) - ordered(b));
}

struct Render {
  FloatImage image;
  WorkCounters work;
};

// One thread: the counters of skipped rays then do not depend on the schedule either.
Render render(const Renderer& r, const Camera& camera, RenderParams params,
              MarcherChoice marcher) {
  FrameContext ctx = r.context(camera);
  ctx.params = params;
  ctx.params.marcher = marcher;
  Render out{FloatImage(camera.width(), camera.height()), {}};
  out.work = render_node(ctx, r.visible_order(camera), out.image, 1);
  return out;
}

bool same_bits(const FloatImage& a, const FloatImage& b) {
  return std::memcmp(a.pixels().data(), b.pixels().data(), a.pixels().size() * sizeof(RgbT)) == 0;
}

// The largest ulp distance over every channel of every pixel, and where.
struct Agreement {
  int64_t ulps = 0;
  int x = 0, y = 0;
};
Agreement agreement(const FloatImage& a, const FloatImage& b) {
  Agreement worst;
  for (int y = 0; y < a.height(); ++y)
    for (int x = 0; x < a.width(); ++x) {
      const RgbT& p = a.row(y)[x];
      const RgbT& q = b.row(y)[x];
      for (int64_t d : {ulp_distance(p.r, q.r), ulp_distance(p.g, q.g), ulp_distance(p.b, q.b),
                        ulp_distance(p.t, q.t)})
        if (d > worst.ulps) worst = {d, x, y};
    }
  return worst;
}

// The settings each scene is rendered with: the defaults, and every optional saving off
// (no empty-space skipping, shading of every segment, no termination).
std::vector<std::pair<std::string, RenderParams>> variants(const RenderParams& base) {
  RenderParams all_work = base;
  all_work.empty_skip = false;
  all_work.shading_skip = false;
  all_work.termination = Termination::Off;
  return {{"default settings", base}, {"no empty skip, no shading skip, no termination", all_work}};
}

// The message of an agreement case that cannot run here (CTest's SKIP_REGULAR_EXPRESSION).
constexpr const char* kSkipped = "SKIPPED: this host has no AVX-512 marcher";

// Without AVX-512: the scalar marcher renders, auto is the scalar marcher, vector is refused.
void check_scalar_marcher(const std::string& scene, const Renderer& r, const Camera& camera) {
  for (auto [name, params] : variants(r.options().params)) {
    INFO(scene << ", " << name);
    const Render scalar = render(r, camera, params, MarcherChoice::Scalar);
    CHECK(scalar.work.segments > 0);
    CHECK(scalar.work.visible_segments > 0);
    if (vector_marcher_available()) continue;  // the agreement cases compare it
    const Render automatic = render(r, camera, params, MarcherChoice::Auto);
    CHECK(same_bits(automatic.image, scalar.image));
    CHECK(automatic.work == scalar.work);
    params.marcher = MarcherChoice::Vector;
    CHECK_THROWS_WITH(check_marcher(params, SourceLocation{"s.xml", 3, "render@marcher"}),
                      Catch::Matchers::Contains("s.xml:3") &&
                          Catch::Matchers::Contains("render@marcher") &&
                          Catch::Matchers::Contains("AVX-512"));
  }
}

// Equal counters, except each marcher's own unit of skipping.
bool same_work_but_leaps(WorkCounters a, WorkCounters b) {
  a.empty_leaps = b.empty_leaps = 0;
  return a == b;
}

// With AVX-512: both marchers, compared with the header's bound; auto is the vector marcher.
void check_marchers_agree(const std::string& scene, const Renderer& r, const Camera& camera) {
  for (auto [name, params] : variants(r.options().params)) {
    INFO(scene << ", " << name);
    const Render scalar = render(r, camera, params, MarcherChoice::Scalar);
    REQUIRE(scalar.work.visible_segments > 0);
    const Render vector = render(r, camera, params, MarcherChoice::Vector);
    CHECK(same_bits(render(r, camera, params, MarcherChoice::Auto).image, vector.image));
    CHECK(same_work_but_leaps(vector.work, scalar.work));
    // Both leap, and the vector marcher's 64-point windows are fewer than the scalar leaps.
    CHECK(vector.work.empty_leaps <= scalar.work.empty_leaps);
    CHECK((vector.work.empty_leaps > 0) == (scalar.work.empty_leaps > 0));
    const Agreement a = agreement(vector.image, scalar.image);
    INFO("largest difference " << a.ulps << " ulps, at pixel (" << a.x << ", " << a.y << ")");
    CHECK(a.ulps <= kMarcherUlps);
  }
}

// The head CT fixture: the Debian cranium, its tents, the default front view at 128x96.
struct HeadCt {
  std::unique_ptr<VolumeSource> volume = open_dataset(dataset_from_options("head-ct", {}));
  Renderer renderer{*volume, *transfer_function_preset("head-tents"), options(*volume)};
  Camera camera = make_camera(CameraSpec{}, volume->info(), 128, 96);

  static RendererOptions options(const VolumeSource& v) {
    RendererOptions o;
    o.params.step_mm = 0.5 * v.info().min_spacing();
    return o;
  }
};

// experiments/scenes/supernova.xml's transfer function and view on a 96^3 field.
struct Supernova {
  SceneSpec scene = load_scene(std::string(SORTLAST_SOURCE_DIR) +
                               "/experiments/scenes/supernova.xml");
  std::unique_ptr<VolumeSource> volume =
      open_dataset(dataset_from_options("supernova", {"size=96", "seed=1"}));
  Renderer renderer{*volume, scene.transfer_function, options(*volume)};
  Camera camera = make_camera(scene.camera, volume->info(), 128, 96);

  static RendererOptions options(const VolumeSource& v) {
    RendererOptions o;
    o.params.step_mm = 0.5 * v.info().min_spacing();
    o.brick_size = 16;
    return o;
  }
};

// check_marchers_agree on a scene (HeadCt, Supernova), built only where there is a vector
// marcher to compare.
template <class Scene>
void check_marchers_agree_on(const char* name) {
  if (!vector_marcher_available()) {
    WARN(kSkipped);
    return;
  }
  const Scene scene;
  check_marchers_agree(name, scene.renderer, scene.camera);
}

}  // namespace

TEST_CASE("the scalar marcher renders the head CT and a supernova on every host",
          "[render][marchers][head-ct]") {
  const HeadCt head;
  check_scalar_marcher("head CT", head.renderer, head.camera);
  const Supernova supernova;
  check_scalar_marcher("supernova", supernova.renderer, supernova.camera);
}

TEST_CASE("the marchers agree on the Debian head CT", "[render][marchers][head-ct]") {
  check_marchers_agree_on<HeadCt>("head CT");
}

TEST_CASE("the marchers agree on a supernova", "[render][marchers]") {
  check_marchers_agree_on<Supernova>("supernova");
}

TEST_CASE("render@marcher: auto, scalar or vector, a bad value a located error",
          "[render][marchers][errors]") {
  const std::string head = "<scene><dataset generator=\"supernova\" size=\"8\"/>"
                           "<transfer_function preset=\"head-tents\"/>";
  auto parse = [&](const std::string& render) {
    const XmlDocument doc = XmlDocument::parse(head + render + "</scene>", "m.xml");
    return parse_scene_elements(doc.root("scene")).renderer.params.marcher;
  };
  CHECK(parse("") == MarcherChoice::Auto);
  CHECK(parse("<render marcher=\"scalar\"/>") == MarcherChoice::Scalar);
  CHECK_THROWS_WITH(parse("<render marcher=\"simd\"/>"),
                    Catch::Matchers::Contains("m.xml:1") &&
                        Catch::Matchers::Contains("render@marcher") &&
                        Catch::Matchers::Contains("'simd'"));
  CHECK_THROWS_WITH(parse("<render interpolation=\"nearest\" marcher=\"vector\"/>"),
                    Catch::Matchers::Contains("m.xml:1") &&
                        Catch::Matchers::Contains("render@marcher"));
  if (vector_marcher_available())
    CHECK(parse("<render marcher=\"vector\"/>") == MarcherChoice::Vector);
  else
    CHECK_THROWS_WITH(parse("<render marcher=\"vector\"/>"),
                      Catch::Matchers::Contains("render@marcher") &&
                          Catch::Matchers::Contains("AVX-512"));
}
