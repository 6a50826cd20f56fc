// The calibration (sim/calibration.h): the measurements of `sortlast calibrate` and the fit of
// the cost model's coefficients (sim/cost_model.h) to them.
//
//
// Calibration method. Render side: for each scene and each variant (step x shading x empty
// skipping x shared buffer: empty, half opaque in 8x8 blocks, fully opaque), every visible brick
// is rendered on its own with render_brick and timed with steady_clock; its private buffer is
// then blended onto a scratch frame and timed too. A pass renders all bricks of a variant once,
// front to back, so each brick's data comes from memory as in a frame; passes are interleaved
// over every scene, step and variant of the calibration and the minimum per brick is kept. The
// fit is NNLS in absolute time, so that the big bricks that make up a frame's time weigh most,
// in three stages, each on the rows that time its coefficients (with those of the stages before,
// subtracted): the blend rows give per_pixel_blended; the bricks with no ray marched (every ray
// skipped) per_brick and per_footprint_pixel; the other bricks and whole frames (below) the
// marching coefficients.
// Communication side: micro-benchmarks on the real rendered frame of each scene cut into a 4x4
// grid of fragments (see communication_benchmarks), priced per unit as the simulator charges
// them (sim/simulation.cpp).
//
// A brick is priced per_brick whenever it is rendered and per_marched_brick more when at least
// one of its rays is marched (WorkCounters::bricks_marched): a brick behind an opaque footprint
// never reads its voxels, which is most of a brick's fixed cost. What its rays read of it is
// priced per cell swept (per_swept_cell, per_shaded_swept_cell), fitted with the marching
// coefficients: a sparse brick reads few of its cells, a dense one all. The fully opaque buffer
// variants (every ray skipped) are the rows that tell the two apart.
//
// Whole frames. The simulator prices a frame as the sum of what its render actors charge: per
// brick render_ops(brick's counters) on the core that rendered it, per blend render_ops(pixels
// blended). Whole frames of the calibration scenes (their own settings, 1 and 2 render threads,
// at every calibration step except the one nearest the scene's own, which is the check's) are
// timed between the brick passes, and used twice:
//  - per_brick_in_frame, ns more per brick rendered inside a frame than on its own (render_node's
//    work queue, blend scheduler and lock, private buffers coming and going, the caches shared
//    with the other thread), is measured directly: a frame's core time beyond the same bricks
//    and blends timed one by one (the brick rows of the variant with the scene's settings and an
//    empty buffer), over its bricks (per_brick_in_frame()). render_ops charges it with each brick;
//    the brick rows, rendered alone, do not have it (isolated_ops prices them).
//  - Less that, the frames are rows of the last stage, with the marched bricks. (The stages
//    before are fitted without frames, which could not tell their coefficients apart: a frame
//    blends each footprint pixel once, and a scene's frames all have the same bricks and
//    footprints. With frames in one fit, their weight moved a brick's fixed cost from its
//    footprint to per_brick, and a brick whose rays are all skipped was priced 35 % off.)
//    The variants that decorrelate the counters
//    also spread the fit's error over mixes of work that frames do not have (about -13 % on the
//    scenes' own settings, +25 to +60 % with shading off, in one brick-only calibration on this
//    machine: the counters' costs are not quite linear across shading on and off); the frame
//    rows pull it to the mix that frames have. They are weighted so that all of them together
//    weigh as much as all brick rows together (frame_row_weight): the frames are what the
//    simulator prices, and the brick rows pin down what the few frames, nearly multiples of each
//    other, cannot tell apart.
// A frame's measured price is its core time, the process's CPU time over render_node, i.e. the
// render threads' busy time (a thread waiting for work or for the lock costs neither the host
// nor the simulator a core), the least of the repeats (load only ever adds, as for the bricks).
// CPU time rather than wall time also because a thread that loses its core to another process on
// a shared machine has its wall time grow but not its CPU time.
//
// The check. The frames at the step nearest each calibration scene's own (in no fit) and frames
// of held-out scenes (CalibrationOptions::held_out: timed after the fit; `sortlast calibrate`
// names two by default) are priced with render_ops and reported separately.
//
// The communication thread. per_poll is the calling thread's CPU time per wake-up while it polls
// a 2-thread frame as kernel/node_frame.cpp's exchange_while_rendering does (poll_benchmark).
#include "sim/calibration.h"

#include <time.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <sstream>

#include "kernel/cluster/loopback.h"
#include "kernel/render/compositing.h"
#include "kernel/data/dataset.h"
#include "kernel/util/error.h"
#include "kernel/cluster/fragment_codec.h"
#include "kernel/render/image.h"
#include "kernel/cluster/node_frame.h"
#include "kernel/render/node_renderer.h"
#include "kernel/cluster/occlusion.h"
#include "kernel/render/raycaster.h"
#include "kernel/render/renderer.h"
#include "sim/nnls.h"

namespace sortlast::sim {


std::string host_cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("model name", 0) != 0) continue;
    const size_t colon = line.find(':');
    if (colon == std::string::npos) continue;
    const size_t start = line.find_first_not_of(" \t", colon + 1);
    if (start != std::string::npos) return line.substr(start);
  }
  return "unknown CPU";
}


namespace {

using Clock = std::chrono::steady_clock;

double ns_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::nano>(b - a).count();
}

// Results the optimiser must not drop (the timed calls have no other visible effect).
volatile size_t g_sink = 0;

// A shared buffer with about half of its pixels exactly opaque, in 8x8 blocks chosen by a hash:
// rays of those pixels are skipped (rays_skipped_occluded), which separates the cost of a ray
// marched from that of a footprint pixel. Blocks rather than single pixels, because opaque
// regions in a real frame are contiguous (branch prediction sees the same thing).
FloatImage partly_opaque_buffer(int width, int height) {
  FloatImage image(width, height);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) {
      uint32_t h = uint32_t(x / 8) * 73856093u ^ uint32_t(y / 8) * 19349663u;
      h ^= h >> 13;
      h *= 0x5bd1e995u;
      h ^= h >> 15;
      if (h & 1u) image.at(x, y) = RgbT{0, 0, 0, 0};
    }
  return image;
}

std::string on_off(bool v) { return v ? "on" : "off"; }

// The timing of every brick of one variant. A pass renders the variant's bricks once each, in
// visibility order, so that a brick meets the caches as it does in a frame (its data streamed
// from memory, not left warm by its own previous run). The minimum per brick over the passes is
// kept: noise on a shared machine only ever adds. The counters must be the same in every pass
// (the kernel is deterministic).
class VariantTiming {
 public:
  VariantTiming(const FrameContext& ctx, const std::vector<int64_t>& order,
                const FloatImage& shared, bool blend_rows, size_t variant)
      : ctx_(ctx), order_(order), shared_(shared), blend_rows_(blend_rows), variant_(variant),
        render_ns_(order.size(), std::numeric_limits<double>::infinity()),
        blend_ns_(order.size(), std::numeric_limits<double>::infinity()),
        counters_(order.size()), blended_(order.size(), 0),
        // Blends go to a scratch image: the measured shared buffer must stay as it is. Blending
        // the same tiles over and over only drives its T to 0, which costs the same.
        scratch_(blend_rows ? FloatImage(shared.width(), shared.height()) : FloatImage()) {}

