"""Tests of the event-driven hard-disc engine (``roughgas.ed``, kernel ``roughgas.ed_kernel``).

References: conservation laws (elastic gas), the collision rule of ``roughgas.collision``
(an independent JAX implementation), the Maxwell distribution, Enskog's collision frequency
with the package's chi(phi), and DSMC (``roughgas.dsmc``, a second engine) for the dilute
driven gas. The physics checks run at reduced size in CI (``ROUGHGAS_FULL=1``: full size).
"""

import json
import math

import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from roughgas import dsmc, ed
from roughgas import ed_kernel as K
from roughgas._validate import ParameterError
from roughgas.collision import CollisionRule, collide
from roughgas.meanfield import pair_correlation
from roughgas.output import blocked_mean, blocked_ratio, measured_steady_state, steady_window
from roughgas.scenes import load_scene
from roughgas.initial import lattice

from conftest import FULL


def _gas(N, phi, seed=0, spins=0.0):
    """Lattice positions and Gaussian velocities (zero momentum, T = 1), spins of variance ``spins``."""
    box = math.sqrt(N * math.pi / 4.0 / phi)
    rng = np.random.default_rng(seed)
    pos = np.array(lattice(N, box, 1.0))
    vel = rng.standard_normal((N, 2))
    vel -= vel.mean(axis=0)
    w = math.sqrt(spins) * rng.standard_normal(N)
    return box, pos, vel, w


def _advance(pos, vel, w, targets, box, *, r_n=1.0, rtm=-1.0, mu=math.inf, xi0=0.0, kick_rate=0.0, kick_mode=0,
             kick_dt=0.0, tc=0.0, log=None, seed=1, next_kick=math.inf, index_type=None):
    counts = np.zeros(len(K.COUNT_NAMES), np.int64)
    st = np.zeros(1)
    age = np.full(len(pos), math.inf)
    out, _, _ = K.advance(pos, vel, w, age, np.asarray(targets, float), box=box, sigma=1.0, mass=1.0, q=0.4, r_n=r_n,
                          rtm=rtm, mu=mu, tc=tc, xi0=xi0, kick_rate=kick_rate, kick_mode=kick_mode, kick_dt=kick_dt,
                          base=seed, counter=0, next_kick=next_kick, local_cells=4, counts=counts, stats=st, log=log,
                          index_type=index_type)
    return out, dict(zip(K.COUNT_NAMES, counts)), st[0]


@pytest.mark.parametrize("mu", [math.inf, 0.3])
def test_each_collision_equals_the_collision_rule(mu):
    """Every logged collision's post-collision velocities and spins equal roughgas.collision.collide
    applied to the logged pre-collision state and normal. Both compute the same float64 expression;
    the JAX side may fuse/reorder, so agreement to 1e-12 (about 1e4 ulp of O(1) values) is round-off."""
    box, pos, vel, w = _gas(400, 0.3, seed=3, spins=4.0)
    log = np.zeros((3000, K.LOG_COLUMNS))
    _, counts, _ = _advance(pos, vel, w, [6.0], box, r_n=0.8, rtm=0.4, mu=mu, log=log)
    n = min(counts["collisions"], len(log))
    assert n > 1000
    L = log[:n]
    rule = CollisionRule(0.8, 0.4, mu, 0.4)
    v1, v2, w1, w2, _ = collide(rule, jnp.asarray(L[:, 4:6]), jnp.asarray(L[:, 6:8]), jnp.asarray(L[:, 8]),
                                jnp.asarray(L[:, 9]), jnp.asarray(L[:, 2:4]), radius=0.5, mass=1.0)
    got = np.concatenate([L[:, 10:12], L[:, 12:14], L[:, 14:15], L[:, 15:16]], axis=1)
    want = np.concatenate([np.asarray(v1), np.asarray(v2), np.asarray(w1)[:, None], np.asarray(w2)[:, None]], axis=1)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    # the normal is a unit vector and the pair approached (g . n > 0) at every logged contact
    np.testing.assert_allclose(np.hypot(L[:, 2], L[:, 3]), 1.0, atol=1e-14)
    assert np.all(np.sum((L[:, 4:6] - L[:, 6:8]) * L[:, 2:4], axis=1) > 0)
    # the contact is at |r| = sigma up to the round-off of the contact time (no overlaps)
    assert np.max(np.abs(L[:, 18])) < 1e-12


