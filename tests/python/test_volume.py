"""Volumes through the bindings: datasets, numpy views without copies, volumes from numpy."""

from __future__ import annotations

import gc

import numpy as np
import pytest
from support import smooth_field

import sortlast


@pytest.fixture(scope="module")
def head():
    return sortlast.open_dataset("head-ct")


def test_head_ct_is_read_into_memory(head):
    assert isinstance(head, sortlast.Volume) and head.in_memory
    assert head.dims == [256, 256, 108]
    assert head.shape == (108, 256, 256)
    assert head.spacing == pytest.approx([0.957, 0.957, 1.5], abs=1e-3)
    assert head.dtype == np.int16
    lo, hi = head.value_range
    assert lo < -500 < 1000 < hi  # Hounsfield units: air to bone
    assert "256 x 256 x 108" in head.describe()


def test_voxels_are_a_view_of_the_cpp_buffer(head):
    voxels = head.voxels
    assert voxels.shape == head.shape and voxels.dtype == np.int16
    assert voxels.__array_interface__["data"][0] == head.buffer_address
    assert not voxels.flags.owndata and voxels.flags.c_contiguous
    assert voxels.base is head
    # Indexing [z, y, x] reads the voxel C++ reads at (x, y, z).
    for x, y, z in [(0, 0, 0), (128, 100, 54), (255, 255, 107)]:
        assert voxels[z, y, x] == head.value_at(x, y, z)


def test_writing_through_the_view_is_seen_by_cpp():
    volume = sortlast.Volume.from_array(np.zeros((4, 5, 6), dtype=np.uint16))
    view = volume.voxels
    view[3, 2, 1] = 777
    assert volume.value_at(1, 2, 3) == 777
    view[...] = 9
    assert volume.value_at(5, 4, 3) == 9
    assert volume.voxels.__array_interface__["data"][0] == view.__array_interface__["data"][0]


def test_view_keeps_the_volume_alive():
    volume = sortlast.Volume.from_array(np.arange(24, dtype=np.float32).reshape(2, 3, 4))
    view = volume.voxels
    del volume
    gc.collect()
    assert view[1, 2, 3] == 23.0 and view.base.value_at(3, 2, 1) == 23.0


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.int16, np.float32])
def test_from_array_takes_the_four_scalar_types(dtype):
    data = (np.arange(2 * 3 * 4) % 50).astype(dtype).reshape(2, 3, 4)
    volume = sortlast.Volume.from_array(data, spacing=(0.5, 1.0, 2.0), name="ramp")
    assert volume.dtype == np.dtype(dtype)
    assert volume.dims == [4, 3, 2] and volume.spacing == [0.5, 1.0, 2.0]
    assert np.array_equal(volume.voxels, data)
    assert volume.value_range == (0.0, 23.0)
    # The volume holds its own copy of the array.
    assert volume.buffer_address != data.__array_interface__["data"][0]


@pytest.mark.parametrize("dtype", [np.float64, np.int32, np.int8, np.dtype(">u2"), bool])
def test_from_array_refuses_other_dtypes(dtype):
    with pytest.raises(TypeError, match="uint8, uint16, int16 or float32"):
        sortlast.Volume.from_array(np.zeros((2, 2, 2), dtype=dtype))


def test_from_array_refuses_bad_shapes_and_layouts():
    with pytest.raises(ValueError, match="3-D"):
        sortlast.Volume.from_array(np.zeros((4, 4), dtype=np.uint8))
    with pytest.raises(ValueError, match="C-contiguous"):
        sortlast.Volume.from_array(np.zeros((4, 4, 4), dtype=np.uint8)[:, :, ::2])
    with pytest.raises(ValueError, match="C-contiguous"):
        sortlast.Volume.from_array(np.asfortranarray(np.zeros((2, 3, 4), dtype=np.uint8)))
    with pytest.raises(sortlast.UserError, match="spacing"):
        sortlast.Volume.from_array(np.zeros((2, 2, 2), dtype=np.uint8), spacing=(1, 0, 1))
    with pytest.raises(sortlast.UserError, match="window"):
        sortlast.Volume.from_array(np.zeros((2, 2, 2), dtype=np.uint8), window=(3, 3))


def test_from_array_refuses_non_finite_floats():
    data = np.zeros((2, 3, 4), dtype=np.float32)
    data[1, 2, 0] = np.nan
    with pytest.raises(sortlast.UserError, match="Volume.from_array"):
        sortlast.Volume.from_array(data)


def test_generators_are_lazy_sources():
    source = sortlast.open_dataset("supernova", size=24, seed=3)
    assert type(source) is sortlast.VolumeSource and not source.in_memory
    assert source.dims == [24, 24, 24]
    values = source.normalised()
    assert values.shape == (24, 24, 24) and values.dtype == np.float32
    assert 0.0 <= values.min() < values.max() <= 1.0
    with pytest.raises(AttributeError):
        source.voxels  # noqa: B018


def test_normalised_applies_the_window():
    field = smooth_field((9, 8, 7))
    volume = sortlast.Volume.from_array(field * 10, window=(0.0, 5.0))
    expected = np.clip(field * 10 / 5.0, 0, 1)
    assert np.allclose(volume.normalised(), expected, atol=1e-6)
    volume.set_window(0.0, 10.0)
    assert volume.window == (0.0, 10.0)
    assert np.allclose(volume.normalised(), field, atol=1e-6)


def test_bad_dataset_options_name_the_key():
    with pytest.raises(sortlast.UserError, match="size"):
        sortlast.open_dataset("supernova", size=0)
    with pytest.raises(sortlast.UserError, match="colour"):
        sortlast.open_dataset("supernova", colour="red")
    assert "resample" in sortlast.dataset_keys()
