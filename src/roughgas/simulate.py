r"""Soft-sphere simulation of a scene: the paper's protocol, run in compiled chunks.

``run(scene)`` and ``run_batch(scenes)`` return ``roughgas.output.RunResult`` (t = 0 when
inelasticity, friction and driving start). The physics is in ``roughgas.contact`` (contact
law) and ``roughgas.integrator`` (velocity Verlet, kicks); this module chooses the numerics,
prepares the initial state and drives the host loop.

Protocol (Cafiero & Luding): N discs on a lattice in the periodic box, Gaussian velocities
from the seed rescaled to exactly ``initial_temperature`` (zero total momentum), spins from
``initial_spin_temperature``; run for ``equilibration_time`` as an elastic smooth gas (r_n = 1,
r_t^m = -1, no driving, same stiffness); at t = 0 switch to (r_n, r_t^m, mu), turn on the kicks
and start counting collisions (new contacts) and sampling every ``sample_interval``.

Numerics ([numerics] in the scene; None = the default below; the benchmark in
benchmarks/simulator/ measures error against cost and is what justifies these choices):

- contact_time t_n = min(0.02 / nu(T_ref), 0.01 d sqrt(m / T_ref)) with nu the Enskog
  collision frequency (PHYSICS.md) and T_ref the larger of initial_temperature and the MF
  steady T_tr^eq: a contact lasts 2% of a mean free time, and a pair approaching at the
  7-sigma relative speed of a run's fastest collisions (7.4 sqrt(T/m)) overlaps by at most
  ~2.4% of d (the run stops at 5%).
- steps_per_contact 20 (dt = t_n / 20): restitution errors of binary collisions 1e-3 (r_n = 0.9)
  averaged over collision phase (``roughgas.integrator``). Fewer than 5 is refused: velocity
  Verlet needs w0 dt < 2 to be stable, and at 10 steps r_n is already off by ~2%.
  The dashpot must also satisfy beta dt <= 0.5 (refused otherwise; matters for r_n < 0.2).
  dt is then lowered so that sample_interval is a whole number of kick intervals.
- kick interval: the largest number of steps with k dt <= 0.02 / nu(T_ref) (kicks 50 times
  per mean free time; the saw-tooth of T_tr is 2 gamma nu dt_dr ~ 0.3% high at phi = 0.34).
- stepping "windowed" (``roughgas.multistep``): each kick interval is one window in which only
  the discs that may touch take the fine steps (~4% of them at phi = 0.34) and the rest fly
  straight; a window equals kick_interval uniform steps up to round-off (its bounds are
  checked after it, a failed check redoes it uniformly, counted in info["window_fallbacks"]).
  At N = 11025, phi = 0.34 it costs ~1/3 of uniform stepping per unit of simulated time
  (benchmarks/simulator). The subsystem holds 0.06 N + 64 discs and as many pairs, grown
  after a chunk whose windows overflowed; if more than half the discs need fine steps the run
  continues uniformly (info["stepping"] says so). "uniform": every disc every step.
- skin 0.45 d with windowed stepping (N = 11025: 76 instead of 119 rebuilds per 11400 steps,
  +10% speed; 0.6 d is slower again), 0.3 d with uniform stepping; neighbour capacity 1.5 x the pairs found (at least an estimate from the
  density), grown by 1.5 on overflow (the chunk is then repeated); the buffer of active
  (touching) pairs that get the full contact law each step holds 0.04 N + 64 pairs (about
  4x the contacts at the default t_n), doubled on overflow; chunk_time duration / 20 (at
  least one sample); checkpoint_interval: every chunk when a checkpoint_dir is given.
  Equilibration is not checkpointed (a run interrupted there restarts from the lattice).
- dtype float64 (float32 is refused, not measured: it resolves positions to 6e-8 L, which in
  a paper-size box (L = 180 d) is 2.5% of one step's displacement v dt and 0.3% of a typical
  overlap, so energy would drift step by step).

Failures stop the run with ``SimulationError`` (a ParameterError: the fix is a parameter):
an overlap beyond 5% of the diameter, a non-finite value, or capacity that cannot be found.
"""

from __future__ import annotations

import io as _io
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from . import integrator as ig
from ._config import JIT_OPTIONS
from . import multistep as ms
from . import neighbors as nb
from ._validate import ParameterError
from .contact import ContactLaw, contact_duration_factor, damping_ratio_from_restitution
from .io import write_bytes_atomic
from .output import RunResult

__all__ = ["run", "run_batch", "SimulationError", "prepare", "lattice", "MAX_OVERLAP", "MIN_STEPS_PER_CONTACT"]

