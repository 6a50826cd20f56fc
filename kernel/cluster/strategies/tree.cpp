// Binary tree reduction: in round r (step s = 2^r) the node at visibility position v with
// v mod 2s == s sends its whole image (tight) to position v - s, which composites it behind its
// own; after ceil(log2 p) rounds position 0 holds the frame and sends all of it to the master.
// Every node count works as is: a position without a partner in a round just keeps its image.
#include "kernel/cluster/strategies/algorithms.h"

namespace sortlast {

std::vector<NodeSchedule> tree_schedule_of(const DirectSendPlan& plan) {
  const int p = plan.node_count();
  const Rect full{0, 0, plan.width, plan.height};
  std::vector<NodeSchedule> schedule(static_cast<size_t>(p));
  for (int step = 1; step < p; step *= 2)
    for (int v = 0; v < p; ++v) {
      Round round;
      const int node = plan.order[size_t(v)];
      if (v % (2 * step) == 0) {
        round.keep = full;
        round.parts.push_back({node, full});
        if (v + step < p) round.parts.push_back({plan.order[size_t(v + step)], full});
      } else if (v % (2 * step) == step) {
        round.sends.push_back({plan.order[size_t(v - step)], full});
      }  // else: sent its image in an earlier round
      schedule[size_t(node)].rounds.push_back(round);
    }
  schedule[size_t(plan.order[0])].final_region = full;
  return schedule;
}

namespace {

std::vector<NodeSchedule> tree_schedule(const DirectSendPlan& plan,
                                        const DirectSendOptions& /*options*/) {
  return tree_schedule_of(plan);
}

}  // namespace

const CompositingStrategy& tree_strategy() {
  static const CompositingStrategy strategy = scheduled_strategy<&tree_schedule>("tree");
  return strategy;
}

}  // namespace sortlast
