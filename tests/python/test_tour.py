"""experiments/tour.ipynb runs from top to bottom in the project's venv (nbclient, a fresh
kernel, the repository root as its directory), so the tour cannot rot: every cell executes
without an error, the comparison cell lists the example's one-sided key, and the render shows."""

from __future__ import annotations

import nbformat
from nbclient import NotebookClient
from support import ROOT


def test_the_tour_notebook_runs(tmp_path):
    notebook = nbformat.read(ROOT / "experiments" / "tour.ipynb", as_version=4)
    NotebookClient(notebook, timeout=120, kernel_name="python3",
                   resources={"metadata": {"path": str(ROOT)}}).execute()
    outputs = [o for cell in notebook.cells if cell.cell_type == "code" for o in cell.outputs]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.get("text", "") for o in outputs if o.output_type == "stream")
    assert "median |error|" in text
    assert "'nodes': '4', 'compression': 'none', 'status': 'measured only'" in text
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert len(images) == 2  # the render and the speedup plot
