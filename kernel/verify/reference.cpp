#include "kernel/verify/reference.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <thread>
#include <utility>
#include <vector>

#include "kernel/util/error.h"

namespace sortlast {

namespace {

// The whole volume's scalar and gradient, as the bricks define them (kernel/render/brick.cpp).
class Field {
 public:
  explicit Field(const VolumeSource& source) : info_(source.info()) {
    const Index3 n = info_.dims;
    scalar_.resize(size_t(info_.voxel_count()));
    source.read_normalised(info_.voxel_box(), scalar_.data());
    gradient_.resize(scalar_.size() * 3);
    for (int64_t z = 0; z < n[2]; ++z)
      for (int64_t y = 0; y < n[1]; ++y)
        for (int64_t x = 0; x < n[0]; ++x) {
          const Index3 p{x, y, z};
          for (int a = 0; a < 3; ++a) {
            Index3 lo = p, hi = p;
            if (p[a] > 0) lo[a] -= 1;
            if (p[a] < n[a] - 1) hi[a] += 1;
            const int64_t span = hi[a] - lo[a];
            gradient_[3 * size_t(index(p)) + size_t(a)] =
                span == 0 ? 0.0f
                          : float((double(at(hi)) - double(at(lo))) /
                                  (double(span) * info_.spacing[size_t(a)]));
          }
        }
  }

  const VolumeInfo& info() const { return info_; }

  // The cell of voxel coordinates v and the weights inside it.
  struct Cell {
    int64_t c[3];
    double w[3];
  };
  Cell cell(const glm::dvec3& v) const {
    const Index3& n = info_.dims;
    Cell out;
    for (int a = 0; a < 3; ++a) {
      const double x = std::clamp(v[a], 0.0, double(n[a] - 1));
      out.c[a] = std::min<int64_t>(int64_t(std::floor(x)), std::max<int64_t>(n[a] - 2, 0));
      out.w[a] = n[a] == 1 ? 0.0 : x - double(out.c[a]);
    }
    return out;
  }

  // Trilinear interpolation of `values` (`stride` floats per voxel, component `k`).
  double interpolate(const Cell& cell, const std::vector<float>& values, size_t stride,
                     size_t k) const {
    const Index3& n = info_.dims;
    double s = 0;
    for (int z = 0; z < 2; ++z)
      for (int y = 0; y < 2; ++y)
        for (int x = 0; x < 2; ++x) {
          const Index3 p{std::min(cell.c[0] + x, n[0] - 1), std::min(cell.c[1] + y, n[1] - 1),
                         std::min(cell.c[2] + z, n[2] - 1)};
          const double weight = (x ? cell.w[0] : 1 - cell.w[0]) *
                                (y ? cell.w[1] : 1 - cell.w[1]) * (z ? cell.w[2] : 1 - cell.w[2]);
          s += weight * double(values[stride * size_t(index(p)) + k]);
        }
    return s;
  }

  double scalar(const Cell& c) const { return interpolate(c, scalar_, 1, 0); }

  // The smallest and largest of the cell's eight corner values: the scalar anywhere inside the
  // cell is a convex combination of them.
  std::pair<double, double> corner_range(const Cell& cell) const {
    const Index3& n = info_.dims;
    double lo = std::numeric_limits<double>::infinity(), hi = -lo;
    for (int z = 0; z < 2; ++z)
      for (int y = 0; y < 2; ++y)
        for (int x = 0; x < 2; ++x) {
          const double v = at({std::min(cell.c[0] + x, n[0] - 1),
                               std::min(cell.c[1] + y, n[1] - 1),
                               std::min(cell.c[2] + z, n[2] - 1)});
          lo = std::min(lo, v);
          hi = std::max(hi, v);
        }
    return {lo, hi};
  }

  // The point v (voxel coordinates) inside `cell`: its weights there, not clamped, so that the
  // cell's own interpolant is continued past its faces (exact at them).
  Cell within(const Cell& cell, const glm::dvec3& v) const {
    Cell c = cell;
    for (int a = 0; a < 3; ++a) c.w[a] = info_.dims[a] == 1 ? 0.0 : v[a] - double(c.c[a]);
    return c;
  }

