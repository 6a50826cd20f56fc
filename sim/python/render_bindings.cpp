// Rendering (kernel/render/renderer.h) the way `sortlast render` does it: a scene file (or
// defaults), overrides with the CLI's names and checks (kernel/scene/scene_overrides.h), then the
// renderer. Frames come back as numpy arrays over the C++ image, without a copy.
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <variant>

#include "kernel/render/camera.h"
#include "kernel/render/image.h"
#include "kernel/render/renderer.h"
#include "kernel/render/work_counters.h"
#include "kernel/scene/scene.h"
#include "kernel/scene/scene_overrides.h"
#include "kernel/util/host.h"
#include "kernel/verify/image_metrics.h"
#include "kernel/verify/reference.h"
#include "sim/python/bindings.h"

namespace sortlast::python {

namespace {

static_assert(sizeof(RgbT) == 4 * sizeof(float), "RgbT is read by numpy as 4 packed floats");

// Owns a frame's pixels while numpy arrays look at them.
struct ImageBuffer {
  FloatImage image;
};

py::dict counters_dict(const WorkCounters& c) {
  py::dict d;
  for (const WorkCounterField& f : work_counter_fields()) d[f.name] = c.*f.member;
  return d;
}

// An RGBA array (height, width, 4) as a FloatImage (copied; transmittance = 1 - alpha).
FloatImage image_from_array(
    const py::array_t<float, py::array::c_style | py::array::forcecast>& rgba) {
  if (rgba.ndim() != 3 || rgba.shape(2) != 4 || rgba.shape(0) < 1 || rgba.shape(1) < 1)
    throw py::value_error("expected an RGBA image of shape (height, width, 4)");
  FloatImage image(int(rgba.shape(1)), int(rgba.shape(0)));
  const float* in = rgba.data();
  for (RgbT& p : image.pixels()) {
    p = RgbT{in[0], in[1], in[2], 1.0f - in[3]};
    in += 4;
  }
  return image;
}

// Every keyword argument of render() but the scene's file, volume and transfer function, in the
// order they are applied: most are one SceneOverrides field each, of one of three types;
// dataset_options and size (no field) are converted.
using TextField = std::string SceneOverrides::*;
using NumberField = std::optional<double> SceneOverrides::*;
using IntegerField = std::optional<int> SceneOverrides::*;
struct RenderKey {
  const char* name;
  std::variant<std::monostate, TextField, NumberField, IntegerField> field;
};
const RenderKey kRenderKeys[] = {
    {"dataset", &SceneOverrides::dataset},
    {"dataset_options", {}},
    {"projection", &SceneOverrides::projection},
    {"azimuth", &SceneOverrides::azimuth},
    {"elevation", &SceneOverrides::elevation},
    {"distance", &SceneOverrides::distance},
    {"fov", &SceneOverrides::fov},
    {"size", {}},
    {"step", &SceneOverrides::step},
    {"step_unit", &SceneOverrides::step_unit},
    {"brick_size", &SceneOverrides::brick_size},
    {"threads", &SceneOverrides::threads},
    {"table_size", &SceneOverrides::table_size},
    {"interpolation", &SceneOverrides::interpolation},
    {"classification", &SceneOverrides::classification},
    {"termination", &SceneOverrides::termination},
    {"marcher", &SceneOverrides::marcher},
    {"bricks", &SceneOverrides::bricks},
    {"gradient", &SceneOverrides::gradient},
    {"lod", &SceneOverrides::lod},
    {"lod_factor", &SceneOverrides::lod_factor},
    {"lod_levels", &SceneOverrides::lod_levels},
    {"shading", &SceneOverrides::shading},
    {"shading_skip", &SceneOverrides::shading_skip},
    {"normalisation", &SceneOverrides::normalisation},
    {"skip_opaque", &SceneOverrides::skip_opaque},
    {"empty_skip", &SceneOverrides::empty_skip},
};

// The keyword arguments of render() as the CLI's overrides; None is the same as leaving one out.
SceneOverrides overrides_from(const py::dict& kw) {
  SceneOverrides o;
  o.origin = "sortlast.render";
  for (const RenderKey& k : kRenderKeys) {
    if (!kw.contains(k.name) || kw[k.name].is_none()) continue;
    const py::object value = kw[k.name];
    if (const auto* text = std::get_if<TextField>(&k.field)) {
      o.*(*text) = option_text(value);
    } else if (const auto* number = std::get_if<NumberField>(&k.field)) {
      o.*(*number) = value.cast<double>();
    } else if (const auto* integer = std::get_if<IntegerField>(&k.field)) {
      o.*(*integer) = value.cast<int>();
    } else if (std::string_view(k.name) == "size") {
      const auto [w, h] = value.cast<std::pair<int64_t, int64_t>>();
      o.size = std::to_string(w) + "x" + std::to_string(h);
    } else {
      o.dataset_options = key_value_strings(value);
    }
  }
  return o;
}

// The scene render() and render_reference() work on: the file (if any) with the keyword
// overrides, the volume or dataset, the transfer function object or name.
struct ResolvedScene {
  SceneSpec scene;
  std::shared_ptr<VolumeSource> volume;  // given by the caller, else opened from scene.dataset
};

ResolvedScene resolve_scene(const char* who, const std::optional<std::string>& scene_path,
                            const std::shared_ptr<VolumeSource>& volume,
                            py::handle transfer_function, const py::kwargs& kw,
                            const std::vector<std::string>& extra_keys = {}) {
  for (auto item : kw) {
    const std::string key = py::str(item.first).cast<std::string>();
    bool known = std::find(extra_keys.begin(), extra_keys.end(), key) != extra_keys.end();
    for (const RenderKey& k : kRenderKeys) known = known || key == k.name;
    if (!known)
      throw py::type_error(std::string(who) + "() got an unexpected keyword argument '" + key +
                           "'");
  }
  ResolvedScene r;
  r.scene = scene_path ? load_scene(*scene_path) : SceneSpec{};
  SceneOverrides o = overrides_from(kw);
  o.origin = std::string("sortlast.") + who;
  const bool tf_object = py::isinstance<TransferFunction>(transfer_function);
  if (!transfer_function.is_none() && !tf_object) o.transfer_function = option_text(transfer_function);
  apply_scene_overrides(o, r.scene);
  if (tf_object) r.scene.transfer_function = transfer_function.cast<TransferFunction>();

  const SourceLocation here{o.origin, 0, ""};
  if (volume && !o.dataset.empty())
    throw UserError(here, "give either volume or dataset, not both");
  if (!scene_path && !volume && o.dataset.empty())
    throw UserError(here, "needs a scene file, a volume or a dataset");
  if (!scene_path && transfer_function.is_none())
    throw UserError(here, "needs a transfer_function when no scene file is given");
  r.volume = volume;
  return r;
}

// A scene's bricks and tables, built once, and its camera: what render() builds per call, kept
// for any number of frames (sortlast.Renderer). Owns the volume source, which streamed bricks
// read at every frame.
class FrameRenderer {
 public:
  FrameRenderer(const std::optional<std::string>& scene_path,
                const std::shared_ptr<VolumeSource>& volume, py::handle transfer_function,
                const FrameRenderer* bricks_of, const py::kwargs& kw) {
    ResolvedScene r = resolve_scene("Renderer", scene_path, volume, transfer_function, kw);
    py::gil_scoped_release release;
    source_ = r.volume ? r.volume : open_dataset(r.scene.dataset, r.scene.renderer.bricks);
    const VolumeInfo& info = source_->info();
    const RendererOptions options = scene_renderer_options(r.scene, info);
    if (bricks_of) {
      check_same_bricks(*bricks_of, options, r.scene.transfer_function);
      renderer_ = std::make_unique<Renderer>(*source_, r.scene.transfer_function, options,
                                             bricks_of->renderer_->shared_volume());
    } else {
      renderer_ = std::make_unique<Renderer>(*source_, r.scene.transfer_function, options);
    }
    camera_spec_ = r.scene.camera;
    width_ = r.scene.width;
    height_ = r.scene.height;
    camera_ = make_camera(camera_spec_, info, width_, height_);
    threads_ = r.scene.threads;
  }

