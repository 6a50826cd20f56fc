// The simulated timeline of the frame protocol against closed forms. Exact network model (CM02,
// TCP gamma 0, no cross traffic) on the paper's 32-node cluster, whose routes are read from the
// platform: node to node and node to master cross two links, L = 50 us in all and B = 125 MB/s
// per direction (split duplex, non-blocking switch); a host-local message uses the node's
// loopback. A lone transfer of S bytes takes L + S / B; k transfers that enter one link at the
// same moment share it fairly (max-min), so the link stays full until the last one ends.
//
// The protocol pieces run over SimGridCommunicator as the simulator runs them, with a cost model
// of zeros (local work takes no time) unless a test says otherwise, so each time below is the
// network's and the protocol's alone. Each formula is derived in the test case's comment.
#include <algorithm>
#include <catch2/catch.hpp>
#include <simgrid/s4u.hpp>
#include <string>
#include <vector>

#include "kernel/cluster/communicator.h"
#include "kernel/cluster/decomposition.h"
#include "kernel/cluster/direct_send.h"
#include "kernel/cluster/direct_send_driver.h"
#include "kernel/cluster/fragment_codec.h"
#include "kernel/cluster/occlusion.h"
#include "sim/simulation.h"
#include "sim/timeline.h"
#include "sim/transport/flow_queues.h"
#include "sim/transport/simgrid_communicator.h"
#include "sim_test_support.h"
#include "tests/cpp/test_support.h"

using namespace sortlast;
using namespace sortlast::sim;
using namespace sortlast::sim::test;
using Catch::Matchers::WithinAbs;
namespace s4u = simgrid::s4u;

namespace {

constexpr double kClosedFormTolerance = 1e-6;  // s

struct Link {
  double latency = 0;    // s, summed over the route
  double bandwidth = 0;  // B/s, the route's bottleneck
};

Link route(s4u::Host* src, s4u::Host* dst) {
  std::vector<s4u::Link*> links;
  double latency = 0;
  src->route_to(dst, links, &latency);
  Link r{latency, links.at(0)->get_bandwidth()};
  for (s4u::Link* l : links) r.bandwidth = std::min(r.bandwidth, l->get_bandwidth());
  return r;
}

struct Cluster {
  std::unique_ptr<s4u::Engine> engine;
  Platform platform;
  CostModel free;  // every coefficient 0

  Cluster() : engine(make_engine(NetworkModel::Exact)) {
    platform = load_platform(*engine, platform_path("paper-cluster-32.xml"));
  }
  s4u::Host* node(int i) const { return platform.render_hosts[size_t(i)]; }
};

// A plan by hand: a W x H screen whose tiles are the given row bands (owner i: rows
// [rows[i], rows[i+1])), nodes in visibility order 0, 1, ..., every bounding rect `bounding`.
DirectSendPlan plan_with(int width, const std::vector<int>& rows,
                         const std::vector<Rect>& bounding) {
  DirectSendPlan plan;
  plan.width = width;
  plan.height = rows.back();
  for (size_t i = 0; i + 1 < rows.size(); ++i)
    plan.tiles.push_back({0, rows[i], width, rows[i + 1]});
  plan.bounding = bounding;
  for (int i = 0; i < plan.node_count(); ++i) {
    plan.order.push_back(i);
    plan.rank.push_back(i);
  }
  plan.opaque_t = 1e-4f;
  return plan;
}

double now() { return s4u::Engine::get_clock(); }

// The actors of nodes 1 .. last of `ranks`: each sends its fragments of `plan`, from a buffer
// over `rect`, at t = 0 and at no local cost, through `queues` if given. `c`, `plan` and
// `queues` must outlive the engine's run.
void send_from_nodes(const Cluster& c, const DirectSendPlan& plan, const Rect& rect, int last,
                     int ranks, FlowQueues* queues = nullptr) {
  for (int i = 1; i <= last; ++i)
    s4u::Actor::create("sender-" + std::to_string(i), c.node(i), [&c, &plan, rect, i, ranks,
                                                                   queues] {
      SimGridCommunicator comm(0, i, ranks, c.free, queues);
      DirectSendCounters counters;
      send_fragments(comm, plan, TileImage(rect), {}, counters);
      comm.wait_sent();
    });
}

void send_from_node1(const Cluster& c, const DirectSendPlan& plan, const Rect& rect) {
  send_from_nodes(c, plan, rect, 1, 3);
}

// Node 0's actor, recorded as the simulator records a tile owner: it posts its fragment
// receives, idles until `look_at` (s), takes every fragment (receive_fragments) priced by
// `cost`, and sets `done` to when its tile is complete. Everything must outlive the run.
void record_owner(const Cluster& c, const DirectSendPlan& plan, const CostModel& cost, int ranks,
                  double look_at, FrameTimeline& timeline, DirectSendCounters& received,
                  double& done) {
  s4u::Actor::create("owner", c.node(0), [&, ranks, look_at] {
    SimGridCommunicator inner(0, 0, ranks, cost);
    RecordingCommunicator comm(inner, timeline, 0, ActorKind::Comm);
    comm.set_phases(Phase::Composite, Phase::WaitFragments);
    TileCompositor tile(plan, 0);
    post_fragment_receives(comm, tile, {});
    if (look_at > 0) s4u::this_actor::sleep_until(look_at);
    receive_fragments(comm, tile, received);
    done = now();
  });
}

std::vector<PhaseInterval> intervals_of(const FrameTimeline& timeline, Phase phase) {
  std::vector<PhaseInterval> out;
  for (const PhaseInterval& iv : timeline.intervals)
    if (iv.phase == phase) out.push_back(iv);
  return out;
}

}  // namespace

