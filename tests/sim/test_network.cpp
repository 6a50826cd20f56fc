// The network and CPU models against closed forms, on the shipped platforms and on small
// dedicated ones: what a message and a computation cost is checked by hand, not trusted.
//
// LV08 factors: SimGrid 3.32, src/surf/network_cm02.cpp, surf_network_model_init_LegrandVelho()
// sets network/latency-factor 13.01, network/bandwidth-factor 0.97 and network/weight-S 20537
// (Velho, Schnorr, Casanova, Legrand, "Flow-level network models: have we reached the limits?",
// INRIA RR-7821, 2011); surf_network_model_init_CM02() sets them to 1, 1 and 0. The same file's
// comm_action_* functions give the TCP window bound (TCP-gamma / (2 x latency), before the
// latency factor) and the 5 % cross traffic on the reverse route.
#include <catch2/catch.hpp>
#include <cmath>
#include <string>
#include <vector>

#include "sim/network_check.h"
#include "sim/platform.h"
#include "sim_test_support.h"

using namespace sortlast::sim;
using namespace sortlast::sim::test;
using Catch::Matchers::WithinAbs;
using Catch::Matchers::WithinRel;

namespace {

// Message sizes: empty, one occlusion-span packet, one tile fragment, a full float RGBA frame.
const std::vector<double> kSizes = {0, 12 * 100, 256.0 * 256 * 16, 1024.0 * 768 * 16};

// The route's latency and bottleneck, summed and minimised here rather than by the code under
// test: the expected times below depend only on the platform file.
struct Route {
  double latency = 0;    // s
  double bandwidth = 0;  // B/s
  std::size_t links = 0;
};

Route route_of(simgrid::s4u::Host* src, simgrid::s4u::Host* dst) {
  std::vector<simgrid::s4u::Link*> links;
  double declared_latency = 0;
  src->route_to(dst, links, &declared_latency);
  Route r;
  r.links = links.size();
  r.bandwidth = links.at(0)->get_bandwidth();
  for (auto* link : links) {
    r.latency += link->get_latency();
    r.bandwidth = std::min(r.bandwidth, link->get_bandwidth());
  }
  CHECK_THAT(declared_latency, WithinAbs(r.latency, 1e-15));
  return r;
}

// Each message of a lone flow takes latency_factor x L + S / (bandwidth_factor x B).
void check_lone_flow(simgrid::s4u::Engine& engine, simgrid::s4u::Host* src,
                     simgrid::s4u::Host* dst, double latency_factor, double bandwidth_factor,
                     double bandwidth_divisor = 1.0) {
  const Route route = route_of(src, dst);
  const std::vector<double> got = run_flows(engine, {{src, dst, kSizes}}).at(0);
  REQUIRE(got.size() == kSizes.size());
  for (std::size_t i = 0; i < kSizes.size(); ++i) {
    const double expected = latency_factor * route.latency +
                            kSizes[i] / (bandwidth_factor * route.bandwidth / bandwidth_divisor);
    INFO(src->get_name() << " -> " << dst->get_name() << ", " << kSizes[i] << " B over "
                         << route_summary(*src, *dst).to_string());
    CHECK_THAT(got[i], WithinAbs(expected, 1e-9));
    // The helper that experiments print must agree with the simulation, too.
    CHECK_THAT(lone_transfer_time(*src, *dst, kSizes[i]), WithinAbs(expected, 1e-12));
  }
}

// SimGrid's network settings are `expected`'s (its weight_s only where given, > 0).
void check_factors(const NetworkFactors& expected) {
  const NetworkFactors f = network_factors();
  CHECK(f.model == expected.model);
  CHECK(f.latency_factor == expected.latency_factor);
  CHECK(f.bandwidth_factor == expected.bandwidth_factor);
  CHECK(f.tcp_gamma == expected.tcp_gamma);
  CHECK(f.crosstraffic == expected.crosstraffic);
  if (expected.weight_s > 0) CHECK(f.weight_s == expected.weight_s);
}

// A platform of node-0 and the master joined by `links` and `routes` between them, each host
// with a fast loopback of its own.
std::string node_and_master(const std::string& links, const std::string& routes) {
  return platform_xml(R"(
    <host id="node-0" speed="1Gf"/>
    <host id="master" speed="1Gf"/>
)" + links + R"(
    <link id="lo-0" bandwidth="1GBps" latency="1us" sharing_policy="FATPIPE"/>
    <link id="lo-m" bandwidth="1GBps" latency="1us" sharing_policy="FATPIPE"/>
)" + routes + R"(
    <route src="node-0" dst="node-0"><link_ctn id="lo-0"/></route>
    <route src="master" dst="master"><link_ctn id="lo-m"/></route>
)");
}

// One node and the master on a long (10 ms), fat (1 GB/s) link shared by both directions.
std::string long_fat_shared() {
  return node_and_master(
      R"(<link id="wan" bandwidth="1GBps" latency="10ms" sharing_policy="SHARED"/>)",
      R"(<route src="node-0" dst="master"><link_ctn id="wan"/></route>)");
}

}  // namespace

