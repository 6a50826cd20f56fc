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
  }
  return "?";
}

BrickSchedule parse_brick_schedule(const std::string& name) {
  for (BrickSchedule s : {BrickSchedule::Visibility, BrickSchedule::OccluderFirst})
    if (name == to_string(s)) return s;
  throw InternalError("unknown brick schedule '" + name + "'");
}

std::vector<std::string> brick_schedule_names() {
  return {to_string(BrickSchedule::Visibility), to_string(BrickSchedule::OccluderFirst)};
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

}  // namespace

double expected_opacity(const FrameContext& ctx, const Brick& brick, const Rect& footprint) {
  return expected_opacity(bin_opacity(ctx), ctx, brick, footprint);
}

std::vector<double> take_priorities(const FrameContext& ctx, const std::vector<int64_t>& order,
                                    const std::vector<Rect>& footprints, BrickSchedule s) {
  SL_CHECK_EQ(order.size(), footprints.size());
  if (s == BrickSchedule::Visibility) return {};
  const std::array<double, kBrickHistogramBins> alpha = bin_opacity(ctx);
  std::vector<double> priorities;
  priorities.reserve(order.size());
  for (size_t i = 0; i < order.size(); ++i)
    priorities.push_back(expected_opacity(alpha, ctx, ctx.volume->brick(order[i]), footprints[i]));
  return priorities;
}

}  // namespace sortlast
