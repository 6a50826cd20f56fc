// Image quantization, EXR/PNG writers and readers, and image comparison.

#include <algorithm>
#include <bit>
#include <catch2/catch.hpp>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

// OpenEXR headers are not clean under the project's warning flags; used here only to inspect
// and craft files independently of the code under test.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wconversion"
#pragma GCC diagnostic ignored "-Wshadow"
#include <ImfChannelList.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#include <half.h>
#pragma GCC diagnostic pop

#include "kernel/render/image.h"
#include "kernel/util/error.h"
#include "tests/cpp/test_support.h"

namespace fs = std::filesystem;
using namespace sortlast;
using test::TempDir;

namespace {

std::vector<std::string> directory_entries(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir))
    names.push_back(entry.path().filename().string());
  std::sort(names.begin(), names.end());
  return names;
}

// The message of the UserError `f` throws, or a marker that fails any sensible check.
template <typename F>
std::string user_error_message(F&& f) {
  try {
    f();
  } catch (const UserError& e) {
    return e.what();
  } catch (const std::exception& e) {
    return std::string("<not a UserError: ") + e.what() + ">";
  }
  return "<no exception>";
}

uint32_t bits(float f) { return std::bit_cast<uint32_t>(f); }

// Every bit pattern, NaNs, infinities and denormals included: the EXR path must not touch
// colour values at all.
float random_float_bits(std::mt19937& rng) { return std::bit_cast<float>(uint32_t(rng())); }

// Transmittances of the kinds a renderer produces: exact 0/1, dyadic, and arbitrary in [0, 1].
float random_transmittance(std::mt19937& rng) {
  switch (rng() % 4) {
    case 0: return (rng() % 2) ? 1.0f : 0.0f;
    case 1: return float(rng() % 1025) / 1024.0f;
    default: return std::uniform_real_distribution<float>(0.0f, 1.0f)(rng);
  }
}

FloatImage random_float_image(int width, int height, uint32_t seed) {
  std::mt19937 rng(seed);
  FloatImage image(width, height);
  for (RgbT& p : image.pixels()) {
    p.r = random_float_bits(rng);
    p.g = random_float_bits(rng);
    p.b = random_float_bits(rng);
    p.t = random_transmittance(rng);
  }
  return image;
}

Image8 random_image8(int width, int height, int channels, uint32_t seed) {
  std::mt19937 rng(seed);
  Image8 image;
  image.width = width;
  image.height = height;
  image.channels = channels;
  image.data.resize(size_t(width) * size_t(height) * size_t(channels));
  for (uint8_t& v : image.data) v = uint8_t(rng() & 0xff);
  return image;
}

// What a t survives as after t -> A = 1 - t -> 1 - A in float arithmetic.
float transmittance_after_alpha(float t) { return 1.0f - (1.0f - t); }

// Writes an EXR with the given channels as HALF or FLOAT, bypassing write_exr.
void write_raw_exr(const std::string& path, int width, int height,
                   const std::vector<std::string>& names, Imf::PixelType type,
                   const std::vector<std::vector<float>>& values) {
  Imf::Header header(width, height);
  for (const auto& name : names) header.channels().insert(name, Imf::Channel(type));
  std::vector<std::vector<half>> halves(values.size());
  Imf::FrameBuffer frame;
  for (size_t c = 0; c < names.size(); ++c) {
    if (type == Imf::HALF) {
      for (float v : values[c]) halves[c].push_back(half(v));
      frame.insert(names[c], Imf::Slice(Imf::HALF, reinterpret_cast<char*>(halves[c].data()),
                                        sizeof(half), sizeof(half) * size_t(width)));
    } else {
      frame.insert(names[c],
                   Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(const_cast<float*>(values[c].data())),
                              sizeof(float), sizeof(float) * size_t(width)));
    }
  }
  Imf::OutputFile file(path.c_str(), header);
  file.setFrameBuffer(frame);
  file.writePixels(height);
}

}  // namespace

