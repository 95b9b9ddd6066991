"""Execute the notebooks under notebooks/ in fast mode (BIPED5_FAST=1) and check no cell fails."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat", reason="nbformat is needed to read the notebooks")
nbclient = pytest.importorskip("nbclient", reason="nbclient is needed to execute the notebooks")
pytest.importorskip("ipykernel", reason="ipykernel is needed for the notebooks' Python kernel")

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "notebooks").glob("*.ipynb"))


def test_notebooks_are_found_and_stored_without_outputs():
    assert [p.name for p in NOTEBOOKS] == ["01_model.ipynb", "02_paper_walk.ipynb", "03_push_recovery.ipynb",
                                         "04_terrain.ipynb"]
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        nbformat.validate(nb)
        for cell in nb.cells:
            if cell.cell_type == "code":
                assert not cell.outputs and cell.execution_count is None, f"{path.name}: outputs committed"


@pytest.fixture
def fast_env(monkeypatch):
    """The kernel inherits os.environ: fast mode, and the biped5 these tests import first
    (an installed one carries the compiled kernel, which a source tree has only when it is
    installed editable)."""
    import biped5

    monkeypatch.setenv("BIPED5_FAST", "1")
    path = os.environ.get("PYTHONPATH")
    package_root = Path(biped5.__file__).resolve().parent.parent
    monkeypatch.setenv("PYTHONPATH", str(package_root) + (os.pathsep + path if path else ""))


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs_without_errors(path, tmp_path, fast_env):
    nb = nbformat.read(path, as_version=4)
    client = nbclient.NotebookClient(
        nb, timeout=600, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}})
    try:
        client.execute()
    except nbclient.exceptions.CellExecutionError as error:
        pytest.fail(f"{path.name} failed in fast mode:\n{error}")
    errors = [output for cell in nb.cells if cell.cell_type == "code"
              for output in cell.outputs if output.output_type == "error"]
    assert not errors, f"{path.name}: {errors}"
    if path.stem == "02_paper_walk":  # its files land in the working directory (tmp_path)
        written = {p.name for p in (tmp_path / "out" / "02_paper_walk").iterdir()}
        assert {"hip_swing_positions.png", "joint_torques.png", "com_support.png", "speed_steps.png",
                "adaptive.html"} <= written, written
    if path.stem == "04_terrain":
        written = {p.name for p in (tmp_path / "out" / "04_terrain").iterdir()}
        assert {"positions.png", "stairs.html"} <= written, written
