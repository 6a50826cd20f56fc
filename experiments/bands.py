#!/usr/bin/env python3
"""Prediction bands for Table 2: the default prediction of each of the paper's speedups at 64
processors, and how far it moves over the parameters the paper leaves uncertain.

    .venv/bin/python -m experiments.bands [--out report/bands] [--jobs 2]
        [--datasets supernova beetle head] [--single-node single-node-xeon shading-skip]
        [--every-count]

The parameters and their ranges are declared in experiments/README.md, "Paper scenes", from the
paper's text or common practice, not from Table 2. Each uncertain parameter is varied alone
around the default (one at a time), and each variation is one run of the Table 2 experiment at
32 nodes (its four compression x occlusion cells and its own 1-processor reference) into
OUT/runs/DATASET/VARIATION, journaled: an interrupted run, started again with the same
arguments, keeps what had finished. OUT/bands.md and bands.csv hold the table `paper | default
| band min-max | paper inside?` with each band's width, and OUT/bands-DATASET.png the plot.

The same runs test the paper's claims at 64 processors over the band (claim_bands): what
compression and occlusion each gain there, at the default and in every variation, and whether
the claim holds in each. Section 4's single-node figures get bands of their own, over the
single-node scene's uncertain parameters (single_node_groups), with its two claims. With
--every-count, each group also runs at every node count of its experiment (OUT/every-count/),
so that Figures 8-10's claim, occlusion pays at every processor count, is tested in every
variation too (OUT/every_count.csv). The tables are in OUT/bands.md; OUT/claims.csv and
single_node.csv hold them in full.
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional
from xml.etree import ElementTree

import sortlast
from experiments import entry, generated, plotting
from experiments.reportlib import csv_text, markdown_table, write_atomic

REPO = Path(__file__).resolve().parent.parent
NODES = 32  # the paper's 64 processors: 32 dual-processor nodes
# The keys whose values leave the bricks as they are (sim/runner.cpp, bricks_key): the view,
# the cluster, and the render parameters that only the marching reads.
SAME_BRICKS = ("camera@", "cluster@", "render@termination", "render@opacity_threshold")
# The paper's cluster with every flow across one shared 1 Gb/s backbone (the "shared network"
# reading of experiments/README.md, "Paper scenes").
SHARED_PLATFORM = REPO / "platforms" / "paper-cluster-32-shared.xml"

DATASETS = {
    "supernova": "table2-supernova.xml",
    "beetle": "table2-beetle.xml",
    "head": "table2-head.xml",
}

# The one conditions of Table 2's three rows, with the paper's wording.
CELLS = [
    ("lzo", "off", "with compression, without occlusion"),
    ("none", "on", "without compression, with occlusion"),
    ("lzo", "on", "with compression and occlusion"),
]
# The cell Table 2 does not give, which the claims compare the others with.
NEITHER = ("none", "off")

# The claims' criteria, shared with reproduce.py's checks over the node counts: "a 15 % frame
# rate improvement with the addition of compression" read as 15 % +- 7.5 points, and a gain
# "not seen with a bigger dataset" as one below 5 %.
COMPRESSION_ABOUT_15 = (0.075, 0.225)
COMPRESSION_NOT_SEEN = 0.05
# Section 4's single node: "a 7.95 speedup factor" on 8 cores read as at least 7.5, and "a
# speedup factor of approximately 1.5 times" from the shading skip as 1.3 to 1.7.
EIGHT_CORES_AT_LEAST = 7.5
SKIP_ABOUT_15 = (1.3, 1.7)

# Section 4's single-node figures time "a simple scene (256x256x256 voxels and a step size of
# 0.5 voxels)"; the rest of it is assumed (experiments/README.md, "Calibration"). Their
# experiments, each run once per uncertain parameter with its own sweep kept (the core counts;
# interpolation x shading skip), and the names of their runs.
SINGLE_NODE = {"single-node-xeon": "paper-single-node-xeon.xml",
               "shading-skip": "paper-shading-skip.xml"}


@dataclass
class Group:
    """One uncertain parameter, swept over its values in one run (the bricks are built once
    per transfer function of the run, shared by every value that keeps it)."""
    parameter: str       # as experiments/README.md names it
    key: str             # the sweep key
    values: list[str]    # its values in this run
    labels: list[str]    # each value's name in the report

    @property
    def slug(self) -> str:
        return "".join(c if c.isalnum() else "-" for c in self.parameter).strip("-").lower()


def attribute(root: ElementTree.Element, element: str, name: str, default: str) -> str:
    """An attribute of the experiment's first <element> (its default when absent)."""
    found = root.find(element)
    return found.get(name, default) if found is not None else default


