#include "kernel/render/node_renderer.h"

#include <algorithm>
#include <atomic>
#include <mutex>
#include <queue>
#include <thread>
#include <utility>

#include "kernel/util/error.h"

namespace sortlast {

BlendScheduler::BlendScheduler(std::vector<Rect> footprints, const std::vector<double>& priorities)
    : footprints_(std::move(footprints)),
      graph_(!priorities.empty()),
      taken_(footprints_.size(), 0),
      completed_(footprints_.size(), 0) {
  if (graph_) {
    dependents_.resize(footprints_.size());
    pending_.assign(footprints_.size(), 0);
    build_dependencies();
  }
  build_take_order(priorities);
}

void BlendScheduler::build_dependencies() {
  for (size_t c = 0; c < footprints_.size(); ++c)
    for (size_t j = 0; j < c; ++j)
      if (footprints_[j].overlaps(footprints_[c])) {
        dependents_[j].push_back(c);
        ++pending_[c];
      }
}

// Kahn's algorithm over the dependencies, taking among the bricks whose dependencies are all
// taken the one of highest rank, then the frontmost. A brick's rank is the largest priority
// among itself and every brick that depends on it, directly or not: a transparent brick in
// front of an expected occluder is taken early because the occluder needs it. Without
// priorities every rank ties and this is the visibility order.
void BlendScheduler::build_take_order(const std::vector<double>& priorities) {
  const size_t n = footprints_.size();
  take_order_.reserve(n);
  if (priorities.empty()) {
    for (size_t p = 0; p < n; ++p) take_order_.push_back(p);
    return;
  }
  SL_CHECK_EQ(priorities.size(), n);
  std::vector<double> rank(priorities);
  for (size_t c = n; c-- > 0;)
    for (size_t d : dependents_[c]) rank[c] = std::max(rank[c], rank[d]);
  std::vector<size_t> untaken_fronts(pending_);
  const auto later = [&](size_t a, size_t b) {  // a is taken after b
    return rank[a] != rank[b] ? rank[a] < rank[b] : a > b;
  };
  std::priority_queue<size_t, std::vector<size_t>, decltype(later)> ready(later);
  for (size_t p = 0; p < n; ++p)
    if (untaken_fronts[p] == 0) ready.push(p);
  while (!ready.empty()) {
    const size_t p = ready.top();
    ready.pop();
    take_order_.push_back(p);
    for (size_t d : dependents_[p])
      if (--untaken_fronts[d] == 0) ready.push(d);
  }
  SL_CHECK_EQ(take_order_.size(), n);
}

size_t BlendScheduler::take_next() {
  SL_CHECK(!all_taken());
  const size_t position = take_order_[next_take_++];
  taken_[position] = 1;
  if (!graph_) unblended_.insert(position);
  return position;
}

bool BlendScheduler::blocked_in_order(size_t position) const {
  for (size_t j : unblended_) {
    if (j >= position) break;
    if (footprints_[j].overlaps(footprints_[position])) return true;
  }
  return false;
}

// Blending one brick can unblock later ones: rescan until nothing more is ready.
std::vector<size_t> BlendScheduler::complete_in_order() {
  std::vector<size_t> blended;
  for (bool progress = true; progress;) {
    progress = false;
    for (size_t c : unblended_) {
      if (!completed_[c] || blocked_in_order(c)) continue;
      blended.push_back(c);
      unblended_.erase(c);
      ++blended_count_;
      progress = true;
      break;
    }
  }
  return blended;
}

std::vector<size_t> BlendScheduler::complete(size_t position) {
  SL_CHECK_LT(position, footprints_.size());
  SL_CHECK(taken_[position] && !completed_[position]);
  completed_[position] = 1;
  if (!graph_) return complete_in_order();
  if (pending_[position] == 0) ready_.insert(position);
  // The frontmost ready brick first, as blending it can make others ready.
  std::vector<size_t> blended;
  while (!ready_.empty()) {
    const size_t c = *ready_.begin();
    ready_.erase(ready_.begin());
    blended.push_back(c);
    ++blended_count_;
    for (size_t d : dependents_[c])
      if (--pending_[d] == 0 && completed_[d]) ready_.insert(d);
  }
  return blended;
}

namespace {

// One row of blend_into_shared; Dark: count the pixels that fall to dark_t too.
template <bool Dark>
void blend_row(RgbT* d, const RgbT* s, int width, float opaque_t, float dark_t,
               int64_t& opaque, int64_t& dark) {
  for (int x = 0; x < width; ++x) {
    RgbT v = d[x];
    const bool was_opaque = v.t == 0.0f;
    const bool was_dark = Dark && v.t <= dark_t;
    composite_pixel_under(v, s[x], opaque_t);
    opaque += !was_opaque && v.t == 0.0f;
    if constexpr (Dark) dark += !was_dark && v.t <= dark_t && v.t > 0.0f;
    d[x].r = v.r;
    d[x].g = v.g;
    d[x].b = v.b;
    std::atomic_ref<float>(d[x].t).store(v.t, std::memory_order_relaxed);
  }
}

}  // namespace

BlendResult blend_into_shared(TileImage& shared, const TileImage& src, float opaque_t,
                              float dark_t) {
  const Rect r = shared.rect().intersect(src.rect());
  // A footprint clamped off-screen is a strip of zero width: no row has a pixel to touch.
  if (r.empty()) return {};
  BlendResult out{r.area(), 0, 0, {r.x0, r.y1, r.x1, r.y0}};
  for (int y = r.y0; y < r.y1; ++y) {
    RgbT* d = &shared.at(r.x0, y);
    const RgbT* s = &src.at(r.x0, y);
    int64_t opaque = 0, dark = 0;
    if (dark_t >= 0)
      blend_row<true>(d, s, r.width(), opaque_t, dark_t, opaque, dark);
    else
      blend_row<false>(d, s, r.width(), opaque_t, dark_t, opaque, dark);
    if (opaque == 0 && dark == 0) continue;
    out.newly_opaque += opaque;
    out.newly_dark += dark;
    out.opaque.y0 = std::min(out.opaque.y0, y);
    out.opaque.y1 = std::max(out.opaque.y1, y + 1);
  }
  if (out.newly_opaque == 0 && out.newly_dark == 0) out.opaque = {};
  return out;
}

namespace {

std::vector<Rect> footprints(const FrameContext& ctx, const std::vector<int64_t>& order) {
  std::vector<Rect> rects;
  rects.reserve(order.size());
  for (int64_t id : order) rects.push_back(brick_footprint(ctx, ctx.volume->brick(id)));
  return rects;
}

BlendScheduler make_scheduler(const FrameContext& ctx, const std::vector<int64_t>& order,
                              BrickSchedule schedule, const std::vector<Rect>& behind) {
  std::vector<Rect> rects = footprints(ctx, order);
  const std::vector<double> priorities = take_priorities(ctx, order, rects, schedule, behind);
  return BlendScheduler(std::move(rects), priorities);
}

}  // namespace

NodeRenderJob::NodeRenderJob(const FrameContext& ctx, const std::vector<int64_t>& order,
                             TileImage& shared, int threads, BrickSchedule schedule,
                             const std::vector<Rect>& behind)
    : ctx_(ctx),
      order_(order),
      shared_(shared),
      scheduler_(make_scheduler(ctx, order, schedule, behind)),
      finished_bricks_(order.size()),
      opaque_t_(ctx.params.opaque_transmittance()),
      dark_t_(ctx.params.lod_transmittance()),
      dark_(dark_t_ < 0 ? Rect{} : shared.rect()),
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
        if (scheduler_.all_taken() || error_) break;
        position = scheduler_.take_next();
      }
      TileImage image;
      {
        const BrickRef brick = ctx_.volume->acquire(order_[position]);  // released once rendered
        image = render_brick(ctx_, *brick, &shared_, mine, dark_flags());
      }
      std::lock_guard lock(mutex_);
      finished_bricks_[position] = std::move(image);
      int64_t opaque = 0;
      for (size_t ready : scheduler_.complete(position)) {
        const BlendResult b =
            blend_into_shared(shared_, finished_bricks_[ready], opaque_t_, dark_t_);
        mine.pixels_blended += uint64_t(b.pixels);
        opaque += b.newly_opaque + b.newly_dark;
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
                         FloatImage& shared, int threads, BrickSchedule schedule) {
  NodeRenderJob job(ctx, order, shared, threads, schedule);
  return job.join();
}

}  // namespace sortlast
