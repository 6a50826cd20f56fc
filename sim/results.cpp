// Results files: results.csv (every column, for scripts), results.json (the same rows as
// objects, with the experiment and its paper values), results.md (the main columns, with the
// paper's values and the relative error next to the simulated ones). Numbers are written in the
// shortest form that reads back to the same double (shortest_text; at most 17 significant
// digits), so the CSV and JSON round-trip exactly.
#include "sim/results.h"

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <optional>
#include <set>
#include <system_error>
#include <string_view>
#include <variant>

#include <nlohmann/json.hpp>

#include "kernel/cluster/strategies/algorithms.h"
#include "kernel/util/error.h"
#include "kernel/util/number_text.h"
#include "kernel/util/atomic_file.h"

namespace sortlast::sim {

namespace {

namespace fs = std::filesystem;

using Cell = std::variant<std::string, int64_t, uint64_t, double>;

struct Column {
  const char* name;
  std::function<Cell(const ResultRow&)> get;
};

// The columns before the sweep's labels: what the configuration is.
const std::vector<Column>& head_columns() {
  static const std::vector<Column> columns = {
      {"backend", [](const ResultRow& r) { return Cell(r.backend); }},
      {"nodes", [](const ResultRow& r) { return Cell(int64_t(r.nodes)); }},
      {"cores_per_node", [](const ResultRow& r) { return Cell(int64_t(r.cores_per_node)); }},
      {"processors", [](const ResultRow& r) { return Cell(int64_t(r.processors)); }},
      {"algorithm", [](const ResultRow& r) { return Cell(r.algorithm); }},
      {"compression", [](const ResultRow& r) { return Cell(r.compression); }},
      {"transport", [](const ResultRow& r) { return Cell(r.transport); }},
      {"occlusion", [](const ResultRow& r) { return Cell(r.occlusion); }},
      {"propagation", [](const ResultRow& r) { return Cell(r.propagation); }},
      {"schedule", [](const ResultRow& r) { return Cell(r.schedule); }},
      {"transfer_function", [](const ResultRow& r) { return Cell(r.transfer_function); }},
      {"fidelity", [](const ResultRow& r) { return Cell(r.fidelity); }},
      {"step_mm", [](const ResultRow& r) { return Cell(r.step_mm); }},
      {"width", [](const ResultRow& r) { return Cell(int64_t(r.width)); }},
      {"height", [](const ResultRow& r) { return Cell(int64_t(r.height)); }},
  };
  return columns;
}

// The simulated times, bytes and spans, before the work counters.
const std::vector<Column>& simulated_columns() {
  static const std::vector<Column> columns = {
      {"frame_time_s", [](const ResultRow& r) { return Cell(r.frame_time_s); }},
      {"repeats", [](const ResultRow& r) { return Cell(int64_t(r.repeats)); }},
      {"frame_time_min_s", [](const ResultRow& r) { return Cell(r.frame_time_min_s); }},
      {"frame_time_max_s", [](const ResultRow& r) { return Cell(r.frame_time_max_s); }},
      {"speedup", [](const ResultRow& r) { return Cell(r.speedup); }},
      {"render_s", [](const ResultRow& r) { return Cell(r.render_s); }},
      {"occlusion_exchange_s", [](const ResultRow& r) { return Cell(r.occlusion_exchange_s); }},
      {"compositing_s", [](const ResultRow& r) { return Cell(r.compositing_s); }},
      {"gather_s", [](const ResultRow& r) { return Cell(r.gather_s); }},
      {"render_imbalance", [](const ResultRow& r) { return Cell(r.render_imbalance); }},
      {"critical_phase", [](const ResultRow& r) { return Cell(r.critical_phase); }},
      {"critical_phase_s", [](const ResultRow& r) { return Cell(r.critical_phase_s); }},
      {"critical_render_s", [](const ResultRow& r) { return Cell(r.critical_render_s); }},
      {"critical_network_s", [](const ResultRow& r) { return Cell(r.critical_network_s); }},
      {"latency_s", [](const ResultRow& r) { return Cell(r.latency_s); }},
      {"throughput_fps", [](const ResultRow& r) { return Cell(r.throughput_fps); }},
      {"opaque_half_s", [](const ResultRow& r) { return Cell(r.opaque_half_s); }},
      {"bytes_sent", [](const ResultRow& r) { return Cell(r.bytes_sent); }},
      {"bytes_received", [](const ResultRow& r) { return Cell(r.bytes_received); }},
      {"occlusion_span_pixels", [](const ResultRow& r) { return Cell(r.occlusion_span_pixels); }},
      {"occlusion_span_bytes", [](const ResultRow& r) { return Cell(r.occlusion_span_bytes); }},
      {"occlusion_span_messages",
       [](const ResultRow& r) { return Cell(r.occlusion_span_messages); }},
      {"occlusion_span_pixels_applied",
       [](const ResultRow& r) { return Cell(r.occlusion_span_pixels_applied); }},
      {"occlusion_span_pixels_forwarded",
       [](const ResultRow& r) { return Cell(r.occlusion_span_pixels_forwarded); }},
      {"occlusion_dark_span_pixels",
       [](const ResultRow& r) { return Cell(r.occlusion_dark_span_pixels); }},
      {"occlusion_dark_span_pixels_applied",
       [](const ResultRow& r) { return Cell(r.occlusion_dark_span_pixels_applied); }},
      {"planner", [](const ResultRow& r) { return Cell(r.planner); }},
      {"planner_predicted_s", [](const ResultRow& r) { return Cell(r.planner_predicted_s); }},
      {"planner_candidates", [](const ResultRow& r) { return Cell(r.planner_candidates); }},
  };
  return columns;
}

// The columns after the labels: what the simulation gave.
const std::vector<Column>& tail_columns() {
  static const std::vector<Column> columns = [] {
    std::vector<Column> out = simulated_columns();
    for (const WorkCounterField& f : work_counter_fields())
      out.push_back({f.name, [member = f.member](const ResultRow& r) {
                       return Cell(r.work.*member);
                     }});
    out.push_back({"host_wall_s", [](const ResultRow& r) { return Cell(r.host_wall_s); }});
    out.push_back({"host_peak_mib", [](const ResultRow& r) { return Cell(r.host_peak_mib); }});
    return out;
  }();
  return columns;
}

bool is_standard_column(const std::string& name) {
  for (const auto* list : {&head_columns(), &tail_columns()})
    for (const Column& c : *list)
      if (name == c.name) return true;
  return false;
}

// Sweep labels that are not standard columns (a label such as "nodes" is the nodes column),
// in order of first appearance.
std::vector<std::string> label_columns(const std::vector<ResultRow>& rows) {
  std::vector<std::string> out;
  for (const ResultRow& r : rows)
    for (const auto& [name, value] : r.labels)
      if (!is_standard_column(name) && std::find(out.begin(), out.end(), name) == out.end())
        out.push_back(name);
  return out;
}

// All rows as cells, in result_columns order.
struct Table {
  std::vector<std::string> columns;
  std::vector<std::vector<Cell>> rows;

