#include "kernel/util/xml.h"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>

namespace sortlast {

double parse_number(const std::string& text, const SourceLocation& where) {
  const char* begin = text.c_str();
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(begin, &end);
  while (end && *end && std::isspace(static_cast<unsigned char>(*end))) ++end;
  // The end of the text, not the first NUL: "10\0x" (binary data in a header) is not 10.
  if (end == begin || end != begin + text.size() || text.empty())
    throw UserError(where, "'" + text + "' is not a number");
  if (!std::isfinite(v) || errno == ERANGE)
    throw UserError(where, "'" + text + "' is not a finite number");
  return v;
}

int64_t parse_integer(const std::string& text, const SourceLocation& where) {
  const char* begin = text.c_str();
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(begin, &end, 10);
  while (end && *end && std::isspace(static_cast<unsigned char>(*end))) ++end;
  if (end == begin || end != begin + text.size() || text.empty())
    throw UserError(where, "'" + text + "' is not an integer");
  if (errno == ERANGE) throw UserError(where, "'" + text + "' is out of range");
  return int64_t(v);
}

std::string read_xml_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw UserError(SourceLocation{path, 0, ""}, "cannot open file");
  std::ostringstream text;
  text << in.rdbuf();
  return text.str();
}

XmlDocument XmlDocument::load(const std::string& path) { return parse(read_xml_text(path), path); }

XmlDocument XmlDocument::parse(const std::string& text, const std::string& display_name) {
  XmlDocument d;
  d.state_ = std::make_shared<State>();
  State& s = *d.state_;
  s.path = display_name;
  s.text = text;
  s.line_starts.push_back(0);
  for (size_t i = 0; i < s.text.size(); ++i)
    if (s.text[i] == '\n') s.line_starts.push_back(ptrdiff_t(i + 1));
  const pugi::xml_parse_result r = s.doc.load_buffer(s.text.data(), s.text.size(),
                                                     pugi::parse_default, pugi::encoding_utf8);
  if (!r)
    throw UserError(SourceLocation{display_name, d.line_of(r.offset), ""},
                    std::string("malformed XML: ") + r.description());
  return d;
}

int XmlDocument::line_of(ptrdiff_t offset) const {
  const auto& ls = state_->line_starts;
  return int(std::upper_bound(ls.begin(), ls.end(), offset) - ls.begin());
}

XmlElement XmlDocument::root(const std::string& expected_name) const {
  pugi::xml_node r = state_->doc.document_element();
  XmlElement e(r, state_);
  if (!r) throw UserError(SourceLocation{state_->path, 1, ""}, "empty XML document");
  if (expected_name != r.name())
    throw UserError(e.where(), "root element is <" + std::string(r.name()) + ">, expected <" +
                                   expected_name + ">");
  state_->used.insert(r.internal_object());
  return e;
}

void XmlDocument::finish() const {
  // Depth-first, document order: the first unread item is the one reported.
  struct Walker {
    const XmlDocument& doc;
    void visit(const pugi::xml_node& n) const {
      XmlElement e(n, doc.state_);
      if (!doc.state_->used.count(n.internal_object()))
        throw UserError(e.where(), "unknown or unused element <" + std::string(n.name()) + ">");
      for (pugi::xml_attribute a = n.first_attribute(); a; a = a.next_attribute())
        if (!doc.state_->used.count(a.internal_object()))
          throw UserError(e.where(a.name()), "unknown or unused attribute '" +
                                                 std::string(a.name()) + "'");
      for (pugi::xml_node c = n.first_child(); c; c = c.next_sibling()) {
        if (c.type() == pugi::node_element) {
          visit(c);
        } else if (c.type() == pugi::node_pcdata || c.type() == pugi::node_cdata) {
          std::string t = c.value();
          if (t.find_first_not_of(" \t\r\n") != std::string::npos &&
              !doc.state_->used.count(c.internal_object()))
            throw UserError(e.where(), "unexpected text inside <" + std::string(n.name()) + ">");
        }
      }
    }
  };
  Walker{*this}.visit(state_->doc.document_element());
}

XmlElement::XmlElement(pugi::xml_node node, std::shared_ptr<XmlDocument::State> state)
    : node_(node), state_(std::move(state)) {}

int XmlElement::line() const {
  if (!node_ || !state_) return 0;
  XmlDocument d;
  d.state_ = state_;
  return d.line_of(node_.offset_debug());
}

SourceLocation XmlElement::where(const std::string& attribute) const {
  std::string field = node_ ? node_.name() : "";
  if (!attribute.empty()) field += "@" + attribute;
  return SourceLocation{state_ ? state_->path : "", line(), field};
}

