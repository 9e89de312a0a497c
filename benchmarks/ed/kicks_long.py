"""How finely the pair kicks must resolve the noise: long runs at ed_kicks = 4, 2, 1, 0.5, 0.25 (kicks_long.json).

The scene of the speed benchmark, paper-fig2-rtm0.4 (phi = 0.34, r_n = 0.95, r_t^m = 0.4,
mu = 0.5, xi0 = 1), at N = 2000 for ``--duration`` time units (t_c ~ 1), the engine's protocol
(elastic equilibration, then the rule and the driving), steady state over the last 90%; each
ed_kicks value runs ``--seeds`` independent seeds. The injected power is the same at every
ed_kicks (roughgas.ed); only the kicks' size (s^2 ~ xi0^2 t_mf / ed_kicks per component) and
so the time resolution of the noise change. Writes benchmarks/ed/kicks_long.json (``--append``:
adds to the rows already there); the summary pools the seeds (inverse-variance weights) and
compares each ed_kicks value with the finest one run.

    PYTHONPATH=src nice -n 10 python benchmarks/ed/kicks_long.py --duration 2000 --seeds 3 --kicks 1,0.5,0.25
    PYTHONPATH=src nice -n 10 python benchmarks/ed/kicks_long.py --duration 2000 --seeds 3 --kicks 4,2 --append
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from _machine import machine  # noqa: E402

from roughgas import ed  # noqa: E402
from roughgas.output import measured_steady_state  # noqa: E402
from roughgas.scenes import load_scene  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--N", type=int, default=2000)
ap.add_argument("--duration", type=float, default=4000.0)
ap.add_argument("--kicks", default="1,0.5,0.25")
ap.add_argument("--seeds", type=int, default=1)
ap.add_argument("--out", default=str(Path(__file__).with_name("kicks_long.json")))
ap.add_argument("--append", action="store_true")
args = ap.parse_args()
KEYS = ("T_tr", "T_rot", "R", "T_tr_local")
rows = json.loads(Path(args.out).read_text())["rows"] if args.append else []
t0 = time.perf_counter()
for seed in range(1, args.seeds + 1):
    for kicks in (float(x) for x in args.kicks.split(",")):
        scene = load_scene("paper-fig2-rtm0.4").replace(**{
            "particles.N": args.N, "protocol.duration": args.duration, "protocol.seed": seed,
            "numerics.ed_kicks": kicks})
        c0 = time.process_time()
        r = ed.run(scene)
        s = measured_steady_state(r, 0.9)
        row = dict(kicks_per_mft=kicks, seed=seed, cpu_s=time.process_time() - c0, load1=os.getloadavg()[0],
                   collisions=r.info["collisions"], kicks=r.info["kicks"], reliable=s["reliable"],
                   **{k: s[k] for k in KEYS}, **{k + "_err": s[k + "_err"] for k in KEYS})
        rows.append(row)
        print(json.dumps(row), flush=True)
# each ed_kicks value against the finest, combined standard errors
finest = max(r["kicks_per_mft"] for r in rows)
ref = [r for r in rows if r["kicks_per_mft"] == finest]


def pooled(rs, k):
    w = np.array([1.0 / r[k + "_err"] ** 2 for r in rs])
    x = np.array([r[k] for r in rs])
    return float(np.sum(w * x) / np.sum(w)), float(1.0 / np.sqrt(np.sum(w)))


summary = {}
for kicks in sorted({r["kicks_per_mft"] for r in rows}, reverse=True):
    rs = [r for r in rows if r["kicks_per_mft"] == kicks]
    summary[str(kicks)] = {}
    for k in KEYS:
        m, e = pooled(rs, k)
        m0, e0 = pooled(ref, k)
        summary[str(kicks)][k] = dict(mean=m, err=e, ratio_to_finest=m / m0, ratio_err=float(np.hypot(e / m, e0 / m0)))
out = dict(machine=machine(), scene="paper-fig2-rtm0.4", N=args.N, duration=args.duration, window="last 90%",
           finest=finest, rows=rows, summary=summary, wall_s_last_invocation=time.perf_counter() - t0)
Path(args.out).write_text(json.dumps(out, indent=1))
print(json.dumps(summary, indent=1))
