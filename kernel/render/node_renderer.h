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

#include "kernel/render/brick_schedule.h"
#include "kernel/render/compositing.h"
#include "kernel/render/raycaster.h"

namespace sortlast {

// Decides which brick a render thread takes next and when a rendered brick may be blended.
// Positions index the bricks in visibility order (front to back). Brick c depends on every brick
// j < c whose footprint overlaps c's; c is blended once it is rendered and every brick it
// depends on is blended, so each pixel still receives its bricks front to back.
//
// The take order (take_order()) is fixed when the scheduler is made: without priorities the
// visibility order; with them (occluder-first, brick_schedule.h) a topological order of the
// dependencies that prefers high priorities. It is a permutation computed up front rather than
// a choice among the bricks ready at each moment because (1) every brick is taken after all the
// bricks it depends on, so a rendered brick waits only for bricks already taken: render threads
// never wait (they keep taking until every brick is taken), and the last brick to finish
// rendering blends whatever is still waiting, so no schedule can deadlock; (2) the order is the
// same for every thread count and transport, so the simulator and a real node take the same
// bricks. Memory: the rendered-but-unblended private buffers are at most the node's bricks (the
// same bound as for the visibility order, where a slow front brick also holds back those behind
// it), each its footprint's pixels at 16 B.
//
// Why the image does not change (Termination::Private, the default): a brick's ray skips a
// pixel only if it is exactly opaque (T == 0) in the shared buffer when read, and otherwise
// stops on its own opacity alone; opacity only grows, so a skipped pixel is still opaque when
// the brick is blended and its contribution is multiplied by T == 0 either way. Taking a brick
// earlier (it sees fewer blended bricks in front) only makes it skip fewer rays, and every
// pixel composites the same values in the same order: the node's buffer is bit-identical. Under
// Termination::Combined a ray's stopping point depends on the shared opacity it read, so the
// image then differs by up to 1 - threshold, as for any two thread counts.
//
// Cost: without priorities nothing is built up front; a completed brick is checked against the
// taken, unblended bricks in front of it (at most the bricks in flight), so a node of a million
// bricks (the one-processor reference of a 2048^3 volume) costs no more than its renders. With
// priorities the dependency graph is built by comparing every pair of footprints (O(n^2) time for
// n bricks, memory per overlapping pair): affordable for the thousands of bricks a node of a
// cluster holds, not for a whole large volume on one node.
// Not thread-safe (callers hold their own lock).
class BlendScheduler {
 public:
  // `priorities`: empty (visibility order) or one per brick (larger first).
  explicit BlendScheduler(std::vector<Rect> footprints, const std::vector<double>& priorities = {});

  size_t size() const { return footprints_.size(); }
  // Every position once, in the order bricks are taken.
  const std::vector<size_t>& take_order() const { return take_order_; }
  bool all_taken() const { return next_take_ == take_order_.size(); }
  // The next brick in take_order() (not all_taken()).
  size_t take_next();
  // The brick at `position` finished rendering; returns the positions that may be blended now,
  // in the order they must be blended (each is then considered blended).
  std::vector<size_t> complete(size_t position);
  bool all_blended() const { return blended_count_ == footprints_.size(); }

 private:
  void build_dependencies();
  void build_take_order(const std::vector<double>& priorities);
  // The visibility order's path (no graph): is a taken brick in front of `position` that
  // overlaps it still unblended?
  bool blocked_in_order(size_t position) const;
  std::vector<size_t> complete_in_order();

  std::vector<Rect> footprints_;
  bool graph_ = false;  // priorities given: the dependency graph below is built and used
  std::vector<std::vector<size_t>> dependents_;  // per brick, the bricks behind it that overlap it
  std::vector<size_t> pending_;                  // per brick, unblended bricks it depends on
  std::vector<uint8_t> taken_, completed_;
  std::set<size_t> ready_;       // graph: completed, nothing pending, not yet blended
  std::set<size_t> unblended_;   // in order: taken, not yet blended
  std::vector<size_t> take_order_;
  size_t next_take_ = 0;
  size_t blended_count_ = 0;
};

struct BlendResult {
  int64_t pixels = 0;        // pixels blended (the overlap's area)
  int64_t newly_opaque = 0;  // of those, pixels whose T became exactly 0 by this blend
  // and pixels whose T fell to the dark level (0 < T <= dark_t) by it (level of detail)
  int64_t newly_dark = 0;
  // Where they are: the rows holding them, across the blended columns (empty if none). The
  // columns are the overlap's, not the opaque pixels' own: finding those would cost the blend a
  // compare per pixel, and a scan of the overlap's columns reads few more.
  Rect opaque;
};

// Blends a private buffer under the shared buffer, writing transmittance with relaxed atomic
// stores (render threads read it concurrently). `dark_t` (< 0: none) is the level of detail's
// bound, whose crossings are counted as newly dark.
BlendResult blend_into_shared(TileImage& shared, const TileImage& brick_image, float opaque_t,
                              float dark_t = -1.0f);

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
  // Pixels that became opaque (or, with the level of detail, dark) since the last call (and
  // resets the count); adds the rows that hold them to `rows`.
  virtual int64_t take_new_opaque(RowMask& rows) = 0;
  // Runs `f` while no render thread blends (apply_spans needs it, kernel/cluster/occlusion.h).
  virtual void locked(const std::function<void()>& f) = 0;
  // The node's pixels reported dark by nodes in front, which its render threads read (level of
  // detail); null when the level of detail is off.
  virtual PixelFlags* dark_flags() { return nullptr; }
};

// The node renderer running on `threads` background threads while the caller does something
// else: the communication thread of a real node, which exchanges occlusion spans meanwhile
// (docs/design.md, "Cluster semantics"). It counts the pixels that become opaque in `shared` and
// wakes a waiting caller once enough have; spans are applied under its blend lock (locked()).
// `ctx`, `order` and `shared` must outlive the job; the destructor joins the threads.
class NodeRenderJob final : public RenderProgress {
 public:
  // `schedule`: the order the threads take bricks in (brick_schedule.h; the image is the same),
  // `behind` the bounding rectangles of the nodes behind (for OccluderFirstBehind).
  NodeRenderJob(const FrameContext& ctx, const std::vector<int64_t>& order, TileImage& shared,
                int threads, BrickSchedule schedule = kDefaultBrickSchedule,
                const std::vector<Rect>& behind = {});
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
  PixelFlags* dark_flags() override { return dark_t_ < 0 ? nullptr : &dark_; }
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
  float dark_t_;      // the level of detail's bound, -1 when it is off
  PixelFlags dark_;   // over shared_'s rect when it is on
  mutable std::mutex mutex_;
  std::condition_variable changed_;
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
// threads, taken in `schedule`'s order. Returns the summed work counters.
WorkCounters render_node(const FrameContext& ctx, const std::vector<int64_t>& order,
                         FloatImage& shared, int threads,
                         BrickSchedule schedule = kDefaultBrickSchedule);

}  // namespace sortlast
