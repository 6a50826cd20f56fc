// Experiments and runs (sim/experiment.h, sim/runner.h). run_experiment forks one child process
// per configuration as `sortlast run` does; the parent waits without the GIL and takes it back
// only to report progress (and to notice Ctrl-C: KeyboardInterrupt stops the run, the journal
// keeps what finished, so it can be resumed).
#include <pybind11/functional.h>
#include <pybind11/stl.h>

#include <memory>
#include <string>
#include <vector>

#include "sim/experiment.h"
#include "sim/platform.h"
#include "sim/python/bindings.h"
#include "sim/results.h"
#include "sim/runner.h"

namespace sortlast::python {

namespace {

using sim::Configuration;
using sim::Experiment;

py::object parse_json(const std::string& text) {
  return py::module_::import("json").attr("loads")(text);
}

py::list paper_values(const Experiment& x) {
  py::list out;
  for (const sim::PaperValue& v : x.paper) {
    py::dict d;
    d["source"] = v.source;
    d["quantity"] = v.quantity;
    d["value"] = v.value;
    d["match"] = v.match;
    out.append(d);
  }
  return out;
}

py::dict progress_dict(const sim::RunProgress& p) {
  py::dict d;
  d["done"] = p.done;
  d["total"] = p.total;
  d["index"] = p.index;
  d["from_journal"] = p.from_journal;
  d["elapsed_s"] = p.elapsed_s;
  d["remaining_s"] = p.remaining_s < 0 ? py::object(py::none()) : py::object(py::float_(p.remaining_s));
  d["row"] = p.row ? parse_json(sim::rows_to_json({*p.row}))[py::int_(0)] : py::object(py::none());
  return d;
}

py::list run(const Experiment& experiment, const std::string& out_dir, int jobs, bool resume,
             bool images, const std::vector<size_t>& image_configs, bool timeline, bool force,
             const std::vector<std::string>& engine_args, const py::object& progress,
             bool keep_scene) {
  sim::RunSettings settings;
  settings.keep_scene = keep_scene;
  settings.out_dir = out_dir;
  settings.engine_args = engine_args;
  settings.images = images;
  settings.image_configs = image_configs;
  settings.timeline = timeline;
  settings.force = force;
  settings.resume = resume;
  settings.jobs = jobs;
  // Called by the parent between simulations, never in a child.
  const sim::ProgressCallback report = [&progress](const sim::RunProgress& p) {
    py::gil_scoped_acquire gil;
    if (PyErr_CheckSignals() != 0) throw py::error_already_set();
    if (!progress.is_none()) progress(progress_dict(p));
  };
  std::vector<sim::ResultRow> rows;
  try {
    py::gil_scoped_release release;
    rows = sim::run_experiment(experiment, settings, report);
  } catch (const UserError&) {
    // Ctrl-C reaches the children too (SimGrid exits on it), and their deaths fail the run:
    // report the interrupt rather than the deaths.
    if (PyErr_CheckSignals() != 0) throw py::error_already_set();
    throw;
  }
  return parse_json(sim::rows_to_json(rows));
}

void bind_configuration(py::module_& m) {
  py::class_<Configuration>(m, "Configuration",
                            "One combination of an experiment's sweep (read only).")
      .def_readonly("labels", &Configuration::labels,
                    "The sweep's values for this configuration: [(label, value), ...].")
      .def_property_readonly("nodes", [](const Configuration& c) { return c.cluster.nodes; })
      .def_property_readonly("cores_per_node",
                             [](const Configuration& c) { return c.cluster.cores_per_node; })
      .def_property_readonly("platform", [](const Configuration& c) { return c.cluster.platform; })
      .def_property_readonly("network",
                             [](const Configuration& c) { return to_string(c.cluster.network); })
      .def_property_readonly("compression", [](const Configuration& c) {
        return std::string(c.compositing.lzo ? "lzo" : c.compositing.rle ? "rle" : "none");
      })
      .def_property_readonly("algorithm",
                             [](const Configuration& c) { return c.compositing.algorithm; })
      .def_property_readonly("radix_k",
                             [](const Configuration& c) { return c.compositing.radix_k; })
      .def_property_readonly("transport", [](const Configuration& c) {
        return std::string(to_string(c.compositing.pixels));
      })
      .def_property_readonly("occlusion", [](const Configuration& c) {
        return std::string(c.occlusion.enabled ? "on" : "off");
      })
      .def_property_readonly("fidelity", [](const Configuration& c) {
        return sim::to_string(c.fidelity);
      }, "The simulator's fidelity level: 'full', 'balanced' or 'fast' (<simulation fidelity>).")
      .def_property_readonly("propagation", [](const Configuration& c) {
        return std::string(to_string(c.occlusion.propagation));
      })
      .def_property_readonly("schedule", [](const Configuration& c) {
        return std::string(to_string(c.occlusion.schedule));
      }, "The order nodes take their bricks in: 'visibility', 'occluder-first' or "
         "'occluder-first-behind' (<occlusion schedule>).")
      .def_readonly("transfer_function", &Configuration::transfer_function_name)
      .def_property_readonly("dataset", [](const Configuration& c) { return c.scene.dataset.label(); })
      .def_property_readonly("size", [](const Configuration& c) {
        return std::make_pair(c.scene.width, c.scene.height);
      }, "(width, height) in pixels.")
      .def("__repr__", [](const Configuration& c) {
        std::string text = "<sortlast.Configuration";
        for (const auto& [label, value] : c.labels) text += " " + label + "=" + value;
        return text + ">";
      });
}

void bind_experiment(py::module_& m) {
  py::class_<Experiment, std::shared_ptr<Experiment>>(m, "Experiment",
                                                      "A loaded, validated experiment file.")
      .def_readonly("name", &Experiment::name)
      .def_readonly("path", &Experiment::path)
      .def_readonly("overrides", &Experiment::overrides, "The 'key=value' overrides applied.")
      .def_readonly("cost_model", &Experiment::cost_model,
                    "The cost model file, or None for the built-in defaults.")
      .def_readonly("configurations", &Experiment::configurations,
                    "The configurations, in sweep order (a copy).")
      .def_property_readonly("paper", &paper_values,
                             "The paper's values: [{source, quantity, value, match}, ...].")
      .def("__len__", [](const Experiment& x) { return x.configurations.size(); })
      .def("__repr__", [](const Experiment& x) {
        return "<sortlast.Experiment '" + x.name + "': " +
               std::to_string(x.configurations.size()) + " configuration(s)>";
      });
}

// Where a run writing into `out_dir` puts configuration `index`'s file (sim::image_stem,
// sim::timeline_file): of the run's settings, only the folder matters to it.
template <std::string (*where)(const sim::RunSettings&, size_t)>
std::string in_out_dir(const std::string& out_dir, size_t index) {
  sim::RunSettings settings;
  settings.out_dir = out_dir;
  return where(settings, index);
}

void bind_experiment_functions(py::module_& m) {
  m.def(
      "load_experiment",
      [](const std::string& path, py::handle overrides) {
        const std::vector<std::string> sets = key_value_strings(overrides);
        py::gil_scoped_release release;
        return std::make_shared<Experiment>(sim::load_experiment(path, sets));
      },
      py::arg("path"), py::arg("overrides") = py::none(), R"(
Loads and validates an experiment file (experiments/README.md), expanding its sweep.
overrides: as `sortlast run --set`, a dict {"cluster@nodes": 8, "occlusion@enabled": True} or a
list of "key=value" strings; an override of a swept key replaces that sweep dimension. Errors
raise UserError naming file:line and the field.)");

  m.def("_run_experiment", &run, py::arg("experiment"), py::arg("out_dir"), py::arg("jobs"),
        py::arg("resume"), py::arg("images"), py::arg("image_configs"), py::arg("timeline"),
        py::arg("force"),
        py::arg("engine_args"),
        py::arg("progress"), py::arg("keep_scene"),
        "The simulator's run_experiment; use sortlast.run_experiment. Returns the rows of "
        "results.json as a list of dicts.");
  m.def("release_kept_scene", &sim::release_kept_scene,
        "Frees the bricks that a run_experiment(..., keep_scene=True) kept, if any.");
  m.def("_scene_builds", &sim::scene_builds, "Scenes this process has built (for tests).");
  m.def("_scene_kept", &sim::scene_kept, "Whether a scene is kept now (for tests).");
  m.def("_image_stem", &in_out_dir<sim::image_stem>, py::arg("out_dir"), py::arg("index"),
        "Where a run with images writes configuration `index`'s final frame (+ .exr / .png).");
  m.def("_timeline_file", &in_out_dir<sim::timeline_file>, py::arg("out_dir"), py::arg("index"),
        "Where a run with timeline writes configuration `index`'s phase intervals (CSV).");
}

}  // namespace

void register_experiment(py::module_& m) {
  bind_configuration(m);
  bind_experiment(m);
  bind_experiment_functions(m);
}

}  // namespace sortlast::python