TEST_CASE("exact model: node-0 to node-1 takes route latency + S / bottleneck bandwidth",
          "[network][exact]") {
  auto engine = make_engine(NetworkModel::Exact);
  const Platform p = load_platform(*engine, platform_path("paper-cluster-32.xml"));
  check_factors({.model = "CM02", .tcp_gamma = 0, .crosstraffic = false});
  // Two links, node-0's uplink and node-1's downlink; no backbone in between.
  CHECK(route_of(p.render_hosts[0], p.render_hosts[1]).links == 2);
  check_lone_flow(*engine, p.render_hosts[0], p.render_hosts[1], 1.0, 1.0);
}

TEST_CASE("exact model: node to master and back cross the master's own link",
          "[network][exact]") {
  auto engine = make_engine(NetworkModel::Exact);
  const Platform p = load_platform(*engine, platform_path("paper-cluster-64.xml"));
  CHECK(route_of(p.render_hosts[63], p.master).links == 2);
  CHECK(route_of(p.master, p.render_hosts[5]).links == 2);
  // Both flows at once: they use opposite directions of split-duplex links, so neither slows
  // the other.
  const Route to_master = route_of(p.render_hosts[63], p.master);
  const Route from_master = route_of(p.master, p.render_hosts[5]);
  const double bytes = 1024.0 * 768 * 4;
  const auto got = run_flows(*engine, {{p.render_hosts[63], p.master, {bytes}},
                                       {p.master, p.render_hosts[5], {bytes}}});
  CHECK_THAT(got[0][0], WithinAbs(to_master.latency + bytes / to_master.bandwidth, 1e-9));
  CHECK_THAT(got[1][0], WithinAbs(from_master.latency + bytes / from_master.bandwidth, 1e-9));
}

TEST_CASE("exact model: a host-local transfer uses the loopback's latency and bandwidth",
          "[network][exact]") {
  auto engine = make_engine(NetworkModel::Exact);
  const Platform p = load_platform(*engine, platform_path("paper-cluster-32.xml"));
  simgrid::s4u::Host* node = p.render_hosts[7];
  const Route loop = route_of(node, node);
  CHECK(loop.links == 1);
  // The numbers of paper-cluster-32.xml's loopback_bw / loopback_lat, not the NIC's.
  CHECK(loop.bandwidth == 3.2e9);
  CHECK_THAT(loop.latency, WithinAbs(1e-6, 1e-15));
  check_lone_flow(*engine, node, node, 1.0, 1.0);
}

