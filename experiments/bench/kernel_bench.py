#!/usr/bin/env python3
"""Kernel benchmark of sortlast: the 256^3 head CT at 1024x768.

For every step (0.5 and 0.25 voxel) and thread count (1 and 2) it times three variants of the
default scene (experiments/scenes/default.xml with --dataset head-ct-256):
  trilinear        trilinear interpolation, shading skip on (the default kernel)
  nearest          nearest-neighbour interpolation, shading skip on
  no-shading-skip  trilinear, every segment shaded (--shading-skip off)
and, when named in --variants, trilinear with compact gradients (--gradient int16, octahedral16;
their speed against float32 is then one of the ratios) and post-classification (post: trilinear,
nearest-post: nearest, --classification post; their speed against pre-integration is then one of
the ratios)
Each run renders --frames frames with the camera turning 1 degree between them; the first frame
is a warm-up and is discarded. Runs are interleaved: each repeat visits every configuration once
(round robin, the order rotated from one repeat to the next), so machine noise hits all alike.

Reported per configuration: ms per frame (median [min-max] over all timed frames of all
repeats), M segments/s and M shaded segments/s (medians), core time per segment, peak resident
memory; then ratios measured in the same run: 2-thread speedup, shading-skip speedup, nearest
speedup (ratio of medians, with the range of the per-repeat ratios).

  python3 -m experiments.bench.kernel_bench                      # full run, Markdown to stdout
  python3 -m experiments.bench.kernel_bench --quick              # smoke test (256x192, few frames)
  python3 -m experiments.bench.kernel_bench --out report/kernel.md --out report/kernel.json

Standard library only.
"""
from __future__ import annotations

import os
import shlex
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from experiments.bench import benchlib as bl

VARIANTS = {
    # name: (interpolation, shading skip, gradient encoding, classification, normalisation)
    "trilinear": ("trilinear", "on", "float32", "preintegrated", "auto"),
    "nearest": ("nearest", "on", "float32", "preintegrated", "auto"),
    "no-shading-skip": ("trilinear", "off", "float32", "preintegrated", "auto"),
    # Compact gradients (render@gradient), not run unless named in --variants.
    "int16": ("trilinear", "on", "int16", "preintegrated", "auto"),
    "octahedral16": ("trilinear", "on", "octahedral16", "preintegrated", "auto"),
    # Post-classification (render@classification), not run unless named in --variants.
    "post": ("trilinear", "on", "float32", "post", "auto"),
    "nearest-post": ("nearest", "on", "float32", "post", "auto"),
    # The shading's cosine as a division (shading@normalisation), not run unless named.
    "exact-normalisation": ("trilinear", "on", "float32", "preintegrated", "exact"),
}
DEFAULT_VARIANTS = ("trilinear", "nearest", "no-shading-skip")


@dataclass(frozen=True)
class Config:
    step: float      # voxel units (of the smallest spacing)
    threads: int
    variant: str

    @property
    def interpolation(self) -> str:
        return VARIANTS[self.variant][0]

    @property
    def shading_skip(self) -> str:
        return VARIANTS[self.variant][1]

    @property
    def gradient(self) -> str:
        return VARIANTS[self.variant][2]

    @property
    def classification(self) -> str:
        return VARIANTS[self.variant][3]

    @property
    def normalisation(self) -> str:
        return VARIANTS[self.variant][4]

    def label(self) -> str:
        return f"step {self.step:g}, {self.threads}t, {self.variant}"

    def args(self, a) -> list[str]:
        return ["--dataset", a.dataset, "--size", a.size,
                "--step", f"{self.step:g}", "--step-unit", "voxel",
                "--threads", str(self.threads),
                "--interpolation", self.interpolation, "--shading-skip", self.shading_skip,
                "--gradient", self.gradient, "--classification", self.classification,
                "--normalisation", self.normalisation,
                "--frames", str(a.frames), "--azimuth-increment", f"{a.azimuth_increment:g}"]


