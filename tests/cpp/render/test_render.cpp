// Kernel rendering properties: closed forms, seams, thread invariance, optimisations that must
// not change the image.
#include <catch2/catch.hpp>

#include <cstring>
#include <random>

#include "kernel/render/compositing.h"
#include "kernel/render/renderer.h"
#include "kernel/render/visibility.h"
#include "tests/cpp/test_support.h"

using namespace sortlast;

namespace {

bool bit_identical(const FloatImage& a, const FloatImage& b) {
  return a.width() == b.width() && a.height() == b.height() &&
         std::memcmp(a.pixels().data(), b.pixels().data(), a.pixels().size() * sizeof(RgbT)) == 0;
}

double max_channel_difference(const FloatImage& a, const FloatImage& b) {
  return max_abs_difference(a, b);
}

}  // namespace

TEST_CASE("homogeneous slab has opacity 1 - exp(-sigma d)", "[render][closed-form]") {
  // 9 voxels of 1 mm along z: thickness 8 mm. Camera plane 4 mm before the slab, step 0.5 mm:
  // the slab starts and ends on lattice points, so exactly 16 segments are owned.
  std::vector<float> v(9 * 9 * 9, 0.5f);
  const ValueWindow w{0, 1};
  auto vol = Volume::from_floats({9, 9, 9}, {1, 1, 1}, v, &w);
  const float alpha_tf = 0.2f;
  TransferFunction tf({{0.0, 1.0f, 0.5f, 0.25f, alpha_tf}}, 1.0);
  RendererOptions o = test::reference_options(0.5, 4);
  o.params.shading.enabled = false;
  Renderer r(*vol, tf, o);
  const glm::dvec3 eye{4, 4, -4};
  const Camera cam = Camera::look_at(Projection::Orthographic, eye, {4, 4, 4}, {0, 1, 0}, 30, 4, 8, 8);
  WorkCounters wc;
  const FloatImage img = r.render(cam, 1, &wc);
  const double sigma = -std::log(1.0 - alpha_tf);  // per mm
  const double expected_alpha = 1.0 - std::exp(-sigma * 8.0);
  for (int y = 0; y < 8; ++y)
    for (int x = 0; x < 8; ++x) {
      const RgbT& p = img.at(x, y);
      CHECK(1.0 - p.t == Approx(expected_alpha).margin(2e-6));
      CHECK(p.r == Approx(expected_alpha).margin(2e-6));  // colour 1: C = alpha
      CHECK(p.b == Approx(0.25 * expected_alpha).margin(2e-6));
    }
  CHECK(wc.segments == 64u * 16u);
}

TEST_CASE("under is associative on premultiplied colour and transmittance", "[compositing]") {
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0, 1);
  for (int i = 0; i < 1000; ++i) {
    RgbT p[3];
    for (RgbT& q : p) {
      q.t = u(rng);
      const float a = 1 - q.t;
      q.r = a * u(rng);
      q.g = a * u(rng);
      q.b = a * u(rng);
    }
    RgbT left = p[0];
    composite_pixel_under(left, p[1], -1);
    composite_pixel_under(left, p[2], -1);
    RgbT right = p[1];
    composite_pixel_under(right, p[2], -1);
    RgbT whole = p[0];
    composite_pixel_under(whole, right, -1);
    CHECK(whole.r == Approx(left.r).margin(1e-6));
    CHECK(whole.g == Approx(left.g).margin(1e-6));
    CHECK(whole.b == Approx(left.b).margin(1e-6));
    CHECK(whole.t == Approx(left.t).margin(1e-6));
  }
}

