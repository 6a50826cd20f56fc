#include "kernel/cluster/occlusion.h"

#include <algorithm>
#include <atomic>
#include <bit>
#include <cstring>

#include "kernel/util/error.h"

namespace sortlast {

static_assert(std::endian::native == std::endian::little, "wire format assumes little endian");
static_assert(sizeof(Span) == kSpanBytes, "Span must be three packed int32");

OcclusionTracker::OcclusionTracker(const Rect& bounding, const Rect& known, float dark_t)
    : rect_(bounding), known_(known), dark_t_(dark_t), reported_(size_t(known.area()), 0) {
  SL_CHECK(known.intersect(bounding) == bounding);
}

std::vector<Span> OcclusionTracker::scan(const TileImage& shared) {
  RowMask all(rect_.y0, rect_.y1);
  all.mark(rect_.y0, rect_.y1);
  return scan(shared, all);
}

std::vector<Span> OcclusionTracker::scan(const TileImage& shared, const RowMask& rows) {
  SL_CHECK(shared.rect().intersect(rect_) == rect_);
  std::vector<Span> out;
  ++scans_;
  for (int y = rect_.y0; y < rect_.y1; ++y) {
    const auto [lo, hi] = rows.extent(y);
    const int x0 = std::max(lo, rect_.x0), x1 = std::min(hi, rect_.x1);
    if (x0 < x1) scan_row(shared, y, x0, x1, out);
  }
  spans_found_ += int64_t(out.size());
  return out;
}

void OcclusionTracker::scan_row(const TileImage& shared, int y, int x0, int x1,
                                std::vector<Span>& out) {
  const int w = x1 - x0;
  pixels_scanned_ += w;
  const RgbT* row = &shared.at(x0, y);
  uint8_t* reported = mask(x0, y);
  int run = -1;  // start of the current run (index in the row), -1 if none
  for (int i = 0; i <= w; ++i) {
    bool fresh = false;
    if (i < w && !reported[i]) {
      // Render threads store T with relaxed atomics; read it the same way.
      const float t =
          std::atomic_ref<float>(const_cast<float&>(row[i].t)).load(std::memory_order_relaxed);
      fresh = dark_t_ < 0 ? t == 0.0f : t > 0.0f && t <= dark_t_;
    }
    if (fresh) {
      reported[i] = 1;
      if (run < 0) run = i;
    } else if (run >= 0) {
      out.push_back({y, x0 + run, i - run});
      span_pixels_found_ += i - run;
      run = -1;
    }
  }
}

void OcclusionTracker::mark_known(const std::vector<Span>& spans) {
  for (const Span& s : spans_for(spans, known_))
    std::memset(mask(s.x, s.y), 1, size_t(s.length));
}

std::vector<Span> OcclusionTracker::take_unknown(const std::vector<Span>& spans) {
  std::vector<Span> out;
  for (const Span& s : spans_for(spans, known_)) {
    uint8_t* m = mask(s.x, s.y);
    int run = -1;  // start of the current run of unknown pixels, -1 if none
    for (int i = 0; i <= s.length; ++i) {
      if (i < s.length && !m[i]) {
        m[i] = 1;
        if (run < 0) run = i;
      } else if (run >= 0) {
        out.push_back({s.y, s.x + run, i - run});
        run = -1;
      }
    }
  }
  return out;
}

int64_t apply_spans(TileImage& image, const std::vector<Span>& spans) {
  int64_t written = 0;
  for (const Span& s : spans_for(spans, image.rect())) {
    RgbT* p = &image.at(s.x, s.y);
    for (int i = 0; i < s.length; ++i)
      std::atomic_ref<float>(p[i].t).store(0.0f, std::memory_order_relaxed);
    written += s.length;
  }
  return written;
}

int64_t apply_dark_spans(PixelFlags& dark, const std::vector<Span>& spans) {
  int64_t fresh = 0;
  for (const Span& s : spans) fresh += dark.set(s.y, s.x, s.x + s.length);
  return fresh;
}

std::vector<Span> spans_for(const std::vector<Span>& spans, const Rect& receiver) {
  std::vector<Span> out;
  for (const Span& s : spans) {
    if (s.y < receiver.y0 || s.y >= receiver.y1) continue;
    const int32_t x0 = std::max(s.x, int32_t(receiver.x0));
    const int32_t x1 = std::min(s.x + s.length, int32_t(receiver.x1));
    if (x1 > x0) out.push_back({s.y, x0, x1 - x0});
  }
  return out;
}

int64_t span_pixels(const std::vector<Span>& spans) {
  int64_t n = 0;
  for (const Span& s : spans) n += s.length;
  return n;
}

std::vector<std::byte> encode_spans(const std::vector<Span>& spans,
                                    const std::vector<Span>& dark) {
  std::vector<Span> all(spans);
  for (const Span& s : dark) all.push_back({s.y, s.x, -s.length});
  std::vector<std::byte> out(span_bytes(all));
  if (!all.empty()) std::memcpy(out.data(), all.data(), out.size());
  return out;
}

SpanLists decode_span_lists(std::span<const std::byte> bytes) {
  SL_CHECK_EQ(bytes.size() % kSpanBytes, size_t(0));
  std::vector<Span> all(bytes.size() / kSpanBytes);
  if (!all.empty()) std::memcpy(all.data(), bytes.data(), bytes.size());
  SpanLists out;
  for (const Span& s : all) {
    SL_CHECK_NE(s.length, 0);
    if (s.length > 0)
      out.opaque.push_back(s);
    else
      out.dark.push_back({s.y, s.x, -s.length});
  }
  return out;
}

std::vector<Span> decode_spans(std::span<const std::byte> bytes) {
  SpanLists lists = decode_span_lists(bytes);
  SL_CHECK(lists.dark.empty());
  return std::move(lists.opaque);
}

}  // namespace sortlast
