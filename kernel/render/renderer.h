// One node's whole frame, the orchestration that reads as the frame's stages:
// classification tables for the step -> bricks (culled by the tables) -> visibility order ->
// threaded node renderer -> float image.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "kernel/render/brick.h"
#include "kernel/render/camera.h"
#include "kernel/render/image.h"
#include "kernel/render/node_renderer.h"
#include "kernel/render/preintegration.h"
#include "kernel/render/raycaster.h"
#include "kernel/render/transfer_function.h"
#include "kernel/render/visibility.h"

namespace sortlast {

struct RendererOptions {
  RenderParams params;
  int brick_size = 32;
  int ghost = 1;
  int build_threads = 1;  // threads used to build bricks
  BrickStorage bricks = BrickStorage::Resident;  // render@bricks (brick.h)
};

struct FrameTimings {
  double render_s = 0;  // wall time of the node renderer
};

// Owns the classification tables and the bricks; renders frames for any camera.
// Resident bricks read the source only during construction; streamed bricks read it whenever a
// render acquires a brick, so the source must then outlive the renderer.
class Renderer {
 public:
  Renderer(const VolumeSource& source, TransferFunction tf, const RendererOptions& options);
  // The same, on the resident bricks of another renderer instead of building them: they must
  // have been built from this source and transfer function at this step, classification and
  // table size, brick size, ghost and gradient encoding (what the bricks depend on); the render
  // parameters may differ in anything else (termination, threshold, shading, marcher).
  Renderer(const VolumeSource& source, TransferFunction tf, const RendererOptions& options,
           std::shared_ptr<const BrickedVolume> bricks);

  const RendererOptions& options() const { return options_; }
  const BrickedVolume& volume() const { return *volume_; }
  std::shared_ptr<const BrickedVolume> shared_volume() const { return volume_; }
  const TransferFunction& transfer_function() const { return tf_; }
  const PreintegrationTable* table() const { return table_.get(); }
  const PostClassificationTable* post_table() const { return post_.get(); }
  double table_build_s() const { return table_build_s_; }
  // Its classification table's transparency key (bricks_transparency_key below).
  std::string transparency_key() const {
    return table_ ? table_->transparency_key() : post_->transparency_key();
  }
  double brick_build_s() const { return brick_build_s_; }

  FrameContext context(const Camera& camera) const;
  // Non-culled bricks, front to back for the camera.
  std::vector<int64_t> visible_order(const Camera& camera) const;
  FloatImage render(const Camera& camera, int threads, WorkCounters* counters = nullptr,
                    FrameTimings* timings = nullptr) const;

 private:
  RendererOptions options_;
  TransferFunction tf_;
  std::unique_ptr<PreintegrationTable> table_;
  std::unique_ptr<PostClassificationTable> post_;
  // The tables at the coarse step, when the level of detail is on.
  std::unique_ptr<PreintegrationTable> coarse_table_;
  std::unique_ptr<PostClassificationTable> coarse_post_;
  std::shared_ptr<const BrickedVolume> volume_;  // shared by renderers on the same bricks
  double table_build_s_ = 0, brick_build_s_ = 0;
};

// What a renderer's bricks take from the transfer function at `params` (step_mm resolved) on a
// volume of `info`: the key of its classification table's transparent() test, the only way
// BrickedVolume reads the transfer function. Bricks of one source and layout (brick size, ghost,
// storage, gradient encoding) built under equal keys are equal, whatever the opacities: e.g. two
// transfer functions that differ only in the opacity of their non-zero parts, or in its unit
// length. Builds the table as the Renderer does (tens of milliseconds at 256 entries).
std::string bricks_transparency_key(const VolumeInfo& info, TransferFunction tf,
                                    const RenderParams& params);

// What else a renderer's bricks are built from besides the source and that transparency: brick
// size, ghost, storage, classification and gradient encoding. Bricks of one source built under
// equal layout keys and equal transparency keys are equal.
std::string bricks_layout_key(const RendererOptions& options);

}  // namespace sortlast