  explicit Table(const std::vector<ResultRow>& input) : columns(result_columns(input)) {
    const std::vector<std::string> labels = label_columns(input);
    for (const ResultRow& r : input) {
      std::vector<Cell> cells;
      for (const Column& c : head_columns()) cells.push_back(c.get(r));
      for (const std::string& l : labels) {
        std::string value;
        for (const auto& [name, v] : r.labels)
          if (name == l) value = v;
        cells.emplace_back(value);
      }
      for (const Column& c : tail_columns()) cells.push_back(c.get(r));
      rows.push_back(std::move(cells));
    }
  }

  ptrdiff_t column(const std::string& name) const {
    const auto it = std::find(columns.begin(), columns.end(), name);
    return it == columns.end() ? -1 : it - columns.begin();
  }
};

std::string cell_text(const Cell& c) {
  if (const auto* s = std::get_if<std::string>(&c)) return *s;
  if (const auto* i = std::get_if<int64_t>(&c)) return std::to_string(*i);
  if (const auto* u = std::get_if<uint64_t>(&c)) return std::to_string(*u);
  return shortest_text(std::get<double>(c));
}

std::optional<double> cell_number(const Cell& c) {
  if (std::holds_alternative<std::string>(c)) return std::nullopt;
  if (const auto* i = std::get_if<int64_t>(&c)) return double(*i);
  if (const auto* u = std::get_if<uint64_t>(&c)) return double(*u);
  return std::get<double>(c);
}

// Text as a number, if all of it is one.
std::optional<double> as_number(const std::string& text) {
  if (text.empty()) return std::nullopt;
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (end != text.c_str() + text.size()) return std::nullopt;
  return v;
}

// A paper value's condition against a row's cell: equal as text, or as numbers ("64" matches
// 64, "0.50" matches 0.5).
bool cell_matches(const Cell& c, const std::string& wanted) {
  const std::string text = cell_text(c);
  if (text == wanted) return true;
  const std::optional<double> a = as_number(text), b = as_number(wanted);
  return a && b && *a == *b;
}

bool paper_matches(const Table& t, size_t row, const PaperValue& p) {
  for (const auto& [key, wanted] : p.match) {
    const ptrdiff_t c = t.column(key);
    if (c < 0 || !cell_matches(t.rows[row][size_t(c)], wanted)) return false;
  }
  return true;
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\r\n") == std::string::npos) return s;
  std::string out = "\"";
  for (const char ch : s) out += ch == '"' ? std::string("\"\"") : std::string(1, ch);
  return out + "\"";
}

std::string render_csv(const Table& t) {
  std::string out;
  for (size_t i = 0; i < t.columns.size(); ++i) out += (i ? "," : "") + csv_field(t.columns[i]);
  out += "\n";
  for (const std::vector<Cell>& row : t.rows) {
    for (size_t i = 0; i < row.size(); ++i) out += (i ? "," : "") + csv_field(cell_text(row[i]));
    out += "\n";
  }
  return out;
}

nlohmann::ordered_json cell_json(const Cell& c) {
  if (const auto* s = std::get_if<std::string>(&c)) return *s;
  if (const auto* i = std::get_if<int64_t>(&c)) return *i;
  if (const auto* u = std::get_if<uint64_t>(&c)) return *u;
  return std::get<double>(c);  // NaN and infinities become null
}

nlohmann::ordered_json rows_json(const Table& t) {
  nlohmann::ordered_json rows = nlohmann::ordered_json::array();
  for (const std::vector<Cell>& row : t.rows) {
    nlohmann::ordered_json o = nlohmann::ordered_json::object();
    for (size_t i = 0; i < row.size(); ++i) o[t.columns[i]] = cell_json(row[i]);
    rows.push_back(std::move(o));
  }
  return rows;
}

// Every name the JSON of a stray byte could break is the user's: replace, never fail.
std::string dump_json(const nlohmann::ordered_json& j, int indent) {
  return j.dump(indent, ' ', false, nlohmann::ordered_json::error_handler_t::replace);
}

nlohmann::json work_to_json(const WorkCounters& w) {
  nlohmann::json j = nlohmann::json::object();
  for (const WorkCounterField& f : work_counter_fields()) j[f.name] = w.*f.member;
  return j;
}

WorkCounters work_from_json(const nlohmann::json& j) {
  WorkCounters w;
  for (const WorkCounterField& f : work_counter_fields())
    // Rows written before the level of detail have no rays_coarse (none was coarse).
    w.*f.member = f.member == &WorkCounters::rays_coarse ? j.value(f.name, uint64_t(0))
                                                         : j.at(f.name).get<uint64_t>();
  return w;
}

std::string render_json(const Table& t, const Experiment& x) {
  nlohmann::ordered_json j;
  j["experiment"] = x.name;
  j["path"] = x.path;
  j["columns"] = t.columns;
  j["rows"] = rows_json(t);
  j["paper"] = nlohmann::ordered_json::array();
  for (const PaperValue& p : x.paper) {
    nlohmann::ordered_json o;
    o["source"] = p.source;
    o["quantity"] = p.quantity;
    o["value"] = p.value;
    o["match"] = p.match;
    std::vector<size_t> matched;
    for (size_t r = 0; r < t.rows.size(); ++r)
      if (paper_matches(t, r, p)) matched.push_back(r);
    o["rows"] = matched;  // indices into "rows"
    j["paper"].push_back(std::move(o));
  }
  return dump_json(j, 2) + "\n";
}

std::string md_escape(const std::string& s) {
  std::string out;
  for (const char c : s) out += c == '|' ? std::string("\\|") : std::string(1, c);
  return out;
}

std::string md_number(const Cell& c) {
  if (std::holds_alternative<std::string>(c)) return md_escape(std::get<std::string>(c));
  if (!std::holds_alternative<double>(c)) return cell_text(c);
  const double v = std::get<double>(c);
  if (!std::isfinite(v)) return shortest_text(v);
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.4g", v);
  return buf;
}

// True if some row's backend is `backend`.
bool rows_of_backend(const Table& t, const std::string& backend) {
  const size_t c = size_t(t.column("backend"));
  for (const auto& row : t.rows)
    if (cell_text(row[c]) == backend) return true;
  return false;
}

// What results.md shows, decided from the rows and the experiment.
struct MarkdownLayout {
  bool measured = false;              // a backend other than the simulator's
  std::string constants;              // "step_mm 0.5, width 512, ...": the same in every row
  std::vector<std::string> main;      // the table's columns, in order
  std::vector<std::string> quantities;  // of the paper values, each once, in order
};

bool same_in_every_row(const Table& t, size_t c) {
  bool same = true;
  for (const auto& row : t.rows) same = same && cell_text(row[c]) == cell_text(t.rows[0][c]);
  return same && !t.rows.empty();
}

bool any_row_differs(const Table& t, const char* column, const std::string& value) {
  const size_t c = size_t(t.column(column));
  for (const auto& row : t.rows)
    if (cell_text(row[c]) != value) return true;
  return false;
}

// The configuration's columns: step and image size (and the backend, when something was
// measured: the header already says "simulated") go above the table when every row has the
// same; then the sweep's labels.
void add_configuration_columns(const Table& t, MarkdownLayout& layout) {
  layout.main = {"processors", "nodes", "cores_per_node", "algorithm", "compression",
                 "occlusion", "transfer_function"};
  for (const char* name : {"backend", "fidelity", "step_mm", "width", "height"}) {
    if (!layout.measured && std::string_view(name) == "backend") continue;
    const size_t c = size_t(t.column(name));
    if (same_in_every_row(t, c))
      layout.constants += std::string(layout.constants.empty() ? "" : ", ") + name + " " +
                          md_number(t.rows[0][c]);
    else
      layout.main.push_back(name);
  }
  for (size_t c = size_t(t.column("height")) + 1; c < t.columns.size(); ++c)
    if (!is_standard_column(t.columns[c])) layout.main.push_back(t.columns[c]);  // the labels
}

// The results' columns: the frame time's spread only for repeated (measured) rows, latency and
// throughput only with several frames; then each paper quantity not shown yet.
void add_result_columns(const Table& t, const Experiment& x, MarkdownLayout& layout) {
  const bool repeated = any_row_differs(t, "repeats", "1");
  for (const char* name : {"frame_time_s", "frame_time_min_s", "frame_time_max_s", "speedup",
                           "render_s", "occlusion_exchange_s", "compositing_s", "gather_s",
                           "render_imbalance", "critical_phase"}) {
    const bool spread = std::string_view(name).starts_with("frame_time_m");
    if (!spread || repeated) layout.main.push_back(name);
  }
  if (any_row_differs(t, "throughput_fps", "0")) {
    layout.main.push_back("latency_s");
    layout.main.push_back("throughput_fps");
  }
  for (const char* name : {"bytes_sent", "occlusion_span_pixels", "host_wall_s"})
    layout.main.push_back(name);
  std::vector<std::string>& main = layout.main;
  for (const PaperValue& p : x.paper)
    if (std::find(layout.quantities.begin(), layout.quantities.end(), p.quantity) ==
        layout.quantities.end()) {
      layout.quantities.push_back(p.quantity);
      if (std::find(main.begin(), main.end(), p.quantity) == main.end()) main.push_back(p.quantity);
    }
}

MarkdownLayout markdown_layout(const Table& t, const Experiment& x) {
  MarkdownLayout layout;
  layout.measured = !rows_of_backend(t, "simgrid");
  add_configuration_columns(t, layout);
  add_result_columns(t, x, layout);
  return layout;
}

bool is_quantity(const MarkdownLayout& layout, const std::string& column) {
  return std::find(layout.quantities.begin(), layout.quantities.end(), column) !=
         layout.quantities.end();
}

// The title and the lines above the table: units, constants, where the paper values are from.
std::string markdown_preamble(const Table& t, const Experiment& x, const MarkdownLayout& layout) {
  std::string out = "# Results: " + md_escape(x.name) + "\n\n";
  out += "Experiment `" + x.path + "`, " + std::to_string(t.rows.size()) + " configuration(s). " +
         (layout.measured ? "Times in measured seconds (backend mpi: the median of `repeats` "
                            "runs, min and max beside it); "
                          : "Times in simulated seconds (host_wall_s: seconds on this machine); ") +
         "every column is in results.csv.\n";
  if (!layout.constants.empty()) out += "All rows: " + layout.constants + ".\n";
  std::set<std::string> sources;
  for (const PaperValue& p : x.paper) sources.insert(p.source);
  if (!sources.empty()) {
    std::string list;
    for (const std::string& s : sources) list += (list.empty() ? "" : ", ") + s;
    out += "Paper values (Marchesin & Ma 2010) from " + list +
           "; rel. error = (simulated - paper) / paper.\n";
  }
  return out;
}

// The table's header and rule lines; a paper quantity gets its paper value and error beside it.
std::string markdown_header(const MarkdownLayout& layout) {
  std::string out = "\n|";
  std::string rule = "|";
  for (const std::string& c : layout.main) {
    out += " " + md_escape(c) + " |";
    rule += "---|";
    if (is_quantity(layout, c)) {
      out += " paper " + md_escape(c) + " | rel. error |";
      rule += "---|---|";
    }
  }
  return out + "\n" + rule + "\n";
}

// The paper and rel. error cells of quantity `c` in row r: the first paper value for this
// quantity whose conditions the row meets (marked in `used`), or empty cells.
std::string paper_cells(const Table& t, size_t r, const std::string& c, const Experiment& x,
                        std::vector<bool>& used) {
  size_t p = 0;
  while (p < x.paper.size() && !(x.paper[p].quantity == c && paper_matches(t, r, x.paper[p])))
    ++p;
  if (p == x.paper.size()) return "  |  |";
  used[p] = true;
  const double paper = x.paper[p].value;
  const std::optional<double> sim = cell_number(t.rows[r][size_t(t.column(c))]);
  std::string out = " " + md_number(Cell(paper)) + " |";
  if (sim && paper != 0 && std::isfinite(*sim)) {
    char buf[64];
    std::snprintf(buf, sizeof buf, " %+.1f %% |", 100.0 * (*sim - paper) / std::abs(paper));
    out += buf;
  } else {
    out += " — |";
  }
  return out;
}

std::string markdown_row(const Table& t, size_t r, const Experiment& x,
                         const MarkdownLayout& layout, std::vector<bool>& used) {
  std::string out = "|";
  for (const std::string& c : layout.main) {
    out += " " + md_number(t.rows[r][size_t(t.column(c))]) + " |";
    if (is_quantity(layout, c)) out += paper_cells(t, r, c, x, used);
  }
  return out + "\n";
}

// The paper values that no row matched (not marked in `used`), as a list, or "".
std::string unmatched_paper_values(const Experiment& x, const std::vector<bool>& used) {
  std::string unmatched;
  for (size_t p = 0; p < x.paper.size(); ++p) {
    if (used[p]) continue;
    std::string cond;
    for (const auto& [k, v] : x.paper[p].match) cond += (cond.empty() ? "" : ", ") + k + "=" + v;
    unmatched += "- " + md_escape(x.paper[p].source) + ": " + md_escape(x.paper[p].quantity) +
                 " = " + md_number(Cell(x.paper[p].value)) +
                 (cond.empty() ? std::string() : " where " + md_escape(cond)) + "\n";
  }
  return unmatched.empty() ? "" : "\nPaper values that match no row:\n\n" + unmatched;
}

std::string render_markdown(const Table& t, const Experiment& x) {
  const MarkdownLayout layout = markdown_layout(t, x);
  std::string out = markdown_preamble(t, x, layout) + markdown_header(layout);
  std::vector<bool> used(x.paper.size(), false);
  for (size_t r = 0; r < t.rows.size(); ++r) out += markdown_row(t, r, x, layout, used);
  return out + unmatched_paper_values(x, used);
}

const char* const kResultFiles[] = {"results.csv", "results.json", "results.md"};

}  // namespace

std::vector<std::string> result_columns(const std::vector<ResultRow>& rows) {
  std::vector<std::string> out;
  for (const Column& c : head_columns()) out.push_back(c.name);
  for (const std::string& l : label_columns(rows)) out.push_back(l);
  for (const Column& c : tail_columns()) out.push_back(c.name);
  return out;
}

ResultRow configuration_row(const Configuration& config, double step_mm, int width, int height) {
  ResultRow row;
  row.nodes = config.cluster.nodes;
  row.cores_per_node = config.cluster.cores_per_node;
  row.processors = row.nodes * row.cores_per_node;
  row.compression = config.compositing.lzo ? "lzo" : config.compositing.rle ? "rle" : "none";
  row.algorithm = config.compositing.algorithm;
  if (row.algorithm == "auto") row.planner = "auto";  // the backend names the choice
  if (row.algorithm == "radix-k") {
    check_radix_k(config.compositing.radix_k, row.nodes, config.compositing.k_where);
    const std::vector<int> k = radix_k_factors(config.compositing.radix_k, row.nodes);
    for (size_t i = 0; i < k.size(); ++i)
      row.algorithm += (i ? "x" : " ") + std::to_string(k[i]);
  }
  row.transport = to_string(config.compositing.pixels);
  row.occlusion = config.occlusion.enabled ? "on" : "off";
  row.propagation = to_string(config.occlusion.propagation);
  row.schedule = to_string(config.occlusion.schedule);
  row.transfer_function = config.transfer_function_name;
  row.fidelity = to_string(config.fidelity);
  row.step_mm = step_mm;
  row.width = width;
  row.height = height;
  row.labels = config.labels;
  return row;
}

void set_planner_columns(ResultRow& row, const PlannerChoice& choice) {
  row.algorithm = choice.choice().label();
  row.planner_predicted_s = choice.choice().predicted_s;
  row.planner_candidates.clear();
  for (const PlannedCandidate& c : choice.candidates)
    row.planner_candidates += (row.planner_candidates.empty() ? "" : ";") + c.label() + "=" +
                              shortest_text(c.predicted_s);
}

std::string row_to_json_text(const ResultRow& r) {
  // Doubles are written in their shortest round-trip form, so the row reads back identical.
  const nlohmann::json j = {
      {"backend", r.backend}, {"nodes", r.nodes}, {"cores_per_node", r.cores_per_node},
      {"processors", r.processors},
      {"algorithm", r.algorithm},
      {"compression", r.compression}, {"transport", r.transport}, {"occlusion", r.occlusion},
      {"propagation", r.propagation}, {"schedule", r.schedule},
      {"transfer_function", r.transfer_function}, {"fidelity", r.fidelity},
      {"step_mm", r.step_mm}, {"width", r.width},
      {"height", r.height}, {"labels", r.labels}, {"frame_time_s", r.frame_time_s},
      {"repeats", r.repeats}, {"frame_time_min_s", r.frame_time_min_s},
      {"frame_time_max_s", r.frame_time_max_s}, {"speedup", r.speedup}, {"render_s", r.render_s},
      {"occlusion_exchange_s", r.occlusion_exchange_s}, {"compositing_s", r.compositing_s},
      {"gather_s", r.gather_s}, {"render_imbalance", r.render_imbalance},
      {"critical_phase", r.critical_phase}, {"critical_phase_s", r.critical_phase_s},
      {"critical_render_s", r.critical_render_s}, {"critical_network_s", r.critical_network_s},
      {"latency_s", r.latency_s}, {"throughput_fps", r.throughput_fps},
      {"opaque_half_s", r.opaque_half_s},
      {"bytes_sent", r.bytes_sent}, {"bytes_received", r.bytes_received},
      {"occlusion_span_pixels", r.occlusion_span_pixels},
      {"occlusion_span_bytes", r.occlusion_span_bytes},
      {"occlusion_span_messages", r.occlusion_span_messages},
      {"occlusion_span_pixels_applied", r.occlusion_span_pixels_applied},
      {"occlusion_span_pixels_forwarded", r.occlusion_span_pixels_forwarded},
      {"occlusion_dark_span_pixels", r.occlusion_dark_span_pixels},
      {"occlusion_dark_span_pixels_applied", r.occlusion_dark_span_pixels_applied},
      {"planner", r.planner},
      {"planner_predicted_s", r.planner_predicted_s},
      {"planner_candidates", r.planner_candidates}, {"work", work_to_json(r.work)},
      {"host_wall_s", r.host_wall_s}, {"host_peak_mib", r.host_peak_mib}};
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

ResultRow row_from_json_text(const std::string& text) {
  try {
    const nlohmann::json j = nlohmann::json::parse(text);
    ResultRow r;
    r.backend = j.at("backend");
    r.nodes = j.at("nodes");
    r.cores_per_node = j.at("cores_per_node");
    r.processors = j.at("processors");
    r.compression = j.at("compression");
    r.algorithm = j.value("algorithm", std::string(kDefaultCompositing));  // older rows
    r.transport = j.at("transport");
    r.occlusion = j.at("occlusion");
    r.propagation = j.value("propagation", std::string("direct"));  // rows from before it
    r.schedule = j.value("schedule", std::string("visibility"));  // rows from before it
    r.transfer_function = j.at("transfer_function");
    r.fidelity = j.value("fidelity", std::string("full"));  // rows from before the levels
    r.step_mm = j.at("step_mm");
    r.width = j.at("width");
    r.height = j.at("height");
    r.labels = j.at("labels").get<std::vector<std::pair<std::string, std::string>>>();
    r.frame_time_s = j.at("frame_time_s");
    r.repeats = j.at("repeats");
    r.frame_time_min_s = j.at("frame_time_min_s");
    r.frame_time_max_s = j.at("frame_time_max_s");
    r.speedup = j.at("speedup");
    r.render_s = j.at("render_s");
    r.occlusion_exchange_s = j.at("occlusion_exchange_s");
    r.compositing_s = j.at("compositing_s");
    r.gather_s = j.at("gather_s");
    r.render_imbalance = j.at("render_imbalance");
    r.critical_phase = j.at("critical_phase");
    r.critical_phase_s = j.at("critical_phase_s");
    r.critical_render_s = j.at("critical_render_s");
    r.critical_network_s = j.at("critical_network_s");
    r.latency_s = j.at("latency_s");
    r.throughput_fps = j.at("throughput_fps");
    r.opaque_half_s = j.value("opaque_half_s", 0.0);  // rows from before it
    r.bytes_sent = j.at("bytes_sent");
    r.bytes_received = j.at("bytes_received");
    r.occlusion_span_pixels = j.at("occlusion_span_pixels");
    r.occlusion_span_bytes = j.at("occlusion_span_bytes");
    r.occlusion_span_messages = j.value("occlusion_span_messages", uint64_t(0));
    r.occlusion_span_pixels_applied = j.value("occlusion_span_pixels_applied", uint64_t(0));
    r.occlusion_span_pixels_forwarded = j.value("occlusion_span_pixels_forwarded", uint64_t(0));
    r.occlusion_dark_span_pixels = j.value("occlusion_dark_span_pixels", uint64_t(0));
    r.occlusion_dark_span_pixels_applied =
        j.value("occlusion_dark_span_pixels_applied", uint64_t(0));
    r.planner = j.value("planner", std::string());  // older rows have none
    r.planner_predicted_s = j.value("planner_predicted_s", 0.0);
    r.planner_candidates = j.value("planner_candidates", std::string());
    r.work = work_from_json(j.at("work"));
    r.host_wall_s = j.at("host_wall_s");
    r.host_peak_mib = j.at("host_peak_mib");
    return r;
  } catch (const nlohmann::json::exception& e) {
    throw UserError(std::string("a results row does not read back: ") + e.what());
  }
}

std::string rows_to_json(const std::vector<ResultRow>& rows) {
  return dump_json(rows_json(Table(rows)), -1);
}

void check_results_dir(const std::string& dir, bool force) {
  const SourceLocation where{dir, 0, ""};
  if (dir.empty()) throw UserError(SourceLocation{"", 0, "--out"}, "empty directory name");
  std::error_code ec;
  if (fs::exists(dir, ec) && !fs::is_directory(dir, ec))
    throw UserError(where, "exists and is not a directory; choose another --out");
  for (const char* name : kResultFiles) {
    const fs::path p = fs::path(dir) / name;
    if (!fs::exists(p, ec)) continue;
    if (fs::is_directory(p, ec))
      throw UserError(SourceLocation{p.string(), 0, ""}, "is a directory; choose another --out");
    if (!force)
      throw UserError(where, std::string("already holds results (") + name +
                                 "); pass --force to overwrite them or choose another --out");
  }
  fs::create_directories(dir, ec);
  if (ec) throw UserError(where, "cannot create the directory: " + ec.message());
  // A probe, so that an unwritable directory is found before a long run rather than after.
  const fs::path probe = fs::path(dir) / (".results-probe-" + std::to_string(::getpid()));
  { std::ofstream out(probe); if (!out) throw UserError(where, "cannot write into the directory"); }
  fs::remove(probe, ec);
}

void clear_config_files(const std::string& dir, const std::string& folder,
                        const std::string& extension, bool force) {
  const fs::path sub = fs::path(dir) / folder;
  std::error_code ec;
  if (!fs::is_directory(sub, ec)) return;
  std::vector<fs::path> stale;
  for (const fs::directory_entry& e : fs::directory_iterator(sub, ec))
    if (e.path().extension() == extension && e.path().stem().string().starts_with("config-"))
      stale.push_back(e.path());
  if (stale.empty()) return;
  if (!force)
    throw UserError(SourceLocation{dir, 0, ""},
                    "already holds " + folder + " (" + stale.front().string() +
                        "); pass --force to overwrite them or choose another --out");
  for (const fs::path& p : stale) fs::remove(p, ec);
}

void write_results(const std::string& dir, const Experiment& experiment,
                   const std::vector<ResultRow>& rows, bool force) {
  check_results_dir(dir, force);
  // Everything is formatted before any file is touched, and nothing is renamed into place
  // until all three temporary files are complete.
  const Table table(rows);
  const std::string contents[] = {render_csv(table), render_json(table, experiment),
                                  render_markdown(table, experiment)};
  AtomicFileSet files("results file");
  for (size_t i = 0; i < std::size(kResultFiles); ++i)
    files.stage_text((fs::path(dir) / kResultFiles[i]).string(), contents[i]);
  files.commit();
}

}  // namespace sortlast::sim
