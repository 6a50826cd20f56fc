#!/usr/bin/env python3
"""The compositing study (experiments/compositing.xml; experiments/README.md, "The compositing
study"): direct send, binary swap, radix-k, tree and the planner (`auto`) on 2-1024 nodes of
the GigE and the 10 GbE cluster, two scenes, three encodings, occlusion off and on.

    .venv/bin/python -m experiments.compositing_report --out report/compositing
    .venv/bin/python -m experiments.compositing_report --results out/compositing-run --out DIR

Runs the experiment into OUT/run (journaled: an interrupted run resumes), unless --results
names a finished run, then writes OUT/compositing.md (the section: the answer in words, the
planner's hit rate and misses, the table), OUT/compositing.csv (every configuration's frame
time per algorithm) and OUT/compositing-<encoding>.png (frame and compositing time against
nodes, one line per algorithm, per platform and scene; solid occlusion off, dashed on).
`--set KEY=VALUE` passes overrides to the run (a small run for tests). Times are simulated
seconds.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from collections import OrderedDict, defaultdict
from pathlib import Path
from typing import Any, Optional

from experiments.reportlib import csv_text, markdown_table, save_figure_atomic, write_atomic

REPO = Path(__file__).resolve().parent.parent
EXPERIMENT = REPO / "experiments" / "compositing.xml"
ALGORITHMS = ("direct-send", "binary-swap", "radix-k", "tree")
AUTO = "auto"
TOLERANCE = 0.05  # auto hits when its frame time is within 5 % of the fastest algorithm's
# A configuration of the study, without the algorithm: what the planner chooses for.
KEY = ("platform", "scene", "compression", "occlusion", "nodes")


def family(row: dict) -> str:
    """The row's algorithm as swept: "auto" for the planner's rows (whose `algorithm` names its
    choice), else the name without radix-k's factors."""
    return AUTO if row.get("planner") == AUTO else str(row["algorithm"]).split(" ")[0]


def platform_name(row: dict) -> str:
    return Path(str(row.get("platform", "platform"))).stem


# compositing.xml's scenes by their camera@fov (label "scene").
SCENES = {"40": "small", "16": "large"}


def scene_name(row: dict) -> str:
    fov = str(row.get("scene", ""))
    return SCENES.get(fov, f"fov {fov}")


def key_of(row: dict) -> tuple:
    return (platform_name(row), scene_name(row), row["compression"], row["occlusion"],
            int(row["nodes"]))


def table(rows: list[dict]) -> "OrderedDict[tuple, dict[str, dict]]":
    """{configuration key: {algorithm family: row}} in key order."""
    out: dict[tuple, dict[str, dict]] = defaultdict(dict)
    for r in rows:
        out[key_of(r)][family(r)] = r
    return OrderedDict(sorted(out.items()))


def fastest(by_algorithm: dict[str, dict]) -> Optional[str]:
    fixed = [a for a in ALGORITHMS if a in by_algorithm]
    return min(fixed, key=lambda a: by_algorithm[a]["frame_time_s"]) if fixed else None


def predictions(row: dict) -> dict[str, float]:
    """The planner's price of every candidate, by label, from an auto row."""
    text = row.get("planner_candidates") or ""
    return {k: float(v) for k, v in (c.rsplit("=", 1) for c in text.split(";") if c)}


def after_render(row: dict) -> float:
    """Compositing + gather: the span of the frame the planner prices."""
    return row["compositing_s"] + row["gather_s"]


def auto_verdict(by_algorithm: dict[str, dict]) -> Optional[dict]:
    """The planner's row against the fastest fixed algorithm, or None without both."""
    best = fastest(by_algorithm)
    auto = by_algorithm.get(AUTO)
    if best is None or auto is None:
        return None
    b = by_algorithm[best]
    t_best = b["frame_time_s"]
    ratio = auto["frame_time_s"] / t_best if t_best > 0 else math.inf
    priced = predictions(auto)
    return {"best": best, "best_label": b["algorithm"], "best_s": t_best,
            "choice": auto["algorithm"], "auto_s": auto["frame_time_s"], "ratio": ratio,
            "hit": ratio <= 1 + TOLERANCE,
            "predicted_choice_s": auto.get("planner_predicted_s", 0.0),
            "simulated_choice_s": after_render(auto), "render_choice_s": auto["render_s"],
            "predicted_best_s": priced.get(b["algorithm"], math.nan),
            "simulated_best_s": after_render(b), "render_best_s": b["render_s"]}


def ms(x: float) -> str:
    return f"{x * 1e3:.2f}"


