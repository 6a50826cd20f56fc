#include "kernel/render/raycaster.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <optional>

#include "kernel/render/march.h"
#include "kernel/util/error.h"

namespace sortlast {

std::string to_string(Interpolation v) {
  return v == Interpolation::Trilinear ? "trilinear" : "nearest";
}
std::string to_string(Classification v) {
  return v == Classification::Preintegrated ? "preintegrated" : "post";
}
std::string to_string(Termination v) {
  switch (v) {
    case Termination::Off: return "off";
    case Termination::Private: return "private";
    case Termination::Combined: return "combined";
  }
  return "?";
}

std::string to_string(MarcherChoice v) {
  switch (v) {
    case MarcherChoice::Auto: return "auto";
    case MarcherChoice::Scalar: return "scalar";
    case MarcherChoice::Vector: return "vector";
  }
  return "?";
}

std::string to_string(LevelOfDetail v) {
  return v == LevelOfDetail::Off ? "off" : "transmittance";
}

std::string to_string(Normalisation v) { return v == Normalisation::Auto ? "auto" : "exact"; }

bool vector_marcher_available() { return detail::vector_march_supported(); }

float ShadingParams::max_gain() const {
  return enabled ? std::max(1.0f, ambient + diffuse + specular) : 1.0f;
}

double ShadingParams::cosine_error_bound() const {
  // A relative error e in c moves (ambient + diffuse c) C + specular c^p alpha by at most
  // e (diffuse C + p specular (1 + p e) alpha) <= e (diffuse + p specular (1 + p e)) alpha, as
  // C <= alpha (premultiplied, colours in [0, 1]); compositing weighs segments by T alpha, which
  // sums to at most 1, and never shades opacity (docs/numerics.md, "The shading's cosine").
  const double e = kApproximateCosineError, p = power;
  return e * (double(diffuse) + p * double(specular) * (1.0 + p * e));
}

bool ShadingParams::approximate_cosine() const {
  return enabled && normalisation == Normalisation::Auto &&
         cosine_error_bound() <= kCosineErrorBudget;
}

double default_opacity_threshold(const ShadingParams& shading) {
  // Light behind an opaque pixel is at most (1 - threshold) * gain; keep it at 0.45/255 < 0.5/255.
  return 1.0 - 0.45 / (255.0 * shading.max_gain());
}

double RenderParams::effective_threshold() const {
  return opacity_threshold > 0 ? opacity_threshold : default_opacity_threshold(shading);
}

float RenderParams::opaque_transmittance() const {
  if (!skip_opaque && termination == Termination::Off) return -1.0f;
  return float(1.0 - effective_threshold());
}

float RenderParams::lod_transmittance() const {
  if (lod == LevelOfDetail::Off) return -1.0f;
  // A relative margin of 1e-4 keeps float rounding of the compositing (~1e-6 relative) on the
  // bound's safe side (docs/numerics.md, "Level of detail").
  return float(double(lod_levels) / (255.0 * shading.max_gain()) * (1.0 - 1e-4));
}

namespace {

void validate_lod(const RenderParams& p, double step_voxels, int ghost) {
  if (p.lod == LevelOfDetail::Off) return;
  if (p.lod_factor < 2 || p.lod_factor > 64)
    throw UserError(SourceLocation{"", 0, "render@lod_factor"},
                    "level-of-detail factor must lie in [2, 64], got " +
                        std::to_string(p.lod_factor));
  if (p.lod_levels < 1 || p.lod_levels > 255)
    throw UserError(SourceLocation{"", 0, "render@lod_levels"},
                    "level-of-detail error must lie in [1, 255] 8-bit levels, got " +
                        std::to_string(p.lod_levels));
  // A coarse segment's back sample lies up to one coarse step outside the brick, and the
  // empty-space distances hold for segments no longer than the ghost layer.
  if (step_voxels * p.lod_factor > double(ghost) * (1 + 1e-12))
    throw UserError(SourceLocation{"", 0, "render@lod_factor"},
                    "coarse step of " + std::to_string(step_voxels * p.lod_factor) +
                        " voxels (step times " + std::to_string(p.lod_factor) +
                        ") exceeds the ghost layer (" + std::to_string(ghost) +
                        " voxels); raise render@ghost or lower render@lod_factor");
}

}  // namespace

void validate_render_params(const RenderParams& p, const VolumeInfo& info, int ghost) {
  if (!(std::isfinite(p.step_mm) && p.step_mm > 0))
    throw UserError(SourceLocation{"", 0, "render@step"},
                    "step must be finite and > 0, got " + std::to_string(p.step_mm));
  // The back sample of a brick's last segment lies up to one step outside the brick; the ghost
  // layer must hold it. The step in voxels is largest along the axis of smallest spacing.
  const double step_voxels = p.step_mm / info.min_spacing();
  if (step_voxels > double(ghost) * (1 + 1e-12))
    throw UserError(SourceLocation{"", 0, "render@step"},
                    "step of " + std::to_string(step_voxels) + " voxels exceeds the ghost layer (" +
                        std::to_string(ghost) + " voxels); raise render@ghost or lower the step");
  if (p.table_size < 2 || p.table_size > 4096)
    throw UserError(SourceLocation{"", 0, "render@table_size"},
                    "table size must lie in [2, 4096], got " + std::to_string(p.table_size));
  if (p.opacity_threshold != 0 && !(p.opacity_threshold > 0 && p.opacity_threshold <= 1))
    throw UserError(SourceLocation{"", 0, "render@opacity_threshold"},
                    "opacity threshold must lie in (0, 1], got " +
                        std::to_string(p.opacity_threshold));
  const ShadingParams& s = p.shading;
  for (float v : {s.ambient, s.diffuse, s.specular, s.power})
    if (!(std::isfinite(v) && v >= 0))
      throw UserError(SourceLocation{"", 0, "shading"}, "shading coefficients must be finite and >= 0");
  validate_lod(p, step_voxels, ghost);
  check_marcher(p, SourceLocation{"", 0, "render@marcher"});
}

void check_marcher(const RenderParams& p, const SourceLocation& where) {
  if (p.marcher != MarcherChoice::Vector) return;
  if (!vector_marcher_available())
    throw UserError(where, std::string("the vector marcher cannot run: ") + detail::kNoAvx512 +
                               "; use auto or scalar");
}

Rect brick_footprint(const FrameContext& ctx, const Brick& brick) {
  const auto& h = ctx.volume->info().spacing;
  std::array<double, 3> lo, hi;
  for (int a = 0; a < 3; ++a) {
    lo[a] = brick.domain_lo[a] * h[a];
    hi[a] = brick.domain_hi[a] * h[a];
  }
  return ctx.camera->footprint(lo, hi);
}

namespace {

using detail::BrickView;
using detail::Classifier;
using detail::MarchFn;
using detail::MarchTotals;
using detail::Marcher;
using detail::first_index_at_or_after;
using detail::round_up;
using detail::slab_interval;
using detail::specular_power;

// A sample position resolved against the brick's storage: the lower corner of its voxel cell
// and the trilinear weights. The same cell index keys the per-voxel-cell transparency flags.
struct Sample {
  float value;
  int64_t cell;      // storage index of the cell's lower corner
  float wx, wy, wz;  // position within the cell, [0, 1]; valid after weigh()
  float x, y, z;     // the (clamped) position
  int ix, iy, iz;    // the cell's lower corner
  // Nearest interpolation: storage index of the voxel nearest the position (nearest_index),
  // set by resolve<Nearest>, read by the value and the gradient alike.
  int64_t voxel;
};

// Clamps a sample position to the volume's domain (local voxel coordinates).
struct Position {
  float x, y, z;
};
[[gnu::always_inline]] inline Position clamp_position(const BrickView& v, double px, double py,
                                                      double pz) {
  return {std::clamp(float(px), v.lo[0], v.hi[0]), std::clamp(float(py), v.lo[1], v.hi[1]),
          std::clamp(float(pz), v.lo[2], v.hi[2])};
}

// Inside the volume every sample a brick owns lies within its storage, so only bricks at the
// volume's border need the clamp (for the back sample of a ray's last segment).
[[gnu::always_inline]] inline Position position(const BrickView& v, double px, double py,
                                                double pz) {
  if (v.at_border) return clamp_position(v, px, py, pz);
  return {float(px), float(py), float(pz)};
}

// Finds the voxel cell of a position; the weights are left for weigh(), since most located
// samples are dropped by the cell's transparency flag first.
[[gnu::always_inline]] inline Sample locate(const BrickView& v, const Position& q) {
  Sample s;
  s.ix = std::min(int(q.x), v.sx - 2);
  s.iy = std::min(int(q.y), v.sy - 2);
  s.iz = std::min(int(q.z), v.sz - 2);
  s.cell = s.iz * v.sxy + int64_t(s.iy) * v.sx + s.ix;
  s.x = q.x;
  s.y = q.y;
  s.z = q.z;
  return s;
}

[[gnu::always_inline]] inline void weigh(Sample& s) {
  s.wx = s.x - float(s.ix);
  s.wy = s.y - float(s.iy);
  s.wz = s.z - float(s.iz);
}

// Storage index of the voxel nearest to a located sample (rounding half up). Masks, not
// conditional adds: the weights' halves are data, and GCC made branches of `w >= 0.5f ? sx : 0`
// that mispredicted on every few samples of an oblique ray.
[[gnu::always_inline]] inline int64_t nearest_index(const BrickView& v, const Sample& s) {
  const int64_t up_x = s.wx >= 0.5f, up_y = s.wy >= 0.5f, up_z = s.wz >= 0.5f;
  return s.cell + up_x + (-up_y & v.sx) + (-up_z & v.sxy);
}

// Weighs a located sample and reads its scalar (nearest: once, for the value and the gradient).
template <Interpolation I>
[[gnu::always_inline]] inline float value_at(const BrickView& v, const Sample& s);
template <Interpolation I>
[[gnu::always_inline]] inline void resolve(const BrickView& v, Sample& s) {
  weigh(s);
  if constexpr (I == Interpolation::Nearest) s.voxel = nearest_index(v, s);
  s.value = value_at<I>(v, s);
}

template <Interpolation I>
[[gnu::always_inline]] inline float value_at(const BrickView& v, const Sample& s) {
  if constexpr (I == Interpolation::Nearest) {
    return v.scalar[s.voxel];
  } else {
    const float* c = v.scalar + s.cell;
    const int64_t sx = v.sx, sxy = v.sxy;
    const float wx = s.wx, wy = s.wy;
    const float c00 = c[0] + wx * (c[1] - c[0]);
    const float c10 = c[sx] + wx * (c[sx + 1] - c[sx]);
    const float c01 = c[sxy] + wx * (c[sxy + 1] - c[sxy]);
    const float c11 = c[sxy + sx] + wx * (c[sxy + sx + 1] - c[sxy + sx]);
    const float c0 = c00 + wy * (c10 - c00), c1 = c01 + wy * (c11 - c01);
    return c0 + s.wz * (c1 - c0);
  }
}

// Trilinear interpolation of three channels at a located sample, in the float gradient's order
// of operations; corner(i, a) is channel a of the cell's corner i (bit 0: +x, bit 1: +y,
// bit 2: +z).
template <typename Corner>
[[gnu::always_inline]] inline void trilinear3(const Sample& s, const Corner& corner, float g[3]) {
  for (int a = 0; a < 3; ++a) {
    const float c00 = corner(0, a) + s.wx * (corner(1, a) - corner(0, a));
    const float c10 = corner(2, a) + s.wx * (corner(3, a) - corner(2, a));
    const float c01 = corner(4, a) + s.wx * (corner(5, a) - corner(4, a));
    const float c11 = corner(6, a) + s.wx * (corner(7, a) - corner(6, a));
    const float c0 = c00 + s.wy * (c10 - c00), c1 = c01 + s.wy * (c11 - c01);
    g[a] = c0 + s.wz * (c1 - c0);
  }
}

// Storage offsets of a cell's eight corners (trilinear3's order).
struct CornerOffsets {
  int64_t o[8];
  explicit CornerOffsets(const BrickView& v) {
    for (int i = 0; i < 8; ++i) o[i] = (i & 1) + ((i & 2) ? v.sx : 0) + ((i & 4) ? v.sxy : 0);
  }
};

// The gradient at a located sample, decoded from the brick's encoding G (brick.h): Int16 codes
// interpolate as numbers and scale once; octahedral corners decode to unit directions first.
template <Interpolation I, GradientEncoding G>
[[gnu::always_inline]] inline void gradient_at(const BrickView& v, const Sample& s, float g[3]) {
  constexpr bool kNearest = I == Interpolation::Nearest;
  const int64_t at = kNearest ? s.voxel : s.cell;
  if constexpr (G == GradientEncoding::Float32) {
    const float* c = v.gradient + 3 * at;
    if constexpr (kNearest) {
      g[0] = c[0];
      g[1] = c[1];
      g[2] = c[2];
    } else {
      const CornerOffsets k(v);
      trilinear3(s, [&](int i, int a) { return c[3 * k.o[i] + a]; }, g);
    }
  } else if constexpr (G == GradientEncoding::Int16) {
    const int16_t* c = v.gradient_codes + 3 * at;
    if constexpr (kNearest) {
      for (int a = 0; a < 3; ++a) g[a] = float(c[a]);
    } else {
      const CornerOffsets k(v);
      trilinear3(s, [&](int i, int a) { return float(c[3 * k.o[i] + a]); }, g);
    }
    for (int a = 0; a < 3; ++a) g[a] *= v.gradient_scale;
  } else {
    const int16_t* c = v.gradient_codes + 2 * at;
    if constexpr (kNearest) {
      decode_octahedral16(c, g);
    } else {
      const CornerOffsets k(v);
      float n[8][3];
      for (int i = 0; i < 8; ++i) decode_octahedral16(c + 2 * k.o[i], n[i]);
      trilinear3(s, [&](int i, int a) { return n[i][a]; }, g);
    }
  }
}

template <Classification K>
[[gnu::always_inline]] inline bool classify(const Classifier& c, float uf, float ub, Rgba& out) {
  if constexpr (K == Classification::Preintegrated) {
    const float a = uf * c.scale, b = ub * c.scale;
    const int ia = std::min(int(a), c.n - 2), ib = std::min(int(b), c.n - 2);
    if (!c.cells[int64_t(ia) * (c.n - 1) + ib]) return false;
    const float wa = a - float(ia), wb = b - float(ib);
    const int64_t i00 = int64_t(ia) * c.n + ib, i10 = i00 + c.n;
    const float* A = c.alpha;
    const float a0 = A[i00] + wb * (A[i00 + 1] - A[i00]);
    const float a1 = A[i10] + wb * (A[i10 + 1] - A[i10]);
    const float alpha = a0 + wa * (a1 - a0);
    if (alpha <= 0.0f) return false;
    const Rgba* R = c.rgba;
    const Rgba &p00 = R[i00], &p01 = R[i00 + 1], &p10 = R[i10], &p11 = R[i10 + 1];
    auto mix = [&](float Rgba::*ch) {
      const float x0 = p00.*ch + wb * (p01.*ch - p00.*ch);
      const float x1 = p10.*ch + wb * (p11.*ch - p10.*ch);
      return x0 + wa * (x1 - x0);
    };
    out = {mix(&Rgba::r), mix(&Rgba::g), mix(&Rgba::b), alpha};
    return true;
  } else {
    (void)ub;
    const float a = uf * c.scale;
    const int ia = std::min(int(a), c.n - 2);
    const float w = a - float(ia);
    const Rgba &p0 = c.rgba[ia], &p1 = c.rgba[ia + 1];
    const float alpha = p0.a + w * (p1.a - p0.a);
    if (alpha <= 0.0f) return false;
    out = {p0.r + w * (p1.r - p0.r), p0.g + w * (p1.g - p0.g), p0.b + w * (p1.b - p0.b), alpha};
    return true;
  }
}

// The ray through pixel (x, y), in voxel coordinates (origin o, direction d per mm of the
// ray), and its sample indices [k0, k_end) inside the brick's domain; empty when it misses.
struct BrickRay {
  Ray ray;
  double o[3], d[3];
  double t_in = 0, t_out = 0;
  int64_t k0 = 0, k_end = 0;

