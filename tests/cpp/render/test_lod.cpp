// Occlusion-driven level of detail (RenderParams::lod, docs/numerics.md "Level of detail"): rays
// whose transmittance in front is below the bound march the coarse lattice with the coarse
// step's tables; the 8-bit image stays within lod_levels of the full-detail one, on one node,
// on several threads, composited over several nodes, and against the reference solver.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <thread>

#include "kernel/cluster/occlusion.h"
#include "kernel/render/renderer.h"
#include "kernel/verify/image_metrics.h"
#include "kernel/verify/reference.h"
#include "tests/cpp/cluster/cluster_support.h"

using namespace sortlast;
using namespace sortlast::test;

namespace {

RendererOptions lod_options(RendererOptions o, int factor, int levels) {
  o.params.lod = LevelOfDetail::Transmittance;
  o.params.lod_factor = factor;
  o.params.lod_levels = levels;
  return o;
}

// Largest difference of the quantized r, g, b between two frames, in 8-bit levels.
int lod_max_8bit(const FloatImage& a, const FloatImage& b) {
  REQUIRE(a.pixels().size() == b.pixels().size());
  int worst = 0;
  for (size_t i = 0; i < a.pixels().size(); ++i) {
    const RgbT &p = a.pixels()[i], &q = b.pixels()[i];
    for (auto ch : {&RgbT::r, &RgbT::g, &RgbT::b})
      worst = std::max(worst, std::abs(int(quantize(p.*ch)) - int(quantize(q.*ch))));
  }
  return worst;
}

double lod_max_abs(const FloatImage& a, const FloatImage& b) {
  double worst = 0;
  for (size_t i = 0; i < a.pixels().size(); ++i) {
    const RgbT &p = a.pixels()[i], &q = b.pixels()[i];
    for (auto ch : {&RgbT::r, &RgbT::g, &RgbT::b})
      worst = std::max(worst, double(std::abs(p.*ch - q.*ch)));
  }
  return worst;
}

// The dense core at a step of 0.25 mm (1 mm voxels, ghost 1: coarse factors up to 4).
struct LodScene {
  std::unique_ptr<Volume> volume = smooth_volume({48, 40, 44}, {1, 1, 1});
  Camera camera = orbit_camera(volume->info(), 20, 30, 96, 72);
  RendererOptions base = renderer_options(0.25, 8, true);
};

}  // namespace

TEST_CASE("the level-of-detail bound is lod_levels over 255 and the shading gain",
          "[render][lod]") {
  RenderParams p;
  CHECK(p.lod_transmittance() == -1.0f);
  p.lod = LevelOfDetail::Transmittance;
  p.lod_levels = 3;
  REQUIRE(p.shading.max_gain() == Approx(1.1f));
  CHECK(p.lod_transmittance() == Approx(3.0 / (255.0 * 1.1)).epsilon(2e-4));
  CHECK(p.lod_transmittance() < float(3.0 / (255.0 * 1.1)));
  p.shading.enabled = false;
  CHECK(p.lod_transmittance() == Approx(3.0 / 255.0).epsilon(2e-4));
  CHECK(p.reads_shared());
}

TEST_CASE("a homogeneous slab: coarse rays own the coarse lattice and give the same image",
          "[render][lod]") {
  // 9^3 voxels of 1 mm at one value, an orthographic 8 x 8 camera along z, step 0.5 mm, bricks
  // of 4: every ray owns 8 segments in the front brick and 8 in the one behind. With every
  // transmittance below 1 dark enough, a ray in the front brick goes coarse after its first
  // segment at the next even lattice point (2 fine segments, then 3 of 1 mm); in the brick
  // behind it starts coarse (4 of 1 mm). A constant field is integrated exactly at any length,
  // so only rounding differs.
  const ValueWindow w{0, 1};
  const auto volume =
      Volume::from_floats({9, 9, 9}, {1, 1, 1}, std::vector<float>(9 * 9 * 9, 0.5f), &w);
  const TransferFunction tf({{0.0, 1.0f, 0.5f, 0.25f, 0.2f}}, 1.0);
  const Camera camera =
      Camera::look_at(Projection::Orthographic, {4, 4, -4}, {4, 4, 4}, {0, 1, 0}, 30, 4, 8, 8);
  RendererOptions off = reference_options(0.5, 4);
  off.params.shading.enabled = false;
  // Every transmittance below 1 qualifies: lod_levels 255 without shading gain.
  const RendererOptions on = lod_options(off, 2, 255);
  const Renderer fine(*volume, tf, off), coarse(*volume, tf, on);
  WorkCounters wf, wc;
  const FloatImage a = fine.render(camera, 1, &wf), b = coarse.render(camera, 1, &wc);
  CHECK(wf.segments == 64 * 16);
  CHECK(wc.segments == 64 * (2 + 3 + 4));
  CHECK(wc.rays_cast == wf.rays_cast);
  CHECK(wc.rays_coarse == 128);
  CHECK(wf.rays_coarse == 0);
  CHECK(lod_max_abs(a, b) < 2e-6);
  // The fine table at the coarse length would give each 1 mm segment a 0.5 mm segment's opacity.
  CHECK(a.pixels()[27].t == Approx(std::pow(0.8, 8)).epsilon(1e-5));
  CHECK(b.pixels()[27].t == Approx(std::pow(0.8, 8)).epsilon(1e-5));
}

