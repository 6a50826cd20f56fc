// The scheduled compositing strategies (kernel/cluster/strategies/: binary-swap, radix-k,
// tree) against direct send on threaded loopback ranks: for every node count the schedules are
// consistent (every send received, the final regions tile the screen once), and for the node
// counts below the frame equals direct send's: the float frame to 1e-5 without opacity snapping
// (only the blending's association differs), the 8-bit frame to 1 LSB with it; every byte sent
// is received, and the pieces travel in the order of visibility (a pattern that blended a back
// range in front would fail the float comparison by far more than 1e-5).
#include <catch2/catch.hpp>

#include <algorithm>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "kernel/cluster/direct_send_driver.h"
#include "kernel/cluster/loopback.h"
#include "kernel/cluster/node_frame.h"
#include "kernel/cluster/strategies/algorithms.h"
#include "kernel/cluster/strategies/registry.h"
#include "kernel/cluster/strategies/scheduled_rounds.h"
#include "tests/cpp/cluster/cluster_support.h"

using namespace sortlast;
using namespace sortlast::test;

namespace {

const std::vector<int> kAlgorithmNodeCounts{1, 2, 3, 4, 5, 7, 8, 11, 13, 16, 61, 64};
const std::vector<std::string> kScheduled{"binary-swap", "radix-k", "tree"};

// A 64x48 frame of a small volume: 6x6x6 bricks of 4 voxels, enough for 64 nodes.
Scene small_scene() {
  CameraSpec spec;
  spec.azimuth_deg = 35;
  spec.elevation_deg = 25;
  return Scene(test::reference_options(0.75, 4), test::shells_tf(), {24, 24, 24},
               {1.0, 1.1, 0.9}, spec, 64, 48);
}

struct StrategyRun {
  Image8 frame;
  FloatImage composited;  // the nodes' final float regions pasted together
  DirectSendCounters counters;
  uint64_t bytes_sent = 0, bytes_received = 0;
};

// `strategy` on a threaded loopback of `comm_size` ranks (the master: options.master), every
// node's shared buffer its bounding rect of `rendered`.
StrategyRun run_strategy(const CompositingStrategy& strategy, const DirectSendPlan& plan,
                         const std::vector<FloatImage>& rendered, const DirectSendOptions& options,
                         int comm_size) {
  const int n = plan.node_count();
  LoopbackNetwork net(comm_size, LoopbackNetwork::Mode::Threaded);
  std::vector<std::unique_ptr<NodeCompositing>> nodes;
  for (int r = 0; r < n; ++r) nodes.push_back(strategy.begin_node(net.endpoint(r), plan, options));
  strategy.begin_master(net.endpoint(options.master), plan, options);
  std::vector<TileImage> shared = bounding_buffers(plan, rendered);
  std::vector<DirectSendCounters> counters(static_cast<size_t>(comm_size));
  StrategyRun run;
  std::vector<std::thread> threads;
  for (int r = 0; r < n; ++r)
    threads.emplace_back([&, r] {
      nodes[size_t(r)]->run(net.endpoint(r), shared[size_t(r)], nullptr, {}, counters[size_t(r)]);
      if (r == options.master)
        run.frame = strategy.assemble(net.endpoint(r), plan, options, counters[size_t(r)]);
      net.endpoint(r).wait_sent();
    });
  if (options.master >= n)
    run.frame = strategy.assemble(net.endpoint(options.master), plan, options,
                                  counters[size_t(options.master)]);
  for (std::thread& t : threads) t.join();
  CHECK(net.in_flight() == 0);
  std::vector<TileImage> finals;
  for (int r = 0; r < n; ++r) {
    CHECK(shared[size_t(r)].rect().empty());  // released once run
    finals.push_back(nodes[size_t(r)]->image());
  }
  run.composited = frame_of(finals, plan.width, plan.height);
  for (int r = 0; r < comm_size; ++r) {
    run.counters += counters[size_t(r)];
    run.bytes_sent += net.endpoint(r).counters().bytes_sent;
    run.bytes_received += net.endpoint(r).counters().bytes_received;
  }
  return run;
}

void check_conserved(const StrategyRun& run) {
  CHECK(run.bytes_sent == run.bytes_received);
  CHECK(run.counters.fragments_sent == run.counters.fragments_received);
  CHECK(run.counters.fragment_bytes_sent == run.counters.fragment_bytes_received);
  CHECK(run.counters.tiles_sent == run.counters.tiles_received);
  CHECK(run.counters.tile_bytes_sent == run.counters.tile_bytes_received);
}

}  // namespace

