"""Error translation: a C++ UserError arrives as sortlast.UserError (a ValueError) with the
message the command line prints, file:line and field included; wrong argument types are
TypeErrors."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest
from support import ROOT, write_experiment

import sortlast

SCENE = (ROOT / "experiments" / "scenes" / "default.xml").read_text()


def line_of(text: str, needle: str) -> int:
    return next(i for i, line in enumerate(text.splitlines(), 1) if needle in line)


def test_user_error_is_a_value_error():
    assert issubclass(sortlast.UserError, ValueError)


def test_internal_error_is_a_runtime_error():
    with pytest.raises(RuntimeError, match=r"errors\.cpp:\d+: internal error: broken") as raised:
        sortlast._sortlast._raise_internal_error("broken")
    assert not isinstance(raised.value, ValueError)


def test_bad_scene_field_names_file_line_and_field_as_the_cli_does(cli, tmp_path):
    text = SCENE.replace('step="0.5"', 'step="-0.5"')
    path = tmp_path / "bad-scene.xml"
    path.write_text(text)
    with pytest.raises(sortlast.UserError) as raised:
        sortlast.render(str(path))
    message = str(raised.value)
    assert f"{path}:{line_of(text, 'step=')}: render@step" in message
    run = subprocess.run([str(cli), "render", str(path)], capture_output=True, text=True)
    assert run.returncode == 2
    assert run.stderr.strip() == f"sortlast: error: {message}"


def test_unknown_attribute_is_located(tmp_path):
    text = SCENE.replace('<image width="1024"', '<image widht="3" width="1024"')
    path = tmp_path / "typo.xml"
    path.write_text(text)
    with pytest.raises(sortlast.UserError, match=rf"{path}:{line_of(text, 'widht')}:.*widht"):
        sortlast.render(str(path))


def test_bad_experiment_field_is_located(tmp_path):
    path = write_experiment(tmp_path, nodes="1 2")
    text = path.read_text().replace('cores_per_node="2"', 'cores_per_node="0"')
    path.write_text(text)
    where = rf"{path}:{line_of(text, 'cores_per_node')}: cluster@cores_per_node"
    with pytest.raises(sortlast.UserError, match=where):
        sortlast.load_experiment(str(path))
    with pytest.raises(sortlast.UserError, match=where):
        sortlast.run_experiment(path)


def test_bad_override_names_the_key(tmp_path):
    path = write_experiment(tmp_path, nodes="1 2")
    with pytest.raises(sortlast.UserError, match=r"--set cluster@nodes: value '0'"):
        sortlast.load_experiment(str(path), {"cluster@nodes": 0})
    with pytest.raises(sortlast.UserError, match="no_such@key"):
        sortlast.load_experiment(str(path), ["no_such@key=1"])
    with pytest.raises(TypeError):
        sortlast.load_experiment(str(path), "cluster@nodes=2")


def test_render_arguments_are_checked():
    scene = str(ROOT / "experiments" / "scenes" / "default.xml")
    with pytest.raises(sortlast.UserError, match="--termination: expected one of"):
        sortlast.render(scene, termination="sometimes")
    with pytest.raises(sortlast.UserError, match="--step"):
        sortlast.render(scene, step=0)
    with pytest.raises(sortlast.UserError, match="--size"):
        sortlast.render(scene, size=(0, 10))
    with pytest.raises(TypeError, match="unexpected keyword argument 'stepsize'"):
        sortlast.render(scene, stepsize=1)
    with pytest.raises(sortlast.UserError, match="transfer_function"):
        sortlast.render(dataset="supernova")
    with pytest.raises(sortlast.UserError, match="needs a scene file, a volume or a dataset"):
        sortlast.render(transfer_function="head-tents")


def test_wrong_dtype_is_a_type_error():
    with pytest.raises(TypeError):
        sortlast.Volume.from_array(np.zeros((2, 2, 2), dtype=np.float64))
    with pytest.raises(TypeError):
        sortlast.Volume.from_array([[[1, 2]]])


def test_missing_file_is_a_user_error(tmp_path):
    with pytest.raises(sortlast.UserError, match="missing.raw"):
        sortlast.open_dataset(str(tmp_path / "missing.raw"), format="raw", dims=(2, 2, 2),
                              type="uint8")
