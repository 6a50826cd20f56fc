#include "kernel/util/host.h"

#include <unistd.h>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <algorithm>
#include <ctime>
#include <fstream>
#include <sstream>
#include <string>

namespace sortlast {

size_t peak_resident_bytes() {
  std::ifstream status("/proc/self/status");
  std::string key;
  while (status >> key) {
    if (key == "VmHWM:") {
      size_t kib = 0;
      status >> kib;
      return kib * 1024;
    }
    std::getline(status, key);
  }
  return 0;
}

double process_cpu_seconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return double(ts.tv_sec) + double(ts.tv_nsec) * 1e-9;
}

bool reuse_freed_memory() {
#if defined(__GLIBC__)
  constexpr int kMmapThreshold = 32 << 20;  // bytes; glibc's DEFAULT_MMAP_THRESHOLD_MAX on LP64
  return mallopt(M_MMAP_THRESHOLD, kMmapThreshold) == 1 && mallopt(M_TRIM_THRESHOLD, -1) == 1;
#else
  return false;
#endif
}

MachineCpu parse_proc_stat(const std::string& text, double ticks_per_s) {
  std::istringstream in(text);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream fields(line);
    std::string name;
    fields >> name;
    if (name != "cpu") continue;
    // user nice system idle iowait irq softirq steal (guest and guest_nice are inside user).
    double v[8] = {};
    int n = 0;
    while (n < 8 && fields >> v[n]) ++n;
    if (n < 7 || !(ticks_per_s > 0)) return {};
    const double busy = v[0] + v[1] + v[2] + v[5] + v[6] + v[7];
    return {busy / ticks_per_s, (busy + v[3] + v[4]) / ticks_per_s};
  }
  return {};
}

MachineCpu machine_cpu() {
  std::ifstream in("/proc/stat");
  if (!in) return {};
  std::ostringstream text;
  text << in.rdbuf();
  return parse_proc_stat(text.str(), double(sysconf(_SC_CLK_TCK)));
}

double others_cpu_share(const MachineCpu& before, const MachineCpu& after, double own_cpu_s) {
  if (!before.known() || !after.known()) return -1;
  const double total = after.total_s - before.total_s;
  if (!(total > 0)) return -1;
  const double others = after.busy_s - before.busy_s - own_cpu_s;
  return std::clamp(others / total, 0.0, 1.0);
}

}  // namespace sortlast
