// Experiment files: see experiments/README.md, "Experiment files".
//
// How sweeps and --set overrides reach the values: not through a second, hand-written set of
// setters (which would drift from the scene parser's validation), but by writing each value
// into the experiment's own text, at the attribute it names, and parsing that text with the
// ordinary parser. A value therefore gets exactly the checks it would get written in the file.
// The edits never add or remove a line break, so every other value keeps its file:line. Each
// swept or overridden value is first tried alone, so that a bad one is reported at the <param>
// (or the --set) that brought it rather than at the element it was written into.
#include "sim/experiment.h"

#include <algorithm>
#include <cctype>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <set>
#include <sstream>
#include <utility>

#include <pugixml.hpp>

#include "kernel/cluster/strategies/registry.h"
#include "kernel/data/dataset.h"
#include "kernel/util/error.h"
#include "kernel/util/xml.h"
#include "sim/results.h"

namespace sortlast::sim {

namespace {

namespace fs = std::filesystem;

// The root's children whose attributes a sweep or --set may name, and those attributes. The
// scene elements list what kernel/scene/scene.cpp and kernel/data/dataset.cpp read; an attribute missing
// here is only not settable, one listed in error would still be rejected by XmlDocument::finish.
const std::vector<std::pair<std::string, std::vector<std::string>>>& settable_fields() {
  static const std::vector<std::pair<std::string, std::vector<std::string>>> fields = {
      {"dataset", dataset_keys()},
      {"transfer_function", {"unit_length", "preset", "centres", "half_width", "opacity"}},
      {"camera",
       {"projection", "fov", "height", "azimuth", "elevation", "distance", "eye", "center", "up"}},
      {"image", {"width", "height"}},
      {"render",
       {"step", "step_unit", "brick_size", "ghost", "interpolation", "classification",
        "table_size", "shading_skip", "skip_opaque", "empty_skip", "termination",
        "opacity_threshold", "threads", "marcher", "bricks", "gradient", "lod", "lod_factor",
        "lod_levels"}},
      {"shading", {"enabled", "ambient", "diffuse", "specular", "power", "normalisation"}},
      {"cluster",
       {"platform", "nodes", "cores_per_node", "network", "placement", "split_order"}},
      {"compositing", {"compression", "transport", "algorithm", "k", "encoding"}},
      {"occlusion", {"enabled", "threshold", "timing", "band_rows", "propagation", "schedule"}},
      {"frames", {"count", "azimuth_increment", "pipelined"}},
      {"simulation", {"fidelity"}},
      {"cost_model", {"file"}},
  };
  return fields;
}

// The special key that picks one of the <transfer_functions> entries by name.
constexpr const char* kSelectTransferFunction = "transfer_function";

constexpr int kMaxNodes = 4096;
constexpr int kMaxCoresPerNode = 1024;
constexpr int64_t kMaxConfigurations = 10000;

// element@attribute, or the transfer-function selection (attribute empty).
struct Key {
  std::string element;
  std::string attribute;

