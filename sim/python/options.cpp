// Python values as option text, so that keyword arguments go through the same parsers (and
// checks, and messages) as the command line and the XML files.
#include <string>
#include <vector>

#include "sim/python/bindings.h"

namespace sortlast::python {

std::string option_text(py::handle value) {
  if (py::isinstance<py::bool_>(value)) return value.cast<bool>() ? "on" : "off";
  if (py::isinstance<py::str>(value)) return value.cast<std::string>();
  if (py::isinstance<py::int_>(value) || py::isinstance<py::float_>(value))
    return py::repr(value).cast<std::string>();
  if (py::isinstance<py::list>(value) || py::isinstance<py::tuple>(value)) {
    std::string text;
    for (py::handle item : value) text += (text.empty() ? "" : " ") + option_text(item);
    return text;
  }
  // numpy scalars and other numbers: anything that converts to float exactly enough.
  if (py::hasattr(value, "__float__") && !py::hasattr(value, "__len__"))
    return py::repr(py::float_(py::reinterpret_borrow<py::object>(value))).cast<std::string>();
  throw py::type_error("expected a bool, str, number, or a list or tuple of them, got " +
                       py::str(py::type::of(value)).cast<std::string>());
}

std::vector<std::string> key_value_strings(py::handle options) {
  std::vector<std::string> out;
  if (options.is_none()) return out;
  if (py::isinstance<py::dict>(options)) {
    for (auto [key, value] : options.cast<py::dict>())
      out.push_back(py::str(key).cast<std::string>() + "=" + option_text(value));
    return out;
  }
  if (py::isinstance<py::str>(options))
    throw py::type_error("expected a dict or a list of 'key=value' strings, got one str");
  for (py::handle item : options) {
    if (!py::isinstance<py::str>(item))
      throw py::type_error("expected 'key=value' strings, got " +
                           py::str(py::type::of(item)).cast<std::string>());
    out.push_back(item.cast<std::string>());
  }
  return out;
}

}  // namespace sortlast::python
