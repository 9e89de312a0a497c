r"""The protocol driver: the one host loop every engine runs under (see ``_base.Engine``).

``run(engine, scenes)``: prepare, refuse a run too large for the machine's memory, start (or
resume from the checkpoint), equilibrate in ``plan.equilibration_chunks``, switch on, sample
t = 0, drive in chunks of ``plan.samples_per_chunk`` sample intervals, checkpoint every
``plan.checkpoint_every`` chunks and at the end of each phase, time every leg, and return one
``RunResult`` per scene: t [time] from switch-on, T_tr, T_rot [energy], collisions (cumulative
since t = 0), info (the engine's ``describe`` plus ``wall_s``, ``resumed``, ``legs``; further
sample keys under info["observables"]), steady (the measured steady state over the second half
with blocking errors, ``roughgas.output.measured_steady_state``: what meta.json's "steady" holds).
"""

from __future__ import annotations

import datetime
import time

import numpy as np

from .._memory import available_memory
from .._validate import ParameterError
from ..output import RunResult, is_free_cooling, measured_steady_state
from . import _checkpoint
from ._base import REQUIRED_SAMPLES, Engine
from .._progress import Progress

__all__ = ["run", "available_memory_bytes", "check_memory"]


def available_memory_bytes() -> int | None:
    """Memory the system can give a new allocation [bytes] (``roughgas._memory.available_memory``)."""
    return available_memory()


def check_memory(needed: int, allow_large: bool = False) -> None:
    """Refuse (ParameterError) a run whose estimated memory exceeds what the machine has free."""
    avail = available_memory_bytes()
    if allow_large or not needed or avail is None or needed <= avail:
        return
    raise ParameterError(
        f"the run needs about {needed / 2**30:.3g} GiB of memory and {avail / 2**30:.3g} GiB is available: "
        "lower [particles] N (--N) or the batch, or override with --force-memory (allow_large=True)"
    )


def _expect(engine: Engine, scenes) -> dict:
    from .. import __version__

    return {"format": _checkpoint.FORMAT, "version": __version__, "engine": engine.fingerprint(),
            "scenes": [s.to_dict() for s in scenes], "scene_hash": _checkpoint.scene_hash(scenes)}


def _append(samples: dict | None, new: dict, n: int) -> dict:
    new = {k: np.asarray(v)[:, :n] for k, v in new.items()}
    if samples is None:
        return new
    return {k: np.concatenate([samples[k], new[k]], axis=1) for k in samples}


def run(engine: Engine, scenes, *, progress: bool = False, checkpoint_dir=None, resume: bool = False,
        allow_large: bool = False, on_checkpoint=None) -> list:
    """Simulate ``scenes`` (one batch) with ``engine`` under the paper's protocol.

    Args:
        engine: an ``Engine`` instance (``get_engine(name, **knobs)``).
        scenes: scenes the engine accepts as one batch (its ``prepare`` says which).
        progress: progress bars on stderr (phases, elapsed, rate, ETA), or a ``Progress`` the
            caller continues (and closes) after the run, e.g. with the writing of the outputs.
        checkpoint_dir: write ``checkpoint.npz`` there (atomically) every plan.checkpoint_every
            chunks and at the end of each phase.
        resume: continue from the checkpoint in ``checkpoint_dir``; the trajectory is the one
            an uninterrupted run produces. Refused (ParameterError naming the directory) when
            there is no checkpoint or it belongs to another engine, knob, scene or version.
        allow_large: run even when plan.memory_bytes exceeds the available memory.
        on_checkpoint: called as ``on_checkpoint(path, chunks_done)`` after every checkpoint
            (e.g. to stop a run after k chunks).
    Returns one RunResult per scene.
    """
    scenes = list(scenes)
    if not scenes:
        raise ParameterError("run needs at least one scene")
    if isinstance(progress, Progress):  # the caller's bars: it closes them
        return _run(engine, scenes, progress, checkpoint_dir, resume, allow_large, on_checkpoint)
    bar = Progress(enabled=progress, prefix=f"roughgas {engine.name}")
    try:
        return _run(engine, scenes, bar, checkpoint_dir, resume, allow_large, on_checkpoint)
    finally:
        bar.close()


