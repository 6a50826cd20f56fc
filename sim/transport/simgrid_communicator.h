// The kernel's Communicator (kernel/cluster/communicator.h) over SimGrid mailboxes: the simulator's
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
// With FlowQueues (sim/transport/flow_queues.h; the fidelity levels' aggregated flows), every
// message travels through those queues instead of a SimGrid flow: send books the links and
// leaves the message in the destination's inbox with its arrival time; posted receives only
// record what is expected; wait_sent waits until the last fragment or tile has arrived. Spans
// need no standing receives there (their inbox holds them in arrival order, which per source
// is send order, since a source's uplink serves its messages one after the other); their ends
// number the pairs of overlapping rects, tens of thousands of flows at 1024 nodes otherwise.
//
// Every call must come from a SimGrid actor; an endpoint is used by one actor.
#pragma once

#include <chrono>
#include <cstddef>
#include <map>
#include <memory>
#include <optional>
#include <set>
#include <simgrid/s4u.hpp>
#include <utility>
#include <vector>

#include "kernel/cluster/communicator.h"
#include "sim/cost_model.h"
#include "sim/transport/flow_queues.h"

namespace sortlast::sim {

// Executes `ops` reference operations on the calling actor's host (nothing for ops <= 0).
void execute_ops(double ops);

class SimGridCommunicator final : public Communicator {
 public:
  // `cost` and `queues` (if any) must outlive the endpoint.
  SimGridCommunicator(int frame, int rank, int size, const CostModel& cost,
                      FlowQueues* queues = nullptr)
      : frame_(frame), rank_(rank), size_(size), cost_(cost), queues_(queues) {}

  // With queues: a run of send_after_work is charged as one execution (at finish_sends), each
  // message booked on the queues when its own work would end on a core of its own (the run's
  // start plus the prices so far over the host's speed). That is the moment one execution per
  // message gives when nothing else wants the host's cores, as after a node's rendering; when
  // more actors than cores compute (pipelined frames) the messages leave early by the sharing.
  // What it also changes: the run's messages take their turns on the queues when booked, before
  // messages other nodes send meanwhile (flow_queues.h serves a link in booking order).
  void merge_send_runs(bool on) { merge_sends_ = on; }

  // With queues: whether this endpoint may run ahead of SimGrid's clock while it receives
  // alone (receiving_alone). Only where nothing else computes on its host then: one rank per
  // host and frames that are not pipelined.
  void allow_look_ahead(bool on) { look_ahead_allowed_ = on; }
  // From now on (on) the endpoint's actor is the only one computing on its host, until off.
  // With look-ahead allowed, a wait for a queued fragment that is known to come (the earliest
  // in the inbox: a receiver's downlink serves messages in booking order, so none booked later
  // arrives before it) and the work that follows are one sleep instead of a wait and an
  // execution: the clock jumps to the arrival, work advances it by its price over the host's
  // speed, and the next fragment already in the inbox is taken the same way, however far ahead
  // of SimGrid's clock this one runs. The actor sleeps to its clock only when it next needs the
  // world: a message of another tag, a send, or an inbox that is empty (it may have filled by
  // then). Off catches up.
  void receiving_alone(bool on);
  // The endpoint's clock (simulated s): SimGrid's, or ahead of it while looking ahead.
  double clock() const { return std::max(ahead_, simgrid::s4u::Engine::get_clock()); }

  int rank() const override { return rank_; }
  int size() const override { return size_; }
  void send(int dest, int tag, std::vector<std::byte> payload) override;
  void post_receive(int tag, int source, size_t max_bytes) override;
  std::optional<Message> try_receive(int tag) override;
  Message receive(int tag) override;
  void wait_sent() override;
  void work(ProtocolWork kind, double amount) override;
  // One execution of the items' summed price.
  void work_together(std::span<const WorkAmount> items) override;
  double send_after_work(std::span<const WorkAmount> work, int dest, int tag,
                         std::vector<std::byte> payload) override;
  void finish_sends() override;
  void sleep(std::chrono::microseconds d) override;
  // Waits for the next posted receive of `tag` to complete (the simulator needs no polling).
  void await(int tag, PollBackoff& backoff) override;

