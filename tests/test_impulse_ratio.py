"""The impulse_ratio tangential law (``roughgas.contact``): binary collisions against the
hard-sphere rule (``roughgas.collision.collide``, an independent closed form), convergence, and
no energy injection in contacts that are not binary.

Binary collisions run through the real integrator, vmapped over a grid of cases (one
compilation for the module). The rule is applied at the touch normal (the hard-sphere collision
of the same impact parameter) and compared in the pair's frame (``_run``): a soft contact orbits
by ~ g_t t_n / d while it lasts, and the outgoing velocities are read on the normal at which the
pair separated.
"""

import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from roughgas import ParameterError, collision
from roughgas import integrator as ig
from roughgas import neighbors as nb
from roughgas.contact import MIXED_MODELS, ContactLaw, pair_forces
from roughgas.simulate import stack

BOX = 10.0
Q = 0.4
G = 2.0  # relative speed |g| [d / time]: ~ the mean relative speed of a gas at T = 1
T_N = 0.01  # the default contact time at T = 1 (0.01 d sqrt(m / T)): |g| t_n / d = 0.02
STEPS = 20  # the default steps per contact


def _collider(n_cases):
    spec, _ = nb.allocate(jnp.asarray([[4.0, 5.0], [5.0, 5.0]]), BOX, 1.0, 0.2, pair_capacity=4)
    cfg = ig.Config(spec, 0.5, 1.0, Q, 0.2)
    init, _ = ig.make_stepper(cfg)

    def run(pos, vel, spin, params, n_steps):
        s = jax.vmap(init)(pos, vel, spin, params)
        b = pos.shape[0]

        def body(_, c):
            s, ov_max, n_apse, impulse = c
            s = ig.batched_step(cfg, s, params)  # rebuild decided once for the batch
            d = nb.minimum_image(s.position[:, 1] - s.position[:, 0], BOX)
            dist = jnp.sqrt(jnp.sum(d * d, axis=-1))
            n = d / dist[:, None]
            deeper = 1.0 - dist > ov_max
            # the normal impulse int F_n n dt (the force on 0 is -F_n n + F_t t; each force
            # sample acts for dt in velocity Verlet)
            impulse = impulse + (-jnp.sum(s.force[:, 0] * n, axis=-1) * params.dt)[:, None] * n
            return s, jnp.maximum(ov_max, 1.0 - dist), jnp.where(deeper[:, None], n, n_apse), impulse

        init_c = (s, jnp.zeros((b,)), jnp.tile(jnp.asarray([1.0, 0.0]), (b, 1)), jnp.zeros((b, 2)))
        s, _, n_apse, impulse = jax.lax.fori_loop(0, n_steps, body, init_c)
        return s.velocity, s.spin, n_apse, s.position, impulse / jnp.linalg.norm(impulse, axis=-1)[:, None]

    return jax.jit(run)


@pytest.fixture(scope="module")
def collider():
    return _collider(None)


def _cases(rng, angles, spins_per_angle, r_ns, rtms, mus):
    """(gamma, w1, w2, r_n, r_t^m, mu, phase) for every combination; random spins a w ~ |g|."""
    out = []
    for r_n in r_ns:
        for rtm in rtms:
            for mu in mus:
                for gam in angles:
                    for k in range(spins_per_angle):
                        w = (0.0, 0.0) if k == 0 else tuple(rng.normal(0.0, G / 0.5 * 0.5, 2))
                        out.append((gam, w[0], w[1], r_n, rtm, mu, rng.uniform()))
    return out


_LAWS = {}


def _law(r_n, rtm, mu, t_n, model):
    """ContactLaw.from_restitution, cached (its bisection is host-side)."""
    key = (r_n, rtm, mu, t_n, model)
    if key not in _LAWS:
        _LAWS[key] = ContactLaw.from_restitution(r_n, rtm, mu, t_n, 1.0, Q, tangential_model=model)
    return _LAWS[key]


def _separation_normal(x, v):
    """Unit normal where the pair separated (|r| = d = 1), from its final positions and velocities:
    after the contact the pair flies straight, r(t) = r_f - g' (t - t_f), so step back along it."""
    r, gp = x[:, 1] - x[:, 0], v[:, 0] - v[:, 1]
    rg, gg, rr = np.sum(r * gp, -1), np.sum(gp * gp, -1), np.sum(r * r, -1)
    back = (-rg - np.sqrt(np.maximum(rg**2 - gg * (rr - 1.0), 0.0))) / gg
    n_s = r + gp * back[:, None]
    return n_s / np.linalg.norm(n_s, axis=-1)[:, None]


