"""experiments/bands.py: the generated group experiments are valid and sweep what they say, the
band of each Table 2 cell is the range over its variations, with the default first, and each
claim at 64 processors is tested in every variation."""

from __future__ import annotations

import csv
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


def cells(neither: float, lzo_off: float, none_on: float, lzo_on: float) -> dict:
    return {("none", "off"): neither, ("lzo", "off"): lzo_off, ("none", "on"): none_on,
            ("lzo", "on"): lzo_on}


def test_a_claim_band_tests_the_claim_in_every_variation() -> None:
    variations = [("default", cells(10.0, 11.5, 9.9, 11.6)),
                  ("view: a", cells(10.0, 13.0, 10.5, 12.0)),
                  ("termination: combined", cells(10.0, 10.2, 10.0, 10.1))]
    paper = {("lzo", "off"): 9.5, ("none", "on"): 10.5, ("lzo", "on"): 12.3}
    compression, occlusion, occlusion_lzo = bands.claim_bands("head", variations, paper)
    # Compression: 11.5 / 10 - 1 = +15 % holds; 13 / 10 - 1 = +30 % and +2 % do not.
    assert [v for _, v, _ in compression.values] == pytest.approx([0.15, 0.3, 0.02])
    assert compression.holds_default and compression.holding == ["default"]
    assert compression.low == ("termination: combined", pytest.approx(0.02))
    assert compression.high == ("view: a", pytest.approx(0.3))
    # Occlusion without compression: slower at the default, faster in the view, equal (no gain,
    # so the claim fails) with combined termination.
    assert not occlusion.holds_default and occlusion.holding == ["view: a"]
    # With compression: against the lzo cell, and the paper's own gain from Table 2.
    assert [v for _, v, _ in occlusion_lzo.values] == pytest.approx(
        [11.6 / 11.5 - 1, 12 / 13 - 1, 10.1 / 10.2 - 1])
    assert occlusion_lzo.paper.startswith("+29.5 %")
    rows = bands.claim_table_rows([compression, occlusion, occlusion_lzo])
    assert rows[1][7] == "1 of 3 variations: view: a"
    assert rows[0][5] == "yes" and rows[1][5] == "no"


def test_the_supernova_claim_is_that_compression_does_not_help() -> None:
    paper = {("lzo", "off"): 40.0, ("none", "on"): 41.0, ("lzo", "on"): 45.0}
    first = bands.claim_bands("supernova", [("default", cells(10.0, 10.4, 10.0, 10.4)),
                                            ("x: y", cells(10.0, 10.6, 10.0, 10.6))], paper)[0]
    assert first.claim.startswith("compression does not help")
    assert first.holding == ["default"]  # +4 % holds, +6 % does not


SKIP_PAPER = [
    {"source": "Section 4 (shading skip)", "quantity": "render_s", "value": 0.498,
     "match": {"interpolation": "trilinear", "shading_skip": "off"}},
    {"source": "Section 4 (shading skip)", "quantity": "render_s", "value": 0.33,
     "match": {"interpolation": "trilinear", "shading_skip": "on"}},
    {"source": "Section 4 (shading skip)", "quantity": "render_s", "value": 0.219,
     "match": {"interpolation": "nearest", "shading_skip": "on"}},
]


def test_a_single_node_band_is_in_ms_with_the_skip_claim_in_every_variation() -> None:
    variations = [("default", [0.5, 0.32, 0.3]), ("view: a", [0.6, 0.5, 0.4]),
                  ("opaque level: 1", [0.45, 0.3, 0.25])]
    rows = bands.single_node_rows("shading-skip", SKIP_PAPER, variations)
    assert [r.cell for r in rows] == ["trilinear, shading skip off", "trilinear, shading skip on",
                                      "nearest, shading skip on"]
    naive, skip, nearest = rows
    assert (naive.paper, naive.default, naive.low, naive.high) == pytest.approx(
        (498, 500, 450, 600))
    assert naive.low_by == "opaque level: 1" and naive.high_by == "view: a"
    assert skip.inside and not nearest.inside  # 330 in 300-500; 219 below 250-400
    claim, = bands.single_node_claims("shading-skip", SKIP_PAPER, variations)
    assert claim.ratio and claim.show(1.5625) == "1.56x"
    # 0.5 / 0.32 = 1.5625 and 0.45 / 0.3 = 1.5 hold; 0.6 / 0.5 = 1.2 is below 1.3.
    assert claim.holding == ["default", "opaque level: 1"]