def groups(root: ElementTree.Element, voxel_mm: float) -> list[Group]:
    """The uncertain parameters of experiments/README.md, "Paper scenes" (its band column). The
    first group holds the default (its middle value): the default prediction."""
    return view_groups(root) + [
        convention_group(voxel_mm),
        Group("isosurface opacity", "transfer_function@opacity", ["0.08"], ["8 %"]),
    ] + marching_groups() + [
        Group("network model", "cluster@network", ["LV08"], ["LV08"]),
        Group("network sharing", "cluster@platform", [os.fspath(SHARED_PLATFORM)],
              ["one shared 1 Gb/s backbone"]),
        split_group(root),
    ] + occupancy_groups(root)


def view_groups(root: ElementTree.Element) -> list[Group]:
    """Azimuth +-30 degrees (the default in the middle: the default prediction's group) and
    elevation +-20 degrees around the experiment's view."""
    azimuth = float(attribute(root, "camera", "azimuth", "0"))
    elevation = float(attribute(root, "camera", "elevation", "0"))
    az = [f"{azimuth - 30:g}", f"{azimuth:g}", f"{azimuth + 30:g}"]
    el = [f"{elevation - 20:g}", f"{elevation + 20:g}"]
    return [Group("view (azimuth)", "camera@azimuth", az, [f"azimuth {a}" for a in az]),
            Group("view (elevation)", "camera@elevation", el, [f"elevation {e}" for e in el])]


def split_group(root: ElementTree.Element) -> Group:
    """The KD-tree's first cut: "the data subdivision follows a KD-tree pattern alternating the
    splitting dimensions", the first not said. The other two axes first, each followed by the
    rest in cyclic order as the default (xyz) is."""
    default = attribute(root, "cluster", "split_order", "xyz")
    others = [o for o in ("xyz", "yzx", "zxy") if o[0] != default[0]]
    return Group("KD-tree's first cut", "cluster@split_order", others,
                 [f"{o[0]} first ({o})" for o in others])


def marching_groups() -> list[Group]:
    """Whether a ray stops on the shared buffer's opacity too, and the opaque level."""
    return [Group("termination", "render@termination", ["combined"], ["combined"]),
            Group("opaque level", "render@opacity_threshold", ["0.95", "1"], ["0.95", "1"])]


def occupancy_groups(root: ElementTree.Element) -> list[Group]:
    """The beetle stand-in's height (`fill`, kernel/data/generators/README.md): from the
    generator's default (0.45 of the box) to 0.76, the real scan's 832 x 832 x 494 aspect in
    cubic voxels."""
    dataset = root.find("dataset")
    if dataset is None or dataset.get("generator") != "beetle" or dataset.get("fill"):
        return []
    return [Group("beetle occupancy", "dataset@fill", ["0.76"], ["fill 0.76 (the scan's aspect)"])]


def convention_group(voxel_mm: float) -> Group:
    """Opacity per voxel and per mm: one value where the voxel is 1 mm."""
    voxel = f"{voxel_mm:.9g}"
    if voxel == "1":
        return Group("opacity convention", "transfer_function@unit_length", ["1"],
                     ["per voxel (= per mm)"])
    return Group("opacity convention", "transfer_function@unit_length", [voxel, "1"],
                 ["per voxel", "per mm"])


def step_in_voxels(root: ElementTree.Element, xml: Path) -> float:
    """The render step in voxels (the per-voxel opacity convention needs the voxel)."""
    if attribute(root, "render", "step_unit", "voxel") != "voxel":
        raise ValueError(f"{xml}: render@step_unit must be voxel for the per-voxel band")
    return float(attribute(root, "render", "step", "0.5"))


def group_experiment(xml: Path, group: Group, path: Path) -> Path:
    """The Table 2 experiment with its sweep replaced by 32 nodes x compression x occlusion x
    the group's values."""
    return generated.with_sweep(xml, [("cluster@nodes", [str(NODES)]),
                                      ("compositing@compression", ["none", "lzo"]),
                                      ("occlusion@enabled", ["off", "on"]),
                                      (group.key, group.values)], path)


def quick_overrides(root: ElementTree.Element) -> list[str]:
    """--quick: the reduced sizes of `reproduce.py --quick` (the numbers mean nothing)."""
    out = ["image@width=64", "image@height=48"]
    if root.find("dataset").get("generator"):
        out += ["dataset@size=96", "render@brick_size=8"]
    return out


def run_journaled(xml: Path, make: Callable[[Path], Path], experiment: Path, run_dir: Path,
                  what: str, jobs: int, quick: bool) -> list[dict]:
    """The rows of the experiment `make` writes to `experiment` (from `xml`), run into
    `run_dir` through its journal, or read from there if that run finished; `what` is the
    progress line."""
    if (run_dir / "results.json").exists():
        return plotting.load_results(run_dir)["rows"]
    print(f"  {what}", file=sys.stderr, flush=True)
    swept = make(experiment)
    overrides = quick_overrides(ElementTree.parse(xml).getroot()) if quick else None
    return sortlast.run_experiment(swept, overrides, out=run_dir, jobs=jobs,
                                   resume=(run_dir / "journal.jsonl").exists(), keep_scene=True)


