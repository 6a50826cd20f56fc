// Shared pieces of the cluster tests: a small scene rendered whole and per node, and direct
// send on a Stepped loopback. The reference for every composited image is the single-node
// render of the same scene.
#pragma once

#include <catch2/catch.hpp>

#include <cstring>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "kernel/cluster/decomposition.h"
#include "kernel/cluster/direct_send.h"
#include "kernel/cluster/direct_send_driver.h"
#include "kernel/cluster/loopback.h"
#include "kernel/cluster/node_frame.h"
#include "kernel/render/node_renderer.h"
#include "kernel/render/renderer.h"
#include "tests/cpp/test_support.h"

namespace sortlast::test {

inline const std::vector<int> kNodeCounts{1, 2, 3, 5, 7, 13, 32, 48, 64};

inline bool same_bits(const TileImage& a, const TileImage& b) {
  return a.rect() == b.rect() &&
         std::memcmp(a.pixels().data(), b.pixels().data(), a.pixels().size() * sizeof(RgbT)) == 0;
}

// Nodes 0 .. p-1 front to back, each bounding rect the whole width x height screen: equal
// full-frame images, for the closed forms of the compositing costs.
inline DirectSendPlan equal_plan(int p, int width, int height) {
  DirectSendPlan plan;
  plan.width = width;
  plan.height = height;
  plan.tiles = screen_tiles(width, height, p);
  plan.bounding.assign(size_t(p), Rect{0, 0, width, height});
  for (int i = 0; i < p; ++i) {
    plan.order.push_back(i);
    plan.rank.push_back(i);
  }
  return plan;
}

// Pastes tiles into a frame.
inline FloatImage frame_of(const std::vector<TileImage>& tiles, int width, int height) {
  FloatImage out(width, height);
  for (const TileImage& t : tiles)
    for (int y = t.rect().y0; y < t.rect().y1; ++y)
      std::memcpy(out.row(y) + t.rect().x0, t.row(y), size_t(t.width()) * sizeof(RgbT));
  return out;
}

// A small scene rendered whole and per node.
struct Scene {
  std::unique_ptr<Volume> volume;
  std::unique_ptr<Renderer> renderer;
  Camera camera;

  Scene(const RendererOptions& options, const TransferFunction& tf, Index3 dims,
        std::array<double, 3> spacing, const CameraSpec& spec, int width, int height)
      : volume(smooth_volume(dims, spacing)),
        renderer(std::make_unique<Renderer>(*volume, tf, options)),
        camera(make_camera(spec, volume->info(), width, height)) {}

