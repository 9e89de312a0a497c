"""The soft-sphere engine against conservation laws, kinetic theory and mean-field theory, its
hard cases, determinism, checkpoint/resume, batching and the no-recompilation guarantee.

Most tests share one compiled shape (N = 400 at phi = 0.34, batch of 1, 2 samples per chunk:
``SHARED_SHAPE``) so the module compiles the chunk functions once; parameters that are traced
(r_n, r_t^m, mu, xi0, dt, seed, durations) vary freely between them. The chunk functions are
cached per shape for the whole session, and tests/test_multistep.py and tests/test_fit.py run
N = 400 at phi = 0.34 with 2 samples per chunk too, so the suite compiles this shape once (each
compilation costs ~20 s of CPU; a run of 10 time units at N = 400 ~3 s).
Tests that need their own shape skip the equilibration where it is not what they test (run
time only: equilibration runs through the same compiled chunk as the driven run).
"""

import math

import numpy as np
import pytest

from conftest import FULL
from roughgas import ParameterError
from roughgas import simulate as sim
from roughgas.meanfield import MeanFieldParams, collision_frequency, steady_state
from roughgas.scenes import load_scene

N = 400


def scene(**over):
    base = {
        "particles.N": N,
        "particles.area_fraction": 0.34,
        "collision.normal_restitution": 0.9,
        "collision.max_tangential_restitution": 0.4,
        "collision.friction": 0.5,
        "driving.xi0": 1.0,
        "protocol.initial_temperature": 1.0,
        "protocol.equilibration_time": 1.0,
        "protocol.duration": 2.0,
        "protocol.sample_interval": 0.5,
        "numerics.chunk_time": 1.0,  # 2 samples per chunk: the shape shared with other modules
    }
    base.update(over)
    return load_scene("demo").replace(**base)


def elastic(rtm, **over):
    return scene(**{
        "collision.normal_restitution": 1.0, "collision.max_tangential_restitution": rtm,
        "collision.friction": "inf", "driving.xi0": 0.0, "protocol.duration": 18.0, **over,
    })


def total_energy(r):
    """Energy per particle: T_tr (2 dof of m v^2/2 ... = m<v^2>/2) + T_rot/2 + elastic."""
    return r.T_tr + 0.5 * r.T_rot + r.info["observables"]["E_elastic"]


@pytest.fixture(scope="module")
def smooth():
    return sim.run(elastic(-1.0))


@pytest.fixture(scope="module")
def rough():
    return sim.run(elastic(1.0))


def test_elastic_smooth_gas_conserves_energy_and_momentum(smooth):
    """r_n = 1, r_t^m = -1, 18 time units (>= 50 collisions per particle; ~53 expected).

    Velocity Verlet is symplectic: the energy error is bounded, O((w0 dt)^2) inside contacts
    (~1% of particles), without drift. Measured: drift 1e-6, max deviation 2e-4 relative;
    bound 1e-3. Momentum: forces are exactly antisymmetric, so only round-off (N ulp ~ 1e-13).
    """
    r = smooth
    per_particle = 2.0 * r.collisions[-1] / N
    assert per_particle >= 50.0
    e = total_energy(r)
    assert np.max(np.abs(e / e[0] - 1.0)) < 1e-3
    assert np.max(np.abs(r.info["observables"]["momentum"])) < 1e-11
    assert np.all(r.T_rot == 0.0)  # smooth: spins never change