  glm::dvec3 gradient(const Cell& c) const {
    return {interpolate(c, gradient_, 3, 0), interpolate(c, gradient_, 3, 1),
            interpolate(c, gradient_, 3, 2)};
  }

 private:
  int64_t index(const Index3& p) const {
    return (p[2] * info_.dims[1] + p[1]) * info_.dims[0] + p[0];
  }
  float at(const Index3& p) const { return scalar_[size_t(index(p))]; }

  VolumeInfo info_;
  std::vector<float> scalar_;
  std::vector<float> gradient_;  // xyz per voxel, 1/mm of normalised value
};

// [t_in, t_out] of the ray inside the box [0, extent] (mm); false if it misses.
bool clip_to_domain(const Ray& ray, const std::array<double, 3>& extent, double& t_in,
                    double& t_out) {
  t_in = 0;
  t_out = std::numeric_limits<double>::infinity();
  for (int a = 0; a < 3; ++a) {
    const double o = ray.origin[a], d = ray.direction[a];
    if (d == 0) {
      if (o < 0 || o > extent[size_t(a)]) return false;
      continue;
    }
    double t0 = (0 - o) / d, t1 = (extent[size_t(a)] - o) / d;
    if (t0 > t1) std::swap(t0, t1);
    t_in = std::max(t_in, t0);
    t_out = std::min(t_out, t1);
  }
  return t_out > t_in;
}

// The ray parameters where it crosses a cell face, with t_in and t_out, sorted.
std::vector<double> cell_breaks(const Ray& ray, const VolumeInfo& info, double t_in, double t_out) {
  std::vector<double> t = {t_in, t_out};
  for (int a = 0; a < 3; ++a) {
    const double d = ray.direction[a] / info.spacing[size_t(a)];  // voxels per mm of t
    if (d == 0) continue;
    const double v_in = ray.origin[a] / info.spacing[size_t(a)] + d * t_in;
    const double v_out = ray.origin[a] / info.spacing[size_t(a)] + d * t_out;
    const double lo = std::min(v_in, v_out), hi = std::max(v_in, v_out);
    for (double k = std::floor(lo) + 1; k < hi; k += 1)
      t.push_back((k - ray.origin[a] / info.spacing[size_t(a)]) / d);
  }
  std::sort(t.begin(), t.end());
  return t;
}

// The cubic p(x) = c0 + c1 x + c2 x^2 + c3 x^3 through (0, y0), (1/3, y1), (2/3, y2), (1, y3).
struct Cubic {
  double c[4];
  Cubic(double y0, double y1, double y2, double y3) {
    c[0] = y0;
    c[1] = (-11 * y0 + 18 * y1 - 9 * y2 + 2 * y3) / 2;
    c[2] = 9 * (2 * y0 - 5 * y1 + 4 * y2 - y3) / 2;
    c[3] = 9 * (-y0 + 3 * y1 - 3 * y2 + y3) / 2;
  }
  double operator()(double x) const { return c[0] + x * (c[1] + x * (c[2] + x * c[3])); }
  // Where p' = 0 inside (0, 1).
  std::vector<double> extrema() const {
    const double a = 3 * c[3], b = 2 * c[2], d = c[1];
    std::vector<double> out;
    if (std::abs(a) < 1e-14 * (std::abs(b) + std::abs(d) + 1e-300)) {
      if (b != 0) out.push_back(-d / b);
    } else {
      const double disc = b * b - 4 * a * d;
      if (disc >= 0) {
        const double q = -0.5 * (b + std::copysign(std::sqrt(disc), b));
        if (q != 0) out.push_back(d / q);
        out.push_back(q / a);
      }
    }
    std::erase_if(out, [](double x) { return !(x > 0 && x < 1); });
    std::sort(out.begin(), out.end());
    return out;
  }
};

struct Integrator {
  const Field& field;
  const TransferFunction& tf;
  const ReferenceOptions& options;
  double max_step_mm;

  glm::dvec3 voxel_at(const Ray& ray, double t) const {
    const VolumeInfo& info = field.info();
    const glm::dvec3 w = ray.origin + ray.direction * t;
    return glm::dvec3(w[0] / info.spacing[0], w[1] / info.spacing[1], w[2] / info.spacing[2]);
  }

