#include "kernel/render/preintegration.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <exception>
#include <mutex>
#include <string>
#include <thread>

#include "kernel/util/error.h"

namespace sortlast {

namespace {

// Gauss-Legendre rules mapped to [0, 1] (weights sum to 1). Low orders serve the common
// thin, faint sub-intervals; 8 points are the accurate fallback.
struct GaussRule {
  int n;
  double x[8];
  double w[8];
};

constexpr GaussRule make_rule(int n, const double* xi, const double* wi) {
  GaussRule r{n, {}, {}};
  // xi/wi hold the non-negative half of the symmetric rule on [-1, 1], zero node last.
  int k = 0;
  for (int i = 0; i < (n + 1) / 2; ++i) {
    const bool centre = (n % 2 == 1) && i == (n + 1) / 2 - 1;
    r.x[k] = 0.5 * (1.0 - xi[i]);
    r.w[k] = 0.5 * wi[i];
    ++k;
    if (!centre) {
      r.x[k] = 0.5 * (1.0 + xi[i]);
      r.w[k] = 0.5 * wi[i];
      ++k;
    }
  }
  return r;
}

constexpr double kXi2[] = {0.5773502691896257645};
constexpr double kWi2[] = {1.0};
constexpr double kXi3[] = {0.7745966692414833770, 0.0};
constexpr double kWi3[] = {0.5555555555555555556, 0.8888888888888888889};
constexpr double kXi4[] = {0.8611363115940525752, 0.3399810435848562648};
constexpr double kWi4[] = {0.3478548451374538574, 0.6521451548625461426};
constexpr double kXi6[] = {0.9324695142031520278, 0.6612093864662645137, 0.2386191860831969086};
constexpr double kWi6[] = {0.1713244923791703450, 0.3607615730481386076, 0.4679139345726910474};
constexpr double kXi8[] = {0.9602898564975362317, 0.7966664774136267396, 0.5255324099163289858,
                           0.1834346424956498049};
constexpr double kWi8[] = {0.1012285362903762591, 0.2223810344533744706, 0.3137066458778872873,
                           0.3626837833783619830};

constexpr GaussRule kRules[] = {make_rule(2, kXi2, kWi2), make_rule(3, kXi3, kWi3),
                                make_rule(4, kXi4, kWi4), make_rule(6, kXi6, kWi6),
                                make_rule(8, kXi8, kWi8)};
// Exponential part of the error of the n-point rule on mean(E), relative to the emission: E =
// 1 - exp(-D f(x)) with f at least quadratic (tau varies), so D^k f^k / k! has degree >= 2n from
// k = n on; the rule's constant for x^(2n) is (n!)^4 / ((2n+1) ((2n)!)^2). Stored as
// ln(constant / n!); the error is that times D^(n-1).
const double kLogExpErr[] = {std::log(5.56e-3 / 2), std::log(3.57e-4 / 6), std::log(2.27e-5 / 24),
                             std::log(9.0e-8 / 720), std::log(3.55e-10 / 40320)};

// -ln of the target relative accuracy (1e-13) of one sub-interval's emission.
constexpr double kLogInvTol = 29.93;
// Optical depth beyond which the remaining segment cannot change C in double (e^-40 ~ 4e-18).
constexpr double kDepthCutoff = 40.0;
// Optical depth per quadrature sub-interval: keeps exp(-depth) well resolved by the rules.
constexpr double kMaxSubDepth = 0.5;
// Sub-interval limits in sigma = ln(1 - alpha_tf) for the 8-point rule (see integrate_piece_log).
// Measured 8-point error at these limits, sigma <= -ln 2: < 4e-12 relative.
constexpr double kMaxSigmaSpan = 1.5;
constexpr double kMaxLogSubDepth = 0.5;

// Mean of -ln(1 - a) over a varying linearly from a0 to a1 (dimensionless; multiplied by
// length / L0 it is the optical depth). Written around the mean transmissivity m = 1 - (a0+a1)/2
// so that it is well-conditioned for a0 ~ a1 (where (T(a1)-T(a0))/(a1-a0) is not):
// mean ln w = ln m + (1/2) integral_{-1}^{1} ln(1 + r t) dt, r = |a1 - a0| / (2m) < 1.
double mean_neg_log1m(double a0, double a1) {
  const double am = 0.5 * (a0 + a1);
  const double m = 1.0 - am;
  const double r = 0.5 * std::abs(a1 - a0) / m;
  double half_integral;
  if (r < 0.1) {
    // Even Taylor terms only: -(1/2) sum r^(2k) / (k (2k+1)); r^20 < 1e-20 ends it.
    const double r2 = r * r;
    double p = r2, s = 0.0;
    for (int k = 1; k <= 9; ++k) {
      s += p / double(k * (2 * k + 1));
      p *= r2;
    }
    half_integral = -0.5 * s;
  } else {
    const double one_minus_r = 1.0 - r;
    // (1 - r) ln(1 - r) -> 0 as r -> 1; guard the 0 * -inf that rounding could produce.
    const double low = one_minus_r > 0.0 ? one_minus_r * std::log1p(-r) : 0.0;
    half_integral = 0.5 * (((1.0 + r) * std::log1p(r) - low) / r - 2.0);
  }
  return -(std::log1p(-am) + half_integral);
}

struct Colour {
  double r, g, b;
};

// One knot-free piece of the segment: alpha_tf and colour are linear in lambda on it.
struct Piece {
  double length;    // mm
  double depth;     // optical depth of the whole piece
  double a0, a1;    // alpha_tf at the piece's low-u and high-u end
  Colour c0, c1;    // colour at the same ends
};

// Evaluates the TF with per-piece one-sided values (a step in the TF, i.e. two knots at the same
// u, makes sample() ambiguous exactly at the knot) and reuses its scratch across calls.
class SegmentIntegrator {
 public:
  explicit SegmentIntegrator(const TransferFunction& tf)
      : tf_(tf), knots_(tf.knots_u()), inv_l0_(1.0 / tf.unit_length_mm()) {
    SL_CHECK(tf.bound());
    for (const TfPoint& p : tf.points())
      values_.push_back({double(p.r), double(p.g), double(p.b),
                         std::min(double(p.a), TransferFunction::kMaxAlpha)});
  }

