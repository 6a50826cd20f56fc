// The order in which a node takes its bricks (occlusion@schedule). Blending is unaffected: a
// brick is still blended only once every brick in front of it whose footprint overlaps it is
// blended (BlendScheduler, node_renderer.h), so only when pixels become opaque changes, never
// what the node's buffer holds at the end (see BlendScheduler for why that is bit-identical).
//  Visibility     front to back (the paper's order; default);
//  OccluderFirst  bricks with a high expected opacity contribution first, each brick still
//                 after every brick in front of it that overlaps it (a topological order of the
//                 blend dependencies; BlendScheduler::take_order says how it is chosen);
//  OccluderFirstBehind  the same, counting only the footprint pixels that some node behind
//                 this one covers: opacity there is what spans can save work with. A node with
//                 nobody behind (a lone node, the back node) takes the visibility order.
#pragma once

#include <string>
#include <vector>

#include "kernel/render/brick.h"
#include "kernel/render/raycaster.h"

namespace sortlast {

enum class BrickSchedule { Visibility, OccluderFirst, OccluderFirstBehind };
inline constexpr BrickSchedule kDefaultBrickSchedule = BrickSchedule::Visibility;
const char* to_string(BrickSchedule s);
// "visibility", "occluder-first" or "occluder-first-behind"; InternalError otherwise (the
// experiment parser checks names).
BrickSchedule parse_brick_schedule(const std::string& name);
// The names, in the enum's order.
std::vector<std::string> brick_schedule_names();

// The expected opacity contribution of a brick before it is rendered, in pixels (opaque-pixel
// equivalents): footprint area (pixels, the clamped footprint) times the expected opacity of one
// ray through the brick, 1 - (1 - a)^s, where
//  a  the mean opacity of one ray segment in the brick: the histogram's (Brick::histogram)
//     average, over the stored voxels, of the classification table's opacity for a segment of
//     constant value at the bin's centre (pre-integrated: the table entry (u, u); post-
//     classification: the entry at u), a per-step opacity in [0, 1];
//  s  the brick's mean thickness in ray steps: the cube root of its domain's volume (mm^3) over
//     the step (mm).
// It assumes the opaque voxels are spread evenly through the brick: a thin opaque shell counts
// as a haze. Cost: kBrickHistogramBins table lookups per call (take_priorities makes them once
// per node and frame), then kBrickHistogramBins multiply-adds and one pow per brick: less than
// marching one ray through the brick, so not counted in WorkCounters.
// A culled brick contributes 0.
double expected_opacity(const FrameContext& ctx, const Brick& brick, const Rect& footprint);

// The take priorities of a node's bricks (ids `order`, front to back, footprints `footprints`,
// one per brick) under schedule `s`: empty for Visibility (take in visibility order); for
// OccluderFirst each brick's expected_opacity; for OccluderFirstBehind that times the fraction
// of the footprint's pixels that lie in at least one of `behind` (the bounding rectangles of
// the nodes behind this one; none: every priority 0, the visibility order). The fractions come
// from one coverage table over the footprints' bounding box: O(that box's pixels + rects behind)
// per node and frame, host work only (not counted in WorkCounters).
std::vector<double> take_priorities(const FrameContext& ctx, const std::vector<int64_t>& order,
                                    const std::vector<Rect>& footprints, BrickSchedule s,
                                    const std::vector<Rect>& behind = {});

}  // namespace sortlast
