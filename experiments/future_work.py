#!/usr/bin/env python3
"""The paper's future work side by side: occluder-first scheduling, hierarchical span
propagation and occlusion-driven level of detail, each alone and combined, on the same scenes,
node counts and networks.

    .venv/bin/python -m experiments.future_work --out DIR [--quick] [--jobs J]

Scenes: the supernova stand-in at 8 % and 15 % opacity per sample (experiments/future-work.xml),
the head CT (table2-head.xml) and the beetle stand-in at 256^3 (table2-beetle.xml), 256x192, step
0.25 voxel, bricks of 16 voxels, cross-node occlusion without compression, on 2, 8, 64 and 1024
nodes of the paper's GigE cluster (platforms/paper-cluster-1024.xml) and of the same cluster on
10 GbE (platforms/ten-gige-cluster-1024.xml). Variants, each one sweep point of
occlusion@schedule x occlusion@propagation x render@lod (factor 4, budget 4 levels):

    baseline               visibility      direct  off
    schedule               occluder-first  direct  off
    propagation            visibility      tree    off
    schedule+propagation   occluder-first  tree    off
    lod                    visibility      direct  transmittance
    propagation+lod        visibility      tree    transmittance   (no dark spans: direct only)
    combined-direct        occluder-first  direct  transmittance
    combined               occluder-first  tree    transmittance

Per row: the simulated times, traffic and work, the speedup against the baseline of the same
scene, network and node count, the final float frame's error against that baseline's and against
the reference solver (1/32 voxel), and whether the variant's claim holds: schedule and
propagation change no 8-bit value (termination private, the default), level of detail changes
none by more than its budget (docs/numerics.md, "Level of detail").

Writes DIR/future_work.csv, one plot per idea (DIR/schedule.png, propagation.png, lod.png,
combined.png: speedup against RMSE to the reference) and DIR/future_work.md last (its presence
marks a finished run); refuses a DIR that already holds future_work.md. --quick: 64x48, 2 and 8
nodes, the supernova at 15 % and the head on volumes of 64^3, reference at 1/8 voxel.
"""
from __future__ import annotations

import argparse
import itertools
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import sortlast  # noqa: E402
from experiments import entry, generated  # noqa: E402
from experiments.accuracy import fmt, log  # noqa: E402
from experiments.reportlib import (csv_text, markdown_table, save_figure_atomic,  # noqa: E402
                                   write_atomic)

REPO = Path(__file__).resolve().parent.parent
EXPERIMENTS = REPO / "experiments"

# name: (experiment, --set overrides of its scene)
SCENES = {
    "supernova-8": ("future-work.xml", ["transfer_function=tf8"]),
    "supernova-15": ("future-work.xml", ["transfer_function=tf15"]),
    "head": ("table2-head.xml", []),
    "beetle": ("table2-beetle.xml", ["dataset@size=256"]),
}
# --quick: two scenes on volumes of 64^3 (64 bricks: enough for 8 nodes), so that a test runs
# in well under a minute on two cores.
QUICK_SCENES = {"supernova-15": ["dataset@size=64"], "head": ["dataset@resample=64"]}
NETWORKS = {
    "GigE": REPO / "platforms" / "paper-cluster-1024.xml",
    "10GbE": REPO / "platforms" / "ten-gige-cluster-1024.xml",
}
NODES = ("2", "8", "64", "1024")
QUICK_NODES = ("2", "8")
LOD_FACTOR = 4  # the ghost layer of 1 voxel allows up to 4 at step 0.25 voxel
LOD_LEVELS = 4

# The variant sweep, innermost, in sweep order; its cartesian product is the variants below.
VARIANT_SWEEP = [("occlusion@schedule", ["visibility", "occluder-first"]),
                 ("occlusion@propagation", ["direct", "tree"]),
                 ("render@lod", ["off", "transmittance"])]
