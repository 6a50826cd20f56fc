#include "kernel/cluster/strategies/scheduled_rounds.h"

#include <algorithm>
#include <cstring>
#include <map>
#include <optional>
#include <utility>

#include "kernel/cluster/direct_send_driver.h"
#include "kernel/cluster/fragment_codec.h"
#include "kernel/cluster/span_exchange.h"
#include "kernel/render/compositing.h"
#include "kernel/util/error.h"

namespace sortlast {

namespace {

Rect screen(const DirectSendPlan& plan) { return Rect{0, 0, plan.width, plan.height}; }

// Empty rects travel as Rect{}: an intersection's empty result may have x1 < x0.
Rect normalized(const Rect& r) { return r.empty() ? Rect{} : r; }

bool is_empty_pixel(const RgbT& p) { return p.r == 0 && p.g == 0 && p.b == 0 && p.t == 1; }

// Copies `rect` of `image` (rect inside image.rect()) into an image of its own.
TileImage crop(const TileImage& image, const Rect& rect) {
  TileImage out(normalized(rect));
  if (rect.empty()) return out;
  SL_CHECK(image.rect().intersect(rect) == rect);
  for (int y = rect.y0; y < rect.y1; ++y)
    std::memcpy(out.row(y), &image.at(rect.x0, y), size_t(rect.width()) * sizeof(RgbT));
  return out;
}

}  // namespace

std::vector<Rect> split_region(const Rect& region, int k) {
  SL_CHECK_GE(k, 1);
  std::vector<Rect> parts;
  const bool by_columns = region.width() > region.height();
  const int lo = by_columns ? region.x0 : region.y0;
  const int len = by_columns ? region.width() : region.height();
  for (int j = 0; j < k; ++j) {
    const int a = lo + int(int64_t(j) * len / k), b = lo + int(int64_t(j + 1) * len / k);
    Rect r = region;
    if (by_columns) {
      r.x0 = a;
      r.x1 = b;
    } else {
      r.y0 = a;
      r.y1 = b;
    }
    parts.push_back(normalized(r));
  }
  return parts;
}

Rect tight_rect(const TileImage& image, const Rect& within) {
  const Rect r = image.rect().intersect(within);
  if (r.empty()) return Rect{};
  int x0 = r.x1, x1 = r.x0, y0 = r.y1, y1 = r.y0;
  for (int y = r.y0; y < r.y1; ++y) {
    const RgbT* row = &image.at(r.x0, y);
    int first = -1, last = -1;
    for (int x = 0; x < r.width(); ++x)
      if (!is_empty_pixel(row[x])) {
        if (first < 0) first = x;
        last = x;
      }
    if (first < 0) continue;
    x0 = std::min(x0, r.x0 + first);
    x1 = std::max(x1, r.x0 + last + 1);
    y0 = std::min(y0, y);
    y1 = y + 1;
  }
  return normalized(Rect{x0, y0, x1, y1});
}

std::vector<int> fold_leaders(int p, int q) {
  SL_CHECK(q >= 1 && q <= p);
  std::vector<int> leaders;
  for (int g = 0; g < q; ++g) leaders.push_back(int(int64_t(g) * p / q));
  return leaders;
}

void add_fold_round(const DirectSendPlan& plan, int q, std::vector<NodeSchedule>& schedule) {
  const int p = plan.node_count();
  if (q == p) return;
  const std::vector<int> leaders = fold_leaders(p, q);
  const Rect full = screen(plan);
  for (int g = 0; g < q; ++g) {
    const int end = g + 1 < q ? leaders[size_t(g + 1)] : p;
    const int leader = plan.order[size_t(leaders[size_t(g)])];
    Round lead;
    lead.keep = full;
    for (int pos = leaders[size_t(g)]; pos < end; ++pos) {
      const int node = plan.order[size_t(pos)];
      lead.parts.push_back({node, full});
      if (node == leader) continue;
      Round member;
      member.sends.push_back({leader, full});
      schedule[size_t(node)].rounds.push_back(member);
    }
    schedule[size_t(leader)].rounds.push_back(lead);
  }
}

void check_schedule(const DirectSendPlan& plan, const std::vector<NodeSchedule>& schedule) {
  const int p = plan.node_count();
  SL_CHECK_EQ(schedule.size(), size_t(p));
  const size_t rounds = schedule.empty() ? 0 : schedule[0].rounds.size();
  int64_t area = 0;
  for (int node = 0; node < p; ++node) {
    const NodeSchedule& s = schedule[size_t(node)];
    SL_CHECK_EQ(s.rounds.size(), rounds);
    for (size_t r = 0; r < rounds; ++r) {
      for (const Outgoing& out : s.rounds[r].sends) {
        const auto& parts = schedule[size_t(out.to)].rounds[r].parts;
        SL_CHECK_NE(out.to, node);
        SL_CHECK(std::count_if(parts.begin(), parts.end(), [&](const Contribution& c) {
                   return c.from == node && c.piece == out.piece;
                 }) == 1);
      }
      for (const Contribution& c : s.rounds[r].parts) {
        SL_CHECK(s.rounds[r].keep.intersect(c.piece) == c.piece || c.piece.empty());
        if (c.from == node) continue;
        const auto& sends = schedule[size_t(c.from)].rounds[r].sends;
        SL_CHECK(std::count_if(sends.begin(), sends.end(), [&](const Outgoing& o) {
                   return o.to == node && o.piece == c.piece;
                 }) == 1);
      }
    }
    area += s.final_region.area();
    for (int other = 0; other < node; ++other)
      SL_CHECK(!s.final_region.overlaps(schedule[size_t(other)].final_region));
  }
  SL_CHECK_EQ(area, screen(plan).area());
}

DirectSendPlan final_regions_plan(const DirectSendPlan& plan,
                                  const std::vector<NodeSchedule>& schedule) {
  DirectSendPlan out = plan;
  for (size_t node = 0; node < schedule.size(); ++node)
    out.tiles[node] = schedule[node].final_region;
  return out;
}

namespace {

// What a schedule depends on: the strategy, the screen, the visibility order and radix-k's k.
struct ScheduleKey {
  ScheduleFn fn = nullptr;
  int width = 0, height = 0;
  std::vector<int> order, k;
  bool operator==(const ScheduleKey&) const = default;
};

// The schedule of `plan`, computed once per thread for the last few keys: every node of a frame
// (and the master) asks for the whole schedule, which for p nodes is O(p log p) to build, and in
// the simulator all p nodes run on one thread.
const std::vector<NodeSchedule>& schedule_of(ScheduleFn fn, const DirectSendPlan& plan,
                                             const DirectSendOptions& options) {
  constexpr size_t kKept = 4;
  thread_local std::vector<std::pair<ScheduleKey, std::vector<NodeSchedule>>> cache;
  ScheduleKey key{fn, plan.width, plan.height, plan.order, options.radix_k};
  for (const auto& [k, schedule] : cache)
    if (k == key) return schedule;
  if (cache.size() == kKept) cache.erase(cache.begin());
  cache.emplace_back(std::move(key), fn(plan, options));
  return cache.back().second;
}

// One node's rounds (scheduled_rounds.h): sends its pieces, waits for and composites the ones
// it keeps, and finally sends its final region to the master.
class ScheduledNode final : public NodeCompositing {
 public:
  ScheduledNode(Communicator& comm, const DirectSendPlan& plan, const DirectSendOptions& options,
                ScheduleFn schedule)
      : plan_(plan), options_(options), node_(comm.rank()) {
    SL_CHECK_LT(node_, plan.node_count());
    schedule_ = schedule_of(schedule, plan, options)[size_t(node_)];
    // Every receive of the frame, now: pieces sent early transfer while this node renders.
    for (const Round& round : schedule_.rounds)
      for (const Contribution& c : round.parts)
        if (c.from != node_)
          comm.post_receive(kFragmentTag, c.from, raw_fragment_bytes(c.piece, options.pixels));
  }