  void pass() {
    const float opaque_t = ctx_.params.opaque_transmittance();
    for (size_t i = 0; i < order_.size(); ++i) {
      // Acquired before the clock starts: a streamed brick's build is not its render time.
      const BrickRef brick = ctx_.volume->acquire(order_[i]);
      WorkCounters wc;
      const Clock::time_point t0 = Clock::now();
      TileImage tile = render_brick(ctx_, *brick, &shared_, wc);
      const Clock::time_point t1 = Clock::now();
      render_ns_[i] = std::min(render_ns_[i], ns_between(t0, t1));
      if (passes_ == 0)
        counters_[i] = wc;
      else if (!(counters_[i] == wc))
        throw InternalError("calibration: brick " + std::to_string(order_[i]) +
                            " counted different work in two passes: " + counters_[i].to_string() +
                            " vs " + wc.to_string());
      if (blend_rows_ && !tile.rect().empty()) {
        const Clock::time_point t2 = Clock::now();
        const int64_t pixels = blend_into_shared(scratch_, tile, opaque_t).pixels;
        const Clock::time_point t3 = Clock::now();
        blend_ns_[i] = std::min(blend_ns_[i], ns_between(t2, t3));
        blended_[i] = uint64_t(pixels);
      }
      g_sink = g_sink + tile.pixels().size();
    }
    ++passes_;
  }

  // One row per brick rendered and one per brick blended.
  void append_rows(std::vector<CalibrationRow>& rows) const {
    for (size_t i = 0; i < order_.size(); ++i) {
      rows.push_back(CalibrationRow{variant_, counters_[i], render_ns_[i], 0});
      if (blended_[i] > 0) {
        WorkCounters b;
        b.pixels_blended = blended_[i];
        rows.push_back(CalibrationRow{variant_, b, blend_ns_[i], 0});
      }
    }
  }

 private:
  FrameContext ctx_;
  const std::vector<int64_t>& order_;
  const FloatImage& shared_;
  bool blend_rows_;
  size_t variant_;
  int passes_ = 0;
  std::vector<double> render_ns_, blend_ns_;
  std::vector<WorkCounters> counters_;
  std::vector<uint64_t> blended_;
  FloatImage scratch_;
};

// A copy of the part `rect` of an image.
TileImage crop(const FloatImage& image, const Rect& rect) {
  TileImage out(rect);
  for (int y = rect.y0; y < rect.y1; ++y)
    std::copy(&image.at(rect.x0, y), &image.at(rect.x0, y) + rect.width(), out.row(y));
  return out;
}

// Minimum over `repeats` runs of `fn`, nanoseconds.
template <typename Fn>
double min_time(int repeats, Fn&& fn) {
  double best = std::numeric_limits<double>::infinity();
  for (int r = 0; r < repeats; ++r) {
    const Clock::time_point t0 = Clock::now();
    fn();
    const Clock::time_point t1 = Clock::now();
    best = std::min(best, ns_between(t0, t1));
  }
  return best;
}

// Accumulates one micro-benchmark over fragments and scenes.
struct MicroTotals {
  std::map<std::string, MicroBenchmark> by_name;
  std::vector<std::string> order;
  double lzo_raw_bytes = 0, lzo_encoded_bytes = 0;  // fragment sizes, raw and as sent with LZO
  void add(const std::string& name, const std::string& coefficient, const std::string& unit,
           double units, double ns) {
    auto [it, inserted] = by_name.try_emplace(name, MicroBenchmark{name, coefficient, unit, 0, 0});
    if (inserted) order.push_back(name);
    it->second.units += units;
    it->second.ns += ns;
  }
};

// The fragments of the communication benchmarks: a frame's 4x4 grid of tiles (rendered pixels,
// transparent background and all, as a node would send them).
std::vector<Fragment> grid_fragments(const FloatImage& frame) {
  std::vector<Fragment> fragments;
  const int gx = 4, gy = 4;
  for (int j = 0; j < gy; ++j)
    for (int i = 0; i < gx; ++i) {
      const Rect r{frame.width() * i / gx, frame.height() * j / gy, frame.width() * (i + 1) / gx,
                   frame.height() * (j + 1) / gy};
      if (r.empty()) continue;
      fragments.push_back(Fragment{0, 0, crop(frame, r)});
    }
  return fragments;
}

// Compositing and quantizing one fragment.
void pixel_benchmarks(const Fragment& f, float opaque_t, int reps, MicroTotals& totals) {
  const Rect& r = f.image.rect();
  TileImage acc(r);
  int64_t composited = 0;
  const double composite_ns =
      min_time(reps, [&] { composited = composite_under(acc, f.image, opaque_t); });
  totals.add("composite_under", "per_composited_pixel", "pixel", double(composited),
             composite_ns);

  totals.add("quantize_tile", "per_quantized_pixel", "pixel", double(r.area()), min_time(reps, [&] {
               g_sink = g_sink + quantize_tile(0, f.image).rgb.size();
             }));
}

// The fastest of `reps` encodings of `f` with `encoding` (into `bytes`), then of `reps`
// decodings of them, in ns.
struct CodecTimes {
  double encode_ns = 0, decode_ns = 0;
};
CodecTimes codec_times(const Fragment& f, FragmentEncoding encoding, int reps,
                       std::vector<std::byte>& bytes) {
  CodecTimes t;
  t.encode_ns = min_time(reps, [&] { bytes = encode_fragment(f, encoding); });
  t.decode_ns = min_time(reps, [&] {
    g_sink = g_sink + decode_fragment(bytes).image.pixels().size();
  });
  return t;
}

// Encoding and decoding one fragment, raw and with LZO; returns its raw encoding.
std::vector<std::byte> encoding_benchmarks(const Fragment& f, int reps, MicroTotals& totals) {
  const double raw = double(raw_fragment_bytes(f.image.rect()));
  std::vector<std::byte> raw_bytes;
  const CodecTimes r = codec_times(f, FragmentEncoding::Raw, reps, raw_bytes);
  totals.add("encode_fragment(Raw)", "", "raw byte", raw, r.encode_ns);
  totals.add("decode_fragment(Raw)", "", "raw byte", raw, r.decode_ns);
  // One coefficient prices a raw copy into and out of a message: the mean of both directions.
  totals.add("raw copy (encode+decode)/2", "per_encoded_byte", "raw byte", 2 * raw,
             r.encode_ns + r.decode_ns);

  std::vector<std::byte> lzo_bytes;
  const CodecTimes lzo = codec_times(f, FragmentEncoding::Lzo, reps, lzo_bytes);
  // The simulator charges these per raw byte instead of the raw copy, so they include the
  // serialisation around LZO, as the measured encoder and decoder do.
  totals.add("encode_fragment(Lzo)", "per_lzo_compressed_byte", "raw byte", raw, lzo.encode_ns);
  totals.add("decode_fragment(Lzo)", "per_lzo_decompressed_byte", "raw byte", raw,
             lzo.decode_ns);
  totals.lzo_raw_bytes += raw;
  totals.lzo_encoded_bytes += double(lzo_bytes.size());
  return raw_bytes;
}

