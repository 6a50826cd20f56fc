#include "sim/simulation.h"

#include <simgrid/s4u.hpp>

#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <chrono>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "kernel/cluster/communicator.h"
#include "kernel/cluster/decomposition.h"
#include "kernel/cluster/direct_send.h"
#include "kernel/cluster/fragment_codec.h"
#include "kernel/cluster/node_frame.h"
#include "kernel/cluster/occlusion.h"
#include "kernel/cluster/strategies/algorithms.h"
#include "kernel/cluster/strategies/registry.h"
#include "kernel/render/compositing.h"
#include "kernel/render/node_renderer.h"
#include "kernel/render/opacity_bound.h"
#include "kernel/render/visibility.h"
#include "kernel/util/error.h"
#include "sim/child_process.h"
#include "sim/network_check.h"
#include "sim/platform.h"
#include "sim/timeline.h"
#include "sim/transport/flow_queues.h"
#include "sim/transport/simgrid_communicator.h"

namespace sortlast::sim {

namespace s4u = simgrid::s4u;

namespace {

// What a node's conductor waits for before it starts the next frame.
enum class Event { RenderDone, CommDone, NextFrame };
struct NodeEvent {
  Event event;
  int frame;
};


// Everything the actors of one node share within one frame (SimGrid actors do not preempt each
// other between simulation calls, so plain state is safe).
struct NodeState {
  int id = 0;
  s4u::Host* host = nullptr;
  std::vector<int64_t> bricks;  // front to back
  std::vector<Rect> footprints;
  std::unique_ptr<BlendScheduler> scheduler;  // takes bricks in config.occlusion.schedule's order
  std::vector<TileImage> finished;
  size_t blended = 0;
  TileImage shared;  // the node's bounding rectangle only: memory follows the node's footprint
  WorkCounters work;
  // The node's blend lock (render actors blend under it; the comm actor applies spans under it)
  // and the in-process signal by which render actors wake the comm actor when pixels become
  // opaque or rendering is over: no simulated time passes (a mailbox would pay the loopback).
  // Made by start_frame: creating them may switch actors, which Simulation::frame must not do.
  s4u::MutexPtr blend_lock, signal_lock;
  s4u::ConditionVariablePtr signal;
  int64_t new_opaque = 0;  // pixels made opaque (or dark) since the comm actor last took the count
  RowMask new_opaque_rows;  // and the rows of `shared` that hold them
  PixelFlags dark;  // over `shared` with the level of detail on: pixels dark in front
  bool render_done = false;
  std::unique_ptr<SimGridCommunicator> comm;
  std::unique_ptr<NodeCompositing> compositing;  // this node's part, posted for at frame start
  std::unique_ptr<SpanExchange> spans;  // with occlusion on
  int render_actors_running = 0;
  double render_start = 0, render_end = 0;
  double occlusion_busy = 0;  // seconds spent scanning, sending and applying spans
  uint64_t control_bytes_received = 0;  // next-frame messages
  SpanCounters span_counts;  // the exchange's, kept when it is freed
  // Blends that made pixels opaque: (simulated seconds, pixels), in time order.
  std::vector<std::pair<double, int64_t>> opaque_events;
};

struct Simulation;

// One frame along the camera path: its view, direct-send plan and the nodes' state.
struct Frame {
  int index = 0;
  Camera camera;
  FrameContext ctx;
  DirectSendPlan plan;
  std::vector<NodeState> nodes;
  float opaque_t = -1;
  float dark_t = -1;  // the level of detail's bound, -1 when it is off
  bool keep_images = false;  // the last frame's images are the simulation's output
  double last_tile = 0, frame_end = 0;
  FrameTimeline timeline;  // every actor's phases in this frame (sim/timeline.h)
  FloatImage composited;
  Image8 frame;
};

struct Simulation {
  const Configuration& config;
  const Renderer& renderer;
  const std::vector<Camera>& cameras;
  const CostModel& cost;
  const CompositingStrategy& compositing;  // config.compositing.algorithm
  Decomposition decomposition;
  std::vector<s4u::Host*> hosts;
  s4u::Host* master = nullptr;
  std::vector<std::unique_ptr<Frame>> frames;  // built when first needed
  uint64_t master_bytes_sent = 0, master_bytes_received = 0;
  CompositingPrices prices;  // the planner's ("auto"), from the platform and the cost model
  // The fidelity level's choices (sim/fidelity.h): whether this run exchanges spans (occlusion
  // on, and not proven useless by the opacity bound) and, when aggregated, the queues that
  // carry the compositing transfers.
  bool exchange_spans = false;
  bool bands_need_fronts = false;  // band timing only on nodes with a node in front
  std::unique_ptr<FlowQueues> queues;
  bool merge_send_runs = false;  // with queues: a node's fragment sends are one execution
  // With queues, one rank per host and frames one at a time: tile owners look ahead while they
  // receive (SimGridCommunicator::receiving_alone).
  bool look_ahead = false;