// The definition quantize implements without a libm call: lround of the exact product.
TEST_CASE("quantize is lround(c * 255) on every float tested in the open unit interval",
          "[image]") {
  const auto reference = [](float c) {
    return int(std::lround(double(c) * 255.0));
  };
  const uint32_t lo = std::bit_cast<uint32_t>(std::nextafter(0.0f, 1.0f));
  const uint32_t hi = std::bit_cast<uint32_t>(std::nextafter(1.0f, 0.0f));
  int64_t wrong = 0, tested = 0;
  // Every 61st float of (0, 1) (about 17 million)...
  for (uint32_t bits = lo; bits <= hi; bits += 61, ++tested)
    wrong += int(quantize(std::bit_cast<float>(bits))) != reference(std::bit_cast<float>(bits));
  // ... and the 64 floats either side of every rounding boundary (k + 0.5) / 255.
  for (int k = 0; k < 255; ++k) {
    float c = float((k + 0.5) / 255.0);
    for (int i = 0; i < 64; ++i) c = std::nextafter(c, 0.0f);
    for (int i = 0; i < 128; ++i, ++tested) {
      wrong += int(quantize(c)) != reference(c);
      c = std::nextafter(c, 1.0f);
    }
  }
  INFO(tested << " floats tested");
  CHECK(wrong == 0);
}

TEST_CASE("quantize clamps, rounds and maps NaN to zero", "[image]") {
  CHECK(quantize(-0.1f) == 0);
  CHECK(quantize(-0.0f) == 0);
  CHECK(quantize(0.0f) == 0);
  CHECK(quantize(1.0f) == 255);
  CHECK(quantize(1.2f) == 255);
  CHECK(quantize(std::numeric_limits<float>::infinity()) == 255);
  CHECK(quantize(-std::numeric_limits<float>::infinity()) == 0);
  CHECK(quantize(std::numeric_limits<float>::quiet_NaN()) == 0);
  CHECK(quantize(-std::numeric_limits<float>::quiet_NaN()) == 0);
  CHECK(quantize(0.5f) == 128);  // 127.5 rounds away from zero

  // Every exact level maps to itself.
  for (int k = 0; k <= 255; ++k) CHECK(int(quantize(float(k) / 255.0f)) == k);

  // Rounding boundaries k + 0.5 (in units of 1/255): the floats either side of the boundary
  // fall on either side of it, and the float nearest the boundary follows its exact product.
  for (int k : {0, 1, 127, 254}) {
    const double boundary = (k + 0.5) / 255.0;
    const float nearest = float(boundary);
    const float below = std::nextafter(nearest, 0.0f);
    const float above = std::nextafter(nearest, 1.0f);
    INFO("k = " << k);
    CHECK(int(quantize(below)) == k);
    CHECK(int(quantize(above)) == k + 1);
    CHECK(int(quantize(nearest)) == (double(nearest) * 255.0 >= k + 0.5 ? k + 1 : k));
  }
  CHECK(quantize(0.4f / 255.0f) == 0);
  CHECK(quantize(0.6f / 255.0f) == 1);
  CHECK(quantize(254.4f / 255.0f) == 254);
  CHECK(quantize(254.6f / 255.0f) == 255);
}

TEST_CASE("quantize_rgb keeps premultiplied colour and drops alpha", "[image]") {
  FloatImage image(2, 1);
  image.at(0, 0) = RgbT{1.0f, 0.5f, 0.0f, 0.25f};
  image.at(1, 0) = RgbT{-1.0f, 2.0f, 20.0f / 255.0f, 0.0f};
  const Image8 out = quantize_rgb(image);
  CHECK(out.width == 2);
  CHECK(out.height == 1);
  CHECK(out.channels == 3);
  CHECK(out.data == std::vector<uint8_t>{255, 128, 0, 0, 255, 20});
}

