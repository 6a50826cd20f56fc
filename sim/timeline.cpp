#include "sim/timeline.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <simgrid/s4u.hpp>

#include "kernel/util/error.h"
#include "kernel/util/number_text.h"
#include "kernel/util/atomic_file.h"
#include "sim/runner.h"

namespace sortlast::sim {

namespace {

// Simulated clock readings that meet: times read with no simulation call between them are
// equal, so this only absorbs rounding in sums.
constexpr double kEps = 1e-9;  // s

}  // namespace

const char* phase_name(Phase phase) {
  switch (phase) {
    case Phase::Render:
      return "render";
    case Phase::Scan:
      return "scan";
    case Phase::ApplySpans:
      return "apply_spans";
    case Phase::EncodeFragments:
      return "encode_fragments";
    case Phase::WaitFragments:
      return "wait_fragments";
    case Phase::Composite:
      return "composite";
    case Phase::WaitFragmentsSent:
      return "wait_fragments_sent";
    case Phase::EncodeTile:
      return "encode_tile";
    case Phase::WaitTileSent:
      return "wait_tile_sent";
    case Phase::WaitTiles:
      return "wait_tiles";
    case Phase::Assemble:
      return "assemble";
    case Phase::FrameStart:
      return "frame_start";
    case Phase::FragmentTransfer:
      return "fragment_transfer";
    case Phase::TileTransfer:
      return "tile_transfer";
  }
  throw InternalError("phase_name: unknown Phase " + std::to_string(int(phase)));
}

std::string actor_name(const PhaseInterval& interval) {
  switch (interval.actor) {
    case ActorKind::Render:
      return "render-" + std::to_string(interval.core);
    case ActorKind::Comm:
      return "comm";
    case ActorKind::Master:
      return "master";
    case ActorKind::Critical:
      return "critical";
  }
  throw InternalError("actor_name: unknown ActorKind " + std::to_string(int(interval.actor)));
}

void FrameTimeline::add(const PhaseInterval& interval) {
  SL_CHECK_LE(interval.start, interval.end);
  // A render actor that found no brick keeps its empty interval, so that every node shows.
  if (interval.end > interval.start || interval.actor == ActorKind::Render)
    intervals.push_back(interval);
}

// ---- Recording -------------------------------------------------------------------------------

void RecordingCommunicator::record(Phase phase, double start, int peer) {
  timeline_.add(PhaseInterval{timeline_.frame, node_, actor_, 0, phase, start, now(), peer});
}

void RecordingCommunicator::send(int dest, int tag, std::vector<std::byte> payload) {
  if (tag != kSpanTag)
    timeline_.sends.push_back(
        MessageSent{node_, node_of(dest), tag, now(), timeline_.intervals.size()});
  inner_.send(dest, tag, std::move(payload));
}

Message RecordingCommunicator::receive(int tag) {
  const double start = now();
  Message m = inner_.receive(tag);
  record(wait_phase_, start, node_of(m.source));
  return m;
}

void RecordingCommunicator::wait_sent() {
  const double start = now();
  inner_.wait_sent();
  record(wait_phase_, start);
}

void RecordingCommunicator::work(ProtocolWork kind, double amount) {
  const double start = now();
  inner_.work(kind, amount);
  if (now() == start) return;  // unpriced work (a poll) leaves no interval
  record(phase_of(kind), start);
}

void RecordingCommunicator::work_together(std::span<const WorkAmount> items) {
  if (items.empty()) return;
  const Phase phase = phase_of(items.front().kind);
  for (const WorkAmount& w : items) SL_CHECK_EQ(int(phase_of(w.kind)), int(phase));
  const double start = now();
  inner_.work_together(items);
  if (now() != start) record(phase, start);
}

double RecordingCommunicator::send_after_work(std::span<const WorkAmount> work, int dest,
                                              int tag, std::vector<std::byte> payload) {
  if (run_start_ < 0) {
    run_start_ = now();
    run_phase_ = work.empty() ? work_phase_ : phase_of(work.front().kind);
  }
  for (const WorkAmount& w : work) SL_CHECK_EQ(int(phase_of(w.kind)), int(run_phase_));
  const double handed = inner_.send_after_work(work, dest, tag, std::move(payload));
  if (tag != kSpanTag) {
    run_sends_.push_back(timeline_.sends.size());
    timeline_.sends.push_back(MessageSent{node_, node_of(dest), tag,
                                          handed < 0 ? now() : handed, 0});
  }
  return handed;
}

void RecordingCommunicator::finish_sends() {
  inner_.finish_sends();
  if (run_start_ < 0) return;
  record(run_phase_, run_start_);
  for (size_t i : run_sends_) timeline_.sends[i].position = timeline_.intervals.size();
  run_sends_.clear();
  run_start_ = -1;
}

std::optional<Message> RecordingCommunicator::try_receive(int tag) {
  std::optional<Message> m = inner_.try_receive(tag);
  if (m && awaiting_since_ >= 0 && tag == awaited_tag_) {
    record(wait_phase_, awaiting_since_, node_of(m->source));
    awaiting_since_ = -1;
  }
  return m;
}

void RecordingCommunicator::await(int tag, PollBackoff& backoff) {
  if (awaiting_since_ < 0 || tag != awaited_tag_) awaiting_since_ = now();
  awaited_tag_ = tag;
  inner_.await(tag, backoff);
}

// ---- Measured ------------------------------------------------------------------------------

void MeasuredRecorder::step(CompositingStep step) {
  const double t = clock_();
  if (recording()) {
    work_until(t);
  } else {
    mark_ = t;
  }
  switch (step) {
    case CompositingStep::SendFragments:
      work_phase_ = Phase::EncodeFragments;
      sent_phase_ = Phase::WaitFragmentsSent;
      break;
    case CompositingStep::ReceiveFragments:
      work_phase_ = Phase::Composite;
      sent_phase_ = Phase::WaitFragmentsSent;
      break;
    case CompositingStep::TileComplete:
      work_phase_ = Phase::EncodeTile;
      sent_phase_ = Phase::WaitTileSent;
      break;
  }
}

void MeasuredRecorder::add(Phase phase, double start, double end, int peer) {
  if (!(end > start)) return;
  const bool master = master_ && (phase == Phase::WaitTiles || phase == Phase::Assemble);
  out_.push_back(PhaseInterval{frame_, master ? kMasterNode : node_,
                               master ? ActorKind::Master : ActorKind::Comm, 0, phase, start,
                               end, peer});
}

void MeasuredRecorder::work_until(double t) {
  if (!recording()) return;
  add(master_ ? Phase::Assemble : work_phase_, mark_, t, -1);
  mark_ = std::max(mark_, t);
}

void MeasuredRecorder::waited(int tag, double start, int source) {
  const double end = clock_();
  if (tag == kTileTag) master_ = true;
  const Phase phase = tag == kTileTag ? Phase::WaitTiles : Phase::WaitFragments;
  if (recording()) {
    add(phase, start, end, source);
    mark_ = end;
  }
}

Message MeasuredRecorder::receive(int tag) {
  const double start = clock_();
  work_until(start);
  Message m = inner_.receive(tag);
  waited(tag, start, m.source);
  return m;
}

std::optional<Message> MeasuredRecorder::try_receive(int tag) {
  std::optional<Message> m = inner_.try_receive(tag);
  if (m && awaiting_since_ >= 0 && tag == awaited_tag_) {
    waited(tag, awaiting_since_, m->source);
    awaiting_since_ = -1;
  } else if (m && tag == kTileTag) {
    master_ = true;
  }
  return m;
}

void MeasuredRecorder::await(int tag, PollBackoff& backoff) {
  if (awaiting_since_ < 0 || tag != awaited_tag_) {
    awaiting_since_ = clock_();
    work_until(awaiting_since_);
  }
  awaited_tag_ = tag;
  inner_.await(tag, backoff);
}

void MeasuredRecorder::wait_sent() {
  const double start = clock_();
  work_until(start);
  inner_.wait_sent();
  const double end = clock_();
  if (recording()) {
    add(sent_phase_, start, end, -1);
    mark_ = end;
  }
}

// ---- Critical path ---------------------------------------------------------------------------

double CriticalPath::seconds(Phase phase) const {
  double s = 0;
  for (const PhaseInterval& seg : segments)
    if (seg.phase == phase) s += seg.end - seg.start;
  return s;
}

double CriticalPath::total() const {
  double s = 0;
  for (const PhaseInterval& seg : segments) s += seg.end - seg.start;
  return s;
}

std::optional<Phase> CriticalPath::dominant() const {
  std::optional<Phase> best;
  double best_s = 0;
  for (int p = 0; p <= int(Phase::TileTransfer); ++p) {
    const double s = seconds(Phase(p));
    if (s > best_s) {
      best = Phase(p);
      best_s = s;
    }
  }
  return best;
}

namespace {

// Walks the dependencies back from the frame's end (experiments/README.md, "Timelines").
class PathWalker {
 public:
  explicit PathWalker(const FrameTimeline& f) : f_(f), t_(f.end) {
    for (size_t i = 0; i < f.intervals.size(); ++i) {
      const PhaseInterval& iv = f.intervals[i];
      if (iv.actor == ActorKind::Comm) comm_[iv.node].push_back(i);
      if (iv.actor == ActorKind::Master) master_.push_back(i);
    }
  }

