#include "kernel/render/image.h"

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csetjmp>
#include <cstddef>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <filesystem>
#include <limits>
#include <new>
#include <string>
#include <system_error>

#include <png.h>

// OpenEXR/Imath headers warn under the project's -Wconversion (and -Wshadow on some versions);
// silence them here only, so our own code stays checked.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wconversion"
#pragma GCC diagnostic ignored "-Wshadow"
#include <ImfChannelList.h>
#include <ImfCompression.h>
#include <ImfFrameBuffer.h>
#include <ImfHeader.h>
#include <ImfInputFile.h>
#include <ImfOutputFile.h>
#pragma GCC diagnostic pop

#include "kernel/util/atomic_file.h"
#include "kernel/util/error.h"

namespace sortlast {

void RowMask::widen(int y, int lo, int hi) {
  std::pair<int, int>& e = extents_[size_t(y - y0_)];
  if (e.first >= e.second) {
    ++count_;
    e = {lo, hi};
  } else {
    e = {std::min(e.first, lo), std::max(e.second, hi)};
  }
}

void RowMask::mark(int a, int b) {
  const int lo = std::max(a, y0_), hi = std::min(b, y0_ + int(extents_.size()));
  for (int y = lo; y < hi; ++y)
    widen(y, std::numeric_limits<int>::min(), std::numeric_limits<int>::max());
}

void RowMask::mark(const Rect& r) {
  if (r.empty()) return;
  const int lo = std::max(r.y0, y0_), hi = std::min(r.y1, y0_ + int(extents_.size()));
  for (int y = lo; y < hi; ++y) widen(y, r.x0, r.x1);
}

void RowMask::merge(const RowMask& other) {
  for (size_t i = 0; i < other.extents_.size(); ++i) {
    const auto [lo, hi] = other.extents_[i];
    const int y = other.y0_ + int(i);
    if (lo < hi && y >= y0_ && y < y0_ + int(extents_.size())) widen(y, lo, hi);
  }
}

int64_t PixelFlags::set(int y, int x0, int x1) {
  if (y < rect_.y0 || y >= rect_.y1) return 0;
  x0 = std::max(x0, rect_.x0);
  x1 = std::min(x1, rect_.x1);
  int64_t fresh = 0;
  for (int x = x0; x < x1; ++x) {
    std::atomic_ref<uint8_t> flag(flags_[index(x, y)]);
    fresh += flag.load(std::memory_order_relaxed) == 0;
    flag.store(1, std::memory_order_relaxed);
  }
  return fresh;
}

void RowMask::clear() {
  std::fill(extents_.begin(), extents_.end(), kUnmarked);
  count_ = 0;
}


namespace fs = std::filesystem;

Image8 quantize_rgb(const FloatImage& image) {
  Image8 out;
  out.width = image.width();
  out.height = image.height();
  out.channels = 3;
  out.data.resize(size_t(out.width) * size_t(out.height) * 3);
  uint8_t* dst = out.data.data();
  for (const RgbT& p : image.pixels()) {
    *dst++ = quantize(p.r);
    *dst++ = quantize(p.g);
    *dst++ = quantize(p.b);
  }
  return out;
}

namespace {

UserError write_error(const std::string& path, const std::string& what) {
  return UserError(SourceLocation{path, 0, ""}, "cannot write image: " + what);
}

UserError read_error(const std::string& path, const std::string& what) {
  return UserError(SourceLocation{path, 0, ""}, "cannot read image: " + what);
}

// Writes `path` by letting `write_to` fill a temporary sibling file, then renaming it into
// place (kernel/util/atomic_file.h): readers (and a crash) never see a partial image.
// `write_to(tmp)` returns an empty string on success, else the reason for failure.
template <typename WriteFn>
void write_atomically(const std::string& path, WriteFn&& write_to) {
  write_file_atomically(
      path,
      [&](const std::string& tmp) {
        std::string failure;
        try {
          failure = write_to(tmp);
        } catch (const std::exception& e) {
          failure = e.what();
        }
        if (!failure.empty()) throw write_error(path, failure);
      },
      "image");
}

}  // namespace

// ---------------------------------------------------------------------------------------- EXR

void write_exr(const FloatImage& image, const std::string& path) {
  SL_CHECK_GT(image.width(), 0);
  SL_CHECK_GT(image.height(), 0);
  const int width = image.width();
  const int height = image.height();
  write_atomically(path, [&](const std::string& tmp) -> std::string {
    // EXR stores alpha; we carry transmittance. R, G, B are read in place from RgbT.
    std::vector<float> alpha(image.pixels().size());
    for (size_t i = 0; i < alpha.size(); ++i) alpha[i] = 1.0f - image.pixels()[i].t;

    Imf::Header header(width, height);
    header.compression() = Imf::ZIP_COMPRESSION;
    header.channels().insert("R", Imf::Channel(Imf::FLOAT));
    header.channels().insert("G", Imf::Channel(Imf::FLOAT));
    header.channels().insert("B", Imf::Channel(Imf::FLOAT));
    header.channels().insert("A", Imf::Channel(Imf::FLOAT));

    // OpenEXR's Slice wants a mutable base pointer even for output; it only reads through it.
    char* base = reinterpret_cast<char*>(const_cast<RgbT*>(image.pixels().data()));
    const size_t x_stride = sizeof(RgbT);
    const size_t y_stride = sizeof(RgbT) * size_t(width);
    Imf::FrameBuffer frame;
    frame.insert("R", Imf::Slice(Imf::FLOAT, base + offsetof(RgbT, r), x_stride, y_stride));
    frame.insert("G", Imf::Slice(Imf::FLOAT, base + offsetof(RgbT, g), x_stride, y_stride));
    frame.insert("B", Imf::Slice(Imf::FLOAT, base + offsetof(RgbT, b), x_stride, y_stride));
    frame.insert("A", Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(alpha.data()),
                                 sizeof(float), sizeof(float) * size_t(width)));
    // Scoped so the file is complete and closed before it is renamed.
    Imf::OutputFile file(tmp.c_str(), header);
    file.setFrameBuffer(frame);
    file.writePixels(height);
    return {};
  });
}

