// Binary swap (Ma et al., 1994): log2(q) rounds in which pairs of nodes holding the same region
// split it in two, keep one half and swap the other, the pair's front node compositing in
// front. It is radix-k with every factor 2 on the largest power of two q <= p nodes; the other
// p - q nodes first fold into their neighbours in visibility order (algorithms.h).
#include "kernel/cluster/strategies/algorithms.h"

namespace sortlast {

namespace {

std::vector<NodeSchedule> binary_swap_schedule(const DirectSendPlan& plan,
                                               const DirectSendOptions& /*options*/) {
  std::vector<int> factors;
  for (int q = 2; q <= plan.node_count(); q *= 2) factors.push_back(2);
  return radix_k_schedule_with(plan, factors);
}

}  // namespace

const CompositingStrategy& binary_swap_strategy() {
  static const CompositingStrategy strategy =
      scheduled_strategy<&binary_swap_schedule>("binary-swap");
  return strategy;
}

}  // namespace sortlast
