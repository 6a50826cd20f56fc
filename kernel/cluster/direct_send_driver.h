// Direct send through a Communicator (kernel/cluster/communicator.h): the steps of
// kernel/cluster/direct_send.h's plan as messages. Registered as the compositing strategy
// "direct-send" (kernel/cluster/strategies/registry.h).
#pragma once

#include <optional>

#include "kernel/cluster/communicator.h"
#include "kernel/cluster/direct_send.h"
#include "kernel/cluster/span_exchange.h"
#include "kernel/cluster/strategies/registry.h"

namespace sortlast {

// Communicator rank r < plan.node_count() is node r; the master may be one of them or an extra
// rank. The steps are separate so a driver can interleave ranks (Stepped loopback) or charge time
// between them (simulator); run_direct_send chains them for one rank.

// Tile owner: posts a receive for the fragment of every sender of `tile` (at most the raw size of
// its rect: LZO falls back to raw when it does not pay). Call before any of them can be sent.
void post_fragment_receives(Communicator& comm, const TileCompositor& tile,
                            const DirectSendOptions& options);
// Master: posts a receive for every non-empty tile of `plan` (tile owner i is rank i).
void post_tile_receives(Communicator& comm, const DirectSendPlan& plan);
// Encodes `fragment` as `options` say and sends it to `dest` (kFragmentTag), reporting the
// encoding's work and counting it in `counters`. Every strategy sends its pixels this way.
void send_fragment(Communicator& comm, int dest, const Fragment& fragment,
                   const DirectSendOptions& options, DirectSendCounters& counters);
// Decodes a received kFragmentTag message (its sender checked), reporting the decoding's work
// and counting it in `counters`.
Fragment receive_fragment(Communicator& comm, const Message& m, DirectSendCounters& counters);
// Node comm.rank(): encodes its fragments and sends each to its tile owner.
void send_fragments(Communicator& comm, const DirectSendPlan& plan, const TileImage& shared,
                    const DirectSendOptions& options, DirectSendCounters& counters);
// Tile owner: feeds the fragments that have arrived to `tile` without waiting; true once the
// tile is complete.
bool receive_available_fragments(Communicator& comm, TileCompositor& tile,
                                 DirectSendCounters& counters);
// Tile owner: waits for the remaining fragments of `tile`, in the order they arrive.
void receive_fragments(Communicator& comm, TileCompositor& tile, DirectSendCounters& counters);
// Tile owner after rendering: takes its posted fragments as they arrive, and meanwhile the span
// messages still coming (rendering is over: they only end the exchange), idling between polls
// as the transport does (Communicator::await).
void receive_tile_fragments(Communicator& comm, TileCompositor& tile, SpanExchange* spans,
                            DirectSendCounters& counters);
// Tile owner: quantizes its complete tile and sends it to the master (nothing for an empty tile).
void send_tile(Communicator& comm, const TileCompositor& tile, const DirectSendOptions& options,
               DirectSendCounters& counters);
// Master: waits for every non-empty tile (posted for by post_tile_receives) and returns the frame.
Image8 assemble_frame(Communicator& comm, const DirectSendPlan& plan,
                      DirectSendCounters& counters);

struct DirectSendResult {
  TileImage tile;                // this node's composited float tile (empty for a non-node rank)
  std::optional<Image8> frame;   // on the master only
  DirectSendCounters counters;
};

// The whole direct-send stage for comm.rank(), blocking: send fragments, composite the own tile,
// send it to the master, and on the master assemble the frame. `shared` is the node's rendered
// shared buffer (null for a rank that is not a node). Needs every rank running concurrently
// (Threaded loopback, simulator actors, MPI processes).
DirectSendResult run_direct_send(Communicator& comm, const DirectSendPlan& plan,
                                 const TileImage* shared, const DirectSendOptions& options);

// The strategy "direct-send" (kernel/cluster/strategies/registry.h): a node's NodeCompositing
// posts its fragment receives when made; run() is send_fragments, receive_tile_fragments and
// send_tile, with the hook before each; the master posts with post_tile_receives and assembles
// with assemble_frame.
const CompositingStrategy& direct_send_strategy();

}  // namespace sortlast