TEST_CASE("level of detail keeps the 8-bit image within lod_levels on 1 and 2 threads",
          "[render][lod][threads]") {
  const LodScene s;
  for (Termination term : {Termination::Private, Termination::Off}) {
    RendererOptions base = s.base;
    base.params.termination = term;
    const Renderer full(*s.volume, dense_core_tf(), base);
    WorkCounters w_full;
    const FloatImage reference = full.render(s.camera, 1, &w_full);
    for (int factor : {2, 4})
      for (int levels : {1, 3}) {
        INFO(to_string(term) << " termination, factor " << factor << ", " << levels << " levels");
        const Renderer lod(*s.volume, dense_core_tf(), lod_options(base, factor, levels));
        for (int threads : {1, 2}) {
          WorkCounters w;
          const FloatImage image = lod.render(s.camera, threads, &w);
          UNSCOPED_INFO(threads << " threads: " << w.rays_coarse << " of " << w.rays_cast
                                << " rays coarse, segments " << w.segments << " against "
                                << w_full.segments);
          CHECK(w.rays_coarse > 0);                               // the bound did apply somewhere
          if (threads == 1) CHECK(w.segments < w_full.segments);  // same schedule
          CHECK(lod_max_8bit(image, reference) <= levels);
          CHECK(lod_max_abs(image, reference) <= levels / 255.0);
        }
      }
  }
}

TEST_CASE("level of detail against the reference solver: within its own bound of full detail",
          "[render][lod][reference]") {
  const auto volume = smooth_volume({40, 36, 32}, {1, 1, 1});
  const Camera camera = orbit_camera(volume->info(), 35, 20, 48, 36);
  ReferenceOptions ro;
  ro.step_voxels = 1.0 / 16;
  ro.threads = int(std::max(1u, std::thread::hardware_concurrency()));
  const FloatImage exact = render_reference(*volume, dense_core_tf(), camera, ro);
  const RendererOptions base = renderer_options(0.25, 8, true);
  const Renderer full(*volume, dense_core_tf(), base);
  const double full_error = image_errors(full.render(camera, 1), exact).max_abs;
  for (int levels : {1, 4}) {
    INFO(levels << " levels");
    const Renderer lod(*volume, dense_core_tf(), lod_options(base, 4, levels));
    WorkCounters w;
    const ImageErrors e = image_errors(lod.render(camera, 1, &w), exact);
    CHECK(w.rays_coarse > 0);
    CHECK(e.max_abs <= full_error + levels / 255.0);
  }
}

TEST_CASE("level of detail composited over 1 to 11 nodes stays within lod_levels",
          "[cluster][lod][threads]") {
  const Scene plain = dense_scene();
  const FrameContext plain_ctx = plain.renderer->context(plain.camera);
  const RendererOptions on = lod_options(dense_options(), 2, 2);
  const Renderer lod(*plain.volume, dense_core_tf(), on);
  const FrameContext ctx = lod.context(plain.camera);
  uint64_t coarse = 0, dark_sent = 0, dark_applied = 0;
  for (int n : {1, 2, 3, 5, 11}) {
    INFO(n << " nodes");
    const NodeFramesCase c = node_frames_case(plain, plain_ctx, n);
    LoopbackNetwork net(n, LoopbackNetwork::Mode::Threaded);
    const std::vector<NodeFrameResult> results =
        run_node_frames(net, ctx, c.plan, c.bricks, threaded_frame_settings(true));
    const Image8& got = *results[0].frame;
    const Image8& want = c.plain.frame;
    REQUIRE(got.data.size() == want.data.size());
    int worst = 0;
    for (size_t i = 0; i < got.data.size(); ++i)
      worst = std::max(worst, std::abs(int(got.data[i]) - int(want.data[i])));
    CHECK(worst <= on.params.lod_levels);
    for (const NodeFrameResult& r : results) {
      coarse += r.work.rays_coarse;
      dark_sent += r.spans.dark_span_pixels_sent;
      dark_applied += r.spans.dark_span_pixels_applied;
    }
  }
  CHECK(coarse > 0);
  // Nodes told the nodes behind of their dark pixels, and some arrived while those rendered.
  CHECK(dark_sent > 0);
  CHECK(dark_applied > 0);
  CHECK(dark_applied <= dark_sent);
}

