"""The issue-10 dilute grid with the event-driven engine: the hard-disc gas at phi = 0.05 itself.

DSMC solves the homogeneous Enskog-Boltzmann equation; the soft spheres and ED simulate a real gas at
phi = 0.05 (velocity correlations, density fluctuations). This runs ``roughgas.ed`` (the rule
exactly) on the protocol of tests/test_impulse_ratio_physics.py at the size of
``dilute_grid_N1000_t100.json`` (N = 1000, 100 time units, the same 12 scenes, xi0 and start), 8 seeds
per scene (5000 (k + 1) + j), and compares the window means with that file's DSMC means and soft
runs. Also listed: the soft engine's kick saw-tooth h = m xi0^2 dt_dr / T_tr (samples are taken right
after a kick, so the soft T_tr is sampled ~h/2 high). Writes dilute_grid_ed.json next to this file.

    PYTHONPATH=src python benchmarks/contact/dilute_grid_ed.py
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent / "tests"))

import test_impulse_ratio_physics as P  # noqa: E402  (the test's protocol: one definition)
from roughgas import ed  # noqa: E402
from roughgas import simulate as sim  # noqa: E402
from roughgas.io import write_bytes_atomic  # noqa: E402

SEEDS = 8


def _weighted(x, e):
    w = 1.0 / np.asarray(e) ** 2
    return float(np.sum(w * np.asarray(x)) / np.sum(w)), float(1.0 / math.sqrt(np.sum(w)))


def main():
    P.GRID = [(mu, r_n, rtm) for mu in (0.1, 0.5, 1.0) for r_n in (0.9, 0.95) for rtm in (0.0, 0.4)]
    P.N, P.DURATION = 1000, 100.0
    scenes, t_skip = P._scenes()
    ref = json.loads((HERE / "dilute_grid_N1000_t100.json").read_text())
    plan = sim.prepare(scenes)
    dt_dr = plan.kick_interval * plan.dt
    load0, wall0 = os.getloadavg()[0], time.time()
    reps = [s.replace(**{"protocol.seed": 5000 * (k + 1) + j}) for k, s in enumerate(scenes) for j in range(SEEDS)]
    res = ed.run_batch(reps)
    wall = time.time() - wall0
    rows = []
    for k, (s, r) in enumerate(zip(scenes, ref["rows"])):
        c = s.collision
        assert (c.friction, c.normal_restitution, c.max_tangential_restitution) == (r["mu"], r["r_n"], r["r_t_max"])
        m = np.array([P._window_means(x, t_skip) for x in res[k * SEEDS:(k + 1) * SEEDS]])
        (t_ed, r_ed), (st, sr) = m.mean(axis=0), m.std(axis=0, ddof=1) / math.sqrt(SEEDS)
        # the soft run's error: one run of this N and window (the DSMC seeds' spread, as in dilute_grid.py)
        es_t = r["T_tr_dev_err"] / math.sqrt(1 + 1 / ref["dsmc_seeds"])
        es_r = r["R_dev_err"] / math.sqrt(1 + 1 / ref["dsmc_seeds"])
        rows.append({"mu": r["mu"], "r_n": r["r_n"], "r_t_max": r["r_t_max"], "T_tr_ed": t_ed, "T_tr_ed_err": st,
                     "R_ed": r_ed, "R_ed_err": sr, "ed_per_seed": m.tolist(),
                     "ed_over_dsmc_T_tr": t_ed / r["T_tr_dsmc"] - 1, "ed_over_dsmc_R": r_ed / r["R_dsmc"] - 1,
                     "ed_over_dsmc_T_tr_err": math.hypot(st / t_ed, es_t / math.sqrt(ref["dsmc_seeds"])),
                     "ed_over_dsmc_R_err": math.hypot(sr / r_ed, es_r / math.sqrt(ref["dsmc_seeds"])),
                     "soft_over_ed_T_tr": r["T_tr_soft"] / t_ed - 1, "soft_over_ed_R": r["R_soft"] / r_ed - 1,
                     "soft_over_ed_T_tr_err": math.hypot(st / t_ed, es_t), "soft_over_ed_R_err": math.hypot(sr / r_ed, es_r),
                     "soft_kick_sawtooth": s.driving.xi0**2 * dt_dr / r["T_tr_soft"]})
        print("mu %.3g r_n %.3g r_t^m %.3g | ED/DSMC T_tr %+.4f R %+.4f | soft/ED T_tr %+.4f R %+.4f | tooth %.4f" % (
            r["mu"], r["r_n"], r["r_t_max"], rows[-1]["ed_over_dsmc_T_tr"], rows[-1]["ed_over_dsmc_R"],
            rows[-1]["soft_over_ed_T_tr"], rows[-1]["soft_over_ed_R"], rows[-1]["soft_kick_sawtooth"]), flush=True)
    means = {key: _weighted([x[key] for x in rows], [x[key + "_err"] for x in rows])
             for key in ("ed_over_dsmc_T_tr", "ed_over_dsmc_R", "soft_over_ed_T_tr", "soft_over_ed_R")}
    commit = subprocess.run(["git", "-C", str(HERE), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    out = {"N": P.N, "duration": P.DURATION, "t_skip": t_skip, "ed_seeds": SEEDS, "seeds": "5000 (k + 1) + j",
           "soft_and_dsmc_from": "dilute_grid_N1000_t100.json", "soft_commit": ref["commit"], "commit": commit,
           "grid_means_inverse_variance": means, "mean_soft_kick_sawtooth": float(np.mean([x["soft_kick_sawtooth"] for x in rows])),
           "ed_wall_s": wall, "load_start": load0, "load_end": os.getloadavg()[0], "rows": rows}
    write_bytes_atomic(HERE / "dilute_grid_ed.json", (json.dumps(out, indent=1) + "\n").encode())
    print(json.dumps({k: v for k, v in out.items() if k != "rows"}))


if __name__ == "__main__":
    main()
