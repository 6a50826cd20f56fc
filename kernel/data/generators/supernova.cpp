#include "kernel/data/generators/supernova.h"

#include <cmath>
#include <string>

#include "kernel/util/error.h"

namespace sortlast {

namespace {

// Shape constants, in units of the box edge (the field lives on the unit cube).
constexpr float kShellRadius = 0.36f;    // mean inner radius of the shell
constexpr float kShellWarp = 0.16f;      // radius deformation per unit of shape noise
constexpr float kInnerEdge = 0.012f;     // width of the Gaussian rise at the inner edge
constexpr float kBaseThickness = 0.035f; // shell thickness away from plumes
constexpr float kFingerLength = 0.09f;   // extra outward extent along plumes
// Radii outside which no shell can reach (with margin over the noise's extremes): the cheap path.
constexpr float kNoShellInside = 0.12f;
constexpr float kNoShellOutside = 0.68f;

VolumeInfo supernova_info(const Index3& dims, uint64_t seed, int octaves,
                          const std::array<double, 3>& spacing) {
  VolumeInfo info = procedural_info("supernova", dims, spacing, ScalarType::Float32,
                                    SupernovaSource::kValueMax, seed);
  if (octaves < 1 || octaves > 8)
    throw UserError(SourceLocation{"", 0, "octaves"},
                    "octaves is " + std::to_string(octaves) + "; it must be 1 to 8");
  return info;
}

}  // namespace

SupernovaSource::SupernovaSource(const Index3& dims, uint64_t seed, int octaves,
                                 const std::array<double, 3>& spacing)
    : ProceduralSource(supernova_info(dims, seed, octaves, spacing)),
      seed_(seed),
      octaves_(octaves),
      shape_noise_(splitmix64(seed * 3 + 0)),
      finger_noise_(splitmix64(seed * 3 + 1)),
      detail_noise_(splitmix64(seed * 3 + 2)) {}

float SupernovaSource::field(float px, float py, float pz) const {
  const float qx = px - 0.5f, qy = py - 0.5f, qz = pz - 0.5f;
  const float r = std::sqrt(qx * qx + qy * qy + qz * qz);
  // Ambient entropy: low inside (~0.22), lower outside (~0.05), with one gentle noise octave.
  const float low = shape_noise_.value(px * 3.0f + 40.0f, py * 3.0f + 40.0f, pz * 3.0f + 40.0f);
  const float ambient = 0.22f - 0.17f * smoothstep(0.36f, 0.48f, r) + 0.05f * low;
  if (r < kNoShellInside || r > kNoShellOutside) return ambient < 0.0f ? 0.0f : ambient;

  const float inv_r = 1.0f / r;
  const float dx = qx * inv_r, dy = qy * inv_r, dz = qz * inv_r;
  // Large lumps plus a lopsided (SASI-like) low mode make the shock clearly non-spherical.
  const float warp = shape_noise_.fbm(px * 2.2f + 8.0f, py * 2.2f + 8.0f, pz * 2.2f + 8.0f, octaves_);
  const float radius = kShellRadius + kShellWarp * warp + 0.025f * dz;
  const float t = r - radius;  // signed radial distance to the inner edge
  float f = 0.0f;              // shell profile, 1 at the inner edge
  if (t < 0.0f) {
    if (t > -4.0f * kInnerEdge) {
      const float u = t / kInnerEdge;
      f = std::exp(-u * u);
    }
  } else {
    // Plumes: noise sampled on spheres that grow with r, so fingers run outwards and split.
    const float scale = 3.0f + 5.0f * r;
    const float fn = finger_noise_.fbm(dx * scale + 16.0f, dy * scale + 16.0f,
                                       dz * scale + 16.0f, 2);
    const float thickness = kBaseThickness + kFingerLength * smoothstep(0.0f, 0.3f, fn);
    if (t < thickness) {
      const float s = t / thickness;
      f = (1.0f - 0.45f * s) * (1.0f - smoothstep(0.6f, 1.0f, s));
    }
  }
  float v = ambient;
  if (f > 0.0f) {
    const float detail =
        detail_noise_.fbm(px * 14.0f + 4.0f, py * 14.0f + 4.0f, pz * 14.0f + 4.0f, octaves_);
    float k = 0.5f + 1.2f * detail;
    k = k < 0.0f ? 0.0f : (k > 1.0f ? 1.0f : k);
    v += f * (0.55f + 0.95f * k);
  }
  return v < 0.0f ? 0.0f : (v > float(kValueMax) ? float(kValueMax) : v);
}

void SupernovaSource::generate_row(int64_t y, int64_t z, int64_t x0, int64_t x1,
                                   float* out) const {
  const float py = unit(1, y), pz = unit(2, z);
  for (int64_t x = x0; x < x1; ++x) *out++ = field(unit(0, x), py, pz);
}

float SupernovaSource::value_at(const Index3& p) const {
  SL_CHECK(info_.voxel_box().contains(p));
  return field(unit(0, p[0]), unit(1, p[1]), unit(2, p[2]));
}

}  // namespace sortlast
