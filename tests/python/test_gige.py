"""The emulated Gigabit cluster (experiments/netns_cluster.sh), CI-sized: calibrate-network on
two hosts (three ranks, two on the first), messages up to 1 MiB, a few seconds. Physical bounds
of the shaped link and the fit's agreement with what was measured, not timings; skipped with
the script's reason where network namespaces cannot be made (not root, no iproute2). And
experiments/gige_check.py's --algorithms: its runs and rows per algorithm (--quick)."""

from __future__ import annotations

import csv
import os
import re
import shutil
import subprocess
from pathlib import Path
from xml.etree import ElementTree as ET

import pytest

from experiments import gige_check

ROOT = Path(__file__).resolve().parents[2]
BUILD = Path(os.environ.get("SORTLAST_BUILD", ROOT / "build"))
CLUSTER = ROOT / "experiments" / "netns_cluster.sh"
SKIPPED = 77

# alone: bootstrap.sh runs these after the parallel part of the suite, with nothing beside them
# (they fit link speeds from wall times).
pytestmark = [pytest.mark.skipif(shutil.which("mpirun") is None, reason="OpenMPI not installed"),
              pytest.mark.alone]


def our_namespaces() -> set[str]:
    done = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True)
    return {line.split()[0] for line in done.stdout.splitlines() if line.startswith("slgige-")}