TEST_CASE("exact model: the switch is non-blocking and the links full duplex",
          "[network][exact]") {
  auto engine = make_engine(NetworkModel::Exact);
  const Platform p = load_platform(*engine, platform_path("paper-cluster-32.xml"));
  const auto& n = p.render_hosts;
  const Route r = route_of(n[0], n[1]);
  const double bytes = 4e6;
  const double alone = r.latency + bytes / r.bandwidth;
  const auto got = run_flows(*engine, {
                                          {n[0], n[1], {bytes}},  // 0 and 1: opposite ways
                                          {n[1], n[0], {bytes}},
                                          {n[2], n[3], {bytes}},  // another pair, same switch
                                          {n[4], n[6], {bytes}},  // 4 -> 6 and 5 -> 6 share
                                          {n[5], n[6], {bytes}},  // node-6's downlink
                                      });
  CHECK_THAT(got[0][0], WithinAbs(alone, 1e-9));
  CHECK_THAT(got[1][0], WithinAbs(alone, 1e-9));
  CHECK_THAT(got[2][0], WithinAbs(alone, 1e-9));
  // Same latency, so both start sharing at once and get half the downlink each.
  CHECK_THAT(got[3][0], WithinAbs(r.latency + 2 * bytes / r.bandwidth, 1e-9));
  CHECK_THAT(got[4][0], WithinAbs(r.latency + 2 * bytes / r.bandwidth, 1e-9));
}

TEST_CASE("LV08: a transfer pays 13.01 x latency and gets 0.97 x bandwidth", "[network][lv08]") {
  auto engine = make_engine(NetworkModel::Lv08);
  const Platform p = load_platform(*engine, platform_path("paper-cluster-32.xml"));
  check_factors({.model = "LV08",
                 .latency_factor = 13.01,
                 .bandwidth_factor = 0.97,
                 .tcp_gamma = 4194304.0,
                 .crosstraffic = true,
                 .weight_s = 20537.0});
  // The 4 MiB TCP window caps a flow at 4194304 / (2 x 50 us) = 42 GB/s: far above GigE, so
  // here only the two factors act; the reverse route's 5 % goes to the other link directions.
  check_lone_flow(*engine, p.render_hosts[3], p.render_hosts[30], 13.01, 0.97);
}

TEST_CASE("LV08: the default is LV08 when nothing is selected", "[network][lv08]") {
  auto engine = make_engine();
  const Platform p = load_platform(*engine, platform_path("paper-cluster-32.xml"));
  CHECK(network_factors().model == "LV08");
  check_lone_flow(*engine, p.render_hosts[0], p.master, 13.01, 0.97);
}

TEST_CASE("LV08: a host-local transfer pays the factors on the loopback", "[network][lv08]") {
  auto engine = make_engine(NetworkModel::Lv08);
  const Platform p = load_platform(*engine, platform_path("this-machine.xml"));
  // The loopback is FATPIPE: the cross-traffic share on the same link does not add up.
  check_lone_flow(*engine, p.render_hosts[0], p.render_hosts[0], 13.01, 0.97);
}

TEST_CASE("LV08: cross traffic on a SHARED link used both ways costs 5 %", "[network][lv08]") {
  // A dedicated platform: one SHARED (not split-duplex) link between two hosts, so the flow's
  // reverse route is its own link and it is charged 1.05 x its rate there.
  const TempFile file(
      "shared-link.xml",
      node_and_master(
          R"(<link id="wire" bandwidth="100MBps" latency="10us" sharing_policy="SHARED"/>)",
          R"(<route src="node-0" dst="master"><link_ctn id="wire"/></route>)"));
  auto engine = make_engine(NetworkModel::Lv08);
  const Platform p = load_platform(*engine, file.path());
  check_lone_flow(*engine, p.render_hosts[0], p.master, 13.01, 0.97, 1.05);
}

