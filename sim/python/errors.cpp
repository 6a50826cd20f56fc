// Error translation: a UserError (bad input; its message names file:line and field) becomes
// sortlast.UserError, a subclass of ValueError, with the same message; an InternalError (a broken
// invariant, a bug) becomes RuntimeError. Other C++ exceptions keep pybind11's translation.
#include "kernel/util/error.h"
#include "sim/python/bindings.h"

namespace sortlast::python {

void register_errors(py::module_& m) {
  py::register_exception<UserError>(m, "UserError", PyExc_ValueError);
  py::register_exception_translator([](std::exception_ptr error) {
    try {
      if (error) std::rethrow_exception(error);
    } catch (const InternalError& e) {
      PyErr_SetString(PyExc_RuntimeError, e.what());
    }
  });
  // Internal errors cannot be provoked through correct bindings; the tests of the translation
  // raise one here.
  m.def(
      "_raise_internal_error",
      [](const std::string& message) { throw_check_failure(__FILE__, __LINE__, message); },
      py::arg("message"), "Raises an InternalError (for the tests of error translation).");
}

}  // namespace sortlast::python
