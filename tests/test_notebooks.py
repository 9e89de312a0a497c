"""Every notebook (jupytext py:percent scripts in notebooks/) runs top to bottom at reduced size.

The notebooks are executed in this process with runpy (no Jupyter dependency): an exception,
including a failed ``assert`` of a physical fact inside a notebook, fails the build. Running
in-process lets the notebooks reuse the fits compiled by tests/test_fit.py (same shapes).
ROUGHGAS_NOTEBOOK_SCALE = 0.05 shrinks grids and simulated N; figures go to tmp_path. Each
notebook is also run from another working directory with no output override, as Jupyter
would start it in notebooks/, to check that its paths come from the repository (fits/ found,
figures in notebooks/out/), and its jupytext header declares the folder's pairing.
"""

import re
import runpy
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

REPO = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((REPO / "notebooks").glob("[0-9][0-9]_*.py"))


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


def test_notebooks_are_paired_with_ipynb():
    # the folder's jupytext config and every notebook header declare the same pairing
    config = (REPO / "notebooks" / "jupytext.toml").read_text()
    formats = re.search(r'^formats = "([^"]+)"', config, re.M).group(1)
    assert formats == "ipynb,py:percent"
    for path in NOTEBOOKS:
        assert f"#     formats: {formats}\n" in path.read_text(), path
    try:
        import jupytext
    except ImportError:  # the `notebooks` extra; CI installs only `test`
        return
    for path in NOTEBOOKS:  # and jupytext reads each as a notebook with code and markdown cells
        nb = jupytext.read(path)
        kinds = {c.cell_type for c in nb.cells}
        assert kinds == {"code", "markdown"}, (path, kinds)


def _path_cell(source: str) -> str:
    """The notebook's code cell that sets REPO and OUT (cells start at '# %%' lines)."""
    cells = re.split(r"^# %%.*$", source, flags=re.M)
    (cell,) = [c for c in cells if "\nREPO = " in c]
    return cell


@pytest.mark.parametrize("how", ["jupyter", "script"])
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_paths_resolve_from_the_repository(path, how, tmp_path, monkeypatch):
    # Each notebook's path cell in a copy of the repository layout, default output location.
    # "jupyter": executed without __file__, the working directory notebooks/ (what Jupyter
    # does); "script": with __file__, from an unrelated working directory. Either way the
    # repository is the copy, figures go to its notebooks/out/ (created), fits/ is found.
    repo = tmp_path / "repo"
    (repo / "fits").mkdir(parents=True)
    (repo / "notebooks").mkdir()
    nb = repo / "notebooks" / path.name
    nb.write_text(path.read_text())
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.delenv("ROUGHGAS_NOTEBOOK_OUT", raising=False)
    monkeypatch.delenv("ROUGHGAS_FITS_DIR", raising=False)
    namespace = {"__name__": "__main__"}
    if how == "jupyter":
        monkeypatch.chdir(repo / "notebooks")
    else:
        monkeypatch.chdir(elsewhere)
        namespace["__file__"] = str(nb)
    exec(compile(_path_cell(nb.read_text()), str(nb), "exec"), namespace)
    assert namespace["REPO"] == repo.resolve()
    assert namespace["OUT"] == repo.resolve() / "notebooks" / "out" and namespace["OUT"].is_dir()
    if "ROOT" in namespace:  # 02_paper_figures: the fits/ runs
        assert namespace["ROOT"] == repo.resolve() / "fits"
    assert not list(elsewhere.iterdir())