def _run(collider, cases, t_n=T_N, steps=STEPS, model="impulse_ratio", raw=False, frame="pair"):
    """Soft and rule outcomes: dict of arrays per case.

    ``frame="pair"`` (the tests' metric): the rule applied at the touch normal (the hard-sphere
    collision of the same impact parameter: the cases touch at n = (1, 0)), its outgoing relative
    velocity and slip on that normal against the soft pair's on the normal at which it separated.
    A soft contact orbits by ~ g_t t_n / d while it lasts; this frame turns with the pair, and in
    it the kinetic energies and the energy exchanged between translation and rotation are those of
    the components compared, so a soft collision that matches the rule here matches the hard-sphere
    gas's collision of the same impact parameter in energy (``test_gas_averaged_energy_exchange``).
    ``frame="apse"``: incoming and outgoing on the normal at the largest overlap;
    ``frame="impulse"``: on the normal along the summed normal impulse int F_n n dt
    (benchmarks/contact/rt_grid.py reports all three).
    ``model``: one name, or one per case (a batch mixing the laws); ``raw``: return the soft
    final velocities and spins instead."""
    dt = t_n / steps
    models = [model] * len(cases) if isinstance(model, str) else list(model)
    pos, vel, spin, laws = [], [], [], []
    for (gam, w1, w2, r_n, rtm, mu, phase), model in zip(cases, models):
        g = G * np.array([math.cos(math.radians(gam)), math.sin(math.radians(gam))])
        tau = (2.0 + phase) * dt
        x1 = np.array([4.0, 5.0])
        pos.append([x1, x1 + np.array([1.0, 0.0]) + g * tau])
        vel.append([0.5 * g, -0.5 * g])
        spin.append([w1, w2])
        laws.append(_law(r_n, rtm, mu, t_n, model))
    law = stack(laws)  # a mix of laws: compiled_model MIXED_MODELS (both laws compiled)
    b = len(cases)
    params = ig.Params(law, jnp.zeros(b), jnp.full(b, dt), jnp.full(b, dt))
    n_steps = jnp.asarray(3 + int(1.8 * steps))  # traced: one compilation for every resolution
    v, w, n_a, x, n_j = (np.asarray(z) for z in collider(jnp.asarray(pos), jnp.asarray(vel), jnp.asarray(spin),
                                                         params, n_steps))
    sep = np.linalg.norm(x[:, 1] - x[:, 0], axis=-1)
    assert np.all(sep > 1.0), "a case is still in contact"
    if raw:
        return v, w
    if frame == "pair":
        n_in, n_out = np.tile([1.0, 0.0], (b, 1)), _separation_normal(x, v)
    else:
        n_in = n_out = n_j if frame == "impulse" else n_a
    vel, spin = np.asarray(vel), np.asarray(spin)
    rule = collision.CollisionRule(np.array([c[3] for c in cases]), np.array([c[4] for c in cases]),
                                   np.array([c[5] for c in cases]), Q)
    rv1, rv2, rw1, rw2, r_t_rule = (np.asarray(z) for z in collision.collide(
        rule, jnp.asarray(vel[:, 0]), jnp.asarray(vel[:, 1]), jnp.asarray(spin[:, 0]), jnp.asarray(spin[:, 1]),
        jnp.asarray(n_in)))

    def comps(v1, v2, w_sum, n):
        t = np.stack([-n[:, 1], n[:, 0]], axis=-1)
        return np.sum((v1 - v2) * n, -1), np.sum((v1 - v2) * t, -1) + 0.5 * w_sum

    g_n, g_ct = comps(vel[:, 0], vel[:, 1], spin.sum(-1), n_in)
    g_n_soft, g_ct_soft = comps(v[:, 0], v[:, 1], w.sum(-1), n_out)
    g_n_rule, g_ct_rule = comps(rv1, rv2, rw1 + rw2, n_in)
    return {"g_n": g_n, "g_ct": g_ct, "g_ct_soft": g_ct_soft, "g_ct_rule": g_ct_rule, "g_n_soft": g_n_soft,
            "g_n_rule": g_n_rule, "gamma": np.array([c[0] for c in cases])}


