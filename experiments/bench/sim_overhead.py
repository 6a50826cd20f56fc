#!/usr/bin/env python3
"""Host overhead of the simulator: the host time and memory of simulating one frame on N nodes
against rendering the same frame with the kernel alone on one thread.

    python3 -m experiments.bench.sim_overhead [--scene head|supernova] [--nodes 2,8,32,64,256]
        [--rounds 2] [--platform FILE] [--algorithm direct-send|binary-swap|radix-k|tree]
        [--network LV08|exact|CM02] [--brick-size 32] [--out F.md --out F.json ...]

Per round: `sortlast render` of the scene (1 thread, 2 frames; the second, warm frame is the
reference), then one `sortlast run` whose sweep simulates the same frame on every node count of
--nodes (paper cluster extended to 256 nodes unless --platform, LV08 unless --network, direct
send unless --algorithm, no compression or occlusion), each in its own process. Past 512 nodes
the 256^3 head needs --brick-size 16 (one brick at least per node). The overhead of N nodes is the simulation's host_wall_s (simulate() in the child: actors,
real brick rendering, direct send, compositing, SimGrid) over the kernel frame of the same round;
its memory is the child's peak resident set (which includes the bricks it shares with the
parent). The head renders exactly the kernel frame's rays and segments at every node count; the
supernova has opaque pixels, so its work grows with the node count (a node skips only the rays
its own bricks made opaque), and the table's rays and segments columns show by how much.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
from pathlib import Path

from experiments.bench import benchlib
from experiments import entry

SCENES = {
    # The default scene's camera on the 256^3 head; the 864^3 supernova at four isosurfaces.
    "head": ('<dataset name="head-ct-256"/>', '<transfer_function preset="head-tents"/>',
             '<camera fov="30" distance="549.87"/>'),
    "supernova": ('<dataset generator="supernova" size="864" seed="1"/>',
                  '<transfer_function preset="isosurfaces" centres="0.5 0.8 1.1 1.4" '
                  'half_width="0.06" opacity="0.15" unit_length="1"/>',
                  '<camera projection="perspective" fov="30" azimuth="30" elevation="20"/>'),
}


def scene_xml(scene: str, brick_size: int) -> str:
    dataset, tf, camera = SCENES[scene]
    return (f'<scene>\n  {dataset}\n  {tf}\n  {camera}\n  <image width="1024" height="768"/>\n'
            f'  <render step="0.5" brick_size="{brick_size}" threads="1"/>\n</scene>\n')


def experiment_xml(scene: str, nodes: list[int], args: argparse.Namespace) -> str:
    dataset, tf, camera = SCENES[scene]
    network = f' network="{args.network}"' if args.network else ""
    return (f'<experiment name="sim-overhead-{scene}">\n  {dataset}\n  {tf}\n  {camera}\n'
            f'  <image width="1024" height="768"/>\n'
            f'  <render step="0.5" brick_size="{args.brick_size}" threads="1"/>\n'
            f'  <cluster platform="{Path(args.platform).resolve()}" nodes="2"{network}/>\n'
            f'  <compositing algorithm="{args.algorithm}"/>\n'
            f'  <sweep><param name="cluster@nodes" values="{" ".join(map(str, nodes))}"/></sweep>\n'
            f'</experiment>\n')


def run_simulation(sortlast: Path, xml: Path, out: Path,
                   fidelity: str | None = None) -> tuple[list[dict], float]:
    return benchlib.run_experiment_rows(sortlast, xml, out,
                                        ["--fidelity", fidelity] if fidelity else [])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sortlast", default=str(benchlib.REPO / "build" / "sortlast"))
    ap.add_argument("--scene", choices=sorted(SCENES), default="head")
    ap.add_argument("--nodes", default="2,8,32,64,256", help="comma-separated node counts")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--platform", default=str(benchlib.REPO / "platforms" / "paper-cluster-256.xml"))
    ap.add_argument("--algorithm", default="direct-send",
                    choices=["direct-send", "binary-swap", "radix-k", "tree", "auto"])
    ap.add_argument("--network", choices=["LV08", "exact", "CM02"],
                    help="the cluster's network model (default: the experiment default, LV08)")
    ap.add_argument("--brick-size", type=int, default=32)
    ap.add_argument("--fidelity", choices=["full", "balanced", "fast"],
                    help="the simulator's fidelity level (sim/README.md; default balanced)")
    ap.add_argument("--out", action="append", default=[], help="write .md, .csv or .json")
    args = ap.parse_args()
    benchlib.check_out_option(ap, args)
    try:
        nodes = [int(n) for n in args.nodes.split(",") if n]
    except ValueError:
        print(f"sim_overhead: --nodes: not a list of integers: '{args.nodes}'", file=sys.stderr)
        return 2
    if not nodes or min(nodes) < 1 or args.rounds < 1 or args.brick_size < 1:
        print("sim_overhead: --nodes must be at least 1, --rounds and --brick-size at least 1 "
              "(sortlast run refuses node counts beyond the platform or the brick grid)",
              file=sys.stderr)
        return 2
    if not Path(args.platform).is_file():
        print(f"sim_overhead: --platform: no such file: {args.platform}", file=sys.stderr)
        return 2
    sortlast = Path(args.sortlast)
    benchlib.check_sortlast(sortlast)

    kernel_ms: list[float] = []
    kernel_peak: list[float] = []
    sim: dict[int, list[dict]] = {n: [] for n in nodes}
    with tempfile.TemporaryDirectory() as tmp:
        scene = Path(tmp) / "scene.xml"
        scene.write_text(scene_xml(args.scene, args.brick_size))
        xml = Path(tmp) / "experiment.xml"
        xml.write_text(experiment_xml(args.scene, nodes, args))
        for r in range(args.rounds):
            benchlib.log(f"round {r + 1}/{args.rounds}: kernel alone")
            k = benchlib.run_sortlast(sortlast, scene, ["--frames", "2"], log=benchlib.log)
            kernel_ms.append(k.timed(1)[0].ms)
            kernel_peak.append(k.peak_mib or float("nan"))
            benchlib.log(f"round {r + 1}/{args.rounds}: simulated on {args.nodes} nodes")
            rows, _ = run_simulation(sortlast, xml, Path(tmp) / f"run-{r}", args.fidelity)
            for row in rows:
                row["kernel_ms_same_round"] = kernel_ms[-1]
                sim[int(row["nodes"])].append(row)

    header = ["nodes", "host s per simulated frame", "overhead (sim / kernel, per round)",
              "peak MiB", "rays", "segments", "bytes sent"]
    table = []
    for n in nodes:
        rs = sim[n]
        ratios = [row["host_wall_s"] * 1e3 / row["kernel_ms_same_round"] for row in rs]
        table.append([str(n), " / ".join(f"{row['host_wall_s']:.3f}" for row in rs),
                      " / ".join(f"{x:.2f}" for x in ratios),
                      f"{max(row['host_peak_mib'] for row in rs):.0f}",
                      str(rs[0]["rays_cast"]), str(rs[0]["segments"]), str(rs[0]["bytes_sent"])])
    md = (f"# Simulator host overhead: {args.scene}, 1024x768, step 0.5 voxel, bricks of "
          f"{args.brick_size}, {args.algorithm} on {Path(args.platform).name}"
          f"{', network ' + args.network if args.network else ''}\n\n"
          f"Kernel alone (1 thread, warm frame): "
          f"{' / '.join(f'{ms:.0f}' for ms in kernel_ms)} ms per round, peak "
          f"{max(kernel_peak):.0f} MiB.\n\n" +
          benchlib.markdown_table(header, table, ["r"] * len(header)) + "\n")
    csv_rows = [[n, row["host_wall_s"], row["kernel_ms_same_round"] / 1e3,
                 row["host_wall_s"] * 1e3 / row["kernel_ms_same_round"], row["host_peak_mib"]]
                for n in nodes for row in sim[n]]
    csv = benchlib.csv_text(["nodes", "host_wall_s", "kernel_s", "overhead", "host_peak_mib"],
                            csv_rows)
    data = {"machine": benchlib.machine_header(), "scene": args.scene, "kernel_ms": kernel_ms,
            "kernel_peak_mib": kernel_peak, "rows": {str(n): sim[n] for n in nodes},
            "median_overhead": {str(n): statistics.median(
                row["host_wall_s"] * 1e3 / row["kernel_ms_same_round"] for row in sim[n])
                for n in nodes}}
    print(md)
    benchlib.write_outputs(args.out, md, csv, data)
    return 0


if __name__ == "__main__":
    entry.run(main, "sim_overhead", benchlib.BenchError, code=1)