  // The same ray on the lattice of another step (a level of detail's coarse one), from that
  // lattice's index k0 on.
  BrickRay on_lattice_from(int64_t from, double step, double inv_step) const {
    BrickRay r = *this;
    r.k0 = from;
    r.k_end = first_index_at_or_after(t_out, step, inv_step);
    return r;
  }
};

inline BrickRay brick_ray(const Marcher& m, const Camera& cam, int x, int y, double step,
                          double inv_step) {
  BrickRay r{cam.ray(x, y), {}, {}};
  const Ray& ray = r.ray;
  r.o[0] = ray.origin.x * m.inv_spacing[0];
  r.o[1] = ray.origin.y * m.inv_spacing[1];
  r.o[2] = ray.origin.z * m.inv_spacing[2];
  r.d[0] = ray.direction.x * m.inv_spacing[0];
  r.d[1] = ray.direction.y * m.inv_spacing[1];
  r.d[2] = ray.direction.z * m.inv_spacing[2];
  if (!slab_interval(r.o, r.d, m.brick.domain_lo, m.brick.domain_hi, r.t_in, r.t_out)) return r;
  r.k0 = first_index_at_or_after(r.t_in, step, inv_step);
  r.k_end = first_index_at_or_after(r.t_out, step, inv_step);
  return r;
}

// The node's shared transmittance at pixel x of a row (indexed by frame x). Relaxed: another
// thread may be blending this pixel; either value gives the same image.
[[gnu::always_inline]] inline float shared_transmittance(const RgbT* shared_row, int x) {
  return std::atomic_ref<float>(const_cast<float&>(shared_row[x].t))
      .load(std::memory_order_relaxed);
}

// One ray through the brick, set up once before it is marched (as the vector marcher's
// RayFrame): sample positions in brick-local voxel coordinates, base + t * d with t = k * step
// (mm), stepped in double; the lattice range [k0, k_end); the empty-space leap's scale; the
// transmittance at which the ray stops; the headlight direction.
struct ScalarRay {
  double base[3], d[3];
  double step, dx, dy, dz;  // mm; the position's change per lattice step
  int64_t k0, k_end;
  // Lattice points a leap may cover: the empty distance e allows e - 1 voxels of travel along
  // every axis; the margin keeps float rounding of positions on the safe side.
  float inv_reach_f, skip_margin;
  float stop_t;
  // Level of detail: once the ray's transmittance is at or below switch_t (the bound over the
  // shared transmittance read before the ray; -1: never), it marches on at the fine step up to
  // the next lattice point shared with the coarse lattice (a multiple of lod_factor) and leaves
  // the rest to the coarse march.
  float switch_t;

