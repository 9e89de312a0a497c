"""Cost of the soft-sphere engine per unit of simulated time: before the engine contract and the
impulse_ratio law (revision REV, default a44ed35) against the current code with either law.

N = 11025, phi = 0.34, paper-fig2-rtm0.4 (mu = 0.5), windowed stepping, default numerics, from the
lattice without equilibration, DURATION time units. Each round starts one fresh process per code
version; a process compiles once (a first short run) and then times its runs. At the commit of
law_cost.json (27e1b1a) the tangential model was a traced field of the contact law, so both laws
ran through one compiled program, alternating in the same process: their ratio is the reliable
number. Since b5f763e each law compiles alone (``ContactLaw.compiled_model``): a re-run times two
programs, each without the other law's cost. The current
cundall_strack run against the old code gives the host-loop and law-dispatch overhead (the old
code's only law was the spring). Writes law_cost.json beside this script.

    python benchmarks/simulator/law_cost.py [REV] [ROUNDS] [DURATION]
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent

CHILD = r'''
import json, os, sys, time
from roughgas import simulate
from roughgas.scenes import load_scene
duration, models = float(sys.argv[1]), sys.argv[2:]
base = {"particles.N": 11025, "protocol.equilibration_time": 0.0, "protocol.seed": 0}
def scene(model, dur):
    over = dict(base, **{"protocol.duration": dur, "protocol.sample_interval": dur / 4})
    if model != "only":
        over["collision.tangential_model"] = model
    return load_scene("paper-fig2-rtm0.4").replace(**over)
for m in models:
    simulate.run(scene(m, duration))  # compile (and warm) at the timed shapes
out = {}
for m in models:
    t0 = time.perf_counter()
    r = simulate.run(scene(m, duration))
    out[m] = {"wall_s": time.perf_counter() - t0, "collisions": int(r.collisions[-1]), "load": os.getloadavg()[0],
              "T_tr_end": float(r.T_tr[-1])}
print(json.dumps(out))
'''


def main(rev="a44ed35", rounds=2, duration=2.0):
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "-C", str(REPO), "archive", rev, "src"], capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        variants = {f"before ({rev}), spring": (str(Path(tmp) / "src"), ["only"]),
                    "current": (str(REPO / "src"), ["cundall_strack", "impulse_ratio"])}
        runs = []
        for _ in range(int(rounds)):
            row = {}
            for label, (src, models) in variants.items():
                env = dict(os.environ, PYTHONPATH=src)
                res = subprocess.run([sys.executable, "-c", CHILD, str(duration), *models], env=env,
                                     capture_output=True, text=True, check=True)
                for m, v in json.loads(res.stdout.strip().splitlines()[-1]).items():
                    row[label if m == "only" else f"{label}, {m}"] = v
            runs.append(row)
    commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    summary = {}
    for label in runs[0]:
        walls = sorted(r[label]["wall_s"] / float(duration) for r in runs)
        summary[label] = {"median_wall_s_per_time_unit": walls[len(walls) // 2], "wall_s_per_time_unit": walls,
                          "collisions": [r[label]["collisions"] for r in runs], "load": [r[label]["load"] for r in runs]}
    ratios = {"impulse_ratio / cundall_strack (same process)": sorted(
                  r["current, impulse_ratio"]["wall_s"] / r["current, cundall_strack"]["wall_s"] for r in runs),
              "current cundall_strack / before (fresh processes)": sorted(
                  r["current, cundall_strack"]["wall_s"] / r[f"before ({rev}), spring"]["wall_s"] for r in runs)}
    out = {"reference": rev, "commit": commit, "rounds": int(rounds), "duration": float(duration),
           "summary": summary, "ratios": ratios}
    (HERE / "law_cost.json").write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main(*sys.argv[1:])
