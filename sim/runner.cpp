#include "sim/runner.h"

#include <fcntl.h>
#include <poll.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <optional>
#include <set>
#include <type_traits>

#include "kernel/cluster/decomposition.h"
#include "kernel/data/dataset.h"
#include "kernel/util/error.h"
#include "kernel/util/host.h"
#include "kernel/render/image.h"
#include "kernel/render/renderer.h"
#include "kernel/scene/scene_overrides.h"
#include "sim/child_process.h"
#include "sim/cost_model.h"
#include "sim/simulation.h"
#include "sim/paje_trace.h"
#include "sim/timeline.h"

namespace sortlast::sim {

namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

// A key of values written exactly: floats in hexadecimal (two values that differ in the last bit
// give different keys), strings and integers as they are, arrays element by element, an empty
// optional as "-".
class KeyBuilder {
 public:
  template <class... T>
  KeyBuilder& add(const T&... parts) {
    (one(parts), ...);
    return *this;
  }
  const std::string& str() const { return key_; }

 private:
  template <class V>
  void one(const V& v) {
    if constexpr (std::is_floating_point_v<V>) {
      char buf[64];
      std::snprintf(buf, sizeof buf, "%a|", double(v));
      key_ += buf;
    } else if constexpr (std::is_convertible_v<V, std::string>) {
      key_ += std::string(v) + "|";
    } else if constexpr (requires { v.has_value(); }) {
      v ? one(*v) : one("-");
    } else if constexpr (requires { v.size(); v[0]; }) {
      for (const auto& e : v) one(e);
    } else {
      key_ += std::to_string(v) + "|";
    }
  }
  std::string key_;
};

// Every field of a dataset that changes the volume it gives: a sweep over dataset@size (or any
// other option) gives each configuration its own bricks.
void add_dataset(KeyBuilder& key, const DatasetSpec& d) {
  key.add(int(d.kind), d.name, d.file, d.generator, d.format, d.dims,
          d.type ? int(*d.type) : -1, int(d.big_endian), d.header_bytes, d.size, d.seed,
          d.octaves, d.fill, d.spacing, d.resample, int(d.allow_nonfinite));
  d.window ? key.add(d.window->lo, d.window->hi) : key.add("-");
}

// Everything the Renderer is built from: configurations with equal keys share its bricks and
// tables (and a one-processor reference).
std::string scene_key(const Configuration& c) {
  KeyBuilder key;
  const SceneSpec& s = c.scene;
  const RenderParams& p = s.renderer.params;
  add_dataset(key, s.dataset);
  key.add(c.transfer_function_name, s.step, int(s.step_unit), s.renderer.brick_size,
          s.renderer.ghost, int(s.renderer.bricks), int(p.interpolation), int(p.classification), p.table_size,
          int(p.shading.enabled), p.shading.ambient, p.shading.diffuse, p.shading.specular,
          p.shading.power, int(p.shading.normalisation), int(p.shading_skip),
          int(p.empty_skip), int(p.skip_opaque),
          int(p.termination), p.opacity_threshold,
          s.transfer_function.per_sample() ? -1.0 : s.transfer_function.unit_length_mm(),
          int(p.marcher), int(p.gradient), int(p.lod), p.lod_factor, p.lod_levels);
  for (const TfPoint& pt : s.transfer_function.points()) key.add(pt.value, pt.r, pt.g, pt.b, pt.a);
  return key.str();
}

// What resident bricks are built from besides the transfer function and the step: the dataset,
// the layout, the storage and the gradient encoding. Configurations of an equal layout key and
// an equal bricks_transparency_key (kernel/render/renderer.h) have equal bricks, so a scene may
// render on another's with its own tables and render parameters.
std::string layout_key(const Configuration& c) {
  KeyBuilder key;
  const SceneSpec& s = c.scene;
  add_dataset(key, s.dataset);
  key.add(bricks_layout_key(s.renderer));
  return key.str();
}

// The labels that baseline_of() makes equal: every other sweep value (a camera, an image size, a
// platform) changes the one-processor frame, so it belongs to the reference's key.
bool reference_ignores(const std::string& label) {
  return label == "nodes" || label == "cores_per_node" || label == "compression" ||
         label == "occlusion" || label == "propagation";
}

// Configurations with equal keys share one simulated one-processor reference: the scene key
// (the bricks) and the configuration's other sweep values. Within one experiment the sweep
// values are all that configurations differ by.
std::string reference_key(const Configuration& c) {
  // A reference simulated at one level is no reference for another's rows.
  std::string key = scene_key(c) + "\nfidelity=" + to_string(c.fidelity);
  for (const auto& [label, value] : c.labels)
    if (!reference_ignores(label)) key += "\n" + label + "=" + value;
  return key;
}

// The speedup's reference for `c`: one processor, no compression, no occlusion.
Configuration baseline_of(const Configuration& c) {
  Configuration base = c;
  base.cluster.nodes = 1;
  base.cluster.cores_per_node = 1;
  base.compositing.lzo = false;
  base.occlusion.enabled = false;
  base.occlusion.propagation = kDefaultPropagation;
  return base;
}

// FNV-1a: a hash that is the same in every build, so a journal outlives a rebuild.
uint64_t fnv1a(const std::string& text, uint64_t h = 1469598103934665603ull) {
  for (const char ch : text) h = (h ^ uint8_t(ch)) * 1099511628211ull;
  return h;
}

std::string fingerprint(const Experiment& x, const RunSettings& s) {
  uint64_t h = fnv1a(x.fingerprint_text);
  for (const std::string& o : x.overrides) h = fnv1a("\n--set " + o, h);
  for (const std::string& a : s.engine_args) h = fnv1a("\n" + a, h);
  // A journal's rows of a run with timelines have theirs on disk; one without has none.
  if (s.timeline) h = fnv1a("\n--timeline", h);
  if (s.trace) h = fnv1a("\n--trace", h);
  h = fnv1a("\nconfigurations " + std::to_string(x.configurations.size()), h);
  char buf[32];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

// A shard's journal is its own: resuming it as another slice would mix two slices' rows. (The
// shard file keeps fingerprint(), which every shard of one sweep shares.)
std::string journal_fingerprint(const Experiment& x, const RunSettings& s) {
  return s.shard ? fingerprint(x, s) + " shard " + s.shard->id() : fingerprint(x, s);
}

// One simulation to run: a configuration (index) or a scene's one-processor reference.
struct Task {
  bool baseline = false;
  size_t index = 0;       // configuration index (for a baseline: its first configuration)
  std::string key;        // scene key
  std::string reference;  // reference key
};

// What the journal of an earlier run holds.
struct JournalState {
  std::map<size_t, ResultRow> rows;
  std::map<std::string, double> baselines;
};

class Journal {
 public:
  static fs::path path_in(const std::string& dir) { return fs::path(dir) / "journal.jsonl"; }

  // Reads an existing journal; UserError if it belongs to another experiment or settings.
  static JournalState read(const fs::path& path, const std::string& fingerprint) {
    JournalState state;
    std::ifstream in(path);
    std::string line;
    size_t number = 0;
    while (std::getline(in, line)) {
      ++number;
      json j;
      try {
        j = json::parse(line);
      } catch (const json::exception&) {
        if (in.peek() == EOF) break;  // a torn last line: the run was killed while writing it
        throw UserError(SourceLocation{path.string(), int(number), ""},
                        "unreadable journal line; remove the journal to start over");
      }
      if (number == 1) {
        if (!j.contains("fingerprint") || j.at("fingerprint") != fingerprint)
          throw UserError(SourceLocation{path.string(), 1, ""},
                          "this journal belongs to another experiment, other --set values, "
                          "other --cfg options, another --shard or a run with(out) --timeline; "
                          "use another --out or --force to start over");
      } else if (j.contains("baseline")) {
        state.baselines[j.at("baseline").get<std::string>()] = j.at("frame_time_s").get<double>();
      } else {
        state.rows[j.at("index").get<size_t>()] = row_from_json_text(j.at("row").dump());
      }
    }
    return state;
  }

  Journal(const fs::path& path, const Experiment& x, const std::string& fingerprint, bool append)
      : path_(path) {
    file_ = std::fopen(path.c_str(), append ? "a" : "w");
    if (!file_) throw UserError(SourceLocation{path.string(), 0, ""}, "cannot write the journal");
    if (!append) write(json{{"experiment", x.path}, {"fingerprint", fingerprint}}.dump());
  }
  Journal(const Journal&) = delete;
  Journal& operator=(const Journal&) = delete;
  ~Journal() {
    if (file_) std::fclose(file_);
  }

  void add_row(size_t index, const ResultRow& row) {
    write("{\"index\":" + std::to_string(index) + ",\"row\":" + row_to_json_text(row) + "}");
  }
  void add_baseline(const std::string& key, double frame_time_s) {
    write(json{{"baseline", key}, {"frame_time_s", frame_time_s}}.dump(
        -1, ' ', false, json::error_handler_t::replace));
  }
  // Called once the results files are in place.
  void remove() {
    if (file_) std::fclose(file_);
    file_ = nullptr;
    std::error_code ec;
    fs::remove(path_, ec);
  }

 private:
  // A line is complete on disk before the next simulation's result is accepted.
  void write(const std::string& line) {
    const std::string text = line + "\n";
    if (std::fwrite(text.data(), 1, text.size(), file_) != text.size() || std::fflush(file_) != 0)
      throw UserError(SourceLocation{path_.string(), 0, ""}, "cannot append to the journal");
    ::fsync(::fileno(file_));
  }

  fs::path path_;
  std::FILE* file_ = nullptr;
};

// What a configuration's child writes besides its row ("" = nothing).
struct ChildFiles {
  std::string image_stem;
  std::string timeline;
  std::string trace;
  size_t index = 0;  // the configuration, for the timeline's config column
};

}  // namespace

// SimGrid's options in a simulation process: the actors' stacks without guard pages, each
// mapped on its own (map_blocks_from), unless the user's --cfg sets the stacks' size or guard.
// A guard page costs two mprotect calls per actor, each splitting the heap's mapping: 4.2 % of
// a 1024-node frame's host time (3 074 actors). Without one, a stack on the heap would have
// calloc write zeros over part of the heap's top pad, 77 000 page faults more at 1024 nodes; a
// mapped one comes zeroed
// (sim/README.md, "Actor stacks"). SimGrid's stacks are 8 MiB (contexts/stack-size).
std::vector<std::string> child_engine_args(const std::vector<std::string>& user_args) {
  constexpr size_t kStackBytes = size_t(8) << 20;
  const bool user_stacks = std::any_of(user_args.begin(), user_args.end(), [](const auto& a) {
    return a.find("contexts/stack") != std::string::npos ||
           a.find("contexts/guard") != std::string::npos;
  });
  if (user_stacks || !map_blocks_from(kStackBytes)) return user_args;
  std::vector<std::string> args{"--cfg=contexts/guard-size:0"};
  args.insert(args.end(), user_args.begin(), user_args.end());
  return args;
}

namespace {

// The child's work: simulate, optionally write the frame, the timeline and the trace, return
// the row as JSON text. The files are in place before the row is returned, hence before the
// journal has it.
std::string simulate_here(const Configuration& config, const PreparedScene& scene,
                          const CostModel& cost, const RunSettings& settings,
                          const ChildFiles& files) {
  const std::string& stem = files.image_stem;
  const auto t0 = Clock::now();
  SimulationOutput out = simulate(config, *scene.renderer,
                                  camera_path(config, scene.source->info()), cost,
                                  child_engine_args(settings.engine_args));
  out.row.host_wall_s = std::chrono::duration<double>(Clock::now() - t0).count();
  out.row.host_peak_mib = double(peak_resident_bytes()) / (1 << 20);
  if (!stem.empty()) {
    // Both replace their file atomically (kernel/image.h).
    write_exr(out.composited, stem + ".exr");
    write_png(out.frame, stem + ".png");
  }
  if (!files.timeline.empty()) write_timeline_csv(files.timeline, files.index, out.timeline);
  if (!files.trace.empty()) write_paje_trace(files.trace, out.timeline);
  return row_to_json_text(out.row);
}

// A simulation running in a child process.
struct Child {
  pid_t pid = -1;
  int fd = -1;
  Task task;
  std::string text;  // what the child wrote so far
};

Child start_child(const Task& task, const Configuration& config, const PreparedScene& scene,
                  const CostModel& cost, const RunSettings& settings, const ChildFiles& files) {
  const ChildProcess p = start_child_process(
      [&](int fd) {
        int status = 0;
        std::string text;
        try {
          text = simulate_here(config, scene, cost, settings, files);
        } catch (const std::exception& e) {
          text = json{{"error", e.what()}}.dump(-1, ' ', false, json::error_handler_t::replace);
          status = 2;
        }
        write_all(fd, text);
        return status;
      },
      false, "a simulation process");
  fcntl(p.fd, F_SETFL, fcntl(p.fd, F_GETFL) | O_NONBLOCK);
  return Child{p.pid, p.fd, task, {}};
}

// Waits for the child and turns its text into a row; UserError with the child's message.
ResultRow finish_child(Child& c) {
  close(c.fd);
  const int status = wait_for_child(c.pid);
  if (c.text.empty()) {
    const std::string why = WIFSIGNALED(status)
                                ? "signal " + std::to_string(WTERMSIG(status))
                                : "exit status " + std::to_string(WEXITSTATUS(status));
    throw UserError("the simulation process of configuration " + std::to_string(c.task.index) +
                    " died (" + why + ")");
  }
  const json j = json::parse(c.text, nullptr, false);
  if (!j.is_discarded() && j.is_object() && j.contains("error"))
    throw UserError(j.at("error").get<std::string>());
  return row_from_json_text(c.text);
}

// Every configuration's node count fits its scene's brick grid (one brick at least per node),
// checked before anything runs: otherwise a run would stop at the first configuration that does
// not fit, after simulating the ones before it. Each dataset is opened once here (a generator
// only describes its size; a file is read) and released, with the configuration's brick storage:
// opened as resident, a volume too large for memory would be refused although streamed bricks
// render it.
void check_node_counts(const std::vector<Configuration>& configurations) {
  std::map<std::string, size_t> widest;  // dataset and brick grid -> configuration of most nodes
  for (size_t i = 0; i < configurations.size(); ++i) {
    const Configuration& c = configurations[i];
    KeyBuilder key;
    add_dataset(key, c.scene.dataset);
    key.add(c.scene.renderer.brick_size, c.scene.renderer.ghost);
    const auto [it, fresh] = widest.emplace(key.str(), i);
    if (!fresh && c.cluster.nodes > configurations[it->second].cluster.nodes) it->second = i;
  }
  for (const auto& [key, i] : widest) {
    const Configuration& c = configurations[i];
    const BrickLayout layout(open_dataset(c.scene.dataset, c.scene.renderer.bricks)->info().dims,
                             c.scene.renderer.brick_size, c.scene.renderer.ghost);
    // UserError if it does not fit.
    Decomposition(layout, c.cluster.nodes, c.cluster.where, c.cluster.split_order);
  }
}

// The SimGrid options tried in a child process first, with its messages captured: a bad one
// is a UserError naming --cfg instead of a dead simulation process.
void check_engine_args(const std::vector<std::string>& engine_args) {
  if (engine_args.empty()) return;
  const ChildProcess p = start_child_process(
      [&](int) {
        try {
          probe_engine_args(engine_args);
        } catch (const std::exception& e) {
          std::fprintf(stderr, "%s\n", e.what());
          return 1;
        }
        return 0;
      },
      true, "a process to check the SimGrid options");
  std::string text;
  read_available(p.fd, text);  // blocking: until the child exits
  close(p.fd);
  const int status = wait_for_child(p.pid);
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) return;
  std::string given;
  for (const std::string& a : engine_args) given += (given.empty() ? "" : " ") + a;
  // SimGrid's first line says what is wrong; the rest lists every option it knows.
  const std::string first = text.substr(0, text.find('\n'));
  throw UserError(SourceLocation{"<command line>", 0, "--cfg"},
                  "SimGrid refused the options '" + given + "': " +
                      (first.empty() ? "the engine could not start" : first));
}

// The scene kept by a run with RunSettings::keep_scene (one per process), under its key.
struct KeptScene {
  std::mutex mutex;
  // scene_key, layout_key and bricks transparency key of its configuration
  std::string key, layout, transparency;
  std::optional<PreparedScene> scene;
};
KeptScene& kept_scene() {
  static KeptScene kept;
  return kept;
}

// Bricks built on every hardware thread (scene_renderer_options): the parent builds them while
// at most its jobs run, so every thread shortens the wait for a scene's first simulation.
RendererOptions renderer_options(const Configuration& c, const VolumeSource& source) {
  return scene_renderer_options(c.scene, source.info());
}

// The transparency key of configuration c's bricks on `source` (c's dataset).
std::string transparency_of(const Configuration& c, const VolumeSource& source) {
  return bricks_transparency_key(source.info(), c.scene.transfer_function,
                                 renderer_options(c, source).params);
}

// True if c's bricks are the kept scene's (resident both). Call with kept.mutex held.
bool renders_on(const KeptScene& kept, const Configuration& c) {
  return kept.scene && c.scene.renderer.bricks == BrickStorage::Resident &&
         kept.layout == layout_key(c) &&
         kept.transparency == transparency_of(c, *kept.scene->source);
}

// Frees a kept scene's bricks (after the lock).
void release(KeptScene& kept) {
  std::optional<PreparedScene> old;
  const std::lock_guard lock(kept.mutex);
  old.swap(kept.scene);
}

bool renders_on_kept_bricks(KeptScene& kept, const Configuration& c) {
  const std::lock_guard lock(kept.mutex);
  return renders_on(kept, c);
}

// The scene of configuration `c`: the kept one if it is c's scene, else one on the kept
// scene's bricks if they are c's (resident: its own tables and render parameters), else built.
// A kept scene of other bricks is dropped first, so that it never coexists with the new one.
PreparedScene scene_from_kept(KeptScene& kept, const Configuration& c, const std::string& key) {
  std::optional<PreparedScene> old;
  bool same_bricks = false;
  {
    const std::lock_guard lock(kept.mutex);
    if (kept.scene && kept.key == key) {
      old.swap(kept.scene);
      return std::move(*old);
    }
    same_bricks = renders_on(kept, c);
    old.swap(kept.scene);
  }
  if (old && same_bricks) return prepare_scene_on(c, std::move(*old));
  old.reset();
  return prepare_scene(c);
}

void keep_scene(KeptScene& kept, const Configuration& c, const std::string& key,
                PreparedScene scene) {
  std::optional<PreparedScene> old;  // freed after the lock, replaced by `scene`
  const std::string transparency = scene.renderer->transparency_key();
  const std::lock_guard lock(kept.mutex);
  old.swap(kept.scene);
  kept.key = key;
  kept.layout = layout_key(c);
  kept.transparency = transparency;
  kept.scene = std::move(scene);
}

class Run {
 public:
  Run(const Experiment& x, const RunSettings& s, const ProgressCallback& progress)
      : x_(x), s_(s), progress_(progress),
        cost_(x.cost_model ? CostModel::load(*x.cost_model) : CostModel::defaults()) {}