FloatImage read_exr(const std::string& path) {
  try {
    Imf::InputFile file(path.c_str());
    const Imf::Header& header = file.header();
    const Imath::Box2i window = header.dataWindow();
    const int64_t width = int64_t(window.max.x) - window.min.x + 1;
    const int64_t height = int64_t(window.max.y) - window.min.y + 1;
    if (width <= 0 || height <= 0 || width > std::numeric_limits<int>::max() ||
        height > std::numeric_limits<int>::max())
      throw read_error(path, "unsupported data window size " + std::to_string(width) + "x" +
                                 std::to_string(height));
    for (const char* name : {"R", "G", "B", "A"}) {
      const Imf::Channel* channel = header.channels().findChannel(name);
      if (!channel) throw read_error(path, std::string("missing channel ") + name);
      if (channel->type != Imf::FLOAT && channel->type != Imf::HALF)
        throw read_error(path, std::string("channel ") + name + " is not float or half");
      if (channel->xSampling != 1 || channel->ySampling != 1)
        throw read_error(path, std::string("channel ") + name + " is subsampled");
    }

    FloatImage image(static_cast<int>(width), static_cast<int>(height));
    std::vector<float> alpha(image.pixels().size());
    char* base = reinterpret_cast<char*>(image.pixels().data());
    const size_t x_stride = sizeof(RgbT);
    const size_t y_stride = sizeof(RgbT) * size_t(width);
    // Slice::Make offsets the base by the data window origin, which need not be (0, 0).
    // Half channels are converted to float by the library.
    Imf::FrameBuffer frame;
    frame.insert("R", Imf::Slice::Make(Imf::FLOAT, base + offsetof(RgbT, r), window, x_stride,
                                       y_stride));
    frame.insert("G", Imf::Slice::Make(Imf::FLOAT, base + offsetof(RgbT, g), window, x_stride,
                                       y_stride));
    frame.insert("B", Imf::Slice::Make(Imf::FLOAT, base + offsetof(RgbT, b), window, x_stride,
                                       y_stride));
    frame.insert("A", Imf::Slice::Make(Imf::FLOAT, alpha.data(), window, sizeof(float),
                                       sizeof(float) * size_t(width)));
    file.setFrameBuffer(frame);
    file.readPixels(window.min.y, window.max.y);
    for (size_t i = 0; i < alpha.size(); ++i) image.pixels()[i].t = 1.0f - alpha[i];
    return image;
  } catch (const UserError&) {
    throw;
  } catch (const std::exception& e) {
    // Iex exceptions (missing file, truncation, bad header) derive from std::exception.
    throw read_error(path, e.what());
  }
}

