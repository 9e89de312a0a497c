r"""The DSMC engine (``"dsmc"``) under the engine contract: one engine, two methods.

The physics, the random streams and the kernels are ``roughgas.dsmc`` (NTC, JAX) and
``roughgas.dsmc_sequential`` (one candidate pair at a time, numba); this module holds the host
side: the scenes' constants, the chunks of sample intervals (equilibration intervals padded with
zeros so every scene of a batch takes the same number of chunks), timing and checkpoints. The
method is a knob; what differs between the methods is one ``_Kernel`` object (state layout,
constants, the chunk function), so the host side has no branches on the method.

Memory estimate (``Plan.memory_bytes``): 24 bytes per particle (v, w in float64) per scene,
times 4 for the compiled chunk's copies (scatter results, the kick's normals).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import jax
import jax.numpy as jnp
import numpy as np

from .. import dsmc as D
from .._validate import ParameterError, check_range
from ..scenes import SOFT_SPHERE_NUMERICS
from .._pytree import stack as stack_trees
from ._base import Engine, Plan
from ._registry import register_engine

__all__ = ["DSMC"]


class _NTCKernel:
    """The vectorised NTC chunk of ``roughgas.dsmc`` (a batch of one runs unbatched)."""

    ghost = True  # an odd N carries one inert ghost particle

    def __init__(self, B: int):
        self.batched = B > 1
        self.advance_fn = D.advance_batch_jit if self.batched else D.advance_jit

    def state(self, s):
        return s

    def consts(self, c):
        return c

    def advance(self, state, consts, deltas, n_cand):
        return self.advance_fn(state, consts, jnp.asarray(deltas if self.batched else deltas[0]), n_cand)

    def info(self, knobs, n_cand) -> dict:
        return {"time_step": "adaptive NTC: dt = 2 n_c q / (N 2 n sigma chi G), G = 2 max|v| tracked (mean dt "
                             "reported as 'dt')",
                "dt_factor": knobs.dt_factor, "candidates_per_step": n_cand}


class _SequentialKernel:
    """The compiled one-pair-at-a-time kernel (``roughgas.dsmc_sequential``), NumPy state."""

    ghost = False
    batched = True  # the kernel always takes a leading batch axis

    def __init__(self, B: int):
        pass

    def state(self, s):
        return D.numpy_state(s)

    def consts(self, c):  # converted once: JAX-to-NumPy transfers cost ~0.5 ms a chunk
        return D.sequential_constants(c)

    def advance(self, state, consts, deltas, n_cand):
        return D.advance_sequential(state, consts, deltas, n_cand)

    def info(self, knobs, n_cand) -> dict:
        return {"time_step": "none: one candidate pair at a time, dt_c = 2 / (N 2 n sigma chi G), G = 2 max|v| "
                             "tracked ('steps' counts candidates, 'dt' their mean spacing)",
                "dt_factor": None, "candidates_per_step": 1}


_KERNELS = {"sequential": _SequentialKernel, "ntc": _NTCKernel}


@dataclass
class _DSMCPlan(Plan):
    kernel: object = None
    consts_eq: object = None
    consts_run: object = None
    consts_eq_k: object = None  # as the kernel takes them
    consts_run_k: object = None
    n_cand: int = 0
    eq: np.ndarray = None  # (B, n_eq_chunks K) equilibration intervals [time], zero-padded
    run_d: np.ndarray = None  # (B, n_run_chunks K) sample intervals [time], zero-padded
    durations: list = field(default_factory=list)


@dataclass
class _DSMCState:
    s: object  # DSMCState (batched, or unbatched for one NTC scene)
    eq_chunks: int = 0
    samples_done: int = 0
    driven_steps: np.ndarray = None  # (B,) collision steps (candidates) since t = 0
    compile_s: float = 0.0
    run_wall: float = 0.0
    timed_collisions: int = 0


@register_engine
class DSMC(Engine):
    """DSMC of the homogeneous driven Enskog-Boltzmann equation (``roughgas.dsmc``).

    Knobs: ``method`` "sequential" (default) or "ntc"; ``dt_factor`` in (0, 1] (ntc only,
    default ``roughgas.dsmc.DEFAULT_DT_FACTOR``); ``kick_sawtooth`` in (0, 1] (default
    ``roughgas.dsmc.KICK_SAWTOOTH``).
    """

    name = "dsmc"

    def __init__(self, method: str = "sequential", dt_factor: float | None = None, kick_sawtooth: float | None = None):
        if method not in D.METHODS:
            raise ParameterError(f"method = {method!r}; allowed: {', '.join(D.METHODS)}")
        if method == "sequential" and dt_factor is not None:
            raise ParameterError("dt_factor applies to method='ntc' only (the sequential method has no time step)")
        if method == "ntc":
            dt_factor = D.DEFAULT_DT_FACTOR if dt_factor is None else dt_factor
            check_range("dt_factor", dt_factor, 0.0, 1.0, low_open=True)
        kick_sawtooth = D.KICK_SAWTOOTH if kick_sawtooth is None else kick_sawtooth
        check_range("kick_sawtooth", kick_sawtooth, 0.0, 1.0, low_open=True)
        self.method = method
        self.dt_factor = None if dt_factor is None else float(dt_factor)
        self.kick_sawtooth = float(kick_sawtooth)

    def prepare(self, scenes) -> Plan:
        scenes = list(scenes)
        D.check_batch(scenes)
        B = len(scenes)
        kernel = _KERNELS[self.method](B)
        N = scenes[0].particles.N
        sched = [D.schedule(s) for s in scenes]
        S1 = len(sched[0][0])
        K = sched[0][1]
        n_eq = max(len(x[2]) for x in sched)

        def prep(x):
            return x if kernel.batched else jax.tree_util.tree_map(lambda a: a[0], x)

        # elastic smooth equilibration keeps a Maxwellian stationary at any dt (|g| is conserved by
        # each collision: detailed balance), so it runs at the majorant limit
        consts_eq = prep(stack_trees([D.constants(s, equilibrate=True, kick_sawtooth=self.kick_sawtooth) for s in scenes]))
        consts_run = prep(stack_trees([D.constants(s, equilibrate=False, kick_sawtooth=self.kick_sawtooth)
                                    for s in scenes]))
        eq = np.zeros((B, n_eq))
        for i, x in enumerate(sched):
            eq[i, : len(x[2])] = x[2]
        run_d = np.stack([np.full(S1 - 1, s.protocol.sample_interval) for s in scenes])
        n_eq_chunks, n_run_chunks = -(-n_eq // K), -(-(S1 - 1) // K)
        eq = np.pad(eq, ((0, 0), (0, n_eq_chunks * K - n_eq)))
        run_d = np.pad(run_d, ((0, 0), (0, n_run_chunks * K - (S1 - 1))))
        interval = scenes[0].numerics.checkpoint_interval
        every = max(1, int(round(interval / (K * scenes[0].protocol.sample_interval)))) if interval else 1
        times = np.stack([x[0] for x in sched])
        return _DSMCPlan(
            sample_times=times if B > 1 else times[0], samples_per_chunk=K,
            equilibration_chunks=[float(eq[:, c * K:(c + 1) * K].sum(axis=1).max()) for c in range(n_eq_chunks)],
            checkpoint_every=every, memory_bytes=B * 4 * 24 * (N + 1), scenes=scenes,
            kernel=kernel, consts_eq=consts_eq, consts_run=consts_run, consts_eq_k=kernel.consts(consts_eq),
            consts_run_k=kernel.consts(consts_run), n_cand=D.n_candidates(N + N % 2, self.dt_factor or 1.0),
            eq=eq, run_d=run_d, durations=[float(t[-1]) for t in times],
        )

    def initial_state(self, plan: _DSMCPlan) -> _DSMCState:
        k = plan.kernel
        s = stack_trees([D.initial_state(sc, ghost=k.ghost) for sc in plan.scenes])
        s = s if k.batched else jax.tree_util.tree_map(lambda a: a[0], s)
        return _DSMCState(k.state(s), driven_steps=np.zeros(len(plan.scenes)))

    def _advance(self, plan: _DSMCPlan, st: _DSMCState, consts, deltas, driven: bool) -> dict:
        before = D.trace_count()
        coll_before = int(np.sum(np.asarray(st.s.collisions)))
        t0 = time.perf_counter()
        st.s, out = plan.kernel.advance(st.s, consts, deltas, plan.n_cand)
        jax.block_until_ready(out)
        elapsed = time.perf_counter() - t0
        if D.trace_count() > before:  # (the sequential kernel counts its numba compilations here too)
            st.compile_s += elapsed  # includes running this chunk once; see info["compile_s"] doc
        elif driven:
            st.run_wall += elapsed
            st.timed_collisions += int(np.sum(np.asarray(st.s.collisions))) - coll_before
        return out

    def equilibrate(self, plan: _DSMCPlan, st: _DSMCState, duration: float) -> _DSMCState:
        K = plan.samples_per_chunk
        c = st.eq_chunks
        self._advance(plan, st, plan.consts_eq_k, plan.eq[:, c * K:(c + 1) * K], driven=False)
        st.eq_chunks += 1
        return st

    def switch_on(self, plan: _DSMCPlan, st: _DSMCState) -> _DSMCState:
        st.s = st.s._replace(collisions=jnp.zeros_like(st.s.collisions), last_dt=jnp.zeros_like(st.s.last_dt))
        return st

    def observe(self, plan: _DSMCPlan, st: _DSMCState) -> dict:
        temps = jax.vmap(D.temperatures) if plan.kernel.batched else D.temperatures
        T_tr, T_rot, _ = temps(jax.tree_util.tree_map(jnp.asarray, st.s), plan.consts_run)
        B = len(plan.scenes)
        return {"T_tr": np.atleast_1d(np.asarray(T_tr)).astype(float), "T_rot": np.atleast_1d(np.asarray(T_rot)).astype(float),
                "collisions": np.zeros(B)}

    def drive(self, plan: _DSMCPlan, st: _DSMCState, n_samples: int):
        K = plan.samples_per_chunk
        lo = st.samples_done
        out = self._advance(plan, st, plan.consts_run_k, plan.run_d[:, lo:lo + K], driven=True)
        st.samples_done += n_samples
        get = (lambda a: np.atleast_2d(np.asarray(a))) if plan.kernel.batched else (lambda a: np.asarray(a)[None])
        samples = {k: get(out[k])[:, :n_samples].astype(float) for k in ("T_tr", "T_rot", "collisions", "steps")}
        st.driven_steps = st.driven_steps + samples.pop("steps").sum(axis=1)
        return st, samples

    _COUNTERS = ("eq_chunks", "samples_done", "compile_s", "run_wall", "timed_collisions")

    def state_arrays(self, plan: _DSMCPlan, st: _DSMCState):
        s = jax.tree_util.tree_map(lambda a: np.asarray(a) if plan.kernel.batched else np.asarray(a)[None], st.s)
        B = len(plan.scenes)
        arrays = dict(v=s.v, w=s.w, step=s.step, collisions=s.collisions, last_dt=s.last_dt,
                      ghost=s.ghost if s.ghost is not None else np.zeros(B, np.int32), driven_steps=st.driven_steps)
        return arrays, {k: getattr(st, k) for k in self._COUNTERS}

    def state_from_arrays(self, plan: _DSMCPlan, a: dict, meta: dict) -> _DSMCState:
        dt = D.dtype_of(plan.scenes[0])
        N = plan.scenes[0].particles.N
        k = plan.kernel
        s = D.DSMCState(jnp.asarray(a["v"], dt), jnp.asarray(a["w"], dt), jnp.asarray(a["step"], jnp.uint64),
                        jnp.asarray(a["collisions"], jnp.int64), jnp.asarray(a["last_dt"], jnp.float64),
                        jnp.asarray(a["ghost"], jnp.int32) if N % 2 and k.ghost else None)
        s = s if k.batched else jax.tree_util.tree_map(lambda x: x[0], s)
        st = _DSMCState(k.state(s), driven_steps=np.array(a["driven_steps"], float))
        for key in self._COUNTERS:
            setattr(st, key, meta[key])
        return st

    def describe(self, plan: _DSMCPlan, st: _DSMCState) -> list:
        rate = st.timed_collisions / st.run_wall if st.run_wall > 0 else float("nan")
        N = plan.scenes[0].particles.N
        out = []
        for i, scene in enumerate(plan.scenes):
            steps_i = st.driven_steps[i]
            out.append({
                "engine": "dsmc", "seed": scene.protocol.seed, "N": N, "compile_s": st.compile_s,
                "collisions_per_s": rate, "method": self.method,
                "dt": float(plan.durations[i] / steps_i) if steps_i else float("nan"), "steps": int(steps_i),
                **plan.kernel.info(self, plan.n_cand),
                "kick_sawtooth": self.kick_sawtooth, "batch_size": len(plan.scenes),
                "ignored_numerics": scene.numerics.changed(SOFT_SPHERE_NUMERICS),
                "dtype": scene.numerics.dtype,
                "sampling": "T_tr at the mid-point of the last kick's saw-tooth (see roughgas.dsmc)",
            })
        return out
