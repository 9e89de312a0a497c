"""Every engine against ED at phi = 0.34, N = 11025 (paper-fig2-rtm0.4): error of T_tr, T_rot, R and cost.

The reference is the ED run of collective_long.json (300 time units, steady state over the last
half, with its statistical error); a current ED run of collective.json's 100-unit protocol (made by
benchmarks/simulator/error_cost.py, stage ``dense``) gives ED's wall time. The MF closures' steady states are closed forms (m xi0^2 (1 - 1/N) driving). DSMC
(sequential, kick saw-tooth 0.02) is re-run here, the scene and seed of collective.json, for a
current wall time. The soft-sphere rows are the ``dense`` points of
benchmarks/simulator/error_cost.json (the contact law of that checkout, several t_n and steps
per contact; one run each, blocking errors): the two studies share those runs. Cost: wall
seconds per unit of simulated time, compile excluded (this shared host, load recorded).
Writes benchmarks/ed/vs_engines.json, vs_engines.md and vs_engines.png.

    PYTHONPATH=src python benchmarks/ed/vs_engines.py      # ~1 min (after error_cost.py dense)
"""

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from roughgas import dsmc
from roughgas.meanfield import steady_state
from roughgas.output import driven_meanfield_params, measured_steady_state
from roughgas.scenes import load_scene

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))
from _numerics import numerics_hashes, same_numerics  # noqa: E402
coll = json.loads((HERE / "collective.json").read_text())
dense = json.loads((HERE.parent / "simulator" / "error_cost.json").read_text())["dense"]
ref = dense["reference"]
scene = load_scene(coll["scene"])
rows = []


def err(T_tr, R, T_tr_err=0.0, R_err=0.0, T_rot_err=None):
    """Relative errors against ED and their sigma (this row's and the reference's statistical errors)."""
    T_rot = R * T_tr
    if T_rot_err is None:
        T_rot_err = T_rot * float(np.hypot(T_tr_err / T_tr, R_err / R))
    out = {}
    for k, v, e in (("T_tr", T_tr, T_tr_err), ("T_rot", T_rot, T_rot_err), ("R", R, R_err)):
        out[f"{k}_err_rel"] = v / ref[k] - 1.0
        out[f"{k}_err_rel_sigma"] = float(np.hypot(e / ref[k], ref[f"{k}_err"] * v / ref[k] ** 2))
    return out


for closure in ("constant", "paper", "coulomb"):
    ss = steady_state(driven_meanfield_params(scene), closure)
    rows.append(dict(engine=f"MF {closure}", T_tr=float(ss.T_tr_eq), R=float(ss.R), wall_per_time=0.0,
                     **err(float(ss.T_tr_eq), float(ss.R))))
sc = scene.replace(**{"protocol.duration": coll["duration"], "protocol.seed": 1})
t0 = time.perf_counter()
r = dsmc.run(sc, kick_sawtooth=0.02)
wall = time.perf_counter() - t0
s = measured_steady_state(r)
rows.append(dict(engine="DSMC (N = 11025)", T_tr=s["T_tr"], T_tr_stat=s["T_tr_err"], R=s["R"], R_stat=s["R_err"],
                 wall_per_time=(wall - r.info.get("compile_s", 0.0)) / (sc.protocol.equilibration_time + sc.protocol.duration),
                 load1=os.getloadavg()[0], **err(s["T_tr"], s["R"], s["T_tr_err"], s["R_err"], s["T_rot_err"])))
