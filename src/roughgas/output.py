"""What a simulation engine returns, and how a run directory is written and read.

Every engine (``roughgas.engines``: soft spheres, DSMC) returns a RunResult; the CLI turns it
into DIR/temperatures.csv, DIR/meta.json and DIR/temperatures.png (``write_run``), and
``read_run`` reads them back (``roughgas fit`` and notebooks use it through ``fit.load_run``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


@dataclass
class RunResult:
    """Samples of a run, t = 0 when inelasticity and driving start.

    Attributes:
        t: sample times [time], shape (S,).
        T_tr: global translational temperature m <|v - V_cm|^2> / 2 [energy], shape (S,).
        T_rot: rotational temperature I <w^2> [energy], shape (S,).
        collisions: cumulative number of collisions (new contacts) since t = 0, shape (S,).
        info: engine facts recorded in meta.json: ``engine``, ``seed``, ``wall_s``,
            ``compile_s``, throughput (``particle_steps_per_s`` or ``collisions_per_s``),
            derived numerics (time step, stiffness, ...), extra observables.
        steady: the measured steady state over the run's second half with blocking errors
            (``measured_steady_state``: T_tr, T_tr_err, T_rot, R, ...), as meta.json's
            "steady"; filled by every engine's run (``roughgas.engines.run``), None otherwise
            and for free cooling (xi0 = 0: no steady state, ``is_free_cooling``).
    """

    t: np.ndarray
    T_tr: np.ndarray
    T_rot: np.ndarray
    collisions: np.ndarray
    info: dict = field(default_factory=dict)
    steady: dict | None = None


# --------------------------------------------------------------------------------------------
# Steady-state estimates with time-correlated samples (blocking / batch means)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class MeanEstimate:
    """Mean of a correlated series and its statistical error (one standard deviation).

    Attributes:
        mean: sample mean of the series.
        err: standard error of the mean (see ``blocked_mean``).
        block_size: samples per block at the chosen blocking level (0 when the error comes
            from the autocorrelation fallback).
        blocks: number of blocks at that level (independent samples n / (2 tau_int) for the fallback).
        reliable: False if the series is too short for its correlation time: no blocking level
            met the plateau criterion and the autocorrelation estimate has n < 50 tau_int.
    """

    mean: float
    err: float
    block_size: int
    blocks: int
    reliable: bool


#: Fewest blocks a blocking level may have (fewer give an error of the error above 1/sqrt(2*7) ~ 27%).
MIN_BLOCKS = 8
#: Integrated autocorrelation times a window must span for its errors to be flagged reliable.
#: Measured on AR(1) series with tau_int = 2.8 samples (the demo's T_tr): at 50 tau_int the
#: mean squared error estimate is 0.94 of the true variance of the mean, at 18 tau_int 0.69.
RELIABLE_SPAN = 50.0
#: Sokal's window constant: sum the autocorrelation up to the first lag W >= C tau_int(W).
SOKAL_WINDOW = 5.0


def autocorrelation_time(x) -> float:
    r"""Integrated autocorrelation time tau_int [samples] with Sokal's automatic window.

    tau_int(W) = 1/2 + sum_{t=1}^{W} rho(t), rho the normalised autocovariance (by FFT), at the
    smallest W with W >= 5 tau_int(W) (Sokal, "Monte Carlo methods in statistical mechanics",
    1996). Then var(mean) = sigma^2 2 tau_int / n. A constant series gives 0.5.
    """
    x = np.asarray(x, dtype=float).ravel()
    n = x.size
    xc = x - x.mean()
    f = np.fft.rfft(xc, 2 * n)
    acov = np.fft.irfft(f * np.conj(f))[:n] / n
    if acov[0] <= 0.0:
        return 0.5
    tau = 0.5 + np.cumsum(acov[1:] / acov[0])
    w = np.arange(1, n)
    ok = w >= SOKAL_WINDOW * tau
    return float(tau[np.argmax(ok)]) if ok.any() else float(tau[-1])


def blocked_mean(x) -> MeanEstimate:
    r"""Mean of a stationary, time-correlated series with the blocking error estimate.

    Flyvbjerg & Petersen (J. Chem. Phys. 91, 461 (1989)) blocking: at level k the series is cut
    into n_k = floor(n / 2^k) blocks of B = 2^k consecutive samples; the blocks' means m_j give

        s_k^2 = sum_j (m_j - mean)^2 / (n_k (n_k - 1)),

    which grows with B until B exceeds the correlation time and then stays on a plateau at the
    true variance of the mean, var(mean) = sigma^2 (2 tau_int) / n. The level is the smallest B
    with (Lee, Conduit, Nemec, Lopez Rios & Drummond, Phys. Rev. E 83, 066706 (2011); the
    criterion of the ``pyblock`` package)

        B^3 > 2 n (s_k / s_0)^4,

    i.e. B large against (s_k / s_0)^2 ~ 2 tau_int (so the bias, relative ~ 2 tau_int / B, is
    small) with as many blocks as possible left (so the error of the error, ~ 1/sqrt(2 n_k), is
    small). A series too short for any level to qualify (typically n < ~100 tau_int) gets
    err = s_0 sqrt(2 tau_int) from ``autocorrelation_time`` instead, flagged ``reliable`` only
    if n >= 50 tau_int.
    """
    x = np.asarray(x, dtype=float).ravel()
    n = x.size
    if n == 0:
        raise ValueError("blocked_mean of an empty series")
    mean = float(x.mean())
    if n < 2:
        return MeanEstimate(mean, math.nan, 1, n, False)
    levels = []  # (block size, blocks, standard error)
    blocks = x
    size = 1
    while blocks.size >= 2:
        nb = blocks.size
        se = math.sqrt(float(np.var(blocks, ddof=1)) / nb)
        levels.append((size, nb, se))
        if nb < 2 * MIN_BLOCKS:
            break
        blocks = 0.5 * (blocks[0 : 2 * (nb // 2) : 2] + blocks[1 : 2 * (nb // 2) : 2])
        size *= 2
    s0 = levels[0][2]
    if s0 == 0.0:
        return MeanEstimate(mean, 0.0, 1, n, True)
    for size, nb, se in levels:
        if nb >= MIN_BLOCKS and size**3 > 2.0 * n * (se / s0) ** 4:
            return MeanEstimate(mean, se, size, nb, True)
    # E[sample variance] = sigma^2 (1 - 2 tau_int / n) for a correlated series: undo that bias.
    tau = max(autocorrelation_time(x), 0.5)
    var_of_mean = s0**2 * 2.0 * tau / max(1.0 - 2.0 * tau / n, 0.5)
    return MeanEstimate(mean, math.sqrt(var_of_mean), 0, int(n / (2.0 * tau)), n >= RELIABLE_SPAN * tau)


def blocked_ratio(num, den) -> MeanEstimate:
    r"""R = mean(num) / mean(den) with its error by the delta method and blocking.

    To first order R - R_true = mean(z) with z_i = (num_i - R den_i) / mean(den), so the error
    of R is the blocking error of the mean of z (which keeps the time correlation and the
    correlation between numerator and denominator).
    """
    num = np.asarray(num, dtype=float).ravel()
    den = np.asarray(den, dtype=float).ravel()
    d = den.mean()
    R = float(num.mean() / d)
    z = blocked_mean((num - R * den) / d)
    return MeanEstimate(R, z.err, z.block_size, z.blocks, z.reliable)


def steady_window(t, fraction: float = 0.5) -> np.ndarray:
    """Boolean mask of the samples with t >= t_0 + (1 - fraction) (t_end - t_0): the last ``fraction`` of the run."""
    t = np.asarray(t, dtype=float)
    start = t[0] + (1.0 - fraction) * (t[-1] - t[0])
    return t >= start


def measured_steady_state(result: RunResult, fraction: float = 0.5, N: int | None = None) -> dict:
    """Steady T_tr, T_rot, R = T_rot/T_tr (and T_tr_local if recorded) over the run's last ``fraction``.

    Each value X comes with X_err (blocking error, one standard deviation, see ``blocked_mean``);
    ``window`` is the time interval used, ``block_size`` the blocks (in samples) behind each
    error, ``reliable`` False where a series was too short for its correlation time (per series
    in ``reliable_each``);
    ``correlation_time`` the integrated autocorrelation time of T_tr and T_rot [time],
    ``window_correlation_times`` how many of the longer one the window spans and
    ``reliable_duration`` the run duration whose window would span ``RELIABLE_SPAN`` of them.
    Also the measured collision frequency per particle over the window [1/time] when the
    particle number is known (``N``, else info["N"]): nu = 2 dC / (N dt), each collision (a pair) counting
    for both particles, the convention of the Enskog nu of the MF theory.
    """
    t = np.asarray(result.t, dtype=float)
    mask = steady_window(t, fraction)
    est = {
        "T_tr": blocked_mean(np.asarray(result.T_tr)[mask]),
        "T_rot": blocked_mean(np.asarray(result.T_rot)[mask]),
        "R": blocked_ratio(np.asarray(result.T_rot)[mask], np.asarray(result.T_tr)[mask]),
    }
    local = result.info.get("observables", {}).get("T_tr_local")
    if local is not None:
        est["T_tr_local"] = blocked_mean(np.asarray(local)[mask])
    out = {"window": [float(t[mask][0]), float(t[-1])], "samples": int(mask.sum())}
    for k, e in est.items():
        out[k] = e.mean
        out[f"{k}_err"] = e.err
    out["block_size"] = {k: e.block_size for k, e in est.items()}
    out["reliable"] = all(e.reliable for e in est.values())
    out["reliable_each"] = {k: e.reliable for k, e in est.items()}
    # How long a run would give reliable errors: the window must hold RELIABLE_SPAN integrated
    # autocorrelation times of every series (the fallback's criterion, n >= 50 tau_int).
    tw = t[mask]
    dt = float(np.mean(np.diff(tw))) if tw.size > 1 else math.nan
    taus = {k: autocorrelation_time(np.asarray(v)[mask]) for k, v in (("T_tr", result.T_tr), ("T_rot", result.T_rot))}
    out["correlation_time"] = {k: tau * dt for k, tau in taus.items()}
    span = (tw[-1] - tw[0]) / max(max(out["correlation_time"].values()), 1e-300) if tw.size > 1 else 0.0
    out["window_correlation_times"] = float(span)
    need_window = RELIABLE_SPAN * max(out["correlation_time"].values())
    out["reliable_duration"] = float(need_window / fraction) if fraction > 0 else math.inf
    N = N or result.info.get("N")
    coll = np.asarray(result.collisions, dtype=float)[mask]
    tw = t[mask]
    if N and tw[-1] > tw[0]:
        out["collision_frequency"] = float(2.0 * (coll[-1] - coll[0]) / (N * (tw[-1] - tw[0])))
    out["method"] = (
        "means over the window; errors by Flyvbjerg-Petersen blocking with the pyblock "
        "criterion B^3 > 2 n (s_B/s_0)^4 (Lee et al. PRE 83, 066706; s_0 unblocked), or where no level qualifies "
        "(block_size 0) sd sqrt(2 tau_int / n) with Sokal's windowed tau_int; R's error by the delta "
        "method on T_rot - R T_tr"
    )
    return out


# --------------------------------------------------------------------------------------------
# Mean-field reference and the run directory
# --------------------------------------------------------------------------------------------

#: info keys that describe the contact law and time step (copied to meta.json "contact").
CONTACT_KEYS = ("dt", "steps", "t_n", "k_n", "gamma_n", "k_t", "mu", "damping_ratio", "contact_time", "steps_per_contact",
                "kick_interval_steps", "skin",
                "contact_time_over_mean_free_time")

#: info keys copied to the top level of meta.json.
TOP_LEVEL_KEYS = ("engine", "seed", "wall_s", "compile_s", "particle_steps_per_s", "collisions_per_s", "resumed", "legs")


def driven_meanfield_params(scene):
    r"""The scene's MeanFieldParams with the driving of a momentum-conserving simulation.

    Removing the mean kick each step leaves each velocity component a kick of variance
    xi0^2 dt (1 - 1/N), so the simulation's energy input is m xi0^2 (1 - 1/N) per particle per
    unit time: the theory is evaluated at xi0_eff = xi0 sqrt(1 - 1/N).
    """
    import equinox as eqx
    import jax.numpy as jnp

    params = scene.meanfield_params
    N = scene.particles.N
    xi_eff = jnp.asarray(scene.driving.xi0 * math.sqrt(1.0 - 1.0 / N))
    return eqx.tree_at(lambda p: p.driving_amplitude, params, xi_eff)


def theory_closures() -> list[str]:
    """The MF closures meta.json reports: "constant", "paper", and "coulomb" when registered."""
    from .meanfield import closure_names

    names = closure_names()
    return [c for c in ("constant", "paper", "coulomb") if c in names]


def theory_steady_states(scene) -> dict:
    """closure name -> MF steady state (``SteadyState.as_dict()``) for the scene's driven gas."""
    from .meanfield import steady_state

    params = driven_meanfield_params(scene)
    return {c: steady_state(params, c).as_dict() for c in theory_closures()}


