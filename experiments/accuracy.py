#!/usr/bin/env python3
"""Speed against image error: every speed-up next to the error it costs.

    .venv/bin/python -m experiments.accuracy [--out out/accuracy] [--quick]
        [--only study|transport|gradient|lod]

Study: on the head CT, the beetle stand-in and the supernova stand-in, the kernel at steps
1, 0.5, 0.25 and 0.125 voxel x pre-integration / post-classification x trilinear / nearest,
each timed (median of --repeats frames, one thread) and compared with the reference solver
(kernel/verify/reference.h, 1/64 voxel, its own convergence checked by halving). Transport: the float
pipeline against the 8-bit transport (each node quantizes its partial image) on 1 to 64 nodes
(2 to 128 processors) of the paper's cluster, with and without LZO: error against the one-node
float frame, bytes sent and simulated frame time (termination off, so that the float pipeline is
exact to rounding at every node count). The float errors include the clamping of premultiplied
colours above 1 (shading gain) that 8-bit transport implies; the 8-bit errors are what the final
frame shows. Gradient: every shipped scene (experiments/scenes/*.xml; --quick: the
supernova's) with each gradient encoding (render@gradient: float32, int16, octahedral16), its
bytes per stored voxel, its error against float32 gradients and against the reference, and its
render time relative to float32 (medians of --repeats interleaved frames, one thread). Level of
detail: the paper's three scenes (table2-*.xml at 256x192; supernova and beetle stand-ins at
256^3) on 1, 8 and 64 nodes of the paper's cluster with cross-node occlusion, render@lod off
and transmittance at factors 2 and 4 and error budgets of 1, 4 and 16 8-bit levels: simulated
frame time, segments, and the error against the same scene without level of detail (whose
8-bit difference docs/numerics.md bounds by the budget) and against the reference.

Writes OUT/accuracy.md (tables, the answers, plots), OUT/study.csv, OUT/transport.csv,
OUT/gradient.csv, OUT/lod.csv and OUT/*.png; refuses an OUT that already holds accuracy.md. --quick: tiny
volumes and images.
"""
from __future__ import annotations

import argparse
import math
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
from experiments.reportlib import (csv_text, markdown_table, save_figure_atomic,  # noqa: E402
                                   write_atomic)
from experiments import entry, generated  # noqa: E402

REPO = Path(__file__).resolve().parent.parent

# name: (dataset, dataset options, transfer function, camera keywords)
DATASETS = {
    "head": ("head-ct", {}, lambda: sortlast.TransferFunction.preset("head-tents"),
             {"azimuth": 0, "elevation": 0, "distance": 549.87}),
    "beetle": ("beetle", {"size": 256, "seed": 1},
               lambda: sortlast.TransferFunction.isosurfaces([1200, 2400], 300, 0.3),
               {"azimuth": 30, "elevation": 20}),
    "supernova": ("supernova", {"size": 256, "seed": 1},
                  lambda: sortlast.TransferFunction.isosurfaces([0.5, 0.8, 1.1, 1.4], 0.06, 0.15),
                  {"azimuth": 30, "elevation": 20}),
}
STEPS = (1.0, 0.5, 0.25, 0.125)
VARIANTS = [(c, i) for c in ("preintegrated", "post") for i in ("trilinear", "nearest")]


def fmt(x: float, digits: int = 4) -> str:
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "—"
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    return f"{x:.{digits}g}"


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# ------------------------------------------------------------------ speed against error

