#!/usr/bin/env python3
"""Two results directories of `sortlast run` (or two report trees), compared byte for byte
except for what measures the host rather than the simulation.

    python -m experiments.tools.compare_results BEFORE AFTER [--ignore host_wall_s ...]

Every file under either directory is compared with its namesake under the other. In CSV files
the ignored columns, in JSON files the ignored fields and in Markdown tables the ignored columns
are blanked first (default: host_wall_s and host_peak_mib, a run's seconds and memory on the
machine); every other byte must match. Prints one line per file that differs or exists on one
side only, then a summary; exit status 1 when anything differs.
"""
from __future__ import annotations

import argparse
import csv
import io
import re
import sys
from pathlib import Path

DEFAULT_IGNORED = ("host_wall_s", "host_peak_mib")


def blank_csv(text: str, ignored: set[str]) -> str:
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return text
    drop = {k for k, name in enumerate(rows[0]) if name in ignored}
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    for row in rows:
        writer.writerow(["" if k in drop else cell for k, cell in enumerate(row)])
    return out.getvalue()


def blank_json(text: str, ignored: set[str]) -> str:
    for name in ignored:
        text = re.sub(r'("%s"\s*:\s*)[-+0-9.eE]+|("%s"\s*:\s*)(null|NaN|-?Infinity)' %
                      (re.escape(name), re.escape(name)), lambda m: (m.group(1) or m.group(2)) +
                      "_", text)
    return text


def _cells(line: str) -> list[str]:
    return re.split(r"(?<!\\)\|", line)


def blank_markdown(text: str, ignored: set[str]) -> str:
    """Ignored columns blanked in every table (a table's first row names its columns)."""
    out, drop = [], None
    for line in text.splitlines(keepends=True):
        if not line.startswith("|"):
            drop = None
            out.append(line)
            continue
        cells = _cells(line)
        if drop is None:
            drop = {k for k, c in enumerate(cells) if c.strip() in ignored}
        out.append("|".join(" _ " if k in drop else c for k, c in enumerate(cells)))
    return "".join(out)


def normalised(path: Path, ignored: set[str]) -> bytes:
    data = path.read_bytes()
    blank = {".csv": blank_csv, ".json": blank_json, ".md": blank_markdown}.get(path.suffix)
    if blank is None:
        return data
    return blank(data.decode("utf-8"), ignored).encode("utf-8")


def first_difference(a: bytes, b: bytes) -> str:
    la, lb = a.splitlines(), b.splitlines()
    for k, (x, y) in enumerate(zip(la, lb)):
        if x != y:
            return f"line {k + 1}: {x[:120]!r} != {y[:120]!r}"
    return f"{len(la)} lines against {len(lb)}" if len(la) != len(lb) else "bytes differ"


def compare(before: Path, after: Path, ignored: set[str]) -> tuple[int, list[str]]:
    names = sorted({p.relative_to(before) for p in before.rglob("*") if p.is_file()} |
                   {p.relative_to(after) for p in after.rglob("*") if p.is_file()})
    problems = []
    for name in names:
        a, b = before / name, after / name
        if not a.is_file() or not b.is_file():
            problems.append(f"{name}: only in {before if a.is_file() else after}")
            continue
        na, nb = normalised(a, ignored), normalised(b, ignored)
        if na != nb:
            problems.append(f"{name}: {first_difference(na, nb)}")
    return len(names), problems


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description="Compare two results directories byte for byte, "
                                            "host measurements aside.")
    p.add_argument("before", type=Path)
    p.add_argument("after", type=Path)
    p.add_argument("--ignore", nargs="*", default=list(DEFAULT_IGNORED),
                   help="columns and fields to blank first")
    a = p.parse_args(argv)
    for d in (a.before, a.after):
        if not d.is_dir():
            p.error(f"{d} is not a directory")
    count, problems = compare(a.before, a.after, set(a.ignore))
    for line in problems:
        print(line)
    print(f"{count} file(s) compared, {count - len(problems)} identical, {len(problems)} "
          f"different (ignoring {', '.join(a.ignore) or 'nothing'})")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
