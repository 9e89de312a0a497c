"""Error against cost of the soft-sphere engine: contact duration and steps per contact.

Sweep the normal contact duration t_n as a fraction of the mean free time tau = 1 / omega
(omega the Enskog collision frequency at the MF steady T_tr^eq) and the steps per contact
t_n / dt. Each point is a vmap batch of B independent seeds of an N = 1000 gas at area fraction
0.34 with the paper's r_n = 0.95, r_t^m = 0.4, mu = 0.5, started at the MF steady state
(T_tr = T_tr^eq, spins at T_rot^eq, kept through the smooth elastic equilibration of 0.5), so
the transient is short; driven for DURATION; the steady T_tr and R = T_rot / T_tr are the
means over the last WINDOW = 80% of each run, and their errors the scatter of the B seed means
(independent runs: sd / sqrt(B)). The error of each point is measured against the stiffest,
finest point of the grid (smallest t_n / tau, most steps per contact). t_n / tau = 0.1 is not
in the grid: the engine stops it (overlap 5.1% of the diameter > its 5% limit at this T). Cost: wall seconds
(after compilation) per collision and per unit of simulated time of one N = 1000 system.

    .venv/bin/python benchmarks/simulator/error_cost.py      # ~6 min on 2 idle cores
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
DURATION = float(os.environ.get("EC_DURATION", 5.0))
#: fraction of the run averaged: the start is already near the MF steady state (below)
WINDOW = 0.8
#: (t_n / tau, steps per contact); the last entry is the reference (stiffest, finest).
GRID = [tuple(map(float, p.split(":"))) for p in os.environ.get(
    "EC_GRID", "0.05:10,0.05:25,0.05:50,0.03:10,0.03:25,0.02:10,0.02:20,0.02:100,0.01:10,0.01:25,0.01:100,0.005:25,0.003:25").split(",")]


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
    steady = [measured_steady_state(r, WINDOW, N=N) for r in runs]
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
                particle_steps_per_s=runs[0].info.get("particle_steps_per_s"),
                steps=runs[0].info["steps"] + runs[0].info["equilibration_steps"], collisions=coll)


def derived(rows: list[dict], scene) -> dict:
    """Errors against the last row (the reference), nu / nu_Enskog, linear fits in t_n / tau."""
    ref = rows[-1]
    params = driven_meanfield_params(scene)
    for r in rows:
        r["err_T_tr"] = r["T_tr"] / ref["T_tr"] - 1.0
        r["err_T_tr_sigma"] = float(np.hypot(r["T_tr_err"], ref["T_tr_err"]) / ref["T_tr"])
        r["err_R"] = r["R"] / ref["R"] - 1.0
        r["err_R_sigma"] = float(np.hypot(r["R_err"], ref["R_err"]) / ref["R"])
        r["nu_over_enskog"] = r["collision_frequency"] / float(mf.collision_frequency(params, r["T_tr"]))
    finest = {}
    for r in rows:
        if r["t_n_over_tau"] not in finest or r["steps_per_contact"] > finest[r["t_n_over_tau"]]["steps_per_contact"]:
            finest[r["t_n_over_tau"]] = r
    x = np.array(sorted(finest))
    fit = {}
    for key in ("T_tr", "R", "nu_over_enskog"):
        y = np.array([finest[v][key] for v in x])
        err = np.array([finest[v].get(key + "_err", 1.0) for v in x])
        slope, icpt = np.polyfit(x, y, 1, w=1.0 / err)
        fit[key] = dict(intercept=float(icpt), slope_per_unit_ratio=float(slope), relative_slope=float(slope / icpt))
    return fit


def tabulate(rows, fit, tau, ss) -> str:
    ref = rows[-1]
    table = (f"N = {N}, phi = 0.34, r_n = 0.95, r_t^m = 0.4, mu = 0.5, {B} seeds x {DURATION:g} time units per point "
             f"(+0.5 equilibration); tau = 1/omega = {tau:.4g} at MF T_tr^eq = {float(ss['T_tr_eq']):.4g}. Reference: "
             f"t_n/tau = {ref['t_n_over_tau']:g}, {ref['steps_per_contact']:g} steps per contact. Errors are relative "
             f"to the reference, +- one standard deviation (seed scatter of both).\n\n")
    table += markdown_table(rows, [
        ("t_n_over_tau", "t_n/tau"), ("steps_per_contact", "t_n/dt"), ("dt", "dt"), ("T_tr", "T_tr"), ("T_tr_err", "+-"),
        ("err_T_tr", "T_tr rel. err"), ("err_T_tr_sigma", "+-"), ("R", "R"), ("err_R", "R rel. err"), ("err_R_sigma", "+-"),
        ("nu_over_enskog", "nu / nu_Enskog"), ("s_per_collision", "wall s / collision"), ("s_per_time", "wall s / time unit"),
        ("particle_steps_per_s", "p-steps/s")])
    table += (f"\nLinear fits over t_n/tau at the finest steps per contact of each t_n: T_tr(0) = {fit['T_tr']['intercept']:.4g} "
              f"(relative slope {fit['T_tr']['relative_slope']:.3g} per unit t_n/tau); R(0) = {fit['R']['intercept']:.4g} "
              f"(relative slope {fit['R']['relative_slope']:.3g}); nu/nu_Enskog(0) = {fit['nu_over_enskog']['intercept']:.4g} "
              f"(slope {fit['nu_over_enskog']['slope_per_unit_ratio']:.3g}). MF (paper closure): T_tr^eq = "
              f"{float(ss['T_tr_eq']):.4g}, R = {float(ss['R']):.4g}. Costs are wall seconds after compilation "
              f"(per collision: of all {B} seeds; per time unit: of one N = {N} system); the cheapest points "
              f"carry the per-run host cost (set-up, sampling), and at this machine's load the particle-steps/s "
              f"of the engine varied by 2x between points.\n")
    return table


def main() -> None:
    scene, tau, ss = base_scene()
    if "--table-only" in sys.argv:  # re-derive table and plot from error_cost.json
        data = json.load(open(HERE / "error_cost.json"))
        rows = data["rows"]
    else:
        data = dict(machine=machine(), N=N, seeds=B, duration=DURATION)
        rows = []
        for ratio, spc in GRID:
            row = point(scene, tau, ratio, spc)
            rows.append(row)
            print(json.dumps(row), flush=True)
    fit = derived(rows, scene)
    data.update(rows=rows, fit=fit, tau=tau, theory=ss.as_dict())
    table = tabulate(rows, fit, tau, data["theory"])
    save("error_cost", data, table)
    plot(rows)
    print(table)


def plot(rows) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from roughgas.plotting import save_and_close

    fig, axes = plt.subplots(1, 4, figsize=(18, 4), constrained_layout=True)
    for spc in sorted({r["steps_per_contact"] for r in rows}):
        sel = [r for r in rows if r["steps_per_contact"] == spc]
        x = [r["t_n_over_tau"] for r in sel]
        for ax, key in zip(axes[:2], ("T_tr", "R")):
            ax.errorbar(x, [r["err_" + key] for r in sel], yerr=[r[f"err_{key}_sigma"] for r in sel], marker="o",
                        capsize=3, label=f"t_n/dt = {spc:g}")
        axes[2].plot(x, [r["nu_over_enskog"] for r in sel], "o-", label=f"t_n/dt = {spc:g}")
        axes[3].loglog(x, [r["s_per_collision"] for r in sel], "o-", label=f"t_n/dt = {spc:g}")
    for ax, key in zip(axes[:2], ("T_tr", "R = T_rot/T_tr")):
        ax.set_ylabel(f"relative error of steady {key}")
        ax.axhline(0, color="0.5", lw=0.8)
    axes[2].set_ylabel("collision frequency / Enskog nu")
    axes[2].axhline(1, color="0.5", lw=0.8)
    axes[3].set_ylabel("wall s per collision (after compile)")
    ratios = sorted({r["t_n_over_tau"] for r in rows})
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xticks(ratios, [f"{v:g}" for v in ratios], fontsize=8)
        ax.xaxis.set_minor_formatter(plt.NullFormatter())
        ax.set_xlabel("t_n / tau (mean free time)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    save_and_close(fig, HERE / "error_cost.png", dpi=100)


if __name__ == "__main__":
    sys.exit(main())
