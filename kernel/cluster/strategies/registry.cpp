#include "kernel/cluster/strategies/registry.h"

#include "kernel/cluster/direct_send_driver.h"
#include "kernel/cluster/strategies/algorithms.h"

namespace sortlast {

namespace {

// The registered strategies, one line each; the first is the default (kDefaultCompositing).
const std::vector<const CompositingStrategy*>& strategies() {
  static const std::vector<const CompositingStrategy*> table = {
      &direct_send_strategy(),
      &binary_swap_strategy(),
      &radix_k_strategy(),
      &tree_strategy(),
      &auto_strategy(),
  };
  return table;
}

}  // namespace

const CompositingStrategy& compositing_strategy(const std::string& name,
                                                const SourceLocation& where) {
  for (const CompositingStrategy* s : strategies())
    if (s->name == name) return *s;
  std::string known;
  for (const std::string& n : compositing_strategy_names())
    known += (known.empty() ? "" : ", ") + n;
  throw UserError(where, "unknown compositing algorithm '" + name + "' (known: " + known + ")");
}

std::vector<std::string> compositing_strategy_names() {
  std::vector<std::string> names;
  for (const CompositingStrategy* s : strategies()) names.push_back(s->name);
  return names;
}

}  // namespace sortlast
