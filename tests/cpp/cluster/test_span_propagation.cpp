// How spans reach the nodes behind (occlusion@propagation): the targets of each propagation,
// the messages a scripted exchange sends in closed form, its end, and whole node frames on
// threaded loopback ranks giving direct propagation's frame for 1 to 64 nodes, with bricks
// taken in visibility order or occluder-first (occlusion@schedule).
#include <catch2/catch.hpp>

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <deque>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "kernel/cluster/node_frame.h"
#include "kernel/cluster/span_exchange.h"
#include "tests/cpp/cluster/cluster_support.h"

using namespace sortlast;
using namespace sortlast::test;

namespace {

constexpr SpanPropagation kRelaying[] = {SpanPropagation::Relay, SpanPropagation::Tree};

// Hops from `from` to every rank behind it along propagation_targets (-1: unreachable).
std::vector<int> hops_from(SpanPropagation p, int from, int nodes) {
  std::vector<int> hops(size_t(nodes), -1);
  hops[size_t(from)] = 0;
  std::deque<int> queue{from};
  while (!queue.empty()) {
    const int r = queue.front();
    queue.pop_front();
    for (int t : propagation_targets(p, r, nodes)) {
      REQUIRE(t > r);  // only ever to a node behind
      if (hops[size_t(t)] < 0) {
        hops[size_t(t)] = hops[size_t(r)] + 1;
        queue.push_back(t);
      }
    }
  }
  return hops;
}

int ceil_log2(int n) {
  int k = 0;
  while ((1 << k) < n) ++k;
  return k;
}

}  // namespace

TEST_CASE("propagation names and targets", "[cluster][spans][propagation]") {
  for (SpanPropagation p : {SpanPropagation::Direct, SpanPropagation::Relay, SpanPropagation::Tree})
    CHECK(parse_propagation(to_string(p)) == p);
  CHECK(propagation_names() == std::vector<std::string>{"direct", "relay", "tree"});
  CHECK_THROWS_AS(parse_propagation("star"), InternalError);
  CHECK(propagation_targets(SpanPropagation::Direct, 1, 4) == std::vector<int>{2, 3});
  CHECK(propagation_targets(SpanPropagation::Relay, 1, 4) == std::vector<int>{2});
  CHECK(propagation_targets(SpanPropagation::Relay, 3, 4).empty());
  // Tree on 8 nodes: rank r also jumps 2 * lowbit(r + 1) ahead, where that is a node.
  const std::vector<std::vector<int>> tree8 = {{1, 2}, {2, 5}, {3, 4}, {4}, {5, 6}, {6}, {7}, {}};
  for (int r = 0; r < 8; ++r)
    CHECK(propagation_targets(SpanPropagation::Tree, r, 8) == tree8[size_t(r)]);
}

TEST_CASE("every propagation reaches every node behind, the tree within (log2 p)^2 / 2 hops",
          "[cluster][spans][propagation]") {
  for (int nodes : {1, 2, 3, 7, 11, 33, 61, 64, 100, 256, 1024}) {
    int deepest = 0;
    for (int from = 0; from < nodes; ++from) {
      for (SpanPropagation p : kRelaying) {
        const std::vector<int> hops = hops_from(p, from, nodes);
        for (int r = from; r < nodes; ++r) {
          // Checked without a Catch assertion per pair (a million of them at 1024 nodes).
          const int h = hops[size_t(r)];
          if (h < 0 || (p == SpanPropagation::Relay && h != r - from))
            FAIL(to_string(p) << ", " << nodes << " nodes, from " << from << " to " << r << ": "
                              << h << " hops");
          if (p == SpanPropagation::Tree) deepest = std::max(deepest, h);
        }
      }
    }
    INFO(nodes << " nodes: deepest tree path " << deepest << " hops");
    // From the front node to the last: 4, 12, 20, 32 hops at 8, 64, 256, 1024 nodes (about
    // (log2 p)^2 / 3), where the relay's chain has p - 1; no pair is deeper at 1024.
    const int log2p = ceil_log2(nodes);
    CHECK(deepest <= log2p * log2p / 2 + 2);
    if (nodes == 1024) CHECK(deepest == 32);
    if (nodes == 1024) CHECK(hops_from(SpanPropagation::Tree, 0, nodes).back() == 32);
  }
}

