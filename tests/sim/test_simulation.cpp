// The simulated pipeline against the kernel: the frame a simulated cluster composites equals the
// single-node kernel image, every byte sent is received, and occlusion saves work without
// changing the picture; the timeline agrees with the results row (timeline_checks.h). One
// simulation per test case: SimGrid allows one Engine per process.
#include <catch2/catch.hpp>

#include <optional>
#include <string>

#include "sim/simulation.h"
#include "tests/cpp/test_support.h"
#include "timeline_checks.h"

using namespace sortlast;
using namespace sortlast::sim;

namespace {

struct Case {
  int nodes = 1;
  bool lzo = false;
  bool occlusion = false;
  int cores = 2;
  int frames = 1;
  bool pipelined = false;
  bool band_timing = false;
  SpanPropagation propagation = SpanPropagation::Direct;
  BrickSchedule schedule = BrickSchedule::Visibility;
  // Spans reach nodes still rendering and save rays. On 32 nodes or more this small scene
  // gives each node so few bricks that every node has finished before a span arrives.
  bool spans_arrive = true;
  int lod_levels = 0;  // > 0: render@lod=transmittance with this budget (factor 2)
};

CostModel test_costs() {
  CostModel c;  // plausible magnitudes (ns per unit); the checks below do not depend on them
  c.per_brick = 2000;
  c.per_footprint_pixel = 20;
  c.per_ray = 60;
  c.per_segment = 8;
  c.per_empty_segment = 2;
  c.per_shaded_segment = 15;
  c.per_pixel_blended = 2;
  c.per_composited_pixel = 2;
  c.per_quantized_pixel = 1;
  c.per_encoded_byte = 0.1;
  c.per_lzo_compressed_byte = 1.5;
  c.per_lzo_decompressed_byte = 0.5;
  c.per_scanned_pixel = 0.5;
  c.per_span_pixel_applied = 1;
  c.source = "test";
  return c;
}

void check_against_kernel(const Case& k) {
  const sortlast::test::DenseCoreRender scene({41, 37, 33}, 0.5, 8, k.occlusion);
  const Renderer& renderer = scene.renderer;
  // With the level of detail the cluster renders with it, and the kernel image stays without.
  std::optional<Renderer> lod;
  if (k.lod_levels > 0) {
    RendererOptions o = renderer.options();
    o.params.lod = LevelOfDetail::Transmittance;
    o.params.lod_levels = k.lod_levels;
    lod.emplace(*scene.volume, sortlast::test::dense_core_tf(), o);
  }
  CameraSpec spec;
  spec.azimuth_deg = 35;
  spec.elevation_deg = 20;
  Configuration config;
  config.scene.camera = spec;
  config.scene.width = 96;
  config.scene.height = 72;
  config.frames.count = k.frames;
  config.frames.azimuth_increment_deg = 7;
  config.frames.pipelined = k.pipelined;
  const std::vector<Camera> path = camera_path(config, scene.volume->info());
  const Camera& camera = path.back();  // the output is the last frame's
  config.cluster.platform = std::string(SORTLAST_SOURCE_DIR) +
                            (k.nodes > 32 ? "/platforms/paper-cluster-64.xml"
                                          : "/platforms/paper-cluster-32.xml");
  config.cluster.nodes = k.nodes;
  config.cluster.cores_per_node = k.cores;
  config.compositing.lzo = k.lzo;
  config.occlusion.enabled = k.occlusion;
  config.occlusion.threshold = 20;
  config.occlusion.band_timing = k.band_timing;
  config.occlusion.band_rows = 5;
  config.occlusion.propagation = k.propagation;
  config.occlusion.schedule = k.schedule;
  WorkCounters single_work;
  const FloatImage single = renderer.render(camera, 1, &single_work);
  const SimulationOutput out = simulate(config, lod ? *lod : renderer, path, test_costs());
  INFO(k.nodes << " nodes, lzo " << k.lzo << ", occlusion " << k.occlusion << ", " << k.frames
               << " frames, pipelined " << k.pipelined << ", " << to_string(k.propagation) << ", "
               << to_string(k.schedule));
  CHECK(out.row.frame_time_s > 0);
  CHECK(out.row.frame_time_s >= out.row.render_s);
  CHECK(out.row.bytes_sent == out.row.bytes_received);
  if (k.frames == 1) {
    CHECK(out.row.work.bricks_rendered == single_work.bricks_rendered);  // each brick once
    CHECK(out.row.latency_s == out.row.frame_time_s);
  } else {
    // Every frame renders its bricks once; the views differ, so the counts may too.
    uint64_t bricks = 0;
    for (const Camera& c : path) {
      WorkCounters w;
      renderer.render(c, 1, &w);
      bricks += w.bricks_rendered;
    }
    CHECK(out.row.work.bricks_rendered == bricks);
    CHECK(out.row.latency_s > 0);
    CHECK(out.row.throughput_fps > 0);
    // Synchronous frames follow each other: one frame per (latency + next-frame message).
    if (!k.pipelined) CHECK(out.row.throughput_fps * out.row.latency_s < 1.0);
  }
  // The level of detail adds its own bound (docs/numerics.md) to the occlusion threshold's.
  const double float_tolerance = (k.occlusion ? 0.5 / 255 : 1e-5) + k.lod_levels / 255.0;
  CHECK(max_abs_difference(out.composited, single) <= float_tolerance);
  CHECK(max_abs_difference(out.frame, quantize_rgb(single)) <= 1 + k.lod_levels);
  if (lod) {
    CHECK(out.row.work.rays_coarse > 0);
    if (k.nodes > 1 && k.propagation == SpanPropagation::Direct) {
      CHECK(out.row.occlusion_dark_span_pixels > 0);
      CHECK(out.row.occlusion_dark_span_pixels_applied > 0);
    } else {
      CHECK(out.row.occlusion_dark_span_pixels == 0);  // relays send opaque spans only
    }
  }
  CHECK(out.row.schedule == to_string(k.schedule));
  if (k.occlusion) {
    // Pixels do become opaque, by blends, while the frame renders.
    CHECK(out.row.opaque_half_s > 0);
    CHECK(out.row.opaque_half_s <= out.row.render_s);
  }
  if (k.occlusion && k.nodes > 1) {
    CHECK(out.row.occlusion_span_pixels > 0);
    if (k.spans_arrive) {
      CHECK(out.row.work.rays_skipped_occluded > 0);
      CHECK(out.row.occlusion_span_pixels_applied > 0);
    }
    CHECK(out.row.propagation == to_string(k.propagation));
    // Only relays forward, and with three nodes or more something is always passed on here.
    if (k.propagation == SpanPropagation::Direct || k.nodes < 3)
      CHECK(out.row.occlusion_span_pixels_forwarded == 0);
    else
      CHECK(out.row.occlusion_span_pixels_forwarded > 0);
  }
  sim::test::check_timeline(out, k.nodes, k.frames);
}

}  // namespace