// Nodes 1, 2 and 3 send node 0 a fragment of S bytes each at t = 0; node 0 has posted a receive
// for each. All three transfers start at once and share node 0's downlink after the latency:
// each gets B / 3, so all three end at t = L + 3 S / B. (Receives taken one at a time would start
// one transfer per receive: 3 (L + S / B).)
TEST_CASE("timeline: an incast of three fragments onto posted receives ends at L + 3 S / B",
          "[sim][timeline]") {
  Cluster c;
  const Rect full{0, 0, 40, 30};
  const DirectSendPlan plan = plan_with(40, {0, 30, 30, 30, 30}, {{}, full, full, full});
  const double bytes = double(raw_fragment_bytes(full));
  std::vector<double> done;
  s4u::Actor::create("owner", c.node(0), [&] {
    SimGridCommunicator comm(0, 0, 5, c.free);
    TileCompositor tile(plan, 0);
    REQUIRE(tile.expected() == 3);
    post_fragment_receives(comm, tile, {});
    DirectSendCounters counters;
    receive_fragments(comm, tile, counters);
    done.push_back(now());
    CHECK(counters.fragments_received == 3);
  });
  for (int i = 1; i <= 3; ++i)
    s4u::Actor::create("sender-" + std::to_string(i), c.node(i), [&, i] {
      SimGridCommunicator comm(0, i, 5, c.free);
      DirectSendCounters counters;
      send_fragments(comm, plan, TileImage(full), {}, counters);
      CHECK(counters.fragment_bytes_sent == uint64_t(bytes));
      comm.wait_sent();
    });
  c.engine->run();
  const Link r = route(c.node(1), c.node(0));
  REQUIRE(done.size() == 1);
  CHECK_THAT(done[0], WithinAbs(r.latency + 3 * bytes / r.bandwidth, kClosedFormTolerance));
}

namespace {

// Tile owners 0, 1 and 2 each send the master (rank 3) its tile of `plan` at t = 0.
void send_tiles_at_once(const Cluster& c, const DirectSendPlan& plan) {
  for (int i = 0; i < 3; ++i)
    s4u::Actor::create("owner-" + std::to_string(i), c.node(i), [&c, &plan, i] {
      SimGridCommunicator comm(0, i, 4, c.free);
      comm.send(3, kTileTag, encode_rgb_tile(quantize_tile(i, TileImage(plan.tiles[size_t(i)]))));
      comm.wait_sent();
    });
}

}  // namespace

