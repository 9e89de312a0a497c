"""Dilute steady state of both tangential laws against DSMC (the issue-10 scene, before/after).

Scene: `dilute` with r_n = 0.9, r_t^m = 0.4, mu = 0.5 (phi = 0.05), N = 1000, started at the
mean-field (coulomb closure) steady state (T_tr = T_eq, T_rot = R T_eq, no equilibration), run
for ``--duration`` time units and averaged over t > 1.2 t_c. Both soft laws run in one batch with
seed 1 at the default numerics; DSMC (``roughgas.dsmc``, the exact rule, kick_sawtooth 0.02)
runs 8 seeds: their mean is the reference and the spread of their window means is the error of
one run of this N and window. Writes benchmarks/contact/dilute_vs_dsmc.json.

    PYTHONPATH=src python benchmarks/contact/dilute_vs_dsmc.py [--duration 100] [--N 1000]
"""

import argparse
import json
import math
import os
import subprocess
import time
from pathlib import Path

import numpy as np

from roughgas import dsmc, simulate
from roughgas.meanfield import steady_state
from roughgas.scenes import load_scene

HERE = Path(__file__).resolve().parent
ap = argparse.ArgumentParser()
ap.add_argument("--duration", type=float, default=100.0)
ap.add_argument("--N", type=int, default=1000)
args = ap.parse_args()
SEEDS = 8
s = load_scene("dilute").replace(**{"particles.N": args.N, "collision.friction": 0.5,
                                    "collision.normal_restitution": 0.9, "collision.max_tangential_restitution": 0.4})
ss = steady_state(s.meanfield_params, "coulomb")
t_eq, r_eq, t_skip = float(ss.T_tr_eq), float(ss.R), 1.2 * float(ss.t_c)
s = s.replace(**{"protocol.initial_temperature": t_eq, "protocol.initial_spin_temperature": r_eq * t_eq,
                 "protocol.equilibration_time": 0.0, "protocol.duration": args.duration,
                 "protocol.sample_interval": 0.25, "numerics.chunk_time": 25.0})
load0 = os.getloadavg()[0]


def window(r):
    keep = np.asarray(r.t) >= t_skip
    a, b = np.asarray(r.T_tr)[keep], np.asarray(r.T_rot)[keep]
    return float(a.mean()), float(b.mean() / a.mean())


t0 = time.time()
laws = ("impulse_ratio", "cundall_strack")
soft = simulate.run_batch([s.replace(**{"collision.tangential_model": m, "protocol.seed": 1}) for m in laws])
soft_wall = time.time() - t0
hard = dsmc.run_batch([s.replace(**{"protocol.seed": 1000 + j}) for j in range(SEEDS)], kick_sawtooth=0.02)
m = np.array([window(r) for r in hard])
(tb, rb), (st, sr) = m.mean(axis=0), m.std(axis=0, ddof=1)
rows = []
for law, r in zip(laws, soft):
    ta, ra = window(r)
    rows.append(dict(engine=f"soft {law}", seed=1, T_tr=ta, R=ra, T_tr_dev=ta / tb - 1, R_dev=ra / rb - 1,
                     T_tr_dev_err=st * math.sqrt(1 + 1 / SEEDS) / tb, R_dev_err=sr * math.sqrt(1 + 1 / SEEDS) / rb))
    print(json.dumps(rows[-1]), flush=True)
commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=HERE).stdout.strip()
out = dict(scene="dilute r_n=0.9 r_t^m=0.4 mu=0.5", N=args.N, duration=args.duration, t_skip=t_skip, commit=commit,
           meanfield=dict(T_tr=t_eq, R=r_eq), dsmc=dict(T_tr=float(tb), R=float(rb), T_tr_err_one_run=float(st),
                                                       R_err_one_run=float(sr), seeds=SEEDS, kick_sawtooth=0.02),
           load1_start=load0, load1_end=os.getloadavg()[0], soft_batch_wall_s=soft_wall, rows=rows)
tmp = HERE / "dilute_vs_dsmc.json.tmp"
tmp.write_text(json.dumps(out, indent=1))
tmp.replace(HERE / "dilute_vs_dsmc.json")
print(json.dumps(out["dsmc"]))
