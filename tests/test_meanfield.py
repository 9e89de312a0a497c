"""Tests of roughgas.meanfield: closures, steady state, linearisation and the diffrax solve.

References are independent of the code under test: closed forms re-derived here from the
equations of docs/physics.md#mean-field-equations (written out in this file, not imported), a Monte Carlo average of
the collision rule, exact solutions of special cases (Haff's law, elastic limits, smooth
spheres), scipy-free scaling symmetries and central finite differences.

Compile budget: every solve in this file uses the same static configuration (closure,
RTOL/ATOL, max_steps, NT sample times) so the solver compiles once per closure; the gradient,
the vmapped solve and the failure cases compile once more each.
"""

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import roughgas  # noqa: F401  (float64)
from roughgas import ParameterError
from roughgas import meanfield as mf
from roughgas.collision import CollisionRule, collide

#: Tight solver tolerances for all solves here (on log T_tr and T_rot/T_tr).
RTOL, ATOL = 1e-12, 1e-14
#: Number of output times of every solve (same shapes -> one compilation).
NT = 64
Q = 0.4


# ---------------------------------------------------------------- independent formulas
def chi_vl(phi):
    return (1 - 7 * phi / 16) / (1 - phi) ** 2


def prefactor_G(phi, sigma=1.0, m=1.0):
    n = 4 * phi / (math.pi * sigma**2)
    return 4 * sigma * n * chi_vl(phi) * math.sqrt(math.pi / m)


def abc(r_n, r_t, q=Q):
    eta = q * (1 + r_t) / (2 * (1 + q))
    return (1 - r_n**2) / 4 + eta * (1 - eta) / 2, eta**2 / (2 * q), eta / (2 * q) * (1 - eta / q)


def mean_rt(r_n, mu, rtm, q=Q):
    if mu == math.inf:
        return rtm
    if mu == 0:
        return -1.0
    k = mu * (1 + r_n) * (1 + 1 / q)
    return -1 + k * math.asinh((1 + rtm) / k)


def T_eq_closed_form(r_n, r_t, phi, xi0, sigma=1.0, m=1.0, q=Q):
    A, B, C = abc(r_n, r_t, q)
    R = q * (1 + r_t) / (1 + 2 * q - r_t)
    gamma = A - B * R
    n = 4 * phi / (math.pi * sigma**2)
    return m * (xi0**2 / (4 * math.sqrt(math.pi) * sigma * n * chi_vl(phi) * gamma)) ** (2 / 3), R, gamma


def params(r_n=0.95, rtm=0.4, mu=0.5, phi=0.34, xi0=1.0, **kw):
    return mf.MeanFieldParams(r_n, rtm, mu, phi, xi0, **kw)


_STEADY = {}


def steady(p, closure="paper"):
    """mf.steady_state compiled once per closure (eager dispatch of its ~100 small ops,
    with the Jacobian, costs more than the compilation)."""
    if closure not in _STEADY:
        _STEADY[closure] = jax.jit(lambda p: mf.steady_state(p, closure))
    return _STEADY[closure](p)


def run(p, ts, T0=1.0, Trot0=0.0, closure="paper"):
    """The one solve configuration of this file; returns numpy arrays (T_tr, T_rot)."""
    ts = np.asarray(ts, float)
    assert ts.shape == (NT,)
    c = mf.solve(p, ts, T_tr0=T0, T_rot0=Trot0, closure=closure, rtol=RTOL, atol=ATOL)
    return np.asarray(c.T_tr), np.asarray(c.T_rot)


# ---------------------------------------------------------------- kinetic quantities
def test_density_pair_correlation_and_collision_frequency():
    p = params()
    # docs/physics.md#collision-rates: n = 0.4329, chi = 1.9542, nu(T = 1) = 2.999 at phi = 0.34
    # (sigma = m = 1), quoted to 4 digits, so half a unit of the last digit.
    assert float(p.number_density) == pytest.approx(0.4329, abs=5e-5)
    assert float(mf.pair_correlation(0.34)) == pytest.approx(1.9542, abs=5e-5)
    assert float(mf.collision_frequency(p, 1.0)) == pytest.approx(2.999, abs=5e-4)
    # and the formulas themselves (round-off), with other units
    p2 = params(phi=0.2, diameter=2.0, mass=3.0)
    nu = 2 * (4 * 0.2 / (math.pi * 4)) * 2 * chi_vl(0.2) * math.sqrt(math.pi * 1.7 / 3)
    assert float(mf.collision_frequency(p2, 1.7)) == pytest.approx(nu, rel=1e-14)
    assert float(mf.rate_prefactor(p2)) == pytest.approx(prefactor_G(0.2, 2.0, 3.0), rel=1e-14)