// The master has posted a receive for each of three tiles of s1 < s2 < s3 bytes (tiles of 5, 10
// and 15 rows), all sent at t = 0. They share the master's downlink three ways, then two, then
// one: the first ends at t1 = L + 3 s1 / B, the second at t2 = t1 + 2 (s2 - s1) / B, the last at
// t3 = t2 + (s3 - s2) / B = L + (s1 + s2 + s3) / B, which is when assemble_frame returns.
TEST_CASE(
    "timeline: the gather of three tiles shares the master's link and ends at "
    "L + (s1 + s2 + s3) / B",
    "[sim][timeline]") {
  Cluster c;
  const DirectSendPlan plan = plan_with(40, {0, 5, 15, 30}, {{}, {}, {}});
  std::vector<double> arrivals, sizes;
  for (const Rect& t : plan.tiles) sizes.push_back(double(rgb_tile_bytes(t)));
  double assembled = -1;
  s4u::Actor::create("master", c.platform.master, [&] {
    SimGridCommunicator comm(0, 3, 4, c.free);
    post_tile_receives(comm, plan);
    // The first two as they come, then the rest through the master's own code.
    for (int k = 0; k < 2; ++k) {
      const Message m = comm.receive(kTileTag);
      arrivals.push_back(now());
      CHECK(m.payload.size() == size_t(sizes[size_t(m.source)]));
      CHECK(m.source == k);  // smallest first
    }
    const Message last = comm.receive(kTileTag);
    arrivals.push_back(now());
    CHECK(last.source == 2);
    assembled = now();
  });
  send_tiles_at_once(c, plan);
  c.engine->run();
  const Link r = route(c.node(0), c.platform.master);
  const double t1 = r.latency + 3 * sizes[0] / r.bandwidth;
  const double t2 = t1 + 2 * (sizes[1] - sizes[0]) / r.bandwidth;
  const double t3 = t2 + (sizes[2] - sizes[1]) / r.bandwidth;
  REQUIRE(arrivals.size() == 3);
  CHECK_THAT(arrivals[0], WithinAbs(t1, kClosedFormTolerance));
  CHECK_THAT(arrivals[1], WithinAbs(t2, kClosedFormTolerance));
  CHECK_THAT(arrivals[2], WithinAbs(t3, kClosedFormTolerance));
  CHECK_THAT(assembled,
             WithinAbs(r.latency + (sizes[0] + sizes[1] + sizes[2]) / r.bandwidth, kClosedFormTolerance));
}

// assemble_frame itself over the same three tiles: it returns at t3 = L + (s1 + s2 + s3) / B.
TEST_CASE("timeline: assemble_frame returns when the last of the shared tile transfers ends",
          "[sim][timeline]") {
  Cluster c;
  const DirectSendPlan plan = plan_with(40, {0, 5, 15, 30}, {{}, {}, {}});
  double total = 0;
  for (const Rect& t : plan.tiles) total += double(rgb_tile_bytes(t));
  double assembled = -1;
  s4u::Actor::create("master", c.platform.master, [&] {
    SimGridCommunicator comm(0, 3, 4, c.free);
    post_tile_receives(comm, plan);
    DirectSendCounters counters;
    const Image8 frame = assemble_frame(comm, plan, counters);
    assembled = now();
    CHECK(counters.tiles_received == 3);
    CHECK(frame.width == 40);
  });
  send_tiles_at_once(c, plan);
  c.engine->run();
  const Link r = route(c.node(0), c.platform.master);
  CHECK_THAT(assembled, WithinAbs(r.latency + total / r.bandwidth, kClosedFormTolerance));
}

