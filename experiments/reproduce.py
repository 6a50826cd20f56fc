#!/usr/bin/env python3
"""Reproduce the paper and build the report: every paper experiment simulated, the host check
measured, tables, plots and images written to report/.

    .venv/bin/python -m experiments.reproduce [--out report] [--jobs 2] [--quick] [--no-host]
        [--no-mpi]

Each experiment runs through sortlast.run_experiment into OUT/runs/NAME (parallel, journaled:
an interrupted reproduction run again with the same arguments resumes, keeping every
configuration that had finished). Then OUT/README.md is written: its first lines say, per paper
figure and table, how far the simulation is from the paper; then the tables (also as CSV in
OUT/tables/), the qualitative claims checked as rows, the plots (OUT/plots/*.png, Figures 5-12)
and the final frame of each dataset (OUT/images/); the Table 2 runs also write timelines
(OUT/runs/NAME/timelines/), from which "Where the time goes" explains each Table 2 cell and
draws the Gantt chart of the largest configuration (OUT/plots/gantt-*.png), and a claim that
occlusion speeds up every node count, where it does not, says why at each such count (the
node that renders longest, its rendering with and without, its communication thread's occlusion
work, the others' saving: occlusion_why), as a claim on what compression buys does where it
does not hold (the frame's critical phase, the network's share of its critical path, the bytes
saved, the most a free network would give: compression_why). --quick runs the
reduced versions (64x48 images, 96^3 generated volumes, brick size 8; the head CT stays 256^3):
the same structure in a minute, for CI; its numbers mean nothing.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Optional

import sortlast
from experiments import plotting
from sortlast._compare import key_text
from experiments.reportlib import csv_text, markdown_table, write_atomic
from experiments import bands, entry

REPO = Path(__file__).resolve().parent.parent


@dataclass
class Experiment:
    name: str       # run directory and table name
    file: str       # under experiments/
    title: str      # what it reproduces
    generated: bool  # a generated dataset (reduced by size in --quick)
    images: bool = False  # the dataset whose final frame goes into the report


EXPERIMENTS = [
    Experiment("single-node-xeon", "paper-single-node-xeon.xml",
               "Section 4: 1-8 Xeon E5345 cores (1-core time calibrates)", False),
    Experiment("single-node-opteron", "paper-single-node-opteron.xml",
               "Section 4: 1-2 Opteron 252 processors (1-processor time calibrates)", False),
    Experiment("shading-skip", "paper-shading-skip.xml",
               "Section 4: shading skip and nearest neighbour on 4 Xeon cores", False),
    Experiment("table2-supernova", "table2-supernova.xml",
               "Table 2 and Figures 5/8: supernova 864^3", True, True),
    Experiment("table2-beetle", "table2-beetle.xml",
               "Table 2 and Figures 6/9: beetle 512^3", True, True),
    Experiment("table2-head", "table2-head.xml", "Table 2 and Figures 7/10: head CT 256^3", False,
               True),
    Experiment("fig11-supernova", "fig11-supernova.xml",
               "Figures 11/12: transfer functions at 8 % and 15 %", True),
]


def quick_overrides(e: Experiment) -> list[str]:
    out = ["image@width=64", "image@height=48"]
    if e.generated:
        out += ["dataset@size=96", "render@brick_size=8"]
    return out


# ------------------------------------------------------------------ results as plain data

def load(run_dir: Path) -> dict:
    return plotting.load_results(run_dir)


def subset(results: dict, **conditions: Any) -> dict:
    """The rows meeting every column=value condition, with the paper's row indices remapped."""
    keep = [i for i, r in enumerate(results["rows"])
            if all(str(r.get(k)) == str(v) for k, v in conditions.items())]
    index = {old: new for new, old in enumerate(keep)}
    paper = []
    for p in results.get("paper", []):
        q = dict(p)
        q["rows"] = [index[i] for i in p.get("rows", []) if i in index]
        if q["rows"]:
            paper.append(q)
    return {**results, "rows": [results["rows"][i] for i in keep], "paper": paper}


def find(results: dict, **conditions: Any) -> Optional[dict]:
    rows = subset(results, **conditions)["rows"]
    return rows[0] if rows else None


def rel_error(simulated: float, measured: float) -> float:
    return (simulated - measured) / measured if measured else math.nan


def pct(x: Optional[float]) -> str:
    return "—" if x is None or math.isnan(x) else f"{x * 100:+.1f} %"


def num(x: Any) -> str:
    if x is None:
        return "—"
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


# ------------------------------------------------------------------ paper comparisons

@dataclass
class Comparison:
    source: str
    what: str
    quantity: str
    paper: float
    simulated: Optional[float]
    calibration: bool = False

    @property
    def error(self) -> float:
        return rel_error(self.simulated, self.paper) if self.simulated is not None else math.nan


def describe_match(match: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in match.items())


def paper_simulated(results: dict) -> list[Optional[float]]:
    """The simulated value next to each paper value (None: no row has its configuration), by
    sortlast.compare of the paper values (as measurements) with the rows, once per quantity and
    set of keys."""
    paper = results.get("paper", [])
    groups: dict[tuple, list[int]] = {}
    for i, p in enumerate(paper):
        groups.setdefault((p["quantity"], tuple(p["match"])), []).append(i)
    out: list[Optional[float]] = [None] * len(paper)
    for (quantity, keys), indices in groups.items():
        measured = [{**paper[i]["match"], quantity: paper[i]["value"]} for i in indices]
        joined = sortlast.compare(measured, results["rows"], list(keys), quantity)
        found = {tuple(r[k] for k in keys): r["simulated"]
                 for r in joined.to_dict("records") if r["status"] == "both"}
        for i in indices:
            out[i] = found.get(tuple(key_text(str(paper[i]["match"][k])) for k in keys))
    return out


def comparisons(name: str, results: dict) -> list[Comparison]:
    out = []
    for p, sim in zip(results.get("paper", []), paper_simulated(results)):
        out.append(Comparison(p.get("source", "paper"), f"{name}: {describe_match(p['match'])}",
                              p["quantity"], float(p["value"]), sim,
                              "calibration" in p.get("source", "")))
    return out