  std::vector<ResultRow> execute() {
    check_engine_args(s_.engine_args);
    require_platform_hosts(x_);  // before the output directory and the first configuration
    check_node_counts(x_.configurations);
    open_output();
    plan();
    report_resumed();
    start_ = Clock::now();
    std::vector<Child> running;
    size_t next = 0;
    try {
      while (next < tasks_.size() || !running.empty()) {
        while (next < tasks_.size() && int(running.size()) < s_.jobs && ready(tasks_[next])) {
          running.push_back(launch(tasks_[next]));
          ++next;
        }
        SL_CHECK(!running.empty());  // a task waits only for running ones
        collect_one(running);
      }
    } catch (const UserError& e) {
      stop(running);
      throw UserError(std::string(e.what()) + kept_note());
    } catch (...) {
      stop(running);
      throw;
    }
    return finish();
  }

 private:
  // The rows with their speedups, written to out_dir (the results files, or a shard's file).
  std::vector<ResultRow> finish() {
    std::map<size_t, ResultRow> by_index;
    std::vector<ResultRow> rows;
    for (size_t i = 0; i < x_.configurations.size(); ++i) {
      if (!selected(i)) continue;
      ResultRow row = rows_.at(i);
      const double base = baselines_.at(reference_key(x_.configurations[i]));
      row.speedup = row.frame_time_s > 0 ? base / row.frame_time_s : 0;
      rows.push_back(row);
      by_index.emplace(i, std::move(row));
    }
    if (s_.out_dir.empty()) return rows;
    if (s_.shard)
      write_shard_record(ShardRecord{s_.out_dir, x_.name, x_.path, fingerprint(x_, s_), x_.paper,
                                     *s_.shard, x_.configurations.size(), std::move(by_index),
                                     baselines_});
    else
      write_results(s_.out_dir, x_, rows, true);
    // A whole run's results replace a shard forced over (checked at the start).
    if (!s_.shard) remove_shard_record(s_.out_dir);
    journal_->remove();
    return rows;
  }

