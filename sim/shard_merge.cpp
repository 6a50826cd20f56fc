// `sortlast merge`: the shards' rows joined in configuration order and written as one run's
// results (sim/shard.h). Every shard is read and checked before the first file is written.
#include <bit>
#include <cstdint>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "kernel/util/atomic_file.h"
#include "kernel/util/error.h"
#include "sim/shard.h"

namespace sortlast::sim {

namespace {

namespace fs = std::filesystem;

SourceLocation at(const std::string& dir) { return SourceLocation{dir, 0, ""}; }

// A row without its host columns (host_wall_s, host_peak_mib: this machine's seconds and
// memory), which two runs of one configuration on two machines do not share.
std::string simulated_part(ResultRow row) {
  row.host_wall_s = 0;
  row.host_peak_mib = 0;
  return row_to_json_text(row);
}

void check_same_sweep(const ShardRecord& first, const ShardRecord& r) {
  if (r.fingerprint == first.fingerprint && r.configurations == first.configurations) return;
  throw UserError(at(r.dir), "is a shard of another experiment or other settings (" +
                                 r.experiment_path + ", fingerprint " + r.fingerprint +
                                 ") than " + first.dir + " (" + first.experiment_path +
                                 ", fingerprint " + first.fingerprint +
                                 "); the --set, --cfg, --timeline and --trace options must be "
                                 "the same in every shard");
}

// The shards' rows and references, each with the directory it came from.
struct Joined {
  std::map<size_t, std::pair<ResultRow, std::string>> rows;
  std::map<std::string, std::pair<double, std::string>> references;
};

void add_shard(Joined& joined, const ShardRecord& r) {
  for (const auto& [index, row] : r.rows) {
    if (index >= r.configurations)
      throw UserError(at(r.dir), "holds configuration " + std::to_string(index) +
                                     " of a sweep of " + std::to_string(r.configurations));
    const auto [it, added] = joined.rows.emplace(index, std::make_pair(row, r.dir));
    if (!added && simulated_part(it->second.first) != simulated_part(row))
      throw UserError(at(r.dir), "and " + it->second.second + " both hold configuration " +
                                     std::to_string(index) + ", with different rows");
  }
  // The references are deterministic: equal keys must give the same bits in every shard.
  for (const auto& [key, seconds] : r.references) {
    const auto [it, added] = joined.references.emplace(key, std::make_pair(seconds, r.dir));
    if (!added && std::bit_cast<uint64_t>(it->second.first) != std::bit_cast<uint64_t>(seconds))
      throw UserError(at(r.dir), "and " + it->second.second + " simulated a one-processor "
                                     "reference differently (frame time " +
                                     std::to_string(seconds) + " s vs " +
                                     std::to_string(it->second.first) +
                                     " s); were they built from the same sources?");
  }
}

// UserError listing the configurations no shard holds (and, when every shard is of N, the
// shards missing).
void check_complete(const Joined& joined, const std::vector<ShardRecord>& shards) {
  const size_t total = shards.front().configurations;
  std::string missing;
  std::set<size_t> missing_shards;
  bool one_count = true;
  for (const ShardRecord& r : shards)
    one_count = one_count && r.shard.count == shards[0].shard.count;
  for (size_t i = 0; i < total; ++i) {
    if (joined.rows.count(i)) continue;
    missing += (missing.empty() ? "" : ", ") + std::to_string(i);
    missing_shards.insert(i % shards[0].shard.count);
  }
  if (missing.empty()) return;
  std::string which;
  for (const size_t s : missing_shards)
    which += (which.empty() ? "" : ", ") + Shard{s, shards[0].shard.count}.id();
  throw UserError(at(shards.front().dir),
                  "the shards given miss configuration(s) " + missing + " of " +
                      std::to_string(total) +
                      (one_count ? " (shard " + which + " is not among them)" : ""));
}

// Copies each shard's images, timelines and traces of its own configurations into `out`
// (each file to a temporary, renamed); a configuration held by two shards is copied once.
void copy_config_files(const std::vector<ShardRecord>& shards, const std::string& out) {
  std::set<fs::path> copied;
  for (const char* folder : {"images", "timelines", "traces"}) {
    for (const ShardRecord& r : shards) {
      const fs::path from = fs::path(r.dir) / folder;
      std::error_code ec;
      if (!fs::is_directory(from, ec)) continue;
      for (const fs::directory_entry& e : fs::directory_iterator(from)) {
        const std::string name = e.path().filename().string();
        const size_t dot = name.find('.');
        if (!name.starts_with("config-") || dot == std::string::npos) continue;
        const std::string number = name.substr(7, dot - 7);
        if (number.empty() || number.find_first_not_of("0123456789") != std::string::npos ||
            !r.rows.count(std::stoul(number)))
          continue;
        const fs::path to = fs::path(out) / folder / name;
        if (!copied.insert(to).second) continue;
        write_file_atomically(to.string(), [&](const std::string& tmp) {
          fs::copy_file(e.path(), tmp, fs::copy_options::overwrite_existing);
        }, std::string(folder) + " file");
      }
    }
  }
}

void check_out(const std::vector<ShardRecord>& shards, const std::string& out, bool force) {
  std::error_code ec;
  for (const ShardRecord& r : shards)
    if (fs::weakly_canonical(r.dir, ec) == fs::weakly_canonical(out, ec))
      throw UserError(at(out), "is one of the shards; choose another --out");
  check_results_dir(out, force);
  clear_config_files(out, "timelines", ".csv", force);
  clear_config_files(out, "traces", ".trace", force);
}

}  // namespace

std::vector<ResultRow> merge_shards(const std::vector<std::string>& dirs, const std::string& out,
                                    bool force) {
  if (dirs.empty()) throw UserError(at("<command line>"), "no shard directories given");
  std::vector<ShardRecord> shards;
  for (const std::string& dir : dirs) shards.push_back(read_shard_record(dir));
  Joined joined;
  for (const ShardRecord& r : shards) {
    check_same_sweep(shards.front(), r);
    add_shard(joined, r);
  }
  check_complete(joined, shards);
  check_out(shards, out, force);
  std::vector<ResultRow> rows;
  for (auto& [index, row] : joined.rows) rows.push_back(row.first);
  // Files before results, as a run writes them: results in place mean a complete merge.
  copy_config_files(shards, out);
  Experiment x;
  x.name = shards.front().experiment_name;
  x.path = shards.front().experiment_path;
  x.paper = shards.front().paper;
  write_results(out, x, rows, force);
  return rows;
}

}  // namespace sortlast::sim
