// The aggregated flows' queues (sim/transport/flow_queues.h) against their closed form.
#include "sim/transport/flow_queues.h"

#include <catch2/catch.hpp>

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

}  // namespace
}  // namespace sortlast::sim
