// The transport-independent cluster logic: KD-tree decomposition, node visibility order, direct
// send (over the loopback communicator), fragment encodings and occlusion spans. The reference
// for every composited image is the single-node render of the same scene.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstring>
#include <random>
#include <mutex>
#include <thread>

#include "kernel/communicator.h"
#include "kernel/decomposition.h"
#include "kernel/direct_send.h"
#include "kernel/fragment_codec.h"
#include "kernel/node_frame.h"
#include "kernel/occlusion.h"
#include "kernel/renderer.h"
#include "tests/cpp/test_support.h"

using namespace sortlast;

namespace {

const std::vector<int> kNodeCounts{1, 2, 3, 5, 7, 13, 32, 48, 64};

bool same_bits(const TileImage& a, const TileImage& b) {
  return a.rect() == b.rect() &&
         std::memcmp(a.pixels().data(), b.pixels().data(), a.pixels().size() * sizeof(RgbT)) == 0;
}

// Pastes tiles into a frame.
FloatImage frame_of(const std::vector<TileImage>& tiles, int width, int height) {
  FloatImage out(width, height);
  for (const TileImage& t : tiles)
    for (int y = t.rect().y0; y < t.rect().y1; ++y)
      std::memcpy(out.row(y) + t.rect().x0, t.row(y), size_t(t.width()) * sizeof(RgbT));
  return out;
}

// A small scene rendered whole and per node.
struct Scene {
  std::unique_ptr<Volume> volume;
  std::unique_ptr<Renderer> renderer;
  Camera camera;

  Scene(const RendererOptions& options, const TransferFunction& tf, Index3 dims,
        std::array<double, 3> spacing, const CameraSpec& spec, int width, int height)
      : volume(test::smooth_volume(dims, spacing)),
        renderer(std::make_unique<Renderer>(*volume, tf, options)),
        camera(make_camera(spec, volume->info(), width, height)) {}

  const std::array<double, 3>& spacing() const { return volume->info().spacing; }
};

// Every node's shared buffer after rendering its bricks, each on its own.
std::vector<FloatImage> render_nodes(const Scene& s, const Decomposition& d,
                                     std::vector<WorkCounters>* work = nullptr) {
  const FrameContext ctx = s.renderer->context(s.camera);
  const auto bricks = d.bricks_by_node(s.renderer->visible_order(s.camera));
  std::vector<FloatImage> out;
  for (int node = 0; node < d.node_count(); ++node) {
    out.emplace_back(s.camera.width(), s.camera.height());
    const WorkCounters w = render_node(ctx, bricks[size_t(node)], out.back(), 1);
    if (work) work->push_back(w);
  }
  return out;
}

// Dense core and opacity snapping: pixels in front go exactly opaque, 96x72.
RendererOptions dense_options() {
  RendererOptions o;
  o.params.step_mm = 0.5;
  o.brick_size = 8;
  return o;
}

Scene dense_scene() {
  const TransferFunction dense({{0.30, 0.9f, 0.6f, 0.3f, 0.0f}, {0.45, 1.0f, 0.9f, 0.8f, 0.9f}},
                               1.0);
  CameraSpec spec;
  spec.azimuth_deg = 20;
  spec.elevation_deg = 30;
  return Scene(dense_options(), dense, {48, 40, 44}, {1, 1, 1}, spec, 96, 72);
}

struct DirectSendRun {
  std::vector<TileImage> tiles;  // per node, float, before quantization
  Image8 frame;
  DirectSendCounters counters;   // summed over ranks
  uint64_t comm_bytes_sent = 0, comm_bytes_received = 0;
};

// Direct send on a Stepped loopback: every rank sends, then every owner composites and sends
// its tile, then the master assembles.
DirectSendRun direct_send_stepped(const DirectSendPlan& plan, const std::vector<FloatImage>& shared,
                                  const DirectSendOptions& options, int comm_size) {
  const int n = plan.node_count();
  LoopbackNetwork net(comm_size);
  std::vector<DirectSendCounters> counters(static_cast<size_t>(comm_size));
  std::vector<TileCompositor> tiles;
  for (int r = 0; r < n; ++r) {
    tiles.emplace_back(plan, r);
    post_fragment_receives(net.endpoint(r), tiles.back(), options);
  }
  post_tile_receives(net.endpoint(options.master), plan);
  for (int r = 0; r < n; ++r)
    send_fragments(net.endpoint(r), plan, shared[size_t(r)], options, counters[size_t(r)]);
  DirectSendRun run;
  for (int r = 0; r < n; ++r) {
    TileCompositor& tile = tiles[size_t(r)];
    REQUIRE(receive_available_fragments(net.endpoint(r), tile, counters[size_t(r)]));
    send_tile(net.endpoint(r), tile, options, counters[size_t(r)]);
    run.tiles.push_back(tile.image());
  }
  run.frame = assemble_frame(net.endpoint(options.master), plan, counters[size_t(options.master)]);
  CHECK(net.in_flight() == 0);
  for (int r = 0; r < comm_size; ++r) {
    run.counters += counters[size_t(r)];
    run.comm_bytes_sent += net.endpoint(r).counters().bytes_sent;
    run.comm_bytes_received += net.endpoint(r).counters().bytes_received;
  }
  return run;
}

}  // namespace

