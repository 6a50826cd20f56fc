// Transfer functions and classification tables (kernel/render/transfer_function.h,
// kernel/render/preintegration.h). Tables are read as numpy views of their C++ storage.
#include <pybind11/stl.h>

#include <memory>
#include <tuple>
#include <vector>

#include "kernel/render/preintegration.h"
#include "kernel/render/transfer_function.h"
#include "kernel/scene/scene.h"
#include "sim/python/bindings.h"

namespace sortlast::python {

namespace {

static_assert(sizeof(Rgba) == 4 * sizeof(float), "Rgba is read by numpy as 4 packed floats");

using PointTuple = std::tuple<double, float, float, float, float>;  // value, r, g, b, opacity

// A table's window: a VolumeSource's, or (lo, hi) in data units.
ValueWindow window_of(py::handle window) {
  if (py::isinstance<VolumeSource>(window)) return window.cast<const VolumeSource&>().info().window;
  const auto w = window.cast<std::pair<double, double>>();
  if (!(w.second > w.first))
    throw UserError(SourceLocation{"window", 0, ""}, "hi must be greater than lo");
  return ValueWindow{w.first, w.second};
}

TransferFunction bound(const TransferFunction& tf, py::handle window) {
  TransferFunction copy = tf;
  copy.bind(window_of(window));
  return copy;
}

// A read-only view of `count` Rgba entries shaped `shape` + (4,), kept alive by `owner`.
py::array rgba_view(const Rgba* entries, std::vector<py::ssize_t> shape, py::handle owner) {
  std::vector<py::ssize_t> strides(shape.size() + 1);
  shape.push_back(4);
  py::ssize_t stride = sizeof(float);
  for (size_t i = shape.size(); i-- > 0;) {
    strides[i] = stride;
    stride *= shape[i];
  }
  py::array view(py::dtype::of<float>(), shape, strides, entries, owner);
  view.attr("setflags")(py::arg("write") = false);
  return view;
}

const char* kWindowDoc =
    "window: a VolumeSource (its window) or (lo, hi) in data units; transfer-function values "
    "are mapped through it to u in [0, 1].";

// The constructor of a classification table (PreintegrationTable, PostClassificationTable): the
// transfer function bound to `window`, then the table built without the GIL, since a large one
// takes a while.
template <class Table>
auto table_init() {
  return py::init([](const TransferFunction& tf, double step_mm, py::handle window,
                     int resolution) {
    const TransferFunction b = bound(tf, window);
    py::gil_scoped_release release;
    return std::make_shared<Table>(b, step_mm, resolution);
  });
}

// TransferFunction.sample: (r, g, b, opacity) at each of `values` (data units, through
// `window`), as an array of shape values.shape + (4,).
py::array_t<double> sample_array(
    const TransferFunction& tf,
    const py::array_t<double, py::array::c_style | py::array::forcecast>& values,
    py::handle window) {
  const TransferFunction b = bound(tf, window);
  const ValueWindow w = window_of(window);
  std::vector<py::ssize_t> shape(values.shape(), values.shape() + values.ndim());
  shape.push_back(4);
  py::array_t<double> out(shape);
  double* o = out.mutable_data();
  const py::ssize_t n = values.size();
  const double* in = values.data();
  for (py::ssize_t i = 0; i < n; ++i) {
    const TfSample s = b.sample(w.normalise(in[i]));
    o[4 * i] = s.r;
    o[4 * i + 1] = s.g;
    o[4 * i + 2] = s.b;
    o[4 * i + 3] = s.alpha;
  }
  return out;
}

void bind_transfer_function(py::module_& m) {
  py::class_<TransferFunction>(m, "TransferFunction", R"(
Piecewise-linear RGBA over data values. Points are (value, r, g, b, opacity): value in data
units (e.g. HU), non-decreasing; colour non-premultiplied in [0, 1]; opacity in [0, 1] is the
opacity of a path of unit_length_mm (mm). The end values hold outside the points.)")
      .def(py::init([](const std::vector<PointTuple>& points, double unit_length_mm) {
             std::vector<TfPoint> tf_points;
             for (const auto& [value, r, g, b, a] : points) tf_points.push_back({value, r, g, b, a});
             return TransferFunction(std::move(tf_points), unit_length_mm,
                                     SourceLocation{"TransferFunction", 0, "points"});
           }),
           py::arg("points"), py::arg("unit_length_mm") = 1.0)
      .def_static(
          "isosurfaces",
          [](const std::vector<double>& centres, double half_width, double opacity,
             double unit_length_mm) {
            return TransferFunction::isosurfaces(centres, half_width, opacity, unit_length_mm,
                                                 SourceLocation{"TransferFunction.isosurfaces", 0, ""});
          },
          py::arg("centres"), py::arg("half_width"), py::arg("opacity"),
          py::arg("unit_length_mm") = 1.0,
          "Tents of peak `opacity` (per unit_length_mm) and half width `half_width` (data units) "
          "at `centres` (data units), colours from a fixed ramp: the paper's transparent "
          "isosurfaces.")
      .def_static(
          "preset",
          [](const std::string& name) {
            auto tf = transfer_function_preset(name);
            if (!tf)
              throw UserError(SourceLocation{"TransferFunction.preset", 0, ""},
                              "unknown preset '" + name + "'");
            return *tf;
          },
          py::arg("name"), "A built-in transfer function by name, e.g. 'head-tents'.")
      .def_static("load", &load_transfer_function, py::arg("path"),
                  "Reads a file whose root is <transfer_function> (experiments/README.md).")
      .def_property_readonly(
          "points",
          [](const TransferFunction& tf) {
            std::vector<PointTuple> out;
            for (const TfPoint& p : tf.points()) out.emplace_back(p.value, p.r, p.g, p.b, p.a);
            return out;
          },
          "[(value, r, g, b, opacity), ...] as given.")
      .def_static("per_sample_opacity", &TransferFunction::opacity_per_sample, py::arg("tf"),
                  "The same points with each opacity that of one render sample (XML: "
                  "unit_length=\"sample\"); render() and render_reference() apply it per the "
                  "scene's step.")
      .def_property_readonly("per_sample", &TransferFunction::per_sample,
                             "True if opacities are per render sample, not per unit length.")
      .def_property_readonly(
          "unit_length_mm",
          [](const TransferFunction& tf) -> py::object {
            if (tf.per_sample()) return py::none();  // the step, known when rendering
            return py::float_(tf.unit_length_mm());
          },
          "The path length (mm) whose opacity the points give; None for per-sample opacity.")
      .def(
          "sample",
          &sample_array,
          py::arg("values"), py::arg("window"),
          (std::string("(r, g, b, opacity) at data values, as an array of shape values.shape + "
                       "(4,). ") + kWindowDoc).c_str())
      .def("__repr__", &TransferFunction::to_string);
}

void bind_preintegration_table(py::module_& m) {
  py::class_<PreintegrationTable, std::shared_ptr<PreintegrationTable>>(m, "PreintegrationTable", R"(
The pre-integrated classification table for segments of length step_mm (mm): entry [i, j] is
the premultiplied (r, g, b, alpha) of a segment whose normalised scalar goes linearly from
u_front = i / (N - 1) to u_back = j / (N - 1).)")
      .def(table_init<PreintegrationTable>(), py::arg("transfer_function"), py::arg("step_mm"),
           py::arg("window"), py::arg("resolution") = 256,
           (std::string("Builds the table (2 <= resolution <= 4096 bins, step_mm > 0). ") +
            kWindowDoc).c_str())
      .def_property_readonly("resolution", &PreintegrationTable::resolution)
      .def_property_readonly("step_mm", &PreintegrationTable::step_mm)
      .def_property_readonly(
          "rgba",
          [](py::object self) {
            const auto& t = self.cast<const PreintegrationTable&>();
            return rgba_view(t.entries(), {t.resolution(), t.resolution()}, self);
          },
          "Read-only float32 view (N, N, 4) of the entries [front, back] (no copy).")
      .def_property_readonly(
          "alpha",
          [](py::object self) {
            const auto& t = self.cast<const PreintegrationTable&>();
            const py::ssize_t n = t.resolution();
            py::array view(py::dtype::of<float>(), {n, n},
                           {n * py::ssize_t(sizeof(float)), py::ssize_t(sizeof(float))},
                           t.alpha_plane(), self);
            view.attr("setflags")(py::arg("write") = false);
            return view;
          },
          "Read-only float32 view (N, N) of the opacities (no copy).")
      .def(
          "lookup",
          [](const PreintegrationTable& t, float u_front, float u_back) {
            const Rgba e = t.lookup(u_front, u_back);
            return py::make_tuple(e.r, e.g, e.b, e.a);
          },
          py::arg("u_front"), py::arg("u_back"),
          "Bilinear lookup at normalised values in [0, 1]: (r, g, b, alpha).")
      .def("transparent", &PreintegrationTable::transparent, py::arg("u_lo"), py::arg("u_hi"),
           "True if every lookup with both values in [u_lo, u_hi] has zero opacity.");
}

void bind_post_classification_table(py::module_& m) {
  py::class_<PostClassificationTable, std::shared_ptr<PostClassificationTable>>(
      m, "PostClassificationTable",
      "The 1-D table classifying single samples for a step of step_mm (mm): entry i is the "
      "premultiplied (r, g, b, alpha) at u = i / (N - 1).")
      .def(table_init<PostClassificationTable>(), py::arg("transfer_function"), py::arg("step_mm"),
           py::arg("window"), py::arg("resolution") = 4096,
           (std::string("Builds the table (2 <= resolution <= 65536). ") + kWindowDoc).c_str())
      .def_property_readonly("resolution", &PostClassificationTable::resolution)
      .def_property_readonly(
          "rgba",
          [](py::object self) {
            const auto& t = self.cast<const PostClassificationTable&>();
            return rgba_view(t.entries(), {t.resolution()}, self);
          },
          "Read-only float32 view (N, 4) of the entries (no copy).")
      .def(
          "lookup",
          [](const PostClassificationTable& t, float u) {
            const Rgba e = t.lookup(u);
            return py::make_tuple(e.r, e.g, e.b, e.a);
          },
          py::arg("u"), "Linear lookup at a normalised value in [0, 1]: (r, g, b, alpha).");
}

}  // namespace

void register_transfer_function(py::module_& m) {
  bind_transfer_function(m);
  bind_preintegration_table(m);
  bind_post_classification_table(m);

}

}  // namespace sortlast::python
