r"""Batched parameter sweeps: the mean-field theory over grids, the simulator over scenes.

``theory_grid`` evaluates, with one ``jax.vmap`` over the flattened grid of
(r_n, r_t^m, mu) (any other MeanFieldParams field fixed or given per point), the closed-form
steady state of the MF theory

    R = T_rot^eq / T_tr^eq,  gamma = A - B R,  T_tr^eq = m (xi0^2 / (4 sqrt(pi) sigma n chi gamma))^{2/3},
    t_c = 1 / (3 gamma omega),  slow/fast rates (eigenvalues of the linearisation),

and optionally the curves T_tr(t), T_rot(t) from ``meanfield.solve`` at given times. Units as
in ``roughgas.meanfield`` (energies, times in sigma sqrt(m / T) for T = 1).

Devices: when several JAX devices are visible (GPUs, or CPU devices from
``XLA_FLAGS=--xla_force_host_platform_device_count=K``), the batch is padded to a multiple of
the device count and sharded along its one axis with ``jax.sharding.NamedSharding``; the
jitted vmapped function then runs each shard on its own device. Results do not depend on the
device count (each grid point's computation is the same; tests/test_sweep.py checks it).

``simulate_batch`` runs a list of scenes as one batch with an engine of ``roughgas.engines``
(by name, with its knobs) and tabulates the measured steady
state next to the MF prediction for each scene.
"""

from __future__ import annotations

import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._memory import check_memory
from ._validate import ParameterError, check_range
from .meanfield import MeanFieldParams, get_closure, solve, steady_state
from .parameters import BY_SHORT
from .parameters import fields as parameter_fields

__all__ = ["STEADY_COLUMNS", "grid_memory", "theory_grid", "parse_grid", "simulate_batch", "save_heatmap", "trace_counts"]

#: Steady-state quantities returned by ``theory_grid`` (see SteadyState for units).
STEADY_COLUMNS = ("r_t_eff", "R", "gamma", "T_tr_eq", "T_rot_eq", "t_c", "slow_rate", "fast_rate")

#: short name -> MeanFieldParams field (the one parameter table, roughgas.parameters).
_FIELDS = parameter_fields()

_TRACES = {"steady": 0, "curves": 0}

#: keywords of ``simulate_batch`` that go to the driver (``roughgas.engines.run``); the rest are engine knobs.
_DRIVER_OPTIONS = ("progress", "checkpoint_dir", "resume", "allow_large", "on_checkpoint")


def trace_counts() -> dict:
    """How often the sweep's compiled functions were traced (same batch shape: no retrace)."""
    return dict(_TRACES)


_GRID_FORMS = "a list 'a,b,c' (numbers or inf), a range 'start:stop:num' or 'start:stop:num:log', or both ('0.1:10:5:log,inf')"


def _parse_range(part: str, flag: str, text: str) -> np.ndarray:
    fields = part.split(":")
    if len(fields) not in (3, 4) or (len(fields) == 4 and fields[3].strip() != "log"):
        raise ParameterError(f"{flag} {text!r}: {part!r} is not a range 'start:stop:num' or 'start:stop:num:log'")
    try:
        a, b = float(fields[0]), float(fields[1])
    except ValueError:
        raise ParameterError(f"{flag} {text!r}: start and stop of {part!r} must be numbers") from None
    try:
        n = int(fields[2])
    except ValueError:
        raise ParameterError(f"{flag} {text!r}: the count of {part!r} must be an integer >= 1") from None
    if n < 1:
        raise ParameterError(f"{flag} {text!r}: the count of {part!r} is {n}; it must be >= 1")
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ParameterError(f"{flag} {text!r}: start and stop of {part!r} must be finite (add ',inf' for infinity)")
    if len(fields) == 4:
        if a <= 0 or b <= 0:
            raise ParameterError(f"{flag} {text!r}: a log grid needs start, stop > 0 (got {a:g}, {b:g})")
        return np.logspace(math.log10(a), math.log10(b), n)
    return np.linspace(a, b, n)