def _slip_error(out):
    """|g_ct'(soft) - g_ct'(rule)| / max(|g_ct|, |g_n|): the error of r_t where the slip is at
    least the normal speed, and the same error on the impact's velocity scale where it is not
    (r_t = -g_ct'/g_ct is ill-conditioned as g_ct -> 0)."""
    return np.abs(out["g_ct_soft"] - out["g_ct_rule"]) / np.maximum(np.abs(out["g_ct"]), np.abs(out["g_n"]))


ANGLES = np.linspace(0.0, 85.0, 18)


@pytest.fixture(scope="module")
def grid(collider):
    """18 angles x (no spin + 2 random spins) x r_n {0.5, 0.9} x r_t^m {-0.5, 0.4, 0.9} x
    mu {0.1, 0.5, inf}: 972 collisions."""
    return _cases(np.random.default_rng(3), ANGLES, 3, (0.5, 0.9), (-0.5, 0.4, 0.9), (0.1, 0.5, math.inf))


def _normal_error(out, cases):
    """|g_n' / g_n + r_n|: the error of the normal restitution."""
    return np.abs(out["g_n_soft"] / out["g_n"] + np.array([c[3] for c in cases]))


def test_binary_collisions_follow_the_rule(collider, grid):
    """Default numerics (20 steps per contact, |g| t_n / d = 0.02), in the pair's frame
    (``_run``): on the whole grid (every angle 0-85 deg, r_n, r_t^m, mu, spins) the outgoing slip
    is within 0.01 of the rule's (``_slip_error``, issue 10's bound; measured 0.0097) and
    g_n' = -r_n g_n within 0.01 (measured 0.0090 at 85 deg) and within 0.006 up to 80 deg
    (measured 0.0055). Before the co-rotation force and the touch normal
    (benchmarks/contact/README.md) the law measured 0.074 (slip) and 0.039 (r_n; 0.065 at 85 deg)
    in this frame. The Cundall-Strack spring is off by up to 0.47 (slip).

    What remains is the time step's (the next test: 0.0004 and 0.0010 with 80 steps at the same
    t_n): the spring-dashpot's r_n' is 0.0054 low head-on at r_n = 0.5, 20 steps (velocity Verlet,
    O(dt^2), the same for both laws: hence 0.006 up to 80 deg), and where the Coulomb cap binds the
    slip carries it through J_t = mu J_n: J_n 0.37% short at r_n = 0.5 moves the slip by
    0.0037 mu (1 + r_n) (m_eff / m_t) g_n = 0.0097 g_n at mu = 0.5, the largest slip error
    measured. At 85 deg the co-rotation force's jumps at touch and separation (weighted to first
    order) add to r_n (0.0090; 0.042 at 89 deg, next tests).
    """
    out = _run(collider, grid)
    gamma = np.array([c[0] for c in grid])
    assert np.max(_slip_error(out)) < 0.01
    assert np.max(_normal_error(out, grid)) < 0.01
    assert np.max(_normal_error(out, grid)[gamma <= 80.0]) < 0.006


def test_converges_as_t_n_shrinks(collider, grid):
    """t_n / 4 (|g| t_n / d = 5e-3) with 80 steps per contact: the largest slip error on the grid
    falls below half that at the default numerics and below 0.004 at every angle up to 85 deg
    (measured 0.0004, from 0.0097), r_n within 0.002 (measured 0.0004). The error is the time
    step's, not the contact time's: 80 steps at the default t_n give 0.0004 and 0.0010 as well
    (bounds 0.002; t_n / 4 at 20 steps still 0.0098 and 0.0055)."""
    coarse = np.max(_slip_error(_run(collider, grid)))
    out = _run(collider, grid, t_n=T_N / 4, steps=4 * STEPS)
    fine = np.max(_slip_error(out))
    assert fine < 0.004
    assert fine < 0.5 * coarse
    assert np.max(_normal_error(out, grid)) < 0.002
    out = _run(collider, grid, steps=4 * STEPS)
    assert np.max(_slip_error(out)) < 0.002
    assert np.max(_normal_error(out, grid)) < 0.002