@pytest.mark.parametrize("closure", ["constant", "paper"])
def test_rate_equations_match_the_paper_form(closure):
    """dT_tr/dt = G[-A T^{3/2} + B T^{1/2} T_rot] + m xi0^2, dT_rot/dt = 2G[B T^{3/2} - C T^{1/2} T_rot]."""
    r_n, rtm, mu, phi, xi0, m = 0.8, 0.3, 0.4, 0.25, 1.3, 2.0
    p = params(r_n, rtm, mu, phi, xi0, mass=m)
    r_t = rtm if closure == "constant" else mean_rt(r_n, mu, rtm)
    A, B, C = abc(r_n, r_t)
    G = prefactor_G(phi, 1.0, m)
    for T, Tr in [(1.0, 0.0), (0.3, 0.7), (5.0, 2.0)]:
        f_tr, f_rot = mf.temperature_rates(p, T, Tr, closure)
        assert float(f_tr) == pytest.approx(G * (-A * T**1.5 + B * T**0.5 * Tr) + m * xi0**2, rel=1e-13)
        assert float(f_rot) == pytest.approx(2 * G * (B * T**1.5 - C * T**0.5 * Tr), rel=1e-13)


# ---------------------------------------------------------------- Monte Carlo of the rule
@functools.partial(jax.jit, static_argnames="n_samples")
def _mc_energy_changes(key, rule, T_tr, T_rot, m, a, n_samples):
    """Per-collision energy changes of the pair, averaged over collision-weighted Gaussian
    velocities and Gaussian spins at (T_tr, T_rot), with the package's collision rule.

    Velocities per component ~ N(0, T_tr/m), so g = v1 - v2 ~ N(0, 2T_tr/m) and the centre
    of mass V ~ N(0, T_tr/(2m)), independent. Collisions are weighted by the flux g_n > 0,
    so g_n is Rayleigh with scale sqrt(2 T_tr/m); g_t stays Gaussian. Spins ~ N(0, T_rot/I).
    """
    k = jax.random.split(key, 6)
    s = jnp.sqrt(2 * T_tr / m)
    g_n = s * jnp.sqrt(-2 * jnp.log(jax.random.uniform(k[0], (n_samples,), minval=1e-300)))
    g_t = s * jax.random.normal(k[1], (n_samples,))
    ang = jax.random.uniform(k[2], (n_samples,), maxval=2 * jnp.pi)
    n = jnp.stack([jnp.cos(ang), jnp.sin(ang)], -1)
    t = jnp.stack([-n[:, 1], n[:, 0]], -1)
    V = jnp.sqrt(T_tr / (2 * m)) * jax.random.normal(k[3], (n_samples, 2))
    g = g_n[:, None] * n + g_t[:, None] * t
    v1, v2 = V + g / 2, V - g / 2
    inertia = rule.inertia_factor * m * a**2
    w1, w2 = jnp.sqrt(T_rot / inertia) * jax.random.normal(k[4], (2, n_samples))
    v1p, v2p, w1p, w2p, _ = collide(rule, v1, v2, w1, w2, n, radius=a, mass=m)
    dE_tr = 0.5 * m * (jnp.sum(v1p**2 + v2p**2, -1) - jnp.sum(v1**2 + v2**2, -1))
    dE_rot = 0.5 * inertia * (w1p**2 + w2p**2 - w1**2 - w2**2)
    return [(jnp.mean(x), jnp.std(x) / jnp.sqrt(n_samples)) for x in (dE_tr, dE_rot)]


@pytest.mark.parametrize(
    "r_n,rtm,T_tr,T_rot,q,m,a",
    [
        (0.95, 0.4, 1.0, 0.38, 0.4, 1.0, 0.5),
        (0.5, -0.6, 2.0, 0.1, 0.4, 1.0, 0.5),
        (0.8, 0.9, 0.5, 1.5, 0.4, 1.0, 0.5),
        (0.7, 0.0, 1.5, 0.8, 0.5, 2.0, 0.3),  # other q, mass and radius
        (1.0, 1.0, 1.0, 1.0, 0.4, 1.0, 0.5),  # elastic, perfectly rough, equipartition: 0 and 0
    ],
)
def test_monte_carlo_energy_changes_match_constant_closure(r_n, rtm, T_tr, T_rot, q, m, a):
    n_samples = 400_000
    rule = CollisionRule(r_n, rtm, np.inf, q)
    out = _mc_energy_changes(jax.random.PRNGKey(7), rule, T_tr, T_rot, m, a, n_samples=n_samples)
    (mc_tr, se_tr), (mc_rot, se_rot) = ((float(x), float(e)) for x, e in out)
    p = mf.MeanFieldParams(r_n, rtm, np.inf, mass=m, diameter=2 * a, inertia_factor=q)
    dE_tr, dE_rot = (float(x) for x in mf.ConstantRestitution().energy_changes(p, T_tr, T_rot))
    # 4 standard errors of the MC mean (seeded; a 4-sigma deviation has probability 6e-5
    # per comparison), plus 1e-12 for the exactly-zero elastic case.
    assert abs(mc_tr - dE_tr) < 4 * se_tr + 1e-12, (mc_tr, se_tr, dE_tr)
    assert abs(mc_rot - dE_rot) < 4 * se_rot + 1e-12, (mc_rot, se_rot, dE_rot)
    # the test has power: the MC error is far below the energy scale
    assert se_tr < 5e-3 * T_tr and se_rot < 5e-3 * T_tr


