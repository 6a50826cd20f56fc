#!/usr/bin/env python3
"""Measured with MPI against simulated, on this machine: the MPI backend's frame times for 1 to
4 ranks (`mpirun -np N sortlast run --backend mpi`) next to the simulator's prediction for the
platform `sortlast calibrate-network` measured here.

    .venv/bin/python -m experiments.mpi_check [--out DIR] [--ranks 1 2 3 4] [--rounds 3]
        [--repeats 5]
        [--experiment experiments/mpi-check.xml] [--cost-model FILE|shipped]
        [--sortlast build/sortlast] [--mpirun mpirun] [--algorithms direct-send radix-k ...]

Steps, each skipped when its output already exists (a rerun resumes):
 0. DIR/cost-model.xml: `sortlast calibrate` on this machine (the CPU side of "a simulation of
    exactly this machine"; --cost-model FILE uses another, `shipped` the experiment's own);
 1. DIR/measured-machine.xml: `mpirun -np 2 sortlast calibrate-network` (ping-pong between two
    ranks of this machine; its latency and bandwidth fit, as a SimGrid platform);
 2. DIR/measured-N-round-R/: `mpirun -np N sortlast run EXPERIMENT --backend mpi --set
    cluster@nodes=N`, one warm-up and --repeats measured repetitions per configuration (median,
    min, max), --rounds times over the rank counts in turn; the median round is kept, with the
    min and max of every repetition;
 3. DIR/simulated-N/: `sortlast run EXPERIMENT --set cluster@nodes=N --set
    cluster@platform=DIR/measured-machine.xml --set cost_model@file=...` (the experiment places every node on the one
    host, round-robin, with the exact network model: N processes sharing this machine's cores).
With --algorithms, steps 2 and 3 run once per compositing algorithm (`--set
compositing@algorithm=A`; DIR/measured-N-A-round-R/, DIR/simulated-N-A/), interleaved within each
round, so that the algorithms share the machine's slow spells instead of one taking them all.
Before each launch of step 2 `sortlast probe` measures the memory's latency (other tenants'
use of the shared caches, experiments/bench/README.md, "Caveats"; kept in the launch's directory
as probe-ns.txt); the rounds whose launch probed within LATENCY_CHANGE of the least are the
quiet ones, pooled apart as all rounds are.
Then DIR/mpi_check.md and .csv: per node count, algorithm, compression and occlusion, the measured median
[min-max], the simulated time and the relative error (simulated - measured) / measured, for the
frame (of all rounds and of the quiet ones) and for its render phase, and whether the traffic is
the same.

Ranks share the 2 cores when N > 2 (mpirun --oversubscribe); each rank renders with one thread
(cluster@cores_per_node=1) and its communication thread sleeps while it polls, so that N ranks
take the machine's cores as N simulated nodes on one 2-core host do.
"""
from __future__ import annotations

import argparse
import json
import math
import re
import shutil
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Optional
from xml.etree import ElementTree as ET

import sortlast
from experiments.reportlib import (LATENCY_CHANGE, BusyMachine, algorithm_name, algorithm_runs,
                                   csv_text, markdown_table, memory_latency_ns, ms, pct, pooled,
                                   quiet_runs, unknown_algorithms, with_strategy, write_atomic)

REPO = Path(__file__).resolve().parent.parent

MPIRUN_FLAGS = ["--allow-run-as-root", "--oversubscribe"]


def run(args: list[str]) -> None:
    print("mpi_check: " + " ".join(args), file=sys.stderr, flush=True)
    subprocess.run(args, check=True, cwd=REPO)


def rows(directory: Path) -> list[dict]:
    """A run's rows, each with its `strategy` (reportlib.with_strategy)."""
    with open(directory / "results.json", encoding="utf-8") as f:
        return with_strategy(json.load(f)["rows"])


KEYS = ["nodes", "strategy", "compression", "occlusion"]


def key(row: dict) -> tuple:
    return tuple(row[k] for k in KEYS)


def rel(simulated: float, measured: float) -> Optional[float]:
    return (simulated - measured) / measured if measured > 0 else None


def cost_model(args: argparse.Namespace, out: Path) -> Optional[Path]:
    """The cost model of the simulations: calibrated here (once), given, or None (shipped)."""
    if args.cost_model == "shipped":
        return None
    if args.cost_model:
        return Path(args.cost_model)
    path = out / "cost-model.xml"
    if not path.exists():
        run([args.sortlast, "calibrate", "--out", str(path)])
    return path


def cost_model_text(choice: str) -> str:
    if choice == "shipped":
        return "the experiment's own cost model"
    if choice:
        return f"the cost model `{choice}`"
    return "the cost model `sortlast calibrate` fitted here (`cost-model.xml`)"


