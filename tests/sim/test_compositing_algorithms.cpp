// The scheduled compositing strategies (binary-swap, radix-k, tree) in the simulator.
//
// Frames: a simulated frame composited by each strategy equals the single-node kernel image,
// the standard direct send's simulated frame meets (tests/sim/test_simulation.cpp): float to
// 1e-5 without occlusion (no opacity snapping: only the blending's association differs), within
// half an 8-bit step with occlusion, the 8-bit frame to 1 LSB; every byte sent is received.
//
// Closed forms: p nodes on the paper's 32-node cluster (exact network model, as in
// tests/sim/test_timeline.cpp: node to node L and B per direction, split duplex, non-blocking
// switch) start compositing at t = 0 with equal full-frame images of A = W x H non-empty
// pixels; nothing costs time but compositing, gamma seconds a pixel (per_composited_pixel on
// the host's speed). A piece of m pixels is a fragment of S(m) = h + 16 m bytes (h = 36, the
// header). The compositing time is when the last node has its final region.
//  - radix-k with factors k_1 .. k_n (prod = p): in round i every node sends k_i - 1 pieces of
//    m_i = A / (k_1 ... k_i) pixels and receives as many, all starting together; they share
//    the node's uplink and downlink (k_i - 1 flows each), so all end at L + (k_i - 1) S(m_i) / B;
//    then the node blends k_i - 1 of them onto the first: (k_i - 1) m_i gamma. Hence
//        T = sum_i [ L + (k_i - 1) S(m_i) / B + (k_i - 1) m_i gamma ].
//    (The latency is paid once a round, not once a partner: the k_i - 1 transfers overlap.)
//  - binary swap: radix-k with every k_i = 2, i = 1 .. log2 p:
//        T = log2(p) L + sum_i S(A / 2^i) / B + (1 - 1/p) A gamma
//          = log2(p) (L + h / B) + (1 - 1/p) A (16 / B + gamma).
//  - tree, p = 2^n: n rounds, each one whole image to the node in front, which blends it:
//        T = n (L + S(A) / B + A gamma).
//    p = 3: node 2 has no partner in round 1, so it sends its image to node 0 at t = 0, as
//    node 1 does: both share node 0's downlink and end at L + 2 S(A) / B, then node 0 blends
//    both: T = L + 2 S(A) / B + 2 A gamma.
// SimGrid allows one Engine per process: one simulation per test case.
#include <catch2/catch.hpp>
#include <simgrid/s4u.hpp>

#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "kernel/cluster/direct_send.h"
#include "kernel/cluster/fragment_codec.h"
#include "kernel/cluster/strategies/registry.h"
#include "sim/simulation.h"
#include "sim/transport/simgrid_communicator.h"
#include "sim_test_support.h"
#include "tests/cpp/cluster/cluster_support.h"
#include "tests/cpp/test_support.h"
#include "timeline_checks.h"

using namespace sortlast;
using namespace sortlast::sim;
using namespace sortlast::sim::test;
using Catch::Matchers::WithinAbs;
namespace s4u = simgrid::s4u;

namespace {

struct FrameCase {
  std::string algorithm;
  int nodes = 1;
  bool occlusion = false;
  std::vector<int> k = {};
  bool rle = false;
};

void check_frame(const FrameCase& k) {
  // 6 x 6 x 6 bricks: enough for 64 nodes.
  const sortlast::test::DenseCoreRender scene({24, 24, 24}, 0.75, 4, k.occlusion);
  const Renderer& renderer = scene.renderer;
  Configuration config;
  config.scene.camera.azimuth_deg = 35;
  config.scene.camera.elevation_deg = 20;
  config.scene.width = 64;
  config.scene.height = 48;
  config.cluster.platform = platform_path(k.nodes > 32 ? "paper-cluster-64.xml"
                                                       : "paper-cluster-32.xml")
                                .string();
  config.cluster.nodes = k.nodes;
  config.cluster.cores_per_node = 1;
  config.compositing.algorithm = k.algorithm;
  config.compositing.radix_k = k.k;
  config.compositing.rle = k.rle;
  config.occlusion.enabled = k.occlusion;
  config.occlusion.threshold = 20;
  CostModel cost;
  cost.per_brick = 2000;
  cost.per_ray = 60;
  cost.per_composited_pixel = 2;
  cost.per_encoded_byte = 0.1;
  const std::vector<Camera> path = camera_path(config, scene.volume->info());
  const FloatImage single = renderer.render(path.back(), 1);
  const SimulationOutput out = simulate(config, renderer, path, cost);
  INFO(k.algorithm << ", " << k.nodes << " nodes, occlusion " << k.occlusion);
  CHECK(out.row.bytes_sent == out.row.bytes_received);
  CHECK(max_abs_difference(out.composited, single) <= (k.occlusion ? 0.5 / 255 : 1e-5));
  CHECK(max_abs_difference(out.frame, quantize_rgb(single)) <= 1);
  if (k.occlusion && k.nodes > 1) CHECK(out.row.occlusion_span_pixels > 0);
  sim::test::check_timeline(out, k.nodes, 1);
}

}  // namespace

