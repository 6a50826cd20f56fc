"""Simulated against measured: a user's measurements joined with the rows of `sortlast run`.

    sortlast compare MEASURED.csv RESULTS_DIR --on nodes,compression,occlusion
        [--quantity frame_time_s] [--out DIR] [--force]
    (`sortlast compare` runs main() below in the Python it was built or installed with)
    sortlast.compare(measured, results, on=[...], quantity="frame_time_s", out=None)

MEASURED is any CSV with the key columns and the quantity (other columns are ignored and
listed); several rows with the same key are repetitions, summarised as median, min and max
(a measured file that carries its own `<name>_min_<unit>` / `<name>_max_<unit>` columns, as
results.csv of `--backend mpi` does, widens the range with them). RESULTS_DIR holds the
results.csv of `sortlast run`; its rows must be told apart by the keys.

Keys compare as numbers when both sides are numbers ("4" = "4.0"), else as text. The relative
error is (simulated - measured) / |measured| of the median. Units are in the column names
(`_s` seconds, `_ms` milliseconds, ...): a measured column holding the quantity in another
unit is refused, not converted.

Outputs (in --out, by default RESULTS_DIR): compare.csv (every key, with `status` "both",
"measured only" or "simulated only"), compare.md (the median and max |error| on top, then
the table and the keys found on one side only) and compare.png (measured medians with their
min-max range and the simulated line against the first key, one series per combination of
the others). They appear together or not at all; existing ones are refused unless `force`,
as `sortlast run --out` refuses existing results.
"""
from __future__ import annotations

import argparse
import csv
import io
import math
import os
import statistics
import sys
from pathlib import Path
from typing import Any, Iterable, Optional, Sequence, Union

from ._sortlast import UserError

OUTPUT_FILES = ("compare.csv", "compare.md", "compare.png")
# Unit suffixes of the results' column names, and what one of each is in the base unit.
UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9, "mm": 1.0, "mib": 1.0, "fps": 1.0}

Table = tuple[list[str], list[tuple[int, dict[str, str]]]]  # header, (line, row) pairs


def split_unit(column: str) -> tuple[str, str]:
    """'frame_time_s' -> ('frame_time', 's'); a column without a known unit -> (column, '')."""
    stem, _, unit = column.rpartition("_")
    return (stem, unit) if stem and unit in UNITS else (column, "")


def key_text(value: str) -> str:
    """A key cell in a form both files agree on: numbers without formatting noise."""
    text = value.strip()
    try:
        number = float(text)
    except ValueError:
        return text
    if math.isfinite(number) and number == int(number):
        return str(int(number))
    return repr(number)


# ------------------------------------------------------------------ reading

