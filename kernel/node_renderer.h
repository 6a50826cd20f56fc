// The node renderer (the paper's section 3.1): one shared front-to-back work queue of bricks,
// render threads that each render a brick into a private buffer, a completed queue, and blending
// onto the node's shared buffer only once every brick it depends on (earlier in visibility order,
// overlapping footprint) is blended. The image is bit-identical for any thread count and schedule
// (see Termination in raycaster.h).
#pragma once

#include <cstdint>
#include <set>
#include <vector>

#include "kernel/compositing.h"
#include "kernel/raycaster.h"

namespace sortlast {

// Decides when a rendered brick may be blended. Positions index the bricks in visibility order;
// bricks must be taken in that order. Not thread-safe (callers hold their own lock).
class BlendScheduler {
 public:
  explicit BlendScheduler(std::vector<Rect> footprints);

  size_t size() const { return footprints_.size(); }
  void take(size_t position);
  // The brick at `position` finished rendering; returns the positions that may be blended now,
  // in the order they must be blended (each is then considered blended).
  std::vector<size_t> complete(size_t position);
  bool all_blended() const { return blended_count_ == footprints_.size(); }

 private:
  bool blocked(size_t position) const;

  std::vector<Rect> footprints_;
  std::vector<uint8_t> completed_;
  std::set<size_t> unblended_;  // taken, not yet blended
  size_t next_take_ = 0;
  size_t blended_count_ = 0;
};

// Blends a private buffer under the shared buffer, writing transmittance with relaxed atomic
// stores (render threads read it concurrently). Returns pixels blended.
int64_t blend_into_shared(TileImage& shared, const TileImage& brick_image, float opaque_t);

// Renders the bricks `order` (ids, front to back, none culled) onto `shared` with `threads` render
// threads. Returns the summed work counters.
WorkCounters render_node(const FrameContext& ctx, const std::vector<int64_t>& order,
                         FloatImage& shared, int threads);

}  // namespace sortlast
