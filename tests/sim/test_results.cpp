// Results files (sim/results.h): the columns, an exact round trip through CSV and JSON, the
// refusal to overwrite without --force, no partial or temporary file after a failed write, and
// the paper's values shown next to the rows they belong to.
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

#include "kernel/util/error.h"
#include "sim/results.h"
#include "sim_test_support.h"

using namespace sortlast;
using namespace sortlast::sim;
using namespace sortlast::sim::test;
using Catch::Matchers::Contains;

namespace {

// A fresh empty directory, removed with the object.
class TempDir {
 public:
  TempDir() : file_("placeholder", "") { fs::remove(file_.path()); }
  fs::path path() const { return file_.path().parent_path(); }
  std::string str(const std::string& sub = "") const {
    return sub.empty() ? path().string() : (path() / sub).string();
  }

 private:
  TempFile file_;
};

std::string read(const fs::path& p) { return sortlast::sim::test::file_text(p); }

// RFC 4180 CSV: quoted fields may hold commas, quotes ("") and line breaks.
std::vector<std::vector<std::string>> parse_csv(const std::string& text) {
  std::vector<std::vector<std::string>> rows(1);
  std::string field;
  bool quoted = false, any = false;
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (quoted) {
      if (c == '"' && i + 1 < text.size() && text[i + 1] == '"') field += '"', ++i;
      else if (c == '"') quoted = false;
      else field += c;
    } else if (c == '"') {
      quoted = true;
    } else if (c == ',') {
      rows.back().push_back(field);
      field.clear();
    } else if (c == '\n') {
      rows.back().push_back(field);
      field.clear();
      rows.emplace_back();
    } else {
      field += c;
    }
    any = true;
  }
  if (any && rows.back().empty()) rows.pop_back();
  return rows;
}

ResultRow sample_row(int nodes, const std::string& compression, const std::string& occlusion) {
  ResultRow r;
  r.nodes = nodes;
  r.cores_per_node = 2;
  r.processors = 2 * nodes;
  r.compression = compression;
  r.algorithm = nodes > 1 ? "radix-k 8x4" : "direct-send";
  r.occlusion = occlusion;
  r.transfer_function = "head-tents";
  r.step_mm = 0.25 * 0.9570000171661377;
  r.width = 1024;
  r.height = 768;
  r.labels = {{"nodes", std::to_string(nodes)}, {"compression", compression},
              {"occlusion", occlusion}};
  r.frame_time_s = 2.14 / nodes + 1.0 / 3.0;
  r.speedup = 2.14 / r.frame_time_s;
  r.repeats = nodes == 1 ? 1 : 3;  // as measured rows have: the spread of several runs
  r.frame_time_min_s = r.frame_time_s * 0.9;
  r.frame_time_max_s = r.frame_time_s * 1.1;
  r.render_s = 0.1;
  r.occlusion_exchange_s = 1e-300;
  r.compositing_s = std::nextafter(0.2, 1.0);
  r.gather_s = 123456789.123456789;
  r.render_imbalance = 1.0 + 1.0 / 3.0;
  r.critical_phase = nodes == 1 ? "render" : "fragment_transfer";
  r.critical_phase_s = std::nextafter(0.3, 0.0);
  r.critical_render_s = 0.1;
  r.critical_network_s = 1.0 / 7.0;
  r.latency_s = 5e-324;  // the smallest denormal
  r.throughput_fps = 0;
  r.bytes_sent = std::numeric_limits<uint64_t>::max();
  r.bytes_received = (uint64_t(1) << 53) + 1;  // not representable as a double
  r.occlusion_span_pixels = 7;
  r.occlusion_span_bytes = 84;
  r.occlusion_span_messages = 9;
  r.occlusion_span_pixels_applied = 5;
  r.occlusion_span_pixels_forwarded = 3;
  r.propagation = "relay";
  r.schedule = "occluder-first";
  r.opaque_half_s = 2.0 / 3.0;
  // Every work counter a different value, so that a mixed-up column shows: from 1 to 11 digits.
  uint64_t count = 1;
  for (const WorkCounterField& f : work_counter_fields()) {
    r.work.*f.member = count;
    count = count * 5 + 346;
  }
  r.host_wall_s = 0.1 + 0.2;
  r.host_peak_mib = 281.1;
  return r;
}

