#include "kernel/data/generators/noise.h"

#include <utility>

namespace sortlast {

LatticeNoise::LatticeNoise(uint64_t seed) {
  uint64_t state = splitmix64(seed ^ 0x5EED0F5077A5E5ull);
  auto next = [&state] {
    state = splitmix64(state);
    return state;
  };
  for (int i = 0; i < kSize; ++i) perm_[size_t(i)] = uint16_t(i);
  for (int i = kSize - 1; i > 0; --i) {  // Fisher-Yates
    const int j = int(next() % uint64_t(i + 1));
    std::swap(perm_[size_t(i)], perm_[size_t(j)]);
  }
  for (int i = 0; i <= kSize; ++i) perm_[size_t(kSize + i)] = perm_[size_t(i % kSize)];
  for (int i = 0; i < kSize; ++i)
    values_[size_t(i)] = float(double(next() >> 11) * (2.0 / 9007199254740992.0) - 1.0);
}

}  // namespace sortlast
