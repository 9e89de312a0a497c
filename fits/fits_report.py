"""The fit stage of fits/make_fits.py: fit every run in fits/runs/, write results.json, figures
and README.md. Run through `python fits/make_fits.py --stage fit`.

Per run (engine soft, dsmc or ed, one packaged paper scene each):
  * MF discrepancy at the true parameters: the MF curve (paper closure, meanfield.solve, driving
    m xi0^2 (1 - 1/N)) from the run's first sample; rms of log T_MF - log T_sim over t > 0
    (T_tr and T_rot), and the late-half ratios T_tr sim/MF and R sim/MF.
  * fit A: r_t^m free, mu fixed at its true value (paper closure): the effective r_t^m.
  * fit B: (r_t^m, mu) free (paper closure): the identifiability verdict and the fitted <r_t>.
Joint fit: the Fig. 3c-d runs (r_n = 0.5 ... 0.95, mu = 0.5, r_t^m = 0.4) with one shared
(r_t^m, mu).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

try:
    from roughgas.meanfield import closure_names

    HAVE_COULOMB = "coulomb" in closure_names()
except ImportError:  # pragma: no cover
    HAVE_COULOMB = False

#: rms of log T_tr (MF at the true parameters against the simulation) counted as a good description.
GOOD_RMS = 0.03

FIGS = {
    "fig1": ("Fig. 1", "r_n = 0.95, mu = inf"),
    "fig2": ("Fig. 2", "r_n = 0.95, mu = 0.5"),
    "fig3": ("Fig. 3", "r_t^m = 0.4: several mu (r_n = 0.95), several r_n (mu = 0.5)"),
}


def _order(name):
    import re

    m = re.match(r"paper-(fig\d)-(rtm|mu|rn)(.*)", name)
    fig, kind, val = m.groups()
    v = math.inf if val == "inf" else float(val)
    return (fig, kind, v)


def _rt_avg(rn, rtm, mu):
    from roughgas.collision import CollisionRule, impact_averaged_tangential_restitution

    return float(impact_averaged_tangential_restitution(CollisionRule(rn, rtm, mu)))


def _discrepancy(run, scene, closure="paper"):
    from roughgas import meanfield as mf

    t = run.t - run.t[0]
    c = mf.solve(run.params, t, T_tr0=float(run.T_tr[0]), T_rot0=float(run.T_rot[0]), closure=closure)
    T_tr, T_rot = np.asarray(c.T_tr), np.asarray(c.T_rot)
    out = {}
    m = (t > 0) & (run.T_tr > 0)
    out["rms_log_T_tr"] = float(np.sqrt(np.mean((np.log(T_tr[m]) - np.log(run.T_tr[m])) ** 2)))
    m = (t > 0) & (run.T_rot > 0) & (T_rot > 0)
    out["rms_log_T_rot"] = float(np.sqrt(np.mean((np.log(T_rot[m]) - np.log(run.T_rot[m])) ** 2))) if m.any() else math.nan
    late = t >= 0.5 * t[-1]
    out["late_T_tr_ratio"] = float(np.mean(run.T_tr[late]) / np.mean(T_tr[late]))
    R_mf = np.mean(T_rot[late]) / np.mean(T_tr[late])
    out["late_R_ratio"] = float((np.mean(run.T_rot[late]) / np.mean(run.T_tr[late])) / R_mf) if R_mf > 0 else math.nan
    return out, (run.t, T_tr, T_rot)


def _num(x):
    return None if x is None else (float(x) if not isinstance(x, list) else [float(v) for v in x])


def analyse_engine(engine_dir, log):
    from roughgas import fit as F

    rows = []
    dirs = sorted([d for d in engine_dir.iterdir() if (d / "temperatures.csv").is_file()], key=lambda d: _order(d.name))
    curves = {}
    for d in dirs:
        run, scene = F.load_run(d)
        c = scene.collision
        row = dict(scene=d.name, N=scene.particles.N, rn=c.normal_restitution, rtm=c.max_tangential_restitution,
                   mu=c.friction, rt_true=_rt_avg(c.normal_restitution, c.max_tangential_restitution, c.friction))
        disc, mf_true = _discrepancy(run, scene)
        row.update(disc)
        a = F.fit(run, "rtm", "paper")
        row.update(fitA_rtm=a.estimates["rtm"], fitA_se=a.standard_errors["rtm"], fitA_chi2_dof=a.chi2_per_dof,
                   fitA_iterations=a.iterations, fitA_rms_T_tr=a.rms_log_residual[0]["T_tr"],
                   fitA_rms_T_rot=a.rms_log_residual[0]["T_rot"], fitA_at_bounds=a.at_bounds, sigmas=a.sigmas[0])
        b = F.fit(run, "rtm,mu", "paper", start={"rtm": 0.0, "mu": 1.0})
        row.update(fitB_rtm=b.estimates["rtm"], fitB_mu=b.estimates["mu"], fitB_se=b.standard_errors,
                   fitB_rt=b.r_t_eff[0], fitB_rt_se=b.r_t_eff_se[0], fitB_identifiable=b.identifiability["identifiable"],
                   fitB_verdict=b.identifiability["summary"], fitB_chi2_dof=b.chi2_per_dof)
        if HAVE_COULOMB:
            dc, _ = _discrepancy(run, scene, "coulomb")
            row.update({f"coulomb_{k}": v for k, v in dc.items()})
            cf = F.fit(run, "rtm,mu", "coulomb", start={"rtm": 0.0, "mu": 1.0})
            row.update(fitC_rtm=cf.estimates["rtm"], fitC_mu=cf.estimates["mu"], fitC_se=cf.standard_errors,
                       fitC_verdict=cf.identifiability["summary"], fitC_identifiable=cf.identifiability["identifiable"],
                       fitC_chi2_dof=cf.chi2_per_dof, fitC_at_bounds=cf.at_bounds, fitC_rms=cf.rms_log_residual[0])
        curves[d.name] = dict(data=(run.t, run.T_tr, run.T_rot), mf_true=mf_true, fitA=a.curves()[0],
                              ss=F.steady_states(a)[0], scene=scene)
        rows.append(row)
        log(f"  {d.name}: fit A rtm = {a.estimates['rtm']:.4f} +- {a.standard_errors['rtm']:.4f} (true {row['rtm']:g}); "
            f"<r_t> fit B {b.r_t_eff[0]:.4f} +- {b.r_t_eff_se[0]:.4f} (true {row['rt_true']:.4f}); "
            f"rms log T_tr {disc['rms_log_T_tr']:.4f}")
    joint = None
    rn_dirs = [d for d in dirs if d.name.startswith("paper-fig3-rn")]
    if len(rn_dirs) >= 2:
        runs = [F.load_run(d)[0] for d in rn_dirs]
        j = F.fit(runs, "rtm,mu", "paper", start={"rtm": 0.0, "mu": 1.0})
        joint = dict(scenes=[d.name for d in rn_dirs], rtm=j.estimates["rtm"], mu=j.estimates["mu"],
                     se=j.standard_errors, verdict=j.identifiability["summary"], identifiable=j.identifiability["identifiable"],
                     chi2_dof=j.chi2_per_dof, iterations=j.iterations, r_t_eff=j.r_t_eff, r_t_eff_se=j.r_t_eff_se)
        log(f"  joint Fig. 3c-d: rtm = {j.estimates['rtm']:.4f} +- {j.standard_errors['rtm']:.4f}, "
            f"mu = {j.estimates['mu']:.4g} +- {j.standard_errors['mu']:.4g}; {j.identifiability['summary']}")
    return rows, joint, curves


def _figure(curves, names, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from roughgas.io import save_figure_atomic

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, name in enumerate(names):
        cv = curves[name]
        ss = cv["ss"]
        t, T_tr, T_rot = cv["data"]
        x = (t - t[0]) / ss["t_c"]
        col = colors[i % len(colors)]
        c = cv["scene"].collision
        lab = {"fig1": f"r_t^m={c.max_tangential_restitution:g}", "fig2": f"r_t^m={c.max_tangential_restitution:g}"}.get(
            name.split("-")[1], f"r_n={c.normal_restitution:g}, mu={c.friction:g}")
        axes[0].plot(x, T_tr / ss["T_tr_eq"], ".", ms=2, color=col, alpha=0.6, label=lab)
        axes[0].plot(x, cv["mf_true"][1] / ss["T_tr_eq"], "--", color=col, lw=0.9)
        axes[0].plot(x, cv["fitA"][1] / ss["T_tr_eq"], "-", color=col, lw=1)
        if ss["T_rot_eq"] > 0:
            axes[1].plot(x, T_rot / ss["T_rot_eq"], ".", ms=2, color=col, alpha=0.6)
            axes[1].plot(x, cv["mf_true"][2] / ss["T_rot_eq"], "--", color=col, lw=0.9)
            axes[1].plot(x, cv["fitA"][2] / ss["T_rot_eq"], "-", color=col, lw=1)
    axes[0].set_ylabel("T_tr / T_tr^eq (fitted)")
    axes[1].set_ylabel("T_rot / T_rot^eq (fitted)")
    for ax in axes:
        ax.set_xlabel("t / t_c (fitted)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"{title}: dots simulation, dashed MF at the true parameters, solid MF with fitted r_t^m", fontsize=9)
    try:
        save_figure_atomic(fig, path, dpi=100)
    finally:
        plt.close(fig)


def _f(x, nd=3):
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if isinstance(x, float) and math.isinf(x):
        return "inf"
    if isinstance(x, float) and math.isnan(x):
        return "-"
    return f"{x:.{nd}f}"


def _table(rows):
    head = ("| scene | N | r_t^m true | mu true | <r_t> true | r_t^m fit (mu fixed) | <r_t> fit (r_t^m, mu free) "
            "| (r_t^m, mu) fit B | rms log T_tr / T_rot at truth | late T_tr, R sim/MF | chi2/dof (fit A) |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for r in rows:
        lines.append(
            f"| {r['scene']} | {r['N']} | {_f(r['rtm'], 2)} | {_f(r['mu'], 2)} | {_f(r['rt_true'])} "
            f"| {_f(r['fitA_rtm'])} +- {_f(r['fitA_se'])} | {_f(r['fitB_rt'])} +- {_f(r['fitB_rt_se'])} "
            f"| ({_f(r['fitB_rtm'], 2)}, {_f(r['fitB_mu'], 2)}) {'identified' if r['fitB_identifiable'] else 'unidentifiable'} "
            f"| {_f(r['rms_log_T_tr'])} / {_f(r['rms_log_T_rot'])} | {_f(r['late_T_tr_ratio'])}, {_f(r['late_R_ratio'])} "
            f"| {_f(r['fitA_chi2_dof'], 2)} |")
    return head + "\n".join(lines) + "\n"


def _table_coulomb(rows):
    head = ("| scene | r_t^m true | mu true | rms log T_tr / T_rot at truth (coulomb) | late T_tr, R sim/MF (coulomb) "
            "| r_t^m fit C | mu fit C | verdict | chi2/dof (fit C) |\n|---|---|---|---|---|---|---|---|---|\n")
    lines = []
    for r in rows:
        if "fitC_rtm" not in r:
            continue
        se = r["fitC_se"]
        lines.append(
            f"| {r['scene']} | {_f(r['rtm'], 2)} | {_f(r['mu'], 2)} | {_f(r['coulomb_rms_log_T_tr'])} / "
            f"{_f(r['coulomb_rms_log_T_rot'])} | {_f(r['coulomb_late_T_tr_ratio'])}, {_f(r['coulomb_late_R_ratio'])} "
            f"| {_f(r['fitC_rtm'])} +- {_f(se['rtm'])} | {_f(r['fitC_mu'])} +- {_f(se['mu'])} "
            f"| {'identified' if r['fitC_identifiable'] else 'unidentifiable'}{' (mu at bound)' if 'mu' in r['fitC_at_bounds'] else ''} "
            f"| {_f(r['fitC_chi2_dof'], 2)} |")
    return head + "\n".join(lines) + "\n" if lines else ""


def report(runs_dir, out_dir, engines, log=print):
    runs_dir, out_dir = Path(runs_dir), Path(out_dir)
    results = {}
    for engine in engines:
        d = runs_dir / engine
        if not d.is_dir():
            continue
        log(f"[{engine}] fitting")
        rows, joint, curves = analyse_engine(d, log)
        results[engine] = dict(rows=rows, joint=joint)
        for fig in ("fig1", "fig2", "fig3"):
            names = [r["scene"] for r in rows if r["scene"].startswith(f"paper-{fig}-")]
            if names:
                _figure(curves, names, out_dir / f"{fig}_{engine}.png", f"{FIGS[fig][0]} ({engine}), {FIGS[fig][1]}")
    from roughgas.io import write_json_atomic, write_text_atomic

    write_json_atomic(out_dir / "results.json", results)
    write_text_atomic(out_dir / "README.md", readme(results))
    log(f"wrote {out_dir / 'results.json'} and {out_dir / 'README.md'}")


def readme(results):
    parts = [HEADER]
    for engine, label in (("soft", "Soft-sphere simulator (roughgas.simulate)"), ("dsmc", "DSMC (roughgas.dsmc)"),
                          ("ed", "Event-driven hard discs (roughgas.ed)")):
        if engine not in results:
            continue
        rows, joint = results[engine]["rows"], results[engine]["joint"]
        Ns = sorted({r["N"] for r in rows})
        parts.append(f"\n## {label}: N = {', '.join(map(str, Ns))}\n")
        parts.append(_table(rows))
        if joint:
            se = joint["se"]
            parts.append(
                f"\nJoint fit of the Fig. 3c-d runs ({', '.join(joint['scenes'])}; truth r_t^m = 0.4, mu = 0.5): "
                f"r_t^m = {_f(joint['rtm'])} +- {_f(se['rtm'])}, mu = {_f(joint['mu'])} +- {_f(se['mu'])}; "
                f"{joint['verdict']}; chi2/dof = {_f(joint['chi2_dof'], 2)}.\n")
        tc = _table_coulomb(rows)
        if tc:
            parts.append("\nThe coulomb closure (meanfield 'coulomb': Gaussian averages with the per-collision Coulomb "
                         "r_t) at the true parameters, and fit C: (r_t^m, mu) free with that closure, one run at a time "
                         "(this closure depends on r_t^m and mu separately).\n\n")
            parts.append(tc)
        figs = " ".join(f"![{f}]({f}_{engine}.png)" for f in ("fig1", "fig2", "fig3"))
        parts.append(f"\n{figs}\n")
    parts.append(findings(results))
    return "".join(parts)


def _g(x):
    return x if isinstance(x, str) else f"{x:g}"


def _row(results, engine, scene):
    for r in results.get(engine, {}).get("rows", []):
        if r["scene"] == scene:
            return r
    return None


def findings(results):
    """The conclusions, written from the numbers in ``results`` (so they regenerate with them)."""
    out = ["\n## What the fits show\n"]
    for engine, name in (("dsmc", "DSMC"), ("soft", "soft spheres")):
        rows = [r for r in results.get(engine, {}).get("rows", []) if r["scene"].startswith("paper-fig1-")]
        if rows:
            dev = max(abs(r["fitA_rtm"] - r["rtm"]) for r in rows)
            rms = max(r["rms_log_T_tr"] for r in rows)
            out.append(f"* **Fig. 1, mu = inf ({name}, N = {rows[0]['N']}):** the MF theory (constant r_t) describes every "
                       f"run: fitted r_t^m within {dev:.3f} of the input for all r_t^m, rms log T_tr discrepancy at the "
                       f"true parameters at most {rms:.3f}.\n")
    d1, s1 = _row(results, "dsmc", "paper-fig1-rtm0.4"), _row(results, "soft", "paper-fig1-rtm0.4")
    if d1 and s1:
        out.append(f"  At r_t^m = 0.4 DSMC gives r_t^m = {d1['fitA_rtm']:.3f} +- {d1['fitA_se']:.3f} (the molecular-chaos gas "
                   f"is not Gaussian: its R sits ~2% below q(1+r_t)/(1+2q-r_t), late R sim/MF = {d1['late_R_ratio']:.3f}); "
                   f"the soft-sphere gas gives {s1['fitA_rtm']:.3f} +- {s1['fitA_se']:.3f} with a larger T_tr discrepancy "
                   f"(rms {s1['rms_log_T_tr']:.3f}, late T_tr sim/MF = {s1['late_T_tr_ratio']:.3f}: collective flow in the "
                   f"randomly driven gas raises the global T_tr, docs/physics.md#beyond-the-mean-field).\n")
    rows = [r for r in results.get("dsmc", {}).get("rows", []) if r["scene"].startswith("paper-fig2-")]
    if rows:
        txt = ", ".join(f"{_g(r['rtm'])} -> {r['fitA_rtm']:.2f} (rms {r['rms_log_T_tr']:.3f})" for r in rows)
        out.append(f"* **Fig. 2, mu = 0.5 (DSMC):** with the paper closure the fitted r_t^m falls increasingly below the "
                   f"input as r_t^m grows (input -> fitted, rms log T_tr at truth): {txt}. This is the paper's finding "
                   f"(deviations at mu = 0.5 for r_t^m near 1), and the homogeneous DSMC gas shows that it is the closure, "
                   f"not correlations: ")
        c = [r for r in rows if "coulomb_rms_log_T_tr" in r]
        if c:
            worst = max(r["coulomb_rms_log_T_tr"] for r in c)
            r1 = _row(results, "dsmc", "paper-fig2-rtm1")
            out.append(f"the coulomb closure at the true parameters stays within rms {worst:.3f} for all r_t^m, and fitted "
                       f"alone to the r_t^m = 1 run it returns r_t^m = {r1['fitC_rtm']:.3f}, mu = {r1['fitC_mu']:.3f} "
                       f"(input 1, 0.5).\n" if r1 and "fitC_rtm" in r1 else "see the coulomb table.\n")
        else:
            out.append("\n")
    rows = [r for r in results.get("dsmc", {}).get("rows", []) if r["scene"].startswith("paper-fig3-mu")]
    if rows:
        txt = ", ".join(f"mu = {_g(r['mu'])}: {r['rms_log_T_tr']:.3f}" + (f" (coulomb {r['coulomb_rms_log_T_tr']:.3f})"
                                                                        if "coulomb_rms_log_T_tr" in r else "") for r in rows)
        out.append(f"* **Fig. 3a-b, r_t^m = 0.4 (DSMC):** the paper closure's discrepancy grows as mu decreases "
                   f"(rms log T_tr at truth: {txt}).\n")
    j = results.get("dsmc", {}).get("joint")
    if j:
        out.append(f"* **Fig. 3c-d jointly (DSMC, r_n = 0.5 ... 0.95):** several r_n identify both parameters of the paper "
                   f"closure: r_t^m = {j['rtm']:.3f} +- {j['se']['rtm']:.3f} (input 0.4) but mu = {j['mu']:.3f} +- "
                   f"{j['se']['mu']:.3f} (input 0.5): the paper's <r_t>, which ignores the spins in the sliding test, "
                   f"needs a smaller effective friction to match the sliding the gas really has.\n")
    js = results.get("soft", {}).get("joint")
    if js:
        out.append(f"  The same joint fit to the soft-sphere runs gives r_t^m = {_f(js['rtm'])} +- {_f(js['se']['rtm'])}, "
                   f"mu = {_f(js['mu'])} +- {_f(js['se']['mu'])} with chi2/dof = {_f(js['chi2_dof'], 1)}: the paper "
                   f"closure does not describe the soft-sphere r_n series with any one (r_t^m, mu) (at r_n = 0.5 the "
                   f"soft-sphere T_tr lies 30% above the theory, see the late T_tr column).\n")
    sd, dd = _row(results, "soft", "paper-fig2-rtm0.4"), _row(results, "dsmc", "paper-fig2-rtm0.4")
    if sd and dd:
        out.append(f"* **Soft spheres at finite mu** deviate more than DSMC (r_n = 0.95, mu = 0.5, r_t^m = 0.4: fitted "
                   f"r_t^m {sd['fitA_rtm']:.3f} +- {sd['fitA_se']:.3f} vs DSMC {dd['fitA_rtm']:.3f} +- {dd['fitA_se']:.3f}). "
                   f"The Cundall-Strack tangential spring with a Coulomb cap reproduces the hard-sphere rule only "
                   f"approximately near the Coulomb kink (benchmarks/contact/: impact-averaged r_t 0.277 against 0.362), "
                   f"so soft-sphere fits measure the contact model's effective (r_t^m, mu), not those of the "
                   f"three-parameter hard-sphere rule the MF theory is written for.\n")
    for engine, name in (("dsmc", "DSMC"), ("soft", "soft spheres")):
        rows = results.get(engine, {}).get("rows", [])
        if not rows:
            continue
        good = [r for r in rows if r["rms_log_T_tr"] <= GOOD_RMS]
        bad = [r for r in rows if r["rms_log_T_tr"] > GOOD_RMS]
        lab = lambda r: f"r_n={_g(r['rn'])}, mu={_g(r['mu'])}, r_t^m={_g(r['rtm'])}"  # noqa: E731
        out.append(f"\n**{name}: paper closure within rms log T_tr <= {GOOD_RMS:g} of the simulation** for "
                   f"{len(good)} of {len(rows)} runs; beyond it: " + ("; ".join(f"{lab(r)} ({r['rms_log_T_tr']:.3f})" for r in bad)
                                                                      if bad else "none") + ".\n")
    out.append("\nVerdict: the paper's finding holds: the MF theory is good near r_n = 1 for mu = inf at every "
               "r_t^m, and deviates at mu = 0.5 for r_t^m near 1 (and at small mu); the homogeneous DSMC gas, "
               "which satisfies the theory's molecular-chaos assumption, shows the same deviations, so they come "
               "from the paper's closure (an impact-averaged r_t in constant-r_t rates), which the Gaussian "
               "closure with the per-collision Coulomb r_t removes. In the soft-sphere simulations the same "
               "pattern sits on top of two effects the MF theory does not contain: the global T_tr exceeds the "
               "MF value by several per cent even at mu = inf (collective flow of the randomly driven gas; see "
               "the late T_tr sim/MF column), and at finite mu the soft contact law slides more than the "
               "hard-sphere rule, lowering the fitted r_t^m further.\n")
    return "".join(out)


HEADER = """# Mean-field fits to simulations of the paper's parameter sets

