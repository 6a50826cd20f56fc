// The cost model (sim/cost_model.h): the coefficients, their XML form, and the pricing of work
// counters. The calibration that measures the coefficients is sim/calibration.cpp.
#include "sim/cost_model.h"

#include <map>
#include <utility>
#include <sstream>

#include "kernel/util/error.h"
#include "kernel/util/number_text.h"
#include "kernel/util/atomic_file.h"
#include "kernel/util/xml.h"

namespace sortlast::sim {

namespace {

// -------------------------------------------------------------------------- the coefficients

// One coefficient of the XML form: its element name, the field, and the unit's denominator as
// written in the file's `per` attribute (checked on load, so a file says what it means).
// `fallback`: for a coefficient of a kind of work (nearest, post-classified segments), younger
// than the files, the coefficient of the count that work is a part of: the value it takes when a
// file does not give it, and the count render_counts takes the kind's out of (null: neither, and
// the file must give it, unless `zero_if_absent`: a term younger than the files whose absence
// means the file did not price that work apart, 0).
struct CoefficientInfo {
  const char* name;
  double CostModel::*member;
  const char* per;
  const char* fallback = nullptr;
  bool zero_if_absent = false;
};

// Render coefficients first, in render_counts() order.
constexpr std::array<CoefficientInfo, 26> kCoefficients{{
    {"per_brick", &CostModel::per_brick, "brick"},
    {"per_marched_brick", &CostModel::per_marched_brick, "brick marched"},
    {"per_footprint_pixel", &CostModel::per_footprint_pixel, "footprint pixel"},
    {"per_ray", &CostModel::per_ray, "ray marched"},
    {"per_segment", &CostModel::per_segment, "classified segment"},
    {"per_empty_segment", &CostModel::per_empty_segment, "empty segment"},
    {"per_empty_leap", &CostModel::per_empty_leap, "empty leap"},
    {"per_shaded_segment", &CostModel::per_shaded_segment, "shaded segment"},
    {"per_visible_segment", &CostModel::per_visible_segment, "visible segment"},
    {"per_lit_segment", &CostModel::per_lit_segment, "lit segment"},
    {"per_swept_cell", &CostModel::per_swept_cell, "brick cell swept", nullptr, true},
    {"per_shaded_swept_cell", &CostModel::per_shaded_swept_cell,
     "brick cell swept by shaded segments", nullptr, true},
    {"per_nearest_segment", &CostModel::per_nearest_segment, "classified nearest segment",
     "per_segment"},
    {"per_nearest_shaded_segment", &CostModel::per_nearest_shaded_segment,
     "shaded nearest segment", "per_shaded_segment"},
    {"per_post_segment", &CostModel::per_post_segment, "classified post-classified segment",
     "per_segment"},
    {"per_post_visible_segment", &CostModel::per_post_visible_segment,
     "visible post-classified segment", "per_visible_segment"},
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

// The file's text: one element per coefficient, in kCoefficients order.
std::string coefficients_xml(const CostModel& m) {
  std::ostringstream text;
  text << "<?xml version=\"1.0\"?>\n"
       << "<!-- sortlast cost model: every value is in ns per unit of work on one core of the "
          "calibration host\n     (1 reference operation = 1 ns; see sim/cost_model.h). -->\n"
       << "<cost_model source=\"" << escape_attribute(m.source) << "\">\n";
  for (const CoefficientInfo& c : kCoefficients)
    text << "  <coefficient name=\"" << c.name << "\" value=\"" << shortest_text(m.*(c.member))
         << "\" unit=\"ns\" per=\"" << c.per << "\"/>\n";
  text << "</cost_model>\n";
  return text.str();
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
  m.per_empty_leap = 0;  // not in that calibration: the counters are younger
  m.per_lit_segment = 0;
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
  // Nor were nearest segments told apart then: priced as trilinear ones, as a file without
  // these coefficients prices them (load()).
  m.per_nearest_segment = m.per_segment;
  m.per_nearest_shaded_segment = m.per_shaded_segment;
  // Nor post-classified ones from pre-integrated ones.
  m.per_post_segment = m.per_segment;
  m.per_post_visible_segment = m.per_visible_segment;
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
                      "coefficient '" + name + "' must be >= 0, got " + shortest_text(value));
    m.*(info->member) = value;
  }
  doc.finish();  // unknown elements and attributes, with their lines
  for (const CoefficientInfo& c : kCoefficients) {
    if (seen.count(c.name)) continue;
    if (c.zero_if_absent) {
      m.*(c.member) = 0;
      continue;
    }
    if (!c.fallback)
      throw UserError(root.where(), std::string("missing <coefficient name=\"") + c.name + "\">");
    m.*(c.member) = m.*(find_coefficient(c.fallback)->member);
  }
  m.source = path + ": " + source;
  return m;
}

CostModel CostModel::as_base_kinds() const {
  CostModel m = *this;
  for (const CoefficientInfo& c : kCoefficients)
    if (c.fallback) m.*(c.member) = m.*(find_coefficient(c.fallback)->member);
  return m;
}

void CostModel::save(const std::string& path) const {
  write_text_atomically(path, coefficients_xml(*this), "cost model");
}

std::array<double, kRenderCoefficients> render_counts(const WorkCounters& c) {
  // The priced counters, picked once from the one table of counters, so that a counter added
  // there is priced here (or the check below fails) instead of being silently left out.
  using Counter = uint64_t WorkCounters::*;
  static const std::array<Counter, kRenderCoefficients> priced = [] {
    std::array<Counter, kRenderCoefficients> out{};
    size_t j = 0;
    for (const WorkCounterField& f : work_counter_fields()) {
      if (f.member == &WorkCounters::rays_skipped_occluded ||
          f.member == &WorkCounters::rays_coarse ||
          f.member == &WorkCounters::early_terminations)
        continue;
      SL_CHECK_LT(j, kRenderCoefficients);
      out[j++] = f.member;
    }
    SL_CHECK_EQ(j, kRenderCoefficients);
    return out;
  }();
  // The kinds' counts and the counts they are a part of, from the coefficients' fallbacks
  // (kCoefficients is in render_counts order): {kind, whole}.
  static const std::vector<std::pair<size_t, size_t>> parts = [] {
    std::vector<std::pair<size_t, size_t>> out;
    for (size_t j = 0; j < kRenderCoefficients; ++j)
      if (const char* whole = kCoefficients[j].fallback)
        out.emplace_back(j, render_coefficient_index(whole));
    return out;
  }();
  std::array<double, kRenderCoefficients> n{};
  for (size_t j = 0; j < kRenderCoefficients; ++j) n[j] = double(c.*priced[j]);
  // A kind's segments are priced by its own coefficients, not also by the whole's.
  for (const auto& [kind, whole] : parts) n[whole] -= n[kind];
  return n;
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

double& render_coefficient(CostModel& model, size_t j) {
  SL_CHECK_LT(j, kRenderCoefficients);
  return model.*(kCoefficients[j].member);
}

size_t render_coefficient_index(const std::string& name) {
  for (size_t j = 0; j < kRenderCoefficients; ++j)
    if (name == kCoefficients[j].name) return j;
  throw_check_failure(__FILE__, __LINE__, "'" + name + "' is not a render coefficient");
}

std::vector<std::string> coefficient_names() {
  std::vector<std::string> names;
  for (const CoefficientInfo& c : kCoefficients) names.emplace_back(c.name);
  return names;
}

double* coefficient_field(CostModel& model, const std::string& name) {
  const CoefficientInfo* info = find_coefficient(name);
  return info ? &(model.*(info->member)) : nullptr;
}

const double* coefficient_field(const CostModel& model, const std::string& name) {
  return coefficient_field(const_cast<CostModel&>(model), name);
}

}  // namespace sortlast::sim
