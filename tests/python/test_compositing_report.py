"""experiments/compositing_report.py on a tiny run of compositing.xml (every algorithm and auto
on 4 nodes of a 32^3 volume, occlusion off and on: 10 configurations, seconds): the section has
its answer, the planner's hit rate and a row per configuration, the plot and CSV exist, and the
auto rows name the planner's choice with its predictions. Structure, not timings."""

from __future__ import annotations

import csv

import support  # noqa: F401  (the build tree's sortlast)

from experiments import compositing_report

TINY = ["cluster@nodes=4", "camera@fov=40", "compositing@encoding=raw",
        "cluster@platform=platforms/paper-cluster-1024.xml", "dataset@size=32",
        "image@width=64", "image@height=48"]


def test_compositing_report_from_a_tiny_run(tmp_path, monkeypatch):
    monkeypatch.chdir(support.ROOT)  # --set paths are relative to the current directory
    args = ["--out", str(tmp_path), "--jobs", "2"] + [a for s in TINY for a in ("--set", s)]
    assert compositing_report.main(args) == 0
    md = (tmp_path / "compositing.md").read_text(encoding="utf-8")
    assert "**The answer.**" in md
    assert "fastest fixed algorithm" in md
    assert "within 5% of the fastest fixed algorithm in" in md and "of 2 configurations" in md
    assert "**Occlusion** multiplies the frame time" in md
    assert (tmp_path / "compositing-none.png").stat().st_size > 0
    with open(tmp_path / "compositing.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert [(r["nodes"], r["occlusion"]) for r in rows] == [("4", "off"), ("4", "on")]
    for r in rows:
        assert all(float(r[f"{a} ms"]) > 0 for a in ("direct-send", "binary-swap", "radix-k",
                                                     "tree", "auto"))
        assert r["auto chose"].split(" ")[0] in compositing_report.ALGORITHMS
    run = compositing_report.json_rows(tmp_path / "run")
    auto = [r for r in run if r["planner"] == "auto"]
    assert len(auto) == 2 and len(run) == 10
    for r in auto:
        predictions = dict(c.split("=") for c in r["planner_candidates"].split(";"))
        assert r["algorithm"] in predictions
        assert float(predictions[r["algorithm"]]) == r["planner_predicted_s"]
        assert r["planner_predicted_s"] == min(float(v) for v in predictions.values())