def test_the_single_node_labels_name_the_calibration() -> None:
    one = {"source": "Section 4 (calibration)", "quantity": "render_s", "value": 1.981,
           "match": {"processors": "1"}}
    eight = {"source": "Section 4 (single node)", "quantity": "render_s", "value": 0.249,
             "match": {"processors": "8"}}
    assert bands.paper_value_label(one) == "1 core (the calibration)"
    assert bands.paper_value_label(eight) == "8 cores"
    claim, = bands.single_node_claims("single-node-xeon", [one, eight],
                                      [("default", [2.0, 0.25]), ("x: y", [2.0, 0.28])])
    assert [v for _, v, _ in claim.values] == pytest.approx([8.0, 2.0 / 0.28])
    assert claim.holding == ["default"]  # 7.14 is below 7.5


def test_a_missing_cell_is_an_error_naming_it() -> None:
    rows = [{"compression": "lzo", "occlusion": "off", "camera@azimuth": "0", "speedup": 3.0}]
    assert bands.cell_speedup(rows, "camera@azimuth", "0", "lzo", "off") == 3.0
    with pytest.raises(LookupError, match="camera@azimuth 30, compression lzo"):
        bands.cell_speedup(rows, "camera@azimuth", "30", "lzo", "off")


def test_a_quick_band_run_writes_its_table_plot_and_runs(tmp_path) -> None:
    out = tmp_path / "bands"
    assert bands.main(["--quick", "--datasets", "beetle", "--jobs", "2", "--out", str(out),
                       "--single-node", "shading-skip"]) == 0
    rows = bands.load_rows(out)
    assert [r.cell for r in rows] == [wording for _, _, wording in bands.CELLS]
    for r in rows:
        assert r.low <= r.default <= r.high
        assert r.inside == (r.low <= r.paper <= r.high)
    assert (out / "bands-beetle.png").stat().st_size > 0
    md = (out / "bands.md").read_text()
    assert md.splitlines()[2] == bands.summary(rows)
    # Three claims for the beetle and one for the single node, each tested in every variation.
    claims = bands.load_claims(out)
    assert [c.claim.split()[0] for c in claims] == ["compression", "occlusion", "occlusion",
                                                    "skipping"]
    # The default is one of the first group's values: every value of every group is one.
    variations = sum(len(g.values) for g in bands.groups(
        ElementTree.parse(ROOT / "experiments" / "table2-beetle.xml").getroot(), 1.0))
    for c in claims[:3]:
        assert c.values[0][0] == "default" and len(c.values) == variations
        assert not c.ratio
    assert bands.claims_summary(claims) in md
    # The shading skip's three paper values, each over the single-node scene's variations.
    single = bands.load_rows(out, "single_node.csv")
    assert [r.cell for r in single] == [bands.paper_value_label(p) for p in SKIP_PAPER]
    single_variations = sum(len(g.values) for g in bands.single_node_groups(
        ElementTree.parse(ROOT / "experiments" / "paper-shading-skip.xml").getroot()))
    assert claims[3].ratio and len(claims[3].values) == single_variations
    for r in single:
        assert r.low <= r.default <= r.high
    assert bands.single_node_summary(single) in md
    # The single node's default is the plain experiment's row: the same ms.
    plain = sortlast.run_experiment(
        ROOT / "experiments" / "paper-shading-skip.xml",
        ["render@interpolation=nearest", "render@shading_skip=on"] + bands.quick_overrides(
            ElementTree.parse(ROOT / "experiments" / "paper-shading-skip.xml").getroot()))
    assert math.isclose(single[2].default, plain[0]["render_s"] * 1e3, rel_tol=1e-12)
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


