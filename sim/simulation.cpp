#include "sim/simulation.h"

#include <simgrid/s4u.hpp>

#include <algorithm>
#include <memory>
#include <string>
#include <vector>

#include "kernel/compositing.h"
#include "kernel/decomposition.h"
#include "kernel/direct_send.h"
#include "kernel/error.h"
#include "kernel/fragment_codec.h"
#include "kernel/node_renderer.h"
#include "kernel/occlusion.h"
#include "kernel/visibility.h"
#include "sim/platform.h"

namespace sortlast::sim {

namespace s4u = simgrid::s4u;

namespace {

// Messages carry their payload as an owned heap object; the simulated size is the real size of
// its encoding.
struct Bytes {
  std::vector<std::byte> data;
  bool end_of_spans = false;  // a node in front will send no more spans
};
// The end-of-spans marker's charged size (a message header).
constexpr uint64_t kEndOfSpansBytes = 8;
enum class Notice { Scan, RenderDone };

// Everything the actors of one node share (SimGrid actors do not preempt each other between
// simulation calls, so plain state is safe).
struct NodeState {
  int id = 0;
  s4u::Host* host = nullptr;
  std::vector<int64_t> bricks;  // front to back
  std::vector<Rect> footprints;
  size_t next = 0;
  std::unique_ptr<BlendScheduler> scheduler;
  std::vector<TileImage> finished;
  size_t blended = 0;
  TileImage shared;  // the node's bounding rectangle only: memory follows the node's footprint
  WorkCounters work;
  int64_t opaque_since_scan = 0;
  std::unique_ptr<OcclusionTracker> tracker;
  int render_actors_running = 0;
  bool rendering = true;
  double render_end = 0;
  double occlusion_busy = 0;  // seconds spent scanning, sending and applying spans
  uint64_t bytes_sent = 0, bytes_received = 0;
  uint64_t span_pixels_sent = 0, span_bytes_sent = 0;
};

struct Frame {
  const Configuration& config;
  const Renderer& renderer;
  const Camera& camera;
  const CostModel& cost;
  FrameContext ctx;
  DirectSendPlan plan;
  std::vector<NodeState> nodes;
  s4u::Host* master = nullptr;
  float opaque_t = -1;
  double last_tile = 0, frame_end = 0;
  FloatImage composited;
  Image8 frame;
  uint64_t master_bytes_received = 0;
};

s4u::Mailbox* mailbox(const std::string& kind, int node) {
  return s4u::Mailbox::by_name(kind + "-" + std::to_string(node));
}

// Simulated seconds for `ops` reference operations on the calling actor's host.
void charge(double ops) {
  if (ops > 0) s4u::this_actor::execute(ops);
}

// Blends a finished brick under the shared buffer; returns pixels that became opaque.
int64_t blend(TileImage& shared, const TileImage& src, float opaque_t) {
  const Rect r = shared.rect().intersect(src.rect());
  int64_t opaque = 0;
  for (int y = r.y0; y < r.y1; ++y) {
    RgbT* d = &shared.at(r.x0, y);
    const RgbT* s = &src.at(r.x0, y);
    for (int x = 0; x < r.width(); ++x) {
      const bool was_opaque = d[x].t == 0.0f;
      composite_pixel_under(d[x], s[x], opaque_t);
      opaque += !was_opaque && d[x].t == 0.0f;
    }
  }
  return opaque;
}

void render_actor(Frame& f, NodeState& node) {
  while (node.next < node.bricks.size()) {
    const size_t position = node.next++;
    node.scheduler->take(position);
    WorkCounters brick_work;
    TileImage image = render_brick(f.ctx, f.renderer.volume().brick(node.bricks[position]),
                                   &node.shared, brick_work);
    charge(f.cost.render_ops(brick_work));
    node.work += brick_work;
    node.finished[position] = std::move(image);
    for (size_t ready : node.scheduler->complete(position)) {
      const TileImage& tile = node.finished[ready];
      const int64_t opaque = blend(node.shared, tile, f.opaque_t);
      WorkCounters blend_work;
      blend_work.pixels_blended = uint64_t(tile.rect().area());
      charge(f.cost.render_ops(blend_work));
      node.work += blend_work;
      node.finished[ready] = TileImage();
      ++node.blended;
      if (f.config.occlusion.enabled && opaque > 0) {
        node.opaque_since_scan += opaque;
        if (node.opaque_since_scan >= f.config.occlusion.threshold) {
          node.opaque_since_scan = 0;
          mailbox("notice", node.id)->put_init(new Notice(Notice::Scan), 0)->detach(
              [](void* p) { delete static_cast<Notice*>(p); });
        }
      }
    }
  }
  // When the last render actor runs out of bricks, every brick has been rendered and, its
  // dependencies being complete, blended.
  if (--node.render_actors_running == 0) {
    SL_CHECK_EQ(node.blended, node.bricks.size());
    node.rendering = false;
    node.render_end = s4u::Engine::get_clock();
    mailbox("notice", node.id)->put_init(new Notice(Notice::RenderDone), 0)->detach(
        [](void* p) { delete static_cast<Notice*>(p); });
  }
}

// Scans for new opaque runs and sends them to every node behind whose rectangle they meet.
void send_spans(Frame& f, NodeState& node) {
  const double t0 = s4u::Engine::get_clock();
  const std::vector<Span> spans = node.tracker->scan(node.shared);
  charge(f.cost.per_scanned_pixel * double(node.tracker->rect().area()));
  if (!spans.empty()) {
    for (size_t r = size_t(f.plan.rank[size_t(node.id)]) + 1; r < f.plan.order.size(); ++r) {
      const int behind = f.plan.order[r];
      std::vector<Span> part = spans_for(spans, f.plan.bounding[size_t(behind)]);
      if (part.empty()) continue;
      auto* msg = new Bytes{encode_spans(part)};
      const uint64_t size = msg->data.size();
      charge(f.cost.per_encoded_byte * double(size));
      node.bytes_sent += size;
      node.span_bytes_sent += size;
      node.span_pixels_sent += uint64_t(span_pixels(part));
      mailbox("spans", behind)->put_init(msg, size)->detach(
          [](void* p) { delete static_cast<Bytes*>(p); });
    }
  }
  node.occlusion_busy += s4u::Engine::get_clock() - t0;
}

// Tells every node behind that this node sends no more spans.
void end_spans(Frame& f, NodeState& node) {
  for (size_t r = size_t(f.plan.rank[size_t(node.id)]) + 1; r < f.plan.order.size(); ++r) {
    node.bytes_sent += kEndOfSpansBytes;
    node.span_bytes_sent += kEndOfSpansBytes;
    mailbox("spans", f.plan.order[r])->put_init(new Bytes{{}, true}, kEndOfSpansBytes)->detach(
        [](void* p) { delete static_cast<Bytes*>(p); });
  }
}

// Receives the spans of the nodes in front until each has said it is done. Spans that arrive
// while the node still renders make its pixels opaque; later ones can no longer save work.
void span_receiver(Frame& f, NodeState& node) {
  int fronts = f.plan.rank[size_t(node.id)];
  while (fronts > 0) {
    Bytes* msg = mailbox("spans", node.id)->get<Bytes>();
    node.bytes_received += msg->end_of_spans ? kEndOfSpansBytes : msg->data.size();
    if (msg->end_of_spans) {
      --fronts;
    } else if (node.rendering) {
      const double t0 = s4u::Engine::get_clock();
      const std::vector<Span> spans = decode_spans(msg->data);
      const int64_t pixels = apply_spans(node.shared, spans);
      node.tracker->mark_known(spans);
      charge(f.cost.per_span_pixel_applied * double(pixels));
      node.occlusion_busy += s4u::Engine::get_clock() - t0;
    }
    delete msg;
  }
}

// While the node renders: scan for opaque runs when the render actors say so.
void occlusion_phase(Frame& f, NodeState& node) {
  for (;;) {
    Notice* notice = mailbox("notice", node.id)->get<Notice>();
    const Notice n = *notice;
    delete notice;
    if (n == Notice::RenderDone) break;
    send_spans(f, node);
  }
  if (f.config.occlusion.enabled) end_spans(f, node);
}

void direct_send(Frame& f, NodeState& node) {
  const bool lzo = f.config.compositing.lzo;
  std::vector<s4u::CommPtr> sends;
  for (OutgoingFragment& out : fragments_for_node(f.plan, node.id, node.shared)) {
    const double raw = double(raw_fragment_bytes(out.fragment.image.rect()));
    auto* msg = new Bytes{encode_fragment(out.fragment, lzo ? FragmentEncoding::Lzo
                                                            : FragmentEncoding::Raw)};
    charge(lzo ? f.cost.per_lzo_compressed_byte * raw : f.cost.per_encoded_byte * raw);
    const uint64_t size = msg->data.size();
    node.bytes_sent += size;
    sends.push_back(mailbox("fragment", out.owner)->put_async(msg, size));
  }
  // As tile owner: composite the fragments of this node's tile in visibility order.
  TileCompositor compositor(f.plan, node.id);
  while (!compositor.complete()) {
    Bytes* msg = mailbox("fragment", node.id)->get<Bytes>();
    node.bytes_received += msg->data.size();
    const bool was_lzo = encoded_encoding(msg->data) == FragmentEncoding::Lzo;
    Fragment fragment = decode_fragment(msg->data);
    const double raw = double(raw_fragment_bytes(fragment.image.rect()));
    charge(was_lzo ? f.cost.per_lzo_decompressed_byte * raw : f.cost.per_encoded_byte * raw);
    delete msg;
    charge(f.cost.per_composited_pixel * double(compositor.add(std::move(fragment))));
  }
  s4u::Comm::wait_all(sends);
  if (compositor.tile().empty()) return;
  f.last_tile = std::max(f.last_tile, s4u::Engine::get_clock());
  composite_under(f.composited.as_tile(), compositor.image(), -1.0f);
  const RgbTile tile = compositor.quantized();
  charge(f.cost.per_quantized_pixel * double(tile.rect.area()));
  auto* msg = new Bytes{encode_rgb_tile(tile)};
  const uint64_t size = msg->data.size();
  node.bytes_sent += size;
  s4u::Mailbox::by_name("master")->put(msg, size);
}

void comm_actor(Frame& f, NodeState& node) {
  occlusion_phase(f, node);
  direct_send(f, node);
}

void master_actor(Frame& f) {
  FrameAssembler assembler(f.plan);
  while (!assembler.complete()) {
    Bytes* msg = s4u::Mailbox::by_name("master")->get<Bytes>();
    f.master_bytes_received += msg->data.size();
    assembler.add(decode_rgb_tile(msg->data));
    charge(f.cost.per_encoded_byte * double(msg->data.size()));
    delete msg;
  }
  f.frame_end = s4u::Engine::get_clock();
  f.frame = assembler.image();
}

}  // namespace

SimulationOutput simulate(const Configuration& config, const Renderer& renderer,
                          const Camera& camera, const CostModel& cost,
                          const std::vector<std::string>& engine_args) {
  // Configuration changes are the experiment's own settings: no need to log them.
  std::vector<std::string> args{"sortlast", "--log=xbt_cfg.threshold:warning"};
  args.insert(args.end(), engine_args.begin(), engine_args.end());
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  int argc = int(args.size());
  s4u::Engine engine(&argc, argv.data());
  select_network_model(config.cluster.network);
  const Platform platform = load_platform(engine, config.cluster.platform);
  const int n = config.cluster.nodes;
  if (config.cluster.placement == Placement::OnePerHost)
    require_render_hosts(platform, size_t(n));
  const std::vector<s4u::Host*> hosts = place_nodes(platform, size_t(n), config.cluster.placement);

  const BrickedVolume& volume = renderer.volume();
  const Decomposition decomposition(volume.layout(), n, config.cluster.where);
  Frame f{config, renderer, camera, cost, renderer.context(camera), {}, {}, platform.master, -1,
          0, 0, FloatImage(camera.width(), camera.height()), {}, 0};
  // Occlusion across nodes needs snapping at the threshold in every buffer; the kernel's own
  // skip/termination settings decide it for one node.
  if (config.occlusion.enabled) f.ctx.params.skip_opaque = true;
  f.opaque_t = f.ctx.params.opaque_transmittance();
  f.plan = make_direct_send_plan(decomposition, camera, volume.info().spacing, f.opaque_t);
  const std::vector<std::vector<int64_t>> by_node =
      decomposition.bricks_by_node(renderer.visible_order(camera));
  f.nodes.resize(size_t(n));
  for (int i = 0; i < n; ++i) {
    NodeState& node = f.nodes[size_t(i)];
    node.id = i;
    node.host = hosts[size_t(i)];
    node.bricks = by_node[size_t(i)];
    for (int64_t id : node.bricks) node.footprints.push_back(brick_footprint(f.ctx, volume.brick(id)));
    node.scheduler = std::make_unique<BlendScheduler>(node.footprints);
    node.finished.resize(node.bricks.size());
    node.shared = TileImage(f.plan.bounding[size_t(i)]);
    for (const Rect& r : node.footprints)
      SL_CHECK(node.shared.rect().intersect(r) == r);
    node.tracker = std::make_unique<OcclusionTracker>(f.plan.bounding[size_t(i)]);
    node.render_actors_running = config.cluster.cores_per_node;
  }
  for (int i = 0; i < n; ++i) {
    NodeState& node = f.nodes[size_t(i)];
    const std::string tag = std::to_string(i);
    for (int c = 0; c < config.cluster.cores_per_node; ++c)
      s4u::Actor::create("render-" + tag + "-" + std::to_string(c), node.host,
                         [&f, &node] { render_actor(f, node); });
    s4u::Actor::create("comm-" + tag, node.host, [&f, &node] { comm_actor(f, node); });
    if (config.occlusion.enabled)
      s4u::Actor::create("spans-" + tag, node.host, [&f, &node] { span_receiver(f, node); });
  }
  s4u::Actor::create("master", platform.master, [&f] { master_actor(f); });
  engine.run();

  SimulationOutput out;
  ResultRow& row = out.row;
  row.nodes = n;
  row.cores_per_node = config.cluster.cores_per_node;
  row.processors = n * config.cluster.cores_per_node;
  row.compression = config.compositing.lzo ? "lzo" : "none";
  row.occlusion = config.occlusion.enabled ? "on" : "off";
  row.transfer_function = config.transfer_function_name;
  row.step_mm = f.ctx.params.step_mm;
  row.width = camera.width();
  row.height = camera.height();
  row.labels = config.labels;
  row.frame_time_s = f.frame_end;
  double render_end = 0, occlusion = 0;
  for (const NodeState& node : f.nodes) {
    render_end = std::max(render_end, node.render_end);
    occlusion = std::max(occlusion, node.occlusion_busy);
    row.bytes_sent += node.bytes_sent;
    row.bytes_received += node.bytes_received;
    row.occlusion_span_pixels += node.span_pixels_sent;
    row.occlusion_span_bytes += node.span_bytes_sent;
    row.work += node.work;
  }
  row.bytes_received += f.master_bytes_received;
  row.render_s = render_end;
  row.occlusion_exchange_s = occlusion;
  row.compositing_s = std::max(0.0, f.last_tile - render_end);
  row.gather_s = std::max(0.0, f.frame_end - std::max(f.last_tile, render_end));
  row.latency_s = f.frame_end;
  row.throughput_fps = f.frame_end > 0 ? 1.0 / f.frame_end : 0;
  out.composited = std::move(f.composited);
  out.frame = std::move(f.frame);
  return out;
}

}  // namespace sortlast::sim
