// Cross-node occlusion: span scans, the exchange between nodes, and nodes on threaded loopback
// ranks rendering and exchanging concurrently; spans change the work of the nodes behind, never
// the image.
#include <catch2/catch.hpp>

#include <algorithm>
#include <chrono>
#include <limits>
#include <cstring>
#include <mutex>
#include <random>
#include <thread>

#include "kernel/cluster/node_frame.h"
#include "kernel/cluster/occlusion.h"
#include "kernel/cluster/span_exchange.h"
#include "tests/cpp/cluster/cluster_support.h"

using namespace sortlast;
using namespace sortlast::test;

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

TEST_CASE("a row mask keeps per row the columns that cover every mark", "[cluster][spans]") {
  RowMask m(0, 10);
  m.mark(Rect{4, 2, 9, 5});
  m.mark(Rect{12, 4, 15, 6});  // row 4 widens to [4, 15)
  CHECK(m.count() == 4);
  CHECK(m.extent(2) == std::pair{4, 9});
  CHECK(m.extent(4) == std::pair{4, 15});
  CHECK(m.extent(5) == std::pair{12, 15});
  CHECK_FALSE(m.test(6));
  m.mark(Rect{3, 7, 3, 9});  // no column: nothing
  CHECK_FALSE(m.test(7));
  RowMask other(0, 20);
  other.mark(Rect{0, 5, 2, 12});  // rows 10, 11 are outside m
  m.merge(other);
  CHECK(m.extent(5) == std::pair{0, 15});
  CHECK(m.extent(9) == std::pair{0, 2});
  CHECK(m.count() == 8);
  m.mark(9, 10);  // a whole row
  CHECK(m.extent(9).first < -1000000);
  CHECK(m.extent(9).second > 1000000);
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
  CHECK(b.opaque == Rect{2, 3, 10, 7});  // its rows, across the brick's columns
  const BlendResult again = blend_into_shared(shared, brick, 0.0f);
  CHECK(again.newly_opaque == 0);
  CHECK(again.opaque.empty());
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

TEST_CASE("a scan of marked columns reads only them and leaves the rest for a later scan",
          "[cluster][spans]") {
  FloatImage image(40, 30);
  const Rect bounding{5, 3, 35, 25};
  for (int x = 8; x < 20; ++x) image.at(x, 6).t = 0.0f;
  image.at(30, 6).t = 0.0f;
  OcclusionTracker tracker(bounding);
  RowMask cols(bounding.y0, bounding.y1);
  cols.mark(Rect{0, 6, 12, 7});  // columns [5, 12) of row 6 once clipped to the rect
  CHECK(tracker.scan(image, cols) == std::vector<Span>{{6, 8, 4}});
  CHECK(tracker.pixels_scanned() == 7);
  // The rest of the run and the far pixel come with a mark over them; nothing is sent twice.
  RowMask rest(bounding.y0, bounding.y1);
  rest.mark(Rect{10, 6, 40, 7});
  CHECK(tracker.scan(image, rest) == std::vector<Span>{{6, 12, 8}, {6, 30, 1}});
  CHECK(tracker.pixels_scanned() == 7 + 25);
  CHECK(tracker.span_pixels_found() == 13);
}

namespace {

// Brute force: the maximal runs of `fresh` (one flag per pixel of an image `width` wide) inside
// the bounding rect.
std::vector<Span> fresh_runs(const std::vector<uint8_t>& fresh, const Rect& bounding, int width) {
  std::vector<Span> out;
  for (int y = bounding.y0; y < bounding.y1; ++y)
    for (int x = bounding.x0; x < bounding.x1;) {
      if (!fresh[size_t(y * width + x)]) {
        ++x;
        continue;
      }
      int e = x;
      while (e < bounding.x1 && fresh[size_t(y * width + e)]) ++e;
      out.push_back({y, x, e - x});
      x = e;
    }
  return out;
}

}  // namespace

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
    CHECK(spans == fresh_runs(fresh, bounding, 40));
    total_pixels += span_pixels(spans);
    CHECK(tracker.scan(image).empty());  // nothing new since
  }
  CHECK(tracker.span_pixels_found() == total_pixels);
  CHECK(tracker.scans() == 7);
  CHECK(tracker.pixels_scanned() == 7 * bounding.area());
}

TEST_CASE("spans are clipped to a receiver's rect", "[cluster][spans]") {
  const std::vector<Span> spans{{5, 0, 10}, {5, 20, 10}, {6, 12, 3}, {2, 0, 40}, {9, 8, 20}};
  const std::vector<Span> clipped = spans_for(spans, Rect{8, 4, 22, 8});
  CHECK(clipped == std::vector<Span>{{5, 8, 2}, {5, 20, 2}, {6, 12, 3}});
  CHECK(span_pixels(clipped) == 7);
  CHECK(span_bytes(clipped) == 36);
  CHECK(spans_for(spans, Rect{}).empty());
}

TEST_CASE("span lists round-trip through bytes", "[cluster][spans]") {
  const std::vector<Span> spans{{5, 0, 10}, {-1, 7, 1}, {1 << 20, 3, 99}};
  const std::vector<std::byte> bytes = encode_spans(spans);
  CHECK(bytes.size() == 36);
  CHECK(decode_spans(bytes) == spans);
  CHECK(decode_spans({}).empty());
  CHECK_THROWS_AS(decode_spans(std::span(bytes).first(30)), InternalError);
}

