// What the configured network model makes of a route, worked out by hand from the platform.
// Tests check SimGrid against these closed forms (tests/sim/test_network.cpp), and experiments
// print them so that every result states what a message cost.
// Units: seconds, bytes, bytes per second.
#pragma once

#include <string>
#include <vector>

namespace simgrid::s4u {
class Host;
}  // namespace simgrid::s4u

namespace sortlast::sim {

// The network model's parameters as the running Engine applies them (SimGrid 3.32 options).
// Read after load_platform: a model sets its defaults (LV08: 13.01, 0.97) when it is built.
struct NetworkFactors {
  std::string model;              // network/model: "LV08", "CM02", ...
  double latency_factor = 1;      // network/latency-factor: multiplies a route's latency
  double bandwidth_factor = 1;    // network/bandwidth-factor: multiplies a flow's rate
  double tcp_gamma = 0;           // network/TCP-gamma, bytes: rate <= gamma / (2 x latency)
                                  //   (0 = no bound)
  bool crosstraffic = false;      // network/crosstraffic: 5 % of a flow loads the reverse route
  double weight_s = 0;            // network/weight-S: RTT bias when flows share a link

  std::string to_string() const;  // one line, for logs and result files
};

NetworkFactors network_factors();

// The links a message from src to dst crosses, as the platform declares them.
struct RouteSummary {
  std::vector<std::string> links;  // link names, in crossing order
  double latency = 0;              // s, sum of the links' latencies
  double bandwidth = 0;            // B/s, the smallest link bandwidth (bottleneck)

  std::string to_string() const;
};

RouteSummary route_summary(const simgrid::s4u::Host& src, const simgrid::s4u::Host& dst);

// Seconds a transfer of `bytes` from src to dst takes when nothing else uses the network, under
// the configured CM02-family model (LV08, CM02), from SimGrid 3.32's network_cm02.cpp:
//   latency_factor x latency + bytes / (bandwidth_factor x rate)
// where rate is the largest x with w_l x <= bandwidth_l on every link l the flow loads
// (w = 1 on the route; with cross traffic also 0.05 on the reverse route, so 1.05 on a SHARED
// link in both and 1 on a FATPIPE one), capped by the bottleneck bandwidth and, if tcp_gamma >
// 0, by tcp_gamma / (2 x latency). Under the exact model this is latency + bytes / bandwidth.
double lone_transfer_time(const simgrid::s4u::Host& src, const simgrid::s4u::Host& dst,
                          double bytes);

}  // namespace sortlast::sim