  // The transmittance at or below which the fine march leaves its loop: the stop (never under
  // Termination::Off) and the switch, whichever comes first.
  template <Termination Term>
  float stop_or_never() const {
    return Term == Termination::Off ? -1.0f : stop_t;
  }
  template <Termination Term>
  float halt() const {
    return std::max(stop_or_never<Term>(), switch_t);
  }
  int lod_factor;
  float l[3];

  void position(int64_t k, double& px, double& py, double& pz) const {
    const double t = double(k) * step;
    px = base[0] + t * d[0];
    py = base[1] + t * d[1];
    pz = base[2] + t * d[2];
  }
};

template <Termination Term>
[[gnu::always_inline]] inline ScalarRay scalar_ray(const Marcher& m, const BrickRay& r,
                                                   double step, float shared_t) {
  ScalarRay s;
  for (int a = 0; a < 3; ++a) {
    s.base[a] = r.o[a] - m.origin_shift[a];
    s.d[a] = r.d[a];
  }
  s.step = step;
  s.dx = step * r.d[0];
  s.dy = step * r.d[1];
  s.dz = step * r.d[2];
  s.k0 = r.k0;
  s.k_end = r.k_end;
  const double reach = std::max({std::abs(s.dx), std::abs(s.dy), std::abs(s.dz)});
  s.inv_reach_f = float(reach > 1e-6 ? 1.0 / reach : 1e6);
  s.skip_margin = 1e-3f * s.inv_reach_f;
  s.stop_t = Term == Termination::Combined ? m.opaque_t / shared_t : m.opaque_t;
  s.switch_t = -1.0f;
  s.lod_factor = 1;
  s.l[0] = float(-r.ray.direction.x);
  s.l[1] = float(-r.ray.direction.y);
  s.l[2] = float(-r.ray.direction.z);
  return s;
}

// What marching one ray gives: its pixel (premultiplied colour, transmittance) and its work.
struct RayMarch {
  float cr = 0, cg = 0, cb = 0, T = 1.0f;
  uint64_t segments = 0, empty = 0, leaps = 0, shaded = 0, visible = 0;
  bool terminated = false;
  // The fine lattice point where the ray went on at the coarse step (level of detail), or -1.
  int64_t coarse_from = -1;
};

// Leaps from lattice point k, whose cell is at empty distance `free` >= 1, past every segment
// starting within free - 1 voxels (all exactly transparent), moving the position along; returns
// the next lattice point. Float and truncation keep this short: it is on the ray's critical path.
[[gnu::always_inline]] inline int64_t leap_empty(const ScalarRay& r, int64_t k, int64_t end,
                                                 int free, double& px, double& py, double& pz,
                                                 RayMarch& out) {
  const int extra = std::max(0, int(float(free - 1) * r.inv_reach_f - r.skip_margin));
  const int64_t next = std::min(end, k + 1 + extra);
  out.empty += uint64_t(next - k);
  ++out.leaps;
  if (extra == 0) {
    px += r.dx;
    py += r.dy;
    pz += r.dz;
  } else {
    r.position(next, px, py, pz);
  }
  return next;
}

// Blinn-Phong on the segment's colour c at its front sample (ShadingParams); the gradient is
// read for every shaded segment, the colour changed only where visible and the gradient does
// not vanish.
template <Interpolation I, GradientEncoding G>
[[gnu::always_inline]] inline void shade(const Marcher& m, const ScalarRay& r,
                                         const Sample& front, bool visible, Rgba& c) {
  const ShadingParams& sh = m.ctx.params.shading;
  float g[3];
  gradient_at<I, G>(m.view, front, g);
  const float g2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
  if (g2 > 1e-20f && visible) {
    const float cosine = std::abs(g[0] * r.l[0] + g[1] * r.l[1] + g[2] * r.l[2]) / std::sqrt(g2);
    const float gain = sh.ambient + sh.diffuse * cosine;
    const float spec = sh.specular * specular_power(cosine, sh.power, m.power_int) * c.a;
    c.r = gain * c.r + spec;
    c.g = gain * c.g + spec;
    c.b = gain * c.b + spec;
  }
}

// Nearest interpolation: the last segment classified and shaded along the ray, by its front
// and back voxels. A segment's colour is a function of those two voxels alone (their values,
// the front one's gradient, the ray's headlight), so a segment between the same two voxels (a
// voxel spans several steps) takes it from here: the same floats, without the table look-up
// and the shading. Trilinear segments never repeat, and keep none.
struct SegmentMemo {
  int64_t front = -1, back = -1;
  Rgba c;
  bool visible = false;
};

// The segment [front, back)'s classified and shaded colour; whether it is visible.
template <Interpolation I, Classification K, bool Shade, GradientEncoding G>
[[gnu::always_inline]] inline bool shaded_colour(const Marcher& m, const ScalarRay& r,
                                                 const Sample& front, const Sample& back,
                                                 Rgba& c) {
  const bool visible = classify<K>(m.cls, front.value, back.value, c);
  if (Shade && (visible || !m.ctx.params.shading_skip)) shade<I, G>(m, r, front, visible, c);
  return visible;
}

// Classifies the segment [front, back), shades it and composites it under the ray's pixel;
// true when the ray's transmittance is at or below `halt` there: it stops (Termination; then
// out.terminated) or, if not, goes coarse (level of detail). The counts are the same whether or not the
// colour came from the memo.
template <Interpolation I, Classification K, bool Shade, GradientEncoding G, Termination Term>
[[gnu::always_inline]] inline bool composite_segment(const Marcher& m, const ScalarRay& r,
                                                     float halt, const Sample& front, const Sample& back,
                                                     SegmentMemo& memo, RayMarch& out) {
  Rgba c;
  bool visible;
  if constexpr (I == Interpolation::Nearest) {
    if (front.voxel != memo.front || back.voxel != memo.back) {
      memo.visible = shaded_colour<I, K, Shade, G>(m, r, front, back, memo.c);
      memo.front = front.voxel;
      memo.back = back.voxel;
    }
    c = memo.c;
    visible = memo.visible;
  } else {
    visible = shaded_colour<I, K, Shade, G>(m, r, front, back, c);
  }
  if (Shade && (visible || !m.ctx.params.shading_skip)) ++out.shaded;
  if (!visible) return false;
  ++out.visible;
  out.cr += out.T * c.r;
  out.cg += out.T * c.g;
  out.cb += out.T * c.b;
  out.T *= 1.0f - c.a;
  // One compare per visible segment for both reasons to leave the fine march: halt is the larger
  // of the stop and the level of detail's switch (marchers without either never halt).
  if (out.T <= halt) {
    if (Term != Termination::Off && out.T <= r.stop_t) {
      out.terminated = true;
      if (out.T <= m.opaque_t) out.T = 0.0f;
    }
    return true;
  }
  return false;
}

// Marches one ray's segments front to back, on from `out` (a fresh RayMarch, or the fine march
// this coarse one continues): a segment's front sample is its predecessor's back sample,
// located (and interpolated) once; exactly transparent space is leapt over. A ray whose
// transmittance is at or below r.switch_t stops at the next coarse lattice point and says where
// (out.coarse_from).
template <Interpolation I, Classification K, bool Shade, GradientEncoding G, Termination Term>
[[gnu::always_inline]] inline void march_ray(const Marcher& m, const ScalarRay& r,
                                             RayMarch& out) {
  const BrickView& view = m.view;
  double px, py, pz;
  r.position(r.k0, px, py, pz);
  Sample front{};
  SegmentMemo memo;
  bool have_front = false;   // front located
  bool front_value = false;  // and interpolated
  int64_t end = r.k_end;     // the coarse switch's lattice point, once the ray is dark enough
  float halt = r.halt<Term>();
  if (out.T <= r.switch_t) {
    end = std::min(end, round_up(r.k0, r.lod_factor));
    halt = r.stop_or_never<Term>();
  }
  int64_t k = r.k0;
  while (k < end) {
    if (!have_front) front = locate(view, position(view, px, py, pz));
    if (view.empty) {
      if (const int free = view.empty[front.cell]) {
        k = leap_empty(r, k, end, free, px, py, pz, out);
        have_front = false;
        front_value = false;
        continue;
      }
    }
    px += r.dx;
    py += r.dy;
    pz += r.dz;
    ++k;
    if (!front_value) resolve<I>(view, front);
    Sample back = locate(view, position(view, px, py, pz));
    resolve<I>(view, back);
    ++out.segments;
    if (composite_segment<I, K, Shade, G, Term>(m, r, halt, front, back, memo, out)) {
      if (out.terminated) return;
      end = std::min(end, round_up(k, r.lod_factor));  // dark enough: coarse from there
      halt = r.stop_or_never<Term>();
    }
    front = back;
    have_front = true;
    front_value = true;
  }
  if (end < r.k_end) out.coarse_from = end;
}

// What the level of detail's rays need of the frame's parameters, computed once per brick.
struct LodSteps {
  float lod_t;  // RenderParams::lod_transmittance()
  double coarse_step, inv_coarse_step;
  int factor;

