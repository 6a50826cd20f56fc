#include "kernel/render/compositing.h"

#include <cstring>

namespace sortlast {

int64_t composite_under(TileImage& dst, const TileImage& src, float opaque_t) {
  const Rect r = dst.rect().intersect(src.rect());
  if (r.empty()) return 0;
  for (int y = r.y0; y < r.y1; ++y) {
    RgbT* d = &dst.at(r.x0, y);
    const RgbT* s = &src.at(r.x0, y);
    for (int x = 0; x < r.width(); ++x) composite_pixel_under(d[x], s[x], opaque_t);
  }
  return r.area();
}

int64_t composite_under(TileImage& dst, const Rect& rect, const std::byte* src, float opaque_t) {
  const Rect r = dst.rect().intersect(rect);
  if (r.empty()) return 0;
  const size_t row_bytes = size_t(rect.width()) * sizeof(RgbT);
  for (int y = r.y0; y < r.y1; ++y) {
    RgbT* d = &dst.at(r.x0, y);
    const std::byte* s =
        src + size_t(y - rect.y0) * row_bytes + size_t(r.x0 - rect.x0) * sizeof(RgbT);
    for (int x = 0; x < r.width(); ++x) {
      RgbT p;
      std::memcpy(&p, s + size_t(x) * sizeof(RgbT), sizeof p);
      composite_pixel_under(d[x], p, opaque_t);
    }
  }
  return r.area();
}

}  // namespace sortlast
