"""The future-work comparison's reduced run (experiments/future_work.py --quick): every scene x
network x node count x variant has its row, scheduling and propagation leave the 8-bit frame as
the baseline's, level of detail stays within its budget with rays gone coarse, the report has
its answers and plots, and a finished run's directory is not overwritten. Structure, not
timings."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from experiments import future_work


@pytest.fixture(scope="module")
def out(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("future-work")
    assert future_work.main(["--quick", "--jobs", "2", "--out", str(d)]) == 0
    return d


@pytest.fixture(scope="module")
def rows(out: Path) -> list[dict]:
    with open(out / "future_work.csv", newline="") as f:
        return list(csv.DictReader(f))


def test_every_row_exists(rows: list[dict]) -> None:
    got = {(r["scene"], r["network"], int(r["nodes"]), r["variant"]) for r in rows}
    want = {(s, n, int(k), v) for s in future_work.QUICK_SCENES for n in future_work.NETWORKS
            for k in future_work.QUICK_NODES for v in future_work.VARIANTS.values()}
    assert got == want
    assert len(rows) == len(want)
    for r in rows:
        assert float(r["frame_time_s"]) > 0 and float(r["speedup"]) > 0
        assert 0 < float(r["reference_rmse"]) < 1


def test_schedule_and_propagation_are_exact(rows: list[dict]) -> None:
    exact = [r for r in rows if r["variant"] in ("baseline", "schedule", "propagation",
                                                 "schedule+propagation")]
    assert exact
    for r in exact:
        assert int(r["baseline_max_8bit"]) == 0, r
        assert r["claim_holds"] == "True"


def test_lod_within_budget_and_coarse(rows: list[dict]) -> None:
    lod = [r for r in rows if r["lod"] == "transmittance"]
    assert {r["variant"] for r in lod} == {"lod", "propagation+lod", "combined",
                                           "combined-direct"}
    for r in lod:
        assert int(r["baseline_max_8bit"]) <= future_work.LOD_LEVELS, r
        assert int(r["rays_coarse"]) > 0, r
    assert all(int(r["rays_coarse"]) == 0 for r in rows if r["lod"] == "off")


def test_report_and_plots(out: Path) -> None:
    text = (out / "future_work.md").read_text()
    assert "# The paper's future work, side by side" in text
    assert "The claims hold" in text
    for idea in future_work.IDEAS:
        assert f"### {idea}" in text
        assert (out / f"{idea}.png").stat().st_size > 1000
    assert text.count("configurations, is as much slower in") == 5  # one answer per variant


def test_second_run_refused(out: Path) -> None:
    before = (out / "future_work.md").read_text()
    assert future_work.main(["--quick", "--jobs", "2", "--out", str(out)]) == 2
    assert (out / "future_work.md").read_text() == before


def test_bad_input_writes_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    with pytest.raises(SystemExit) as e:
        future_work.main(["--out", str(tmp_path / "x"), "--no-such-option"])
    assert e.value.code == 2
    assert future_work.main(["--out", str(tmp_path / "y"), "--jobs", "0"]) == 2
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
    monkeypatch.setattr(future_work, "EXPERIMENTS", tmp_path / "nowhere")
    assert future_work.main(["--quick", "--out", str(tmp_path / "z")]) == 2
    assert not (tmp_path / "z").exists()


def test_reference_scene_takes_the_named_transfer_function(tmp_path: Path) -> None:
    from xml.etree import ElementTree

    from experiments import generated

    xml = future_work.EXPERIMENTS / "future-work.xml"
    for sets, opacity in (([], "0.08"), (["transfer_function=tf15"], "0.15")):
        scene = generated.as_scene(xml, sets, tmp_path / "scene.xml")
        tf = ElementTree.parse(scene).getroot().find("transfer_function")
        assert tf.get("opacity") == opacity and tf.get("name") is None
    with pytest.raises(ValueError, match="tf99"):
        generated.as_scene(xml, ["transfer_function=tf99"], tmp_path / "bad.xml")
