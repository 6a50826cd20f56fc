// The scheduled strategies (scheduled_rounds.h), one file each, registered in registry.cpp:
//   binary-swap (binary_swap.cpp), radix-k (radix_k.cpp), tree (tree.cpp); and the planner
//   that picks one of them or direct send for each frame, auto (planner.cpp).
// Non-power-of-two node counts (README.md, "Node counts"): binary swap and radix-k first fold
// the nodes into as many contiguous groups of the visibility order as their rounds take; the
// tree needs no folding.
#pragma once

#include <string>
#include <vector>

#include "kernel/cluster/strategies/registry.h"
#include "kernel/cluster/strategies/scheduled_rounds.h"

namespace sortlast {

const CompositingStrategy& binary_swap_strategy();
const CompositingStrategy& radix_k_strategy();
const CompositingStrategy& tree_strategy();
const CompositingStrategy& auto_strategy();

// Radix-k rounds over the virtual ranks 0 .. prod(factors) - 1 (the fold's group leaders),
// after the fold of the others (add_fold_round); binary swap is this with every factor 2.
std::vector<NodeSchedule> radix_k_schedule_with(const DirectSendPlan& plan,
                                                const std::vector<int>& factors);
// The tree's rounds (tree.cpp).
std::vector<NodeSchedule> tree_schedule_of(const DirectSendPlan& plan);

// IceT's default k when compositing@k is not given.
inline constexpr int kDefaultRadixK = 8;
// The factors radix-k uses on `nodes` nodes for compositing@k = `k` (README.md):
//  - one value k (or none: kDefaultRadixK): k as often as the product stays <= nodes, then one
//    last factor floor(nodes / product) if it is >= 2, so that as few nodes as possible fold;
//  - a list: as given; its product must not exceed `nodes` (InternalError: the experiment's
//    check, check_radix_k, reports it at its line first).
// Every factor >= 2. Nodes beyond the product are folded. Empty for one node.
std::vector<int> radix_k_factors(const std::vector<int>& k, int nodes);
// UserError at `where` when `k` cannot serve `nodes` nodes (a factor < 2, or a list whose
// product exceeds the node count).
void check_radix_k(const std::vector<int>& k, int nodes, const SourceLocation& where);

// The planner ("auto", planner.cpp; README.md, "The planner"): before the frame it prices every
// candidate on the frame's plan (the nodes' bounding rectangles bound every piece) with
// options.prices, and the frame runs the cheapest. Pure: every rank computes the same choice.
struct PlannedCandidate {
  std::string algorithm;   // a registered strategy's name
  std::vector<int> k;      // radix-k's factors (empty for the other algorithms)
  double predicted_s = 0;    // from the end of rendering to the frame assembled, seconds
  double compositing_s = 0;  // ... to the last final region composited (before the gather)
  // As results.csv names it: "direct-send", "binary-swap", "tree", "radix-k 8x4".
  std::string label() const;
};
struct PlannerChoice {
  std::vector<PlannedCandidate> candidates;  // in planner_candidates order
  size_t chosen = 0;                         // the cheapest; the first of equal ones
  const PlannedCandidate& choice() const { return candidates[chosen]; }
};
// The candidates on `nodes` nodes, unpriced: direct-send, binary-swap, tree (when nodes >= 2),
// then radix-k with IceT's rule for each k = 2 .. 8 (radix_k_factors({k}, nodes)) and with
// every non-increasing factorisation of `nodes` into factors 2 .. 8, without repeats and
// without those binary swap is (every factor 2 on the largest power of two).
std::vector<PlannedCandidate> planner_candidates(int nodes);
// Sets the candidate's predicted times; InternalError without options.prices.
void price_candidate(const DirectSendPlan& plan, const DirectSendOptions& options,
                     PlannedCandidate& candidate);
// Every candidate priced and the cheapest chosen (cached per thread for the last plans asked).
const PlannerChoice& plan_compositing(const DirectSendPlan& plan,
                                      const DirectSendOptions& options);

}  // namespace sortlast
