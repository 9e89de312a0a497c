"""Contact law: the restitution mapping against an independent ODE solution, and binary
collisions run through the real integrator (``roughgas.integrator``) against the targets.

Binary collisions use a stiff contact (t_n = 1e-3 d / |g_n|: the normal turns by g_t t_n / d
~ 1e-3 rad during a contact, far below the tolerances) and 64 steps per contact (the
discretisation error of r_n is second order, max |r_n - target| = 1.2e-3 at 50 steps for
r_n = 0.1, so 64 steps keep every case below 1e-3 with margin (50/64)^2). Each case is run at
several collision phases (where the contact starts between two steps), because the onset and
end corrections of ``pair_forces`` are phase dependent.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from roughgas import ParameterError
from roughgas import integrator as ig
from roughgas import neighbors as nb
from roughgas.contact import ContactLaw, damping_ratio_from_restitution, restitution_from_damping_ratio

T_N = 1e-3
STEPS = 64
BOX = 10.0
PHASES = (0.0, 0.25, 0.5, 0.75)


@pytest.mark.parametrize("r_n", [0.05, 0.1, 0.135, 0.5, 0.9, 1.0])
def test_clipped_mapping_matches_ode(r_n):
    """r_n and t_n of the clipped spring-dashpot, from an adaptive ODE solve (rtol 1e-11)."""
    law = ContactLaw.from_restitution(r_n, 0.4, math.inf, 0.01)
    k, g, m_eff = float(law.k_n), float(law.gamma_n), 0.5

    def rhs(t, y):
        f = max(0.0, k * y[0] + g * y[1]) if y[0] > 0 else 0.0
        return [y[1], -f / m_eff]

    def separated(t, y):
        return y[0] if t > 1e-9 else 1.0

    separated.terminal, separated.direction = True, -1
    sol = solve_ivp(rhs, [0, 1], [0.0, 1.0], events=separated, rtol=1e-11, atol=1e-14, max_step=1e-5)
    assert -sol.y_events[0][0][1] == pytest.approx(r_n, abs=1e-7)
    assert sol.t_events[0][0] == pytest.approx(0.01, rel=1e-6)
    assert float(law.normal_restitution()) == pytest.approx(r_n, abs=1e-12)
    assert float(law.contact_time()) == pytest.approx(0.01, rel=1e-12)


def test_inverses_round_trip():
    for rn in (0.01, 0.3, 0.95, 1.0):
        assert restitution_from_damping_ratio(damping_ratio_from_restitution(rn)) == pytest.approx(rn, abs=1e-12)
    law = ContactLaw.from_restitution(0.7, -0.3, 0.5, 0.02, mass=2.0, inertia_factor=0.5)
    assert float(law.max_tangential_restitution()) == pytest.approx(-0.3, abs=1e-12)
    assert float(law.normal_restitution()) == pytest.approx(0.7, abs=1e-12)
    # r_t^m = 1 at r_n = 1: k_t = (q/(1+q)) k_n (w_t = w0, 2/7 for q = 2/5, docs/physics.md#soft-sphere-contact)
    law = ContactLaw.from_restitution(1.0, 1.0, math.inf, 0.02)
    assert float(law.k_t / law.k_n) == pytest.approx(2.0 / 7.0, rel=1e-12)
    assert float(ContactLaw.from_restitution(0.9, -1.0, 1.0, 0.02).k_t) == 0.0


def test_bad_parameters_named():
    with pytest.raises(ParameterError, match="normal_restitution"):
        ContactLaw.from_restitution(0.0, 0.4, 1.0, 0.01)
    with pytest.raises(ParameterError, match="contact_time"):
        ContactLaw.from_restitution(0.9, 0.4, 1.0, 0.0)
    with pytest.raises(ParameterError, match="max_tangential_restitution"):
        ContactLaw.from_restitution(0.9, 1.5, 1.0, 0.01)


def _make_collider():
    dt = T_N / STEPS
    pos0 = jnp.asarray([[4.0, 5.0], [5.0, 5.0]])
    spec, _ = nb.allocate(pos0, BOX, 1.0, 0.2, pair_capacity=4)
    cfg = ig.Config(spec, 0.5, 1.0, 0.4, 0.2)
    init, step = ig.make_stepper(cfg)
    n_steps = 3 + STEPS + STEPS // 2 + 3

    @jax.jit
    def run(pos, vel, spin, params):
        s = init(pos, vel, spin, params)

        def body(k, c):
            s, n_end = c
            s = step(s, params)
            d = nb.minimum_image(s.position[1] - s.position[0], BOX)
            n_end = jnp.where(jnp.sum(d * d) < 1.0, d / jnp.linalg.norm(d), n_end)
            return s, n_end

        return jax.lax.fori_loop(0, n_steps, body, (s, jnp.asarray([1.0, 0.0])))

    def collide(r_n, rtm, mu, g_n=1.0, g_ct=0.0, phase=0.0, model="impulse_ratio", pair=False):
        """Collide with relative velocity g_n along n = x and slip g_ct at first touch.

        Returns (r_n, r_t, J_n, J_t, spins) measured in the apse frame (normal halfway between its
        directions at first touch and at separation; the frame of the hard-sphere rule), or with
        ``pair`` in the pair's frame (incoming on the touch normal n = x, outgoing on the normal at
        separation), where J_n = m_eff (g_n - g_n') and J_t = m_t (g_ct' - g_ct) are the impulses
        that change the relative normal velocity and the slip (the impulse_ratio law's co-rotation
        force turns the relative velocity with the pair, so a fixed frame's impulse mixes them).
        """
        law = ContactLaw.from_restitution(r_n, rtm, mu, T_N, tangential_model=model)
        g = np.array([g_n, g_ct])
        tau = (2.0 + phase) * dt
        x1 = np.array([4.0, 5.0])
        x2 = x1 + np.array([1.0, 0.0]) + g * tau
        vel = np.array([0.5 * g, -0.5 * g])
        s, n_end = run(jnp.asarray([x1, x2]), jnp.asarray(vel), jnp.zeros(2), ig.Params(law, 0.0, dt, dt))
        na = np.array([1.0, 0.0]) + np.asarray(n_end)
        na /= np.linalg.norm(na)
        ta = np.array([-na[1], na[0]])
        v, w = np.asarray(s.velocity), np.asarray(s.spin)
        g2 = v[0] - v[1]
        assert np.sum((np.asarray(s.position[1] - s.position[0])) ** 2) > 1.0, "still in contact"
        if pair:
            r = np.asarray(s.position[1] - s.position[0])
            rg, gg, rr = r @ g2, g2 @ g2, r @ r
            n_s = r + g2 * (-rg - math.sqrt(max(rg**2 - gg * (rr - 1.0), 0.0))) / gg  # back to |r| = 1
            n_s /= np.linalg.norm(n_s)
            t_s = np.array([-n_s[1], n_s[0]])
            gn1, gct1 = g2 @ n_s, g2 @ t_s + 0.5 * (w[0] + w[1])
            m_t = 0.4 * 0.5 / 1.4
            r_t = -gct1 / g_ct if g_ct != 0 else math.nan
            return -gn1 / g_n, r_t, 0.5 * (g_n - gn1), m_t * (gct1 - g_ct), w
        gn0, gct0 = g @ na, g @ ta
        jv = v[0] - vel[0]  # impulse on particle 1 (m = 1)
        r_t = -(g2 @ ta + 0.5 * (w[0] + w[1])) / gct0 if gct0 != 0 else math.nan
        return -(g2 @ na) / gn0, r_t, jv @ na, jv @ ta, w

    return collide


@pytest.fixture(scope="module")
def collide():
    return _make_collider()


@pytest.mark.parametrize("r_n", [0.1, 0.5, 0.9, 0.95, 1.0])
def test_normal_restitution_in_integrator(collide, r_n):
    for phase in PHASES:
        measured, _, _, _, _ = collide(r_n, -1.0, math.inf, phase=phase)
        assert measured == pytest.approx(r_n, abs=1e-3), phase


@pytest.mark.parametrize("rtm", [-1.0, -0.5, 0.0, 0.4, 1.0])
def test_sticking_tangential_restitution(collide, rtm):
    """mu = inf: every contact sticks; g_ct = g_n so the spring is loaded as much as the normal."""
    for phase in PHASES:
        r_n, r_t, _, _, _ = collide(0.9, rtm, math.inf, g_ct=1.0, phase=phase)
        assert r_t == pytest.approx(rtm, abs=1e-2), phase
        assert r_n == pytest.approx(0.9, abs=2e-3)


@pytest.mark.parametrize("rtm", [-0.5, 0.4, 1.0])
def test_head_on_sticks_with_finite_friction(collide, rtm):
    """Nearly head-on (g_ct / g_n = 0.005, r_t^C = 1.3e3 >> r_t^m): r_t = r_t^m.

    Sliding happens only where mu F_n < k_t |xi| as F_n -> 0 at the end of the pulse, a fraction
    ~ k_t g_ct / (mu k_n g_n) ~ 3e-3 of the contact, below the 1e-2 tolerance.
    """
    for phase in PHASES:
        _, r_t, j_n, j_t, _ = collide(0.9, rtm, 0.5, g_ct=0.005, phase=phase)
        assert r_t == pytest.approx(rtm, abs=1e-2), phase
        assert abs(j_t) < 0.5 * abs(j_n)


@pytest.mark.parametrize("model, tol", [("cundall_strack", 1e-2), ("impulse_ratio", 1e-3)])
@pytest.mark.parametrize("mu", [0.1, 0.5])
def test_grazing_slides_at_coulomb_limit(collide, mu, model, tol):
    """g_ct / g_n = 20: r_t^C = -1 + mu 1.9 3.5 / 20 < r_t^m, so |J_t| = mu |J_n|.

    cundall_strack: the spring needs a time ~ mu gamma_n / (k_t g_ct / g_n) to reach the cap
    after onset; that deficit is below 1e-2 of J_t here (measured).
    impulse_ratio: |F_t| <= mu F_n at every step, and the law delivers the rule's Coulomb impulse
    mu (1 + r_n) m_eff g_n0, g_n0 on the touch normal, while the normal pulse (the head-on one,
    thanks to the co-rotation force) delivers (1 + r_n) m_eff g_n0: in the pair's frame
    (``collide(pair=True)``: the impulses that change the normal velocity and the slip)
    |J_t| / (mu |J_n|) = 1 at every step (the delivery margin keeps the cap binding), measured
    0.99989-1.000005 over the phases (the last samples' rounding), within 1e-3.
    """
    for phase in PHASES:
        _, _, j_n, j_t, _ = collide(0.9, 0.4, mu, g_ct=20.0, phase=phase, model=model, pair=model == "impulse_ratio")
        assert abs(j_t) / (mu * abs(j_n)) == pytest.approx(1.0, abs=tol), phase


def test_frictionless_leaves_spins(collide):
    _, r_t, j_n, j_t, w = collide(0.9, 0.4, 0.0, g_ct=1.0)
    assert np.all(w == 0.0)
    assert abs(j_t) < 1e-4 * abs(j_n)  # apse-frame component of the turning normal force
    assert r_t == pytest.approx(-1.0, abs=2e-3)  # apse-frame geometry at t_n g_ct / d = 1e-3


@pytest.mark.parametrize("r_tm, mu", [(-1.0, 0.5), (-1.0, math.inf), (0.4, 0.0)])
def test_force_free_impulse_ratio_skips_nothing(r_tm, mu):
    """An impulse_ratio law whose rule gives r_t = -1 (r_t^m = -1, or mu = 0: r_t^C = -1) has
    J_t* = 0 at every touch, so ContactLaw marks it ``no_tangential_force`` and pair_forces skips
    the law: the torques, R and H must equal the full law's exactly (== treats the full law's
    signed zeros as zeros), the forces to round-off, on random touching, new, ongoing and separated
    pairs."""
    import dataclasses

    law = ContactLaw.from_restitution(0.9, r_tm, mu, 0.01)
    assert law.no_tangential_force
    full = dataclasses.replace(law, no_tangential_force=False)
    rng = np.random.default_rng(5)
    n_pairs = 400
    dist = rng.uniform(0.97, 1.03, n_pairs)
    ang = rng.uniform(0, 2 * np.pi, n_pairs)
    r_ij = jnp.asarray(np.stack([dist * np.cos(ang), dist * np.sin(ang)], axis=1))
    g = jnp.asarray(rng.normal(size=(n_pairs, 2)))
    w = jnp.asarray(rng.normal(size=n_pairs))
    ov_prev = jnp.asarray(np.where(rng.random(n_pairs) < 0.5, rng.uniform(0, 0.02, n_pairs), 0.0))
    tr_prev = jnp.asarray(rng.normal(size=n_pairs))
    from roughgas.contact import pair_forces

    outs = [jax.jit(lambda lw: pair_forces(lw, r_ij, g, g, w, jnp.zeros(n_pairs), ov_prev, tr_prev, 0.5, 5e-4))(lw)
            for lw in (law, full)]
    assert int(jnp.sum(outs[0].overlap > 0)) > 50  # the sample holds contacts
    for name in ("torque", "xi", "budget", "overlap", "normal_trial", "new_contact"):
        assert bool(jnp.all(getattr(outs[0], name) == getattr(outs[1], name))), name
    # the force: the same normal, co-rotation and (zero) tangential terms, summed by two programs
    # that XLA may contract into fused multiply-adds differently: equal to the last bits (measured
    # 1 pair of 400 differing by 1 ulp)
    f0, f1 = np.asarray(outs[0].force), np.asarray(outs[1].force)
    assert np.max(np.abs(f0 - f1)) <= 4 * np.finfo(float).eps * np.max(np.abs(f1))
    # a batch mixing force-free and frictional laws compiles the full law for all
    from roughgas._pytree import stack

    assert not stack([law, ContactLaw.from_restitution(0.9, 0.4, 0.5, 0.01)]).no_tangential_force
    with pytest.raises(ParameterError, match="no_tangential_force"):
        dataclasses.replace(ContactLaw.from_restitution(0.9, 0.4, 0.5, 0.01), no_tangential_force=True)