// A posted receive lets a fragment arrive while its owner computes: node 1 sends S bytes at t = 0
// and the owner, having posted, computes for C > L + S / B seconds, then receives. The message is
// there already, so the receive returns at t = C. (A receive that starts the transfer: C + L +
// S/B.)
TEST_CASE("timeline: a fragment sent to a posted receive arrives while its owner computes",
          "[sim][timeline]") {
  Cluster c;
  const Rect full{0, 0, 40, 30};
  const DirectSendPlan plan = plan_with(40, {0, 30, 30}, {{}, full});
  const Link r = route(c.node(1), c.node(0));
  const double bytes = double(raw_fragment_bytes(full));
  const double compute_s = 2 * (r.latency + bytes / r.bandwidth);
  double received = -1;
  s4u::Actor::create("owner", c.node(0), [&] {
    SimGridCommunicator comm(0, 0, 3, c.free);
    TileCompositor tile(plan, 0);
    post_fragment_receives(comm, tile, {});
    s4u::this_actor::execute(compute_s * c.node(0)->get_speed());
    DirectSendCounters counters;
    receive_fragments(comm, tile, counters);
    received = now();
  });
  send_from_node1(c, plan, full);
  c.engine->run();
  CHECK_THAT(received, WithinAbs(compute_s, kClosedFormTolerance));
}

// Node 1 sends node 0 one fragment of S bytes and P pixels at t = 0; node 0's tile owner,
// recorded as the simulator records it, decodes it (e ns per byte) and composites it (c ns per
// pixel composited) back to back: one execution of e S + c P ns at the node's speed v, so it
// takes the fragment at L + S / B and ends at L + S / B + (e S + c P) / v, one Composite
// interval. (One execution per kind ends at the same moment, up to rounding, but leaves two
// intervals.)
TEST_CASE("timeline: a fragment's decoding and compositing are one stretch of work",
          "[sim][timeline]") {
  Cluster c;
  const Rect full{0, 0, 40, 30};
  const DirectSendPlan plan = plan_with(40, {0, 30, 30}, {{}, full});
  const Link r = route(c.node(1), c.node(0));
  const double bytes = double(raw_fragment_bytes(full));
  CostModel priced;
  priced.per_encoded_byte = 3.0;
  priced.per_composited_pixel = 7.0;
  FrameTimeline timeline;
  DirectSendCounters received;
  double done = -1;
  record_owner(c, plan, priced, 3, 0, timeline, received, done);
  send_from_node1(c, plan, full);
  c.engine->run();
  const double arrival = r.latency + bytes / r.bandwidth;
  const double work_ns = 3.0 * bytes + 7.0 * double(received.pixels_composited);
  CHECK(received.pixels_composited == uint64_t(full.area()));
  CHECK_THAT(done, WithinAbs(arrival + work_ns / c.node(0)->get_speed(), kClosedFormTolerance));
  const std::vector<PhaseInterval> composite = intervals_of(timeline, Phase::Composite);
  REQUIRE(composite.size() == 1);
  CHECK_THAT(composite[0].start, WithinAbs(arrival, kClosedFormTolerance));
  CHECK_THAT(composite[0].end, WithinAbs(done, kClosedFormTolerance));
}

// Three fragments have arrived (at L + k S / B) when their owner first looks, at 1 s: it takes
// them back to back, so their decoding and compositing are one stretch of their summed price,
// from 1 s on, and the tile is complete where three stretches one after the other would end.
TEST_CASE("timeline: fragments that have arrived are composited as one stretch of work",
          "[sim][timeline]") {
  Cluster c;
  const Rect full{0, 0, 40, 30};
  const DirectSendPlan plan = plan_with(40, {0, 30, 30, 30, 30}, {{}, full, full, full});
  const double bytes = double(raw_fragment_bytes(full));
  CostModel priced;
  priced.per_encoded_byte = 3.0;
  priced.per_composited_pixel = 7.0;
  FrameTimeline timeline;
  DirectSendCounters received;
  double done = -1;
  record_owner(c, plan, priced, 5, 1.0, timeline, received, done);
  send_from_nodes(c, plan, full, 3, 5);
  c.engine->run();
  REQUIRE(received.fragments_received == 3);
  const double work_ns = 3.0 * 3 * bytes + 7.0 * double(received.pixels_composited);
  CHECK(received.pixels_composited == 3 * uint64_t(full.area()));
  CHECK_THAT(done, WithinAbs(1.0 + work_ns / c.node(0)->get_speed(), kClosedFormTolerance));
  const std::vector<PhaseInterval> composite = intervals_of(timeline, Phase::Composite);
  REQUIRE(composite.size() == 1);
  CHECK_THAT(composite[0].start, WithinAbs(1.0, kClosedFormTolerance));
  CHECK_THAT(composite[0].end, WithinAbs(done, kClosedFormTolerance));
}