# ------------------------------------------------------------------ what limits Table 2

TABLE2_LIMITS_HEADER = ["dataset", "Table 2 row", "paper", "simulated", "critical phase",
                        "render imbalance", "network on the critical path",
                        "with a balanced render", "with a free network"]


def limits(row: dict) -> tuple[float, float]:
    """What the row's speedup would be with its nodes' rendering balanced (the critical node's
    render time cut to the nodes' mean, render_imbalance being max over mean) and with its
    critical path's network time taken away, each alone: bounds of what the decomposition's
    balance and the network model cost it, read off its own critical path."""
    frame, render = row["frame_time_s"], row["critical_render_s"]
    imbalance, network = row["render_imbalance"], row["critical_network_s"]
    balanced = frame - render + render / imbalance if imbalance > 0 else frame
    free = frame - network
    speedup = row["speedup"]
    return (speedup * frame / balanced if balanced > 0 else math.inf,
            speedup * frame / free if free > 0 else math.inf)


def table2_limits(runs: dict[str, dict]) -> list[list[str]]:
    """Per Table 2 value, the simulated row's critical phase, its render imbalance and network
    share, and its speedup with a balanced render or a free network (limits)."""
    out = []
    for ds in ("supernova", "beetle", "head"):
        r = runs.get(f"table2-{ds}")
        if not r:
            continue
        for p in r.get("paper", []):
            if p["quantity"] != "speedup":
                continue
            row = find(r, **p["match"])
            if not row:
                continue
            balanced, free = limits(row)
            out.append([ds, describe_match(p["match"]), f"{float(p['value']):g}",
                        f"{row['speedup']:.1f}", row["critical_phase"].replace("_", " "),
                        f"{row['render_imbalance']:.2f}",
                        f"{row['critical_network_s'] / row['frame_time_s'] * 100:.1f} % of "
                        f"{row['frame_time_s'] * 1e3:.1f} ms", f"{balanced:.1f}", f"{free:.1f}"])
    return out


# ------------------------------------------------------------------ qualitative claims

@dataclass
class Claim:
    source: str
    claim: str
    criterion: str
    evidence: str
    holds: Optional[bool]  # None: cannot be checked (rows missing)
    # Where it does not hold: why, per configuration compared, from the runs' timelines (which
    # node, which phase) or rows (the critical path); empty where neither says.
    why: list[str] = field(default_factory=list)


def speedup_at(results: dict, processors: int, compression: str, occlusion: str) -> Optional[float]:
    r = find(results, processors=processors, compression=compression, occlusion=occlusion)
    return r["speedup"] if r else None


def compression_why(none: dict, lzo: dict) -> str:
    """What compression could buy at one node count, from the rows without (`none`) and with
    LZO (`lzo`): the frame's critical phase, the network's share of its critical path, the bytes
    saved, and the most that a network costing nothing would give."""
    frame, net = none["frame_time_s"], none["critical_network_s"]
    bound = frame / (frame - net) - 1 if frame > net else math.inf
    return (f"{none['processors']} processors: {none['critical_phase'].replace('_', ' ')}-bound "
            f"without compression, the network {net * 1e3:.1f} ms of the {frame * 1e3:.1f} ms "
            f"critical path ({net / frame:.1%}); LZO sends {none['bytes_sent'] / 1e6:.1f} → "
            f"{lzo['bytes_sent'] / 1e6:.1f} MB and leaves {lzo['critical_network_s'] * 1e3:.1f} "
            f"ms of network on a {lzo['frame_time_s'] * 1e3:.1f} ms critical path "
            f"({lzo['critical_phase'].replace('_', ' ')}-bound), the tiles' gather "
            f"{none['gather_s'] * 1e3:.1f} → {lzo['gather_s'] * 1e3:.1f} ms; a network that "
            f"cost nothing would make the frame {bound:+.1%} faster at most.")


def compression_claims(runs: dict[str, dict]) -> list[Claim]:
    """Section 4, Figures 5-7: what LZO compression buys per dataset and node count; where a
    claim does not hold, why at the counts it compares (compression_why)."""
    out: list[Claim] = []
    gains = {}
    rows = {}  # (dataset, processors) -> (row without compression, row with LZO)
    for ds in ("supernova", "beetle", "head"):
        r = runs.get(f"table2-{ds}")
        if not r:
            continue
        top = max(row["processors"] for row in r["rows"])
        on = speedup_at(r, top, "lzo", "off")
        off = speedup_at(r, top, "none", "off")
        mid = 16 if top >= 32 else top // 2
        for p in (mid, top):
            pair = (find(r, processors=p, compression="none", occlusion="off"),
                    find(r, processors=p, compression="lzo", occlusion="off"))
            if all(pair):
                rows[(ds, p)] = pair
        on_mid, off_mid = speedup_at(r, mid, "lzo", "off"), speedup_at(r, mid, "none", "off")
        if on and off:
            gains[ds] = (on / off - 1, top, (on_mid / off_mid - 1) if on_mid and off_mid else None,
                         mid)
    for ds in ("beetle", "head"):
        if ds in gains:
            g, top, _, _ = gains[ds]
            low, high = bands.COMPRESSION_ABOUT_15
            holds = low <= g <= high
            out.append(Claim("Section 4 / Figures 6-7",
                             f"compression helps the {ds} by about 15 % at {top} processors",
                             "speedup(lzo)/speedup(none) - 1 within "
                             f"[{low * 100:g} %, {high * 100:g} %]",
                             f"{g * 100:+.1f} %", holds,
                             [] if holds or (ds, top) not in rows
                             else [compression_why(*rows[(ds, top)])]))
    if "supernova" in gains:
        g, top, _, _ = gains["supernova"]
        out.append(Claim("Section 4 / Figure 5",
                         f"compression does not help the supernova at {top} processors",
                         "speedup(lzo)/speedup(none) - 1 below "
                         f"{bands.COMPRESSION_NOT_SEEN * 100:g} %",
                         f"{g * 100:+.1f} %", g < bands.COMPRESSION_NOT_SEEN))
    for ds in ("beetle", "head"):
        if ds in gains and gains[ds][2] is not None:
            g, top, gm, mid = gains[ds]
            why = [] if g > gm else [compression_why(*rows[(ds, p)]) for p in (mid, top)
                                     if (ds, p) in rows]
            out.append(Claim("Section 4", f"the gain from compression grows with the node count "
                             f"({ds})", f"gain at {top} processors > gain at {mid}",
                             f"{gm * 100:+.1f} % at {mid}, {g * 100:+.1f} % at {top}", g > gm,
                             why))
    return out


