// The wire encodings of direct send: raw and LZO fragments, float and 8-bit pixels, tiles.
#include <catch2/catch.hpp>

#include <cstring>
#include <random>

#include "kernel/cluster/fragment_codec.h"
#include "tests/cpp/cluster/cluster_support.h"

using namespace sortlast;
using namespace sortlast::test;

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

TEST_CASE("sparse run-length fragments round-trip bit-exactly and fall back to raw when dense",
          "[cluster][codec][rle]") {
  const Rect rect{3, 4, 43, 34};
  Fragment f;
  f.sender = 1;
  f.rank = 0;
  f.image = TileImage(rect);
  // Runs of empty and non-empty pixels, the first and last pixel non-empty (runs at both ends).
  for (int i = 0; i < rect.area(); ++i)
    if (i % 97 < 13 || i == 0 || i + 1 == rect.area()) {
      RgbT& p = f.image.pixels()[size_t(i)];
      p.t = i % 5 == 0 ? 1e-40f : 0.25f;
      p.r = 0.5f * (1 - p.t);
      p.g = float(i % 7) / 7.0f;
    }
  for (PixelFormat format : {PixelFormat::Float32, PixelFormat::Rgba8}) {
    INFO(to_string(format));
    const std::vector<std::byte> raw = encode_fragment(f, FragmentEncoding::Raw, format);
    const std::vector<std::byte> rle = encode_fragment(f, FragmentEncoding::Rle, format);
    CHECK(encoded_encoding(rle) == FragmentEncoding::Rle);
    CHECK(rle.size() < raw.size() / 3);
    const Fragment a = decode_fragment(raw), b = decode_fragment(rle);
    CHECK(b.sender == 1);
    CHECK(b.image.rect() == rect);
    CHECK(std::memcmp(a.image.pixels().data(), b.image.pixels().data(),
                      size_t(rect.area()) * sizeof(RgbT)) == 0);
  }
  // Every pixel non-empty: the runs only add their counts, so the raw bytes go.
  for (RgbT& p : f.image.pixels()) p = RgbT{0.1f, 0.1f, 0.1f, 0.5f};
  const std::vector<std::byte> dense = encode_fragment(f, FragmentEncoding::Rle);
  CHECK(encoded_encoding(dense) == FragmentEncoding::Raw);
  CHECK(dense.size() == raw_fragment_bytes(rect));
  // An empty fragment: header only.
  f.image = TileImage(Rect{});
  CHECK(encode_fragment(f, FragmentEncoding::Rle).size() == kFragmentHeaderBytes);
}

TEST_CASE("a fragment encoded in place from a larger buffer is the extracted fragment's bytes",
          "[cluster][codec]") {
  // A node's shared buffer, not starting at the origin, with empty runs (for Rle) and awkward
  // values; rects at its corners and inside, one of them a single row (1024-node tiles).
  const Rect buffer{7, 5, 71, 49};
  TileImage shared(buffer);
  for (int y = buffer.y0; y < buffer.y1; ++y)
    for (int x = buffer.x0; x < buffer.x1; ++x) {
      if ((x + 3 * y) % 11 < 4) continue;  // stays empty
      RgbT& p = shared.at(x, y);
      p.t = (x * y) % 7 == 0 ? 1e-40f : float((x + y) % 13) / 13.0f;
      p.r = 0.5f * (1 - p.t) + 1e-7f * float(x);
      p.g = float(y % 5) / 9.0f;
      p.b = 0.25f * (1 - p.t);
    }
  for (const Rect& rect : {buffer, Rect{7, 5, 20, 9}, Rect{30, 48, 71, 49}, Rect{12, 17, 60, 33},
                           Rect{40, 20, 40, 30}}) {
    const Fragment f = extract_fragment(shared, 9, 4, rect);
    for (FragmentEncoding e : {FragmentEncoding::Raw, FragmentEncoding::Lzo, FragmentEncoding::Rle})
      for (PixelFormat format : {PixelFormat::Float32, PixelFormat::Rgba8}) {
        INFO(rect.x0 << " " << rect.y0 << " " << rect.x1 << " " << rect.y1 << " " << to_string(e)
                     << " " << to_string(format));
        CHECK(encode_fragment_of(shared, rect, 9, 4, e, format) == encode_fragment(f, e, format));
      }
  }
  CHECK_THROWS_AS(encode_fragment_of(shared, Rect{0, 5, 20, 9}, 9, 4, FragmentEncoding::Raw),
                  InternalError);  // outside the buffer
}

TEST_CASE("an rgb tile quantized into its message and read in place", "[cluster][codec]") {
  const Rect rect{0, 13, 37, 15};
  TileImage tile(rect);
  for (size_t i = 0; i < tile.pixels().size(); ++i)
    tile.pixels()[i] = RgbT{float(i % 17) / 16.0f, 0.3f, float(i % 5) / 4.0f, 0.5f};
  const std::vector<std::byte> enc = encode_quantized_tile(6, tile);
  CHECK(enc == encode_rgb_tile(quantize_tile(6, tile)));
  const RgbTileView view = view_rgb_tile(enc);
  CHECK(view.owner == 6);
  CHECK(view.rect == rect);
  const std::vector<uint8_t> rgb(view.rgb.begin(), view.rgb.end());
  CHECK(rgb == quantize_tile(6, tile).rgb);
  CHECK(view.rgb.data() == reinterpret_cast<const uint8_t*>(enc.data() + kRgbTileHeaderBytes));
}
