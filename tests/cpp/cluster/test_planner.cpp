// The compositing planner ("auto", kernel/cluster/strategies/planner.cpp) against closed forms:
// p nodes with equal full-frame images of A = W x H pixels start compositing at t = 0; a
// message is the latency L plus its bytes over B on each node's link per direction (the
// exact network), compositing costs gamma seconds a pixel, nothing else costs time. A piece of
// m pixels is S(m) = h + 16 m bytes (h = 36). The formulas (README.md, "Costs"; the simulator
// meets them in tests/sim/test_compositing_algorithms.cpp), to the last final region:
//   direct send: L + (p - 1) S(A / p) / B + A gamma  (an owner blends all p fragments);
//   binary swap: log2(p) (L + h / B) + (1 - 1/p) A (16 / B + gamma);
//   radix-k:     sum_i [L + (k_i - 1) S(m_i) / B + (k_i - 1) m_i gamma], m_i = A / prod_j<=i k_j;
//   tree (p = 2^n): n (L + S(A) / B + A gamma).
// Direct send minus binary swap is (1 - log2 p) L + (p - 1 - log2 p) h / B + A gamma / p: with
// a latency direct send must win, without one binary swap (fewer headers); a planner that
// ignored the latency would pick binary swap in both.
#include <catch2/catch.hpp>

#include <cmath>
#include <string>
#include <vector>

#include "kernel/cluster/direct_send.h"
#include "kernel/cluster/fragment_codec.h"
#include "kernel/cluster/strategies/algorithms.h"
#include "kernel/util/error.h"
#include "tests/cpp/cluster/cluster_support.h"

using namespace sortlast;
using Catch::Matchers::WithinAbs;

namespace {

constexpr int kWidth = 64, kHeight = 48;  // 48 rows: equal bands for p = 2 .. 16
constexpr double kArea = double(kWidth) * kHeight;
constexpr double kTolerance = 1e-12;  // s: the planner's arithmetic, not a simulation

DirectSendPlan frame_plan(int p) { return test::equal_plan(p, kWidth, kHeight); }

DirectSendOptions priced(int p, double latency, double gamma) {
  CompositingPrices prices;
  prices.latency_s = latency;
  prices.bandwidth_Bps = 125e6;
  prices.seconds_per_unit[size_t(ProtocolWork::CompositedPixels)] = gamma;
  DirectSendOptions o{FragmentEncoding::Raw, p};  // the master: an extra rank
  o.prices = prices;
  return o;
}

double bytes(double pixels) { return double(kFragmentHeaderBytes) + 16 * pixels; }

double formula(const PlannedCandidate& c, int p, const CompositingPrices& n) {
  const double L = n.latency_s, B = n.bandwidth_Bps;
  const double g = n.seconds_per_unit[size_t(ProtocolWork::CompositedPixels)];
  const double rounds = std::log2(double(p));
  if (c.algorithm == "direct-send") return L + (p - 1) * bytes(kArea / p) / B + kArea * g;
  if (c.algorithm == "binary-swap")
    return rounds * (L + double(kFragmentHeaderBytes) / B) + (1 - 1.0 / p) * kArea * (16 / B + g);
  if (c.algorithm == "tree") return rounds * (L + bytes(kArea) / B + kArea * g);
  double t = 0, m = kArea;
  for (int k : c.k) {
    m /= k;
    t += L + (k - 1) * bytes(m) / B + (k - 1) * m * g;
  }
  return t;
}

// Whether `c` runs without folding on p nodes (the formulas above assume it).
bool unfolded(const PlannedCandidate& c, int p) {
  int q = 1;
  for (int k : c.k) q *= k;
  return c.algorithm != "radix-k" || q == p;
}

}  // namespace

TEST_CASE("the planner's candidates: the algorithms and radix-k's factor lists, once each",
          "[cluster][strategies][planner]") {
  std::vector<std::string> labels;
  for (const PlannedCandidate& c : planner_candidates(16)) labels.push_back(c.label());
  CHECK(labels == std::vector<std::string>{"direct-send", "binary-swap", "tree", "radix-k 3x3",
                                           "radix-k 4x4", "radix-k 5x3", "radix-k 6x2",
                                           "radix-k 7x2", "radix-k 8x2", "radix-k 4x2x2"});
  CHECK(planner_candidates(1).size() == 1);
  for (int p : {5, 13, 61, 1024})
    for (const PlannedCandidate& c : planner_candidates(p)) {
      INFO(p << " nodes: " << c.label());
      if (c.algorithm == "radix-k") CHECK(radix_k_factors(c.k, p) == c.k);  // runs as given
    }
}

TEST_CASE("the planner prices each candidate as its closed form",
          "[cluster][strategies][planner]") {
  for (int p : {4, 8, 16})
    for (const double latency : {50e-6, 0.0}) {
      const DirectSendOptions options = priced(p, latency, 2e-9);
      const PlannerChoice& choice = plan_compositing(frame_plan(p), options);
      INFO(p << " nodes, latency " << latency);
      for (const PlannedCandidate& c : choice.candidates) {
        INFO(c.label());
        if (unfolded(c, p))
          CHECK_THAT(c.compositing_s, WithinAbs(formula(c, p, *options.prices), kTolerance));
        CHECK(c.predicted_s > c.compositing_s);  // the gather comes after
        CHECK(choice.choice().predicted_s <= c.predicted_s);
      }
    }
}

TEST_CASE("the planner picks direct send with a latency and binary swap without one",
          "[cluster][strategies][planner]") {
  // 16 nodes: radix-k cannot take all in one round (factors <= 8). The final regions of
  // direct send and binary swap are 16 equal parts: the same gather, so the compositing
  // decides; a planner ignoring the latency would pick binary swap both times.
  for (const double latency : {50e-6, 0.0}) {
    const PlannerChoice& choice = plan_compositing(frame_plan(16), priced(16, latency, 2e-9));
    INFO("latency " << latency);
    CHECK(choice.choice().label() == (latency > 0 ? "direct-send" : "binary-swap"));
  }
}

TEST_CASE("the planner refuses a frame without prices", "[cluster][strategies][planner]") {
  const DirectSendPlan plan = frame_plan(4);
  CHECK_THROWS_AS(plan_compositing(plan, DirectSendOptions{FragmentEncoding::Raw, 4}),
                  InternalError);
  try {
    compositing_strategy("Auto", SourceLocation{"c.xml", 4, "compositing@algorithm"});
    FAIL("a misspelt auto was accepted");
  } catch (const UserError& e) {
    CHECK_THAT(e.what(), Catch::Matchers::Contains("c.xml:4") &&
                             Catch::Matchers::Contains("compositing@algorithm") &&
                             Catch::Matchers::Contains("tree, auto"));
  }
}
