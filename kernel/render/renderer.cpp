#include "kernel/render/renderer.h"

#include <chrono>
#include <string>

#include "kernel/util/error.h"

namespace sortlast {

namespace {
double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}
}  // namespace

Renderer::Renderer(const VolumeSource& source, TransferFunction tf, const RendererOptions& options)
    : Renderer(source, std::move(tf), options, nullptr) {}

Renderer::Renderer(const VolumeSource& source, TransferFunction tf, const RendererOptions& options,
                   std::shared_ptr<const BrickedVolume> bricks)
    : options_(options), tf_(std::move(tf)) {
  const VolumeInfo& info = source.info();
  validate_render_params(options_.params, info, options_.ghost);
  // bricks_transparency_key builds its table from the transfer function in the same way.
  tf_ = tf_.for_step(options_.params.step_mm);  // opacity per sample: per this step
  tf_.bind(info.window);
  const auto t0 = std::chrono::steady_clock::now();
  TransparencyTest transparent;
  if (options_.params.classification == Classification::Preintegrated) {
    table_ = std::make_unique<PreintegrationTable>(tf_, options_.params.step_mm,
                                                   options_.params.table_size);
    transparent = [t = table_.get()](float lo, float hi) { return t->transparent(lo, hi); };
  } else {
    post_ = std::make_unique<PostClassificationTable>(tf_, options_.params.step_mm);
    transparent = [t = post_.get()](float lo, float hi) { return t->transparent(lo, hi); };
  }
  if (options_.params.lod != LevelOfDetail::Off) {
    // Same transfer function (opacity per mm after for_step), integrated over the coarse length.
    const double coarse = options_.params.lod_step_mm();
    if (table_)
      coarse_table_ =
          std::make_unique<PreintegrationTable>(tf_, coarse, options_.params.table_size);
    else
      coarse_post_ = std::make_unique<PostClassificationTable>(tf_, coarse);
  }
  table_build_s_ = seconds_since(t0);
  const BrickLayout layout(info.dims, options_.brick_size, options_.ghost);
  if (bricks) {
    // Streamed bricks keep their builder's transparency test, which points into its tables.
    SL_CHECK(bricks->storage() == BrickStorage::Resident &&
             options_.bricks == BrickStorage::Resident);
    SL_CHECK(bricks->layout().dims() == layout.dims() &&
             bricks->layout().brick_size() == layout.brick_size() &&
             bricks->layout().ghost() == layout.ghost());
    SL_CHECK(bricks->gradient_encoding() == options_.params.gradient);
    volume_ = std::move(bricks);
    return;
  }
  const auto t1 = std::chrono::steady_clock::now();
  volume_ = std::make_shared<BrickedVolume>(source, layout, transparent, options_.build_threads,
                                            options_.bricks, options_.params.gradient);
  brick_build_s_ = seconds_since(t1);
}

FrameContext Renderer::context(const Camera& camera) const {
  FrameContext ctx;
  ctx.volume = volume_.get();
  ctx.camera = &camera;
  ctx.table = table_.get();
  ctx.post = post_.get();
  ctx.coarse_table = coarse_table_.get();
  ctx.coarse_post = coarse_post_.get();
  ctx.params = options_.params;
  return ctx;
}

std::vector<int64_t> Renderer::visible_order(const Camera& camera) const {
  const ViewSide view = ViewSide::of(camera, volume_->info().spacing);
  std::vector<int64_t> order;
  for (int64_t id : brick_visibility_order(volume_->layout(), view))
    if (!volume_->brick(id).culled) order.push_back(id);
  return order;
}

FloatImage Renderer::render(const Camera& camera, int threads, WorkCounters* counters,
                            FrameTimings* timings) const {
  if (threads < 1)
    throw UserError(SourceLocation{"", 0, "render@threads"},
                    "thread count must be >= 1, got " + std::to_string(threads));
  FloatImage image(camera.width(), camera.height());
  const FrameContext ctx = context(camera);
  const std::vector<int64_t> order = visible_order(camera);
  const auto t0 = std::chrono::steady_clock::now();
  const WorkCounters wc = render_node(ctx, order, image, threads);
  if (timings) timings->render_s = seconds_since(t0);
  if (counters) *counters = wc;
  return image;
}

std::string bricks_transparency_key(const VolumeInfo& info, TransferFunction tf,
                                    const RenderParams& params) {
  tf = tf.for_step(params.step_mm);  // as the Renderer's constructor
  tf.bind(info.window);
  if (params.classification == Classification::Preintegrated)
    return PreintegrationTable(tf, params.step_mm, params.table_size).transparency_key();
  return PostClassificationTable(tf, params.step_mm).transparency_key();
}

std::string bricks_layout_key(const RendererOptions& o) {
  return std::to_string(o.brick_size) + "|" + std::to_string(o.ghost) + "|" +
         std::to_string(int(o.bricks)) + "|" + std::to_string(int(o.params.classification)) +
         "|" + std::to_string(int(o.params.gradient));
}

}  // namespace sortlast
