// Inter-node data decomposition (docs/design.md, "Cluster semantics"): a KD-tree over the brick
// grid cuts it into one convex box of bricks per node, for any node count N >= 1.
//
// Construction, recursively on a box of bricks holding n nodes (n >= 2): the low side gets
// floor(n/2) nodes and the high side ceil(n/2); the box is cut across the axis with the most
// bricks (ties in the order `ties`: x, then y, then z by default) at the brick index proportional
// to the node split, rounded to nearest. On a cube of bricks every axis ties at the root, so
// `ties` picks the first cut, and with it whether two nodes see each other across the cut or
// side by side for a given view. Every side must hold at least one brick per node it gets, so
// the cut is clamped into the feasible range; in the rare box where the halved node split cannot be cut on any axis
// (e.g. 9 nodes on 3x3x1 bricks: no box of 4 bricks leaves a box of 5), the node split nearest to
// the halves that can be cut is used instead. One always exists when the box has at least n
// bricks, so the only unsupported case is N > brick count: a UserError naming "cluster@nodes"
// (empty regions would be nodes that idle and still take part in compositing; refusing them keeps
// every region non-empty, which the compositing code relies on).
//
// Node ids are the leaves in depth-first order, low side first, so regions of consecutive nodes
// are neighbours. Consecutive levels usually cut different axes (the cut axis halves), as in the
// paper's Fig. 12 discussion.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "kernel/render/brick.h"
#include "kernel/render/geometry.h"
#include "kernel/render/visibility.h"
#include "kernel/util/error.h"

namespace sortlast {

// The axes (0 = x, 1 = y, 2 = z) in the order a tie between them is broken: a permutation.
using AxisOrder = std::array<int, 3>;
constexpr AxisOrder kAxesXyz = {0, 1, 2};

// "xyz", "yzx", ... (a permutation of the three letters) as an AxisOrder, UserError at `where`
// for anything else.
AxisOrder parse_axis_order(const std::string& text, const SourceLocation& where);
// The inverse: {1, 2, 0} -> "yzx".
std::string axis_order_name(const AxisOrder& order);

class Decomposition {
 public:
  // nodes >= 1 and <= layout.brick_count(), UserError at `where` otherwise; `ties` must be a
  // permutation (checked).
  Decomposition(const BrickLayout& layout, int nodes,
                const SourceLocation& where = SourceLocation{"", 0, "cluster@nodes"},
                const AxisOrder& ties = kAxesXyz);

  int node_count() const { return int(regions_.size()); }
  const BrickLayout& layout() const { return layout_; }
  // Region of a node: half-open box of brick coordinates, never empty.
  const Box3i& region(int node) const { return regions_[size_t(node)]; }
  const std::vector<Box3i>& regions() const { return regions_; }
  int node_of_brick(int64_t brick_id) const { return node_of_brick_[size_t(brick_id)]; }

  // The region's domain box in voxel coordinates: the union of its bricks' domain boxes.
  void region_domain(int node, std::array<double, 3>& lo, std::array<double, 3>& hi) const;
  // The same box in world mm (voxel coordinates times spacing), as Camera::footprint takes it.
  void region_domain_mm(int node, const std::array<double, 3>& spacing, std::array<double, 3>& lo,
                        std::array<double, 3>& hi) const;

  // Nodes front to back for the view: the KD-tree traversed with the eye's side of each cut
  // first (exact for the same reason as brick_visibility_order).
  std::vector<int> node_visibility_order(const ViewSide& view) const;
  // rank[node] = position of the node in node_visibility_order (0 = front).
  std::vector<int> node_visibility_ranks(const ViewSide& view) const;

  // The bricks of `order` (any front-to-back list of brick ids, e.g. Renderer::visible_order,
  // which leaves culled bricks out) that lie in the node's region, in the same order. A sub-list
  // of a front-to-back order is front to back.
  std::vector<int64_t> node_bricks(int node, const std::vector<int64_t>& order) const;
  // The same for every node at once: result[node].
  std::vector<std::vector<int64_t>> bricks_by_node(const std::vector<int64_t>& order) const;

  // One line per node: "node 3: bricks [0,4)x[4,8)x[0,8) (128 bricks)".
  std::string to_string() const;

 private:
  // A KD-tree node: either a cut (axis, brick index `cut`, children) or a leaf (`node` >= 0).
  struct KdNode {
    int axis = -1;
    int64_t cut = 0;  // brick index of the cut plane along `axis`
    int low = -1, high = -1;
    int node = -1;
  };

  int build(const Box3i& box, int nodes);
  void traverse(int kd, const ViewSide& view, std::vector<int>& out) const;

  BrickLayout layout_;
  AxisOrder ties_;
  std::vector<Box3i> regions_;
  std::vector<KdNode> tree_;  // tree_[0] is the root
  std::vector<int> node_of_brick_;
};

}  // namespace sortlast