  void run(Communicator& comm, TileImage& shared, SpanExchange* spans,
           const CompositingHook& hook, DirectSendCounters& counters) override {
    TileImage image = std::move(shared);
    shared = TileImage();
    for (const Round& round : schedule_.rounds) {
      if (hook) hook(CompositingStep::SendFragments);
      for (const Outgoing& out : round.sends) send_piece(comm, image, out, counters);
      if (hook) hook(CompositingStep::ReceiveFragments);
      if (round.parts.empty()) {
        image = TileImage();
        continue;
      }
      await_parts(comm, round, spans);
      image = composite_parts(comm, round, image, counters);
    }
    final_ = crop_to_final(image);
    if (hook) hook(CompositingStep::TileComplete);
    send_final(comm, counters);
  }

  const TileImage& image() const override { return final_; }

 private:
  void send_piece(Communicator& comm, const TileImage& image, const Outgoing& out,
                  DirectSendCounters& counters) const {
    Fragment f;
    f.sender = node_;
    f.rank = plan_.rank[size_t(node_)];
    f.image = crop(image, tight_rect(image, out.piece));
    send_fragment(comm, out.to, f, options_, counters);
  }

  bool have_parts(const Round& round) const {
    return std::all_of(round.parts.begin(), round.parts.end(), [&](const Contribution& c) {
      return c.from == node_ || arrived_.count(c.from) > 0;
    });
  }

