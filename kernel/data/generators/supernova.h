// "supernova": a procedural stand-in for the entropy field of John Blondin's core-collapse
// supernova simulation (time step 1354, 864^3 float32; used by the sort-last papers as a
// dense, deep, transparent scene).
//
// What it imitates: a turbulent, roughly spherical shocked shell (inner radius ~0.30..0.40 of
// the box edge, outer ~0.34..0.5, deformed by multi-octave noise and a lopsided low mode) whose
// entropy peaks just behind its sharp inner edge and decays outwards; Rayleigh-Taylor-like
// plumes/fingers (the shell's outer extent grows along directions picked by noise sampled on
// spheres whose scale grows with r, so fingers run outwards and split); fine turbulence modulating
// the shell; low-entropy, transparent-looking interior and exterior with gentle large-scale
// variation. A transfer function with several transparent isosurfaces (e.g. at 0.5, 0.8, 1.1,
// 1.4) yields nested wrinkled layers, i.e. many samples per ray and deep compositing.
// Where it differs from the original: it is noise, not hydrodynamics (no SASI spiral mode, no
// physically consistent velocity/density); the value statistics are only roughly alike; the
// field is defined over the unit cube, so any size (any three sizes) shows the same object.
//
// Values: float32 "entropy units" in [0, 1.6] (value_min/max report these bounds, the default
// window is [0, 1.6]). Interior ~0.1..0.3, exterior ~0.02..0.1, shell 0.5..1.6.
// Cost: two or three fbm evaluations per voxel near the shell, one noise octave elsewhere;
// about 35-45 MB/s of float32 per core at 4 octaves (-O3), see README.md.
#pragma once

#include <array>
#include <cstdint>

#include "kernel/data/generators/noise.h"
#include "kernel/data/generators/procedural.h"

namespace sortlast {

class SupernovaSource final : public ProceduralSource {
 public:
  static constexpr double kValueMax = 1.6;   // entropy units
  static constexpr int64_t kDefaultSize = 864;

  // dims >= 1 each; octaves in 1..8 (detail of the turbulence; 4 is the reference setting);
  // spacing in mm (default 1).
  SupernovaSource(const Index3& dims, uint64_t seed, int octaves = 4,
                  const std::array<double, 3>& spacing = {1, 1, 1});

  void generate_row(int64_t y, int64_t z, int64_t x0, int64_t x1, float* out) const override;
  float value_at(const Index3& p) const;  // data units
  uint64_t seed() const { return seed_; }
  int octaves() const { return octaves_; }

 private:
  float field(float px, float py, float pz) const;

  uint64_t seed_;
  int octaves_;
  LatticeNoise shape_noise_;   // shell deformation
  LatticeNoise finger_noise_;  // plumes, evaluated on the unit sphere
  LatticeNoise detail_noise_;  // small-scale turbulence inside the shell
};

}  // namespace sortlast
