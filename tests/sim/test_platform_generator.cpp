// `sortlast platform` (sim/platform_generator.h): each topology generated and loaded with the
// hosts, cores, speed and routes it promises, the network presets' numbers, refused options
// named, and the shipped platforms reproduced (same hosts, properties and routes).
#include <catch2/catch.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <map>
#include <simgrid/s4u/Link.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "kernel/util/error.h"
#include "sim/child_process.h"
#include "sim/network_check.h"
#include "sim/platform.h"
#include "sim/platform_generator.h"
#include "sim_test_support.h"

using namespace sortlast;
using namespace sortlast::sim;
using namespace sortlast::sim::test;
using Catch::Matchers::Contains;
using Catch::Matchers::WithinAbs;

namespace {

// A description of `nodes` hosts at 1Gf on gige links.
PlatformDescription gige(std::size_t nodes, Topology topology = Topology::OneSwitch,
                         const std::string& parameters = "") {
  PlatformDescription d;
  d.name = "generated";
  d.nodes = nodes;
  d.cpu.properties = {{"calibration", "reference"}};
  d.link = network_preset("gige", {}).link;
  d.topology = topology;
  d.topology_parameters = parameters;
  return d;
}

// Writes `d` (checked in a child process by write_platform, before this process has an
// Engine: the child would inherit it), then loads it here into the new `engine`.
Platform generate_and_load(const PlatformDescription& d, const TempFile& file,
                           std::unique_ptr<simgrid::s4u::Engine>& engine) {
  write_platform(d, file.path().string(), true);
  engine = make_engine();
  return load_platform(*engine, file.path());
}

void check_hosts(const Platform& p, std::size_t nodes, int cores, double speed) {
  REQUIRE(p.render_hosts.size() == nodes);
  REQUIRE(p.master != nullptr);
  for (simgrid::s4u::Host* h : p.render_hosts) {
    INFO(h->get_name());
    CHECK(h->get_core_count() == cores);
    CHECK(h->get_speed() == speed);
    CHECK(host_property(*h, "role") == "render");
  }
  CHECK(p.master->get_core_count() == cores);
  CHECK(p.master->get_speed() == speed);
  CHECK(host_property(*p.master, "role") == "master");
}

// Every link of a gige topology has 25 us: a route's latency is 25 us per link it crosses.
RouteSummary gige_route(simgrid::s4u::Host* src, simgrid::s4u::Host* dst) {
  const RouteSummary r = route_summary(*src, *dst);
  INFO(src->get_name() << " -> " << dst->get_name() << ": " << r.to_string());
  CHECK_FALSE(r.links.empty());
  CHECK(r.bandwidth == 125e6);
  CHECK_THAT(r.latency, WithinAbs(25e-6 * double(r.links.size()), 1e-15));
  return r;
}

// The master joins a hierarchical topology at node-0's place: its routes are its own link plus
// node-0's.
void check_master_at_node_0(const Platform& p) {
  const auto& n = p.render_hosts;
  CHECK(gige_route(p.master, n[0]).links.size() == 1);
  CHECK(gige_route(n[0], p.master).links.size() == 1);
  for (simgrid::s4u::Host* h : {n[1], n.back()}) {
    CHECK(gige_route(p.master, h).links.size() == 1 + gige_route(n[0], h).links.size());
    CHECK(gige_route(h, p.master).links.size() == 1 + gige_route(h, n[0]).links.size());
  }
  for (simgrid::s4u::Host* h : n) CHECK(route_summary(*h, *h).links.size() == 1);  // loopback
}

}  // namespace

TEST_CASE("generator: one switch on gige, 2 links and 50 us node to node and to the master",
          "[platform][generator]") {
  const TempFile file("one-switch.xml", "");
  std::unique_ptr<simgrid::s4u::Engine> engine;
  const Platform p = generate_and_load(gige(8), file, engine);
  check_hosts(p, 8, 2, 1e9);
  CHECK(host_property(*p.render_hosts[3], "calibration") == "reference");
  const auto& n = p.render_hosts;
  for (auto [src, dst] : {std::pair{n[0], n[7]}, {n[5], n[2]}, {n[4], p.master}, {p.master, n[6]}})
    CHECK(gige_route(src, dst).links.size() == 2);
  const RouteSummary self = route_summary(*n[2], *n[2]);
  CHECK(self.links.size() == 1);
  CHECK(self.bandwidth == 3.2e9);
}