  SegmentIntegral integrate(double u_front, double u_back, double length_mm) {
    SL_CHECK(std::isfinite(u_front) && std::isfinite(u_back));
    SL_CHECK(std::isfinite(length_mm) && length_mm >= 0.0);
    if (length_mm == 0.0) return {0, 0, 0, 0};
    // Segments longer than 1e250 unit lengths (physically meaningless) are treated as that long:
    // it keeps every depth, slope and sub-interval count below finite, so no loop can stall.
    length_mm = std::min(length_mm, 1e250 / inv_l0_);
    if (u_front == u_back) {
      // Constant integrand: the closed form, which the general path approaches continuously.
      const TfSample s = tf_.sample(u_front);
      const double alpha = -std::expm1(-length_mm * inv_l0_ * -std::log1p(-s.alpha));
      return {s.r * alpha, s.g * alpha, s.b * alpha, alpha};
    }
    build_pieces(std::min(u_front, u_back), std::max(u_front, u_back), length_mm);

    // Opacity from the total depth summed in ascending u: bit-identical for (f, b) and (b, f).
    double depth = 0.0;
    for (const Piece& p : pieces_) depth += p.depth;
    const double alpha = -std::expm1(-depth);

    double acc_depth = 0.0, transmittance = 1.0;
    Colour acc{0, 0, 0};
    const bool forward = u_back > u_front;
    const size_t count = pieces_.size();
    for (size_t k = 0; k < count && acc_depth < kDepthCutoff; ++k) {
      const Piece& p = pieces_[forward ? k : count - 1 - k];
      if (p.depth == 0.0) continue;  // alpha_tf == 0 on the whole piece: no emission either
      if (forward)
        integrate_piece(p.length, p.a0, p.a1, p.c0, p.c1, acc_depth, transmittance, acc);
      else
        integrate_piece(p.length, p.a1, p.a0, p.c1, p.c0, acc_depth, transmittance, acc);
    }
    // Rounding between the two depth sums must not let C exceed alpha.
    return {std::clamp(acc.r, 0.0, alpha), std::clamp(acc.g, 0.0, alpha),
            std::clamp(acc.b, 0.0, alpha), alpha};
  }

