"""Small writers shared by the report tools (reproduce.py, accuracy.py, host_check.py): Markdown
and CSV tables as text, and files and figures that appear whole or not at all; and what the
measured-against-simulated checks (mpi_check.py, gige_check.py) share: runs per compositing
algorithm, rows keyed by the algorithm asked for, rounds pooled into one row. Standard library
only, but for matplotlib, imported by save_figure_atomic when it is called, and the sortlast
module, by unknown_algorithms."""
from __future__ import annotations

import csv
import io
import os
from pathlib import Path
from typing import Any, Optional


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    """A Markdown table of text cells ('|' in a cell is escaped)."""
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def csv_text(header: list[str], rows: list[list[Any]]) -> str:
    """CSV with the values as Python writes them (floats in full)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def write_atomic(path: Path, text: str) -> None:
    """Writes `text` to a temporary file beside `path` and renames it into place."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".tmp-{os.getpid()}")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)


def save_figure_atomic(fig, path: Path) -> Path:
    """Lays out a matplotlib figure, writes it beside `path` and renames it into place, closes
    it; returns `path`."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    tmp.replace(path)
    return path


def pct(x: Optional[float]) -> str:
    """A relative error as a signed percentage, '—' for none."""
    return "—" if x is None else f"{x * 100:+.1f} %"


def ms(x: float) -> str:
    return f"{x * 1e3:.1f}"


def with_strategy(rows: list[dict]) -> list[dict]:
    """`rows` (a run's results.json rows), each given its `strategy`: the algorithm as asked for
    ("auto" for the planner's rows, whose `algorithm` is its choice, so that they never pool
    with the rows of the algorithm it chose). Rows written before results had an algorithm
    column are direct send's, the only algorithm then (as sim/results.cpp reads them)."""
    for r in rows:
        r["strategy"] = "auto" if r.get("planner") == "auto" else r.get("algorithm",
                                                                        "direct-send")
    return rows


def algorithm_name(strategy: str) -> str:
    """The algorithm of a row's strategy: radix-k's rows are one algorithm, whatever their
    factors ("radix-k 2x2")."""
    return strategy.split(" ")[0]


def algorithm_runs(algorithms: list[str]) -> list[tuple[str, list[str]]]:
    """(directory suffix, --set arguments) per run of one configuration: one per algorithm, or
    for none one run of the experiment's own algorithms (no suffix: the directories of a check
    without --algorithms)."""
    if not algorithms:
        return [("", [])]
    return [(f"-{a}", ["--set", f"compositing@algorithm={a}"]) for a in algorithms]


def unknown_algorithms(experiment: Path, algorithms: list[str]) -> Optional[str]:
    """Why `algorithms` (an --algorithms list) cannot run `experiment`, or None: an algorithm
    given twice, or one the simulator does not know (its own message, naming it). Loading the
    experiment with the override asks the simulator, so the list of names is its registry's."""
    twice = sorted({a for a in algorithms if algorithms.count(a) > 1})
    if twice:
        return f"--algorithms: {', '.join(twice)} given twice"
    import sortlast

    for a in algorithms:
        try:
            sortlast.load_experiment(str(experiment), [f"compositing@algorithm={a}"])
        except sortlast.UserError as e:
            return f"--algorithms: {e}"
    return None


def pooled(rounds: list[dict]) -> dict:
    """One measured row from the rounds' rows of one configuration: the round whose median frame
    time is the median of the rounds' (its times and counters), with min and max over every
    repetition."""
    ordered = sorted(rounds, key=lambda r: r["frame_time_s"])
    row = dict(ordered[(len(ordered) - 1) // 2])
    row["frame_time_min_s"] = min(r["frame_time_min_s"] for r in rounds)
    row["frame_time_max_s"] = max(r["frame_time_max_s"] for r in rounds)
    row["repeats"] = sum(r["repeats"] for r in rounds)
    return row
