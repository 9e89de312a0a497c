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
# # 03 Fitting mean-field parameters to temperature curves
#
# `roughgas.fit` minimises chi^2 of log T (weights from each sample's statistical error) with
# optax L-BFGS, reports Gauss-Newton standard errors and an identifiability verdict from the
# eigen-decomposition of the Fisher matrix. This notebook shows
#
# 1. one run with the paper closure: (r_t^m, mu) are unidentifiable along constant <r_t>;
# 2. runs at several r_n fitted jointly: both are identified;
# 3. a fit of r_t^m to a simulation (DSMC, the homogeneous Enskog-Boltzmann gas; or the
#    soft-sphere simulator with `ROUGHGAS_ENGINE=soft`).
#
# `ROUGHGAS_NOTEBOOK_SCALE` (default 1) scales the simulated N (N = 4000 x scale, at least 500).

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
from roughgas import fit as F
from roughgas.collision import CollisionRule, impact_averaged_tangential_restitution
from roughgas.meanfield import MeanFieldParams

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
TS = np.linspace(0.0, 15.0, 61)  # the sample times of tests/test_fit.py: the compiled fit is reused

# %% [markdown]
# ## 1. One run, paper closure
# Synthetic data: the MF theory at r_n = 0.95, r_t^m = 0.4, mu = 0.2 with 1% noise per sample.

# %%
truth = dict(rtm=0.4, mu=0.2)
run = F.synthetic_run(MeanFieldParams(0.95, truth["rtm"], truth["mu"]), TS, sigma=0.01, seed=3)
single = F.fit(run, "rtm,mu", "paper", start={"rtm": 0.0, "mu": 1.0})
print("estimates      ", single.estimates)
print("standard errors", single.standard_errors)
print("verdict        ", single.identifiability["summary"])
print("unidentified direction", single.identifiability["unidentified"][0]["direction"])
rt_true = float(impact_averaged_tangential_restitution(CollisionRule(0.95, truth["rtm"], truth["mu"])))
print(f"<r_t>: fitted {single.r_t_eff[0]:.4f} +- {single.r_t_eff_se[0]:.4f}, true {rt_true:.4f}")
assert not single.identifiability["identifiable"]

# %% [markdown]
# The loss landscape in (r_t^m, mu) shows the valley of constant <r_t>:

# %%
prob = single.problem
rtm_grid = np.linspace(0.1, 1.0, 31)
s_grid = np.linspace(0.5, 0.99, 31)  # the fit's coordinate s = 1/(1 + mu)
A, Sg = np.meshgrid(rtm_grid, s_grid)
chi2 = prob.chi2_many(np.stack([A.ravel(), Sg.ravel()], axis=1)).reshape(A.shape)
fig, ax = plt.subplots(figsize=(5, 4), constrained_layout=True)
cs = ax.contourf(rtm_grid, (1 - s_grid) / s_grid, np.log10(chi2 - chi2.min() + 1), 20)
fig.colorbar(cs, label="log10(chi^2 - min + 1)")
ax.plot(single.estimates["rtm"], single.estimates["mu"], "r*", ms=12, label="estimate")
ax.plot(truth["rtm"], truth["mu"], "wo", label="truth")
ax.set_xlabel("r_t^m")
ax.set_ylabel("mu")
ax.legend()
ax.set_title("one run: chi^2 is flat along constant <r_t>")
fig.savefig(OUT / "03_valley.png", dpi=100)

# %% [markdown]
# ## 2. Several r_n, fitted jointly (one shared (r_t^m, mu))

# %%
runs = [F.synthetic_run(MeanFieldParams(rn, truth["rtm"], truth["mu"]), TS, sigma=0.01, seed=10 + k, name=f"r_n = {rn}")
        for k, rn in enumerate((0.3, 0.6, 0.95))]
joint = F.fit(runs, "rtm,mu", "paper", start={"rtm": 0.0, "mu": 1.0})
for k in ("rtm", "mu"):
    print(f"{k}: {joint.estimates[k]:.4f} +- {joint.standard_errors[k]:.4f} (truth {truth[k]})")
    assert abs(joint.estimates[k] - truth[k]) < 3 * joint.standard_errors[k]
print("verdict:", joint.identifiability["summary"])
print(f"iterations {joint.iterations}, stopped on {joint.stop_reason}, chi^2/dof = {joint.chi2_per_dof:.3f}")
F.save_fit_plot(joint, OUT / "03_joint_fit.png")

# %% [markdown]
# ## 3. A simulation: r_n = 0.95, mu = inf, r_t^m = 0.4
# The DSMC engine simulates exactly the homogeneous, molecularly chaotic gas the MF theory
# assumes; the fitted r_t^m differs from the input only by the closure's Gaussian assumption
# (the measured R sits 2-3% below q(1+r_t)/(1+2q-r_t), see docs/physics.md#beyond-the-mean-field) and noise.

# %%
from roughgas.scenes import load_scene

engine = os.environ.get("ROUGHGAS_ENGINE", "dsmc")
N = max(500, int(4000 * SCALE))
scene = load_scene("paper-fig1-rtm0.4").replace(
    **{"particles.N": N, "protocol.duration": 15.0, "protocol.sample_interval": 0.25, "protocol.equilibration_time": 2.0}
)
if engine == "dsmc":
    from roughgas import dsmc as engine_module
else:
    from roughgas import simulate as engine_module
sim = engine_module.run(scene)
sim_run = F.RunData(sim.t, sim.T_tr, sim.T_rot, scene.meanfield_params, name=f"{engine}, N = {N}")
sim_fit = F.fit(sim_run, "rtm", "paper")
print(f"{engine}, N = {N}: fitted r_t^m = {sim_fit.estimates['rtm']:.4f} +- {sim_fit.standard_errors['rtm']:.4f} "
      f"(input 0.4); chi^2/dof = {sim_fit.chi2_per_dof:.2f}")
print("per-sample errors of log T (sigma, g):", [round(x, 4) for x in sim_fit.sigmas[0]])
print("MF discrepancy (rms of log T^MF - log T_data):", sim_fit.rms_log_residual[0])
assert abs(sim_fit.estimates["rtm"] - 0.4) < 0.1
F.save_fit_plot(sim_fit, OUT / "03_simulation_fit.png")
plt.close("all")