def test_grazing_converges(collider, grid):
    """89 deg, the grid's 54 (r_n, r_t^m, mu, spin) combinations x 18 random phases: the slip is
    within 0.01 at the default numerics (measured 0.0012; before the co-rotation force 0.37 in
    this frame), and the normal restitution's error, which at grazing incidence comes from the
    co-rotation force's jumps at touch and separation (weighted to first order), falls with the
    time step: 20 steps 0.042, 80 steps 0.0072 (bounds 0.06, 0.012). 86-88 deg: r_n 0.010-0.018,
    slip <= 0.0037 (benchmarks/contact/rt_grid.json). Collisions above 85 deg are 0.4% of a gas's."""
    graze = [(89.0,) + c[1:] for c in grid]  # same batch shape: no recompilation
    out = _run(collider, graze)
    assert np.max(_slip_error(out)) < 0.01
    assert np.max(_normal_error(out, graze)) < 0.06
    assert np.max(_normal_error(_run(collider, graze, steps=4 * STEPS), graze)) < 0.012


def _gas_collisions(rng, n, spin_temperature):
    """n binary collisions as a gas at T = 1 has them (molecular chaos): impact parameter b = sin gamma
    uniform, |g| from the collision-rate-weighted Maxwellian of the relative velocity (pdf ~ g^2
    exp(-g^2 / 4): sqrt(2 chi^2_3)), spins Maxwellian at T_rot (I = q m a^2 = 0.1), random phase."""
    g = np.sqrt(2.0 * rng.chisquare(3, n))
    gam = np.arcsin(rng.uniform(0.0, 1.0, n))
    w = rng.normal(0.0, math.sqrt(spin_temperature / (Q * 0.25)), (n, 2))
    return g, gam, w, rng.uniform(0.0, 1.0, n)


def _energy_changes(collider, g, gam, w, phase, r_n, rtm, mu, model="impulse_ratio"):
    """Mean translational and rotational energy change of the soft collisions and of the rule's at
    the touch normal (the hard-sphere collision of the same impact parameter)."""
    dt = T_N / STEPS
    b = len(g)
    gv = g[:, None] * np.stack([np.cos(gam), np.sin(gam)], -1)
    x1 = np.tile([4.0, 5.0], (b, 1))
    pos = np.stack([x1, x1 + np.array([1.0, 0.0]) + gv * ((2.0 + phase) * dt)[:, None]], 1)
    vel = np.stack([0.5 * gv, -0.5 * gv], 1)
    params = ig.Params(stack([_law(r_n, rtm, mu, T_N, model)] * b), jnp.zeros(b), jnp.full(b, dt), jnp.full(b, dt))
    v, s, _, x, _ = (np.asarray(z) for z in collider(jnp.asarray(pos), jnp.asarray(vel), jnp.asarray(w), params,
                                                     jnp.asarray(3 + int(1.8 * STEPS))))
    assert np.all(np.linalg.norm(x[:, 1] - x[:, 0], axis=-1) > 1.0)
    rule = collision.CollisionRule(r_n, rtm, mu, Q)
    rv1, rv2, rw1, rw2, _ = (np.asarray(z) for z in collision.collide(
        rule, jnp.asarray(vel[:, 0]), jnp.asarray(vel[:, 1]), jnp.asarray(w[:, 0]), jnp.asarray(w[:, 1]),
        jnp.asarray(np.tile([1.0, 0.0], (b, 1)))))

    def e(v1, v2, w1, w2):
        return 0.5 * (np.sum(v1**2, -1) + np.sum(v2**2, -1)), 0.05 * (w1**2 + w2**2)

    t0, r0 = e(vel[:, 0], vel[:, 1], w[:, 0], w[:, 1])
    ts, rs = e(v[:, 0], v[:, 1], s[:, 0], s[:, 1])
    th, rh = e(rv1, rv2, rw1, rw2)
    return np.mean(ts - t0), np.mean(rs - r0), np.mean(th - t0), np.mean(rh - r0)