  explicit LodSteps(const RenderParams& p)
      : lod_t(p.lod_transmittance()),
        coarse_step(p.lod_step_mm()),
        inv_coarse_step(1.0 / coarse_step),
        factor(p.lod_factor) {}
};

// One ray with the level of detail: at the fine step until its transmittance is at or below
// the switch (the bound over the shared transmittance read before it; from its start where a
// node in front found the pixel dark), then from the next shared lattice point at the coarse
// step with the coarse tables (m.coarse).
template <Interpolation I, Classification K, bool Shade, GradientEncoding G, Termination Term>
[[gnu::always_inline]] inline RayMarch lod_march(const Marcher& m, const BrickRay& r, int x, int y,
                                                 float shared_t, const LodSteps& lod,
                                                 MarchTotals& totals) {
  ScalarRay sr = scalar_ray<Term>(m, r, m.ctx.params.step_mm, shared_t);
  RayMarch ray;
  sr.switch_t = m.dark && m.dark->test(x, y) ? std::numeric_limits<float>::infinity()
                                             : lod.lod_t / shared_t;
  sr.lod_factor = lod.factor;
  // At most two passes, fine then coarse, through one call site.
  for (const Marcher* pass = &m;;) {
    march_ray<I, K, Shade, G, Term>(*pass, sr, ray);
    if (ray.coarse_from < 0 || pass == m.coarse) break;
    const BrickRay cr =
        r.on_lattice_from(ray.coarse_from / lod.factor, lod.coarse_step, lod.inv_coarse_step);
    sr = scalar_ray<Term>(m, cr, lod.coarse_step, shared_t);
    ray.coarse_from = -1;
    pass = m.coarse;
    ++totals.coarse;
  }
  return ray;
}

// The scalar marcher: every pixel of the brick's footprint whose ray owns lattice points in the
// brick and is not skipped as opaque gets its ray set up (scalar_ray) and marched (march_ray).
template <Interpolation I, Classification K, bool Shade, GradientEncoding G, Termination Term>
void march_brick(const Marcher& m, const TileImage* shared, TileImage& out, WorkCounters& wc) {
  const Camera& cam = *m.ctx.camera;
  const RenderParams& p = m.ctx.params;
  const double step = p.step_mm, inv_step = 1.0 / step;
  // Level of detail: a ray whose transmittance in front (the shared one read before it, times
  // its own so far) falls below lod_t goes on at the coarse step with the coarse tables
  // (m.coarse); lod_t is -1 when lod is off.
  const LodSteps lod(p);
  const float lod_t = m.coarse ? lod.lod_t : -1.0f;
  const Rect& rect = out.rect();
  MarchTotals totals;
  for (int y = rect.y0; y < rect.y1; ++y) {
    RgbT* out_row = out.row(y);
    // Indexed by frame x: the shared tile may start left of the frame's column 0.
    const RgbT* shared_row = shared ? shared->row(y) - shared->rect().x0 : nullptr;
    for (int x = rect.x0; x < rect.x1; ++x) {
      const BrickRay r = brick_ray(m, cam, x, y, step, inv_step);
      if (r.k_end <= r.k0) continue;
      float shared_t = 1.0f;
      if (shared_row) {
        shared_t = shared_transmittance(shared_row, x);
        if (shared_t == 0.0f && p.skip_opaque) {
          ++totals.skipped;
          continue;
        }
      }
      RayMarch ray;
      if (lod_t < 0) {
        // Without level of detail: one pass, kept apart so that its loop is the same code as
        // without the feature (measured: the shared loop below cost it 5 % of its speed).
        march_ray<I, K, Shade, G, Term>(m, scalar_ray<Term>(m, r, step, shared_t), ray);
      } else {
        ray = lod_march<I, K, Shade, G, Term>(m, r, x, y, shared_t, lod, totals);
      }
      totals.add_ray(ray);
      out_row[x - rect.x0] = {ray.cr, ray.cg, ray.cb, ray.T};
    }
  }
  totals.add_to(wc, Shade, I == Interpolation::Nearest,
               K == Classification::PostClassification);
}

// One pixel's ray with the level of detail, as march_brick marches it, for the rays the vector
// marcher leaves undecided (detail::LodRayFn).
template <Interpolation I, Classification K, bool Shade, GradientEncoding G, Termination Term>
void lod_ray(const Marcher& m, int x, int y, float shared_t, RgbT& out, MarchTotals& totals) {
  const double step = m.ctx.params.step_mm, inv_step = 1.0 / step;
  const BrickRay r = brick_ray(m, *m.ctx.camera, x, y, step, inv_step);
  if (r.k_end <= r.k0) return;
  const RayMarch ray =
      lod_march<I, K, Shade, G, Term>(m, r, x, y, shared_t, LodSteps(m.ctx.params), totals);
  totals.add_ray(ray);
  out = {ray.cr, ray.cg, ray.cb, ray.T};
}

// The instantiation of a marching function for each configuration, by policy: a brick's march
// (march_brick) or one level-of-detail ray (lod_ray).
struct BrickMarches {
  using Fn = MarchFn;
  template <Interpolation I, Classification K, bool Shade, GradientEncoding G, Termination T>
  static Fn get() {
    return &march_brick<I, K, Shade, G, T>;
  }
};
struct LodRays {
  using Fn = detail::LodRayFn;
  template <Interpolation I, Classification K, bool Shade, GradientEncoding G, Termination T>
  static Fn get() {
    return &lod_ray<I, K, Shade, G, T>;
  }
};

template <typename P, Interpolation I, Classification K, bool Shade, GradientEncoding G>
typename P::Fn pick_termination(Termination t) {
  switch (t) {
    case Termination::Off: return P::template get<I, K, Shade, G, Termination::Off>();
    case Termination::Private: return P::template get<I, K, Shade, G, Termination::Private>();
    case Termination::Combined: return P::template get<I, K, Shade, G, Termination::Combined>();
  }
  return nullptr;
}

// The gradient's encoding only matters where it is read: with shading on.
template <typename P, Interpolation I, Classification K>
typename P::Fn pick_shading(const RenderParams& p, GradientEncoding g) {
  if (!p.shading.enabled)
    return pick_termination<P, I, K, false, GradientEncoding::Float32>(p.termination);
  switch (g) {
    case GradientEncoding::Float32:
      return pick_termination<P, I, K, true, GradientEncoding::Float32>(p.termination);
    case GradientEncoding::Int16:
      return pick_termination<P, I, K, true, GradientEncoding::Int16>(p.termination);
    case GradientEncoding::Octahedral16:
      return pick_termination<P, I, K, true, GradientEncoding::Octahedral16>(p.termination);
  }
  return nullptr;
}

template <typename P, Interpolation I>
typename P::Fn pick_classification(const RenderParams& p, GradientEncoding g) {
  if (p.classification == Classification::Preintegrated)
    return pick_shading<P, I, Classification::Preintegrated>(p, g);
  return pick_shading<P, I, Classification::PostClassification>(p, g);
}

template <typename P>
typename P::Fn pick(const RenderParams& p, GradientEncoding g) {
  if (p.interpolation == Interpolation::Trilinear)
    return pick_classification<P, Interpolation::Trilinear>(p, g);
  return pick_classification<P, Interpolation::Nearest>(p, g);
}

}  // namespace

detail::LodRayFn detail::pick_lod_ray(const Marcher& m) {
  return pick<LodRays>(m.ctx.params, m.brick.gradient_encoding);
}

namespace {

// The classifier of the frame's tables for one segment length.
Classifier classifier(Classification k, const PreintegrationTable* table,
                      const PostClassificationTable* post) {
  if (k == Classification::Preintegrated) {
    SL_CHECK(table);
    const std::vector<uint8_t>& reach = table->nonzero_cell_reach();
    return {table->nonzero_cells(), table->nonzero_cell_bits(),
            reach.empty() ? nullptr : reach.data(), table->alpha_plane(), table->entries(),
            table->resolution(), float(table->resolution() - 1), nullptr};
  }
  SL_CHECK(post);
  return {nullptr, nullptr, nullptr, nullptr, post->entries(), post->resolution(),
          float(post->resolution() - 1), post};
}

// The marcher of `brick` for this frame (its view of the brick's storage and the tables).
Marcher make_marcher(const FrameContext& ctx, const Brick& brick) {
  const RenderParams& p = ctx.params;
  const VolumeInfo& info = ctx.volume->info();
  Marcher m{ctx, brick, {}, {}, {}, {}, p.opaque_transmittance(), -1};
  m.view.scalar = brick.scalar();
  SL_CHECK(brick.gradient_encoding == p.gradient);
  m.view.gradient = brick.gradient();
  m.view.gradient_codes = brick.gradient_codes.get();
  m.view.gradient_scale = brick.gradient_scale;
  m.view.sx = int(brick.storage_dims[0]);
  m.view.sy = int(brick.storage_dims[1]);
  m.view.sz = int(brick.storage_dims[2]);
  m.view.sxy = brick.storage_dims[0] * brick.storage_dims[1];
  m.view.at_border = false;
  for (int a = 0; a < 3; ++a) {
    m.view.at_border = m.view.at_border || brick.stored.lo[a] == 0 ||
                       brick.stored.hi[a] == info.dims[a] || brick.storage_dims[a] != brick.stored.extent(a);
    m.origin_shift[a] = double(brick.stored.lo[a]);
    m.inv_spacing[a] = 1.0 / info.spacing[a];
    // Samples are clamped to the volume's domain [0, n-1] (clamp-to-edge past its faces).
    m.view.lo[a] = 0.0f;
    m.view.hi[a] = float(std::min<int64_t>(brick.stored.hi[a], info.dims[a]) - 1 - brick.stored.lo[a]);
  }
  m.view.empty = p.empty_skip ? brick.empty_distance.data() : nullptr;
  m.cls = classifier(p.classification, ctx.table, ctx.post);
  const float power = p.shading.power;
  if (power == std::floor(power) && power <= 1024) m.power_int = int(power);
  m.approximate_cosine = p.shading.approximate_cosine();
  return m;
}

// Whether any ray of the rows `rows` (of the brick's footprint) would be marched against
// `shared` as it is now: the marchers' own tests (the ray meets the brick's domain for at least
// one sample, its pixel is not skipped as opaque). Bottom row first: it borders the band that
// just marched, so the scan usually stops in it.
bool marches_a_ray(const Marcher& m, const TileImage* shared, const Rect& rows) {
  const Camera& cam = *m.ctx.camera;
  const double step = m.ctx.params.step_mm, inv_step = 1.0 / step;
  for (int y = rows.y1 - 1; y >= rows.y0; --y) {
    const RgbT* shared_row = shared ? shared->row(y) - shared->rect().x0 : nullptr;
    for (int x = rows.x0; x < rows.x1; ++x) {
      const BrickRay r = brick_ray(m, cam, x, y, step, inv_step);
      if (r.k_end <= r.k0) continue;
      if (shared_row && m.ctx.params.skip_opaque && shared_transmittance(shared_row, x) == 0.0f)
        continue;
      return true;
    }
  }
  return false;
}

// Cells of the brick one segment sweeps (WorkCounters::cells_swept): the volume, in voxel
// units, of the prism of one pixel's cross-section by one step, at the brick's centre along the
// ray through the centre of the footprint `whole` (the same for every band of it). A ray reads
// the cells along its own line, so its cross-section counts at most one cell's.
double cells_per_segment(const Marcher& m, const Rect& whole) {
  const Camera& cam = *m.ctx.camera;
  const int cx = (whole.x0 + whole.x1) / 2, cy = (whole.y0 + whole.y1) / 2;
  const Ray r0 = cam.ray(cx, cy), rx = cam.ray(cx + 1, cy), ry = cam.ray(cx, cy + 1);
  const glm::dvec3 scale(m.inv_spacing[0], m.inv_spacing[1], m.inv_spacing[2]);
  const glm::dvec3 centre(0.5 * (m.brick.domain_lo[0] + m.brick.domain_hi[0]),
                          0.5 * (m.brick.domain_lo[1] + m.brick.domain_hi[1]),
                          0.5 * (m.brick.domain_lo[2] + m.brick.domain_hi[2]));  // voxels
  const glm::dvec3 c = centre / scale;  // mm
  // Where each ray crosses the plane through the centre perpendicular to the central ray.
  auto in_plane = [&](const Ray& r) {
    const double cosine = glm::dot(r.direction, r0.direction);
    const double t = cosine > 1e-12 ? glm::dot(c - r.origin, r0.direction) / cosine : 0.0;
    return r.origin + t * r.direction;
  };
  const glm::dvec3 p0 = in_plane(r0);
  const glm::dvec3 u = (in_plane(rx) - p0) * scale, v = (in_plane(ry) - p0) * scale;
  const glm::dvec3 step = r0.direction * m.ctx.params.step_mm * scale;
  const double step_cells = glm::length(step);
  const double pixel_cells =
      step_cells > 0 ? std::abs(glm::dot(glm::cross(u, v), step)) / step_cells : 0.0;
  return step_cells * std::min(1.0, pixel_cells);
}

// The brick's cells swept by the segments marched since `before`, classified and shaded.
void count_swept_cells(const Marcher& m, const Rect& whole, const WorkCounters& before,
                       WorkCounters& counters) {
  const uint64_t segments = counters.segments - before.segments;
  if (segments == 0) return;
  const double per_segment = cells_per_segment(m, whole);
  counters.cells_swept += uint64_t(std::llround(double(segments) * per_segment));
  counters.shaded_cells_swept += uint64_t(
      std::llround(double(counters.shaded_segments - before.shaded_segments) * per_segment));
}

// Marches the rows of `out` (the footprint `whole`, or a band of it) and counts the brick as
// marched if these rows marched its first ray. Both marchers run here, so they count it alike.
// Bands come top to bottom, so a band that marched decides from the rows above it: if none of
// them would be marched now, none was, since shared pixels only ever turn opaque. (Unless one
// turned opaque after its band was marched, with occlusion arriving mid-brick: the brick then
// counts twice. Only the simulator's band timing renders a brick in bands.)
void march_rows(const FrameContext& ctx, const Brick& brick, const TileImage* shared,
                TileImage& out, const Rect& whole, WorkCounters& counters,
                const PixelFlags* dark) {
  const RenderParams& p = ctx.params;
  Marcher m = make_marcher(ctx, brick);
  std::optional<Marcher> coarse;  // the same brick with the coarse step's tables
  if (p.lod != LevelOfDetail::Off) {
    coarse.emplace(m);
    coarse->cls = classifier(p.classification, ctx.coarse_table, ctx.coarse_post);
    m.coarse = &*coarse;
    m.dark = dark;
  }
  const bool reads_shared = p.reads_shared();
  if (shared && reads_shared) SL_CHECK(shared->rect().intersect(out.rect()) == out.rect());
  MarchFn march = p.marcher == MarcherChoice::Scalar ? nullptr : detail::pick_vector_march(m);
  if (!march && p.marcher == MarcherChoice::Vector)
    throw UserError(SourceLocation{"", 0, "render@marcher"},
                    std::string("the vector marcher cannot march brick ") +
                        std::to_string(brick.id) + ": " + detail::vector_march_refusal(m));
  if (!march) march = pick<BrickMarches>(p, brick.gradient_encoding);
  const WorkCounters before = counters;
  march(m, reads_shared ? shared : nullptr, out, counters);
  count_swept_cells(m, whole, before, counters);
  if (counters.rays_cast == before.rays_cast) return;
  const Rect above{whole.x0, whole.y0, whole.x1, out.rect().y0};
  if (above.empty() || !marches_a_ray(m, reads_shared ? shared : nullptr, above))
    counters.bricks_marched += 1;
}

}  // namespace

TileImage begin_brick(const FrameContext& ctx, const Brick& brick, WorkCounters& counters) {
  SL_CHECK(ctx.volume && ctx.camera);
  SL_CHECK(!brick.culled && brick.data);
  TileImage out(brick_footprint(ctx, brick));
  if (!out.rect().empty()) prefetch_brick(brick);
  counters.bricks_rendered += 1;
  counters.footprint_pixels += uint64_t(out.rect().area());
  return out;
}

TileImage render_brick(const FrameContext& ctx, const Brick& brick, const TileImage* shared,
                       WorkCounters& counters, const PixelFlags* dark) {
  TileImage out = begin_brick(ctx, brick, counters);
  if (!out.rect().empty()) march_rows(ctx, brick, shared, out, out.rect(), counters, dark);
  return out;
}

void render_brick_rows(const FrameContext& ctx, const Brick& brick, const TileImage* shared,
                       int y0, int y1, TileImage& out, WorkCounters& counters,
                       const PixelFlags* dark) {
  const Rect& r = out.rect();
  const Rect band{r.x0, std::max(y0, r.y0), r.x1, std::min(y1, r.y1)};
  if (band.empty()) return;
  TileImage rows(band);
  march_rows(ctx, brick, shared, rows, r, counters, dark);
  for (int y = band.y0; y < band.y1; ++y)
    std::copy(rows.row(y), rows.row(y) + band.width(), out.row(y));
}

}  // namespace sortlast