namespace {

// p nodes front to back, every rect the whole 8x4 screen: the front node finds one run of
// three opaque pixels; every node in turn takes what arrived while rendering, forwards, scans
// (finding nothing new of its own) and ends. Returns every node's counters.
std::vector<SpanCounters> scripted_exchange(SpanPropagation p, int nodes) {
  const DirectSendPlan plan = equal_plan(nodes, 8, 4);
  LoopbackNetwork net(nodes);
  RowMask all_rows(0, 4);
  all_rows.mark(0, 4);
  std::vector<SpanCounters> out;
  for (int node = 0; node < nodes; ++node) {
    SpanExchange spans(plan, node, p);
    Communicator& comm = net.endpoint(node);
    TileImage shared(plan.bounding[size_t(node)]);
    if (node == 0)
      for (int x = 2; x < 5; ++x) shared.at(x, 1).t = 0;
    // Senders in front have all finished: their spans and ends are here, in order.
    while (std::optional<Message> m = comm.try_receive(kSpanTag)) {
      spans.take(comm, *m, &shared);
      if (m->payload.empty()) continue;
      for (int x = 2; x < 5; ++x) CHECK(shared.at(x, 1).t == 0.0f);
    }
    CHECK(spans.fronts_done());
    spans.scan_and_send(comm, shared, all_rows);
    spans.finish(comm);
    out.push_back(spans.counters());
  }
  CHECK(net.in_flight() == 0);
  return out;
}

}  // namespace

TEST_CASE("the messages each propagation sends, in closed form", "[cluster][spans][propagation]") {
  for (int p : {1, 2, 3, 8, 11}) {
    INFO(p << " nodes");
    const auto total = [](const std::vector<SpanCounters>& c, uint64_t SpanCounters::*field) {
      uint64_t n = 0;
      for (const SpanCounters& x : c) n += x.*field;
      return n;
    };
    const uint64_t behind = uint64_t(p - 1);
    // Direct: the front node sends its run to every node behind, and every node ends to every
    // node behind it: (p - 1) + p (p - 1) / 2 messages; nothing is forwarded.
    const std::vector<SpanCounters> direct = scripted_exchange(SpanPropagation::Direct, p);
    CHECK(total(direct, &SpanCounters::messages_sent) == behind + uint64_t(p) * behind / 2);
    CHECK(direct[0].span_pixels_sent == 3 * behind);
    CHECK(total(direct, &SpanCounters::span_pixels_forwarded) == 0);
    CHECK(total(direct, &SpanCounters::span_pixels_applied) == 3 * behind);
    // Relay: one span message and one end down each link of the chain, 2 (p - 1); the run
    // goes p - 1 hops, all but the first forwarded, and every node behind applies it once.
    const std::vector<SpanCounters> relay = scripted_exchange(SpanPropagation::Relay, p);
    CHECK(total(relay, &SpanCounters::messages_sent) == 2 * behind);
    CHECK(total(relay, &SpanCounters::span_pixels_sent) == 3 * behind);
    CHECK(total(relay, &SpanCounters::span_pixels_forwarded) == 3 * (behind - (p > 1)));
    CHECK(total(relay, &SpanCounters::span_pixels_applied) == 3 * behind);
    for (const SpanCounters& c : relay) CHECK(c.messages_sent <= 2);
    // Tree: one span message and one end over each edge (tree8 above: 11 edges on 8 nodes);
    // a node reached twice applies and forwards the run once.
    uint64_t edges = 0;
    for (int r = 0; r < p; ++r) edges += propagation_targets(SpanPropagation::Tree, r, p).size();
    if (p == 8) CHECK(edges == 11);
    const std::vector<SpanCounters> tree = scripted_exchange(SpanPropagation::Tree, p);
    CHECK(total(tree, &SpanCounters::messages_sent) == 2 * edges);
    CHECK(total(tree, &SpanCounters::span_pixels_sent) == 3 * edges);
    CHECK(total(tree, &SpanCounters::span_pixels_applied) == 3 * behind);
    for (const SpanCounters& c : tree) CHECK(c.messages_sent <= 4);
  }
}

TEST_CASE("a relay forwards what lies outside its own rect and ends only after its senders",
          "[cluster][spans][propagation]") {
  // Order 0, 1, 2; the middle node's rect misses the front node's run, the back node's holds it.
  DirectSendPlan plan = equal_plan(3, 8, 4);
  plan.bounding = {Rect{0, 0, 8, 4}, Rect{6, 0, 8, 4}, Rect{0, 0, 8, 4}};
  LoopbackNetwork net(3);
  SpanExchange front(plan, 0, SpanPropagation::Relay), middle(plan, 1, SpanPropagation::Relay),
      back(plan, 2, SpanPropagation::Relay);
  CHECK(middle.tracker().known_rect() == Rect{0, 0, 8, 4});  // its own and the back node's
  TileImage shared0(plan.bounding[0]), shared1(plan.bounding[1]), shared2(plan.bounding[2]);
  for (int x = 2; x < 5; ++x) shared0.at(x, 1).t = 0;
  RowMask all_rows(0, 4);
  all_rows.mark(0, 4);
  // The middle node finishes rendering before the front node's spans arrive: it must not end.
  middle.finish(net.endpoint(1));
  CHECK(middle.counters().messages_sent == 0);
  front.scan_and_send(net.endpoint(0), shared0, all_rows);
  front.finish(net.endpoint(0));
  CHECK(front.counters().messages_sent == 2);  // to the middle node only: spans, end
  drain_spans(net.endpoint(1), middle);        // forwards the run at once, then ends
  CHECK(middle.counters().span_pixels_forwarded == 3);
  CHECK(middle.counters().span_pixels_applied == 0);
  CHECK(back.take(net.endpoint(2), net.endpoint(2).receive(kSpanTag), &shared2) == 3);
  CHECK(shared2.at(2, 1).t == 0.0f);
  CHECK_FALSE(back.fronts_done());
  back.take(net.endpoint(2), net.endpoint(2).receive(kSpanTag), &shared2);
  CHECK(back.fronts_done());
  CHECK(net.in_flight() == 0);
}

