"""Image error metrics (sortlast.image_errors, kernel/verify/image_metrics.h) against hand
computations and against scikit-image's SSIM."""

from __future__ import annotations

import math

import numpy as np
import pytest
from support import ROOT  # noqa: F401  (makes the build tree's sortlast importable)

import sortlast


def random_image(seed: int, shape=(37, 45)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = np.zeros(shape + (4,), np.float32)
    img[..., 3] = rng.uniform(0, 1, shape)
    img[..., :3] = rng.uniform(0, 1, shape + (3,)) * img[..., 3:4]  # premultiplied
    return img


def test_identical_images_have_no_error() -> None:
    a = random_image(1)
    e = sortlast.image_errors(a, a.copy())
    assert e["max_abs"] == 0 and e["rmse"] == 0 and e["differing_8bit"] == 0
    assert math.isinf(e["psnr_float"]) and math.isinf(e["psnr_8bit"])
    assert e["ssim"] == pytest.approx(1.0, abs=1e-12)


def test_a_constant_offset_gives_the_hand_computed_errors() -> None:
    a = random_image(2)
    b = a.copy()
    b[..., 0] += np.float32(0.01)
    e = sortlast.image_errors(b, a)
    d = (b[..., :3].astype(np.float64) - a[..., :3].astype(np.float64))
    mse = float(np.mean(d ** 2))
    assert e["max_abs"] == pytest.approx(float(np.abs(d).max()), rel=1e-12)
    assert e["rmse"] == pytest.approx(math.sqrt(mse), rel=1e-12)
    assert e["psnr_float"] == pytest.approx(10 * math.log10(1 / mse), rel=1e-12)
    q = lambda x: np.round(np.clip(x[..., :3], 0, 1) * 255).astype(int)  # noqa: E731
    d8 = q(b) - q(a)
    assert e["max_8bit"] == int(np.abs(d8).max())
    assert e["differing_8bit"] == pytest.approx(float(np.mean(np.any(d8 != 0, axis=2))))
    assert e["psnr_8bit"] == pytest.approx(10 * math.log10(255 ** 2 / np.mean(d8 ** 2)), rel=1e-9)


def test_ssim_agrees_with_scikit_image() -> None:
    metrics = pytest.importorskip("skimage.metrics")
    a = random_image(3)
    b = np.clip(a + np.random.default_rng(4).normal(0, 0.05, a.shape).astype(np.float32), 0, 1)
    ours = sortlast.image_errors(b, a, data_range=1.0)["ssim"]
    theirs = metrics.structural_similarity(
        b[..., :3].astype(np.float64), a[..., :3].astype(np.float64), channel_axis=2,
        gaussian_weights=True, sigma=1.5, use_sample_covariance=False, data_range=1.0)
    assert ours == pytest.approx(theirs, abs=1e-6)
    assert ours < 0.99  # the noise is visible to it


def test_bad_arguments_are_errors() -> None:
    a = random_image(5)
    with pytest.raises(sortlast.UserError, match="different sizes"):
        sortlast.image_errors(a, random_image(5, (10, 10)))
    with pytest.raises(sortlast.UserError, match="data range"):
        sortlast.image_errors(a, a, data_range=0)


def test_the_kernel_converges_to_the_reference(smooth_volume) -> None:
    from support import shells_tf

    tf = shells_tf()
    ref, change = sortlast.render_reference(volume=smooth_volume, transfer_function=tf,
                                            size=(40, 30), azimuth=25, threads=2, check=True)
    assert change < 1e-4
    errors = []
    for step in (1.0, 0.5, 0.25):
        img, _ = sortlast.render(volume=smooth_volume, transfer_function=tf, size=(40, 30),
                                 azimuth=25, step=step, threads=2)
        errors.append(sortlast.image_errors(img, ref)["rmse"])
    assert errors[0] > errors[1] > errors[2] > 0
    with pytest.raises(TypeError, match="unexpected keyword"):
        sortlast.render_reference(volume=smooth_volume, transfer_function=tf, stepp=1)
