// The calibration of the cost model (`sortlast calibrate`): measuring what the kernel's counted
// work costs on this host and fitting the coefficients of sim/cost_model.h. The method is told
// at the top of sim/calibration.cpp. Times are in ns of the calling host; every result is owned
// by the CalibrationResult returned.
#pragma once

#include <array>
#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include "kernel/scene/scene.h"
#include "kernel/render/work_counters.h"
#include "sim/cost_model.h"

namespace sortlast::sim {


struct CalibrationOptions {
  std::vector<SceneSpec> scenes;  // as loaded; the image size below replaces theirs
  // Scenes in no fit: only their whole frames are timed, at their own step, and priced by the
  // fitted model, to show how it does on work it was not fitted to. Names must differ from the
  // calibration scenes'.
  std::vector<SceneSpec> held_out;
  int width = 512, height = 384;  // image size of every calibration frame, pixels
  // Variations of each scene that decorrelate the counters: every step (in the scene's step
  // unit) x shading on/off x empty-space skipping on/off, each against an empty shared buffer
  // and against a partly opaque one (rays skipped); and per step one fully opaque buffer.
  std::vector<double> steps = {0.25, 0.5, 1.0};
  bool vary_shading = true;
  bool vary_shading_skip = true;  // also shade every segment (shading skip off)
  bool vary_empty_skip = true;
  bool partly_opaque = true;
  bool fully_opaque = true;  // plus, once per step, a fully opaque buffer (every ray skipped)
  // Plus, per step, nearest-neighbour interpolation against the empty buffer (the scene's own
  // settings, shading off, every segment shaded) and its whole frames: the rows of the nearest
  // coefficients (CostModel::per_nearest_segment, per_nearest_shaded_segment).
  bool vary_interpolation = true;
  // Plus, per step, post-classification against the empty buffer (the scene's own settings,
  // shading off, empty skipping toggled) and its whole frames, from a renderer of its own (its
  // tables and empty-space maps): the rows of CostModel::per_post_segment and
  // per_post_visible_segment.
  bool vary_classification = true;
  int repeats = 5;  // passes over each variant's bricks (and micro-benchmark repetitions)
  // Render threads of the oversubscription frames (0: none); see CalibrationResult.
  int oversubscribed_threads = 0;
  // One line per pass over every scene and step, then one per step timed; may be empty.
  std::function<void(const std::string&)> progress;
};

// One measured row of the render fit: a brick rendered (pixels_blended == 0) or a brick's
// private buffer blended (only pixels_blended set), with its minimum time over the passes.
struct CalibrationRow {
  size_t variant = 0;  // index into CalibrationResult::variants
  WorkCounters counters;
  double ns = 0;       // measured, nanoseconds
  double predicted_ns = 0;  // by the fitted model
};

// Measured against predicted totals over a set of rows.
struct FitSummary {
  std::string label;
  size_t rows = 0;
  double measured_ns = 0, predicted_ns = 0;
  double relative_error() const {
    return measured_ns > 0 ? (predicted_ns - measured_ns) / measured_ns : 0.0;
  }
};

// A communication-side micro-benchmark: `units` of work (pixels or bytes) took `ns` in all
// (the sum over fragments of the minimum over repetitions).
struct MicroBenchmark {
  std::string name;         // what was timed, e.g. "encode_fragment(Lzo)"
  std::string coefficient;  // the CostModel field it sets, or empty (reported only)
  std::string unit;         // "pixel", "byte", ...
  double units = 0, ns = 0;
  double ns_per_unit() const { return units > 0 ? ns / units : 0.0; }
};

// Whole frames of one scene at one step on `threads` render threads (render_node against an
// empty shared buffer, the scene's own settings), timed `rows` times: the measured price is the
// least core time (the process's CPU time over render_node, i.e. every render thread's busy
// time, which is what the simulator charges to the node's cores; a thread waiting for the lock
// or for work costs none), against CostModel::render_ops of that frame's counters.
struct FrameCheck {
  FitSummary fit;          // label: the scene's
  int threads = 1;
  double step = 0;         // in the scene's step unit
  double wall_ns = 0;      // wall time of that frame, for reference
  WorkCounters counters;   // of that frame
  // The same bricks and blends timed one by one (the brick rows of the variant with the scene's
  // own settings and an empty buffer, at this step), or -1 where there is no such variant.
  double bricks_alone_ns = -1;
};

// per_brick_in_frame and the frame rows of the render fit (CalibrationResult::frame_rows).
struct FrameTermFit {
  size_t rows = 0;            // frame rows
  size_t measured_rows = 0;   // of those, with their bricks timed alone (bricks_alone_ns)
  double excess_ns = 0;       // sum over those of core time - bricks_alone_ns
  double weight = 0;          // of a frame row against a brick row (frame_row_weight)
};

struct CalibrationResult {
  CostModel model;  // source left empty: the caller knows the command
  std::vector<CalibrationRow> rows;
  std::vector<FitSummary> variants;  // one per scene variant (label: scene, step, switches)
  std::vector<FitSummary> scenes;    // one per scene, over all its variants
  FitSummary total;
  std::array<double, kRenderCoefficients> unconstrained{};  // least squares without x >= 0
  std::array<bool, kRenderCoefficients> at_bound{};          // held at 0 by NNLS
  double brick_rms_ns = 0;       // RMS of predicted - measured over brick (render) rows
  double brick_mean_ns = 0;      // mean measured time of a brick row
  double blend_rms_ns = 0;       // the same over blend rows
  std::vector<MicroBenchmark> micro;
  double lzo_size_ratio = 0;  // bytes sent with LZO / raw bytes, over the benchmark fragments
  // Frames of the calibration scenes at the calibration steps other than the one nearest each
  // scene's own (1 and 2 threads): the frame rows of the render fit.
  std::vector<FrameCheck> frame_rows;
  FrameTermFit frame_term;
  // The whole-frame check, 1 and 2 threads each: frames, each calibration scene at the step
  // nearest its own (in no fit); held_out_frames, each held-out scene at its own step.
  std::vector<FrameCheck> frames, held_out_frames;
  // Calibration scenes at the check's step on more render threads than the host has cores
  // (CalibrationOptions::oversubscribed_threads), in no fit: whether a term for that is needed.
  std::vector<FrameCheck> oversubscribed;
};

// Measures on the calling thread (single-threaded, steady_clock) and fits. Throws UserError for
// bad scenes or options. Takes seconds to minutes, depending on the scenes.
CalibrationResult calibrate(const CalibrationOptions& options);

// Fills rows' predicted_ns and the summaries from `model` (what calibrate() does after the fit).
void summarize_fit(const CostModel& model, CalibrationResult& result);

// "Intel(R) Xeon(R) ..." from /proc/cpuinfo, or "unknown CPU".
std::string host_cpu_model();

}  // namespace sortlast::sim
