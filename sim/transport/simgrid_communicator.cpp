#include "sim/transport/simgrid_communicator.h"

#include <algorithm>
#include <string>

#include "kernel/util/error.h"

namespace sortlast::sim {

namespace s4u = simgrid::s4u;

void execute_ops(double ops) {
  if (ops > 0) s4u::this_actor::execute(ops);
}

void SimGridCommunicator::send_queued(int dest, int tag, std::vector<std::byte> payload,
                                      double when) {
  SL_CHECK(dest >= 0 && dest < size_);
  const uint64_t wire = message_bytes(payload.size());
  count_sent(payload.size());
  // Spans are fire-and-forget and few bytes (flow_queues.h, carry_small): wait_sent does not
  // wait for them, as for their SimGrid flows.
  const bool span = tag == kSpanTag;
  const double arrival = span ? queues_->carry_small(rank_, dest, double(wire), when)
                              : queues_->carry(rank_, dest, double(wire), when);
  if (!span) queued_arrival_ = std::max(queued_arrival_, arrival);
  queues_->deliver(frame_, dest, arrival, Message{rank_, tag, std::move(payload)});
}

void SimGridCommunicator::receiving_alone(bool on) {
  if (!on) catch_up();
  look_ahead_ = on && look_ahead_allowed_ && queues_ != nullptr;
}

void SimGridCommunicator::catch_up() {
  inbox_known_ = false;
  if (ahead_ > s4u::Engine::get_clock()) s4u::this_actor::sleep_until(ahead_);
  ahead_ = 0;
}

double SimGridCommunicator::send_after_work(std::span<const WorkAmount> work, int dest, int tag,
                                            std::vector<std::byte> payload) {
  catch_up();
  if (!merge_sends_ || !queued(tag)) return Communicator::send_after_work(work, dest, tag,
                                                                          std::move(payload));
  const double ops = price(cost_, work);
  if (run_ops_ == 0) run_end_ = s4u::Engine::get_clock();
  run_ops_ += ops;
  if (ops > 0) run_end_ += ops / s4u::this_actor::get_host()->get_speed();
  send_queued(dest, tag, std::move(payload), run_end_);
  return run_end_;
}

void SimGridCommunicator::finish_sends() {
  const double ops = run_ops_;
  run_ops_ = 0;
  execute_ops(ops);
}

void SimGridCommunicator::send(int dest, int tag, std::vector<std::byte> payload) {
  SL_CHECK_EQ(run_ops_, 0.0);  // a run of send_after_work ends with finish_sends
  catch_up();
  if (queued(tag)) {
    send_queued(dest, tag, std::move(payload), s4u::Engine::get_clock());
    return;
  }
  SL_CHECK(dest >= 0 && dest < size_);
  const uint64_t wire = message_bytes(payload.size());
  count_sent(payload.size());
  auto* e = new Envelope{Message{rank_, tag, std::move(payload)}, next_sequence_[{dest, tag}]++};
  s4u::Mailbox* box = mailbox(dest, tag);
  if (tag == kSpanTag)
    box->put_init(e, wire)->detach([](void* p) { delete static_cast<Envelope*>(p); });
  else
    pending_.push_back(box->put_async(e, wire));
}

void SimGridCommunicator::post_receive(int tag, int source, size_t max_bytes) {
  catch_up();
  SL_CHECK(source >= 0 && source < size_);
  Posted& p = posted_[tag];
  if (queued(tag)) {
    p.expect(source, max_bytes);
    return;
  }
  p.slots.push_back(std::make_unique<Envelope*>(nullptr));
  p.comms.push_back(mailbox(rank_, tag)->get_async<Envelope>(p.slots.back().get()));
  p.expect(source, max_bytes);
}

void SimGridCommunicator::Posted::expect(int source, size_t max_bytes) {
  const auto after = std::upper_bound(expected.begin(), expected.end(), source,
                                      [](int s, const auto& e) { return s < e.first; });
  expected.emplace(after, source, max_bytes);
}

bool SimGridCommunicator::Posted::take_expected(int source, size_t bytes) {
  const auto it = std::lower_bound(expected.begin(), expected.end(), source,
                                   [](const auto& e, int s) { return e.first < s; });
  if (it == expected.end() || it->first != source || bytes > it->second) return false;
  expected.erase(it);
  return true;
}

void SimGridCommunicator::await(int tag, PollBackoff& backoff) {
  SL_CHECK_EQ(run_ops_, 0.0);
  const auto posted = posted_.find(tag);
  if (posted != posted_.end() && queued(tag) && !posted->second.expected.empty()) {
    if (looking_ahead(tag)) {
      const FlowQueues::Inbox& in = queues_->inbox(frame_, rank_, tag);
      if (in.messages.empty() && !inbox_known_) catch_up();
      if (!in.messages.empty()) {  // it comes, and nothing booked later comes before it
        ahead_ = std::max(clock(), in.messages.front().first);
        inbox_known_ = true;
        return;
      }
    }
    catch_up();
    wait_queued(tag);
    return;
  }
  catch_up();
  if (posted == posted_.end() || posted->second.comms.empty())
    return Communicator::await(tag, backoff);
  s4u::Comm::wait_any(posted->second.comms);
}

void SimGridCommunicator::hold(Envelope* arrived) {
  std::unique_ptr<Envelope> e(arrived);
  const Message& m = e->message;
  held_[{m.source, m.tag}].emplace(e->sequence, std::move(e->message));
}

std::optional<Message> SimGridCommunicator::next_in_order(int tag) {
  for (auto& [key, queue] : held_) {
    if (key.second != tag || queue.empty()) continue;
    uint64_t& expected = next_expected_[key];
    if (queue.begin()->first != expected) continue;
    ++expected;
    Message m = std::move(queue.begin()->second);
    queue.erase(queue.begin());
    count_received(m.payload.size());
    return m;
  }
  return std::nullopt;
}

// Waits until the earliest message in the inbox of `tag` is due. A timed-out wait counts as
// due: the clock then stands at the arrival, up to rounding.
FlowQueues::Inbox& SimGridCommunicator::wait_queued(int tag) {
  FlowQueues::Inbox& in = queues_->inbox(frame_, rank_, tag);
  const auto due = [&] {
    return !in.messages.empty() && in.messages.front().first <= s4u::Engine::get_clock();
  };
  if (due()) return in;
  // Made by the receiver, the only actor waiting on this inbox. Making it may switch actors,
  // so the loop looks again; a release that finds no wait (a message delivered between a wait
  // timing out and the receiver running) only makes a later wait look once more.
  if (!in.signal) in.signal = s4u::Semaphore::create(0);
  while (!due()) {
    in.waiting = true;
    bool timed_out = false;
    if (in.messages.empty())
      in.signal->acquire();
    else
      timed_out = in.signal->acquire_timeout(in.messages.front().first -
                                             s4u::Engine::get_clock());
    in.waiting = false;
    if (timed_out) break;
  }
  return in;
}

Message SimGridCommunicator::take_queued(int tag, FlowQueues::Inbox& in) {
  SL_CHECK(!in.messages.empty());
  Message m = std::move(in.messages.front().second);
  in.messages.pop_front();
  if (tag == kSpanTag) {  // spans come from any node in front, unposted (standing receives)
    count_received(m.payload.size());
    return m;
  }
  if (!posted_[tag].take_expected(m.source, m.payload.size()))
    throw InternalError("SimGridCommunicator rank " + std::to_string(rank_) + ": queued message "
                        "of " + std::to_string(m.payload.size()) + " bytes with tag " +
                        std::to_string(tag) + " from rank " + std::to_string(m.source) +
                        " matches no posted receive");
  count_received(m.payload.size());
  return m;
}

std::optional<Message> SimGridCommunicator::try_receive(int tag) {
  SL_CHECK_EQ(run_ops_, 0.0);
  if (looking_ahead(tag)) {
    // The inbox's earliest message is the next to arrive whatever others book later (a
    // downlink serves in booking order), so one due by this endpoint's clock is taken without
    // SimGrid's clock catching up; an empty inbox may fill by then, so only it needs to.
    FlowQueues::Inbox& in = queues_->inbox(frame_, rank_, tag);
    if (in.messages.empty() && !inbox_known_) catch_up();
    if (in.messages.empty() || in.messages.front().first > clock()) return std::nullopt;
    return take_queued(tag, in);
  }
  catch_up();
  if (queued(tag)) {
    FlowQueues::Inbox& in = queues_->inbox(frame_, rank_, tag);
    if (in.messages.empty() || in.messages.front().first > clock()) return std::nullopt;
    return take_queued(tag, in);
  }
  const auto posted = posted_.find(tag);
  if (posted != posted_.end()) {
    if (posted->second.comms.empty()) return std::nullopt;
    const ssize_t i = s4u::Comm::test_any(posted->second.comms);
    if (i < 0) return std::nullopt;
    return take_posted(posted->second, size_t(i));
  }
  // Standing receives complete in any order; messages are handed out in send order per source.
  const auto standing = standing_.find(tag);
  if (standing != standing_.end()) {
    for (ssize_t i; (i = s4u::Comm::test_any(standing->second.comms)) >= 0;)
      hold_arrived(standing->second, tag, size_t(i));
  } else {
    s4u::Mailbox* box = mailbox(rank_, tag);
    while (box->listen()) hold(box->get<Envelope>());
  }
  return next_in_order(tag);
}

void SimGridCommunicator::keep_standing_receives(int tag, int standing) {
  catch_up();
  SL_CHECK(!posted_.count(tag) && !standing_.count(tag));
  SL_CHECK_GE(standing, 1);
  if (queued(tag)) return;  // queued messages wait in the inbox: nothing to post
  Posted& p = standing_[tag];
  for (int k = 0; k < standing; ++k) post_standing(p, tag);
}

void SimGridCommunicator::stop_standing_receives(int tag) {
  catch_up();
  const auto standing = standing_.find(tag);
  if (standing == standing_.end()) return;
  for (const s4u::CommPtr& c : standing->second.comms) c->cancel();
  standing_.erase(standing);
}

void SimGridCommunicator::post_standing(Posted& p, int tag) {
  p.slots.push_back(std::make_unique<Envelope*>(nullptr));
  p.comms.push_back(mailbox(rank_, tag)->get_async<Envelope>(p.slots.back().get()));
}

// Holds the message of the completed standing receive i and posts another in its place.
void SimGridCommunicator::hold_arrived(Posted& p, int tag, size_t i) {
  hold(*p.slots[i]);
  p.comms.erase(p.comms.begin() + std::ptrdiff_t(i));
  p.slots.erase(p.slots.begin() + std::ptrdiff_t(i));
  post_standing(p, tag);
}

void SimGridCommunicator::sleep(std::chrono::microseconds d) {
  SL_CHECK_EQ(run_ops_, 0.0);
  catch_up();
  s4u::this_actor::sleep_for(std::chrono::duration<double>(d).count());
}

Message SimGridCommunicator::receive(int tag) {
  SL_CHECK_EQ(run_ops_, 0.0);
  catch_up();
  if (queued(tag)) {
    if (tag != kSpanTag && posted_[tag].expected.empty())
      throw InternalError("SimGridCommunicator rank " + std::to_string(rank_) + ": receive(tag " +
                          std::to_string(tag) + ") with nothing posted would wait forever");
    return take_queued(tag, wait_queued(tag));
  }
  const auto posted = posted_.find(tag);
  if (posted != posted_.end()) {
    if (posted->second.comms.empty())
      throw InternalError("SimGridCommunicator rank " + std::to_string(rank_) + ": receive(tag " +
                          std::to_string(tag) +
                          ") with every posted receive taken would wait forever");
    return take_posted(posted->second, size_t(s4u::Comm::wait_any(posted->second.comms)));
  }
  s4u::Mailbox* box = mailbox(rank_, tag);
  const auto standing = standing_.find(tag);
  for (;;) {
    if (std::optional<Message> m = next_in_order(tag)) return std::move(*m);
    if (standing == standing_.end())
      hold(box->get<Envelope>());
    else
      hold_arrived(standing->second, tag, size_t(s4u::Comm::wait_any(standing->second.comms)));
  }
}

// Takes the completed receive i: the message must be one of those posted for.
Message SimGridCommunicator::take_posted(Posted& p, size_t i) {
  std::unique_ptr<Envelope> e(*p.slots[i]);
  Message* m = &e->message;
  p.comms.erase(p.comms.begin() + std::ptrdiff_t(i));
  p.slots.erase(p.slots.begin() + std::ptrdiff_t(i));
  if (!p.take_expected(m->source, m->payload.size()))
    throw InternalError("SimGridCommunicator rank " + std::to_string(rank_) + ": message of " +
                        std::to_string(m->payload.size()) + " bytes with tag " +
                        std::to_string(m->tag) + " from rank " + std::to_string(m->source) +
                        " matches no posted receive");
  count_received(m->payload.size());
  return std::move(*m);
}

void SimGridCommunicator::wait_sent() {
  SL_CHECK_EQ(run_ops_, 0.0);
  catch_up();
  if (queued_arrival_ > s4u::Engine::get_clock()) s4u::this_actor::sleep_until(queued_arrival_);
  s4u::Comm::wait_all(pending_);
  pending_.clear();
}

void SimGridCommunicator::work(ProtocolWork kind, double amount) {
  const WorkAmount item{kind, amount};
  work_together(std::span(&item, 1));
}

void SimGridCommunicator::work_together(std::span<const WorkAmount> items) {
  SL_CHECK_EQ(run_ops_, 0.0);
  const double ops = price(cost_, items);
  if (!look_ahead_) {
    execute_ops(ops);
    return;
  }
  // Alone on the host: the work takes its price over the speed of one of its cores.
  if (ops > 0) ahead_ = clock() + ops / s4u::this_actor::get_host()->get_speed();
  inbox_known_ = false;
}

s4u::Mailbox* SimGridCommunicator::mailbox(int rank, int tag) const {
  return s4u::Mailbox::by_name("m-" + std::to_string(frame_) + "-" + std::to_string(rank) + "-" +
                               std::to_string(tag));
}

double SimGridCommunicator::price(const CostModel& cost, std::span<const WorkAmount> items) {
  double ops = 0;
  for (const WorkAmount& w : items) ops += price(cost, w.kind) * w.amount;
  return ops;
}

double SimGridCommunicator::price(const CostModel& cost, ProtocolWork kind) {
  switch (kind) {
    case ProtocolWork::EncodedBytes:
      return cost.per_encoded_byte;
    case ProtocolWork::LzoCompressedBytes:
      return cost.per_lzo_compressed_byte;
    case ProtocolWork::LzoDecompressedBytes:
      return cost.per_lzo_decompressed_byte;
    case ProtocolWork::QuantizedPixels:
      return cost.per_quantized_pixel;
    case ProtocolWork::CompositedPixels:
      return cost.per_composited_pixel;
    case ProtocolWork::ScannedPixels:
      return cost.per_scanned_pixel;
    case ProtocolWork::AppliedSpanPixels:
      return cost.per_span_pixel_applied;
    case ProtocolWork::Polls:
      return cost.per_poll;
  }
  throw InternalError("SimGridCommunicator: unknown ProtocolWork " + std::to_string(int(kind)));
}

}  // namespace sortlast::sim