Experiment sample_experiment() {
  Experiment x;
  x.name = "table2-head";
  x.path = "experiments/table2-head.xml";
  x.paper = {
      {{{"processors", "64"}, {"compression", "lzo"}, {"occlusion", "off"}}, "speedup", 9.5,
       "Table 2"},
      {{{"processors", "64.0"}, {"compression", "none"}, {"occlusion", "on"}}, "speedup", 10.5,
       "Table 2"},
      {{{"processors", "128"}}, "speedup", 20, "Table 9"},
  };
  return x;
}

// The Markdown table's header and rows, as cells.
std::vector<std::vector<std::string>> markdown_table(const std::string& md) {
  std::vector<std::vector<std::string>> out;
  std::istringstream in(md);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] != '|' || line.rfind("|---", 0) == 0) continue;
    std::vector<std::string> cells;
    size_t start = 1;
    for (size_t bar = line.find('|', start); bar != std::string::npos;
         bar = line.find('|', start)) {
      std::string cell = line.substr(start, bar - start);
      const size_t b = cell.find_first_not_of(' '), e = cell.find_last_not_of(' ');
      cells.push_back(b == std::string::npos ? "" : cell.substr(b, e - b + 1));
      start = bar + 1;
    }
    out.push_back(cells);
  }
  return out;
}

}  // namespace

TEST_CASE("results: columns in order, labels after the configuration, none twice") {
  std::vector<ResultRow> rows = {sample_row(1, "none", "off")};
  rows[0].labels.push_back({"camera@azimuth", "30"});
  rows[0].labels.push_back({"step", "0.25"});
  const std::vector<std::string> expected = {
      "backend", "nodes", "cores_per_node", "processors", "algorithm", "compression",
      "transport", "occlusion", "propagation", "schedule", "transfer_function", "fidelity",
      "step_mm", "width", "height", "camera@azimuth", "step",
      "frame_time_s", "repeats", "frame_time_min_s", "frame_time_max_s", "speedup",
      "render_s", "occlusion_exchange_s", "compositing_s", "gather_s", "render_imbalance",
      "critical_phase", "critical_phase_s", "critical_render_s", "critical_network_s",
      "latency_s", "throughput_fps", "opaque_half_s", "bytes_sent", "bytes_received",
      "occlusion_span_pixels",
      "occlusion_span_bytes", "occlusion_span_messages", "occlusion_span_pixels_applied",
      "occlusion_span_pixels_forwarded", "occlusion_dark_span_pixels",
      "occlusion_dark_span_pixels_applied", "planner", "planner_predicted_s", "planner_candidates",
      "bricks_rendered", "bricks_marched", "footprint_pixels",
      "rays_cast", "rays_skipped_occluded", "rays_coarse", "segments", "empty_segments",
      "empty_leaps", "shaded_segments", "visible_segments", "lit_segments", "cells_swept",
      "shaded_cells_swept", "nearest_segments",
      "nearest_shaded_segments", "post_segments", "post_visible_segments", "early_terminations",
      "pixels_blended", "host_wall_s", "host_peak_mib"};
  CHECK(result_columns(rows) == expected);
  std::vector<std::string> without = expected;
  without.erase(without.begin() + 15, without.begin() + 17);
  CHECK(result_columns({}) == without);
}

