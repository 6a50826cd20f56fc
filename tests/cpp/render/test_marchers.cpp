// The two marchers against each other, as kernel/render/march_avx512.cpp's header states them:
// the AVX-512 marcher's image agrees with the scalar marcher's to at most kMarcherUlps float
// ulps in every channel of every pixel, and their work counters are equal but for empty_leaps,
// which counts each marcher's own unit of skipping (WorkCounters). Scenes: the Debian
// head CT (the fixture of tests/cpp/data/test_head_ct.cpp) and a supernova, each with the
// default settings and with the optional work savings off, in every kind of segment (trilinear
// or nearest, pre-integrated or post-classified); random voxels sampled at exact halves of a
// voxel, where nearest interpolation's rounding decides every sample; and post-classified
// samples between two of the AVX-512 marcher's blocks of table entries.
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
#include <random>
#include <string>
#include <vector>

#include "kernel/data/dataset.h"
#include "kernel/render/node_renderer.h"
#include "kernel/render/renderer.h"
#include "kernel/scene/scene.h"
#include "kernel/util/error.h"
#include "tests/cpp/test_support.h"

using namespace sortlast;

namespace {

// The bound of march_avx512.cpp's header. It holds where the scalar marcher's sums are
// contracted into FMAs as the vector marcher's are: a build for an FMA CPU (SORTLAST_NATIVE,
// -march=native, as bootstrap.sh builds). A portable build rounds each of the scalar marcher's
// products apart; there the two differed by up to 284 ulps on these scenes (4.2e-7 at most in
// absolute terms, on this project's AVX-512 host), so such a build holds them to a hundredth of
// the 8-bit output's step instead (3.9e-5, absolute: 90 times what was measured).
constexpr int64_t kMarcherUlps = 4;
#if defined(__FMA__)
constexpr bool kScalarContracted = true;
#else
constexpr bool kScalarContracted = false;
#endif
constexpr double kPortableMaxAbs = 1.0 / (255.0 * 100.0);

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

// One thread: the counters of skipped rays then do not depend on the schedule either. The
// shading's cosine exact (shading@normalisation): the header's bound is the exact quotient's; the
// approximate one has its own, test_shading_cosine.cpp's.
Render render(const Renderer& r, const Camera& camera, RenderParams params,
              MarcherChoice marcher) {
  FrameContext ctx = r.context(camera);
  ctx.params = params;
  ctx.params.marcher = marcher;
  ctx.params.shading.normalisation = Normalisation::Exact;
  Render out{FloatImage(camera.width(), camera.height()), {}};
  out.work = render_node(ctx, r.visible_order(camera), out.image, 1);
  return out;
}

bool same_bits(const FloatImage& a, const FloatImage& b) {
  return std::memcmp(a.pixels().data(), b.pixels().data(), a.pixels().size() * sizeof(RgbT)) == 0;
}

// The largest ulp distance over every channel of every pixel, and where; the largest absolute
// difference.
struct Agreement {
  int64_t ulps = 0;
  int x = 0, y = 0;
  double max_abs = 0;
};
Agreement agreement(const FloatImage& a, const FloatImage& b) {
  Agreement worst;
  for (int y = 0; y < a.height(); ++y)
    for (int x = 0; x < a.width(); ++x) {
      const RgbT& p = a.row(y)[x];
      const RgbT& q = b.row(y)[x];
      for (int64_t d : {ulp_distance(p.r, q.r), ulp_distance(p.g, q.g), ulp_distance(p.b, q.b),
                        ulp_distance(p.t, q.t)})
        if (d > worst.ulps) {
          worst.ulps = d;
          worst.x = x;
          worst.y = y;
        }
      for (float d : {p.r - q.r, p.g - q.g, p.b - q.b, p.t - q.t})
        worst.max_abs = std::max(worst.max_abs, double(std::abs(d)));
    }
  return worst;
}

// The header's bound in a build that contracts as the vector marcher does, else the portable one.
bool within_bound(const Agreement& a) {
  return kScalarContracted ? a.ulps <= kMarcherUlps : a.max_abs <= kPortableMaxAbs;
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

// The vector marcher's render against the scalar marcher's (`scalar`, of the same renderer,
// camera and params): equal work but for empty_leaps, images within the header's bound.
void check_vector_agrees(const Renderer& r, const Camera& camera, const RenderParams& params,
                         const Render& scalar) {
  const Render vector = render(r, camera, params, MarcherChoice::Vector);
  CHECK(same_work_but_leaps(vector.work, scalar.work));
  const Agreement a = agreement(vector.image, scalar.image);
  INFO("largest difference " << a.ulps << " ulps, at pixel (" << a.x << ", " << a.y
                              << "); largest absolute " << a.max_abs);
  CHECK(within_bound(a));
}

// The kind's own counters of the scalar marcher's render (the reference the vector marcher's
// must equal): every segment a nearest one when nearest, every segment and visible segment a
// post one when post-classified, none otherwise.
void check_kind_counters(const WorkCounters& w, const RenderParams& params) {
  const bool nearest = params.interpolation == Interpolation::Nearest;
  const bool post = params.classification == Classification::PostClassification;
  CHECK(w.nearest_segments == (nearest ? w.segments : 0));
  CHECK(w.nearest_shaded_segments == (nearest ? w.shaded_segments : 0));
  CHECK(w.post_segments == (post ? w.segments : 0));
  CHECK(w.post_visible_segments == (post ? w.visible_segments : 0));
}

// With AVX-512: both marchers, compared with the header's bound; auto is the vector marcher.
// `interpolation`: the renders' (the renderer's classification is its own: its tables and empty
// maps are built for it).
void check_marchers_agree(const std::string& scene, const Renderer& r, const Camera& camera,
                          Interpolation interpolation) {
  RenderParams base = r.options().params;
  base.interpolation = interpolation;
  for (auto [name, params] : variants(base)) {
    INFO(scene << ", " << to_string(params.interpolation) << ", "
               << to_string(params.classification) << ", " << name);
    const Render scalar = render(r, camera, params, MarcherChoice::Scalar);
    REQUIRE(scalar.work.visible_segments > 0);
    check_kind_counters(scalar.work, params);
    const Render vector = render(r, camera, params, MarcherChoice::Vector);
    CHECK(same_bits(render(r, camera, params, MarcherChoice::Auto).image, vector.image));
    CHECK(same_work_but_leaps(vector.work, scalar.work));
    // Both leap, and the vector marcher's 64-point windows are fewer than the scalar leaps.
    CHECK(vector.work.empty_leaps <= scalar.work.empty_leaps);
    CHECK((vector.work.empty_leaps > 0) == (scalar.work.empty_leaps > 0));
    const Agreement a = agreement(vector.image, scalar.image);
    INFO("largest difference " << a.ulps << " ulps, at pixel (" << a.x << ", " << a.y
                                << "); largest absolute " << a.max_abs);
    CHECK(within_bound(a));
  }
}

// The head CT fixture: the Debian cranium, its tents, the default front view at 128x96; its
// renderer classifies as asked.
struct HeadCt {
  explicit HeadCt(Classification k = Classification::Preintegrated,
                  GradientEncoding g = GradientEncoding::Float32)
      : renderer(*volume, *transfer_function_preset("head-tents"), options(*volume, k, g)) {}
  std::unique_ptr<VolumeSource> volume = open_dataset(dataset_from_options("head-ct", {}));
  Renderer renderer;
  Camera camera = make_camera(CameraSpec{}, volume->info(), 128, 96);

  static RendererOptions options(const VolumeSource& v, Classification k, GradientEncoding g) {
    RendererOptions o;
    o.params.step_mm = 0.5 * v.info().min_spacing();
    o.params.classification = k;
    o.params.gradient = g;
    return o;
  }
};

// experiments/scenes/supernova.xml's transfer function and view on a 96^3 field.
struct Supernova {
  explicit Supernova(Classification k = Classification::Preintegrated,
                     GradientEncoding g = GradientEncoding::Float32)
      : renderer(*volume, scene.transfer_function, options(*volume, k, g)) {}
  SceneSpec scene = load_scene(std::string(SORTLAST_SOURCE_DIR) +
                               "/experiments/scenes/supernova.xml");
  std::unique_ptr<VolumeSource> volume =
      open_dataset(dataset_from_options("supernova", {"size=96", "seed=1"}));
  Renderer renderer;
  Camera camera = make_camera(scene.camera, volume->info(), 128, 96);

  static RendererOptions options(const VolumeSource& v, Classification k, GradientEncoding g) {
    RendererOptions o;
    o.params.step_mm = 0.5 * v.info().min_spacing();
    o.params.classification = k;
    o.params.gradient = g;
    o.brick_size = 16;
    return o;
  }
};

// check_marchers_agree on a scene (HeadCt, Supernova) in one kind of segment and gradient
// encoding, built only where there is a vector marcher to compare.
template <class Scene>
void check_marchers_agree_on(const char* name, Interpolation i, Classification k,
                             GradientEncoding g = GradientEncoding::Float32) {
  if (!vector_marcher_available()) {
    WARN(kSkipped);
    return;
  }
  INFO(to_string(g) << " gradients");
  const Scene scene(k, g);
  check_marchers_agree(name, scene.renderer, scene.camera, i);
}

// Random voxels (no two neighbours alike, so a wrong voxel shows in value and gradient) under
// an orthographic view along +z whose rays run through voxel centres' halves: every sample has
// x and y at i + 0.5 exactly, and at a step of half a voxel every other one z too. Nearest
// interpolation rounds those halves up (nearest_index); a marcher that rounded them down, to
// even, or by another test than w >= 0.5 would read another voxel there. Opacity everywhere, and
// colour varying with the value, so every such voxel counts in the image.
struct HalfVoxels {
  std::unique_ptr<Volume> volume;
  TransferFunction tf{{{0.0, 1.0f, 0.2f, 0.1f, 0.05f}, {1.0, 0.1f, 0.4f, 1.0f, 0.5f}}, 1.0};
  // 8 mm high at 8 pixels: pixel centres at x, y = 0.5, 1.5, ..., 7.5, samples at
  // z = 0, 0.5, ..., 7.5 (and the last segments' back samples at 8), all exact.
  Camera camera = camera_at(0);
  // The same view moved by `shift` mm along every axis (the tests' check that the samples sit
  // on the rounding's edge).
  static Camera camera_at(double shift) {
    return Camera::look_at(Projection::Orthographic, {4 + shift, 4 + shift, -4 + shift},
                           {4 + shift, 4 + shift, 4 + shift}, {0, 1, 0}, 30, 8, 8, 8);
  }
  HalfVoxels() {
    std::mt19937 rng(11);
    std::uniform_real_distribution<float> u(0, 1);
    std::vector<float> v(9 * 9 * 9);
    for (float& x : v) x = u(rng);
    const ValueWindow w{0, 1};
    volume = Volume::from_floats({9, 9, 9}, {1, 1, 1}, std::move(v), &w);
  }
  Renderer renderer(Interpolation i, Classification k, bool shading,
                    GradientEncoding g = GradientEncoding::Float32) const {
    RendererOptions o = test::reference_options(0.5, 4);
    o.params.gradient = g;
    o.params.interpolation = i;
    o.params.classification = k;
    o.params.shading.enabled = shading;
    o.params.shading_skip = false;  // every segment's gradient read
    return Renderer(*volume, tf, o);
  }
};

}  // namespace

TEST_CASE("the scalar marcher renders the head CT and a supernova on every host",
          "[render][marchers][head-ct]") {
  const HeadCt head;
  check_scalar_marcher("head CT", head.renderer, head.camera);
  const Supernova supernova;
  check_scalar_marcher("supernova", supernova.renderer, supernova.camera);
}

TEST_CASE("the marchers agree on the Debian head CT", "[render][marchers][head-ct]") {
  check_marchers_agree_on<HeadCt>("head CT", Interpolation::Trilinear,
                                  Classification::Preintegrated);
}

TEST_CASE("the marchers agree on the Debian head CT, nearest", "[render][marchers][head-ct]") {
  check_marchers_agree_on<HeadCt>("head CT", Interpolation::Nearest,
                                  Classification::Preintegrated);
}

TEST_CASE("the marchers agree on the Debian head CT, post-classified",
          "[render][marchers][head-ct]") {
  check_marchers_agree_on<HeadCt>("head CT", Interpolation::Trilinear,
                                  Classification::PostClassification);
}

TEST_CASE("the marchers agree on the Debian head CT, nearest and post-classified",
          "[render][marchers][head-ct]") {
  check_marchers_agree_on<HeadCt>("head CT", Interpolation::Nearest,
                                  Classification::PostClassification);
}

TEST_CASE("the marchers agree on a supernova", "[render][marchers]") {
  check_marchers_agree_on<Supernova>("supernova", Interpolation::Trilinear,
                                     Classification::Preintegrated);
}

TEST_CASE("the marchers agree on a supernova, nearest", "[render][marchers]") {
  check_marchers_agree_on<Supernova>("supernova", Interpolation::Nearest,
                                     Classification::Preintegrated);
}

TEST_CASE("the marchers agree on a supernova, post-classified", "[render][marchers]") {
  check_marchers_agree_on<Supernova>("supernova", Interpolation::Trilinear,
                                     Classification::PostClassification);
}

TEST_CASE("the marchers agree on a supernova, nearest and post-classified",
          "[render][marchers]") {
  check_marchers_agree_on<Supernova>("supernova", Interpolation::Nearest,
                                     Classification::PostClassification);
}

namespace {

// A compact encoding on both scenes, trilinear and nearest, and post-classified.
void check_marchers_agree_on_gradients(GradientEncoding g) {
  for (const Interpolation i : {Interpolation::Trilinear, Interpolation::Nearest}) {
    check_marchers_agree_on<HeadCt>("head CT", i, Classification::Preintegrated, g);
    check_marchers_agree_on<Supernova>("supernova", i, Classification::Preintegrated, g);
  }
  check_marchers_agree_on<Supernova>("supernova", Interpolation::Trilinear,
                                     Classification::PostClassification, g);
}

}  // namespace

TEST_CASE("the marchers agree on int16 gradients", "[render][marchers][head-ct][gradient]") {
  check_marchers_agree_on_gradients(GradientEncoding::Int16);
}

// Octahedral16: the vector marcher decodes eight corners at once with the scalar decode's
// arithmetic, so the decoded directions, and with them the images, are the scalar marcher's.
TEST_CASE("the marchers agree on octahedral16 gradients",
          "[render][marchers][head-ct][gradient]") {
  check_marchers_agree_on_gradients(GradientEncoding::Octahedral16);
}

// Level of detail: the vector marcher marches the rays that stay brighter than their switch and
// hands the others to the scalar marcher whole (march_avx512.cpp, lod_ray), so which rays go
// coarse, and where, is the scalar marcher's: equal work but for leaps, images within the bound.
// A vector marcher that kept a ray past its switch at the fine step would march more segments
// and fewer coarse rays; one that handed over a ray in the middle would count its start twice.
TEST_CASE("the marchers agree with the level of detail", "[render][marchers][lod]") {
  if (!vector_marcher_available()) {
    WARN(kSkipped);
    return;
  }
  const auto volume = test::smooth_volume({48, 40, 44}, {1, 1, 1});
  const Camera camera = test::orbit_camera(volume->info(), 20, 30, 96, 72);
  for (const Termination term : {Termination::Off, Termination::Private, Termination::Combined})
    for (const int factor : {2, 4}) {
      INFO(to_string(term) << " termination, factor " << factor);
      RendererOptions o = test::renderer_options(0.25, 8, true);
      o.params.termination = term;
      o.params.lod = LevelOfDetail::Transmittance;
      o.params.lod_factor = factor;
      o.params.lod_levels = 3;
      const Renderer r(*volume, test::dense_core_tf(), o);
      const Render scalar = render(r, camera, o.params, MarcherChoice::Scalar);
      // Rays of both kinds: some go coarse, most do not.
      REQUIRE(scalar.work.rays_coarse > 0);
      REQUIRE(scalar.work.rays_coarse * 2 < scalar.work.rays_cast);
      check_vector_agrees(r, camera, o.params, scalar);
      CHECK(same_bits(render(r, camera, o.params, MarcherChoice::Auto).image,
                      render(r, camera, o.params, MarcherChoice::Vector).image));
    }
}

TEST_CASE("the marchers agree on nearest samples at exact halves of a voxel",
          "[render][marchers][nearest]") {
  if (!vector_marcher_available()) {
    WARN(kSkipped);
    return;
  }
  const HalfVoxels scene;
  for (const Classification k :
       {Classification::Preintegrated, Classification::PostClassification})
    for (const bool shading : {false, true}) {
      INFO(to_string(k) << ", shading " << shading);
      const Renderer r = scene.renderer(Interpolation::Nearest, k, shading);
      const RenderParams& params = r.options().params;
      const Render scalar = render(r, scene.camera, params, MarcherChoice::Scalar);
      // 64 rays of 16 segments, every one visible (opacity everywhere).
      REQUIRE(scalar.work.segments == 64 * 16);
      REQUIRE(scalar.work.visible_segments == 64 * 16);
      check_kind_counters(scalar.work, params);
      check_vector_agrees(r, scene.camera, params, scalar);
      // The samples sit on the rounding's edge: a thousandth of a voxel up the same voxels
      // are read (the same bits), a thousandth down others (another image).
      const Render up = render(r, HalfVoxels::camera_at(1e-3), params, MarcherChoice::Scalar);
      CHECK(same_bits(up.image, scalar.image));
      const Render down = render(r, HalfVoxels::camera_at(-1e-3), params, MarcherChoice::Scalar);
      CHECK(agreement(down.image, scalar.image).ulps > 1000);
    }
}

TEST_CASE("the marchers agree where a shaded sample reads the volume's last voxel",
          "[render][marchers]") {
  // HalfVoxels' rays at x = y = 7.5 sample z = 7.5 in the cell (7, 7, 7), whose far corner
  // (8, 8, 8) is the last voxel of the last brick's storage: the AVX-512 marcher's 16-byte
  // gradient load there reads one float past it (Brick::kDataPadding), or five codes past its
  // int16 codes (Brick::kCodePadding), trilinear and nearest.
  if (!vector_marcher_available()) {
    WARN(kSkipped);
    return;
  }
  const HalfVoxels scene;
  for (const GradientEncoding g : {GradientEncoding::Float32, GradientEncoding::Int16})
  for (const Interpolation i : {Interpolation::Trilinear, Interpolation::Nearest}) {
    INFO(to_string(i) << ", " << to_string(g));
    const Renderer r = scene.renderer(i, Classification::Preintegrated, true, g);
    const RenderParams& params = r.options().params;
    const BrickedVolume& bricks = r.volume();
    const Brick& last = bricks.brick(bricks.layout().brick_count() - 1);
    REQUIRE(last.stored.hi == Index3{9, 9, 9});
    const Render scalar = render(r, scene.camera, params, MarcherChoice::Scalar);
    REQUIRE(scalar.work.shaded_segments == 64 * 16);
    check_vector_agrees(r, scene.camera, params, scalar);
  }
}

TEST_CASE("the marchers agree on rays clipped to a brick's occupied box and ending inside it",
          "[render][marchers]") {
  // An opaque ball of radius 4 voxels centred in the first 16^3 brick of a 33^3 volume,
  // transparent around it: that brick's occupied box (Brick::occupied) is the ball's, so the
  // AVX-512 marcher leaves out the lattice points in front of it and behind it as empty. Rays
  // along +z through the ball end inside the box; the points behind the box then count
  // nowhere, as in the scalar marcher (a marcher that counted them had more empty segments).
  if (!vector_marcher_available()) {
    WARN(kSkipped);
    return;
  }
  constexpr int kN = 33;
  std::vector<float> v;
  for (int z = 0; z < kN; ++z)
    for (int y = 0; y < kN; ++y)
      for (int x = 0; x < kN; ++x)
        v.push_back((x - 8) * (x - 8) + (y - 8) * (y - 8) + (z - 8) * (z - 8) <= 16 ? 1.0f : 0.0f);
  const ValueWindow w{0, 1};
  const auto volume = Volume::from_floats({kN, kN, kN}, {1, 1, 1}, std::move(v), &w);
  const TransferFunction tf({{0.0, 0.0f, 0.0f, 0.0f, 0.0f},
                             {0.5, 0.0f, 0.0f, 0.0f, 0.0f},
                             {0.6, 0.9f, 0.5f, 0.2f, 1.0f},
                             {1.0, 0.9f, 0.5f, 0.2f, 1.0f}},
                            1.0);
  const Renderer r(*volume, tf, test::renderer_options(0.5, 16, true));
  const Brick& first = r.volume().brick(0);
  REQUIRE(!first.culled);
  REQUIRE(!first.occupied.empty());
  REQUIRE(first.occupied.hi[2] + 2 < first.storage_dims[2]);  // points behind the box
  const Camera camera = Camera::look_at(Projection::Orthographic, {8.3, 8.1, -8}, {8.3, 8.1, 8},
                                        {0, 1, 0}, 30, 16, 32, 32);
  const RenderParams& params = r.options().params;
  const Render scalar = render(r, camera, params, MarcherChoice::Scalar);
  REQUIRE(scalar.work.early_terminations > 0);
  REQUIRE(scalar.work.empty_segments > 0);
  check_vector_agrees(r, camera, params, scalar);
}

TEST_CASE("the marchers agree on post-classified samples between two blocks of entries",
          "[render][marchers][post]") {
  // The post table's 4096 entries (PostClassificationTable's default) and a transfer function
  // transparent up to a knot between entries i - 1 and i: a front sample between them reads
  // entry i - 1's zero opacity and entry i's non-zero one, so it is visible. The AVX-512
  // marcher tests a chunk's segments by blocks of eight entries
  // (PostClassificationTable::visible_blocks); with i the first entry of a block, a block that
  // did not count the entry after its last would drop these segments. A homogeneous slab at
  // that value: all 64 rays' 16 segments visible.
  if (!vector_marcher_available()) {
    WARN(kSkipped);
    return;
  }
  const Camera camera = Camera::look_at(Projection::Orthographic, {4, 4, -4}, {4, 4, 4},
                                        {0, 1, 0}, 30, 4, 8, 8);
  constexpr double kEntries = 4095;  // entry i at value i / 4095
  for (const int i : {8, 16, 512, 4088}) {
    INFO("entry " << i);
    const TransferFunction tf({{0.0, 0.3f, 0.6f, 0.9f, 0.0f},
                               {(i - 0.5) / kEntries, 0.3f, 0.6f, 0.9f, 0.0f},
                               {1.0, 0.9f, 0.6f, 0.3f, 0.8f}},
                              1.0);
    const ValueWindow w{0, 1};
    auto volume = Volume::from_floats(
        {9, 9, 9}, {1, 1, 1}, std::vector<float>(9 * 9 * 9, float((i - 0.3) / kEntries)), &w);
    RendererOptions o = test::reference_options(0.5, 4);
    o.params.classification = Classification::PostClassification;
    const Renderer r(*volume, tf, o);
    REQUIRE(r.post_table()->entries()[i - 1].a == 0.0f);
    REQUIRE(r.post_table()->entries()[i].a > 0.0f);
    const Render scalar = render(r, camera, o.params, MarcherChoice::Scalar);
    REQUIRE(scalar.work.visible_segments == 64 * 16);
    check_vector_agrees(r, camera, o.params, scalar);
  }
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
  // Every interpolation and classification: only the CPU decides.
  for (const char* kind : {"", "interpolation=\"nearest\" ", "classification=\"post\" ",
                           "interpolation=\"nearest\" classification=\"post\" "}) {
    INFO(kind);
    const std::string vector = std::string("<render ") + kind + "marcher=\"vector\"/>";
    if (vector_marcher_available())
      CHECK(parse(vector) == MarcherChoice::Vector);
    else
      CHECK_THROWS_WITH(parse(vector), Catch::Matchers::Contains("m.xml:1") &&
                                           Catch::Matchers::Contains("render@marcher") &&
                                           Catch::Matchers::Contains("AVX-512"));
  }
}
