"""The simulator through the bindings: a small run's invariants, the same rows and frames as
`sortlast run`, progress reports, and an interrupted run resumed from its journal."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest
from support import ROOT, write_experiment

import sortlast
from experiments import generated

HOST_COLUMNS = {"host_wall_s", "host_peak_mib"}  # measured on this machine: differ run to run


def simulated(rows):
    return [{k: v for k, v in row.items() if k not in HOST_COLUMNS} for row in rows]


def cli_run(cli, experiment, out, *extra):
    subprocess.run([str(cli), "run", str(experiment), "--out", str(out), *extra], check=True,
                   capture_output=True)
    return json.loads((out / "results.json").read_text())


def test_small_simulation_invariants(tmp_path):
    path = write_experiment(tmp_path, nodes="1 2 3")
    experiment = sortlast.load_experiment(str(path))
    assert len(experiment) == 6
    assert [c.labels for c in experiment.configurations[:2]] == [
        [("nodes", "1"), ("occlusion", "off")], [("nodes", "1"), ("occlusion", "on")]]
    rows = sortlast.run_experiment(experiment, jobs=2)
    assert len(rows) == 6
    for row, config in zip(rows, experiment.configurations):
        assert row["nodes"] == config.nodes
        assert row["occlusion"] == config.occlusion
        assert row["propagation"] == config.propagation == "direct"
        assert row["schedule"] == config.schedule == "visibility"
        assert 0 <= row["opaque_half_s"] <= row["render_s"]
        assert row["processors"] == row["nodes"] * row["cores_per_node"]
        assert row["bytes_sent"] == row["bytes_received"]
        assert row["frame_time_s"] > 0 and row["speedup"] > 0
        assert row["render_s"] <= row["frame_time_s"]
        if row["occlusion"] == "off":
            assert row["occlusion_span_pixels"] == 0
        if row["nodes"] > 1:
            assert row["bytes_sent"] > 0


def test_sweep_gives_the_same_rows_as_the_cli(cli, tmp_path):
    path = write_experiment(tmp_path, nodes="1 2 3 4 5 6 7 8")
    rows = sortlast.run_experiment(path, out=tmp_path / "py", jobs=2)
    assert len(rows) == 16
    assert [(r["nodes"], r["occlusion"]) for r in rows] == [
        (n, o) for n in range(1, 9) for o in ("off", "on")]
    written = json.loads((tmp_path / "py" / "results.json").read_text())
    assert written["rows"] == rows
    from_cli = cli_run(cli, path, tmp_path / "cli", "-j", "2")
    assert from_cli["columns"] == written["columns"]
    assert simulated(rows) == simulated(from_cli["rows"])


def test_images_are_the_cli_frames(cli, tmp_path):
    path = write_experiment(tmp_path, nodes="1 3")
    rows, frames = sortlast.run_experiment(path, images=True, jobs=2)
    assert len(frames) == len(rows) == 4
    out = tmp_path / "cli"
    cli_run(cli, path, out, "--images")
    for i, frame in enumerate(frames):
        assert frame.shape == (48, 64, 4) and frame.dtype == np.float32
        assert float(frame[..., 3].sum()) > 1.0
        assert np.array_equal(frame, sortlast.read_exr(str(out / "images" / f"config-{i}.exr")))
    # Only the frames asked for are written, and they are the same frames.
    some = tmp_path / "some"
    _, chosen = sortlast.run_experiment(path, out=some, images=[2], jobs=2)
    assert [f is None for f in chosen] == [True, True, False, True]
    assert np.array_equal(chosen[2], frames[2])
    assert sorted(p.name for p in (some / "images").glob("*.exr")) == ["config-2.exr"]
    with pytest.raises(sortlast.UserError, match="configuration 4 does not exist"):
        sortlast.run_experiment(path, out=tmp_path / "bad", images=[4])


def test_each_view_has_its_own_reference(tmp_path):
    """The speedup's one-processor reference is shared by node counts, never by image sizes."""
    path = write_experiment(tmp_path, nodes="1 2")
    swept = generated.with_sweep(path, [("cluster@nodes", ["1", "2"]),
                                        ("image@width", ["32", "128"])], tmp_path / "views.xml")
    rows = sortlast.run_experiment(swept, jobs=2)
    reference = {}
    for r in rows:
        reference.setdefault(r["width"], set()).add(round(r["speedup"] * r["frame_time_s"], 12))
    assert all(len(v) == 1 for v in reference.values()), reference
    assert reference[128] != reference[32]
    assert min(reference[128]) > min(reference[32])  # four times the pixels to render


