"""The notebooks: stored without outputs, and each runs in quick mode and draws its figures."""

import os
import time
from pathlib import Path

import nbformat
import pytest

NOTEBOOKS = Path(__file__).resolve().parent.parent / "notebooks"
NAMES = sorted(p.name for p in NOTEBOOKS.glob("*.ipynb"))
#: the fewest image/png outputs each notebook must produce in quick mode
MIN_FIGURES = {
    "01_quickstart.ipynb": 3,  # Fig. 5, gait functions, video frames
    "02_deterministic_sa.ipynb": 5,  # Figs. 5-9
    "03_robust.ipynb": 10,  # Figs. 10-12, Fig. 5, Figs. 13-17, FOSM vs MC
    "04_evaluator_in_your_study.ipynb": 4,  # two maps, gain sweep, MC samples
    "05_real_robot.ipynb": 2,  # R_d samples floor vs hobby, Sobol bars
}


def test_the_five_notebooks_are_there():
    assert NAMES == sorted(MIN_FIGURES)


@pytest.mark.parametrize("name", NAMES)
def test_stored_notebook_has_no_outputs(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, f"{name} cell {i}"
        assert "attachments" not in cell, f"{name} cell {i}"


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs_in_quick_mode(name, tmp_path, monkeypatch):
    from nbclient import NotebookClient

    # the kernel inherits this environment: quick mode, and conftest's XLA_FLAGS (2 host
    # devices) and MJX_GAIT_CACHE_DIR (the compile cache)
    monkeypatch.setenv("MJX_GAIT_QUICK", "1")
    monkeypatch.setenv("MJX_GAIT_OUT", str(tmp_path))
    monkeypatch.setenv("MPLBACKEND", "module://matplotlib_inline.backend_inline")
    assert "MJX_GAIT_CACHE_DIR" in os.environ and "XLA_FLAGS" in os.environ
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    t0 = time.perf_counter()
    NotebookClient(
        nb, kernel_name="python3", timeout=600, resources={"metadata": {"path": str(NOTEBOOKS)}}
    ).execute()
    wall = time.perf_counter() - t0
    outputs = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs]
    errors = [o for o in outputs if o.output_type == "error"]
    assert not errors, errors
    pngs = sum("image/png" in o.get("data", {}) for o in outputs)
    assert pngs >= MIN_FIGURES[name], f"{name}: {pngs} figures"
    print(f"{name}: {wall:.1f} s, {pngs} figures")