def parse_grid(text: str, name: str) -> np.ndarray:
    """Grid values from a comma-separated mix of numbers (inf allowed) and ranges
    'start:stop:num' (linear) or 'start:stop:num:log' (geometric), in the order given.

    ``name`` is the parameter's short name (``rn``, ``rtm``, ``mu``): messages name the flag
    ``--name``, and the values are checked against its range (``roughgas.parameters``), the
    message listing the values outside it. Raises ParameterError.
    """
    flag = f"--{name}"
    out = []
    for part in (x.strip() for x in str(text).split(",")):
        if not part:
            continue
        if ":" in part:
            out.append(_parse_range(part, flag, text))
            continue
        try:
            out.append(np.array([float(part)]))
        except ValueError:
            raise ParameterError(f"{flag} {text!r}: {part!r} is not a number; expected {_GRID_FORMS}") from None
    if not out:
        raise ParameterError(f"{flag} {text!r}: no values; expected {_GRID_FORMS}")
    values = np.concatenate(out)
    if name in BY_SHORT:
        BY_SHORT[name].check_values(values, flag)
    return values


def _mesh(n_devices=None):
    devices = jax.devices()
    if n_devices is not None:
        check_range("n_devices", n_devices, 1, len(devices))
        devices = devices[: int(n_devices)]
    return devices


def _put(tree, devices):
    """Shard the leading axis of every leaf across devices (no-op for one device)."""
    if len(devices) == 1:
        return jax.device_put(tree, devices[0])
    from jax.sharding import Mesh, NamedSharding, PartitionSpec

    mesh = Mesh(np.array(devices), ("batch",))
    return jax.device_put(tree, NamedSharding(mesh, PartitionSpec("batch")))


@eqx.filter_jit
def _steady_batch(params, closure):
    _TRACES["steady"] += 1
    ss = jax.vmap(lambda p: steady_state(p, closure))(params)
    return {k: getattr(ss, k) for k in STEADY_COLUMNS}


@eqx.filter_jit
def _curves_batch(params, closure, ts, T_tr0, T_rot0):
    _TRACES["curves"] += 1
    c = jax.vmap(lambda p, a, b: solve(p, ts, T_tr0=a, T_rot0=b, closure=closure))(params, T_tr0, T_rot0)
    return c.T_tr, c.T_rot


#: Memory of ``theory_grid`` and the sweep CLI (tidy CSV and heat map included), measured as
#: peak RSS on this package's CPU build (tests/test_sweep.py checks the guard, the numbers come
#: from grids of 1e4, 2e5 and 1e6 points: 306, 469, 1273 MiB; curves with 51 samples at 1e4 and
#: 4e4 points: 447, 487 MiB): a fixed start-up and compile cost, bytes per point, bytes per
#: point and curve sample. Rounded up by ~10%.
MEMORY_FIXED = 450 * 2**20
MEMORY_PER_POINT = 1100
MEMORY_PER_SAMPLE = 40


def grid_memory(points: int, samples: int = 0) -> float:
    """Estimated peak memory [bytes] of a sweep of ``points`` grid points (``samples`` curve samples each)."""
    return MEMORY_FIXED + points * (MEMORY_PER_POINT + samples * MEMORY_PER_SAMPLE)