TEST_CASE("KD decomposition partitions the bricks into convex boxes", "[cluster][decomposition]") {
  SECTION("every brick in exactly one region") {
    for (const Index3 dims : {Index3{65, 65, 65}, Index3{28, 28, 28}, Index3{70, 45, 33}}) {
      const BrickLayout layout(dims, dims[0] == 28 ? 1 : 8, 1);  // 8^3, 27^3, 9x6x4 bricks
      for (int n : kNodeCounts) {
        if (n > layout.brick_count()) continue;
        INFO("grid " << layout.counts()[0] << "x" << layout.counts()[1] << "x" << layout.counts()[2]
                     << ", " << n << " nodes");
        const Decomposition d(layout, n);
        REQUIRE(d.node_count() == n);
        // Every brick in exactly one region, and it is the region's box that holds it.
        std::vector<int> owners(size_t(layout.brick_count()), 0);
        int64_t total = 0, smallest = layout.brick_count(), largest = 0;
        for (int node = 0; node < n; ++node) {
          const Box3i& r = d.region(node);
          REQUIRE(!r.empty());
          REQUIRE(Box3i{{0, 0, 0}, layout.counts()}.intersect(r) == r);
          total += r.count();
          smallest = std::min(smallest, r.count());
          largest = std::max(largest, r.count());
          for (int64_t z = r.lo[2]; z < r.hi[2]; ++z)
            for (int64_t y = r.lo[1]; y < r.hi[1]; ++y)
              for (int64_t x = r.lo[0]; x < r.hi[0]; ++x) {
                const int64_t id = layout.id_of({x, y, z});
                ++owners[size_t(id)];
                REQUIRE(d.node_of_brick(id) == node);
              }
        }
        CHECK(total == layout.brick_count());
        CHECK(std::all_of(owners.begin(), owners.end(), [](int c) { return c == 1; }));
        // No load balancing (as in the paper), but proportional cuts keep every region within
        // twice the ideal share, and equal on a power-of-two grid with a power-of-two count.
        const int64_t ideal = (layout.brick_count() + n - 1) / n;
        CHECK(largest <= 2 * ideal);
        if (layout.counts()[0] == 8 && (n & (n - 1)) == 0) CHECK(largest == smallest);
      }
    }
  }
  SECTION("octants for 8 nodes on 8x8x8 bricks") {
    const Decomposition d(BrickLayout({65, 65, 65}, 8, 1), 8);
    for (int node = 0; node < 8; ++node)
      for (int a = 0; a < 3; ++a) CHECK(d.region(node).extent(a) == 4);
  }
  SECTION("as many nodes as bricks, including grids the halved split cannot cut") {
    // 3x3x1: 9 nodes split 4/5 fails on both axes (no 4-brick box leaves a 5-brick box).
    for (const Index3 dims : {Index3{4, 4, 2}, Index3{3, 4, 6}, Index3{8, 2, 2}}) {
      const BrickLayout layout(dims, 1, 1);
      const Decomposition d(layout, int(layout.brick_count()));
      for (int node = 0; node < d.node_count(); ++node) CHECK(d.region(node).count() == 1);
    }
  }
  SECTION("more nodes than bricks is a user error naming cluster@nodes") {
    const BrickLayout layout({17, 17, 9}, 8, 1);  // 2x2x1 bricks
    CHECK_THROWS_WITH(Decomposition(layout, 5), Catch::Contains("cluster@nodes"));
    CHECK_THROWS_AS(Decomposition(layout, 0), UserError);
    CHECK_NOTHROW(Decomposition(layout, 4));
  }
}

TEST_CASE("node visibility order is front to back along every ray", "[cluster][visibility]") {
  const BrickLayout layout({70, 45, 33}, 8, 1);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(-40, 110);
  for (int n : {2, 3, 5, 7, 13, 48}) {
    const Decomposition d(layout, n);
    for (int trial = 0; trial < 20; ++trial) {
      ViewSide view;
      view.orthographic = trial % 4 == 3;
      view.eye = {u(rng), u(rng), u(rng)};
      view.direction = glm::normalize(glm::dvec3{35, 22, 16} - view.eye);
      const std::vector<int> order = d.node_visibility_order(view);
      REQUIRE(int(order.size()) == n);
      const std::vector<int> rank = d.node_visibility_ranks(view);
      // Each node's bricks are the global order's, in the same order.
      const std::vector<int64_t> global = brick_visibility_order(layout, view);
      const auto per_node = d.bricks_by_node(global);
      for (int node = 0; node < n; ++node) {
        CHECK(per_node[size_t(node)] == d.node_bricks(node, global));
        CHECK(int64_t(per_node[size_t(node)].size()) == d.region(node).count());
      }
      for (int ray = 0; ray < 40; ++ray) {
        const glm::dvec3 target{u(rng) * 0.5 + 20, u(rng) * 0.3 + 15, u(rng) * 0.2 + 10};
        const glm::dvec3 origin = view.orthographic ? target - 200.0 * view.direction : view.eye;
        const glm::dvec3 dir = view.orthographic ? view.direction : glm::normalize(target - origin);
        int last_rank = -1;
        for (double t = 0; t < 400; t += 0.05) {
          const glm::dvec3 p = origin + t * dir;
          if (p.x < 0 || p.y < 0 || p.z < 0 || p.x >= 69 || p.y >= 44 || p.z >= 32) continue;
          const int64_t id = layout.id_of({int64_t(p.x) / 8, int64_t(p.y) / 8, int64_t(p.z) / 8});
          const int r = rank[size_t(d.node_of_brick(id))];
          INFO(n << " nodes, trial " << trial << ", ray " << ray << ", t " << t);
          REQUIRE(r >= last_rank);
          last_rank = r;
        }
      }
    }
  }
}

