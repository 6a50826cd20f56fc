// The cost model (sim/cost_model.h): pricing of work counters, its XML form, and the calibration
// that measures the coefficients on the host (`sortlast calibrate`).
//
// Calibration method. Render side: for each scene and each variant (step x shading x empty
// skipping x shared buffer: empty, half opaque in 8x8 blocks, fully opaque), every visible brick
// is rendered on its own with render_brick and timed with steady_clock; its private buffer is
// then blended onto a scratch frame and timed too. A pass renders all bricks of a variant once,
// front to back, so each brick's data comes from memory as in a frame; passes are interleaved
// over the variants of a step and the minimum per brick is kept. The fit is NNLS in absolute
// time, so that the big bricks that make up a frame's time weigh most, in three stages, each on
// the rows that time its coefficients (with those of the stages before, subtracted): the blend
// rows give per_pixel_blended; the bricks with no ray marched (every ray skipped) per_brick and
// per_footprint_pixel; the other bricks and whole frames (below) the marching coefficients. Communication side: micro-benchmarks on the real
// rendered frame of each scene cut into a 4x4 grid of fragments (see communication_benchmarks),
// priced per unit as the simulator charges them (sim/simulation.cpp).
//
// A brick is priced per_brick whenever it is rendered and per_marched_brick more when at least
// one of its rays is marched (WorkCounters::bricks_marched): a brick behind an opaque footprint
// never reads its voxels, which is most of a brick's fixed cost. The fully opaque buffer variants
// (every ray skipped) are the rows that tell the two apart.
//
// Whole frames. The simulator prices a frame as the sum of what its render actors charge: per
// brick render_ops(brick's counters) on the core that rendered it, per blend render_ops(pixels
// blended). Whole frames of the calibration scenes (their own settings, 1 and 2 render threads,
// at every calibration step except the one nearest the scene's own, which is the check's) are
// timed between the brick passes, and used twice:
//  - per_brick_in_frame, ns more per brick rendered inside a frame than on its own (render_node's
//    work queue, blend scheduler and lock, private buffers coming and going, the caches shared
//    with the other thread), is measured directly: a frame's core time beyond the same bricks
//    and blends timed one by one (the brick rows of the variant with the scene's settings and an
//    empty buffer), over its bricks (per_brick_in_frame()). render_ops charges it with each brick;
//    the brick rows, rendered alone, do not have it (isolated_ops prices them).
//  - Less that, the frames are rows of the last stage, with the marched bricks. (The stages
//    before are fitted without frames, which could not tell their coefficients apart: a frame
//    blends each footprint pixel once, and a scene's frames all have the same bricks and
//    footprints. With frames in one fit, their weight moved a brick's fixed cost from its
//    footprint to per_brick, and a brick whose rays are all skipped was priced 35 % off.)
//    The variants that decorrelate the counters
//    also spread the fit's error over mixes of work that frames do not have (about -13 % on the
//    scenes' own settings, +25 to +60 % with shading off, in one brick-only calibration on this
//    machine: the counters' costs are not quite linear across shading on and off); the frame
//    rows pull it to the mix that frames have. They are weighted so that all of them together
//    weigh as much as all brick rows together (frame_row_weight): the frames are what the
//    simulator prices, and the brick rows pin down what the few frames, nearly multiples of each
//    other, cannot tell apart.
// A frame's measured price is its core time, the process's CPU time over render_node, i.e. the
// render threads' busy time (a thread waiting for work or for the lock costs neither the host
// nor the simulator a core), the least of the repeats (load only ever adds, as for the bricks).
// CPU time rather than wall time also because a thread that loses its core to another process on
// a shared machine has its wall time grow but not its CPU time.
//
// The check. The frames at the step nearest each calibration scene's own (in no fit) and frames
// of held-out scenes (CalibrationOptions::held_out: timed after the fit; `sortlast calibrate`
// names two by default) are priced with render_ops and reported separately.
//
// The communication thread. per_poll is the calling thread's CPU time per wake-up while it polls
// a 2-thread frame as kernel/node_frame.cpp's exchange_while_rendering does (poll_benchmark).
//
// The calibration's interface is declared in the block below rather than in sim/cost_model.h,
// which is kept to what the simulator needs. Its two users (sim/cli/calibrate_command.cpp and
// tests/sim/test_cost_model.cpp) include this file with SORTLAST_COST_MODEL_DECLARATIONS_ONLY
// defined, which stops before the definitions: one copy of the declarations, so they cannot
// drift apart. (Moving the block into a header of its own changes nothing else.)
#ifndef SORTLAST_SIM_COST_MODEL_CALIBRATION_DECLARATIONS
#define SORTLAST_SIM_COST_MODEL_CALIBRATION_DECLARATIONS

#include <array>
#include <cstddef>
#include <functional>
#include <string>
#include <vector>

#include "kernel/scene/scene.h"
#include "kernel/render/work_counters.h"
#include "sim/cost_model.h"

