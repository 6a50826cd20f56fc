// Non-negative least squares, the solver of the cost model's fit (sim/calibration.cpp).
#pragma once

#include <vector>

namespace sortlast::sim {

// min ||A x - b|| subject to x >= 0, A given by rows (all of one length n >= 1).
struct NnlsFit {
  std::vector<double> x;           // the solution, every entry >= 0
  std::vector<bool> at_bound;      // x[j] held at 0 by its constraint (or its column is zero)
  double residual_norm = 0;        // ||A x - b||
  int iterations = 0;              // Lawson-Hanson outer iterations
};

// Lawson-Hanson active-set NNLS on the normal equations, accumulated in long double with the
// columns scaled to unit norm (the counters span 1 to 10^7 per brick; unscaled, the Gram matrix
// would lose the small columns). An all-zero column gets x = 0. Rows must not be empty.
NnlsFit solve_nnls(const std::vector<std::vector<double>>& rows, const std::vector<double>& b);

// The unconstrained least-squares solution (same normal equations), for diagnostics: a negative
// entry says the constraint mattered. NaN entries where a column is zero or the columns are
// linearly dependent (the coefficient is not identifiable from these rows).
std::vector<double> solve_least_squares(const std::vector<std::vector<double>>& rows,
                                        const std::vector<double>& b);

}  // namespace sortlast::sim
