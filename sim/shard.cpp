#include "sim/shard.h"

#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <optional>
#include <utility>

#include "kernel/util/atomic_file.h"
#include "kernel/util/error.h"

namespace sortlast::sim {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const SourceLocation kShardOption{"<command line>", 0, "--shard"};

// A whole non-negative number, or nullopt.
std::optional<size_t> whole_number(const std::string& text) {
  if (text.empty() || text.size() > 9 || text.find_first_not_of("0123456789") != std::string::npos)
    return std::nullopt;
  return size_t(std::stoul(text));
}

// An environment variable's number; nullopt if unset, UserError if it is not a number.
std::optional<size_t> env_number(const char* name) {
  const char* value = std::getenv(name);
  if (!value) return std::nullopt;
  const std::optional<size_t> n = whole_number(value);
  if (!n)
    throw UserError(kShardOption, std::string("auto: ") + name + "='" + value +
                                      "' is not a whole number");
  return n;
}

// A rank and size pair (both set, or neither).
std::optional<Shard> launcher_shard(const char* rank_name, const char* size_name) {
  const std::optional<size_t> rank = env_number(rank_name), size = env_number(size_name);
  if (!rank && !size) return std::nullopt;
  if (!rank || !size || *size == 0 || *rank >= *size)
    throw UserError(kShardOption, std::string("auto: ") + rank_name + " and " + size_name +
                                      " must both be set, with 0 <= rank < size");
  return Shard{*rank, *size};
}

// The task's position in a Slurm job array (--array=MIN-MAX[:STEP], or 0..COUNT-1).
std::optional<Shard> slurm_array_shard() {
  const std::optional<size_t> id = env_number("SLURM_ARRAY_TASK_ID");
  if (!id) return std::nullopt;
  const std::optional<size_t> min = env_number("SLURM_ARRAY_TASK_MIN"),
                              max = env_number("SLURM_ARRAY_TASK_MAX"),
                              step = env_number("SLURM_ARRAY_TASK_STEP"),
                              count = env_number("SLURM_ARRAY_TASK_COUNT");
  const auto refuse = [](const std::string& why) {
    throw UserError(kShardOption, "auto: the Slurm job array " + why +
                                      "; submit it as --array=0-N (one task per shard) or pass "
                                      "--shard I/N");
  };
  if (min && max) {
    const size_t s = step.value_or(1);
    if (s == 0 || *max < *min || *id < *min || *id > *max || (*id - *min) % s != 0)
      refuse("task " + std::to_string(*id) + " is not in SLURM_ARRAY_TASK_MIN..MAX");
    const Shard shard{(*id - *min) / s, (*max - *min) / s + 1};
    if (count && *count != shard.count)
      refuse("is not a range (SLURM_ARRAY_TASK_COUNT " + std::to_string(*count) + ", MIN..MAX " +
             std::to_string(shard.count) + " tasks)");
    return shard;
  }
  if (!count || *id >= *count)
    refuse("gives SLURM_ARRAY_TASK_ID without SLURM_ARRAY_TASK_MIN/MAX or a COUNT above it");
  return Shard{*id, *count};
}

json paper_to_json(const std::vector<PaperValue>& paper) {
  json out = json::array();
  for (const PaperValue& p : paper)
    out.push_back({{"match", p.match}, {"quantity", p.quantity}, {"value", p.value},
                   {"source", p.source}});
  return out;
}

std::vector<PaperValue> paper_from_json(const json& j) {
  std::vector<PaperValue> out;
  for (const json& p : j)
    out.push_back(PaperValue{p.at("match").get<std::map<std::string, std::string>>(),
                             p.at("quantity"), p.at("value"), p.at("source")});
  return out;
}

}  // namespace

std::string Shard::id() const { return std::to_string(index) + "/" + std::to_string(count); }

Shard parse_shard(const std::string& text) {
  const size_t slash = text.find('/');
  const std::optional<size_t> index = whole_number(text.substr(0, slash));
  const std::optional<size_t> count =
      slash == std::string::npos ? std::nullopt : whole_number(text.substr(slash + 1));
  if (!index || !count || *count == 0 || *index >= *count)
    throw UserError(kShardOption, "'" + text + "' is not I/N with 0 <= I < N (shards are "
                                  "counted from 0: --shard 0/3, 1/3, 2/3), nor 'auto'");
  return Shard{*index, *count};
}

