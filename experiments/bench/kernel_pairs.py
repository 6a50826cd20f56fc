#!/usr/bin/env python3
"""Kernel variants against a baseline, timed as pairs of frames in one process.

kernel_bench.py interleaves whole runs (one `sortlast render` process per configuration and
round); on a host whose shared caches are contended by other tenants, frame times change by
tens of percent from one second to the next, and a ratio of runs seconds apart carries that
noise. This tool renders the same view with the baseline and with each variant back to back in
one process (sortlast.Renderer: bricks and tables built once per variant), so the two frames of
a pair see the same spell, and reports per variant the median over the pairs of
baseline ms / variant ms (> 1: the variant is faster).

The frame rendered second finds some of the first one's data still cached, so the order
alternates from pair to pair, and the medians of the two orders are reported apart: their
spread is the order's effect. Where a renderer's bricks land in memory matters too (one built
later, on a heap that earlier builds cut up, runs slower), so the rounds are split into blocks,
each of which frees the renderers and builds them anew, in an order rotated by one from block
to block. A control variant, the baseline itself on its own bricks, measures the method: its
median should be 1.00. A variant whose bricks are the baseline's (the same gradient encoding
and classification: nearest, no-shading-skip against trilinear) renders on the baseline's very
bricks (sortlast.Renderer(bricks_of=...); --bricks own builds its own), so that where the data
lies in memory is the same for both frames of its pairs; only the renderers that own bricks take
part in the rotation.

  python3 -m experiments.bench.kernel_pairs             # nearest, int16, post vs trilinear
  python3 -m experiments.bench.kernel_pairs --variants nearest --pairs 60 --size 512x384
  python3 -m experiments.bench.kernel_pairs --quick     # smoke test
  python3 -m experiments.bench.kernel_pairs --out report/pairs.md --out report/pairs.json

Variants are kernel_bench.py's (VARIANTS). Needs the built Python module (build/python on
PYTHONPATH, or the installed wheel).
"""
from __future__ import annotations

import argparse
import gc
import json
import os
import statistics
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from experiments.bench import benchlib as bl
from experiments.bench.kernel_bench import VARIANTS

CONTROL = "control"  # the baseline again, on its own bricks


@dataclass
class Pairs:
    """The pairs of one variant against the baseline: frame times in seconds, and which of the
    two was rendered first in each pair."""
    variant: str
    baseline_s: list[float] = field(default_factory=list)
    variant_s: list[float] = field(default_factory=list)
    baseline_first: list[bool] = field(default_factory=list)

    def add(self, baseline_s: float, variant_s: float, baseline_first: bool) -> None:
        if not (baseline_s > 0 and variant_s > 0):
            raise bl.BenchError(f"{self.variant}: a frame time that is not positive "
                                f"({baseline_s}, {variant_s})")
        self.baseline_s.append(baseline_s)
        self.variant_s.append(variant_s)
        self.baseline_first.append(baseline_first)

    def ratios(self, baseline_first: bool | None = None) -> list[float]:
        """baseline / variant per pair (> 1: the variant is faster), of one order or both."""
        return [b / v for b, v, f in zip(self.baseline_s, self.variant_s, self.baseline_first)
                if baseline_first is None or f == baseline_first]

    def summary(self) -> dict:
        both = self.ratios()
        if not both:
            raise bl.BenchError(f"{self.variant}: no pairs")
        first, second = self.ratios(True), self.ratios(False)
        return {
            "variant": self.variant,
            "pairs": len(both),
            "speed": statistics.median(both),
            "speed_min": min(both),
            "speed_max": max(both),
            "speed_baseline_first": statistics.median(first) if first else None,
            "speed_variant_first": statistics.median(second) if second else None,
            "baseline_ms": 1e3 * statistics.median(self.baseline_s),
            "variant_ms": 1e3 * statistics.median(self.variant_s),
        }


def shares_bricks(a, variant: str) -> bool:
    """Whether `variant` renders on the baseline's bricks: --bricks shared and the same gradient
    encoding and classification (what the bricks depend on besides the scene; the step and the
    interpolation do not matter). The control never does: it measures the bricks' placement."""
    if a.bricks != "shared" or variant == CONTROL:
        return False
    _, _, gradient, classification, _ = VARIANTS[variant]
    _, _, base_gradient, base_classification, _ = VARIANTS[a.baseline]
    return (gradient, classification) == (base_gradient, base_classification)