def test_progress_reports_every_configuration(tmp_path):
    path = write_experiment(tmp_path, nodes="1 2")
    reports = []
    rows = sortlast.run_experiment(path, progress=reports.append)
    assert [p["done"] for p in reports] == [1, 2, 3, 4]
    assert all(p["total"] == 4 and not p["from_journal"] for p in reports)
    assert sorted(p["index"] for p in reports) == [0, 1, 2, 3]
    for p in reports:
        assert p["elapsed_s"] >= 0 and (p["remaining_s"] is None or p["remaining_s"] >= 0)
        assert p["row"]["frame_time_s"] == rows[p["index"]]["frame_time_s"]


def test_interrupted_run_resumes_from_its_journal(tmp_path):
    path = write_experiment(tmp_path, nodes="1 2 3 4")
    out = tmp_path / "run"

    class Stop(Exception):
        pass

    def stop_after_three(p):
        if p["done"] == 3:
            raise Stop

    with pytest.raises(Stop):
        sortlast.run_experiment(path, out=out, progress=stop_after_three)
    assert (out / "journal.jsonl").exists() and not (out / "results.json").exists()
    with pytest.raises(sortlast.UserError, match="resume"):
        sortlast.run_experiment(path, out=out)
    reports = []
    rows = sortlast.run_experiment(path, out=out, resume=True, progress=reports.append)
    assert sum(p["from_journal"] for p in reports) >= 3
    assert len(reports) == 8 and not (out / "journal.jsonl").exists()
    assert simulated(rows) == simulated(sortlast.run_experiment(path))


def test_results_directory_is_not_overwritten(tmp_path):
    path = write_experiment(tmp_path, nodes="1")
    sortlast.run_experiment(path, out=tmp_path / "out")
    with pytest.raises(sortlast.UserError, match="force"):
        sortlast.run_experiment(path, out=tmp_path / "out")
    assert len(sortlast.run_experiment(path, out=tmp_path / "out", force=True)) == 2


def test_loaded_experiment_takes_no_further_overrides(tmp_path):
    experiment = sortlast.load_experiment(str(write_experiment(tmp_path, nodes="1")),
                                          {"image@width": 32, "occlusion@enabled": True})
    assert len(experiment) == 1 and experiment.configurations[0].size == (32, 48)
    assert experiment.overrides == ["image@width=32", "occlusion@enabled=on"]
    with pytest.raises(ValueError, match="load_experiment"):
        sortlast.run_experiment(experiment, {"cluster@nodes": 2})


def test_to_dataframe(tmp_path):
    pandas = pytest.importorskip("pandas")
    path = write_experiment(tmp_path, nodes="1 2")
    rows = sortlast.run_experiment(path, out=tmp_path / "out")
    frame = sortlast.to_dataframe(rows)
    assert isinstance(frame, pandas.DataFrame) and len(frame) == 4
    assert list(frame["nodes"]) == [1, 1, 2, 2]
    from_dir = sortlast.to_dataframe(tmp_path / "out")
    columns = json.loads((tmp_path / "out" / "results.json").read_text())["columns"]
    assert list(from_dir.columns) == columns
    assert from_dir["frame_time_s"].tolist() == frame["frame_time_s"].tolist()


def test_fidelity_is_read_from_the_experiment_and_its_overrides(tmp_path):
    path = write_experiment(tmp_path, nodes="3")
    assert sortlast.load_experiment(str(path)).configurations[0].fidelity == "balanced"
    experiment = sortlast.load_experiment(str(path), ["simulation@fidelity=full"])
    assert [c.fidelity for c in experiment.configurations] == ["full"] * len(
        experiment.configurations)


def test_compositing_algorithm_and_factors_reach_the_rows(tmp_path):
    path = write_experiment(tmp_path, nodes="3")
    experiment = sortlast.load_experiment(
        str(path), ["compositing@algorithm=radix-k", "compositing@k=3", "occlusion@enabled=off"])
    config = experiment.configurations[0]
    assert config.algorithm == "radix-k" and config.radix_k == [3]
    rows = sortlast.run_experiment(experiment, jobs=1)
    assert [r["algorithm"] for r in rows] == ["radix-k 3"] * len(rows)
    assert all(r["bytes_sent"] == r["bytes_received"] for r in rows)