// LZO alone, and memcpy, on a fragment's pixel bytes, for reference.
void payload_benchmarks(const std::vector<std::byte>& raw_bytes, int reps, MicroTotals& totals) {
  std::vector<std::byte> payload(raw_bytes.begin() + kFragmentHeaderBytes, raw_bytes.end());
  std::vector<std::byte> packed;
  totals.add("lzo_compress", "", "input byte", double(payload.size()),
             min_time(reps, [&] { packed = lzo_compress(payload); }));
  totals.add("lzo_decompress", "", "output byte", double(payload.size()), min_time(reps, [&] {
               g_sink = g_sink + lzo_decompress(packed, payload.size()).size();
             }));
  std::vector<std::byte> copy(payload.size());
  totals.add("memcpy", "", "byte", double(payload.size()), min_time(reps, [&] {
               std::memcpy(copy.data(), payload.data(), payload.size());
               g_sink = g_sink + size_t(copy[copy.size() / 2]);
             }));
}

// Span scans, on the frame as rendered (few opaque pixels) and with half of it opaque in
// blocks (many spans): the cost per pixel depends on how often a run starts. Then the spans of
// the second scan applied to a copy of the frame.
void span_benchmarks(const FloatImage& frame, int reps, MicroTotals& totals) {
  FloatImage opaque = frame;
  const FloatImage pattern = partly_opaque_buffer(frame.width(), frame.height());
  for (size_t i = 0; i < opaque.pixels().size(); ++i)
    if (pattern.pixels()[i].t == 0) opaque.pixels()[i] = pattern.pixels()[i];
  std::vector<Span> spans;
  for (const FloatImage* image : {&frame, static_cast<const FloatImage*>(&opaque)}) {
    double best = std::numeric_limits<double>::infinity();
    for (int r = 0; r < reps; ++r) {
      OcclusionTracker tracker(image->bounds());  // fresh: every scan finds every run
      const Clock::time_point t0 = Clock::now();
      spans = tracker.scan(*image);
      const Clock::time_point t1 = Clock::now();
      best = std::min(best, ns_between(t0, t1));
    }
    totals.add("OcclusionTracker::scan", "per_scanned_pixel", "pixel",
               double(image->bounds().area()), best);
  }
  FloatImage receiver = frame;
  int64_t applied = 0;
  const double apply_ns = min_time(reps, [&] { applied = apply_spans(receiver, spans); });
  totals.add("apply_spans", "per_span_pixel_applied", "pixel", double(applied), apply_ns);
}

// The communication-side benchmarks on one real rendered frame, cut into grid_fragments.
void communication_benchmarks(const FloatImage& frame, float opaque_t, int repeats,
                              MicroTotals& totals) {
  const int reps = std::max(repeats, 5);
  for (const Fragment& f : grid_fragments(frame)) {
    pixel_benchmarks(f, opaque_t, reps, totals);
    payload_benchmarks(encoding_benchmarks(f, reps, totals), reps, totals);
  }
  span_benchmarks(frame, reps, totals);
}

double cpu_clock_ns(clockid_t clock) {
  timespec ts{};
  SL_CHECK_EQ(::clock_gettime(clock, &ts), 0);
  return double(ts.tv_sec) * 1e9 + double(ts.tv_nsec);
}

// CPU time of every thread of the process: while render_node runs, the render threads' busy
// time (the caller sleeps in join).
double process_cpu_ns() { return cpu_clock_ns(CLOCK_PROCESS_CPUTIME_ID); }
double thread_cpu_ns() { return cpu_clock_ns(CLOCK_THREAD_CPUTIME_ID); }

// Render threads of a node of this project's 2-core machines (and of the paper's dual-Opteron
// nodes): the whole frames are timed on one and on this many.
constexpr int kNodeThreads = 2;

// Whole frames of one scene and step, on each of `thread_counts` render threads. time() renders
// one frame per thread count; the caller spreads its calls over the brick passes, so that a spell
// of load from other processes spoils few of them. result() keeps per thread count the frame of
// least core time, as the brick rows keep each brick's least time (load only ever adds), with
// its own counters: on two threads a brick may be rendered before the bricks in front of it are
// blended, so the rays skipped can differ from frame to frame. The wall time is that frame's.
class FrameTimer {
 public:
  FrameTimer(std::string label, double step, const FrameContext& ctx, std::vector<int64_t> order,
             int width, int height, std::vector<int> thread_counts = {1, kNodeThreads})
      : label_(std::move(label)), step_(step), ctx_(ctx), order_(std::move(order)),
        empty_(width, height), thread_counts_(std::move(thread_counts)),
        runs_(thread_counts_.size()) {}

  void time() {
    for (size_t t = 0; t < thread_counts_.size(); ++t) {
      FloatImage shared = empty_;
      const double c0 = process_cpu_ns();
      const Clock::time_point w0 = Clock::now();
      const WorkCounters counters = render_node(ctx_, order_, shared, thread_counts_[t]);
      const double wall = ns_between(w0, Clock::now());
      runs_[t].push_back(Run{process_cpu_ns() - c0, wall, counters});
      g_sink = g_sink + shared.pixels().size();
    }
  }

  std::vector<FrameCheck> result() const {
    std::vector<FrameCheck> out;
    for (size_t t = 0; t < thread_counts_.size(); ++t) {
      const std::vector<Run>& v = runs_[t];
      SL_CHECK(!v.empty());
      const Run& best = *std::min_element(
          v.begin(), v.end(), [](const Run& a, const Run& b) { return a.core_ns < b.core_ns; });
      out.push_back(FrameCheck{FitSummary{label_, v.size(), best.core_ns, 0}, thread_counts_[t],
                               step_, best.wall_ns, best.counters});
    }
    return out;
  }

 private:
  struct Run {
    double core_ns, wall_ns;
    WorkCounters counters;
  };
  std::string label_;
  double step_;
  FrameContext ctx_;
  std::vector<int64_t> order_;
  FloatImage empty_;
  std::vector<int> thread_counts_;
  std::vector<std::vector<Run>> runs_;
};

