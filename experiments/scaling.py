#!/usr/bin/env python3
"""The scaling study (experiments/scaling.xml; experiments/README.md, "The scaling study"): the
paper's approach from 64 to 4096 nodes, strong and weak scaling, GigE and InfiniBand EDR.

    .venv/bin/python -m experiments.scaling --out report/scaling
    .venv/bin/python -m experiments.scaling --out DIR --nodes 64 128 --weak 256:64 \\
        --set image@width=64 --set image@height=64

Strong scaling: one `sortlast run experiments/scaling.xml --set cluster@nodes=N` per node count
into OUT/strong-N (journaled: an interrupted study resumes where it stopped). Weak scaling: the
same experiment with the volume grown with the node count, one run per SIZE:NODES pair of
--weak into OUT/weak-SIZE-NODES (the default pairs keep 2^18 voxels a node: 256^3 on 64 nodes,
512^3 on 512, 1024^3 on 4096). Occlusion on is simulated up to --occlusion-up-to nodes only
(default: all), since the span exchange's host time grows with the pairs of nodes whose rects
meet. Then OUT/scaling.md (the section: the answer in words, the tables), OUT/scaling.csv and
OUT/scaling-{strong,weak}.png. Times are simulated seconds.
"""
from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any, Optional

from experiments.reportlib import csv_text, markdown_table, save_figure_atomic, write_atomic

REPO = Path(__file__).resolve().parent.parent
EXPERIMENT = REPO / "experiments" / "scaling.xml"
NODES = (64, 128, 256, 512, 1024, 2048, 4096)
WEAK = ("256:64", "512:512", "1024:4096")
# What a variant is, besides the node count: the rows compared with each other.
VARIANT = ("platform", "algorithm", "compression", "occlusion")


def platform_name(row: dict) -> str:
    return Path(str(row.get("platform", "platform"))).stem


def family(row: dict) -> str:
    """The algorithm as swept: "auto" for the planner's rows (whose `algorithm` names its
    choice), else the name without radix-k's factors."""
    return "auto" if row.get("planner") == "auto" else str(row["algorithm"]).split(" ")[0]


def variant(row: dict) -> tuple:
    return (platform_name(row), family(row), row["compression"], row["occlusion"])


def ms(seconds: float) -> str:
    return f"{seconds * 1e3:.2f}"


def json_rows(run: Path) -> list[dict]:
    with open(run / "results.json", encoding="utf-8") as f:
        return json.load(f)["rows"]


def run_one(out: Path, sets: list[str], jobs: int) -> list[dict]:
    """One journaled `sortlast run` of the experiment into `out`, resumed if it was started."""
    import sortlast

    if (out / "results.json").exists():
        return json_rows(out)
    return sortlast.run_experiment(EXPERIMENT, sets, out=out, jobs=jobs,
                                   resume=(out / "journal.jsonl").exists())


def with_overrides(sets: list[str], **keys: Any) -> list[str]:
    """`sets` with the overrides `keys` (element__attribute=value) put in place of any given for
    the same key: a study's node count and volume replace the user's."""
    new = {k.replace("__", "@"): v for k, v in keys.items()}
    kept = [s for s in sets if s.split("=", 1)[0] not in new]
    return kept + [f"{k}={v}" for k, v in new.items()]


def point_sets(args: argparse.Namespace, nodes: int, **keys: Any) -> list[str]:
    extra = {"occlusion__enabled": "off"} if nodes > args.occlusion_up_to else {}
    return with_overrides(args.sets, cluster__nodes=nodes, **keys, **extra)


def run_study(args: argparse.Namespace) -> tuple[list[dict], list[dict]]:
    strong: list[dict] = []
    for n in args.nodes:
        strong += run_one(args.out / f"strong-{n}", point_sets(args, n), args.jobs)
    weak: list[dict] = []
    for pair in args.weak:
        size, n = (int(x) for x in pair.split(":"))
        sets = point_sets(args, n, dataset__size=size)
        for r in run_one(args.out / f"weak-{size}-{n}", sets, args.jobs):
            weak.append({**r, "volume": size})
    return strong, weak