 private:
  struct Value {
    double r, g, b, a;
  };

  // Value at u of the linear TF interval that contains u_mid (u may be an end of that interval).
  Value interval_value(size_t idx, double u) const {
    if (idx == 0) return values_.front();
    if (idx >= values_.size()) return values_.back();
    const double u0 = knots_[idx - 1], u1 = knots_[idx];
    const double w = std::clamp((u - u0) / (u1 - u0), 0.0, 1.0);
    const Value& v0 = values_[idx - 1];
    const Value& v1 = values_[idx];
    return {v0.r + w * (v1.r - v0.r), v0.g + w * (v1.g - v0.g), v0.b + w * (v1.b - v0.b),
            v0.a + w * (v1.a - v0.a)};
  }

  void build_pieces(double u_lo, double u_hi, double length_mm) {
    pieces_.clear();
    const double span = u_hi - u_lo;
    auto first = std::upper_bound(knots_.begin(), knots_.end(), u_lo);
    auto last = std::lower_bound(knots_.begin(), knots_.end(), u_hi);
    double p_lo = u_lo;
    for (auto it = first;; ++it) {
      const double p_hi = it < last ? *it : u_hi;
      if (p_hi > p_lo) {
        const double mid = 0.5 * (p_lo + p_hi);
        const size_t idx =
            size_t(std::upper_bound(knots_.begin(), knots_.end(), mid) - knots_.begin());
        const Value v0 = interval_value(idx, p_lo), v1 = interval_value(idx, p_hi);
        Piece piece;
        // Lengths from u differences, not lambda differences, to keep thin pieces accurate.
        piece.length = length_mm * ((p_hi - p_lo) / span);
        piece.a0 = v0.a;
        piece.a1 = v1.a;
        piece.c0 = {v0.r, v0.g, v0.b};
        piece.c1 = {v1.r, v1.g, v1.b};
        // Exactly zero where alpha_tf is: empty entries must stay exactly empty for culling.
        piece.depth = (v0.a == 0.0 && v1.a == 0.0)
                          ? 0.0
                          : piece.length * inv_l0_ * mean_neg_log1m(v0.a, v1.a);
        pieces_.push_back(piece);
      }
      p_lo = p_hi;
      if (!(it < last)) break;
    }
  }

  // Composites one piece (traversed from a_s to a_e) onto the accumulators. tau = -ln(w)/L0,
  // w = 1 - alpha_tf linear along the piece, has a logarithmic singularity at w = 0 just outside
  // the range (w >= 1e-7). Gauss-Legendre in lambda converges fast while the singularity is at
  // least one interval length away, i.e. while w varies by at most a factor 2; below w_hi / 2
  // the piece is integrated in sigma = ln w instead, in which the integrand is entire.
  void integrate_piece(double length, double a_s, double a_e, Colour c_s, Colour c_e,
                       double& acc_depth, double& transmittance, Colour& acc) const {
    const double w_s = 1.0 - a_s, w_e = 1.0 - a_e;
    const double w_hi = std::max(w_s, w_e);
    if (w_hi <= 2.0 * std::min(w_s, w_e)) {
      integrate_piece_linear(length, a_s, a_e, c_s, c_e, acc_depth, transmittance, acc);
      return;
    }
    const double w_mid = 0.5 * w_hi;
    const double t = (w_s - w_mid) / (w_s - w_e);
    const Colour c_mid{c_s.r + t * (c_e.r - c_s.r), c_s.g + t * (c_e.g - c_s.g),
                       c_s.b + t * (c_e.b - c_s.b)};
    const double len_front = length * t, len_back = length * (1.0 - t);
    if (w_s > w_e) {  // getting denser: the mild part comes first
      integrate_piece_linear(len_front, a_s, 1.0 - w_mid, c_s, c_mid, acc_depth, transmittance,
                             acc);
      integrate_piece_log(len_back, w_mid, w_e, c_mid, c_e, acc_depth, transmittance, acc);
    } else {
      integrate_piece_log(len_front, w_s, w_mid, c_s, c_mid, acc_depth, transmittance, acc);
      integrate_piece_linear(len_back, 1.0 - w_mid, a_e, c_mid, c_e, acc_depth, transmittance,
                             acc);
    }
  }

