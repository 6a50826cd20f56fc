#include "kernel/cluster/communicator.h"

#include <algorithm>
#include <chrono>
#include <thread>
#include <utility>

namespace sortlast {

void Communicator::sleep(std::chrono::microseconds d) { std::this_thread::sleep_for(d); }

void Communicator::work_together(std::span<const WorkAmount> items) {
  for (const WorkAmount& w : items) work(w.kind, w.amount);
}

double Communicator::send_after_work(std::span<const WorkAmount> work, int dest, int tag,
                                     std::vector<std::byte> payload) {
  work_together(work);
  send(dest, tag, std::move(payload));
  return -1;
}

void Communicator::await(int /*tag*/, PollBackoff& backoff) {
  backoff.wait(*this);
  work(ProtocolWork::Polls, 1);
}

void PollBackoff::wait() {
  std::this_thread::sleep_for(std::chrono::microseconds(us_));
  us_ = std::min(us_ * 2, max_us_);
}

void PollBackoff::wait(Communicator& comm) {
  comm.sleep(std::chrono::microseconds(us_));
  us_ = std::min(us_ * 2, max_us_);
}

}  // namespace sortlast
