// The cost model (sim/cost_model.h): pricing of work counters, its XML form, and the calibration
// that measures the coefficients on the host (`sortlast calibrate`).
//
// Calibration method. Render side: for each scene and each variant (step x shading x empty
// skipping x shared buffer: empty, half opaque in 8x8 blocks, fully opaque), every visible brick
// is rendered on its own with render_brick and timed with steady_clock; its private buffer is
// then blended onto a scratch frame and timed too. A pass renders all bricks of a variant once,
// front to back, so each brick's data comes from memory as in a frame; passes are interleaved
// over the variants of a step and the minimum per brick is kept. The rows (one per brick
// rendered, one per brick blended) are fitted by NNLS in absolute time, so that the big bricks
// that make up a frame's time weigh most. Communication side: micro-benchmarks on the real
// rendered frame of each scene cut into a 4x4 grid of fragments (see communication_benchmarks),
// priced per unit as the simulator charges them (sim/simulation.cpp).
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

#include "kernel/scene.h"
#include "kernel/work_counters.h"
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

// The render counters that CostModel::render_ops prices, in coefficient order: bricks, footprint
// pixels, rays cast, segments, empty segments, shaded segments, pixels blended.
inline constexpr size_t kRenderCoefficients = 8;
std::array<double, kRenderCoefficients> render_counts(const WorkCounters& c);
// The names of those coefficients ("per_brick", ...), and a model's values of them, in the
// same order.
const std::array<const char*, kRenderCoefficients>& render_coefficient_names();
std::array<double, kRenderCoefficients> render_coefficients(const CostModel& model);

