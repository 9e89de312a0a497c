"""ED kernel speed before and after, in one process, with the time split per event type.

N = 11025, phi = 0.34, paper-fig2-rtm0.4 (r_n = 0.95, r_t^m = 0.4, mu = 0.5, xi0 = 1) in its
driven steady state (elastic equilibration, then 15 driven time units with the engine's
defaults). From that one state the reference kernels (``roughgas/ed_kernel.py`` at the commits
``--ref``, loaded from git; the first is "before") and this tree's kernel ("after") run the
same ``--time`` time units in turn (``--repeats`` alternations), each timed by the thread's CPU
time (``time.thread_time``: the host is shared) with the event counts and a checksum of the
final positions (the same trajectory gives the same sum). Each kernel that has the profile
(``PROFILE_NAMES``) runs once more with it on: the time-stamp counter read around every event
gives cycles per event type (pop to the last calendar or heap update, the predictions
included), of those updates alone, and of the samples; shares are of those cycles, ns per event converts them
at the run's cycles per CPU second (cycles count wall time: when the thread is descheduled
they run on, so on a loaded host the shares are the reliable part).

    PYTHONPATH=src python benchmarks/ed/profile.py [--ref C1 C2] [--time 10] [--repeats 3]
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine  # noqa: E402
from speed import steady_start, timed_advance  # noqa: E402

from roughgas import ed  # noqa: E402
from roughgas import ed_kernel as K  # noqa: E402
from roughgas.scenes import load_scene  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


def reference_kernel(commit: str):
    """``roughgas.ed_kernel`` as of ``commit``, imported as roughgas._ed_kernel_ref (its relative
    imports resolve in this tree's package, which they share)."""
    src = subprocess.run(["git", "-C", str(REPO), "show", f"{commit}:src/roughgas/ed_kernel.py"], check=True,
                         capture_output=True, text=True).stdout
    d = Path(tempfile.mkdtemp(prefix="ed_ref_"))
    f = d / "_ed_kernel_ref.py"
    f.write_text(src)
    spec = importlib.util.spec_from_file_location("roughgas._ed_kernel_ref", f)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def run(kern, plan, st, duration, profile=False, kicks=None, **extra):
    s = plan.scenes[0]
    pos, vel, w, age = (np.array(x[0]) for x in (st.pos, st.vel, st.w, st.age))
    counts = np.zeros(len(kern.COUNT_NAMES), np.int64)
    kw = dict(box=plan.box, sigma=1.0, mass=1.0, q=0.4, r_n=s.collision.normal_restitution,
              rtm=s.collision.max_tangential_restitution, mu=s.collision.friction, tc=float(plan.tc[0]),
              xi0=s.driving.xi0,
              kick_rate=float(plan.kick_rate[0]) * (1.0 if kicks is None else kicks / plan.kicks_mft), base=ed._seed_base(s.protocol.seed),
              counter=int(st.counter[0]), next_kick=float(st.next_kick[0]), local_cells=plan.local_cells,
              counts=counts, stats=np.zeros(1))
    kw.update(extra)  # a kernel's own knobs (cell_side of the cell kernel, skin of the list kernel)
    prof = None
    if profile:
        prof = np.zeros((len(kern.PROFILE_NAMES), 2), np.int64)
        kw["profile"] = prof
    out, cpu, wall, load, c = timed_advance(kern, (pos, vel, w, age), duration, kw)
    r = dict(cpu_s=cpu, wall_s=wall, load1=load, T_tr=float(np.mean(out["T_tr"])),
             collisions_per_cpu_s=c["collisions"] / cpu, counts=c, final_pos_checksum=float(np.sum(pos)))
    if profile:
        r["profile"] = {n: {"cycles": int(prof[k, 0]), "events": int(prof[k, 1])} for k, n in enumerate(kern.PROFILE_NAMES)}
    return r


def split(r):
    """Shares of the profiled cycles and ns per event (at the profiled run's cycles per CPU second)."""
    p = r["profile"]
    total = sum(v["cycles"] for n, v in p.items() if n not in ("heap_updates", "calendar_updates"))
    hz = total / r["cpu_s"]
    return {n: {"share": p[n]["cycles"] / total, "ns_per_event": 1e9 * p[n]["cycles"] / hz / max(p[n]["events"], 1),
                "events": p[n]["events"]} for n in p} | {"cycles_per_cpu_s": hz}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ref", nargs="+", default=["98536a9"])
    ap.add_argument("--time", type=float, default=10.0)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=str(Path(__file__).with_name("profile.json")))
    args = ap.parse_args()
    kernels = {"before": reference_kernel(args.ref[0])}
    for c in args.ref[1:]:
        kernels[c] = reference_kernel(c)
    kernels["after"] = K
    scene = load_scene("paper-fig2-rtm0.4")
    eng, plan, st = steady_start(scene)
    for kern in kernels.values():  # compile (or load from the cache) and warm
        run(kern, plan, st, 0.2, profile=hasattr(kern, "PROFILE_NAMES"))
    variants = {n: (k, None) for n, k in kernels.items()}
    variants["after, ed_kicks 0.25"] = (K, 0.25)  # the knob's speed (the default stays 1: see README)
    runs = {n: [] for n in variants}
    for _ in range(args.repeats):
        for name, (kern, kicks) in variants.items():
            r = run(kern, plan, st, args.time, kicks=kicks)
            runs[name].append(r)
            print(name, json.dumps({k: r[k] for k in ("cpu_s", "collisions_per_cpu_s", "load1")}), flush=True)
    prof = {n: run(k, plan, st, args.time, profile=True) for n, k in kernels.items() if hasattr(k, "PROFILE_NAMES")}
    sp = {n: split(r) for n, r in prof.items()}
    med = {n: float(np.median([r["collisions_per_cpu_s"] for r in v])) for n, v in runs.items()}
    best = {n: float(np.max([r["collisions_per_cpu_s"] for r in v])) for n, v in runs.items()}
    result = {"machine": machine(), "scene": scene.name, "N": scene.particles.N, "ref_commits": args.ref,
              "duration": args.time, "median_collisions_per_cpu_s": med, "best_collisions_per_cpu_s": best,
              "speedup_median": med["after"] / med["before"], "speedup_best": best["after"] / best["before"],
              "skin_radius_after": K.skin_radius(scene.particles.N, plan.box, scene.particles.diameter),
              "split": sp, "runs": runs, "profiled_runs": prof}
    Path(args.out).write_text(json.dumps(result, indent=1))
    print(json.dumps(sp, indent=1))
    print("median collisions per CPU s:", med, "best", best, "speedup", result["speedup_median"], result["speedup_best"])


if __name__ == "__main__":
    main()