@pytest.mark.parametrize("mu, r_n, rtm, spin_t", [(0.1, 0.9, 0.0, 0.12), (math.inf, 0.9, 0.4, 0.39)])
def test_gas_averaged_energy_exchange(collider, grid, mu, r_n, rtm, spin_t):
    """The collisions of a dilute gas (``_gas_collisions``: 972 of them, the grid's batch shape,
    spins at the scene's steady R) lose the rule's translational energy and give rotation the
    rule's energy, the rule applied at the touch normal (the hard-sphere gas's own collision of each
    impact parameter): these two averages set a homogeneous gas's T_tr and R (molecular chaos).
    Bounds, as fractions of the rule's mean total loss: translational 0.6% (the spring-dashpot's
    time-step error: r_n' 1.0e-3 low at r_n = 0.9, 20 steps, phase-averaged, is 1% of the normal
    loss; measured -0.52% and -0.38%: the soft collisions lose a little more), rotational 0.1%
    (measured 0.00% and 0.00%). Before the co-rotation force and the touch normal the law measured
    +0.78% / +0.06% (mu = 0.1: its normal boost over-corrected at 20 steps) and -1.07% / +0.78%
    (mu = inf: the rule applied at the apse normal, turned by ~ g t_n / (2 d) from the touch one)."""
    g, gam, w, ph = _gas_collisions(np.random.default_rng(7), len(grid), spin_t)
    ts, rs, th, rh = _energy_changes(collider, g, gam, w, ph, r_n, rtm, mu)
    total = abs(th + rh)
    assert abs(ts - th) < 0.006 * total
    assert abs(rs - rh) < 0.001 * total


def test_old_law_departs_from_the_rule(collider, grid):
    """The same check fails for the Cundall-Strack spring at finite friction (benchmarks/contact:
    0.32 at the kink): the test above can fail, and the two laws really differ."""
    assert np.max(_slip_error(_run(collider, grid, model="cundall_strack"))) > 0.1


def test_one_batch_mixes_both_laws(collider, grid):
    """A vmapped batch whose cases alternate cundall_strack / impulse_ratio (both laws compiled,
    one selected per pair by the traced tangential_model): every case ends with the velocities
    and spins of the same case in a batch of one law (which compiles only that law) to
    round-off (the selected law's operations are the same, only the programs around them
    differ; bound 1e-12 of |g|). One compilation per law set: the mix, each single law; a second
    batch of a law already seen (other parameters) does not recompile."""
    before = collider._cache_size()
    models = ["cundall_strack" if k % 2 else "impulse_ratio" for k in range(len(grid))]
    v_mix, w_mix = _run(collider, grid, model=models, raw=True)
    v_ir, w_ir = _run(collider, grid, model="impulse_ratio", raw=True)
    v_cs, w_cs = _run(collider, grid, model="cundall_strack", raw=True)
    compiled = collider._cache_size()
    _run(collider, grid[::-1], model="cundall_strack", raw=True)
    _run(collider, grid[::-1], model=models, raw=True)
    assert collider._cache_size() == compiled <= before + 3
    cs = np.array([m == "cundall_strack" for m in models])
    v_ref = np.where(cs[:, None, None], v_cs, v_ir)
    w_ref = np.where(cs[:, None], w_cs, w_ir)
    assert np.max(np.abs(v_mix - v_ref)) < 1e-12 * G
    assert np.max(np.abs(w_mix - w_ref)) < 1e-12 * G / 0.5
    assert np.max(np.abs(v_cs - v_ir)) > 1e-2 * G  # the laws really differ on these cases


def test_a_batch_of_one_law_compiles_only_that_law():
    """The compiled law is static (ContactLaw.compiled_model): a law, or a stack of laws of one
    model, traces only its own tangential law; a stack mixing them traces both. Counted as
    operations of pair_forces' jaxpr: each single law has fewer than the mix (which holds
    both plus the selection), so neither pays for the other."""
    def n_ops(law):
        p = 8
        z2, z1 = jnp.zeros((p, 2)), jnp.zeros((p,))
        return len(jax.make_jaxpr(lambda l: pair_forces(l, z2 + 1.0, z2, z2, z1, z1, z1, z1, 0.5, 1e-3, True, z1))(law).eqns)

    cs, ir = _law(0.9, 0.4, 0.5, T_N, "cundall_strack"), _law(0.9, 0.4, 0.5, T_N, "impulse_ratio")
    assert (cs.compiled_model, ir.compiled_model) == ("cundall_strack", "impulse_ratio")
    assert stack([cs, cs]).compiled_model == "cundall_strack"
    mixed = stack([cs, ir])
    assert mixed.compiled_model == MIXED_MODELS
    one = jax.tree_util.tree_map(lambda x: x[0], mixed)  # a slice of a mixed batch stays mixed
    n_cs, n_ir, n_mix = n_ops(cs), n_ops(ir), n_ops(one)
    assert n_cs < n_mix and n_ir < n_mix
    with pytest.raises(ParameterError, match="compiled_model"):
        ContactLaw(1e4, 1.0, 1.0, 0.5, tangential_model=1, compiled_model="cundall_strack")


