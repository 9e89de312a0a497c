"""Dilute driven steady states of the soft-sphere gas with the impulse_ratio law against the
project's DSMC (``roughgas.dsmc``: the exact hard-sphere rule, an independent method) at finite
friction, phi = 0.05 (molecular chaos holds, so DSMC is the truth for the hard-sphere gas).

Both engines run the same scenes with the same N, start at the mean-field (coulomb closure)
steady state and are averaged over the same window t_skip < t < duration. The scenes share one
initial T_tr, T_0 = 7.3 (one soft vmapped batch needs one protocol): each scene's xi0 is scaled
so that its MF steady T_tr is T_0 (T_eq ~ xi0^(4/3): driving power ~ xi0^2, cooling ~ T^(3/2);
R does not depend on xi0), and the spins start at the scenes' mean MF R; t_skip = 1.2 t_c
(t_c the MF relaxation time) lets each R relax to its own value.

Error bars do not come from the short soft run itself (blocking needs ~50 correlation times):
DSMC runs each scene with DSMC_SEEDS independent seeds, and the spread of their window means is
the statistical error sigma of ONE run of this N and window (same gas, same N, same sampling);
the soft mean's error is sigma, the DSMC mean's sigma / sqrt(DSMC_SEEDS).

CI (reduced): 3 scenes (mu, r_n, r_t^m) = (0.1, 0.9, 0.4), (0.5, 0.9, 0.4), (1, 0.9, 0) in one
soft batch, N = 500, 25 time units (~5 t_c). ROUGHGAS_FULL=1: the issue's grid mu in {0.1, 0.5, 1}
x r_n in {0.9, 0.95} x r_t^m in {0, 0.4}, N = 1000, 100 time units.
Tolerances: T_tr within 1% and R within 2% of DSMC (the issue's bounds) plus 3 combined standard
errors; the test also requires those 3 sigma to stay below 12% (T_tr) / 16% (R), so that it still
resolves the old cundall_strack law's departure (R 22% low at mu = 0.5, issue 10: 2% + 16% < 22%).
Measured (CI size, 2026-12-17, 51-70 s CPU for the whole file at load 3.5-7 on the shared 2-core host):
soft/DSMC - 1 in T_tr +5.7 +- 2.1%, -5.0 +- 3.6%, -2.8 +- 2.4% and in R -0.2 +- 5.1%, +0.3 +- 3.3%,
+1.6 +- 2.0% for the three scenes: at this size the test checks R to 8-17% and T_tr to 7-12%, not the
issue's 1% / 2% (one N = 500 window of ~3.5 t_c fluctuates by 2-4%; reaching 0.3% would need
~100x the CPU); the 1% / 2% claim needs the ROUGHGAS_FULL=1 grid.
"""

import math

import numpy as np
import pytest

from conftest import FULL
from roughgas import dsmc
from roughgas import simulate as sim
from roughgas.meanfield import steady_state
from roughgas.scenes import load_scene

if FULL:
    GRID = [(mu, r_n, rtm) for mu in (0.1, 0.5, 1.0) for r_n in (0.9, 0.95) for rtm in (0.0, 0.4)]
    N, DURATION = 1000, 100.0
else:
    GRID = [(0.1, 0.9, 0.4), (0.5, 0.9, 0.4), (1.0, 0.9, 0.0)]
    N, DURATION = 500, 25.0
T_0 = 7.3
DSMC_SEEDS = 8
#: kicks so fine that DSMC's saw-tooth does not move R (0.1 moved R by ~1.3% at mu = 0.5)
KICK_SAWTOOTH = 0.02


def _scenes():
    base = load_scene("dilute").replace(**{"particles.N": N})
    scenes, t_cs, rs = [], [], []
    for mu, r_n, rtm in GRID:
        s = base.replace(**{"collision.friction": mu, "collision.normal_restitution": r_n,
                            "collision.max_tangential_restitution": rtm})
        t_eq = float(steady_state(s.meanfield_params, "coulomb").T_tr_eq)
        s = s.replace(**{"driving.xi0": (T_0 / t_eq) ** 0.75})
        ss = steady_state(s.meanfield_params, "coulomb")
        assert abs(float(ss.T_tr_eq) / T_0 - 1.0) < 1e-6  # the xi0 scaling is exact in the MF theory
        scenes.append(s)
        t_cs.append(float(ss.t_c))
        rs.append(float(ss.R))
    proto = {"protocol.initial_temperature": T_0, "protocol.initial_spin_temperature": float(np.mean(rs)) * T_0,
             "protocol.equilibration_time": 0.0, "protocol.duration": DURATION,
             "protocol.sample_interval": 0.25, "numerics.chunk_time": DURATION}
    return [s.replace(**proto, **{"protocol.seed": 100 + k}) for k, s in enumerate(scenes)], 1.2 * max(t_cs)


def _window_means(r, t_skip):
    keep = np.asarray(r.t) >= t_skip
    t_tr, t_rot = np.asarray(r.T_tr)[keep], np.asarray(r.T_rot)[keep]
    return float(t_tr.mean()), float(t_rot.mean() / t_tr.mean())


@pytest.fixture(scope="module")
def runs():
    scenes, t_skip = _scenes()
    soft = sim.run_batch(scenes)  # one compilation for every scene (vmap)
    reps = [s.replace(**{"protocol.seed": 1000 * (k + 1) + j}) for k, s in enumerate(scenes) for j in range(DSMC_SEEDS)]
    hard = dsmc.run_batch(reps, kick_sawtooth=KICK_SAWTOOTH)
    hard = [hard[k * DSMC_SEEDS:(k + 1) * DSMC_SEEDS] for k in range(len(scenes))]
    return scenes, soft, hard, t_skip


@pytest.mark.physics
def test_finite_friction_steady_states_match_dsmc(runs):
    scenes, soft, hard, t_skip = runs
    rows = []
    for s, a, reps in zip(scenes, soft, hard):
        ta, ra = _window_means(a, t_skip)
        m = np.array([_window_means(b, t_skip) for b in reps])
        tb, rb = m.mean(axis=0)
        st, sr = m.std(axis=0, ddof=1)  # error of one run of this N and window
        et, er = st * math.sqrt(1 + 1 / DSMC_SEEDS), sr * math.sqrt(1 + 1 / DSMC_SEEDS)
        c = s.collision
        rows.append((c.friction, c.normal_restitution, c.max_tangential_restitution,
                     ta / tb - 1, et / tb, ra / rb - 1, er / rb))
    print("\nmu r_n r_t^m | T_tr soft/DSMC - 1 +- err | R soft/DSMC - 1 +- err")
    for row in rows:
        print("%.2g %.2g %.2g | %+.4f +- %.4f | %+.4f +- %.4f" % row)
    for mu, r_n, rtm, dt, et, dr, er in rows:
        label = (mu, r_n, rtm, dt, et, dr, er)
        assert 3 * et < 0.12 and 3 * er < 0.16, label  # still resolves the old law's 22% in R
        assert abs(dt) < 0.01 + 3 * et, label
        assert abs(dr) < 0.02 + 3 * er, label
    assert all(r.info["tangential_model"] == "impulse_ratio" for r in soft)
