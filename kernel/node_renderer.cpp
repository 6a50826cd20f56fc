#include "kernel/node_renderer.h"

#include <atomic>
#include <mutex>
#include <thread>

#include "kernel/error.h"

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

int64_t blend_into_shared(TileImage& shared, const TileImage& src, float opaque_t) {
  const Rect r = shared.rect().intersect(src.rect());
  for (int y = r.y0; y < r.y1; ++y) {
    RgbT* d = &shared.at(r.x0, y);
    const RgbT* s = &src.at(r.x0, y);
    for (int x = 0; x < r.width(); ++x) {
      RgbT v = d[x];
      composite_pixel_under(v, s[x], opaque_t);
      d[x].r = v.r;
      d[x].g = v.g;
      d[x].b = v.b;
      std::atomic_ref<float>(d[x].t).store(v.t, std::memory_order_relaxed);
    }
  }
  return r.area();
}

WorkCounters render_node(const FrameContext& ctx, const std::vector<int64_t>& order,
                         FloatImage& shared, int threads) {
  SL_CHECK_GE(threads, 1);
  std::vector<Rect> rects;
  rects.reserve(order.size());
  for (int64_t id : order) rects.push_back(brick_footprint(ctx, ctx.volume->brick(id)));
  BlendScheduler scheduler(rects);
  std::vector<TileImage> finished(order.size());
  const float opaque_t = ctx.params.opaque_transmittance();
  std::mutex mutex;
  size_t next = 0;
  WorkCounters total;

  auto worker = [&] {
    WorkCounters mine;
    for (;;) {
      size_t position;
      {
        std::lock_guard lock(mutex);
        if (next == order.size()) break;
        position = next++;
        scheduler.take(position);
      }
      TileImage image = render_brick(ctx, ctx.volume->brick(order[position]), &shared, mine);
      std::lock_guard lock(mutex);
      finished[position] = std::move(image);
      for (size_t ready : scheduler.complete(position)) {
        mine.pixels_blended += uint64_t(blend_into_shared(shared, finished[ready], opaque_t));
        finished[ready] = TileImage();
      }
    }
    std::lock_guard lock(mutex);
    total += mine;
  };
  std::vector<std::thread> pool;
  for (int i = 1; i < threads; ++i) pool.emplace_back(worker);
  worker();
  for (std::thread& t : pool) t.join();
  SL_CHECK(scheduler.all_blended());
  return total;
}

}  // namespace sortlast
