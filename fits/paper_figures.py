"""The paper's three figures from the run directories of fits/runs/: every engine in the same
panels, beside the mean-field curves of the three closures.

Cafiero & Luding plot the rescaled temperatures T_tr(t)/T_tr^eq and T_rot(t)/T_rot^eq against
the rescaled time t gamma^{2/3}, proportional to t/t_c with t_c = 1/(3 gamma omega) the MF
relaxation time (docs/physics.md). Here both scales are those of the MF theory with the paper
closure at each run's parameters (with the 2D-consistent gamma and the momentum-conserving drive
m xi0^2 (1 - 1/N)), so every engine and closure of one parameter set shares its axes:

* Fig. 1 (r_n = 0.95, mu = inf; the paper's mu = 10^7): (a)-(b) r_t^m > 0, (c)-(d) r_t^m <= 0;
* Fig. 2 (r_n = 0.95, mu = 0.5): (a)-(b) every r_t^m;
* Fig. 3 (r_t^m = 0.4): (a)-(b) r_n = 0.95 and several mu, (c)-(d) mu = 0.5 and several r_n.

Colour: the varied parameter. Marker: the engine (event-driven hard discs `ed`, the paper's
method; `dsmc`, the homogeneous Enskog-Boltzmann gas; `soft`, the soft-sphere simulator with its
contact law named). Line style: the MF closure (`paper` solid, `coulomb` dashed, `constant`
dotted; curves by fixed-step RK4, ``theory``), each integrated from the first sample of the first engine present (ed, dsmc, soft).
At mu = inf the three closures coincide. A parameter set whose spins stay at rest (r_t^m = -1:
smooth discs, T_rot^eq = 0) has no rotational curve.

Used by fits/fits_report.py (fits/fig{1,2,3}.png) and notebooks/02_paper_figures.py.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ENGINES = ("ed", "dsmc", "soft")
ENGINE_STYLE = {  # marker, face colour ("none": open), label
    "ed": ("o", "full", "event-driven hard discs"),
    "dsmc": ("^", "none", "DSMC"),
    "soft": ("x", "full", "soft spheres"),
}
CLOSURES = ("paper", "coulomb", "constant")
CLOSURE_STYLE = {"paper": "-", "coulomb": "--", "constant": ":"}

_RTM = ("-1", "-0.5", "0", "0.4", "0.7", "1")
#: figure key -> (title, [(panel-pair caption, scene names)])
FIGURES = {
    "fig1": (r"Fig. 1: $r_n = 0.95$, $\mu = \infty$ (the three closures coincide)", [
        (r"(a)-(b): $r_t^m > 0$", [f"paper-fig1-rtm{r}" for r in ("0.4", "0.7", "1")]),
        (r"(c)-(d): $r_t^m \leq 0$", [f"paper-fig1-rtm{r}" for r in ("-1", "-0.5", "0")])]),
    "fig2": (r"Fig. 2: $r_n = 0.95$, $\mu = 0.5$", [
        (r"(a)-(b): every $r_t^m$", [f"paper-fig2-rtm{r}" for r in _RTM])]),
    "fig3": (r"Fig. 3: $r_t^m = 0.4$", [
        (r"(a)-(b): $r_n = 0.95$, several $\mu$", [f"paper-fig3-mu{m}" for m in ("0.1", "0.2", "0.5", "1", "inf")]),
        (r"(c)-(d): $\mu = 0.5$, several $r_n$", [f"paper-fig3-rn{r}" for r in ("0.5", "0.7", "0.8", "0.9", "0.95")])]),
}


@dataclass
class Series:
    """One engine's run of one scene: t [time, from switch-on], T_tr, T_rot [energy]."""

    t: np.ndarray
    T_tr: np.ndarray
    T_rot: np.ndarray
    scene: object
    law: str | None = None  # the soft engine's tangential contact law, None for the others


def contact_law(meta: dict) -> str | None:
    """The soft-sphere tangential law a run used, from its meta.json: ``[collision]
    tangential_model``; runs written before that key existed used ``cundall_strack``."""
    return (meta.get("scene", {}).get("collision", {}) or {}).get("tangential_model", "cundall_strack")


