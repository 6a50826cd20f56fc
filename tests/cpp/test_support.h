// Shared helpers for the kernel tests: small analytic volumes and render set-ups.
#pragma once

#include <cmath>
#include <memory>
#include <vector>

#include "kernel/render/renderer.h"
#include "kernel/render/volume.h"

namespace sortlast::test {

// A smooth, non-trivial field in [0, 1]: sums of sines, with structure at several scales.
inline std::unique_ptr<Volume> smooth_volume(Index3 dims, std::array<double, 3> spacing) {
  std::vector<float> v(size_t(dims[0] * dims[1] * dims[2]));
  size_t i = 0;
  for (int64_t z = 0; z < dims[2]; ++z)
    for (int64_t y = 0; y < dims[1]; ++y)
      for (int64_t x = 0; x < dims[0]; ++x) {
        const double fx = double(x) / double(dims[0]), fy = double(y) / double(dims[1]),
                     fz = double(z) / double(dims[2]);
        const double r = std::sqrt((fx - 0.5) * (fx - 0.5) + (fy - 0.5) * (fy - 0.5) +
                                   (fz - 0.5) * (fz - 0.5));
        double s = 0.55 - 0.8 * r + 0.12 * std::sin(11 * fx + 3 * fz) * std::cos(9 * fy) +
                   0.05 * std::sin(31 * fz + 7 * fx);
        v[i++] = float(std::clamp(s, 0.0, 1.0));
      }
  const ValueWindow w{0.0, 1.0};
  return Volume::from_floats(dims, spacing, std::move(v), &w);
}

// Transparent below 0.30, rising to opacity 0.9 per mm at 0.45: a smooth volume's core goes
// opaque within a few samples, so pixels in front turn opaque and nodes behind can skip them.
inline TransferFunction dense_core_tf() {
  return TransferFunction({{0.30, 0.9f, 0.6f, 0.3f, 0.0f}, {0.45, 1.0f, 0.9f, 0.8f, 0.9f}}, 1.0);
}

// Two transparent shells and a denser core, over values in [0, 1].
inline TransferFunction shells_tf(float core_opacity = 0.6f) {
  return TransferFunction({{0.20, 0.2f, 0.4f, 1.0f, 0.0f},
                           {0.25, 0.2f, 0.4f, 1.0f, 0.10f},
                           {0.30, 0.2f, 0.4f, 1.0f, 0.0f},
                           {0.38, 0.9f, 0.5f, 0.2f, 0.0f},
                           {0.42, 0.9f, 0.5f, 0.2f, 0.25f},
                           {0.46, 0.9f, 0.5f, 0.2f, 0.0f},
                           {0.50, 1.0f, 1.0f, 0.9f, 0.0f},
                           {0.60, 1.0f, 1.0f, 0.9f, core_opacity}},
                          1.0);
}

inline RendererOptions reference_options(double step_mm, int brick_size) {
  RendererOptions o;
  o.params.step_mm = step_mm;
  o.params.termination = Termination::Off;
  o.params.skip_opaque = false;
  o.brick_size = brick_size;
  return o;
}

}  // namespace sortlast::test