  int frame_count() const { return int(cameras.size()); }
  // Whether each node has a conductor (several frames). One frame needs none: one starter
  // actor starts every node at once and the nodes report to nobody, so a node has three
  // actors instead of four and sends two messages fewer.
  bool conducted() const { return frame_count() > 1; }
  Frame& frame(int f);
};

s4u::Mailbox* conductor_mailbox(int node) {
  return s4u::Mailbox::by_name("conductor-" + std::to_string(node));
}

// Sends a small heap object nobody waits to see delivered.
template <typename T>
void post(s4u::Mailbox* box, T* message, uint64_t size) {
  box->put_init(message, size)->detach([](void* p) { delete static_cast<T*>(p); });
}

// Builds frame f when first needed. Makes no SimGrid call: another actor could run meanwhile
// and build the same frame.
Frame& Simulation::frame(int f) {
  if (frames[size_t(f)]) return *frames[size_t(f)];
  auto fr = std::make_unique<Frame>();
  fr->index = f;
  fr->timeline.frame = f;
  fr->camera = cameras[size_t(f)];
  fr->ctx = renderer.context(fr->camera);
  // Occlusion across nodes needs snapping at the threshold in every buffer; the kernel's own
  // skip/termination settings decide it for one node.
  if (config.occlusion.enabled) fr->ctx.params.skip_opaque = true;
  fr->opaque_t = fr->ctx.params.opaque_transmittance();
  fr->dark_t = fr->ctx.params.lod_transmittance();
  const BrickedVolume& volume = renderer.volume();
  fr->plan = make_direct_send_plan(decomposition, fr->camera, volume.info().spacing, fr->opaque_t);
  fr->keep_images = f + 1 == frame_count();
  if (fr->keep_images) fr->composited = FloatImage(fr->camera.width(), fr->camera.height());
  const std::vector<std::vector<int64_t>> by_node =
      decomposition.bricks_by_node(renderer.visible_order(fr->camera));
  const int n = config.cluster.nodes;
  fr->nodes.resize(size_t(n));
  for (int i = 0; i < n; ++i) {
    NodeState& node = fr->nodes[size_t(i)];
    node.id = i;
    node.host = hosts[size_t(i)];
    node.bricks = by_node[size_t(i)];
    for (int64_t id : node.bricks)
      node.footprints.push_back(brick_footprint(fr->ctx, volume.brick(id)));
    node.scheduler = std::make_unique<BlendScheduler>(
        node.footprints,
        take_priorities(fr->ctx, node.bricks, node.footprints, config.occlusion.schedule,
                        bounding_behind(fr->plan, i)));
    node.finished.resize(node.bricks.size());
    node.shared = TileImage(fr->plan.bounding[size_t(i)]);
    node.new_opaque_rows = RowMask(node.shared.rect().y0, node.shared.rect().y1);
    if (fr->dark_t >= 0) node.dark = PixelFlags(node.shared.rect());
    for (const Rect& r : node.footprints) SL_CHECK(node.shared.rect().intersect(r) == r);
    node.comm = std::make_unique<SimGridCommunicator>(f, i, n + 1, cost, queues.get());
    node.comm->merge_send_runs(merge_send_runs);
    node.comm->allow_look_ahead(look_ahead);
    if (exchange_spans)
      node.spans = std::make_unique<SpanExchange>(fr->plan, i, config.occlusion.propagation,
                                                  fr->dark_t);
  }
  frames[size_t(f)] = std::move(fr);
  return *frames[size_t(f)];
}

// The node's dark flags for its render actors, null with the level of detail off.
const PixelFlags* dark_of(const Frame& f, const NodeState& node) {
  return f.dark_t >= 0 ? &node.dark : nullptr;
}

// Under the node's blend lock, as the kernel's render threads do: blends every brick that may be
// blended now that `position` is rendered, and wakes the comm actor if pixels became opaque.
void blend_ready(Simulation& s, Frame& f, NodeState& node, size_t position) {
  std::unique_lock lock(*node.blend_lock);
  for (size_t ready : node.scheduler->complete(position)) {
    const TileImage& tile = node.finished[ready];
    const BlendResult blended = blend_into_shared(node.shared, tile, f.opaque_t, f.dark_t);
    const int64_t opaque = blended.newly_opaque, dark = blended.newly_dark;
    node.new_opaque_rows.mark(blended.opaque);
    WorkCounters blend_work;
    blend_work.pixels_blended = uint64_t(tile.rect().area());
    execute_ops(s.cost.render_ops(blend_work));
    node.work += blend_work;
    node.finished[ready] = TileImage();
    ++node.blended;
    if (opaque > 0) node.opaque_events.emplace_back(s4u::Engine::get_clock(), opaque);
    if (opaque + dark > 0) {
      node.new_opaque += opaque + dark;
      node.signal->notify_all();
    }
  }
}

// The node's rendering is over: every brick rendered and blended.
void end_render(Simulation& s, Frame& f, NodeState& node) {
  SL_CHECK_EQ(node.blended, node.bricks.size());
  node.render_end = s4u::Engine::get_clock();
  node.finished = {};
  node.scheduler.reset();
  node.render_done = true;
  node.signal->notify_all();
  if (s.conducted())
    post(conductor_mailbox(node.id), new NodeEvent{Event::RenderDone, f.index}, 0);
}

void render_actor(Simulation& s, Frame& f, NodeState& node, int core) {
  const double started = s4u::Engine::get_clock();
  while (!node.scheduler->all_taken()) {
    const size_t position = node.scheduler->take_next();
    // Held while rendered, bands included (streamed bricks: built now, freed after).
    const BrickRef held = s.renderer.volume().acquire(node.bricks[position]);
    const Brick& brick = *held;
    WorkCounters brick_work;
    TileImage image;
    if (s.exchange_spans && s.config.occlusion.band_timing &&
        (!s.bands_need_fronts || f.plan.rank[size_t(node.id)] > 0)) {
      // Band by band: each band sees the shared buffer after the previous band's cost, so
      // spans received meanwhile reach it.
      image = begin_brick(f.ctx, brick, brick_work);
      execute_ops(s.cost.render_ops(brick_work));
      const Rect r = image.rect();
      for (int y = r.y0; y < r.y1; y += s.config.occlusion.band_rows) {
        WorkCounters band;
        render_brick_rows(f.ctx, brick, &node.shared, y, y + s.config.occlusion.band_rows, image,
                          band, dark_of(f, node));
        execute_ops(s.cost.render_ops(band));
        brick_work += band;
      }
    } else {
      image = render_brick(f.ctx, brick, &node.shared, brick_work, dark_of(f, node));
      execute_ops(s.cost.render_ops(brick_work));
    }
    node.work += brick_work;
    node.finished[position] = std::move(image);
    blend_ready(s, f, node, position);
  }
  f.timeline.add({f.index, node.id, ActorKind::Render, core, Phase::Render, started,
                   s4u::Engine::get_clock()});
  // When the last render actor runs out of bricks, every brick has been rendered and, its
  // dependencies being complete, blended.
  if (--node.render_actors_running == 0) end_render(s, f, node);
}

// The node's render actors as its communication thread sees them (kernel/render/node_renderer.h).
class SimulatedRenderProgress final : public RenderProgress {
 public:
  explicit SimulatedRenderProgress(NodeState& node) : node_(node) {}

