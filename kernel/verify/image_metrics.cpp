#include "kernel/verify/image_metrics.h"

#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include "kernel/util/error.h"

namespace sortlast {

namespace {

// One channel as doubles, row by row.
std::vector<double> channel(const FloatImage& image, int c) {
  std::vector<double> out;
  out.reserve(image.pixels().size());
  for (const RgbT& p : image.pixels()) out.push_back(c == 0 ? p.r : c == 1 ? p.g : p.b);
  return out;
}

// The standard SSIM window: a separable Gaussian, sigma 1.5, radius 5 (11 x 11), borders
// reflected (d c b a | a b c d), as Wang et al.'s reference code and scikit-image compute it.
constexpr int kSsimRadius = 5;

int reflect(int i, int n) {
  while (i < 0 || i >= n) i = i < 0 ? -i - 1 : 2 * n - i - 1;
  return i;
}

std::vector<double> blur(const std::vector<double>& v, int w, int h) {
  constexpr double kSigma = 1.5;
  double kernel[2 * kSsimRadius + 1];
  double total = 0;
  for (int i = -kSsimRadius; i <= kSsimRadius; ++i)
    total += kernel[i + kSsimRadius] = std::exp(-0.5 * double(i * i) / (kSigma * kSigma));
  for (double& k : kernel) k /= total;
  auto pass = [&](const std::vector<double>& in, bool along_x) {
    std::vector<double> out(in.size());
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        double sum = 0;
        for (int i = -kSsimRadius; i <= kSsimRadius; ++i) {
          const int xx = along_x ? reflect(x + i, w) : x, yy = along_x ? y : reflect(y + i, h);
          sum += kernel[i + kSsimRadius] * in[size_t(yy) * size_t(w) + size_t(xx)];
        }
        out[size_t(y) * size_t(w) + size_t(x)] = sum;
      }
    return out;
  };
  return pass(pass(v, true), false);
}

double ssim_channel(const std::vector<double>& a, const std::vector<double>& b, int w, int h,
                    double range) {
  const double c1 = (0.01 * range) * (0.01 * range), c2 = (0.03 * range) * (0.03 * range);
  std::vector<double> aa(a.size()), bb(a.size()), ab(a.size());
  for (size_t i = 0; i < a.size(); ++i) {
    aa[i] = a[i] * a[i];
    bb[i] = b[i] * b[i];
    ab[i] = a[i] * b[i];
  }
  const std::vector<double> ma = blur(a, w, h), mb = blur(b, w, h), saa = blur(aa, w, h),
                            sbb = blur(bb, w, h), sab = blur(ab, w, h);
  // The mean over the pixels whose window lies inside the image (all of them if none does).
  const int m = (w > 2 * kSsimRadius && h > 2 * kSsimRadius) ? kSsimRadius : 0;
  double sum = 0;
  size_t count = 0;
  for (int y = m; y < h - m; ++y)
    for (int x = m; x < w - m; ++x) {
      const size_t i = size_t(y) * size_t(w) + size_t(x);
      const double va = saa[i] - ma[i] * ma[i], vb = sbb[i] - mb[i] * mb[i],
                   cov = sab[i] - ma[i] * mb[i];
      sum += ((2 * ma[i] * mb[i] + c1) * (2 * cov + c2)) /
             ((ma[i] * ma[i] + mb[i] * mb[i] + c1) * (va + vb + c2));
      ++count;
    }
  return sum / double(count);
}

double psnr(double mse, double peak) {
  return mse == 0 ? std::numeric_limits<double>::infinity() : 10 * std::log10(peak * peak / mse);
}

}  // namespace

ImageErrors image_errors(const FloatImage& test, const FloatImage& reference, double data_range) {
  if (test.rect() != reference.rect())
    throw UserError("images of different sizes cannot be compared (" + test.rect().to_string() +
                    " and " + reference.rect().to_string() + ")");
  if (!(data_range > 0)) throw UserError("the data range must be > 0");
  ImageErrors e;
  const auto& tp = test.pixels();
  const auto& rp = reference.pixels();
  const size_t n = tp.size();
  if (n == 0) return e;
  double sq = 0, sq8 = 0;
  size_t differing = 0;
  for (size_t i = 0; i < n; ++i) {
    const float t[3] = {tp[i].r, tp[i].g, tp[i].b}, r[3] = {rp[i].r, rp[i].g, rp[i].b};
    bool differs = false;
    for (int c = 0; c < 3; ++c) {
      const double d = double(t[c]) - double(r[c]);
      e.max_abs = std::max(e.max_abs, std::abs(d));
      sq += d * d;
      const int d8 = int(quantize(t[c])) - int(quantize(r[c]));
      sq8 += double(d8) * double(d8);
      e.max_8bit = std::max(e.max_8bit, std::abs(d8));
      differs = differs || d8 != 0;
    }
    differing += differs;
  }
  e.rmse = std::sqrt(sq / double(3 * n));
  e.psnr_float = psnr(sq / double(3 * n), 1.0);
  e.psnr_8bit = psnr(sq8 / double(3 * n), 255.0);
  e.differing_8bit = double(differing) / double(n);
  const int w = test.rect().width(), h = test.rect().height();
  double ssim = 0;
  for (int c = 0; c < 3; ++c)
    ssim += ssim_channel(channel(test, c), channel(reference, c), w, h, data_range);
  e.ssim = ssim / 3;
  return e;
}

}  // namespace sortlast
