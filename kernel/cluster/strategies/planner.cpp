// The planner, registered as "auto" (README.md, "The planner"): before the frame every rank
// prices each candidate (planner_candidates) on the frame's plan with the run's prices
// (DirectSendOptions::prices: latency, bandwidth, seconds per unit of protocol work), and the
// frame runs the cheapest through that strategy's own entry points. Nothing here depends on
// the transport: the simulator, the MPI backend and the loopback tests choose alike when they
// give the same plan and prices.
//
// The price of a candidate replays its messages without pixels: every node is done rendering
// at t = 0 (the planner cannot know which node finishes last, and that offset is common to
// every candidate); a piece is bounded by the sender's current bounding rectangle (its region's
// footprint, then the union of what it composited) inside the piece; the wire carries the raw
// size of that (LZO and run-length only shrink it: an upper bound for every candidate alike).
// The rest follows what the engine does: each send encoded in turn on the node's thread, then
// sent; the transfers share the sender's uplink and the receiver's downlink, each direction a
// queue served in the order the messages are ready, and a message arrives one latency after
// both have carried it; a node waits for every part of a round, then decodes and composites
// them; it sends its final region, quantized, once its sends have left; the master decodes the
// tiles in the order they arrive.
#include <algorithm>
#include <numeric>
#include <utility>

#include "kernel/cluster/strategies/algorithms.h"
#include "kernel/util/error.h"

namespace sortlast {

namespace {

Rect normalized(const Rect& r) { return r.empty() ? Rect{} : r; }

// One frame's message and work times, per node (index p: the master when it is not a node).
class FrameClock {
 public:
  FrameClock(const DirectSendPlan& plan, const DirectSendOptions& options)
      : options_(options), prices_(*options.prices), p_(plan.node_count()),
        master_(options.master < p_ ? options.master : p_),
        busy_(size_t(p_ + 1), 0.0), sent_(size_t(p_ + 1), 0.0), up_(size_t(p_ + 1), 0.0),
        down_(size_t(p_ + 1), 0.0) {
    SL_CHECK_GT(prices_.bandwidth_Bps, 0.0);
  }

  struct Transfer {
    double ready = 0;
    int from = 0, to = 0;
    double bytes = 0;
    double arrival = 0;
  };

  // Node `from` encodes a fragment of `rect` for `to`: returns the transfer, ready once encoded.
  Transfer encode(int from, int to, const Rect& rect) {
    const double raw = double(raw_fragment_bytes(rect, options_.pixels));
    busy_[size_t(from)] += codec_s(raw, rect, ProtocolWork::LzoCompressedBytes);
    return {busy_[size_t(from)], from, to, raw, 0};
  }
  // The time node `to` spends taking a fragment of `rect` apart.
  double decode_s(const Rect& rect) const {
    return codec_s(double(raw_fragment_bytes(rect, options_.pixels)), rect,
                   ProtocolWork::LzoDecompressedBytes);
  }
  double composite_s(int64_t pixels) const {
    return prices_.seconds(ProtocolWork::CompositedPixels, double(pixels));
  }

  // Moves `batch` over the links in the order the transfers are ready, setting each arrival.
  void carry(std::vector<Transfer>& batch) {
    std::stable_sort(batch.begin(), batch.end(),
                     [](const Transfer& a, const Transfer& b) { return a.ready < b.ready; });
    for (Transfer& t : batch) {
      if (t.from == t.to) {  // host-local: no link
        t.arrival = t.ready;
      } else {
        const double wire = t.bytes / prices_.bandwidth_Bps;
        double& up = up_[size_t(t.from)];
        double& down = down_[size_t(t.to)];
        up = std::max(up, t.ready) + wire;
        down = std::max(down, t.ready) + wire;
        t.arrival = std::max(up, down) + prices_.latency_s;
      }
      sent_[size_t(t.from)] = std::max(sent_[size_t(t.from)], t.arrival);
    }
  }