  CriticalPath walk() {
    std::optional<MessageSent> followed = walk_master();
    while (followed) followed = walk_comm(followed->source, followed->position);
    SL_CHECK_LE(std::abs(t_ - f_.start), kEps);
    return path_;
  }

 private:
  // The segment [start, t) on `node`; the path moves back to `start`. It extends the previous
  // segment when that is the same phase on the same node (a tile's several work reports).
  void add(Phase phase, int node, double start, int peer = -1) {
    SL_CHECK_LE(start, t_ + kEps);
    if (t_ > start) {
      std::vector<PhaseInterval>& segs = path_.segments;
      if (!segs.empty() && segs.back().phase == phase && segs.back().node == node &&
          segs.back().peer == peer)
        segs.back().start = start;
      else
        segs.push_back({f_.frame, node, ActorKind::Critical, 0, phase, start, t_, peer});
    }
    t_ = std::min(t_, start);
  }

  // An actor's interval must end where the path stands: the actor did nothing unrecorded since.
  void add_interval(const PhaseInterval& iv, Phase phase) {
    SL_CHECK_LE(std::abs(iv.end - t_), kEps);
    add(phase, iv.node, iv.start);
  }

  // The fragment or tile from `source` whose arrival ended the wait `iv`.
  const MessageSent& sent_for(const PhaseInterval& iv, int tag) const {
    const MessageSent* found = nullptr;
    for (const MessageSent& m : f_.sends)
      if (m.source == iv.peer && m.dest == iv.node && m.tag == tag) {
        SL_CHECK(found == nullptr);  // one fragment per sender and owner, one tile per owner
        found = &m;
      }
    SL_CHECK(found != nullptr);
    return *found;
  }

