#include "kernel/render/node_renderer.h"

#include <atomic>
#include <mutex>
#include <thread>
#include <utility>

#include "kernel/util/error.h"

namespace sortlast {

BlendScheduler::BlendScheduler(std::vector<Rect> footprints)
    : footprints_(std::move(footprints)), completed_(footprints_.size(), 0) {}

void BlendScheduler::take(size_t position) {
  SL_CHECK_EQ(position, next_take_);
  ++next_take_;
  unblended_.insert(position);
}

bool BlendScheduler::blocked(size_t position) const {
  for (size_t j : unblended_) {
    if (j >= position) break;
    if (footprints_[j].overlaps(footprints_[position])) return true;
  }
  return false;
}

std::vector<size_t> BlendScheduler::complete(size_t position) {
  SL_CHECK_LT(position, footprints_.size());
  SL_CHECK(unblended_.count(position) == 1 && !completed_[position]);
  completed_[position] = 1;
  std::vector<size_t> ready;
  // Blending one brick can unblock later ones; rescan until nothing more is ready.
  for (bool progress = true; progress;) {
    progress = false;
    for (size_t c : unblended_) {
      if (!completed_[c] || blocked(c)) continue;
      ready.push_back(c);
      unblended_.erase(c);
      ++blended_count_;
      progress = true;
      break;
    }
  }
  return ready;
}

BlendResult blend_into_shared(TileImage& shared, const TileImage& src, float opaque_t) {
  const Rect r = shared.rect().intersect(src.rect());
  // A footprint clamped off-screen is a strip of zero width: no row has a pixel to touch.
  if (r.empty()) return {};
  BlendResult out{r.area(), 0, {r.x0, r.y1, r.x1, r.y0}};
  for (int y = r.y0; y < r.y1; ++y) {
    RgbT* d = &shared.at(r.x0, y);
    const RgbT* s = &src.at(r.x0, y);
    int64_t opaque = 0;
    for (int x = 0; x < r.width(); ++x) {
      RgbT v = d[x];
      const bool was_opaque = v.t == 0.0f;
      composite_pixel_under(v, s[x], opaque_t);
      opaque += !was_opaque && v.t == 0.0f;
      d[x].r = v.r;
      d[x].g = v.g;
      d[x].b = v.b;
      std::atomic_ref<float>(d[x].t).store(v.t, std::memory_order_relaxed);
    }
    if (opaque == 0) continue;
    out.newly_opaque += opaque;
    out.opaque.y0 = std::min(out.opaque.y0, y);
    out.opaque.y1 = std::max(out.opaque.y1, y + 1);
  }
  if (out.newly_opaque == 0) out.opaque = {};
  return out;
}

namespace {

std::vector<Rect> footprints(const FrameContext& ctx, const std::vector<int64_t>& order) {
  std::vector<Rect> rects;
  rects.reserve(order.size());
  for (int64_t id : order) rects.push_back(brick_footprint(ctx, ctx.volume->brick(id)));
  return rects;
}

}  // namespace

NodeRenderJob::NodeRenderJob(const FrameContext& ctx, const std::vector<int64_t>& order,
                             TileImage& shared, int threads)
    : ctx_(ctx),
      order_(order),
      shared_(shared),
      scheduler_(footprints(ctx, order)),
      finished_bricks_(order.size()),
      opaque_t_(ctx.params.opaque_transmittance()),
      new_opaque_rows_(shared.rect().y0, shared.rect().y1),
      running_(threads) {
  SL_CHECK_GE(threads, 1);
  for (int i = 0; i < threads; ++i) pool_.emplace_back([this] { worker(); });
}

NodeRenderJob::~NodeRenderJob() {
  for (std::thread& t : pool_)
    if (t.joinable()) t.join();
}

void NodeRenderJob::worker() {
  WorkCounters mine;
  try {
    for (;;) {
      size_t position;
      {
        std::lock_guard lock(mutex_);
        if (next_ == order_.size() || error_) break;
        position = next_++;
        scheduler_.take(position);
      }
      TileImage image;
      {
        const BrickRef brick = ctx_.volume->acquire(order_[position]);  // released once rendered
        image = render_brick(ctx_, *brick, &shared_, mine);
      }
      std::lock_guard lock(mutex_);
      finished_bricks_[position] = std::move(image);
      int64_t opaque = 0;
      for (size_t ready : scheduler_.complete(position)) {
        const BlendResult b = blend_into_shared(shared_, finished_bricks_[ready], opaque_t_);
        mine.pixels_blended += uint64_t(b.pixels);
        opaque += b.newly_opaque;
        new_opaque_rows_.mark(b.opaque);
        finished_bricks_[ready] = TileImage();
        ++blended_;
      }
      new_opaque_ += opaque;
      if (opaque > 0) changed_.notify_all();
    }
  } catch (...) {
    std::lock_guard lock(mutex_);
    if (!error_) error_ = std::current_exception();
  }
  std::lock_guard lock(mutex_);
  total_ += mine;
  --running_;
  changed_.notify_all();
}

void NodeRenderJob::wait(std::chrono::microseconds timeout, int64_t opaque_threshold) {
  std::unique_lock lock(mutex_);
  changed_.wait_for(lock, timeout,
                    [&] { return running_ == 0 || new_opaque_ >= opaque_threshold; });
}

int64_t NodeRenderJob::take_new_opaque(RowMask& rows) {
  std::lock_guard lock(mutex_);
  rows.merge(new_opaque_rows_);
  new_opaque_rows_.clear();
  return std::exchange(new_opaque_, 0);
}

bool NodeRenderJob::finished() const {
  std::lock_guard lock(mutex_);
  return running_ == 0;
}

WorkCounters NodeRenderJob::join() {
  SL_CHECK(!joined_);
  joined_ = true;
  for (std::thread& t : pool_) t.join();
  if (error_) std::rethrow_exception(error_);
  SL_CHECK_EQ(blended_, order_.size());
  SL_CHECK(scheduler_.all_blended());
  return total_;
}

WorkCounters render_node(const FrameContext& ctx, const std::vector<int64_t>& order,
                         FloatImage& shared, int threads) {
  NodeRenderJob job(ctx, order, shared, threads);
  return job.join();
}

}  // namespace sortlast
