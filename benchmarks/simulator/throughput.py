"""Throughput of the roughgas soft-sphere engine: particle-steps per second.

(a) Single runs at N = 1000, 11025, 100000 (area fraction 0.34, the paper's collision
    parameters r_n = 0.95, r_t^m = 0.4, mu = 0.5), the engine's default contact time and
    steps per contact; particle_steps_per_s as the engine measures it (after compilation).
    Steps count the elastic equilibration and the driven phase (both are timed).
(b) vmap batches of B = 8 and 64 scenes at N = 1000 (r_t^m and seed varied across the batch)
    with ``run_batch``, against running the same B scenes one after another with ``run``:
    wall seconds (with and without compilation) and particle-steps per second. "Batch compile
    s" is the first call's wall time minus the second's (everything that compiles, including
    the one-off helper jits); the compiled numbers are the second call's.
Both for ``[numerics] stepping = "uniform"`` (every disc every step) and ``"windowed"``
(``roughgas.multistep``: fine steps only near contacts; particle-steps count steps of dt, so
for windows they are effective: the same dt, the same trajectory up to round-off).

    .venv/bin/python benchmarks/simulator/throughput.py      # ~8 min on 2 shared cores
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from _common import HERE, machine, markdown_table, save

from roughgas import simulate
from roughgas.scenes import load_scene

BASE = "paper-fig3-mu0.5"
SINGLE = [(1000, 1.0), (11025, 0.5), (100000, 0.1)]  # (N, duration after a short equilibration)
BATCH_N, BATCH_DURATION = 1000, 0.5


STEPPINGS = ("uniform", "windowed")


def scene(N, duration, stepping, **extra):
    overrides = {"particles.N": N, "protocol.duration": duration, "protocol.equilibration_time": 0.1 * duration,
                 "protocol.sample_interval": duration / 10, "numerics.stepping": stepping}
    overrides.update(extra)
    return load_scene(BASE).replace(**overrides)


def main() -> None:
    facts = machine()
    single = []
    for N, duration in SINGLE:
        for stepping in STEPPINGS:
            t0 = time.perf_counter()
            r = simulate.run(scene(N, duration, stepping))
            wall = time.perf_counter() - t0
            row = dict(stepping=stepping, N=N, steps=r.info["steps"] + r.info["equilibration_steps"], dt=r.info["dt"],
                       wall_s=wall, compile_s=r.info["compile_s"], particle_steps_per_s=r.info["particle_steps_per_s"],
                       s_per_time_unit=N / (r.info["particle_steps_per_s"] * r.info["dt"]),
                       window_fallbacks=r.info["window_fallbacks"])
            single.append(row)
            print(json.dumps(row), flush=True)

    batches = []
    for B, stepping in [(b, st) for st in STEPPINGS for b in (8, 64)]:
        rtm = np.linspace(-0.5, 0.9, B)
        scenes = [scene(BATCH_N, BATCH_DURATION, stepping, **{"collision.max_tangential_restitution": float(x),
                                                               "protocol.seed": k}) for k, x in enumerate(rtm)]
        t0 = time.perf_counter()
        out = simulate.run_batch(scenes)
        first_wall = time.perf_counter() - t0
        # compiled: a second call (the first also compiles the batch's one-off helpers --
        # init, rebuild, observables -- which info["compile_s"] does not count)
        t0 = time.perf_counter()
        out = simulate.run_batch(scenes)
        batch_wall = time.perf_counter() - t0
        info = out[0].info
        steps = info["steps"] + info["equilibration_steps"]  # both phases are timed
        batch_compile = first_wall - batch_wall
        t0 = time.perf_counter()
        seq = [simulate.run(s) for s in scenes]
        seq_wall = time.perf_counter() - t0
        seq_compile = sum(r.info["compile_s"] for r in seq)
        work = B * BATCH_N * steps
        row = dict(stepping=stepping, B=B, N=BATCH_N, steps=steps, batch_wall_s=first_wall, batch_compile_s=batch_compile,
                   batch_psps=work / max(batch_wall, 1e-9),
                   batch_psps_engine=info.get("particle_steps_per_s"),
                   seq_wall_s=seq_wall, seq_compile_s=seq_compile, seq_psps=work / max(seq_wall - seq_compile, 1e-9),
                   speedup_wall=seq_wall / first_wall,
                   speedup_excl_compile=(seq_wall - seq_compile) / max(batch_wall, 1e-9))
        batches.append(row)
        print(json.dumps(row), flush=True)

    table = "Single runs (phi = 0.34):\n\n" + markdown_table(single, [
        ("stepping", "stepping"), ("N", "N"), ("steps", "steps"), ("dt", "dt"), ("wall_s", "wall s"),
        ("compile_s", "compile s"), ("particle_steps_per_s", "particle-steps/s"),
        ("s_per_time_unit", "wall s / time unit"), ("window_fallbacks", "window redos")])
    table += "\nvmap batch against one after another (N = 1000):\n\n" + markdown_table(batches, [
        ("stepping", "stepping"), ("B", "scenes"), ("steps", "steps"), ("batch_wall_s", "batch wall s"), ("batch_compile_s", "batch compile s"),
        ("batch_psps", "batch p-steps/s"), ("seq_wall_s", "sequential wall s"), ("seq_compile_s", "seq. compile s"),
        ("seq_psps", "seq. p-steps/s"), ("speedup_wall", "speed-up (wall)"),
        ("speedup_excl_compile", "speed-up (excl. compile)")])
    save("throughput", dict(machine=facts, single=single, batches=batches, base_scene=BASE), table)
    plot(single, batches)
    print(table)


def plot(single, batches) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from roughgas.plotting import save_and_close

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    for st in STEPPINGS:
        rows = [r for r in single if r["stepping"] == st]
        axes[0].loglog([r["N"] for r in rows], [r["particle_steps_per_s"] for r in rows], "o-", label=st)
    axes[0].legend()
    axes[0].set_xlabel("N")
    axes[0].set_ylabel("particle-steps / s")
    axes[0].set_title("single run, phi = 0.34")
    x = np.arange(len(batches))
    axes[1].bar(x - 0.2, [r["batch_psps"] for r in batches], 0.4, label="vmap batch")
    axes[1].bar(x + 0.2, [r["seq_psps"] for r in batches], 0.4, label="one after another")
    axes[1].set_xticks(x, [f"{r['stepping']}\nB = {r['B']}" for r in batches])
    axes[1].set_ylabel("particle-steps / s (excl. compile)")
    axes[1].set_title("N = 1000")
    axes[1].legend()
    for ax in axes:
        ax.grid(alpha=0.3)
    save_and_close(fig, HERE / "throughput.png", dpi=110)


if __name__ == "__main__":
    sys.exit(main())
