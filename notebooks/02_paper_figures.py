# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # 02 The paper's figures: every engine beside the mean-field closures
#
# Cafiero & Luding plot T_tr/T_tr^eq and T_rot/T_rot^eq against the rescaled time t gamma^{2/3}
# (proportional to t/t_c) for
#
# * Fig. 1: r_n = 0.95, mu = inf (10^7 in the paper), (a)-(b) r_t^m > 0, (c)-(d) r_t^m <= 0;
# * Fig. 2: r_n = 0.95, mu = 0.5, the same r_t^m;
# * Fig. 3: r_t^m = 0.4 with several mu (a, b) and mu = 0.5 with several r_n (c, d);
#
# all at phi = 0.34, from event-driven simulations at N = 11025. Here each figure shows in the
# same panels the event-driven hard discs (the paper's method), DSMC (the homogeneous
# Enskog-Boltzmann gas the theory assumes) and the soft spheres (contact law in the legend), with
# the MF curves of the three closures (`paper`, `coulomb`, `constant`; docs/physics.md): colour
# for the parameter, marker for the engine, line style for the closure. T^eq and t_c are those of
# the paper closure (2D-consistent gamma, see 01_theory); the MF curves start from the first
# sample of the event-driven run. The runs are read from fits/runs/<engine>/ (made by
# `python fits/make_fits.py`), not re-simulated; the drawing is fits/paper_figures.py, which also
# writes fits/fig{1,2,3}.png. Without run directories (a bare checkout) the notebook runs each
# scene afresh at a reduced size with `ROUGHGAS_ENGINE` (default dsmc) and N = 11025 x
# `ROUGHGAS_NOTEBOOK_SCALE` (at least 300).

# %%
import math
import os
import sys
from pathlib import Path

import matplotlib

if "ipykernel" not in sys.modules:
    matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import roughgas
from roughgas.scenes import load_scene

SCALE = float(os.environ.get("ROUGHGAS_NOTEBOOK_SCALE", "1"))
# Paths from the repository, not the working directory: Jupyter starts in notebooks/, a script
# may run from anywhere. The repository is the first directory above this notebook (or above
# the working directory, where __file__ is not defined) that holds fits/ and notebooks/.
_START = Path(globals().get("__file__", Path.cwd() / "_")).resolve().parent
REPO = next((d for d in (_START, *_START.parents) if (d / "fits").is_dir() and (d / "notebooks").is_dir()), None)
if REPO is None:
    raise FileNotFoundError(f"no roughgas repository (fits/ and notebooks/) above {_START}")
OUT = Path(os.environ.get("ROUGHGAS_NOTEBOOK_OUT", REPO / "notebooks" / "out"))  # figures
OUT.mkdir(parents=True, exist_ok=True)
ROOT = Path(os.environ.get("ROUGHGAS_FITS_DIR", REPO / "fits"))  # the run directories: ROOT/runs/<engine>/<scene>
ENGINE = os.environ.get("ROUGHGAS_ENGINE", "dsmc")
N_FRESH = max(300, int(11025 * SCALE))
DURATION = 20.0 if SCALE >= 1 else max(4.0, 20.0 * SCALE)

# %%
sys.path.insert(0, str(REPO / "fits"))
import paper_figures as P  # noqa: E402  (fits/paper_figures.py)

from_runs = P.runs_source(ROOT / "runs")


def fresh(name):
    """A reduced run of scene ``name`` with ENGINE (used only where fits/runs has none)."""
    import importlib

    module = importlib.import_module({"soft": "roughgas.simulate", "dsmc": "roughgas.dsmc", "ed": "roughgas.ed"}[ENGINE])
    scene = load_scene(name).replace(**{"particles.N": N_FRESH, "protocol.duration": DURATION,
                                        "protocol.equilibration_time": min(5.0, DURATION / 2),
                                        "protocol.sample_interval": DURATION / 40})
    res = module.run(scene)
    return P.Series(np.asarray(res.t), np.asarray(res.T_tr), np.asarray(res.T_rot), scene,
                    scene.collision.tangential_model if ENGINE == "soft" else None)


def source(name):
    return from_runs(name) or {ENGINE: fresh(name)}


# At reduced size (the test suite) a few curves per figure: every k-th scene of each panel.
k = 1 if SCALE >= 1 else int(round(1 / max(SCALE, 0.2)))
SUBSET = None if k == 1 else {n for _, pairs in P.FIGURES.values() for _, ns in pairs for n in ns[::k]}


def figure(key):
    fig, rows = P.paper_figure(key, source, names=SUBSET)
    fig.savefig(OUT / f"02_{key}.png", dpi=100)
    title = P.FIGURES[key][0]
    for tex, plain in (("$", ""), ("\\mu", "mu"), ("\\infty", "inf"), ("\\leq", "<=")):
        title = title.replace(tex, plain)
    print(title, "- late-half means, simulation over MF:")
    print(P.format_rows(rows))
    return rows


# %% [markdown]
# ## Fig. 1: r_n = 0.95, mu = inf (the three closures coincide: r_t = r_t^m)

# %%
fig1 = figure("fig1")

# %% [markdown]
# ## Fig. 2: r_n = 0.95, mu = 0.5

# %%
fig2 = figure("fig2")

# %% [markdown]
# ## Fig. 3: r_t^m = 0.4; (a)-(b) r_n = 0.95, several mu; (c)-(d) mu = 0.5, several r_n

# %%
fig3 = figure("fig3")

# %% [markdown]
# For mu = inf (Fig. 1) the MF theory describes every engine to within 10% in the late (steady)
# half of every run: DSMC to its statistical error and its known non-Gaussian offset, the dense
# hard-disc and soft-sphere gases a few per cent above it (collective flow, benchmarks/ed/README.md).
# At finite mu the paper closure can be off by much more (Fig. 3a-b at mu = 0.1: DSMC's T_tr
# about 25% above it); the `coulomb` closure (the per-collision Coulomb r_t averaged over
# Gaussian velocities and spins) follows DSMC there too. fits/README.md has the fitted numbers.

# %%
rows = fig1 + fig2 + fig3
for r in fig1:
    assert 0.9 < r["T_tr/paper"] < 1.1, r
for r in rows:
    assert math.isfinite(r["T_tr/paper"]) and r["T_tr/paper"] > 0, r
    if r["engine"] == "dsmc":
        # DSMC solves the Enskog-Boltzmann equation whose Gaussian moment closure with the
        # per-collision Coulomb r_t is the coulomb closure (= constant = paper at mu = inf): its
        # late T_tr differs only by the non-Gaussian offset (steady T_tr within 0.83% of the
        # closure over the paper's sets, benchmarks/engines/table.md) and statistics (relative
        # scatter of a sample's T_tr ~ sqrt(2/N), shrunk by the late-half average: < 1/sqrt(N)).
        tol = 0.02 + 1 / math.sqrt(r["N"])
        assert abs(r["T_tr/coulomb"] - 1) < tol, (r, tol)
plt.close("all")
