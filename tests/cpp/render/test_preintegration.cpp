// Tests for the classification tables (kernel/render/preintegration.h). Every numeric reference
// here is computed independently of the code under test: closed forms, composite Simpson, and a
// plain front-to-back march in double with ~1e5 tiny steps (no knot splitting, no quadrature
// rules).
#include <catch2/catch.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <tuple>
#include <utility>
#include <vector>

#include "kernel/render/preintegration.h"
#include "kernel/render/transfer_function.h"
#include "kernel/util/error.h"

namespace {

using sortlast::PostClassificationTable;
using sortlast::PreintegrationTable;
using sortlast::Rgba;
using sortlast::SegmentIntegral;
using sortlast::TfPoint;
using sortlast::TransferFunction;
using sortlast::UserError;

// Points are given directly in u (window [0, 1]).
TransferFunction bound_tf(std::vector<TfPoint> points, double unit_length_mm = 1.0) {
  TransferFunction tf(std::move(points), unit_length_mm);
  tf.bind(sortlast::ValueWindow{0.0, 1.0});
  return tf;
}

TransferFunction bound_iso(const std::vector<double>& centres, double half_width, double opacity,
                           double unit_length_mm = 1.0) {
  TransferFunction tf =
      TransferFunction::isosurfaces(centres, half_width, opacity, unit_length_mm);
  tf.bind(sortlast::ValueWindow{0.0, 1.0});
  return tf;
}

// Narrow tents whose colour changes across each tent, and a steep-sided plateau: colour varies
// along every segment, so an error in where the colour is weighted shows up.
TransferFunction rainbow_tf() {
  return bound_tf({{0.10, 1.0f, 0.0f, 0.0f, 0.0f},
                   {0.13, 1.0f, 1.0f, 0.0f, 0.7f},
                   {0.16, 0.0f, 1.0f, 0.0f, 0.0f},
                   {0.40, 0.0f, 1.0f, 1.0f, 0.0f},
                   {0.41, 0.0f, 0.0f, 1.0f, 0.9f},
                   {0.42, 1.0f, 0.0f, 1.0f, 0.0f},
                   {0.59, 0.2f, 0.2f, 0.2f, 0.0f},
                   {0.60, 0.9f, 0.5f, 0.1f, 0.3f},
                   {0.70, 0.1f, 0.5f, 0.9f, 0.3f},
                   {0.71, 0.5f, 0.5f, 0.5f, 0.0f},
                   {0.85, 0.3f, 0.6f, 0.9f, 0.0f},
                   {0.86, 0.9f, 0.6f, 0.3f, 0.5f},
                   {0.87, 0.6f, 0.9f, 0.3f, 0.0f}});
}

// Steps: two knots at the same value make alpha_tf and colour jump.
TransferFunction step_tf() {
  return bound_tf({{0.0, 0.0f, 0.0f, 0.0f, 0.0f},
                   {0.5, 1.0f, 0.0f, 0.0f, 0.0f},
                   {0.5, 0.0f, 1.0f, 0.0f, 0.6f},
                   {0.8, 0.0f, 0.0f, 1.0f, 0.6f},
                   {0.8, 1.0f, 1.0f, 1.0f, 0.0f}});
}

// Opaque (alpha_tf = 1, clamped to 1 - 1e-7) and nearly opaque regions.
TransferFunction dense_tf() {
  return bound_tf({{0.00, 1.0f, 0.0f, 0.0f, 0.0f},
                   {0.30, 0.0f, 1.0f, 0.0f, 1.0f},
                   {0.35, 0.0f, 0.0f, 1.0f, 1.0f},
                   {0.36, 0.0f, 0.0f, 1.0f, 0.2f},
                   {0.70, 1.0f, 1.0f, 0.0f, 0.99995f},
                   {1.00, 0.5f, 0.5f, 0.5f, 0.0f}});
}

double tau_of(const TransferFunction& tf, double u) {
  return -std::log(1.0 - tf.sample(u).alpha) / tf.unit_length_mm();
}

// Independent reference: midpoint march in double, composited front to back, transmittance
// carried as exp(-accumulated depth).
SegmentIntegral march(const TransferFunction& tf, double u_f, double u_b, double d,
                      int steps = 200000) {
  const double h = d / steps;
  double depth = 0, t = 1, r = 0, g = 0, b = 0;
  for (int k = 0; k < steps; ++k) {
    const double u = u_f + (u_b - u_f) * ((k + 0.5) / steps);
    const sortlast::TfSample s = tf.sample(u);
    const double step_depth = tau_of(tf, u) * h;
    const double a = 1.0 - std::exp(-step_depth);
    r += t * s.r * a;
    g += t * s.g * a;
    b += t * s.b * a;
    depth += step_depth;
    t = std::exp(-depth);
  }
  return {r, g, b, 1.0 - t};
}

// Composite Simpson of tau along the segment: the optical depth.
double simpson_depth(const TransferFunction& tf, double u_f, double u_b, double d, int n) {
  if (n % 2) ++n;
  const double h = d / n;
  double sum = tau_of(tf, u_f) + tau_of(tf, u_b);
  for (int k = 1; k < n; ++k) sum += (k % 2 ? 4.0 : 2.0) * tau_of(tf, u_f + (u_b - u_f) * k / n);
  return sum * h / 3.0;
}

double max_diff(const SegmentIntegral& a, const SegmentIntegral& b) {
  return std::max({std::abs(a.r - b.r), std::abs(a.g - b.g), std::abs(a.b - b.b),
                   std::abs(a.alpha - b.alpha)});
}

bool finite(const SegmentIntegral& s) {
  return std::isfinite(s.r) && std::isfinite(s.g) && std::isfinite(s.b) &&
         std::isfinite(s.alpha);
}

void require_valid(const SegmentIntegral& s) {
  REQUIRE(finite(s));
  REQUIRE(s.alpha >= 0.0);
  REQUIRE(s.alpha <= 1.0);
  for (double c : {s.r, s.g, s.b}) {
    REQUIRE(c >= 0.0);
    REQUIRE(c <= s.alpha);
  }
}

double grid_u(int i, int n) { return double(i) / double(n - 1); }

// The index range the spec assigns to [u_lo, u_hi]: floor(u_lo (N-1)) .. ceil(u_hi (N-1)) in
// float, clamped.
void expanded_range(float u_lo, float u_hi, int n, int& lo, int& hi) {
  const float scale = static_cast<float>(n - 1);
  lo = std::clamp(int(std::floor(std::clamp(u_lo, 0.0f, 1.0f) * scale)), 0, n - 1);
  hi = std::clamp(int(std::ceil(std::clamp(u_hi, 0.0f, 1.0f) * scale)), 0, n - 1);
}

bool brute_transparent(const PreintegrationTable& t, float u_lo, float u_hi) {
  int lo, hi;
  expanded_range(u_lo, u_hi, t.resolution(), lo, hi);
  for (int i = lo; i <= hi; ++i)
    for (int j = lo; j <= hi; ++j)
      if (t.entry(i, j).a != 0.0f) return false;
  return true;
}

}  // namespace

