// Visibility order: a front-to-back order of the cells of an axis-aligned grid for an eye, by
// BSP traversal (split the cell range at an internal plane, visit the eye's side first). Exact
// for perspective and orthographic views: a ray can only cross a splitting plane from the eye's
// side to the other, so no cell can occlude one visited before it.
#pragma once

#include <cstdint>
#include <vector>

#include <glm/glm.hpp>

#include "kernel/render/brick.h"
#include "kernel/render/camera.h"

namespace sortlast {

// Which side of an axis-aligned plane the viewer sees first.
struct ViewSide {
  bool orthographic = false;
  glm::dvec3 eye{0};        // voxel coordinates (perspective)
  glm::dvec3 direction{0};  // view direction in voxel coordinates (orthographic)

  static ViewSide of(const Camera& camera, const std::array<double, 3>& spacing);
  // True if the half-space coordinate[axis] < plane is visited first.
  bool low_side_first(int axis, double plane) const;
};

// Front-to-back order of all bricks of the layout (brick ids).
std::vector<int64_t> brick_visibility_order(const BrickLayout& layout, const ViewSide& view);

}  // namespace sortlast
