"""The Python tools in experiments/: sweep.py (built on run_experiment) and plotting.py."""

from __future__ import annotations

import csv
import io
import json
import subprocess
import sys

import pytest
from support import ROOT, write_experiment

import sortlast

PAPER = """  <paper source="test values">
    <value processors="4" occlusion="on" quantity="speedup" value="3.5"/>
    <value processors="64" occlusion="on" quantity="speedup" value="20"/>
  </paper>
</experiment>"""


@pytest.fixture
def results_dir(tmp_path):
    path = write_experiment(tmp_path, nodes="1 2 4")
    path.write_text(path.read_text().replace("</experiment>", PAPER))
    sortlast.run_experiment(path, out=tmp_path / "out", jobs=2)
    return tmp_path / "out"


def run_sweep(*args):
    return subprocess.run([sys.executable, "-m", "experiments.sweep", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT)


def test_sweep_writes_the_rows_of_run_experiment(tmp_path):
    path = write_experiment(tmp_path, nodes="1 2 3")
    done = run_sweep(path, "--out", tmp_path / "sweep", "--jobs", "2", "--set", "image@width=40")
    assert done.returncode == 0, done.stderr
    assert "6/6" in done.stderr  # the progress display reached the end
    assert f"{tmp_path / 'sweep'}/results.csv" in done.stdout
    written = json.loads((tmp_path / "sweep" / "results.json").read_text())
    direct = sortlast.run_experiment(path, {"image@width": 40})
    strip = lambda rows: [{k: v for k, v in r.items() if not k.startswith("host_")} for r in rows]
    assert strip(written["rows"]) == strip(direct)


def test_sweep_reports_errors_and_needs_out_to_resume(tmp_path):
    path = write_experiment(tmp_path, nodes="1")
    bad = run_sweep(path, "--out", tmp_path / "o", "--set", "cluster@nodes=0")
    assert bad.returncode == 2 and "cluster@nodes" in bad.stderr
    assert run_sweep(path, "--resume").returncode == 2


def test_series_and_paper_points(plotting, results_dir):
    results = plotting.load_results(results_dir)
    lines = plotting.series(results, "frame_time_s")
    assert list(lines) == [(("occlusion", "off"),), (("occlusion", "on"),)]
    xs, ys = lines[(("occlusion", "on"),)]
    assert xs == [2, 4, 8] and all(y > 0 for y in ys)
    points = plotting.paper_points(results, "speedup")
    assert (( ("occlusion", "on"),), 4, 3.5, "test values") in points
    assert any(px == 64.0 for _, px, _, _ in points)  # matches no row: placed by its conditions


def test_plots_are_png_files(plotting, results_dir, tmp_path):
    results = plotting.load_results(results_dir / "results.json")
    for plot in (plotting.plot_frame_time, plotting.plot_speedup):
        path = plot(results, tmp_path / "plots" / f"{plot.__name__}.png")
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5000


def test_tables_carry_the_paper_values(plotting, results_dir):
    results = plotting.load_results(results_dir)
    header, rows = plotting.table_rows(results)
    assert header == ["nodes", "processors", "occlusion", "frame_time_s", "speedup",
                      "paper speedup", "rel. error speedup"]
    matched = [r for r in rows if r[5] is not None]
    assert len(matched) == 1 and matched[0][1] == 4 and matched[0][2] == "on"
    assert matched[0][6] == pytest.approx((matched[0][4] - 3.5) / 3.5)
    markdown = plotting.table_markdown(results)
    assert markdown.splitlines()[0].startswith("| nodes | processors | occlusion |")
    assert len(markdown.splitlines()) == 2 + len(results["rows"])
    parsed = list(csv.reader(io.StringIO(plotting.table_csv(results))))
    assert parsed[0] == header and float(parsed[1][3]) == results["rows"][0]["frame_time_s"]


def test_plotting_command_line(plotting, results_dir, tmp_path):
    assert plotting.main([str(results_dir), "--out", str(tmp_path / "report"),
                          "--quantity", "frame_time_s", "--quantity", "bytes_sent"]) == 0
    for name in ("frame_time.png", "bytes_sent.png", "table.md", "table.csv"):
        assert (tmp_path / "report" / name).stat().st_size > 0
    with pytest.raises(SystemExit):
        plotting.main([str(results_dir), "--quantity", "no_such_column"])
