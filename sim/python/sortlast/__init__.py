"""sortlast from Python: the render kernel and the cluster simulator.

Units follow experiments/README.md: lengths in mm, angles in degrees, data values in the
dataset's own units (e.g. Hounsfield units), simulated times in seconds, images as float32
premultiplied RGBA arrays of shape (height, width, 4) with row 0 at the top.

Volumes
    open_dataset(name_or_file, **options) -> Volume (in memory) or VolumeSource (generator)
    Volume.from_array(voxels[z, y, x], spacing=(sx, sy, sz)) -> Volume
    Volume.voxels: numpy view of the C++ voxels (no copy)
Transfer functions and tables
    TransferFunction(points, unit_length_mm), .isosurfaces(...), .preset(name), .load(path)
    PreintegrationTable(tf, step_mm, window).rgba: numpy view (N, N, 4)
Rendering
    render(scene_file, **overrides) -> (image, counters)
    Renderer(scene_file, **overrides).render(threads=None, azimuth=None) -> (image, counters):
        bricks built once for many frames (timing repeats), at the Renderer's thread count and
        view or at the given ones
Simulation
    load_experiment(path, overrides) -> Experiment
    run_experiment(path_or_experiment, ...) -> rows (list of dicts), images on request
    release_kept_scene(): frees the bricks a run_experiment(..., keep_scene=True) kept
    to_dataframe(rows) -> pandas.DataFrame
    compare(measured, results, on, quantity="frame_time_s", out=None) -> pandas.DataFrame:
        measured against simulated per key (also `sortlast compare`; see _compare.py)

Errors in the input raise UserError (a ValueError) whose message names file:line and the
field, as the command line prints it; a broken internal invariant raises RuntimeError.
"""

from ._sortlast import (
    Configuration,
    Experiment,
    ImageBuffer,
    PostClassificationTable,
    PreintegrationTable,
    Renderer,
    TransferFunction,
    UserError,
    Volume,
    VolumeSource,
    dataset_keys,
    image_errors,
    load_experiment,
    memory_latency_ns,
    open_dataset,
    quantize,
    read_exr,
    release_kept_scene,
    render,
    render_reference,
    write_exr,
    write_png,
)
from ._compare import compare
from ._runs import run_experiment, to_dataframe

__all__ = [
    "compare",
    "Configuration",
    "Experiment",
    "ImageBuffer",
    "PostClassificationTable",
    "PreintegrationTable",
    "Renderer",
    "TransferFunction",
    "UserError",
    "Volume",
    "VolumeSource",
    "dataset_keys",
    "image_errors",
    "load_experiment",
    "memory_latency_ns",
    "open_dataset",
    "quantize",
    "read_exr",
    "release_kept_scene",
    "render",
    "render_reference",
    "run_experiment",
    "to_dataframe",
    "write_exr",
    "write_png",
]