TEST_CASE("generator: a fat tree of 16 hosts, 2 links within a leaf switch and 4 across",
          "[platform][generator]") {
  const TempFile file("fat-tree.xml", "");
  std::unique_ptr<simgrid::s4u::Engine> engine;
  // Two levels: 4 leaf switches of 4 hosts, each joined to 2 top switches by 2 links each.
  const Platform p =
      generate_and_load(gige(16, Topology::FatTree, "2;4,4;1,2;1,2"), file, engine);
  check_hosts(p, 16, 2, 1e9);
  const auto& n = p.render_hosts;
  CHECK(gige_route(n[0], n[1]).links.size() == 2);
  CHECK(gige_route(n[0], n[15]).links.size() == 4);
  CHECK(gige_route(n[13], n[6]).links.size() == 4);
  check_master_at_node_0(p);
}

TEST_CASE("generator: a 4 x 4 torus, one link per hop with wrap-around",
          "[platform][generator]") {
  const TempFile file("torus.xml", "");
  std::unique_ptr<simgrid::s4u::Engine> engine;
  const Platform p = generate_and_load(gige(16, Topology::Torus, "4,4"), file, engine);
  check_hosts(p, 16, 2, 1e9);
  const auto& n = p.render_hosts;
  CHECK(gige_route(n[0], n[1]).links.size() == 1);
  CHECK(gige_route(n[0], n[2]).links.size() == 2);
  CHECK(gige_route(n[0], n[3]).links.size() == 1);   // around the ring
  CHECK(gige_route(n[0], n[5]).links.size() == 2);   // one hop in each dimension
  CHECK(gige_route(n[0], n[10]).links.size() == 4);  // the farthest: 2 + 2
  check_master_at_node_0(p);
}

TEST_CASE("generator: a dragonfly of 2 groups x 2 chassis x 2 routers x 2 nodes",
          "[platform][generator]") {
  const TempFile file("dragonfly.xml", "");
  std::unique_ptr<simgrid::s4u::Engine> engine;
  const Platform p = generate_and_load(gige(16, Topology::Dragonfly, "2,1;2,1;2,1;2"), file,
                                       engine);
  check_hosts(p, 16, 2, 1e9);
  const auto& n = p.render_hosts;
  // Hosts of one router meet there; other routers are farther, other groups farther still.
  const std::size_t same_router = gige_route(n[0], n[1]).links.size();
  const std::size_t other_group = gige_route(n[0], n[15]).links.size();
  CHECK(same_router == 2);
  CHECK(other_group > gige_route(n[0], n[2]).links.size());
  check_master_at_node_0(p);
}

TEST_CASE("generator: the CPU of a target platform, and cores and speed from the options",
          "[platform][generator]") {
  const CpuSpec paper = cpu_from_platform(platform_path("paper-cluster-32.xml").string(), {});
  CHECK(paper.speed == "0.353761Gf");
  CHECK(paper.cores == 2);
  const std::vector<std::pair<std::string, std::string>> props = {
      {"cpu", "2x AMD Opteron 252, 2.6 GHz, 1 core each"},
      {"calibration", "paper"},
      {"paper_single_processor_ms", "2140"}};
  CHECK(paper.properties == props);
  const CpuSpec xeon = cpu_from_platform(platform_path("xeon-e5345-8core.xml").string(), {});
  CHECK(xeon.cores == 8);
  CHECK(xeon.speed == "0.382155Gf");

  PlatformDescription d = gige(4);
  d.cpu = paper;
  d.cpu.cores = 3;
  const TempFile file("target.xml", "");
  std::unique_ptr<simgrid::s4u::Engine> engine;
  const Platform p = generate_and_load(d, file, engine);
  check_hosts(p, 4, 3, 0.353761e9);
  CHECK(host_property_number(p, *p.master, "paper_single_processor_ms") == 2140);
  CHECK(host_property(*p.render_hosts[1], "calibration") == "paper");
}

