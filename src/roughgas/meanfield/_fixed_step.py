r"""A cheap-to-compile explicit integrator of the mean-field ODEs, for plotted curves.

``solve`` (diffrax Tsit5 with a PID controller) costs seconds of XLA compilation per closure;
a run's plot needs three closures' curves once, so that compilation was most of the wait
while a run directory is written. This integrates the same system, y = (log T_tr,
rho = T_rot / T_tr) (``_solve._vector_field``), with the classical 4th-order Runge-Kutta
method, a small program that compiles in a fraction of the time.

Step size: in each output interval [t_i, t_{i+1}] the interval is cut into
n = ceil((t_{i+1} - t_i) lambda / STEP_RATE_PRODUCT) equal steps, with lambda a bound on the
system's rates at the interval's start,

    lambda = 2 G sqrt(T_tr) (1 + rho) / q_min + m xi0^2 / T_tr     [1 / time],

(G sqrt(T_tr) the Enskog rate scale, ``rate_prefactor``; the 1/q_min = 1/0.1 margin covers
the rotational rates, which carry 1/q; m xi0^2 / T_tr the driving's rate in log T_tr). With
h lambda <= 0.05 RK4's local error (h lambda)^5 / 120 is ~3e-9 per step: the curves agree
with ``solve`` to ~1e-6 relative (checked in tests/test_meanfield_fixed_step.py). Rates
only fall while a gas cools and rise towards the driven steady state by at most the factor
sqrt(T_eq / T_tr) inside one interval, which the interval's own step count absorbs for the
plot's 400 points.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._validate import check_range
from ._closures import get_closure
from ._params import MeanFieldParams, rate_prefactor
from ._solve import TemperatureCurves, _vector_field

#: h lambda per RK4 step (see the module doc).
STEP_RATE_PRODUCT = 0.05
#: Smallest reduced moment of inertia the rate bound allows for (q = I / (m a^2); discs 1/2).
_Q_MIN = 0.1


def _rate_bound(params, y):
    T_tr = jnp.exp(y[0])
    rho = jnp.abs(y[1])
    return (2.0 * rate_prefactor(params) * jnp.sqrt(T_tr) * (1.0 + rho) / _Q_MIN
            + params.mass * params.driving_amplitude**2 / T_tr)


#: RK4 as four stages of one loop body, so that the closure is traced once, not four times
#: (compilation time is the point of this module): stage s evaluates k_s at y + _NODE[s] h k_{s-1}
#: and adds _WEIGHT[s] k_s to the step's increment.
_NODE = (0.0, 0.5, 0.5, 1.0)
_WEIGHT = (1.0 / 6.0, 1.0 / 3.0, 1.0 / 3.0, 1.0 / 6.0)


def _rk4_steps(y, t0, h, n, args):
    """n classical RK4 steps of size h from (t0, y), one vector-field evaluation per iteration."""
    node = jnp.asarray(_NODE)
    weight = jnp.asarray(_WEIGHT)

    def stage(i, carry):
        y, k, acc = carry
        s = i % 4
        t = t0 + (i // 4) * h + node[s] * h
        k = _vector_field(t, y + node[s] * h * k, args)
        acc = acc + weight[s] * k
        last = s == 3
        return jnp.where(last, y + h * acc, y), jnp.where(last, 0.0, k), jnp.where(last, 0.0, acc)

    zero = jnp.zeros_like(y)
    return jax.lax.fori_loop(0, 4 * n, stage, (y, zero, zero))[0]


def _integrate_fixed(params, closure, ts, T_tr0, T_rot0):
    args = (params, closure)
    y0 = jnp.stack([jnp.log(T_tr0), T_rot0 / T_tr0])
    t_start = jnp.concatenate([jnp.zeros(1), ts[:-1]])

    def interval(carry, bounds):
        y, steps = carry
        a, b = bounds
        n = jnp.maximum(jnp.ceil((b - a) * _rate_bound(params, y) / STEP_RATE_PRODUCT), 1.0).astype(int)
        h = (b - a) / n
        y = _rk4_steps(y, a, h, n, args)
        return (y, steps + n), y

    (_, steps), ys = jax.lax.scan(interval, (y0, jnp.zeros((), int)), (t_start, ts))
    T_tr = jnp.exp(ys[:, 0])
    return TemperatureCurves(ts, T_tr, ys[:, 1] * T_tr, steps)


@eqx.filter_jit
def _integrate_closures(params, closures, ts, T_tr0, T_rot0):
    # one program for all closures: one compilation instead of one per closure (4.2 s against
    # 1.9 + 2.4 + 3.4 s for the three reported closures at load 5 on 2 cores)
    return tuple(_integrate_fixed(params, c, ts, T_tr0, T_rot0) for c in closures)


def solve_fixed_step(params: MeanFieldParams, ts, *, T_tr0=1.0, T_rot0=0.0,
                     closures=("paper",)) -> tuple[TemperatureCurves, ...]:
    """The MF curves at ``ts`` [time] from T_tr0, T_rot0 [energy] at t = 0 for each closure, by fixed-step RK4.

    For plotting: about 1e-6 relative agreement with ``solve`` (module doc). One compiled
    program per tuple of closures and number of sample times, cached for the process (params,
    ts and temperatures are traced). ``closures``: Closures or names. ``ts`` must be
    non-decreasing and >= 0, T_tr0 > 0, T_rot0 >= 0 (``ts`` not checked).
    ``num_steps`` is each curve's total number of RK4 steps.
    """
    check_range("T_tr0", T_tr0, 0.0, np.inf, low_open=True, high_open=True)
    check_range("T_rot0", T_rot0, 0.0, np.inf, high_open=True)
    as_array = lambda x: jnp.asarray(x, dtype=float)  # noqa: E731
    return _integrate_closures(params, tuple(get_closure(c) for c in closures), as_array(ts),
                               as_array(T_tr0), as_array(T_rot0))
