#!/usr/bin/env python3
"""The network model against a real TCP network: MPI on an emulated Gigabit cluster of this
machine (experiments/netns_cluster.sh: one network namespace per host, tbf --rate each way)
measured next to SimGrid's LV08, CM02 and exact models on the platform calibrate-network wrote.

    .venv/bin/python -m experiments.gige_check --out DIR [--ranks 2 3 4] [--repeats 5]
        [--max-bytes 16777216] [--repetitions 20] [--no-pipeline] [--quick]
        [--cost-model FILE|shipped] [--rate 1gbit] [--sortlast build/sortlast]
        [--algorithms direct-send binary-swap radix-k tree auto]

Steps (each skipped when its output exists, so a run that stopped resumes; DIR/gige_check.md
is written last and a finished DIR is refused):
 1. DIR/gige-platform.xml, DIR/network-samples.csv: `calibrate-network` on max(--ranks) hosts
    with two ranks on the first (the within-machine fit it needs): ping-pong 1 B .. --max-bytes
    between machines, incasts of 2 .. max-1 machines sending to rank 0 at once, and exchanges
    of 2 .. max machines each sending to every other at once;
 2. DIR/measured-direct-N/: experiments/gige-direct-send.xml (a render of next to nothing,
    every node's rectangle the whole 1024x768 screen; float32 and 8-bit fragments) with N ranks,
    one per host, `sortlast run --backend mpi`;
 3. DIR/measured-pipeline-N/: the pipeline of experiments/mpi-check.xml (head CT, 512x384,
    compression x occlusion), one rank per host, one render thread each (unless --no-pipeline);
 4. DIR/simulated-*-N-MODEL/: the same configurations simulated on DIR/platform-N.xml (the
    measured platform with each host's speed scaled to the share of this machine's cores an
    N-rank run gets: the emulated hosts share the real cores) under LV08, CM02 and exact.
With --algorithms, steps 2 to 4 run once per compositing algorithm (`--set
compositing@algorithm=A`; DIR/measured-direct-N-A-round-R/, DIR/simulated-direct-N-A-MODEL/, and
the same for the pipeline): each round one frame (after a warm-up) of every rank count and
algorithm in turn, --repeats rounds, so that the algorithms share the machine's slow spells
instead of one taking them all; per configuration the median round (by frame time, as the MPI
backend takes the median repetition of a run) is kept. The measured runs get the simulations'
platform DIR/platform-N.xml, on which the planner ("auto") plans. The rows are keyed by the
algorithm asked for ("auto" for the planner's, with its choice shown).
Then DIR/gige_check.md and .csv: ping-pong and incast fits against each model's closed form,
and per configuration (and algorithm) the measured compositing + gather (and frame) time next
to each model's; with --algorithms also, per configuration, the algorithms from fastest to
slowest as measured and as each model has them.
Exit status 77 (nothing written) when network namespaces cannot be made here.
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple, Optional
from xml.etree import ElementTree as ET

from experiments.reportlib import (algorithm_name, algorithm_runs, csv_text, markdown_table, ms,
                                   pct, pooled, unknown_algorithms, with_strategy, write_atomic)

REPO = Path(__file__).resolve().parent.parent

CLUSTER = REPO / "experiments" / "netns_cluster.sh"
DIRECT = REPO / "experiments" / "gige-direct-send.xml"
PIPELINE = REPO / "experiments" / "mpi-check.xml"
MODELS = ["LV08", "CM02", "exact"]
SKIPPED = 77

# SimGrid 3.32's factors (platforms/README.md, "Network model"): latency factor, bandwidth
# factor, TCP window (bytes; 0 = none). Cross traffic loads only the reverse directions of the
# measured platform's full-duplex links, so it does not slow these patterns.
FACTORS = {"LV08": (13.01, 0.97, 4194304.0), "CM02": (1.0, 1.0, 4194304.0),
           "exact": (1.0, 1.0, 0.0)}


class Skipped(Exception):
    """Network namespaces cannot be made here; the message says why."""


def run(args: list[str]) -> None:
    print("gige_check: " + " ".join(args), file=sys.stderr, flush=True)
    subprocess.run(args, check=True, cwd=REPO)


def on_cluster(args: argparse.Namespace, hosts: int, command: list[str],
               first_slots: int = 1) -> None:
    """`command` under mpirun on an emulated cluster of `hosts` hosts; Skipped (with the
    script's reason) when namespaces cannot be made."""
    line = [str(CLUSTER), "--hosts", str(hosts), "--first-slots", str(first_slots),
            "--rate", args.rate, "--timeout", str(args.timeout), "--mpirun", args.mpirun, "--", *command]
    print("gige_check: " + " ".join(line), file=sys.stderr, flush=True)
    done = subprocess.run(line, cwd=REPO, stderr=subprocess.PIPE, text=True)
    sys.stderr.write(done.stderr)
    if done.returncode == SKIPPED:
        reason = [x for x in done.stderr.splitlines() if "SKIP" in x]
        raise Skipped(reason[-1] if reason else "netns_cluster.sh skipped")
    if done.returncode != 0:
        raise subprocess.CalledProcessError(done.returncode, line)


def rows(directory: Path) -> list[dict]:
    """A run's rows, each with its `strategy` (reportlib.with_strategy)."""
    with open(directory / "results.json", encoding="utf-8") as f:
        return with_strategy(json.load(f)["rows"])


def key(row: dict) -> tuple:
    return (row["nodes"], row["strategy"], row["transport"], row["compression"],
            row["occlusion"])


# --- the network measurements and their closed forms ------------------------------------------

def read_samples(path: Path) -> dict[tuple[str, int], list[tuple[int, float]]]:
    series: dict[tuple[str, int], list[tuple[int, float]]] = {}
    with open(path, newline="", encoding="utf-8") as f:
        for r in csv.DictReader(f):
            series.setdefault((r["pattern"], int(r["senders"])), []).append(
                (int(r["bytes"]), float(r["seconds"])))
    return series


def fit(points: list[tuple[float, float]]) -> tuple[float, float]:
    """t = latency + x / bandwidth, least squares on relative error (calibrate-network's fit)."""
    sw = sx = sy = sxx = sxy = 0.0
    for x, t in points:
        w = 1.0 / (t * t)
        sw, sx, sy = sw + w, sx + w * x, sy + w * t
        sxx, sxy = sxx + w * x * x, sxy + w * x * t
    slope = (sw * sxy - sx * sy) / (sw * sxx - sx * sx)
    return max(1e-9, (sy - slope * sx) / sw), (1.0 / slope if slope > 0 else 1e12)


def network_link(platform: Path) -> tuple[float, float]:
    """Route latency (s, two links) and bandwidth (B/s) between two machines of the platform."""
    for link in ET.parse(platform).getroot().iter("link"):
        if link.get("id") == "node-0-link":
            return 2 * seconds(link.get("latency", "")), rate(link.get("bandwidth", ""))
    raise SystemExit(f"gige_check: {platform}: no node-0-link (calibrate-network measured one "
                     "machine only?)")


def seconds(text: str) -> float:
    m = re.fullmatch(r"([0-9.eE+-]+)(s|ms|us)", text)
    if not m:
        raise SystemExit(f"gige_check: cannot read the latency '{text}'")
    return float(m.group(1)) * {"s": 1.0, "ms": 1e-3, "us": 1e-6}[m.group(2)]


def rate(text: str) -> float:
    m = re.fullmatch(r"([0-9.eE+-]+)(Bps|kBps|MBps|GBps)", text)
    if not m:
        raise SystemExit(f"gige_check: cannot read the bandwidth '{text}'")
    return float(m.group(1)) * {"Bps": 1.0, "kBps": 1e3, "MBps": 1e6, "GBps": 1e9}[m.group(2)]


def model_time(model: str, latency: float, bandwidth: float, flows: int, nbytes: float) -> float:
    """A transfer of `nbytes` per flow, `flows` flows sharing one bottleneck link max-min
    fairly (1 = ping-pong's one way), under `model` (platforms/README.md, "Network model")."""
    lat_factor, bw_factor, window = FACTORS[model]
    per_flow = bw_factor * bandwidth / flows
    if window > 0:
        per_flow = min(per_flow, window / (2 * latency))
    return lat_factor * latency + nbytes / per_flow


def flows(pattern: str, senders: int) -> int:
    """The flows that share a series' bottleneck link: an incast's senders share rank 0's
    downlink; in an exchange each member's uplink (and downlink) carries one flow per other
    member; ping-pong has one."""
    return senders - 1 if pattern == "exchange" else senders


def network_tables(samples: dict, latency: float, bandwidth: float) -> tuple[list[str], list]:
    """Markdown lines and CSV rows: ping-pong, incast and exchange measured against the three
    models."""
    header = ["pattern", "senders", "bytes each", "measured µs", *[f"{m} µs" for m in MODELS],
              *[f"{m} error" for m in MODELS]]
    md, out = [], []
    for (pattern, senders), points in sorted(samples.items()):
        if pattern == "local":
            continue
        for nbytes, t in points:
            predicted = [model_time(m, latency, bandwidth, flows(pattern, senders), nbytes)
                         for m in MODELS]
            errors = [(p - t) / t for p in predicted]
            md.append([pattern, str(senders), str(nbytes), f"{t * 1e6:.1f}",
                       *[f"{p * 1e6:.1f}" for p in predicted], *[pct(e) for e in errors]])
            out.append(["network", pattern, senders, "", nbytes, t, *predicted, *errors])
    fits = ["| pattern | senders | fitted latency µs | fitted bandwidth MB/s (shared) |",
            "|---|---|---|---|"]
    for (pattern, senders), points in sorted(samples.items()):
        xs = [(b * flows(pattern, senders), t) for b, t in points]
        lat, bw = fit(xs)
        fits.append(f"| {pattern} | {senders} | {lat * 1e6:.1f} | {bw / 1e6:.1f} |")
    return ["\n".join(fits) + "\n", markdown_table(header, md)], out


# --- the frames --------------------------------------------------------------------------------

def scaled_platform(platform: Path, ranks: int, out: Path) -> Path:
    """The measured platform with each render host's speed times min(1, cores / ranks) and one
    core: the emulated hosts share this machine's cores, each rank rendering with one thread."""
    path = out / f"platform-{ranks}.xml"
    if path.exists():
        return path
    share = min(1.0, (os.cpu_count() or 1) / ranks)
    text = platform.read_text(encoding="utf-8")

    def host(m: re.Match) -> str:
        speed = float(m.group(2)) * share
        return f'{m.group(1)}speed="{speed:.6g}Gf" core="1"'

    text, count = re.subn(r'(<host id="node-\d+" )speed="([0-9.]+)Gf" core="\d+"', host, text)
    if count == 0:
        raise SystemExit(f"gige_check: {platform}: no render host with a speed in Gf")
    write_atomic(path, text)
    return path


class Scene(NamedTuple):
    """A frame step: its title in the tables, experiment, directory name and --set arguments."""
    title: str
    experiment: Path
    name: str
    sets: list[str]


def scenes(args: argparse.Namespace) -> list[Scene]:
    found = [Scene("direct send", DIRECT, "direct", [])]
    if not args.no_pipeline:
        found.append(Scene("pipeline", PIPELINE, "pipeline",
                           ["--set", "cluster@placement=one-per-host", "--set",
                            "cluster@cores_per_node=1"]))
    return found


def measured_run(args, d: Path, scene: Scene, n: int, algorithm: list[str],
                 repeats: int) -> list[dict]:
    if not (d / "results.json").exists():
        on_cluster(args, n, [args.sortlast, "run", str(scene.experiment), "--backend", "mpi",
                             "--set", f"cluster@nodes={n}", *scene.sets, *algorithm,
                             "--repeats", str(repeats), "--force", "--out", str(d)])
    return rows(d)


def measure_frames(args, out: Path, platforms: dict[int, Path]
                   ) -> dict[tuple[str, int, str], dict]:
    """The measured rows by key, per (scene name, ranks, algorithm suffix). Without
    --algorithms one run of --repeats frames each; with them --repeats rounds of one frame of
    every rank count and algorithm in turn, pooled as the MPI backend pools the repetitions of
    a run (the median frame's row). `platforms`: per rank count the simulations' platform,
    which the measured planner ("auto", the only algorithm that reads one) plans on too, so
    that both sides choose on the same prices (the experiments' own has one host)."""
    runs = [(s, n, suffix, sets) for s in scenes(args) for n in args.ranks
            for suffix, sets in algorithm_runs(args.algorithms)]
    if not args.algorithms:
        return {(s.name, n, suffix): {key(r): r for r in measured_run(
                    args, out / f"measured-{s.name}-{n}", s, n, sets, args.repeats)}
                for s, n, suffix, sets in runs}
    by_round: dict[tuple[str, int, str], dict[tuple, list[dict]]] = {}
    for r in range(args.repeats):
        for s, n, suffix, sets in runs:
            d = out / (f"measured-{s.name}-{n}{suffix}" if args.repeats == 1
                       else f"measured-{s.name}-{n}{suffix}-round-{r + 1}")
            for row in measured_run(args, d, s, n,
                                    [*sets, "--set", f"cluster@platform={platforms[n]}"], 1):
                by_round.setdefault((s.name, n, suffix), {}).setdefault(key(row), []).append(row)
    return {run: {k: pooled(v) for k, v in found.items()} for run, found in by_round.items()}


def simulate_frames(args, out: Path, scene: Scene, n: int, suffix: str, algorithm: list[str],
                    platform: Path) -> dict:
    simulated = {}
    for model in MODELS:
        d = out / f"simulated-{scene.name}-{n}{suffix}-{model}"
        if not (d / "results.json").exists():
            costs = ["--set", f"cost_model@file={args.cost_model}"] if args.cost_model != "shipped" else []
            run([args.sortlast, "run", str(scene.experiment), "--set", f"cluster@nodes={n}",
                 *scene.sets, *algorithm, "--set", f"cluster@platform={platform}", "--set",
                 f"cluster@network={model}", *costs, "--force", "--out", str(d)])
        simulated[model] = {key(r): r for r in rows(d)}
    return simulated


def network_part(row: dict) -> float:
    return row["compositing_s"] + row["gather_s"]


def shown_algorithm(measured: dict, sims: list[dict]) -> str:
    """The algorithm asked for; for the planner also what it chose (measured, and simulated
    where the simulation chose otherwise: the two plan on different platforms)."""
    if measured["strategy"] != "auto":
        return measured["strategy"]
    chosen = sorted({s["algorithm"] for s in sims} - {measured["algorithm"]})
    return f"auto ({measured['algorithm']}" + (
        f"; simulated {', '.join(chosen)})" if chosen else ")")


def frame_tables(results: list[tuple[str, dict, dict]], by_algorithm: bool
                 ) -> tuple[str, list, dict[str, dict[str, list[float]]]]:
    """The frame table (Markdown), CSV rows, and per algorithm ('' without --algorithms) and
    model the |errors| of compositing+gather. By algorithm, the table and the CSV rows have an
    algorithm column after the ranks."""
    header = ["scene", "ranks", *(["algorithm"] if by_algorithm else []), "transport",
              "compression", "occlusion", "measured comp+gather ms", *[f"{m} ms" for m in MODELS],
              *[f"{m} error" for m in MODELS], "measured frame ms",
              *[f"{m} frame ms" for m in MODELS], "same bytes"]
    md, out, errors = [], [], {}
    for name, measured, simulated in results:
        for k in sorted(measured):
            m = measured[k]
            sims = [simulated[model][k] for model in MODELS]
            part = network_part(m)
            errs = [(network_part(s) - part) / part for s in sims]
            algorithm = algorithm_name(k[1]) if by_algorithm else ""
            for model, e in zip(MODELS, errs):
                errors.setdefault(algorithm, {x: [] for x in MODELS})[model].append(abs(e))
            same = all(s["bytes_sent"] == m["bytes_sent"] for s in sims)
            shown = [shown_algorithm(m, sims)] if by_algorithm else []
            md.append([name, str(k[0]), *shown, k[2], k[3], k[4], ms(part),
                       *[ms(network_part(s)) for s in sims], *[pct(e) for e in errs],
                       ms(m["frame_time_s"]), *[ms(s["frame_time_s"]) for s in sims],
                       "yes" if same else f"no ({m['bytes_sent']} vs {sims[0]['bytes_sent']})"])
            out.append(["frame", name, k[0], *([k[1]] if by_algorithm else []),
                        f"{k[2]}/{k[3]}/{k[4]}", m["bytes_sent"], part,
                        *[network_part(s) for s in sims], *errs, m["frame_time_s"],
                        *[s["frame_time_s"] for s in sims]])
    return markdown_table(header, md), out, errors


def ranking_table(results: list[tuple[str, dict, dict]]) -> tuple[str, str]:
    """Per scene, ranks and configuration the algorithms from fastest to slowest, measured and
    under each model (compositing + gather, and frame), as a Markdown table, and a line
    counting where each model has the measured order and the measured fastest. The planner is
    not ranked (in a simulation it ties with its choice), its measured choice is shown."""
    groups: dict[tuple, list[tuple[str, dict, list[dict]]]] = {}
    chose: dict[tuple, str] = {}
    for name, measured, simulated in results:
        for k, m in measured.items():
            config = (name, k[0], f"{k[2]}/{k[3]}/{k[4]}")
            if k[1] == "auto":
                chose[config] = m["algorithm"]
            else:
                groups.setdefault(config, []).append(
                    (k[1], m, [simulated[model][k] for model in MODELS]))
    quantities = [("comp+gather", network_part), ("frame", lambda r: r["frame_time_s"])]
    md, same_order, same_fastest = [], {m: 0 for m in MODELS}, {m: 0 for m in MODELS}
    for (name, ranks, config), found in groups.items():
        for quantity, time in quantities:
            measured = [a for _, a in sorted((time(m), a) for a, m, _ in found)]
            cells = []
            for i, model in enumerate(MODELS):
                predicted = [a for _, a in sorted((time(sims[i]), a) for a, _, sims in found)]
                same_order[model] += predicted == measured
                same_fastest[model] += predicted[0] == measured[0]
                cells.append("same" if predicted == measured else " < ".join(predicted))
            md.append([name, str(ranks), config, quantity, " < ".join(measured), *cells,
                       chose.get((name, ranks, config), "—")])
    header = ["scene", "ranks", "configuration", "time", "measured, fastest first",
              *MODELS, "auto chose"]
    count = len(md)
    summary = "; ".join(f"{m}: the measured order {same_order[m]} of {count}, the measured "
                        f"fastest {same_fastest[m]} of {count}" for m in MODELS)
    return markdown_table(header, md), summary


# --- the tool ----------------------------------------------------------------------------------

def parse(argv: Optional[list[str]]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="result directory (new, or one to resume)")
    ap.add_argument("--ranks", type=int, nargs="+", default=[2, 3, 4],
                    help="rank counts (one rank per emulated host), each in [2, 8]")
    ap.add_argument("--repeats", type=int, default=5, help="measured frames per configuration")
    ap.add_argument("--repetitions", type=int, default=20,
                    help="calibrate-network's round trips per size (median kept)")
    ap.add_argument("--max-bytes", type=int, default=16 << 20,
                    help="largest ping-pong and incast message, bytes")
    ap.add_argument("--no-pipeline", action="store_true", help="skip the whole-pipeline runs")
    ap.add_argument("--quick", action="store_true",
                    help="ranks 2, 1 repeat, 1 MiB messages, no pipeline (seconds; for CI)")
    ap.add_argument("--cost-model", default="shipped",
                    help="cost model of the simulations: a file, or 'shipped' (the experiment's)")
    ap.add_argument("--rate", default="1gbit",
                    help="each emulated link's rate each way (tc's syntax: 1gbit, 250mbit); "
                    "below 1gbit where this machine cannot carry every link at full rate at "
                    "once (see the exchange rows)")
    ap.add_argument("--timeout", type=int, default=900, help="seconds per mpirun, at most")
    ap.add_argument("--sortlast", default=str(REPO / "build" / "sortlast"))
    ap.add_argument("--mpirun", default="mpirun")
    ap.add_argument("--algorithms", nargs="+", default=[], metavar="ALGORITHM",
                    help="run the frames once per compositing algorithm, interleaved frame by "
                         "frame (e.g. direct-send binary-swap radix-k tree auto)")
    args = ap.parse_args(argv)
    if args.quick:
        args.ranks, args.repeats, args.max_bytes, args.no_pipeline = [2], 1, 1 << 20, True
        args.repetitions = min(args.repetitions, 10)
    bad = [n for n in args.ranks if not 2 <= n <= 8]
    if bad:
        ap.error(f"--ranks: each must be in [2, 8] (one rank per emulated host), got {bad}")
    if not re.fullmatch(r"[1-9][0-9]*(kbit|mbit|gbit)", args.rate):
        ap.error(f"--rate: expected a rate like 1gbit or 250mbit, got '{args.rate}'")
    if args.repeats < 1 or args.repetitions < 1:
        ap.error("--repeats and --repetitions must be >= 1")
    if not 1024 <= args.max_bytes <= 1 << 28:
        ap.error(f"--max-bytes must be in [1024, 2^28], got {args.max_bytes}")
    if args.cost_model != "shipped" and not Path(args.cost_model).is_file():
        ap.error(f"--cost-model: no such file {args.cost_model}")
    if not Path(args.sortlast).is_file():
        ap.error(f"--sortlast: {args.sortlast} does not exist (build the project first)")
    refused = unknown_algorithms(DIRECT, args.algorithms)
    if refused:
        ap.error(refused)
    if (args.out / "gige_check.md").exists():
        ap.error(f"--out: {args.out} already holds a finished check (gige_check.md); "
                 "choose a new directory")
    args.ranks = sorted(set(args.ranks))
    return args


def calibrate(args: argparse.Namespace, out: Path) -> tuple[Path, Path]:
    platform, samples = out / "gige-platform.xml", out / "network-samples.csv"
    if not (platform.exists() and samples.exists()):
        hosts = max(args.ranks)
        on_cluster(args, hosts, [args.sortlast, "calibrate-network", "--out", str(platform),
                                 "--samples", str(samples), "--force", "--max-bytes",
                                 str(args.max_bytes), "--repetitions", str(args.repetitions),
                                 "--reference-platform",
                                 str(REPO / "platforms" / "this-machine.xml")],
                   first_slots=2)
    return platform, samples


def main(argv: Optional[list[str]] = None) -> int:
    args = parse(argv)
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)
    try:
        platform, samples_file = calibrate(args, out)
        platforms = {n: scaled_platform(platform, n, out) for n in args.ranks}
        measured = measure_frames(args, out, platforms)
        results = []
        for s in scenes(args):
            for n in args.ranks:
                for suffix, algorithm in algorithm_runs(args.algorithms):
                    results.append((s.title, measured[(s.name, n, suffix)], simulate_frames(
                        args, out, s, n, suffix, algorithm, platforms[n])))
    except Skipped as e:
        print(f"gige_check: skipped, nothing measured: {e}", file=sys.stderr)
        return SKIPPED
    latency, bandwidth = network_link(platform)
    net_md, net_csv = network_tables(read_samples(samples_file), latency, bandwidth)
    by_algorithm = bool(args.algorithms)
    frame_md, frame_csv, errors = frame_tables(results, by_algorithm)
    if by_algorithm:  # the network rows' empty algorithm cell
        net_csv = [[*r[:3], "", *r[3:]] for r in net_csv]
    ranking = ranking_table(results) if by_algorithm else None
    write_report(args, out, platform, latency, bandwidth, net_md, frame_md, errors, ranking,
                 net_csv + frame_csv)
    return 0


