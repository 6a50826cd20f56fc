// The KD-tree decomposition, the nodes' visibility order and the screen tiles of direct send.
#include <catch2/catch.hpp>

#include <algorithm>
#include <random>

#include "kernel/cluster/decomposition.h"
#include "kernel/cluster/direct_send.h"
#include "tests/cpp/cluster/cluster_support.h"

using namespace sortlast;
using namespace sortlast::test;

TEST_CASE("KD decomposition partitions the bricks into convex boxes", "[cluster][decomposition]") {
  SECTION("every brick in exactly one region") {
    for (const Index3 dims : {Index3{65, 65, 65}, Index3{28, 28, 28}, Index3{70, 45, 33}}) {
      const BrickLayout layout(dims, dims[0] == 28 ? 1 : 8, 1);  // 8^3, 27^3, 9x6x4 bricks
      for (int n : kNodeCounts) {
        if (n > layout.brick_count()) continue;
        INFO("grid " << layout.counts()[0] << "x" << layout.counts()[1] << "x" << layout.counts()[2]
                     << ", " << n << " nodes");
        const Decomposition d(layout, n);
        REQUIRE(d.node_count() == n);
        // Every brick in exactly one region, and it is the region's box that holds it.
        std::vector<int> owners(size_t(layout.brick_count()), 0);
        int64_t total = 0, smallest = layout.brick_count(), largest = 0;
        for (int node = 0; node < n; ++node) {
          const Box3i& r = d.region(node);
          REQUIRE(!r.empty());
          REQUIRE(Box3i{{0, 0, 0}, layout.counts()}.intersect(r) == r);
          total += r.count();
          smallest = std::min(smallest, r.count());
          largest = std::max(largest, r.count());
          for (int64_t z = r.lo[2]; z < r.hi[2]; ++z)
            for (int64_t y = r.lo[1]; y < r.hi[1]; ++y)
              for (int64_t x = r.lo[0]; x < r.hi[0]; ++x) {
                const int64_t id = layout.id_of({x, y, z});
                ++owners[size_t(id)];
                REQUIRE(d.node_of_brick(id) == node);
              }
        }
        CHECK(total == layout.brick_count());
        CHECK(std::all_of(owners.begin(), owners.end(), [](int c) { return c == 1; }));
        // No load balancing (as in the paper), but proportional cuts keep every region within
        // twice the ideal share, and equal on a power-of-two grid with a power-of-two count.
        const int64_t ideal = (layout.brick_count() + n - 1) / n;
        CHECK(largest <= 2 * ideal);
        if (layout.counts()[0] == 8 && (n & (n - 1)) == 0) CHECK(largest == smallest);
      }
    }
  }
  SECTION("octants for 8 nodes on 8x8x8 bricks") {
    const Decomposition d(BrickLayout({65, 65, 65}, 8, 1), 8);
    for (int node = 0; node < 8; ++node)
      for (int a = 0; a < 3; ++a) CHECK(d.region(node).extent(a) == 4);
  }
  SECTION("as many nodes as bricks, including grids the halved split cannot cut") {
    // 3x3x1: 9 nodes split 4/5 fails on both axes (no 4-brick box leaves a 5-brick box).
    for (const Index3 dims : {Index3{4, 4, 2}, Index3{3, 4, 6}, Index3{8, 2, 2}}) {
      const BrickLayout layout(dims, 1, 1);
      const Decomposition d(layout, int(layout.brick_count()));
      for (int node = 0; node < d.node_count(); ++node) CHECK(d.region(node).count() == 1);
    }
  }
  SECTION("more nodes than bricks is a user error naming cluster@nodes") {
    const BrickLayout layout({17, 17, 9}, 8, 1);  // 2x2x1 bricks
    CHECK_THROWS_WITH(Decomposition(layout, 5), Catch::Contains("cluster@nodes"));
    CHECK_THROWS_AS(Decomposition(layout, 0), UserError);
    CHECK_NOTHROW(Decomposition(layout, 4));
  }
}

