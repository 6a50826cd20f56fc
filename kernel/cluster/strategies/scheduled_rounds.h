// The engine shared by the multi-round compositing strategies (binary swap, radix-k, tree): a
// strategy only says, per node, what it sends and receives in each round (a NodeSchedule); the
// engine moves the pixels over the Communicator, composites them in visibility order and sends
// the node's final region to the master. Written once, it runs on every transport.
//
// Why schedules and visibility positions: "over" is associative but not commutative, so any
// pattern is correct as long as every composite joins images of adjacent ranges of the
// front-to-back order, the nearer range in front. The strategies therefore number nodes by
// their position in plan.order (0 = front) and give each node, per round, its contributions
// front to back; the engine blends them in that order and never needs to know the pattern.
//
// Per round, every piece a node sends is the part of its current image inside the piece the
// receiver keeps, cut to the tight bounding rectangle of its non-empty pixels (colour 0 and
// T = 1 is empty): an empty part still goes as a header-only fragment, so every receiver knows
// how many messages it waits for. Pieces travel as direct send's fragments (kFragmentTag,
// fragment_codec.h's encodings and pixel formats, direct_send_driver.h's send_fragment), and
// every receive is posted when the frame starts (at most the raw size of the piece).
#pragma once

#include <memory>
#include <vector>

#include "kernel/cluster/communicator.h"
#include "kernel/cluster/direct_send.h"
#include "kernel/cluster/strategies/registry.h"
#include "kernel/render/image.h"

namespace sortlast {

// One image joining a node's composite in a round: the pixels `from` sends inside `piece`
// (frame coordinates). from == the node itself: its own current image inside `piece`.
struct Contribution {
  int from = 0;  // node id
  Rect piece;
};

// What a node sends another in a round: its pixels inside `piece`.
struct Outgoing {
  int to = 0;  // node id
  Rect piece;
};

struct Round {
  std::vector<Outgoing> sends;
  // Front to back; empty when the node holds nothing after the round (it sent all it had).
  std::vector<Contribution> parts;
  Rect keep;  // the region the node holds after the round (every part's piece lies in it)
};

struct NodeSchedule {
  std::vector<Round> rounds;
  Rect final_region;  // composited here and sent to the master; empty if none
};

// A strategy's schedule of every node of `plan` (index = node id). Pure: every rank computes it.
using ScheduleFn = std::vector<NodeSchedule> (*)(const DirectSendPlan& plan,
                                                 const DirectSendOptions& options);

// Checks a schedule against itself: every send is received by its destination in the same
// round with the same piece, every final region is disjoint and they tile the screen.
// InternalError otherwise (the strategies' tests call it for every node count up to 64: a
// frame does not, since it is quadratic in the node count).
void check_schedule(const DirectSendPlan& plan, const std::vector<NodeSchedule>& schedule);

// Splits `region` into `k` near-equal parts along its longer side (the parts' sizes differ by
// at most one row or column; some are empty when the side is shorter than k).
std::vector<Rect> split_region(const Rect& region, int k);

// The tight bounding rectangle of the non-empty pixels of `image` inside `within` (Rect{} if
// none).
Rect tight_rect(const TileImage& image, const Rect& within);

// Folds positions 0..p-1 (front to back) into q <= p contiguous groups of near-equal size,
// IceT-style: group g is positions [floor(g p / q), floor((g + 1) p / q)). Result[g] = the
// group's first position (its leader, nearest the viewer).
std::vector<int> fold_leaders(int p, int q);
// Adds the fold round to `schedule`: every non-leader sends its whole image to its group's
// leader, which composites the group front to back over the full screen. With p == q there is
// nothing to fold and no round is added.
void add_fold_round(const DirectSendPlan& plan, int q, std::vector<NodeSchedule>& schedule);

// The master's view of a schedule: `plan` with tiles[node] = the node's final region, so that
// direct send's tile receives and FrameAssembler serve every strategy.
DirectSendPlan final_regions_plan(const DirectSendPlan& plan,
                                  const std::vector<NodeSchedule>& schedule);

// The CompositingStrategy pieces of a scheduled strategy.
std::unique_ptr<NodeCompositing> begin_scheduled_node(Communicator& comm,
                                                      const DirectSendPlan& plan,
                                                      const DirectSendOptions& options,
                                                      ScheduleFn schedule);
void begin_scheduled_master(Communicator& comm, const DirectSendPlan& plan,
                            const DirectSendOptions& options, ScheduleFn schedule);
Image8 assemble_scheduled(Communicator& comm, const DirectSendPlan& plan,
                          const DirectSendOptions& options, ScheduleFn schedule,
                          DirectSendCounters& counters);

// The strategy `name` whose rounds `Schedule` lists: the three entry points of
// CompositingStrategy, each the scheduled engine's, as plain function pointers.
template <ScheduleFn Schedule>
CompositingStrategy scheduled_strategy(const char* name) {
  return {name,
          [](Communicator& comm, const DirectSendPlan& plan, const DirectSendOptions& options) {
            return begin_scheduled_node(comm, plan, options, Schedule);
          },
          [](Communicator& comm, const DirectSendPlan& plan, const DirectSendOptions& options) {
            begin_scheduled_master(comm, plan, options, Schedule);
          },
          [](Communicator& comm, const DirectSendPlan& plan, const DirectSendOptions& options,
             DirectSendCounters& counters) {
            return assemble_scheduled(comm, plan, options, Schedule, counters);
          }};
}

}  // namespace sortlast
