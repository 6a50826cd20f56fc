#include "kernel/util/number_text.h"

#include <charconv>
#include <cmath>

#include "kernel/util/error.h"

namespace sortlast {

std::string shortest_text(double v) {
  if (std::isnan(v)) return "nan";
  char buf[64];  // the longest double (-2.2250738585072014e-308) takes 24 characters
  const auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  SL_CHECK(ec == std::errc());
  return std::string(buf, end);
}

}  // namespace sortlast
