"""Fixtures of the Python tests (helpers in support.py)."""

from __future__ import annotations

from pathlib import Path

import pytest
from support import BUILD, smooth_field  # first: it makes the build tree's sortlast importable

import sortlast


@pytest.fixture(scope="session")
def cli() -> Path:
    """The `sortlast` executable of the same build."""
    exe = BUILD / "sortlast"
    if not exe.exists():
        pytest.fail(f"{exe} is missing: build the project first (bash bootstrap.sh build)")
    return exe


@pytest.fixture(scope="session")
def plotting():
    """experiments/plotting.py."""
    from experiments import plotting
    return plotting


@pytest.fixture
def smooth_volume():
    """37x29x23 voxels (divisible by no brick size), anisotropic spacing, window [0, 1]."""
    return sortlast.Volume.from_array(smooth_field((37, 29, 23)), spacing=(1.0, 1.2, 0.8),
                                      window=(0.0, 1.0), name="smooth")
