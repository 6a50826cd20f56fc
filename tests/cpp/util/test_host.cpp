// The machine's core time from /proc/stat and the share of it other processes used: what the
// timing tools (sortlast calibrate) report about how busy the machine was while they measured;
// the memory latency probe's chain.
#include <catch2/catch.hpp>

#include <cmath>
#include <vector>

#include "kernel/util/error.h"
#include "kernel/util/host.h"

using namespace sortlast;

TEST_CASE("/proc/stat's cpu line gives busy and total core time", "[util][host]") {
  // user nice system idle iowait irq softirq steal guest guest_nice, at 100 ticks a second;
  // guest time is inside user already, so it must not count twice.
  const std::string text =
      "cpu  1000 50 300 8000 100 20 30 0 400 0\n"
      "cpu0 500 25 150 4000 50 10 15 0 200 0\n"
      "intr 12345\n";
  const MachineCpu m = parse_proc_stat(text, 100);
  CHECK(m.known());
  CHECK(m.busy_s == Approx((1000 + 50 + 300 + 20 + 30 + 0) / 100.0));
  CHECK(m.total_s == Approx((1000 + 50 + 300 + 8000 + 100 + 20 + 30 + 0) / 100.0));
  // Older kernels print seven counts (no steal); a per-core line alone is not the machine.
  CHECK(parse_proc_stat("cpu 10 0 10 80 0 0 0\n", 100).busy_s == Approx(0.2));
  CHECK_FALSE(parse_proc_stat("cpu0 10 0 10 80 0 0 0\n", 100).known());
  CHECK_FALSE(parse_proc_stat("cpu 10 0 10\n", 100).known());
  CHECK_FALSE(parse_proc_stat("", 100).known());
}

TEST_CASE("others' share is the machine's busy time less ours, over its core time",
          "[util][host]") {
  const MachineCpu before{10.0, 100.0}, after{16.0, 110.0};  // 10 s of core time, 6 s busy
  CHECK(others_cpu_share(before, after, 1.0) == Approx(0.5));
  CHECK(others_cpu_share(before, after, 6.0) == Approx(0.0));
  // Clock granularity can make our own time exceed the machine's busy time: never negative.
  CHECK(others_cpu_share(before, after, 7.0) == 0.0);
  CHECK(others_cpu_share(MachineCpu{}, after, 1.0) == -1);
  CHECK(others_cpu_share(before, before, 0.0) == -1);
  // The live reading is known on Linux and grows.
  const MachineCpu now = machine_cpu();
  REQUIRE(now.known());
  CHECK(now.total_s >= now.busy_s);
}

// Sanitizers replace the allocator (GCC says so by __SANITIZE_*, clang by __has_feature).
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define SORTLAST_TEST_OWN_ALLOCATOR 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define SORTLAST_TEST_OWN_ALLOCATOR 1
#endif
#endif

TEST_CASE("the allocator takes the settings that keep a frame's freed blocks", "[util][host]") {
#if defined(__GLIBC__) && !defined(SORTLAST_TEST_OWN_ALLOCATOR)
  // glibc accepts both settings (mallopt returns 1); a sanitizer's allocator ignores them.
  CHECK(reuse_freed_memory());
#else
  SUCCEED("not glibc's own allocator here");
#endif
}

TEST_CASE("the allocator maps blocks from a size it takes, and refuses one that is not an int",
          "[util][host]") {
#if defined(__GLIBC__) && !defined(SORTLAST_TEST_OWN_ALLOCATOR)
  CHECK(map_blocks_from(size_t(8) << 20));
  CHECK_FALSE(map_blocks_from(size_t(1) << 40));   // not an int
  CHECK(reuse_freed_memory());                     // the executable's setting, back
#else
  SUCCEED("not glibc's own allocator here");
#endif
}

TEST_CASE("memory latency probe: one cycle through every slot, a positive latency, bad sizes "
          "refused",
          "[util][host]") {
  for (const size_t slots : {size_t{2}, size_t{3}, size_t{17}, size_t{4096}}) {
    INFO(slots << " slots");
    const std::vector<uint64_t> next = sortlast::memory_probe_cycle(slots);
    REQUIRE(next.size() == slots);
    // Following the chain from slot 0 visits every slot once before it comes back.
    std::vector<bool> seen(slots, false);
    uint64_t at = 0;
    for (size_t i = 0; i < slots; ++i) {
      REQUIRE(at < slots);
      CHECK_FALSE(seen[at]);
      seen[at] = true;
      at = next[at];
    }
    CHECK(at == 0);
  }
  const double ns = sortlast::memory_latency_ns(size_t(64) << 10, 20000);
  CHECK(std::isfinite(ns));
  CHECK(ns > 0);
  CHECK_THROWS_AS(sortlast::memory_latency_ns(8, 10), sortlast::UserError);
  CHECK_THROWS_AS(sortlast::memory_latency_ns(1024, 0), sortlast::UserError);
}
