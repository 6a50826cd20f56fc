"""sortlast.compare and `sortlast compare`: a user's measurements against simulated results.csv,
with repetitions summarised, keys on one side listed, bad files refused with file, line and
column, outputs written whole or not at all, and the paper comparison's join unchanged."""

from __future__ import annotations

import csv
import math
import statistics
import subprocess
from pathlib import Path

import pytest
from support import write_experiment

import sortlast
from experiments import plotting, reproduce

PAPER = """  <paper source="test values">
    <value processors="4" occlusion="on" quantity="speedup" value="3.5"/>
    <value nodes="2.0" occlusion="off" quantity="frame_time_s" value="0.01"/>
    <value processors="64" occlusion="on" quantity="speedup" value="20"/>
  </paper>
</experiment>"""


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> Path:
    """A simulated sweep: nodes 1, 2, 4 x occlusion off, on (paper values attached)."""
    tmp = tmp_path_factory.mktemp("compare")
    path = write_experiment(tmp, nodes="1 2 4")
    path.write_text(path.read_text().replace("</experiment>", PAPER))
    sortlast.run_experiment(path, out=tmp / "out", jobs=2)
    return tmp / "out"


def simulated(results: Path) -> dict:
    with open(results / "results.csv", newline="") as f:
        return {(r["nodes"], r["occlusion"]): float(r["frame_time_s"]) for r in csv.DictReader(f)}


def write_csv(path: Path, header: list[str], rows: list[list]) -> Path:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)
    return path


def measured_csv(tmp: Path, results: Path) -> tuple[Path, dict]:
    """Three repetitions per key around the simulation; (4, on) not measured, (8, off) not
    simulated; a notes column the join ignores; nodes written as 2.0 once."""
    sim = simulated(results)
    reps = {}
    rows = []
    for (n, o), t in sim.items():
        if (n, o) == ("4", "on"):
            continue
        reps[(n, o)] = [t * 1.10, t * 0.95, t * 1.30]
        rows += [[("2.0" if n == "2" and i == 0 else n), o, v, f"run {i}"]
                 for i, v in enumerate(reps[(n, o)])]
    rows.append(["8", "off", 0.5, "extra"])
    path = write_csv(tmp / "measured.csv", ["nodes", "occlusion", "frame_time_s", "notes"], rows)
    return path, reps


def test_repetitions_are_summarised_and_one_sided_keys_listed(results, tmp_path):
    path, reps = measured_csv(tmp_path, results)
    sim = simulated(results)
    frame = sortlast.compare(path, results, on="nodes,occlusion", out=tmp_path / "cmp")
    by_key = {(r["nodes"], r["occlusion"]): r for r in frame.to_dict("records")}
    assert set(by_key) == set(sim) | {("8", "off")}
    for key, values in reps.items():
        r = by_key[key]
        assert r["status"] == "both" and r["repetitions"] == 3
        assert r["measured"] == pytest.approx(statistics.median(values))
        assert (r["measured_min"], r["measured_max"]) == (min(values), max(values))
        assert r["simulated"] == sim[key]
        assert r["rel_error"] == pytest.approx((sim[key] - r["measured"]) / r["measured"])
    assert by_key[("4", "on")]["status"] == "simulated only"
    assert math.isnan(by_key[("4", "on")]["measured"])
    assert by_key[("8", "off")]["status"] == "measured only"
    md = (tmp_path / "cmp" / "compare.md").read_text()
    errors = [abs(r["rel_error"]) for r in by_key.values() if r["status"] == "both"]
    head = md.split("\n| ")[0]
    assert (f"**5 keys on both sides: median |error| {statistics.median(errors) * 100:.1f} %, "
            f"max |error| {max(errors) * 100:.1f} %**") in head
    assert "Measured but not simulated (1):\n\n- nodes=8, occlusion=off" in md
    assert "Simulated but not measured (1):\n\n- nodes=4, occlusion=on" in md
    assert "`notes`" in md
    with open(tmp_path / "cmp" / "compare.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 7 and {r["status"] for r in rows} == {"both", "measured only",
                                                              "simulated only"}
    assert (tmp_path / "cmp" / "compare.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_command_line_refuses_to_overwrite_and_writes_nothing_on_bad_input(
        cli, results, tmp_path):
    path, _ = measured_csv(tmp_path, results)
    out = tmp_path / "cmp"

    def run(*args):
        return subprocess.run([str(cli), "compare", str(path), str(results), "--on",
                               "nodes,occlusion", "--out", str(out), *args],
                              capture_output=True, text=True)

    first = run()
    assert first.returncode == 0, first.stderr
    assert "measured only: nodes=8, occlusion=off" in first.stdout
    stamp = (out / "compare.csv").stat().st_mtime_ns
    again = run()
    assert again.returncode == 2 and "already holds a comparison (compare.csv)" in again.stderr
    assert (out / "compare.csv").stat().st_mtime_ns == stamp
    assert run("--force").returncode == 0
    # A bad value: refused at its line, nothing written in a fresh directory.
    text = path.read_text().splitlines()
    text[3] = text[3].replace(text[3].split(",")[2], "fast")
    path.write_text("\n".join(text) + "\n")
    out = tmp_path / "fresh"
    bad = run()
    assert bad.returncode == 2
    assert f"{path}:4: column 'frame_time_s': 'fast' is not a number" in bad.stderr
    assert not out.exists() or not any(out.iterdir())


