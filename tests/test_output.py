"""Tests of roughgas.output: the blocking error of a correlated mean, and the run directory."""

import json
import math

import numpy as np
import pytest
from scipy.signal import lfilter

from roughgas import meanfield as mf
from roughgas.io import read_csv
from roughgas.output import (
    RELIABLE_SPAN,
    RunResult,
    autocorrelation_time,
    blocked_mean,
    blocked_ratio,
    driven_meanfield_params,
    measured_steady_state,
    write_run,
)
from roughgas.scenes import load_scene


def ar1(rng, a, shape):
    """AR(1) series x_t = a x_{t-1} + sqrt(1 - a^2) e_t along the last axis, stationary, unit variance."""
    e = rng.standard_normal(shape) * math.sqrt(1.0 - a * a)
    x0 = rng.standard_normal(shape[:-1])
    e[..., 0] = x0  # start in the stationary distribution
    return lfilter([1.0], [1.0, -a], e, axis=-1)


def ar1_var_of_mean(a, n):
    """Exact variance of the mean of n consecutive samples of the unit-variance AR(1) series."""
    return ((1 + a) / (1 - a) - 2 * a * (1 - a**n) / (n * (1 - a) ** 2)) / n


def test_blocking_error_matches_ar1_variance_of_mean():
    # a = 0.9: 2 tau_int = (1 + a)/(1 - a) = 19, so the naive error sd/sqrt(n) is 4.4 times too small.
    rng = np.random.default_rng(1)
    a, n, M = 0.9, 2**14, 200
    x = ar1(rng, a, (M, n))
    ests = [blocked_mean(row) for row in x]
    exact = ar1_var_of_mean(a, n)
    # The closed form is itself right for this generator: the scatter of the M means has a
    # relative standard error sqrt(2/(M-1)) = 10% in variance; 3 sigma.
    assert np.var([e.mean for e in ests], ddof=1) / exact == pytest.approx(1.0, abs=0.3)
    # Blocking: each err^2 has relative sd ~ sqrt(2 / blocks) ~ 18% (64 blocks), so the mean over
    # 200 series is within ~1.3%; the blocks of B = 256 samples carry a known downward bias
    # 2a / (B (1 - a^2)) = 3.7%. Tolerance 0.90..1.04 covers bias plus 3 sigma.
    ratio = np.mean([e.err**2 for e in ests]) / exact
    assert 0.90 < ratio < 1.04, ratio
    assert all(e.reliable for e in ests)
    naive = np.mean(np.var(x, axis=1, ddof=1) / n)
    assert naive / exact < 0.1  # the test can tell a correlated estimate from a naive one


def test_autocorrelation_time_of_ar1():
    # tau_int = (1 + a) / (2 (1 - a)) = 4.5 samples for a = 0.8. Sokal's window W >= 5 tau cuts
    # the tail sum a^W/(1-a) at relative bias a^23 ~ 0.6%; the statistical error of tau from
    # 2^16 samples is ~ sqrt(2 (2W+1) / n) ~ 4% (Sokal). Tolerance 12% = 3 sigma.
    x = ar1(np.random.default_rng(5), 0.8, (2**16,))
    assert autocorrelation_time(x) == pytest.approx(4.5, rel=0.12)


def test_short_series_fall_back_to_autocorrelation_time():
    # n = 64 samples with 2 tau_int = 9: (nearly always) no blocking level qualifies and the
    # error comes from tau_int. Against the exact variance of the mean over 400 series the
    # estimate is still biased low for so short a series (the window truncates a noisy
    # autocorrelation of a series only ~7 correlation times long): measured 0.62-0.68 over
    # seeds, statistical error of the 400-series mean ~4%; the naive error would give 0.11 (1/9).
    # Accept 0.5..1.1; such series are flagged unreliable (n < 50 tau_int).
    rng = np.random.default_rng(6)
    a, n = 0.8, 64
    x = ar1(rng, a, (400, n))
    ests = [blocked_mean(row) for row in x]
    fallback = [e for e in ests if e.block_size == 0]
    assert len(fallback) > 0.8 * len(ests)
    assert np.mean([e.reliable for e in fallback]) < 0.1  # tau_int is rarely estimated below n / 50
    ratio = np.mean([e.err**2 for e in ests]) / ar1_var_of_mean(a, n)
    assert 0.5 < ratio < 1.1, ratio


