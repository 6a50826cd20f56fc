// Radix-k (Peterka et al., SC 2009; IceT's default strategy): in round i the virtual ranks
// form groups of k_i whose members hold the same region; each splits it into k_i pieces, keeps
// one and sends every other member the piece that member keeps: direct send within the group.
// After all rounds each virtual rank holds 1 / prod(k) of the screen, composited over every
// node. Virtual rank v's digits in the mixed radix (k_1, k_2, ...) pick its group and piece.
#include <numeric>
#include <string>

#include "kernel/cluster/strategies/algorithms.h"
#include "kernel/util/error.h"

namespace sortlast {

std::vector<NodeSchedule> radix_k_schedule_with(const DirectSendPlan& plan,
                                                const std::vector<int>& factors) {
  const int p = plan.node_count();
  int q = 1;
  for (int k : factors) {
    SL_CHECK_GE(k, 2);
    q *= k;
  }
  SL_CHECK_LE(q, p);
  std::vector<NodeSchedule> schedule(static_cast<size_t>(p));
  add_fold_round(plan, q, schedule);
  // vnode[v]: the node of virtual rank v, the leader of fold group v; virtual ranks keep the
  // visibility order, so a group's members are front to back in their digit.
  std::vector<int> vnode;
  for (int pos : fold_leaders(p, q)) vnode.push_back(plan.order[size_t(pos)]);
  std::vector<Rect> region(size_t(q), Rect{0, 0, plan.width, plan.height});
  std::vector<bool> active(size_t(p), false);
  for (int node : vnode) active[size_t(node)] = true;
  int stride = 1;
  for (int k : factors) {
    for (int v = 0; v < q; ++v) {
      const int digit = (v / stride) % k, base = v - digit * stride;
      const std::vector<Rect> pieces = split_region(region[size_t(v)], k);
      Round round;
      for (int u = 0; u < k; ++u) {
        const int member = vnode[size_t(base + u * stride)];
        round.parts.push_back({member, pieces[size_t(digit)]});
        if (u != digit) round.sends.push_back({member, pieces[size_t(u)]});
      }
      round.keep = pieces[size_t(digit)];
      schedule[size_t(vnode[size_t(v)])].rounds.push_back(round);
    }
    for (int v = 0; v < q; ++v) {
      const int digit = (v / stride) % k;
      region[size_t(v)] = split_region(region[size_t(v)], k)[size_t(digit)];
    }
    for (int node = 0; node < p; ++node)
      if (!active[size_t(node)]) schedule[size_t(node)].rounds.push_back(Round{});  // folded
    stride *= k;
  }
  for (int v = 0; v < q; ++v) schedule[size_t(vnode[size_t(v)])].final_region = region[size_t(v)];
  return schedule;
}

std::vector<int> radix_k_factors(const std::vector<int>& k, int nodes) {
  SL_CHECK_GE(nodes, 1);
  for (int f : k) SL_CHECK_GE(f, 2);
  if (k.size() > 1) {
    SL_CHECK_LE(std::accumulate(k.begin(), k.end(), int64_t(1), std::multiplies<>()),
                int64_t(nodes));
    return k;
  }
  const int64_t each = k.empty() ? kDefaultRadixK : k[0];
  std::vector<int> factors;
  int64_t product = 1;
  while (product * each <= nodes) {
    factors.push_back(int(each));
    product *= each;
  }
  if (nodes / product >= 2) factors.push_back(int(nodes / product));
  return factors;
}

void check_radix_k(const std::vector<int>& k, int nodes, const SourceLocation& where) {
  int64_t product = 1;
  for (int f : k) {
    if (f < 2)
      throw UserError(where, "radix-k factor " + std::to_string(f) + " is below 2");
    product *= f;
  }
  if (k.size() > 1 && product > nodes)
    throw UserError(where, "the radix-k factors' product " + std::to_string(product) +
                               " exceeds the node count " + std::to_string(nodes) +
                               " (give one value to have it repeated as far as it goes)");
}

namespace {

std::vector<NodeSchedule> radix_k_schedule(const DirectSendPlan& plan,
                                           const DirectSendOptions& options) {
  return radix_k_schedule_with(plan, radix_k_factors(options.radix_k, plan.node_count()));
}

}  // namespace

const CompositingStrategy& radix_k_strategy() {
  static const CompositingStrategy strategy = scheduled_strategy<&radix_k_schedule>("radix-k");
  return strategy;
}

}  // namespace sortlast
