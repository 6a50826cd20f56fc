// `sortlast run --shard` and `sortlast merge` end to end (sim/shard.h): shards merged give the
// files of one whole run; the merge refuses shards that do not make one finished sweep; the
// slice is read from mpirun's and a Slurm array's environment, also through
// experiments/tools/slurm_array.sh run as a plain script. Runs the real binary.
#include <catch2/catch.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "kernel/util/error.h"
#include "sim/shard.h"

namespace fs = std::filesystem;
using nlohmann::json;
using sortlast::sim::Shard;

namespace {

const std::string kSmoke = std::string(SORTLAST_SOURCE_DIR) + "/experiments/smoke.xml";
// smoke.xml without compression: 1, 2 and 3 nodes, one one-processor reference.
const std::string kSmall = kSmoke + " --set compositing@compression=none";
// The launchers' variables, unset so that the host's environment cannot choose a slice.
const char* const kLauncherVariables[] = {
    "OMPI_COMM_WORLD_RANK", "OMPI_COMM_WORLD_SIZE", "PMI_RANK", "PMI_SIZE",
    "SLURM_ARRAY_TASK_ID", "SLURM_ARRAY_TASK_MIN", "SLURM_ARRAY_TASK_MAX",
    "SLURM_ARRAY_TASK_STEP", "SLURM_ARRAY_TASK_COUNT"};

fs::path fresh_dir(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / ("sortlast-shard-" + std::to_string(::getpid())) / name;
  fs::remove_all(d);
  fs::create_directories(d.parent_path());
  return d;
}

std::string text_of(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// `env` then COMMAND (a shell command line) with the launchers' variables unset; its exit
// status, its output in `log`.
int shell(const std::string& env, const std::string& command, std::string& log) {
  std::string unset = "env";
  for (const char* v : kLauncherVariables) unset += std::string(" -u ") + v;
  const fs::path out = fresh_dir("log.txt");
  const int raw = std::system((unset + " " + env + " " + command + " >" + out.string() + " 2>&1")
                                  .c_str());
  log = text_of(out);
  UNSCOPED_INFO(command << "\n" << log);
  return WIFEXITED(raw) ? WEXITSTATUS(raw) : 128;
}

int run_cli(const std::string& args, std::string& log, const std::string& env = "") {
  return shell(env, std::string(SORTLAST_BINARY_DIR) + "/sortlast " + args, log);
}

json read_json(const fs::path& p) {
  std::ifstream in(p);
  return json::parse(in);
}

void write_json(const fs::path& p, const json& j) { std::ofstream(p) << j.dump(1); }

// results.json's rows without the host's columns (host_wall_s, host_peak_mib).
json simulated_rows(const fs::path& dir) {
  json rows = read_json(dir / "results.json").at("rows");
  for (json& r : rows) {
    r.erase("host_wall_s");
    r.erase("host_peak_mib");
  }
  return rows;
}

// `text`'s lines as cells split at `separator`, without the columns named `drop` in the header
// (the first line naming one); lines above the header stay whole. The tables of results.csv
// (',') and results.md ('|', cells padded with a space).
std::vector<std::vector<std::string>> table_without(const std::string& text, char separator,
                                                    const std::vector<std::string>& drop) {
  std::vector<std::vector<std::string>> lines;
  std::vector<size_t> columns;  // descending
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> cells;
    std::istringstream split(line);
    for (std::string cell; std::getline(split, cell, separator);) cells.push_back(cell);
    if (columns.empty())
      for (size_t c = cells.size(); c-- > 0;)
        for (const std::string& name : drop)
          if (cells[c] == name || cells[c] == " " + name + " ") columns.push_back(c);
    for (const size_t c : columns)
      if (c < cells.size()) cells.erase(cells.begin() + ptrdiff_t(c));
    lines.push_back(cells);
  }
  return lines;
}

void require_refusal(const std::string& args, const std::string& what, const std::string& names,
                     const std::string& env = "") {
  std::string log;
  CHECK(run_cli(args, log, env) == 2);
  CHECK(log.find(what) != std::string::npos);
  CHECK(log.find(names) != std::string::npos);
}

// A copy of shard directory `from` at `to`, its shard.json changed by `edit`.
template <typename Edit>
fs::path edited_copy(const fs::path& from, const fs::path& to, Edit edit) {
  fs::copy(from, to, fs::copy_options::recursive);
  json j = read_json(to / "shard.json");
  edit(j);
  write_json(to / "shard.json", j);
  return to;
}

}  // namespace