  // A wait that lasted ended when its message arrived: the path follows the message's transfer
  // back to its sender. A wait of zero length (not recorded) means the message was there first,
  // so the actor's own previous interval is the dependency.
  MessageSent follow(const PhaseInterval& iv, int tag, Phase transfer) {
    const MessageSent& m = sent_for(iv, tag);
    add(transfer, iv.node, m.time, m.source);
    return m;
  }

  std::optional<MessageSent> walk_master() {
    for (size_t k = master_.size(); k-- > 0;) {
      const PhaseInterval& iv = f_.intervals[master_[k]];
      if (iv.phase == Phase::WaitTiles) {
        SL_CHECK_LE(std::abs(iv.end - t_), kEps);
        return follow(iv, kTileTag, Phase::TileTransfer);
      }
      add_interval(iv, iv.phase);
    }
    // Every tile was there before the master looked: it was busy until the frame began.
    add(Phase::FrameStart, kMasterNode, std::min(f_.start, t_));
    return std::nullopt;
  }

  // Node `node`'s comm actor, before the interval at `position` of the frame: its direct send
  // back to where it began, then its rendering. Returns the message to follow next, if any.
  std::optional<MessageSent> walk_comm(int node, size_t position) {
    const std::vector<size_t>& list = comm_[node];
    size_t k = size_t(std::lower_bound(list.begin(), list.end(), position) - list.begin());
    // A message sent in a run of sends (RecordingCommunicator::send_after_work) left during
    // the run's interval, which the path enters where the message left.
    if (k > 0) {
      const PhaseInterval& run = f_.intervals[list[k - 1]];
      if (run.phase == Phase::EncodeFragments && run.end > t_ + kEps) {
        SL_CHECK_LE(run.start, t_ + kEps);
        add(run.phase, node, run.start);
        --k;
      }
    }
    while (k-- > 0) {
      const PhaseInterval& iv = f_.intervals[list[k]];
      // The occlusion phase (scans, and spans applied while rendering): the direct send began
      // after it.
      if (iv.phase == Phase::Scan || iv.phase == Phase::ApplySpans) break;
      SL_CHECK(iv.phase != Phase::WaitTileSent);  // only after the tile was sent
      if (iv.phase == Phase::WaitFragments) {
        SL_CHECK_LE(std::abs(iv.end - t_), kEps);
        return follow(iv, kFragmentTag, Phase::FragmentTransfer);
      }
      add_interval(iv, iv.phase == Phase::WaitFragmentsSent ? Phase::FragmentTransfer : iv.phase);
    }
    walk_render(node);
    return std::nullopt;
  }