def read_csv(path: Path) -> Table:
    """The header and (line number, row) pairs of a CSV file; UserError naming the file."""
    try:
        with open(path, newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            header = [h.strip() for h in next(reader, [])]
            if not header or header == [""]:
                raise UserError(f"{path}: empty file, expected a header line")
            rows = []
            for cells in reader:
                if not any(c.strip() for c in cells):
                    continue
                if len(cells) != len(header):
                    raise UserError(f"{path}:{reader.line_num}: {len(cells)} fields, the header "
                                    f"has {len(header)}")
                rows.append((reader.line_num, dict(zip(header, cells))))
    except OSError as e:
        raise UserError(f"{path}: cannot read: {e.strerror}") from None
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a UTF-8 text file") from None
    return header, rows


def table_from_records(records: Iterable[dict], name: str) -> Table:
    """A Table from dicts (rows of results.json, a DataFrame's records); line = index + 2 as in
    a CSV with a header."""
    rows = [(i + 2, {k: "" if v is None else str(v) for k, v in r.items()})
            for i, r in enumerate(records)]
    header = list(rows[0][1]) if rows else []
    return header, rows


def as_table(source: Any, name: str) -> tuple[Table, str]:
    """A CSV path, a results directory (its results.csv), a DataFrame or a list of dicts."""
    if isinstance(source, (str, os.PathLike)):
        path = Path(source)
        if path.is_dir():
            path = path / "results.csv"
            if not path.exists():
                raise UserError(f"{path}: missing (not a results directory of `sortlast run`)")
        return read_csv(path), str(path)
    if hasattr(source, "to_dict"):
        return table_from_records(source.to_dict("records"), name), name
    return table_from_records(source, name), name


def number(text: str, where: str, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise UserError(f"{where}: column '{column}': '{text}' is not a number") from None
    if not math.isfinite(value):
        raise UserError(f"{where}: column '{column}': '{text}' is not a finite number")
    return value


# ------------------------------------------------------------------ checking the columns

def check_columns(header: list[str], name: str, on: Sequence[str], quantity: str) -> None:
    """Refuses a file lacking a key or the quantity, naming a column that holds the quantity in
    another unit when there is one."""
    for column in on:
        if column not in header:
            raise UserError(f"{name}: no column '{column}' (a key of --on); columns: "
                            + ", ".join(header))
    if quantity in header:
        return
    stem, unit = split_unit(quantity)
    for column in header:
        other_stem, other_unit = split_unit(column)
        if other_stem == stem and other_unit != unit:
            raise UserError(f"{name}: column '{column}' is in {other_unit or 'no unit'}, the "
                            f"quantity '{quantity}' in {unit or 'no unit'}: convert the column "
                            f"and name it '{quantity}'")
    raise UserError(f"{name}: no column '{quantity}' (the --quantity); columns: "
                    + ", ".join(header))


def check_extra_units(header: list[str], name: str, quantity: str) -> None:
    """A range column in another unit than the quantity (frame_time_min_ms next to
    frame_time_s) would be read wrongly: refused."""
    stem, unit = split_unit(quantity)
    for column in header:
        other_stem, other_unit = split_unit(column)
        if other_stem in (stem + "_min", stem + "_max") and other_unit != unit:
            raise UserError(f"{name}: column '{column}' is in {other_unit or 'no unit'}, the "
                            f"quantity '{quantity}' in {unit or 'no unit'}")


# ------------------------------------------------------------------ the join

def measured_summary(table: Table, name: str, on: Sequence[str], quantity: str) -> dict:
    """key -> {median, min, max, n} over the repetitions of each key."""
    header, rows = table
    check_columns(header, name, on, quantity)
    check_extra_units(header, name, quantity)
    stem, unit = split_unit(quantity)
    suffix = f"_{unit}" if unit else ""
    low_col, high_col = f"{stem}_min{suffix}", f"{stem}_max{suffix}"
    values: dict[tuple, list[float]] = {}
    lows: dict[tuple, list[float]] = {}
    highs: dict[tuple, list[float]] = {}
    for line, row in rows:
        where = f"{name}:{line}"
        key = row_key(row, on, where)
        values.setdefault(key, []).append(number(row[quantity], where, quantity))
        if low_col in row and row[low_col].strip():
            lows.setdefault(key, []).append(number(row[low_col], where, low_col))
        if high_col in row and row[high_col].strip():
            highs.setdefault(key, []).append(number(row[high_col], where, high_col))
    out = {}
    for key, v in values.items():
        out[key] = {"median": statistics.median(v), "min": min(v + lows.get(key, [])),
                    "max": max(v + highs.get(key, [])), "n": len(v)}
    return out


def row_key(row: dict, on: Sequence[str], where: str) -> tuple:
    key = tuple(key_text(row[c]) for c in on)
    for column, k in zip(on, key):
        if not k:
            raise UserError(f"{where}: column '{column}' is empty (a key of --on)")
    return key


def simulated_values(table: Table, name: str, on: Sequence[str], quantity: str) -> dict:
    """key -> the simulated quantity; UserError when two rows share a key."""
    header, rows = table
    check_columns(header, name, on, quantity)
    out: dict[tuple, float] = {}
    lines: dict[tuple, int] = {}
    for line, row in rows:
        where = f"{name}:{line}"
        key = row_key(row, on, where)
        if key in out:
            raise UserError(f"{where}: the same {describe(on, key)} as line {lines[key]}: the "
                            "keys do not tell the rows apart; add the column that does to --on")
        out[key] = number(row[quantity], where, quantity)
        lines[key] = line
    return out


def describe(on: Sequence[str], key: tuple) -> str:
    return ", ".join(f"{c}={k}" for c, k in zip(on, key))


def relative_error(simulated: float, measured: float) -> float:
    return (simulated - measured) / abs(measured) if measured else math.nan


def sort_key(key: tuple) -> tuple:
    """Numbers in numeric order, before text."""
    out = []
    for k in key:
        try:
            out.append((0, float(k), ""))
        except ValueError:
            out.append((1, 0.0, k))
    return tuple(out)


def join(measured: dict, simulated: dict, on: Sequence[str]) -> list[dict]:
    """One record per key of either side, in key order."""
    records = []
    for key in sorted(set(measured) | set(simulated), key=sort_key):
        m, s = measured.get(key), simulated.get(key)
        status = "both" if m and s is not None else ("measured only" if m else "simulated only")
        nan = math.nan
        records.append({
            **dict(zip(on, key)), "status": status,
            "measured": m["median"] if m else nan, "measured_min": m["min"] if m else nan,
            "measured_max": m["max"] if m else nan, "repetitions": m["n"] if m else 0,
            "simulated": nan if s is None else s,
            "rel_error": relative_error(s, m["median"]) if status == "both" else nan})
    return records


# ------------------------------------------------------------------ outputs

def error_summary(records: list[dict]) -> tuple[float, float, int]:
    """Median and max |relative error| over the keys on both sides, and their count."""
    errors = [abs(r["rel_error"]) for r in records if not math.isnan(r["rel_error"])]
    if not errors:
        return math.nan, math.nan, 0
    return statistics.median(errors), max(errors), len(errors)


def fmt(x: float) -> str:
    return "—" if math.isnan(x) else f"{x:.4g}"


def pct(x: float) -> str:
    return "—" if math.isnan(x) else f"{x * 100:+.1f} %"


def csv_text(records: list[dict], on: Sequence[str]) -> str:
    buf = io.StringIO()
    columns = [*on, "status", "measured", "measured_min", "measured_max", "repetitions",
               "simulated", "rel_error"]
    writer = csv.DictWriter(buf, fieldnames=columns, lineterminator="\n")
    writer.writeheader()
    for r in records:
        writer.writerow({c: ("" if isinstance(r[c], float) and math.isnan(r[c]) else r[c])
                         for c in columns})
    return buf.getvalue()


def markdown_text(records: list[dict], on: Sequence[str], quantity: str, names: tuple[str, str],
                  ignored: Sequence[str]) -> str:
    median, worst, count = error_summary(records)
    lines = [f"# Simulated against measured: {quantity}", "",
             f"Measured: `{names[0]}`; simulated: `{names[1]}`; keys: {', '.join(on)}.", "",
             f"**{count} keys on both sides: median |error| {pct(median).lstrip('+')}, max "
             f"|error| {pct(worst).lstrip('+')}** (relative error = (simulated - measured) / "
             "measured, of the measured median).", ""]
    header = [*on, "simulated", "measured (median [min–max])", "repetitions", "rel. error"]
    lines += ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    for r in records:
        if r["status"] != "both":
            continue
        cells = [str(r[c]) for c in on] + [
            fmt(r["simulated"]), f"{fmt(r['measured'])} [{fmt(r['measured_min'])}–"
            f"{fmt(r['measured_max'])}]", str(r["repetitions"]), pct(r["rel_error"])]
        lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    for status, title in (("measured only", "Measured but not simulated"),
                          ("simulated only", "Simulated but not measured")):
        missing = [r for r in records if r["status"] == status]
        if missing:
            lines += ["", f"{title} ({len(missing)}):", ""]
            lines += [f"- {describe(on, tuple(r[c] for c in on))}" for r in missing]
    if ignored:
        lines += ["", "Measured columns not used: " + ", ".join(f"`{c}`" for c in ignored) + "."]
    return "\n".join(lines) + "\n"


def plot(records: list[dict], on: Sequence[str], quantity: str, path: Path) -> None:
    """Measured medians with min-max bars and the simulated line against on[0], one series per
    combination of the other keys."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x_key, series_keys = on[0], list(on[1:])
    xs = sorted({r[x_key] for r in records}, key=lambda k: sort_key((k,)))
    numeric = all(sort_key((k,))[0][0] == 0 for k in xs)
    position = {k: (float(k) if numeric else i) for i, k in enumerate(xs)}
    fig, ax = plt.subplots(figsize=(7, 4.5), dpi=100)
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault(tuple(r[c] for c in series_keys), []).append(r)
    for i, (group, rs) in enumerate(sorted(groups.items(), key=lambda g: sort_key(g[0]))):
        color = f"C{i % 10}"
        label = ", ".join(f"{c}={v}" for c, v in zip(series_keys, group)) or quantity
        sim = [r for r in rs if not math.isnan(r["simulated"])]
        ax.plot([position[r[x_key]] for r in sim], [r["simulated"] for r in sim], "-",
                color=color, label=f"simulated {label}")
        meas = [r for r in rs if not math.isnan(r["measured"])]
        if meas:
            y = [r["measured"] for r in meas]
            err = [[r["measured"] - r["measured_min"] for r in meas],
                   [r["measured_max"] - r["measured"] for r in meas]]
            ax.errorbar([position[r[x_key]] for r in meas], y, yerr=err, fmt="o", color=color,
                        capsize=3, label=f"measured {label}")
    if not numeric:
        ax.set_xticks(range(len(xs)), xs)
    ax.set_xlabel(x_key)
    ax.set_ylabel(quantity)
    ax.set_title(f"{quantity}: simulated (lines) and measured (median, min–max)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, format="png")
    plt.close(fig)


def check_out_dir(out: Path, force: bool) -> None:
    """The rule of `sortlast run --out`: existing outputs are refused unless force."""
    if out.exists() and not out.is_dir():
        raise UserError(f"{out}: exists and is not a directory; choose another --out")
    for name in OUTPUT_FILES:
        p = out / name
        if p.is_dir():
            raise UserError(f"{p}: is a directory; choose another --out")
        if p.exists() and not force:
            raise UserError(f"{out}: already holds a comparison ({name}); pass --force to "
                            "overwrite it or choose another --out")


def write_outputs(out: Path, texts: dict[str, str], records: list[dict], on: Sequence[str],
                  quantity: str) -> None:
    """Every file to a temporary name first, renamed into place only when all are complete."""
    out.mkdir(parents=True, exist_ok=True)
    temps = {name: out / f".{name}.tmp-{os.getpid()}" for name in OUTPUT_FILES}
    try:
        for name, text in texts.items():
            temps[name].write_text(text, encoding="utf-8")
        plot(records, on, quantity, temps["compare.png"])
        for name in OUTPUT_FILES:
            temps[name].replace(out / name)
    finally:
        for t in temps.values():
            t.unlink(missing_ok=True)


# ------------------------------------------------------------------ the entry points

def parse_on(on: Union[str, Sequence[str]]) -> list[str]:
    keys = [k.strip() for k in on.split(",")] if isinstance(on, str) else [str(k) for k in on]
    if not keys or any(not k for k in keys):
        raise UserError(f"--on: '{on}': expected column names separated by commas")
    if len(set(keys)) != len(keys):
        raise UserError(f"--on: '{on}': a column named twice")
    return keys


def compare_records(measured: Any, simulated: Any, on: Union[str, Sequence[str]],
                    quantity: str = "frame_time_s") -> tuple[list[dict], list[str], tuple]:
    """The join as plain records, the measured columns not used, and the two sources' names."""
    keys = parse_on(on)
    (m_table, m_name), (s_table, s_name) = (as_table(measured, "measured"),
                                            as_table(simulated, "simulated"))
    m = measured_summary(m_table, m_name, keys, quantity)
    s = simulated_values(s_table, s_name, keys, quantity)
    stem, unit = split_unit(quantity)
    suffix = f"_{unit}" if unit else ""
    used = {*keys, quantity, f"{stem}_min{suffix}", f"{stem}_max{suffix}"}
    ignored = [c for c in m_table[0] if c not in used]
    return join(m, s, keys), ignored, (m_name, s_name)


def compare(measured: Any, results: Any, on: Union[str, Sequence[str]],
            quantity: str = "frame_time_s", out: Optional[Union[str, os.PathLike]] = None,
            force: bool = False):
    """Measured (a CSV path, a DataFrame or a list of dicts) joined with simulated rows (a
    results directory, its results.csv, a DataFrame or a list of dicts) on the keys `on`.
    Returns a pandas DataFrame: the keys, status, measured (median), measured_min,
    measured_max, repetitions, simulated, rel_error. With `out`, also writes compare.csv, .md
    and .png there (refused if present unless force)."""
    import pandas as pd

    records, ignored, names = compare_records(measured, results, on, quantity)
    if out is not None:
        write_report(Path(out), records, parse_on(on), quantity, names, ignored, force)
    columns = [*parse_on(on), "status", "measured", "measured_min", "measured_max",
               "repetitions", "simulated", "rel_error"]
    return pd.DataFrame.from_records(records, columns=columns)


def write_report(out: Path, records: list[dict], on: list[str], quantity: str,
                 names: tuple[str, str], ignored: list[str], force: bool) -> None:
    check_out_dir(out, force)
    try:
        import matplotlib  # noqa: F401  (before any file is written)
    except ImportError:
        raise UserError("compare.png needs matplotlib, which this Python lacks: pip install "
                        "'sortlast[tools]' (or matplotlib)") from None
    texts = {"compare.csv": csv_text(records, on),
             "compare.md": markdown_text(records, on, quantity, names, ignored)}
    write_outputs(out, texts, records, on, quantity)


def main(argv: Optional[list[str]] = None) -> int:
    ap = argparse.ArgumentParser(prog="sortlast compare",
                                 description="Simulated results against a user's measurements.")
    ap.add_argument("measured", help="CSV of measurements: the key columns and the quantity")
    ap.add_argument("results", help="results directory of `sortlast run` (its results.csv)")
    ap.add_argument("--on", required=True, help="key columns, comma-separated; the first is the "
                    "plot's x axis")
    ap.add_argument("--quantity", default="frame_time_s", help="the column compared "
                    "(default frame_time_s)")
    ap.add_argument("--out", help="output directory (default: RESULTS)")
    ap.add_argument("--force", action="store_true", help="overwrite an earlier comparison")
    args = ap.parse_args(argv)
    out = Path(args.out) if args.out else Path(args.results)
    if out.suffix == ".csv" and not args.out:
        out = out.parent
    try:
        records, ignored, names = compare_records(args.measured, args.results, args.on,
                                                  args.quantity)
        on = parse_on(args.on)
        write_report(out, records, on, args.quantity, names, ignored, args.force)
    except UserError as e:
        print(f"sortlast: error: {e}", file=sys.stderr)
        return 2
    median, worst, count = error_summary(records)
    print(f"{count} keys on both sides: median |error| {pct(median).lstrip('+')}, max |error| "
          f"{pct(worst).lstrip('+')}")
    for r in records:
        if r["status"] != "both":
            print(f"{r['status']}: {describe(on, tuple(r[c] for c in on))}")
    print(f"wrote        {out}/compare.csv, compare.md, compare.png")
    return 0


