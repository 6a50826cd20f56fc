// What exchanges measured on a real network say of its switch: whether it carries every link at
// once, and if not, what it carries in all (sortlast calibrate-network writes it into the
// platform as one shared link that every route between machines crosses).
// Units: bytes, seconds, bytes per second.
#pragma once

#include <string>
#include <vector>

namespace sortlast::sim {

// One exchange: `machines` machines each sending `bytes` to every other at once, done (every
// machine holding every message) after `seconds`.
struct ExchangeTime {
  int machines = 0;
  double bytes = 0;
  double seconds = 0;
};

// Below this share of what the links alone allow (m links of link_Bps for m machines), an
// exchange shows a switch that cannot carry every link at once. On the emulated Gigabit cluster
// (experiments/netns_cluster.sh) 2 machines reach 0.95 of it, 3 and 4 reach 0.55 and 0.40: its
// software bridge runs on the cores the ranks use.
inline constexpr double kBlockingShare = 0.85;

// Bytes/s in all that the switch carried, m (m - 1) bytes over the time, for the blocking
// exchange (below kBlockingShare) with the most machines (the pattern of a direct send on every
// node at once); 0 when none blocks. Exchanges of fewer than 2 machines, of no time or of
// messages below `min_bytes` (latency-bound: they say nothing of bandwidth) are ignored.
double switching_capacity(const std::vector<ExchangeTime>& exchanges, double link_Bps,
                          double min_bytes);

// A route's links between two machines (the sender's uplink first), with the shared link
// "switch" after the uplink when `blocking`: every flow between machines takes one turn on it,
// whichever way it goes.
std::vector<std::string> through_switch(bool blocking, std::vector<std::string> links);

}  // namespace sortlast::sim
