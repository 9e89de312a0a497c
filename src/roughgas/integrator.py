r"""The functional core of the soft-sphere engine: ``make_stepper(config) -> (init, step)``.

Equations of motion of N discs (mass m, radius a, I = q m a^2) in a periodic box of side L:

    m dv_i/dt = sum_j F_ij,        I dw_i/dt = sum_j a F_t,ij        (``roughgas.contact``)

integrated by velocity Verlet (kick dt/2, drift dt, forces, kick dt/2), with the tangential
history of each contact (``roughgas.contact``: the Cundall-Strack spring xi, integrated like a
position, xi += g_ct dt with half-step velocities; or the impulse_ratio law's tangential
impulse still to deliver and work budget) carried per pair.
Velocity Verlet is symplectic and second order for the conservative part (the elastic gas
conserves energy without drift, ``test_simulate.py``) and needs one force evaluation per step;
the dashpot uses the predicted velocity v(t + dt) ~ v(t + dt/2) + F(t) dt / (2m). With the
onset/end corrections of ``pair_forces`` the measured restitution is second-order accurate in
dt / t_n: |r_n - target| <= 1.4e-2 (r_n = 0.1), 3.4e-3 (0.9) at 20 steps per contact, averaged
over collision phase -8.5e-3 and -1.0e-3; below 1e-3 for every r_n >= 0.1 at 64 steps.

Driving: every ``kick_interval`` steps (interval dt_dr = kick_interval dt) each velocity gets
dv = xi0 sqrt(dt_dr) N(0, 1) per component minus the mean kick (momentum conserved), so T_tr
gains m xi0^2 (1 - 1/N) per unit time on average and shows a saw-tooth of relative height
m xi0^2 dt_dr / T_tr between kicks; samples are taken right after a kick. Kicks every step would
be exact white noise but drawing 2N normals costs ~5x a force step on CPU.

State is a pytree (``State``); the static numerics (box, dt, capacities) are a hashable
``Config``; the traced parameters that may differ between scenes of a batch are ``Params``
(contact law and xi0). ``step`` advances one system; ``batched_step`` advances a batch with the
neighbour-list rebuild decided once for the batch (a ``lax.cond`` outside ``vmap``, so a batch
never pays for a rebuild on every step).

Units: package default (diameter, particle mass, k_B = 1); times in the scene's time unit.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp

from . import neighbors as nb
from ._rng import normals
from .contact import TANGENTIAL_MODELS, ContactLaw, pair_forces

__all__ = ["Config", "Params", "State", "make_stepper", "batched_step", "kick", "observables", "energy"]


@dataclasses.dataclass(frozen=True)
class Config:
    """Static numerics of a run (hashable; a new Config means a new compilation).

    Attributes:
        spec: the neighbour-list sizes (box, cutoff, capacities).
        radius, mass, inertia_factor: a, m, q.
        skin: neighbour-list skin [length].
        local_cells: cells per side for the local temperature (coarse-graining grid).
        active_capacity: size of the buffer of active (touching) pairs that get the full
            contact law each step; 0 evaluates every candidate pair.
        window_particles, window_pairs: capacities of the subsystem that takes fine steps
            in a ``roughgas.multistep`` window (0: uniform stepping only).
    """

    spec: nb.NeighborSpec
    radius: float
    mass: float
    inertia_factor: float
    skin: float
    local_cells: int = 1
    active_capacity: int = 0
    window_particles: int = 0
    window_pairs: int = 0

    @property
    def n(self) -> int:
        return self.spec.n_particles

    @property
    def box(self) -> float:
        return self.spec.box

    @property
    def inertia(self) -> float:
        return self.inertia_factor * self.mass * self.radius**2


class Params(eqx.Module):
    """Traced per-scene parameters (a new value never recompiles).

    Attributes:
        law: the contact law.
        xi0: driving amplitude [velocity / sqrt(time)].
        dt: time step [time] (equal across a batch: the batch steps in lockstep).
        kick_dt: time between driving kicks, dt_dr = kick_interval dt [time].
    """

    law: ContactLaw
    xi0: jnp.ndarray = eqx.field(converter=jnp.asarray)
    dt: jnp.ndarray = eqx.field(converter=jnp.asarray)
    kick_dt: jnp.ndarray = eqx.field(converter=jnp.asarray)


class State(eqx.Module):
    """Everything that evolves (a pytree; save it to checkpoint).

    Attributes:
        position (N, 2) in [0, L); velocity (N, 2); spin (N,) about z.
        force (N, 2), torque (N,): at the current positions (velocity Verlet).
        pairs: the candidate-pair list; xi (P,), budget (P,), overlap (P,): per-pair tangential
            history (``roughgas.contact``: spring or tangential impulse still to deliver, work budget), overlap
            (contact: overlap > 0) and unclipped normal force ``trial``, carried across
            rebuilds by pair key.
        step: steps since the last ``reset``; collisions: new contacts since then.
        max_overlap: largest overlap / diameter since the last ``clear_flags``.
        overflow: some rebuild overflowed since the last ``clear_flags``.
        rebuilds: neighbour-list rebuilds since the start.
        fallbacks: ``roughgas.multistep`` windows redone with uniform steps.
        active_peak: (2,) most discs and pairs a window put into its fine-step subsystem.
    """

    position: jnp.ndarray
    velocity: jnp.ndarray
    spin: jnp.ndarray
    force: jnp.ndarray
    torque: jnp.ndarray
    pairs: nb.PairList
    xi: jnp.ndarray
    overlap: jnp.ndarray
    trial: jnp.ndarray
    budget: jnp.ndarray
    step: jnp.ndarray
    collisions: jnp.ndarray
    max_overlap: jnp.ndarray
    overflow: jnp.ndarray
    rebuilds: jnp.ndarray
    fallbacks: jnp.ndarray
    active_peak: jnp.ndarray


def pair_sum(cfg: Config, law: ContactLaw, packed, pi, pj, valid, xi_prev, ov_prev, tr_prev, dt, n_rows: int,
             bu_prev=0.0):
    """Contact law on the pairs (pi, pj) of ``packed`` and the per-particle sums.

    ``packed`` rows are [x, y, v_pred x, v_pred y, w_pred, v_half x, v_half y, w_half] (one
    gather per pair end). ``pi`` must be sorted (XLA's sorted scatter is ~2.5x faster on CPU);
    padding pairs (``valid`` False) add exact zeros. Returns ``(acc, out)``: acc (n_rows, 3)
    = [F_x, F_y, torque] per particle, out the ``PairForces`` of the pairs.
    """
    a = packed[pi]
    b = packed[pj]
    r_ij = nb.minimum_image(b[:, 0:2] - a[:, 0:2], cfg.box)
    out = pair_forces(law, r_ij, a[:, 2:4] - b[:, 2:4], a[:, 5:7] - b[:, 5:7], a[:, 7] + b[:, 7],
                      xi_prev, ov_prev, tr_prev, cfg.radius, dt, valid, bu_prev)
    contrib = jnp.concatenate([out.force, out.torque[:, None]], axis=1)
    other = jnp.concatenate([-out.force, out.torque[:, None]], axis=1)
    acc = jnp.zeros((n_rows, 3), packed.dtype).at[pi].add(contrib, indices_are_sorted=True).at[pj].add(other)
    return acc, out


def pack(position, velocity, spin, force, torque, dt, mass, inertia):
    """Rows [x, y, v_pred, w_pred, v_half, w_half] for ``pair_sum``.

    ``velocity``/``spin`` are the half-step values; the dashpot uses the prediction
    v(t + dt) ~ v(t + dt/2) + F(t) dt / (2m).
    """
    v_pred = velocity + force * (0.5 * dt / mass)
    w_pred = spin + torque * (0.5 * dt / inertia)
    return jnp.concatenate([position, v_pred, w_pred[:, None], velocity, spin[:, None]], axis=1)


def _forces(cfg: Config, params: Params, s: State, count: bool = True) -> State:
    """Forces at the current positions; s.velocity/s.spin are the half-step values.

    With ``cfg.active_capacity`` > 0 only the *active* candidate pairs (overlapping now, or at
    the previous step: a contact that just ended still needs its end correction and history
    reset) get the full contact law; they are found by a distance test on all P pairs and
    compacted into a buffer of that size (overflow sets ``state.overflow``). At phi = 0.34
    about 0.3% of the candidate pairs are active, so this skips most of the arithmetic,
    gathers and scatters. Inactive pairs have xi = overlap = trial = 0 by construction.
    """
    p = s.pairs
    dt = params.dt
    packed = pack(s.position, s.velocity, s.spin, s.force, s.torque, dt, cfg.mass, cfg.inertia)
    n_pairs = p.key.shape[0]
    overflow = s.overflow
    if cfg.active_capacity > 0:
        d_all = nb.minimum_image(s.position[p.j] - s.position[p.i], cfg.box)
        touching = p.valid & (jnp.sum(d_all * d_all, axis=-1) < (2.0 * cfg.radius) ** 2)
        act = touching | (s.overlap > 0)
        idx = nb.compact_indices(act, cfg.active_capacity)
        overflow = overflow | (jnp.sum(act) > cfg.active_capacity)
        in_buf = idx < n_pairs
        pi, pj = p.i[idx], p.j[idx]  # clamped for padding entries (masked below); pi sorted
        valid = in_buf & p.valid[idx]
        xi_prev = jnp.where(in_buf, s.xi[idx], 0.0)
        ov_prev = jnp.where(in_buf, s.overlap[idx], 0.0)
        tr_prev = jnp.where(in_buf, s.trial[idx], 0.0)
        bu_prev = jnp.where(in_buf, s.budget[idx], 0.0)
    else:
        pi, pj, valid = p.i, p.j, p.valid
        xi_prev, ov_prev, tr_prev, bu_prev = s.xi, s.overlap, s.trial, s.budget
    acc, out = pair_sum(cfg, params.law, packed, pi, pj, valid, xi_prev, ov_prev, tr_prev, dt, cfg.n, bu_prev)
    new = jnp.sum(out.new_contact, dtype=s.collisions.dtype) if count else jnp.zeros((), s.collisions.dtype)
    if cfg.active_capacity > 0:
        # padding entries carry index n_pairs: out of bounds, dropped by the scatter
        zeros = jnp.zeros((n_pairs,), s.xi.dtype)
        xi = zeros.at[idx].set(out.xi, mode="drop")
        ov = zeros.at[idx].set(jnp.maximum(out.overlap, 0.0), mode="drop")
        tr = zeros.at[idx].set(jnp.where(out.overlap > 0, out.normal_trial, 0.0), mode="drop")
        bu = zeros.at[idx].set(out.budget, mode="drop")
    else:
        xi, ov, tr = out.xi, jnp.maximum(out.overlap, 0.0), jnp.where(out.overlap > 0, out.normal_trial, 0.0)
        bu = out.budget
    return eqx.tree_at(
        lambda z: (z.force, z.torque, z.xi, z.overlap, z.trial, z.budget, z.collisions, z.max_overlap, z.overflow),
        s,
        (
            acc[:, 0:2],
            acc[:, 2],
            xi,
            ov,
            tr,
            bu,
            s.collisions + new,
            jnp.maximum(s.max_overlap, jnp.max(out.overlap) / (2.0 * cfg.radius)),
            overflow,
        ),
    )


def _half_kick(cfg: Config, s: State, dt) -> State:
    h = 0.5 * dt
    return eqx.tree_at(
        lambda z: (z.velocity, z.spin),
        s,
        (s.velocity + s.force * (h / cfg.mass), s.spin + s.torque * (h / cfg.inertia)),
    )


def _drift(cfg: Config, s: State, dt) -> State:
    x = s.position + s.velocity * dt
    x = x - cfg.box * jnp.floor(x / cfg.box)
    return eqx.tree_at(lambda z: z.position, s, x)


def _rebuild(cfg: Config, s: State) -> State:
    new = nb.build(cfg.spec, s.position)
    # pairs with history are touching (or just ended): bounded by the active-pair buffer or a
    # window's subsystem; an overflow re-allocates like any other
    cap = max(cfg.active_capacity, cfg.window_pairs) if cfg.active_capacity > 0 else None
    xi, overlap, trial, budget, lost = nb.carry(s.pairs.key, new.key, s.xi, s.overlap, s.trial, s.budget, capacity=cap)
    return eqx.tree_at(
        lambda z: (z.pairs, z.xi, z.overlap, z.trial, z.budget, z.overflow, z.rebuilds),
        s,
        (new, xi, overlap, trial, budget, s.overflow | new.overflow | lost, s.rebuilds + 1),
    )


def _needs(cfg: Config, s: State):
    return nb.needs_rebuild(s.pairs, s.position, cfg.box, cfg.skin)


def make_stepper(cfg: Config):
    """``(init, step)`` for one system (pure functions, jit them; ``cfg`` is static).

    ``init(position, velocity, spin, params) -> State`` builds the pair list and forces.
    ``step(state, params) -> State`` advances by dt (rebuilding the list when needed).
    Under a user ``vmap`` the rebuild ``cond`` becomes a select that rebuilds every step:
    use ``batched_step`` for batches.
    """

    def init(position, velocity, spin, params: Params) -> State:
        position = jnp.asarray(position)
        dtype = position.dtype
        pairs = nb.build(cfg.spec, position)
        p = cfg.spec.pair_capacity
        s = State(
            position=position,
            velocity=jnp.asarray(velocity, dtype),
            spin=jnp.asarray(spin, dtype),
            force=jnp.zeros((cfg.n, 2), dtype),
            torque=jnp.zeros((cfg.n,), dtype),
            pairs=pairs,
            xi=jnp.zeros((p,), dtype),
            overlap=jnp.zeros((p,), dtype),
            trial=jnp.zeros((p,), dtype),
            budget=jnp.zeros((p,), dtype),
            step=jnp.zeros((), jnp.int64),
            collisions=jnp.zeros((), jnp.int64),
            max_overlap=jnp.zeros((), dtype),
            overflow=pairs.overflow,
            rebuilds=jnp.zeros((), jnp.int64),
            fallbacks=jnp.zeros((), jnp.int64),
            active_peak=jnp.zeros((2,), jnp.int32),
        )
        return _forces(cfg, params, s, count=False)

    def step(s: State, params: Params) -> State:
        s = _drift(cfg, _half_kick(cfg, s, params.dt), params.dt)
        s = jax.lax.cond(_needs(cfg, s), lambda z: _rebuild(cfg, z), lambda z: z, s)
        s = _half_kick(cfg, _forces(cfg, params, s), params.dt)
        return eqx.tree_at(lambda z: z.step, s, s.step + 1)

    return init, step


def batched_step(cfg: Config, s: State, params: Params) -> State:
    """One step of a batch (leading axis on every leaf of ``s`` and ``params``)."""
    s = jax.vmap(lambda z, q: _drift(cfg, _half_kick(cfg, z, q.dt), q.dt))(s, params)
    need = jnp.any(jax.vmap(lambda z: _needs(cfg, z))(s))
    s = batched_rebuild_if(cfg, need, s)
    s = jax.vmap(lambda z, q: _half_kick(cfg, _forces(cfg, q, z), q.dt))(s, params)
    return eqx.tree_at(lambda z: z.step, s, s.step + 1)


def batched_rebuild_if(cfg: Config, need, s: State) -> State:
    """Rebuild every pair list of a batch when ``need`` (one ``cond`` for the batch).

    The cond carries only what a rebuild changes (copying the whole state costs ~1/3 step).
    """
    part = (s.pairs, s.xi, s.overlap, s.trial, s.budget, s.overflow, s.rebuilds)

    def rebuild(pos, part):
        z = eqx.tree_at(lambda z: (z.pairs, z.xi, z.overlap, z.trial, z.budget, z.overflow, z.rebuilds), s, part)
        z = eqx.tree_at(lambda z: z.position, z, pos)
        r = jax.vmap(lambda y: _rebuild(cfg, y))(z)
        return (r.pairs, r.xi, r.overlap, r.trial, r.budget, r.overflow, r.rebuilds)

    part = jax.lax.cond(need, rebuild, lambda pos, part: part, s.position, part)
    return eqx.tree_at(lambda z: (z.pairs, z.xi, z.overlap, z.trial, z.budget, z.overflow, z.rebuilds), s, part)


def kick(cfg: Config, s: State, params: Params, key) -> State:
    """Driving kick: v += xi0 sqrt(dt_dr) (N(0,1) - mean) per component (dt_dr = params.kick_dt).

    The normals come from ``roughgas._rng`` (SplitMix64 + Box-Muller, ~10x cheaper than
    ``jax.random.normal`` here) keyed by ``key``.
    """
    dv = normals(key, (cfg.n, 2)).astype(s.velocity.dtype)
    dv = dv - jnp.mean(dv, axis=0)
    amp = params.xi0 * jnp.sqrt(params.kick_dt)
    return eqx.tree_at(lambda z: z.velocity, s, s.velocity + amp * dv)


def observables(cfg: Config, s: State, params: Params | None = None) -> dict:
    """T_tr = m <|v - V_cm|^2>/2, T_rot = I <w^2>, T_tr_local, collisions, momentum (one system).

    T_tr_local: temperature relative to the local mean flow on a ``local_cells`` x
    ``local_cells`` grid, m sum |v - u_cell|^2 / (2 (N - M)) with M the occupied cells (one
    velocity per cell and component is spent on its mean).
    """
    v = s.velocity
    m = cfg.mass
    dv = v - jnp.mean(v, axis=0)
    n = cfg.n
    t_tr = 0.5 * m * jnp.sum(dv * dv) / n
    t_rot = cfg.inertia * jnp.mean(s.spin**2)
    lc = cfg.local_cells
    c = jnp.clip(jnp.floor(s.position / (cfg.box / lc)).astype(jnp.int32), 0, lc - 1)
    cid = c[:, 0] * lc + c[:, 1]
    cnt = jnp.zeros((lc * lc,), v.dtype).at[cid].add(1.0)
    vs = jnp.zeros((lc * lc, 2), v.dtype).at[cid].add(v)
    u = vs / jnp.maximum(cnt, 1.0)[:, None]
    r = v - u[cid]
    occupied = jnp.sum(cnt > 0)
    t_loc = 0.5 * m * jnp.sum(r * r) / jnp.maximum(n - occupied, 1)
    out = {"T_tr": t_tr, "T_rot": t_rot, "T_tr_local": t_loc, "collisions": s.collisions, "momentum": m * jnp.sum(v, axis=0)}
    if params is not None:
        out["E_elastic"] = energy(cfg, params, s)["elastic"] / n
    return out


def energy(cfg: Config, params: Params, s: State) -> dict:
    """Kinetic (translational, rotational) and elastic energies, total momentum (one system).

    Elastic: k_n delta^2 / 2 per contact plus the tangential part [energy]: k_t xi^2 / 2 for
    the Cundall-Strack springs, max(H, 0) (the energy a contact may still return) for the
    impulse_ratio law (``roughgas.contact``). kinetic + elastic never increases through the
    tangential forces of either law (up to the integrator's error).
    """
    p = s.pairs
    r_ij = nb.minimum_image(s.position[p.j] - s.position[p.i], cfg.box)
    delta = jnp.where(p.valid, 2.0 * cfg.radius - jnp.sqrt(jnp.sum(r_ij * r_ij, axis=-1)), 0.0)
    delta = jnp.maximum(delta, 0.0)
    law = params.law
    spring = 0.5 * law.tangential_stiffness * jnp.sum(s.xi**2)
    stored = jnp.sum(jnp.maximum(s.budget, 0.0))
    if law.compiled_model == "cundall_strack":
        e_tan = spring
    elif law.compiled_model == "impulse_ratio":
        e_tan = stored
    else:  # a batch mixing the laws (contact.MIXED_MODELS)
        e_tan = jnp.where(law.tangential_model == TANGENTIAL_MODELS.index("impulse_ratio"), stored, spring)
    e_el = 0.5 * law.normal_stiffness * jnp.sum(delta**2) + e_tan
    return {
        "kinetic_translational": 0.5 * cfg.mass * jnp.sum(s.velocity**2),
        "kinetic_rotational": 0.5 * cfg.inertia * jnp.sum(s.spin**2),
        "elastic": e_el,
        "momentum": cfg.mass * jnp.sum(s.velocity, axis=0),
    }
