"""`pip install .` as a user gets it (bootstrap.sh wheel: the wheel installed into a clean venv,
SORTLAST_WHEEL_VENV): the console command `sortlast` in the venv's bin/, the same executable as
the build's, runs an experiment and `compare` without the CMake tree; the module imports from
site-packages. Run from a scratch directory so that nothing of the source tree is on the path."""

from __future__ import annotations

import csv
import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
VENV = Path(os.environ.get("SORTLAST_WHEEL_VENV", ""))

pytestmark = pytest.mark.skipif(not os.environ.get("SORTLAST_WHEEL_VENV"),
                                reason="needs SORTLAST_WHEEL_VENV (bash bootstrap.sh wheel)")


def run(args: list, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "SORTLAST_PYTHON")}
    return subprocess.run([str(a) for a in args], cwd=cwd, env=env, capture_output=True,
                          text=True)


def test_console_command_is_installed_and_answers_help(tmp_path):
    exe = VENV / "bin" / "sortlast"
    assert exe.is_file() and os.access(exe, os.X_OK)
    help_text = run([exe, "--help"], tmp_path)
    assert help_text.returncode == 0, help_text.stderr
    for command in ("render", "run", "compare", "calibrate-target"):
        assert command in help_text.stdout


def test_module_imports_from_site_packages(tmp_path):
    probe = run([VENV / "bin" / "python", "-c",
                 "import sortlast; print(sortlast.__file__); "
                 "print(sortlast.open_dataset('supernova', size=16, seed=1).dims)"],
                tmp_path)
    assert probe.returncode == 0, probe.stderr
    assert str(VENV) in probe.stdout.splitlines()[0]
    assert str(ROOT / "build" / "python") not in probe.stdout
    assert probe.stdout.splitlines()[1] == "[16, 16, 16]"


def test_a_pip_user_runs_an_experiment_and_compares(tmp_path):
    out = tmp_path / "smoke"
    result = run([VENV / "bin" / "sortlast", "run", ROOT / "experiments" / "smoke.xml",
                  "--set", "cluster@nodes=2", "--out", out], tmp_path)
    assert result.returncode == 0, result.stderr
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert [r["compression"] for r in rows] == ["none", "lzo"]
    measured = tmp_path / "measured.csv"
    measured.write_text("nodes,compression,frame_time_s\n" + "".join(
        f"2,{r['compression']},{float(r['frame_time_s']) * 1.25}\n" for r in rows))
    cmp = run([VENV / "bin" / "sortlast", "compare", measured, out, "--on",
               "nodes,compression"], tmp_path)
    # The clean venv has numpy only (no `tools` extra): the command names what is missing and
    # writes nothing.
    assert cmp.returncode == 2
    assert "compare.png needs matplotlib" in cmp.stderr and "sortlast[tools]" in cmp.stderr
    assert not (out / "compare.csv").exists()
