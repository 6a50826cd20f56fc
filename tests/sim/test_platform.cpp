// The shipped platform files say what platforms/README.md says they say, and the helpers of
// sim/platform.h load them, find the roles, and report mistakes by file name.
#include <catch2/catch.hpp>

#include <algorithm>
#include <string>
#include <vector>

#include "kernel/util/error.h"
#include "sim/network_check.h"
#include "sim/platform.h"
#include "sim_test_support.h"

using namespace sortlast;
using namespace sortlast::sim;
using namespace sortlast::sim::test;
using Catch::Matchers::Contains;
using Catch::Matchers::WithinAbs;

namespace {

// What a platform file promises about its hosts.
struct Expected {
  std::size_t render_hosts = 0;
  int render_cores = 0;
  int master_cores = 0;
  std::string calibration;  // "paper" (speed from the paper's 1-processor time) or "reference"
};

void check_hosts(const Platform& p, const Expected& e) {
  REQUIRE(p.render_hosts.size() == e.render_hosts);
  REQUIRE(p.master != nullptr);
  CHECK(p.master->get_name() == "master");
  CHECK(p.master->get_core_count() == e.master_cores);
  CHECK(host_property(*p.master, "role") == "master");
  for (std::size_t i = 0; i < p.render_hosts.size(); ++i) {
    const simgrid::s4u::Host& h = *p.render_hosts[i];
    INFO(h.get_name());
    CHECK(h.get_name() == "node-" + std::to_string(i));
    CHECK(h.get_core_count() == e.render_cores);
    CHECK(host_property(h, "role") == "render");
    CHECK(host_property(h, "calibration") == e.calibration);
    // The calibration host runs 1 reference operation per ns by definition; a target CPU's
    // speed comes from the paper (calibrate-target; its value is checked there).
    if (e.calibration == "reference") CHECK(h.get_speed() == 1e9);
    CHECK(h.get_speed() > 0);
    CHECK(h.get_speed() == p.master->get_speed());
  }
  CHECK(host_property(*p.master, "calibration") == e.calibration);
}

// The zone body, as the platform file `name`, is refused: a UserError naming the file and
// `what` is wrong.
void check_refused(const std::string& name, const std::string& zone_body,
                   const std::string& what) {
  const TempFile file(name, platform_xml(zone_body));
  auto engine = make_engine();
  CHECK_THROWS_WITH(load_platform(*engine, file.path()), Contains(name) && Contains(what));
}

// Every host-to-host route of the paper's cluster: two 1 Gb/s, 25 us links, 50 us in all.
void check_gige_route(simgrid::s4u::Host* src, simgrid::s4u::Host* dst) {
  const RouteSummary r = route_summary(*src, *dst);
  INFO(src->get_name() << " -> " << dst->get_name() << ": " << r.to_string());
  CHECK(r.links.size() == 2);
  CHECK(r.bandwidth == 125e6);
  CHECK_THAT(r.latency, WithinAbs(50e-6, 1e-15));
}

void check_paper_cluster(std::size_t nodes) {
  auto engine = make_engine();
  const std::string name = "paper-cluster-" + std::to_string(nodes) + ".xml";
  const Platform p = load_platform(*engine, platform_path(name));
  check_hosts(p, {nodes, 2, 2, "paper"});
  CHECK(host_property_number(p, *p.render_hosts[0], "paper_single_processor_ms") == 2140);
  const auto& n = p.render_hosts;
  for (std::size_t i = 0; i < nodes; ++i) {
    check_gige_route(n[i], n[(i + 1) % nodes]);
    check_gige_route(n[i], p.master);
    check_gige_route(p.master, n[i]);
  }
  check_gige_route(n[0], n[nodes - 1]);
  // The uplink of a node is not the downlink of another: full duplex, one port per host.
  CHECK(route_summary(*n[0], *n[1]).links != route_summary(*n[1], *n[0]).links);
}

}  // namespace

TEST_CASE("paper-cluster-32.xml: 32 dual-core nodes and a master on 1 Gb/s, 25 us links",
          "[platform]") {
  check_paper_cluster(32);
}

TEST_CASE("paper-cluster-64.xml: 64 dual-core nodes and a master on 1 Gb/s, 25 us links",
          "[platform]") {
  check_paper_cluster(64);
}

