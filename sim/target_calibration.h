// Calibrating a target CPU from one measured number (experiments/README.md, "Calibration").
//
// The simulator prices work in reference operations (1 op = 1 ns of one core of the host that
// calibrated the cost model). A platform host's speed, in ops per second, maps that to the
// target CPU. For the paper's CPUs the only numbers used are their single-processor frame times
// (platform property `paper_single_processor_ms`: 2140 ms on one Opteron 252, 1981 ms on one
// Xeon E5345 core, for a 256^3 scene at step 0.5 voxel). With W the reference operations one
// core spends rendering that scene, speed = W / (paper time): one processor of the target then
// takes exactly the paper's time, and every other figure is a prediction.
#pragma once

#include <string>

#include "kernel/render/work_counters.h"
#include "kernel/scene/scene.h"
#include "sim/cost_model.h"

namespace sortlast::sim {

struct SingleProcessorWork {
  WorkCounters work;  // the frame rendered by the kernel alone on one thread
  double ops = 0;     // reference operations for it under the cost model
};

// Renders `scene` with the kernel on one thread and prices it with `cost` (rendering and
// blending only: a single processor sends nothing).
SingleProcessorWork single_processor_work(const SceneSpec& scene, const CostModel& cost);

// The platform file's `paper_single_processor_ms` property (the same on every host that has
// it); UserError naming the file if it is missing, differs between hosts, or is not positive.
double paper_single_processor_ms(const std::string& platform_path);

// The speed in the form SimGrid reads (e.g. "2.5132f" per second), six significant digits
// of Gf.
std::string speed_attribute(double ops_per_s);

// The platform text with every host's and cluster's speed set to `speed` and the calibration
// property set to `calibration`; comments and layout are kept. UserError (naming `path`) if the
// text has no speed attribute.
std::string with_speed(const std::string& text, const std::string& path, const std::string& speed,
                       const std::string& calibration);

}  // namespace sortlast::sim
