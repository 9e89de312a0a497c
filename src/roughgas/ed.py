r"""Event-driven (ED) hard discs: the paper's own method, the reference of the other engines.

``roughgas.ed.run(scene)`` (and ``roughgas simulate SCENE --engine ed``) simulates the N hard
discs of a scene exactly: straight flights between instantaneous binary collisions at the exact
contact times, each collision by the rule of ``roughgas.collision`` (r_n, r_t^m, mu, q, spins).
The compiled event loop (neighbour lists, calendar, kicks, samples) is ``roughgas.ed_kernel``; this module
holds the host side: scenes, protocol, numerics, state, checkpoints. The method is described in
docs/physics.md#event-driven-hard-discs.

Protocol (the paper's, as in ``roughgas.simulate``): the lattice start of ``initial.lattice``,
Gaussian velocities and spins of ``initial.initial_velocities`` (the soft-sphere engine's
start from the same seed), equilibration for equilibration_time as an elastic smooth gas
(r_n = 1, r_t^m = -1, no driving), and at t = 0 the scene's rule and driving switched on and the
collision counter reset. Samples every sample_interval: T_tr = m <|v - V|^2>/2, T_rot = I <w^2>,
the cumulative collisions and T_tr_local, the temperature relative to the mean flow of a grid of
cells holding ~16 discs each (``roughgas.integrator.observables``'s definition and grid).

Numerics ([numerics] keys; the soft-sphere keys mean nothing here and are listed in
info["ignored_numerics"] when set):

- ``ed_tc``: the TC model's time t_c against inelastic collapse (Luding & McNamara 1998), in
  mean free times at T_ref (the larger of initial_temperature and the MF steady T_tr^eq,
  ``roughgas.simulate``'s reference): a collision in which either disc collided less than t_c
  before is elastic in the normal direction. Default ``DEFAULT_TC`` = 1e-5 (benchmarks/ed/README.md
  measures the steady state at phi = 0.34 with and without the guard).
- ``ed_kicks``: driving kicks per disc per mean free time at T_ref (default ``DEFAULT_KICKS``).
  Kicks come in momentum-conserving pairs at Poisson times (``roughgas.ed_kernel``), the pair
  rate Lambda = ed_kicks N / (2 t_mf) and the kick's standard deviation per component
  s = xi0 sqrt((N - 1) / (2 Lambda)): the injected power is m xi0^2 (1 - 1/N) per particle, as
  in the other engines, whatever ed_kicks; it sets only how finely the noise is resolved.
- ``chunk_time`` (default duration / 20, at least one sample) and ``checkpoint_interval`` as
  for the other engines; ``dtype`` float64 only.

Units: the scene's (diameter, mass, k_B = 1 by default).
"""

from __future__ import annotations

import math
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from . import ed_kernel as K
from ._rng import _GOLDEN, mix64
from ._validate import ParameterError
from .initial import initial_velocities, lattice, mean_free_time, reference_temperature
from .output import RunResult
from .scenes import SOFT_SPHERE_NUMERICS

__all__ = ["run", "run_batch", "EventDriven", "EDPlan", "EDState", "DEFAULT_TC", "DEFAULT_KICKS"]

#: TC-model time t_c in mean free times at T_ref.
DEFAULT_TC = 1e-5
#: driving kicks per disc per mean free time at T_ref.
DEFAULT_KICKS = 1.0
DEFAULT_CHUNKS = 20

_STREAM = np.uint64(0x6A09E667F3BCC909)  # the ED stream, apart from the DSMC and soft-sphere ones


def _seed_base(seed: int) -> np.uint64:
    with np.errstate(over="ignore"):
        return mix64(np.uint64(seed) * _GOLDEN ^ _STREAM)


def _uniform_word(base, counter) -> float:
    """The kernel's uniform on (0, 1) from word ``counter`` of the stream ``base`` (host side)."""
    with np.errstate(over="ignore"):
        z = mix64(np.uint64(base) + np.uint64(counter) * _GOLDEN)
    return (float(z >> np.uint64(11)) + 0.5) * 2.0**-53


@dataclass
class EDPlan:
    """Host-side numerics of a batch (the fields the engine contract's Plan names, and ED's own)."""

    sample_times: np.ndarray
    samples_per_chunk: int
    equilibration_chunks: list
    checkpoint_every: int = 1
    memory_bytes: int = 0
    scenes: list = field(default_factory=list)
    box: float = 0.0
    local_cells: int = 1
    mean_free_time: np.ndarray = None  # (B,) at T_ref [time]
    tc: np.ndarray = None  # (B,) TC time [time]
    kick_rate: np.ndarray = None  # (B,) pair kicks per unit time
    tc_mft: float = DEFAULT_TC
    kicks_mft: float = DEFAULT_KICKS