TEST_CASE("integrate_segment: homogeneous slab is 1 - exp(-tau d)", "[preintegration]") {
  const float a = 0.3f;
  const double l0 = 2.0;
  const TransferFunction tf = bound_tf({{0.5, 0.2f, 0.5f, 0.9f, a}}, l0);
  const double tau = -std::log(1.0 - double(a)) / l0;
  for (double d : {1e-6, 0.015, 1.0, 8.0, 100.0}) {
    const double expected = -std::expm1(-tau * d);
    // u_f == u_b exactly (the limit case) and u_f != u_b along a constant TF (general path).
    for (auto [u_f, u_b] : {std::pair{0.37, 0.37}, std::pair{0.1, 0.9}, std::pair{0.8, 0.2}}) {
      const SegmentIntegral s = sortlast::integrate_segment(tf, u_f, u_b, d);
      INFO("d = " << d << ", u_f = " << u_f << ", u_b = " << u_b);
      REQUIRE(std::abs(s.alpha - expected) <= 1e-12 * expected + 1e-18);
      REQUIRE(std::abs(s.r - double(0.2f) * expected) <= 1e-12 * expected + 1e-18);
      REQUIRE(std::abs(s.g - double(0.5f) * expected) <= 1e-12 * expected + 1e-18);
      REQUIRE(std::abs(s.b - double(0.9f) * expected) <= 1e-12 * expected + 1e-18);
    }
  }
  // A zero-length segment and an empty TF region contribute nothing at all.
  REQUIRE(sortlast::integrate_segment(tf, 0.2, 0.7, 0.0).alpha == 0.0);
  const TransferFunction clear = bound_tf({{0.0, 1.0f, 1.0f, 1.0f, 0.0f}});
  const SegmentIntegral z = sortlast::integrate_segment(clear, 0.1, 0.9, 5.0);
  REQUIRE(z.alpha == 0.0);
  REQUIRE(z.r == 0.0);
}

TEST_CASE("constant transfer function: every table entry is the closed form",
          "[preintegration]") {
  const double step = 0.7, l0 = 1.5;
  const std::vector<std::vector<TfPoint>> variants = {
      {{0.4, 0.25f, 0.5f, 0.75f, 0.6f}},
      {{0.1, 0.25f, 0.5f, 0.75f, 0.6f}, {0.5, 0.25f, 0.5f, 0.75f, 0.6f},
       {0.9, 0.25f, 0.5f, 0.75f, 0.6f}}};
  for (const auto& points : variants) {
    const TransferFunction tf = bound_tf(points, l0);
    const double alpha = 1.0 - std::exp(step / l0 * std::log(1.0 - double(0.6f)));
    for (int n : {2, 64}) {
      const PreintegrationTable table(tf, step, n);
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j) {
          const Rgba e = table.entry(i, j);
          REQUIRE(std::abs(e.a - alpha) <= 1e-6);
          REQUIRE(std::abs(e.r - 0.25 * alpha) <= 1e-6);
          REQUIRE(std::abs(e.g - 0.5 * alpha) <= 1e-6);
          REQUIRE(std::abs(e.b - 0.75 * alpha) <= 1e-6);
        }
    }
  }
}

