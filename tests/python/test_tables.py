"""Transfer functions and classification tables through the bindings."""

from __future__ import annotations

import gc

import numpy as np
import pytest
from support import shells_tf

import sortlast


def test_transfer_function_points_and_samples():
    tf = sortlast.TransferFunction([(0.0, 1.0, 0.0, 0.0, 0.0), (10.0, 0.0, 0.0, 1.0, 0.5)],
                                   unit_length_mm=2.0)
    assert tf.unit_length_mm == 2.0
    assert tf.points == [(0.0, 1.0, 0.0, 0.0, 0.0), (10.0, 0.0, 0.0, 1.0, 0.5)]
    s = tf.sample(np.array([-5.0, 0.0, 5.0, 10.0, 20.0]), window=(0.0, 10.0))
    assert s.shape == (5, 4)
    assert np.allclose(s[:, 3], [0.0, 0.0, 0.25, 0.5, 0.5])
    assert np.allclose(s[2, :3], [0.5, 0.0, 0.5])


def test_presets_and_isosurfaces():
    head = sortlast.TransferFunction.preset("head-tents")
    assert len(head.points) > 3
    iso = sortlast.TransferFunction.isosurfaces([0.5, 0.8], half_width=0.06, opacity=0.15)
    peaks = iso.sample(np.array([0.5, 0.8, 0.65]), window=(0.0, 1.0))[:, 3]
    assert np.allclose(peaks, [0.15, 0.15, 0.0])
    with pytest.raises(sortlast.UserError, match="unknown preset"):
        sortlast.TransferFunction.preset("no-such-preset")


def test_preintegration_table_is_a_view_with_the_invariants(smooth_volume):
    table = sortlast.PreintegrationTable(shells_tf(), step_mm=0.5, window=smooth_volume,
                                         resolution=64)
    assert table.resolution == 64 and table.step_mm == 0.5
    rgba = table.rgba
    assert rgba.shape == (64, 64, 4) and rgba.dtype == np.float32
    assert not rgba.flags.writeable and not rgba.flags.owndata
    alpha = table.alpha
    assert np.array_equal(alpha, rgba[..., 3])
    assert np.all((0 <= alpha) & (alpha <= 1)) and np.array_equal(alpha, alpha.T)
    assert np.all(rgba[..., :3] <= alpha[..., None] + 1e-6) and np.all(rgba >= 0)
    assert alpha.max() > 0.1
    i, j = 20, 40
    assert table.lookup(i / 63, j / 63) == pytest.approx(tuple(rgba[i, j]), abs=1e-6)
    assert table.transparent(0.0, 0.1)  # below the first shell
    assert not table.transparent(0.0, 1.0)
    # The view outlives the Python name of the table.
    expected = rgba.copy()
    del table
    gc.collect()
    assert np.array_equal(rgba, expected)


def test_post_classification_table():
    table = sortlast.PostClassificationTable(shells_tf(), step_mm=1.0, window=(0.0, 1.0),
                                             resolution=101)
    rgba = table.rgba
    assert rgba.shape == (101, 4)
    assert rgba[60, 3] == pytest.approx(0.6, abs=1e-5)  # alpha_tf at unit length
    assert table.lookup(0.6) == pytest.approx(tuple(rgba[60]), abs=1e-6)


def test_bad_tables_and_functions_raise_user_errors():
    with pytest.raises(sortlast.UserError, match="non-decreasing|decreas"):
        sortlast.TransferFunction([(1.0, 0, 0, 0, 0.1), (0.0, 0, 0, 0, 0.2)])
    with pytest.raises(sortlast.UserError):
        sortlast.PreintegrationTable(shells_tf(), step_mm=0.5, window=(0, 1), resolution=1)