  bool selected(size_t index) const { return !s_.shard || s_.shard->contains(index); }
  size_t selected_count() const {
    size_t n = 0;
    for (size_t i = 0; i < x_.configurations.size(); ++i) n += selected(i);
    return n;
  }

  void stop(std::vector<Child>& running) {
    for (Child& c : running) {
      ::kill(c.pid, SIGTERM);
      close(c.fd);
      wait_for_child(c.pid);
    }
    running.clear();
    // A journal without a finished configuration holds nothing worth resuming (a one-processor
    // reference is redone in the time of any configuration): it is not left behind.
    if (journal_ && rows_.empty()) journal_->remove();
  }

  // What a failed run leaves for --resume, for its error message.
  std::string kept_note() const {
    if (!journal_ || rows_.empty()) return "";
    return " (" + std::to_string(rows_.size()) + " finished configuration(s) are kept in " +
           Journal::path_in(s_.out_dir).string() + " for --resume)";
  }

  void open_output() {
    if (s_.jobs < 1)
      throw UserError(SourceLocation{"", 0, "--jobs"}, "must be at least 1, got " +
                                                           std::to_string(s_.jobs));
    for (const size_t i : s_.image_configs)
      if (i >= x_.configurations.size())
        throw UserError(SourceLocation{"", 0, "images"},
                        "configuration " + std::to_string(i) + " does not exist (the experiment "
                        "has " + std::to_string(x_.configurations.size()) + ")");
    if (s_.out_dir.empty()) {
      if (s_.images || s_.resume || s_.timeline || s_.trace)
        throw UserError(SourceLocation{"", 0, s_.images     ? "--images"
                                              : s_.resume   ? "--resume"
                                              : s_.timeline ? "--timeline"
                                                            : "--trace"},
                        "needs an output directory");
      return;
    }
    const fs::path journal = Journal::path_in(s_.out_dir);
    const std::string print = journal_fingerprint(x_, s_);
    std::error_code ec;
    const bool have_journal = fs::exists(journal, ec);
    if (have_journal && !s_.resume && !s_.force)
      throw UserError(SourceLocation{s_.out_dir, 0, ""},
                      "holds the journal of an interrupted run; pass --resume to continue it or "
                      "--force to start over");
    const bool resuming = have_journal && s_.resume && !s_.force;
    if (resuming) state_ = Journal::read(journal, print);
    // A resumed run may have been killed between writing its results and removing the journal.
    check_results_dir(s_.out_dir, s_.force || resuming);
    // Also for a whole run: a shard.json left beside its results would be read by a merge.
    check_shard_dir(s_.out_dir, s_.force || resuming);
    if (!resuming) {
      clear_config_files(s_.out_dir, "timelines", ".csv", s_.force);
      clear_config_files(s_.out_dir, "traces", ".trace", s_.force);
    }
    if (s_.images) fs::create_directories(fs::path(s_.out_dir) / "images");
    if (s_.timeline) fs::create_directories(fs::path(s_.out_dir) / "timelines");
    if (s_.trace) fs::create_directories(fs::path(s_.out_dir) / "traces");
    journal_.emplace(journal, x_, print, resuming);
  }

