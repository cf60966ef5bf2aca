"""Every notebook executes headless and passes (nbclient, the venv's python3 kernel, matplotlib's inline backend)."""

from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def test_the_six_notebooks_exist():
    assert [p.name for p in NOTEBOOKS] == [
        "01_paper_reproduction.ipynb", "02_velocity_vs_force.ipynb", "03_gain_tuning.ipynb",
        "04_build_your_own_scene.ipynb", "05_your_robot.ipynb", "06_dynamic_world.ipynb",
    ]  # fmt: skip


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, monkeypatch):
    monkeypatch.delenv("MPLBACKEND", raising=False)  # Agg would drop the plots; the kernel's inline backend is headless
    notebook = nbformat.read(path, as_version=4)
    assert all(not cell.get("outputs") for cell in notebook.cells if cell.cell_type == "code")  # committed clean
    NotebookClient(notebook, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(path.parent)}}
                   ).execute()  # fmt: skip
    # execute() raises CellExecutionError on the first failing cell; what ran must also have shown something
    outputs = [o for cell in notebook.cells if cell.cell_type == "code" for o in cell.outputs]
    assert any("image/png" in o.get("data", {}) for o in outputs)  # the plots are drawn
    if path.stem.startswith(("01", "04", "05", "06")):
        assert any("<iframe srcdoc=" in str(o.get("data", {}).get("text/html", "")) for o in outputs)  # the replay
    text = "".join(str(o.get("data", {}).get("text/plain", "")) + str(o.get("text", "")) for o in outputs)
    if path.stem.startswith("01"):
        assert "'min_clearance_m'" in text
    if path.stem.startswith("05"):
        assert "'max_orientation_error_deg'" in text and "panda" in text
    if path.stem.startswith("06"):
        assert "impulse [N s]" in text and "latency" in text
