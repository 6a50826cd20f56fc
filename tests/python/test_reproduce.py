"""The reproduction's reduced version (experiments/reproduce.py --quick): every paper experiment
runs, the report holds every paper number next to a simulated value, the claims are checked,
the figures and final frames exist, the runs' invariants hold, and a second invocation resumes
from the finished runs instead of simulating again. Structure and invariants, not timings."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from support import ROOT

from experiments import reproduce


@pytest.fixture(scope="module")
def report(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("report")
    # The bands run in test_bands.py (one dataset: CI time).
    args = ["--quick", "--no-host", "--no-accuracy", "--no-mpi", "--no-bands", "--jobs", "2",
            "--out",
            str(out)]
    assert reproduce.main(args) == 0
    return out


def paper_values() -> int:
    """Every <value> of the experiments' <paper> elements."""
    total = 0
    for e in reproduce.EXPERIMENTS:
        text = (ROOT / "experiments" / e.file).read_text()
        total += text.count("<value ")
    return total


def test_every_paper_number_has_a_simulated_value(report: Path) -> None:
    with open(report / "tables" / "paper.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == paper_values() >= 18
    for r in rows:
        assert r["simulated"] not in ("", "None"), r
        assert float(r["paper"]) > 0
    sources = {r["source"] for r in rows}
    assert {"Table 2", "Section 4 (single node)", "Section 4 (shading skip)"} <= sources


def test_report_starts_with_how_far_each_source_is(report: Path) -> None:
    lines = (report / "README.md").read_text().splitlines()
    head = "\n".join(lines[:12])
    for source in ("Table 2", "Section 4 (single node)", "Section 4 (shading skip)",
                   "Qualitative claims"):
        assert f"**{source}**" in head


def test_claims_are_checked_rows(report: Path) -> None:
    with open(report / "tables" / "claims.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    claims = " ".join(r["claim"] for r in rows)
    for words in ("compression helps the beetle", "compression does not help the supernova",
                  "occlusion speeds up every processor count (head)", "15 % opacity",
                  "occlusion pixels exchanged"):
        assert words in claims
    assert all(r["holds"] in ("yes", "no") for r in rows)


def test_figures_and_frames_exist(report: Path) -> None:
    plots = {p.name for p in (report / "plots").glob("*.png")}
    for n in range(5, 13):
        assert any(p.startswith(f"fig{n}-") for p in plots), n
    for name in ("supernova", "beetle", "head"):
        png = report / "images" / f"{name}.png"
        assert png.stat().st_size > 100
    text = (report / "README.md").read_text()
    for p in plots:
        assert f"plots/{p}" in text


def test_where_the_time_goes_explains_every_table2_cell(report: Path) -> None:
    text = (report / "README.md").read_text()
    section = text.split("## Where the time goes (Table 2)")[1].split("\n## ")[0]
    for e in reproduce.EXPERIMENTS:
        if not e.name.startswith("table2-"):
            continue
        rows = json.loads((report / "runs" / e.name / "results.json").read_text())["rows"]
        # One line per configuration, each naming its critical phase, and one Gantt chart.
        block = section.split(f"### {e.title}")[1].split("###")[0]
        lines = [l for l in block.splitlines() if l.startswith("| ") and "explanation" not in l]
        assert len(lines) == len(rows), e.name
        for line, row in zip(lines, rows):
            assert f"| {row['critical_phase']} |" in line and row["render_imbalance"] >= 1
        assert (report / "plots" / f"gantt-{e.name}.png").stat().st_size > 1000
        timelines = list((report / "runs" / e.name / "timelines").glob("config-*.csv"))
        assert len(timelines) == len(rows)


def test_runs_keep_their_invariants(report: Path) -> None:
    for e in reproduce.EXPERIMENTS:
        results = json.loads((report / "runs" / e.name / "results.json").read_text())
        assert results["rows"], e.name
        for row in results["rows"]:
            assert row["bytes_sent"] == row["bytes_received"], (e.name, row)
            assert row["frame_time_s"] > 0 and row["speedup"] > 0
            if row["occlusion"] == "off":
                assert row["occlusion_span_pixels"] == 0
        assert not (report / "runs" / e.name / "journal.jsonl").exists()


def test_a_second_invocation_resumes_from_the_finished_runs(report: Path, capsys) -> None:
    before = {e.name: (report / "runs" / e.name / "results.json").read_bytes()
              for e in reproduce.EXPERIMENTS}
    # The bands run in test_bands.py (one dataset: CI time).
    args = ["--quick", "--no-host", "--no-accuracy", "--no-mpi", "--no-bands", "--jobs", "2",
            "--out",
            str(report)]
    assert reproduce.main(args) == 0
    err = capsys.readouterr().err
    assert err.count("done before") == len(reproduce.EXPERIMENTS)
    for e in reproduce.EXPERIMENTS:
        assert (report / "runs" / e.name / "results.json").read_bytes() == before[e.name]


def test_report_says_what_limits_each_table2_value(report: Path) -> None:
    text = (report / "README.md").read_text()
    assert "### What keeps Table 2 from the paper" in text
    section = text.split("### What keeps Table 2 from the paper", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ") and
            not line.startswith("| dataset")]
    # One row per Table 2 speedup: three datasets, three cells each.
    assert len(rows) == 9
    for line in rows:
        cells = [c.strip() for c in line.strip("|").split("|")]
        speedup, balanced, free = float(cells[3]), float(cells[7]), float(cells[8])
        # Removing a cost never slows the frame.
        assert balanced >= speedup and free >= speedup