// Nodes 1, 2 and 3 send node 0 a fragment of S bytes each at t = 0 through the flow queues
// (L = 1 ms, B = 1 MB/s): node 0's downlink serves them in booking order, so they arrive at
// a_k = k S / B + L. Node 0 composites each in w = S / (2 B): it waits until a_1, composites
// until a_1 + w, waits until a_2, and so on, done at a_3 + w. Looking ahead (balanced's tile
// owner alone on its host) gives the same waits and work without executions: all three
// fragments are booked from the start, so the owner's clock runs ahead of SimGrid's through
// every wait and stretch of work, and the actor sleeps once, when it stops receiving alone.
void owner_on_queues(bool look_ahead) {
  Cluster c;
  const Rect full{0, 0, 40, 30};
  const DirectSendPlan plan = plan_with(40, {0, 30, 30, 30, 30}, {{}, full, full, full});
  const double bytes = double(raw_fragment_bytes(full)), latency = 0.001, bandwidth = 1e6;
  FlowQueues queues({0, 1, 2, 3, 4}, LinkPrices{latency, bandwidth}, LinkPrices{latency, 1e9});
  CostModel priced;
  const double w = bytes / (2 * bandwidth);
  priced.per_composited_pixel = w * c.node(0)->get_speed() / double(full.area());
  int executions = 0, owner_sleeps = 0;
  s4u::Exec::on_start_cb([&](const s4u::Exec&) { ++executions; });
  s4u::Actor::on_sleep_cb([&](const s4u::Actor& a) { owner_sleeps += a.get_name() == "owner"; });
  FrameTimeline timeline;
  double done = -1;
  s4u::Actor::create("owner", c.node(0), [&] {
    SimGridCommunicator inner(0, 0, 5, priced, &queues);
    inner.allow_look_ahead(look_ahead);
    RecordingCommunicator comm(inner, timeline, 0, ActorKind::Comm);
    comm.set_phases(Phase::Composite, Phase::WaitFragments);
    TileCompositor tile(plan, 0);
    post_fragment_receives(comm, tile, {});
    inner.receiving_alone(true);
    DirectSendCounters counters;
    receive_tile_fragments(comm, tile, nullptr, counters);
    inner.receiving_alone(false);
    done = now();
    CHECK(counters.fragments_received == 3);
  });
  send_from_nodes(c, plan, full, 3, 5, &queues);
  c.engine->run();
  CHECK(executions == (look_ahead ? 0 : 3));
  // Before the owner took a known earliest fragment without SimGrid catching up, it slept after
  // every stretch of work: three times.
  CHECK(owner_sleeps == (look_ahead ? 1 : 0));
  const auto arrival = [&](int k) { return k * bytes / bandwidth + latency; };
  CHECK_THAT(done, WithinAbs(arrival(3) + w, kClosedFormTolerance));
  REQUIRE(timeline.intervals.size() == 6);
  for (int k = 1; k <= 3; ++k) {
    const PhaseInterval& wait = timeline.intervals[size_t(2 * k - 2)];
    const PhaseInterval& work = timeline.intervals[size_t(2 * k - 1)];
    CHECK(wait.phase == Phase::WaitFragments);
    CHECK(wait.peer == k);
    CHECK_THAT(wait.start, WithinAbs(k == 1 ? 0.0 : arrival(k - 1) + w, kClosedFormTolerance));
    CHECK_THAT(wait.end, WithinAbs(arrival(k), kClosedFormTolerance));
    CHECK(work.phase == Phase::Composite);
    CHECK_THAT(work.start, WithinAbs(arrival(k), kClosedFormTolerance));
    CHECK_THAT(work.end, WithinAbs(arrival(k) + w, kClosedFormTolerance));
  }
}

TEST_CASE("timeline: a tile owner on the flow queues waits for each fragment and composites it",
          "[sim][timeline]") {
  owner_on_queues(false);
}

TEST_CASE("timeline: a tile owner looking ahead has the same waits and work, without executions",
          "[sim][timeline]") {
  owner_on_queues(true);
}

