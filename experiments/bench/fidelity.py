#!/usr/bin/env python3
"""Fidelity levels against each other (sim/README.md, "Fidelity levels"): every shipped
experiment simulated at `full`, `balanced` and `fast`, and a table of host time per level,
frame-time error against `full` (max and median |relative error| over the configurations) and
the host-time speed-up.

    python3 -m experiments.bench.fidelity [--experiments a.xml,b.xml] [--levels full,balanced,fast]
        [--no-reduce] [--large-nodes 128,256] [--out F.md --out F.json ...]

Each experiment runs as shipped unless its REDUCTIONS entry says otherwise: the large scenes at
smaller sizes and images, and sweeps cut to the dimensions the levels differ in (occlusion, node
counts, algorithms), so that all levels of all experiments take minutes, not hours (--no-reduce
runs them whole). --large-nodes adds the case the aggregated flows are for: the sim_overhead
benchmark's 256^3 head, 1024x768, step 0.5, bricks of 16, direct send on the 1024-node paper
cluster under the exact network, at those node counts. Host time is the sum of the
configurations' host_wall_s (each simulation in its child process, the bricks built before).
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
from pathlib import Path

from experiments.bench import benchlib

LEVELS = ["full", "balanced", "fast"]

# --set overrides per shipped experiment: what keeps its run short, and why.
SMALL_IMAGE = ["image@width=256", "image@height=192"]
REDUCTIONS: dict[str, list[str]] = {
    # 720 configurations: one platform, scene and encoding; every algorithm, both occlusions.
    "compositing.xml": ["cluster@platform=platforms/paper-cluster-1024.xml", "camera@fov=40",
                        "compositing@encoding=raw", "cluster@nodes=64"],
    "default.xml": ["compositing@compression=none"],
    "fig11-supernova.xml": ["dataset@size=192", "render@step=0.5", "cluster@nodes=8",
                            *SMALL_IMAGE],
    # platforms/this-machine.xml has one host: its two nodes share it.
    "gige-direct-send.xml": ["cluster@placement=round-robin"],
    # 1024 nodes under `full` take minutes of SimGrid flows; 256 is where `balanced` differs.
    "future-work.xml": ["cluster@nodes=256"],
    # 4096 nodes under `full` would take hours: 256 nodes (each level's choices apply from
    # there), a 256^3 volume (4096 bricks of 16) and a 256x256 image; both platforms, both
    # algorithms, occlusion off and on.
    "scaling.xml": ["cluster@nodes=256", "dataset@size=256", "image@width=256",
                    "image@height=256", "compositing@compression=none"],
    "mpi-check.xml": SMALL_IMAGE,
    "paper-shading-skip.xml": SMALL_IMAGE,
    "paper-single-node-opteron.xml": SMALL_IMAGE,
    "paper-single-node-xeon.xml": SMALL_IMAGE,
    "table2-beetle.xml": ["dataset@size=192", "render@step=0.5", "compositing@compression=none",
                          *SMALL_IMAGE],
    "table2-head.xml": ["render@step=0.5", "compositing@compression=none", *SMALL_IMAGE],
    "table2-supernova.xml": ["dataset@size=192", "render@step=0.5",
                             "compositing@compression=none", *SMALL_IMAGE],
}


def large_xml(nodes: list[int]) -> str:
    platform = benchlib.REPO / "platforms" / "paper-cluster-1024.xml"
    return ('<experiment name="large-direct-send">\n  <dataset name="head-ct-256"/>\n'
            '  <transfer_function preset="head-tents"/>\n'
            '  <camera fov="30" distance="549.87"/>\n  <image width="1024" height="768"/>\n'
            '  <render step="0.5" brick_size="16" threads="1"/>\n'
            f'  <cluster platform="{platform}" nodes="2" network="exact"/>\n'
            '  <compositing algorithm="direct-send"/>\n'
            f'  <sweep><param name="cluster@nodes" values="{" ".join(map(str, nodes))}"/>'
            '</sweep>\n</experiment>\n')


def run(sortlast: Path, xml: Path, level: str, sets: list[str], out: Path) -> tuple[list, float]:
    args = ["--force", "--fidelity", level]
    for s in sets:
        args += ["--set", s]
    return benchlib.run_experiment_rows(sortlast, xml, out, args)


def summarize(name: str, by_level: dict[str, list], walls: dict[str, float]) -> dict:
    full = by_level["full"]
    out = {"experiment": name, "configurations": len(full), "levels": {}}
    for level, rows in by_level.items():
        errors = [abs(r["frame_time_s"] / f["frame_time_s"] - 1) for f, r in zip(full, rows)
                  if f["frame_time_s"] > 0]
        host = sum(r["host_wall_s"] for r in rows)
        out["levels"][level] = {
            "host_s": host, "run_wall_s": walls[level],
            "max_err": max(errors, default=0.0), "median_err": statistics.median(errors or [0]),
            "speedup": sum(f["host_wall_s"] for f in full) / host if host > 0 else 0.0}
    return out


def markdown(results: list[dict], levels: list[str]) -> str:
    head = "| experiment | configs |" + "".join(
        f" {lv} host s | {lv} err max / median | {lv} speed-up |" for lv in levels)
    lines = [head, "|" + "---|" * (2 + 3 * len(levels))]
    for r in results:
        cells = [r["experiment"], str(r["configurations"])]
        for lv in levels:
            x = r["levels"][lv]
            cells += [f"{x['host_s']:.2f}",
                      f"{100 * x['max_err']:.3f} % / {100 * x['median_err']:.3f} %",
                      f"{x['speedup']:.2f}x"]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sortlast", default=str(benchlib.REPO / "build" / "sortlast"))
    ap.add_argument("--experiments", default="",
                    help="comma-separated experiment files (default: every experiments/*.xml)")
    ap.add_argument("--levels", default=",".join(LEVELS))
    ap.add_argument("--no-reduce", action="store_true", help="run the experiments as shipped")
    ap.add_argument("--large-nodes", default="", help="node counts of the large direct-send case")
    ap.add_argument("--out", action="append", default=[], help="write .md or .json")
    args = ap.parse_args()
    levels = [lv for lv in args.levels.split(",") if lv]
    if "full" not in levels or any(lv not in LEVELS for lv in levels):
        print(f"fidelity: --levels must include full and name only {LEVELS}", file=sys.stderr)
        return 2
    sortlast = Path(args.sortlast)
    benchlib.check_sortlast(sortlast)
    files = ([Path(p) for p in args.experiments.split(",") if p] if args.experiments
             else sorted((benchlib.REPO / "experiments").glob("*.xml")))
    results, failed = [], []
    with tempfile.TemporaryDirectory() as tmp:
        cases = [(f.name, f.resolve(), [] if args.no_reduce else REDUCTIONS.get(f.name, []))
                 for f in files]
        if args.large_nodes:
            xml = Path(tmp) / "large.xml"
            xml.write_text(large_xml([int(n) for n in args.large_nodes.split(",")]))
            cases.append((f"head 256^3 direct send, {args.large_nodes} nodes", xml, []))
        for name, xml, sets in cases:
            by_level, walls = {}, {}
            try:
                for level in levels:
                    benchlib.log(f"{name}: {level}")
                    by_level[level], walls[level] = run(sortlast, xml, level, sets,
                                                        Path(tmp) / f"{xml.stem}-{level}")
            except benchlib.BenchError as e:  # the others still run; the table says so
                benchlib.log(f"{name}: {e}")
                failed.append(name)
                continue
            results.append(summarize(name, by_level, walls))
            results[-1]["sets"] = sets
            results[-1]["rows"] = {lv: [{"nodes": r["nodes"], "occlusion": r["occlusion"],
                                         "algorithm": r["algorithm"],
                                         "frame_time_s": r["frame_time_s"],
                                         "host_wall_s": r["host_wall_s"]} for r in rows]
                                   for lv, rows in by_level.items()}
            sys.stdout.write(markdown(results[-1:], levels))
            sys.stdout.flush()
    md = markdown(results, levels)
    if failed:
        md += "\nFailed to run (see the log): " + ", ".join(failed) + "\n"
    for out in args.out:
        p = Path(out)
        p.parent.mkdir(parents=True, exist_ok=True)
        text = json.dumps(results, indent=1) if p.suffix == ".json" else md
        tmp_path = p.with_name(p.name + ".tmp")
        tmp_path.write_text(text)
        tmp_path.replace(p)
    print(md)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except benchlib.BenchError as e:
        print(f"fidelity: {e}", file=sys.stderr)
        sys.exit(1)