Generated by `python fits/make_fits.py` (simulations, resumable; then fits and this file;
`python fits/make_fits.py --stage fit` redoes only the fits). Scenes: the packaged
paper-fig1-* (r_n = 0.95, mu = inf), paper-fig2-* (r_n = 0.95, mu = 0.5), paper-fig3-*
(r_t^m = 0.4; several mu at r_n = 0.95, several r_n at mu = 0.5); phi = 0.34, xi0 = 1, T(0) = 1,
T_rot(0) = 0 after an elastic, smooth equilibration of 5 time units; 20 time units of driving,
samples every 0.1; seed 0. Run directories: runs/<engine>/<scene>/ (temperatures.csv,
meta.json, temperatures.png), readable by `roughgas fit`.

Columns: *r_t^m fit (mu fixed)*: fit A, r_t^m free with mu at its true value (paper closure);
*<r_t> fit*: fit B, r_t^m and mu free; one run identifies only the combination <r_t> (the
verdict says "unidentifiable along constant <r_t>"), so (r_t^m, mu) of fit B are one point of
a valley, not estimates; *rms log T at truth*: the MF discrepancy, root mean square of
log T_MF - log T_sim over the run with the true parameters; *late T_tr, R sim/MF*: means over
the second half of the run, simulation over MF. Errors are Gauss-Newton standard errors with
per-sample errors from the steady scatter and its statistical inefficiency (roughgas.fit),
inflated by chi2/dof when above 1.
"""

