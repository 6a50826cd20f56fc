"""A user's path from their own measurement to a platform for their cluster (platforms/README.md,
"Your cluster from your own number"): a scene file of theirs, their renderer's single-node frame
time typed into a copy of a platform, `sortlast calibrate-target`, then experiments on it."""

from __future__ import annotations

import json
import re
import subprocess
from pathlib import Path

from support import ROOT

MEASURED_MS = 1234.5  # "my renderer's single-node frame", a number no shipped file holds

SCENE_ELEMENTS = """  <dataset generator="supernova" size="48" seed="3"/>
  <transfer_function preset="isosurfaces" centres="0.45 0.75" half_width="0.05" opacity="0.2"
                     unit_length="1"/>
  <camera azimuth="30" elevation="15"/>
  <image width="96" height="72"/>
  <render step="0.5" brick_size="16"/>
"""


def write_user_files(tmp: Path, ms: float) -> tuple[Path, Path]:
    """The user's scene and their copy of the paper's 32-node cluster with their time in it."""
    scene = tmp / "my-scene.xml"
    scene.write_text(f'<scene name="my-scene">\n{SCENE_ELEMENTS}</scene>\n', encoding="utf-8")
    text = (ROOT / "platforms" / "paper-cluster-32.xml").read_text(encoding="utf-8")
    text, n = re.subn(r'(<prop id="paper_single_processor_ms" value=")[^"]*"', rf'\g<1>{ms:g}"',
                      text)
    assert n >= 1, "the platform has no paper_single_processor_ms to replace"
    platform = tmp / "my-cluster.xml"
    platform.write_text(text, encoding="utf-8")
    return scene, platform


def run_nodes(cli: Path, tmp: Path, platform: Path, nodes: int) -> dict:
    """The user's scene on `nodes` single-core nodes of their platform: results.json's row."""
    xml = tmp / f"on-{nodes}.xml"
    xml.write_text(f'<experiment name="mine-{nodes}">\n{SCENE_ELEMENTS}'
                   f'  <cluster platform="{platform}" nodes="{nodes}" cores_per_node="1"/>\n'
                   "</experiment>\n", encoding="utf-8")
    out = tmp / f"out-{nodes}"
    subprocess.run([str(cli), "run", str(xml), "--out", str(out)], check=True,
                   capture_output=True, text=True)
    return json.loads((out / "results.json").read_text(encoding="utf-8"))["rows"][0]


def test_a_users_own_time_calibrates_a_platform_for_their_scene(cli, tmp_path):
    scene, platform = write_user_files(tmp_path, MEASURED_MS)
    done = subprocess.run([str(cli), "calibrate-target", str(platform), "--scene", str(scene)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert 'value="paper"' in platform.read_text(encoding="utf-8")
    check = subprocess.run([str(cli), "calibrate-target", "--check", str(platform), "--scene",
                            str(scene)], capture_output=True, text=True)
    assert check.returncode == 0, check.stdout + check.stderr

    # One simulated processor renders the user's scene in the user's time (speeds are written
    # with six significant digits).
    one = run_nodes(cli, tmp_path, platform, 1)
    assert abs(one["render_s"] - MEASURED_MS / 1000) <= 1e-5 * MEASURED_MS / 1000
    # And the platform projects their cluster: 8 nodes render faster than one.
    eight = run_nodes(cli, tmp_path, platform, 8)
    assert eight["render_s"] < one["render_s"]
    assert eight["frame_time_s"] < one["frame_time_s"]


def test_a_changed_time_makes_the_platform_stale(cli, tmp_path):
    scene, platform = write_user_files(tmp_path, MEASURED_MS)
    subprocess.run([str(cli), "calibrate-target", str(platform), "--scene", str(scene)],
                   check=True, capture_output=True)
    # The user measures again and types the new time: the old speeds no longer fit it.
    text = platform.read_text(encoding="utf-8")
    platform.write_text(text.replace(f'value="{MEASURED_MS:g}"', 'value="2000"'),
                        encoding="utf-8")
    check = subprocess.run([str(cli), "calibrate-target", "--check", str(platform), "--scene",
                            str(scene)], capture_output=True, text=True)
    assert check.returncode == 2
    assert "my-cluster.xml" in check.stdout + check.stderr