def _run(engine: Engine, scenes: list, bar: Progress, checkpoint_dir, resume: bool, allow_large: bool,
         on_checkpoint) -> list:
    wall0 = time.perf_counter()
    bar.phase("preparing")
    plan = engine.prepare(scenes)
    check_memory(plan.memory_bytes, allow_large)
    if resume and checkpoint_dir is None:
        raise ParameterError("resume=True needs checkpoint_dir (--out): the directory that holds the checkpoint")
    expect = _expect(engine, scenes)
    n_eq = len(plan.equilibration_chunks)
    S = len(np.atleast_2d(plan.sample_times)[0]) - 1
    K = plan.samples_per_chunk
    legs = []
    if resume:
        meta, arrays, samples = _checkpoint.load(checkpoint_dir, expect)
        bar.phase("restoring the checkpoint")
        state = engine.state_from_arrays(plan, arrays, meta["engine_meta"])
        eq_done, done, legs = meta["equilibration_chunks_done"], meta["samples_done"], meta["legs"]
    else:
        bar.phase("initial state")
        state = engine.initial_state(plan)
        eq_done, done, samples = 0, 0, None
    leg = {"started": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
           "from_chunk": eq_done + -(-done // K), "wall_s": 0.0}
    chunks_since = 0

    def checkpoint(force: bool):
        nonlocal chunks_since
        chunks_since += 1
        if checkpoint_dir is None or not (force or chunks_since >= plan.checkpoint_every):
            return
        chunks_since = 0
        arrays, emeta = engine.state_arrays(plan, state)
        leg["wall_s"] = time.perf_counter() - wall0
        meta = dict(expect, engine_meta=emeta, equilibration_chunks_done=eq_done, samples_done=done,
                    legs=legs + [dict(leg, to_chunk=eq_done + -(-done // K))])
        path = _checkpoint.save(checkpoint_dir, meta, arrays, samples)
        if on_checkpoint is not None:
            on_checkpoint(path, eq_done + -(-done // K))

    if eq_done < n_eq:
        total_eq = float(sum(plan.equilibration_chunks))
        bar.phase("compiling, equilibrating", total=total_eq, unit="time")
        bar.update(float(sum(plan.equilibration_chunks[:eq_done])))
        while eq_done < n_eq:
            d = plan.equilibration_chunks[eq_done]
            state = engine.equilibrate(plan, state, d)
            eq_done += 1
            bar.describe("equilibrating")
            bar.update(d)
            checkpoint(force=eq_done == n_eq)
    if samples is None:
        state = engine.switch_on(plan, state)
        samples = {k: np.asarray(v)[:, None] for k, v in engine.observe(plan, state).items()}
        missing = [k for k in REQUIRED_SAMPLES if k not in samples]
        if missing:
            raise TypeError(f"engine {engine.name!r}: observe() lacks the sample(s) {missing}")
    t_run = np.atleast_2d(plan.sample_times)[0]
    bar.phase("compiling, driving", total=float(t_run[-1]), unit="time")
    bar.update(float(t_run[done]))
    while done < S:
        n = min(K, S - done)
        state, new = engine.drive(plan, state, n)
        samples = _append(samples, new, n)
        bar.describe("driving")
        bar.update(float(t_run[done + n] - t_run[done]))
        done += n
        checkpoint(force=done == S)
    bar.phase("collecting results")
    info_list = engine.describe(plan, state)
    leg["wall_s"] = time.perf_counter() - wall0
    leg["to_chunk"] = eq_done + -(-done // K)
    legs = legs + [leg]
    wall = float(sum(x["wall_s"] for x in legs))
    times = np.atleast_2d(plan.sample_times)
    results = []
    for k, info in enumerate(info_list):
        info = dict(info)
        info["wall_s"] = wall
        info["resumed"] = len(legs) > 1
        info["legs"] = legs
        obs = dict(info.pop("observables", {}))
        obs.update({key: samples[key][k] for key in samples if key not in REQUIRED_SAMPLES})
        if obs:
            info["observables"] = obs
        t = times[k] if times.shape[0] > 1 else times[0]
        r = RunResult(t=np.array(t, dtype=float), T_tr=samples["T_tr"][k].copy(), T_rot=samples["T_rot"][k].copy(),
                      collisions=np.asarray(samples["collisions"][k]).astype(np.int64), info=info)
        # as meta.json's "steady" (write_run); None for free cooling, which has no steady state
        r.steady = None if is_free_cooling(scenes[k]) else measured_steady_state(r, N=scenes[k].particles.N)
        results.append(r)
    return results
