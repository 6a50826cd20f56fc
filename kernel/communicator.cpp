#include "kernel/communicator.h"

#include <algorithm>
#include <chrono>
#include <thread>

#include "kernel/error.h"

namespace sortlast {

void Communicator::sleep(std::chrono::microseconds d) { std::this_thread::sleep_for(d); }

void Communicator::await(int /*tag*/, PollBackoff& backoff) {
  backoff.wait(*this);
  work(ProtocolWork::Polls, 1);
}

void PollBackoff::wait() {
  std::this_thread::sleep_for(std::chrono::microseconds(us_));
  us_ = std::min(us_ * 2, max_us_);
}

void PollBackoff::wait(Communicator& comm) {
  comm.sleep(std::chrono::microseconds(us_));
  us_ = std::min(us_ * 2, max_us_);
}

LoopbackNetwork::LoopbackNetwork(int size, Mode mode) : mode_(mode), queues_(size_t(size)) {
  SL_CHECK_GE(size, 1);
  for (int r = 0; r < size; ++r)
    endpoints_.push_back(std::make_unique<LoopbackCommunicator>(*this, r));
}

LoopbackNetwork::~LoopbackNetwork() = default;

size_t LoopbackNetwork::in_flight() const {
  std::lock_guard lock(mutex_);
  size_t n = 0;
  for (const auto& by_tag : queues_)
    for (const auto& [tag, queue] : by_tag) n += queue.size();
  return n;
}

void LoopbackCommunicator::send(int dest, int tag, std::vector<std::byte> payload) {
  SL_CHECK(dest >= 0 && dest < size());
  count_sent(payload.size());
  {
    std::lock_guard lock(network_.mutex_);
    network_.queues_[size_t(dest)][tag].push_back(Message{rank_, tag, std::move(payload)});
  }
  network_.arrived_.notify_all();
}

void LoopbackCommunicator::post_receive(int tag, int source, size_t max_bytes) {
  SL_CHECK(source >= 0 && source < size());
  posted_[tag].emplace(source, max_bytes);
}

Message LoopbackCommunicator::take_posted(Message m) {
  const auto tag = posted_.find(m.tag);
  if (tag == posted_.end()) return m;
  const auto it = tag->second.find(m.source);
  if (it == tag->second.end())
    throw InternalError("loopback rank " + std::to_string(rank_) + ": message with tag " +
                        std::to_string(m.tag) + " from rank " + std::to_string(m.source) +
                        " has no receive posted for it");
  if (m.payload.size() > it->second)
    throw InternalError("loopback rank " + std::to_string(rank_) + ": message with tag " +
                        std::to_string(m.tag) + " from rank " + std::to_string(m.source) +
                        " has " + std::to_string(m.payload.size()) +
                        " bytes, its posted receive at most " + std::to_string(it->second));
  tag->second.erase(it);
  return m;
}

std::optional<Message> LoopbackCommunicator::try_receive(int tag) {
  std::lock_guard lock(network_.mutex_);
  auto& queues = network_.queues_[size_t(rank_)];
  const auto it = queues.find(tag);
  if (it == queues.end() || it->second.empty()) return std::nullopt;
  Message m = std::move(it->second.front());
  it->second.pop_front();
  count_received(m.payload.size());
  return take_posted(std::move(m));
}

Message LoopbackCommunicator::receive(int tag) {
  std::unique_lock lock(network_.mutex_);
  auto& queue = network_.queues_[size_t(rank_)][tag];
  if (queue.empty()) {
    if (network_.mode_ == LoopbackNetwork::Mode::Stepped)
      throw InternalError("loopback rank " + std::to_string(rank_) + ": receive(tag " +
                          std::to_string(tag) +
                          ") on an empty queue in Stepped mode would wait forever");
    const bool got = network_.arrived_.wait_for(lock, std::chrono::seconds(60),
                                                [&] { return !queue.empty(); });
    if (!got)
      throw InternalError("loopback rank " + std::to_string(rank_) + ": no message with tag " +
                          std::to_string(tag) + " for 60 s (protocol deadlock?)");
  }
  Message m = std::move(queue.front());
  queue.pop_front();
  count_received(m.payload.size());
  return take_posted(std::move(m));
}

// ---- Direct send ------------------------------------------------------------------------------

void post_fragment_receives(Communicator& comm, const TileCompositor& tile,
                            const DirectSendOptions& options) {
  for (size_t i = 0; i < tile.senders().size(); ++i)
    comm.post_receive(kFragmentTag, tile.senders()[i],
                      raw_fragment_bytes(tile.expected_rects()[i], options.pixels));
}

void post_tile_receives(Communicator& comm, const DirectSendPlan& plan) {
  for (int owner = 0; owner < plan.node_count(); ++owner) {
    const Rect& tile = plan.tiles[size_t(owner)];
    if (!tile.empty()) comm.post_receive(kTileTag, owner, rgb_tile_bytes(tile));
  }
}

void send_fragments(Communicator& comm, const DirectSendPlan& plan, const TileImage& shared,
                    const DirectSendOptions& options, DirectSendCounters& counters) {
  const int node = comm.rank();
  SL_CHECK_LT(node, plan.node_count());
  const bool lzo = options.encoding == FragmentEncoding::Lzo;
  for (const OutgoingFragment& out : fragments_for_node(plan, node, shared)) {
    const Rect& rect = out.fragment.image.rect();
    const size_t raw = raw_fragment_bytes(rect, options.pixels);
    std::vector<std::byte> bytes = encode_fragment(out.fragment, options.encoding, options.pixels);
    // The 8-bit transport quantizes every pixel before packing it.
    if (options.pixels == PixelFormat::Rgba8)
      comm.work(ProtocolWork::QuantizedPixels, double(rect.area()));
    comm.work(lzo ? ProtocolWork::LzoCompressedBytes : ProtocolWork::EncodedBytes, double(raw));
    ++counters.fragments_sent;
    counters.fragment_pixels_sent += uint64_t(rect.area());
    counters.fragment_raw_bytes_sent += raw;
    counters.fragment_bytes_sent += bytes.size();
    comm.send(out.owner, kFragmentTag, std::move(bytes));
  }
}

namespace {

void take_fragment(Communicator& comm, TileCompositor& tile, const Message& m,
                   DirectSendCounters& counters) {
  const bool lzo = encoded_encoding(m.payload) == FragmentEncoding::Lzo;
  const PixelFormat format = encoded_pixel_format(m.payload);
  Fragment f = decode_fragment(m.payload);
  SL_CHECK_EQ(f.sender, m.source);
  const Rect rect = f.image.rect();
  comm.work(lzo ? ProtocolWork::LzoDecompressedBytes : ProtocolWork::EncodedBytes,
            double(raw_fragment_bytes(rect, format)));
  // ... and the owner turns every 8-bit pixel back into floats.
  if (format == PixelFormat::Rgba8) comm.work(ProtocolWork::QuantizedPixels, double(rect.area()));
  ++counters.fragments_received;
  counters.fragment_bytes_received += m.payload.size();
  const int64_t composited = tile.add(std::move(f));
  counters.pixels_composited += uint64_t(composited);
  comm.work(ProtocolWork::CompositedPixels, double(composited));
}

}  // namespace

bool receive_available_fragments(Communicator& comm, TileCompositor& tile,
                                 DirectSendCounters& counters) {
  while (!tile.complete()) {
    std::optional<Message> m = comm.try_receive(kFragmentTag);
    if (!m) break;
    take_fragment(comm, tile, *m, counters);
  }
  return tile.complete();
}

void receive_fragments(Communicator& comm, TileCompositor& tile, DirectSendCounters& counters) {
  while (!tile.complete()) take_fragment(comm, tile, comm.receive(kFragmentTag), counters);
}

void send_tile(Communicator& comm, const TileCompositor& tile, const DirectSendOptions& options,
               DirectSendCounters& counters) {
  if (tile.tile().empty()) return;
  comm.work(ProtocolWork::QuantizedPixels, double(tile.tile().area()));
  std::vector<std::byte> bytes = encode_rgb_tile(tile.quantized());
  ++counters.tiles_sent;
  counters.tile_bytes_sent += bytes.size();
  comm.send(options.master, kTileTag, std::move(bytes));
}

Image8 assemble_frame(Communicator& comm, const DirectSendPlan& plan,
                      DirectSendCounters& counters) {
  FrameAssembler frame(plan);
  while (!frame.complete()) {
    const Message m = comm.receive(kTileTag);
    const RgbTile tile = decode_rgb_tile(m.payload);
    SL_CHECK_EQ(tile.owner, m.source);
    ++counters.tiles_received;
    counters.tile_bytes_received += m.payload.size();
    frame.add(tile);
    comm.work(ProtocolWork::EncodedBytes, double(m.payload.size()));
  }
  return frame.image();
}

DirectSendResult run_direct_send(Communicator& comm, const DirectSendPlan& plan,
                                 const TileImage* shared, const DirectSendOptions& options) {
  DirectSendResult result;
  const int r = comm.rank();
  SL_CHECK(options.master >= 0 && options.master < comm.size());
  SL_CHECK_GE(comm.size(), plan.node_count());
  std::optional<TileCompositor> tile;
  if (r < plan.node_count()) {
    tile.emplace(plan, r);
    post_fragment_receives(comm, *tile, options);
  }
  if (r == options.master) post_tile_receives(comm, plan);
  if (tile) {
    SL_CHECK(shared != nullptr);
    send_fragments(comm, plan, *shared, options, result.counters);
    receive_fragments(comm, *tile, result.counters);
    comm.wait_sent();
    send_tile(comm, *tile, options, result.counters);
    result.tile = tile->image();
  }
  if (r == options.master) result.frame = assemble_frame(comm, plan, result.counters);
  comm.wait_sent();
  return result;
}

// ---- Occlusion spans --------------------------------------------------------------------------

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

SpanExchange::SpanExchange(const DirectSendPlan& plan, int node)
    : plan_(plan),
      node_(node),
      behind_(plan.node_count() - 1 - plan.rank.at(size_t(node))),
      fronts_left_(plan.rank.at(size_t(node))),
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
  for (size_t i = size_t(plan_.rank[size_t(node_)]) + 1; i < plan_.order.size(); ++i) {
    ++counters_.messages_sent;
    counters_.bytes_sent += kControlBytes;
    comm.send(plan_.order[i], kSpanTag, {});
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

}  // namespace sortlast