TEST_CASE("EXR round trip is bit-exact", "[image][exr]") {
  TempDir dir;
  auto [width, height] = GENERATE(std::pair{1, 1}, std::pair{3, 2}, std::pair{1023, 767});
  INFO("size " << width << "x" << height);
  const FloatImage image = random_float_image(width, height, uint32_t(width * 7919 + height));
  const std::string path = dir.file("round_trip.exr");
  write_exr(image, path);
  const FloatImage back = read_exr(path);
  REQUIRE(back.width() == width);
  REQUIRE(back.height() == height);

  // A few hundred individually reported pixels, then every pixel.
  std::mt19937 rng(42);
  for (int i = 0; i < 300; ++i) {
    const int x = int(rng() % uint32_t(width)), y = int(rng() % uint32_t(height));
    const RgbT& a = image.at(x, y);
    const RgbT& b = back.at(x, y);
    INFO("pixel (" << x << ", " << y << ")");
    CHECK(bits(b.r) == bits(a.r));
    CHECK(bits(b.g) == bits(a.g));
    CHECK(bits(b.b) == bits(a.b));
    CHECK(bits(b.t) == bits(transmittance_after_alpha(a.t)));
  }
  size_t mismatches = 0;
  for (size_t i = 0; i < image.pixels().size(); ++i) {
    const RgbT& a = image.pixels()[i];
    const RgbT& b = back.pixels()[i];
    if (bits(a.r) != bits(b.r) || bits(a.g) != bits(b.g) || bits(a.b) != bits(b.b) ||
        bits(b.t) != bits(transmittance_after_alpha(a.t)))
      ++mismatches;
  }
  CHECK(mismatches == 0);
  // No temporary file is left next to the output.
  CHECK(directory_entries(dir.path()) == std::vector<std::string>{"round_trip.exr"});
}

TEST_CASE("EXR stores alpha = 1 - t and reads t = 1 - alpha", "[image][exr]") {
  TempDir dir;
  const std::vector<float> ts{1.0f, 0.0f, 0.25f, 0.5f, 0.75f, 0.125f};
  FloatImage image(3, 2);
  for (size_t i = 0; i < ts.size(); ++i)
    image.pixels()[i] = RgbT{0.1f * float(i), 0.2f, 0.3f, ts[i]};
  const std::string path = dir.file("alpha.exr");
  write_exr(image, path);

  SECTION("the file holds float R, G, B, A with A = 1 - t, ZIP compressed") {
    Imf::InputFile file(path.c_str());
    CHECK(file.header().compression() == Imf::ZIP_COMPRESSION);
    for (const char* name : {"R", "G", "B", "A"}) {
      const Imf::Channel* channel = file.header().channels().findChannel(name);
      REQUIRE(channel != nullptr);
      CHECK(channel->type == Imf::FLOAT);
    }
    std::vector<float> alpha(ts.size()), red(ts.size());
    Imf::FrameBuffer frame;
    frame.insert("A", Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(alpha.data()),
                                 sizeof(float), 3 * sizeof(float)));
    frame.insert("R", Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(red.data()),
                                 sizeof(float), 3 * sizeof(float)));
    file.setFrameBuffer(frame);
    file.readPixels(0, 1);
    for (size_t i = 0; i < ts.size(); ++i) {
      CHECK(alpha[i] == 1.0f - ts[i]);
      CHECK(red[i] == 0.1f * float(i));  // colour stays premultiplied, as stored
    }
  }
  SECTION("reading converts back to transmittance; opaque stays exactly 0") {
    const FloatImage back = read_exr(path);
    for (size_t i = 0; i < ts.size(); ++i) CHECK(back.pixels()[i].t == ts[i]);
    CHECK(max_abs_difference(image, back) == 0.0);
  }
}

