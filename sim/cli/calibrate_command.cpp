// `sortlast calibrate [SCENE.xml ...] --out FILE.xml [--repeats N] [--threads 1] [--size WxH]`:
// measures what the kernel's counted work costs on this host (single-threaded), fits the render
// coefficients, runs the communication micro-benchmarks, writes the cost model XML and prints
// the coefficients and the fit's residuals (see sim/cost_model.cpp for the method).
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "kernel/cli/commands.h"
#include "kernel/error.h"
#include "kernel/scene.h"

#define SORTLAST_COST_MODEL_DECLARATIONS_ONLY
#include "sim/cost_model.cpp"
#undef SORTLAST_COST_MODEL_DECLARATIONS_ONLY

namespace sortlast::cli {

namespace {

struct CalibrateOptions {
  std::vector<std::string> scenes;
  std::string out;
  int repeats = 5;
  int threads = 1;
  std::string size = "512x384";
  std::string rows_csv;
};

SourceLocation option(const std::string& name) { return SourceLocation{"<command line>", 0, name}; }

// The scenes used when none are named: the project's two reference scenes, found from the
// current directory (the repository root) since the executable may live in any build folder.
const std::vector<std::string> kDefaultScenes = {"experiments/scenes/default.xml",
                                                 "experiments/scenes/supernova.xml"};

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%d %H:%M UTC", &tm);
  return buf;
}

// The 1-minute load average: other processes on the cores make every timing pessimistic, so the
// output says how busy the machine was.
double load_average() {
  std::ifstream in("/proc/loadavg");
  double v = -1;
  in >> v;
  return v;
}

std::string percent(double fraction) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%+.1f %%", fraction * 100);
  return buf;
}

std::string command_line(const CalibrateOptions& o) {
  std::string cmd = "sortlast calibrate";
  for (const std::string& s : o.scenes) cmd += " " + s;
  cmd += " --out " + o.out + " --repeats " + std::to_string(o.repeats) + " --threads " +
         std::to_string(o.threads) + " --size " + o.size;
  return cmd;
}

void print_result(const sim::CalibrationResult& r) {
  size_t brick_rows = 0;
  for (const sim::CalibrationRow& row : r.rows) brick_rows += row.counters.bricks_rendered > 0;
  std::printf("\nrender coefficients: NNLS over %zu brick rows and %zu blend rows "
              "(unconstrained least squares alongside)\n",
              brick_rows, r.rows.size() - brick_rows);
  const auto names = sim::render_coefficient_names();
  const auto values = sim::render_coefficients(r.model);
  for (size_t j = 0; j < names.size(); ++j)
    std::printf("  %-22s %12.4f ns%s   (unconstrained %.4f)\n", names[j], values[j],
                r.at_bound[j] ? " at bound 0" : "", r.unconstrained[j]);

  std::printf("\ncommunication micro-benchmarks (sum over fragments of the minimum time)\n");
  for (const sim::MicroBenchmark& m : r.micro)
    std::printf("  %-28s %10.4f ns per %-12s %-26s (%.3g units)\n", m.name.c_str(),
                m.ns_per_unit(), m.unit.c_str(),
                m.coefficient.empty() ? "(reference only)" : ("-> " + m.coefficient).c_str(),
                m.units);
  std::printf("  LZO: fragments sent at %.1f %% of their raw size\n", r.lzo_size_ratio * 100);

  std::printf("\nfit residuals: predicted vs measured total time\n");
  std::printf("  %-78s %6s %11s %11s %8s\n", "variant", "rows", "meas. ms", "pred. ms", "error");
  for (const sim::FitSummary& s : r.variants)
    std::printf("  %-78s %6zu %11.2f %11.2f %8s\n", s.label.c_str(), s.rows, s.measured_ns * 1e-6,
                s.predicted_ns * 1e-6, percent(s.relative_error()).c_str());
  for (const sim::FitSummary& s : r.scenes)
    std::printf("  %-78s %6zu %11.2f %11.2f %8s\n", ("scene " + s.label).c_str(), s.rows,
                s.measured_ns * 1e-6, s.predicted_ns * 1e-6, percent(s.relative_error()).c_str());
  std::printf("  %-78s %6zu %11.2f %11.2f %8s\n", "total", r.total.rows, r.total.measured_ns * 1e-6,
              r.total.predicted_ns * 1e-6, percent(r.total.relative_error()).c_str());
  std::printf("  per-brick RMS %.2f us (mean brick %.2f us, %.1f %%); per-blend RMS %.3f us\n",
              r.brick_rms_ns * 1e-3, r.brick_mean_ns * 1e-3,
              r.brick_mean_ns > 0 ? 100 * r.brick_rms_ns / r.brick_mean_ns : 0.0,
              r.blend_rms_ns * 1e-3);

  std::printf("\nwhole frames, one thread (median of the repeats): the fit is over bricks rendered "
              "one by one; a frame's further cost is not in the model\n");
  std::printf("  %-40s %11s %11s %8s\n", "scene", "meas. ms", "pred. ms", "error");
  for (const sim::FrameCheck& f : r.frames)
    std::printf("  %-40s %11.2f %11.2f %8s\n", f.fit.label.c_str(), f.fit.measured_ns * 1e-6,
                f.fit.predicted_ns * 1e-6, percent(f.fit.relative_error()).c_str());
}