@pytest.mark.parametrize("rtm", [-1.0, 1.0])
def test_elastic_gas_conserves_energy_and_momentum_without_overlaps(rtm):
    """r_n = 1 with r_t = -1 (smooth) or +1 (perfectly rough) conserves the kinetic energy
    (translational + rotational) exactly: over 100 collisions per disc the relative drift stays
    at round-off (1e-12: ~1e4 ulp; each collision adds ~1 ulp of error). Momentum: the impulses are
    exactly opposite, so sum v changes only by round-off (1e-11 on |sum v| ~ sqrt(N)). No pair
    ever overlaps: the minimum distance at every sample >= sigma (1 - 1e-12)."""
    N = 1000
    box, pos, vel, w = _gas(N, 0.34, seed=1, spins=4.0 if rtm > 0 else 0.0)
    I = 0.4 * 0.25

    def energy():
        return 0.5 * np.sum(vel**2) + 0.5 * I * np.sum(w**2)

    E0, P0 = energy(), vel.sum(axis=0).copy()
    total = {"collisions": 0, "overlap_corrections": 0}
    worst = 0.0
    d_min = math.inf
    while total["collisions"] < 50 * N:  # 2 discs per collision: 100 collisions per disc
        _, c, ov = _advance(pos, vel, w, [2.0], box, rtm=rtm)
        total["collisions"] += c["collisions"]
        total["overlap_corrections"] += c["overlap_corrections"]
        worst = max(worst, ov)
        d_min = min(d_min, K.min_distance(pos, box))
    assert abs(energy() / E0 - 1.0) < 1e-12
    np.testing.assert_allclose(vel.sum(axis=0), P0, atol=1e-11)
    assert total["overlap_corrections"] == 0
    assert worst < 1e-12
    assert d_min >= 1.0 - 1e-12


def test_overflowing_lists_are_rebuilt_with_more_room(monkeypatch):
    """Neighbour lists with room for 2 discs overflow at once (they hold ~5 at phi = 0.34): every
    list is then rebuilt with doubled room (counted in full_rebuilds) and the elastic gas stays
    exact: energy to round-off (1e-12, as above), no overlap, the minimum distance >= sigma (1 - 1e-12)."""
    monkeypatch.setattr(K, "LIST_ROOM", 2)
    N = 400
    box, pos, vel, w = _gas(N, 0.34, seed=2)
    E0 = 0.5 * np.sum(vel**2)
    _, c, ov = _advance(pos, vel, w, [1.0, 8.0], box)
    assert c["full_rebuilds"] >= 1
    assert c["collisions"] > 5 * N  # ~12 collisions per disc
    assert abs(0.5 * np.sum(vel**2) / E0 - 1.0) < 1e-12
    assert c["overlap_corrections"] == 0 and ov < 1e-12
    assert K.min_distance(pos, box) >= 1.0 - 1e-12


def test_the_calendar_holds_events_of_any_horizon():
    """A gas at rest has no event (every pending time infinite): the loop still reaches its
    targets, with nothing counted. One disc moving at v = 1e-3 through the resting dilute gas
    (phi = 0.05: 3 sigma gaps, it moves 2 sigma) has one event, leaving its skin of radius s at
    t = s / v (~1.6e3 time units, ~1e4 mean free times of a moving gas): exactly one list
    rebuild, no collision, and it ends where straight flight puts it (round-off of a few
    additions: 1e-12)."""
    N = 64
    box, pos, vel, w = _gas(N, 0.05, seed=3)
    vel[:] = 0.0
    _, c, _ = _advance(pos, vel, w, [1.0, 2.0], box)
    assert c["predictions"] == N and all(c[k] == 0 for k in c if k != "predictions")
    s = K.skin_radius(N, box, 1.0)
    assert 1000.0 < s / 1e-3 < 2000.0
    vel[0] = (1e-3, 0.0)
    start = pos[0].copy()
    _, c, _ = _advance(pos, vel, w, [1000.0, 2000.0], box)
    assert c["list_rebuilds"] == 1 and c["collisions"] == 0
    np.testing.assert_allclose(pos[0], (start + (2.0, 0.0)) % box, atol=1e-12)