TEST_CASE("read_exr accepts half channels and rejects a missing alpha channel", "[image][exr]") {
  TempDir dir;
  const std::vector<float> r{0.5f, 1.0f}, g{0.25f, 0.0f}, b{2.0f, -1.0f}, a{1.0f, 0.25f};
  SECTION("half channels are converted to float") {
    const std::string path = dir.file("half.exr");
    write_raw_exr(path, 2, 1, {"R", "G", "B", "A"}, Imf::HALF, {r, g, b, a});
    const FloatImage image = read_exr(path);
    REQUIRE(image.width() == 2);
    REQUIRE(image.height() == 1);
    CHECK(image.at(0, 0).r == 0.5f);
    CHECK(image.at(1, 0).r == 1.0f);
    CHECK(image.at(0, 0).b == 2.0f);
    CHECK(image.at(1, 0).b == -1.0f);
    CHECK(image.at(0, 0).t == 0.0f);
    CHECK(image.at(1, 0).t == 0.75f);
  }
  SECTION("a file without A is an error naming the file and the channel") {
    const std::string path = dir.file("no_alpha.exr");
    write_raw_exr(path, 2, 1, {"R", "G", "B"}, Imf::FLOAT, {r, g, b});
    const std::string message = user_error_message([&] { read_exr(path); });
    CHECK_THAT(message, Catch::Contains(path) && Catch::Contains("A"));
  }
}

TEST_CASE("PNG round trip is exact", "[image][png]") {
  TempDir dir;
  const int channels = GENERATE(3, 4);
  auto [width, height] = GENERATE(std::pair{1, 1}, std::pair{37, 19}, std::pair{1023, 767});
  INFO("size " << width << "x" << height << "x" << channels);
  const Image8 image = random_image8(width, height, channels, uint32_t(width + height + channels));
  const std::string path = dir.file("round_trip.png");
  write_png(image, path);
  const Image8 back = read_png(path);
  CHECK(back.width == width);
  CHECK(back.height == height);
  CHECK(back.channels == channels);
  CHECK(back.data == image.data);
  CHECK(max_abs_difference(image, back) == 0);
  CHECK(directory_entries(dir.path()) == std::vector<std::string>{"round_trip.png"});
}

TEST_CASE("quantized frame written as PNG reads back as the quantization", "[image][png]") {
  TempDir dir;
  FloatImage image(4, 3);
  std::mt19937 rng(7);
  for (RgbT& p : image.pixels())
    p = RgbT{std::uniform_real_distribution<float>(-0.2f, 1.2f)(rng), 0.5f, 1.0f, 0.3f};
  const Image8 q = quantize_rgb(image);
  const std::string path = dir.file("frame.png");
  write_png(q, path);
  CHECK(read_png(path).data == q.data);
}

TEST_CASE("writers create missing parent directories and replace existing files", "[image]") {
  TempDir dir;
  const std::string exr = dir.file("out/nested/frame.exr");
  const std::string png = dir.file("out/other/frame.png");
  const FloatImage image = random_float_image(5, 4, 1);
  const Image8 image8 = random_image8(5, 4, 4, 2);
  write_exr(image, exr);
  write_png(image8, png);
  CHECK(read_exr(exr).width() == 5);
  CHECK(read_png(png).data == image8.data);

  // Overwriting goes through the same rename and replaces the content.
  const Image8 second = random_image8(2, 2, 3, 3);
  write_png(second, png);
  CHECK(read_png(png).data == second.data);
  CHECK(directory_entries(fs::path(png).parent_path()) == std::vector<std::string>{"frame.png"});
}

TEST_CASE("writing to an unwritable location throws UserError and leaves no file",
          "[image]") {
  TempDir dir;
  const FloatImage image = random_float_image(3, 3, 4);
  const Image8 image8 = random_image8(3, 3, 3, 5);

  SECTION("the parent is an existing regular file") {
    const std::string blocker = dir.file("blocker");
    std::ofstream(blocker) << "not a directory";
    for (const std::string& path : {dir.file("blocker/x.exr"), dir.file("blocker/x.png"),
                                    dir.file("blocker/sub/x.exr")}) {
      INFO(path);
      const std::string message = user_error_message([&] {
        if (path.ends_with(".png"))
          write_png(image8, path);
        else
          write_exr(image, path);
      });
      CHECK_THAT(message, Catch::Contains(path));
      CHECK_FALSE(fs::exists(path));
    }
    CHECK(directory_entries(dir.path()) == std::vector<std::string>{"blocker"});
  }
  SECTION("the target is an existing directory: the rename fails, the temp file goes") {
    fs::create_directory(dir.file("taken.exr"));
    fs::create_directory(dir.file("taken.png"));
    CHECK_THAT(user_error_message([&] { write_exr(image, dir.file("taken.exr")); }),
               Catch::Contains(dir.file("taken.exr")));
    CHECK_THAT(user_error_message([&] { write_png(image8, dir.file("taken.png")); }),
               Catch::Contains(dir.file("taken.png")));
    CHECK(directory_entries(dir.path()) == std::vector<std::string>{"taken.exr", "taken.png"});
    CHECK(fs::is_empty(dir.file("taken.exr")));
  }
}

