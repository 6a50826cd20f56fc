#!/usr/bin/env python3
"""Peer comparison: VTK's CPU ray caster against sortlast on the Debian head CT.

The peer scene (reproduced here in VTK, and in sortlast by experiments/scenes/default.xml):
  volume     Cranium.inv3 (Debian invesalius-examples): int16 HU, 256x256x108 (x fastest),
             spacing 0.9570312 x 0.9570312 x 1.5 mm, origin 0; face +y, superior +z
  TF         three tents over HU, centre/half-width/peak opacity/colour:
             -500/100/0.15/(0.9,0.7,0.6), 300/100/0.15/(1,0.9,0.8), 1200/100/0.15/(1,1,1),
             colour constant over each tent; opacity per 1.0 mm of path
  shading    ambient 0.2, diffuse 0.7, specular 0.2, power 20, one white headlight; trilinear
  camera     perspective, 30 deg vertical view angle, 1024x768, focal point at the volume centre
             (122.0215, 122.0215, 80.25) mm, eye (122.0215, 671.8959, 80.25), view-up +z;
             the camera turns 1 deg in azimuth between timed frames
  step       0.5 and 0.25 x the smallest spacing (0.4785156 and 0.2392578 mm)

VTK side: vtkFixedPointVolumeRayCastMapper (sample distance fixed: auto-adjust off, interactive
sample distance = sample distance, image sample distance 1), thread count set with
mapper.SetNumberOfThreads (its vtkMultiThreader), rendered offscreen through EGL (Mesa,
surfaceless) by the PyPI wheel; no X server is needed. sortlast side:
  build/sortlast render experiments/scenes/default.xml --step S --threads T --frames N
      --azimuth-increment 1
Both render N frames per run, the first discarded as warm-up. Runs are interleaved in one
process: every round visits each (step, threads) configuration once, running VTK and sortlast
back to back (which goes first alternates), so machine noise hits both alike.

Before the timed rounds, an untimed pass writes the first frame (azimuth 0) of each step as
PNG to --out-dir: vtk_step<S>.png, sortlast_step<S>.png and compare_step<S>.png (VTK |
sortlast | 4x absolute difference), and reports mean brightness and differences.

  .venv/bin/pip install -r requirements-bench.txt
  .venv/bin/python -m experiments.bench.peer_vtk --frames 6 --rounds 2 --out-dir out/peer
  .venv/bin/python -m experiments.bench.peer_vtk --quick          # smoke test, 256x192

The comparison at equal image error (each renderer at the step reaching a target RMSE against
the reference solver) is peer_error.py, built on this module.
"""
from __future__ import annotations

import math
import os
import plistlib
import resource
import shlex
import struct
import sys
import tarfile
import time
import zlib
from dataclasses import asdict, dataclass
from pathlib import Path

from experiments.bench import benchlib as bl

CRANIUM = Path("/usr/share/doc/invesalius-examples/examples/Cranium.inv3")
# (centre HU, half-width HU, peak opacity, colour)
TENTS = [(-500.0, 100.0, 0.15, (0.9, 0.7, 0.6)),
         (300.0, 100.0, 0.15, (1.0, 0.9, 0.8)),
         (1200.0, 100.0, 0.15, (1.0, 1.0, 1.0))]
AMBIENT, DIFFUSE, SPECULAR, POWER = 0.2, 0.7, 0.2, 20.0
VIEW_ANGLE = 30.0
EYE_DISTANCE = 671.8959 - 122.0215  # mm, on +y from the volume centre


def need_numpy_vtk():
    """Imports numpy and vtk, or exits telling how to install them."""
    req = bl.REPO / "requirements-bench.txt"
    try:
        import numpy as np  # noqa: F401
    except ImportError:
        print(f"peer_vtk: numpy is missing: {bl.REPO / '.venv/bin/pip'} install -r {req}",
              file=sys.stderr)
        sys.exit(2)
    # The PyPI wheel picks its OpenGL window class at run time; without an X server EGL works
    # (Mesa, surfaceless). Set here, before vtk is imported, unless the user chose another.
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    # Mesa's llvmpipe rasterises only the final textured quad: keep its thread pool out of the way.
    os.environ.setdefault("LP_NUM_THREADS", "1")
    try:
        from vtkmodules.vtkCommonCore import vtkVersion  # noqa: F401
        import vtkmodules.vtkRenderingOpenGL2  # noqa: F401  (the OpenGL back end)
        import vtkmodules.vtkRenderingVolumeOpenGL2  # noqa: F401
        import vtkmodules.vtkRenderingVolume  # noqa: F401
    except ImportError as e:
        print(f"peer_vtk: VTK is missing ({e}). Install the benchmark requirements into the "
              f"project venv:\n  {bl.REPO / '.venv/bin/pip'} install -r {req}\nand run this "
              f"script with {bl.REPO / '.venv/bin/python'}", file=sys.stderr)
        sys.exit(2)