def whole_frame_check(costs: Optional[Path]) -> str:
    """The calibration's own check of whole frames against the model (the part of a row's error
    that is the cost model's, not MPI's), from the cost model's source, or ''."""
    if costs is None or not costs.exists():
        return ""
    source = ET.parse(costs).getroot().get("source", "")
    found = re.search(r"whole frames (?:\(core time\) )?([^;]*)", source)
    if not found:
        return ""
    held_out = re.search(r"; held out ([^;]*)", source)
    return ("The cost model's own check of whole frames (`sortlast calibrate`: the model's price "
            "of a frame's counted work against its measured time, frames in no fit): "
            f"{found.group(1)}" + (f"; held-out scenes {held_out.group(1)}" if held_out else "") +
            ".")


def extra_sets(args: argparse.Namespace) -> list[str]:
    """The --set overrides given to mpi_check, passed to both the measured and simulated runs
    (e.g. compositing@algorithm=binary-swap to compare one compositing strategy)."""
    return [a for kv in args.set for a in ("--set", kv)]


# The memory latency probed right before a measured launch, kept in its directory so that a
# resumed check knows it too.
PROBE_FILE = "probe-ns.txt"


def probe_before(sortlast: str, directory: Path) -> Optional[float]:
    """The probe of a launch into `directory`: read back when it ran before (None when that
    launch's probe was not kept), else measured now and written there."""
    path = directory / PROBE_FILE
    if (directory / "results.json").exists():
        try:
            return float(path.read_text())
        except (OSError, ValueError):
            return None
    probe = memory_latency_ns(Path(sortlast))
    if probe is not None:
        directory.mkdir(parents=True, exist_ok=True)
        write_atomic(path, f"{probe:.2f}\n")
    return probe


def quiet_pooled(by_round: dict[tuple, list[dict]],
                 probes: dict[tuple, list[Optional[float]]]) -> tuple[dict, list[float]]:
    """Per configuration, the rows of its rounds measured in a quiet spell (quiet_runs over every
    launch's probe) pooled as all rounds are, with their count; configurations with no quiet
    round are left out. Also every probe, configuration by configuration."""
    every = [p for k in by_round for p in probes[k]]
    flags = iter(quiet_runs(every))
    quiet = {}
    for k, rounds in by_round.items():
        calm = [row for row, q in zip(rounds, [next(flags) for _ in rounds]) if q]
        if calm:
            quiet[k] = (pooled(calm), len(calm))
    return quiet, every


def measure(args: argparse.Namespace, out: Path) -> tuple[Path, dict, dict, dict, list[float]]:
    costs = cost_model(args, out)
    platform = out / "measured-machine.xml"
    if not platform.exists():
        run([args.mpirun, *MPIRUN_FLAGS, "-np", "2", args.sortlast, "calibrate-network",
             "--out", str(platform), "--reference-platform",
             str(REPO / "platforms" / "this-machine.xml")])
    # Rounds interleave the rank counts, so that a slow spell of the shared machine spreads over
    # all of them instead of biasing one.
    runs = [(n, a) for n in args.ranks for a in algorithm_runs(args.algorithms)]
    by_round: dict[tuple, list[dict]] = {}
    probes: dict[tuple, list[Optional[float]]] = {}  # per configuration, by round
    for r in range(args.rounds):
        for n, (suffix, algorithm) in runs:
            m = out / (f"measured-{n}{suffix}" if args.rounds == 1
                       else f"measured-{n}{suffix}-round-{r + 1}")
            probe = probe_before(args.sortlast, m)
            if not (m / "results.json").exists():
                run([args.mpirun, *MPIRUN_FLAGS, "-np", str(n), args.sortlast, "run",
                     str(args.experiment), "--set", f"cluster@nodes={n}", "--backend", "mpi",
                     *extra_sets(args), *algorithm, "--repeats", str(args.repeats), "--force",
                     "--out", str(m)])
            for row in rows(m):
                by_round.setdefault(key(row), []).append(row)
                probes.setdefault(key(row), []).append(probe)
    measured = {k: pooled(v) for k, v in by_round.items()}
    quiet, every_probe = quiet_pooled(by_round, probes)
    simulated = {}
    for n, (suffix, algorithm) in runs:
        s = out / f"simulated-{n}{suffix}"
        if not (s / "results.json").exists():
            model = ["--set", f"cost_model@file={costs}"] if costs else []
            run([args.sortlast, "run", str(args.experiment), "--set", f"cluster@nodes={n}",
                 "--set", f"cluster@platform={platform}", *model, *extra_sets(args),
                 *algorithm, "--force", "--out", str(s)])
        simulated.update({key(r): r for r in rows(s)})
    return platform, measured, simulated, quiet, every_probe


