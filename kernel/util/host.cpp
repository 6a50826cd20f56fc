#include "kernel/util/host.h"

#include <unistd.h>

#if defined(__GLIBC__)
#include <malloc.h>
#endif

#include <algorithm>
#include <chrono>
#include <ctime>
#include <fstream>
#include <limits>
#include <numeric>
#include <sstream>
#include <string>
#include <vector>

#include "kernel/util/error.h"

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

bool map_blocks_from(size_t bytes) {
#if defined(__GLIBC__)
  return bytes <= size_t(std::numeric_limits<int>::max()) &&
         mallopt(M_MMAP_THRESHOLD, int(bytes)) == 1;
#else
  (void)bytes;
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

std::vector<uint64_t> memory_probe_cycle(size_t slots) {
  SL_CHECK_GE(slots, size_t{2});
  // Sattolo's shuffle (the partner drawn from the slots before i, never i itself) gives one
  // cycle through every slot; a fixed 64-bit LCG keeps it the same from run to run, so probes
  // differ by the machine's state only.
  std::vector<uint64_t> next(slots);
  std::iota(next.begin(), next.end(), uint64_t{0});
  uint64_t state = 0x9E3779B97F4A7C15ull;
  for (size_t i = slots - 1; i > 0; --i) {
    state = state * 6364136223846793005ull + 1442695040888963407ull;
    std::swap(next[i], next[size_t((state >> 33) % i)]);
  }
  return next;
}

double memory_latency_ns(size_t bytes, int64_t loads) {
  const size_t slots = bytes / sizeof(uint64_t);
  if (slots < 2 || loads < 1)
    throw UserError(SourceLocation{"", 0, "memory latency probe"},
                    "needs at least 16 bytes and one load, got " + std::to_string(bytes) +
                        " bytes and " + std::to_string(loads) + " loads");
  const std::vector<uint64_t> next = memory_probe_cycle(slots);
  uint64_t at = 0;
  for (size_t i = 0; i < slots; ++i) at = next[at];  // one pass: the chain in the caches
  const auto t0 = std::chrono::steady_clock::now();
  for (int64_t i = 0; i < loads; ++i) at = next[at];
  const auto t1 = std::chrono::steady_clock::now();
  // `at` feeds the result through a comparison the compiler cannot decide, so the chase stays.
  const double ns = std::chrono::duration<double, std::nano>(t1 - t0).count();
  return (at < slots ? ns : ns + 1) / double(loads);
}

}  // namespace sortlast