namespace sortlast::sim {

// ------------------------------------------------------------------- non-negative least squares

// min ||A x - b|| subject to x >= 0, A given by rows (all of one length n >= 1).
struct NnlsFit {
  std::vector<double> x;           // the solution, every entry >= 0
  std::vector<bool> at_bound;      // x[j] held at 0 by its constraint (or its column is zero)
  double residual_norm = 0;        // ||A x - b||
  int iterations = 0;              // Lawson-Hanson outer iterations
};

// Lawson-Hanson active-set NNLS on the normal equations, accumulated in long double with the
// columns scaled to unit norm (the counters span 1 to 10^7 per brick; unscaled, the Gram matrix
// would lose the small columns). An all-zero column gets x = 0. Rows must not be empty.
NnlsFit solve_nnls(const std::vector<std::vector<double>>& rows, const std::vector<double>& b);

// The unconstrained least-squares solution (same normal equations), for diagnostics: a negative
// entry says the constraint mattered. NaN entries where a column is zero or the columns are
// linearly dependent (the coefficient is not identifiable from these rows).
std::vector<double> solve_least_squares(const std::vector<std::vector<double>>& rows,
                                        const std::vector<double>& b);

// ------------------------------------------------------------------------------- calibration

// The render counters of a brick's own price (isolated_ops), in coefficient order: bricks,
// bricks marched, footprint pixels, rays cast, segments, empty segments, shaded segments,
// visible segments, pixels blended.
inline constexpr size_t kRenderCoefficients = 9;
std::array<double, kRenderCoefficients> render_counts(const WorkCounters& c);
// What the work of `c` costs rendered (or blended) on its own, as the calibration's brick rows
// are: CostModel::render_ops without the in-frame term (per_brick_in_frame).
double isolated_ops(const CostModel& model, const WorkCounters& c);
// The names of those coefficients ("per_brick", ...), and a model's values of them, in the
// same order.
const std::array<const char*, kRenderCoefficients>& render_coefficient_names();
std::array<double, kRenderCoefficients> render_coefficients(const CostModel& model);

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
  int repeats = 5;  // passes over each variant's bricks (and micro-benchmark repetitions)
  // Render threads of the oversubscription frames (0: none); see CalibrationResult.
  int oversubscribed_threads = 0;
  std::function<void(const std::string&)> progress;  // one line per finished step; may be empty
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

#endif  // SORTLAST_SIM_COST_MODEL_CALIBRATION_DECLARATIONS

#ifndef SORTLAST_COST_MODEL_DECLARATIONS_ONLY

#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <sstream>

#include "kernel/cluster/loopback.h"
#include "kernel/render/compositing.h"
#include "kernel/data/dataset.h"
#include "kernel/util/error.h"
#include "kernel/cluster/fragment_codec.h"
#include "kernel/render/image.h"
#include "kernel/cluster/node_frame.h"
#include "kernel/render/node_renderer.h"
#include "kernel/cluster/occlusion.h"
#include "kernel/render/raycaster.h"
#include "kernel/render/renderer.h"
#include "kernel/util/xml.h"

namespace sortlast::sim {

namespace {

// -------------------------------------------------------------------------- the coefficients

// One coefficient of the XML form: its element name, the field, and the unit's denominator as
// written in the file's `per` attribute (checked on load, so a file says what it means).
struct CoefficientInfo {
  const char* name;
  double CostModel::*member;
  const char* per;
};

// Render coefficients first, in render_counts() order.
constexpr std::array<CoefficientInfo, 18> kCoefficients{{
    {"per_brick", &CostModel::per_brick, "brick"},
    {"per_marched_brick", &CostModel::per_marched_brick, "brick marched"},
    {"per_footprint_pixel", &CostModel::per_footprint_pixel, "footprint pixel"},
    {"per_ray", &CostModel::per_ray, "ray marched"},
    {"per_segment", &CostModel::per_segment, "classified segment"},
    {"per_empty_segment", &CostModel::per_empty_segment, "empty segment"},
    {"per_shaded_segment", &CostModel::per_shaded_segment, "shaded segment"},
    {"per_visible_segment", &CostModel::per_visible_segment, "visible segment"},
    {"per_pixel_blended", &CostModel::per_pixel_blended, "blended pixel"},
    {"per_brick_in_frame", &CostModel::per_brick_in_frame, "brick rendered in a frame"},
    {"per_composited_pixel", &CostModel::per_composited_pixel, "composited pixel"},
    {"per_quantized_pixel", &CostModel::per_quantized_pixel, "quantized pixel"},
    {"per_encoded_byte", &CostModel::per_encoded_byte, "raw byte"},
    {"per_lzo_compressed_byte", &CostModel::per_lzo_compressed_byte, "LZO input byte"},
    {"per_lzo_decompressed_byte", &CostModel::per_lzo_decompressed_byte, "LZO output byte"},
    {"per_scanned_pixel", &CostModel::per_scanned_pixel, "scanned pixel"},
    {"per_span_pixel_applied", &CostModel::per_span_pixel_applied, "span pixel"},
    {"per_poll", &CostModel::per_poll, "wake-up"},
}};

const CoefficientInfo* find_coefficient(const std::string& name) {
  for (const CoefficientInfo& c : kCoefficients)
    if (name == c.name) return &c;
  return nullptr;
}

// Shortest text that reads back as the same double: files stay readable ("3.1", not
// "3.1000000000000001") and a save/load round trip is exact.
std::string format_double(double v) {
  char buf[64];
  const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  SL_CHECK(ec == std::errc());
  return std::string(buf, end);
}

std::string xml_escape(const std::string& s) {
  std::string out;
  for (char ch : s) {
    switch (ch) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\n': out += "&#10;"; break;
      default: out += ch;
    }
  }
  return out;
}

}  // namespace

// ---------------------------------------------------------------------------------- CostModel

// The calibration of this project's machine (2-core Intel(R) Xeon(R) Processor under KVM,
// family 6 model 167; Release build with -march=native, the AVX-512 marcher), 2026-12-14
// 04:22 UTC, from the repository root:
//   sortlast calibrate --out out/cost-calibrated.xml --repeats 5  (= --threads 1 --size 512x384)
// i.e. experiments/scenes/default.xml (head CT) and supernova.xml at 512x384, steps 0.25, 0.5
// and 1 voxel x shading on/off x empty skip on/off x empty/half-opaque shared buffer, plus
// shading of every segment (shading skip off) against the empty buffer and a fully opaque buffer
// per step: 66 variants, 16 368 brick rows and 5 952 blend rows, 5 passes, load average 1.3-1.9
// (other sessions share the machine). Values rounded to 4 digits.
// Residuals of the render fit, predicted vs measured total time: head-ct-front +2.2 %,
// supernova-256 -2.6 %, all +0.0 %; per-brick RMS 109 us of a mean brick of 442 us (24.7 %);
// per-blend RMS 5.7 us. The shading-skip-off variants separate the gradient and shading
// (per_shaded_segment, 9.7 ns) from the colour and compositing of a visible segment
// (per_visible_segment, 12.6 ns): without them the two were one coefficient (33 ns per shaded
// segment), which over-priced a frame shaded without the skip by about 2x.
// per_brick is mostly the brick's data streaming from memory, which is also why a brick whose
// rays are all skipped is over-priced (fully opaque buffer variants).
CostModel CostModel::defaults() {
  CostModel m;
  m.per_brick = 69310;
  m.per_footprint_pixel = 0.7015;
  m.per_ray = 99.76;
  m.per_segment = 1.929;
  m.per_empty_segment = 0;
  m.per_shaded_segment = 9.664;
  m.per_visible_segment = 12.61;
  m.per_pixel_blended = 5.403;
  m.per_composited_pixel = 1.308;
  m.per_quantized_pixel = 3.855;
  m.per_encoded_byte = 0.05042;
  m.per_lzo_compressed_byte = 0.1264;
  m.per_lzo_decompressed_byte = 0.09493;
  m.per_scanned_pixel = 1.419;
  m.per_span_pixel_applied = 1.018;
  // Not in that calibration, which predates them: 0 keeps its price of every frame as it was
  // (the platform files' calibrate-target check depends on it), and mixing in coefficients of
  // another host would be neither that host's nor this one's.
  m.per_marched_brick = 0;
  m.per_brick_in_frame = 0;
  // Not a render cost, so free to be this machine's: the communication thread's CPU time per
  // wake-up in `sortlast calibrate` (poll_benchmark, 2 render threads, 512x384), 2-core AMD EPYC
  // under KVM, 2026-12-18, while other sessions built (load average 3-5): the median of eight
  // runs, which gave 10.1 to 12.6 us.
  m.per_poll = 11700;
  m.source =
      "defaults: sortlast calibrate --repeats 5 --threads 1 --size 512x384 (default scenes), "
      "2026-12-14 04:22 UTC, Intel(R) Xeon(R) Processor (2 cores, KVM), AVX-512 marcher; render "
      "fit: scene totals +2.2 % (head CT) and -2.6 % (supernova), per-brick RMS 109 us of a mean "
      "442 us";
  return m;
}

double CostModel::render_ops(const WorkCounters& c) const {
  return isolated_ops(*this, c) + per_brick_in_frame * double(c.bricks_rendered);
}

CostModel CostModel::load(const std::string& path) {
  const XmlDocument doc = XmlDocument::load(path);
  const XmlElement root = doc.root("cost_model");
  CostModel m;
  const std::string source = root.string("source");
  std::map<std::string, int> seen;  // name -> line
  for (const XmlElement& e : root.children("coefficient")) {
    const std::string name = e.string("name");
    const CoefficientInfo* info = find_coefficient(name);
    if (!info) {
      std::string known;
      for (const CoefficientInfo& c : kCoefficients)
        known += (known.empty() ? "" : ", ") + std::string(c.name);
      throw UserError(e.where("name"), "unknown coefficient '" + name + "' (known: " + known + ")");
    }
    if (const auto it = seen.find(name); it != seen.end())
      throw UserError(e.where("name"), "coefficient '" + name + "' given twice (first at line " +
                                           std::to_string(it->second) + ")");
    seen[name] = e.line();
    const std::string unit = e.string("unit");
    if (unit != "ns")
      throw UserError(e.where("unit"), "coefficient '" + name + "': unit must be \"ns\" (ns per " +
                                           info->per + " on the calibration host), got \"" + unit +
                                           "\"");
    const std::string per = e.string("per");
    if (per != info->per)
      throw UserError(e.where("per"), "coefficient '" + name + "' is per \"" + info->per +
                                          "\", got \"" + per + "\"");
    const double value = e.number("value");  // finite, or a UserError naming the attribute
    if (value < 0)
      throw UserError(e.where("value"),
                      "coefficient '" + name + "' must be >= 0, got " + format_double(value));
    m.*(info->member) = value;
  }
  doc.finish();  // unknown elements and attributes, with their lines
  for (const CoefficientInfo& c : kCoefficients)
    if (!seen.count(c.name))
      throw UserError(root.where(), std::string("missing <coefficient name=\"") + c.name + "\">");
  m.source = path + ": " + source;
  return m;
}

void CostModel::save(const std::string& path) const {
  namespace fs = std::filesystem;
  auto fail = [&](const std::string& what) {
    return UserError(SourceLocation{path, 0, ""}, "cannot write cost model: " + what);
  };
  std::ostringstream text;
  text << "<?xml version=\"1.0\"?>\n"
       << "<!-- sortlast cost model: every value is in ns per unit of work on one core of the "
          "calibration host\n     (1 reference operation = 1 ns; see sim/cost_model.h). -->\n"
       << "<cost_model source=\"" << xml_escape(source) << "\">\n";
  for (const CoefficientInfo& c : kCoefficients)
    text << "  <coefficient name=\"" << c.name << "\" value=\"" << format_double(this->*(c.member))
         << "\" unit=\"ns\" per=\"" << c.per << "\"/>\n";
  text << "</cost_model>\n";

  const fs::path target(path);
  std::error_code ec;
  if (!target.parent_path().empty() && !fs::is_directory(target.parent_path(), ec)) {
    fs::create_directories(target.parent_path(), ec);
    if (ec)
      throw fail("cannot create directory " + target.parent_path().string() + ": " +
                 ec.message());
  }
  // Temporary sibling then rename: rename within a directory is atomic, so a reader (or a
  // crash) never sees half a file.
  const std::string tmp = path + ".tmp-" + std::to_string(::getpid());
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << text.str();
    out.close();
    if (!out) {
      fs::remove(tmp, ec);
      throw fail("cannot write " + tmp);
    }
  }
  fs::rename(tmp, target, ec);
  if (ec) {
    const std::string why = ec.message();
    fs::remove(tmp, ec);
    throw fail("cannot rename " + tmp + " into place: " + why);
  }
}