VARIANTS = {
    ("visibility", "direct", "off"): "baseline",
    ("occluder-first", "direct", "off"): "schedule",
    ("visibility", "tree", "off"): "propagation",
    ("occluder-first", "tree", "off"): "schedule+propagation",
    ("visibility", "direct", "transmittance"): "lod",
    ("visibility", "tree", "transmittance"): "propagation+lod",
    ("occluder-first", "direct", "transmittance"): "combined-direct",
    ("occluder-first", "tree", "transmittance"): "combined",
}
# idea: the variants that answer for it
IDEAS = {
    "schedule": ["schedule"],
    "propagation": ["propagation"],
    "lod": ["lod"],
    "combined": ["combined", "combined-direct"],
}
PAYS = 1.005  # a speedup below half a percent is noise in the answers, not a gain
RESULT_COLUMNS = ("frame_time_s", "render_s", "occlusion_exchange_s", "compositing_s",
                  "gather_s", "bytes_sent", "occlusion_span_bytes", "occlusion_span_messages",
                  "occlusion_dark_span_pixels", "rays_cast", "rays_coarse", "segments",
                  "host_wall_s")
HEADER = ["scene", "network", "nodes", "variant", "schedule", "propagation", "lod",
          *RESULT_COLUMNS, "speedup",
          "baseline_max_abs", "baseline_max_8bit", "baseline_rmse", "baseline_ssim",
          "reference_max_abs", "reference_rmse", "reference_ssim", "reference_differing_8bit",
          "reference_max_8bit", "claim", "claim_holds"]


def claim_of(variant: str) -> str:
    """What the variant promises of the final 8-bit frame against the baseline's."""
    if variant == "baseline":
        return ""
    return "budget" if "lod" in variant or variant.startswith("combined") else "exact"


def holds(claim: str, max_8bit: int) -> bool:
    return max_8bit == 0 if claim == "exact" else max_8bit <= LOD_LEVELS


def scene_rows(name: str, quick: bool, jobs: int) -> list[dict]:
    """Every network x node count x variant of one scene: one sweep, so the bricks are built
    once and the configurations run `jobs` at a time."""
    xml, scene_sets = SCENES[name]
    experiment = EXPERIMENTS / xml
    width, height = (64, 48) if quick else (256, 192)
    nodes = QUICK_NODES if quick else NODES
    sets = [*scene_sets, *(QUICK_SCENES[name] if quick else []),
            f"image@width={width}", f"image@height={height}",
            "render@step=0.25", "render@step_unit=voxel", "render@brick_size=16",
            "occlusion@enabled=on", "occlusion@threshold=100", "compositing@compression=none",
            f"render@lod_factor={LOD_FACTOR}", f"render@lod_levels={LOD_LEVELS}"]
    sweep = [("cluster@platform", [os.fspath(p) for p in NETWORKS.values()]),
             ("cluster@nodes", list(nodes)), *VARIANT_SWEEP]
    with tempfile.TemporaryDirectory(prefix="future-work-") as tmp:
        path = generated.with_sweep(experiment, sweep, Path(tmp) / f"{name}.xml")
        t0 = time.monotonic()
        rows, images = sortlast.run_experiment(path, sets, images=True, jobs=jobs)
        log(f"{name}: {len(rows)} configurations in {time.monotonic() - t0:.0f} s")
        t0 = time.monotonic()
        scene = generated.as_scene(experiment, sets, Path(tmp) / "scene.xml")
        reference = sortlast.render_reference(str(scene), threads=jobs,
                                              step_voxels=1 / 8 if quick else 1 / 32)
        log(f"{name}: reference in {time.monotonic() - t0:.0f} s")
    # The configurations come in sweep order: the cartesian product, the first param outermost.
    keys = list(itertools.product(NETWORKS, nodes, *(values for _, values in VARIANT_SWEEP)))
    assert len(keys) == len(rows), (len(keys), len(rows))
    frames = {k: (r, image) for k, r, image in zip(keys, rows, images)}
    out = []
    for (network, n, *variant), (r, image) in frames.items():
        base_row, base_image = frames[(network, n, "visibility", "direct", "off")]
        to_base = sortlast.image_errors(image, base_image)
        to_ref = sortlast.image_errors(image, reference)
        name_v = VARIANTS[tuple(variant)]
        claim = claim_of(name_v)
        out.append({
            "scene": name, "network": network, "nodes": int(n), "variant": name_v,
            "schedule": variant[0], "propagation": variant[1], "lod": variant[2],
            **{c: r[c] for c in RESULT_COLUMNS},
            "speedup": base_row["frame_time_s"] / r["frame_time_s"],
            **{f"baseline_{k}": to_base[k] for k in ("max_abs", "max_8bit", "rmse", "ssim")},
            **{f"reference_{k}": to_ref[k] for k in ("max_abs", "rmse", "ssim", "differing_8bit",
                                                     "max_8bit")},
            "claim": claim, "claim_holds": holds(claim, to_base["max_8bit"]) if claim else True})
        o = out[-1]
        if not o["claim_holds"]:
            log(f"!!! CLAIM BROKEN: {name} {network} {n} nodes {name_v}: 8-bit max "
                f"{o['baseline_max_8bit']} against the baseline (claim: {claim})")
    return out


