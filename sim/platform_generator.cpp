#include "sim/platform_generator.h"

#include <pugixml.hpp>
#include <simgrid/s4u/Engine.hpp>
#include <simgrid/s4u/Host.hpp>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <regex>
#include <sstream>

#include "kernel/util/atomic_file.h"
#include "kernel/util/xml.h"
#include "sim/child_process.h"
#include "sim/network_check.h"
#include "sim/platform.h"

namespace sortlast::sim {

namespace {

constexpr const char* kMasterLink = "master-link";

// A positive decimal integer; nullopt for anything else.
std::optional<std::size_t> positive_integer(const std::string& text) {
  std::size_t value = 0;
  const char* end = text.data() + text.size();
  const auto [p, ec] = std::from_chars(text.data(), end, value);
  if (text.empty() || ec != std::errc() || p != end || value == 0) return std::nullopt;
  return value;
}

std::vector<std::string> split(const std::string& text, char separator) {
  std::vector<std::string> parts;
  std::istringstream in(text);
  for (std::string part; std::getline(in, part, separator);) parts.push_back(part);
  if (!text.empty() && text.back() == separator) parts.emplace_back();
  return parts;
}

// "a,b,c" as positive integers, exactly `count` of them if count > 0; nullopt otherwise.
std::optional<std::vector<std::size_t>> integer_list(const std::string& text, std::size_t count) {
  std::vector<std::size_t> values;
  for (const std::string& part : split(text, ',')) {
    const auto v = positive_integer(part);
    if (!v) return std::nullopt;
    values.push_back(*v);
  }
  if (values.empty() || (count > 0 && values.size() != count)) return std::nullopt;
  return values;
}

std::size_t product(const std::vector<std::size_t>& values) {
  std::size_t p = 1;
  for (const std::size_t v : values) p *= v;
  return p;
}

// SimGrid's torus: "X,Y,Z,..." (any number of dimensions).
std::optional<std::size_t> torus_hosts(const std::string& parameters) {
  const auto dims = integer_list(parameters, 0);
  return dims ? std::optional(product(*dims)) : std::nullopt;
}

// SimGrid's fat tree: "levels;down,...;up,...;links,...", one number per level in each list;
// the hosts are the product of the down-going port counts.
std::optional<std::size_t> fat_tree_hosts(const std::string& parameters) {
  const std::vector<std::string> parts = split(parameters, ';');
  if (parts.size() != 4) return std::nullopt;
  const auto levels = positive_integer(parts[0]);
  if (!levels) return std::nullopt;
  const auto down = integer_list(parts[1], *levels);
  if (!down || !integer_list(parts[2], *levels) || !integer_list(parts[3], *levels))
    return std::nullopt;
  return product(*down);
}

// SimGrid's dragonfly: "groups,links;chassis,links;routers,links;nodes"; the hosts are
// groups x chassis per group x routers per chassis x nodes per router.
std::optional<std::size_t> dragonfly_hosts(const std::string& parameters) {
  const std::vector<std::string> parts = split(parameters, ';');
  if (parts.size() != 4) return std::nullopt;
  std::size_t hosts = 1;
  for (std::size_t i = 0; i < 3; ++i) {
    const auto pair = integer_list(parts[i], 2);
    if (!pair) return std::nullopt;
    hosts *= (*pair)[0];
  }
  const auto nodes = positive_integer(parts[3]);
  return nodes ? std::optional(hosts * *nodes) : std::nullopt;
}

const char* topology_form(Topology topology) {
  switch (topology) {
    case Topology::FatTree:
      return "'LEVELS;DOWN,..;UP,..;LINKS,..' with one number per level in each list, e.g. "
             "'2;4,4;1,2;1,2' (16 hosts: the product of the DOWN counts)";
    case Topology::Torus:
      return "'X,Y,...', e.g. '4,4,2' (32 hosts: the product)";
    case Topology::Dragonfly:
      return "'GROUPS,LINKS;CHASSIS,LINKS;ROUTERS,LINKS;NODES', e.g. '2,1;2,1;2,1;4' (32 hosts: "
             "GROUPS x CHASSIS x ROUTERS x NODES)";
    case Topology::OneSwitch:
      break;
  }
  return "no parameters";
}

// SimGrid's value syntax: a number and one of `units` (SimGrid 3.32's unit tables); only a
// latency may be 0.
void check_value(const std::string& text, const std::vector<std::string>& units,
                 const SourceLocation& where, const std::string& what) {
  static const std::regex number(R"(([0-9]+\.?[0-9]*|\.[0-9]+)([eE][-+]?[0-9]+)?)");
  std::smatch m;
  const double value = std::strtod(text.c_str(), nullptr);
  const bool ok = std::regex_search(text, m, number, std::regex_constants::match_continuous) &&
                  std::find(units.begin(), units.end(), m.suffix().str()) != units.end() &&
                  (value > 0 || what == "latency");
  if (ok) return;
  std::string list;
  for (const std::string& u : units) list += (list.empty() ? "" : ", ") + u;
  throw UserError(where, "'" + text + "' is not a " + what + " (a number and one of " + list + ")");
}

const std::vector<std::string> kBandwidthUnits = {
    "Bps", "kBps", "MBps", "GBps", "TBps", "KiBps", "MiBps", "GiBps", "TiBps",
    "bps", "kbps", "Mbps", "Gbps", "Tbps", "Kibps", "Mibps", "Gibps", "Tibps"};
const std::vector<std::string> kLatencyUnits = {"s", "ms", "us", "ns", "ps"};
const std::vector<std::string> kSpeedUnits = {"f", "kf", "Mf", "Gf", "Tf", "Pf"};

SourceLocation option(const std::string& name) { return SourceLocation{"", 0, name}; }

std::string attr(const std::string& name, const std::string& value) {
  return " " + name + "=\"" + escape_attribute(value) + "\"";
}

// Text that may stand inside an XML comment, which must not hold "--" (options do).
std::string comment_safe(std::string text) {
  for (std::size_t at = text.find("--"); at != std::string::npos; at = text.find("--", at))
    text.replace(at, 2, "- -");
  return text;
}

std::string topology_attribute(Topology topology) {
  switch (topology) {
    case Topology::FatTree:
      return "FAT_TREE";
    case Topology::Torus:
      return "TORUS";
    case Topology::Dragonfly:
      return "DRAGONFLY";
    case Topology::OneSwitch:
      break;
  }
  return "FLAT";
}

// The router (one-switch) or host (the other topologies) through which the master's link joins
// the render hosts. SimGrid 3.32's FAT_TREE, TORUS and DRAGONFLY clusters have no router an
// outside route can name, so the master hangs off node-0's place in the topology.
std::string master_gateway(const PlatformDescription& d) {
  return d.topology == Topology::OneSwitch ? "switch" : "node-0";
}

std::string routes_comment(const PlatformDescription& d) {
  const std::string links = d.link.bandwidth + " per direction and " + d.link.latency +
                            " per link, " + d.link.sharing;
  if (d.topology == Topology::OneSwitch) {
    const std::string text = "Topology: one switch (router \"switch\"), every host on its own "
                             "link (" + links + "). node-i -> node-j crosses render_link_i_UP, ";
    if (!d.backbone) return text + "render_link_j_DOWN: no backbone, a non-blocking switch.";
    return text + "render_backbone, render_link_j_DOWN: every route between two hosts also "
                  "crosses one backbone of " + d.backbone->bandwidth + ", " +
           (d.backbone->shared ? "SHARED by all flows." : "FATPIPE (a cap per flow).");
  }
  return "Topology: SimGrid's " + topology_attribute(d.topology) + " cluster, topo_parameters \"" +
         d.topology_parameters + "\"; every link " + links +
         ", so a route's latency is its hop count times " + d.link.latency +
         ". SimGrid gives such a cluster no router, so the master's link joins node-0's place: "
         "master -> node-j crosses master-link, then node-0's route to node-j.";
}

// `text` as comment lines of at most 100 columns, each after the comment's indent.
std::string wrapped(const std::string& text) {
  const std::string indent = "       ";
  std::string out, line = indent;
  std::istringstream words(text);
  for (std::string word; words >> word;) {
    if (line.size() > indent.size() && line.size() + 1 + word.size() > 100) {
      out += line + "\n";
      line = indent;
    }
    line += (line.size() > indent.size() ? " " : "") + word;
  }
  return out + line + "\n";
}

std::string header_comment(const PlatformDescription& d) {
  std::string args;
  for (const std::string& a : d.arguments) args += " " + (a.starts_with("--") ? a.substr(2) : a);
  const std::string hosts =
      "Render hosts node-0 .. node-" + std::to_string(d.nodes - 1) + " and a master, each " +
      std::to_string(d.cpu.cores) + " cores at " + d.cpu.speed +
      " (reference operations per second; 1Gf = as fast as the calibration host): " +
      d.cpu.source + ". The master is one more host of the same kind, on a link of its own (" +
      kMasterLink + ").";
  return "  <!-- Generated by `sortlast platform` (sim/platform_generator.h; platforms/README.md,\n"
         "       \"Generated platforms\"); the zone's generated_by property is the command.\n" +
         wrapped(comment_safe("Options, without their dashes:" + args)) + "\n" +
         wrapped(comment_safe(hosts)) + wrapped(comment_safe(routes_comment(d))) +
         wrapped(comment_safe("Links: " + d.network_source + ".")) +
         wrapped(comment_safe("Loopbacks " + d.loopback_bandwidth + ", " + d.loopback_latency +
                              ", FATPIPE (a host-local message is a memory copy, not a network "
                              "transfer): " + d.loopback_source + ".")) +
         "  -->\n";
}

std::string properties(const CpuSpec& cpu, const std::string& role, const std::string& indent) {
  std::string out = indent + "<prop" + attr("id", "role") + attr("value", role) + "/>\n";
  for (const auto& [key, value] : cpu.properties)
    out += indent + "<prop" + attr("id", key) + attr("value", value) + "/>\n";
  return out;
}

std::string cluster_element(const PlatformDescription& d) {
  const std::string pad = "\n             ";
  std::string out = "    <cluster" + attr("id", "render") + attr("prefix", "node-") +
                    attr("suffix", "") + attr("radical", "0-" + std::to_string(d.nodes - 1));
  if (d.topology == Topology::OneSwitch)
    out += attr("router_id", "switch");
  else
    out += pad + attr("topology", topology_attribute(d.topology)).substr(1) +
           attr("topo_parameters", d.topology_parameters);
  out += pad + attr("speed", d.cpu.speed).substr(1) + attr("core", std::to_string(d.cpu.cores)) +
         pad + attr("bw", d.link.bandwidth).substr(1) + attr("lat", d.link.latency) +
         attr("sharing_policy", d.link.sharing);
  if (d.backbone)
    out += pad + attr("bb_bw", d.backbone->bandwidth).substr(1) + attr("bb_lat", "0us") +
           attr("bb_sharing_policy", d.backbone->shared ? "SHARED" : "FATPIPE");
  out += pad + attr("loopback_bw", d.loopback_bandwidth).substr(1) +
         attr("loopback_lat", d.loopback_latency) + ">\n";
  out += "      <!-- Cluster properties are copied onto every node (and the zone). -->\n";
  return out + properties(d.cpu, "render", "      ") + "    </cluster>\n";
}

std::string master_zone(const PlatformDescription& d) {
  return "    <zone id=\"master-zone\" routing=\"Full\">\n      <host id=\"master\"" +
         attr("speed", d.cpu.speed) + attr("core", std::to_string(d.cpu.cores)) + ">\n" +
         properties(d.cpu, "master", "        ") + "      </host>\n" +
         "      <link id=\"master-loopback\"" + attr("bandwidth", d.loopback_bandwidth) +
         attr("latency", d.loopback_latency) + " sharing_policy=\"FATPIPE\"/>\n" +
         "      <route src=\"master\" dst=\"master\"><link_ctn id=\"master-loopback\"/></route>\n"
         "    </zone>\n";
}

// The master's link and the two one-way routes through it: on a split-duplex link the direction
// depends on the way the message goes (DOWN: to the master, UP: from it).
std::string master_routes(const PlatformDescription& d) {
  const std::string gateway = master_gateway(d);
  const bool duplex = d.link.sharing == "SPLITDUPLEX";
  const auto route = [&](const std::string& src, const std::string& dst,
                         const std::string& gw_src, const std::string& gw_dst,
                         const std::string& direction) {
    return "    <zoneRoute" + attr("src", src) + attr("dst", dst) + attr("gw_src", gw_src) +
           attr("gw_dst", gw_dst) + " symmetrical=\"NO\">\n      <link_ctn" +
           attr("id", kMasterLink) + (duplex ? attr("direction", direction) : "") +
           "/>\n    </zoneRoute>\n";
  };
  return "    <link" + attr("id", kMasterLink) + attr("bandwidth", d.link.bandwidth) +
         attr("latency", d.link.latency) + attr("sharing_policy", d.link.sharing) + "/>\n" +
         route("render", "master-zone", gateway, "master", "DOWN") +
         route("master-zone", "render", "master", gateway, "UP");
}

}  // namespace

const std::vector<NetworkPreset>& network_presets() {
  static const std::vector<NetworkPreset> presets = {
      {"gige", {"125MBps", "25us"},
       "Gigabit Ethernet line rate (IEEE 802.3), full duplex; 50 us node to node through one "
       "switch, a typical MPI half round trip on GigE, split over the two links"},
      {"10gige", {"1.25GBps", "5us"},
       "10GBASE line rate (IEEE 802.3ae), full duplex; 10 us node to node with the kernel's TCP "
       "stack, a typical MPI half round trip on 10 GbE, split over the two links"},
      {"100gige", {"12.5GBps", "3us"},
       "100GBASE line rate (IEEE 802.3ba), full duplex; 6 us node to node with the kernel's TCP "
       "stack, a typical MPI half round trip on 100 GbE, split over the two links"},
      {"ib-edr", {"12.5GBps", "0.5us"},
       "InfiniBand EDR 4x data rate, 100 Gb/s, full duplex; 1 us node to node, a typical MPI "
       "half round trip on EDR through one switch, split over the two links"},
      {"ib-hdr", {"25GBps", "0.5us"},
       "InfiniBand HDR 4x data rate, 200 Gb/s, full duplex; 1 us node to node, a typical MPI "
       "half round trip on HDR through one switch, split over the two links"},
  };
  return presets;
}

const NetworkPreset& network_preset(std::string_view name, const SourceLocation& where) {
  std::string names;
  for (const NetworkPreset& p : network_presets()) {
    if (p.name == name) return p;
    names += (names.empty() ? "" : ", ") + p.name;
  }
  throw UserError(where, "unknown network preset '" + std::string(name) + "' (expected " + names +
                             ", or --bandwidth and --latency)");
}

Topology parse_topology(std::string_view name, const SourceLocation& where) {
  for (Topology t : {Topology::OneSwitch, Topology::FatTree, Topology::Torus, Topology::Dragonfly})
    if (to_string(t) == name) return t;
  throw UserError(where, "unknown topology '" + std::string(name) +
                             "' (expected one-switch, fat-tree, torus or dragonfly)");
}

std::string to_string(Topology topology) {
  switch (topology) {
    case Topology::OneSwitch:
      return "one-switch";
    case Topology::FatTree:
      return "fat-tree";
    case Topology::Torus:
      return "torus";
    case Topology::Dragonfly:
      return "dragonfly";
  }
  SL_CHECK(false);
  return {};
}

std::optional<std::size_t> topology_host_count(Topology topology, const std::string& parameters,
                                               const SourceLocation& where) {
  std::optional<std::size_t> hosts;
  switch (topology) {
    case Topology::OneSwitch:
      if (!parameters.empty())
        throw UserError(where, "one-switch takes no parameters (got '" + parameters + "')");
      return std::nullopt;
    case Topology::FatTree:
      hosts = fat_tree_hosts(parameters);
      break;
    case Topology::Torus:
      hosts = torus_hosts(parameters);
      break;
    case Topology::Dragonfly:
      hosts = dragonfly_hosts(parameters);
      break;
  }
  if (!hosts)
    throw UserError(where, "'" + parameters + "' are not " + to_string(topology) +
                               " parameters: expected " + topology_form(topology));
  return hosts;
}

Backbone parse_backbone(const std::string& text, const SourceLocation& where) {
  const std::size_t colon = text.find(':');
  Backbone b{text.substr(0, colon), true};
  const std::string policy = colon == std::string::npos ? "shared" : text.substr(colon + 1);
  if (policy != "shared" && policy != "fatpipe")
    throw UserError(where, "'" + policy + "' is not a backbone sharing policy (expected "
                                          "BANDWIDTH, BANDWIDTH:shared or BANDWIDTH:fatpipe)");
  b.shared = policy == "shared";
  check_value(b.bandwidth, kBandwidthUnits, where, "bandwidth");
  return b;
}

CpuSpec cpu_from_platform(const std::string& platform_file, const SourceLocation& where) {
  pugi::xml_document doc;
  if (!doc.load_file(platform_file.c_str()))
    throw UserError(where, "cannot read the platform '" + platform_file + "'");
  pugi::xml_node node = doc.select_node("//host[@id='node-0']").node();
  if (!node) node = doc.select_node("//cluster[@prefix='node-']").node();
  if (!node || !node.attribute("speed"))
    throw UserError(where, "'" + platform_file + "' declares no node-0 with a speed");
  CpuSpec cpu;
  cpu.speed = node.attribute("speed").value();
  cpu.cores = node.attribute("core").as_int(1);
  for (const pugi::xml_node prop : node.children("prop"))
    if (std::string(prop.attribute("id").value()) != "role")
      cpu.properties.emplace_back(prop.attribute("id").value(), prop.attribute("value").value());
  cpu.source = "node-0 of " + platform_file;
  return cpu;
}

void check_description(const PlatformDescription& d) {
  if (d.nodes < 1) throw UserError(option("--nodes"), "must be at least 1");
  if (d.cpu.cores < 1)
    throw UserError(option("--cores"), "must be at least 1, got " + std::to_string(d.cpu.cores));
  check_value(d.cpu.speed, kSpeedUnits, option("--speed"), "speed");
  check_value(d.link.bandwidth, kBandwidthUnits, option("--bandwidth"), "bandwidth");
  check_value(d.link.latency, kLatencyUnits, option("--latency"), "latency");
  check_value(d.loopback_bandwidth, kBandwidthUnits, option("--loopback"), "bandwidth");
  check_value(d.loopback_latency, kLatencyUnits, option("--loopback"), "latency");
  const SourceLocation params = option("--topology-params");
  if (d.topology != Topology::OneSwitch && d.topology_parameters.empty())
    throw UserError(params, to_string(d.topology) + " needs them: " +
                                topology_form(d.topology));
  const auto hosts = topology_host_count(d.topology, d.topology_parameters, params);
  if (hosts && *hosts != d.nodes)
    throw UserError(params, "the parameters '" + d.topology_parameters + "' give a " +
                                to_string(d.topology) + " of " + std::to_string(*hosts) +
                                " hosts but --nodes is " + std::to_string(d.nodes));
  if (d.backbone && d.topology != Topology::OneSwitch)
    throw UserError(option("--backbone"), "only the one-switch topology has a backbone (" +
                                              to_string(d.topology) + " has its own links)");
}

std::string platform_text(const PlatformDescription& d) {
  check_description(d);
  std::string command = "sortlast platform";
  for (const std::string& a : d.arguments) command += " " + a;
  const std::string description = std::to_string(d.nodes) + " nodes of " +
                                  std::to_string(d.cpu.cores) + " cores at " + d.cpu.speed +
                                  ", " + to_string(d.topology) + ", links " + d.link.bandwidth +
                                  " and " + d.link.latency;
  return "<?xml version='1.0'?>\n"
         "<!DOCTYPE platform SYSTEM \"https://simgrid.org/simgrid.dtd\">\n"
         "<platform version=\"4.1\">\n" +
         header_comment(d) + "  <zone" + attr("id", d.name) + " routing=\"Full\">\n" +
         "    <prop id=\"description\"" + attr("value", description) + "/>\n" +
         "    <prop id=\"generated_by\"" + attr("value", command) + "/>\n\n" +
         cluster_element(d) + "\n" + master_zone(d) + "\n" + master_routes(d) +
         "  </zone>\n</platform>\n";
}


namespace {

// In a child process: loads `file` as the simulator would and checks it is what `d` describes.
// Returns the exit status; the reason for a refusal goes to `fd`.
int check_in_child(const std::string& file, const PlatformDescription& d, int fd) {
  static char arg0[] = "sortlast";
  static char arg1[] = "--log=root.thresh:warning";
  static char* argv[] = {arg0, arg1, nullptr};
  static int argc = 2;
  try {
    simgrid::s4u::Engine engine(&argc, argv);
    const Platform p = load_platform(engine, file);
    SL_CHECK_EQ(p.render_hosts.size(), d.nodes);
    SL_CHECK_EQ(p.master->get_core_count(), d.cpu.cores);
    for (simgrid::s4u::Host* h : p.render_hosts) {
      SL_CHECK_EQ(h->get_core_count(), d.cpu.cores);
      SL_CHECK(!route_summary(*h, *p.master).links.empty());
      SL_CHECK(!route_summary(*p.master, *h).links.empty());
    }
    return 0;
  } catch (const std::exception& e) {
    write_all(fd, e.what());
    return 1;
  }
}

}  // namespace

void write_platform(const PlatformDescription& d, const std::string& out, bool force) {
  if (simgrid::s4u::Engine::has_instance())
    throw InternalError("write_platform: this process has an Engine; the checking child would "
                        "inherit it, and SimGrid allows one per process");
  const std::string text = platform_text(d);
  std::error_code ec;
  if (!force && std::filesystem::exists(out, ec))
    throw UserError(SourceLocation{out, 0, "--out"},
                    "exists; pass --force to overwrite it or choose another --out");
  AtomicFileSet files("platform file");
  files.stage_text(out, text);
  const std::string staged = temporary_sibling(out);
  const ChildProcess child = start_child_process(
      [&](int fd) { return check_in_child(staged, d, fd); }, true,
      "a process to load the generated platform");
  std::string why;
  read_available(child.fd, why);
  ::close(child.fd);
  const int status = wait_for_child(child.pid);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0)
    throw UserError(SourceLocation{out, 0, "--out"},
                    "SimGrid does not load the platform these options describe, so it was not "
                    "written: " + (why.empty() ? std::string("the check died") : why));
  files.commit();
}

}  // namespace sortlast::sim