#define FRAME_CASE(NAME, ...)                                                           \
  TEST_CASE("simulated frame of a compositing algorithm equals the kernel image: " NAME, \
            "[sim][strategies][frame]") {                                               \
    check_frame(FrameCase{__VA_ARGS__});                                                \
  }

#define FRAME_CASES(ALGORITHM)                             \
  FRAME_CASE(ALGORITHM " on 1 node", ALGORITHM, 1)         \
  FRAME_CASE(ALGORITHM " on 2 nodes", ALGORITHM, 2)        \
  FRAME_CASE(ALGORITHM " on 3 nodes", ALGORITHM, 3)        \
  FRAME_CASE(ALGORITHM " on 4 nodes", ALGORITHM, 4)        \
  FRAME_CASE(ALGORITHM " on 5 nodes", ALGORITHM, 5)        \
  FRAME_CASE(ALGORITHM " on 7 nodes", ALGORITHM, 7)        \
  FRAME_CASE(ALGORITHM " on 8 nodes", ALGORITHM, 8)        \
  FRAME_CASE(ALGORITHM " on 11 nodes", ALGORITHM, 11)      \
  FRAME_CASE(ALGORITHM " on 13 nodes", ALGORITHM, 13)      \
  FRAME_CASE(ALGORITHM " on 16 nodes", ALGORITHM, 16)      \
  FRAME_CASE(ALGORITHM " on 61 nodes", ALGORITHM, 61)      \
  FRAME_CASE(ALGORITHM " on 64 nodes", ALGORITHM, 64)      \
  FRAME_CASE(ALGORITHM " on 3 nodes with occlusion", ALGORITHM, 3, true) \
  FRAME_CASE(ALGORITHM " on 8 nodes with occlusion", ALGORITHM, 8, true)

FRAME_CASES("binary-swap")
FRAME_CASES("radix-k")
FRAME_CASES("tree")
FRAME_CASE("radix-k 4 2 on 13 nodes, sparse run-length pixels", "radix-k", 13, false, {4, 2}, true)
FRAME_CASE("radix-k 3 on 61 nodes with occlusion", "radix-k", 61, true, {3})

