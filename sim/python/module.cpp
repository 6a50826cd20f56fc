// The Python module `_sortlast`: the bindings of the kernel's types (volume_bindings.cpp,
// transfer_function_bindings.cpp, render_bindings.cpp) and of the simulator's
// (experiment_bindings.cpp). The package `sortlast` (sim/python/sortlast) re-exports it.
#include "sim/python/bindings.h"

PYBIND11_MODULE(_sortlast, m) {
  namespace python = sortlast::python;
  m.doc() = "sortlast: the render kernel and the cluster simulator (see the sortlast package)";
  python::register_errors(m);
  python::register_volume(m);
  python::register_transfer_function(m);
  python::register_render(m);
  python::register_experiment(m);
}