# The communication thread's phases while its node renders (sim/timeline.h): its wake-ups with
# their scans and span sends, and the received spans it applies.
OCCLUSION_WORK_PHASES = ("scan", "apply_spans")


def render_ends(timeline: list[dict]) -> dict[int, float]:
    """Each node's end of rendering (its last render actor's), simulated seconds."""
    ends: dict[int, float] = {}
    for t in timeline:
        if t["phase"] == "render" and t["node"] != "master":
            ends[t["node"]] = max(ends.get(t["node"], 0.0), t["end_s"])
    return ends


def occlusion_why(on: list[dict], off: list[dict], processors: int) -> str:
    """Why occlusion did not make a frame faster, from the timelines of the frame with it (`on`)
    and without (`off`): the slowest node with occlusion, its rendering with and without, what
    its communication thread did for occlusion on the node's cores, whether spans reached it, and
    what the other nodes saved."""
    ends_on, ends_off = render_ends(on), render_ends(off)
    slowest = max(ends_on, key=lambda n: (ends_on[n], -n))
    mine = [t for t in on if t["node"] == slowest and t["phase"] in OCCLUSION_WORK_PHASES]
    wakes = sum(1 for t in mine if t["phase"] == "scan")
    work_ms = sum(t["end_s"] - t["start_s"] for t in mine) * 1e3
    wake_ms = sum(t["end_s"] - t["start_s"] for t in mine if t["phase"] == "scan") * 1e3
    applied = sum(1 for t in mine if t["phase"] == "apply_spans")
    others = [(ends_on[n] - ends_off[n]) * 1e3 for n in ends_on if n != slowest and n in ends_off]
    text = (f"{processors} processors: node {slowest} renders longest, "
            f"{ends_off.get(slowest, math.nan) * 1e3:.1f} → {ends_on[slowest] * 1e3:.1f} ms "
            f"({(ends_on[slowest] - ends_off.get(slowest, math.nan)) * 1e3:+.1f} ms); "
            f"its communication thread's occlusion work took {work_ms:.1f} ms of its cores "
            f"({wakes} wake-ups with their scans and sends, "
            f"{wake_ms * 1e3 / max(1, wakes):.1f} µs each, "
            + (f"{applied} span messages applied)" if applied else "no spans reached it)"))
    if others:
        text += (f"; the other {len(others)} node(s) changed by {min(others):+.1f} to "
                 f"{max(others):+.1f} ms, and node {slowest} finished last "
                 + ("without occlusion too" if slowest == max(ends_off, key=ends_off.get)
                    else "only with occlusion"))
    return text + "."


def occludable_why(one: dict, off: dict, on: dict) -> str:
    """How much work any cross-node occlusion could save at one node count, and how much it
    saved: the frame on one node (`one`, every brick behind the pixels its own front bricks made
    opaque skipped at once) marches the segments a complete and instant exchange would leave,
    so the frame without occlusion (`off`) marches at most that many more; `on` is the frame
    with it."""
    bound = 1 - one["segments"] / off["segments"] if off["segments"] else 0.0
    saved = 1 - on["segments"] / off["segments"] if off["segments"] else 0.0
    return (f"{off['processors']} processors: a complete and instant exchange could skip at "
            f"most {bound * 100:.1f} % of the {off['segments'] / 1e6:.1f} M segments marched "
            f"without occlusion (one node marches {one['segments'] / 1e6:.1f} M); the exchange "
            f"skipped {saved * 100:.1f} %.")


def occlusion_claims(runs: dict[str, dict], runs_dir: Optional[Path] = None) -> list[Claim]:
    """Figures 8-10: occlusion is faster at every node count. Where it is not and the runs
    wrote timelines (runs_dir/NAME/timelines), each such count says why (occlusion_why)."""
    out: list[Claim] = []
    for ds in ("supernova", "beetle", "head"):
        name = f"table2-{ds}"
        r = runs.get(name)
        if not r:
            continue
        worse, why = [], []
        checked = 0
        one = find(r, nodes=1, compression="none", occlusion="off")
        for row in subset(r, compression="none", occlusion="on")["rows"]:
            if row["nodes"] < 2:
                continue  # one node: nothing to exchange across nodes
            off = find(r, nodes=row["nodes"], compression="none", occlusion="off")
            checked += 1
            if off and not row["frame_time_s"] < off["frame_time_s"]:
                worse.append(f"{row['processors']} ({row['frame_time_s'] / off['frame_time_s'] - 1:+.1%})")
                if one:
                    why.append(occludable_why(one, off, row))
                timelines = [runs_dir / name / "timelines" / f"config-{r['rows'].index(x)}.csv"
                             for x in (row, off)] if runs_dir else []
                if timelines and all(t.exists() for t in timelines):
                    why.append(occlusion_why(*(plotting.load_timeline(t) for t in timelines),
                                             row["processors"]))
        out.append(Claim("Figures 8-10", f"occlusion speeds up every processor count ({ds})",
                         "frame time with occlusion < without, no compression, every node count >= 2",
                         "faster at all " + str(checked) if not worse else
                         "not faster at processors " + ", ".join(worse), checked > 0 and not worse,
                         why))
    return out