  bool finished() const override { return node_.render_done; }
  void wait(std::chrono::microseconds timeout, int64_t opaque_threshold) override {
    const double deadline =
        s4u::Engine::get_clock() + std::chrono::duration<double>(timeout).count();
    std::unique_lock lock(*node_.signal_lock);
    while (!node_.render_done && node_.new_opaque < opaque_threshold)
      if (node_.signal->wait_until(lock, deadline) == std::cv_status::timeout) return;
  }
  int64_t take_new_opaque(RowMask& rows) override {
    rows.merge(node_.new_opaque_rows);
    node_.new_opaque_rows.clear();
    return std::exchange(node_.new_opaque, 0);
  }
  void locked(const std::function<void()>& f) override {
    std::unique_lock lock(*node_.blend_lock);
    f();
  }
  PixelFlags* dark_flags() override { return node_.dark.rect().empty() ? nullptr : &node_.dark; }

 private:
  NodeState& node_;
};

void wait_for_render(NodeState& node) {
  std::unique_lock lock(*node.signal_lock);
  while (!node.render_done) node.signal->wait(lock);
}

// While the node renders: with occlusion, the real communication thread's loop
// (kernel/cluster/node_frame.h), which wakes on opaque pixels or every poll interval, applies the
// spans that arrived and scans and sends to the nodes behind; then the end of spans to them.
void render_phase(Simulation& s, Frame& f, NodeState& node) {
  if (node.spans && !node.spans->alone()) {
    // One standing receive per sender in front, up to 8 at once: spans from every sender flow
    // together as over separate TCP connections.
    node.comm->keep_standing_receives(kSpanTag, std::clamp(node.spans->senders(), 1, 8));
    SimulatedRenderProgress progress(node);
    NodeFrameSettings settings;
    settings.occlusion = true;
    settings.threshold = s.config.occlusion.threshold;
    settings.propagation = s.config.occlusion.propagation;
    RecordingCommunicator comm(*node.comm, f.timeline, node.id, ActorKind::Comm);
    comm.set_phases(Phase::Scan, Phase::WaitFragments);  // it only polls: nothing waits
    exchange_while_rendering(progress, comm, *node.spans, node.shared, settings,
                             [] { return s4u::Engine::get_clock(); }, node.occlusion_busy);
  } else {
    wait_for_render(node);
  }
  if (node.spans) node.spans->finish(*node.comm);
}

DirectSendOptions direct_send_options(const Simulation& s) {
  return {s.config.compositing.encoding(), s.config.cluster.nodes, s.config.compositing.pixels,
          s.config.compositing.radix_k, s.prices};
}

// Takes the span messages still to come, keeps the exchange's counts and frees it.
void end_spans(NodeState& node) {
  drain_spans(*node.comm, *node.spans);
  node.comm->stop_standing_receives(kSpanTag);
  node.span_counts = node.spans->counters();
  node.spans.reset();
}

// The compositing strategy (kernel/cluster/strategies/registry.h; direct send: fragments to the
// tile owners, then, as tile owner, composite this node's tile and send it to the master). Late
// spans are taken meanwhile, as on a real node (kernel/cluster/node_frame.cpp). Each step goes
// through a RecordingCommunicator, which splits it into charged work and waiting; the hook names
// the phases, and waits for the fragments to leave before the tile is sent.
void composite(Frame& f, NodeState& node) {
  DirectSendCounters counters;
  RecordingCommunicator comm(*node.comm, f.timeline, node.id, ActorKind::Comm);
  NodeCompositing& compositing = *node.compositing;
  const auto hook = [&](CompositingStep step) {
    switch (step) {
      case CompositingStep::SendFragments:
        comm.set_phases(Phase::EncodeFragments, Phase::WaitFragments);
        break;
      case CompositingStep::ReceiveFragments:
        comm.set_phases(Phase::Composite, Phase::WaitFragments);
        node.comm->receiving_alone(true);  // the node's rendering is over
        break;
      case CompositingStep::TileComplete:
        node.comm->receiving_alone(false);
        comm.set_phases(Phase::Composite, Phase::WaitFragmentsSent);
        comm.wait_sent();
        if (compositing.image().rect().empty()) break;
        f.last_tile = std::max(f.last_tile, s4u::Engine::get_clock());
        if (f.keep_images) composite_under(f.composited.as_tile(), compositing.image(), -1.0f);
        comm.set_phases(Phase::EncodeTile, Phase::WaitTileSent);
        break;
    }
  };
  compositing.run(comm, node.shared, node.spans.get(), hook, counters);
  if (node.spans) end_spans(node);
  comm.wait_sent();
}

// Posts this node's receives for the frame before it renders, as a real tile owner posts its
// MPI_Irecvs at the start of the frame (kernel/cluster/node_frame.cpp does the same).
void begin_compositing(Simulation& s, Frame& f, NodeState& node) {
  node.compositing = s.compositing.begin_node(*node.comm, f.plan, direct_send_options(s));
}

void comm_actor(Simulation& s, Frame& f, NodeState& node) {
  begin_compositing(s, f, node);
  render_phase(s, f, node);
  composite(f, node);
  if (s.conducted()) post(conductor_mailbox(node.id), new NodeEvent{Event::CommDone, f.index}, 0);
}

// Starts a node's actors for frame `f`.
void start_frame(Simulation& s, Frame& f, NodeState& node) {
  node.render_start = s4u::Engine::get_clock();
  node.blend_lock = s4u::Mutex::create();
  node.signal_lock = s4u::Mutex::create();
  node.signal = s4u::ConditionVariable::create();
  const std::string tag = std::to_string(f.index) + "-" + std::to_string(node.id);
  // A core with no brick left to take starts, finds the queue empty and stops at once, having
  // rendered for no time. A single frame records that without the actor: past 256 nodes most
  // nodes have fewer bricks than cores. (Conducted frames keep every actor.)
  const int cores = s.config.cluster.cores_per_node;
  const int actors = s.conducted() ? cores : std::min(cores, int(node.bricks.size()));
  node.render_actors_running = actors;
  const double now = s4u::Engine::get_clock();
  for (int c = actors; c < cores; ++c)
    f.timeline.add({f.index, node.id, ActorKind::Render, c, Phase::Render, now, now});
  if (actors == 0) end_render(s, f, node);
  for (int c = 0; c < actors; ++c)
    s4u::Actor::create("render-" + tag + "-" + std::to_string(c), node.host,
                       [&s, &f, &node, c] { render_actor(s, f, node, c); });
  s4u::Actor::create("comm-" + tag, node.host, [&s, &f, &node] { comm_actor(s, f, node); });
}

// Starts the node's frames one after the other. Synchronous frames: frame f+1 starts when the
// master's next-frame message for it arrives (sent once frame f is assembled). Pipelined
// (paper, Fig. 1): frame f+1 starts as soon as the node has rendered frame f, while its comm
// actor still composites f; two frame buffers, so it also waits until frame f-1 is sent.
void conductor_actor(Simulation& s, int node_id) {
  int rendered = -1, communicated = -1;
  auto wait = [&](auto satisfied) {
    while (!satisfied()) {
      std::unique_ptr<NodeEvent> e(conductor_mailbox(node_id)->get<NodeEvent>());
      if (e->event == Event::RenderDone) rendered = std::max(rendered, e->frame);
      if (e->event == Event::CommDone) communicated = std::max(communicated, e->frame);
      if (e->event == Event::NextFrame) {
        Frame& next = s.frame(e->frame);
        next.nodes[size_t(node_id)].control_bytes_received += kControlBytes;
        return;  // next frames arrive in order, one at a time
      }
    }
  };
  for (int f = 0; f < s.frame_count(); ++f) {
    if (f > 0 && s.config.frames.pipelined)
      wait([&] { return rendered >= f - 1 && communicated >= f - 2; });
    else if (f > 0)
      wait([] { return false; });  // until the NextFrame message
    Frame& frame = s.frame(f);
    start_frame(s, frame, frame.nodes[size_t(node_id)]);
  }
  // Drain what the last frames report, so that no message is left in a mailbox.
  const int last = s.frame_count() - 1;
  wait([&] { return rendered >= last && communicated >= last; });
}

void master_actor(Simulation& s) {
  for (int f = 0; f < s.frame_count(); ++f) {
    Frame& fr = s.frame(f);
    const int n = s.config.cluster.nodes;
    SimGridCommunicator endpoint(f, n, n + 1, s.cost, s.queues.get());
    RecordingCommunicator comm(endpoint, fr.timeline, kMasterNode, ActorKind::Master);
    comm.set_phases(Phase::Assemble, Phase::WaitTiles);
    s.compositing.begin_master(comm, fr.plan, direct_send_options(s));
    DirectSendCounters counters;
    Image8 image = s.compositing.assemble(comm, fr.plan, direct_send_options(s), counters);
    s.master_bytes_received += endpoint.counters().bytes_received;
    fr.frame_end = s4u::Engine::get_clock();
    if (fr.keep_images) fr.frame = std::move(image);
    if (f + 1 < s.frame_count() && !s.config.frames.pipelined)
      for (int node = 0; node < s.config.cluster.nodes; ++node) {
        s.master_bytes_sent += kControlBytes;
        post(conductor_mailbox(node), new NodeEvent{Event::NextFrame, f + 1}, kControlBytes);
      }
  }
}

// When the frame's first node started it.
double frame_start(const Frame& f) {
  double start = f.frame_end;
  for (const NodeState& node : f.nodes) start = std::min(start, node.render_start);
  return start;
}

// What the timeline needs of the nodes once the frame is over.
void finish_timeline(Frame& f) {
  FrameTimeline& t = f.timeline;
  t.start = frame_start(f);
  t.end = f.frame_end;
  for (const NodeState& node : f.nodes) {
    t.render_start.push_back(node.render_start);
    t.render_end.push_back(node.render_end);
  }
}

// Where the last frame's time goes: render imbalance and the critical path's main phase.
void summarize_path(const Frame& last, const CriticalPath& path, ResultRow& row) {
  row.render_imbalance = render_imbalance(last.timeline);
  const std::optional<Phase> phase = path.dominant();
  row.critical_phase = phase ? phase_name(*phase) : "none";
  row.critical_phase_s = phase ? path.seconds(*phase) : 0;
  row.critical_render_s = path.seconds(Phase::Render);
  row.critical_network_s =
      path.seconds(Phase::FragmentTransfer) + path.seconds(Phase::TileTransfer);
}

// Seconds from `start` until half of the pixels the blends of `f` made opaque had become
// opaque (ResultRow::opaque_half_s); 0 if none did.
double opaque_half_time(const Frame& f, double start) {
  std::vector<std::pair<double, int64_t>> events;
  int64_t total = 0;
  for (const NodeState& node : f.nodes) {
    events.insert(events.end(), node.opaque_events.begin(), node.opaque_events.end());
    for (const auto& e : node.opaque_events) total += e.second;
  }
  std::sort(events.begin(), events.end());
  int64_t seen = 0;
  for (const auto& [time, pixels] : events) {
    seen += pixels;
    if (2 * seen >= total) return time - start;
  }
  return 0;
}

// The results row: times of the last frame, latency and throughput of the sequence, traffic
// and work summed over every frame.
ResultRow summarize(const Simulation& s, const CriticalPath& path) {
  const Configuration& config = s.config;
  const Frame& last = *s.frames.back();
  ResultRow row = configuration_row(config, last.ctx.params.step_mm, last.camera.width(),
                                    last.camera.height());
  double latency_sum = 0;
  for (const auto& fr : s.frames) {
    for (const NodeState& node : fr->nodes) {
      row.bytes_sent += node.comm->counters().bytes_sent;
      row.bytes_received += node.comm->counters().bytes_received + node.control_bytes_received;
      row.occlusion_span_pixels += node.span_counts.span_pixels_sent;
      row.occlusion_span_bytes += node.span_counts.bytes_sent;
      row.occlusion_span_messages += node.span_counts.messages_sent;
      row.occlusion_span_pixels_applied += node.span_counts.span_pixels_applied;
      row.occlusion_span_pixels_forwarded += node.span_counts.span_pixels_forwarded;
      row.occlusion_dark_span_pixels += node.span_counts.dark_span_pixels_sent;
      row.occlusion_dark_span_pixels_applied += node.span_counts.dark_span_pixels_applied;
      row.work += node.work;
    }
    latency_sum += fr->frame_end - frame_start(*fr);
  }
  row.bytes_sent += s.master_bytes_sent;
  row.bytes_received += s.master_bytes_received;
  const double start = frame_start(last);
  double render_end = 0, occlusion = 0;
  for (const NodeState& node : last.nodes) {
    render_end = std::max(render_end, node.render_end);
    occlusion = std::max(occlusion, node.occlusion_busy);
  }
  row.frame_time_s = last.frame_end - start;
  row.frame_time_min_s = row.frame_time_max_s = row.frame_time_s;
  row.render_s = render_end - start;
  row.opaque_half_s = opaque_half_time(last, start);
  row.occlusion_exchange_s = occlusion;
  row.compositing_s = std::max(0.0, last.last_tile - render_end);
  row.gather_s = std::max(0.0, last.frame_end - std::max(last.last_tile, render_end));
  summarize_path(last, path, row);
  if (&s.compositing == &auto_strategy())
    set_planner_columns(row, plan_compositing(last.plan, direct_send_options(s)));
  const int frames = s.frame_count();
  row.latency_s = latency_sum / frames;
  const double first_end = s.frames.front()->frame_end;
  row.throughput_fps = frames == 1 ? (first_end > 0 ? 1.0 / first_end : 0)
                                   : double(frames - 1) / (last.frame_end - first_end);
  return row;
}

}  // namespace

std::vector<Camera> camera_path(const Configuration& config, const VolumeInfo& info) {
  std::vector<Camera> path;
  for (int f = 0; f < config.frames.count; ++f) {
    CameraSpec spec = config.scene.camera;
    spec.azimuth_deg += f * config.frames.azimuth_increment_deg;
    path.push_back(make_camera(spec, info, config.scene.width, config.scene.height));
  }
  return path;
}

namespace {

// argv for s4u::Engine: the program name, quieter configuration logging, then `engine_args`.
struct EngineArgs {
  std::vector<std::string> args;
  std::vector<char*> argv;
  int argc = 0;