def test_short_and_long_indices_run_the_same_trajectory():
    """The kernel's lists and links are int16 where their slots fit (N + calendar buckets < 2^15)
    and int32 beyond: a driven inelastic rough gas run both ways processes the same events with the
    same arithmetic, so it ends bit for bit equal (differences exactly 0) with equal counts."""
    assert K._index_type(11025, 160.0, 1.0, 0.6) is np.int16 and K._index_type(40000, 305.0, 1.0, 0.6) is np.int32
    N = 400
    box, pos, vel, w = _gas(N, 0.34, seed=5, spins=1.0)
    runs = []
    for ity in (np.int16, np.int32):
        p, v, s = pos.copy(), vel.copy(), w.copy()
        out, c, _ = _advance(p, v, s, [1.0, 3.0], box, r_n=0.8, rtm=0.4, mu=0.5, xi0=1.0, kick_rate=200.0, tc=1e-3,
                             next_kick=0.0, index_type=ity)
        runs.append((p, v, s, out["T_tr"], c))
    (p0, v0, s0, t0, c0), (p1, v1, s1, t1, c1) = runs
    assert c0 == c1 and c0["collisions"] > 3 * N and c0["kicks"] > 400  # ~4 collisions per disc, ~600 kicks
    assert np.array_equal(p0, p1) and np.array_equal(v0, v1) and np.array_equal(s0, s1) and np.array_equal(t0, t1)


@pytest.fixture(scope="module")
def equilibrium_034():
    """An elastic smooth gas at phi = 0.34 run for 40 time units (~120 collisions per disc) after 10 to forget the lattice."""
    N = 2000
    box, pos, vel, w = _gas(N, 0.34, seed=7)
    _advance(pos, vel, w, [10.0], box)
    T = 0.5 * np.sum(vel**2) / N
    out, c, _ = _advance(pos, vel, w, np.arange(1, 41) * 1.0, box)
    return dict(N=N, T=T, counts=c, duration=40.0, vel=vel, out=out)


def test_velocities_are_maxwellian(equilibrium_034):
    """Each velocity component ~ N(0, T/m) in equilibrium: KS test of the 2N components (p > 1e-3:
    a true Maxwellian fails it once in 1000) and the kurtosis <v_x^4>/<v_x^2>^2 = 3 within 5
    standard errors (the error of the sample kurtosis is sqrt(24/n) ~ 0.08 for n = 4000)."""
    d = equilibrium_034
    x = d["vel"].ravel() / math.sqrt(d["T"])
    assert stats.kstest(x, "norm").pvalue > 1e-3
    kurt = np.mean(x**4) / np.mean(x**2) ** 2
    assert abs(kurt - 3.0) < 5 * math.sqrt(24.0 / x.size)


def _enskog(phi, T):
    n = 4.0 * phi / math.pi
    return 2.0 * n * float(pair_correlation(phi)) * math.sqrt(math.pi * T)


@pytest.mark.physics
def test_collision_frequency_is_enskogs_at_0_34(equilibrium_034):
    """nu = 2 C / (N t) = 2 n sigma chi sqrt(pi T / m) with chi = (1 - 7 phi/16)/(1 - phi)^2 = 1.954
    at phi = 0.34 (Henderson), within 1%. 120 collisions per disc give C = 1.2e5 collisions: the
    count's relative error ~ 1/sqrt(C) ~ 0.3% (correlations between collisions raise it by ~1.5),
    and Henderson's chi is within ~0.5% of the simulated contact value at this density
    (benchmarks/ed/ measures the ratio)."""
    d = equilibrium_034
    nu = 2.0 * d["counts"]["collisions"] / (d["N"] * d["duration"])
    assert nu / _enskog(0.34, d["T"]) == pytest.approx(1.0, abs=0.01)