TEST_CASE("generator: the presets' numbers", "[platform][generator]") {
  // name -> bandwidth per direction, latency per link (platforms/README.md, "Generated platforms")
  const std::map<std::string, std::pair<std::string, std::string>> expected = {
      {"gige", {"125MBps", "25us"}},      {"10gige", {"1.25GBps", "5us"}},
      {"100gige", {"12.5GBps", "3us"}},   {"ib-edr", {"12.5GBps", "0.5us"}},
      {"ib-hdr", {"25GBps", "0.5us"}}};
  REQUIRE(network_presets().size() == expected.size());
  for (const NetworkPreset& p : network_presets()) {
    INFO(p.name);
    REQUIRE(expected.count(p.name) == 1);
    CHECK(p.link.bandwidth == expected.at(p.name).first);
    CHECK(p.link.latency == expected.at(p.name).second);
    CHECK(p.link.sharing == "SPLITDUPLEX");
    CHECK_FALSE(p.source.empty());
  }
  CHECK_THROWS_WITH(network_preset("infiniband", {"", 0, "--network"}),
                    Contains("--network") && Contains("'infiniband'") && Contains("ib-edr"));
}

TEST_CASE("generator: inconsistent options are refused, naming the option",
          "[platform][generator][errors]") {
  const auto refused = [](const PlatformDescription& d, const std::string& option,
                          const std::string& what) {
    CHECK_THROWS_WITH(platform_text(d), Contains(option) && Contains(what));
  };
  refused(gige(32, Topology::Torus, "4,4"), "--topology-params", "16 hosts but --nodes is 32");
  refused(gige(16, Topology::FatTree, "2;4,4;1,2"), "--topology-params", "LEVELS;DOWN");
  refused(gige(16, Topology::FatTree, "2;4,4;1,2;1"), "--topology-params", "LEVELS;DOWN");
  refused(gige(16, Topology::Dragonfly, "2,1;2,1;2;4"), "--topology-params", "GROUPS,LINKS");
  refused(gige(16, Topology::Dragonfly, "2,1;2,1;2,1;8"), "--topology-params", "64 hosts");
  refused(gige(16, Topology::Torus, "4,x"), "--topology-params", "'4,x'");
  refused(gige(16, Topology::Torus), "--topology-params", "torus needs them");
  refused(gige(16, Topology::OneSwitch, "4,4"), "--topology-params", "no parameters");
  refused(gige(0), "--nodes", "at least 1");
  PlatformDescription d = gige(16, Topology::Torus, "4,4");
  d.backbone = Backbone{"125MBps", true};
  refused(d, "--backbone", "only the one-switch");
  d = gige(4);
  d.link.bandwidth = "125MB";
  refused(d, "--bandwidth", "'125MB' is not a bandwidth");
  d = gige(4);
  d.cpu.speed = "0Gf";
  refused(d, "--speed", "'0Gf' is not a speed");
  d = gige(4);
  d.link.latency = "25";
  refused(d, "--latency", "'25' is not a latency");
  d = gige(4);
  d.cpu.cores = 0;
  refused(d, "--cores", "at least 1");
  CHECK_THROWS_WITH(parse_topology("mesh", {"", 0, "--topology"}),
                    Contains("--topology") && Contains("'mesh'"));
  CHECK_THROWS_WITH(parse_backbone("125MBps:half", {"", 0, "--backbone"}),
                    Contains("--backbone") && Contains("'half'"));
  CHECK(parse_backbone("1GBps:fatpipe", {}).shared == false);
  CHECK(parse_backbone("1GBps", {}).shared == true);
}