// Spans from node 0 to node 1 behind it: node 0's shared buffer has six opaque runs, which
// scan_and_send encodes into one message of b bytes (its counters say b), sent at t = 0 to node
// 1, which waits for it: it arrives at L + b / B. The end of spans, a control message of
// kControlBytes sent at t = 1 ms when the link is idle again, arrives at 1 ms + L + 8 / B.
TEST_CASE("timeline: a span message takes L + b / B and the end of spans L + 8 / B",
          "[sim][timeline]") {
  Cluster c;
  const Rect full{0, 0, 40, 30};
  const DirectSendPlan plan = plan_with(40, {0, 15, 30}, {full, full});
  uint64_t span_bytes = 0;
  std::vector<double> arrivals;
  s4u::Actor::create("front", c.node(0), [&] {
    SimGridCommunicator comm(0, 0, 3, c.free);
    SpanExchange spans(plan, 0);
    TileImage shared(full);
    for (int y = 3; y < 9; ++y)  // six opaque runs of 10 pixels
      for (int x = 5; x < 15; ++x) shared.at(x, y).t = 0.0f;
    RowMask rows(full.y0, full.y1);
    rows.mark(3, 9);
    spans.scan_and_send(comm, shared, rows);
    span_bytes = spans.counters().bytes_sent;
    s4u::this_actor::sleep_until(1e-3);
    spans.finish(comm);
  });
  s4u::Actor::create("behind", c.node(1), [&] {
    SimGridCommunicator comm(0, 1, 3, c.free);
    SpanExchange spans(plan, 1);
    TileImage shared(full);
    while (!spans.fronts_done()) {
      const Message m = comm.receive(kSpanTag);
      arrivals.push_back(now());
      spans.take(comm, m, &shared);
    }
    CHECK(spans.counters().span_pixels_applied == 60);
  });
  c.engine->run();
  const Link r = route(c.node(0), c.node(1));
  REQUIRE(span_bytes > 0);
  REQUIRE(arrivals.size() == 2);
  CHECK_THAT(arrivals[0], WithinAbs(r.latency + double(span_bytes) / r.bandwidth, kClosedFormTolerance));
  CHECK_THAT(arrivals[1],
             WithinAbs(1e-3 + r.latency + double(kControlBytes) / r.bandwidth, kClosedFormTolerance));
}

namespace {

// Two render nodes and the master on one switch, every port 1 Gb/s and 25 us per direction
// (split duplex), loopbacks 3.2 GB/s and 1 us, 1 Gflop/s hosts of one core: the numbers the
// closed form below uses, written here so that nothing else can change them.
const char* const kTwoNodePlatform = R"(<?xml version='1.0'?>
<!DOCTYPE platform SYSTEM "https://simgrid.org/simgrid.dtd">
<platform version="4.1">
  <zone id="two" routing="Full">
    <cluster id="render" prefix="node-" suffix="" radical="0-1" router_id="switch" speed="1Gf"
             core="1" bw="125MBps" lat="25us" sharing_policy="SPLITDUPLEX"
             loopback_bw="3.2GBps" loopback_lat="1us">
      <prop id="role" value="render"/>
    </cluster>
    <zone id="master-zone" routing="Full">
      <host id="master" speed="1Gf" core="1"><prop id="role" value="master"/></host>
      <link id="master-loopback" bandwidth="3.2GBps" latency="1us" sharing_policy="FATPIPE"/>
      <route src="master" dst="master"><link_ctn id="master-loopback"/></route>
    </zone>
    <link id="master-link" bandwidth="125MBps" latency="25us" sharing_policy="SPLITDUPLEX"/>
    <zoneRoute src="render" dst="master-zone" gw_src="switch" gw_dst="master" symmetrical="NO">
      <link_ctn id="master-link" direction="DOWN"/>
    </zoneRoute>
    <zoneRoute src="master-zone" dst="render" gw_src="master" gw_dst="switch" symmetrical="NO">
      <link_ctn id="master-link" direction="UP"/>
    </zoneRoute>
  </zone>
</platform>
)";