struct CalibrationOptions {
  std::vector<SceneSpec> scenes;  // as loaded; the image size below replaces theirs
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

// A whole frame of a calibration scene (Renderer::render on one thread, at the calibration step
// nearest the scene's own) against the model's price of its counted work: the fit is over bricks
// rendered one by one, so this shows what rendering them inside a frame costs beyond that.
// fit: label the scene's, rows the frames timed, measured_ns their median, predicted_ns
// CostModel::render_ops(counters) with the fitted model.
struct FrameCheck {
  FitSummary fit;
  WorkCounters counters;  // of the frame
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
  std::vector<FrameCheck> frames;  // one per scene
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

#include "kernel/compositing.h"
#include "kernel/dataset.h"
#include "kernel/error.h"
#include "kernel/fragment_codec.h"
#include "kernel/image.h"
#include "kernel/node_renderer.h"
#include "kernel/occlusion.h"
#include "kernel/raycaster.h"
#include "kernel/renderer.h"
#include "kernel/xml.h"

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
constexpr std::array<CoefficientInfo, 15> kCoefficients{{
    {"per_brick", &CostModel::per_brick, "brick"},
    {"per_footprint_pixel", &CostModel::per_footprint_pixel, "footprint pixel"},
    {"per_ray", &CostModel::per_ray, "ray marched"},
    {"per_segment", &CostModel::per_segment, "classified segment"},
    {"per_empty_segment", &CostModel::per_empty_segment, "empty segment"},
    {"per_shaded_segment", &CostModel::per_shaded_segment, "shaded segment"},
    {"per_visible_segment", &CostModel::per_visible_segment, "visible segment"},
    {"per_pixel_blended", &CostModel::per_pixel_blended, "blended pixel"},
    {"per_composited_pixel", &CostModel::per_composited_pixel, "composited pixel"},
    {"per_quantized_pixel", &CostModel::per_quantized_pixel, "quantized pixel"},
    {"per_encoded_byte", &CostModel::per_encoded_byte, "raw byte"},
    {"per_lzo_compressed_byte", &CostModel::per_lzo_compressed_byte, "LZO input byte"},
    {"per_lzo_decompressed_byte", &CostModel::per_lzo_decompressed_byte, "LZO output byte"},
    {"per_scanned_pixel", &CostModel::per_scanned_pixel, "scanned pixel"},
    {"per_span_pixel_applied", &CostModel::per_span_pixel_applied, "span pixel"},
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
  m.source =
      "defaults: sortlast calibrate --repeats 5 --threads 1 --size 512x384 (default scenes), "
      "2026-12-14 04:22 UTC, Intel(R) Xeon(R) Processor (2 cores, KVM), AVX-512 marcher; render "
      "fit: scene totals +2.2 % (head CT) and -2.6 % (supernova), per-brick RMS 109 us of a mean "
      "442 us";
  return m;
}

double CostModel::render_ops(const WorkCounters& c) const {
  const std::array<double, kRenderCoefficients> n = render_counts(c);
  const std::array<double, kRenderCoefficients> k = render_coefficients(*this);
  double ops = 0;
  for (size_t j = 0; j < kRenderCoefficients; ++j) ops += k[j] * n[j];
  return ops;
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
  return {double(c.bricks_rendered), double(c.footprint_pixels), double(c.rays_cast),
          double(c.segments),        double(c.empty_segments),   double(c.shaded_segments),
          double(c.visible_segments), double(c.pixels_blended)};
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
    row.predicted_ns = model.render_ops(row.counters);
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

  CalibrationResult result;
  MicroTotals micro;
  const FloatImage half_opaque_buffer = partly_opaque_buffer(options.width, options.height);
  FloatImage opaque_buffer(options.width, options.height);
  for (RgbT& p : opaque_buffer.pixels()) p = RgbT{0, 0, 0, 0};
  const FloatImage empty_buffer(options.width, options.height);
  for (size_t s = 0; s < options.scenes.size(); ++s) {
    SceneSpec scene = options.scenes[s];
    scene.width = options.width;
    scene.height = options.height;
    std::string name = scene.name.empty() ? scene.dataset.label() : scene.name;
    // Two scenes of one name would share a summary; keep them apart.
    for (const FitSummary& other : result.scenes)
      if (other.label == name) name += " #" + std::to_string(s + 1);
    result.scenes.push_back(FitSummary{name, 0, 0, 0});
    const std::unique_ptr<VolumeSource> source = open_dataset(scene.dataset);
    const VolumeInfo& info = source->info();
    // The micro-benchmarks use the frame at the step closest to the scene's own.
    size_t frame_step = 0;
    for (size_t k = 1; k < options.steps.size(); ++k)
      if (std::abs(options.steps[k] - scene.step) <
          std::abs(options.steps[frame_step] - scene.step))
        frame_step = k;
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
      for (int pass = 0; pass < options.repeats; ++pass)
        for (VariantTiming& t : timings) t.pass();
      for (const VariantTiming& t : timings) t.append_rows(result.rows);
      std::ostringstream line;
      line << name << ": step " << step << " (" << ro.params.step_mm << " mm), " << order.size()
           << " bricks, " << (result.rows.size() - rows_before) << " rows, "
           << ns_between(t0, Clock::now()) * 1e-9 << " s";
      progress(line.str());
      if (k == frame_step) {
        const Clock::time_point t1 = Clock::now();
        FrameCheck check{FitSummary{name, size_t(options.repeats), 0, 0}, {}};
        FloatImage frame;
        std::vector<double> times;
        for (int pass = 0; pass < options.repeats; ++pass) {
          WorkCounters counters;
          const Clock::time_point f0 = Clock::now();
          frame = renderer.render(camera, 1, &counters);
          times.push_back(ns_between(f0, Clock::now()));
          check.counters = counters;  // the same work every pass (termination is private)
        }
        std::sort(times.begin(), times.end());
        check.fit.measured_ns = times[times.size() / 2];
        result.frames.push_back(check);
        communication_benchmarks(frame, ro.params.opaque_transmittance(), options.repeats, micro);
        progress(name + ": communication micro-benchmarks, " +
                 std::to_string(ns_between(t1, Clock::now()) * 1e-9) + " s");
      }
    }
  }

  // The render fit.
  std::vector<std::vector<double>> a;
  std::vector<double> b;
  a.reserve(result.rows.size());
  for (const CalibrationRow& row : result.rows) {
    const std::array<double, kRenderCoefficients> n = render_counts(row.counters);
    a.emplace_back(n.begin(), n.end());
    b.push_back(row.ns);
  }
  const NnlsFit fit = solve_nnls(a, b);
  const std::vector<double> ls = solve_least_squares(a, b);
  CostModel& m = result.model;
  for (size_t j = 0; j < kRenderCoefficients; ++j) {
    m.*(kCoefficients[j].member) = fit.x[j];
    result.unconstrained[j] = ls[j];
    result.at_bound[j] = fit.at_bound[j];
  }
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
  for (FrameCheck& f : result.frames) f.fit.predicted_ns = m.render_ops(f.counters);
  return result;
}

}  // namespace sortlast::sim

#endif  // SORTLAST_COST_MODEL_DECLARATIONS_ONLY