# ---------------------------------------------------------------- steady state
@pytest.mark.parametrize("r_n", [0.0, 0.5, 0.95, 1.0])
@pytest.mark.parametrize("r_t", [-0.8, 0.0, 0.4, 1.0])
def test_steady_state_closed_form(r_n, r_t):
    p = params(r_n, r_t, math.inf, phi=0.3, xi0=0.7)
    ss = steady(p, "constant")
    T, R, gamma = T_eq_closed_form(r_n, r_t, 0.3, 0.7)
    assert float(ss.R) == pytest.approx(R, rel=1e-13)
    assert float(ss.R) == pytest.approx(2 * (1 + r_t) / (9 - 5 * r_t), rel=1e-13)  # q = 2/5
    if gamma > 1e-12:
        assert float(ss.gamma) == pytest.approx(gamma, rel=1e-12)
        # the 2D gamma in the paper's printed style (docs/physics.md#the-2d-gamma)
        g2 = (1 - r_n**2) / 4 + (1 + r_t) * (6 - r_t) / 98 - 5 * (1 + r_t) ** 3 / (98 * (9 - 5 * r_t))
        assert float(ss.gamma) == pytest.approx(g2, rel=1e-12)
        assert float(mf.two_dimensional_gamma(r_n, r_t)) == pytest.approx(g2, rel=1e-13)
        assert float(ss.T_tr_eq) == pytest.approx(T, rel=1e-12)
        assert float(ss.T_rot_eq) == pytest.approx(R * T, rel=1e-12)
        omega = 2 * (4 * 0.3 / math.pi) * chi_vl(0.3) * math.sqrt(math.pi * T)
        assert float(ss.omega) == pytest.approx(omega, rel=1e-12)
        assert float(ss.t_c) == pytest.approx(1 / (3 * gamma * omega), rel=1e-11)
    else:  # r_n = 1 with r_t = +-1: nothing dissipates, no steady state under driving
        assert float(ss.T_tr_eq) == math.inf and float(ss.t_c) == math.inf


def test_paper_closure_steady_state_uses_mean_rt():
    ss = steady(params(), "paper")
    rt = mean_rt(0.95, 0.5, 0.4)
    T, R, gamma = T_eq_closed_form(0.95, rt, 0.34, 1.0)
    assert float(ss.r_t_eff) == pytest.approx(rt, rel=1e-14)
    assert float(ss.R) == pytest.approx(R, rel=1e-13)
    assert float(ss.T_tr_eq) == pytest.approx(T, rel=1e-12)


def test_printed_gamma_is_not_the_steady_state_of_the_papers_equations():
    r_n, r_t = 0.95, 0.4
    printed = (1 - r_n**2) / 4 + (1 + r_t) * (6 - r_t) / 49 - 5 * (1 + r_t) ** 3 / (49 * (9 - 5 * r_t))
    assert float(mf.printed_gamma(r_n, r_t)) == pytest.approx(printed, rel=1e-14)
    ss = steady(params(r_n, r_t, math.inf), "constant")
    A, B, C = abc(r_n, r_t)
    assert float(ss.gamma) == pytest.approx(A - B * B / C, rel=1e-12)
    # The printed form is the 3D expression A_3D - B_3D R (A_3D = (1-r_n^2)/4 + eta(1-eta),
    # B_3D = eta^2/q, same R): a derivation, checked to round-off.
    eta = Q * (1 + r_t) / (2 * (1 + Q))
    assert printed == pytest.approx((1 - r_n**2) / 4 + eta * (1 - eta) - eta**2 / Q * float(ss.R), rel=1e-13)
    # docs/physics.md#the-2d-gamma / README: 1.71 and 1.43 (three digits quoted: half a unit of the last)
    assert printed / float(ss.gamma) == pytest.approx(1.71, abs=5e-3)
    assert (printed / float(ss.gamma)) ** (2 / 3) == pytest.approx(1.43, abs=5e-3)
    # The printed gamma's "steady state" does not make dT_tr/dt vanish; the 2D one does.
    G = prefactor_G(0.34)
    p = params(r_n, r_t, math.inf)  # xi0 = 1, m = 1: the drive m xi0^2 is 1
    for g, zero in ((printed, False), (float(ss.gamma), True)):
        T = (1.0 / (G * g)) ** (2 / 3)
        f_tr, f_rot = (float(x) for x in mf.temperature_rates(p, T, float(ss.R) * T, "constant"))
        assert abs(f_rot) < 1e-13  # R is right in both
        if zero:
            assert abs(f_tr) < 1e-13
        else:
            assert f_tr > 0.3  # far from stationary: the gas still gains > 30% of the drive


@pytest.mark.parametrize("r_n", [0.0, 1.0])
@pytest.mark.parametrize("rtm", [-1.0, 0.4, 1.0])
@pytest.mark.parametrize("mu", [0.0, 0.5, math.inf])
@pytest.mark.parametrize("xi0", [0.0, 1.0])
def test_steady_state_never_nan(r_n, rtm, mu, xi0):
    ss = steady(params(r_n, rtm, mu, xi0=xi0), "paper")
    for k, v in ss.as_dict().items():
        assert not math.isnan(v), k
    if xi0 == 0:
        assert ss.T_tr_eq == 0 and ss.t_c == math.inf


