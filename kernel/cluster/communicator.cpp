#include "kernel/cluster/communicator.h"

#include <algorithm>
#include <chrono>
#include <thread>

namespace sortlast {

void Communicator::sleep(std::chrono::microseconds d) { std::this_thread::sleep_for(d); }

void Communicator::work_together(std::span<const WorkAmount> items) {
  for (const WorkAmount& w : items) work(w.kind, w.amount);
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