def theory_grid(
    normal_restitution,
    max_tangential_restitution,
    friction,
    *,
    closure="paper",
    fixed: dict | None = None,
    ts=None,
    T_tr0=1.0,
    T_rot0=0.0,
    n_devices: int | None = None,
    max_memory: float | None = None,
) -> dict:
    """MF steady state (and curves) on the grid r_n x r_t^m x mu.

    Args:
        normal_restitution, max_tangential_restitution, friction: 1D arrays of values (friction
            may contain inf); the grid is their outer product, shape (n_rn, n_rtm, n_mu).
        closure: Closure or name.
        fixed: other MeanFieldParams fields by name (area_fraction, driving_amplitude, diameter,
            mass, inertia_factor), scalars.
        ts: optional sample times [time] (1D, from 0): curves T_tr(t), T_rot(t) are added with
            shape grid + (len(ts),), started at T_tr0, T_rot0.
        n_devices: use the first n devices (default all visible).
        max_memory: refuse (ParameterError) grids whose estimated memory (``grid_memory``)
            exceeds this many bytes; default the available memory.
    Returns a dict of numpy arrays: "rn", "rtm", "mu" (broadcast to the grid shape), the
    STEADY_COLUMNS, optionally "T_tr", "T_rot", "t", and "devices", "wall_s".
    """
    axes = [np.atleast_1d(np.asarray(x, dtype=float)) for x in (normal_restitution, max_tangential_restitution, friction)]
    for a, nm in zip(axes, ("normal_restitution", "max_tangential_restitution", "friction")):
        if a.ndim != 1 or a.size == 0:
            raise ParameterError(f"{nm}: expected a non-empty 1D list of values")
    points = math.prod(a.size for a in axes)
    samples = 0 if ts is None else int(np.size(ts))
    check_memory(grid_memory(points, samples),
                 f"sweep grid {' x '.join(str(a.size) for a in axes)} = {points:.3g} points"
                 + (f" with {samples} curve samples" if samples else ""),
                 limit=max_memory, override="--max-memory GIB (max_memory bytes)")
    grid = np.meshgrid(*axes, indexing="ij")
    shape = grid[0].shape
    flat = [g.ravel() for g in grid]
    B = flat[0].size
    fixed = dict(fixed or {})
    params = MeanFieldParams(flat[0], flat[1], flat[2], **fixed)  # validates every point
    devices = _mesh(n_devices)
    nd = len(devices)
    pad = (-B) % nd
    params = params.broadcast()
    if pad:
        # Pad with copies of the first point (valid parameters); dropped below.
        params = jax.tree_util.tree_map(lambda x: jnp.concatenate([x, jnp.broadcast_to(x[:1], (pad,))]), params)
    params = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=float), params)
    closure = get_closure(closure)
    t0 = time.perf_counter()
    out = _steady_batch(_put(params, devices), closure)
    result = {k: np.asarray(v)[:B].reshape(shape) for k, v in out.items()}
    if ts is not None:
        ts = np.asarray(ts, dtype=float)
        if ts.ndim != 1 or ts.size == 0 or np.any(ts < 0) or np.any(np.diff(ts) < 0):
            raise ParameterError("ts must be a non-empty, non-decreasing 1D array of times >= 0")
        check_range("T_tr0", T_tr0, 0.0, math.inf, low_open=True, high_open=True)
        check_range("T_rot0", T_rot0, 0.0, math.inf, high_open=True)
        a = np.full(B + pad, float(T_tr0))
        b = np.full(B + pad, float(T_rot0))
        T_tr, T_rot = _curves_batch(_put(params, devices), closure, jnp.asarray(ts), _put(jnp.asarray(a), devices),
                                    _put(jnp.asarray(b), devices))
        result["T_tr"] = np.asarray(T_tr)[:B].reshape(shape + (ts.size,))
        result["T_rot"] = np.asarray(T_rot)[:B].reshape(shape + (ts.size,))
        result["t"] = ts
    result["wall_s"] = time.perf_counter() - t0
    result["rn"], result["rtm"], result["mu"] = grid
    result["devices"] = nd
    return result


def tidy(result: dict) -> dict:
    """Flatten a ``theory_grid`` result into equal-length columns (one row per grid point)."""
    cols = {k: np.asarray(result[k]).ravel() for k in ("rn", "rtm", "mu") + STEADY_COLUMNS}
    return cols


__all__.append("tidy")


