"""Shared helpers of the sortlast benchmarks (stdlib only).

Runs `sortlast render`, parses what it prints, and summarises timings (median and range) into
Markdown, CSV and JSON. Used by kernel_bench.py and peer_vtk.py, which live beside this file.
"""
from __future__ import annotations

import argparse
import csv
import io
import json
import os
import platform
import re
import shlex
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

# The repository root: experiments/bench/ is two levels below it.
REPO = Path(__file__).resolve().parents[2]
DEFAULT_SORTLAST = REPO / "build" / "sortlast"
DEFAULT_SCENE = REPO / "experiments" / "scenes" / "default.xml"

_NUM = r"[-+]?(?:\d+\.?\d*(?:[eE][-+]?\d+)?|inf|nan)"
_FRAME_RE = re.compile(
    rf"^frame\s+(\d+)\s+({_NUM}) ms,\s+({_NUM}) M segments/s,\s+({_NUM}) M shaded segments/s"
    rf"(?:,\s+cpu\s+({_NUM}) ms)?(?:,\s+(\d+) thread\(s\))?")
_PEAK_RE = re.compile(rf"^peak memory\s+({_NUM}) MiB")
_STEP_RE = re.compile(rf"^render\s+step\s+({_NUM}) mm")


class BenchError(RuntimeError):
    """A run failed or printed something these scripts cannot read."""


@dataclass
class Frame:
    index: int
    ms: float
    msegs_per_s: float
    mshaded_per_s: float
    cpu_ms: float | None = None  # CPU time of the process during the frame, where printed
    threads: int | None = None  # its render threads, where printed

    @property
    def cpu_per_wall(self) -> float:
        return self.cpu_ms / self.ms if self.cpu_ms is not None and self.ms > 0 else float("nan")


@dataclass
class SortlastRun:
    """What one `sortlast render` invocation printed, parsed."""
    argv: list[str]
    frames: list[Frame]
    counters: dict[str, float]
    peak_mib: float | None
    step_mm: float | None
    lines: dict[str, str]  # first line of each kind (dataset, bricks, render), for the record
    wall_s: float
    cpu_s: float = float("nan")  # user + system CPU time of the whole process

    @property
    def cpu_per_wall(self) -> float:
        """Process CPU time / process wall time (includes loading and brick building)."""
        return self.cpu_s / self.wall_s if self.wall_s > 0 else float("nan")

    def timed(self, warmup: int = 1) -> list[Frame]:
        """The frames after the warm-up ones."""
        return self.frames[warmup:]

    def timed_at(self, threads: int, warmup: int = 1) -> list[Frame]:
        """The frames rendered on `threads` threads (`--threads 1,2`) after the first `warmup`
        of them."""
        return [f for f in self.frames if f.threads == threads][warmup:]

    def cpu_per_wall_frames(self, warmup: int = 1) -> list[float]:
        """CPU/wall of each timed frame where sortlast prints 'cpu X ms', else the process's."""
        timed = self.timed(warmup)
        if timed and all(f.cpu_ms is not None for f in timed):
            return [f.cpu_per_wall for f in timed]
        return [self.cpu_per_wall]


def parse_counters(text: str) -> dict[str, float]:
    """'bricks 12, footprint pixels 3, ...' -> {'bricks': 12, 'footprint pixels': 3, ...}."""
    out: dict[str, float] = {}
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        name, _, value = item.rpartition(" ")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            out[item] = float("nan")
    return out


def parse_sortlast_output(stdout: str, argv: list[str], wall_s: float) -> SortlastRun:
    frames: list[Frame] = []
    counters: dict[str, float] = {}
    peak = step = None
    lines: dict[str, str] = {}
    for raw in stdout.splitlines():
        line = raw.rstrip()
        m = _FRAME_RE.match(line)
        if m:
            frames.append(Frame(int(m[1]), float(m[2]), float(m[3]), float(m[4]),
                                float(m[5]) if m[5] is not None else None,
                                int(m[6]) if m[6] is not None else None))
            continue
        m = _PEAK_RE.match(line)
        if m:
            peak = float(m[1])
            continue
        if line.startswith("counters"):
            counters = parse_counters(line[len("counters"):])
            continue
        m = _STEP_RE.match(line)
        if m:
            step = float(m[1])
        key = line.split(" ", 1)[0]
        if key in ("dataset", "bricks", "render") and key not in lines:
            lines[key] = " ".join(line.split()[1:])
    if not frames:
        raise BenchError("sortlast printed no 'frame' line:\n  " + shlex.join(argv) + "\n" + stdout)
    return SortlastRun(argv, frames, counters, peak, step, lines, wall_s)