TEST_CASE("screen tiles are near-equal bands covering every pixel once", "[cluster][tiles]") {
  for (int n : {1, 2, 3, 5, 7, 13, 48, 64, 80}) {
    const std::vector<Rect> tiles = screen_tiles(96, 72, n);
    REQUIRE(int(tiles.size()) == n);
    std::vector<int> cover(96 * 72, 0);
    int rows_min = 1 << 30, rows_max = 0;
    for (const Rect& t : tiles) {
      rows_min = std::min(rows_min, t.height());
      rows_max = std::max(rows_max, t.height());
      for (int y = t.y0; y < t.y1; ++y)
        for (int x = t.x0; x < t.x1; ++x) ++cover[size_t(y * 96 + x)];
    }
    INFO(n << " tiles");
    CHECK(std::all_of(cover.begin(), cover.end(), [](int c) { return c == 1; }));
    CHECK(rows_max - rows_min <= 1);
  }
}

TEST_CASE("direct send over the loopback equals the single-node render", "[cluster][direct-send]") {
  CameraSpec spec;
  spec.azimuth_deg = 35;
  spec.elevation_deg = 25;
  // 5x5x4 bricks of 8 voxels: enough for 64 nodes. Anisotropic spacing.
  const Scene s(test::reference_options(0.5, 8), test::shells_tf(), {41, 37, 33}, {1.0, 1.1, 0.9},
                spec, 96, 72);
  const FloatImage reference = s.renderer->render(s.camera, 1);
  const Image8 reference8 = quantize_rgb(reference);
  double coverage = 0;
  for (const RgbT& p : reference.pixels()) coverage += 1 - p.t;
  REQUIRE(coverage > 10);  // the scene is not empty
  const float opaque_t = s.renderer->options().params.opaque_transmittance();
  const FrameContext ctx = s.renderer->context(s.camera);

  for (int n : kNodeCounts) {
    const Decomposition d(s.renderer->volume().layout(), n);
    const std::vector<FloatImage> shared = render_nodes(s, d);
    const DirectSendPlan plan = make_direct_send_plan(d, s.camera, s.spacing(), opaque_t);
    // The bounding rect holds every brick footprint of the region.
    for (int node = 0; node < n; ++node)
      for (int64_t id : d.node_bricks(node, s.renderer->visible_order(s.camera))) {
        const Rect f = brick_footprint(ctx, s.renderer->volume().brick(id));
        CHECK(f.intersect(plan.bounding[size_t(node)]) == f);
      }
    int64_t expected_pixels = 0;
    for (const Rect& b : plan.bounding) expected_pixels += b.area();

    DirectSendRun first;
    for (FragmentEncoding enc : {FragmentEncoding::Raw, FragmentEncoding::Lzo}) {
      // Master: an extra rank for odd counts, node 0 otherwise.
      const int comm_size = n % 2 ? n + 1 : n;
      const DirectSendOptions options{enc, comm_size - 1 == n ? n : 0};
      INFO(n << " nodes, " << to_string(enc));
      const DirectSendRun run = direct_send_stepped(plan, shared, options, comm_size);
      const FloatImage composited = frame_of(run.tiles, 96, 72);
      CHECK(max_abs_difference(composited, reference) <= 1e-5);
      CHECK(max_abs_difference(run.frame, reference8) <= 1);
      // Every fragment pixel composited by its one owner; the tiles cover the screen once
      // (previous test), so every screen pixel is composited by exactly one owner.
      CHECK(run.counters.pixels_composited == uint64_t(expected_pixels));
      CHECK(run.counters.fragment_pixels_sent == uint64_t(expected_pixels));
      CHECK(run.counters.fragments_sent == run.counters.fragments_received);
      CHECK(run.counters.fragment_bytes_sent == run.counters.fragment_bytes_received);
      CHECK(run.counters.tile_bytes_sent == run.counters.tile_bytes_received);
      CHECK(run.counters.tile_bytes_sent == uint64_t(96 * 72 * 3) + run.counters.tiles_sent * 24);
      CHECK(run.comm_bytes_sent == run.comm_bytes_received);
      CHECK(run.comm_bytes_sent ==
            run.counters.fragment_bytes_sent + run.counters.tile_bytes_sent);
      if (enc == FragmentEncoding::Raw) {
        CHECK(run.counters.fragment_bytes_sent == run.counters.fragment_raw_bytes_sent);
        first = run;
      } else {
        CHECK(run.counters.fragment_bytes_sent < run.counters.fragment_raw_bytes_sent);
        // Lossless: the same tiles bit for bit.
        for (int node = 0; node < n; ++node)
          CHECK(same_bits(run.tiles[size_t(node)], first.tiles[size_t(node)]));
        CHECK(run.frame.data == first.frame.data);
      }
    }

    if (n == 7 || n == 13) {
      // The same over a threaded loopback, one thread per rank, blocking receives.
      LoopbackNetwork net(n + 1, LoopbackNetwork::Mode::Threaded);
      const DirectSendOptions options{FragmentEncoding::Lzo, n};
      std::vector<DirectSendResult> results(size_t(n + 1));
      std::vector<std::thread> threads;
      for (int r = 0; r <= n; ++r)
        threads.emplace_back([&, r] {
          results[size_t(r)] = run_direct_send(net.endpoint(r), plan,
                                               r < n ? &shared[size_t(r)] : nullptr, options);
        });
      for (std::thread& t : threads) t.join();
      INFO(n << " nodes, threaded");
      for (int node = 0; node < n; ++node)
        CHECK(same_bits(results[size_t(node)].tile, first.tiles[size_t(node)]));
      REQUIRE(results[size_t(n)].frame);
      CHECK(results[size_t(n)].frame->data == first.frame.data);
      CHECK(net.in_flight() == 0);
    }
  }
}

