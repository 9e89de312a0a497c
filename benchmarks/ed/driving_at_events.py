"""Driving at the discs' own events instead of Poisson pair kicks (driving_at_events.json).

The idea: a disc's white noise since its last kick, N(0, xi0^2 tau) per component (tau = time
since that kick), given at an event where the disc is re-predicted anyway, would make the
kicks cost no extra prediction. Variants of ``[numerics] ed_driving`` in the kernel of the
commit recorded in the result (removed from the engine afterwards: see benchmarks/ed/README.md):

- ``at_collisions``: both partners' noise given just before the rule (a pair the noise turns
  apart does not collide: counted as ``kick_separations``);
- ``at_crossings``: at cell crossings (the crossing then re-predicts over all 9 cells);
- ``at_collisions_and_crossings``: both.

Momentum: the kicks are independent; the mean velocity is removed at every sample time (a
Galilean shift: the predicted collisions stay valid, the cell walls' times are found again). The
injected power is m xi0^2 per disc exactly (the taus of a disc add up to the elapsed time). Kicks
at stale events were tried too and loop: a stale kick invalidates the partner's prediction,
whose stale kick invalidates this disc's, at ever shorter intervals.

paper-fig2-rtm0.4 at N = 2000, ``--duration`` time units, steady state over the last 90%,
against ``pair_kicks`` (the engine's default) with the same seed.

The ``ed_driving`` key exists only at that commit (c4dbaae); to repeat the measurement:

    git worktree add ../ed_events c4dbaae && cd ../ed_events
    PYTHONPATH=src nice -n 5 python benchmarks/ed/driving_at_events.py --duration 1000
"""

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from _machine import machine  # noqa: E402

from roughgas import ed  # noqa: E402
from roughgas.output import measured_steady_state  # noqa: E402
from roughgas.scenes import load_scene  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--N", type=int, default=2000)
ap.add_argument("--duration", type=float, default=1000.0)
ap.add_argument("--seed", type=int, default=1)
ap.add_argument("--modes", default="pair_kicks,at_collisions,at_crossings,at_collisions_and_crossings")
ap.add_argument("--out", default=str(Path(__file__).with_name("driving_at_events.json")))
args = ap.parse_args()
KEYS = ("T_tr", "T_rot", "R", "T_tr_local")
rows = []
for mode in args.modes.split(","):
    scene = load_scene("paper-fig2-rtm0.4").replace(**{
        "particles.N": args.N, "protocol.duration": args.duration, "protocol.seed": args.seed,
        "numerics.ed_driving": mode})
    c0 = time.process_time()
    r = ed.run(scene)
    s = measured_steady_state(r, 0.9)
    row = dict(mode=mode, seed=args.seed, cpu_s=time.process_time() - c0, load1=os.getloadavg()[0],
               **{k: r.info[k] for k in ("collisions", "kicks", "kick_separations", "cell_crossings", "stale_events")},
               reliable=s["reliable"], **{k: s[k] for k in KEYS}, **{k + "_err": s[k + "_err"] for k in KEYS})
    rows.append(row)
    print(json.dumps(row), flush=True)
ref = rows[0]
summary = {r["mode"]: {k: dict(ratio=r[k] / ref[k], ratio_err=((r[k + "_err"] / r[k]) ** 2 + (ref[k + "_err"] / ref[k]) ** 2) ** 0.5)
                       for k in KEYS} for r in rows}
commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                        cwd=Path(__file__).parent).stdout.strip()
out = dict(machine=machine(), kernel_commit=commit, scene="paper-fig2-rtm0.4", N=args.N, duration=args.duration,
           window="last 90%", rows=rows, summary_against_pair_kicks=summary)
Path(args.out).write_text(json.dumps(out, indent=1))
print(json.dumps(summary, indent=1))