def run_sortlast(sortlast: Path, scene: Path, args: list[str], *, log=None) -> SortlastRun:
    """Runs `sortlast render SCENE args...`; raises BenchError (with its stderr) on failure."""
    argv = [str(sortlast), "render", str(scene), *args]
    if log:
        log("  $ " + shlex.join(argv))
    import resource
    r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    # Through a shell that forks sortlast (not exec): on Linux a process's peak RSS
    # (ru_maxrss, which sortlast prints as 'peak memory') starts from the RSS of the process
    # that exec'ed it, so sortlast spawned straight from this (possibly large, e.g. VTK-laden)
    # Python process would report Python's RSS as its own peak. '; exit $?' keeps the shell from
    # exec'ing its last command.
    wrapped = ["/bin/sh", "-c", '"$@"; exit $?', "sh", *argv]
    proc = subprocess.run(wrapped, capture_output=True, text=True, cwd=REPO)
    wall = time.perf_counter() - t0
    r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
    if proc.returncode != 0:
        raise BenchError(f"sortlast exited with {proc.returncode}:\n  {shlex.join(argv)}\n"
                         f"{proc.stderr.strip()}\n{proc.stdout.strip()}")
    run = parse_sortlast_output(proc.stdout, argv, wall)
    run.cpu_s = cpu
    return run


def run_experiment_rows(sortlast: Path, xml: Path, out: Path,
                        args: list[str]) -> tuple[list[dict], float]:
    """Runs `sortlast run XML --out OUT args...`: its results.json rows and the wall seconds;
    raises BenchError (with its stderr and stdout) on failure."""
    argv = [str(sortlast), "run", str(xml), "--out", str(out), *args]
    log("  $ " + " ".join(argv))
    t0 = time.perf_counter()
    proc = subprocess.run(argv, capture_output=True, text=True, cwd=REPO)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise BenchError(f"sortlast run exited with {proc.returncode}:\n"
                         f"{proc.stderr.strip()}\n{proc.stdout.strip()}")
    return json.loads((out / "results.json").read_text())["rows"], wall


def describe_binary(path: Path) -> dict:
    """Size, modification time and a hash of the binary: shows whether it was rebuilt mid-run."""
    import hashlib
    try:
        st = path.stat()
        digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    except OSError as e:
        return {"path": str(path), "error": str(e)}
    return {"path": str(path), "bytes": st.st_size,
            "mtime": time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(st.st_mtime)),
            "sha256_16": digest}


def snapshot_binary(path: Path) -> Path:
    """A private copy of the binary (removed at exit): a rebuild by someone else during a long
    run then cannot mix two builds in one table. The binary's dependencies are system
    libraries, so the copy runs the same; it runs with the repository as working directory."""
    import atexit
    import shutil
    import tempfile
    d = Path(tempfile.mkdtemp(prefix="sortlast-bench-"))
    atexit.register(shutil.rmtree, d, True)
    copy = d / path.name
    shutil.copy2(path, copy)
    return copy


def check_sortlast(sortlast: Path) -> None:
    """Fails early, with a hint, when the binary is missing."""
    if not sortlast.exists():
        raise BenchError(f"{sortlast} does not exist: build it first (bash bootstrap.sh build)")
    if not os.access(sortlast, os.X_OK):
        raise BenchError(f"{sortlast} is not executable")


# ---------------------------------------------------------------- statistics and formatting

@dataclass
class Summary:
    n: int
    median: float
    lo: float
    hi: float

    @staticmethod
    def of(values) -> "Summary":
        v = [float(x) for x in values]
        if not v:
            return Summary(0, float("nan"), float("nan"), float("nan"))
        return Summary(len(v), statistics.median(v), min(v), max(v))

    def fmt(self, digits: int = 0, unit: str = "") -> str:
        if self.n == 0:
            return "–"
        f = f"{{:.{digits}f}}"
        return f"{f.format(self.median)}{unit} [{f.format(self.lo)}–{f.format(self.hi)}]"


def fmt_num(x: float | None, digits: int = 1) -> str:
    if x is None or x != x:
        return "–"
    return f"{x:.{digits}f}"


def ratio_summary(num_rounds: list[list[float]], den_rounds: list[list[float]]) -> tuple[float, Summary]:
    """Ratio of the pooled medians, and the range of the per-round ratios of medians.

    num_rounds[r] / den_rounds[r] are the timed values of round r for the two configurations; a
    round's ratio compares runs made close together in time, so its spread shows the noise.
    """
    pooled_num = [x for r in num_rounds for x in r]
    pooled_den = [x for r in den_rounds for x in r]
    if not pooled_num or not pooled_den:
        return float("nan"), Summary.of([])
    overall = statistics.median(pooled_num) / statistics.median(pooled_den)
    per_round = [statistics.median(a) / statistics.median(b)
                 for a, b in zip(num_rounds, den_rounds) if a and b]
    return overall, Summary.of(per_round)


