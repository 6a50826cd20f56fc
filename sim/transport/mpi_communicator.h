// The kernel's Communicator over MPI (kernel/cluster/communicator.h): the third transport of the
// shared compositing and occlusion logic, beside SimGrid mailboxes and the loopback.
//
// Threading: only the thread that owns the endpoint calls MPI (MPI_THREAD_FUNNELED: the rank's
// communication thread; render threads never touch MPI).
// Receiving: a posted receive is an MPI_Irecv from its source into a buffer of its maximum size,
// and try_receive() of a posted tag takes whichever completed first (MPI_Testany), so large
// fragments from several senders move at once; an unposted tag (spans: small, eager) is probed
// (MPI_Iprobe) and received as it comes.
// Waiting: receive() and wait_sent() poll (MPI_Testany or MPI_Iprobe / MPI_Test) and sleep between
// polls, starting at 20 us and backing off to 500 us, instead of spinning in MPI_Probe: ranks that
// share cores (several processes on one machine) must leave the cores to render threads.
// Buffers: send() keeps each payload until its MPI_Isend completes (wait_sent() or a later
// send() that finds it done).
#pragma once

#include <mpi.h>

#include <cstddef>
#include <deque>
#include <functional>
#include <optional>
#include <vector>

#include "kernel/cluster/communicator.h"

namespace sortlast::sim {

class MpiCommunicator final : public Communicator {
 public:
  explicit MpiCommunicator(MPI_Comm comm);
  ~MpiCommunicator() override;
  MpiCommunicator(const MpiCommunicator&) = delete;
  MpiCommunicator& operator=(const MpiCommunicator&) = delete;

  int rank() const override { return rank_; }
  int size() const override { return size_; }
  void send(int dest, int tag, std::vector<std::byte> payload) override;
  void post_receive(int tag, int source, size_t max_bytes) override;
  std::optional<Message> try_receive(int tag) override;
  Message receive(int tag) override;
  void wait_sent() override;
  // Between polls of a posted tag: at most 50 us. Over TCP, OpenMPI moves a large message's
  // data only inside MPI calls of both ranks, one socket buffer per call; a rank that sleeps
  // 500 us between calls (the default backoff) caps a GigE transfer near a buffer per 500 us.
  void await(int tag, PollBackoff& backoff) override;

  size_t pending_sends() const { return pending_.size(); }

 private:
  struct Pending {
    std::vector<std::byte> payload;
    MPI_Request request = MPI_REQUEST_NULL;
  };
  struct Posted {
    int tag = 0, source = 0;
    std::vector<std::byte> buffer;  // the receive's maximum size; MPI writes into it
    MPI_Request request = MPI_REQUEST_NULL;
  };
  void reap_completed();
  std::optional<Message> try_receive_posted(int tag);
  std::optional<Message> try_receive_probed(int tag);

  MPI_Comm comm_;
  int rank_ = 0, size_ = 1;
  std::deque<Pending> pending_;
  std::vector<Posted> posted_;  // not yet completed (a vector's move keeps its buffer in place)
};

// Throws InternalError naming `what` and MPI's message unless `code` is MPI_SUCCESS.
void check_mpi(int code, const char* what);

// ---- Running a command on every rank ----------------------------------------------------------

int world_rank();
int world_size();

// MPI_Barrier that sleeps while it waits (polls of at most 50 us), so waiting ranks leave
// shared cores to the ranks still working.
void sleepy_barrier();

// MPI_Init_thread (MPI_THREAD_FUNNELED) and MPI_Finalize around `body`, which returns the exit
// status.
int with_mpi(const std::function<int()>& body);

// Runs `step` on every rank; if it throws on any rank, every rank returns the worst status
// (2 bad input, 3 internal), the error printed once: by rank 0 if it failed, else by the
// lowest failing rank. No rank is left waiting for another. 0 when every rank succeeded.
int collective_step(const std::function<void()>& step);

// Runs `f`; if it throws (other ranks may be waiting for this one's messages), prints the rank
// and the message and MPI_Aborts every rank with status 2 (bad input) or 3 (internal error).
void or_abort(const std::function<void()>& f);

}  // namespace sortlast::sim
