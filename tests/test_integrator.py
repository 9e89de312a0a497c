"""The velocity-Verlet integrator (``roughgas.integrator``) against closed forms.

- An elastic head-on pair (r_n = 1, no tangential spring) is a harmonic oscillator during
  contact (relative coordinate, m_eff = m/2, w0^2 = k_n / m_eff). Velocity Verlet conserves
  the shadow energy E~ = m_eff v^2/2 + k_n x^2/2 (1 - h^2/4), h = w0 dt, exactly; so the true
  energy E = E~ + k_n x^2 h^2/8 rises by (h^2/4) / (1 - h^2/4) of E~ at full compression and
  falls back as the pair separates: an O(dt^2) excursion, not a drift (the contact's start
  and end between steps shift E~ by a higher order).
- A driving kick adds xi0 sqrt(dt_dr) (z_i - mean z) per component: variance
  xi0^2 dt_dr (1 - 1/N) per component, total momentum unchanged.
- A two-disc collision of the damped law returns r_n with a second-order error in dt / t_n.
Plus the active-pair compaction against ``jnp.nonzero``.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from roughgas import integrator as ig
from roughgas import neighbors as nb
from roughgas.contact import ContactLaw
from roughgas.neighbors import compact_indices as _compact_indices

BOX = 10.0
T_N = 1e-3  # contact time: a stiff contact, the normal does not turn in a head-on collision
N_STEPS = 100  # enough for approach, 40 contact steps and separation at the finest dt


@pytest.fixture(scope="module")
def pair():
    """A compiled head-on collision of two discs: (law, dt, phase) -> (final state, E(t), w0).

    The discs touch (2 + phase) dt after the start (phase in [0, 1): where in a step the
    contact begins) with relative speed g_n = 1; E is the total energy after every step.
    """
    pos0 = jnp.asarray([[4.0, 5.0], [5.0, 5.0]])
    spec, _ = nb.allocate(pos0, BOX, 1.0, 0.2, pair_capacity=4)
    cfg = ig.Config(spec, 0.5, 1.0, 0.4, 0.2)
    init, step = ig.make_stepper(cfg)

    @jax.jit
    def run(pos, vel, params):
        s = init(pos, vel, jnp.zeros(2), params)

        def body(s, _):
            s = step(s, params)
            e = ig.energy(cfg, params, s)
            return s, e["kinetic_translational"] + e["kinetic_rotational"] + e["elastic"]

        return jax.lax.scan(body, s, None, length=N_STEPS)

    def collide(law, steps_per_contact, phase):
        dt = T_N / steps_per_contact
        x1 = np.array([4.0, 5.0])
        x2 = x1 + np.array([1.0 + (2.0 + phase) * dt, 0.0])
        vel = np.array([[0.5, 0.0], [-0.5, 0.0]])
        s, E = run(jnp.asarray([x1, x2]), jnp.asarray(vel), ig.Params(law, 0.0, dt, dt))
        v = np.asarray(s.velocity)
        assert np.asarray(s.position)[1, 0] - np.asarray(s.position)[0, 0] > 1.0, "still in contact"
        return v, np.asarray(E), math.sqrt(float(law.k_n) / 0.5) * dt

    collide.cfg, collide.init = cfg, jax.jit(init)
    return collide


ELASTIC = ContactLaw.from_restitution(1.0, -1.0, math.inf, T_N)  # k_t = 0, gamma_n = 0
E0 = 0.25  # 2 x (1/2) m (1/2)^2: all of it relative motion (centre of mass at rest)


def test_elastic_pair_energy_excursion_is_the_verlet_shadow_energy(pair):
    # Contact starting exactly at a step (phase 0): the shadow energy equals E0 and the
    # excursion peaks at (h^2/4)/(1 - h^2/4) E0 when a step lands on full compression; with
    # 20 steps per contact the nearest step is within 1e-3 of the turning point in phase
    # (the discrete frequency differs from w0 by h^2/24), so agreement to 1e-5 relative.
    for K in (20, 40):
        v, E, h = pair(ELASTIC, K, 0.0)
        predicted = (h**2 / 4) / (1 - h**2 / 4)
        assert (E.max() - E0) / E0 == pytest.approx(predicted, rel=1e-5), K
        # E - E~ = k x^2 h^2 / 8 >= 0 (round-off: k_n ~ 5e6 times delta ~ 5e-4 times the
        # ~1e-15 error of a centre distance near 1, ~3e-12)
        assert np.all(E >= E0 - 1e-11)


@pytest.mark.parametrize("phase", [0.3, 0.7])
def test_elastic_pair_energy_error_is_second_order(pair, phase):
    # A contact that starts between steps shifts the shadow energy by O(dt^2) (the onset
    # correction of pair_forces makes the first sample's impulse right to that order): the
    # largest excursion scales as dt^2 (ratio 4 within 5% when dt halves) and stays within the
    # harmonic bound (h^2/4)/(1 - h^2/4) E0; after separation the energy error is at least
    # second order too (measured: third, ratio ~8).
    dev, final = [], []
    for K in (20, 40):
        v, E, h = pair(ELASTIC, K, phase)
        bound = (h**2 / 4) / (1 - h**2 / 4)
        d = np.abs(E - E0) / E0
        assert d.max() <= bound * (1 + 1e-6), (K, d.max(), bound)
        dev.append(d.max())
        final.append(abs(E[-1] - E0) / E0)
    assert dev[0] / dev[1] == pytest.approx(4.0, rel=0.05)
    assert final[0] / final[1] > 4.0 * 0.95
    assert final[0] < 1e-3


@pytest.mark.parametrize("r_n, bound", [(0.1, 1.45e-2), (0.9, 3.45e-3)])
def test_two_disc_collision_restitution_converges_at_second_order(pair, r_n, bound):
    # The damped, clipped law's binary collision: r_n = exp(-zeta Theta(zeta)) exactly in the
    # continuum (contact.py); the time-stepped error is second order in dt / t_n. Averaged
    # over collision phases (the sign of the error depends on the phase), halving dt divides
    # the largest error by at least 3 (second order, 4, up to the finite phase set; measured
    # 7.3 at r_n = 0.9: the leading term cancels at some phases), and at 20 steps per contact
    # it is within the integrator docstring's bound (1.4e-2 at r_n = 0.1, 3.4e-3 at 0.9, two
    # digits quoted: plus half a unit of the last).
    law = ContactLaw.from_restitution(r_n, -1.0, math.inf, T_N)
    err = []
    for K in (20, 40):
        worst = 0.0
        for phase in (0.0, 0.25, 0.5, 0.75):
            v, _, _ = pair(law, K, phase)
            measured = -(v[0, 0] - v[1, 0]) / 1.0
            worst = max(worst, abs(measured - r_n))
            np.testing.assert_allclose(v.sum(axis=0), 0.0, atol=1e-14)  # momentum, exactly
        err.append(worst)
    assert err[0] / err[1] > 3.0, err
    assert err[0] < bound, err


def test_kick_variance_and_momentum(pair):
    # The two discs of ``pair``, 4000 kicks from independent keys. With the mean kick removed
    # dv_2 = -dv_1 and each component has variance xi0^2 dt_dr (1 - 1/N) = xi0^2 dt_dr / 2 at
    # N = 2 (twice that without the removal): 8000 independent components, sample variance
    # with relative sd sqrt(2/8000) = 1.6%, asserted within 5 sd. Momentum is unchanged to
    # round-off; the components are Gaussian (KS p > 1e-4); positions and spins untouched.
    cfg, init = pair.cfg, pair.init
    keys, xi0, dt_dr = 4000, 1.7, 0.01
    params = ig.Params(ELASTIC, xi0, 1e-4, dt_dr)
    x = jnp.asarray([[2.0, 5.0], [7.0, 5.0]])
    v0 = np.array([[0.3, -0.2], [0.1, 0.4]])
    s = init(x, jnp.asarray(v0), jnp.asarray([0.5, -1.0]), params)
    ks = jax.random.split(jax.random.PRNGKey(11), keys)
    velocities = jax.jit(jax.vmap(lambda k: ig.kick(cfg, s, params, k).velocity))(ks)
    dv = np.asarray(velocities) - v0[None]
    np.testing.assert_allclose(dv.sum(axis=1), 0.0, atol=1e-15)
    independent = dv[:, 0, :].ravel()
    expected = xi0**2 * dt_dr * (1 - 1 / 2)
    var = np.mean(independent**2)
    assert var == pytest.approx(expected, rel=5 * math.sqrt(2 / independent.size)), (var, expected)
    assert abs(np.mean(independent)) < 5 * math.sqrt(expected / independent.size)
    assert stats.kstest(independent / math.sqrt(expected), "norm").pvalue > 1e-4
    kicked = ig.kick(cfg, s, params, ks[0])
    np.testing.assert_array_equal(np.asarray(kicked.velocity), np.asarray(velocities[0]))
    np.testing.assert_array_equal(np.asarray(kicked.position), np.asarray(s.position))
    np.testing.assert_array_equal(np.asarray(kicked.spin), np.asarray(s.spin))


@pytest.mark.parametrize("n, size, p", [(1000, 50, 0.01), (1000, 50, 0.2), (17, 5, 0.5), (19339, 505, 0.005), (8, 8, 0.0)])
def test_compaction_equals_nonzero(n, size, p):
    mask = jnp.asarray(np.random.default_rng(n + size).random(n) < p)
    got = jax.jit(_compact_indices, static_argnums=1)(mask, size)
    want = jnp.nonzero(mask, size=size, fill_value=n)[0]
    np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
