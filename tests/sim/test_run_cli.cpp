// `sortlast run` end to end: results files, conservation, determinism across runs, occlusion
// saving work, and refusals that leave no results behind. Runs the real binary.
#include <catch2/catch.hpp>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <unistd.h>
#include <utility>
#include <vector>

#include "kernel/render/image.h"

using sortlast::FloatImage;
using sortlast::max_abs_difference;
using sortlast::read_exr;

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

fs::path scratch(const std::string& name) {
  const fs::path d = fs::temp_directory_path() /
                     ("sortlast-run-" + std::to_string(::getpid())) / name;
  fs::remove_all(d);
  fs::create_directories(d.parent_path());
  return d;
}

int run(const std::string& args, std::string* output = nullptr) {
  const fs::path log = fs::temp_directory_path() / ("sortlast-run-" + std::to_string(::getpid()) + ".log");
  const std::string cmd = std::string(SORTLAST_BINARY_DIR) + "/sortlast run " + args + " >" +
                          log.string() + " 2>&1";
  const int raw = std::system(cmd.c_str());
  if (output) {
    std::ifstream in(log);
    std::stringstream s;
    s << in.rdbuf();
    *output = s.str();
  }
  return WIFEXITED(raw) ? WEXITSTATUS(raw) : 128;
}

json rows_of(const fs::path& dir) {
  std::ifstream in(dir / "results.json");
  return json::parse(in).at("rows");
}

// `sortlast run ARGS --out OUT`, which must succeed (its output in `log`) and write `count`
// rows: those rows.
json run_rows(const std::string& args, const fs::path& out, std::string& log, size_t count) {
  const int status = run(args + " --out " + out.string(), &log);
  INFO(log);
  REQUIRE(status == 0);
  json rows = rows_of(out);
  REQUIRE(rows.size() == count);
  return rows;
}

// A <sweep> over the given parameters: (element@attribute, values) each.
std::string sweep(const std::vector<std::pair<std::string, std::string>>& params) {
  std::string xml = "  <sweep>\n";
  for (const auto& [name, values] : params)
    xml += "    <param name=\"" + name + "\" values=\"" + values + "\"/>\n";
  return xml + "  </sweep>\n";
}

std::string experiment(const std::string& name) {
  return std::string(SORTLAST_SOURCE_DIR) + "/experiments/" + name;
}

// The scene elements of a small experiment: the 48^3 supernova with two shells, 64x48.
const char* const kSmallScene =
    "  <dataset generator=\"supernova\" size=\"48\" seed=\"1\"/>\n"
    "  <transfer_function preset=\"isosurfaces\" centres=\"0.5 0.8\" half_width=\"0.06\""
    " opacity=\"0.15\" unit_length=\"1\"/>\n"
    "  <image width=\"64\" height=\"48\"/>\n"
    "  <render step=\"0.5\" brick_size=\"16\"/>\n";

// Writes DIR/NAME.xml: an experiment of `scene` elements on the paper's 32-node cluster (the
// <cluster> element's other attributes in `cluster`), then `rest` (sweep, frames, ...).
fs::path write_experiment(const fs::path& dir, const std::string& name, const std::string& scene,
                          const std::string& cluster, const std::string& rest) {
  fs::create_directories(dir);
  const fs::path xml = dir / (name + ".xml");
  std::ofstream(xml) << "<experiment name=\"" << name << "\">\n" << scene
                     << "  <cluster platform=\"" << SORTLAST_SOURCE_DIR
                     << "/platforms/paper-cluster-32.xml\" " << cluster << "/>\n" << rest
                     << "</experiment>\n";
  return xml;
}

}  // namespace

// SimGrid's INFO that a sleep is below its timing accuracy: a 512-node run with occlusion gave two
// before the simulator quieted the s4u_actor category (sim/simulation.cpp, EngineArgs).
TEST_CASE("a 512-node run's log has no SimGrid accuracy warnings", "[sim][run]") {
  const fs::path out = scratch("quiet-512");
  std::string log;
  REQUIRE(run(experiment("smoke.xml") + " --set cluster@nodes=512 --set render@brick_size=4" +
                  " --set compositing@compression=none --set occlusion@enabled=on" +
                  " --set cluster@platform=" + SORTLAST_SOURCE_DIR +
                  "/platforms/paper-cluster-1024.xml --out " + out.string(),
              &log) == 0);
  INFO(log);
  CHECK(rows_of(out).size() == 1);
  CHECK(log.find("numerical accuracy") == std::string::npos);
}

