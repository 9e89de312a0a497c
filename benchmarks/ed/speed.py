"""Throughput of the ED kernel on one core (N = 11025, phi = 0.34, driven) and where the time goes.

The scene is paper-fig2-rtm0.4 (r_n = 0.95, r_t^m = 0.4, mu = 0.5, xi0 = 1). Each variant starts
from the same driven steady state (elastic equilibration for 5 time units, then 15 driven time
units with the engine's defaults), runs ``--time`` more time units, and records the kernel's
event counts with the thread's CPU time (``time.thread_time``: this shared 2-core host runs other
jobs, so CPU time is the fair measure; wall time is recorded too) and the load average.

Where the time goes: the variants change the number of kicks (ed_kicks 0.25, 1, 4 per disc per
mean free time) and of list rebuilds (the kernel's skin, SKIN = 0.4 mean spacings, and skins of
0.25 and 0.6) at a fixed number of collisions. Collisions and kicks each re-predict two discs
against their lists with a heap update, a stale event one, a list rebuild re-anchors one disc and
predicts it: a least-squares fit of the variants' median CPU times to c_full (2 C + 2 K + S) +
c_rebuild X splits the time (roughly: the list length changes with the skin).

The cell kernel the neighbour lists replaced (``--ref``, ``src/roughgas/ed_kernel.py`` at that
commit) runs the default once per repeat in the same alternation: reference_runs and
speedup_over_reference (median of the per-repeat ratios of CPU times) are the lists' gain on
this host at this load.

    PYTHONPATH=src python benchmarks/ed/speed.py [--time 10] [--repeats 2] [--ref 98536a9] [--out benchmarks/ed/speed.json]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from _machine import machine  # noqa: E402

from roughgas import ed  # noqa: E402
from roughgas import ed_kernel as K  # noqa: E402
from roughgas.scenes import load_scene  # noqa: E402


def steady_start(scene):
    eng = ed.EventDriven()
    plan = eng.prepare([scene])
    st = eng.initial_state(plan)
    for d in plan.equilibration_chunks:
        st = eng.equilibrate(plan, st, d)
    st = eng.switch_on(plan, st)
    st, _ = eng.drive(plan, st, 150)  # 15 time units: ~14 t_c, the steady state
    return eng, plan, st


def timed_advance(kern, state, duration, kw):
    """``kern.advance`` of state (pos, vel, w, age; in place) through samples every 0.1 for ``duration``:
    (samples, thread CPU s, wall s, load average before, the kernel's event counts by name)."""
    targets = np.arange(1, int(round(duration / 0.1)) + 1) * 0.1
    load = os.getloadavg()[0]
    w0, c0 = time.perf_counter(), time.thread_time()
    out, _, _ = kern.advance(*state, targets, **kw)
    cpu, wall = time.thread_time() - c0, time.perf_counter() - w0
    return out, cpu, wall, load, dict(zip(kern.COUNT_NAMES, (int(x) for x in kw["counts"])))


def timed(plan, st, b, kicks, skin, duration, kern=K):
    """One run of ``duration`` from the state; skin radius in mean spacings (None: the kernel's)."""
    s = plan.scenes[b]
    pos, vel, w, age = (np.array(x[b]) for x in (st.pos, st.vel, st.w, st.age))
    counts = np.zeros(len(kern.COUNT_NAMES), np.int64)
    stats = np.zeros(1)
    rate = kicks * s.particles.N / (2.0 * plan.mean_free_time[b])
    kw = dict(box=plan.box, sigma=1.0, mass=1.0, q=0.4, r_n=s.collision.normal_restitution,
              rtm=s.collision.max_tangential_restitution, mu=s.collision.friction, tc=float(plan.tc[b]),
              xi0=s.driving.xi0, kick_rate=rate, base=ed._seed_base(s.protocol.seed), counter=int(st.counter[b]),
              next_kick=0.0, local_cells=plan.local_cells, counts=counts, stats=stats)
    if skin is not None:
        kw["skin"] = skin * plan.box / math.sqrt(s.particles.N)
    out, cpu, wall, load, c = timed_advance(kern, (pos, vel, w, age), duration, kw)
    if kern is not K:
        return dict(kicks_per_mft=kicks, duration=duration, cpu_s=cpu, wall_s=wall, load1=load,
                    T_tr=float(np.mean(out["T_tr"])), collisions_per_cpu_s=c["collisions"] / cpu, **c)
    radius = K.skin_radius(s.particles.N, plan.box, 1.0) if skin is None else kw["skin"]
    return dict(kicks_per_mft=kicks, skin_spacings=radius * math.sqrt(s.particles.N) / plan.box, duration=duration, cpu_s=cpu, wall_s=wall,
                load1=load, T_tr=float(np.mean(out["T_tr"])), collisions_per_cpu_s=c["collisions"] / cpu,
                collisions_per_wall_s=c["collisions"] / wall, **c)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--time", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--ref", default="98536a9")
    ap.add_argument("--out", default=str(Path(__file__).with_name("speed.json")))
    args = ap.parse_args()
    from profile import reference_kernel  # noqa: E402  (benchmarks/ed/profile.py)
    ref = reference_kernel(args.ref)
    scene = load_scene("paper-fig2-rtm0.4")
    eng, plan, st = steady_start(scene)
    timed(plan, st, 0, 1.0, None, 0.5)  # warm (compiled already by steady_start)
    timed(plan, st, 0, 1.0, None, 0.5, ref)  # compile or load the reference
    runs = []
    ref_runs = []
    ratios = []
    variants = [(1.0, None), (0.25, None), (4.0, None), (1.0, 0.25), (1.0, 0.6), (1.0, None)]
    for _ in range(args.repeats):
        r = timed(plan, st, 0, 1.0, None, args.time, ref)
        ref_runs.append(r)
        print("reference", json.dumps({k: r[k] for k in ("cpu_s", "collisions_per_cpu_s", "load1")}), flush=True)
        for n, (kicks, skin) in enumerate(variants):
            r = timed(plan, st, 0, kicks, skin, args.time)
            runs.append(r)
            if n == 0:
                ratios.append(ref_runs[-1]["cpu_s"] / r["cpu_s"])
            print(json.dumps({k: r[k] for k in ("kicks_per_mft", "skin_spacings", "cpu_s", "collisions",
                                                "list_rebuilds", "kicks", "stale_events", "collisions_per_cpu_s",
                                                "load1")}), flush=True)
    # Each collision and each kick re-predicts two discs against their lists (a full prediction
    # with its heap update), each stale event one; a list rebuild re-anchors one disc.
    # The variants' median CPU times fit cpu = c_full F + c_rebuild X (F = 2 C + 2 K + S).
    groups = {}
    for r in runs:
        groups.setdefault((r["kicks_per_mft"], r["skin_spacings"]), []).append(r)
    med = [(g[0], float(np.median([x["cpu_s"] for x in g]))) for g in groups.values()]
    A = np.array([[2 * r["collisions"] + 2 * r["kicks"] + r["stale_events"], r["list_rebuilds"]] for r, _ in med], float)
    y = np.array([c for _, c in med])
    cost, *_ = np.linalg.lstsq(A, y, rcond=None)
    skin0 = runs[0]["skin_spacings"]
    default = [r for r in runs if r["kicks_per_mft"] == 1.0 and r["skin_spacings"] == skin0]
    best = min(default, key=lambda r: r["cpu_s"])
    cpu = best["cpu_s"]
    share = {"collisions (2 full predictions each)": float(2 * cost[0] * best["collisions"] / cpu),
             "kicks (2 full predictions each, RNG)": float(2 * cost[0] * best["kicks"] / cpu),
             "stale events (1 full prediction)": float(cost[0] * best["stale_events"] / cpu),
             "list rebuilds (re-anchor, lists, 1 prediction)": float(cost[1] * best["list_rebuilds"] / cpu)}
    result = {"machine": machine(), "scene": scene.name, "N": scene.particles.N, "runs": runs,
              "cost_per_event_ns": {"full_prediction": cost[0] * 1e9, "list_rebuild": cost[1] * 1e9},
              "default_run": best, "share_of_cpu_time_default": share,
              "reference_commit": args.ref, "reference_runs": ref_runs, "speedup_over_reference_per_repeat": ratios,
              "speedup_over_reference": float(np.median(ratios)),
              "fit_residual_rms_s": float(np.sqrt(np.mean((A @ cost - y) ** 2)))}
    Path(args.out).write_text(json.dumps(result, indent=1))
    print(json.dumps({k: result[k] for k in ("cost_per_event_ns", "share_of_cpu_time_default")}, indent=1))
    print("default:", best["collisions_per_cpu_s"], "collisions per CPU second at load", best["load1"],
          "; over the cell kernel", result["speedup_over_reference"], ratios)


if __name__ == "__main__":
    main()
