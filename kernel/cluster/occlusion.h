// Cross-node occlusion (docs/design.md, "Cluster semantics"): a node finds the pixels of its shared
// buffer that became exactly opaque (T == 0, produced by opacity snapping) and tells the nodes
// behind it as horizontal spans; a receiver writes T = 0 into those pixels so its render threads
// skip them (RenderParams::skip_opaque).
//
// Why the image does not change: a pixel opaque in a node's buffer stays opaque at the tile owner
// (T is only ever multiplied), so whatever a node behind holds there is multiplied by T = 0
// exactly when composited (T_dst * C_src == 0, T_dst * T_src == 0). Writing T = 0 early in the
// node behind therefore changes its rendering work but not the composited frame, bit for bit.
//
// Dark spans (level of detail, docs/numerics.md "Level of detail"): with render@lod on, a node
// also reports the pixels whose transmittance fell to the level's bound (0 < T <= bound); a
// receiver flags them (PixelFlags) instead of writing T, and its rays there march coarse from
// their start. Its image changes within the level's bound, as a pixel's transmittance in front
// of a receiver is at most that of any one node in front.
//
// Wire format of a span list: 12 bytes per span (row y, first x, length; little-endian int32),
// no header (the transport knows the sender and the size); a dark span has its length negated.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "kernel/render/image.h"

namespace sortlast {

// A horizontal run of pixels [x, x + length) on row y, frame coordinates; length >= 1.
struct Span {
  int32_t y = 0, x = 0, length = 0;
  bool operator==(const Span&) const = default;
};

inline constexpr size_t kSpanBytes = 12;

// Finds newly opaque pixels of a node's shared buffer inside its bounding rect. Keeps a mask of
// the pixels already reported (or already known from spans received), so every opaque pixel is
// reported once. The mask covers `known`, a rect holding the bounding rect: a node that relays
// spans (kernel/cluster/span_exchange.h) also remembers the pixels it forwarded outside its own
// rect (one byte per pixel of `known`). Not thread-safe; scan() may run while render threads
// write the buffer (T is read with relaxed atomic loads, as the render threads write it).
class OcclusionTracker {
 public:
  explicit OcclusionTracker(const Rect& bounding) : OcclusionTracker(bounding, bounding) {}
  // `dark_t` >= 0: a tracker of dark pixels (0 < T <= dark_t) instead of opaque ones.
  OcclusionTracker(const Rect& bounding, const Rect& known, float dark_t = -1.0f);

  const Rect& rect() const { return rect_; }
  const Rect& known_rect() const { return known_; }
  // Pixels with T == 0 (a dark tracker: 0 < T <= dark_t) not reported before, as maximal
  // horizontal runs of such pixels, row by row, left to right; marks them reported.
  std::vector<Span> scan(const TileImage& shared);
  // The same, reading only the marked columns of the rows in `rows`: where pixels became opaque
  // since the last scan (RenderProgress::take_new_opaque), so a scan costs those pixels, not the
  // whole rect. Opaque pixels outside the marks are left for a later scan that covers them.
  std::vector<Span> scan(const TileImage& shared, const RowMask& rows);
  // Marks pixels as reported without scanning (e.g. spans this node received from a node in
  // front: that node already told every node behind, so forwarding them would only cost bytes).
  void mark_known(const std::vector<Span>& spans);
  // The parts of `spans` inside the known rect that were not known, marked known now (what a
  // relay has not passed on yet); parts outside the known rect are dropped. Order kept.
  std::vector<Span> take_unknown(const std::vector<Span>& spans);

  int64_t scans() const { return scans_; }
  int64_t pixels_scanned() const { return pixels_scanned_; }  // cost of scan(): pixels read
  int64_t spans_found() const { return spans_found_; }
  int64_t span_pixels_found() const { return span_pixels_found_; }

 private:
  Rect rect_, known_;
  float dark_t_;
  // Row y's columns [x0, x1), inside rect_.
  void scan_row(const TileImage& shared, int y, int x0, int x1, std::vector<Span>& out);
  uint8_t* mask(int x, int y) {
    return &reported_[size_t(y - known_.y0) * size_t(known_.width()) + size_t(x - known_.x0)];
  }

  std::vector<uint8_t> reported_;  // over known_, row by row
  int64_t scans_ = 0, pixels_scanned_ = 0, spans_found_ = 0, span_pixels_found_ = 0;
};

// Writes T = 0 into the span pixels of `image` (colour untouched), with relaxed atomic stores:
// render threads read T concurrently. Spans are clipped to the image. Returns pixels written.
// Call it under the node's blend lock when threads may be blending (blend_into_shared reads and
// rewrites T): a store between that read and write would be lost, which costs work, never image.
int64_t apply_spans(TileImage& image, const std::vector<Span>& spans);
// Sets the flags of the span pixels (clipped to the flags' rect); returns those newly set.
int64_t apply_dark_spans(PixelFlags& dark, const std::vector<Span>& spans);

// The spans clipped to a receiver's bounding rect (only those pixels are sent); empty spans
// dropped, order kept.
std::vector<Span> spans_for(const std::vector<Span>& spans, const Rect& receiver);

int64_t span_pixels(const std::vector<Span>& spans);
inline size_t span_bytes(const std::vector<Span>& spans) { return spans.size() * kSpanBytes; }

// `dark` after `spans`, each with its length negated.
std::vector<std::byte> encode_spans(const std::vector<Span>& spans,
                                    const std::vector<Span>& dark = {});
// InternalError if the size is not a multiple of 12, a span is malformed, or it holds dark spans.
std::vector<Span> decode_spans(std::span<const std::byte> bytes);
struct SpanLists {
  std::vector<Span> opaque, dark;
};
// Both kinds (InternalError as decode_spans, but for dark spans).
SpanLists decode_span_lists(std::span<const std::byte> bytes);

}  // namespace sortlast
