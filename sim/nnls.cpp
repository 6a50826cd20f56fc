#include "sim/nnls.h"

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>

#include "kernel/util/error.h"

namespace sortlast::sim {

namespace {

using Real = long double;

// The normal equations of a row set, columns scaled to unit norm.
struct NormalEquations {
  size_t n = 0;
  std::vector<Real> g;      // n x n, scaled A^T A (unit diagonal where the column is non-zero)
  std::vector<Real> h;      // scaled A^T b
  std::vector<Real> scale;  // column norms; 0 for an all-zero column
  Real bb = 0;              // b^T b
  Real at(size_t i, size_t j) const { return g[i * n + j]; }
};

NormalEquations normal_equations(const std::vector<std::vector<double>>& rows,
                                 const std::vector<double>& b) {
  SL_CHECK(!rows.empty());
  SL_CHECK_EQ(rows.size(), b.size());
  NormalEquations ne;
  ne.n = rows.front().size();
  SL_CHECK_GE(ne.n, size_t(1));
  const size_t n = ne.n;
  ne.g.assign(n * n, 0);
  ne.h.assign(n, 0);
  ne.scale.assign(n, 0);
  for (size_t r = 0; r < rows.size(); ++r) {
    const std::vector<double>& a = rows[r];
    SL_CHECK_EQ(a.size(), n);
    for (size_t i = 0; i < n; ++i) {
      if (a[i] == 0) continue;
      const Real ai = a[i];
      for (size_t j = i; j < n; ++j) ne.g[i * n + j] += ai * Real(a[j]);
      ne.h[i] += ai * Real(b[r]);
    }
    ne.bb += Real(b[r]) * Real(b[r]);
  }
  for (size_t i = 0; i < n; ++i) {
    for (size_t j = 0; j < i; ++j) ne.g[i * n + j] = ne.g[j * n + i];
    ne.scale[i] = std::sqrt(ne.g[i * n + i]);
  }
  for (size_t i = 0; i < n; ++i)
    for (size_t j = 0; j < n; ++j) {
      const Real s = ne.scale[i] * ne.scale[j];
      ne.g[i * n + j] = s > 0 ? ne.g[i * n + j] / s : 0;
    }
  for (size_t i = 0; i < n; ++i) ne.h[i] = ne.scale[i] > 0 ? ne.h[i] / ne.scale[i] : 0;
  return ne;
}

// Solves G_PP z = h_P by Cholesky (G_PP is a Gram matrix: symmetric, semi-definite). Returns
// false when a pivot collapses, i.e. the columns of P are (numerically) linearly dependent.
bool solve_subset(const NormalEquations& ne, const std::vector<size_t>& p, std::vector<Real>& z) {
  const size_t k = p.size();
  std::vector<Real> l(k * k, 0);
  for (size_t i = 0; i < k; ++i) {
    for (size_t j = 0; j <= i; ++j) {
      Real s = ne.at(p[i], p[j]);
      for (size_t m = 0; m < j; ++m) s -= l[i * k + m] * l[j * k + m];
      if (i == j) {
        // Unit diagonal after scaling: a pivot this small means the column is within ~1e-7 (in
        // angle) of the span of the others.
        if (!(s > 1e-14L)) return false;
        l[i * k + i] = std::sqrt(s);
      } else {
        l[i * k + j] = s / l[j * k + j];
      }
    }
  }
  z.assign(k, 0);
  for (size_t i = 0; i < k; ++i) {
    Real s = ne.h[p[i]];
    for (size_t m = 0; m < i; ++m) s -= l[i * k + m] * z[m];
    z[i] = s / l[i * k + i];
  }
  for (size_t i = k; i-- > 0;) {
    Real s = z[i];
    for (size_t m = i + 1; m < k; ++m) s -= l[m * k + i] * z[m];
    z[i] = s / l[i * k + i];
  }
  return true;
}

double residual_norm(const std::vector<std::vector<double>>& rows, const std::vector<double>& b,
                     const std::vector<double>& x) {
  Real sum = 0;
  for (size_t r = 0; r < rows.size(); ++r) {
    Real pred = 0;
    for (size_t j = 0; j < x.size(); ++j) pred += Real(rows[r][j]) * Real(x[j]);
    const Real d = pred - Real(b[r]);
    sum += d * d;
  }
  return double(std::sqrt(sum));
}

}  // namespace

NnlsFit solve_nnls(const std::vector<std::vector<double>>& rows, const std::vector<double>& b) {
  const NormalEquations ne = normal_equations(rows, b);
  const size_t n = ne.n;
  // Gradient entries are a_j^T r with unit columns: at most ||b||. Below this they are rounding.
  const Real tol = 1e-10L * std::sqrt(ne.bb) + std::numeric_limits<Real>::min();
  std::vector<Real> x(n, 0);
  std::vector<bool> passive(n, false), excluded(n, false);
  for (size_t j = 0; j < n; ++j) excluded[j] = ne.scale[j] == 0;
  auto gradient = [&](size_t j) {
    Real w = ne.h[j];
    for (size_t i = 0; i < n; ++i) w -= ne.at(j, i) * x[i];
    return w;
  };
  NnlsFit fit;
  const int max_iterations = int(30 * n + 30);
  for (; fit.iterations < max_iterations; ++fit.iterations) {
    // The most promising variable held at zero: largest positive gradient of -||r||^2 / 2.
    size_t t = n;
    Real best = tol;
    for (size_t j = 0; j < n; ++j) {
      if (passive[j] || excluded[j]) continue;
      const Real w = gradient(j);
      if (w > best) {
        best = w;
        t = j;
      }
    }
    if (t == n) break;  // Kuhn-Tucker conditions hold
    passive[t] = true;
    for (;;) {
      std::vector<size_t> p;
      for (size_t j = 0; j < n; ++j)
        if (passive[j]) p.push_back(j);
      std::vector<Real> z;
      if (!solve_subset(ne, p, z)) {
        // t is (numerically) a combination of the passive columns: it cannot lower the
        // residual, so it stays at zero for good.
        passive[t] = false;
        excluded[t] = true;
        x[t] = 0;
        break;
      }
      bool feasible = true;
      for (size_t i = 0; i < p.size(); ++i) feasible = feasible && z[i] > 0;
      if (feasible) {
        for (size_t i = 0; i < p.size(); ++i) x[p[i]] = z[i];
        break;
      }
      // Step from x towards z as far as feasibility allows; the variables that hit zero leave.
      Real alpha = 1;
      for (size_t i = 0; i < p.size(); ++i)
        if (z[i] <= 0) alpha = std::min(alpha, x[p[i]] / (x[p[i]] - z[i]));
      for (size_t i = 0; i < p.size(); ++i) {
        const size_t j = p[i];
        x[j] += alpha * (z[i] - x[j]);
        if (x[j] <= 1e-18L * (1 + std::abs(z[i]))) {
          x[j] = 0;
          passive[j] = false;
        }
      }
    }
  }
  fit.x.resize(n);
  fit.at_bound.resize(n);
  for (size_t j = 0; j < n; ++j) {
    fit.x[j] = ne.scale[j] > 0 ? double(x[j] / ne.scale[j]) : 0.0;
    fit.at_bound[j] = !passive[j];
  }
  fit.residual_norm = residual_norm(rows, b, fit.x);
  return fit;
}

std::vector<double> solve_least_squares(const std::vector<std::vector<double>>& rows,
                                        const std::vector<double>& b) {
  const NormalEquations ne = normal_equations(rows, b);
  std::vector<double> out(ne.n, std::numeric_limits<double>::quiet_NaN());
  std::vector<size_t> p;
  for (size_t j = 0; j < ne.n; ++j)
    if (ne.scale[j] > 0) p.push_back(j);
  std::vector<Real> z;
  if (p.empty() || !solve_subset(ne, p, z)) return out;
  for (size_t i = 0; i < p.size(); ++i) out[p[i]] = double(z[i] / ne.scale[p[i]]);
  return out;
}

}  // namespace sortlast::sim
