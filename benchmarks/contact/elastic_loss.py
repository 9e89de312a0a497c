"""What the elastic rough gas's energy loss is made of (issue 10: r_n = 1, r_t^m = 1, mu = inf).

The gas of tests/test_simulate.py::test_elastic_rough_gas_energy (N = 400, phi = 0.34, T = 1, spins
0, 1 time unit of elastic smooth equilibration, then 18 time units undriven with the rough law,
uniform steps at the scene's default numerics) run with an instrumented copy of the impulse_ratio
law (``_law`` below: the body of ``roughgas.contact._impulse_ratio`` with switches), so that the
change of E* = kinetic + k_n delta^2 / 2 + sum max(H, 0) (``integrator.energy``) splits exactly into

- ``leftover``: the budget max(H, 0) a contact still holds when it opens (the energy it took from the
  slip and did not return; E* drops by it), split by contacts that were binary throughout (neither
  disc touched a third one during the contact) and the others;
- ``cross``: the kinetic energy the tangential kicks change beyond each contact's own dW (cross terms
  of kicks on a shared disc in the same step: dW counts only the contact's own kick, module docstring);
- the normal integrator's error (the rest: velocity Verlet's bounded energy error of the spring);
- ``offset``: at a full step the velocities hold half of the last kick while H was charged for all of
  it (not cumulative: its value at the last sample).

It also sums, per class, the work each cut of a kick removes (kick scaled by s < 1): ``cut_lift``, the
work W(s = 1) - W(s_lift) with s_lift the scale that braking to zero and then p_max = L (the budget's
lift) alone would allow, and ``cut_brake``, W(s_lift) - W(s), the BRAKE_FRACTION cap's (negative: it
keeps slip energy out of H). A cut moves no energy out of E* by itself; it shapes what is left over.

Variants (switches of ``_law``): the law on main (``gas_previous``: the co-rotation law, whose loss
this decomposes); with the re-solving of R against slip changes from outside the pair (``gas_law``:
candidate 58bac1a, measured there, reverted in 9c1a243: it removed the elastic loss but cost r_t^m = 0
gases 7.7% of R, because at r_t ~ 0 the rule's target is the slip, not the energy; running it needs
that commit's pair law); the law on main without the budget's clip (s = 1: are the step errors symmetric?), with BRAKE_FRACTION = 1
(no brake cap), with a cut kick's impulse dropped from R (``forfeit``), and with R re-solved every
step so that its work is the budget (``energy_target``: Q = 0, no slack; conserves the gas but is
ill-conditioned where the rule's final slip is small). Then binary collisions over the gas's impact
distribution (impact parameter uniform, collision-rate-weighted Maxwellian |g|, Maxwellian spins at
T_rot = T_tr, the gas's t_n and steps) with the budget as is and with its clip disabled: the pair's
energy change and the signed r_t error against the rule (on the touch normal, the tests' frame at
mu = inf: the rule's slip reversal there).

    PYTHONPATH=src nice -n 5 python benchmarks/contact/elastic_loss.py [variant ...]

Writes elastic_loss.json next to this file (merged per variant).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent / "tests"))

import equinox as eqx  # noqa: E402

from roughgas import contact  # noqa: E402
from roughgas import integrator as ig  # noqa: E402
from roughgas import neighbors as nb  # noqa: E402
from roughgas import simulate as sim  # noqa: E402
from roughgas.initial import initial_velocities, lattice  # noqa: E402
from roughgas.io import write_bytes_atomic  # noqa: E402
from roughgas.scenes import load_scene  # noqa: E402

OUT = HERE / "elastic_loss.json"
FLAGS = {"clip": True, "brake": contact.BRAKE_FRACTION, "forfeit": False, "ecri": False, "outside": False}
DIAG = []
_ORIGINAL = contact._impulse_ratio


def _law(law, f_n, r_ij, g_half, w_sum_half, radius, u, g_ct_half, new, contact_, lam_prev, h_prev, dt, overlap,
         g_n, slip_prev=None, co_t=None):
    """contact._impulse_ratio with switches FLAGS and diagnostics pushed to DIAG. Switches: ``outside``
    (the re-solving of R against outside slip changes, candidate 58bac1a, reverted in 9c1a243 because
    it cost r_t^m = 0 gases 7.7% of R: it needs the pair law of that commit, which passes the slip of
    the own last kicks and the co-rotation force's part along t; False: the law on main), ``clip``
    (False: s = 1), ``brake`` (BRAKE_FRACTION), ``forfeit`` (a cut kick's impulse is dropped from R),
    ``ecri`` (R re-solved every step so that its work is the budget, Q = 0, with no budget slack)."""
    from roughgas.collision import CollisionRule, tangential_coupling, tangential_restitution
    C = contact
    q = law.inertia_factor
    r_n = law.rule_normal_restitution
    m_t = q * 0.5 * law.mass / (1.0 + q)
    rule = CollisionRule(r_n, law.rule_max_tangential_restitution, law.friction, q)
    r_a = r_ij + g_half * (u * dt)[..., None]
    d_a = jnp.sqrt(jnp.maximum(jnp.sum(r_a * r_a, axis=-1), 1e-300))
    n_a = r_a / d_a[..., None]
    t_a = jnp.stack([-n_a[..., 1], n_a[..., 0]], axis=-1)
    g_n_a = jnp.sum(g_half * n_a, axis=-1)
    g_ct_a = jnp.sum(g_half * t_a, axis=-1) + radius * w_sum_half
    approach = new & (g_n_a > 0)
    w0 = jnp.sqrt(law.normal_stiffness / (0.5 * law.mass))
    g_n0 = jnp.where(approach, jnp.maximum(g_n_a, w0 * overlap), 1.0)
    r_t = tangential_restitution(rule, g_n0, g_ct_a)
    eta = tangential_coupling(r_t, q)
    lam0 = -2.0 * eta * g_ct_a / ((1.0 + r_n) * g_n0)
    lam0 = jnp.where(approach, jnp.clip(lam0, -law.friction, law.friction), 0.0)
    slack = 0.0 if FLAGS["ecri"] else C.BUDGET_SLACK
    h0 = jnp.where(approach, -(1.0 - slack) * (1.0 - r_t**2) * 0.5 * m_t * g_ct_a**2, 0.0)
    m_eff = 0.5 * law.mass
    j_t = lam0 * (1.0 + r_n) * m_eff * g_n0
    rest = jnp.where(new, jnp.where(approach, j_t, 0.0), lam_prev)
    h = jnp.where(new, h0, h_prev)
    if FLAGS["outside"]:
        if slip_prev is None:
            raise RuntimeError("outside=True needs the pair law of commit 58bac1a (slip_prev, co_t)")
        r_b = r_ij + g_half * dt
        n_b = r_b / jnp.sqrt(jnp.maximum(jnp.sum(r_b * r_b, axis=-1), 1e-300))[..., None]
        t_b = jnp.stack([-n_b[..., 1], n_b[..., 0]], axis=-1)
        n_k = r_ij / jnp.sqrt(jnp.maximum(jnp.sum(r_ij * r_ij, axis=-1), 1e-300))[..., None]
        t_k = jnp.stack([-n_k[..., 1], n_k[..., 0]], axis=-1)
        d_out = g_ct_half - slip_prev - jnp.sum(g_half * (t_k - t_b), axis=-1)
        p_plan = g_ct_half + rest / m_t
        p_f = jnp.where(p_plan >= 0, 1.0, -1.0) * jnp.sqrt(jnp.maximum(p_plan**2 - 2.0 * d_out * rest / m_t, 0.0))
        outside = jnp.abs(d_out) > 1e-9 * (jnp.abs(g_ct_half) + jnp.abs(p_plan))
        rest = jnp.where(contact_ & ~new & (rest != 0) & outside, m_t * (p_f - g_ct_half), rest)
    if FLAGS["ecri"]:
        p_plan = g_ct_half + rest / m_t
        p_f = jnp.where(p_plan >= 0, 1.0, -1.0) * jnp.sqrt(jnp.maximum(g_ct_half**2 + 2.0 * h / m_t, 0.0))
        rest = jnp.where(contact_ & ((rest != 0) | (h != 0)), m_t * (p_f - g_ct_half), rest)
    j_rem = C._remaining_normal_impulse(law, overlap, g_n, f_n)
    lam = rest / jnp.maximum((1.0 - C.DELIVERY_MARGIN) * (j_rem + 0.5 * f_n * dt), jnp.maximum(f_n * dt, 1e-300))
    lam = jnp.clip(lam, -law.friction, law.friction)
    kick = lam * f_n * dt
    sigma = jnp.sign(kick)
    p = sigma * g_ct_half
    room = jnp.maximum(h, 0.0)
    lift = jnp.sqrt(2.0 * room / m_t)
    dp = jnp.abs(kick) / m_t

    def scale(p_max):
        return jnp.where(dp > 0, jnp.clip((p_max - p) / jnp.where(dp > 0, dp, 1.0), 0.0, 1.0), 1.0)

    bf = FLAGS["brake"]
    s = scale(jnp.where(p < 0, (1.0 - bf) * p + lift, jnp.sqrt(p**2 + lift**2)))
    s_lift = scale(jnp.where(p < 0, lift, jnp.sqrt(p**2 + lift**2)))
    if not FLAGS["clip"]:
        s = jnp.ones_like(s)
    a = kick**2 / (2.0 * m_t)
    b = kick * g_ct_half
    work = s * b + s * s * a
    f_t = s * lam * f_n
    rest = jnp.where(contact_, rest - (lam * f_n if FLAGS["forfeit"] else f_t) * dt, 0.0)
    h = jnp.where(contact_, h - work, 0.0)
    # the slip change of the own kicks, in impulse units (tangential kick + co-rotation force along t)
    own = f_t * dt + (0.0 if co_t is None else co_t * dt * m_t / m_eff)
    DIAG.append({"work": work, "work_full": b + a, "work_lift": s_lift * b + s_lift**2 * a, "s": s,
                 "off": -(0.5 * s * b + 0.75 * s * s * a), "jt0": jnp.where(new, j_t, 0.0), "g_ct": g_ct_half,
                 "impulse": own})
    if slip_prev is None:  # the law on main
        return f_t, rest, h
    slip_next = jnp.where(contact_ & (rest != 0), g_ct_half + own / m_t, 0.0)
    return f_t, rest, h, slip_next


@contextlib.contextmanager
def variant(**flags):
    old = dict(FLAGS)
    FLAGS.update(flags)
    contact._impulse_ratio = _law
    try:
        yield
    finally:
        FLAGS.clear()
        FLAGS.update(old)
        contact._impulse_ratio = _ORIGINAL


def gas_scene():
    """tests/test_simulate.py's elastic(1.0) scene."""
    base = {
        "particles.N": 400, "particles.area_fraction": 0.34, "collision.normal_restitution": 1.0,
        "collision.max_tangential_restitution": 1.0, "collision.friction": "inf", "driving.xi0": 0.0,
        "protocol.initial_temperature": 1.0, "protocol.equilibration_time": 1.0, "protocol.duration": 18.0,
        "protocol.sample_interval": 0.5, "numerics.chunk_time": 1.0,
    }
    return load_scene("demo").replace(**base)


# per-contact slots carried across steps: non-binary flag, cut_lift, cut_brake, J_t* at touch, own
# tangential work W, previous half-step slip, previous kick, Q drift (sum of -R dp_ext)
N_SLOTS = 8
# global sums: leftover (bin, nb), cut_lift (bin, nb), cut_brake (bin, nb), contacts ended (bin, nb),
# contacts ever cut (bin, nb), cross_tan, cross_normal, undelivered |R| / |J_t*| (bin, nb)
KEYS = ("leftover_bin", "leftover_nb", "cut_lift_bin", "cut_lift_nb", "cut_brake_bin", "cut_brake_nb", "ended_bin",
        "ended_nb", "cut_contacts_bin", "cut_contacts_nb", "cross_tan", "cross_normal", "undelivered_bin",
        "undelivered_nb", "kicks_cut", "kicks", "W_bin", "W_nb", "dQ_bin", "dQ_nb")


def make_runner(scene):
    plan = sim.prepare([scene])
    p = scene.particles
    box = p.box_length
    pos0 = lattice(p.N, box, p.diameter)
    spec, _ = nb.allocate(jnp.asarray(pos0), box, p.diameter, 0.3, min_pairs_per_particle=8.0)
    cfg = ig.Config(spec, 0.5 * p.diameter, p.mass, p.inertia_factor, 0.3)
    init, step = ig.make_stepper(cfg)
    laws, eq_laws = sim.contact_laws([scene], plan)
    dt = plan.dt
    par_eq = ig.Params(eq_laws[0], 0.0, dt, dt)
    par = ig.Params(laws[0], 0.0, dt, dt)
    m, inertia, rad = cfg.mass, cfg.inertia, cfg.radius

    def e_star(s):
        e = ig.energy(cfg, par, s)
        return e["kinetic_translational"] + e["kinetic_rotational"] + e["elastic"]

    def dstep(carry, _):
        s, slots, acc, off = carry
        s = ig._drift(cfg, ig._half_kick(cfg, s, dt), dt)

        def reb(a):
            z, sl = a
            r = ig._rebuild(cfg, z)
            moved = nb.carry(z.pairs.key, r.pairs.key, *[sl[:, k] for k in range(N_SLOTS)])[:-1]
            return r, jnp.stack(moved, axis=1)

        s, slots = jax.lax.cond(ig._needs(cfg, s), reb, lambda a: a, (s, slots))
        ov_prev, bu_prev, xi_prev = s.overlap, s.budget, s.xi
        v_half, w_half = s.velocity, s.spin
        DIAG.clear()
        s = ig._forces(cfg, par, s)
        d = DIAG.pop()
        pr = s.pairs
        valid = pr.valid
        contact_now = s.overlap > 0
        was = ov_prev > 0
        ended = was & ~contact_now
        # per-disc contact counts: a contact is non-binary while either disc has another one
        c1 = contact_now.astype(float)
        cnt = jnp.zeros((cfg.n,)).at[pr.i].add(c1).at[pr.j].add(c1)
        nb_now = contact_now & ((cnt[pr.i] > 1) | (cnt[pr.j] > 1))
        flag = jnp.maximum(slots[:, 0], nb_now.astype(float))
        cl = slots[:, 1] + jnp.where(contact_now, d["work_full"] - d["work_lift"], 0.0)
        cb = slots[:, 2] + jnp.where(contact_now, d["work_lift"] - d["work"], 0.0)
        jt = slots[:, 3] + d["jt0"]
        w_own = slots[:, 4] + jnp.where(contact_now, d["work"], 0.0)
        # Q = H - W_rem(R, p) is invariant under a contact's own kicks; an outside slip change dp_ext
        # (other contacts, the frame's rotation) moves it by -R dp_ext
        p_now = d["g_ct"]
        m_t = par.law.inertia_factor * 0.5 * m / (1.0 + par.law.inertia_factor)
        dp_ext = p_now - slots[:, 5] - slots[:, 6] / m_t
        dq = slots[:, 7] + jnp.where(contact_now & was, -xi_prev * dp_ext, 0.0)
        nbf = slots[:, 0] > 0  # the class of a contact that ends now: its flag before this step
        lo = jnp.where(ended, jnp.maximum(bu_prev, 0.0), 0.0)
        und = jnp.where(ended, jnp.abs(xi_prev) / jnp.maximum(jnp.abs(slots[:, 3]), 1e-300), 0.0)
        cutc = ended & (slots[:, 1] + slots[:, 2] != 0)
        # kinetic energy of this step's full kick: own terms of each pair + cross terms
        r_ij = nb.minimum_image(s.position[pr.j] - s.position[pr.i], cfg.box)
        dist = jnp.sqrt(jnp.maximum(jnp.sum(r_ij * r_ij, -1), 1e-300))
        n = r_ij / dist[:, None]
        f_tot = s.force
        tq = s.torque
        ke_full = (0.5 * m * jnp.sum((v_half + f_tot * dt / m) ** 2) - 0.5 * m * jnp.sum(v_half**2)
                   + 0.5 * inertia * jnp.sum((w_half + tq * dt / inertia) ** 2) - 0.5 * inertia * jnp.sum(w_half**2))
        # own terms: per pair F dt . g + |F dt|^2 / m + tau dt w_sum + tau^2 dt^2 / I, from the
        # pair forces stored in d (normal + tangential)
        fpair, tpair = d["force"], d["torque"]
        g_half = v_half[pr.i] - v_half[pr.j]
        ws = w_half[pr.i] + w_half[pr.j]
        own = (jnp.sum(fpair * g_half, -1) * dt + jnp.sum(fpair**2, -1) * dt**2 / m + tpair * dt * ws
               + tpair**2 * dt**2 / inertia)
        fn_vec = jnp.sum(fpair * n, -1)[:, None] * n
        acc_n = jnp.zeros((cfg.n, 2)).at[pr.i].add(fn_vec).at[pr.j].add(-fn_vec)
        cross_total = ke_full - jnp.sum(jnp.where(valid, own, 0.0))
        cross_n = 0.5 * jnp.sum(acc_n**2) * dt**2 / m - jnp.sum(jnp.where(valid, jnp.sum(fn_vec**2, -1), 0.0)) * dt**2 / m
        kick_cut = contact_now & (d["s"] < 1.0)
        add = jnp.stack([
            jnp.sum(jnp.where(~nbf, lo, 0.0)), jnp.sum(jnp.where(nbf, lo, 0.0)),
            jnp.sum(jnp.where(ended & ~nbf, slots[:, 1], 0.0)), jnp.sum(jnp.where(ended & nbf, slots[:, 1], 0.0)),
            jnp.sum(jnp.where(ended & ~nbf, slots[:, 2], 0.0)), jnp.sum(jnp.where(ended & nbf, slots[:, 2], 0.0)),
            jnp.sum(ended & ~nbf), jnp.sum(ended & nbf), jnp.sum(cutc & ~nbf), jnp.sum(cutc & nbf),
            cross_total - cross_n, cross_n,
            jnp.sum(jnp.where(ended & ~nbf, und, 0.0)), jnp.sum(jnp.where(ended & nbf, und, 0.0)),
            jnp.sum(kick_cut), jnp.sum(contact_now),
            jnp.sum(jnp.where(ended & ~nbf, slots[:, 4], 0.0)), jnp.sum(jnp.where(ended & nbf, slots[:, 4], 0.0)),
            jnp.sum(jnp.where(ended & ~nbf, slots[:, 7], 0.0)), jnp.sum(jnp.where(ended & nbf, slots[:, 7], 0.0)),
        ])
        slots = jnp.where(contact_now[:, None], jnp.stack([flag, cl, cb, jt, w_own, p_now, d["impulse"], dq], 1), 0.0)
        s = ig._half_kick(cfg, s, dt)
        s = eqx.tree_at(lambda z: z.step, s, s.step + 1)
        return (s, slots, acc + add, jnp.sum(jnp.where(contact_now, d["off"], 0.0))), None

    n_per = plan.steps_per_sample

    @jax.jit
    def run(x, v, w):
        s = init(x, v, w, par_eq)
        s = jax.lax.fori_loop(0, plan.equilibration_steps, lambda _, z: step(z, par_eq), s)
        s = eqx.tree_at(lambda z: z.collisions, s, jnp.zeros_like(s.collisions))
        slots = jnp.zeros((spec.pair_capacity, N_SLOTS))
        acc = jnp.zeros((len(KEYS),))
        e0 = e_star(s)

        def sample(c, _):
            c, _ = jax.lax.scan(dstep, c, None, length=n_per)
            z = c[0]
            return c, jnp.concatenate([jnp.stack([e_star(z), c[3], z.collisions.astype(float),
                                                  e_star(z) - jnp.sum(jnp.maximum(z.budget, 0.0))]), c[2]])

        c, rows = jax.lax.scan(sample, (s, slots, acc, jnp.zeros(())), None, length=plan.n_samples)
        return e0, rows, c[0].overflow

    v, w = initial_velocities(scene, scene.protocol.seed)
    return run, (jnp.asarray(pos0), jnp.asarray(v), jnp.asarray(w)), plan


def _patch_pair_forces():
    """Expose the pair force and torque to the step's diagnostics (pair_forces returns them)."""
    orig = contact.pair_forces

    def pf(*a, **k):
        out = orig(*a, **k)
        if DIAG:
            DIAG[-1]["force"] = out.force
            DIAG[-1]["torque"] = out.torque
        return out

    ig.pair_forces = pf
    return orig


def gas(name, **flags):
    scene = gas_scene()
    orig = _patch_pair_forces()
    t0 = time.time()
    try:
        with variant(**flags):
            run, args, plan = make_runner(scene)
            e0, rows, overflow = (np.asarray(z) for z in run(*args))
    finally:
        ig.pair_forces = orig
    assert not overflow
    n = scene.particles.N
    e, off, coll = rows[:, 0], rows[:, 1], rows[:, 2]
    acc = {k: rows[-1, 4 + i] for i, k in enumerate(KEYS)}
    e_kin = rows[:, 3]
    de = e[-1] - e0
    normal_rest = de - (-(acc["leftover_bin"] + acc["leftover_nb"]) + acc["cross_tan"] + off[-1])
    out = {
        "flags": flags, "t_n": plan.contact_time, "dt": plan.dt, "collisions_per_particle": float(2 * coll[-1] / n),
        "dE_rel": float(de / e0), "dE_kinetic_plus_normal_rel": float(e_kin[-1] / e0 - 1.0), "max_rise_rel": float(np.max(np.diff(np.concatenate([[e0], e]))) / e0),
        "E_rel_samples": [float(x) for x in e / e0 - 1.0],
        "parts_rel": {
            "leftover_binary": float(-acc["leftover_bin"] / e0), "leftover_nonbinary": float(-acc["leftover_nb"] / e0),
            "cross_tangential": float(acc["cross_tan"] / e0), "offset_last_sample": float(off[-1] / e0),
            "normal_integrator_rest": float(normal_rest / e0), "cross_normal_cumulative": float(acc["cross_normal"] / e0),
        },
        "own_work_rel": {"binary": float(acc["W_bin"] / e0), "nonbinary": float(acc["W_nb"] / e0)},
        "Q_drift_rel": {"binary": float(acc["dQ_bin"] / e0), "nonbinary": float(acc["dQ_nb"] / e0)},
        "cuts_rel": {k: float(acc[k] / e0) for k in ("cut_lift_bin", "cut_lift_nb", "cut_brake_bin", "cut_brake_nb")},
        "contacts": {"binary": int(acc["ended_bin"]), "nonbinary": int(acc["ended_nb"]),
                     "cut_binary": int(acc["cut_contacts_bin"]), "cut_nonbinary": int(acc["cut_contacts_nb"]),
                     "kicks_cut_fraction": float(acc["kicks_cut"] / max(acc["kicks"], 1))},
        "undelivered_mean": {"binary": float(acc["undelivered_bin"] / max(acc["ended_bin"], 1)),
                             "nonbinary": float(acc["undelivered_nb"] / max(acc["ended_nb"], 1))},
        "per_collision_per_particle": float(-de / e0 / (2 * coll[-1] / n)),
        "wall_s": time.time() - t0, "load": os.getloadavg()[0],
    }
    print(name, json.dumps({k: v for k, v in out.items() if k != "E_rel_samples"}), flush=True)
    return out


def binary(name, n=4096, **flags):
    """Binary collisions at the gas's numerics over the gas's impact distribution."""
    import test_impulse_ratio as T
    from roughgas import collision
    from roughgas.simulate import stack

    scene = gas_scene()
    plan = sim.prepare([scene])
    t_n, steps = plan.contact_time, plan.steps_per_contact
    rng = np.random.default_rng(7)
    g = np.sqrt(2.0 * rng.chisquare(3, n))  # collision-rate-weighted relative speed at T = 1
    gam = np.arcsin(rng.uniform(0.0, 1.0, n))
    w = rng.normal(0.0, math.sqrt(1.0 / (T.Q * 0.25)), (n, 2))  # T_rot = 1
    ph = rng.uniform(0.0, 1.0, n)
    t0 = time.time()
    with variant(**flags):
        col = T._collider(None)
        dt = t_n / steps
        gv = g[:, None] * np.stack([np.cos(gam), np.sin(gam)], -1)
        x1 = np.tile([4.0, 5.0], (n, 1))
        pos = np.stack([x1, x1 + np.array([1.0, 0.0]) + gv * ((2.0 + ph) * dt)[:, None]], 1)
        vel = np.stack([0.5 * gv, -0.5 * gv], 1)
        law = contact.ContactLaw.from_restitution(1.0, 1.0, math.inf, t_n, 1.0, T.Q)
        params = ig.Params(stack([law] * n), jnp.zeros(n), jnp.full(n, dt), jnp.full(n, dt))
        n_steps = int(3 + 1.8 * steps)  # the tests' count: every case has separated
        v1, s1, n_a, x, _ = (np.asarray(z) for z in col(jnp.asarray(pos), jnp.asarray(vel), jnp.asarray(w), params,
                                                          jnp.asarray(n_steps)))
    done = np.linalg.norm(x[:, 1] - x[:, 0], axis=-1) > 1.0
    ke0 = 0.5 * np.sum(vel**2, axis=(-1, -2)) + 0.5 * T.Q * 0.25 * np.sum(w**2, -1)
    ke1 = 0.5 * np.sum(v1**2, axis=(-1, -2)) + 0.5 * T.Q * 0.25 * np.sum(s1**2, -1)
    rel = (ke1 - ke0) / ke0
    # the tests' pair frame: the rule at the touch normal (1, 0), the soft outcome on the separation normal
    n_in, n_out = np.tile([1.0, 0.0], (n, 1)), T._separation_normal(x, v1)
    rule = collision.CollisionRule(1.0, 1.0, math.inf, T.Q)
    rv1, rv2, rw1, rw2, _ = (np.asarray(z) for z in collision.collide(
        rule, jnp.asarray(vel[:, 0]), jnp.asarray(vel[:, 1]), jnp.asarray(w[:, 0]), jnp.asarray(w[:, 1]),
        jnp.asarray(n_in)))

    def slip(a, b, ws, nn):
        return np.sum((a - b) * np.stack([-nn[:, 1], nn[:, 0]], -1), -1) + 0.5 * ws

    g_ct = slip(vel[:, 0], vel[:, 1], w.sum(-1), n_in)
    err = (slip(v1[:, 0], v1[:, 1], s1.sum(-1), n_out) - slip(rv1, rv2, rw1 + rw2, n_in))
    # signed r_t error: soft r_t - 1 = -(g_ct'(soft) - g_ct'(rule)) / g_ct
    big = np.abs(g_ct) > 0.1 * g
    rt_err = -err[big] / g_ct[big]
    out = {
        "flags": flags, "n": n, "finished": int(done.sum()), "t_n": t_n, "steps_per_contact": steps,
        "dE_rel_mean": float(np.mean(rel[done])), "dE_rel_mean_sem": float(np.std(rel[done]) / math.sqrt(done.sum())),
        "dE_rel_gain_fraction": float(np.mean(rel[done] > 1e-12)), "dE_rel_max": float(np.max(rel[done])),
        "dE_rel_min": float(np.min(rel[done])),
        "dE_over_pair_energy_weighted": float(np.sum((ke1 - ke0)[done]) / np.sum(ke0[done])),
        "rt_error_mean": float(np.mean(rt_err)), "rt_error_sem": float(np.std(rt_err) / math.sqrt(len(rt_err))),
        "rt_error_abs_mean": float(np.mean(np.abs(rt_err))), "rt_error_positive_fraction": float(np.mean(rt_err > 0)),
        "wall_s": time.time() - t0,
    }
    print(name, json.dumps(out), flush=True)
    return out


VARIANTS = {
    # (elastic_loss.json's "gas_law" is the candidate with outside=True, measured at 58bac1a)
    "gas_law": lambda: gas("gas_law", outside=True),
    "gas_previous": lambda: gas("gas_previous"),
    "gas_previous_no_clip": lambda: gas("gas_previous_no_clip", clip=False),
    "gas_previous_full_brake": lambda: gas("gas_previous_full_brake", brake=1.0),
    "gas_previous_forfeit": lambda: gas("gas_previous_forfeit", forfeit=True),
    "gas_energy_target": lambda: gas("gas_energy_target", ecri=True),
    "binary_law": lambda: binary("binary_law"),
    "binary_law_no_clip": lambda: binary("binary_law_no_clip", clip=False),
}


def main(names):
    data = json.loads(OUT.read_text()) if OUT.exists() else {}
    commit = subprocess.run(["git", "-C", str(HERE), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    for name in names or list(VARIANTS):
        load0 = os.getloadavg()[0]
        res = VARIANTS[name]()
        res.update(commit=commit, load_start=load0, load_end=os.getloadavg()[0])
        data[name] = res
        write_bytes_atomic(OUT, (json.dumps(data, indent=1) + "\n").encode())


if __name__ == "__main__":
    main(sys.argv[1:])