// The communication thread's wake-ups: frames on two render threads (this machine's cores) with
// the calling thread polling as kernel/node_frame.cpp's exchange_while_rendering does (wait up
// to NodeFrameSettings::poll or until `threshold` pixels have turned opaque, a non-blocking
// receive probe under the blend lock, take_new_opaque), no spans to send. The caller's own CPU
// time over its wake-ups is per_poll; alternating frames without the poller give the render
// threads' CPU time without it, so that what the polling costs them shows (for reference: it is
// small against the noise of a frame).
struct PollTotals {
  double wakeups = 0, poll_ns = 0;       // over every polled frame
  // Render threads' CPU time, polled - quiet frame (medians), summed over scenes, and the
  // wake-ups of one polled frame, summed the same way.
  double render_extra_ns = 0, render_extra_wakeups = 0;
};

void poll_benchmark(const FrameContext& ctx, const std::vector<int64_t>& order, int width,
                    int height, int repeats, PollTotals& totals) {
  const NodeFrameSettings settings;
  const int threads = kNodeThreads;
  LoopbackNetwork network(1, LoopbackNetwork::Mode::Threaded);
  Communicator& comm = network.endpoint(0);
  std::vector<double> quiet, polled;
  double frame_wakeups = 0;
  for (int r = 0; r < std::max(repeats, 3); ++r) {
    {
      FloatImage shared(width, height);
      const double c0 = process_cpu_ns();
      render_node(ctx, order, shared, threads);
      quiet.push_back(process_cpu_ns() - c0);
    }
    FloatImage shared(width, height);
    const double c0 = process_cpu_ns();
    double poll_ns = 0, wakeups = 0;
    {
      NodeRenderJob job(ctx, order, shared, threads);
      const double p0 = thread_cpu_ns();
      int64_t opaque = 0;
      RowMask rows(shared.rect().y0, shared.rect().y1);
      for (bool last = false; !last; wakeups += 1) {
        last = job.finished();
        job.wait(settings.poll, std::max<int64_t>(1, settings.threshold - opaque));
        job.locked([&] {
          while (std::optional<Message> m = comm.try_receive(kSpanTag))
            g_sink = g_sink + m->payload.size();
        });
        opaque += job.take_new_opaque(rows);
        if (opaque >= settings.threshold) {
          opaque = 0;
          rows.clear();
        }
      }
      poll_ns = thread_cpu_ns() - p0;
      job.join();
    }
    polled.push_back(process_cpu_ns() - c0 - poll_ns);
    totals.wakeups += wakeups;
    totals.poll_ns += poll_ns;
    frame_wakeups = wakeups;
  }
  std::sort(quiet.begin(), quiet.end());
  std::sort(polled.begin(), polled.end());
  totals.render_extra_ns += polled[polled.size() / 2] - quiet[quiet.size() / 2];
  totals.render_extra_wakeups += frame_wakeups;
}

// per_brick_in_frame, measured: what frames cost beyond the same bricks and blends timed one by
// one (FrameCheck::bricks_alone_ns), per brick; least squares with x >= 0 over the frame rows
// that have that time, in absolute time. A model-free figure: it does not depend on how the
// coefficients share out the bricks' own time.
double per_brick_in_frame(const std::vector<FrameCheck>& frames, FrameTermFit& fit) {
  double ab = 0, aa = 0;
  for (const FrameCheck& f : frames) {
    if (f.bricks_alone_ns < 0) continue;
    const double excess = f.fit.measured_ns - f.bricks_alone_ns;
    const double bricks = double(f.counters.bricks_rendered);
    fit.measured_rows += 1;
    fit.excess_ns += excess;
    ab += bricks * excess;
    aa += bricks * bricks;
  }
  return aa > 0 ? std::max(0.0, ab / aa) : 0.0;
}

// A row of one stage of the render fit: counters, measured time, weight.
struct StageRow {
  WorkCounters counters;
  double ns;
  double weight;
};

// One stage of the render fit: NNLS of the rows' time less what the coefficients of the stages
// before price (those of m not yet fitted are still 0), over the render_counts columns `free`.
// Sets those coefficients in m and their diagnostics in result. A stage without rows leaves its
// coefficients at 0.
void fit_stage(const std::vector<StageRow>& rows, const std::vector<size_t>& free, CostModel& m,
               CalibrationResult& result) {
  for (size_t j : free) SL_CHECK_EQ(render_coefficient(m, j), 0.0);
  if (rows.empty()) {
    for (size_t j : free) result.at_bound[j] = true;
    return;
  }
  std::vector<std::vector<double>> a;
  std::vector<double> b;
  for (const StageRow& r : rows) {
    const std::array<double, kRenderCoefficients> n = render_counts(r.counters);
    std::vector<double>& row = a.emplace_back();
    for (size_t j : free) row.push_back(r.weight * n[j]);
    b.push_back(r.weight * (r.ns - isolated_ops(m, r.counters)));
  }
  const NnlsFit fit = solve_nnls(a, b);
  const std::vector<double> ls = solve_least_squares(a, b);
  for (size_t k = 0; k < free.size(); ++k) {
    render_coefficient(m, free[k]) = fit.x[k];
    result.unconstrained[free[k]] = ls[k];
    result.at_bound[free[k]] = fit.at_bound[k];
  }
}

// The render_counts columns of the coefficients `names`.
std::vector<size_t> columns(std::initializer_list<const char*> names) {
  std::vector<size_t> out;
  for (const char* name : names) out.push_back(render_coefficient_index(name));
  return out;
}

// The weight of a frame row: sum over frame rows of (w b)^2 = sum over the brick rows `rows` of
// b^2 (a stage's rows before its frames): the frames together count as much as the bricks.
double frame_row_weight(const std::vector<StageRow>& rows,
                        const std::vector<FrameCheck>& frames) {
  double brick_sq = 0, frame_sq = 0;
  for (const StageRow& r : rows) brick_sq += r.ns * r.ns;
  for (const FrameCheck& f : frames) frame_sq += f.fit.measured_ns * f.fit.measured_ns;
  return frame_sq > 0 ? std::sqrt(brick_sq / frame_sq) : 0.0;
}

// The step of `steps` closest to `step`.
size_t nearest_step(const std::vector<double>& steps, double step) {
  size_t best = 0;
  for (size_t k = 1; k < steps.size(); ++k)
    if (std::abs(steps[k] - step) < std::abs(steps[best] - step)) best = k;
  return best;
}

std::string scene_label(const SceneSpec& scene) {
  return scene.name.empty() ? scene.dataset.label() : scene.name;
}
}  // namespace