def by_variant(rows: list[dict]) -> dict[tuple, dict[int, dict]]:
    """{variant: {nodes: row}}."""
    out: dict[tuple, dict[int, dict]] = defaultdict(dict)
    for r in rows:
        out[variant(r)][int(r["nodes"])] = r
    return dict(sorted(out.items()))


def gain(rows: list[dict], field: str, without: str, with_: str) -> dict[tuple, float]:
    """Frame time without / with (`field` = "occlusion" or "compression") per configuration
    key (every other variant field and the node count): > 1 where the feature pays."""
    pairs: dict[tuple, dict[str, float]] = defaultdict(dict)
    index = VARIANT.index(field)
    for r in rows:
        v = list(variant(r))
        value = v[index]
        v[index] = "*"
        pairs[(*v, int(r["nodes"]))][value] = r["frame_time_s"]
    return {k: p[without] / p[with_] for k, p in sorted(pairs.items())
            if without in p and with_ in p and p[with_] > 0}


def stops_paying(gains: dict[tuple, float]) -> list[str]:
    """Per group (the key without its node count): the node counts where the gain is > 1 and
    the first from which it stays <= 1, in words."""
    groups: dict[tuple, list[tuple[int, float]]] = defaultdict(list)
    for k, g in gains.items():
        groups[k[:-1]].append((k[-1], g))
    lines = []
    for group, points in sorted(groups.items()):
        points.sort()
        label = ", ".join(str(x) for x in group if x != "*")
        pays = [n for n, g in points if g > 1.0]
        cells = ", ".join(f"{n}: {g:.3f}" for n, g in points)
        if not pays:
            verdict = "never pays"
        elif pays[-1] == points[-1][0]:
            verdict = "pays up to the largest count"
        else:
            after = [n for n, _ in points if n > pays[-1]][0]
            verdict = f"stops paying from {after} nodes"
        lines.append(f"- {label}: {verdict} (gain by nodes: {cells})")
    return lines


def efficiency(series: dict[int, dict]) -> dict[int, float]:
    """Strong-scaling parallel efficiency against the smallest node count n0:
    T(n0) n0 / (T(n) n)."""
    n0 = min(series)
    t0 = series[n0]["frame_time_s"]
    return {n: t0 * n0 / (r["frame_time_s"] * n) for n, r in sorted(series.items())}


def bottleneck(row: dict) -> str:
    """The phase the frame's critical path spends most in (render, compositing, gather)."""
    phases = {p: float(row.get(f"{p}_s") or 0) for p in ("render", "compositing", "gather")}
    return max(phases, key=phases.get)


def strong_table(strong: list[dict]) -> tuple[list[str], list[list[str]]]:
    header = [*VARIANT, "nodes", "frame ms", "render ms", "compositing ms", "gather ms",
              "efficiency", "largest phase", "span bytes"]
    rows = []
    for v, series in by_variant(strong).items():
        eff = efficiency(series)
        for n, r in sorted(series.items()):
            rows.append([*v, str(n), ms(r["frame_time_s"]), ms(r["render_s"]),
                         ms(r["compositing_s"]), ms(r["gather_s"]), f"{eff[n]:.2f}",
                         bottleneck(r), str(r.get("occlusion_span_bytes", 0))])
    return header, rows


def weak_table(weak: list[dict]) -> tuple[list[str], list[list[str]]]:
    header = [*VARIANT, "volume", "nodes", "frame ms", "render ms", "compositing ms",
              "gather ms", "frame / first"]
    rows = []
    for v, series in by_variant(weak).items():
        first = series[min(series)]["frame_time_s"]
        for n, r in sorted(series.items()):
            rows.append([*v, f"{r['volume']}^3", str(n), ms(r["frame_time_s"]),
                         ms(r["render_s"]), ms(r["compositing_s"]), ms(r["gather_s"]),
                         f"{r['frame_time_s'] / first:.2f}"])
    return header, rows