  // Inside `cell`'s piece [a, b] of the ray, the scalar is a cubic in t: the points where it
  // turns (its extrema) or crosses a transfer-function knot, where the integrand has a kink.
  std::vector<double> kinks(const Ray& ray, const Field::Cell& cell, double a, double b) const {
    double y[4];
    for (int i = 0; i < 4; ++i)
      y[i] = field.scalar(field.within(cell, voxel_at(ray, a + (b - a) * i / 3.0)));
    const Cubic p(y[0], y[1], y[2], y[3]);
    std::vector<double> xs = p.extrema();
    std::vector<double> edges = {0.0};
    edges.insert(edges.end(), xs.begin(), xs.end());
    edges.push_back(1.0);
    for (size_t e = 0; e + 1 < edges.size(); ++e) {  // p is monotone between edges
      const double x0 = edges[e], x1 = edges[e + 1], p0 = p(x0), p1 = p(x1);
      for (const double u : tf.knots_u()) {
        if (!((p0 - u) * (p1 - u) < 0)) continue;
        double lo = x0, hi = x1;
        for (int i = 0; i < 60; ++i) {
          const double mid = 0.5 * (lo + hi);
          ((p(mid) - u) * (p0 - u) > 0 ? lo : hi) = mid;
        }
        xs.push_back(0.5 * (lo + hi));
      }
    }
    std::vector<double> t;
    for (const double x : xs) t.push_back(a + (b - a) * x);
    std::sort(t.begin(), t.end());
    return t;
  }

  // True when every sample of the cell would be skipped as transparent (tau <= 0 in
  // integrate_piece), so that leaving the cell out changes no bit of the pixel. The samples are
  // convex combinations of the corners up to rounding (weights a few ulps outside [0, 1] at the
  // faces, the sums' own rounding: far below 1e-12 of the values), which the margin covers.
  bool transparent_cell(const Field::Cell& cell) const {
    const auto [lo, hi] = field.corner_range(cell);
    return transparent_between(lo, hi);
  }

  // The same for a piece whose scalar stays within [a, b] (either order). On a monotone piece
  // the samples leave its ends' interval by the rounding of the cubic's turning points only
  // (a value error of the square of their position's, or its cube next to a double root).
  bool transparent_between(double a, double b) const {
    const double margin = 1e-9 * (1 + std::max(std::abs(a), std::abs(b)));
    return tf.transparent_on(std::min(a, b) - margin, std::max(a, b) + margin);
  }

  double scalar_at(const Ray& ray, const Field::Cell& cell, double t) const {
    return field.scalar(field.within(cell, voxel_at(ray, t)));
  }

  ReferencePixel integrate(const Ray& ray) const {
    const VolumeInfo& info = field.info();
    double t_in, t_out;
    if (!clip_to_domain(ray, info.extent_mm(), t_in, t_out)) return {};
    const std::vector<double> faces = cell_breaks(ray, info, t_in, t_out);
    ReferencePixel out;
    for (size_t p = 0; p + 1 < faces.size() && out.t > 1e-15; ++p) {
      if (!(faces[p + 1] > faces[p])) continue;
      // One cell holds the whole piece; its kinks cut it into smooth sub-pieces.
      const Field::Cell cell = field.cell(voxel_at(ray, 0.5 * (faces[p] + faces[p + 1])));
      if (options.skip_transparent && transparent_cell(cell)) continue;
      std::vector<double> cuts = kinks(ray, cell, faces[p], faces[p + 1]);
      cuts.insert(cuts.begin(), faces[p]);
      cuts.push_back(faces[p + 1]);
      // Between two cuts the scalar is monotone, so its ends bound it.
      double front = scalar_at(ray, cell, cuts[0]);
      for (size_t q = 0; q + 1 < cuts.size(); ++q) {
        const double back = scalar_at(ray, cell, cuts[q + 1]);
        if (!options.skip_transparent || !transparent_between(front, back))
          integrate_piece(ray, cell, cuts[q], cuts[q + 1], out);
        front = back;
      }
    }
    return out;
  }