TEST_CASE("linear alpha ramp: optical depth is the analytic integral of tau",
          "[preintegration]") {
  // alpha_tf linear in u => w = 1 - alpha_tf linear along the segment, and
  // integral_0^d -ln w(lambda) dlambda = d / (w1 - w0) [w - w ln w]_{w0}^{w1}.
  const double l0 = 1.5;
  const TransferFunction tf =
      bound_tf({{0.0, 1.0f, 0.0f, 0.0f, 0.1f}, {1.0, 0.0f, 0.0f, 1.0f, 0.9f}}, l0);
  auto analytic = [&](double u_f, double u_b, double d) {
    const double a0 = double(0.1f), a1 = double(0.9f);
    const double w0 = 1.0 - (a0 + (a1 - a0) * u_f), w1 = 1.0 - (a0 + (a1 - a0) * u_b);
    auto antiderivative = [](double w) { return w - w * std::log(w); };
    return d / (w1 - w0) * (antiderivative(w1) - antiderivative(w0)) / l0;
  };
  for (auto [u_f, u_b, d] : {std::tuple{0.2, 0.8, 2.0}, std::tuple{0.8, 0.2, 2.0},
                             std::tuple{0.0, 1.0, 0.015}, std::tuple{0.95, 0.05, 8.0},
                             std::tuple{0.3, 0.31, 1.0}}) {
    const SegmentIntegral s = sortlast::integrate_segment(tf, u_f, u_b, d);
    const double depth = -std::log1p(-s.alpha);
    const double expected = analytic(u_f, u_b, d);
    INFO("u_f = " << u_f << ", u_b = " << u_b << ", d = " << d);
    REQUIRE(std::abs(depth - expected) <= 1e-11 * expected);
  }

  // Faint, nearly constant opacity: the depth keeps its full relative precision (a formula
  // built on differences of T(u) would lose it). Reference: integral of -ln(1 - a) =
  // sum_k a^(k+1) / (k (k+1)), divided by (a1 - a0) term by term without cancellation.
  const TransferFunction faint =
      bound_tf({{0.0, 0.5f, 0.5f, 0.5f, 1e-6f}, {1.0, 0.5f, 0.5f, 0.5f, 2e-6f}}, l0);
  auto faint_depth = [&](double u_f, double u_b, double d) {
    const double lo = double(1e-6f), hi = double(2e-6f);
    const double a0 = lo + (hi - lo) * u_f, a1 = lo + (hi - lo) * u_b;
    double mean = 0.0;
    for (int k = 1; k <= 6; ++k) {
      double h = 0.0;  // (a1^(k+1) - a0^(k+1)) / (a1 - a0)
      for (int j = 0; j <= k; ++j) h += std::pow(a1, j) * std::pow(a0, k - j);
      mean += h / (k * (k + 1.0));
    }
    return d * mean / l0;
  };
  for (auto [u_f, u_b] : {std::pair{0.4, 0.4001}, std::pair{0.0, 1.0}, std::pair{0.9, 0.3}}) {
    const double depth = -std::log1p(-sortlast::integrate_segment(faint, u_f, u_b, 1.0).alpha);
    INFO("faint: u_f = " << u_f << ", u_b = " << u_b);
    REQUIRE(std::abs(depth - faint_depth(u_f, u_b, 1.0)) <= 1e-12 * depth);
  }

  // Several knots: against composite Simpson of tau at a 1e-6 mm step.
  const TransferFunction bumpy = rainbow_tf();
  for (auto [u_f, u_b] : {std::pair{0.05, 0.95}, std::pair{0.9, 0.35}}) {
    const double d = 1.0;
    const SegmentIntegral s = sortlast::integrate_segment(bumpy, u_f, u_b, d);
    const double expected = simpson_depth(bumpy, u_f, u_b, d, 1000000);
    REQUIRE(std::abs(-std::log1p(-s.alpha) - expected) <= 1e-8 * expected);
  }
}

TEST_CASE("integrate_segment agrees with a fine-sampling reference", "[preintegration]") {
  const std::vector<TransferFunction> tfs = {rainbow_tf(),
                                             bound_iso({0.15, 0.35, 0.6, 0.85}, 0.02, 0.8)};
  std::mt19937_64 rng(20240611);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  for (const TransferFunction& tf : tfs)
    for (int k = 0; k < 24; ++k) {
      const double u_f = uniform(rng), u_b = uniform(rng);
      const SegmentIntegral s = sortlast::integrate_segment(tf, u_f, u_b, 1.0);
      const SegmentIntegral ref = march(tf, u_f, u_b, 1.0);
      INFO("u_f = " << u_f << ", u_b = " << u_b);
      require_valid(s);
      REQUIRE(max_diff(s, ref) <= 1e-6);
      // Opacity does not depend on the direction; colour does, and is checked above.
      REQUIRE(sortlast::integrate_segment(tf, u_b, u_f, 1.0).alpha == s.alpha);
    }
  // Across TF steps the midpoint march is only first order (error <= step * jump in tau), so
  // it needs more samples: 2e6 bound its error by ~1e-7 here.
  const TransferFunction steps = step_tf();
  for (auto [u_f, u_b] : {std::pair{0.3, 0.9}, std::pair{0.95, 0.45}, std::pair{0.5, 0.8},
                          std::pair{0.8, 0.5}, std::pair{0.49, 0.51}}) {
    const SegmentIntegral s = sortlast::integrate_segment(steps, u_f, u_b, 1.0);
    INFO("u_f = " << u_f << ", u_b = " << u_b);
    require_valid(s);
    REQUIRE(max_diff(s, march(steps, u_f, u_b, 1.0, 2000000)) <= 1e-6);
  }
}