def test_kept_scene_serves_the_next_run_with_its_bricks_and_no_other(tmp_path):
    """keep_scene: the next run with the same generator scene builds nothing and gives the
    rows of a fresh build; a run with another transfer function builds its own (a wrong reuse
    would give the first one's rows); release_kept_scene frees it."""
    from sortlast import _sortlast

    path = write_experiment(tmp_path, nodes="1 2")
    other = {"transfer_function@centres": "0.3 0.6"}
    sortlast.release_kept_scene()
    fresh = simulated(sortlast.run_experiment(path))
    fresh_other = simulated(sortlast.run_experiment(path, other))
    assert fresh != fresh_other  # the two scenes give different rows
    assert not _sortlast._scene_kept()  # without keep_scene nothing stays

    built = _sortlast._scene_builds()
    assert simulated(sortlast.run_experiment(path, keep_scene=True)) == fresh
    assert _sortlast._scene_builds() == built + 1 and _sortlast._scene_kept()
    assert simulated(sortlast.run_experiment(path, keep_scene=True)) == fresh
    assert _sortlast._scene_builds() == built + 1  # the kept bricks, not built again
    assert simulated(sortlast.run_experiment(path, other, keep_scene=True)) == fresh_other
    assert _sortlast._scene_builds() == built + 2
    sortlast.release_kept_scene()
    assert not _sortlast._scene_kept()


def test_a_kept_scenes_bricks_serve_other_render_parameters(tmp_path):
    """Termination and the opacity threshold do not change the bricks: a kept scene's serve
    a run that changes them (and a sweep over them, scene after scene), with the rows of
    bricks built for it, not those of the kept scene's parameters."""
    from sortlast import _sortlast

    path = write_experiment(tmp_path, nodes="1 2")
    opaque = {"transfer_function@opacity": "0.9", "transfer_function@unit_length": "sample"}
    combined = {**opaque, "render@termination": "combined", "render@opacity_threshold": "0.9"}
    sortlast.release_kept_scene()
    default = simulated(sortlast.run_experiment(path, opaque))
    fresh = simulated(sortlast.run_experiment(path, combined))
    assert fresh != default  # the parameters change the rows
    swept = generated.with_sweep(path, [("render@opacity_threshold", ["0.5", "0.99"]),
                                        ("cluster@nodes", ["1", "2"])], tmp_path / "swept.xml")
    fresh_swept = simulated(sortlast.run_experiment(swept, opaque))
    assert fresh_swept[:2] != fresh_swept[2:]
    built = _sortlast._scene_builds()
    assert simulated(sortlast.run_experiment(path, opaque, keep_scene=True)) == default
    assert simulated(sortlast.run_experiment(path, combined, keep_scene=True)) == fresh
    assert simulated(sortlast.run_experiment(swept, opaque, keep_scene=True)) == fresh_swept
    assert _sortlast._scene_builds() == built + 1
    sortlast.release_kept_scene()


def test_a_run_starts_with_the_scene_on_the_kept_bricks(tmp_path):
    """A run over two transfer functions after a run that kept the second one's bricks renders
    that scene first, on them, and builds only the other: in sweep order the kept bricks would
    be dropped for the first scene and the second built again. Rows stay in sweep order and
    equal a fresh run's."""
    from sortlast import _sortlast

    path = write_experiment(tmp_path, nodes="1 2")
    two = generated.with_sweep(path, [("transfer_function@half_width", ["0.1", "0.06"]),
                                      ("cluster@nodes", ["1", "2"])], tmp_path / "two.xml")
    sortlast.release_kept_scene()
    fresh = simulated(sortlast.run_experiment(two))
    assert fresh[:2] != fresh[2:]
    sortlast.run_experiment(path, keep_scene=True)  # half width 0.06
    built = _sortlast._scene_builds()
    order = []
    rows = sortlast.run_experiment(two, keep_scene=True,
                                   progress=lambda p: order.append(p["index"]))
    assert simulated(rows) == fresh
    assert _sortlast._scene_builds() == built + 1
    assert sorted(order[:2]) == [2, 3] and sorted(order[2:]) == [0, 1]
    sortlast.release_kept_scene()