print(json.dumps(rows[-1]), flush=True)
# only the points made with this checkout's soft numerics (error_cost.json keeps older ones apart)
now = numerics_hashes()  # a change shown to keep results maps to the hash it reproduces
for p in dense["rows"]:
    if "failed" in p or not same_numerics(p.get("hashes"), now):
        continue
    label = (f"soft t_n = {p['t_n_multiple']:g} x default ({p['t_n'] / dense['tau']:.3g} mft), "
             f"{p['steps_per_contact']:g} steps" + (" (default)" if (p["t_n_multiple"], p["steps_per_contact"]) == (1.0, 20.0) else ""))
    rows.append(dict(engine=label, T_tr=p["T_tr"], T_tr_stat=p["T_tr_err"], R=p["R"], R_stat=p["R_err"],
                     T_tr_local=p.get("T_tr_local"), wall_per_time=p["s_per_time"], load1=p["load1"],
                     tangential_model=p.get("tangential_model"), hashes=p.get("hashes"),
                     **err(p["T_tr"], p["R"], p["T_tr_err"], p["R_err"], p["T_rot_err"])))
cur = ref["current"]
# the reference against itself: zero error, its own statistical error as the +- column
rows.append(dict(engine="ED (reference, N = 11025)", T_tr=ref["T_tr"], T_tr_stat=ref["T_tr_err"], R=ref["R"],
                 R_stat=ref["R_err"], wall_per_time=cur["s_per_time"], load1=cur["load1"],
                 **{k2: v for k in ("T_tr", "T_rot", "R") for k2, v in ((f"{k}_err_rel", 0.0),
                                                                         (f"{k}_err_rel_sigma", ref[f"{k}_err"] / ref[k]))}))
commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=HERE).stdout.strip()
out = dict(scene=scene.name, commit=commit, load1=os.getloadavg()[0], reference=ref["source"],
           ed_current=cur, soft_source="benchmarks/simulator/error_cost.json (dense)", rows=rows)
(HERE / "vs_engines.json").write_text(json.dumps(out, indent=1))


def pct(r, k):
    return f"{100 * r[k + '_err_rel']:+.1f} +- {100 * r[k + '_err_rel_sigma']:.1f}%"


lines = ["| engine | T_tr | R | T_tr err | T_rot err | R err | wall s per time unit | load |",
         "|---|---|---|---|---|---|---|---|"]
for r in rows:
    load = f"{r['load1']:.1f}" if "load1" in r else ""
    wall = "closed form" if r["wall_per_time"] == 0.0 else f"{r['wall_per_time']:.3g}"
    lines.append(f"| {r['engine']} | {r['T_tr']:.4f} | {r['R']:.4f} | {pct(r, 'T_tr')} | {pct(r, 'T_rot')} | "
                 f"{pct(r, 'R')} | {wall} | {load} |")
(HERE / "vs_engines.md").write_text("\n".join(lines) + "\n")
print("\n".join(lines))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), constrained_layout=True)
floor = 1e-3  # where the closed forms are drawn (they cost microseconds, no time stepping)
for ax, k in zip(axes, ("T_tr", "T_rot", "R")):
    for r in rows:
        kind = r["engine"].split()[0]
        x = r["wall_per_time"] or floor
        ax.errorbar([x], [100 * r[k + "_err_rel"]], yerr=[100 * r[k + "_err_rel_sigma"]], capsize=3,
                    marker={"MF": "s", "DSMC": "D", "soft": "o", "ED": "*"}[kind],
                    color={"MF": "C0", "DSMC": "C1", "soft": "C2", "ED": "C3"}[kind])
        m = re.match(r"soft t_n = (\S+) x default .*?, (\S+) steps", r["engine"])
        ax.annotate(f"t_n x{m[1]}, {m[2]} steps" if m else r["engine"].split(" (")[0],
                    (x, 100 * r[k + "_err_rel"]), fontsize=6, xytext=(3, 3), textcoords="offset points")
    ax.axhline(0, color="0.5", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel(f"wall s per unit of simulated time (closed forms drawn at {floor:g})")
    ax.set_ylabel(f"{k} error against ED [%]")
    ax.grid(alpha=0.3)
fig.suptitle("phi = 0.34, N = 11025, r_n = 0.95, r_t^m = 0.4, mu = 0.5: every engine against event-driven hard discs")
fig.savefig(HERE / "vs_engines.png", dpi=100)