def study(quick: bool, repeats: int, threads: int) -> list[dict]:
    size = (64, 48) if quick else (256, 192)
    rows = []
    for name, (dataset, options, tf_of, camera) in DATASETS.items():
        if quick and dataset != "head-ct":
            options = {**options, "size": 48}
        volume = sortlast.open_dataset(dataset, **options)
        tf = tf_of()
        common = dict(volume=volume, transfer_function=tf, size=size, **camera)
        t0 = time.monotonic()
        reference, change = sortlast.render_reference(
            **common, threads=threads, step_voxels=1 / 16 if quick else 1 / 64, check=True)
        log(f"{name}: reference in {time.monotonic() - t0:.0f} s (halving changes it by "
            f"{change:.2e})")
        # Bricks depend on the classification only (not on the step nor the interpolation):
        # built once per classification, shared by its variants (bricks_of). Each variant's
        # tables are its own; the repeats time frames of the same renderer.
        bricks: dict[str, sortlast.Renderer] = {}
        for step in STEPS:
            for classification, interpolation in VARIANTS:
                renderer = sortlast.Renderer(**common, step=step, threads=1,
                                             classification=classification,
                                             interpolation=interpolation,
                                             bricks_of=bricks.get(classification))
                bricks.setdefault(classification, renderer)
                times = []
                for _ in range(repeats):
                    image, counters = renderer.render()
                    times.append(counters["render_s"])
                del renderer
                e = sortlast.image_errors(image, reference)
                rows.append({"dataset": name, "step_voxels": step,
                             "classification": classification, "interpolation": interpolation,
                             "time_s": statistics.median(times), "segments": counters["segments"],
                             "reference_change": change, **e})
                log(f"  step {step} {classification} {interpolation}: "
                    f"{rows[-1]['time_s'] * 1e3:.1f} ms, rmse {e['rmse']:.2e}")
        del bricks
    return rows


def study_answers(rows: list[dict]) -> list[str]:
    """At which step does pre-integration reach the error post-classification has at 0.25?"""
    out = []
    for name in DATASETS:
        def find(step, cls, interp="trilinear"):
            return next((r for r in rows if r["dataset"] == name and r["step_voxels"] == step
                         and r["classification"] == cls and r["interpolation"] == interp), None)
        post = find(0.25, "post")
        if not post:
            continue
        candidates = [find(s, "preintegrated") for s in STEPS]
        good = [r for r in candidates if r and r["rmse"] <= post["rmse"]]
        if not good:
            out.append(f"- **{name}**: pre-integration does not reach post-classification's RMSE "
                       f"at step 0.25 ({post['rmse']:.2e}) at any step tried.")
            continue
        best = max(good, key=lambda r: r["step_voxels"])
        out.append(f"- **{name}**: post-classification at step 0.25 has RMSE {post['rmse']:.2e} "
                   f"({post['time_s'] * 1e3:.0f} ms); pre-integration reaches it at step "
                   f"{best['step_voxels']:g} (RMSE {best['rmse']:.2e}, {best['time_s'] * 1e3:.0f} ms"
                   f", {post['time_s'] / best['time_s']:.2f}x faster).")
    return out


def pareto_plot(rows: list[dict], out: Path) -> Path:
    fig, axes = plt.subplots(1, len(DATASETS), figsize=(5 * len(DATASETS), 4.2), dpi=110)
    for ax, name in zip(axes, DATASETS):
        for cls, interp in VARIANTS:
            pts = sorted((r["time_s"], r["rmse"], r["step_voxels"]) for r in rows
                         if r["dataset"] == name and r["classification"] == cls
                         and r["interpolation"] == interp)
            if not pts:
                continue
            ax.plot([p[0] * 1e3 for p in pts], [p[1] for p in pts], marker="o", markersize=4,
                    label=f"{cls[:4]}., {interp}")
            for t, e, s in pts:
                ax.annotate(f"{s:g}", (t * 1e3, e), fontsize=6, xytext=(2, 2),
                            textcoords="offset points")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("render time, ms (1 thread)")
        ax.set_ylabel("RMSE against the reference")
        ax.set_title(name)
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize="x-small")
    fig.suptitle("Speed against error (labels: step in voxels)")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


# ------------------------------------------------------------------ compact gradients