  bool selects_transfer_function() const { return attribute.empty(); }
  std::string text() const { return attribute.empty() ? element : element + "@" + attribute; }
  bool operator==(const Key&) const = default;
};

bool is_path_key(const Key& k) {
  return (k.element == "dataset" && k.attribute == "file") ||
         (k.element == "cluster" && k.attribute == "platform") ||
         (k.element == "cost_model" && k.attribute == "file");
}

std::string valid_keys(bool named_transfer_functions) {
  std::string out;
  if (named_transfer_functions) out = kSelectTransferFunction;
  for (const auto& [element, attributes] : settable_fields()) {
    if (named_transfer_functions && element == "transfer_function") continue;
    for (const std::string& a : attributes) out += (out.empty() ? "" : ", ") + element + "@" + a;
  }
  return out;
}

Key parse_key(const std::string& text, const SourceLocation& where, bool named_transfer_functions) {
  if (text == kSelectTransferFunction) {
    if (!named_transfer_functions)
      throw UserError(where, "'transfer_function' selects one of the <transfer_functions> "
                             "entries, and this experiment has a single <transfer_function>; "
                             "name its attributes instead (e.g. transfer_function@opacity)");
    return Key{kSelectTransferFunction, ""};
  }
  const size_t at = text.find('@');
  if (at != std::string::npos) {
    Key k{text.substr(0, at), text.substr(at + 1)};
    for (const auto& [element, attributes] : settable_fields()) {
      if (element != k.element ||
          std::find(attributes.begin(), attributes.end(), k.attribute) == attributes.end())
        continue;
      if (named_transfer_functions && k.element == "transfer_function")
        throw UserError(where, "'" + text + "': this experiment names its transfer functions in "
                               "<transfer_functions>; pick one with the key 'transfer_function'");
      return k;
    }
  }
  throw UserError(where, "unknown key '" + text + "'; valid keys: " +
                             valid_keys(named_transfer_functions));
}

// The label a swept key gets by default: the results column it sets, where there is one.
std::string default_label(const Key& k) {
  static const std::map<std::string, std::string> labels = {
      {"cluster@nodes", "nodes"},           {"cluster@cores_per_node", "cores_per_node"},
      {"compositing@compression", "compression"}, {"compositing@transport", "transport"},
      {"occlusion@enabled", "occlusion"},     {"compositing@algorithm", "algorithm"},
      {"occlusion@propagation", "propagation"}, {"occlusion@schedule", "schedule"},
      {"image@width", "width"},             {"image@height", "height"},
      {kSelectTransferFunction, "transfer_function"}};
  const auto it = labels.find(k.text());
  return it == labels.end() ? k.text() : it->second;
}

std::vector<std::string> split_words(const std::string& text) {
  std::istringstream in(text);
  return {std::istream_iterator<std::string>(in), std::istream_iterator<std::string>()};
}

// compositing@k: radix-k's factors, separated by spaces or commas (commas let one sweep value
// hold a list), each an integer >= 2; one value is repeated (radix_k_factors).
std::vector<int> parse_radix_k(std::string text, const SourceLocation& where) {
  std::replace(text.begin(), text.end(), ',', ' ');
  std::vector<int> k;
  for (const std::string& word : split_words(text)) {
    size_t used = 0;
    long v = 0;
    try {
      v = std::stol(word, &used);
    } catch (const std::exception&) {
      used = 0;
    }
    if (used != word.size() || v < 2 || v > kMaxNodes)
      throw UserError(where, "radix-k factor '" + word + "' is not an integer from 2 to " +
                                 std::to_string(kMaxNodes));
    k.push_back(int(v));
  }
  if (k.empty()) throw UserError(where, "needs at least one radix-k factor");
  return k;
}

// A message from a parse of the edited text, without its leading "path:line: ": the caller
// puts its own location (the <param> or the --set) in front.
std::string without_location(const std::string& message, const std::string& path) {
  const std::string prefix = path + ":";
  if (message.rfind(prefix, 0) != 0) return message;
  size_t i = prefix.size();
  while (i < message.size() && std::isdigit(static_cast<unsigned char>(message[i]))) ++i;
  if (i > prefix.size() && message.compare(i, 2, ": ") == 0) return message.substr(i + 2);
  return message;
}

// One value written into the text: `key` = `value`.
struct Assignment {
  Key key;
  std::string value;
};

// The three ways of giving a dataset (dataset@name, @file, @generator); one excludes the others.
const std::vector<std::string> kDatasetWays = {"name", "file", "generator"};

bool is_dataset_way(const Key& k) {
  return k.element == "dataset" &&
         std::find(kDatasetWays.begin(), kDatasetWays.end(), k.attribute) != kDatasetWays.end();
}

// The attributes of `dataset` that an assignment of another way of giving it replaces: a
// --set dataset@file=... over <dataset generator="beetle" size="512"> drops generator= and
// size= (the keys only a generator takes: dataset_source_keys), so that a user who holds the
// real data need not edit the file; keys every dataset takes (window=, resample=, ...) stay,
// and so does anything the assignments themselves write.
std::set<std::string> replaced_dataset_attributes(const pugi::xml_node& dataset,
                                                  const std::vector<Assignment>& assignments) {
  std::set<std::string> assigned, out;
  std::string way;
  for (const Assignment& a : assignments) {
    if (a.key.element != "dataset") continue;
    assigned.insert(a.key.attribute);
    if (is_dataset_way(a.key)) way = a.key.attribute;
  }
  if (!dataset || way.empty()) return out;
  const std::vector<std::string>& kept = dataset_source_keys(way);
  for (const std::string& old : kDatasetWays) {
    if (old == way || !dataset.attribute(old.c_str())) continue;
    out.insert(old);
    for (const std::string& k : dataset_source_keys(old))
      if (std::find(kept.begin(), kept.end(), k) == kept.end()) out.insert(k);
  }
  for (const std::string& k : assigned) out.erase(k);
  return out;
}

// The experiment's text, and where in it each element and attribute is, for writing values in.
class ExperimentText {
 public:
  ExperimentText(std::string text, bool named_transfer_functions)
      : text_(std::move(text)),
        buffer_(text_.begin(), text_.end()),
        named_transfer_functions_(named_transfer_functions) {
    // In-place parsing keeps every name and value pointing into buffer_, at the same offset as
    // in text_ (pugixml only ever shortens a token where it stands).
    const pugi::xml_parse_result r = doc_.load_buffer_inplace(
        buffer_.data(), buffer_.size(), pugi::parse_default, pugi::encoding_utf8);
    if (!r) throw InternalError("experiment text re-parse failed: " + std::string(r.description()));
  }