TEST_CASE("the scheduled strategies are registered by name", "[cluster][strategies]") {
  CHECK(compositing_strategy_names() ==
        std::vector<std::string>{"direct-send", "binary-swap", "radix-k", "tree", "auto"});
  CHECK(&compositing_strategy("binary-swap", {}) == &binary_swap_strategy());
  CHECK(&compositing_strategy("radix-k", {}) == &radix_k_strategy());
  CHECK(&compositing_strategy("tree", {}) == &tree_strategy());
}

TEST_CASE("radix-k's factors: one k repeated as far as it goes, a list as given",
          "[cluster][strategies][radix-k]") {
  CHECK(radix_k_factors({}, 1).empty());
  CHECK(radix_k_factors({}, 64) == std::vector<int>{8, 8});
  CHECK(radix_k_factors({}, 5) == std::vector<int>{5});
  CHECK(radix_k_factors({4}, 61) == std::vector<int>{4, 4, 3});
  CHECK(radix_k_factors({2}, 13) == std::vector<int>{2, 2, 2});  // 5 nodes fold
  CHECK(radix_k_factors({4, 2, 4}, 40) == std::vector<int>{4, 2, 4});
  CHECK_THROWS_AS(radix_k_factors({4, 2, 4}, 31), InternalError);
  const SourceLocation where{"x.xml", 3, "compositing@k"};
  CHECK_NOTHROW(check_radix_k({4, 2, 4}, 32, where));
  CHECK_NOTHROW(check_radix_k({16}, 3, where));  // one value: as far as it goes
  CHECK_THROWS_WITH(check_radix_k({4, 2, 4}, 31, where),
                    Catch::Matchers::Contains("x.xml:3") && Catch::Matchers::Contains("32"));
  CHECK_THROWS_WITH(check_radix_k({1}, 8, where), Catch::Matchers::Contains("below 2"));
}

TEST_CASE("every node count's schedules send what is received and tile the screen once",
          "[cluster][strategies]") {
  for (int n = 1; n <= 64; ++n) {
    DirectSendPlan plan;
    plan.width = 64;
    plan.height = 48;
    plan.tiles = screen_tiles(64, 48, n);
    plan.bounding.assign(size_t(n), Rect{0, 0, 64, 48});
    for (int i = 0; i < n; ++i) plan.order.push_back(i);
    std::shuffle(plan.order.begin(), plan.order.end(), std::mt19937(unsigned(n)));
    plan.rank.assign(size_t(n), 0);
    for (int i = 0; i < n; ++i) plan.rank[size_t(plan.order[size_t(i)])] = i;
    INFO(n << " nodes");
    check_schedule(plan, radix_k_schedule_with(plan, radix_k_factors({2}, n)));
    for (const std::vector<int>& k : std::vector<std::vector<int>>{{}, {3}, {4}, {16}})
      check_schedule(plan, radix_k_schedule_with(plan, radix_k_factors(k, n)));
  }
}