// ---------------------------------------------------------------------------------------- PNG
//
// libpng reports errors by longjmp. Jumping over C++ destructors is undefined, so the functions
// that call setjmp below hold only trivially destructible locals, and libpng's message is
// copied into a plain buffer for the C++ caller to turn into an exception.

namespace {

struct PngErrorState {
  char message[256] = "";
};

void set_png_message(PngErrorState* state, const char* message) {
  std::snprintf(state->message, sizeof state->message, "%s", message);
}

[[noreturn]] void png_error_handler(png_structp png, png_const_charp message) {
  set_png_message(static_cast<PngErrorState*>(png_get_error_ptr(png)), message);
  png_longjmp(png, 1);
}

// Warnings (e.g. unknown ancillary chunks) do not make an image unusable.
void png_warning_handler(png_structp, png_const_charp) {}

bool write_png_stream(FILE* fp, const Image8& image, PngErrorState* err) {
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, err, png_error_handler,
                                            png_warning_handler);
  if (!png) {
    set_png_message(err, "cannot create libpng write structure");
    return false;
  }
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_write_struct(&png, nullptr);
    set_png_message(err, "cannot create libpng info structure");
    return false;
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return false;
  }
  png_init_io(png, fp);
  png_set_IHDR(png, info, png_uint_32(image.width), png_uint_32(image.height), 8,
               image.channels == 4 ? PNG_COLOR_TYPE_RGB_ALPHA : PNG_COLOR_TYPE_RGB,
               PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  const size_t row_bytes = size_t(image.width) * size_t(image.channels);
  for (int y = 0; y < image.height; ++y) png_write_row(png, image.data.data() + y * row_bytes);
  png_write_end(png, nullptr);
  png_destroy_write_struct(&png, &info);
  return true;
}

// Reads an 8-bit RGB or RGBA image into `out` (expanding palette, grey and 16-bit input).
// `out` lives in the caller's frame, so the longjmp never skips its destructor.
bool read_png_stream(FILE* fp, Image8* out, PngErrorState* err) {
  png_structp png = png_create_read_struct(PNG_LIBPNG_VER_STRING, err, png_error_handler,
                                           png_warning_handler);
  if (!png) {
    set_png_message(err, "cannot create libpng read structure");
    return false;
  }
  png_infop info = png_create_info_struct(png);
  if (!info) {
    png_destroy_read_struct(&png, nullptr, nullptr);
    set_png_message(err, "cannot create libpng info structure");
    return false;
  }
  if (setjmp(png_jmpbuf(png))) {
    png_destroy_read_struct(&png, &info, nullptr);
    return false;
  }
  png_init_io(png, fp);
  png_set_sig_bytes(png, 8);  // the caller has checked the signature
  png_read_info(png, info);
  png_set_expand(png);  // palette -> RGB, grey < 8 bit -> 8 bit, tRNS -> alpha
  png_set_strip_16(png);
  png_set_gray_to_rgb(png);
  const int passes = png_set_interlace_handling(png);
  png_read_update_info(png, info);
  const int channels = png_get_channels(png, info);
  if (png_get_bit_depth(png, info) != 8 || (channels != 3 && channels != 4))
    png_error(png, "unsupported PNG layout after conversion");
  const png_uint_32 width = png_get_image_width(png, info);
  const png_uint_32 height = png_get_image_height(png, info);
  // A C++ exception from allocation must not unwind through libpng's frames with the
  // structures still allocated, so it is caught here.
  try {
    out->width = int(width);
    out->height = int(height);
    out->channels = channels;
    out->data.assign(size_t(width) * size_t(height) * size_t(channels), 0);
  } catch (const std::bad_alloc&) {
    png_destroy_read_struct(&png, &info, nullptr);
    set_png_message(err, "out of memory");
    return false;
  }
  const size_t row_bytes = size_t(width) * size_t(channels);
  for (int pass = 0; pass < passes; ++pass)
    for (png_uint_32 y = 0; y < height; ++y)
      png_read_row(png, out->data.data() + y * row_bytes, nullptr);
  png_read_end(png, nullptr);  // checks the trailing chunks' CRCs too
  png_destroy_read_struct(&png, &info, nullptr);
  return true;
}

