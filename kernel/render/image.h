// Images. Working buffers hold premultiplied colour and transmittance T = 1 - alpha
// (docs/numerics.md, "Images": carrying T keeps "under" exact near alpha = 1; T == 0 exactly marks
// an opaque pixel).
//
// FloatImage: a full frame (or a node's shared buffer); TileImage: a rectangle of a frame
// (a brick's private buffer, a direct-send fragment). Both own their pixels; row 0 is the top.
// Output: EXR with 32-bit float R, G, B, A (alpha = 1 - T, colour premultiplied) and 8-bit
// RGB(A) PNG from the single quantization round(clamp(c, 0, 1) * 255). Writers go through a
// temporary file renamed into place, so a failed write never leaves a partial file.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include "kernel/render/geometry.h"

namespace sortlast {

struct RgbT {
  float r = 0, g = 0, b = 0;  // premultiplied colour
  float t = 1;                // transmittance, 1 - alpha
};

class TileImage {
 public:
  TileImage() = default;
  explicit TileImage(const Rect& rect) : rect_(rect), pixels_(size_t(rect.area())) {}

  const Rect& rect() const { return rect_; }
  int width() const { return rect_.width(); }
  int height() const { return rect_.height(); }
  // Frame coordinates (x, y) must lie inside rect().
  RgbT& at(int x, int y) { return pixels_[size_t(y - rect_.y0) * width() + (x - rect_.x0)]; }
  const RgbT& at(int x, int y) const {
    return pixels_[size_t(y - rect_.y0) * width() + (x - rect_.x0)];
  }
  RgbT* row(int y) { return &pixels_[size_t(y - rect_.y0) * width()]; }
  const RgbT* row(int y) const { return &pixels_[size_t(y - rect_.y0) * width()]; }
  std::vector<RgbT>& pixels() { return pixels_; }
  const std::vector<RgbT>& pixels() const { return pixels_; }

 private:
  Rect rect_;
  std::vector<RgbT> pixels_;
};

// A whole frame: the tile covering [0, width) x [0, height).
class FloatImage : public TileImage {
 public:
  FloatImage() = default;
  FloatImage(int width, int height) : TileImage(Rect{0, 0, width, height}) {}

  Rect bounds() const { return rect(); }
  TileImage& as_tile() { return *this; }
  const TileImage& as_tile() const { return *this; }
};

// The pixels of a node's shared buffer where pixels became opaque since the communication
// thread last scanned it (kernel/cluster/occlusion.h), kept per row [y0, y1) of a frame as the
// one column interval [lo, hi) (frame x) that covers them, so that a scan reads those columns of
// those rows, not the whole buffer. Marks outside [y0, y1) are clipped. Not thread-safe.
class RowMask {
 public:
  RowMask() = default;
  RowMask(int y0, int y1) : y0_(y0), extents_(size_t(y1 > y0 ? y1 - y0 : 0), kUnmarked) {}

  // Adds every column of rows [a, b) (clipped).
  void mark(int a, int b);
  // Adds the columns [r.x0, r.x1) of rows [r.y0, r.y1) (clipped); nothing if r is empty.
  void mark(const Rect& r);
  void merge(const RowMask& other);
  bool test(int y) const { return extent(y).first < extent(y).second; }
  // Row y's marked columns [first, second): empty (first >= second) if the row is unmarked;
  // {INT_MIN, INT_MAX} for a row marked whole.
  std::pair<int, int> extent(int y) const {
    if (y < y0_ || y >= y0_ + int(extents_.size())) return kUnmarked;
    return extents_[size_t(y - y0_)];
  }
  int count() const { return count_; }  // marked rows
  void clear();

 private:
  static constexpr std::pair<int, int> kUnmarked{0, 0};
  void widen(int y, int lo, int hi);

  int y0_ = 0;
  std::vector<std::pair<int, int>> extents_;
  int count_ = 0;
};

// One flag per pixel of a rect: a node's pixels that other nodes in front have reported dark
// (transmittance at or below the level-of-detail bound; kernel/cluster/occlusion.h). The
// communication thread sets flags while render threads read them, both with relaxed atomics:
// a flag read late only costs a ray its coarse step, never the image its bound.
class PixelFlags {
 public:
  PixelFlags() = default;
  explicit PixelFlags(const Rect& rect) : rect_(rect), flags_(size_t(rect.area()), 0) {}

  const Rect& rect() const { return rect_; }
  // False outside the rect.
  bool test(int x, int y) const {
    if (!rect_.contains(x, y)) return false;
    return std::atomic_ref<uint8_t>(const_cast<uint8_t&>(flags_[index(x, y)]))
               .load(std::memory_order_relaxed) != 0;
  }
  // Sets the flags of row y's columns [x0, x1), clipped to the rect; returns how many it set
  // that were clear.
  int64_t set(int y, int x0, int x1);

 private:
  size_t index(int x, int y) const {
    return size_t(y - rect_.y0) * size_t(rect_.width()) + size_t(x - rect_.x0);
  }
  Rect rect_;
  std::vector<uint8_t> flags_;
};

// 8-bit image, interleaved, `channels` 3 (RGB) or 4 (RGBA).
struct Image8 {
  int width = 0, height = 0, channels = 3;
  std::vector<uint8_t> data;
};

// round(clamp(c, 0, 1) * 255), halves away from zero; 0 for NaN. The one quantization of a
// frame, and of 8-bit fragments and tiles: inline, without a branch or a libm call, since it
// runs four times a pixel (measured on random values, 1024x768x4 of them: 19-24 ms with
// branches and std::lround, 8.8 ms so). For c in [0, 1], c * 255 is exact in double (24 + 8
// significant bits) and so is adding 0.5, so truncating that is lround of the true product
// (tests/cpp/render/test_image.cpp compares the two).
inline uint8_t quantize(float c) {
  float x = c > 0.0f ? c : 0.0f;  // NaN compares false: 0
  x = x < 1.0f ? x : 1.0f;
  return static_cast<uint8_t>(static_cast<int>(double(x) * 255.0 + 0.5));
}
Image8 quantize_rgb(const FloatImage& image);

void write_exr(const FloatImage& image, const std::string& path);
void write_png(const Image8& image, const std::string& path);
// Readers, for tests and comparisons. Throw UserError naming the file on failure.
FloatImage read_exr(const std::string& path);
Image8 read_png(const std::string& path);

// Max |a - b| over premultiplied colour and alpha; images must have equal size.
double max_abs_difference(const FloatImage& a, const FloatImage& b);
int max_abs_difference(const Image8& a, const Image8& b);

}  // namespace sortlast