void summarize_fit(const CostModel& model, CalibrationResult& result) {
  for (FitSummary& s : result.variants) {
    s.rows = 0;
    s.measured_ns = s.predicted_ns = 0;
  }
  for (FitSummary& s : result.scenes) {
    s.rows = 0;
    s.measured_ns = s.predicted_ns = 0;
  }
  result.total = FitSummary{"all", 0, 0, 0};
  double brick_sq = 0, blend_sq = 0, brick_sum = 0;
  size_t bricks = 0, blends = 0;
  // Variant labels start with the scene's name up to the first " | ".
  auto scene_of = [&](size_t variant) -> FitSummary* {
    const std::string& label = result.variants[variant].label;
    const std::string name = label.substr(0, label.find(" | "));
    for (FitSummary& s : result.scenes)
      if (s.label == name) return &s;
    return nullptr;
  };
  for (CalibrationRow& row : result.rows) {
    row.predicted_ns = isolated_ops(model, row.counters);
    const double d = row.predicted_ns - row.ns;
    for (FitSummary* s : {&result.variants[row.variant], scene_of(row.variant), &result.total}) {
      if (!s) continue;
      s->rows += 1;
      s->measured_ns += row.ns;
      s->predicted_ns += row.predicted_ns;
    }
    if (row.counters.bricks_rendered > 0) {
      brick_sq += d * d;
      brick_sum += row.ns;
      ++bricks;
    } else {
      blend_sq += d * d;
      ++blends;
    }
  }
  result.brick_rms_ns = bricks ? std::sqrt(brick_sq / double(bricks)) : 0.0;
  result.brick_mean_ns = bricks ? brick_sum / double(bricks) : 0.0;
  result.blend_rms_ns = blends ? std::sqrt(blend_sq / double(blends)) : 0.0;
}

namespace {

void check_options(const CalibrationOptions& options) {
  const SourceLocation where{"<calibration>", 0, ""};
  if (options.scenes.empty()) throw UserError(where, "no scenes to calibrate on");
  if (options.repeats < 1) throw UserError(SourceLocation{"", 0, "--repeats"}, "must be >= 1");
  if (options.width < 1 || options.height < 1)
    throw UserError(SourceLocation{"", 0, "--size"}, "image size must be >= 1 per side");
  if (options.steps.empty()) throw UserError(where, "no steps to calibrate on");
  for (const SceneSpec& h : options.held_out)
    for (const SceneSpec& c : options.scenes)
      if (scene_label(h) == scene_label(c))
        throw UserError(where, "scene '" + scene_label(h) +
                                   "' is both a calibration scene and a held-out one");
}

// The shared buffers that the variants' bricks are rendered against, at the calibration's
// image size.
struct SharedBuffers {
  SharedBuffers(int width, int height)
      : half_opaque(partly_opaque_buffer(width, height)), opaque(width, height),
        empty(width, height) {
    for (RgbT& p : opaque.pixels()) p = RgbT{0, 0, 0, 0};
  }
  FloatImage half_opaque;
  FloatImage opaque;  // every pixel exactly opaque
  FloatImage empty;
};

// The scene's renderer options at its step, bricks built on one thread.
RendererOptions step_options(const SceneSpec& scene, const VolumeInfo& info) {
  RendererOptions ro = scene.renderer;
  ro.params.step_mm = resolve_step_mm(scene, info);
  ro.build_threads = 1;
  return ro;
}

// A scene at one step as every timing of it renders it: renderer, camera, visible bricks front
// to back and the frame context. Neither copied nor moved: the context points at the camera.
// With `bricks`, the renderer renders on them (resident, built from this source under an equal
// bricks_transparency_key and layout) instead of building its own.
class StepScene {
 public:
  StepScene(const VolumeSource& source, const SceneSpec& scene,
            std::shared_ptr<const BrickedVolume> bricks = nullptr)
      : options(step_options(scene, source.info())),
        renderer(bricks ? Renderer(source, scene.transfer_function, options, std::move(bricks))
                        : Renderer(source, scene.transfer_function, options)),
        camera(make_camera(scene.camera, source.info(), scene.width, scene.height)),
        order(renderer.visible_order(camera)), base(renderer.context(camera)) {}
  StepScene(const StepScene&) = delete;
  StepScene& operator=(const StepScene&) = delete;