def is_free_cooling(scene) -> bool:
    """True for a scene without driving (xi0 = 0): it cools for ever, Haff's law, no steady state."""
    return scene.driving.xi0 == 0.0


#: Why meta.json's "steady" is null for a free-cooling run.
FREE_COOLING_NOTE = ("xi0 = 0 (free cooling): the gas cools without limit (Haff's law, T_tr ~ t^-2), "
                     "so there is no steady state to average and no driven T^eq; 'theory' holds the "
                     "homogeneous cooling state of each closure instead")


def _meanfield_curves(scene, result: RunResult, samples: int = 400) -> tuple[np.ndarray, dict]:
    """(ts, closure -> (T_tr, T_rot)): MF curves solved from the run's first sample over the run.

    By ``meanfield.solve_fixed_step`` (all closures in one cheaply compiled program, ~1e-6
    relative to ``meanfield.solve``): compiling ``solve`` for three closures was most of the
    time spent writing a run directory.
    """
    from .meanfield import solve_fixed_step

    params = driven_meanfield_params(scene)
    t = np.asarray(result.t, dtype=float)
    ts = np.linspace(0.0, max(float(t[-1] - t[0]), 0.0), samples)
    T_tr0, T_rot0 = float(np.asarray(result.T_tr)[0]), float(np.asarray(result.T_rot)[0])
    closures = theory_closures()
    solved = solve_fixed_step(params, ts, T_tr0=T_tr0, T_rot0=max(T_rot0, 0.0), closures=closures)
    curves = {name: (np.asarray(c.T_tr), np.asarray(c.T_rot)) for name, c in zip(closures, solved)}
    return ts + t[0], curves


