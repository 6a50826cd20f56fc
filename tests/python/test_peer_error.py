"""The equal-error peer benchmark (experiments/bench/peer_error.py): how it picks each
renderer's step for a target (on synthetic error curves: no VTK needed), the per-renderer step
reaching sortlast's command line, and its --quick run end to end (needs the benchmark extras,
VTK, and the head CT; skipped without them: CI does not install VTK). Structure, not timings."""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
from pathlib import Path

import pytest
from support import BUILD

from experiments.bench import peer_error as pe
from experiments.bench import peer_vtk as pv


class FakeFrames:
    """Frames whose error at a step is curve(step); counts the frames it 'renders'."""

    def __init__(self, curve):
        self.curve, self.rendered = curve, []

    def measure(self, study, reference, who, step, declared):
        pts = study.curves.setdefault(who, {})
        if step not in pts:
            self.rendered.append(step)
            pts[step] = pe.Point(step, self.curve(step), 0.0, 0, declared)
        return pts[step]


def declared_study(frames: FakeFrames, steps) -> pe.Study:
    study = pe.Study((64, 48), 0.0, None)
    for s in steps:
        frames.measure(study, None, "vtk", s, True)
    frames.rendered.clear()
    return study


STEPS = (1.0, 0.5, 0.25, 0.125)


def test_bisection_finds_the_largest_step_meeting_the_target() -> None:
    # RMSE 0.005 + 0.01 step: the target 0.012 is met up to step 0.7, between 0.5 and 1.
    frames = FakeFrames(lambda s: 0.005 + 0.01 * s)
    study = declared_study(frames, STEPS)
    c = pe.step_for_target(argparse.Namespace(bisect=3), frames, study, None, "vtk", 0.012)
    assert c.point.rmse <= 0.012 and not c.at_coarsest
    # three halvings of the log-step bracket [0.5, 1]: within 2^(1/8) below the crossing
    assert 0.7 / 2 ** 0.125 <= c.step <= 0.7
    assert len(frames.rendered) == 3 and all(0.5 < s < 1 for s in frames.rendered)


def test_without_bisection_the_coarsest_declared_step_meeting_it() -> None:
    frames = FakeFrames(lambda s: 0.005 + 0.01 * s)
    study = declared_study(frames, STEPS)
    c = pe.step_for_target(argparse.Namespace(bisect=0), frames, study, None, "vtk", 0.012)
    assert c.step == 0.5 and frames.rendered == []
    # a target met exactly counts as met
    c = pe.step_for_target(argparse.Namespace(bisect=0), frames, study, None, "vtk", 0.01)
    assert c.step == 0.5


def test_a_finer_step_missing_the_target_disqualifies_the_coarser_ones() -> None:
    # met at 0.5, missed again at 0.25 and 0.125: no step from which on it holds
    values = {1.0: 0.02, 0.5: 0.009, 0.25: 0.011, 0.125: 0.011}
    frames = FakeFrames(values.__getitem__)
    study = declared_study(frames, STEPS)
    c = pe.step_for_target(argparse.Namespace(bisect=3), frames, study, None, "vtk", 0.01)
    assert c.step is None and c.point is None
    # a looser target holds at 0.5 and every finer step
    c = pe.step_for_target(argparse.Namespace(bisect=0), frames, study, None, "vtk", 0.0115)
    assert c.step == 0.5


def test_a_target_met_at_the_coarsest_step_is_flagged_and_not_bisected() -> None:
    frames = FakeFrames(lambda s: 0.001 * s)
    study = declared_study(frames, STEPS)
    c = pe.step_for_target(argparse.Namespace(bisect=3), frames, study, None, "vtk", 0.01)
    assert c.step == 1.0 and c.at_coarsest and frames.rendered == []


