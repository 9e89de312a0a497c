"""Tests of roughgas.collision: the three-parameter hard-sphere rule and the paper's <r_t>.

Every reference here is computed in the test from the rule's definition (docs/physics.md#collision-rule), not by
the functions under test: g_n' and g_ct' are measured from the returned velocities and spins,
momentum and angular momentum are summed by hand, <r_t> is integrated with scipy.quad.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import integrate

import roughgas  # noqa: F401  (float64)
from roughgas import ParameterError
from roughgas.collision import (
    CollisionRule,
    collide,
    impact_averaged_tangential_restitution,
    tangential_restitution,
)

#: Round-off tolerance for quantities of order 1-10 built from ~20 float64 operations:
#: 1e-12 is ~5000 ulp at 1 -- far above accumulated round-off, far below any modelling error.
ROUND_OFF = 1e-12

#: collide compiled once per input shape (eager dispatch would compile every primitive).
_collide = jax.jit(collide)


def _tangent(n):
    return np.stack([-n[..., 1], n[..., 0]], axis=-1)


@pytest.fixture(scope="module")
def random_collisions():
    """20 000 random collisions: random rules (mu finite, 0 and inf mixed), velocities,
    spins, normals, radius 0.7, mass 1.3, q 0.5 (not the defaults, to exercise the units)."""
    rng = np.random.default_rng(20261214)
    n = 20_000
    r_n = rng.uniform(0.0, 1.0, n)
    rtm = rng.uniform(-1.0, 1.0, n)
    mu = rng.exponential(0.5, n)
    mu[::7] = np.inf
    mu[3::7] = 0.0
    r_n[::11] = 1.0
    rtm[5::13] = 1.0
    rtm[6::13] = -1.0
    q, a, m = 0.5, 0.7, 1.3
    v1, v2 = rng.normal(size=(n, 2)), rng.normal(size=(n, 2))
    # spins up to |a w| ~ 3|v|, so that both Coulomb and sticking branches occur
    w1, w2 = rng.normal(scale=3.0 / a, size=n), rng.normal(scale=3.0 / a, size=n)
    ang = rng.uniform(0, 2 * np.pi, n)
    normal = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    rule = CollisionRule(r_n, rtm, mu, q)
    out = [np.asarray(x) for x in _collide(rule, v1, v2, w1, w2, normal, radius=a, mass=m)]
    return dict(r_n=r_n, rtm=rtm, mu=mu, q=q, a=a, m=m, v1=v1, v2=v2, w1=w1, w2=w2, normal=normal, out=out)


def _expected_r_t(c):
    """min(r_t^C, r_t^m) written out from the definition (mu = inf: r_t^m; mu = 0: -1)."""
    g = c["v1"] - c["v2"]
    n, t = c["normal"], _tangent(c["normal"])
    g_n = np.sum(g * n, -1)
    g_ct = np.sum(g * t, -1) + c["a"] * (c["w1"] + c["w2"])
    with np.errstate(divide="ignore", invalid="ignore"):
        r_c = -1.0 + c["mu"] * (1 + c["r_n"]) * (1 + 1 / c["q"]) * np.abs(g_n) / np.abs(g_ct)
    r_c = np.where(np.isinf(c["mu"]), np.inf, np.where(c["mu"] == 0, -1.0, r_c))
    return g_n, g_ct, np.minimum(r_c, c["rtm"]), r_c


def test_restitution_coefficients_reproduced(random_collisions):
    c = random_collisions
    v1p, v2p, w1p, w2p, r_t = c["out"]
    g_n, g_ct, r_t_ref, _ = _expected_r_t(c)
    n, t = c["normal"], _tangent(c["normal"])
    gp = v1p - v2p
    g_n_after = np.sum(gp * n, -1)
    g_ct_after = np.sum(gp * t, -1) + c["a"] * (w1p + w2p)
    np.testing.assert_allclose(r_t, r_t_ref, rtol=0, atol=ROUND_OFF)
    np.testing.assert_allclose(g_n_after, -c["r_n"] * g_n, rtol=0, atol=ROUND_OFF)
    np.testing.assert_allclose(g_ct_after, -r_t_ref * g_ct, rtol=0, atol=ROUND_OFF)
    # both branches were exercised
    coulomb = r_t_ref < c["rtm"]
    assert 0.1 < coulomb.mean() < 0.9


def test_momentum_and_angular_momentum_about_contact_conserved(random_collisions):
    c = random_collisions
    v1p, v2p, w1p, w2p, _ = c["out"]
    m, a, q = c["m"], c["a"], c["q"]
    inertia = q * m * a**2
    np.testing.assert_allclose(m * (v1p + v2p), m * (c["v1"] + c["v2"]), rtol=0, atol=ROUND_OFF)

    def cross(r, v):  # z-component of r x v
        return r[..., 0] * v[..., 1] - r[..., 1] * v[..., 0]

    n = c["normal"]
    # The impulse acts at the contact point, so each particle's angular momentum about it
    # (spin plus orbital, positions -a n and +a n) is conserved separately.
    for w, wp, v, vp, r in ((c["w1"], w1p, c["v1"], v1p, -a * n), (c["w2"], w2p, c["v2"], v2p, a * n)):
        before = inertia * w + m * cross(r, v)
        after = inertia * wp + m * cross(r, vp)
        np.testing.assert_allclose(after, before, rtol=0, atol=10 * ROUND_OFF)  # L ~ 10


def _energy(m, inertia, v1, v2, w1, w2):
    return 0.5 * m * (np.sum(v1**2, -1) + np.sum(v2**2, -1)) + 0.5 * inertia * (w1**2 + w2**2)


def test_energy_never_created_and_loss_formula(random_collisions):
    c = random_collisions
    v1p, v2p, w1p, w2p, r_t = c["out"]
    m, a, q = c["m"], c["a"], c["q"]
    inertia = q * m * a**2
    e0 = _energy(m, inertia, c["v1"], c["v2"], c["w1"], c["w2"])
    de = _energy(m, inertia, v1p, v2p, w1p, w2p) - e0
    assert np.all((r_t >= -1 - ROUND_OFF) & (r_t <= 1 + ROUND_OFF))
    # E ~ 10-100 here: allow 1e-12 E of round-off.
    assert np.all(de <= ROUND_OFF * e0)
    # Independent derivation: normal reduced mass m/2, tangential effective mass
    # q m / (2 (1 + q)); each loses (1 - r^2) of its relative kinetic energy.
    g_n, g_ct, r_t_ref, _ = _expected_r_t(c)
    loss = 0.25 * m * (1 - c["r_n"] ** 2) * g_n**2 + 0.25 * q * m / (1 + q) * (1 - r_t_ref**2) * g_ct**2
    np.testing.assert_allclose(de, -loss, rtol=0, atol=ROUND_OFF * np.max(e0))


def test_energy_conserved_when_elastic_and_perfectly_rough_or_smooth():
    rng = np.random.default_rng(1)
    v1, v2, w1, w2 = rng.normal(size=(500, 2)), rng.normal(size=(500, 2)), rng.normal(size=500), rng.normal(size=500)
    ang = rng.uniform(0, 2 * np.pi, 500)
    n = np.stack([np.cos(ang), np.sin(ang)], -1)
    inertia = 0.4 * 0.25
    e0 = _energy(1.0, inertia, v1, v2, w1, w2)
    for rtm in (1.0, -1.0):
        out = [np.asarray(x) for x in _collide(CollisionRule(1.0, rtm, np.inf), v1, v2, w1, w2, n)]
        np.testing.assert_allclose(_energy(1.0, inertia, *out[:4]), e0, rtol=ROUND_OFF)


def test_coulomb_branch_impulse_ratio(random_collisions):
    c = random_collisions
    v1p, *_ = c["out"]
    _, _, r_t_ref, r_c = _expected_r_t(c)
    sliding = (r_c < c["rtm"]) & (c["mu"] > 0) & np.isfinite(c["mu"])
    assert sliding.sum() > 1000
    dp = c["m"] * (v1p - c["v1"])  # impulse on particle 1
    j_n = np.sum(dp * c["normal"], -1)
    j_t = np.sum(dp * _tangent(c["normal"]), -1)
    np.testing.assert_allclose(np.abs(j_t[sliding]), c["mu"][sliding] * np.abs(j_n[sliding]), rtol=1e-11, atol=ROUND_OFF)
    # sticking collisions stay inside the Coulomb cone
    stick = ~sliding & np.isfinite(c["mu"]) & (c["mu"] > 0)
    assert np.all(np.abs(j_t[stick]) <= c["mu"][stick] * np.abs(j_n[stick]) * (1 + 1e-12) + ROUND_OFF)


def test_mu_inf_and_mu_zero_limits():
    rng = np.random.default_rng(2)
    v1, v2 = rng.normal(size=(300, 2)), rng.normal(size=(300, 2))
    w1, w2 = rng.normal(scale=5, size=300), rng.normal(scale=5, size=300)
    n = np.tile([[0.6, 0.8]], (300, 1))
    # mu = inf: r_t = r_t^m whatever |g_ct| / |g_n| (Huthmann-Zippelius)
    *_, r_t = _collide(CollisionRule(0.9, 0.3, np.inf), v1, v2, w1, w2, n)
    assert np.all(np.asarray(r_t) == 0.3)
    # mu = 0: frictionless, r_t = -1: tangential velocities and spins unchanged
    v1p, v2p, w1p, w2p, r_t = (np.asarray(x) for x in _collide(CollisionRule(0.9, 0.3, 0.0), v1, v2, w1, w2, n))
    assert np.all(r_t == -1.0)
    np.testing.assert_allclose(w1p, w1, rtol=0, atol=ROUND_OFF)
    np.testing.assert_allclose(w2p, w2, rtol=0, atol=ROUND_OFF)
    t = _tangent(n)
    np.testing.assert_allclose(np.sum(v1p * t, -1), np.sum(v1 * t, -1), rtol=0, atol=ROUND_OFF)


@pytest.mark.parametrize("mu", [0.0, 0.5, math.inf])
@pytest.mark.parametrize("rtm", [-1.0, 0.4, 1.0])
@pytest.mark.parametrize(
    "v1,w_sum",
    [((1.0, 0.0), 0.0), ((0.0, 1.0), 0.0), ((0.0, 0.0), 0.0), ((0.0, 1.0), -2.0)],
    ids=["g_ct=0", "g_n=0", "g=0", "g_n=0,g_ct=0"],
)
def test_no_nan_at_zero_normal_or_slip_velocity_values_and_gradients(mu, rtm, v1, w_sum):
    # normal (1, 0), tangent (0, 1), radius 0.5: g_ct = v1_y + 0.5 (w1 + w2); the last case
    # has the spin cancel the tangential velocity exactly (v1_y = 1, a (w1 + w2) = -1).
    args = (jnp.array(v1), jnp.asarray(w_sum / 2), jnp.asarray(w_sum / 2), 0.9, rtm, mu)
    value, grads = _scalar_of_collision_and_grad(*args)
    assert np.isfinite(float(value))
    for g in grads:
        assert np.all(np.isfinite(np.asarray(g)))
    g_n, g_ct = v1[0], v1[1] + w_sum / 2
    r_t = float(tangential_restitution(CollisionRule(0.9, rtm, mu), g_n, g_ct))
    if g_ct == 0.0 and mu > 0:
        assert r_t == rtm  # no slip: never the Coulomb branch
    if mu == 0.0:
        assert r_t == -1.0


def _scalar_of_collision(v1, w1, w2, r_n, rtm, mu):
    out = collide(CollisionRule(r_n, rtm, mu), v1, jnp.zeros(2), w1, w2, jnp.array([1.0, 0.0]))
    v1p, v2p, w1p, w2p, r_t = out
    return jnp.sum(v1p**2) + jnp.sum(v2p**2) + w1p**2 + w2p**2 + r_t


#: one compiled value-and-gradient (with respect to velocities, spins and all three
#: rule parameters) shared by the parametrised cases above.
_scalar_of_collision_and_grad = jax.jit(jax.value_and_grad(_scalar_of_collision, argnums=(0, 1, 2, 3, 4, 5)))


def _rt_quadrature(r_n, mu, rtm, q):
    """<r_t> = int_0^1 min(r_t^m, -1 + K sqrt(1 - s^2)/s) ds by adaptive quadrature,
    split at the kink s* = 1/sqrt(1 + c^2), c = (1 + r_t^m)/K, where the branches meet."""
    k = mu * (1 + r_n) * (1 + 1 / q)

    def integrand(s):
        return min(rtm, -1.0 + k * math.sqrt(1 - s * s) / s) if s > 0 else rtm

    s_star = 1.0 / math.sqrt(1.0 + ((1 + rtm) / k) ** 2)
    a, _ = integrate.quad(integrand, 0.0, s_star, epsabs=1e-14, epsrel=1e-13)
    b, _ = integrate.quad(integrand, s_star, 1.0, epsabs=1e-14, epsrel=1e-13, limit=200)
    return a + b


@pytest.mark.parametrize("r_n", [0.0, 0.5, 0.95, 1.0])
@pytest.mark.parametrize("mu", [0.01, 0.1, 0.5, 2.0, 50.0])
@pytest.mark.parametrize("rtm", [-0.9, 0.0, 0.4, 1.0])
def test_impact_averaged_restitution_matches_quadrature(r_n, mu, rtm):
    got = float(impact_averaged_tangential_restitution(CollisionRule(r_n, rtm, mu)))
    # quad is asked for 1e-13; the closed form is exact: 1e-10 leaves room for the
    # sqrt(1 - s) endpoint singularity of the integrand's derivative.
    assert got == pytest.approx(_rt_quadrature(r_n, mu, rtm, 0.4), abs=1e-10)


def test_impact_averaged_restitution_other_inertia_factor_and_limits():
    assert float(impact_averaged_tangential_restitution(CollisionRule(0.8, 0.2, 0.3, 0.5))) == pytest.approx(
        _rt_quadrature(0.8, 0.3, 0.2, 0.5), abs=1e-10
    )
    assert float(impact_averaged_tangential_restitution(CollisionRule(0.8, 0.2, math.inf))) == 0.2
    assert float(impact_averaged_tangential_restitution(CollisionRule(0.8, 0.2, 0.0))) == -1.0
    assert float(impact_averaged_tangential_restitution(CollisionRule(0.8, -1.0, 0.7))) == -1.0
    # continuity into the limits: mu = 1e8 is within 1e-8 of r_t^m (c^2/6 correction)
    assert float(impact_averaged_tangential_restitution(CollisionRule(0.8, 0.2, 1e8))) == pytest.approx(0.2, abs=1e-8)


def test_impact_averaged_restitution_paper_value():
    # The paper quotes <r_t> = 0.363 at r_n = 0.95, mu = 0.5, r_t^m = 0.4: three printed
    # digits, so half a unit of the last digit.
    got = float(impact_averaged_tangential_restitution(CollisionRule(0.95, 0.4, 0.5)))
    assert got == pytest.approx(0.363, abs=5e-4)


def test_impact_average_agrees_with_the_collision_rule():
    """Averaging the package's own per-collision r_t over impact parameter, for a spinless
    collision at impact angle theta (g_n = cos theta, g_ct = sin theta, s = sin theta), gives
    <r_t>: the closure and the rule describe the same Coulomb branch."""
    rule = CollisionRule(0.95, 0.4, 0.5)
    k = 0.5 * 1.95 * 3.5
    s_star = 1.0 / math.sqrt(1.0 + (1.4 / k) ** 2)
    # midpoint rule on each side of the kink: error O(h^2) on the smooth parts and
    # O(h^1.5) at the sqrt(1 - s) endpoint; with 2e5 nodes this is below 1e-7.
    total = 0.0
    for lo, hi in ((0.0, s_star), (s_star, 1.0)):
        nodes = 200_000
        s = lo + (np.arange(nodes) + 0.5) * (hi - lo) / nodes
        r_t = np.asarray(tangential_restitution(rule, np.sqrt(1 - s**2), s))
        total += r_t.mean() * (hi - lo)
    assert total == pytest.approx(float(impact_averaged_tangential_restitution(rule)), abs=1e-7)


@jax.jit
def _mean_rt(r_n, rtm, mu):
    return impact_averaged_tangential_restitution(CollisionRule(r_n, rtm, mu))


_mean_rt_grad = jax.jit(jax.grad(_mean_rt, argnums=(0, 1, 2)))


@pytest.mark.parametrize("mu", [0.0, 0.5, math.inf])
@pytest.mark.parametrize("rtm", [-1.0, 0.4, 1.0])
def test_impact_average_gradients_finite_and_match_finite_differences(mu, rtm):
    f = _mean_rt
    grads = _mean_rt_grad(0.9, rtm, mu)
    assert all(np.isfinite(float(g)) for g in grads)
    if 0 < mu < math.inf and -1 < rtm < 1:
        h = 1e-6  # central differences: error h^2 f''' ~ 1e-12, round-off 1e-16/h = 1e-10
        x = [0.9, rtm, mu]
        for i, g in enumerate(grads):
            xp, xm = list(x), list(x)
            xp[i] += h
            xm[i] -= h
            fd = (float(f(*xp)) - float(f(*xm))) / (2 * h)
            assert float(g) == pytest.approx(fd, rel=1e-7, abs=1e-9)
    if mu == math.inf:
        # constant r_t = r_t^m: d/dr_n = 0, d/dr_t^m = 1
        assert float(grads[0]) == 0.0 and float(grads[1]) == 1.0


@pytest.mark.parametrize(
    "kwargs,name",
    [
        (dict(normal_restitution=1.1, max_tangential_restitution=0.0), "normal_restitution"),
        (dict(normal_restitution=-0.1, max_tangential_restitution=0.0), "normal_restitution"),
        (dict(normal_restitution=0.9, max_tangential_restitution=1.5), "max_tangential_restitution"),
        (dict(normal_restitution=0.9, max_tangential_restitution=math.nan), "max_tangential_restitution"),
        (dict(normal_restitution=0.9, max_tangential_restitution=0.0, friction=-1.0), "friction"),
        (dict(normal_restitution=0.9, max_tangential_restitution=0.0, friction=math.nan), "friction"),
        (dict(normal_restitution=0.9, max_tangential_restitution=0.0, friction=-math.inf), "friction"),
        (dict(normal_restitution=0.9, max_tangential_restitution=0.0, inertia_factor=0.0), "inertia_factor"),
        (dict(normal_restitution=[0.9, 2.0], max_tangential_restitution=0.0), "normal_restitution"),
    ],
)
def test_bad_rule_parameters_name_the_parameter(kwargs, name):
    with pytest.raises(ParameterError, match=name) as info:
        CollisionRule(**kwargs)
    assert "allowed range" in str(info.value)


def test_friction_inf_is_allowed():
    assert float(CollisionRule(0.9, 0.2, math.inf).friction) == math.inf