TEST_CASE("LV08: a long-latency route is capped by the TCP window", "[network][lv08]") {
  // 1 GB/s with 10 ms: the window bound 4194304 B / (2 x 10 ms) = 210 MB/s is the bottleneck.
  const TempFile file(
      "long-fat.xml",
      node_and_master(
          R"(<link id="wan" bandwidth="1GBps" latency="10ms" sharing_policy="SPLITDUPLEX"/>)",
          R"(
    <route src="node-0" dst="master" symmetrical="NO"><link_ctn id="wan" direction="UP"/></route>
    <route src="master" dst="node-0" symmetrical="NO"><link_ctn id="wan" direction="DOWN"/></route>
)"));
  auto engine = make_engine(NetworkModel::Lv08);
  const Platform p = load_platform(*engine, file.path());
  const double gamma = network_factors().tcp_gamma;
  CHECK(gamma == 4194304.0);
  const double window_rate = gamma / (2 * 10e-3);
  check_lone_flow(*engine, p.render_hosts[0], p.master, 13.01, 0.97, 1e9 / window_rate);
}

TEST_CASE("exact model: no TCP window cap and no cross traffic, even where LV08 has both",
          "[network][exact]") {
  // A long, fat, SHARED link: under LV08 the window (210 MB/s) and the 5 % reverse share on the
  // same link would both slow this flow; the exact model must charge latency + S / 1 GB/s.
  const TempFile file("long-fat-shared.xml", long_fat_shared());
  auto engine = make_engine(NetworkModel::Exact);
  const Platform p = load_platform(*engine, file.path());
  check_lone_flow(*engine, p.render_hosts[0], p.master, 1.0, 1.0);
}

TEST_CASE("CM02: factors 1 but the TCP window cap and the 5 % cross traffic of SHARED links",
          "[network][cm02]") {
  // The same long, fat, SHARED link: plain CM02 keeps both of SimGrid's TCP effects and has
  // none of LV08's factors, so the flow gets min(1 GB/s / 1.05, 4194304 B / (2 x 10 ms)).
  const TempFile file("long-fat-shared-cm02.xml", long_fat_shared());
  auto engine = make_engine(NetworkModel::Cm02);
  const Platform p = load_platform(*engine, file.path());
  check_factors({.model = "CM02", .tcp_gamma = 4194304.0, .crosstraffic = true});
  const double window_rate = 4194304.0 / (2 * 10e-3);
  check_lone_flow(*engine, p.render_hosts[0], p.master, 1.0, 1.0,
                  std::max(1.05, 1e9 / window_rate));
}

TEST_CASE("CPU: two executions on a 2-core node run at full speed, a third shares",
          "[cpu]") {
  auto engine = make_engine();
  const Platform p = load_platform(*engine, platform_path("paper-cluster-32.xml"));
  simgrid::s4u::Host* node = p.render_hosts[0];
  REQUIRE(node->get_core_count() == 2);
  const double speed = node->get_speed();  // per core; the calibrated unit, whatever it is
  const double work = speed * 0.5;         // half a second of one core
  const auto two = run_executions(*engine, node, 2, work);
  for (double t : two) CHECK_THAT(t, WithinRel(0.5, 1e-12));
  // Three on two cores: each gets 2/3 of a core, all end together.
  const double start = simgrid::s4u::Engine::get_clock();
  const auto three = run_executions(*engine, node, 3, work);
  for (double t : three) CHECK_THAT(t - start, WithinRel(0.5 * 1.5, 1e-12));
}

TEST_CASE("CPU: eight executions on the Xeon node run at full speed, a ninth shares", "[cpu]") {
  auto engine = make_engine();
  const Platform p = load_platform(*engine, platform_path("xeon-e5345-8core.xml"));
  simgrid::s4u::Host* node = p.render_hosts[0];
  REQUIRE(node->get_core_count() == 8);
  const double work = node->get_speed();  // one second of one core
  for (double t : run_executions(*engine, node, 8, work)) CHECK_THAT(t, WithinRel(1.0, 1e-12));
  const double start = simgrid::s4u::Engine::get_clock();
  for (double t : run_executions(*engine, node, 9, work))
    CHECK_THAT(t - start, WithinRel(9.0 / 8.0, 1e-12));
}
