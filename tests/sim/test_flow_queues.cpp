// The aggregated flows' queues (sim/transport/flow_queues.h) against their closed form.
#include "sim/transport/flow_queues.h"

#include <catch2/catch.hpp>
#include <simgrid/s4u.hpp>
#include <string>
#include <utility>
#include <vector>

#include "sim/cost_model.h"
#include "sim/timeline.h"
#include "sim/transport/simgrid_communicator.h"
#include "sim_test_support.h"

namespace sortlast::sim {
namespace {

// Ranks 0, 1, 2 on hosts 0, 1, 2; rank 3 shares host 0. 1 MB/s, 10 ms; loopback 10 MB/s, 1 ms.
FlowQueues three_hosts() {
  return FlowQueues({0, 1, 2, 0}, LinkPrices{0.010, 1e6}, LinkPrices{0.001, 1e7});
}

TEST_CASE("queued flows: a lone message takes latency + bytes / bandwidth", "[sim][flows]") {
  FlowQueues q = three_hosts();
  CHECK(q.carry(0, 1, 1e5, 2.0) == Approx(2.0 + 0.010 + 0.1).epsilon(1e-12));
  CHECK(q.carry(3, 0, 1e5, 0.0) == Approx(0.001 + 0.01).epsilon(1e-12));  // one host: loopback
}

TEST_CASE("queued flows: a receiver's downlink and a sender's uplink serialize",
          "[sim][flows]") {
  SECTION("two senders, one receiver: the second waits for the downlink") {
    FlowQueues q = three_hosts();
    CHECK(q.carry(0, 2, 1e5, 0.0) == Approx(0.110).epsilon(1e-12));
    CHECK(q.carry(1, 2, 1e5, 0.0) == Approx(0.210).epsilon(1e-12));
  }
  SECTION("one sender, two receivers: the second waits for the uplink") {
    FlowQueues q = three_hosts();
    CHECK(q.carry(0, 1, 1e5, 0.0) == Approx(0.110).epsilon(1e-12));
    CHECK(q.carry(0, 2, 1e5, 0.0) == Approx(0.210).epsilon(1e-12));
  }
  SECTION("a link free again by the time of sending does not delay") {
    FlowQueues q = three_hosts();
    q.carry(0, 2, 1e5, 0.0);
    CHECK(q.carry(1, 2, 1e5, 0.5) == Approx(0.610).epsilon(1e-12));
  }
  SECTION("a message holds both links at once: it waits for a busy receiver") {
    FlowQueues q = three_hosts();
    q.carry(1, 2, 1e5, 0.0);                                   // host 2's downlink until 0.1
    CHECK(q.carry(0, 2, 1e5, 0.0) == Approx(0.210).epsilon(1e-12));
    CHECK(q.carry(0, 1, 1e5, 0.0) == Approx(0.310).epsilon(1e-12));  // uplink busy until 0.2
  }
  SECTION("ranks on one host share its uplink") {
    FlowQueues q = three_hosts();
    q.carry(0, 1, 1e5, 0.0);
    CHECK(q.carry(3, 2, 1e5, 0.0) == Approx(0.210).epsilon(1e-12));
  }
}

TEST_CASE("queued flows: small messages take no turn on the links, in send order per pair",
          "[sim][flows]") {
  FlowQueues q = three_hosts();
  q.carry(1, 2, 1e5, 0.0);  // host 2's downlink and host 1's uplink busy until 0.1
  // A small message neither waits for them nor books them.
  CHECK(q.carry_small(0, 2, 1e3, 0.0) == Approx(0.010 + 0.001).epsilon(1e-12));
  CHECK(q.carry(0, 1, 1e5, 0.0) == Approx(0.110).epsilon(1e-12));  // host 0's uplink was free
  CHECK(q.carry_small(3, 0, 1e3, 0.0) == Approx(0.001 + 1e-4).epsilon(1e-12));  // loopback
  // A smaller message after a larger one between the same ranks does not overtake it...
  const double large = q.carry_small(1, 0, 5e4, 1.0);
  CHECK(large == Approx(1.060).epsilon(1e-12));
  CHECK(q.carry_small(1, 0, 8, 1.0) == Approx(large).epsilon(1e-12));
  // ... but one between other ranks does.
  CHECK(q.carry_small(2, 0, 8, 1.0) == Approx(1.0 + 0.010 + 8e-6).epsilon(1e-12));
}

TEST_CASE("queued flows: the inbox keeps arrival order, equal times in send order",
          "[sim][flows]") {
  FlowQueues q = three_hosts();
  q.deliver(0, 1, 0.3, Message{0, kFragmentTag, {}});
  q.deliver(0, 1, 0.1, Message{2, kFragmentTag, {}});
  q.deliver(0, 1, 0.3, Message{3, kFragmentTag, {}});
  const auto& m = q.inbox(0, 1, kFragmentTag).messages;
  std::vector<int> sources;
  for (const auto& [arrival, message] : m) sources.push_back(message.source);
  CHECK(sources == std::vector<int>{2, 0, 3});
  CHECK(q.inbox(0, 2, kFragmentTag).messages.empty());
}

// A sender wakes a waiting receiver only when its message is the inbox's earliest (deliver):
// the receiver waits until the earliest arrival, so that is the message it must not miss.
TEST_CASE("queued flows: a message arriving before the one awaited wakes the receiver, a later "
          "one is taken in its turn",
          "[sim][flows]") {
  auto engine = test::make_engine(NetworkModel::Exact);
  const Platform platform =
      load_platform(*engine, test::platform_path("paper-cluster-32.xml"));
  // Rank 0 receives; rank 1 is on another host, rank 2 on rank 0's (its loopback).
  FlowQueues queues({0, 1, 0}, LinkPrices{0.010, 1e6}, LinkPrices{0.001, 1e7});
  const CostModel free;  // no local work
  std::vector<std::pair<int, double>> taken;  // (source, when)
  simgrid::s4u::Actor::create("receiver", platform.render_hosts[0], [&] {
    SimGridCommunicator comm(0, 0, 3, free, &queues);
    comm.post_receive(kFragmentTag, 1, 1 << 20);
    comm.post_receive(kFragmentTag, 1, 1 << 20);
    comm.post_receive(kFragmentTag, 2, 1 << 20);
    for (int k = 0; k < 3; ++k) {
      const Message m = comm.receive(kFragmentTag);
      taken.emplace_back(m.source, simgrid::s4u::Engine::get_clock());
    }
  });
  simgrid::s4u::Actor::create("far", platform.render_hosts[1], [&] {
    SimGridCommunicator comm(0, 1, 3, free, &queues);
    comm.send(0, kFragmentTag, std::vector<std::byte>(100000));  // arrives at 0.01 + 0.1
    comm.send(0, kFragmentTag, std::vector<std::byte>(100000));  // behind it: at 0.21
  });
  simgrid::s4u::Actor::create("near", platform.render_hosts[0], [&] {
    simgrid::s4u::this_actor::sleep_until(0.05);  // the receiver waits for 0.11 by now
    SimGridCommunicator comm(0, 2, 3, free, &queues);
    comm.send(0, kFragmentTag, std::vector<std::byte>(10000));  // loopback: at 0.05 + 0.002
  });
  engine->run();
  REQUIRE(taken.size() == 3);
  CHECK(taken[0].first == 2);
  CHECK(taken[0].second == Approx(0.052).epsilon(1e-9));
  CHECK(taken[1].first == 1);
  CHECK(taken[1].second == Approx(0.110).epsilon(1e-9));
  CHECK(taken[2].first == 1);
  CHECK(taken[2].second == Approx(0.210).epsilon(1e-9));
}

// Rank 1 encodes two messages of 100 kB, d = 20 ms of work each, and sends each when it is
// encoded: to rank 0 (booked at d, arrives at d + 0.1 + 0.01) and to rank 2 (booked at 2d, its
// uplink busy until d + 0.1: arrives at d + 0.2 + 0.01). Merged, the run is one execution of
// 2d (one execution in all against one per message); either way it is recorded as one
// interval holding both sends at d and 2d, at the same moments, for nothing else computes on
// the host.
void check_run_of_sends(bool merged) {
  auto engine = test::make_engine(NetworkModel::Exact);
  int executions = 0;
  simgrid::s4u::Exec::on_start_cb([&](const simgrid::s4u::Exec&) { ++executions; });
  const Platform platform = load_platform(*engine, test::platform_path("paper-cluster-32.xml"));
  FlowQueues queues({0, 1, 2}, LinkPrices{0.010, 1e6}, LinkPrices{0.001, 1e7});
  const double d = 0.020, bytes = 100000;
  CostModel priced;
  priced.per_encoded_byte = d * platform.render_hosts[1]->get_speed() / bytes;
  const CostModel free;
  FrameTimeline timeline;
  double finished = -1;
  size_t recorded = 0;
  std::vector<double> arrivals(3, -1);
  for (int r : {0, 2})
    simgrid::s4u::Actor::create("receiver-" + std::to_string(r), platform.render_hosts[r],
                                [&, r] {
                                  SimGridCommunicator comm(0, r, 3, free, &queues);
                                  comm.post_receive(kFragmentTag, 1, 1 << 20);
                                  comm.receive(kFragmentTag);
                                  arrivals[size_t(r)] = simgrid::s4u::Engine::get_clock();
                                });
  simgrid::s4u::Actor::create("sender", platform.render_hosts[1], [&] {
    SimGridCommunicator inner(0, 1, 3, priced, &queues);
    inner.merge_send_runs(merged);
    RecordingCommunicator comm(inner, timeline, 1, ActorKind::Comm);
    comm.set_phases(Phase::EncodeFragments, Phase::WaitFragmentsSent);
    const WorkAmount work[] = {{ProtocolWork::EncodedBytes, bytes}};
    for (int dest : {0, 2})
      comm.send_after_work(work, dest, kFragmentTag, std::vector<std::byte>(size_t(bytes)));
    comm.finish_sends();
    finished = simgrid::s4u::Engine::get_clock();
    recorded = timeline.intervals.size();
    comm.wait_sent();
  });
  engine->run();
  CHECK(executions == (merged ? 1 : 2));
  CHECK(finished == Approx(2 * d).epsilon(1e-9));
  CHECK(arrivals[0] == Approx(d + 0.11).epsilon(1e-9));
  CHECK(arrivals[2] == Approx(d + 0.21).epsilon(1e-9));
  REQUIRE(recorded == 1);
  CHECK(timeline.intervals[0].phase == Phase::EncodeFragments);
  CHECK(timeline.intervals[0].start == 0.0);
  CHECK(timeline.intervals[0].end == Approx(2 * d).epsilon(1e-9));
  REQUIRE(timeline.sends.size() == 2);
  CHECK(timeline.sends[0].time == Approx(d).epsilon(1e-9));
  CHECK(timeline.sends[1].time == Approx(2 * d).epsilon(1e-9));
  for (const MessageSent& m : timeline.sends) CHECK(m.position == 1);
}

TEST_CASE("queued flows: a merged run of sends after work is one execution, each message "
          "booked when its work ends",
          "[sim][flows]") {
  check_run_of_sends(true);
}

TEST_CASE("queued flows: a run of sends after work, one execution each, has the same moments",
          "[sim][flows]") {
  check_run_of_sends(false);
}

}  // namespace
}  // namespace sortlast::sim