TEST_CASE("integrate_segment is continuous across u_front == u_back", "[preintegration]") {
  // Gentle slopes: a 1e-7 change of u_b may change the result by at most 1e-6.
  const TransferFunction gentle = bound_tf({{0.0, 1.0f, 0.2f, 0.0f, 0.05f},
                                            {0.5, 0.3f, 1.0f, 0.3f, 0.4f},
                                            {1.0, 0.0f, 0.2f, 1.0f, 0.2f}});
  for (double u : {0.0, 0.2, 0.5, 0.77, 1.0})
    for (double d : {0.015, 1.0, 8.0}) {
      const SegmentIntegral at = sortlast::integrate_segment(gentle, u, u, d);
      for (double du : {1e-7, -1e-7}) {
        INFO("u = " << u << ", du = " << du << ", d = " << d);
        REQUIRE(max_diff(at, sortlast::integrate_segment(gentle, u, u + du, d)) <= 1e-6);
        REQUIRE(max_diff(at, sortlast::integrate_segment(gentle, u + du, u, d)) <= 1e-6);
      }
    }
  // Steep slopes (up to 23 per unit u): no jump at du = 0, i.e. the change over the first 1e-7
  // is no larger than over the next 1e-7 (both are the local slope times 1e-7).
  const TransferFunction tf = rainbow_tf();
  for (double u : {0.115, 0.13, 0.405, 0.65, 0.855, 0.3, 0.0, 1.0}) {
    for (double d : {0.015, 1.0, 8.0}) {
      const SegmentIntegral at = sortlast::integrate_segment(tf, u, u, d);
      for (double du : {1e-7, -1e-7}) {
        INFO("u = " << u << ", du = " << du << ", d = " << d);
        const SegmentIntegral one = sortlast::integrate_segment(tf, u, u + du, d);
        const SegmentIntegral two = sortlast::integrate_segment(tf, u, u + 2 * du, d);
        REQUIRE(max_diff(at, one) <= 1.5 * max_diff(one, two) + 1e-12);
        REQUIRE(max_diff(at, one) <= 1e-5);
        const SegmentIntegral one_b = sortlast::integrate_segment(tf, u + du, u, d);
        const SegmentIntegral two_b = sortlast::integrate_segment(tf, u + 2 * du, u, d);
        REQUIRE(max_diff(at, one_b) <= 1.5 * max_diff(one_b, two_b) + 1e-12);
      }
      // Just past the limit case the general path is still exact.
      const SegmentIntegral near = sortlast::integrate_segment(tf, u, u + 1e-4, d);
      REQUIRE(max_diff(near, march(tf, u, u + 1e-4, d, 20000)) <= 1e-9);
    }
  }
}

TEST_CASE("dense opacity: no NaN, alpha <= 1, C <= alpha", "[preintegration]") {
  const TransferFunction tf = dense_tf();
  // alpha_tf = 1 is clamped to 1 - 1e-7: a homogeneous slab of it is 1 - (1e-7)^(d/L0).
  const SegmentIntegral slab = sortlast::integrate_segment(tf, 0.32, 0.32, 0.5);
  REQUIRE(std::abs(slab.alpha - (1.0 - std::sqrt(1e-7))) <= 1e-12);

  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  for (double d : {0.015, 1.0, 8.0, 1e6, 1e300}) {
    for (int k = 0; k < 200; ++k) {
      double u_f = uniform(rng), u_b = uniform(rng);
      if (k % 4 == 0) u_b = u_f;
      if (k % 4 == 1) u_b = std::clamp(u_f + 1e-7, 0.0, 1.0);
      INFO("d = " << d << ", u_f = " << u_f << ", u_b = " << u_b);
      require_valid(sortlast::integrate_segment(tf, u_f, u_b, d));
    }
  }
  for (auto [u_f, u_b] : {std::pair{0.2, 0.4}, std::pair{0.4, 0.2}, std::pair{0.31, 0.34},
                          std::pair{0.65, 0.75}, std::pair{0.9, 0.5}}) {
    INFO("u_f = " << u_f << ", u_b = " << u_b);
    REQUIRE(max_diff(sortlast::integrate_segment(tf, u_f, u_b, 1.0), march(tf, u_f, u_b, 1.0)) <=
            1e-6);
  }
}

