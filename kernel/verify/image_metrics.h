// Image error metrics (docs/numerics.md, "Error metrics"), always of a test image against a
// reference of the same size, over the premultiplied colour channels r, g, b (what the final frame
// shows).
//   max_abs, rmse: on the float images (channel values, data range 1);
//   psnr_float: 10 log10(1 / mse), peak 1;  psnr_8bit: on the quantized images, peak 255;
//   ssim: mean SSIM of the three channels (Wang et al. 2004: 11 x 11 Gaussian window, sigma 1.5,
//     borders reflected, mean over the pixels whose window fits; K1 = 0.01, K2 = 0.03, data range
//     `data_range`), on the float images, as scikit-image's structural_similarity with
//     gaussian_weights=True, use_sample_covariance=False;
//   differing_8bit: fraction of pixels whose quantized r, g or b differ; max_8bit: the largest
//     such difference in 8-bit steps.
// PSNR is +inf for identical images.
#pragma once

#include "kernel/render/image.h"

namespace sortlast {

struct ImageErrors {
  double max_abs = 0, rmse = 0, psnr_float = 0, psnr_8bit = 0, ssim = 1;
  double differing_8bit = 0;
  int max_8bit = 0;
};

// UserError if the sizes differ or data_range <= 0.
ImageErrors image_errors(const FloatImage& test, const FloatImage& reference,
                         double data_range = 1.0);

}  // namespace sortlast