namespace {

// Ends the process with a message if the frame it guards has not ended within `limit`: a relay
// that never ends its spans would leave its nodes behind waiting for ever, and the frame's
// threads cannot be cancelled, so a hang must not wait for CTest's timeout to be seen.
class Watchdog {
 public:
  Watchdog(std::string what, std::chrono::seconds limit)
      : what_(std::move(what)), thread_([this, limit] {
          std::unique_lock lock(mutex_);
          if (!done_cv_.wait_for(lock, limit, [this] { return done_; })) {
            std::fprintf(stderr, "watchdog: %s did not end within %lld s\n", what_.c_str(),
                         static_cast<long long>(limit.count()));
            std::abort();
          }
        }) {}
  ~Watchdog() {
    {
      std::lock_guard lock(mutex_);
      done_ = true;
    }
    done_cv_.notify_all();
    thread_.join();
  }

 private:
  std::string what_;
  std::mutex mutex_;
  std::condition_variable done_cv_;
  bool done_ = false;
  std::thread thread_;  // last: started once the members it uses exist
};

// Whole node frames with `p` propagation, bricks taken in `schedule`'s order, against direct
// send without occlusion: bit-exact, because every span pixel, forwarded or not, is exactly
// opaque in the node that found it, which is in front of every node it reaches, and the take
// order changes no node's buffer (BlendScheduler). Returns the pixels applied.
uint64_t check_frames_like_direct(const Scene& s, const FrameContext& ctx, int n,
                                  SpanPropagation p, BrickSchedule schedule) {
  const NodeFramesCase c = node_frames_case(s, ctx, n);
  LoopbackNetwork net(n, LoopbackNetwork::Mode::Threaded);
  NodeFrameSettings settings = threaded_frame_settings(true);
  settings.threads = 1;
  settings.propagation = p;
  settings.schedule = schedule;
  std::vector<NodeFrameResult> results;
  {
    const Watchdog watchdog(std::string(to_string(p)) + ", " + to_string(schedule) + " on " +
                                std::to_string(n) + " nodes",
                            std::chrono::seconds(60));
    results = run_node_frames(net, ctx, c.plan, c.bricks, settings);
  }
  CHECK(results[0].frame->data == c.plain.frame.data);
  uint64_t applied = 0;
  for (int r = 0; r < n; ++r) {
    CHECK(same_bits(results[size_t(r)].tile, c.plain.tiles[size_t(r)]));
    applied += results[size_t(r)].spans.span_pixels_applied;
  }
  return applied;
}

void check_node_counts(SpanPropagation p, const std::vector<int>& counts,
                       BrickSchedule schedule = kDefaultBrickSchedule) {
  const Scene s = dense_scene();
  const FrameContext ctx = s.renderer->context(s.camera);
  REQUIRE(ctx.params.skip_opaque);
  uint64_t applied = 0;
  for (int n : counts) {
    INFO(to_string(p) << ", " << to_string(schedule) << ", " << n << " nodes");
    applied += check_frames_like_direct(s, ctx, n, p, schedule);
  }
  CHECK(applied > 0);  // spans did reach nodes that were still rendering
}

}  // namespace

TEST_CASE("relayed spans give direct propagation's frame on 1 to 64 nodes",
          "[cluster][spans][propagation][threads]") {
  check_node_counts(SpanPropagation::Relay, {1, 2, 3, 4, 5, 8, 11, 16, 23, 32, 47, 61, 64});
}

TEST_CASE("spans along the tree give direct propagation's frame on 1 to 64 nodes",
          "[cluster][spans][propagation][threads]") {
  check_node_counts(SpanPropagation::Tree, {1, 2, 3, 4, 6, 7, 11, 13, 17, 31, 40, 61, 64});
}

TEST_CASE("occluder-first nodes give direct propagation's frame on 1 to 64 nodes",
          "[cluster][spans][propagation][schedule][threads]") {
  check_node_counts(SpanPropagation::Direct, {1, 2, 3, 4, 5, 8, 11, 16, 23, 32, 47, 61, 64},
                    BrickSchedule::OccluderFirst);
}

TEST_CASE("occluder-first-behind nodes give direct propagation's frame on 1 to 64 nodes",
          "[cluster][spans][propagation][schedule][threads]") {
  check_node_counts(SpanPropagation::Tree, {1, 2, 3, 4, 6, 7, 11, 13, 17, 31, 40, 61, 64},
                    BrickSchedule::OccluderFirstBehind);
}