TEST_CASE("bricked render equals the one-brick render", "[render][seams]") {
  // Dimensions not divisible by any brick size, anisotropic spacing.
  auto vol = test::smooth_volume({37, 29, 23}, {1.0, 1.2, 0.8});
  const VolumeInfo& info = vol->info();
  const TransferFunction tf = test::shells_tf();
  const double step = 0.37;
  const Renderer whole(*vol, tf, test::reference_options(step, 4096));
  REQUIRE(whole.volume().layout().brick_count() == 1);

  std::vector<Camera> cameras;
  CameraSpec persp;
  persp.azimuth_deg = 33;
  persp.elevation_deg = 21;
  cameras.push_back(make_camera(persp, info, 61, 47));
  CameraSpec inside = persp;  // eye inside the volume: footprints reach behind the eye
  inside.distance_mm = 6.0;
  inside.fov_deg = 80;
  cameras.push_back(make_camera(inside, info, 61, 47));
  CameraSpec ortho = persp;
  ortho.projection = Projection::Orthographic;
  cameras.push_back(make_camera(ortho, info, 61, 47));
  for (int brick : {8, 16, 32, 64}) {
    const Renderer bricked(*vol, tf, test::reference_options(step, brick));
    for (size_t c = 0; c < cameras.size(); ++c) {
      const FloatImage a = whole.render(cameras[c], 1);
      const FloatImage b = bricked.render(cameras[c], 2);
      INFO("brick size " << brick << ", camera " << c << ": " << cameras[c].to_string());
      CHECK(max_channel_difference(a, b) <= 1e-5);
      double sum = 0;
      for (const RgbT& p : a.pixels()) sum += 1 - p.t;
      CHECK(sum > 1.0);  // the scene is not empty
    }
  }
}

TEST_CASE("rays running exactly along brick faces see no seams", "[render][seams]") {
  // Isotropic 1 mm voxels and 0.5 mm pixels: pixel centres and brick faces are exact binary
  // fractions, so some rays lie exactly in face planes.
  auto vol = test::smooth_volume({33, 40, 27}, {1, 1, 1});
  const TransferFunction tf = test::shells_tf();
  const Renderer whole(*vol, tf, test::reference_options(0.5, 4096));
  std::vector<Camera> cameras;
  // Orthographic along +x: rows at z = 18 - 0.5 j, columns at y = 20 - 0.5 i.
  const glm::dvec3 c{16.5, 7.75, 8.25};
  cameras.push_back(Camera::look_at(Projection::Orthographic, c - glm::dvec3{40, 0, 0}, c,
                                    {0, 0, 1}, 30, 20, 50, 40));
  // Perspective with the eye on the plane x = 16 (a face of 8- and 16-voxel bricks): the middle
  // column's rays lie in that plane.
  cameras.push_back(Camera::look_at(Projection::Perspective, {16, -30, 12}, {16, 20, 12},
                                    {0, 0, 1}, 40, 0, 41, 31));
  for (int brick : {8, 16}) {
    const Renderer bricked(*vol, tf, test::reference_options(0.5, brick));
    for (size_t k = 0; k < cameras.size(); ++k) {
      INFO("brick size " << brick << ", camera " << k);
      const FloatImage a = whole.render(cameras[k], 1), b = bricked.render(cameras[k], 2);
      CHECK(max_channel_difference(a, b) <= 1e-5);
    }
  }
}

TEST_CASE("steps from 1/64 voxel up to the ghost layer's limit: finite and seam-free",
          "[render][seams][step]") {
  auto vol = test::smooth_volume({30, 26, 22}, {1, 1, 1});
  const TransferFunction tf = test::shells_tf(0.8f);
  const Camera cam = test::orbit_camera(vol->info(), 27, 14, 40, 30);
  struct Case {
    double step;
    int ghost;
  };
  for (const Case c : {Case{1.0 / 64, 1}, Case{1.0, 1}, Case{2.0, 2}, Case{3.0, 3}}) {
    RendererOptions whole = test::reference_options(c.step, 4096), bricked = whole;
    whole.ghost = bricked.ghost = c.ghost;
    bricked.brick_size = 8;
    const FloatImage a = Renderer(*vol, tf, whole).render(cam, 1);
    const FloatImage b = Renderer(*vol, tf, bricked).render(cam, 2);
    INFO("step " << c.step << " voxel, ghost " << c.ghost);
    for (const RgbT& px : b.pixels()) {
      REQUIRE(std::isfinite(px.r));
      REQUIRE(std::isfinite(px.t));
      REQUIRE(px.t >= 0.0f);
      REQUIRE(px.t <= 1.0f);
    }
    CHECK(max_channel_difference(a, b) <= 1e-5);
  }
  // One step beyond the ghost layer is refused rather than reading outside a brick.
  RendererOptions too_far = test::reference_options(1.5, 8);
  CHECK_THROWS_AS(Renderer(*vol, tf, too_far), UserError);
}