  explicit EngineArgs(const std::vector<std::string>& engine_args)
      : args{"sortlast", "--log=xbt_cfg.threshold:warning", "--log=s4u_actor.threshold:warning"} {
    // Configuration changes are the experiment's own settings: no need to log them. Nor the
    // s4u_actor INFO that a sleep is shorter than SimGrid's timing accuracy (surf/precision,
    // 1 ns): the waits for queued messages model such times on purpose (an 8-byte end of spans
    // takes about 0.6 ns on 10 Gbit/s; sums also leave gaps of 1e-20 s), SimGrid sleeps them
    // all the same, and 20 such lines per configuration buried the log of a 1000-node run.
    args.insert(args.end(), engine_args.begin(), engine_args.end());
    for (std::string& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    argc = int(args.size());
  }
};

// The configuration's platform in `engine`, under its network model, with hosts enough for its
// nodes.
Platform load_run_platform(s4u::Engine& engine, const Configuration& config) {
  select_network_model(config.cluster.network);
  Platform platform = load_platform(engine, config.cluster.platform);
  if (config.cluster.placement == Placement::OnePerHost)
    require_render_hosts(platform, size_t(config.cluster.nodes));
  return platform;
}

// The level's choices for this run (sim/fidelity.h). Spans are exchanged with occlusion on
// unless the level may skip them and the opacity bound proves that no pixel becomes opaque;
// the compositing transfers are queued (sim/transport/flow_queues.h) from the level's node
// count on, at the prices of a lone message between two nodes and within one.
void apply_fidelity(Simulation& s, s4u::Host& master) {
  const FidelityChoices choices = fidelity_choices(s.config.fidelity);
  s.bands_need_fronts = choices.bands_only_with_fronts;
  s.exchange_spans = s.config.occlusion.enabled;
  if (s.exchange_spans && choices.skip_unneeded_spans) {
    RenderParams params = s.renderer.options().params;
    params.skip_opaque = true;  // as every frame's (Simulation::frame)
    // With the level of detail, dark pixels are reported too.
    s.exchange_spans = opacity_bound(s.renderer)
                           .may_become_opaque(std::max(params.opaque_transmittance(),
                                                       params.lod_transmittance()));
  }
  const int n = s.config.cluster.nodes;
  if (choices.aggregate_flows_from_nodes == 0 || n < choices.aggregate_flows_from_nodes) return;
  std::map<const s4u::Host*, int> index;
  std::vector<int> host_of_rank;
  const auto host_index = [&](const s4u::Host* h) {
    return index.emplace(h, int(index.size())).first->second;
  };
  for (const s4u::Host* h : s.hosts) host_of_rank.push_back(host_index(h));
  host_of_rank.push_back(host_index(&master));
  const LinkPrices network{s.prices.latency_s, s.prices.bandwidth_Bps};
  constexpr double kProbeBytes = 1 << 22;
  const s4u::Host& h = *s.hosts[0];
  const double loop_latency = lone_transfer_time(h, h, 0);
  const LinkPrices loopback{loop_latency,
                            kProbeBytes / (lone_transfer_time(h, h, kProbeBytes) - loop_latency)};
  s.queues = std::make_unique<FlowQueues>(std::move(host_of_rank), network, loopback);
  s.merge_send_runs = choices.merge_send_runs;
  const std::set<const s4u::Host*> distinct(s.hosts.begin(), s.hosts.end());
  s.look_ahead = choices.look_ahead_alone && !s.config.frames.pipelined &&
                 distinct.size() == s.hosts.size() && !distinct.count(&master);
}

}  // namespace

CompositingPrices compositing_prices(const std::vector<s4u::Host*>& hosts,
                                     const s4u::Host& master, const CostModel& cost) {
  SL_CHECK(!hosts.empty());
  const s4u::Host& a = *hosts[0];
  const s4u::Host& b = hosts.size() > 1 ? *hosts[1] : master;
  CompositingPrices p;
  p.latency_s = lone_transfer_time(a, b, 0);
  // The model's rate for a large message (a TCP window bound, if any, included).
  constexpr double kProbeBytes = 1 << 22;
  p.bandwidth_Bps = kProbeBytes / (lone_transfer_time(a, b, kProbeBytes) - p.latency_s);
  for (size_t k = 0; k < kProtocolWorkKinds; ++k)
    p.seconds_per_unit[k] = SimGridCommunicator::price(cost, ProtocolWork(k)) / a.get_speed();
  return p;
}

CompositingPrices compositing_prices(const Configuration& config, const CostModel& cost) {
  // The child answers 'P' and the prices' bytes, or 'E' and the error's message.
  const ChildProcess child = start_child_process(
      [&](int fd) {
        try {
          EngineArgs a({});
          s4u::Engine engine(&a.argc, a.argv.data());
          const Platform platform = load_run_platform(engine, config);
          const size_t hosts = size_t(std::min(config.cluster.nodes, 2));
          const CompositingPrices p = compositing_prices(
              place_nodes(platform, hosts, config.cluster.placement), *platform.master, cost);
          write_all(fd, "P" + std::string(reinterpret_cast<const char*>(&p), sizeof p));
          return 0;
        } catch (const std::exception& e) {
          write_all(fd, std::string("E") + e.what());
          return 2;
        }
      },
      false, "a process to read the platform");
  std::string text;
  read_available(child.fd, text);  // blocking: until the child exits
  close(child.fd);
  wait_for_child(child.pid);
  if (!text.empty() && text[0] == 'E') throw UserError(text.substr(1));
  if (text.size() != 1 + sizeof(CompositingPrices))
    throw UserError(SourceLocation{config.cluster.platform, 0, "cluster@platform"},
                    "the process reading the platform for the compositing planner died");
  CompositingPrices p;
  std::memcpy(&p, text.data() + 1, sizeof p);
  return p;
}

void probe_engine_args(const std::vector<std::string>& engine_args) {
  EngineArgs a(engine_args);
  s4u::Engine engine(&a.argc, a.argv.data());
}

SimulationOutput simulate(const Configuration& config, const Renderer& renderer,
                          const std::vector<Camera>& cameras, const CostModel& cost,
                          const std::vector<std::string>& engine_args) {
  SL_CHECK(!cameras.empty());
  const CompositingStrategy& compositing =
      compositing_strategy(config.compositing.algorithm, config.compositing.algorithm_where);
  if (&compositing == &radix_k_strategy())
    check_radix_k(config.compositing.radix_k, config.cluster.nodes, config.compositing.k_where);
  EngineArgs a(engine_args);
  s4u::Engine engine(&a.argc, a.argv.data());
  const Platform platform = load_run_platform(engine, config);
  const int n = config.cluster.nodes;

  Simulation s{config, renderer, cameras, cost, compositing,
               Decomposition(renderer.volume().layout(), n, config.cluster.where,
                             config.cluster.split_order),
               place_nodes(platform, size_t(n), config.cluster.placement), platform.master, {},
               0, 0, {}, false, false, nullptr};
  s.prices = compositing_prices(s.hosts, *platform.master, cost);
  apply_fidelity(s, *platform.master);
  s.frames.resize(cameras.size());
  if (s.conducted()) {
    for (int i = 0; i < n; ++i)
      s4u::Actor::create("conductor-" + std::to_string(i), s.hosts[size_t(i)],
                         [&s, i] { conductor_actor(s, i); });
  } else {
    // The nodes' actors made in the order the conductors would make them, at the same moment.
    s4u::Actor::create("starter", platform.master, [&s, n] {
      Frame& frame = s.frame(0);
      for (int i = 0; i < n; ++i) start_frame(s, frame, frame.nodes[size_t(i)]);
    });
  }
  s4u::Actor::create("master", platform.master, [&s] { master_actor(s); });
  engine.run();

  for (auto& f : s.frames) finish_timeline(*f);
  const CriticalPath path = critical_path(s.frames.back()->timeline);
  SimulationOutput out;
  out.row = summarize(s, path);
  for (auto& f : s.frames) {
    std::vector<PhaseInterval>& intervals = f->timeline.intervals;
    out.timeline.insert(out.timeline.end(), intervals.begin(), intervals.end());
    intervals = {};
  }
  out.timeline.insert(out.timeline.end(), path.segments.begin(), path.segments.end());
  out.composited = std::move(s.frames.back()->composited);
  out.frame = std::move(s.frames.back()->frame);
  return out;
}

}  // namespace sortlast::sim