def free_cooling_theory(scene, result: RunResult, mf_curves, *, fraction: float = 0.5) -> dict:
    r"""closure -> the homogeneous cooling state, Haff's law and the run against the MF curve.

    Per closure: ``R_hcs``, ``gamma_hcs``, ``k`` (Haff's coefficient, dT_tr/dt = -k T_tr^{3/2}
    once T_rot/T_tr = R_hcs), ``t_0`` = 2 / (k sqrt(T_tr(0))) [time] for the run's T_tr(0),
    ``asymptote`` (T_tr -> 4 / (k^2 t^2)), the MF curve from the run's first sample at the last
    sample time (``T_tr_end``, ``T_rot_end``) and ``sim_over_theory``: the mean over the run's
    last ``fraction`` of T_tr,sim(t) / T_tr,MF(t) and of R_sim(t) / R_MF(t), with blocking errors.
    """
    from .meanfield import homogeneous_cooling_state

    params = driven_meanfield_params(scene)
    t = np.asarray(result.t, dtype=float)
    T_tr = np.asarray(result.T_tr, dtype=float)
    T_rot = np.asarray(result.T_rot, dtype=float)
    ts, curves = mf_curves
    mask = steady_window(t, fraction)
    out = {}
    for closure, (mf_tr, mf_rot) in curves.items():
        hcs = homogeneous_cooling_state(params, closure)
        # The MF curves are smooth on the 400-point grid: log-linear interpolation errs < 1e-6.
        tr = np.exp(np.interp(t, ts, np.log(mf_tr)))
        R_mf = np.interp(t, ts, mf_rot / mf_tr)
        ratio_tr = blocked_mean((T_tr / tr)[mask])
        entry = {
            "R_hcs": hcs["R"],
            "gamma_hcs": hcs["gamma"],
            "k": hcs["k"],
            "t_0": 2.0 / (hcs["k"] * math.sqrt(T_tr[0])) if hcs["k"] > 0 else math.inf,
            "law": "T_tr(t) = T_tr(0) / (1 + t/t_0)^2 once T_rot/T_tr = R_hcs (Haff)",
            "asymptote": "T_tr -> 4 / (k^2 t^2)",
            "T_tr_end": float(mf_tr[-1]),
            "T_rot_end": float(mf_rot[-1]),
            "sim_over_theory": {"T_tr": ratio_tr.mean, "T_tr_err": ratio_tr.err},
        }
        if np.all(R_mf[mask] > 0):
            ratio_R = blocked_mean((T_rot / T_tr)[mask] / R_mf[mask])
            entry["sim_over_theory"].update(R=ratio_R.mean, R_err=ratio_R.err)
        out[closure] = entry
    return out