#: Overlap / diameter at which a run stops.
MAX_OVERLAP = 0.05
#: Fewest time steps per contact accepted.
MIN_STEPS_PER_CONTACT = 5.0
#: Largest beta dt (dashpot rate times step) accepted.
MAX_DAMPING_STEP = 0.5
DEFAULT_STEPS_PER_CONTACT = 20.0
DEFAULT_CONTACT_FRACTION = 0.02  # t_n in mean free times
DEFAULT_OVERLAP_SCALE = 0.01  # t_n sqrt(T/m) / d
DEFAULT_KICK_FRACTION = 0.02  # kick interval in mean free times
DEFAULT_SKIN = 0.3  # diameters (uniform stepping)
DEFAULT_SKIN_WINDOWED = 0.45  # diameters: rebuilds cost more than a window's O(P) pass there
DEFAULT_CHUNKS = 20
DEFAULT_ACTIVE_FRACTION = 0.04  # active-pair buffer per particle
DEFAULT_WINDOW_FRACTION = 0.06  # fine-step subsystem of a window, discs (and pairs) per particle
MAX_WINDOW_FRACTION = 0.5  # beyond this share of discs in fine steps a run steps uniformly

#: Incremented each time a chunk function is traced (tests check that runs do not recompile).
TRACE_COUNT = {"advance": 0, "equilibrate": 0}


class SimulationError(ParameterError):
    """A run stopped because its numerics failed (overlap too large, NaN); names the cause."""


# ----------------------------------------------------------------------------- numerics


def _mean_free_time(scene, temperature: float) -> float:
    from .meanfield import MeanFieldParams, collision_frequency

    p = scene.particles
    mf = MeanFieldParams(0.9, 0.0, math.inf, p.area_fraction, 1.0, p.diameter, p.mass, p.inertia_factor)
    return 1.0 / float(collision_frequency(mf, temperature))


def _reference_temperature(scene) -> float:
    from .meanfield import steady_state

    t_init = scene.protocol.initial_temperature
    t_eq = float(steady_state(scene.meanfield_params, "paper").T_tr_eq)  # inf/nan: no steady state
    return max(t_init, t_eq) if math.isfinite(t_eq) else t_init


def default_contact_time(scene) -> float:
    """t_n = min(0.02 t_mf(T_ref), 0.01 d sqrt(m / T_ref)) [time] (module docstring)."""
    p = scene.particles
    t_ref = _reference_temperature(scene)
    return min(DEFAULT_CONTACT_FRACTION * _mean_free_time(scene, t_ref), DEFAULT_OVERLAP_SCALE * p.diameter * math.sqrt(p.mass / t_ref))


@dataclass(frozen=True)
class Plan:
    """Host-side numerics of a run (shared by every scene of a batch)."""

    cfg_partial: dict
    contact_time: float
    steps_per_contact: float
    dt: float
    kick_interval: int
    steps_per_sample: int
    n_samples: int
    equilibration_steps: int
    samples_per_chunk: int
    checkpoint_every: int
    skin: float
    neighbor_capacity: float | None
    local_cells: int
    mean_free_time: float
    stepping: str = "windowed"


