#include "kernel/cluster/span_exchange.h"

#include <optional>

#include "kernel/util/error.h"

namespace sortlast {

void send_spans(Communicator& comm, const DirectSendPlan& plan, const std::vector<Span>& spans,
                SpanCounters& counters) {
  if (spans.empty()) return;
  const int node = comm.rank();
  for (size_t i = size_t(plan.rank[size_t(node)]) + 1; i < plan.order.size(); ++i) {
    const int behind = plan.order[i];
    const std::vector<Span> mine = spans_for(spans, plan.bounding[size_t(behind)]);
    if (mine.empty()) continue;  // its footprint misses every span
    std::vector<std::byte> bytes = encode_spans(mine);
    comm.work(ProtocolWork::EncodedBytes, double(bytes.size()));
    ++counters.messages_sent;
    counters.spans_sent += mine.size();
    counters.span_pixels_sent += uint64_t(span_pixels(mine));
    counters.bytes_sent += bytes.size();
    comm.send(behind, kSpanTag, std::move(bytes));
  }
}

namespace {

int64_t apply_span_message(Communicator& comm, const Message& m, TileImage& shared,
                           OcclusionTracker* tracker, SpanCounters& counters) {
  const std::vector<Span> spans = decode_spans(m.payload);
  const int64_t n = apply_spans(shared, spans);
  comm.work(ProtocolWork::AppliedSpanPixels, double(n));
  counters.span_pixels_applied += uint64_t(n);
  if (tracker) tracker->mark_known(spans);
  return n;
}

}  // namespace

int64_t receive_spans(Communicator& comm, TileImage& shared, OcclusionTracker* tracker,
                      SpanCounters& counters) {
  int64_t written = 0;
  while (std::optional<Message> m = comm.try_receive(kSpanTag)) {
    ++counters.messages_received;
    counters.bytes_received += m->payload.size();
    written += apply_span_message(comm, *m, shared, tracker, counters);
  }
  return written;
}

namespace {

// The nodes in front of `node` (ahead) or behind it in visibility order whose bounding rect meets
// its own: the only ones it can exchange spans with, since a span lies inside its sender's rect
// and is clipped to its receiver's.
std::vector<int> partners(const DirectSendPlan& plan, int node, bool ahead) {
  const Rect& mine = plan.bounding.at(size_t(node));
  const size_t at = size_t(plan.rank.at(size_t(node)));
  std::vector<int> found;
  const size_t begin = ahead ? 0 : at + 1, end = ahead ? at : plan.order.size();
  for (size_t i = begin; i < end; ++i)
    if (plan.bounding[size_t(plan.order[i])].overlaps(mine)) found.push_back(plan.order[i]);
  return found;
}

}  // namespace

SpanExchange::SpanExchange(const DirectSendPlan& plan, int node)
    : plan_(plan),
      node_(node),
      behind_(partners(plan, node, false)),
      fronts_left_(int(partners(plan, node, true).size())),
      tracker_(plan.bounding.at(size_t(node))) {}

void SpanExchange::scan_and_send(Communicator& comm, const TileImage& shared,
                                 const RowMask& rows) {
  SL_CHECK(!finished_);
  if (!has_nodes_behind()) return;
  const int64_t scanned = tracker_.pixels_scanned();
  const std::vector<Span> spans = tracker_.scan(shared, rows);
  comm.work(ProtocolWork::ScannedPixels, double(tracker_.pixels_scanned() - scanned));
  send_spans(comm, plan_, spans, counters_);
}

void SpanExchange::finish(Communicator& comm) {
  if (finished_) return;
  finished_ = true;
  for (const int behind : behind_) {
    ++counters_.messages_sent;
    counters_.bytes_sent += kControlBytes;
    comm.send(behind, kSpanTag, {});
  }
}

int64_t SpanExchange::take(Communicator& comm, const Message& message, TileImage* shared) {
  SL_CHECK_EQ(message.tag, int(kSpanTag));
  ++counters_.messages_received;
  counters_.bytes_received += message_bytes(message.payload.size());
  if (message.payload.empty()) {
    SL_CHECK_GT(fronts_left_, 0);
    --fronts_left_;
    return 0;
  }
  if (!shared) return 0;  // rendering is over: the spans can no longer save work
  return apply_span_message(comm, message, *shared, &tracker_, counters_);
}

void drain_spans(Communicator& comm, SpanExchange& spans) {
  while (!spans.fronts_done()) spans.take(comm, comm.receive(kSpanTag), nullptr);
}

bool take_arrived_spans(Communicator& comm, SpanExchange& spans) {
  bool any = false;
  while (!spans.fronts_done()) {
    std::optional<Message> m = comm.try_receive(kSpanTag);
    if (!m) break;
    spans.take(comm, *m, nullptr);
    any = true;
  }
  return any;
}

}  // namespace sortlast
