r"""Right-hand side, closed-form steady state and linearisation of the mean-field ODEs.

    dT_tr/dt  = (nu/2) <dE_tr> + m xi0^2  = G [-A T_tr^{3/2} + B T_tr^{1/2} T_rot] + m xi0^2
    dT_rot/dt = nu <dE_rot>               = 2 G [B T_tr^{3/2} - C T_tr^{1/2} T_rot]

Steady state (energy changes are homogeneous of degree 1 in T, so R is T-independent):

    R = T_rot/T_tr = root of <dE_rot>(1, R)  (= B/C = q(1+r_t)/(1+2q-r_t) for constant r_t)
    gamma = -<dE_tr>(1, R) / 4               (= A - B R)
    T_tr^eq = (m xi0^2 / (G gamma))^{2/3} = m (xi0^2 / (4 sqrt(pi) sigma n chi gamma))^{2/3}
    omega = nu(T_tr^eq),  t_c = 1 / (3 gamma omega)   (the paper's single relaxation rate)

The exact linearisation about the steady state is the 2x2 Jacobian; its eigenvalues are real
and negative (its off-diagonal entries have the same sign), giving a fast and a slow rate;
the paper's 3 gamma omega approximates the slow one.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ._closures import Closure, get_closure
from ._format import values_repr
from ._params import MeanFieldParams, collision_frequency, pair_correlation, rate_prefactor


def temperature_rates(params: MeanFieldParams, T_tr, T_rot, closure: Closure | str = "paper"):
    """(dT_tr/dt, dT_rot/dt) [energy / time] at the given temperatures."""
    closure = get_closure(closure)
    dE_tr, dE_rot = closure.energy_changes(params, T_tr, T_rot)
    nu = collision_frequency(params, T_tr)
    return 0.5 * nu * dE_tr + params.mass * params.driving_amplitude**2, nu * dE_rot


class SteadyState(eqx.Module):
    """The mean-field steady state and its relaxation (units in each field's doc).

    Attributes:
        r_t_eff: effective tangential restitution used by the closure (dimensionless).
        R: T_rot^eq / T_tr^eq.
        gamma: the dissipation coefficient A - B R (dimensionless).
        T_tr_eq, T_rot_eq: steady temperatures [energy]; inf if gamma = 0 with driving,
            0 without driving (see ``steady_state``).
        chi: pair correlation at contact.
        omega: Enskog collision frequency at T_tr^eq [1/time].
        t_c: the paper's relaxation time 1 / (3 gamma omega) [time].
        paper_rate: 3 gamma omega [1/time].
        slow_rate, fast_rate: minus the eigenvalues of the exact linearisation [1/time].
    """

    r_t_eff: jnp.ndarray
    R: jnp.ndarray
    gamma: jnp.ndarray
    T_tr_eq: jnp.ndarray
    T_rot_eq: jnp.ndarray
    chi: jnp.ndarray
    omega: jnp.ndarray
    t_c: jnp.ndarray
    paper_rate: jnp.ndarray
    slow_rate: jnp.ndarray
    fast_rate: jnp.ndarray

    def __repr__(self) -> str:
        return values_repr(self)

    def as_dict(self) -> dict:
        """Plain-float dictionary (for JSON); requires unbatched, concrete values."""
        return {k: float(v) for k, v in vars(self).items()}


def dissipation_coefficient(params: MeanFieldParams, R, closure: Closure):
    """gamma = -<dE_tr>(T_tr = 1, T_rot = R) / 4 (dimensionless)."""
    dE_tr, _ = closure.energy_changes(params, 1.0, R)
    return -0.25 * dE_tr


@eqx.filter_jit
def steady_state(params: MeanFieldParams, closure: Closure | str = "paper") -> SteadyState:
    """Closed-form steady state, relaxation time and linearised rates of the MF theory.

    Compiled once per closure and parameter shapes (``eqx.filter_jit``; a closure name is a
    static argument), so repeated calls do not re-dispatch its many small operations.

    Batched parameters (fields with leading axes, broadcast against each other as numpy
    does) give a SteadyState whose fields have the broadcast shape: the scalar computation
    is vmapped over the flattened batch (the Jacobian of the linearisation is per set).

    The rates are homogeneous of degree 3/2 in the temperatures, so the Jacobian at
    (T_tr^eq, R T_tr^eq) is sqrt(T_tr^eq) times the Jacobian at (1, R): the rates are
    computed that way, which stays finite in the limits below. Degenerate cases (no NaN):

    * free cooling (xi0 = 0): T_tr^eq = T_rot^eq = 0 (the state the gas cools towards),
      omega = 0, all rates 0 and t_c = inf; with gamma = 0 as well (elastic and smooth or
      perfectly rough, every temperature is stationary) the same zeros are returned.
    * driving without dissipation (xi0 > 0, gamma = 0: r_n = 1 with r_t = +-1): no steady
      state, the gas heats without bound: T_tr^eq = T_rot^eq = omega = inf, t_c = inf,
      paper_rate = slow_rate = 0, fast_rate = inf where a second mode relaxes (else 0).
    """
    closure = get_closure(closure)
    return _over_batch(lambda p: _scalar_steady_state(p, closure), params)


def _over_batch(scalar_fn, params: MeanFieldParams, *temperatures):
    """``scalar_fn(params, *temperatures)`` for one set, applied over the broadcast batch of
    the parameter fields and the temperatures (numpy broadcasting): the flattened batch is
    vmapped and each output gets the batch shape in front of its per-set shape."""
    leaves = list(jax.tree_util.tree_leaves(params)) + [jnp.asarray(T, float) for T in temperatures]
    shape = jnp.broadcast_shapes(*(jnp.shape(x) for x in leaves))
    if shape == ():
        return scalar_fn(params, *temperatures)
    flat = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, shape).reshape(-1), params)
    temps = [jnp.broadcast_to(jnp.asarray(T, float), shape).reshape(-1) for T in temperatures]
    out = jax.vmap(scalar_fn)(flat, *temps)
    return jax.tree_util.tree_map(lambda x: x.reshape(shape + x.shape[1:]), out)


def _scalar_steady_state(params: MeanFieldParams, closure: Closure) -> SteadyState:
    """``steady_state`` for one parameter set (every field a scalar)."""
    R = closure.steady_ratio(params)
    gamma = dissipation_coefficient(params, R, closure)
    G = rate_prefactor(params)
    m = params.mass
    xi0 = params.driving_amplitude
    driven = xi0 > 0
    dissipative = gamma > 0
    finite = driven & dissipative
    # T_tr^eq = (m / (G gamma))^{2/3} |xi0|^{4/3}: written with |xi0|^{4/3} so that the
    # gradient at xi0 = 0 is the true 0 (not inf * 0); guarded where gamma <= 0.
    gamma_safe = jnp.where(dissipative, gamma, 1.0)
    T_tr = jnp.where(
        finite,
        (m / (G * gamma_safe)) ** (2.0 / 3.0) * jnp.abs(xi0) ** (4.0 / 3.0),
        jnp.where(driven, jnp.inf, 0.0),
    )
    T_rot = jnp.where(jnp.isfinite(T_tr), R * jnp.where(jnp.isfinite(T_tr), T_tr, 0.0), jnp.inf)
    omega = collision_frequency(params, T_tr)
    # 3 gamma omega = (3/2) G gamma sqrt(T_tr^eq) = (3/2) (G gamma)^{2/3} (m xi0^2)^{1/3}.
    paper_rate = jnp.where(
        finite, 1.5 * (G * gamma_safe) ** (2.0 / 3.0) * m ** (1.0 / 3.0) * jnp.abs(xi0) ** (2.0 / 3.0), 0.0
    )
    t_c = jnp.where(paper_rate > 0, 1.0 / jnp.where(paper_rate > 0, paper_rate, 1.0), jnp.inf)
    slow1, fast1 = linearised_rates(params, 1.0, R, closure)  # rates at T_tr = 1 (scale sqrt(T))
    sqrt_T = jnp.sqrt(jnp.where(finite, T_tr, 0.0))
    slow = jnp.where(finite, sqrt_T * slow1, 0.0)
    fast = jnp.where(finite, sqrt_T * fast1, jnp.where(driven & (fast1 > 0), jnp.inf, 0.0))
    return SteadyState(
        r_t_eff=closure.effective_tangential_restitution(params, 1.0, R),
        R=R,
        gamma=gamma,
        T_tr_eq=T_tr,
        T_rot_eq=T_rot,
        chi=pair_correlation(params.area_fraction),
        omega=omega,
        t_c=t_c,
        paper_rate=paper_rate,
        slow_rate=slow,
        fast_rate=fast,
    )


def jacobian(params: MeanFieldParams, T_tr, T_rot, closure: Closure | str = "paper"):
    """2x2 Jacobian d(dT/dt)/dT at (T_tr > 0, T_rot) [1/time], rows (tr, rot).

    Batched parameters or temperatures (broadcast as numpy does) give shape batch + (2, 2).
    """
    closure = get_closure(closure)
    return _over_batch(lambda p, a, b: _scalar_jacobian(p, a, b, closure), params, T_tr, T_rot)


def _scalar_jacobian(params: MeanFieldParams, T_tr, T_rot, closure: Closure):
    def f(y):
        return jnp.stack(temperature_rates(params, y[0], y[1], closure))

    return jax.jacfwd(f)(jnp.stack([jnp.asarray(T_tr, float), jnp.asarray(T_rot, float)]))


def linearised_rates(params: MeanFieldParams, T_tr, T_rot, closure: Closure | str = "paper"):
    """(slow, fast) relaxation rates, minus the eigenvalues of the Jacobian [1/time].

    Batched parameters or temperatures give two arrays of the broadcast batch shape.
    """
    J = jacobian(params, T_tr, T_rot, closure)
    return _rates_from_jacobian(J)


def _rates_from_jacobian(J):
    J = jnp.moveaxis(J, (-2, -1), (0, 1))  # rows and columns first: works for any batch shape
    tr = J[0, 0] + J[1, 1]
    det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
    disc = jnp.sqrt(jnp.maximum((J[0, 0] - J[1, 1]) ** 2 + 4.0 * J[0, 1] * J[1, 0], 0.0))
    lam_big = 0.5 * (tr + disc)  # closer to zero: the slow mode
    # det / lam_big for the other root avoids cancellation when the rates differ a lot.
    lam_small = jnp.where(lam_big != 0, det / jnp.where(lam_big != 0, lam_big, 1.0), 0.5 * (tr - disc))
    return 0.0 - lam_big, 0.0 - lam_small  # 0.0 - x: a zero rate prints as 0, not -0


def printed_gamma(r_n, r_t):
    """The paper's printed gamma, (1 - r_n^2)/4 + (1+r_t)(6-r_t)/49 - 5 (1+r_t)^3 / (49 (9 - 5 r_t)).

    This is the 3D expression A_3D - B_3D R (q = 2/5); it is *not* the steady state of the
    paper's own 2D equations. Offered for comparison only.
    """
    return (1.0 - r_n**2) / 4.0 + (1.0 + r_t) * (6.0 - r_t) / 49.0 - 5.0 * (1.0 + r_t) ** 3 / (49.0 * (9.0 - 5.0 * r_t))


def two_dimensional_gamma(r_n, r_t):
    """gamma = A - B R of the 2D equations at q = 2/5 in the paper's printed style:
    (1 - r_n^2)/4 + (1+r_t)(6-r_t)/98 - 5 (1+r_t)^3 / (98 (9 - 5 r_t))."""
    return (1.0 - r_n**2) / 4.0 + (1.0 + r_t) * (6.0 - r_t) / 98.0 - 5.0 * (1.0 + r_t) ** 3 / (98.0 * (9.0 - 5.0 * r_t))
