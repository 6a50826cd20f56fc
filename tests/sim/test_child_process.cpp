// sim/child_process.h: a function run in a forked child talks back through the pipe, with its
// stdout and stderr when asked; its return value is the exit status, and an exception in it ends
// the child with status 1 instead of unwinding into the parent's code.
#include <sys/wait.h>
#include <unistd.h>

#include <catch2/catch.hpp>
#include <cstdio>
#include <functional>
#include <stdexcept>
#include <string>
#include <utility>

#include "sim/child_process.h"

using namespace sortlast::sim;

namespace {

// Everything the child writes, and its wait status.
std::pair<std::string, int> run(const std::function<int(int)>& body, bool capture_stdio) {
  const ChildProcess child = start_child_process(body, capture_stdio, "a test process");
  std::string text;
  CHECK(read_available(child.fd, text));  // a blocking descriptor: until the child exits
  close(child.fd);
  return {text, wait_for_child(child.pid)};
}

}  // namespace

TEST_CASE("child process: what the child writes reaches the parent, with its status",
          "[child_process]") {
  const std::string big(200000, 'x');  // more than a pipe holds at once
  const auto [text, status] = run(
      [&](int fd) {
        write_all(fd, big);
        return 3;
      },
      false);
  CHECK(text == big);
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 3);
}

TEST_CASE("child process: with capture_stdio the child's stdout and stderr come too",
          "[child_process]") {
  const auto [text, status] = run(
      [](int) {
        std::printf("out\n");
        std::fprintf(stderr, "err\n");
        return 0;
      },
      true);
  CHECK(text.find("out\n") != std::string::npos);
  CHECK(text.find("err\n") != std::string::npos);
  CHECK(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 0);
}

TEST_CASE("child process: an exception ends the child with status 1", "[child_process]") {
  const auto [text, status] = run([](int) -> int { throw std::runtime_error("boom"); }, false);
  CHECK(text.empty());
  REQUIRE(WIFEXITED(status));
  CHECK(WEXITSTATUS(status) == 1);
}