def runs_source(runs_dir, engines=ENGINES):
    """A source for ``paper_figure``: name -> {engine: Series} from ``runs_dir/<engine>/<name>/``
    (fits/runs: run directories as `roughgas simulate` writes them)."""
    from roughgas.output import read_run

    runs_dir = Path(runs_dir)

    def source(name):
        out = {}
        for engine in engines:
            d = runs_dir / engine / name
            if (d / "temperatures.csv").is_file() and (d / "meta.json").is_file():
                cols, scene, meta = read_run(d)
                out[engine] = Series(cols["t"], cols["T_tr"], cols["T_rot"], scene,
                                     contact_law(meta) if engine == "soft" else None)
        return out

    return source


def theory(series: Series, closures=CLOSURES):
    """(steady state of the paper closure, {closure: (T_tr, T_rot) at series.t}) for the run's
    parameters with the drive of its N, from its first sample. The curves come from
    ``meanfield.solve_fixed_step`` (RK4 for plots, ~1e-6 relative to ``solve``; one small
    program for all closures, cheap to compile)."""
    from roughgas import meanfield as mf
    from roughgas.fit import driven_params

    params = driven_params(series.scene)
    ss = mf.steady_state(params, "paper")
    t = series.t - series.t[0]
    sols = mf.solve_fixed_step(params, t, T_tr0=float(series.T_tr[0]), T_rot0=float(series.T_rot[0]),
                               closures=tuple(closures))
    return ss, {c: (np.asarray(sol.T_tr), np.asarray(sol.T_rot)) for c, sol in zip(closures, sols)}


def _vary_label(scene, names):
    c = scene.collision
    if all(n.startswith(("paper-fig1-", "paper-fig2-")) for n in names):
        return f"$r_t^m$ = {c.max_tangential_restitution:g}"
    if all(n.startswith("paper-fig3-mu") for n in names):
        return f"$\\mu$ = {c.friction:g}".replace("inf", "$\\infty$")
    return f"$r_n$ = {c.normal_restitution:g}"


def _late_mean(t, y):
    return float(np.mean(y[t >= t[0] + 0.5 * (t[-1] - t[0])]))


