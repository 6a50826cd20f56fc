"""The speed-against-error tool's reduced run (experiments/accuracy.py --quick): every study row
is there with finite errors, errors shrink with the step, the float transport stays exact at
every node count while the 8-bit transport's error grows with it, every gradient encoding has
its row, and level of detail stays within its error budget while marching fewer segments.
Structure, not timings."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from experiments import accuracy


@pytest.fixture(scope="module")
def out(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("accuracy")
    assert accuracy.main(["--quick", "--repeats", "1", "--jobs", "2", "--out", str(d)]) == 0
    return d


def rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def test_study_rows_and_convergence(out: Path) -> None:
    study = rows(out / "study.csv")
    assert len(study) == len(accuracy.DATASETS) * len(accuracy.STEPS) * len(accuracy.VARIANTS)
    for name in accuracy.DATASETS:
        pre = {float(r["step_voxels"]): float(r["rmse"]) for r in study
               if r["dataset"] == name and r["classification"] == "preintegrated"
               and r["interpolation"] == "trilinear"}
        assert pre[0.125] < pre[1.0], name
        assert all(0 <= v < 1 for v in pre.values())
    text = (out / "accuracy.md").read_text()
    assert "pre-integration reaches it at step" in text or "does not reach" in text
    assert (out / "speed-error.png").stat().st_size > 1000


def test_float_transport_is_exact_and_8bit_error_grows(out: Path) -> None:
    t = rows(out / "transport.csv")
    floats = [r for r in t if r["transport"] == "float32"]
    eights = sorted((int(r["processors"]), float(r["differing_8bit"]), int(r["max_8bit"]))
                    for r in t if r["transport"] == "rgba8" and r["compression"] == "none")
    assert all(float(r["max_abs"]) <= 1e-5 for r in floats)
    # One node: one quantization, invisible in the final 8-bit frame; more nodes: visible.
    assert eights[0][2] <= 1 and eights[-1][2] > eights[0][2]
    assert eights[-1][1] > eights[0][1]
    assert (out / "transport.png").exists()


def test_gradient_rows_price_each_encoding(out: Path) -> None:
    g = {r["gradient"]: r for r in rows(out / "gradient.csv")}
    assert set(g) == set(accuracy.GRADIENTS)
    assert [int(g[e]["bytes_per_stored_voxel"]) for e in accuracy.GRADIENTS] == [17, 11, 9]
    assert float(g["float32"]["float32_max_abs"]) == 0
    # int16 is within a small fraction of an 8-bit step; octahedral16 (directions interpolated)
    # differs visibly.
    assert 0 < float(g["int16"]["float32_max_abs"]) < 0.5 / 255
    assert float(g["octahedral16"]["float32_max_abs"]) > float(g["int16"]["float32_max_abs"])
    assert "## Compact gradients" in (out / "accuracy.md").read_text()


def test_level_of_detail_stays_within_its_budget(out: Path) -> None:
    lod = rows(out / "lod.csv")
    plain = [r for r in lod if r["lod_levels"] == "0"]
    coarse = [r for r in lod if r["lod_levels"] != "0"]
    assert plain and len(coarse) == len(plain) * len(accuracy.LOD_FACTORS) * len(
        accuracy.LOD_LEVELS)
    assert all(int(r["max_8bit"]) == 0 for r in plain)
    for r in coarse:
        assert int(r["max_8bit"]) <= int(r["lod_levels"]), r
        assert r["bound_holds"] == "True"
    # A larger budget and factor march fewer segments; some rays did go coarse.
    one = {(r["nodes"], r["lod_factor"], r["lod_levels"]): float(r["segment_ratio"])
           for r in coarse}
    for (nodes, factor, levels), ratio in one.items():
        assert ratio < 1, (nodes, factor, levels)
        if levels == "16":
            assert ratio < one[(nodes, factor, "1")]
    assert all(int(r["rays_coarse"]) > 0 for r in coarse)
    assert "## Occlusion-driven level of detail" in (out / "accuracy.md").read_text()
    assert (out / "lod.png").stat().st_size > 1000


def test_an_existing_result_is_not_overwritten(out: Path) -> None:
    assert accuracy.main(["--quick", "--out", str(out)]) == 2
