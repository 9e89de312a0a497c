"""Steady states of the paper's parameter sets from every engine, and speed against error.

Engines: the MF theory with the ``paper`` and ``coulomb`` closures (and ``constant``), the
DSMC engine (``roughgas.dsmc``, exact for the homogeneous Enskog-Boltzmann equation) and the
soft-sphere simulator (``roughgas.simulate``, small N, a subset of the sets).

Stages (each caches its results in results/<stage>.json; rerun a stage by deleting its file):

    python benchmarks/engines/compare.py dsmc      # all 23 packaged paper scenes, N = 11025
    python benchmarks/engines/compare.py soft      # soft-sphere subset, N = 256
    python benchmarks/engines/compare.py speed     # cost vs error for paper-fig2-rtm0.4
    python benchmarks/engines/compare.py speed-soft  # only the speed stage's soft row, from the
                                                     # current soft.json (MF/DSMC rows kept)
    python benchmarks/engines/compare.py report    # table.md, speed.md, comparison.png

Steady values: mean over t >= STEADY_FROM of each run, error = standard error over the
independent seeds (DSMC) or the blocking error (single soft-sphere runs). MF values use the
driving of a momentum-conserving simulation, xi0^2 (1 - 1/N).
"""

from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from _machine import machine  # noqa: E402

RESULTS = HERE / "results"

FIG1 = [f"paper-fig1-rtm{x}" for x in ("-1", "-0.5", "0", "0.4", "0.7", "1")]
FIG2 = [f"paper-fig2-rtm{x}" for x in ("-1", "-0.5", "0", "0.4", "0.7", "1")]
FIG3_MU = [f"paper-fig3-mu{x}" for x in ("0.1", "0.2", "0.5", "1", "inf")]
FIG3_RN = [f"paper-fig3-rn{x}" for x in ("0.5", "0.7", "0.8", "0.9", "0.95")]
ALL = FIG1 + FIG2 + FIG3_MU + FIG3_RN
SOFT_SUBSET = ["paper-fig1-rtm0.4", "paper-fig2-rtm0", "paper-fig2-rtm0.4", "paper-fig2-rtm1", "paper-fig3-mu0.1"]
CLOSURES = ("constant", "paper", "coulomb")
STEADY_FROM = 10.0
DSMC_N, DSMC_DURATION, DSMC_SEEDS = 11025, 200.0, 4  # sequential method: ~1 min for all 23 sets
SOFT_N, SOFT_DURATION = 256, 30.0


def _save(stage: str, data: dict) -> None:
    from roughgas.io import write_json_atomic

    write_json_atomic(RESULTS / f"{stage}.json", data)


def _load(stage: str) -> dict | None:
    path = RESULTS / f"{stage}.json"
    return json.loads(path.read_text()) if path.is_file() else None


def _scene(name, N, duration, seed):
    from roughgas.scenes import load_scene

    return load_scene(name).replace(**{"particles.N": N, "protocol.duration": duration, "protocol.seed": seed})


def _steady(result, start=STEADY_FROM):
    mask = np.asarray(result.t) >= start
    T = float(np.mean(result.T_tr[mask]))
    Tr = float(np.mean(result.T_rot[mask]))
    return T, Tr / T


def theory(names, N) -> dict:
    """closure -> name -> {T_tr, R, r_t_eff}; also the coulomb closure's <r_t> and sticking fraction."""
    from roughgas.meanfield import CoulombClosure, steady_state
    from roughgas.output import driven_meanfield_params

    out = {c: {} for c in CLOSURES}
    out["coulomb_mean_r_t"] = {}
    out["coulomb_sticking"] = {}
    cl = CoulombClosure()
    for name in names:
        p = driven_meanfield_params(_scene(name, N, 20.0, 0))
        for c in CLOSURES:
            ss = steady_state(p, c)
            out[c][name] = {"T_tr": float(ss.T_tr_eq), "R": float(ss.R), "r_t_eff": float(ss.r_t_eff)}
        out["coulomb_mean_r_t"][name] = float(cl.mean_tangential_restitution(p))
        out["coulomb_sticking"][name] = float(cl.sticking_probability(p, 1.0, cl.steady_ratio(p)))
    return out


