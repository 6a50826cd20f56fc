#include "kernel/cluster/decomposition.h"

#include <algorithm>
#include <cstdlib>

namespace sortlast {

namespace {

struct Cut {
  int axis = -1;
  int64_t index = 0;  // brick index of the plane
  int low_nodes = 0;
};

int64_t ceil_div(int64_t a, int64_t b) { return (a + b - 1) / b; }

// A cut of `box` giving `low_nodes` of `nodes` to the low side, or axis -1 if none can give each
// side a brick per node. Axes are tried by decreasing brick count (stable: in the order `ties`
// on ties).
Cut find_cut(const Box3i& box, int nodes, int low_nodes, const AxisOrder& ties) {
  AxisOrder axes = ties;
  std::stable_sort(axes.begin(), axes.end(),
                   [&](int a, int b) { return box.extent(a) > box.extent(b); });
  const int high_nodes = nodes - low_nodes;
  for (int axis : axes) {
    const int64_t n = box.extent(axis);
    if (n < 2) continue;
    const int64_t cross = box.count() / n;  // bricks per slab across the axis
    const int64_t min_low = std::max<int64_t>(1, ceil_div(low_nodes, cross));
    const int64_t max_low = std::min<int64_t>(n - 1, n - ceil_div(high_nodes, cross));
    if (min_low > max_low) continue;
    // Proportional, rounded to nearest (halves up): n * low_nodes / nodes.
    const int64_t want = (2 * n * low_nodes + nodes) / (2 * int64_t(nodes));
    return {axis, box.lo[axis] + std::clamp(want, min_low, max_low), low_nodes};
  }
  return {};
}

}  // namespace

AxisOrder parse_axis_order(const std::string& text, const SourceLocation& where) {
  AxisOrder order{};
  bool seen[3] = {false, false, false};
  bool valid = text.size() == 3;
  for (size_t i = 0; valid && i < 3; ++i) {
    const int axis = text[i] - 'x';
    valid = axis >= 0 && axis < 3 && !seen[axis];
    if (valid) {
      seen[axis] = true;
      order[i] = axis;
    }
  }
  if (!valid)
    throw UserError(where, "must be the three axes x, y, z in some order (e.g. xyz, yzx), got '" +
                               text + "'");
  return order;
}

std::string axis_order_name(const AxisOrder& order) {
  std::string name;
  for (int axis : order) name += char('x' + axis);
  return name;
}

Decomposition::Decomposition(const BrickLayout& layout, int nodes, const SourceLocation& where,
                             const AxisOrder& ties)
    : layout_(layout), ties_(ties) {
  AxisOrder sorted = ties;  // a permutation: 0, 1, 2 once sorted
  std::sort(sorted.begin(), sorted.end());
  for (int a = 0; a < 3; ++a) SL_CHECK_EQ(sorted[size_t(a)], a);
  if (nodes < 1 || int64_t(nodes) > layout.brick_count())
    throw UserError(where, "node count must be in [1, " + std::to_string(layout.brick_count()) +
                               "] (one brick at least per node; the brick grid is " +
                               std::to_string(layout.counts()[0]) + "x" +
                               std::to_string(layout.counts()[1]) + "x" +
                               std::to_string(layout.counts()[2]) + "), got " +
                               std::to_string(nodes));
  regions_.reserve(size_t(nodes));
  tree_.reserve(size_t(2 * nodes - 1));
  build(Box3i{{0, 0, 0}, layout.counts()}, nodes);
  SL_CHECK_EQ(int(regions_.size()), nodes);

  node_of_brick_.assign(size_t(layout.brick_count()), -1);
  for (int node = 0; node < nodes; ++node) {
    const Box3i& r = regions_[size_t(node)];
    for (int64_t z = r.lo[2]; z < r.hi[2]; ++z)
      for (int64_t y = r.lo[1]; y < r.hi[1]; ++y)
        for (int64_t x = r.lo[0]; x < r.hi[0]; ++x) {
          int& owner = node_of_brick_[size_t(layout.id_of({x, y, z}))];
          SL_CHECK_EQ(owner, -1);
          owner = node;
        }
  }
}

int Decomposition::build(const Box3i& box, int nodes) {
  SL_CHECK_GE(box.count(), int64_t(nodes));
  const int index = int(tree_.size());
  tree_.emplace_back();
  if (nodes == 1) {
    tree_[size_t(index)].node = int(regions_.size());
    regions_.push_back(box);
    return index;
  }
  // Node splits by distance from the halves: floor(n/2), ceil(n/2), then further out.
  Cut cut;
  const int half = nodes / 2;
  for (int delta = 0; cut.axis < 0 && delta < nodes; ++delta) {
    for (int low : {half - delta, nodes - half + delta}) {
      if (low < 1 || low > nodes - 1) continue;
      cut = find_cut(box, nodes, low, ties_);
      if (cut.axis >= 0) break;
    }
  }
  SL_CHECK_GE(cut.axis, 0);  // always feasible when box.count() >= nodes
  Box3i low_box = box, high_box = box;
  low_box.hi[cut.axis] = cut.index;
  high_box.lo[cut.axis] = cut.index;
  const int low = build(low_box, cut.low_nodes);
  const int high = build(high_box, nodes - cut.low_nodes);
  KdNode& k = tree_[size_t(index)];
  k.axis = cut.axis;
  k.cut = cut.index;
  k.low = low;
  k.high = high;
  return index;
}

void Decomposition::region_domain(int node, std::array<double, 3>& lo,
                                  std::array<double, 3>& hi) const {
  const Box3i& r = region(node);
  for (int a = 0; a < 3; ++a) {
    // Same formula as BrickLayout::domain for the first and last brick of the range.
    lo[a] = double(r.lo[a] * layout_.brick_size());
    hi[a] = double(std::min<int64_t>(r.hi[a] * layout_.brick_size(), layout_.dims()[a] - 1));
  }
}

void Decomposition::region_domain_mm(int node, const std::array<double, 3>& spacing,
                                     std::array<double, 3>& lo, std::array<double, 3>& hi) const {
  region_domain(node, lo, hi);
  for (int a = 0; a < 3; ++a) {
    lo[a] *= spacing[a];
    hi[a] *= spacing[a];
  }
}

void Decomposition::traverse(int kd, const ViewSide& view, std::vector<int>& out) const {
  const KdNode& k = tree_[size_t(kd)];
  if (k.node >= 0) {
    out.push_back(k.node);
    return;
  }
  // The plane in voxel coordinates, as visibility.cpp computes it for brick cuts.
  const double plane = double(k.cut * layout_.brick_size());
  const bool low_first = view.low_side_first(k.axis, plane);
  traverse(low_first ? k.low : k.high, view, out);
  traverse(low_first ? k.high : k.low, view, out);
}

std::vector<int> Decomposition::node_visibility_order(const ViewSide& view) const {
  std::vector<int> out;
  out.reserve(regions_.size());
  traverse(0, view, out);
  return out;
}

std::vector<int> Decomposition::node_visibility_ranks(const ViewSide& view) const {
  const std::vector<int> order = node_visibility_order(view);
  std::vector<int> rank(order.size());
  for (size_t i = 0; i < order.size(); ++i) rank[size_t(order[i])] = int(i);
  return rank;
}

std::vector<int64_t> Decomposition::node_bricks(int node, const std::vector<int64_t>& order) const {
  std::vector<int64_t> out;
  for (int64_t id : order)
    if (node_of_brick(id) == node) out.push_back(id);
  return out;
}

std::vector<std::vector<int64_t>> Decomposition::bricks_by_node(
    const std::vector<int64_t>& order) const {
  std::vector<std::vector<int64_t>> out(regions_.size());
  for (int64_t id : order) out[size_t(node_of_brick(id))].push_back(id);
  return out;
}

std::string Decomposition::to_string() const {
  std::string out;
  for (size_t i = 0; i < regions_.size(); ++i) {
    out.append("node ").append(std::to_string(i)).append(": bricks ");
    out.append(regions_[i].to_string()).append(" (");
    out.append(std::to_string(regions_[i].count())).append(" bricks)\n");
  }
  return out;
}

}  // namespace sortlast
