"""Error against cost of the soft-sphere engine: contact duration and steps per contact.

Sweep the normal contact duration t_n as a fraction of the mean free time tau = 1 / omega
(omega the Enskog collision frequency at the MF steady T_tr^eq) and the steps per contact
t_n / dt. Each point is a vmap batch of B independent seeds of an N = 1000 gas at area fraction
0.34 with the paper's r_n = 0.95, r_t^m = 0.4, mu = 0.5, started at the MF steady state
(T_tr = T_tr^eq, spins at T_rot^eq, kept through the smooth elastic equilibration of 0.5), so
the transient is short; driven for DURATION; the steady T_tr and R = T_rot / T_tr are the
means over the last WINDOW = 80% of each run, and their errors the scatter of the B seed means
(independent runs: sd / sqrt(B)). The error of each point is measured against the stiffest,
finest point of the grid (smallest t_n / tau, most steps per contact). Cost: wall seconds
(after compilation) per collision and per unit of simulated time of one N = 1000 system.

    .venv/bin/python benchmarks/simulator/error_cost.py      # ~10 min on 2 shared cores
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

from _common import HERE, machine, markdown_table, save

from roughgas import meanfield as mf
from roughgas import simulate
from roughgas.output import driven_meanfield_params, measured_steady_state
from roughgas.scenes import load_scene

N = 1000
B = int(os.environ.get("EC_SEEDS", 8))
DURATION = float(os.environ.get("EC_DURATION", 6.0))
#: fraction of the run averaged: the start is already near the MF steady state (below)
WINDOW = 0.8
#: (t_n / tau, steps per contact); the last entry is the reference (stiffest, finest).
GRID = [tuple(map(float, p.split(":"))) for p in os.environ.get(
    "EC_GRID", "0.1:10,0.1:25,0.1:50,0.1:100,0.05:10,0.05:25,0.05:50,0.03:10,0.03:25,0.01:10,0.01:25").split(",")]


def base_scene():
    s = load_scene("paper-fig3-mu0.5").replace(**{"particles.N": N})
    ss = mf.steady_state(driven_meanfield_params(s), "paper")
    tau = 1.0 / float(ss.omega)
    return s.replace(**{"protocol.initial_temperature": float(ss.T_tr_eq),
                        "protocol.initial_spin_temperature": float(ss.T_rot_eq), "protocol.equilibration_time": 0.5,
                        "protocol.duration": DURATION, "protocol.sample_interval": 0.05}), tau, ss


def point(scene, tau, ratio, spc) -> dict:
    scenes = [scene.replace(**{"numerics.contact_time": ratio * tau, "numerics.steps_per_contact": spc,
                               "protocol.seed": 100 + k}) for k in range(B)]
    t0 = time.perf_counter()
    runs = simulate.run_batch(scenes)
    wall = time.perf_counter() - t0
    compile_s = runs[0].info.get("compile_s", 0.0)
    steady = [measured_steady_state(r, WINDOW) for r in runs]
    T = np.array([s["T_tr"] for s in steady])
    R = np.array([s["R"] for s in steady])
    coll = sum(float(np.asarray(r.collisions)[-1]) for r in runs)  # collisions since t = 0, all seeds
    run_s = max(wall - compile_s, 1e-9)
    simulated = B * (scene.protocol.equilibration_time + scene.protocol.duration)
    return dict(t_n_over_tau=ratio, steps_per_contact=spc, dt=runs[0].info["dt"], t_n=runs[0].info["t_n"],
                T_tr=float(T.mean()), T_tr_err=float(T.std(ddof=1) / np.sqrt(B)),
                R=float(R.mean()), R_err=float(R.std(ddof=1) / np.sqrt(B)),
                collision_frequency=float(np.mean([s.get("collision_frequency", np.nan) for s in steady])),
                wall_s=wall, compile_s=compile_s,
                s_per_collision=run_s * scene.protocol.duration / (scene.protocol.equilibration_time + scene.protocol.duration) / coll,
                s_per_time=run_s / simulated,
                particle_steps_per_s=runs[0].info.get("particle_steps_per_s"))


def main() -> None:
    facts = machine()
    scene, tau, ss = base_scene()
    rows = []
    for ratio, spc in GRID:
        row = point(scene, tau, ratio, spc)
        rows.append(row)
        print(json.dumps(row), flush=True)
    ref = rows[-1]
    for r in rows:
        r["err_T_tr"] = r["T_tr"] / ref["T_tr"] - 1.0
        r["err_T_tr_sigma"] = float(np.hypot(r["T_tr_err"], ref["T_tr_err"]) / ref["T_tr"])
        r["err_R"] = r["R"] / ref["R"] - 1.0
        r["err_R_sigma"] = float(np.hypot(r["R_err"], ref["R_err"]) / ref["R"])
        r["nu_over_enskog"] = r["collision_frequency"] / float(mf.collision_frequency(driven_meanfield_params(scene), r["T_tr"]))
    # Linear extrapolation of T_tr to t_n -> 0 at the finest steps per contact of each t_n.
    finest = {}
    for r in rows:
        if r["t_n_over_tau"] not in finest or r["steps_per_contact"] > finest[r["t_n_over_tau"]]["steps_per_contact"]:
            finest[r["t_n_over_tau"]] = r
    x = np.array(sorted(finest))
    fit = {}
    for key in ("T_tr", "R"):
        y = np.array([finest[v][key] for v in x])
        w = 1.0 / np.array([finest[v][key + "_err"] for v in x])
        slope, icpt = np.polyfit(x, y, 1, w=w)
        fit[key] = dict(intercept=float(icpt), slope_per_unit_ratio=float(slope), relative_slope=float(slope / icpt))
    table = (f"N = {N}, phi = 0.34, r_n = 0.95, r_t^m = 0.4, mu = 0.5, {B} seeds x {DURATION:g} time units per point "
             f"(+0.5 equilibration); tau = 1/omega = {tau:.4g} at MF T_tr^eq = {float(ss.T_tr_eq):.4g}. Reference: "
             f"t_n/tau = {ref['t_n_over_tau']:g}, {ref['steps_per_contact']:g} steps per contact.\n\n")
    table += markdown_table(rows, [
        ("t_n_over_tau", "t_n/tau"), ("steps_per_contact", "t_n/dt"), ("dt", "dt"), ("T_tr", "T_tr"), ("T_tr_err", "+-"),
        ("err_T_tr", "T_tr rel. err"), ("err_T_tr_sigma", "+-"), ("R", "R"), ("err_R", "R rel. err"), ("err_R_sigma", "+-"),
        ("nu_over_enskog", "nu / nu_Enskog"), ("s_per_collision", "wall s / collision"), ("s_per_time", "wall s / time unit")])
    table += (f"\nLinear fit over t_n/tau at the finest steps per contact: T_tr(0) = {fit['T_tr']['intercept']:.4g}, "
              f"dT_tr/T_tr per unit t_n/tau = {fit['T_tr']['relative_slope']:.3g}; R(0) = {fit['R']['intercept']:.4g}, "
              f"relative slope {fit['R']['relative_slope']:.3g}. MF (paper closure): T_tr^eq = {float(ss.T_tr_eq):.4g}, R = {float(ss.R):.4g}.\n")
    save("error_cost", dict(machine=facts, rows=rows, fit=fit, tau=tau, N=N, seeds=B, duration=DURATION,
                            theory=ss.as_dict()), table)
    plot(rows)
    print(table)


def plot(rows) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from roughgas.io import save_figure_atomic

    fig, axes = plt.subplots(1, 3, figsize=(15, 4), constrained_layout=True)
    for spc in sorted({r["steps_per_contact"] for r in rows}):
        sel = [r for r in rows if r["steps_per_contact"] == spc]
        x = [r["t_n_over_tau"] for r in sel]
        for ax, key in zip(axes[:2], ("T_tr", "R")):
            ax.errorbar(x, [r["err_" + key] for r in sel], yerr=[r[f"err_{key}_sigma"] for r in sel], marker="o",
                        capsize=3, label=f"t_n/dt = {spc:g}")
        axes[2].loglog([r["s_per_collision"] for r in sel], [abs(r["err_T_tr"]) + 1e-5 for r in sel], "o-",
                       label=f"t_n/dt = {spc:g}")
    for ax, key in zip(axes[:2], ("T_tr", "R = T_rot/T_tr")):
        ax.set_xscale("log")
        ax.set_xlabel("t_n / tau (mean free time)")
        ax.set_ylabel(f"relative error of steady {key}")
        ax.axhline(0, color="0.5", lw=0.8)
    axes[2].set_xlabel("wall s per collision")
    axes[2].set_ylabel("|relative error of T_tr|")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    save_figure_atomic(fig, HERE / "error_cost.png", dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