@pytest.mark.physics
def test_collision_frequency_is_enskogs_at_0_05():
    """As at 0.34, dilute: chi = 1.084 at phi = 0.05; 1e5 collisions (N = 2000, 400 time units):
    count error ~0.3%, so 1% is > 3 standard errors."""
    N = 2000
    box, pos, vel, w = _gas(N, 0.05, seed=2)
    _advance(pos, vel, w, [20.0], box)
    T = 0.5 * np.sum(vel**2) / N
    duration = 400.0
    _, c, _ = _advance(pos, vel, w, [duration], box)
    nu = 2.0 * c["collisions"] / (N * duration)
    assert c["collisions"] > 9e4
    assert nu / _enskog(0.05, T) == pytest.approx(1.0, abs=0.01)


def _steady(t, T_tr, T_rot, fraction=0.6):
    m = steady_window(t, fraction)
    return blocked_mean(T_tr[m]), blocked_ratio(T_rot[m], T_tr[m])


@pytest.mark.physics
def test_poisson_pair_kicks_equal_fixed_interval_kicks():
    """The Poisson pair kicks (O(1) re-predictions per kick) reach the steady state of kicking
    every disc every kick_dt (the whole calendar re-predicted per kick), within 3 combined
    standard errors in T_tr and R (phi = 0.34, r_n = 0.9, r_t^m = 0.4, mu = 0.5). The fixed kick
    interval (0.3 mean free times, a saw-tooth of 5% in T_tr: its O(h^2) effect on the steady
    state is ~1e-3) is incommensurate with the sample interval, so the samples fall at uniformly
    spread phases of the tooth and average to its mean."""
    N = 2000 if not FULL else 4000
    duration = 200.0 if not FULL else 400.0
    ts = np.arange(1, int(duration / 0.1) + 1) * 0.1
    res = {}
    for mode in (0, 1):
        box, pos, vel, w = _gas(N, 0.34, seed=11)
        _advance(pos, vel, w, [5.0], box)
        kw = dict(r_n=0.9, rtm=0.4, mu=0.5, xi0=1.0, tc=0.0, seed=5)
        mft = 1.0 / _enskog(0.34, 1.4)
        if mode == 0:
            kw.update(kick_rate=N / (2.0 * mft), next_kick=0.0)
        else:
            kw.update(kick_mode=1, kick_dt=0.3 * mft, next_kick=0.3 * mft)
        out, c, _ = _advance(pos, vel, w, ts, box, **kw)
        res[mode] = _steady(ts, out["T_tr"], out["T_rot"])
    (t0, r0), (t1, r1) = res[0], res[1]
    # The blocking errors of a 120-unit window understate the run-to-run scatter (the collective
    # flow is correlated over tens of time units): over kick seeds 5-8 of this setup the
    # difference of the two modes scattered by 0.028 in T_tr (rms) against quoted combined errors
    # of 0.008-0.013, and by 0.0045 in R against 0.0016-0.0028 (neighbour-list kernel); so the
    # errors are scaled by that measured factor, ~2.5, before the 3-sigma comparison.
    scatter = 2.5
    assert abs(t0.mean - t1.mean) < 3 * scatter * math.hypot(t0.err, t1.err), (t0, t1)
    assert abs(r0.mean - r1.mean) < 3 * scatter * math.hypot(r0.err, r1.err), (r0, r1)
    # the comparison resolves a few per cent (benchmarks/ed/kicks.json: 0.5-1.6% errors at 300 time units)
    assert math.hypot(t0.err, t1.err) / t1.mean < 0.025


def _dilute(N, duration, rtm, mu, seed):
    return load_scene("dilute").replace(**{
        "particles.N": N, "protocol.duration": duration, "protocol.seed": seed,
        "collision.max_tangential_restitution": rtm, "collision.friction": mu})