TEST_CASE("fragments arriving in any order give bit-identical tiles", "[cluster][direct-send]") {
  CameraSpec spec;
  spec.azimuth_deg = -60;
  spec.elevation_deg = 40;
  const Scene s(test::reference_options(0.5, 8), test::shells_tf(), {41, 37, 33}, {1, 1, 1}, spec,
                96, 72);
  const int n = 13;
  const Decomposition d(s.renderer->volume().layout(), n);
  const std::vector<FloatImage> shared = render_nodes(s, d);
  // With snapping, so that the blend order matters for the snapped pixels too.
  const DirectSendPlan plan = make_direct_send_plan(d, s.camera, s.spacing(), 0.01f);
  std::mt19937 rng(11);
  int owners_with_many = 0;
  for (int owner = 0; owner < n; ++owner) {
    // Fragments for this owner, as decoded from the wire.
    std::vector<Fragment> fragments;
    for (int node = 0; node < n; ++node)
      for (const OutgoingFragment& out : fragments_for_node(plan, node, shared[size_t(node)]))
        if (out.owner == owner)
          fragments.push_back(
              decode_fragment(encode_fragment(out.fragment, FragmentEncoding::Lzo)));
    TileCompositor in_order(plan, owner);
    REQUIRE(int(fragments.size()) == in_order.expected());
    owners_with_many += fragments.size() >= 4 ? 1 : 0;
    // Front to back by rank: every add composites at once.
    std::vector<Fragment> sorted = fragments;
    std::sort(sorted.begin(), sorted.end(),
              [](const Fragment& a, const Fragment& b) { return a.rank < b.rank; });
    for (Fragment& f : sorted) CHECK(in_order.add(f) == f.image.rect().area());
    REQUIRE(in_order.complete());

    std::vector<std::vector<Fragment>> orders;
    orders.emplace_back(sorted.rbegin(), sorted.rend());
    for (int k = 0; k < 4; ++k) {
      orders.push_back(fragments);
      std::shuffle(orders.back().begin(), orders.back().end(), rng);
    }
    for (size_t k = 0; k < orders.size(); ++k) {
      TileCompositor tile(plan, owner);
      int64_t pixels = 0;
      for (size_t i = 0; i < orders[k].size(); ++i) {
        CHECK(!tile.complete());
        pixels += tile.add(orders[k][i]);
      }
      INFO("owner " << owner << ", order " << k);
      CHECK(tile.complete());
      CHECK(pixels == in_order.pixels_composited());
      CHECK(same_bits(tile.image(), in_order.image()));
      CHECK(tile.quantized().rgb == in_order.quantized().rgb);
    }
    // A fragment twice, or from a node whose rect misses the tile, is a programmer error.
    if (!sorted.empty()) {
      TileCompositor tile(plan, owner);
      tile.add(sorted.front());
      CHECK_THROWS_AS(tile.add(sorted.front()), InternalError);
    }
  }
  CHECK(owners_with_many > 0);
}

TEST_CASE("loopback communicator: FIFO per source and tag, counted bytes", "[cluster][comm]") {
  LoopbackNetwork net(3);
  auto bytes = [](int v) { return std::vector<std::byte>(size_t(v), std::byte(v)); };
  net.endpoint(0).send(2, kFragmentTag, bytes(1));
  net.endpoint(1).send(2, kFragmentTag, bytes(2));
  net.endpoint(0).send(2, kTileTag, bytes(3));
  net.endpoint(0).send(2, kFragmentTag, bytes(4));
  Communicator& c = net.endpoint(2);
  CHECK(c.rank() == 2);
  CHECK(c.size() == 3);
  CHECK(!c.try_receive(kSpanTag));
  const Message t = c.receive(kTileTag);
  CHECK((t.source == 0 && t.payload.size() == 3));
  std::vector<size_t> from0;
  while (std::optional<Message> m = c.try_receive(kFragmentTag))
    if (m->source == 0) from0.push_back(m->payload.size());
  CHECK(from0 == std::vector<size_t>{1, 4});
  CHECK(net.in_flight() == 0);
  CHECK(c.counters().bytes_received == 10);
  CHECK(net.endpoint(0).counters().bytes_sent == 8);
  CHECK(net.endpoint(0).counters().messages_sent == 3);
  // Stepped: nobody could ever send what this waits for.
  CHECK_THROWS_AS(c.receive(kFragmentTag), InternalError);
}

TEST_CASE("loopback communicator: a posted tag takes only the messages posted for",
          "[cluster][comm]") {
  LoopbackNetwork net(3);
  Communicator& owner = net.endpoint(2);
  owner.post_receive(kFragmentTag, 0, 16);
  owner.post_receive(kFragmentTag, 1, 4);
  net.endpoint(0).send(2, kFragmentTag, std::vector<std::byte>(16));
  net.endpoint(1).send(2, kFragmentTag, std::vector<std::byte>(5));  // over its receive's 4
  net.endpoint(0).send(2, kFragmentTag, std::vector<std::byte>(1));  // the one from 0 is taken
  CHECK(owner.receive(kFragmentTag).payload.size() == 16);
  CHECK_THROWS_WITH(owner.receive(kFragmentTag),
                    Catch::Contains("5 bytes, its posted receive at most 4"));
  CHECK_THROWS_WITH(owner.receive(kFragmentTag),
                    Catch::Contains("from rank 0 has no receive posted"));
  // Unposted tags are unaffected.
  net.endpoint(1).send(2, kSpanTag, std::vector<std::byte>(12));
  CHECK(owner.receive(kSpanTag).payload.size() == 12);
}