# ---------------------------------------------------------------- long-time solutions
STEADY_SETS = [
    # r_n, r_t^m, mu, phi, xi0, extra fields
    (0.95, 0.4, 0.5, 0.34, 1.0, {}),  # the paper's point
    (0.7, -0.5, 0.2, 0.1, 2.0, {}),
    (0.99, 0.9, math.inf, 0.6, 0.3, {}),
    (0.0, 1.0, 1.0, 0.34, 1.0, {}),  # r_n = 0
    (0.8, 1.0, math.inf, 0.34, 1.0, {}),  # r_t^m = 1: equipartition R = 1
    (0.9, 0.2, 0.3, 0.2, 0.5, dict(diameter=2.0, mass=3.0, inertia_factor=0.5)),
]


@pytest.mark.parametrize("r_n,rtm,mu,phi,xi0,extra", STEADY_SETS)
def test_long_time_solution_reaches_closed_form_steady_state(r_n, rtm, mu, phi, xi0, extra):
    p = params(r_n, rtm, mu, phi, xi0, **extra)
    ss = steady(p, "paper")
    # Independent closed form
    q = extra.get("inertia_factor", Q)
    T, R, _ = T_eq_closed_form(r_n, mean_rt(r_n, mu, rtm, q), phi, xi0, extra.get("diameter", 1.0), extra.get("mass", 1.0), q)
    assert float(ss.T_tr_eq) == pytest.approx(T, rel=1e-12)
    ts = np.linspace(0.0, 60.0 / float(ss.slow_rate), NT)
    T_tr, T_rot = run(p, ts)
    # After 60 slow relaxation times the transient is e^-60; the Runge-Kutta map has the
    # ODE's fixed point exactly (f = 0 there), so what remains is round-off: rtol 1e-8
    # (the tolerance) is met by a wide margin (measured ~1e-13).
    assert T_tr[-1] == pytest.approx(T, rel=1e-8)
    assert T_rot[-1] == pytest.approx(R * T, rel=1e-8)
    if rtm == 1.0 and mu == math.inf:
        assert T_rot[-1] / T_tr[-1] == pytest.approx(1.0, rel=1e-8)


DECAY_SETS = [s[:5] for s in STEADY_SETS if s[0] in (0.95, 0.99, 0.0, 0.8)]


@pytest.mark.parametrize("r_n,rtm,mu,phi,xi0", DECAY_SETS)
def test_late_time_decay_rate_is_the_slow_eigenvalue(r_n, rtm, mu, phi, xi0, record_property):
    p = params(r_n, rtm, mu, phi, xi0)
    ss = steady(p, "paper")
    slow, fast = float(ss.slow_rate), float(ss.fast_rate)
    # Independent linearisation: the 2x2 Jacobian of the rate equations written out here.
    A, B, C = abc(r_n, mean_rt(r_n, mu, rtm))
    G, T, Tr = prefactor_G(phi), float(ss.T_tr_eq), float(ss.T_rot_eq)
    J = np.array(
        [
            [G * (-1.5 * A * T**0.5 + 0.5 * B * Tr / T**0.5), G * B * T**0.5],
            [2 * G * (1.5 * B * T**0.5 - 0.5 * C * Tr / T**0.5), -2 * G * C * T**0.5],
        ]
    )
    assert sorted(-np.linalg.eigvals(J).real) == pytest.approx([slow, fast], rel=1e-10)
    # These sets have fast/slow >= 2.5, so in the window t in [10, 13]/slow the fast mode's
    # share is below e^{-15} while T_tr - T_eq is still 1e-5..1e-6 of T_eq: nonlinear
    # corrections to the decay rate are O(1e-5) and the solver error (rtol 1e-12 on a
    # deviation >= 1e-7) is below 1e-5, so the fitted rate is good to ~1e-5 (rtol 1e-4).
    assert fast / slow >= 2.5
    ts = np.linspace(10.0 / slow, 13.0 / slow, NT)
    T_tr, _ = run(p, ts)
    rate = -np.polyfit(ts, np.log(np.abs(T_tr - T)), 1)[0]
    assert rate == pytest.approx(slow, rel=1e-4)
    # Reported beside it: the paper's single rate 3 gamma omega, an approximation of the slow
    # rate (it assumes dT_rot = R dT_tr); 13% off at the paper's point.
    paper = float(ss.paper_rate)
    record_property("slow_rate", slow)
    record_property("paper_rate_3_gamma_omega", paper)
    print(f"decay rate {rate:.6g}, slow eigen-rate {slow:.6g}, fast {fast:.6g}, paper 3 gamma omega {paper:.6g}")
    assert paper == pytest.approx(3 * float(ss.gamma) * float(ss.omega), rel=1e-12)
    if (r_n, rtm, mu) == (0.95, 0.4, 0.5):
        assert paper / slow == pytest.approx(1.131, abs=1e-3)


