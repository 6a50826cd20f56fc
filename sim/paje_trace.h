// A configuration's simulated timeline (sim/timeline.h) as a Paje trace, for the trace viewers
// HPC people use (pajeng's pj_dump and pajeng, ViTE, Paje): one container per node (and the
// master), one per actor inside it (node-<i>/render-<core>, node-<i>/comm, master/master), and
// two state types on each actor: "category" — render, span_exchange, compositing or gather —
// and "phase", the timeline's own phase (scan, composite, wait_tiles, ...). Times are simulated
// seconds.
//
// Why not SimGrid's own tracing: Debian's SimGrid 3.32 aborts a simulation traced with
// tracing/categorized, tracing/platform or tracing/actor on the split-duplex cluster links that
// every platform in platforms/ uses ("container with name render_link_0_DOWN not found").
#pragma once

#include <string>
#include <vector>

#include "sim/timeline.h"

namespace sortlast::sim {

// The category of an actor's phase; "" for the critical path's own segments (not an actor's).
const char* trace_category(Phase phase);

// The trace as text: the event definitions, the containers, then every state change in time
// order. The critical path's intervals (ActorKind::Critical) are left out.
std::string paje_trace_text(const std::vector<PhaseInterval>& intervals);

// Writes paje_trace_text to `path` (temporary file, then renamed).
void write_paje_trace(const std::string& path, const std::vector<PhaseInterval>& intervals);

}  // namespace sortlast::sim