def test_elastic_rough_gas_energy(rough):
    """r_n = 1, r_t^m = 1, mu = inf: an energy-conserving hard-sphere rule. The soft contact
    loses energy because its binary collisions return r_t slightly below 1 at finite t_n (the
    normal turns by ~ g_t t_n / d during a contact; benchmarks/contact/rt_grid.json: |r_t error|
    up to 0.0063 at 0-85 deg at the default numerics, more near grazing), and that loss must
    never turn into a gain. Measured over 44 collisions per particle at the default t_n: -4.9%
    with the default impulse_ratio law (-4.3% with its previous form J_t = lambda J_n), -3.4%
    with cundall_strack (both ~1e-3 per collision per particle); bound 6% (1.4e-3 per
    collision) so that a regression of the tangential integration shows.
    Translational and rotational temperatures equipartition (T_tr = T_rot) within noise.
    """
    r = rough
    e = total_energy(r)
    assert e[-1] < e[0]  # the law may lose energy at finite t_n, never inject it
    assert abs(e[-1] / e[0] - 1.0) < 0.06
    assert np.max(np.abs(r.info["observables"]["momentum"])) < 1e-11
    late = slice(len(r.t) // 2, None)
    # N = 400: T fluctuates ~ sqrt(2/N) = 7% per sample; 17 samples averaged -> ~2%
    assert np.mean(r.T_rot[late]) / np.mean(r.T_tr[late]) == pytest.approx(1.0, abs=0.08)


def _nu(r):
    return 2.0 * r.collisions[-1] / N / r.t[-1]


def _nu_enskog(r):
    p = MeanFieldParams(1.0, -1.0, math.inf, 0.34, 0.0)
    return float(collision_frequency(p, np.mean(r.T_tr)))


def test_collision_frequency_matches_enskog(smooth):
    """nu = 2 (new contacts) / (N t) against 2 n sigma chi sqrt(pi T/m) (chi: Verlet-Levesque).

    ~1e4 collisions: Poisson error 1%. Measured -1.6% at t_n = 0.02 t_mf; tolerance 5%.
    """
    assert _nu(smooth) / _nu_enskog(smooth) == pytest.approx(1.0, abs=0.05)


def test_finite_contact_time_bias(smooth):
    """Pairs in contact cannot start other collisions: nu falls with t_n, about linearly.

    Measured: nu/nu_E - 1 = -1.6% at t_n nu = 0.022 and -3.5% at 2.5x that, i.e. a bias of
    ~ -0.8 nu t_n; extrapolated to t_n -> 0: -0.3%, within the 1.5% statistical error.
    """
    t_n = smooth.info["t_n"]
    soft = sim.run(elastic(-1.0, **{"numerics.contact_time": 2.5 * t_n}))
    b1 = _nu(smooth) / _nu_enskog(smooth) - 1.0
    b2 = _nu(soft) / _nu_enskog(soft) - 1.0
    assert b2 < b1  # softer contacts, fewer collisions (difference 1.9%, noise ~1.4%)
    slope = (b2 - b1) / (1.5 * t_n * _nu_enskog(smooth))  # bias per unit nu t_n
    assert -2.0 < slope < 0.0
    extrapolated = b1 - slope * t_n * _nu_enskog(smooth)
    assert abs(extrapolated) < 0.03


def test_local_temperature_equals_global_without_flow(smooth):
    """In an equilibrium elastic gas there is no collective flow: the estimator relative to
    the cell mean (one dof per cell and component removed) is unbiased, so T_local = T_tr
    to the noise of N = 400 (~1% on the run average)."""
    loc = smooth.info["observables"]["T_tr_local"]
    assert np.mean(loc) / np.mean(smooth.T_tr) == pytest.approx(1.0, abs=0.03)


def test_no_recompilation_between_scenes_of_one_shape(smooth):
    before = dict(sim.TRACE_COUNT)
    r = sim.run(scene(**{"collision.normal_restitution": 0.8, "collision.friction": "inf",
                         "collision.max_tangential_restitution": -0.5, "driving.xi0": 0.7,
                         "protocol.seed": 5, "numerics.contact_time": 0.005, "protocol.duration": 6.0}))
    assert sim.TRACE_COUNT == before
    assert r.info["compile_s"] == 0.0
    assert len(r.t) == 13  # several chunks ran through one compiled function


def test_determinism():
    a = sim.run(scene(**{"protocol.seed": 3}))
    b = sim.run(scene(**{"protocol.seed": 3}))
    c = sim.run(scene(**{"protocol.seed": 4}))
    np.testing.assert_array_equal(a.T_tr, b.T_tr)
    np.testing.assert_array_equal(a.T_rot, b.T_rot)
    np.testing.assert_array_equal(a.collisions, b.collisions)
    assert not np.array_equal(a.T_tr, c.T_tr)


def test_resume_equals_uninterrupted(tmp_path, monkeypatch):
    sc = scene(**{"protocol.duration": 4.0, "numerics.chunk_time": 1.0, "numerics.checkpoint_interval": 1.0})
    full = sim.run(sc)
    saves = []

    def interrupted(path, chunks_done):
        saves.append(chunks_done)
        if len(saves) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        sim.run(sc, checkpoint_dir=tmp_path, on_checkpoint=interrupted)
    resumed = sim.run(sc, checkpoint_dir=tmp_path, resume=True)
    np.testing.assert_array_equal(resumed.T_tr, full.T_tr)
    np.testing.assert_array_equal(resumed.T_rot, full.T_rot)
    np.testing.assert_array_equal(resumed.collisions, full.collisions)
    assert (tmp_path / "checkpoint.npz").is_file()
    with pytest.raises(ParameterError, match="protocol.seed is 0 there, 9 now"):
        sim.run(sc.replace(**{"protocol.seed": 9}), checkpoint_dir=tmp_path, resume=True)


def test_neighbor_overflow_recovered_with_same_answer():
    """A capacity of 1 neighbour per particle (~2.3 needed) overflows; the host loop grows it and
    repeats the chunk. Extra candidate pairs add exact zeros, so the trajectory is the same.

    No equilibration: the overflow then happens in a driven chunk (kicks, sampling); the small
    capacity compiles the chunk twice (before and after the re-allocation)."""
    no_eq = {"protocol.equilibration_time": 0.0}
    big = sim.run(scene(**no_eq))  # default capacity: the module's compiled shape
    small = sim.run(scene(**no_eq, **{"numerics.neighbor_capacity": 1}))
    assert small.info["neighbor_reallocations"] >= 1
    assert big.info["neighbor_reallocations"] == 0
    np.testing.assert_allclose(small.T_tr, big.T_tr, rtol=1e-12)
    np.testing.assert_allclose(small.T_rot, big.T_rot, rtol=1e-12, atol=1e-15)
    np.testing.assert_array_equal(small.collisions, big.collisions)


def test_batch_equals_individual_runs():
    """vmap batch: a rebuild triggered by one member rebuilds all; forces are unchanged.

    (xi0 = 0.5 keeps T_eq below the initial T = 1 in both scenes, so the batch and the single
    runs choose the same kick interval and dt, checked first.) vmap reorders a few floating-point
    reductions, and the gas is chaotic (round-off grows ~ e^{lambda t}, lambda ~ a few nu):
    measured 9e-10 relative after 2 time units with the 1 time unit of equilibration before
    them; tolerance 1e-6.) No equilibration here (run time; the batch of 2 is its own
    compiled shape): 2 time units of chaos instead of 3,
    so the round-off grows less than measured, and the tolerance holds a fortiori."""
    a = scene(**{"collision.normal_restitution": 0.7, "protocol.seed": 1, "numerics.contact_time": 0.006,
                 "driving.xi0": 0.5, "protocol.equilibration_time": 0.0})
    b = scene(**{"collision.max_tangential_restitution": -0.2, "driving.xi0": 0.6, "protocol.seed": 2,
                 "numerics.contact_time": 0.006, "protocol.equilibration_time": 0.0})
    assert sim.prepare([a, b]) == sim.prepare([a]) == sim.prepare([b])
    batch = sim.run_batch([a, b])
    for one, sc in zip(batch, (a, b)):
        alone = sim.run(sc)
        np.testing.assert_allclose(one.T_tr, alone.T_tr, rtol=1e-6)
        np.testing.assert_allclose(one.T_rot, alone.T_rot, rtol=1e-6, atol=1e-12)
        np.testing.assert_allclose(one.collisions, alone.collisions, rtol=1e-3)
    assert batch[0].info["batch_size"] == 2


def test_frictionless_spins_stay_zero():
    r = sim.run(scene(**{"collision.friction": 0.0}))
    assert np.all(r.T_rot == 0.0)
    assert r.collisions[-1] > 0


def test_strong_dissipation_runs():
    """r_n = 0.1 (clustering regime): the run stays within the overlap bound and cools to the
    driven state; the MF steady state is only an order-of-magnitude reference here."""
    sc = scene(**{"collision.normal_restitution": 0.1, "protocol.duration": 4.0})
    r = sim.run(sc)
    t_eq = float(steady_state(sc.meanfield_params, "paper").T_tr_eq)
    assert r.info["max_overlap"] < sim.MAX_OVERLAP
    assert np.all(np.isfinite(r.T_tr))
    assert 0.2 < np.mean(r.T_tr[-3:]) / t_eq < 5.0


def test_time_step_too_large_is_refused():
    with pytest.raises(ParameterError, match="steps_per_contact"):
        sim.run(scene(**{"numerics.steps_per_contact": 3}))
    with pytest.raises(ParameterError, match="steps_per_contact.*normal_restitution"):
        sim.run(scene(**{"numerics.steps_per_contact": 6, "collision.normal_restitution": 0.1}))


def test_contact_too_soft_stops_with_cause():
    with pytest.raises(sim.SimulationError, match="contact_time"):
        sim.run(scene(**{"numerics.contact_time": 0.2}))


def test_float32_is_refused_with_reason():
    with pytest.raises(ParameterError, match="float64"):
        sim.run(scene(**{"numerics.dtype": "float32"}))


def test_dense_elastic_gas_phi_07():
    """phi = 0.7 (chi = 7.7, nu ~ 24): the engine keeps the energy and the overlap bound.

    The scene is the elastic smooth gas of the equilibration itself, so the equilibration is
    skipped (it would repeat the run): the run starts from the
    lattice and is checked from its first step."""
    r = sim.run(elastic(-1.0, **{"particles.area_fraction": 0.7, "protocol.duration": 0.5,
                                 "protocol.equilibration_time": 0.0, "protocol.sample_interval": 0.05}))
    e = total_energy(r)
    assert np.max(np.abs(e / e[0] - 1.0)) < 1e-3
    assert r.info["max_overlap"] < sim.MAX_OVERLAP
    assert 2.0 * r.collisions[-1] / N > 7.0  # ~24 collisions per particle per time unit


# ------------------------------------------------------------------ dilute driven steady state


def _block_mean_err(x, blocks=4):
    b = np.array_split(np.asarray(x), blocks)
    m = np.array([np.mean(v) for v in b])
    return float(np.mean(m)), float(np.std(m, ddof=1) / math.sqrt(blocks))


def _dilute(rtm, n_tc):
    """phi = 0.05, N = 1000, r_n = 0.95, mu = inf, started at the MF steady state (T_tr from the
    lattice, T_rot through initial_spin_temperature: the smooth equilibration keeps spins), so
    there is no transient to discard beyond t_c / 2. Returns (run, steady state, MF T_tr with
    the (1 - 1/N) driving power, t_c)."""
    base = load_scene("dilute").replace(**{
        "particles.N": 1000, "collision.max_tangential_restitution": rtm, "collision.normal_restitution": 0.95,
        "collision.friction": "inf",
    })
    ss = steady_state(base.meanfield_params, "constant")
    t_c = float(ss.t_c)
    t_eq = float(ss.T_tr_eq) * (1.0 - 1.0 / 1000) ** (2.0 / 3.0)  # T_eq ~ (driving power)^(2/3)
    over = {
        "protocol.initial_temperature": t_eq, "protocol.initial_spin_temperature": float(ss.R) * t_eq,
        "protocol.equilibration_time": 2.0 / float(ss.omega),
        "protocol.duration": n_tc * t_c, "protocol.sample_interval": t_c / 20, "numerics.chunk_time": t_c,
    }
    return sim.run(base.replace(**over)), ss, t_eq, t_c


N_TC = 20 if FULL else 3


@pytest.mark.physics
@pytest.mark.parametrize("rtm", [-1.0, 0.4])
def test_dilute_steady_state_matches_mean_field(rtm):
    """phi = 0.05, N = 1000, r_n = 0.95, mu = inf: molecular chaos holds, so T_tr and R follow the
    MF closed form (constant closure) with the driving power m xi0^2 (1 - 1/N).

    Averages over t >= t_c / 2 in 4 blocks (block errors underestimate the correlated noise
    of T_tr, correlation time ~ t_c, by up to ~sqrt(2): covered by the 3 sigma). Systematic
    allowances: T_tr 2% (nu t_n ~ 0.25%, non-Gaussian corrections ~1%); R 5%: event-driven
    runs sit 2-3% below B/C (docs/physics.md#beyond-the-mean-field) and near-grazing soft contacts return r_t below
    r_t^m (benchmarks/contact: <r_t> = 0.386 instead of 0.4 at g t_n / d = 0.01, i.e. R -2%).
    CI runs 3 t_c, ROUGHGAS_FULL=1 20 t_c.
    """
    r, ss, t_eq, t_c = _dilute(rtm, N_TC)
    keep = r.t >= 0.5 * t_c
    T, T_err = _block_mean_err(r.T_tr[keep])
    assert abs(T - t_eq) < 3 * T_err + 0.02 * t_eq, (T, T_err, t_eq)
    assert r.info["max_overlap"] < sim.MAX_OVERLAP
    if rtm == -1.0:
        assert np.all(r.T_rot == 0.0)
    else:
        R, R_err = _block_mean_err((r.T_rot / r.T_tr)[keep])
        assert abs(R - float(ss.R)) < 3 * R_err + 0.05 * float(ss.R), (R, R_err, float(ss.R))