def broken_lines(rows: list[dict]) -> list[str]:
    broken = [r for r in rows if not r["claim_holds"]]
    if not broken:
        exact = [r for r in rows if r["claim"] == "exact"]
        bitwise = sum(r["baseline_max_abs"] == 0 for r in exact)
        return [f"- **The claims hold** in every row: schedule and propagation change no 8-bit "
                f"value ({len(exact)} rows; {bitwise} of them the same float frame bit for bit), "
                f"level of detail none by more than its budget of {LOD_LEVELS} levels (largest "
                f"change {max(r['baseline_max_8bit'] for r in rows)})."]
    return [f"- **CLAIM BROKEN** in {len(broken)} rows: " + "; ".join(
        f"{r['scene']} {r['network']} {r['nodes']} nodes {r['variant']}: 8-bit max "
        f"{r['baseline_max_8bit']} against the baseline (claim: {r['claim']})" for r in broken)]


def where(r: dict) -> str:
    return f"{r['scene']}, {r['network']}, {r['nodes']} nodes"


def answer(idea: str, rows: list[dict]) -> list[str]:
    """Which configurations the idea pays in, its best and worst, and at what error: from the
    rows."""
    base = {(r["scene"], r["network"], r["nodes"]): r for r in rows if r["variant"] == "baseline"}

    def of_base(r: dict) -> dict:
        return base[(r["scene"], r["network"], r["nodes"])]

    lines = []
    for v in IDEAS[idea]:
        mine = [r for r in rows if r["variant"] == v]
        if not mine:
            continue
        pays = [r for r in mine if r["speedup"] >= PAYS]
        loses = [r for r in mine if r["speedup"] <= 1 / PAYS]
        best = max(mine, key=lambda r: r["speedup"])
        worst = min(mine, key=lambda r: r["speedup"])
        medians = {net: statistics.median(r["speedup"] for r in mine if r["network"] == net)
                   for net in NETWORKS if any(r["network"] == net for r in mine)}
        per_net = ", ".join(f"median {m:.3f}x on {net}" for net, m in medians.items())
        grow = max(r["reference_rmse"] - of_base(r)["reference_rmse"] for r in mine)
        # Span traffic against the baseline's, per node count (median over scenes and
        # networks): what the propagation changes even where the frame time does not move.
        traffic = []
        for n in sorted({r["nodes"] for r in mine}):
            at = [r for r in mine if r["nodes"] == n]
            m = statistics.median(r["occlusion_span_messages"]
                                  / max(1, of_base(r)["occlusion_span_messages"]) for r in at)
            b = statistics.median(r["occlusion_span_bytes"]
                                  / max(1, of_base(r)["occlusion_span_bytes"]) for r in at)
            traffic.append(f"{n} nodes {m:.2f}x and {b:.2f}x")
        lines.append(
            f"- **{v}**: pays (≥ {(PAYS - 1) * 100:.1f} % faster) in {len(pays)} of {len(mine)} "
            f"configurations, is as much slower in {len(loses)} ({per_net}). "
            f"Best {best['speedup']:.3f}x "
            f"({where(best)}: frame {best['frame_time_s'] * 1e3:.3f} ms, 8-bit change "
            f"{best['baseline_max_8bit']}, RMSE against the baseline {best['baseline_rmse']:.1e});"
            f" worst {worst['speedup']:.3f}x ({where(worst)}). Largest 8-bit change against the "
            f"baseline {max(r['baseline_max_8bit'] for r in mine)}; RMSE against the reference "
            f"grows by at most {grow:.1e}. Span messages and bytes against the baseline's "
            f"(medians): {'; '.join(traffic)}.")
        if pays:
            by_scene = {s: ", ".join(f"{r['network']} {r['nodes']}: {r['speedup']:.3f}x"
                                     for r in pays if r["scene"] == s)
                        for s in sorted({r["scene"] for r in pays})}
            lines.append("  Where it pays: " + "; ".join(f"{s} ({c})" for s, c in by_scene.items())
                         + ".")
    return lines


