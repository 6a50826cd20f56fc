// Volumes (kernel/render/volume.h, kernel/data/dataset.h): VolumeSource (any dataset: a file read
// into memory or a lazy generator) and Volume (in memory; its voxels are a numpy view without a
// copy).
#include <pybind11/stl.h>

#include <cstring>
#include <memory>
#include <optional>
#include <utility>

#include "kernel/data/dataset.h"
#include "kernel/data/io/io_util.h"
#include "kernel/render/volume.h"
#include "sim/python/bindings.h"

namespace sortlast::python {

namespace {

py::dtype dtype_of(ScalarType type) {
  switch (type) {
    case ScalarType::UInt8: return py::dtype::of<uint8_t>();
    case ScalarType::UInt16: return py::dtype::of<uint16_t>();
    case ScalarType::Int16: return py::dtype::of<int16_t>();
    case ScalarType::Float32: return py::dtype::of<float>();
  }
  throw py::value_error("unknown scalar type");
}

// The scalar type of a numpy dtype; TypeError for any other (including non-native byte order).
ScalarType scalar_type_of(const py::array& array) {
  const py::dtype dtype = array.dtype();
  if (dtype.attr("isnative").cast<bool>()) {
    for (ScalarType t : {ScalarType::UInt8, ScalarType::UInt16, ScalarType::Int16,
                         ScalarType::Float32})
      if (dtype.equal(dtype_of(t))) return t;
  }
  throw py::type_error("voxels must be uint8, uint16, int16 or float32 in native byte order, "
                       "got " + py::str(dtype).cast<std::string>());
}

// numpy's axis order for voxels stored x fastest: (z, y, x).
py::tuple numpy_shape(const VolumeInfo& info) {
  return py::make_tuple(info.dims[2], info.dims[1], info.dims[0]);
}

std::optional<ValueWindow> window_from(const std::optional<std::pair<double, double>>& w,
                                       const SourceLocation& where) {
  if (!w) return std::nullopt;
  if (!(w->second > w->first))
    throw UserError(where, "window: hi must be greater than lo, got (" +
                               std::to_string(w->first) + ", " + std::to_string(w->second) + ")");
  return ValueWindow{w->first, w->second};
}

std::shared_ptr<Volume> volume_from_array(const py::array& array,
                                          const std::array<double, 3>& spacing,
                                          const std::optional<std::pair<double, double>>& window,
                                          const std::string& name) {
  const SourceLocation where{"Volume.from_array", 0, ""};
  const ScalarType type = scalar_type_of(array);
  if (array.ndim() != 3)
    throw py::value_error("voxels must be a 3-D array indexed [z, y, x], got " +
                          std::to_string(array.ndim()) + " dimension(s)");
  if (!(array.flags() & py::array::c_style))
    throw py::value_error("voxels must be C-contiguous (x fastest): pass "
                          "numpy.ascontiguousarray(a)");
  VolumeData data;
  data.info.dims = {array.shape(2), array.shape(1), array.shape(0)};
  data.info.spacing = spacing;
  data.info.type = type;
  data.info.name = name;
  validate_volume_shape(data.info.dims, spacing, where);
  const std::optional<ValueWindow> w = window_from(window, where);
  std::shared_ptr<Volume> volume;
  {
    // The array is referenced by the caller for the whole call; only C++ runs below.
    py::gil_scoped_release release;
    data.bytes = allocate_voxels(data.info.dims, spacing, type, where);
    std::memcpy(data.bytes.data(), array.data(), data.bytes.size());
    check_finite(data, false, where);
    volume = std::make_shared<Volume>(data.info, std::move(data.bytes), w ? &*w : nullptr);
  }
  return volume;
}

void bind_volume_source(py::module_& m) {
  py::class_<VolumeSource, std::shared_ptr<VolumeSource>>(m, "VolumeSource", R"(
A scalar field: dims, spacing and value range, and its window-normalised values.

Datasets that are generated (supernova, beetle) are lazy VolumeSources: their voxels exist only
while bricks are built. Files are read into memory and come back as Volume, whose voxels are a
numpy view. Axes: dims and spacing are (x, y, z); numpy arrays are indexed [z, y, x].)")
      .def_property_readonly(
          "dims", [](const VolumeSource& s) { return s.info().dims; },
          "Voxels per axis (nx, ny, nz).")
      .def_property_readonly(
          "shape", [](const VolumeSource& s) { return numpy_shape(s.info()); },
          "The numpy shape of the voxels, (nz, ny, nx).")
      .def_property_readonly(
          "spacing", [](const VolumeSource& s) { return s.info().spacing; },
          "Distance between voxel centres per axis (x, y, z), in mm.")
      .def_property_readonly(
          "extent_mm", [](const VolumeSource& s) { return s.info().extent_mm(); },
          "World extent of the domain [0, (n-1)*spacing] per axis, in mm.")
      .def_property_readonly(
          "dtype", [](const VolumeSource& s) { return dtype_of(s.info().type); },
          "The voxels' numpy dtype (uint8, uint16, int16 or float32).")
      .def_property_readonly(
          "value_range",
          [](const VolumeSource& s) {
            return std::make_pair(s.info().value_min, s.info().value_max);
          },
          "(smallest, largest) data value present, in data units (e.g. HU).")
      .def_property_readonly(
          "window",
          [](const VolumeSource& s) {
            return std::make_pair(s.info().window.lo, s.info().window.hi);
          },
          "(lo, hi) in data units: the values mapped to 0 and 1 before classification.")
      .def_property_readonly(
          "name", [](const VolumeSource& s) { return s.info().name; }, "For messages.")
      .def_property_readonly(
          "voxel_count", [](const VolumeSource& s) { return s.info().voxel_count(); })
      .def_property_readonly(
          "in_memory", [](const VolumeSource&) { return false; },
          "True for a Volume (stored voxels), False for a lazy generator.")
      .def(
          "normalised",
          [](const VolumeSource& s) {
            const VolumeInfo& info = s.info();
            py::array_t<float> out(std::vector<py::ssize_t>{info.dims[2], info.dims[1],
                                                            info.dims[0]});
            float* data = out.mutable_data();
            {
              py::gil_scoped_release release;
              s.read_normalised(info.voxel_box(), data);
            }
            return out;
          },
          "A new float32 array [z, y, x] of the window-normalised values in [0, 1] (a copy; "
          "for generators this evaluates the whole field).")
      .def(
          "describe",
          [](const VolumeSource& s, int brick_size, const std::string& gradient) {
            return describe_dataset(s, brick_size,
                                    parse_gradient_encoding(gradient, {"describe", 0, "gradient"}));
          },
          py::arg("brick_size") = 32, py::arg("gradient") = "float32",
          "Several lines as `sortlast info` prints: dims, type, spacing, range, bricks and the "
          "memory they need at brick_size (voxels) with gradient ('float32', 'int16', "
          "'octahedral16').")
      .def("__repr__", [](const VolumeSource& s) {
        const VolumeInfo& i = s.info();
        return "<sortlast." + std::string(dynamic_cast<const Volume*>(&s) ? "Volume" : "VolumeSource") +
               " '" + i.name + "' " + dims_string(i.dims) + " " + to_string(i.type) + ">";
      });
}

void bind_volume(py::module_& m) {
  py::class_<Volume, VolumeSource, std::shared_ptr<Volume>>(m, "Volume", R"(
A volume in memory. It owns its voxels (x fastest, then y, then z); `voxels` is a writable numpy
view of them, without a copy, that keeps the Volume alive. The value range and window are the
ones computed when the volume was made: writing voxels does not update them.)")
      .def_static("from_array", &volume_from_array, py::arg("voxels"),
                  py::arg("spacing") = std::array<double, 3>{1, 1, 1},
                  py::arg("window") = py::none(), py::arg("name") = "array",
                  R"(
Makes a Volume from a C-contiguous 3-D numpy array indexed [z, y, x] of dtype uint8, uint16,
int16 or float32 (native byte order; any other dtype is a TypeError, other shapes or layouts a
ValueError). The voxels are copied once into the Volume. spacing: (x, y, z) in mm; window:
(lo, hi) in data units, default the data range. Non-finite float voxels are a UserError.)")
      .def_property_readonly(
          "voxels",
          [](py::object self) {
            Volume& v = self.cast<Volume&>();
            const VolumeInfo& info = v.info();
            const py::ssize_t item = py::ssize_t(scalar_size(info.type));
            const std::vector<py::ssize_t> shape{info.dims[2], info.dims[1], info.dims[0]};
            const std::vector<py::ssize_t> strides{item * info.dims[0] * info.dims[1],
                                                   item * info.dims[0], item};
            return py::array(dtype_of(info.type), shape, strides, v.mutable_bytes(), self);
          },
          "The voxels as a numpy array [z, y, x] sharing the Volume's memory (no copy).")
      .def_property_readonly(
          "buffer_address",
          [](const Volume& v) { return reinterpret_cast<uintptr_t>(v.bytes()); },
          "Address of the first voxel in C++ memory (equals the data pointer of `voxels`).")
      .def_property_readonly(
          "in_memory", [](const Volume&) { return true; })
      .def(
          "value_at",
          [](const Volume& v, int64_t x, int64_t y, int64_t z) {
            const Index3 p{x, y, z};
            if (!v.info().voxel_box().contains(p))
              throw py::index_error("voxel (" + std::to_string(x) + ", " + std::to_string(y) +
                                    ", " + std::to_string(z) + ") outside " +
                                    dims_string(v.info().dims));
            return v.value_at(p);
          },
          py::arg("x"), py::arg("y"), py::arg("z"),
          "The value of voxel (x, y, z), read by C++, in data units.")
      .def(
          "set_window",
          [](Volume& v, double lo, double hi) {
            v.set_window(*window_from(std::make_pair(lo, hi), {"Volume.set_window", 0, ""}));
          },
          py::arg("lo"), py::arg("hi"), "Sets the value window (data units), hi > lo.");
}

void bind_dataset_functions(py::module_& m) {
  m.def(
      "open_dataset",
      [](const std::string& dataset, const py::kwargs& options) {
        const DatasetSpec spec = dataset_from_options(dataset, key_value_strings(options));
        py::gil_scoped_release release;
        return std::shared_ptr<VolumeSource>(open_dataset(spec));
      },
      py::arg("dataset"),
      R"(
Opens a dataset as `sortlast render --dataset` does: a name (head-ct, head-ct-256), a generator
(supernova, beetle) or a file (raw, nrrd, nifti, dat, inv3). Keyword options take the keys of
<dataset> (experiments/README.md), e.g. size=48, seed=1, format="raw", dims=(256, 256, 108),
type="int16", spacing=(1, 1, 1.5) in mm, window=(lo, hi) in data units, resample=(n, n, n);
a tuple is written as its items separated by blanks, a bool as on/off. Returns a Volume for data
read into memory, a VolumeSource for a generator. Bad options raise UserError naming the key.)");

  m.def("dataset_keys", &dataset_keys, "The option keys open_dataset accepts.");
}

}  // namespace

void register_volume(py::module_& m) {
  bind_volume_source(m);
  bind_volume(m);
  bind_dataset_functions(m);
}

}  // namespace sortlast::python
