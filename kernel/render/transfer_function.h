// Transfer function: piecewise-linear RGBA over data values.
//
// Control points are given in data units (e.g. Hounsfield units) and mapped through the volume's
// value window to u in [0, 1]. Colour is non-premultiplied in [0, 1]; opacity alpha_tf in [0, 1]
// is the opacity of a path of length unit_length_mm (docs/numerics.md): extinction
// tau(u) = -ln(1 - alpha_tf(u)) / unit_length_mm, in 1/mm. Outside the first and last point the
// end values hold. alpha_tf is clamped to 1 - 1e-7 so that tau stays finite.
// A per-sample function (unit_length="sample") gives alpha_tf as the opacity of one render
// step: its unit length is the step, known once the volume is, and for_step() sets it; the
// renderer and the reference then integrate the same extinction.
#pragma once

#include <string>
#include <vector>

#include "kernel/render/volume.h"

namespace sortlast {

struct TfPoint {
  double value = 0.0;          // data units
  float r = 0, g = 0, b = 0;  // colour, [0, 1]
  float a = 0;                // opacity per unit_length_mm, [0, 1]
};

struct TfSample {
  double r, g, b, alpha;  // colour and alpha_tf at one value
};

class TransferFunction {
 public:
  static constexpr double kMaxAlpha = 1.0 - 1e-7;

  TransferFunction() = default;
  // Validates: at least one point, values finite and non-decreasing, colours and opacity in
  // [0, 1], unit length finite and > 0. Throws UserError at `where`.
  TransferFunction(std::vector<TfPoint> points, double unit_length_mm,
                   const SourceLocation& where = {});

  // "k transparent isosurfaces at opacity p": k tents with peak opacity `opacity` and
  // half-width `half_width` (data units) centred at `centres`; colours from a fixed ramp.
  static TransferFunction isosurfaces(const std::vector<double>& centres, double half_width,
                                      double opacity, double unit_length_mm,
                                      const SourceLocation& where = {});

  // The same points with opacity per render sample; unit_length_mm() is unknown until
  // for_step() (an internal error before).
  static TransferFunction opacity_per_sample(TransferFunction tf);
  bool per_sample() const { return per_sample_; }
  // The function to render with a step of step_mm (> 0): a per-sample function gets
  // unit_length_mm = step_mm; one with a length unit is returned unchanged.
  TransferFunction for_step(double step_mm) const;

  const std::vector<TfPoint>& points() const { return points_; }
  // False only for a per-sample function before for_step(): its unit length is not known yet.
  bool unit_length_known() const { return step_known_; }
  double unit_length_mm() const;

  // Knot positions and values in window-normalised u; call bind() first.
  void bind(const ValueWindow& window);
  bool bound() const { return !knots_u_.empty(); }
  const std::vector<double>& knots_u() const { return knots_u_; }

  TfSample sample(double u) const;        // at normalised u (after bind)
  // tau(u), 1/mm; needs unit_length_known() (checked once by its callers, not per sample).
  double extinction(double u) const;
  // True if alpha_tf is zero on the whole closed interval [u0, u1] (after bind).
  bool transparent_on(double u0, double u1) const;
  std::string to_string() const;

 private:
  std::vector<TfPoint> points_;
  double unit_length_mm_ = 1.0;
  bool per_sample_ = false;
  bool step_known_ = true;  // false: per sample, before for_step()
  std::vector<double> knots_u_;  // points_[i].value mapped to u
};

}  // namespace sortlast