// ------------------------------------------------------------------- non-negative least squares

namespace {

using Real = long double;

// The normal equations of a row set, columns scaled to unit norm.
struct NormalEquations {
  size_t n = 0;
  std::vector<Real> g;      // n x n, scaled A^T A (unit diagonal where the column is non-zero)
  std::vector<Real> h;      // scaled A^T b
  std::vector<Real> scale;  // column norms; 0 for an all-zero column
  Real bb = 0;              // b^T b
  Real at(size_t i, size_t j) const { return g[i * n + j]; }
};

NormalEquations normal_equations(const std::vector<std::vector<double>>& rows,
                                 const std::vector<double>& b) {
  SL_CHECK(!rows.empty());
  SL_CHECK_EQ(rows.size(), b.size());
  NormalEquations ne;
  ne.n = rows.front().size();
  SL_CHECK_GE(ne.n, size_t(1));
  const size_t n = ne.n;
  ne.g.assign(n * n, 0);
  ne.h.assign(n, 0);
  ne.scale.assign(n, 0);
  for (size_t r = 0; r < rows.size(); ++r) {
    const std::vector<double>& a = rows[r];
    SL_CHECK_EQ(a.size(), n);
    for (size_t i = 0; i < n; ++i) {
      if (a[i] == 0) continue;
      const Real ai = a[i];
      for (size_t j = i; j < n; ++j) ne.g[i * n + j] += ai * Real(a[j]);
      ne.h[i] += ai * Real(b[r]);
    }
    ne.bb += Real(b[r]) * Real(b[r]);
  }
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = 0; j < i; ++j) ne.g[i * n + j] = ne.g[j * n + i];
    ne.scale[i] = std::sqrt(ne.g[i * n + i]);
  }
  for (size_t i = 0; i < n; ++i)
    for (size_t j = 0; j < n; ++j) {
      const Real s = ne.scale[i] * ne.scale[j];
      ne.g[i * n + j] = s > 0 ? ne.g[i * n + j] / s : 0;
    }
  for (size_t i = 0; i < n; ++i) ne.h[i] = ne.scale[i] > 0 ? ne.h[i] / ne.scale[i] : 0;
  return ne;
}

// Solves G_PP z = h_P by Cholesky (G_PP is a Gram matrix: symmetric, semi-definite). Returns
// false when a pivot collapses, i.e. the columns of P are (numerically) linearly dependent.
bool solve_subset(const NormalEquations& ne, const std::vector<size_t>& p, std::vector<Real>& z) {
  const size_t k = p.size();
  std::vector<Real> l(k * k, 0);
  for (size_t i = 0; i < k; ++i) {
    for (size_t j = 0; j <= i; ++j) {
      Real s = ne.at(p[i], p[j]);
      for (size_t m = 0; m < j; ++m) s -= l[i * k + m] * l[j * k + m];
      if (i == j) {
        // Unit diagonal after scaling: a pivot this small means the column is within ~1e-7 (in
        // angle) of the span of the others.
        if (!(s > 1e-14L)) return false;
        l[i * k + i] = std::sqrt(s);
      } else {
        l[i * k + j] = s / l[j * k + j];
      }
    }
  }
  z.assign(k, 0);
  for (size_t i = 0; i < k; ++i) {
    Real s = ne.h[p[i]];
    for (size_t m = 0; m < i; ++m) s -= l[i * k + m] * z[m];
    z[i] = s / l[i * k + i];
  }
  for (size_t i = k; i-- > 0;) {
    Real s = z[i];
    for (size_t m = i + 1; m < k; ++m) s -= l[m * k + i] * z[m];
    z[i] = s / l[i * k + i];
  }
  return true;
}

double residual_norm(const std::vector<std::vector<double>>& rows, const std::vector<double>& b,
                     const std::vector<double>& x) {
  Real sum = 0;
  for (size_t r = 0; r < rows.size(); ++r) {
    Real pred = 0;
    for (size_t j = 0; j < x.size(); ++j) pred += Real(rows[r][j]) * Real(x[j]);
    const Real d = pred - Real(b[r]);
    sum += d * d;
  }
  return double(std::sqrt(sum));
}

}  // namespace