TEST_CASE("thread counts give bit-identical images", "[render][threads]") {
  auto vol = test::smooth_volume({48, 40, 44}, {1, 1, 1});
  RendererOptions o;
  o.params.step_mm = 0.5;
  o.brick_size = 8;  // many bricks, many dependencies
  // Dense enough that rays terminate and later bricks skip opaque pixels.
  const TransferFunction dense({{0.30, 0.9f, 0.6f, 0.3f, 0.0f}, {0.45, 1.0f, 0.9f, 0.8f, 0.9f}}, 1.0);
  const Renderer r(*vol, dense, o);
  const Camera cam = test::orbit_camera(vol->info(), 20, 30, 80, 64);
  WorkCounters c1;
  const FloatImage one = r.render(cam, 1, &c1);
  REQUIRE(c1.early_terminations > 0);
  REQUIRE(c1.rays_skipped_occluded > 0);
  for (int threads : {2, 3, 8}) {
    for (int repeat = 0; repeat < 3; ++repeat) {
      const FloatImage many = r.render(cam, threads);
      INFO("threads " << threads << " repeat " << repeat);
      CHECK(bit_identical(one, many));
    }
  }
}

TEST_CASE("skipping shading of transparent segments changes nothing but the work",
          "[render][shading]") {
  auto vol = test::smooth_volume({40, 40, 40}, {1, 1, 1});
  RendererOptions o;
  o.params.step_mm = 0.5;
  o.brick_size = 16;
  o.params.empty_skip = false;  // isolate the shading skip from empty-space skipping
  RendererOptions naive = o;
  naive.params.shading_skip = false;
  const TransferFunction tf = test::shells_tf();
  const Renderer fast(*vol, tf, o), slow(*vol, tf, naive);
  const Camera cam = make_camera(CameraSpec{}, vol->info(), 64, 48);
  WorkCounters wf, ws;
  const FloatImage a = fast.render(cam, 2, &wf), b = slow.render(cam, 2, &ws);
  CHECK(bit_identical(a, b));
  CHECK(wf.segments == ws.segments);
  CHECK(ws.shaded_segments == ws.segments);
  CHECK(wf.shaded_segments < ws.shaded_segments / 2);
  // Lit are the visible segments, whether or not the transparent ones were shaded too; with
  // shading off none is lit.
  CHECK(wf.lit_segments == wf.visible_segments);
  CHECK(ws.lit_segments == ws.visible_segments);
  CHECK(ws.lit_segments < ws.shaded_segments);
  RendererOptions unlit = o;
  unlit.params.shading.enabled = false;
  WorkCounters wu;
  Renderer(*vol, tf, unlit).render(cam, 2, &wu);
  CHECK(wu.visible_segments > 0);
  CHECK(wu.shaded_segments == 0);
  CHECK(wu.lit_segments == 0);
}