TEST_CASE("binary swap, radix-k and tree give direct send's frame on the loopback",
          "[cluster][strategies][algorithms]") {
  const Scene s = small_scene();
  const float opaque_t = s.renderer->options().params.opaque_transmittance();
  for (int n : kAlgorithmNodeCounts) {
    const Decomposition d(s.renderer->volume().layout(), n);
    const std::vector<FloatImage> rendered = render_nodes(s, d);
    DirectSendPlan plan = make_direct_send_plan(d, s.camera, s.spacing(), opaque_t);
    // Without snapping, only the association of the blends differs from direct send.
    DirectSendPlan exact = plan;
    exact.opaque_t = -1;
    const DirectSendOptions base{FragmentEncoding::Raw, n};  // the master: an extra rank
    const DirectSendRun reference = direct_send_stepped(exact, rendered, base, n + 1);
    const DirectSendRun snapped = direct_send_stepped(plan, rendered, base, n + 1);
    const FloatImage reference_float = frame_of(reference.tiles, 64, 48);
    for (const std::string& name : kScheduled)
      for (FragmentEncoding enc :
           {FragmentEncoding::Raw, FragmentEncoding::Lzo, FragmentEncoding::Rle}) {
        INFO(n << " nodes, " << name << ", " << to_string(enc));
        const CompositingStrategy& strategy = compositing_strategy(name, {});
        DirectSendOptions options = base;
        options.encoding = enc;
        if (name == "radix-k") options.radix_k = {n % 2 ? 4 : 2};
        const StrategyRun run = run_strategy(strategy, exact, rendered, options, n + 1);
        CHECK(max_abs_difference(run.composited, reference_float) <= 1e-5);
        CHECK(max_abs_difference(run.frame, reference.frame) <= 1);
        check_conserved(run);
        const StrategyRun with_snap = run_strategy(strategy, plan, rendered, options, n + 1);
        CHECK(max_abs_difference(with_snap.frame, snapped.frame) <= 1);
        check_conserved(with_snap);
      }
  }
}

TEST_CASE("the scheduled strategies with the master on node 0, radix-k factor lists and "
          "the 8-bit transport",
          "[cluster][strategies][algorithms]") {
  const Scene s = small_scene();
  for (int n : {3, 8, 13}) {
    const Decomposition d(s.renderer->volume().layout(), n);
    const std::vector<FloatImage> rendered = render_nodes(s, d);
    DirectSendPlan plan = make_direct_send_plan(d, s.camera, s.spacing(), -1);
    const DirectSendOptions base{FragmentEncoding::Raw, 0};
    const DirectSendRun reference = direct_send_stepped(plan, rendered, base, n);
    for (const std::string& name : kScheduled) {
      INFO(n << " nodes, " << name);
      DirectSendOptions options = base;
      if (name == "radix-k") options.radix_k = n == 13 ? std::vector<int>{3, 2, 2}
                                                        : std::vector<int>{n};
      const StrategyRun run =
          run_strategy(compositing_strategy(name, {}), plan, rendered, options, n);
      CHECK(max_abs_difference(run.composited, frame_of(reference.tiles, 64, 48)) <= 1e-5);
      CHECK(max_abs_difference(run.frame, reference.frame) <= 1);
      check_conserved(run);
      // 8-bit pixels: each round quantizes its partial composites once more, so the frame
      // may differ from direct send's (one quantization per sender) by a rounding per round.
      options.pixels = PixelFormat::Rgba8;
      const StrategyRun rgba8 =
          run_strategy(compositing_strategy(name, {}), plan, rendered, options, n);
      CHECK(max_abs_difference(rgba8.frame, reference.frame) <= 6);
      CHECK(rgba8.counters.fragment_bytes_sent < run.counters.fragment_bytes_sent);
      check_conserved(rgba8);
    }
  }
}