TEST_CASE("fragment encodings round-trip bit-exactly", "[cluster][codec]") {
  // Sparse: a few pixels of a mostly empty 80x60 fragment, with awkward transmittances.
  const Rect rect{10, 20, 90, 80};
  Fragment f;
  f.sender = 5;
  f.rank = 2;
  f.image = TileImage(rect);
  const float awkward_t[] = {1e-10f, 1e-40f /* subnormal */, 0.0f, 0.3f, 1.0f - 0x1p-24f,
                             0.999f, 0.5f, 0.1f};
  for (int i = 0; i < 200; ++i) {
    RgbT& p = f.image.at(10 + (i * 37) % 80, 20 + (i * 11) % 60);
    p.t = awkward_t[i % 8];
    p.r = float(i) / 200.0f * (1 - p.t);
    p.g = 0.25f * (1 - p.t);
    p.b = 1e-7f * float(i);
  }
  // Why T itself goes on the wire: alpha = 1 - T does not come back for small T.
  const volatile float small_t = 1e-10f;
  CHECK(1.0f - (1.0f - small_t) != small_t);

  const std::vector<std::byte> raw = encode_fragment(f, FragmentEncoding::Raw);
  const std::vector<std::byte> lzo = encode_fragment(f, FragmentEncoding::Lzo);
  CHECK(raw.size() == raw_fragment_bytes(rect));
  CHECK(raw.size() == kFragmentHeaderBytes + 80 * 60 * 16);
  CHECK(encoded_encoding(raw) == FragmentEncoding::Raw);
  CHECK(encoded_encoding(lzo) == FragmentEncoding::Lzo);
  CHECK(lzo.size() < raw.size() / 4);
  for (const auto* bytes : {&raw, &lzo}) {
    const Fragment back = decode_fragment(*bytes);
    CHECK(back.sender == 5);
    CHECK(back.rank == 2);
    CHECK(same_bits(back.image, f.image));
  }

  SECTION("incompressible pixels go raw, still exact") {
    std::mt19937 rng(5);
    std::uniform_int_distribution<uint32_t> bits(0, 0x3f7fffff);  // finite, positive floats
    for (RgbT& p : f.image.pixels())
      for (float* c : {&p.r, &p.g, &p.b, &p.t}) {
        const uint32_t b = bits(rng);
        std::memcpy(c, &b, 4);
      }
    const std::vector<std::byte> enc = encode_fragment(f, FragmentEncoding::Lzo);
    CHECK(encoded_encoding(enc) == FragmentEncoding::Raw);
    CHECK(enc.size() == raw_fragment_bytes(rect));
    CHECK(same_bits(decode_fragment(enc).image, f.image));
  }
  SECTION("empty fragments and rgb tiles") {
    Fragment empty;
    empty.image = TileImage(Rect{3, 3, 3, 9});
    CHECK(decode_fragment(encode_fragment(empty, FragmentEncoding::Lzo)).image.rect() ==
          empty.image.rect());
    const RgbTile tile = quantize_tile(4, f.image);
    const std::vector<std::byte> enc = encode_rgb_tile(tile);
    CHECK(enc.size() == kRgbTileHeaderBytes + size_t(rect.area()) * 3);
    const RgbTile back = decode_rgb_tile(enc);
    CHECK(back.owner == 4);
    CHECK(back.rect == rect);
    CHECK(back.rgb == tile.rgb);
  }
  SECTION("lzo on plain bytes") {
    std::vector<std::byte> data(10000, std::byte{7});
    for (size_t i = 0; i < data.size(); i += 97) data[i] = std::byte(i & 0xff);
    const std::vector<std::byte> packed = lzo_compress(data);
    CHECK(packed.size() < data.size() / 10);
    CHECK(lzo_decompress(packed, data.size()) == data);
  }
}

TEST_CASE("the 8-bit transport sends 4 bytes a pixel and one quantization of each channel",
          "[cluster][codec]") {
  const Rect rect{0, 0, 16, 8};
  Fragment f;
  f.image = TileImage(rect);
  int i = 0;
  for (RgbT& p : f.image.pixels()) {
    p.t = float(i % 7) / 6.0f;  // 1 (empty) down to 0 (opaque)
    p.r = (1 - p.t) * float(i % 5) / 4.0f;
    p.g = (1 - p.t) * 0.3f;
    p.b = 0.001f * float(i);
    ++i;
  }
  for (const FragmentEncoding e : {FragmentEncoding::Raw, FragmentEncoding::Lzo}) {
    const std::vector<std::byte> enc = encode_fragment(f, e, PixelFormat::Rgba8);
    INFO(to_string(e));
    CHECK(encoded_pixel_format(enc) == PixelFormat::Rgba8);
    if (encoded_encoding(enc) == FragmentEncoding::Raw)
      CHECK(enc.size() == raw_fragment_bytes(rect, PixelFormat::Rgba8));
    CHECK(raw_fragment_bytes(rect, PixelFormat::Rgba8) == kFragmentHeaderBytes + 16 * 8 * 4);
    const Fragment back = decode_fragment(enc);
    for (size_t k = 0; k < f.image.pixels().size(); ++k) {
      const RgbT& a = f.image.pixels()[k];
      const RgbT& b = back.image.pixels()[k];
      // Each channel is the nearest multiple of 1/255: off by at most half a step.
      CHECK(std::abs(b.r - a.r) <= 0.5f / 255 + 1e-7f);
      CHECK(std::abs(b.b - a.b) <= 0.5f / 255 + 1e-7f);
      CHECK(std::abs((1 - b.t) - (1 - a.t)) <= 0.5f / 255 + 1e-7f);
      CHECK(b.r * 255 == std::round(b.r * 255));
      if (a.t == 0) CHECK(b.t == 0);  // opaque stays exactly opaque
      if (a.t == 1) CHECK(b.t == 1);
    }
  }
  CHECK(encoded_pixel_format(encode_fragment(f, FragmentEncoding::Raw)) == PixelFormat::Float32);
}