#define SIM_CASE(NAME, ...) \
  TEST_CASE("simulated frame equals the kernel image: " NAME, "[sim][frame]") { \
    check_against_kernel(Case{__VA_ARGS__});                                    \
  }

SIM_CASE("1 node", 1)
SIM_CASE("2 nodes", 2)
SIM_CASE("3 nodes", 3)
SIM_CASE("5 nodes", 5)
SIM_CASE("7 nodes", 7)
SIM_CASE("13 nodes", 13)
SIM_CASE("32 nodes", 32)
SIM_CASE("48 nodes", 48)
SIM_CASE("64 nodes", 64)
SIM_CASE("3 nodes with LZO", 3, true)
SIM_CASE("13 nodes with LZO", 13, true)
SIM_CASE("5 nodes of 1 core", 5, false, false, 1)
SIM_CASE("64 nodes of 4 cores, most with fewer bricks than cores", 64, false, false, 4)
SIM_CASE("2 nodes with occlusion", 2, false, true)
SIM_CASE("8 nodes with occlusion", 8, false, true)
SIM_CASE("8 nodes with occlusion and LZO", 8, true, true)
SIM_CASE("4 synchronous frames on 5 nodes", 5, false, false, 2, 4, false)
SIM_CASE("4 pipelined frames on 5 nodes", 5, false, false, 2, 4, true)
SIM_CASE("3 pipelined frames on 8 nodes with occlusion and LZO", 8, true, true, 2, 3, true)
SIM_CASE("8 nodes with band-level occlusion timing", 8, false, true, 2, 1, false, true)
SIM_CASE("13 nodes of 1 core with band-level occlusion timing and LZO", 13, true, true, 1, 1,
         false, true)
