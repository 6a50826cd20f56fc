// A tiny communicator, in the spirit of IceT's IceTCommunicator: the compositing and occlusion
// logic below is written against it once and runs over three transports: SimGrid mailboxes
// (sim/simulation.cpp), MPI (sim/mpi/) and the in-process loopback below (tests).
//
// Semantics every implementation provides:
//  - ranks 0 .. size()-1; an endpoint (one Communicator object) is used by one thread at a time;
//  - send() never blocks and takes the payload (bytes as encoded by fragment_codec/occlusion);
//    wait_sent() returns once every message this endpoint sent has left it (its buffer is free);
//  - messages from one source to one destination with one tag arrive in send order (FIFO per
//    (source, destination, tag)); nothing is promised across sources;
//  - post_receive(tag, source, max_bytes) posts a receive for one message, as MPI_Irecv does: a
//    transfer to a posted receive starts as soon as it is sent, whether or not anybody waits for
//    it yet, and transfers to several posted receives overlap. A tag's messages are either all
//    posted for or never (fragments and tiles are, at the start of the frame; spans are not);
//  - try_receive(tag) returns a delivered message with that tag from any source, or nothing;
//    receive(tag) waits for one. With posted receives, messages come in the order they arrive;
//  - work(kind, amount) is told about the protocol's local work as it happens (bytes encoded,
//    pixels composited, ...): the simulator charges its modelled CPU time there, at that moment;
//    real transports ignore it, since they spend real time;
//  - sleep(d) is how a waiting protocol step idles between polls: the calling thread sleeps on
//    a real transport, the calling actor for simulated time in the simulator.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <vector>

#include "kernel/direct_send.h"
#include "kernel/occlusion.h"

namespace sortlast {

// Message tags of the sort-last frame.
enum MessageTag : int {
  kFragmentTag = 1,  // node -> tile owner: an encoded Fragment
  kTileTag = 2,      // tile owner -> master: an encoded RgbTile
  kSpanTag = 3,      // node -> node behind: encoded spans
};

// What an empty message (a control message: end of spans) counts as on the wire: a header.
inline constexpr uint64_t kControlBytes = 8;
inline uint64_t message_bytes(size_t payload) { return payload == 0 ? kControlBytes : payload; }

// Local work of the protocol, reported through Communicator::work with an amount in the unit
// the name gives. Bytes are raw (uncompressed) sizes unless said otherwise.
enum class ProtocolWork {
  EncodedBytes,         // bytes copied into or out of a message (raw fragments, spans, tiles)
  LzoCompressedBytes,   // raw fragment bytes LZO-compressed
  LzoDecompressedBytes, // raw fragment bytes LZO-decompressed
  QuantizedPixels,      // pixels turned to 8 bits (final tiles, 8-bit transport) or back
  CompositedPixels,     // pixels blended by a tile owner
  ScannedPixels,        // pixels scanned for new opaque runs
  AppliedSpanPixels,    // pixels made opaque by received spans
  Polls,                // looks of a waiting communication thread at the network and its node
};

struct Message {
  int source = -1;
  int tag = 0;
  std::vector<std::byte> payload;
};

// Traffic of one endpoint, payload bytes only (the simulator adds its own per-message costs).
struct CommCounters {
  uint64_t messages_sent = 0, bytes_sent = 0;
  uint64_t messages_received = 0, bytes_received = 0;
};

class PollBackoff;

class Communicator {
 public:
  virtual ~Communicator() = default;
  virtual int rank() const = 0;
  virtual int size() const = 0;
  virtual void send(int dest, int tag, std::vector<std::byte> payload) = 0;
  // One message of at most `max_bytes` payload bytes from `source` (see above).
  virtual void post_receive(int tag, int source, size_t max_bytes) = 0;
  virtual std::optional<Message> try_receive(int tag) = 0;
  virtual Message receive(int tag) = 0;
  virtual void wait_sent() {}
  virtual void work(ProtocolWork /*kind*/, double /*amount*/) {}
  virtual void sleep(std::chrono::microseconds d);
  // Idles until a message with `tag` may have arrived: one backoff step and one Polls unit of
  // work on a transport that can only poll (its default), less where it can wait for the tag.
  virtual void await(int tag, PollBackoff& backoff);

  // Wire bytes (message_bytes of each payload).
  const CommCounters& counters() const { return counters_; }

 protected:
  void count_sent(size_t payload) {
    ++counters_.messages_sent;
    counters_.bytes_sent += message_bytes(payload);
  }
  void count_received(size_t payload) {
    ++counters_.messages_received;
    counters_.bytes_received += message_bytes(payload);
  }

 private:
  CommCounters counters_;
};

// Sleeps between polls of a non-blocking transport: 20 us, doubling to `max_us`; reset() after
// progress. Waiting ranks that share cores (processes of one machine) must leave them to the
// render threads rather than spin.
class PollBackoff {
 public:
  explicit PollBackoff(int max_us = 500) : max_us_(max_us) {}
  void wait();                     // sleeps the calling thread
  void wait(Communicator& comm);   // idles as `comm` does (Communicator::sleep)
  void reset() { us_ = 20; }