TEST_CASE("a row mask clips, merges and counts rows", "[cluster][spans]") {
  RowMask a(3, 10);
  a.mark(0, 5);  // clipped to rows 3, 4
  a.mark(9, 20);
  CHECK(a.count() == 3);
  CHECK((a.test(3) && a.test(4) && a.test(9)));
  CHECK_FALSE((a.test(2) || a.test(5) || a.test(10)));
  RowMask b(0, 8);
  b.mark(4, 7);
  a.merge(b);  // row 4 again, 5 and 6 new
  CHECK(a.count() == 5);
  a.clear();
  CHECK(a.count() == 0);
  CHECK_FALSE(a.test(4));
  a.mark(7, 7);  // empty range
  CHECK(a.count() == 0);
}

TEST_CASE("a blend reports the rows of the pixels it made opaque", "[cluster][spans]") {
  FloatImage shared(12, 10);
  TileImage brick(Rect{2, 1, 10, 9});
  for (RgbT& p : brick.pixels()) p = {0.1f, 0.1f, 0.1f, 0.5f};
  brick.at(4, 3).t = 0.0f;  // opaque on rows 3 and 6 only
  brick.at(7, 6).t = 0.0f;
  shared.at(2, 8).t = 0.0f;  // already opaque: not new
  const BlendResult b = blend_into_shared(shared, brick, 0.0f);
  CHECK(b.pixels == 64);
  CHECK(b.newly_opaque == 2);
  CHECK(b.opaque_y0 == 3);
  CHECK(b.opaque_y1 == 7);
  const BlendResult again = blend_into_shared(shared, brick, 0.0f);
  CHECK(again.newly_opaque == 0);
  CHECK(again.opaque_y0 == again.opaque_y1);
}

TEST_CASE("a scan of the marked rows finds what a whole scan finds there and costs those rows",
          "[cluster][spans]") {
  FloatImage image(40, 30);
  const Rect bounding{5, 3, 35, 25};
  for (int x = 8; x < 20; ++x) image.at(x, 6).t = 0.0f;
  for (int x = 30; x < 36; ++x) image.at(x, 12).t = 0.0f;  // x = 35 is outside the rect
  OcclusionTracker whole(bounding), rows_only(bounding);
  RowMask rows(bounding.y0, bounding.y1);
  rows.mark(6, 7);
  rows.mark(12, 13);
  const std::vector<Span> expected = whole.scan(image);
  CHECK(expected == std::vector<Span>{{6, 8, 12}, {12, 30, 5}});
  CHECK(rows_only.scan(image, rows) == expected);
  CHECK(rows_only.pixels_scanned() == 2 * bounding.width());
  CHECK(whole.pixels_scanned() == bounding.area());
  // An unmarked row is not read: its new pixels wait for a scan that marks it.
  image.at(10, 20).t = 0.0f;
  CHECK(rows_only.scan(image, rows).empty());
  RowMask row20(bounding.y0, bounding.y1);
  row20.mark(20, 21);
  CHECK(rows_only.scan(image, row20) == std::vector<Span>{{20, 10, 1}});
}

