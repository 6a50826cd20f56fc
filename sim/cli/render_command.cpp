// `sortlast render SCENE.xml [overrides]`: renders a scene with the threaded node renderer,
// writes the float image (EXR) and the single 8-bit quantization (PNG), prints work counters and
// wall times.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "kernel/render/image.h"
#include "kernel/render/renderer.h"
#include "kernel/scene/scene.h"
#include "kernel/scene/scene_overrides.h"
#include "kernel/util/error.h"
#include "kernel/util/host.h"
#include "sim/cli/commands.h"

namespace sortlast::cli {

namespace {

struct RenderOptions {
  std::string scene_path;
  SceneOverrides scene;
  // --threads: render threads, one count or a list (1,2): each frame is then rendered at
  // every count in turn, on the same bricks, so that the counts share the machine's slow spells.
  std::vector<int> threads;
  std::optional<int> frames;
  std::optional<double> azimuth_increment;
  std::string out_exr, out_png;
};

std::string comma_list(const std::vector<int>& values) {
  std::string text;
  for (const int v : values) text += (text.empty() ? "" : ",") + std::to_string(v);
  return text;
}

// The thread counts of the frames: --threads, else the scene's.
std::vector<int> frame_threads(const RenderOptions& o, const SceneSpec& scene) {
  for (const int t : o.threads)
    if (t < 1)
      throw UserError(option_location("--threads"), "must be >= 1, got " + std::to_string(t));
  return o.threads.empty() ? std::vector<int>{scene.threads} : o.threads;
}

void run(const RenderOptions& o) {
  SceneSpec scene = load_scene(o.scene_path);
  SceneOverrides overrides = o.scene;
  if (!o.threads.empty()) overrides.threads = *std::max_element(o.threads.begin(), o.threads.end());
  apply_scene_overrides(overrides, scene);
  const std::vector<int> threads = frame_threads(o, scene);
  const int frames = o.frames.value_or(1);
  if (frames < 1) throw UserError(option_location("--frames"), "must be >= 1");

  const auto t_load = std::chrono::steady_clock::now();
  std::unique_ptr<VolumeSource> source = open_dataset(scene.dataset, scene.renderer.bricks);
  const double load_s = seconds_since(t_load);
  const VolumeInfo& info = source->info();
  scene.renderer = scene_renderer_options(scene, info);
  const Renderer renderer(*source, scene.transfer_function, scene.renderer);
  const BrickStats bs = renderer.volume().stats();

  std::printf("dataset      %s: %lldx%lldx%lld %s, spacing %.4g x %.4g x %.4g mm, load %.3f s\n",
              info.name.c_str(), (long long)info.dims[0], (long long)info.dims[1],
              (long long)info.dims[2], to_string(info.type).c_str(), info.spacing[0],
              info.spacing[1], info.spacing[2], load_s);
  std::printf("bricks       %lld of %lld kept (%lld culled), %.1f MiB, %.2f B per owned voxel, "
              "%s, %s gradients (%d B per stored voxel), build %.3f s\n",
              (long long)bs.kept, (long long)bs.bricks, (long long)bs.culled,
              double(bs.bytes) / (1 << 20), bs.bytes_per_voxel(),
              to_string(scene.renderer.bricks).c_str(),
              to_string(scene.renderer.params.gradient).c_str(),
              brick_bytes_per_voxel(scene.renderer.params.gradient), renderer.brick_build_s());
  const RenderParams& p = scene.renderer.params;
  std::printf("render       step %.4g mm, %s, %s (table %d, %.3f s), shading %s%s%s, "
              "termination %s, threshold %.6f, %s thread(s), %dx%d\n",
              p.step_mm, to_string(p.interpolation).c_str(), to_string(p.classification).c_str(),
              p.table_size, renderer.table_build_s(), p.shading.enabled ? "on" : "off",
              p.shading_skip ? " (skip transparent)" : "",
              p.shading.approximate_cosine() ? " (approximate cosine)" : "",
              to_string(p.termination).c_str(),
              p.effective_threshold(), comma_list(threads).c_str(), scene.width, scene.height);
  if (p.lod != LevelOfDetail::Off)
    std::printf("lod          %s: step x %d below transmittance %.6f (%d 8-bit level%s)\n",
                to_string(p.lod).c_str(), p.lod_factor, double(p.lod_transmittance()),
                p.lod_levels, p.lod_levels == 1 ? "" : "s");

  FloatImage image;
  WorkCounters wc;
  for (int f = 0; f < frames; ++f) {
    CameraSpec cam = scene.camera;
    cam.azimuth_deg += f * o.azimuth_increment.value_or(0.0);
    const Camera camera = make_camera(cam, info, scene.width, scene.height);
    for (const int t : threads) {
      FrameTimings timing;
      const double cpu0 = process_cpu_seconds();
      image = renderer.render(camera, t, &wc, &timing);
      const double cpu_s = process_cpu_seconds() - cpu0;
      std::printf("frame %-6d %.1f ms, %.1f M segments/s, %.1f M shaded segments/s, "
                  "cpu %.1f ms, %d thread(s)\n",
                  f, timing.render_s * 1e3, double(wc.segments) / timing.render_s * 1e-6,
                  double(wc.shaded_segments) / timing.render_s * 1e-6, cpu_s * 1e3, t);
    }
  }
  std::printf("counters     %s\n", wc.to_string().c_str());
  std::printf("peak memory  %.1f MiB resident, bricks %.1f MiB held at most\n",
              double(peak_resident_bytes()) / (1 << 20),
              double(renderer.volume().stats().peak_bytes) / (1 << 20));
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
  cmd->add_option("--dataset", opts->scene.dataset, "Dataset: a name (head-ct), generator or file");
  cmd->add_option("--dataset-option", opts->scene.dataset_options,
                  "Dataset option key=value (same keys as <dataset>), repeatable");
  cmd->add_option("--tf", opts->scene.transfer_function, "Transfer function: preset name or XML file");
  cmd->add_option("--projection", opts->scene.projection, "perspective or orthographic")
      ->check(CLI::IsMember({"perspective", "orthographic"}));
  cmd->add_option("--azimuth", opts->scene.azimuth, "Orbit azimuth, degrees");
  cmd->add_option("--elevation", opts->scene.elevation, "Orbit elevation, degrees");
  cmd->add_option("--distance", opts->scene.distance, "Orbit distance, mm");
  cmd->add_option("--fov", opts->scene.fov, "Vertical view angle, degrees");
  cmd->add_option("--size", opts->scene.size, "Image size WIDTHxHEIGHT");
  cmd->add_option("--step", opts->scene.step, "Ray step (unit: --step-unit)");
  cmd->add_option("--step-unit", opts->scene.step_unit, "voxel (smallest spacing) or mm")
      ->check(CLI::IsMember({"voxel", "mm"}));
  cmd->add_option("--brick-size", opts->scene.brick_size, "Brick edge in voxels");
  cmd->add_option("--table-size", opts->scene.table_size, "Pre-integration table resolution");
  cmd->add_option("--interpolation", opts->scene.interpolation, "trilinear or nearest")
      ->check(CLI::IsMember({"trilinear", "nearest"}));
  cmd->add_option("--classification", opts->scene.classification, "preintegrated or post")
      ->check(CLI::IsMember({"preintegrated", "post"}));
  cmd->add_option("--termination", opts->scene.termination, "off, private or combined")
      ->check(CLI::IsMember({"off", "private", "combined"}));
  cmd->add_option("--bricks", opts->scene.bricks,
                  "resident (every brick built first) or streamed (built when rendered; "
                  "render@bricks)")
      ->check(CLI::IsMember({"resident", "streamed"}));
  cmd->add_option("--gradient", opts->scene.gradient,
                  "float32 (exact), int16 or octahedral16 (compact; render@gradient)")
      ->check(CLI::IsMember({"float32", "int16", "octahedral16"}));
  cmd->add_option("--lod", opts->scene.lod,
                  "off, or transmittance: dark rays go on at a coarser step (render@lod)")
      ->check(CLI::IsMember({"off", "transmittance"}));
  cmd->add_option("--lod-factor", opts->scene.lod_factor,
                  "Coarse step over the step, 2..64, within the ghost layer (render@lod_factor)");
  cmd->add_option("--lod-levels", opts->scene.lod_levels,
                  "8-bit levels per channel the coarse rays may change, 1..255 "
                  "(render@lod_levels)");
  cmd->add_option("--marcher", opts->scene.marcher,
                  "auto (AVX-512 where it applies), scalar or vector (render@marcher)")
      ->check(CLI::IsMember({"auto", "scalar", "vector"}));
  cmd->add_option("--shading", opts->scene.shading, "on or off");
  cmd->add_option("--normalisation", opts->scene.normalisation,
                  "The shading cosine's normalisation: auto (approximate within a bound) or exact");
  cmd->add_option("--shading-skip", opts->scene.shading_skip, "Skip shading of transparent segments: on/off");
  cmd->add_option("--skip-opaque", opts->scene.skip_opaque, "Skip rays of opaque pixels: on/off");
  cmd->add_option("--empty-skip", opts->scene.empty_skip,
                  "Skip exactly transparent space inside bricks: on/off");
  cmd->add_option("--threads", opts->threads,
                  "Render threads (bricks are built on every hardware thread); a list (1,2) "
                  "renders each frame at every count in turn")
      ->delimiter(',');
  cmd->add_option("--frames", opts->frames, "Frames to render (timed one by one)");
  cmd->add_option("--azimuth-increment", opts->azimuth_increment,
                  "Azimuth change between frames, degrees");
  cmd->add_option("--out-exr", opts->out_exr, "Write the float image (EXR, 32-bit RGBA)");
  cmd->add_option("--out-png", opts->out_png, "Write the 8-bit image (PNG, RGB)");
  cmd->callback([opts] { run(*opts); });
}

}  // namespace sortlast::cli
