// calibrate-network's reading of its exchanges (sim/network_capacity.h): a switch that carries
// every link at once gets no shared link; one that does not gets the capacity it showed, on the
// routes between machines.
#include <catch2/catch.hpp>

#include "sim/network_capacity.h"

using namespace sortlast::sim;

namespace {
constexpr double kLink = 115.8e6;   // B/s, the emulated cluster's fitted link
constexpr double kMiB16 = 16777216;
}  // namespace

TEST_CASE("exchanges that fill every link show no switching limit", "[sim][network]") {
  // Full duplex: 2 machines move 2 x 16 MiB in 16 MiB / link (a non-blocking switch).
  const double t = kMiB16 / kLink;
  CHECK(switching_capacity({{2, kMiB16, t}}, kLink, 65536) == 0);
  CHECK(switching_capacity({{3, kMiB16, 2 * kMiB16 / kLink}}, kLink, 65536) == 0);
  CHECK(switching_capacity({}, kLink, 65536) == 0);
}

TEST_CASE("a blocking switch shows the bytes it moved in all, from the widest exchange",
          "[sim][network]") {
  // The emulated cluster's largest exchanges of 2026-12-24 (out/gige-algorithms-s21): 2, 3 and
  // 4 machines, 16 MiB each, 153.0, 525.9 and 1076.5 ms.
  const std::vector<ExchangeTime> measured = {
      {2, kMiB16, 0.1529781}, {3, kMiB16, 0.5258702}, {4, kMiB16, 1.0765049}};
  const double capacity = switching_capacity(measured, kLink, 65536);
  CHECK(capacity == Approx(4 * 3 * kMiB16 / 1.0765049));  // 187 MB/s: 4 machines, not 3
  CHECK(capacity < kBlockingShare * 4 * kLink);
  // Without the 4-machine exchange, the 3-machine one speaks.
  CHECK(switching_capacity({measured[0], measured[1]}, kLink, 65536) ==
        Approx(3 * 2 * kMiB16 / 0.5258702));
  // Latency-bound messages say nothing of bandwidth; nor does a machine alone or no time.
  CHECK(switching_capacity({{4, 1024, 1e-3}}, kLink, 65536) == 0);
  CHECK(switching_capacity({{1, kMiB16, 1.0}, {3, kMiB16, 0}}, kLink, 65536) == 0);
  CHECK(switching_capacity(measured, 0, 65536) == 0);
}

TEST_CASE("routes between machines cross the switch after the sender's uplink only when it "
          "blocks", "[sim][network]") {
  const std::vector<std::string> route = {"node-1-link UP", "node-0-link DOWN", "master-link"};
  CHECK(through_switch(false, route) == route);
  CHECK(through_switch(true, route) == std::vector<std::string>{
                                           "node-1-link UP", "switch", "node-0-link DOWN",
                                           "master-link"});
  CHECK(through_switch(true, {}).empty());
}