namespace {

// A row read back from results.csv (`text`, by column) and results.json (`o`): doubles bit for
// bit.
void check_doubles(const ResultRow& row, std::map<std::string, std::string>& text,
                   const nlohmann::json& o) {
  const std::vector<std::pair<std::string, double>> doubles = {
      {"step_mm", row.step_mm},         {"frame_time_s", row.frame_time_s},
      {"frame_time_min_s", row.frame_time_min_s},
      {"frame_time_max_s", row.frame_time_max_s},
      {"speedup", row.speedup},         {"render_s", row.render_s},
      {"occlusion_exchange_s", row.occlusion_exchange_s},
      {"compositing_s", row.compositing_s}, {"gather_s", row.gather_s},
      {"render_imbalance", row.render_imbalance}, {"critical_phase_s", row.critical_phase_s},
      {"critical_render_s", row.critical_render_s},
      {"critical_network_s", row.critical_network_s},
      {"latency_s", row.latency_s},     {"throughput_fps", row.throughput_fps},
      {"opaque_half_s", row.opaque_half_s},
      {"host_wall_s", row.host_wall_s}, {"host_peak_mib", row.host_peak_mib}};
  for (const auto& [name, value] : doubles) {
    INFO(name);
    CHECK(std::strtod(text[name].c_str(), nullptr) == value);
    REQUIRE(o[name].is_number());
    CHECK(o[name].get<double>() == value);
  }
}

// Integers exactly, every work counter included.
void check_counts(const ResultRow& row, std::map<std::string, std::string>& text,
                  const nlohmann::json& o) {
  const std::vector<std::pair<std::string, uint64_t>> counts = {
      {"nodes", uint64_t(row.nodes)},
      {"repeats", uint64_t(row.repeats)},
      {"cores_per_node", uint64_t(row.cores_per_node)},
      {"processors", uint64_t(row.processors)},
      {"width", uint64_t(row.width)},
      {"height", uint64_t(row.height)},
      {"bytes_sent", row.bytes_sent},
      {"bytes_received", row.bytes_received},
      {"occlusion_span_pixels", row.occlusion_span_pixels},
      {"occlusion_span_bytes", row.occlusion_span_bytes},
      {"occlusion_span_messages", row.occlusion_span_messages},
      {"occlusion_span_pixels_applied", row.occlusion_span_pixels_applied},
      {"occlusion_span_pixels_forwarded", row.occlusion_span_pixels_forwarded}};
  std::vector<std::pair<std::string, uint64_t>> all = counts;
  for (const WorkCounterField& f : work_counter_fields())
    all.emplace_back(f.name, row.work.*f.member);
  for (const auto& [name, value] : all) {
    INFO(name);
    CHECK(std::strtoull(text[name].c_str(), nullptr, 10) == value);
    REQUIRE(o[name].is_number_integer());
    CHECK(o[name].get<uint64_t>() == value);
  }
}

// Text fields as written.
void check_strings(const ResultRow& row, std::map<std::string, std::string>& text,
                   const nlohmann::json& o) {
  for (const auto& [name, value] :
       std::vector<std::pair<std::string, std::string>>{{"backend", row.backend},
                                                        {"compression", row.compression},
                                                        {"algorithm", row.algorithm},
                                                        {"occlusion", row.occlusion},
                                                        {"propagation", row.propagation},
                                                        {"schedule", row.schedule},
                                                        {"transfer_function",
                                                         row.transfer_function},
                                                        {"critical_phase",
                                                         row.critical_phase}}) {
    CHECK(text[name] == value);
    CHECK(o[name] == value);
  }
}

}  // namespace