  double& busy(int node) { return busy_[size_t(node)]; }
  // When the last of these nodes' final regions is composited.
  double composited(const std::vector<Rect>& finals) const {
    double t = 0;
    for (int n = 0; n < p_; ++n)
      if (!finals[size_t(n)].empty()) t = std::max(t, busy_[size_t(n)]);
    return t;
  }

  // Every node's final region, quantized and sent once its sends have left, assembled by the
  // master in arrival order: the frame's end.
  double gather(const std::vector<Rect>& finals) {
    std::vector<Transfer> batch;
    for (int n = 0; n < p_; ++n) {
      const Rect& r = finals[size_t(n)];
      if (r.empty()) continue;
      const double start = std::max(busy_[size_t(n)], sent_[size_t(n)]) +
                           prices_.seconds(ProtocolWork::QuantizedPixels, double(r.area()));
      batch.push_back({start, n, master_, double(rgb_tile_bytes(r)), 0});
    }
    carry(batch);
    std::stable_sort(batch.begin(), batch.end(), [](const Transfer& a, const Transfer& b) {
      return a.arrival < b.arrival;
    });
    double end = busy_[size_t(master_)];
    for (const Transfer& t : batch)
      end = std::max(end, t.arrival) + prices_.seconds(ProtocolWork::EncodedBytes, t.bytes);
    return end;
  }

 private:
  // Encoding or decoding `raw` bytes of `rect` (LZO's own price, else a copy; 8-bit pixels are
  // converted too).
  double codec_s(double raw, const Rect& rect, ProtocolWork lzo_kind) const {
    const bool lzo = options_.encoding == FragmentEncoding::Lzo;
    double s = prices_.seconds(lzo ? lzo_kind : ProtocolWork::EncodedBytes, raw);
    if (options_.pixels == PixelFormat::Rgba8)
      s += prices_.seconds(ProtocolWork::QuantizedPixels, double(rect.area()));
    return s;
  }