def figure11_claims(runs: dict[str, dict]) -> list[Claim]:
    """Figures 11-12: 15 % against 8 % opacity with occlusion, and the span traffic."""
    out: list[Claim] = []
    f = runs.get("fig11-supernova")
    if f:
        ratios = []
        for row in subset(f, transfer_function="tf15", occlusion="on")["rows"]:
            other = find(f, transfer_function="tf8", occlusion="on", nodes=row["nodes"])
            if other:
                ratios.append((row["processors"], other["frame_time_s"] / row["frame_time_s"]))
        if ratios:
            med = statistics.median(r for _, r in ratios)
            out.append(Claim("Figure 11", "15 % opacity is about 30 % faster than 8 % with occlusion",
                             "median over node counts of fps(15 %)/fps(8 %) within [1.15, 1.45]",
                             ", ".join(f"{p}: {r:.2f}" for p, r in ratios) + f"; median {med:.2f}",
                             1.15 <= med <= 1.45))
        for tf in ("tf8", "tf15"):
            rows = sorted(subset(f, transfer_function=tf, occlusion="on")["rows"],
                          key=lambda r: r["nodes"])
            pix = [(r["processors"], r["occlusion_span_pixels"]) for r in rows if r["nodes"] >= 2]
            if len(pix) >= 2:
                steps = [b[1] / a[1] if a[1] else math.inf for a, b in zip(pix, pix[1:])]
                out.append(Claim("Figure 12", f"occlusion pixels exchanged grow with the node count, "
                                 f"irregularly ({tf})", "more at the largest count than at 2 nodes;"
                                 " growth factors between counts not all equal",
                                 ", ".join(f"{p}: {v}" for p, v in pix),
                                 pix[-1][1] > pix[0][1] and max(steps) > 1.2 * min(steps)))
    return out


def single_node_claims(runs: dict[str, dict]) -> list[Claim]:
    """Section 4: the node renderer's scaling and the shading skip."""
    out: list[Claim] = []
    x = runs.get("single-node-xeon")
    if x:
        rows = {r["cores_per_node"]: r["render_s"] for r in x["rows"]}
        if 1 in rows and 8 in rows:
            s8 = rows[1] / rows[8]
            least = bands.EIGHT_CORES_AT_LEAST
            out.append(Claim("Section 4", "the node renderer scales to 8 cores (7.95x)",
                             f"speedup on 8 cores >= {least:g}", f"{s8:.2f}x", s8 >= least))
    s = runs.get("shading-skip")
    if s:
        a = find(s, interpolation="trilinear", shading_skip="off")
        b = find(s, interpolation="trilinear", shading_skip="on")
        if a and b:
            ratio = a["render_s"] / b["render_s"]
            low, high = bands.SKIP_ABOUT_15
            out.append(Claim("Section 4", "skipping gradients on transparent segments gives about 1.5x",
                             f"render time ratio within [{low:g}, {high:g}]", f"{ratio:.2f}x",
                             low <= ratio <= high))
    return out


def claims(runs: dict[str, dict], runs_dir: Optional[Path] = None) -> list[Claim]:
    return (compression_claims(runs) + occlusion_claims(runs, runs_dir) + figure11_claims(runs)
            + single_node_claims(runs))


def claim_reasons(cl: list[Claim]) -> list[str]:
    """The report's paragraphs on why the claims that do not hold do not, where a timeline says."""
    md = []
    for c in cl:
        if c.holds is False and c.why:
            md += [f"**Why not: {c.claim}.**", ""] + [f"- {w}" for w in c.why] + [""]
    return md


# ------------------------------------------------------------------ where the time goes

def explain(row: dict) -> str:
    """One Table 2 cell in words: what its critical path is made of (results columns
    critical_*, render_imbalance; experiments/README.md, "Timelines")."""
    frame = row["frame_time_s"]
    if not frame:
        return "—"
    share = lambda s: f"{100 * s / frame:.0f} %"  # noqa: E731
    words = {"render": "render-bound", "composite": "compositing-bound",
             "fragment_transfer": "network-bound (fragments)",
             "tile_transfer": "network-bound (gather)", "scan": "occlusion-scan-bound",
             "assemble": "master-bound", "encode_fragments": "encoding-bound",
             "encode_tile": "tile-encoding-bound", "frame_start": "start-bound"}
    text = (f"{words.get(row['critical_phase'], row['critical_phase'])}: "
            f"{row['critical_phase']} {share(row['critical_phase_s'])} of the frame")
    if row["critical_phase"] != "render":
        text += f", render {share(row['critical_render_s'])}"
    text += f", network {share(row['critical_network_s'])}"
    if row["nodes"] > 1:
        text += f"; slowest node renders {row['render_imbalance']:.2f}× the mean"
    return text


def time_table(results: dict) -> tuple[list[str], list[list[str]]]:
    """Per configuration of a Table 2 run: where its frame time goes."""
    header = ["nodes", "compression", "occlusion", "frame_time_s", "render_s",
              "render_imbalance", "critical_phase", "critical share", "network share",
              "explanation"]
    rows = []
    for r in results["rows"]:
        frame = r["frame_time_s"] or math.nan
        rows.append([str(r["nodes"]), r["compression"], r["occlusion"], num(r["frame_time_s"]),
                     num(r["render_s"]), num(r["render_imbalance"]), r["critical_phase"],
                     pct(r["critical_phase_s"] / frame), pct(r["critical_network_s"] / frame),
                     explain(r)])
    return header, rows


def gantt_charts(runs: dict[str, dict], out: Path) -> list[tuple[str, Path]]:
    """The Gantt chart of each Table 2 run's largest configuration with LZO and occlusion
    (the one of most nodes otherwise)."""
    made = []
    for e in EXPERIMENTS:
        r = runs.get(e.name)
        if not e.name.startswith("table2-") or not r:
            continue
        rows = r["rows"]
        index = max(range(len(rows)), key=lambda i: (rows[i]["nodes"],
                                                     rows[i]["compression"] == "lzo",
                                                     rows[i]["occlusion"] == "on"))
        timeline = out.parent / "runs" / e.name / "timelines" / f"config-{index}.csv"
        if not timeline.exists():  # a run from before timelines: nothing to draw
            continue
        row = rows[index]
        what = (f"{e.name.removeprefix('table2-')}, {row['nodes']} nodes, compression "
                f"{row['compression']}, occlusion {row['occlusion']}")
        made.append((what, plotting.plot_gantt(
            plotting.load_timeline(timeline), out / f"gantt-{e.name}.png",
            title=f"{what}: {explain(row)}")))
    return made


# ------------------------------------------------------------------ report pieces

