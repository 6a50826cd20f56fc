#include "sim/paje_trace.h"

#include <algorithm>
#include <cstdio>
#include <map>
#include <tuple>

#include "kernel/util/atomic_file.h"

namespace sortlast::sim {

namespace {

// The Paje event definitions used, with the field names pajeng's strict reader requires.
constexpr const char* kHeader =
    "%EventDef PajeDefineContainerType 0\n%  Alias string\n%  Type string\n%  Name string\n"
    "%EndEventDef\n"
    "%EventDef PajeDefineStateType 1\n%  Alias string\n%  Type string\n%  Name string\n"
    "%EndEventDef\n"
    "%EventDef PajeDefineEntityValue 2\n%  Alias string\n%  Type string\n%  Name string\n"
    "%  Color color\n%EndEventDef\n"
    "%EventDef PajeCreateContainer 3\n%  Time date\n%  Alias string\n%  Type string\n"
    "%  Container string\n%  Name string\n%EndEventDef\n"
    "%EventDef PajeDestroyContainer 4\n%  Time date\n%  Type string\n%  Name string\n"
    "%EndEventDef\n"
    "%EventDef PajeSetState 5\n%  Time date\n%  Type string\n%  Container string\n"
    "%  Value string\n%EndEventDef\n"
    "0 CT_node 0 \"node\"\n"
    "0 CT_actor CT_node \"actor\"\n"
    "1 ST_category CT_actor \"category\"\n"
    "1 ST_phase CT_actor \"phase\"\n";

// Paje colours, "R G B" in [0, 1].
struct Category {
  const char* name;
  const char* colour;
};
constexpr Category kCategories[] = {{"render", "0.85 0.2 0.2"},
                                    {"span_exchange", "0.95 0.6 0.1"},
                                    {"compositing", "0.2 0.4 0.85"},
                                    {"gather", "0.2 0.7 0.3"},
                                    {"idle", "1 1 1"}};

// Phases whose names are state values of ST_phase.
constexpr Phase kActorPhases[] = {
    Phase::Render,        Phase::Scan,      Phase::ApplySpans,        Phase::EncodeFragments,
    Phase::WaitFragments, Phase::Composite, Phase::WaitFragmentsSent, Phase::EncodeTile,
    Phase::WaitTileSent,  Phase::WaitTiles, Phase::Assemble};

const char* colour_of(const std::string& category) {
  for (const Category& c : kCategories)
    if (category == c.name) return c.colour;
  return "1 1 1";
}

std::string node_alias(int node) {
  return node == kMasterNode ? std::string("C_master") : "C_node" + std::to_string(node);
}

std::string time_text(double t) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.9f", t);
  return buf;
}

// One state change: at `time`, ends (0) sort before starts (1) so that back-to-back intervals
// of an actor hand over at the same instant.
struct Event {
  double time;
  int order;
  size_t sequence;
  std::string line;
};

void add_state(std::vector<Event>& events, const std::string& actor, const PhaseInterval& iv) {
  const std::string phase = phase_name(iv.phase);
  const size_t n = events.size();
  events.push_back({iv.start, 1, n,
                    "5 " + time_text(iv.start) + " ST_category " + actor + " V_" +
                        trace_category(iv.phase) + "\n"});
  events.push_back({iv.start, 1, n + 1,
                    "5 " + time_text(iv.start) + " ST_phase " + actor + " P_" + phase + "\n"});
  events.push_back(
      {iv.end, 0, n + 2, "5 " + time_text(iv.end) + " ST_category " + actor + " V_idle\n"});
  events.push_back(
      {iv.end, 0, n + 3, "5 " + time_text(iv.end) + " ST_phase " + actor + " P_idle\n"});
}

}  // namespace

const char* trace_category(Phase phase) {
  switch (phase) {
    case Phase::Render:
      return "render";
    case Phase::Scan:
    case Phase::ApplySpans:
      return "span_exchange";
    case Phase::EncodeFragments:
    case Phase::WaitFragments:
    case Phase::Composite:
    case Phase::WaitFragmentsSent:
      return "compositing";
    case Phase::EncodeTile:
    case Phase::WaitTileSent:
    case Phase::WaitTiles:
    case Phase::Assemble:
      return "gather";
    case Phase::FrameStart:
    case Phase::FragmentTransfer:
    case Phase::TileTransfer:
      return "";
  }
  return "";
}

std::string paje_trace_text(const std::vector<PhaseInterval>& intervals) {
  std::string out = kHeader;
  for (const Category& c : kCategories)
    out += std::string("2 V_") + c.name + " ST_category \"" + c.name + "\" \"" + c.colour + "\"\n";
  out += "2 P_idle ST_phase \"idle\" \"1 1 1\"\n";
  for (const Phase p : kActorPhases)
    out += std::string("2 P_") + phase_name(p) + " ST_phase \"" + phase_name(p) + "\" \"" +
           colour_of(trace_category(p)) + "\"\n";
  // Containers: nodes in order, the master last; each node's actors by name.
  std::map<int, std::map<std::string, std::string>> actors;  // node -> name -> alias
  double end = 0;
  std::vector<Event> events;
  for (const PhaseInterval& iv : intervals) {
    if (iv.actor == ActorKind::Critical) continue;
    const std::string name = actor_name(iv);
    std::string& alias = actors[iv.node][name];
    if (alias.empty()) alias = node_alias(iv.node) + "_" + name;
    add_state(events, alias, iv);
    end = std::max(end, iv.end);
  }
  auto node_order = [](int a) { return a == kMasterNode ? 1 << 30 : a; };
  std::vector<int> nodes;
  for (const auto& [node, unused] : actors) nodes.push_back(node);
  std::sort(nodes.begin(), nodes.end(),
            [&](int a, int b) { return node_order(a) < node_order(b); });
  for (const int node : nodes) {
    const std::string name = node == kMasterNode ? "master" : "node-" + std::to_string(node);
    out += "3 0 " + node_alias(node) + " CT_node 0 \"" + name + "\"\n";
    // Names unique in the whole trace (readers such as pj_dump print names, not aliases).
    for (const auto& [actor, alias] : actors[node])
      out += "3 0 " + alias + " CT_actor " + node_alias(node) + " \"" + name + "/" + actor + "\"\n";
  }
  std::sort(events.begin(), events.end(), [](const Event& a, const Event& b) {
    return std::tie(a.time, a.order, a.sequence) < std::tie(b.time, b.order, b.sequence);
  });
  for (const Event& e : events) out += e.line;
  for (const int node : nodes) {
    for (const auto& [actor, alias] : actors[node])
      out += "4 " + time_text(end) + " CT_actor " + alias + "\n";
    out += "4 " + time_text(end) + " CT_node " + node_alias(node) + "\n";
  }
  return out;
}

void write_paje_trace(const std::string& path, const std::vector<PhaseInterval>& intervals) {
  write_text_atomically(path, paje_trace_text(intervals), "trace");
}

}  // namespace sortlast::sim