def write_run(directory, scene, result: RunResult, *, steady_fraction: float = 0.5) -> dict:
    """Write a run directory and return the meta dictionary written to meta.json.

    Files (each written atomically):
        temperatures.csv  columns t, T_tr, T_rot, collisions (+ T_tr_local when the engine
                          records it); t [time] from the start of driving, temperatures [energy],
                          collisions cumulative since t = 0.
        meta.json         "scene" (the scene as a dict), "contact" (derived contact parameters),
                          engine, seed, version, wall_s, compile_s, throughput, "steady" (the
                          measured steady state over the last ``steady_fraction`` of the run,
                          see ``measured_steady_state``, with the Enskog nu at the measured
                          T_tr beside the measured one), "theory" (MF steady state per closure,
                          with the momentum-conserving driving m xi0^2 (1 - 1/N)), "info" (the
                          engine's remaining scalar facts).
        temperatures.png  T/T^eq against t/t_c: simulation and MF curves solved from the
                          simulation's t = 0 temperatures; both scaled by the "paper" closure's
                          T^eq and t_c (the "constant" closure when "paper" is absent), the
                          steady window shaded with its mean +- error.
    Free cooling (xi0 = 0, ``is_free_cooling``): "steady" is null with the reason in
    "steady_note", "theory" holds each closure's homogeneous cooling state and Haff's law
    (``free_cooling_theory``), and temperatures.png shows T_tr/T_tr(0) against 1 + t/t_0 with
    Haff's law and T_rot/T_tr against R_hcs.
    """
    from pathlib import Path

    from . import __version__
    from .io import write_csv_atomic, write_json_atomic

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    t = np.asarray(result.t, dtype=float)
    columns = {"t": t, "T_tr": result.T_tr, "T_rot": result.T_rot, "collisions": result.collisions}
    local = result.info.get("observables", {}).get("T_tr_local")
    if local is not None:
        columns["T_tr_local"] = local
    units = {"t": "time (0 when driving starts)", "T_tr": "energy", "T_rot": "energy",
             "collisions": "count, cumulative since t = 0 (pairs)"}
    if local is not None:
        units["T_tr_local"] = "energy"
    write_csv_atomic(directory / "temperatures.csv", columns, header={
        "roughgas": f"{__version__} run of scene {scene.name!r} ({result.info.get('engine', '?')} engine); "
                    "meta.json beside this file holds the scene and the analysis",
        "units": units,
        "note": "temperatures are energies per degree of freedom: T_tr = m <|v - V_cm|^2>/2, T_rot = I <w^2>; "
                "diameter, mass, k_B = 1 unless the scene says otherwise",
    })

    mf_curves = _meanfield_curves(scene, result)
    info = {k: v for k, v in result.info.items() if k != "observables"}
    meta = {"name": scene.name, "version": __version__}
    meta.update({k: info[k] for k in TOP_LEVEL_KEYS if k in info})
    meta["scene"] = scene.to_dict()
    meta["contact"] = {k: info[k] for k in CONTACT_KEYS if k in info}
    meta["columns"] = units
    if is_free_cooling(scene):
        meta["steady"] = None
        meta["steady_note"] = FREE_COOLING_NOTE
        theory = free_cooling_theory(scene, result, mf_curves, fraction=steady_fraction)
        meta["theory_kind"] = "free cooling: homogeneous cooling state and Haff's law per closure"
    else:
        steady = measured_steady_state(result, steady_fraction, N=scene.particles.N)
        if "collision_frequency" in steady:
            from .meanfield import collision_frequency

            steady["enskog_collision_frequency"] = float(collision_frequency(scene.meanfield_params, steady["T_tr"]))
        theory = theory_steady_states(scene)
        for ss in theory.values():
            ss["sim_over_theory"] = {"T_tr": steady["T_tr"] / ss["T_tr_eq"] if 0 < ss["T_tr_eq"] < math.inf else None,
                                     "R": steady["R"] / ss["R"] if ss["R"] > 0 else None}
        meta["steady"] = steady
        meta["theory_kind"] = "driven steady state per closure"
    meta["theory"] = theory
    meta["theory_driving"] = "m xi0^2 (1 - 1/N) (momentum-conserving kicks)"
    meta["info"] = {k: v for k, v in info.items() if np.ndim(v) == 0 and k not in TOP_LEVEL_KEYS and k not in CONTACT_KEYS}
    write_json_atomic(directory / "meta.json", meta)
    if is_free_cooling(scene):
        _plot_free_cooling(directory / "temperatures.png", scene, result, theory, mf_curves)
    else:
        _plot_run(directory / "temperatures.png", scene, result, theory, meta["steady"], mf_curves)
    return meta