  // Splits the piece uniformly so that each sub-interval's optical depth stays below
  // kMaxSubDepth; integrate_sub picks a rule for the remaining variation of tau.
  void integrate_piece_linear(double length, double a_s, double a_e, Colour c_s, Colour c_e,
                              double& acc_depth, double& transmittance, Colour& acc) const {
    const double da = a_e - a_s;
    auto alpha_at = [&](double t) { return t >= 1.0 ? a_e : a_s + t * da; };
    auto colour_at = [&](double t) {
      if (t >= 1.0) return c_e;
      return Colour{c_s.r + t * (c_e.r - c_s.r), c_s.g + t * (c_e.g - c_s.g),
                    c_s.b + t * (c_e.b - c_s.b)};
    };
    const double depth = length * inv_l0_ * mean_neg_log1m(a_s, a_e);
    // A double count: the depth cutoff ends the loop long before it could overflow an int.
    const double n_sub = std::max(1.0, std::ceil(depth / kMaxSubDepth));
    for (double k = 0; k < n_sub; k += 1.0) {
      if (acc_depth >= kDepthCutoff) return;
      const double t0 = k / n_sub;
      const double t1 = k + 1.0 >= n_sub ? 1.0 : (k + 1.0) / n_sub;
      integrate_sub(length * (t1 - t0), alpha_at(t0), alpha_at(t1), colour_at(t0),
                    colour_at(t1), acc_depth, transmittance, acc);
    }
  }

  // The same piece in sigma = ln w. With k = dw/dlambda and G(w) = w (1 - ln w) (an
  // antiderivative of -ln w), the depth between w1 and w2 is (G(w2) - G(w1)) / (L0 k), well
  // conditioned here because w changes by a large factor; sub-intervals are grown greedily up to
  // kMaxSigmaSpan in sigma and kMaxLogSubDepth in depth, each with the 8-point rule.
  void integrate_piece_log(double length, double w_s, double w_e, Colour c_s, Colour c_e,
                           double& acc_depth, double& transmittance, Colour& acc) const {
    const double slope = (w_e - w_s) / length;  // dw/dlambda, never 0 here
    const double depth_scale = inv_l0_ / slope;  // sign of slope: depths come out >= 0
    const double sigma_s = std::log(w_s), sigma_e = std::log(w_e);
    auto g_of = [](double w, double sigma) { return w * (1.0 - sigma); };
    auto colour_at = [&](double w) {
      const double t = std::clamp((w - w_s) / (w_e - w_s), 0.0, 1.0);
      return Colour{c_s.r + t * (c_e.r - c_s.r), c_s.g + t * (c_e.g - c_s.g),
                    c_s.b + t * (c_e.b - c_s.b)};
    };
    const GaussRule& rule = kRules[4];
    if (!(length > 0.0)) return;
    double s1 = sigma_s, w1 = w_s;
    while (s1 != sigma_e && acc_depth < kDepthCutoff) {
      const double g1 = g_of(w1, s1);
      const bool last = std::abs(sigma_e - s1) <= kMaxSigmaSpan;
      double s2 = last ? sigma_e : s1 + std::copysign(kMaxSigmaSpan, sigma_e - s1);
      double w2 = last ? w_e : std::exp(s2);
      double sub_depth = depth_scale * (g_of(w2, s2) - g1);
      while (sub_depth > kMaxLogSubDepth) {
        const double mid = 0.5 * (s1 + s2);
        if (mid == s1 || mid == s2) break;  // depth beyond resolution: the cutoff follows
        s2 = mid;
        w2 = std::exp(s2);
        sub_depth = depth_scale * (g_of(w2, s2) - g1);
      }
      sub_depth = std::max(sub_depth, 0.0);
      const double e_end = -std::expm1(-sub_depth);
      // mean over lambda of E = (1 / (w2 - w1)) integral E(sigma) e^sigma dsigma.
      const double span = s2 - s1;
      double sum = 0.0;
      for (int i = 0; i < rule.n; ++i) {
        const double sigma = s1 + rule.x[i] * span;
        const double w = std::exp(sigma);
        const double d = depth_scale * (g_of(w, sigma) - g1);
        sum += rule.w[i] * -std::expm1(-d) * w;
      }
      // w2 == w1 only for a sub-interval below double resolution, whose colour cannot vary.
      const double mean_e = w2 != w1 ? std::clamp(sum * span / (w2 - w1), 0.0, e_end) : e_end;
      const Colour c1 = colour_at(w1), c2 = s2 == sigma_e ? c_e : colour_at(w2);
      add_sub(sub_depth, e_end, mean_e, c1, c2, acc_depth, transmittance, acc);
      s1 = s2;
      w1 = w2;
    }
  }

