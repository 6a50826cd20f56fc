"""`sortlast run --trace`: one Paje trace per configuration that pajeng's pj_dump reads, with
the categories render, span_exchange, compositing and gather per node, holding exactly the
intervals of the configuration's timeline (--timeline); refused where it cannot apply."""

from __future__ import annotations

import csv
import shutil
import subprocess
from pathlib import Path

import pytest
from support import ROOT

CATEGORY = {"render": "render", "scan": "span_exchange", "apply_spans": "span_exchange",
            "encode_fragments": "compositing", "wait_fragments": "compositing",
            "composite": "compositing", "wait_fragments_sent": "compositing",
            "encode_tile": "gather", "wait_tile_sent": "gather", "wait_tiles": "gather",
            "assemble": "gather"}

pytestmark = pytest.mark.skipif(shutil.which("pj_dump") is None,
                                reason="pajeng's pj_dump not installed (bootstrap.sh installs it)")


def run(cli: Path, out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(cli), "run", str(ROOT / "experiments" / "smoke.xml"), "--set",
                           "cluster@nodes=2", "--set", "occlusion@enabled=on", "--out", str(out),
                           *extra], capture_output=True, text=True)


@pytest.fixture(scope="module")
def traced(cli, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("trace") / "run"
    result = run(cli, out, "--trace", "--timeline")
    assert result.returncode == 0, result.stderr
    return out


def states(trace: Path) -> list[list[str]]:
    dump = subprocess.run(["pj_dump", "-l", "9", str(trace)], capture_output=True, text=True)
    assert dump.returncode == 0, dump.stderr
    # "State, container, type, start, end, duration, imbrication, value"
    rows = [[f.strip() for f in line.split(",")] for line in dump.stdout.splitlines()]
    return [r for r in rows if r[0] == "State" and r[7] != "idle"]


def test_pj_dump_reads_every_timeline_interval_in_its_category(traced):
    assert sorted(p.name for p in (traced / "traces").iterdir()) == ["config-0.trace",
                                                                     "config-1.trace"]
    for index in (0, 1):
        got = states(traced / "traces" / f"config-{index}.trace")
        with open(traced / "timelines" / f"config-{index}.csv", newline="") as f:
            want = [r for r in csv.DictReader(f) if r["actor"] != "critical"]
        node = {r["node"]: ("master" if r["node"] == "master" else f"node-{r['node']}")
                for r in want}
        expected = sorted(
            (f"{node[r['node']]}/{r['actor']}", kind, round(float(r["start_s"]), 8),
             round(float(r["end_s"]), 8), value)
            for r in want for kind, value in (("phase", r["phase"]),
                                              ("category", CATEGORY[r["phase"]])))
        dumped = sorted((r[1], r[2], round(float(r[3]), 8), round(float(r[4]), 8), r[7])
                        for r in got)
        # pj_dump prints 9 significant digits: a time may round to the other side of the 8th
        # decimal, so times agree to 2e-8 s, everything else exactly.
        assert len(dumped) == len(expected)
        for d, e in zip(dumped, expected):
            assert (d[0], d[1], d[4]) == (e[0], e[1], e[4])
            assert d[2:4] == pytest.approx(e[2:4], abs=2e-8, rel=0)
        categories = {(r[1].split("/")[0], r[7]) for r in got if r[2] == "category"}
        for n in ("node-0", "node-1"):
            assert {(n, c) for c in ("render", "span_exchange", "compositing")} <= categories
        assert ("master", "gather") in categories


def test_trace_changes_no_result_and_is_refused_where_it_cannot_apply(cli, traced, tmp_path):
    plain = tmp_path / "plain"
    assert run(cli, plain).returncode == 0
    host = ("host_wall_s", "host_peak_mib")

    def rows(out):
        with open(out / "results.csv", newline="") as f:
            return [{k: v for k, v in r.items() if k not in host} for r in csv.DictReader(f)]

    assert rows(plain) == rows(traced)
    again = run(cli, plain, "--trace", "--force")
    assert again.returncode == 0 and (plain / "traces" / "config-1.trace").exists()
    stale = run(cli, tmp_path / "fresh", "--trace")
    assert stale.returncode == 0
    for name in ("results.csv", "results.json", "results.md"):  # the traces stay behind
        (tmp_path / "fresh" / name).unlink()
    refused = run(cli, tmp_path / "fresh", "--trace")
    assert refused.returncode == 2 and "already holds traces" in refused.stderr
    mpi = subprocess.run([str(cli), "run", str(ROOT / "experiments" / "smoke.xml"), "--backend",
                          "mpi", "--trace", "--out", str(tmp_path / "mpi")],
                         capture_output=True, text=True)
    assert mpi.returncode == 2 and "--trace" in mpi.stderr