def save_heatmap(result: dict, path, *, quantities=("R", "T_tr_eq"), title=None):
    """Heat maps of ``quantities`` over r_t^m (x) and mu (y, by index; inf shown as 'inf'), one
    row per r_n value (at most 4, evenly chosen). Written atomically (PNG)."""
    from .plotting import plt, save_and_close

    rn = result["rn"][:, 0, 0]
    rows = np.unique(np.linspace(0, rn.size - 1, min(rn.size, 4)).round().astype(int))
    rtm = result["rtm"][0, :, 0]
    mu = result["mu"][0, 0, :]
    fig, axes = plt.subplots(len(rows), len(quantities), figsize=(5 * len(quantities), 3.6 * len(rows)),
                             squeeze=False, constrained_layout=True)
    labels = {"R": r"$R = T_{rot}^{eq}/T_{tr}^{eq}$", "T_tr_eq": r"$T_{tr}^{eq}$", "r_t_eff": r"$\langle r_t\rangle$",
              "gamma": r"$\gamma$", "t_c": r"$t_c$", "T_rot_eq": r"$T_{rot}^{eq}$"}
    for i, r in enumerate(rows):
        for j, q in enumerate(quantities):
            ax = axes[i, j]
            z = np.asarray(result[q][r]).T  # (mu, rtm)
            x_edges = _edges(rtm)
            y_edges = np.arange(mu.size + 1) - 0.5
            m = ax.pcolormesh(x_edges, y_edges, np.ma.masked_invalid(z), shading="flat", cmap="viridis")
            fig.colorbar(m, ax=ax, label=labels.get(q, q))
            step = max(1, mu.size // 8)
            ticks = list(range(0, mu.size, step))
            if mu.size - 1 not in ticks:
                if mu.size - 1 - ticks[-1] < max(step // 2, 2) and len(ticks) > 1:
                    ticks.pop()
                ticks.append(mu.size - 1)
            ax.set_yticks(ticks)
            ax.set_yticklabels(["inf" if np.isinf(mu[k]) else f"{mu[k]:.3g}" for k in ticks])
            ax.set_xlabel(r"$r_t^m$")
            ax.set_ylabel(r"$\mu$")
            ax.set_title(f"{labels.get(q, q)} at $r_n$ = {rn[r]:g}", fontsize=9)
    if title:
        fig.suptitle(title)
    return save_and_close(fig, path)


def _edges(x):
    x = np.asarray(x, dtype=float)
    if x.size == 1:
        return np.array([x[0] - 0.5, x[0] + 0.5])
    mid = 0.5 * (x[1:] + x[:-1])
    return np.concatenate([[2 * x[0] - mid[0]], mid, [2 * x[-1] - mid[-1]]])


def simulate_batch(scenes, *, engine: str = "soft", closure="paper", steady_from: float = 0.5, **run_kwargs):
    """Run scenes with a simulation engine; returns (results, table).

    ``results`` are the engines' RunResults; ``table`` a dict of equal-length columns per scene:
    name, N, rn, rtm, mu; measured T_tr, T_rot, R (means over the window t >= t_0 +
    steady_from (t_end - t_0)); the MF curve of ``closure`` started from the run's first
    sample, averaged over the same window (T_tr_MF, R_MF), and the ratios measured / MF; the MF
    steady state (T_tr_eq_MF, R_eq_MF). The MF driving is that of N particles, m xi0^2 (1 - 1/N).
    ``engine``: a name of ``roughgas.engines.engine_names()``; ``run_kwargs``: the engine's
    knobs (e.g. method, dt_factor for "dsmc") and the driver's options (progress, ...).
    """
    from .engines import get_engine, run as drive

    options = {k: run_kwargs.pop(k) for k in _DRIVER_OPTIONS if k in run_kwargs}
    scenes = list(scenes)
    results = list(drive(get_engine(engine, **run_kwargs), scenes, **options))
    from .fit import driven_params

    closure = get_closure(closure)
    table = {k: [] for k in ("name", "N", "rn", "rtm", "mu", "T_tr", "T_rot", "R", "T_tr_MF", "R_MF", "T_tr_eq_MF",
                             "R_eq_MF", "T_tr_ratio", "R_ratio")}
    for scene, res in zip(scenes, results):
        t = np.asarray(res.t)
        sel = t >= t[0] + steady_from * (t[-1] - t[0])
        T_tr = float(np.mean(np.asarray(res.T_tr)[sel]))
        T_rot = float(np.mean(np.asarray(res.T_rot)[sel]))
        params = driven_params(scene)
        ss = steady_state(params, closure)
        # The MF curve from the run's own first sample, averaged over the same window: runs that
        # are not yet steady (slow relaxation at r_t^m -> +-1) are compared like with like.
        mf = solve(params, t - t[0], T_tr0=float(res.T_tr[0]), T_rot0=float(res.T_rot[0]), closure=closure)
        T_tr_mf = float(np.mean(np.asarray(mf.T_tr)[sel]))
        T_rot_mf = float(np.mean(np.asarray(mf.T_rot)[sel]))
        R_mf = T_rot_mf / T_tr_mf
        c = scene.collision
        for k, v in (("name", scene.name), ("N", scene.particles.N), ("rn", c.normal_restitution),
                     ("rtm", c.max_tangential_restitution), ("mu", c.friction), ("T_tr", T_tr), ("T_rot", T_rot),
                     ("R", T_rot / T_tr), ("T_tr_MF", T_tr_mf), ("R_MF", R_mf), ("T_tr_eq_MF", float(ss.T_tr_eq)),
                     ("R_eq_MF", float(ss.R)), ("T_tr_ratio", T_tr / T_tr_mf),
                     ("R_ratio", (T_rot / T_tr) / R_mf if R_mf > 0 else math.nan)):
            table[k].append(v)
    return results, table
