"""ED against DSMC at phi = 0.34: the local T_tr and the collective-flow excess of the global T_tr against N.

Scene paper-fig2-rtm0.4 (r_n = 0.95, r_t^m = 0.4, mu = 0.5, xi0 = 1); ED at N = 2000, 11025,
40000, DSMC (homogeneous, molecular chaos: no flow) at N = 11025; steady state over the last half
of ``duration`` time units (t_c ~ 1). The global T_tr = m <|v - V|^2>/2 includes the kinetic
energy of the collective flow the random driving excites; T_tr_local (relative to the mean flow
of cells of ~16 discs) removes most of it. Writes benchmarks/ed/collective.json and .png
(``--out collective_long``: collective_long.json and .png).

    PYTHONPATH=src python benchmarks/ed/collective.py [--duration 100] [--out collective]
"""

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from _machine import machine  # noqa: E402

from roughgas import dsmc, ed  # noqa: E402
from roughgas.output import measured_steady_state  # noqa: E402
from roughgas.scenes import load_scene  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--duration", type=float, default=100.0)
ap.add_argument("--sizes", default="2000,11025,40000")
ap.add_argument("--out", default="collective", help="stem of the result files in benchmarks/ed/")
args = ap.parse_args()
base = load_scene("paper-fig2-rtm0.4").replace(**{"protocol.duration": args.duration})
rows = []
t0 = time.perf_counter()
r = dsmc.run(base.replace(**{"protocol.seed": 1}), kick_sawtooth=0.02)
s = measured_steady_state(r)
ref = dict(engine="dsmc", N=base.particles.N, T_tr=s["T_tr"], T_tr_err=s["T_tr_err"], R=s["R"], R_err=s["R_err"],
           wall_s=r.info["wall_s"])
print(json.dumps(ref), flush=True)
for N in (int(x) for x in args.sizes.split(",")):
    r = ed.run(base.replace(**{"particles.N": N}))
    s = measured_steady_state(r)
    row = dict(engine="ed", N=N, T_tr=s["T_tr"], T_tr_err=s["T_tr_err"], T_tr_local=s["T_tr_local"],
               T_tr_local_err=s["T_tr_local_err"], R=s["R"], R_err=s["R_err"], local_cells=r.info["T_tr_local_cells"],
               collisions_per_s=r.info["collisions_per_s"], wall_s=r.info["wall_s"],
               global_over_dsmc=s["T_tr"] / ref["T_tr"], local_over_dsmc=s["T_tr_local"] / ref["T_tr"],
               R_over_dsmc=s["R"] / ref["R"])
    rows.append(row)
    print(json.dumps(row), flush=True)
out = dict(machine=machine(), scene=base.name, duration=args.duration, window="last half", dsmc=ref, ed=rows,
           load1_end=os.getloadavg()[0], total_wall_s=time.perf_counter() - t0)
Path(__file__).with_name(args.out + ".json").write_text(json.dumps(out, indent=1))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

fig, ax = plt.subplots(figsize=(5, 3.5))
Ns = [x["N"] for x in rows]
ax.errorbar(Ns, [x["global_over_dsmc"] for x in rows], [x["T_tr_err"] / ref["T_tr"] for x in rows], fmt="o-",
            label="ED global T_tr")
ax.errorbar(Ns, [x["local_over_dsmc"] for x in rows], [x["T_tr_local_err"] / ref["T_tr"] for x in rows], fmt="s-",
            label="ED local T_tr (cells of ~16 discs)")
ax.axhline(1.0, color="k", lw=0.8, label="DSMC (no flow)")
ax.set_xscale("log")
ax.set_xlabel("N")
ax.set_ylabel("T_tr / T_tr(DSMC)")
ax.set_title("phi = 0.34, r_n = 0.95, r_t^m = 0.4, mu = 0.5")
ax.legend(fontsize=8)
fig.tight_layout()
fig.savefig(Path(__file__).with_name(args.out + ".png"), dpi=120)
