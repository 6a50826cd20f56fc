#include "sim/transport/flow_queues.h"

#include <algorithm>
#include <memory>
#include <utility>

#include "kernel/util/error.h"

namespace sortlast::sim {

FlowQueues::FlowQueues(std::vector<int> host_of_rank, LinkPrices network, LinkPrices loopback)
    : host_of_rank_(std::move(host_of_rank)), network_(network), loopback_(loopback) {
  SL_CHECK_GT(network_.bandwidth_Bps, 0.0);
  SL_CHECK_GT(loopback_.bandwidth_Bps, 0.0);
  int hosts = 0;
  for (int h : host_of_rank_) {
    SL_CHECK_GE(h, 0);
    hosts = std::max(hosts, h + 1);
  }
  up_.assign(size_t(hosts), 0.0);
  down_.assign(size_t(hosts), 0.0);
  loop_.assign(size_t(hosts), 0.0);
}

double FlowQueues::carry(int from, int to, double bytes, double now) {
  const int a = host_of_rank_.at(size_t(from)), b = host_of_rank_.at(size_t(to));
  if (a == b) {
    double& free = loop_[size_t(a)];
    free = std::max(now, free) + bytes / loopback_.bandwidth_Bps;
    return free + loopback_.latency_s;
  }
  const double on_wire = bytes / network_.bandwidth_Bps;
  double& up = up_[size_t(a)];
  double& down = down_[size_t(b)];
  const double start = std::max({now, up, down});
  up = down = start + on_wire;
  return down + network_.latency_s;
}

double FlowQueues::carry_small(int from, int to, double bytes, double now) {
  const int a = host_of_rank_.at(size_t(from)), b = host_of_rank_.at(size_t(to));
  const LinkPrices& link = a == b ? loopback_ : network_;
  double& last = last_small_[{from, to}];
  last = std::max(last, now + bytes / link.bandwidth_Bps + link.latency_s);
  return last;
}

FlowQueues::Inbox& FlowQueues::inbox(int frame, int rank, int tag) {
  static_assert(kFragmentTag == 1 && kTileTag == 2 && kSpanTag == kTags, "MessageTag's values");
  SL_CHECK_GE(frame, 0);
  SL_CHECK(rank >= 0 && size_t(rank) < host_of_rank_.size());
  SL_CHECK(tag >= 1 && tag <= kTags);
  if (size_t(frame) >= inboxes_.size()) inboxes_.resize(size_t(frame) + 1);
  std::unique_ptr<Inbox[]>& of_frame = inboxes_[size_t(frame)];
  if (!of_frame) of_frame = std::make_unique<Inbox[]>(host_of_rank_.size() * kTags);
  return of_frame[size_t(rank) * kTags + size_t(tag - 1)];
}

void FlowQueues::deliver(int frame, int to, double arrival, Message m) {
  Inbox& in = inbox(frame, to, m.tag);
  auto& queue = in.messages;
  auto at = queue.end();  // after every message arriving at or before `arrival`
  if (!queue.empty() && arrival < queue.back().first)
    at = std::upper_bound(queue.begin(), queue.end(), arrival,
                          [](double t, const auto& queued) { return t < queued.first; });
  const bool earliest = at == queue.begin();
  queue.emplace(at, arrival, std::move(m));
  if (in.waiting && earliest) {
    in.waiting = false;  // one release per wait: a second would wake a later wait at once
    in.signal->release();
  }
}

}  // namespace sortlast::sim
