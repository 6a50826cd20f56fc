// The in-process transport of the Communicator (kernel/cluster/communicator.h): every rank in
// one process, for the unit tests and the host's own measurements (sim/cost_model.cpp).
#pragma once

#include <condition_variable>
#include <cstddef>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <vector>

#include "kernel/cluster/communicator.h"

namespace sortlast {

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

}  // namespace sortlast
