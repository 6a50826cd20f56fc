#!/usr/bin/env python3
"""Runs an experiment's sweep from Python with a progress bar.

    .venv/bin/python -m experiments.sweep experiments/default.xml
    .venv/bin/python -m experiments.sweep experiments/table2-head.xml --set image@width=512 \\
        --set image@height=384 --jobs 2 --out out/table2
    .venv/bin/python -m experiments.sweep experiments/table2-head.xml --out out/table2 --resume

Built on sortlast.run_experiment: every configuration is simulated in its own forked process
(SimGrid runs one engine per process), --jobs at once, and a journal in the output directory
lets an interrupted sweep (Ctrl-C, a killed machine) continue with --resume without redoing
what finished. Results: results.csv, results.json and results.md in --out (default
out/NAME-TIMESTAMP, so an earlier result is never overwritten); plot them with
experiments/plotting.py.
"""

from __future__ import annotations

import argparse
import datetime
import os
import shlex
import sys
import time
from pathlib import Path
from typing import Callable, Optional

from experiments.build_tree import import_sortlast

ROOT = Path(__file__).resolve().parents[1]
sortlast = import_sortlast(ROOT / "build")


def default_out(experiment: Path) -> Path:
    stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
    return Path("out") / f"{experiment.stem}-{stamp}"


def parse_set(text: str) -> str:
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got '{text}'")
    return text


def resume_command(argv: list[str], out: Path) -> str:
    """This command line with --out OUT --resume (and without --force): what continues it."""
    kept, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg == "--out":
            skip = True
        elif not (arg.startswith("--out=") or arg in ("--resume", "--force")):
            kept.append(arg)
    return shlex.join([sys.argv[0], *kept, "--out", str(out), "--resume"])


def describe_row(row: dict) -> str:
    return (f"{row['nodes']} x {row['cores_per_node']} processors, compression "
            f"{row['compression']}, occlusion {row['occlusion']}: {row['frame_time_s']:.4g} s")


def progress_reporter(total: int, stream=sys.stderr) -> tuple[Callable[[dict], None], Callable[[], None]]:
    """A progress callback and a function that closes its display: a tqdm bar when tqdm is
    installed, one line per configuration otherwise. Both show configurations done, elapsed
    host time and the estimate of the time left (from this run's pace; resumed configurations
    do not count towards it)."""
    try:
        from tqdm import tqdm
    except ImportError:
        tqdm = None
    if tqdm is not None:
        bar = tqdm(total=total, unit="config", file=stream, dynamic_ncols=True,
                   bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} [{elapsed}{postfix}]")

        def report(p: dict) -> None:
            left = p["remaining_s"]
            bar.set_postfix_str("from journal" if p["from_journal"] else
                                (f"about {left:.0f} s left" if left is not None else ""),
                                refresh=False)
            bar.update(1)

        return report, bar.close

    start = time.monotonic()

    def report_line(p: dict) -> None:
        if p["from_journal"]:
            tail = "finished before, from the journal"
        else:
            left = p["remaining_s"]
            tail = f"elapsed {time.monotonic() - start:.0f} s" + (
                f", about {left:.0f} s left" if left is not None else "")
        print(f"[{p['done']}/{p['total']}] {describe_row(p['row'])}; {tail}", file=stream,
              flush=True)

    return report_line, lambda: None


def main(argv: Optional[list[str]] = None) -> int:
    parser = argparse.ArgumentParser(
        description="Simulate an experiment's sweep (one process per configuration, resumable) "
                    "with a progress bar.")
    parser.add_argument("experiment", type=Path, help="experiment XML file (experiments/README.md)")
    parser.add_argument("--set", dest="sets", action="append", default=[], type=parse_set,
                        metavar="KEY=VALUE",
                        help="override element@attribute=value, repeatable (as sortlast run --set)")
    parser.add_argument("--out", type=Path,
                        help="results directory (default out/NAME-TIMESTAMP; needed with --resume)")
    parser.add_argument("--jobs", "-j", type=int, default=os.cpu_count() or 1,
                        help="configurations simulated at once (default: the host's cores, %(default)s)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the interrupted sweep whose journal is in --out")
    parser.add_argument("--images", action="store_true",
                        help="write each configuration's final frame to --out/images (EXR, PNG)")
    parser.add_argument("--force", action="store_true", help="overwrite results already in --out")
    parser.add_argument("--cfg", action="append", default=[], metavar="OPTION",
                        help="SimGrid option, e.g. network/TCP-gamma:0, repeatable")
    argv = sys.argv[1:] if argv is None else argv
    args = parser.parse_args(argv)
    if args.resume and args.out is None:
        parser.error("--resume needs --out: the directory of the interrupted sweep")
    out = args.out if args.out is not None else default_out(args.experiment)

    try:
        experiment = sortlast.load_experiment(str(args.experiment), args.sets)
    except sortlast.UserError as e:
        print(f"sweep: error: {e}", file=sys.stderr)
        return 2
    print(f"sweep: {experiment.name}: {len(experiment)} configuration(s), {args.jobs} at once, "
          f"results in {out}", file=sys.stderr)
    report, close = progress_reporter(len(experiment))
    start = time.monotonic()
    try:
        rows = sortlast.run_experiment(
            experiment, out=out, jobs=args.jobs, resume=args.resume, images=args.images,
            force=args.force, progress=report, engine_args=[f"--cfg={c}" for c in args.cfg])
    except KeyboardInterrupt:
        close()
        print(f"\nsweep: interrupted; continue with: {resume_command(argv, out)}", file=sys.stderr)
        return 130
    except sortlast.UserError as e:
        close()
        print(f"sweep: error: {e}", file=sys.stderr)
        return 2
    close()
    for row in rows:
        print(f"  {describe_row(row)}, speedup {row['speedup']:.3g}")
    print(f"sweep: {len(rows)} configuration(s) in {time.monotonic() - start:.1f} s; wrote "
          f"{out}/results.csv, results.json, results.md")
    return 0


if __name__ == "__main__":
    sys.exit(main())
