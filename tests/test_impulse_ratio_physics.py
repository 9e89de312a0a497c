"""Dilute driven steady states of the soft-sphere gas with the impulse_ratio law against the
project's DSMC (``roughgas.dsmc``: the exact hard-sphere rule, an independent method) at finite
friction, phi = 0.05 (molecular chaos holds, so DSMC is the truth for the hard-sphere gas).

Grid (ROUGHGAS_FULL=1): mu in {0.1, 0.5, 1} x r_n in {0.9, 0.95} x r_t^m in {0, 0.4}, N = 1000,
20 relaxation times t_c, only with ROUGHGAS_FULL=1. Not run in CI: one soft run of 1 t_c at N = 500 took 214 s (155 s of
it compiling) on the shared 2-core machine at load 9, so even a two-scene subset over 8 t_c
exceeds the suite's budget.
Tolerances: T_tr within 1% and R within 2% of DSMC (the issue's bounds), plus 3 combined
standard errors of the two block means (block errors underestimate the correlated noise,
correlation time ~ t_c, by up to ~sqrt(2), covered by the 3 sigma).
"""

import math

import numpy as np
import pytest

from conftest import FULL
from roughgas import dsmc
from roughgas import simulate as sim
from roughgas.meanfield import steady_state
from roughgas.scenes import load_scene

GRID = [(mu, r_n, rtm) for mu in (0.1, 0.5, 1.0) for r_n in (0.9, 0.95) for rtm in (0.0, 0.4)]
N, N_TC = 1000, 20


def _scenes():
    base = load_scene("dilute").replace(**{"particles.N": N})
    scenes, t_cs = [], []
    for k, (mu, r_n, rtm) in enumerate(GRID):
        s = base.replace(**{"collision.friction": mu, "collision.normal_restitution": r_n,
                            "collision.max_tangential_restitution": rtm})
        ss = steady_state(s.meanfield_params, "coulomb")
        t_cs.append(float(ss.t_c))
        scenes.append((s, float(ss.T_tr_eq), float(ss.R)))
    t_c = max(t_cs)
    out = []
    for k, (s, t_eq, r) in enumerate(scenes):
        out.append(s.replace(**{
            "protocol.initial_temperature": t_eq, "protocol.initial_spin_temperature": r * t_eq,
            "protocol.equilibration_time": 0.5 * t_c, "protocol.duration": N_TC * t_c,
            "protocol.sample_interval": t_c / 20, "protocol.seed": 100 + k, "numerics.chunk_time": 2 * t_c,
        }))
    return out, t_c


def _block_mean_err(x, blocks=8):
    b = np.array_split(np.asarray(x), blocks)
    m = np.array([np.mean(v) for v in b])
    return float(np.mean(m)), float(np.std(m, ddof=1) / math.sqrt(blocks))


@pytest.fixture(scope="module")
def runs():
    scenes, t_c = _scenes()
    soft = sim.run_batch(scenes)  # one compilation for every scene (vmap)
    hard = dsmc.run_batch(scenes)
    return scenes, soft, hard, t_c


@pytest.mark.physics
@pytest.mark.skipif(not FULL, reason="ROUGHGAS_FULL=1 only: too slow for CI (module docstring)")
def test_finite_friction_steady_states_match_dsmc(runs):
    scenes, soft, hard, t_c = runs
    for s, a, b in zip(scenes, soft, hard):
        keep_a, keep_b = a.t >= t_c, b.t >= t_c
        ta, ea = _block_mean_err(a.T_tr[keep_a])
        tb, eb = _block_mean_err(b.T_tr[keep_b])
        ra, fa = _block_mean_err((a.T_rot / a.T_tr)[keep_a])
        rb, fb = _block_mean_err((b.T_rot / b.T_tr)[keep_b])
        c = s.collision
        label = (c.friction, c.normal_restitution, c.max_tangential_restitution, ta, ea, tb, eb, ra, fa, rb, fb)
        assert abs(ta - tb) < 0.01 * tb + 3 * math.hypot(ea, eb), label
        assert abs(ra - rb) < 0.02 * rb + 3 * math.hypot(fa, fb), label
        assert a.info["tangential_model"] == "impulse_ratio"
