// The critical-path walk (sim/timeline.h) on frames written by hand, where the path is known:
// a wait that lasted follows its message back to the sender; a message that was there first
// leaves the path on the waiting actor's own work; the occlusion phase after rendering is on
// it. No SimGrid engine: the walk reads recorded intervals only.
#include <catch2/catch.hpp>
#include <string>
#include <vector>

#include "kernel/cluster/communicator.h"
#include "kernel/util/error.h"
#include "sim/timeline.h"

using namespace sortlast;
using namespace sortlast::sim;
using Catch::Matchers::WithinAbs;

namespace {

// Two nodes: node 0 renders [0, 5], node 1 [0, 2]; node 1 owns the only tile. Times in s.
struct TwoNodes {
  FrameTimeline f;

  TwoNodes() {
    f.start = 0;
    f.render_start = {0, 0};
    f.render_end = {5, 2};
    comm(1, Phase::EncodeFragments, 2, 2.5);  // node 1's fragment to itself
    send(1, 1, kFragmentTag, 2.5);
    comm(1, Phase::WaitFragments, 2.5, 3, 1);  // its own fragment, over the loopback
    comm(1, Phase::Composite, 3, 3.5);
  }
  void comm(int node, Phase phase, double start, double end, int peer = -1) {
    f.add({0, node, ActorKind::Comm, 0, phase, start, end, peer});
  }
  void master(Phase phase, double start, double end, int peer = -1) {
    f.add({0, kMasterNode, ActorKind::Master, 0, phase, start, end, peer});
  }
  void send(int source, int dest, int tag, double time) {
    f.sends.push_back({source, dest, tag, time, f.intervals.size()});
  }
  // Node 0's fragment: encoded [5, 6], on the network until `arrival`.
  void node0_fragment(double arrival) {
    comm(0, Phase::EncodeFragments, 5, 6);
    send(0, 1, kFragmentTag, 6);
    comm(1, Phase::WaitFragments, 3.5, arrival, 0);
    comm(1, Phase::Composite, arrival, arrival + 1);
  }
  // Node 1's tile after compositing ends at `at`: encoded for 0.5 s, 0.5 s on the network,
  // assembled in 0.2 s.
  void tile(double at) {
    comm(1, Phase::EncodeTile, at, at + 0.5);
    send(1, kMasterNode, kTileTag, at + 0.5);
    master(Phase::WaitTiles, 0, at + 1, 1);
    master(Phase::Assemble, at + 1, at + 1.2);
    f.end = at + 1.2;
  }
};

std::vector<std::string> phases(const CriticalPath& p) {
  std::vector<std::string> out;
  for (const PhaseInterval& s : p.segments) out.push_back(phase_name(s.phase));
  return out;
}

}  // namespace

TEST_CASE("critical path: the last tile's owner waited for the slow renderer's fragment",
          "[sim][timeline]") {
  TwoNodes t;
  t.node0_fragment(7);  // on the network [6, 7]
  t.tile(8);            // composited [7, 8]
  const CriticalPath p = critical_path(t.f);
  CHECK(phases(p) == std::vector<std::string>{"assemble", "tile_transfer", "encode_tile",
                                              "composite", "fragment_transfer", "encode_fragments",
                                              "render"});
  CHECK(p.segments[5].node == 0);  // node 0's encoding and rendering, node 1's compositing
  CHECK(p.segments[6].node == 0);
  CHECK(p.segments[3].node == 1);
  CHECK(p.segments[4].peer == 0);  // the transfer from node 0, drawn on node 1
  CHECK_THAT(p.total(), WithinAbs(t.f.end - t.f.start, 1e-12));
  CHECK_THAT(p.seconds(Phase::Render), WithinAbs(5, 1e-12));
  CHECK(p.dominant() == Phase::Render);
  CHECK_THAT(render_imbalance(t.f), WithinAbs(5.0 / 3.5, 1e-12));
}

