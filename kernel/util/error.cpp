#include "kernel/util/error.h"

namespace sortlast {

std::string SourceLocation::to_string() const {
  // Built with append(): GCC 12 at -O3 misreports operator+ chains here (-Wrestrict).
  std::string out = file;
  if (line > 0) out.append(":").append(std::to_string(line));
  if (!field.empty()) {
    if (!out.empty()) out.append(": ");
    out.append(field);
  }
  return out;
}

UserError::UserError(const SourceLocation& where, const std::string& what)
    : std::runtime_error(where.to_string().empty() ? what : where.to_string() + ": " + what) {}

void throw_check_failure(const char* file, int line, const std::string& message) {
  throw InternalError(std::string(file) + ":" + std::to_string(line) + ": internal error: " +
                      message);
}

}  // namespace sortlast
