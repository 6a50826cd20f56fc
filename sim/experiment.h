// Experiment files (documented in experiments/README.md): a scene (the same elements as
// `sortlast render` scenes) plus the cluster, compositing, occlusion and frame settings, and an
// optional sweep. Loading expands the sweep into one Configuration per combination, in a fixed
// order, and applies --set overrides; every value keeps its file:line, and unknown or unused
// fields are errors.
#pragma once

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "kernel/cluster/fragment_codec.h"
#include "kernel/cluster/span_exchange.h"
#include "kernel/cluster/decomposition.h"
#include "kernel/cluster/strategies/registry.h"
#include "kernel/render/brick_schedule.h"
#include "kernel/scene/scene.h"
#include "sim/fidelity.h"
#include "sim/platform.h"

namespace sortlast::sim {

struct ClusterSpec {
  std::string platform;   // platform file (resolved against the experiment file's folder)
  int nodes = 1;          // render nodes, >= 1
  int cores_per_node = 2; // render actors per node, >= 1 (<= the host's cores is not required)
  NetworkModel network = NetworkModel::Exact;  // measured: platforms/README.md, "Network model"
  Placement placement = Placement::OnePerHost;
  // cluster@split_order: the order in which the KD-tree breaks ties between axes with as many
  // bricks (kernel/cluster/decomposition.h); on a cube of bricks the first cut's axis.
  AxisOrder split_order = kAxesXyz;
  SourceLocation where;
};

struct CompositingSpec {
  // The strategy's name, resolved by the simulator and the MPI backend through
  // kernel/cluster/strategies/registry.h (an unknown name is a UserError at algorithm_where).
  std::string algorithm = kDefaultCompositing;
  SourceLocation algorithm_where{"", 0, "compositing@algorithm"};
  bool lzo = false;  // LZO-compress direct-send fragments
  // compositing@encoding="rle": IceT-style sparse run-length pixels (one of lzo and rle at most)
  bool rle = false;
  // compositing@k: radix-k's factors (one value repeated, or a list; empty: the default k),
  // checked against the node count when a configuration runs (check_radix_k, at k_where).
  std::vector<int> radix_k;
  SourceLocation k_where{"", 0, "compositing@k"};

  FragmentEncoding encoding() const {
    return lzo ? FragmentEncoding::Lzo : rle ? FragmentEncoding::Rle : FragmentEncoding::Raw;
  }
  PixelFormat pixels = PixelFormat::Float32;  // how fragments' pixels travel (float or 8-bit)
};

struct OcclusionSpec {
  bool enabled = false;
  int threshold = 100;  // opaque-pixel notifications between span scans (paper: 100), >= 1
  // When spans reach a brick being rendered: brick-level (the default) renders a brick whole
  // against the buffer as it is when the brick starts; band-level renders it `band_rows` rows at
  // a time, each band after the previous band's cost, so spans arriving meanwhile reach the
  // later bands (slower on the host, closer to a real renderer).
  bool band_timing = false;
  int band_rows = 16;  // rows per band, >= 1
  // occlusion@propagation: who sends spans to whom (kernel/cluster/span_exchange.h).
  SpanPropagation propagation = kDefaultPropagation;
  // occlusion@schedule: the order each node takes its bricks in (kernel/render/brick_schedule.h);
  // applies with occlusion off too.
  BrickSchedule schedule = kDefaultBrickSchedule;
};

struct FramesSpec {
  int count = 1;                       // frames along the camera path, >= 1
  double azimuth_increment_deg = 0.0;  // camera turn between frames
  bool pipelined = false;  // compositing of frame f overlaps rendering of f+1 (paper Fig. 1)
};

// A value the paper measured, carried along so that outputs show it next to the simulation.
struct PaperValue {
  std::map<std::string, std::string> match;  // e.g. {"processors": "64", "compression": "lzo"}
  std::string quantity;                      // e.g. "speedup", "frame_time_s"
  double value = 0;
  std::string source;                        // e.g. "Table 2"
};

struct Configuration {
  SceneSpec scene;
  std::string transfer_function_name;  // for results rows
  ClusterSpec cluster;
  CompositingSpec compositing;
  OcclusionSpec occlusion;
  FramesSpec frames;
  // <simulation fidelity=...>: which modelling choices the simulator makes (sim/fidelity.h).
  Fidelity fidelity = kDefaultFidelity;
  // The sweep's values for this configuration, in sweep order, e.g. {"nodes", "8"}: they label
  // the results row.
  std::vector<std::pair<std::string, std::string>> labels;
};

struct Experiment {
  std::string name;
  std::string path;
  std::vector<std::string> overrides;  // the --set strings applied
  std::string fingerprint_text;        // the file's bytes, as loaded (identifies a resumed run)
  std::optional<std::string> cost_model;  // cost model file, else CostModel::defaults()
  std::vector<Configuration> configurations;
  std::vector<PaperValue> paper;
};

// Loads and validates an experiment. `overrides` are "key=value" strings (from --set), each
// naming an element@attribute of the file, e.g. "cluster@nodes=8" or "render@step=0.25"; an
// override of a swept field replaces the sweep. UserError with file:line (or the override) on
// any bad input; nothing else is touched.
Experiment load_experiment(const std::string& path, const std::vector<std::string>& overrides = {});

// UserError unless every configuration placing one node per host finds as many render hosts in
// its platform file (count_render_hosts: no Engine, so the runner checks them all before it
// forks the first simulation). The message names the experiment file, the configuration
// (index, nodes and sweep labels) and the platform file.
void require_platform_hosts(const Experiment& experiment);

}  // namespace sortlast::sim