  const RendererOptions options;
  const Renderer renderer;
  const Camera camera;
  const std::vector<int64_t> order;
  const FrameContext base;
};

std::string variant_label(const std::string& scene, double step, const RenderParams& p,
                          const char* buffer_name) {
  std::ostringstream label;
  label << scene << " | step " << step << " | shading " << on_off(p.shading.enabled)
        << (p.shading_skip ? "" : " (every segment)") << " | empty skip " << on_off(p.empty_skip)
        << " | buffer " << buffer_name
        << (p.interpolation == Interpolation::Nearest ? " | nearest" : "")
        << (p.classification == Classification::PostClassification ? " | post" : "");
  return label.str();
}

// One brick variant of `at`: its frame context with `params` (skip_opaque on: the opaque
// buffers are there to be skipped) against `buffer`, its summary appended to `variants`.
void add_variant(const StepScene& at, const std::string& name, double step, RenderParams params,
                 const FloatImage& buffer, const char* buffer_name, bool blend_rows,
                 std::vector<VariantTiming>& timings, std::vector<FitSummary>& variants) {
  FrameContext ctx = at.base;
  params.skip_opaque = true;
  ctx.params = params;
  variants.push_back(FitSummary{variant_label(name, step, ctx.params, buffer_name), 0, 0, 0});
  timings.emplace_back(ctx, at.order, buffer, blend_rows, variants.size() - 1);
}

// The variants of a scene at one step (CalibrationOptions), each with its summary appended to
// `variants`. The first has the scene's own settings (but for skip_opaque, which an empty buffer
// does not exercise) and an empty buffer: the frame's bricks and blends, alone.
std::vector<VariantTiming> make_variants(const CalibrationOptions& o, const SharedBuffers& buffers,
                                         const StepScene& at, const std::string& name,
                                         double step, std::vector<FitSummary>& variants) {
  std::vector<VariantTiming> timings;
  auto add = [&](bool shading, bool empty_skip, const FloatImage& buffer, const char* buffer_name,
                 bool blend_rows, bool shading_skip = true) {
    RenderParams p = at.base.params;
    p.shading.enabled = shading;
    p.empty_skip = empty_skip;
    p.shading_skip = shading_skip;
    add_variant(at, name, step, p, buffer, buffer_name, blend_rows, timings, variants);
  };
  const bool shading0 = at.base.params.shading.enabled, empty0 = at.base.params.empty_skip;
  for (const bool shading : {shading0, !shading0}) {
    if (shading != shading0 && !o.vary_shading) continue;
    for (const bool empty_skip : {empty0, !empty0}) {
      if (empty_skip != empty0 && !o.vary_empty_skip) continue;
      // Blending does not depend on the rendering variant: the empty-buffer variants give
      // enough blend rows.
      add(shading, empty_skip, buffers.empty, "empty", true);
      if (o.partly_opaque) add(shading, empty_skip, buffers.half_opaque, "half opaque", false);
      // Shading every segment, transparent ones too: shaded and visible segments part, so
      // the fit can tell the gradient's cost from the compositing's.
      if (shading && o.vary_shading_skip)
        add(shading, empty_skip, buffers.empty, "empty", false, false);
    }
  }
  // Every ray skipped: the bricks' fixed cost and the footprint's ray set-up alone. Shading
  // and empty skipping do not matter without rays, so once per step.
  if (o.fully_opaque) add(shading0, empty0, buffers.opaque, "opaque", false);
  return timings;
}

// A brick variant of a segment kind: what it changes of the scene's settings.
enum class KindVariant {
  Own,                 // nothing
  ShadingOff,          // segments alone
  EverySegmentShaded,  // shading on, its skip off: shaded and visible segments part
  EmptySkipToggled,    // segments classified in empty space, or not: visible ones a less or
                       // greater part of them
};

// A kind of segment that the cost model prices by coefficients of its own (CostModel: the
// nearest and post-classified segments), and how the calibration times it: per step, a few
// brick variants against the empty buffer (no rays skipped: the rays' and bricks' costs are the
// base rows' already) and the scene's whole frames, all of the kind, and one more stage of the
// fit on those rows alone, less what the stages before price of them.
struct SegmentKind {
  const char* name;                 // in labels: "SCENE (nearest)"
  bool CalibrationOptions::*timed;  // whether the calibration times it
  void (*apply)(RenderParams&);     // the scene's settings made the kind's
  // Whether the kind's renderer differs from the scene's (classification tables, and the
  // empty-space maps and culling that follow from them): then it has its own StepScene.
  bool own_renderer;
  uint64_t WorkCounters::*counter;  // non-zero on the kind's rows only
  std::array<KindVariant, 3> variants;
  std::array<const char*, 2> coefficients;  // the kind's stage's
};

const std::array<SegmentKind, 2> kSegmentKinds{{
    // Nearest samples read one voxel, nearest gradients three floats: segments and shaded
    // segments cost otherwise; the shading-skip-off variant parts the two.
    {"nearest", &CalibrationOptions::vary_interpolation,
     [](RenderParams& p) { p.interpolation = Interpolation::Nearest; }, false,
     &WorkCounters::nearest_segments,
     {KindVariant::Own, KindVariant::ShadingOff, KindVariant::EverySegmentShaded},
     {"per_nearest_segment", "per_nearest_shaded_segment"}},
    // Post-classification looks a segment up in a 1D table: segments and visible segments
    // (its colour) cost otherwise; empty skipping toggled parts the two.
    {"post", &CalibrationOptions::vary_classification,
     [](RenderParams& p) { p.classification = Classification::PostClassification; }, true,
     &WorkCounters::post_segments,
     {KindVariant::Own, KindVariant::ShadingOff, KindVariant::EmptySkipToggled},
     {"per_post_segment", "per_post_visible_segment"}},
}};

// The kind of work `c` is of: an index into kSegmentKinds, or kSegmentKinds.size() for none
// (the base kind: trilinear, pre-integrated). The calibration renders no row of two kinds.
size_t kind_of(const WorkCounters& c) {
  size_t kind = kSegmentKinds.size();
  for (size_t k = 0; k < kSegmentKinds.size(); ++k) {
    if (c.*kSegmentKinds[k].counter == 0) continue;
    SL_CHECK_EQ(kind, kSegmentKinds.size());
    kind = k;
  }
  return kind;
}

// The brick variants of `kind` on `at` (the kind's StepScene, or the scene's).
void add_kind_variants(const SegmentKind& kind, const SharedBuffers& buffers, const StepScene& at,
                       const std::string& name, double step, std::vector<VariantTiming>& timings,
                       std::vector<FitSummary>& variants) {
  for (const KindVariant v : kind.variants) {
    RenderParams p = at.base.params;
    kind.apply(p);
    switch (v) {
      case KindVariant::Own: break;
      case KindVariant::ShadingOff: p.shading.enabled = false; break;
      case KindVariant::EverySegmentShaded:
        p.shading.enabled = true;
        p.shading_skip = false;
        break;
      case KindVariant::EmptySkipToggled: p.empty_skip = !p.empty_skip; break;
    }
    add_variant(at, name, step, p, buffers.empty, "empty", false, timings, variants);
  }
}

// The measured time of the rows of `variant` from row `first` on.
double variant_ns(const std::vector<CalibrationRow>& rows, size_t first, size_t variant) {
  double ns = 0;
  for (size_t r = first; r < rows.size(); ++r)
    if (rows[r].variant == variant) ns += rows[r].ns;
  return ns;
}

double seconds_since(Clock::time_point t0) { return ns_between(t0, Clock::now()) * 1e-9; }

// A held-out scene: its frames, timed after the fit.
struct HeldOut {
  SceneSpec scene;
  std::unique_ptr<VolumeSource> source;
  std::unique_ptr<StepScene> at;  // the frames' context points into it
  std::optional<FrameTimer> frames;
};

// The whole calibration, step by step: calibrate() runs it once.
class Calibration {
 public:
  explicit Calibration(const CalibrationOptions& options)
      : o_(options), buffers_(options.width, options.height) {}

  CalibrationResult run() {
    for (size_t s = 0; s < o_.scenes.size(); ++s) prepare_scene(s);
    time_passes();
    for (const std::unique_ptr<StepMeasure>& m : steps_) collect_step(*m);
    fit();
    time_held_out();
    for (std::vector<FrameCheck>* set : {&result_.frame_rows, &result_.frames,
                                         &result_.held_out_frames, &result_.oversubscribed})
      for (FrameCheck& f : *set) f.fit.predicted_ns = result_.model.render_ops(f.counters);
    return std::move(result_);
  }

 private:
  // One scene at one step: what is timed of it, built before the first pass. Neither copied
  // nor moved (the timings point into the scenes).
  struct StepMeasure {
    SceneSpec scene;
    std::string name;
    bool check = false;  // the step of the whole-frame check and the micro-benchmarks
    std::unique_ptr<StepScene> at;
    std::vector<std::unique_ptr<StepScene>> kind_scenes;
    std::vector<VariantTiming> timings;
    size_t own_variant = 0;  // index in result_.variants of the scene's own settings
    std::unique_ptr<FrameTimer> frames;
    std::vector<std::unique_ptr<FrameTimer>> kind_frames;
    std::unique_ptr<FrameTimer> oversubscribed;
    double seconds = 0;  // spent timing it, over all passes
    double bricks_step = 0;  // the earlier step whose bricks `at` renders on, else 0
  };

  void progress(const std::string& line) const {
    if (o_.progress) o_.progress(line);
  }

  // Every step of calibration scene `s`, ready to time.
  void prepare_scene(size_t s) {
    SceneSpec scene = o_.scenes[s];
    scene.width = o_.width;
    scene.height = o_.height;
    std::string name = scene_label(scene);
    // Two scenes of one name would share a summary; keep them apart.
    for (const FitSummary& other : result_.scenes)
      if (other.label == name) name += " #" + std::to_string(s + 1);
    result_.scenes.push_back(FitSummary{name, 0, 0, 0});
    const VolumeSource& source = *sources_.emplace_back(open_dataset(scene.dataset));
    scene_bricks_.clear();
    // The micro-benchmarks use the frame at the step closest to the scene's own.
    // So does the whole-frame check, which the render fit leaves out (its frame rows are the
    // frames at the other steps).
    const size_t check_step = nearest_step(o_.steps, scene.step);
    for (size_t k = 0; k < o_.steps.size(); ++k) {
      const double step = o_.steps[k];
      if (!(step > 0) || !std::isfinite(step))
        throw UserError(SourceLocation{"<calibration>", 0, ""},
                        "calibration steps must be finite and > 0");
      scene.step = step;
      prepare_step(*steps_.emplace_back(std::make_unique<StepMeasure>()), scene, name, source,
                   k == check_step);
    }
  }

