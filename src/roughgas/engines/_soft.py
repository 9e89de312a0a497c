r"""The soft-sphere engine (``"soft"``) under the engine contract.

The physics and numerics are ``roughgas.simulate`` (time step, kicks, windows: its docstring),
``roughgas.integrator`` and ``roughgas.contact``; this module holds the host side of a batch:
the state with its capacities, re-allocation of the pair list on overflow (the chunk is then
repeated from its start, so a run's trajectory does not depend on its capacities), window
capacities grown after a chunk whose windows overflowed, and the checks after every chunk
(overlap below 5% of the diameter, finite values).

Memory estimate (``Plan.memory_bytes``, the size guard): per scene 64 bytes per disc (8
float64 per-disc arrays) and 48 per candidate pair (indices, key, three float64 histories),
times 4 for the compiled chunk's copies (loop carries, the window subsystem, the cell list).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import integrator as ig
from .. import multistep as ms
from .. import neighbors as nb
from .. import simulate as sim
from .._config import JIT_OPTIONS
from ..initial import initial_velocities, lattice
from ._base import Engine, Plan
from ._registry import register_engine


# ----------------------------------------------------------------------------- compiled chunks
# (moved from roughgas.simulate: the soft-sphere engine is their only user)

def _drive_key(seed: int):
    """The driving kicks' key: fold_in(PRNGKey(seed), 1) (0 is the initial velocities')."""
    return jax.random.fold_in(jax.random.PRNGKey(seed), 1)


_COMPILED: dict = {}


def _steps(cfg: ig.Config, s, params, n_steps):
    """n_steps uniform steps of a batch."""
    return jax.lax.fori_loop(0, n_steps, lambda _, z: ig.batched_step(cfg, z, params), s)


def _window(cfg: ig.Config, s, params, n_steps):
    """n_steps of a batch: one multistep window, or uniform steps (window capacity 0)."""
    if cfg.window_particles > 0:
        return ms.batched_window(cfg, s, params, n_steps)
    return _steps(cfg, s, params, n_steps)


def _advance_fn(cfg: ig.Config, max_samples: int):
    """The chunk: n_samples x (cycles x (window of kick_interval steps, kick), observe), then
    tail_steps uniform steps (0 in production; the equilibration's n % kick_interval, ``_chunk``)."""

    def f(state, params, keys, n_samples, cycles, kick_interval, tail_steps):
        sim.TRACE_COUNT["advance"] += 1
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
        state, buf = jax.lax.fori_loop(0, n_samples, sample, (state, buf))
        return _steps(cfg, state, params, tail_steps), buf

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


def _compiled(cfg: ig.Config, example_args, *extra):
    """AOT-compiled chunk function, cached per (cfg, structure, shapes); returns (fn, compile_s).

    The structure holds the static fields of the arguments: the contact law's
    ``compiled_model`` (a batch of one tangential law compiles only that law). Equilibration
    and production share the "advance" chunk (``_chunk``).
    """
    leaves, structure = jax.tree_util.tree_flatten(example_args)
    shapes = tuple((x.shape, str(x.dtype)) for x in leaves)
    key = (cfg, extra, structure, shapes)
    if key in _COMPILED:
        return _COMPILED[key], 0.0
    t0 = time.perf_counter()
    fn = _advance_fn(cfg, *extra)
    compiled = jax.jit(fn, **JIT_OPTIONS).lower(*example_args).compile()
    _COMPILED[key] = compiled
    return compiled, time.perf_counter() - t0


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


@dataclass
class _SoftPlan(Plan):
    numerics: sim.Plan = None
    laws: list = field(default_factory=list)
    params_eq: ig.Params = None
    params_run: ig.Params = None
    keys: jnp.ndarray = None


@dataclass
class _SoftState:
    """The batched integrator state and the host-side capacities and counters of a run."""

    z: ig.State
    cfg: ig.Config
    active_capacity: int
    window_particles: int
    window_pairs: int
    stepping: str
    t: float  # simulated time [time] (negative during equilibration), for messages
    window_reallocations: int = 0
    reallocations: int = 0
    max_overlap: float = 0.0
    compile_s: float = 0.0
    run_s: float = 0.0
    particle_steps: int = 0


@register_engine
class SoftSphere(Engine):
    """Soft-sphere DEM of N discs in a periodic box (no knobs: the numerics are scene keys)."""

    name = "soft"

    # ------------------------------------------------------------------ plan and start

    def prepare(self, scenes) -> Plan:
        num = sim.prepare(scenes)
        p = scenes[0].particles
        params_eq, params_run, laws = sim.batch_params(scenes, num)
        n_eq = num.equilibration_steps
        eq_chunk = max(1, int(math.ceil(n_eq / sim.DEFAULT_CHUNKS))) if n_eq else 0
        eq_steps = [min(eq_chunk, n_eq - k) for k in range(0, n_eq, eq_chunk)] if n_eq else []
        pairs = self._min_pairs(scenes[0], num) * p.N
        memory = len(scenes) * 4 * (64 * p.N + 48 * int(pairs))
        return _SoftPlan(
            sample_times=np.arange(num.n_samples + 1) * num.steps_per_sample * num.dt,
            samples_per_chunk=num.samples_per_chunk,
            equilibration_chunks=[n * num.dt for n in eq_steps],
            checkpoint_every=num.checkpoint_every,
            memory_bytes=memory,
            scenes=list(scenes),
            numerics=num, laws=laws, params_eq=params_eq, params_run=params_run,
            keys=jnp.stack([_drive_key(s.protocol.seed) for s in scenes]),
        )

    @staticmethod
    def _min_pairs(scene, num: sim.Plan) -> float:
        p = scene.particles
        if num.neighbor_capacity is not None:
            return 0.5 * num.neighbor_capacity
        n_density = p.N / p.box_length**2
        cut = p.diameter + num.skin
        chi = (1 - 7 * p.area_fraction / 16) / (1 - p.area_fraction) ** 2
        return 1.5 * 0.5 * n_density * math.pi * (cut**2 - (0.9 * p.diameter) ** 2) * chi

    def _spec(self, plan: _SoftPlan) -> nb.NeighborSpec:
        """The neighbour-list sizes of the lattice start (cells; pairs as first allocated)."""
        p, num = plan.scenes[0].particles, plan.numerics
        cap = int(math.ceil(0.5 * num.neighbor_capacity * p.N)) if num.neighbor_capacity is not None else None
        pos = lattice(p.N, p.box_length, p.diameter)
        spec, _ = nb.allocate(jnp.asarray(pos), p.box_length, p.diameter, num.skin, pair_capacity=cap,
                              min_pairs_per_particle=self._min_pairs(plan.scenes[0], num))
        return spec, pos

    def _config(self, plan: _SoftPlan, st: _SoftState, spec: nb.NeighborSpec) -> ig.Config:
        return ig.Config(spec=spec, local_cells=plan.numerics.local_cells, active_capacity=st.active_capacity,
                         window_particles=st.window_particles, window_pairs=st.window_pairs,
                         **plan.numerics.cfg_partial)

    def _empty(self, plan: _SoftPlan) -> _SoftState:
        n = plan.scenes[0].particles.N
        # active (touching) pairs: ~nu t_n / 2 = 1% of N at the default t_n; 4% + 64 leaves room
        active = int(math.ceil(sim.DEFAULT_ACTIVE_FRACTION * n)) + 64
        # a window's fine-step subsystem: ~4% of the discs and ~3% pairs per disc at the default
        # numerics (phi = 0.34); grown when a window overflows (it is then redone uniformly)
        windowed = plan.numerics.stepping == "windowed"
        wp = int(math.ceil(sim.DEFAULT_WINDOW_FRACTION * n)) + 64 if windowed else 0
        return _SoftState(z=None, cfg=None, active_capacity=active, window_particles=wp, window_pairs=wp,
                          stepping=plan.numerics.stepping, t=-plan.scenes[0].protocol.equilibration_time)

    def initial_state(self, plan: _SoftPlan) -> _SoftState:
        st = self._empty(plan)
        spec, pos = self._spec(plan)
        st.cfg = self._config(plan, st, spec)
        init = _helper("init", st.cfg)
        eq_one = jax.tree_util.tree_map(lambda x: x[0], plan.params_eq)
        states = []
        for s in plan.scenes:
            v, w = initial_velocities(s, s.protocol.seed)
            states.append(init(jnp.asarray(pos), jnp.asarray(v), jnp.asarray(w), eq_one))
        st.z = sim.stack(states)
        return st

    # ------------------------------------------------------------------ chunks

    def equilibrate(self, plan: _SoftPlan, st: _SoftState, duration: float) -> _SoftState:
        n = int(round(duration / plan.numerics.dt))
        return self._chunk(plan, st, "equilibrate", n)[0]

    def switch_on(self, plan: _SoftPlan, st: _SoftState) -> _SoftState:
        st.z = _switch_on(st.z)
        st.t = 0.0
        return st

    def observe(self, plan: _SoftPlan, st: _SoftState) -> dict:
        obs = _helper("observables", st.cfg)(st.z, plan.params_run)
        return {k: np.asarray(v) for k, v in obs.items()}

    def drive(self, plan: _SoftPlan, st: _SoftState, n_samples: int):
        st, obs = self._chunk(plan, st, "advance", n_samples)
        return st, {k: np.asarray(v) for k, v in obs.items()}

    def _call(self, st: _SoftState, z, args, extra=()):
        fn, c = _compiled(st.cfg, (z, *args), *extra)
        st.compile_s += c
        t0 = time.perf_counter()
        out = fn(z, *args)
        jax.block_until_ready(out)
        return out, time.perf_counter() - t0

    def _chunk(self, plan: _SoftPlan, st: _SoftState, kind: str, n: int):
        """Advance (equilibration steps or production samples), repeating on overflow."""
        num = plan.numerics
        n_disc = plan.scenes[0].particles.N
        for _attempt in range(20):
            z = st.z
            clean = eqx.tree_at(lambda y: (y.overflow, y.max_overlap), z,
                                (jnp.zeros_like(z.overflow), jnp.zeros_like(z.max_overlap)))
            k = num.kick_interval
            if kind == "equilibrate":
                # the driven chunk with the elastic smooth law and xi0 = 0 (each kick adds exactly
                # 0), so a shape compiles once: n // k windows as one sample, n % k uniform steps
                params, n_samples, cycles, tail, steps = plan.params_eq, 1, n // k, n % k, n
            else:
                params, n_samples, cycles, tail = plan.params_run, n, num.steps_per_sample // k, 0
                steps = n * num.steps_per_sample
            args = (params, plan.keys, jnp.asarray(n_samples, jnp.int32), jnp.asarray(cycles, jnp.int32),
                    jnp.asarray(k, jnp.int64), jnp.asarray(tail, jnp.int32))
            (new, obs), wall = self._call(st, clean, args, (num.samples_per_chunk,))
            if kind == "equilibrate":
                obs = None
            if bool(jnp.any(new.overflow)):
                st.reallocations += 1
                self._reallocate(plan, st, needed=int(jnp.max(new.pairs.n_pairs)))
                continue
            st.run_s += wall
            st.particle_steps += steps * n_disc * len(plan.scenes)
            self._check(plan, st, new, st.t + steps * num.dt)
            st.t += steps * num.dt
            st.z = new
            self._resize_windows(plan, st)
            return st, obs
        raise sim.SimulationError("neighbour list kept overflowing after 20 re-allocations")

    def _reallocate(self, plan: _SoftPlan, st: _SoftState, needed: int = 0) -> None:
        """The same physical state with a larger pair list, history carried.

        ``needed``: the pair count an overflowing build found (its n_pairs counts them all).
        """
        old = st.cfg.spec
        cap = max(int(1.5 * old.pair_capacity), int(1.5 * needed) + 16)
        st.active_capacity = 2 * st.active_capacity
        spec = nb.NeighborSpec(old.n_particles, old.box, old.cutoff, old.n_cells, old.cell_capacity + 1, cap)
        st.cfg = self._config(plan, st, spec)
        # _rebuild carries history from the old list; pad the old arrays to the new length first
        st.z = _helper("rebuild", st.cfg)(_pad_pairs(st.z, cap))

    def _resize_windows(self, plan: _SoftPlan, st: _SoftState) -> None:
        """Grow the window capacities after a chunk in which a window overflowed (it was redone
        with uniform steps, so the chunk is exact; growing only restores the speed).

        When more than ``MAX_WINDOW_FRACTION`` of the discs need fine steps (dense or hot
        scenes), windows cannot pay for their O(N) bookkeeping: the run continues uniformly.
        """
        if st.window_particles == 0:
            return
        n = plan.scenes[0].particles.N
        peak = np.asarray(st.z.active_peak).reshape(-1, 2).max(axis=0)
        if peak[0] > sim.MAX_WINDOW_FRACTION * n:
            st.window_particles = st.window_pairs = 0
            st.stepping = f"uniform (windows stopped: {peak[0] / n:.0%} of the discs needed fine steps)"
        elif peak[0] > st.window_particles or peak[1] > st.window_pairs:
            st.window_reallocations += 1
            st.window_particles = max(st.window_particles, int(1.25 * peak[0]) + 16)
            st.window_pairs = max(st.window_pairs, int(1.25 * peak[1]) + 16)
        else:
            return
        st.cfg = self._config(plan, st, st.cfg.spec)

    def _check(self, plan: _SoftPlan, st: _SoftState, z: ig.State, t: float) -> None:
        finite = all(bool(jnp.all(jnp.isfinite(x))) for x in (z.position, z.velocity, z.spin))
        ov = float(jnp.max(z.max_overlap))
        st.max_overlap = max(st.max_overlap, ov)
        spc, t_n = plan.numerics.steps_per_contact, plan.numerics.contact_time
        if not finite:
            raise sim.SimulationError(
                f"non-finite positions or velocities by t = {t:.4g}: the time step is too large for the contact "
                f"(steps_per_contact = {spc:.3g}) or the contact too soft (contact_time = {t_n:.3g})"
            )
        if ov > sim.MAX_OVERLAP:
            raise sim.SimulationError(
                f"an overlap reached {ov:.1%} of the diameter (limit {sim.MAX_OVERLAP:.0%}) by t = {t:.4g}: the "
                f"contact is too soft for the temperature (lower [numerics] contact_time = {t_n:.3g}) or the time "
                f"step too large (raise steps_per_contact = {spc:.3g})"
            )

    # ------------------------------------------------------------------ checkpoint and report

    _COUNTERS = ("active_capacity", "window_particles", "window_pairs", "stepping", "t", "window_reallocations",
                 "reallocations", "max_overlap")

    def state_arrays(self, plan: _SoftPlan, st: _SoftState):
        leaves = jax.tree_util.tree_leaves(st.z)
        meta = {k: getattr(st, k) for k in self._COUNTERS}
        meta.update(pair_capacity=st.cfg.spec.pair_capacity, cell_capacity=st.cfg.spec.cell_capacity)
        return {f"leaf{i}": np.asarray(x) for i, x in enumerate(leaves)}, meta

    def state_from_arrays(self, plan: _SoftPlan, arrays: dict, meta: dict) -> _SoftState:
        st = self._empty(plan)
        for k in self._COUNTERS:
            setattr(st, k, meta[k])
        base, _ = self._spec(plan)
        spec = nb.NeighborSpec(base.n_particles, base.box, base.cutoff, base.n_cells, meta["cell_capacity"],
                               meta["pair_capacity"])
        st.cfg = self._config(plan, st, spec)
        n, b = base.n_particles, len(plan.scenes)
        init, _ = ig.make_stepper(st.cfg)
        z0 = jnp.zeros((n, 2))
        eq_one = jax.tree_util.tree_map(lambda x: x[0], plan.params_eq)
        template = jax.eval_shape(lambda: sim.stack([init(z0, z0, jnp.zeros(n), eq_one)] * b))
        leaves = [jnp.asarray(arrays[f"leaf{i}"]) for i in range(len(arrays))]
        st.z = jax.tree_util.tree_unflatten(jax.tree_util.tree_structure(template), leaves)
        return st

    def describe(self, plan: _SoftPlan, st: _SoftState) -> list:
        num = plan.numerics
        rebuilds = np.asarray(st.z.rebuilds)
        out = []
        for k, s in enumerate(plan.scenes):
            out.append({
                "engine": "soft-sphere",
                "N": s.particles.N,
                "seed": s.protocol.seed,
                "compile_s": st.compile_s,
                "particle_steps_per_s": st.particle_steps / st.run_s if st.run_s > 0 else float("nan"),
                "batch_size": len(plan.scenes),
                "dt": num.dt,
                "steps": num.n_samples * num.steps_per_sample,
                "equilibration_steps": num.equilibration_steps,
                "steps_per_contact": num.steps_per_contact,
                "contact_time": num.contact_time,
                "contact_time_over_mean_free_time": num.contact_time / num.mean_free_time,
                "kick_interval_steps": num.kick_interval,
                "sampling": "right after a driving kick",
                **plan.laws[k].describe(),
                "skin": num.skin,
                "pair_capacity": st.cfg.spec.pair_capacity,
                "cell_capacity": st.cfg.spec.cell_capacity,
                "active_capacity": st.active_capacity,
                "stepping": st.stepping,
                "window_capacity": [st.window_particles, st.window_pairs],
                "window_reallocations": st.window_reallocations,
                "window_fallbacks": int(np.asarray(st.z.fallbacks)[k]),
                "window_peak": [int(x) for x in np.asarray(st.z.active_peak)[k]],
                "neighbor_reallocations": st.reallocations,
                "neighbor_rebuilds": int(rebuilds[k]),
                "max_overlap": st.max_overlap,
                "observables": {"T_tr_local_cells": num.local_cells},
            })
        return out