def plots(runs: dict[str, dict], out: Path) -> list[tuple[str, Path]]:
    made = []
    figures = {"supernova": ("5", "8"), "beetle": ("6", "9"), "head": ("7", "10")}
    for ds, (fc, fo) in figures.items():
        r = runs.get(f"table2-{ds}")
        if not r:
            continue
        comp = subset(r, occlusion="off")
        occ = subset(r, compression="none")
        for q in ("frame_time_s", "speedup"):
            made.append((f"Figure {fc}: {ds}, compression, {q}", plotting.plot_quantity(
                comp, q, out / f"fig{fc}-{ds}-compression-{q}.png",
                title=f"Figure {fc} ({ds}): with and without compression")))
            made.append((f"Figure {fo}: {ds}, occlusion, {q}", plotting.plot_quantity(
                occ, q, out / f"fig{fo}-{ds}-occlusion-{q}.png",
                title=f"Figure {fo} ({ds}): with and without cross-node occlusion")))
    f = runs.get("fig11-supernova")
    if f:
        made.append(("Figure 11: frame time by transfer function", plotting.plot_quantity(
            f, "frame_time_s", out / "fig11-transfer-functions.png",
            title="Figure 11: isosurfaces at 8 % and 15 %, occlusion off and on")))
        made.append(("Figure 12: occlusion pixels exchanged", plotting.plot_quantity(
            subset(f, occlusion="on"), "occlusion_span_pixels", out / "fig12-occlusion-pixels.png",
            title="Figure 12: occlusion pixels exchanged")))
    return made


# The configuration whose final frame goes into the report: 8 nodes, compression and occlusion.
IMAGE_LABELS = {"nodes": "8", "compression": "lzo", "occlusion": "on"}


def image_config(e: Experiment, quick: bool) -> int:
    """The index (sweep order) of the experiment's IMAGE_LABELS configuration: its run writes
    that frame, so the report's image is a frame of the table, not a separate simulation."""
    experiment = sortlast.load_experiment(os.fspath(REPO / "experiments" / e.file),
                                          quick_overrides(e) if quick else None)
    for i, c in enumerate(experiment.configurations):
        if all(dict(c.labels).get(k) == v for k, v in IMAGE_LABELS.items()):
            return i
    raise LookupError(f"experiments/{e.file}: no configuration with {IMAGE_LABELS}")


def final_images(out: Path, quick: bool) -> list[tuple[str, Path]]:
    """The final frame of each dataset from its run (8 nodes, compression and occlusion)."""
    made = []
    for e in EXPERIMENTS:
        if not e.images:
            continue
        frame = sortlast.read_exr(sortlast._sortlast._image_stem(
            os.fspath(out / "runs" / e.name), image_config(e, quick)) + ".exr")
        path = out / "images" / f"{e.name.removeprefix('table2-')}.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp.png")
        sortlast.write_png(frame, str(tmp))
        tmp.replace(path)
        made.append((e.name.removeprefix("table2-"), path))
    return made


# Configuration columns that do not change the bricks (the cluster, compositing, occlusion and
# frame settings, and sweep labels of those elements).
NOT_SCENE_COLUMNS = {"nodes", "cores_per_node", "processors", "compression", "transport",
                     "occlusion"}
NOT_SCENE_ELEMENTS = {"cluster", "compositing", "occlusion", "frames"}


def scene_count(results: dict) -> int:
    """How many distinct scenes (sets of bricks) a run's configurations render."""
    columns = [c for c in plotting.configuration_columns(results)
               if c not in NOT_SCENE_COLUMNS and c.split("@")[0] not in NOT_SCENE_ELEMENTS]
    return len({tuple(str(r.get(c)) for c in columns) for r in results["rows"]})


def fidelity(out: Path, quick: bool, jobs: int) -> list[list[str]]:
    """Each modelling choice against its alternative, on the head of Table 2 at 8 and 32 nodes
    with compression and occlusion: the change in predicted frame time and the host time of
    each. Results are kept in OUT/fidelity.json (a resumed reproduction reuses them)."""
    cache = out / "fidelity.json"
    if cache.exists():
        return json.loads(cache.read_text())
    experiment = REPO / "experiments" / "table2-head.xml"
    base = ["compositing@compression=lzo", "occlusion@enabled=on"]
    if quick:
        base += ["image@width=64", "image@height=48"]
    def simulate(nodes: int, *choice: str) -> dict:
        return sortlast.run_experiment(experiment, base + [f"cluster@nodes={nodes}", *choice],
                                       jobs=jobs)[0]

    network_rows, timing_rows = [], []
    for nodes in (8, 32):
        default = simulate(nodes)  # LV08, brick-level occlusion timing
        exact = simulate(nodes, "cluster@network=exact")
        band = simulate(nodes, "occlusion@timing=band")
        network_rows.append([
            f"network model, {nodes} nodes: LV08 (default; SimGrid's TCP factors: 13.01 x "
            "latency, 0.97 x bandwidth) or exact (CM02: latency + size / bandwidth)",
            f"{default['frame_time_s'] * 1e3:.2f} ms", f"{exact['frame_time_s'] * 1e3:.2f} ms",
            pct(rel_error(exact["frame_time_s"], default["frame_time_s"])),
            f"{default['host_wall_s']:.2f} s / {exact['host_wall_s']:.2f} s"])
        timing_rows.append([
            f"occlusion timing, {nodes} nodes: brick-level (default: a brick sees the spans that "
            "arrived before it started) or band-level (16-row bands)",
            f"{default['frame_time_s'] * 1e3:.2f} ms ({default['rays_skipped_occluded']} rays "
            "skipped)", f"{band['frame_time_s'] * 1e3:.2f} ms ({band['rays_skipped_occluded']})",
            pct(rel_error(band["frame_time_s"], default["frame_time_s"])),
            f"{default['host_wall_s']:.2f} s / {band['host_wall_s']:.2f} s"])
    # Bricks are built once per scene and shared with every configuration's process.
    runs = [load(out / "runs" / e.name) for e in EXPERIMENTS]
    builds = sum(scene_count(r) for r in runs)
    configs = sum(len(r["rows"]) for r in runs)
    rows = network_rows + [[
        "bricks: built once per scene and shared copy-on-write by every configuration's "
        "process (default), or built per configuration", "same", "same",
        "0 (the same bricks)", f"{configs - builds} of {configs} brick builds saved"]] + timing_rows
    write_atomic(cache, json.dumps(rows))
    return rows