Shard shard_from_environment() {
  const std::pair<const char*, std::optional<Shard>> found[] = {
      {"OMPI_COMM_WORLD_RANK/SIZE", launcher_shard("OMPI_COMM_WORLD_RANK", "OMPI_COMM_WORLD_SIZE")},
      {"PMI_RANK/SIZE", launcher_shard("PMI_RANK", "PMI_SIZE")},
      {"SLURM_ARRAY_TASK_ID", slurm_array_shard()}};
  // A launcher of one process inside an array task (srun -n 1) does not hide the array; two
  // sources of several shards each are ambiguous.
  const std::optional<Shard>* chosen = nullptr;
  const char* chosen_name = nullptr;
  for (const auto& [name, shard] : found) {
    if (!shard) continue;
    if (chosen && (*chosen)->count > 1 && shard->count > 1)
      throw UserError(kShardOption, std::string("auto: both ") + chosen_name + " and " + name +
                                        " describe several shards; pass --shard I/N");
    if (!chosen || ((*chosen)->count == 1 && shard->count > 1)) {
      chosen = &shard;
      chosen_name = name;
    }
  }
  if (!chosen)
    throw UserError(kShardOption, "auto: none of OMPI_COMM_WORLD_RANK/SIZE (mpirun), "
                                  "PMI_RANK/SIZE, SLURM_ARRAY_TASK_ID (a Slurm job array) is set");
  return **chosen;
}

std::string shard_out_dir(const std::string& out, const Shard& shard) {
  std::string result = out;
  const std::string pattern = "{shard}", value = std::to_string(shard.index);
  for (size_t at = result.find(pattern); at != std::string::npos;
       at = result.find(pattern, at + value.size()))
    result.replace(at, pattern.size(), value);
  return result;
}

std::string shard_file(const std::string& dir) { return (fs::path(dir) / "shard.json").string(); }

void check_shard_dir(const std::string& dir, bool force) {
  std::error_code ec;
  if (!force && fs::exists(shard_file(dir), ec))
    throw UserError(SourceLocation{dir, 0, ""}, "already holds a finished shard (shard.json); "
                                                "pass --force to overwrite it or choose another "
                                                "--out");
}

void remove_shard_record(const std::string& dir) {
  std::error_code ec;
  fs::remove(shard_file(dir), ec);
  if (ec) throw UserError(SourceLocation{shard_file(dir), 0, ""}, "cannot remove: " + ec.message());
}

void write_shard_record(const ShardRecord& r) {
  json rows = json::array();
  for (const auto& [index, row] : r.rows)
    rows.push_back({{"index", index}, {"row", json::parse(row_to_json_text(row))}});
  const json j = {{"format", "sortlast shard 1"}, {"experiment", r.experiment_name},
                  {"path", r.experiment_path}, {"fingerprint", r.fingerprint},
                  {"shard", r.shard.index}, {"shards", r.shard.count},
                  {"configurations", r.configurations}, {"paper", paper_to_json(r.paper)},
                  {"references", r.references}, {"rows", rows}};
  write_text_atomically(shard_file(r.dir),
                        j.dump(1, ' ', false, json::error_handler_t::replace) + "\n",
                        "shard file");
}

ShardRecord read_shard_record(const std::string& dir) {
  const SourceLocation where{dir, 0, ""};
  std::error_code ec;
  if (fs::exists(fs::path(dir) / "journal.jsonl", ec))
    throw UserError(where, "is an unfinished shard (its journal.jsonl is there); finish it with "
                           "`sortlast run ... --shard I/N --resume` first");
  if (!fs::exists(shard_file(dir), ec))
    throw UserError(where, fs::exists(fs::path(dir) / "results.json", ec)
                               ? "holds the results of a run without --shard, not a shard"
                               : "holds no shard.json: not the output of `sortlast run --shard`");
  std::ifstream in(shard_file(dir));
  ShardRecord r;
  r.dir = dir;
  try {
    const json j = json::parse(in);
    if (j.at("format") != "sortlast shard 1") throw UserError(where, "unknown shard.json format");
    r.experiment_name = j.at("experiment");
    r.experiment_path = j.at("path");
    r.fingerprint = j.at("fingerprint");
    r.shard = Shard{j.at("shard").get<size_t>(), j.at("shards").get<size_t>()};
    r.configurations = j.at("configurations");
    r.paper = paper_from_json(j.at("paper"));
    r.references = j.at("references").get<std::map<std::string, double>>();
    for (const json& row : j.at("rows"))
      r.rows[row.at("index").get<size_t>()] = row_from_json_text(row.at("row").dump());
  } catch (const json::exception& e) {
    throw UserError(SourceLocation{shard_file(dir), 0, ""},
                    std::string("unreadable shard file: ") + e.what());
  }
  return r;
}

}  // namespace sortlast::sim