def stage_dsmc() -> dict:
    from roughgas import dsmc

    scenes = [_scene(n, DSMC_N, DSMC_DURATION, 1000 * s + i) for s in range(DSMC_SEEDS) for i, n in enumerate(ALL)]
    t0 = time.perf_counter()
    results = dsmc.run_batch(scenes)
    wall = time.perf_counter() - t0
    from roughgas.output import measured_steady_state

    per = {n: [] for n in ALL}
    for sc, r in zip(scenes, results):
        m = measured_steady_state(r, fraction=1.0 - STEADY_FROM / DSMC_DURATION)
        per[sc.name].append((m["T_tr"], m["R"], m["T_tr_err"], m["R_err"]))
    rows = {}
    for n, vals in per.items():
        v = np.array(vals)
        # error of the seed mean: blocking errors of the runs combined (the scatter of two seeds
        # is too few values to estimate an error); the seed scatter is recorded beside it
        err = np.sqrt(np.sum(v[:, 2:] ** 2, axis=0)) / len(v)
        scatter = v[:, :2].std(0, ddof=1) / math.sqrt(len(v)) if len(v) > 1 else np.full(2, np.nan)
        rows[n] = {"T_tr": v[:, 0].mean(), "T_tr_err": err[0], "R": v[:, 1].mean(), "R_err": err[1],
                   "T_tr_seed_scatter": scatter[0], "R_seed_scatter": scatter[1], "per_seed": v.tolist()}
    info = results[0].info
    return {"rows": rows, "N": DSMC_N, "duration": DSMC_DURATION, "seeds": DSMC_SEEDS, "wall_s": wall, "method": info["method"],
            "compile_s": info["compile_s"], "collisions_per_s": info["collisions_per_s"], "dt": info["dt"],
            "collisions": int(sum(int(r.collisions[-1]) for r in results)), "machine": machine()}


def stage_soft() -> dict:
    from roughgas import simulate
    from roughgas.output import measured_steady_state

    scenes = [_scene(n, SOFT_N, SOFT_DURATION, 7) for n in SOFT_SUBSET]
    t0 = time.perf_counter()
    results = simulate.run_batch(scenes)
    wall = time.perf_counter() - t0
    rows = {}
    for sc, r in zip(scenes, results):
        m = measured_steady_state(r, fraction=1.0 - STEADY_FROM / SOFT_DURATION)
        rows[sc.name] = {"T_tr": m["T_tr"], "T_tr_err": m["T_tr_err"], "R": m["R"], "R_err": m["R_err"]}
    info = results[0].info
    return {"rows": rows, "N": SOFT_N, "duration": SOFT_DURATION, "tangential_model": scenes[0].collision.tangential_model,
            "wall_s": wall, "compile_s": info.get("compile_s"), "machine_after": machine(),
            "particle_steps_per_s": info.get("particle_steps_per_s"), "dt": info.get("dt"), "machine": machine()}


def stage_speed() -> dict:
    """Cost against error for one set (paper-fig2-rtm0.4) across engines and sizes.

    Reference: the DSMC stage's value for this set (N = 11025, 2 x 100 time units). Each DSMC
    configuration runs 4 seeds in one batch; its error is the rms deviation of the 4 steady
    values from the reference (statistical and systematic together). Cost: wall seconds per
    run, after compilation (a second, identical call).
    """
    from roughgas import dsmc
    from roughgas.meanfield import steady_state
    from roughgas.output import driven_meanfield_params

    name = "paper-fig2-rtm0.4"
    ref = _load("dsmc")["rows"][name]
    rows = []
    p = driven_meanfield_params(_scene(name, DSMC_N, 20.0, 0))
    for c in ("paper", "coulomb"):
        steady_state(p, c)
        t0 = time.perf_counter()
        for _ in range(20):
            ss = steady_state(p, c)
            float(ss.T_tr_eq)
        cost = (time.perf_counter() - t0) / 20
        rows.append({"engine": f"MF {c}", "config": "closed-form steady state", "wall_s": cost,
                     "T_tr": float(ss.T_tr_eq), "R": float(ss.R)})
    configs = [("sequential", N, duration, None) for N, duration in ((500, 20.0), (2000, 20.0), (2000, 60.0), (11025, 20.0))]
    configs += [("ntc", 2000, 60.0, 0.05), ("ntc", 11025, 20.0, 0.05), ("ntc", 2000, 60.0, 0.25)]
    for method, N, duration, dtf in configs:
        scenes = [_scene(name, N, duration, 500 + s) for s in range(4)]
        kw = {"method": method} if dtf is None else {"method": method, "dt_factor": dtf}
        dsmc.run_batch(scenes, **kw)  # compile
        t0 = time.perf_counter()
        res = dsmc.run_batch(scenes, **kw)
        cost = (time.perf_counter() - t0) / len(scenes)
        vals = np.array([_steady(r) for r in res])
        label = f"N={N}, t={duration:g}" + (f", dt_factor={dtf:g}" if dtf is not None else "")
        rows.append({"engine": f"DSMC {method}", "config": label, "wall_s": cost,
                     "T_tr": float(vals[:, 0].mean()), "R": float(vals[:, 1].mean()),
                     "rms_T": float(np.sqrt(np.mean((vals[:, 0] / ref["T_tr"] - 1) ** 2))),
                     "rms_R": float(np.sqrt(np.mean((vals[:, 1] / ref["R"] - 1) ** 2))),
                     "collisions_per_s": float(np.sum([r.collisions[-1] for r in res]) / (cost * len(scenes)))})
    rows += _soft_speed_rows(name, ref)
    for r in rows:
        r.setdefault("rms_T", abs(r["T_tr"] / ref["T_tr"] - 1))
        r.setdefault("rms_R", abs(r["R"] / ref["R"] - 1))
    return {"set": name, "reference": ref, "rows": rows, "machine": machine()}


