#!/usr/bin/env python3
"""Peer comparison at equal image error: VTK's CPU ray caster and sortlast on the peer scene,
each at the step at which it reaches a target RMSE against sortlast's reference solver.

peer_vtk.py compares the two at equal step; a user who wants a given quality cares about the
time at equal error. This tool, reusing peer_vtk.py's scene, renderers and interleaved timing:

1. Reference: sortlast.render_reference on experiments/scenes/default.xml at --error-size
   (default: the timing size), sub-step --reference-step voxel (default 1/64), its convergence
   checked by halving the sub-step at --check-size (the halving costs twice the reference).
   It models the peer scene as both renderers are asked to render it: trilinear field of the
   HU, the three tents with opacity per 1 mm (extinction -ln(1 - alpha) per mm), colour
   constant per tent, Blinn-Phong 0.2/0.7/0.2/20 two-sided under a white headlight along each
   ray, black background, the same perspective camera (azimuth 0).
2. Error against step: the first frame (azimuth 0) of each renderer at every declared step
   (--steps, voxels of the smallest spacing, 0.957 mm), as the 8-bit image each shows (VTK: the
   window's RGB, sortlast: its --out-png); error = RMSE and max abs of rgb / 255 against the
   reference's colour clamped to [0, 1] (what an exact renderer's 8-bit image would show before
   rounding), over all pixels (sortlast.image_errors). Both images are rounded to 8 bits, so
   both carry the same rounding floor (about 0.29/255 RMS on the covered pixels). The same
   curves at --check-size show whether the error at a step depends on the image size.
3. Targets: --target-factors F1,F2 times VTK's floor, its smallest RMSE over the declared
   steps (VTK's model differs from the reference, so its error stops falling as the step
   shrinks; sortlast's keeps falling): a target above VTK's floor, that sortlast also reaches,
   is one both can meet. --targets gives absolute RMSE values instead. Targets neither reaches
   are reported and dropped.
4. Step per target, per renderer: the coarsest declared step at which it and every finer
   declared step meet the target, refined by --bisect halvings of the log-step interval to the
   next coarser declared step (which misses it); the largest step tried that meets it wins.
   A target met already at the coarsest declared step is flagged: the true step may be larger.
5. Timing: per target and thread count (--threads), VTK at its step and sortlast at its own,
   at --size, --frames frames per run (first discarded), --rounds interleaved rounds
   (peer_vtk.timed_rounds: VTK and sortlast back to back, order alternating); the ratio VTK /
   sortlast of the pooled median frame times, the per-round range, and CPU time.
6. Why: in the same rounds both renderers also run at VTK's step, which splits the ratio at
   equal error into the ratio at equal step and sortlast's gain from its own coarser step;
   and one-thread CPU time per frame is fitted as fixed + per-work (sortlast: per segment,
   VTK: per 1/step) over the configurations timed: the fixed part is what no step saves.

Writes --out FILE.md / .csv / .json (repeatable) and --out-dir/error_vs_step.png (with the
frames compared: *_err_*.png). Prints the Markdown report.

  .venv/bin/python -m experiments.bench.peer_error --out out/peer-error/peer_error.md \\
      --out out/peer-error/peer_error.json
  .venv/bin/python -m experiments.bench.peer_error --quick        # smoke test, < 60 s
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from experiments.bench import benchlib as bl
from experiments.bench import peer_vtk as pv

STEPS = "4,2,1,0.5,0.25,0.125,0.0625"
TARGET_FACTORS = "2,1.5,1.25"


# ---------------------------------------------------------------- options

def parse_args(argv):
    p = bl.render_bench_parser("VTK vs sortlast on the peer scene at equal RMSE against the "
                               "reference solver, timed interleaved")
    p.add_argument("--error-size", default=None,
                   help="image size of the error study (default: --size; quick: 96x72)")
    p.add_argument("--check-size", default=None,
                   help="second size of the error curves, with the reference's convergence "
                        "check; 'none' skips it (default 256x192; quick: 64x48)")
    p.add_argument("--steps", default=None,
                   help=f"declared steps, voxels (default {STEPS}; quick: 2,1,0.5)")
    p.add_argument("--target-factors", default=None,
                   help=f"targets as multiples of VTK's floor (its smallest RMSE over --steps; "
                        f"default {TARGET_FACTORS}; quick: 2,1.25)")
    p.add_argument("--targets", default=None,
                   help="absolute RMSE targets instead of --target-factors")
    p.add_argument("--bisect", type=int, default=None,
                   help="halvings of the log-step bracket per target and renderer "
                        "(default 3; quick: 1)")
    p.add_argument("--reference-step", type=float, default=None,
                   help="the reference's largest sub-step, voxels (default 1/64; quick: 1/8)")
    p.add_argument("--jobs", type=int, default=2, help="threads of the reference and of the "
                   "error study's frames")
    p.add_argument("--rounds", type=int, default=None,
                   help="interleaved timing rounds (default 3; quick: 1)")
    p.add_argument("--threads", default="1,2", help="thread counts of the timing")
    p.add_argument("--azimuth-increment", type=float, default=1.0, help="degrees between frames")
    p.add_argument("--scene", type=Path, default=bl.DEFAULT_SCENE, help="sortlast scene XML")
    p.add_argument("--inv3", type=Path, default=pv.CRANIUM, help="the Cranium.inv3 project")
    p.add_argument("--out-dir", type=Path, default=bl.REPO / "out" / "peer-error",
                   help="where the plot and the study's frames go")
    p.add_argument("--study-only", action="store_true",
                   help="the error study and the steps per target, no timing")
    p.add_argument("--quick", action="store_true",
                   help="smoke test: tiny images, three steps, one round")
    a = p.parse_args(argv)
    q = a.quick
    a.rounds = a.rounds if a.rounds is not None else (1 if q else 3)
    a.bisect = a.bisect if a.bisect is not None else (1 if q else 3)
    a.reference_step = a.reference_step or (1 / 8 if q else 1 / 64)
    a.steps = a.steps or ("2,1,0.5" if q else STEPS)
    a.target_factors = a.target_factors or ("2,1.25" if q else TARGET_FACTORS)
    if q and a.size is None:
        a.size = "128x96"
    bl.apply_quick_defaults(p, a)
    a.error_size = a.error_size or ("96x72" if q else a.size)
    a.check_size = a.check_size or ("64x48" if q else "256x192")
    try:
        a.width, a.height = parse_size(a.size, "--size")
        a.error_wh = parse_size(a.error_size, "--error-size")
        a.check_wh = None if a.check_size == "none" else parse_size(a.check_size, "--check-size")
        a.step_list = sorted({float(x) for x in a.steps.split(",") if x.strip()}, reverse=True)
        a.thread_list = [int(x) for x in a.threads.split(",") if x.strip()]
        a.factor_list = [float(x) for x in a.target_factors.split(",") if x.strip()]
        a.target_list = ([float(x) for x in a.targets.split(",") if x.strip()]
                         if a.targets else None)
    except ValueError as e:
        p.error(str(e))
    if a.frames < 2:
        p.error("--frames must be >= 2 (the first is a warm-up)")
    if len(a.step_list) < 2 or any(s <= 0 for s in a.step_list):
        p.error(f"--steps {a.steps}: needs two or more steps > 0")
    if any(f <= 1 for f in a.factor_list) and not a.target_list:
        p.error(f"--target-factors {a.target_factors}: each must be > 1 (VTK reaches no error "
                "below its floor)")
    if a.target_list is not None and any(t <= 0 for t in a.target_list):
        p.error(f"--targets {a.targets}: RMSE targets must be > 0")
    if not a.thread_list or any(t < 1 for t in a.thread_list):
        p.error(f"--threads {a.threads}: needs thread counts >= 1")
    if a.bisect < 0 or not a.reference_step > 0:
        p.error("--bisect must be >= 0 and --reference-step > 0")
    return a


def parse_size(text: str, option: str) -> tuple[int, int]:
    return bl.parse_size(text, option, minimum=8)


def size_text(wh: tuple[int, int]) -> str:
    return f"{wh[0]}x{wh[1]}"


def scene_ghost(scene: Path) -> int:
    """The ghost layer of a scene file, voxels (render@ghost; the kernel's default 1)."""
    import xml.etree.ElementTree as ET
    try:
        render = ET.parse(scene).getroot().find("render")
    except (OSError, ET.ParseError) as e:
        raise bl.BenchError(f"{scene}: {e}") from None
    try:
        return int(render.get("ghost", "1")) if render is not None else 1
    except ValueError:
        raise bl.BenchError(f"{scene}: render@ghost is not an integer") from None


class SortlastScenes:
    """The scene sortlast renders at each step: --scene, or for a step above its ghost layer
    (which sortlast refuses) a copy with render@ghost = the step rounded up, written to
    --out-dir; relative file names in it are made absolute (they are relative to the scene)."""

    def __init__(self, scene: Path, out_dir: Path):
        self.scene, self.out_dir = scene, out_dir
        self.ghost = scene_ghost(scene)
        self.copies: dict[int, Path] = {}

    def for_step(self, step: float) -> Path | None:
        """None for --scene itself, else the copy."""
        ghost = math.ceil(step - 1e-9)
        if ghost <= self.ghost:
            return None
        if ghost not in self.copies:
            import xml.etree.ElementTree as ET
            tree = ET.parse(self.scene)
            for el in tree.getroot().iter():
                f = el.get("file")
                if f and not Path(f).is_absolute():
                    el.set("file", str((self.scene.parent / f).resolve()))
            render = tree.getroot().find("render")
            if render is None:
                render = ET.SubElement(tree.getroot(), "render")
            render.set("ghost", str(ghost))
            path = self.out_dir / f"{self.scene.stem}-ghost{ghost}.xml"
            path.parent.mkdir(parents=True, exist_ok=True)
            tree.write(path, encoding="unicode", xml_declaration=True)
            self.copies[ghost] = path
        return self.copies[ghost]


def import_sortlast():
    """The project's Python bindings (the reference solver, the image metrics), or exit 2."""
    try:
        from experiments.build_tree import import_sortlast as find
        return find(bl.REPO / "build")
    except ImportError as e:
        print(f"peer_error: the sortlast Python package is missing ({e}): build the project "
              f"(bash bootstrap.sh build) or set PYTHONPATH to build/python", file=sys.stderr)
        sys.exit(2)


# ---------------------------------------------------------------- errors of one frame

def errors_8bit(sortlast, rgb8, reference) -> dict:
    """RMSE, max abs (channel units) and max 8-bit difference of an 8-bit rgb image against
    the reference's premultiplied colour clamped to [0, 1]."""
    import numpy as np
    h, w, _ = rgb8.shape
    if reference.shape[:2] != (h, w):
        raise bl.BenchError(f"image {w}x{h} against a reference of "
                            f"{reference.shape[1]}x{reference.shape[0]}")
    test = np.ones((h, w, 4), np.float32)
    test[..., :3] = rgb8.astype(np.float32) / 255
    ref = np.ones((h, w, 4), np.float32)
    ref[..., :3] = np.clip(reference[..., :3], 0, 1)
    e = sortlast.image_errors(test, ref)
    return {"rmse": e["rmse"], "max_abs": e["max_abs"], "max_8bit": e["max_8bit"],
            "psnr_8bit": e["psnr_8bit"], "rmse_off_centre": rmse_off_centre(test, ref)}


CROSS_HALF = 2  # pixels each side of the centre row and column


def rmse_off_centre(test, ref) -> float:
    """RMSE over the pixels more than CROSS_HALF pixels from the image's centre row and centre
    column: VTK's image shows a dark cross there (an artefact of its mapper, not of the
    scene), and this separates it from the rest of VTK's error."""
    import numpy as np
    h, w = test.shape[:2]
    keep = np.ones((h, w), bool)
    keep[max(0, h // 2 - CROSS_HALF):h // 2 + CROSS_HALF + 1, :] = False
    keep[:, max(0, w // 2 - CROSS_HALF):w // 2 + CROSS_HALF + 1] = False
    d = (test[..., :3] - ref[..., :3])[keep].astype(np.float64)
    return float(np.sqrt(np.mean(d * d))) if d.size else math.nan


@dataclass
class Point:
    step: float        # voxels
    rmse: float
    max_abs: float
    max_8bit: int
    declared: bool     # one of --steps (else a bisection step)
    rmse_off_centre: float = math.nan  # without the centre cross (rmse_off_centre)


@dataclass
class Study:
    """The error study at one image size: the reference and both renderers' curves."""
    size: tuple[int, int]
    reference_s: float
    reference_change: float | None
    curves: dict = field(default_factory=dict)  # "vtk" / "sortlast" -> {step: Point}

    def points(self, who: str) -> list[Point]:
        return sorted(self.curves[who].values(), key=lambda p: -p.step)

    def declared(self, who: str) -> list[Point]:
        return [p for p in self.points(who) if p.declared]


class Frames:
    """Renders the first frame (azimuth 0) of either renderer at a size and step and measures
    its error against that size's reference."""

    def __init__(self, a, sortlast, scene: pv.VtkScene, binary: Path, scenes: SortlastScenes):
        self.a, self.sortlast, self.scene, self.binary = a, sortlast, scene, binary
        self.scenes = scenes

    def vtk(self, size, step: float):
        self.scene.set_size(*size)
        self.scene.configure(step * self.scene.smallest, self.a.jobs)
        self.scene.set_azimuth(0.0)
        self.scene.render()
        return self.scene.snapshot()

    def sortlast_frame(self, size, step: float):
        path = self.a.out_dir / f"sortlast_err_{size_text(size)}_step{step:g}.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        bl.run_sortlast(self.binary, self.scenes.for_step(step) or self.a.scene,
                        ["--size", size_text(size), "--step", f"{step:g}", "--step-unit", "voxel",
                         "--threads", str(self.a.jobs), "--frames", "1", "--out-png", str(path)])
        return pv.read_png(path)

    def measure(self, study: Study, reference, who: str, step: float, declared: bool) -> Point:
        """The error of `who` at `step` (cached in `study`)."""
        curve = study.curves.setdefault(who, {})
        if step in curve:
            if declared:
                curve[step].declared = True
            return curve[step]
        rgb = self.vtk(study.size, step) if who == "vtk" else self.sortlast_frame(study.size, step)
        if who == "vtk":
            pv.write_png(self.a.out_dir / f"vtk_err_{size_text(study.size)}_step{step:g}.png", rgb)
        e = errors_8bit(self.sortlast, rgb, reference)
        pt = Point(step, e["rmse"], e["max_abs"], int(e["max_8bit"]), declared,
                   e["rmse_off_centre"])
        curve[step] = pt
        bl.log(f"    {who:8s} {size_text(study.size)} step {step:<8g} RMSE {pt.rmse:.3e}, "
               f"max abs {pt.max_abs:.3f} ({pt.max_8bit}/255)")
        return pt


def reference_image(a, sortlast, size, check: bool):
    """(float image, seconds, change or None): the reference of the peer scene at `size`."""
    bl.log(f"reference {size_text(size)}, sub-step {a.reference_step:g} voxel"
           + (" (and at half that, to check convergence)" if check else ""))
    t0 = time.perf_counter()
    out = sortlast.render_reference(str(a.scene), size=size, threads=a.jobs,
                                    step_voxels=a.reference_step, check=check)
    secs = time.perf_counter() - t0
    image, change = out if check else (out, None)
    a.out_dir.mkdir(parents=True, exist_ok=True)
    sortlast.write_png(image, str(a.out_dir / f"reference_{size_text(size)}.png"))
    bl.log(f"  {secs:.0f} s" + (f"; halving the sub-step changes it by {change:.2e}"
                                 if check else ""))
    return image, secs, change


def error_study(a, frames: Frames, size, check: bool):
    """(Study, reference) with both curves at the declared steps."""
    reference, secs, change = reference_image(a, frames.sortlast, size, check)
    study = Study(size, secs, change)
    for who in ("vtk", "sortlast"):
        for s in a.step_list:
            frames.measure(study, reference, who, s, True)
    return study, reference


# ---------------------------------------------------------------- targets and steps

def choose_targets(a, study: Study) -> tuple[list[float], str]:
    """The RMSE targets and the sentence saying how they were chosen."""
    if a.target_list:
        return sorted(a.target_list, reverse=True), "given by --targets"
    floor = min(p.rmse for p in study.declared("vtk"))
    return (sorted((f * floor for f in a.factor_list), reverse=True),
            f"{', '.join(f'{f:g}' for f in a.factor_list)} × VTK's floor (its smallest RMSE "
            f"over the declared steps, {floor:.3e})")


def round_step(s: float) -> float:
    """4 significant digits: the step both renderers are given is the one the report prints."""
    return float(f"{s:.4g}")


@dataclass
class Choice:
    who: str
    target: float
    step: float | None     # voxels; None: not reached at any declared step
    point: Point | None
    at_coarsest: bool      # met already at the coarsest declared step (true step may be larger)


def step_for_target(a, frames: Frames, study: Study, reference, who: str,
                    target: float) -> Choice:
    """The largest step meeting `target`: the coarsest declared step that it and all finer
    declared steps meet, then --bisect halvings in log-step towards the next coarser one."""
    declared = study.declared(who)  # coarse to fine
    ok_from = len(declared)
    while ok_from > 0 and declared[ok_from - 1].rmse <= target:
        ok_from -= 1
    if ok_from == len(declared):
        return Choice(who, target, None, None, False)
    best = declared[ok_from]
    if ok_from == 0:
        return Choice(who, target, best.step, best, True)
    lo, hi = math.log2(best.step), math.log2(declared[ok_from - 1].step)  # lo meets, hi misses
    for _ in range(a.bisect):
        mid = round_step(2 ** ((lo + hi) / 2))
        if mid in (best.step, declared[ok_from - 1].step):
            break
        pt = frames.measure(study, reference, who, mid, False)
        if pt.rmse <= target:
            lo, best = math.log2(mid), pt
        else:
            hi = math.log2(mid)
    return Choice(who, target, best.step, best, False)


# ---------------------------------------------------------------- report

def curve_lines(studies: list[Study], a, smallest: float) -> list[str]:
    """The declared-step curves of every study side by side."""
    header = ["step (voxel)", "step (mm)"]
    for st in studies:
        for who in ("VTK", "sortlast"):
            header += [f"{who} RMSE {size_text(st.size)}", f"{who} max abs {size_text(st.size)}"]
    rows = []
    for s in a.step_list:
        row = [f"{s:g}", f"{s * smallest:.4g}"]
        for st in studies:
            for who in ("vtk", "sortlast"):
                p = st.curves[who][s]
                row += [f"{p.rmse:.3e}", f"{p.max_abs:.3f}"]
        rows.append(row)
    return [bl.markdown_table(header, rows)]


def shape_lines(studies: list[Study]) -> list[str]:
    """How much the curves of two sizes differ: the ratio of their RMSE per step."""
    if len(studies) < 2:
        return []
    big, small = studies
    out = []
    for who in ("vtk", "sortlast"):
        ratios = [big.curves[who][p.step].rmse / p.rmse for p in small.declared(who)
                  if p.step in big.curves[who] and p.rmse > 0]
        if ratios:
            out.append(f"- {who}: RMSE at {size_text(big.size)} / RMSE at "
                       f"{size_text(small.size)} per declared step: "
                       + ", ".join(f"{r:.2f}" for r in ratios))
    return out


def plot(studies: list[Study], targets: list[float], choices: list[Choice], path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(7, 4.8), dpi=110)
    colours = {"vtk": "tab:blue", "sortlast": "tab:orange"}
    for k, st in enumerate(studies):
        for who in ("vtk", "sortlast"):
            pts = st.points(who)
            ax.plot([p.step for p in pts], [p.rmse for p in pts], color=colours[who],
                    marker="o" if k == 0 else "s", markersize=4, linestyle="-" if k == 0 else ":",
                    label=f"{'VTK' if who == 'vtk' else who} {size_text(st.size)}")
    for t in targets:
        ax.axhline(t, color="grey", linewidth=0.8, linestyle="--")
    for c in choices:
        if c.point:
            ax.plot([c.step], [c.point.rmse], marker="*", markersize=11, color=colours[c.who],
                    linestyle="none")
    ax.set_xscale("log", base=2)
    ax.set_yscale("log")
    ax.invert_xaxis()
    ax.set_xlabel("step, voxels of 0.957 mm (finer to the right)")
    ax.set_ylabel("RMSE of the 8-bit image against the reference")
    ax.set_title("Peer scene: error against step (dashed: targets, stars: chosen steps)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


@dataclass
class TargetRow:
    target: float
    vtk: Choice
    sl: Choice
    sl_scene: Path | None  # None: --scene
    vtk_step_scene: Path | None  # sortlast's scene at VTK's step

    def config(self, threads: int) -> pv.Config:
        """Each renderer at its own step: the comparison at equal error."""
        return pv.Config(self.vtk.step, threads, self.sl.step, self.sl_scene)

    def equal_step(self, threads: int) -> pv.Config:
        """Both at VTK's step, timed in the same rounds: splits the ratio at equal error into
        the ratio at equal step and sortlast's gain from its coarser step."""
        return pv.Config(self.vtk.step, threads, None, self.vtk_step_scene)


MD_COLUMNS = ["target RMSE", "threads", "VTK step (voxel)", "VTK RMSE", "sortlast step (voxel)",
              "sortlast RMSE", "VTK ms median [min–max]", "sortlast ms median [min–max]",
              "VTK / sortlast", "per-round range", "CPU-time ratio", "CPU/wall VTK / sortlast",
              "frames VTK/sortlast"]
CSV_COLUMNS = ["target_rmse", "threads", "vtk_step_voxel", "vtk_rmse", "sortlast_step_voxel",
               "sortlast_rmse", "vtk_ms_median", "sortlast_ms_median", "vtk_over_sortlast",
               "ratio_round_min", "ratio_round_max", "cpu_time_ratio", "vtk_cpu_over_wall",
               "sortlast_cpu_over_wall"]


def step_text(c: Choice) -> str:
    return ("≥ " if c.at_coarsest else "") + f"{c.step:g}"


def timing_rows(a, rows: list[TargetRow], m: pv.Measurements, smallest: float,
                warnings: list[str]):
    md, csv_rows, data = [], [], []
    for r in rows:
        for t in a.thread_list:
            c = r.config(t)
            if c not in m.vtk_runs:  # --study-only
                continue
            s = pv.summarise_config(c, m.vtk_runs[c], m.sl_runs[c], smallest,
                                    m.step_check.get(c), warnings)
            if s is None:
                continue
            d = s[2]
            v, sl = d["vtk_ms"], d["sortlast_ms"]
            pr = d["per_round_ratio"]
            md.append([f"{r.target:.3e}", f"{t}", step_text(r.vtk), f"{r.vtk.point.rmse:.3e}",
                       step_text(r.sl), f"{r.sl.point.rmse:.3e}",
                       f"{v['median']:.0f} [{v['lo']:.0f}–{v['hi']:.0f}]",
                       f"{sl['median']:.0f} [{sl['lo']:.0f}–{sl['hi']:.0f}]",
                       f"**{d['vtk_over_sortlast']:.2f}×**", f"[{pr['lo']:.2f}–{pr['hi']:.2f}]",
                       f"{d['cpu_time_ratio_vtk_over_sortlast']:.2f}×",
                       f"{d['vtk_cpu_over_wall']['median']:.2f} / "
                       f"{d['sortlast_cpu_over_wall']['median']:.2f}",
                       f"{v['n']}/{sl['n']}"])
            csv_rows.append([r.target, t, r.vtk.step, r.vtk.point.rmse, r.sl.step,
                             r.sl.point.rmse, v["median"], sl["median"], d["vtk_over_sortlast"],
                             pr["lo"], pr["hi"], d["cpu_time_ratio_vtk_over_sortlast"],
                             d["vtk_cpu_over_wall"]["median"],
                             d["sortlast_cpu_over_wall"]["median"]])
            data.append({"target_rmse": r.target, "vtk_point": vars(r.vtk.point),
                         "sortlast_point": vars(r.sl.point),
                         "vtk_step_at_coarsest": r.vtk.at_coarsest,
                         "sortlast_step_at_coarsest": r.sl.at_coarsest, **d})
    return md, csv_rows, data


WHY_COLUMNS = ["target RMSE", "threads", "step sortlast / VTK",
               "VTK / sortlast at equal error (wall; CPU)",
               "VTK / sortlast at VTK's step (wall; CPU)",
               "sortlast at VTK's step / at its own (wall; CPU)",
               "segments sortlast at VTK's step / at its own"]


def summary_of(m: pv.Measurements, c: pv.Config, smallest: float, warnings: list[str]):
    """peer_vtk's JSON summary of one configuration, or None if it was not timed."""
    if c not in m.vtk_runs:
        return None
    s = pv.summarise_config(c, m.vtk_runs[c], m.sl_runs[c], smallest, m.step_check.get(c),
                            warnings)
    return s[2] if s else None


def median_segments(runs) -> float:
    """sortlast's segments per frame (its last frame's counter), median over the runs."""
    import statistics
    v = [run.counters.get("segments", math.nan) for run in runs]
    return statistics.median(v) if v else math.nan


def why_rows(a, rows: list[TargetRow], m: pv.Measurements, smallest: float,
             warnings: list[str]):
    """Per target and thread count: the ratio at equal error as the product of the ratio at
    VTK's step and sortlast's gain from its own, coarser step, all from the same rounds."""
    md, data = [], []
    for r in rows:
        for t in a.thread_list:
            d = summary_of(m, r.config(t), smallest, [])  # checked by timing_rows
            e = summary_of(m, r.equal_step(t), smallest, warnings)
            if d is None or e is None:
                continue
            gain = e["sortlast_ms"]["median"] / d["sortlast_ms"]["median"]
            gain_cpu = e["sortlast_cpu_ms"]["median"] / d["sortlast_cpu_ms"]["median"]
            seg = (median_segments(m.sl_runs[r.equal_step(t)])
                   / median_segments(m.sl_runs[r.config(t)]))
            md.append([f"{r.target:.3e}", f"{t}", f"{r.sl.step / r.vtk.step:.2f}",
                       f"{d['vtk_over_sortlast']:.2f}×; "
                       f"{d['cpu_time_ratio_vtk_over_sortlast']:.2f}×",
                       f"{e['vtk_over_sortlast']:.2f}×; "
                       f"{e['cpu_time_ratio_vtk_over_sortlast']:.2f}×",
                       f"{gain:.2f}×; {gain_cpu:.2f}×", f"{seg:.2f}"])
            data.append({"target_rmse": r.target, "threads": t,
                         "step_ratio_sortlast_over_vtk": r.sl.step / r.vtk.step,
                         "equal_error": {k: d[k] for k in (
                             "vtk_over_sortlast", "cpu_time_ratio_vtk_over_sortlast")},
                         "sortlast_gain_from_its_step": gain,
                         "sortlast_gain_from_its_step_cpu": gain_cpu,
                         "segments_ratio": seg, "equal_step_at_vtk_step": e})
    return md, data


def cost_fits(a, m: pv.Measurements) -> tuple[list[str], dict]:
    """One-thread CPU ms per frame fitted as fixed + per-work: sortlast against its segments,
    VTK against 1 / step (its samples per ray), least squares over the configurations timed.
    The fixed part is what a coarser step cannot save."""
    import numpy as np
    sl, vt = [], []
    for c, runs in m.sl_runs.items():
        if c.threads != 1 or not runs:
            continue
        cpu = [f.cpu_ms for run in runs for f in run.timed(1) if f.cpu_ms is not None]
        if cpu:
            sl.append((median_segments(runs) / 1e6, float(np.median(cpu)), c.sl_step))
    for c, runs in m.vtk_runs.items():
        if c.threads != 1 or not runs:
            continue
        vt.append((1 / c.step, float(np.median([x[0] * x[2] for fr in runs for x in fr[1:]])),
                   c.step))
    lines, data = [], {}
    for who, pts, unit, per in (("sortlast", sl, "M segments", "per M segments"),
                                ("VTK", vt, "1/step", "per unit of 1/step (voxel⁻¹)")):
        steps = sorted({p[2] for p in pts})
        if len(steps) < 2:
            continue
        x, y = np.array([p[0] for p in pts]), np.array([p[1] for p in pts])
        slope, fixed = np.polyfit(x, y, 1)
        data[who] = {"fixed_cpu_ms": float(fixed), "slope_cpu_ms": float(slope), "x": unit,
                     "points": [list(p) for p in pts]}
        by_step = {st: float(np.mean([p[1] for p in pts if p[2] == st])) for st in steps}
        shares = ", ".join(f"{fixed / by_step[st]:.0%} at step {st:g}" for st in reversed(steps))
        lines.append(f"- {who}, 1 thread: CPU ms per frame ≈ {fixed:.0f} + {slope:.0f} {per} "
                     f"(least squares over {len(pts)} configurations, steps "
                     f"{', '.join(f'{st:g}' for st in steps)}); the fixed part is {shares} "
                     f"of the frame")
    return lines, data


def study_json(st: Study) -> dict:
    return {"size": size_text(st.size), "reference_s": st.reference_s,
            "reference_change": st.reference_change,
            "curves": {who: [vars(p) for p in st.points(who)] for who in st.curves}}


def floor_lines(study: Study) -> list[str]:
    out = []
    for who in ("vtk", "sortlast"):
        d = study.declared(who)
        best = min(d, key=lambda p: p.rmse)
        finest = d[-1]
        out.append(f"- {who}: smallest RMSE over the declared steps {best.rmse:.3e} (step "
                   f"{best.step:g}; {best.rmse_off_centre:.3e} without the {2 * CROSS_HALF + 1}"
                   f"-pixel band of the centre row and column, where VTK shows a dark cross); "
                   f"at the finest step {finest.step:g}: {finest.rmse:.3e}, max abs "
                   f"{finest.max_abs:.3f} ({finest.max_8bit}/255)")
    return out


def report(a, header, scene, studies, how, dropped, md_rows, warnings, plot_path,
           frames_scenes: SortlastScenes, why_md: list, fit_lines: list[str]) -> str:
    st = studies[0]
    lines = ["# Peer comparison at equal error: VTK vtkFixedPointVolumeRayCastMapper vs "
             "sortlast", ""]
    lines.append(f"- {header['date']}; git {header['git']}; {header['host_cpus']} CPUs "
                 f"({header['cpu']}); load average {header['loadavg_start'][0]} at start, "
                 f"{header['loadavg_end'][0]} at end{bl.latency_words(header)}; wall time "
                 f"{header['wall_s']:.0f} s")
    lines.append(f"- VTK {scene.version} (PyPI wheel, {scene.window_class}); sortlast binary "
                 f"sha256 {header['sortlast'].get('sha256_16')}…")
    lines.append(f"- command: `{header['command']}`")
    if a.quick:
        lines.append("- **--quick: a smoke test at tiny sizes, not the benchmark**")
    lines.append(f"- reference: sortlast.render_reference, sub-step {a.reference_step:g} voxel; "
                 + "; ".join(f"{size_text(s.size)} in {s.reference_s:.0f} s"
                             + (f", halving the sub-step changes it by at most "
                                f"{s.reference_change:.1e}" if s.reference_change is not None
                                else "") for s in studies))
    lines.append(f"- error: RMSE / max abs of each renderer's 8-bit RGB (/255) at azimuth 0 "
                 f"against the reference's colour clamped to [0, 1], all pixels; study at "
                 f"{size_text(st.size)}, timing at {a.size}")
    lines.append(f"- targets: {how}; steps: largest declared step meeting the target, refined "
                 f"by {a.bisect} bisection(s) in log-step (≥: met at the coarsest declared step)")
    if frames_scenes.copies:
        lines.append("- sortlast at steps above the scene's ghost layer (which it refuses): "
                     + ", ".join(f"`{p}` (render@ghost {g})"
                                 for g, p in sorted(frames_scenes.copies.items())))
    lines.append(f"- timing: {a.frames} frames per run (first discarded), camera turning "
                 f"{a.azimuth_increment:g}° per frame; {a.rounds} interleaved round(s); ratio of "
                 f"pooled medians, per-round range in brackets")
    for w in warnings:
        lines.append(f"- **warning: {w}**")
    lines += ["", "## Error against step", ""]
    lines += curve_lines(studies, a, scene.smallest)
    lines += [""] + floor_lines(st) + shape_lines(studies)
    lines.append(f"- plot: {plot_path}")
    extra = {who: [p for p in st.points(who) if not p.declared] for who in ("vtk", "sortlast")}
    for who, pts in extra.items():
        if pts:
            lines.append(f"- {who} bisection steps: " + ", ".join(
                f"{p.step:g} → {p.rmse:.3e}" for p in pts))
    lines += ["", "## Time at equal error", ""]
    for d in dropped:
        lines.append(f"- **target {d}**")
    lines.append(bl.markdown_table(MD_COLUMNS, md_rows))
    if why_md:
        lines += ["", "## Why: the ratio at equal error = the ratio at VTK's step × sortlast's "
                  "gain from its coarser step", "",
                  "Both renderers also timed at VTK's step in the same rounds. Medians of "
                  "wall time; after ';' of CPU time per frame (less sensitive to the "
                  "machine's other work).", ""]
        lines.append(bl.markdown_table(WHY_COLUMNS, why_md))
        lines += [""] + fit_lines
    return "\n".join(lines)


# ---------------------------------------------------------------- main

def main(argv=None) -> int:
    a = parse_args(argv)
    t_start = time.perf_counter()
    if not pv.check_inputs(a):
        return 2
    sortlast = import_sortlast()
    header = bl.machine_header()
    header["sortlast"] = bl.describe_binary(a.sortlast)
    binary = a.sortlast if a.no_copy else bl.snapshot_binary(a.sortlast)
    bl.probe_into(header, "start", binary)
    scene = pv.load_scene(a, header)
    try:
        frames = Frames(a, sortlast, scene, binary, SortlastScenes(a.scene, a.out_dir))
        study, reference = error_study(a, frames, a.error_wh, check=False)
        studies = [study]
        if a.check_wh:
            studies.append(error_study(a, frames, a.check_wh, check=True)[0])
        targets, how = choose_targets(a, study)
        bl.log(f"targets {', '.join(f'{t:.3e}' for t in targets)} ({how})")
        rows, dropped, choices = [], [], []
        for t in targets:
            v = step_for_target(a, frames, study, reference, "vtk", t)
            s = step_for_target(a, frames, study, reference, "sortlast", t)
            choices += [c for c in (v, s) if c.point]
            if v.step is None or s.step is None:
                who = " and ".join(c.who for c in (v, s) if c.step is None)
                dropped.append(f"{t:.3e} dropped: {who} reaches it at no declared step")
                continue
            bl.log(f"target {t:.3e}: VTK step {v.step:g}, sortlast step {s.step:g}")
            rows.append(TargetRow(t, v, s, frames.scenes.for_step(s.step),
                                  frames.scenes.for_step(v.step)))
        scene.set_size(a.width, a.height)
        configs = ([] if a.study_only else
                   list(dict.fromkeys(c for r in rows for t in a.thread_list
                                      for c in (r.config(t), r.equal_step(t)))))
        m = pv.timed_rounds(a, scene, binary, configs)
    except bl.BenchError as e:
        print(f"peer_error: {e}", file=sys.stderr)
        return 1
    header["loadavg_end"] = [round(x, 2) for x in os.getloadavg()]
    bl.probe_into(header, "end", binary)
    header["wall_s"] = time.perf_counter() - t_start
    warnings = []
    if bl.describe_binary(a.sortlast) != header["sortlast"]:
        warnings.append(f"{a.sortlast} changed during the run (rebuilt?)"
                        + ("" if a.no_copy else ": this report measured the copy taken at the "
                           "start"))
    if not rows:
        warnings.append("no target both renderers reach: nothing timed")
    if a.study_only:
        warnings.append("--study-only: the error study alone, nothing timed")
    md_rows, csv_rows, timing = timing_rows(a, rows, m, scene.smallest, warnings)
    why_md, why = why_rows(a, rows, m, scene.smallest, warnings)
    fit_lines, fits = cost_fits(a, m)
    plot_path = a.out_dir / "error_vs_step.png"
    plot(studies, targets, choices, plot_path)
    md = report(a, header, scene, studies, how, dropped, md_rows, warnings, plot_path,
                frames.scenes, why_md, fit_lines)
    data = {"benchmark": "peer_error", "header": header,
            "settings": {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(a).items()
                         if k not in ("out",)},
            "studies": [study_json(s) for s in studies], "targets": targets,
            "targets_how": how, "dropped": dropped, "timing": timing, "why": why, "cost_fits": fits,
            "warnings": warnings}
    print(md)
    try:
        bl.write_outputs(a.out, md, bl.csv_text(CSV_COLUMNS, csv_rows), data)
    except bl.BenchError as e:
        print(f"peer_error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