  const DirectSendOptions& options_;
  const CompositingPrices& prices_;
  int p_, master_;
  std::vector<double> busy_;  // when the node's thread is free
  std::vector<double> sent_;  // when the last message it sent has arrived
  std::vector<double> up_, down_;  // when the node's uplink / downlink is free
};

// Direct send: each node's bounding rectangle cut by the tiles, to their owners; an owner
// composites every fragment once all have come.
void predict_direct_send(const DirectSendPlan& plan, const DirectSendOptions& options,
                         PlannedCandidate& c) {
  FrameClock clock(plan, options);
  const int p = plan.node_count();
  std::vector<FrameClock::Transfer> batch;
  std::vector<Rect> rects;
  for (int n = 0; n < p; ++n)
    for (const FragmentTarget& t : fragment_targets(plan.bounding[size_t(n)], plan.tiles)) {
      batch.push_back(clock.encode(n, t.owner, t.rect));
      rects.push_back(t.rect);
    }
  std::vector<double> last(size_t(p), 0.0), work(size_t(p), 0.0);
  for (size_t i = 0; i < batch.size(); ++i)
    work[size_t(batch[i].to)] += clock.decode_s(rects[i]) + clock.composite_s(rects[i].area());
  clock.carry(batch);
  for (const FrameClock::Transfer& t : batch)
    last[size_t(t.to)] = std::max(last[size_t(t.to)], t.arrival);
  for (int n = 0; n < p; ++n)
    clock.busy(n) = std::max(clock.busy(n), last[size_t(n)]) + work[size_t(n)];
  c.compositing_s = clock.composited(plan.tiles);
  c.predicted_s = clock.gather(plan.tiles);
}

// One round of a schedule: every node's sends (its current rectangle inside each piece), then
// its parts awaited, decoded and composited (the first non-empty part is copied, the others
// blended); `current` becomes the union of each node's parts.
void predict_round(const std::vector<NodeSchedule>& schedule, size_t r, FrameClock& clock,
                   std::vector<Rect>& current) {
  const int p = int(schedule.size());
  std::vector<FrameClock::Transfer> batch;
  for (int n = 0; n < p; ++n)
    for (const Outgoing& out : schedule[size_t(n)].rounds[r].sends)
      batch.push_back(
          clock.encode(n, out.to, normalized(current[size_t(n)].intersect(out.piece))));
  clock.carry(batch);
  std::vector<double> last(size_t(p), 0.0);
  for (const FrameClock::Transfer& t : batch)
    last[size_t(t.to)] = std::max(last[size_t(t.to)], t.arrival);
  std::vector<Rect> next(static_cast<size_t>(p));
  for (int n = 0; n < p; ++n) {
    const Round& round = schedule[size_t(n)].rounds[r];
    if (round.parts.empty()) continue;
    double work = 0;
    int64_t blended = 0;
    bool first = true;
    Rect all;
    for (const Contribution& c : round.parts) {
      const Rect part = normalized(current[size_t(c.from)].intersect(c.piece));
      if (c.from != n) work += clock.decode_s(part);
      if (part.empty()) continue;
      if (!first) blended += part.area();
      first = false;
      all = all.unite(part);
    }
    clock.busy(n) = std::max(clock.busy(n), last[size_t(n)]) + work + clock.composite_s(blended);
    next[size_t(n)] = all;
  }
  current = std::move(next);
}

void predict_scheduled(const DirectSendPlan& plan, const DirectSendOptions& options,
                       const std::vector<NodeSchedule>& schedule, PlannedCandidate& c) {
  FrameClock clock(plan, options);
  std::vector<Rect> current = plan.bounding;
  const size_t rounds = schedule.empty() ? 0 : schedule[0].rounds.size();
  for (size_t r = 0; r < rounds; ++r) predict_round(schedule, r, clock, current);
  std::vector<Rect> finals;
  for (const NodeSchedule& s : schedule) finals.push_back(s.final_region);
  c.compositing_s = clock.composited(finals);
  c.predicted_s = clock.gather(finals);
}

// Non-increasing factor lists of `n` from factors in [2, max_factor], appended to `out`.
void factorisations(int n, int max_factor, std::vector<int>& prefix,
                    std::vector<std::vector<int>>& out) {
  if (n == 1) {
    if (!prefix.empty()) out.push_back(prefix);
    return;
  }
  for (int f = std::min(max_factor, n); f >= 2; --f) {
    if (n % f != 0) continue;
    prefix.push_back(f);
    factorisations(n / f, f, prefix, out);
    prefix.pop_back();
  }
}

// What the choice depends on besides the strategy code: the plan and the options.
struct PlanKey {
  int width = 0, height = 0;
  std::vector<Rect> tiles, bounding;
  std::vector<int> order;
  FragmentEncoding encoding = FragmentEncoding::Raw;
  PixelFormat pixels = PixelFormat::Float32;
  int master = 0;
  std::optional<CompositingPrices> prices;
  bool operator==(const PlanKey&) const = default;
};

// The strategy the planner chose for this plan, and the options it runs with.
std::pair<const CompositingStrategy*, DirectSendOptions> chosen(const DirectSendPlan& plan,
                                                                const DirectSendOptions& options) {
  const PlannedCandidate& c = plan_compositing(plan, options).choice();
  DirectSendOptions o = options;
  o.radix_k = c.k;
  return {&compositing_strategy(c.algorithm, {}), o};
}

std::unique_ptr<NodeCompositing> begin_auto_node(Communicator& comm, const DirectSendPlan& plan,
                                                 const DirectSendOptions& options) {
  const auto [strategy, o] = chosen(plan, options);
  return strategy->begin_node(comm, plan, o);
}

void begin_auto_master(Communicator& comm, const DirectSendPlan& plan,
                       const DirectSendOptions& options) {
  const auto [strategy, o] = chosen(plan, options);
  strategy->begin_master(comm, plan, o);
}

Image8 assemble_auto(Communicator& comm, const DirectSendPlan& plan,
                     const DirectSendOptions& options, DirectSendCounters& counters) {
  const auto [strategy, o] = chosen(plan, options);
  return strategy->assemble(comm, plan, o, counters);
}

}  // namespace

std::string PlannedCandidate::label() const {
  if (algorithm != "radix-k") return algorithm;
  std::string out = algorithm;
  for (size_t i = 0; i < k.size(); ++i) out += (i ? "x" : " ") + std::to_string(k[i]);
  return out;
}

std::vector<PlannedCandidate> planner_candidates(int nodes) {
  SL_CHECK_GE(nodes, 1);
  std::vector<PlannedCandidate> out = {{"direct-send", {}, 0}};
  if (nodes < 2) return out;
  out.push_back({"binary-swap", {}, 0});
  out.push_back({"tree", {}, 0});
  std::vector<int> swap;  // binary swap's factors, as radix-k would have them
  for (int q = 2; q <= nodes; q *= 2) swap.push_back(2);
  std::vector<std::vector<int>> ks;
  for (int k = 2; k <= 8; ++k) ks.push_back(radix_k_factors({k}, nodes));
  std::vector<int> prefix;
  factorisations(nodes, 8, prefix, ks);
  for (const std::vector<int>& k : ks) {
    const bool seen = std::any_of(out.begin(), out.end(),
                                  [&](const PlannedCandidate& c) { return c.k == k; });
    if (!seen && k != swap) out.push_back({"radix-k", k, 0});
  }
  return out;
}

void price_candidate(const DirectSendPlan& plan, const DirectSendOptions& options,
                     PlannedCandidate& candidate) {
  if (!options.prices)
    throw InternalError("compositing planner: the frame's options carry no prices");
  if (candidate.algorithm == "direct-send") return predict_direct_send(plan, options, candidate);
  std::vector<NodeSchedule> schedule;
  if (candidate.algorithm == "tree") {
    schedule = tree_schedule_of(plan);
  } else {
    std::vector<int> k = candidate.k;
    if (candidate.algorithm == "binary-swap") {
      for (int q = 2; q <= plan.node_count(); q *= 2) k.push_back(2);
    } else {
      SL_CHECK(candidate.algorithm == "radix-k");
    }
    schedule = radix_k_schedule_with(plan, k);
  }
  predict_scheduled(plan, options, schedule, candidate);
}

const PlannerChoice& plan_compositing(const DirectSendPlan& plan,
                                      const DirectSendOptions& options) {
  // Every node of a frame and the master ask (in the simulator on one thread): price once.
  constexpr size_t kKept = 2;
  thread_local std::vector<std::pair<PlanKey, PlannerChoice>> cache;
  PlanKey key{plan.width,       plan.height,    plan.tiles,     plan.bounding, plan.order,
              options.encoding, options.pixels, options.master, options.prices};
  for (const auto& [k, choice] : cache)
    if (k == key) return choice;
  PlannerChoice choice;
  choice.candidates = planner_candidates(plan.node_count());
  for (size_t i = 0; i < choice.candidates.size(); ++i) {
    PlannedCandidate& c = choice.candidates[i];
    price_candidate(plan, options, c);
    if (c.predicted_s < choice.candidates[choice.chosen].predicted_s) choice.chosen = i;
  }
  if (cache.size() == kKept) cache.erase(cache.begin());
  cache.emplace_back(std::move(key), std::move(choice));
  return cache.back().second;
}

const CompositingStrategy& auto_strategy() {
  static const CompositingStrategy strategy{"auto", &begin_auto_node, &begin_auto_master,
                                            &assemble_auto};
  return strategy;
}

}  // namespace sortlast
