r"""The ``coulomb`` closure: Gaussian collision averages with the per-collision Coulomb r_t.

The paper replaces r_t by one average <r_t> and then uses the constant-r_t rates. Here the
energy changes themselves are averaged, with r_t = min(r_t^C(g_n, g_ct), r_t^m) evaluated in
every collision, over collision-weighted Gaussian velocities and Gaussian spins at the current
(T_tr, T_rot). The average has a closed form (derivation below; checked against a Monte Carlo
of ``roughgas.collision.collide`` in tests/test_coulomb.py).

Distributions (2D, pair of particles at temperatures T_tr, T_rot; s^2 = 2 T_tr / m):

    g_n  > 0, density  (g_n / s^2) exp(-g_n^2 / 2 s^2)       (collision rate weights by g_n)
    g_t  = g . t ~ N(0, s^2),     u = a (w1 + w2) ~ N(0, 2 T_rot / (q m)),   g_ct = g_t + u
    S^2 = <g_ct^2> = 2 T_eff / m,  T_eff = T_tr + T_rot / q.

Per collision, with eta = q (1 + r_t) / (2 (1 + q)) the tangential coupling:

    dE_tr  = -(m/4)(1 - r_n^2) g_n^2 - m eta g_ct g_t + m eta^2 g_ct^2
    dE_rot = -m eta g_ct u + (m / q) eta^2 g_ct^2

Coulomb branch: eta = min(eta_m, eta_C), eta_m = q (1 + r_t^m) / (2 (1 + q)) and
eta_C = mu (1 + r_n) g_n / (2 |g_ct|) (i.e. |J_t| = mu |J_n|). The pair sticks (eta = eta_m)
inside the cone |g_ct| / S < tan(theta_s) * g_n / s with

    tan(theta_s) = b / eta_m,    b = (mu (1 + r_n) / 2) sqrt(T_tr / T_eff).

Because eta depends on (g_n, g_ct) only, E[g_t | g_ct] = (s^2/S^2) g_ct and
E[u | g_ct] = (1 - s^2/S^2) g_ct reduce everything to <eta g_ct^2> and <eta^2 g_ct^2>. In polar
coordinates of (g_n / s, g_ct / S) the angle has density cos(theta) on (0, pi/2) and the radial
integrals factor out, giving, with the sticking probability p = sin(theta_s):

    <eta g_ct^2>   = S^2 eta_m p
    <eta^2 g_ct^2> = S^2 eta_m^2 2 p^2 / (1 + p)

so that

    <dE_tr>  = -(1 - r_n^2) T_tr - 2 eta_m p T_tr + 4 eta_m^2 p^2 / (1 + p) T_eff
    <dE_rot> = (2 eta_m p / q) [ 2 eta_m p / (1 + p) T_eff - T_rot ]

    p = b / sqrt(eta_m^2 + b^2) = probability that a collision sticks (r_t = r_t^m).

mu = inf gives p = 1 and the constant-r_t rates (``ConstantRestitution``); mu = 0 gives p = 0
and smooth spheres (<dE_rot> = 0, <dE_tr> = -(1 - r_n^2) T_tr). Unlike the paper's closure the
rates depend on (mu, r_t^m) and on T_rot / T_tr separately: spin adds to the slip velocity, so
more collisions slide when the gas rotates.

Steady ratio. <dE_rot>(1, R) = 0 gives eta* := R / (1 + R/q) = 2 eta_m p / (1 + p), with p
evaluated at R; eliminating R leaves a quadratic in p whose positive root is

    p* = 2 / ( k + sqrt( (2 eta_m / B0)^2 + (2 - k)^2 ) ),   k = 2 eta_m / q,  B0 = mu (1 + r_n)/2,
    R  = q eta* / (q - eta*).

Implied tangential restitutions (dimensionless), all functions of (T_tr, T_rot):

    ``effective_tangential_restitution``: the r_t of a constant-r_t closure with the same
        steady ratio, r_t = -1 + (1 + r_t^m) 2 p / (1 + p) (its eta is 2 eta_m p/(1+p); at the
        coulomb steady state the constant closure with this r_t has exactly the same R, and
        <dE_rot> of both vanish at the same T_rot / T_tr).
    ``mean_tangential_restitution``: the plain collision average <r_t> over the same Gaussian
        ensemble, -1 + (1 + r_t^m) asinh(c) / c with c = eta_m / b. At T_rot = 0 this is
        exactly the paper's impact-parameter average (the impact parameter of a
        collision-weighted Gaussian pair is uniform); spin acts as a friction reduced by
        sqrt(1 + T_rot / (q T_tr)).
    ``impulse_weighted_tangential_restitution``: <r_t g_ct^2> / <g_ct^2> = -1 + (1 + r_t^m) p.

All formulas are written so that values and jax.grad are finite for mu = 0, mu = inf,
r_t^m = -1, T_rot = 0 (see ``_sticking_probability``).
"""

