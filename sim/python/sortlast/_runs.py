"""Running experiments from Python: the simulator's runner plus the Python-side conveniences
(a temporary output directory for images, results as a pandas DataFrame)."""

from __future__ import annotations

import json
import os
import tempfile
from typing import Any, Callable, Iterable, Mapping, Optional, Union

from . import _sortlast

Row = dict
Overrides = Union[None, Mapping[str, Any], Iterable[str]]
PathLike = Union[str, "os.PathLike[str]"]


def run_experiment(
    experiment: Union[PathLike, "_sortlast.Experiment"],
    overrides: Overrides = None,
    *,
    out: Optional[PathLike] = None,
    jobs: int = 1,
    resume: bool = False,
    images: Union[bool, Iterable[int]] = False,
    timeline: bool = False,
    force: bool = False,
    progress: Optional[Callable[[dict], None]] = None,
    engine_args: Iterable[str] = (),
    keep_scene: bool = False,
):
    """Simulates every configuration of an experiment, as ``sortlast run`` does.

    experiment: an experiment file, or an Experiment from load_experiment (then overrides must
        be given to load_experiment instead).
    overrides: as ``sortlast run --set``: {"cluster@nodes": 8} or ["cluster@nodes=8"].
    out: results directory (results.csv/json/md, the journal, images/); None writes nothing
        (with images=True a temporary directory holds the frames until they are read).
        A directory that already holds results is refused unless force=True.
    jobs: configurations simulated at once, each in its own forked process (SimGrid runs one
        engine per process).
    resume: continue the interrupted run whose journal is in out, keeping what finished.
    images: also return each configuration's final frame; or a list of configuration indices
        (sweep order) whose frames alone are written and returned (the others' are None).
    timeline: write each configuration's phase intervals and critical path to
        out/timelines/config-<index>.csv (experiments/README.md "Timelines"; needs out;
        `python -m experiments.plotting gantt` draws them).
    progress: called after each configuration with a dict: done, total, index,
        from_journal, elapsed_s and remaining_s (host seconds; remaining_s None while
        unknown) and row (its results row; speedup is filled in only at the end).
        Ctrl-C is noticed between configurations: KeyboardInterrupt stops the run, and the
        journal in out keeps what finished for resume=True.
    engine_args: SimGrid options, e.g. ["--cfg=network/TCP-gamma:0"].
    keep_scene: keep each finished scene, when its dataset is a generator's, for the run's
        next scene or the next run in this process: the same scene takes it, one on the same
        resident bricks with other render parameters (termination, threshold, shading)
        renders on its bricks, any other drops it before building its own. One scene at most
        is kept; release_kept_scene() drops it at once. A file's scene is never kept.

    Returns the rows of results.json (a list of dicts, one per configuration, in sweep order;
    times in simulated seconds, bytes in bytes; see experiments/README.md "Results"), or, with
    images=True, (rows, frames): frames[i] is configuration i's final frame as a float32
    RGBA array (height, width, 4).
    """
    if isinstance(experiment, _sortlast.Experiment):
        if overrides:
            raise ValueError(
                "overrides are applied when an experiment is loaded: pass them to "
                "load_experiment, or pass the experiment's path here"
            )
    else:
        experiment = _sortlast.load_experiment(os.fspath(experiment), overrides)
    image_configs: list[int] = []
    if not isinstance(images, bool):
        image_configs = sorted({int(i) for i in images})
        if not image_configs:
            raise ValueError("images: an empty list of configurations (pass images=False)")
        images = True
    if out is None and timeline:
        raise ValueError("timeline=True needs out: the timelines are files in out/timelines")
    if out is None and images:
        with tempfile.TemporaryDirectory(prefix="sortlast-run-") as tmp:
            return _run(experiment, tmp, jobs, resume, (True, image_configs), timeline, force,
                        progress, engine_args, keep_scene)
    out_dir = "" if out is None else os.fspath(out)
    return _run(experiment, out_dir, jobs, resume, (images, image_configs), timeline, force,
                progress, engine_args, keep_scene)


def _run(experiment, out_dir, jobs, resume, images, timeline, force, progress, engine_args,
         keep_scene):
    """images: (whether frames are written, the configurations whose are; [] = every one)."""
    wanted, only = images
    rows = _sortlast._run_experiment(
        experiment, out_dir, int(jobs), bool(resume), bool(wanted), list(only), bool(timeline),
        bool(force), list(engine_args), progress, bool(keep_scene),
    )
    if not wanted:
        return rows
    frames = [
        _sortlast.read_exr(_sortlast._image_stem(out_dir, i) + ".exr")
        if not only or i in only else None
        for i in range(len(rows))
    ]
    return rows, frames


def to_dataframe(rows: Union[Iterable[Row], Mapping[str, Any], PathLike]):
    """The results as a pandas DataFrame, one row per configuration, columns in results order.

    rows: the list returned by run_experiment, the parsed results.json (its "rows" are used),
    or the path of a results.json file or of the directory holding it. Needs pandas.
    """
    try:
        import pandas
    except ImportError as e:  # pandas is optional for the rest of the package
        raise ImportError("to_dataframe needs pandas: pip install pandas") from e
    if isinstance(rows, (str, os.PathLike)):
        path = os.fspath(rows)
        if os.path.isdir(path):
            path = os.path.join(path, "results.json")
        with open(path, encoding="utf-8") as f:
            rows = json.load(f)
    columns = None
    if isinstance(rows, Mapping):
        columns = rows.get("columns")
        rows = rows["rows"]
    return pandas.DataFrame(list(rows), columns=columns)
