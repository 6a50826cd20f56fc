// Platform files for the simulator: loading one into the Engine, the hosts' roles, per-host
// properties, and the choice of network model (which must come before the platform loads).
//
// Conventions every file in platforms/ follows (platforms/README.md), checked on load:
//  - the render hosts are named "node-<i>", i = 0 .. n-1 without gaps (n >= 1);
//  - exactly one host is named "master" (it gathers the final image);
//  - every host has a loopback route, so host-local messages never cross a network link.
// Host speeds are in reference operations per second (1 operation = 1 ns on one core of the
// calibration host), link bandwidths in bytes per second, latencies in seconds.
#pragma once

#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "kernel/util/error.h"

namespace simgrid::s4u {
class Engine;
class Host;
}  // namespace simgrid::s4u

namespace sortlast::sim {

// Which SimGrid network model prices the transfers (platforms/README.md, "Network model").
enum class NetworkModel {
  // SimGrid's default (LV08): a flow pays 13.01 x its route latency and gets 0.97 x its
  // bottleneck bandwidth, bounded by a 4 MiB TCP window, plus 5 % reverse cross traffic.
  Lv08,
  // CM02 without TCP window bound nor cross traffic: a lone transfer of S bytes takes exactly
  // route latency + S / bottleneck bandwidth. For hand-checkable runs and tests.
  Exact,
  // Plain CM02 with SimGrid's defaults: factors 1 and 1, but the 4 MiB TCP window bound
  // (rate <= TCP-gamma / (2 x route latency)) and 5 % reverse cross traffic, as LV08 has.
  Cm02,
};

std::string to_string(NetworkModel model);  // "LV08", "exact" or "CM02"
// Accepts "LV08"/"lv08", "exact" and "CM02"/"cm02"; UserError at `where` otherwise.
NetworkModel parse_network_model(std::string_view name, const SourceLocation& where = {});

// Sets network/model (for Exact also network/TCP-gamma:0 and network/crosstraffic:0) on the
// existing Engine. Call it before load_platform: SimGrid builds the model when the platform
// loads, so a later change would not apply. InternalError if no Engine exists or a platform is
// already loaded.
void select_network_model(NetworkModel model);

// A loaded platform, as the simulator sees it. The hosts belong to the Engine.
struct Platform {
  std::filesystem::path file;                     // as the user gave it, for messages
  std::vector<simgrid::s4u::Host*> render_hosts;  // render_hosts[i] is "node-<i>"
  simgrid::s4u::Host* master = nullptr;           // the host named "master"
};

// Loads `file` into `engine` (once per Engine) and checks the conventions above. UserError
// naming the file if it is missing, does not parse, or breaks a convention.
Platform load_platform(simgrid::s4u::Engine& engine, const std::filesystem::path& file);

// UserError naming the platform file and both numbers unless it has >= `count` render hosts.
void require_render_hosts(const Platform& platform, std::size_t count);

// The render hosts node-0 .. node-<n-1> a platform file declares (its <host id> and the hosts of
// its <cluster prefix radical suffix>), read with pugixml and without an Engine, so that a parent
// process can check every configuration's platform before forking any simulation. nullopt when
// the file cannot be read or parsed: load_platform says why, in the child.
std::optional<std::size_t> count_render_hosts(const std::filesystem::path& file);

// How simulated nodes map onto render hosts.
enum class Placement {
  OnePerHost,  // node i on node-<i>; needs count <= render hosts (UserError otherwise)
  // node i on node-<i mod n>: several nodes share a host's cores and talk through its
  // loopback, as N processes on one machine do (this-machine.xml, "N processes").
  RoundRobin,
};

// The host of each of `count` simulated nodes (count >= 1).
std::vector<simgrid::s4u::Host*> place_nodes(const Platform& platform, std::size_t count,
                                             Placement placement);

// Property `key` of a host, from the host itself, else from the nearest enclosing zone that
// defines it (a zone's <prop> describes all its hosts); nullopt if none does.
std::optional<std::string> host_property(const simgrid::s4u::Host& host, const std::string& key);

// host_property, required and parsed as a finite number; UserError naming the platform file,
// the host and the key otherwise.
double host_property_number(const Platform& platform, const simgrid::s4u::Host& host,
                            const std::string& key);

}  // namespace sortlast::sim