  // The direct send began when rendering ended, or later if the comm actor was still busy in
  // its occlusion phase (a scan running when rendering ended, and the one then due): that tail
  // is on the path as Scan. Whatever else the occlusion phase may charge counts there too.
  void walk_render(int node) {
    const double render_start = f_.render_start.at(size_t(node));
    const double render_end = f_.render_end.at(size_t(node));
    SL_CHECK_GE(t_ + kEps, render_end);
    add(Phase::Scan, node, render_end);
    add(Phase::Render, node, render_start);
    add(Phase::FrameStart, node, f_.start);
  }

  const FrameTimeline& f_;
  double t_;
  std::map<int, std::vector<size_t>> comm_;  // node -> indices into f_.intervals, in order
  std::vector<size_t> master_;
  CriticalPath path_;
};

}  // namespace

CriticalPath critical_path(const FrameTimeline& frame) {
  SL_CHECK_LE(frame.start, frame.end);
  return PathWalker(frame).walk();
}

double render_imbalance(const FrameTimeline& frame) {
  SL_CHECK_EQ(frame.render_start.size(), frame.render_end.size());
  SL_CHECK(!frame.render_start.empty());
  double slowest = 0, sum = 0;
  for (size_t i = 0; i < frame.render_start.size(); ++i) {
    const double t = frame.render_end[i] - frame.render_start[i];
    slowest = std::max(slowest, t);
    sum += t;
  }
  const double mean = sum / double(frame.render_start.size());
  return mean > 0 ? slowest / mean : 1.0;
}

// ---- CSV -------------------------------------------------------------------------------------

void write_timeline_csv(const std::string& path_name, size_t config_index,
                        const std::vector<PhaseInterval>& intervals) {
  std::string text = "config,frame,node,actor,phase,start_s,end_s\n";
  const std::string config = std::to_string(config_index) + ",";
  for (const PhaseInterval& iv : intervals) {
    text += config + std::to_string(iv.frame) + "," +
            (iv.node == kMasterNode ? std::string("master") : std::to_string(iv.node)) + "," +
            actor_name(iv) + "," + phase_name(iv.phase) + "," + shortest_text(iv.start) + "," +
            shortest_text(iv.end) + "\n";
  }
  write_text_atomically(path_name, text, "timeline");
}

}  // namespace sortlast::sim