 private:
  int us_ = 20;
  int max_us_;
};

// In-process network of `size` ranks. Messages are queued per (destination, tag) in send order,
// which gives FIFO per (source, destination, tag) and a deterministic order overall when one
// thread drives every rank.
//  Stepped: one thread steps the ranks phase by phase (all send, then all receive, ...);
//           receive() on an empty queue is an InternalError, since nobody could ever send.
//  Threaded: one thread per rank; receive() waits (an InternalError after 60 s without a
//           message, so a protocol deadlock fails a test instead of hanging it).
class LoopbackNetwork {
 public:
  enum class Mode { Stepped, Threaded };

  explicit LoopbackNetwork(int size, Mode mode = Mode::Stepped);
  ~LoopbackNetwork();
  LoopbackNetwork(const LoopbackNetwork&) = delete;
  LoopbackNetwork& operator=(const LoopbackNetwork&) = delete;

  int size() const { return int(endpoints_.size()); }
  Communicator& endpoint(int rank) { return *endpoints_[size_t(rank)]; }
  size_t in_flight() const;  // sent, not yet received

 private:
  friend class LoopbackCommunicator;

  Mode mode_;
  mutable std::mutex mutex_;
  std::condition_variable arrived_;
  std::vector<std::map<int, std::deque<Message>>> queues_;  // [destination][tag]
  std::vector<std::unique_ptr<Communicator>> endpoints_;
};

// One rank's endpoint of a LoopbackNetwork (obtained from LoopbackNetwork::endpoint).
class LoopbackCommunicator final : public Communicator {
 public:
  LoopbackCommunicator(LoopbackNetwork& network, int rank) : network_(network), rank_(rank) {}

  int rank() const override { return rank_; }
  int size() const override { return network_.size(); }
  void send(int dest, int tag, std::vector<std::byte> payload) override;
  // Messages are delivered at once, so posting only records what may arrive: a message of a
  // posted tag must match a receive posted for its source and fit it (InternalError otherwise,
  // naming both), which catches a protocol that expects other messages than it gets.
  void post_receive(int tag, int source, size_t max_bytes) override;
  std::optional<Message> try_receive(int tag) override;
  Message receive(int tag) override;

 private:
  Message take_posted(Message m);

  LoopbackNetwork& network_;
  int rank_;
  std::map<int, std::multimap<int, size_t>> posted_;  // [tag]: source -> max bytes
};

// ---- Direct send through a communicator -------------------------------------------------------
// Communicator rank r < plan.node_count() is node r; the master may be one of them or an extra
// rank. The steps are separate so a driver can interleave ranks (Stepped loopback) or charge time
// between them (simulator); run_direct_send chains them for one rank.

struct DirectSendOptions {
  FragmentEncoding encoding = FragmentEncoding::Raw;
  int master = 0;  // communicator rank that assembles the frame
  PixelFormat pixels = PixelFormat::Float32;  // fragments' pixels (Rgba8: the 8-bit transport)
};

// Tile owner: posts a receive for the fragment of every sender of `tile` (at most the raw size of
// its rect: LZO falls back to raw when it does not pay). Call before any of them can be sent.
void post_fragment_receives(Communicator& comm, const TileCompositor& tile,
                            const DirectSendOptions& options);
// Master: posts a receive for every non-empty tile of `plan` (tile owner i is rank i).
void post_tile_receives(Communicator& comm, const DirectSendPlan& plan);
// Node comm.rank(): encodes its fragments and sends each to its tile owner.
void send_fragments(Communicator& comm, const DirectSendPlan& plan, const TileImage& shared,
                    const DirectSendOptions& options, DirectSendCounters& counters);
// Tile owner: feeds the fragments that have arrived to `tile` without waiting; true once the
// tile is complete.
bool receive_available_fragments(Communicator& comm, TileCompositor& tile,
                                 DirectSendCounters& counters);
// Tile owner: waits for the remaining fragments of `tile`, in the order they arrive.
void receive_fragments(Communicator& comm, TileCompositor& tile, DirectSendCounters& counters);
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

// ---- Occlusion spans through a communicator ---------------------------------------------------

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
// when no more spans will come, and know when every node in front has said so. An end of spans
// is an empty kSpanTag message (spans are 12 bytes each, so no span list is empty).
// The caller serialises scan(), take() and the render threads' blending as kernel/occlusion.h
// requires; the object itself is not thread-safe.
class SpanExchange {
 public:
  SpanExchange(const DirectSendPlan& plan, int node);

  int node() const { return node_; }
  // Nodes behind this one in visibility order: the last node has nobody to tell and never scans.
  bool has_nodes_behind() const { return behind_ > 0; }
  // Scans the rows `rows` of `shared` (those where pixels became opaque since the last scan;
  // reports ScannedPixels, rows read x width) and sends the new runs to the nodes behind.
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
  int behind_;
  int fronts_left_;
  bool finished_ = false;
  OcclusionTracker tracker_;
  SpanCounters counters_;
};

}  // namespace sortlast
