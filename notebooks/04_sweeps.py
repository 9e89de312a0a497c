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
# # 04 Parameter sweeps
#
# `roughgas.sweep.theory_grid` evaluates the MF theory on a grid of (r_n, r_t^m, mu) with one
# vmapped, jitted call (sharded across devices when several are visible); `simulate_batch` runs
# a batch of scenes with a simulation engine (`run_batch`: one vmapped computation) and
# tabulates measured against MF steady states.
#
# `ROUGHGAS_NOTEBOOK_SCALE` (default 1) scales the grid sizes and the simulated N.

# %%
import math
import os
import sys
import time
from pathlib import Path

import matplotlib

if "ipykernel" not in sys.modules:
    matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

import roughgas
from roughgas import sweep as S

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

# %% [markdown]
# ## Steady state over r_t^m x mu (paper closure), several r_n

# %%
n = max(11, int(81 * math.sqrt(SCALE)))
rtm = np.linspace(-1.0, 1.0, n)
mu = np.concatenate([np.logspace(-2, 2, n - 1), [np.inf]])
rn = np.array([0.5, 0.8, 0.95, 1.0])
S.theory_grid(rn, rtm, mu)  # compile
t0 = time.perf_counter()
grid = S.theory_grid(rn, rtm, mu)
wall = time.perf_counter() - t0
print(f"{grid['R'].size} grid points in {wall * 1e3:.1f} ms on {grid['devices']} device(s)")
S.save_heatmap(grid, OUT / "04_heatmap.png", quantities=("R", "T_tr_eq", "r_t_eff"))

# %% [markdown]
# R depends on r_n only through <r_t> (the closure's K = mu (1 + r_n)(1 + 1/q)); at mu = inf it
# is q(1+r_t^m)/(1+2q-r_t^m) for every r_n:

# %%
R_inf = grid["R"][:, :, -1]
assert np.allclose(R_inf, R_inf[0], rtol=1e-12)
assert np.allclose(R_inf[0], 0.4 * (1 + rtm) / (1.8 - rtm), rtol=1e-12)
print("R at mu = inf is independent of r_n and equals q(1+r_t^m)/(1+2q-r_t^m)")

# %% [markdown]
# ## Curves over a grid: T_tr(t) and T_rot(t) for every point

# %%
ts = np.linspace(0.0, 20.0, 41)
small_rtm = np.linspace(-1, 1, max(5, n // 4))
small_mu = np.array([0.1, 0.5, np.inf])
S.theory_grid([0.95], small_rtm, small_mu, ts=ts)
t0 = time.perf_counter()
curves = S.theory_grid([0.95], small_rtm, small_mu, ts=ts)
print(f"{curves['R'].size} curves x {ts.size} samples in {time.perf_counter() - t0:.3f} s")
fig, ax = plt.subplots(1, 2, figsize=(10, 3.5), constrained_layout=True)
for j, r in enumerate(small_rtm):
    ax[0].plot(ts, curves["T_tr"][0, j, 1] / curves["T_tr_eq"][0, j, 1], label=f"r_t^m = {r:.2f}")
    ax[1].plot(ts, curves["T_rot"][0, j, 1] / max(curves["T_rot_eq"][0, j, 1], 1e-300))
ax[0].set_ylabel("T_tr / T_tr^eq")
ax[1].set_ylabel("T_rot / T_rot^eq")
for a in ax:
    a.set_xlabel("t")
ax[0].legend(fontsize=7)
fig.suptitle("r_n = 0.95, mu = 0.5")
fig.savefig(OUT / "04_curves.png", dpi=100)

# %% [markdown]
# ## A batch of simulations against the MF steady state
# DSMC (the homogeneous Enskog-Boltzmann gas) for r_t^m from -0.5 to 1 at r_n = 0.95, mu = inf,
# as one vmapped batch. Short runs; the measured steady values are means over the second half.

# %%
from roughgas.scenes import load_scene

N = max(400, int(4000 * SCALE))
base = load_scene("paper-fig1-rtm0.4").replace(
    **{"particles.N": N, "protocol.duration": 10.0, "protocol.equilibration_time": 1.0, "protocol.sample_interval": 0.25}
)
scenes = [base.replace(**{"collision.max_tangential_restitution": r, "protocol.seed": k})
          for k, r in enumerate([-0.5, 0.0, 0.4, 1.0])]
t0 = time.perf_counter()
results, table = S.simulate_batch(scenes, engine="dsmc")
print(f"{len(scenes)} DSMC runs of N = {N} in {time.perf_counter() - t0:.1f} s")
print(f"{'r_t^m':>6} {'T_tr/T_MF':>10} {'R/R_MF':>8}")
for r, a, b in zip(table["rtm"], table["T_tr_ratio"], table["R_ratio"]):
    print(f"{r:6.2f} {a:10.3f} {b:8.3f}")
# The homogeneous gas follows the MF steady state to a few per cent (docs/physics.md#beyond-the-mean-field: R up to 3.6% low).
assert all(abs(a - 1) < 0.1 for a in table["T_tr_ratio"])
plt.close("all")
