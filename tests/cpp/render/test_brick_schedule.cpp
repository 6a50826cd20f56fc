// Occluder-first scheduling (kernel/render/brick_schedule.h, BlendScheduler): the take order is
// a topological order of the blend dependencies, blending stays front to back per pixel for
// any take order and completion order, and the node's image is bit-identical to the visibility
// order's for any thread count.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstring>
#include <numeric>
#include <random>
#include <vector>

#include "kernel/render/brick_schedule.h"
#include "kernel/render/node_renderer.h"
#include "tests/cpp/test_support.h"

using namespace sortlast;
using namespace sortlast::test;

namespace {

// Random footprints on a 16 x 16 screen, some empty.
std::vector<Rect> random_footprints(std::mt19937& rng, size_t n) {
  std::uniform_int_distribution<int> corner(0, 15), extent(0, 8);
  std::vector<Rect> rects;
  for (size_t i = 0; i < n; ++i) {
    const int x = corner(rng), y = corner(rng);
    rects.push_back({x, y, std::min(16, x + extent(rng)), std::min(16, y + extent(rng))});
  }
  return rects;
}

// Drives a scheduler as `threads` render threads would, finishing a random in-flight brick at
// each step; checks that every brick is taken once and after the bricks it depends on, and is
// blended once, after it was rendered and after every overlapping brick in front of it.
void check_schedule(const std::vector<Rect>& rects, const std::vector<double>& priorities,
                    int threads, std::mt19937& rng) {
  BlendScheduler scheduler(rects, priorities);
  const size_t n = rects.size();
  const std::vector<size_t>& order = scheduler.take_order();
  REQUIRE(order.size() == n);
  std::vector<size_t> taken_at(n, n), blended_at(n, n);
  for (size_t i = 0; i < n; ++i) {
    REQUIRE(taken_at[order[i]] == n);  // a permutation
    taken_at[order[i]] = i;
  }
  for (size_t c = 0; c < n; ++c)
    for (size_t j = 0; j < c; ++j)
      if (rects[j].overlaps(rects[c])) CHECK(taken_at[j] < taken_at[c]);
  std::vector<size_t> in_flight;
  std::vector<uint8_t> rendered(n, 0);
  size_t blends = 0;
  while (!scheduler.all_taken() || !in_flight.empty()) {
    while (!scheduler.all_taken() && in_flight.size() < size_t(threads))
      in_flight.push_back(scheduler.take_next());
    std::uniform_int_distribution<size_t> pick(0, in_flight.size() - 1);
    const size_t k = pick(rng);
    const size_t done = in_flight[k];
    in_flight.erase(in_flight.begin() + std::ptrdiff_t(k));
    rendered[done] = 1;
    for (size_t b : scheduler.complete(done)) {
      REQUIRE(b < n);
      REQUIRE(blended_at[b] == n);  // once
      CHECK(rendered[b]);
      for (size_t j = 0; j < b; ++j)
        if (rects[j].overlaps(rects[b])) CHECK(blended_at[j] < blends);
      blended_at[b] = blends++;
    }
  }
  CHECK(blends == n);
  CHECK(scheduler.all_blended());
}

}  // namespace

TEST_CASE("brick schedule names", "[render][schedule]") {
  CHECK(brick_schedule_names() ==
        std::vector<std::string>{"visibility", "occluder-first", "occluder-first-behind"});
  for (BrickSchedule s : {BrickSchedule::Visibility, BrickSchedule::OccluderFirst,
                          BrickSchedule::OccluderFirstBehind})
    CHECK(parse_brick_schedule(to_string(s)) == s);
  CHECK_THROWS_AS(parse_brick_schedule("random"), InternalError);
}

TEST_CASE("without priorities bricks are taken in visibility order", "[render][schedule]") {
  std::mt19937 rng(7);
  const BlendScheduler scheduler(random_footprints(rng, 30));
  std::vector<size_t> identity(30);
  std::iota(identity.begin(), identity.end(), size_t(0));
  CHECK(scheduler.take_order() == identity);
}

TEST_CASE("an expected occluder is taken early, after the bricks in front of it",
          "[render][schedule]") {
  // 0 and 1 side by side in front, 2 behind 1, 3 behind 0; only 2 is expected to be opaque.
  const std::vector<Rect> rects = {{0, 0, 4, 4}, {4, 0, 8, 4}, {4, 0, 8, 4}, {0, 0, 4, 4}};
  CHECK(BlendScheduler(rects, {0, 0, 5, 0}).take_order() == std::vector<size_t>{1, 2, 0, 3});
  // An occluder behind a transparent brick brings that brick forward too.
  CHECK(BlendScheduler(rects, {0, 0, 0, 5}).take_order() == std::vector<size_t>{0, 3, 1, 2});
}

TEST_CASE("any take and completion order blends each pixel's bricks front to back",
          "[render][schedule]") {
  std::mt19937 rng(2024);
  std::uniform_real_distribution<double> priority(0.0, 1.0);
  for (int round = 0; round < 300; ++round) {
    const size_t n = size_t(1 + round % 40);
    const std::vector<Rect> rects = random_footprints(rng, n);
    std::vector<double> priorities;
    // Visibility order, random priorities, and many ties.
    if (round % 3 == 1)
      for (size_t i = 0; i < n; ++i) priorities.push_back(priority(rng));
    if (round % 3 == 2)
      for (size_t i = 0; i < n; ++i) priorities.push_back(double(i % 3));
    INFO("round " << round << ", " << n << " bricks");
    check_schedule(rects, priorities, 1 + round % 4, rng);
  }
}

