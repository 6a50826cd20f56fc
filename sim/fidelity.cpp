#include "sim/fidelity.h"

namespace sortlast::sim {

std::string to_string(Fidelity f) {
  switch (f) {
    case Fidelity::Full:
      return "full";
    case Fidelity::Balanced:
      return "balanced";
    case Fidelity::Fast:
      return "fast";
  }
  throw InternalError("unknown Fidelity " + std::to_string(int(f)));
}

Fidelity parse_fidelity(std::string_view name, const SourceLocation& where) {
  if (name == "full") return Fidelity::Full;
  if (name == "balanced") return Fidelity::Balanced;
  if (name == "fast") return Fidelity::Fast;
  throw UserError(where, "unknown fidelity '" + std::string(name) +
                             "' (expected full, balanced or fast)");
}

FidelityChoices fidelity_choices(Fidelity f) {
  FidelityChoices c;
  switch (f) {
    case Fidelity::Full:
      break;
    case Fidelity::Balanced:
      // Not the span skip: what full charges for the polls it saves is a few per cent of
      // the frame (sim/README.md), more than balanced may miss, for little host time.
      // Not the merged sends either: they change the order in which the queues book the
      // links, by up to 3 % of the frame (sim/README.md).
      c.aggregate_flows_from_nodes = kBalancedAggregateFrom;
      c.look_ahead_alone = true;
      break;
    case Fidelity::Fast:
      c.skip_unneeded_spans = true;
      c.bands_only_with_fronts = true;
      c.aggregate_flows_from_nodes = 2;
      c.merge_send_runs = true;
      c.look_ahead_alone = true;
      break;
  }
  return c;
}

}  // namespace sortlast::sim
