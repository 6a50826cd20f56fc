#include "sim/child_process.h"

#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

#include "kernel/util/error.h"

namespace sortlast::sim {

ChildProcess start_child_process(const std::function<int(int write_fd)>& body, bool capture_stdio,
                                 const std::string& what) {
  int fds[2];
  if (pipe(fds) != 0)
    throw UserError("cannot create a pipe for " + what + ": " + std::strerror(errno));
  std::fflush(nullptr);
  const pid_t pid = fork();
  if (pid < 0) {
    const int error = errno;
    close(fds[0]);
    close(fds[1]);
    throw UserError("cannot fork " + what + ": " + std::strerror(error));
  }
  if (pid == 0) {
    close(fds[0]);
    if (capture_stdio) {
      dup2(fds[1], STDOUT_FILENO);
      dup2(fds[1], STDERR_FILENO);
    }
    int status = 1;
    try {
      status = body(fds[1]);
    } catch (...) {
    }
    close(fds[1]);
    std::fflush(nullptr);
    _exit(status);
  }
  close(fds[1]);
  return ChildProcess{pid, fds[0]};
}

void write_all(int fd, const std::string& text) {
  for (size_t done = 0; done < text.size();) {
    const ssize_t n = write(fd, text.data() + done, text.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return;
    done += size_t(n);
  }
}

bool read_available(int fd, std::string& out) {
  char buf[65536];
  for (;;) {
    const ssize_t n = read(fd, buf, sizeof buf);
    if (n > 0) {
      out.append(buf, size_t(n));
      continue;
    }
    if (n < 0 && errno == EINTR) continue;
    if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) return false;
    return true;  // n == 0 (EOF) or an error: either way the child has nothing more to say
  }
}

int wait_for_child(pid_t pid) {
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  return status;
}

}  // namespace sortlast::sim
