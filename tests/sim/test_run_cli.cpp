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

std::string experiment(const std::string& name) {
  return std::string(SORTLAST_SOURCE_DIR) + "/experiments/" + name;
}

}  // namespace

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

TEST_CASE("occlusion saves segments and frame time on a dense scene at 8 nodes",
          "[sim][run][occlusion]") {
  const fs::path dir = scratch("occ");
  fs::create_directories(dir);
  const fs::path xml = dir / "occlusion.xml";
  // A solid shell: front nodes make pixels opaque early, nodes behind can skip them. The exact
  // network model keeps span latency small against this small frame's render time.
  std::ofstream(xml) << "<experiment name=\"occlusion\">\n"
                        "  <dataset generator=\"supernova\" size=\"128\" seed=\"2\"/>\n"
                        "  <transfer_function>\n"
                        "    <point value=\"0.4\" color=\"1 0.6 0.3\" opacity=\"0\"/>\n"
                        "    <point value=\"0.7\" color=\"1 0.9 0.7\" opacity=\"0.9\"/>\n"
                        "  </transfer_function>\n"
                        "  <image width=\"480\" height=\"360\"/>\n"
                        "  <render step=\"0.5\" brick_size=\"16\"/>\n"
                        "  <cluster platform=\"" << std::string(SORTLAST_SOURCE_DIR)
                     << "/platforms/paper-cluster-32.xml\" nodes=\"8\" network=\"exact\"/>\n"
                        "  <occlusion threshold=\"20\"/>\n"
                        "  <sweep><param name=\"occlusion@enabled\" values=\"off on\"/></sweep>\n"
                        "</experiment>\n";
  std::string log;
  REQUIRE(run(xml.string() + " --out " + (dir / "out").string(), &log) == 0);
  INFO(log);
  const json rows = rows_of(dir / "out");
  REQUIRE(rows.size() == 2);
  const json& off = rows[0];
  const json& on = rows[1];
  REQUIRE(off.at("occlusion") == "off");
  CHECK(on.at("occlusion_span_pixels").get<uint64_t>() > 0);
  CHECK(on.at("segments").get<uint64_t>() < off.at("segments").get<uint64_t>());
  CHECK(on.at("frame_time_s").get<double>() < off.at("frame_time_s").get<double>());
}

TEST_CASE("run refuses a platform with too few hosts and writes no results", "[sim][run][errors]") {
  const fs::path out = scratch("too-many");
  std::string log;
  CHECK(run(experiment("smoke.xml") + " --set cluster@nodes=40 --out " + out.string(), &log) == 2);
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
