// Where a simulated frame's time goes: per node and per actor, the intervals of each phase of
// the frame (simulated seconds since the simulation started), and the frame's critical path
// (experiments/README.md, "Timelines").
//
// The simulator records an interval whenever an actor executes charged work or waits; a
// RecordingCommunicator wraps a node's (or the master's) endpoint so that the protocol's own
// steps (kernel/cluster/communicator.h) are split into work (inside Communicator::work) and waiting
// (inside receive and wait_sent) without the protocol knowing. Intervals of zero length are not
// kept, except each render actor's one. The critical path is computed afterwards from the recorded
// intervals and messages only.
#pragma once

#include <chrono>
#include <functional>

#include <optional>
#include <string>
#include <vector>

#include "kernel/cluster/communicator.h"
#include "kernel/cluster/strategies/registry.h"
#include "sim/transport/simgrid_communicator.h"

namespace sortlast::sim {

inline constexpr int kMasterNode = -1;  // PhaseInterval::node of the master

enum class Phase {
  // Actors' own intervals.
  Render,             // render actor: from the frame's start on the node to its last blend
  Scan,               // comm actor: occlusion scan and span sends
  ApplySpans,         // comm actor: received spans applied to the shared buffer while rendering
  EncodeFragments,    // comm actor: fragments quantized / compressed / copied, sends posted
  WaitFragments,      // comm actor: waiting for a fragment of its tile
  Composite,          // comm actor: a received fragment decoded and composited
  WaitFragmentsSent,  // comm actor: its tile complete, waiting for its own fragments to leave
  EncodeTile,         // comm actor: tile quantized, send posted
  WaitTileSent,       // comm actor: waiting for the tile to reach the master
  WaitTiles,          // master: waiting for a tile
  Assemble,           // master: a tile copied into the frame
  // Critical-path segments that are no actor's own interval.
  FrameStart,        // from the frame's first start anywhere to this node's start
  FragmentTransfer,  // a fragment on the network (or a node's own fragments leaving it)
  TileTransfer,      // a tile on the network
};
const char* phase_name(Phase phase);

enum class ActorKind { Render, Comm, Master, Critical };

struct PhaseInterval {
  int frame = 0;
  int node = 0;  // 0 .. nodes-1, or kMasterNode
  ActorKind actor = ActorKind::Comm;
  int core = 0;  // render actor's index on its node; 0 otherwise
  Phase phase = Phase::Render;
  double start = 0, end = 0;  // simulated seconds, start <= end
  int peer = -1;              // waits that a message ended: its source node; -1 otherwise
};
// "render-<core>", "comm", "master" or "critical".
std::string actor_name(const PhaseInterval& interval);

// A fragment or tile handed to the network (spans are not followed by the critical path).
struct MessageSent {
  int source = 0, dest = 0;  // nodes; kMasterNode for the master
  int tag = 0;
  double time = 0;      // simulated seconds
  size_t position = 0;  // the frame's intervals recorded before it (FrameTimeline::intervals)
};

// One frame's record, filled while it is simulated.
struct FrameTimeline {
  int frame = 0;
  double start = 0, end = 0;  // first node started, master assembled (simulated s)
  std::vector<double> render_start, render_end;  // per node
  std::vector<PhaseInterval> intervals;          // in the order they ended
  std::vector<MessageSent> sends;

  // Appends an interval unless it is empty (a render actor's is kept even then).
  void add(const PhaseInterval& interval);
};

// The chain of dependencies that ends at the frame's end, walked backwards from the master's
// last tile (experiments/README.md, "Timelines", defines each step). Its segments are
// contiguous and cover [start, end] of the frame, latest first; consecutive ones of one phase on
// one node are one segment.
struct CriticalPath {
  std::vector<PhaseInterval> segments;  // actor Critical, node = where the time is spent
  double seconds(Phase phase) const;    // time of the path spent in `phase`
  double total() const;
  // The phase holding the largest share of the path (ties: the earliest in Phase's order);
  // nullopt for an empty path.
  std::optional<Phase> dominant() const;
};
CriticalPath critical_path(const FrameTimeline& frame);

// Slowest node's render time over the mean of the nodes' render times (1 when they are all 0).
double render_imbalance(const FrameTimeline& frame);

// Writes the intervals of `frames` and the critical path `path` (of the last frame) as CSV to
// `path_name` (experiments/README.md, "Timelines": config, frame, node, actor, phase, start_s,
// end_s), atomically. UserError if the file cannot be written.
void write_timeline_csv(const std::string& path_name, size_t config_index,
                        const std::vector<PhaseInterval>& intervals);

// A Communicator that forwards to `inner` and records, into `timeline`, each work() call that
// takes time as `work_phase` (received spans applied: as ApplySpans), and each receive(),
// wait_sent() or await() as `wait_phase` (an await up to the message that a try_receive then
// takes, whose sender it names); every fragment or tile sent is recorded as a MessageSent.
// `inner` and `timeline` must outlive it; used by one actor.
class RecordingCommunicator final : public Communicator {
 public:
  RecordingCommunicator(SimGridCommunicator& inner, FrameTimeline& timeline, int node,
                        ActorKind actor)
      : inner_(inner), timeline_(timeline), node_(node), actor_(actor) {}

