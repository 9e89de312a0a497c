"""This tree's ED kernel against an earlier one that should run the same trajectory bit for bit.

From the driven steady state of speed.py (paper-fig2-rtm0.4, N = 11025) both kernels run
``--time`` time units (samples every 0.1); the result records each one's event counts and the
largest differences of the final positions, velocities and spins (zero when the two process the
same events with the same arithmetic; a tie between two equal event times handled in another
order would show as round-off growing by the chaos, an event missed or added as ~sigma).

    PYTHONPATH=src python benchmarks/ed/same_trajectory.py [--ref d2aac41] [--time 10]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from _machine import machine  # noqa: E402
from profile import reference_kernel  # noqa: E402
from speed import steady_start, timed_advance  # noqa: E402

from roughgas import ed  # noqa: E402
from roughgas import ed_kernel as K  # noqa: E402
from roughgas.scenes import load_scene  # noqa: E402


def final_state(kern, plan, st, duration):
    s = plan.scenes[0]
    state = tuple(np.array(x[0]) for x in (st.pos, st.vel, st.w, st.age))
    kw = dict(box=plan.box, sigma=1.0, mass=1.0, q=0.4, r_n=s.collision.normal_restitution,
              rtm=s.collision.max_tangential_restitution, mu=s.collision.friction, tc=float(plan.tc[0]),
              xi0=s.driving.xi0, kick_rate=float(plan.kick_rate[0]), base=ed._seed_base(s.protocol.seed),
              counter=int(st.counter[0]), next_kick=float(st.next_kick[0]), local_cells=plan.local_cells,
              counts=np.zeros(len(kern.COUNT_NAMES), np.int64), stats=np.zeros(1))
    out, cpu, _, load, counts = timed_advance(kern, state, duration, kw)
    return state, out, counts, cpu, load


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ref", default="d2aac41")
    ap.add_argument("--time", type=float, default=10.0)
    ap.add_argument("--out", default=str(Path(__file__).with_name("same_trajectory.json")))
    args = ap.parse_args()
    ref = reference_kernel(args.ref)
    _, plan, st = steady_start(load_scene("paper-fig2-rtm0.4"))
    (p0, v0, w0, _), o0, c0, cpu0, l0 = final_state(ref, plan, st, args.time)
    (p1, v1, w1, _), o1, c1, cpu1, l1 = final_state(K, plan, st, args.time)
    dp = np.abs(p1 - p0)
    dp = np.minimum(dp, plan.box - dp)  # periodic
    result = {"machine": machine(), "ref_commit": args.ref, "duration": args.time, "N": len(p0),
              "counts": {"ref": c0, "this_tree": c1},
              "max_position_difference": float(dp.max()), "max_velocity_difference": float(np.abs(v1 - v0).max()),
              "max_spin_difference": float(np.abs(w1 - w0).max()),
              "samples_identical": all(bool(np.array_equal(o0[k], o1[k])) for k in o0),
              "cpu_s": {"ref": cpu0, "this_tree": cpu1}, "load1": [l0, l1]}
    Path(args.out).write_text(json.dumps(result, indent=1))
    print(json.dumps({k: result[k] for k in ("counts", "max_position_difference", "max_velocity_difference",
                                             "max_spin_difference", "samples_identical")}, indent=1))


if __name__ == "__main__":
    main()
