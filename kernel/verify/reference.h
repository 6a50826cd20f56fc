// The reference solver (docs/numerics.md, "Reference solver"): the emission-absorption integral
// along every pixel's ray in double precision, to measure the error of the fast kernel. It is slow
// on purpose and shares no code with the ray caster's sample loop.
//
// The field is the trilinear interpolant of the window-normalised voxels (the values the bricks
// hold), over the domain [0, n-1] voxels per axis; the gradient is the trilinear interpolant of
// the same central differences the bricks precompute. Along each ray the domain is split at
// every cell face, so each piece sees one trilinear cell, where the scalar is a cubic in the ray
// parameter; each piece is split again where that cubic turns (its extrema) or crosses a
// transfer-function knot, so that colour and extinction are smooth on every sub-piece (cells and
// pieces where the function is exactly transparent are left out: skip_transparent). Each is
// integrated by the midpoint rule with sub-steps of at most `step_voxels` (of the smallest
// spacing): per sub-step
// of length h at scalar s, alpha = -expm1(-tau(s) h), colour c(s) alpha, shaded with the gradient
// there (two-sided Blinn-Phong with a headlight, as the kernel), composited front to back with
// the transmittance carried in double. The midpoint rule is exact for a constant field and
// second order otherwise; `converged` halves the step to show how far the result still moves.
#pragma once

#include <memory>

#include "kernel/render/camera.h"
#include "kernel/render/image.h"
#include "kernel/render/raycaster.h"
#include "kernel/render/transfer_function.h"
#include "kernel/render/volume.h"

namespace sortlast {

struct ReferenceOptions {
  double step_voxels = 1.0 / 64;  // largest sub-step, in voxels of the smallest spacing, > 0
  ShadingParams shading;          // the kernel's shading (shading.enabled = false: unshaded)
  int threads = 1;                // image rows are shared among threads
  // Leave out the cells whose corner values, and the pieces whose ends, lie where the transfer
  // function is exactly transparent: every sample there would add nothing, so the image is the
  // same to the bit (test_reference.cpp checks it against false, which samples everything).
  bool skip_transparent = true;
};

// One pixel of the reference, in double: premultiplied r, g, b and the transmittance t.
struct ReferencePixel {
  double r = 0, g = 0, b = 0, t = 1;
};

// The field (16 bytes per voxel, built once) and the integrator; `tf` is bound to the source's
// window. Thread-safe to call concurrently. UserError for a step <= 0 or not finite.
class ReferenceSolver {
 public:
  ReferenceSolver(const VolumeSource& source, TransferFunction tf, const ReferenceOptions& options);
  ~ReferenceSolver();
  ReferenceSolver(const ReferenceSolver&) = delete;
  ReferenceSolver& operator=(const ReferenceSolver&) = delete;

  ReferencePixel pixel(const Camera& camera, int x, int y) const;
  FloatImage render(const Camera& camera) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Renders the reference image (premultiplied colour and transmittance, as the kernel's frames).
// `tf` is bound to the source's window here. Memory: 16 bytes per voxel (scalar and gradient)
// for the call. UserError for a step <= 0 or not finite.
FloatImage render_reference(const VolumeSource& source, TransferFunction tf, const Camera& camera,
                            const ReferenceOptions& options = {});

// The reference at `options` and at half its step; returns the first and sets `change` to their
// largest channel difference (the convergence the reference can claim).
FloatImage render_reference_checked(const VolumeSource& source, const TransferFunction& tf,
                                    const Camera& camera, const ReferenceOptions& options,
                                    double& change);

}  // namespace sortlast
