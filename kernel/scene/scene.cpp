#include "kernel/scene/scene.h"

#include <algorithm>
#include <cmath>

#include "kernel/data/io/io_util.h"
#include "kernel/render/image.h"
#include "kernel/util/error.h"

namespace sortlast {

namespace {

CameraSpec parse_camera(const XmlElement& e) {
  CameraSpec c;
  c.where = e.where();
  const std::string projection =
      e.choice("projection", {"perspective", "orthographic"}, "perspective");
  c.projection = projection == "perspective" ? Projection::Perspective : Projection::Orthographic;
  c.fov_deg = e.number("fov", c.fov_deg);
  if (e.has("height")) c.ortho_height_mm = e.number("height");
  if (e.has("eye")) c.eye = e.vec3("eye");
  if (e.has("center")) c.center = e.vec3("center");
  if (e.has("up")) c.up = e.vec3("up");
  const bool orbit = e.has("azimuth") || e.has("elevation") || e.has("distance");
  if (c.eye && orbit)
    throw UserError(e.where("eye"), "give either eye (look-at) or azimuth/elevation/distance "
                                    "(orbit), not both");
  c.azimuth_deg = e.number("azimuth", 0.0);
  c.elevation_deg = e.number("elevation", 0.0);
  if (e.has("distance")) c.distance_mm = e.number("distance");
  if (c.projection == Projection::Perspective && !(c.fov_deg > 0 && c.fov_deg < 180))
    throw UserError(e.where("fov"), "view angle must lie in (0, 180) degrees");
  if (c.ortho_height_mm && !(*c.ortho_height_mm > 0))
    throw UserError(e.where("height"), "orthographic view height must be > 0 mm");
  if (c.distance_mm && !(*c.distance_mm > 0))
    throw UserError(e.where("distance"), "distance must be > 0 mm");
  if (!(std::abs(c.elevation_deg) < 90))
    throw UserError(e.where("elevation"), "elevation must lie in (-90, 90) degrees");
  return c;
}

int positive_int(const XmlElement& e, const std::string& attribute, int64_t fallback,
                 int64_t max_value) {
  const int64_t v = e.integer(attribute, fallback);
  if (v < 1 || v > max_value)
    throw UserError(e.where(attribute), "must lie in [1, " + std::to_string(max_value) + "], got " +
                                            std::to_string(v));
  return int(v);
}

void parse_render(const XmlElement& e, SceneSpec& s) {
  RenderParams& p = s.renderer.params;
  s.step = e.number("step", s.step);
  if (!(s.step > 0)) throw UserError(e.where("step"), "step must be > 0, got " + std::to_string(s.step));
  s.step_unit = e.choice("step_unit", {"voxel", "mm"}, "voxel") == "voxel" ? StepUnit::Voxel
                                                                          : StepUnit::Millimetre;
  s.renderer.brick_size = positive_int(e, "brick_size", s.renderer.brick_size, 4096);
  s.renderer.ghost = positive_int(e, "ghost", s.renderer.ghost, 64);
  const std::string bricks =
      e.choice("bricks", {"resident", "streamed"}, to_string(s.renderer.bricks));
  s.renderer.bricks = parse_brick_storage(bricks, e.where("bricks"));
  const std::string gradient = e.choice("gradient", {"float32", "int16", "octahedral16"},
                                        to_string(p.gradient));
  p.gradient = parse_gradient_encoding(gradient, e.where("gradient"));
  p.interpolation = e.choice("interpolation", {"trilinear", "nearest"}, "trilinear") == "trilinear"
                        ? Interpolation::Trilinear
                        : Interpolation::Nearest;
  p.classification =
      e.choice("classification", {"preintegrated", "post"}, "preintegrated") == "preintegrated"
          ? Classification::Preintegrated
          : Classification::PostClassification;
  p.table_size = positive_int(e, "table_size", p.table_size, 4096);
  if (p.table_size < 2) throw UserError(e.where("table_size"), "table size must be >= 2");
  p.shading_skip = e.boolean("shading_skip", p.shading_skip);
  p.skip_opaque = e.boolean("skip_opaque", p.skip_opaque);
  p.empty_skip = e.boolean("empty_skip", p.empty_skip);
  const std::string term = e.choice("termination", {"off", "private", "combined"}, "private");
  p.termination = term == "off" ? Termination::Off
                                : (term == "private" ? Termination::Private : Termination::Combined);
  if (e.has("opacity_threshold")) {
    p.opacity_threshold = e.number("opacity_threshold");
    if (!(p.opacity_threshold > 0 && p.opacity_threshold <= 1))
      throw UserError(e.where("opacity_threshold"), "opacity threshold must lie in (0, 1]");
  }
  p.lod = e.choice("lod", {"off", "transmittance"}, to_string(p.lod)) == "off"
              ? LevelOfDetail::Off
              : LevelOfDetail::Transmittance;
  p.lod_factor = positive_int(e, "lod_factor", p.lod_factor, 64);
  if (p.lod_factor < 2) throw UserError(e.where("lod_factor"), "must lie in [2, 64], got 1");
  p.lod_levels = positive_int(e, "lod_levels", p.lod_levels, 255);
  s.threads = positive_int(e, "threads", s.threads, 1024);
  static const MarcherChoice kMarchers[] = {MarcherChoice::Auto, MarcherChoice::Scalar,
                                             MarcherChoice::Vector};
  const std::vector<std::string> marchers{"auto", "scalar", "vector"};
  const std::string marcher = e.choice("marcher", marchers, "auto");
  p.marcher = kMarchers[std::find(marchers.begin(), marchers.end(), marcher) - marchers.begin()];
  check_marcher(p, e.where("marcher"));
}

void parse_shading(const XmlElement& e, ShadingParams& sh) {
  sh.enabled = e.boolean("enabled", sh.enabled);
  auto coefficient = [&](const char* name, float fallback) {
    const double v = e.number(name, fallback);
    if (!(v >= 0)) throw UserError(e.where(name), "must be >= 0");
    return float(v);
  };
  sh.ambient = coefficient("ambient", sh.ambient);
  sh.diffuse = coefficient("diffuse", sh.diffuse);
  sh.specular = coefficient("specular", sh.specular);
  sh.power = coefficient("power", sh.power);
  sh.normalisation = e.choice("normalisation", {"auto", "exact"}, to_string(sh.normalisation)) ==
                             "auto"
                         ? Normalisation::Auto
                         : Normalisation::Exact;
}

}  // namespace

std::optional<TransferFunction> transfer_function_preset(const std::string& name) {
  if (name == "head-tents") {
    // Three tents over Hounsfield units (skin/soft tissue boundary, soft tissue, bone), each of
    // constant colour, peak opacity 0.15 per mm.
    std::vector<TfPoint> pts;
    auto tent = [&](double centre, float r, float g, float b) {
      pts.push_back({centre - 100, r, g, b, 0.0f});
      pts.push_back({centre, r, g, b, 0.15f});
      pts.push_back({centre + 100, r, g, b, 0.0f});
    };
    tent(-500, 0.9f, 0.7f, 0.6f);
    tent(300, 1.0f, 0.9f, 0.8f);
    tent(1200, 1.0f, 1.0f, 1.0f);
    return TransferFunction(std::move(pts), 1.0);
  }
  return std::nullopt;
}

void check_image_memory(int width, int height, const SourceLocation& where) {
  check_memory(double(width) * double(height) * 2 * double(sizeof(RgbT)),
               "a " + std::to_string(width) + "x" + std::to_string(height) +
                   " float frame and its node buffer",
               where);
}

namespace {

// unit_length="sample": alpha_tf is the opacity of one render sample (the step).
bool per_sample_opacity(const XmlElement& e) {
  return e.has("unit_length") && e.string("unit_length") == "sample";
}

TransferFunction parse_points_or_preset(const XmlElement& e, double unit);

}  // namespace

TransferFunction parse_transfer_function(const XmlElement& e) {
  if (per_sample_opacity(e)) return TransferFunction::opacity_per_sample(parse_points_or_preset(e, 1.0));
  const double unit = e.number("unit_length", 1.0);
  if (!(unit > 0))
    throw UserError(e.where("unit_length"), "unit length must be > 0 mm or \"sample\"");
  return parse_points_or_preset(e, unit);
}

namespace {

TransferFunction parse_points_or_preset(const XmlElement& e, double unit) {
  if (e.has("preset")) {
    const std::string preset = e.string("preset");
    if (preset == "isosurfaces") {
      const std::vector<double> centres = e.numbers("centres");
      const double half_width = e.number("half_width");
      const double opacity = e.number("opacity");
      return TransferFunction::isosurfaces(centres, half_width, opacity, unit, e.where("preset"));
    }
    if (auto tf = transfer_function_preset(preset)) {
      if (e.has("unit_length"))
        return TransferFunction(tf->points(), unit, e.where("unit_length"));
      return *tf;
    }
    throw UserError(e.where("preset"), "unknown transfer function preset '" + preset +
                                           "' (known: isosurfaces, head-tents)");
  }
  std::vector<TfPoint> pts;
  for (const XmlElement& p : e.children("point")) {
    TfPoint t;
    t.value = p.number("value");
    const std::array<double, 3> c = p.vec3("color");
    t.r = float(c[0]);
    t.g = float(c[1]);
    t.b = float(c[2]);
    t.a = float(p.number("opacity"));
    pts.push_back(t);
  }
  if (pts.empty()) throw UserError(e.where(), "needs <point value= color= opacity=/> children or a preset");
  return TransferFunction(std::move(pts), unit, e.where());
}

}  // namespace

TransferFunction load_transfer_function(const std::string& path) {
  XmlDocument doc = XmlDocument::load(path);
  TransferFunction tf = parse_transfer_function(doc.root("transfer_function"));
  doc.finish();
  return tf;
}

SceneSpec parse_scene_elements(const XmlElement& parent) {
  SceneSpec s;
  s.dataset = dataset_from_xml(parent.required_child("dataset"));
  const XmlElement tf = parent.required_child("transfer_function");
  s.transfer_function_where = tf.where();
  s.transfer_function = parse_transfer_function(tf);
  if (XmlElement c = parent.child("camera")) s.camera = parse_camera(c);
  if (XmlElement im = parent.child("image")) {
    s.width = positive_int(im, "width", s.width, 32768);
    s.height = positive_int(im, "height", s.height, 32768);
    check_image_memory(s.width, s.height, im.where("width"));
  }
  if (XmlElement r = parent.child("render")) parse_render(r, s);
  if (XmlElement sh = parent.child("shading")) parse_shading(sh, s.renderer.params.shading);
  return s;
}

SceneSpec load_scene(const std::string& path) {
  XmlDocument doc = XmlDocument::load(path);
  const XmlElement root = doc.root("scene");
  SceneSpec s = parse_scene_elements(root);
  s.name = root.string("name", "");
  doc.finish();
  return s;
}

double resolve_step_mm(const SceneSpec& scene, const VolumeInfo& info) {
  return scene.step_unit == StepUnit::Voxel ? scene.step * info.min_spacing() : scene.step;
}

}  // namespace sortlast