def verdict(rows: list[dict]) -> list[str]:
    """The three ideas against each other, and whether combining them adds to the best alone."""
    alone = {v: [r for r in rows if r["variant"] == v] for v in ("schedule", "propagation", "lod")}
    paying = {v: [r for r in mine if r["speedup"] >= PAYS] for v, mine in alone.items()}
    lines = ["- In frame time: " + "; ".join(
        f"{v} pays in {len(paying[v])} of {len(mine)} configurations (best "
        f"{max(r['speedup'] for r in mine):.3f}x, worst {min(r['speedup'] for r in mine):.3f}x)"
        for v, mine in alone.items()) + "."]
    best_alone = {(r["scene"], r["network"], r["nodes"]): r["speedup"]
                  for r in sorted(rows, key=lambda r: r["speedup"])
                  if r["variant"] in alone}  # sorted: the last, the largest, wins
    for v in ("combined", "combined-direct"):
        ratio = [r["speedup"] / best_alone[(r["scene"], r["network"], r["nodes"])]
                 for r in rows if r["variant"] == v]
        lines.append(f"- **{v}** against the best idea alone in the same configuration: median "
                     f"{statistics.median(ratio):.4f}x, from {min(ratio):.4f}x to "
                     f"{max(ratio):.4f}x.")
    return lines


