// The `sortlast` executable on bad input: a clear message naming the file/line/field, a non-zero
// exit, and no output file. Runs the real binary.
#include <catch2/catch.hpp>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <unistd.h>

namespace fs = std::filesystem;

namespace {

struct CliResult {
  int status;
  std::string output;
};

fs::path scratch_dir() {
  const fs::path d = fs::temp_directory_path() / ("sortlast-cli-" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}

CliResult run_cli(const std::string& args) {
  const fs::path log = scratch_dir() / "log.txt";
  const std::string cmd =
      std::string(SORTLAST_BINARY_DIR) + "/sortlast " + args + " >" + log.string() + " 2>&1";
  const int raw = std::system(cmd.c_str());
  std::ifstream in(log);
  std::stringstream text;
  text << in.rdbuf();
  return {WIFEXITED(raw) ? WEXITSTATUS(raw) : 128, text.str()};
}

std::string write_scene(const std::string& name, const std::string& render_and_image) {
  const fs::path p = scratch_dir() / name;
  std::ofstream out(p);
  out << "<?xml version=\"1.0\"?>\n"
         "<scene>\n"
         "  <dataset generator=\"supernova\" size=\"24\" seed=\"3\"/>\n"
         "  <transfer_function>\n"
         "    <point value=\"0.2\" color=\"1 0.5 0.2\" opacity=\"0\"/>\n"
         "    <point value=\"0.9\" color=\"1 0.9 0.8\" opacity=\"0.5\"/>\n"
         "  </transfer_function>\n"
      << render_and_image << "</scene>\n";
  return p.string();
}

void expect_refused(const std::string& args, const std::string& must_mention,
                    const fs::path& output) {
  const CliResult r = run_cli(args + " --out-png " + output.string());
  INFO("sortlast " << args << "\n" << r.output);
  CHECK(r.status == 2);
  CHECK(r.output.find(must_mention) != std::string::npos);
  CHECK_FALSE(fs::exists(output));
}

}  // namespace

TEST_CASE("render writes EXR and PNG for a valid scene", "[cli]") {
  const std::string scene = write_scene("ok.xml", "  <image width=\"40\" height=\"30\"/>\n");
  const fs::path exr = scratch_dir() / "ok.exr", png = scratch_dir() / "ok.png";
  fs::remove(exr);
  fs::remove(png);
  const CliResult r =
      run_cli("render " + scene + " --out-exr " + exr.string() + " --out-png " + png.string());
  INFO(r.output);
  REQUIRE(r.status == 0);
  CHECK(fs::file_size(exr) > 0);
  CHECK(fs::file_size(png) > 0);
  CHECK(r.output.find("segments") != std::string::npos);
}

TEST_CASE("render refuses bad input with a located message and no output", "[cli][errors]") {
  const fs::path out = scratch_dir() / "never.png";
  fs::remove(out);
  SECTION("a bad line in the scene") {
    // The scene file, its one bad line (line 8), and what the message must name.
    const struct {
      const char* file;
      const char* line;
      const char* mention;
    } bad[] = {
        {"typo.xml", "  <render stepp=\"0.5\"/>\n", "typo.xml:8: render@stepp"},
        {"elem.xml", "  <lighting/>\n", "elem.xml:8: lighting"},
        {"step.xml", "  <render step=\"-0.5\"/>\n", "render@step"},
        {"image.xml", "  <image width=\"0\" height=\"30\"/>\n", "image@width"},
        {"brick.xml", "  <render brick_size=\"0\"/>\n", "render@brick_size"},
        {"ghost.xml", "  <render step=\"1.5\" ghost=\"1\"/>\n", "ghost"},  // beyond the ghost
    };
    for (const auto& b : bad)
      expect_refused("render " + write_scene(b.file, b.line), b.mention, out);
  }
  SECTION("malformed XML") {
    const fs::path p = scratch_dir() / "broken.xml";
    std::ofstream(p) << "<scene>\n  <dataset name=\"head-ct\">\n</scene>\n";
    expect_refused("render " + p.string(), "broken.xml:", out);
  }
  SECTION("missing scene file") {
    expect_refused("render /nonexistent/scene.xml", "/nonexistent/scene.xml", out);
  }
  SECTION("missing dataset file") {
    const fs::path p = scratch_dir() / "nodata.xml";
    std::ofstream(p) << "<scene>\n  <dataset file=\"/nonexistent/volume.raw\" format=\"raw\" "
                        "dims=\"4 4 4\" type=\"uint8\"/>\n"
                        "  <transfer_function preset=\"head-tents\"/>\n</scene>\n";
    expect_refused("render " + p.string(), "/nonexistent/volume.raw", out);
  }
  SECTION("bad command-line override") {
    const std::string s = write_scene("cli.xml", "");
    expect_refused("render " + s + " --size 0x10", "--size", out);
    expect_refused("render " + s + " --step -1", "--step", out);
  }
}

TEST_CASE("render --help describes the overrides", "[cli]") {
  const CliResult r = run_cli("render --help");
  CHECK(r.status == 0);
  for (const char* flag : {"--dataset", "--tf", "--size", "--step", "--brick-size",
                           "--interpolation", "--threads", "--out-exr", "--out-png"})
    CHECK(r.output.find(flag) != std::string::npos);
}

TEST_CASE("runs that cannot fit in memory are refused before allocating, with the numbers",
          "[cli][errors][memory]") {
  const fs::path out = scratch_dir() / "never-memory.png";
  fs::remove(out);
  // Cap the machine at 2 MiB (the limit a user can set on a shared machine).
  ::setenv("SORTLAST_MEMORY_LIMIT_MIB", "2", 1);
  SECTION("bricks") {
    // 24^3 voxels of bricks need about 0.3 MiB; at 64^3 they need several.
    const std::string s = write_scene("bricks.xml", "  <image width=\"16\" height=\"12\"/>\n");
    expect_refused("render " + s + " --dataset supernova --dataset-option size=64",
                   "more than this machine's 2.0 MiB", out);
    const CliResult r = run_cli("render " + s + " --dataset supernova --dataset-option size=64");
    CHECK(r.output.find("bricks") != std::string::npos);
  }
  SECTION("images, in the scene file and on the command line") {
    const std::string s = write_scene("big.xml", "  <image width=\"1024\" height=\"768\"/>\n");
    expect_refused("render " + s, "big.xml:8: image@width", out);
    const std::string small = write_scene("small.xml", "  <image width=\"16\" height=\"12\"/>\n");
    expect_refused("render " + small + " --size 1024x768", "--size", out);
    const CliResult r = run_cli("render " + small + " --size 1024x768");
    CHECK(r.output.find("float frame") != std::string::npos);
  }
  SECTION("a bad limit is itself an error") {
    ::setenv("SORTLAST_MEMORY_LIMIT_MIB", "lots", 1);
    const std::string s = write_scene("limit.xml", "  <image width=\"16\" height=\"12\"/>\n");
    expect_refused("render " + s, "SORTLAST_MEMORY_LIMIT_MIB", out);
  }
  ::unsetenv("SORTLAST_MEMORY_LIMIT_MIB");
  // Without the cap the same small scene renders.
  const std::string s = write_scene("fits.xml", "  <image width=\"16\" height=\"12\"/>\n");
  CHECK(run_cli("render " + s).status == 0);
}