  // One smooth sub-interval of length len_mm, alpha_tf linear b0 -> b1, colour linear c0 -> c1.
  // With E(lambda) = 1 - exp(-depth from the sub start), c tau exp(-depth) = c dE/dlambda, and
  // integrating by parts with c linear gives C = c0 mean(E) + c1 (E(end) - mean(E)) exactly;
  // only mean(E) needs quadrature, and E is smooth and bounded.
  void integrate_sub(double len_mm, double b0, double b1, Colour c0, Colour c1,
                     double& acc_depth, double& transmittance, Colour& acc) const {
    const double scale = len_mm * inv_l0_;
    const double sub_depth = scale * mean_neg_log1m(b0, b1);
    if (sub_depth == 0.0) return;
    const double e_end = -std::expm1(-sub_depth);

    // Cheapest rule within the target: the log singularity at w = 0 sits 1/q sub-lengths beyond
    // the denser end (error ~ rho^-2n, rho of the Bernstein ellipse through it), and the
    // exponential adds kLogExpErr + (n-1) ln(depth) relative to the sub's emission.
    const double w_min = 1.0 - std::max(b0, b1);
    const double q = std::abs(b1 - b0) / w_min;
    const double xi0 = 1.0 + 2.0 / std::max(q, 1e-300);
    const double rho = xi0 + std::sqrt(std::max(xi0 * xi0 - 1.0, 0.0));
    const double log_rho = std::log(rho), log_depth = std::log(sub_depth);
    const GaussRule* rule = &kRules[4];
    for (int i = 0; i < 4; ++i) {
      const double n = kRules[i].n;
      if (2.0 * n * log_rho > kLogInvTol && kLogExpErr[i] + (n - 1.0) * log_depth < -kLogInvTol) {
        rule = &kRules[i];
        break;
      }
    }
    double mean_e = 0.0;
    for (int i = 0; i < rule->n; ++i) {
      const double x = rule->x[i];
      const double d = x * scale * mean_neg_log1m(b0, b0 + x * (b1 - b0));
      mean_e += rule->w[i] * -std::expm1(-d);
    }
    mean_e = std::clamp(mean_e, 0.0, e_end);  // E rises monotonically to e_end
    add_sub(sub_depth, e_end, mean_e, c0, c1, acc_depth, transmittance, acc);
  }

  // Adds a sub-interval of depth sub_depth, colour linear c0 -> c1, behind what is accumulated:
  // its emission C = c0 mean(E) + c1 (E(end) - mean(E)) (integrate_sub) through the
  // transmittance in front, then its depth.
  static void add_sub(double sub_depth, double e_end, double mean_e, Colour c0, Colour c1,
                      double& acc_depth, double& transmittance, Colour& acc) {
    const double tail = e_end - mean_e;
    acc.r += transmittance * (c0.r * mean_e + c1.r * tail);
    acc.g += transmittance * (c0.g * mean_e + c1.g * tail);
    acc.b += transmittance * (c0.b * mean_e + c1.b * tail);
    acc_depth += sub_depth;
    transmittance = std::exp(-acc_depth);
  }