def reference_closure(theory: dict) -> str:
    """The closure the plot scales by: "paper", else the first reported."""
    return "paper" if "paper" in theory else next(iter(theory))


def _title(scene) -> str:
    c, p = scene.collision, scene.particles
    return (f"{scene.name}: $N$ = {p.N}, $\\phi$ = {p.area_fraction:g}, $r_n$ = {c.normal_restitution:g}, "
            f"$r_t^m$ = {c.max_tangential_restitution:g}, $\\mu$ = {c.friction:g}, $\\xi_0$ = {scene.driving.xi0:g}")


def _plot_run(path, scene, result: RunResult, theory: dict, steady: dict, mf_curves) -> None:
    from .plotting import save_rescaled_temperatures

    ref_name = reference_closure(theory)
    ref = theory[ref_name]
    scale = dict(T_tr_eq=ref["T_tr_eq"], T_rot_eq=ref["T_rot_eq"], t_c=ref["t_c"])
    t = np.asarray(result.t, dtype=float)
    series = [dict(t=t, T_tr=result.T_tr, T_rot=result.T_rot, label=f"simulation ({result.info.get('engine', '?')})",
                   style=".", **scale)]
    local = result.info.get("observables", {}).get("T_tr_local")
    if local is not None:
        series.append(dict(t=t, T_tr=local, T_rot=np.full_like(t, np.nan), label="simulation, local $T_{tr}$",
                           style="x", **scale))
    ts, curves = mf_curves
    for closure, (T_tr, T_rot) in curves.items():
        series.append(dict(t=ts, T_tr=T_tr, T_rot=T_rot, label=f"MF ({closure})", style="-", **scale))
    steady_band = {"window": steady["window"], "T_tr": (steady["T_tr"], steady["T_tr_err"]),
                   "T_rot": (steady["T_rot"], steady["T_rot_err"])}
    save_rescaled_temperatures(
        path, series, title=_title(scene), steady=steady_band,
        scale_note=(f"$T^{{eq}}$, $t_c$: MF {ref_name} closure, $T_{{tr}}^{{eq}}$ = {ref['T_tr_eq']:.4g}, "
                    f"$T_{{rot}}^{{eq}}$ = {ref['T_rot_eq']:.4g}, $t_c$ = {ref['t_c']:.4g}"),
    )