  // Waits until every piece of `round` has arrived, keeping the others that come meanwhile
  // (each source sends this node at most one piece a frame) and taking late spans.
  void await_parts(Communicator& comm, const Round& round, SpanExchange* spans) {
    PollBackoff backoff;
    for (;;) {
      while (std::optional<Message> m = comm.try_receive(kFragmentTag)) {
        SL_CHECK(arrived_.count(m->source) == 0);
        arrived_.emplace(m->source, std::move(*m));
      }
      if (have_parts(round)) return;
      if (spans && take_arrived_spans(comm, *spans)) {
        backoff.reset();
        continue;
      }
      comm.await(kFragmentTag, backoff);
    }
  }

  // The round's parts blended front to back over the union of their rectangles: the first is
  // copied (blending onto an empty image would be a copy), each next one composited under.
  TileImage composite_parts(Communicator& comm, const Round& round, const TileImage& own,
                            DirectSendCounters& counters) {
    std::vector<TileImage> parts;
    Rect all;
    for (const Contribution& c : round.parts) {
      if (c.from == node_) {
        parts.push_back(crop(own, tight_rect(own, c.piece)));
      } else {
        auto it = arrived_.find(c.from);
        Fragment f = receive_fragment(comm, it->second, counters);
        arrived_.erase(it);
        SL_CHECK(f.image.rect().empty() || c.piece.intersect(f.image.rect()) == f.image.rect());
        parts.push_back(std::move(f.image));
      }
      all = all.unite(parts.back().rect());
    }
    TileImage out(normalized(all));
    int64_t pixels = 0;
    bool first = true;
    for (const TileImage& part : parts) {
      if (part.rect().empty()) continue;
      if (first) {
        for (int y = part.rect().y0; y < part.rect().y1; ++y)
          std::memcpy(&out.at(part.rect().x0, y), part.row(y),
                      size_t(part.width()) * sizeof(RgbT));
        first = false;
        continue;
      }
      pixels += composite_under(out, part, plan_.opaque_t);
    }
    counters.pixels_composited += uint64_t(pixels);
    comm.work(ProtocolWork::CompositedPixels, double(pixels));
    return out;
  }

  // The node's final region, its pixels where `image` has them and empty elsewhere.
  TileImage crop_to_final(const TileImage& image) const {
    TileImage out(schedule_.final_region);
    const Rect r = image.rect().intersect(out.rect());
    SL_CHECK(image.rect().empty() || r == image.rect());
    for (int y = r.y0; y < r.y1; ++y)
      std::memcpy(&out.at(r.x0, y), image.row(y), size_t(r.width()) * sizeof(RgbT));
    return out;
  }

  void send_final(Communicator& comm, DirectSendCounters& counters) const {
    if (final_.rect().empty()) return;
    comm.work(ProtocolWork::QuantizedPixels, double(final_.rect().area()));
    std::vector<std::byte> bytes = encode_quantized_tile(node_, final_);
    ++counters.tiles_sent;
    counters.tile_bytes_sent += bytes.size();
    comm.send(options_.master, kTileTag, std::move(bytes));
  }

  const DirectSendPlan& plan_;
  DirectSendOptions options_;
  int node_;
  NodeSchedule schedule_;
  std::map<int, Message> arrived_;  // by source, not yet composited
  TileImage final_;
};

}  // namespace

std::unique_ptr<NodeCompositing> begin_scheduled_node(Communicator& comm,
                                                      const DirectSendPlan& plan,
                                                      const DirectSendOptions& options,
                                                      ScheduleFn schedule) {
  return std::make_unique<ScheduledNode>(comm, plan, options, schedule);
}

void begin_scheduled_master(Communicator& comm, const DirectSendPlan& plan,
                            const DirectSendOptions& options, ScheduleFn schedule) {
  post_tile_receives(comm, final_regions_plan(plan, schedule_of(schedule, plan, options)));
}

Image8 assemble_scheduled(Communicator& comm, const DirectSendPlan& plan,
                          const DirectSendOptions& options, ScheduleFn schedule,
                          DirectSendCounters& counters) {
  return assemble_frame(comm, final_regions_plan(plan, schedule_of(schedule, plan, options)),
                        counters);
}

}  // namespace sortlast
