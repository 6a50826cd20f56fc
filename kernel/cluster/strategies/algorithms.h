// The scheduled strategies (scheduled_rounds.h), one file each, registered in registry.cpp:
//   binary-swap (binary_swap.cpp), radix-k (radix_k.cpp), tree (tree.cpp).
// Non-power-of-two node counts (README.md, "Node counts"): binary swap and radix-k first fold
// the nodes into as many contiguous groups of the visibility order as their rounds take; the
// tree needs no folding.
#pragma once

#include <vector>

#include "kernel/cluster/strategies/registry.h"
#include "kernel/cluster/strategies/scheduled_rounds.h"

namespace sortlast {

const CompositingStrategy& binary_swap_strategy();
const CompositingStrategy& radix_k_strategy();
const CompositingStrategy& tree_strategy();

// Radix-k rounds over the virtual ranks 0 .. prod(factors) - 1 (the fold's group leaders),
// after the fold of the others (add_fold_round); binary swap is this with every factor 2.
std::vector<NodeSchedule> radix_k_schedule_with(const DirectSendPlan& plan,
                                                const std::vector<int>& factors);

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

}  // namespace sortlast