def tool_report(main, target: Path, quick: bool, jobs: int, name: str,
                extra: Optional[list[str]] = None) -> Path:
    """Another tool's report (`main` of experiments/NAME.py, with `extra` arguments) into
    target's folder, unless already there (a resumed reproduction keeps it)."""
    if not target.exists():
        args = ["--out", str(target.parent), "--jobs", str(jobs)] + (["--quick"] if quick else [])
        args += extra or []
        if main(args) != 0:
            raise RuntimeError(f"experiments/{name}.py {' '.join(args)} failed")
    return target


def accuracy_study(out: Path, quick: bool, jobs: int) -> Path:
    """Speed against error (experiments/accuracy.py) into OUT/accuracy."""
    from experiments import accuracy  # noqa: PLC0415  (only when the study runs)
    return tool_report(accuracy.main, out / "accuracy" / "accuracy.md", quick, jobs, "accuracy")


def fitted_cost_model(out: Path) -> Path:
    """`sortlast calibrate` on this machine, once (OUT/cost-model.xml): the host check and the
    MPI check simulate this machine with it, not with the shipped calibration of another CPU."""
    target = out / "cost-model.xml"
    if not target.exists():
        subprocess.run([str(REPO / "build" / "sortlast"), "calibrate", "--out", str(target)],
                       check=True, cwd=REPO)
    return target


def host_check(out: Path, quick: bool, model: Optional[Path]) -> Optional[Path]:
    target = out / "host_check.md"
    if target.exists():
        return target  # measured by an earlier run of the reproduction (resumed)
    args = [sys.executable, "-m", "experiments.host_check", "--out", str(out)]
    if model:
        args += ["--cost-model", str(model)]
    if quick:
        args += ["--datasets", "head", "--frames", "2", "--rounds", "1"]
    subprocess.run(args, check=True, cwd=REPO)
    return target


def prediction_bands(out: Path, quick: bool, jobs: int) -> Path:
    """Table 2's bands over the uncertain parameters (experiments/bands.py) into OUT/bands;
    its journaled runs resume. Of the single node, the shading skip's figures (4 cores) only:
    the core counts' band took another 23 s (experiments/README.md, "Prediction
    bands")."""
    return tool_report(bands.main, out / "bands" / "bands.md", quick, jobs, "bands",
                       ["--single-node", "shading-skip"])


def mpi_measurements(out: Path, quick: bool, model: Optional[Path]) -> Optional[Path]:
    """Measured with MPI against simulated (experiments/mpi_check.py) into OUT/mpi."""
    target = out / "mpi" / "mpi_check.md"
    if not target.exists():
        from experiments import mpi_check  # noqa: PLC0415  (only when the comparison runs)
        args = ["--out", str(target.parent)] + (["--cost-model", str(model)] if model else [])
        if quick:
            args += ["--ranks", "1", "2", "--rounds", "1", "--repeats", "1",
                     "--cost-model", "shipped",
                     "--experiment", str(REPO / "tests" / "mpi" / "mpi-small.xml")]
        if mpi_check.main(args) != 0:
            raise RuntimeError(f"experiments/mpi_check.py {' '.join(args)} failed")
    return target


# ------------------------------------------------------------------ main

# The order experiments run in, and the prediction bands' groups (experiments/bands.py) run
# right after one of them, on the scene it kept (keep_scene): {experiment: [(bands dataset,
# sweep-key prefixes of its groups)]}. Each 864^3 supernova scene costs 35-45 s to build. Its
# transfer functions (8 % and 15 %, opacity per sample or per mm) are transparent in the same
# places, so they share bricks (bricks_transparency_key): run last, Table 2's bricks serve
# Figure 11's two scenes and stay kept for the supernova's bands, which bands.py runs first.
# The beetle's bands groups on its Table 2 bricks run before the supernova replaces them.
# Results do not depend on the order.
RUN_ORDER = ["single-node-xeon", "single-node-opteron", "shading-skip", "table2-head",
             "table2-beetle", "table2-supernova", "fig11-supernova"]
BANDS_AFTER = {"table2-beetle": [("beetle", bands.SAME_BRICKS)]}


def run_all(out: Path, jobs: int, quick: bool, with_bands: bool) -> dict[str, dict]:
    runs = {}
    by_name = {e.name: e for e in EXPERIMENTS}
    assert sorted(RUN_ORDER) == sorted(by_name), "RUN_ORDER lists every experiment once"
    for i, e in enumerate(by_name[name] for name in RUN_ORDER):
        run_dir = out / "runs" / e.name
        done = (run_dir / "results.json").exists()
        t0 = time.monotonic()
        print(f"[{i + 1}/{len(EXPERIMENTS)}] {e.title}: "
              f"{'done before' if done else 'running'} ({run_dir})", file=sys.stderr, flush=True)
        if not done:
            def progress(p: dict, name=e.name) -> None:
                left = p.get("remaining_s")
                print(f"    {name}: {p['done']}/{p['total']} configurations, "
                      f"{p['elapsed_s']:.0f} s elapsed" +
                      (f", about {left:.0f} s left" if left is not None else "") +
                      (" (from the journal)" if p.get("from_journal") else ""),
                      file=sys.stderr, flush=True)
            sortlast.run_experiment(REPO / "experiments" / e.file,
                                    quick_overrides(e) if quick else None, out=run_dir, jobs=jobs,
                                    resume=(run_dir / "journal.jsonl").exists(), progress=progress,
                                    keep_scene=True,
                                    timeline=e.name.startswith("table2-"),
                                    images=[image_config(e, quick)] if e.images else False)
            print(f"    {e.name}: {time.monotonic() - t0:.0f} s", file=sys.stderr, flush=True)
        runs[e.name] = load(run_dir)
        for dataset, keys in BANDS_AFTER.get(e.name, []) if with_bands else []:
            bands.run_groups_now(dataset, out / "bands", jobs, quick, keys)
    return {e.name: runs[e.name] for e in EXPERIMENTS}


