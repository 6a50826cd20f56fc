// `sortlast probe [--bytes N] [--loads N] [--repeats R]`: the memory's latency now
// (kernel/util/host.h, memory_latency_ns), the probe the timing tools record at their start and
// end to say how hard other tenants used the shared caches while they measured. Prints one line
// per repeat and, with more than one, the least, median and largest.
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <vector>

#include "kernel/util/host.h"
#include "sim/cli/commands.h"

namespace sortlast::cli {

namespace {

struct ProbeOptions {
  int64_t bytes = int64_t(8) << 20;
  int64_t loads = 2'000'000;
  int repeats = 1;
};

void run_probe(const ProbeOptions& o) {
  std::vector<double> ns;
  for (int r = 0; r < o.repeats; ++r) {
    ns.push_back(memory_latency_ns(size_t(o.bytes), o.loads));
    std::printf("memory latency %.2f ns per dependent load over %lld bytes (%lld loads)\n",
                ns.back(), (long long)o.bytes, (long long)o.loads);
  }
  if (ns.size() > 1) {
    std::sort(ns.begin(), ns.end());
    std::printf("least %.2f ns, median %.2f ns, largest %.2f ns over %zu repeats\n", ns.front(),
                ns[(ns.size() - 1) / 2], ns.back(), ns.size());
  }
}

}  // namespace

void add_probe_command(CLI::App& app) {
  auto options = std::make_shared<ProbeOptions>();
  CLI::App* cmd = app.add_subcommand(
      "probe", "The memory's latency now: ns per dependent load through a random cycle (over "
               "8 MiB it shows other tenants' use of the shared caches)");
  cmd->add_option("--bytes", options->bytes, "memory the chain runs through (default 8 MiB)")
      ->check(CLI::Range(int64_t{16}, int64_t{1} << 36));
  cmd->add_option("--loads", options->loads, "dependent loads timed (default 2000000)")
      ->check(CLI::Range(int64_t{1}, int64_t{1} << 40));
  cmd->add_option("--repeats", options->repeats, "probes, one after the other (default 1)")
      ->check(CLI::Range(1, 1000));
  cmd->callback([options] { run_probe(*options); });
}

}  // namespace sortlast::cli
