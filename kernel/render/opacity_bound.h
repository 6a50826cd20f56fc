// A conservative bound on how opaque any pixel of a frame can become, from the classification
// table and the kept bricks' value ranges alone (no ray is cast): the simulator's fidelity
// levels (sim/README.md, "Fidelity levels") skip the occlusion machinery when it proves that no
// pixel reaches the opaque level.
//
// Why it holds: a ray's transmittance is the product of (1 - alpha) over its segments. Every
// segment inside a kept brick reads values within the brick's stored value range, and its
// opacity is a bilinear (linear for post-classification) blend of table entries whose indices
// lie in floor(lo * (N-1)) .. ceil(hi * (N-1)) (PreintegrationTable::transparent reads the same
// cells); so its alpha is at most the brick's largest such entry (taken over blocks of
// entries: a little more, at no more than 65 x 65 looks per brick). A ray takes at most
// max_segments segments through the volume (its diagonal over the step, plus one partial
// segment at each brick boundary and at each end), at most a brick's diagonal over the step
// plus 2 in one brick, and crosses at most cx + cy + cz - 2 bricks. The densest bricks filled
// first give the largest optical depth such a ray can have, hence min_transmittance. It knows
// nothing of where the opacity lies in a brick: a thin opaque shell counts as a solid block,
// so scenes whose rays meet little opacity but whose bricks span dense values stay unproven.
#pragma once

#include <cstdint>

#include "kernel/render/renderer.h"

namespace sortlast {

struct OpacityBound {
  double max_segment_alpha = 0;  // largest opacity of one segment in any kept brick, [0, 1]
  int64_t max_segments = 0;      // most segments one ray can take through the volume
  double min_transmittance = 1;  // lower bound on every pixel's transmittance

  // True unless the bound proves that no pixel's transmittance falls to `opaque_t` (the
  // frame's RenderParams::opaque_transmittance(); < 0: nothing is ever opaque). A margin of
  // one float rounding per segment covers the ray caster's single-precision products.
  bool may_become_opaque(float opaque_t) const;
};

// The bound for `renderer`'s kept bricks under its classification table and step.
OpacityBound opacity_bound(const Renderer& renderer);

}  // namespace sortlast