TEST_CASE("applied spans mark exactly their pixels, colour untouched", "[cluster][spans]") {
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

TEST_CASE("only nodes whose rects meet end their spans to each other", "[cluster][spans]") {
  // Order 0, 1, 2, 3 front to back on a 16x4 screen: node 0 and node 2 share the left half,
  // node 1 and node 3 the right half, so 0 can reach only 2, and 1 only 3.
  DirectSendPlan plan;
  plan.width = 16;
  plan.height = 4;
  plan.tiles = screen_tiles(16, 4, 4);
  plan.bounding = {Rect{0, 0, 8, 4}, Rect{8, 0, 16, 4}, Rect{0, 0, 8, 4}, Rect{8, 0, 16, 4}};
  plan.order = {0, 1, 2, 3};
  plan.rank = {0, 1, 2, 3};
  LoopbackNetwork net(4);
  SpanExchange n0(plan, 0), n1(plan, 1), n2(plan, 2), n3(plan, 3);
  CHECK(n0.has_nodes_behind());
  CHECK(n1.has_nodes_behind());
  CHECK_FALSE(n2.has_nodes_behind());  // node 3, behind it, covers other pixels
  CHECK(n1.fronts_done());             // node 0, in front, covers other pixels
  CHECK_FALSE(n2.fronts_done());
  n0.finish(net.endpoint(0));
  n1.finish(net.endpoint(1));
  CHECK(n0.counters().messages_sent == 1);
  CHECK(n1.counters().messages_sent == 1);
  CHECK(net.in_flight() == 2);
  n2.take(net.endpoint(2), net.endpoint(2).receive(kSpanTag), nullptr);
  n3.take(net.endpoint(3), net.endpoint(3).receive(kSpanTag), nullptr);
  CHECK(n2.fronts_done());
  CHECK(n3.fronts_done());
  CHECK(net.in_flight() == 0);
}

namespace {

// A render that finishes after `passes` waits, recording what each wait was for.
class ScriptedRender final : public RenderProgress {
 public:
  explicit ScriptedRender(int passes) : left_(passes) {}
  bool finished() const override { return left_ == 0; }
  void wait(std::chrono::microseconds timeout, int64_t opaque_threshold) override {
    timeouts.push_back(timeout);
    thresholds.push_back(opaque_threshold);
    if (left_ > 0) --left_;
  }
  int64_t take_new_opaque(RowMask&) override {
    ++takes;
    return 0;
  }
  void locked(const std::function<void()>& f) override { f(); }

  std::vector<std::chrono::microseconds> timeouts;
  std::vector<int64_t> thresholds;
  int takes = 0;

 private:
  int left_;
};

}  // namespace

TEST_CASE("the communication thread waits only for what its place in the order can bring",
          "[cluster][spans]") {
  const DirectSendPlan plan = equal_plan(3, 8, 4);
  LoopbackNetwork net(3);
  NodeFrameSettings settings;
  settings.threshold = 7;
  const auto run = [&](int node) {
    SpanExchange spans(plan, node);
    TileImage shared(plan.bounding[size_t(node)]);
    ScriptedRender render(2);
    double busy = 0;
    exchange_while_rendering(render, net.endpoint(node), spans, shared, settings,
                             [] { return 0.0; }, busy);
    return render;
  };
  // The front node: nothing can arrive, so no timeout; its opaque pixels wake it.
  const ScriptedRender front = run(0);
  CHECK(front.timeouts == std::vector<std::chrono::microseconds>(3, kNoTimeout));
  CHECK(front.thresholds == std::vector<int64_t>(3, 7));
  // A middle node: polls for spans and wakes on its opaque pixels.
  const ScriptedRender middle = run(1);
  CHECK(middle.timeouts == std::vector<std::chrono::microseconds>(3, settings.poll));
  CHECK(middle.thresholds == std::vector<int64_t>(3, 7));
  CHECK(middle.takes == 3);
  // The back node has no one to tell: opaque pixels never wake it, and it does not count them.
  const ScriptedRender back = run(2);
  CHECK(back.timeouts == std::vector<std::chrono::microseconds>(3, settings.poll));
  CHECK(back.thresholds == std::vector<int64_t>(3, std::numeric_limits<int64_t>::max()));
  CHECK(back.takes == 0);
}

TEST_CASE("nodes on threaded loopback ranks render and exchange spans concurrently and give "
          "the frame without occlusion",
          "[cluster][spans][threads]") {
  const Scene s = dense_scene();
  const FrameContext ctx = s.renderer->context(s.camera);
  REQUIRE(ctx.params.skip_opaque);
  for (const int n : {1, 3, 5}) {
    const NodeFramesCase c = node_frames_case(s, ctx, n);  // the same with or without LZO
    for (const bool lzo : {false, true}) {
      for (const bool occlusion : {false, true}) {
        INFO(n << " nodes, lzo " << lzo << ", occlusion " << occlusion);
        LoopbackNetwork net(n, LoopbackNetwork::Mode::Threaded);
        NodeFrameSettings settings = threaded_frame_settings(occlusion);
        settings.direct_send.encoding = lzo ? FragmentEncoding::Lzo : FragmentEncoding::Raw;
        const std::vector<NodeFrameResult> results =
            run_node_frames(net, ctx, c.plan, c.bricks, settings);
        // Bit-exact whatever the spans' timing: spans only cover pixels already opaque in
        // front, composited under T = 0.
        CHECK(results[0].frame->data == c.plain.frame.data);
        uint64_t sent = 0, applied = 0;
        for (int r = 0; r < n; ++r) {
          CHECK(same_bits(results[size_t(r)].tile, c.plain.tiles[size_t(r)]));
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
