#include "kernel/util/memory.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>

namespace sortlast {

namespace {

uint64_t physical_memory_bytes() {
  std::ifstream in("/proc/meminfo");
  std::string key;
  uint64_t value = 0;
  std::string unit;
  while (in >> key >> value) {
    std::getline(in, unit);
    if (key == "MemTotal:") return value * 1024;  // the kernel reports kB (KiB)
  }
  return 0;
}

}  // namespace

uint64_t machine_memory_bytes() {
  uint64_t bytes = physical_memory_bytes();
  // A user's cap (a shared machine, a container's limit that /proc/meminfo does not show).
  if (const char* cap = std::getenv("SORTLAST_MEMORY_LIMIT_MIB")) {
    char* end = nullptr;
    const double mib = std::strtod(cap, &end);
    if (end == cap || *end != '\0' || !(mib > 0) || !std::isfinite(mib))
      throw UserError(SourceLocation{"SORTLAST_MEMORY_LIMIT_MIB", 0, ""},
                      std::string("must be a positive number of MiB, got '") + cap + "'");
    const auto limit = uint64_t(mib * 1048576.0);
    bytes = bytes == 0 ? limit : std::min(bytes, limit);
  }
  return bytes;
}

std::string format_bytes(double bytes) {
  const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"};
  int u = 0;
  while (bytes >= 1024.0 && u < 6) {
    bytes /= 1024.0;
    ++u;
  }
  char buf[64];
  if (u == 0)
    std::snprintf(buf, sizeof buf, "%.0f B", bytes);
  else
    std::snprintf(buf, sizeof buf, "%.1f %s", bytes, units[u]);
  return buf;
}

void check_memory(double bytes, const std::string& what, const SourceLocation& where) {
  const uint64_t total = machine_memory_bytes();
  if (total == 0) return;  // unknown machine: let the allocation decide
  if (bytes > double(total))
    throw UserError(where, what + " needs " + format_bytes(bytes) + ", more than this machine's " +
                               format_bytes(double(total)));
}

}  // namespace sortlast
