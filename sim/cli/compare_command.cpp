// `sortlast compare MEASURED.csv RESULTS_DIR --on KEYS [--quantity Q] [--out DIR] [--force]`:
// a user's measurements against the simulated results.csv, as compare.csv, .md and .png. The
// join, the tables and the plot (matplotlib) are the Python package's (sortlast._compare,
// also sortlast.compare() from Python); this command checks its arguments and replaces itself
// with that Python, so both entry points are one implementation.
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "kernel/util/error.h"
#include "sim/cli/commands.h"

namespace sortlast::cli {

namespace {

namespace fs = std::filesystem;

struct CompareOptions {
  std::string measured, results, on, quantity = "frame_time_s", out;
  bool force = false;
};

fs::path executable_dir() {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  return ec ? fs::path() : self.parent_path();
}

// The interpreter that has this executable's package: SORTLAST_PYTHON if set; the python3
// beside the executable (a venv's bin/, where `pip install .` puts both); the one the build
// was configured with (the build tree's venv); else python3 on PATH.
std::string python_interpreter(const fs::path& exe_dir) {
  if (const char* env = std::getenv("SORTLAST_PYTHON"); env && *env) return env;
  std::error_code ec;
  if (!exe_dir.empty() && fs::exists(exe_dir / "python3", ec)) return (exe_dir / "python3");
#ifdef SORTLAST_CONFIGURED_PYTHON
  if (fs::exists(SORTLAST_CONFIGURED_PYTHON, ec)) return SORTLAST_CONFIGURED_PYTHON;
#endif
  return "python3";
}

// In the build tree the package sits in build/python beside build/sortlast: put it first on
// the interpreter's path so that this tree's package, not another installed one, answers.
void prefer_build_tree_package(const fs::path& exe_dir) {
  std::error_code ec;
  const fs::path package = exe_dir / "python";
  if (exe_dir.empty() || !fs::exists(package / "sortlast" / "__init__.py", ec)) return;
  const char* old = std::getenv("PYTHONPATH");
  const std::string value = package.string() + (old && *old ? ":" + std::string(old) : "");
  ::setenv("PYTHONPATH", value.c_str(), 1);
}

// Run by the interpreter: an interpreter without the package says so in one line.
constexpr const char* kLauncher =
    "import sys\n"
    "try:\n"
    "    from sortlast._compare import main\n"
    "except ImportError as e:\n"
    "    sys.exit(f'sortlast: error: {sys.executable} cannot import the sortlast package ({e}); '\n"
    "             'set SORTLAST_PYTHON to an interpreter that can')\n"
    "sys.exit(main(sys.argv[1:]))\n";

[[noreturn]] void run_compare(const CompareOptions& o) {
  const fs::path exe_dir = executable_dir();
  const std::string python = python_interpreter(exe_dir);
  prefer_build_tree_package(exe_dir);
  std::vector<std::string> args = {python, "-c", kLauncher,    o.measured, o.results,
                                   "--on", o.on, "--quantity", o.quantity};
  if (!o.out.empty()) args.insert(args.end(), {"--out", o.out});
  if (o.force) args.push_back("--force");
  std::vector<char*> argv;
  for (std::string& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  ::execvp(python.c_str(), argv.data());
  throw UserError(SourceLocation{python, 0, ""},
                  std::string("cannot start the Python of the sortlast package (") +
                      std::strerror(errno) +
                      "); set SORTLAST_PYTHON to an interpreter that can "
                      "`import sortlast`");
}

}  // namespace

void add_compare_command(CLI::App& app) {
  auto opts = std::make_shared<CompareOptions>();
  CLI::App* cmd = app.add_subcommand(
      "compare", "Simulated results against your measurements: compare.csv, .md and .png");
  cmd->add_option("measured", opts->measured,
                  "CSV of measurements: the key columns and the quantity (repetitions: "
                  "several rows per key)")
      ->required();
  cmd->add_option("results", opts->results, "Results directory of `sortlast run`")->required();
  cmd->add_option("--on", opts->on,
                  "Key columns, comma-separated (e.g. nodes,compression,occlusion); the first "
                  "is the plot's x axis")
      ->required();
  cmd->add_option("--quantity", opts->quantity, "Column compared (default frame_time_s)");
  cmd->add_option("--out", opts->out, "Output directory (default: the results directory)");
  cmd->add_flag("--force", opts->force, "Overwrite an earlier comparison in --out");
  cmd->callback([opts] { run_compare(*opts); });
}

}  // namespace sortlast::cli
