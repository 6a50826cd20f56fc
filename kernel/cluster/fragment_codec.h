// Wire encodings of the direct-send payloads (docs/design.md, "Cluster semantics"). The simulator
// charges the real encoded sizes returned here.
//
// Fragment (node -> tile owner): a 36-byte header (magic "SLF1", encoding, sender node, sender
// visibility rank, rect x0 y0 x1 y1, payload bytes; all little-endian 32-bit) then the pixels of
// the rect, row by row, 16 bytes each: r, g, b (premultiplied) and T, as 32-bit floats.
// The fourth channel is the transmittance T itself, not alpha = 1 - T: 1 - (1 - T) != T in float
// for T < 0.5 (e.g. T = 1e-10 would come back as 0), and the owner's compositing must see the
// very values the sender rendered. Decoding is therefore bit-exact for both encodings.
// With PixelFormat::Rgba8 (the 8-bit transport most sort-last systems use, for comparison) the
// pixels travel as 4 bytes each instead: quantize() of r, g, b and of alpha = 1 - T; the owner
// decodes r = q / 255 and T = 1 - a / 255, so each sending node adds one quantization.
//   Raw: the 16 B/pixel (or 4 B/pixel) payload as is.
//   Lzo: the same bytes compressed by LZO1X-1 (liblzo2). When LZO does not make them smaller,
//        the raw bytes are sent instead and the header says Raw, as a real implementation would;
//        encoded_encoding() tells which one went on the wire.
//   Rle: IceT-style sparse run-length: the packed pixels as runs, each a pair of 32-bit counts
//        (inactive pixels, active pixels) followed by the active pixels' bytes, until the rect is
//        covered. An inactive pixel is the empty one (colour 0, T = 1: packed, its bytes), so
//        decoding is as exact as Raw. Falls back to Raw when it does not make the bytes smaller.
//
// RGB tile (tile owner -> master): a 24-byte header (magic "SLT1", owner node, rect) then the tile
// quantized to 8-bit RGB, 3 bytes per pixel, alpha dropped.
//
// Malformed input to the decoders is a programmer error (InternalError): the bytes only ever come
// from the encoders, through a transport.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "kernel/render/image.h"

namespace sortlast {

// A part of a node's shared buffer sent to a tile owner.
struct Fragment {
  int sender = 0;   // node id
  int rank = 0;     // sender's position in node visibility order (0 = front)
  TileImage image;  // frame coordinates; rect = sender's bounding rect intersected with the tile
};

// A composited tile quantized to 8-bit RGB.
struct RgbTile {
  int owner = 0;              // node id of the tile owner
  Rect rect;                  // frame coordinates
  std::vector<uint8_t> rgb;   // rect.area() * 3, row by row
};

enum class FragmentEncoding : uint8_t { Raw = 0, Lzo = 1, Rle = 2 };
const char* to_string(FragmentEncoding e);
// How a fragment's pixels travel: float32 r, g, b, T (exact) or 8-bit r, g, b, alpha.
enum class PixelFormat : uint8_t { Float32 = 0, Rgba8 = 1 };
const char* to_string(PixelFormat f);

inline constexpr size_t kFragmentHeaderBytes = 36;
inline constexpr size_t kRawBytesPerPixel = 16;  // r, g, b, T as float32
inline constexpr size_t kRgba8BytesPerPixel = 4;  // r, g, b, alpha as 8-bit
inline constexpr size_t kRgbTileHeaderBytes = 24;
inline constexpr size_t kRgbBytesPerPixel = 3;

inline size_t bytes_per_pixel(PixelFormat f) {
  return f == PixelFormat::Float32 ? kRawBytesPerPixel : kRgba8BytesPerPixel;
}
// Encoded size of a Raw fragment of `rect`, header included.
inline size_t raw_fragment_bytes(const Rect& rect, PixelFormat f = PixelFormat::Float32) {
  return kFragmentHeaderBytes + size_t(rect.area()) * bytes_per_pixel(f);
}
inline size_t rgb_tile_bytes(const Rect& rect) {
  return kRgbTileHeaderBytes + size_t(rect.area()) * kRgbBytesPerPixel;
}

// Thread-safe (LZO work memory is per call).
std::vector<std::byte> encode_fragment(const Fragment& fragment, FragmentEncoding encoding,
                                       PixelFormat format = PixelFormat::Float32);
// The same bytes for the pixels of `rect` (inside image.rect()) of `image` sent by `sender` at
// visibility `rank`, read in place: a node sends parts of its shared buffer without copying
// each into a Fragment first.
std::vector<std::byte> encode_fragment_of(const TileImage& image, const Rect& rect, int sender,
                                          int rank, FragmentEncoding encoding,
                                          PixelFormat format = PixelFormat::Float32);
Fragment decode_fragment(std::span<const std::byte> bytes);
// An encoded fragment's header, checked as decode_fragment checks it (the payload's size too).
struct FragmentHeader {
  FragmentEncoding encoding = FragmentEncoding::Raw;  // as sent (Raw when LZO did not pay)
  PixelFormat format = PixelFormat::Float32;
  int sender = 0, rank = 0;
  Rect rect;
  // Raw float32: the payload is the pixels as they are, RgbT by RgbT.
  bool raw_float() const {
    return encoding == FragmentEncoding::Raw && format == PixelFormat::Float32;
  }
};
FragmentHeader read_fragment_header(std::span<const std::byte> bytes);
// What the header of an encoded fragment says was sent (Raw when LZO did not pay).
FragmentEncoding encoded_encoding(std::span<const std::byte> bytes);
PixelFormat encoded_pixel_format(std::span<const std::byte> bytes);

// LZO1X-1 on arbitrary bytes, and back (the decompressed size must be known). Exposed for the
// calibration of compression costs.
std::vector<std::byte> lzo_compress(std::span<const std::byte> data);
std::vector<std::byte> lzo_decompress(std::span<const std::byte> data, size_t decompressed_size);

RgbTile quantize_tile(int owner, const TileImage& tile);  // quantize() per channel, T dropped
std::vector<std::byte> encode_rgb_tile(const RgbTile& tile);
RgbTile decode_rgb_tile(std::span<const std::byte> bytes);
// encode_rgb_tile(quantize_tile(owner, tile)), quantized straight into the message.
std::vector<std::byte> encode_quantized_tile(int owner, const TileImage& tile);
// An encoded RGB tile read in place: its pixels are those of `bytes`, which must outlive it.
struct RgbTileView {
  int owner = 0;
  Rect rect;
  std::span<const uint8_t> rgb;  // rect.area() * 3, row by row
};
RgbTileView view_rgb_tile(std::span<const std::byte> bytes);

}  // namespace sortlast