  // One frame: (image, counters), counters with render_s, the frame's wall time in seconds.
  // `threads` and `azimuth` (degrees, the camera turned about the volume as the scene's azimuth
  // turns it) replace the Renderer's for this frame only: a timing can alternate thread counts
  // and views on one set of bricks, as `sortlast render --threads 1,2 --azimuth-increment`.
  py::tuple render(std::optional<int> threads, std::optional<double> azimuth) const {
    if (threads && *threads < 1)
      throw UserError(SourceLocation{"sortlast.Renderer.render", 0, "threads"},
                      "thread count must be >= 1, got " + std::to_string(*threads));
    if (azimuth && !std::isfinite(*azimuth))
      throw UserError(SourceLocation{"sortlast.Renderer.render", 0, "azimuth"},
                      "azimuth must be a finite number of degrees");
    WorkCounters counters;
    FrameTimings timing;
    FloatImage image;
    {
      py::gil_scoped_release release;
      Camera camera = camera_;
      if (azimuth) {
        CameraSpec spec = camera_spec_;
        spec.azimuth_deg = *azimuth;
        spec.eye.reset();  // an explicit eye would not turn (as the override `azimuth` resets it)
        camera = make_camera(spec, source_->info(), width_, height_);
      }
      image = renderer_->render(camera, threads.value_or(threads_), &counters, &timing);
    }
    py::dict c = counters_dict(counters);
    c["render_s"] = timing.render_s;  // the frame alone, without building bricks and tables
    return py::make_tuple(frame_to_array(std::move(image)), c);
  }

