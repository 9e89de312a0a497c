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
# # 01 Mean-field theory of a driven gas of rough spheres
#
# Curves T_tr(t), T_rot(t) of the mean-field (MF) theory (Cafiero & Luding, eq. (1) for D = 2),
# their steady states, the relaxation time t_c, and the paper's two inconsistencies shown
# numerically (see docs/physics.md#collision-rates and #the-2d-gamma, or the README).
#
# Runs top to bottom as a script (`python notebooks/01_theory.py`) or in Jupyter (jupytext
# py:percent). `ROUGHGAS_NOTEBOOK_SCALE` (default 1) scales the number of sample times;
# figures go to `ROUGHGAS_NOTEBOOK_OUT` (default notebooks/out/).

# %%
import math
import os
import sys
from pathlib import Path

import matplotlib

if "ipykernel" not in sys.modules:
    matplotlib.use("Agg")  # run as a script: files only
import matplotlib.pyplot as plt
import numpy as np

import roughgas
from roughgas import meanfield as mf
from roughgas.plotting import rescaled_temperature_figure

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
n_samples = max(21, int(201 * SCALE))

# %% [markdown]
# ## Curves for the paper's Fig. 1 set: r_n = 0.95, mu = inf, r_t^m from -1 to 1
# Start from T_tr(0) = 1, T_rot(0) = 0 (the paper's protocol: equilibrated, spins at rest).

# %%
rtms = [-1.0, -0.5, 0.0, 0.4, 0.7, 1.0]
ts = np.linspace(0.0, 20.0, n_samples)
series, rows = [], []
for rtm in rtms:
    p = mf.MeanFieldParams(0.95, rtm, math.inf)
    ss = mf.steady_state(p, "paper")
    c = mf.solve(p, ts, T_tr0=1.0, T_rot0=0.0, closure="paper")
    series.append(dict(t=ts, T_tr=np.asarray(c.T_tr), T_rot=np.asarray(c.T_rot), T_tr_eq=float(ss.T_tr_eq),
                       T_rot_eq=float(ss.T_rot_eq), t_c=float(ss.t_c), label=f"r_t^m = {rtm:g}"))
    rows.append((rtm, float(ss.R), float(ss.T_tr_eq), float(ss.t_c), float(ss.slow_rate), float(ss.paper_rate)))
fig = rescaled_temperature_figure(series, title="MF theory, r_n = 0.95, mu = inf (Fig. 1 set)")
fig.savefig(OUT / "01_fig1_theory.png", dpi=100)

print(f"{'r_t^m':>6} {'R':>8} {'T_tr^eq':>9} {'t_c':>7} {'slow rate':>10} {'3 gamma omega':>14}")
for r in rows:
    print(f"{r[0]:6.2f} {r[1]:8.4f} {r[2]:9.4f} {r[3]:7.3f} {r[4]:10.4f} {r[5]:14.4f}")

# %% [markdown]
# The steady ratio R = T_rot/T_tr = q (1 + r_t)/(1 + 2q - r_t) = 2 (1 + r_t)/(9 - 5 r_t) at q = 2/5
# does not depend on r_n, phi or the driving. Check it against the long-time limit of the
# integrated curves (an independent route: the ODE, not the closed form):

# %%
for rtm, s in zip(rtms, series):
    R_closed = 2 * (1 + rtm) / (9 - 5 * rtm)
    R_late = s["T_rot"][-1] / s["T_tr"][-1]
    print(f"r_t^m = {rtm:5.2f}: R closed form {R_closed:.6f}, ODE at t = 20: {R_late:.6f}")
    assert abs(R_late - R_closed) < 1e-3 * max(R_closed, 1e-3) + 1e-9

# %% [markdown]
# ## Finite friction: the paper's closure <r_t>(r_n, mu, r_t^m)
# Check value: r_n = 0.95, mu = 0.5, r_t^m = 0.4 gives <r_t> = 0.3634 (the paper: 0.363).

# %%
from roughgas.collision import CollisionRule, impact_averaged_tangential_restitution

rt = float(impact_averaged_tangential_restitution(CollisionRule(0.95, 0.4, 0.5)))
print(f"<r_t>(0.95, mu = 0.5, r_t^m = 0.4) = {rt:.4f}")
assert abs(rt - 0.3634) < 1e-4