def joined(measured: dict, simulated: dict, quantity: str) -> list[dict]:
    """sortlast.compare of the pooled measured rows (their frame_time_min_s/max_s give the
    range) with the simulated ones on KEYS: one record per configuration, in key order."""
    return sortlast.compare(list(measured.values()), list(simulated.values()), KEYS,
                            quantity).to_dict("records")


def error(x: float) -> Optional[float]:
    return None if math.isnan(x) else x


def table(measured: dict, simulated: dict,
          quiet: dict) -> tuple[list[str], list[list[str]], list[list]]:
    # The cost model is fitted on each brick's fastest of several passes (sortlast calibrate),
    # so the fastest measured frame is the like-for-like comparison; the median shows the cost
    # of a shared machine on top.
    header = ["ranks", "algorithm", "compression", "occlusion",
              "measured frame ms (median [min–max])",
              "simulated frame ms", "error vs median", "error vs min",
              "quiet rounds: measured frame ms (median)", "quiet rounds: error",
              "measured render ms",
              "simulated render ms", "render error", "same bytes"]
    frames = joined(measured, simulated, "frame_time_s")
    renders = joined(measured, simulated, "render_s")
    traffic = joined(measured, simulated, "bytes_sent")
    one_sided = [f for f in frames if f["status"] != "both"]
    if one_sided:
        raise SystemExit("mpi_check: configurations on one side only: " + "; ".join(
            f"{f['status']}: " + ", ".join(f"{k}={f[k]}" for k in KEYS) for f in one_sided))
    md_rows, csv_rows = [], []
    for f, r, b in zip(frames, renders, traffic):
        nodes = int(f["nodes"])
        frame_err, render_err = error(f["rel_error"]), error(r["rel_error"])
        min_err = rel(f["simulated"], f["measured_min"])
        bytes_m, bytes_s = int(b["measured"]), int(b["simulated"])
        same_bytes = bytes_m == bytes_s
        k = (nodes, f["strategy"], f["compression"], f["occlusion"])
        calm, calm_rounds = quiet.get(k, (None, 0))
        calm_s = calm["frame_time_s"] if calm else None
        calm_err = rel(f["simulated"], calm_s) if calm else None
        md_rows.append([str(nodes), f["strategy"], f["compression"], f["occlusion"],
                        f"{ms(f['measured'])} [{ms(f['measured_min'])}–"
                        f"{ms(f['measured_max'])}]", ms(f["simulated"]), pct(frame_err),
                        pct(min_err),
                        f"{ms(calm_s)} ({calm_rounds} round{'' if calm_rounds == 1 else 's'})"
                        if calm else "—", pct(calm_err) if calm else "—",
                        ms(r["measured"]), ms(r["simulated"]), pct(render_err),
                        "yes" if same_bytes else f"no ({bytes_m} vs {bytes_s})"])
        repeats = measured[k]["repeats"]
        csv_rows.append([nodes, f["strategy"], f["compression"], f["occlusion"], f["measured"],
                         f["measured_min"], f["measured_max"], repeats, f["simulated"],
                         frame_err, min_err, r["measured"], r["simulated"], render_err,
                         bytes_m, bytes_s, calm_s, calm_rounds, calm_err])
    return header, md_rows, csv_rows


# Columns of a csv row (table()): 9 the median frame's relative error, 10 the fastest frame's,
# 18 the quiet rounds' median frame's (None without a quiet round).
MEDIAN_ERROR, MIN_ERROR, QUIET_ERROR = 9, 10, 18


def within_bound(csv_rows: list[list]) -> tuple[int, int, int, int]:
    """Rows within ±10 %: (medians within, medians with an error, fastest within, fastest)."""
    errors = [abs(r[MEDIAN_ERROR]) for r in csv_rows if r[MEDIAN_ERROR] is not None]
    errors_min = [abs(r[MIN_ERROR]) for r in csv_rows if r[MIN_ERROR] is not None]
    return (sum(e <= 0.10 for e in errors), len(errors), sum(e <= 0.10 for e in errors_min),
            len(errors_min))


def quiet_summary(csv_rows: list[list], probes: list[float]) -> str:
    """The sentence on the rounds in quiet spells: how many median frames of theirs are within
    ±10 % and their median |error|, or that no probe was known."""
    known = [p for p in probes if p is not None]
    if not known:
        return "No memory latency probe was known, so no round is told apart as quiet."
    errors = [abs(r[QUIET_ERROR]) for r in csv_rows if r[QUIET_ERROR] is not None]
    text = (f"Memory latency (`sortlast probe`) before each launch {min(known):.0f}–"
            f"{max(known):.0f} ns; the rounds within {LATENCY_CHANGE:g}× of the least are the "
            "quiet ones")
    if not errors:
        return text + ", and no configuration has one."
    return (text + f": of their median frame times {sum(e <= 0.10 for e in errors)} of "
            f"{len(errors)} are within ±10 % of the simulation, median |error| "
            f"{statistics.median(errors) * 100:.1f} %.")