TEST_CASE("occlusion scans report newly opaque pixels once, as maximal runs", "[cluster][spans]") {
  FloatImage image(40, 30);
  for (RgbT& p : image.pixels()) p = {0.1f, 0.2f, 0.3f, 0.5f};
  const Rect bounding{5, 3, 35, 25};
  OcclusionTracker tracker(bounding);
  CHECK(tracker.scan(image).empty());

  std::mt19937 rng(2);
  auto make_opaque = [&](double p) {
    std::bernoulli_distribution pick(p);
    for (RgbT& px : image.pixels())
      if (pick(rng)) px.t = 0.0f;
  };
  // Brute force: the newly opaque pixels inside the bounding rect.
  auto runs_of = [&](const std::vector<uint8_t>& fresh) {
    std::vector<Span> out;
    for (int y = bounding.y0; y < bounding.y1; ++y)
      for (int x = bounding.x0; x < bounding.x1;) {
        if (!fresh[size_t(y * 40 + x)]) {
          ++x;
          continue;
        }
        int e = x;
        while (e < bounding.x1 && fresh[size_t(y * 40 + e)]) ++e;
        out.push_back({y, x, e - x});
        x = e;
      }
    return out;
  };
  std::vector<uint8_t> was_opaque(40 * 30, 0);
  int64_t total_pixels = 0;
  for (double p : {0.2, 0.3, 0.5}) {
    make_opaque(p);
    std::vector<uint8_t> fresh(40 * 30, 0);
    for (size_t i = 0; i < fresh.size(); ++i) {
      const bool now = image.pixels()[i].t == 0.0f;
      fresh[i] = now && !was_opaque[i];
      was_opaque[i] = now;
    }
    const std::vector<Span> spans = tracker.scan(image);
    INFO("fraction " << p);
    CHECK(spans == runs_of(fresh));
    total_pixels += span_pixels(spans);
    CHECK(tracker.scan(image).empty());  // nothing new since
  }
  CHECK(tracker.span_pixels_found() == total_pixels);
  CHECK(tracker.scans() == 7);
  CHECK(tracker.pixels_scanned() == 7 * bounding.area());

  SECTION("apply marks exactly the span pixels, colour untouched") {
    FloatImage back(40, 30);
    for (RgbT& px : back.pixels()) px = {0.4f, 0.5f, 0.6f, 0.7f};
    const std::vector<Span> spans{{4, 2, 5}, {4, 10, 1}, {29, 30, 10}, {0, 38, 5} /* clipped */};
    CHECK(apply_spans(back, spans) == 5 + 1 + 10 + 2);
    for (int y = 0; y < 30; ++y)
      for (int x = 0; x < 40; ++x) {
        const bool in = (y == 4 && ((x >= 2 && x < 7) || x == 10)) || (y == 29 && x >= 30) ||
                        (y == 0 && x >= 38);
        const RgbT& px = back.at(x, y);
        CHECK(px.t == (in ? 0.0f : 0.7f));
        CHECK((px.r == 0.4f && px.g == 0.5f && px.b == 0.6f));
      }
    // A tracker on the receiver that knows them does not report them again.
    OcclusionTracker receiver(Rect{0, 0, 40, 30});
    receiver.mark_known(spans);
    CHECK(receiver.scan(back).empty());
  }
  SECTION("spans clipped to a receiver's rect") {
    const std::vector<Span> spans{{5, 0, 10}, {5, 20, 10}, {6, 12, 3}, {2, 0, 40}, {9, 8, 20}};
    const std::vector<Span> clipped = spans_for(spans, Rect{8, 4, 22, 8});
    CHECK(clipped == std::vector<Span>{{5, 8, 2}, {5, 20, 2}, {6, 12, 3}});
    CHECK(span_pixels(clipped) == 7);
    CHECK(span_bytes(clipped) == 36);
    CHECK(spans_for(spans, Rect{}).empty());
  }
  SECTION("span lists round-trip through bytes") {
    const std::vector<Span> spans{{5, 0, 10}, {-1, 7, 1}, {1 << 20, 3, 99}};
    const std::vector<std::byte> bytes = encode_spans(spans);
    CHECK(bytes.size() == 36);
    CHECK(decode_spans(bytes) == spans);
    CHECK(decode_spans({}).empty());
    CHECK_THROWS_AS(decode_spans(std::span(bytes).first(30)), InternalError);
  }
}

TEST_CASE("occlusion spans change the work of nodes behind, not the image",
          "[cluster][spans][direct-send]") {
  const RendererOptions o = dense_options();
  const Scene s = dense_scene();
  const float opaque_t = o.params.opaque_transmittance();
  REQUIRE(opaque_t > 0);
  const FrameContext ctx = s.renderer->context(s.camera);
  const std::vector<int64_t> visible = s.renderer->visible_order(s.camera);

  for (int n : {2, 5, 13}) {
    const Decomposition d(s.renderer->volume().layout(), n);
    const DirectSendPlan plan = make_direct_send_plan(d, s.camera, s.spacing(), opaque_t);
    const auto bricks = d.bricks_by_node(visible);

    std::vector<WorkCounters> plain_work;
    const std::vector<FloatImage> plain = render_nodes(s, d, &plain_work);

    // Nodes in visibility order: take the spans that arrived, render, scan, tell those behind.
    LoopbackNetwork net(n);
    std::vector<FloatImage> occluded;
    for (int i = 0; i < n; ++i) occluded.emplace_back(96, 72);
    std::vector<WorkCounters> work(static_cast<size_t>(n));
    SpanCounters spans_total;
    int64_t applied = 0;
    for (int node : plan.order) {
      OcclusionTracker tracker(plan.bounding[size_t(node)]);
      SpanCounters c;
      applied += receive_spans(net.endpoint(node), occluded[size_t(node)], &tracker, c);
      work[size_t(node)] = render_node(ctx, bricks[size_t(node)], occluded[size_t(node)], 1);
      send_spans(net.endpoint(node), plan, tracker.scan(occluded[size_t(node)]), c);
      spans_total.span_pixels_sent += c.span_pixels_sent;
      spans_total.bytes_sent += c.bytes_sent;
      spans_total.spans_sent += c.spans_sent;
      spans_total.span_pixels_applied += c.span_pixels_applied;
    }
    CHECK(net.in_flight() == 0);
    INFO(n << " nodes: " << spans_total.span_pixels_sent << " span pixels sent");
    CHECK(spans_total.span_pixels_sent > 0);
    CHECK(uint64_t(applied) == spans_total.span_pixels_sent);
    CHECK(spans_total.bytes_sent == 12 * spans_total.spans_sent);

    const DirectSendOptions options{FragmentEncoding::Raw, 0};
    const DirectSendRun a = direct_send_stepped(plan, plain, options, n);
    const DirectSendRun b = direct_send_stepped(plan, occluded, options, n);
    // Bit-exact: a span pixel is exactly opaque in a node in front, so at the owner the node
    // behind is composited under T = 0 whatever it holds there.
    for (int node = 0; node < n; ++node)
      CHECK(same_bits(a.tiles[size_t(node)], b.tiles[size_t(node)]));
    CHECK(a.frame.data == b.frame.data);

    uint64_t behind_plain = 0, behind_occluded = 0;
    for (size_t i = 1; i < plan.order.size(); ++i) {
      const int node = plan.order[i];
      behind_plain += plain_work[size_t(node)].segments;
      behind_occluded += work[size_t(node)].segments;
      CHECK(work[size_t(node)].segments <= plain_work[size_t(node)].segments);
    }
    CHECK(behind_occluded < behind_plain);
    // The front node is unaffected.
    CHECK(work[size_t(plan.order[0])] == plain_work[size_t(plan.order[0])]);
  }
}

