"""The paper's experiments pointed at the real data without editing them: a small generated file
in each format the real datasets come in (the stag beetle's .dat, the supernova's raw float32)
given to table2-beetle.xml and table2-supernova.xml by `--set dataset@file=...` over their
generators (experiments/README.md, "Overrides"), simulated, and the errors for contradictory
dataset keys."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import sortlast

ROOT = Path(__file__).resolve().parents[2]
BEETLE = ROOT / "experiments" / "table2-beetle.xml"
SUPERNOVA = ROOT / "experiments" / "table2-supernova.xml"
# Small enough to simulate in a fraction of a second: 2 nodes of 8^3 bricks, a 32x24 image.
SMALL = {"image@width": 32, "image@height": 24, "render@brick_size": 8, "cluster@nodes": 2,
         "compositing@compression": "lzo", "occlusion@enabled": "on"}
WORK = ("bricks_rendered", "rays_cast", "segments", "pixels_blended", "bytes_sent",
        "frame_time_s")


def work(rows):
    assert len(rows) == 1
    return {k: rows[0][k] for k in WORK}


def write_dat(path: Path, voxels: np.ndarray) -> None:
    """The TU Wien format: uint16 dims x, y, z (little-endian), then the uint16 voxels, x
    fastest. `voxels` is [z, y, x]."""
    nz, ny, nx = voxels.shape
    with open(path, "wb") as f:
        f.write(np.array([nx, ny, nz], "<u2").tobytes())
        f.write(voxels.astype("<u2").tobytes())


def test_a_dat_file_replaces_the_beetle_generator(tmp_path):
    # The generator's own voxels written as a .dat: the file run must equal the generator run
    # bit for bit (same voxels, spacing 1 mm, the same window).
    size = 24
    beetle = sortlast.open_dataset("beetle", size=size, seed=1)
    voxels = np.rint(beetle.normalised() * 4095.0).astype(np.uint16)
    assert voxels.max() > 1900  # cuticle is there to render
    dat = tmp_path / "beetle.dat"
    write_dat(dat, voxels)
    common = {**SMALL, "dataset@window": "0 4095"}
    generated = sortlast.run_experiment(BEETLE, {**common, "dataset@size": size})
    from_file = sortlast.run_experiment(BEETLE, {**common, "dataset@file": str(dat)})
    assert work(from_file) == work(generated)
    assert work(from_file)["segments"] > 0
    # And the file is what was rendered: the insect upside down renders otherwise.
    write_dat(dat, voxels[::-1])
    flipped = sortlast.run_experiment(BEETLE, {**common, "dataset@file": str(dat)})
    assert work(flipped) != work(generated)


def test_a_raw_float32_file_replaces_the_supernova_generator(tmp_path):
    # A raw float32 volume (the supernova's format, 864^3 in the original) given by --set
    # equals the same file written into the experiment by hand; a different volume differs.
    nova = sortlast.open_dataset("supernova", size=(20, 18, 16), seed=1)
    values = (nova.normalised() * np.float32(1.6)).astype("<f4")
    raw = tmp_path / "nova.raw"
    raw.write_bytes(values.tobytes())
    layout = {"dataset@format": "raw", "dataset@dims": "20x18x16", "dataset@type": "float32"}
    by_set = sortlast.run_experiment(SUPERNOVA, {**SMALL, "dataset@file": str(raw), **layout})
    text = SUPERNOVA.read_text().replace(
        '<dataset generator="supernova" size="864" seed="1"/>',
        f'<dataset file="{raw}" format="raw" dims="20 18 16" type="float32"/>')
    assert "nova.raw" in text
    edited = tmp_path / "edited.xml"
    edited.write_text(text.replace("../platforms/", str(ROOT / "platforms") + "/"))
    by_hand = sortlast.run_experiment(edited, SMALL)
    assert work(by_set) == work(by_hand)
    assert work(by_set)["segments"] > 0
    flipped = tmp_path / "flipped.raw"
    flipped.write_bytes(values[::-1].copy().tobytes())
    other = sortlast.run_experiment(SUPERNOVA, {**SMALL, "dataset@file": str(flipped), **layout})
    assert work(other) != work(by_set)


def test_contradictory_dataset_keys_are_refused_naming_both(tmp_path):
    dat = tmp_path / "b.dat"
    write_dat(dat, np.zeros((4, 4, 4), np.uint16))
    with pytest.raises(sortlast.UserError, match=r"--set dataset@size: dataset@size applies only "
                                                 r"to a dataset given by generator=.*"
                                                 r"--set dataset@file\) gives it by file="):
        sortlast.load_experiment(str(BEETLE), {"dataset@file": str(dat), "dataset@size": 64})
    with pytest.raises(sortlast.UserError, match="both say what the dataset is"):
        sortlast.load_experiment(str(BEETLE), {"dataset@file": str(dat),
                                               "dataset@name": "head-ct"})
    # A raw file still needs its layout, named at the --set that gave the file.
    with pytest.raises(sortlast.UserError, match="a raw file needs dims"):
        sortlast.load_experiment(str(SUPERNOVA), {"dataset@file": str(dat),
                                                  "dataset@format": "raw"})
