// The chessboard distances of empty-space skipping (kernel/render/brick.h, chessboard_distance)
// against their definition: the least L-infinity distance to a 0 cell, capped at 255.
#include <algorithm>
#include <catch2/catch.hpp>
#include <cstdint>
#include <cstdlib>
#include <random>
#include <vector>

#include "kernel/render/brick.h"

using namespace sortlast;

namespace {

// By definition, over every pair of cells: O(n^2), for small grids.
std::vector<uint8_t> brute_force(const std::vector<uint8_t>& d, const Index3& n) {
  std::vector<uint8_t> out = d;
  auto at = [&](int64_t x, int64_t y, int64_t z) { return size_t((z * n[1] + y) * n[0] + x); };
  for (int64_t z = 0; z < n[2]; ++z)
    for (int64_t y = 0; y < n[1]; ++y)
      for (int64_t x = 0; x < n[0]; ++x) {
        if (d[at(x, y, z)] == 0) continue;
        int64_t best = d[at(x, y, z)];
        for (int64_t c = 0; c < n[2]; ++c)
          for (int64_t b = 0; b < n[1]; ++b)
            for (int64_t a = 0; a < n[0]; ++a)
              if (d[at(a, b, c)] == 0)
                best = std::min(best,
                                std::max({std::abs(a - x), std::abs(b - y), std::abs(c - z)}));
        out[at(x, y, z)] = uint8_t(best);
      }
  return out;
}

// Cells that are 0 with probability `zeros`, else 255.
std::vector<uint8_t> random_mask(const Index3& n, double zeros, uint32_t seed) {
  std::mt19937 rng(seed);
  std::bernoulli_distribution zero(zeros);
  std::vector<uint8_t> d(size_t(n[0] * n[1] * n[2]));
  for (uint8_t& v : d) v = zero(rng) ? 0 : 255;
  return d;
}

}  // namespace

TEST_CASE("chessboard distances equal their definition", "[render][empty]") {
  const std::vector<Index3> shapes = {{7, 5, 6}, {1, 9, 4}, {11, 1, 1}, {5, 6, 1}, {13, 12, 11}};
  for (const Index3& n : shapes)
    for (const double zeros : {0.002, 0.02, 0.2}) {
      std::vector<uint8_t> d = random_mask(n, zeros, uint32_t(n[0] * 131 + n[1] * 7 + n[2]));
      const std::vector<uint8_t> expected = brute_force(d, n);
      chessboard_distance(d, n);
      INFO("dims " << n[0] << " x " << n[1] << " x " << n[2] << ", zeros " << zeros);
      CHECK(d == expected);
    }
}

TEST_CASE("chessboard distances: no 0 cell leaves every cell at 255, one is a cube of rings",
          "[render][empty]") {
  const Index3 n{9, 9, 9};
  std::vector<uint8_t> none(9 * 9 * 9, 255);
  chessboard_distance(none, n);
  CHECK(std::all_of(none.begin(), none.end(), [](uint8_t v) { return v == 255; }));
  std::vector<uint8_t> one(9 * 9 * 9, 255);
  one[(4 * 9 + 4) * 9 + 4] = 0;
  chessboard_distance(one, n);
  CHECK(one[(4 * 9 + 4) * 9 + 4] == 0);
  CHECK(one[(4 * 9 + 4) * 9 + 8] == 4);           // along x
  CHECK(one[(0 * 9 + 1) * 9 + 6] == 4);           // max(2, 3, 4)
  CHECK(one[(8 * 9 + 8) * 9 + 0] == 4);           // a corner
  CHECK(one[(3 * 9 + 5) * 9 + 4] == 1);           // a diagonal neighbour
}

TEST_CASE("a brick's occupied box is the tight bound of its cells that are not transparent",
          "[render][empty]") {
  // Random volumes, few voxels opaque: every brick's empty_distance is 0 exactly inside its
  // occupied box's cells that are not transparent, never outside it, and each face of the box
  // touches such a cell (the box equals their bound); a brick with none has an empty box.
  std::mt19937 rng(7);
  for (int trial = 0; trial < 4; ++trial) {
    std::vector<float> v(20 * 20 * 20, 0.0f);
    std::uniform_int_distribution<size_t> at(0, v.size() - 1);
    for (int i = 0; i < 3 + 2 * trial; ++i) v[at(rng)] = 1.0f;
    const ValueWindow w{0, 1};
    const auto volume = Volume::from_floats({20, 20, 20}, {1, 1, 1}, std::move(v), &w);
    const BrickedVolume bricks(*volume, BrickLayout({20, 20, 20}, 8, 1),
                               [](float, float hi) { return hi < 0.5f; });
    int occupied = 0;
    for (const Brick& b : bricks.bricks()) {
      if (b.culled) continue;
      const Index3& n = b.storage_dims;
      Index3 lo{n[0], n[1], n[2]}, hi{0, 0, 0};
      for (int64_t z = 0; z < n[2]; ++z)
        for (int64_t y = 0; y < n[1]; ++y)
          for (int64_t x = 0; x < n[0]; ++x) {
            if (b.empty_distance[size_t((z * n[1] + y) * n[0] + x)] != 0) continue;
            const Index3 c{x, y, z};
            CHECK(b.occupied.contains(c));
            for (int a = 0; a < 3; ++a) {
              lo[a] = std::min(lo[a], c[a]);
              hi[a] = std::max(hi[a], c[a] + 1);
            }
          }
      if (lo[0] >= hi[0]) {
        CHECK(b.occupied.empty());
      } else {
        ++occupied;
        CHECK(b.occupied == Box3i{lo, hi});
      }
    }
    CHECK(occupied > 0);
  }
}
