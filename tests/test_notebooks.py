"""Every notebook (jupytext py:percent scripts in notebooks/) runs top to bottom at reduced size.

The notebooks are executed in this process with runpy (no Jupyter dependency): an exception,
including a failed ``assert`` of a physical fact inside a notebook, fails the build. Running
in-process lets the notebooks reuse the fits compiled by tests/test_fit.py (same shapes).
ROUGHGAS_NOTEBOOK_SCALE = 0.05 shrinks grids and simulated N; figures go to tmp_path.
"""

import runpy
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

NOTEBOOKS = sorted((Path(__file__).resolve().parent.parent / "notebooks").glob("[0-9][0-9]_*.py"))


def test_all_four_notebooks_exist():
    names = [p.stem for p in NOTEBOOKS]
    assert names[:4] == ["01_theory", "02_paper_figures", "03_fitting", "04_sweeps"], names


@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    monkeypatch.setenv("ROUGHGAS_NOTEBOOK_SCALE", "0.05")
    monkeypatch.setenv("ROUGHGAS_NOTEBOOK_OUT", str(tmp_path))
    monkeypatch.setenv("MPLBACKEND", "Agg")
    try:
        runpy.run_path(str(path), run_name="__main__")
    finally:
        plt.close("all")
    assert list(tmp_path.glob("*.png")), "the notebook wrote no figure"