from __future__ import annotations

import jax.numpy as jnp

from ._closures import Closure, register_closure
from ._params import MeanFieldParams


def _stick_coupling(params: MeanFieldParams):
    """eta_m = q (1 + r_t^m) / (2 (1 + q)) (dimensionless)."""
    q = params.inertia_factor
    return q * (1.0 + params.max_tangential_restitution) / (2.0 * (1.0 + q))


def _sticking_probability(eta_m, mu, slide_scale):
    """p = b / sqrt(eta_m^2 + b^2), b = mu * slide_scale (slide_scale >= 0, mu in [0, inf]).

    Two algebraically equal branches keep every gradient finite: for b <= eta_m the direct
    form (finite at mu = 0), for b > eta_m p = 1 / sqrt(1 + t^2) with t = eta_m / b computed
    through 1/mu (finite at mu = inf, where t = 0 and p = 1). eta_m = b = 0 gives p = 0.
    """
    finite = jnp.isfinite(mu)
    mu_f = jnp.where(finite, mu, 0.0)
    b_f = mu_f * slide_scale
    use_inverse = ~finite | (b_f > eta_m)
    # direct branch (only selected when b <= eta_m and mu finite)
    d2 = eta_m**2 + b_f**2
    ok = d2 > 0
    p_direct = jnp.where(ok, b_f / jnp.sqrt(jnp.where(ok, d2, 1.0)), 0.0)
    # inverse branch (only selected when b > eta_m >= 0, so b > 0, or mu = inf)
    inv_mu = jnp.where(finite & (mu > 0), 1.0 / jnp.where(finite & (mu > 0), mu, 1.0), 0.0)
    scale_ok = slide_scale > 0
    t = jnp.where(scale_ok, eta_m * inv_mu / jnp.where(scale_ok, slide_scale, 1.0), 0.0)
    p_inverse = 1.0 / jnp.sqrt(1.0 + t**2)
    return jnp.where(use_inverse, p_inverse, p_direct)