  // A finished configuration whose timeline is missing (removed by hand) is simulated again.
  bool journaled(size_t index) const {
    if (!state_.rows.count(index)) return false;
    std::error_code ec;
    return (!s_.timeline || fs::exists(timeline_file(s_, index), ec)) &&
           (!s_.trace || fs::exists(trace_file(s_, index), ec));
  }

  // Scene by scene, in order of first appearance: the scene's one-processor references (one per
  // reference key), then its configurations; each skipped when the journal has it. Grouping by
  // scene bounds the bricks alive at once (a scene is released when its last simulation ends).
  // With keep_scene, a scene that can render on the kept scene's bricks goes first: later, they
  // would have been dropped for another scene's and built again.
  void plan() {
    std::vector<std::string> keys;
    std::map<std::string, std::vector<size_t>> members;
    for (size_t i = 0; i < x_.configurations.size(); ++i) {
      if (!selected(i)) continue;
      const std::string key = scene_key(x_.configurations[i]);
      if (!members.count(key)) keys.push_back(key);
      members[key].push_back(i);
    }
    if (s_.keep_scene) put_kept_bricks_first(keys, members);
    for (const std::string& key : keys) {
      std::set<std::string> references;
      for (const size_t i : members[key]) {
        const std::string reference = reference_key(x_.configurations[i]);
        if (!references.insert(reference).second) continue;
        if (const auto it = state_.baselines.find(reference); it != state_.baselines.end())
          baselines_[reference] = it->second;
        else
          tasks_.push_back(Task{true, i, key, reference});
      }
      for (const size_t i : members[key]) {
        if (journaled(i))
          rows_[i] = state_.rows.at(i);
        else
          tasks_.push_back(Task{false, i, key, reference_key(x_.configurations[i])});
      }
    }
    for (const Task& t : tasks_) ++pending_per_scene_[t.key];
  }