  // The midpoint rule over [a, b] (inside `cell`), composited into `out`.
  void integrate_piece(const Ray& ray, const Field::Cell& cell, double a, double b,
                       ReferencePixel& out) const {
    const double span = b - a;
    if (!(span > 0)) return;
    const glm::dvec3 light = -ray.direction;
    const ShadingParams& sh = options.shading;
    const int steps = int(std::ceil(span / max_step_mm));
    const double h = span / steps;
    for (int j = 0; j < steps; ++j) {
      const Field::Cell here = field.within(cell, voxel_at(ray, a + (j + 0.5) * h));
      const double s = field.scalar(here);
      const double tau = tf.extinction(s);
      if (tau <= 0) continue;  // transparent: no light, no attenuation, no gradient needed
      const TfSample c = tf.sample(s);
      const double alpha = -std::expm1(-tau * h);
      double cr = c.r * alpha, cg = c.g * alpha, cb = c.b * alpha;
      const glm::dvec3 grad = sh.enabled ? field.gradient(here) : glm::dvec3(0);
      const double g2 = glm::dot(grad, grad);
      if (sh.enabled && g2 > 1e-20) {
        const double cosine = std::abs(glm::dot(grad, light)) / std::sqrt(g2);
        const double gain = sh.ambient + sh.diffuse * cosine;
        const double spec = sh.specular * std::pow(cosine, double(sh.power)) * alpha;
        cr = gain * cr + spec;
        cg = gain * cg + spec;
        cb = gain * cb + spec;
      }
      out.r += out.t * cr;
      out.g += out.t * cg;
      out.b += out.t * cb;
      out.t *= std::exp(-tau * h);
    }
  }
};

}  // namespace

struct ReferenceSolver::Impl {
  Field field;
  TransferFunction tf;
  ReferenceOptions options;
  Integrator integrator;

  Impl(const VolumeSource& source, TransferFunction bound_tf, const ReferenceOptions& o)
      : field(source), tf(std::move(bound_tf)), options(o),
        integrator{field, tf, options, o.step_voxels * field.info().min_spacing()} {
    tf.bind(field.info().window);
  }
};

ReferenceSolver::ReferenceSolver(const VolumeSource& source, TransferFunction tf,
                                 const ReferenceOptions& options) {
  if (!(options.step_voxels > 0) || !std::isfinite(options.step_voxels))
    throw UserError(SourceLocation{"", 0, "reference step"},
                    "must be a finite number of voxels > 0, got " +
                        std::to_string(options.step_voxels));
  // A per-sample function means per the scene's render step, which the caller resolves.
  SL_CHECK(tf.unit_length_known());
  impl_ = std::make_unique<Impl>(source, std::move(tf), options);
}

ReferenceSolver::~ReferenceSolver() = default;

ReferencePixel ReferenceSolver::pixel(const Camera& camera, int x, int y) const {
  return impl_->integrator.integrate(camera.ray(x, y));
}

FloatImage ReferenceSolver::render(const Camera& camera) const {
  FloatImage image(camera.width(), camera.height());
  const int threads = std::clamp(impl_->options.threads, 1, std::max(1, camera.height()));
  std::vector<std::thread> pool;
  for (int w = 0; w < threads; ++w)
    pool.emplace_back([&, w] {
      for (int y = w; y < camera.height(); y += threads)
        for (int x = 0; x < camera.width(); ++x) {
          const ReferencePixel p = pixel(camera, x, y);
          image.at(x, y) = RgbT{float(p.r), float(p.g), float(p.b), float(p.t)};
        }
    });
  for (std::thread& t : pool) t.join();
  return image;
}

FloatImage render_reference(const VolumeSource& source, TransferFunction tf, const Camera& camera,
                            const ReferenceOptions& options) {
  return ReferenceSolver(source, std::move(tf), options).render(camera);
}

FloatImage render_reference_checked(const VolumeSource& source, const TransferFunction& tf,
                                    const Camera& camera, const ReferenceOptions& options,
                                    double& change) {
  FloatImage coarse = render_reference(source, tf, camera, options);
  ReferenceOptions finer = options;
  finer.step_voxels /= 2;
  change = max_abs_difference(coarse, render_reference(source, tf, camera, finer));
  return coarse;
}

}  // namespace sortlast