NnlsFit solve_nnls(const std::vector<std::vector<double>>& rows, const std::vector<double>& b) {
  const NormalEquations ne = normal_equations(rows, b);
  const size_t n = ne.n;
  // Gradient entries are a_j^T r with unit columns: at most ||b||. Below this they are rounding.
  const Real tol = 1e-10L * std::sqrt(ne.bb) + std::numeric_limits<Real>::min();
  std::vector<Real> x(n, 0);
  std::vector<bool> passive(n, false), excluded(n, false);
  for (size_t j = 0; j < n; ++j) excluded[j] = ne.scale[j] == 0;
  auto gradient = [&](size_t j) {
    Real w = ne.h[j];
    for (size_t i = 0; i < n; ++i) w -= ne.at(j, i) * x[i];
    return w;
  };
  NnlsFit fit;
  const int max_iterations = int(30 * n + 30);
  for (; fit.iterations < max_iterations; ++fit.iterations) {
    // The most promising variable held at zero: largest positive gradient of -||r||^2 / 2.
    size_t t = n;
    Real best = tol;
    for (size_t j = 0; j < n; ++j) {
      if (passive[j] || excluded[j]) continue;
      const Real w = gradient(j);
      if (w > best) {
        best = w;
        t = j;
      }
    }
    if (t == n) break;  // Kuhn-Tucker conditions hold
    passive[t] = true;
    for (;;) {
      std::vector<size_t> p;
      for (size_t j = 0; j < n; ++j)
        if (passive[j]) p.push_back(j);
      std::vector<Real> z;
      if (!solve_subset(ne, p, z)) {
        // t is (numerically) a combination of the passive columns: it cannot lower the
        // residual, so it stays at zero for good.
        passive[t] = false;
        excluded[t] = true;
        x[t] = 0;
        break;
      }
      bool feasible = true;
      for (size_t i = 0; i < p.size(); ++i) feasible = feasible && z[i] > 0;
      if (feasible) {
        for (size_t i = 0; i < p.size(); ++i) x[p[i]] = z[i];
        break;
      }
      // Step from x towards z as far as feasibility allows; the variables that hit zero leave.
      Real alpha = 1;
      for (size_t i = 0; i < p.size(); ++i)
        if (z[i] <= 0) alpha = std::min(alpha, x[p[i]] / (x[p[i]] - z[i]));
      for (size_t i = 0; i < p.size(); ++i) {
        const size_t j = p[i];
        x[j] += alpha * (z[i] - x[j]);
        if (x[j] <= 1e-18L * (1 + std::abs(z[i]))) {
          x[j] = 0;
          passive[j] = false;
        }
      }
    }
  }
  fit.x.resize(n);
  fit.at_bound.resize(n);
  for (size_t j = 0; j < n; ++j) {
    fit.x[j] = ne.scale[j] > 0 ? double(x[j] / ne.scale[j]) : 0.0;
    fit.at_bound[j] = !passive[j];
  }
  fit.residual_norm = residual_norm(rows, b, fit.x);
  return fit;
}

std::vector<double> solve_least_squares(const std::vector<std::vector<double>>& rows,
                                        const std::vector<double>& b) {
  const NormalEquations ne = normal_equations(rows, b);
  std::vector<double> out(ne.n, std::numeric_limits<double>::quiet_NaN());
  std::vector<size_t> p;
  for (size_t j = 0; j < ne.n; ++j)
    if (ne.scale[j] > 0) p.push_back(j);
  std::vector<Real> z;
  if (p.empty() || !solve_subset(ne, p, z)) return out;
  for (size_t i = 0; i < p.size(); ++i) out[p[i]] = double(z[i] / ne.scale[p[i]]);
  return out;
}

// ------------------------------------------------------------------------------- calibration

std::array<double, kRenderCoefficients> render_counts(const WorkCounters& c) {
  return {double(c.bricks_rendered), double(c.bricks_marched),   double(c.footprint_pixels),
          double(c.rays_cast),       double(c.segments),         double(c.empty_segments),
          double(c.shaded_segments), double(c.visible_segments), double(c.pixels_blended)};
}

double isolated_ops(const CostModel& model, const WorkCounters& c) {
  const std::array<double, kRenderCoefficients> n = render_counts(c);
  const std::array<double, kRenderCoefficients> k = render_coefficients(model);
  double ops = 0;
  for (size_t j = 0; j < kRenderCoefficients; ++j) ops += k[j] * n[j];
  return ops;
}

const std::array<const char*, kRenderCoefficients>& render_coefficient_names() {
  static const std::array<const char*, kRenderCoefficients> names = [] {
    std::array<const char*, kRenderCoefficients> out{};
    for (size_t j = 0; j < kRenderCoefficients; ++j) out[j] = kCoefficients[j].name;
    return out;
  }();
  return names;
}

std::array<double, kRenderCoefficients> render_coefficients(const CostModel& model) {
  std::array<double, kRenderCoefficients> out{};
  for (size_t j = 0; j < kRenderCoefficients; ++j) out[j] = model.*(kCoefficients[j].member);
  return out;
}

std::string host_cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("model name", 0) != 0) continue;
    const size_t colon = line.find(':');
    if (colon == std::string::npos) continue;
    const size_t start = line.find_first_not_of(" \t", colon + 1);
    if (start != std::string::npos) return line.substr(start);
  }
  return "unknown CPU";
}

namespace {

using Clock = std::chrono::steady_clock;

double ns_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::nano>(b - a).count();
}

// Results the optimiser must not drop (the timed calls have no other visible effect).
volatile size_t g_sink = 0;

// A shared buffer with about half of its pixels exactly opaque, in 8x8 blocks chosen by a hash:
// rays of those pixels are skipped (rays_skipped_occluded), which separates the cost of a ray
// marched from that of a footprint pixel. Blocks rather than single pixels, because opaque
// regions in a real frame are contiguous (branch prediction sees the same thing).
FloatImage partly_opaque_buffer(int width, int height) {
  FloatImage image(width, height);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      uint32_t h = uint32_t(x / 8) * 73856093u ^ uint32_t(y / 8) * 19349663u;
      h ^= h >> 13;
      h *= 0x5bd1e995u;
      h ^= h >> 15;
      if (h & 1u) image.at(x, y) = RgbT{0, 0, 0, 0};
    }
  return image;
}

std::string on_off(bool v) { return v ? "on" : "off"; }

// The timing of every brick of one variant. A pass renders the variant's bricks once each, in
// visibility order, so that a brick meets the caches as it does in a frame (its data streamed
// from memory, not left warm by its own previous run). The minimum per brick over the passes is
// kept: noise on a shared machine only ever adds. The counters must be the same in every pass
// (the kernel is deterministic).
class VariantTiming {
 public:
  VariantTiming(const FrameContext& ctx, const std::vector<int64_t>& order,
                const FloatImage& shared, bool blend_rows, size_t variant)
      : ctx_(ctx), order_(order), shared_(shared), blend_rows_(blend_rows), variant_(variant),
        render_ns_(order.size(), std::numeric_limits<double>::infinity()),
        blend_ns_(order.size(), std::numeric_limits<double>::infinity()),
        counters_(order.size()), blended_(order.size(), 0),
        // Blends go to a scratch image: the measured shared buffer must stay as it is. Blending
        // the same tiles over and over only drives its T to 0, which costs the same.
        scratch_(blend_rows ? FloatImage(shared.width(), shared.height()) : FloatImage()) {}

  void pass() {
    const float opaque_t = ctx_.params.opaque_transmittance();
    for (size_t i = 0; i < order_.size(); ++i) {
      const Brick& brick = ctx_.volume->brick(order_[i]);
      WorkCounters wc;
      const Clock::time_point t0 = Clock::now();
      TileImage tile = render_brick(ctx_, brick, &shared_, wc);
      const Clock::time_point t1 = Clock::now();
      render_ns_[i] = std::min(render_ns_[i], ns_between(t0, t1));
      if (passes_ == 0)
        counters_[i] = wc;
      else if (!(counters_[i] == wc))
        throw InternalError("calibration: brick " + std::to_string(order_[i]) +
                            " counted different work in two passes: " + counters_[i].to_string() +
                            " vs " + wc.to_string());
      if (blend_rows_ && !tile.rect().empty()) {
        const Clock::time_point t2 = Clock::now();
        const int64_t pixels = blend_into_shared(scratch_, tile, opaque_t).pixels;
        const Clock::time_point t3 = Clock::now();
        blend_ns_[i] = std::min(blend_ns_[i], ns_between(t2, t3));
        blended_[i] = uint64_t(pixels);
      }
      g_sink = g_sink + tile.pixels().size();
    }
    ++passes_;
  }