  void put_kept_bricks_first(std::vector<std::string>& keys,
                             const std::map<std::string, std::vector<size_t>>& members) const {
    const auto on_kept = std::find_if(keys.begin(), keys.end(), [&](const std::string& key) {
      return renders_on_kept_bricks(kept_scene(), x_.configurations[members.at(key).front()]);
    });
    if (on_kept != keys.end()) std::rotate(keys.begin(), on_kept, on_kept + 1);
  }

  void report_resumed() {
    if (!progress_) return;
    for (const auto& [index, row] : rows_) {
      RunProgress p;
      p.done = ++done_;
      p.total = selected_count();
      p.index = index;
      p.from_journal = true;
      p.row = &row;
      progress_(p);
    }
  }

  bool wants_image(size_t index) const {
    return s_.images && (s_.image_configs.empty() ||
                         std::find(s_.image_configs.begin(), s_.image_configs.end(), index) !=
                             s_.image_configs.end());
  }

  // One scene's bricks at a time: a task of another scene starts once the scene before has
  // finished and freed its bricks (tasks come scene by scene), so that two large volumes never
  // coexist (the 864^3 supernova's bricks take 4.3 GiB). What it costs: the cores that a
  // scene's last simulations leave idle, for a simulation's time, before the next build.
  bool ready(const Task& t) const { return scenes_.empty() || scenes_.count(t.key) != 0; }

