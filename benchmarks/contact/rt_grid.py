"""Both tangential laws against the hard-sphere rule on a grid of binary collisions.

Run:  .venv/bin/python benchmarks/contact/rt_grid.py   (a few minutes; writes rt_grid.json,
rt_grid.csv and rt_grid.png next to this file).

Grid: 18 impact angles 0-85 deg x (no spin + 2 random spin pairs, a w ~ N(0, 1) |g|) x
r_n {0.5, 0.9} x r_t^m {-0.5, 0.4, 0.9} x mu {0.1, 0.5, inf}, q = 2/5, |g| = 2, random
collision phase; seed 3. Numerics: default (|g| t_n / d = 0.02: the default contact time
0.01 d sqrt(m / T) at T = 1, 20 steps per contact) and t_n / 4 with 80 steps. The rule
(``roughgas.collision.collide``) is applied in the apse frame (normal at the largest overlap)
to the incoming velocities. Error: |g_ct'(soft) - g_ct'(rule)| / max(|g_ct|, |g_n|), i.e.
the error of r_t where the slip is at least the normal speed (the same collider as
tests/test_impulse_ratio.py).
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent.parent / "tests"))

import test_impulse_ratio as T  # noqa: E402  (the tests' collider: one definition)
from roughgas.io import save_figure_atomic, write_bytes_atomic, write_csv_atomic  # noqa: E402


def main():
    col = T._collider(None)
    cases = T._cases(np.random.default_rng(3), T.ANGLES, 3, (0.5, 0.9), (-0.5, 0.4, 0.9), (0.1, 0.5, math.inf))
    gam = np.array([c[0] for c in cases])
    mu = np.array([c[5] for c in cases])
    result = {"cases": len(cases), "angles_deg": [float(a) for a in T.ANGLES], "runs": {}}
    cols = {"gamma_deg": T.ANGLES}
    for model in ("impulse_ratio", "cundall_strack"):
        for label, t_n, steps in (("default", T.T_N, T.STEPS), ("t_n/4", T.T_N / 4, 4 * T.STEPS)):
            out = T._run(col, cases, t_n=t_n, steps=steps, model=model)
            err = T._slip_error(out)
            per_angle = [float(np.max(err[gam == a])) for a in T.ANGLES]
            key = f"{model} {label}"
            result["runs"][key] = {
                "g_t_n_over_d": T.G * t_n, "steps_per_contact": steps,
                "max_error": float(np.max(err)),
                "max_error_up_to_80deg": float(np.max(err[gam <= 80.0])),
                "max_error_up_to_30deg": float(np.max(err[gam <= 30.0])),
                "max_error_by_mu": {str(m): float(np.max(err[mu == m])) for m in (0.1, 0.5, math.inf)},
                "max_error_by_angle": per_angle,
                "max_normal_restitution_error": float(np.max(np.abs(out["g_n_soft"] / out["g_n"]
                                                                    + np.array([c[3] for c in cases])))),
            }
            cols[f"{model}_{label.replace('/', '_')}"] = np.array(per_angle)
            print(key, {k: v for k, v in result["runs"][key].items() if k != "max_error_by_angle"})
    write_bytes_atomic(HERE / "rt_grid.json", (json.dumps(result, indent=1) + "\n").encode())
    write_csv_atomic(HERE / "rt_grid.csv", cols)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for key, mk in (("impulse_ratio default", "o-"), ("impulse_ratio t_n/4", "x-"),
                    ("cundall_strack default", "s--"), ("cundall_strack t_n/4", "d--")):
        ax.semilogy(T.ANGLES, result["runs"][key]["max_error_by_angle"], mk, ms=4, label=key)
    ax.axhline(0.01, color="k", lw=0.8)
    ax.set_xlabel("impact angle gamma [deg]")
    ax.set_ylabel("max |g_ct' - rule| / max(|g_ct|, |g_n|)")
    ax.set_title(f"{len(cases)} binary collisions: spins, mu, r_n, r_t^m grid")
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure_atomic(fig, HERE / "rt_grid.png", dpi=120)


if __name__ == "__main__":
    main()
