#!/usr/bin/env python3
"""Plots and tables from a run's results.json (written by `sortlast run`, experiments/sweep.py
or sortlast.run_experiment), and Gantt charts of the timelines of `sortlast run --timeline`.

    .venv/bin/python -m experiments.plotting out/default-20260101-120000
    .venv/bin/python -m experiments.plotting gantt out/t2/timelines/config-3.csv --out gantt.png
    .venv/bin/python -m experiments.plotting out/table2/results.json --out report/table2 \\
        --quantity frame_time_s --quantity speedup --quantity compositing_s

For each quantity a PNG against processors (or --x), one line per combination of the
configuration columns that vary besides the x axis (compression and occlusion in the paper's
sweeps), the paper's values overlaid as open markers where results.json's "paper" list has them;
and the table as Markdown (table.md) and CSV (table.csv) with the paper's values and the relative
error next to the simulated ones. Units are those of the results columns (experiments/README.md,
"Results"): times in simulated seconds, bytes in bytes.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import os
import sys
from collections import OrderedDict
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional, Sequence, Union

import matplotlib

matplotlib.use("Agg")  # files only, no display
import matplotlib.pyplot as plt  # noqa: E402

Results = Mapping[str, Any]

# Axis labels of the usual quantities; any other numeric column is labelled by its name.
LABELS = {
    "processors": "processors",
    "nodes": "nodes",
    "frame_time_s": "frame time (simulated s)",
    "speedup": "speedup (1-processor frame time / frame time)",
    "render_s": "render time (simulated s)",
    "compositing_s": "compositing time (simulated s)",
    "occlusion_exchange_s": "occlusion exchange (simulated s)",
    "gather_s": "gather time (simulated s)",
    "bytes_sent": "bytes sent",
    "occlusion_span_pixels": "occlusion span pixels",
    "throughput_fps": "throughput (frames per simulated s)",
    "opaque_half_s": "half of the opaque pixels made (simulated s from the frame's start)",
    "occlusion_dark_span_pixels": "dark span pixels (level of detail)",
    "rays_coarse": "rays at the coarse step (level of detail)",
}
# Columns that describe a configuration rather than measure it, besides the sweep labels.
AXIS_COLUMNS = ("nodes", "processors")


def _save(fig, out) -> Path:
    """Lays out `fig`, writes it to `out` (its folder made if missing), closes it; returns out."""
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out


def load_results(path: Union[str, os.PathLike]) -> dict:
    """results.json as a dict; `path` is the file or the directory holding it."""
    path = Path(path)
    if path.is_dir():
        path = path / "results.json"
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def configuration_columns(results: Results) -> list[str]:
    """The columns before frame_time_s: configuration and sweep labels."""
    columns = list(results["columns"])
    return columns[: columns.index("frame_time_s")] if "frame_time_s" in columns else columns


def group_columns(results: Results, x: str) -> list[str]:
    """Configuration columns that vary across rows, other than the x axis: one line each."""
    rows = results["rows"]
    return [c for c in configuration_columns(results)
            if c != x and c not in AXIS_COLUMNS and len({str(r.get(c)) for r in rows}) > 1]


def group_label(key: Sequence[tuple[str, Any]]) -> str:
    return ", ".join(f"{c} {v}" for c, v in key) if key else "simulated"


def series(results: Results, y: str, x: str = "processors") -> "OrderedDict[tuple, tuple[list, list]]":
    """{group key: (xs, ys)}, xs ascending; the key is ((column, value), ...) over
    group_columns. Rows whose y is null (non-finite) are left out."""
    groups = group_columns(results, x)
    out: OrderedDict[tuple, tuple[list, list]] = OrderedDict()
    for row in results["rows"]:
        if row.get(y) is None:
            continue
        key = tuple((c, row[c]) for c in groups)
        out.setdefault(key, ([], []))
        out[key][0].append(row[x])
        out[key][1].append(row[y])
    for key, (xs, ys) in out.items():
        order = sorted(range(len(xs)), key=lambda i: xs[i])
        out[key] = ([xs[i] for i in order], [ys[i] for i in order])
    return out


def paper_points(results: Results, y: str, x: str = "processors") -> list[tuple[tuple, float, float, str]]:
    """The paper's values of quantity y as (group key, x, value, source): placed at the rows
    they match, or by their own conditions when they match no simulated row."""
    groups = group_columns(results, x)
    rows = results["rows"]
    points = []
    for p in results.get("paper", []):
        if p.get("quantity") != y or p.get("value") is None:
            continue
        if p.get("rows"):
            row = rows[p["rows"][0]]
            key = tuple((c, row[c]) for c in groups)
            px = row[x]
        elif x in p.get("match", {}):
            match = p["match"]
            key = tuple((c, _typed(match[c], rows, c)) for c in groups if c in match)
            if len(key) != len(groups):
                key = ()
            px = float(match[x])
        else:
            continue
        points.append((key, px, float(p["value"]), p.get("source", "paper")))
    return points


def _typed(text: str, rows: Sequence[Mapping[str, Any]], column: str) -> Any:
    """A paper condition (text) as the column's values are typed, so that keys compare equal."""
    for row in rows:
        value = row.get(column)
        if str(value) == text:
            return value
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            try:
                if float(text) == float(value):
                    return value
            except ValueError:
                pass
    return text