def plot(idea: str, rows: list[dict], out: Path) -> Path:
    """Speedup against RMSE to the reference: one marker per scene / network / node count."""
    variants = IDEAS[idea]
    fig, ax = plt.subplots(figsize=(6.8, 4.6), dpi=110)
    colours = dict(zip(SCENES, plt.rcParams["axes.prop_cycle"].by_key()["color"]))
    markers = {"GigE": "o", "10GbE": "s"}
    fills = dict(zip(variants, ("full", "none")))
    for r in rows:
        if r["variant"] not in variants:
            continue
        ax.plot(r["reference_rmse"], r["speedup"], marker=markers[r["network"]],
                color=colours[r["scene"]], fillstyle=fills[r["variant"]], linestyle="none")
        ax.annotate(str(r["nodes"]), (r["reference_rmse"], r["speedup"]), fontsize=6,
                    xytext=(3, 2), textcoords="offset points")
    handles = [plt.Line2D([], [], color=c, marker="o", linestyle="none", label=s)
               for s, c in colours.items() if any(r["scene"] == s for r in rows)]
    handles += [plt.Line2D([], [], color="grey", marker=m, linestyle="none", label=n)
                for n, m in markers.items()]
    if len(variants) > 1:
        handles += [plt.Line2D([], [], color="grey", marker="o", fillstyle=f, linestyle="none",
                               label=v) for v, f in fills.items()]
    ax.axhline(1, color="grey", linewidth=0.8)
    ax.set_xscale("log")
    ax.set_xlabel("RMSE against the reference solver")
    ax.set_ylabel("speedup against the baseline (simulated)")
    ax.set_title(f"{', '.join(variants)} against the baseline (labels: nodes)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(handles=handles, fontsize=7)
    return save_figure_atomic(fig, out)


def summary_table(rows: list[dict]) -> str:
    """One line per scene, network and node count: the baseline's frame and each variant's
    speedup, level of detail's 8-bit change and the baseline's error against the reference."""
    shown = [v for v in VARIANTS.values() if v != "baseline"]
    by_key: dict[tuple, dict[str, dict]] = {}
    for r in rows:
        by_key.setdefault((r["scene"], r["network"], r["nodes"]), {})[r["variant"]] = r
    lines = []
    for (scene, network, n), v in by_key.items():
        lod_change = max(v[x]["baseline_max_8bit"] for x in shown if claim_of(x) == "budget")
        lines.append([scene, network, str(n), fmt(v["baseline"]["frame_time_s"] * 1e3),
                      *(f"{v[x]['speedup']:.3f}" for x in shown), str(lod_change),
                      fmt(v["baseline"]["reference_rmse"], 3)])
    return markdown_table(["scene", "network", "nodes", "baseline ms", *shown,
                           "lod 8-bit max", "baseline RMSE vs ref"], lines)


def table(rows: list[dict]) -> str:
    return markdown_table(
        ["scene", "network", "nodes", "variant", "frame ms", "speedup", "span msgs", "span bytes",
         "dark px", "rays coarse", "segments", "8-bit max vs base", "RMSE vs base",
         "RMSE vs ref", "8-bit max vs ref", "claim"],
        [[r["scene"], r["network"], str(r["nodes"]), r["variant"],
          fmt(r["frame_time_s"] * 1e3), f"{r['speedup']:.3f}x",
          str(r["occlusion_span_messages"]), str(r["occlusion_span_bytes"]),
          str(r["occlusion_dark_span_pixels"]), str(r["rays_coarse"]), str(r["segments"]),
          str(r["baseline_max_8bit"]), fmt(r["baseline_rmse"], 3), fmt(r["reference_rmse"], 3),
          str(r["reference_max_8bit"]),
          "" if not r["claim"] else ("holds" if r["claim_holds"] else "**BROKEN**")]
         for r in rows])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="output directory (new, or without "
                    "future_work.md)")
    ap.add_argument("--quick", action="store_true", help="64x48, 2 and 8 nodes, two scenes at 64^3")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                    help="configurations simulated at once")
    args = ap.parse_args(argv)
    out: Path = args.out
    if (out / "future_work.md").exists():
        print(f"future_work: {out} already holds future_work.md; choose another --out",
              file=sys.stderr)
        return 2
    if out.exists() and not out.is_dir():
        print(f"future_work: --out {out} is not a directory", file=sys.stderr)
        return 2
    if args.jobs < 1:
        print(f"future_work: --jobs must be at least 1, got {args.jobs}", file=sys.stderr)
        return 2
    needed = [EXPERIMENTS / xml for xml, _ in SCENES.values()] + list(NETWORKS.values())
    missing = [p for p in needed if not p.is_file()]
    if missing:
        print(f"future_work: missing {', '.join(map(str, missing))}", file=sys.stderr)
        return 2
    t0 = time.monotonic()
    rows: list[dict] = []
    for name in SCENES:
        if not args.quick or name in QUICK_SCENES:
            rows += scene_rows(name, args.quick, args.jobs)
    wall = time.monotonic() - t0
    command = f"experiments/future_work.py{' --quick' if args.quick else ''} --jobs {args.jobs}"
    md = ["# The paper's future work, side by side", "",
          f"Occluder-first scheduling (`occlusion@schedule`), tree propagation of spans "
          f"(`occlusion@propagation`) and level of detail (`render@lod=\"transmittance\"`, "
          f"factor {LOD_FACTOR}, budget {LOD_LEVELS} levels), alone and combined, against the "
          f"baseline (visibility order, direct spans, no level of detail) of the same scene, "
          f"network and node count. Frame times simulated; errors of the final float frame "
          f"against the baseline's and against the reference solver "
          f"(1/{8 if args.quick else 32} voxel). Built by `{command}` in {wall:.0f} s.", "",
          "## Exactness", ""]
    md += broken_lines(rows) + [""]
    md += ["## Answers", ""] + verdict(rows) + [""]
    out.mkdir(parents=True, exist_ok=True)  # only now: a failed run leaves nothing behind
    for idea in IDEAS:
        md += [f"### {idea}", ""] + answer(idea, rows) + [""]
        md += [f"![{idea}]({plot(idea, rows, out / f'{idea}.png').name})", ""]
    md += ["## Speedups against the baseline", "", summary_table(rows), "",
           "## Every row", "", table(rows)]
    write_atomic(out / "future_work.csv", csv_text(HEADER, [[r[h] for h in HEADER] for r in rows]))
    write_atomic(out / "future_work.md", "\n".join(md) + "\n")  # last: marks a finished run
    log(f"wrote {out / 'future_work.md'} ({wall:.0f} s)")
    return 0


if __name__ == "__main__":
    entry.run(main, "future_work", sortlast.UserError, code=2)