@dataclass
class EDState:
    """Per-scene arrays (batch on axis 0) and host counters.

    pos (B, N, 2) in [0, L), vel (B, N, 2), w (B, N), age (B, N): time since each disc's last
    collision (TC model); counter (B,) the random streams' positions; next_kick (B,) time to the
    next kick; counts (B, len(COUNT_NAMES)) since t = 0 (equilibration counts apart);
    max_overlap (B,) largest overlap / sigma met; driven: switched on.
    """

    pos: np.ndarray
    vel: np.ndarray
    w: np.ndarray
    age: np.ndarray
    counter: np.ndarray
    next_kick: np.ndarray
    counts: np.ndarray
    eq_counts: np.ndarray
    max_overlap: np.ndarray
    driven: bool = False
    samples_done: int = 0
    compile_s: float = 0.0
    run_wall: float = 0.0
    timed_collisions: int = 0
    timed_events: int = 0


def _check_scenes(scenes) -> None:
    if not scenes:
        raise ParameterError("the ed engine needs at least one scene")
    s0 = scenes[0]
    for s in scenes:
        if s.numerics.dtype != "float64":
            raise ParameterError(f"[numerics] dtype = {s.numerics.dtype!r}: the ed engine runs in float64 only")
        if s.particles != s0.particles or s.numerics != s0.numerics:
            raise ParameterError("ed batches: every scene needs the same [particles] and [numerics]")
        a, b = s.protocol, s0.protocol
        if (a.duration, a.sample_interval, a.equilibration_time) != (b.duration, b.sample_interval, b.equilibration_time):
            raise ParameterError("ed batches: every scene needs the same duration, sample_interval and equilibration_time")
    p = s0.particles
    if int(math.floor(p.box_length / p.diameter)) < 3:
        raise ParameterError(
            f"[particles] N = {p.N} at area_fraction = {p.area_fraction:g} gives a box of {p.box_length:.3g} diameters; "
            "the ed engine needs at least 3 diameters (raise N)")


