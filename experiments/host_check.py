#!/usr/bin/env python3
"""Measured on this machine against simulated for it: the real threaded node renderer on 1 and 2
threads, and the simulator's prediction for platforms/this-machine.xml (1 node, 1 and 2 cores)
with the cost model calibrated here.

    .venv/bin/python -m experiments.host_check [--datasets head,beetle,supernova] [--frames 6]
        [--rounds 3] [--cost-model FILE] [--out DIR]

Each dataset's bricks and tables are built once (`sortlast.Renderer`, the package of the build
tree that holds --sortlast, else the installed one) and held for the whole check. Then, --rounds
times, the datasets in turn: F frames of the dataset, each at 1 and at 2 threads in turn (the
first count alternating between rounds), the camera turning 1° of azimuth a frame, as `sortlast
render --threads 1,2 --frames F --azimuth-increment 1` renders them, the first frame of each
count discarded as warm-up; measured = median of every timed frame of a dataset and thread
count (the node renderer's frame time, `render_s`), with min and max. Before each run `sortlast probe` measures the
memory's latency (other tenants' use of the shared caches, experiments/bench/README.md,
"Caveats"); the runs whose probe is within LATENCY_CHANGE of the check's least are its quiet
runs, and the median of their frames is reported beside the median of all. Simulated =
the render phase (`render_s`) of `sortlast run` on this machine's platform for the same scene and
view (the first timed frame's camera), which is what the node renderer's frame time covers: all
bricks rendered and blended, no image sent. Writes DIR/host_check.md and .csv (refused if they
exist) with columns measured, simulated and relative error.
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from experiments.bench import benchlib
from experiments.build_tree import import_sortlast
from experiments.reportlib import (LATENCY_CHANGE, BusyMachine, csv_text, memory_latency_ns,
                                   quiet_runs, write_atomic)
from experiments import entry

REPO = Path(__file__).resolve().parent.parent

# The datasets of the comparison: the 256^3 head, the 512^3 beetle stand-in and a mid-size
# (432^3) supernova stand-in, each at 1024x768, step 0.5 voxel, with its usual transfer function.
DATASETS = {
    # name: (dataset, transfer function, camera attributes other than the azimuth, azimuth)
    "head": ('<dataset name="head-ct-256"/>',
             '<transfer_function preset="head-tents" unit_length="1"/>',
             'elevation="0" distance="549.87"', 0.0),
    "beetle": ('<dataset generator="beetle" size="512" seed="1"/>',
               '<transfer_function preset="isosurfaces" centres="1200 2400" half_width="300" '
               'opacity="0.3" unit_length="1"/>', 'elevation="20"', 30.0),
    "supernova": ('<dataset generator="supernova" size="432" seed="1"/>',
                  '<transfer_function preset="isosurfaces" centres="0.5 0.8 1.1 1.4" '
                  'half_width="0.06" opacity="0.15" unit_length="1"/>', 'elevation="20"', 30.0),
}
COMMON = ('  <image width="1024" height="768"/>\n'
          '  <render step="0.5" step_unit="voxel" brick_size="32"/>\n'
          '  <shading ambient="0.2" diffuse="0.7" specular="0.2" power="20"/>\n')


def scene_elements(name: str, azimuth_turn: float = 0.0) -> str:
    dataset, tf, camera, azimuth = DATASETS[name]
    return (f'  {dataset}\n  {tf}\n  <camera projection="perspective" fov="30" '
            f'azimuth="{azimuth + azimuth_turn:g}" {camera}/>\n{COMMON}')


def scene_xml(name: str) -> str:
    return f'<scene name="{name}">\n{scene_elements(name)}</scene>\n'


def experiment_xml(name: str, cost_model: str | None) -> str:
    """1 node of this machine with 1 and 2 cores, at the view of the first timed frame."""
    platform = REPO / "platforms" / "this-machine.xml"
    cost = f'  <cost_model file="{cost_model}"/>\n' if cost_model else ""
    return (f'<experiment name="host-check-{name}">\n{scene_elements(name, 1.0)}'
            f'  <cluster platform="{platform}" nodes="1" cores_per_node="1"/>\n{cost}'
            '  <sweep><param name="cluster@cores_per_node" values="1 2"/></sweep>\n'
            '</experiment>\n')


def simulate(sortlast: Path, xml: Path, out: Path) -> dict[int, dict]:
    argv = [str(sortlast), "run", str(xml), "--out", str(out)]
    benchlib.log("  $ " + " ".join(argv))
    proc = subprocess.run(argv, capture_output=True, text=True, cwd=REPO)
    if proc.returncode != 0:
        raise benchlib.BenchError(f"sortlast run failed:\n{proc.stderr}\n{proc.stdout}")
    rows = json.loads((out / "results.json").read_text())["rows"]
    return {int(r["cores_per_node"]): r for r in rows}


def measure_run(renderer, azimuth: float, counts: tuple[int, ...],
                frames: int) -> tuple[dict[int, list[float]], dict[int, dict]]:
    """Frames 0 .. frames - 1 of one run, frame f at azimuth + f degrees and at each thread count
    of `counts` in turn: per thread count the frame times in seconds after the first (warm-up),
    and the counters of its last frame."""
    times: dict[int, list[float]] = {t: [] for t in counts}
    counters: dict[int, dict] = {}
    for f in range(frames):
        for threads in counts:
            _, c = renderer.render(threads=threads, azimuth=azimuth + f)
            times[threads].append(float(c["render_s"]))
            counters[threads] = c
    return {t: v[1:] for t, v in times.items()}, counters


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sortlast", default=str(REPO / "build" / "sortlast"))
    ap.add_argument("--datasets", default=",".join(DATASETS))
    ap.add_argument("--frames", type=int, default=6, help="frames per run, the first discarded")
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--cost-model", default=None, help="cost model file (default: built-in)")
    ap.add_argument("--out", default="out/host-check")
    args = ap.parse_args()
    names = [n for n in args.datasets.split(",") if n]
    unknown = [n for n in names if n not in DATASETS]
    if unknown or args.frames < 2 or args.rounds < 1:
        print(f"host_check: unknown dataset(s) {unknown} (known: {', '.join(DATASETS)}), or "
              "--frames < 2, or --rounds < 1", file=sys.stderr)
        return 2
    out = Path(args.out)
    targets = [out / "host_check.md", out / "host_check.csv"]
    if any(t.exists() for t in targets):
        print(f"host_check: {out} already holds results; choose another --out", file=sys.stderr)
        return 2
    sortlast = Path(args.sortlast)
    benchlib.check_sortlast(sortlast)
    module = import_sortlast(sortlast.resolve().parent, prefer_build=True)
    cost = str(Path(args.cost_model).resolve()) if args.cost_model else None

    thread_counts = (1, 2)
    configs = [(n, t) for n in names for t in thread_counts]
    frames: dict[tuple[str, int], list[float]] = {c: [] for c in configs}
    # Per configuration each run's timed frames, and per dataset the memory latency probed
    # before each run, both in round order.
    runs: dict[tuple[str, int], list[list[float]]] = {c: [] for c in configs}
    probes: dict[str, list[float | None]] = {n: [] for n in names}
    work: dict[tuple[str, int], dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        scenes = {n: Path(tmp) / f"{n}.xml" for n in names}
        for n, p in scenes.items():
            p.write_text(scene_xml(n))
        renderers = {}
        for n in names:  # every dataset's bricks at once, built before any frame is timed
            renderers[n] = module.Renderer(str(scenes[n]))
            benchlib.log(f"{n}: bricks built in {renderers[n].brick_build_s:.1f} s")
        busy = BusyMachine(sortlast).start()
        for r in range(args.rounds):
            counts = thread_counts if r % 2 == 0 else thread_counts[::-1]
            for name in benchlib.rotated(names, r):
                probe = memory_latency_ns(sortlast)
                probes[name].append(probe)
                benchlib.log(f"round {r + 1}/{args.rounds}: {name}, threads "
                             f"{','.join(map(str, counts))}; memory latency "
                             + ("unknown" if probe is None else f"{probe:.0f} ns"))
                timed, counters = measure_run(renderers[name], DATASETS[name][3], counts,
                                              args.frames)
                for threads in counts:
                    frames[(name, threads)] += timed[threads]
                    runs[(name, threads)].append(timed[threads])
                    work[(name, threads)] = counters[threads]
        busy_share, latencies = busy.share(), busy.latencies()
        del renderers  # their bricks, before the simulations fork theirs
        simulated: dict[str, dict[int, dict]] = {}
        for name in names:
            xml = Path(tmp) / f"{name}-experiment.xml"
            xml.write_text(experiment_xml(name, cost))
            simulated[name] = simulate(sortlast, xml, Path(tmp) / f"run-{name}")

    header = ["dataset", "threads", "measured ms (median)", "min–max ms", "simulated ms",
              "rel. error", "quiet runs: measured ms (median)", "quiet runs: rel. error",
              "segments (last measured frame)", "segments (simulated)"]
    flags = iter(quiet_runs([p for n in names for p in probes[n]]))
    quiet = {n: [next(flags) for _ in probes[n]] for n in names}  # per dataset, round order
    rows, csv_rows = [], []
    for name, threads in configs:
        m = statistics.median(frames[(name, threads)])
        lo, hi = min(frames[(name, threads)]), max(frames[(name, threads)])
        s = simulated[name][threads]["render_s"]
        err = (s - m) / m
        calm = [f for timed, q in zip(runs[(name, threads)], quiet[name]) if q for f in timed]
        mq = statistics.median(calm) if calm else float("nan")
        err_q = (s - mq) / mq if calm else float("nan")
        seg_m = work[(name, threads)].get("segments", float("nan"))
        seg_s = simulated[name][threads]["segments"]
        rows.append([name, str(threads), f"{m * 1e3:.1f}", f"{lo * 1e3:.1f}–{hi * 1e3:.1f}",
                     f"{s * 1e3:.1f}", f"{err * 100:+.1f} %",
                     f"{mq * 1e3:.1f} ({len(calm)} frames)" if calm else "—",
                     f"{err_q * 100:+.1f} %" if calm else "—", f"{seg_m:.0f}", str(seg_s)])
        csv_rows.append([name, threads, m, lo, hi, s, err, len(frames[(name, threads)]), mq,
                         err_q, len(calm)])
    probe_text = "; ".join(f"{n} " + "/".join("?" if p is None else f"{p:.0f}"
                                              for p in probes[n]) for n in names)
    md = ("# Measured on this machine against simulated for it\n\n"
          f"Real node renderer, {args.rounds} round(s) × {args.frames - 1} timed frame(s) per "
          "configuration; simulated render phase on platforms/this-machine.xml, cost model "
          f"{args.cost_model or 'built-in defaults'}. 1024x768, step 0.5 voxel. "
          f"{BusyMachine.sentence(busy_share, latencies)} Memory latency before each run, "
          f"ns, round by round: {probe_text}; quiet runs are those within {LATENCY_CHANGE:g}× "
          "of the least.\n\n" +
          benchlib.markdown_table(header, rows) + "\n")
    csv_header = ["dataset", "threads", "measured_s", "measured_min_s", "measured_max_s",
                  "simulated_s", "relative_error", "frames", "measured_quiet_s",
                  "relative_error_quiet", "frames_quiet"]
    for target, text in zip(targets, [md, csv_text(csv_header, csv_rows)]):
        write_atomic(target, text)
    print(md)
    return 0


if __name__ == "__main__":
    entry.run(main, "host_check", benchlib.BenchError, code=1)
