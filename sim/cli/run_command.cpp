// `sortlast run EXPERIMENT.xml [--out DIR] [--set key=value ...] [--cfg=simgrid:option ...]`:
// simulates every configuration of an experiment (sim/runner.h) and writes results.csv/json/md.
// With `--backend mpi` (under mpirun, one rank per node) it runs them for real and measures
// them instead (sim/mpi/mpi_backend.h), writing the same columns. With `--shard I/N` (or
// `auto`, from mpirun's or a Slurm job array's environment) only one slice of the sweep, for
// `sortlast merge` (sim/shard.h).
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <optional>
#include <string>

#include "kernel/util/error.h"
#include "sim/cli/commands.h"
#include "sim/experiment.h"
#include "sim/mpi/mpi_backend.h"
#include "sim/runner.h"
#include "sim/shard.h"

namespace sortlast::cli {

namespace {

struct RunOptions {
  std::string experiment;
  std::string out = "out/run";
  std::vector<std::string> sets;
  std::vector<std::string> cfgs;
  bool force = false;
  bool images = false;
  bool timeline = false;
  bool trace = false;
  bool resume = false;
  int jobs = 1;
  std::string backend = "simgrid";
  std::string shard;  // "", "I/N" or "auto"
  std::string fidelity;  // "": the experiment's <simulation fidelity>, else balanced
  int repeats = 5;
  int warmup = 1;
};

void print_progress(const sim::RunProgress& p) {
  const sim::ResultRow& r = *p.row;
  std::printf("[%zu/%zu] %d x %d processors, compression %s, occlusion %s: %.4f s", p.done,
              p.total, r.nodes, r.cores_per_node, r.compression.c_str(), r.occlusion.c_str(),
              r.frame_time_s);
  if (p.from_journal)
    std::printf(" (finished before, from the journal)\n");
  else if (p.remaining_s >= 0)
    std::printf(", host %.2f s; elapsed %.0f s, about %.0f s left\n", r.host_wall_s, p.elapsed_s,
                p.remaining_s);
  std::fflush(stdout);
}

// Under MPI every rank runs this; the exit status comes back from the backend.
void run_mpi(const RunOptions& o) {
  if (!o.shard.empty())
    throw UserError(SourceLocation{"<command line>", 0, "--shard"},
                    "does not combine with --backend mpi: that backend runs each configuration "
                    "on all the mpirun ranks together, --shard gives each process (an mpirun "
                    "rank with --shard auto) its own simulations; use one or the other");
  if (o.jobs != 1 || o.resume || !o.cfgs.empty() || o.trace)
    throw UserError(SourceLocation{"", 0, o.jobs != 1    ? "--jobs"
                                          : o.resume     ? "--resume"
                                          : o.trace      ? "--trace"
                                                         : "--cfg"},
                    "does not apply to --backend mpi (configurations run one after the other "
                    "on every rank; there is no journal and no SimGrid engine)");
  sim::MpiRunSettings settings;
  settings.out_dir = o.out;
  settings.images = o.images;
  settings.force = o.force;
  settings.repeats = o.repeats;
  settings.warmup = o.warmup;
  settings.timeline = o.timeline;
  const int status = sim::run_experiment_mpi(o.experiment, o.sets, settings);
  if (status != 0) std::exit(status);
}

// The slice of --shard, and --out with "{shard}" replaced by its index.
std::optional<sim::Shard> resolve_shard(const RunOptions& o, std::string& out) {
  const bool pattern = o.out.find("{shard}") != std::string::npos;
  if (o.shard.empty()) {
    if (pattern)
      throw UserError(SourceLocation{"<command line>", 0, "--out"},
                      "contains {shard}, which only --shard replaces");
    return std::nullopt;
  }
  const sim::Shard shard = o.shard == "auto" ? sim::shard_from_environment()
                                             : sim::parse_shard(o.shard);
  // Every rank of an mpirun and every task of an array is given the same --out.
  if (o.shard == "auto" && shard.count > 1 && !pattern)
    throw UserError(SourceLocation{"<command line>", 0, "--out"},
                    "must contain {shard} with --shard auto (shard " + shard.id() +
                        " here): every process gets the same --out, and {shard} gives each "
                        "its own directory, e.g. --out out/sweep/shard-{shard}");
  out = sim::shard_out_dir(o.out, shard);
  return shard;
}

void run(const RunOptions& o) {
  if (o.backend == "mpi") return run_mpi(o);
  sim::RunSettings settings;
  std::string out = o.out;
  settings.shard = resolve_shard(o, out);
  std::vector<std::string> sets = o.sets;
  // The level is the experiment's simulation@fidelity, so a file may set it and a journal's
  // fingerprint (which holds every --set) tells the levels apart.
  if (!o.fidelity.empty()) sets.push_back("simulation@fidelity=" + o.fidelity);
  const sim::Experiment experiment = sim::load_experiment(o.experiment, sets);
  settings.out_dir = out;
  for (const std::string& cfg : o.cfgs) settings.engine_args.push_back("--cfg=" + cfg);
  settings.images = o.images;
  settings.timeline = o.timeline;
  settings.trace = o.trace;
  settings.force = o.force;
  settings.resume = o.resume;
  settings.jobs = o.jobs;
  const size_t rows = sim::run_experiment(experiment, settings, print_progress).size();
  if (settings.shard)
    std::printf("wrote        %s/shard.json (shard %s: %zu of %zu configurations; join the "
                "shards with sortlast merge)\n",
                out.c_str(), settings.shard->id().c_str(), rows, experiment.configurations.size());
  else
    std::printf("wrote        %s/results.csv, results.json, results.md\n", out.c_str());
  if (o.timeline)
    std::printf("wrote        %s/timelines/config-*.csv (one per configuration)\n", out.c_str());
  if (o.trace)
    std::printf("wrote        %s/traces/config-*.trace (Paje, one per configuration)\n",
                out.c_str());
}

}  // namespace

void add_run_command(CLI::App& app) {
  auto opts = std::make_shared<RunOptions>();
  CLI::App* cmd = app.add_subcommand(
      "run", "Simulate an experiment (XML) on a modelled cluster; write results.csv/json/md");
  cmd->add_option("experiment", opts->experiment, "Experiment XML file (experiments/README.md)")
      ->required();
  cmd->add_option("--out", opts->out, "Output directory for the results (default out/run)");
  cmd->add_option("--set", opts->sets, "Override element@attribute=value, repeatable");
  cmd->add_option("--cfg", opts->cfgs,
                  "SimGrid option, e.g. --cfg=network/TCP-gamma:4194304, repeatable");
  cmd->add_flag("--force", opts->force, "Overwrite results already in --out");
  cmd->add_flag("--resume", opts->resume,
                "Continue the interrupted run whose journal is in --out, keeping what finished");
  cmd->add_option("--jobs,-j", opts->jobs,
                  "Configurations simulated at once, each in its own process (default 1)");
  cmd->add_flag("--images", opts->images,
                "Write each configuration's final frame (EXR float, PNG 8-bit) to --out/images");
  cmd->add_flag("--timeline", opts->timeline,
                "Write each configuration's per-node phase intervals and critical path to "
                "--out/timelines/config-<index>.csv (experiments/README.md, \"Timelines\"); with "
                "--backend mpi the measured intervals of the median repetition");
  cmd->add_flag("--trace", opts->trace,
                "Write each configuration's Paje trace (per node and actor, the categories "
                "render, span_exchange, compositing, gather; pj_dump, ViTE) to "
                "--out/traces/config-<index>.trace");
  cmd->add_option("--shard", opts->shard,
                  "I/N: simulate only shard I (from 0) of N, configuration i in shard i % N, "
                  "into --out as shard.json for `sortlast merge`; auto: I and N from mpirun "
                  "(OMPI_COMM_WORLD_*, PMI_*) or a Slurm job array (SLURM_ARRAY_TASK_*). "
                  "{shard} in --out becomes I");
  cmd->add_option("--fidelity", opts->fidelity,
                  "full, balanced or fast: which modelling choices the simulator makes "
                  "(sim/README.md, \"Fidelity levels\"); default: the experiment's "
                  "<simulation fidelity>, else balanced")
      ->check(CLI::IsMember({"full", "balanced", "fast"}));
  cmd->add_option("--backend", opts->backend,
                  "simgrid (simulate, the default) or mpi (run for real under mpirun, one rank "
                  "per node, and measure)")
      ->check(CLI::IsMember({"simgrid", "mpi"}));
  cmd->add_option("--repeats", opts->repeats,
                  "--backend mpi: measured repetitions per configuration (default 5; the row "
                  "is the median, with min and max)");
  cmd->add_option("--warmup", opts->warmup,
                  "--backend mpi: unmeasured repetitions first (default 1)");
  cmd->callback([opts] { run(*opts); });
}

}  // namespace sortlast::cli
