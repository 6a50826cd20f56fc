// XML input with locations: every value a user writes can be traced to file:line, and every
// attribute or element that nobody read is an error (a typo must not pass silently).
//
// Usage: XmlDocument doc = XmlDocument::load(path); XmlElement root = doc.root("scene");
// read with root.child(...), e.attribute<double>(...) ...; then doc.finish() throws for the
// first attribute or element that was never read.
#pragma once

#include <array>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <pugixml.hpp>

#include "kernel/util/error.h"

namespace sortlast {

class XmlElement;

// The bytes of the (XML) file at `path`, to parse or to edit as text; a UserError naming the
// file if it cannot be opened.
std::string read_xml_text(const std::string& path);

class XmlDocument {
 public:
  // Throws UserError naming the file (and line, for parse errors) if missing or malformed.
  static XmlDocument load(const std::string& path);
  static XmlDocument parse(const std::string& text, const std::string& display_name);

  XmlElement root(const std::string& expected_name) const;
  const std::string& path() const { return state_->path; }
  int line_of(ptrdiff_t offset) const;
  // Throws UserError for the first element or attribute that was not read.
  void finish() const;

 private:
  friend class XmlElement;
  struct State {
    std::string path;
    std::string text;
    std::vector<ptrdiff_t> line_starts;
    pugi::xml_document doc;
    std::set<const void*> used;  // internal node/attribute objects that were read
  };
  std::shared_ptr<State> state_;
};

class XmlElement {
 public:
  XmlElement() = default;
  XmlElement(pugi::xml_node node, std::shared_ptr<XmlDocument::State> state);

  explicit operator bool() const { return bool(node_); }
  std::string name() const { return node_.name(); }
  int line() const;
  // Location of this element or of one of its attributes ("file:line: element@attribute").
  SourceLocation where(const std::string& attribute = "") const;

  bool has(const std::string& attribute) const;
  // Typed attribute access; the value is marked as read. Missing without default → UserError.
  std::string string(const std::string& attribute) const;
  std::string string(const std::string& attribute, const std::string& fallback) const;
  double number(const std::string& attribute) const;
  double number(const std::string& attribute, double fallback) const;
  int64_t integer(const std::string& attribute) const;
  int64_t integer(const std::string& attribute, int64_t fallback) const;
  bool boolean(const std::string& attribute, bool fallback) const;  // on/off/true/false/1/0
  // Whitespace-separated list of exactly `count` numbers (count 0: any length >= 1).
  std::vector<double> numbers(const std::string& attribute, size_t count = 0) const;
  std::array<double, 3> vec3(const std::string& attribute) const;
  // One of `choices`; anything else → UserError listing them.
  std::string choice(const std::string& attribute, const std::vector<std::string>& choices,
                     const std::string& fallback) const;

  // Children: marking them read. child() returns a null element when absent.
  XmlElement child(const std::string& name) const;
  XmlElement required_child(const std::string& name) const;
  std::vector<XmlElement> children(const std::string& name) const;
  // Marks this element and all of its content as read (for elements passed through verbatim).
  void mark_all_read() const;

 private:
  pugi::xml_attribute attr(const std::string& attribute) const;
  void mark(const pugi::xml_node& n) const;

  pugi::xml_node node_;
  std::shared_ptr<XmlDocument::State> state_;
};

// Parses a number from text with full validation (finite, no trailing junk); UserError at where.
double parse_number(const std::string& text, const SourceLocation& where);
int64_t parse_integer(const std::string& text, const SourceLocation& where);

// `value` as the text of a double-quoted attribute, for files the project writes: markup
// characters as entities; line breaks and tabs as character references, so that they read back
// as themselves (a parser folds literal ones to blanks) and an edit never adds a line.
std::string escape_attribute(const std::string& value);

}  // namespace sortlast
