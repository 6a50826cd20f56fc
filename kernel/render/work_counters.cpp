#include "kernel/render/work_counters.h"

#include <sstream>

namespace sortlast {

WorkCounters& WorkCounters::operator+=(const WorkCounters& o) {
  bricks_rendered += o.bricks_rendered;
  bricks_marched += o.bricks_marched;
  footprint_pixels += o.footprint_pixels;
  rays_cast += o.rays_cast;
  rays_skipped_occluded += o.rays_skipped_occluded;
  segments += o.segments;
  empty_segments += o.empty_segments;
  shaded_segments += o.shaded_segments;
  visible_segments += o.visible_segments;
  early_terminations += o.early_terminations;
  pixels_blended += o.pixels_blended;
  return *this;
}

std::string WorkCounters::to_string() const {
  std::ostringstream out;
  out << "bricks " << bricks_rendered << ", bricks marched " << bricks_marched
      << ", footprint pixels " << footprint_pixels
      << ", rays " << rays_cast << ", rays skipped (occluded) " << rays_skipped_occluded
      << ", segments " << segments << ", empty segments skipped " << empty_segments
      << ", shaded segments " << shaded_segments << ", visible segments " << visible_segments
      << ", early terminations " << early_terminations << ", pixels blended " << pixels_blended;
  return out.str();
}

}  // namespace sortlast