def on_cluster(hosts: int, first_slots: int, command: list[str], timeout: int = 120,
               rate: str = "1gbit"):
    """Runs `command` under the script; skips the test with the script's reason when it skips.
    Checks afterwards that the script removed its namespaces, whatever the command did."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2")
    before = our_namespaces()
    done = subprocess.run([str(CLUSTER), "--hosts", str(hosts), "--first-slots",
                           str(first_slots), "--rate", rate, "--timeout", str(timeout), "--",
                           *command],
                          capture_output=True, text=True, timeout=timeout + 30)
    assert our_namespaces() <= before, "netns_cluster.sh left namespaces behind"
    if done.returncode == SKIPPED:
        pytest.skip(done.stderr.strip().splitlines()[-1])
    return done


def quantity(text: str, units: dict[str, float]) -> float:
    m = re.fullmatch(r"([0-9.eE+-]+)([a-zA-Z]+)", text)
    assert m and m.group(2) in units, text
    return float(m.group(1)) * units[m.group(2)]


def test_gige_link_is_gigabit_and_the_fit_predicts_it(tmp_path):
    sortlast = BUILD / "sortlast"
    assert sortlast.exists(), f"{sortlast} is missing: build the project first"
    platform, samples = tmp_path / "gige.xml", tmp_path / "samples.csv"
    done = on_cluster(2, 2, [str(sortlast), "calibrate-network", "--out", str(platform),
                             "--samples", str(samples), "--max-bytes", str(1 << 20),
                             "--repetitions", "10", "--reference-platform",
                             str(ROOT / "platforms" / "this-machine.xml")])
    assert done.returncode == 0, done.stderr
    with open(samples, newline="", encoding="utf-8") as f:
        network = {int(r["bytes"]): float(r["seconds"]) for r in csv.DictReader(f)
                   if r["pattern"] == "network"}
    # 1 MiB one way at 1 Gbit/s is 8.4 ms at the line rate; TCP/IP headers take ~5 %. The
    # shaping caps the rate (unshaped veth pairs move GB/s); the lower bound only catches a
    # broken link, since a loaded 2-core host (CI runs other tests meanwhile) slows TCP itself.
    mib_rate = (1 << 20) / network[1 << 20]
    assert 5e6 < mib_rate < 130e6, f"1 MiB went at {mib_rate / 1e6:.1f} MB/s"
    assert 5e-6 < network[1] < 50e-3, f"1 B one way took {network[1] * 1e6:.1f} us"

    # The platform's link pair (what the simulator's exact model charges) is the fit of the
    # samples calibrate-network wrote (sim/mpi/network_calibration.cpp, "fit"): latency from the
    # messages up to 1 KiB, bandwidth the slope from 64 KiB on. Recomputed here from the
    # samples, so a platform that does not say what was measured fails whatever the host's load.
    links = {l.get("id"): l for l in ET.parse(platform).getroot().iter("link")}
    latency = 2 * quantity(links["node-0-link"].get("latency"), {"us": 1e-6, "ms": 1e-3})
    bandwidth = quantity(links["node-0-link"].get("bandwidth"), {"MBps": 1e6, "GBps": 1e9})
    assert links["node-0-link"].get("sharing_policy") == "SPLITDUPLEX"
    fit_latency, fit_bandwidth = two_regime_fit(network)
    assert latency == pytest.approx(fit_latency, rel=1e-2), (latency, fit_latency)
    assert bandwidth == pytest.approx(fit_bandwidth, rel=1e-2), (bandwidth, fit_bandwidth)
    # The slope is a difference of two timed sizes, so a slow 64 KiB sample on a loaded host
    # steepens it (156 MB/s seen twice beside other jobs, 118 alone): the bound catches an
    # unshaped link (GB/s), not the last tens of percent, which the 1 MiB rate above bounds.
    assert bandwidth < 250e6, f"fitted {bandwidth / 1e6:.1f} MB/s on a 1 Gbit/s link"


def test_two_hosts_exchange_both_ways_at_once(tmp_path):
    """The direct send's pattern: two hosts sending 1 MiB to each other at once take about the
    one-way time of 1 MiB (full-duplex links, as the platform says), not twice it, which is what
    OpenMPI's rendezvous protocol over TCP gives (experiments/netns_cluster.sh, eager limit).
    At 250 Mbit/s, where this machine carries both directions at the full rate; a ratio of two
    times measured in one run, not a timing."""
    sortlast = BUILD / "sortlast"
    platform, samples = tmp_path / "gige.xml", tmp_path / "samples.csv"
    done = on_cluster(2, 2, [str(sortlast), "calibrate-network", "--out", str(platform),
                             "--samples", str(samples), "--max-bytes", str(1 << 20),
                             "--repetitions", "5", "--reference-platform",
                             str(ROOT / "platforms" / "this-machine.xml")], rate="250mbit")
    assert done.returncode == 0, done.stderr
    with open(samples, newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    one_way = {int(r["bytes"]): float(r["seconds"]) for r in rows if r["pattern"] == "network"}
    exchange = {int(r["bytes"]): float(r["seconds"]) for r in rows
                if r["pattern"] == "exchange" and r["senders"] == "2"}
    assert 1 << 20 in exchange, f"no 2-host exchange of 1 MiB in {samples}"
    ratio = exchange[1 << 20] / one_way[1 << 20]
    assert ratio < 1.5, (f"1 MiB each way took {ratio:.2f} x the one-way time: the two "
                         "directions took turns")
    assert "exchange, 2 machines" in platform.read_text(encoding="utf-8")


def two_regime_fit(samples: dict[int, float]) -> tuple[float, float]:
    """(latency s, bandwidth B/s) as calibrate-network fits them."""
    small = {b: t for b, t in samples.items() if b <= 1024}
    large = {b: t for b, t in samples.items() if b >= 1 << 16}
    assert small and large, sorted(samples)
    bandwidth = 1e12
    for _ in range(2):
        latency = max(1e-9, sum(t - b / bandwidth for b, t in small.items()) / len(small))
        slope = (sum(b * (t - latency) for b, t in large.items()) /
                 sum(b * b for b in large))
        bandwidth = 1.0 / slope if slope > 0 else 1e12
    return latency, bandwidth


def test_the_script_removes_its_namespaces_when_the_command_fails():
    done = on_cluster(2, 1, ["sh", "-c", "exit 3"], timeout=60)
    assert done.returncode != 0


def test_the_script_skips_with_a_reason_without_root():
    setpriv = shutil.which("setpriv")
    if os.geteuid() != 0 or setpriv is None:
        pytest.skip("needs root to drop to an unprivileged user (setpriv)")
    done = subprocess.run([setpriv, "--reuid", "65534", "--regid", "65534", "--clear-groups",
                           str(CLUSTER), "--", "true"], capture_output=True, text=True,
                          timeout=30)
    assert done.returncode == SKIPPED
    assert "SKIP" in done.stderr and "root" in done.stderr


def test_the_script_refuses_bad_arguments():
    done = subprocess.run([str(CLUSTER), "--hosts", "0", "--", "true"], capture_output=True,
                          text=True, timeout=30)
    assert done.returncode == 2 and "--hosts" in done.stderr


def test_gige_check_runs_and_reports_each_algorithm(tmp_path):
    """--quick with two algorithms: each its own measured and simulated runs (the default's
    directories not made), rows per algorithm in the CSV and the Markdown, and the algorithm
    reached the run (binary swap sends each half of the screen once, direct send the whole
    of it: fewer bytes)."""
    if os.geteuid() != 0 or shutil.which("ip") is None:
        pytest.skip("network namespaces need root and iproute2")
    out = tmp_path / "gige"
    before = our_namespaces()
    status = gige_check.main(["--out", str(out), "--quick", "--sortlast", str(BUILD / "sortlast"),
                              "--algorithms", "direct-send", "binary-swap"])
    assert our_namespaces() <= before, "netns_cluster.sh left namespaces behind"
    if status == SKIPPED:
        pytest.skip("netns_cluster.sh cannot make namespaces here")
    assert status == 0
    algorithms = ("direct-send", "binary-swap")
    for a in algorithms:
        assert (out / f"measured-direct-2-{a}" / "results.json").exists()
        for model in gige_check.MODELS:
            assert (out / f"simulated-direct-2-{a}-{model}" / "results.json").exists()
    assert not (out / "measured-direct-2").exists()
    with open(out / "gige_check.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    frames = [r for r in rows if r["table"] == "frame"]
    assert sorted((r["algorithm"], r["configuration"]) for r in frames) == sorted(
        (a, f"{t}/none/off") for a in algorithms for t in ("float32", "rgba8"))
    assert all(r["algorithm"] == "" for r in rows if r["table"] == "network")
    sent = {(r["algorithm"], r["configuration"]): int(r["bytes"]) for r in frames}
    for t in ("float32", "rgba8"):
        assert sent["binary-swap", f"{t}/none/off"] < sent["direct-send", f"{t}/none/off"]
    md = (out / "gige_check.md").read_text(encoding="utf-8")
    assert md.count("| direct send | 2 | binary-swap |") == 2
    assert md.count("| direct send | 2 | direct-send |") == 2
    ranking = md.split("## The algorithms from fastest to slowest")[1]
    assert ranking.count("| direct send | 2 |") == 4  # 2 transports x (comp+gather, frame)


def test_gige_check_refuses_an_unknown_algorithm_before_writing(tmp_path, capsys):
    out = tmp_path / "gige"
    with pytest.raises(SystemExit) as refused:
        gige_check.main(["--out", str(out), "--quick", "--sortlast", str(BUILD / "sortlast"),
                         "--algorithms", "direct-send", "binary-sawp"])
    assert refused.value.code == 2
    named = [line for line in capsys.readouterr().err.splitlines() if "'binary-sawp'" in line]
    assert named and "error: --algorithms:" in named[0], named
    assert not out.exists()


def test_gige_check_groups_radix_k_and_ranks_without_the_planner():
    """The report's arithmetic on made-up rows: radix-k's factorizations are one algorithm in
    the per-algorithm errors; the ranking leaves out the planner (which ties with its choice in
    a simulation), shows its choice, and counts where a model has the measured order."""
    def row(strategy: str, part: float, frame: float, algorithm: str = "") -> dict:
        return {"nodes": 4, "strategy": strategy, "algorithm": algorithm or strategy,
                "transport": "float32", "compression": "none", "occlusion": "off",
                "compositing_s": part, "gather_s": 0.0, "frame_time_s": frame,
                "bytes_sent": 1}

    measured = [row("radix-k 2x2", 0.10, 0.30), row("radix-k 4", 0.20, 0.40),
                row("auto", 0.15, 0.35, "radix-k 4")]
    simulated = [row("radix-k 2x2", 0.12, 0.31), row("radix-k 4", 0.08, 0.41),
                 row("auto", 0.08, 0.41, "radix-k 4")]
    results = [("direct send", {gige_check.key(r): r for r in measured[i:i + 1]},
                {m: {gige_check.key(r): r for r in simulated[i:i + 1]} for m in gige_check.MODELS})
               for i in range(3)]
    md, rows, errors = gige_check.frame_tables(results, True)
    assert list(errors) == ["radix-k", "auto"]
    assert errors["radix-k"]["exact"] == pytest.approx([0.2, 0.6])
    assert [r[3] for r in rows] == ["radix-k 2x2", "radix-k 4", "auto"]
    assert "| auto (radix-k 4) |" in md
    table, summary = gige_check.ranking_table(results)
    lines = [line for line in table.splitlines() if line.startswith("| direct send")]
    assert lines == [
        "| direct send | 4 | float32/none/off | comp+gather | radix-k 2x2 < radix-k 4 | "
        "radix-k 4 < radix-k 2x2 | radix-k 4 < radix-k 2x2 | radix-k 4 < radix-k 2x2 | "
        "radix-k 4 |",
        "| direct send | 4 | float32/none/off | frame | radix-k 2x2 < radix-k 4 | same | same | "
        "same | radix-k 4 |"]
    assert summary.endswith("exact: the measured order 1 of 2, the measured fastest 1 of 2")
