#include "kernel/cluster/loopback.h"

#include <chrono>
#include <string>

#include "kernel/util/error.h"

namespace sortlast {

LoopbackNetwork::LoopbackNetwork(int size, Mode mode) : mode_(mode), queues_(size_t(size)) {
  SL_CHECK_GE(size, 1);
  for (int r = 0; r < size; ++r)
    endpoints_.push_back(std::make_unique<LoopbackCommunicator>(*this, r));
}

LoopbackNetwork::~LoopbackNetwork() = default;

size_t LoopbackNetwork::in_flight() const {
  std::lock_guard lock(mutex_);
  size_t n = 0;
  for (const auto& by_tag : queues_)
    for (const auto& [tag, queue] : by_tag) n += queue.size();
  return n;
}

void LoopbackCommunicator::send(int dest, int tag, std::vector<std::byte> payload) {
  SL_CHECK(dest >= 0 && dest < size());
  count_sent(payload.size());
  {
    std::lock_guard lock(network_.mutex_);
    network_.queues_[size_t(dest)][tag].push_back(Message{rank_, tag, std::move(payload)});
  }
  network_.arrived_.notify_all();
}

void LoopbackCommunicator::post_receive(int tag, int source, size_t max_bytes) {
  SL_CHECK(source >= 0 && source < size());
  posted_[tag].emplace(source, max_bytes);
}

Message LoopbackCommunicator::take_posted(Message m) {
  const auto tag = posted_.find(m.tag);
  if (tag == posted_.end()) return m;
  const auto it = tag->second.find(m.source);
  if (it == tag->second.end())
    throw InternalError("loopback rank " + std::to_string(rank_) + ": message with tag " +
                        std::to_string(m.tag) + " from rank " + std::to_string(m.source) +
                        " has no receive posted for it");
  if (m.payload.size() > it->second)
    throw InternalError("loopback rank " + std::to_string(rank_) + ": message with tag " +
                        std::to_string(m.tag) + " from rank " + std::to_string(m.source) +
                        " has " + std::to_string(m.payload.size()) +
                        " bytes, its posted receive at most " + std::to_string(it->second));
  tag->second.erase(it);
  return m;
}

std::optional<Message> LoopbackCommunicator::try_receive(int tag) {
  std::lock_guard lock(network_.mutex_);
  auto& queues = network_.queues_[size_t(rank_)];
  const auto it = queues.find(tag);
  if (it == queues.end() || it->second.empty()) return std::nullopt;
  Message m = std::move(it->second.front());
  it->second.pop_front();
  count_received(m.payload.size());
  return take_posted(std::move(m));
}

Message LoopbackCommunicator::receive(int tag) {
  std::unique_lock lock(network_.mutex_);
  auto& queue = network_.queues_[size_t(rank_)][tag];
  if (queue.empty()) {
    if (network_.mode_ == LoopbackNetwork::Mode::Stepped)
      throw InternalError("loopback rank " + std::to_string(rank_) + ": receive(tag " +
                          std::to_string(tag) +
                          ") on an empty queue in Stepped mode would wait forever");
    const bool got = network_.arrived_.wait_for(lock, std::chrono::seconds(60),
                                                [&] { return !queue.empty(); });
    if (!got)
      throw InternalError("loopback rank " + std::to_string(rank_) + ": no message with tag " +
                          std::to_string(tag) + " for 60 s (protocol deadlock?)");
  }
  Message m = std::move(queue.front());
  queue.pop_front();
  count_received(m.payload.size());
  return take_posted(std::move(m));
}

}  // namespace sortlast
