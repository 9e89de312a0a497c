"""Diagnostics of the impulse_ratio law near grazing (benchmarks/contact/README.md, issue 10).

Binary collisions at mu = inf, r_t^m = 0.4, r_n {0.5, 0.9}, 0-89 deg, no spin + 2 random spins,
budget as in contact.py, run through the tests' collider (tests/test_impulse_ratio.py). In the
impulse frame (n_J along int F_n n dt, where the soft collision is exactly an instantaneous one)
it prints |J| / ((1 + r_n) m_eff g . n_J) - 1 (the normal impulse against the rule's), lambda_eff /
lambda_rule - 1 (J_t / J_n against the rule's ratio on n_J), and g . n_apse / g . n_J - 1 (the
frames). Also the energy change of a smooth elastic pair (r_n = 1, r_t^m = -1) per collision.
Writes rt_frames.txt next to this file.

    PYTHONPATH=src python benchmarks/contact/rt_frames.py
"""

import io
import math
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parent.parent / "tests"))

import test_impulse_ratio as T  # noqa: E402
from roughgas import collision  # noqa: E402
from roughgas import integrator as ig  # noqa: E402
from roughgas.io import write_bytes_atomic  # noqa: E402


def _collide(col, cases, t_n=T.T_N, steps=T.STEPS):
    dt = t_n / steps
    pos, vel, spin, laws = [], [], [], []
    for gam, w1, w2, r_n, rtm, mu, phase in cases:
        g = T.G * np.array([math.cos(math.radians(gam)), math.sin(math.radians(gam))])
        x1 = np.array([4.0, 5.0])
        pos.append([x1, x1 + np.array([1.0, 0.0]) + g * (2.0 + phase) * dt])
        vel.append([0.5 * g, -0.5 * g])
        spin.append([w1, w2])
        laws.append(T._law(r_n, rtm, mu, t_n, "impulse_ratio"))
    law = jax.tree_util.tree_map(lambda *x: jnp.stack(x), *laws)
    b = len(cases)
    params = ig.Params(law, jnp.zeros(b), jnp.full(b, dt), jnp.full(b, dt))
    v, w, n_a, x, n_j = (np.asarray(z) for z in col(jnp.asarray(pos), jnp.asarray(vel), jnp.asarray(spin), params,
                                                     jnp.asarray(3 + int(1.8 * steps))))
    return np.asarray(vel), np.asarray(spin), v, w, n_a, n_j


def main():
    out = io.StringIO()
    col = T._collider(None)
    cases = T._cases(np.random.default_rng(3), np.array([0.0, 30, 60, 75, 80, 85, 89]), 3, (0.5, 0.9), (0.4,),
                     (math.inf,))
    vel, spin, v, w, n_a, n_j = _collide(col, cases)
    t_j = np.stack([-n_j[:, 1], n_j[:, 0]], -1)
    g0, g1 = vel[:, 0] - vel[:, 1], v[:, 0] - v[:, 1]
    m_eff = 0.5
    j_n = -np.sum((g1 - g0) * n_j, -1) * m_eff
    j_t = np.sum((g1 - g0) * t_j, -1) * m_eff
    g_nj = np.sum(g0 * n_j, -1)
    g_ctj = np.sum(g0 * t_j, -1) + 0.5 * spin.sum(-1)
    r_n = np.array([c[3] for c in cases])
    rule = collision.CollisionRule(r_n, 0.4, math.inf, T.Q)
    r_t = np.asarray(collision.tangential_restitution(rule, jnp.asarray(g_nj), jnp.asarray(g_ctj)))
    lam_rule = -2 * np.asarray(collision.tangential_coupling(jnp.asarray(r_t), T.Q)) * g_ctj / ((1 + r_n) * g_nj)
    print("gamma r_n spins | |J|/J*-1 | lambda/lambda_rule-1 | g.n_apse/g.n_J-1 | g_ct/g_n", file=out)
    for i, c in enumerate(cases):
        lam = (j_t[i] / j_n[i]) / lam_rule[i] - 1 if lam_rule[i] != 0 else float("nan")
        print(f"{c[0]:4.0f} {c[3]} ({c[1]:+.2f},{c[2]:+.2f}) | {j_n[i] / ((1 + r_n[i]) * m_eff * g_nj[i]) - 1:+.4f} | "
              f"{lam:+.4f} | {np.sum(g0[i] * n_a[i]) / g_nj[i] - 1:+.4f} | {g_ctj[i] / g_nj[i]:+.2f}", file=out)
    angles = np.array([0.0, 30, 60, 75, 80, 85, 87, 89])
    smooth = [(a, 0.0, 0.0, 1.0, -1.0, math.inf, ph) for a in angles for ph in (0.0, 0.3, 0.6, 0.9)]
    vel, _, v, _, _, _ = _collide(col, smooth)
    de = np.sum(v**2, axis=(1, 2)) / np.sum(vel**2, axis=(1, 2)) - 1
    gam = np.array([c[0] for c in smooth])
    print("smooth elastic pair (r_n = 1, r_t^m = -1): relative energy change per collision, 4 phases", file=out)
    for a in angles:
        print(f"{a:4.0f} " + " ".join(f"{x:+.2e}" for x in de[gam == a]), file=out)
    write_bytes_atomic(HERE / "rt_frames.txt", out.getvalue().encode())
    print(out.getvalue())


if __name__ == "__main__":
    main()
