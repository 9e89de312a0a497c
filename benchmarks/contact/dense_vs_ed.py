"""Soft spheres (both tangential laws) against the event-driven engine at the paper's density.

Scene: paper-fig2-rtm0.4 (phi = 0.34, r_n = 0.95, r_t^m = 0.4, mu = 0.5) at N = 2000, 60 time
units after the protocol's equilibration; steady values over 30 < t < 60 with blocking errors
(``roughgas.output.measured_steady_state``, one standard deviation). The soft runs use the default
numerics (t_n = 0.02 mean free times, 20 steps per contact) and share one vmapped batch and seed;
the ED runs (``roughgas.ed``, the hard-sphere rule exactly) use two seeds, averaged with
inverse-variance weights. Writes benchmarks/contact/dense_vs_ed.json and prints a markdown table.

    PYTHONPATH=src python benchmarks/contact/dense_vs_ed.py [--duration 60] [--N 2000]
"""

import argparse
import json
import math
import os
import subprocess
import time
from pathlib import Path

from roughgas import ed, simulate
from roughgas.output import measured_steady_state
from roughgas.scenes import load_scene

HERE = Path(__file__).resolve().parent
ap = argparse.ArgumentParser()
ap.add_argument("--duration", type=float, default=60.0)
ap.add_argument("--N", type=int, default=2000)
args = ap.parse_args()
base = load_scene("paper-fig2-rtm0.4").replace(**{"particles.N": args.N, "protocol.duration": args.duration})
load0 = os.getloadavg()[0]


def summary(label, r, seed):
    s = measured_steady_state(r)
    row = dict(engine=label, seed=seed, T_tr=s["T_tr"], T_tr_err=s["T_tr_err"], R=s["R"], R_err=s["R_err"],
               window=s["window"], reliable=s["reliable"], wall_s=r.info.get("wall_s"))
    print(json.dumps(row), flush=True)
    return row


rows = []
t0 = time.time()
laws = ("impulse_ratio", "cundall_strack")
soft = simulate.run_batch([base.replace(**{"collision.tangential_model": m, "protocol.seed": 1}) for m in laws])
for m, r in zip(laws, soft):
    assert r.info["tangential_model"] == m
    rows.append(summary(f"soft {m}", r, 1))
soft_wall = time.time() - t0
eds = [summary("ED", ed.run(base.replace(**{"protocol.seed": sd})), sd) for sd in (1, 2)]
rows += eds


def combine(key):
    w = [1.0 / r[key + "_err"] ** 2 for r in eds]
    return sum(wi * r[key] for wi, r in zip(w, eds)) / sum(w), 1.0 / math.sqrt(sum(w))


(T, Te), (R, Re) = combine("T_tr"), combine("R")
ref = dict(T_tr=T, T_tr_err=Te, R=R, R_err=Re)
for r in rows[:2]:
    r["T_tr_dev"] = r["T_tr"] / T - 1.0
    r["T_tr_dev_err"] = math.hypot(r["T_tr_err"] / T, r["T_tr"] * Te / T ** 2)
    r["R_dev"] = r["R"] / R - 1.0
    r["R_dev_err"] = math.hypot(r["R_err"] / R, r["R"] * Re / R ** 2)
commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=HERE).stdout.strip()
out = dict(scene="paper-fig2-rtm0.4", N=args.N, duration=args.duration, commit=commit, load1_start=load0,
           load1_end=os.getloadavg()[0], soft_batch_wall_s=soft_wall, ed_combined=ref, rows=rows)
tmp = HERE / "dense_vs_ed.json.tmp"
tmp.write_text(json.dumps(out, indent=1))
tmp.replace(HERE / "dense_vs_ed.json")
print("| run | seed | T_tr | R | T_tr vs ED | R vs ED |\n|---|---|---|---|---|---|")
for r in rows:
    dev = (f"{100 * r['T_tr_dev']:+.1f} +- {100 * r['T_tr_dev_err']:.1f}% | {100 * r['R_dev']:+.1f} +- {100 * r['R_dev_err']:.1f}%"
           if "R_dev" in r else "reference | reference")
    print(f"| {r['engine']} | {r['seed']} | {r['T_tr']:.4f} +- {r['T_tr_err']:.4f} | {r['R']:.4f} +- {r['R_err']:.4f} | {dev} |")
print(f"| ED combined | 1, 2 | {T:.4f} +- {Te:.4f} | {R:.4f} +- {Re:.4f} | | |")
