// `sortlast merge SHARD_DIR... --out DIR [--force]`: joins the directories of
// `sortlast run --shard I/N` into the results files (and images, timelines, traces) one run of
// the whole sweep writes (sim/shard.h; experiments/README.md, "Sweeps over many machines").
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "sim/cli/commands.h"
#include "sim/shard.h"

namespace sortlast::cli {

namespace {

struct MergeOptions {
  std::vector<std::string> shards;
  std::string out;
  bool force = false;
};

void merge(const MergeOptions& o) {
  const std::vector<sim::ResultRow> rows = sim::merge_shards(o.shards, o.out, o.force);
  std::printf("merged       %zu shard director%s, %zu configurations\n", o.shards.size(),
              o.shards.size() == 1 ? "y" : "ies", rows.size());
  std::printf("wrote        %s/results.csv, results.json, results.md\n", o.out.c_str());
}

}  // namespace

void add_merge_command(CLI::App& app) {
  auto opts = std::make_shared<MergeOptions>();
  CLI::App* cmd = app.add_subcommand(
      "merge", "Join the shards of `sortlast run --shard I/N` into one run's results files");
  cmd->add_option("shards", opts->shards, "The shards' output directories (each a shard.json)")
      ->required();
  cmd->add_option("--out", opts->out, "Output directory for the joined results")->required();
  cmd->add_flag("--force", opts->force, "Overwrite results already in --out");
  cmd->callback([opts] { merge(*opts); });
}

}  // namespace sortlast::cli
