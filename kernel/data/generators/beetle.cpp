#include "kernel/data/generators/beetle.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "kernel/util/error.h"

namespace sortlast {

namespace {

using V3 = std::array<float, 3>;

constexpr float kCuticle = 2750.0f;      // mean carapace density (12-bit units)
constexpr float kCuticleNoise = 850.0f;  // its variation
constexpr float kTissue = 480.0f;        // soft tissue inside the shells

BeetleSource::Part ellipsoid(V3 c, V3 r, float shell, bool seam = false, bool tissue = true) {
  BeetleSource::Part p;
  p.ellipsoid = true;
  p.a = c;
  p.b = r;
  p.shell = shell;
  p.seam = seam;
  p.tissue = tissue;
  for (int i = 0; i < 3; ++i) {
    p.lo[i] = c[i] - r[i] - 0.01f;
    p.hi[i] = c[i] + r[i] + 0.01f;
  }
  return p;
}

BeetleSource::Part capsule(V3 a, V3 b, float radius) {
  BeetleSource::Part p;
  p.a = a;
  p.b = b;
  p.radius = radius;
  for (int i = 0; i < 3; ++i) {
    p.lo[i] = std::min(a[i], b[i]) - radius - 0.01f;
    p.hi[i] = std::max(a[i], b[i]) + radius + 0.01f;
  }
  return p;
}

// The body plan. `jitter` yields small seeded offsets so that seeds differ in pose.
std::vector<BeetleSource::Part> build_parts(uint64_t seed) {
  uint64_t state = splitmix64(seed ^ 0xBEE71Eull);
  auto jitter = [&state](float amount) {
    state = splitmix64(state);
    return amount * (float(double(state >> 11) / 9007199254740992.0) * 2.0f - 1.0f);
  };
  auto joint = [&jitter](V3 p) { return V3{p[0] + jitter(0.012f), p[1] + jitter(0.012f), p[2] + jitter(0.008f)}; };
  std::vector<BeetleSource::Part> parts;
  // Carapace: elytra over an inner abdomen shell (a gap between them), pronotum, head.
  parts.push_back(ellipsoid({0.5f, 0.36f, 0.52f}, {0.16f, 0.24f, 0.10f}, 0.007f, true, false));
  parts.push_back(ellipsoid({0.5f, 0.36f, 0.49f}, {0.135f, 0.215f, 0.07f}, 0.005f));
  parts.push_back(ellipsoid({0.5f, 0.65f, 0.52f}, {0.15f, 0.085f, 0.08f}, 0.007f));
  parts.push_back(ellipsoid({0.5f, 0.77f, 0.51f}, {0.11f, 0.055f, 0.055f}, 0.006f));
  for (int side = -1; side <= 1; side += 2) {
    const float s = float(side);
    auto X = [s](float dx) { return 0.5f + s * dx; };
    // Mandibles: the stag's antlers, curving in at the tips, with an inner tooth.
    const V3 m0{X(0.06f), 0.80f, 0.51f}, m1 = joint({X(0.14f), 0.88f, 0.53f}),
             m2 = joint({X(0.13f), 0.95f, 0.55f}), m3 = joint({X(0.06f), 0.985f, 0.55f});
    parts.push_back(capsule(m0, m1, 0.019f));
    parts.push_back(capsule(m1, m2, 0.014f));
    parts.push_back(capsule(m2, m3, 0.008f));
    parts.push_back(capsule({m1[0] + (m2[0] - m1[0]) * 0.5f, 0.915f, 0.54f},
                            {X(0.08f), 0.925f, 0.54f}, 0.006f));
    // Antennae: scape, elbow, funicle, club.
    const V3 a0{X(0.08f), 0.80f, 0.53f}, a1 = joint({X(0.17f), 0.83f, 0.56f}),
             a2 = joint({X(0.20f), 0.89f, 0.55f}), a3 = joint({X(0.21f), 0.915f, 0.55f});
    parts.push_back(capsule(a0, a1, 0.004f));
    parts.push_back(capsule(a1, a2, 0.0035f));
    parts.push_back(capsule(a2, a3, 0.008f));
    // Legs: coxa under the body, femur, tibia, tarsus (front forward, middle out, hind back).
    const std::array<std::array<V3, 4>, 3> legs = {{
        {{{X(0.07f), 0.66f, 0.44f}, {X(0.22f), 0.74f, 0.40f}, {X(0.30f), 0.85f, 0.26f}, {X(0.31f), 0.93f, 0.20f}}},
        {{{X(0.08f), 0.52f, 0.43f}, {X(0.26f), 0.55f, 0.40f}, {X(0.37f), 0.50f, 0.24f}, {X(0.42f), 0.44f, 0.18f}}},
        {{{X(0.08f), 0.40f, 0.43f}, {X(0.24f), 0.34f, 0.40f}, {X(0.33f), 0.20f, 0.24f}, {X(0.36f), 0.11f, 0.18f}}},
    }};
    for (const auto& leg : legs) {
      const V3 j1 = joint(leg[1]), j2 = joint(leg[2]), j3 = joint(leg[3]);
      parts.push_back(capsule(leg[0], j1, 0.013f));
      parts.push_back(capsule(j1, j2, 0.009f));
      // The tarsus as three beads of shrinking radius: fine detail for a renderer to resolve.
      for (int k = 0; k < 3; ++k) {
        const float t0 = float(k) / 3.0f, t1 = float(k + 1) / 3.0f;
        const V3 p0{j2[0] + (j3[0] - j2[0]) * t0, j2[1] + (j3[1] - j2[1]) * t0, j2[2] + (j3[2] - j2[2]) * t0};
        const V3 p1{j2[0] + (j3[0] - j2[0]) * t1, j2[1] + (j3[1] - j2[1]) * t1, j2[2] + (j3[2] - j2[2]) * t1};
        parts.push_back(capsule(p0, p1, 0.0055f - 0.001f * float(k)));
      }
    }
  }
  return parts;
}

float clamp01(float v) { return v < 0.0f ? 0.0f : (v > 1.0f ? 1.0f : v); }

// The z range [lo, hi] the parts cover (surfaces, without the bounding boxes' margins).
std::array<double, 2> z_extent(const std::vector<BeetleSource::Part>& parts) {
  double lo = 1.0, hi = 0.0;
  for (const BeetleSource::Part& p : parts) {
    const double a = p.ellipsoid ? p.a[2] - p.b[2] : std::min(p.a[2], p.b[2]) - p.radius;
    const double b = p.ellipsoid ? p.a[2] + p.b[2] : std::max(p.a[2], p.b[2]) + p.radius;
    lo = std::min(lo, a);
    hi = std::max(hi, b);
  }
  return {lo, hi};
}

}  // namespace

double BeetleSource::natural_fill(uint64_t seed) {
  const std::array<double, 2> z = z_extent(build_parts(seed));
  return z[1] - z[0];
}

double BeetleSource::max_fill(uint64_t seed) {
  const std::array<double, 2> z = z_extent(build_parts(seed));
  const double centre = 0.5 * (z[0] + z[1]);
  return 2.0 * std::min(centre, 1.0 - centre);
}

BeetleSource::BeetleSource(const Index3& dims, uint64_t seed, const std::array<double, 3>& spacing,
                           std::optional<double> fill)
    : ProceduralSource(procedural_info("beetle", dims, spacing, ScalarType::UInt16, kValueMax, seed)),
      seed_(seed),
      noise_(splitmix64(seed * 7 + 3)),
      parts_(build_parts(seed)) {
  const int64_t n = std::max(dims[0], std::max(dims[1], dims[2]));
  edge_ = n > 1 ? float(1.0 / double(n - 1)) : 1.0f;
  if (fill) {
    SL_CHECK(*fill > 0.0 && *fill <= max_fill(seed));
    const std::array<double, 2> z = z_extent(parts_);
    stretched_ = true;
    z_centre_ = float(0.5 * (z[0] + z[1]));
    z_shrink_ = float((z[1] - z[0]) / *fill);
  }
}

float BeetleSource::value(float px, float py, float pz, int64_t ix, int64_t iy, int64_t iz,
                          const std::vector<int>& parts) const {
  float cover = 0.0f;   // carapace/leg coverage in [0, 1]
  float inside = 0.0f;  // soft-tissue coverage in [0, 1]
  for (int i : parts) {
    const Part& p = parts_[size_t(i)];
    if (px < p.lo[0] || px > p.hi[0]) continue;
    if (p.ellipsoid) {
      const float qx = (px - p.a[0]) / p.b[0], qy = (py - p.a[1]) / p.b[1],
                  qz = (pz - p.a[2]) / p.b[2];
      const float k0 = std::sqrt(qx * qx + qy * qy + qz * qz);
      const float rx = qx / p.b[0], ry = qy / p.b[1], rz = qz / p.b[2];
      const float k1 = std::sqrt(rx * rx + ry * ry + rz * rz);
      // Approximate signed distance to the surface (exact on the axes, good near the surface).
      const float d = k1 > 0.0f ? k0 * (k0 - 1.0f) / k1 : -p.b[0];
      const float half = 0.5f * p.shell;
      float c = clamp01(0.5f - (std::fabs(d + half) - half) / edge_);
      if (p.seam && pz > p.a[2]) c *= smoothstep(0.002f, 0.006f, std::fabs(px - 0.5f));
      cover = std::max(cover, c);
      if (p.tissue) inside = std::max(inside, clamp01(0.5f - (d + p.shell + 0.004f) / edge_));
    } else {
      const float bax = p.b[0] - p.a[0], bay = p.b[1] - p.a[1], baz = p.b[2] - p.a[2];
      const float pax = px - p.a[0], pay = py - p.a[1], paz = pz - p.a[2];
      const float h = clamp01((pax * bax + pay * bay + paz * baz) / (bax * bax + bay * bay + baz * baz));
      const float dx = pax - h * bax, dy = pay - h * bay, dz = paz - h * baz;
      const float d = std::sqrt(dx * dx + dy * dy + dz * dz) - p.radius;
      cover = std::max(cover, clamp01(0.5f - d / edge_));
    }
  }
  // CT-like speckle everywhere, mostly zero in the background.
  const float u = hash01(ix, iy, iz, seed_);
  float v = u > 0.6f ? (u - 0.6f) * 100.0f : 0.0f;
  if (inside > 0.0f) {
    const float tissue = kTissue * (1.0f + 0.45f * noise_.value(px * 24.0f + 3.0f, py * 24.0f + 3.0f, pz * 24.0f + 3.0f));
    v = std::max(v, inside * tissue);
  }
  if (cover > 0.0f) {
    const float density = kCuticle + kCuticleNoise * 2.0f *
                                         noise_.fbm(px * 30.0f + 7.0f, py * 30.0f + 7.0f, pz * 30.0f + 7.0f, 2);
    v = std::max(v, cover * density + (1.0f - cover) * v);
  }
  v += (u - 0.5f) * 40.0f * (cover > 0.0f || inside > 0.0f ? 1.0f : 0.0f);
  v = std::round(v);
  return v < 0.0f ? 0.0f : (v > float(kValueMax) ? float(kValueMax) : v);
}

void BeetleSource::generate_row(int64_t y, int64_t z, int64_t x0, int64_t x1, float* out) const {
  const float py = unit(1, y);
  const float pz = stretched_ ? z_centre_ + (unit(2, z) - z_centre_) * z_shrink_ : unit(2, z);
  // Only the parts whose bounding box meets this row are tested per voxel.
  thread_local std::vector<int> parts;
  parts.clear();
  for (size_t i = 0; i < parts_.size(); ++i) {
    const Part& p = parts_[i];
    if (py >= p.lo[1] && py <= p.hi[1] && pz >= p.lo[2] && pz <= p.hi[2]) parts.push_back(int(i));
  }
  for (int64_t x = x0; x < x1; ++x) *out++ = value(unit(0, x), py, pz, x, y, z, parts);
}

float BeetleSource::value_at(const Index3& p) const {
  SL_CHECK(info_.voxel_box().contains(p));
  float v = 0.0f;
  generate_row(p[1], p[2], p[0], p[0] + 1, &v);
  return v;
}

}  // namespace sortlast