// The "shared network" reading of the paper's cluster: the same hosts and links, and every
// route between two hosts also crosses one backbone, the same for all of them.
TEST_CASE("paper-cluster-32-shared.xml: every route crosses one shared 1 Gb/s backbone",
          "[platform]") {
  auto engine = make_engine();
  const Platform p = load_platform(*engine, platform_path("paper-cluster-32-shared.xml"));
  check_hosts(p, {32, 2, 2, "paper"});
  const auto& n = p.render_hosts;
  const RouteSummary a = route_summary(*n[0], *n[1]);
  const RouteSummary b = route_summary(*n[30], *n[31]);
  const RouteSummary m = route_summary(*n[5], *p.master);
  INFO(a.to_string() << " / " << b.to_string() << " / " << m.to_string());
  REQUIRE(a.links.size() == 3);
  CHECK(a.bandwidth == 125e6);
  CHECK_THAT(a.latency, WithinAbs(50e-6, 1e-15));
  // The middle link is the backbone: the same one on disjoint pairs and on the way to the master.
  CHECK(a.links[1] == b.links[1]);
  CHECK(std::find(m.links.begin(), m.links.end(), a.links[1]) != m.links.end());
  CHECK(a.links[0] != b.links[0]);
}

TEST_CASE("paper-cluster-256.xml: the same cluster extended to 256 nodes", "[platform]") {
  check_paper_cluster(256);
}

TEST_CASE("xeon-e5345-8core.xml: one 8-core node and a master, memory links only",
          "[platform]") {
  auto engine = make_engine();
  const Platform p = load_platform(*engine, platform_path("xeon-e5345-8core.xml"));
  check_hosts(p, {1, 8, 1, "paper"});
  CHECK(host_property_number(p, *p.render_hosts[0], "paper_single_processor_ms") == 1981);
  for (auto [src, dst] : {std::pair{p.render_hosts[0], p.master}, {p.master, p.render_hosts[0]},
                          {p.render_hosts[0], p.render_hosts[0]}}) {
    const RouteSummary r = route_summary(*src, *dst);
    CHECK(r.links.size() == 1);
    CHECK(r.bandwidth == 5.3e9);
  }
}

TEST_CASE("this-machine.xml: the 2-core calibration host and a master", "[platform]") {
  auto engine = make_engine();
  const Platform p = load_platform(*engine, platform_path("this-machine.xml"));
  check_hosts(p, {1, 2, 1, "reference"});
  const RouteSummary r = route_summary(*p.render_hosts[0], *p.master);
  CHECK(r.bandwidth == 8e9);
}

TEST_CASE("every host of the paper's cluster sends to itself through its loopback",
          "[platform]") {
  // load_platform refuses hosts without a one-link loopback; here, also check it is not a NIC.
  auto engine = make_engine();
  const Platform p = load_platform(*engine, platform_path("paper-cluster-64.xml"));
  std::vector<simgrid::s4u::Host*> hosts = p.render_hosts;
  hosts.push_back(p.master);
  for (simgrid::s4u::Host* h : hosts) {
    const RouteSummary r = route_summary(*h, *h);
    INFO(h->get_name() << ": " << r.to_string());
    REQUIRE(r.links.size() == 1);
    CHECK(r.bandwidth == 3.2e9);
    CHECK_THAT(r.latency, WithinAbs(1e-6, 1e-15));
  }
}

TEST_CASE("a missing platform file is a UserError naming it", "[platform][errors]") {
  auto engine = make_engine();
  CHECK_THROWS_WITH(load_platform(*engine, "no/such/platform.xml"),
                    Contains("no/such/platform.xml") && Contains("no such platform file"));
}

TEST_CASE("a malformed platform file is a UserError naming the file and line",
          "[platform][errors]") {
  const TempFile file("broken.xml", platform_xml("    <host id=\"node-0\" speed=\"1Gf\">\n"));
  auto engine = make_engine();
  try {
    load_platform(*engine, file.path());
    FAIL("a broken platform file loaded");
  } catch (const UserError& e) {
    CHECK_THAT(e.what(), Contains("broken.xml:") && Contains("invalid platform"));
  }
}