// One line per measured row, for a look at the fit beyond its summary.
void write_rows_csv(const sim::CalibrationResult& r, const std::string& path) {
  std::ofstream out(path);
  out << "variant,bricks_rendered,footprint_pixels,rays_cast,rays_skipped_occluded,segments,"
         "empty_segments,shaded_segments,early_terminations,pixels_blended,measured_ns,"
         "predicted_ns\n";
  for (const sim::CalibrationRow& row : r.rows) {
    const WorkCounters& c = row.counters;
    out << '"' << r.variants[row.variant].label << "\"," << c.bricks_rendered << ','
        << c.footprint_pixels << ',' << c.rays_cast << ',' << c.rays_skipped_occluded << ','
        << c.segments << ',' << c.empty_segments << ',' << c.shaded_segments << ','
        << c.early_terminations << ',' << c.pixels_blended << ',' << row.ns << ','
        << row.predicted_ns << '\n';
  }
  out.close();
  if (!out) throw UserError(option("--rows"), "cannot write " + path);
}

void run(const CalibrateOptions& o) {
  if (o.threads != 1)
    throw UserError(option("--threads"),
                    "calibration measures one core (the simulator models the cores); only 1 is "
                    "supported, got " + std::to_string(o.threads));
  sim::CalibrationOptions options;
  options.repeats = o.repeats;
  {
    const size_t x = o.size.find('x');
    if (x == std::string::npos)
      throw UserError(option("--size"), "expected WIDTHxHEIGHT, got '" + o.size + "'");
    const int64_t w = parse_integer(o.size.substr(0, x), option("--size"));
    const int64_t h = parse_integer(o.size.substr(x + 1), option("--size"));
    if (w < 1 || h < 1 || w > 32768 || h > 32768)
      throw UserError(option("--size"),
                      "image size must lie in [1, 32768] per side, got " + o.size);
    options.width = int(w);
    options.height = int(h);
  }
  std::vector<std::string> paths = o.scenes;
  if (paths.empty()) {
    for (const std::string& p : kDefaultScenes)
      if (!std::filesystem::exists(p))
        throw UserError(SourceLocation{p, 0, ""},
                        "default calibration scene not found: run from the repository root, or "
                        "name the scenes");
    paths = kDefaultScenes;
  }
  for (const std::string& p : paths) options.scenes.push_back(load_scene(p));
  options.progress = [](const std::string& line) {
    std::printf("  %s\n", line.c_str());
    std::fflush(stdout);
  };
  const std::string cpu = sim::host_cpu_model();
  const double load_before = load_average();
  std::printf("calibrating on %s, one thread, %dx%d, %d repeat(s), %zu scene(s), load average "
              "%.2f\n",
              cpu.c_str(), options.width, options.height, options.repeats, options.scenes.size(),
              load_before);
  std::fflush(stdout);

  sim::CalibrationResult result = sim::calibrate(options);
  print_result(result);

  std::ostringstream source;
  source << "sortlast calibrate, " << utc_now() << ", " << cpu << ": " << command_line(o)
         << "; render fit over " << result.rows.size() << " rows: total "
         << percent(result.total.relative_error());
  for (const sim::FitSummary& s : result.scenes)
    source << ", " << s.label << " " << percent(s.relative_error());
  source << "; whole frames";
  for (const sim::FrameCheck& f : result.frames)
    source << (&f == &result.frames.front() ? " " : ", ") << f.fit.label << " "
           << percent(f.fit.relative_error());
  const double load_after = load_average();
  char rms[160];
  std::snprintf(rms, sizeof rms, "; per-brick RMS %.2f us of a mean %.2f us; load average %.2f "
                "before, %.2f after",
                result.brick_rms_ns * 1e-3, result.brick_mean_ns * 1e-3, load_before, load_after);
  source << rms;
  result.model.source = source.str();
  result.model.save(o.out);
  std::printf("\nwrote        %s\n", o.out.c_str());
  if (!o.rows_csv.empty()) {
    write_rows_csv(result, o.rows_csv);
    std::printf("wrote        %s\n", o.rows_csv.c_str());
  }
}

}  // namespace

void add_calibrate_command(CLI::App& app) {
  auto opts = std::make_shared<CalibrateOptions>();
  CLI::App* cmd = app.add_subcommand(
      "calibrate",
      "Measure the cost model on this host (single-threaded): fit per-brick render costs, time "
      "the compositing/LZO/span kernels, write the cost model XML");
  cmd->add_option("scenes", opts->scenes,
                  "Scene XML files (default: experiments/scenes/default.xml and supernova.xml)");
  cmd->add_option("--out", opts->out, "Cost model file to write (XML)")->required();
  cmd->add_option("--repeats", opts->repeats,
                  "Passes over every variant's bricks; the minimum time per brick is kept")
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--threads", opts->threads, "Measurement threads (only 1: per-core costs)");
  cmd->add_option("--size", opts->size, "Image size of the calibration frames, WIDTHxHEIGHT");
  cmd->add_option("--rows", opts->rows_csv,
                  "Also write every measured row (counters, measured and predicted ns) as CSV");
  cmd->callback([opts] { run(*opts); });
}

}  // namespace sortlast::cli