def test_haff_free_cooling():
    """xi0 = 0: T_rot/T_tr tends to the homogeneous-cooling root rho_h of
    2(B - C rho) + rho(A - B rho) = 0 (d(T_rot/T_tr)/dt = 0, derived from the rate equations;
    not the driven R = B/C), and T_tr -> 4 / (G gamma_h t)^2 with gamma_h = A - B rho_h."""
    p = params(xi0=0.0)
    ts = np.geomspace(1e-2, 1e7, NT)
    T_tr, T_rot = run(p, ts)
    A, B, C = abc(0.95, mean_rt(0.95, 0.5, 0.4))
    rho_h = (-(2 * C - A) + math.sqrt((2 * C - A) ** 2 + 8 * B**2)) / (2 * B)
    assert rho_h != pytest.approx(float(steady(p).R), rel=0.1)  # a different constant
    # rho relaxes exponentially in the number of collisions ~ ln t: converged to round-off
    np.testing.assert_allclose(T_rot[-10:] / T_tr[-10:], rho_h, rtol=1e-10)
    late = ts > 1e5
    # Local exponent d ln T / d ln t = -2 (1 - c/(k t) + ...) with c/(k t) ~ 1/(t sqrt(T0) G gamma_h / 2)
    # < 2e-5 for t > 1e5 (measured 2e-5 at t = 1e5, 1e-6 at 1e7).
    exponent = np.diff(np.log(T_tr[late])) / np.diff(np.log(ts[late]))
    np.testing.assert_allclose(exponent, -2.0, rtol=3e-5)
    G = prefactor_G(0.34)
    assert T_tr[-1] * ts[-1] ** 2 == pytest.approx(4 / (G * (A - B * rho_h)) ** 2, rel=1e-5)


@pytest.mark.parametrize("T0", [1e-6, 1e6])
def test_free_cooling_from_extreme_temperatures_obeys_scaling(T0):
    """Without driving the equations are invariant under T -> s T, t -> t / sqrt(s): the curve
    from T_tr(0) = T0 is T0 F(t sqrt(T0)) with F the curve from T_tr(0) = 1. The solver works
    in log T_tr, so 12 decades apart it should agree to ~1e-10 (rtol 1e-8 allowed)."""
    p = params(xi0=0.0)
    ts = np.geomspace(1e-2, 1e6, NT)
    F_tr, F_rot = run(p, ts)
    T_tr, T_rot = run(p, ts / math.sqrt(T0), T0=T0)
    assert np.all(np.isfinite(T_tr)) and np.all(T_tr > 0) and np.all(np.diff(T_tr) < 0)
    np.testing.assert_allclose(T_tr / T0, F_tr, rtol=1e-8)
    np.testing.assert_allclose(T_rot / T0, F_rot, rtol=1e-8)


# ---------------------------------------------------------------- hard cases
def test_rotation_builds_up_from_zero():
    """T_rot(0) = 0: dT_rot/dt(0) = 2 G B T0^{3/2}, so T_rot(t) = 2 G B t (1 + O(t)) for T0 = 1."""
    p = params()
    ts = np.geomspace(1e-9, 1e-6, NT)
    _, T_rot = run(p, ts)
    A, B, C = abc(0.95, mean_rt(0.95, 0.5, 0.4))
    # O(t) correction at t = 1e-6 is ~1e-5 relative (rates ~ 10/time); rtol 1e-4.
    np.testing.assert_allclose(T_rot / ts, 2 * prefactor_G(0.34) * B, rtol=1e-4)


@pytest.mark.parametrize("closure,rtm,mu", [("paper", -1.0, 0.5), ("constant", -1.0, 0.5), ("paper", 0.4, 0.0)])
def test_smooth_spheres_keep_their_spins(closure, rtm, mu):
    """r_t^m = -1 (or mu = 0 in the paper closure): rotation decouples. T_rot stays exactly 0
    from 0, and stays at T_rot(0) otherwise; T_tr cools by Haff's law of smooth discs,
    T_tr = T0 / (1 + G A sqrt(T0) t / 2)^2 with A = (1 - r_n^2)/4 (exact solution)."""
    ts = np.linspace(0, 20, NT)
    T_tr, T_rot = run(params(0.9, rtm, mu), ts, closure=closure)
    assert np.all(T_rot == 0.0)
    T_tr, T_rot = run(params(0.9, rtm, mu, xi0=0.0), ts, T0=2.0, Trot0=0.3, closure=closure)
    # The solver carries log T_tr and rho = T_rot/T_tr; their conserved product is kept to
    # the solver tolerance (1e-12), not to round-off.
    np.testing.assert_allclose(T_rot, 0.3, rtol=1e-11)
    G, A = prefactor_G(0.34), (1 - 0.9**2) / 4
    # global error of a tight (1e-12) adaptive solve over ~20 collision times: 1e-9 allowed
    np.testing.assert_allclose(T_tr, 2.0 / (1 + G * A * math.sqrt(2.0) * ts / 2) ** 2, rtol=1e-9)


