"""experiments/scaling.py on a tiny study (a 64^3 volume in 8^3 bricks on 64 and 128 nodes of
both 4096-node platforms, 32x32 frames, direct send without compression, occlusion on only up
to 64 nodes; weak points 32^3 on 64 and 64^3 on 128), and its verdicts on made-up gains.
Structure, not timings."""

from __future__ import annotations

import csv

import support  # noqa: F401  (the build tree's sortlast)

from experiments import scaling

TINY = ["image@width=32", "image@height=32", "dataset@size=64", "render@brick_size=8",
        "compositing@compression=none", "compositing@algorithm=direct-send"]


def test_scaling_study_from_a_tiny_run(tmp_path, monkeypatch):
    monkeypatch.chdir(support.ROOT)
    args = ["--out", str(tmp_path), "--nodes", "64", "128", "--weak", "32:64", "64:128",
            "--occlusion-up-to", "64", "--jobs", "2"] + [a for s in TINY for a in ("--set", s)]
    assert scaling.main(args) == 0
    md = (tmp_path / "scaling.md").read_text(encoding="utf-8")
    assert "**Where occlusion stops paying**" in md and "**Weak scaling.**" in md
    for png in ("scaling-strong.png", "scaling-weak.png"):
        assert (tmp_path / png).stat().st_size > 0
    with open(tmp_path / "scaling.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    strong = [r for r in rows if r["study"] == "strong"]
    weak = [r for r in rows if r["study"] == "weak"]
    # 2 platforms x occlusion (off and on at 64, off at 128); one algorithm and compression.
    assert len(strong) == 4 + 2
    assert {r["occlusion"] for r in strong if r["nodes"] == "128"} == {"off"}
    assert sorted({(r["volume"], r["nodes"]) for r in weak}) == [("32", "64"), ("64", "128")]
    assert {r["platform"] for r in rows} == {"paper-cluster-4096", "ib-edr-cluster-4096"}
    # The user's dataset@size is replaced by each weak point's own.
    assert scaling.with_overrides(["dataset@size=64", "image@width=32"], dataset__size=32) == [
        "image@width=32", "dataset@size=32"]


def test_stops_paying_reads_the_last_count_where_a_feature_pays():
    gains = {("gige", "*", 64): 1.10, ("gige", "*", 128): 1.02, ("gige", "*", 256): 0.97,
             ("gige", "*", 512): 0.95, ("ib", "*", 64): 0.99, ("ib", "*", 128): 0.98,
             ("edr", "*", 64): 1.01, ("edr", "*", 128): 1.2}
    lines = scaling.stops_paying(gains)
    assert lines[0].startswith("- edr: pays up to the largest count")
    assert lines[1].startswith("- gige: stops paying from 256 nodes")
    assert lines[2].startswith("- ib: never pays")
    assert scaling.efficiency({64: {"frame_time_s": 1.0}, 128: {"frame_time_s": 0.625}}) == {
        64: 1.0, 128: 0.8}
