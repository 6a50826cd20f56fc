// The MPI backend end to end: `mpirun -np N sortlast run --backend mpi` on 1 to 4 ranks of
// this machine. Its final frames must equal the single-node kernel's (float <= 1e-5, 8-bit
// <= 1 LSB) with compression and occlusion off and on; spans must never hide a visible pixel;
// its traffic and work must be the simulator's for the same configuration (one protocol, two
// transports); a failing rank and bad input must end every rank with an error, not a hang.
// Runs the real binary under mpirun (SORTLAST_MPIEXEC); CTest's timeout catches a hang.
#include <catch2/catch.hpp>

#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>

#include "kernel/render/image.h"
#include "sim/experiment.h"
#include "sim/runner.h"
#include "sim/simulation.h"

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

fs::path scratch(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / ("sortlast-mpi-" + std::to_string(::getpid())) / name;
  fs::remove_all(d);
  fs::create_directories(d.parent_path());
  return d;
}

const std::string kScene = std::string(SORTLAST_SOURCE_DIR) + "/tests/mpi/mpi-small.xml";

#if defined(__has_feature)
#if __has_feature(address_sanitizer)
#define SORTLAST_TEST_ASAN 1
#endif
#endif

// Under ASan, the ranks run without LeakSanitizer: its end-of-process scan stops every thread,
// and with OpenMPI's progress threads exiting meanwhile its tracer crashes now and then
// ("Tracer caught signal 11"), failing a rank at random. Memory errors and undefined behaviour
// are still reported; the protocol's own code is leak-checked over the simulator's and the
// loopback's transports (the sim: and kernel tests).
std::string rank_environment() {
#ifdef SORTLAST_TEST_ASAN
  const char* own = std::getenv("ASAN_OPTIONS");
  return std::string("ASAN_OPTIONS='detect_leaks=0") + (own ? std::string(":") + own : "") + "' ";
#else
  return "";
#endif
}

// Runs `sortlast ARGS` (under mpirun with `ranks` ranks when ranks > 0); returns the exit
// status, the combined output in *output. --oversubscribe: 3 ranks on 2 cores;
// --allow-run-as-root: CI runs as root.
int run(int ranks, const std::string& args, std::string* output = nullptr,
        const std::string& env = "") {
  const fs::path log =
      fs::temp_directory_path() / ("sortlast-mpi-" + std::to_string(::getpid()) + ".log");
  std::string cmd = env + " ";
  if (ranks > 0)
    cmd += rank_environment() + std::string(SORTLAST_MPIEXEC) +
           " --allow-run-as-root --oversubscribe -np " + std::to_string(ranks) + " ";
  cmd += std::string(SORTLAST_BINARY_DIR) + "/sortlast " + args + " >" + log.string() + " 2>&1";
  const int raw = std::system(cmd.c_str());
  std::ifstream in(log);
  std::stringstream s;
  s << in.rdbuf();
  if (output) *output = s.str();
  UNSCOPED_INFO("command: " << cmd << "\noutput:\n" << s.str());
  return WIFEXITED(raw) ? WEXITSTATUS(raw) : 128;
}

json rows_of(const fs::path& dir) {
  std::ifstream in(dir / "results.json");
  return json::parse(in).at("rows");
}

// The kernel's own frame of the test scene on one node (the reference of every check).
sortlast::FloatImage kernel_frame() {
  const sortlast::sim::Experiment x = sortlast::sim::load_experiment(kScene, {"cluster@nodes=1"});
  const sortlast::sim::Configuration& c = x.configurations.front();
  const sortlast::sim::PreparedScene scene = sortlast::sim::prepare_scene(c);
  const auto cameras = sortlast::sim::camera_path(c, scene.source->info());
  return scene.renderer->render(cameras.back(), 1);
}