TEST_CASE("dark spans: found between the bound and opaque, sent after the opaque ones, flagged",
          "[cluster][lod]") {
  TileImage shared(Rect{0, 0, 6, 2});
  const float dark_t = 0.01f;
  const float ts[2][6] = {{1.0f, 0.005f, 0.01f, 0.0f, 0.02f, 0.001f},
                          {0.0f, 0.0f, 0.5f, 0.009f, 0.009f, 0.0f}};
  for (int y = 0; y < 2; ++y)
    for (int x = 0; x < 6; ++x) shared.at(x, y).t = ts[y][x];
  OcclusionTracker dark(shared.rect(), shared.rect(), dark_t), opaque(shared.rect());
  const std::vector<Span> d = dark.scan(shared);
  CHECK(d == std::vector<Span>{{0, 1, 2}, {0, 5, 1}, {1, 3, 2}});
  CHECK(opaque.scan(shared) == std::vector<Span>{{0, 3, 1}, {1, 0, 2}, {1, 5, 1}});
  CHECK(dark.scan(shared).empty());  // each pixel once
  const std::vector<Span> o{{1, 0, 2}};
  const SpanLists both = decode_span_lists(encode_spans(o, d));
  CHECK(both.opaque == o);
  CHECK(both.dark == d);
  CHECK(encode_spans(o, d).size() == (o.size() + d.size()) * kSpanBytes);
  CHECK_THROWS_AS(decode_spans(encode_spans(o, d)), InternalError);  // a relay takes no dark
  PixelFlags flags(Rect{2, 0, 6, 2});
  CHECK(apply_dark_spans(flags, d) == 1 + 1 + 2);  // {0,1,2} clipped to x >= 2
  CHECK(apply_dark_spans(flags, d) == 0);
  CHECK(flags.test(2, 0));
  CHECK_FALSE(flags.test(1, 0));  // outside the rect
  CHECK(flags.test(5, 0));
  CHECK_FALSE(flags.test(4, 0));
  CHECK(flags.test(4, 1));
}

TEST_CASE("a ray flagged dark marches coarse from its start", "[render][lod]") {
  const auto volume = smooth_volume({24, 24, 24}, {1, 1, 1});
  const Camera camera = orbit_camera(volume->info(), 20, 10, 32, 24);
  const RendererOptions on = lod_options(renderer_options(0.5, 8, true), 2, 1);
  const Renderer r(*volume, dense_core_tf(), on);
  const FrameContext ctx = r.context(camera);
  PixelFlags none(Rect{0, 0, 32, 24}), all(Rect{0, 0, 32, 24});
  for (int y = 0; y < 24; ++y) all.set(y, 0, 32);
  WorkCounters sum_none, sum_all;
  for (int64_t id : r.visible_order(camera)) {
    const Brick& b = r.volume().brick(id);
    WorkCounters w_none, w_all, w_null;
    render_brick(ctx, b, nullptr, w_none, &none);
    render_brick(ctx, b, nullptr, w_null);
    render_brick(ctx, b, nullptr, w_all, &all);
    CHECK(w_none == w_null);  // no flag set: as without flags
    CHECK(w_all.rays_cast == w_none.rays_cast);
    CHECK(w_all.segments <= w_none.segments);
    sum_none += w_none;
    sum_all += w_all;
  }
  // Every ray goes coarse at its first even lattice point; only rays that end before one stay
  // fine. Factor 2 halves the rest.
  CHECK(sum_all.rays_coarse > sum_all.rays_cast * 9 / 10);
  CHECK(double(sum_all.segments) < 0.6 * double(sum_none.segments));
}

TEST_CASE("level-of-detail parameters are checked", "[render][lod][errors]") {
  const auto volume = smooth_volume({16, 16, 16}, {1, 1, 1});
  // Step 0.5 voxel, ghost 1: a factor of 3 needs 1.5 voxels of ghost.
  const RendererOptions base = renderer_options(0.5, 8, true);
  CHECK_THROWS_WITH(Renderer(*volume, dense_core_tf(), lod_options(base, 3, 1)),
                    Catch::Contains("render@lod_factor") && Catch::Contains("ghost"));
  RendererOptions ghost2 = lod_options(base, 3, 1);
  ghost2.ghost = 2;
  CHECK_NOTHROW(Renderer(*volume, dense_core_tf(), ghost2));
  CHECK_THROWS_WITH(Renderer(*volume, dense_core_tf(), lod_options(base, 1, 1)),
                    Catch::Contains("render@lod_factor"));
  CHECK_THROWS_WITH(Renderer(*volume, dense_core_tf(), lod_options(base, 2, 0)),
                    Catch::Contains("render@lod_levels"));
  CHECK_THROWS_WITH(Renderer(*volume, dense_core_tf(), lod_options(base, 2, 256)),
                    Catch::Contains("render@lod_levels"));
  // The vector marcher marches the level of detail with every termination: it is refused only
  // for want of AVX-512.
  RendererOptions vector = lod_options(base, 2, 1);
  vector.params.marcher = MarcherChoice::Vector;
  for (const Termination t : {Termination::Off, Termination::Private, Termination::Combined}) {
    INFO(to_string(t));
    vector.params.termination = t;
    if (vector_marcher_available())
      CHECK_NOTHROW(Renderer(*volume, dense_core_tf(), vector));
    else
      CHECK_THROWS_WITH(Renderer(*volume, dense_core_tf(), vector),
                        Catch::Contains("render@marcher") && Catch::Contains("AVX-512"));
  }
}