def run_group(xml: Path, group: Group, out: Path, jobs: int, quick: bool) -> list[dict]:
    return run_journaled(xml, lambda path: group_experiment(xml, group, path),
                         out / "experiments" / f"{xml.stem}-{group.slug}.xml",
                         out / "runs" / xml.stem / group.slug,
                         f"{xml.stem}: {group.parameter} = {' '.join(group.labels)}", jobs, quick)


def default_value(first: Group) -> str:
    """The default's value: the middle one of the first group's."""
    return first.values[len(first.values) // 2]


def labelled(all_groups: list[Group], rows_of: dict[str, list[dict]],
             of: Callable[[list[dict], str, str], Any]) -> list[tuple[str, Any]]:
    """`of(rows, key, value)` for every value of every group, labelled "parameter: value", in
    the groups' order, the default (the first group's default_value) first as "default"."""
    first = all_groups[0]
    out: list[tuple[str, Any]] = []
    for g in all_groups:
        for value, label in zip(g.values, g.labels):
            item = of(rows_of[g.slug], g.key, value)
            if g is first and value == default_value(first):
                out.insert(0, ("default", item))
            else:
                out.append((f"{g.parameter}: {label}", item))
    return out


def run_dataset_groups(xml: Path, run: Callable[[Group], list[dict]]
                       ) -> tuple[list[Group], dict[str, list[dict]]]:
    """Runs (`run`) every group of one Table 2 experiment: the default's first, whose step gives
    the voxel the opacity convention's group needs, then those that leave the bricks as they
    are, each run keeping its scene for the next (keep_scene), so that they build no bricks.
    Returns the groups, the default's first, and the rows of each by slug."""
    root = ElementTree.parse(xml).getroot()
    first = groups(root, math.nan)[0]
    rows_of = {first.slug: run(first)}
    # The voxel (the smallest spacing) in mm, from the default's step: step_mm / step in voxels.
    voxel_mm = float(rows_of[first.slug][0]["step_mm"]) / step_in_voxels(root, xml)
    all_groups = groups(root, voxel_mm)
    for g in sorted(all_groups, key=lambda g: not g.key.startswith(SAME_BRICKS)):
        if g.slug not in rows_of:
            rows_of[g.slug] = run(g)
    return all_groups, rows_of


def node_counts(root: ElementTree.Element, xml: Path) -> list[str]:
    """The experiment's own node counts: the values of its sweep over cluster@nodes."""
    for param in root.iter("param"):
        if param.get("name") == "cluster@nodes":
            return param.get("values", "").split()
    raise ValueError(f"{xml}: the experiment sweeps no cluster@nodes")


def every_count_experiment(xml: Path, group: Group, path: Path) -> Path:
    """The Table 2 experiment at its own node counts, without compression, occlusion off and
    on, times the group's values: what the claim of Figures 8-10 compares."""
    counts = node_counts(ElementTree.parse(xml).getroot(), xml)
    return generated.with_sweep(xml, [("cluster@nodes", counts),
                                      ("compositing@compression", ["none"]),
                                      ("occlusion@enabled", ["off", "on"]),
                                      (group.key, group.values)], path)


def run_every_count_group(xml: Path, group: Group, out: Path, jobs: int,
                          quick: bool) -> list[dict]:
    """every_count_experiment, journaled into OUT/every-count/EXPERIMENT/GROUP."""
    return run_journaled(xml, lambda path: every_count_experiment(xml, group, path),
                         out / "experiments" / f"{xml.stem}-every-{group.slug}.xml",
                         out / "every-count" / xml.stem / group.slug,
                         f"{xml.stem}, every node count: {group.parameter} = "
                         f"{' '.join(group.labels)}", jobs, quick)


def every_count_gains(rows: list[dict], key: str, value: str) -> list[tuple[int, float]]:
    """Occlusion's gain (frame rate with it over without, less 1) at each processor count of
    two nodes or more, for the rows with key = value; in processor order."""
    frames: dict[tuple[int, str], float] = {}
    processors: dict[int, int] = {}
    for r in rows:
        if str(r.get(key)) == value and int(r["nodes"]) >= 2:
            frames[(int(r["nodes"]), r["occlusion"])] = float(r["frame_time_s"])
            processors[int(r["nodes"])] = int(r["processors"])
    gains = []
    for n in sorted(processors):
        if (n, "off") not in frames or (n, "on") not in frames:
            raise LookupError(f"no pair of rows with and without occlusion at {n} nodes, "
                              f"{key} {value}")
        gains.append((processors[n], frames[(n, "off")] / frames[(n, "on")] - 1))
    return gains


def every_count_band(name: str, variations: list[tuple[str, list[tuple[int, float]]]]
                     ) -> ClaimBand:
    """Figures 8-10's claim in every variation: its value is the least gain over the counts
    (the claim holds when it is above 0)."""
    least = [(label, min(g for _, g in gains)) for label, gains in variations]
    return ClaimBand(name, f"occlusion speeds up every processor count ({name})",
                     "least gain over the counts from 2 nodes on above 0",
                     "a speedup at every processor count (Figures 8-10)",
                     [(label, g, g > 0) for label, g in least])


def every_count_variations(name: str, out: Path, jobs: int,
                           quick: bool) -> list[tuple[str, list[tuple[int, float]]]]:
    """Runs every group of one dataset at every node count; per variation (the default first,
    as dataset_bands lists them) occlusion's gain at each processor count."""
    xml = REPO / "experiments" / DATASETS[name]
    all_groups, rows_of = run_dataset_groups(
        xml, lambda g: run_every_count_group(xml, g, out, jobs, quick))
    return labelled(all_groups, rows_of, every_count_gains)


def run_groups_now(name: str, out: Path, jobs: int, quick: bool, keys: tuple[str, ...]) -> None:
    """Runs the groups of one dataset whose sweep key starts with one of `keys`, into the same
    journaled runs as main (which then finds them done). reproduce.py calls it right after an
    experiment whose kept scene (keep_scene) those groups render on, before another scene
    replaces it. The opacity convention's group needs the voxel from the default's rows, so
    it is never run here."""
    xml = REPO / "experiments" / DATASETS[name]
    for g in groups(ElementTree.parse(xml).getroot(), math.nan):
        if g.key.startswith(keys) and g.key != "transfer_function@unit_length":
            run_group(xml, g, out, jobs, quick)


def matching(rows: list[dict], match: dict[str, str], key: str, value: str,
             quantity: str) -> float:
    """The quantity of the one row that matches a paper value's conditions and key = value."""
    for r in rows:
        if str(r.get(key)) == value and all(str(r.get(k)) == v for k, v in match.items()):
            return float(r[quantity])
    raise LookupError(f"no row with {key} {value}, " +
                      ", ".join(f"{k} {v}" for k, v in match.items()))


def cell_speedup(rows: list[dict], key: str, value: str, compression: str,
                 occlusion: str) -> float:
    return matching(rows, {"compression": compression, "occlusion": occlusion}, key, value,
                    "speedup")


def paper_values(xml: Path) -> dict[tuple[str, str], float]:
    """Table 2's values from the experiment's <paper> element, by (compression, occlusion)."""
    experiment = sortlast.load_experiment(os.fspath(xml), [f"cluster@nodes={NODES}"])
    return {(p["match"]["compression"], p["match"]["occlusion"]): float(p["value"])
            for p in experiment.paper if p["quantity"] == "speedup"}


@dataclass
class BandRow:
    dataset: str
    cell: str
    paper: float
    default: float
    low: float
    high: float
    low_by: str   # the variation giving the band's lower end
    high_by: str

    @property
    def inside(self) -> bool:
        return self.low <= self.paper <= self.high

    @property
    def width(self) -> float:
        """The band's width relative to the default prediction."""
        return (self.high - self.low) / self.default if self.default else math.nan

    @property
    def error(self) -> float:
        return (self.default - self.paper) / self.paper


def dataset_bands(name: str, out: Path, jobs: int, quick: bool,
                  paper: dict[tuple[str, str], float]
                  ) -> tuple[list[BandRow], dict, list[tuple[str, dict]]]:
    """Runs every group of one dataset; returns its band rows (against Table 2's `paper`), the
    speedups per variation ({(compression, occlusion): [(variation, speedup)]}, the default
    first) for the plot, and every variation's four cells ([(variation, {(compression,
    occlusion): speedup})], the default first) for the claims."""
    xml = REPO / "experiments" / DATASETS[name]
    all_groups, rows_of = run_dataset_groups(xml, lambda g: run_group(xml, g, out, jobs, quick))
    all_cells = [(c, o) for c, o, _ in CELLS] + [NEITHER]

    def cells_of(rows: list[dict], key: str, value: str) -> dict[tuple[str, str], float]:
        return {cell: cell_speedup(rows, key, value, *cell) for cell in all_cells}

    variations = labelled(all_groups, rows_of, cells_of)
    per_cell = {(c, o): [(label, cells[(c, o)]) for label, cells in variations]
                for c, o, _ in CELLS}
    return band_rows(name, per_cell, paper), per_cell, variations


def band_rows(name: str, per_cell: dict, paper: dict[tuple[str, str], float]) -> list[BandRow]:
    """One row per Table 2 cell: the default (the first variation) and the range over all."""
    bands = []
    for compression, occlusion, wording in CELLS:
        values = per_cell[(compression, occlusion)]
        low = min(values, key=lambda lv: lv[1])
        high = max(values, key=lambda lv: lv[1])
        bands.append(BandRow(name, wording, paper[(compression, occlusion)], values[0][1],
                             low[1], high[1], low[0], high[0]))
    return bands


@dataclass
class ClaimBand:
    """One of the paper's claims at 64 processors, tested in every variation of the band."""
    dataset: str
    claim: str
    criterion: str
    paper: str  # what the paper says or gives of the quantity
    values: list[tuple[str, float, bool]]  # (variation, gain, claim holds), the default first
    ratio: bool = False  # the values are ratios (shown as 1.5x), not gains (+50 %)

    def show(self, value: float) -> str:
        return f"{value:.2f}x" if self.ratio else percent(value)

    @property
    def default(self) -> float:
        return self.values[0][1]

    @property
    def holds_default(self) -> bool:
        return self.values[0][2]

    @property
    def holding(self) -> list[str]:
        """The variations in which the claim holds."""
        return [label for label, _, holds in self.values if holds]

    @property
    def low(self) -> tuple[str, float]:
        label, value, _ = min(self.values, key=lambda v: v[1])
        return label, value

    @property
    def high(self) -> tuple[str, float]:
        label, value, _ = max(self.values, key=lambda v: v[1])
        return label, value


def percent(x: float) -> str:
    return f"{x * 100:+.1f} %"


def gain(cells: dict[tuple[str, str], float], better: tuple[str, str],
         base: tuple[str, str]) -> float:
    """How much faster the frame of cell `better` is than that of `base`: the ratio of their
    speedups (one reference, so the ratio of frame rates) less 1."""
    return cells[better] / cells[base] - 1


def claim_bands(name: str, variations: list[tuple[str, dict]],
                paper: dict[tuple[str, str], float]) -> list[ClaimBand]:
    """The claims of the paper's Section 4 that one node count tests, at its 64 processors:
    what compression gains without occlusion (about 15 % for the beetle and the head, not seen
    for the supernova), and what occlusion gains without compression and with it (a speedup
    at every processor count; Table 2 gives the second)."""
    lzo_off, none_on, lzo_on = ("lzo", "off"), ("none", "on"), ("lzo", "on")

    def band(claim: str, criterion: str, said: str, of, holds) -> ClaimBand:
        return ClaimBand(name, claim, criterion, said,
                         [(label, of(cells), holds(of(cells))) for label, cells in variations])

    out = []
    compression = lambda cells: gain(cells, lzo_off, NEITHER)  # noqa: E731
    if name == "supernova":
        out.append(band("compression does not help the supernova at 64 processors",
                        f"gain below {COMPRESSION_NOT_SEEN * 100:g} %", "not seen (Section 4)",
                        compression, lambda g: g < COMPRESSION_NOT_SEEN))
    else:
        low, high = COMPRESSION_ABOUT_15
        out.append(band(f"compression helps the {name} by about 15 % at 64 processors",
                        f"gain within [{low * 100:g} %, {high * 100:g} %]",
                        "about +15 % (Section 4)",
                        compression, lambda g: low <= g <= high))
    out.append(band(f"occlusion speeds up the {name} at 64 processors without compression",
                    "gain above 0",
                    "a speedup at every processor count (Figures 8-10)",
                    lambda cells: gain(cells, none_on, NEITHER), lambda g: g > 0))
    with_lzo = paper[lzo_on] / paper[lzo_off] - 1
    out.append(band(f"occlusion speeds up the {name} at 64 processors with compression",
                    "gain above 0",
                    f"{percent(with_lzo)} (Table 2: {paper[lzo_on]:g} against "
                    f"{paper[lzo_off]:g})",
                    lambda cells: gain(cells, lzo_on, lzo_off), lambda g: g > 0))
    return out


CLAIM_HEADER = ["dataset", "claim", "criterion", "paper", "default",
                "holds at default?", "band min–max", "holds in", "lower end by", "upper end by"]


def claim_table_rows(claims: list[ClaimBand]) -> list[list[str]]:
    rows = []
    for c in claims:
        n, holding = len(c.values), c.holding
        where = f"{len(holding)} of {n} variations"
        if 0 < len(holding) <= 3 and len(holding) < n:
            where += ": " + "; ".join(holding)
        rows.append([c.dataset, c.claim, c.criterion, c.paper, c.show(c.default),
                     "yes" if c.holds_default else "no",
                     f"{c.show(c.low[1])} to {c.show(c.high[1])}", where, c.low[0], c.high[0]])
    return rows


def claims_summary(claims: list[ClaimBand]) -> str:
    occlusion = [v for c in claims if c.claim.startswith("occlusion") and
                 "at 64 processors" in c.claim for _, v, _ in c.values]
    text = (f"{sum(c.holds_default for c in claims)} of {len(claims)} claims hold at the "
            f"default, {sum(bool(c.holding) for c in claims)} of {len(claims)} in at least one "
            "variation of the band")
    if occlusion:
        text += (f"; occlusion's gain at 64 processors over every dataset and variation, with "
                 f"and without compression: {percent(min(occlusion))} to "
                 f"{percent(max(occlusion))}")
    return text + "."


def single_node_groups(root: ElementTree.Element) -> list[Group]:
    """The single-node scene's uncertain parameters: the view, the opacity convention (its
    tents per mm, or per sample as the Table 2 scenes read the paper) and the marching, over
    the Table 2 bands' ranges. The first group holds the default."""
    return view_groups(root) + [
        Group("opacity convention", "transfer_function@unit_length", ["sample"],
              ["per sample"])] + marching_groups()


def run_single_node_group(name: str, group: Group, out: Path, jobs: int,
                          quick: bool) -> list[dict]:
    """One single-node experiment with its own sweep times the group's values, journaled into
    OUT/runs/NAME/GROUP."""
    xml = REPO / "experiments" / SINGLE_NODE[name]
    return run_journaled(
        xml, lambda path: generated.with_sweep_added(xml, [(group.key, group.values)], path),
        out / "experiments" / f"{name}-{group.slug}.xml", out / "runs" / name / group.slug,
        f"{name}: {group.parameter} = {' '.join(group.labels)}", jobs, quick)


def single_node_variations(name: str, out: Path, jobs: int,
                           quick: bool) -> tuple[list[dict], list[tuple[str, list[float]]]]:
    """Runs every group of one single-node experiment; returns its paper values and, per
    variation (the default first), the predicted value of each."""
    xml = REPO / "experiments" / SINGLE_NODE[name]
    paper = sortlast.load_experiment(os.fspath(xml)).paper
    all_groups = single_node_groups(ElementTree.parse(xml).getroot())
    rows_of = {g.slug: run_single_node_group(name, g, out, jobs, quick) for g in all_groups}

    def predicted(rows: list[dict], key: str, value: str) -> list[float]:
        return [matching(rows, p["match"], key, value, p["quantity"]) for p in paper]

    return paper, labelled(all_groups, rows_of, predicted)


def paper_value_label(p: dict) -> str:
    """A paper value's conditions in words: "1 processor (the calibration)", "nearest, shading
    skip on"."""
    match = p["match"]
    if "processors" in match:
        n = int(match["processors"])
        text = f"{n} core{'s' if n > 1 else ''}"
    else:
        text = ", ".join(f"{v}" if k == "interpolation" else f"{k.replace('_', ' ')} {v}"
                         for k, v in match.items())
    return text + (" (the calibration)" if "calibration" in p["source"] else "")


def single_node_rows(name: str, paper: list[dict],
                     variations: list[tuple[str, list[float]]]) -> list[BandRow]:
    """One row per paper value (ms): the default and the range over every variation."""
    rows = []
    for i, p in enumerate(paper):
        values = [(label, v[i] * 1e3) for label, v in variations]
        low, high = min(values, key=lambda lv: lv[1]), max(values, key=lambda lv: lv[1])
        rows.append(BandRow(name, paper_value_label(p), float(p["value"]) * 1e3, values[0][1],
                            low[1], high[1], low[0], high[0]))
    return rows


def single_node_claims(name: str, paper: list[dict],
                       variations: list[tuple[str, list[float]]]) -> list[ClaimBand]:
    """Section 4's two claims on one node, in every variation: the speedup on 8 cores, and what
    skipping the gradients of transparent segments gains (trilinear, 4 cores)."""
    def index(**match: str) -> int:
        return next(i for i, p in enumerate(paper) if p["match"] == match)

    if name == "single-node-xeon":
        one, eight = index(processors="1"), index(processors="8")
        ratios = [(label, v[one] / v[eight]) for label, v in variations]
        return [ClaimBand("single node", "the node renderer scales to 8 cores (7.95x)",
                          f"speedup on 8 cores >= {EIGHT_CORES_AT_LEAST:g}", "7.95x (Section 4)",
                          [(label, r, r >= EIGHT_CORES_AT_LEAST) for label, r in ratios],
                          ratio=True)]
    naive = index(interpolation="trilinear", shading_skip="off")
    skip = index(interpolation="trilinear", shading_skip="on")
    low, high = SKIP_ABOUT_15
    ratios = [(label, v[naive] / v[skip]) for label, v in variations]
    return [ClaimBand("single node", "skipping gradients on transparent segments gives about "
                      "1.5x", f"render time ratio within [{low:g}, {high:g}]",
                      "1.51x (Section 4: 498 against 330 ms)",
                      [(label, r, low <= r <= high) for label, r in ratios], ratio=True)]


def single_node_summary(rows: list[BandRow]) -> str:
    predicted = [b for b in rows if "calibration" not in b.cell]
    errors = [abs(b.error) for b in predicted]
    inside = sum(b.inside for b in predicted)
    return (f"Section 4, single node: default prediction's median |rel. error| "
            f"{statistics.median(errors) * 100:.1f} % (max {max(errors) * 100:.1f} %) over the "
            f"{len(predicted)} predicted values; {inside} of {len(predicted)} inside their band; "
            f"median band width {statistics.median(b.width for b in predicted) * 100:.0f} % of "
            "the default.")


def plot_dataset(name: str, bands: list[BandRow], per_cell: dict, path: Path) -> Path:
    import matplotlib  # noqa: PLC0415  (only when plotting)
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for i, (b, (compression, occlusion, _)) in enumerate(zip(bands, CELLS)):
        values = [s for _, s in per_cell[(compression, occlusion)]]
        ax.scatter([i] * len(values), values, s=12, color="0.6", zorder=2,
                   label="one variation" if i == 0 else None)
        ax.vlines(i, b.low, b.high, color="tab:blue", lw=6, alpha=0.35, zorder=1,
                  label="band" if i == 0 else None)
        ax.scatter([i], [b.default], marker="D", color="tab:blue", zorder=3,
                   label="default" if i == 0 else None)
        ax.scatter([i], [b.paper], marker="*", s=120, color="tab:red", zorder=4,
                   label="paper" if i == 0 else None)
    ax.set_xticks(range(len(bands)))
    ax.set_xticklabels([f"{c}, occl. {o}" for c, o, _ in CELLS])
    ax.set_ylabel("speedup at 64 processors")
    ax.set_title(f"Table 2, {name}: default prediction and band")
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)
    return path


