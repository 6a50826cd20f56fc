// The compositing strategies' registry (kernel/cluster/strategies/registry.h): names resolve,
// an unknown one is a user error naming the field, and the registered direct send, run through
// the strategy interface on threaded loopback ranks, gives the tiles and the frame of direct
// send's own steps, calling its hooks in order.
#include <catch2/catch.hpp>

#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "kernel/cluster/direct_send_driver.h"
#include "kernel/cluster/loopback.h"
#include "kernel/cluster/strategies/registry.h"
#include "tests/cpp/cluster/cluster_support.h"

using namespace sortlast;
using namespace sortlast::test;

TEST_CASE("compositing strategies are found by name, an unknown name is a located error",
          "[cluster][strategies]") {
  CHECK(compositing_strategy_names().front() == "direct-send");
  const CompositingStrategy& direct = compositing_strategy(kDefaultCompositing, {});
  CHECK(direct.name == "direct-send");
  CHECK(&direct == &direct_send_strategy());
  try {
    compositing_strategy("no-such", SourceLocation{"x.xml", 7, "compositing@algorithm"});
    FAIL("an unknown strategy was accepted");
  } catch (const UserError& e) {
    CHECK_THAT(e.what(), Catch::Matchers::Contains("x.xml:7") &&
                             Catch::Matchers::Contains("compositing@algorithm") &&
                             Catch::Matchers::Contains("'no-such'") &&
                             Catch::Matchers::Contains("known: direct-send, binary-swap"));
  }
}

TEST_CASE("direct send through the strategy interface equals its own steps",
          "[cluster][strategies][direct-send]") {
  const Scene s = dense_scene();
  const float opaque_t = s.renderer->options().params.opaque_transmittance();
  const CompositingStrategy& strategy = compositing_strategy("direct-send", {});
  for (int n : {1, 3, 5}) {
    INFO(n << " nodes");
    const Decomposition d(s.renderer->volume().layout(), n);
    const std::vector<FloatImage> rendered = render_nodes(s, d);
    const DirectSendPlan plan = make_direct_send_plan(d, s.camera, s.spacing(), opaque_t);
    const DirectSendOptions options{FragmentEncoding::Lzo, n};  // the master: an extra rank
    const DirectSendRun steps = direct_send_stepped(plan, rendered, options, n + 1);

    LoopbackNetwork net(n + 1, LoopbackNetwork::Mode::Threaded);
    std::vector<std::unique_ptr<NodeCompositing>> nodes;
    for (int r = 0; r < n; ++r) nodes.push_back(strategy.begin_node(net.endpoint(r), plan, options));
    strategy.begin_master(net.endpoint(n), plan, options);
    std::vector<TileImage> shared = bounding_buffers(plan, rendered);
    std::vector<std::vector<CompositingStep>> hooks(static_cast<size_t>(n));
    std::vector<DirectSendCounters> counters(size_t(n + 1));
    std::vector<std::thread> threads;
    for (int r = 0; r < n; ++r)
      threads.emplace_back([&, r] {
        nodes[size_t(r)]->run(net.endpoint(r), shared[size_t(r)], nullptr,
                              [&](CompositingStep step) { hooks[size_t(r)].push_back(step); },
                              counters[size_t(r)]);
        net.endpoint(r).wait_sent();
      });
    const Image8 frame = strategy.assemble(net.endpoint(n), plan, options, counters[size_t(n)]);
    for (std::thread& t : threads) t.join();

    CHECK(frame.data == steps.frame.data);
    DirectSendCounters total;
    for (int r = 0; r <= n; ++r) total += counters[size_t(r)];
    CHECK(total == steps.counters);
    for (int r = 0; r < n; ++r) {
      CHECK(same_bits(nodes[size_t(r)]->image(), steps.tiles[size_t(r)]));
      CHECK(shared[size_t(r)].rect().empty());  // released once sent
      CHECK(hooks[size_t(r)] == std::vector<CompositingStep>{CompositingStep::SendFragments,
                                                             CompositingStep::ReceiveFragments,
                                                             CompositingStep::TileComplete});
    }
    CHECK(net.in_flight() == 0);
  }
}
