// Calibrating a target CPU from the paper's single-processor time: the platform rewrite keeps the
// file's comments, the calibrated platform makes one simulated processor take exactly the paper's
// time on the calibration scene, and the shipped platforms are calibrated for the current kernel
// and cost model.
#include <catch2/catch.hpp>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <unistd.h>

#include "kernel/util/error.h"
#include "sim/target_calibration.h"
#include "sim_test_support.h"

using namespace sortlast;
using namespace sortlast::sim;
using Catch::Matchers::Contains;
using sortlast::sim::test::file_text;
namespace fs = std::filesystem;

namespace {

fs::path platform(const std::string& name) {
  return fs::path(SORTLAST_SOURCE_DIR) / "platforms" / name;
}

fs::path target_scratch(const std::string& name) {
  const fs::path d = fs::temp_directory_path() / ("sortlast-target-" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d / name;
}

int run_sortlast(const std::string& args, std::string* output) {
  const fs::path log = target_scratch("log.txt");
  const std::string cmd = std::string(SORTLAST_BINARY_DIR) + "/sortlast " + args + " >" +
                          log.string() + " 2>&1";
  const int raw = std::system(cmd.c_str());
  *output = file_text(log);
  return WIFEXITED(raw) ? WEXITSTATUS(raw) : 128;
}

}  // namespace

TEST_CASE("with_speed sets every host's speed and the calibration property, nothing else",
          "[calibration]") {
  const std::string before = file_text(platform("paper-cluster-32.xml"));
  const std::string after = with_speed(before, "p.xml", "0.5Gf", "paper");
  // The cluster's and the master's speeds changed; a speed quoted in a comment did not.
  const std::string with_comment = "<!-- e.g. <host id=\"x\" speed=\"7Gf\"/> -->\n" + before;
  const std::string after_comment = with_speed(with_comment, "p.xml", "0.5Gf", "pending");
  CHECK(after_comment.find("<!-- e.g. <host id=\"x\" speed=\"7Gf\"/> -->") == 0);
  CHECK(after.find("speed=\"0.5Gf\" core=\"2\"") != std::string::npos);
  CHECK(after.find("<host id=\"master\" speed=\"0.5Gf\"") != std::string::npos);
  CHECK(after_comment.find("value=\"paper\"") == std::string::npos);
  CHECK(after.find("<prop id=\"calibration\" value=\"paper\"/>") != std::string::npos);
  // Only those attributes: the rest of the text is unchanged, line for line.
  CHECK(std::count(before.begin(), before.end(), '\n') == std::count(after.begin(), after.end(), '\n'));
  CHECK_THROWS_WITH(with_speed("<platform/>", "p.xml", "1Gf", "paper"), Contains("p.xml"));
}

TEST_CASE("paper_single_processor_ms reads the paper's time and names a platform without one",
          "[calibration]") {
  CHECK(paper_single_processor_ms(platform("paper-cluster-32.xml").string()) == 2140);
  CHECK(paper_single_processor_ms(platform("xeon-e5345-8core.xml").string()) == 1981);
  CHECK_THROWS_WITH(paper_single_processor_ms(platform("this-machine.xml").string()),
                    Contains("this-machine.xml") && Contains("paper_single_processor_ms"));
  CHECK(speed_attribute(2.5e9) == "2.5Gf");
}

TEST_CASE("a calibrated platform makes one simulated processor take the paper's time",
          "[calibration][run]") {
  const fs::path copy = target_scratch("cluster.xml");
  fs::copy_file(platform("paper-cluster-32.xml"), copy, fs::copy_options::overwrite_existing);
  const fs::path scene = target_scratch("scene.xml");
  std::ofstream(scene) << "<scene>\n  <dataset generator=\"supernova\" size=\"48\" seed=\"1\"/>\n"
                          "  <transfer_function preset=\"isosurfaces\" centres=\"0.5 0.8\""
                          " half_width=\"0.06\" opacity=\"0.15\" unit_length=\"1\"/>\n"
                          "  <image width=\"96\" height=\"72\"/>\n"
                          "  <render step=\"0.5\" brick_size=\"16\"/>\n</scene>\n";
  std::string log;
  REQUIRE(run_sortlast("calibrate-target " + copy.string() + " --scene " + scene.string(), &log) == 0);
  INFO(log);
  CHECK(file_text(copy).find("value=\"paper\"") != std::string::npos);
  CHECK(run_sortlast("calibrate-target --check " + copy.string() + " --scene " + scene.string(),
                 &log) == 0);

  // The same scene on one processor of the calibrated platform renders in 2140 ms.
  const fs::path xml = target_scratch("one.xml");
  std::ofstream(xml) << "<experiment name=\"one\">\n"
                        "  <dataset generator=\"supernova\" size=\"48\" seed=\"1\"/>\n"
                        "  <transfer_function preset=\"isosurfaces\" centres=\"0.5 0.8\""
                        " half_width=\"0.06\" opacity=\"0.15\" unit_length=\"1\"/>\n"
                        "  <image width=\"96\" height=\"72\"/>\n"
                        "  <render step=\"0.5\" brick_size=\"16\"/>\n"
                        "  <cluster platform=\"" << copy.string()
                     << "\" nodes=\"1\" cores_per_node=\"1\"/>\n</experiment>\n";
  const fs::path out = target_scratch("out");
  fs::remove_all(out);
  REQUIRE(run_sortlast("run " + xml.string() + " --out " + out.string(), &log) == 0);
  const nlohmann::json row = nlohmann::json::parse(file_text(out / "results.json")).at("rows")[0];
  // Speeds are written with six significant digits.
  CHECK_THAT(row.at("render_s").get<double>(), Catch::Matchers::WithinRel(2.140, 1e-5));

  // A platform whose speed no longer matches is reported as stale.
  const std::string faster = with_speed(file_text(copy), copy.string(), "3Gf", "paper");
  std::ofstream(copy) << faster;
  CHECK(run_sortlast("calibrate-target --check " + copy.string() + " --scene " + scene.string(),
                 &log) == 2);
  CHECK_THAT(log, Contains("stale"));
}

TEST_CASE("the shipped platforms are calibrated for the current kernel and cost model",
          "[calibration]") {
  std::string log;
  const std::string root(SORTLAST_SOURCE_DIR);
  const int status = run_sortlast(
      "calibrate-target --check " + root + "/platforms/paper-cluster-32.xml " + root +
          "/platforms/paper-cluster-64.xml " + root + "/platforms/paper-cluster-256.xml " + root +
          "/platforms/paper-cluster-32-shared.xml " + root +
          "/platforms/xeon-e5345-8core.xml --scene " + root +
          "/experiments/scenes/paper-single-node.xml",
      &log);
  INFO(log);
  CHECK(status == 0);  // if not: run `sortlast calibrate-target` on them (the message says how)
}
