"""Host-loop overhead of the engine contract (issue 11): DSMC run_batch before and after it.

The code at revision REV (default a44ed35, before ``roughgas.engines``) is exported with
``git archive`` into a temporary directory; the old and the current package then alternate,
ROUNDS times, each in a fresh process: one compiling run, then one timed run (N = 11025,
paper-fig2-rtm0.4, 10 time units, no equilibration, both methods). Same seeds, so the
collision counts must be equal (the trajectories are bitwise the same, see bitwise.py);
the wall times compare the host loops. Writes results/contract_overhead.json.

    python benchmarks/engines/contract_overhead.py [REV] [ROUNDS]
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
import json, os, time
from roughgas import dsmc
from roughgas.scenes import load_scene
out = {}
for method in ("sequential", "ntc"):
    scenes = [load_scene("paper-fig2-rtm0.4").replace(**{"particles.N": 11025, "protocol.duration": 10.0,
              "protocol.equilibration_time": 0.0, "protocol.seed": 0})]
    dsmc.run_batch(scenes, method=method)  # compile
    t0 = time.perf_counter()
    r = dsmc.run_batch(scenes, method=method)
    out[method] = {"wall_s": time.perf_counter() - t0, "collisions": int(r[0].collisions[-1]),
                   "load": os.getloadavg()[0]}
print(json.dumps(out))
'''


def main(rev="a44ed35", rounds=3):
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "-C", str(REPO), "archive", rev, "src"], capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
        srcs = {f"before ({rev})": str(Path(tmp) / "src"), "after (current)": str(REPO / "src")}
        runs = {k: [] for k in srcs}
        for _ in range(int(rounds)):
            for label, src in srcs.items():
                env = dict(os.environ, PYTHONPATH=src)
                res = subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True, check=True)
                runs[label].append(json.loads(res.stdout.strip().splitlines()[-1]))
    commit = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    summary = {}
    for label, rs in runs.items():
        for m in ("sequential", "ntc"):
            walls = sorted(r[m]["wall_s"] for r in rs)
            summary[f"{label} {m}"] = {"median_wall_s": walls[len(walls) // 2], "walls": walls,
                                       "collisions": sorted({r[m]["collisions"] for r in rs}),
                                       "load": [r[m]["load"] for r in rs]}
    out = {"reference": rev, "commit": commit, "rounds": int(rounds), "summary": summary}
    (HERE / "results" / "contract_overhead.json").write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main(*sys.argv[1:])
