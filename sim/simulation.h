// One simulated frame of the sort-last pipeline (docs/design.md, "Cluster semantics"): per node one
// render actor per core and one communication actor, plus the master, on a SimGrid platform.
//
// Render actors take bricks from their node's front-to-back queue, render each for real against
// the node's shared buffer as it is at that simulated moment, then execute() its counted cost;
// a finished brick is blended, under the node's blend lock, once every brick it depends on is
// blended. With occlusion on, the comm actor runs the real node's exchange loop
// (kernel/cluster/node_frame.h, exchange_while_rendering): it wakes when `threshold` pixels have
// become opaque or after the poll interval, applies the spans that have arrived under the blend
// lock, and scans the shared buffer for new opaque runs and sends them to the nodes behind whose
// bounding rectangle they meet (occlusion@propagation="direct"), or to the next ones along a
// chain or a skip tree that forward them (relay, tree: kernel/cluster/span_exchange.h);
// received spans make pixels opaque, so later rays skip them.
// Every node posts its receives for its tile's fragments at the start of the frame, the master
// for every tile, so transfers start when they are sent and share the links. After rendering,
// each node direct-sends the parts of its bounding rectangle to the tile owners (real float
// pixels, optionally real LZO bytes, charged their real size); owners composite in visibility
// order as fragments arrive, quantize once and send 8-bit RGB tiles to the master. The frame
// time is the simulated clock when the master has every tile.
//
// Several frames follow a camera path. Synchronous: the master tells every node to start frame
// f+1 once frame f is assembled. Pipelined (paper, Fig. 1): a node starts rendering frame f+1
// as soon as it has rendered frame f, its comm actor compositing f meanwhile on the same cores;
// with two frame buffers per node, frame f+1 also waits until frame f-1 is sent.
//
// The configuration's fidelity level (sim/fidelity.h; sim/README.md, "Fidelity levels") may
// change two things: the span exchange is left out when the opacity bound proves that no pixel
// becomes opaque (`fast`), and fragments and tiles travel through per-host link queues
// (sim/transport/flow_queues.h) instead of SimGrid flows past a node count. `full` changes
// nothing.
//
// A process can run one simulation only (SimGrid allows one Engine per process).
#pragma once

#include <string>
#include <vector>

#include "kernel/cluster/direct_send.h"
#include "kernel/render/camera.h"
#include "kernel/render/image.h"
#include "kernel/render/renderer.h"
#include "sim/cost_model.h"
#include "sim/experiment.h"
#include "sim/results.h"
#include "sim/timeline.h"

namespace simgrid::s4u {
class Host;
}  // namespace simgrid::s4u

namespace sortlast::sim {

struct SimulationOutput {
  ResultRow row;          // times, traffic and work; host fields left to the caller
  FloatImage composited;  // the tile owners' float tiles, assembled (before quantization)
  Image8 frame;           // what the master assembled (8-bit RGB)
  // Every frame's phase intervals (sim/timeline.h), frame by frame, then the last frame's
  // critical path (actor Critical), latest segment first.
  std::vector<PhaseInterval> timeline;
};

// The cameras of config.frames: the scene's camera turned by frames.azimuth_increment per frame.
std::vector<Camera> camera_path(const Configuration& config, const VolumeInfo& info);

// `renderer` holds the bricks and tables for config.scene (built by the caller, who may reuse it
// across configurations in forked children); `cameras` are the frames' views, in order (at least
// one). The output's times are those of the last frame, its images the last frame's; latency and
// throughput describe the sequence, traffic and work are summed over every frame.
// `engine_args` are SimGrid options such as "--cfg=network/TCP-gamma:4194304", applied before
// the network model of config.cluster is selected (which therefore wins).
SimulationOutput simulate(const Configuration& config, const Renderer& renderer,
                          const std::vector<Camera>& cameras, const CostModel& cost,
                          const std::vector<std::string>& engine_args = {});

// The compositing planner's prices ("auto"; kernel/cluster/direct_send.h, CompositingPrices):
// latency and bandwidth of a message from the first node's host to the second's (the master's
// with one node) under the configured network model, and the cost model's protocol work at the
// first host's speed. The first form inside a simulation, with its placed hosts; the second for
// the MPI backend, which runs no simulation: it reads the same platform in a forked process
// (SimGrid allows one engine per process), so both backends plan with the same numbers.
CompositingPrices compositing_prices(const std::vector<simgrid::s4u::Host*>& hosts,
                                     const simgrid::s4u::Host& master, const CostModel& cost);
CompositingPrices compositing_prices(const Configuration& config, const CostModel& cost);

// Creates and drops a SimGrid engine with `engine_args`, so that a bad option shows before any
// simulation: SimGrid throws for an unknown key but aborts the process for some bad values, so
// run this in a process of its own that will simulate nothing (SimGrid allows one engine per
// process).
void probe_engine_args(const std::vector<std::string>& engine_args);

}  // namespace sortlast::sim