TEST_CASE("run writes one row per configuration, conserving bytes", "[sim][run]") {
  const fs::path out = scratch("smoke");
  std::string log;
  REQUIRE(run(experiment("smoke.xml") + " --out " + out.string(), &log) == 0);
  INFO(log);
  for (const char* f : {"results.csv", "results.json", "results.md"}) CHECK(fs::exists(out / f));
  const json rows = rows_of(out);
  REQUIRE(rows.size() == 6);
  for (const json& r : rows) {
    CHECK(r.at("bytes_sent") == r.at("bytes_received"));
    CHECK(r.at("frame_time_s").get<double>() > 0);
    CHECK(r.at("processors").get<int>() == 2 * r.at("nodes").get<int>());
  }
}

std::string file_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST_CASE("run is deterministic: simulated times, work and images are identical across runs "
          "and host thread counts",
          "[sim][run][determinism]") {
  const fs::path a = scratch("det-a"), b = scratch("det-b");
  REQUIRE(run(experiment("smoke.xml") + " --images --set render@threads=1 --out " + a.string()) ==
          0);
  REQUIRE(run(experiment("smoke.xml") + " --images --set render@threads=2 --out " + b.string()) ==
          0);
  for (int i = 0; i < 6; ++i) {
    const std::string png = "images/config-" + std::to_string(i) + ".png";
    INFO(png);
    REQUIRE(fs::exists(a / png));
    CHECK(file_bytes(a / png) == file_bytes(b / png));
  }
  json ra = rows_of(a), rb = rows_of(b);
  REQUIRE(ra.size() == rb.size());
  for (size_t i = 0; i < ra.size(); ++i) {
    ra[i].erase("host_wall_s");
    ra[i].erase("host_peak_mib");
    rb[i].erase("host_wall_s");
    rb[i].erase("host_peak_mib");
    CHECK(ra[i] == rb[i]);
  }
}

TEST_CASE("occlusion saves segments on a dense scene at 8 nodes, the more so the higher the "
          "opacity, and its scans cost the frame little",
          "[sim][run][occlusion]") {
  const fs::path dir = scratch("occ");
  // A solid shell: front nodes make pixels opaque early, nodes behind can skip them. The exact
  // network model keeps span latency small against this small frame's render time.
  auto shell = [](const char* name, const char* opacity) {
    return std::string("    <transfer_function name=\"") + name + "\">\n"
           "      <point value=\"0.4\" color=\"1 0.6 0.3\" opacity=\"0\"/>\n"
           "      <point value=\"0.7\" color=\"1 0.9 0.7\" opacity=\"" + opacity + "\"/>\n"
           "    </transfer_function>\n";
  };
  const fs::path xml = write_experiment(
      dir, "occlusion",
      "  <dataset generator=\"supernova\" size=\"128\" seed=\"2\"/>\n"
      "  <transfer_functions>\n" + shell("light", "0.3") + shell("dense", "0.9") +
          "  </transfer_functions>\n"
          "  <image width=\"480\" height=\"360\"/>\n"
          "  <render step=\"0.5\" brick_size=\"16\"/>\n",
      "nodes=\"8\" network=\"exact\"",
      "  <occlusion threshold=\"20\"/>\n" +
          sweep({{"transfer_function", "light dense"}, {"occlusion@enabled", "off on"}}));
  std::string log;
  REQUIRE(run(xml.string() + " --out " + (dir / "out").string() + " --jobs 2", &log) == 0);
  INFO(log);
  const json rows = rows_of(dir / "out");
  REQUIRE(rows.size() == 4);
  double saved[2] = {0, 0}, skipped[2] = {0, 0};
  for (int tf = 0; tf < 2; ++tf) {
    const json& off = rows[size_t(2 * tf)];
    const json& on = rows[size_t(2 * tf + 1)];
    INFO("transfer function " << on.at("transfer_function"));
    REQUIRE(off.at("occlusion") == "off");
    REQUIRE(on.at("transfer_function") == off.at("transfer_function"));
    CHECK(on.at("occlusion_span_pixels").get<uint64_t>() > 0);
    CHECK(on.at("segments").get<uint64_t>() < off.at("segments").get<uint64_t>());
    // The frame's slowest node here is one in front, which nobody's spans can help, while its
    // scans share its cores with its render threads: occlusion cannot shorten this frame (with
    // posted receives its direct send no longer differs either), but its scans must stay cheap:
    // 13.72 against 13.38 ms (+2.6 %) for the dense shell at threshold 20.
    CHECK(on.at("frame_time_s").get<double>() < 1.05 * off.at("frame_time_s").get<double>());
    saved[tf] = 1.0 - on.at("segments").get<double>() / off.at("segments").get<double>();
    skipped[tf] = on.at("rays_skipped_occluded").get<double>();
  }
  REQUIRE(rows[2].at("transfer_function") == "dense");
  CHECK(saved[1] > saved[0]);
  CHECK(skipped[1] > skipped[0]);
}

