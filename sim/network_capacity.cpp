#include "sim/network_capacity.h"

namespace sortlast::sim {

double switching_capacity(const std::vector<ExchangeTime>& exchanges, double link_Bps,
                          double min_bytes) {
  double capacity = 0;
  int machines = 0;
  if (!(link_Bps > 0)) return 0;
  for (const ExchangeTime& e : exchanges) {
    if (e.machines < 2 || !(e.seconds > 0) || e.bytes < min_bytes) continue;
    const double m = e.machines;
    const double moved = m * (m - 1) * e.bytes / e.seconds;
    if (moved < kBlockingShare * m * link_Bps && e.machines > machines) {
      capacity = moved;
      machines = e.machines;
    }
  }
  return capacity;
}

std::vector<std::string> through_switch(bool blocking, std::vector<std::string> links) {
  if (blocking && !links.empty()) links.insert(links.begin() + 1, "switch");
  return links;
}

}  // namespace sortlast::sim
