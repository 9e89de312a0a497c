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
# # 02 The paper's figures: simulation against mean-field theory
#
# Cafiero & Luding plot T_tr/T_tr^eq and T_rot/T_rot^eq against t/t_c for
#
# * Fig. 1: r_n = 0.95, mu = inf (10^7 in the paper), r_t^m from -1 to 1;
# * Fig. 2: r_n = 0.95, mu = 0.5, the same r_t^m;
# * Fig. 3: r_t^m = 0.4 with several mu (a, b) and mu = 0.5 with several r_n (c, d);
#
# all at phi = 0.34. Here T^eq and t_c are those of the MF theory with the paper closure (the
# 2D-consistent gamma, see 01_theory), and the MF curves start from each simulation's first
# sample. Simulations: the run directories in fits/runs/ed/ (event-driven hard discs, the paper's
# method; made by `python fits/make_fits.py --engines ed`) or else fits/runs/soft/ (soft spheres),
# N and engine stated in each legend, when present; otherwise fresh runs at a reduced size with
# `ROUGHGAS_ENGINE` (default dsmc) and N = 11025 x `ROUGHGAS_NOTEBOOK_SCALE` (at least 300).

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
from roughgas import meanfield as mf
from roughgas.fit import driven_params, load_run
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
ROOT = Path(os.environ.get("ROUGHGAS_FITS_DIR", REPO / "fits"))
RUN_ENGINES = ("ed", "soft")  # the first with a run directory for a scene is plotted
ENGINE = os.environ.get("ROUGHGAS_ENGINE", "dsmc")
N_FRESH = max(300, int(11025 * SCALE))
DURATION = 20.0 if SCALE >= 1 else max(4.0, 20.0 * SCALE)
FIGURES = {
    "fig1": [f"paper-fig1-rtm{r}" for r in ("-1", "-0.5", "0", "0.4", "0.7", "1")],
    "fig2": [f"paper-fig2-rtm{r}" for r in ("-1", "-0.5", "0", "0.4", "0.7", "1")],
    "fig3ab": [f"paper-fig3-mu{m}" for m in ("0.1", "0.2", "0.5", "1", "inf")],
    "fig3cd": [f"paper-fig3-rn{r}" for r in ("0.5", "0.7", "0.8", "0.9", "0.95")],
}
if SCALE < 1:  # CI: a few curves per figure
    FIGURES = {k: v[:: max(1, int(round(1 / max(SCALE, 0.2))))] for k, v in FIGURES.items()}


# %%
def simulation(name):
    """(t, T_tr, T_rot, scene, label) from fits/runs/{ed,soft}/<name> or a fresh reduced run."""
    for engine in RUN_ENGINES:
        d = ROOT / "runs" / engine / name
        if (d / "temperatures.csv").is_file():
            run, scene = load_run(d)
            return run.t, run.T_tr, run.T_rot, scene, f"{engine}, N = {scene.particles.N}"
    import importlib

    module = importlib.import_module({"soft": "roughgas.simulate", "dsmc": "roughgas.dsmc", "ed": "roughgas.ed"}[ENGINE])
    scene = load_scene(name).replace(**{"particles.N": N_FRESH, "protocol.duration": DURATION,
                                        "protocol.equilibration_time": min(5.0, DURATION / 2),
                                        "protocol.sample_interval": DURATION / 40})
    res = module.run(scene)
    return np.asarray(res.t), np.asarray(res.T_tr), np.asarray(res.T_rot), scene, f"{ENGINE}, N = {N_FRESH}"


def label_of(scene, key):
    c = scene.collision
    if key in ("fig1", "fig2"):
        return f"r_t^m = {c.max_tangential_restitution:g}"
    if key == "fig3ab":
        return f"mu = {c.friction:g}"
    return f"r_n = {c.normal_restitution:g}"


def figure(key, names, title):
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    rows = []
    for i, name in enumerate(names):
        t, T_tr, T_rot, scene, how = simulation(name)
        params = driven_params(scene)
        ss = mf.steady_state(params, "paper")
        theory = mf.solve(params, t - t[0], T_tr0=float(T_tr[0]), T_rot0=float(T_rot[0]), closure="paper")
        x = (t - t[0]) / float(ss.t_c)
        c = colors[i % len(colors)]
        lab = label_of(scene, key)
        axes[0].plot(x, T_tr / float(ss.T_tr_eq), ".", ms=2.5, color=c, label=f"{lab} ({how})")
        axes[0].plot(x, np.asarray(theory.T_tr) / float(ss.T_tr_eq), "-", color=c, lw=1)
        if float(ss.T_rot_eq) > 0:
            axes[1].plot(x, T_rot / float(ss.T_rot_eq), ".", ms=2.5, color=c)
            axes[1].plot(x, np.asarray(theory.T_rot) / float(ss.T_rot_eq), "-", color=c, lw=1)
        late = t >= t[0] + 0.5 * (t[-1] - t[0])
        rot_mf = float(np.mean(np.asarray(theory.T_rot)[late]))
        rows.append((name, how, float(np.mean(T_tr[late]) / np.mean(np.asarray(theory.T_tr)[late])),
                     float(np.mean(T_rot[late]) / rot_mf) if rot_mf > 0 else math.nan))
    axes[0].set_ylabel("T_tr / T_tr^eq")
    axes[1].set_ylabel("T_rot / T_rot^eq")
    for ax in axes:
        ax.set_xlabel("t / t_c")
        ax.axhline(1.0, color="0.6", lw=0.8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{title}: dots simulation, lines MF theory (paper closure)")
    fig.savefig(OUT / f"02_{key}.png", dpi=100)
    print(title)
    for r in rows:
        print(f"  {r[0]:<22} {r[1]:<18} late T_tr sim/MF = {r[2]:.3f}, T_rot sim/MF = {r[3]:.3f}")
    return rows


# %% [markdown]
# ## Fig. 1: r_n = 0.95, mu = inf

# %%
fig1 = figure("fig1", FIGURES["fig1"], "Fig. 1 (r_n = 0.95, mu = inf)")

# %% [markdown]
# ## Fig. 2: r_n = 0.95, mu = 0.5

# %%
fig2 = figure("fig2", FIGURES["fig2"], "Fig. 2 (r_n = 0.95, mu = 0.5)")

# %% [markdown]
# ## Fig. 3a-b: r_n = 0.95, r_t^m = 0.4, several mu; Fig. 3c-d: mu = 0.5, r_t^m = 0.4, several r_n

# %%
fig3ab = figure("fig3ab", FIGURES["fig3ab"], "Fig. 3a-b (r_n = 0.95, r_t^m = 0.4)")
fig3cd = figure("fig3cd", FIGURES["fig3cd"], "Fig. 3c-d (mu = 0.5, r_t^m = 0.4)")

# %% [markdown]
# For mu = inf (Fig. 1) the MF theory describes the simulations to within 10% in the late
# (steady) half of every run (the hard-disc and soft-sphere gases sit a few per cent above it:
# collective flow, see benchmarks/ed/README.md);
# at finite mu the paper closure can be off by much more (Fig. 3a-b at mu = 0.1). The per-cent
# level differences are the subject of fits/README.md.

# %%
for name, how, a, b in fig1:
    assert 0.9 < a < 1.1, (name, a)
for rows in (fig2, fig3ab, fig3cd):
    for name, how, a, b in rows:
        assert math.isfinite(a) and a > 0, (name, a)
plt.close("all")
