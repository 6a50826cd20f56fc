"""Timelines from Python: run_experiment(timeline=True) writes them, and experiments/plotting.py
reads them and draws their Gantt charts (or says which line of which file is wrong)."""

from __future__ import annotations

import subprocess
import sys

import pytest
from support import ROOT, write_experiment

import sortlast

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def timelines(tmp_path_factory):
    """A run of 1 and 3 nodes x occlusion off/on with timelines: (out dir, rows)."""
    tmp = tmp_path_factory.mktemp("gantt")
    path = write_experiment(tmp, nodes="1 3")
    rows = sortlast.run_experiment(path, out=tmp / "out", timeline=True)
    return tmp / "out", rows


def run_plotting(*args):
    return subprocess.run([sys.executable, "-m", "experiments.plotting", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT)


def test_every_configuration_has_a_timeline_that_matches_its_row(plotting, timelines):
    out, rows = timelines
    assert len(rows) == 4
    for i, row in enumerate(rows):
        timeline = plotting.load_timeline(sortlast._sortlast._timeline_file(str(out), i))
        assert {r["config"] for r in timeline} == {i}
        nodes = {r["node"] for r in timeline if r["actor"].startswith("render-")}
        assert nodes == set(range(row["nodes"]))
        critical = [r for r in timeline if r["actor"] == "critical"]
        assert sum(r["end_s"] - r["start_s"] for r in critical) == pytest.approx(
            row["frame_time_s"], abs=1e-9)
        assert row["critical_phase"] in {r["phase"] for r in critical}
        assert row["render_imbalance"] >= 1.0
        if row["nodes"] == 1:
            assert row["render_imbalance"] == 1.0


def test_gantt_writes_a_png(plotting, timelines, tmp_path):
    out, _ = timelines
    rows = plotting.load_timeline(out / "timelines" / "config-3.csv")
    png = plotting.plot_gantt(rows, tmp_path / "chart.png")
    data = png.read_bytes()
    assert data.startswith(PNG_SIGNATURE) and len(data) > 10_000
    done = run_plotting("gantt", out / "timelines" / "config-2.csv", "--out", tmp_path / "cli.png")
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "cli.png").read_bytes().startswith(PNG_SIGNATURE)
    with pytest.raises(ValueError, match="frame 7"):
        plotting.plot_gantt(rows, tmp_path / "none.png", frame=7)


@pytest.mark.parametrize("line, complaint", [
    ("0,0,1,comm,scan,0.5,abc", "could not convert"),
    ("0,0,1,comm,scan,0.5", "6 fields"),
    ("0,0,1,comm,lunch,0.1,0.2", "unknown phase"),
    ("0,0,1,waiter,scan,0.1,0.2", "unknown actor"),
    ("0,0,1,comm,scan,0.3,0.2", "start_s <= end_s"),
    ("0,0,x,comm,scan,0.1,0.2", "invalid literal"),
])
def test_a_bad_timeline_names_its_file_and_line(plotting, tmp_path, line, complaint):
    bad = tmp_path / "bad.csv"
    bad.write_text("config,frame,node,actor,phase,start_s,end_s\n"
                   "0,0,0,render-0,render,0,0.1\n" + line + "\n")
    with pytest.raises(plotting.TimelineError, match=complaint) as e:
        plotting.load_timeline(bad)
    assert f"{bad}:3" in str(e.value)
    done = run_plotting("gantt", bad, "--out", tmp_path / "bad.png")
    assert done.returncode == 2
    assert f"{bad}:3" in done.stderr
    assert not (tmp_path / "bad.png").exists()


def test_a_file_that_is_no_timeline_is_refused_at_its_header(plotting, tmp_path):
    results = tmp_path / "results.csv"
    results.write_text("nodes,frame_time_s\n1,0.5\n")
    with pytest.raises(plotting.TimelineError, match=f"{results}:1: header"):
        plotting.load_timeline(results)
    missing = run_plotting("gantt", tmp_path / "missing.csv")
    assert missing.returncode == 2 and "missing.csv" in missing.stderr


def test_timeline_needs_an_output_directory(timelines):
    with pytest.raises(ValueError, match="timeline=True needs out"):
        sortlast.run_experiment(ROOT / "experiments" / "smoke.xml", timeline=True)
