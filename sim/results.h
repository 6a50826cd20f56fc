// Results of a run: one row per configuration, written as results.csv, results.json and
// results.md in the output directory. Files are written to a temporary name and renamed; an
// existing results directory is refused unless `force` is set.
#pragma once

#include <string>
#include <vector>

#include "kernel/cluster/strategies/algorithms.h"
#include "kernel/render/work_counters.h"
#include "sim/experiment.h"

namespace sortlast::sim {

struct ResultRow {
  // Configuration.
  std::string backend = "simgrid";  // "simgrid" (simulated) or "mpi" (measured, sim/mpi/)
  int nodes = 1;
  int cores_per_node = 1;
  int processors = 1;  // nodes * cores_per_node
  std::string compression;  // the fragments' encoding: "none", "lzo" or "rle"
  // The compositing strategy (compositing@algorithm); radix-k with the factors it used on
  // these nodes, e.g. "radix-k 8x8".
  std::string algorithm = "direct-send";
  // compositing@algorithm="auto": "auto", `algorithm` then names the planner's choice, with
  // its predicted compositing + gather seconds and every candidate's ("label=seconds", ";"
  // between them; kernel/cluster/strategies/algorithms.h, plan_compositing). "" and 0 otherwise.
  std::string planner;
  double planner_predicted_s = 0;
  std::string planner_candidates;
  std::string transport = "float32";  // fragments' pixels: "float32" or "rgba8" (8-bit)
  std::string occlusion;    // "off" or "on"
  std::string propagation = "direct";  // occlusion@propagation: "direct", "relay" or "tree"
  std::string schedule = "visibility";  // occlusion@schedule: "visibility" or "occluder-first"
  std::string transfer_function;
  // The simulator's fidelity level (sim/fidelity.h): "full", "balanced" or "fast"; "measured"
  // for backend "mpi", which models nothing.
  std::string fidelity = "full";
  double step_mm = 0;
  int width = 0, height = 0;
  std::vector<std::pair<std::string, std::string>> labels;
  // Simulated (or, backend "mpi", measured) times, seconds, of the last frame when several are
  // rendered. Measured rows give the median repetition's times, and the spread of its frame
  // time over the `repeats` repetitions (a simulation is one repetition: min = max = frame).
  double frame_time_s = 0;
  int repeats = 1;
  double frame_time_min_s = 0, frame_time_max_s = 0;
  double speedup = 0;  // frame time of 1 processor (same scene) / this frame time; 0 if unknown
  double render_s = 0;             // until the last node finished blending its bricks
  double occlusion_exchange_s = 0; // comm-actor time spent scanning, sending and applying spans
  double compositing_s = 0;        // from the end of rendering to the last tile composited
  double gather_s = 0;             // from the last tile composited to the frame assembled
  // Where the time goes (sim/timeline.h; experiments/README.md, "Timelines"), of the last frame:
  // the slowest node's render time over the mean of the nodes' (1 = balanced), and the phase
  // holding the largest share of the frame's critical path with its seconds on that path, the
  // path's render seconds and its network seconds (fragment and tile transfers). 0 and "" when
  // unknown (backend "mpi").
  double render_imbalance = 0;
  std::string critical_phase;
  double critical_phase_s = 0, critical_render_s = 0, critical_network_s = 0;
  double latency_s = 0, throughput_fps = 0;  // for several frames
  // Of the last frame: seconds from the frame's start until half of the pixels that blends
  // made opaque (in the nodes' own buffers, summed over nodes; a pixel a span made opaque first
  // is not counted) had become opaque; 0 when no blend made a pixel opaque or unknown (backend
  // "mpi"). How early opacity exists to be sent to the nodes behind.
  double opaque_half_s = 0;
  // Traffic and work.
  uint64_t bytes_sent = 0, bytes_received = 0;
  // Spans, summed over nodes (kernel/cluster/span_exchange.h, SpanCounters): pixels and bytes
  // sent (ends of spans included in the bytes), span messages sent (ends included), pixels
  // written into receivers' buffers while they rendered, and the sent pixels that were
  // forwarded (relay and tree).
  uint64_t occlusion_span_pixels = 0, occlusion_span_bytes = 0;
  uint64_t occlusion_span_messages = 0, occlusion_span_pixels_applied = 0;
  uint64_t occlusion_span_pixels_forwarded = 0;
  // Dark spans (render@lod): pixels sent, and flags they set in receivers still rendering.
  uint64_t occlusion_dark_span_pixels = 0, occlusion_dark_span_pixels_applied = 0;
  WorkCounters work;  // summed over nodes
  // Host.
  double host_wall_s = 0;
  double host_peak_mib = 0;
};

// A row holding what `config` is (nodes, compression, transport, occlusion, labels, ...) and the
// frame's step (mm) and size; times, traffic and work left for the backend to fill in.
ResultRow configuration_row(const Configuration& config, double step_mm, int width, int height);
// The planner's columns of a row whose configuration is "auto": `algorithm` becomes the
// choice's label, planner_predicted_s its predicted seconds, planner_candidates every one's.
void set_planner_columns(ResultRow& row, const PlannerChoice& choice);

// Column names in order (the CSV header; JSON keys are the same).
std::vector<std::string> result_columns(const std::vector<ResultRow>& rows);

// Writes results.csv, results.json and results.md into `dir` (created if missing). UserError if
// `dir` already holds results and !force. The Markdown table shows the paper's values (and the
// relative error) next to the simulated ones where `paper` matches a row.
void write_results(const std::string& dir, const Experiment& experiment,
                   const std::vector<ResultRow>& rows, bool force);

// One row as a JSON object holding every field (the journal and the child-to-parent pipe use
// it; it reads back to an identical row), and back. UserError if a field is missing.
std::string row_to_json_text(const ResultRow& row);
ResultRow row_from_json_text(const std::string& text);

// The rows as JSON text: an array of flat objects keyed by result_columns(), the "rows" of
// results.json.
std::string rows_to_json(const std::vector<ResultRow>& rows);

// Checks up front that `dir` may be written (no results there unless force): run before any
// simulation so that a refused run costs nothing.
void check_results_dir(const std::string& dir, bool force);

// Timelines and traces of an earlier run (dir/folder/config-*<extension>) are refused as its
// results are (UserError naming `dir`), and with `force` removed, so that none is left beside
// results it does not belong to.
void clear_config_files(const std::string& dir, const std::string& folder,
                        const std::string& extension, bool force);

}  // namespace sortlast::sim
