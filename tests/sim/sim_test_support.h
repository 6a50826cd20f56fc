// Shared helpers for the simulator tests: an Engine per test case, the shipped platform files,
// throw-away platform files, and timed transfers and executions.
//
// SimGrid allows one Engine per process. CTest runs every test case in its own process
// (catch_discover_tests); running the executable by hand, give it one test case at a time.
#pragma once

#include <unistd.h>

#include <atomic>
#include <catch2/catch.hpp>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <sstream>
#include <simgrid/s4u.hpp>
#include <string>
#include <vector>

#include "sim/platform.h"

namespace sortlast::sim::test {

namespace fs = std::filesystem;

inline fs::path platform_path(const std::string& name) {
  return fs::path(SORTLAST_SOURCE_DIR) / "platforms" / name;
}

// The process's only Engine, quiet below warnings; with `model`, that network model is set
// (it must be, before the platform loads). Without, SimGrid's default (LV08) stays.
inline std::unique_ptr<simgrid::s4u::Engine> make_engine(
    std::optional<NetworkModel> model = std::nullopt) {
  INFO("SimGrid allows one Engine per process: run one test case per process (ctest does)");
  REQUIRE_FALSE(simgrid::s4u::Engine::has_instance());
  // SimGrid keeps and edits argv, so it must outlive the Engine.
  static char arg0[] = "sortlast_sim_tests";
  static char arg1[] = "--log=root.thresh:warning";
  static char* argv[] = {arg0, arg1, nullptr};
  static int argc = 2;
  auto engine = std::make_unique<simgrid::s4u::Engine>(&argc, argv);
  if (model) select_network_model(*model);
  return engine;
}

// A platform (or any) file in a fresh temporary directory, removed with the object.
class TempFile {
 public:
  TempFile(const std::string& name, const std::string& contents) {
    static std::atomic<int> counter{0};
    dir_ = fs::temp_directory_path() /
           ("sortlast_sim_test_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
    path_ = dir_ / name;
    std::ofstream(path_) << contents;
  }
  ~TempFile() {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  TempFile(const TempFile&) = delete;
  TempFile& operator=(const TempFile&) = delete;

  const fs::path& path() const { return path_; }

 private:
  fs::path dir_;
  fs::path path_;
};

// A file's bytes ("" if it cannot be read).
inline std::string file_text(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

// A platform file's text: the given zone body inside the DTD 4.1 boilerplate.
inline std::string platform_xml(const std::string& zone_body) {
  return "<?xml version='1.0'?>\n"
         "<!DOCTYPE platform SYSTEM \"https://simgrid.org/simgrid.dtd\">\n"
         "<platform version=\"4.1\">\n"
         "  <zone id=\"test\" routing=\"Full\">\n" +
         zone_body +
         "  </zone>\n"
         "</platform>\n";
}

// One message stream: `sizes` bytes sent one after another from src to dst.
struct Flow {
  simgrid::s4u::Host* src = nullptr;
  simgrid::s4u::Host* dst = nullptr;
  std::vector<double> sizes;  // bytes
};

// Runs all flows at once (each its own sender and receiver actor) until the simulation ends and
// returns, per flow, each message's duration in seconds: from the moment the receiver posts its
// get (the sender is already waiting, so the rendezvous is immediate) to the moment it returns.
inline std::vector<std::vector<double>> run_flows(simgrid::s4u::Engine& engine,
                                                  const std::vector<Flow>& flows) {
  static int payload = 0;  // the tests time transfers; what is carried does not matter
  std::vector<std::vector<double>> durations(flows.size());
  for (std::size_t f = 0; f < flows.size(); ++f) {
    const std::string mailbox = "flow-" + std::to_string(f);
    simgrid::s4u::Actor::create("sender-" + std::to_string(f), flows[f].src,
                                [mailbox, sizes = flows[f].sizes] {
                                  auto* box = simgrid::s4u::Mailbox::by_name(mailbox);
                                  for (double bytes : sizes)
                                    box->put(&payload, static_cast<uint64_t>(bytes));
                                });
    simgrid::s4u::Actor::create("receiver-" + std::to_string(f), flows[f].dst,
                                [mailbox, n = flows[f].sizes.size(), &out = durations[f]] {
                                  auto* box = simgrid::s4u::Mailbox::by_name(mailbox);
                                  for (std::size_t i = 0; i < n; ++i) {
                                    const double start = simgrid::s4u::Engine::get_clock();
                                    box->get<int>();
                                    out.push_back(simgrid::s4u::Engine::get_clock() - start);
                                  }
                                });
  }
  engine.run();
  return durations;
}

// Starts `count` executions of `flops` each on `host` at time 0, runs the simulation, and
// returns each one's completion date in seconds.
inline std::vector<double> run_executions(simgrid::s4u::Engine& engine,
                                          simgrid::s4u::Host* host, int count, double flops) {
  std::vector<double> done(static_cast<std::size_t>(count), -1.0);
  for (int i = 0; i < count; ++i)
    simgrid::s4u::Actor::create("exec-" + std::to_string(i), host,
                                [flops, &slot = done[static_cast<std::size_t>(i)]] {
                                  simgrid::s4u::this_actor::execute(flops);
                                  slot = simgrid::s4u::Engine::get_clock();
                                });
  engine.run();
  return done;
}

}  // namespace sortlast::sim::test