  // The text with every assignment in place: an attribute's value replaced, an attribute added
  // after its element's name, or a missing element added in front of the root's first child.
  // With <transfer_functions>, a placeholder <transfer_function> is added too: the scene parser
  // requires one, and load_experiment puts the selected function in its place.
  std::string with(const std::vector<Assignment>& assignments) const {
    const pugi::xml_node root = doc_.document_element();
    pugi::xml_node first = root.first_child();
    while (first && first.type() != pugi::node_element) first = first.next_sibling();
    if (!first) throw InternalError("experiment root without elements reached ExperimentText");
    const size_t front = offset(first.name()) - 1;  // the '<' of the first child

    std::map<size_t, std::pair<size_t, std::string>> edits;  // begin -> (end, new text)
    auto insert = [&](size_t at, const std::string& s) {
      auto [it, fresh] = edits.try_emplace(at, at, s);
      if (!fresh) it->second.second += s;
    };
    std::map<std::string, std::string> new_elements;  // element -> its attributes, as text
    std::vector<std::string> new_order;
    const pugi::xml_node dataset = root.child("dataset");
    for (const std::string& name : replaced_dataset_attributes(dataset, assignments)) {
      const pugi::xml_attribute gone = dataset.attribute(name.c_str());
      if (!gone) continue;
      // name="value" goes; the blanks around it stay, so no line break is lost.
      edits[offset(gone.name())] = {value_end(gone) + 1, ""};
    }
    for (const Assignment& a : assignments) {
      const std::string attr = " " + a.key.attribute + "=\"" + escape_attribute(a.value) + "\"";
      const pugi::xml_node e = root.child(a.key.element.c_str());
      if (!e) {
        if (!new_elements.count(a.key.element)) new_order.push_back(a.key.element);
        new_elements[a.key.element] += attr;
        continue;
      }
      const pugi::xml_attribute existing = e.attribute(a.key.attribute.c_str());
      if (!existing) {
        insert(offset(e.name()) + std::strlen(e.name()), attr);
        continue;
      }
      edits[offset(existing.value())] = {value_end(existing), escape_attribute(a.value)};
    }
    std::string added;
    if (named_transfer_functions_) added += "<transfer_function preset=\"head-tents\"/>";
    for (const std::string& e : new_order) added += "<" + e + new_elements[e] + "/>";
    if (!added.empty()) insert(front, added);

    std::string out = text_;
    for (auto it = edits.rbegin(); it != edits.rend(); ++it)
      out.replace(it->first, it->second.first - it->first, it->second.second);
    return out;
  }

 private:
  // The offset of the quote that closes the attribute's value.
  size_t value_end(const pugi::xml_attribute& a) const {
    const size_t begin = offset(a.value());
    const char quote = begin > 0 ? text_[begin - 1] : 0;
    const size_t end =
        quote == '"' || quote == '\'' ? text_.find(quote, begin) : std::string::npos;
    if (end == std::string::npos) throw InternalError("attribute value not found in the text");
    return end;
  }

  size_t offset(const char* p) const {
    const char* begin = buffer_.data();
    if (!(p >= begin && p < begin + buffer_.size()))
      throw InternalError("XML name or value outside the parsed buffer");
    return size_t(p - begin);
  }