def _soft_speed_rows(name: str, ref: dict) -> list[dict]:
    """The speed table's soft-sphere row, from the soft stage's batch: wall time after
    compilation divided by the batch size; error against the DSMC reference ``ref``."""
    soft = _load("soft")
    if not (soft and name in soft["rows"]):
        return []
    s = soft["rows"][name]
    return [{"engine": "soft sphere", "config": f"N={soft['N']}, t={soft['duration']:g} (1 run of a batch of {len(soft['rows'])})",
             "wall_s": (soft["wall_s"] - (soft["compile_s"] or 0.0)) / len(soft["rows"]),
             "T_tr": s["T_tr"], "R": s["R"], "rms_T": abs(s["T_tr"] / ref["T_tr"] - 1), "rms_R": abs(s["R"] / ref["R"] - 1),
             "tangential_model": soft.get("tangential_model"), "machine": soft["machine"]}]


def stage_speed_soft() -> dict:
    """The speed stage with only its soft-sphere row replaced (the soft contact law changed;
    the MF and DSMC rows and their timings are kept from results/speed.json)."""
    sp = _load("speed")
    sp["rows"] = [r for r in sp["rows"] if r["engine"] != "soft sphere"] + _soft_speed_rows(sp["set"], sp["reference"])
    sp["soft_row_machine"] = _load("soft")["machine"]
    return sp


