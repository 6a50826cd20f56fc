// The ray caster: renders one brick into a private buffer (docs/design.md, "Rendering semantics").
//
// For every pixel of the brick's screen footprint: a ray/box test against the brick's domain;
// the node's shared buffer is read first and an exactly opaque pixel (T == 0) is skipped; the ray
// then marches the global lattice t_k = k * step (mm from the ray origin), owning the segments
// [t_k, t_k + step) whose front sample lies in its interval [t_in, t_out); each segment is
// classified by the pre-integration table (or, for comparison, the front sample alone by the
// post-classification table), shaded only when its opacity is non-zero, and composited front to
// back into the private buffer. A ray stops when the pixel is opaque (see Termination).
#pragma once

#include <string>

#include "kernel/render/brick.h"
#include "kernel/render/camera.h"
#include "kernel/render/image.h"
#include "kernel/render/preintegration.h"
#include "kernel/render/work_counters.h"

namespace sortlast {

enum class Interpolation { Trilinear, Nearest };
enum class Classification { Preintegrated, PostClassification };
// When a ray stops because its pixel is opaque (transmittance <= 1 - threshold):
//  Off      never (the reference; no snapping anywhere);
//  Private  when the brick's own accumulated opacity reaches the threshold. The image is then
//           bit-identical for any thread count and schedule (default);
//  Combined when shared (as read before the ray) and private opacity together reach it, as in
//           the paper: faster, but the image depends on the schedule by up to 1 - threshold.
enum class Termination { Off, Private, Combined };
// Which marcher marches a brick's rays (render@marcher). Both march the same lattice, own the
// same segments and count the same work; their images agree as march_avx512.cpp's header states.
//  Auto    the AVX-512 marcher where it applies (a CPU with AVX-512; with the level of detail
//          it hands the rays that go coarse to the scalar marcher), the scalar one elsewhere
//          (default);
//  Scalar  the scalar marcher always;
//  Vector  the AVX-512 marcher always: a UserError (field render@marcher) where it cannot run,
//          never a silent fallback.
enum class MarcherChoice { Auto, Scalar, Vector };
// Occlusion-driven level of detail (render@lod, docs/numerics.md "Level of detail"):
//  Off            every ray marches at the step (default);
//  Transmittance  once a ray's transmittance in front (the shared buffer's, read before the
//                 ray, times its own so far) is below RenderParams::lod_transmittance(), it
//                 marches on to the next point of the coarse lattice (lod_factor times the
//                 step) and from there coarse segments with tables for that length. The 8-bit
//                 image then differs from Off's by at most lod_levels per channel; as the
//                 choice depends on the shared buffer when a ray starts, the image may differ
//                 between thread counts and schedules, within that bound.
enum class LevelOfDetail { Off, Transmittance };
// How the AVX-512 marcher normalises the gradient for the shading's cosine c = |g.l| / |g|
// (shading@normalisation, docs/numerics.md "The shading's cosine"):
//  Auto   an approximate reciprocal square root refined by one Newton step, where the error it
//         can add to a pixel is provably below 0.05/255 (ShadingParams::approximate_cosine);
//         the exact quotient elsewhere (default);
//  Exact  a square root and a division always, as the scalar marcher computes it.
enum class Normalisation { Auto, Exact };

std::string to_string(Interpolation v);
std::string to_string(Classification v);
std::string to_string(Termination v);
std::string to_string(MarcherChoice v);
std::string to_string(LevelOfDetail v);
std::string to_string(Normalisation v);

// Whether this build has the AVX-512 marcher and this CPU can run it.
bool vector_marcher_available();

// Blinn-Phong with a white headlight (light and half vector along -ray): two-sided,
// C' = (ambient + diffuse * |n.l|) * C + specular * |n.l|^power * alpha; unshaded where the
// gradient vanishes.
struct ShadingParams {
  bool enabled = true;
  float ambient = 0.2f, diffuse = 0.7f, specular = 0.2f, power = 20.0f;
  Normalisation normalisation = Normalisation::Auto;
  float max_gain() const;  // largest factor shading can put on a segment's opacity
  // Whether the AVX-512 marcher takes the approximate cosine: Auto, shading on, and
  // cosine_error_bound() <= kCosineErrorBudget.
  bool approximate_cosine() const;
  // The most the approximate cosine can move a composited pixel's channel (absolute, the image's
  // [0, 1] units): kApproximateCosineError * (diffuse + power * specular * (1 + power * error)).
  double cosine_error_bound() const;
};

// Relative error of the approximate cosine against the exact one (rsqrt14's 2^-14, squared by
// the Newton step, plus four float roundings: below 2^-22; twice that, for a margin).
inline constexpr double kApproximateCosineError = 0x1p-21;
// What the approximate cosine may add to a pixel: the default opacity threshold culls up to
// 0.45/255 (default_opacity_threshold), so 0.05/255 keeps the sum below the 8-bit half step.
inline constexpr double kCosineErrorBudget = 0.05 / 255.0;

struct RenderParams {
  double step_mm = 0.5;  // ray step Delta in mm
  Interpolation interpolation = Interpolation::Trilinear;
  Classification classification = Classification::Preintegrated;
  int table_size = 256;
  ShadingParams shading;
  bool shading_skip = true;  // no gradient or shading for zero-opacity segments
  bool empty_skip = true;    // skip segments in exactly transparent macrocells of a brick
  bool skip_opaque = true;   // skip rays whose pixel is already opaque in the shared buffer
  Termination termination = Termination::Private;
  MarcherChoice marcher = MarcherChoice::Auto;
  // How bricks store the gradient (render@gradient, brick.h): the Renderer builds its bricks
  // with it. Both marchers read every encoding.
  GradientEncoding gradient = GradientEncoding::Float32;
  // Opacity at which a pixel counts as opaque; 0 means the default: the largest threshold whose
  // culled light stays below 0.5/255 after shading gain (see default_opacity_threshold).
  double opacity_threshold = 0.0;
  LevelOfDetail lod = LevelOfDetail::Off;
  int lod_factor = 2;  // the coarse step over the step, >= 2 (the coarse step fits the ghost)
  int lod_levels = 1;  // 8-bit levels per channel the coarse rays may change, [1, 255]

