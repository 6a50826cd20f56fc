// `sortlast calibrate [SCENE.xml ...] --out FILE.xml [--repeats N] [--threads 1] [--size WxH]
// [--held-out SCENE.xml ...]`: measures what the kernel's counted work costs on this host (bricks
// one by one on one thread, whole frames on 1 and 2), fits the render coefficients, runs the
// communication micro-benchmarks, checks whole frames of the calibration scenes and of held-out
// scenes (in no fit), writes the cost model XML and prints the coefficients, the fit's residuals
// and the checks (see sim/calibration.cpp for the method).
#include <algorithm>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "sim/cli/commands.h"
#include "kernel/util/error.h"
#include "kernel/util/host.h"
#include "kernel/scene/scene.h"

#include "sim/calibration.h"
#include "sim/cost_model.h"

namespace sortlast::cli {

namespace {

struct CalibrateOptions {
  std::vector<std::string> scenes;
  std::string out;
  int repeats = 5;
  int threads = 1;
  std::string size = "512x384";
  std::string rows_csv;
  std::vector<std::string> held_out;
};

// The scenes used when none are named: the project's two reference scenes, found from the
// current directory (the repository root) since the executable may live in any build folder.
const std::vector<std::string> kDefaultScenes = {"experiments/scenes/default.xml",
                                                 "experiments/scenes/supernova.xml"};
// The held-out scenes, named before any fit was run and in none: another dataset (the
// procedural beetle) and another transfer function and view of the head CT (opaque bone, from
// the side). Their whole frames are timed after the fit and priced by it.
const std::vector<std::string> kDefaultHeldOut = {"experiments/scenes/heldout-beetle.xml",
                                                  "experiments/scenes/heldout-head-bone.xml"};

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

// Above this share of the machine's core time used by other processes, the calibration says its
// coefficients are not to be trusted: two calibrations of one binary minutes apart beside other
// builds (about 60 % of a 2-core machine) gave per_ray 52 and 123 ns and per_marched_brick 78
// and 178 us, and held-out frames swung by 10-20 points (experiments/README.md, "Calibration").
constexpr double kBusyShare = 0.10;

// What the other processes' share of the machine did to the calibration, for the output.
std::string busy_text(double share) {
  if (share < 0) return "other processes' share of the machine unknown (no /proc/stat)";
  char buf[64];
  std::snprintf(buf, sizeof buf, "other processes used %.0f %% of the machine's core time",
                share * 100);
  return buf;
}

// The memory latency probe (kernel/util/host.h) before and after, for the output: it shows the
// contention for the shared caches by other tenants of a virtual machine, which the share above
// cannot see. Above this ratio of one reading to the other the calibration says so.
constexpr double kLatencyChange = 1.5;

std::string latency_text(double before_ns, double after_ns) {
  char buf[128];
  std::snprintf(buf, sizeof buf, "memory latency %.1f ns before, %.1f ns after (dependent loads "
                "over 8 MiB)", before_ns, after_ns);
  return buf;
}

std::string percent(double fraction) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%+.1f %%", fraction * 100);
  return buf;
}

std::string command_line(const CalibrateOptions& o) {
  std::string cmd = "sortlast calibrate";
  for (const std::string& s : o.scenes) cmd += " " + s;
  for (const std::string& s : o.held_out) cmd += " --held-out " + s;
  cmd += " --out " + o.out + " --repeats " + std::to_string(o.repeats) + " --threads " +
         std::to_string(o.threads) + " --size " + o.size;
  return cmd;
}

// Core time: the render threads' CPU time (least of the repeats), against the model's price;
// the error of the price without the segment kinds' own terms (CostModel::as_base_kinds: a
// nearest or post-classified frame priced as an older file prices it; the same for the others);
// the same bricks timed alone and the model's price of them alone (isolated_ops), and the
// frame's wall time, for reference.
void print_frames(const char* title, const std::vector<sim::FrameCheck>& frames,
                  const sim::CostModel& model) {
  std::printf("\n%s: core time (CPU time of the render threads, least of the repeats) against "
              "the model's price\n",
              title);
  std::printf("  %-24s %5s %7s %6s %10s %10s %8s %9s %10s %10s %10s\n", "scene", "step",
              "threads", "bricks", "core ms", "pred. ms", "error", "base err", "alone ms",
              "isol. ms", "wall ms");
  const sim::CostModel base = model.as_base_kinds();
  for (const sim::FrameCheck& f : frames) {
    char alone[32] = "-";
    if (f.bricks_alone_ns >= 0)
      std::snprintf(alone, sizeof alone, "%.2f", f.bricks_alone_ns * 1e-6);
    const double base_error =
        f.fit.measured_ns > 0 ? base.render_ops(f.counters) / f.fit.measured_ns - 1 : 0.0;
    std::printf("  %-24s %5g %7d %6llu %10.2f %10.2f %8s %9s %10s %10.2f %10.2f\n",
                f.fit.label.c_str(), f.step, f.threads,
                static_cast<unsigned long long>(f.counters.bricks_rendered),
                f.fit.measured_ns * 1e-6, f.fit.predicted_ns * 1e-6,
                percent(f.fit.relative_error()).c_str(), percent(base_error).c_str(), alone,
                sim::isolated_ops(model, f.counters) * 1e-6, f.wall_ns * 1e-6);
  }
}

// "1 thread a +1.0 %, b -2.0 %, 2 threads a ..., b ...", for the cost model's source.
std::string frame_errors(const std::vector<sim::FrameCheck>& frames) {
  std::string out;
  for (int threads : {1, 2}) {
    std::string part;
    for (const sim::FrameCheck& f : frames)
      if (f.threads == threads)
        part += (part.empty() ? "" : ", ") + f.fit.label + " " + percent(f.fit.relative_error());
    if (part.empty()) continue;
    out += (out.empty() ? "" : ", ") + std::to_string(threads) +
           (threads == 1 ? " thread " : " threads ") + part;
  }
  return out.empty() ? "none" : out;
}

void print_result(const sim::CalibrationResult& r) {
  size_t brick_rows = 0;
  for (const sim::CalibrationRow& row : r.rows) brick_rows += row.counters.bricks_rendered > 0;
  std::printf("\nrender coefficients: per_pixel_blended over %zu blend rows, the others NNLS "
              "over %zu brick rows and %zu frame rows (unconstrained least squares alongside)\n",
              r.rows.size() - brick_rows, brick_rows, r.frame_term.rows);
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

  std::printf("\nframe rows: %zu whole frames of the calibration scenes at the other steps, "
              "weight %.3g each (the bricks' minus per_brick_in_frame)\n",
              r.frame_term.rows, r.frame_term.weight);
  std::printf("  per_brick_in_frame %.1f ns: %zu of them cost %.2f ms beyond their bricks and "
              "blends timed one by one\n",
              r.model.per_brick_in_frame, r.frame_term.measured_rows,
              r.frame_term.excess_ns * 1e-6);
  print_frames("frame rows of the fit", r.frame_rows, r.model);
  print_frames("whole-frame check, calibration scenes at the step nearest their own (in no fit)",
               r.frames, r.model);
  print_frames("whole-frame check, held-out scenes at their own step (in no fit)",
               r.held_out_frames, r.model);
  if (!r.oversubscribed.empty())
    print_frames("more render threads than cores (in no fit)", r.oversubscribed, r.model);
}

// One line per measured row, for a look at the fit beyond its summary.
void write_rows_csv(const sim::CalibrationResult& r, const std::string& path) {
  std::ofstream out(path);
  out << "variant";
  for (const WorkCounterField& f : work_counter_fields()) out << ',' << f.name;
  out << ",measured_ns,predicted_ns\n";
  for (const sim::CalibrationRow& row : r.rows) {
    out << '"' << r.variants[row.variant].label << '"';
    for (const WorkCounterField& f : work_counter_fields()) out << ',' << row.counters.*f.member;
    out << ',' << row.ns << ',' << row.predicted_ns << '\n';
  }
  out.close();
  if (!out) throw UserError(option_location("--rows"), "cannot write " + path);
}

void run(const CalibrateOptions& o) {
  if (o.threads != 1)
    throw UserError(option_location("--threads"),
                    "calibration measures one core (the simulator models the cores); only 1 is "
                    "supported, got " + std::to_string(o.threads));
  sim::CalibrationOptions options;
  options.repeats = o.repeats;
  // Twice as many render threads as cores: does a core's work cost more when its threads
  // share it?
  options.oversubscribed_threads = 2 * int(std::max(1u, std::thread::hardware_concurrency()));
  {
    const size_t x = o.size.find('x');
    if (x == std::string::npos)
      throw UserError(option_location("--size"), "expected WIDTHxHEIGHT, got '" + o.size + "'");
    const int64_t w = parse_integer(o.size.substr(0, x), option_location("--size"));
    const int64_t h = parse_integer(o.size.substr(x + 1), option_location("--size"));
    if (w < 1 || h < 1 || w > 32768 || h > 32768)
      throw UserError(option_location("--size"),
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
  if (o.held_out.empty() && o.scenes.empty())
    for (const std::string& p : kDefaultHeldOut)
      if (!std::filesystem::exists(p))
        throw UserError(SourceLocation{p, 0, ""},
                        "default held-out scene not found: run from the repository root, or "
                        "name the scenes");
  const std::vector<std::string> held_out =
      o.held_out.empty() && o.scenes.empty() ? kDefaultHeldOut : o.held_out;
  for (const std::string& p : held_out)
    if (p != "none") options.held_out.push_back(load_scene(p));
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

  const MachineCpu machine_before = machine_cpu();
  const double own_before = process_cpu_seconds();
  const double latency_before = memory_latency_ns();
  sim::CalibrationResult result = sim::calibrate(options);
  const double latency_after = memory_latency_ns();
  const double busy = others_cpu_share(machine_before, machine_cpu(),
                                       process_cpu_seconds() - own_before);
  print_result(result);
  std::printf("\n%s during the calibration\n", busy_text(busy).c_str());
  std::printf("%s\n", latency_text(latency_before, latency_after).c_str());
  if (std::max(latency_before, latency_after) > kLatencyChange *
                                                    std::min(latency_before, latency_after))
    std::printf("warning: the memory's latency changed by more than half during the "
                "calibration: the host's shared caches were used differently by other tenants "
                "at its start and end, so its bricks and frames were timed in different "
                "spells; calibrate again\n");
  if (busy > kBusyShare)
    std::printf("warning: other work competed for the cores, caches and memory: the timings are "
                "pessimistic and the fit unstable (coefficients that trade off against each "
                "other, such as per_ray and per_marched_brick, can move by 2x between runs); "
                "calibrate again on a quiet machine\n");

  std::ostringstream source;
  source << "sortlast calibrate, " << utc_now() << ", " << cpu << ": " << command_line(o)
         << "; render fit over " << result.rows.size() << " brick and blend rows and "
         << result.frame_term.rows << " frame rows: bricks total "
         << percent(result.total.relative_error());
  for (const sim::FitSummary& s : result.scenes)
    source << ", " << s.label << " " << percent(s.relative_error());
  source << "; whole frames (core time) " << frame_errors(result.frames) << "; held out "
         << frame_errors(result.held_out_frames);
  const double load_after = load_average();
  char rms[160];
  std::snprintf(rms, sizeof rms, "; per-brick RMS %.2f us of a mean %.2f us; load average %.2f "
                "before, %.2f after",
                result.brick_rms_ns * 1e-3, result.brick_mean_ns * 1e-3, load_before, load_after);
  source << rms << "; " << busy_text(busy) << "; " << latency_text(latency_before, latency_after);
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
      "Measure the cost model on this host: fit render costs on bricks timed one by one and on "
      "whole 1- and 2-thread frames, time the compositing/LZO/span kernels and the "
      "communication thread's wake-ups, check whole frames of held-out scenes, write the cost "
      "model XML");
  cmd->add_option("scenes", opts->scenes,
                  "Scene XML files (default: experiments/scenes/default.xml and supernova.xml; "
                  "every scene's bricks are held at once, 1.1 GB for the two defaults)");
  cmd->add_option("--out", opts->out, "Cost model file to write (XML)")->required();
  cmd->add_option("--repeats", opts->repeats,
                  "Passes over every variant's bricks; the minimum time per brick is kept")
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--threads", opts->threads, "Measurement threads (only 1: per-core costs)");
  cmd->add_option("--size", opts->size, "Image size of the calibration frames, WIDTHxHEIGHT");
  cmd->add_option("--held-out", opts->held_out,
                  "Scenes in no fit whose whole frames are checked against the model (default "
                  "with the default scenes: experiments/scenes/heldout-beetle.xml and "
                  "heldout-head-bone.xml; 'none' for none)");
  cmd->add_option("--rows", opts->rows_csv,
                  "Also write every measured row (counters, measured and predicted ns) as CSV");
  cmd->callback([opts] { run(*opts); });
}

}  // namespace sortlast::cli