TEST_CASE("a host named neither node-<i> nor master is refused", "[platform][errors]") {
  check_refused("odd-name.xml", R"(
    <host id="node-0" speed="1Gf"/>
    <host id="worker" speed="1Gf"/>
    <link id="lo" bandwidth="1GBps" latency="1us" sharing_policy="FATPIPE"/>
    <route src="node-0" dst="node-0"><link_ctn id="lo"/></route>
    <route src="worker" dst="worker"><link_ctn id="lo"/></route>
)",
                "worker");
}

TEST_CASE("a platform without master is refused", "[platform][errors]") {
  check_refused("no-master.xml", R"(<host id="node-0" speed="1Gf"/>)", "master");
}

TEST_CASE("a gap in the render hosts' numbers is refused", "[platform][errors]") {
  check_refused("gap.xml", R"(
    <host id="node-0" speed="1Gf"/>
    <host id="node-2" speed="1Gf"/>
    <host id="master" speed="1Gf"/>
)",
                "node-1 is missing");
}

TEST_CASE("a cluster without loopback is refused", "[platform][errors]") {
  // Its host-local messages would go up the NIC link and back down the same one.
  check_refused("no-loopback.xml", R"(
    <cluster id="render" prefix="node-" suffix="" radical="0-1" speed="1Gf" bw="125MBps"
             lat="25us" sharing_policy="SPLITDUPLEX"/>
    <zone id="m" routing="Full"><host id="master" speed="1Gf"/></zone>
)",
                "loopback");
}

TEST_CASE("require_render_hosts names the platform file and both numbers",
          "[platform][errors]") {
  auto engine = make_engine();
  const Platform p = load_platform(*engine, platform_path("paper-cluster-32.xml"));
  CHECK_NOTHROW(require_render_hosts(p, 32));
  CHECK_THROWS_WITH(require_render_hosts(p, 48), Contains("paper-cluster-32.xml") &&
                                                     Contains("48") && Contains("32"));
  CHECK_THROWS_WITH(place_nodes(p, 33, Placement::OnePerHost), Contains("33"));
}

TEST_CASE("place_nodes: one per host, or round robin for N processes on one machine",
          "[platform]") {
  auto engine = make_engine();
  const Platform p = load_platform(*engine, platform_path("this-machine.xml"));
  CHECK(place_nodes(p, 1, Placement::OnePerHost) == std::vector{p.render_hosts[0]});
  const auto shared = place_nodes(p, 5, Placement::RoundRobin);
  CHECK(shared == std::vector<simgrid::s4u::Host*>(5, p.render_hosts[0]));
  CHECK_THROWS_AS(place_nodes(p, 0, Placement::RoundRobin), UserError);
}

TEST_CASE("host properties fall back to the enclosing zones", "[platform]") {
  auto engine = make_engine();
  const Platform p = load_platform(*engine, platform_path("paper-cluster-32.xml"));
  const simgrid::s4u::Host& node = *p.render_hosts[4];
  // Only the top zone has a description.
  CHECK_THAT(host_property(node, "description").value_or(""), Contains("Marchesin"));
  CHECK_FALSE(host_property(node, "no-such-key").has_value());
  CHECK_THROWS_WITH(host_property_number(p, node, "no-such-key"),
                    Contains("paper-cluster-32.xml") && Contains("node-4") &&
                        Contains("no-such-key"));
  CHECK_THROWS_WITH(host_property_number(p, node, "cpu"), Contains("not a number"));
}

TEST_CASE("network models: names, and selection only before the platform loads",
          "[platform][network]") {
  CHECK(parse_network_model("LV08") == NetworkModel::Lv08);
  CHECK(parse_network_model("exact") == NetworkModel::Exact);
  CHECK(parse_network_model("CM02") == NetworkModel::Cm02);
  CHECK(parse_network_model("cm02") == NetworkModel::Cm02);
  CHECK(to_string(NetworkModel::Exact) == "exact");
  CHECK(to_string(NetworkModel::Cm02) == "CM02");
  CHECK_THROWS_WITH(parse_network_model("ns3", SourceLocation{"<command line>", 0, "--network"}),
                    Contains("--network") && Contains("ns3"));
  CHECK_THROWS_AS(select_network_model(NetworkModel::Exact), InternalError);  // no Engine yet

  auto engine = make_engine(NetworkModel::Exact);
  load_platform(*engine, platform_path("this-machine.xml"));
  CHECK(network_factors().model == "CM02");
  CHECK_THROWS_AS(select_network_model(NetworkModel::Lv08), InternalError);
}
