#include "sim/transport/mpi_communicator.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <limits>
#include <stdexcept>
#include <string>
#include <thread>

#include "kernel/util/error.h"

namespace sortlast::sim {

namespace {

// Polling interval while messages move (see MpiCommunicator::await).
constexpr int kTransferPollUs = 50;

}  // namespace

void check_mpi(int code, const char* what) {
  if (code == MPI_SUCCESS) return;
  char text[MPI_MAX_ERROR_STRING];
  int length = 0;
  MPI_Error_string(code, text, &length);
  throw InternalError(std::string(what) + " failed: " + std::string(text, size_t(length)));
}

MpiCommunicator::MpiCommunicator(MPI_Comm comm) : comm_(comm) {
  check_mpi(MPI_Comm_rank(comm_, &rank_), "MPI_Comm_rank");
  check_mpi(MPI_Comm_size(comm_, &size_), "MPI_Comm_size");
}

// A payload still in flight must outlive its request: finish them (an endpoint is destroyed
// after its protocol completed, so this returns at once unless an error unwinds the stack, and
// then MPI_Abort follows anyway).
MpiCommunicator::~MpiCommunicator() {
  for (Pending& p : pending_)
    if (p.request != MPI_REQUEST_NULL) MPI_Request_free(&p.request);
  for (Posted& p : posted_) {
    if (p.request == MPI_REQUEST_NULL) continue;
    MPI_Cancel(&p.request);
    MPI_Request_free(&p.request);
  }
}

void MpiCommunicator::send(int dest, int tag, std::vector<std::byte> payload) {
  SL_CHECK(dest >= 0 && dest < size_);
  SL_CHECK_LE(payload.size(), size_t(std::numeric_limits<int>::max()));
  count_sent(payload.size());
  reap_completed();
  Pending& p = pending_.emplace_back();
  p.payload = std::move(payload);
  check_mpi(MPI_Isend(p.payload.data(), int(p.payload.size()), MPI_BYTE, dest, tag, comm_,
                      &p.request),
            "MPI_Isend");
}

void MpiCommunicator::reap_completed() {
  while (!pending_.empty()) {
    int done = 0;
    check_mpi(MPI_Test(&pending_.front().request, &done, MPI_STATUS_IGNORE), "MPI_Test");
    if (!done) break;
    pending_.pop_front();
  }
}

void MpiCommunicator::post_receive(int tag, int source, size_t max_bytes) {
  SL_CHECK(source >= 0 && source < size_);
  SL_CHECK_LE(max_bytes, size_t(std::numeric_limits<int>::max()));
  Posted& p = posted_.emplace_back();
  p.tag = tag;
  p.source = source;
  p.buffer.resize(max_bytes);
  check_mpi(MPI_Irecv(p.buffer.data(), int(max_bytes), MPI_BYTE, source, tag, comm_, &p.request),
            "MPI_Irecv");
}

std::optional<Message> MpiCommunicator::try_receive(int tag) {
  const bool posted = std::any_of(posted_.begin(), posted_.end(),
                                  [tag](const Posted& p) { return p.tag == tag; });
  return posted ? try_receive_posted(tag) : try_receive_probed(tag);
}

std::optional<Message> MpiCommunicator::try_receive_posted(int tag) {
  std::vector<MPI_Request> requests;
  std::vector<size_t> where;
  for (size_t i = 0; i < posted_.size(); ++i)
    if (posted_[i].tag == tag) {
      requests.push_back(posted_[i].request);
      where.push_back(i);
    }
  int index = MPI_UNDEFINED, flag = 0;
  MPI_Status status;
  check_mpi(MPI_Testany(int(requests.size()), requests.data(), &index, &flag, &status),
            "MPI_Testany");
  if (!flag || index == MPI_UNDEFINED) return std::nullopt;
  int count = 0;
  check_mpi(MPI_Get_count(&status, MPI_BYTE, &count), "MPI_Get_count");
  Posted& p = posted_[where[size_t(index)]];
  SL_CHECK_EQ(status.MPI_SOURCE, p.source);
  Message m;
  m.source = p.source;
  m.tag = tag;
  m.payload = std::move(p.buffer);
  m.payload.resize(size_t(count));
  posted_.erase(posted_.begin() + std::ptrdiff_t(where[size_t(index)]));
  count_received(m.payload.size());
  return m;
}

std::optional<Message> MpiCommunicator::try_receive_probed(int tag) {
  int flag = 0;
  MPI_Status status;
  check_mpi(MPI_Iprobe(MPI_ANY_SOURCE, tag, comm_, &flag, &status), "MPI_Iprobe");
  if (!flag) return std::nullopt;
  int count = 0;
  check_mpi(MPI_Get_count(&status, MPI_BYTE, &count), "MPI_Get_count");
  Message m;
  m.source = status.MPI_SOURCE;
  m.tag = tag;
  m.payload.resize(size_t(count));
  // Receive exactly the probed message (same source and tag: MPI keeps their order).
  check_mpi(MPI_Recv(m.payload.data(), count, MPI_BYTE, status.MPI_SOURCE, tag, comm_,
                     MPI_STATUS_IGNORE),
            "MPI_Recv");
  count_received(m.payload.size());
  return m;
}

Message MpiCommunicator::receive(int tag) {
  PollBackoff backoff;
  for (;;) {
    if (std::optional<Message> m = try_receive(tag)) return std::move(*m);
    reap_completed();
    backoff.wait();
  }
}

void MpiCommunicator::await(int /*tag*/, PollBackoff& /*backoff*/) {
  reap_completed();
  std::this_thread::sleep_for(std::chrono::microseconds(kTransferPollUs));
}

void MpiCommunicator::wait_sent() {
  PollBackoff backoff;
  for (;;) {
    reap_completed();
    if (pending_.empty()) return;
    // Later requests may be done before the first: test them all.
    bool all = true;
    for (Pending& p : pending_) {
      int done = 0;
      check_mpi(MPI_Test(&p.request, &done, MPI_STATUS_IGNORE), "MPI_Test");
      all = all && done;
    }
    if (all) {
      pending_.clear();
      return;
    }
    backoff.wait();
  }
}

int world_rank() {
  int r = 0;
  MPI_Comm_rank(MPI_COMM_WORLD, &r);
  return r;
}

int world_size() {
  int n = 1;
  MPI_Comm_size(MPI_COMM_WORLD, &n);
  return n;
}

void sleepy_barrier() {
  MPI_Request request;
  check_mpi(MPI_Ibarrier(MPI_COMM_WORLD, &request), "MPI_Ibarrier");
  PollBackoff backoff(50);
  for (;;) {
    int done = 0;
    check_mpi(MPI_Test(&request, &done, MPI_STATUS_IGNORE), "MPI_Test");
    if (done) return;
    backoff.wait();
  }
}

// Runs `step` on every rank; if it throws on any rank, every rank returns the worst status
// (2 bad input, 3 internal), the error printed once: by rank 0 if it failed, else by the
// lowest failing rank. No rank is left waiting for another.
int collective_step(const std::function<void()>& step) {
  int status = 0;
  std::string message;
  try {
    step();
  } catch (const UserError& e) {
    status = 2;
    message = std::string("error: ") + e.what();
  } catch (const InternalError& e) {
    status = 3;
    message = e.what();
  } catch (const std::exception& e) {
    status = 2;
    message = std::string("error: ") + e.what();
  }
  int worst = 0;
  MPI_Allreduce(&status, &worst, 1, MPI_INT, MPI_MAX, MPI_COMM_WORLD);
  if (worst == 0) return 0;
  const int size = world_size();
  int reporter = status != 0 ? world_rank() : size;
  int first = size;
  MPI_Allreduce(&reporter, &first, 1, MPI_INT, MPI_MIN, MPI_COMM_WORLD);
  if (world_rank() == first) {
    if (size > 1)
      std::fprintf(stderr, "sortlast: rank %d: %s\n", first, message.c_str());
    else
      std::fprintf(stderr, "sortlast: %s\n", message.c_str());
  }
  return worst;
}

// An error inside a frame: other ranks may be waiting for this one's messages, so end them all.
namespace {

[[noreturn]] void abort_all(const std::string& message, int status) {
  std::fprintf(stderr, "sortlast: rank %d: %s (aborting every rank)\n", world_rank(),
               message.c_str());
  std::fflush(stderr);
  MPI_Abort(MPI_COMM_WORLD, status);
  std::exit(status);
}

}  // namespace

void or_abort(const std::function<void()>& f) {
  try {
    f();
  } catch (const UserError& e) {
    abort_all(std::string("error: ") + e.what(), 2);
  } catch (const InternalError& e) {
    abort_all(e.what(), 3);
  } catch (const std::exception& e) {
    abort_all(std::string("error: ") + e.what(), 2);
  }
}

// MPI_Init_thread and MPI_Finalize around `body`, which returns the exit status.
int with_mpi(const std::function<int()>& body) {
  int provided = 0;
  MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
  if (provided < MPI_THREAD_FUNNELED) {
    std::fprintf(stderr, "sortlast: MPI provides thread level %d, MPI_THREAD_FUNNELED needed\n",
                 provided);
    MPI_Abort(MPI_COMM_WORLD, 3);
  }
  const int status = body();
  MPI_Finalize();
  return status;
}

}  // namespace sortlast::sim

