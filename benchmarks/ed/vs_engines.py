"""Every engine against ED at phi = 0.34, N = 11025 (paper-fig2-rtm0.4): error of T_tr, T_rot, R and cost.

The reference is the ED run of collective.json (100 time units, steady state over the last half,
with its statistical error); DSMC from the same file. The MF closures' steady states are closed
forms (m xi0^2 (1 - 1/N) driving). Soft spheres (roughgas.simulate, the contact law in this
checkout) run here for ``--duration`` time units at the default contact (t_n = 0.02 mean free
times, 20 steps per contact) and at 10 steps per contact, and at twice the default t_n. Cost: wall
seconds per unit of simulated time, compile excluded (this shared host, load recorded).
Writes benchmarks/ed/vs_engines.json and vs_engines.md.

    PYTHONPATH=src python benchmarks/ed/vs_engines.py [--duration 40]
"""

import argparse
import json
import os
import subprocess
from pathlib import Path

from roughgas import simulate
from roughgas.output import driven_meanfield_params, measured_steady_state
from roughgas.meanfield import steady_state
from roughgas.scenes import load_scene

HERE = Path(__file__).resolve().parent
ap = argparse.ArgumentParser()
ap.add_argument("--duration", type=float, default=40.0)
args = ap.parse_args()
coll = json.loads((HERE / "collective.json").read_text())
ref = next(r for r in coll["ed"] if r["N"] == 11025)
ref_T_rot = ref["R"] * ref["T_tr"]
scene = load_scene("paper-fig2-rtm0.4")
rows = []


def err(T_tr, R):
    return dict(T_tr_err_rel=T_tr / ref["T_tr"] - 1.0, T_rot_err_rel=R * T_tr / ref_T_rot - 1.0, R_err_rel=R / ref["R"] - 1.0)


for closure in ("constant", "paper", "coulomb"):
    ss = steady_state(driven_meanfield_params(scene), closure)
    rows.append(dict(engine=f"MF {closure}", T_tr=float(ss.T_tr_eq), R=float(ss.R), wall_per_time=0.0,
                     **err(float(ss.T_tr_eq), float(ss.R))))
d = coll["dsmc"]
rows.append(dict(engine="DSMC (N = 11025)", T_tr=d["T_tr"], R=d["R"], wall_per_time=d["wall_s"] / (coll["duration"] + 5.0),
                 **err(d["T_tr"], d["R"])))
for label, over in (("soft default (t_n 0.02 mft, 20 steps)", {}),
                    ("soft 10 steps per contact", {"numerics.steps_per_contact": 10.0}),
                    ("soft t_n x 2", {"numerics.contact_time": 2 * simulate.default_contact_time(scene)})):
    sc = scene.replace(**{"protocol.duration": args.duration, **over})
    r = simulate.run(sc)
    s = measured_steady_state(r)
    wall = (r.info["wall_s"] - r.info["compile_s"]) / (args.duration + sc.protocol.equilibration_time)
    rows.append(dict(engine=label, T_tr=s["T_tr"], T_tr_stat=s["T_tr_err"], R=s["R"], R_stat=s["R_err"],
                     T_tr_local=s.get("T_tr_local"), wall_per_time=wall, **err(s["T_tr"], s["R"])))
    print(json.dumps(rows[-1]), flush=True)
rows.append(dict(engine="ED (reference, N = 11025)", T_tr=ref["T_tr"], T_tr_stat=ref["T_tr_err"], R=ref["R"],
                 R_stat=ref["R_err"], wall_per_time=ref["wall_s"] / (coll["duration"] + 5.0),
                 T_tr_err_rel=0.0, T_rot_err_rel=0.0, R_err_rel=0.0))
commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=HERE).stdout.strip()
out = dict(scene=scene.name, commit=commit, load1=os.getloadavg()[0], reference="collective.json ED N = 11025",
           rows=rows)
(HERE / "vs_engines.json").write_text(json.dumps(out, indent=1))
lines = ["| engine | T_tr | R | T_tr err | T_rot err | R err | wall s per time unit |", "|---|---|---|---|---|---|---|"]
for r in rows:
    lines.append(f"| {r['engine']} | {r['T_tr']:.4f} | {r['R']:.4f} | {100 * r['T_tr_err_rel']:+.1f}% | "
                 f"{100 * r['T_rot_err_rel']:+.1f}% | {100 * r['R_err_rel']:+.1f}% | {r['wall_per_time']:.3g} |")
(HERE / "vs_engines.md").write_text("\n".join(lines) + "\n")
print("\n".join(lines))