  // Where configuration c's finished scene waits for the next: the process's with keep_scene
  // when a generator's (a file could change between runs), else the run's.
  KeptScene& store_for(const Configuration& c) {
    return s_.keep_scene && c.scene.dataset.kind == DatasetSpec::Kind::Generator ? kept_scene()
                                                                                : run_kept_;
  }

  const PreparedScene& scene_for(const Task& t) {
    auto it = scenes_.find(t.key);
    if (it != scenes_.end()) return it->second;
    const Configuration& c = x_.configurations[t.index];
    // Another store's scene is dropped too: two scenes' bricks never coexist.
    KeptScene& store = store_for(c);
    if (&store != &run_kept_) release(run_kept_);
    if (&store != &kept_scene() && s_.keep_scene) release_kept_scene();
    PreparedScene scene = scene_from_kept(store, c, t.key);
    return scenes_.emplace(t.key, std::move(scene)).first->second;
  }

  Child launch(const Task& t) {
    const Configuration& c = x_.configurations[t.index];
    ChildFiles files;
    files.index = t.index;
    if (!t.baseline && wants_image(t.index)) files.image_stem = image_stem(s_, t.index);
    if (!t.baseline && s_.timeline) files.timeline = timeline_file(s_, t.index);
    if (!t.baseline && s_.trace) files.trace = trace_file(s_, t.index);
    return start_child(t, t.baseline ? baseline_of(c) : c, scene_for(t), cost_, s_, files);
  }