TEST_CASE("run --shard I/3 and merge give the rows, timelines and images of one whole run",
          "[sim][shard]") {
  const fs::path whole = fresh_dir("whole"), parts = fresh_dir("parts"), merged = fresh_dir("m");
  const std::string options = kSmoke + " --timeline --images --jobs 2";
  std::string log;
  REQUIRE(run_cli("run " + options + " --out " + whole.string(), log) == 0);
  for (int i = 0; i < 3; ++i)
    REQUIRE(run_cli("run " + options + " --shard " + std::to_string(i) + "/3 --out " +
                         (parts / "part-{shard}").string(), log) == 0);
  // Round-robin: shard 1 of 3 holds configurations 1 and 4, with their global indices.
  const json one = read_json(parts / "part-1" / "shard.json");
  CHECK(one.at("shard") == 1);
  CHECK(one.at("shards") == 3);
  REQUIRE(one.at("rows").size() == 2);
  CHECK(one.at("rows")[0].at("index") == 1);
  CHECK(one.at("rows")[1].at("index") == 4);
  CHECK(one.at("references").size() == 1);
  CHECK_FALSE(fs::exists(parts / "part-1" / "results.csv"));
  CHECK_FALSE(fs::exists(parts / "part-1" / "journal.jsonl"));
  CHECK_FALSE(fs::exists(parts / "part-1" / "timelines" / "config-0.csv"));
  // The order of the directories does not matter.
  REQUIRE(run_cli("merge " + (parts / "part-2").string() + " " + (parts / "part-0").string() +
                       " " + (parts / "part-1").string() + " --out " + merged.string(), log) == 0);
  CHECK(simulated_rows(merged) == simulated_rows(whole));
  CHECK(read_json(merged / "results.json").at("columns") ==
        read_json(whole / "results.json").at("columns"));
  // Every column but the host's own: the CSV's every one, the Markdown table's main ones.
  const std::string csv = text_of(merged / "results.csv");
  REQUIRE(csv.find('"') == std::string::npos);  // no quoted cells: a plain split is the table
  const std::vector<std::string> host = {"host_wall_s", "host_peak_mib"};
  CHECK(table_without(csv, ',', host) == table_without(text_of(whole / "results.csv"), ',', host));
  CHECK(table_without(text_of(merged / "results.md"), '|', host) ==
        table_without(text_of(whole / "results.md"), '|', host));
  CHECK(table_without(csv, ',', host).front().size() + 2 ==
        table_without(csv, ',', {}).front().size());
  for (int i = 0; i < 6; ++i) {
    const std::string name = "config-" + std::to_string(i);
    INFO(name);
    CHECK(text_of(merged / "timelines" / (name + ".csv")) ==
          text_of(whole / "timelines" / (name + ".csv")));
    CHECK(text_of(merged / "images" / (name + ".png")) ==
          text_of(whole / "images" / (name + ".png")));
  }
}