def renderer_options(a, variant: str) -> dict:
    """sortlast.Renderer keywords of a variant (the baseline's for CONTROL)."""
    name = a.baseline if variant == CONTROL else variant
    interpolation, shading_skip, gradient, classification, normalisation = VARIANTS[name]
    width, height = bl.parse_size(a.size, "--size")
    return dict(size=(width, height), step=a.step, step_unit="voxel", threads=a.threads,
                interpolation=interpolation, shading_skip=shading_skip == "on",
                gradient=gradient, classification=classification, normalisation=normalisation)


def timed(renderer) -> float:
    _, counters = renderer.render()
    return float(counters["render_s"])


BASELINE = "baseline"  # the key of the baseline's renderer among the built ones


def build_orders(names: list[str], blocks: int) -> list[list[str]]:
    """The order in which each block builds its renderers: `names` rotated by one per block, so
    that over len(names) blocks every renderer is built once in every position. (A renderer
    built later on a heap that earlier ones cut up runs slower: 1-2.5 % a position at 2 threads
    on this host, experiments/bench/README.md.)"""
    return [bl.rotated(names, b) for b in range(blocks)]


def block_rounds(pairs: int, blocks: int) -> list[int]:
    """Rounds of each block: `pairs` split as evenly as possible, earlier blocks taking the rest."""
    return [pairs // blocks + (1 if b < pairs % blocks else 0) for b in range(blocks)]


def measure(a, sortlast, progress=print) -> tuple[list[Pairs], dict, list[list[str]]]:
    """a.blocks blocks; each builds the baseline's, the control's and every variant's renderer
    on one volume in its build order (build_orders; the previous block's are freed first),
    renders each once to warm it, then runs its share of a.pairs rounds; in each round every
    variant (the control first) is paired with the baseline, the order within the pair
    alternating from round to round. Variants that share the baseline's bricks (shares_bricks)
    are built after the others, on them. Returns the pairs, the first block's counters (one
    frame per renderer) and the build orders of the renderers that own bricks."""
    volume = sortlast.open_dataset(a.dataset)
    names = [CONTROL, *a.variants]
    sharing = [n for n in names if shares_bricks(a, n)]
    orders = build_orders([BASELINE, *(n for n in names if n not in sharing)], a.blocks)
    pairs = {n: Pairs(n) for n in names}
    counters: dict = {}
    round_index = 0
    for order, rounds in zip(orders, block_rounds(a.pairs, a.blocks)):
        renderers: dict = {}
        gc.collect()  # the previous block's renderers and their bricks
        for n in order:
            variant = a.baseline if n == BASELINE else n
            renderers[n] = sortlast.Renderer(str(a.scene), volume=volume,
                                             **renderer_options(a, variant))
        for n in sharing:  # tables of their own, the baseline's bricks
            renderers[n] = sortlast.Renderer(str(a.scene), volume=volume,
                                             bricks_of=renderers[BASELINE],
                                             **renderer_options(a, n))
        for n in [*order, *sharing]:
            c = renderers[n].render()[1]
            counters.setdefault(a.baseline if n == BASELINE else n, c)
        baseline = renderers[BASELINE]
        for _ in range(rounds):
            baseline_first = round_index % 2 == 0
            for n in names:
                if baseline_first:
                    b = timed(baseline)
                    v = timed(renderers[n])
                else:
                    v = timed(renderers[n])
                    b = timed(baseline)
                pairs[n].add(b, v, baseline_first)
            round_index += 1
            progress(f"[{round_index}/{a.pairs}] " + ", ".join(
                f"{n} {pairs[n].ratios()[-1]:.3f}" for n in names))
        del baseline, renderers
    return [pairs[n] for n in names], counters, orders


def markdown(a, summaries: list[dict], header: list[str]) -> str:
    lines = ["# sortlast kernel variants, paired frames", "", *header, "",
             f"Speed = baseline ({a.baseline}) ms / variant ms per pair (> 1: the variant is "
             "faster); median [min–max] over the pairs, and the medians of the pairs in each "
             f"order. `{CONTROL}` is the baseline against itself: the method's floor.", "",
             "| variant | bricks | pairs | baseline ms | variant ms | speed | range | "
             "baseline first | variant first |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]
    for s in summaries:
        lines.append(f"| {s['variant']} | {s['bricks']} | {s['pairs']} | {s['baseline_ms']:.1f} | "
                     f"{s['variant_ms']:.1f} | **{s['speed']:.3f}×** | "
                     f"{s['speed_min']:.2f}–{s['speed_max']:.2f} | "
                     f"{s['speed_baseline_first']:.3f} | {s['speed_variant_first']:.3f} |")
    return "\n".join(lines)


def argument_parser():
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--scene", type=Path, default=bl.DEFAULT_SCENE, help="base scene XML")
    p.add_argument("--dataset", default="head-ct-256", help="dataset name, generator or file")
    p.add_argument("--baseline", default="trilinear", choices=sorted(VARIANTS))
    p.add_argument("--variants", default="nearest,int16,post",
                   help="variants, comma-separated, from: " + ", ".join(VARIANTS))
    p.add_argument("--pairs", type=int, default=None, help="rounds of pairs (default 30; quick: 2)")
    p.add_argument("--blocks", type=int, default=None,
                   help="blocks, each building every renderer anew in a rotated order (default: "
                        "as many as renderers, at most --pairs)")
    p.add_argument("--bricks", choices=("shared", "own"), default="shared",
                   help="variants with the baseline's bricks render on them (shared) or on "
                        "bricks of their own")
    p.add_argument("--size", default=None, help="image size (default 1024x768; quick: 64x48)")
    p.add_argument("--step", type=float, default=0.5, help="step, voxels")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--quick", action="store_true",
                   help="smoke test (numbers are not the benchmark)")
    p.add_argument("--out", action="append", default=[],
                   help="also write FILE.md or FILE.json (repeatable)")
    return p


def parse_arguments(argv):
    p = argument_parser()
    a = p.parse_args(argv)
    a.pairs = a.pairs if a.pairs is not None else (2 if a.quick else 30)
    a.size = a.size or ("64x48" if a.quick else "1024x768")
    a.variants = [v for v in (x.strip() for x in a.variants.split(",")) if v]
    unknown = [v for v in a.variants if v not in VARIANTS]
    if unknown:
        p.error(f"--variants: unknown {', '.join(unknown)} (known: {', '.join(VARIANTS)})")
    if a.baseline in a.variants:
        p.error(f"--variants: {a.baseline} is the baseline (its control is always run)")
    if a.pairs < 1:
        p.error(f"--pairs must be >= 1, got {a.pairs}")
    # The renderers that own bricks: the baseline, the control and the variants not sharing.
    renderers = 2 + sum(not shares_bricks(a, v) for v in a.variants)
    a.blocks = a.blocks if a.blocks is not None else min(renderers, a.pairs)
    if not 1 <= a.blocks <= a.pairs:
        p.error(f"--blocks must lie in [1, --pairs = {a.pairs}], got {a.blocks}")
    if a.threads < 1:
        p.error(f"--threads must be >= 1, got {a.threads}")
    if not a.step > 0:
        p.error(f"--step must be > 0, got {a.step}")
    try:
        bl.parse_size(a.size, "--size")
    except ValueError as e:
        p.error(str(e))
    for o in a.out:
        if Path(o).suffix.lower() not in (".md", ".json"):
            p.error(f"--out {o}: unknown suffix (use .md or .json)")
    return a


def main(argv=None) -> int:
    a = parse_arguments(argv)
    import sortlast  # the built module; imported here so that --help works without it
    started = time.strftime("%Y-%m-%d %H:%M:%S %z")
    load0 = os.getloadavg()[0]
    latency0 = sortlast.memory_latency_ns()
    try:
        pairs, counters, orders = measure(a, sortlast,
                                          progress=lambda s: print(s, file=sys.stderr))
        summaries = [{**p.summary(),
                      "bricks": "the baseline's" if shares_bricks(a, p.variant) else "own"}
                     for p in pairs]
    except (bl.BenchError, sortlast.UserError) as e:
        print(f"kernel_pairs: {e}", file=sys.stderr)
        return 1
    header = [f"- {started}; git {bl.git_revision()}; load average {load0:.2f} at start, "
              f"{os.getloadavg()[0]:.2f} at end; memory latency (`sortlast probe`) "
              f"{latency0:.0f} ns at start, {sortlast.memory_latency_ns():.0f} ns at end",
              f"- {a.dataset}, {a.size}, step {a.step:g} voxel, {a.threads} thread(s), "
              f"{a.pairs} rounds of pairs in {a.blocks} block(s), each building the "
              "renderers anew, those with bricks of their own in a rotated order",
              "- command: `" + " ".join(["python3 -m experiments.bench.kernel_pairs",
                                         *(argv if argv is not None else sys.argv[1:])]) + "`"]
    md = markdown(a, summaries, header)
    print(md)
    data = {"header": header, "summaries": summaries, "pairs": [asdict(p) for p in pairs],
            "counters": counters, "build_orders": orders}
    for o in a.out:
        path = Path(o)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(md + "\n" if path.suffix.lower() == ".md"
                        else json.dumps(data, indent=1) + "\n")
        print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