def report() -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from roughgas.io import save_figure_atomic, write_text_atomic

    d = _load("dsmc")
    soft = _load("soft") or {"rows": {}}
    th = theory(ALL, d["N"])
    lines = ["| set | r_n | r_t^m | mu | T_tr paper | T_tr coulomb | T_tr DSMC | T_tr soft | R paper | R coulomb | R DSMC | R soft | <r_t> paper | r_t eff coulomb | <r_t> coulomb |",
             "|" + "---|" * 15]
    from roughgas.scenes import load_scene

    err = {c: [] for c in ("paper", "coulomb")}
    for n in ALL:
        sc = load_scene(n)
        c = sc.collision
        ds = d["rows"][n]
        so = soft["rows"].get(n)
        fmt_s = (lambda k: f"{so[k]:.4f} ± {so[k + '_err']:.4f}") if so else (lambda k: "")
        lines.append(
            f"| {n} | {c.normal_restitution:g} | {c.max_tangential_restitution:g} | {c.friction:g} | "
            f"{th['paper'][n]['T_tr']:.4f} | {th['coulomb'][n]['T_tr']:.4f} | {ds['T_tr']:.4f} ± {ds['T_tr_err']:.4f} | {fmt_s('T_tr')} | "
            f"{th['paper'][n]['R']:.4f} | {th['coulomb'][n]['R']:.4f} | {ds['R']:.4f} ± {ds['R_err']:.4f} | {fmt_s('R')} | "
            f"{th['paper'][n]['r_t_eff']:.4f} | {th['coulomb'][n]['r_t_eff']:.4f} | {th['coulomb_mean_r_t'][n]:.4f} |")
        if math.isfinite(c.friction) and c.max_tangential_restitution > -1:
            for cl in err:
                err[cl].append((th[cl][n]["T_tr"] / ds["T_tr"] - 1, th[cl][n]["R"] / ds["R"] - 1))
    summary = ["", "Finite-mu sets (mu < inf, r_t^m > -1): relative error of the MF steady state against DSMC", "",
               "| closure | max abs T_tr | rms T_tr | max abs R | rms R |", "|---|---|---|---|---|"]
    for cl, e in err.items():
        e = np.array(e)
        summary.append(f"| {cl} | {np.max(np.abs(e[:, 0])):.4f} | {np.sqrt(np.mean(e[:, 0] ** 2)):.4f} | "
                       f"{np.max(np.abs(e[:, 1])):.4f} | {np.sqrt(np.mean(e[:, 1] ** 2)):.4f} |")
    header = [f"DSMC: N = {d['N']}, {d['seeds']} seeds x {d['duration']:g} time units per set, steady = mean over t >= {STEADY_FROM:g} "
              f"(± {'blocking errors of the runs combined' if 'per_seed' in next(iter(d['rows'].values())) else 'standard error over the seeds (2 values: crude)'}); {d['collisions']:.3g} collisions in {d['wall_s']:.0f} s "
              f"({d['collisions_per_s']:.3g} collisions/s after compilation, method {d.get('method', 'ntc')}).",
              f"Soft sphere: N = {soft.get('N', '-')}, one run of {soft.get('duration', '-')} time units per set (± blocking error).",
              "MF: closed-form steady states with xi0^2 (1 - 1/N); units sigma = m = xi0 = 1. <r_t> paper: the paper's impact average; "
              "r_t eff coulomb: the constant r_t with the coulomb closure's steady R; <r_t> coulomb: the plain collision average at the coulomb steady state.", ""]
    write_text_atomic(HERE / "table.md", "\n".join(header + lines + summary) + "\n")

    sp = _load("speed")
    if sp:
        rows = ["| engine | configuration | wall s per run | rel. error T_tr | rel. error R | collisions/s |", "|---|---|---|---|---|---|"]
        for r in sp["rows"]:
            cps = f"{r['collisions_per_s']:.3g}" if "collisions_per_s" in r else ""
            rows.append(f"| {r['engine']} | {r['config']} | {r['wall_s']:.3g} | {r['rms_T']:.4f} | {r['rms_R']:.4f} | {cps} |")
        ref = d["rows"][sp["set"]]  # values identical to the speed stage's (same seeds), errors current
        write_text_atomic(HERE / "speed.md", f"Set {sp['set']}; reference DSMC N = {d['N']}: T_tr = {ref['T_tr']:.4f} ± {ref['T_tr_err']:.4f}, "
                          f"R = {ref['R']:.4f} ± {ref['R_err']:.4f}. Errors: rms relative deviation from the reference "
                          "(4 seeds for DSMC rows; statistical + systematic). Wall s per run: a batch of 4 runs' wall time / 4 "
                          "(sequential: scenes in 2 threads; ntc: one vmapped computation), after compilation.\n\n" + "\n".join(rows) + "\n")

    # plot: T_tr and R against the swept parameter, per figure
    fig, axes = plt.subplots(2, 4, figsize=(16, 7), constrained_layout=True)
    groups = [("Fig. 1: mu = inf", FIG1, "rtm"), ("Fig. 2: mu = 0.5", FIG2, "rtm"),
              ("Fig. 3: r_t^m = 0.4", FIG3_MU, "mu"), ("Fig. 3: mu = 0.5, r_t^m = 0.4", FIG3_RN, "rn")]
    for j, (title, names, var) in enumerate(groups):
        scs = [load_scene(n) for n in names]
        if var == "rtm":
            x = [s.collision.max_tangential_restitution for s in scs]
        elif var == "mu":
            x = [s.collision.friction if math.isfinite(s.collision.friction) else 3.0 for s in scs]
        else:
            x = [s.collision.normal_restitution for s in scs]
        for i, key in enumerate(("T_tr", "R")):
            ax = axes[i, j]
            for cl, style in (("paper", "--"), ("coulomb", "-")):
                ax.plot(x, [th[cl][n][key] for n in names], style, marker="", label=f"MF {cl}")
            ax.errorbar(x, [d["rows"][n][key] for n in names], yerr=[d["rows"][n][key + "_err"] for n in names],
                        fmt="o", ms=4, label=f"DSMC N={d['N']}")
            sx = [xx for xx, n in zip(x, names) if n in soft["rows"]]
            if sx:
                ax.errorbar(sx, [soft["rows"][n][key] for n in names if n in soft["rows"]],
                            yerr=[soft["rows"][n][key + "_err"] for n in names if n in soft["rows"]],
                            fmt="s", ms=4, mfc="none", label=f"soft sphere N={soft['N']}")
            ax.set_xlabel({"rtm": "r_t^m", "mu": "mu (inf plotted at 3)", "rn": "r_n"}[var])
            ax.set_ylabel("steady T_tr" if key == "T_tr" else "steady R = T_rot / T_tr")
            if i == 0:
                ax.set_title(title)
            if i == 0 and j == 0:
                ax.legend(fontsize=8)
    save_figure_atomic(fig, HERE / "comparison.png", dpi=110)


if __name__ == "__main__":
    import roughgas  # noqa: F401  (x64)

    stages = sys.argv[1:] or ["dsmc", "soft", "speed", "report"]
    for stage in stages:
        if stage == "report":
            report()
            continue
        if stage == "speed-soft":  # rewrites speed.json in place: never cached
            _save("speed", stage_speed_soft())
            continue
        if _load(stage) is not None:
            print(f"{stage}: cached in {RESULTS / (stage + '.json')}")
            continue
        t0 = time.perf_counter()
        data = {"dsmc": stage_dsmc, "soft": stage_soft, "speed": stage_speed}[stage]()
        _save(stage, data)
        print(f"{stage}: done in {time.perf_counter() - t0:.0f} s")
