#include "kernel/render/compositing.h"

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

}  // namespace sortlast
