#include "kernel/cluster/fragment_codec.h"

#include <lzo/lzo1x.h>

#include <bit>
#include <cstring>
#include <memory>
#include <mutex>

#include "kernel/util/error.h"

namespace sortlast {

// Pixels go on the wire by memcpy of RgbT rows: that is the documented little-endian float
// layout only on little-endian hosts with an unpadded RgbT.
static_assert(std::endian::native == std::endian::little, "wire format assumes little endian");
static_assert(sizeof(RgbT) == kRawBytesPerPixel, "RgbT must be four packed floats");

namespace {

constexpr uint32_t kFragmentMagic = 0x31464c53;  // "SLF1" read as little-endian bytes
constexpr uint32_t kTileMagic = 0x31544c53;      // "SLT1"

void put_u32(std::byte*& out, uint32_t v) {
  std::memcpy(out, &v, 4);
  out += 4;
}
void put_i32(std::byte*& out, int32_t v) { put_u32(out, uint32_t(v)); }

uint32_t get_u32(const std::byte*& in) {
  uint32_t v;
  std::memcpy(&v, in, 4);
  in += 4;
  return v;
}
int32_t get_i32(const std::byte*& in) { return int32_t(get_u32(in)); }

void put_rect(std::byte*& out, const Rect& r) {
  put_i32(out, r.x0);
  put_i32(out, r.y0);
  put_i32(out, r.x1);
  put_i32(out, r.y1);
}

Rect get_rect(const std::byte*& in) {
  Rect r;
  r.x0 = get_i32(in);
  r.y0 = get_i32(in);
  r.x1 = get_i32(in);
  r.y1 = get_i32(in);
  SL_CHECK(r.x0 <= r.x1 && r.y0 <= r.y1);
  return r;
}

void ensure_lzo() {
  static std::once_flag once;
  std::call_once(once, [] { SL_CHECK_EQ(lzo_init(), LZO_E_OK); });
}

}  // namespace

const char* to_string(FragmentEncoding e) {
  switch (e) {
    case FragmentEncoding::Raw:
      return "raw";
    case FragmentEncoding::Lzo:
      return "lzo";
    case FragmentEncoding::Rle:
      return "rle";
  }
  return "?";
}

const char* to_string(PixelFormat f) {
  switch (f) {
    case PixelFormat::Float32:
      return "float32";
    case PixelFormat::Rgba8:
      return "rgba8";
  }
  return "?";
}

std::vector<std::byte> lzo_compress(std::span<const std::byte> data) {
  ensure_lzo();
  // Worst case of LZO1X for incompressible input (lzo's own documentation).
  std::vector<std::byte> out(data.size() + data.size() / 16 + 64 + 3);
  // Work memory (128 KiB) per thread rather than per call, and not cleared (LZO does not need
  // it cleared): reallocating and zeroing it for each of hundreds of small fragments would cost
  // more than compressing them. A call never yields mid-way, so actors sharing a thread (SimGrid
  // contexts) cannot interleave on it.
  thread_local std::unique_ptr<std::byte[]> work =
      std::make_unique_for_overwrite<std::byte[]>(LZO1X_1_MEM_COMPRESS);
  lzo_uint out_len = out.size();
  const int rc = lzo1x_1_compress(reinterpret_cast<const unsigned char*>(data.data()), data.size(),
                                  reinterpret_cast<unsigned char*>(out.data()), &out_len,
                                  work.get());
  SL_CHECK_EQ(rc, LZO_E_OK);
  out.resize(out_len);
  return out;
}

namespace {

// Decompresses into exactly `out` (its size is the expected decompressed size).
void lzo_decompress_into(std::span<const std::byte> data, std::span<std::byte> out) {
  ensure_lzo();
  lzo_uint out_len = out.size();
  const int rc = lzo1x_decompress_safe(reinterpret_cast<const unsigned char*>(data.data()),
                                       data.size(), reinterpret_cast<unsigned char*>(out.data()),
                                       &out_len, nullptr);
  SL_CHECK_EQ(rc, LZO_E_OK);
  SL_CHECK_EQ(size_t(out_len), out.size());
}

}  // namespace

std::vector<std::byte> lzo_decompress(std::span<const std::byte> data, size_t decompressed_size) {
  std::vector<std::byte> out(decompressed_size);
  lzo_decompress_into(data, out);
  return out;
}

namespace {

// The header's second word: the encoding in the low byte, the pixel format in the next.
uint32_t format_word(FragmentEncoding e, PixelFormat f) { return uint32_t(e) | uint32_t(f) << 8; }

void check_format_word(uint32_t w) {
  SL_CHECK_LE(w & 0xffu, 2u);
  SL_CHECK_LE(w >> 8, 1u);
}

// Writes the pixels of `rect` (inside image.rect()) as they travel in `format`
// (bytes_per_pixel(format) each), row by row, to `out`, which holds them.
void pack_pixels_into(const TileImage& image, const Rect& rect, PixelFormat format,
                      std::byte* out) {
  if (rect.empty()) return;
  const size_t width = size_t(rect.width());
  for (int y = rect.y0; y < rect.y1; ++y) {
    const RgbT* row = &image.at(rect.x0, y);
    if (format == PixelFormat::Float32) {
      std::memcpy(out, row, width * sizeof(RgbT));
      out += width * sizeof(RgbT);
      continue;
    }
    for (size_t x = 0; x < width; ++x) {
      *out++ = std::byte(quantize(row[x].r));
      *out++ = std::byte(quantize(row[x].g));
      *out++ = std::byte(quantize(row[x].b));
      *out++ = std::byte(quantize(1.0f - row[x].t));
    }
  }
}

std::vector<std::byte> pack_pixels(const TileImage& image, PixelFormat format) {
  std::vector<std::byte> out(image.pixels().size() * bytes_per_pixel(format));
  if (!out.empty()) pack_pixels_into(image, image.rect(), format, out.data());
  return out;
}

void unpack_pixels(std::span<const std::byte> packed, PixelFormat format, TileImage& image) {
  std::span<RgbT> pixels = image.pixels();
  SL_CHECK_EQ(packed.size(), pixels.size() * bytes_per_pixel(format));
  if (format == PixelFormat::Float32) {
    if (!packed.empty()) std::memcpy(pixels.data(), packed.data(), packed.size());
    return;
  }
  const std::byte* src = packed.data();
  for (RgbT& px : pixels) {
    px.r = float(uint8_t(*src++)) / 255.0f;
    px.g = float(uint8_t(*src++)) / 255.0f;
    px.b = float(uint8_t(*src++)) / 255.0f;
    px.t = 1.0f - float(uint8_t(*src++)) / 255.0f;
  }
}

// The empty pixel (colour 0, T = 1) as it travels in `format`.
std::vector<std::byte> empty_packed_pixel(PixelFormat format) {
  TileImage empty(Rect{0, 0, 1, 1});
  return pack_pixels(empty, format);
}

// Sparse run-length encoding of packed pixels (fragment_codec.h, Rle).
std::vector<std::byte> rle_encode(std::span<const std::byte> packed, PixelFormat format) {
  const size_t bpp = bytes_per_pixel(format);
  const std::vector<std::byte> empty = empty_packed_pixel(format);
  const size_t n = packed.size() / bpp;
  auto inactive = [&](size_t i) {
    return std::memcmp(packed.data() + i * bpp, empty.data(), bpp) == 0;
  };
  std::vector<std::byte> out;
  size_t i = 0;
  while (i < n) {
    const size_t run_start = i;
    while (i < n && inactive(i)) ++i;
    const size_t active_start = i;
    while (i < n && !inactive(i)) ++i;
    const size_t at = out.size();
    out.resize(at + 8 + (i - active_start) * bpp);
    std::byte* p = out.data() + at;
    put_u32(p, uint32_t(active_start - run_start));
    put_u32(p, uint32_t(i - active_start));
    if (i > active_start)
      std::memcpy(p, packed.data() + active_start * bpp, (i - active_start) * bpp);
  }
  return out;
}

std::vector<std::byte> rle_decode(std::span<const std::byte> data, PixelFormat format,
                                  size_t pixels) {
  const size_t bpp = bytes_per_pixel(format);
  const std::vector<std::byte> empty = empty_packed_pixel(format);
  std::vector<std::byte> out(pixels * bpp);
  const std::byte* in = data.data();
  const std::byte* end = data.data() + data.size();
  size_t i = 0;
  while (in < end) {
    SL_CHECK_LE(size_t(end - in), data.size());
    SL_CHECK_GE(size_t(end - in), 8u);
    const size_t skip = get_u32(in), active = get_u32(in);
    SL_CHECK_LE(i + skip + active, pixels);
    SL_CHECK_GE(size_t(end - in), active * bpp);
    for (size_t k = 0; k < skip; ++k, ++i) std::memcpy(out.data() + i * bpp, empty.data(), bpp);
    if (active > 0) std::memcpy(out.data() + i * bpp, in, active * bpp);
    in += active * bpp;
    i += active;
  }
  SL_CHECK_EQ(i, pixels);
  return out;
}

}  // namespace

std::vector<std::byte> encode_fragment_of(const TileImage& image, const Rect& rect, int sender,
                                          int rank, FragmentEncoding encoding,
                                          PixelFormat format) {
  SL_CHECK_EQ(image.pixels().size(), size_t(image.rect().area()));
  SL_CHECK(image.rect().intersect(rect) == rect);
  const size_t raw_size = size_t(rect.area()) * bytes_per_pixel(format);
  // Raw pixels go straight from the image into the message; the other encodings need them
  // packed first.
  std::vector<std::byte> raw, packed;
  if (encoding != FragmentEncoding::Raw && raw_size > 0) {
    raw.resize(raw_size);
    pack_pixels_into(image, rect, format, raw.data());
    packed = encoding == FragmentEncoding::Lzo ? lzo_compress(raw) : rle_encode(raw, format);
    if (packed.size() >= raw_size) encoding = FragmentEncoding::Raw;  // it did not pay
  } else {
    encoding = FragmentEncoding::Raw;
  }
  const size_t payload = encoding == FragmentEncoding::Raw ? raw_size : packed.size();

  std::vector<std::byte> out(kFragmentHeaderBytes + payload);
  std::byte* p = out.data();
  put_u32(p, kFragmentMagic);
  put_u32(p, format_word(encoding, format));
  put_i32(p, sender);
  put_i32(p, rank);
  put_rect(p, rect);
  put_u32(p, uint32_t(payload));
  if (payload == 0) return out;  // an empty rect: no pixels
  if (encoding != FragmentEncoding::Raw)
    std::memcpy(p, packed.data(), payload);
  else if (!raw.empty())
    std::memcpy(p, raw.data(), payload);
  else
    pack_pixels_into(image, rect, format, p);
  return out;
}

std::vector<std::byte> encode_fragment(const Fragment& fragment, FragmentEncoding encoding,
                                       PixelFormat format) {
  return encode_fragment_of(fragment.image, fragment.image.rect(), fragment.sender,
                            fragment.rank, encoding, format);
}

FragmentEncoding encoded_encoding(std::span<const std::byte> bytes) {
  SL_CHECK_GE(bytes.size(), kFragmentHeaderBytes);
  const std::byte* p = bytes.data() + 4;
  const uint32_t w = get_u32(p);
  check_format_word(w);
  return FragmentEncoding(w & 0xffu);
}

PixelFormat encoded_pixel_format(std::span<const std::byte> bytes) {
  SL_CHECK_GE(bytes.size(), kFragmentHeaderBytes);
  const std::byte* p = bytes.data() + 4;
  const uint32_t w = get_u32(p);
  check_format_word(w);
  return PixelFormat(w >> 8);
}

FragmentHeader read_fragment_header(std::span<const std::byte> bytes) {
  SL_CHECK_GE(bytes.size(), kFragmentHeaderBytes);
  const std::byte* p = bytes.data();
  SL_CHECK_EQ(get_u32(p), kFragmentMagic);
  const uint32_t w = get_u32(p);
  check_format_word(w);
  FragmentHeader h;
  h.encoding = FragmentEncoding(w & 0xffu);
  h.format = PixelFormat(w >> 8);
  h.sender = get_i32(p);
  h.rank = get_i32(p);
  h.rect = get_rect(p);
  const size_t payload = get_u32(p);
  SL_CHECK_EQ(bytes.size(), kFragmentHeaderBytes + payload);
  if (h.encoding == FragmentEncoding::Raw)
    SL_CHECK_EQ(payload, size_t(h.rect.area()) * bytes_per_pixel(h.format));
  return h;
}

Fragment decode_fragment(std::span<const std::byte> bytes) {
  const FragmentHeader h = read_fragment_header(bytes);
  const auto encoding = h.encoding;
  const auto format = h.format;
  Fragment f;
  f.sender = h.sender;
  f.rank = h.rank;
  f.image = TileImage(h.rect);
  const size_t raw_size = f.image.pixels().size() * bytes_per_pixel(format);
  const auto payload_bytes = bytes.subspan(kFragmentHeaderBytes);
  if (encoding == FragmentEncoding::Raw) {
    unpack_pixels(payload_bytes, format, f.image);
  } else if (encoding == FragmentEncoding::Rle) {
    unpack_pixels(rle_decode(payload_bytes, format, f.image.pixels().size()), format, f.image);
  } else if (format == PixelFormat::Float32) {
    lzo_decompress_into(payload_bytes, std::as_writable_bytes(std::span(f.image.pixels())));
  } else {
    unpack_pixels(lzo_decompress(payload_bytes, raw_size), format, f.image);
  }
  return f;
}

RgbTile quantize_tile(int owner, const TileImage& tile) {
  RgbTile out;
  out.owner = owner;
  out.rect = tile.rect();
  out.rgb.resize(tile.pixels().size() * kRgbBytesPerPixel);
  uint8_t* dst = out.rgb.data();
  for (const RgbT& p : tile.pixels()) {
    *dst++ = quantize(p.r);
    *dst++ = quantize(p.g);
    *dst++ = quantize(p.b);
  }
  return out;
}

namespace {

// The header of an RGB tile of `owner` over `rect`, in `out` (rgb_tile_bytes(rect) bytes);
// returns where its pixels go.
std::byte* put_rgb_tile_header(std::vector<std::byte>& out, int owner, const Rect& rect) {
  std::byte* p = out.data();
  put_u32(p, kTileMagic);
  put_i32(p, owner);
  put_rect(p, rect);
  return p;
}

}  // namespace

std::vector<std::byte> encode_rgb_tile(const RgbTile& tile) {
  SL_CHECK_EQ(tile.rgb.size(), size_t(tile.rect.area()) * kRgbBytesPerPixel);
  std::vector<std::byte> out(rgb_tile_bytes(tile.rect));
  std::byte* p = put_rgb_tile_header(out, tile.owner, tile.rect);
  if (!tile.rgb.empty()) std::memcpy(p, tile.rgb.data(), tile.rgb.size());
  return out;
}

std::vector<std::byte> encode_quantized_tile(int owner, const TileImage& tile) {
  std::vector<std::byte> out(rgb_tile_bytes(tile.rect()));
  std::byte* dst = put_rgb_tile_header(out, owner, tile.rect());
  for (const RgbT& p : tile.pixels()) {
    *dst++ = std::byte(quantize(p.r));
    *dst++ = std::byte(quantize(p.g));
    *dst++ = std::byte(quantize(p.b));
  }
  return out;
}

RgbTileView view_rgb_tile(std::span<const std::byte> bytes) {
  SL_CHECK_GE(bytes.size(), kRgbTileHeaderBytes);
  const std::byte* p = bytes.data();
  SL_CHECK_EQ(get_u32(p), kTileMagic);
  RgbTileView t;
  t.owner = get_i32(p);
  t.rect = get_rect(p);
  SL_CHECK_EQ(bytes.size(), rgb_tile_bytes(t.rect));
  t.rgb = {reinterpret_cast<const uint8_t*>(p), size_t(t.rect.area()) * kRgbBytesPerPixel};
  return t;
}

RgbTile decode_rgb_tile(std::span<const std::byte> bytes) {
  const RgbTileView view = view_rgb_tile(bytes);
  return RgbTile{view.owner, view.rect, {view.rgb.begin(), view.rgb.end()}};
}

}  // namespace sortlast