  // One row per brick rendered and one per brick blended.
  void append_rows(std::vector<CalibrationRow>& rows) const {
    for (size_t i = 0; i < order_.size(); ++i) {
      rows.push_back(CalibrationRow{variant_, counters_[i], render_ns_[i], 0});
      if (blended_[i] > 0) {
        WorkCounters b;
        b.pixels_blended = blended_[i];
        rows.push_back(CalibrationRow{variant_, b, blend_ns_[i], 0});
      }
    }
  }

 private:
  FrameContext ctx_;
  const std::vector<int64_t>& order_;
  const FloatImage& shared_;
  bool blend_rows_;
  size_t variant_;
  int passes_ = 0;
  std::vector<double> render_ns_, blend_ns_;
  std::vector<WorkCounters> counters_;
  std::vector<uint64_t> blended_;
  FloatImage scratch_;
};

// A copy of the part `rect` of an image.
TileImage crop(const FloatImage& image, const Rect& rect) {
  TileImage out(rect);
  for (int y = rect.y0; y < rect.y1; ++y)
    std::copy(&image.at(rect.x0, y), &image.at(rect.x0, y) + rect.width(), out.row(y));
  return out;
}

// Minimum over `repeats` runs of `fn`, nanoseconds.
template <typename Fn>
double min_time(int repeats, Fn&& fn) {
  double best = std::numeric_limits<double>::infinity();
  for (int r = 0; r < repeats; ++r) {
    const Clock::time_point t0 = Clock::now();
    fn();
    const Clock::time_point t1 = Clock::now();
    best = std::min(best, ns_between(t0, t1));
  }
  return best;
}

// Accumulates one micro-benchmark over fragments and scenes.
struct MicroTotals {
  std::map<std::string, MicroBenchmark> by_name;
  std::vector<std::string> order;
  double lzo_raw_bytes = 0, lzo_encoded_bytes = 0;  // fragment sizes, raw and as sent with LZO
  void add(const std::string& name, const std::string& coefficient, const std::string& unit,
           double units, double ns) {
    auto [it, inserted] = by_name.try_emplace(name, MicroBenchmark{name, coefficient, unit, 0, 0});
    if (inserted) order.push_back(name);
    it->second.units += units;
    it->second.ns += ns;
  }
};

// The communication-side benchmarks on one real rendered frame: its 4x4 grid of tiles are the
// fragments (rendered pixels, transparent background and all, as a node would send them).
void communication_benchmarks(const FloatImage& frame, float opaque_t, int repeats,
                              MicroTotals& totals) {
  const int reps = std::max(repeats, 5);
  std::vector<Fragment> fragments;
  const int gx = 4, gy = 4;
  for (int j = 0; j < gy; ++j)
    for (int i = 0; i < gx; ++i) {
      const Rect r{frame.width() * i / gx, frame.height() * j / gy, frame.width() * (i + 1) / gx,
                   frame.height() * (j + 1) / gy};
      if (r.empty()) continue;
      fragments.push_back(Fragment{0, 0, crop(frame, r)});
    }
  for (const Fragment& f : fragments) {
    const Rect& r = f.image.rect();
    const double pixels = double(r.area());
    const double raw = double(raw_fragment_bytes(r));

    TileImage acc(r);
    int64_t composited = 0;
    const double composite_ns =
        min_time(reps, [&] { composited = composite_under(acc, f.image, opaque_t); });
    totals.add("composite_under", "per_composited_pixel", "pixel", double(composited),
               composite_ns);

    totals.add("quantize_tile", "per_quantized_pixel", "pixel", pixels, min_time(reps, [&] {
                 g_sink = g_sink + quantize_tile(0, f.image).rgb.size();
               }));

    std::vector<std::byte> raw_bytes;
    const double encode_raw_ns =
        min_time(reps, [&] { raw_bytes = encode_fragment(f, FragmentEncoding::Raw); });
    const double decode_raw_ns = min_time(reps, [&] {
      g_sink = g_sink + decode_fragment(raw_bytes).image.pixels().size();
    });
    totals.add("encode_fragment(Raw)", "", "raw byte", raw, encode_raw_ns);
    totals.add("decode_fragment(Raw)", "", "raw byte", raw, decode_raw_ns);
    // One coefficient prices a raw copy into and out of a message: the mean of both directions.
    totals.add("raw copy (encode+decode)/2", "per_encoded_byte", "raw byte", 2 * raw,
               encode_raw_ns + decode_raw_ns);

    std::vector<std::byte> lzo_bytes;
    const double encode_lzo_ns =
        min_time(reps, [&] { lzo_bytes = encode_fragment(f, FragmentEncoding::Lzo); });
    const double decode_lzo_ns = min_time(reps, [&] {
      g_sink = g_sink + decode_fragment(lzo_bytes).image.pixels().size();
    });
    // The simulator charges these per raw byte instead of the raw copy, so they include the
    // serialisation around LZO, as the measured encoder and decoder do.
    totals.add("encode_fragment(Lzo)", "per_lzo_compressed_byte", "raw byte", raw, encode_lzo_ns);
    totals.add("decode_fragment(Lzo)", "per_lzo_decompressed_byte", "raw byte", raw,
               decode_lzo_ns);
    totals.lzo_raw_bytes += raw;
    totals.lzo_encoded_bytes += double(lzo_bytes.size());

    // LZO alone on the pixel bytes, for reference.
    std::vector<std::byte> payload(raw_bytes.begin() + kFragmentHeaderBytes, raw_bytes.end());
    std::vector<std::byte> packed;
    totals.add("lzo_compress", "", "input byte", double(payload.size()),
               min_time(reps, [&] { packed = lzo_compress(payload); }));
    totals.add("lzo_decompress", "", "output byte", double(payload.size()), min_time(reps, [&] {
                 g_sink = g_sink + lzo_decompress(packed, payload.size()).size();
               }));
    std::vector<std::byte> copy(payload.size());
    totals.add("memcpy", "", "byte", double(payload.size()), min_time(reps, [&] {
                 std::memcpy(copy.data(), payload.data(), payload.size());
                 g_sink = g_sink + size_t(copy[copy.size() / 2]);
               }));
  }

  // Span scans, on the frame as rendered (few opaque pixels) and with half of it opaque in
  // blocks (many spans): the cost per pixel depends on how often a run starts.
  FloatImage opaque = frame;
  const FloatImage pattern = partly_opaque_buffer(frame.width(), frame.height());
  for (size_t i = 0; i < opaque.pixels().size(); ++i)
    if (pattern.pixels()[i].t == 0) opaque.pixels()[i] = pattern.pixels()[i];
  std::vector<Span> spans;
  for (const FloatImage* image : {&frame, static_cast<const FloatImage*>(&opaque)}) {
    double best = std::numeric_limits<double>::infinity();
    for (int r = 0; r < reps; ++r) {
      OcclusionTracker tracker(image->bounds());  // fresh: every scan finds every run
      const Clock::time_point t0 = Clock::now();
      spans = tracker.scan(*image);
      const Clock::time_point t1 = Clock::now();
      best = std::min(best, ns_between(t0, t1));
    }
    totals.add("OcclusionTracker::scan", "per_scanned_pixel", "pixel",
               double(image->bounds().area()), best);
  }
  FloatImage receiver = frame;
  int64_t applied = 0;
  const double apply_ns = min_time(reps, [&] { applied = apply_spans(receiver, spans); });
  totals.add("apply_spans", "per_span_pixel_applied", "pixel", double(applied), apply_ns);
}


double cpu_clock_ns(clockid_t clock) {
  timespec ts{};
  SL_CHECK_EQ(::clock_gettime(clock, &ts), 0);
  return double(ts.tv_sec) * 1e9 + double(ts.tv_nsec);
}