constexpr double kSpeed = 1e9;            // reference operations per second
constexpr double kNetLatency = 50e-6;     // node to node, node to master (two links)
constexpr double kNetBandwidth = 125e6;   // B/s
constexpr double kLoopLatency = 1e-6;     // a node to itself
constexpr double kLoopBandwidth = 3.2e9;  // B/s

// When the last of two transfers onto one link ends: transfer k starts at start[k] and moves
// size[k] bytes after the latency; while both move they share the link equally, so from the
// moment the second one moves the link is full until both are done.
double two_transfers_end(double start_a, double size_a, double start_b, double size_b) {
  double a = start_a + kNetLatency, b = start_b + kNetLatency;
  if (a > b) {
    std::swap(a, b);
    std::swap(size_a, size_b);
  }
  const double a_alone_end = a + size_a / kNetBandwidth;
  if (a_alone_end <= b) return std::max(a_alone_end, b + size_b / kNetBandwidth);
  const double a_left = size_a - (b - a) * kNetBandwidth;
  return b + (a_left + size_b) / kNetBandwidth;
}

}  // namespace

// A whole simulated frame of two nodes, one core each, where rendering costs P operations per
// brick and nothing else costs time (zero coefficients otherwise). With the simulator's own
// decomposition, brick order and direct-send plan:
//   node i renders n_i bricks:            R_i = n_i P / speed
//   fragment i -> j (rect F_ij, f_ij B):  A_ij = R_i + L + f_ij / B     (i != j; each alone on
//                                          node i's uplink and node j's downlink)
//                                         A_ii = R_i + L_loop + f_ii / B_loop
//   owner j sends its tile once it has every fragment and its own have arrived:
//                                         E_j = max(max_i A_ij, max_k A_jk)
//   tile j (t_j bytes) reaches the master: the two tiles share the master's downlink,
//                                         frame end = two_transfers_end(E_0, t_0, E_1, t_1).
TEST_CASE("timeline: a 2-node frame with known render costs ends where the closed form says",
          "[sim][timeline][frame]") {
  TempFile platform("two-nodes.xml", kTwoNodePlatform);
  auto vol = sortlast::test::smooth_volume({41, 29, 25}, {1, 1, 1});
  const TransferFunction tf({{0.2, 0.9f, 0.6f, 0.3f, 0.0f}, {0.6, 1.0f, 0.9f, 0.8f, 0.4f}}, 1.0);
  const Renderer renderer(*vol, tf, sortlast::test::reference_options(1.0, 8));
  Configuration config;
  config.scene.camera.azimuth_deg = 30;
  config.scene.camera.elevation_deg = 15;
  config.scene.width = 64;
  config.scene.height = 48;
  config.cluster.platform = platform.path().string();
  config.cluster.nodes = 2;
  config.cluster.cores_per_node = 1;
  config.cluster.network = NetworkModel::Exact;
  CostModel cost;
  cost.per_brick = 2e5;  // 0.2 ms a brick at 1 Gflop/s
  const std::vector<Camera> path = camera_path(config, vol->info());
  const Camera& camera = path.front();

  const Decomposition decomposition(renderer.volume().layout(), 2);
  const auto by_node = decomposition.bricks_by_node(renderer.visible_order(camera));
  const DirectSendPlan plan =
      make_direct_send_plan(decomposition, camera, renderer.volume().info().spacing,
                            renderer.context(camera).params.opaque_transmittance());
  double render_end[2], sent[2] = {0, 0}, received[2] = {0, 0};
  for (int i = 0; i < 2; ++i)
    render_end[i] = double(by_node[size_t(i)].size()) * cost.per_brick / kSpeed;
  INFO("bricks per node " << by_node[0].size() << ", " << by_node[1].size());
  REQUIRE(by_node[0].size() != by_node[1].size());  // so the nodes' timelines differ
  for (int i = 0; i < 2; ++i)
    for (const FragmentTarget& t : fragment_targets(plan.bounding[size_t(i)], plan.tiles)) {
      const double bytes = double(raw_fragment_bytes(t.rect));
      const double arrival = t.owner == i ? render_end[i] + kLoopLatency + bytes / kLoopBandwidth
                                          : render_end[i] + kNetLatency + bytes / kNetBandwidth;
      sent[i] = std::max(sent[i], arrival);
      received[t.owner] = std::max(received[t.owner], arrival);
    }
  const double tile_ready[2] = {std::max(received[0], sent[0]), std::max(received[1], sent[1])};
  const double expected = two_transfers_end(tile_ready[0], double(rgb_tile_bytes(plan.tiles[0])),
                                            tile_ready[1], double(rgb_tile_bytes(plan.tiles[1])));

  const SimulationOutput out = simulate(config, renderer, path, cost);
  CHECK_THAT(out.row.render_s, WithinAbs(std::max(render_end[0], render_end[1]), kClosedFormTolerance));
  CHECK_THAT(out.row.frame_time_s, WithinAbs(expected, kClosedFormTolerance));
}

