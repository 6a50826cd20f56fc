// The node renderer (the paper's section 3.1): one shared front-to-back work queue of bricks,
// render threads that each render a brick into a private buffer, a completed queue, and blending
// onto the node's shared buffer only once every brick it depends on (earlier in visibility order,
// overlapping footprint) is blended. The image is bit-identical for any thread count and schedule
// (see Termination in raycaster.h).
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <functional>
#include <mutex>
#include <set>
#include <thread>
#include <vector>

#include "kernel/render/compositing.h"
#include "kernel/render/raycaster.h"

namespace sortlast {

// Decides when a rendered brick may be blended. Positions index the bricks in visibility order;
// bricks must be taken in that order. Not thread-safe (callers hold their own lock).
class BlendScheduler {
 public:
  explicit BlendScheduler(std::vector<Rect> footprints);

  size_t size() const { return footprints_.size(); }
  void take(size_t position);
  // The brick at `position` finished rendering; returns the positions that may be blended now,
  // in the order they must be blended (each is then considered blended).
  std::vector<size_t> complete(size_t position);
  bool all_blended() const { return blended_count_ == footprints_.size(); }

 private:
  bool blocked(size_t position) const;

  std::vector<Rect> footprints_;
  std::vector<uint8_t> completed_;
  std::set<size_t> unblended_;  // taken, not yet blended
  size_t next_take_ = 0;
  size_t blended_count_ = 0;
};

struct BlendResult {
  int64_t pixels = 0;        // pixels blended (the overlap's area)
  int64_t newly_opaque = 0;  // of those, pixels whose T became exactly 0 by this blend
  // Where they are: the rows holding them, across the blended columns (empty if none). The
  // columns are the overlap's, not the opaque pixels' own: finding those would cost the blend a
  // compare per pixel, and a scan of the overlap's columns reads few more.
  Rect opaque;
};

// Blends a private buffer under the shared buffer, writing transmittance with relaxed atomic
// stores (render threads read it concurrently).
BlendResult blend_into_shared(TileImage& shared, const TileImage& brick_image, float opaque_t);

// What a node's communication thread sees of its render threads: NodeRenderJob on a real node, the
// simulator's render actors in a simulated one. The exchange loop of kernel/cluster/node_frame.h is
// written against it once.
class RenderProgress {
 public:
  virtual ~RenderProgress() = default;
  // Every brick is blended.
  virtual bool finished() const = 0;
  // Returns once finished(), or `opaque_threshold` (>= 1) pixels have become opaque since the
  // last take_new_opaque(), or `timeout` has passed.
  virtual void wait(std::chrono::microseconds timeout, int64_t opaque_threshold) = 0;
  // Pixels that became opaque since the last call (and resets the count); adds the rows that
  // hold them to `rows`.
  virtual int64_t take_new_opaque(RowMask& rows) = 0;
  // Runs `f` while no render thread blends (apply_spans needs it, kernel/cluster/occlusion.h).
  virtual void locked(const std::function<void()>& f) = 0;
};

// The node renderer running on `threads` background threads while the caller does something
// else: the communication thread of a real node, which exchanges occlusion spans meanwhile
// (docs/design.md, "Cluster semantics"). It counts the pixels that become opaque in `shared` and
// wakes a waiting caller once enough have; spans are applied under its blend lock (locked()).
// `ctx`, `order` and `shared` must outlive the job; the destructor joins the threads.
class NodeRenderJob final : public RenderProgress {
 public:
  NodeRenderJob(const FrameContext& ctx, const std::vector<int64_t>& order, TileImage& shared,
                int threads);
  ~NodeRenderJob();
  NodeRenderJob(const NodeRenderJob&) = delete;
  NodeRenderJob& operator=(const NodeRenderJob&) = delete;

  void wait(std::chrono::microseconds timeout, int64_t opaque_threshold) override;
  int64_t take_new_opaque(RowMask& rows) override;
  bool finished() const override;
  void locked(const std::function<void()>& f) override {
    std::lock_guard lock(mutex_);
    f();
  }
  // Waits for every brick and returns the summed work counters; rethrows a render thread's
  // exception. Call once.
  WorkCounters join();

 private:
  void worker();

  const FrameContext& ctx_;
  const std::vector<int64_t>& order_;
  TileImage& shared_;
  BlendScheduler scheduler_;
  std::vector<TileImage> finished_bricks_;
  float opaque_t_;
  mutable std::mutex mutex_;
  std::condition_variable changed_;
  size_t next_ = 0;
  size_t blended_ = 0;
  int64_t new_opaque_ = 0;
  RowMask new_opaque_rows_;  // over shared_'s rows
  int running_ = 0;
  std::exception_ptr error_;
  WorkCounters total_;
  std::vector<std::thread> pool_;
  bool joined_ = false;
};

// Renders the bricks `order` (ids, front to back, none culled) onto `shared` with `threads` render
// threads. Returns the summed work counters.
WorkCounters render_node(const FrameContext& ctx, const std::vector<int64_t>& order,
                         FloatImage& shared, int threads);

}  // namespace sortlast
