r"""Multiple time stepping for a dilute soft-sphere gas: ballistic windows, fine steps near contacts.

Between driving kicks (a *window* of n steps, length T = n dt) a disc that touches nobody
moves on a straight line, x(T) = x(0) + v T, and velocity Verlet with zero force reproduces
that exactly. So only the discs that may touch someone during the window need the fine
steps; in the paper's gas (phi = 0.34, contact time 2% of a mean free time, kicks every 2%
of it) that is ~5% of the discs, and the cost of a window is one O(N) pass plus n fine steps
of that small subsystem instead of n steps of the whole box.

The window (``window_try``), for one system:

1. Seeds: the endpoints of every candidate pair that has contact history (a spring, overlap
   or normal force), of every pair whose straight-line relative motion brings it within a
   diameter during [0, T] (closest approach of r + u t, u = v_j - v_i), and every disc with a
   non-zero force or torque.
2. Halo: a seed's velocity changes during the window by at most b_i, bounded by the largest
   contact-point speed |u| + a (|w_i| + |w_j|) of its seed pairs (a collision cannot change a
   velocity by more than the contact velocity it removes); every candidate pair whose straight-
   line closest approach is below d + (b_i + b_j) T joins with both endpoints.
3. The active discs and every candidate pair among them (capacities ``window_particles`` and
   ``window_pairs``, static) take the n velocity-Verlet steps of ``roughgas.integrator`` with
   the full contact law; the others move ballistically; the pair list is not rebuilt inside a
   window (it is rebuilt before one when the window could carry a disc past skin / 2).
4. Check, afterwards: the deviation of each active disc from its straight line is at most
   T M_i, M_i = max over the steps of |v_i - v_i(0)|; a pair that was not integrated together
   cannot have touched if its straight-line closest approach exceeds d + (M_i + M_j) T. If
   that fails for some pair, if a capacity overflowed, or if a disc moved past skin / 2 from
   the pair list's reference, the window is *redone* with n uniform steps of the whole system
   (exact, counted in ``State.fallbacks``): the result never depends on the bounds in 2.

So a window equals n uniform steps of ``roughgas.integrator`` up to round-off (the straight
line is summed once instead of n times); ``tests/test_multistep.py`` checks trajectories
against uniform stepping and the steady states against each other.

Sub-windows: a window must not carry a disc past skin / 2 from the pair list's reference (the
list is not rebuilt inside it), so when the fastest disc would travel more than
``SUB_WINDOW_REACH`` x skin / 2 in the n steps, the n steps are taken as consecutive
sub-windows of at most m = floor(SUB_WINDOW_REACH (skin / 2) / (max_i |v_i| dt)) steps, each
with its own rebuild check, fine steps and check (m from the velocities at each sub-window's
start, over the whole batch). Without them a dilute gas redid every window uniformly
(phi = 0.05, T = 8.6: the fastest of 1000 discs crossed skin / 2 in each window of 163 steps).
In the paper's gas the whole window is one sub-window (m ~ 100 > n = 20), with the same
arithmetic as an undivided window.

Units: those of ``roughgas.integrator``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from . import integrator as ig
from . import neighbors as nb

__all__ = ["window_try", "window", "batched_window", "needs_window_rebuild", "SUB_WINDOW_REACH"]

#: A sub-window lets the fastest disc travel at most this fraction of skin / 2 on its straight
#: line (module docstring): the rest is margin for the discs a collision speeds up, which the
#: check after the window would otherwise catch and redo.
SUB_WINDOW_REACH = 0.8


def _speed_bound(cfg: ig.Config, s: ig.State):
    """max_i |v_i| + a max_i |w_i|: bounds every contact-point speed / 2 [velocity]."""
    v2 = jnp.max(jnp.sum(s.velocity * s.velocity, axis=-1))
    return jnp.sqrt(v2) + cfg.radius * jnp.max(jnp.abs(s.spin))


def needs_window_rebuild(cfg: ig.Config, s: ig.State, params: ig.Params, n_steps):
    """True when a window of n_steps may carry a disc past skin / 2 from the list's reference.

    Estimate: max_i (|x_i - x_i^ref| + |v_i| T) > skin / 2, the straight-line travel; a disc
    that collides and then outruns it is caught by the check after the window, which redoes
    the window (all checks together redid 5-7 of ~950 windows in the LAMMPS peer runs).
    """
    d = nb.minimum_image(s.position - s.pairs.reference, cfg.box)
    horizon = n_steps * params.dt
    reach = jnp.sqrt(jnp.sum(d * d, axis=-1)) + jnp.sqrt(jnp.sum(s.velocity * s.velocity, axis=-1)) * horizon
    return jnp.max(reach) > 0.5 * cfg.skin


def _closest_approach(r, u, horizon):
    """min over t in [0, horizon] of |r + u t| (straight lines) [length]."""
    uu = jnp.sum(u * u, axis=-1)
    t = jnp.clip(-jnp.sum(r * u, axis=-1) / jnp.where(uu > 0, uu, 1.0), 0.0, horizon)
    m = r + u * t[:, None]
    return jnp.sqrt(jnp.sum(m * m, axis=-1))


def window_try(cfg: ig.Config, s: ig.State, params: ig.Params, n_steps: int):
    """n_steps of velocity Verlet with fine steps only for the discs that may touch (module doc).

    Returns ``(state, ok)``; ``ok`` False means the bounds or capacities did not hold and the
    state must be discarded (``window`` then redoes the steps uniformly). Requires a pair list
    valid for the whole window (``needs_window_rebuild`` False). Pure; vmap-able.
    """
    n = cfg.n
    a_cap, p_cap = cfg.window_particles, cfg.window_pairs
    dt = params.dt
    horizon = n_steps * dt
    diameter = 2.0 * cfg.radius
    p = s.pairs
    n_pairs = p.key.shape[0]
    r = nb.minimum_image(s.position[p.j] - s.position[p.i], cfg.box)
    u = s.velocity[p.j] - s.velocity[p.i]
    approach = jnp.where(p.valid, _closest_approach(r, u, horizon), jnp.inf)
    history = (s.overlap > 0) | (s.xi != 0) | (s.trial != 0) | (s.budget != 0)
    seed_pair = p.valid & ((approach < diameter) | history)
    forced = jnp.any(s.force != 0, axis=-1) | (s.torque != 0)
    contact_speed = jnp.sqrt(jnp.sum(u * u, axis=-1)) + cfg.radius * (jnp.abs(s.spin[p.i]) + jnp.abs(s.spin[p.j]))
    b_pair = jnp.where(seed_pair, contact_speed, 0.0)
    b = jnp.zeros((n,), r.dtype).at[p.i].max(b_pair, indices_are_sorted=True).at[p.j].max(b_pair)
    # a disc pushed by a force from the last step: its own contact speed is not known here
    b = jnp.where(forced, jnp.maximum(b, 2.0 * _speed_bound(cfg, s)), b)
    halo = p.valid & (approach < diameter + (b[p.i] + b[p.j]) * horizon)
    flag = (seed_pair | halo).astype(jnp.int32)
    active = (jnp.zeros((n,), jnp.int32).at[p.i].max(flag, indices_are_sorted=True).at[p.j].max(flag) > 0) | forced
    n_active = jnp.sum(active, dtype=jnp.int32)
    act_idx = nb.compact_indices(active, a_cap)  # ascending, padded with n
    slot = jnp.full((n,), a_cap, jnp.int32).at[act_idx].set(jnp.arange(a_cap, dtype=jnp.int32), mode="drop")
    pair_in = p.valid & active[p.i] & active[p.j]
    n_active_pairs = jnp.sum(pair_in, dtype=jnp.int32)
    pair_idx = nb.compact_indices(pair_in, p_cap)  # ascending, padded with n_pairs
    in_buf = pair_idx < n_pairs
    pc = jnp.minimum(pair_idx, n_pairs - 1)
    # local indices; slots are ascending in the global index, so li stays sorted; padding -> a_cap
    li = jnp.where(in_buf, slot[p.i[pc]], a_cap)
    lj = jnp.where(in_buf, slot[p.j[pc]], a_cap)
    xi = jnp.where(in_buf, s.xi[pc], 0.0)
    ov = jnp.where(in_buf, s.overlap[pc], 0.0)
    tr = jnp.where(in_buf, s.trial[pc], 0.0)
    bu = jnp.where(in_buf, s.budget[pc], 0.0)

    # the subsystem, one spare row (index a_cap) for the padding pairs
    ac = jnp.minimum(act_idx, n - 1)

    def local(x):
        return jnp.concatenate([x[ac], jnp.zeros((1,) + x.shape[1:], x.dtype)], axis=0)

    x, v, w, f, tq = (local(z) for z in (s.position, s.velocity, s.spin, s.force, s.torque))
    v0 = v
    m, inertia = cfg.mass, cfg.inertia
    law = params.law

    def fine(_, c):
        x, v, w, f, tq, xi, ov, tr, bu, dev, new, max_ov = c
        v = v + f * (0.5 * dt / m)
        w = w + tq * (0.5 * dt / inertia)
        dev = jnp.maximum(dev, jnp.sum((v - v0) ** 2, axis=-1))
        x = x + v * dt
        packed = ig.pack(x, v, w, f, tq, dt, m, inertia)
        acc, out = ig.pair_sum(cfg, law, packed, li, lj, in_buf, xi, ov, tr, dt, a_cap + 1, bu)
        f, tq = acc[:, 0:2], acc[:, 2]
        v = v + f * (0.5 * dt / m)
        w = w + tq * (0.5 * dt / inertia)
        dev = jnp.maximum(dev, jnp.sum((v - v0) ** 2, axis=-1))
        # per pair, summed / maximised once after the loop (same integers and maximum; two
        # reductions fewer per fine step)
        new = new + out.new_contact.astype(new.dtype)
        max_ov = jnp.maximum(max_ov, out.overlap)
        xi = out.xi
        bu = out.budget
        tr = jnp.where(out.overlap > 0, out.normal_trial, 0.0)
        ov = jnp.maximum(out.overlap, 0.0)
        return x, v, w, f, tq, xi, ov, tr, bu, dev, new, max_ov

    zero_n = jnp.zeros((a_cap + 1,), x.dtype)
    init = (x, v, w, f, tq, xi, ov, tr, bu, zero_n, jnp.zeros((p_cap,), s.collisions.dtype),
            jnp.zeros((p_cap,), x.dtype))
    x, v, w, f, tq, xi, ov, tr, bu, dev, new, max_ov = jax.lax.fori_loop(0, n_steps, fine, init)
    new, max_ov = jnp.sum(new, dtype=new.dtype), jnp.max(max_ov)

    def put(full, part):
        return full.at[act_idx].set(part[:a_cap], mode="drop")

    position = put(s.position + s.velocity * horizon, x)
    position = position - cfg.box * jnp.floor(position / cfg.box)
    zeros_p = jnp.zeros((n_pairs,), s.xi.dtype)
    new_state = eqx.tree_at(
        lambda z: (z.position, z.velocity, z.spin, z.force, z.torque, z.xi, z.overlap, z.trial, z.budget,
                   z.step, z.collisions, z.max_overlap, z.active_peak),
        s,
        (
            position,
            put(s.velocity, v),
            put(s.spin, w),
            put(jnp.zeros_like(s.force), f),
            put(jnp.zeros_like(s.torque), tq),
            zeros_p.at[pair_idx].set(xi, mode="drop"),
            zeros_p.at[pair_idx].set(ov, mode="drop"),
            zeros_p.at[pair_idx].set(tr, mode="drop"),
            zeros_p.at[pair_idx].set(bu, mode="drop"),
            s.step + n_steps,
            s.collisions + new,
            jnp.maximum(s.max_overlap, max_ov / diameter),
            jnp.maximum(s.active_peak, jnp.stack([n_active, n_active_pairs]).astype(s.active_peak.dtype)),
        ),
    )
    deviation = jnp.zeros((n,), x.dtype).at[act_idx].set(jnp.sqrt(dev[:a_cap]), mode="drop")
    # pairs integrated together are exact; every other pair must have stayed apart
    apart = pair_in | (approach >= diameter + (deviation[p.i] + deviation[p.j]) * horizon)
    ok = (
        (n_active <= a_cap)
        & (n_active_pairs <= p_cap)
        & jnp.all(apart)
        & ~nb.needs_rebuild(s.pairs, position, cfg.box, cfg.skin)
    )
    return new_state, ok


def _sub_window_cap(cfg: ig.Config, s: ig.State, params: ig.Params):
    """Most steps a sub-window may take: SUB_WINDOW_REACH (skin / 2) / (max_i |v_i| dt), >= 1."""
    v = jnp.sqrt(jnp.max(jnp.sum(s.velocity * s.velocity, axis=-1)))
    reach = SUB_WINDOW_REACH * 0.5 * cfg.skin
    return jnp.floor(jnp.minimum(reach / jnp.maximum(v * params.dt, 1e-300), 2.0**62))


def _sub_windows(one, cap, s: ig.State, n_steps):
    """``one(state, m)`` applied to consecutive sub-windows of m = min(left, cap(state)) steps
    until n_steps are done (``n_steps`` may be traced)."""
    left = jnp.asarray(n_steps)

    def body(c):
        z, rest = c
        m = jnp.clip(cap(z), 1, rest).astype(rest.dtype)
        return one(z, m), rest - m

    return jax.lax.while_loop(lambda c: c[1] > 0, body, (s, left))[0]


def _uniform(cfg: ig.Config, s: ig.State, params: ig.Params, n_steps: int, peak, batched: bool):
    """The redo: n_steps uniform steps from the window's start, keeping its subsystem peak."""
    step = (lambda z: ig.batched_step(cfg, z, params)) if batched else (lambda z: ig.make_stepper(cfg)[1](z, params))
    s = jax.lax.fori_loop(0, n_steps, lambda _, z: step(z), s)
    return eqx.tree_at(lambda z: (z.fallbacks, z.active_peak), s, (s.fallbacks + 1, peak))


