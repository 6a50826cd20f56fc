#include "kernel/render/brick_schedule.h"

#include <array>
#include <cmath>

#include "kernel/util/error.h"

namespace sortlast {

const char* to_string(BrickSchedule s) {
  switch (s) {
    case BrickSchedule::Visibility:
      return "visibility";
    case BrickSchedule::OccluderFirst:
      return "occluder-first";
    case BrickSchedule::OccluderFirstBehind:
      return "occluder-first-behind";
  }
  return "?";
}

namespace {

constexpr std::array kBrickSchedules = {BrickSchedule::Visibility, BrickSchedule::OccluderFirst,
                                        BrickSchedule::OccluderFirstBehind};

}  // namespace

BrickSchedule parse_brick_schedule(const std::string& name) {
  for (BrickSchedule s : kBrickSchedules)
    if (name == to_string(s)) return s;
  throw InternalError("unknown brick schedule '" + name + "'");
}

std::vector<std::string> brick_schedule_names() {
  std::vector<std::string> names;
  for (BrickSchedule s : kBrickSchedules) names.push_back(to_string(s));
  return names;
}

namespace {

// The opacity of one segment of constant value at each histogram bin's centre.
std::array<double, kBrickHistogramBins> bin_opacity(const FrameContext& ctx) {
  std::array<double, kBrickHistogramBins> a{};
  for (int k = 0; k < kBrickHistogramBins; ++k) {
    const float u = (float(k) + 0.5f) / float(kBrickHistogramBins);
    if (ctx.params.classification == Classification::Preintegrated) {
      SL_CHECK(ctx.table != nullptr);
      a[size_t(k)] = ctx.table->lookup(u, u).a;
    } else {
      SL_CHECK(ctx.post != nullptr);
      a[size_t(k)] = ctx.post->lookup(u).a;
    }
  }
  return a;
}

double expected_opacity(const std::array<double, kBrickHistogramBins>& alpha,
                        const FrameContext& ctx, const Brick& brick, const Rect& footprint) {
  if (brick.culled || footprint.empty()) return 0;
  double voxels = 0, sum = 0;
  for (size_t k = 0; k < alpha.size(); ++k) {
    voxels += brick.histogram[k];
    sum += alpha[k] * brick.histogram[k];
  }
  if (voxels == 0 || sum == 0) return 0;
  const std::array<double, 3>& spacing = ctx.volume->info().spacing;
  double volume_mm3 = 1;
  for (size_t k = 0; k < 3; ++k)
    volume_mm3 *= (brick.domain_hi[k] - brick.domain_lo[k]) * spacing[k];
  const double steps = std::cbrt(volume_mm3) / ctx.params.step_mm;
  const double mean_alpha = std::min(1.0, sum / voxels);
  return double(footprint.area()) * (1.0 - std::pow(1.0 - mean_alpha, steps));
}

// Pixels of a box covered by at least one of a set of rectangles, counted over any rectangle
// in O(1): a difference table of the rectangles' corners, summed into coverage counts, then a
// summed-area table of covered pixels.
class Coverage {
 public:
  Coverage(const Rect& box, const std::vector<Rect>& rects)
      : box_(box), w_(size_t(box.width()) + 1), sums_(w_ * (size_t(box.height()) + 1), 0) {
    std::vector<int32_t> diff(w_ * (size_t(box.height()) + 1), 0);
    for (const Rect& r : rects) {
      const Rect c = r.intersect(box);
      if (c.empty()) continue;
      ++diff[at(c.x0, c.y0)];
      --diff[at(c.x1, c.y0)];
      --diff[at(c.x0, c.y1)];
      ++diff[at(c.x1, c.y1)];
    }
    // Counts by 2D prefix sums of the differences; then covered pixels summed the same way,
    // shifted by one so that sums_ at (x, y) holds the pixels of [box.x0, x) x [box.y0, y).
    std::vector<int32_t> count(diff.size(), 0);
    for (int y = box.y0; y < box.y1; ++y)
      for (int x = box.x0; x < box.x1; ++x) {
        int32_t v = diff[at(x, y)];
        if (x > box.x0) v += count[at(x - 1, y)];
        if (y > box.y0) v += count[at(x, y - 1)];
        if (x > box.x0 && y > box.y0) v -= count[at(x - 1, y - 1)];
        count[at(x, y)] = v;
        sums_[at(x + 1, y + 1)] =
            int64_t(v > 0) + sums_[at(x, y + 1)] + sums_[at(x + 1, y)] - sums_[at(x, y)];
      }
  }
  // Covered pixels of r (inside the box).
  int64_t covered(const Rect& r) const {
    const Rect c = r.intersect(box_);
    if (c.empty()) return 0;
    return sums_[at(c.x1, c.y1)] - sums_[at(c.x0, c.y1)] - sums_[at(c.x1, c.y0)] +
           sums_[at(c.x0, c.y0)];
  }

 private:
  size_t at(int x, int y) const { return size_t(y - box_.y0) * w_ + size_t(x - box_.x0); }

  Rect box_;
  size_t w_;
  std::vector<int64_t> sums_;
};

Rect bounding_box(const std::vector<Rect>& rects) {
  Rect box;
  for (const Rect& r : rects) {
    if (r.empty()) continue;
    box = box.empty() ? r
                      : Rect{std::min(box.x0, r.x0), std::min(box.y0, r.y0), std::max(box.x1, r.x1),
                             std::max(box.y1, r.y1)};
  }
  return box;
}

}  // namespace

double expected_opacity(const FrameContext& ctx, const Brick& brick, const Rect& footprint) {
  return expected_opacity(bin_opacity(ctx), ctx, brick, footprint);
}

std::vector<double> take_priorities(const FrameContext& ctx, const std::vector<int64_t>& order,
                                    const std::vector<Rect>& footprints, BrickSchedule s,
                                    const std::vector<Rect>& behind) {
  SL_CHECK_EQ(order.size(), footprints.size());
  if (s == BrickSchedule::Visibility) return {};
  const std::array<double, kBrickHistogramBins> alpha = bin_opacity(ctx);
  std::vector<double> priorities;
  priorities.reserve(order.size());
  for (size_t i = 0; i < order.size(); ++i)
    priorities.push_back(expected_opacity(alpha, ctx, ctx.volume->brick(order[i]), footprints[i]));
  if (s == BrickSchedule::OccluderFirstBehind) {
    const Coverage coverage(bounding_box(footprints), behind);
    for (size_t i = 0; i < order.size(); ++i) {
      const int64_t area = footprints[i].area();
      if (area > 0)
        priorities[i] *= double(coverage.covered(footprints[i])) / double(area);
    }
  }
  return priorities;
}

}  // namespace sortlast
