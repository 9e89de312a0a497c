"""Plots of temperature curves in the paper's scaling: T/T^eq against t/t_c.

Uses matplotlib's non-interactive Agg backend (the CLI runs headless)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .io import save_figure_atomic  # noqa: E402


def rescaled_temperature_figure(series, *, title=None):
    """Figure with two panels, T_tr/T_tr^eq and T_rot/T_rot^eq against t/t_c.

    Args:
        series: iterable of dicts with keys ``t, T_tr, T_rot`` (arrays), ``T_tr_eq, T_rot_eq,
            t_c`` (floats), ``label`` (str) and optional ``style`` (matplotlib format, e.g.
            "-" for theory, "." for simulation).
    Returns the matplotlib Figure.
    """
    fig, axes = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for s in series:
        x = np.asarray(s["t"]) / s["t_c"]
        style = s.get("style", "-")
        axes[0].plot(x, np.asarray(s["T_tr"]) / s["T_tr_eq"], style, label=s.get("label"), ms=3)
        if s["T_rot_eq"] > 0:
            axes[1].plot(x, np.asarray(s["T_rot"]) / s["T_rot_eq"], style, label=s.get("label"), ms=3)
    axes[0].set_ylabel(r"$T_{tr} / T_{tr}^{eq}$")
    axes[1].set_ylabel(r"$T_{rot} / T_{rot}^{eq}$")
    for ax in axes:
        ax.set_xlabel(r"$t / t_c$")
        ax.axhline(1.0, color="0.6", lw=0.8, zorder=0)
        ax.grid(alpha=0.3)
    handles, labels = axes[0].get_legend_handles_labels()
    if labels:
        axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(title)
    return fig


def save_and_close(fig, path, *, dpi=110):
    """Write ``fig`` to ``path`` atomically and close it (also when writing fails)."""
    try:
        save_figure_atomic(fig, path, dpi=dpi)
    finally:
        plt.close(fig)
    return path


def save_rescaled_temperatures(path, series, *, title=None):
    """Write the figure of ``rescaled_temperature_figure`` to ``path`` atomically."""
    return save_and_close(rescaled_temperature_figure(series, title=title), path, dpi=120)