def error_summary(errors: dict[str, list[float]]) -> tuple[str, str]:
    """Per model the mean |error| and the rows within ±10 % of a list of |errors|, and the
    model with the least mean."""
    mean = {m: sum(e) / len(e) for m, e in errors.items() if e}
    within = {m: sum(x <= 0.10 for x in e) for m, e in errors.items()}
    count = len(errors[MODELS[0]])
    return (", ".join(f"{m}: mean |error| {mean[m] * 100:.1f} %, {within[m]} of {count} "
                      "within ±10 %" for m in MODELS), min(mean, key=mean.get))


def write_report(args, out: Path, platform: Path, latency: float, bandwidth: float,
                 net_md: list[str], frame_md: str, errors: dict[str, dict[str, list[float]]],
                 ranking: Optional[tuple[str, str]], csv_rows: list) -> None:
    header = ["table", "pattern_or_scene", "senders_or_ranks",
              *(["algorithm"] if args.algorithms else []), "configuration", "bytes",
              "measured_s", *[f"{m}_s" for m in MODELS], *[f"{m}_rel_error" for m in MODELS],
              "measured_frame_s", *[f"{m}_frame_s" for m in MODELS]]
    write_atomic(out / "gige_check.csv", csv_text(header, csv_rows))
    summary, best = error_summary({m: [x for e in errors.values() for x in e[m]]
                                   for m in MODELS})
    if args.algorithms:
        frames = (f"median of {args.repeats} frames, one a round (after a warm-up), the "
                  "rounds over every rank count and algorithm in turn")
    else:
        frames = f"median of {args.repeats} frames"
    md = ["# Emulated Gigabit cluster: measured against LV08, CM02 and exact", "",
          f"MPI over TCP (btl tcp,self) between {', '.join(map(str, args.ranks))} emulated hosts "
          "of this machine (`experiments/netns_cluster.sh`: one network namespace per host, "
          f"veth into one bridge, tbf {args.rate} each way, burst 16 kB). Platform "
          f"`{platform.name}` from `sortlast calibrate-network` on the same cluster: "
          f"machine-to-machine latency {latency * 1e6:.1f} µs, bandwidth "
          f"{bandwidth / 1e6:.1f} MB/s (full-duplex links).", "",
          "## Ping-pong (one way), incast (all senders to rank 0 at once) and exchange (every "
          "member to every other at once, as in the direct send)", "",
          "Fits (latency + bytes received in all / bandwidth):", "", net_md[0],
          "Each model's closed form on the fitted link (LV08: 13.01 × latency, 0.97 × "
          "bandwidth; CM02: a 4 MiB TCP window bound; exact: neither); an incast's senders "
          "share rank 0's downlink max-min fairly; an exchange of N members loads every "
          "uplink and downlink with N-1 flows at once (full-duplex links):", "", net_md[1],
          "## Frames: compositing + gather", "",
          f"`sortlast run --backend mpi`, one rank per emulated host, {frames}; simulated on "
          "the measured platform with each host's speed scaled to its "
          "share of this machine's cores (`platform-N.xml`). Direct send: "
          "`gige-direct-send.xml` (full-screen rectangles, render of next to nothing); "
          "pipeline: `mpi-check.xml`, one render thread per rank.", "", frame_md,
          f"Compositing + gather, {summary}. Best: **{best}**.", ""]
    if ranking:
        per_algorithm = "; ".join(f"{a}: " + error_summary(e)[0] for a, e in errors.items())
        md += [f"Per algorithm, {per_algorithm}.", "",
               "## The algorithms from fastest to slowest", "",
               "Per configuration, by the measured time and by each model's (`same`: the "
               "measured order).", "", ranking[0], f"{ranking[1]}.", ""]
    write_atomic(out / "gige_check.md", "\n".join(md) + "\n")
    print(f"wrote {out / 'gige_check.md'}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
