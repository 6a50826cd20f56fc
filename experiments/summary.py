#!/usr/bin/env python3
"""One screen on a finished run: what compression and cross-node occlusion buy per node count.

    .venv/bin/python -m experiments.summary out/default-20260101-120000

Reads the run's results.json (sortlast run, experiments/sweep.py), prints per node count the
speedup of each compression/occlusion variant (the 1-processor frame time without either over
this frame time), occlusion's gain (frame time without occlusion / with it, at each
compression) and compression's gain (frame time without LZO / with it, at each occlusion
setting): above 1 means faster. Then it writes the speedup plot (experiments/plotting.py) as
speedup.png beside results.json and names the files. `bash bootstrap.sh run` ends with it.
A run without an occlusion or a compression dimension shows the gains it has. Exit status 2
for a directory without results.json or results without nodes and frame times.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

from experiments import plotting

Row = Mapping[str, Any]


class SummaryError(ValueError):
    """Results that cannot be summarised; the message names the file."""


def _variant(row: Row) -> tuple[str, str]:
    return (str(row.get("compression", "none")), str(row.get("occlusion", "off")))


def _by_nodes(rows: Sequence[Row]) -> dict[int, dict[tuple[str, str], Row]]:
    """{nodes: {(compression, occlusion): row}}; the first row of each pair is kept."""
    out: dict[int, dict[tuple[str, str], Row]] = {}
    for row in rows:
        out.setdefault(int(row["nodes"]), {}).setdefault(_variant(row), row)
    return dict(sorted(out.items()))


def gain(without: Optional[Row], with_: Optional[Row]) -> Optional[float]:
    """Frame time without a technique over the frame time with it (None if either is missing)."""
    if not without or not with_:
        return None
    a, b = without.get("frame_time_s"), with_.get("frame_time_s")
    return a / b if a and b else None


def _num(value: Optional[float], width: int) -> str:
    return f"{value:{width}.2f}" if value is not None else " " * (width - 1) + "-"


def summary_lines(results: Mapping[str, Any], source: str = "results.json") -> list[str]:
    """The table as lines of at most 100 columns (see the module's docstring)."""
    rows = results.get("rows") or []
    if not rows or any("nodes" not in r or "frame_time_s" not in r for r in rows):
        raise SummaryError(f"{source}: no rows with nodes and frame_time_s to summarise")
    table = _by_nodes(rows)
    compressions = sorted({_variant(r)[0] for r in rows}, key=lambda c: c != "none")
    occlusions = sorted({_variant(r)[1] for r in rows}, key=lambda o: o != "off")
    variants = [(c, o) for o in occlusions for c in compressions]
    names = {("none", "off"): "plain", ("lzo", "off"): "lzo", ("none", "on"): "occl",
             ("lzo", "on"): "lzo+occl"}
    head = f"{'nodes':>5} {'procs':>5} |" + "".join(
        f" {names.get(v, '/'.join(v)):>8}" for v in variants)
    occl = "on" in occlusions and "off" in occlusions
    lzo = "lzo" in compressions and "none" in compressions
    if occl:
        head += " |" + "".join(f" {'occl ' + c:>9}" for c in compressions)
    if lzo:
        head += " |" + "".join(f" {'lzo occl ' + o:>12}" for o in occlusions)
    lines = [f"{results.get('experiment', '?')}: speedup = 1-processor frame time / frame time; "
             f"gain = frame time without / with", head, "-" * len(head)]
    for nodes, cell in table.items():
        procs = next(iter(cell.values())).get("processors", "")
        line = f"{nodes:>5} {procs:>5} |" + "".join(
            f" {_num(cell[v].get('speedup') if v in cell else None, 8)}" for v in variants)
        if occl:
            line += " |" + "".join(f" {_num(gain(cell.get((c, 'off')), cell.get((c, 'on'))), 9)}"
                            for c in compressions)
        if lzo:
            line += " |" + "".join(
                f" {_num(gain(cell.get(('none', o)), cell.get(('lzo', o))), 12)}"
                for o in occlusions)
        lines.append(line)
    return lines


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(description="Summary of a run: speedup, occlusion's and "
                                                 "compression's gain per node count, and the "
                                                 "speedup plot (speedup.png).")
    parser.add_argument("run", type=Path, help="the run's directory (holding results.json)")
    args = parser.parse_args(argv)
    path = args.run / "results.json"
    try:
        results = plotting.load_results(path)
        lines = summary_lines(results, str(path))
        plot = plotting.plot_speedup(results, args.run / "speedup.png")
    except (OSError, ValueError) as e:  # SummaryError and json's errors are ValueErrors
        print(f"error: {e}", file=sys.stderr)
        return 2
    print("\n".join(lines))
    print(f"results: {args.run}/results.csv, results.md; plot: {plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