class EventDriven:
    """The event-driven hard-disc engine's contract methods (``roughgas.engines.EventDriven``
    registers it as the Engine ``"ed"``); knobs come from the scenes' [numerics]."""

    name = "ed"

    # ------------------------------------------------------------------ plan
    def prepare(self, scenes) -> EDPlan:
        scenes = list(scenes)
        _check_scenes(scenes)
        s0 = scenes[0]
        p, pr, num = s0.particles, s0.protocol, s0.numerics
        tc_mft = DEFAULT_TC if num.ed_tc is None else num.ed_tc
        kicks = DEFAULT_KICKS if num.ed_kicks is None else num.ed_kicks
        S = int(round(pr.duration / pr.sample_interval))
        chunk_time = num.chunk_time if num.chunk_time is not None else pr.duration / DEFAULT_CHUNKS
        K_s = max(1, int(round(chunk_time / pr.sample_interval)))
        eq, left = [], pr.equilibration_time
        step = K_s * pr.sample_interval
        while left > 1e-12:
            d = min(step, left)
            eq.append(d)
            left -= d
        ck = num.checkpoint_interval
        every = max(1, int(round(ck / (K_s * pr.sample_interval)))) if ck is not None else 1
        box = p.box_length
        side = math.sqrt(16.0 / (p.N / box**2))  # ~16 discs per coarse-graining cell (as the soft engine)
        mft = np.array([mean_free_time(s, reference_temperature(s)) for s in scenes])
        N = p.N
        return EDPlan(
            sample_times=np.arange(S + 1) * pr.sample_interval, samples_per_chunk=K_s, equilibration_chunks=eq,
            checkpoint_every=every, memory_bytes=len(scenes) * N * 8 * 40, scenes=scenes, box=box,
            local_cells=max(1, int(box // side)), mean_free_time=mft, tc=tc_mft * mft,
            kick_rate=kicks * N / (2.0 * mft), tc_mft=float(tc_mft), kicks_mft=float(kicks),
        )

    # ------------------------------------------------------------------ state
    def initial_state(self, plan: EDPlan) -> EDState:
        s0 = plan.scenes[0]
        B, N = len(plan.scenes), s0.particles.N
        pos0 = lattice(N, plan.box, s0.particles.diameter)
        vs, ws = zip(*[initial_velocities(s, s.protocol.seed) for s in plan.scenes])
        nc = len(K.COUNT_NAMES)
        return EDState(
            pos=np.array(np.broadcast_to(pos0, (B, N, 2)), np.float64),
            vel=np.ascontiguousarray(np.stack(vs), np.float64), w=np.ascontiguousarray(np.stack(ws), np.float64),
            age=np.full((B, N), math.inf), counter=np.zeros(B, np.uint64), next_kick=np.full(B, math.inf),
            counts=np.zeros((B, nc), np.int64), eq_counts=np.zeros((B, nc), np.int64), max_overlap=np.zeros(B),
        )

    def _consts(self, plan: EDPlan, b: int, driven: bool) -> dict:
        s = plan.scenes[b]
        p = s.particles
        c = dict(box=plan.box, sigma=p.diameter, mass=p.mass, q=p.inertia_factor, local_cells=plan.local_cells,
                 base=_seed_base(s.protocol.seed))
        if not driven:
            c.update(r_n=1.0, rtm=-1.0, mu=math.inf, tc=0.0, xi0=0.0, kick_rate=0.0)
        else:
            c.update(r_n=s.collision.normal_restitution, rtm=s.collision.max_tangential_restitution,
                     mu=s.collision.friction, tc=float(plan.tc[b]), xi0=s.driving.xi0, kick_rate=float(plan.kick_rate[b]))
        return c

    def _advance(self, plan: EDPlan, st: EDState, targets: np.ndarray) -> dict:
        """Every scene through ``targets`` (from t = 0 of the call), in threads (the kernel drops the GIL)."""
        B = len(plan.scenes)
        counts = st.counts if st.driven else st.eq_counts
        compiled = K.compiled_signatures()

        def one(b):
            stats = np.array([st.max_overlap[b]])
            cnt = counts[b].copy()
            out, ctr, nk = K.advance(st.pos[b], st.vel[b], st.w[b], st.age[b], targets, counter=int(st.counter[b]),
                                     next_kick=float(st.next_kick[b]), counts=cnt, stats=stats, **self._consts(plan, b, st.driven))
            return out, ctr, nk, cnt, stats[0]

        before_c, before_e = int(counts[:, 0].sum()), int(counts[:, :4].sum())
        t0 = time.perf_counter()
        workers = max(1, min(B, os.cpu_count() or 1))
        if workers == 1:
            res = [one(b) for b in range(B)]
        else:
            with ThreadPoolExecutor(max_workers=workers) as pool:
                res = list(pool.map(one, range(B)))
        elapsed = time.perf_counter() - t0
        for b, (_, ctr, nk, cnt, ov) in enumerate(res):
            st.counter[b] = ctr
            st.next_kick[b] = nk
            counts[b] = cnt
            st.max_overlap[b] = max(st.max_overlap[b], ov)
        if K.compiled_signatures() > compiled:
            st.compile_s += elapsed  # includes running this chunk once
        elif st.driven:
            st.run_wall += elapsed
            st.timed_collisions += int(counts[:, 0].sum()) - before_c
            st.timed_events += int(counts[:, :4].sum()) - before_e
        return {k: np.stack([r[0][k] for r in res]) for k in res[0][0]}

    def equilibrate(self, plan: EDPlan, st: EDState, duration: float) -> EDState:
        self._advance(plan, st, np.array([duration]))
        return st

    def switch_on(self, plan: EDPlan, st: EDState) -> EDState:
        st.driven = True
        st.counts[:] = 0
        st.age[:] = math.inf  # no collision of the elastic gas guards the first inelastic ones
        for b, s in enumerate(plan.scenes):
            rate = plan.kick_rate[b]
            if s.driving.xi0 > 0 and rate > 0:
                u = _uniform_word(_seed_base(s.protocol.seed), st.counter[b])
                st.counter[b] += np.uint64(1)
                st.next_kick[b] = -math.log(u) / rate
        return st

    def observe(self, plan: EDPlan, st: EDState) -> dict:
        B = len(plan.scenes)
        out = {k: np.empty(B) for k in ("T_tr", "T_rot", "T_tr_local")}
        for b, s in enumerate(plan.scenes):
            p = s.particles
            tr, rot, loc = K.observe(st.pos[b], st.vel[b], st.w[b], plan.box, plan.local_cells, p.mass,
                                     p.inertia_factor * p.mass * (0.5 * p.diameter) ** 2)
            out["T_tr"][b], out["T_rot"][b], out["T_tr_local"][b] = tr, rot, loc
        out["collisions"] = st.counts[:, 0].astype(float)
        return out

    def drive(self, plan: EDPlan, st: EDState, n_samples: int):
        lo = st.samples_done
        # targets from the exact sample times (no accumulated round-off across chunks)
        targets = plan.sample_times[lo + 1:lo + 1 + n_samples] - plan.sample_times[lo]
        out = self._advance(plan, st, np.asarray(targets, float))
        st.samples_done += n_samples
        out["collisions"] = out["collisions"].astype(float)
        return st, out

    # ------------------------------------------------------------------ checkpoints
    _COUNTERS = ("driven", "samples_done", "compile_s", "run_wall", "timed_collisions", "timed_events")

    def state_arrays(self, plan: EDPlan, st: EDState):
        arrays = dict(pos=st.pos, vel=st.vel, w=st.w, age=st.age, counter=st.counter, next_kick=st.next_kick,
                      counts=st.counts, eq_counts=st.eq_counts, max_overlap=st.max_overlap)
        return arrays, {k: getattr(st, k) for k in self._COUNTERS}

    def state_from_arrays(self, plan: EDPlan, a: dict, meta: dict) -> EDState:
        st = EDState(**{k: np.array(a[k]) for k in ("pos", "vel", "w", "age", "counter", "next_kick", "counts",
                                                    "eq_counts", "max_overlap")})
        st.counter = st.counter.astype(np.uint64)
        for k in self._COUNTERS:
            setattr(st, k, type(getattr(st, k))(meta[k]))
        return st

    # ------------------------------------------------------------------ facts
    def describe(self, plan: EDPlan, st: EDState) -> list:
        rate = st.timed_collisions / st.run_wall if st.run_wall > 0 else float("nan")
        out = []
        for b, s in enumerate(plan.scenes):
            N = s.particles.N
            counts = {k: int(v) for k, v in zip(K.COUNT_NAMES, st.counts[b])}
            xi0 = s.driving.xi0
            out.append({
                "engine": "ed", "method": "event-driven hard discs (neighbour lists with skins, calendar of time buckets, pair kicks at Poisson times)",
                "seed": s.protocol.seed, "N": N, "compile_s": st.compile_s, "collisions_per_s": rate,
                "events_per_s": st.timed_events / st.run_wall if st.run_wall > 0 else float("nan"),
                "tc_mean_free_times": plan.tc_mft, "tc": float(plan.tc[b]), "kicks_per_mean_free_time": plan.kicks_mft,
                "kick_rate": float(plan.kick_rate[b]),
                "kick_sd": float(xi0 * math.sqrt(0.5 * (N - 1) / plan.kick_rate[b])) if xi0 > 0 else 0.0,
                "mean_free_time_ref": float(plan.mean_free_time[b]),
                "skin_radius": K.skin_radius(N, plan.box, s.particles.diameter),
                **counts,
                "equilibration_collisions": int(st.eq_counts[b, 0]),
                "max_overlap": float(st.max_overlap[b]),
                "overlap_tolerance": K.OVERLAP_TOL,
                "T_tr_local_cells": plan.local_cells,
                "sampling": "instantaneous (kicks at Poisson times: no saw-tooth)",
                "ignored_numerics": s.numerics.changed(SOFT_SPHERE_NUMERICS),
                "dtype": "float64",
            })
        return out


# ---------------------------------------------------------------------- entry points


def run_batch(scenes, *, progress: bool = False, checkpoint_dir=None, resume: bool = False) -> list[RunResult]:
    """Simulate scenes that share [particles], [numerics] and the protocol's times (threads, one per core)
    under the protocol driver (``roughgas.engines.run``). Returns one RunResult per scene (see ``run``)."""
    from .engines import EventDriven as _Registered, run as _drive

    return _drive(_Registered(), list(scenes), progress=progress, checkpoint_dir=checkpoint_dir, resume=resume)


def run(scene, *, progress: bool = False, checkpoint_dir=None, resume: bool = False) -> RunResult:
    """Simulate one scene event-driven; returns a ``roughgas.output.RunResult``.

    Samples t = 0, sample_interval, ... duration [time] (t = 0 when driving starts): T_tr, T_rot
    [energy], cumulative collisions since t = 0; info["observables"]["T_tr_local"]; info: the
    counters of ``roughgas.ed_kernel.COUNT_NAMES`` (collisions, list rebuilds, kicks, stale
    events, guarded collisions, overlap corrections, predictions), max_overlap, the knobs, wall_s,
    compile_s (chunks that compiled, including running them), collisions_per_s (the others).
    With ``checkpoint_dir`` the driver checkpoints there (atomically); ``resume=True`` continues
    from the checkpoint on the identical trajectory.
    """
    return run_batch([scene], progress=progress, checkpoint_dir=checkpoint_dir, resume=resume)[0]
