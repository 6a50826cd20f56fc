"""experiments/bands.py: the generated group experiments are valid and sweep what they say, and
the band of each Table 2 cell is the range over its variations, with the default first."""

from __future__ import annotations

import math
from xml.etree import ElementTree

import pytest
from support import ROOT

import sortlast
from experiments import bands


def test_group_experiment_sweeps_the_group_at_32_nodes(tmp_path) -> None:
    xml = ROOT / "experiments" / "table2-head.xml"
    root = ElementTree.parse(xml).getroot()
    azimuth = bands.groups(root, 0.629412)[0]
    path = bands.group_experiment(xml, azimuth, tmp_path / "head-azimuth.xml")
    experiment = sortlast.load_experiment(str(path))
    # 1 node count x 2 compressions x 2 occlusion settings x 3 azimuths.
    assert len(experiment) == 12
    labels = [dict(c.labels) for c in experiment.configurations]
    assert {c.nodes for c in experiment.configurations} == {32}
    assert sorted({lab["camera@azimuth"] for lab in labels}) == ["-30", "0", "30"]
    # The default view is the middle value: the default prediction comes from this run.
    assert azimuth.values[1] == root.find("camera").get("azimuth")


def test_per_voxel_and_per_mm_are_one_value_for_a_1_mm_voxel() -> None:
    assert bands.convention_group(1.0).values == ["1"]
    head = bands.convention_group(0.629412)
    assert head.values == ["0.629412", "1"] and head.labels == ["per voxel", "per mm"]


def test_a_band_is_the_range_over_every_variation() -> None:
    per_cell = {
        ("lzo", "off"): [("default", 10.0), ("view: a", 8.0), ("termination: combined", 12.5)],
        ("none", "on"): [("default", 20.0), ("view: a", 21.0)],
        ("lzo", "on"): [("default", 30.0)],
    }
    paper = {("lzo", "off"): 12.0, ("none", "on"): 25.0, ("lzo", "on"): 30.0}
    rows = bands.band_rows("x", per_cell, paper)
    first, second, third = rows
    assert (first.low, first.high, first.default) == (8.0, 12.5, 10.0)
    assert first.low_by == "view: a" and first.high_by == "termination: combined"
    assert first.inside and math.isclose(first.width, 0.45)
    assert math.isclose(first.error, (10 - 12) / 12)
    assert not second.inside  # 25 above the band 20-21
    assert third.inside and third.width == 0  # a band of one point holds only its point


def test_a_missing_cell_is_an_error_naming_it() -> None:
    rows = [{"compression": "lzo", "occlusion": "off", "camera@azimuth": "0", "speedup": 3.0}]
    assert bands.cell_speedup(rows, "camera@azimuth", "0", "lzo", "off") == 3.0
    with pytest.raises(LookupError, match="camera@azimuth 30, compression lzo"):
        bands.cell_speedup(rows, "camera@azimuth", "30", "lzo", "off")


def test_a_quick_band_run_writes_its_table_plot_and_runs(tmp_path) -> None:
    out = tmp_path / "bands"
    assert bands.main(["--quick", "--datasets", "beetle", "--jobs", "2", "--out", str(out)]) == 0
    rows = bands.load_rows(out)
    assert [r.cell for r in rows] == [wording for _, _, wording in bands.CELLS]
    for r in rows:
        assert r.low <= r.default <= r.high
        assert r.inside == (r.low <= r.paper <= r.high)
    assert (out / "bands-beetle.png").stat().st_size > 0
    md = (out / "bands.md").read_text()
    assert md.splitlines()[2] == bands.summary(rows)
    # One run per group, each with its generated experiment beside it.
    groups = bands.groups(ElementTree.parse(ROOT / "experiments" / "table2-beetle.xml")
                          .getroot(), 1.0)
    runs = sorted(p.name for p in (out / "runs" / "table2-beetle").iterdir())
    assert runs == sorted(g.slug for g in groups)
    # The default is the azimuth group's middle value: the same number as a plain run there.
    default = sortlast.run_experiment(
        ROOT / "experiments" / "table2-beetle.xml",
        ["cluster@nodes=32", "compositing@compression=lzo", "occlusion@enabled=off"] +
        bands.quick_overrides(ElementTree.parse(ROOT / "experiments" / "table2-beetle.xml")
                              .getroot()))
    assert math.isclose(rows[0].default, default[0]["speedup"], rel_tol=1e-12)


def test_only_the_beetle_stand_in_has_an_occupancy_band() -> None:
    def occupancy(name: str) -> list:
        root = ElementTree.parse(ROOT / "experiments" / name).getroot()
        return [g for g in bands.groups(root, 1.0) if g.key == "dataset@fill"]
    assert [g.values for g in occupancy("table2-beetle.xml")] == [["0.76"]]
    assert occupancy("table2-head.xml") == [] and occupancy("table2-supernova.xml") == []
