// "beetle": a procedural stand-in for the stag beetle CT scan (Lucanus cervus, TU Wien /
// Groeller et al., 832x832x494 uint16 with 12-bit values, often resampled to 512^3; a classic
// test of thin, self-occluding structures with much empty space).
//
// What it imitates: an elongated body along +y (head and the stag's antler-like mandibles at
// +y, back at +z) made of thin carapace shells (elytra over an inner abdomen shell, with the
// elytral seam as a gap along the midline, pronotum, head), six thin three-segment legs below
// and sideways (front legs forward, hind legs backward), elbowed antennae with clubs; low-density
// soft tissue inside the shells; cuticle density varied by noise; background 0 with mild
// per-voxel speckle like CT noise.
// Where it differs from the original: built from ellipsoids and capsules, so it is smoother and
// more regular than the scan (no hairs, no tarsal claws, no scan artefacts); the field is defined
// over the unit cube, so it fills the box at any (any three) sizes; the seed perturbs the leg
// and antenna joints slightly and changes the noise.
//
// Values: uint16 data, integers 0..4095 (12 bits); value_min/max report 0 and 4095 and the
// default window is [0, 4095]. Cuticle ~1900..3600, soft tissue ~300..700, background 0..40.
//
// Occupancy (`fill`): the body plan spans about 0.85 of the box along x (legs) and 0.88 along y
// (mandible tips to hind tarsi), but only ~0.45 along z (tarsi to the back), so its height is
// what leaves the volume empty. `fill` (a fraction of the z edge, in (0, max_fill()]) stretches
// the insect along z about the middle of its height so that it spans that fraction; x and y are
// unchanged. The real scan, 832x832x494, resampled to a 512^3 grid of cubic voxels stretches the
// insect's height by 832/494 = 1.68 against its length. Without fill the field is today's, bit
// for bit; with it, every part (and the noise) is evaluated at the unstretched height, so shells
// facing +-z thicken with the stretch, as a scan's would.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <vector>

#include "kernel/data/generators/noise.h"
#include "kernel/data/generators/procedural.h"

namespace sortlast {

class BeetleSource final : public ProceduralSource {
 public:
  static constexpr double kValueMax = 4095.0;
  static constexpr int64_t kDefaultSize = 512;

  // fill: the fraction of the z edge the insect spans (see above); nullopt keeps the body plan's
  // own height. Must lie in (0, max_fill(seed)] (checked: an internal error otherwise; callers
  // check first and report the user's value).
  BeetleSource(const Index3& dims, uint64_t seed, const std::array<double, 3>& spacing = {1, 1, 1},
               std::optional<double> fill = std::nullopt);

  // The body plan's height (fraction of the z edge, about 0.45) for a seed, and the largest
  // fill that keeps the stretched insect inside the box (about 0.79).
  static double natural_fill(uint64_t seed);
  static double max_fill(uint64_t seed);

  void generate_row(int64_t y, int64_t z, int64_t x0, int64_t x1, float* out) const override;
  float value_at(const Index3& p) const;  // data units (an integer)
  uint64_t seed() const { return seed_; }

  // One building block, in unit-cube coordinates.
  struct Part {
    bool ellipsoid = false;          // ellipsoid shell (else a capsule: leg, antenna, mandible)
    std::array<float, 3> a{}, b{};   // ellipsoid: centre a, radii b; capsule: end points
    float radius = 0;                // capsule radius
    float shell = 0;                 // ellipsoid: carapace thickness
    bool seam = false;               // gap along x = 0.5 on the upper side (elytra)
    bool tissue = true;              // ellipsoid: soft tissue inside (the elytra cover air)
    std::array<float, 3> lo{}, hi{};  // bounding box, with margin
  };

 private:
  float value(float px, float py, float pz, int64_t ix, int64_t iy, int64_t iz,
              const std::vector<int>& parts) const;

  uint64_t seed_;
  float edge_;  // anti-aliasing width: one voxel, in unit coordinates
  // z of the world -> z of the body plan: z_body = z_centre_ + (z - z_centre_) * z_shrink_;
  // stretched_ false (no fill given) leaves z untouched, so the default field is unchanged.
  bool stretched_ = false;
  float z_centre_ = 0.5f;
  float z_shrink_ = 1.0f;
  LatticeNoise noise_;
  std::vector<Part> parts_;
};

}  // namespace sortlast
