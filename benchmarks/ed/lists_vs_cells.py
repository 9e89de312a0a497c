"""The neighbour-list kernel against the cell kernel it replaced: the same trajectory to round-off, the same steady state.

1. Trajectory: from the driven steady state of speed.py (paper-fig2-rtm0.4, N = 11025) both
   kernels run ``--short`` time units; while round-off has not grown (the discs' chaos doubles a
   difference about every collision) the final positions agree to ~1e-12: the two kernels
   process the same collisions and kicks (an event missed or added would move discs by ~sigma).
2. Steady state: paper-fig2-rtm0.4 at N = 2000 (the engine's protocol, ``--duration`` time units,
   steady state over the last 90%, seeds ``--seeds``) run by ``roughgas.ed`` with either kernel;
   the kernels' trajectories part at round-off and then differ, so the means are compared within
   their errors (the seeds pooled with inverse-variance weights; benchmarks/ed/kicks_long.py's way).

The cell kernel is ``src/roughgas/ed_kernel.py`` at ``--ref`` (the last commit with cells).

    PYTHONPATH=src python benchmarks/ed/lists_vs_cells.py [--ref 98536a9] [--duration 1000] [--seeds 1 2 3]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine  # noqa: E402
from profile import reference_kernel, run  # noqa: E402
from speed import steady_start  # noqa: E402

from roughgas import ed  # noqa: E402
from roughgas import ed_kernel as K  # noqa: E402
from roughgas.output import measured_steady_state  # noqa: E402
from roughgas.scenes import load_scene  # noqa: E402

KEYS = ("T_tr", "T_tr_local", "R")


def pooled(rows, k):
    w = np.array([1.0 / r[k + "_err"] ** 2 for r in rows])
    x = np.array([r[k] for r in rows])
    return float(np.sum(w * x) / np.sum(w)), float(1.0 / math.sqrt(np.sum(w)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ref", default="98536a9")
    ap.add_argument("--short", type=float, default=2.0)
    ap.add_argument("--duration", type=float, default=1000.0)
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--out", default=str(Path(__file__).with_name("lists_vs_cells.json")))
    args = ap.parse_args()
    cells = reference_kernel(args.ref)
    cells.skin_radius = lambda *a: float("nan")  # named in roughgas.ed's info; the cell kernel has none
    kernels = {"cells": cells, "lists": K}
    # 1. the same trajectory to round-off
    scene = load_scene("paper-fig2-rtm0.4")
    _, plan, st = steady_start(scene)
    final = {}
    short = {}
    for name, kern in kernels.items():
        r = run(kern, plan, st, args.short)
        pos = np.array(st.pos[0])
        final[name] = r
        short[name] = {k: r[k] for k in ("cpu_s", "load1", "collisions_per_cpu_s", "final_pos_checksum", "counts")}
    # the runs' final positions (run() works on copies: repeat them here to keep the arrays)
    outs = {}
    for name, kern in kernels.items():
        pos, vel, w, age = (np.array(x[0]) for x in (st.pos, st.vel, st.w, st.age))
        s = plan.scenes[0]
        counts = np.zeros(len(kern.COUNT_NAMES), np.int64)
        targets = np.arange(1, int(round(args.short / 0.1)) + 1) * 0.1
        kern.advance(pos, vel, w, age, targets, box=plan.box, sigma=1.0, mass=1.0, q=0.4,
                     r_n=s.collision.normal_restitution, rtm=s.collision.max_tangential_restitution,
                     mu=s.collision.friction, tc=float(plan.tc[0]), xi0=s.driving.xi0, kick_rate=float(plan.kick_rate[0]),
                     base=ed._seed_base(s.protocol.seed), counter=int(st.counter[0]), next_kick=float(st.next_kick[0]),
                     local_cells=plan.local_cells, counts=counts, stats=np.zeros(1))
        outs[name] = (pos, vel, counts)
    d = outs["lists"][0] - outs["cells"][0]
    d -= plan.box * np.round(d / plan.box)
    same = {"time_units": args.short, "N": scene.particles.N,
            "collisions": {n: int(o[2][0]) for n, o in outs.items()},
            "kicks": {n: int(o[2][2]) for n, o in outs.items()},
            "max_position_difference": float(np.max(np.abs(d))),
            "max_velocity_difference": float(np.max(np.abs(outs["lists"][1] - outs["cells"][1])))}
    print(json.dumps(same), flush=True)
    # 2. the steady state at N = 2000
    rows = {n: [] for n in kernels}
    for seed in args.seeds:
        for name, kern in kernels.items():
            ed.K = kern
            sc = load_scene("paper-fig2-rtm0.4").replace(**{"particles.N": 2000, "protocol.duration": args.duration,
                                                           "protocol.seed": seed})
            r = ed.run(sc)
            m = measured_steady_state(r, 0.9)
            row = {"seed": seed, "collisions": r.info["collisions"], "wall_s": r.info["wall_s"],
                   **{k: m[k] for k in KEYS}, **{k + "_err": m[k + "_err"] for k in KEYS}}
            rows[name].append(row)
            print(name, json.dumps(row), flush=True)
    ed.K = K
    pool = {n: {k: pooled(v, k) for k in KEYS} for n, v in rows.items()}
    diff = {k: {"lists_over_cells": pool["lists"][k][0] / pool["cells"][k][0],
                "error": math.hypot(pool["lists"][k][1] / pool["cells"][k][0],
                                    pool["lists"][k][0] * pool["cells"][k][1] / pool["cells"][k][0] ** 2)}
            for k in KEYS}
    for k in KEYS:
        diff[k]["combined_errors"] = abs(diff[k]["lists_over_cells"] - 1) / diff[k]["error"]
    result = {"machine": machine(), "ref_cells_kernel": args.ref, "scene": "paper-fig2-rtm0.4",
              "same_trajectory": same, "short_runs": short, "steady_N": 2000, "duration": args.duration,
              "window_fraction": 0.9, "seeds": args.seeds, "rows": rows, "pooled": pool, "lists_over_cells": diff}
    Path(args.out).write_text(json.dumps(result, indent=1))
    print(json.dumps(diff, indent=1))


if __name__ == "__main__":
    main()