def wins_in_words(t: "OrderedDict[tuple, dict[str, dict]]") -> list[str]:
    """Which fixed algorithm is fastest where: per platform and scene, the winners at the node
    counts up to 16 and from 64 on, counted over encodings and occlusion."""
    lines = []
    groups: dict[tuple, dict[str, defaultdict]] = defaultdict(
        lambda: {"few": defaultdict(int), "many": defaultdict(int)})
    for key, by_alg in t.items():
        best = fastest(by_alg)
        if best is None:
            continue
        platform, scene, _, _, nodes = key
        if nodes <= 16:
            groups[(platform, scene)]["few"][best] += 1
        if nodes >= 64:
            groups[(platform, scene)]["many"][best] += 1
    for (platform, scene), g in sorted(groups.items()):
        parts = []
        for span, label in (("few", "2-16 nodes"), ("many", "64 nodes and more")):
            if g[span]:
                total = sum(g[span].values())
                ranked = sorted(g[span].items(), key=lambda kv: -kv[1])
                parts.append(f"{label}: " + ", ".join(f"{a} {n}/{total}" for a, n in ranked))
        lines.append(f"- **{platform}, scene {scene}** — fastest fixed algorithm, counted over "
                     "encodings and occlusion: " + "; ".join(parts) + ".")
    return lines


def occlusion_in_words(t: "OrderedDict[tuple, dict[str, dict]]") -> list[str]:
    """What occlusion changes: the frame time on / off per algorithm (median over the rest),
    and how often the fastest algorithm differs between off and on."""
    ratios: dict[str, list[float]] = defaultdict(list)
    changed = same = 0
    for key, by_alg in t.items():
        if key[3] != "on":
            continue
        off = t.get(key[:3] + ("off",) + key[4:])
        if not off:
            continue
        for a in ALGORITHMS:
            if a in by_alg and a in off and off[a]["frame_time_s"] > 0:
                ratios[a].append(by_alg[a]["frame_time_s"] / off[a]["frame_time_s"])
        b_on, b_off = fastest(by_alg), fastest(off)
        if b_on and b_off:
            changed += b_on != b_off
            same += b_on == b_off
    if not ratios:
        return []
    parts = []
    for a in ALGORITHMS:
        if ratios[a]:
            r = sorted(ratios[a])
            parts.append(f"{a} {r[len(r) // 2]:.2f} (range {r[0]:.2f}-{r[-1]:.2f})")
    return [f"- **Occlusion** multiplies the frame time by (median over configurations): "
            + ", ".join(parts) + f". The fastest algorithm is the same with and without it in "
            f"{same} of {same + changed} configurations."]


def planner_in_words(verdicts: list[tuple[tuple, dict]]) -> list[str]:
    if not verdicts:
        return []
    hits = sum(v["hit"] for _, v in verdicts)
    worst = max(verdicts, key=lambda kv: kv[1]["ratio"])
    return [f"- **The planner (`auto`)** is within {TOLERANCE:.0%} of the fastest fixed "
            f"algorithm in {hits} of {len(verdicts)} configurations "
            f"({hits / len(verdicts):.1%}); its worst is {worst[1]['ratio']:.3f} x the fastest "
            f"({', '.join(str(k) for k in worst[0])}: chose {worst[1]['choice']}, fastest "
            f"{worst[1]['best']})."]


def misses_table(verdicts: list[tuple[tuple, dict]]) -> str:
    """The misses: for the planner's choice and the fastest fixed algorithm, the predicted and
    the simulated compositing + gather and the simulated render (the frame is their sum)."""
    misses = [(k, v) for k, v in verdicts if not v["hit"]]
    if not misses:
        return "The planner missed no configuration.\n"
    rows = [[*[str(x) for x in k], f"{v['ratio']:.3f}", v["choice"],
             ms(v["predicted_choice_s"]), ms(v["simulated_choice_s"]), ms(v["render_choice_s"]),
             v["best_label"], ms(v["predicted_best_s"]), ms(v["simulated_best_s"]),
             ms(v["render_best_s"])] for k, v in misses]
    return markdown_table(list(KEY) + ["auto / fastest", "auto chose", "predicted ms",
                                       "simulated ms", "render ms", "fastest", "predicted ms",
                                       "simulated ms", "render ms"], rows)


def main_table(t: "OrderedDict[tuple, dict[str, dict]]") -> tuple[list[str], list[list[Any]]]:
    header = list(KEY) + [f"{a} ms" for a in ALGORITHMS] + ["auto ms", "auto chose",
                                                            "fastest", "auto / fastest"]
    rows = []
    for key, by_alg in t.items():
        cells: list[Any] = [*key]
        for a in ALGORITHMS + (AUTO,):
            cells.append(ms(by_alg[a]["frame_time_s"]) if a in by_alg else "")
        v = auto_verdict(by_alg)
        cells += [by_alg[AUTO]["algorithm"] if AUTO in by_alg else "", fastest(by_alg) or "",
                  f"{v['ratio']:.3f}" if v else ""]
        rows.append(cells)
    return header, rows