def plot_quantity(results: Results, y: str, out: Union[str, os.PathLike], x: str = "processors",
                  title: Optional[str] = None, log_x: Optional[bool] = None) -> Path:
    """Writes a PNG of y against x, one line per group, paper values overlaid; returns its path.
    A speedup plot also shows the ideal (speedup = processors) as a dotted line. log_x: a base-2
    x axis (default: when x spans a factor of 8 or more)."""
    lines = series(results, y, x)
    if not lines:
        raise ValueError(f"no rows with a value for {y}")
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=120)
    colours = {}
    all_x = []
    for key, (xs, ys) in lines.items():
        (line,) = ax.plot(xs, ys, marker="o", markersize=4, label=group_label(key))
        colours[key] = line.get_color()
        all_x += xs
    sources = set()
    for key, px, value, source in paper_points(results, y, x):
        colour = colours.get(key, "black")
        label = None if source in sources else f"paper ({source})"
        sources.add(source)
        ax.plot([px], [value], marker="s", markersize=7, linestyle="none", markerfacecolor="none",
                markeredgecolor=colour, markeredgewidth=1.5, label=label)
        all_x.append(px)
    if y == "speedup" and x == "processors" and all_x:
        lo, hi = min(all_x), max(all_x)
        ax.plot([lo, hi], [lo, hi], linestyle=":", color="grey", label="ideal")
    positive = [v for v in all_x if v > 0]
    if log_x is None:
        log_x = bool(positive) and max(positive) / min(positive) >= 8
    if log_x:
        ax.set_xscale("log", base=2)
        ticks = sorted(set(all_x))
        ax.set_xticks(ticks)
        ax.set_xticklabels([f"{t:g}" for t in ticks])
    ax.set_xlabel(LABELS.get(x, x))
    ax.set_ylabel(LABELS.get(y, y))
    ax.set_ylim(bottom=0)
    ax.set_title(title or f"{results.get('experiment', '')}: {y}")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    return _save(fig, out)


def plot_frame_time(results: Results, out: Union[str, os.PathLike], **kwargs) -> Path:
    return plot_quantity(results, "frame_time_s", out, **kwargs)


def plot_speedup(results: Results, out: Union[str, os.PathLike], **kwargs) -> Path:
    return plot_quantity(results, "speedup", out, **kwargs)


def table_rows(results: Results, quantities: Iterable[str] = ("frame_time_s", "speedup"),
               columns: Optional[Sequence[str]] = None) -> tuple[list[str], list[list[Any]]]:
    """The table's header and rows: the configuration columns that vary (or `columns`), then
    each quantity followed, when the paper gives it, by "paper Q" and "rel. error Q" =
    (simulated - paper) / paper for the first paper value matching the row."""
    rows = results["rows"]
    if columns is None:
        varying = group_columns(results, "processors")
        columns = [c for c in ("nodes", "processors") if c in results["columns"]] + varying
    quantities = list(quantities)
    paper = {}  # (quantity, row index) -> value
    for p in results.get("paper", []):
        for i in p.get("rows", []):
            if p.get("value") is not None:
                paper.setdefault((p["quantity"], i), float(p["value"]))
    with_paper = {q for q, _ in paper}
    header = list(columns)
    for q in quantities:
        header.append(q)
        if q in with_paper:
            header += [f"paper {q}", f"rel. error {q}"]
    table = []
    for i, row in enumerate(rows):
        cells: list[Any] = [row.get(c) for c in columns]
        for q in quantities:
            cells.append(row.get(q))
            if q in with_paper:
                ref = paper.get((q, i))
                value = row.get(q)
                cells.append(ref)
                cells.append(None if ref in (None, 0) or value is None else (value - ref) / ref)
        table.append(cells)
    return header, table


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return "nan" if math.isnan(value) else f"{value:.4g}"
    return str(value)


