// The occlusion exchange through a Communicator (kernel/cluster/communicator.h): the spans of
// kernel/cluster/occlusion.h sent to the nodes behind in visibility order, and applied by them.
#pragma once

#include <cstdint>
#include <vector>

#include "kernel/cluster/communicator.h"
#include "kernel/cluster/direct_send.h"
#include "kernel/cluster/occlusion.h"

namespace sortlast {

struct SpanCounters {
  uint64_t messages_sent = 0, spans_sent = 0, span_pixels_sent = 0, bytes_sent = 0;
  uint64_t messages_received = 0, span_pixels_applied = 0, bytes_received = 0;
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
// shared by every backend: scan the shared buffer for new opaque runs and send them to the nodes
// behind; apply the spans of the nodes in front while still rendering; tell the nodes behind
// when no more spans will come, and know when every node in front has said so. Only nodes whose
// bounding rects meet take part in each other's exchange (a span lies inside its sender's rect
// and reaches only receivers whose rect it meets), so the ends of spans number the pairs of
// overlapping rects, not p(p-1)/2. An end of spans
// is an empty kSpanTag message (spans are 12 bytes each, so no span list is empty).
// The caller serialises scan(), take() and the render threads' blending as
// kernel/cluster/occlusion.h requires; the object itself is not thread-safe.
class SpanExchange {
 public:
  SpanExchange(const DirectSendPlan& plan, int node);

  int node() const { return node_; }
  // Nodes behind this one in visibility order whose rect meets its own: without one (the last
  // node, or one whose rect nobody behind shares) it has nobody to tell and never scans.
  bool has_nodes_behind() const { return !behind_.empty(); }
  // Scans the marked columns of the rows `rows` of `shared` (where pixels became opaque since
  // the last scan; reports ScannedPixels, the pixels read) and sends the new runs to the nodes
  // behind.
  void scan_and_send(Communicator& comm, const TileImage& shared, const RowMask& rows);
  // Sends the end of spans to every node behind (once).
  void finish(Communicator& comm);
  // Takes one kSpanTag message: an end of spans, or spans applied to `*shared` when given (the
  // node still renders; AppliedSpanPixels reported) and dropped otherwise. Returns pixels written.
  int64_t take(Communicator& comm, const Message& message, TileImage* shared);
  // Every node in front has sent its end of spans.
  bool fronts_done() const { return fronts_left_ == 0; }
  // Nobody in front and nobody behind (a lone node): there is nothing to exchange, so its
  // communication thread need not watch the render threads at all.
  bool alone() const { return !has_nodes_behind() && fronts_done(); }

  const SpanCounters& counters() const { return counters_; }
  const OcclusionTracker& tracker() const { return tracker_; }

 private:
  const DirectSendPlan& plan_;
  int node_;
  std::vector<int> behind_;  // the nodes behind whose rect meets this node's, front to back
  int fronts_left_;          // nodes in front whose rect meets this one's, not yet ended
  bool finished_ = false;
  OcclusionTracker tracker_;
  SpanCounters counters_;
};

// Takes the span messages that have arrived once rendering is over (they only end the
// exchange), without waiting; true if there was one. Compositing takes them between its polls.
bool take_arrived_spans(Communicator& comm, SpanExchange& spans);

// Waits for the remaining span messages until every node in front has ended its spans.
void drain_spans(Communicator& comm, SpanExchange& spans);

}  // namespace sortlast
