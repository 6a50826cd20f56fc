// One node's whole frame on a real transport: the MPI backend runs it on every rank, the tests
// on threaded loopback ranks. The node renderer renders the node's bricks on background
// threads while the calling thread (the node's communication thread, the only one using
// `comm`) exchanges occlusion spans: it applies the spans that arrive under the blend lock and
// scans and sends once `threshold` pixels have become opaque. Then the compositing strategy
// (kernel/cluster/strategies/registry.h; direct send: fragments to the tile owners, this node's
// tile composited, quantized and sent to the master), and on the master the frame assembled.
// Late spans are drained, and the call returns once every message this node sent has left it.
//
// The simulator runs the same pieces from its actors (exchange_while_rendering against its
// render actors, the strategy's NodeCompositing, drain_spans), because there a SimGrid actor,
// not a thread, waits; both transports therefore wake, poll, scan and apply spans alike.
#pragma once

#include <chrono>
#include <cstdint>
#include <functional>
#include <optional>
#include <vector>

#include "kernel/cluster/communicator.h"
#include "kernel/cluster/direct_send_driver.h"
#include "kernel/cluster/span_exchange.h"
#include "kernel/cluster/strategies/registry.h"
#include "kernel/render/node_renderer.h"
#include "kernel/render/raycaster.h"

namespace sortlast {

// The communication thread's wait when nothing can arrive: it still wakes on opaque pixels and
// at the end of the render, and a frame that outlasts it only costs one more pass.
inline constexpr std::chrono::microseconds kNoTimeout = std::chrono::hours(1);

struct NodeFrameSettings {
  // The compositing strategy (kernel/cluster/strategies/registry.h) and its options.
  const CompositingStrategy* compositing = &compositing_strategy(kDefaultCompositing, {});
  DirectSendOptions direct_send;  // encoding, pixel format, the master's rank
  bool occlusion = false;         // exchange spans (the caller sets ctx.params.skip_opaque)
  int threshold = 100;            // newly opaque pixels between scans, >= 1
  SpanPropagation propagation = kDefaultPropagation;  // who sends spans to whom
  int threads = 1;                // render threads, >= 1
  BrickSchedule schedule = kDefaultBrickSchedule;  // the order they take bricks in
  // Longest sleep of the communication thread between looks at the network while the render
  // threads work (spans reach them at most this late).
  std::chrono::microseconds poll{1000};
  // Called at each compositing step too (a measured timeline switches its phases there); none
  // by default.
  CompositingHook on_step;
};

// Seconds on the caller's clock. tile_done is -1 for a node whose tile is empty, frame_end -1
// except on the master.
struct NodeFrameTimes {
  double start = 0, render_end = 0, tile_done = -1, frame_end = -1;
  double occlusion_busy = 0;  // the communication thread's time applying, scanning, sending
};

struct NodeFrameResult {
  NodeFrameTimes times;
  WorkCounters work;
  SpanCounters spans;
  DirectSendCounters direct_send;
  TileImage tile;               // this node's composited float tile
  std::optional<Image8> frame;  // on the master
};

// The communication thread while its node renders: waits for `threshold` new opaque pixels or
// `poll`, whichever comes first, then (one Polls unit of work) applies the spans that arrived
// under the blend lock, and scans and sends once `threshold` pixels have become opaque since
// the last scan. It waits only for what its place in the visibility order can bring: a node
// with nobody behind is not woken by opaque pixels (it has no one to tell), and once every node
// in front has ended its spans (at once for the front node) there is no poll timeout (nothing
// can arrive). At least one pass, also after the last brick: a render over before the first
// look still owes its opaque pixels to the nodes behind, which may be rendering yet. `busy`
// accumulates the time spent applying, scanning and sending (on `clock`).
void exchange_while_rendering(RenderProgress& job, Communicator& comm, SpanExchange& spans,
                              TileImage& shared, const NodeFrameSettings& settings,
                              const std::function<double()>& clock, double& busy);

// Node comm.rank() (< plan.node_count()) renders `bricks` (its region's, front to back).
// `clock` gives the times; `while_rendering`, if given, runs on the calling thread once the
// render threads have started (a test hook may throw there).
NodeFrameResult run_node_frame(Communicator& comm, const FrameContext& ctx,
                               const DirectSendPlan& plan, const std::vector<int64_t>& bricks,
                               const NodeFrameSettings& settings,
                               const std::function<double()>& clock,
                               const std::function<void()>& while_rendering = {});

}  // namespace sortlast
