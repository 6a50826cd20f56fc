// Work the kernel did, counted where it is done. The simulator prices these counts (cost model);
// they are deterministic for a scene, so simulated times are too.
#pragma once

#include <array>
#include <cstddef>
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
  // Of the rays cast, those marched at the coarse step (RenderParams::lod): their segments are
  // counted with the others, so this count only tells how much the level of detail applied.
  uint64_t rays_coarse = 0;
  uint64_t segments = 0;               // ray segments classified (table look-ups)
  uint64_t empty_segments = 0;         // segments skipped in transparent macrocells
  // Leaps over transparent space: each is one look-up of the empty-distance map and covers one
  // or more of the empty segments, so its count, not theirs, is what skipping costs. The unit is
  // the marcher's own (the scalar marcher leaps by the distance of one cell, the AVX-512 one
  // scans 64 lattice points at a time), so of all counters only this one differs between them.
  uint64_t empty_leaps = 0;
  uint64_t shaded_segments = 0;        // segments with gradient interpolation and shading
  uint64_t visible_segments = 0;       // segments of non-zero opacity (composited)
  // Of those, the ones lit (the shading's normal, diffuse and specular terms: every visible
  // segment with shading on, none without). A shaded segment only reads its gradient unless it
  // is lit too, so shading costs differ in kind, not only in number, between these two counts.
  uint64_t lit_segments = 0;
  // The brick's cells its marched segments sweep (summed over bricks): each segment sweeps the
  // step's length in cells times one pixel's cross-section at the brick's centre, at most one
  // cell's (a ray reads the cells along its own line; raycaster.cpp, cells_per_segment). This
  // estimates the distinct cells its rays read, what the brick's data costs to bring into cache:
  // a dense brick's rays sweep all of it, a sparse one's a few cells, so a fixed price per
  // marched brick misprices one or the other. Unlike segments it does not grow with the image's
  // pixels or with the step's inverse. cells_swept: by the classified segments; shaded_cells_swept:
  // by the shaded ones (gradients read). Rounded per brick; the same in both marchers; a brick
  // rendered in bands (the simulator's band timing) counts per band.
  uint64_t cells_swept = 0;
  uint64_t shaded_cells_swept = 0;
  // Of the segments and of the shaded segments, those marched with nearest-neighbour
  // interpolation (RenderParams::interpolation): a sample reads one voxel and a shaded segment
  // three gradient floats, against trilinear's eight and twenty-four, so the cost model prices
  // them by coefficients of their own. A sum over renders of both kinds holds each kind's share.
  uint64_t nearest_segments = 0;
  uint64_t nearest_shaded_segments = 0;
  // Of the segments and of the visible segments, those post-classified
  // (RenderParams::classification): a segment's class is a 1D table look-up of its front sample
  // and its colour a lerp of the two entries already read, against pre-integration's look-up in
  // the 2D table's cell bits and bilinear alpha and colour; so the cost model prices them by
  // coefficients of their own. Shading does not depend on the classification: shaded and lit
  // segments have no post counts. Counted whatever the interpolation (a nearest segment may be
  // post-classified too), as the nearest counts are whatever the classification.
  uint64_t post_segments = 0;
  uint64_t post_visible_segments = 0;
  uint64_t early_terminations = 0;     // rays stopped because the pixel became opaque
  uint64_t pixels_blended = 0;         // private-buffer pixels composited onto a shared buffer

  WorkCounters& operator+=(const WorkCounters& o);
  bool operator==(const WorkCounters&) const = default;
  std::string to_string() const;
};

// Every counter once, in the order above: the one table that sums, prints, serialises (results
// columns, JSON, the MPI backend's gather, the bindings' dict) and so cannot leave one out.
struct WorkCounterField {
  const char* name;   // as a column or key: "bricks_rendered"
  const char* label;  // in prose: "bricks"
  uint64_t WorkCounters::*member;
};
inline constexpr size_t kWorkCounterCount = 20;
// A counter added to the struct but not to the table would go unsummed and unsaved.
static_assert(sizeof(WorkCounters) == kWorkCounterCount * sizeof(uint64_t),
              "WorkCounters and work_counter_fields() must list the same counters");
const std::array<WorkCounterField, kWorkCounterCount>& work_counter_fields();

}  // namespace sortlast
