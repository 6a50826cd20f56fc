// The loopback communicator: the in-process transport the protocol's tests run on.
#include <catch2/catch.hpp>

#include "kernel/cluster/loopback.h"
#include "kernel/util/error.h"

using namespace sortlast;

TEST_CASE("loopback communicator: FIFO per source and tag, counted bytes", "[cluster][comm]") {
  LoopbackNetwork net(3);
  auto bytes = [](int v) { return std::vector<std::byte>(size_t(v), std::byte(v)); };
  net.endpoint(0).send(2, kFragmentTag, bytes(1));
  net.endpoint(1).send(2, kFragmentTag, bytes(2));
  net.endpoint(0).send(2, kTileTag, bytes(3));
  net.endpoint(0).send(2, kFragmentTag, bytes(4));
  Communicator& c = net.endpoint(2);
  CHECK(c.rank() == 2);
  CHECK(c.size() == 3);
  CHECK(!c.try_receive(kSpanTag));
  const Message t = c.receive(kTileTag);
  CHECK((t.source == 0 && t.payload.size() == 3));
  std::vector<size_t> from0;
  while (std::optional<Message> m = c.try_receive(kFragmentTag))
    if (m->source == 0) from0.push_back(m->payload.size());
  CHECK(from0 == std::vector<size_t>{1, 4});
  CHECK(net.in_flight() == 0);
  CHECK(c.counters().bytes_received == 10);
  CHECK(net.endpoint(0).counters().bytes_sent == 8);
  CHECK(net.endpoint(0).counters().messages_sent == 3);
  // Stepped: nobody could ever send what this waits for.
  CHECK_THROWS_AS(c.receive(kFragmentTag), InternalError);
}

TEST_CASE("loopback communicator: a posted tag takes only the messages posted for",
          "[cluster][comm]") {
  LoopbackNetwork net(3);
  Communicator& owner = net.endpoint(2);
  owner.post_receive(kFragmentTag, 0, 16);
  owner.post_receive(kFragmentTag, 1, 4);
  net.endpoint(0).send(2, kFragmentTag, std::vector<std::byte>(16));
  net.endpoint(1).send(2, kFragmentTag, std::vector<std::byte>(5));  // over its receive's 4
  net.endpoint(0).send(2, kFragmentTag, std::vector<std::byte>(1));  // the one from 0 is taken
  CHECK(owner.receive(kFragmentTag).payload.size() == 16);
  CHECK_THROWS_WITH(owner.receive(kFragmentTag),
                    Catch::Contains("5 bytes, its posted receive at most 4"));
  CHECK_THROWS_WITH(owner.receive(kFragmentTag),
                    Catch::Contains("from rank 0 has no receive posted"));
  // Unposted tags are unaffected.
  net.endpoint(1).send(2, kSpanTag, std::vector<std::byte>(12));
  CHECK(owner.receive(kSpanTag).payload.size() == 12);
}