  // What the following calls are recorded as.
  void set_phases(Phase work_phase, Phase wait_phase) {
    work_phase_ = work_phase;
    wait_phase_ = wait_phase;
  }

  int rank() const override { return inner_.rank(); }
  int size() const override { return inner_.size(); }
  void send(int dest, int tag, std::vector<std::byte> payload) override;
  void post_receive(int tag, int source, size_t max_bytes) override {
    inner_.post_receive(tag, source, max_bytes);
  }
  std::optional<Message> try_receive(int tag) override;
  Message receive(int tag) override;
  void wait_sent() override;
  void work(ProtocolWork kind, double amount) override;
  // One interval for all the items, which must all be recorded as one phase.
  void work_together(std::span<const WorkAmount> items) override;
  // A run of them is one interval, recorded by finish_sends; each message's MessageSent has
  // the moment inner_ handed it to the network, inside that interval, and the position after it.
  double send_after_work(std::span<const WorkAmount> work, int dest, int tag,
                         std::vector<std::byte> payload) override;
  void finish_sends() override;
  void sleep(std::chrono::microseconds d) override { inner_.sleep(d); }
  void await(int tag, PollBackoff& backoff) override;

 private:
  Phase phase_of(ProtocolWork kind) const {
    return kind == ProtocolWork::AppliedSpanPixels ? Phase::ApplySpans : work_phase_;
  }
  int node_of(int rank) const { return rank == inner_.size() - 1 ? kMasterNode : rank; }
  void record(Phase phase, double start, int peer = -1);
  // The endpoint's clock, which may run ahead of SimGrid's (SimGridCommunicator::clock).
  double now() const { return inner_.clock(); }

  SimGridCommunicator& inner_;
  FrameTimeline& timeline_;
  int node_;
  ActorKind actor_;
  Phase work_phase_ = Phase::EncodeFragments, wait_phase_ = Phase::WaitFragments;
  double awaiting_since_ = -1;  // an await() not yet ended by a message, or -1
  int awaited_tag_ = -1;        // its tag
  double run_start_ = -1;       // a run of send_after_work: when it began, or -1
  Phase run_phase_ = Phase::EncodeFragments;
  std::vector<size_t> run_sends_;  // its messages' indices in timeline_.sends
};

// A Communicator that forwards to `inner` and records, on a real clock (seconds), where a
// measured node's communication thread spends its compositing: waiting (inside receive, inside
// await until the awaited message is taken, inside wait_sent) and working (the time between two
// waits, however it is spent: encoding, compositing, copying). For the MPI backend, where work
// takes real time instead of being charged. Nothing is recorded before the first step() (the
// exchange during rendering is not split); the phases follow the steps as the simulator's do,
// and once a tile has arrived the node is the master assembling (node kMasterNode).
class MeasuredRecorder final : public Communicator {
 public:
  MeasuredRecorder(Communicator& inner, std::function<double()> clock,
                   std::vector<PhaseInterval>& out, int frame, int node)
      : inner_(inner), clock_(std::move(clock)), out_(out), frame_(frame), node_(node) {}

  void step(CompositingStep step);
  // Closes the work interval since the last wait (call after the frame's last step).
  void finish() { work_until(clock_()); }

  int rank() const override { return inner_.rank(); }
  int size() const override { return inner_.size(); }
  void send(int dest, int tag, std::vector<std::byte> payload) override {
    inner_.send(dest, tag, std::move(payload));
  }
  void post_receive(int tag, int source, size_t max_bytes) override {
    inner_.post_receive(tag, source, max_bytes);
  }
  std::optional<Message> try_receive(int tag) override;
  Message receive(int tag) override;
  void wait_sent() override;
  void work(ProtocolWork kind, double amount) override { inner_.work(kind, amount); }
  void work_together(std::span<const WorkAmount> items) override { inner_.work_together(items); }
  double send_after_work(std::span<const WorkAmount> work, int dest, int tag,
                         std::vector<std::byte> payload) override {
    return inner_.send_after_work(work, dest, tag, std::move(payload));
  }
  void finish_sends() override { inner_.finish_sends(); }
  void sleep(std::chrono::microseconds d) override { inner_.sleep(d); }
  void await(int tag, PollBackoff& backoff) override;

 private:
  bool recording() const { return mark_ >= 0; }
  void work_until(double t);
  void waited(int tag, double start, int source);
  void add(Phase phase, double start, double end, int peer);

  Communicator& inner_;
  std::function<double()> clock_;
  std::vector<PhaseInterval>& out_;
  int frame_, node_;
  bool master_ = false;  // a tile has arrived: this rank is the master, assembling
  Phase work_phase_ = Phase::EncodeFragments, sent_phase_ = Phase::WaitFragmentsSent;
  double mark_ = -1;            // end of the last interval; -1 until the first step
  double awaiting_since_ = -1;  // an await() not yet ended by its message, or -1
  int awaited_tag_ = -1;
};

}  // namespace sortlast::sim