// CPU time of every thread of the process: while render_node runs, the render threads' busy
// time (the caller sleeps in join).
double process_cpu_ns() { return cpu_clock_ns(CLOCK_PROCESS_CPUTIME_ID); }
double thread_cpu_ns() { return cpu_clock_ns(CLOCK_THREAD_CPUTIME_ID); }

// Render threads of a node of this project's 2-core machines (and of the paper's dual-Opteron
// nodes): the whole frames are timed on one and on this many.
constexpr int kNodeThreads = 2;

// Whole frames of one scene and step, on each of `thread_counts` render threads. time() renders
// one frame per thread count; the caller spreads its calls over the brick passes, so that a spell
// of load from other processes spoils few of them. result() keeps per thread count the frame of
// least core time, as the brick rows keep each brick's least time (load only ever adds), with
// its own counters: on two threads a brick may be rendered before the bricks in front of it are
// blended, so the rays skipped can differ from frame to frame. The wall time is that frame's.
class FrameTimer {
 public:
  FrameTimer(std::string label, double step, const FrameContext& ctx, std::vector<int64_t> order,
             int width, int height, std::vector<int> thread_counts = {1, kNodeThreads})
      : label_(std::move(label)), step_(step), ctx_(ctx), order_(std::move(order)),
        empty_(width, height), thread_counts_(std::move(thread_counts)),
        runs_(thread_counts_.size()) {}

  void time() {
    for (size_t t = 0; t < thread_counts_.size(); ++t) {
      FloatImage shared = empty_;
      const double c0 = process_cpu_ns();
      const Clock::time_point w0 = Clock::now();
      const WorkCounters counters = render_node(ctx_, order_, shared, thread_counts_[t]);
      const double wall = ns_between(w0, Clock::now());
      runs_[t].push_back(Run{process_cpu_ns() - c0, wall, counters});
      g_sink = g_sink + shared.pixels().size();
    }
  }

  std::vector<FrameCheck> result() const {
    std::vector<FrameCheck> out;
    for (size_t t = 0; t < thread_counts_.size(); ++t) {
      const std::vector<Run>& v = runs_[t];
      SL_CHECK(!v.empty());
      const Run& best = *std::min_element(
          v.begin(), v.end(), [](const Run& a, const Run& b) { return a.core_ns < b.core_ns; });
      out.push_back(FrameCheck{FitSummary{label_, v.size(), best.core_ns, 0}, thread_counts_[t],
                               step_, best.wall_ns, best.counters});
    }
    return out;
  }

 private:
  struct Run {
    double core_ns, wall_ns;
    WorkCounters counters;
  };
  std::string label_;
  double step_;
  FrameContext ctx_;
  std::vector<int64_t> order_;
  FloatImage empty_;
  std::vector<int> thread_counts_;
  std::vector<std::vector<Run>> runs_;
};

// The communication thread's wake-ups: frames on two render threads (this machine's cores) with
// the calling thread polling as kernel/node_frame.cpp's exchange_while_rendering does (wait up
// to NodeFrameSettings::poll or until `threshold` pixels have turned opaque, a non-blocking
// receive probe under the blend lock, take_new_opaque), no spans to send. The caller's own CPU
// time over its wake-ups is per_poll; alternating frames without the poller give the render
// threads' CPU time without it, so that what the polling costs them shows (for reference: it is
// small against the noise of a frame).
struct PollTotals {
  double wakeups = 0, poll_ns = 0;       // over every polled frame
  // Render threads' CPU time, polled - quiet frame (medians), summed over scenes, and the
  // wake-ups of one polled frame, summed the same way.
  double render_extra_ns = 0, render_extra_wakeups = 0;
};

void poll_benchmark(const FrameContext& ctx, const std::vector<int64_t>& order, int width,
                    int height, int repeats, PollTotals& totals) {
  const NodeFrameSettings settings;
  const int threads = kNodeThreads;
  LoopbackNetwork network(1, LoopbackNetwork::Mode::Threaded);
  Communicator& comm = network.endpoint(0);
  std::vector<double> quiet, polled;
  double frame_wakeups = 0;
  for (int r = 0; r < std::max(repeats, 3); ++r) {
    {
      FloatImage shared(width, height);
      const double c0 = process_cpu_ns();
      render_node(ctx, order, shared, threads);
      quiet.push_back(process_cpu_ns() - c0);
    }
    FloatImage shared(width, height);
    const double c0 = process_cpu_ns();
    double poll_ns = 0, wakeups = 0;
    {
      NodeRenderJob job(ctx, order, shared, threads);
      const double p0 = thread_cpu_ns();
      int64_t opaque = 0;
      for (bool last = false; !last; wakeups += 1) {
        last = job.finished();
        job.wait(settings.poll, std::max<int64_t>(1, settings.threshold - opaque));
        job.locked([&] {
          while (std::optional<Message> m = comm.try_receive(kSpanTag))
            g_sink = g_sink + m->payload.size();
        });
        opaque += job.take_new_opaque();
        if (opaque >= settings.threshold) opaque = 0;
      }
      poll_ns = thread_cpu_ns() - p0;
      job.join();
    }
    polled.push_back(process_cpu_ns() - c0 - poll_ns);
    totals.wakeups += wakeups;
    totals.poll_ns += poll_ns;
    frame_wakeups = wakeups;
  }
  std::sort(quiet.begin(), quiet.end());
  std::sort(polled.begin(), polled.end());
  totals.render_extra_ns += polled[polled.size() / 2] - quiet[quiet.size() / 2];
  totals.render_extra_wakeups += frame_wakeups;
}

// per_brick_in_frame, measured: what frames cost beyond the same bricks and blends timed one by
// one (FrameCheck::bricks_alone_ns), per brick; least squares with x >= 0 over the frame rows
// that have that time, in absolute time. A model-free figure: it does not depend on how the
// coefficients share out the bricks' own time.
double per_brick_in_frame(const std::vector<FrameCheck>& frames, FrameTermFit& fit) {
  double ab = 0, aa = 0;
  for (const FrameCheck& f : frames) {
    if (f.bricks_alone_ns < 0) continue;
    const double excess = f.fit.measured_ns - f.bricks_alone_ns;
    const double bricks = double(f.counters.bricks_rendered);
    fit.measured_rows += 1;
    fit.excess_ns += excess;
    ab += bricks * excess;
    aa += bricks * bricks;
  }
  return aa > 0 ? std::max(0.0, ab / aa) : 0.0;
}

// A row of one stage of the render fit: counters, measured time, weight.
struct StageRow {
  WorkCounters counters;
  double ns;
  double weight;
};

// One stage of the render fit: NNLS of the rows' time less what the coefficients of the stages
// before price (those of m not yet fitted are still 0), over the render_counts columns `free`.
// Sets those coefficients in m and their diagnostics in result. A stage without rows leaves its
// coefficients at 0.
void fit_stage(const std::vector<StageRow>& rows, const std::vector<size_t>& free, CostModel& m,
               CalibrationResult& result) {
  for (size_t j : free) SL_CHECK_EQ(m.*(kCoefficients[j].member), 0.0);
  if (rows.empty()) {
    for (size_t j : free) result.at_bound[j] = true;
    return;
  }
  std::vector<std::vector<double>> a;
  std::vector<double> b;
  for (const StageRow& r : rows) {
    const std::array<double, kRenderCoefficients> n = render_counts(r.counters);
    std::vector<double>& row = a.emplace_back();
    for (size_t j : free) row.push_back(r.weight * n[j]);
    b.push_back(r.weight * (r.ns - isolated_ops(m, r.counters)));
  }
  const NnlsFit fit = solve_nnls(a, b);
  const std::vector<double> ls = solve_least_squares(a, b);
  for (size_t k = 0; k < free.size(); ++k) {
    m.*(kCoefficients[free[k]].member) = fit.x[k];
    result.unconstrained[free[k]] = ls[k];
    result.at_bound[free[k]] = fit.at_bound[k];
  }
}