  // Waits until one child has finished and records its result.
  void collect_one(std::vector<Child>& running) {
    for (;;) {
      std::vector<pollfd> fds;
      for (const Child& c : running) fds.push_back(pollfd{c.fd, POLLIN, 0});
      while (::poll(fds.data(), fds.size(), -1) < 0)
        if (errno != EINTR) throw UserError("poll failed: " + std::string(std::strerror(errno)));
      for (size_t i = 0; i < running.size(); ++i) {
        if (fds[i].revents == 0 || !read_available(running[i].fd, running[i].text)) continue;
        Child finished = std::move(running[i]);
        running.erase(running.begin() + ptrdiff_t(i));
        record(finished.task, finish_child(finished));
        return;
      }
    }
  }

  void record(const Task& t, const ResultRow& row) {
    if (t.baseline) {
      baselines_[t.reference] = row.frame_time_s;
      if (journal_) journal_->add_baseline(t.reference, row.frame_time_s);
    } else {
      rows_[t.index] = row;
      if (journal_) journal_->add_row(t.index, row);
      ++done_here_;
      report(t.index, rows_[t.index]);
    }
    // A scene is kept once its last simulation has finished, for the run's next scene, which
    // starts only now (ready) and renders on its bricks if they are its own: in the run alone,
    // or with keep_scene (RunSettings::keep_scene) in the process for the next run too when a
    // generator's (store_for).
    if (--pending_per_scene_[t.key] != 0) return;
    const auto it = scenes_.find(t.key);
    if (it == scenes_.end()) return;
    const Configuration& c = x_.configurations[t.index];
    keep_scene(store_for(c), c, t.key, std::move(it->second));
    scenes_.erase(it);
  }