def test_every_count_gains_pair_the_rows_with_and_without_occlusion() -> None:
    def row(nodes, occlusion, frame, cut="xyz"):
        return {"nodes": nodes, "processors": 2 * nodes, "occlusion": occlusion,
                "frame_time_s": frame, "cluster@split_order": cut}
    rows = [row(1, "off", 10.0), row(1, "on", 10.0), row(2, "off", 6.0), row(2, "on", 5.0),
            row(4, "on", 4.0), row(4, "off", 3.0), row(2, "off", 1.0, "zxy"),
            row(2, "on", 1.0, "zxy")]
    gains = bands.every_count_gains(rows, "cluster@split_order", "xyz")
    # One node has nothing to exchange; 6 / 5 - 1 = +20 % at 4 processors, 3 / 4 - 1 at 8.
    assert gains == [(4, pytest.approx(0.2)), (8, pytest.approx(-0.25))]
    claim = bands.every_count_band("head", [
        ("default", gains), ("x: y", [(4, 0.1), (8, 0.01)]),
        ("x: z", bands.every_count_gains(rows, "cluster@split_order", "zxy"))])
    # Its value is the least gain; equal frames (a gain of 0) do not make it hold.
    assert [v for _, v, _ in claim.values] == pytest.approx([-0.25, 0.01, 0.0])
    assert claim.holding == ["x: y"]
    with pytest.raises(LookupError, match="at 4 nodes"):
        bands.every_count_gains(rows[:5], "cluster@split_order", "xyz")


def test_an_experiment_without_a_node_sweep_is_refused_by_name(tmp_path) -> None:
    xml = tmp_path / "e.xml"
    xml.write_text("<experiment><sweep><param name='cluster@cores_per_node' values='1 2'/>"
                   "</sweep></experiment>")
    with pytest.raises(ValueError, match="e.xml: the experiment sweeps no cluster@nodes"):
        bands.node_counts(ElementTree.parse(xml).getroot(), xml)


def test_a_quick_every_count_run_bands_the_claim_over_every_count(tmp_path) -> None:
    out = tmp_path / "bands"
    assert bands.main(["--quick", "--datasets", "beetle", "--jobs", "2", "--out", str(out),
                       "--every-count", "--single-node"]) == 0
    claims = {c.claim: c for c in bands.load_claims(out)}
    every = claims["occlusion speeds up every processor count (beetle)"]
    at_64 = claims["occlusion speeds up the beetle at 64 processors without compression"]
    assert [label for label, _, _ in every.values] == [label for label, _, _ in at_64.values]
    with open(out / "every_count.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    counts = bands.node_counts(ElementTree.parse(ROOT / "experiments" / "table2-beetle.xml")
                               .getroot(), ROOT / "experiments" / "table2-beetle.xml")
    assert sorted({int(r["processors"]) for r in rows}) == [2 * int(n) for n in counts
                                                            if int(n) >= 2]
    for label, least, holds in every.values:
        gains = [float(r["gain"]) for r in rows if r["variation"] == label]
        assert least == pytest.approx(min(gains)) and holds == (least > 0)
        # The gain at 64 processors is the one the 32-node runs of the band measure.
        top = [float(r["gain"]) for r in rows if r["variation"] == label and
               r["processors"] == "64"]
        assert top == pytest.approx([dict((v[0], v[1]) for v in at_64.values)[label]],
                                    rel=1e-9)


def test_the_single_node_intro_names_what_was_banded() -> None:
    skip = bands.BandRow("shading-skip", "trilinear, shading skip on", 330, 314, 311, 351, "a", "b")
    one = bands.BandRow("single-node-xeon", "1 core (the calibration)", 1981, 1981, 1952, 2141,
                        "a", "b")
    text = bands.single_node_intro([skip])
    assert "`paper-shading-skip.xml`" in text and "xeon" not in text
    assert "calibrates" not in text
    both = bands.single_node_intro([one, skip])
    assert "`paper-single-node-xeon.xml`, `paper-shading-skip.xml`" in both
    assert "the 1-core row, which calibrates the platform" in both
