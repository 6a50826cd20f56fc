#include "kernel/cluster/span_exchange.h"

#include <optional>

#include "kernel/util/error.h"

namespace sortlast {

const char* to_string(SpanPropagation p) {
  switch (p) {
    case SpanPropagation::Direct: return "direct";
    case SpanPropagation::Relay: return "relay";
    case SpanPropagation::Tree: return "tree";
  }
  throw InternalError("unknown span propagation " + std::to_string(int(p)));
}

std::vector<std::string> propagation_names() { return {"direct", "relay", "tree"}; }

SpanPropagation parse_propagation(const std::string& name) {
  for (SpanPropagation p : {SpanPropagation::Direct, SpanPropagation::Relay, SpanPropagation::Tree})
    if (name == to_string(p)) return p;
  throw InternalError("unknown span propagation '" + name + "'");
}

namespace {

// The tree's second target of `rank`: 2 * lowbit(rank + 1) behind it, never the next rank.
int tree_jump(int rank) {
  const int n = rank + 1;
  return rank + 2 * (n & -n);
}

}  // namespace

std::vector<int> propagation_targets(SpanPropagation p, int rank, int nodes) {
  SL_CHECK_GE(rank, 0);
  SL_CHECK_LT(rank, nodes);
  std::vector<int> out;
  if (p == SpanPropagation::Direct) {
    for (int r = rank + 1; r < nodes; ++r) out.push_back(r);
    return out;
  }
  if (rank + 1 < nodes) out.push_back(rank + 1);
  const int jump = tree_jump(rank);
  if (p == SpanPropagation::Tree && jump < nodes) out.push_back(jump);
  return out;
}

namespace {

// Encodes `spans` and `dark` (not both empty) and sends them to `target` as one span message,
// counted.
void send_span_message(Communicator& comm, int target, const std::vector<Span>& spans,
                       SpanCounters& counters, const std::vector<Span>& dark = {}) {
  std::vector<std::byte> bytes = encode_spans(spans, dark);
  comm.work(ProtocolWork::EncodedBytes, double(bytes.size()));
  ++counters.messages_sent;
  counters.spans_sent += spans.size() + dark.size();
  counters.span_pixels_sent += uint64_t(span_pixels(spans));
  counters.dark_span_pixels_sent += uint64_t(span_pixels(dark));
  counters.bytes_sent += bytes.size();
  comm.send(target, kSpanTag, std::move(bytes));
}

}  // namespace

void send_spans(Communicator& comm, const DirectSendPlan& plan, const std::vector<Span>& spans,
                SpanCounters& counters) {
  if (spans.empty()) return;
  const int node = comm.rank();
  for (size_t i = size_t(plan.rank[size_t(node)]) + 1; i < plan.order.size(); ++i) {
    const int behind = plan.order[i];
    const std::vector<Span> mine = spans_for(spans, plan.bounding[size_t(behind)]);
    if (!mine.empty()) send_span_message(comm, behind, mine, counters);  // else it misses all
  }
}

namespace {

int64_t apply_span_message(Communicator& comm, const Message& m, TileImage& shared,
                           OcclusionTracker* tracker, SpanCounters& counters,
                           PixelFlags* dark = nullptr) {
  const SpanLists spans = decode_span_lists(m.payload);
  const int64_t n = apply_spans(shared, spans.opaque);
  int64_t flagged = 0;
  if (dark) {
    flagged = apply_dark_spans(*dark, spans.dark);
    counters.dark_span_pixels_applied += uint64_t(flagged);
  }
  comm.work(ProtocolWork::AppliedSpanPixels, double(n + flagged));
  counters.span_pixels_applied += uint64_t(n);
  if (tracker) tracker->mark_known(spans.opaque);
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

// suffix[r]: the union of the bounding rects of the nodes at ranks r and behind.
std::vector<Rect> suffix_rects(const DirectSendPlan& plan) {
  std::vector<Rect> suffix(plan.order.size() + 1);
  for (size_t r = plan.order.size(); r-- > 0;)
    suffix[r] = suffix[r + 1].unite(plan.bounding[size_t(plan.order[r])]);
  return suffix;
}

// Direct: the nodes at ranks [begin, end) whose bounding rect meets `node`'s, the only ones it
// can exchange spans with (a span lies inside its sender's rect and is clipped to its
// receiver's). Ends of spans go only between them, so they number the pairs of overlapping
// rects rather than p(p-1)/2.
int count_overlapping(const DirectSendPlan& plan, int node, size_t begin, size_t end) {
  const Rect& mine = plan.bounding.at(size_t(node));
  int n = 0;
  for (size_t r = begin; r < end; ++r) n += plan.bounding[size_t(plan.order[r])].overlaps(mine);
  return n;
}

// The nodes in front that send to `node` (propagation_targets; Direct: those whose rect meets
// its own).
int count_senders(const DirectSendPlan& plan, int node, SpanPropagation p) {
  const int rank = plan.rank.at(size_t(node));
  if (p == SpanPropagation::Direct) return count_overlapping(plan, node, 0, size_t(rank));
  int n = rank > 0 ? 1 : 0;
  if (p == SpanPropagation::Tree)
    for (int r = 0; r + 1 < rank; ++r) n += tree_jump(r) == rank;
  return n;
}

// A relay remembers everything that it or the nodes it reaches may need (the rects at its rank
// and behind); a direct sender only its own rect.
OcclusionTracker make_tracker(const DirectSendPlan& plan, int node, SpanPropagation p) {
  const Rect& own = plan.bounding.at(size_t(node));
  if (p == SpanPropagation::Direct) return OcclusionTracker(own);
  Rect known;
  for (size_t r = size_t(plan.rank[size_t(node)]); r < plan.order.size(); ++r)
    known = known.unite(plan.bounding[size_t(plan.order[r])]);
  return OcclusionTracker(own, known);
}

}  // namespace

SpanExchange::SpanExchange(const DirectSendPlan& plan, int node, SpanPropagation propagation,
                           float dark_t)
    : plan_(plan),
      node_(node),
      propagation_(propagation),
      rank_(plan.rank.at(size_t(node))),
      senders_(count_senders(plan, node, propagation)),
      fronts_left_(senders_),
      tracker_(make_tracker(plan, node, propagation)) {
  if (!relays() && dark_t >= 0) {
    const Rect& own = plan.bounding.at(size_t(node));
    dark_tracker_.emplace(own, own, dark_t);
  }
  if (!relays()) {  // the nodes behind whose rects meet this one's, each with its own rect
    direct_targets_ = count_overlapping(plan, node, size_t(rank_) + 1, plan.order.size());
    return;
  }
  // A relay's target passes spans on to the nodes behind it, so it gets all that they cover.
  const std::vector<Rect> suffix = suffix_rects(plan);
  for (int r : propagation_targets(propagation, rank_, plan.node_count())) {
    targets_.push_back(plan.order[size_t(r)]);
    reach_.push_back(suffix[size_t(r)]);
  }
}

bool SpanExchange::has_nodes_behind() const {
  return relays() ? !targets_.empty() : direct_targets_ > 0;
}

template <typename F>
void SpanExchange::each_target(F&& f) const {
  if (relays()) {
    for (size_t i = 0; i < targets_.size(); ++i) f(targets_[i], reach_[i]);
    return;
  }
  const Rect& mine = plan_.bounding[size_t(node_)];
  for (size_t r = size_t(rank_) + 1; r < plan_.order.size(); ++r) {
    const int target = plan_.order[r];
    if (plan_.bounding[size_t(target)].overlaps(mine)) f(target, plan_.bounding[size_t(target)]);
  }
}

void SpanExchange::send(Communicator& comm, const std::vector<Span>& own,
                        const std::vector<Span>& dark) {
  each_target([&](int target, const Rect& reach) {
    std::vector<Span> mine = spans_for(own, reach);
    const std::vector<Span> passed = spans_for(pending_, reach);
    const std::vector<Span> dim = spans_for(dark, reach);
    if (mine.empty() && passed.empty() && dim.empty()) return;  // it misses every span
    mine.insert(mine.end(), passed.begin(), passed.end());
    counters_.spans_forwarded += passed.size();
    counters_.span_pixels_forwarded += uint64_t(span_pixels(passed));
    send_span_message(comm, target, mine, counters_, dim);
  });
  pending_.clear();
}

void SpanExchange::scan_and_send(Communicator& comm, const TileImage& shared,
                                 const RowMask& rows) {
  SL_CHECK(!finished_);
  if (!has_nodes_behind()) return;
  int64_t scanned = tracker_.pixels_scanned();
  const std::vector<Span> spans = tracker_.scan(shared, rows);
  scanned = tracker_.pixels_scanned() - scanned;
  std::vector<Span> dark;
  if (dark_tracker_) {
    const int64_t before = dark_tracker_->pixels_scanned();
    dark = dark_tracker_->scan(shared, rows);
    scanned += dark_tracker_->pixels_scanned() - before;
  }
  comm.work(ProtocolWork::ScannedPixels, double(scanned));
  send(comm, spans, dark);
}

void SpanExchange::forward(Communicator& comm) {
  if (!pending_.empty()) send(comm, {});
}

void SpanExchange::send_ends(Communicator& comm) {
  SL_CHECK(!finished_);
  SL_CHECK(pending_.empty());
  finished_ = true;
  each_target([&](int target, const Rect&) {
    ++counters_.messages_sent;
    counters_.bytes_sent += kControlBytes;
    comm.send(target, kSpanTag, {});
  });
}

void SpanExchange::finish(Communicator& comm) {
  if (render_over_) return;
  render_over_ = true;
  forward(comm);
  if (!relays() || fronts_done()) send_ends(comm);
}

int64_t SpanExchange::take(Communicator& comm, const Message& message, TileImage* shared,
                           PixelFlags* dark) {
  SL_CHECK_EQ(message.tag, int(kSpanTag));
  ++counters_.messages_received;
  counters_.bytes_received += message_bytes(message.payload.size());
  if (message.payload.empty()) {
    SL_CHECK_GT(fronts_left_, 0);
    --fronts_left_;
    // A relay's last sender has ended: nothing more can come to forward.
    if (relays() && fronts_done() && render_over_) send_ends(comm);
    return 0;
  }
  if (!relays()) {
    if (!shared) return 0;  // rendering is over: the spans can no longer save work
    return apply_span_message(comm, message, *shared, &tracker_, counters_, dark);
  }
  SL_CHECK(!finished_);  // a sender's spans come before its end, and this node's end after all
  // Only what is new to this node: the rest it applied and passed on already, or found itself.
  const std::vector<Span> fresh = tracker_.take_unknown(decode_spans(message.payload));
  int64_t written = 0;
  if (shared) {
    written = apply_spans(*shared, fresh);
    comm.work(ProtocolWork::AppliedSpanPixels, double(written));
    counters_.span_pixels_applied += uint64_t(written);
  }
  if (has_nodes_behind()) {
    pending_.insert(pending_.end(), fresh.begin(), fresh.end());
    if (render_over_) forward(comm);  // no render loop will call forward() any more
  }
  return written;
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
