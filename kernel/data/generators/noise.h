// Seeded lattice value noise for the procedural volumes.
//
// Why value noise with permutation tables: a voxel's value must depend only on its global index
// and the seed (so bricks generated alone match the whole volume, on any thread), and it must be
// cheap (an 864^3 volume is 645 M voxels). Hashing a lattice point is three lookups in a
// 512-entry permutation table, so no per-voxel RNG seeding is needed; the tables are built once
// per seed and only read afterwards (thread-safe).
//
// Noise is evaluated in "lattice units": integer coordinates are lattice points, the lattice
// repeats every 256 units. Arguments must be >= 0 (callers add offsets), which lets floor be a
// plain integer conversion.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

namespace sortlast {

// SplitMix64: turns consecutive seeds into well-spread 64-bit values.
inline uint64_t splitmix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// A uniform value in [0, 1) from a voxel index and a seed (for per-voxel speckle).
inline float hash01(int64_t x, int64_t y, int64_t z, uint64_t seed) {
  uint64_t h = splitmix64(seed ^ (uint64_t(x) * 0x8CB92BA72F3D8DD7ull) ^
                          (uint64_t(y) * 0xD6E8FEB86659FD93ull) ^ (uint64_t(z) * 0xA0761D6478BD642Full));
  return float(h >> 40) * (1.0f / 16777216.0f);
}

class LatticeNoise {
 public:
  static constexpr int kSize = 256;

  explicit LatticeNoise(uint64_t seed);

  // Value noise in [-1, 1] at (x, y, z) >= 0, trilinear between lattice values with quintic
  // fade weights (C2: no visible lattice creases in gradients or shading).
  float value(float x, float y, float z) const {
    const int ix = int(x), iy = int(y), iz = int(z);
    const float fx = x - float(ix), fy = y - float(iy), fz = z - float(iz);
    const int x0 = ix & (kSize - 1), y0 = iy & (kSize - 1), z0 = iz & (kSize - 1);
    const int x1 = (x0 + 1) & (kSize - 1), y1 = (y0 + 1) & (kSize - 1), z1 = (z0 + 1) & (kSize - 1);
    const int a = perm_[x0], b = perm_[x1];
    const int aa = perm_[a + y0], ab = perm_[a + y1], ba = perm_[b + y0], bb = perm_[b + y1];
    const float u = fade(fx), v = fade(fy), w = fade(fz);
    const float c000 = values_[perm_[aa + z0]], c100 = values_[perm_[ba + z0]];
    const float c010 = values_[perm_[ab + z0]], c110 = values_[perm_[bb + z0]];
    const float c001 = values_[perm_[aa + z1]], c101 = values_[perm_[ba + z1]];
    const float c011 = values_[perm_[ab + z1]], c111 = values_[perm_[bb + z1]];
    const float x00 = c000 + u * (c100 - c000), x10 = c010 + u * (c110 - c010);
    const float x01 = c001 + u * (c101 - c001), x11 = c011 + u * (c111 - c011);
    const float y0v = x00 + v * (x10 - x00), y1v = x01 + v * (x11 - x01);
    return y0v + w * (y1v - y0v);
  }

  // Fractal sum of `octaves` octaves (frequency x2, amplitude x0.5 each), normalised so the
  // result stays in [-1, 1]. Each octave is shifted so octaves do not share lattice points.
  float fbm(float x, float y, float z, int octaves) const {
    float sum = 0.0f, amp = 1.0f, norm = 0.0f;
    for (int o = 0; o < octaves; ++o) {
      const float shift = 17.0f * float(o) + 0.37f;
      sum += amp * value(x + shift, y + shift * 1.3f, z + shift * 0.7f);
      norm += amp;
      amp *= 0.5f;
      x *= 2.0f;
      y *= 2.0f;
      z *= 2.0f;
    }
    return sum / norm;
  }

 private:
  static float fade(float t) { return t * t * t * (t * (t * 6.0f - 15.0f) + 10.0f); }

  std::array<uint16_t, 2 * kSize + 1> perm_{};  // a permutation of 0..255, repeated
  std::array<float, kSize> values_{};           // lattice values in [-1, 1]
};

inline float smoothstep(float e0, float e1, float x) {
  float t = (x - e0) / (e1 - e0);
  t = t < 0.0f ? 0.0f : (t > 1.0f ? 1.0f : t);
  return t * t * (3.0f - 2.0f * t);
}

}  // namespace sortlast