def _plot_free_cooling(path, scene, result: RunResult, theory: dict, mf_curves) -> None:
    from .plotting import save_free_cooling

    ref_name = reference_closure(theory)
    save_free_cooling(path, result, mf_curves, theory, ref_name, title=_title(scene),
                      engine=result.info.get("engine", "?"))


def summary_lines(directory, meta: dict) -> list[str]:
    """What ``roughgas simulate`` prints after writing a run directory (one string per line)."""
    lines = [f"wrote {directory}/temperatures.csv, meta.json, temperatures.png (wall {meta.get('wall_s', math.nan):.1f} s)"]
    s = meta["steady"]
    if s is None:
        lines.append(f"  no steady state: {meta['steady_note']}")
        for closure, hc in meta["theory"].items():
            r = hc["sim_over_theory"]
            lines.append(f"  MF ({closure}): R_hcs = {hc['R_hcs']:.4g}, Haff t_0 = {hc['t_0']:.4g}; "
                         f"T_tr sim/MF over the last half = {r['T_tr']:.4g} +- {r['T_tr_err']:.2g}")
        return lines
    lines.append(f"  steady T_tr = {s['T_tr']:.5g} +- {s['T_tr_err']:.2g}, T_rot = {s['T_rot']:.5g} +- {s['T_rot_err']:.2g}, "
                 f"R = {s['R']:.4g} +- {s['R_err']:.2g}  (t >= {s['window'][0]:g})")
    if not s["reliable"]:
        slow = max(s["correlation_time"], key=s["correlation_time"].get)
        lines.append(f"  (errors rough, likely low: the window spans {s['window_correlation_times']:.0f} correlation "
                     f"times of {slow} ({s['correlation_time'][slow]:.2g}), {RELIABLE_SPAN:.0f} are needed: "
                     f"--duration {s['reliable_duration']:.3g} at least gives reliable ones; slowly wandering "
                     "series show longer correlation times in longer windows)")
    for closure, ss in meta["theory"].items():
        lines.append(f"  MF ({closure}): T_tr_eq = {ss['T_tr_eq']:.5g}, R = {ss['R']:.4g}, t_c = {ss['t_c']:.4g}")
    return lines