// 2 and 3 ranks: images against the kernel, occlusion against no occlusion, rows; composited
// by `algorithm` (kernel/cluster/strategies/registry.h); `lzo_only`: the LZO half of the
// scene's sweep (occlusion off and on), to save CI time; spans propagated by `propagation`
// (occlusion@propagation).
void check_ranks(int ranks, const std::string& algorithm = "direct-send", bool lzo_only = false,
                 const std::string& propagation = "direct") {
  const fs::path out =
      scratch("ranks-" + std::to_string(ranks) + "-" + algorithm + "-" + propagation);
  std::string output;
  REQUIRE(run(ranks, "run " + kScene + " --backend mpi --images --repeats 1 --warmup 0 --set "
                     "cluster@nodes=" + std::to_string(ranks) + " --set compositing@algorithm=" +
                     algorithm + (lzo_only ? " --set compositing@compression=lzo" : "") +
                     " --set occlusion@propagation=" + propagation +
                     " --out " + out.string(), &output) == 0);
  const json rows = rows_of(out);
  REQUIRE(rows.size() == (lzo_only ? 2u : 4u));
  // The sweep changes compression and occlusion only: one scene, opened and built once, and
  // every configuration's images below are checked on it.
  size_t builds = 0;
  for (size_t at = output.find("bricks built in"); at != std::string::npos;
       at = output.find("bricks built in", at + 1))
    ++builds;
  CHECK(builds == 1);
  const sortlast::FloatImage reference = kernel_frame();
  const sortlast::Image8 reference8 = sortlast::quantize_rgb(reference);
  sortlast::FloatImage without_occlusion[2];
  uint64_t span_pixels = 0;
  for (size_t i = 0; i < rows.size(); ++i) {
    const json& r = rows[i];
    INFO("configuration " << i << ": " << r.dump());
    CHECK(r.at("backend") == "mpi");
    CHECK(r.at("nodes") == ranks);
    CHECK(r.at("propagation") == propagation);
    CHECK(r.at("algorithm").get<std::string>().rfind(algorithm, 0) == 0);
    CHECK(r.at("bytes_sent") == r.at("bytes_received"));
    CHECK(r.at("frame_time_s").get<double>() > 0);
    CHECK(r.at("frame_time_s").get<double>() >= r.at("render_s").get<double>());
    const std::string stem = (out / "images" / ("config-" + std::to_string(i))).string();
    const sortlast::FloatImage image = sortlast::read_exr(stem + ".exr");
    CHECK(sortlast::max_abs_difference(sortlast::read_png(stem + ".png"), reference8) <= 1);
    const bool lzo = r.at("compression") == "lzo", occlusion = r.at("occlusion") == "on";
    if (!occlusion) {
      // The exact pipeline: only float rounding of the compositing order differs.
      CHECK(sortlast::max_abs_difference(image, reference) <= 1e-5);
      without_occlusion[lzo] = image;
      CHECK(r.at("occlusion_span_pixels") == 0);
    } else {
      // Occlusion snaps T to 0 at the opacity threshold and spans hide only pixels already
      // opaque in front: within 0.5/255 of the frame without occlusion.
      CHECK(sortlast::max_abs_difference(image, without_occlusion[lzo]) <= 0.5 / 255);
      CHECK(sortlast::max_abs_difference(image, reference) <= 0.5 / 255);
      CHECK(r.at("rays_skipped_occluded").get<uint64_t>() > 0);
      span_pixels += r.at("occlusion_span_pixels").get<uint64_t>();
    }
  }
  // The scene's shells are nearly opaque: nodes in front have something to tell.
  if (ranks > 1) CHECK(span_pixels > 0);
}

}  // namespace

TEST_CASE("2 ranks give the frame of the kernel with compression and occlusion off and on",
          "[mpi]") {
  check_ranks(2);
}

TEST_CASE("3 ranks give the frame of the kernel with compression and occlusion off and on",
          "[mpi]") {
  check_ranks(3);
}

// Binary swap on 3 ranks folds one rank into its neighbour first; radix-k on 2 ranks is one
// round of k = 2; the tree on 3 ranks has a rank without a partner in its first round.
TEST_CASE("binary swap, radix-k and tree on 2 and 3 ranks give the frame of the kernel",
          "[mpi][strategies]") {
  check_ranks(3, "binary-swap", true);
  check_ranks(2, "radix-k", true);
  check_ranks(3, "tree", true);
}

// Relayed spans on 4 ranks: a chain of three links, ends passed down it; the tree on 3.
TEST_CASE("relayed spans and spans along the tree give the frame of the kernel on MPI ranks",
          "[mpi]") {
  check_ranks(4, "direct-send", true, "relay");
  check_ranks(3, "direct-send", true, "tree");
}

// Level of detail on 3 ranks (LZO half of the sweep): the frame stays within the budget of the
// kernel's frame without it, rays go coarse, and with occlusion the dark spans travel.
TEST_CASE("level of detail on 3 MPI ranks stays within its budget of the kernel's frame",
          "[mpi][lod]") {
  const fs::path out = scratch("ranks-3-lod");
  const int levels = 2;
  REQUIRE(run(3, "run " + kScene + " --backend mpi --images --repeats 1 --warmup 0 --set "
                 "cluster@nodes=3 --set compositing@compression=lzo --set render@lod=transmittance"
                 " --set render@lod_levels=" + std::to_string(levels) + " --out " +
                 out.string()) == 0);
  const json rows = rows_of(out);
  REQUIRE(rows.size() == 2u);
  const sortlast::FloatImage reference = kernel_frame();
  const sortlast::Image8 reference8 = sortlast::quantize_rgb(reference);
  for (size_t i = 0; i < rows.size(); ++i) {
    const json& r = rows[i];
    INFO("configuration " << i << ": " << r.dump());
    const std::string stem = (out / "images" / ("config-" + std::to_string(i))).string();
    CHECK(sortlast::max_abs_difference(sortlast::read_png(stem + ".png"), reference8) <=
          1 + levels);
    CHECK(sortlast::max_abs_difference(sortlast::read_exr(stem + ".exr"), reference) <=
          (0.5 + levels) / 255);
    CHECK(r.at("rays_coarse").get<uint64_t>() > 0);
    const uint64_t dark = r.at("occlusion_dark_span_pixels").get<uint64_t>();
    if (r.at("occlusion") == "on") {
      CHECK(dark > 0);
    } else {
      CHECK(dark == 0);  // no exchange without occlusion
    }
  }
}

