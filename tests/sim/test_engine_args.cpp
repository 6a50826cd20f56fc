// The SimGrid options of a simulation process (sim/runner.h, child_engine_args): the actors'
// stacks without guard pages by default, the user's --cfg after them so that it wins, and the
// stacks left to the user's options when they set their size or guard.
#include <catch2/catch.hpp>
#include <string>
#include <vector>

#include "sim/runner.h"

using sortlast::sim::child_engine_args;

// Whether mallopt takes settings here: glibc's own allocator, not a sanitizer's.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define SORTLAST_ENGINE_ARGS_OWN_ALLOCATOR 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer)
#define SORTLAST_ENGINE_ARGS_OWN_ALLOCATOR 1
#endif
#endif
#if defined(__GLIBC__) && !defined(SORTLAST_ENGINE_ARGS_OWN_ALLOCATOR)
constexpr bool kEngineArgsMallopt = true;
#else
constexpr bool kEngineArgsMallopt = false;
#endif

TEST_CASE("simulation processes run actors without guard pages unless --cfg sets the stacks",
          "[sim][runner]") {
  using Args = std::vector<std::string>;
  const Args none = child_engine_args({});
  const Args other = child_engine_args({"--cfg=network/TCP-gamma:4194304"});
  if (kEngineArgsMallopt) {
    CHECK(none == Args{"--cfg=contexts/guard-size:0"});
    CHECK(other == Args{"--cfg=contexts/guard-size:0", "--cfg=network/TCP-gamma:4194304"});
  } else {
    CHECK(none.empty());  // stacks on the heap: a guard page is the cheaper choice there
  }
  for (const char* user : {"--cfg=contexts/guard-size:1", "--cfg=contexts/stack-size:256"})
    CHECK(child_engine_args({user}) == Args{user});
}