  const TransferFunction& tf_;
  const std::vector<double>& knots_;
  double inv_l0_;
  std::vector<Value> values_;
  std::vector<Piece> pieces_;
};

constexpr int kMaxPreintegrationResolution = 4096;
constexpr int kMaxPostResolution = 1 << 16;

void validate(const TransferFunction& tf, double step_mm, int resolution, int max_resolution) {
  if (resolution < 2 || resolution > max_resolution)
    throw UserError(SourceLocation{"", 0, "render@table_size"},
                    "classification table size must lie in [2, " +
                        std::to_string(max_resolution) + "], got " + std::to_string(resolution));
  if (!(std::isfinite(step_mm) && step_mm > 0.0))
    throw UserError(SourceLocation{"", 0, "render@step"},
                    "ray step must be finite and > 0 mm, got " + std::to_string(step_mm));
  if (!tf.bound())
    throw UserError("transfer function must be bound to the volume's value window before "
                    "building a classification table");
}

float clamp_unit(float u) {
  // NaN maps to 0 so that the index computation below is always defined.
  return u > 0.0f ? (u < 1.0f ? u : 1.0f) : 0.0f;
}

// Inclusive index range [lo, hi] of the entries any linear or bilinear lookup with values in
// [u_lo, u_hi] can touch with non-zero weight; same float arithmetic as the lookups.
void touched_range(float u_lo, float u_hi, int n, int& lo, int& hi) {
  if (u_lo > u_hi) std::swap(u_lo, u_hi);
  const float scale = static_cast<float>(n - 1);
  lo = std::clamp(int(std::floor(clamp_unit(u_lo) * scale)), 0, n - 1);
  hi = std::clamp(int(std::ceil(clamp_unit(u_hi) * scale)), 0, n - 1);
}

Rgba to_rgba_entry(const SegmentIntegral& s) {
  SL_CHECK(std::isfinite(s.alpha) && std::isfinite(s.r) && std::isfinite(s.g) &&
           std::isfinite(s.b));
  Rgba e;
  e.a = std::clamp(float(s.alpha), 0.0f, 1.0f);
  e.r = std::clamp(float(s.r), 0.0f, e.a);
  e.g = std::clamp(float(s.g), 0.0f, e.a);
  e.b = std::clamp(float(s.b), 0.0f, e.a);
  return e;
}

}  // namespace

SegmentIntegral integrate_segment(const TransferFunction& tf, double u_front, double u_back,
                                  double length_mm) {
  SegmentIntegrator integrator(tf);
  return integrator.integrate(u_front, u_back, length_mm);
}

PreintegrationTable::PreintegrationTable(const TransferFunction& tf, double step_mm,
                                         int resolution)
    : n_(resolution), step_mm_(step_mm) {
  validate(tf, step_mm, resolution, kMaxPreintegrationResolution);
  const size_t n = size_t(n_);
  rgba_.assign(n * n, Rgba{});
  const double inv = 1.0 / double(n_ - 1);

  // Rows are independent; hand them out dynamically since their cost varies with the TF.
  std::atomic<int> next_row{0};
  std::exception_ptr failure;
  std::mutex failure_mutex;
  auto work = [&]() {
    try {
      SegmentIntegrator integrator(tf);
      for (int i = next_row++; i < n_; i = next_row++) {
        const double u_f = i == n_ - 1 ? 1.0 : double(i) * inv;
        Rgba* row = &rgba_[size_t(i) * n];
        for (int j = 0; j < n_; ++j) {
          const double u_b = j == n_ - 1 ? 1.0 : double(j) * inv;
          row[j] = to_rgba_entry(integrator.integrate(u_f, u_b, step_mm));
        }
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(failure_mutex);
      if (!failure) failure = std::current_exception();
      next_row = n_;
    }
  };
  const int threads =
      n_ < 64 ? 1 : int(std::clamp(std::thread::hardware_concurrency(), 1u, 64u));
  if (threads == 1) {
    work();
  } else {
    std::vector<std::thread> pool;
    for (int t = 0; t < threads; ++t) pool.emplace_back(work);
    for (std::thread& t : pool) t.join();
  }
  if (failure) std::rethrow_exception(failure);

  // Opacity is symmetric by construction (same pieces, same summation order); enforce it anyway
  // so that no rounding path can break the invariant, and keep C <= alpha afterwards.
  for (size_t i = 0; i < n; ++i)
    for (size_t j = 0; j < i; ++j) {
      Rgba& e = rgba_[i * n + j];
      e.a = rgba_[j * n + i].a;
      e.r = std::min(e.r, e.a);
      e.g = std::min(e.g, e.a);
      e.b = std::min(e.b, e.a);
    }

  alpha_.resize(n * n);
  for (size_t k = 0; k < n * n; ++k) alpha_[k] = rgba_[k].a;

  const size_t m = n + 1;
  nonzero_sat_.assign(m * m, 0);
  for (size_t i = 0; i < n; ++i)
    for (size_t j = 0; j < n; ++j)
      nonzero_sat_[(i + 1) * m + j + 1] = (alpha_[i * n + j] > 0.0f ? 1 : 0) +
                                          nonzero_sat_[i * m + j + 1] +
                                          nonzero_sat_[(i + 1) * m + j] - nonzero_sat_[i * m + j];

  nonzero_cells_.assign((n - 1) * (n - 1), 0);
  for (size_t i = 0; i + 1 < n; ++i)
    for (size_t j = 0; j + 1 < n; ++j)
      nonzero_cells_[i * (n - 1) + j] =
          (alpha_[i * n + j] > 0.0f || alpha_[i * n + j + 1] > 0.0f ||
           alpha_[(i + 1) * n + j] > 0.0f || alpha_[(i + 1) * n + j + 1] > 0.0f)
              ? 1
              : 0;
  nonzero_cell_bits_.assign((nonzero_cells_.size() + 31) / 32, 0u);
  for (size_t c = 0; c < nonzero_cells_.size(); ++c)
    if (nonzero_cells_[c]) nonzero_cell_bits_[c / 32] |= 1u << (c % 32);
  build_nonzero_cell_reach();
}

void PreintegrationTable::build_nonzero_cell_reach() {
  nonzero_cell_reach_.clear();
  const int cells = n_ - 1;
  if (n_ > 256) return;
  std::vector<uint8_t> reach(256, 255);
  for (int lo = 0; lo < cells; ++lo)
    for (int hi = lo; hi < cells; ++hi)
      if (nonzero_cells_[size_t(lo) * size_t(cells) + size_t(hi)]) {
        reach[size_t(lo)] = uint8_t(hi);
        break;
      }
  for (int i = 0; i < cells; ++i)
    for (int j = 0; j < cells; ++j) {
      const bool by_reach = std::max(i, j) >= reach[size_t(std::min(i, j))];
      if (by_reach != (nonzero_cells_[size_t(i) * size_t(cells) + size_t(j)] != 0)) return;
    }
  nonzero_cell_reach_ = std::move(reach);
}

Rgba PreintegrationTable::lookup(float u_front, float u_back) const {
  const float scale = static_cast<float>(n_ - 1);
  const float x = clamp_unit(u_front) * scale, y = clamp_unit(u_back) * scale;
  // x == N-1 uses the last cell with weight 1 on its far side, so no index reaches N.
  const int i0 = std::min(int(x), n_ - 2), j0 = std::min(int(y), n_ - 2);
  const float fx = x - static_cast<float>(i0), fy = y - static_cast<float>(j0);
  const Rgba* p0 = &rgba_[size_t(i0) * n_ + j0];
  const Rgba* p1 = p0 + n_;
  const float w00 = (1.0f - fx) * (1.0f - fy), w01 = (1.0f - fx) * fy;
  const float w10 = fx * (1.0f - fy), w11 = fx * fy;
  // Identical weights and order for every channel: rounding is monotone, so C <= alpha holds.
  Rgba out;
  out.r = w00 * p0[0].r + w01 * p0[1].r + w10 * p1[0].r + w11 * p1[1].r;
  out.g = w00 * p0[0].g + w01 * p0[1].g + w10 * p1[0].g + w11 * p1[1].g;
  out.b = w00 * p0[0].b + w01 * p0[1].b + w10 * p1[0].b + w11 * p1[1].b;
  out.a = w00 * p0[0].a + w01 * p0[1].a + w10 * p1[0].a + w11 * p1[1].a;
  return out;
}

bool PreintegrationTable::transparent(float u_lo, float u_hi) const {
  if (std::isnan(u_lo) || std::isnan(u_hi)) return false;
  int lo, hi;
  touched_range(u_lo, u_hi, n_, lo, hi);
  const size_t m = size_t(n_) + 1;
  const size_t a = size_t(lo), b = size_t(hi) + 1;
  const int32_t count = nonzero_sat_[b * m + b] - nonzero_sat_[a * m + b] -
                        nonzero_sat_[b * m + a] + nonzero_sat_[a * m + a];
  return count == 0;
}

namespace {

// "tag N" then one bit per entry, set where `nonzero(k)` (k < count), 8 to a byte.
template <class NonZero>
std::string nonzero_bits_key(const char* tag, int n, size_t count, NonZero nonzero) {
  std::string key = std::string(tag) + " " + std::to_string(n) + " ";
  const size_t header = key.size();
  key.resize(header + (count + 7) / 8, '\0');
  for (size_t k = 0; k < count; ++k)
    if (nonzero(k)) key[header + k / 8] = char(uint8_t(key[header + k / 8]) | (1u << (k % 8)));
  return key;
}

}  // namespace

std::string PreintegrationTable::transparency_key() const {
  return nonzero_bits_key("preintegrated", n_, alpha_.size(),
                          [&](size_t k) { return alpha_[k] > 0.0f; });
}

PostClassificationTable::PostClassificationTable(const TransferFunction& tf, double step_mm,
                                                 int resolution)
    : n_(resolution) {
  validate(tf, step_mm, resolution, kMaxPostResolution);
  const double exponent = step_mm / tf.unit_length_mm();
  const double inv = 1.0 / double(n_ - 1);
  rgba_.resize(size_t(n_));
  nonzero_prefix_.assign(size_t(n_) + 1, 0);
  for (int k = 0; k < n_; ++k) {
    const TfSample s = tf.sample(k == n_ - 1 ? 1.0 : double(k) * inv);
    // 1 - (1 - a)^e without cancellation for small a or small e.
    const double alpha = -std::expm1(exponent * std::log1p(-s.alpha));
    rgba_[size_t(k)] = to_rgba_entry({s.r * alpha, s.g * alpha, s.b * alpha, alpha});
    nonzero_prefix_[size_t(k) + 1] =
        nonzero_prefix_[size_t(k)] + (rgba_[size_t(k)].a > 0.0f ? 1 : 0);
  }
  build_visible_blocks();
}

void PostClassificationTable::build_visible_blocks() {
  while (((n_ - 2) >> block_shift_) >= 512) ++block_shift_;
  for (int j = 0; j <= (n_ - 2) >> block_shift_; ++j)
    if (!entries_transparent(j << block_shift_, std::min((j + 1) << block_shift_, n_ - 1)))
      visible_blocks_[size_t(j) >> 6] |= uint64_t(1) << (j & 63);
}

Rgba PostClassificationTable::lookup(float u) const {
  const float x = clamp_unit(u) * static_cast<float>(n_ - 1);
  const int i0 = std::min(int(x), n_ - 2);
  const float fx = x - static_cast<float>(i0), gx = 1.0f - fx;
  const Rgba& e0 = rgba_[size_t(i0)];
  const Rgba& e1 = rgba_[size_t(i0) + 1];
  return {gx * e0.r + fx * e1.r, gx * e0.g + fx * e1.g, gx * e0.b + fx * e1.b,
          gx * e0.a + fx * e1.a};
}

bool PostClassificationTable::transparent(float u_lo, float u_hi) const {
  if (std::isnan(u_lo) || std::isnan(u_hi)) return false;
  int lo, hi;
  touched_range(u_lo, u_hi, n_, lo, hi);
  return nonzero_prefix_[size_t(hi) + 1] == nonzero_prefix_[size_t(lo)];
}

std::string PostClassificationTable::transparency_key() const {
  return nonzero_bits_key("post", n_, rgba_.size(), [&](size_t k) { return rgba_[k].a > 0.0f; });
}

}  // namespace sortlast