TEST_CASE("auto runs the planner's choice and gives direct send's frame on the loopback",
          "[cluster][strategies][planner]") {
  const Scene s = small_scene();
  for (int n : {3, 8}) {
    const Decomposition d(s.renderer->volume().layout(), n);
    const std::vector<FloatImage> rendered = render_nodes(s, d);
    const DirectSendPlan plan = make_direct_send_plan(d, s.camera, s.spacing(), -1);
    const DirectSendOptions base{FragmentEncoding::Raw, n};
    const DirectSendRun reference = direct_send_stepped(plan, rendered, base, n + 1);
    // A GigE-like link, and a free network with dear compositing: the choices differ (direct
    // send composites every fragment, the others copy a round's first part), the frame does not.
    std::vector<std::string> chosen;
    for (const bool gige : {true, false}) {
      DirectSendOptions options = base;
      CompositingPrices prices;
      prices.latency_s = gige ? 50e-6 : 0.0;
      prices.bandwidth_Bps = gige ? 125e6 : 1e15;
      prices.seconds_per_unit[size_t(ProtocolWork::CompositedPixels)] = gige ? 2e-9 : 1e-6;
      options.prices = prices;
      chosen.push_back(plan_compositing(plan, options).choice().label());
      INFO(n << " nodes, " << (gige ? "GigE" : "free network") << ": " << chosen.back());
      const StrategyRun run = run_strategy(auto_strategy(), plan, rendered, options, n + 1);
      CHECK(max_abs_difference(run.composited, frame_of(reference.tiles, 64, 48)) <= 1e-5);
      CHECK(max_abs_difference(run.frame, reference.frame) <= 1);
      check_conserved(run);
    }
    CHECK(chosen[0] != chosen[1]);
  }
}

TEST_CASE("tight rectangles and sparse run-length encoding send fewer bytes than the region",
          "[cluster][strategies][algorithms]") {
  const Scene s = small_scene();
  const int n = 8;
  const Decomposition d(s.renderer->volume().layout(), n);
  const std::vector<FloatImage> rendered = render_nodes(s, d);
  const DirectSendPlan plan = make_direct_send_plan(d, s.camera, s.spacing(), -1);
  DirectSendOptions options{FragmentEncoding::Raw, n};
  const StrategyRun raw =
      run_strategy(compositing_strategy("binary-swap", {}), plan, rendered, options, n + 1);
  // Without tight rectangles, every round's pieces would be whole halves of the region.
  uint64_t region_bytes = 0;
  for (int round = 1, pieces = 2; round <= 3; ++round, pieces *= 2)
    region_bytes += uint64_t(n) * (kFragmentHeaderBytes + 64 * 48 / pieces * kRawBytesPerPixel);
  CHECK(raw.counters.fragment_bytes_sent < region_bytes);
  CHECK(raw.counters.fragment_raw_bytes_sent == raw.counters.fragment_bytes_sent);
  options.encoding = FragmentEncoding::Rle;
  const StrategyRun rle =
      run_strategy(compositing_strategy("binary-swap", {}), plan, rendered, options, n + 1);
  CHECK(rle.counters.fragment_bytes_sent < raw.counters.fragment_bytes_sent);
  CHECK(rle.frame.data == raw.frame.data);
}

TEST_CASE("whole node frames with occlusion spans composite by every strategy on threaded "
          "loopback ranks",
          "[cluster][strategies][spans][threads]") {
  const Scene s = dense_scene();
  const FrameContext ctx = s.renderer->context(s.camera);
  REQUIRE(ctx.params.skip_opaque);
  for (const int n : {3, 5}) {
    const NodeFramesCase c = node_frames_case(s, ctx, n);
    for (const std::string& name : kScheduled)
      for (const bool occlusion : {false, true}) {
        INFO(n << " nodes, " << name << ", occlusion " << occlusion);
        LoopbackNetwork net(n, LoopbackNetwork::Mode::Threaded);
        NodeFrameSettings settings = threaded_frame_settings(occlusion);
        settings.compositing = &compositing_strategy(name, {});
        const std::vector<NodeFrameResult> results =
            run_node_frames(net, ctx, c.plan, c.bricks, settings);
        // Spans cover only pixels already opaque in front; the blending's association differs
        // from direct send's around the opacity snap: within one 8-bit step.
        CHECK(max_abs_difference(*results[0].frame, c.plain.frame) <= 1);
        uint64_t sent = 0, bytes_sent = 0, bytes_received = 0;
        for (int r = 0; r < n; ++r) {
          sent += results[size_t(r)].spans.span_pixels_sent;
          bytes_sent += net.endpoint(r).counters().bytes_sent;
          bytes_received += net.endpoint(r).counters().bytes_received;
        }
        CHECK(bytes_sent == bytes_received);
        CHECK((sent > 0) == occlusion);
      }
  }
}