TEST_CASE("a peak narrower than one table bin carries its full optical depth",
          "[preintegration]") {
  const int n = 256;
  const double bin = 1.0 / (n - 1);
  const double centre = 100.5 * bin, half_width = 0.1 * bin;
  const float p = 0.5f;
  const double step = 1.0, l0 = 1.0;
  const TransferFunction tf = bound_iso({centre}, half_width, p, l0);
  // integral of tau over the tent in u: 2 (h / p) ((1 - p) ln(1 - p) + p) / L0.
  const double pd = double(p);
  const double tau_integral = 2.0 * (half_width / pd) * ((1.0 - pd) * std::log(1.0 - pd) + pd) / l0;
  const PreintegrationTable table(tf, step, n);
  for (auto [i, j] : {std::pair{100, 101}, std::pair{101, 100}, std::pair{90, 101},
                      std::pair{100, 160}, std::pair{0, 255}, std::pair{255, 0}}) {
    const double expected = step / std::abs(grid_u(j, n) - grid_u(i, n)) * tau_integral;
    const double depth = -std::log1p(-double(table.entry(i, j).a));
    INFO("entry (" << i << ", " << j << ")");
    REQUIRE(std::abs(depth - expected) <= 1e-4 * expected);
  }
  // Entries not spanning the peak are empty, and the bilinear lookup between bins sees it.
  REQUIRE(table.entry(100, 100).a == 0.0f);
  REQUIRE(table.entry(101, 101).a == 0.0f);
  REQUIRE(table.entry(99, 100).a == 0.0f);
  const float u_mid = static_cast<float>(centre);
  REQUIRE(table.lookup(u_mid, u_mid).a > 0.0f);
  REQUIRE_FALSE(table.transparent(u_mid, u_mid));
  REQUIRE(table.transparent(0.0f, static_cast<float>(99.5 * bin)));
}

TEST_CASE("tiny and large segment lengths agree with the reference", "[preintegration]") {
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  struct Case {
    TransferFunction tf;
    double d, tol;
    int steps;
  };
  // Near alpha_tf = 1, tau = -ln(1 - alpha_tf) is nearly log-singular and the march resolves it
  // only to ~1e-7 (measured), hence the looser bound and more steps for the dense TF.
  const std::vector<Case> cases = {{rainbow_tf(), 0.015, 1e-8, 100000},
                                   {rainbow_tf(), 8.0, 1e-6, 100000},
                                   {dense_tf(), 0.015, 1e-6, 400000},
                                   {dense_tf(), 8.0, 1e-6, 400000}};
  for (const Case& c : cases)
    for (int k = 0; k < 10; ++k) {
      const double u_f = uniform(rng), u_b = uniform(rng);
      const SegmentIntegral s = sortlast::integrate_segment(c.tf, u_f, u_b, c.d);
      INFO("d = " << c.d << ", u_f = " << u_f << ", u_b = " << u_b);
      require_valid(s);
      REQUIRE(max_diff(s, march(c.tf, u_f, u_b, c.d, c.steps)) <= c.tol);
    }
}

TEST_CASE("table invariants hold over whole tables", "[preintegration]") {
  struct Case {
    const char* name;
    TransferFunction tf;
    double step;
  };
  const std::vector<Case> cases = {
      {"isosurfaces preset", bound_iso({0.2, 0.5, 0.8}, 0.05, 0.6), 0.5},
      {"opaque isosurfaces", bound_iso({0.2, 0.5, 0.8}, 0.01, 1.0, 0.25), 1.0},
      {"rainbow", rainbow_tf(), 0.3},
      {"steps", step_tf(), 2.0},
      {"dense", dense_tf(), 8.0},
      {"constant", bound_tf({{0.5, 0.3f, 0.6f, 0.9f, 0.2f}}), 0.015}};
  for (const Case& c : cases)
    for (int n : {64, 256}) {
      INFO(c.name << ", N = " << n);
      const PreintegrationTable table(c.tf, c.step, n);
      REQUIRE(table.resolution() == n);
      REQUIRE(table.step_mm() == c.step);
      const Rgba* entries = table.entries();
      const float* alpha = table.alpha_plane();
      bool ok = true;
      for (int i = 0; i < n && ok; ++i)
        for (int j = 0; j < n && ok; ++j) {
          const Rgba e = entries[size_t(i) * n + j];
          ok = std::isfinite(e.r) && std::isfinite(e.g) && std::isfinite(e.b) &&
               std::isfinite(e.a) && e.a >= 0.0f && e.a <= 1.0f && e.r >= 0.0f &&
               e.g >= 0.0f && e.b >= 0.0f && e.r <= e.a && e.g <= e.a && e.b <= e.a &&
               e.a == table.entry(j, i).a && alpha[size_t(i) * n + j] == e.a;
          if (!ok) FAIL_CHECK("entry (" << i << ", " << j << ") breaks an invariant");
        }
      REQUIRE(ok);
      // Entry (i, j) is the segment from u_i (front) to u_j (back), not its transpose.
      for (auto [i, j] : {std::pair{3, n - 5}, std::pair{n - 5, 3}, std::pair{n / 2, n / 3},
                          std::pair{7, 7}}) {
        const SegmentIntegral s =
            sortlast::integrate_segment(c.tf, grid_u(i, n), grid_u(j, n), c.step);
        const Rgba e = table.entry(i, j);
        REQUIRE(std::abs(e.r - s.r) <= 1e-6);
        REQUIRE(std::abs(e.g - s.g) <= 1e-6);
        REQUIRE(std::abs(e.b - s.b) <= 1e-6);
        REQUIRE(std::abs(e.a - s.alpha) <= 1e-6);
      }
    }
}

