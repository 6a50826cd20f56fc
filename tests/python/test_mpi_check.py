"""experiments/mpi_check.py on the MPI test scene with 1 and 2 ranks: the table joins every
measured configuration with its simulation, the traffic without occlusion is the simulator's,
and a second invocation resumes from the finished runs. Structure, not timings."""

from __future__ import annotations

import csv
import shutil

import pytest
from support import BUILD, ROOT

from experiments import mpi_check

pytestmark = pytest.mark.skipif(shutil.which("mpirun") is None, reason="OpenMPI not installed")


def test_mpi_check_joins_measured_and_simulated_rows(tmp_path):
    args = ["--out", str(tmp_path), "--ranks", "1", "2", "--rounds", "2", "--repeats", "1",
            "--experiment",
            str(ROOT / "tests" / "mpi" / "mpi-small.xml"), "--cost-model", "shipped",
            "--sortlast", str(BUILD / "sortlast")]
    assert mpi_check.main(args) == 0
    with open(tmp_path / "mpi_check.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 8  # 2 rank counts x compression x occlusion
    assert {(r["ranks"], r["compression"], r["occlusion"]) for r in rows} == {
        (n, c, o) for n in ("1", "2") for c in ("none", "lzo") for o in ("off", "on")}
    assert {r["algorithm"] for r in rows} == {"direct-send"}
    for r in rows:
        assert float(r["measured_frame_s"]) > 0 and float(r["simulated_frame_s"]) > 0
        assert float(r["measured_min_s"]) <= float(r["measured_frame_s"])
        if r["occlusion"] == "off":  # no spans: the same fragments and tiles
            assert r["measured_bytes_sent"] == r["simulated_bytes_sent"]
    md = (tmp_path / "mpi_check.md").read_text(encoding="utf-8")
    assert "within a machine: latency" in md
    assert "of this machine's core time during the measurements" in md
    assert md.count("\n| 2 |") == 4
    # Each launch's memory latency probe is kept beside its results, and the rounds in quiet
    # spells are reported apart.
    probes = {d.name: float((d / mpi_check.PROBE_FILE).read_text())
              for d in tmp_path.glob("measured-*-round-*")}
    assert len(probes) == 4 and all(p > 0 for p in probes.values())
    assert "the quiet ones" in md
    quiet_rounds = [int(r["quiet_rounds"]) for r in rows]
    assert all(0 <= q <= 2 for q in quiet_rounds)
    assert max(quiet_rounds) >= 1  # the least probe's launch is quiet
    for r, q in zip(rows, quiet_rounds):
        if q:
            assert float(r["measured_quiet_frame_s"]) > 0
    # Resumes: nothing is measured again, the probes are those of the launches.
    stamp = (tmp_path / "measured-2-round-2" / "results.json").stat().st_mtime_ns
    assert mpi_check.main(args) == 0
    assert (tmp_path / "measured-2-round-2" / "results.json").stat().st_mtime_ns == stamp
    assert probes == {d.name: float((d / mpi_check.PROBE_FILE).read_text())
                      for d in tmp_path.glob("measured-*-round-*")}
    for r in rows:
        assert r["repeats"] == "2"  # both rounds pooled


def test_mpi_check_runs_each_algorithm_interleaved(tmp_path):
    args = ["--out", str(tmp_path), "--ranks", "2", "--rounds", "1", "--repeats", "1",
            "--experiment", str(ROOT / "tests" / "mpi" / "mpi-small.xml"), "--cost-model",
            "shipped", "--sortlast", str(BUILD / "sortlast"), "--algorithms", "binary-swap",
            "auto"]
    assert mpi_check.main(args) == 0
    for a in ("binary-swap", "auto"):  # each its own runs, on both sides
        for side in ("measured", "simulated"):
            assert (tmp_path / f"{side}-2-{a}" / "results.json").exists()
    with open(tmp_path / "mpi_check.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    # The planner's rows stay its own, even where it picked binary swap (at 2 ranks it picks
    # binary swap or direct send).
    assert sorted((r["algorithm"], r["compression"], r["occlusion"]) for r in rows) == sorted(
        (a, c, o) for a in ("binary-swap", "auto") for c in ("none", "lzo")
        for o in ("off", "on"))
    assert all(r["repeats"] == "1" for r in rows)
    md = (tmp_path / "mpi_check.md").read_text(encoding="utf-8")
    summary = md.split("(per algorithm, medians and fastest: ")[1].split(")")[0]
    assert " and " in summary and "auto " in summary and "binary-swap " in summary
    assert md.count("| binary-swap |") == 4


def test_per_algorithm_counts_rows_within_ten_percent():
    def row(algorithm, median, fastest):
        r = [2, algorithm] + [None] * 13
        r[mpi_check.MEDIAN_ERROR], r[mpi_check.MIN_ERROR] = median, fastest
        return r

    rows = [row("tree", 0.05, 0.01), row("tree", -0.2, 0.09), row("auto", 0.11, None)]
    assert mpi_check.within_bound(rows) == (1, 3, 2, 2)
    assert mpi_check.per_algorithm(rows) == (
        " (per algorithm, medians and fastest: tree 1/2 and 2/2; auto 0/1 and 0/0)")
    assert mpi_check.per_algorithm(rows[:2]) == ""


def test_whole_frame_check_is_read_from_the_cost_models_source(tmp_path):
    model = tmp_path / "cost-model.xml"
    model.write_text('<?xml version="1.0"?>\n<cost_model source="sortlast calibrate, ...; render '
                     'fit over 9 rows: total +0.0 %; whole frames head -4.0 %, nova -20.0 %; '
                     'per-brick RMS 1 us"/>\n', encoding="utf-8")
    text = mpi_check.whole_frame_check(model)
    assert text.endswith("head -4.0 %, nova -20.0 %.")
    older = tmp_path / "older.xml"  # a model calibrated before the check existed
    older.write_text('<cost_model source="sortlast calibrate, ...; total +0.0 %"/>',
                     encoding="utf-8")
    assert mpi_check.whole_frame_check(older) == ""
    assert mpi_check.whole_frame_check(None) == ""
    # Since the frames are fitted too: core time, 1 and 2 threads, and the held-out scenes.
    newer = tmp_path / "newer.xml"
    newer.write_text('<cost_model source="sortlast calibrate, ...; whole frames (core time) '
                     '1 thread head -1.0 %, 2 threads head -2.0 %; held out 1 thread beetle '
                     '+3.0 %; per-brick RMS 1 us"/>', encoding="utf-8")
    text = mpi_check.whole_frame_check(newer)
    assert text.endswith("1 thread head -1.0 %, 2 threads head -2.0 %; held-out scenes "
                         "1 thread beetle +3.0 %.")


def test_quiet_rounds_are_pooled_apart_and_a_slow_round_is_left_out():
    def row(frame_s):
        return {"frame_time_s": frame_s, "frame_time_min_s": frame_s, "frame_time_max_s": frame_s,
                "repeats": 1}

    by_round = {"a": [row(1.0), row(3.0), row(1.2)], "b": [row(2.0), row(6.0), row(2.2)]}
    # Round 2 of both in a slow spell (more than 1.5x the least probe), round 3 of b unknown.
    probes = {"a": [20.0, 90.0, 25.0], "b": [21.0, 95.0, None]}
    quiet, every = mpi_check.quiet_pooled(by_round, probes)
    assert every == [20.0, 90.0, 25.0, 21.0, 95.0, None]
    calm_a, rounds_a = quiet["a"]
    assert rounds_a == 2 and calm_a["frame_time_max_s"] == 1.2 and calm_a["repeats"] == 2
    calm_b, rounds_b = quiet["b"]
    assert rounds_b == 1 and calm_b["frame_time_s"] == 2.0
    # With every round slow but one configuration's, the others have none.
    quiet, _ = mpi_check.quiet_pooled({"a": [row(1.0)], "b": [row(2.0)]},
                                      {"a": [20.0], "b": [80.0]})
    assert list(quiet) == ["a"]


def test_quiet_summary_counts_the_quiet_rounds_errors():
    def row(error):
        r = [2, "direct-send"] + [None] * 17
        r[mpi_check.QUIET_ERROR] = error
        return r

    text = mpi_check.quiet_summary([row(0.05), row(-0.2), row(None)], [20.0, 31.0, None])
    assert "20–31 ns" in text and "1 of 2 are within ±10 %" in text
    assert "median |error| 12.5 %" in text
    assert "no round is told apart" in mpi_check.quiet_summary([row(0.05)], [None, None])
    assert text.endswith(".")