def plot(rows: list[dict], out: Path, compression: str) -> Optional[Path]:
    """Frame and compositing time against nodes for one encoding: a row of panels per platform
    and scene, one line per algorithm, solid occlusion off, dashed on."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    mine = [r for r in rows if r["compression"] == compression]
    panels = sorted({(platform_name(r), scene_name(r)) for r in mine})
    if not panels:
        return None
    fig, axes = plt.subplots(len(panels), 2, figsize=(11, 3.2 * len(panels)), squeeze=False)
    colours = dict(zip(ALGORITHMS + (AUTO,), ("C0", "C1", "C2", "C3", "k")))
    for i, (platform, scene) in enumerate(panels):
        for j, (column, title) in enumerate((("frame_time_s", "frame time"),
                                             ("compositing_s", "compositing time"))):
            ax = axes[i][j]
            for a in ALGORITHMS + (AUTO,):
                for occlusion, style in (("off", "-"), ("on", "--")):
                    pts = sorted((int(r["nodes"]), r[column]) for r in mine
                                 if family(r) == a and r["occlusion"] == occlusion and
                                 (platform_name(r), scene_name(r)) == (platform, scene))
                    if pts:
                        ax.plot([p for p, _ in pts], [y for _, y in pts], style,
                                color=colours[a], marker="o", ms=3,
                                label=f"{a}, occlusion {occlusion}")
            ax.set_xscale("log", base=2)
            ax.set_yscale("log")
            ax.set_xlabel("nodes")
            ax.set_ylabel(f"{title} (simulated s)")
            ax.set_title(f"{platform}, scene {scene}: {title}, encoding {compression}",
                         fontsize=9)
    axes[0][0].legend(fontsize=6, ncol=2)
    return save_figure_atomic(fig, out / f"compositing-{compression}.png")


def report(rows: list[dict], out: Path, source: str) -> Path:
    """Writes the section, its CSV and plots into `out`; returns the section's path."""
    out.mkdir(parents=True, exist_ok=True)
    t = table(rows)
    verdicts = [(k, v) for k, by_alg in t.items() if (v := auto_verdict(by_alg)) is not None]
    header, body = main_table(t)
    pngs = [p for c in sorted({r["compression"] for r in rows}) if (p := plot(rows, out, c))]
    text = ["## Compositing algorithms and the planner\n",
            f"From `{source}`: {len(rows)} simulated configurations (times in simulated ms; "
            "frame time unless said). Fixed algorithms: direct send, binary swap, radix-k with "
            "IceT's k = 8, tree; `auto` is the planner, whose choice the column names.\n",
            "**The answer.**\n", *wins_in_words(t), *occlusion_in_words(t),
            *planner_in_words(verdicts), "",
            "**The planner's misses** (more than 5 % slower than the fastest fixed algorithm). "
            "For its choice and for the fastest: the planner's predicted compositing + gather, "
            "the simulated compositing + gather (from the last node's render end to the frame "
            "assembled) and the simulated render; ms:\n", misses_table(verdicts),
            *[f"![{p.stem}]({p.name})\n" for p in pngs],
            "**Every configuration.**\n", markdown_table(header, [[str(c) for c in r]
                                                                  for r in body])]
    section = out / "compositing.md"
    write_atomic(out / "compositing.csv", csv_text(header, body))
    write_atomic(section, "\n".join(text))
    return section


def json_rows(run: Path) -> list[dict]:
    """The rows of a run's results.json."""
    with open(run / "results.json", encoding="utf-8") as f:
        return json.load(f)["rows"]


def main(argv: Optional[list[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True, type=Path, help="the section's directory")
    ap.add_argument("--results", type=Path, help="a finished run of compositing.xml")
    ap.add_argument("--experiment", type=Path, default=EXPERIMENT)
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args(argv)
    if args.results:
        rows = json_rows(args.results)
        source = str(args.results)
    else:
        import sortlast

        rows = sortlast.run_experiment(args.experiment, args.sets, out=args.out / "run",
                                       jobs=args.jobs, resume=(args.out / "run").exists())
        source = str(args.experiment.relative_to(REPO) if args.experiment.is_relative_to(REPO)
                     else args.experiment)
    print(report(rows, args.out, source))
    return 0


if __name__ == "__main__":
    sys.exit(main())