def test_blocking_white_noise_is_the_naive_error():
    rng = np.random.default_rng(2)
    x = 3.0 + 2.0 * rng.standard_normal(4096)
    e = blocked_mean(x)
    # Uncorrelated samples: err = sd / sqrt(n) = 2 / 64; the error of a blocking estimate with
    # >= 64 blocks is <= 1/sqrt(2*63) = 9% (and the level may be coarser); allow 30%.
    assert e.err == pytest.approx(2.0 / 64.0, rel=0.3)
    assert e.mean == pytest.approx(3.0, abs=4 * 2.0 / 64.0)


def test_blocked_ratio_error_matches_monte_carlo():
    # R = mean(num)/mean(den) with num = 0.3 den + AR(1) noise: delta-method error against the
    # scatter of R over independent series (relative standard error of that variance 10%).
    rng = np.random.default_rng(3)
    a, n, M = 0.8, 2**13, 200
    den = 2.0 + 0.2 * ar1(rng, a, (M, n))
    num = 0.3 * den + 0.05 * ar1(rng, a, (M, n))
    ests = [blocked_ratio(p, q) for p, q in zip(num, den)]
    scatter = np.var([e.mean for e in ests], ddof=1)
    ratio = np.mean([e.err**2 for e in ests]) / scatter
    assert ratio == pytest.approx(1.0, abs=0.3)
    assert np.mean([e.mean for e in ests]) == pytest.approx(0.3, abs=4 * math.sqrt(scatter / M))


def test_theory_uses_momentum_conserving_driving():
    # T_tr^eq ~ (m xi0^2)^{2/3}: removing the mean kick multiplies the input by (1 - 1/N).
    scene = load_scene("demo").replace(**{"particles.N": 16})
    plain = mf.steady_state(scene.meanfield_params, "paper")
    driven = mf.steady_state(driven_meanfield_params(scene), "paper")
    assert float(driven.T_tr_eq) == pytest.approx(float(plain.T_tr_eq) * (15 / 16) ** (2 / 3), rel=1e-12)
    assert float(driven.R) == pytest.approx(float(plain.R), rel=1e-12)


def fake_result(scene, rng, S=201):
    """Synthetic run (not an engine): exponential approach to the MF steady state plus AR(1) noise."""
    ss = mf.steady_state(driven_meanfield_params(scene), "paper")
    t = np.linspace(0.0, scene.protocol.duration, S)
    relax = np.exp(-t / float(ss.t_c))
    T_tr = float(ss.T_tr_eq) + (1.0 - float(ss.T_tr_eq)) * relax + 0.01 * ar1(rng, 0.5, (S,))
    T_rot = float(ss.T_rot_eq) * (1 - relax) + 0.005 * ar1(rng, 0.5, (S,))
    coll = np.cumsum(np.full(S, 100.0)) - 100.0
    info = {"engine": "fake", "seed": 7, "wall_s": 1.5, "compile_s": 0.5, "particle_steps_per_s": 1e6,
            "dt": 1e-3, "steps": 1000, "t_n": 0.02, "k_n": 1e4, "gamma_n": 1.0, "k_t": 1e3, "N": scene.particles.N,
            "observables": {"T_tr_local": T_tr * 0.98}}
    return RunResult(t, T_tr, T_rot, coll, info), ss


