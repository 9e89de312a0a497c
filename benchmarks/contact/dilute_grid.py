"""The issue-10 dilute grid: soft impulse_ratio steady states against DSMC on 12 scenes.

phi = 0.05 (`dilute`), mu in {0.1, 0.5, 1} x r_n in {0.9, 0.95} x r_t^m in {0, 0.4}: the protocol
of tests/test_impulse_ratio_physics.py (one definition: this script imports it), at its
ROUGHGAS_FULL size by default (N = 1000, 100 time units; every scene in one soft vmapped batch,
seeds 100 + k; DSMC 8 seeds per scene, kick_sawtooth 0.02). The error of a deviation combines
the soft run's sigma (the spread of the DSMC seeds' window means: one run of this N and window)
and the DSMC mean's sigma / sqrt(8). Writes dilute_grid_N{N}_t{DURATION}.json next to this file.

    PYTHONPATH=src python benchmarks/contact/dilute_grid.py [N] [DURATION]
"""

from __future__ import annotations

import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent / "tests"))

import test_impulse_ratio_physics as P  # noqa: E402  (the test's protocol: one definition)
from roughgas import dsmc  # noqa: E402
from roughgas import simulate as sim  # noqa: E402
from roughgas.io import write_bytes_atomic  # noqa: E402


def _cpu():
    a, b = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return a.ru_utime + a.ru_stime + b.ru_utime + b.ru_stime


def main(n=1000, duration=100.0):
    P.GRID = [(mu, r_n, rtm) for mu in (0.1, 0.5, 1.0) for r_n in (0.9, 0.95) for rtm in (0.0, 0.4)]
    P.N, P.DURATION = int(n), float(duration)
    load0, cpu0, wall0 = os.getloadavg()[0], _cpu(), time.time()
    scenes, t_skip = P._scenes()
    soft = sim.run_batch(scenes)
    cpu_soft, wall_soft = _cpu() - cpu0, time.time() - wall0
    reps = [s.replace(**{"protocol.seed": 1000 * (k + 1) + j}) for k, s in enumerate(scenes) for j in range(P.DSMC_SEEDS)]
    hard = dsmc.run_batch(reps, kick_sawtooth=P.KICK_SAWTOOTH)
    rows = []
    for k, (s, a) in enumerate(zip(scenes, soft)):
        ta, ra = P._window_means(a, t_skip)
        m = np.array([P._window_means(b, t_skip) for b in hard[k * P.DSMC_SEEDS:(k + 1) * P.DSMC_SEEDS]])
        tb, rb = m.mean(axis=0)
        st, sr = m.std(axis=0, ddof=1)
        c = s.collision
        et, er = st * math.sqrt(1 + 1 / P.DSMC_SEEDS) / tb, sr * math.sqrt(1 + 1 / P.DSMC_SEEDS) / rb
        rows.append({"mu": c.friction, "r_n": c.normal_restitution, "r_t_max": c.max_tangential_restitution,
                     "seed": s.protocol.seed, "T_tr_soft": ta, "T_tr_dsmc": tb, "R_soft": ra, "R_dsmc": rb,
                     "T_tr_dev": ta / tb - 1, "T_tr_dev_err": et, "R_dev": ra / rb - 1, "R_dev_err": er,
                     "T_tr_within_1pct_plus_2sigma": bool(abs(ta / tb - 1) < 0.01 + 2 * et),
                     "R_within_2pct_plus_2sigma": bool(abs(ra / rb - 1) < 0.02 + 2 * er)})
        print("mu %.2g r_n %.2g r_t^m %.2g | T_tr %+.4f +- %.4f | R %+.4f +- %.4f" % (
            c.friction, c.normal_restitution, c.max_tangential_restitution, ta / tb - 1, et, ra / rb - 1, er))
    commit = subprocess.run(["git", "-C", str(HERE), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    out = {"N": P.N, "duration": P.DURATION, "t_skip": t_skip, "dsmc_seeds": P.DSMC_SEEDS,
           "kick_sawtooth": P.KICK_SAWTOOTH, "tangential_model": soft[0].info["tangential_model"],
           "commit": commit, "load_start": load0, "load_end": os.getloadavg()[0],
           "cpu_s_soft": cpu_soft, "wall_s_soft": wall_soft, "cpu_s_total": _cpu() - cpu0,
           "wall_s_total": time.time() - wall0, "rows": rows}
    name = f"dilute_grid_N{P.N}_t{P.DURATION:g}.json"
    write_bytes_atomic(HERE / name, (json.dumps(out, indent=1) + "\n").encode())
    print(json.dumps({k: v for k, v in out.items() if k != "rows"}))


if __name__ == "__main__":
    main(*sys.argv[1:])
