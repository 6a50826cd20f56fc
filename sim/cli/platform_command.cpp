// `sortlast platform --nodes N [--cores C] [--speed S | --target FILE] [--network PRESET |
// --bandwidth B --latency L] [--topology T --topology-params P] [--backbone B[:shared]]
// --out FILE.xml`: writes a SimGrid platform from a description (sim/platform_generator.h;
// platforms/README.md, "Generated platforms"), checked by loading it before it is renamed into
// place.
#include <cstdio>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "kernel/util/error.h"
#include "sim/cli/commands.h"
#include "sim/platform_generator.h"

namespace sortlast::cli {

namespace {

struct PlatformOptions {
  std::size_t nodes = 0;
  std::optional<int> cores;
  std::string speed, target;
  std::string network, bandwidth, latency;
  std::string loopback = "3.2GBps:1us";
  std::string topology = "one-switch", topology_parameters;
  std::string backbone, name, out;
  bool force = false;
};

sim::CpuSpec cpu(const PlatformOptions& o) {
  sim::CpuSpec c;
  if (!o.target.empty()) {
    c = sim::cpu_from_platform(o.target, option_location("--target"));
  } else if (o.speed.empty() || o.speed == "1Gf") {
    c.properties = {{"calibration", "reference"}};
    c.source = "the default speed, calibration=\"reference\"";
  } else {
    c.speed = o.speed;
    c.properties = {{"calibration", "given"}};
    c.source = "given on the command line, calibration=\"given\"";
  }
  if (o.cores) c.cores = *o.cores;
  return c;
}

// The links: a preset, or --bandwidth and --latency together.
void network(const PlatformOptions& o, sim::PlatformDescription& d) {
  if (!o.network.empty()) {
    if (!o.bandwidth.empty() || !o.latency.empty())
      throw UserError(option_location("--network"), "give a preset or --bandwidth and --latency, not both");
    const sim::NetworkPreset& p = sim::network_preset(o.network, option_location("--network"));
    d.link = p.link;
    d.network_source = "preset " + p.name + ": " + p.source;
    return;
  }
  if (o.bandwidth.empty() || o.latency.empty())
    throw UserError(option_location(o.bandwidth.empty() ? "--bandwidth" : "--latency"),
                    "missing: give --network PRESET, or both --bandwidth and --latency");
  d.link = {o.bandwidth, o.latency};
  d.network_source = "given on the command line, full duplex (SPLITDUPLEX)";
}

sim::PlatformDescription describe(const PlatformOptions& o) {
  sim::PlatformDescription d;
  d.nodes = o.nodes;
  d.name = o.name.empty() ? std::filesystem::path(o.out).stem().string() : o.name;
  d.cpu = cpu(o);
  network(o, d);
  const std::size_t colon = o.loopback.find(':');
  if (colon == std::string::npos)
    throw UserError(option_location("--loopback"), "expected BANDWIDTH:LATENCY, e.g. 3.2GBps:1us");
  d.loopback_bandwidth = o.loopback.substr(0, colon);
  d.loopback_latency = o.loopback.substr(colon + 1);
  if (o.loopback != PlatformOptions().loopback) d.loopback_source = "given on the command line";
  d.topology = sim::parse_topology(o.topology, option_location("--topology"));
  d.topology_parameters = o.topology_parameters;
  if (!o.backbone.empty()) d.backbone = sim::parse_backbone(o.backbone, option_location("--backbone"));
  return d;
}

// The options as given, for the file's header (--force says nothing about the platform).
std::vector<std::string> given_arguments(const CLI::App& cmd) {
  std::vector<std::string> args;
  for (const CLI::Option* opt : cmd.get_options()) {
    if (opt->count() == 0 || opt->get_name() == "--force" || opt->get_name() == "--help")
      continue;
    for (const std::string& value : opt->results()) {
      args.push_back(opt->get_name());
      args.push_back(value);
    }
  }
  return args;
}

}  // namespace

void add_platform_command(CLI::App& app) {
  auto o = std::make_shared<PlatformOptions>();
  CLI::App* cmd = app.add_subcommand(
      "platform", "Write a SimGrid platform: N nodes and a master on a given network and topology");
  cmd->add_option("--nodes", o->nodes, "Render hosts node-0 .. node-<N-1>")->required();
  cmd->add_option("--cores", o->cores, "Cores per host (default 2, or the --target's)");
  auto* speed = cmd->add_option("--speed", o->speed,
                                "Host speed in reference operations per second (default 1Gf = "
                                "as fast as the calibration host)");
  cmd->add_option("--target", o->target,
                  "Take the hosts' speed, cores and properties (calibration, "
                  "paper_single_processor_ms, ...) from this platform's node-0")
      ->check(CLI::ExistingFile)
      ->excludes(speed);
  cmd->add_option("--network", o->network, "Link preset: gige, 10gige, 100gige, ib-edr, ib-hdr");
  cmd->add_option("--bandwidth", o->bandwidth, "Link bandwidth per direction, e.g. 125MBps");
  cmd->add_option("--latency", o->latency, "Latency per link, e.g. 25us");
  cmd->add_option("--loopback", o->loopback,
                  "Host-local copies: BANDWIDTH:LATENCY (default 3.2GBps:1us)");
  cmd->add_option("--topology", o->topology, "one-switch (default), fat-tree, torus, dragonfly");
  cmd->add_option("--topology-params", o->topology_parameters,
                  "SimGrid's topo_parameters of the topology (platforms/README.md)");
  cmd->add_option("--backbone", o->backbone,
                  "one-switch: a backbone every route crosses, BANDWIDTH[:shared|:fatpipe]");
  cmd->add_option("--name", o->name, "The platform zone's id (default: --out's file stem)");
  cmd->add_option("--out", o->out, "The platform file to write")->required();
  cmd->add_flag("--force", o->force, "Overwrite an existing --out");
  cmd->callback([o, cmd] {
    sim::PlatformDescription d = describe(*o);
    d.arguments = given_arguments(*cmd);
    sim::write_platform(d, o->out, o->force);
    std::printf("wrote        %s (%zu nodes and a master, %s, %s links of %s and %s)\n",
                o->out.c_str(), d.nodes, sim::to_string(d.topology).c_str(),
                d.link.sharing.c_str(), d.link.bandwidth.c_str(), d.link.latency.c_str());
  });
}

}  // namespace sortlast::cli