def table_markdown(results: Results, **kwargs) -> str:
    """table_rows as a Markdown table (numbers to 4 significant digits)."""
    header, rows = table_rows(results, **kwargs)
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(_cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def table_csv(results: Results, **kwargs) -> str:
    """table_rows as CSV (numbers in full)."""
    header, rows = table_rows(results, **kwargs)
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows([["" if v is None else v for v in row] for row in rows])
    return buffer.getvalue()


# ---- Timelines (sortlast run --timeline; experiments/README.md, "Timelines") ----------------

TIMELINE_COLUMNS = ("config", "frame", "node", "actor", "phase", "start_s", "end_s")
# Phases in drawing and legend order, with their colours: work in strong colours, waiting in
# pale ones (hatched), the network segments of the critical path in grey.
PHASE_COLOURS = OrderedDict([
    ("render", "#4c72b0"),
    ("apply_spans", "#1b2a49"),
    ("scan", "#8172b3"),
    ("encode_fragments", "#dd8452"),
    ("wait_fragments", "#f3d3bd"),
    ("composite", "#c44e52"),
    ("wait_fragments_sent", "#e8c1c2"),
    ("encode_tile", "#55a868"),
    ("wait_tile_sent", "#c6e3cd"),
    ("wait_tiles", "#e6e6b8"),
    ("assemble", "#937860"),
    ("frame_start", "#bbbbbb"),
    ("fragment_transfer", "#999999"),
    ("tile_transfer", "#777777"),
])
WAIT_PHASES = {"wait_fragments", "wait_fragments_sent", "wait_tile_sent", "wait_tiles"}


class TimelineError(ValueError):
    """A timeline CSV that does not read: the message names the file and the line."""


def _actor_ok(actor: str) -> bool:
    if actor in ("comm", "master", "critical"):
        return True
    return actor.startswith("render-") and actor[len("render-"):].isdigit()


def _timeline_row(path: Path, number: int, fields: list[str]) -> dict:
    where = f"{path}:{number}"
    if len(fields) != len(TIMELINE_COLUMNS):
        raise TimelineError(f"{where}: {len(fields)} fields, expected {len(TIMELINE_COLUMNS)} "
                            f"({','.join(TIMELINE_COLUMNS)})")
    row = dict(zip(TIMELINE_COLUMNS, fields))
    try:
        row["config"] = int(row["config"])
        row["frame"] = int(row["frame"])
        row["node"] = "master" if row["node"] == "master" else int(row["node"])
        row["start_s"] = float(row["start_s"])
        row["end_s"] = float(row["end_s"])
    except ValueError as e:
        raise TimelineError(f"{where}: {e}") from None
    if row["phase"] not in PHASE_COLOURS:
        raise TimelineError(f"{where}: phase: unknown phase {row['phase']!r}")
    if not _actor_ok(row["actor"]):
        raise TimelineError(f"{where}: actor: unknown actor {row['actor']!r}")
    if not (math.isfinite(row["start_s"]) and math.isfinite(row["end_s"])
            and row["start_s"] <= row["end_s"]):
        raise TimelineError(f"{where}: start_s {row['start_s']} and end_s {row['end_s']}: "
                            "need finite times with start_s <= end_s")
    return row


def load_timeline(path: Union[str, os.PathLike]) -> list[dict]:
    """A timeline CSV (sortlast run --timeline: OUT/timelines/config-<i>.csv) as a list of dicts
    with the columns of TIMELINE_COLUMNS; node is an int or "master", times in simulated
    seconds. TimelineError (a ValueError) naming file:line for anything that does not read."""
    path = Path(path)
    try:
        with open(path, encoding="utf-8", newline="") as f:
            lines = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as e:
        raise TimelineError(f"{path}: cannot read: {e}") from None
    if not lines or tuple(lines[0]) != TIMELINE_COLUMNS:
        raise TimelineError(f"{path}:1: header must be {','.join(TIMELINE_COLUMNS)}")
    rows = [_timeline_row(path, i + 2, fields) for i, fields in enumerate(lines[1:]) if fields]
    if not rows:
        raise TimelineError(f"{path}:2: no intervals")
    return rows


def _lanes(rows: Sequence[Mapping[str, Any]]) -> list[Any]:
    """The nodes top to bottom, the master last."""
    nodes = sorted({r["node"] for r in rows if r["node"] != "master"})
    return nodes + (["master"] if any(r["node"] == "master" for r in rows) else [])


def plot_gantt(rows: Sequence[Mapping[str, Any]], out: Union[str, os.PathLike],
               frame: Optional[int] = None, title: Optional[str] = None) -> Path:
    """Writes a Gantt chart (PNG) of one frame of a timeline (load_timeline) and returns its path.

    One row per node, the master at the bottom; each node row shows its rendering (the span of
    its render actors, span applies as dark marks) in the lower half and its communication
    actor's phases in the upper half, coloured by phase, waiting pale and hatched. The critical
    path is drawn over it as a black line through its segments, with a vertical step wherever
    it passes from one node to another. Other frames' intervals in the window (pipelined
    frames) are drawn faintly in grey. frame: default the one that has the critical path (the
    last). Time in simulated milliseconds from the frame's start."""
    if not rows:
        raise ValueError("an empty timeline")
    critical = [r for r in rows if r["actor"] == "critical"]
    if frame is None:
        frame = max(r["frame"] for r in (critical or rows))
    mine = [r for r in rows if r["frame"] == frame]
    if not mine:
        raise ValueError(f"no intervals of frame {frame}")
    critical = [r for r in mine if r["actor"] == "critical"]
    own = [r for r in mine if r["actor"] != "critical"]
    t0 = min(r["start_s"] for r in own or mine)
    t1 = max(r["end_s"] for r in mine)
    lanes = _lanes(own or mine)
    y_of = {lane: len(lanes) - 1 - i for i, lane in enumerate(lanes)}  # master at y = 0
    ms = lambda t: (t - t0) * 1e3  # noqa: E731

    fig, ax = plt.subplots(figsize=(10, 1.6 + 0.32 * len(lanes)), dpi=120)
    others = [r for r in rows if r["frame"] != frame and r["actor"] != "critical"
              and r["end_s"] > t0 and r["start_s"] < t1 and r["node"] in y_of]
    # Bars are gathered per row and style and drawn with one broken_barh call each: a call per
    # interval costs matplotlib milliseconds, and a 64-node frame has thousands of intervals.
    grey: dict[Any, list[tuple[float, float]]] = {}
    for r in others:
        grey.setdefault(r["node"], []).append((ms(r["start_s"]),
                                               ms(r["end_s"]) - ms(r["start_s"])))
    for node, spans in grey.items():
        ax.broken_barh(spans, (y_of[node] - 0.4, 0.8), facecolors="#dddddd", alpha=0.5, zorder=0)
    bars: dict[tuple[float, float, str], list[tuple[float, float]]] = {}

    def bar(r, y, height):
        width = max(ms(r["end_s"]) - ms(r["start_s"]), 1e-6)
        bars.setdefault((y, height, r["phase"]), []).append((ms(r["start_s"]), width))

    for lane in lanes:
        y = y_of[lane]
        lane_rows = [r for r in own if r["node"] == lane]
        renders = [r for r in lane_rows if r["actor"].startswith("render-")]
        if renders:  # the node renders until its last render actor is done
            start = min(r["start_s"] for r in renders)
            end = max(r["end_s"] for r in renders)
            bar({"phase": "render", "start_s": start, "end_s": end}, y - 0.4, 0.38)
        for r in lane_rows:
            if r["actor"] in ("comm", "master"):
                bar(r, y + 0.02, 0.38) if lane != "master" else bar(r, y - 0.3, 0.6)
    for (y, height, phase), spans in bars.items():
        wait = phase in WAIT_PHASES
        ax.broken_barh(spans, (y, height), facecolors=PHASE_COLOURS[phase],
                       edgecolors="#00000033" if not wait else PHASE_COLOURS[phase],
                       hatch="///" if wait else None, linewidth=0.3, zorder=1)
    used = {phase for (_, _, phase) in bars}
    summary = _draw_critical_path(ax, critical, y_of, ms, t1 - t0) if critical else ""
    ax.set_yticks([y_of[lane] for lane in lanes])
    ax.set_yticklabels([("master" if lane == "master" else f"node {lane}") for lane in lanes],
                       fontsize="small" if len(lanes) <= 20 else "x-small")
    ax.set_ylim(-0.7, len(lanes) - 0.3)
    ax.set_xlim(0, ms(t1) * 1.005 if t1 > t0 else 1)
    ax.set_xlabel("simulated time since the frame started (ms); lower half of a node row: "
                  "rendering, upper half: communication actor")
    config = mine[0].get("config")
    ax.set_title(title or f"configuration {config}, frame {frame}"
                 + (f" ({summary})" if summary else ""), fontsize="medium")
    ax.grid(True, axis="x", alpha=0.3)
    _gantt_legend(ax, used, bool(critical))
    return _save(fig, out)


def _draw_critical_path(ax, critical, y_of, ms, duration_s: float) -> str:
    """Draws the critical path (black, stepping between node rows) and returns the title's
    summary: the phase that holds most of it."""
    path = sorted(critical, key=lambda r: r["start_s"])
    xs, ys = [], []
    for r in path:
        y = y_of.get(r["node"], 0)
        xs += [ms(r["start_s"]), ms(r["end_s"])]
        ys += [y, y]
    ax.plot(xs, ys, color="black", linewidth=2.2, solid_capstyle="butt", zorder=3,
            label="critical path")
    phases = OrderedDict()
    for r in path:
        phases[r["phase"]] = phases.get(r["phase"], 0.0) + r["end_s"] - r["start_s"]
    top = max(phases, key=phases.get)
    return f"critical path: {top} {100 * phases[top] / duration_s:.0f} %" if duration_s > 0 else ""


def _gantt_legend(ax, used, critical: bool) -> None:
    """The phases drawn (waiting hatched) and the critical path, right of the chart."""
    from matplotlib.patches import Patch  # noqa: E402 (matplotlib is set up above)
    handles = [Patch(facecolor=PHASE_COLOURS[p], hatch="///" if p in WAIT_PHASES else None,
                     edgecolor=PHASE_COLOURS[p] if p in WAIT_PHASES else "#00000033", label=p)
               for p in PHASE_COLOURS if p in used]
    if critical:
        handles.append(plt.Line2D([], [], color="black", linewidth=2.2, label="critical path"))
    ax.legend(handles=handles, fontsize="x-small", loc="upper left", bbox_to_anchor=(1.01, 1),
              borderaxespad=0)


def gantt_main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="plotting.py gantt",
                                     description="Gantt chart (PNG) of a timeline CSV written "
                                                 "by sortlast run --timeline.")
    parser.add_argument("timeline", type=Path, help="OUT/timelines/config-<i>.csv")
    parser.add_argument("--out", type=Path, help="PNG to write (default: beside the CSV, .png)")
    parser.add_argument("--frame", type=int, help="frame to draw (default: the last)")
    parser.add_argument("--title", help="chart title")
    args = parser.parse_args(argv)
    try:
        rows = load_timeline(args.timeline)
        out = plot_gantt(rows, args.out or args.timeline.with_suffix(".png"), frame=args.frame,
                         title=args.title)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