SIM_CASE("8 nodes with relayed occlusion", 8, false, true, 2, 1, false, false,
         SpanPropagation::Relay)
SIM_CASE("11 nodes with occlusion along the tree", 11, false, true, 2, 1, false, false,
         SpanPropagation::Tree)
SIM_CASE("61 nodes with relayed occlusion", 61, false, true, 2, 1, false, false,
         SpanPropagation::Relay)
SIM_CASE("3 pipelined frames on 13 nodes with occlusion along the tree and band timing", 13,
         false, true, 2, 3, true, true, SpanPropagation::Tree)

// Occluder-first (occlusion@schedule): the same frame for node counts 1 to 64, with spans.
#define SCHEDULE_CASE(N, SCHEDULE, NAME)                                                        \
  TEST_CASE("simulated frame equals the kernel image: " NAME ", " #N " nodes, occlusion",       \
            "[sim][frame][schedule]") {                                                         \
    Case k{N, false, true};                                                                     \
    k.schedule = BrickSchedule::SCHEDULE;                                                       \
    k.spans_arrive = (N) < 32;                                                                  \
    check_against_kernel(k);                                                                    \
  }

SCHEDULE_CASE(1, OccluderFirst, "occluder-first")
SCHEDULE_CASE(2, OccluderFirst, "occluder-first")
SCHEDULE_CASE(3, OccluderFirst, "occluder-first")
SCHEDULE_CASE(5, OccluderFirst, "occluder-first")
SCHEDULE_CASE(8, OccluderFirst, "occluder-first")
SCHEDULE_CASE(11, OccluderFirst, "occluder-first")
SCHEDULE_CASE(16, OccluderFirst, "occluder-first")
SCHEDULE_CASE(23, OccluderFirst, "occluder-first")
SCHEDULE_CASE(32, OccluderFirst, "occluder-first")
SCHEDULE_CASE(47, OccluderFirst, "occluder-first")
SCHEDULE_CASE(61, OccluderFirst, "occluder-first")
SCHEDULE_CASE(64, OccluderFirst, "occluder-first")

SCHEDULE_CASE(1, OccluderFirstBehind, "occluder-first-behind")
SCHEDULE_CASE(3, OccluderFirstBehind, "occluder-first-behind")
SCHEDULE_CASE(8, OccluderFirstBehind, "occluder-first-behind")
SCHEDULE_CASE(11, OccluderFirstBehind, "occluder-first-behind")
SCHEDULE_CASE(32, OccluderFirstBehind, "occluder-first-behind")
SCHEDULE_CASE(61, OccluderFirstBehind, "occluder-first-behind")
SCHEDULE_CASE(64, OccluderFirstBehind, "occluder-first-behind")

#define LOD_CASE(NAME, ...)                                                               \
  TEST_CASE("simulated frame with level of detail within its bound: " NAME,               \
            "[sim][frame][lod]") {                                                        \
    Case k __VA_ARGS__;                                                                   \
    check_against_kernel(k);                                                              \
  }

LOD_CASE("1 node", {.nodes = 1, .occlusion = true, .lod_levels = 2})
LOD_CASE("3 nodes", {.nodes = 3, .occlusion = true, .lod_levels = 2})
LOD_CASE("8 nodes with band timing",
         {.nodes = 8, .occlusion = true, .band_timing = true, .lod_levels = 2})
LOD_CASE("8 nodes relayed", {.nodes = 8, .occlusion = true,
                             .propagation = SpanPropagation::Relay, .lod_levels = 2})

TEST_CASE("simulated frame equals the kernel image: occluder-first, 5 nodes, no occlusion",
          "[sim][frame][schedule]") {
  Case k{5};
  k.schedule = BrickSchedule::OccluderFirst;
  check_against_kernel(k);
}
