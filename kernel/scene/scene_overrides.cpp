#include "kernel/scene/scene_overrides.h"

#include <algorithm>
#include <thread>

#include "kernel/util/error.h"
#include "kernel/util/xml.h"

namespace sortlast {

namespace {

class Overrider {
 public:
  explicit Overrider(const SceneOverrides& o) : o_(o) {}

  SourceLocation at(const std::string& name) const { return SourceLocation{o_.origin, 0, name}; }

  // The index of `value` among `choices`; the CLI checks these too, the bindings rely on this.
  size_t choice(const std::string& value, const std::vector<std::string>& choices,
                const std::string& name) const {
    const auto it = std::find(choices.begin(), choices.end(), value);
    if (it != choices.end()) return size_t(it - choices.begin());
    std::string list;
    for (const std::string& c : choices) list += (list.empty() ? "" : ", ") + c;
    throw UserError(at(name), "expected one of " + list + ", got '" + value + "'");
  }

  bool on_off(const std::string& value, const std::string& name) const {
    if (value == "on") return true;
    if (value == "off") return false;
    throw UserError(at(name), "expected on or off, got '" + value + "'");
  }

  void size(const std::string& text, SceneSpec& scene) const {
    const size_t x = text.find('x');
    if (x == std::string::npos)
      throw UserError(at("--size"), "expected WIDTHxHEIGHT, got '" + text + "'");
    const int64_t w = parse_integer(text.substr(0, x), at("--size"));
    const int64_t h = parse_integer(text.substr(x + 1), at("--size"));
    if (w < 1 || h < 1 || w > 32768 || h > 32768)
      throw UserError(at("--size"), "image size must lie in [1, 32768] per side, got " + text);
    scene.width = int(w);
    scene.height = int(h);
    check_image_memory(scene.width, scene.height, at("--size"));
  }

 private:
  const SceneOverrides& o_;
};

}  // namespace

void apply_scene_overrides(const SceneOverrides& o, SceneSpec& s) {
  const Overrider ov(o);
  if (!o.dataset.empty() || !o.dataset_options.empty()) {
    if (o.dataset.empty()) throw UserError(ov.at("--dataset-option"), "needs --dataset");
    s.dataset = dataset_from_options(o.dataset, o.dataset_options);
  }
  if (!o.transfer_function.empty()) {
    if (auto preset = transfer_function_preset(o.transfer_function))
      s.transfer_function = *preset;
    else
      s.transfer_function = load_transfer_function(o.transfer_function);
  }
  if (!o.projection.empty())
    s.camera.projection = ov.choice(o.projection, {"perspective", "orthographic"}, "--projection")
                              ? Projection::Orthographic
                              : Projection::Perspective;
  if (o.azimuth) s.camera.azimuth_deg = *o.azimuth;
  if (o.elevation) s.camera.elevation_deg = *o.elevation;
  if (o.distance) s.camera.distance_mm = *o.distance;
  if (o.fov) s.camera.fov_deg = *o.fov;
  if ((o.azimuth || o.elevation || o.distance) && s.camera.eye) s.camera.eye.reset();
  if (!o.size.empty()) ov.size(o.size, s);
  if (o.step) {
    if (!(*o.step > 0)) throw UserError(ov.at("--step"), "step must be > 0");
    s.step = *o.step;
  }
  if (!o.step_unit.empty())
    s.step_unit = ov.choice(o.step_unit, {"voxel", "mm"}, "--step-unit") ? StepUnit::Millimetre
                                                                          : StepUnit::Voxel;
  if (o.brick_size) {
    if (*o.brick_size < 1) throw UserError(ov.at("--brick-size"), "brick size must be >= 1");
    s.renderer.brick_size = *o.brick_size;
  }
  if (o.threads) {
    if (*o.threads < 1) throw UserError(ov.at("--threads"), "thread count must be >= 1");
    s.threads = *o.threads;
  }
  RenderParams& p = s.renderer.params;
  if (o.table_size) p.table_size = *o.table_size;
  if (!o.interpolation.empty())
    p.interpolation = ov.choice(o.interpolation, {"trilinear", "nearest"}, "--interpolation")
                          ? Interpolation::Nearest
                          : Interpolation::Trilinear;
  if (!o.classification.empty())
    p.classification = ov.choice(o.classification, {"preintegrated", "post"}, "--classification")
                           ? Classification::PostClassification
                           : Classification::Preintegrated;
  if (!o.termination.empty()) {
    static const Termination kTerminations[] = {Termination::Off, Termination::Private,
                                                Termination::Combined};
    p.termination =
        kTerminations[ov.choice(o.termination, {"off", "private", "combined"}, "--termination")];
  }
  if (!o.shading_skip.empty()) p.shading_skip = ov.on_off(o.shading_skip, "--shading-skip");
  if (!o.skip_opaque.empty()) p.skip_opaque = ov.on_off(o.skip_opaque, "--skip-opaque");
  if (!o.empty_skip.empty()) p.empty_skip = ov.on_off(o.empty_skip, "--empty-skip");
  if (!o.shading.empty()) p.shading.enabled = ov.on_off(o.shading, "--shading");
  if (!o.normalisation.empty())
    p.shading.normalisation = ov.choice(o.normalisation, {"auto", "exact"}, "--normalisation")
                                  ? Normalisation::Exact
                                  : Normalisation::Auto;
  if (!o.gradient.empty()) {
    p.gradient = parse_gradient_encoding(o.gradient, ov.at("--gradient"));
    check_marcher(p, ov.at("--gradient"));
  }
  if (!o.marcher.empty()) {
    static const MarcherChoice kMarchers[] = {MarcherChoice::Auto, MarcherChoice::Scalar,
                                              MarcherChoice::Vector};
    p.marcher = kMarchers[ov.choice(o.marcher, {"auto", "scalar", "vector"}, "--marcher")];
    check_marcher(p, ov.at("--marcher"));
  }
  if (!o.bricks.empty()) s.renderer.bricks = parse_brick_storage(o.bricks, ov.at("--bricks"));
  if (!o.lod.empty())
    p.lod = ov.choice(o.lod, {"off", "transmittance"}, "--lod") ? LevelOfDetail::Transmittance
                                                                 : LevelOfDetail::Off;
  if (o.lod_factor) {
    if (*o.lod_factor < 2 || *o.lod_factor > 64)
      throw UserError(ov.at("--lod-factor"), "must lie in [2, 64], got " +
                                                 std::to_string(*o.lod_factor));
    p.lod_factor = *o.lod_factor;
  }
  if (o.lod_levels) {
    if (*o.lod_levels < 1 || *o.lod_levels > 255)
      throw UserError(ov.at("--lod-levels"), "must lie in [1, 255], got " +
                                                 std::to_string(*o.lod_levels));
    p.lod_levels = *o.lod_levels;
  }
  if (p.lod != LevelOfDetail::Off) check_marcher(p, ov.at("--lod"));
}

RendererOptions scene_renderer_options(const SceneSpec& scene, const VolumeInfo& info) {
  RendererOptions options = scene.renderer;
  options.params.step_mm = resolve_step_mm(scene, info);
  // The bricks do not depend on the thread count, so they are built on every hardware thread
  // whatever the render threads: a frame timed on one thread need not wait for a one-thread build.
  options.build_threads =
      std::max({1, scene.threads, static_cast<int>(std::thread::hardware_concurrency())});
  return options;
}

}  // namespace sortlast