TEST_CASE("results: CSV and JSON read back exactly") {
  TempDir dir;
  std::vector<ResultRow> rows = {sample_row(1, "none", "off"), sample_row(32, "lzo", "on")};
  rows[1].labels.push_back({"note", "a,\"quoted\" value"});  // needs CSV quoting
  rows[1].transfer_function = "tf|8";
  rows[1].frame_time_s = 0.1;
  rows[1].host_peak_mib = std::numeric_limits<double>::max();
  const Experiment x = sample_experiment();
  write_results(dir.str("out"), x, rows, false);

  const std::vector<std::string> columns = result_columns(rows);
  const auto csv = parse_csv(read(dir.path() / "out/results.csv"));
  REQUIRE(csv.size() == 3);
  CHECK(csv[0] == columns);
  const nlohmann::json json = nlohmann::json::parse(read(dir.path() / "out/results.json"));
  CHECK(json["experiment"] == "table2-head");
  CHECK(json["path"] == "experiments/table2-head.xml");
  CHECK(json["columns"].get<std::vector<std::string>>() == columns);
  REQUIRE(json["rows"].size() == 2);

  for (size_t r = 0; r < rows.size(); ++r) {
    const ResultRow& row = rows[r];
    const nlohmann::json& o = json["rows"][r];
    std::map<std::string, std::string> text;
    REQUIRE(csv[r + 1].size() == columns.size());
    for (size_t c = 0; c < columns.size(); ++c) text[columns[c]] = csv[r + 1][c];
    INFO("row " << r);
    check_doubles(row, text, o);
    check_counts(row, text, o);
    check_strings(row, text, o);
  }
  // A label only one row has: empty in the other.
  CHECK(parse_csv(read(dir.path() / "out/results.csv"))[1].at(15).empty());
  CHECK(csv[2].at(15) == "a,\"quoted\" value");
  CHECK(json["rows"][1]["note"] == "a,\"quoted\" value");
  CHECK(json["rows"][0]["note"] == "");
}

TEST_CASE("results: an existing results directory is refused without --force") {
  TempDir dir;
  const std::string out = dir.str("run");
  CHECK_NOTHROW(check_results_dir(out, false));  // creates it
  CHECK(fs::is_directory(out));
  std::vector<ResultRow> rows = {sample_row(1, "none", "off")};
  write_results(out, sample_experiment(), rows, false);
  for (const char* name : {"results.csv", "results.json", "results.md"})
    CHECK(fs::exists(out + "/" + name));
  const std::string before = read(out + "/results.csv");

  CHECK_THROWS_WITH(check_results_dir(out, false),
                    Contains(out + ": already holds results (results.csv); pass --force"));
  CHECK_THROWS_WITH(check_results_dir(out, false), Contains("choose another --out"));
  rows[0].frame_time_s = 42;
  CHECK_THROWS_AS(write_results(out, sample_experiment(), rows, false), UserError);
  CHECK(read(out + "/results.csv") == before);

  // Any one of the three files counts.
  fs::remove(out + "/results.csv");
  fs::remove(out + "/results.json");
  CHECK_THROWS_WITH(check_results_dir(out, false), Contains("(results.md)"));

  CHECK_NOTHROW(check_results_dir(out, true));
  write_results(out, sample_experiment(), rows, true);
  CHECK_THAT(read(out + "/results.csv"), Contains(",42,"));

  // A file where the directory should be.
  std::ofstream(dir.str("file")) << "x";
  CHECK_THROWS_WITH(check_results_dir(dir.str("file"), true),
                    Contains("exists and is not a directory"));
}

