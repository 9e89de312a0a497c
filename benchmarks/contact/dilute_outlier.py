"""Soft (3 seeds) vs ED (16 seeds) vs DSMC (8 seeds): the dilute grid's outlier scene (mu = 0.1, r_n = 0.9,
r_t^m = 0) and a mu = inf scene (r_n = 0.9, r_t^m = 0.4), on the grid's protocol and size
(tests/test_impulse_ratio_physics.py, N = 1000, 100 time units; soft seeds 300 + 10 k + j, DSMC
1000 (k + 1) + j, ED 7000 (k + 1) + j). Writes dilute_outlier.json next to this file (benchmarks/contact/README.md,
issue 10 (c)).

    PYTHONPATH=src python benchmarks/contact/dilute_outlier.py     (~10 minutes on the loaded 2-core host)
"""
import json, math, os, sys, time
import numpy as np
from pathlib import Path
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent / "tests"))
import test_impulse_ratio_physics as P
from roughgas import ed, dsmc, simulate as sim
SOFT_SEEDS, ED_SEEDS, DSMC_SEEDS = 3, 16, 8
# the grid's protocol: spins start at the 12-scene mean MF R, t_skip from the grid's largest t_c
P.GRID = [(mu, r_n, rtm) for mu in (0.1, 0.5, 1.0) for r_n in (0.9, 0.95) for rtm in (0.0, 0.4)]
P.N, P.DURATION = 1000, 100.0
grid_scenes, t_skip = P._scenes()
base = grid_scenes[0]
from roughgas.meanfield import steady_state
def scene(mu, r_n, rtm):
    s = base.replace(**{"collision.friction": mu, "collision.normal_restitution": r_n, "collision.max_tangential_restitution": rtm,
                        "driving.xi0": 1.0})
    t_eq = float(steady_state(s.meanfield_params, "coulomb").T_tr_eq)
    return s.replace(**{"driving.xi0": (P.T_0 / t_eq) ** 0.75})
targets = [(0.1, 0.9, 0.0), (math.inf, 0.9, 0.4)]
sc = [scene(*t) for t in targets]
out = {"t_skip": t_skip, "rows": []}
l0 = os.getloadavg()[0]; t0 = time.time()
soft = sim.run_batch([s.replace(**{"protocol.seed": 300 + 10 * k + j}) for k, s in enumerate(sc) for j in range(SOFT_SEEDS)])
ws = time.time() - t0
hard = dsmc.run_batch([s.replace(**{"protocol.seed": 1000 * (k + 1) + j}) for k, s in enumerate(sc) for j in range(DSMC_SEEDS)], kick_sawtooth=P.KICK_SAWTOOTH)
edr = ed.run_batch([s.replace(**{"protocol.seed": 7000 * (k + 1) + j}) for k, s in enumerate(sc) for j in range(ED_SEEDS)])
for k, t in enumerate(targets):
    row = {"scene": t}
    for name, runs, n in (("soft", soft, SOFT_SEEDS), ("dsmc", hard, DSMC_SEEDS), ("ed", edr, ED_SEEDS)):
        m = np.array([P._window_means(r, t_skip) for r in runs[k * n:(k + 1) * n]])
        row[name] = {"per_seed": m.tolist(), "mean": m.mean(0).tolist(), "sem": (m.std(0, ddof=1) / math.sqrt(n)).tolist()}
    out["rows"].append(row)
    print(json.dumps(row), flush=True)
out.update(load_start=l0, load_end=os.getloadavg()[0], soft_wall_s=ws, soft_seeds="300 + 10 k + j")
import subprocess
out["commit"] = subprocess.run(["git", "-C", str(HERE), "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
(HERE / "dilute_outlier.json").write_text(json.dumps(out, indent=1) + "\n")
