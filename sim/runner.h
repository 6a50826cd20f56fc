// Running an experiment: every configuration simulated in its own forked child process
// (SimGrid allows one Engine per process), up to `jobs` at once, with a journal that lets an
// interrupted run resume without redoing or losing a finished configuration.
//
// Bricks are built once per scene in the parent and shared copy-on-write with the children;
// each child sends its results row back through a pipe. The speedup's reference is the same
// scene on one processor without compression or occlusion, simulated once per scene.
//
// Journal: `out_dir/journal.jsonl`, one JSON object per line, appended and flushed as each
// simulation finishes: a header naming the experiment and a fingerprint of its configurations,
// then {"index": i, "row": ...} per configuration and {"baseline": key, "frame_time_s": t} per
// reference. A torn last line (the process killed while writing it) is ignored. Once the results
// files (a shard's shard.json, sim/shard.h) are in place the journal is removed.
#pragma once

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "kernel/data/dataset.h"
#include "kernel/render/renderer.h"
#include "sim/experiment.h"
#include "sim/results.h"
#include "sim/shard.h"

namespace sortlast::sim {

struct RunSettings {
  std::string out_dir;  // results directory (results.csv/json/md, journal, images); "" = none
  std::vector<std::string> engine_args;  // SimGrid options, e.g. "--cfg=network/TCP-gamma:0"
  bool images = false;  // write each configuration's final frame to out_dir/images (EXR + PNG)
  // With images: only these configurations' frames (indices in sweep order); empty = every one.
  std::vector<size_t> image_configs;
  bool timeline = false;  // write each configuration's phase intervals to out_dir/timelines
  bool trace = false;  // write each configuration's Paje trace (sim/paje_trace.h) to out_dir/traces
  bool force = false;   // overwrite results already in out_dir (and discard a journal)
  bool resume = false;  // continue the run whose journal is in out_dir
  int jobs = 1;         // child processes simulating at once, >= 1
  // Only this slice of the sweep (sim/shard.h); out_dir then receives shard.json instead of
  // the results files. Unset = every configuration.
  std::optional<Shard> shard;
  // Keep each finished scene, when its dataset is a generator's, for the run's next scene or the
  // next run in this process: one of the same scene takes it, one of the same resident bricks
  // (other render parameters: termination, threshold, shading) renders on its bricks, any
  // other drops it before building (experiments/bands.py runs one experiment per uncertain
  // parameter, most of them on the same bricks). One scene at most is kept;
  // release_kept_scene() drops it at once. A file's scene is never kept (the file could change
  // between runs).
  bool keep_scene = false;
};

// Drops the scene a run with RunSettings::keep_scene kept, if any.
void release_kept_scene();
// Scenes whose bricks this process has built (prepare_scene calls), and whether one is kept
// now: what the tests of keep_scene observe.
size_t scene_builds();
bool scene_kept();

struct RunProgress {
  // Configurations finished (including resumed ones) / all (of the shard, with one).
  size_t done = 0, total = 0;
  size_t index = 0;            // the configuration just finished
  bool from_journal = false;   // it was finished by an earlier, interrupted run
  double elapsed_s = 0;        // host seconds since this run started
  double remaining_s = -1;     // estimate from this run's pace; -1 while unknown
  const ResultRow* row = nullptr;
};
using ProgressCallback = std::function<void(const RunProgress&)>;

// The dataset and the Renderer (bricks, tables) of a configuration's scene. The source is kept
// for its VolumeInfo (camera paths).
struct PreparedScene {
  std::unique_ptr<VolumeSource> source;
  std::unique_ptr<Renderer> renderer;
};
PreparedScene prepare_scene(const Configuration& config);
// Everything a configuration's Renderer is built from: configurations of equal keys can render
// on one PreparedScene (a sweep over compression or occlusion only, for one).
std::string scene_key_of(const Configuration& config);
// config's scene on the resident bricks of `bricks`, built for a configuration of the same
// bricks (the same dataset, brick size, ghost, classification and gradient encoding, and a
// classification table transparent where config's is: sim/runner.cpp, layout_key, and
// kernel/render/renderer.h, bricks_transparency_key) and other render parameters.
PreparedScene prepare_scene_on(const Configuration& config, PreparedScene bricks);

// The final frame of configuration `index` when settings.images is set.
std::string image_stem(const RunSettings& settings, size_t index);  // + ".exr" / ".png"

// Where a run with settings.trace writes configuration `index`'s Paje trace (sim/paje_trace.h:
// per node and actor, the categories render, span_exchange, compositing and gather),
// out_dir/traces/config-<index>.trace.
std::string trace_file(const RunSettings& settings, size_t index);

// Where a run with settings.timeline writes configuration `index`'s phase intervals
// (sim/timeline.h; out_dir/timelines/config-<index>.csv).
std::string timeline_file(const RunSettings& settings, size_t index);

// The SimGrid options a simulation process runs with, given the user's --cfg: the actors'
// stacks without guard pages and mapped one by one, unless the user's options set their size
// or guard (sim/README.md, "Actor stacks"). Sets the process's allocator for it.
std::vector<std::string> child_engine_args(const std::vector<std::string>& user_args);

// Simulates every configuration of `experiment` (or of settings.shard) and, when
// settings.out_dir is set, writes the results files (or shard.json) there. Returns the rows in
// configuration order (the shard's only). UserError on bad settings, a
// refused output directory (checked before any simulation), a journal from another experiment,
// or a failed configuration (finished ones stay in the journal).
std::vector<ResultRow> run_experiment(const Experiment& experiment, const RunSettings& settings,
                                      const ProgressCallback& progress = {});

}  // namespace sortlast::sim