  std::string text_;
  std::vector<char> buffer_;
  pugi::xml_document doc_;
  bool named_transfer_functions_;
};

// One dimension of the sweep.
struct SweepParam {
  Key key;
  std::string label;
  std::vector<std::string> values;
  SourceLocation where;  // the param's values (or the --set that replaced them)
  bool overridden = false;  // by --set: `where` names the key already
};

// What one parse of the (edited) experiment text gives.
struct ParsedFile {
  std::string name;
  Configuration config;  // labels empty
  std::optional<std::string> cost_model;
  std::vector<std::string> transfer_function_names;  // of <transfer_functions>, in order
  std::vector<SweepParam> sweep;
  std::vector<PaperValue> paper;
};

int bounded_int(const XmlElement& e, const std::string& attribute, int64_t fallback, int64_t lo,
                int64_t hi) {
  const int64_t v = e.integer(attribute, fallback);
  if (v < lo || v > hi)
    throw UserError(e.where(attribute), "must lie in [" + std::to_string(lo) + ", " +
                                            std::to_string(hi) + "], got " + std::to_string(v));
  return int(v);
}

// A file named by the experiment: relative to the experiment's folder; it must exist.
std::string existing_file(const XmlElement& e, const std::string& attribute,
                          const fs::path& folder, const std::string& what) {
  fs::path p = e.string(attribute);
  if (p.empty()) throw UserError(e.where(attribute), "empty file name");
  if (p.is_relative()) p = folder / p;
  p = p.lexically_normal();
  std::error_code ec;
  if (!fs::is_regular_file(p, ec))
    throw UserError(e.where(attribute),
                    what + " '" + p.string() + "' " +
                        (fs::exists(p, ec) ? "is not a file" : "does not exist"));
  return p.string();
}

ClusterSpec parse_cluster(const XmlElement& e, const fs::path& folder) {
  ClusterSpec c;
  c.where = e.where();
  c.platform = existing_file(e, "platform", folder, "platform file");
  c.nodes = bounded_int(e, "nodes", c.nodes, 1, kMaxNodes);
  c.cores_per_node = bounded_int(e, "cores_per_node", c.cores_per_node, 1, kMaxCoresPerNode);
  if (e.has("network")) c.network = parse_network_model(e.string("network"), e.where("network"));
  c.placement = e.choice("placement", {"one-per-host", "round-robin"}, "one-per-host") ==
                        "one-per-host"
                    ? Placement::OnePerHost
                    : Placement::RoundRobin;
  if (e.has("split_order"))
    c.split_order = parse_axis_order(e.string("split_order"), e.where("split_order"));
  return c;
}

std::vector<SweepParam> parse_sweep(const XmlElement& sweep, bool named_transfer_functions,
                                    const std::vector<std::string>& tf_names) {
  std::vector<SweepParam> params;
  if (!sweep) return params;
  std::map<std::string, int> seen_keys, seen_labels;  // -> line
  int64_t combinations = 1;
  for (const XmlElement& p : sweep.children("param")) {
    SweepParam s;
    const std::string name = p.string("name");
    s.key = parse_key(name, p.where("name"), named_transfer_functions);
    if (s.key.element == "cost_model")
      throw UserError(p.where("name"), "the cost model is one per experiment: set it in "
                                       "<cost_model> or with --set, not in a sweep");
    if (const auto it = seen_keys.find(s.key.text()); it != seen_keys.end())
      throw UserError(p.where("name"), "'" + name + "' is already swept (line " +
                                           std::to_string(it->second) + ")");
    seen_keys[s.key.text()] = p.line();
    s.label = p.string("label", default_label(s.key));
    if (s.label.empty() || s.label.find_first_of(" \t\r\n,\"") != std::string::npos)
      throw UserError(p.where("label"), "a label must be non-empty, without blanks, commas or "
                                        "quotes (it becomes a results column)");
    if (const auto it = seen_labels.find(s.label); it != seen_labels.end())
      throw UserError(p.where("label"), "label '" + s.label + "' is already used (line " +
                                            std::to_string(it->second) + ")");
    seen_labels[s.label] = p.line();
    s.where = p.where("values");
    s.values = split_words(p.string("values"));
    if (s.values.empty()) throw UserError(s.where, "needs at least one value");
    for (size_t i = 0; i < s.values.size(); ++i)
      if (std::find(s.values.begin(), s.values.begin() + ptrdiff_t(i), s.values[i]) !=
          s.values.begin() + ptrdiff_t(i))
        throw UserError(s.where, "value '" + s.values[i] + "' is given twice");
    if (s.key.selects_transfer_function())
      for (const std::string& v : s.values)
        if (std::find(tf_names.begin(), tf_names.end(), v) == tf_names.end()) {
          std::string known;
          for (const std::string& n : tf_names) known += (known.empty() ? "" : ", ") + n;
          throw UserError(s.where, "no transfer function named '" + v + "' in "
                                   "<transfer_functions> (names: " + known + ")");
        }
    combinations *= int64_t(s.values.size());
    if (combinations > kMaxConfigurations)
      throw UserError(s.where, "the sweep has more than " + std::to_string(kMaxConfigurations) +
                                   " configurations");
    params.push_back(std::move(s));
  }
  return params;
}

// Columns of the results that hold text; every other column is a number.
bool is_text_column(const std::string& c) {
  return c == "compression" || c == "transport" || c == "occlusion" || c == "propagation" ||
         c == "schedule" ||
         c == "transfer_function" || c == "fidelity";
}

std::vector<PaperValue> parse_paper(const XmlElement& root, const std::vector<SweepParam>& sweep) {
  // Match keys are results columns or sweep labels; an attribute that is neither stays unread,
  // and XmlDocument::finish reports it with its line.
  std::vector<std::string> keys = result_columns({});
  for (const SweepParam& s : sweep)
    if (std::find(keys.begin(), keys.end(), s.label) == keys.end()) keys.push_back(s.label);
  std::vector<PaperValue> out;
  for (const XmlElement& paper : root.children("paper")) {
    const std::string source = paper.string("source", "paper");
    for (const XmlElement& v : paper.children("value")) {
      PaperValue pv;
      pv.source = v.string("source", source);
      pv.quantity = v.string("quantity");
      const std::vector<std::string> columns = result_columns({});
      if (std::find(columns.begin(), columns.end(), pv.quantity) == columns.end() ||
          is_text_column(pv.quantity))
        throw UserError(v.where("quantity"), "'" + pv.quantity + "' is not a numeric results "
                                             "column (e.g. frame_time_s, speedup, bytes_sent)");
      pv.value = v.number("value");
      for (const std::string& k : keys)
        if (k != pv.quantity && v.has(k)) pv.match[k] = v.string(k);
      out.push_back(std::move(pv));
    }
  }
  return out;
}

// The <transfer_functions> set: every entry validated, its names in `f`, the entry `selection`
// (default: the first) as the configuration's transfer function.
void parse_transfer_function_set(const XmlElement& root,
                                 const std::optional<std::string>& selection,
                                 ParsedFile& f) {
  Configuration& c = f.config;
  const XmlElement set = root.required_child("transfer_functions");
  std::map<std::string, int> lines;
  bool chosen = false;
  for (const XmlElement& e : set.children("transfer_function")) {
    const std::string name = e.string("name");
    if (name.empty() || name.find_first_of(" \t\r\n") != std::string::npos)
      throw UserError(e.where("name"), "a transfer function name must be non-empty and "
                                       "without blanks");
    if (const auto it = lines.find(name); it != lines.end())
      throw UserError(e.where("name"), "transfer function '" + name +
                                           "' is already defined (line " +
                                           std::to_string(it->second) + ")");
    lines[name] = e.line();
    f.transfer_function_names.push_back(name);
    TransferFunction tf = parse_transfer_function(e);  // every entry is validated
    if (!chosen && (!selection || *selection == name)) {
      chosen = true;
      c.transfer_function_name = name;
      c.scene.transfer_function = std::move(tf);
      c.scene.transfer_function_where = e.where();
    }
  }
  if (f.transfer_function_names.empty())
    throw UserError(set.where(), "needs at least one <transfer_function name=\"...\"> child");
  if (!chosen) throw InternalError("transfer function selection not validated: " + *selection);
}

// <compositing>: compression or encoding, radix-k's factors, pixel transport, algorithm.
void parse_compositing(const XmlElement& e, CompositingSpec& out) {
  out.lzo = e.choice("compression", {"none", "lzo"}, "none") == "lzo";
  const std::string encoding = e.choice("encoding", {"raw", "lzo", "rle"}, "raw");
  if (encoding != "raw" && out.lzo && encoding != "lzo")
    throw UserError(e.where("encoding"), "encoding \"" + encoding +
                                             "\" and compression \"lzo\" exclude each other");
  out.lzo = out.lzo || encoding == "lzo";
  out.rle = encoding == "rle";
  if (e.has("k")) {
    out.k_where = e.where("k");
    out.radix_k = parse_radix_k(e.string("k"), out.k_where);
  }
  out.pixels = e.choice("transport", {"float32", "rgba8"}, "float32") == "rgba8"
                   ? PixelFormat::Rgba8
                   : PixelFormat::Float32;
  if (e.has("algorithm")) {
    out.algorithm = e.string("algorithm");
    out.algorithm_where = e.where("algorithm");
    compositing_strategy(out.algorithm, out.algorithm_where);  // known?
  }
}

// <occlusion>, <simulation> and <frames>.
void parse_occlusion_and_frames(const XmlElement& root, Configuration& c) {
  if (const XmlElement e = root.child("occlusion")) {
    c.occlusion.enabled = e.boolean("enabled", c.occlusion.enabled);
    c.occlusion.threshold = bounded_int(e, "threshold", c.occlusion.threshold, 1, 1000000000);
    c.occlusion.band_timing = e.choice("timing", {"brick", "band"}, "brick") == "band";
    c.occlusion.band_rows = bounded_int(e, "band_rows", c.occlusion.band_rows, 1, 1000000);
    c.occlusion.propagation = parse_propagation(
        e.choice("propagation", propagation_names(), to_string(kDefaultPropagation)));
    c.occlusion.schedule = parse_brick_schedule(
        e.choice("schedule", brick_schedule_names(), to_string(kDefaultBrickSchedule)));
  }
  if (const XmlElement e = root.child("simulation"))
    c.fidelity = parse_fidelity(e.choice("fidelity", {"full", "balanced", "fast"},
                                         to_string(kDefaultFidelity)));
  if (const XmlElement e = root.child("frames")) {
    c.frames.count = bounded_int(e, "count", c.frames.count, 1, 1000000);
    c.frames.azimuth_increment_deg = e.number("azimuth_increment", 0.0);
    c.frames.pipelined = e.boolean("pipelined", c.frames.pipelined);
  }
}

// Parses the whole (edited) text, checks that everything was read, and picks the transfer
// function `selection` of a <transfer_functions> set (default: its first entry).
ParsedFile parse_file(const std::string& text, const std::string& path,
                      bool named_transfer_functions, const std::optional<std::string>& selection) {
  const XmlDocument doc = XmlDocument::parse(text, path);
  const XmlElement root = doc.root("experiment");
  const fs::path folder = fs::path(path).parent_path();
  ParsedFile f;
  f.name = root.string("name", fs::path(path).stem().string());
  if (f.name.empty()) throw UserError(root.where("name"), "the experiment name is empty");

  Configuration& c = f.config;
  c.scene = parse_scene_elements(root);  // with a set, its <transfer_function> is a placeholder
  c.scene.name = f.name;
  if (named_transfer_functions) {
    parse_transfer_function_set(root, selection, f);
  } else {
    const XmlElement tf = root.child("transfer_function");
    c.transfer_function_name = tf.string("name", tf.has("preset") ? tf.string("preset") : "custom");
    if (c.transfer_function_name.empty())
      throw UserError(tf.where("name"), "the transfer function name is empty");
  }
  c.cluster = parse_cluster(root.required_child("cluster"), folder);
  if (const XmlElement e = root.child("compositing")) parse_compositing(e, c.compositing);
  parse_occlusion_and_frames(root, c);
  if (const XmlElement e = root.child("cost_model"))
    f.cost_model = existing_file(e, "file", folder, "cost model file");

  f.sweep = parse_sweep(root.child("sweep"), named_transfer_functions, f.transfer_function_names);
  f.paper = parse_paper(root, f.sweep);
  doc.finish();
  return f;
}

std::string describe_labels(const std::vector<std::pair<std::string, std::string>>& labels) {
  std::string out;
  for (const auto& [k, v] : labels) out += (out.empty() ? "" : ", ") + k + "=" + v;
  return out;
}

// Whether the experiment names a set of transfer functions (<transfer_functions>) rather than
// one. Checks the structure first, with the ordinary parser's messages for malformed files.
bool names_transfer_functions(const std::string& text, const std::string& path) {
  const XmlDocument doc = XmlDocument::parse(text, path);
  const XmlElement root = doc.root("experiment");
  const XmlElement single = root.child("transfer_function");
  const XmlElement set = root.child("transfer_functions");
  if (single && set)
    throw UserError(set.where(), "give either one <transfer_function> or a "
                                 "<transfer_functions> set, not both");
  if (!single && !set)
    throw UserError(root.where(), "missing required element <transfer_function> (or a "
                                  "<transfer_functions> set)");
  if (!root.child("dataset")) throw UserError(root.where(), "missing required element <dataset>");
  return bool(set);
}

// The experiment's file, parsed again with values written in.
struct ExperimentSource {
  const ExperimentText& text;
  const std::string& path;
  bool named_transfer_functions;