def test_elastic_limits():
    ts = np.linspace(0, 10, NT)
    # r_n = 1, smooth, no driving: nothing changes
    T_tr, T_rot = run(params(1.0, -1.0, xi0=0.0), ts, T0=1.3, Trot0=0.2)
    np.testing.assert_allclose(T_tr, 1.3, rtol=1e-13)
    np.testing.assert_allclose(T_rot, 0.2, rtol=1e-13)
    # r_n = 1, smooth, driven: no dissipation, T_tr = T0 + m xi0^2 t exactly
    p = params(1.0, -1.0, xi0=0.8, mass=2.0)
    T_tr, _ = run(p, ts, T0=1.3)
    np.testing.assert_allclose(T_tr, 1.3 + 2.0 * 0.64 * ts, rtol=1e-11)
    ss = steady(p)
    assert float(ss.T_tr_eq) == math.inf and float(ss.t_c) == math.inf and float(ss.paper_rate) == 0.0
    # r_n = 1, perfectly rough (r_t = 1), no driving: the energy per particle
    # T_tr + T_rot/2 is conserved and relaxes to equipartition T_tr = T_rot = 2/3 (from 1, 0).
    # (the approach to equipartition has rate ~1.6 here: t = 30 leaves e^-48)
    T_tr, T_rot = run(params(1.0, 1.0, math.inf, xi0=0.0), 3 * ts, T0=1.0, Trot0=0.0)
    np.testing.assert_allclose(T_tr + T_rot / 2, 1.0, rtol=1e-11)
    assert T_tr[-1] == pytest.approx(2 / 3, rel=1e-9) and T_rot[-1] == pytest.approx(2 / 3, rel=1e-9)


def test_infinite_friction_equals_constant_closure():
    ts = np.linspace(0, 8, NT)
    p = params(0.9, 0.3, math.inf)
    a = run(p, ts, closure="paper")
    b = run(p, ts, closure="constant")
    # the same equations: <r_t>(mu = inf) is exactly r_t^m, so identical up to round-off
    np.testing.assert_allclose(a, b, rtol=1e-13)
    assert steady(p, "paper").as_dict() == pytest.approx(steady(p, "constant").as_dict(), rel=1e-14)


def test_zero_friction_paper_closure_is_smooth():
    ss0 = steady(params(0.9, 0.4, 0.0), "paper")
    ss1 = steady(params(0.9, -1.0, math.inf), "constant")
    assert ss0.as_dict() == pytest.approx(ss1.as_dict(), rel=1e-13, abs=1e-15)


# ---------------------------------------------------------------- failures never return NaN
def test_failed_solve_raises_with_solver_message():
    with pytest.raises(Exception, match="maximum number of solver steps"):
        mf.solve(params(), np.linspace(0, 10, NT), max_steps=4)


class _BrokenClosure(mf.ConstantRestitution):
    """A closure whose rates turn NaN below T_tr = 0.9: the solve must raise, not return NaN."""

    name = "broken-for-test"

    def energy_changes(self, params, T_tr, T_rot):
        dE_tr, dE_rot = super().energy_changes(params, T_tr, T_rot)
        return jnp.where(T_tr > 0.9, dE_tr, jnp.nan), dE_rot


def test_nan_rates_raise_instead_of_returning_nan():
    # xi0 = 0 cools the gas below 0.9 within t ~ 0.1
    with pytest.raises(Exception, match="maximum number of solver steps|non-finite"):
        mf.solve(params(xi0=0.0), np.linspace(0, 10, NT), closure=_BrokenClosure(), max_steps=4096)


# ---------------------------------------------------------------- gradients
FIELDS = ["normal_restitution", "max_tangential_restitution", "friction", "driving_amplitude",
          "area_fraction", "diameter", "mass", "inertia_factor"]


def _central_difference(f, p, name, h):
    plus = dataclasses.replace(p, **{name: getattr(p, name) + h})
    minus = dataclasses.replace(p, **{name: getattr(p, name) - h})
    return (float(f(plus)) - float(f(minus))) / (2 * h)


def test_gradient_of_steady_temperature_matches_finite_differences():
    p = params(0.9, 0.3, 0.6, 0.3, 1.2)
    f = lambda p: steady(p, "paper").T_tr_eq  # noqa: E731
    g = jax.jit(jax.grad(f))(p)
    for name in FIELDS:
        # h = 1e-5: truncation h^2 f''' ~ 1e-10, round-off 1e-16/h ~ 1e-11, both << 1e-5
        fd = _central_difference(f, p, name, 1e-5)
        assert float(getattr(g, name)) == pytest.approx(fd, rel=1e-5), name


@pytest.fixture(scope="module")
def grad_T_at_t1():
    """jax.grad (reverse mode through the diffrax solve) of T_tr(t = 1) from T_tr(0) = 1."""
    ts = np.linspace(0.0, 1.0, NT)

    def f(p):
        return mf.solve(p, ts, closure="paper", rtol=RTOL, atol=ATOL).T_tr[-1]

    return f, jax.jit(jax.grad(f))