namespace {

// `sortlast platform ARGS` (the real executable): its exit status, its output in `log`.
int platform_command(const std::string& args, std::string& log) {
  const fs::path out = fs::temp_directory_path() /
                       ("sortlast-platform-" + std::to_string(::getpid()) + ".log");
  const std::string cmd = std::string(SORTLAST_BINARY_DIR) + "/sortlast platform " + args +
                          " >" + out.string() + " 2>&1";
  const int raw = std::system(cmd.c_str());
  log = file_text(out);
  fs::remove(out);
  return WIFEXITED(raw) ? WEXITSTATUS(raw) : 128;
}

std::string describe_host(const simgrid::s4u::Host& h) {
  std::ostringstream out;
  out.precision(17);
  out << h.get_name() << " speed " << h.get_speed() << " cores " << h.get_core_count();
  std::map<std::string, std::string> sorted;
  for (const auto& [key, value] : *h.get_properties()) sorted[key] = value;
  for (const auto& [key, value] : sorted) out << " " << key << "=" << value;
  return out.str() + "\n";
}

// A route as the network model sees it: its links (name and sharing policy), their latency
// sum and the bottleneck bandwidth.
std::string describe_route(const simgrid::s4u::Host& src, const simgrid::s4u::Host& dst) {
  const RouteSummary r = route_summary(src, dst);
  std::ostringstream out;
  out.precision(17);
  out << src.get_name() << " -> " << dst.get_name() << ":";
  for (const std::string& name : r.links)
    out << " " << name << "/" << int(simgrid::s4u::Link::by_name(name)->get_sharing_policy());
  out << " latency " << r.latency << " bandwidth " << r.bandwidth << "\n";
  return out.str();
}

// Every host, and the routes between every pair of hosts (up to 64 nodes; beyond, each node to
// two others), each node to and from the master, and every loopback.
std::string describe_platform(const Platform& p) {
  std::string out;
  const auto& n = p.render_hosts;
  for (simgrid::s4u::Host* h : n) out += describe_host(*h);
  out += describe_host(*p.master);
  for (std::size_t i = 0; i < n.size(); ++i) {
    if (n.size() <= 64) {
      for (simgrid::s4u::Host* h : n) out += describe_route(*n[i], *h);
    } else {
      out += describe_route(*n[i], *n[(i * 37 + 1) % n.size()]);
      out += describe_route(*n[i], *n[n.size() - 1 - i]) + describe_route(*n[i], *n[i]);
    }
    out += describe_route(*n[i], *p.master) + describe_route(*p.master, *n[i]);
  }
  return out + describe_route(*p.master, *p.master);
}

// describe_platform of `file`, loaded in a child process (one Engine per process).
std::string described_in_child(const fs::path& file) {
  const ChildProcess child = start_child_process(
      [&](int fd) {
        static char arg0[] = "sortlast_sim_tests";
        static char arg1[] = "--log=root.thresh:warning";
        static char* argv[] = {arg0, arg1, nullptr};
        static int argc = 2;
        simgrid::s4u::Engine engine(&argc, argv);
        write_all(fd, describe_platform(load_platform(engine, file)));
        return 0;
      },
      false, "a process to read a platform");
  std::string text;
  read_available(child.fd, text);
  ::close(child.fd);
  const int status = wait_for_child(child.pid);
  REQUIRE(WIFEXITED(status));
  REQUIRE(WEXITSTATUS(status) == 0);
  return text;
}

// `sortlast platform ARGS --name STEM --out DIR/NAME`'s file, described (describe_platform).
std::string generated_description(const std::string& name, const std::string& args) {
  const TempFile generated(name, "");
  std::string log;
  const int status = platform_command(args + " --name " + fs::path(name).stem().string() +
                                          " --out " + generated.path().string() + " --force",
                                      log);
  INFO(log);
  REQUIRE(status == 0);
  return described_in_child(generated.path());
}

// The shipped file `name` and the one `sortlast platform ARGS` writes have the same hosts
// (names, speeds, cores, properties) and routes (links, sharing policies, latency, bandwidth).
// Returns the shipped file's description.
std::string check_reproduced(const std::string& name, const std::string& args) {
  const std::string shipped = described_in_child(platform_path(name));
  REQUIRE(shipped.size() > 1000);
  CHECK(generated_description(name, args) == shipped);
  return shipped;
}

const std::string kPaperCpu = "--target " + platform_path("paper-cluster-32.xml").string();

}  // namespace

TEST_CASE("generator: paper-cluster-32.xml reproduced, and not by other links",
          "[platform][generator][shipped]") {
  const std::string shipped =
      check_reproduced("paper-cluster-32.xml", "--nodes 32 --network gige " + kPaperCpu);
  // The comparison can fail: 10gige links are not the GigE file's.
  CHECK(generated_description("paper-cluster-32.xml",
                              "--nodes 32 --network 10gige " + kPaperCpu) != shipped);
}

