"""Small writers shared by the report tools (reproduce.py, accuracy.py, host_check.py): Markdown
and CSV tables as text, and files and figures that appear whole or not at all. Standard library
only, but for matplotlib, imported by save_figure_atomic when it is called."""
from __future__ import annotations

import csv
import io
import os
from pathlib import Path
from typing import Any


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