  double brick_build_s() const { return renderer_->brick_build_s(); }
  double table_build_s() const { return renderer_->table_build_s(); }

 private:
  // Bricks of `other` serve a renderer of `options` and `tf` only if they are what it would
  // build: the same volume object, resident storage, layout and gradient encoding, and the same
  // transparency (bricks_transparency_key), else a UserError naming what differs.
  void check_same_bricks(const FrameRenderer& other, const RendererOptions& options,
                         const TransferFunction& tf) const {
    const SourceLocation here{"sortlast.Renderer", 0, "bricks_of"};
    const RendererOptions& theirs = other.renderer_->options();
    auto refuse = [&](const std::string& what) {
      throw UserError(here, "cannot share the bricks of that Renderer: " + what);
    };
    if (other.source_.get() != source_.get())
      refuse("it renders another volume object (pass the same volume=)");
    if (options.bricks != BrickStorage::Resident || theirs.bricks != BrickStorage::Resident)
      refuse("streamed bricks are not shared");
    if (options.brick_size != theirs.brick_size || options.ghost != theirs.ghost)
      refuse("brick size or ghost differ");
    if (options.params.gradient != theirs.params.gradient) refuse("gradient encodings differ");
    if (bricks_transparency_key(source_->info(), tf, options.params) !=
        other.renderer_->transparency_key())
      refuse("its bricks were built for another transparency (transfer function, "
             "classification or table size)");
  }