@pytest.mark.parametrize("base", [dict(), dict(r_n=0.6, rtm=-0.3, mu=0.15, phi=0.5, xi0=0.5)], ids=["paper-point", "other"])
def test_gradient_through_solve_matches_finite_differences(grad_T_at_t1, base):
    f, grad = grad_T_at_t1
    p = params(**base)
    g = grad(p)
    for name in FIELDS:
        # h = 1e-4: truncation ~1e-8 relative; the adaptive solve's step pattern can change
        # with the parameter, a jump of ~rtol = 1e-12 that FD turns into 1e-12/1e-4 = 1e-8.
        fd = _central_difference(f, p, name, 1e-4)
        assert float(getattr(g, name)) == pytest.approx(fd, rel=1e-5, abs=1e-9), name
    # every physical parameter moves T_tr(1) here (the test is not vacuous)
    assert all(abs(float(getattr(g, n))) > 1e-4 for n in FIELDS)


def test_gradient_at_infinite_friction_is_finite(grad_T_at_t1):
    _, grad = grad_T_at_t1
    g = grad(params(mu=math.inf))
    for name in FIELDS:
        assert math.isfinite(float(getattr(g, name))), name
    assert float(g.friction) == 0.0


# ---------------------------------------------------------------- vmap
def test_vmap_over_1000_parameter_sets_equals_loop():
    rng = np.random.default_rng(99)
    n = 1000
    batch = mf.MeanFieldParams(
        normal_restitution=rng.uniform(0.3, 1.0, n),
        max_tangential_restitution=rng.uniform(-1.0, 1.0, n),
        friction=np.where(rng.uniform(size=n) < 0.1, np.inf, rng.uniform(0.01, 2.0, n)),
        area_fraction=rng.uniform(0.05, 0.7, n),
        driving_amplitude=rng.uniform(0.0, 2.0, n),
    )  # diameter, mass, q stay scalar defaults: broadcast() gives them the batch axis
    T0 = rng.uniform(0.1, 10.0, n)
    ts = np.linspace(0.0, 5.0, NT)

    @jax.jit
    @jax.vmap
    def batched(p, T0):
        c = mf.solve(p, ts, T_tr0=T0, closure="paper", rtol=RTOL, atol=ATOL)
        return c.T_tr, c.T_rot

    T_tr, T_rot = (np.asarray(x) for x in batched(batch.broadcast(), T0))
    assert T_tr.shape == (n, NT) and np.all(np.isfinite(T_tr)) and np.all(np.isfinite(T_rot))
    # Loop over every 4th set with the scalar solve (250 solves, ~1 s). Each batch element
    # keeps its own step sizes in the vmapped loop, so the arithmetic is the same up to
    # round-off differences between batched and scalar kernels (measured ~1e-15); a
    # step-size accept/reject decision can amplify those to the solver tolerance (1e-12),
    # hence rtol 1e-10.
    for i in range(0, n, 4):
        p_i = jax.tree_util.tree_map(lambda x: x[i] if jnp.ndim(x) else x, batch)
        a, b = run(p_i, ts, T0=T0[i])
        np.testing.assert_allclose(T_tr[i], a, rtol=1e-10)
        np.testing.assert_allclose(T_rot[i], b, rtol=1e-10, atol=1e-300)
    # solve_batch (stiffness-sorted vmapped chunks; 1000 = 7 x 128 + 104 exercises the
    # padding): the same solves in another order, so equal to the vmap up to round-off.
    sb = mf.solve_batch(batch, ts, T_tr0=T0, closure="paper", rtol=RTOL, atol=ATOL, chunk_size=128)
    assert sb.T_tr.shape == (n, NT) and sb.num_steps.shape == (n,)
    np.testing.assert_allclose(np.asarray(sb.T_tr), T_tr, rtol=1e-10)
    np.testing.assert_allclose(np.asarray(sb.T_rot), T_rot, rtol=1e-10, atol=1e-300)
    # steady states: vmap against loop, all 1000
    ss = jax.vmap(lambda p: steady(p, "paper"))(batch.broadcast())
    ref = np.array([float(steady(jax.tree_util.tree_map(lambda x: x[i] if jnp.ndim(x) else x, batch)).T_tr_eq)
                    for i in range(0, n, 4)])
    np.testing.assert_allclose(np.asarray(ss.T_tr_eq)[::4], ref, rtol=1e-13)


@pytest.mark.parametrize("closure", ["constant", "paper", "coulomb"])
def test_steady_state_of_batched_params_equals_per_element_calls(closure):
    # Leaves with different leading shapes broadcast as numpy does: r_n (3, 1) against
    # r_t^m (4,) gives a (3, 4) grid; xi0 = 0 in one row exercises the free-cooling zeros.
    r_n = np.array([[0.5], [0.95], [0.8]])
    rtm = np.array([-1.0, 0.0, 0.4, 1.0])
    xi0 = np.array([[1.0], [0.0], [2.0]])
    batch = mf.MeanFieldParams(r_n, rtm, 0.5, 0.34, xi0)
    ss = mf.steady_state(batch, closure)
    assert ss.T_tr_eq.shape == (3, 4)
    for i in range(3):
        for j in range(4):
            one = steady(mf.MeanFieldParams(r_n[i, 0], rtm[j], 0.5, 0.34, xi0[i, 0]), closure)  # compiled once
            for name in ("R", "gamma", "T_tr_eq", "T_rot_eq", "t_c", "slow_rate", "fast_rate"):
                # the same scalar arithmetic vmapped: equal up to round-off of batched kernels
                np.testing.assert_allclose(getattr(ss, name)[i, j], getattr(one, name), rtol=1e-12, atol=1e-300,
                                           err_msg=f"{name} at ({i}, {j})")
    if closure == "constant":
        # and against the closed form written out in this file (mu plays no role)
        for j in range(4):
            T_eq, R, _ = T_eq_closed_form(0.5, rtm[j], 0.34, 1.0)
            np.testing.assert_allclose(float(ss.T_tr_eq[0, j]), T_eq, rtol=1e-12)


