// Compositing strategies by name: how the nodes' rendered buffers become one frame. Every driver
// of a frame, the simulator's actors (sim/simulation.cpp) and a real node's frame
// (kernel/cluster/node_frame.h, on MPI ranks and loopback threads), looks its strategy up here
// by the name the experiment gives (compositing@algorithm, default "direct-send") and composites
// through this interface only: a new strategy is one line in registry.cpp's table and then runs
// on every transport. Registered: "direct-send" (kernel/cluster/direct_send_driver.h),
// "binary-swap", "radix-k" and "tree" (this folder, on the rounds of scheduled_rounds.h).
//
// What every strategy is given: the frame's plan (kernel/cluster/direct_send.h: the screen
// tiles, the nodes' bounding rectangles, their visibility order, the opacity snapping), a
// Communicator on which node i is rank i, and the options (encoding, pixel format, the rank of
// the master that assembles the frame).
#pragma once

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "kernel/cluster/communicator.h"
#include "kernel/cluster/direct_send.h"
#include "kernel/render/image.h"
#include "kernel/util/error.h"

namespace sortlast {

class SpanExchange;

// The points between a node's compositing steps where its driver may act: the simulator names
// its timeline phases there and waits for the fragments to leave; a real node notes the time
// its tile was done.
enum class CompositingStep {
  SendFragments,     // next: send the node's rendered pixels
  ReceiveFragments,  // next: receive and composite the pixels the node owns
  TileComplete,      // the node's pixels are composited; next: send them to the master
};
using CompositingHook = std::function<void(CompositingStep)>;

// One node's compositing of one frame. Made at the start of the frame, before the node renders:
// making it posts the node's receives, so that nodes done early send to a receiver that is
// ready and their transfers overlap the rendering of the others.
class NodeCompositing {
 public:
  virtual ~NodeCompositing() = default;
  // Once the node has rendered `shared` (its bounding rectangle): sends its pixels (then
  // releases `shared`: it is left empty), composites the pixels the node owns, taking the span
  // messages that still arrive when `spans` is given (they only end the exchange now), and
  // sends them to the master. Calls `hook` (if any) at each CompositingStep. Returns without
  // waiting for its messages to leave (Communicator::wait_sent).
  virtual void run(Communicator& comm, TileImage& shared, SpanExchange* spans,
                   const CompositingHook& hook, DirectSendCounters& counters) = 0;
  // The node's composited float pixels (premultiplied colour, T), final after run(); an empty
  // rectangle when the node owns no pixels.
  virtual const TileImage& image() const = 0;
};

struct CompositingStrategy {
  std::string name;  // as experiments give it (compositing@algorithm)
  // Frame start, node comm.rank() (< plan.node_count()). The plan outlives the result.
  std::unique_ptr<NodeCompositing> (*begin_node)(Communicator& comm, const DirectSendPlan& plan,
                                                 const DirectSendOptions& options);
  // Frame start, the master (rank options.master): posts its receives for the frame's pieces
  // (which node sends which piece may depend on the options, e.g. radix-k's factors).
  void (*begin_master)(Communicator& comm, const DirectSendPlan& plan,
                       const DirectSendOptions& options);
  // The master: waits for every piece and returns the 8-bit frame (3 channels).
  Image8 (*assemble)(Communicator& comm, const DirectSendPlan& plan,
                     const DirectSendOptions& options, DirectSendCounters& counters);
};

inline constexpr const char* kDefaultCompositing = "direct-send";

// The strategy registered as `name`; an unknown name is a UserError at `where` naming the
// registered ones.
const CompositingStrategy& compositing_strategy(const std::string& name,
                                                const SourceLocation& where);
// The registered names, in the table's order.
std::vector<std::string> compositing_strategy_names();

}  // namespace sortlast
