// Direct send over the loopback communicator: equal to the single-node render for every node
// count, bit-identical whatever the fragments' arrival order, and the 8-bit transport's bytes.
#include <catch2/catch.hpp>

#include <algorithm>
#include <cstring>
#include <random>

#include "kernel/cluster/direct_send.h"
#include "kernel/cluster/direct_send_driver.h"
#include "kernel/cluster/fragment_codec.h"
#include "kernel/cluster/loopback.h"
#include "tests/cpp/cluster/cluster_support.h"

using namespace sortlast;
using namespace sortlast::test;

namespace {

// Every fragment pixel composited by its one owner; the tiles cover the screen once (previous
// test), so every screen pixel is composited by exactly one owner; bytes sent are received.
void check_counts(const DirectSendRun& run, int64_t expected_pixels, int64_t screen_pixels) {
  CHECK(run.counters.pixels_composited == uint64_t(expected_pixels));
  CHECK(run.counters.fragment_pixels_sent == uint64_t(expected_pixels));
  CHECK(run.counters.fragments_sent == run.counters.fragments_received);
  CHECK(run.counters.fragment_bytes_sent == run.counters.fragment_bytes_received);
  CHECK(run.counters.tile_bytes_sent == run.counters.tile_bytes_received);
  CHECK(run.counters.tile_bytes_sent ==
        uint64_t(screen_pixels * 3) + run.counters.tiles_sent * 24);
  CHECK(run.comm_bytes_sent == run.comm_bytes_received);
  CHECK(run.comm_bytes_sent == run.counters.fragment_bytes_sent + run.counters.tile_bytes_sent);
}

// The same direct send over a threaded loopback, one thread per rank and the master last,
// blocking receives: the tiles and frame of the stepped run `first`.
void check_threaded(const DirectSendPlan& plan, const std::vector<FloatImage>& shared,
                    const DirectSendRun& first) {
  const int n = plan.node_count();
  LoopbackNetwork net(n + 1, LoopbackNetwork::Mode::Threaded);
  const DirectSendOptions options{FragmentEncoding::Lzo, n};
  std::vector<DirectSendResult> results(size_t(n + 1));
  std::vector<std::thread> threads;
  for (int r = 0; r <= n; ++r)
    threads.emplace_back([&, r] {
      results[size_t(r)] =
          run_direct_send(net.endpoint(r), plan, r < n ? &shared[size_t(r)] : nullptr, options);
    });
  for (std::thread& t : threads) t.join();
  for (int node = 0; node < n; ++node)
    CHECK(same_bits(results[size_t(node)].tile, first.tiles[size_t(node)]));
  REQUIRE(results[size_t(n)].frame);
  CHECK(results[size_t(n)].frame->data == first.frame.data);
  CHECK(net.in_flight() == 0);
}

}  // namespace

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
      check_counts(run, expected_pixels, 96 * 72);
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
      INFO(n << " nodes, threaded");
      check_threaded(plan, shared, first);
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
      // The same fragments as messages (Raw float32 ones composited from their bytes, the
      // others decoded): the same tile, whatever the order.
      TileCompositor encoded(plan, owner);
      int64_t encoded_pixels = 0;
      for (size_t i = 0; i < orders[k].size(); ++i)
        encoded_pixels += encoded.add_encoded(encode_fragment(
            orders[k][i], i % 3 == 2 ? FragmentEncoding::Lzo : FragmentEncoding::Raw));
      CHECK(encoded.complete());
      CHECK(encoded_pixels == in_order.pixels_composited());
      CHECK(same_bits(encoded.image(), in_order.image()));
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
