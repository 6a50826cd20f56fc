// A tiny communicator, in the spirit of IceT's IceTCommunicator: the compositing and occlusion
// logic (kernel/cluster/direct_send_driver.h, kernel/cluster/span_exchange.h) is written against
// it once and runs over three transports: SimGrid mailboxes (sim/transport/simgrid_communicator.h),
// MPI (sim/transport/mpi_communicator.h) and the in-process loopback
// (kernel/cluster/loopback.h, for tests).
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
//    real transports ignore it, since they spend real time. work_together(items) reports work
//    of several kinds done back to back, with nothing sent or received in between;
//  - send_after_work(work, ...) is work_together(work) then send(...): a run of them, ended by
//    finish_sends(), is a thread encoding messages and sending each as soon as it is encoded;
//    nothing else may be called on the endpoint until the run ends;
//  - sleep(d) is how a waiting protocol step idles between polls: the calling thread sleeps on
//    a real transport, the calling actor for simulated time in the simulator.
#pragma once

#include <array>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <vector>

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
inline constexpr size_t kProtocolWorkKinds = size_t(ProtocolWork::Polls) + 1;

// An amount of one kind of local work, for Communicator::work_together.
struct WorkAmount {
  ProtocolWork kind;
  double amount;
};

// Work amounts summed by kind, in the order the kinds first came (for work_together): the work
// of several messages taken back to back, at most one item per kind however many they are.
class WorkBatch {
 public:
  void add(WorkAmount w) {
    for (size_t i = 0; i < n_; ++i)
      if (items_[i].kind == w.kind) {
        items_[i].amount += w.amount;
        return;
      }
    items_[n_++] = w;  // n_ < kProtocolWorkKinds: each kind has one item
  }
  std::span<const WorkAmount> items() const { return {items_.data(), n_}; }

 private:
  std::array<WorkAmount, kProtocolWorkKinds> items_{};
  size_t n_ = 0;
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
  // Work of several kinds done back to back (a fragment's decoding and its compositing), which
  // a simulator charges as one stretch: one execution, not one per kind, ending at the same
  // moment. By default, work() for each item in turn.
  virtual void work_together(std::span<const WorkAmount> items);
  // A message sent as soon as its own work (its encoding) is done: work_together(work), then
  // send(). A simulator whose links are priced by queues may charge a run of these as one
  // stretch, booking each message at the moment its work ends. Returns when the message went
  // to the network, in the transport's simulated seconds, or -1 where that is the call's end
  // (the default).
  virtual double send_after_work(std::span<const WorkAmount> work, int dest, int tag,
                                 std::vector<std::byte> payload);
  // Ends a run of send_after_work: whatever work it has not charged yet is charged now.
  virtual void finish_sends() {}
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

}  // namespace sortlast
