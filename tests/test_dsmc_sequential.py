"""The sequential DSMC kernel (roughgas.dsmc_sequential): its normals, its collision rule, its
conservation laws, and its agreement with the NTC engine.

References: the normal CDF and moments (the ziggurat must be exactly Gaussian), the
vectorised collision rule ``roughgas.collision.collide`` (a second implementation),
conservation of momentum by collisions and by the momentum-conserving kicks, and the NTC JAX
engine (a second algorithm, with its own O(dt) error) for the steady states.
"""

import math

import jax
import numpy as np
import pytest
from scipy import stats

import roughgas  # noqa: F401  (x64)
import jax.numpy as jnp
from roughgas import dsmc, dsmc_sequential
from roughgas.collision import CollisionRule, collide
from roughgas.output import measured_steady_state
from roughgas.scenes import load_scene


@pytest.mark.parametrize("pairs", [True, False])
def test_ziggurat_normals_are_standard_normal(pairs):
    # n = 2e6 exact N(0, 1) draws: mean within 5 / sqrt(n), variance within 5 sqrt(2 / n), excess
    # kurtosis within 5 sqrt(24 / n); the KS test fails by chance with probability 1e-4; the
    # fraction beyond the ziggurat's base r (the tail path) within 5 binomial sd of 2 Phi(-r);
    # neighbours (the two halves of one word in the kicks' version) uncorrelated within 5 / sqrt(n/2).
    n = 2_000_000
    x, counter = dsmc_sequential.standard_normals(n, seed=12345, pairs=pairs)
    assert counter >= (n // 2 if pairs else n)
    assert abs(x.mean()) < 5 / math.sqrt(n)
    assert abs(x.var() - 1.0) < 5 * math.sqrt(2.0 / n)
    assert abs(stats.kurtosis(x)) < 5 * math.sqrt(24.0 / n)
    assert stats.kstest(x, "norm").pvalue > 1e-4
    r = dsmc_sequential.ZIGGURAT_R
    p_tail = 2 * stats.norm.sf(r)
    assert abs(np.mean(np.abs(x) > r) - p_tail) < 5 * math.sqrt(p_tail / n)
    assert abs(np.corrcoef(x[0::2], x[1::2])[0, 1]) < 5 / math.sqrt(n / 2)
    # a different counter gives a different stream
    y, _ = dsmc_sequential.standard_normals(1000, seed=12345, counter=counter, pairs=pairs)
    assert not np.allclose(y, x[:1000])


@pytest.mark.parametrize("mu", [0.0, 0.1, 0.5, math.inf])
def test_kernel_collision_equals_collision_rule(mu):
    # The kernel's scalar collision (normal from the impact parameter b, g_n = sqrt(1 - b^2) |g|,
    # g . t = -b |g|) against roughgas.collision.collide with that normal: round-off only (1e-12).
    rng = np.random.default_rng(3)
    n = 500
    r_n, rtm, q, a = 0.8, 0.4, 0.4, 0.5
    v = rng.standard_normal((2 * n, 2))
    w = rng.standard_normal(2 * n) * 2.0
    b = rng.uniform(-1, 1, n)
    v0, w0 = v.copy(), w.copy()
    kcoul = mu * (1 + r_n) * (1 + 1 / q) if math.isfinite(mu) else 0.0
    for k in range(n):
        i, j = 2 * k, 2 * k + 1
        g = v[i] - v[j]
        gabs = math.hypot(*g)
        dsmc_sequential.collide_pair(v, w, i, j, g[0], g[1], gabs, b[k], r_n, rtm, kcoul, math.isfinite(mu), q, a)
    g = v0[0::2] - v0[1::2]
    ghat = g / np.linalg.norm(g, axis=1)[:, None]
    cb = np.sqrt(1 - b**2)
    normal = cb[:, None] * ghat + b[:, None] * np.stack([-ghat[:, 1], ghat[:, 0]], axis=1)
    rule = CollisionRule(r_n, rtm, mu, q)
    v1, v2, w1, w2, _ = collide(rule, jnp.asarray(v0[0::2]), jnp.asarray(v0[1::2]), jnp.asarray(w0[0::2]),
                                jnp.asarray(w0[1::2]), jnp.asarray(normal), radius=a, mass=1.0)
    np.testing.assert_allclose(v[0::2], v1, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(v[1::2], v2, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(w[0::2], w1, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(w[1::2], w2, rtol=1e-12, atol=1e-12)


def test_momentum_conserved_and_counters_advance():
    # Collisions conserve momentum exactly and the kicks' mean is removed: the total momentum
    # after 20 driven sample intervals equals the initial one to round-off (N * 1e-13).
    sc = load_scene("paper-fig3-rn0.5").replace(**{"particles.N": 1001})
    batch = lambda tree: jax.tree_util.tree_map(lambda x: jnp.asarray(x)[None], tree)  # noqa: E731 (a batch of one)
    state = dsmc.numpy_state(batch(dsmc.initial_state(sc, ghost=False)))
    consts = dsmc.sequential_constants(batch(dsmc.constants(sc, equilibrate=False)))
    p0 = state.v.sum(axis=1).copy()
    state, out = dsmc.advance_sequential(state, consts, np.full((1, 20), 0.1))
    assert state.v.shape == (1, 1001, 2)  # odd N: no ghost in the sequential kernel
    np.testing.assert_allclose(state.v.sum(axis=1), p0, atol=1001 * 1e-13)
    assert int(state.collisions[0]) == out["collisions"][0, -1] > 1000
    assert int(state.step[0]) > 2 * out["steps"].sum()  # 2 words per candidate, plus the kicks' normals
    assert np.all(out["T_tr"] > 0) and np.all(out["T_rot"] > 0)


def test_second_run_does_not_compile_and_float32_adds_one_signature():
    sc = load_scene("demo").replace(**{"particles.N": 300, "protocol.duration": 0.5, "protocol.equilibration_time": 0.1})
    dsmc.run(sc)
    n = dsmc_sequential.compiled_signatures()
    before = dsmc.trace_count()
    r = dsmc.run(sc.replace(**{"protocol.seed": 9, "collision.friction": 0.3}))
    assert dsmc_sequential.compiled_signatures() == n and dsmc.trace_count() == before
    assert r.info["compile_s"] == 0.0 and r.info["method"] == "sequential"
    r32 = dsmc.run(sc.replace(**{"numerics.dtype": "float32"}))
    assert dsmc_sequential.compiled_signatures() <= n + 1
    assert r32.info["dtype"] == "float32" and np.all(np.isfinite(r32.T_tr))


SETS = ["paper-fig2-rtm0.4", "paper-fig1-rtm0.4", "paper-fig3-rn0.5"]


@pytest.mark.physics
def test_sequential_and_ntc_steady_states_agree():
    # Two algorithms for the same Markov process: NTC's disjoint-block steps carry an O(dt)
    # error (below 0.1% in T_tr at its default dt_factor, benchmarks/engines/throughput.md),
    # the sequential kernel none. Steady T_tr and R agree within 4 combined blocking errors
    # plus 0.3% (T_tr) and 0.5% (R); one scene per figure of the paper, incl. the most dissipative.
    N, duration = 2000, 60.0
    scenes = [load_scene(n).replace(**{"particles.N": N, "protocol.duration": duration,
                                       "protocol.equilibration_time": 2.0, "protocol.seed": 70 + i})
              for i, n in enumerate(SETS)]
    seq = dsmc.run_batch(scenes)
    ntc = dsmc.run_batch(scenes, method="ntc")
    for name, a, b in zip(SETS, seq, ntc):
        ma, mb = measured_steady_state(a), measured_steady_state(b)
        tol_T = 4 * math.hypot(ma["T_tr_err"], mb["T_tr_err"]) + 0.003 * mb["T_tr"]
        tol_R = 4 * math.hypot(ma["R_err"], mb["R_err"]) + 0.005 * mb["R"]
        assert abs(ma["T_tr"] - mb["T_tr"]) < tol_T, (name, ma["T_tr"], mb["T_tr"], tol_T)
        assert abs(ma["R"] - mb["R"]) < tol_R, (name, ma["R"], mb["R"], tol_R)
        assert a.info["method"] == "sequential" and b.info["method"] == "ntc"
        # and the same collision frequency per particle at the same temperature: nu / sqrt(T_tr)
        # (nu scales as sqrt(T_tr) in both). Over the steady window each method counts
        # C ~ 0.8-1.2e5 collisions; as Poisson counts their ratio has relative sd
        # sqrt(1/C_a + 1/C_b) (~0.4-0.5%); nu / sqrt(T_tr) adds half the relative error of each T_tr. 4 sd of both.
        counts = []
        for r, m in ((a, ma), (b, mb)):
            mask = r.t >= m["window"][0]
            counts.append(float(r.collisions[mask][-1] - r.collisions[mask][0]))
        nu_a = ma["collision_frequency"] / math.sqrt(ma["T_tr"])
        nu_b = mb["collision_frequency"] / math.sqrt(mb["T_tr"])
        sd = math.sqrt(1 / counts[0] + 1 / counts[1]
                       + (0.5 * ma["T_tr_err"] / ma["T_tr"]) ** 2 + (0.5 * mb["T_tr_err"] / mb["T_tr"]) ** 2)
        assert abs(nu_a / nu_b - 1) < 4 * sd, (name, nu_a, nu_b, sd)
        print(f"{name}: nu/sqrt(T) sequential {nu_a:.5f}, ntc {nu_b:.5f}, ratio - 1 = {nu_a / nu_b - 1:+.2e} "
              f"(sd {sd:.1e}, counts {counts[0]:.3g}, {counts[1]:.3g})")
