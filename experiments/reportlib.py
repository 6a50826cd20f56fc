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


# Above this share of the machine's core time used by other processes a timing run says that
# its figures are not to be trusted (sortlast calibrate draws the same line: sim/cli/
# calibrate_command.cpp, kBusyShare).
BUSY_SHARE = 0.10


def parse_proc_stat(text: str, ticks_per_s: float) -> Optional[tuple[float, float]]:
    """(busy, total) core seconds of the machine from the text of /proc/stat's "cpu" line (busy:
    user, nice, system, irq, softirq, steal; total: busy plus idle and iowait), or None."""
    for line in text.splitlines():
        fields = line.split()
        if not fields or fields[0] != "cpu":
            continue
        v = [float(x) for x in fields[1:9]]
        if len(v) < 7 or ticks_per_s <= 0:
            return None
        v += [0.0] * (8 - len(v))
        busy = v[0] + v[1] + v[2] + v[5] + v[6] + v[7]
        return busy / ticks_per_s, (busy + v[3] + v[4]) / ticks_per_s
    return None


def machine_cpu() -> Optional[tuple[float, float]]:
    """This machine's (busy, total) core seconds so far, or None without /proc/stat."""
    try:
        text = Path("/proc/stat").read_text(encoding="ascii")
    except OSError:
        return None
    return parse_proc_stat(text, float(os.sysconf("SC_CLK_TCK")))


def own_cpu_seconds() -> float:
    """CPU seconds of this process and of the children it has waited for (the measured runs)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


# Above this ratio between the memory latency probes at a measurement's start and end, the host's
# shared caches were used differently by other tenants then, and a report says so (sortlast
# calibrate draws the same line: sim/cli/calibrate_command.cpp, kLatencyChange).
LATENCY_CHANGE = 1.5


def quiet_runs(probes: list[float | None]) -> list[bool]:
    """Which runs were measured in a quiet spell: their memory latency probe within
    LATENCY_CHANGE of the least of all (every run when no probe is known; a run without one is
    not quiet when others have one)."""
    known = [p for p in probes if p is not None]
    if not known:
        return [True] * len(probes)
    least = min(known)
    return [p is not None and p <= LATENCY_CHANGE * least for p in probes]


def memory_latency_ns(sortlast: Optional[Path]) -> Optional[float]:
    """`sortlast probe` (kernel/util/host.h, memory_latency_ns): ns per dependent load over
    8 MiB now, or None without the binary or when it fails."""
    import subprocess  # noqa: PLC0415  (only the timing tools probe)
    if sortlast is None or not Path(sortlast).exists():
        return None
    try:
        out = subprocess.run([os.fspath(sortlast), "probe"], capture_output=True, text=True,
                             timeout=60, check=True).stdout
        return float(out.split()[2])  # "memory latency X ns per dependent load ..."
    except (OSError, subprocess.SubprocessError, IndexError, ValueError):
        return None


class BusyMachine:
    """How much of the machine other processes used while the measurements ran: start() before
    them, share() after (0..1, or None when unknown); sentence() says it for a report. Given the
    sortlast binary it also probes the memory's latency at start() and at latencies(), which
    shows the contention for the shared caches by other tenants of a virtual machine that the
    machine's CPU counters do not."""

    def __init__(self, sortlast: Optional[Path] = None) -> None:
        self._machine: Optional[tuple[float, float]] = None
        self._own = 0.0
        self._sortlast = sortlast
        self._latency_start: Optional[float] = None

    def start(self) -> "BusyMachine":
        self._latency_start = memory_latency_ns(self._sortlast)
        self._machine, self._own = machine_cpu(), own_cpu_seconds()
        return self

    def latencies(self) -> tuple[Optional[float], Optional[float]]:
        """The memory latency probes (ns) at start() and now."""
        return self._latency_start, memory_latency_ns(self._sortlast)

    def share(self) -> Optional[float]:
        now = machine_cpu()
        if self._machine is None or now is None or now[1] <= self._machine[1]:
            return None
        others = now[0] - self._machine[0] - (own_cpu_seconds() - self._own)
        return min(1.0, max(0.0, others / (now[1] - self._machine[1])))

    @staticmethod
    def sentence(share: Optional[float],
                 latencies: tuple[Optional[float], Optional[float]] = (None, None)) -> str:
        if share is None:
            text = "Other processes' share of the machine during the measurements is unknown."
        else:
            text = (f"Other processes used {share * 100:.0f} % of this machine's core time "
                    "during the measurements")
            text += (": **they competed for the cores, caches and memory, so these timings are "
                     "not figures of record**; measure again on a quiet machine."
                     if share > BUSY_SHARE else ".")
        return text + BusyMachine.latency_sentence(*latencies)

    @staticmethod
    def latency_sentence(start: Optional[float], end: Optional[float]) -> str:
        """The memory latency probes for a report ("" when either is unknown)."""
        if start is None or end is None:
            return ""
        text = (f" Memory latency (`sortlast probe`: dependent loads over 8 MiB, which other "
                f"tenants' use of the shared caches slows) {start:.0f} ns at the start, "
                f"{end:.0f} ns at the end")
        if max(start, end) > LATENCY_CHANGE * min(start, end):
            return (text + ": **it changed by more than half, so the measurements ran in "
                    "different spells of the host**.")
        return text + "."
