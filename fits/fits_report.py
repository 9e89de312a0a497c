"""The fit stage of fits/make_fits.py: fit the runs of the given engines in fits/runs/ (the other
engines' rows of results.json are kept), write results.json, the paper's three figures
(fits/paper_figures.py: fig1.png, fig2.png, fig3.png, every engine in the same panels beside the
MF closures) and README.md. Run through `python fits/make_fits.py --stage fit`.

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
    from paper_figures import contact_law
    from roughgas import fit as F
    from roughgas.output import read_run

    rows = []
    dirs = sorted([d for d in engine_dir.iterdir() if (d / "temperatures.csv").is_file()], key=lambda d: _order(d.name))
    for d in dirs:
        run, scene = F.load_run(d)
        c = scene.collision
        row = dict(scene=d.name, N=scene.particles.N, rn=c.normal_restitution, rtm=c.max_tangential_restitution,
                   mu=c.friction, rt_true=_rt_avg(c.normal_restitution, c.max_tangential_restitution, c.friction))
        if engine_dir.name == "soft":
            meta = read_run(d)[2]
            row["law"], row["code_commit"] = contact_law(meta), meta.get("code_commit")
        disc, _ = _discrepancy(run, scene)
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
    return rows, joint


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
    """Fit the runs of ``engines`` in ``runs_dir``, merge them into ``out_dir``/results.json
    (rows of engines not refitted are kept from the file), draw the three figures from every
    engine's runs and write ``out_dir``/README.md."""
    from paper_figures import contact_law, write_all
    from roughgas.io import write_json_atomic, write_text_atomic

    runs_dir, out_dir = Path(runs_dir), Path(out_dir)
    old = out_dir / "results.json"
    results = _floats(json.loads(old.read_text())) if old.is_file() else {}
    for engine in engines:
        d = runs_dir / engine
        if not d.is_dir():
            continue
        log(f"[{engine}] fitting")
        rows, joint = analyse_engine(d, log)
        results[engine] = dict(rows=rows, joint=joint)
    for r in results.get("soft", {}).get("rows", []):  # the law and code of each soft run, from its meta.json
        if (runs_dir / "soft" / r["scene"] / "meta.json").is_file():
            meta = json.loads((runs_dir / "soft" / r["scene"] / "meta.json").read_text())
            r["law"], r["code_commit"] = contact_law(meta), meta.get("code_commit")
    write_json_atomic(out_dir / "results.json", {e: results[e] for e in ("soft", "dsmc", "ed") if e in results})
    write_all(runs_dir, out_dir, log)
    old_law = out_dir / OLD_LAW_FILE
    previous = _floats(json.loads(old_law.read_text())) if old_law.is_file() else None
    write_text_atomic(out_dir / "README.md", readme(results, previous))
    log(f"wrote {out_dir / 'results.json'} and {out_dir / 'README.md'}")