# ---------------------------------------------------------------- data

def load_inv3(path: Path):
    """(array [z, y, x] int16, spacing (x, y, z) mm) from an InVesalius 3 project (gzip tar)."""
    import numpy as np
    with tarfile.open(path, "r:*") as tar:
        members = {Path(m.name).name: m for m in tar.getmembers() if m.isfile()}
        if "main.plist" not in members:
            raise bl.BenchError(f"{path}: no main.plist (not an InVesalius 3 project)")
        plist = plistlib.loads(tar.extractfile(members["main.plist"]).read())
        matrix = plist["matrix"]
        shape = [int(x) for x in matrix["shape"]]  # numpy order [nz, ny, nx]
        dtype = np.dtype(matrix["dtype"]).newbyteorder("<")  # raw file is little-endian
        name = matrix.get("filename", "matrix.dat")
        raw = tar.extractfile(members[name]).read()
    expected = math.prod(shape) * dtype.itemsize
    if len(raw) != expected:
        raise bl.BenchError(f"{path}: {name} holds {len(raw)} bytes, shape {shape} {dtype} needs "
                            f"{expected}")
    arr = np.frombuffer(raw, dtype=dtype).reshape(shape).astype(np.int16)
    spacing = tuple(float(s) for s in plist["spacing"])
    return arr, spacing


# ---------------------------------------------------------------- PNG (stdlib writer)

