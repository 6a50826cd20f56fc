"""Fidelity levels (sim/README.md, "Fidelity levels"): `full` is the model as it was before the
levels, `balanced` equals it below 256 nodes, `fast` skips the span exchange where no pixel can
become opaque and queues the compositing transfers."""

from __future__ import annotations

import json
import subprocess

import pytest
from support import ROOT

EXPERIMENT = """<?xml version="1.0"?>
<experiment name="fidelity">
  <dataset generator="supernova" size="32" seed="1"/>
  <transfer_function preset="isosurfaces" centres="0.3 0.6 0.9 1.2" half_width="0.12"
                     opacity="0.05" unit_length="1"/>
  <camera projection="perspective" fov="30" azimuth="30" elevation="20"/>
  <image width="64" height="64"/>
  <render step="0.5" brick_size="16"/>
  <cluster platform="{platform}" cores_per_node="2"/>
  <occlusion timing="band" band_rows="8"/>{simulation}
  <sweep>
    <param name="cluster@nodes" values="2 8"/>
    <param name="occlusion@enabled" values="off on"/>
    <param name="transfer_function@opacity" values="0.05 1"/>
  </sweep>
</experiment>
"""

# The same experiment simulated by the code before the fidelity levels (commit 3321ebb):
# nodes, occlusion, opacity, frame_time_s, and the rays and segments its render counted.
RECORDED = [
    (2, "off", "0.05", 0.0016315941628387523, 3431, 43081),
    (2, "off", "1", 0.0014194363387710909, 3221, 35520),
    (2, "on", "0.05", 0.0016977405158850182, 3431, 43081),
    (2, "on", "1", 0.0015002558828135376, 3126, 34345),
    (8, "off", "0.05", 0.0009172249768855243, 3431, 43081),
    (8, "off", "1", 0.0008930056254024609, 3431, 38015),
    (8, "on", "0.05", 0.0009837503475397232, 3431, 43081),
    (8, "on", "1", 0.0009595309960566597, 3431, 38015),
]


def run(cli, tmp_path, *extra, simulation=""):
    path = tmp_path / "fidelity.xml"
    platform = ROOT / "platforms" / "paper-cluster-64.xml"
    path.write_text(EXPERIMENT.format(platform=platform, simulation=simulation))
    out = tmp_path / ("out" + "".join(extra).replace("-", "_"))
    subprocess.run([str(cli), "run", str(path), "--out", str(out), *extra], check=True,
                   capture_output=True)
    return json.loads((out / "results.json").read_text())["rows"]


@pytest.fixture(scope="module")
def full(cli, tmp_path_factory):
    return run(cli, tmp_path_factory.mktemp("full"), "--fidelity", "full")


def test_full_is_the_model_before_the_levels(full):
    rows = full
    counted = [(r["rays_cast"], r["segments"]) for r in rows]
    if counted != [(r[4], r[5]) for r in RECORDED]:
        pytest.skip("this machine's ray caster counts other rays or segments than the recording "
                    "machine's (another marcher): the recorded frame times do not apply")
    assert [r["fidelity"] for r in rows] == ["full"] * len(rows)
    got = [(r["nodes"], r["occlusion"], r["transfer_function@opacity"], r["frame_time_s"])
           for r in rows]
    assert got == [r[:4] for r in RECORDED]  # exactly: full changes nothing


def test_balanced_is_full_below_the_queues_threshold(cli, tmp_path, full):
    balanced = run(cli, tmp_path)  # the default level
    assert [r["fidelity"] for r in balanced] == ["balanced"] * len(balanced)
    # 8 nodes are far below 256, where balanced starts queueing: nothing else differs.
    assert [r["frame_time_s"] for r in balanced] == [r["frame_time_s"] for r in full]


def test_fast_skips_only_spans_that_cannot_exist_and_queues(cli, tmp_path, full):
    fast = run(cli, tmp_path, simulation='\n  <simulation fidelity="fast"/>')
    assert [r["fidelity"] for r in fast] == ["fast"] * len(fast)
    for f, q in zip(full, fast):
        key = (f["nodes"], f["occlusion"], f["transfer_function@opacity"])
        if key[1] == "on" and key[2] == "0.05":
            # The bound proves the faint scene clear: no end-of-spans messages, no polls.
            assert q["bytes_sent"] < f["bytes_sent"], key
            assert q["occlusion_exchange_s"] == 0, key
            continue
        if key[1] == "on":
            # Opacity 1 makes pixels opaque on 2 nodes: the exchange is kept.
            assert (q["occlusion_span_pixels"] > 0) == (f["occlusion_span_pixels"] > 0), key
        assert abs(q["frame_time_s"] / f["frame_time_s"] - 1) < 0.05, key
    assert any(r["occlusion_span_pixels"] > 0 for r in fast)
    # The queues are another model: some frame differs (8 nodes share a tile owner's downlink).
    assert any(q["frame_time_s"] != f["frame_time_s"] for f, q in zip(full, fast)
               if f["occlusion"] == "off")


def test_an_unknown_level_is_refused(cli, tmp_path):
    path = tmp_path / "bad.xml"
    path.write_text(EXPERIMENT.format(platform=ROOT / "platforms" / "paper-cluster-64.xml",
                                      simulation='\n  <simulation fidelity="exact"/>'))
    r = subprocess.run([str(cli), "run", str(path), "--out", str(tmp_path / "o")],
                       capture_output=True, text=True)
    assert r.returncode != 0
    assert "bad.xml:11" in r.stderr and "fidelity" in r.stderr
    assert not (tmp_path / "o").exists()
