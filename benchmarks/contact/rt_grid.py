"""Both tangential laws against the hard-sphere rule on a grid of binary collisions.

Run:  .venv/bin/python benchmarks/contact/rt_grid.py   (a few minutes; writes rt_grid.json,
rt_grid.csv and rt_grid.png next to this file).

Grid: 18 impact angles 0-85 deg x (no spin + 2 random spin pairs, a w ~ N(0, 1) |g|) x
r_n {0.5, 0.9} x r_t^m {-0.5, 0.4, 0.9} x mu {0.1, 0.5, inf}, q = 2/5, |g| = 2, random
collision phase; seed 3. Numerics: default (|g| t_n / d = 0.02: the default contact time
0.01 d sqrt(m / T) at T = 1, 20 steps per contact) and t_n / 4 with 80 steps. The rule
(``roughgas.collision.collide``) is applied at the touch normal to the incoming velocities (the
hard-sphere collision of the same impact parameter) and compared in the pair's frame: the soft
outgoing velocities on the normal at which the pair separated (``tests/test_impulse_ratio._run``;
a soft contact orbits by ~ g_t t_n / d while it lasts). ``apse_frame`` and ``impulse_frame``
repeat every number with incoming and outgoing on one normal: the one at the largest overlap, and
the direction of the summed normal impulse int F_n n dt. Error: |g_ct'(soft) - g_ct'(rule)| /
max(|g_ct|, |g_n|), i.e. the error of r_t where the slip is at least the normal speed (the
tests' collider). Also per run: the largest |r_n' - r_n| = |g_n' / g_n + r_n|, per angle. In the
pair's frame -g_n' / g_n is the ratio of d|r|/dt at separation and at touch (no choice of normal);
for a smooth pair it is the energy restitution (gas_energy.py, ``smooth_frames``).

``convergence``: the impulse_ratio law at other numerics (t_n / f, steps per contact), which
separates the time step's error (more steps at the same t_n) from the contact time's (smaller
t_n at the same steps). ``grazing_86deg`` ... ``grazing_89deg``: the same 972 cases at 86-89 deg,
at the default numerics and at t_n / 2, t_n / 4 (20 and 80 steps), t_n / 16.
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

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent.parent / "tests"))

import test_impulse_ratio as T  # noqa: E402  (the tests' collider: one definition)
from roughgas.io import save_figure_atomic, write_bytes_atomic, write_csv_atomic  # noqa: E402


def _summary_frames(col, cases, t_n, steps, model="impulse_ratio"):
    """``_summary`` in the pair's frame (the tests' metric), plus the same numbers in the apse and the
    impulse frames."""
    r = _summary(T._run(col, cases, t_n=t_n, steps=steps, model=model), cases, t_n, steps)
    for frame in ("apse", "impulse"):
        r[f"{frame}_frame"] = _summary(T._run(col, cases, t_n=t_n, steps=steps, model=model, frame=frame), cases, t_n,
                                       steps)
    return r


def _summary(out, cases, t_n, steps):
    err = T._slip_error(out)
    gam = np.array([c[0] for c in cases])
    mu = np.array([c[5] for c in cases])
    rn_err = np.abs(out["g_n_soft"] / out["g_n"] + np.array([c[3] for c in cases]))
    angles = sorted(set(gam.tolist()))
    up_to = {f"max_error_up_to_{a}deg": float(np.max(err[gam <= a])) for a in (80, 30) if np.any(gam <= a)}
    return {
        "g_t_n_over_d": T.G * t_n, "steps_per_contact": steps,
        "max_error": float(np.max(err)), **up_to,
        "max_error_by_mu": {str(m): float(np.max(err[mu == m])) for m in (0.1, 0.5, math.inf)},
        "max_error_by_angle": [float(np.max(err[gam == a])) for a in angles],
        "max_normal_restitution_error": float(np.max(rn_err)),
        **({"max_normal_restitution_error_up_to_80deg": float(np.max(rn_err[gam <= 80.0]))} if np.any(gam <= 80) else {}),
        "max_normal_restitution_error_by_angle": [float(np.max(rn_err[gam == a])) for a in angles],
    }


#: impulse_ratio at other numerics: which part of the error is the time step's (steps per contact
#: at fixed t_n) and which the contact time's (t_n at fixed steps per contact)
CONVERGENCE = ((1, 40), (1, 80), (2, 20), (3, 20), (3, 40), (4, 20), (8, 20), (16, 20))
#: beyond the grid's 85 deg: the same cases at these angles and numerics (t_n / f, steps per contact)
GRAZING_ANGLES = (86.0, 87.0, 88.0, 89.0)
GRAZING_NUMERICS = (("default", 1, 20), ("t_n/2", 2, 20), ("t_n/4", 4, 20), ("t_n/4, 80 steps", 4, 80),
                    ("t_n/16", 16, 20))


def main():
    load0, t0 = os.getloadavg()[0], time.time()
    col = T._collider(None)
    cases = T._cases(np.random.default_rng(3), T.ANGLES, 3, (0.5, 0.9), (-0.5, 0.4, 0.9), (0.1, 0.5, math.inf))
    result = {"cases": len(cases), "angles_deg": [float(a) for a in T.ANGLES], "runs": {}, "convergence": {}}
    cols = {"gamma_deg": T.ANGLES}
    for model in ("impulse_ratio", "cundall_strack"):
        for label, t_n, steps in (("default", T.T_N, T.STEPS), ("t_n/4", T.T_N / 4, 4 * T.STEPS)):
            key = f"{model} {label}"
            result["runs"][key] = _summary_frames(col, cases, t_n, steps, model)
            cols[f"{model}_{label.replace('/', '_')}"] = np.array(result["runs"][key]["max_error_by_angle"])
            print(key, {k: v for k, v in result["runs"][key].items() if "by_angle" not in k and "frame" not in k})
    for f, steps in CONVERGENCE:
        key = f"impulse_ratio t_n/{f} {steps} steps"
        result["convergence"][key] = _summary_frames(col, cases, T.T_N / f, steps)
        print(key, {k: v for k, v in result["convergence"][key].items() if "by_angle" not in k and "frame" not in k})
    # the same 972 cases (spins, mu, r_n, r_t^m, phases) at 86-89 deg: same shapes, no recompilation
    for angle in GRAZING_ANGLES:
        grazing = [(angle,) + c[1:] for c in cases]
        result[f"grazing_{angle:.0f}deg"] = {}
        for label, f, steps in GRAZING_NUMERICS:
            key = f"impulse_ratio {label}"
            r = _summary_frames(col, grazing, T.T_N / f, steps)
            for frame in ("apse_frame", "impulse_frame"):
                r[frame] = {k: v for k, v in r[frame].items() if "by_angle" not in k}
            result[f"grazing_{angle:.0f}deg"][key] = {k: v for k, v in r.items() if "by_angle" not in k}
            print(f"{angle:.0f} deg", key, result[f"grazing_{angle:.0f}deg"][key])
    result["commit"] = subprocess.run(["git", "-C", str(HERE), "rev-parse", "--short", "HEAD"], capture_output=True,
                                      text=True).stdout.strip()
    result["load_start"], result["load_end"], result["wall_s"] = load0, os.getloadavg()[0], time.time() - t0
    write_bytes_atomic(HERE / "rt_grid.json", (json.dumps(result, indent=1) + "\n").encode())
    write_csv_atomic(HERE / "rt_grid.csv", cols)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for key, mk in (("impulse_ratio default", "o-"), ("impulse_ratio t_n/4", "x-"),
                    ("cundall_strack default", "s--"), ("cundall_strack t_n/4", "d--")):
        ax.semilogy(T.ANGLES, result["runs"][key]["max_error_by_angle"], mk, ms=4, label=key)
    for key, mk in (("impulse_ratio t_n/1 40 steps", ":"), ("impulse_ratio t_n/2 20 steps", "-.")):
        ax.semilogy(T.ANGLES, result["convergence"][key]["max_error_by_angle"], mk, lw=1, label=key)
    ax.axhline(0.01, color="k", lw=0.8)
    ax.set_xlabel("impact angle gamma [deg]")
    ax.set_ylabel("max |g_ct' - rule| / max(|g_ct|, |g_n|)")
    ax.set_title(f"{len(cases)} binary collisions: spins, mu, r_n, r_t^m grid")
    ax.legend(fontsize=7)
    fig.tight_layout()
    save_figure_atomic(fig, HERE / "rt_grid.png", dpi=120)


if __name__ == "__main__":
    main()