namespace {

// The messages node 1 got, in the order it got them: their sizes and when it had each.
struct SpanArrivals {
  std::vector<size_t> sizes;
  std::vector<double> times;
};

// Node 0 sends node 1 a span message of `bytes` bytes, then at once an end of spans; node 1,
// with two standing receives for spans, either waits for both (`wait`: receive) or looks once,
// 1 ms later when both are through (try_receive).
SpanArrivals spans_then_end(const Cluster& c, double bytes, bool wait) {
  s4u::Actor::create("front", c.node(0), [&c, bytes] {
    SimGridCommunicator comm(0, 0, 2, c.free);
    comm.send(1, kSpanTag, std::vector<std::byte>(size_t(bytes)));
    comm.send(1, kSpanTag, {});
  });
  SpanArrivals got;
  s4u::Actor::create("behind", c.node(1), [&] {
    SimGridCommunicator comm(0, 1, 2, c.free);
    comm.keep_standing_receives(kSpanTag, 2);
    const auto take = [&](const Message& m) {
      got.sizes.push_back(m.payload.size());
      got.times.push_back(now());
    };
    if (wait) {
      for (int k = 0; k < 2; ++k) take(comm.receive(kSpanTag));
    } else {
      s4u::this_actor::sleep_for(1e-3);
      while (std::optional<Message> m = comm.try_receive(kSpanTag)) take(*m);
    }
    comm.stop_standing_receives(kSpanTag);
  });
  c.engine->run();
  return got;
}

}  // namespace

// Eager messages keep their send order per source: node 0 sends node 1 a span message of b
// bytes, then at once an end of spans (8 bytes). Both transfers start together and share the
// link, so the small one is through first, at L + 16 / B, and the large one at
// L + (b + 8) / B; the receiver must still get the large one first, then the small one, both
// when the large one is through.
TEST_CASE("timeline: eager span messages are handed out in send order, not arrival order",
          "[sim][timeline][spans]") {
  Cluster c;
  const double bytes = 60000;  // 5 000 spans of 12 bytes
  const SpanArrivals got = spans_then_end(c, bytes, false);
  const Link r = route(c.node(0), c.node(1));
  REQUIRE(r.latency + (bytes + double(kControlBytes)) / r.bandwidth < 1e-3);  // through by 1 ms
  CHECK(got.sizes == std::vector<size_t>{size_t(bytes), 0});
  CHECK(got.times.size() == 2);
}

// The same, with the receiver waiting: receive() returns the large message when it is through,
// at L + (b + 8) / B, although the end of spans behind it arrived before.
TEST_CASE("timeline: a waiting receiver gets eager messages in send order when each is through",
          "[sim][timeline][spans]") {
  Cluster c;
  const double bytes = 60000;
  const SpanArrivals got = spans_then_end(c, bytes, true);
  const Link r = route(c.node(0), c.node(1));
  CHECK(got.sizes == std::vector<size_t>{size_t(bytes), 0});
  REQUIRE(got.times.size() == 2);
  const double large_through = r.latency + (bytes + double(kControlBytes)) / r.bandwidth;
  CHECK_THAT(got.times[0], WithinAbs(large_through, kClosedFormTolerance));
  CHECK_THAT(got.times[1], WithinAbs(large_through, kClosedFormTolerance));
}
