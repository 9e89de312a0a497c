"""What the impulse_ratio law's binary collisions do to a gas's energies (issue 10 (a), (c)).

1. ``smooth_frames``: smooth collisions (mu = 0), r_n 0.5 / 0.9, 24 phases per angle, at several
   numerics: the normal restitution read three ways, the energy restitution at the touch normal
   sqrt(1 - dE / ((m_eff / 2) (g . n_touch)^2)) (frame-free: the kinetic energy lost against the
   hard-sphere collision of the same impact parameter), -g_n' / g_n in the pair's frame (incoming on
   the touch normal, outgoing on the separation normal: rt_grid.py's metric; for a smooth pair the
   same as the energy restitution), and on the apse normal and the summed normal impulse's direction.
2. ``gas_collisions``: the 12 scenes of the dilute grid, 4096 binary collisions each as a gas at
   T = 1 has them (impact parameter uniform, |g| from the collision-rate-weighted Maxwellian,
   Maxwellian spins at T_rot = R_DSMC of dilute_grid_N1000_t100.json; t_n = 0.01 = the dilute
   default 0.01 d sqrt(m / T)): the mean translational and rotational energy changes of the soft
   collisions against the rule's at the touch normal, as fractions of the rule's total loss, and the
   steady-state shift they imply for a homogeneous gas (molecular chaos, Maxwellian):
   T^(3/2) <dE_tot>(R) = const and <dE_rot>(R) = 0, linearised (d<dE>/dR from the rule, same samples).
Writes gas_energy.json next to this file.

    PYTHONPATH=src python benchmarks/contact/gas_energy.py
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent.parent / "tests"))

import test_impulse_ratio as T  # noqa: E402  (the tests' collider)
from roughgas import collision  # noqa: E402
from roughgas import integrator as ig  # noqa: E402
from roughgas.io import write_bytes_atomic  # noqa: E402
from roughgas.simulate import stack  # noqa: E402

Q = T.Q


def _collide(col, g, gam, w, ph, r_n, rtm, mu, t_n, steps):
    """Soft final velocities, spins, apse and impulse normals; inputs per collision (n_touch = x)."""
    dt = t_n / steps
    b = len(g)
    gv = g[:, None] * np.stack([np.cos(gam), np.sin(gam)], -1)
    x1 = np.tile([4.0, 5.0], (b, 1))
    pos = np.stack([x1, x1 + np.array([1.0, 0.0]) + gv * ((2.0 + ph) * dt)[:, None]], 1)
    vel = np.stack([0.5 * gv, -0.5 * gv], 1)
    params = ig.Params(stack([T._law(r_n, rtm, mu, t_n, "impulse_ratio")] * b), jnp.zeros(b), jnp.full(b, dt),
                       jnp.full(b, dt))
    v, s, n_a, x, n_j = (np.asarray(z) for z in col(jnp.asarray(pos), jnp.asarray(vel), jnp.asarray(w), params,
                                                     jnp.asarray(3 + int(1.8 * steps))))
    assert np.all(np.linalg.norm(x[:, 1] - x[:, 0], axis=-1) > 1.0)
    return vel, v, s, n_a, n_j, x


def _energies(v, w):
    return 0.5 * np.sum(v**2, axis=(-1, -2)), 0.5 * Q * 0.25 * np.sum(w**2, -1)


def smooth_frames(col):
    out = {}
    angles = [0.0, 30.0, 60.0, 75.0, 80.0, 85.0, 88.0]
    ph = (np.arange(24) + 0.5) / 24
    which = np.repeat(np.arange(len(angles)), len(ph))
    gam = np.radians(np.asarray(angles)[which])
    phase = np.tile(ph, len(angles))
    g = np.full(len(gam), T.G)
    for r_n in (0.5, 0.9):
        for f, steps in ((1, 20), (1, 80), (2, 20), (4, 80), (16, 80)):
            vel, v, s, n_a, n_j, x = _collide(col, g, gam, np.zeros((len(g), 2)), phase, r_n, -1.0, 0.0, T.T_N / f, steps)
            g0, g1 = vel[:, 0] - vel[:, 1], v[:, 0] - v[:, 1]
            loss = _energies(vel, np.zeros((len(g), 2)))[0] - _energies(v, s)[0]
            e_touch = np.sqrt(np.maximum(1.0 - loss / (0.25 * g0[:, 0] ** 2), 0.0))
            r_a = -np.sum(g1 * n_a, -1) / np.sum(g0 * n_a, -1)
            r_j = -np.sum(g1 * n_j, -1) / np.sum(g0 * n_j, -1)
            r_p = -np.sum(g1 * T._separation_normal(x, v), -1) / g0[:, 0]  # the pair's frame (touch n = x)
            key = f"r_n {r_n}, t_n/{f}, {steps} steps"
            out[key] = {f"{a:g}": {"energy_touch": float(np.mean(e_touch[k]) - r_n), "pair": float(np.mean(r_p[k]) - r_n), "apse": float(np.mean(r_a[k]) - r_n),
                                   "impulse": float(np.mean(r_j[k]) - r_n)}
                        for i, a in enumerate(angles) for k in [which == i]}
            print(key, {a: {q: round(x, 4) for q, x in d.items()} for a, d in out[key].items()}, flush=True)
    return out


def gas_collisions(col, n=4096):
    ref = json.loads((HERE / "dilute_grid_N1000_t100.json").read_text())["rows"]
    rng = np.random.default_rng(7)
    g = np.sqrt(2.0 * rng.chisquare(3, n))
    gam = np.arcsin(rng.uniform(0.0, 1.0, n))
    w1 = rng.normal(0.0, math.sqrt(1.0 / (Q * 0.25)), (n, 2))
    ph = rng.uniform(0.0, 1.0, n)
    rows = []
    for r in ref:
        mu, r_n, rtm, R = r["mu"], r["r_n"], r["r_t_max"], r["R_dsmc"]
        row = {"mu": mu, "r_n": r_n, "r_t_max": rtm, "R": R}

        def rule(spin_scale):
            w = w1 * spin_scale
            rv1, rv2, rw1, rw2, _ = (np.asarray(z) for z in collision.collide(
                collision.CollisionRule(r_n, rtm, mu, Q), jnp.asarray(0.5 * g[:, None] * np.stack([np.cos(gam), np.sin(gam)], -1)),
                jnp.asarray(-0.5 * g[:, None] * np.stack([np.cos(gam), np.sin(gam)], -1)), jnp.asarray(w[:, 0]),
                jnp.asarray(w[:, 1]), jnp.asarray(np.tile([1.0, 0.0], (n, 1)))))
            gv = g[:, None] * np.stack([np.cos(gam), np.sin(gam)], -1)
            e0 = _energies(np.stack([0.5 * gv, -0.5 * gv], 1), w)
            e1 = _energies(np.stack([rv1, rv2], 1), np.stack([rw1, rw2], -1))
            return np.mean(e1[0] - e0[0]), np.mean(e1[1] - e0[1])

        eps = 0.05
        rp, rm = rule(math.sqrt(R * (1 + eps))), rule(math.sqrt(R * (1 - eps)))
        drot_dR, dtot_dR = (rp[1] - rm[1]) / (2 * eps * R), (sum(rp) - sum(rm)) / (2 * eps * R)
        ht, hr = rule(math.sqrt(R))
        for f, steps in ((1, 20), (1, 80), (4, 80)):
            vel, v, s, _, _, _ = _collide(col, g, gam, w1 * math.sqrt(R), ph, r_n, rtm, mu, T.T_N / f, steps)
            e0, e1 = _energies(vel, w1 * math.sqrt(R)), _energies(v, s)
            st, sr = np.mean(e1[0] - e0[0]), np.mean(e1[1] - e0[1])
            tot = abs(ht + hr)
            d_r = sr - hr
            dR = -d_r / drot_dR
            dT = (2.0 / 3.0) * ((st + sr - ht - hr) + dtot_dR * dR) / tot  # loses less: hotter
            row[f"t_n/{f}, {steps} steps"] = {"translational": float((st - ht) / tot), "rotational": float(d_r / tot),
                                              "predicted_T_tr": float(dT), "predicted_R": float(dR / R)}
        rows.append(row)
        print(mu, r_n, rtm, {k: {q: round(x, 4) for q, x in v.items()} for k, v in row.items() if "steps" in k}, flush=True)
    return rows


def main():
    col = T._collider(None)
    load0, t0 = os.getloadavg()[0], time.time()
    out = {"smooth_frames": smooth_frames(col), "gas_collisions": gas_collisions(col)}
    commit = subprocess.run(["git", "-C", str(HERE), "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True).stdout.strip()
    out.update(commit=commit, load_start=load0, load_end=os.getloadavg()[0], wall_s=time.time() - t0,
               note="energy changes: soft minus rule, as fractions of the rule's mean total loss (positive: the soft "
                    "collisions lose less); predicted_*: the implied relative shift of the steady T_tr and R")
    write_bytes_atomic(HERE / "gas_energy.json", (json.dumps(out, indent=1) + "\n").encode())


if __name__ == "__main__":
    main()