def _scene_from_meta(meta: dict, name: str):
    from ._validate import ParameterError
    from .scenes import scene_from_dict, scene_from_toml

    scene = meta.get("scene")
    if isinstance(scene, str):
        return scene_from_toml(scene, name=name)
    if isinstance(scene, dict):
        return scene_from_dict(scene, name=name)
    raise ParameterError(f"{name}: meta.json has no 'scene' table")


def read_run(path) -> tuple:
    """(columns, scene, meta) of a run directory (``write_run``) or of a CSV with its scene.

    A run directory holds temperatures.csv (columns t [time], T_tr, T_rot [energy], ...) and
    meta.json with the scene under "scene"; a CSV ``X.csv`` needs the scene file ``X.toml``
    beside it (meta is then {}). ``columns``: name -> float64 array, with t, T_tr and T_rot
    present. Raises FileNotFoundError for a missing file, ParameterError for unreadable ones.
    """
    import json
    from pathlib import Path

    from ._validate import ParameterError
    from .io import read_csv
    from .scenes import load_scene

    path = Path(path)
    meta = {}
    if path.is_dir():
        csv = path / "temperatures.csv"
        meta_path = path / "meta.json"
        if not csv.is_file():
            raise FileNotFoundError(f"run directory {str(path)!r} has no temperatures.csv")
        if not meta_path.is_file():
            raise FileNotFoundError(f"run directory {str(path)!r} has no meta.json")
        try:
            meta = json.loads(meta_path.read_text())
        except json.JSONDecodeError as exc:
            raise ParameterError(f"{meta_path}: not valid JSON ({exc})") from None
        scene = _scene_from_meta(meta, meta.get("name") or path.name)  # the scene's name, not the directory's
    elif path.suffix == ".csv":
        if not path.is_file():
            raise FileNotFoundError(f"data file {str(path)!r} not found")
        toml = path.with_suffix(".toml")
        if not toml.is_file():
            raise FileNotFoundError(f"{str(path)!r} needs its scene file {str(toml)!r} beside it")
        csv = path
        scene = load_scene(toml)
    else:
        raise ParameterError(f"DATA {str(path)!r} must be a run directory or a .csv file")
    try:
        cols = read_csv(csv)
    except ParameterError:
        raise  # read_csv's own message names the file and what is wrong with it
    except ValueError as exc:
        raise ParameterError(f"{csv}: cannot read CSV ({exc})") from None
    missing = [c for c in ("t", "T_tr", "T_rot") if c not in cols]
    if missing:
        raise ParameterError(f"{csv}: missing column(s) {missing}; need t,T_tr,T_rot")
    return cols, scene, meta