TEST_CASE("merge refuses shards that do not make one finished sweep, naming the directory",
          "[sim][shard][errors]") {
  const fs::path dir = fresh_dir("refusals"), out = dir / "merged";
  std::string log;
  const fs::path a = dir / "a", b = dir / "b", other = dir / "other";
  REQUIRE(run_cli("run " + kSmall + " --shard 0/2 --out " + a.string(), log) == 0);
  REQUIRE(run_cli("run " + kSmall + " --shard 1/2 --out " + b.string(), log) == 0);
  REQUIRE(run_cli("run " + kSmoke + " --set compositing@compression=lzo --shard 1/2 --out " +
                       other.string(), log) == 0);
  require_refusal("merge " + a.string() + " --out " + out.string(), "shard 1/2 is not among",
                  a.string());
  require_refusal("merge " + a.string() + " " + other.string() + " --out " + out.string(),
                  "another experiment or other settings", other.string());
  const fs::path changed = edited_copy(b, dir / "changed", [](json& j) {
    j["rows"][0]["row"]["frame_time_s"] = 1.0;
  });
  require_refusal("merge " + a.string() + " " + b.string() + " " + changed.string() + " --out " +
                      out.string(), "with different rows", changed.string());
  const fs::path reference = edited_copy(b, dir / "reference", [](json& j) {
    for (auto& [key, seconds] : j["references"].items()) seconds = seconds.get<double>() * 2;
  });
  require_refusal("merge " + a.string() + " " + reference.string() + " --out " + out.string(),
                  "reference", reference.string());
  const fs::path unfinished = edited_copy(b, dir / "unfinished", [](json&) {});
  std::ofstream(unfinished / "journal.jsonl") << "{}\n";
  require_refusal("merge " + a.string() + " " + unfinished.string() + " --out " + out.string(),
                  "unfinished shard", unfinished.string());
  require_refusal("merge " + a.string() + " " + dir.string() + " --out " + out.string(),
                  "no shard.json", dir.string());
  CHECK_FALSE(fs::exists(out / "results.csv"));
  // An overlap with equal rows (a shard given twice) is no conflict.
  const fs::path twice = edited_copy(a, dir / "twice", [](json&) {});
  REQUIRE(run_cli("merge " + a.string() + " " + b.string() + " " + twice.string() + " --out " +
                       out.string(), log) == 0);
  CHECK(read_json(out / "results.json").at("rows").size() == 3);
  require_refusal("merge " + a.string() + " " + b.string() + " --out " + out.string(),
                  "--force", out.string());
  CHECK(run_cli("merge " + a.string() + " " + b.string() + " --force --out " + out.string(),
                 log) == 0);
  // A finished shard is not overwritten either.
  require_refusal("run " + kSmall + " --shard 0/2 --out " + a.string(), "--force", a.string());
}

TEST_CASE("run --shard refuses a bad slice, {shard} without --shard, and --backend mpi",
          "[sim][shard][errors]") {
  const std::string out = " --out " + fresh_dir("bad").string();
  for (const char* bad : {"3/3", "1/0", "x", "1/", "-1/2"})
    require_refusal("run " + kSmoke + " --shard " + bad + out, "--shard", bad);
  require_refusal("run " + kSmoke + " --shard auto" + out, "--shard", "SLURM_ARRAY_TASK_ID");
  require_refusal("run " + kSmoke + " --shard auto" + out, "must contain {shard}", "--out",
                  "OMPI_COMM_WORLD_RANK=1 OMPI_COMM_WORLD_SIZE=2");
  require_refusal("run " + kSmoke + " --shard auto" + out + "/{shard}", "OMPI_COMM_WORLD_SIZE",
                  "--shard", "OMPI_COMM_WORLD_RANK=2 OMPI_COMM_WORLD_SIZE=2");
  require_refusal("run " + kSmoke + out + "/{shard}", "only --shard replaces", "--out");
  require_refusal("run " + kSmoke + " --backend mpi --shard 0/2" + out,
                  "does not combine with --backend mpi", "--shard");
}

TEST_CASE("a whole run refuses a finished shard's directory, and replaces it with --force",
          "[sim][shard][errors]") {
  const fs::path dir = fresh_dir("shard-then-whole");
  std::string log;
  REQUIRE(run_cli("run " + kSmall + " --shard 0/2 --out " + dir.string(), log) == 0);
  REQUIRE(fs::exists(dir / "shard.json"));
  require_refusal("run " + kSmall + " --out " + dir.string(), "already holds a finished shard",
                  dir.string());
  CHECK_FALSE(fs::exists(dir / "results.csv"));
  REQUIRE(run_cli("run " + kSmall + " --force --out " + dir.string(), log) == 0);
  CHECK(fs::exists(dir / "results.csv"));
  CHECK_FALSE(fs::exists(dir / "shard.json"));  // a merge cannot take it for a shard now
}

