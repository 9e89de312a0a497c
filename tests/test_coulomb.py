"""The ``coulomb`` closure against independent averages of the collision rule.

References:
  * a deterministic quadrature of ``roughgas.collision.collide`` itself over the
    collision-weighted Gaussian ensemble, with the integration domain split where the rule
    switches between sticking and sliding (so Gauss-Legendre converges exponentially);
  * a Monte Carlo of ``collide`` with independent Gaussian v1, v2, w1, w2 and uniform random
    normals, weighted by the collision rate (g . n)^+ (checks the ensemble itself);
  * the limits mu = inf (the ``constant`` closure), mu = 0 (smooth spheres), the paper's
    <r_t> at T_rot = 0, and a numerical root for the steady ratio.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq

import roughgas
from roughgas.collision import CollisionRule, collide, impact_averaged_tangential_restitution
from roughgas.meanfield import CoulombClosure, MeanFieldParams, get_closure, solve, steady_state

Q = 0.4
CL = CoulombClosure()


# ----------------------------------------------------------------------------------------------
# independent quadrature of the collision rule
# ----------------------------------------------------------------------------------------------


def _gl(n, a, b):
    x, w = np.polynomial.legendre.leggauss(n)
    return 0.5 * (b - a) * x + 0.5 * (b + a), 0.5 * (b - a) * w


def quadrature_energy_changes(r_n, rtm, mu, T_tr, T_rot, *, n_theta=24, n_r=48, q=Q, m=1.0, a=0.5):
    """<dE_tr>, <dE_rot> of ``collide`` over the collision-weighted Gaussian ensemble.

    X = g_n / s with density X exp(-X^2/2) (collision weighting), Y = g_ct / S ~ N(0, 1) and
    an independent Z ~ N(0, 1) for the part of g_t not fixed by g_ct (s^2 = 2 T_tr/m,
    S^2 = s^2 + 2 T_rot/(q m)). Polar coordinates (r, theta) of (X, Y), theta in
    (-pi/2, pi/2), split at |tan theta| = (s/S) K / (1 + r_t^m), where r_t^C = r_t^m
    (K = mu (1 + r_n)(1 + 1/q)): there the rule's min() switches branch.
    """
    s2 = 2.0 * T_tr / m
    sr2 = 2.0 * T_rot / (q * m)
    S2 = s2 + sr2
    s, S = math.sqrt(s2), math.sqrt(S2)
    if math.isinf(mu) or rtm == -1.0:
        theta_s = math.pi / 2
    else:
        K = mu * (1.0 + r_n) * (1.0 + 1.0 / q)
        theta_s = math.atan((s / S) * K / (1.0 + rtm))
    # three pieces always (an empty one has zero weight), so every call has the same shapes
    pieces = [(-math.pi / 2, -theta_s), (-theta_s, theta_s), (theta_s, math.pi / 2)]
    th, wth = zip(*[_gl(n_theta, lo, hi) for lo, hi in pieces])
    th, wth = np.concatenate(th), np.concatenate(wth)
    r, wr = _gl(n_r, 0.0, 14.0)
    z, wz = np.polynomial.hermite_e.hermegauss(6)
    wz = wz / math.sqrt(2.0 * math.pi)
    R, TH, Z = np.meshgrid(r, th, z, indexing="ij")
    W = np.einsum("i,j,k->ijk", wr, wth, wz)
    # density of (X, Y) in polar coordinates: X e^{-X^2/2} phi(Y) r = r^2 cos(theta) e^{-r^2/2} / sqrt(2 pi)
    W = W * R**2 * np.cos(TH) * np.exp(-0.5 * R**2) / math.sqrt(2.0 * math.pi)
    X, Y = R * np.cos(TH), R * np.sin(TH)
    g_n = s * X
    g_ct = S * Y
    g_t = (s2 / S) * Y + (s * math.sqrt(sr2) / S) * Z
    u = g_ct - g_t  # a (w1 + w2)
    d_tr, d_rot = _weighted_energy_changes(jnp.array([r_n, rtm, mu, q, m, a]), jnp.asarray(g_n), jnp.asarray(g_t),
                                           jnp.asarray(u), jnp.asarray(W))
    return float(d_tr), float(d_rot), float(np.sum(W))


@jax.jit
def _weighted_energy_changes(prm, g_n, g_t, u, W):
    """sum W dE over the nodes, dE from ``collide`` with normal (1, 0), v1 = g/2, v2 = -g/2,
    w1 = w2 = u / (2a) (dE_tr depends on g only, dE_rot on w1 + w2 only)."""
    r_n, rtm, mu, q, m, a = prm
    rule = CollisionRule(r_n, rtm, mu, q)
    g = jnp.stack([g_n, g_t], axis=-1)
    v1, v2 = 0.5 * g, -0.5 * g
    w1 = w2 = 0.5 * u / a
    normal = jnp.broadcast_to(jnp.array([1.0, 0.0]), v1.shape)
    v1p, v2p, w1p, w2p, _ = collide(rule, v1, v2, w1, w2, normal, radius=a, mass=m)
    I = q * m * a * a
    dE_tr = 0.5 * m * (jnp.sum(v1p**2 + v2p**2, -1) - jnp.sum(v1**2 + v2**2, -1))
    dE_rot = 0.5 * I * (w1p**2 + w2p**2 - w1**2 - w2**2)
    return jnp.sum(W * dE_tr), jnp.sum(W * dE_rot)


GRID = [
    (r_n, rtm, mu, R)
    for r_n in (0.5, 0.95)
    for rtm in (-0.5, 0.4, 1.0)
    for mu in (0.05, 0.5, 2.0)
    for R in (0.0, 0.35, 1.5)
]


@pytest.fixture(scope="module")
def quadrature_grid():
    return {p: quadrature_energy_changes(p[0], p[1], p[2], 1.0, p[3]) for p in GRID}


def test_quadrature_is_converged_and_normalised():
    # The reference itself: total weight 1, and doubling the nodes changes nothing at 1e-12
    # (exponential convergence once the sticking/sliding kink is a node boundary).
    a = quadrature_energy_changes(0.8, 0.4, 0.3, 1.0, 0.6)
    b = quadrature_energy_changes(0.8, 0.4, 0.3, 1.0, 0.6, n_theta=48, n_r=96)
    assert a[2] == pytest.approx(1.0, abs=1e-12)
    assert a[0] == pytest.approx(b[0], abs=1e-12) and a[1] == pytest.approx(b[1], abs=1e-12)


def test_closed_form_equals_quadrature_of_the_collision_rule(quadrature_grid):
    # 54 points of (r_n, mu, r_t^m, T_rot/T_tr). The issue asks rtol 1e-3; the quadrature is
    # converged to ~1e-12, so we ask 1e-9 relative to the energy scale T_tr + T_rot (a plain
    # rtol is meaningless where <dE_rot> crosses zero near the steady ratio).
    for (r_n, rtm, mu, R), (q_tr, q_rot, _) in quadrature_grid.items():
        p = MeanFieldParams(r_n, rtm, mu)
        c_tr, c_rot = CL.energy_changes(p, 1.0, R)
        scale = 1.0 + R
        assert abs(float(c_tr) - q_tr) < 1e-9 * scale, (r_n, rtm, mu, R, float(c_tr), q_tr)
        assert abs(float(c_rot) - q_rot) < 1e-9 * scale, (r_n, rtm, mu, R, float(c_rot), q_rot)


@jax.jit
def _mc_moments(key, r_n, rtm, mu, T_tr, T_rot):
    """Sums over M samples of (weight, weight dE_tr, weight dE_rot) and their squares."""
    m, a, q, M = 1.0, 0.5, Q, 1_000_000
    I = q * m * a * a
    k = jax.random.split(key, 5)
    v1 = jax.random.normal(k[0], (M, 2)) * jnp.sqrt(T_tr / m)
    v2 = jax.random.normal(k[1], (M, 2)) * jnp.sqrt(T_tr / m)
    w1 = jax.random.normal(k[2], (M,)) * jnp.sqrt(T_rot / I)
    w2 = jax.random.normal(k[3], (M,)) * jnp.sqrt(T_rot / I)
    th = jax.random.uniform(k[4], (M,)) * 2.0 * jnp.pi
    n = jnp.stack([jnp.cos(th), jnp.sin(th)], -1)
    wgt = jnp.maximum(jnp.sum((v1 - v2) * n, -1), 0.0)  # collision rate ~ (g . n)^+
    v1p, v2p, w1p, w2p, _ = collide(CollisionRule(r_n, rtm, mu, q), v1, v2, w1, w2, n, radius=a, mass=m)
    d_tr = 0.5 * m * (jnp.sum(v1p**2 + v2p**2, -1) - jnp.sum(v1**2 + v2**2, -1))
    d_rot = 0.5 * I * (w1p**2 + w2p**2 - w1**2 - w2**2)
    return jnp.stack([jnp.sum(wgt), jnp.sum(wgt * d_tr), jnp.sum(wgt * d_rot)])


@pytest.mark.parametrize("r_n, rtm, mu, R", [(0.95, 0.4, 0.5, 0.35), (0.7, 1.0, 0.2, 1.0)])
def test_closed_form_equals_monte_carlo_of_the_collision_rule(r_n, rtm, mu, R):
    # 3 x 10^6 collisions from independent Gaussian v1, v2, w1, w2 and uniform normals weighted
    # by (g.n)^+: this checks the ensemble the quadrature assumes (collision weighting, the
    # variances of g and a (w1 + w2)), which the quadrature cannot check itself. The error of
    # each ratio estimate comes from the spread over the 3 batches (~1e-3 of the energy scale
    # at this size; 10^8 samples would be needed for 1e-4, which is the quadrature's job); we
    # accept 5 standard errors and require that this resolves 5e-3 of the energy scale.
    est = []
    for i in range(3):
        s = np.asarray(_mc_moments(jax.random.key(100 + i), r_n, rtm, mu, 1.0, R))
        est.append(s[1:] / s[0])
    est = np.array(est)
    mean, se = est.mean(0), est.std(0, ddof=1) / math.sqrt(len(est))
    c = np.array([float(x) for x in CL.energy_changes(MeanFieldParams(r_n, rtm, mu), 1.0, R)])
    scale = 1.0 + R
    assert np.all(5 * se < 5e-3 * scale), se
    assert np.all(np.abs(mean - c) < 5 * se + 1e-4 * scale), (mean, c, se)


# ----------------------------------------------------------------------------------------------
# limits and the steady state
# ----------------------------------------------------------------------------------------------


@pytest.mark.parametrize("rtm", [-1.0, -0.5, 0.0, 0.4, 1.0])
@pytest.mark.parametrize("R", [0.0, 0.4, 2.0])
def test_mu_inf_is_the_constant_closure(rtm, R):
    const = get_closure("constant")
    for mu in (math.inf, 1e12):
        p = MeanFieldParams(0.9, rtm, mu)
        a = CL.energy_changes(p, 1.3, 1.3 * R)
        b = const.energy_changes(p, 1.3, 1.3 * R)
        # mu = inf exactly; 1e12: p = 1 - O(mu^-2), far below 1e-12
        assert float(a[0]) == pytest.approx(float(b[0]), rel=1e-12, abs=1e-14)
        assert float(a[1]) == pytest.approx(float(b[1]), rel=1e-12, abs=1e-14)
        assert float(CL.steady_ratio(p)) == pytest.approx(float(const.steady_ratio(p)), rel=1e-12, abs=1e-14)
        assert float(CL.effective_tangential_restitution(p)) == pytest.approx(rtm, abs=1e-12)
        assert float(CL.mean_tangential_restitution(p, 1.0, R)) == pytest.approx(rtm, abs=1e-7)


@pytest.mark.parametrize("rtm", [-0.5, 0.4, 1.0])
def test_mu_zero_is_smooth(rtm):
    # smooth spheres: spins untouched, <dE_tr> = -(1 - r_n^2) T_tr; mu -> 0 is continuous.
    for mu, tol in ((0.0, 1e-15), (1e-10, 1e-8)):  # deviations are linear in mu (p ~ mu)
        p = MeanFieldParams(0.8, rtm, mu)
        d_tr, d_rot = CL.energy_changes(p, 2.0, 0.7)
        assert float(d_tr) == pytest.approx(-(1 - 0.8**2) * 2.0, abs=tol)
        assert abs(float(d_rot)) < tol
        assert float(CL.steady_ratio(p)) == pytest.approx(0.0, abs=tol)
        assert float(CL.effective_tangential_restitution(p)) == pytest.approx(-1.0, abs=tol)


def test_degree_one_homogeneity():
    p = MeanFieldParams(0.9, 0.4, 0.3)
    a = np.array(CL.energy_changes(p, 1.0, 0.5))
    b = np.array(CL.energy_changes(p, 3.7, 3.7 * 0.5))
    np.testing.assert_allclose(b, 3.7 * a, rtol=1e-13)


@pytest.mark.parametrize("r_n, rtm, mu", [(0.95, 0.4, 0.5), (0.5, 1.0, 0.1), (0.9, -0.5, 0.05), (0.7, 0.9, 3.0)])
def test_steady_ratio_is_the_root_of_rotational_energy_change(r_n, rtm, mu):
    p = MeanFieldParams(r_n, rtm, mu)
    root = brentq(lambda R: float(CL.energy_changes(p, 1.0, R)[1]), 0.0, 10.0, xtol=1e-14)
    assert float(CL.steady_ratio(p)) == pytest.approx(root, rel=1e-10)
    ss = steady_state(p, "coulomb")
    assert float(ss.R) == pytest.approx(root, rel=1e-10)
    # the constant closure at the effective r_t has the same R (its definition)
    eff = float(CL.effective_tangential_restitution(p))
    const = steady_state(MeanFieldParams(r_n, eff, math.inf), "constant")
    assert float(const.R) == pytest.approx(root, rel=1e-10)


def test_mean_tangential_restitution_is_the_papers_at_zero_spin():
    # the paper's check value <r_t> = 0.3634 at r_n = 0.95, mu = 0.5, r_t^m = 0.4 is the plain
    # collision average of r_t when the spins are ignored (T_rot = 0)
    p = MeanFieldParams(0.95, 0.4, 0.5)
    assert float(CL.mean_tangential_restitution(p, 1.0, 0.0)) == pytest.approx(
        float(impact_averaged_tangential_restitution(p.collision_rule)), rel=1e-12)
    assert float(CL.mean_tangential_restitution(p, 1.0, 0.0)) == pytest.approx(0.3634, abs=5e-5)
    # spin makes more collisions slide: the average drops at the steady ratio
    assert float(CL.mean_tangential_restitution(p)) < 0.3634 - 0.02


def test_sticking_probability_is_the_fraction_of_sticking_collisions():
    # fraction of collision weight inside the sticking cone, from the quadrature's pieces
    r_n, rtm, mu, R = 0.95, 0.4, 0.5, 0.35
    s, S = math.sqrt(2.0), math.sqrt(2.0 + 2.0 * R / Q)
    theta_s = math.atan((s / S) * mu * (1 + r_n) * (1 + 1 / Q) / (1 + rtm))
    # angle density of (X, Y) is cos(theta)/2 on (-pi/2, pi/2): sticking weight = sin(theta_s)
    th, w = _gl(200, -theta_s, theta_s)
    frac = float(np.sum(w * 0.5 * np.cos(th)))
    assert float(CL.sticking_probability(MeanFieldParams(r_n, rtm, mu), 1.0, R)) == pytest.approx(frac, rel=1e-12)


def _objective(x):
    r_n, rtm, mu, T_rot = x[0], x[1], x[2], x[3]
    p = MeanFieldParams(r_n, rtm, mu)
    d_tr, d_rot = CL.energy_changes(p, 1.0, T_rot)
    R = CL.steady_ratio(p)
    gamma = -0.25 * CL.energy_changes(p, 1.0, R)[0]
    return d_tr + 2 * d_rot + gamma + R + CL.mean_tangential_restitution(p, 1.0, T_rot) + CL.effective_tangential_restitution(p)


_grad_objective = jax.jit(jax.grad(_objective))


def test_gradients_finite_everywhere():
    # every corner: mu in {0, 0.3, inf}, r_t^m in {-1, 0.4}, T_rot in {0, 0.5}
    for mu in (0.0, 0.3, math.inf):
        for rtm in (-1.0, 0.4):
            for T_rot in (0.0, 0.5):
                g = np.asarray(_grad_objective(jnp.array([0.9, rtm, mu, T_rot])))
                assert np.all(np.isfinite(g)), (mu, rtm, T_rot, g)


@jax.jit
def _steady(x):
    ss = steady_state(MeanFieldParams(0.95, x[1], x[0]), "coulomb")
    return jnp.stack([ss.T_tr_eq, ss.R])


def test_gradient_of_steady_state_matches_finite_differences():
    x = jnp.array([0.5, 0.4])  # (mu, r_t^m)
    J = np.asarray(jax.jit(jax.jacfwd(_steady))(x))
    h = 1e-6
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        fd = (np.asarray(_steady(x + e)) - np.asarray(_steady(x - e))) / (2 * h)
        # central differences at h = 1e-6: truncation ~ h^2 f''' ~ 1e-12, round-off ~ 1e-16/h
        np.testing.assert_allclose(J[:, j], fd, rtol=1e-7, atol=1e-9)


def test_solver_relaxes_to_the_coulomb_steady_state():
    p = MeanFieldParams(0.95, 0.4, 0.5)
    ss = steady_state(p, "coulomb")
    curves = solve(p, jnp.array([0.0, 60.0]), closure="coulomb")
    assert float(curves.T_tr[-1]) == pytest.approx(float(ss.T_tr_eq), rel=1e-7)
    assert float(curves.T_rot[-1]) == pytest.approx(float(ss.T_rot_eq), rel=1e-7)


def test_registered_for_cli(capsys):
    from roughgas.cli import main

    assert main(["theory", "--closure", "coulomb", "--json"]) == 0
    import json

    out = json.loads(capsys.readouterr().out)
    assert out["closure"] == "coulomb"
    assert out["R"] == pytest.approx(float(CL.steady_ratio(MeanFieldParams(0.95, 0.4, 0.5))), rel=1e-12)
