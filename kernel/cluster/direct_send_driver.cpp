#include "kernel/cluster/direct_send_driver.h"

#include <memory>
#include <optional>
#include <span>

#include "kernel/cluster/fragment_codec.h"
#include "kernel/util/error.h"

namespace sortlast {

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

namespace {

// Sends the encoded fragment of `rect` to `dest`, reporting the encoding's work and counting it.
void send_encoded_fragment(Communicator& comm, int dest, const Rect& rect,
                           std::vector<std::byte> bytes, const DirectSendOptions& options,
                           DirectSendCounters& counters) {
  const bool lzo = options.encoding == FragmentEncoding::Lzo;
  const size_t raw = raw_fragment_bytes(rect, options.pixels);
  const WorkAmount encoding{lzo ? ProtocolWork::LzoCompressedBytes : ProtocolWork::EncodedBytes,
                            double(raw)};
  // The 8-bit transport quantizes every pixel before packing it.
  const WorkAmount quantizing{ProtocolWork::QuantizedPixels, double(rect.area())};
  const WorkAmount both[] = {quantizing, encoding};
  const std::span<const WorkAmount> work =
      options.pixels == PixelFormat::Rgba8 ? std::span<const WorkAmount>(both)
                                           : std::span<const WorkAmount>(&encoding, 1);
  ++counters.fragments_sent;
  counters.fragment_pixels_sent += uint64_t(rect.area());
  counters.fragment_raw_bytes_sent += raw;
  counters.fragment_bytes_sent += bytes.size();
  comm.send_after_work(work, dest, kFragmentTag, std::move(bytes));
}

}  // namespace

void send_fragment(Communicator& comm, int dest, const Fragment& fragment,
                   const DirectSendOptions& options, DirectSendCounters& counters) {
  send_encoded_fragment(comm, dest, fragment.image.rect(),
                        encode_fragment(fragment, options.encoding, options.pixels), options,
                        counters);
  comm.finish_sends();
}

void send_fragments(Communicator& comm, const DirectSendPlan& plan, const TileImage& shared,
                    const DirectSendOptions& options, DirectSendCounters& counters) {
  const int node = comm.rank();
  SL_CHECK_LT(node, plan.node_count());
  const Rect& bounding = plan.bounding[size_t(node)];
  // The whole frame, or any tile holding the node's bounding rectangle.
  SL_CHECK(shared.rect().intersect(bounding) == bounding);
  // fragments_for_node's fragments, encoded straight from the shared buffer.
  const int rank = plan.rank[size_t(node)];
  for (const FragmentTarget& t : fragment_targets(bounding, plan.tiles))
    send_encoded_fragment(
        comm, t.owner, t.rect,
        encode_fragment_of(shared, t.rect, node, rank, options.encoding, options.pixels),
        options, counters);
  comm.finish_sends();
}

namespace {

// The decoding's work of the received fragment `m`, whose header is `h`, into `work`; counts
// the fragment.
void count_received_fragment(const Message& m, const FragmentHeader& h,
                             DirectSendCounters& counters, WorkBatch& work) {
  SL_CHECK_EQ(h.sender, m.source);
  const bool lzo = h.encoding == FragmentEncoding::Lzo;
  work.add({lzo ? ProtocolWork::LzoDecompressedBytes : ProtocolWork::EncodedBytes,
            double(raw_fragment_bytes(h.rect, h.format))});
  // ... and the receiver turns every 8-bit pixel back into floats.
  if (h.format == PixelFormat::Rgba8)
    work.add({ProtocolWork::QuantizedPixels, double(h.rect.area())});
  ++counters.fragments_received;
  counters.fragment_bytes_received += m.payload.size();
}

}  // namespace

Fragment receive_fragment(Communicator& comm, const Message& m, DirectSendCounters& counters) {
  Fragment f = decode_fragment(m.payload);
  WorkBatch work;
  count_received_fragment(m, read_fragment_header(m.payload), counters, work);
  comm.work_together(work.items());
  return f;
}

namespace {

// Receives `m` into `tile` (its pixels taken from the message, not copied), adding the
// decoding and the compositing it allowed to `work`.
void take_fragment(TileCompositor& tile, Message m, DirectSendCounters& counters,
                   WorkBatch& work) {
  count_received_fragment(m, read_fragment_header(m.payload), counters, work);
  const int64_t composited = tile.add_encoded(std::move(m.payload));
  counters.pixels_composited += uint64_t(composited);
  work.add({ProtocolWork::CompositedPixels, double(composited)});
}

// Takes `first` and every fragment that has arrived by now into `tile`, and charges their
// decoding and compositing as one stretch of work. A thread taking them one by one would work
// through them back to back, finishing when one stretch of their summed price does, and would
// look at the network again only then: so batching moves no moment of the frame, and costs a
// simulator one execution per batch instead of one per fragment (at 1024 nodes a third of the
// fragments find the next one waiting).
void take_arrived_fragments(Communicator& comm, TileCompositor& tile, Message first,
                            DirectSendCounters& counters) {
  WorkBatch work;
  take_fragment(tile, std::move(first), counters, work);
  while (!tile.complete()) {
    std::optional<Message> m = comm.try_receive(kFragmentTag);
    if (!m) break;
    take_fragment(tile, std::move(*m), counters, work);
  }
  comm.work_together(work.items());
}

}  // namespace

bool receive_available_fragments(Communicator& comm, TileCompositor& tile,
                                 DirectSendCounters& counters) {
  while (!tile.complete()) {
    std::optional<Message> m = comm.try_receive(kFragmentTag);
    if (!m) break;
    take_arrived_fragments(comm, tile, std::move(*m), counters);
  }
  return tile.complete();
}

void receive_fragments(Communicator& comm, TileCompositor& tile, DirectSendCounters& counters) {
  while (!tile.complete())
    take_arrived_fragments(comm, tile, comm.receive(kFragmentTag), counters);
}

void send_tile(Communicator& comm, const TileCompositor& tile, const DirectSendOptions& options,
               DirectSendCounters& counters) {
  if (tile.tile().empty()) return;
  comm.work(ProtocolWork::QuantizedPixels, double(tile.tile().area()));
  SL_CHECK(tile.complete());
  std::vector<std::byte> bytes = encode_quantized_tile(tile.owner(), tile.image());
  ++counters.tiles_sent;
  counters.tile_bytes_sent += bytes.size();
  comm.send(options.master, kTileTag, std::move(bytes));
}

Image8 assemble_frame(Communicator& comm, const DirectSendPlan& plan,
                      DirectSendCounters& counters) {
  FrameAssembler frame(plan);
  while (!frame.complete()) {
    const Message m = comm.receive(kTileTag);
    const RgbTileView tile = view_rgb_tile(m.payload);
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

void receive_tile_fragments(Communicator& comm, TileCompositor& tile, SpanExchange* spans,
                            DirectSendCounters& counters) {
  PollBackoff backoff;
  while (!receive_available_fragments(comm, tile, counters)) {
    if (spans && take_arrived_spans(comm, *spans)) {
      backoff.reset();
      continue;
    }
    comm.await(kFragmentTag, backoff);
  }
}

namespace {

// Direct send as a strategy: the node's tile, posted for when the frame starts.
class DirectSendNode final : public NodeCompositing {
 public:
  DirectSendNode(Communicator& comm, const DirectSendPlan& plan, const DirectSendOptions& options)
      : plan_(plan), options_(options), tile_(plan, comm.rank()) {
    post_fragment_receives(comm, tile_, options_);
  }

  void run(Communicator& comm, TileImage& shared, SpanExchange* spans,
           const CompositingHook& hook, DirectSendCounters& counters) override {
    if (hook) hook(CompositingStep::SendFragments);
    send_fragments(comm, plan_, shared, options_, counters);
    shared = TileImage();  // everything it held is on its way
    if (hook) hook(CompositingStep::ReceiveFragments);
    receive_tile_fragments(comm, tile_, spans, counters);
    if (hook) hook(CompositingStep::TileComplete);
    send_tile(comm, tile_, options_, counters);
  }

  const TileImage& image() const override { return tile_.image(); }

 private:
  const DirectSendPlan& plan_;
  DirectSendOptions options_;
  TileCompositor tile_;
};

std::unique_ptr<NodeCompositing> begin_direct_send_node(Communicator& comm,
                                                        const DirectSendPlan& plan,
                                                        const DirectSendOptions& options) {
  return std::make_unique<DirectSendNode>(comm, plan, options);
}

void begin_direct_send_master(Communicator& comm, const DirectSendPlan& plan,
                              const DirectSendOptions& /*options*/) {
  post_tile_receives(comm, plan);
}

Image8 assemble_direct_send(Communicator& comm, const DirectSendPlan& plan,
                            const DirectSendOptions& /*options*/, DirectSendCounters& counters) {
  return assemble_frame(comm, plan, counters);
}

}  // namespace

const CompositingStrategy& direct_send_strategy() {
  static const CompositingStrategy strategy{"direct-send", &begin_direct_send_node,
                                            &begin_direct_send_master, &assemble_direct_send};
  return strategy;
}

}  // namespace sortlast
