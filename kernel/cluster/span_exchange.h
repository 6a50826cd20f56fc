// The occlusion exchange through a Communicator (kernel/cluster/communicator.h): the spans of
// kernel/cluster/occlusion.h sent to the nodes behind in visibility order, and applied by them;
// directly, or relayed along a chain or a skip chain (docs/design.md, "Cluster semantics").
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "kernel/cluster/communicator.h"
#include "kernel/cluster/direct_send.h"
#include "kernel/cluster/occlusion.h"

namespace sortlast {

// How spans reach the nodes behind (occlusion@propagation). `Direct`: a node sends its own
// spans to every node behind whose rect they meet. `Relay`: to the next node in visibility
// order only, which forwards what it learns to the next, and so on. `Tree`: to the next node and
// to one farther (propagation_targets), so every node behind is a few hops away.
enum class SpanPropagation { Direct, Relay, Tree };
inline constexpr SpanPropagation kDefaultPropagation = SpanPropagation::Direct;
const char* to_string(SpanPropagation p);
// "direct", "relay" or "tree"; InternalError otherwise (the experiment parser checks names).
SpanPropagation parse_propagation(const std::string& name);
// The names, in the enum's order.
std::vector<std::string> propagation_names();

// The visibility ranks (positions in plan.order) that the node at `rank` of `nodes` sends to,
// increasing: Direct every rank behind, Relay rank + 1, Tree rank + 1 and the jump
// rank + 2 * lowbit(rank + 1) (lowbit: the lowest set bit), where that is behind the last node
// it is left out. Every rank behind is reachable from every rank along these edges.
std::vector<int> propagation_targets(SpanPropagation p, int rank, int nodes);

// Messages count span lists and ends of spans; the forwarded counts are the part of the sent
// ones that the node learnt from a node in front (always 0 for Direct).
struct SpanCounters {
  uint64_t messages_sent = 0, spans_sent = 0, span_pixels_sent = 0, bytes_sent = 0;
  uint64_t messages_received = 0, span_pixels_applied = 0, bytes_received = 0;
  uint64_t spans_forwarded = 0, span_pixels_forwarded = 0;
  // Dark spans (level of detail; kernel/cluster/occlusion.h): pixels sent, and flags set by
  // them in a node still rendering. Their spans and bytes are in the counts above.
  uint64_t dark_span_pixels_sent = 0, dark_span_pixels_applied = 0;
};

// Node comm.rank(): sends `spans` (from OcclusionTracker::scan), clipped to each receiver's
// bounding rect, to every node behind it in visibility order whose rect they meet.
void send_spans(Communicator& comm, const DirectSendPlan& plan, const std::vector<Span>& spans,
                SpanCounters& counters);
// Applies every span message that has arrived to `shared` (and marks them known to `tracker`, if
// given, so they are not forwarded); never waits. Returns the pixels written.
int64_t receive_spans(Communicator& comm, TileImage& shared, OcclusionTracker* tracker,
                      SpanCounters& counters);

// One node's side of the occlusion exchange for one frame (docs/design.md, "Cluster semantics"),
// shared by every backend: scan the shared buffer for new opaque runs and send them to the
// node's targets (propagation_targets); apply the spans of the senders in front while still
// rendering and, relaying, pass on what they taught it; tell the targets when no more spans will
// come, and know when every sender has said so. An end of spans is an empty kSpanTag message
// (spans are 12 bytes each, so no span list is empty). Direct ends once rendering is over; a
// relay only once every sender has ended too, as it may have spans of theirs to forward.
// The caller serialises scan(), take() and the render threads' blending as
// kernel/cluster/occlusion.h requires; the object itself is not thread-safe. `plan` must
// outlive the object.
class SpanExchange {
 public:
  // `dark_t` >= 0 (the level of detail's bound, RenderParams::lod_transmittance()): also scan
  // for dark pixels and send them as dark spans. Direct propagation only: a relay forwards
  // opaque spans alone, so there each node's rays know only their own node's dark pixels.
  SpanExchange(const DirectSendPlan& plan, int node,
               SpanPropagation propagation = kDefaultPropagation, float dark_t = -1.0f);

  int node() const { return node_; }
  SpanPropagation propagation() const { return propagation_; }
  // Nodes this one sends to (Direct: the nodes behind whose rect meets its own): without one it
  // has nobody to tell and never scans.
  bool has_nodes_behind() const;
  // Nodes in front that send to this one (Direct: those whose rect meets its own).
  int senders() const { return senders_; }
  // Scans the marked columns of the rows `rows` of `shared` (where pixels became opaque since
  // the last scan; reports ScannedPixels, the pixels read) and sends the new runs, with the
  // spans waiting to be forwarded, to the targets.
  void scan_and_send(Communicator& comm, const TileImage& shared, const RowMask& rows);
  // Sends the spans waiting to be forwarded (relays only; nothing otherwise).
  void forward(Communicator& comm);
  // Rendering is over: sends the end of spans to every target (once), at once for Direct,
  // else as soon as every sender has ended.
  void finish(Communicator& comm);
  // Takes one kSpanTag message: an end of spans, or spans applied to `*shared` when given (the
  // node still renders; AppliedSpanPixels reported) and otherwise dropped, or, relaying,
  // forwarded at once. A relay keeps the spans new to it for forward() while rendering. Returns
  // pixels written.
  // Dark spans set flags in `*dark` when it is given with `shared`.
  int64_t take(Communicator& comm, const Message& message, TileImage* shared,
               PixelFlags* dark = nullptr);
  // Every sender has sent its end of spans.
  bool fronts_done() const { return fronts_left_ == 0; }
  // Nobody in front and nobody behind (a lone node): there is nothing to exchange, so its
  // communication thread need not watch the render threads at all.
  bool alone() const { return !has_nodes_behind() && fronts_done(); }

  const SpanCounters& counters() const { return counters_; }
  const OcclusionTracker& tracker() const { return tracker_; }

 private:
  bool relays() const { return propagation_ != SpanPropagation::Direct; }
  // f(target node, the rect its spans are clipped to) for every target, front to back.
  template <typename F>
  void each_target(F&& f) const;
  void send(Communicator& comm, const std::vector<Span>& own, const std::vector<Span>& dark = {});
  void send_ends(Communicator& comm);

  const DirectSendPlan& plan_;
  int node_;
  SpanPropagation propagation_;
  int rank_;                      // this node's place in the visibility order
  // A relay's targets (nodes, front to back) and what each and the nodes it reaches cover;
  // empty for Direct, whose targets are every node behind, each clipped to its own rect.
  std::vector<int> targets_;
  std::vector<Rect> reach_;
  int direct_targets_ = 0;  // Direct: nodes behind whose rect meets this one's
  int senders_;
  int fronts_left_;
  bool render_over_ = false, finished_ = false;
  OcclusionTracker tracker_;
  std::optional<OcclusionTracker> dark_tracker_;  // with dark spans
  std::vector<Span> pending_;     // received, new to this node, not forwarded yet
  SpanCounters counters_;
};

// Takes the span messages that have arrived once rendering is over (they only end the
// exchange), without waiting; true if there was one. Compositing takes them between its polls.
bool take_arrived_spans(Communicator& comm, SpanExchange& spans);

// Waits for the remaining span messages until every node in front has ended its spans.
void drain_spans(Communicator& comm, SpanExchange& spans);

}  // namespace sortlast