GRADIENTS = ("float32", "int16", "octahedral16")
# Bytes per stored voxel (kernel/render/brick.h, brick_bytes_per_voxel): scalar, gradient and
# empty-space distance; tests/python/test_render.py checks the same figures against `sortlast
# info`'s lines.
BYTES_PER_STORED_VOXEL = {"float32": 17, "int16": 11, "octahedral16": 9}


def gradients(quick: bool, repeats: int, threads: int) -> list[dict]:
    size = (64, 48) if quick else (256, 192)
    rows = []
    scenes = sorted((REPO / "experiments" / "scenes").glob("*.xml"))
    if quick:  # the structure only, in a second or two: one generated scene
        scenes = [s for s in scenes if s.stem == "supernova"]
    for scene in scenes:
        common = dict(size=size)
        if quick:
            common.update(_quick_dataset(scene))
        t0 = time.monotonic()
        reference = sortlast.render_reference(str(scene), **common, threads=threads,
                                              step_voxels=1 / 16 if quick else 1 / 64)
        log(f"{scene.stem}: reference in {time.monotonic() - t0:.0f} s")
        times = {g: [] for g in GRADIENTS}
        frames = {}
        # One renderer per encoding, each built once, alive together so that the frames can be
        # interleaved: drift in the machine's speed hits every encoding.
        renderers = {g: sortlast.Renderer(str(scene), **common, gradient=g, threads=1)
                     for g in GRADIENTS}
        for _ in range(repeats):
            for g in GRADIENTS:
                frames[g], counters = renderers[g].render()
                times[g].append(counters["render_s"])
        del renderers
        base = statistics.median(times["float32"])
        for g in GRADIENTS:
            to_float = sortlast.image_errors(frames[g], frames["float32"])
            to_ref = sortlast.image_errors(frames[g], reference)
            rows.append({"scene": scene.stem, "gradient": g,
                         "bytes_per_stored_voxel": BYTES_PER_STORED_VOXEL[g],
                         "time_s": statistics.median(times[g]),
                         "time_ratio": statistics.median(times[g]) / base,
                         **{f"float32_{k}": to_float[k] for k in ("max_abs", "rmse", "max_8bit",
                                                                   "differing_8bit")},
                         **{f"reference_{k}": to_ref[k] for k in ("max_abs", "rmse",
                                                                  "max_8bit")}})
            log(f"  {g}: {rows[-1]['time_ratio']:.2f}x float32's time, max "
                f"{to_float['max_abs']:.2e} ({to_float['max_8bit']}/255) against float32")
    return rows


def _quick_dataset(scene: Path) -> dict:
    """--quick: a generated scene's dataset at 48^3 (its own transfer function and view)."""
    text = scene.read_text()
    generator = text.split('generator="', 1)[1].split('"', 1)[0]
    return {"dataset": generator, "dataset_options": {"size": 48, "seed": 1}}


def gradient_answer(rows: list[dict]) -> list[str]:
    """The default rule: compact only if below 0.5/255 against float32 on every scene."""
    out = []
    for g in GRADIENTS[1:]:
        mine = [r for r in rows if r["gradient"] == g]
        worst = max(mine, key=lambda r: r["float32_max_abs"])
        below = worst["float32_max_abs"] < 0.5 / 255
        out.append(f"- **{g}** ({BYTES_PER_STORED_VOXEL[g]} B per stored voxel against 17 B): "
                   f"largest error against float32 gradients {worst['float32_max_abs']:.2e} "
                   f"({worst['float32_max_abs'] * 255:.2f}/255, {worst['scene']}): "
                   + ("below 0.5/255 on every scene." if below else
                      "not below 0.5/255 everywhere, so float32 stays the default."))
    return out


# ------------------------------------------------------------------ occlusion-driven level of detail

# name: (experiment, --set overrides of its scene)
LOD_SCENES = {
    "head": ("table2-head.xml", []),
    "supernova": ("table2-supernova.xml", ["dataset@size=256"]),
    "beetle": ("table2-beetle.xml", ["dataset@size=256"]),
}
LOD_FACTORS = ("2", "4")
LOD_LEVELS = ("1", "4", "16")