def test_repr_shows_values():
    p = params(r_n=0.95, rtm=0.4, mu=0.5)
    text = repr(p)
    assert "weak_f64" not in text and "normal_restitution=0.95" in text and "friction=0.5" in text
    ss = steady(p)
    text = repr(ss)
    assert "weak_f64" not in text and "f64[" not in text
    assert f"T_tr_eq={float(ss.T_tr_eq)!r}" in text  # the shortest round-trip repr
    batched = repr(mf.MeanFieldParams(np.array([0.9, 0.95]), 0.4))
    assert "normal_restitution=[0.9 , 0.95]" in batched or "normal_restitution=[0.9, 0.95]" in batched
    # inside jit the fields are tracers: the repr must still work (equinox's form)
    seen = []
    jax.jit(lambda q: seen.append(repr(q)) or q.normal_restitution)(p)
    assert "normal_restitution=" in seen[0]


# ---------------------------------------------------------------- compilation
def test_second_solve_with_new_values_does_not_recompile():
    compiles = []

    def listener(event, duration, **kwargs):
        if event == "/jax/core/compile/backend_compile_duration":
            compiles.append(duration)

    ts = np.linspace(0.0, 3.0, NT)
    run(params(), ts)  # warm (compiled by earlier tests, or here)
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        jax.jit(lambda x: x * 3.0 + 1.0)(1.0)  # the listener sees compilations
        assert len(compiles) == 1
        run(params(0.8, -0.2, 2.0, 0.5, 0.3, mass=2.0), ts * 1.7, T0=3.0, Trot0=0.4)
        run(params(0.6, 0.9, math.inf, 0.1, 2.0), ts * 0.3, T0=0.2)
        assert len(compiles) == 1
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kwargs,name",
    [
        (dict(r_n=1.01), "normal_restitution"),
        (dict(r_n=-0.1), "normal_restitution"),
        (dict(r_n=math.nan), "normal_restitution"),
        (dict(rtm=-1.5), "max_tangential_restitution"),
        (dict(rtm=math.inf), "max_tangential_restitution"),
        (dict(mu=-0.1), "friction"),
        (dict(mu=math.nan), "friction"),
        (dict(phi=0.0), "area_fraction"),
        (dict(phi=0.95), "area_fraction"),
        (dict(phi=math.nan), "area_fraction"),
        (dict(xi0=-1.0), "driving_amplitude"),
        (dict(xi0=math.inf), "driving_amplitude"),
        (dict(diameter=0.0), "diameter"),
        (dict(mass=-1.0), "mass"),
        (dict(inertia_factor=0.0), "inertia_factor"),
    ],
)
def test_bad_parameters_name_the_parameter_and_range(kwargs, name):
    with pytest.raises(ParameterError, match=name) as info:
        params(**kwargs)
    assert "allowed range" in str(info.value)


def test_solve_batch_bad_input():
    batch = mf.MeanFieldParams(np.full(4, 0.9), 0.3)
    with pytest.raises(ParameterError, match="ts must have shape"):
        mf.solve_batch(batch, np.zeros((3, NT)))
    with pytest.raises(ParameterError, match="one batch axis"):
        mf.solve_batch(params(), np.linspace(0, 1, NT))
    with pytest.raises(ParameterError, match="chunk_size"):
        mf.solve_batch(batch, np.linspace(0, 1, NT), chunk_size=0)
    with pytest.raises(ParameterError, match="T_tr0"):
        mf.solve_batch(batch, np.linspace(0, 1, NT), T_tr0=np.array([1.0, 1.0, -1.0, 1.0]))


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(T0=0.0), "T_tr0"),
        (dict(T0=math.nan), "T_tr0"),
        (dict(Trot0=-1.0), "T_rot0"),
        (dict(ts=[1.0, 0.5]), "ts"),
        (dict(ts=[-1.0, 1.0]), "ts"),
        (dict(ts=[]), "ts"),
        (dict(closure="nope"), "closure"),
    ],
)
def test_bad_solve_arguments(kwargs, match):
    ts = kwargs.pop("ts", np.linspace(0, 1, NT))
    with pytest.raises(ParameterError, match=match):
        mf.solve(params(), ts, T_tr0=kwargs.get("T0", 1.0), T_rot0=kwargs.get("Trot0", 0.0),
                 closure=kwargs.get("closure", "paper"))
