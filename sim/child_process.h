// Running a function in a forked child process that talks back through a pipe: each of the
// experiment runner's simulations (SimGrid allows one Engine per process) and its check of the
// SimGrid options (sim/runner.cpp).
#pragma once

#include <sys/types.h>

#include <functional>
#include <string>

namespace sortlast::sim {

// A started child. The parent owns `fd`, the read end of the pipe, and closes it; the child is
// reaped with wait_for_child.
struct ChildProcess {
  pid_t pid = -1;
  int fd = -1;
};

// Flushes the parent's stdio buffers (so that the child does not write them out again), forks,
// and in the child runs body(write_fd), then exits with its return value (1 if it throws;
// an exception never leaves the child). With capture_stdio the child's stdout and stderr go into
// the pipe too. UserError naming `what` ("a simulation process") when no pipe or no process
// can be had.
ChildProcess start_child_process(const std::function<int(int write_fd)>& body, bool capture_stdio,
                                 const std::string& what);

// Writes all of `text` to `fd` (in a child: a failed write leaves the parent the part written).
void write_all(int fd, const std::string& text);

// Appends what can be read from `fd` to `out`: on a non-blocking descriptor what is there now,
// on a blocking one everything until the writer closes it. True at end of file, or on an error
// (either way nothing more will come), false when a non-blocking read would block.
bool read_available(int fd, std::string& out);

// Waits for the child `pid` (retrying when a signal interrupts) and returns its wait status.
int wait_for_child(pid_t pid);

}  // namespace sortlast::sim