TEST_CASE("the occlusion exchange ends with every front done and drops spans after rendering",
          "[cluster][spans]") {
  // Three nodes in a row, order 0 (front), 1, 2; every bounding rect the whole 8x4 screen.
  DirectSendPlan plan;
  plan.width = 8;
  plan.height = 4;
  plan.tiles = screen_tiles(8, 4, 3);
  plan.bounding = {Rect{0, 0, 8, 4}, Rect{0, 0, 8, 4}, Rect{0, 0, 8, 4}};
  plan.order = {0, 1, 2};
  plan.rank = {0, 1, 2};
  LoopbackNetwork net(3);
  SpanExchange front(plan, 0), middle(plan, 1), back(plan, 2);
  CHECK(front.fronts_done());
  CHECK_FALSE(back.has_nodes_behind());
  TileImage shared0(plan.bounding[0]), shared1(plan.bounding[1]), shared2(plan.bounding[2]);
  for (int x = 2; x < 5; ++x) shared0.at(x, 1).t = 0;  // three pixels went opaque in front
  RowMask all_rows(0, 4);
  all_rows.mark(0, 4);
  front.scan_and_send(net.endpoint(0), shared0, all_rows);
  front.finish(net.endpoint(0));
  front.finish(net.endpoint(0));  // once only
  // The middle node still renders: the spans make its pixels opaque.
  CHECK(middle.take(net.endpoint(1), net.endpoint(1).receive(kSpanTag), &shared1) == 3);
  CHECK(shared1.at(3, 1).t == 0.0f);
  CHECK_FALSE(middle.fronts_done());
  CHECK(middle.take(net.endpoint(1), net.endpoint(1).receive(kSpanTag), &shared1) == 0);
  CHECK(middle.fronts_done());
  // Received spans are known: the middle node does not forward them.
  middle.scan_and_send(net.endpoint(1), shared1, all_rows);
  CHECK(middle.counters().span_pixels_sent == 0);
  middle.finish(net.endpoint(1));
  // The back node has finished rendering: spans are dropped, ends counted.
  for (int i = 0; i < 3; ++i) back.take(net.endpoint(2), net.endpoint(2).receive(kSpanTag), nullptr);
  CHECK(back.fronts_done());
  CHECK(shared2.at(3, 1).t == 1.0f);
  CHECK(net.in_flight() == 0);
  CHECK(front.counters().span_pixels_sent == 6);  // 3 pixels to each of 2 nodes behind
  CHECK(front.counters().bytes_sent == 2 * kSpanBytes + 2 * kControlBytes);
  CHECK(back.counters().messages_received == 3);
}

TEST_CASE("nodes on threaded loopback ranks render and exchange spans concurrently and give "
          "the frame without occlusion",
          "[cluster][spans][threads]") {
  const Scene s = dense_scene();
  const FrameContext ctx = s.renderer->context(s.camera);
  REQUIRE(ctx.params.skip_opaque);
  const std::vector<int64_t> visible = s.renderer->visible_order(s.camera);
  for (const int n : {1, 3, 5}) {
    for (const bool lzo : {false, true}) {
      const Decomposition d(s.renderer->volume().layout(), n);
      const DirectSendPlan plan = make_direct_send_plan(d, s.camera, s.spacing(),
                                                        ctx.params.opaque_transmittance());
      const auto bricks = d.bricks_by_node(visible);
      const DirectSendRun plain = direct_send_stepped(plan, render_nodes(s, d), {}, n);
      for (const bool occlusion : {false, true}) {
        INFO(n << " nodes, lzo " << lzo << ", occlusion " << occlusion);
        LoopbackNetwork net(n, LoopbackNetwork::Mode::Threaded);
        NodeFrameSettings settings;
        settings.direct_send.encoding = lzo ? FragmentEncoding::Lzo : FragmentEncoding::Raw;
        settings.occlusion = occlusion;
        settings.threshold = 5;
        settings.threads = 2;
        settings.poll = std::chrono::microseconds(100);
        std::vector<NodeFrameResult> results(static_cast<size_t>(n));
        std::vector<std::thread> ranks;
        double clock = 0;  // a fake clock: only the order of events matters here
        std::mutex clock_mutex;
        auto tick = [&] {
          std::lock_guard lock(clock_mutex);
          return clock += 1;
        };
        for (int r = 0; r < n; ++r)
          ranks.emplace_back([&, r] {
            results[size_t(r)] = run_node_frame(net.endpoint(r), ctx, plan, bricks[size_t(r)],
                                                settings, tick);
          });
        for (std::thread& t : ranks) t.join();
        CHECK(net.in_flight() == 0);
        REQUIRE(results[0].frame);
        // Bit-exact whatever the spans' timing: spans only cover pixels already opaque in
        // front, composited under T = 0.
        CHECK(results[0].frame->data == plain.frame.data);
        uint64_t sent = 0, applied = 0;
        for (int r = 0; r < n; ++r) {
          CHECK(same_bits(results[size_t(r)].tile, plain.tiles[size_t(r)]));
          const NodeFrameTimes& t = results[size_t(r)].times;
          CHECK(t.start < t.render_end);
          if (!results[size_t(r)].tile.rect().empty()) CHECK(t.render_end < t.tile_done);
          sent += results[size_t(r)].spans.span_pixels_sent;
          applied += results[size_t(r)].spans.span_pixels_applied;
        }
        CHECK(applied <= sent);
        if (!occlusion) CHECK(sent == 0);
        if (occlusion && n > 1) CHECK(sent > 0);
      }
    }
  }
}