def paper_figure(key, source, path=None, *, names=None, markers_per_curve=25):
    """Draw the paper's figure ``key`` ("fig1", "fig2", "fig3") from ``source`` (name ->
    {engine: Series}, e.g. ``runs_source(fits_dir)``) and write it to ``path`` (PNG, atomically)
    when given. ``names``: draw only these scenes (a subset, e.g. in a quick test).

    Returns (figure, rows): one row per scene and engine with the late-half (second half of the
    run) ratios sim/MF of T_tr and T_rot for every closure, ``T_tr/<closure>``,
    ``T_rot/<closure>`` (nan where T_rot^MF = 0), and the engine's N and contact law.
    """
    import matplotlib

    if path is not None:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    title, pairs = FIGURES[key]
    if names is not None:
        pairs = [(cap, [n for n in ns if n in names]) for cap, ns in pairs]
        pairs = [(cap, ns) for cap, ns in pairs if ns]
    fig, axes = plt.subplots(len(pairs), 2, figsize=(12, 4.3 * len(pairs) + 0.6), squeeze=False,
                             constrained_layout=True)
    rows, seen = [], {}
    for (cap, ns), (ax_tr, ax_rot) in zip(pairs, axes):
        for i, name in enumerate(ns):
            runs = source(name)
            if not runs:
                continue
            color = f"C{i}"
            ref = next(runs[e] for e in ENGINES if e in runs)
            ss, curves = theory(ref)
            t_c, T_eq, Trot_eq = float(ss.t_c), float(ss.T_tr_eq), float(ss.T_rot_eq)
            x = (ref.t - ref.t[0]) / t_c
            for c in CLOSURES:
                ax_tr.plot(x, curves[c][0] / T_eq, CLOSURE_STYLE[c], color=color, lw=1.1)
                if Trot_eq > 0:
                    ax_rot.plot(x, curves[c][1] / Trot_eq, CLOSURE_STYLE[c], color=color, lw=1.1)
            ax_tr.plot([], [], "s", color=color, label=_vary_label(ref.scene, ns))
            step = max(1, len(ref.t) // markers_per_curve)
            for k, engine in enumerate(e for e in ENGINES if e in runs):
                s = runs[engine]
                marker, fill, _ = ENGINE_STYLE[engine]
                sel = slice((k * step) // 3, None, step)  # staggered so engines do not hide each other
                xs = (s.t - s.t[0]) / t_c
                kw = dict(ls="none", marker=marker, ms=4, mew=1.0, color=color,
                          mfc=color if fill == "full" else "none")
                ax_tr.plot(xs[sel], s.T_tr[sel] / T_eq, **kw)
                if Trot_eq > 0:
                    ax_rot.plot(xs[sel], s.T_rot[sel] / Trot_eq, **kw)
                seen.setdefault(engine, set()).add((s.scene.particles.N, s.law))
                row = dict(scene=name, engine=engine, N=s.scene.particles.N, law=s.law)
                for c in CLOSURES:
                    mf_tr = np.interp(s.t, ref.t, curves[c][0])
                    mf_rot = np.interp(s.t, ref.t, curves[c][1])
                    row[f"T_tr/{c}"] = _late_mean(s.t, s.T_tr) / _late_mean(s.t, mf_tr)
                    rot = _late_mean(s.t, mf_rot)
                    row[f"T_rot/{c}"] = _late_mean(s.t, s.T_rot) / rot if rot > 0 else math.nan
                rows.append(row)
        ax_tr.set_ylabel(r"$T_{tr}(t) / T_{tr}^{eq}$")
        ax_rot.set_ylabel(r"$T_{rot}(t) / T_{rot}^{eq}$")
        for ax, half in ((ax_tr, "translational"), (ax_rot, "rotational")):
            ax.set_xlabel(r"$t / t_c$  ($\propto t\,\gamma^{2/3}$)")
            ax.axhline(1.0, color="0.6", lw=0.8, zorder=0)
            ax.grid(alpha=0.3)
            ax.set_title(f"{cap}, {half}", fontsize=9)
        if ax_tr.get_legend_handles_labels()[1]:
            ax_tr.legend(fontsize=8, loc="lower right", title="colour", title_fontsize=8)
    keys = []
    for engine in ENGINES:
        if engine not in seen:
            continue
        marker, fill, label = ENGINE_STYLE[engine]
        Ns = ", ".join(str(n) for n in sorted({n for n, _ in seen[engine]}))
        laws = sorted({law for _, law in seen[engine] if law})
        law = f", {' + '.join(laws)} law" if laws else ""
        keys.append(Line2D([], [], ls="none", marker=marker, color="k", mfc="k" if fill == "full" else "none",
                           label=f"{label} (N = {Ns}{law})"))
    for c in CLOSURES:
        keys.append(Line2D([], [], ls=CLOSURE_STYLE[c], color="k", label=f"MF, {c} closure"))
    fig.legend(handles=keys, loc="outside lower center", ncol=2, fontsize=8, frameon=False)
    fig.suptitle(f"{title}; $T^{{eq}}$ and $t_c$ of the MF theory with the paper closure", fontsize=10)
    if path is not None:
        from roughgas.io import save_figure_atomic

        try:
            save_figure_atomic(fig, path, dpi=100)
        finally:
            plt.close(fig)
    return fig, rows


def format_rows(rows) -> str:
    """A plain-text table of ``paper_figure``'s rows (late-half sim/MF per closure)."""
    head = f"  {'scene':<20} {'engine':<5} {'N':>6} " + " ".join(f"{'T_tr/' + c:>13}" for c in CLOSURES) + " " + \
        " ".join(f"{'T_rot/' + c:>14}" for c in CLOSURES)
    lines = [head]
    for r in rows:
        lines.append(f"  {r['scene']:<20} {r['engine']:<5} {r['N']:>6} "
                     + " ".join(f"{r['T_tr/' + c]:>13.3f}" for c in CLOSURES) + " "
                     + " ".join(f"{r['T_rot/' + c]:>14.3f}" for c in CLOSURES))
    return "\n".join(lines)


def write_all(runs_dir, out_dir, log=print):
    """fig1.png, fig2.png, fig3.png in ``out_dir`` (fits/) from ``runs_dir`` (fits/runs);
    returns {key: rows}."""
    source = runs_source(runs_dir)
    out = {}
    for key in FIGURES:
        path = Path(out_dir) / f"{key}.png"
        _, out[key] = paper_figure(key, source, path)
        log(f"wrote {path}")
    return out