namespace {

struct ScheduledScene {
  std::unique_ptr<Volume> volume = smooth_volume({48, 40, 44}, {1, 1, 1});
  Renderer renderer{*volume, dense_core_tf(), renderer_options(0.5, 8, true)};
  Camera camera = orbit_camera(volume->info(), 20, 30, 96, 72);
};

}  // namespace

TEST_CASE("a brick's histogram counts its stored voxels", "[render][schedule]") {
  const ScheduledScene s;
  for (const Brick& b : s.renderer.volume().bricks()) {
    int64_t voxels = 0;
    for (uint32_t count : b.histogram) voxels += count;
    CHECK(voxels == b.stored.count());
    // The bins holding the smallest and largest values are not empty.
    const auto bin = [](float u) {
      return size_t(std::min(int(u * float(kBrickHistogramBins)), kBrickHistogramBins - 1));
    };
    CHECK(b.histogram[bin(b.value_min)] > 0);
    CHECK(b.histogram[bin(b.value_max)] > 0);
  }
}

TEST_CASE("the expected opacity lies between 0 and the footprint's area",
          "[render][schedule]") {
  const ScheduledScene s;
  const FrameContext ctx = s.renderer.context(s.camera);
  const std::vector<int64_t> order = s.renderer.visible_order(s.camera);
  double largest = 0, smallest = 1e300;
  for (int64_t id : order) {
    const Brick& b = s.renderer.volume().brick(id);
    const Rect r = brick_footprint(ctx, b);
    const double e = expected_opacity(ctx, b, r);
    CHECK(e >= 0);
    CHECK(e <= double(r.area()));
    CHECK(expected_opacity(ctx, b, Rect{}) == 0);
    largest = std::max(largest, e / double(std::max<int64_t>(1, r.area())));
    smallest = std::min(smallest, e / double(std::max<int64_t>(1, r.area())));
  }
  // The dense core is expected near opaque, the outer bricks nearly transparent.
  CHECK(largest > 0.9);
  CHECK(smallest < 0.1);
}

TEST_CASE("occluder-first gives the visibility order's image, bit for bit, on 1 to 3 threads",
          "[render][schedule][threads]") {
  const ScheduledScene s;
  const FrameContext ctx = s.renderer.context(s.camera);
  REQUIRE(ctx.params.skip_opaque);
  REQUIRE(ctx.params.termination == Termination::Private);
  const std::vector<int64_t> order = s.renderer.visible_order(s.camera);
  // The schedule does take the bricks out of visibility order here.
  std::vector<Rect> rects;
  for (int64_t id : order) rects.push_back(brick_footprint(ctx, s.renderer.volume().brick(id)));
  const BlendScheduler occluder_first(
      rects, take_priorities(ctx, order, rects, BrickSchedule::OccluderFirst));
  REQUIRE_FALSE(std::is_sorted(occluder_first.take_order().begin(),
                               occluder_first.take_order().end()));
  FloatImage baseline(s.camera.width(), s.camera.height());
  const WorkCounters base_work = render_node(ctx, order, baseline, 1);
  for (int threads : {1, 2, 3}) {
    INFO(threads << " threads");
    FloatImage image(s.camera.width(), s.camera.height());
    const WorkCounters work =
        render_node(ctx, order, image, threads, BrickSchedule::OccluderFirst);
    CHECK(std::memcmp(image.pixels().data(), baseline.pixels().data(),
                      image.pixels().size() * sizeof(RgbT)) == 0);
    CHECK(work.bricks_rendered == base_work.bricks_rendered);
  }
}

TEST_CASE("occluder-first-behind counts only the footprint pixels nodes behind cover",
          "[render][schedule]") {
  const ScheduledScene s;
  const FrameContext ctx = s.renderer.context(s.camera);
  const std::vector<int64_t> order = s.renderer.visible_order(s.camera);
  std::vector<Rect> rects;
  for (int64_t id : order) rects.push_back(brick_footprint(ctx, s.renderer.volume().brick(id)));
  const std::vector<double> all =
      take_priorities(ctx, order, rects, BrickSchedule::OccluderFirst);
  // Nobody behind: every priority 0, so the visibility order.
  const std::vector<double> none =
      take_priorities(ctx, order, rects, BrickSchedule::OccluderFirstBehind);
  CHECK(none == std::vector<double>(order.size(), 0.0));
  // The whole screen behind, twice: the same as occluder-first.
  const Rect screen{0, 0, s.camera.width(), s.camera.height()};
  CHECK(take_priorities(ctx, order, rects, BrickSchedule::OccluderFirstBehind,
                        {screen, screen}) == all);
  // Behind the left half (two overlapping rects): each brick its covered fraction.
  const int half = s.camera.width() / 2;
  const std::vector<double> left = take_priorities(
      ctx, order, rects, BrickSchedule::OccluderFirstBehind,
      {Rect{0, 0, half / 2 + 3, s.camera.height()}, Rect{half / 2, 0, half, s.camera.height()}});
  bool some_partial = false;
  for (size_t i = 0; i < order.size(); ++i) {
    const Rect& r = rects[i];
    const Rect in = r.intersect(Rect{0, 0, half, s.camera.height()});
    const double fraction = r.area() > 0 ? double(in.area()) / double(r.area()) : 0.0;
    CHECK(left[i] == Approx(all[i] * fraction));
    some_partial = some_partial || (fraction > 0 && fraction < 1 && all[i] > 0);
  }
  CHECK(some_partial);
}
