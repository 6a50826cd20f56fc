// libFuzzer harness for headerless raw volumes. The layout comes from the command line in real
// use, so the first kLayoutBytes bytes choose it (dims as three int32, the type, the byte order,
// the header= skip as a uint64 and the spacing as three float32, all little-endian, all passed as
// the key=value text `sortlast render` would parse) and the rest is the file.
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "kernel/util/error.h"
#include "tests/fuzz/fuzz_util.h"

namespace {

constexpr size_t kLayoutBytes = 12 + 1 + 8 + 12;

template <typename T>
T load(const uint8_t* p) {
  T v;
  std::memcpy(&v, p, sizeof v);
  return v;
}

std::string number_text(float v) {
  char text[32];
  std::snprintf(text, sizeof text, "%.9g", double(v));
  return text;
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  sortlast::fuzz::initialise();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  if (size < kLayoutBytes) return 0;
  static const char* const kTypes[] = {"uint8", "int16", "uint16", "float32"};
  const uint8_t mode = data[12];
  const std::vector<std::string> options = {
      "format=raw",
      "dims=" + std::to_string(load<int32_t>(data)) + " " + std::to_string(load<int32_t>(data + 4)) +
          " " + std::to_string(load<int32_t>(data + 8)),
      std::string("type=") + kTypes[mode & 3],
      std::string("endian=") + ((mode & 4) ? "big" : "little"),
      "header=" + std::to_string(load<uint64_t>(data + 13)),
      "spacing=" + number_text(load<float>(data + 21)) + " " + number_text(load<float>(data + 25)) +
          " " + number_text(load<float>(data + 29)),
  };
  sortlast::fuzz::open_input("input.raw", data + kLayoutBytes, size - kLayoutBytes, options);
  return 0;
}