  std::shared_ptr<VolumeSource> source_;
  std::unique_ptr<Renderer> renderer_;  // reads source_ (streamed bricks), so declared after it
  CameraSpec camera_spec_;  // the scene's, which camera_ is made from
  int width_ = 0, height_ = 0;  // pixels
  Camera camera_;
  int threads_ = 1;
};

py::tuple render(const std::optional<std::string>& scene_path,
                 const std::shared_ptr<VolumeSource>& volume, py::handle transfer_function,
                 const py::kwargs& kw) {
  return FrameRenderer(scene_path, volume, transfer_function, nullptr, kw).render(std::nullopt, std::nullopt);
}

py::object render_reference_py(const std::optional<std::string>& scene_path,
                               const std::shared_ptr<VolumeSource>& volume,
                               py::handle transfer_function, double step_voxels, bool check,
                               const py::kwargs& kw) {
  ResolvedScene r = resolve_scene("render_reference", scene_path, volume, transfer_function, kw);
  FloatImage image;
  double change = 0;
  {
    py::gil_scoped_release release;
    std::shared_ptr<VolumeSource> source = r.volume;
    if (!source) source = open_dataset(r.scene.dataset);
    const VolumeInfo& info = source->info();
    const Camera camera = make_camera(r.scene.camera, info, r.scene.width, r.scene.height);
    ReferenceOptions o;
    o.step_voxels = step_voxels;
    o.shading = r.scene.renderer.params.shading;
    o.threads = r.scene.threads;
    // Opacity per sample means per the scene's render step, not the reference's finer one.
    const TransferFunction tf =
        r.scene.transfer_function.for_step(resolve_step_mm(r.scene, info));
    image = check ? render_reference_checked(*source, tf, camera, o, change)
                  : render_reference(*source, tf, camera, o);
  }
  py::array array = frame_to_array(std::move(image));
  if (!check) return array;
  return py::make_tuple(array, change);
}

}  // namespace

py::array frame_to_array(FloatImage image) {
  // Transmittance to alpha in place, so that numpy sees RGBA as EXR files hold it.
  for (RgbT& p : image.pixels()) p.t = 1.0f - p.t;
  const py::ssize_t w = image.width(), h = image.height();
  py::object owner = py::cast(ImageBuffer{std::move(image)});
  ImageBuffer& b = owner.cast<ImageBuffer&>();
  constexpr py::ssize_t kFloat = sizeof(float);
  return py::array(py::dtype::of<float>(), {h, w, py::ssize_t(4)}, {w * 4 * kFloat, 4 * kFloat, kFloat},
                   b.image.pixels().data(), owner);
}

namespace {

void bind_image_buffer(py::module_& m) {
  py::class_<ImageBuffer>(m, "ImageBuffer",
                          "The C++ frame behind an image array (the array's base): owns the "
                          "pixels while any array looks at them.")
      .def_property_readonly("width", [](const ImageBuffer& b) { return b.image.width(); })
      .def_property_readonly("height", [](const ImageBuffer& b) { return b.image.height(); })
      .def_property_readonly(
          "address",
          [](const ImageBuffer& b) { return reinterpret_cast<uintptr_t>(b.image.pixels().data()); },
          "Address of the first pixel in C++ memory.");
}

void bind_render_functions(py::module_& m) {
  m.def("render", &render, py::arg("scene") = py::none(), py::kw_only(),
        py::arg("volume") = py::none(), py::arg("transfer_function") = py::none(), R"(
Renders one frame with the threaded node renderer, as `sortlast render` does.

scene: a scene XML file (experiments/README.md), or None for the defaults (1024x768, step 0.5
voxel, ...), which then need a volume or dataset and a transfer_function.
volume: a VolumeSource/Volume to render instead of the scene's dataset.
transfer_function: a TransferFunction, or a preset name or XML file (as --tf).
Further keywords are the overrides of `sortlast render`, with the same checks: dataset (name,
generator or file) and dataset_options (dict of <dataset> keys), projection ('perspective',
'orthographic'), azimuth, elevation (degrees), distance (mm), fov (degrees), size
((width, height) pixels), step (in step_unit) and step_unit ('voxel', 'mm'), brick_size
(voxels), threads, table_size (bins), interpolation ('trilinear', 'nearest'), classification
('preintegrated', 'post'), termination ('off', 'private', 'combined'), marcher ('auto',
'scalar', 'vector'), bricks ('resident', 'streamed'), gradient ('float32', 'int16',
'octahedral16'), lod ('off', 'transmittance'), lod_factor and lod_levels (ints), normalisation
('auto', 'exact'), and shading, shading_skip, skip_opaque, empty_skip (bool or 'on'/'off').

Returns (image, counters): image is a float32 array (height, width, 4) of premultiplied RGBA
(alpha = 1 - transmittance; row 0 is the top), sharing the C++ frame's memory (its base is an
ImageBuffer); counters is a dict of the kernel's work counters (bricks_rendered, rays_cast,
segments, ...) plus render_s, the frame's wall time in seconds (not counting the bricks' and
tables' construction). The GIL is released while rendering.)");