def parse_list(text: str, kind):
    try:
        return [kind(x) for x in text.split(",") if x.strip()]
    except ValueError as e:
        raise SystemExit(f"kernel_bench: cannot read list '{text}': {e}")


def argument_parser():
    p = bl.render_bench_parser("sortlast kernel benchmark (256^3 head CT, 1024x768; steps x "
                               "threads x variants, interleaved)")
    p.add_argument("--repeats", type=int, default=None,
                   help="rounds over all configurations (default 3; quick: 1)")
    p.add_argument("--scene", type=Path, default=bl.DEFAULT_SCENE, help="base scene XML")
    p.add_argument("--dataset", default="head-ct-256", help="--dataset passed to sortlast")
    p.add_argument("--steps", default="0.5,0.25", help="steps in voxels, comma-separated")
    p.add_argument("--threads", default="1,2", help="thread counts, comma-separated")
    p.add_argument("--variants", default=",".join(DEFAULT_VARIANTS),
                   help="variants, comma-separated, from: " + ", ".join(VARIANTS) +
                   " (default: " + ", ".join(DEFAULT_VARIANTS) + ")")
    p.add_argument("--azimuth-increment", type=float, default=1.0,
                   help="camera turn between frames, degrees")
    p.add_argument("--warmup", type=int, default=1, help="frames discarded at the start of a run")
    p.add_argument("--quick", action="store_true",
                   help="smoke test: 256x192, 3 frames, 1 repeat (numbers are not the benchmark)")
    p.add_argument("--dry-run", action="store_true", help="print the commands and stop")
    return p


def parse_arguments(argv):
    """The arguments with their quick/full defaults, and the lists (steps, threads, variants);
    a bad value exits through argparse with its message."""
    p = argument_parser()
    a = p.parse_args(argv)
    a.repeats = a.repeats if a.repeats is not None else (1 if a.quick else 3)
    bl.apply_quick_defaults(p, a)
    if a.frames <= a.warmup:
        p.error(f"--frames must exceed --warmup ({a.warmup})")
    if a.repeats < 1:
        p.error("--repeats must be >= 1")
    steps = parse_list(a.steps, float)
    threads = parse_list(a.threads, int)
    variants = parse_list(a.variants, str)
    for v in variants:
        if v not in VARIANTS:
            p.error(f"unknown variant '{v}' (known: {', '.join(VARIANTS)})")
    return a, steps, threads, variants


def measure(a, binary, configs, runs):
    """Runs every configuration once per round (order rotated each round) into
    runs[config][round]; raises BenchError when a run misbehaves."""
    total = len(configs) * a.repeats
    done = 0
    for r in range(a.repeats):
        for c in bl.rotated(configs, r):
            done += 1
            bl.log(f"[{done}/{total}] round {r + 1}: {c.label()}")
            run = bl.run_sortlast(binary, a.scene, c.args(a))
            if len(run.frames) != a.frames:
                raise bl.BenchError(f"asked for {a.frames} frames, sortlast printed "
                                    f"{len(run.frames)}: {shlex.join(run.argv)}")
            timed = run.timed(a.warmup)
            bl.log("         " + ", ".join(f"{f.ms:.0f}" for f in timed) + " ms"
                   + (f"  (warm-up {run.frames[0].ms:.0f} ms)" if a.warmup else ""))
            runs[c].append(run)