TEST_CASE("lookup is bilinear between entries and clamps u", "[preintegration]") {
  const TransferFunction tf = rainbow_tf();
  const int n = 9;  // N - 1 = 8: the grid positions below are exact in float
  const PreintegrationTable table(tf, 2.0, n);
  auto near = [](const Rgba& a, const Rgba& b) {
    return std::abs(a.r - b.r) <= 1e-6f && std::abs(a.g - b.g) <= 1e-6f &&
           std::abs(a.b - b.b) <= 1e-6f && std::abs(a.a - b.a) <= 1e-6f;
  };
  auto mix = [](const Rgba& a, const Rgba& b, float w) {
    return Rgba{a.r + w * (b.r - a.r), a.g + w * (b.g - a.g), a.b + w * (b.b - a.b),
                a.a + w * (b.a - a.a)};
  };
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      const float u_i = float(i) / 8.0f, u_j = float(j) / 8.0f;
      REQUIRE(near(table.lookup(u_i, u_j), table.entry(i, j)));
      if (i + 1 < n && j + 1 < n) {
        // (0.25, 0.75) of the way across the cell.
        const Rgba lo = mix(table.entry(i, j), table.entry(i, j + 1), 0.75f);
        const Rgba hi = mix(table.entry(i + 1, j), table.entry(i + 1, j + 1), 0.75f);
        const Rgba expected = mix(lo, hi, 0.25f);
        REQUIRE(near(table.lookup(u_i + 0.25f / 8.0f, u_j + 0.75f / 8.0f), expected));
      }
    }
  REQUIRE(near(table.lookup(-0.5f, 2.0f), table.entry(0, n - 1)));
  REQUIRE(near(table.lookup(1.0f, 1.0f), table.entry(n - 1, n - 1)));
  REQUIRE(near(table.lookup(7.0f, -1.0f), table.entry(n - 1, 0)));
  const Rgba odd = table.lookup(std::numeric_limits<float>::quiet_NaN(), 0.5f);
  REQUIRE((std::isfinite(odd.a) && odd.a >= 0.0f && odd.a <= 1.0f));
}

TEST_CASE("transparent() matches a brute-force scan of the table", "[preintegration]") {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<float> uniform(-0.05f, 1.05f);
  const TransferFunction tf = bound_iso({0.15, 0.5, 0.52, 0.9}, 0.005, 0.4);
  for (int n : {64, 257}) {
    const PreintegrationTable table(tf, 0.5, n);
    int transparent_count = 0, opaque_count = 0;
    for (int k = 0; k < 3000; ++k) {
      float u_lo = uniform(rng), u_hi = uniform(rng);
      if (k % 3 == 0) u_hi = std::min(u_lo + 0.02f, 1.05f);   // short ranges: mostly empty
      if (k % 5 == 0) u_lo = float(k % (n - 1)) / float(n - 1);  // bin-aligned ends
      if (u_lo > u_hi) std::swap(u_lo, u_hi);
      const bool expected = brute_transparent(table, u_lo, u_hi);
      INFO("N = " << n << ", range [" << u_lo << ", " << u_hi << "]");
      REQUIRE(table.transparent(u_lo, u_hi) == expected);
      (expected ? transparent_count : opaque_count)++;
      if (expected) {
        // Culling is exact: no lookup with both values in the range sees any opacity.
        std::uniform_real_distribution<float> inside(std::clamp(u_lo, 0.0f, 1.0f),
                                                     std::clamp(u_hi, 0.0f, 1.0f));
        for (int s = 0; s < 8; ++s) REQUIRE(table.lookup(inside(rng), inside(rng)).a == 0.0f);
        REQUIRE(table.lookup(u_hi, u_lo).a == 0.0f);
      }
    }
    // Both outcomes must have been exercised for the comparison to mean anything.
    REQUIRE(transparent_count > 100);
    REQUIRE(opaque_count > 100);
    // Every one- and two-bin range, where an off-by-one in the summed-area table shows.
    for (int i = 0; i + 1 < n; ++i) {
      const float u_i = float(i) / float(n - 1), u_next = float(i + 1) / float(n - 1);
      INFO("N = " << n << ", bin " << i);
      REQUIRE(table.transparent(u_i, u_i) == brute_transparent(table, u_i, u_i));
      REQUIRE(table.transparent(u_i, u_next) == brute_transparent(table, u_i, u_next));
    }
  }
}

TEST_CASE("transparent(): a range ending one bin before a tent", "[preintegration]") {
  const int n = 257;  // N - 1 = 256: k / 256 is exact in float
  const int k = 100;
  // The tent's left foot lies between bins k and k+1, so alpha_tf is zero up to u_k and beyond.
  const double foot = (k + 0.3) / 256.0, half_width = 2.0 / 256.0;
  const TransferFunction tf = bound_iso({foot + half_width}, half_width, 0.5);
  const PreintegrationTable table(tf, 1.0, n);
  const float u_k = float(k) / 256.0f;
  REQUIRE(table.transparent(0.0f, u_k));
  REQUIRE(table.transparent(0.25f, u_k));
  // Slightly past bin k: the TF is still empty there, but bilinear lookups reach bin k+1, whose
  // entries are not, so the range must not be culled.
  const float u_past = (float(k) + 0.01f) / 256.0f;
  REQUIRE(tf.transparent_on(0.0, double(u_past)));
  REQUIRE(table.entry(k + 1, k + 1).a > 0.0f);
  REQUIRE(table.lookup(u_past, u_past).a > 0.0f);
  REQUIRE_FALSE(table.transparent(0.0f, u_past));
  REQUIRE_FALSE(table.transparent(u_past, 1.0f));
  // The far side: the right foot is at u_(k+4.3), so ranges from u_(k+5) on are empty, while
  // one starting at u_(k+4.5) (TF empty there too) reaches back to bin k+4 and is not.
  REQUIRE(table.transparent(float(k + 5) / 256.0f, 1.0f));
  REQUIRE(tf.transparent_on((k + 4.5) / 256.0, 1.0));
  REQUIRE_FALSE(table.transparent((float(k) + 4.5f) / 256.0f, 1.0f));
}