HEADER = ["dataset", "Table 2 row", "paper", "default", "rel. error", "band min–max",
          "width", "paper inside?", "lower end by", "upper end by"]


def table_rows(bands: list[BandRow], digits: str = ".3g") -> list[list[str]]:
    return [[b.dataset, b.cell, f"{b.paper:g}", f"{b.default:{digits}}",
             f"{b.error * 100:+.1f} %", f"{b.low:{digits}}–{b.high:{digits}}",
             f"{b.width * 100:.0f} %",
             "yes" if b.inside else "no", b.low_by, b.high_by] for b in bands]


def summary(bands: list[BandRow]) -> str:
    errors = [abs(b.error) for b in bands]
    inside = sum(b.inside for b in bands)
    return (f"Table 2: default prediction's median |rel. error| "
            f"{statistics.median(errors) * 100:.1f} % (max {max(errors) * 100:.1f} %); "
            f"{inside} of {len(bands)} paper values inside their band; median band width "
            f"{statistics.median(b.width for b in bands) * 100:.0f} % of the default.")


def single_node_intro(single: list[BandRow]) -> str:
    """What the single-node table holds: the experiments banded and what is calibrated."""
    names = list(dict.fromkeys(b.dataset for b in single))
    text = ("The single-node experiments (" + ", ".join(f"`{SINGLE_NODE[n]}`" for n in names)
            + ") over the view, the opacity convention and the marching, one at a time; every "
            "value a prediction")
    if any("calibration" in b.cell for b in single):
        text += (", but the 1-core row, which calibrates the platform at the default scene "
                 "(`sortlast calibrate-target`) and so is exact there")
    return text + "."