def main(argv=None) -> int:
    a, steps, threads, variants = parse_arguments(argv)
    configs = [Config(s, t, v) for s in steps for t in threads for v in variants]
    if a.dry_run:
        for c in configs:
            print(" ".join([str(a.sortlast), "render", str(a.scene), *c.args(a)]))
        return 0
    try:
        bl.check_sortlast(a.sortlast)
    except bl.BenchError as e:
        print(f"kernel_bench: {e}", file=sys.stderr)
        return 2

    header = bl.machine_header()
    header["sortlast"] = bl.describe_binary(a.sortlast)
    binary = a.sortlast if a.no_copy else bl.snapshot_binary(a.sortlast)
    bl.probe_into(header, "start", binary)
    runs: dict[Config, list[bl.SortlastRun]] = {c: [] for c in configs}
    try:
        measure(a, binary, configs, runs)
    except bl.BenchError as e:
        print(f"kernel_bench: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("kernel_bench: interrupted; summarising what was measured", file=sys.stderr)
        if not any(runs.values()):
            return 130
    header["loadavg_end"] = [round(x, 2) for x in os.getloadavg()]
    bl.probe_into(header, "end", binary)
    if bl.describe_binary(a.sortlast) != header["sortlast"]:
        header["warning"] = (
            f"{a.sortlast} changed during the run (rebuilt?): "
            + ("numbers may mix builds" if a.no_copy else
               "this report measured the copy taken at the start (hash above)"))
        bl.log("kernel_bench: warning: " + header["warning"])

    md, csv_str, data = summarise(a, configs, runs, header, steps, threads, variants)
    print(md)
    try:
        bl.write_outputs(a.out, md, csv_str, data)
    except bl.BenchError as e:
        print(f"kernel_bench: {e}", file=sys.stderr)
        return 2
    return 0


def config_row(a, c, c_runs):
    """One configuration's Markdown row, CSV row and JSON record, from its timed frames (None
    when it has none)."""
    frames = [f for run in c_runs for f in run.timed(a.warmup)]
    if not frames:
        return None
    ms = bl.Summary.of(f.ms for f in frames)
    segs = bl.Summary.of(f.msegs_per_s for f in frames)
    shaded = bl.Summary.of(f.mshaded_per_s for f in frames)
    # core time per segment: threads x wall / segments of that frame
    ns_seg = bl.Summary.of(c.threads * 1e3 / f.msegs_per_s for f in frames if f.msegs_per_s > 0)
    seg_frame = bl.Summary.of(f.msegs_per_s * f.ms * 1e-3 for f in frames)
    shaded_frac = bl.Summary.of(f.mshaded_per_s / f.msegs_per_s for f in frames
                                if f.msegs_per_s > 0)
    cpu_wall = bl.Summary.of(x for run in c_runs for x in run.cpu_per_wall_frames(a.warmup))
    peak = max((run.peak_mib for run in c_runs if run.peak_mib is not None), default=None)
    step_mm = next((run.step_mm for run in c_runs if run.step_mm is not None), None)
    row_md = [f"{c.step:g}", str(c.threads), c.variant, ms.fmt(0), segs.fmt(0),
              bl.fmt_num(shaded.median, 0), bl.fmt_num(seg_frame.median, 1),
              bl.fmt_num(100 * shaded_frac.median, 0) + " %",
              bl.fmt_num(ns_seg.median, 2), bl.fmt_num(cpu_wall.median, 2),
              bl.fmt_num(peak, 0), str(ms.n)]
    row_csv = ["config", c.step, c.threads, c.interpolation, c.shading_skip, c.variant,
               ms.n, ms.median, ms.lo, ms.hi, segs.median, segs.lo, segs.hi,
               shaded.median, seg_frame.median, shaded_frac.median, ns_seg.median,
               cpu_wall.median, peak, step_mm, "", "", "", ""]
    record = {**asdict(c), "interpolation": c.interpolation,
              "shading_skip": c.shading_skip, "classification": c.classification,
              "step_mm": step_mm,
              "ms": asdict(ms), "msegments_per_s": asdict(segs),
              "mshaded_per_s": asdict(shaded), "msegments_per_frame": asdict(seg_frame),
              "core_ns_per_segment": asdict(ns_seg), "peak_mib": peak,
              "cpu_per_wall": asdict(cpu_wall),
              "rounds": [{"argv": run.argv, "frames": [asdict(f) for f in run.frames],
                          "counters_last_frame": run.counters,
                          "dataset": run.lines.get("dataset"),
                          "bricks": run.lines.get("bricks"),
                          "render": run.lines.get("render"),
                          "process_wall_s": run.wall_s,
                          "process_cpu_s": run.cpu_s} for run in c_runs]}
    return row_md, row_csv, record


def derived_ratios(a, runs, steps, threads, variants):
    """(kind, configuration, overall ratio, per-round Summary) of the ratios the benchmark
    reports, each from configurations measured in the same rounds."""
    def rounds_ms(c, cpu=False):
        return [[f.cpu_ms if cpu else f.ms for f in run.timed(a.warmup)] for run in runs[c]]

    def has_cpu(c):
        return all(f.cpu_ms is not None for run in runs[c] for f in run.timed(a.warmup))

    ratio_rows = []

    # A speed ratio of one-thread runs again in CPU time: on a shared machine a run that loses
    # its core for a while has its wall time grow but not its CPU time.
    def add_ratio(kind, what, slow: Config, fast: Config):
        if slow in runs and fast in runs and runs[slow] and runs[fast]:
            overall, per_round = bl.ratio_summary(rounds_ms(slow), rounds_ms(fast))
            ratio_rows.append((kind, what, overall, per_round))
            if slow.threads == fast.threads == 1 and has_cpu(slow) and has_cpu(fast):
                overall, per_round = bl.ratio_summary(rounds_ms(slow, True),
                                                      rounds_ms(fast, True))
                ratio_rows.append((kind + " (CPU time)", what, overall, per_round))

    if 1 in threads and 2 in threads:
        for s in steps:
            for v in variants:
                add_ratio("2-thread speedup", f"step {s:g}, {v}", Config(s, 1, v), Config(s, 2, v))
    if "no-shading-skip" in variants and "trilinear" in variants:
        for s in steps:
            for t in threads:
                add_ratio("shading-skip speedup", f"step {s:g}, {t}t",
                          Config(s, t, "no-shading-skip"), Config(s, t, "trilinear"))
    if "nearest" in variants and "trilinear" in variants:
        for s in steps:
            for t in threads:
                add_ratio("nearest speedup", f"step {s:g}, {t}t",
                          Config(s, t, "trilinear"), Config(s, t, "nearest"))
    for g in ("int16", "octahedral16"):  # > 1: the compact encoding renders faster
        if g in variants and "trilinear" in variants:
            for s in steps:
                for t in threads:
                    add_ratio(f"{g} speed vs float32", f"step {s:g}, {t}t",
                              Config(s, t, "trilinear"), Config(s, t, g))
    for pre, post in (("trilinear", "post"), ("nearest", "nearest-post")):
        if pre in variants and post in variants:  # > 1: post-classification renders faster
            for s in steps:
                for t in threads:
                    add_ratio("post speed vs pre-integrated", f"step {s:g}, {t}t, {pre}",
                              Config(s, t, pre), Config(s, t, post))
    if len(steps) >= 2 and "trilinear" in variants:
        s0, s1 = steps[0], steps[1]
        for t in threads:
            add_ratio(f"cost of step {s1:g} vs {s0:g}", f"{t}t, trilinear",
                      Config(s1, t, "trilinear"), Config(s0, t, "trilinear"))
    return ratio_rows


def summary_header(a, configs, runs, header):
    """The report's opening lines: when, where, what was run."""
    first_run = next((runs[c][0] for c in configs if runs[c]), None)
    lines = ["# sortlast kernel benchmark", ""]
    lines.append(f"- {header['date']}; git {header['git']}; {header['host_cpus']} CPUs "
                 f"({header['cpu']}); load average {header['loadavg_start'][0]} at start, "
                 f"{header.get('loadavg_end', ['?'])[0]} at end{bl.latency_words(header)}")
    if first_run:
        lines.append(f"- dataset: {first_run.lines.get('dataset', '?')}")
        lines.append(f"- bricks: {first_run.lines.get('bricks', '?')}")
    lines.append(f"- image {a.size}; {a.frames} frames per run ({a.warmup} warm-up discarded), "
                 f"camera turning {a.azimuth_increment:g}° per frame; {a.repeats} interleaved "
                 f"round(s) over {len(configs)} configurations (order rotated each round)")
    sb = header["sortlast"]
    lines.append(f"- sortlast binary: {sb.get('path')} ({sb.get('bytes')} bytes, built "
                 f"{sb.get('mtime')}, sha256 {sb.get('sha256_16')}…)")
    lines.append(f"- command: `{header['command']}`")
    if header.get("warning"):
        lines.append(f"- **warning: {header['warning']}**")
    if a.quick:
        lines.append("- **--quick: a smoke test at a small image size, not the benchmark**")
    return lines


def summary_markdown(lines, rows_md, ratio_rows):
    """The report: the header lines, the configurations' table, the ratios' table."""
    lines = lines + [""]
    lines.append(bl.markdown_table(
        ["step (voxel)", "threads", "variant", "ms/frame median [min–max]",
         "M segments/s median [min–max]", "M shaded seg/s", "M segments/frame", "shaded",
         "core ns/segment", "CPU/wall", "peak MiB", "frames"],
        rows_md, ["r", "r", "l", "r", "r", "r", "r", "r", "r", "r", "r", "r"]))
    if ratio_rows:
        lines.append("")
        lines.append("Ratios of median ms per frame (> 1: the second configuration is faster; "
                     "\"CPU time\": of the frames' CPU ms, one-thread runs); in brackets the "
                     "range of the per-round ratios.")
        lines.append("")
        lines.append(bl.markdown_table(
            ["ratio", "configuration", "ratio of medians", "per-round range"],
            [[k, w, f"{o:.2f}×", f"[{pr.lo:.2f}–{pr.hi:.2f}]" if pr.n else "–"]
             for k, w, o, pr in ratio_rows], ["l", "l", "r", "r"]))
    return "\n".join(lines)


CSV_HEADER = ["kind", "step_voxel", "threads", "interpolation", "shading_skip", "variant",
              "frames", "ms_median", "ms_min", "ms_max", "msegs_median", "msegs_min",
              "msegs_max", "mshaded_median", "msegs_per_frame", "shaded_fraction",
              "core_ns_per_segment", "cpu_per_wall", "peak_mib", "step_mm",
              "ratio_name", "ratio", "ratio_round_min", "ratio_round_max"]


def summarise(a, configs, runs, header, steps, threads, variants):
    """The benchmark's Markdown report, CSV text and JSON data."""
    rows = [r for r in (config_row(a, c, runs[c]) for c in configs) if r is not None]
    rows_md = [r[0] for r in rows]
    rows_csv = [r[1] for r in rows]
    ratio_rows = derived_ratios(a, runs, steps, threads, variants)
    md = summary_markdown(summary_header(a, configs, runs, header), rows_md, ratio_rows)
    for k, w, o, pr in ratio_rows:
        rows_csv.append(["ratio", "", "", "", "", w] + [""] * 14 + [k, o, pr.lo, pr.hi])
    data = {"benchmark": "kernel", "header": header,
            "settings": {"frames": a.frames, "warmup": a.warmup, "repeats": a.repeats,
                         "size": a.size, "dataset": a.dataset, "scene": str(a.scene),
                         "azimuth_increment": a.azimuth_increment, "quick": a.quick},
            "configs": [r[2] for r in rows],
            "ratios": [{"ratio": k, "configuration": w, "value": o, "per_round": asdict(pr)}
                       for k, w, o, pr in ratio_rows]}
    return md, bl.csv_text(CSV_HEADER, rows_csv), data

if __name__ == "__main__":
    sys.exit(main())
