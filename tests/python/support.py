"""Helpers of the Python tests: the sortlast package of the build tree, the C++ tests' volume
and transfer function, and a small experiment file."""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from experiments.build_tree import import_sortlast

ROOT = Path(__file__).resolve().parents[2]
BUILD = Path(os.environ.get("SORTLAST_BUILD", ROOT / "build"))

# The venv normally finds the package through bootstrap.sh's .pth file; a bare checkout with a
# build tree works too.
sortlast = import_sortlast(BUILD)


def smooth_field(dims: tuple[int, int, int]) -> np.ndarray:
    """The C++ tests' smooth_volume (tests/cpp/test_support.h) as float32 [z, y, x] in [0, 1]."""
    nx, ny, nz = dims
    z, y, x = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    fx, fy, fz = x / nx, y / ny, z / nz
    r = np.sqrt((fx - 0.5) ** 2 + (fy - 0.5) ** 2 + (fz - 0.5) ** 2)
    s = (0.55 - 0.8 * r + 0.12 * np.sin(11 * fx + 3 * fz) * np.cos(9 * fy)
         + 0.05 * np.sin(31 * fz + 7 * fx))
    return np.ascontiguousarray(np.clip(s, 0.0, 1.0).astype(np.float32))


def shells_tf(core_opacity: float = 0.6):
    """The C++ tests' shells_tf: two thin shells and a dense core over values in [0, 1]."""
    return sortlast.TransferFunction(
        [(0.20, 0.2, 0.4, 1.0, 0.0), (0.25, 0.2, 0.4, 1.0, 0.10), (0.30, 0.2, 0.4, 1.0, 0.0),
         (0.38, 0.9, 0.5, 0.2, 0.0), (0.42, 0.9, 0.5, 0.2, 0.25), (0.46, 0.9, 0.5, 0.2, 0.0),
         (0.50, 1.0, 1.0, 0.9, 0.0), (0.60, 1.0, 1.0, 0.9, core_opacity)],
        unit_length_mm=1.0,
    )


SMOKE_SWEEP = """<?xml version="1.0"?>
<experiment name="py-sweep">
  <dataset generator="supernova" size="{size}" seed="1"/>
  <transfer_function preset="isosurfaces" centres="0.5 0.8 1.1 1.4" half_width="0.06"
                     opacity="0.15" unit_length="1"/>
  <camera projection="perspective" fov="30" azimuth="30" elevation="20"/>
  <image width="{width}" height="{height}"/>
  <render step="0.5" brick_size="16"/>
  <cluster platform="{platform}" cores_per_node="2"/>
  <sweep>
    <param name="cluster@nodes" values="{nodes}"/>
    <param name="occlusion@enabled" values="off on"/>
  </sweep>
</experiment>
"""


def write_experiment(directory: Path, nodes: str = "1 2 3 4 5 6 7 8", size: int = 48,
                     width: int = 64, height: int = 48) -> Path:
    """experiments/smoke.xml's scene swept over `nodes` x occlusion off/on."""
    path = directory / "sweep.xml"
    path.write_text(SMOKE_SWEEP.format(size=size, width=width, height=height, nodes=nodes,
                                       platform=ROOT / "platforms" / "paper-cluster-32.xml"))
    return path


def not_empty(image: np.ndarray) -> bool:
    return float(image[..., 3].sum()) > 1.0 and math.isfinite(float(image.sum()))


def assert_same_frame(a: np.ndarray, b: np.ndarray) -> None:
    """Equal frames, one of them read from EXR: colour bit-identical; alpha up to the rounding
    of its trip through the transmittance the kernel stores (alpha = 1 - (1 - alpha))."""
    assert a.shape == b.shape
    assert np.array_equal(a[..., :3], b[..., :3])
    assert np.max(np.abs(a[..., 3] - b[..., 3])) <= 1.2e-7
