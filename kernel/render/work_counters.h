// Work the kernel did, counted where it is done. The simulator prices these counts (cost model);
// they are deterministic for a scene, so simulated times are too.
#pragma once

#include <cstdint>
#include <string>

namespace sortlast {

struct WorkCounters {
  uint64_t bricks_rendered = 0;
  // Of those, bricks with at least one ray marched: a brick whose every ray is skipped (its
  // footprint already opaque) or misses it never touches its voxels.
  uint64_t bricks_marched = 0;
  uint64_t footprint_pixels = 0;       // pixels of the bricks' clipped screen rectangles
  uint64_t rays_cast = 0;              // rays that met a brick and were marched
  uint64_t rays_skipped_occluded = 0;  // rays that met a brick but whose pixel was already opaque
  uint64_t segments = 0;               // ray segments classified (table look-ups)
  uint64_t empty_segments = 0;         // segments skipped in transparent macrocells
  uint64_t shaded_segments = 0;        // segments with gradient interpolation and shading
  uint64_t visible_segments = 0;       // segments of non-zero opacity (composited)
  uint64_t early_terminations = 0;     // rays stopped because the pixel became opaque
  uint64_t pixels_blended = 0;         // private-buffer pixels composited onto a shared buffer

  WorkCounters& operator+=(const WorkCounters& o);
  bool operator==(const WorkCounters&) const = default;
  std::string to_string() const;
};

}  // namespace sortlast