def summary_lines(comps: list[Comparison], cl: list[Claim]) -> list[str]:
    by_source: dict[str, list[Comparison]] = {}
    for c in comps:
        by_source.setdefault(c.source, []).append(c)
    lines = []
    for source, cs in by_source.items():
        errs = [abs(c.error) for c in cs if not math.isnan(c.error)]
        kind = " (calibration: equal by construction)" if all(c.calibration for c in cs) else ""
        if errs:
            lines.append(f"- **{source}**: {len(cs)} value(s){kind}, |rel. error| median "
                         f"{statistics.median(errs) * 100:.1f} %, max {max(errs) * 100:.1f} %.")
    holds = [c for c in cl if c.holds]
    fails = [c for c in cl if c.holds is False]
    lines.append(f"- **Qualitative claims**: {len(holds)} of {len(cl)} hold"
                 + (f"; not reproduced: " + "; ".join(f"{c.claim} ({c.evidence})" for c in fails)
                    if fails else "") + ".")
    return lines


def parse_arguments(argv: Optional[list[str]]) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=REPO / "report")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--quick", action="store_true", help="reduced experiments (CI)")
    ap.add_argument("--no-host", action="store_true", help="skip the host measurements")
    ap.add_argument("--no-accuracy", action="store_true",
                    help="skip the speed-against-error study (experiments/accuracy.py)")
    ap.add_argument("--no-bands", action="store_true",
                    help="skip the prediction bands of Table 2 (experiments/bands.py)")
    ap.add_argument("--no-mpi", action="store_true",
                    help="skip the MPI measurements against the simulation "
                    "(experiments/mpi_check.py)")
    return ap.parse_args(argv)


COMPARISON_HEADER = ["source", "configuration", "quantity", "paper", "simulated", "rel. error"]
CLAIM_HEADER = ["source", "claim", "criterion", "simulated", "holds"]
# The report's claims table adds where each claim holds over the prediction bands.
CLAIM_BAND_HEADER = CLAIM_HEADER + ["over the band"]


def over_the_band(claim: Claim, banded: list) -> str:
    """Where the claim holds over the bands (bands.load_claims, which name the claims as this
    report does), "—" if they do not test it. Figures 8-10's claim falls back on its test at
    64 processors where the bands ran no test over every count."""
    by_name = {b.claim: b for b in banded}
    names = [(claim.claim, "")]
    every = re.fullmatch(r"occlusion speeds up every processor count \((\w+)\)", claim.claim)
    if every:
        names.append((f"occlusion speeds up the {every.group(1)} at 64 processors without "
                      "compression", "at 64 processors: "))
    for name, scope in names:
        if name in by_name:
            b = by_name[name]
            return f"{scope}{len(b.holding)} of {len(b.values)} variations"
    return "—"


def write_tables(out: Path, runs: dict[str, dict], comps, cl) -> tuple[list, list]:
    """tables/: the paper's numbers, the claims and each experiment's table (CSV); returns the
    Markdown rows of the first two."""
    comp_rows = [[c.source, c.what, c.quantity, num(c.paper), num(c.simulated), pct(c.error)]
                 for c in comps]
    write_atomic(out / "tables" / "paper.csv", csv_text(
        COMPARISON_HEADER,
        [[c.source, c.what, c.quantity, c.paper, c.simulated, c.error] for c in comps]))
    claim_rows = [[c.source, c.claim, c.criterion, c.evidence,
                   "yes" if c.holds else "no" if c.holds is False else "—"] for c in cl]
    write_atomic(out / "tables" / "claims.csv", csv_text(CLAIM_HEADER, claim_rows))
    for e in EXPERIMENTS:
        quantities = ("render_s", "frame_time_s", "speedup") if "single" in e.name or \
            "shading" in e.name else ("frame_time_s", "speedup", "compositing_s", "bytes_sent",
                                      "occlusion_span_pixels")
        write_atomic(out / "tables" / f"{e.name}.csv",
                     plotting.table_csv(runs[e.name], quantities=quantities))
    return comp_rows, claim_rows


def report_summary(args, comps, cl, host, accuracy_md, mpi_md, seconds: float) -> list[str]:
    """The report's title and summary: how far from the paper, where the rest is."""
    md = ["# sortlast: reproduction of Marchesin & Ma 2010", ""]
    md.append("How far the simulation is from the paper (relative error = (simulated − paper) / "
              "paper):" + (" **--quick run: reduced experiments, the numbers mean nothing.**"
                           if args.quick else ""))
    md.append("")
    md += summary_lines(comps, cl)
    if (args.out / "bands" / "bands.csv").exists() and not args.no_bands:
        md.append(f"- **Prediction bands**: {bands.summary(bands.load_rows(args.out / 'bands'))}")
        if (args.out / "bands" / "single_node.csv").exists():
            md.append("- **Single-node bands**: " + bands.single_node_summary(
                bands.load_rows(args.out / "bands", "single_node.csv")))
        if (args.out / "bands" / "claims.csv").exists():
            md.append(f"- **Claims over the band**: "
                      f"{bands.claims_summary(bands.load_claims(args.out / 'bands'))}")
    if host:
        md.append(f"- **This machine**: measured against simulated in [host_check.md]"
                  f"({host.name}).")
    if accuracy_md:
        md.append("- **Accuracy** (speed against image error): see the Accuracy section.")
    if mpi_md:
        md.append("- **Real runs with MPI** on this machine against their simulation: see the "
                  "section \"Measured with MPI\".")
    md += ["", f"Built by `experiments/reproduce.py{' --quick' if args.quick else ''}` in "
           f"{seconds:.0f} s (simulations resumed from {args.out / 'runs'} count "
           "as done). Calibration: experiments/README.md, \"Calibration\".", ""]
    return md


