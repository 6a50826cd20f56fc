// The kernel's Communicator (kernel/communicator.h) over SimGrid mailboxes: the simulator's
// transport of the shared compositing and occlusion protocol.
//
// One endpoint per (frame, rank): ranks 0 .. n-1 are the nodes, rank n the master, and a frame's
// messages never meet another frame's. A message is charged its wire size (message_bytes) on the
// platform's route. Span messages are fire-and-forget, as MPI's eager protocol sends small
// messages; wait_sent() waits until the others (fragments, tiles) are received. The protocol's
// local work (Communicator::work) is executed on the calling actor's host, priced by the cost
// model (reference operations: 1 operation = 1 ns of a calibration-host core).
//
// Posted receives are asynchronous gets (get_async) on the endpoint's mailbox of the tag, taken
// with Comm::test_any / wait_any in completion order. In SimGrid a transfer starts only when a
// receive matches it, so a posted get is what lets a fragment flow the moment it is sent, and
// several fragments share the links at once, as MPI_Irecv posted ahead of the sends does. A
// permanent receiver (Mailbox::set_receiver) would start every transfer eagerly as well; a
// receive posted by the protocol itself keeps the rendezvous of large MPI messages, which wait
// for their receive, and the check that every message was expected.
//
// Every call must come from a SimGrid actor; an endpoint is used by one actor.
#pragma once

#include <cstddef>
#include <map>
#include <memory>
#include <optional>
#include <simgrid/s4u.hpp>
#include <vector>

#include "kernel/communicator.h"
#include "sim/cost_model.h"

namespace sortlast::sim {

// Executes `ops` reference operations on the calling actor's host (nothing for ops <= 0).
void execute_ops(double ops);

class SimGridCommunicator final : public Communicator {
 public:
  // `cost` must outlive the endpoint.
  SimGridCommunicator(int frame, int rank, int size, const CostModel& cost)
      : frame_(frame), rank_(rank), size_(size), cost_(cost) {}

  int rank() const override { return rank_; }
  int size() const override { return size_; }
  void send(int dest, int tag, std::vector<std::byte> payload) override;
  void post_receive(int tag, int source, size_t max_bytes) override;
  std::optional<Message> try_receive(int tag) override;
  Message receive(int tag) override;
  void wait_sent() override;
  void work(ProtocolWork kind, double amount) override;

  // Reference operations per unit of `kind` under `cost`.
  static double price(const CostModel& cost, ProtocolWork kind);

 private:
  // The receives posted for one tag and not yet taken (comms[i] writes into *slots[i]).
  struct Posted {
    std::vector<simgrid::s4u::CommPtr> comms;
    std::vector<std::unique_ptr<Message*>> slots;
    std::multimap<int, size_t> expected;  // source -> max payload bytes
  };

  simgrid::s4u::Mailbox* mailbox(int rank, int tag) const;
  Message take_posted(Posted& posted, size_t i);

  int frame_, rank_, size_;
  const CostModel& cost_;
  std::vector<simgrid::s4u::CommPtr> pending_;  // fragments and tiles sent, maybe not received
  std::map<int, Posted> posted_;                // by tag
};

}  // namespace sortlast::sim