def per_algorithm(csv_rows: list[list]) -> str:
    """'' for one algorithm; else, per algorithm, medians and fastest frames within ±10 %."""
    def name(row: list) -> str:
        return algorithm_name(str(row[1]))

    algorithms = list(dict.fromkeys(name(r) for r in csv_rows))
    if len(algorithms) < 2:
        return ""
    parts = []
    for a in algorithms:
        w, n, wm, nm = within_bound([r for r in csv_rows if name(r) == a])
        parts.append(f"{a} {w}/{n} and {wm}/{nm}")
    return " (per algorithm, medians and fastest: " + "; ".join(parts) + ")"


def main(argv: Optional[list[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=REPO / "report" / "mpi")
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2, 3, 4])
    ap.add_argument("--repeats", type=int, default=5, help="measured repetitions per round")
    ap.add_argument("--rounds", type=int, default=3,
                    help="rounds over the rank counts (interleaved); the median round is kept")
    ap.add_argument("--experiment", type=Path, default=REPO / "experiments" / "mpi-check.xml")
    ap.add_argument("--cost-model", default="",
                    help="cost model of the simulations: a file, 'shipped' (the experiment's), "
                    "or by default `sortlast calibrate` on this machine into DIR/cost-model.xml")
    ap.add_argument("--sortlast", default=str(REPO / "build" / "sortlast"))
    ap.add_argument("--mpirun", default="mpirun")
    ap.add_argument("--algorithms", nargs="+", default=[], metavar="ALGORITHM",
                    help="run every rank count once per compositing algorithm, interleaved "
                         "(e.g. direct-send binary-swap radix-k tree auto)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="an override for both the measured and the simulated runs, e.g. "
                         "compositing@algorithm=radix-k (repeatable)")
    args = ap.parse_args(argv)
    if shutil.which(args.mpirun) is None:
        print(f"mpi_check: {args.mpirun} not found (bash bootstrap.sh build installs OpenMPI)",
              file=sys.stderr)
        return 2
    refused = unknown_algorithms(args.experiment, args.algorithms)
    if refused:
        ap.error(refused)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    busy = BusyMachine(Path(args.sortlast)).start()
    platform, measured, simulated, quiet, probes = measure(args, out)
    busy_share, latencies = busy.share(), busy.latencies()
    header, md_rows, csv_rows = table(measured, simulated, quiet)
    write_atomic(out / "mpi_check.csv", csv_text(
        ["ranks", "algorithm", "compression", "occlusion", "measured_frame_s", "measured_min_s",
         "measured_max_s", "repeats", "simulated_frame_s", "frame_rel_error",
         "frame_rel_error_vs_min", "measured_render_s",
         "simulated_render_s", "render_rel_error", "measured_bytes_sent",
         "simulated_bytes_sent", "measured_quiet_frame_s", "quiet_rounds",
         "frame_rel_error_quiet"], csv_rows))
    within, with_error, within_min, with_min_error = within_bound(csv_rows)
    md = ["# Measured with MPI against simulated", "",
          f"`{Path(args.experiment).name}` on 1 process per node of this machine, one render "
          f"thread each; measured: the median of {args.rounds} rounds (interleaved over the rank "
          f"counts) of the median of {args.repeats} runs after one warm-up "
          "(`sortlast run --backend mpi`), min and max over all runs; simulated: the same configurations on "
          f"`{platform.name}`, which `sortlast calibrate-network` measured here, with "
          f"{cost_model_text(args.cost_model)}. "
          f"{within} of {with_error} median frame times and {within_min} of {with_min_error} "
          "fastest frame times are within ±10 % of the simulation"
          f"{per_algorithm(csv_rows)}. {quiet_summary(csv_rows, probes)} "
          f"{BusyMachine.sentence(busy_share, latencies)}", "",
          markdown_table(header, md_rows)]
    frames = whole_frame_check(cost_model(args, out))
    if frames:
        md += [frames, ""]
    md += ["The measured platform (latency and bandwidth of MPI between two ranks):", "", "```"]
    md += [line for line in platform.read_text(encoding="utf-8").splitlines()
           if line.strip().startswith(("within", "between")) or " B: " in line]
    md += ["```", ""]
    write_atomic(out / "mpi_check.md", "\n".join(md) + "\n")
    print(f"wrote {out / 'mpi_check.md'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