TEST_CASE("1 and 4 ranks give the frame of the kernel with compression and occlusion off and on",
          "[mpi]") {
  check_ranks(1);
  check_ranks(4);
}

namespace {

// 3 ranks measured and simulated, composited by `algorithm`: one protocol, so the same bytes.
void check_measured_against_simulated(const std::string& algorithm) {
  const fs::path real = scratch("join-mpi-" + algorithm);
  const fs::path simulated = scratch("join-sim-" + algorithm);
  const std::string set = " --set cluster@nodes=3 --set occlusion@enabled=false"
                          " --set compositing@algorithm=" + algorithm;
  REQUIRE(run(3, "run " + kScene + " --backend mpi --repeats 1 --warmup 0" + set + " --out " +
                     real.string()) == 0);
  REQUIRE(run(0, "run " + kScene + set + " --out " + simulated.string()) == 0);
  const json a = rows_of(real), b = rows_of(simulated);
  REQUIRE(a.size() == 2);
  REQUIRE(b.size() == 2);
  for (size_t i = 0; i < a.size(); ++i) {
    INFO("measured " << a[i].dump() << "\nsimulated " << b[i].dump());
    CHECK(b[i].at("backend") == "simgrid");
    CHECK(a[i].at("compression") == b[i].at("compression"));
    CHECK(a[i].at("algorithm") == b[i].at("algorithm"));
    for (const char* key : {"bytes_sent", "bytes_received", "bricks_rendered", "rays_cast",
                            "segments", "shaded_segments", "visible_segments", "pixels_blended"})
      CHECK(a[i].at(key) == b[i].at(key));
  }
}

}  // namespace

TEST_CASE("measured rows carry the same traffic and work as the simulator for the same "
          "configuration",
          "[mpi]") {
  check_measured_against_simulated("direct-send");
}

TEST_CASE("measured rows of binary swap carry the simulator's traffic and work",
          "[mpi][strategies]") {
  check_measured_against_simulated("binary-swap");
}

// --timeline with --backend mpi: the median repetition's measured intervals, in the simulated
// timeline's CSV, for every rank: its render, its communication thread's waits and the work
// between them, and the master's; renders and the master's waits inside the row's frame.
TEST_CASE("measured timelines hold every rank's render, waits and work on the row's clock",
          "[mpi][timeline]") {
  const fs::path out = scratch("timeline");
  REQUIRE(run(2, "run " + kScene + " --backend mpi --timeline --repeats 3 --warmup 0 --set "
                 "cluster@nodes=2 --set occlusion@enabled=false --out " + out.string()) == 0);
  const json rows = rows_of(out);
  REQUIRE(rows.size() == 2);
  for (size_t c = 0; c < rows.size(); ++c) {
    INFO("configuration " << c);
    std::ifstream in(out / "timelines" / ("config-" + std::to_string(c) + ".csv"));
    REQUIRE(in.good());
    std::string line;
    std::getline(in, line);
    CHECK(line == "config,frame,node,actor,phase,start_s,end_s");
    const double frame = rows[c].at("frame_time_s").get<double>();
    std::set<std::string> render_nodes, phases, actors;
    int lines = 0;
    while (std::getline(in, line)) {
      ++lines;
      std::stringstream fields(line);
      std::vector<std::string> f;
      for (std::string x; std::getline(fields, x, ',');) f.push_back(x);
      REQUIRE(f.size() == 7);
      CHECK(f[0] == std::to_string(c));
      const double start = std::stod(f[5]), end = std::stod(f[6]);
      CHECK(start >= 0);
      CHECK(end >= start);
      // The same clock and origin as the row (the timeline is the median repetition's): every
      // render and every wait for a tile ends by the frame's end. (A rank's own tail, such as
      // its tile's send completing, may end after it.)
      if (f[4] == "render" || f[4] == "wait_tiles") CHECK(end <= frame + 1e-6);
      actors.insert(f[3]);
      phases.insert(f[4]);
      if (f[4] == "render") render_nodes.insert(f[2]);
    }
    CHECK(lines > 4);
    CHECK(render_nodes == std::set<std::string>{"0", "1"});
    CHECK(actors.count("comm") == 1);
    CHECK(actors.count("master") == 1);
    CHECK(phases.count("wait_tiles") + phases.count("assemble") >= 1);
    CHECK(phases.count("encode_fragments") + phases.count("composite") >= 1);
  }
}

