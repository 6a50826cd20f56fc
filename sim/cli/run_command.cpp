// `sortlast run EXPERIMENT.xml [--out DIR] [--set key=value ...] [--cfg=simgrid:option ...]`:
// simulates every configuration of an experiment and writes results.csv/json/md.
//
// Bricks are built once per scene in this process; each configuration is simulated in a forked
// child (SimGrid allows one Engine per process), which shares the bricks copy-on-write and sends
// its results row back through a pipe.
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "kernel/cli/commands.h"
#include "kernel/dataset.h"
#include "kernel/error.h"
#include "kernel/host.h"
#include "kernel/image.h"
#include "kernel/renderer.h"
#include "sim/cost_model.h"
#include "sim/experiment.h"
#include "sim/results.h"
#include "sim/simulation.h"

namespace sortlast::cli {

namespace {

using nlohmann::json;
using sim::Configuration;
using sim::ResultRow;

struct RunOptions {
  std::string experiment;
  std::string out = "out/run";
  std::vector<std::string> sets;
  std::vector<std::string> cfgs;
  bool force = false;
  bool images = false;
};

json work_to_json(const WorkCounters& w) {
  return {{"bricks_rendered", w.bricks_rendered}, {"footprint_pixels", w.footprint_pixels},
          {"rays_cast", w.rays_cast}, {"rays_skipped_occluded", w.rays_skipped_occluded},
          {"segments", w.segments}, {"empty_segments", w.empty_segments},
          {"shaded_segments", w.shaded_segments}, {"early_terminations", w.early_terminations},
          {"pixels_blended", w.pixels_blended}};
}

WorkCounters work_from_json(const json& j) {
  WorkCounters w;
  w.bricks_rendered = j.at("bricks_rendered");
  w.footprint_pixels = j.at("footprint_pixels");
  w.rays_cast = j.at("rays_cast");
  w.rays_skipped_occluded = j.at("rays_skipped_occluded");
  w.segments = j.at("segments");
  w.empty_segments = j.at("empty_segments");
  w.shaded_segments = j.at("shaded_segments");
  w.early_terminations = j.at("early_terminations");
  w.pixels_blended = j.at("pixels_blended");
  return w;
}

// The child's row travels to the parent as JSON. simulate() fills every configuration field,
// so the row arrives whole; only the speedup is the parent's.
json row_to_json(const ResultRow& r) {
  return {{"nodes", r.nodes}, {"cores_per_node", r.cores_per_node},
          {"processors", r.processors}, {"compression", r.compression},
          {"occlusion", r.occlusion}, {"transfer_function", r.transfer_function},
          {"step_mm", r.step_mm}, {"width", r.width}, {"height", r.height},
          {"labels", r.labels}, {"frame_time_s", r.frame_time_s}, {"render_s", r.render_s},
          {"occlusion_exchange_s", r.occlusion_exchange_s}, {"compositing_s", r.compositing_s},
          {"gather_s", r.gather_s}, {"latency_s", r.latency_s},
          {"throughput_fps", r.throughput_fps}, {"bytes_sent", r.bytes_sent},
          {"bytes_received", r.bytes_received}, {"occlusion_span_pixels", r.occlusion_span_pixels},
          {"occlusion_span_bytes", r.occlusion_span_bytes}, {"work", work_to_json(r.work)},
          {"host_wall_s", r.host_wall_s}, {"host_peak_mib", r.host_peak_mib}};
}

ResultRow row_from_json(const json& j) {
  ResultRow r;
  r.nodes = j.at("nodes");
  r.cores_per_node = j.at("cores_per_node");
  r.processors = j.at("processors");
  r.compression = j.at("compression");
  r.occlusion = j.at("occlusion");
  r.transfer_function = j.at("transfer_function");
  r.step_mm = j.at("step_mm");
  r.width = j.at("width");
  r.height = j.at("height");
  r.labels = j.at("labels").get<std::vector<std::pair<std::string, std::string>>>();
  r.frame_time_s = j.at("frame_time_s");
  r.render_s = j.at("render_s");
  r.occlusion_exchange_s = j.at("occlusion_exchange_s");
  r.compositing_s = j.at("compositing_s");
  r.gather_s = j.at("gather_s");
  r.latency_s = j.at("latency_s");
  r.throughput_fps = j.at("throughput_fps");
  r.bytes_sent = j.at("bytes_sent");
  r.bytes_received = j.at("bytes_received");
  r.occlusion_span_pixels = j.at("occlusion_span_pixels");
  r.occlusion_span_bytes = j.at("occlusion_span_bytes");
  r.work = work_from_json(j.at("work"));
  r.host_wall_s = j.at("host_wall_s");
  r.host_peak_mib = j.at("host_peak_mib");
  return r;
}

// What makes two configurations render the same bricks.
std::string scene_key(const Configuration& c) {
  const RenderParams& p = c.scene.renderer.params;
  std::string key = c.scene.dataset.label() + "|" + c.transfer_function_name + "|" +
                    std::to_string(c.scene.step) + "|" + std::to_string(int(c.scene.step_unit)) +
                    "|" + std::to_string(c.scene.renderer.brick_size) + "|" +
                    std::to_string(c.scene.renderer.ghost) + "|" +
                    std::to_string(int(p.classification)) + "|" + std::to_string(p.table_size);
  for (const TfPoint& pt : c.scene.transfer_function.points())
    key += "|" + std::to_string(pt.value) + "," + std::to_string(pt.a);
  return key;
}

struct PreparedScene {
  std::unique_ptr<VolumeSource> source;
  std::unique_ptr<Renderer> renderer;
};

PreparedScene prepare(const Configuration& c) {
  PreparedScene s;
  s.source = open_dataset(c.scene.dataset);
  RendererOptions options = c.scene.renderer;
  options.params.step_mm = resolve_step_mm(c.scene, s.source->info());
  options.build_threads = std::max(1, c.scene.threads);
  s.renderer = std::make_unique<Renderer>(*s.source, c.scene.transfer_function, options);
  return s;
}

// Runs one configuration in a child process; returns its results row.
ResultRow simulate_in_child(const Configuration& config, const Renderer& renderer,
                            const VolumeInfo& info, const sim::CostModel& cost,
                            const RunOptions& o, const std::string& image_stem) {
  int fds[2];
  if (pipe(fds) != 0) throw UserError("cannot create a pipe for the simulation process");
  std::fflush(nullptr);
  const pid_t pid = fork();
  if (pid < 0) throw UserError("cannot fork a simulation process");
  if (pid == 0) {
    close(fds[0]);
    int status = 0;
    std::string text;
    try {
      const auto t0 = std::chrono::steady_clock::now();
      const Camera camera = make_camera(config.scene.camera, info, config.scene.width,
                                        config.scene.height);
      std::vector<std::string> engine_args;
      for (const std::string& cfg : o.cfgs) engine_args.push_back("--cfg=" + cfg);
      sim::SimulationOutput out = sim::simulate(config, renderer, camera, cost, engine_args);
      out.row.host_wall_s =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      out.row.host_peak_mib = double(peak_resident_bytes()) / (1 << 20);
      if (!image_stem.empty()) {
        write_exr(out.composited, image_stem + ".exr");
        write_png(out.frame, image_stem + ".png");
      }
      text = row_to_json(out.row).dump();
    } catch (const std::exception& e) {
      text = json{{"error", e.what()}}.dump();
      status = 2;
    }
    size_t done = 0;
    while (done < text.size()) {
      const ssize_t n = write(fds[1], text.data() + done, text.size() - done);
      if (n <= 0) break;
      done += size_t(n);
    }
    close(fds[1]);
    std::fflush(nullptr);
    _exit(status);
  }
  close(fds[1]);
  std::string text;
  char buf[4096];
  for (ssize_t n; (n = read(fds[0], buf, sizeof buf)) > 0;) text.append(buf, size_t(n));
  close(fds[0]);
  int status = 0;
  waitpid(pid, &status, 0);
  json j = text.empty() ? json{{"error", "the simulation process died (signal " +
                                             std::to_string(WTERMSIG(status)) + ")"}}
                        : json::parse(text);
  if (j.contains("error")) throw UserError(j.at("error").get<std::string>());
  return row_from_json(j);
}

void run(const RunOptions& o) {
  const sim::Experiment experiment = sim::load_experiment(o.experiment, o.sets);
  sim::check_results_dir(o.out, o.force);
  for (const Configuration& c : experiment.configurations)
    if (c.frames.count != 1)
      throw UserError(c.cluster.where,
                      "frames@count > 1 (camera paths, pipelined frames) is not simulated yet");
  const sim::CostModel cost = experiment.cost_model ? sim::CostModel::load(*experiment.cost_model)
                                                    : sim::CostModel::defaults();
  std::vector<ResultRow> rows;
  std::map<std::string, double> one_processor;  // scene key -> frame time on 1 processor
  std::string current_key;
  PreparedScene scene;
  const size_t total = experiment.configurations.size();
  for (size_t i = 0; i < total; ++i) {
    const Configuration& c = experiment.configurations[i];
    const std::string key = scene_key(c);
    if (key != current_key) {
      scene = prepare(c);
      current_key = key;
    }
    const VolumeInfo& info = scene.source->info();
    if (!one_processor.count(key)) {
      // The speedup's reference: the same scene on one processor, no compression or occlusion.
      Configuration base = c;
      base.cluster.nodes = 1;
      base.cluster.cores_per_node = 1;
      base.compositing.lzo = false;
      base.occlusion.enabled = false;
      one_processor[key] =
          simulate_in_child(base, *scene.renderer, info, cost, o, "").frame_time_s;
    }
    const std::string stem = o.images ? o.out + "/images/config-" + std::to_string(i) : "";
    ResultRow row = simulate_in_child(c, *scene.renderer, info, cost, o, stem);
    row.speedup = row.frame_time_s > 0 ? one_processor[key] / row.frame_time_s : 0;
    std::printf("[%zu/%zu] %d x %d processors, compression %s, occlusion %s: %.4f s (speedup %.2f)"
                ", host %.2f s\n",
                i + 1, total, row.nodes, row.cores_per_node, row.compression.c_str(),
                row.occlusion.c_str(), row.frame_time_s, row.speedup, row.host_wall_s);
    std::fflush(stdout);
    rows.push_back(std::move(row));
  }
  sim::write_results(o.out, experiment, rows, o.force);
  std::printf("wrote        %s/results.csv, results.json, results.md\n", o.out.c_str());
}

}  // namespace

void add_run_command(CLI::App& app) {
  auto opts = std::make_shared<RunOptions>();
  CLI::App* cmd = app.add_subcommand(
      "run", "Simulate an experiment (XML) on a modelled cluster; write results.csv/json/md");
  cmd->add_option("experiment", opts->experiment, "Experiment XML file (experiments/README.md)")
      ->required();
  cmd->add_option("--out", opts->out, "Output directory for the results (default out/run)");
  cmd->add_option("--set", opts->sets, "Override element@attribute=value, repeatable");
  cmd->add_option("--cfg", opts->cfgs,
                  "SimGrid option, e.g. --cfg=network/TCP-gamma:4194304, repeatable");
  cmd->add_flag("--force", opts->force, "Overwrite results already in --out");
  cmd->add_flag("--images", opts->images,
                "Write each configuration's final frame (EXR float, PNG 8-bit) to --out/images");
  cmd->callback([opts] { run(*opts); });
}

}  // namespace sortlast::cli
