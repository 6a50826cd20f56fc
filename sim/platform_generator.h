// SimGrid platform files written from a description (`sortlast platform`; platforms/README.md,
// "Generated platforms"): N render hosts node-0 .. node-<N-1> and a master, on one switch or on
// one of SimGrid's own cluster topologies (fat tree, torus, dragonfly), following every
// convention load_platform checks (sim/platform.h).
//
// Units are SimGrid's, kept as the user wrote them so that the file says what was asked: speeds
// in reference operations per second ("1Gf" = as fast as the calibration host), bandwidths in
// bytes per second ("125MBps"), latencies per link ("25us").
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "kernel/util/error.h"

namespace sortlast::sim {

// The numbers of every network link of a platform (each link of the topology, the master's).
struct LinkSpec {
  std::string bandwidth;                // per direction, e.g. "125MBps"
  std::string latency;                  // per link, e.g. "25us"
  std::string sharing = "SPLITDUPLEX";  // SimGrid sharing policy: SPLITDUPLEX, SHARED, FATPIPE
};

// A named network (platforms/README.md, "Generated platforms", gives each one's sources).
struct NetworkPreset {
  std::string name;    // "gige", "10gige", "100gige", "ib-edr", "ib-hdr"
  LinkSpec link;
  std::string source;  // one sentence for the generated file's header
};

const std::vector<NetworkPreset>& network_presets();
// The preset called `name`; UserError at `where` listing the presets otherwise.
const NetworkPreset& network_preset(std::string_view name, const SourceLocation& where);

enum class Topology {
  OneSwitch,  // a flat <cluster> on one switch: no backbone = non-blocking (the shipped files)
  FatTree,    // <cluster topology="FAT_TREE">
  Torus,      // <cluster topology="TORUS">
  Dragonfly,  // <cluster topology="DRAGONFLY">
};

// "one-switch", "fat-tree", "torus" or "dragonfly"; UserError at `where` otherwise.
Topology parse_topology(std::string_view name, const SourceLocation& where);
std::string to_string(Topology topology);

// The render hosts' processors (the master is one more of them).
struct CpuSpec {
  std::string speed = "1Gf";  // reference operations per second, SimGrid units
  int cores = 2;              // >= 1
  // Host properties besides `role` (which the generator sets), in order: e.g. calibration, cpu,
  // paper_single_processor_ms.
  std::vector<std::pair<std::string, std::string>> properties;
  std::string source;  // where the speed comes from, for the header
};

// The processors of `platform_file`'s render hosts: the speed and core attributes as written,
// and their properties but `role`, from the <cluster> or the <host id="node-0"> that declares
// node-0. UserError at `where` (the option naming the file) if there is none or no speed.
CpuSpec cpu_from_platform(const std::string& platform_file, const SourceLocation& where);

// A backbone every route between two hosts crosses besides their own links (one-switch only).
struct Backbone {
  std::string bandwidth;  // e.g. "125MBps"
  bool shared = true;     // SHARED (all flows share it) or FATPIPE (each flow gets all of it)
};

// "BW", "BW:shared" or "BW:fatpipe"; UserError at `where` otherwise.
Backbone parse_backbone(const std::string& text, const SourceLocation& where);

struct PlatformDescription {
  std::string name;  // the zone's id
  std::size_t nodes = 0;
  CpuSpec cpu;
  LinkSpec link;
  std::string network_source;  // where the link numbers come from, for the header
  // The hosts' loopbacks: a host-local message is a memory copy (platforms/README.md).
  std::string loopback_bandwidth = "3.2GBps";
  std::string loopback_latency = "1us";
  std::string loopback_source = "the default, the paper's node: half the 6.4 GB/s peak of "
                                "dual-channel DDR-400, since a copy reads and writes";
  Topology topology = Topology::OneSwitch;
  std::string topology_parameters;  // SimGrid's topo_parameters; empty for one-switch
  std::optional<Backbone> backbone;
  std::vector<std::string> arguments;  // the command's arguments, for the header
};

// The render hosts SimGrid's topo_parameters give `topology` (one-switch: nullopt, any count).
// UserError at `where` naming the expected form if the parameters are malformed.
std::optional<std::size_t> topology_host_count(Topology topology, const std::string& parameters,
                                               const SourceLocation& where);

// UserError naming the option (--nodes, --topology-params, --backbone, --cores) when the
// description is inconsistent, e.g. topology parameters that do not give --nodes hosts.
void check_description(const PlatformDescription& description);

// The platform file's text, a SimGrid 4.1 platform (checks the description first).
std::string platform_text(const PlatformDescription& description);

// Writes platform_text to `out` atomically: the text goes to a temporary sibling, which a forked
// child (SimGrid allows one Engine per process; the caller's process need not have one, and a
// SimGrid abort cannot take it down) loads with load_platform and checks (node count, cores, a
// route both ways between the master and every node) before it is renamed into place. An
// existing `out` is refused unless `force`. UserError naming the option or the file otherwise;
// InternalError if this process already has an Engine (the child would inherit it).
void write_platform(const PlatformDescription& description, const std::string& out, bool force);

}  // namespace sortlast::sim