def _floats(obj):
    """JSON as roughgas.io writes it, with its "inf", "-inf", "nan" strings read back as floats."""
    if isinstance(obj, dict):
        return {k: _floats(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_floats(v) for v in obj]
    return float(obj) if obj in ("inf", "-inf", "nan") else obj


#: the soft-sphere rows fitted to the runs of the old cundall_strack contact law (kept for the comparison table)
OLD_LAW_FILE = "results_cundall_strack.json"


def soft_laws(results) -> list:
    """The tangential contact laws of the soft-sphere runs in ``results`` (rows without a
    ``law`` predate the key: cundall_strack)."""
    return sorted({r.get("law") or "cundall_strack" for r in results.get("soft", {}).get("rows", [])})


def readme(results, previous=None):
    parts = [HEADER, FIGURES_TEXT]
    for engine, label in (("soft", "Soft-sphere simulator (roughgas.simulate)"), ("dsmc", "DSMC (roughgas.dsmc)"),
                          ("ed", "Event-driven hard discs (roughgas.ed)")):
        if engine not in results:
            continue
        rows, joint = results[engine]["rows"], results[engine]["joint"]
        Ns = sorted({r["N"] for r in rows})
        parts.append(f"\n## {label}: N = {', '.join(map(str, Ns))}\n")
        if engine == "soft":
            by_law = {}
            for r in rows:
                code = f", code of commit {r['code_commit']}" if r.get("code_commit") else ""
                by_law.setdefault(f"`{r.get('law') or 'cundall_strack'}`{code}", []).append(r["scene"])
            parts.append("\nTangential contact law (`[collision] tangential_model`): " + "; ".join(
                f"{law} ({'all runs' if len(v) == len(rows) else ', '.join(v)})" for law, v in sorted(by_law.items()))
                + ".\n\n")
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
    parts.append(findings(results, previous))
    return "".join(parts)


def _g(x):
    return x if isinstance(x, str) else f"{x:g}"


def _row(results, engine, scene):
    for r in results.get(engine, {}).get("rows", []):
        if r["scene"] == scene:
            return r
    return None


ENGINE_NAMES = (("dsmc", "DSMC"), ("ed", "event-driven hard discs"), ("soft", "soft spheres"))

#: finite-mu scenes of the old-law comparison table
COMPARE = ("paper-fig2-rtm-0.5", "paper-fig2-rtm0", "paper-fig2-rtm0.4", "paper-fig2-rtm0.7", "paper-fig2-rtm1",
           "paper-fig3-mu0.1", "paper-fig3-mu0.2", "paper-fig3-mu1", "paper-fig3-rn0.5")


def _law_of(row):
    return (row or {}).get("law") or "cundall_strack"


def old_law_table(results, previous) -> str:
    """Fit A and the late R of the finite-mu soft-sphere runs, old law (``previous``: the
    soft rows fitted to the cundall_strack runs) against the current runs, ED and DSMC."""
    lines = ["| scene | r_t^m true | r_t^m fit A: soft, cundall_strack (old) | soft, impulse_ratio | ED | DSMC "
             "| late R sim/MF: soft old | soft new | ED | DSMC |", "|---|---|---|---|---|---|---|---|---|---|"]
    old = {r["scene"]: r for r in previous.get("rows", [])}
    for name in COMPARE:
        o, n = old.get(name), _row(results, "soft", name)
        e, d = _row(results, "ed", name), _row(results, "dsmc", name)
        if not (o and n and _law_of(n) == "impulse_ratio"):
            continue
        fa = lambda r: f"{r['fitA_rtm']:.3f} +- {r['fitA_se']:.3f}" if r else "-"  # noqa: E731
        lr = lambda r: _f(r["late_R_ratio"]) if r else "-"  # noqa: E731
        lines.append(f"| {name} | {_g(n['rtm'])} | {fa(o)} | {fa(n)} | {fa(e)} | {fa(d)} | {lr(o)} | {lr(n)} | {lr(e)} | {lr(d)} |")
    return "\n".join(lines) + "\n" if len(lines) > 2 else ""


def findings(results, previous=None):
    """The conclusions, written from the numbers in ``results`` (so they regenerate with them);
    ``previous``: the soft-sphere rows of the old contact law, for the comparison table."""
    out = ["\n## What the fits show\n"]
    for engine, name in ENGINE_NAMES:
        rows = [r for r in results.get(engine, {}).get("rows", []) if r["scene"].startswith("paper-fig1-")]
        if rows:
            dev = max(abs(r["fitA_rtm"] - r["rtm"]) for r in rows)
            rms = max(r["rms_log_T_tr"] for r in rows)
            laws = sorted({_law_of(r) for r in rows})
            law = f", {' and '.join(laws)} law{'s' if len(laws) > 1 else ''}" if engine == "soft" else ""
            out.append(f"* **Fig. 1, mu = inf ({name}, N = {rows[0]['N']}{law}):** the MF theory (constant r_t) describes "
                       f"every run: fitted r_t^m within {dev:.3f} of the input for all r_t^m, rms log T_tr discrepancy at "
                       f"the true parameters at most {rms:.3f}.\n")
    d1, e1, s1 = (_row(results, e, "paper-fig1-rtm0.4") for e in ("dsmc", "ed", "soft"))
    if d1:
        txt = (f"  At r_t^m = 0.4 DSMC gives r_t^m = {d1['fitA_rtm']:.3f} +- {d1['fitA_se']:.3f} (the molecular-chaos gas "
               f"is not Gaussian: its R sits ~2% below q(1+r_t)/(1+2q-r_t), late R sim/MF = {d1['late_R_ratio']:.3f})")
        dense = [(nm, r) for nm, r in (("the event-driven gas", e1), ("the soft-sphere gas", s1)) if r]
        if dense:
            txt += "; " + " and ".join(
                f"{nm} {r['fitA_rtm']:.3f} +- {r['fitA_se']:.3f} (rms log T_tr {r['rms_log_T_tr']:.3f}, late T_tr sim/MF "
                f"{r['late_T_tr_ratio']:.3f})" for nm, r in dense)
            txt += (", with a larger T_tr discrepancy: collective flow in the randomly driven dense gas raises the "
                    "global T_tr (docs/physics.md#beyond-the-mean-field)")
        out.append(txt + ".\n")
    s1, e1 = _row(results, "soft", "paper-fig1-rtm1"), _row(results, "ed", "paper-fig1-rtm1")
    if s1 and e1 and _law_of(s1) == "impulse_ratio":
        o1 = _row({"soft": previous}, "soft", "paper-fig1-rtm1") if previous else None
        old = (f"; the old `cundall_strack` law gave {o1['fitA_rtm']:.3f} and {o1['late_T_tr_ratio']:.3f}") if o1 else ""
        out.append(f"  At r_t^m = 1 (perfectly rough, no tangential loss in the rule) the `impulse_ratio` soft spheres lose "
                   f"energy the rule keeps: fitted r_t^m {s1['fitA_rtm']:.3f} +- {s1['fitA_se']:.3f} and late T_tr sim/MF "
                   f"{s1['late_T_tr_ratio']:.3f} against the event-driven {e1['fitA_rtm']:.3f} and {e1['late_T_tr_ratio']:.3f}"
                   f"{old} (binary collisions keep the energy to 1e-5; the loss is tangential budget left behind by the few "
                   f"contacts that are not binary, whose slip another contact changes: benchmarks/contact/elastic_loss.json).\n")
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
    for engine, name in (("ed", "event-driven"), ("soft", "soft-sphere")):
        js, r05 = results.get(engine, {}).get("joint"), _row(results, engine, "paper-fig3-rn0.5")
        if js:
            hot = (f" (at r_n = 0.5 the {name} T_tr lies {100 * (r05['late_T_tr_ratio'] - 1):.0f}% above the theory, "
                   f"see the late T_tr column)") if r05 else ""
            verdict = ("does not describe the dense gas's r_n series with one (r_t^m, mu)" if js["chi2_dof"] > 3
                       else "describes the series")
            out.append(f"  The same joint fit to the {name} runs gives r_t^m = {_f(js['rtm'])} +- {_f(js['se']['rtm'])}, "
                       f"mu = {_f(js['mu'])} +- {_f(js['se']['mu'])} with chi2/dof = {_f(js['chi2_dof'], 1)}: the paper "
                       f"closure {verdict}{hot}.\n")
    sd, dd, ed = (_row(results, e, "paper-fig2-rtm0.4") for e in ("soft", "dsmc", "ed"))
    if sd and dd and _law_of(sd) == "impulse_ratio":
        vs_ed = (f", event-driven hard discs {ed['fitA_rtm']:.3f} +- {ed['fitA_se']:.3f}; late R sim/MF soft "
                 f"{sd['late_R_ratio']:.3f}, ED {ed['late_R_ratio']:.3f}") if ed else ""
        out.append(f"* **Soft spheres at finite mu, `impulse_ratio` law** (the default: binary contacts return the "
                   f"hard-sphere rule, benchmarks/contact/): r_n = 0.95, mu = 0.5, r_t^m = 0.4: fitted r_t^m "
                   f"{sd['fitA_rtm']:.3f} +- {sd['fitA_se']:.3f} (N = {sd['N']}) against DSMC {dd['fitA_rtm']:.3f} +- "
                   f"{dd['fitA_se']:.3f}{vs_ed}. The soft spheres are compared with the event-driven gas of the same "
                   f"density, which shares their spatial correlations; DSMC has none.\n")
        if previous:
            o = _row({"soft": previous}, "soft", "paper-fig2-rtm0.4")
            if o:
                out.append(f"  With the old `cundall_strack` law (the tangential spring capped at mu F_n, the default "
                           f"before `impulse_ratio`) finite-mu contacts acted like a smaller friction: the same run gave "
                           f"r_t^m {o['fitA_rtm']:.3f} +- {o['fitA_se']:.3f} and late R sim/MF {o['late_R_ratio']:.3f} "
                           f"(the spring sticks and slips within one contact; benchmarks/contact/: impact-averaged r_t "
                           f"0.277 against the rule's 0.362). Old law against new, finite-mu runs (fits of the old runs "
                           f"kept in {OLD_LAW_FILE}):\n\n")
                out.append(old_law_table(results, previous))
    elif sd and dd:
        out.append(f"* **Soft spheres at finite mu, old `cundall_strack` law** deviate more than DSMC (r_n = 0.95, mu = 0.5, "
                   f"r_t^m = 0.4: fitted r_t^m {sd['fitA_rtm']:.3f} +- {sd['fitA_se']:.3f} vs DSMC {dd['fitA_rtm']:.3f} +- "
                   f"{dd['fitA_se']:.3f}): the Cundall-Strack spring with a Coulomb cap reproduces the hard-sphere rule "
                   f"only approximately near the Coulomb kink (benchmarks/contact/: impact-averaged r_t 0.277 against "
                   f"0.362), so with that law finite-mu contacts act like a smaller friction.\n")
    for engine, name in ENGINE_NAMES:
        rows = results.get(engine, {}).get("rows", [])
        if not rows:
            continue
        good = [r for r in rows if r["rms_log_T_tr"] <= GOOD_RMS]
        bad = [r for r in rows if r["rms_log_T_tr"] > GOOD_RMS]
        lab = lambda r: f"r_n={_g(r['rn'])}, mu={_g(r['mu'])}, r_t^m={_g(r['rtm'])}"  # noqa: E731
        out.append(f"\n**{name}: paper closure within rms log T_tr <= {GOOD_RMS:g} of the simulation** for "
                   f"{len(good)} of {len(rows)} runs; beyond it: " + ("; ".join(f"{lab(r)} ({r['rms_log_T_tr']:.3f})" for r in bad)
                                                                      if bad else "none") + ".\n")
    finite = [r for r in results.get("soft", {}).get("rows", []) if math.isfinite(r["mu"]) and r["rtm"] > -1]
    new_law = bool(finite) and all(_law_of(r) == "impulse_ratio" for r in finite)
    out.append("\nVerdict: the paper's finding holds: the MF theory is good near r_n = 1 for mu = inf at every "
               "r_t^m, and deviates at mu = 0.5 for r_t^m near 1 (and at small mu); the homogeneous DSMC gas, "
               "which satisfies the theory's molecular-chaos assumption, shows the same deviations, so they come "
               "from the paper's closure (an impact-averaged r_t in constant-r_t rates), which the Gaussian "
               "closure with the per-collision Coulomb r_t removes. In the dense gas (event-driven hard discs and "
               "soft spheres) the same pattern sits on top of an effect the MF theory does not contain: the global "
               "T_tr exceeds the MF value by several per cent even at mu = inf (collective flow of the randomly "
               "driven gas; see the late T_tr sim/MF column), most at small r_n.")
    dev = lambda rows: max((abs(r["fitA_rtm"] - e["fitA_rtm"]), r["scene"]) for r in rows  # noqa: E731
                           if (e := _row(results, "ed", r["scene"])) and r["scene"] in COMPARE) if rows else None
    now = dev(finite) if "ed" in results else None
    if new_law and now:
        was = dev([r for r in (previous or {}).get("rows", []) if r["scene"] in COMPARE]) if previous else None
        out.append(f" At finite mu the soft spheres with the `impulse_ratio` law fit an r_t^m within {now[0]:.3f} of "
                   f"the event-driven gas's on the runs of the table above (largest at {now[1]})"
                   + (f"; with the old `cundall_strack` law within {was[0]:.3f} ({was[1]})" if was else "") + ".\n")
    elif finite:
        out.append(" With the old `cundall_strack` contact law of these soft-sphere runs the soft contacts slide more "
                   "than the hard-sphere rule at finite mu, lowering the fitted r_t^m further.\n")
    else:
        out.append("\n")
    return "".join(out)


FIGURES_TEXT = """
## Figures

The paper's three figures, every engine in the same panels beside the MF closures
(fits/paper_figures.py; notebooks/02_paper_figures.py draws the same from runs/): T_tr/T_tr^eq
and T_rot/T_rot^eq against t/t_c (proportional to the paper's t gamma^{2/3}), T^eq and t_c of
the MF theory with the paper closure. Colour: the varied parameter; marker: the engine (dot:
event-driven hard discs, open triangle: DSMC, cross: soft spheres, the contact law in the
legend); line style: the closure (solid paper, dashed coulomb, dotted constant).

![Fig. 1](fig1.png)
![Fig. 2](fig2.png)
![Fig. 3](fig3.png)
"""


HEADER = """# Mean-field fits to simulations of the paper's parameter sets

Generated by `python fits/make_fits.py` (simulations, resumable; then fits and this file;
`python fits/make_fits.py --stage fit` redoes only the fits). Scenes: the packaged
paper-fig1-* (r_n = 0.95, mu = inf), paper-fig2-* (r_n = 0.95, mu = 0.5), paper-fig3-*
(r_t^m = 0.4; several mu at r_n = 0.95, several r_n at mu = 0.5); phi = 0.34, xi0 = 1, T(0) = 1,
T_rot(0) = 0 after an elastic, smooth equilibration of 5 time units; 20 time units of driving,
samples every 0.1; seed 0. Run directories: runs/<engine>/<scene>/ (temperatures.csv,
meta.json), readable by `roughgas fit`.

Columns: *r_t^m fit (mu fixed)*: fit A, r_t^m free with mu at its true value (paper closure);
*<r_t> fit*: fit B, r_t^m and mu free; one run identifies only the combination <r_t> (the
verdict says "unidentifiable along constant <r_t>"), so (r_t^m, mu) of fit B are one point of
a valley, not estimates; *rms log T at truth*: the MF discrepancy, root mean square of
log T_MF - log T_sim over the run with the true parameters; *late T_tr, R sim/MF*: means over
the second half of the run, simulation over MF. Errors are Gauss-Newton standard errors with
per-sample errors from the steady scatter and its statistical inefficiency (roughgas.fit),
inflated by chi2/dof when above 1.
"""