def main(argv: Optional[list[str]] = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == "gantt":
        return gantt_main(argv[1:])
    parser = argparse.ArgumentParser(description="Plots (PNG) and tables (Markdown, CSV) from "
                                                 "a results.json; `plotting.py gantt "
                                                 "TIMELINE.csv` draws a timeline.")
    parser.add_argument("results", type=Path, help="results.json or the directory holding it")
    parser.add_argument("--out", type=Path,
                        help="directory for the plots and tables (default: beside results.json)")
    parser.add_argument("--x", default="processors", help="x axis column (default processors)")
    parser.add_argument("--quantity", action="append", dest="quantities", metavar="COLUMN",
                        help="column to plot and tabulate, repeatable (default frame_time_s and "
                             "speedup)")
    args = parser.parse_args(argv)
    results = load_results(args.results)
    out = args.out or (args.results if args.results.is_dir() else args.results.parent)
    quantities = args.quantities or ["frame_time_s", "speedup"]
    unknown = [q for q in quantities + [args.x] if q not in results["columns"]]
    if unknown:
        parser.error(f"not a results column: {', '.join(unknown)}")
    written = [plot_quantity(results, q, out / f"{q.removesuffix('_s')}.png", x=args.x)
               for q in quantities]
    out.mkdir(parents=True, exist_ok=True)
    (out / "table.md").write_text(table_markdown(results, quantities=quantities), encoding="utf-8")
    (out / "table.csv").write_text(table_csv(results, quantities=quantities), encoding="utf-8")
    written += [out / "table.md", out / "table.csv"]
    for path in written:
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