TEST_CASE("empty-space skipping changes nothing but the work", "[render][empty]") {
  auto vol = test::smooth_volume({45, 38, 41}, {1, 1.1, 0.9});
  const TransferFunction tf = test::shells_tf();
  for (Interpolation interp : {Interpolation::Trilinear, Interpolation::Nearest}) {
    for (Classification cls : {Classification::Preintegrated, Classification::PostClassification}) {
      RendererOptions with = test::reference_options(0.45, 16);
      with.params.interpolation = interp;
      with.params.classification = cls;
      RendererOptions without = with;
      without.params.empty_skip = false;
      const Renderer a(*vol, tf, with), b(*vol, tf, without);
      const Camera cam = test::orbit_camera(vol->info(), 50, -25, 70, 50);
      WorkCounters wa, wb;
      const FloatImage ia = a.render(cam, 2, &wa), ib = b.render(cam, 2, &wb);
      INFO(to_string(interp) << " " << to_string(cls));
      CHECK(bit_identical(ia, ib));
      CHECK(wa.empty_segments > 0);
      CHECK(wb.empty_segments == 0);
      CHECK(wa.segments + wa.empty_segments == wb.segments);
      CHECK(4 * wa.segments < 3 * wb.segments);
      // Every leap covers at least one empty segment, and this volume's empty space is wide
      // enough for leaps of several; without skipping there is no leap.
      CHECK(wa.empty_leaps > 0);
      CHECK(2 * wa.empty_leaps < wa.empty_segments);
      CHECK(wb.empty_leaps == 0);
    }
  }
}

// cells_swept and shaded_cells_swept estimate the brick cells the rays read: the segments'
// length in cells times each ray's share of the brick's cross-section. A counter that counted
// segments (or rays) would grow with the step's inverse and with the image's pixels; this one
// stays what the volume swept is.
TEST_CASE("cells swept: the volume the rays sample, whatever the step and the image size",
          "[render][counters]") {
  auto vol = test::smooth_volume({45, 38, 41}, {1, 1.1, 0.9});
  const TransferFunction tf = test::shells_tf();
  auto work = [&](double step, int width, bool shading, bool empty_skip) {
    RendererOptions o = test::reference_options(step, 16);
    o.params.shading.enabled = shading;
    o.params.empty_skip = empty_skip;
    const Renderer r(*vol, tf, o);
    WorkCounters w;
    r.render(test::orbit_camera(vol->info(), 50, -25, width, width * 3 / 4), 2, &w);
    return w;
  };
  const WorkCounters base = work(0.45, 128, true, true);
  INFO(base.to_string());
  // Fewer than the samples, more than none; at most the volume's cells with every brick swept
  // through (empty skipping off sweeps more: the transparent cells too).
  REQUIRE(base.cells_swept > 1000);
  CHECK(base.cells_swept < base.segments / 2);
  const WorkCounters all = work(0.45, 128, true, false);
  CHECK(all.cells_swept > base.cells_swept * 3 / 2);
  CHECK(all.cells_swept < 45 * 38 * 41 * 11 / 10);
  CHECK(base.shaded_cells_swept > 0);
  CHECK(base.shaded_cells_swept <= base.cells_swept);
  // Half the step: twice the segments, the same volume.
  const WorkCounters fine = work(0.225, 128, true, true);
  CHECK(fine.segments > 18 * base.segments / 10);
  CHECK(fine.cells_swept >= base.cells_swept * 95 / 100);
  CHECK(fine.cells_swept <= base.cells_swept * 105 / 100);
  // Four times the rays: four times the segments, the same volume.
  const WorkCounters wide = work(0.45, 256, true, true);
  CHECK(wide.segments > 38 * base.segments / 10);
  CHECK(wide.cells_swept >= base.cells_swept * 95 / 100);
  CHECK(wide.cells_swept <= base.cells_swept * 105 / 100);
  // Shading off reads no gradient, and samples the same cells.
  const WorkCounters unlit = work(0.45, 128, false, true);
  CHECK(unlit.shaded_cells_swept == 0);
  CHECK(unlit.cells_swept == base.cells_swept);
}

