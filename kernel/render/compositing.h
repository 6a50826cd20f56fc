// Front-to-back compositing of premultiplied colour + transmittance images ("under").
//
//   C_dst += T_dst * C_src;   T_dst *= T_src
//
// Associative up to float rounding, so fragments composited in visibility order give the image
// of one renderer. Opacity snapping: when a composited pixel's transmittance falls to
// `opaque_t` (= 1 - opacity threshold) or below, it is set to exactly 0. An exactly opaque pixel
// then ignores everything behind it bit-exactly (T * C == 0), which is what makes skipping opaque
// pixels and exchanging occlusion spans leave the image unchanged whatever the schedule.
// opaque_t < 0 disables snapping.
#pragma once

#include <cstddef>
#include <cstdint>

#include "kernel/render/image.h"

namespace sortlast {

// Composites src under dst on the intersection of their rectangles; returns pixels composited.
int64_t composite_under(TileImage& dst, const TileImage& src, float opaque_t);
// The same for a source whose pixels `src` holds as a fragment carries them (RgbT's 16 bytes
// each, the rows of `rect` one after the other; any alignment): a tile owner composites a raw
// fragment straight from its message.
int64_t composite_under(TileImage& dst, const Rect& rect, const std::byte* src, float opaque_t);

inline void composite_pixel_under(RgbT& dst, const RgbT& src, float opaque_t) {
  dst.r += dst.t * src.r;
  dst.g += dst.t * src.g;
  dst.b += dst.t * src.b;
  dst.t *= src.t;
  if (dst.t <= opaque_t) dst.t = 0.0f;
}

}  // namespace sortlast