TEST_CASE("a rank that fails inside a frame ends every rank with its error", "[mpi]") {
  const fs::path out = scratch("fail");
  std::string output;
  const int status = run(3, "run " + kScene + " --backend mpi --repeats 1 --set cluster@nodes=3 "
                            "--out " + out.string(),
                         &output, "SORTLAST_MPI_FAIL_RANK=1");
  CHECK(status != 0);
  CHECK(output.find("rank 1:") != std::string::npos);
  CHECK(output.find("SORTLAST_MPI_FAIL_RANK") != std::string::npos);
  CHECK_FALSE(fs::exists(out / "results.json"));
}

TEST_CASE("bad input ends every rank with one located message and status 2", "[mpi]") {
  std::string output;
  SECTION("a missing experiment file") {
    const fs::path out = scratch("missing");
    CHECK(run(2, "run /nonexistent/exp.xml --backend mpi --out " + out.string(), &output) == 2);
    CHECK(output.find("/nonexistent/exp.xml") != std::string::npos);
    CHECK_FALSE(fs::exists(out));
  }
  SECTION("a node count other than the number of ranks") {
    const fs::path out = scratch("nodes");
    CHECK(run(2, "run " + kScene + " --backend mpi --set cluster@nodes=3 --out " + out.string(),
              &output) == 2);
    CHECK(output.find("cluster@nodes is 3 but 2 MPI ranks run") != std::string::npos);
    CHECK(output.find("mpi-small.xml") != std::string::npos);
    CHECK_FALSE(fs::exists(out / "results.json"));
  }
  // Printed once, not once per rank.
  const size_t first = output.find("error:");
  REQUIRE(first != std::string::npos);
  CHECK(output.find("error:", first + 1) == std::string::npos);
}

TEST_CASE("calibrate-network writes a platform the simulator loads and runs", "[mpi]") {
  const fs::path dir = scratch("calibrate");
  fs::create_directories(dir);
  const fs::path platform = dir / "measured.xml";
  REQUIRE(run(2, "calibrate-network --out " + platform.string() + " --reference-platform " +
                     SORTLAST_SOURCE_DIR + "/platforms/this-machine.xml --max-bytes 65536 "
                     "--repetitions 5") == 0);
  REQUIRE(fs::exists(platform));
  // Refuses to overwrite it.
  CHECK(run(2, "calibrate-network --out " + platform.string() + " --max-bytes 65536") == 2);
  const fs::path out = dir / "sim";
  REQUIRE(run(0, "run " + kScene + " --set cluster@nodes=2 --set cluster@platform=" +
                     platform.string() + " --out " + out.string()) == 0);
  const json rows = rows_of(out);
  REQUIRE(rows.size() == 4);
  for (const json& r : rows) CHECK(r.at("frame_time_s").get<double>() > 0);
}

// Not the MPI backend: every rank simulates its own slice of the sweep (sim/shard.h), each into
// the directory {shard} names, and `sortlast merge` joins them into the rows of a whole run.
TEST_CASE("mpirun -np 2 run --shard auto gives each rank its slice, merged into a whole run's "
          "rows",
          "[mpi][shard]") {
  const fs::path dir = scratch("shard-auto");
  const std::string smoke = std::string(SORTLAST_SOURCE_DIR) + "/experiments/smoke.xml " +
                            "--set compositing@compression=none";
  REQUIRE(run(2, "run " + smoke + " --shard auto --out " + (dir / "rank-{shard}").string()) == 0);
  for (int rank = 0; rank < 2; ++rank) {
    std::ifstream in(dir / ("rank-" + std::to_string(rank)) / "shard.json");
    const json shard = json::parse(in);
    CHECK(shard.at("shard") == rank);
    CHECK(shard.at("shards") == 2);
  }
  REQUIRE(run(0, "merge " + (dir / "rank-0").string() + " " + (dir / "rank-1").string() +
                     " --out " + (dir / "merged").string()) == 0);
  REQUIRE(run(0, "run " + smoke + " --out " + (dir / "whole").string()) == 0);
  json merged = rows_of(dir / "merged"), whole = rows_of(dir / "whole");
  REQUIRE(merged.size() == 3);
  for (json* rows : {&merged, &whole})
    for (json& r : *rows) {
      r.erase("host_wall_s");
      r.erase("host_peak_mib");
    }
  CHECK(merged == whole);
}