def write_png(path: Path, rgb) -> None:
    """rgb: uint8 array (h, w, 3), row 0 at the top."""
    import numpy as np
    rgb = np.ascontiguousarray(rgb, dtype=np.uint8)
    h, w, _ = rgb.shape
    rows = b"".join(b"\x00" + rgb[y].tobytes() for y in range(h))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(
            ">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(rows, 6)) + chunk(b"IEND", b""))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(png)


def read_png(path: Path):
    """uint8 (h, w, 3), row 0 at the top (through VTK's reader)."""
    from vtkmodules.vtkIOImage import vtkPNGReader
    from vtkmodules.util.numpy_support import vtk_to_numpy
    r = vtkPNGReader()
    r.SetFileName(str(path))
    r.Update()
    img = r.GetOutput()
    w, h, _ = img.GetDimensions()
    a = vtk_to_numpy(img.GetPointData().GetScalars())
    c = a.shape[1] if a.ndim == 2 else 1
    a = a.reshape(h, w, c)[::-1]
    if c == 1:
        a = a.repeat(3, axis=2)
    return a[:, :, :3].copy()


# ---------------------------------------------------------------- the VTK scene

def vtk_image(arr, spacing):
    """(the volume as vtkImageData, the flat scalars it borrows: keep them alive with it)."""
    import numpy as np
    from vtkmodules.util.numpy_support import numpy_to_vtk
    from vtkmodules.vtkCommonCore import VTK_SHORT
    from vtkmodules.vtkCommonDataModel import vtkImageData

    nz, ny, nx = arr.shape
    scalars = np.ascontiguousarray(arr).ravel()  # x fastest
    img = vtkImageData()
    img.SetDimensions(nx, ny, nz)
    img.SetSpacing(*spacing)
    img.SetOrigin(0.0, 0.0, 0.0)
    img.GetPointData().SetScalars(numpy_to_vtk(scalars, deep=1, array_type=VTK_SHORT))
    return img, scalars


def volume_property():
    """The peer scene's transfer function (TENTS) and shading as a vtkVolumeProperty."""
    from vtkmodules.vtkCommonDataModel import vtkPiecewiseFunction
    from vtkmodules.vtkRenderingCore import vtkColorTransferFunction, vtkVolumeProperty

    opacity = vtkPiecewiseFunction()
    colour = vtkColorTransferFunction()
    for c, hw, peak, rgb in TENTS:
        opacity.AddPoint(c - hw, 0.0)
        opacity.AddPoint(c, peak)
        opacity.AddPoint(c + hw, 0.0)
        colour.AddRGBPoint(c - hw, *rgb)  # constant over the tent's support
        colour.AddRGBPoint(c + hw, *rgb)
    prop = vtkVolumeProperty()
    prop.SetScalarOpacity(opacity)
    prop.SetColor(colour)
    prop.SetScalarOpacityUnitDistance(1.0)  # opacity per 1 mm of path
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOn()
    prop.SetAmbient(AMBIENT)
    prop.SetDiffuse(DIFFUSE)
    prop.SetSpecular(SPECULAR)
    prop.SetSpecularPower(POWER)
    return prop


def ray_cast_mapper(img):
    """vtkFixedPointVolumeRayCastMapper with the sample distance fixed (set by configure)."""
    from vtkmodules.vtkRenderingVolume import vtkFixedPointVolumeRayCastMapper

    m = vtkFixedPointVolumeRayCastMapper()
    m.SetInputData(img)
    m.SetBlendModeToComposite()
    m.AutoAdjustSampleDistancesOff()
    m.LockSampleDistanceToInputSpacingOff()
    m.SetImageSampleDistance(1.0)
    return m


def headlight_renderer(vol):
    """A renderer of `vol` on black, lit by one white headlight."""
    from vtkmodules.vtkRenderingCore import vtkLight, vtkRenderer

    ren = vtkRenderer()
    ren.SetBackground(0.0, 0.0, 0.0)
    ren.AutomaticLightCreationOff()
    light = vtkLight()
    light.SetLightTypeToHeadlight()
    light.SetColor(1.0, 1.0, 1.0)  # diffuse and specular colour only
    # A vtkLight's ambient colour defaults to black, and VTK's volume shader multiplies the
    # material's ambient coefficient by it: without this the 0.2 ambient term would vanish.
    light.SetAmbientColor(1.0, 1.0, 1.0)
    light.SetIntensity(1.0)
    ren.AddLight(light)
    ren.AddVolume(vol)
    return ren


class VtkScene:
    def __init__(self, arr, spacing, width: int, height: int):
        from vtkmodules.vtkCommonCore import vtkVersion
        from vtkmodules.vtkRenderingCore import vtkRenderWindow, vtkVolume

        self.version = vtkVersion.GetVTKVersion()
        nz, ny, nx = arr.shape
        self.image, self._scalars = vtk_image(arr, spacing)
        self.spacing = spacing
        self.centre = tuple((n - 1) * s / 2 for n, s in zip((nx, ny, nz), spacing))
        self.prop = volume_property()
        self.mapper = ray_cast_mapper(self.image)
        vol = vtkVolume()
        vol.SetMapper(self.mapper)
        vol.SetProperty(self.prop)
        self.renderer = ren = headlight_renderer(vol)

        win = vtkRenderWindow()
        win.SetOffScreenRendering(1)
        win.SetMultiSamples(0)
        win.SetSize(width, height)
        win.AddRenderer(ren)
        self.window = win
        self.width, self.height = width, height
        cam = ren.GetActiveCamera()
        cam.SetViewAngle(VIEW_ANGLE)
        cam.SetFocalPoint(*self.centre)
        cam.SetViewUp(0.0, 0.0, 1.0)
        self.set_azimuth(0.0)
        win.Render()  # creates the context
        self.window_class = win.GetClassName()
        caps = win.ReportCapabilities() or ""
        self.gl_renderer = next((ln.split(":", 1)[1].strip() for ln in caps.splitlines()
                                 if "renderer string" in ln.lower()), "?")

    def set_size(self, width: int, height: int) -> None:
        """The image size of the next frames (the error study renders smaller images)."""
        self.window.SetSize(width, height)
        self.width, self.height = width, height

    @property
    def smallest(self) -> float:
        """The smallest voxel spacing, mm: the unit of the benchmark's steps."""
        return min(self.spacing)

    def set_azimuth(self, deg: float) -> None:
        """sortlast's orbit convention: azimuth 0 = eye on +y, offset (-sin a, cos a, 0)."""
        a = math.radians(deg)
        cx, cy, cz = self.centre
        cam = self.renderer.GetActiveCamera()
        cam.SetPosition(cx - EYE_DISTANCE * math.sin(a), cy + EYE_DISTANCE * math.cos(a), cz)
        cam.SetFocalPoint(cx, cy, cz)
        cam.SetViewUp(0.0, 0.0, 1.0)
        cam.OrthogonalizeViewUp()
        self.renderer.ResetCameraClippingRange()

    def configure(self, step_mm: float, threads: int) -> None:
        self.mapper.SetSampleDistance(step_mm)
        self.mapper.SetInteractiveSampleDistance(step_mm)
        self.mapper.SetNumberOfThreads(threads)

    def render(self) -> tuple[float, float, float]:
        """(wall ms, mapper ms, CPU seconds / wall seconds) of one frame."""
        r0 = resource.getrusage(resource.RUSAGE_SELF)
        t0 = time.perf_counter()
        self.window.Render()
        self.window.WaitForCompletion()
        wall = time.perf_counter() - t0
        r1 = resource.getrusage(resource.RUSAGE_SELF)
        cpu = (r1.ru_utime - r0.ru_utime) + (r1.ru_stime - r0.ru_stime)
        return wall * 1e3, self.mapper.GetTimeToDraw() * 1e3, cpu / wall if wall > 0 else math.nan

    def snapshot(self):
        """The last rendered frame as uint8 (h, w, 3), row 0 at the top."""
        from vtkmodules.util.numpy_support import vtk_to_numpy
        from vtkmodules.vtkRenderingCore import vtkWindowToImageFilter
        f = vtkWindowToImageFilter()
        f.SetInput(self.window)
        f.SetInputBufferTypeToRGB()
        f.ReadFrontBufferOff()
        f.ShouldRerenderOff()
        f.Update()
        out = f.GetOutput()
        w, h, _ = out.GetDimensions()
        return vtk_to_numpy(out.GetPointData().GetScalars()).reshape(h, w, 3)[::-1].copy()


# ---------------------------------------------------------------- comparison of the images

def compare_images(vtk_img, sl_img, path: Path) -> dict:
    import numpy as np
    if vtk_img.shape != sl_img.shape:
        return {"error": f"sizes differ: VTK {vtk_img.shape}, sortlast {sl_img.shape}"}
    a = vtk_img.astype(np.float64)
    b = sl_img.astype(np.float64)
    diff = np.abs(a - b)
    fg_a = a.max(axis=2) > 0
    fg_b = b.max(axis=2) > 0
    both = fg_a | fg_b
    comp = np.concatenate([vtk_img, sl_img, np.clip(diff * 4, 0, 255).astype(np.uint8)], axis=1)
    write_png(path, comp)

    def mean_rgb(x, mask):
        return [round(float(v), 1) for v in x[mask].mean(axis=0)] if mask.any() else None

    # centroids of the non-black pixels: a mirror or flip shows up as a moved centroid
    def centroid(mask):
        ys, xs = np.nonzero(mask)
        return [round(float(xs.mean()), 1), round(float(ys.mean()), 1)] if len(xs) else None

    return {
        "vtk_mean_rgb_foreground": mean_rgb(a, both),
        "sortlast_mean_rgb_foreground": mean_rgb(b, both),
        "brightness_ratio_sortlast_over_vtk": (round(float(b[both].mean() / a[both].mean()), 3)
                                               if both.any() and a[both].mean() > 0 else None),
        "mean_abs_diff_foreground": round(float(diff[both].mean()), 2) if both.any() else None,
        "pixels_diff_over_16": round(float((diff.max(axis=2) > 16)[both].mean()), 4)
        if both.any() else None,
        "vtk_coverage": round(float(fg_a.mean()), 4),
        "sortlast_coverage": round(float(fg_b.mean()), 4),
        "vtk_centroid_xy": centroid(fg_a),
        "sortlast_centroid_xy": centroid(fg_b),
        "compare_png": str(path),
    }


# ---------------------------------------------------------------- the benchmark

@dataclass(frozen=True)
class Config:
    step: float  # voxels (of the smallest spacing): VTK's, and sortlast's unless sortlast_step
    threads: int
    # voxels; None = `step`. The equal-error benchmark (peer_error.py) gives each renderer the
    # step at which it reaches a target error.
    sortlast_step: float | None = None
    # None = the benchmark's --scene; a step above the scene's ghost layer needs a copy with a
    # wider one (peer_error.py).
    sortlast_scene: Path | None = None

    @property
    def sl_step(self) -> float:
        """sortlast's step, voxels."""
        return self.step if self.sortlast_step is None else self.sortlast_step

    def label(self) -> str:
        if self.sortlast_step is None:
            return f"step {self.step:g} voxel"
        return f"step VTK {self.step:g} / sortlast {self.sortlast_step:g} voxel"


def sortlast_args(a, c: Config, frames: int) -> list[str]:
    return ["--size", a.size, "--step", f"{c.sl_step:g}", "--step-unit", "voxel",
            "--threads", str(c.threads), "--frames", str(frames),
            "--azimuth-increment", f"{a.azimuth_increment:g}"]


def parse_args(argv):
    """The options, with the quick defaults applied and the lists parsed: a.width, a.height,
    a.step_list (voxels) and a.thread_list."""
    p = bl.render_bench_parser("VTK vtkFixedPointVolumeRayCastMapper vs sortlast on the peer "
                               "head-CT scene, interleaved in one run")
    p.add_argument("--rounds", type=int, default=None,
                   help="interleaved rounds over all configurations (default 2; quick: 1)")
    p.add_argument("--steps", default="0.5,0.25", help="steps in voxels (x smallest spacing)")
    p.add_argument("--threads", default="1,2", help="thread counts")
    p.add_argument("--azimuth-increment", type=float, default=1.0, help="degrees between frames")
    p.add_argument("--scene", type=Path, default=bl.DEFAULT_SCENE, help="sortlast scene XML")
    p.add_argument("--inv3", type=Path, default=CRANIUM, help="the Cranium.inv3 project")
    p.add_argument("--out-dir", type=Path, default=bl.REPO / "out" / "peer",
                   help="where the first-frame PNGs go")
    p.add_argument("--no-images", action="store_true", help="skip the untimed image pass")
    p.add_argument("--no-unshaded", action="store_true",
                   help="image pass: skip the unshaded pair (shading off on both sides)")
    p.add_argument("--quick", action="store_true", help="smoke test: 256x192, 3 frames, 1 round")
    a = p.parse_args(argv)
    a.rounds = a.rounds if a.rounds is not None else (1 if a.quick else 2)
    bl.apply_quick_defaults(p, a)
    if a.frames < 2:
        p.error("--frames must be >= 2 (the first is a warm-up)")
    try:
        a.width, a.height = (int(x) for x in a.size.lower().split("x"))
        a.step_list = [float(x) for x in a.steps.split(",") if x.strip()]
        a.thread_list = [int(x) for x in a.threads.split(",") if x.strip()]
    except ValueError as e:
        p.error(str(e))
    return a


def check_inputs(a) -> bool:
    """numpy, VTK (or exit), the sortlast binary and the head CT project; False after saying
    what is missing."""
    need_numpy_vtk()
    try:
        bl.check_sortlast(a.sortlast)
    except bl.BenchError as e:
        print(f"peer_vtk: {e}", file=sys.stderr)
        return False
    if not a.inv3.exists():
        print(f"peer_vtk: {a.inv3} is missing (Debian package invesalius-examples)",
              file=sys.stderr)
        return False
    return True


def load_scene(a, header: dict) -> VtkScene:
    """The head CT in a VTK scene; its versions and window go into `header`."""
    bl.log(f"loading {a.inv3}")
    arr, spacing = load_inv3(a.inv3)
    bl.log(f"  {arr.shape[2]}x{arr.shape[1]}x{arr.shape[0]} int16, spacing {spacing}, "
           f"HU {int(arr.min())}..{int(arr.max())}")
    scene = VtkScene(arr, spacing, a.width, a.height)
    header.update({"vtk": scene.version, "vtk_window": scene.window_class,
                   "gl_renderer": scene.gl_renderer,
                   "VTK_DEFAULT_OPENGL_WINDOW": os.environ.get("VTK_DEFAULT_OPENGL_WINDOW"),
                   "LP_NUM_THREADS": os.environ.get("LP_NUM_THREADS")})
    bl.log(f"VTK {scene.version}, {scene.window_class} ({scene.gl_renderer}); volume centre "
           f"{tuple(round(x, 4) for x in scene.centre)} mm")
    return scene


def image_pair(a, scene: VtkScene, binary: Path, s: float, shaded: bool) -> tuple[str, dict]:
    """The first frame (azimuth 0) at step `s` from both renderers, written and compared."""
    threads = max(a.thread_list)
    tag = f"step{s:g}" + ("" if shaded else "_unshaded")
    scene.prop.SetShade(1 if shaded else 0)
    scene.configure(s * scene.smallest, threads)
    scene.set_azimuth(0.0)
    scene.render()
    vtk_img = scene.snapshot()
    vpath = a.out_dir / f"vtk_{tag}.png"
    write_png(vpath, vtk_img)
    spath = a.out_dir / f"sortlast_{tag}.png"
    spath.parent.mkdir(parents=True, exist_ok=True)
    bl.run_sortlast(binary, a.scene, sortlast_args(a, Config(s, threads), 1) +
                    ["--shading", "on" if shaded else "off", "--out-png", str(spath)])
    stats = compare_images(vtk_img, read_png(spath), a.out_dir / f"compare_{tag}.png")
    bl.log(f"  {tag}: wrote {vpath}, {spath}; {stats}")
    return f"{s:g}" + ("" if shaded else " unshaded"), {
        "vtk_png": str(vpath), "sortlast_png": str(spath), **stats}


def image_pass(a, scene: VtkScene, binary: Path) -> dict:
    """Untimed: the first frame of each step, both renderers; also unshaded (classification and
    compositing alone) unless --no-unshaded, which separates differences of the transfer function
    / opacity correction from those of the shading. BenchError if sortlast fails."""
    images = {}
    if a.no_images:
        return images
    for s in a.step_list:
        for shaded in ((True,) if a.no_unshaded else (True, False)):
            key, stats = image_pair(a, scene, binary, s, shaded)
            images[key] = stats
    scene.prop.SetShade(1)
    return images


def run_vtk(a, scene: VtkScene, c: Config) -> list:
    """One VTK run of a.frames frames: per frame (wall ms, mapper ms, cpu/wall)."""
    scene.configure(c.step * scene.smallest, c.threads)
    frames = []
    for f in range(a.frames):
        scene.set_azimuth(f * a.azimuth_increment)
        frames.append(scene.render())
    bl.log("    VTK      " + ", ".join(f"{x[0]:.0f}" for x in frames[1:])
           + f" ms (warm-up {frames[0][0]:.0f}; CPU/wall "
           + f"{sum(x[2] for x in frames[1:]) / (len(frames) - 1):.2f})")
    return frames


def run_sortlast_frames(a, binary: Path, c: Config):
    """One sortlast run of a.frames frames (BenchError if it renders another number)."""
    run = bl.run_sortlast(binary, c.sortlast_scene or a.scene, sortlast_args(a, c, a.frames))
    if len(run.frames) != a.frames:
        raise bl.BenchError(f"asked for {a.frames} frames, got "
                            f"{len(run.frames)}: {shlex.join(run.argv)}")
    cw = [x for x in run.cpu_per_wall_frames(1) if x == x]
    bl.log("    sortlast " + ", ".join(f"{f.ms:.0f}" for f in run.frames[1:])
           + f" ms (warm-up {run.frames[0].ms:.0f}"
           + (f"; CPU/wall {sum(cw) / len(cw):.2f})" if cw else ")"))
    return run


@dataclass
class Measurements:
    vtk_runs: dict   # per config, per round: list of (wall ms, mapper ms, cpu/wall)
    sl_runs: dict    # per config, per round: SortlastRun
    step_check: dict  # per config: the step sortlast printed, mm


def timed_rounds(a, scene: VtkScene, binary: Path, configs: list[Config]) -> Measurements:
    """Every round visits each configuration once, VTK and sortlast back to back (which goes
    first alternates). Ctrl-C keeps what was measured; BenchError if sortlast fails."""
    m = Measurements({c: [] for c in configs}, {c: [] for c in configs}, {})
    total = a.rounds * len(configs)
    k = 0
    try:
        for r in range(a.rounds):
            for i, c in enumerate(bl.rotated(configs, r)):
                k += 1
                vtk_first = (r + i) % 2 == 0
                bl.log(f"[{k}/{total}] round {r + 1}: {c.label()}, {c.threads} "
                       f"thread(s); {'VTK first' if vtk_first else 'sortlast first'}")
                for who in (("vtk", "sortlast") if vtk_first else ("sortlast", "vtk")):
                    if who == "vtk":
                        m.vtk_runs[c].append(run_vtk(a, scene, c))
                    else:
                        run = run_sortlast_frames(a, binary, c)
                        m.sl_runs[c].append(run)
                        m.step_check[c] = run.step_mm
    except KeyboardInterrupt:
        print("peer_vtk: interrupted; summarising what was measured", file=sys.stderr)
    return m


def sortlast_rounds_json(runs) -> list[dict]:
    return [{"argv": run.argv, "frames_ms": [f.ms for f in run.frames],
             "counters_last_frame": run.counters, "peak_mib": run.peak_mib,
             "process_cpu_s": run.cpu_s, "process_wall_s": run.wall_s,
             "render": run.lines.get("render")} for run in runs]


def summarise_config(c: Config, vtk_runs: list, sl_runs: list, smallest: float, sl_step,
                     warnings: list[str]):
    """(Markdown row, CSV row, JSON object) of one configuration over the rounds both renderers
    finished, or None when there is none; a step mismatch goes into `warnings`."""
    v_rounds = [[x[0] for x in frames[1:]] for frames in vtk_runs]
    s_rounds = [[f.ms for f in run.timed(1)] for run in sl_runs]
    n = min(len(v_rounds), len(s_rounds))
    v_rounds, s_rounds, vtk_runs, sl_runs = v_rounds[:n], s_rounds[:n], vtk_runs[:n], sl_runs[:n]
    if n == 0:
        return None
    v = bl.Summary.of(x for rr in v_rounds for x in rr)
    s = bl.Summary.of(x for rr in s_rounds for x in rr)
    vm = bl.Summary.of(x[1] for frames in vtk_runs for x in frames[1:])
    vcpu = bl.Summary.of(x[2] for frames in vtk_runs for x in frames[1:])
    segs = bl.Summary.of(f.msegs_per_s for run in sl_runs for f in run.timed(1))
    scpu = bl.Summary.of(x for run in sl_runs for x in run.cpu_per_wall_frames(1))
    ratio, per_round = bl.ratio_summary(v_rounds, s_rounds)
    # CPU time per frame (core-ms): less sensitive than wall time to being descheduled by
    # other work on a shared machine; sortlast's is the 'cpu X ms' it prints per frame
    v_cpu_rounds = [[x[0] * x[2] for x in frames[1:]] for frames in vtk_runs]
    s_cpu_rounds = [[f.cpu_ms for f in run.timed(1) if f.cpu_ms is not None] for run in sl_runs]
    v_cpu = bl.Summary.of(x for rr in v_cpu_rounds for x in rr)
    s_cpu = bl.Summary.of(x for rr in s_cpu_rounds for x in rr)
    cpu_ratio, _ = bl.ratio_summary(v_cpu_rounds, s_cpu_rounds)
    step_mm = c.step * smallest
    sl_mm = c.sl_step * smallest
    if sl_step is not None and abs(sl_step - sl_mm) > 1e-3 * sl_mm + 5e-5:
        warnings.append(f"{c.label()}: sortlast printed step {sl_step:g} mm, asked for "
                        f"{sl_mm:.7g} mm")
    row_md = [f"{step_mm:.7g}", f"{c.threads}", v.fmt(0), s.fmt(0), f"{ratio:.2f}×",
              f"[{per_round.lo:.2f}–{per_round.hi:.2f}]", f"{vcpu.median:.2f}",
              f"{scpu.median:.2f}", f"{v_cpu.median:.0f} / {s_cpu.median:.0f}"
              if s_cpu.n else "–", f"{cpu_ratio:.2f}×" if s_cpu.n else "–",
              f"{vm.median:.0f}", f"{segs.median:.0f}", f"{v.n}/{s.n}"]
    row_csv = [c.step, step_mm, c.threads, v.n, v.median, v.lo, v.hi, s.n, s.median,
               s.lo, s.hi, ratio, per_round.lo, per_round.hi, vcpu.median, scpu.median,
               v_cpu.median, s_cpu.median, cpu_ratio, vm.median, segs.median]
    data = {"step_voxel": c.step, "step_mm": step_mm, "threads": c.threads,
            "sortlast_step_voxel": c.sl_step, "sortlast_step_mm": sl_step,
            "vtk_ms": asdict(v), "sortlast_ms": asdict(s),
            "vtk_over_sortlast": ratio, "per_round_ratio": asdict(per_round),
            "vtk_mapper_ms": asdict(vm), "vtk_cpu_over_wall": asdict(vcpu),
            "sortlast_cpu_over_wall": asdict(scpu),
            "vtk_cpu_ms": asdict(v_cpu), "sortlast_cpu_ms": asdict(s_cpu),
            "cpu_time_ratio_vtk_over_sortlast": cpu_ratio,
            "sortlast_msegments_per_s": asdict(segs),
            "vtk_rounds_ms": [[round(x[0], 2) for x in fr] for fr in vtk_runs],
            "sortlast_rounds": sortlast_rounds_json(sl_runs)}
    return row_md, row_csv, data


def report_header_lines(a, header: dict, scene: VtkScene, first, warnings: list[str]
                        ) -> list[str]:
    """The report's title and its list of how, where and with what it was measured."""
    lines = ["# Peer comparison: VTK vtkFixedPointVolumeRayCastMapper vs sortlast", ""]
    lines.append(f"- {header['date']}; git {header['git']}; {header['host_cpus']} CPUs "
                 f"({header['cpu']}); load average {header['loadavg_start'][0]} at start, "
                 f"{header['loadavg_end'][0]} at end{bl.latency_words(header)}")
    lines.append(f"- VTK {scene.version} (PyPI wheel), offscreen through {scene.window_class} "
                 f"({scene.gl_renderer}); thread count by mapper.SetNumberOfThreads")
    if first:
        lines.append(f"- sortlast: {first.lines.get('render', '?')}")
    lines.append(f"- image {a.size}; {a.frames} frames per run (first discarded), camera turning "
                 f"{a.azimuth_increment:g}° per frame; {a.rounds} round(s), VTK and sortlast "
                 f"back to back per configuration (order alternating)")
    sb = header["sortlast"]
    lines.append(f"- sortlast binary: {sb.get('path')} ({sb.get('bytes')} bytes, built "
                 f"{sb.get('mtime')}, sha256 {sb.get('sha256_16')}…)")
    lines.append(f"- command: `{header['command']}`")
    if a.quick:
        lines.append("- **--quick: a smoke test at a small image size, not the benchmark**")
    for w in warnings:
        lines.append(f"- **warning: {w}**")
    lines.append("")
    return lines


def image_lines(a, images: dict) -> list[str]:
    """The image pass's section of the report (none without images)."""
    if not images:
        return []
    lines = ["", f"First frame (azimuth 0) of each renderer in {a.out_dir}: "
                 "`vtk_step*.png`, `sortlast_step*.png`, `compare_step*.png` "
                 "(VTK | sortlast | 4×|difference|); `*_unshaded`: both with shading off. "
                 "Means over pixels non-black in either; 8-bit values.", ""]
    img_rows = []
    for s, st in images.items():
        if "error" in st:
            img_rows.append([s, st["error"], "", "", "", "", "", ""])
            continue
        img_rows.append([s, str(st["vtk_mean_rgb_foreground"]),
                         str(st["sortlast_mean_rgb_foreground"]),
                         f"{st['brightness_ratio_sortlast_over_vtk']}",
                         f"{st['mean_abs_diff_foreground']}",
                         f"{100 * st['pixels_diff_over_16']:.1f} %",
                         f"{st['vtk_coverage']:.3f} / {st['sortlast_coverage']:.3f}",
                         f"{st['vtk_centroid_xy']} / {st['sortlast_centroid_xy']}"])
    lines.append(bl.markdown_table(
        ["image", "VTK mean RGB", "sortlast mean RGB", "brightness sortlast/VTK",
         "mean |diff|", "pixels |diff|>16", "coverage VTK / sortlast",
         "centroid x,y VTK / sortlast"], img_rows))
    return lines


CSV_COLUMNS = ["step_voxel", "step_mm", "threads", "vtk_frames", "vtk_ms_median", "vtk_ms_min",
               "vtk_ms_max", "sortlast_frames", "sortlast_ms_median", "sortlast_ms_min",
               "sortlast_ms_max", "vtk_over_sortlast", "ratio_round_min", "ratio_round_max",
               "vtk_cpu_over_wall", "sortlast_cpu_over_wall", "vtk_cpu_ms_median",
               "sortlast_cpu_ms_median", "cpu_time_ratio", "vtk_mapper_ms",
               "sortlast_msegs_per_s"]
MD_COLUMNS = ["Δs (mm)", "threads", "VTK ms median [min–max]", "sortlast ms median [min–max]",
              "VTK / sortlast", "per-round range", "VTK CPU/wall", "sortlast CPU/wall",
              "CPU ms/frame VTK / sortlast", "CPU-time ratio", "VTK mapper ms",
              "sortlast M seg/s", "frames VTK/sortlast"]


def main(argv=None) -> int:
    a = parse_args(argv)
    configs = [Config(s, t) for s in a.step_list for t in a.thread_list]
    if not check_inputs(a):
        return 2
    header = bl.machine_header()
    header["sortlast"] = bl.describe_binary(a.sortlast)
    binary = a.sortlast if a.no_copy else bl.snapshot_binary(a.sortlast)
    bl.probe_into(header, "start", binary)
    scene = load_scene(a, header)
    try:
        images = image_pass(a, scene, binary)
        m = timed_rounds(a, scene, binary, configs)
    except bl.BenchError as e:
        print(f"peer_vtk: {e}", file=sys.stderr)
        return 1
    header["loadavg_end"] = [round(x, 2) for x in os.getloadavg()]
    bl.probe_into(header, "end", binary)
    warnings = []
    if bl.describe_binary(a.sortlast) != header["sortlast"]:
        warnings.append((
            f"{a.sortlast} changed during the run (rebuilt?): "
            + ("numbers may mix builds" if a.no_copy else
               "this report measured the copy taken at the start (hash above)")))

    rows_md, rows_csv, per_config = [], [], []
    for c in configs:
        summary = summarise_config(c, m.vtk_runs[c], m.sl_runs[c], scene.smallest,
                                   m.step_check.get(c), warnings)
        if summary is not None:
            rows_md.append(summary[0])
            rows_csv.append(summary[1])
            per_config.append(summary[2])

    first = next((runs[0] for runs in m.sl_runs.values() if runs), None)
    lines = report_header_lines(a, header, scene, first, warnings)
    lines.append(bl.markdown_table(MD_COLUMNS, rows_md))
    md = "\n".join(lines + image_lines(a, images))
    data = {"benchmark": "peer_vtk", "header": header,
            "settings": {"frames": a.frames, "rounds": a.rounds, "size": a.size,
                         "azimuth_increment": a.azimuth_increment, "scene": str(a.scene),
                         "inv3": str(a.inv3), "quick": a.quick},
            "configs": per_config, "images": images, "warnings": warnings}
    print(md)
    try:
        bl.write_outputs(a.out, md, bl.csv_text(CSV_COLUMNS, rows_csv), data)
    except bl.BenchError as e:
        print(f"peer_vtk: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