  py::class_<FrameRenderer>(m, "Renderer", R"(
A scene's bricks and tables, built once, for any number of frames of its view.

Renderer(scene=None, *, volume=None, transfer_function=None, **overrides) takes the arguments
of render() and builds what render() builds on every call; render() then renders one frame:
(image, counters), as sortlast.render returns them. Frames of one Renderer are the same image
with the same counters (render_s aside), so repeated timings pay one build. The volume (given
or opened) is kept alive by the Renderer.

bricks_of=other renders on other's bricks instead of building them, when they are the bricks
this Renderer would build: the same volume object, resident bricks of the same size, ghost and
gradient encoding, and the same transparency (the transfer function's zero-opacity intervals
under this classification; the step and the interpolation do not matter). Otherwise a
sortlast.UserError says what differs. The bricks live as long as either Renderer.)")
      .def(py::init<const std::optional<std::string>&, const std::shared_ptr<VolumeSource>&,
                    py::handle, const FrameRenderer*, const py::kwargs&>(),
           py::arg("scene") = py::none(), py::kw_only(), py::arg("volume") = py::none(),
           py::arg("transfer_function") = py::none(), py::arg("bricks_of") = py::none())
      .def("render", &FrameRenderer::render, py::kw_only(), py::arg("threads") = py::none(),
           py::arg("azimuth") = py::none(), R"(
One frame: (image, counters), as sortlast.render. threads (>= 1) and azimuth (degrees) replace
the Renderer's thread count and camera azimuth for this frame only, on the same bricks and
tables; None keeps the Renderer's. The GIL is released while rendering.)")
      .def_property_readonly("brick_build_s", &FrameRenderer::brick_build_s,
                             "Wall time of building the bricks, seconds.")
      .def_property_readonly("table_build_s", &FrameRenderer::table_build_s,
                             "Wall time of building the classification tables, seconds.");
  m.def("render_reference", &render_reference_py, py::arg("scene") = py::none(), py::kw_only(),
        py::arg("volume") = py::none(), py::arg("transfer_function") = py::none(),
        py::arg("step_voxels") = 1.0 / 64, py::arg("check") = false, R"(
The reference image of a scene (kernel/verify/reference.h): the emission-absorption integral in
double precision along every ray, by the midpoint rule with sub-steps of at most step_voxels (voxels
of the smallest spacing) inside each trilinear cell, shaded as the kernel shades. Slow: for error
measurements. The scene is given as for render() (file, overrides, volume, transfer_function;
threads sets the threads used; step and classification are ignored). Returns the image as render()
does, or with check=True (image, change): change is the largest channel difference to the reference
at half the step, i.e. how far the reference itself is from converged.)");
}

void bind_image_functions(py::module_& m) {
  m.def(
      "read_exr",
      [](const std::string& path) {
        FloatImage image;
        {
          py::gil_scoped_release release;
          image = read_exr(path);
        }
        return frame_to_array(std::move(image));
      },
      py::arg("path"), "Reads an EXR file (R, G, B, A) as a float32 array (height, width, 4).");
  m.def(
      "write_exr",
      [](const py::array_t<float, py::array::c_style | py::array::forcecast>& rgba,
         const std::string& path) { write_exr(image_from_array(rgba), path); },
      py::arg("image"), py::arg("path"),
      "Writes an RGBA array (height, width, 4) as 32-bit float EXR (written to a temporary file "
      "and renamed).");
  m.def(
      "quantize",
      [](const py::array_t<float, py::array::c_style | py::array::forcecast>& rgba) {
        const Image8 q = quantize_rgb(image_from_array(rgba));
        py::array_t<uint8_t> out({py::ssize_t(q.height), py::ssize_t(q.width),
                                  py::ssize_t(q.channels)});
        std::copy(q.data.begin(), q.data.end(), out.mutable_data());
        return out;
      },
      py::arg("image"),
      "The 8-bit image the PNG output holds: round(clamp(c, 0, 1) * 255) of the premultiplied "
      "colour, as uint8 (height, width, channels).");
  m.def(
      "write_png",
      [](const py::array_t<float, py::array::c_style | py::array::forcecast>& rgba,
         const std::string& path) { write_png(quantize_rgb(image_from_array(rgba)), path); },
      py::arg("image"), py::arg("path"),
      "Writes the 8-bit quantization of an RGBA array (height, width, 4) as PNG.");
  m.def(
      "image_errors",
      [](const py::array_t<float, py::array::c_style | py::array::forcecast>& test,
         const py::array_t<float, py::array::c_style | py::array::forcecast>& reference,
         double data_range) {
        const ImageErrors e =
            image_errors(image_from_array(test), image_from_array(reference), data_range);
        py::dict d;
        d["max_abs"] = e.max_abs;
        d["rmse"] = e.rmse;
        d["psnr_float"] = e.psnr_float;
        d["psnr_8bit"] = e.psnr_8bit;
        d["ssim"] = e.ssim;
        d["differing_8bit"] = e.differing_8bit;
        d["max_8bit"] = e.max_8bit;
        return d;
      },
      py::arg("test"), py::arg("reference"), py::arg("data_range") = 1.0,
      R"(Errors of a test image against a reference (RGBA arrays of one shape), over the
premultiplied colour channels: max_abs and rmse (channel units), psnr_float (dB, peak 1),
psnr_8bit (dB, peak 255, on the quantized images), ssim (11x11 Gaussian window, sigma 1.5,
K1 0.01, K2 0.03, the given data range; mean of r, g, b), differing_8bit (fraction of pixels
whose 8-bit colour differs) and max_8bit (largest 8-bit difference).)");
  m.def(
      "memory_latency_ns",
      [](size_t bytes, int64_t loads) {
        py::gil_scoped_release release;
        return memory_latency_ns(bytes, loads);
      },
      py::arg("bytes") = size_t(8) << 20, py::arg("loads") = int64_t{2'000'000},
      R"(The memory's latency now (kernel/util/host.h): nanoseconds per load of a chain of
dependent loads through `bytes` of memory in one random cycle. Over the default 8 MiB it shows
how hard other tenants of a virtual machine use the shared last-level cache, which the
machine's CPU counters do not: the timing tools report it at their start and end.)");
}

}  // namespace

void register_render(py::module_& m) {
  bind_image_buffer(m);
  bind_render_functions(m);
  bind_image_functions(m);
}

}  // namespace sortlast::python
