// Shared pieces of the Python bindings (module `_sortlast`, entry in sim/python/module.cpp).
// Compiled only into the Python module: nothing in the kernel or simulator libraries includes
// this header.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <string>
#include <vector>

#include "kernel/render/image.h"

namespace sortlast::python {

namespace py = pybind11;

// One register function per bound header; module.cpp calls them in this order.
void register_errors(py::module_& m);
void register_volume(py::module_& m);
void register_transfer_function(py::module_& m);
void register_render(py::module_& m);
void register_experiment(py::module_& m);

// A Python value as the text of an option (the command line's and the XML's syntax):
// bool -> on/off, str as is, a number by its repr (exact round trip), a list or tuple as its
// items separated by blanks. TypeError for anything else.
std::string option_text(py::handle value);

// "key=value" strings from None (nothing), a dict {key: value} (values through option_text) or
// an iterable of "key=value" strings. TypeError otherwise.
std::vector<std::string> key_value_strings(py::handle options);

// A frame as a numpy array of shape (height, width, 4), float32 RGBA (premultiplied colour,
// alpha = 1 - transmittance, as in EXR files), without a copy: the pixels are converted in place
// and the array's base is an ImageBuffer that owns them.
py::array frame_to_array(FloatImage image);

}  // namespace sortlast::python