  // Transmittance at or below which a pixel snaps to opaque; -1 when nothing is thresholded.
  float opaque_transmittance() const;
  double effective_threshold() const;
  // Transmittance in front below which a ray marches coarse (-1 when lod is Off):
  // lod_levels / (255 * shading gain), less a margin for float rounding (docs/numerics.md).
  float lod_transmittance() const;
  double lod_step_mm() const { return step_mm * lod_factor; }
  // Whether rays read the node's shared buffer before they march.
  bool reads_shared() const {
    return skip_opaque || termination == Termination::Combined || lod != LevelOfDetail::Off;
  }
};

double default_opacity_threshold(const ShadingParams& shading);

// Everything render_brick reads. Non-owning; the pointed-to objects outlive the frame.
struct FrameContext {
  const BrickedVolume* volume = nullptr;
  const Camera* camera = nullptr;
  const PreintegrationTable* table = nullptr;        // used when Preintegrated
  const PostClassificationTable* post = nullptr;     // used when PostClassification
  // The same for the coarse step (params.lod_step_mm()); used when params.lod is on.
  const PreintegrationTable* coarse_table = nullptr;
  const PostClassificationTable* coarse_post = nullptr;
  RenderParams params;
};

// Screen rectangle a brick may cover (clipped, conservative).
Rect brick_footprint(const FrameContext& ctx, const Brick& brick);

// Renders `brick` into a new private buffer covering its footprint. `shared` is the node's shared
// buffer (read only: its transmittance, via relaxed atomic loads; null to ignore it): the whole
// frame, or any tile that contains the brick's footprint (a node's bounding rectangle). `dark`
// (null: none) flags the pixels that nodes in front reported at or below the level-of-detail
// bound: with params.lod on, their rays march coarse from the start. Adds to `counters`.
TileImage render_brick(const FrameContext& ctx, const Brick& brick, const TileImage* shared,
                       WorkCounters& counters, const PixelFlags* dark = nullptr);

// The same work in bands of rows, for a simulator that lets occlusion arriving while a brick is
// rendered reach its later rows: begin_brick returns the brick's (transparent) private buffer
// and counts the brick and its footprint; render_brick_rows renders the footprint's rows
// [y0, y1) into it against `shared` as it is now, adding those rays' counters (and
// bricks_marched for the band that marches the brick's first ray: bands top to bottom).
// Rendering every row once gives exactly render_brick's image and counters when `shared` does
// not change.
TileImage begin_brick(const FrameContext& ctx, const Brick& brick, WorkCounters& counters);
void render_brick_rows(const FrameContext& ctx, const Brick& brick, const TileImage* shared,
                       int y0, int y1, TileImage& out, WorkCounters& counters,
                       const PixelFlags* dark = nullptr);

// A requested vector marcher (params.marcher == Vector) that cannot run on this CPU: UserError
// at `where`. Nothing otherwise.
void check_marcher(const RenderParams& params, const SourceLocation& where);

// Checks parameters against the volume (step within the ghost layer, positive, ...) and the
// marcher (check_marcher): UserError naming the field.
void validate_render_params(const RenderParams& params, const VolumeInfo& info, int ghost);

}  // namespace sortlast
