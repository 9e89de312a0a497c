"""Plots of temperature curves: T/T^eq against t/t_c (driven), Haff's law (free cooling).

Uses matplotlib's non-interactive Agg backend (the CLI runs headless). Labels are mathtext."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker as mticker  # noqa: E402
import numpy as np  # noqa: E402

from .io import save_figure_atomic  # noqa: E402


def plain_log_ticks(axis) -> None:
    """Tick labels of a log axis as plain numbers (0.5, 1, 2), never 1.1x10^0.

    matplotlib labels the minor ticks of a log axis spanning less than a decade in
    scientific notation; here every label is ``%g`` of the value, and minor ticks are labelled
    only where the axis has fewer than two major ticks.
    """
    fmt = mticker.FuncFormatter(lambda y, _pos: f"{y:g}")
    axis.set_major_formatter(fmt)
    lo, hi = sorted(axis.get_view_interval())
    decades = np.log10(hi / lo) if lo > 0 and hi > 0 else np.inf
    axis.set_minor_formatter(fmt if decades < 1.0 else mticker.NullFormatter())


def rescaled_temperature_figure(series, *, title=None, steady=None, scale_note=None):
    """Figure with two panels, T_tr/T_tr^eq and T_rot/T_rot^eq against t/t_c.

    Args:
        series: iterable of dicts with keys ``t, T_tr, T_rot`` (arrays), ``T_tr_eq, T_rot_eq,
            t_c`` (floats), ``label`` (str) and optional ``style`` (matplotlib format, e.g.
            "-" for theory, "." for simulation).
        steady: optional {"window": (t0, t1), "T_tr": (mean, err), "T_rot": (mean, err)} in
            the units of ``series`` (the first series' scale is used): the window is shaded and
            the mean +- err drawn over it on both panels.
        scale_note: text saying which T^eq and t_c the axes divide by (shown under the title).
    Returns the matplotlib Figure.
    """
    series = list(series)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.3), constrained_layout=True)
    for i, s in enumerate(series):
        x = np.asarray(s["t"]) / s["t_c"]
        style = s.get("style", "-")
        color = s.get("color", f"C{i}")  # one colour per series on both panels
        axes[0].plot(x, np.asarray(s["T_tr"]) / s["T_tr_eq"], style, color=color, label=s.get("label"), ms=3)
        if s["T_rot_eq"] > 0 and np.any(np.isfinite(np.asarray(s["T_rot"], dtype=float))):
            axes[1].plot(x, np.asarray(s["T_rot"]) / s["T_rot_eq"], style, color=color, label=s.get("label"), ms=3)
    if steady is not None and series:
        ref = series[0]
        x0, x1 = steady["window"][0] / ref["t_c"], steady["window"][1] / ref["t_c"]
        for ax, key, eq in ((axes[0], "T_tr", ref["T_tr_eq"]), (axes[1], "T_rot", ref["T_rot_eq"])):
            if not eq > 0:
                continue
            mean, err = steady[key]
            ax.axvspan(x0, x1, color="0.85", alpha=0.5, zorder=0)
            ax.fill_between([x0, x1], (mean - err) / eq, (mean + err) / eq, color="C3", alpha=0.35, lw=0,
                            label=f"steady mean $\\pm$ error ({mean / eq:.3f} $\\pm$ {err / eq:.2g})")
    axes[0].set_ylabel(r"$T_{tr} / T_{tr}^{eq}$")
    axes[1].set_ylabel(r"$T_{rot} / T_{rot}^{eq}$")
    for ax in axes:
        ax.set_xlabel(r"$t / t_c$")
        ax.axhline(1.0, color="0.6", lw=0.8, zorder=0)
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[1]:
            ax.legend(fontsize=7)
    if title or scale_note:
        fig.suptitle("\n".join(x for x in (title, scale_note) if x), fontsize=9)
    return fig


def save_and_close(fig, path, *, dpi=110):
    """Write ``fig`` to ``path`` atomically and close it (also when writing fails)."""
    try:
        save_figure_atomic(fig, path, dpi=dpi)
    finally:
        plt.close(fig)
    return path


def save_rescaled_temperatures(path, series, *, title=None, steady=None, scale_note=None):
    """Write the figure of ``rescaled_temperature_figure`` to ``path`` atomically."""
    return save_and_close(rescaled_temperature_figure(series, title=title, steady=steady, scale_note=scale_note),
                          path, dpi=120)


def free_cooling_figure(result, mf_curves, theory: dict, ref: str, *, title=None, engine="?"):
    """Free cooling: T_tr/T_tr(0) and T_rot/T_tr against 1 + t/t_0 (log axes), with Haff's law.

    ``mf_curves`` = (ts, closure -> (T_tr, T_rot)); ``theory`` = closure -> a dict with
    R_hcs and t_0 (``output.free_cooling_theory``); ``ref`` the closure whose t_0 scales time.
    ``result`` None draws the MF curves alone (``roughgas theory --plot`` at xi0 = 0), scaled
    by the first curve's T_tr(0). Haff's law T_tr(0) / (1 + t/t_0)^2 is the straight line of
    slope -2 on these axes.
    """
    ts, curves = mf_curves
    t0 = theory[ref]["t_0"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.3), constrained_layout=True)
    if result is None:
        T0 = float(np.asarray(next(iter(curves.values()))[0])[0])
    else:
        t = np.asarray(result.t, dtype=float)
        T_tr = np.asarray(result.T_tr, dtype=float)
        T_rot = np.asarray(result.T_rot, dtype=float)
        T0 = T_tr[0]
        x = 1.0 + (t - t[0]) / t0
        axes[0].plot(x, T_tr / T0, ".", ms=3, label=f"simulation ({engine})")
        axes[1].plot(x[T_tr > 0], (T_rot / T_tr)[T_tr > 0], ".", ms=3, label=f"simulation ({engine})")
    xs = 1.0 + (ts - ts[0]) / t0
    for i, (closure, (tr, rot)) in enumerate(curves.items()):
        start = "from the run's $t = 0$ state" if result is not None else f"from $T_{{tr}}(0)$ = {T0:.3g}"
        axes[0].plot(xs, tr / T0, "-", color=f"C{i + 1}", label=f"MF ({closure}), {start}")
        axes[1].plot(xs, rot / tr, "-", color=f"C{i + 1}", label=f"MF ({closure})")
        axes[1].axhline(theory[closure]["R_hcs"], color=f"C{i + 1}", ls=":", lw=1,
                        label=f"$R_{{hcs}}$ ({closure}) = {theory[closure]['R_hcs']:.3f}")
    axes[0].plot(xs, xs**-2.0, "k--", lw=1, label=f"Haff's law $(1 + t/t_0)^{{-2}}$, $t_0$ = {t0:.3g} ({ref})")
    axes[0].set_ylabel(r"$T_{tr} / T_{tr}(0)$")
    axes[1].set_ylabel(r"$T_{rot} / T_{tr}$")
    axes[0].set_yscale("log")
    for ax in axes:
        ax.set_xscale("log")
        ax.set_xlabel(r"$1 + t / t_0$")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=7)
    fig.canvas.draw()
    for ax in axes:
        plain_log_ticks(ax.xaxis)
    plain_log_ticks(axes[0].yaxis)
    if title:
        fig.suptitle(title + "\nfree cooling ($\\xi_0$ = 0): no steady state, $T_{tr} \\sim t^{-2}$", fontsize=9)
    return fig


def save_free_cooling(path, result, mf_curves, theory, ref, *, title=None, engine="?"):
    """Write the figure of ``free_cooling_figure`` to ``path`` atomically."""
    return save_and_close(free_cooling_figure(result, mf_curves, theory, ref, title=title, engine=engine), path, dpi=120)