def test_targets_are_factors_of_vtks_floor_coarse_first() -> None:
    frames = FakeFrames({1.0: 0.03, 0.5: 0.02, 0.25: 0.015, 0.125: 0.016}.__getitem__)
    study = declared_study(frames, STEPS)
    a = argparse.Namespace(targets=None, target_list=None, factor_list=[1.25, 2.0])
    targets, how = pe.choose_targets(a, study)
    assert targets == pytest.approx([0.03, 0.01875])  # the floor is the smallest, not the finest
    assert "1.500e-02" in how and "floor" in how
    a.target_list = [0.01, 0.02]
    assert pe.choose_targets(a, study)[0] == [0.02, 0.01]


def test_sortlast_renders_at_its_own_step() -> None:
    a = argparse.Namespace(size="64x48", azimuth_increment=1.0)
    args = pv.sortlast_args(a, pv.Config(0.5, 2, 0.25), 3)
    assert args[args.index("--step") + 1] == "0.25"
    args = pv.sortlast_args(a, pv.Config(0.5, 2), 3)
    assert args[args.index("--step") + 1] == "0.5"


def test_bad_options_are_refused() -> None:
    for bad in (["--target-factors", "0.9"], ["--steps", "1"], ["--error-size", "4x4"],
                ["--threads", "0"], ["--targets", "-1"]):
        with pytest.raises(SystemExit) as e:
            pe.parse_args(bad)
        assert e.value.code == 2, bad


def vtk_missing() -> str | None:
    if importlib.util.find_spec("vtkmodules") is None:
        return "VTK is not installed (pip install -r requirements-bench.txt; CI does not)"
    if not pv.CRANIUM.exists():
        return f"{pv.CRANIUM} is missing (Debian package invesalius-examples)"
    return None


@pytest.mark.skipif(vtk_missing() is not None, reason=str(vtk_missing()))
def test_quick_run(tmp_path: Path) -> None:
    out = tmp_path / "r.json"
    assert pe.main(["--quick", "--sortlast", str(BUILD / "sortlast"), "--out-dir",
                    str(tmp_path), "--out", str(out), "--out", str(tmp_path / "r.md")]) == 0
    data = json.loads(out.read_text())
    study = data["studies"][0]
    curves = {who: {p["step"]: p for p in pts} for who, pts in study["curves"].items()}
    steps = [2.0, 1.0, 0.5]
    for who in ("vtk", "sortlast"):
        assert all(curves[who][s]["declared"] for s in steps), who
        assert all(0 < curves[who][s]["rmse"] < 1 for s in steps), who
    # sortlast converges to the reference, and faster than VTK's floor
    assert curves["sortlast"][0.5]["rmse"] < curves["sortlast"][2.0]["rmse"] / 2
    floor = min(curves["vtk"][s]["rmse"] for s in steps)
    factors = [2.0, 1.25]  # --quick's
    assert data["targets"] == pytest.approx(sorted((f * floor for f in factors), reverse=True))
    assert data["timing"], data["warnings"]
    for row in data["timing"]:
        for who in ("vtk", "sortlast"):
            assert row[f"{who}_point"]["rmse"] <= row["target_rmse"]
        # the step sortlast printed is the one chosen for it, in mm
        assert math.isclose(row["sortlast_step_mm"],
                            row["sortlast_step_voxel"] * 0.9570312, rel_tol=1e-3)
        argv = row["sortlast_rounds"][0]["argv"]
        assert float(argv[argv.index("--step") + 1]) == row["sortlast_point"]["step"]
        assert row["vtk_over_sortlast"] > 0
    # the same rounds time sortlast at VTK's step too, and the split multiplies back
    assert len(data["why"]) == len(data["timing"])
    for w in data["why"]:
        e = w["equal_step_at_vtk_step"]
        assert e["sortlast_step_voxel"] == e["step_voxel"]
        assert w["segments_ratio"] > 1  # a finer step marches more segments
    assert (tmp_path / "error_vs_step.png").stat().st_size > 1000
    assert "Time at equal error" in (tmp_path / "r.md").read_text()