mus = np.logspace(-2, 2, 60)
fig, ax = plt.subplots(figsize=(5, 3.5), constrained_layout=True)
for rtm in (0.0, 0.4, 0.7, 1.0):
    ax.semilogx(mus, [float(impact_averaged_tangential_restitution(CollisionRule(0.95, rtm, m))) for m in mus],
                label=f"r_t^m = {rtm:g}")
ax.set_xlabel("mu")
ax.set_ylabel("<r_t>")
ax.legend()
ax.set_title("paper closure, r_n = 0.95")
fig.savefig(OUT / "01_rt_average.png", dpi=100)

# %% [markdown]
# ## Inconsistency 1: "a" in G and omega
# The paper writes G = 4 a n chi sqrt(pi/m) while calling 2a the diameter. With sigma = 2a the
# diameter, the 2D Enskog frequency is nu = 2 n sigma chi sqrt(pi T/m); reading "a" as the
# radius halves every rate and raises T_tr^eq = (m xi0^2 / (G gamma))^(2/3) by 2^(2/3).

# %%
p = mf.MeanFieldParams(0.95, 0.4, 0.5)
G = float(mf.rate_prefactor(p))
a = 0.5 * float(p.diameter)
n = float(p.number_density)
chi = float(mf.pair_correlation(p.area_fraction))
G_radius = 4 * a * n * chi * math.sqrt(math.pi / float(p.mass))
ss = mf.steady_state(p, "paper")
T_radius = (float(p.mass) * float(p.driving_amplitude) ** 2 / (G_radius * float(ss.gamma))) ** (2 / 3)
print(f"G (sigma = diameter) = {G:.4f}, G with a = radius = {G_radius:.4f}, ratio {G_radius / G:.3f}")
print(f"T_tr^eq: {float(ss.T_tr_eq):.4f} vs {T_radius:.4f}; ratio {T_radius / float(ss.T_tr_eq):.4f} = 2^(2/3) = {2 ** (2 / 3):.4f}")
assert abs(T_radius / float(ss.T_tr_eq) - 2 ** (2 / 3)) < 1e-12
# collision frequency at T = 1, phi = 0.34 (docs/physics.md#collision-rates: nu = 2.999)
print(f"nu(T = 1) = {float(mf.collision_frequency(mf.MeanFieldParams(0.95, 0.4, 0.5), 1.0)):.3f}")

# %% [markdown]
# ## Inconsistency 2: the printed gamma is the 3D expression
# gamma = A - B R from the paper's own 2D equations (computed by the package from A, B, C) is
# `two_dimensional_gamma`; the printed form is `printed_gamma`. At r_n = 0.95, r_t = 0.4 they
# differ by a factor 1.71, T_tr^eq by 1.71^(2/3) = 1.43.

# %%
rts = np.linspace(-1, 1, 81)
g2d = [float(mf.steady_state(mf.MeanFieldParams(0.95, r, math.inf), "constant").gamma) for r in rts]
g_form = [float(mf.two_dimensional_gamma(0.95, r)) for r in rts]
g_print = [float(mf.printed_gamma(0.95, r)) for r in rts]
assert np.allclose(g2d, g_form, rtol=1e-12)
ratio = float(mf.printed_gamma(0.95, 0.4) / mf.two_dimensional_gamma(0.95, 0.4))
print(f"printed / 2D gamma at r_t = 0.4: {ratio:.3f};  T_tr^eq ratio {ratio ** (2 / 3):.3f}")
assert abs(ratio - 1.71) < 0.01
fig, ax = plt.subplots(figsize=(5, 3.5), constrained_layout=True)
ax.plot(rts, g2d, label="A - B R (2D equations)")
ax.plot(rts, g_print, "--", label="paper's printed gamma (3D)")
ax.set_xlabel("r_t")
ax.set_ylabel("gamma")
ax.legend()
ax.set_title("r_n = 0.95")
fig.savefig(OUT / "01_gamma.png", dpi=100)

# %% [markdown]
# ## The relaxation: one rate or two
# The exact linearisation is a 2x2 system with a slow and a fast rate; the paper's 3 gamma omega
# approximates the slow one. Their ratio over r_t^m (r_n = 0.95, mu = inf):

# %%
for r in rows:
    print(f"r_t^m = {r[0]:5.2f}: slow rate / (3 gamma omega) = {r[4] / r[5]:.3f}")
plt.close("all")