TEST_CASE("run refuses a platform with too few hosts and writes no results", "[sim][run][errors]") {
  const fs::path out = scratch("too-many");
  std::string log;
  // 8-voxel bricks: 216 of them, so 40 nodes fit the brick grid but not the 32 hosts.
  CHECK(run(experiment("smoke.xml") + " --set cluster@nodes=40 --set render@brick_size=8 --out " +
                out.string(),
            &log) == 2);
  INFO(log);
  CHECK(log.find("paper-cluster-32.xml") != std::string::npos);
  CHECK_FALSE(fs::exists(out / "results.csv"));
  CHECK_FALSE(fs::exists(out / "results.json"));
}

TEST_CASE("run refuses to overwrite results without --force", "[sim][run][errors]") {
  const fs::path out = scratch("twice");
  REQUIRE(run(experiment("smoke.xml") + " --out " + out.string()) == 0);
  std::string log;
  CHECK(run(experiment("smoke.xml") + " --out " + out.string(), &log) == 2);
  CHECK(log.find("--force") != std::string::npos);
  CHECK(run(experiment("smoke.xml") + " --force --out " + out.string()) == 0);
}

namespace {

// Rows without the host's measurements (which differ between runs).
json simulated_part(json rows) {
  for (json& r : rows) {
    r.erase("host_wall_s");
    r.erase("host_peak_mib");
  }
  return rows;
}

size_t line_count(const fs::path& p) {
  std::ifstream in(p);
  size_t n = 0;
  for (std::string line; std::getline(in, line);) ++n;
  return n;
}

// Starts `sortlast run ARGS` in its own process group; returns its pid.
pid_t start_run(const std::vector<std::string>& args, const fs::path& log) {
  const pid_t pid = fork();
  if (pid == 0) {
    setpgid(0, 0);
    std::FILE* f = std::freopen(log.c_str(), "w", stdout);
    (void)f;
    std::vector<std::string> all = {std::string(SORTLAST_BINARY_DIR) + "/sortlast", "run"};
    all.insert(all.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (std::string& a : all) argv.push_back(a.data());
    argv.push_back(nullptr);
    execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

}  // namespace

TEST_CASE("run --jobs 2 gives the rows and images of a serial run", "[sim][run][determinism]") {
  const fs::path a = scratch("jobs-1"), b = scratch("jobs-2");
  REQUIRE(run(experiment("smoke.xml") + " --images --out " + a.string()) == 0);
  std::string log;
  REQUIRE(run(experiment("smoke.xml") + " --images --jobs 2 --out " + b.string(), &log) == 0);
  INFO(log);
  CHECK(simulated_part(rows_of(a)) == simulated_part(rows_of(b)));
  for (int i = 0; i < 6; ++i) {
    const std::string exr = "images/config-" + std::to_string(i) + ".exr";
    CHECK(file_bytes(a / exr) == file_bytes(b / exr));
  }
  CHECK_FALSE(fs::exists(b / "journal.jsonl"));  // removed once the results are in place
}

TEST_CASE("a run killed after some configurations resumes without redoing or losing them",
          "[sim][run][resume]") {
  const fs::path whole = scratch("resume-whole"), cut = scratch("resume-cut");
  // A larger image so that each configuration takes long enough to be killed in between.
  const std::string bigger = "--set image@width=320 --set image@height=240";
  REQUIRE(run(experiment("smoke.xml") + " " + bigger + " --out " + whole.string()) == 0);

  const fs::path journal = cut / "journal.jsonl";
  const pid_t pid = start_run({experiment("smoke.xml"), "--set", "image@width=320", "--set",
                               "image@height=240", "--out", cut.string()},
                              cut.string() + ".log");
  // Header, the one-processor reference and two configurations: then SIGKILL, which gives the
  // run no chance to clean up.
  for (int i = 0; i < 20000 && line_count(journal) < 4; ++i) usleep(1000);
  ::kill(-pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  REQUIRE(WIFSIGNALED(status));  // it was still running: the test is not vacuous
  const size_t kept = line_count(journal);
  REQUIRE(kept >= 4);
  REQUIRE(kept < 8);  // header + reference + 6 configurations would be a finished run
  CHECK_FALSE(fs::exists(cut / "results.json"));
  // A torn line, as if killed in the middle of writing one.
  std::ofstream(journal, std::ios::app) << "{\"index\":5,\"row\":{\"nod";

  std::string log;
  CHECK(run(experiment("smoke.xml") + " " + bigger + " --out " + cut.string(), &log) == 2);
  CHECK(log.find("--resume") != std::string::npos);
  CHECK(run(experiment("smoke.xml") + " --out " + cut.string() + " --resume", &log) == 2);
  CHECK(log.find("another experiment") != std::string::npos);  // no --set: another fingerprint

  REQUIRE(run(experiment("smoke.xml") + " " + bigger + " --resume --out " + cut.string(), &log) ==
          0);
  INFO(log);
  // The configurations in the journal were not simulated again.
  size_t from_journal = 0;
  for (size_t at = 0; (at = log.find("from the journal", at)) != std::string::npos; ++at)
    ++from_journal;
  CHECK(from_journal == kept - 2);
  CHECK(simulated_part(rows_of(cut)) == simulated_part(rows_of(whole)));
  CHECK_FALSE(fs::exists(journal));
}

TEST_CASE("pipelined frames raise throughput over synchronous frames", "[sim][run][frames]") {
  const fs::path dir = scratch("frames");
  const fs::path xml = write_experiment(
      // LV08's latency factor makes compositing a large share of this small frame, which is
      // what pipelining overlaps.
      dir, "frames", kSmallScene, "nodes=\"3\" network=\"LV08\"",
      "  <frames count=\"5\" azimuth_increment=\"3\"/>\n"
      "  <sweep><param name=\"frames@pipelined\" values=\"off on\"/></sweep>\n");
  const fs::path out = dir / "out";
  std::string log;
  const json rows = run_rows(xml.string(), out, log, 2);
  INFO(log);
  const json& sync = rows[0];
  const json& piped = rows[1];
  for (const json& r : rows) {
    CHECK(r.at("bytes_sent") == r.at("bytes_received"));
    CHECK(r.at("latency_s").get<double>() > 0);
  }
  // Synchronous frames do not overlap; pipelined ones render the next frame while compositing.
  CHECK(sync.at("throughput_fps").get<double>() * sync.at("latency_s").get<double>() < 1.0);
  CHECK(piped.at("throughput_fps").get<double>() > 1.2 * sync.at("throughput_fps").get<double>());
}

TEST_CASE("a sweep over render parameters renders each configuration with its own",
          "[sim][run]") {
  const fs::path dir = scratch("render-params");
  const fs::path xml = write_experiment(
      dir, "params", kSmallScene, "nodes=\"2\"",
      sweep({{"render@interpolation", "trilinear nearest"}, {"render@shading_skip", "on off"}}));
  const fs::path out = dir / "out";
  std::string log;
  const json rows = run_rows(xml.string() + " --images", out, log, 4);
  INFO(log);
  // Without the skip every segment is shaded; with it fewer are, at the same image.
  for (size_t i : {size_t(0), size_t(2)}) {
    CHECK(rows[i].at("shaded_segments").get<uint64_t>() <
          rows[i + 1].at("shaded_segments").get<uint64_t>());
    CHECK(rows[i + 1].at("shaded_segments") == rows[i + 1].at("segments"));
    CHECK(file_bytes(out / ("images/config-" + std::to_string(i) + ".exr")) ==
          file_bytes(out / ("images/config-" + std::to_string(i + 1) + ".exr")));
  }
  // Nearest-neighbour sampling gives another image than trilinear.
  CHECK(file_bytes(out / "images/config-0.exr") != file_bytes(out / "images/config-2.exr"));
}

TEST_CASE("a sweep over a dataset option gives each configuration its own volume", "[sim][run]") {
  const fs::path dir = scratch("dataset-sweep");
  const fs::path xml = write_experiment(dir, "sizes", kSmallScene, "nodes=\"1\"",
                                        sweep({{"dataset@size", "32 48"}}));
  std::string log;
  const json rows = run_rows(xml.string(), dir / "out", log, 2);
  INFO(log);
  // 16-voxel bricks: a 2x2x2 grid at 32^3, 3x3x3 at 48^3 (the bricks of the first volume were
  // once reused for the second).
  CHECK(rows[0].at("bricks_rendered").get<int>() <= 8);
  CHECK(rows[1].at("bricks_rendered").get<int>() > 8);
  CHECK(rows[0].at("segments") != rows[1].at("segments"));
}

TEST_CASE("run refuses a node count beyond the brick grid before simulating anything",
          "[sim][run][errors]") {
  const fs::path dir = scratch("beyond-grid");
  // 48^3 in 16-voxel bricks: 27 bricks, so 28 nodes cannot each have one.
  const fs::path xml = write_experiment(dir, "beyond", kSmallScene, "nodes=\"1\"",
                                        sweep({{"cluster@nodes", "1 28"}}));
  const fs::path out = dir / "out";
  std::string log;
  CHECK(run(xml.string() + " --out " + out.string(), &log) == 2);
  INFO(log);
  CHECK(log.find("one brick at least per node") != std::string::npos);
  CHECK(log.find("got 28") != std::string::npos);
  CHECK(log.find("[1/") == std::string::npos);  // not even the 1-node configuration ran
  CHECK_FALSE(fs::exists(out / "journal.jsonl"));
  CHECK_FALSE(fs::exists(out / "results.csv"));
}

TEST_CASE("the 8-bit transport costs image error that grows with the node count and float does not",
          "[sim][run][transport]") {
  const fs::path dir = scratch("transport");
  const fs::path xml = write_experiment(
      dir, "transport",
      "  <dataset generator=\"supernova\" size=\"64\" seed=\"1\"/>\n"
      "  <transfer_function preset=\"isosurfaces\" centres=\"0.5 0.8 1.1\""
      " half_width=\"0.08\" opacity=\"0.08\" unit_length=\"1\"/>\n"
      "  <image width=\"96\" height=\"72\"/>\n"
      "  <render step=\"0.5\" brick_size=\"8\"/>\n",
      "nodes=\"1\"",
      sweep({{"compositing@transport", "float32 rgba8"}, {"cluster@nodes", "1 4 32"}}));
  const fs::path out = dir / "out";
  std::string log;
  const json rows = run_rows(xml.string() + " --images --jobs 2", out, log, 6);
  INFO(log);
  auto image = [&](int i) { return read_exr((out / ("images/config-" + std::to_string(i) +
                                                    ".exr")).string()); };
  const FloatImage reference = image(0);  // float32 transport, 1 node: the kernel's image
  double error[6];
  for (int i = 0; i < 6; ++i) error[i] = max_abs_difference(image(i), reference);
  for (int i = 0; i < 3; ++i) {
    INFO("nodes " << rows[size_t(i)].at("nodes"));
    CHECK(rows[size_t(i)].at("transport") == "float32");
    CHECK(error[i] <= 1e-5);  // float transport: exact to rounding at any node count
    CHECK(rows[size_t(3 + i)].at("transport") == "rgba8");
    CHECK(rows[size_t(3 + i)].at("bytes_sent").get<double>() <
          rows[size_t(i)].at("bytes_sent").get<double>());
  }
  // 4 bytes a pixel instead of 16: at 32 nodes the fragments outweigh the final RGB tiles.
  CHECK(rows[5].at("bytes_sent").get<double>() < 0.5 * rows[2].at("bytes_sent").get<double>());
  CHECK(error[3] <= 0.5 / 255 + 1e-6);  // one node: one quantization
  CHECK(error[5] > error[3]);           // each node in front adds one
  CHECK(error[5] > 1.0 / 255);
}

namespace {

// The lines of a timeline CSV, split at commas (its fields hold no commas or quotes).
std::vector<std::vector<std::string>> csv_lines(const fs::path& p) {
  std::vector<std::vector<std::string>> out;
  std::ifstream in(p);
  for (std::string line; std::getline(in, line);) {
    std::vector<std::string> fields;
    std::stringstream s(line);
    for (std::string f; std::getline(s, f, ',');) fields.push_back(f);
    out.push_back(std::move(fields));
  }
  return out;
}

// Checks configuration `index`'s timeline against its results row.
void check_timeline_file(const fs::path& file, size_t index, const json& row) {
  INFO(file.string());
  const auto lines = csv_lines(file);
  REQUIRE(lines.size() > 1);
  CHECK(lines[0] == std::vector<std::string>{"config", "frame", "node", "actor", "phase",
                                              "start_s", "end_s"});
  const int nodes = row.at("nodes").get<int>();
  std::vector<int> render_rows(size_t(nodes), 0);
  double master_end = 0, critical_s = 0;
  for (size_t i = 1; i < lines.size(); ++i) {
    const auto& l = lines[i];
    REQUIRE(l.size() == 7);
    CHECK(l[0] == std::to_string(index));
    const double start = std::stod(l[5]), end = std::stod(l[6]);
    CHECK(start <= end);
    if (l[2] == "master") {
      if (l[3] == "master") master_end = std::max(master_end, end);
    } else {
      const int node = std::stoi(l[2]);
      REQUIRE(node >= 0);
      REQUIRE(node < nodes);
      if (l[4] == "render" && l[3] != "critical") ++render_rows[size_t(node)];
    }
    if (l[3] == "critical") critical_s += end - start;
  }
  for (int n : render_rows) CHECK(n == row.at("cores_per_node").get<int>());
  const double frame = row.at("frame_time_s").get<double>();
  CHECK_THAT(master_end, Catch::Matchers::WithinAbs(frame, 1e-9));
  CHECK_THAT(critical_s, Catch::Matchers::WithinAbs(frame, 1e-9));
}

}  // namespace

TEST_CASE("run --timeline writes one timeline per configuration, refused like results",
          "[sim][run][timeline]") {
  const fs::path out = scratch("timeline");
  std::string log;
  const json rows = run_rows(experiment("smoke.xml") + " --timeline", out, log, 6);
  INFO(log);
  for (size_t i = 0; i < rows.size(); ++i) {
    CHECK(rows[i].at("render_imbalance").get<double>() >= 1.0);
    CHECK_FALSE(rows[i].at("critical_phase").get<std::string>().empty());
    check_timeline_file(out / ("timelines/config-" + std::to_string(i) + ".csv"), i, rows[i]);
  }
  const std::string before = file_bytes(out / "timelines/config-3.csv");
  // Results and timelines of an earlier run are refused without --force, and left alone.
  CHECK(run(experiment("smoke.xml") + " --timeline --out " + out.string(), &log) == 2);
  CHECK(log.find("--force") != std::string::npos);
  for (const char* f : {"results.csv", "results.json", "results.md"}) fs::remove(out / f);
  CHECK(run(experiment("smoke.xml") + " --out " + out.string(), &log) == 2);
  CHECK(log.find("already holds timelines") != std::string::npos);
  CHECK(file_bytes(out / "timelines/config-3.csv") == before);
  // --force starts over: a run of fewer configurations leaves no timeline of the old ones.
  REQUIRE(run(experiment("smoke.xml") + " --set cluster@nodes=2 --timeline --force --out " +
                  out.string(),
              &log) == 0);
  CHECK(rows_of(out).size() == 2);
  CHECK(fs::exists(out / "timelines/config-1.csv"));
  CHECK_FALSE(fs::exists(out / "timelines/config-2.csv"));
  // The MPI backend writes measured timelines (tests/mpi) but no trace.
  CHECK(run(experiment("smoke.xml") + " --backend mpi --trace --out " + out.string() + "-mpi",
            &log) == 2);
  CHECK(log.find("--trace") != std::string::npos);
}

TEST_CASE("a resumed run with --timeline has each timeline once, as an uninterrupted run",
          "[sim][run][resume][timeline]") {
  const fs::path whole = scratch("timeline-whole"), cut = scratch("timeline-cut");
  const std::vector<std::string> bigger = {"--set", "image@width=320", "--set",
                                           "image@height=240", "--timeline"};
  std::string args = experiment("smoke.xml");
  for (const std::string& a : bigger) args += " " + a;
  REQUIRE(run(args + " --out " + whole.string()) == 0);

  std::vector<std::string> cut_args = {experiment("smoke.xml")};
  cut_args.insert(cut_args.end(), bigger.begin(), bigger.end());
  cut_args.insert(cut_args.end(), {"--out", cut.string()});
  const fs::path journal = cut / "journal.jsonl";
  const pid_t pid = start_run(cut_args, cut.string() + ".log");
  // Header, the reference and two configurations, then SIGKILL.
  for (int i = 0; i < 20000 && line_count(journal) < 4; ++i) usleep(1000);
  ::kill(-pid, SIGKILL);
  int status = 0;
  waitpid(pid, &status, 0);
  REQUIRE(WIFSIGNALED(status));
  const size_t kept = line_count(journal);
  REQUIRE(kept >= 4);
  REQUIRE(kept < 8);
  // A journaled configuration's timeline is there; one removed by hand is simulated again.
  REQUIRE(fs::exists(cut / "timelines/config-0.csv"));
  REQUIRE(fs::exists(cut / "timelines/config-1.csv"));
  const std::string first = file_bytes(cut / "timelines/config-0.csv");
  fs::remove(cut / "timelines/config-1.csv");

  std::string log;
  CHECK(run(experiment("smoke.xml") + " --set image@width=320 --set image@height=240 --resume "
                "--out " + cut.string(),
            &log) == 2);  // without --timeline: another run's journal
  CHECK(log.find("--timeline") != std::string::npos);
  REQUIRE(run(args + " --resume --out " + cut.string(), &log) == 0);
  INFO(log);
  size_t from_journal = 0;
  for (size_t at = 0; (at = log.find("from the journal", at)) != std::string::npos; ++at)
    ++from_journal;
  CHECK(from_journal == kept - 3);
  CHECK(file_bytes(cut / "timelines/config-0.csv") == first);
  size_t files = 0;
  for (const auto& e : fs::directory_iterator(cut / "timelines")) {
    (void)e;
    ++files;
  }
  CHECK(files == 6);
  for (int i = 0; i < 6; ++i) {
    const std::string name = "timelines/config-" + std::to_string(i) + ".csv";
    CHECK(file_bytes(cut / name) == file_bytes(whole / name));
  }
}

TEST_CASE("run with streamed bricks gives the resident run's rows and images",
          "[sim][run][bricks]") {
  // 4 nodes of 2 cores rendering 8^3 bricks of a 64^3 supernova, without and with occlusion
  // (band timing: a brick is held across simulated time while its bands render).
  const fs::path dir = scratch("bricks");
  const std::string scene =
      "  <dataset generator=\"supernova\" size=\"64\" seed=\"2\"/>\n"
      "  <transfer_function preset=\"isosurfaces\" centres=\"0.5 0.8\" half_width=\"0.06\""
      " opacity=\"0.15\" unit_length=\"1\"/>\n"
      "  <image width=\"64\" height=\"48\"/>\n"
      "  <render step=\"0.5\" brick_size=\"8\"/>\n"
      "  <occlusion threshold=\"20\" timing=\"band\" band_rows=\"8\"/>\n";
  const fs::path xml = write_experiment(dir, "bricks", scene, "nodes=\"4\" cores_per_node=\"2\"",
                                        sweep({{"occlusion@enabled", "off on"}}));
  std::string log;
  const std::string args = xml.string() + " --images --set render@bricks=";
  json resident = run_rows(args + "resident", dir / "resident", log, 2);
  json streamed = run_rows(args + "streamed", dir / "streamed", log, 2);
  for (size_t i = 0; i < 2; ++i) {
    INFO("configuration " << i);
    CHECK(resident[i].at("bricks_rendered").get<uint64_t>() > 100);
    for (json* rows : {&resident, &streamed}) {
      (*rows)[i].erase("host_wall_s");
      (*rows)[i].erase("host_peak_mib");
    }
    CHECK(resident[i] == streamed[i]);
    const std::string exr = "images/config-" + std::to_string(i) + ".exr";
    REQUIRE(fs::exists(dir / "resident" / exr));
    CHECK(file_bytes(dir / "resident" / exr) == file_bytes(dir / "streamed" / exr));
  }
}

TEST_CASE("run with streamed bricks takes a volume too large for memory when resident",
          "[sim][run][bricks]") {
  // 64^3 voxels need at least 2.25 MiB of resident bricks; with 2 MiB the resident run is
  // refused before anything runs, and the streamed one (8^3 bricks in flight) runs.
  const fs::path dir = scratch("bricks-large");
  const std::string scene =
      "  <dataset generator=\"supernova\" size=\"64\" seed=\"2\"/>\n"
      "  <transfer_function preset=\"isosurfaces\" centres=\"0.5\" half_width=\"0.06\""
      " opacity=\"0.15\" unit_length=\"1\"/>\n"
      "  <image width=\"16\" height=\"12\"/>\n"
      "  <render step=\"1\" brick_size=\"8\"/>\n";
  const fs::path xml = write_experiment(dir, "large", scene, "nodes=\"2\" cores_per_node=\"1\"",
                                        sweep({{"occlusion@enabled", "off"}}));
  ::setenv("SORTLAST_MEMORY_LIMIT_MIB", "2", 1);
  std::string log;
  const int resident = run(xml.string() + " --out " + (dir / "resident").string(), &log);
  const std::string resident_log = log;
  const int streamed = run(xml.string() + " --set render@bricks=streamed --out " +
                               (dir / "streamed").string(),
                           &log);
  ::unsetenv("SORTLAST_MEMORY_LIMIT_MIB");
  INFO(resident_log);
  CHECK(resident == 2);
  CHECK(resident_log.find("render@bricks=streamed") != std::string::npos);
  CHECK(!fs::exists(dir / "resident" / "results.csv"));
  INFO(log);
  REQUIRE(streamed == 0);
  CHECK(fs::exists(dir / "streamed" / "results.csv"));
}

TEST_CASE("a sweep over render@gradient builds each encoding's bricks", "[sim][run][gradient]") {
  // Configurations that differ only in the gradient encoding must not share a scene's bricks
  // (the runner's scene key): the compact one then shades differently with the same work.
  const fs::path dir = scratch("gradient");
  const std::string scene =
      "  <dataset generator=\"supernova\" size=\"32\" seed=\"2\"/>\n"
      "  <transfer_function preset=\"isosurfaces\" centres=\"0.5 0.8\" half_width=\"0.06\""
      " opacity=\"0.15\" unit_length=\"1\"/>\n"
      "  <image width=\"48\" height=\"32\"/>\n"
      "  <render step=\"0.5\" brick_size=\"8\"/>\n";
  const fs::path xml = write_experiment(dir, "gradient", scene, "nodes=\"2\" cores_per_node=\"1\"",
                                        sweep({{"render@gradient", "float32 octahedral16"}}));
  std::string log;
  json rows = run_rows(xml.string() + " --images", dir / "out", log, 2);
  REQUIRE(rows.size() == 2);
  CHECK(rows[0].at("bricks_rendered").get<uint64_t>() > 10);
  CHECK(rows[0].at("segments") == rows[1].at("segments"));
  CHECK(rows[0].at("shaded_segments") == rows[1].at("shaded_segments"));
  CHECK(file_bytes(dir / "out" / "images/config-0.exr") !=
        file_bytes(dir / "out" / "images/config-1.exr"));
}