TEST_CASE("the split order picks the axis a tie is cut across", "[cluster][decomposition]") {
  const BrickLayout cube({65, 65, 65}, 8, 1);  // 8x8x8 bricks: every axis ties at the root
  for (const char* name : {"xyz", "xzy", "yxz", "yzx", "zxy", "zyx"}) {
    INFO(name);
    const AxisOrder order = parse_axis_order(name, {});
    CHECK(axis_order_name(order) == name);
    const Decomposition two(cube, 2, {}, order);
    // The first axis of the order is cut in half, the others not at all.
    for (int a = 0; a < 3; ++a) CHECK(two.region(0).extent(a) == (a == order[0] ? 4 : 8));
    // Four nodes: the second cut takes the next axis of the order (both halves tie there).
    const Decomposition four(cube, 4, {}, order);
    for (int a = 0; a < 3; ++a)
      CHECK(four.region(0).extent(a) == (a == order[2] ? 8 : 4));
  }
  // Without a tie the axis with the most bricks is cut whatever the order.
  const Decomposition flat(BrickLayout({65, 33, 33}, 8, 1), 2, {}, parse_axis_order("zyx", {}));
  CHECK(flat.region(0).extent(0) == 4);
  SECTION("anything but a permutation of x, y, z is a user error naming the field") {
    const SourceLocation where{"e.xml", 7, "cluster@split_order"};
    for (const char* bad : {"", "xy", "xyy", "xyzz", "abc", "XYZ", "x z"})
      CHECK_THROWS_WITH(parse_axis_order(bad, where),
                        Catch::Contains("e.xml") && Catch::Contains("cluster@split_order") &&
                            Catch::Contains("'" + std::string(bad) + "'"));
  }
}

TEST_CASE("node visibility order is front to back along every ray", "[cluster][visibility]") {
  const BrickLayout layout({70, 45, 33}, 8, 1);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-40, 110);
  for (int n : {2, 3, 5, 7, 13, 48}) {
    const Decomposition d(layout, n);
    for (int trial = 0; trial < 20; ++trial) {
      ViewSide view;
      view.orthographic = trial % 4 == 3;
      view.eye = {u(rng), u(rng), u(rng)};
      view.direction = glm::normalize(glm::dvec3{35, 22, 16} - view.eye);
      const std::vector<int> order = d.node_visibility_order(view);
      REQUIRE(int(order.size()) == n);
      const std::vector<int> rank = d.node_visibility_ranks(view);
      // Each node's bricks are the global order's, in the same order.
      const std::vector<int64_t> global = brick_visibility_order(layout, view);
      const auto per_node = d.bricks_by_node(global);
      for (int node = 0; node < n; ++node) {
        CHECK(per_node[size_t(node)] == d.node_bricks(node, global));
        CHECK(int64_t(per_node[size_t(node)].size()) == d.region(node).count());
      }
      for (int ray = 0; ray < 40; ++ray) {
        const glm::dvec3 target{u(rng) * 0.5 + 20, u(rng) * 0.3 + 15, u(rng) * 0.2 + 10};
        int last_rank = -1;
        for (const int64_t id : test::bricks_along_ray(layout, view, target)) {
          const int r = rank[size_t(d.node_of_brick(id))];
          INFO(n << " nodes, trial " << trial << ", ray " << ray << ", brick " << id);
          REQUIRE(r >= last_rank);
          last_rank = r;
        }
      }
    }
  }
}

TEST_CASE("screen tiles are near-equal bands covering every pixel once", "[cluster][tiles]") {
  for (int n : {1, 2, 3, 5, 7, 13, 48, 64, 80}) {
    const std::vector<Rect> tiles = screen_tiles(96, 72, n);
    REQUIRE(int(tiles.size()) == n);
    std::vector<int> cover(96 * 72, 0);
    int rows_min = 1 << 30, rows_max = 0;
    for (const Rect& t : tiles) {
      rows_min = std::min(rows_min, t.height());
      rows_max = std::max(rows_max, t.height());
      for (int y = t.y0; y < t.y1; ++y)
        for (int x = t.x0; x < t.x1; ++x) ++cover[size_t(y * 96 + x)];
    }
    INFO(n << " tiles");
    CHECK(std::all_of(cover.begin(), cover.end(), [](int c) { return c == 1; }));
    CHECK(rows_max - rows_min <= 1);
  }
}