TEST_CASE("shard auto reads the slice from mpirun's, PMI's and a Slurm array's environment",
          "[sim][shard]") {
  for (const char* v : kLauncherVariables) ::unsetenv(v);
  const auto with = [](const std::vector<std::pair<const char*, const char*>>& vars) {
    for (const char* v : kLauncherVariables) ::unsetenv(v);
    for (const auto& [name, value] : vars) ::setenv(name, value, 1);
    const Shard s = sortlast::sim::shard_from_environment();
    return s.id();
  };
  CHECK_THROWS_AS(with({}), sortlast::UserError);
  CHECK(with({{"OMPI_COMM_WORLD_RANK", "1"}, {"OMPI_COMM_WORLD_SIZE", "4"}}) == "1/4");
  CHECK(with({{"PMI_RANK", "3"}, {"PMI_SIZE", "5"}}) == "3/5");
  // --array=4-10:2 is tasks 4, 6, 8, 10: task 6 is the second of four.
  CHECK(with({{"SLURM_ARRAY_TASK_ID", "6"}, {"SLURM_ARRAY_TASK_MIN", "4"},
              {"SLURM_ARRAY_TASK_MAX", "10"}, {"SLURM_ARRAY_TASK_STEP", "2"},
              {"SLURM_ARRAY_TASK_COUNT", "4"}}) == "1/4");
  CHECK(with({{"SLURM_ARRAY_TASK_ID", "2"}, {"SLURM_ARRAY_TASK_COUNT", "3"}}) == "2/3");
  // srun -n 1 inside an array task: the one-process launcher does not hide the array.
  CHECK(with({{"PMI_RANK", "0"}, {"PMI_SIZE", "1"}, {"SLURM_ARRAY_TASK_ID", "1"},
              {"SLURM_ARRAY_TASK_MIN", "0"}, {"SLURM_ARRAY_TASK_MAX", "2"}}) == "1/3");
  // --array=1,3,7 is no range; two launchers of several processes are ambiguous.
  CHECK_THROWS_AS(with({{"SLURM_ARRAY_TASK_ID", "3"}, {"SLURM_ARRAY_TASK_MIN", "1"},
                        {"SLURM_ARRAY_TASK_MAX", "7"}, {"SLURM_ARRAY_TASK_COUNT", "3"}}),
                  sortlast::UserError);
  CHECK_THROWS_AS(with({{"OMPI_COMM_WORLD_RANK", "0"}, {"OMPI_COMM_WORLD_SIZE", "2"},
                        {"SLURM_ARRAY_TASK_ID", "0"}, {"SLURM_ARRAY_TASK_COUNT", "2"}}),
                  sortlast::UserError);
  CHECK_THROWS_AS(with({{"PMI_RANK", "one"}, {"PMI_SIZE", "2"}}), sortlast::UserError);
  CHECK_THROWS_AS(with({{"PMI_RANK", "0"}}), sortlast::UserError);
  for (const char* v : kLauncherVariables) ::unsetenv(v);
  CHECK(sortlast::sim::shard_out_dir("out/{shard}/x-{shard}", Shard{2, 3}) == "out/2/x-2");
  const Shard s = sortlast::sim::parse_shard("1/3");
  CHECK((s.contains(1) && s.contains(4) && !s.contains(0) && !s.contains(5)));
}

TEST_CASE("slurm_array.sh, run as a plain script in a Slurm array's environment, gives shards "
          "that its merge joins",
          "[sim][shard][slurm]") {
  const std::string script =
      std::string(SORTLAST_SOURCE_DIR) + "/experiments/tools/slurm_array.sh";
  const fs::path out = fresh_dir("slurm");
  std::string log;
  REQUIRE(shell("", "bash -n " + script, log) == 0);
  const std::string env = "SORTLAST=" + std::string(SORTLAST_BINARY_DIR) + "/sortlast " +
                          "SLURM_ARRAY_TASK_MIN=10 SLURM_ARRAY_TASK_MAX=11 "
                          "SLURM_ARRAY_TASK_COUNT=2 ";
  for (const char* task : {"10", "11"})
    REQUIRE(shell(env + "SLURM_ARRAY_TASK_ID=" + task,
                  "bash " + script + " run " + kSmoke + " " + out.string() +
                      " --set compositing@compression=none", log) == 0);
  CHECK(read_json(out / "shard-1" / "shard.json").at("shard") == 1);
  REQUIRE(shell(env, "bash " + script + " merge " + out.string(), log) == 0);
  CHECK(read_json(out / "merged" / "results.json").at("rows").size() == 3);
  CHECK(shell("", "bash " + script + " run " + kSmoke + " " + out.string(), log) == 2);
  CHECK(log.find("SLURM_ARRAY_TASK_ID is not set") != std::string::npos);
}