def _window_once(cfg: ig.Config, s: ig.State, params: ig.Params, n_steps) -> ig.State:
    s = jax.lax.cond(needs_window_rebuild(cfg, s, params, n_steps), lambda z: ig._rebuild(cfg, z), lambda z: z, s)
    new, ok = window_try(cfg, s, params, n_steps)
    return jax.lax.cond(ok, lambda: new, lambda: _uniform(cfg, s, params, n_steps, new.active_peak, batched=False))


def window(cfg: ig.Config, s: ig.State, params: ig.Params, n_steps: int) -> ig.State:
    """n_steps for one system: windows (sub-windows, module docstring) when their bounds hold,
    each redone with uniform steps otherwise."""
    return _sub_windows(lambda z, m: _window_once(cfg, z, params, m), lambda z: _sub_window_cap(cfg, z, params),
                        s, n_steps)


def batched_window(cfg: ig.Config, s: ig.State, params: ig.Params, n_steps: int) -> ig.State:
    """``window`` for a batch (leading axis): rebuilds and the uniform redo decided for the batch.

    The ``cond``s sit outside ``vmap`` (inside it both branches would run every window); a redo
    repeats the (sub-)window for every scene of the batch, each counting one fallback. The
    sub-window length is the batch's smallest.
    """

    def once(s, m):
        need = jnp.any(jax.vmap(lambda z, q: needs_window_rebuild(cfg, z, q, m))(s, params))
        s = jax.lax.cond(need, jax.vmap(lambda z: ig._rebuild(cfg, z)), lambda z: z, s)
        new, ok = jax.vmap(lambda z, q: window_try(cfg, z, q, m))(s, params)
        return jax.lax.cond(jnp.all(ok), lambda: new, lambda: _uniform(cfg, s, params, m, new.active_peak, batched=True))

    def cap(s):
        return jnp.min(jax.vmap(lambda z, q: _sub_window_cap(cfg, z, q))(s, params))

    return _sub_windows(once, cap, s, n_steps)