def prepare(scenes) -> Plan:
    """Choose the numerics for a list of scenes that share N and numerics (host-side).

    Raises ParameterError for a time step too large for the contact (naming steps_per_contact
    and contact_time) or scenes that cannot be batched.
    """
    s0 = scenes[0]
    p, num, pr = s0.particles, s0.numerics, s0.protocol
    for s in scenes[1:]:
        if s.particles != p or s.numerics != num:
            raise ParameterError("run_batch: every scene needs the same [particles] and [numerics]")
        a, b = s.protocol, pr
        if (a.duration, a.sample_interval, a.equilibration_time, a.initial_temperature, a.initial_spin_temperature) != (
            b.duration, b.sample_interval, b.equilibration_time, b.initial_temperature, b.initial_spin_temperature
        ):
            raise ParameterError("run_batch: scenes may differ only in [collision], [driving] xi0 and [protocol] seed")
    if num.dtype != "float64":
        raise ParameterError(
            f"[numerics] dtype = {num.dtype!r}: the soft-sphere engine runs in float64 only "
            "(float32 resolves positions to 6e-8 L: in a paper-size box, L = 180 d, that is 2.5% of one "
            "step's displacement and 0.3% of a typical overlap)"
        )
    t_n = num.contact_time if num.contact_time is not None else min(default_contact_time(s) for s in scenes)
    spc = num.steps_per_contact if num.steps_per_contact is not None else DEFAULT_STEPS_PER_CONTACT
    if spc < MIN_STEPS_PER_CONTACT:
        raise ParameterError(
            f"[numerics] steps_per_contact = {spc:g} is below {MIN_STEPS_PER_CONTACT:g}: the time step "
            f"dt = contact_time / steps_per_contact = {t_n / spc:.3g} is too large for the contact "
            f"(contact_time = {t_n:.3g}); raise steps_per_contact"
        )
    for s in scenes:
        r_n = s.collision.normal_restitution
        zeta = float(damping_ratio_from_restitution(max(r_n, 1e-3)))
        beta_dt = zeta * float(contact_duration_factor(zeta)) / spc
        if beta_dt > MAX_DAMPING_STEP:
            need = zeta * float(contact_duration_factor(zeta)) / MAX_DAMPING_STEP
            raise ParameterError(
                f"[numerics] steps_per_contact = {spc:g} is too few for normal_restitution = {r_n:g}: "
                f"the dashpot needs beta dt <= {MAX_DAMPING_STEP}, i.e. steps_per_contact >= {need:.3g}"
            )
    dt0 = t_n / spc
    t_ref = max(_reference_temperature(s) for s in scenes)
    t_mf = _mean_free_time(s0, t_ref)
    k = max(1, int(math.floor(DEFAULT_KICK_FRACTION * t_mf / dt0)))
    k = min(k, max(1, int(math.floor(pr.sample_interval / dt0))))
    sps = k * max(1, int(math.ceil(pr.sample_interval / (k * dt0) - 1e-9)))
    dt = pr.sample_interval / sps
    n_samples = int(round(pr.duration / pr.sample_interval))
    chunk_time = num.chunk_time if num.chunk_time is not None else pr.duration / DEFAULT_CHUNKS
    spch = max(1, int(round(chunk_time / pr.sample_interval)))
    ck = num.checkpoint_interval
    ck_every = max(1, int(round(ck / (spch * pr.sample_interval)))) if ck is not None else 1
    default_skin = DEFAULT_SKIN_WINDOWED if num.stepping == "windowed" else DEFAULT_SKIN
    skin = (num.skin if num.skin is not None else default_skin) * p.diameter
    box = p.box_length
    n_density = p.N / box**2
    side = math.sqrt(16.0 / n_density)  # ~16 particles per coarse-graining cell
    local = max(1, int(box // side))
    return Plan(
        cfg_partial=dict(radius=0.5 * p.diameter, mass=p.mass, inertia_factor=p.inertia_factor, skin=skin),
        contact_time=t_n,
        steps_per_contact=t_n / dt,
        dt=dt,
        kick_interval=k,
        steps_per_sample=sps,
        n_samples=n_samples,
        equilibration_steps=int(round(pr.equilibration_time / dt)),
        samples_per_chunk=spch,
        checkpoint_every=ck_every,
        skin=skin,
        neighbor_capacity=num.neighbor_capacity,
        local_cells=local,
        mean_free_time=t_mf,
        stepping=num.stepping,
    )


def lattice(n: int, box: float, diameter: float) -> np.ndarray:
    """n positions on a rectangular lattice with alternate rows shifted by half a spacing.

    Raises ParameterError if two centres would be closer than a diameter.
    """
    nx = int(math.ceil(math.sqrt(n)))
    ny = int(math.ceil(n / nx))
    dx, dy = box / nx, box / ny
    min_dist = min(dx, dy, math.hypot(0.5 * dx, dy)) if ny > 1 else dx
    if min_dist < diameter * 1.0001:
        raise ParameterError(
            f"[particles] area_fraction is too high for a lattice start with N = {n} "
            f"(nearest centres {min_dist:.4g} < diameter {diameter:g})"
        )
    k = np.arange(n)
    row, col = k // nx, k % nx
    x = (col + 0.5 + 0.5 * (row % 2)) * dx
    y = (row + 0.5) * dy
    return np.stack([x % box, y], axis=1)


def _initial_velocities(scene, seed: int):
    p, pr = scene.particles, scene.protocol
    key = jax.random.PRNGKey(seed)
    k_v, k_w = jax.random.split(jax.random.fold_in(key, 0))
    v = np.array(jax.random.normal(k_v, (p.N, 2)))
    v -= v.mean(axis=0)
    v *= math.sqrt(pr.initial_temperature / (0.5 * p.mass * np.sum(v * v) / p.N))
    inertia = p.inertia_factor * p.mass * (0.5 * p.diameter) ** 2
    w = np.zeros(p.N)
    if pr.initial_spin_temperature > 0:
        w = np.array(jax.random.normal(k_w, (p.N,)))
        w *= math.sqrt(pr.initial_spin_temperature / (inertia * np.mean(w * w)))
    return v, w


def _drive_key(seed: int):
    return jax.random.fold_in(jax.random.PRNGKey(seed), 1)


# ----------------------------------------------------------------------------- compiled chunks

_COMPILED: dict = {}


def _stack(trees):
    return jax.tree_util.tree_map(lambda *x: jnp.stack([jnp.asarray(v) for v in x]), *trees)


def _steps(cfg: ig.Config, s, params, n_steps):
    """n_steps uniform steps of a batch."""
    return jax.lax.fori_loop(0, n_steps, lambda _, z: ig.batched_step(cfg, z, params), s)


def _window(cfg: ig.Config, s, params, n_steps):
    """n_steps of a batch: one multistep window, or uniform steps (window capacity 0)."""
    if cfg.window_particles > 0:
        return ms.batched_window(cfg, s, params, n_steps)
    return _steps(cfg, s, params, n_steps)


def _equilibrate_fn(cfg: ig.Config):
    def f(state, params, n_steps, window_steps):
        TRACE_COUNT["equilibrate"] += 1
        state = jax.lax.fori_loop(0, n_steps // window_steps, lambda _, s: _window(cfg, s, params, window_steps), state)
        return _steps(cfg, state, params, n_steps % window_steps)

    return f


def _advance_fn(cfg: ig.Config, max_samples: int):
    def f(state, params, keys, n_samples, cycles, kick_interval):
        TRACE_COUNT["advance"] += 1
        b = state.step.shape[0]

        def cycle(_, s):
            s = _window(cfg, s, params, kick_interval)
            kick_keys = jax.vmap(jax.random.fold_in)(keys, (s.step // kick_interval).astype(jnp.uint32))
            return jax.vmap(lambda z, q, k: ig.kick(cfg, z, q, k))(s, params, kick_keys)

        def sample(k, carry):
            s, buf = carry
            s = jax.lax.fori_loop(0, cycles, cycle, s)
            obs = jax.vmap(lambda z, q: ig.observables(cfg, z, q))(s, params)
            buf = {name: buf[name].at[:, k].set(obs[name]) for name in buf}
            return s, buf

        dtype = state.velocity.dtype
        buf = {
            "T_tr": jnp.zeros((b, max_samples), dtype),
            "T_rot": jnp.zeros((b, max_samples), dtype),
            "T_tr_local": jnp.zeros((b, max_samples), dtype),
            "collisions": jnp.zeros((b, max_samples), jnp.int64),
            "momentum": jnp.zeros((b, max_samples, 2), dtype),
            "E_elastic": jnp.zeros((b, max_samples), dtype),
        }
        return jax.lax.fori_loop(0, n_samples, sample, (state, buf))

    return f


_HELPERS: dict = {}


def _helper(name: str, cfg: ig.Config):
    """Jitted one-off helpers (init, rebuild, observables), cached per Config."""
    key = (name, cfg)
    if key not in _HELPERS:
        if name == "init":
            fn = jax.jit(ig.make_stepper(cfg)[0])
        elif name == "rebuild":
            fn = jax.jit(jax.vmap(lambda z: ig._rebuild(cfg, z)))
        else:
            fn = jax.jit(jax.vmap(lambda z, q: ig.observables(cfg, z, q)))
        _HELPERS[key] = fn
    return _HELPERS[key]


def _compiled(kind: str, cfg: ig.Config, example_args, *extra):
    """AOT-compiled chunk function, cached per (kind, cfg, shapes); returns (fn, compile_s)."""
    shapes = tuple((x.shape, str(x.dtype)) for x in jax.tree_util.tree_leaves(example_args))
    key = (kind, cfg, extra, shapes)
    if key in _COMPILED:
        return _COMPILED[key], 0.0
    t0 = time.perf_counter()
    fn = _equilibrate_fn(cfg) if kind == "equilibrate" else _advance_fn(cfg, *extra)
    compiled = jax.jit(fn, **JIT_OPTIONS).lower(*example_args).compile()
    _COMPILED[key] = compiled
    return compiled, time.perf_counter() - t0


# ----------------------------------------------------------------------------- host loop


class _Engine:
    """Holds the batched state, re-allocates the pair list on overflow and checks each chunk."""

    def __init__(self, scenes, plan: Plan, progress: bool):
        self.scenes = scenes
        self.plan = plan
        self.progress = progress
        p = scenes[0].particles
        self.n = p.N
        self.box = p.box_length
        self.diameter = p.diameter
        self.compile_s = 0.0
        self.run_s = 0.0
        self.particle_steps = 0
        self.reallocations = 0
        self.max_overlap = 0.0
        self.t_n = plan.contact_time
        # active (touching) pairs: ~nu t_n / 2 = 1% of N at the default t_n; 4% + 64 leaves room
        self.active_capacity = int(math.ceil(DEFAULT_ACTIVE_FRACTION * self.n)) + 64
        # a window's fine-step subsystem: ~4% of the discs and ~3% pairs per disc at the default
        # numerics (phi = 0.34); grown when a window overflows (it is then redone uniformly)
        windowed = plan.stepping == "windowed"
        self.window_particles = int(math.ceil(DEFAULT_WINDOW_FRACTION * self.n)) + 64 if windowed else 0
        self.window_pairs = self.window_particles
        self.window_reallocations = 0
        self.stepping = plan.stepping
        self.laws = [
            ContactLaw.from_restitution(
                s.collision.normal_restitution, s.collision.max_tangential_restitution, s.collision.friction,
                plan.contact_time, p.mass, p.inertia_factor, s.collision.tangential_model,
            )
            for s in scenes
        ]
        # elastic smooth gas: both tangential laws exert no force (k_t = 0; lambda = 0)
        laws_eq = [ContactLaw.from_restitution(1.0, -1.0, math.inf, plan.contact_time, p.mass, p.inertia_factor,
                                               s.collision.tangential_model) for s in scenes]
        self.law_eq = laws_eq[0]
        kdt = plan.kick_interval * plan.dt
        self.params_eq = _stack([ig.Params(law_eq, 0.0, plan.dt, kdt) for law_eq in laws_eq])
        self.params_run = _stack([ig.Params(law, s.driving.xi0, plan.dt, kdt) for law, s in zip(self.laws, scenes)])
        self.keys = jnp.stack([_drive_key(s.protocol.seed) for s in scenes])

    def config(self, spec: nb.NeighborSpec) -> ig.Config:
        return ig.Config(spec=spec, local_cells=self.plan.local_cells, active_capacity=self.active_capacity,
                         window_particles=self.window_particles, window_pairs=self.window_pairs,
                         **self.plan.cfg_partial)

    def min_pairs(self) -> float:
        p = self.scenes[0].particles
        n_density = p.N / self.box**2
        cut = p.diameter + self.plan.skin
        chi = (1 - 7 * p.area_fraction / 16) / (1 - p.area_fraction) ** 2
        if self.plan.neighbor_capacity is not None:
            return 0.5 * self.plan.neighbor_capacity
        return 1.5 * 0.5 * n_density * math.pi * (cut**2 - (0.9 * p.diameter) ** 2) * chi

    def allocate(self, positions, pair_capacity=None, cell_capacity=None) -> nb.NeighborSpec:
        spec = None
        for pos in positions:
            s, _ = nb.allocate(pos, self.box, self.diameter, self.plan.skin, pair_capacity=pair_capacity,
                               cell_capacity=cell_capacity, min_pairs_per_particle=self.min_pairs())
            if spec is None or s.pair_capacity > spec.pair_capacity:
                spec = s
        return spec

    def initial_state(self) -> ig.State:
        cap = None
        if self.plan.neighbor_capacity is not None:
            cap = int(math.ceil(0.5 * self.plan.neighbor_capacity * self.n))
        pos = lattice(self.n, self.box, self.diameter)
        spec = self.allocate([jnp.asarray(pos)], pair_capacity=cap)
        self.cfg = self.config(spec)
        init = _helper("init", self.cfg)
        states = []
        for s in self.scenes:
            v, w = _initial_velocities(s, s.protocol.seed)
            states.append(init(jnp.asarray(pos), jnp.asarray(v), jnp.asarray(w), self.eq_params_one()))
        return _stack(states)

    def eq_params_one(self) -> ig.Params:
        return jax.tree_util.tree_map(lambda x: x[0], self.params_eq)

    def reallocate(self, state: ig.State, grow: bool, needed: int = 0) -> ig.State:
        """The same physical state with a pair list of (larger) capacity, history carried.

        ``needed``: the pair count an overflowing build found (its n_pairs counts them all).
        """
        old = self.cfg.spec
        cap = max(int(1.5 * old.pair_capacity), int(1.5 * needed) + 16) if grow else old.pair_capacity
        cell = old.cell_capacity + (1 if grow else 0)
        if grow:
            self.active_capacity = 2 * self.active_capacity
        spec = nb.NeighborSpec(old.n_particles, old.box, old.cutoff, old.n_cells, cell, cap)
        self.cfg = self.config(spec)
        builder = _helper("rebuild", self.cfg)
        # _rebuild carries history from the old list; pad the old arrays to the new length first
        return builder(_pad_pairs(state, cap))

    def _call(self, kind, state, args, extra=()):
        fn, c = _compiled(kind, self.cfg, (state, *args), *extra)
        self.compile_s += c
        t0 = time.perf_counter()
        out = fn(state, *args)
        jax.block_until_ready(out)
        return out, time.perf_counter() - t0

    def chunk(self, kind, state, n, t_now):
        """Advance (equilibration steps or production samples), repeating on overflow."""
        for _attempt in range(20):
            clean = eqx.tree_at(lambda z: (z.overflow, z.max_overlap), state,
                                (jnp.zeros_like(state.overflow), jnp.zeros_like(state.max_overlap)))
            if kind == "equilibrate":
                args = (self.params_eq, jnp.asarray(n, jnp.int32), jnp.asarray(self.plan.kick_interval, jnp.int32))
                out, wall = self._call(kind, clean, args)
                new, obs = out, None
                steps = n
            else:
                k = self.plan.kick_interval
                args = (self.params_run, self.keys, jnp.asarray(n, jnp.int32),
                        jnp.asarray(self.plan.steps_per_sample // k, jnp.int32), jnp.asarray(k, jnp.int64))
                (new, obs), wall = self._call(kind, clean, args, (self.plan.samples_per_chunk,))
                steps = n * self.plan.steps_per_sample
            if bool(jnp.any(new.overflow)):
                self.reallocations += 1
                state = self.reallocate(state, grow=True, needed=int(jnp.max(new.pairs.n_pairs)))
                continue
            self.run_s += wall
            self.particle_steps += steps * self.n * len(self.scenes)
            self.check(new, t_now + steps * self.plan.dt)
            self.resize_windows(new)
            return new, obs
        raise SimulationError("neighbour list kept overflowing after 20 re-allocations")

    def resize_windows(self, state: ig.State):
        """Grow the window capacities after a chunk in which a window overflowed (it was redone
        with uniform steps, so the chunk is exact; growing only restores the speed).

        When more than ``MAX_WINDOW_FRACTION`` of the discs need fine steps (dense or hot
        scenes), windows cannot pay for their O(N) bookkeeping: the run continues uniformly.
        """
        if self.window_particles == 0:
            return
        peak = np.asarray(state.active_peak).reshape(-1, 2).max(axis=0)
        if peak[0] > MAX_WINDOW_FRACTION * self.n:
            self.window_particles = self.window_pairs = 0
            self.stepping = f"uniform (windows stopped: {peak[0] / self.n:.0%} of the discs needed fine steps)"
        elif peak[0] > self.window_particles or peak[1] > self.window_pairs:
            self.window_reallocations += 1
            self.window_particles = max(self.window_particles, int(1.25 * peak[0]) + 16)
            self.window_pairs = max(self.window_pairs, int(1.25 * peak[1]) + 16)
        else:
            return
        self.cfg = self.config(self.cfg.spec)

    def check(self, state: ig.State, t: float):
        finite = all(bool(jnp.all(jnp.isfinite(x))) for x in (state.position, state.velocity, state.spin))
        ov = float(jnp.max(state.max_overlap))
        self.max_overlap = max(self.max_overlap, ov)
        spc = self.plan.steps_per_contact
        if not finite:
            raise SimulationError(
                f"non-finite positions or velocities by t = {t:.4g}: the time step is too large for the contact "
                f"(steps_per_contact = {spc:.3g}) or the contact too soft (contact_time = {self.t_n:.3g})"
            )
        if ov > MAX_OVERLAP:
            raise SimulationError(
                f"an overlap reached {ov:.1%} of the diameter (limit {MAX_OVERLAP:.0%}) by t = {t:.4g}: the contact "
                f"is too soft for the temperature (lower [numerics] contact_time = {self.t_n:.3g}) or the time step "
                f"too large (raise steps_per_contact = {spc:.3g})"
            )

    def bar(self, done: float, total: float, label: str):
        if not self.progress:
            return
        frac = min(1.0, done / total) if total > 0 else 1.0
        width = 30
        fill = int(round(frac * width))
        sys.stderr.write(f"\r{label} [{'#' * fill}{'.' * (width - fill)}] {100 * frac:5.1f}%")
        if frac >= 1.0:
            sys.stderr.write("\n")
        sys.stderr.flush()


def _pad_pairs(state: ig.State, capacity: int) -> ig.State:
    """Pad the per-pair arrays (batched, axis 1) to ``capacity`` with empty pairs."""
    p = state.pairs.key.shape[1]
    if capacity <= p:
        return state
    extra = capacity - p
    n = state.position.shape[1]

    def pad(x, value):
        return jnp.concatenate([x, jnp.full((x.shape[0], extra), value, x.dtype)], axis=1)

    pairs = eqx.tree_at(
        lambda z: (z.i, z.j, z.key),
        state.pairs,
        (pad(state.pairs.i, n - 1), pad(state.pairs.j, n - 1), pad(state.pairs.key, n * n)),
    )
    return eqx.tree_at(
        lambda z: (z.pairs, z.xi, z.overlap, z.trial, z.budget),
        state,
        (pairs, pad(state.xi, 0.0), pad(state.overlap, 0.0), pad(state.trial, 0.0), pad(state.budget, 0.0)),
    )


def _switch_on(state: ig.State) -> ig.State:
    """t = 0: reset step and collision counters and the tangential history (it was 0: r_t^m = -1)."""
    return eqx.tree_at(
        lambda z: (z.step, z.collisions, z.xi, z.budget),
        state,
        (jnp.zeros_like(state.step), jnp.zeros_like(state.collisions), jnp.zeros_like(state.xi),
         jnp.zeros_like(state.budget)),
    )


# ----------------------------------------------------------------------------- checkpoints

_CKPT = "checkpoint.npz"


def _scene_text(scenes) -> str:
    return "\n".join(s.to_toml() for s in scenes)


def _save_checkpoint(directory, eng: _Engine, state, samples, done: int):
    leaves = jax.tree_util.tree_leaves(state)
    meta = {
        "scenes": _scene_text(eng.scenes),
        "done_samples": done,
        "pair_capacity": eng.cfg.spec.pair_capacity,
        "cell_capacity": eng.cfg.spec.cell_capacity,
        "active_capacity": eng.active_capacity,
        "window_capacity": [eng.window_particles, eng.window_pairs],
        "window_reallocations": eng.window_reallocations,
        "stepping": eng.stepping,
        "reallocations": eng.reallocations,
        "max_overlap": eng.max_overlap,
    }
    arrays = {f"leaf{i}": np.asarray(x) for i, x in enumerate(leaves)}
    arrays.update({f"obs_{k}": np.asarray(v) for k, v in samples.items()})
    buf = _io.BytesIO()
    np.savez(buf, meta=np.asarray(json.dumps(meta)), **arrays)
    write_bytes_atomic(Path(directory) / _CKPT, buf.getvalue())


def _load_checkpoint(directory, eng: _Engine):
    path = Path(directory) / _CKPT
    if not path.is_file():
        return None
    with np.load(path) as data:
        meta = json.loads(str(data["meta"]))
        if meta["scenes"] != _scene_text(eng.scenes):
            raise ParameterError(f"checkpoint {path} belongs to a different scene; remove it or use another checkpoint_dir")
        leaves = [data[f"leaf{i}"] for i in range(sum(1 for k in data.files if k.startswith("leaf")))]
        samples = {k[4:]: data[k] for k in data.files if k.startswith("obs_")}
    old = eng.cfg.spec
    spec = nb.NeighborSpec(old.n_particles, old.box, old.cutoff, old.n_cells, meta["cell_capacity"], meta["pair_capacity"])
    eng.active_capacity = meta["active_capacity"]
    eng.window_particles, eng.window_pairs = meta["window_capacity"]
    eng.window_reallocations = meta["window_reallocations"]
    eng.stepping = meta["stepping"]
    eng.cfg = eng.config(spec)
    eng.reallocations = meta["reallocations"]
    eng.max_overlap = meta["max_overlap"]
    b = len(eng.scenes)
    init, _ = ig.make_stepper(eng.cfg)
    z = jnp.zeros((eng.n, 2))
    template = jax.eval_shape(lambda: _stack([init(z, z, jnp.zeros(eng.n), eng.eq_params_one())] * b))
    treedef = jax.tree_util.tree_structure(template)
    state = jax.tree_util.tree_unflatten(treedef, [jnp.asarray(x) for x in leaves])
    return state, samples, int(meta["done_samples"])


# ----------------------------------------------------------------------------- public API


def _run_scenes(scenes, progress=False, checkpoint_dir=None, resume=False) -> list[RunResult]:
    t_start = time.perf_counter()
    plan = prepare(scenes)
    eng = _Engine(scenes, plan, progress)
    state = eng.initial_state()
    b = len(scenes)
    loaded = _load_checkpoint(checkpoint_dir, eng) if (resume and checkpoint_dir is not None) else None
    if loaded is not None:
        state, samples, done = loaded
    else:
        # equilibration: elastic smooth gas, no driving
        n_eq = plan.equilibration_steps
        eq_chunk = max(1, int(math.ceil(n_eq / DEFAULT_CHUNKS))) if n_eq else 0
        done_eq = 0
        while done_eq < n_eq:
            n = min(eq_chunk, n_eq - done_eq)
            state, _ = eng.chunk("equilibrate", state, n, -scenes[0].protocol.equilibration_time + done_eq * plan.dt)
            done_eq += n
            eng.bar(done_eq, n_eq, "equilibrate")
        state = _switch_on(state)
        obs0 = _helper("observables", eng.cfg)(state, eng.params_run)
        samples = {k: np.asarray(v)[:, None] for k, v in obs0.items()}
        done = 0
    chunks_since = 0
    while done < plan.n_samples:
        n = min(plan.samples_per_chunk, plan.n_samples - done)
        state, obs = eng.chunk("advance", state, n, done * plan.steps_per_sample * plan.dt)
        samples = {k: np.concatenate([samples[k], np.asarray(obs[k])[:, :n]], axis=1) for k in samples}
        done += n
        chunks_since += 1
        eng.bar(done, plan.n_samples, "simulate")
        if checkpoint_dir is not None and (chunks_since >= plan.checkpoint_every or done == plan.n_samples):
            _save_checkpoint(checkpoint_dir, eng, state, samples, done)
            chunks_since = 0
    wall = time.perf_counter() - t_start
    t = np.arange(plan.n_samples + 1) * plan.steps_per_sample * plan.dt
    results = []
    rebuilds = np.asarray(state.rebuilds)
    for k, s in enumerate(scenes):
        law = eng.laws[k]
        info = {
            "engine": "soft-sphere",
            "N": s.particles.N,
            "seed": s.protocol.seed,
            "wall_s": wall,
            "compile_s": eng.compile_s,
            "particle_steps_per_s": eng.particle_steps / eng.run_s if eng.run_s > 0 else float("nan"),
            "batch_size": b,
            "dt": plan.dt,
            "steps": plan.n_samples * plan.steps_per_sample,
            "equilibration_steps": plan.equilibration_steps,
            "steps_per_contact": plan.steps_per_contact,
            "contact_time": plan.contact_time,
            "contact_time_over_mean_free_time": plan.contact_time / plan.mean_free_time,
            "kick_interval_steps": plan.kick_interval,
            "sampling": "right after a driving kick",
            **law.describe(),
            "skin": plan.skin,
            "pair_capacity": eng.cfg.spec.pair_capacity,
            "cell_capacity": eng.cfg.spec.cell_capacity,
            "active_capacity": eng.active_capacity,
            "stepping": eng.stepping,
            "window_capacity": [eng.window_particles, eng.window_pairs],
            "window_reallocations": eng.window_reallocations,
            "window_fallbacks": int(np.asarray(state.fallbacks)[k]),
            "window_peak": [int(x) for x in np.asarray(state.active_peak)[k]],
            "neighbor_reallocations": eng.reallocations,
            "neighbor_rebuilds": int(rebuilds[k]),
            "max_overlap": eng.max_overlap,
            "observables": {
                "T_tr_local": samples["T_tr_local"][k],
                "T_tr_local_cells": plan.local_cells,
                "momentum": samples["momentum"][k],
                "E_elastic": samples["E_elastic"][k],
            },
        }
        results.append(
            RunResult(t=t, T_tr=samples["T_tr"][k], T_rot=samples["T_rot"][k],
                      collisions=samples["collisions"][k].astype(float), info=info)
        )
    return results


def run(scene, *, progress: bool = False, checkpoint_dir=None, resume: bool = False) -> RunResult:
    """Simulate one scene with the paper's protocol; samples every ``sample_interval``.

    Args:
        scene: a ``roughgas.scenes.Scene``.
        progress: print a text progress bar on stderr.
        checkpoint_dir: write ``checkpoint.npz`` there (atomically) every checkpoint_interval.
        resume: continue from the checkpoint in ``checkpoint_dir`` if there is one; the
            trajectory is the one an uninterrupted run with the same seed produces.

    Returns a RunResult: t [time] from 0 (switch-on) to duration, T_tr, T_rot [energy],
    collisions (cumulative new contacts since t = 0), info (module docstring keys).
    """
    return _run_scenes([scene], progress=progress, checkpoint_dir=checkpoint_dir, resume=resume)[0]


def run_batch(scenes, *, progress: bool = False, checkpoint_dir=None, resume: bool = False) -> list[RunResult]:
    """Simulate scenes that share N and numerics as one vmapped batch (one compilation).

    r_n, r_t^m, mu, xi0 and the seed may differ. With contact_time unset the batch uses the
    smallest default t_n of its scenes. ``particle_steps_per_s`` counts all scenes.
    """
    scenes = list(scenes)
    if not scenes:
        return []
    return _run_scenes(scenes, progress=progress, checkpoint_dir=checkpoint_dir, resume=resume)
