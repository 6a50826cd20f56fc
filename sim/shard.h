// A sweep spread over machines: `sortlast run --shard I/N` simulates one slice of an
// experiment's configurations, `sortlast merge` joins the slices' directories into the results
// files one unsharded run writes (experiments/README.md, "Sweeps over many machines").
//
// Slices are 0-based (shard I of N, 0 <= I < N, as MPI ranks and Slurm's `--array=0-N-1`
// count) and round-robin: configuration i belongs to shard i % N. A sweep's cost grows with
// the node count, and sweeps list node counts innermost or outermost; round-robin gives every
// shard each node count's share, where contiguous blocks would give one shard all the largest.
//
// A finished shard's directory holds `shard.json`: the experiment (name, path, paper values),
// the fingerprint of the whole run (equal in every shard of one sweep), the shard id, its rows
// with their global configuration indices, and the one-processor reference frame time of each
// reference key it used (every shard simulates the references it needs; the merge checks that
// equal keys gave bit-identical times). Images, timelines and traces are named by global
// configuration index, so the merge copies them as they are.
#pragma once

#include <cstddef>
#include <map>
#include <string>
#include <vector>

#include "sim/experiment.h"
#include "sim/results.h"

namespace sortlast::sim {

struct Shard {
  size_t index = 0;  // 0-based, < count
  size_t count = 1;  // number of slices, >= 1
  bool contains(size_t config_index) const { return config_index % count == index; }
  std::string id() const;  // "I/N"
};

// "I/N" with 0 <= I < N; UserError naming --shard otherwise.
Shard parse_shard(const std::string& text);

// `--shard auto`: the slice from the launcher's environment, the first of OMPI_COMM_WORLD_RANK
// and _SIZE (Open MPI's mpirun), PMI_RANK and PMI_SIZE (MPICH, Intel MPI, srun), and a Slurm job
// array (SLURM_ARRAY_TASK_ID, with SLURM_ARRAY_TASK_MIN, _MAX and _STEP, or _COUNT; the shard is
// the task's position in the array) that is set. UserError naming --shard if none is, or a value
// is not a number or out of range.
Shard shard_from_environment();

// `out` with every "{shard}" replaced by the shard's index ("out/part-{shard}" ->
// "out/part-2"): one --out for every rank of an mpirun or every task of an array.
std::string shard_out_dir(const std::string& out, const Shard& shard);

// What a finished shard holds (shard.json).
struct ShardRecord {
  std::string dir;  // where it was read from
  std::string experiment_name, experiment_path, fingerprint;
  std::vector<PaperValue> paper;
  Shard shard;
  size_t configurations = 0;  // in the whole sweep
  std::map<size_t, ResultRow> rows;  // by global configuration index
  std::map<std::string, double> references;  // reference key -> one-processor frame time, s
};

std::string shard_file(const std::string& dir);  // dir/shard.json

// Refuses (UserError naming `dir`) a directory that already holds a finished shard unless
// `force`: checked before any simulation, as check_results_dir() is, for a shard's run and for a
// whole one (a merge would read a shard.json left beside whole results).
void check_shard_dir(const std::string& dir, bool force);

// Removes dir/shard.json if there is one (a whole run's results replace it); UserError naming
// the file if it cannot be removed.
void remove_shard_record(const std::string& dir);

// Writes record.dir/shard.json (to a temporary, renamed).
void write_shard_record(const ShardRecord& record);

// Reads dir/shard.json; UserError naming `dir` if it is missing, unreadable, or the directory
// still holds a journal (an unfinished shard).
ShardRecord read_shard_record(const std::string& dir);

// Joins the shards in `dirs` and writes results.csv/json/md (and images/, timelines/, traces/
// when the shards have them) into `out`, as one unsharded run of the experiment writes them.
// UserError naming the directory: shards of different experiments or settings (fingerprint),
// a configuration in no shard, one in two shards with different rows, references that differ
// between shards, an unfinished shard, or `out` holding results without `force`. Everything is
// read and checked before anything is written. Returns the rows in configuration order.
std::vector<ResultRow> merge_shards(const std::vector<std::string>& dirs, const std::string& out,
                                    bool force);

}  // namespace sortlast::sim