// The weight of a frame row: sum over frame rows of (w b)^2 = sum over the other rows of b^2,
// over brick rows: the frames together count as much as the bricks together.
double frame_row_weight(const std::vector<CalibrationRow>& rows,
                        const std::vector<FrameCheck>& frames) {
  double brick_sq = 0, frame_sq = 0;
  for (const CalibrationRow& r : rows)
    if (r.counters.bricks_rendered > 0) brick_sq += r.ns * r.ns;
  for (const FrameCheck& f : frames) frame_sq += f.fit.measured_ns * f.fit.measured_ns;
  return frame_sq > 0 ? std::sqrt(brick_sq / frame_sq) : 0.0;
}

// The step of `steps` closest to `step`.
size_t nearest_step(const std::vector<double>& steps, double step) {
  size_t best = 0;
  for (size_t k = 1; k < steps.size(); ++k)
    if (std::abs(steps[k] - step) < std::abs(steps[best] - step)) best = k;
  return best;
}

std::string scene_label(const SceneSpec& scene) {
  return scene.name.empty() ? scene.dataset.label() : scene.name;
}
}  // namespace

void summarize_fit(const CostModel& model, CalibrationResult& result) {
  for (FitSummary& s : result.variants) {
    s.rows = 0;
    s.measured_ns = s.predicted_ns = 0;
  }
  for (FitSummary& s : result.scenes) {
    s.rows = 0;
    s.measured_ns = s.predicted_ns = 0;
  }
  result.total = FitSummary{"all", 0, 0, 0};
  double brick_sq = 0, blend_sq = 0, brick_sum = 0;
  size_t bricks = 0, blends = 0;
  // Variant labels start with the scene's name up to the first " | ".
  auto scene_of = [&](size_t variant) -> FitSummary* {
    const std::string& label = result.variants[variant].label;
    const std::string name = label.substr(0, label.find(" | "));
    for (FitSummary& s : result.scenes)
      if (s.label == name) return &s;
    return nullptr;
  };
  for (CalibrationRow& row : result.rows) {
    row.predicted_ns = isolated_ops(model, row.counters);
    const double d = row.predicted_ns - row.ns;
    for (FitSummary* s : {&result.variants[row.variant], scene_of(row.variant), &result.total}) {
      if (!s) continue;
      s->rows += 1;
      s->measured_ns += row.ns;
      s->predicted_ns += row.predicted_ns;
    }
    if (row.counters.bricks_rendered > 0) {
      brick_sq += d * d;
      brick_sum += row.ns;
      ++bricks;
    } else {
      blend_sq += d * d;
      ++blends;
    }
  }
  result.brick_rms_ns = bricks ? std::sqrt(brick_sq / double(bricks)) : 0.0;
  result.brick_mean_ns = bricks ? brick_sum / double(bricks) : 0.0;
  result.blend_rms_ns = blends ? std::sqrt(blend_sq / double(blends)) : 0.0;
}

