#include "sim/simgrid_communicator.h"

#include <string>

#include "kernel/error.h"

namespace sortlast::sim {

namespace s4u = simgrid::s4u;

void execute_ops(double ops) {
  if (ops > 0) s4u::this_actor::execute(ops);
}

void SimGridCommunicator::send(int dest, int tag, std::vector<std::byte> payload) {
  SL_CHECK(dest >= 0 && dest < size_);
  const uint64_t wire = message_bytes(payload.size());
  count_sent(payload.size());
  auto* m = new Message{rank_, tag, std::move(payload)};
  s4u::Mailbox* box = mailbox(dest, tag);
  if (tag == kSpanTag)
    box->put_init(m, wire)->detach([](void* p) { delete static_cast<Message*>(p); });
  else
    pending_.push_back(box->put_async(m, wire));
}

void SimGridCommunicator::post_receive(int tag, int source, size_t max_bytes) {
  SL_CHECK(source >= 0 && source < size_);
  Posted& p = posted_[tag];
  p.slots.push_back(std::make_unique<Message*>(nullptr));
  p.comms.push_back(mailbox(rank_, tag)->get_async<Message>(p.slots.back().get()));
  p.expected.emplace(source, max_bytes);
}

std::optional<Message> SimGridCommunicator::try_receive(int tag) {
  const auto posted = posted_.find(tag);
  if (posted != posted_.end()) {
    if (posted->second.comms.empty()) return std::nullopt;
    const ssize_t i = s4u::Comm::test_any(posted->second.comms);
    if (i < 0) return std::nullopt;
    return take_posted(posted->second, size_t(i));
  }
  if (!mailbox(rank_, tag)->listen()) return std::nullopt;
  return receive(tag);
}

Message SimGridCommunicator::receive(int tag) {
  const auto posted = posted_.find(tag);
  if (posted != posted_.end()) {
    if (posted->second.comms.empty())
      throw InternalError("SimGridCommunicator rank " + std::to_string(rank_) + ": receive(tag " +
                          std::to_string(tag) +
                          ") with every posted receive taken would wait forever");
    return take_posted(posted->second, size_t(s4u::Comm::wait_any(posted->second.comms)));
  }
  std::unique_ptr<Message> m(mailbox(rank_, tag)->get<Message>());
  count_received(m->payload.size());
  return std::move(*m);
}

// Takes the completed receive i: the message must be one of those posted for.
Message SimGridCommunicator::take_posted(Posted& p, size_t i) {
  std::unique_ptr<Message> m(*p.slots[i]);
  p.comms.erase(p.comms.begin() + std::ptrdiff_t(i));
  p.slots.erase(p.slots.begin() + std::ptrdiff_t(i));
  const auto it = p.expected.find(m->source);
  if (it == p.expected.end() || m->payload.size() > it->second)
    throw InternalError("SimGridCommunicator rank " + std::to_string(rank_) + ": message of " +
                        std::to_string(m->payload.size()) + " bytes with tag " +
                        std::to_string(m->tag) + " from rank " + std::to_string(m->source) +
                        " matches no posted receive");
  p.expected.erase(it);
  count_received(m->payload.size());
  return std::move(*m);
}

void SimGridCommunicator::wait_sent() {
  s4u::Comm::wait_all(pending_);
  pending_.clear();
}

void SimGridCommunicator::work(ProtocolWork kind, double amount) {
  execute_ops(price(cost_, kind) * amount);
}

s4u::Mailbox* SimGridCommunicator::mailbox(int rank, int tag) const {
  return s4u::Mailbox::by_name("m-" + std::to_string(frame_) + "-" + std::to_string(rank) + "-" +
                               std::to_string(tag));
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
  }
  throw InternalError("SimGridCommunicator: unknown ProtocolWork " + std::to_string(int(kind)));
}

}  // namespace sortlast::sim