  ParsedFile parse(const std::vector<Assignment>& assignments,
                   const std::optional<std::string>& selection) const {
    return parse_file(text.with(assignments), path, named_transfer_functions, selection);
  }
};

// The --set values: a swept key's override replaces that dimension; others apply to all.
struct Overrides {
  std::vector<Assignment> fixed;
  std::vector<SourceLocation> fixed_where;
  std::optional<std::string> selection;  // of a transfer function, by name
};

// One --set key=value, checked against the experiment `base` and recorded in `sweep` or `out`.
void apply_override(const std::string& kv, const ParsedFile& base, bool named_transfer_functions,
                    std::set<std::string>& seen, std::vector<SweepParam>& sweep, Overrides& out) {
  const size_t eq = kv.find('=');
  if (eq == std::string::npos || eq == 0)
    throw UserError(SourceLocation{"<command line>", 0, "--set"},
                    "expected key=value (e.g. cluster@nodes=8), got '" + kv + "'");
  const std::string key_text = kv.substr(0, eq);
  const SourceLocation where{"<command line>", 0, "--set " + key_text};
  const Key key = parse_key(key_text, where, named_transfer_functions);
  if (!seen.insert(key.text()).second) throw UserError(where, "given twice");
  std::string value = kv.substr(eq + 1);
  // A path on the command line means a path from the current directory.
  if (is_path_key(key) && !value.empty() && fs::path(value).is_relative())
    value = fs::absolute(value).lexically_normal().string();
  const std::vector<std::string>& names = base.transfer_function_names;
  if (key.selects_transfer_function() &&
      std::find(names.begin(), names.end(), value) == names.end()) {
    std::string known;
    for (const std::string& n : names) known += (known.empty() ? "" : ", ") + n;
    throw UserError(where, "no transfer function named '" + value + "' (names: " + known + ")");
  }
  const auto swept =
      std::find_if(sweep.begin(), sweep.end(), [&](const SweepParam& s) { return s.key == key; });
  if (swept != sweep.end()) {
    swept->values = {value};
    swept->where = where;
    swept->overridden = true;
  } else if (key.selects_transfer_function()) {
    out.selection = value;
  } else {
    out.fixed.push_back({key, value});
    out.fixed_where.push_back(where);
  }
}

// A dataset given two ways at once (--set dataset@file=... and a sweep over dataset@generator),
// or a key of one way next to another way (--set dataset@size=512 with --set dataset@file=...):
// refused at the --set or <param> that brought it, naming the other.
void check_dataset_ways(const Overrides& o, const std::vector<SweepParam>& sweep) {
  std::vector<std::pair<Key, SourceLocation>> given;
  for (size_t i = 0; i < o.fixed.size(); ++i) given.emplace_back(o.fixed[i].key, o.fixed_where[i]);
  for (const SweepParam& s : sweep) given.emplace_back(s.key, s.where);
  const std::pair<Key, SourceLocation>* way = nullptr;
  for (const auto& g : given) {
    if (!is_dataset_way(g.first)) continue;
    if (way && !(way->first == g.first))
      throw UserError(g.second, g.first.text() + " and " + way->first.text() + " (" +
                                    way->second.to_string() + ") both say what the dataset is; "
                                    "give one of dataset@name, dataset@file, dataset@generator");
    way = &g;
  }
  if (!way) return;
  const std::vector<std::string>& own = dataset_source_keys(way->first.attribute);
  for (const auto& [key, where] : given) {
    if (key.element != "dataset" || is_dataset_way(key)) continue;
    if (std::find(own.begin(), own.end(), key.attribute) != own.end()) continue;
    for (const std::string& other : kDatasetWays) {
      const std::vector<std::string>& theirs = dataset_source_keys(other);
      if (std::find(theirs.begin(), theirs.end(), key.attribute) != theirs.end())
        throw UserError(where, key.text() + " applies only to a dataset given by " + other +
                                   "=, and " + way->first.text() + " (" + way->second.to_string() +
                                   ") gives it by " + way->first.attribute + "=");
    }
  }
}

// Each override alone, then each sweep value with the overrides: a failure is reported at the
// --set or <param> that brought the value.
void check_values(const ExperimentSource& source, const Overrides& o,
                  const std::vector<SweepParam>& sweep) {
  // Where a --set or sweep gives the dataset another way, its dataset keys are tried together
  // (a raw file= needs its dims=, and dims= alone does not fit the file's generator).
  std::vector<Assignment> together;
  bool new_way = false;
  for (const Assignment& a : o.fixed)
    if (a.key.element == "dataset") {
      together.push_back(a);
      new_way = new_way || is_dataset_way(a.key);
    }
  for (const SweepParam& s : sweep)
    if (is_dataset_way(s.key)) {
      together.push_back(Assignment{s.key, s.values.front()});
      new_way = true;
    }
  for (size_t i = 0; i < o.fixed.size(); ++i) {
    std::vector<Assignment> alone = {o.fixed[i]};
    if (new_way && o.fixed[i].key.element == "dataset") alone = together;
    try {
      source.parse(alone, o.selection);
    } catch (const UserError& e) {
      throw UserError(o.fixed_where[i], "value '" + o.fixed[i].value +
                                            "': " + without_location(e.what(), source.path));
    }
  }
  for (const SweepParam& s : sweep) {
    if (s.key.selects_transfer_function()) continue;  // names checked above and in parse_sweep
    for (const std::string& v : s.values) {
      std::vector<Assignment> a = o.fixed;
      a.push_back({s.key, v});
      try {
        source.parse(a, o.selection);
      } catch (const UserError& e) {
        throw UserError(s.where, "value '" + v + "'" +
                                     (s.overridden ? "" : " (for " + s.key.text() + ")") + ": " +
                                     without_location(e.what(), source.path));
      }
    }
  }
}

// The file at the sweep's point `index` (one value index per dimension), its configuration
// labelled with the point's values.
ParsedFile sweep_point(const ExperimentSource& source, const Overrides& o,
                       const std::vector<SweepParam>& sweep, const std::vector<size_t>& index) {
  std::vector<Assignment> a = o.fixed;
  std::optional<std::string> tf = o.selection;
  std::vector<std::pair<std::string, std::string>> labels;
  for (size_t d = 0; d < sweep.size(); ++d) {
    const std::string& v = sweep[d].values[index[d]];
    labels.emplace_back(sweep[d].label, v);
    if (sweep[d].key.selects_transfer_function())
      tf = v;
    else
      a.push_back({sweep[d].key, v});
  }
  ParsedFile f;
  try {
    f = source.parse(a, tf);
  } catch (const UserError& e) {
    throw UserError("in the sweep's configuration " + describe_labels(labels) + ": " + e.what());
  }
  f.config.labels = std::move(labels);
  // radix-k's factors are checked against the node count only when the configuration runs:
  // an error then names the --set or <param> that gave them, as a parse error would.
  for (size_t i = 0; i < o.fixed.size(); ++i)
    if (o.fixed[i].key.text() == "compositing@k") f.config.compositing.k_where = o.fixed_where[i];
  for (const SweepParam& s : sweep)
    if (s.key.text() == "compositing@k") f.config.compositing.k_where = s.where;
  return f;
}

// The cartesian product of the sweep, first parameter outermost, into x.configurations; the
// experiment's name, cost model and paper values from its first configuration.
void add_configurations(const ExperimentSource& source, const Overrides& o,
                        const std::vector<SweepParam>& sweep, Experiment& x) {
  std::vector<size_t> index(sweep.size(), 0);
  for (;;) {
    ParsedFile f = sweep_point(source, o, sweep, index);
    if (x.configurations.empty()) {
      x.name = f.name;
      x.cost_model = f.cost_model;
      x.paper = f.paper;
    }
    x.configurations.push_back(std::move(f.config));
    // Odometer: the last parameter turns fastest.
    size_t d = sweep.size();
    while (d > 0 && ++index[d - 1] == sweep[d - 1].values.size()) index[--d] = 0;
    if (d == 0) break;
  }
}

}  // namespace

Experiment load_experiment(const std::string& path, const std::vector<std::string>& overrides) {
  const std::string text = read_xml_text(path);
  const bool named_transfer_functions = names_transfer_functions(text, path);
  const ExperimentText edited(text, named_transfer_functions);
  const ExperimentSource source{edited, path, named_transfer_functions};
  // The file must be valid as it stands, before any sweep value or override.
  const ParsedFile base = source.parse({}, std::nullopt);
  std::vector<SweepParam> sweep = base.sweep;
  Overrides o;
  std::set<std::string> seen;
  for (const std::string& kv : overrides)
    apply_override(kv, base, named_transfer_functions, seen, sweep, o);
  check_dataset_ways(o, sweep);
  check_values(source, o, sweep);

  Experiment x;
  x.path = path;
  x.overrides = overrides;
  x.fingerprint_text = text;
  add_configurations(source, o, sweep, x);
  return x;
}

void require_platform_hosts(const Experiment& experiment) {
  std::map<std::string, std::optional<std::size_t>> hosts;  // per platform file, read once
  for (std::size_t i = 0; i < experiment.configurations.size(); ++i) {
    const ClusterSpec& c = experiment.configurations[i].cluster;
    if (c.placement != Placement::OnePerHost) continue;
    auto it = hosts.find(c.platform);
    if (it == hosts.end()) it = hosts.emplace(c.platform, count_render_hosts(c.platform)).first;
    // An unreadable file is load_platform's to report, with SimGrid's reason.
    if (!it->second || *it->second >= std::size_t(c.nodes)) continue;
    std::vector<std::pair<std::string, std::string>> shown{{"nodes", std::to_string(c.nodes)}};
    for (const auto& label : experiment.configurations[i].labels)
      if (label.first != "nodes") shown.push_back(label);
    const std::string labels = describe_labels(shown);
    throw UserError(SourceLocation{experiment.path, c.where.line, "cluster@nodes"},
                    "configuration " + std::to_string(i) + " (" + labels + ") needs " +
                        std::to_string(c.nodes) + " render hosts but its platform " + c.platform +
                        " has " + std::to_string(*it->second) +
                        "; no configuration was run (use a larger platform, `sortlast platform` "
                        "writes one, or placement=\"round-robin\")");
  }
}

}  // namespace sortlast::sim
