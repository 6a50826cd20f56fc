// The cost model: what the kernel's counted work costs on a core, in reference operations
// (1 operation = 1 ns of one core of the calibration host; a platform host's speed in
// operations per second maps it to the target CPU, see platforms/README.md).
//
// Coefficients come from `sortlast calibrate` (least squares over measured brick timings and
// whole frames, and compositing/LZO/polling micro-benchmarks on the host; sim/calibration.h)
// and are stored in a small XML file with units;
// CostModel::defaults() holds a calibration of this project's 2-core machine so that the
// simulator runs without one. Every coefficient is in ns per unit on the calibration host.
#pragma once

#include <array>
#include <cstddef>
#include <string>
#include <vector>

#include "kernel/render/work_counters.h"

namespace sortlast::sim {

struct CostModel {
  // Rendering (per brick rendered by a render actor), from WorkCounters.
  double per_brick = 0;              // ns per brick rendered (footprint, private buffer)
  double per_marched_brick = 0;      // ns more per brick with a ray marched (its voxels read)
  double per_footprint_pixel = 0;    // ns per footprint pixel (ray set-up, box test)
  double per_ray = 0;                // ns per ray marched
  // ns per classified segment (trilinear, pre-integrated; nearest and post-classified: below)
  double per_segment = 0;
  double per_empty_segment = 0;      // ns per segment leapt over as empty
  double per_empty_leap = 0;         // ns per leap over empty space (WorkCounters::empty_leaps)
  double per_shaded_segment = 0;     // ns per shaded segment (gradient, shading; trilinear)
  // ns per segment of non-zero opacity (colour, compositing; pre-integrated; post: below)
  double per_visible_segment = 0;
  double per_lit_segment = 0;        // ns more per visible segment lit (normal, Blinn-Phong)
  // The brick's data its rays read (WorkCounters::cells_swept, shaded_cells_swept): what a cell's
  // voxels, and its gradients, cost to bring into cache once. A file without them (older than
  // the counters) has them at 0, which prices a frame as that file always did.
  double per_swept_cell = 0;       // ns per distinct cell of a brick sampled
  double per_shaded_swept_cell = 0;        // ns per distinct cell of a brick whose gradients were read
  // Nearest-neighbour segments (WorkCounters::nearest_segments, nearest_shaded_segments) in
  // place of per_segment and per_shaded_segment: their samples read one voxel, their gradients
  // three floats. A file without them (older than the counters) prices nearest segments as
  // trilinear ones: each takes the value of its trilinear twin (load()).
  double per_nearest_segment = 0;         // ns per classified nearest segment
  double per_nearest_shaded_segment = 0;  // ns per shaded nearest segment
  // Post-classified segments (WorkCounters::post_segments, post_visible_segments) in place of
  // per_segment and per_visible_segment: a 1D look-up and a lerp of its two entries, against a
  // 2D table's cell bits and bilinear alpha and colour. A file without them prices them as
  // pre-integrated ones (load()). Interpolation and classification are separate parts of a
  // segment's work, so their savings add: a nearest post-classified segment costs
  // per_nearest_segment + per_post_segment - per_segment (render_counts).
  double per_post_segment = 0;          // ns per classified post-classified segment
  double per_post_visible_segment = 0;  // ns per visible post-classified segment
  double per_pixel_blended = 0;      // ns per private-buffer pixel blended onto the shared buffer
  // ns more per brick rendered inside a frame (the node renderer's work queue, blend scheduler
  // and lock, private buffers coming and going) than rendered on its own; fitted on whole frames.
  double per_brick_in_frame = 0;
  // The communication thread: ns of a core per wake-up while the node's render threads work
  // (waking from the condition variable, the blend lock, a non-blocking receive probe,
  // take_new_opaque; see kernel/cluster/node_frame.cpp). Not part of render_ops.
  double per_poll = 0;
  // Communication-side work (comm actors, tile owners, master).
  double per_composited_pixel = 0;   // ns per fragment pixel composited by a tile owner
  double per_quantized_pixel = 0;    // ns per pixel quantized to 8-bit RGB
  double per_encoded_byte = 0;       // ns per raw byte copied into/out of a message
  double per_lzo_compressed_byte = 0;    // ns per input byte of LZO1X-1 compression
  double per_lzo_decompressed_byte = 0;  // ns per output byte of LZO decompression
  double per_scanned_pixel = 0;      // ns per pixel scanned for new opaque runs
  double per_span_pixel_applied = 0; // ns per span pixel written into a receiver's buffer
  std::string source;                // where the numbers come from (file, or "defaults: ...")

  static CostModel defaults();
  // Reads/writes the XML form (<cost_model> with one element per coefficient, unit="ns"), with
  // UserError naming file:line for missing, unknown or negative entries. save() writes to a
  // temporary file and renames it.
  static CostModel load(const std::string& path);
  void save(const std::string& path) const;

  // Reference operations for the rendering work of `c` (one brick or a sum of bricks) inside a
  // frame: what a render actor charges its core for a brick, or for a blend. Every coefficient
  // times its counter, per_brick_in_frame times bricks_rendered.
  double render_ops(const WorkCounters& c) const;

  // This model with every coefficient of a kind of work (per_nearest_*, per_post_*) at the value
  // of its fallback, as a file without them loads: the price of the kinds' work without their
  // own terms, for comparison.
  CostModel as_base_kinds() const;
};

// The render counts of a brick's own price (isolated_ops), in coefficient order: every counter
// of work_counter_fields(), in its order, but rays_skipped_occluded, rays_coarse (its rays' work
// is in the other counts) and early_terminations, which are not priced (bricks, bricks marched,
// footprint pixels, rays cast, segments, empty segments, empty leaps, shaded segments, visible
// segments, lit segments, cells sampled, cells shaded, nearest segments, nearest shaded segments, post segments, post
// visible segments, pixels blended). A kind's counts (nearest, post) are taken out of the count
// they are a part of (segments, shaded or visible segments), whose coefficient would price
// them otherwise: each segment is priced once, by its kind's coefficient. A segment of two kinds
// (nearest and post) is taken out twice and so counts -1 for per_segment: the two savings add.
inline constexpr size_t kRenderCoefficients = 17;
std::array<double, kRenderCoefficients> render_counts(const WorkCounters& c);
// What the work of `c` costs rendered (or blended) on its own, as the calibration's brick rows
// are: CostModel::render_ops without the in-frame term (per_brick_in_frame).
double isolated_ops(const CostModel& model, const WorkCounters& c);
// The names of those coefficients ("per_brick", ...), and a model's values of them, in the
// same order.
const std::array<const char*, kRenderCoefficients>& render_coefficient_names();
std::array<double, kRenderCoefficients> render_coefficients(const CostModel& model);

// For the fit: render coefficient j (render_counts order, j < kRenderCoefficients) of `model`,
// and the coefficient of the XML name `name` (nullptr if there is none). Both point into
// `model`.
double& render_coefficient(CostModel& model, size_t j);
// The render_counts index of the render coefficient named `name`; an InternalError for a name
// that is not one.
size_t render_coefficient_index(const std::string& name);
double* coefficient_field(CostModel& model, const std::string& name);
const double* coefficient_field(const CostModel& model, const std::string& name);
// Every coefficient's XML name, in the file's order (render coefficients first).
std::vector<std::string> coefficient_names();

}  // namespace sortlast::sim