@pytest.mark.physics
@pytest.mark.parametrize("mu", [math.inf, 0.5])
def test_dilute_driven_gas_agrees_with_dsmc(mu):
    """At phi = 0.05 molecular chaos holds and the ED gas is the Enskog-Boltzmann gas DSMC
    simulates: steady T_tr within 1% and R within 1.5% of DSMC (r_n = 0.95, r_t^m = 0.4).
    The run starts from equilibrium at T = 1 and relaxes with t_c ~ 5.6: the steady window is the
    last 60% of 250 time units; blocking errors are printed (CI size: ~0.4% in T_tr, ~0.5% in R
    for each engine). DSMC runs with kick_sawtooth 0.02 (kicks of 2% of T_tr): the ED pair kicks
    at Poisson times are white noise resolved within a mean free time, and at mu = 0.5 DSMC's
    default saw-tooth of 10% moved R by 1.3% (same seed, 0.3398 +- 0.0010 against
    0.3355 +- 0.0025 at 0.02; benchmarks/ed/README.md)."""
    N = 4000 if not FULL else 11025
    duration = 250.0 if not FULL else 600.0
    r_ed = ed.run(_dilute(N, duration, 0.4, mu, 1))
    r_ds = dsmc.run(_dilute(N, duration, 0.4, mu, 2), kick_sawtooth=0.02)
    s_ed = measured_steady_state(r_ed, 0.6)
    s_ds = measured_steady_state(r_ds, 0.6)
    print(json.dumps({k: (s_ed[k], s_ed[k + "_err"], s_ds[k], s_ds[k + "_err"]) for k in ("T_tr", "R")}))
    assert s_ed["T_tr"] / s_ds["T_tr"] == pytest.approx(1.0, abs=0.01)
    assert s_ed["R"] / s_ds["R"] == pytest.approx(1.0, abs=0.015)
    assert r_ed.info["overlap_corrections"] == 0


def test_resume_continues_the_identical_trajectory(tmp_path):
    """A run stopped after two driven chunks and resumed from its checkpoint gives bitwise the
    samples of the uninterrupted run (the calendar is rebuilt from the stored state each chunk)."""
    scene = load_scene("demo").replace(**{"particles.N": 300, "protocol.duration": 2.0,
                                          "protocol.equilibration_time": 1.0, "numerics.chunk_time": 0.5})
    full = ed.run(scene)
    calls = {"n": 0}
    drive = ed.EventDriven.drive

    def stopping(self, plan, st, n):
        calls["n"] += 1
        if calls["n"] > 2:
            raise KeyboardInterrupt
        return drive(self, plan, st, n)

    ed.EventDriven.drive = stopping
    try:
        with pytest.raises(KeyboardInterrupt):
            ed.run(scene, checkpoint_dir=tmp_path)
    finally:
        ed.EventDriven.drive = drive
    resumed = ed.run(scene, checkpoint_dir=tmp_path, resume=True)
    for k in ("T_tr", "T_rot", "collisions"):
        np.testing.assert_array_equal(getattr(resumed, k), getattr(full, k))
    np.testing.assert_array_equal(resumed.info["observables"]["T_tr_local"], full.info["observables"]["T_tr_local"])
    assert full.info["kicks"] > 0 and full.info["collisions"] > 0


def test_bad_knobs_are_parameter_errors():
    """Out-of-range ED knobs and scenes the engine cannot run are ParameterErrors naming the key."""
    demo = load_scene("demo")
    with pytest.raises(ParameterError, match="ed_tc"):
        demo.replace(**{"numerics.ed_tc": -1.0})
    with pytest.raises(ParameterError, match="ed_kicks"):
        demo.replace(**{"numerics.ed_kicks": 0.0})
    with pytest.raises(ParameterError, match="float64"):
        ed.EventDriven().prepare([demo.replace(**{"numerics.dtype": "float32"})])
    with pytest.raises(ParameterError, match="3 diameters"):
        ed.EventDriven().prepare([demo.replace(**{"particles.N": 2, "particles.area_fraction": 0.5})])


def test_cli_simulate_with_the_ed_engine(tmp_path):
    """`roughgas simulate --engine ed` writes the run directory with the local temperature and the
    ED counters; the measured collision frequency sits beside Enskog's."""
    from roughgas.cli import main
    from roughgas.io import read_csv

    out = tmp_path / "run"
    assert main(["simulate", "demo", "--engine", "ed", "--N", "200", "--duration", "1", "--out", str(out)]) == 0
    cols = read_csv(out / "temperatures.csv")
    assert {"t", "T_tr", "T_rot", "collisions", "T_tr_local"} <= set(cols)
    meta = json.loads((out / "meta.json").read_text())
    assert meta["engine"] == "ed" and "collision_frequency" in meta["steady"]
    assert "enskog_collision_frequency" in meta["steady"]
    assert meta["info"]["overlap_corrections"] == 0
