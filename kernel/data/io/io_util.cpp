#include "kernel/data/io/io_util.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <sstream>

namespace sortlast {

std::string dims_string(const Index3& dims) {
  return std::to_string(dims[0]) + "x" + std::to_string(dims[1]) + "x" + std::to_string(dims[2]);
}

size_t checked_volume_bytes(const Index3& dims, const std::array<double, 3>& spacing,
                            ScalarType type, const SourceLocation& where) {
  for (int a = 0; a < 3; ++a)
    if (dims[a] < 1) validate_volume_shape(dims, spacing, where);  // names the bad axis
  const double bytes =
      double(dims[0]) * double(dims[1]) * double(dims[2]) * double(scalar_size(type));
  check_memory(bytes, "a " + dims_string(dims) + " " + to_string(type) + " volume", where);
  validate_volume_shape(dims, spacing, where);
  return size_t(bytes);
}

std::vector<std::byte> allocate_voxels(const Index3& dims, const std::array<double, 3>& spacing,
                                       ScalarType type, const SourceLocation& where) {
  return std::vector<std::byte>(checked_volume_bytes(dims, spacing, type, where));
}

bool host_is_little_endian() { return std::endian::native == std::endian::little; }

void swap_bytes(std::byte* data, size_t count, size_t element_size) {
  if (element_size <= 1) return;
  for (size_t i = 0; i < count; ++i) std::reverse(data + i * element_size, data + (i + 1) * element_size);
}

void read_exact(std::istream& in, std::byte* out, size_t n, const std::string& what,
                const SourceLocation& where) {
  in.read(reinterpret_cast<char*>(out), std::streamsize(n));
  const size_t got = size_t(in.gcount());
  if (got != n)
    throw UserError(where, what + " ends after " + std::to_string(got) + " of " +
                               std::to_string(n) + " bytes");
}

int64_t check_finite(VolumeData& data, bool allow, const SourceLocation& where) {
  if (data.info.type != ScalarType::Float32) return 0;
  float* v = reinterpret_cast<float*>(data.bytes.data());
  const int64_t n = data.info.voxel_count();
  int64_t bad = 0, first = -1;
  float lo = std::numeric_limits<float>::max(), hi = std::numeric_limits<float>::lowest();
  for (int64_t i = 0; i < n; ++i) {
    if (std::isfinite(v[i])) {
      lo = std::min(lo, v[i]);
      hi = std::max(hi, v[i]);
    } else {
      if (first < 0) first = i;
      ++bad;
    }
  }
  if (bad == 0) return 0;
  if (!allow) throw nonfinite_error(bad, first, v[first], data.info.dims, where);
  if (lo > hi) lo = hi = 0.0f;  // nothing finite at all
  replace_nonfinite(v, n, lo, hi);
  return bad;
}

UserError nonfinite_error(int64_t bad, int64_t first, float value, const Index3& d,
                          const SourceLocation& where) {
  const int64_t x = first % d[0], y = (first / d[0]) % d[1], z = first / (d[0] * d[1]);
  return UserError(where, std::to_string(bad) + " voxel(s) are not finite; the first, voxel (" +
                              std::to_string(x) + ", " + std::to_string(y) + ", " +
                              std::to_string(z) + "), is " +
                              (std::isnan(value) ? "NaN" : (value > 0 ? "+Inf" : "-Inf")) +
                              " (set allow_nonfinite=on to replace them by finite values)");
}

void replace_nonfinite(float* v, int64_t n, float lo, float hi) {
  for (int64_t i = 0; i < n; ++i)
    if (!std::isfinite(v[i])) v[i] = std::isnan(v[i]) ? lo : (v[i] > 0 ? hi : lo);
}

std::string expected_size_text(const Index3& dims, ScalarType type) {
  const uint64_t bytes = uint64_t(dims[0]) * uint64_t(dims[1]) * uint64_t(dims[2]) *
                         uint64_t(scalar_size(type));
  return dims_string(dims) + " voxels x " + std::to_string(scalar_size(type)) + " B (" +
         to_string(type) + ") = " + std::to_string(bytes) + " bytes";
}

}  // namespace sortlast