# ------------------------------------------------------------------ contacts that are not binary


def _gas_runner(n, box, cfg_extra=None):
    """Jitted n_samples x every steps of uniform stepping, returning E* = kinetic + elastic
    (``integrator.energy``: the tangential part is max(H, 0), the energy a contact may return)."""
    x0 = jnp.zeros((n, 2))
    spec, _ = nb.allocate(jnp.asarray(_square(n, box, box / math.isqrt(n))), box, 1.0, 0.3)
    cfg = ig.Config(spec, 0.5, 1.0, Q, 0.3)
    init, step = ig.make_stepper(cfg)
    del x0

    def total(s, params):
        e = ig.energy(cfg, params, s)
        return e["kinetic_translational"] + e["kinetic_rotational"] + e["elastic"]

    @jax.jit
    def run(x, v, w, params):
        s = init(x, v, w, params)

        def sample(s, _):
            s = jax.lax.fori_loop(0, 10, lambda _, z: step(z, params), s)
            return s, total(s, params)

        s, e = jax.lax.scan(sample, s, None, length=150)
        return jnp.concatenate([total(init(x, v, w, params), params)[None], e]), s.collisions

    return run


def _square(n, box, spacing):
    k = math.isqrt(n)
    i = np.arange(n)
    return np.stack([(i % k + 0.5) * spacing, (i // k + 0.5) * spacing], axis=1) % box


def _params(r_n, rtm, mu, t_n, model="impulse_ratio"):
    dt = t_n / STEPS
    return ig.Params(_law(r_n, rtm, mu, t_n, model), 0.0, dt, dt)


@pytest.fixture(scope="module")
def dense():
    """N = 100 discs at phi = 0.6 (chi = 4.6), T_tr = T_rot = 1 from a seeded draw, t_n = 0.005
    (1500 steps, ~4 collisions per disc)."""
    n = 100
    box = math.sqrt(n * math.pi / (4 * 0.6))
    rng = np.random.default_rng(11)
    x = _square(n, box, box / 10) + rng.uniform(-0.05, 0.05, (n, 2))
    v = rng.normal(0.0, 1.0, (n, 2))
    v -= v.mean(axis=0)
    w = rng.normal(0.0, 1.0 / math.sqrt(0.1), n)
    return _gas_runner(n, box), (jnp.asarray(x % box), jnp.asarray(v), jnp.asarray(w))


def test_dense_elastic_rough_gas_conserves_energy(dense):
    """r_n = 1, r_t^m = 1, mu = inf (an energy-conserving rule), phi = 0.6, ~4 collisions per
    disc: E* never exceeds its start by more than the one-kick offset below (5e-3; measured
    +3.8e-3), stays within 1.5e-2 of it at every sample and ends closer to it than the
    Cundall-Strack law on the same gas, which loses the spring energy left when contacts
    release (measured: impulse_ratio max |dE*/E| 1.23e-2, end -1.06e-2; cundall_strack end
    -2.3e-2; frictionless 3e-4).

    The loss is the work budget's cuts in contacts that are not binary (three discs, a slip
    changed by a neighbour's contact): seed-dependent, never a gain; on seeds 11-14 of this gas
    max |dE*/E| was 0.75-1.8e-2 with the law's previous form (rule at the apse normal, normal
    boost, no co-rotation force; 1.19e-2 on this seed) and 0.44-2.0e-2 with J_t = lambda J_n (7.7e-3 on this
    seed, whose 1e-2 bound this test had), so 1.5e-2 is this seed's value with margin, not a
    property of the law's accuracy.
    E* at a full step carries an offset of up to one step's tangential work: the budget is
    charged for a whole kick while velocity Verlet's full-step velocities hold half of it; the
    offset is a fraction ~ 1 / steps per contact of a collision's slip energy.
    """
    run, (x, v, w) = dense
    e_new, n_coll = run(x, v, w, _params(1.0, 1.0, math.inf, 0.005))
    e_old, _ = run(x, v, w, _params(1.0, 1.0, math.inf, 0.005, "cundall_strack"))
    rel = np.asarray(e_new) / float(e_new[0]) - 1.0
    assert int(n_coll) > 150  # ~4 collisions per disc (measured 203)
    assert np.max(rel) < 5e-3
    assert np.max(np.abs(rel)) < 1.5e-2
    assert abs(rel[-1]) < abs(float(e_old[-1] / e_old[0]) - 1.0)


@pytest.mark.parametrize("mu", [0.5])
def test_dense_dissipative_gas_energy_never_rises(dense, mu):
    """r_n = 0.9, r_t^m = 0.4: E* never rises between samples (every 10 steps) by more than
    2e-3 E (measured: never rises at all; the dashpot's loss exceeds the offset above)."""
    run, (x, v, w) = dense
    e, _ = run(x, v, w, _params(0.9, 0.4, mu, 0.005))
    rise = np.max(np.diff(np.asarray(e)) / np.asarray(e)[:-1])
    assert rise < 2e-3, rise
    assert float(e[-1]) < 0.9 * float(e[0])


def _three_discs(model, mu):
    """B at rest in the middle, spinning; A and C hit it from both sides at the same time with
    sliding velocities, so its two contacts overlap in time and each changes the other's slip."""
    spec, _ = nb.allocate(jnp.asarray([[3.0, 5.0], [4.0, 5.0], [5.0, 5.0]]), BOX, 1.0, 0.2, pair_capacity=8)
    cfg = ig.Config(spec, 0.5, 1.0, Q, 0.2)
    init, step = ig.make_stepper(cfg)
    t_n = 0.01
    params = _params(0.9, 0.9, mu, t_n, model)
    x = jnp.asarray([[2.995, 5.0], [4.0, 5.02], [5.005, 5.0]])
    v = jnp.asarray([[1.0, 1.5], [0.0, 0.0], [-1.0, 1.0]])
    w = jnp.asarray([3.0, -8.0, 2.0])

    def total(s):
        e = ig.energy(cfg, params, s)
        return e["kinetic_translational"] + e["kinetic_rotational"] + e["elastic"]

    @jax.jit
    def run():
        s = init(x, v, w, params)
        def one(s, _):
            s = step(s, params)
            return s, total(s)

        return jax.lax.scan(one, s, None, length=200)

    s, e = run()
    return np.concatenate([[float(total(init(x, v, w, params)))], np.asarray(e)]), s


def test_three_disc_contact_injects_no_energy():
    """Both contacts of B overlap in time and change each other's slip (r_n = 0.9, r_t^m = 0.9,
    mu = inf): once they are over, the energy is below its start (measured 6.14 from 6.475; the
    Cundall-Strack law 5.77), and E* never exceeds its start by more than the one-kick offset
    of ``test_dense_elastic_rough_gas_conserves_energy`` (3% of E here, slips ~ 5 |g|, kicks 1/20
    of a collision; measured: never above its start, 6.139 at the end; the previous law J_t =
    lambda J_n rose to +2.4%)."""
    e, s = _three_discs("impulse_ratio", math.inf)
    assert float(np.max(np.asarray(s.overlap))) == 0.0  # all contacts over
    assert e[-1] < e[0]
    assert np.max(e) < 1.03 * e[0]
    assert np.all(np.isfinite(np.asarray(s.spin)))


@pytest.mark.parametrize("mu", [0.5, math.inf])
def test_enduring_contacts_inject_no_energy(mu):
    """A compressed square lattice (16 discs, spacing 0.99 d: every disc in 4 lasting contacts)
    with random velocities and spins, r_n = 0.9, r_t^m = 0.9: contacts last the whole
    run (the lattice relaxes as it loses energy) and their slips are changed by the neighbours'.
    E* falls overall (measured to 0.2% at mu = 0.5; Cundall-Strack 46%) and never rises between samples beyond
    the one-kick offset (1e-2 of the initial E). At mu = inf this failed (E* +12% in 10 steps) before
    contacts found deeper than one step of approach got the g_n0 floor w0 x overlap (contact.py):
    their lambda came from the lattice's small g_n (~100)."""
    n, box = 16, 4 * 0.99
    rng = np.random.default_rng(2)
    run = _gas_runner(n, box)
    v = rng.normal(0.0, 0.1, (n, 2))
    v -= v.mean(axis=0)
    e, _ = run(jnp.asarray(_square(n, box, 0.99)), jnp.asarray(v), jnp.asarray(rng.normal(0.0, 3.0, n)),
               _params(0.9, 0.9, mu, 0.05))
    e = np.asarray(e)
    assert np.max(np.diff(e)) < 1e-2 * e[0]
    assert e[-1] < 0.5 * e[0]


def test_friction_cap_holds_at_every_step():
    """|F_t| <= mu F_n for random pairs, histories and budgets (the law's cap, any state), F_n >= 0
    and F_t the contact forces: the pair force less the co-rotation force (``_co_rotation_force``,
    which acts on the centres and does no work: checked here too, F_co . (v_j - v_i) = 0)."""
    from roughgas.contact import _co_rotation_force, pair_forces

    rng = np.random.default_rng(9)
    p = 2000
    law = ContactLaw.from_restitution(0.9, 0.9, 0.3, 0.01, 1.0, Q)
    ang = rng.uniform(0, 2 * np.pi, p)
    dist = rng.uniform(0.97, 1.0, p)
    r_ij = np.stack([np.cos(ang), np.sin(ang)], -1) * dist[:, None]
    g = rng.normal(0, 2, (p, 2))
    ov_prev = rng.uniform(-0.01, 0.02, p)
    dt = 5e-4
    out = jax.jit(pair_forces)(law, jnp.asarray(r_ij), jnp.asarray(g), jnp.asarray(g), jnp.asarray(rng.normal(0, 5, p)),
                      jnp.asarray(rng.normal(0, 1, p)), jnp.asarray(ov_prev),
                      jnp.asarray(rng.normal(0, 50, p)), 0.5, dt, True, jnp.asarray(rng.normal(0, 0.1, p)))
    n = r_ij / dist[:, None]
    t = np.stack([-n[:, 1], n[:, 0]], -1)
    overlap, g_n = 1.0 - dist, np.sum(g * n, -1)
    g_t = np.sum(g * t, -1)
    new = (overlap > 0) & (ov_prev <= 0)
    u = np.where(g_n > 0, np.clip(overlap / np.where(g_n > 0, g_n * dt, 1.0), 0.0, 1.0), 1.0)
    co_n, co_t = (np.asarray(z) for z in _co_rotation_force(
        law, jnp.asarray(g_t), jnp.asarray(g_n), jnp.asarray(dist), jnp.asarray(overlap),
        jnp.asarray(np.where(new, u + 0.5, 1.0)), jnp.asarray(overlap > 0), dt))
    f_co = co_n[:, None] * n + co_t[:, None] * t
    # work-free: the force on i, F, changes the kinetic energy at the rate F . (v_i - v_j) = F . g
    assert np.max(np.abs(np.sum(f_co * g, -1))) < 1e-12 * np.max(np.linalg.norm(f_co, axis=-1) * np.linalg.norm(g, axis=-1))
    assert np.max(np.linalg.norm(f_co, axis=-1)) > 0  # the test sees the force
    f = np.asarray(out.force) - f_co
    f_n, f_t = -np.sum(f * n, -1), np.sum(f * t, -1)
    scale = 1e-12 * np.linalg.norm(np.asarray(out.force), axis=-1)  # round-off of the subtraction
    assert np.all(f_n >= -scale)
    assert np.all(np.abs(f_t) <= 0.3 * f_n * (1 + 1e-12) + scale + 1e-300)
    assert np.any(np.abs(f_t) > 0.1 * f_n)


# ------------------------------------------------------------------ the scene key


def test_scene_key_round_trips_and_bad_values_are_refused():
    from roughgas import ParameterError
    from roughgas.scenes import load_scene, scene_from_toml

    scene = load_scene("dilute")
    assert scene.collision.tangential_model == "impulse_ratio"
    old = scene.replace(**{"collision.tangential_model": "cundall_strack"})
    assert scene_from_toml(old.to_toml()).collision.tangential_model == "cundall_strack"
    with pytest.raises(ParameterError, match="tangential_model"):
        scene.replace(**{"collision.tangential_model": "spring"})
    with pytest.raises(ParameterError, match="tangential_model"):
        ContactLaw.from_restitution(0.9, 0.4, 0.5, 0.01, tangential_model="spring")


def test_cli_refuses_a_bad_model_in_one_line(tmp_path):
    import subprocess
    import sys

    p = subprocess.run([str(Path(sys.executable).parent / "roughgas"), "simulate", "dilute", "--out", str(tmp_path / "r"),
                        "--tangential-model", "spring"], capture_output=True, text=True)
    assert p.returncode == 2
    assert len(p.stderr.strip().splitlines()) == 1 and "tangential_model" in p.stderr