def test_write_run_files(tmp_path):
    scene = load_scene("demo")
    result, ss = fake_result(scene, np.random.default_rng(4))
    meta = write_run(tmp_path / "run", scene, result)
    cols = read_csv(tmp_path / "run" / "temperatures.csv")
    assert list(cols) == ["t", "T_tr", "T_rot", "collisions", "T_tr_local"]
    np.testing.assert_allclose(cols["T_tr"], result.T_tr, rtol=1e-15)  # %.17g round-trips float64
    on_disk = json.loads((tmp_path / "run" / "meta.json").read_text())
    assert on_disk["scene"]["collision"]["friction"] == 0.5
    for key in ("scene", "contact", "seed", "version", "wall_s", "compile_s", "particle_steps_per_s", "steady", "theory"):
        assert key in on_disk, key
    for key in ("T_tr", "T_tr_err", "T_rot", "T_rot_err", "R", "R_err", "T_tr_local", "T_tr_local_err"):
        assert math.isfinite(on_disk["steady"][key]), key
    assert set(on_disk["theory"]) >= {"constant", "paper"}
    assert on_disk["contact"]["k_n"] == 1e4
    # Second half of a series that relaxed (t_c ~ 1 << duration) to T_eq plus noise of sd 0.01:
    # the mean is T_eq within a few errors (the relaxation tail exp(-5/t_c) is negligible).
    s = on_disk["steady"]
    assert abs(s["T_tr"] - float(ss.T_tr_eq)) < 5 * s["T_tr_err"] + 1e-3
    assert s["window"][0] == pytest.approx(scene.protocol.duration / 2)
    # 100 pair collisions per sample interval duration/200, each counting for two particles
    assert s["collision_frequency"] == pytest.approx(2 * 100.0 / (scene.particles.N * scene.protocol.duration / 200))
    png = (tmp_path / "run" / "temperatures.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert meta["steady"]["T_tr"] == s["T_tr"]


def _constant_rt_cooling(r_n, r_t, phi, q=0.4):
    """Homogeneous cooling of the constant-r_t theory in closed form (docs/physics.md#free-cooling,
    the MF equations at xi0 = 0): rho_hcs the positive root of B rho^2 + (2C - A) rho - 2B = 0 and
    Haff's coefficient k = G (A - B rho_hcs), G = 4 n chi sqrt(pi) (sigma = m = 1)."""
    eta = q * (1 + r_t) / (2 * (1 + q))
    A = (1 - r_n**2) / 4 + eta * (1 - eta) / 2
    B, C = eta**2 / (2 * q), eta / (2 * q) * (1 - eta / q)
    b = 2 * C - A
    rho = (-b + math.sqrt(b * b + 8 * B * B)) / (2 * B)
    n, chi = 4 * phi / math.pi, (1 - 7 * phi / 16) / (1 - phi) ** 2
    return rho, 4 * n * chi * math.sqrt(math.pi) * (A - B * rho)


def test_free_cooling_run_directory_shows_haff_law(tmp_path):
    # xi0 = 0 used to end in ZeroDivisionError (T_tr / T_tr^eq with T^eq = 0). Now: no steady
    # state (null, with the reason), the homogeneous cooling state and Haff's law instead.
    scene = load_scene("dilute").replace(**{"driving.xi0": 0.0, "collision.friction": math.inf})
    c = scene.collision
    rho, k = _constant_rt_cooling(c.normal_restitution, c.max_tangential_restitution, scene.particles.area_fraction)
    # The README quotes 0.548 at the paper's point (r_n = 0.95, <r_t> = 0.363); the closed form gives it too.
    assert _constant_rt_cooling(0.95, 0.3626, 0.34)[0] == pytest.approx(0.548, abs=1e-3)
    # A synthetic run already in the cooling state: T_tr on Haff's law, T_rot = rho T_tr, 0.5% noise.
    rng = np.random.default_rng(8)
    t = np.linspace(0.0, 20.0, 201)
    T_tr = 1.0 / (1.0 + 0.5 * k * t) ** 2 * (1 + 0.005 * rng.standard_normal(t.size))
    T_tr[0] = 1.0
    T_rot = rho * T_tr
    result = RunResult(t, T_tr, T_rot, np.cumsum(np.full(t.size, 10.0)), {"engine": "fake", "N": 1024})
    meta = write_run(tmp_path / "cool", scene, result)
    on_disk = json.loads((tmp_path / "cool" / "meta.json").read_text())
    assert on_disk["steady"] is None and "free cooling" in on_disk["steady_note"]
    hc = on_disk["theory"]["constant"]
    # Closed form against the code's bisection: 1e-12; k: the same formula, rounding only.
    assert hc["R_hcs"] == pytest.approx(rho, rel=1e-12)
    assert hc["k"] == pytest.approx(k, rel=1e-12)
    assert hc["t_0"] == pytest.approx(2.0 / k, rel=1e-12)  # T_tr(0) = 1
    # The MF curve (an ODE solve from the run's first sample) is Haff's law here: the data sit
    # on it to the noise (0.5% per sample, ~0.05% for the mean over 100 samples; 5 sigma).
    r = hc["sim_over_theory"]
    assert r["T_tr"] == pytest.approx(1.0, abs=5 * max(r["T_tr_err"], 5e-4))
    assert r["R"] == pytest.approx(1.0, abs=5 * max(r["R_err"], 5e-4))
    assert hc["T_tr_end"] == pytest.approx(1.0 / (1.0 + 10.0 * k) ** 2, rel=1e-6)  # solver rtol 1e-8
    assert meta["theory"] == on_disk["theory"]
    assert (tmp_path / "cool" / "temperatures.png").read_bytes()[:4] == b"\x89PNG"


def test_temperatures_csv_says_what_it_holds(tmp_path):
    from roughgas.io import read_csv_header

    scene = load_scene("demo")
    result, _ = fake_result(scene, np.random.default_rng(9))
    write_run(tmp_path / "run", scene, result)
    cols, header = read_csv_header(tmp_path / "run" / "temperatures.csv")
    assert header["units"]["T_tr"] == "energy" and "cumulative" in header["units"]["collisions"]
    assert "demo" in header["roughgas"]
    # The plot names its scale and shows a legend on both panels (checked on the figure itself).
    from roughgas.plotting import rescaled_temperature_figure

    s = dict(t=result.t, T_tr=result.T_tr, T_rot=result.T_rot, T_tr_eq=1.0, T_rot_eq=0.5, t_c=1.0, label="x")
    fig = rescaled_temperature_figure([s], title="t", scale_note="$T^{eq}$: MF paper closure",
                                      steady={"window": (5.0, 10.0), "T_tr": (1.0, 0.01), "T_rot": (0.5, 0.01)})
    assert all(ax.get_legend() is not None for ax in fig.axes)
    assert "paper closure" in fig._suptitle.get_text()


def test_reliable_flag_and_the_duration_that_would_be_reliable():
    # AR(1) samples with a = 0.7 (tau_int = (1 + a) / (2 (1 - a)) = 2.83 samples, the demo's T_tr
    # over a 5-unit window at sample_interval 0.1). A long run (window of 1000 samples) estimates tau_int within ~10%
    # (Sokal: sqrt(2 (2W + 1) / n) ~ 9%; 25% = 3 sigma) and so the duration that makes the
    # window span 50 tau_int: 2 x 50 x 0.283 = 28.3 (the window is the run's second half).
    t = np.arange(2001) * 0.1
    T = 1.0 + 0.01 * ar1(np.random.default_rng(11), 0.7, (2, t.size))
    s = measured_steady_state(RunResult(t, T[0], 0.3 + 0.3 * (T[1] - 1.0), np.arange(t.size, dtype=float), {}))
    assert s["correlation_time"]["T_tr"] == pytest.approx(0.283, rel=0.25)
    assert s["reliable_duration"] == pytest.approx(2 * RELIABLE_SPAN * 0.283, rel=0.25)
    assert s["reliable"] and s["window_correlation_times"] > RELIABLE_SPAN
    # The demo's old duration 10 (a window of 50 samples, ~18 tau_int) is flagged unreliable.
    short = measured_steady_state(RunResult(t[:101], T[0, :101], T[1, :101], np.arange(101.0), {}))
    assert not short["reliable"] and short["window_correlation_times"] < RELIABLE_SPAN
    assert short["reliable"] == all(short["reliable_each"].values()) and set(short["reliable_each"]) == {"T_tr", "T_rot", "R"}
    # At 200 samples per window (70 tau_int) the error is right: the mean
    # squared error estimate over 400 series is within 10% of the exact variance of the mean
    # (measured 0.94; its statistical error ~3%), and nearly all are flagged reliable (measured 91%).
    a, n = 0.7, 201
    ests = [blocked_mean(row) for row in ar1(np.random.default_rng(0), a, (400, n))]
    assert np.mean([e.err**2 for e in ests]) / ar1_var_of_mean(a, n) == pytest.approx(1.0, abs=0.1)
    assert np.mean([e.reliable for e in ests]) > 0.8
