// The simulator composites through the strategy an experiment names (compositing@algorithm,
// kernel/cluster/strategies/registry.h): an unknown name is refused, naming the field and the
// registered strategies, before any simulation starts.
#include <catch2/catch.hpp>

#include <string>

#include "kernel/cluster/strategies/registry.h"
#include "sim/simulation.h"
#include "tests/cpp/test_support.h"

using namespace sortlast;
using namespace sortlast::sim;

TEST_CASE("an unknown compositing algorithm is a user error naming the field",
          "[sim][strategies]") {
  auto vol = sortlast::test::smooth_volume({17, 17, 17}, {1, 1, 1});
  RendererOptions o;
  o.brick_size = 8;
  const Renderer renderer(*vol, sortlast::test::shells_tf(), o);
  Configuration config;
  CHECK(config.compositing.algorithm == kDefaultCompositing);
  config.scene.width = 16;
  config.scene.height = 12;
  config.cluster.platform = std::string(SORTLAST_SOURCE_DIR) + "/platforms/paper-cluster-32.xml";
  config.cluster.nodes = 2;
  config.compositing.algorithm = "no-such";
  const std::vector<Camera> path = camera_path(config, vol->info());
  try {
    simulate(config, renderer, path, CostModel{});
    FAIL("an unknown compositing algorithm was simulated");
  } catch (const UserError& e) {
    CHECK_THAT(e.what(), Catch::Matchers::Contains("compositing@algorithm") &&
                             Catch::Matchers::Contains("'no-such'") &&
                             Catch::Matchers::Contains("known: direct-send, binary-swap"));
  }
}
