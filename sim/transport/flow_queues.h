// Aggregated flows (fidelity levels, sim/fidelity.h): every message of a frame (fragments,
// tiles, spans and their ends) priced by queues instead of one SimGrid flow each.
// SimGrid's max-min solver reshares every link whenever a flow starts or ends, which grows
// quadratically with the thousands of fragments of direct send on hundreds of nodes; these
// queues cost O(1) per message.
//
// The model: each host has an uplink and a downlink, each served at `bandwidth` bytes/s in the
// order the messages are sent. A message of S bytes sent at t holds its sender's uplink and
// its receiver's downlink together, from max(t, uplink free, downlink free) for S/bw, and
// arrives `latency` seconds after (cut-through: a switch does not store a message to forward
// it once the receiver's link is free, as the compositing planner's replay does). A lone
// message therefore takes latency + S/bw, as the exact model's lone transfer. Messages between
// ranks on one host use that host's loopback queue at its own latency and bandwidth. What the
// queues leave out: max-min sharing among concurrent messages (which can leave link capacity
// idle, so the queues tend to finish early: -0.8 % of the frame time on 256 nodes, -2 % on 128).
// Span messages go by carry_small: their latency and bytes, in send order per pair, without
// taking a turn on the links.
//
// Messages wait in the destination's inbox (per frame, rank and tag) with their arrival time;
// the receiving actor takes those that have arrived. Shared by every endpoint of a simulation;
// SimGrid actors do not preempt each other between simulation calls, so plain state is safe.
#pragma once

#include <deque>
#include <map>
#include <memory>
#include <simgrid/s4u.hpp>
#include <vector>

#include "kernel/cluster/communicator.h"

namespace sortlast::sim {

struct LinkPrices {
  double latency_s = 0;
  double bandwidth_Bps = 0;  // > 0
};

class FlowQueues {
 public:
  // host_of_rank[r]: the host index of rank r (nodes 0 .. n-1, then the master); ranks with one
  // host index share its links. `network` prices messages between hosts, `loopback` within one.
  FlowQueues(std::vector<int> host_of_rank, LinkPrices network, LinkPrices loopback);

  // Books the links for `bytes` from rank `from` to rank `to` sent at `now` (seconds) and
  // returns when the message arrives.
  double carry(int from, int to, double bytes, double now);

  // Messages for one (frame, rank, tag), by arrival time (equal times in send order), and the
  // signal by which a sender wakes the receiver (made by the receiver when it first waits).
  struct Inbox {
    // By arrival; a message arriving before one already queued is the exception (the
    // downlink serves a receiver's network messages in booking order), so a sender appends.
    std::deque<std::pair<double, Message>> messages;
    // Released once by deliver() when the receiver waits (`waiting`) and the new message is
    // the earliest. A semaphore rather than a condition variable: one SimGrid activity per
    // wait instead of three (the wait and the mutex taken before it and again after), with
    // tens of thousands of waits per frame at 1024 nodes; actors do not preempt each other,
    // so the flag needs no lock.
    simgrid::s4u::SemaphorePtr signal;
    bool waiting = false;
  };
  // The inbox of (frame >= 0, rank of host_of_rank, tag of MessageTag); it stays where it is
  // for the queues' lifetime. A lookup costs O(1): every message takes a few (its delivery,
  // the receiver's looks), hundreds of thousands per frame at 1024 nodes.
  Inbox& inbox(int frame, int rank, int tag);

  // When a small message (a span list, an end of spans) from `from` to `to` sent at `now`
  // arrives: latency + bytes/bandwidth, without booking or waiting for the links, but never
  // before the previous one between the same ranks (send order per pair, as TCP keeps it).
  // Booking them would make a node's fragments wait behind its ends of spans, each held until
  // its receiver's downlink is free, a convoy no NIC makes: it sends to whichever receiver
  // is ready, and bytes this few take the links for nanoseconds.
  double carry_small(int from, int to, double bytes, double now);

  // Queues `m` for (frame, to, tag) to arrive at `arrival`, waking its receiver if the message
  // is now the inbox's earliest. A receiver waits until the earliest arrival (or, with none,
  // for one), so a later message would only wake it to wait again for the same moment: on a
  // receiver's downlink arrivals come in booking order, so with hundreds of fragments per tile
  // owner nearly every message is such a later one.
  void deliver(int frame, int to, double arrival, Message m);

 private:
  std::vector<int> host_of_rank_;
  LinkPrices network_, loopback_;
  std::vector<double> up_, down_, loop_;  // per host: when the link is free
  // inboxes_[frame][rank * kTags + tag - 1], a frame's made when first asked for.
  static constexpr int kTags = 3;
  std::vector<std::unique_ptr<Inbox[]>> inboxes_;
  std::map<std::pair<int, int>, double> last_small_;  // (from, to) -> last small arrival
};

}  // namespace sortlast::sim
