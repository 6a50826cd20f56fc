// Two channels for errors (see README, "Errors"):
//  - UserError: the user's input is wrong. The message names the place: "file:line: field: what".
//    The CLI prints it and exits with status 2; bindings turn it into a Python exception.
//  - InternalError: a programmer's invariant broke. SL_CHECK* macros print both values.
#pragma once

#include <sstream>
#include <stdexcept>
#include <string>

namespace sortlast {

// Where a user-supplied value came from. Any part may be empty/zero when unknown.
struct SourceLocation {
  std::string file;   // path as the user gave it, or "<command line>"
  int line = 0;       // 1-based; 0 = unknown
  std::string field;  // element/attribute or option name, e.g. "render@step"

  std::string to_string() const;
};

class UserError : public std::runtime_error {
 public:
  UserError(const SourceLocation& where, const std::string& what);
  explicit UserError(const std::string& what) : std::runtime_error(what) {}
};

class InternalError : public std::logic_error {
 public:
  using std::logic_error::logic_error;
};

[[noreturn]] void throw_check_failure(const char* file, int line, const std::string& message);

namespace detail {
template <typename A, typename B>
std::string describe_pair(const char* expr_a, const A& a, const char* op, const char* expr_b,
                          const B& b) {
  std::ostringstream out;
  out.precision(17);
  out << expr_a << " " << op << " " << expr_b << " failed: " << a << " vs " << b;
  return out.str();
}
}  // namespace detail

}  // namespace sortlast

#define SL_CHECK(cond)                                                                \
  do {                                                                                \
    if (!(cond)) ::sortlast::throw_check_failure(__FILE__, __LINE__, "CHECK(" #cond ")"); \
  } while (0)

#define SL_CHECK_OP(a, op, b)                                                              \
  do {                                                                                     \
    const auto& sl_check_a_ = (a);                                                         \
    const auto& sl_check_b_ = (b);                                                         \
    if (!(sl_check_a_ op sl_check_b_))                                                     \
      ::sortlast::throw_check_failure(                                                     \
          __FILE__, __LINE__,                                                              \
          ::sortlast::detail::describe_pair(#a, sl_check_a_, #op, #b, sl_check_b_));       \
  } while (0)

#define SL_CHECK_EQ(a, b) SL_CHECK_OP(a, ==, b)
#define SL_CHECK_NE(a, b) SL_CHECK_OP(a, !=, b)
#define SL_CHECK_LT(a, b) SL_CHECK_OP(a, <, b)
#define SL_CHECK_LE(a, b) SL_CHECK_OP(a, <=, b)
#define SL_CHECK_GT(a, b) SL_CHECK_OP(a, >, b)
#define SL_CHECK_GE(a, b) SL_CHECK_OP(a, >=, b)