def markdown_table(header: list[str], rows: list[list[str]], align: list[str] | None = None) -> str:
    align = align or ["l"] + ["r"] * (len(header) - 1)
    sep = ["---:" if a == "r" else ":---:" if a == "c" else "---" for a in align]
    out = ["| " + " | ".join(header) + " |", "|" + "|".join(sep) + "|"]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)


def csv_text(header: list[str], rows: list[list]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for row in rows:
        w.writerow([float(f"{x:.6g}") if isinstance(x, float) else x for x in row])
    return buf.getvalue()


def git_revision() -> str:
    """'abc1234' or 'abc1234+dirty' (read only: git rev-parse / status)."""
    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                             text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return (rev or "unknown") + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_header() -> dict:
    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    return {
        "date": time.strftime("%Y-%m-%d %H:%M:%S %z"),
        "host_cpus": os.cpu_count(),
        "cpu": cpu_model(),
        "loadavg_start": [round(x, 2) for x in load],
        "git": git_revision(),
        "python": platform.python_version(),
        "command": shlex.join([Path(sys.executable).name, *sys.argv]),
    }


def probe_into(header: dict, when: str, sortlast: Path) -> None:
    """header["memory_latency_ns_<when>"]: `sortlast probe` now, the memory's latency that other
    tenants' use of the shared caches slows (experiments/bench/README.md, "Caveats"); None
    when the binary cannot run it."""
    from experiments.reportlib import memory_latency_ns  # noqa: PLC0415
    header[f"memory_latency_ns_{when}"] = memory_latency_ns(sortlast)


def latency_words(header: dict) -> str:
    """The probes of probe_into for a report's first line, or '' when either is unknown."""
    start, end = header.get("memory_latency_ns_start"), header.get("memory_latency_ns_end")
    if start is None or end is None:
        return ""
    return f"; memory latency (`sortlast probe`) {start:.0f} ns at start, {end:.0f} ns at end"


def check_out_paths(paths: list[str]) -> str | None:
    """An error message for the first --out path with an unknown suffix, else None."""
    for p in paths:
        if Path(p).suffix.lower() not in (".md", ".csv", ".json"):
            return f"--out {p}: unknown suffix (use .md, .csv or .json)"
    return None


def render_bench_parser(description: str) -> argparse.ArgumentParser:
    """The parser of a benchmark of timed `sortlast render` runs (kernel_bench, peer_vtk), with
    the options they share; apply_quick_defaults completes them once parsed."""
    p = argparse.ArgumentParser(description=description,
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--frames", type=int, default=None,
                   help="frames per run, the first discarded as warm-up (default 6; quick: 3)")
    p.add_argument("--size", default=None, help="image size (default 1024x768; quick: 256x192)")
    p.add_argument("--sortlast", type=Path, default=DEFAULT_SORTLAST, help="sortlast binary")
    p.add_argument("--no-copy", action="store_true",
                   help="run --sortlast in place instead of a private copy made at the start")
    p.add_argument("--out", action="append", default=[],
                   help="also write FILE.md, FILE.csv or FILE.json (repeatable)")
    return p


def apply_quick_defaults(parser, args) -> None:
    """--frames and --size where not given, by --quick (a smoke test) or not; then --out checked
    (parser.error, exit 2)."""
    args.frames = args.frames if args.frames is not None else (3 if args.quick else 6)
    args.size = args.size or ("256x192" if args.quick else "1024x768")
    check_out_option(parser, args)


def check_out_option(parser, args) -> None:
    """Ends through parser.error (exit 2) if one of args.out has an unknown suffix."""
    bad = check_out_paths(args.out)
    if bad:
        parser.error(bad)


def write_outputs(paths: list[str], markdown: str, csv_str: str, data: dict) -> None:
    for p in paths:
        path = Path(p)
        path.parent.mkdir(parents=True, exist_ok=True)
        suffix = path.suffix.lower()
        if suffix == ".md":
            path.write_text(markdown + "\n")
        elif suffix == ".csv":
            path.write_text(csv_str)
        elif suffix == ".json":
            path.write_text(json.dumps(data, indent=1) + "\n")
        else:
            raise BenchError(f"--out {p}: unknown suffix (use .md, .csv or .json)")
        print(f"wrote {path}", file=sys.stderr)


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def parse_size(text: str, option: str, minimum: int = 1) -> tuple[int, int]:
    """'WxH' as (W, H), each at least `minimum`; ValueError naming `option` otherwise."""
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise ValueError(f"{option} {text}: expected WIDTHxHEIGHT") from None
    if w < minimum or h < minimum:
        raise ValueError(f"{option} {text}: at least {minimum}x{minimum} pixels")
    return w, h


def rotated(items: list, k: int) -> list:
    """items rotated left by k: round r starts with another configuration."""
    if not items:
        return items
    k %= len(items)
    return items[k:] + items[:k]