def test_units_unknown_columns_and_ambiguous_keys_are_refused(results, tmp_path):
    ms = write_csv(tmp_path / "ms.csv", ["nodes", "occlusion", "frame_time_ms"],
                   [[1, "off", 12.0]])
    with pytest.raises(sortlast.UserError, match=r"ms\.csv: column 'frame_time_ms' is in ms, "
                       r"the quantity 'frame_time_s' in s"):
        sortlast.compare(ms, results, on=["nodes", "occlusion"])
    range_ms = write_csv(tmp_path / "range.csv",
                         ["nodes", "occlusion", "frame_time_s", "frame_time_min_ms"],
                         [[1, "off", 0.012, 11.0]])
    with pytest.raises(sortlast.UserError, match="column 'frame_time_min_ms' is in ms"):
        sortlast.compare(range_ms, results, on=["nodes", "occlusion"])
    good = write_csv(tmp_path / "good.csv", ["nodes", "occlusion", "colour", "frame_time_s"],
                     [[1, "off", "red", 0.012]])
    with pytest.raises(sortlast.UserError, match=r"results\.csv: no column 'colour'"):
        sortlast.compare(good, results, on=["nodes", "occlusion", "colour"])
    keyless = write_csv(tmp_path / "keyless.csv", ["occlusion", "frame_time_s"],
                        [["off", 0.012]])
    with pytest.raises(sortlast.UserError, match=r"keyless\.csv: no column 'nodes'"):
        sortlast.compare(keyless, results, on=["nodes", "occlusion"])
    with pytest.raises(sortlast.UserError, match=r"results\.csv:3: the same nodes=1 as line 2"):
        sortlast.compare(write_csv(tmp_path / "n.csv", ["nodes", "frame_time_s"], [[1, 0.01]]),
                         results, on="nodes")
    with pytest.raises(sortlast.UserError, match=r"short\.csv:3: 2 fields, the header has 3"):
        sortlast.compare(write_csv(tmp_path / "short.csv", ["nodes", "occlusion",
                                                             "frame_time_s"],
                                   [[1, "off", 0.01], [2, "off"]]), results, on="nodes,occlusion")


def test_mpi_results_give_their_own_range(results, tmp_path):
    """A measured results.csv of `--backend mpi` (one row per key with frame_time_min_s and
    _max_s over its repetitions): the range is the file's, not the one row's."""
    sim = simulated(results)
    rows = [[n, o, t * 1.2, t * 1.1, t * 1.5, 5] for (n, o), t in sim.items()]
    path = write_csv(tmp_path / "mpi.csv", ["nodes", "occlusion", "frame_time_s",
                                            "frame_time_min_s", "frame_time_max_s", "repeats"],
                     rows)
    frame = sortlast.compare(path, results, on="nodes,occlusion")
    for r in frame.to_dict("records"):
        t = sim[(r["nodes"], r["occlusion"])]
        assert r["status"] == "both"
        assert (r["measured"], r["measured_min"], r["measured_max"]) == pytest.approx(
            (t * 1.2, t * 1.1, t * 1.5))
        assert r["rel_error"] == pytest.approx(1 / 1.2 - 1)


def test_paper_comparison_joins_the_rows_the_results_matched(results):
    """reproduce.comparisons (through sortlast.compare) finds the row results.json's own
    matching found for every paper value, "2.0" matching 2 included; none for 64."""
    loaded = plotting.load_results(results)
    comps = reproduce.comparisons("t", loaded)
    assert len(comps) == 3
    for c, p in zip(comps, loaded["paper"]):
        if p["rows"]:
            assert c.simulated == loaded["rows"][p["rows"][0]][p["quantity"]]
        else:
            assert c.simulated is None
    assert comps[0].simulated is not None and comps[1].simulated is not None
    assert comps[2].simulated is None