def lod(quick: bool, jobs: int) -> list[dict]:
    width, height = (64, 48) if quick else (256, 192)
    nodes = ["1", "8"] if quick else ["1", "8", "64"]
    out = []
    for name, (xml, scene_sets) in LOD_SCENES.items():
        if quick and name != "head":
            continue
        experiment = REPO / "experiments" / xml
        sets = [*scene_sets, f"image@width={width}", f"image@height={height}",
                "occlusion@enabled=on", "compositing@compression=none",
                f"cluster@platform={REPO / 'platforms' / 'paper-cluster-64.xml'}"]
        with tempfile.TemporaryDirectory(prefix="accuracy-lod-") as tmp:
            plain = generated.with_sweep(experiment, [("cluster@nodes", nodes)],
                                         Path(tmp) / "plain.xml")
            rows_off, images_off = sortlast.run_experiment(plain, sets, images=True, jobs=jobs)
            coarse = generated.with_sweep(experiment, [("render@lod_factor", list(LOD_FACTORS)),
                                                       ("render@lod_levels", list(LOD_LEVELS)),
                                                       ("cluster@nodes", nodes)],
                                          Path(tmp) / "lod.xml")
            rows_on, images_on = sortlast.run_experiment(
                coarse, [*sets, "render@lod=transmittance"], images=True, jobs=jobs)
            scene = generated.as_scene(experiment, sets, Path(tmp) / "scene.xml")
            t0 = time.monotonic()
            reference = sortlast.render_reference(str(scene), threads=jobs,
                                                  step_voxels=1 / 8 if quick else 1 / 32)
            log(f"lod {name}: reference in {time.monotonic() - t0:.0f} s")
        off = {r["nodes"]: (r, image) for r, image in zip(rows_off, images_off)}
        for r, image in [*zip(rows_off, images_off), *zip(rows_on, images_on)]:
            base_row, base_image = off[r["nodes"]]
            lod_on = "render@lod_levels" in r
            to_off = sortlast.image_errors(image, base_image)
            to_ref = sortlast.image_errors(image, reference)
            levels = int(r["render@lod_levels"]) if lod_on else 0
            out.append({
                "scene": name, "nodes": r["nodes"], "processors": r["processors"],
                "lod_factor": int(r["render@lod_factor"]) if lod_on else 1,
                "lod_levels": levels, "frame_time_s": r["frame_time_s"],
                "render_s": r["render_s"], "speedup": base_row["frame_time_s"] / r["frame_time_s"],
                "segments": r["segments"], "rays_cast": r["rays_cast"],
                "rays_coarse": r["rays_coarse"],
                "segment_ratio": r["segments"] / max(1, base_row["segments"]),
                "max_8bit": to_off["max_8bit"], "rmse": to_off["rmse"], "ssim": to_off["ssim"],
                "differing_8bit": to_off["differing_8bit"],
                "bound_holds": to_off["max_8bit"] <= levels,
                "reference_max_abs": to_ref["max_abs"], "reference_rmse": to_ref["rmse"],
                "reference_max_8bit": to_ref["max_8bit"]})
            o = out[-1]
            log(f"  {name} {o['nodes']} nodes, factor {o['lod_factor']}, {levels} levels: "
                f"{o['frame_time_s'] * 1e3:.2f} ms ({o['speedup']:.3f}x), segments "
                f"{o['segment_ratio']:.3f}x, 8-bit max {o['max_8bit']}")
    return out


