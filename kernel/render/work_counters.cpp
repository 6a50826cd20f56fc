#include "kernel/render/work_counters.h"

#include <sstream>

namespace sortlast {

const std::array<WorkCounterField, kWorkCounterCount>& work_counter_fields() {
  static constexpr std::array<WorkCounterField, kWorkCounterCount> fields{{
      {"bricks_rendered", "bricks", &WorkCounters::bricks_rendered},
      {"bricks_marched", "bricks marched", &WorkCounters::bricks_marched},
      {"footprint_pixels", "footprint pixels", &WorkCounters::footprint_pixels},
      {"rays_cast", "rays", &WorkCounters::rays_cast},
      {"rays_skipped_occluded", "rays skipped (occluded)", &WorkCounters::rays_skipped_occluded},
      {"rays_coarse", "rays at the coarse step", &WorkCounters::rays_coarse},
      {"segments", "segments", &WorkCounters::segments},
      {"empty_segments", "empty segments skipped", &WorkCounters::empty_segments},
      {"empty_leaps", "empty leaps", &WorkCounters::empty_leaps},
      {"shaded_segments", "shaded segments", &WorkCounters::shaded_segments},
      {"visible_segments", "visible segments", &WorkCounters::visible_segments},
      {"lit_segments", "lit segments", &WorkCounters::lit_segments},
      {"cells_swept", "cells swept", &WorkCounters::cells_swept},
      {"shaded_cells_swept", "shaded cells swept", &WorkCounters::shaded_cells_swept},
      {"nearest_segments", "nearest segments", &WorkCounters::nearest_segments},
      {"nearest_shaded_segments", "nearest shaded segments",
       &WorkCounters::nearest_shaded_segments},
      {"post_segments", "post-classified segments", &WorkCounters::post_segments},
      {"post_visible_segments", "post-classified visible segments",
       &WorkCounters::post_visible_segments},
      {"early_terminations", "early terminations", &WorkCounters::early_terminations},
      {"pixels_blended", "pixels blended", &WorkCounters::pixels_blended},
  }};
  return fields;
}

WorkCounters& WorkCounters::operator+=(const WorkCounters& o) {
  for (const WorkCounterField& f : work_counter_fields()) this->*f.member += o.*f.member;
  return *this;
}

std::string WorkCounters::to_string() const {
  std::ostringstream out;
  const char* sep = "";
  for (const WorkCounterField& f : work_counter_fields()) {
    out << sep << f.label << ' ' << this->*f.member;
    sep = ", ";
  }
  return out.str();
}

}  // namespace sortlast