// Closes `fp` whatever happens, reporting buffered write errors (e.g. a full disk).
std::string close_file(FILE* fp, const std::string& name) {
  const bool bad = std::ferror(fp) != 0;
  const bool close_failed = std::fclose(fp) != 0;
  if (bad || close_failed) return "error writing " + name + ": " + std::strerror(errno);
  return {};
}

}  // namespace

void write_png(const Image8& image, const std::string& path) {
  SL_CHECK_GT(image.width, 0);
  SL_CHECK_GT(image.height, 0);
  SL_CHECK(image.channels == 3 || image.channels == 4);
  SL_CHECK_EQ(image.data.size(),
              size_t(image.width) * size_t(image.height) * size_t(image.channels));
  write_atomically(path, [&](const std::string& tmp) -> std::string {
    FILE* fp = std::fopen(tmp.c_str(), "wb");
    if (!fp) return "cannot open " + tmp + ": " + std::strerror(errno);
    PngErrorState err;
    const bool ok = write_png_stream(fp, image, &err);
    const std::string closed = close_file(fp, tmp);
    if (!ok) return std::string("PNG encoding failed: ") + err.message;
    return closed;
  });
}

Image8 read_png(const std::string& path) {
  FILE* fp = std::fopen(path.c_str(), "rb");
  if (!fp) throw read_error(path, std::strerror(errno));
  png_byte signature[8];
  const bool is_png = std::fread(signature, 1, 8, fp) == 8 && png_sig_cmp(signature, 0, 8) == 0;
  Image8 image;
  PngErrorState err;
  const bool ok = is_png && read_png_stream(fp, &image, &err);
  std::fclose(fp);
  if (!is_png) throw read_error(path, "not a PNG file");
  if (!ok) throw read_error(path, std::string("PNG decoding failed: ") + err.message);
  return image;
}

// ----------------------------------------------------------------------------------- compare

namespace {

// Equal values (including equal infinities) and NaN against NaN differ by 0; NaN against a
// number differs by infinity, so a stray NaN can never pass a tolerance check unnoticed.
double value_difference(double a, double b) {
  if (a == b) return 0.0;
  const bool a_nan = std::isnan(a), b_nan = std::isnan(b);
  if (a_nan && b_nan) return 0.0;
  if (a_nan || b_nan) return std::numeric_limits<double>::infinity();
  return std::fabs(a - b);
}

std::string size_of(const FloatImage& image) {
  return std::to_string(image.width()) + "x" + std::to_string(image.height());
}

std::string size_of(const Image8& image) {
  return std::to_string(image.width) + "x" + std::to_string(image.height) + "x" +
         std::to_string(image.channels);
}

}  // namespace

double max_abs_difference(const FloatImage& a, const FloatImage& b) {
  SL_CHECK_EQ(size_of(a), size_of(b));
  double worst = 0.0;
  const std::vector<RgbT>& pa = a.pixels();
  const std::vector<RgbT>& pb = b.pixels();
  for (size_t i = 0; i < pa.size(); ++i) {
    worst = std::max(worst, value_difference(pa[i].r, pb[i].r));
    worst = std::max(worst, value_difference(pa[i].g, pb[i].g));
    worst = std::max(worst, value_difference(pa[i].b, pb[i].b));
    // |(1 - ta) - (1 - tb)| == |ta - tb|, computed without rounding 1 - t.
    worst = std::max(worst, value_difference(pa[i].t, pb[i].t));
  }
  return worst;
}

int max_abs_difference(const Image8& a, const Image8& b) {
  SL_CHECK_EQ(size_of(a), size_of(b));
  SL_CHECK_EQ(a.data.size(), b.data.size());
  int worst = 0;
  for (size_t i = 0; i < a.data.size(); ++i)
    worst = std::max(worst, std::abs(int(a.data[i]) - int(b.data[i])));
  return worst;
}

}  // namespace sortlast
