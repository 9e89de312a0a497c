"""DSMC engine: collision rate, conservation laws, driving, steady states against the MF theory.

References are independent of the engine: the Enskog frequency nu (closed form), exact energy
conservation of elastic smooth collisions, the driving's energy input m xi0^2 (1 - 1/N), the
MF closed-form steady state at mu = inf (constant r_t is exact there up to non-Gaussian
corrections), and for finite mu the two closures compared with each other against DSMC.
The steady-state tests run at full size (N = 11025, 200 time units): the sequential kernel
makes that ~10 s; the elastic and API checks use small N.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import roughgas
from roughgas import ParameterError, dsmc
from roughgas.meanfield import collision_frequency, steady_state
from roughgas.output import driven_meanfield_params, measured_steady_state
from roughgas.scenes import load_scene


N_ODD = 2001
FINITE_MU = [f"paper-fig2-rtm{x}" for x in ("-0.5", "0", "0.4", "0.7", "1")] + \
    [f"paper-fig3-mu{x}" for x in ("0.1", "0.2", "1")] + [f"paper-fig3-rn{x}" for x in ("0.5", "0.7", "0.8", "0.9")]
INFINITE_MU = ["paper-fig1-rtm-1", "paper-fig1-rtm0.4", "paper-fig1-rtm1"]
SAWTOOTH = 0.01  # kick span for the driven elastic run: m xi0^2 s = 0.01 T_tr


def _elastic(N, phi, xi0, seed):
    return load_scene("dilute").replace(**{
        "particles.N": N, "particles.area_fraction": phi, "collision.normal_restitution": 1.0,
        "collision.max_tangential_restitution": -1.0, "collision.friction": math.inf, "driving.xi0": xi0,
        "protocol.duration": 20.0, "protocol.equilibration_time": 1.0, "protocol.seed": seed})


@pytest.fixture(scope="module", params=dsmc.METHODS)
def elastic_runs(request):
    """Elastic smooth gases: at rest-frame equilibrium (phi = 0.34, 0.05) and driven (phi = 0.34),
    with each method (sequential and NTC).

    N is odd, so for NTC the ghost-particle path (one particle sits out each step, the others
    are tested more often to compensate) is the one checked against nu.
    """
    scenes = [_elastic(N_ODD, 0.34, 0.0, 1), _elastic(N_ODD, 0.05, 0.0, 2), _elastic(N_ODD, 0.34, 1.0, 3)]
    before = dsmc.trace_count()
    results = dsmc.run_batch(scenes, kick_sawtooth=SAWTOOTH, method=request.param)
    return scenes, results, dsmc.trace_count() - before, request.param


@pytest.fixture(scope="module")
def paper_runs():
    """All paper parameter sets (mu finite and infinite) in one vmapped batch."""
    N, duration = 11025, 200.0  # the full size: ~8 s with the sequential kernel on 2 cores
    names = FINITE_MU + INFINITE_MU
    scenes = [load_scene(n).replace(**{"particles.N": N, "protocol.duration": duration,
                                       "protocol.equilibration_time": 2.0, "protocol.seed": 10 + i})
              for i, n in enumerate(names)]
    results = dsmc.run_batch(scenes)
    out = {}
    for n, sc, r in zip(names, scenes, results):
        m = measured_steady_state(r)
        p = driven_meanfield_params(sc)
        out[n] = (m, {c: steady_state(p, c) for c in ("constant", "paper", "coulomb")})
    return out


def test_collision_frequency_is_enskog_nu(elastic_runs):
    # An elastic smooth gas stays Maxwellian at T = 1, so each particle collides at
    # nu = 2 n sigma chi sqrt(pi T / m); the count is a sum of Bernoulli trials, relative
    # standard deviation ~ 1/sqrt(count) (0.3% at phi = 0.34, 1% at 0.05): 4 sigma.
    scenes, results, _, _ = elastic_runs
    for sc, r in zip(scenes[:2], results[:2]):
        nu = float(collision_frequency(sc.meanfield_params, 1.0))
        expected = sc.particles.N * nu * r.t[-1] / 2.0  # two particles per collision
        assert abs(r.collisions[-1] - expected) < 4.0 * math.sqrt(expected), (r.collisions[-1], expected)


def test_elastic_smooth_collisions_conserve_energy(elastic_runs):
    _, results, _, _ = elastic_runs
    for r in results[:2]:
        np.testing.assert_allclose(r.T_tr, 1.0, rtol=1e-12)
        np.testing.assert_array_equal(r.T_rot, 0.0)


def test_driving_energy_input(elastic_runs):
    # Elastic smooth gas with kicks: collisions conserve energy, so T_tr(t) - 1 is the kicks'
    # work, of mean m xi0^2 (1 - 1/N) t. Its fluctuation is dominated by the cross terms
    # sum_i v_i . dv_i, of variance 2 xi0^2 int_0^t T dt' / N = 2 (t + t^2/2) / N (m = xi0 = 1);
    # every sample within 4.5 standard deviations (201 strongly correlated samples). A sample is
    # the mean over the last kick span s (the saw-tooth mid-point), so it lags the kicks' work
    # by (1 - 1/N) s / 2 <= SAWTOOTH T / 2 (s = SAWTOOTH T_tr / (m xi0^2), or the shorter tile).
    scenes, results, _, _ = elastic_runs
    r = results[2]
    N = scenes[2].particles.N
    expected = 1.0 + (1.0 - 1.0 / N) * r.t
    sd = np.sqrt(2.0 * (r.t + r.t**2 / 2.0) / N)
    lag = SAWTOOTH * expected / 2.0
    dev = np.abs(r.T_tr - expected)
    assert np.all(dev <= 4.5 * sd + lag + 1e-12), np.max(dev / np.maximum(sd, 1e-9))
    assert np.all(r.T_rot == 0.0)


def test_one_compilation_for_all_chunks(elastic_runs):
    # 20 time units at chunks of 2 time units, plus the equilibration chunk: one trace at most
    # (zero if another test already compiled this shape), and a second batch with other values
    # (but the same shape) does not trace again.
    # (for the sequential method: numba compilations, one per dtype at most)
    _, _, traces, method = elastic_runs
    assert traces <= 1
    before = dsmc.trace_count()
    dsmc.run_batch([_elastic(N_ODD, 0.2, 0.5, 7), _elastic(N_ODD, 0.3, 0.0, 8), _elastic(N_ODD, 0.1, 2.0, 9)],
                   kick_sawtooth=0.2, method=method)
    assert dsmc.trace_count() == before


def test_momentum_conserved_by_collisions_and_driving():
    sc = load_scene("demo").replace(**{"particles.N": 301})
    state = dsmc.initial_state(sc)
    consts = dsmc.constants(sc, equilibrate=False)
    n_cand = dsmc.n_candidates(state.v.shape[0], 0.5)
    one = lambda t: jax.tree_util.tree_map(lambda a: a[None], t)  # noqa: E731  (the step takes a batch)
    first = lambda t: jax.tree_util.tree_map(lambda a: a[0], t)  # noqa: E731

    def steps_then_kick(i, c):
        s, vmax2 = c
        s, vmax2, _ = dsmc.collide_step(one(s), one(consts), vmax2[None], jnp.full(1, 1e9), n_cand)
        s, vmax2 = first(s), vmax2[0]
        # the tracked majorant stays a bound on every speed (exact NTC acceptance)
        vmax2 = jnp.where(dsmc.speed2_bound(s.v) <= vmax2, vmax2, jnp.nan)
        s = jax.lax.cond(i % 5 == 4, lambda s: dsmc.kick(s, consts, 0.01), lambda s: s, s)
        return s, jnp.where(i % 5 == 4, dsmc.speed2_bound(s.v), vmax2)

    run = jax.jit(lambda s: jax.lax.fori_loop(0, 100, steps_then_kick, (s, dsmc.speed2_bound(s.v))))
    out, vmax2 = run(state)
    p0 = np.sum(np.asarray(state.v), axis=0)
    p1 = np.sum(np.asarray(out.v), axis=0)
    assert int(out.collisions) > 1000
    assert np.isfinite(float(vmax2))
    assert not np.allclose(np.asarray(out.v), np.asarray(state.v))  # collisions and kicks happened
    np.testing.assert_allclose(p1, p0, atol=1e-12)
    # the ghost of the odd N stays at rest
    np.testing.assert_array_equal(np.asarray(out.v)[int(out.ghost)], 0.0)
    assert float(np.asarray(out.w)[int(out.ghost)]) == 0.0


@pytest.mark.physics
def test_infinite_friction_steady_state_matches_meanfield(paper_runs):
    # mu = inf: the constant-r_t theory is exact for a Gaussian state. T_tr within 4 blocking
    # errors plus 0.5% (non-Gaussian corrections to the cooling rate, O(a_2) ~ 1e-3 here);
    # R within 3.5%: molecular-chaos DSMC sits 2-3% below 2(1+r_t)/(9-5r_t) at intermediate
    # r_t (non-Gaussian spins, docs/physics.md#beyond-the-mean-field), and exactly at 0 (smooth) and ~1 (r_t = 1).
    for name in INFINITE_MU:
        m, th = paper_runs[name]
        T, R = float(th["constant"].T_tr_eq), float(th["constant"].R)
        assert abs(m["T_tr"] - T) < 4 * m["T_tr_err"] + 0.005 * T, (name, m["T_tr"], m["T_tr_err"], T)
        assert abs(m["R"] - R) <= 0.035 * R + 4 * m["R_err"], (name, m["R"], R)
    m, th = paper_runs["paper-fig1-rtm-1"]
    assert m["R"] == 0.0


@pytest.mark.physics
def test_coulomb_closure_closer_to_dsmc_than_paper_closure(paper_runs):
    # finite mu (the paper's Fig. 2 and Fig. 3 sets). R: for every set the coulomb closure is
    # not worse than the paper's by more than 2 blocking errors, and strictly closer wherever
    # the two closures differ by more than 5 errors; over all sets its summed squared error is
    # smaller. T_tr: the coulomb closure's largest and rms relative errors are the smaller.
    rows = []
    for name in FINITE_MU:
        m, th = paper_runs[name]
        e = {c: (float(th[c].T_tr_eq) / m["T_tr"] - 1.0, float(th[c].R) / m["R"] - 1.0) for c in ("paper", "coulomb")}
        rows.append((name, e, m))
        dR_c = abs(float(th["coulomb"].R) - m["R"])
        dR_p = abs(float(th["paper"].R) - m["R"])
        assert dR_c <= dR_p + 2 * m["R_err"], (name, dR_c, dR_p)
        if abs(float(th["coulomb"].R) - float(th["paper"].R)) > 5 * m["R_err"]:
            assert dR_c < dR_p, (name, dR_c, dR_p)
    err = {c: np.array([r[1][c] for r in rows]) for c in ("paper", "coulomb")}
    print("\nset, rel. error of T_tr and R: paper | coulomb")
    for name, e, m in rows:
        print(f"{name:22s} {e['paper'][0]:+.4f} {e['paper'][1]:+.4f} | {e['coulomb'][0]:+.4f} {e['coulomb'][1]:+.4f}")
    assert np.sum(err["coulomb"][:, 1] ** 2) < np.sum(err["paper"][:, 1] ** 2)
    assert np.max(np.abs(err["coulomb"][:, 0])) < np.max(np.abs(err["paper"][:, 0]))
    assert np.sqrt(np.mean(err["coulomb"][:, 0] ** 2)) < np.sqrt(np.mean(err["paper"][:, 0] ** 2))
    # The README's absolute figures: the coulomb closure within 1% (T_tr) and 6% (R) of DSMC
    # on every set (benchmarks/engines/table.md, 4 seeds: largest 0.83% and 5.7%). These are
    # bounds on the closure's systematic error; this run (one seed of the same size) measures
    # it with a statistical error s (the blocking error of DSMC's T_tr or R, relative: 0.07-0.2%,
    # asserted below 0.25%), so each set is allowed the bound plus 3 s (fig2-rtm1 sits at
    # -0.96% in T_tr with this seed, against -0.83% over 4 seeds).
    for name, e, m in rows:
        s_T, s_R = m["T_tr_err"] / m["T_tr"], m["R_err"] / m["R"]
        assert s_T < 0.0025 and s_R < 0.0025, (name, s_T, s_R)
        assert abs(e["coulomb"][0]) < 0.01 + 3 * s_T, (name, e["coulomb"][0], s_T)
        assert abs(e["coulomb"][1]) < 0.06 + 3 * s_R, (name, e["coulomb"][1], s_R)


# ----------------------------------------------------------------------------------------------
# API: single runs, batches, seeds, checkpoints, errors, CLI
# ----------------------------------------------------------------------------------------------


def _small(seed=0, **over):
    base = {"particles.N": 500, "protocol.duration": 4.0, "protocol.equilibration_time": 0.5,
            "protocol.seed": seed, "numerics.chunk_time": 1.0}
    base.update(over)
    return load_scene("demo").replace(**base)


@pytest.fixture(scope="module")
def small_run():
    return dsmc.run(_small())


def test_result_layout_and_info(small_run):
    r = small_run
    np.testing.assert_allclose(r.t, np.arange(41) * 0.1, atol=1e-12)
    assert r.T_tr[0] == pytest.approx(1.0, rel=0.1)  # after the elastic equilibration at T = 1
    assert r.collisions[0] == 0 and np.all(np.diff(r.collisions) >= 0)
    for key in ("engine", "seed", "wall_s", "compile_s", "collisions_per_s", "dt", "steps", "N"):
        assert key in r.info
    assert r.info["engine"] == "dsmc" and r.info["seed"] == 0 and r.info["N"] == 500
    assert r.info["dt"] > 0 and r.info["collisions_per_s"] > 0
    assert r.info["ignored_numerics"] == []  # demo sets no soft-sphere numerics


def test_soft_sphere_numerics_are_reported_as_ignored():
    r = dsmc.run(_small(**{"numerics.skin": 0.5, "numerics.stepping": "uniform", "protocol.duration": 0.5}))
    assert r.info["ignored_numerics"] == ["skin", "stepping"]


def test_same_seed_same_trajectory_other_seed_differs(small_run):
    again = dsmc.run(_small())
    np.testing.assert_array_equal(again.T_tr, small_run.T_tr)
    other = dsmc.run(_small(seed=1))
    assert not np.allclose(other.T_tr[1:], small_run.T_tr[1:])


def test_batch_equals_single_runs(small_run):
    a, b = dsmc.run_batch([_small(), _small(seed=5, **{"collision.friction": 0.2})])
    np.testing.assert_allclose(a.T_tr, small_run.T_tr, rtol=1e-10)
    np.testing.assert_allclose(a.T_rot, small_run.T_rot, rtol=1e-10, atol=1e-14)
    np.testing.assert_array_equal(a.collisions, small_run.collisions)
    assert b.info["seed"] == 5 and not np.allclose(b.T_tr[1:], a.T_tr[1:])


@pytest.mark.parametrize("method", dsmc.METHODS)
def test_resume_continues_the_identical_trajectory(small_run, method, tmp_path, monkeypatch):
    reference = small_run if method == "sequential" else dsmc.run(_small(), method=method)
    saved = []

    def crash_after_third(path, chunks_done):
        saved.append(chunks_done)
        if len(saved) == 3:
            raise KeyboardInterrupt("simulated crash")

    with pytest.raises(KeyboardInterrupt):
        dsmc.run(_small(), checkpoint_dir=tmp_path, method=method, on_checkpoint=crash_after_third)
    other = "ntc" if method == "sequential" else "sequential"
    with pytest.raises(ParameterError, match="method"):  # a checkpoint continues only its own method
        dsmc.run(_small(), checkpoint_dir=tmp_path, resume=True, method=other)
    resumed = dsmc.run(_small(), checkpoint_dir=tmp_path, resume=True, method=method)
    assert resumed.info["resumed"]
    np.testing.assert_array_equal(resumed.T_tr, reference.T_tr)
    np.testing.assert_array_equal(resumed.collisions, reference.collisions)


def test_bad_input_raises_parameter_error():
    with pytest.raises(ParameterError, match="same \\[particles\\] N"):
        dsmc.run_batch([_small(), _small(**{"particles.N": 600})])
    with pytest.raises(ParameterError, match="dt_factor"):
        dsmc.run(_small(), dt_factor=1.5, method="ntc")
    with pytest.raises(ParameterError, match="dt_factor applies to method='ntc'"):
        dsmc.run(_small(), dt_factor=0.05)  # the sequential method has no time step
    with pytest.raises(ParameterError, match="method = 'exact'; allowed: sequential, ntc"):
        dsmc.run(_small(), method="exact")
    with pytest.raises(ParameterError, match="kick_sawtooth"):
        dsmc.run(_small(), kick_sawtooth=0.0)
    with pytest.raises(ParameterError, match="at least one"):
        dsmc.run_batch([])


def test_registry_gives_the_dsmc_engine_with_its_knobs():
    # `roughgas simulate --engine dsmc` and sweep.simulate_batch(engine="dsmc") take the engine
    # from the registry (the CLI itself is tested in tests/test_cli_simulate.py)
    from roughgas.engines import DSMC, get_engine

    e = get_engine("dsmc", method="ntc")
    assert isinstance(e, DSMC)
    assert e.fingerprint() == {"engine": "dsmc", "dt_factor": dsmc.DEFAULT_DT_FACTOR,
                               "kick_sawtooth": dsmc.KICK_SAWTOOTH, "method": "ntc"}
    with pytest.raises(ParameterError, match="dt_factor"):
        get_engine("dsmc", method="ntc", dt_factor=2.0)


@pytest.mark.physics
def test_kick_sawtooth_does_not_shift_the_steady_state():
    # Kicks every span s inject the same power as continuous driving; the steady state may only
    # move at O(h^2) in the saw-tooth height h (cooling ~ T^{3/2} is smooth): at h = 0.2 (one
    # kick per sample interval here, 13% high) and h = 0.01 the steady T_tr and R must agree
    # within 4 combined standard errors of the seed means plus 0.2% (h^2/48 ~ 1e-3 at most).
    # fig3-rn0.5 is the most dissipative set (largest kick per collision). (At N = 2000 x 8 seeds
    # the resolution was ~0.8% in T_tr; a first version with unequal kick spans was 1.3-1.6%
    # off; the benchmark, benchmarks/engines/throughput.md, resolves 0.05%.)
    N, seeds = 11025, 4  # the full size (~4 s)
    scenes = [load_scene("paper-fig3-rn0.5").replace(**{"particles.N": N, "protocol.duration": 60.0,
                                                        "protocol.equilibration_time": 2.0, "protocol.seed": 40 + i})
              for i in range(seeds)]
    stats = {}
    for h in (0.2, 0.01):
        res = dsmc.run_batch(scenes, kick_sawtooth=h)
        T = np.array([r.T_tr[r.t >= 8.0].mean() for r in res])
        R = np.array([(r.T_rot / r.T_tr)[r.t >= 8.0].mean() for r in res])
        stats[h] = (T.mean(), T.std(ddof=1) / math.sqrt(seeds), R.mean(), R.std(ddof=1) / math.sqrt(seeds))
    (T1, eT1, R1, eR1), (T2, eT2, R2, eR2) = stats[0.2], stats[0.01]
    assert abs(T1 - T2) < 4 * math.hypot(eT1, eT2) + 0.002 * T2, stats
    assert abs(R1 - R2) < 4 * math.hypot(eR1, eR2) + 0.002 * R2, stats