CalibrationResult calibrate(const CalibrationOptions& options) {
  const SourceLocation where{"<calibration>", 0, ""};
  if (options.scenes.empty()) throw UserError(where, "no scenes to calibrate on");
  if (options.repeats < 1) throw UserError(SourceLocation{"", 0, "--repeats"}, "must be >= 1");
  if (options.width < 1 || options.height < 1)
    throw UserError(SourceLocation{"", 0, "--size"}, "image size must be >= 1 per side");
  if (options.steps.empty()) throw UserError(where, "no steps to calibrate on");
  auto progress = [&](const std::string& line) {
    if (options.progress) options.progress(line);
  };

  for (const SceneSpec& h : options.held_out)
    for (const SceneSpec& c : options.scenes)
      if (scene_label(h) == scene_label(c))
        throw UserError(where, "scene '" + scene_label(h) +
                                   "' is both a calibration scene and a held-out one");

  CalibrationResult result;
  MicroTotals micro;
  PollTotals poll;
  const FloatImage half_opaque_buffer = partly_opaque_buffer(options.width, options.height);
  FloatImage opaque_buffer(options.width, options.height);
  for (RgbT& p : opaque_buffer.pixels()) p = RgbT{0, 0, 0, 0};
  const FloatImage empty_buffer(options.width, options.height);
  for (size_t s = 0; s < options.scenes.size(); ++s) {
    SceneSpec scene = options.scenes[s];
    scene.width = options.width;
    scene.height = options.height;
    std::string name = scene_label(scene);
    // Two scenes of one name would share a summary; keep them apart.
    for (const FitSummary& other : result.scenes)
      if (other.label == name) name += " #" + std::to_string(s + 1);
    result.scenes.push_back(FitSummary{name, 0, 0, 0});
    const std::unique_ptr<VolumeSource> source = open_dataset(scene.dataset);
    const VolumeInfo& info = source->info();
    // The micro-benchmarks use the frame at the step closest to the scene's own.
    // So does the whole-frame check, which the render fit leaves out (its frame rows are the
    // frames at the other steps).
    const size_t frame_step = nearest_step(options.steps, scene.step);
    for (size_t k = 0; k < options.steps.size(); ++k) {
      const double step = options.steps[k];
      if (!(step > 0) || !std::isfinite(step))
        throw UserError(where, "calibration steps must be finite and > 0");
      scene.step = step;
      RendererOptions ro = scene.renderer;
      ro.params.step_mm = resolve_step_mm(scene, info);
      ro.build_threads = 1;
      const Renderer renderer(*source, scene.transfer_function, ro);
      const Camera camera = make_camera(scene.camera, info, scene.width, scene.height);
      const std::vector<int64_t> order = renderer.visible_order(camera);
      const FrameContext base = renderer.context(camera);
      const Clock::time_point t0 = Clock::now();
      const size_t rows_before = result.rows.size();
      std::vector<VariantTiming> timings;
      auto add_variant = [&](bool shading, bool empty_skip, const FloatImage& buffer,
                             const char* buffer_name, bool blend_rows, bool shading_skip = true) {
        FrameContext ctx = base;
        ctx.params.shading.enabled = shading;
        ctx.params.empty_skip = empty_skip;
        ctx.params.shading_skip = shading_skip;
        ctx.params.skip_opaque = true;  // the opaque buffers are there to be skipped
        std::ostringstream label;
        label << name << " | step " << step << " | shading " << on_off(shading)
              << (shading_skip ? "" : " (every segment)") << " | empty skip "
              << on_off(empty_skip) << " | buffer " << buffer_name;
        result.variants.push_back(FitSummary{label.str(), 0, 0, 0});
        timings.emplace_back(ctx, order, buffer, blend_rows, result.variants.size() - 1);
      };
      const bool shading0 = base.params.shading.enabled, empty0 = base.params.empty_skip;
      // The first variant has the scene's own settings (but for skip_opaque, which an empty
      // buffer does not exercise) and an empty buffer: the frame's bricks and blends, alone.
      const size_t own_variant = result.variants.size();
      const bool own_timed_alone = base.params.shading_skip;
      for (const bool shading : {shading0, !shading0}) {
        if (shading != shading0 && !options.vary_shading) continue;
        for (const bool empty_skip : {empty0, !empty0}) {
          if (empty_skip != empty0 && !options.vary_empty_skip) continue;
          // Blending does not depend on the rendering variant: the empty-buffer variants give
          // enough blend rows.
          add_variant(shading, empty_skip, empty_buffer, "empty", true);
          if (options.partly_opaque)
            add_variant(shading, empty_skip, half_opaque_buffer, "half opaque", false);
          // Shading every segment, transparent ones too: shaded and visible segments part, so
          // the fit can tell the gradient's cost from the compositing's.
          if (shading && options.vary_shading_skip)
            add_variant(shading, empty_skip, empty_buffer, "empty", false, false);
        }
      }
      // Every ray skipped: the bricks' fixed cost and the footprint's ray set-up alone. Shading
      // and empty skipping do not matter without rays, so once per step.
      if (options.fully_opaque) add_variant(shading0, empty0, opaque_buffer, "opaque", false);
      // Passes interleaved over the variants: each variant's passes are spread over the whole
      // step, so that a spell of load from other processes does not spoil all of them.
      FrameTimer frames(name, step, base, order, scene.width, scene.height);
      std::optional<FrameTimer> oversubscribed;
      if (k == frame_step && options.oversubscribed_threads > 0)
        oversubscribed.emplace(name, step, base, order, scene.width, scene.height,
                               std::vector<int>{options.oversubscribed_threads});
      for (int pass = 0; pass < options.repeats; ++pass) {
        for (VariantTiming& t : timings) t.pass();
        frames.time();
        if (oversubscribed) oversubscribed->time();
      }
      for (const VariantTiming& t : timings) t.append_rows(result.rows);
      std::ostringstream line;
      line << name << ": step " << step << " (" << ro.params.step_mm << " mm), " << order.size()
           << " bricks, " << (result.rows.size() - rows_before) << " rows, "
           << ns_between(t0, Clock::now()) * 1e-9 << " s";
      progress(line.str());
      const Clock::time_point t1 = Clock::now();
      std::vector<FrameCheck> checks = frames.result();
      if (own_timed_alone) {
        double alone = 0;
        for (size_t r = rows_before; r < result.rows.size(); ++r)
          if (result.rows[r].variant == own_variant) alone += result.rows[r].ns;
        for (FrameCheck& c : checks) c.bricks_alone_ns = alone;
      }
      std::vector<FrameCheck>& into = k == frame_step ? result.frames : result.frame_rows;
      into.insert(into.end(), checks.begin(), checks.end());
      if (oversubscribed) {
        const std::vector<FrameCheck> over = oversubscribed->result();
        result.oversubscribed.insert(result.oversubscribed.end(), over.begin(), over.end());
      }
      if (k == frame_step) {
        const FloatImage frame = renderer.render(camera, 1);
        communication_benchmarks(frame, ro.params.opaque_transmittance(), options.repeats, micro);
        poll_benchmark(base, order, scene.width, scene.height, options.repeats, poll);
      }
      if (k == frame_step)
        progress(name + ": communication micro-benchmarks, " +
                 std::to_string(ns_between(t1, Clock::now()) * 1e-9) + " s");
    }
  }

  // The render fit, after per_brick_in_frame (which the frame rows then leave out).
  CostModel& m = result.model;
  FrameTermFit& frame_fit = result.frame_term;
  m.per_brick_in_frame = per_brick_in_frame(result.frame_rows, frame_fit);
  // In three stages, each on the rows that time its coefficients alone or with those of the
  // stages before: blending on the blend rows (a frame blends each footprint pixel once, so its
  // rows cannot tell blending from footprint pixels); per_brick and per_footprint_pixel on the
  // bricks with no ray marched (every ray skipped, as behind the fully opaque buffers: a scene's
  // frames all have the same bricks and footprints, so they cannot tell those two apart); the
  // marching coefficients on the other bricks and the frames.
  std::vector<StageRow> blends, unmarched, marched;
  for (const CalibrationRow& row : result.rows) {
    const WorkCounters& c = row.counters;
    (c.bricks_rendered == 0 ? blends : c.bricks_marched == 0 ? unmarched : marched)
        .push_back(StageRow{c, row.ns, 1.0});
  }
  frame_fit.rows = result.frame_rows.size();
  frame_fit.weight = frame_row_weight(result.rows, result.frame_rows);
  for (const FrameCheck& f : result.frame_rows)
    marched.push_back(StageRow{
        f.counters, f.fit.measured_ns - m.per_brick_in_frame * double(f.counters.bricks_rendered),
        frame_fit.weight});
  fit_stage(blends, {8}, m, result);
  fit_stage(unmarched, {0, 2}, m, result);
  fit_stage(marched, {1, 3, 4, 5, 6, 7}, m, result);
  micro.add("communication thread wake-up (its CPU time)", "per_poll", "wake-up", poll.wakeups,
            poll.poll_ns);
  micro.add("render threads' extra CPU per wake-up", "", "wake-up", poll.render_extra_wakeups,
            poll.render_extra_ns);
  for (const std::string& key : micro.order) {
    const MicroBenchmark& mb = micro.by_name.at(key);
    result.micro.push_back(mb);
    if (mb.coefficient.empty()) continue;
    const CoefficientInfo* info = find_coefficient(mb.coefficient);
    SL_CHECK(info != nullptr);
    m.*(info->member) = mb.ns_per_unit();
  }
  result.lzo_size_ratio =
      micro.lzo_raw_bytes > 0 ? micro.lzo_encoded_bytes / micro.lzo_raw_bytes : 0;
  summarize_fit(m, result);

  // Held out: measured only now that every coefficient is fitted, so nothing of theirs can
  // reach the fit. Their frames are all there is to time, so three times the repeats, round
  // robin over the scenes to spread them.
  struct HeldOut {
    SceneSpec scene;
    std::unique_ptr<VolumeSource> source;
    std::unique_ptr<Renderer> renderer;
    std::unique_ptr<Camera> camera;  // the frames' context points at it
    std::optional<FrameTimer> frames;
  };
  std::vector<HeldOut> held_out;
  for (const SceneSpec& spec : options.held_out) {
    HeldOut& h = held_out.emplace_back();
    h.scene = spec;
    h.scene.width = options.width;
    h.scene.height = options.height;
    h.source = open_dataset(h.scene.dataset);
    RendererOptions ro = h.scene.renderer;
    ro.params.step_mm = resolve_step_mm(h.scene, h.source->info());
    ro.build_threads = 1;
    h.renderer = std::make_unique<Renderer>(*h.source, h.scene.transfer_function, ro);
    h.camera = std::make_unique<Camera>(
        make_camera(h.scene.camera, h.source->info(), h.scene.width, h.scene.height));
    h.frames.emplace(scene_label(h.scene), h.scene.step, h.renderer->context(*h.camera),
                     h.renderer->visible_order(*h.camera), h.scene.width, h.scene.height);
  }
  if (!held_out.empty()) {
    const Clock::time_point t0 = Clock::now();
    for (int pass = 0; pass < 3 * options.repeats; ++pass)
      for (HeldOut& h : held_out) h.frames->time();
    for (const HeldOut& h : held_out) {
      const std::vector<FrameCheck> checks = h.frames->result();
      result.held_out_frames.insert(result.held_out_frames.end(), checks.begin(), checks.end());
    }
    progress("held-out scenes: whole frames, " +
             std::to_string(ns_between(t0, Clock::now()) * 1e-9) + " s");
  }
  for (std::vector<FrameCheck>* set :
       {&result.frame_rows, &result.frames, &result.held_out_frames, &result.oversubscribed})
    for (FrameCheck& f : *set) f.fit.predicted_ns = m.render_ops(f.counters);
  return result;
}

}  // namespace sortlast::sim

#endif  // SORTLAST_COST_MODEL_DECLARATIONS_ONLY