namespace {

constexpr double kTolerance = 1e-6;  // s
constexpr int kWidth = 64, kHeight = 48;
constexpr double kGammaOps = 5;  // per_composited_pixel

// Equal full-frame images: every pixel non-empty, so every piece is its whole region.
TileImage full_image() {
  TileImage image(Rect{0, 0, kWidth, kHeight});
  for (RgbT& p : image.pixels()) p = RgbT{0.1f, 0.2f, 0.3f, 0.5f};
  return image;
}

// Nodes 0 .. p-1 front to back, each bounding rect the screen.
DirectSendPlan equal_plan(int p) { return sortlast::test::equal_plan(p, kWidth, kHeight); }

struct Network {
  double latency = 0, bandwidth = 0, gamma = 0;  // s, B/s, s per composited pixel
};

// Runs `algorithm` on p nodes of the paper cluster from t = 0, the master on its own host;
// returns the time the last node had its final region, and the network it ran on.
double compositing_time(const std::string& algorithm, int p, const std::vector<int>& k,
                        Network& net) {
  auto engine = make_engine(NetworkModel::Exact);
  const Platform platform = load_platform(*engine, platform_path("paper-cluster-32.xml"));
  CostModel cost;
  cost.per_composited_pixel = kGammaOps;
  const CompositingStrategy& strategy = compositing_strategy(algorithm, {});
  const DirectSendPlan plan = equal_plan(p);
  const DirectSendOptions options{FragmentEncoding::Raw, p, PixelFormat::Float32, k};
  double done = 0;
  for (int i = 0; i < p; ++i)
    s4u::Actor::create("node-" + std::to_string(i), platform.render_hosts[size_t(i)], [&, i] {
      SimGridCommunicator comm(0, i, p + 1, cost);
      std::unique_ptr<NodeCompositing> node = strategy.begin_node(comm, plan, options);
      TileImage shared = full_image();
      DirectSendCounters counters;
      node->run(comm, shared, nullptr,
                [&](CompositingStep step) {
                  if (step == CompositingStep::TileComplete)
                    done = std::max(done, s4u::Engine::get_clock());
                },
                counters);
      comm.wait_sent();
    });
  s4u::Actor::create("master", platform.master, [&] {
    SimGridCommunicator comm(0, p, p + 1, cost);
    strategy.begin_master(comm, plan, options);
    DirectSendCounters counters;
    const Image8 frame = strategy.assemble(comm, plan, options, counters);
    CHECK(frame.width == kWidth);
  });
  engine->run();
  std::vector<s4u::Link*> links;
  platform.render_hosts[0]->route_to(platform.render_hosts[1], links, &net.latency);
  net.bandwidth = links.at(0)->get_bandwidth();
  for (s4u::Link* l : links) net.bandwidth = std::min(net.bandwidth, l->get_bandwidth());
  net.gamma = kGammaOps / platform.render_hosts[0]->get_speed();
  return done;
}

double fragment_bytes(double pixels) {
  return double(kFragmentHeaderBytes) + double(kRawBytesPerPixel) * pixels;
}

constexpr double kArea = double(kWidth) * kHeight;

double radix_k_formula(int, const std::vector<int>& factors, const Network& n) {
  double t = 0, m = kArea;
  for (int k : factors) {
    m /= k;
    t += n.latency + (k - 1) * fragment_bytes(m) / n.bandwidth + (k - 1) * m * n.gamma;
  }
  return t;
}

double binary_swap_formula(int p, const std::vector<int>&, const Network& n) {
  const double rounds = std::log2(double(p));
  return rounds * (n.latency + double(kFragmentHeaderBytes) / n.bandwidth) +
         (1 - 1.0 / p) * kArea * (double(kRawBytesPerPixel) / n.bandwidth + n.gamma);
}

double tree_formula(int p, const std::vector<int>&, const Network& n) {
  const double s = fragment_bytes(kArea);
  if (p == 3) return n.latency + 2 * s / n.bandwidth + 2 * kArea * n.gamma;
  return std::log2(double(p)) * (n.latency + s / n.bandwidth + kArea * n.gamma);
}

// The simulated time of `algorithm` on p nodes (radix-k: factors k) is the closed form's.
// A test case per algorithm and p: SimGrid allows one Engine per process.
void check_closed_form(const std::string& algorithm, int p, const std::vector<int>& k,
                       double (*formula)(int, const std::vector<int>&, const Network&)) {
  Network n;
  const double t = compositing_time(algorithm, p, k, n);
  CHECK_THAT(t, WithinAbs(formula(p, k, n), kTolerance));
}

}  // namespace

#define BINARY_SWAP_CASE(P)                                                                  \
  TEST_CASE("closed form: binary swap on " #P " nodes takes log2(p) (L + h/B) + "              \
            "(1 - 1/p) A (16/B + gamma)",                                                    \
            "[sim][strategies][closed-form]") {                                              \
    check_closed_form("binary-swap", P, {}, binary_swap_formula);                            \
  }

BINARY_SWAP_CASE(2)
BINARY_SWAP_CASE(4)
BINARY_SWAP_CASE(8)
BINARY_SWAP_CASE(16)

#define RADIX_K_CASE(P, ...)                                                                 \
  TEST_CASE("closed form: radix-k " #__VA_ARGS__ " on " #P " nodes takes "                   \
            "sum_i [L + (k_i - 1) S(m_i) / B + (k_i - 1) m_i gamma]",                        \
            "[sim][strategies][closed-form]") {                                              \
    check_closed_form("radix-k", P, {__VA_ARGS__}, radix_k_formula);                         \
  }

RADIX_K_CASE(4, 4)
RADIX_K_CASE(8, 4, 2)
RADIX_K_CASE(16, 4, 4)
RADIX_K_CASE(8, 8)

#define TREE_CASE(P)                                                                         \
  TEST_CASE("closed form: a tree on " #P " nodes takes its rounds of one whole image each",  \
            "[sim][strategies][closed-form]") {                                              \
    check_closed_form("tree", P, {}, tree_formula);                                          \
  }

TREE_CASE(2)
TREE_CASE(3)
TREE_CASE(4)
TREE_CASE(8)