def report_experiments(runs: dict[str, dict], out: Path, gantt_list) -> list[str]:
    """Each experiment's table, then where the time goes in Table 2 with its Gantt charts."""
    md = ["## Experiments", ""]
    for e in EXPERIMENTS:
        md += [f"### {e.title}", "", f"`experiments/{e.file}`; every column in "
               f"`runs/{e.name}/results.csv`.", ""]
        quantities = ("render_s", "speedup") if "single" in e.name or "shading" in e.name else \
            ("frame_time_s", "speedup", "occlusion_span_pixels")
        md.append(plotting.table_markdown(runs[e.name], quantities=quantities))
    md += ["## Where the time goes (Table 2)", "",
           "Per configuration, the frame's critical path (experiments/README.md, \"Timelines\"): "
           "the chain of dependencies that ends when the master has the last tile, walked back "
           "to the frame's start. *critical share*: the largest phase's share of the frame; "
           "*network share*: fragment and tile transfers on the path; *render_imbalance*: the "
           "slowest node's render time over the mean. Every interval is in "
           "`runs/NAME/timelines/config-<row>.csv`; `python -m experiments.plotting gantt` "
           "draws any.",
           ""]
    for e in EXPERIMENTS:
        if e.name.startswith("table2-") and e.name in runs:
            md += [f"### {e.title}", "", markdown_table(*time_table(runs[e.name]))]
    for title, path in gantt_list:
        md += [f"**Gantt chart: {title}**", "", f"![{title}]({path.relative_to(out)})", ""]
    return md


def included_report(path: Path, heading: str, intro: str, prefix: str = "") -> list[str]:
    """Another tool's report as a section: its headings one level down, its links under
    `prefix`."""
    text = path.read_text(encoding="utf-8")
    if prefix:
        text = text.replace("](", "](" + prefix)
    md = [heading, "", intro, ""]
    return md + ["#" + line if line.startswith("#") else line for line in text.splitlines()[1:]]


def report_figures(out: Path, fidelity_rows, plot_list, images, host) -> list[str]:
    """Simulator speed against fidelity, the plots, the final frames, the host measurements."""
    md = ["## Simulator speed against fidelity", "",
          "Each modelling choice against its alternative (Table 2 head, LZO and occlusion on): "
          "the predicted frame time with the default and with the alternative, the change, and "
          "the host time of each.", "",
          markdown_table(["modelling choice", "default", "alternative",
                          "alternative vs default", "host time default / alternative"],
                         fidelity_rows)]
    md += ["## Plots", ""]
    for title, path in plot_list:
        md += [f"**{title}**", "", f"![{title}]({path.relative_to(out)})", ""]
    md += ["## Final frames (8 nodes, LZO, occlusion)", ""]
    for name, path in images:
        md += [f"**{name}**", "", f"![{name}]({path.relative_to(out)})", ""]
    if host:
        md += ["## Measured on this machine", "", host.read_text(encoding="utf-8")]
    return md


def main(argv: Optional[list[str]] = None) -> int:
    args = parse_arguments(argv)
    t0 = time.monotonic()
    out: Path = args.out
    runs = run_all(out, args.jobs, args.quick, not args.no_bands)

    comps = [c for e in EXPERIMENTS for c in comparisons(e.name, runs[e.name])]
    cl = claims(runs, out / "runs")
    plot_list = plots(runs, out / "plots")
    gantt_list = gantt_charts(runs, out / "plots")
    images = final_images(out, args.quick)
    # The quick variant keeps the shipped model: its numbers mean nothing, and calibrating
    # takes longer than the rest of it.
    model = None if args.quick or (args.no_host and args.no_mpi) else fitted_cost_model(out)
    host = None if args.no_host else host_check(out, args.quick, model)
    fidelity_rows = fidelity(out, args.quick, args.jobs)
    accuracy_md = None if args.no_accuracy else accuracy_study(out, args.quick, args.jobs)
    mpi_md = None if args.no_mpi else mpi_measurements(out, args.quick, model)
    bands_md = None if args.no_bands else prediction_bands(out, args.quick, args.jobs)

    comp_rows, claim_rows = write_tables(out, runs, comps, cl)
    md = report_summary(args, comps, cl, host, accuracy_md, mpi_md, time.monotonic() - t0)
    if bands_md:
        md += included_report(bands_md, "## Prediction bands (Table 2, the single node, claims)",
                              "From `experiments/bands.py` (runs in `bands/runs/`).", "bands/")
    md += ["## The paper's numbers", "", markdown_table(COMPARISON_HEADER, comp_rows)]
    limit_rows = table2_limits(runs)
    if limit_rows:
        md += ["", "### What keeps Table 2 from the paper", "",
               "Each simulated Table 2 value's critical path (the experiment's timeline): the "
               "phase that ends the frame, the render imbalance (the slowest node's render time "
               "over the nodes' mean) and the network's share, and the speedup the same row "
               "would have with its rendering balanced across the nodes or with a network that "
               "cost nothing, each alone.", "",
               markdown_table(TABLE2_LIMITS_HEADER, limit_rows)]
    banded = bands.load_claims(out / "bands") if bands_md and \
        (out / "bands" / "claims.csv").exists() else []
    md += ["## Qualitative claims", ""]
    if banded:
        md += ["*Over the band*: in how many of the prediction bands' variations the claim holds "
               "too (`bands/claims.csv`; \"at 64 processors\" where the bands test only that "
               "count).", "",
               markdown_table(CLAIM_BAND_HEADER, [row + [over_the_band(c, banded)]
                                                  for row, c in zip(claim_rows, cl)]), ""]
    else:
        md += [markdown_table(CLAIM_HEADER, claim_rows), ""]
    md += claim_reasons(cl)
    md += report_experiments(runs, out, gantt_list)
    md += report_figures(out, fidelity_rows, plot_list, images, host)
    if accuracy_md:
        md += included_report(accuracy_md, "## Accuracy",
                              "From `experiments/accuracy.py` (all of it in "
                              "[accuracy/accuracy.md](accuracy/accuracy.md)).", "accuracy/")
    if mpi_md:
        md += included_report(mpi_md, "## Measured with MPI",
                              "From `experiments/mpi_check.py` (runs in `mpi/`).")
    write_atomic(out / "README.md", "\n".join(md) + "\n")
    print(f"wrote {out / 'README.md'} ({time.monotonic() - t0:.0f} s)", file=sys.stderr)
    return 0

if __name__ == "__main__":
    entry.run(main, "reproduce", sortlast.UserError, code=2)