def lod_answer(rows: list[dict]) -> list[str]:
    broken = [r for r in rows if not r["bound_holds"]]
    lines = [f"- The bound (8-bit change ≤ the budget) holds in {len(rows) - len(broken)} of "
             f"{len(rows)} rows" + (": **broken** in " + ", ".join(
                 f"{r['scene']} {r['nodes']} nodes f{r['lod_factor']} L{r['lod_levels']} "
                 f"({r['max_8bit']})" for r in broken) if broken else ".")]
    for name in LOD_SCENES:
        mine = [r for r in rows if r["scene"] == name and r["lod_levels"] > 0]
        if not mine:
            continue
        best = max(mine, key=lambda r: r["speedup"])
        lines.append(f"- **{name}**: at most {best['speedup']:.3f}x the frame rate "
                     f"({best['nodes']} nodes, factor {best['lod_factor']}, budget "
                     f"{best['lod_levels']} levels: segments {best['segment_ratio']:.3f}x, "
                     f"8-bit change {best['max_8bit']}, RMSE {best['rmse']:.2e}).")
    return lines


def lod_plot(rows: list[dict], out: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=110)
    for name in LOD_SCENES:
        for factor in LOD_FACTORS:
            pts = sorted((r["rmse"], r["speedup"]) for r in rows if r["scene"] == name
                         and r["lod_levels"] > 0 and r["lod_factor"] == int(factor)
                         and r["nodes"] == max(x["nodes"] for x in rows))
            if pts:
                ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o",
                        label=f"{name}, factor {factor}")
    ax.set_xscale("symlog", linthresh=1e-5)
    ax.set_xlabel("RMSE against the same scene without level of detail")
    ax.set_ylabel("frame-rate gain (simulated)")
    ax.set_title("Occlusion-driven level of detail, most nodes")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure_atomic(fig, out)


# ------------------------------------------------------------------ float against 8-bit transport

def transport(quick: bool, jobs: int) -> list[dict]:
    experiment = REPO / "experiments" / "table2-head.xml"
    nodes = "1 8" if quick else "1 2 4 8 16 32 64"
    # Termination and opaque-pixel skipping off: they change the image by up to 0.5/255
    # depending on how the bricks are split among nodes, and the error measured here is the
    # transport's alone.
    base = ["occlusion@enabled=off", "render@termination=off", "render@skip_opaque=off",
            f"cluster@platform={REPO / 'platforms' / 'paper-cluster-64.xml'}"]
    if quick:
        base += ["image@width=64", "image@height=48"]
    # One run, the bricks built once: transport x compression x node count.
    with tempfile.TemporaryDirectory(prefix="accuracy-transport-") as tmp:
        sweep = generated.with_sweep(experiment, [
            ("compositing@transport", ["float32", "rgba8"]),
            ("compositing@compression", ["none", "lzo"]),
            ("cluster@nodes", nodes.split())], Path(tmp) / "transport.xml")
        rows, images = sortlast.run_experiment(sweep, base, images=True, jobs=jobs)
    frames = {}
    for row, image in zip(rows, images):
        frames[(row["transport"], row["compression"], row["nodes"])] = image
        log(f"  {row['transport']} {row['compression']} {row['nodes']} nodes: "
            f"{row['frame_time_s'] * 1e3:.1f} ms, {row['bytes_sent']} bytes")
    reference = frames[("float32", "none", 1)]
    out = []
    for row in rows:
        e = sortlast.image_errors(frames[(row["transport"], row["compression"], row["nodes"])],
                                  reference)
        out.append({"transport": row["transport"], "compression": row["compression"],
                    "nodes": row["nodes"], "processors": row["processors"],
                    "frame_time_s": row["frame_time_s"], "bytes_sent": row["bytes_sent"],
                    "compositing_s": row["compositing_s"], **e})
    return out