def test_transfer_functions_transparent_in_the_same_places_share_bricks(tmp_path):
    """The bricks read the transfer function only through its table's zero entries: other
    opacities of the same isosurfaces, or opacity per sample instead of per mm, render on the
    kept bricks (no build) with the rows of their own builds; other centres do not."""
    from sortlast import _sortlast

    path = write_experiment(tmp_path, nodes="1 2")
    variants = generated.with_sweep(path, [("transfer_function@opacity", ["0.08", "0.9"]),
                                           ("transfer_function@unit_length", ["1", "sample"]),
                                           ("cluster@nodes", ["1", "2"])], tmp_path / "var.xml")
    one = generated.with_sweep(path, [("cluster@nodes", ["1", "2"])], tmp_path / "one.xml")
    labels = ("transfer_function@opacity", "transfer_function@unit_length")
    sortlast.release_kept_scene()
    fresh = []
    for opacity in ("0.08", "0.9"):  # each scene in a run of its own
        for unit in ("1", "sample"):
            fresh += simulated(sortlast.run_experiment(
                one, {"transfer_function@opacity": opacity, "transfer_function@unit_length": unit}))
    # 0.9 ends rays early, per mm and per sample differently: rows that wrong bricks would move.
    assert len({str(fresh[i:i + 2]) for i in range(0, 8, 2)}) >= 3
    sortlast.run_experiment(path, keep_scene=True)
    built = _sortlast._scene_builds()
    rows = simulated(sortlast.run_experiment(variants, keep_scene=True))
    assert [{k: v for k, v in r.items() if k not in labels} for r in rows] == fresh
    assert _sortlast._scene_builds() == built
    sortlast.run_experiment(path, {"transfer_function@centres": "0.3 0.6"}, keep_scene=True)
    assert _sortlast._scene_builds() == built + 1
    sortlast.release_kept_scene()


def test_a_run_passes_a_finished_scenes_bricks_to_the_next_scene_on_them(tmp_path):
    """Without keep_scene too, a run's next scene renders on the bricks of the one before when
    they are its own (two opacities of the same isosurfaces): one build, the rows of runs of
    each scene alone, and nothing kept after the run."""
    from sortlast import _sortlast

    path = write_experiment(tmp_path, nodes="1 2")
    two = generated.with_sweep(path, [("transfer_function@opacity", ["0.15", "0.9"]),
                                      ("cluster@nodes", ["1", "2"])], tmp_path / "two.xml")
    one = generated.with_sweep(path, [("cluster@nodes", ["1", "2"])], tmp_path / "one.xml")
    per_sample = {"transfer_function@unit_length": "sample"}  # 0.9 ends rays early
    sortlast.release_kept_scene()
    alone = []
    for opacity in ("0.15", "0.9"):
        alone += simulated(sortlast.run_experiment(
            one, {**per_sample, "transfer_function@opacity": opacity}))
    built = _sortlast._scene_builds()
    rows = simulated(sortlast.run_experiment(two, per_sample))
    assert _sortlast._scene_builds() == built + 1
    assert not _sortlast._scene_kept()
    assert alone[:2] != alone[2:]
    assert [{k: v for k, v in r.items() if k != "transfer_function@opacity"} for r in rows] == alone


def test_a_file_datasets_scene_is_never_kept(tmp_path):
    volume = tmp_path / "v.raw"
    np.full((16, 16, 16), 100, dtype=np.uint8).tofile(volume)
    path = tmp_path / "file.xml"
    path.write_text(
        f'<experiment name="file">\n'
        f'  <dataset file="{volume}" format="raw" dims="16 16 16" type="uint8"/>\n'
        f'  <transfer_function preset="isosurfaces" centres="0.5" half_width="0.1" opacity="0.2"/>\n'
        f'  <image width="32" height="24"/>\n'
        f'  <cluster platform="{ROOT / "platforms" / "paper-cluster-32.xml"}" '
        f'nodes="1"/>\n'
        f'</experiment>\n')
    from sortlast import _sortlast

    sortlast.release_kept_scene()
    sortlast.run_experiment(path, keep_scene=True)
    assert not _sortlast._scene_kept()


def test_a_run_holds_one_scenes_bricks_at_a_time(tmp_path):
    """With two jobs, the second scene is built only once the first one's last simulation has
    finished: every configuration of the first is reported before the second exists."""
    from sortlast import _sortlast

    # Two widths of the isosurfaces, two scenes of their own bricks: configurations 0-3 the
    # first's, 4-7 the second's.
    path = generated.with_sweep(write_experiment(tmp_path),
                                [("transfer_function@half_width", ["0.06", "0.1"]),
                                 ("cluster@nodes", ["1", "2", "3", "4"])], tmp_path / "two.xml")
    sortlast.release_kept_scene()
    start = _sortlast._scene_builds()
    seen = []
    sortlast.run_experiment(path, jobs=2, progress=lambda p: seen.append(
        (p["index"] < 4, _sortlast._scene_builds() - start)))
    assert [first for first, _ in seen] == [True] * 4 + [False] * 4
    assert [built for _, built in seen] == [1] * 4 + [2] * 4