TEST_CASE("PostClassificationTable follows the formula", "[preintegration]") {
  const TransferFunction tf = rainbow_tf();
  for (int n : {300, 4096}) {
    for (double step : {0.015, 0.5, 4.0}) {
      const PostClassificationTable table =
          n == 4096 ? PostClassificationTable(tf, step) : PostClassificationTable(tf, step, n);
      REQUIRE(table.resolution() == n);
      for (int k = 0; k < n; ++k) {
        const sortlast::TfSample s = tf.sample(grid_u(k, n));
        const double alpha = 1.0 - std::pow(1.0 - s.alpha, step / tf.unit_length_mm());
        const Rgba e = table.entries()[k];
        REQUIRE(std::abs(e.a - alpha) <= 1e-6);
        REQUIRE(std::abs(e.r - s.r * alpha) <= 1e-6);
        REQUIRE(std::abs(e.g - s.g * alpha) <= 1e-6);
        REQUIRE(std::abs(e.b - s.b * alpha) <= 1e-6);
        REQUIRE((e.r <= e.a && e.g <= e.a && e.b <= e.a));
        if (k + 1 < n) {
          // Linear lookup a quarter of the way to the next entry. x = u (N-1) is rounded to
          // float (or not, if the compiler contracts to an FMA), so the weight is known to
          // within one ulp of x.
          const float u = static_cast<float>((k + 0.25) / (n - 1));
          const float x = u * static_cast<float>(n - 1);
          const float w = x - float(k);
          const float w_tol = 2.0f * (std::nextafter(x, 2.0f * x + 1.0f) - x);
          const Rgba l = table.lookup(u);
          const Rgba e1 = table.entries()[k + 1];
          REQUIRE(std::abs(l.a - (e.a + w * (e1.a - e.a))) <= 1e-6f + w_tol * std::abs(e1.a - e.a));
          REQUIRE(std::abs(l.g - (e.g + w * (e1.g - e.g))) <= 1e-6f + w_tol * std::abs(e1.g - e.g));
        }
      }
      // transparent() against a brute-force scan of the expanded index range.
      std::mt19937_64 rng(uint64_t(n) * 31 + uint64_t(step * 1000));
      std::uniform_real_distribution<float> uniform(0.0f, 1.0f);
      int both[2] = {0, 0};
      for (int t = 0; t < 2000; ++t) {
        float u_lo = uniform(rng), u_hi = std::min(u_lo + 0.1f * uniform(rng), 1.0f);
        int lo, hi;
        expanded_range(u_lo, u_hi, n, lo, hi);
        bool expected = true;
        for (int k = lo; k <= hi; ++k) expected = expected && table.entries()[k].a == 0.0f;
        REQUIRE(table.transparent(u_lo, u_hi) == expected);
        both[expected ? 1 : 0]++;
      }
      REQUIRE(both[0] > 50);
      REQUIRE(both[1] > 50);
      for (int k = 0; k < n; ++k) {  // single entries: off-by-one in the prefix sums shows
        const float u = float(k) / float(n - 1);
        int lo, hi;
        expanded_range(u, u, n, lo, hi);
        bool expected = true;
        for (int m = lo; m <= hi; ++m) expected = expected && table.entries()[m].a == 0.0f;
        REQUIRE(table.transparent(u, u) == expected);
      }
    }
  }
  // Opaque TF values stay finite and within [0, 1].
  const PostClassificationTable dense(dense_tf(), 8.0, 512);
  for (int k = 0; k < 512; ++k) {
    const Rgba e = dense.entries()[k];
    REQUIRE((std::isfinite(e.a) && e.a <= 1.0f && e.r <= e.a && e.g <= e.a && e.b <= e.a));
  }
}