def transport_plot(rows: list[dict], out: Path) -> Path:
    fig, ax = plt.subplots(figsize=(6.4, 4.4), dpi=110)
    for t in ("float32", "rgba8"):
        pts = sorted((r["processors"], r["differing_8bit"] * 100) for r in rows
                     if r["transport"] == t and r["compression"] == "none")
        ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=t)
    ax.set_xscale("log", base=2)
    ax.set_xlabel("processors")
    ax.set_ylabel("% of final 8-bit pixels differing from 1 node, float")
    ax.set_title("Float against 8-bit transport (head CT)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=REPO / "out" / "accuracy")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", choices=("study", "transport", "gradient", "lod"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args(argv)
    out: Path = args.out
    if (out / "accuracy.md").exists():
        print(f"accuracy: {out} already holds accuracy.md; choose another --out", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.monotonic()
    md = ["# Speed against image error", ""]
    files: dict[str, str] = {}
    if args.only in (None, "study"):
        rows = study(args.quick, max(1, args.repeats), args.jobs)
        header = ["dataset", "step_voxels", "classification", "interpolation", "time_s",
                  "segments", "max_abs", "rmse", "psnr_float", "psnr_8bit", "ssim",
                  "differing_8bit", "max_8bit", "reference_change"]
        files["study.csv"] = csv_text(header, [[r[h] for h in header] for r in rows])
        md += ["## Steps, pre-integration and interpolation against the reference", ""]
        md += study_answers(rows) + [""]
        md.append(markdown_table(["dataset", "step", "classification", "interpolation", "ms",
                            "max abs", "RMSE", "PSNR 8-bit dB", "SSIM", "8-bit pixels differing"],
                           [[r["dataset"], fmt(r["step_voxels"]), r["classification"],
                             r["interpolation"], fmt(r["time_s"] * 1e3), fmt(r["max_abs"], 3),
                             fmt(r["rmse"], 3), fmt(r["psnr_8bit"]), fmt(r["ssim"], 5),
                             f"{r['differing_8bit'] * 100:.1f} %"] for r in rows]))
        changes = {r["dataset"]: r["reference_change"] for r in rows}
        md.append("Reference convergence (largest change when its step is halved): " +
                  ", ".join(f"{k} {v:.1e}" for k, v in changes.items()) + ".\n")
        md += [f"![Pareto]({pareto_plot(rows, out / 'speed-error.png').name})", ""]
    if args.only in (None, "transport"):
        rows = transport(args.quick, args.jobs)
        header = ["transport", "compression", "nodes", "processors", "frame_time_s",
                  "compositing_s", "bytes_sent", "max_abs", "rmse", "psnr_8bit", "ssim",
                  "differing_8bit", "max_8bit"]
        files["transport.csv"] = csv_text(header, [[r[h] for h in header] for r in rows])
        top = max(r["processors"] for r in rows)
        f_top = next(r for r in rows if r["transport"] == "float32" and r["compression"] == "none"
                     and r["processors"] == top)
        q_top = next(r for r in rows if r["transport"] == "rgba8" and r["compression"] == "none"
                     and r["processors"] == top)
        md += ["## Float against 8-bit transport", "",
               f"At {top} processors ({top // 2} nodes) the float pipeline differs from the one-node frame by "
               f"{f_top['max_abs']:.2e} (max abs); the 8-bit transport by {q_top['max_abs']:.2e} "
               f"(RMSE {q_top['rmse']:.2e}; in the final 8-bit frame up to {q_top['max_8bit']} "
               f"steps, {q_top['differing_8bit'] * 100:.1f} % of pixels differ), while sending {q_top['bytes_sent'] / f_top['bytes_sent']:.2f}x "
               f"the bytes at {q_top['frame_time_s'] / f_top['frame_time_s']:.2f}x the frame "
               "time.", ""]
        md.append(markdown_table(["transport", "compression", "processors", "frame ms", "bytes sent",
                            "max abs", "RMSE", "8-bit max", "8-bit pixels differing"],
                           [[r["transport"], r["compression"], str(r["processors"]),
                             fmt(r["frame_time_s"] * 1e3), str(r["bytes_sent"]),
                             fmt(r["max_abs"], 3), fmt(r["rmse"], 3), str(r["max_8bit"]),
                             f"{r['differing_8bit'] * 100:.1f} %"] for r in rows]))
        md += [f"![transport]({transport_plot(rows, out / 'transport.png').name})", ""]
    if args.only in (None, "gradient"):
        rows = gradients(args.quick, max(1, args.repeats), args.jobs)
        header = ["scene", "gradient", "bytes_per_stored_voxel", "time_s", "time_ratio",
                  "float32_max_abs", "float32_rmse", "float32_max_8bit", "float32_differing_8bit",
                  "reference_max_abs", "reference_rmse", "reference_max_8bit"]
        files["gradient.csv"] = csv_text(header, [[r[h] for h in header] for r in rows])
        md += ["## Compact gradients", "", "Against float32 gradients and against the reference "
               "(docs/numerics.md, \"Compact gradients\"); time relative to float32 from "
               "interleaved frames, one thread.", ""]
        md += gradient_answer(rows) + [""]
        md.append(markdown_table(
            ["scene", "gradient", "B per stored voxel", "time vs float32", "max abs vs float32",
             "RMSE vs float32", "8-bit max vs float32", "8-bit pixels differing",
             "max abs vs reference", "RMSE vs reference", "8-bit max vs reference"],
            [[r["scene"], r["gradient"], str(r["bytes_per_stored_voxel"]),
              f"{r['time_ratio']:.2f}x", fmt(r["float32_max_abs"], 3), fmt(r["float32_rmse"], 3),
              str(r["float32_max_8bit"]), f"{r['float32_differing_8bit'] * 100:.2f} %",
              fmt(r["reference_max_abs"], 3), fmt(r["reference_rmse"], 3),
              str(r["reference_max_8bit"])] for r in rows]))
    if args.only in (None, "lod"):
        rows = lod(args.quick, args.jobs)
        header = ["scene", "nodes", "processors", "lod_factor", "lod_levels", "frame_time_s",
                  "render_s", "speedup", "segments", "segment_ratio", "rays_cast", "rays_coarse",
                  "max_8bit", "rmse", "ssim", "differing_8bit", "bound_holds",
                  "reference_max_abs", "reference_rmse", "reference_max_8bit"]
        files["lod.csv"] = csv_text(header, [[r[h] for h in header] for r in rows])
        md += ["## Occlusion-driven level of detail", "",
               "render@lod=\"transmittance\" against the same scene without it (docs/numerics.md,"
               " \"Level of detail\": the 8-bit change is at most the budget L) and against the "
               "reference; frame times simulated on the paper's cluster with cross-node occlusion."
               " Factor 1 and budget 0 are the rows without level of detail.", ""]
        md += lod_answer(rows) + [""]
        md.append(markdown_table(
            ["scene", "nodes", "factor", "budget L", "frame ms", "gain", "segments vs off",
             "rays coarse", "8-bit max vs off", "RMSE vs off", "SSIM vs off",
             "max abs vs reference", "RMSE vs reference"],
            [[r["scene"], str(r["nodes"]), str(r["lod_factor"]), str(r["lod_levels"]),
              fmt(r["frame_time_s"] * 1e3), f"{r['speedup']:.3f}x", f"{r['segment_ratio']:.3f}",
              f"{r['rays_coarse'] / max(1, r['rays_cast']) * 100:.1f} %", str(r["max_8bit"]),
              fmt(r["rmse"], 3), fmt(r["ssim"], 6), fmt(r["reference_max_abs"], 3),
              fmt(r["reference_rmse"], 3)] for r in rows]))
        md += [f"![lod]({lod_plot(rows, out / 'lod.png').name})", ""]
    md.append(f"Built by `experiments/accuracy.py{' --quick' if args.quick else ''}` in "
              f"{time.monotonic() - t0:.0f} s.")
    files["accuracy.md"] = "\n".join(md) + "\n"
    for name, text in files.items():  # accuracy.md last: its presence marks a finished run
        write_atomic(out / name, text)
    log(f"wrote {out / 'accuracy.md'}")
    return 0


if __name__ == "__main__":
    entry.run(main, "accuracy", sortlast.UserError, code=2)
