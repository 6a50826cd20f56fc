// Streamed bricks (render@bricks=streamed) against resident ones on a procedural supernova:
// the same metadata, the same brick data (scalar, gradient, empty distance) byte for byte, the
// same image and work counters from the threaded renderer, and less brick memory held.
#include <catch2/catch.hpp>
#include <cstdlib>
#include <cstring>
#include <string>

#include "kernel/data/dataset.h"
#include "kernel/render/renderer.h"
#include "kernel/scene/scene.h"

using namespace sortlast;

namespace {

// experiments/scenes/supernova.xml's transfer function and view on a `size`^3 field, in
// `brick_size` bricks (small by default, so that a frame renders many of them).
struct StreamedScene {
  explicit StreamedScene(int size = 64, int bricks = 8) : brick_size(bricks) {
    source = open_dataset(dataset_from_options("supernova",
                                               {"size=" + std::to_string(size), "seed=3"}));
  }
  SceneSpec scene = load_scene(std::string(SORTLAST_SOURCE_DIR) +
                               "/experiments/scenes/supernova.xml");
  std::unique_ptr<VolumeSource> source;
  int brick_size;

  RendererOptions options(BrickStorage storage) const {
    RendererOptions o;
    o.params.step_mm = 0.5 * source->info().min_spacing();
    o.brick_size = brick_size;
    o.build_threads = 2;
    o.bricks = storage;
    return o;
  }
  Renderer renderer(BrickStorage storage) const {
    return Renderer(*source, scene.transfer_function, options(storage));
  }
};

bool same_bytes(const void* a, const void* b, size_t n) { return std::memcmp(a, b, n) == 0; }

}  // namespace

namespace {

// Resident bricks are read through a slab of whole planes, layer by layer (brick.cpp); streamed
// ones straight from the source, one brick's region at a time: their bytes must agree.
void check_streamed_bricks(const StreamedScene& s) {
  const Renderer resident = s.renderer(BrickStorage::Resident);
  const Renderer streamed = s.renderer(BrickStorage::Streamed);
  const BrickedVolume& r = resident.volume();
  const BrickedVolume& t = streamed.volume();
  REQUIRE(r.stats().kept > 0);
  REQUIRE(r.stats().culled > 0);
  CHECK(t.stats().held_bytes == 0);  // the metadata pass keeps no data
  int64_t compared = 0;
  for (const Brick& a : r.bricks()) {
    const Brick& b = t.brick(a.id);
    INFO("brick " << a.id);
    REQUIRE(a.culled == b.culled);
    CHECK(a.value_min == b.value_min);
    CHECK(a.value_max == b.value_max);
    CHECK(b.data == nullptr);
    if (a.culled) continue;
    const BrickRef held = t.acquire(a.id);
    REQUIRE(held->storage_dims == a.storage_dims);
    REQUIRE(held->stored == a.stored);
    CHECK(same_bytes(held->data.get(), a.data.get(), size_t(a.storage_voxels()) * 16));
    CHECK(held->empty_distance == a.empty_distance);
    CHECK(t.acquire(a.id).get() == held.get());  // held: the same data, not built again
    ++compared;
  }
  CHECK(compared == r.stats().kept);
  CHECK(t.stats().held_bytes == 0);  // every reference dropped
  CHECK(t.stats().bytes == r.stats().bytes);
}

}  // namespace

TEST_CASE("streamed bricks hold the resident bricks' metadata and data", "[render][bricks]") {
  check_streamed_bricks(StreamedScene());
}

// 61 = 7 bricks of 8 and a last one of 5: the last layer's slab is shorter than the others.
TEST_CASE("streamed and resident bricks agree on a volume that is no multiple of the brick",
          "[render][bricks]") {
  check_streamed_bricks(StreamedScene(61, 8));
}

namespace {

// The threaded renderer's image and counters with streamed bricks against resident ones, and
// the brick memory each held: resident every kept brick, streamed at most a brick per thread.
void check_streamed_render(const StreamedScene& s, int width, int height, uint64_t min_bricks) {
  const Renderer resident = s.renderer(BrickStorage::Resident);
  const Renderer streamed = s.renderer(BrickStorage::Streamed);
  const Camera camera = make_camera(s.scene.camera, s.source->info(), width, height);
  constexpr int kThreads = 3;
  WorkCounters wr, wt;
  const FloatImage a = resident.render(camera, kThreads, &wr);
  const FloatImage b = streamed.render(camera, kThreads, &wt);
  REQUIRE(wr.bricks_rendered > min_bricks);
  CHECK(wr == wt);
  REQUIRE(a.pixels().size() == b.pixels().size());
  CHECK(same_bytes(a.pixels().data(), b.pixels().data(), a.pixels().size() * sizeof(RgbT)));

  const BrickStats rs = resident.volume().stats(), ts = streamed.volume().stats();
  CHECK(rs.peak_bytes == rs.bytes);
  size_t largest = 0;
  for (const Brick& brick : resident.volume().bricks())
    if (!brick.culled) largest = std::max(largest, brick.bytes());
  CHECK(ts.peak_bytes > 0);
  CHECK(ts.peak_bytes <= kThreads * largest);
  CHECK(ts.peak_bytes < rs.bytes / 10);
  CHECK(ts.held_bytes == 0);
}

}  // namespace

TEST_CASE("streamed bricks render the resident image and counters", "[render][bricks]") {
  check_streamed_render(StreamedScene(), 128, 96, 50);
}

// The size the scale work names: a 256^3 field in the default 32^3 bricks (about 300 kept), so
// that bricks, ghosts and culling are those of a real volume, not of a toy.
TEST_CASE("streamed bricks render the resident image and counters at 256^3",
          "[render][bricks]") {
  check_streamed_render(StreamedScene(256, 32), 160, 120, 150);
}

TEST_CASE("streamed bricks refuse to hold more than the memory limit, with the numbers",
          "[render][bricks]") {
  const StreamedScene s;
  const Renderer streamed = s.renderer(BrickStorage::Streamed);
  const BrickedVolume& t = streamed.volume();
  std::vector<int64_t> kept;
  for (const Brick& b : t.bricks())
    if (!b.culled) kept.push_back(b.id);
  REQUIRE(kept.size() > 100);
  // A limit read when the volume is built: 1 MiB holds some dozens of 8^3 bricks, not all.
  ::setenv("SORTLAST_MEMORY_LIMIT_MIB", "1", 1);
  const Renderer limited = s.renderer(BrickStorage::Streamed);
  ::unsetenv("SORTLAST_MEMORY_LIMIT_MIB");
  std::vector<BrickRef> held;
  std::string message;
  try {
    for (int64_t id : kept) held.push_back(limited.volume().acquire(id));
  } catch (const UserError& e) {
    message = e.what();
  }
  CHECK_THAT(message, Catch::Contains("the bricks held at once (render@bricks=streamed) need"));
  CHECK_THAT(message, Catch::Contains("more than this machine's 1.0 MiB"));
  CHECK(held.size() > 10);
  CHECK(held.size() < kept.size());
  // The refused brick is not counted: dropping what is held leaves nothing.
  held.clear();
  CHECK(limited.volume().stats().held_bytes == 0);
  CHECK_NOTHROW(limited.volume().acquire(kept.back()));
}