TEST_CASE("reading a missing, truncated or foreign file throws UserError naming it",
          "[image]") {
  TempDir dir;
  SECTION("missing") {
    const std::string exr = dir.file("missing.exr");
    const std::string png = dir.file("missing.png");
    CHECK_THAT(user_error_message([&] { read_exr(exr); }), Catch::Contains(exr));
    CHECK_THAT(user_error_message([&] { read_png(png); }), Catch::Contains(png));
  }
  SECTION("truncated") {
    const std::string exr = dir.file("cut.exr");
    const std::string png = dir.file("cut.png");
    write_exr(random_float_image(64, 64, 6), exr);
    write_png(random_image8(64, 64, 4, 7), png);
    for (const std::string& path : {exr, png}) {
      const auto full = fs::file_size(path);
      for (auto keep : {full / 2, full - 1, uintmax_t(20), uintmax_t(4), uintmax_t(0)}) {
        INFO(path << " truncated to " << keep << " of " << full << " bytes");
        fs::resize_file(path, keep);
        const std::string message = user_error_message([&] {
          if (path.ends_with(".png"))
            read_png(path);
          else
            read_exr(path);
        });
        CHECK_THAT(message, Catch::Contains(path) && Catch::Contains("cannot read"));
      }
    }
  }
  SECTION("the other format") {
    const std::string exr = dir.file("really_png.exr");
    const std::string png = dir.file("really_exr.png");
    write_png(random_image8(2, 2, 3, 8), exr);
    write_exr(random_float_image(2, 2, 9), png);
    CHECK_THAT(user_error_message([&] { read_exr(exr); }), Catch::Contains(exr));
    CHECK_THAT(user_error_message([&] { read_png(png); }),
               Catch::Contains(png) && Catch::Contains("not a PNG"));
  }
}

TEST_CASE("max_abs_difference compares colour and alpha and checks sizes", "[image]") {
  FloatImage a(2, 2), b(2, 2);
  CHECK(max_abs_difference(a, b) == 0.0);
  b.at(1, 0).g = 0.25f;
  CHECK(max_abs_difference(a, b) == 0.25);
  b.at(0, 1).t = 0.5f;  // alpha 0.5 vs 0
  CHECK(max_abs_difference(a, b) == 0.5);
  b.at(1, 1).r = std::numeric_limits<float>::quiet_NaN();
  CHECK(std::isinf(max_abs_difference(a, b)));  // a NaN never passes a tolerance
  a.at(1, 1).r = std::numeric_limits<float>::quiet_NaN();
  CHECK(max_abs_difference(a, b) == 0.5);  // NaN on both sides agrees

  FloatImage c(3, 2);
  try {
    max_abs_difference(a, c);
    FAIL("no exception for different sizes");
  } catch (const InternalError& e) {
    CHECK_THAT(std::string(e.what()), Catch::Contains("2x2") && Catch::Contains("3x2"));
  }

  Image8 p = random_image8(3, 2, 4, 10), q = p;
  CHECK(max_abs_difference(p, q) == 0);
  q.data[5] = uint8_t(q.data[5] > 127 ? q.data[5] - 100 : q.data[5] + 100);
  CHECK(max_abs_difference(p, q) == 100);
  const Image8 rgb = random_image8(3, 2, 3, 11);
  CHECK_THROWS_AS(max_abs_difference(p, rgb), InternalError);
}