pugi::xml_attribute XmlElement::attr(const std::string& attribute) const {
  pugi::xml_attribute a = node_.attribute(attribute.c_str());
  if (a) state_->used.insert(a.internal_object());
  return a;
}

bool XmlElement::has(const std::string& attribute) const {
  return bool(node_.attribute(attribute.c_str()));
}

std::string XmlElement::string(const std::string& attribute) const {
  pugi::xml_attribute a = attr(attribute);
  if (!a) throw UserError(where(attribute), "required attribute is missing");
  return a.value();
}

std::string XmlElement::string(const std::string& attribute, const std::string& fallback) const {
  pugi::xml_attribute a = attr(attribute);
  return a ? std::string(a.value()) : fallback;
}

double XmlElement::number(const std::string& attribute) const {
  return parse_number(string(attribute), where(attribute));
}

double XmlElement::number(const std::string& attribute, double fallback) const {
  return has(attribute) ? number(attribute) : fallback;
}

int64_t XmlElement::integer(const std::string& attribute) const {
  return parse_integer(string(attribute), where(attribute));
}

int64_t XmlElement::integer(const std::string& attribute, int64_t fallback) const {
  return has(attribute) ? integer(attribute) : fallback;
}

bool XmlElement::boolean(const std::string& attribute, bool fallback) const {
  if (!has(attribute)) return fallback;
  const std::string v = string(attribute);
  if (v == "on" || v == "true" || v == "1" || v == "yes") return true;
  if (v == "off" || v == "false" || v == "0" || v == "no") return false;
  throw UserError(where(attribute), "'" + v + "' is not a boolean (use on/off)");
}

std::vector<double> XmlElement::numbers(const std::string& attribute, size_t count) const {
  std::istringstream in(string(attribute));
  std::vector<double> out;
  std::string word;
  while (in >> word) out.push_back(parse_number(word, where(attribute)));
  if (out.empty() || (count && out.size() != count))
    throw UserError(where(attribute), "expected " +
                                          (count ? std::to_string(count) : std::string("some")) +
                                          " numbers, got " + std::to_string(out.size()));
  return out;
}

std::array<double, 3> XmlElement::vec3(const std::string& attribute) const {
  const std::vector<double> v = numbers(attribute, 3);
  return {v[0], v[1], v[2]};
}

std::string XmlElement::choice(const std::string& attribute,
                               const std::vector<std::string>& choices,
                               const std::string& fallback) const {
  if (!has(attribute)) return fallback;
  const std::string v = string(attribute);
  if (std::find(choices.begin(), choices.end(), v) != choices.end()) return v;
  std::string list;
  for (const std::string& c : choices) list += (list.empty() ? "" : ", ") + c;
  throw UserError(where(attribute), "'" + v + "' is not one of: " + list);
}

void XmlElement::mark(const pugi::xml_node& n) const { state_->used.insert(n.internal_object()); }

XmlElement XmlElement::child(const std::string& name) const {
  pugi::xml_node c = node_.child(name.c_str());
  if (c) {
    if (c.next_sibling(name.c_str()))
      throw UserError(XmlElement(c.next_sibling(name.c_str()), state_).where(),
                      "element <" + name + "> may appear only once here");
    mark(c);
  }
  return XmlElement(c, state_);
}

XmlElement XmlElement::required_child(const std::string& name) const {
  XmlElement c = child(name);
  if (!c) throw UserError(where(), "missing required element <" + name + ">");
  return c;
}

std::vector<XmlElement> XmlElement::children(const std::string& name) const {
  std::vector<XmlElement> out;
  for (pugi::xml_node c = node_.child(name.c_str()); c; c = c.next_sibling(name.c_str())) {
    mark(c);
    out.emplace_back(c, state_);
  }
  return out;
}

void XmlElement::mark_all_read() const {
  mark(node_);
  for (pugi::xml_attribute a = node_.first_attribute(); a; a = a.next_attribute())
    state_->used.insert(a.internal_object());
  for (pugi::xml_node c = node_.first_child(); c; c = c.next_sibling()) {
    mark(c);
    if (c.type() == pugi::node_element) XmlElement(c, state_).mark_all_read();
  }
}

std::string escape_attribute(const std::string& value) {
  std::string out;
  for (const char c : value) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      case '\'': out += "&apos;"; break;
      case '\n': out += "&#10;"; break;
      case '\r': out += "&#13;"; break;
      case '\t': out += "&#9;"; break;
      default: out += c;
    }
  }
  return out;
}

}  // namespace sortlast