TEST_CASE("generator: paper-cluster-64.xml reproduced", "[platform][generator][shipped]") {
  check_reproduced("paper-cluster-64.xml", "--nodes 64 --network gige " + kPaperCpu);
}

TEST_CASE("generator: paper-cluster-256.xml reproduced", "[platform][generator][shipped]") {
  check_reproduced("paper-cluster-256.xml", "--nodes 256 --network gige " + kPaperCpu);
}

TEST_CASE("generator: paper-cluster-1024.xml reproduced", "[platform][generator][shipped]") {
  check_reproduced("paper-cluster-1024.xml", "--nodes 1024 --network gige " + kPaperCpu);
}

TEST_CASE("generator: ten-gige-cluster-1024.xml reproduced", "[platform][generator][shipped]") {
  check_reproduced("ten-gige-cluster-1024.xml", "--nodes 1024 --network 10gige " + kPaperCpu);
}

TEST_CASE("generator: the scaling study's 4096-node files reproduced",
          "[platform][generator][shipped]") {
  check_reproduced("paper-cluster-4096.xml", "--nodes 4096 --network gige " + kPaperCpu);
  check_reproduced("ib-edr-cluster-4096.xml", "--nodes 4096 --network ib-edr " + kPaperCpu);
}

TEST_CASE("generator: paper-cluster-32-shared.xml reproduced", "[platform][generator][shipped]") {
  check_reproduced("paper-cluster-32-shared.xml",
                   "--nodes 32 --network gige --backbone 125MBps:shared " + kPaperCpu);
}

TEST_CASE("sortlast platform: the header names the options, an existing file needs --force",
          "[platform][generator][cli]") {
  const TempFile out("cli.xml", "");
  fs::remove(out.path());
  std::string log;
  const std::string args = "--nodes 16 --network ib-hdr --topology torus --topology-params 4,4 "
                           "--out " + out.path().string();
  REQUIRE(platform_command(args, log) == 0);
  const std::string text = file_text(out.path());
  CHECK_THAT(text, Contains("Options, without their dashes: nodes 16 network ib-hdr topology "
                            "torus"));
  CHECK_THAT(text, Contains("generated_by\" value=\"sortlast platform --nodes 16 --network "
                            "ib-hdr --topology torus --topology-params 4,4 --out"));
  CHECK_THAT(text, Contains("InfiniBand HDR") && Contains("topology=\"TORUS\""));
  CHECK(platform_command(args, log) == 2);
  CHECK_THAT(log, Contains("--force"));
  CHECK(file_text(out.path()) == text);
  CHECK(platform_command(args + " --force", log) == 0);
  // Parameters that do not give --nodes hosts: exit 2 naming the option, nothing written.
  const std::string bad = out.path().string() + ".bad.xml";
  CHECK(platform_command("--nodes 32 --network gige --topology torus --topology-params 4,4 "
                         "--out " + bad, log) == 2);
  CHECK_THAT(log, Contains("--topology-params") && Contains("16 hosts but --nodes is 32"));
  CHECK_FALSE(fs::exists(bad));
}

TEST_CASE("count_render_hosts reads node-0 .. node-<n-1> from the XML, without an Engine",
          "[platform][generator]") {
  CHECK(count_render_hosts(platform_path("paper-cluster-32.xml")) == 32u);
  CHECK(count_render_hosts(platform_path("ten-gige-cluster-1024.xml")) == 1024u);
  CHECK(count_render_hosts(platform_path("xeon-e5345-8core.xml")) == 1u);
  // Hosts and clusters together, SimGrid's radical lists; counting stops at the first gap.
  const TempFile mixed("mixed.xml", platform_xml(R"(
    <host id="node-0" speed="1Gf"/>
    <cluster id="c" prefix="node-" suffix="" radical="1-3,5" speed="1Gf" bw="1GBps" lat="1us"/>
    <host id="master" speed="1Gf"/>
)"));
  CHECK(count_render_hosts(mixed.path()) == 4u);
  const TempFile broken("broken.xml", "<platform><host id=\"node-0\"");
  CHECK_FALSE(count_render_hosts(broken.path()).has_value());
  CHECK_FALSE(count_render_hosts("no/such/platform.xml").has_value());
  CHECK(simgrid::s4u::Engine::has_instance() == false);
}