def plot(rows: list[dict], out: Path, name: str) -> Optional[Path]:
    """Frame time against nodes, a panel per platform, a line per algorithm, compression and
    occlusion."""
    if not rows:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    platforms = sorted({platform_name(r) for r in rows})
    fig, axes = plt.subplots(1, len(platforms), figsize=(5.5 * len(platforms), 4), squeeze=False)
    for ax, platform in zip(axes[0], platforms):
        for v, series in by_variant([r for r in rows if platform_name(r) == platform]).items():
            _, algorithm, compression, occlusion = v
            pts = sorted((n, r["frame_time_s"]) for n, r in series.items())
            ax.plot([n for n, _ in pts], [t for _, t in pts],
                    "--" if occlusion == "on" else "-", marker="o", ms=3,
                    label=f"{algorithm}, {compression}, occlusion {occlusion}")
        ax.set_xscale("log", base=2)
        ax.set_yscale("log")
        ax.set_xlabel("nodes")
        ax.set_ylabel("frame time (simulated s)")
        ax.set_title(f"{platform}: {name} scaling", fontsize=9)
        ax.legend(fontsize=6)
    return save_figure_atomic(fig, out / f"scaling-{name}.png")


def report(strong: list[dict], weak: list[dict], out: Path) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    s_header, s_rows = strong_table(strong)
    w_header, w_rows = weak_table(weak)
    pngs = [p for p in (plot(strong, out, "strong"), plot(weak, out, "weak")) if p]
    text = ["## Scaling past the paper: 64 to 4096 nodes\n",
            f"`experiments/scaling.xml`: {len(strong)} strong-scaling and {len(weak)} "
            "weak-scaling configurations (simulated; times in ms). Gains are frame time "
            "without / with the feature, > 1 where it pays.\n",
            "**Where occlusion stops paying** (strong scaling):\n",
            *stops_paying(gain(strong, "occlusion", "off", "on")), "",
            "**Where LZO compression stops paying** (strong scaling):\n",
            *stops_paying(gain(strong, "compression", "none", "lzo")), "",
            *[f"![{p.stem}]({p.name})\n" for p in pngs],
            "**Strong scaling.**\n", markdown_table(s_header, s_rows), "",
            "**Weak scaling.**\n", markdown_table(w_header, w_rows) if w_rows else "(none run)",
            ""]
    write_atomic(out / "scaling.csv", csv_text(
        ["study", "volume", *VARIANT, "nodes", "frame_time_s", "render_s", "compositing_s",
         "gather_s", "occlusion_span_bytes"],
        [[study, r.get("volume", ""), *variant(r), r["nodes"], r["frame_time_s"], r["render_s"],
          r["compositing_s"], r["gather_s"], r.get("occlusion_span_bytes", 0)]
         for study, rows in (("strong", strong), ("weak", weak)) for r in rows]))
    section = out / "scaling.md"
    write_atomic(section, "\n".join(text))
    return section


def parse_args(argv: Optional[list[str]]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path, help="the study's directory")
    ap.add_argument("--nodes", type=int, nargs="+", default=list(NODES))
    ap.add_argument("--weak", nargs="*", default=list(WEAK), metavar="SIZE:NODES")
    ap.add_argument("--occlusion-up-to", type=int, default=max(NODES), metavar="NODES")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    for pair in args.weak:
        parts = pair.split(":")
        if len(parts) != 2 or not all(p.isdigit() and int(p) > 0 for p in parts):
            ap.error(f"--weak: '{pair}' is not SIZE:NODES (two positive integers)")
    return args


def main(argv: Optional[list[str]] = None) -> int:
    args = parse_args(argv)
    strong, weak = run_study(args)
    print(report(strong, weak, args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
