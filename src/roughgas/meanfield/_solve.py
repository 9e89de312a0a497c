r"""Time integration of the mean-field ODEs with diffrax.

The solver integrates y = (log T_tr, rho = T_rot / T_tr):

    d log T_tr / dt = f_tr / T_tr,     d rho / dt = (f_rot - rho f_tr) / T_tr,

where (f_tr, f_rot) = (dT_tr/dt, dT_rot/dt). Both components are scale-free, so one pair of
tolerances is a relative accuracy on T_tr and on T_rot/T_tr whatever the temperature scale
(free cooling from T = 1e6 down many decades, T_rot(0) = 0), and T_tr stays positive.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._validate import ParameterError, check_range
from ._closures import Closure, get_closure
from ._params import MeanFieldParams
from ._steady import temperature_rates


class TemperatureCurves(eqx.Module):
    """T_tr(t), T_rot(t) [energy] at the requested times t [time]; ``num_steps`` taken."""

    t: jnp.ndarray
    T_tr: jnp.ndarray
    T_rot: jnp.ndarray
    num_steps: jnp.ndarray


def _vector_field(t, y, args):
    params, closure = args
    T_tr = jnp.exp(y[0])
    rho = y[1]
    f_tr, f_rot = temperature_rates(params, T_tr, rho * T_tr, closure)
    return jnp.stack([f_tr / T_tr, (f_rot - rho * f_tr) / T_tr])


@eqx.filter_jit
def _integrate(params, closure, ts, T_tr0, T_rot0, rtol, atol, solver, max_steps):
    T_tr0 = jnp.asarray(T_tr0, dtype=float)
    y0 = jnp.stack([jnp.log(T_tr0), jnp.asarray(T_rot0, dtype=float) / T_tr0])
    ts = jnp.asarray(ts, dtype=float)
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(_vector_field),
        solver,
        t0=0.0,
        t1=ts[-1],
        dt0=None,
        y0=y0,
        args=(params, closure),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=diffrax.PIDController(rtol=rtol, atol=atol),
        max_steps=max_steps,
        throw=True,
    )
    T_tr = jnp.exp(sol.ys[:, 0])
    T_rot = sol.ys[:, 1] * T_tr
    T_tr = eqx.error_if(T_tr, ~jnp.all(jnp.isfinite(T_tr) & jnp.isfinite(T_rot)), "mean-field solve produced non-finite temperatures")
    return TemperatureCurves(ts, T_tr, T_rot, sol.stats["num_steps"])


def solve(
    params: MeanFieldParams,
    ts,
    *,
    T_tr0=1.0,
    T_rot0=0.0,
    closure: Closure | str = "paper",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    solver=None,
    max_steps: int = 2**16,
) -> TemperatureCurves:
    """Integrate the MF equations from t = 0, returning temperatures at the times ``ts``.

    Args:
        params: a MeanFieldParams (batched fields work under ``jax.vmap``).
        ts: increasing sample times >= 0 [time]; the solve starts at t = 0.
        T_tr0: T_tr(0) > 0 [energy]; T_rot0: T_rot(0) >= 0 [energy].
        closure: a Closure or its name ("constant", "paper", ...).
        rtol, atol: tolerances on (log T_tr, T_rot/T_tr): atol is an absolute error of
            log T_tr (a relative error of T_tr) and of the ratio T_rot/T_tr.
        solver: a diffrax solver (default Tsit5, adaptive 5th order).

    Raises on a failed solve (diffrax's message) and on non-finite results, also under jit.
    Compilation: parameters, times and initial temperatures are traced (new values of the
    same shapes reuse the compiled solve); closure type, rtol, atol, solver and max_steps
    are compile-time constants (a new value compiles once more).
    """
    check_range("T_tr0", T_tr0, 0.0, np.inf, low_open=True, high_open=True)
    check_range("T_rot0", T_rot0, 0.0, np.inf, high_open=True)
    if not isinstance(ts, jax.core.Tracer):
        ts_np = np.asarray(ts, dtype=float)
        if ts_np.ndim != 1 or ts_np.size == 0:
            raise ParameterError("ts must be a non-empty 1D array of times")
        if np.any(ts_np < 0) or np.any(np.diff(ts_np) < 0) or not np.all(np.isfinite(ts_np)):
            raise ParameterError("ts must be finite, >= 0 and non-decreasing")
    # Arrays, not Python floats: filter_jit treats non-arrays as static, so a new T_tr0 or a
    # list of times would otherwise compile a new program. rtol, atol, solver and max_steps
    # are static (a new value compiles once more).
    as_array = lambda x: jnp.asarray(x, dtype=float)  # noqa: E731
    return _integrate(
        params, get_closure(closure), as_array(ts), as_array(T_tr0), as_array(T_rot0), rtol, atol,
        solver or diffrax.Tsit5(), max_steps,
    )


def solve_batch(
    params: MeanFieldParams,
    ts,
    *,
    T_tr0=1.0,
    T_rot0=0.0,
    closure: Closure | str = "paper",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    solver=None,
    max_steps: int = 2**16,
    chunk_size: int = 256,
) -> TemperatureCurves:
    """``solve`` for N parameter sets at once: vmap over chunks of sets of similar stiffness.

    A vmapped adaptive solve advances all its members until the slowest is done, so one
    ``jax.vmap(solve)`` over N sets costs about max(steps) x N. Here the sets are sorted by a
    closed-form estimate of their step count, t_end x fast_rate (the stability limit of an
    explicit solver: t_end is the last sample time, fast_rate the fast eigen-rate of the
    linearisation at T_tr = max(T_tr0, T_tr^eq), computed by homogeneity as
    sqrt(T_tr) x fast_rate(T_tr = 1)), cut into chunks of ``chunk_size`` and solved chunk
    after chunk (``lax.map`` of a vmapped ``solve``); the cost is then close to
    mean(steps) x N (10x less than one vmap in ``benchmarks/meanfield``). Results come back
    in the original order and equal ``jax.vmap(solve)`` up to round-off.

    Args:
        params: MeanFieldParams whose fields have a leading batch axis N (scalar fields are
            broadcast).
        ts: sample times [time], shape (NT,) shared or (N, NT) per set.
        T_tr0, T_rot0: scalars or shape (N,) [energy].
        chunk_size: sets per vmapped chunk (static); N is padded to a multiple of it.
        Other arguments as in ``solve``.

    Returns TemperatureCurves with fields of shape (N, NT) (``num_steps`` shape (N,)).
    Jit-able and differentiable like ``solve``.
    """
    params = params.broadcast()
    shape = jnp.shape(params.normal_restitution)
    if len(shape) != 1:
        raise ParameterError(f"solve_batch needs parameters with one batch axis, got shape {shape}")
    if not isinstance(chunk_size, int) or chunk_size < 1:
        raise ParameterError(f"chunk_size = {chunk_size!r} must be a positive integer")
    check_range("T_tr0", T_tr0, 0.0, np.inf, low_open=True, high_open=True)
    check_range("T_rot0", T_rot0, 0.0, np.inf, high_open=True)
    n = shape[0]
    if not isinstance(ts, jax.core.Tracer):
        ts_np = np.asarray(ts, dtype=float)
        if ts_np.ndim not in (1, 2) or ts_np.shape[-1] == 0 or (ts_np.ndim == 2 and ts_np.shape[0] != n):
            raise ParameterError(f"ts must have shape (NT,) or ({n}, NT), got {ts_np.shape}")
        if np.any(ts_np < 0) or np.any(np.diff(ts_np, axis=-1) < 0) or not np.all(np.isfinite(ts_np)):
            raise ParameterError("ts must be finite, >= 0 and non-decreasing")
    ts = jnp.asarray(ts, dtype=float)
    return _solve_batch(params, get_closure(closure), jnp.broadcast_to(ts, (n, ts.shape[-1])),
                        jnp.broadcast_to(jnp.asarray(T_tr0, dtype=float), (n,)),
                        jnp.broadcast_to(jnp.asarray(T_rot0, dtype=float), (n,)),
                        rtol, atol, solver or diffrax.Tsit5(), max_steps, chunk_size)


@eqx.filter_jit
def _solve_batch(params, closure, ts, T_tr0, T_rot0, rtol, atol, solver, max_steps, chunk_size):
    from ._steady import linearised_rates, steady_state

    n = ts.shape[0]
    ss = jax.vmap(lambda p: steady_state(p, closure))(params)
    _, fast1 = jax.vmap(lambda p, R: linearised_rates(p, 1.0, R, closure))(params, ss.R)
    T_scale = jnp.maximum(T_tr0, jnp.where(jnp.isfinite(ss.T_tr_eq), ss.T_tr_eq, T_tr0))
    order = jnp.argsort(ts[:, -1] * fast1 * jnp.sqrt(T_scale))
    pad = (-n) % chunk_size
    idx = jnp.concatenate([order, jnp.repeat(order[-1:], pad)])
    chunks = (n + pad) // chunk_size

    def gather(x):
        return x[idx].reshape(chunks, chunk_size, *x.shape[1:])

    def one(args):
        p, t, a, b = args
        return _integrate(p, closure, t, a, b, rtol, atol, solver, max_steps)

    out = jax.lax.map(jax.vmap(one), (jax.tree_util.tree_map(gather, params), gather(ts), gather(T_tr0), gather(T_rot0)))
    inverse = jnp.argsort(order)
    return jax.tree_util.tree_map(lambda x: x.reshape(n + pad, *x.shape[2:])[:n][inverse], out)
