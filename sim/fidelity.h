// Fidelity levels of the simulator (`sortlast run --fidelity`, <simulation fidelity=...>): each
// level is a fixed set of modelling choices, documented with what each can cost in sim/README.md
// ("Fidelity levels"). `full` is the model as it was before the levels existed; `balanced`
// (the default) queues the compositing transfers from 256 nodes on; `fast` also skips span
// exchange proven useless and queues from 2 nodes.
#pragma once

#include <string>
#include <string_view>

#include "kernel/util/error.h"

namespace sortlast::sim {

enum class Fidelity { Full, Balanced, Fast };
inline constexpr Fidelity kDefaultFidelity = Fidelity::Balanced;
// Where `balanced` starts queueing the compositing transfers (FidelityChoices): SimGrid's
// flow sharing grows quadratically in the fragments, and on the 1024-node paper cluster it
// costs about as much host time as the bricks' rendering at 128 nodes (2.5 s for the 256^3
// head, both ways) but 6x more at 256 (16 s against 2.9 s), where the queues miss the frame
// time by 0.8 % (sim/README.md, "Fidelity levels"). Below, the flows are cheap and exact.
inline constexpr int kBalancedAggregateFrom = 256;

std::string to_string(Fidelity f);  // "full", "balanced", "fast"
// Accepts "full", "balanced", "fast"; UserError at `where` otherwise.
Fidelity parse_fidelity(std::string_view name, const SourceLocation& where = {});

struct FidelityChoices {
  // Skip the span exchange (no comm-actor polling, no end-of-spans messages) and band-level
  // timing when the opacity bound (kernel/render/opacity_bound.h) proves that no pixel can
  // become opaque: then no span can ever be sent, and every band renders as the whole brick.
  bool skip_unneeded_spans = false;
  // Band-level timing only on nodes with a node in front in visibility order: spans come from
  // the nodes in front, so the first node's bricks render the same pixels whole, for the same
  // counted work, in fewer simulation calls. Not exact: the first node's pixels then become
  // opaque a brick at a time rather than a band at a time, so its spans leave later.
  bool bands_only_with_fronts = false;
  // From this many nodes on, fragments and tiles (the posted-receive transfers) are priced by
  // per-host uplink and downlink queues at the platform's latency and bandwidth, and span
  // messages by their latency and bytes (sim/transport/flow_queues.h) instead of one SimGrid
  // flow each; 0 = never.
  int aggregate_flows_from_nodes = 0;
  // With the queues: a node's run of fragment sends is charged as one execution, each fragment
  // booked when its own encoding would end (SimGridCommunicator::merge_send_runs), instead of
  // one execution per fragment. Not exact: the run's fragments take their turns on the queues
  // before the fragments other nodes send meanwhile, and leave early if the node's cores are
  // shared (pipelined frames): up to 3 % of the frame (sim/README.md), so `fast` only.
  bool merge_send_runs = false;
  // With the queues, one rank per host and frames one at a time: a tile owner's wait for a
  // fragment known to come and the work that follows are one sleep instead of a wait and an
  // execution (SimGridCommunicator::receiving_alone). Exact: nothing else computes on the host
  // then, and a fragment booked later cannot arrive before the one awaited.
  bool look_ahead_alone = false;
};

FidelityChoices fidelity_choices(Fidelity f);

}  // namespace sortlast::sim