SINGLE_HEADER = ["experiment", "Section 4 value", "paper ms", "default ms", "rel. error",
                 "band min–max ms", "width", "paper inside?", "lower end by", "upper end by"]
BAND_CSV_HEADER = ["dataset", "row", "paper", "default", "band_min", "band_max", "width",
                   "inside", "lower_end_by", "upper_end_by"]


def band_csv(rows: list[BandRow]) -> str:
    return csv_text(BAND_CSV_HEADER, [[b.dataset, b.cell, b.paper, b.default, b.low, b.high,
                                       b.width, b.inside, b.low_by, b.high_by] for b in rows])


def write_report(out: Path, bands: list[BandRow], plots: list[Path],
                 claims: list[ClaimBand], single: list[BandRow]) -> None:
    md = ["# Prediction bands for Table 2", "", summary(bands), "",
          "Each band is the range of the speedup over the uncertain parameters of "
          "experiments/README.md, \"Paper scenes\", varied one at a time around the default; "
          "*width* is (max − min) / default. Runs: `runs/EXPERIMENT/VARIATION/`.", "",
          markdown_table(HEADER, table_rows(bands))]
    md += [f"![{p.stem}]({p.name})\n" for p in plots]
    if single:
        md += ["## The single node (Section 4) over the band", "", single_node_summary(single),
               "", single_node_intro(single), "",
               markdown_table(SINGLE_HEADER, table_rows(single, ".0f"))]
    md += ["## Claims over the band", "", claims_summary(claims), "",
           "The same runs: each claim's gain (the ratio of two cells' frame rates, less 1) or "
           "ratio, at the default and in every variation, and the variations in which the "
           "claim holds; Table 2's at its 64 processors. Occlusion's speedup at every "
           "processor count is banded only with `--every-count` (its value: the least gain "
           "over the counts); the other claims over several counts are checked at the default "
           "only (the report's \"Qualitative claims\").", "",
           markdown_table(CLAIM_HEADER, claim_table_rows(claims))]
    write_atomic(out / "bands.csv", band_csv(bands))
    if single:
        write_atomic(out / "single_node.csv", band_csv(single))
    claim_rows = [[c.dataset, c.claim, c.criterion, c.paper, c.ratio, label, value, holds]
                  for c in claims for label, value, holds in c.values]
    write_atomic(out / "claims.csv", csv_text(CLAIM_CSV_HEADER, claim_rows))
    write_atomic(out / "bands.md", "\n".join(md))


