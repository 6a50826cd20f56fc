#include "sim/mpi/mpi_backend.h"

#include <mpi.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <functional>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include "kernel/cluster/communicator.h"
#include "kernel/cluster/decomposition.h"
#include "kernel/cluster/direct_send.h"
#include "kernel/cluster/node_frame.h"
#include "kernel/cluster/strategies/algorithms.h"
#include "kernel/render/compositing.h"
#include "kernel/render/image.h"
#include "kernel/util/error.h"
#include "kernel/util/host.h"
#include "sim/results.h"
#include "sim/runner.h"
#include "sim/simulation.h"
#include "sim/timeline.h"
#include "sim/transport/mpi_communicator.h"

namespace sortlast::sim {

namespace {

namespace fs = std::filesystem;

constexpr int kFloatTileTag = 100;  // untimed: owners' float tiles to rank 0 for the EXR image

constexpr int kClockTag = 101;

// Seconds on this host's monotonic clock (CLOCK_MONOTONIC through steady_clock), whose origin
// every process of one machine shares. MPI_Wtime is not used: Open MPI counts it from each
// process's MPI_Init, so two ranks of one machine would need an estimated offset.
double monotonic_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// Whether this rank runs on rank 0's machine (same processor name), so that its monotonic clock
// is rank 0's and no offset is estimated.
bool on_rank0_host() {
  char name[MPI_MAX_PROCESSOR_NAME + 1] = {};
  int length = 0;
  check_mpi(MPI_Get_processor_name(name, &length), "MPI_Get_processor_name");
  char root[MPI_MAX_PROCESSOR_NAME + 1] = {};
  if (world_rank() == 0) std::memcpy(root, name, sizeof root);
  check_mpi(MPI_Bcast(root, MPI_MAX_PROCESSOR_NAME + 1, MPI_CHAR, 0, MPI_COMM_WORLD), "MPI_Bcast");
  return std::strcmp(root, name) == 0;
}

// This rank's monotonic clock minus rank 0's: exactly 0 on rank 0's machine; on another, estimated
// as NTP does from the fastest of 20 round trips with rank 0, within half that round trip. (The
// estimate on one machine was off by up to half a round trip too, and with ranks outnumbering
// cores a round trip can take a scheduler slice: a rank's render then seemed to end after the
// frame that waited for it.)
double clock_offset() {
  const int rank = world_rank(), size = world_size();
  const int remote = on_rank0_host() ? 0 : 1;
  std::vector<int> remotes(size_t(size), 0);
  check_mpi(MPI_Gather(&remote, 1, MPI_INT, remotes.data(), 1, MPI_INT, 0, MPI_COMM_WORLD),
            "MPI_Gather");
  double offset = 0;
  if (rank == 0) {
    for (int peer = 1; peer < size; ++peer) {
      if (!remotes[size_t(peer)]) continue;
      double best_rtt = 1e30, best = 0;
      for (int i = 0; i < 20; ++i) {
        double peer_time = 0;
        const double t0 = monotonic_s();
        check_mpi(MPI_Send(&t0, 1, MPI_DOUBLE, peer, kClockTag, MPI_COMM_WORLD), "MPI_Send");
        check_mpi(MPI_Recv(&peer_time, 1, MPI_DOUBLE, peer, kClockTag, MPI_COMM_WORLD,
                           MPI_STATUS_IGNORE),
                  "MPI_Recv");
        const double t1 = monotonic_s();
        if (t1 - t0 < best_rtt) {
          best_rtt = t1 - t0;
          best = peer_time - (t0 + t1) / 2;
        }
      }
      check_mpi(MPI_Send(&best, 1, MPI_DOUBLE, peer, kClockTag, MPI_COMM_WORLD), "MPI_Send");
    }
  } else if (remote) {
    for (int i = 0; i < 20; ++i) {
      double t = 0;
      check_mpi(MPI_Recv(&t, 1, MPI_DOUBLE, 0, kClockTag, MPI_COMM_WORLD, MPI_STATUS_IGNORE),
                "MPI_Recv");
      t = monotonic_s();
      check_mpi(MPI_Send(&t, 1, MPI_DOUBLE, 0, kClockTag, MPI_COMM_WORLD), "MPI_Send");
    }
    check_mpi(MPI_Recv(&offset, 1, MPI_DOUBLE, 0, kClockTag, MPI_COMM_WORLD, MPI_STATUS_IGNORE),
              "MPI_Recv");
  }
  return offset;
}

// One rank's measurements of one frame: times in seconds on rank 0's clock (monotonic_s minus
// the rank's clock_offset), so that the ranks' events can be ordered.
struct LocalFrame {
  double start = 0;  // leaving the frame's start barrier
  double render_end = 0;
  double tile_done = -1;  // -1: the rank owns an empty tile
  double frame_end = 0;   // rank 0 only
  double occlusion_busy = 0;
  uint64_t bytes_sent = 0, bytes_received = 0;
  uint64_t span_pixels_sent = 0, span_bytes_sent = 0;
  uint64_t span_messages = 0, span_pixels_applied = 0, span_pixels_forwarded = 0;
  uint64_t dark_span_pixels_sent = 0, dark_span_pixels_applied = 0;
  WorkCounters work;
};

// LocalFrame as a flat array of doubles for MPI_Gather (counters are far below 2^53): fourteen
// times and totals, then every work counter in work_counter_fields() order.
constexpr int kPackedTotals = 14;
constexpr int kPacked = kPackedTotals + int(kWorkCounterCount);
std::vector<double> pack(const LocalFrame& f) {
  std::vector<double> v = {f.start,
                           f.render_end,
                           f.tile_done,
                           f.frame_end,
                           f.occlusion_busy,
                           double(f.bytes_sent),
                           double(f.bytes_received),
                           double(f.span_pixels_sent),
                           double(f.span_bytes_sent),
                           double(f.span_messages),
                           double(f.span_pixels_applied),
                           double(f.span_pixels_forwarded),
                           double(f.dark_span_pixels_sent),
                           double(f.dark_span_pixels_applied)};
  for (const WorkCounterField& c : work_counter_fields()) v.push_back(double(f.work.*c.member));
  SL_CHECK_EQ(v.size(), size_t(kPacked));
  return v;
}

LocalFrame unpack(const double* v) {
  LocalFrame f;
  f.start = v[0];
  f.render_end = v[1];
  f.tile_done = v[2];
  f.frame_end = v[3];
  f.occlusion_busy = v[4];
  f.bytes_sent = uint64_t(v[5]);
  f.bytes_received = uint64_t(v[6]);
  f.span_pixels_sent = uint64_t(v[7]);
  f.span_bytes_sent = uint64_t(v[8]);
  f.span_messages = uint64_t(v[9]);
  f.span_pixels_applied = uint64_t(v[10]);
  f.span_pixels_forwarded = uint64_t(v[11]);
  f.dark_span_pixels_sent = uint64_t(v[12]);
  f.dark_span_pixels_applied = uint64_t(v[13]);
  const double* counters = v + kPackedTotals;
  for (const WorkCounterField& c : work_counter_fields()) f.work.*c.member = uint64_t(*counters++);
  return f;
}

// What the frame leaves for the row and the images (rank 0).
struct FrameOutput {
  LocalFrame local;
  TileImage float_tile;  // this rank's composited float tile
  Image8 frame;          // rank 0
  std::optional<PlannerChoice> planner;  // "auto": what the planner chose, and its prices
  std::vector<PhaseInterval> timeline;   // this rank's, when asked (times on rank 0's clock)
};

void inject_fault_if_asked(int rank) {
  const char* v = std::getenv("SORTLAST_MPI_FAIL_RANK");
  if (v && std::atoi(v) == rank)
    throw InternalError("rank " + std::to_string(rank) +
                        ": failing inside the frame as SORTLAST_MPI_FAIL_RANK asks (test hook)");
}

// One frame on this rank, from the start barrier to the last message it owes.
// `timeline`: record this rank's phase intervals, as frame `frame_index`.
FrameOutput run_frame(const Configuration& config, const Renderer& renderer,
                      const Decomposition& decomposition, const Camera& camera, bool first,
                      double offset, const std::optional<CompositingPrices>& prices,
                      bool timeline, int frame_index) {
  const int rank = world_rank();
  FrameContext ctx = renderer.context(camera);
  if (config.occlusion.enabled) ctx.params.skip_opaque = true;  // as in the simulator
  const DirectSendPlan plan = make_direct_send_plan(decomposition, camera,
                                                    renderer.volume().info().spacing,
                                                    ctx.params.opaque_transmittance());
  const std::vector<int64_t> mine =
      decomposition.bricks_by_node(renderer.visible_order(camera))[size_t(rank)];
  NodeFrameSettings settings;
  // Every rank resolves the same name, so an unknown one fails them all before any message.
  settings.compositing =
      &compositing_strategy(config.compositing.algorithm, config.compositing.algorithm_where);
  if (settings.compositing == &radix_k_strategy())
    check_radix_k(config.compositing.radix_k, config.cluster.nodes, config.compositing.k_where);
  settings.direct_send = {config.compositing.encoding(), 0, config.compositing.pixels,
                          config.compositing.radix_k, prices};
  settings.occlusion = config.occlusion.enabled;
  settings.threshold = config.occlusion.threshold;
  settings.propagation = config.occlusion.propagation;
  settings.schedule = config.occlusion.schedule;
  settings.threads = config.cluster.cores_per_node;
  MpiCommunicator comm(MPI_COMM_WORLD);
  const auto clock = [offset] { return monotonic_s() - offset; };
  FrameOutput out;
  std::optional<MeasuredRecorder> recorder;
  if (timeline) {
    recorder.emplace(comm, clock, out.timeline, frame_index, rank);
    settings.on_step = [&](CompositingStep step) { recorder->step(step); };
  }

  check_mpi(MPI_Barrier(MPI_COMM_WORLD), "MPI_Barrier");
  NodeFrameResult r = run_node_frame(
      recorder ? static_cast<Communicator&>(*recorder) : comm, ctx, plan, mine, settings, clock,
      [&] {
        if (first) inject_fault_if_asked(rank);
      });
  if (recorder) {
    recorder->finish();
    // The render threads' interval (one per node: they start and end together).
    out.timeline.insert(out.timeline.begin(),
                        PhaseInterval{frame_index, rank, ActorKind::Render, 0, Phase::Render,
                                      r.times.start, r.times.render_end, -1});
  }
  if (settings.compositing == &auto_strategy())
    out.planner = plan_compositing(plan, settings.direct_send);
  LocalFrame& m = out.local;
  m.start = r.times.start;
  m.render_end = r.times.render_end;
  m.tile_done = r.times.tile_done;
  m.frame_end = r.times.frame_end;
  m.occlusion_busy = r.times.occlusion_busy;
  m.work = r.work;
  m.bytes_sent = comm.counters().bytes_sent;
  m.bytes_received = comm.counters().bytes_received;
  m.span_pixels_sent = r.spans.span_pixels_sent;
  m.span_bytes_sent = r.spans.bytes_sent;
  m.span_messages = r.spans.messages_sent;
  m.span_pixels_applied = r.spans.span_pixels_applied;
  m.span_pixels_forwarded = r.spans.span_pixels_forwarded;
  m.dark_span_pixels_sent = r.spans.dark_span_pixels_sent;
  m.dark_span_pixels_applied = r.spans.dark_span_pixels_applied;
  out.float_tile = std::move(r.tile);
  if (r.frame) out.frame = std::move(*r.frame);
  return out;
}

// The ranks' float tiles, assembled on rank 0 (outside the measured time). Each rank sends
// its tile's rect first: which rank holds which part of the frame is the compositing
// strategy's choice (direct send's bands, binary swap's halves, the tree's whole frame).
FloatImage gather_float_frame(const TileImage& mine, int width, int height) {
  const int rank = world_rank(), size = world_size();
  auto bytes_of = [](const Rect& r) { return int(size_t(r.area()) * sizeof(RgbT)); };
  if (rank != 0) {
    const Rect& r = mine.rect();
    int rect[4] = {r.x0, r.y0, r.x1, r.y1};
    if (r.empty()) rect[0] = rect[1] = rect[2] = rect[3] = 0;
    check_mpi(MPI_Send(rect, 4, MPI_INT, 0, kFloatTileTag, MPI_COMM_WORLD), "MPI_Send");
    if (!r.empty())
      check_mpi(MPI_Send(mine.pixels().data(), bytes_of(r), MPI_BYTE, 0, kFloatTileTag,
                         MPI_COMM_WORLD),
                "MPI_Send");
    return {};
  }
  FloatImage frame(width, height);
  composite_under(frame.as_tile(), mine, -1.0f);
  for (int r = 1; r < size; ++r) {
    int rect[4];
    check_mpi(MPI_Recv(rect, 4, MPI_INT, r, kFloatTileTag, MPI_COMM_WORLD, MPI_STATUS_IGNORE),
              "MPI_Recv");
    TileImage tile(Rect{rect[0], rect[1], rect[2], rect[3]});
    if (tile.rect().empty()) continue;
    check_mpi(MPI_Recv(tile.pixels().data(), bytes_of(tile.rect()), MPI_BYTE, r,
                       kFloatTileTag, MPI_COMM_WORLD, MPI_STATUS_IGNORE),
              "MPI_Recv");
    composite_under(frame.as_tile(), tile, -1.0f);
  }
  return frame;
}

// When the first rank left the start barrier (as the simulator's frame starts with its first
// node).
double frame_start(const std::vector<LocalFrame>& ranks) {
  double start = ranks[0].start;
  for (const LocalFrame& f : ranks) start = std::min(start, f.start);
  return start;
}

// Rank 0: the row of one repetition from every rank's measurements (times as in the
// simulator's summarize: the slowest rank decides each phase's end).
ResultRow row_of(const Configuration& config, const Camera& camera, double step_mm,
                 const std::vector<std::vector<LocalFrame>>& frames) {
  ResultRow row = configuration_row(config, step_mm, camera.width(), camera.height());
  row.fidelity = "measured";  // a real run models nothing
  row.backend = "mpi";
  double latency = 0;
  for (const std::vector<LocalFrame>& ranks : frames) {
    for (const LocalFrame& f : ranks) {
      row.bytes_sent += f.bytes_sent;
      row.bytes_received += f.bytes_received;
      row.occlusion_span_pixels += f.span_pixels_sent;
      row.occlusion_span_bytes += f.span_bytes_sent;
      row.occlusion_span_messages += f.span_messages;
      row.occlusion_span_pixels_applied += f.span_pixels_applied;
      row.occlusion_span_pixels_forwarded += f.span_pixels_forwarded;
      row.occlusion_dark_span_pixels += f.dark_span_pixels_sent;
      row.occlusion_dark_span_pixels_applied += f.dark_span_pixels_applied;
      row.work += f.work;
    }
    latency += ranks[0].frame_end - frame_start(ranks);
  }
  const std::vector<LocalFrame>& last = frames.back();
  const double start = frame_start(last);
  double render_end = 0, last_tile = 0, busy = 0;
  for (const LocalFrame& f : last) {
    render_end = std::max(render_end, f.render_end - start);
    if (f.tile_done >= 0) last_tile = std::max(last_tile, f.tile_done - start);
    busy = std::max(busy, f.occlusion_busy);
  }
  row.frame_time_s = last[0].frame_end - start;
  row.render_s = render_end;
  row.occlusion_exchange_s = busy;
  row.compositing_s = std::max(0.0, last_tile - render_end);
  row.gather_s = std::max(0.0, row.frame_time_s - std::max(last_tile, render_end));
  row.latency_s = latency / double(frames.size());
  // Frames are separated by barriers, so the throughput of a sequence is that of its latency.
  row.throughput_fps = frames.size() == 1 ? 0 : 1.0 / row.latency_s;
  return row;
}

// One repetition of a configuration's camera path; rank 0 gets the row and the last frame.
struct Repetition {
  ResultRow row;
  FloatImage composited;
  Image8 frame;
  std::vector<PhaseInterval> timeline;  // rank 0, when asked: every rank's, from the first start
};

// Every rank's phase intervals of one frame, on rank 0 (empty elsewhere): 8 doubles each.
std::vector<PhaseInterval> gather_timeline(const std::vector<PhaseInterval>& mine) {
  constexpr int kFields = 8;
  std::vector<double> packed;
  for (const PhaseInterval& i : mine)
    packed.insert(packed.end(), {double(i.frame), double(i.node), double(int(i.actor)),
                                 double(i.core), double(int(i.phase)), i.start, i.end,
                                 double(i.peer)});
  const int size = world_size(), count = int(packed.size());
  std::vector<int> counts(static_cast<size_t>(size)), displs(static_cast<size_t>(size));
  check_mpi(MPI_Gather(&count, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, MPI_COMM_WORLD),
            "MPI_Gather");
  int total = 0;
  for (int r = 0; r < size; ++r) {
    displs[size_t(r)] = total;
    total += counts[size_t(r)];
  }
  std::vector<double> all(size_t(world_rank() == 0 ? total : 0));
  check_mpi(MPI_Gatherv(packed.data(), count, MPI_DOUBLE, all.data(), counts.data(),
                        displs.data(), MPI_DOUBLE, 0, MPI_COMM_WORLD),
            "MPI_Gatherv");
  std::vector<PhaseInterval> out;
  for (size_t k = 0; k + kFields <= all.size(); k += kFields)
    out.push_back(PhaseInterval{int(all[k]), int(all[k + 1]), ActorKind(int(all[k + 2])),
                                int(all[k + 3]), Phase(int(all[k + 4])), all[k + 5], all[k + 6],
                                int(all[k + 7])});
  return out;
}

Repetition run_repetition(const Configuration& config, const PreparedScene& scene,
                          const std::vector<Camera>& cameras, bool first, bool keep_images,
                          double offset, const std::optional<CompositingPrices>& prices,
                          bool timeline) {
  const int size = world_size();
  const Decomposition decomposition(scene.renderer->volume().layout(), size,
                                    config.cluster.where, config.cluster.split_order);
  std::vector<std::vector<LocalFrame>> frames;
  Repetition rep;
  std::optional<PlannerChoice> planner;
  for (size_t f = 0; f < cameras.size(); ++f) {
    FrameOutput out = run_frame(config, *scene.renderer, decomposition, cameras[f], first,
                                offset, prices, timeline, int(f));
    if (timeline) {
      std::vector<PhaseInterval> all = gather_timeline(out.timeline);
      rep.timeline.insert(rep.timeline.end(), all.begin(), all.end());
    }
    first = false;
    planner = std::move(out.planner);
    const std::vector<double> mine = pack(out.local);
    std::vector<double> all(size_t(kPacked) * size_t(size));
    check_mpi(MPI_Gather(mine.data(), kPacked, MPI_DOUBLE, all.data(), kPacked, MPI_DOUBLE, 0,
                         MPI_COMM_WORLD),
              "MPI_Gather");
    std::vector<LocalFrame> ranks;
    for (int r = 0; r < size; ++r) ranks.push_back(unpack(&all[size_t(r) * kPacked]));
    frames.push_back(std::move(ranks));
    if (f + 1 == cameras.size() && keep_images) {
      rep.composited = gather_float_frame(out.float_tile, cameras[f].width(),
                                          cameras[f].height());
      rep.frame = std::move(out.frame);
    }
  }
  if (world_rank() == 0) {
    // Seconds since the repetition's first start anywhere, as a simulated timeline's.
    const double origin = frame_start(frames.front());
    for (PhaseInterval& i : rep.timeline) {
      i.start -= origin;
      i.end -= origin;
    }
    rep.row = row_of(config, cameras.back(), scene.renderer->options().params.step_mm, frames);
    if (planner) set_planner_columns(rep.row, *planner);
  }
  return rep;
}

// Peak resident memory of the largest rank, MiB.
double peak_mib_over_ranks() {
  double mine = double(peak_resident_bytes()) / (1 << 20), max = 0;
  check_mpi(MPI_Reduce(&mine, &max, 1, MPI_DOUBLE, MPI_MAX, 0, MPI_COMM_WORLD), "MPI_Reduce");
  return max;
}

// The measured row of one configuration: warm-up, then `repeats` repetitions; the median
// repetition's row with the spread of the frame time.
// "auto": the planner's prices from the configuration's platform and `cost`, read on rank 0 and
// broadcast, so that every rank plans with the same bytes. nullopt for the other algorithms.
std::optional<CompositingPrices> planner_prices(const Configuration& config,
                                                const CostModel& cost) {
  if (config.compositing.algorithm != auto_strategy().name) return std::nullopt;
  CompositingPrices p;
  if (world_rank() == 0) p = compositing_prices(config, cost);
  check_mpi(MPI_Bcast(&p, int(sizeof p), MPI_BYTE, 0, MPI_COMM_WORLD), "MPI_Bcast");
  return p;
}

// The scene of the configuration being measured, kept for the next one when its scene is the
// same (scene_key_of): a sweep over compression and occlusion then opens its dataset and builds
// its bricks once per launch, not once per configuration on every rank. Every rank holds the
// same configurations, so every rank keeps or builds alike.
class SceneCache {
 public:
  const PreparedScene& get(const Configuration& config, size_t index) {
    const std::string key = scene_key_of(config);
    if (scene_ && key == key_) return *scene_;
    scene_.reset();  // the old bricks are freed before the new ones are built
    const auto t0 = std::chrono::steady_clock::now();
    scene_ = prepare_scene(config);
    key_ = key;
    if (world_rank() == 0) {
      std::printf("scene of configuration %zu: opened and its bricks built in %.2f s\n",
                  index + 1,
                  std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      std::fflush(stdout);
    }
    return *scene_;
  }

 private:
  std::string key_;
  std::optional<PreparedScene> scene_;
};

ResultRow measure_configuration(const Configuration& config, SceneCache& scenes,
                                const MpiRunSettings& settings, const CostModel& cost,
                                size_t index) {
  const auto wall0 = std::chrono::steady_clock::now();
  const PreparedScene& scene = scenes.get(config, index);
  const std::vector<Camera> cameras = camera_path(config, scene.source->info());
  const double offset = clock_offset();
  const std::optional<CompositingPrices> prices = planner_prices(config, cost);
  std::vector<ResultRow> rows;
  std::vector<std::vector<PhaseInterval>> timelines;  // per measured repetition (rank 0)
  Repetition kept;
  bool first = true;
  for (int i = 0; i < settings.warmup + settings.repeats; ++i) {
    const bool measured = i >= settings.warmup;
    // The images of the first measured repetition only: the float gather is a collective step
    // every rank takes (i is the same on every rank).
    const bool keep_images = settings.images && i == settings.warmup;
    Repetition rep = run_repetition(config, scene, cameras, first, keep_images, offset, prices,
                                    settings.timeline);
    first = false;
    if (!measured) continue;
    rows.push_back(rep.row);
    timelines.push_back(std::move(rep.timeline));
    if (keep_images && world_rank() == 0) kept = std::move(rep);
  }
  const double peak = peak_mib_over_ranks();
  if (world_rank() != 0) return {};
  std::vector<size_t> order(rows.size());
  for (size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) {
    return rows[a].frame_time_s < rows[b].frame_time_s;
  });
  std::vector<ResultRow> sorted;
  for (size_t i : order) sorted.push_back(rows[i]);
  const size_t median = order[(order.size() - 1) / 2];
  ResultRow row = rows[median];
  row.repeats = int(rows.size());
  row.frame_time_min_s = sorted.front().frame_time_s;
  row.frame_time_max_s = sorted.back().frame_time_s;
  row.host_wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  row.host_peak_mib = peak;
  if (settings.timeline) {
    RunSettings s;
    s.out_dir = settings.out_dir;
    write_timeline_csv(timeline_file(s, index), index, timelines[median]);
  }
  if (settings.images) {
    RunSettings s;
    s.out_dir = settings.out_dir;
    const std::string stem = image_stem(s, index);
    // Both replace their file atomically (kernel/image.h).
    write_exr(kept.composited, stem + ".exr");
    write_png(kept.frame, stem + ".png");
  }
  return row;
}

// What the MPI backend cannot run, as a UserError naming the field.
void check_runnable(const Experiment& x, int ranks, const MpiRunSettings& settings) {
  if (settings.repeats < 1)
    throw UserError(SourceLocation{"", 0, "--repeats"},
                    "must be >= 1, got " + std::to_string(settings.repeats));
  if (settings.warmup < 0)
    throw UserError(SourceLocation{"", 0, "--warmup"},
                    "must be >= 0, got " + std::to_string(settings.warmup));
  for (const Configuration& c : x.configurations) {
    if (c.cluster.nodes != ranks)
      throw UserError(c.cluster.where,
                      "cluster@nodes is " + std::to_string(c.cluster.nodes) + " but " +
                          std::to_string(ranks) +
                          " MPI ranks run (one rank per node): start mpirun with -np " +
                          std::to_string(c.cluster.nodes) + " or use --set cluster@nodes=" +
                          std::to_string(ranks));
    if (c.frames.pipelined)
      throw UserError(c.cluster.where,
                      "frames@pipelined is not supported by --backend mpi (frames run one after "
                      "the other, separated by a barrier)");
  }
}

}  // namespace

bool mpi_backend_available() { return true; }

int run_experiment_mpi(const std::string& experiment_path, const std::vector<std::string>& sets,
                       const MpiRunSettings& settings) {
  return with_mpi([&] {
    const int rank = world_rank(), size = world_size();
    Experiment experiment;
    int status = collective_step([&] {
      experiment = load_experiment(experiment_path, sets);
      check_runnable(experiment, size, settings);
      if (rank == 0 && !settings.out_dir.empty()) {
        check_results_dir(settings.out_dir, settings.force);
        if (settings.images) fs::create_directories(fs::path(settings.out_dir) / "images");
        clear_config_files(settings.out_dir, "timelines", ".csv", settings.force);
        if (settings.timeline) fs::create_directories(fs::path(settings.out_dir) / "timelines");
      }
    });
    if (status != 0) return status;
    const CostModel cost = experiment.cost_model ? CostModel::load(*experiment.cost_model)
                                                 : CostModel::defaults();
    std::vector<ResultRow> rows;
    SceneCache scenes;
    for (size_t i = 0; i < experiment.configurations.size(); ++i) {
      or_abort([&] {
        ResultRow row =
            measure_configuration(experiment.configurations[i], scenes, settings, cost, i);
        if (rank != 0) return;
        std::printf("[%zu/%zu] %d ranks x %d threads, compression %s, occlusion %s: median "
                    "%.4f s [%.4f-%.4f] over %d\n",
                    i + 1, experiment.configurations.size(), row.nodes, row.cores_per_node,
                    row.compression.c_str(), row.occlusion.c_str(), row.frame_time_s,
                    row.frame_time_min_s, row.frame_time_max_s, row.repeats);
        std::fflush(stdout);
        rows.push_back(std::move(row));
      });
    }
    return collective_step([&] {
      if (rank == 0 && !settings.out_dir.empty()) {
        write_results(settings.out_dir, experiment, rows, settings.force);
        std::printf("wrote        %s/results.csv, results.json, results.md\n",
                    settings.out_dir.c_str());
      }
    });
  });
}

}  // namespace sortlast::sim