  // The brick variants and whole frames of a scene at its step; at the check's step also the
  // oversubscribed frames.
  void prepare_step(StepMeasure& m, const SceneSpec& scene, const std::string& name,
                    const VolumeSource& source, bool check) {
    m.scene = scene;
    m.name = name;
    m.check = check;
    m.at = step_scene(source, scene, &m.bricks_step);
    const StepScene& at = *m.at;
    m.own_variant = result_.variants.size();
    m.timings = make_variants(o_, buffers_, at, name, scene.step, result_.variants);
    m.frames = std::make_unique<FrameTimer>(name, scene.step, at.base, at.order, scene.width,
                                            scene.height);
    // Each segment kind's variants and frames: rows of its stage of the fit, or, at the check's
    // step, checks of it ("SCENE (nearest)").
    for (const SegmentKind& kind : kSegmentKinds) {
      if (!(o_.*kind.timed)) continue;
      const StepScene* own = &at;
      if (kind.own_renderer) {
        SceneSpec spec = scene;
        kind.apply(spec.renderer.params);
        own = m.kind_scenes.emplace_back(step_scene(source, spec, nullptr)).get();
      }
      add_kind_variants(kind, buffers_, *own, name, scene.step, m.timings, result_.variants);
      FrameContext ctx = own->base;
      kind.apply(ctx.params);
      m.kind_frames.push_back(std::make_unique<FrameTimer>(name + " (" + kind.name + ")",
                                                           scene.step, ctx, own->order,
                                                           scene.width, scene.height));
    }
    if (check && o_.oversubscribed_threads > 0)
      m.oversubscribed = std::make_unique<FrameTimer>(
          name, scene.step, at.base, at.order, scene.width, scene.height,
          std::vector<int>{o_.oversubscribed_threads});
  }

  // The scene at a step, on bricks built for an earlier step of the same scene where they are
  // equal (every step but the first, as a rule: which cells are transparent does not depend on
  // the step), so that the calibration holds one set of bricks per scene and classification.
  // Sets *bricks_step (if given) to the step whose bricks it shares, else 0.
  std::unique_ptr<StepScene> step_scene(const VolumeSource& source, const SceneSpec& spec,
                                        double* bricks_step) {
    const RendererOptions ro = step_options(spec, source.info());
    if (ro.bricks != BrickStorage::Resident) return std::make_unique<StepScene>(source, spec);
    const std::string key =
        bricks_transparency_key(source.info(), spec.transfer_function, ro.params) + "\n" +
        bricks_layout_key(ro);
    for (const SceneBricks& b : scene_bricks_)
      if (b.key == key) {
        if (bricks_step) *bricks_step = b.step;
        return std::make_unique<StepScene>(source, spec, b.bricks);
      }
    std::unique_ptr<StepScene> at = std::make_unique<StepScene>(source, spec);
    scene_bricks_.push_back(SceneBricks{key, spec.step, at->renderer.shared_volume()});
    return at;
  }

  // Passes interleaved over every scene, step and variant, whole frames between them: each
  // brick's and frame's repeats are spread over the whole calibration, so that a spell of load
  // from other processes (or of contended shared caches, which can last tens of seconds) spoils
  // few of any one's repeats, and the least of them, of bricks and frames alike, comes from the
  // quiet moments. (Timed step by step, a slow spell during one step inflated all its rows: the
  // model then priced the frames of calibration scenes up to 17 % high.)
  void time_passes() {
    for (int pass = 0; pass < o_.repeats; ++pass) {
      const Clock::time_point t0 = Clock::now();
      for (const std::unique_ptr<StepMeasure>& m : steps_) {
        const Clock::time_point s0 = Clock::now();
        for (VariantTiming& t : m->timings) t.pass();
        m->frames->time();
        for (const std::unique_ptr<FrameTimer>& f : m->kind_frames) f->time();
        if (m->oversubscribed) m->oversubscribed->time();
        m->seconds += seconds_since(s0);
      }
      progress("pass " + std::to_string(pass + 1) + " of " + std::to_string(o_.repeats) +
               " over every scene and step, " + std::to_string(seconds_since(t0)) + " s");
    }
  }

  // The rows and frames of one step, timed; at the check's step the communication benchmarks
  // then.
  void collect_step(const StepMeasure& m) {
    const size_t rows_before = result_.rows.size();
    for (const VariantTiming& t : m.timings) t.append_rows(result_.rows);
    std::ostringstream line;
    line << m.name << ": step " << m.scene.step << " (" << m.at->options.params.step_mm
         << " mm), " << m.at->order.size() << " bricks, " << (result_.rows.size() - rows_before)
         << " rows, " << m.seconds << " s";
    if (m.bricks_step > 0) line << ", on the bricks of step " << m.bricks_step;
    progress(line.str());
    std::vector<FrameCheck> checks = m.frames->result();
    if (m.at->base.params.shading_skip)  // else the own variant is not the frame's work
      for (FrameCheck& c : checks)
        c.bricks_alone_ns = variant_ns(result_.rows, rows_before, m.own_variant);
    for (const std::unique_ptr<FrameTimer>& f : m.kind_frames) {
      const std::vector<FrameCheck> k = f->result();
      checks.insert(checks.end(), k.begin(), k.end());
    }
    std::vector<FrameCheck>& into = m.check ? result_.frames : result_.frame_rows;
    into.insert(into.end(), checks.begin(), checks.end());
    if (m.oversubscribed) {
      const std::vector<FrameCheck> over = m.oversubscribed->result();
      result_.oversubscribed.insert(result_.oversubscribed.end(), over.begin(), over.end());
    }
    if (!m.check) return;
    const Clock::time_point t1 = Clock::now();
    const StepScene& at = *m.at;
    const FloatImage frame = at.renderer.render(at.camera, 1);
    communication_benchmarks(frame, at.options.params.opaque_transmittance(), o_.repeats, micro_);
    poll_benchmark(at.base, at.order, m.scene.width, m.scene.height, o_.repeats, poll_);
    progress(m.name + ": communication micro-benchmarks, " + std::to_string(seconds_since(t1)) +
             " s");
  }

  void fit() {
    fit_render();
    set_micro_coefficients();
    summarize_fit(result_.model, result_);
  }