  void report(size_t index, const ResultRow& row) {
    if (!progress_) return;
    RunProgress p;
    p.done = ++done_;
    p.total = selected_count();
    p.index = index;
    p.row = &row;
    p.elapsed_s = std::chrono::duration<double>(Clock::now() - start_).count();
    const size_t left = p.total - p.done;
    p.remaining_s = p.elapsed_s / double(done_here_) * double(left);
    progress_(p);
  }

  const Experiment& x_;
  const RunSettings& s_;
  const ProgressCallback& progress_;
  const CostModel cost_;
  JournalState state_;
  std::optional<Journal> journal_;
  std::vector<Task> tasks_;
  std::map<std::string, size_t> pending_per_scene_;
  std::map<std::string, PreparedScene> scenes_;
  KeptScene run_kept_;  // the scene kept for the run's next one, without keep_scene
  std::map<size_t, ResultRow> rows_;
  std::map<std::string, double> baselines_;
  size_t done_ = 0, done_here_ = 0;
  Clock::time_point start_;
};

}  // namespace

namespace {

std::atomic<size_t> scenes_built{0};

}  // namespace

size_t scene_builds() { return scenes_built.load(); }

bool scene_kept() {
  KeptScene& kept = kept_scene();
  const std::lock_guard lock(kept.mutex);
  return kept.scene.has_value();
}

std::string scene_key_of(const Configuration& c) { return scene_key(c); }

PreparedScene prepare_scene(const Configuration& c) {
  ++scenes_built;
  PreparedScene s;
  s.source = open_dataset(c.scene.dataset, c.scene.renderer.bricks);
  s.renderer = std::make_unique<Renderer>(*s.source, c.scene.transfer_function,
                                          renderer_options(c, *s.source));
  return s;
}

PreparedScene prepare_scene_on(const Configuration& c, PreparedScene bricks) {
  PreparedScene s;
  s.source = std::move(bricks.source);
  s.renderer = std::make_unique<Renderer>(*s.source, c.scene.transfer_function,
                                          renderer_options(c, *s.source),
                                          bricks.renderer->shared_volume());
  return s;
}

std::string image_stem(const RunSettings& settings, size_t index) {
  return (fs::path(settings.out_dir) / "images" / ("config-" + std::to_string(index))).string();
}

std::string timeline_file(const RunSettings& settings, size_t index) {
  return (fs::path(settings.out_dir) / "timelines" / ("config-" + std::to_string(index) + ".csv"))
      .string();
}

std::string trace_file(const RunSettings& settings, size_t index) {
  return (fs::path(settings.out_dir) / "traces" / ("config-" + std::to_string(index) + ".trace"))
      .string();
}

void release_kept_scene() { release(kept_scene()); }

std::vector<ResultRow> run_experiment(const Experiment& experiment, const RunSettings& settings,
                                      const ProgressCallback& progress) {
  return Run(experiment, settings, progress).execute();
}

}  // namespace sortlast::sim