class CoulombClosure(Closure):
    """Gaussian closure with Coulomb friction resolved collision by collision (see module doc)."""

    name = "coulomb"

    @staticmethod
    def _temperatures(params, T_tr, T_rot):
        T_tr = jnp.asarray(T_tr, dtype=float)
        T_rot = jnp.asarray(T_rot, dtype=float)
        T_eff = T_tr + T_rot / params.inertia_factor
        ok = T_eff > 0
        # sqrt(T_tr / T_eff) in [0, 1]; T_tr = T_rot = 0 (no motion) is taken as 1.
        ratio = jnp.where(ok, T_tr / jnp.where(ok, T_eff, 1.0), 1.0)
        ratio_ok = ratio > 0
        root = jnp.where(ratio_ok, jnp.sqrt(jnp.where(ratio_ok, ratio, 1.0)), 0.0)
        return T_tr, T_rot, T_eff, root

    def sticking_probability(self, params: MeanFieldParams, T_tr=1.0, T_rot=0.0):
        """Fraction of collisions with r_t = r_t^m (they stick), p = sin(theta_s) (dimensionless)."""
        _, _, _, root = self._temperatures(params, T_tr, T_rot)
        slide_scale = 0.5 * (1.0 + params.normal_restitution) * root
        return _sticking_probability(_stick_coupling(params), params.friction, slide_scale)

    def energy_changes(self, params: MeanFieldParams, T_tr, T_rot):
        """(<dE_tr>, <dE_rot>) per collision [energy] (module doc), degree 1 in (T_tr, T_rot)."""
        T_tr, T_rot, T_eff, _ = self._temperatures(params, T_tr, T_rot)
        q = params.inertia_factor
        eta_m = _stick_coupling(params)
        p = self.sticking_probability(params, T_tr, T_rot)
        eta_star = 2.0 * eta_m * p / (1.0 + p)
        dE_tr = -(1.0 - params.normal_restitution**2) * T_tr - 2.0 * eta_m * p * T_tr + 2.0 * eta_m * p * eta_star * T_eff
        dE_rot = (2.0 * eta_m * p / q) * (eta_star * T_eff - T_rot)
        return dE_tr, dE_rot

    def steady_coupling(self, params: MeanFieldParams):
        """eta* = R / (1 + R/q) = 2 eta_m p* / (1 + p*) at the steady state (dimensionless)."""
        q = params.inertia_factor
        eta_m = _stick_coupling(params)
        k = 2.0 * eta_m / q
        mu = params.friction
        # (2 eta_m / B0) = 4 eta_m / (mu (1 + r_n)), through 1/mu so that mu = inf gives 0.
        finite_pos = jnp.isfinite(mu) & (mu > 0)
        inv_mu = jnp.where(finite_pos, 1.0 / jnp.where(finite_pos, mu, 1.0), 0.0)
        x = 4.0 * eta_m * inv_mu / (1.0 + params.normal_restitution)
        p_pos = 2.0 / (k + jnp.sqrt(x**2 + (2.0 - k) ** 2))
        # mu = 0: nothing sticks (p* = 0). (2 - k > 0 since k <= 2/(1+q) < 2.)
        p = jnp.where(mu > 0, p_pos, 0.0)
        return 2.0 * eta_m * p / (1.0 + p)

    def steady_ratio(self, params: MeanFieldParams):
        """Steady R = T_rot / T_tr = q eta* / (q - eta*), the root of <dE_rot>(1, R) = 0."""
        q = params.inertia_factor
        eta = self.steady_coupling(params)
        return q * eta / (q - eta)

    def effective_tangential_restitution(self, params: MeanFieldParams, T_tr=1.0, T_rot=None):
        """r_t of the constant closure with the same steady ratio: -1 + (1 + r_t^m) 2p/(1+p).

        ``T_rot=None`` means the coulomb steady state T_rot = R T_tr.
        """
        p = self._p_at(params, T_tr, T_rot)
        return -1.0 + (1.0 + params.max_tangential_restitution) * 2.0 * p / (1.0 + p)

    def impulse_weighted_tangential_restitution(self, params: MeanFieldParams, T_tr=1.0, T_rot=None):
        """<r_t g_ct^2> / <g_ct^2> = -1 + (1 + r_t^m) p (dimensionless)."""
        p = self._p_at(params, T_tr, T_rot)
        return -1.0 + (1.0 + params.max_tangential_restitution) * p

    def mean_tangential_restitution(self, params: MeanFieldParams, T_tr=1.0, T_rot=None):
        """Plain collision average <r_t> = -1 + (1 + r_t^m) asinh(c)/c, c = eta_m / b.

        Equals the paper's <r_t> (``ImpactAveragedRestitution``) at T_rot = 0.
        """
        p = self._p_at(params, T_tr, T_rot)
        # c = eta_m / b = cot(theta_s) = sqrt(1 - p^2) / p; asinh(c)/c = p asinh(c) / sqrt(1-p^2).
        one_m = jnp.clip(1.0 - p**2, 0.0, 1.0)
        small = one_m < 1e-8  # p -> 1 (mu -> inf): asinh(c)/c = 1 - c^2/6
        p_pos = p > 0
        c = jnp.where(small | ~p_pos, 1.0, jnp.sqrt(jnp.where(small, 1.0, one_m)) / jnp.where(p_pos, p, 1.0))
        ratio = jnp.where(small, 1.0 - one_m / 6.0, jnp.arcsinh(c) / c)
        return jnp.where(p_pos, -1.0 + (1.0 + params.max_tangential_restitution) * ratio, -1.0)

    def _p_at(self, params, T_tr, T_rot):
        if T_rot is None:
            T_rot = self.steady_ratio(params) * T_tr
        return self.sticking_probability(params, T_tr, T_rot)


register_closure("coulomb", CoulombClosure)

__all__ = ["CoulombClosure"]