  // The render fit, after per_brick_in_frame (which the frame rows then leave out). In three
  // stages, each on the rows that time its coefficients alone or with those of the stages
  // before: blending on the blend rows (a frame blends each footprint pixel once, so its rows
  // cannot tell blending from footprint pixels); per_brick and per_footprint_pixel on the bricks
  // with no ray marched (every ray skipped, as behind the fully opaque buffers: a scene's frames
  // all have the same bricks and footprints, so they cannot tell those two apart); the marching
  // coefficients on the other bricks and the frames, trilinear and pre-integrated ones. Then one
  // stage per segment kind (kSegmentKinds), on its bricks and frames.
  void fit_render() {
    CostModel& m = result_.model;
    FrameTermFit& frame_fit = result_.frame_term;
    m.per_brick_in_frame = per_brick_in_frame(result_.frame_rows, frame_fit);
    constexpr size_t kBase = kSegmentKinds.size();
    // Per kind, and last the base kind's.
    std::array<std::vector<StageRow>, kBase + 1> marched;
    std::array<std::vector<FrameCheck>, kBase + 1> frames;
    std::vector<StageRow> blends, unmarched;
    for (const CalibrationRow& row : result_.rows) {
      const WorkCounters& c = row.counters;
      (c.bricks_rendered == 0  ? blends
       : c.bricks_marched == 0 ? unmarched
                               : marched[kind_of(c)])
          .push_back(StageRow{c, row.ns, 1.0});
    }
    for (const FrameCheck& f : result_.frame_rows) frames[kind_of(f.counters)].push_back(f);
    frame_fit.rows = result_.frame_rows.size();
    // Against every base brick row, marched or not, as before the kinds' stages.
    std::vector<StageRow> bricks = unmarched;
    bricks.insert(bricks.end(), marched[kBase].begin(), marched[kBase].end());
    frame_fit.weight = frame_row_weight(bricks, frames[kBase]);
    add_frame_rows(frames[kBase], frame_fit.weight, marched[kBase]);
    fit_stage(blends, columns({"per_pixel_blended"}), m, result_);
    fit_stage(unmarched, columns({"per_brick", "per_footprint_pixel"}), m, result_);
    fit_stage(marched[kBase],
              columns({"per_marched_brick", "per_ray", "per_segment", "per_empty_segment",
                       "per_empty_leap", "per_shaded_segment", "per_visible_segment",
                       "per_lit_segment", "per_swept_cell", "per_shaded_swept_cell"}),
              m, result_);
    for (size_t k = 0; k < kBase; ++k) fit_kind(kSegmentKinds[k], marched[k], frames[k]);
  }

  // A segment kind's stage: its two coefficients on its bricks `rows` and frames (weighted
  // against them as the base frames are), less what the coefficients fitted before price of
  // them (rays, leaps and the work the kind does not change cost what they cost whatever the
  // kind). A kind the calibration did not time is priced like the base kind, as a cost-model
  // file without its coefficients is (CostModel::load): at 0 its work would be free.
  void fit_kind(const SegmentKind& kind, std::vector<StageRow> rows,
                const std::vector<FrameCheck>& frames) {
    CostModel& m = result_.model;
    const std::vector<size_t> free = columns({kind.coefficients[0], kind.coefficients[1]});
    if (rows.empty() && frames.empty()) {
      const CostModel base = m.as_base_kinds();
      for (const char* name : kind.coefficients)
        *coefficient_field(m, name) = *coefficient_field(base, name);
      return;
    }
    add_frame_rows(frames, frame_row_weight(rows, frames), rows);
    fit_stage(rows, free, m, result_);
  }

  // Frames as rows of a stage, less the in-frame term (per_brick_in_frame, fitted before).
  void add_frame_rows(const std::vector<FrameCheck>& frames, double weight,
                      std::vector<StageRow>& rows) const {
    const CostModel& m = result_.model;
    for (const FrameCheck& f : frames)
      rows.push_back(StageRow{
          f.counters,
          f.fit.measured_ns - m.per_brick_in_frame * double(f.counters.bricks_rendered),
          weight});
  }

  // The communication side's coefficients are the micro-benchmarks' ns per unit.
  void set_micro_coefficients() {
    micro_.add("communication thread wake-up (its CPU time)", "per_poll", "wake-up",
               poll_.wakeups, poll_.poll_ns);
    micro_.add("render threads' extra CPU per wake-up", "", "wake-up", poll_.render_extra_wakeups,
               poll_.render_extra_ns);
    for (const std::string& key : micro_.order) {
      const MicroBenchmark& mb = micro_.by_name.at(key);
      result_.micro.push_back(mb);
      if (mb.coefficient.empty()) continue;
      double* field = coefficient_field(result_.model, mb.coefficient);
      SL_CHECK(field != nullptr);
      *field = mb.ns_per_unit();
    }
    result_.lzo_size_ratio =
        micro_.lzo_raw_bytes > 0 ? micro_.lzo_encoded_bytes / micro_.lzo_raw_bytes : 0;
  }

  std::vector<HeldOut> prepare_held_out() const {
    std::vector<HeldOut> held_out;
    for (const SceneSpec& spec : o_.held_out) {
      HeldOut& h = held_out.emplace_back();
      h.scene = spec;
      h.scene.width = o_.width;
      h.scene.height = o_.height;
      h.source = open_dataset(h.scene.dataset);
      h.at = std::make_unique<StepScene>(*h.source, h.scene);
      h.frames.emplace(scene_label(h.scene), h.scene.step, h.at->base, h.at->order,
                       h.scene.width, h.scene.height);
    }
    return held_out;
  }

  // Held out: measured only now that every coefficient is fitted, so nothing of theirs can
  // reach the fit. Their frames are all there is to time, so three times the repeats, round
  // robin over the scenes to spread them.
  void time_held_out() {
    std::vector<HeldOut> held_out = prepare_held_out();
    if (held_out.empty()) return;
    const Clock::time_point t0 = Clock::now();
    for (int pass = 0; pass < 3 * o_.repeats; ++pass)
      for (HeldOut& h : held_out) h.frames->time();
    for (const HeldOut& h : held_out) {
      const std::vector<FrameCheck> checks = h.frames->result();
      result_.held_out_frames.insert(result_.held_out_frames.end(), checks.begin(),
                                     checks.end());
    }
    progress("held-out scenes: whole frames, " + std::to_string(seconds_since(t0)) + " s");
  }

  const CalibrationOptions& o_;
  const SharedBuffers buffers_;
  std::vector<std::unique_ptr<VolumeSource>> sources_;  // the calibration scenes' datasets
  std::vector<std::unique_ptr<StepMeasure>> steps_;     // scene by scene, step by step
  // The bricks of the scene being prepared, by what they depend on (step_scene).
  struct SceneBricks {
    std::string key;
    double step;  // the step they were built for
    std::shared_ptr<const BrickedVolume> bricks;
  };
  std::vector<SceneBricks> scene_bricks_;
  CalibrationResult result_;
  MicroTotals micro_;
  PollTotals poll_;
};

}  // namespace

CalibrationResult calibrate(const CalibrationOptions& options) {
  check_options(options);
  return Calibration(options).run();
}

}  // namespace sortlast::sim