TEST_CASE("early termination and opaque-pixel skipping stay below half an 8-bit step",
          "[render][occlusion]") {
  auto vol = test::smooth_volume({48, 48, 48}, {1, 1, 1});
  const TransferFunction tf = test::shells_tf(0.9f);
  RendererOptions ref = test::reference_options(0.5, 8);
  for (Termination term : {Termination::Private, Termination::Combined}) {
    RendererOptions fast = ref;
    fast.params.termination = term;
    fast.params.skip_opaque = true;
    const Renderer r0(*vol, tf, ref), r1(*vol, tf, fast);
    const Camera cam = make_camera(CameraSpec{}, vol->info(), 64, 64);
    WorkCounters w0, w1;
    const FloatImage a = r0.render(cam, 2, &w0), b = r1.render(cam, 2, &w1);
    INFO("termination " << to_string(term));
    CHECK(max_abs_difference(a, b) < 0.5 / 255);
    CHECK(w1.segments < w0.segments);
    CHECK(w1.rays_skipped_occluded + w1.early_terminations > 0);
  }
}

TEST_CASE("visibility order is front to back along every ray", "[visibility]") {
  const BrickLayout layout({70, 45, 33}, 8, 1);
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-40, 110);
  for (int trial = 0; trial < 40; ++trial) {
    ViewSide view;
    view.orthographic = trial % 4 == 3;
    view.eye = {u(rng), u(rng), u(rng)};
    view.direction = glm::normalize(glm::dvec3{35, 22, 16} - view.eye);
    const std::vector<int64_t> order = brick_visibility_order(layout, view);
    REQUIRE(int64_t(order.size()) == layout.brick_count());
    std::vector<int64_t> rank(order.size());
    for (size_t i = 0; i < order.size(); ++i) rank[size_t(order[i])] = int64_t(i);
    // March rays from the eye (or along the view direction) and check ranks increase.
    for (int ray = 0; ray < 50; ++ray) {
      const glm::dvec3 target{u(rng) * 0.5 + 20, u(rng) * 0.3 + 15, u(rng) * 0.2 + 10};
      int64_t last_rank = -1;
      for (const int64_t id : test::bricks_along_ray(layout, view, target)) {
        REQUIRE(rank[size_t(id)] >= last_rank);
        last_rank = rank[size_t(id)];
      }
    }
  }
}

TEST_CASE("a brick rendered in bands of rows equals the brick rendered whole", "[render][bands]") {
  auto vol = test::smooth_volume({40, 36, 30}, {1.0, 1.0, 1.2});
  const Renderer r(*vol, test::shells_tf(), test::reference_options(0.5, 16));
  const Camera cam = test::orbit_camera(vol->info(), 25, 15, 64, 48);
  const FrameContext ctx = r.context(cam);
  int compared = 0;
  for (const int64_t id : r.visible_order(cam)) {
    const Brick& b = r.volume().brick(id);
    WorkCounters whole_work, band_work;
    const TileImage whole = render_brick(ctx, b, nullptr, whole_work);
    TileImage banded = begin_brick(ctx, b, band_work);
    const Rect rect = banded.rect();
    uint64_t bands = 0;
    // Bands that straddle the footprint's edge.
    for (int y = rect.y0 - 3; y < rect.y1; y += 7, ++bands)
      render_brick_rows(ctx, b, nullptr, y, y + 7, banded, band_work);
    REQUIRE(whole.rect() == banded.rect());
    INFO(whole_work.to_string() << "\n" << band_work.to_string());
    CHECK(test::same_work_in_bands(band_work, whole_work, bands));
    for (size_t i = 0; i < whole.pixels().size(); ++i) {
      const RgbT &p = whole.pixels()[i], &q = banded.pixels()[i];
      REQUIRE((p.r == q.r && p.g == q.g && p.b == q.b && p.t == q.t));
    }
    compared += rect.area() > 0;
  }
  CHECK(compared > 4);
}
