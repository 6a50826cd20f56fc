// Sources for streamed bricks (open_dataset with BrickStorage::Streamed): a raw file read
// region by region gives the loaded volume's range, window, name and floats exactly; a
// generator stays procedural, and its size is not refused for bricks that will never be held
// all at once.
#include <catch2/catch.hpp>
#include <atomic>
#include <cstring>
#include <filesystem>
#include <limits>
#include <random>
#include <string>

#include "kernel/data/dataset.h"
#include "kernel/data/generators/procedural.h"
#include "kernel/data/io/raw.h"

using namespace sortlast;
namespace fs = std::filesystem;

namespace {

class ScratchDir {
 public:
  ScratchDir() {
    static std::atomic<int> counter{0};
    path_ = fs::temp_directory_path() /
            ("sortlast_streamed_" + std::to_string(std::random_device{}()) + "_" +
             std::to_string(counter++));
    fs::create_directories(path_);
  }
  ~ScratchDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  fs::path path_;
};

// 9x7x5 voxels of `type` with values spread over the type's range (negative for int16).
std::unique_ptr<Volume> typed_volume(ScalarType type) {
  VolumeInfo info;
  info.dims = {9, 7, 5};
  info.type = type;
  std::vector<std::byte> bytes(size_t(info.voxel_count()) * scalar_size(type));
  with_scalar_type(type, [&]<class T>(T) {
    T* v = reinterpret_cast<T*>(bytes.data());
    for (int64_t i = 0; i < info.voxel_count(); ++i)
      v[i] = T(std::is_signed_v<T> ? (i * 37 % 251) - 120 : (i * 37 % 251));
  });
  return std::make_unique<Volume>(info, std::move(bytes));
}

std::vector<float> read_box(const VolumeSource& s, const Box3i& box) {
  std::vector<float> out(size_t(box.count()));
  s.read_normalised(box, out.data());
  return out;
}

// The streamed source of `path` against the loaded one: same info, same floats.
void check_same_source(const std::string& path, const std::vector<std::string>& options) {
  auto loaded = open_dataset(dataset_from_options(path, options));
  auto streamed = open_dataset(dataset_from_options(path, options), BrickStorage::Streamed);
  REQUIRE(dynamic_cast<const RawFileSource*>(streamed.get()) != nullptr);
  const VolumeInfo &a = loaded->info(), &b = streamed->info();
  CHECK(a.dims == b.dims);
  CHECK(a.spacing == b.spacing);
  CHECK(a.value_min == b.value_min);
  CHECK(a.value_max == b.value_max);
  CHECK(a.window.lo == b.window.lo);
  CHECK(a.window.hi == b.window.hi);
  CHECK(a.name == b.name);
  for (const Box3i& box : {a.voxel_box(), Box3i{{2, 1, 1}, {8, 6, 4}}}) {
    const std::vector<float> x = read_box(*loaded, box), y = read_box(*streamed, box);
    CHECK(std::memcmp(x.data(), y.data(), x.size() * sizeof(float)) == 0);
  }
}

}  // namespace

TEST_CASE("a streamed raw file reads as the loaded volume", "[datasets][streamed]") {
  ScratchDir dir;
  write_raw(dir.file("u8.raw"), *typed_volume(ScalarType::UInt8));
  check_same_source(dir.file("u8.raw"), {"dims=9 7 5", "type=uint8"});
  // Big-endian after a header, with a window and a spacing given.
  write_raw(dir.file("i16.raw"), *typed_volume(ScalarType::Int16), true, 12);
  check_same_source(dir.file("i16.raw"), {"dims=9 7 5", "type=int16", "endian=big",
                                          "header=12", "window=-50 90", "spacing=0.5 1 2"});
  // Float data with NaN and +Inf: refused alike, or replaced alike.
  std::vector<float> f(9 * 7 * 5);
  for (size_t i = 0; i < f.size(); ++i) f[i] = float(i) * 0.25f - 3.0f;
  f[17] = std::numeric_limits<float>::quiet_NaN();
  f[40] = std::numeric_limits<float>::infinity();
  write_raw(dir.file("f.raw"), *Volume::from_floats({9, 7, 5}, {1, 1, 1}, f));
  const std::vector<std::string> options{"dims=9 7 5", "type=float32"};
  REQUIRE_THROWS_WITH(open_dataset(dataset_from_options(dir.file("f.raw"), options),
                                   BrickStorage::Streamed),
                      Catch::Contains("2 voxel(s) are not finite; the first, voxel (8, 1, 0)"));
  check_same_source(dir.file("f.raw"), {"dims=9 7 5", "type=float32", "allow_nonfinite=on"});
  // A wrong size is refused as when loading.
  REQUIRE_THROWS_WITH(open_dataset(dataset_from_options(dir.file("u8.raw"),
                                                        {"dims=9 7 6", "type=uint8"}),
                                   BrickStorage::Streamed),
                      Catch::Contains("holds 315 bytes"));
}

TEST_CASE("a streamed generator stays procedural at any size", "[datasets][streamed]") {
  // 4096^3 voxels: 1 TiB of resident bricks, refused before anything is built; streamed, the
  // source is the generator itself and nothing volume-sized is allocated.
  const DatasetSpec spec = dataset_from_options("supernova", {"size=4096"});
  REQUIRE_THROWS_WITH(open_dataset(spec), Catch::Contains("render@bricks=streamed"));
  auto streamed = open_dataset(spec, BrickStorage::Streamed);
  CHECK(dynamic_cast<const ProceduralSource*>(streamed.get()) != nullptr);
  CHECK(streamed->info().voxel_count() == int64_t(4096) * 4096 * 4096);
}
