#include "sim/network_check.h"

#include <simgrid/s4u/Host.hpp>
#include <simgrid/s4u/Link.hpp>
#include <xbt/config.hpp>

#include <algorithm>
#include <limits>
#include <map>
#include <sstream>

#include "kernel/util/error.h"

namespace sortlast::sim {

namespace {

// Cross traffic: CM02 adds every reverse-route link to the flow's constraints with this weight
// (comm_action_expand_constraints in SimGrid 3.32's src/surf/network_cm02.cpp).
constexpr double kCrossTrafficWeight = 0.05;

std::vector<simgrid::s4u::Link*> route_links(const simgrid::s4u::Host& src,
                                             const simgrid::s4u::Host& dst, double* latency) {
  std::vector<simgrid::s4u::Link*> links;
  src.route_to(&dst, links, latency);
  return links;
}

}  // namespace

std::string NetworkFactors::to_string() const {
  std::ostringstream out;
  out.precision(6);
  out << "network model " << model << ": latency x" << latency_factor << ", bandwidth x"
      << bandwidth_factor << ", TCP window " << tcp_gamma << " B, cross traffic "
      << (crosstraffic ? "on" : "off") << ", weight-S " << weight_s;
  return out.str();
}

NetworkFactors network_factors() {
  // In SimGrid 3.32 the two factors are doubles; later versions turned them into strings
  // that may give one factor per message size.
  NetworkFactors f;
  f.model = simgrid::config::get_value<std::string>("network/model");
  f.latency_factor = simgrid::config::get_value<double>("network/latency-factor");
  f.bandwidth_factor = simgrid::config::get_value<double>("network/bandwidth-factor");
  f.tcp_gamma = simgrid::config::get_value<double>("network/TCP-gamma");
  f.crosstraffic = simgrid::config::get_value<bool>("network/crosstraffic");
  f.weight_s = simgrid::config::get_value<double>("network/weight-S");
  return f;
}

std::string RouteSummary::to_string() const {
  std::ostringstream out;
  out.precision(6);
  for (std::size_t i = 0; i < links.size(); ++i) out << (i ? ", " : "") << links[i];
  out << " (latency " << latency << " s, bottleneck " << bandwidth << " B/s)";
  return out.str();
}

RouteSummary route_summary(const simgrid::s4u::Host& src, const simgrid::s4u::Host& dst) {
  RouteSummary summary;
  const std::vector<simgrid::s4u::Link*> links = route_links(src, dst, &summary.latency);
  summary.bandwidth = links.empty() ? std::numeric_limits<double>::infinity()
                                    : links.front()->get_bandwidth();
  for (const simgrid::s4u::Link* link : links) {
    summary.links.push_back(link->get_name());
    summary.bandwidth = std::min(summary.bandwidth, link->get_bandwidth());
  }
  return summary;
}

double lone_transfer_time(const simgrid::s4u::Host& src, const simgrid::s4u::Host& dst,
                          double bytes) {
  SL_CHECK_GE(bytes, 0.0);
  const NetworkFactors f = network_factors();
  double latency = 0;
  const std::vector<simgrid::s4u::Link*> route = route_links(src, dst, &latency);
  SL_CHECK(!route.empty());

  // Weight of the flow on each link it loads, combined as SimGrid's lmm::System::expand does
  // when a variable meets the same constraint twice: added on SHARED, max on FATPIPE.
  std::map<const simgrid::s4u::Link*, double> weight;
  auto load = [&weight](const simgrid::s4u::Link* link, double w) {
    auto [it, fresh] = weight.emplace(link, w);
    if (fresh) return;
    if (link->get_sharing_policy() == simgrid::s4u::Link::SharingPolicy::FATPIPE)
      it->second = std::max(it->second, w);
    else
      it->second += w;
  };
  for (const simgrid::s4u::Link* link : route) load(link, 1.0);
  if (f.crosstraffic) {
    double back_latency = 0;
    for (const simgrid::s4u::Link* link : route_links(dst, src, &back_latency))
      load(link, kCrossTrafficWeight);
  }

  double rate = std::numeric_limits<double>::infinity();
  for (const simgrid::s4u::Link* link : route) rate = std::min(rate, link->get_bandwidth());
  for (const auto& [link, w] : weight) rate = std::min(rate, link->get_bandwidth() / w);
  // The TCP window bound uses the declared latency, before the latency factor.
  if (f.tcp_gamma > 0 && latency > 0) rate = std::min(rate, f.tcp_gamma / (2.0 * latency));

  return f.latency_factor * latency + bytes / (f.bandwidth_factor * rate);
}

}  // namespace sortlast::sim
