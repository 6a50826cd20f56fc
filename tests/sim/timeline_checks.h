// Consistency of a simulated run's timeline (sim/timeline.h) with its results row: what every
// simulated frame must satisfy, whatever the configuration.
#pragma once

#include <algorithm>
#include <catch2/catch.hpp>
#include <cmath>
#include <map>
#include <string>
#include <vector>

#include "sim/simulation.h"
#include "sim/timeline.h"

namespace sortlast::sim::test {

constexpr double kTimelineEps = 1e-9;  // s

// The last frame's intervals, sorted out: the critical path, the frame's end (the master's last
// interval) and each node's render span (first start, last end) with its render actor count.
struct LastFrame {
  std::vector<PhaseInterval> path;
  double end = -1;
  std::map<int, std::pair<double, double>> render;
  std::map<int, int> render_actors;
};

inline LastFrame last_frame(const SimulationOutput& out, int nodes, int frames) {
  const int last = frames - 1;
  LastFrame f;
  for (const PhaseInterval& iv : out.timeline) {
    REQUIRE(iv.start <= iv.end);
    REQUIRE(iv.frame >= 0);
    REQUIRE(iv.frame < frames);
    REQUIRE(iv.node >= kMasterNode);
    REQUIRE(iv.node < nodes);
    if (iv.actor == ActorKind::Critical) {
      CHECK(iv.frame == last);
      f.path.push_back(iv);
      continue;
    }
    if (iv.frame != last) continue;
    if (iv.actor == ActorKind::Master) f.end = std::max(f.end, iv.end);
    if (iv.actor == ActorKind::Render) {
      auto [it, fresh] = f.render.try_emplace(iv.node, iv.start, iv.end);
      it->second.first = std::min(it->second.first, iv.start);
      it->second.second = std::max(it->second.second, iv.end);
      ++f.render_actors[iv.node];
    }
  }
  return f;
}

// The critical path: contiguous segments, latest first, from the frame's end to its start,
// whose phases add up to the row's critical-path columns.
inline void check_critical_path(const ResultRow& row, const LastFrame& f, double frame_start) {
  constexpr double eps = kTimelineEps;
  const std::vector<PhaseInterval>& path = f.path;
  REQUIRE_FALSE(path.empty());
  CHECK(std::abs(path.front().end - f.end) <= eps);
  CHECK(std::abs(path.back().start - frame_start) <= eps);
  std::map<std::string, double> by_phase;
  double total = 0;
  int render_segments = 0;
  for (size_t i = 0; i < path.size(); ++i) {
    if (i > 0) CHECK(std::abs(path[i].end - path[i - 1].start) <= eps);
    by_phase[phase_name(path[i].phase)] += path[i].end - path[i].start;
    total += path[i].end - path[i].start;
    if (path[i].phase == Phase::Render) {
      ++render_segments;
      // The critical node's rendering, whole: from its start to its last blend.
      REQUIRE(f.render.count(path[i].node));
      CHECK(std::abs(path[i].end - f.render.at(path[i].node).second) <= eps);
      CHECK(std::abs(path[i].start - f.render.at(path[i].node).first) <= eps);
    }
  }
  CHECK(render_segments <= 1);
  CHECK(total <= row.frame_time_s + eps);
  CHECK_THAT(total, Catch::Matchers::WithinAbs(row.frame_time_s, eps));
  REQUIRE(by_phase.count(row.critical_phase));
  for (const auto& [phase, seconds] : by_phase) CHECK(seconds <= row.critical_phase_s + eps);
  CHECK_THAT(row.critical_phase_s, Catch::Matchers::WithinAbs(by_phase[row.critical_phase], eps));
  CHECK_THAT(row.critical_render_s, Catch::Matchers::WithinAbs(by_phase["render"], eps));
  CHECK_THAT(
      row.critical_network_s,
      Catch::Matchers::WithinAbs(by_phase["fragment_transfer"] + by_phase["tile_transfer"], eps));
}

// `nodes` and `frames` of the configuration that gave `out`.
inline void check_timeline(const SimulationOutput& out, int nodes, int frames) {
  constexpr double eps = kTimelineEps;
  const int last = frames - 1;
  const ResultRow& row = out.row;
  const LastFrame f = last_frame(out, nodes, frames);
  REQUIRE(f.end > 0);
  const double frame_start = f.end - row.frame_time_s;
  CHECK(frame_start >= -eps);
  if (frames == 1) CHECK(std::abs(frame_start) <= eps);  // the first frame starts at 0
  // Every node's render actors each have one interval; rendering spans render_s.
  REQUIRE(int(f.render.size()) == nodes);
  double last_render = 0, slowest = 0, sum = 0;
  for (const auto& [node, span] : f.render) {
    CHECK(f.render_actors.at(node) == row.cores_per_node);
    last_render = std::max(last_render, span.second);
    slowest = std::max(slowest, span.second - span.first);
    sum += span.second - span.first;
  }
  CHECK_THAT(last_render - frame_start, Catch::Matchers::WithinAbs(row.render_s, eps));
  // The last frame's node intervals lie inside the frame (the master may wait for it before).
  for (const PhaseInterval& iv : out.timeline)
    if (iv.frame == last && iv.actor != ActorKind::Critical) {
      if (iv.node != kMasterNode) CHECK(iv.start >= frame_start - eps);
      CHECK(iv.end <= f.end + eps);
    }
  CHECK(row.render_imbalance >= 1.0);
  const double mean = sum / nodes;
  CHECK_THAT(row.render_imbalance,
             Catch::Matchers::WithinRel(mean > 0 ? slowest / mean : 1.0, 1e-9));
  check_critical_path(row, f, frame_start);
}

}  // namespace sortlast::sim::test
