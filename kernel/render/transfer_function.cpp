#include "kernel/render/transfer_function.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "kernel/util/error.h"

namespace sortlast {

namespace {
bool in_unit(float v) { return std::isfinite(v) && v >= 0.0f && v <= 1.0f; }
}  // namespace

TransferFunction::TransferFunction(std::vector<TfPoint> points, double unit_length_mm,
                                   const SourceLocation& where)
    : points_(std::move(points)), unit_length_mm_(unit_length_mm) {
  if (points_.empty()) throw UserError(where, "transfer function needs at least one point");
  if (!(std::isfinite(unit_length_mm_) && unit_length_mm_ > 0))
    throw UserError(where, "transfer function unit length must be finite and > 0, got " +
                               std::to_string(unit_length_mm_));
  for (size_t i = 0; i < points_.size(); ++i) {
    const TfPoint& p = points_[i];
    const std::string which = "point " + std::to_string(i + 1);
    if (!std::isfinite(p.value)) throw UserError(where, which + ": value is not finite");
    if (i > 0 && p.value < points_[i - 1].value)
      throw UserError(where, which + ": values must be non-decreasing (" +
                                 std::to_string(p.value) + " after " +
                                 std::to_string(points_[i - 1].value) + ")");
    if (!in_unit(p.r) || !in_unit(p.g) || !in_unit(p.b))
      throw UserError(where, which + ": colour components must lie in [0, 1]");
    if (!in_unit(p.a)) throw UserError(where, which + ": opacity must lie in [0, 1]");
  }
}

TransferFunction TransferFunction::isosurfaces(const std::vector<double>& centres,
                                               double half_width, double opacity,
                                               double unit_length_mm,
                                               const SourceLocation& where) {
  if (centres.empty()) throw UserError(where, "isosurfaces preset needs at least one centre");
  if (!(std::isfinite(half_width) && half_width > 0))
    throw UserError(where, "isosurfaces half width must be > 0");
  if (!(std::isfinite(opacity) && opacity >= 0 && opacity <= 1))
    throw UserError(where, "isosurfaces opacity must lie in [0, 1]");
  std::vector<double> c = centres;
  std::sort(c.begin(), c.end());
  for (size_t i = 1; i < c.size(); ++i)
    if (c[i] - c[i - 1] < 2 * half_width)
      throw UserError(where, "isosurface tents overlap: centres " + std::to_string(c[i - 1]) +
                                 " and " + std::to_string(c[i]) + " are closer than 2 x " +
                                 std::to_string(half_width));
  // A cool-to-warm ramp so that nested shells are distinguishable.
  auto colour = [&](size_t i, float& r, float& g, float& b) {
    const float t = c.size() == 1 ? 0.5f : float(i) / float(c.size() - 1);
    r = 0.25f + 0.75f * t;
    g = 0.45f + 0.35f * (1.0f - std::abs(2.0f * t - 1.0f));
    b = 1.0f - 0.75f * t;
  };
  std::vector<TfPoint> pts;
  for (size_t i = 0; i < c.size(); ++i) {
    float r, g, b;
    colour(i, r, g, b);
    pts.push_back({c[i] - half_width, r, g, b, 0.0f});
    pts.push_back({c[i], r, g, b, float(opacity)});
    pts.push_back({c[i] + half_width, r, g, b, 0.0f});
  }
  return TransferFunction(std::move(pts), unit_length_mm, where);
}

TransferFunction TransferFunction::opacity_per_sample(TransferFunction tf) {
  tf.per_sample_ = true;
  tf.step_known_ = false;
  return tf;
}

TransferFunction TransferFunction::for_step(double step_mm) const {
  if (!per_sample_) return *this;
  if (!(std::isfinite(step_mm) && step_mm > 0))
    throw_check_failure(__FILE__, __LINE__,
                        "for_step: render step " + std::to_string(step_mm) + " mm");
  TransferFunction tf = *this;
  tf.unit_length_mm_ = step_mm;
  tf.step_known_ = true;
  return tf;
}

double TransferFunction::unit_length_mm() const {
  if (!step_known_)
    throw_check_failure(__FILE__, __LINE__,
                        "a per-sample transfer function's unit length asked before for_step()");
  return unit_length_mm_;
}

void TransferFunction::bind(const ValueWindow& window) {
  knots_u_.clear();
  for (const TfPoint& p : points_) {
    double u = (p.value - window.lo) / (window.hi - window.lo);
    knots_u_.push_back(std::clamp(u, 0.0, 1.0));
  }
}

TfSample TransferFunction::sample(double u) const {
  SL_CHECK(bound());
  const size_t n = points_.size();
  auto at = [&](size_t i) {
    const TfPoint& p = points_[i];
    return TfSample{p.r, p.g, p.b, std::min(double(p.a), kMaxAlpha)};
  };
  if (u <= knots_u_[0]) return at(0);
  if (u >= knots_u_[n - 1]) return at(n - 1);
  // First knot strictly greater than u; u lies in [knots[i-1], knots[i]).
  const size_t i = size_t(std::upper_bound(knots_u_.begin(), knots_u_.end(), u) - knots_u_.begin());
  const double u0 = knots_u_[i - 1], u1 = knots_u_[i];
  const TfSample a = at(i - 1), b = at(i);
  const double w = u1 > u0 ? (u - u0) / (u1 - u0) : 1.0;
  return {a.r + w * (b.r - a.r), a.g + w * (b.g - a.g), a.b + w * (b.b - a.b),
          a.alpha + w * (b.alpha - a.alpha)};
}

double TransferFunction::extinction(double u) const {
  return -std::log1p(-sample(u).alpha) / unit_length_mm_;
}

bool TransferFunction::transparent_on(double u0, double u1) const {
  SL_CHECK(bound());
  if (u0 > u1) std::swap(u0, u1);
  // alpha is piecewise linear: it is zero on [u0, u1] iff it is zero at both ends and at every
  // knot inside.
  if (sample(u0).alpha > 0 || sample(u1).alpha > 0) return false;
  for (size_t i = 0; i < points_.size(); ++i)
    if (knots_u_[i] > u0 && knots_u_[i] < u1 && points_[i].a > 0) return false;
  return true;
}

std::string TransferFunction::to_string() const {
  std::ostringstream out;
  out << points_.size() << " points, opacity per ";
  if (per_sample_) out << "sample";
  if (per_sample_ && step_known_) out << " (" << unit_length_mm_ << " mm)";
  if (!per_sample_) out << unit_length_mm_ << " mm";
  return out.str();
}

}  // namespace sortlast