def load_rows(out: Path, name: str = "bands.csv") -> list[BandRow]:
    """The band rows that write_report put in OUT/bands.csv (or OUT/single_node.csv)."""
    with open(out / name, newline="", encoding="utf-8") as f:
        return [BandRow(r["dataset"], r["row"], float(r["paper"]), float(r["default"]),
                        float(r["band_min"]), float(r["band_max"]), r["lower_end_by"],
                        r["upper_end_by"]) for r in csv.DictReader(f)]


CLAIM_CSV_HEADER = ["dataset", "claim", "criterion", "paper", "ratio", "variation", "gain",
                    "holds"]


def load_claims(out: Path) -> list[ClaimBand]:
    """The claim bands that write_report put in OUT/claims.csv (one row per variation, the
    default first)."""
    claims: dict[tuple[str, str], ClaimBand] = {}
    with open(out / "claims.csv", newline="", encoding="utf-8") as f:
        for r in csv.DictReader(f):
            c = claims.setdefault((r["dataset"], r["claim"]), ClaimBand(
                r["dataset"], r["claim"], r["criterion"], r["paper"], [],
                r["ratio"] == "True"))
            c.values.append((r["variation"], float(r["gain"]), r["holds"] == "True"))
    return list(claims.values())


def main(argv: Optional[list[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=REPO / "report" / "bands")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--quick", action="store_true",
                    help="reduced sizes, as reproduce.py --quick (for tests; numbers mean nothing)")
    ap.add_argument("--datasets", nargs="+", choices=list(DATASETS), default=list(DATASETS))
    ap.add_argument("--every-count", action="store_true",
                    help="also test Figures 8-10's claim (occlusion pays at every processor "
                         "count) in every variation: each group at every node count, several "
                         "times the bands' time")
    ap.add_argument("--single-node", nargs="*", choices=list(SINGLE_NODE),
                    default=list(SINGLE_NODE),
                    help="Section 4's single-node experiments to band (none: no single-node band)")
    args = ap.parse_args(argv)
    all_bands, plots, claims, single, every = [], [], [], [], []
    # The datasets first, the first of them on the scene a reproduction kept for it (its 864^3
    # supernova's bricks take half a minute to build again), then the single node.
    for name in args.datasets:
        paper = paper_values(REPO / "experiments" / DATASETS[name])
        bands, per_cell, variations = dataset_bands(name, args.out, args.jobs, args.quick, paper)
        all_bands += bands
        claims += claim_bands(name, variations, paper)
        if args.every_count:
            counts = every_count_variations(name, args.out, args.jobs, args.quick)
            claims.append(every_count_band(name, counts))
            every += [[name, label, p, g] for label, gains in counts for p, g in gains]
        plots.append(plot_dataset(name, bands, per_cell, args.out / f"bands-{name}.png"))
    for name in args.single_node:
        paper, variations = single_node_variations(name, args.out, args.jobs, args.quick)
        single += single_node_rows(name, paper, variations)
        claims += single_node_claims(name, paper, variations)
    write_report(args.out, all_bands, plots, claims, single)
    if every:
        write_atomic(args.out / "every_count.csv",
                     csv_text(["dataset", "variation", "processors", "gain"], every))
    print(summary(all_bands))
    if single:
        print(single_node_summary(single))
    print(claims_summary(claims))
    return 0


if __name__ == "__main__":
    entry.run(main, "bands", (LookupError, ValueError, RuntimeError, OSError))
