#include "kernel/render/geometry.h"

namespace sortlast {

std::string Box3i::to_string() const {
  auto s = [](int64_t v) { return std::to_string(v); };
  return "[" + s(lo[0]) + "," + s(hi[0]) + ")x[" + s(lo[1]) + "," + s(hi[1]) + ")x[" + s(lo[2]) +
         "," + s(hi[2]) + ")";
}

std::string Rect::to_string() const {
  return "[" + std::to_string(x0) + "," + std::to_string(x1) + ")x[" + std::to_string(y0) + "," +
         std::to_string(y1) + ")";
}

}  // namespace sortlast