  const std::array<double, 3>& spacing() const { return volume->info().spacing; }
};

// Every node's shared buffer after rendering its bricks, each on its own.
inline std::vector<FloatImage> render_nodes(const Scene& s, const Decomposition& d,
                                     std::vector<WorkCounters>* work = nullptr) {
  const FrameContext ctx = s.renderer->context(s.camera);
  const auto bricks = d.bricks_by_node(s.renderer->visible_order(s.camera));
  std::vector<FloatImage> out;
  for (int node = 0; node < d.node_count(); ++node) {
    out.emplace_back(s.camera.width(), s.camera.height());
    const WorkCounters w = render_node(ctx, bricks[size_t(node)], out.back(), 1);
    if (work) work->push_back(w);
  }
  return out;
}

// Each node's bounding rectangle cut from its rendered frame: the shared buffers a strategy
// takes.
inline std::vector<TileImage> bounding_buffers(const DirectSendPlan& plan,
                                               const std::vector<FloatImage>& rendered) {
  std::vector<TileImage> shared;
  for (int r = 0; r < plan.node_count(); ++r) {
    const Rect& b = plan.bounding[size_t(r)];
    shared.emplace_back(b);
    for (int y = b.y0; y < b.y1; ++y)
      std::copy(rendered[size_t(r)].row(y) + b.x0, rendered[size_t(r)].row(y) + b.x1,
                shared.back().row(y));
  }
  return shared;
}

// Whole node frames as the threaded tests run them: two render threads, a scan every 5 newly
// opaque pixels and a look at the network every 100 us, so that spans (with `occlusion`) cross
// while the nodes still render.
inline NodeFrameSettings threaded_frame_settings(bool occlusion) {
  NodeFrameSettings settings;
  settings.occlusion = occlusion;
  settings.threshold = 5;
  settings.threads = 2;
  settings.poll = std::chrono::microseconds(100);
  return settings;
}

// Every node's whole frame (run_node_frame) on its own thread of a Threaded loopback `net`,
// nodes i = ranks i, with a fake clock (only the order of events matters to these tests).
// Checks that every message sent was received and that the master has its frame.
inline std::vector<NodeFrameResult> run_node_frames(
    LoopbackNetwork& net, const FrameContext& ctx, const DirectSendPlan& plan,
    const std::vector<std::vector<int64_t>>& bricks, const NodeFrameSettings& settings) {
  const int n = plan.node_count();
  std::vector<NodeFrameResult> results(static_cast<size_t>(n));
  std::vector<std::thread> ranks;
  double clock = 0;
  std::mutex clock_mutex;
  auto tick = [&] {
    std::lock_guard lock(clock_mutex);
    return clock += 1;
  };
  for (int r = 0; r < n; ++r)
    ranks.emplace_back([&, r] {
      results[size_t(r)] =
          run_node_frame(net.endpoint(r), ctx, plan, bricks[size_t(r)], settings, tick);
    });
  for (std::thread& t : ranks) t.join();
  CHECK(net.in_flight() == 0);
  REQUIRE(results[0].frame);
  return results;
}

// Dense core and opacity snapping: pixels in front go exactly opaque, 96x72.
inline RendererOptions dense_options() { return renderer_options(0.5, 8, true); }

inline Scene dense_scene() {
  const TransferFunction dense = dense_core_tf();
  CameraSpec spec;
  spec.azimuth_deg = 20;
  spec.elevation_deg = 30;
  return Scene(dense_options(), dense, {48, 40, 44}, {1, 1, 1}, spec, 96, 72);
}

struct DirectSendRun {
  std::vector<TileImage> tiles;  // per node, float, before quantization
  Image8 frame;
  DirectSendCounters counters;   // summed over ranks
  uint64_t comm_bytes_sent = 0, comm_bytes_received = 0;
};

// Direct send on a Stepped loopback: every rank sends, then every owner composites and sends
// its tile, then the master assembles.
inline DirectSendRun direct_send_stepped(const DirectSendPlan& plan, const std::vector<FloatImage>& shared,
                                  const DirectSendOptions& options, int comm_size) {
  const int n = plan.node_count();
  LoopbackNetwork net(comm_size);
  std::vector<DirectSendCounters> counters(static_cast<size_t>(comm_size));
  std::vector<TileCompositor> tiles;
  for (int r = 0; r < n; ++r) {
    tiles.emplace_back(plan, r);
    post_fragment_receives(net.endpoint(r), tiles.back(), options);
  }
  post_tile_receives(net.endpoint(options.master), plan);
  for (int r = 0; r < n; ++r)
    send_fragments(net.endpoint(r), plan, shared[size_t(r)], options, counters[size_t(r)]);
  DirectSendRun run;
  for (int r = 0; r < n; ++r) {
    TileCompositor& tile = tiles[size_t(r)];
    REQUIRE(receive_available_fragments(net.endpoint(r), tile, counters[size_t(r)]));
    send_tile(net.endpoint(r), tile, options, counters[size_t(r)]);
    run.tiles.push_back(tile.image());
  }
  run.frame = assemble_frame(net.endpoint(options.master), plan, counters[size_t(options.master)]);
  CHECK(net.in_flight() == 0);
  for (int r = 0; r < comm_size; ++r) {
    run.counters += counters[size_t(r)];
    run.comm_bytes_sent += net.endpoint(r).counters().bytes_sent;
    run.comm_bytes_received += net.endpoint(r).counters().bytes_received;
  }
  return run;
}

// A scene cut into `n` nodes for whole node frames: the plan, each node's bricks in visibility
// order, and direct send's result without occlusion (the frame every node-frame run must give).
struct NodeFramesCase {
  DirectSendPlan plan;
  std::vector<std::vector<int64_t>> bricks;
  DirectSendRun plain;
};

inline NodeFramesCase node_frames_case(const Scene& s, const FrameContext& ctx, int n) {
  const Decomposition d(s.renderer->volume().layout(), n);
  NodeFramesCase c;
  c.plan = make_direct_send_plan(d, s.camera, s.spacing(), ctx.params.opaque_transmittance());
  c.bricks = d.bricks_by_node(s.renderer->visible_order(s.camera));
  c.plain = direct_send_stepped(c.plan, render_nodes(s, d), {}, n);
  return c;
}

}  // namespace sortlast::test