TEST_CASE("critical path: a fragment that was there first leaves the path on the owner",
          "[sim][timeline]") {
  TwoNodes t;
  // Node 1 is busy compositing its own fragment until 9, after node 0's fragment arrived at 7:
  // its wait for node 0's fragment takes no time, so the path stays on node 1.
  t.f = FrameTimeline{};
  t.f.render_start = {0, 0};
  t.f.render_end = {5, 2};
  t.comm(1, Phase::EncodeFragments, 2, 2.5);
  t.send(1, 1, kFragmentTag, 2.5);
  t.comm(1, Phase::WaitFragments, 2.5, 3, 1);
  t.comm(1, Phase::Composite, 3, 9);
  t.comm(0, Phase::EncodeFragments, 5, 6);
  t.send(0, 1, kFragmentTag, 6);
  t.comm(1, Phase::Composite, 9, 10);  // node 0's fragment, arrived at 7
  t.tile(10);
  const CriticalPath p = critical_path(t.f);
  // Both fragments' compositing, one after the other on node 1, is one segment.
  CHECK(phases(p) == std::vector<std::string>{"assemble", "tile_transfer", "encode_tile",
                                              "composite", "fragment_transfer", "encode_fragments",
                                              "render"});
  for (const PhaseInterval& s : p.segments) CHECK(s.node != 0);  // node 0 is off the path
  CHECK(p.dominant() == Phase::Composite);
  CHECK_THAT(p.seconds(Phase::Composite), WithinAbs(7, 1e-12));
}

TEST_CASE("critical path: a scan still running when rendering ends delays the direct send",
          "[sim][timeline]") {
  TwoNodes t;
  t.comm(0, Phase::Scan, 4.5, 5.5);  // the direct send of node 0 starts at 5.5, not 5
  t.comm(0, Phase::EncodeFragments, 5.5, 6);
  t.send(0, 1, kFragmentTag, 6);
  t.comm(1, Phase::WaitFragments, 3.5, 7, 0);
  t.comm(1, Phase::Composite, 7, 8);
  t.tile(8);
  const CriticalPath p = critical_path(t.f);
  REQUIRE(phases(p).size() == 8);
  CHECK(phases(p)[6] == "scan");
  CHECK_THAT(p.segments[6].start, WithinAbs(5, 1e-12));  // only the part after rendering
  CHECK_THAT(p.seconds(Phase::Render), WithinAbs(5, 1e-12));
  CHECK_THAT(p.total(), WithinAbs(t.f.end, 1e-12));
}

TEST_CASE("critical path: a frame that starts late on the critical node", "[sim][timeline]") {
  TwoNodes t;
  t.f.start = 0;
  t.f.render_start = {1, 0};  // node 0 got the next-frame message 1 s after node 1
  t.node0_fragment(7);
  t.tile(8);
  const CriticalPath p = critical_path(t.f);
  CHECK(phases(p).back() == "frame_start");
  CHECK_THAT(p.seconds(Phase::FrameStart), WithinAbs(1, 1e-12));
  CHECK_THAT(p.seconds(Phase::Render), WithinAbs(4, 1e-12));
}

TEST_CASE("critical path: a recording with a gap is an internal error", "[sim][timeline]") {
  TwoNodes t;
  t.node0_fragment(7);
  // The tile is encoded from 8.5 on, though compositing ended at 8: unrecorded time.
  t.comm(1, Phase::EncodeTile, 8.5, 9);
  t.send(1, kMasterNode, kTileTag, 9);
  t.master(Phase::WaitTiles, 0, 9.5, 1);
  t.master(Phase::Assemble, 9.5, 9.7);
  t.f.end = 9.7;
  CHECK_THROWS_AS(critical_path(t.f), InternalError);
}

TEST_CASE("render imbalance is 1 when nodes render alike or nothing", "[sim][timeline]") {
  FrameTimeline f;
  f.render_start = {0, 0, 0};
  f.render_end = {2, 2, 2};
  CHECK(render_imbalance(f) == 1.0);
  f.render_end = {0, 0, 0};
  CHECK(render_imbalance(f) == 1.0);
  f.render_start = {0};
  f.render_end = {3};
  CHECK(render_imbalance(f) == 1.0);
}