  // Keeps `standing` (>= 1) receives posted for messages with `tag` from any source until
  // stop_standing_receives(tag): their transfers start as soon as they are sent, at most
  // `standing` at a time (more wait for a receive to free up), as small messages go out eagerly
  // over MPI and TCP; try_receive returns those fully arrived, in send order per source. The
  // spans use them: the communication thread looks for spans between its other work. Stop only
  // when no message of the tag is still on its way (its unmatched receives are cancelled).
  void keep_standing_receives(int tag, int standing);
  void stop_standing_receives(int tag);

  // Reference operations per unit of `kind` under `cost`, and of all of `items`.
  static double price(const CostModel& cost, ProtocolWork kind);
  static double price(const CostModel& cost, std::span<const WorkAmount> items);

 private:
  // What travels: the message and its number among those from this source to the destination
  // with its tag, so that the receiver hands them out in send order (FIFO per source, as TCP
  // and MPI deliver) although eager transfers may complete out of order.
  struct Envelope {
    Message message;
    uint64_t sequence = 0;
  };
  using SourceTag = std::pair<int, int>;

  // The receives posted for one tag and not yet taken (comms[i] writes into *slots[i]).
  struct Posted {
    std::vector<simgrid::s4u::CommPtr> comms;
    std::vector<std::unique_ptr<Envelope*>> slots;
    // Receives not yet taken, (source, max payload bytes) by source, a source's in posting
    // order: a sorted vector, for a tile owner posts hundreds and takes one per message.
    std::vector<std::pair<int, size_t>> expected;

    void expect(int source, size_t max_bytes);
    // Takes the first receive posted for `source`; false if there is none or it admits fewer
    // than `bytes`.
    bool take_expected(int source, size_t bytes);
  };

  simgrid::s4u::Mailbox* mailbox(int rank, int tag) const;
  Message take_posted(Posted& posted, size_t i);
  void hold(Envelope* arrived);  // takes ownership
  void post_standing(Posted& standing, int tag);
  void hold_arrived(Posted& standing, int tag, size_t i);
  std::optional<Message> next_in_order(int tag);  // the next in send order from any source
  bool queued(int) const { return queues_ != nullptr; }
  bool looking_ahead(int tag) const { return look_ahead_ && queued(tag) && tag == kFragmentTag; }
  void catch_up();  // sleeps until clock(); the inbox is no longer known
  // Books `payload` on the queues as sent at `when` (>= now) and leaves it in dest's inbox.
  void send_queued(int dest, int tag, std::vector<std::byte> payload, double when);
  FlowQueues::Inbox& wait_queued(int tag);  // until a message of `tag` is due
  Message take_queued(int tag, FlowQueues::Inbox& in);  // the earliest, checked as posted

  int frame_, rank_, size_;
  const CostModel& cost_;
  FlowQueues* queues_ = nullptr;
  double queued_arrival_ = 0;  // when the last message sent through queues_ arrives
  bool merge_sends_ = false;   // merge_send_runs
  double run_ops_ = 0;         // a merged run's work not yet executed (reference operations)
  double run_end_ = 0;         // when that work ends on a core of its own (simulated s)
  bool look_ahead_allowed_ = false, look_ahead_ = false;  // allow_look_ahead, receiving_alone
  double ahead_ = 0;           // clock() while ahead of SimGrid's
  // ahead_ is a queued fragment's arrival: every fragment due by then is in the inbox.
  bool inbox_known_ = false;
  std::vector<simgrid::s4u::CommPtr> pending_;  // fragments and tiles sent, maybe not received
  std::map<int, Posted> posted_;                // by tag
  std::map<int, Posted> standing_;              // by tag (their `expected` is unused)
  std::map<std::pair<int, int>, uint64_t> next_sequence_;  // (destination, tag) -> next to send
  std::map<SourceTag, std::map<uint64_t, Message>> held_;  // arrived, by sequence
  std::map<SourceTag, uint64_t> next_expected_;            // (source, tag) -> next to hand out
};

}  // namespace sortlast::sim
