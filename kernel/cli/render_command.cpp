// `sortlast render SCENE.xml [overrides]`: renders a scene with the threaded node renderer,
// writes the float image (EXR) and the single 8-bit quantization (PNG), prints work counters and
// wall times.
#include <chrono>
#include <cstdio>
#include <memory>
#include <string>

#include "kernel/cli/commands.h"
#include "kernel/error.h"
#include "kernel/host.h"
#include "kernel/image.h"
#include "kernel/renderer.h"
#include "kernel/scene.h"

namespace sortlast::cli {

namespace {

struct RenderOptions {
  std::string scene_path;
  std::string dataset;
  std::vector<std::string> dataset_options;
  std::string transfer_function;
  std::string projection;
  std::optional<double> azimuth, elevation, distance, fov;
  std::string size;
  std::optional<double> step;
  std::string step_unit;
  std::optional<int> brick_size, threads, table_size, frames;
  std::optional<double> azimuth_increment;
  std::string interpolation, classification, termination;
  std::string shading_skip, skip_opaque, shading, empty_skip;
  std::string out_exr, out_png;
};

SourceLocation option(const std::string& name) { return SourceLocation{"<command line>", 0, name}; }

void parse_size(const std::string& text, SceneSpec& scene) {
  const size_t x = text.find('x');
  if (x == std::string::npos) throw UserError(option("--size"), "expected WIDTHxHEIGHT, got '" + text + "'");
  const int64_t w = parse_integer(text.substr(0, x), option("--size"));
  const int64_t h = parse_integer(text.substr(x + 1), option("--size"));
  if (w < 1 || h < 1 || w > 32768 || h > 32768)
    throw UserError(option("--size"), "image size must lie in [1, 32768] per side, got " + text);
  scene.width = int(w);
  scene.height = int(h);
}

bool on_off(const std::string& v, const std::string& name) {
  if (v == "on") return true;
  if (v == "off") return false;
  throw UserError(option(name), "expected on or off, got '" + v + "'");
}

void apply_overrides(const RenderOptions& o, SceneSpec& s) {
  if (!o.dataset.empty() || !o.dataset_options.empty()) {
    if (o.dataset.empty())
      throw UserError(option("--dataset-option"), "needs --dataset");
    s.dataset = dataset_from_options(o.dataset, o.dataset_options);
  }
  if (!o.transfer_function.empty()) {
    if (auto preset = transfer_function_preset(o.transfer_function))
      s.transfer_function = *preset;
    else
      s.transfer_function = load_transfer_function(o.transfer_function);
  }
  if (!o.projection.empty())
    s.camera.projection = o.projection == "orthographic" ? Projection::Orthographic
                                                         : Projection::Perspective;
  if (o.azimuth) s.camera.azimuth_deg = *o.azimuth;
  if (o.elevation) s.camera.elevation_deg = *o.elevation;
  if (o.distance) s.camera.distance_mm = *o.distance;
  if (o.fov) s.camera.fov_deg = *o.fov;
  if ((o.azimuth || o.elevation || o.distance) && s.camera.eye) s.camera.eye.reset();
  if (!o.size.empty()) parse_size(o.size, s);
  if (o.step) {
    if (!(*o.step > 0)) throw UserError(option("--step"), "step must be > 0");
    s.step = *o.step;
  }
  if (!o.step_unit.empty()) s.step_unit = o.step_unit == "mm" ? StepUnit::Millimetre : StepUnit::Voxel;
  if (o.brick_size) {
    if (*o.brick_size < 1) throw UserError(option("--brick-size"), "brick size must be >= 1");
    s.renderer.brick_size = *o.brick_size;
  }
  if (o.threads) {
    if (*o.threads < 1) throw UserError(option("--threads"), "thread count must be >= 1");
    s.threads = *o.threads;
  }
  if (o.table_size) s.renderer.params.table_size = *o.table_size;
  RenderParams& p = s.renderer.params;
  if (!o.interpolation.empty())
    p.interpolation = o.interpolation == "nearest" ? Interpolation::Nearest : Interpolation::Trilinear;
  if (!o.classification.empty())
    p.classification = o.classification == "post" ? Classification::PostClassification
                                                  : Classification::Preintegrated;
  if (!o.termination.empty())
    p.termination = o.termination == "off" ? Termination::Off
                    : o.termination == "combined" ? Termination::Combined
                                                  : Termination::Private;
  if (!o.shading_skip.empty()) p.shading_skip = on_off(o.shading_skip, "--shading-skip");
  if (!o.skip_opaque.empty()) p.skip_opaque = on_off(o.skip_opaque, "--skip-opaque");
  if (!o.empty_skip.empty()) p.empty_skip = on_off(o.empty_skip, "--empty-skip");
  if (!o.shading.empty()) p.shading.enabled = on_off(o.shading, "--shading");
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

void run(const RenderOptions& o) {
  SceneSpec scene = load_scene(o.scene_path);
  apply_overrides(o, scene);
  const int frames = o.frames.value_or(1);
  if (frames < 1) throw UserError(option("--frames"), "must be >= 1");

  const auto t_load = std::chrono::steady_clock::now();
  std::unique_ptr<VolumeSource> source = open_dataset(scene.dataset);
  const double load_s = seconds_since(t_load);
  const VolumeInfo& info = source->info();
  scene.renderer.params.step_mm = resolve_step_mm(scene, info);
  scene.renderer.build_threads = scene.threads;
  const Renderer renderer(*source, scene.transfer_function, scene.renderer);
  const BrickStats bs = renderer.volume().stats();

  std::printf("dataset      %s: %lldx%lldx%lld %s, spacing %.4g x %.4g x %.4g mm, load %.3f s\n",
              info.name.c_str(), (long long)info.dims[0], (long long)info.dims[1],
              (long long)info.dims[2], to_string(info.type).c_str(), info.spacing[0],
              info.spacing[1], info.spacing[2], load_s);
  std::printf("bricks       %lld of %lld kept (%lld culled), %.1f MiB, %.2f B per owned voxel, "
              "build %.3f s\n",
              (long long)bs.kept, (long long)bs.bricks, (long long)bs.culled,
              double(bs.bytes) / (1 << 20), bs.bytes_per_voxel(), renderer.brick_build_s());
  const RenderParams& p = scene.renderer.params;
  std::printf("render       step %.4g mm, %s, %s (table %d, %.3f s), shading %s%s, termination %s, "
              "threshold %.6f, %d thread(s), %dx%d\n",
              p.step_mm, to_string(p.interpolation).c_str(), to_string(p.classification).c_str(),
              p.table_size, renderer.table_build_s(), p.shading.enabled ? "on" : "off",
              p.shading_skip ? " (skip transparent)" : "", to_string(p.termination).c_str(),
              p.effective_threshold(), scene.threads, scene.width, scene.height);

  FloatImage image;
  WorkCounters wc;
  for (int f = 0; f < frames; ++f) {
    CameraSpec cam = scene.camera;
    cam.azimuth_deg += f * o.azimuth_increment.value_or(0.0);
    const Camera camera = make_camera(cam, info, scene.width, scene.height);
    FrameTimings timing;
    const double cpu0 = process_cpu_seconds();
    image = renderer.render(camera, scene.threads, &wc, &timing);
    const double cpu_s = process_cpu_seconds() - cpu0;
    std::printf("frame %-6d %.1f ms, %.1f M segments/s, %.1f M shaded segments/s, cpu %.1f ms\n",
                f, timing.render_s * 1e3, double(wc.segments) / timing.render_s * 1e-6,
                double(wc.shaded_segments) / timing.render_s * 1e-6, cpu_s * 1e3);
  }
  std::printf("counters     %s\n", wc.to_string().c_str());
  std::printf("peak memory  %.1f MiB resident\n", double(peak_resident_bytes()) / (1 << 20));
  if (!o.out_exr.empty()) {
    write_exr(image, o.out_exr);
    std::printf("wrote        %s\n", o.out_exr.c_str());
  }
  if (!o.out_png.empty()) {
    write_png(quantize_rgb(image), o.out_png);
    std::printf("wrote        %s\n", o.out_png.c_str());
  }
}

}  // namespace

void add_render_command(CLI::App& app) {
  auto opts = std::make_shared<RenderOptions>();
  CLI::App* cmd = app.add_subcommand(
      "render", "Render a scene (XML) with the threaded node renderer; write EXR and PNG");
  cmd->add_option("scene", opts->scene_path, "Scene XML file (see experiments/README.md)")
      ->required();
  cmd->add_option("--dataset", opts->dataset, "Dataset: a name (head-ct), generator or file");
  cmd->add_option("--dataset-option", opts->dataset_options,
                  "Dataset option key=value (same keys as <dataset>), repeatable");
  cmd->add_option("--tf", opts->transfer_function, "Transfer function: preset name or XML file");
  cmd->add_option("--projection", opts->projection, "perspective or orthographic")
      ->check(CLI::IsMember({"perspective", "orthographic"}));
  cmd->add_option("--azimuth", opts->azimuth, "Orbit azimuth, degrees");
  cmd->add_option("--elevation", opts->elevation, "Orbit elevation, degrees");
  cmd->add_option("--distance", opts->distance, "Orbit distance, mm");
  cmd->add_option("--fov", opts->fov, "Vertical view angle, degrees");
  cmd->add_option("--size", opts->size, "Image size WIDTHxHEIGHT");
  cmd->add_option("--step", opts->step, "Ray step (unit: --step-unit)");
  cmd->add_option("--step-unit", opts->step_unit, "voxel (smallest spacing) or mm")
      ->check(CLI::IsMember({"voxel", "mm"}));
  cmd->add_option("--brick-size", opts->brick_size, "Brick edge in voxels");
  cmd->add_option("--table-size", opts->table_size, "Pre-integration table resolution");
  cmd->add_option("--interpolation", opts->interpolation, "trilinear or nearest")
      ->check(CLI::IsMember({"trilinear", "nearest"}));
  cmd->add_option("--classification", opts->classification, "preintegrated or post")
      ->check(CLI::IsMember({"preintegrated", "post"}));
  cmd->add_option("--termination", opts->termination, "off, private or combined")
      ->check(CLI::IsMember({"off", "private", "combined"}));
  cmd->add_option("--shading", opts->shading, "on or off");
  cmd->add_option("--shading-skip", opts->shading_skip, "Skip shading of transparent segments: on/off");
  cmd->add_option("--skip-opaque", opts->skip_opaque, "Skip rays of opaque pixels: on/off");
  cmd->add_option("--empty-skip", opts->empty_skip,
                  "Skip exactly transparent space inside bricks: on/off");
  cmd->add_option("--threads", opts->threads, "Render threads");
  cmd->add_option("--frames", opts->frames, "Frames to render (timed one by one)");
  cmd->add_option("--azimuth-increment", opts->azimuth_increment,
                  "Azimuth change between frames, degrees");
  cmd->add_option("--out-exr", opts->out_exr, "Write the float image (EXR, 32-bit RGBA)");
  cmd->add_option("--out-png", opts->out_png, "Write the 8-bit image (PNG, RGB)");
  cmd->callback([opts] { run(*opts); });
}

}  // namespace sortlast::cli