TEST_CASE("results: a failed write leaves no partial and no temporary file") {
  TempDir dir;
  const std::string out = dir.str("run");
  std::vector<ResultRow> rows = {sample_row(1, "none", "off")};
  write_results(out, sample_experiment(), rows, false);
  const std::string old_csv = read(out + "/results.csv");
  const std::string old_md = read(out + "/results.md");

  // Block the JSON file's temporary name with a non-empty directory: the CSV's temporary file
  // is then complete, the JSON's cannot be opened, and the write fails half-way.
  const fs::path blocker = out + "/results.json.tmp-" + std::to_string(::getpid());
  fs::create_directories(blocker / "x");
  rows[0].frame_time_s = 42;
  CHECK_THROWS_AS(write_results(out, sample_experiment(), rows, true), UserError);
  // The old results are untouched, and no temporary file is left behind.
  CHECK(read(out + "/results.csv") == old_csv);
  CHECK(read(out + "/results.md") == old_md);
  for (const auto& entry : fs::directory_iterator(out)) {
    INFO(entry.path());
    const std::string name = entry.path().filename().string();
    CHECK((name == "results.csv" || name == "results.json" || name == "results.md" ||
           entry.path() == blocker));
  }

  // Into a fresh directory: nothing at all appears.
  const std::string fresh = dir.str("fresh");
  fs::create_directories(fresh + "/results.md.tmp-" + std::to_string(::getpid()) + "/x");
  CHECK_THROWS_AS(write_results(fresh, sample_experiment(), rows, false), UserError);
  for (const auto& entry : fs::directory_iterator(fresh)) {
    INFO(entry.path());
    CHECK(entry.path().filename().string().rfind("results.md.tmp-", 0) == 0);
  }
}

TEST_CASE("results: paper values appear next to the rows they match") {
  TempDir dir;
  std::vector<ResultRow> rows;
  for (const int nodes : {1, 32})
    for (const std::string compression : {"none", "lzo"})
      for (const std::string occlusion : {"off", "on"}) {
        rows.push_back(sample_row(nodes, compression, occlusion));
        rows.back().speedup = nodes == 1 ? 1.5 : (compression == "lzo" ? 10.45 : 8.4);
      }
  write_results(dir.str(), sample_experiment(), rows, false);
  const std::string md = read(dir.path() / "results.md");
  const auto table = markdown_table(md);
  REQUIRE(table.size() == 1 + rows.size());
  const std::vector<std::string>& header = table[0];
  const auto col = [&](const std::string& name) {
    const auto it = std::find(header.begin(), header.end(), name);
    REQUIRE(it != header.end());
    return size_t(it - header.begin());
  };
  const size_t speedup = col("speedup");
  REQUIRE(header.at(speedup + 1) == "paper speedup");
  REQUIRE(header.at(speedup + 2) == "rel. error");
  for (size_t r = 0; r < rows.size(); ++r) {
    const std::vector<std::string>& cells = table[r + 1];
    INFO("row " << r << ": " << rows[r].processors << " " << rows[r].compression << " "
                << rows[r].occlusion);
    REQUIRE(cells.size() == header.size());
    CHECK(cells[col("processors")] == std::to_string(rows[r].processors));
    const bool lzo_off = rows[r].processors == 64 && rows[r].compression == "lzo" &&
                         rows[r].occlusion == "off";
    const bool none_on = rows[r].processors == 64 && rows[r].compression == "none" &&
                         rows[r].occlusion == "on";
    if (lzo_off) {
      CHECK(cells[speedup] == "10.45");
      CHECK(cells[speedup + 1] == "9.5");
      CHECK(cells[speedup + 2] == "+10.0 %");
    } else if (none_on) {  // "64.0" matches 64: numbers are compared as numbers
      CHECK(cells[speedup + 1] == "10.5");
      CHECK(cells[speedup + 2] == "-20.0 %");
    } else {
      CHECK(cells[speedup + 1].empty());
      CHECK(cells[speedup + 2].empty());
    }
  }
  CHECK_THAT(md, Contains("Paper values that match no row"));
  CHECK_THAT(md, Contains("Table 9: speedup = 20 where processors=128"));
  CHECK_THAT(md, Contains("All rows: fidelity full, step_mm"));

  const nlohmann::json json = nlohmann::json::parse(read(dir.path() / "results.json"));
  REQUIRE(json["paper"].size() == 3);
  CHECK(json["paper"][0]["rows"] == nlohmann::json::array({6}));
  CHECK(json["paper"][1]["rows"] == nlohmann::json::array({5}));
  CHECK(json["paper"][2]["rows"] == nlohmann::json::array());
  CHECK(json["paper"][0]["value"] == 9.5);
  CHECK(json["paper"][0]["source"] == "Table 2");
}