TEST_CASE("pre-integration and post-classification converge at small steps",
          "[preintegration]") {
  // A smooth TF: colour and opacity ramps.
  const TransferFunction tf = bound_tf({{0.0, 1.0f, 0.2f, 0.0f, 0.05f},
                                        {0.5, 0.3f, 1.0f, 0.3f, 0.4f},
                                        {1.0, 0.0f, 0.2f, 1.0f, 0.2f}});
  // On the diagonal (u_f == u_b) the two agree exactly, at every step.
  for (double step : {0.01, 0.5, 3.0}) {
    const int n = 128;
    const PreintegrationTable pre(tf, step, n);
    const PostClassificationTable post(tf, step, n);
    for (int i = 0; i < n; ++i) {
      const Rgba a = pre.entry(i, i), b = post.entries()[i];
      REQUIRE(std::abs(a.a - b.a) <= 1e-6f);
      REQUIRE(std::abs(a.r - b.r) <= 1e-6f);
    }
  }
  // Along a ray with u linear from 0.1 to 0.9 over 4 mm: pre-integrated segments composite to
  // the exact integral at any step; post-classification (front samples) converges as the step
  // shrinks.
  const double u0 = 0.1, u1 = 0.9, length = 4.0;
  const SegmentIntegral exact = sortlast::integrate_segment(tf, u0, u1, length);
  double previous_error = 1e30;
  for (int segments : {20, 40, 80, 160}) {
    const double step = length / segments;
    const PostClassificationTable post(tf, step);
    double t_pre = 1, a_pre_g = 0, t_post = 1, a_post_g = 0;
    for (int s = 0; s < segments; ++s) {
      const double uf = u0 + (u1 - u0) * s / segments, ub = u0 + (u1 - u0) * (s + 1) / segments;
      const SegmentIntegral seg = sortlast::integrate_segment(tf, uf, ub, step);
      a_pre_g += t_pre * seg.g;
      t_pre *= 1.0 - seg.alpha;
      const Rgba sample = post.lookup(static_cast<float>(uf));
      a_post_g += t_post * sample.g;
      t_post *= 1.0 - double(sample.a);
    }
    INFO("segments = " << segments);
    REQUIRE(std::abs((1.0 - t_pre) - exact.alpha) <= 1e-12);
    REQUIRE(std::abs(a_pre_g - exact.g) <= 1e-12);
    const double error = std::max(std::abs((1.0 - t_post) - exact.alpha),
                                  std::abs(a_post_g - exact.g));
    REQUIRE(error <= 0.75 * previous_error);  // first order: halves with the step
    REQUIRE(error <= 0.05 * 20.0 / segments);
    previous_error = error;
  }
}

TEST_CASE("bad table parameters are user errors naming the field", "[preintegration]") {
  const TransferFunction tf = rainbow_tf();
  for (int n : {1, 0, -3, 4097}) {
    INFO("N = " << n);
    REQUIRE_THROWS_AS(PreintegrationTable(tf, 0.5, n), UserError);
    REQUIRE_THROWS_WITH(PreintegrationTable(tf, 0.5, n), Catch::Contains("render@table_size"));
  }
  for (double step : {0.0, -1.0, std::numeric_limits<double>::quiet_NaN(),
                      std::numeric_limits<double>::infinity()}) {
    INFO("step = " << step);
    REQUIRE_THROWS_AS(PreintegrationTable(tf, step, 64), UserError);
    REQUIRE_THROWS_WITH(PreintegrationTable(tf, step, 64), Catch::Contains("render@step"));
    REQUIRE_THROWS_AS(PostClassificationTable(tf, step, 64), UserError);
  }
  REQUIRE_THROWS_AS(PostClassificationTable(tf, 0.5, 1), UserError);
  const TransferFunction unbound({{0.0, 1.0f, 1.0f, 1.0f, 0.5f}}, 1.0);
  REQUIRE_THROWS_AS(PreintegrationTable(unbound, 0.5, 64), UserError);
  REQUIRE_THROWS_AS(PostClassificationTable(unbound, 0.5), UserError);
  REQUIRE_NOTHROW(PreintegrationTable(tf, 0.5, 2));
}

TEST_CASE("transparency keys: equal exactly where transparent() answers alike",
          "[preintegration]") {
  const std::vector<double> centres{0.3, 0.6};
  const PreintegrationTable base(bound_iso(centres, 0.05, 0.15), 0.5, 256);
  const PreintegrationTable weaker(bound_iso(centres, 0.05, 0.02), 0.5, 256);
  const PreintegrationTable per_quarter_mm(bound_iso(centres, 0.05, 0.15, 0.25), 0.5, 256);
  const PreintegrationTable wider(bound_iso(centres, 0.07, 0.15), 0.5, 256);
  const PreintegrationTable finer(bound_iso(centres, 0.05, 0.15), 0.5, 128);
  CHECK(base.transparency_key() == weaker.transparency_key());
  CHECK(base.transparency_key() == per_quarter_mm.transparency_key());
  CHECK(base.transparency_key() != wider.transparency_key());
  CHECK(base.transparency_key() != finer.transparency_key());
  // Equal keys, equal answers: every interval of a fine grid of values.
  for (int a = 0; a <= 200; ++a)
    for (int b = a; b <= 200; b += 7) {
      const float lo = float(a) / 200.0f, hi = float(b) / 200.0f;
      REQUIRE(base.transparent(lo, hi) == weaker.transparent(lo, hi));
      REQUIRE(base.transparent(lo, hi) == per_quarter_mm.transparent(lo, hi));
    }
  // [0.36, 0.37] lies beyond the tent of half width 0.05 about 0.3 and inside the wider one:
  // keys that differ where the answers do.
  CHECK(base.transparent(0.36f, 0.37f) != wider.transparent(0.36f, 0.37f));
  const PostClassificationTable post(bound_iso(centres, 0.05, 0.15), 0.5);
  const PostClassificationTable post_weaker(bound_iso(centres, 0.05, 0.02), 0.5);
  const PostClassificationTable post_wider(bound_iso(centres, 0.07, 0.15), 0.5);
  CHECK(post.transparency_key() == post_weaker.transparency_key());
  CHECK(post.transparency_key() != post_wider.transparency_key());
  CHECK(post.transparency_key() != base.transparency_key());
}
