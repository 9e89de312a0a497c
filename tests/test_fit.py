"""roughgas.fit: synthetic recovery, identifiability verdicts, error estimates, the CLI.

Synthetic data come from the MF theory itself plus multiplicative Gaussian noise of known
sigma (fixed seeds), so the fitted parameters must agree with the truth within the reported
Gauss-Newton standard errors: a 2-sigma test fails with probability ~5% per parameter for a
correct method, and the seeds are fixed, so a pass is a fact about this data, not luck that
can change. Problems share shapes (3 runs x 61 samples; 1 run x 61 samples) so each compiles
once per session.
"""

import json
import math

import numpy as np
import pytest

from roughgas import ParameterError
from roughgas import fit as F
from roughgas.collision import CollisionRule, impact_averaged_tangential_restitution
from roughgas.meanfield import MeanFieldParams

TS = np.linspace(0.0, 15.0, 61)
RNS = (0.3, 0.6, 0.95)
SIGMA = 0.01  # 1% per sample: the scatter of T for N ~ 10^4 particles
START = {"rtm": 0.0, "mu": 1.0}  # away from every truth below


def multi_rn(rtm, mu, seed):
    return [F.synthetic_run(MeanFieldParams(rn, rtm, mu), TS, sigma=SIGMA, seed=seed + k, name=f"rn{rn}")
            for k, rn in enumerate(RNS)]


def r_t_avg(rn, rtm, mu):
    return float(impact_averaged_tangential_restitution(CollisionRule(rn, rtm, mu)))


@pytest.fixture(scope="module")
def recoveries():
    truths = [(0.4, 0.2), (0.8, 0.3), (0.0, 0.1)]
    return [(truth, F.fit(multi_rn(*truth, seed=10 * i), "rtm,mu", "paper", start=START)) for i, truth in enumerate(truths)]


def test_joint_multi_rn_recovery_within_two_standard_errors(recoveries):
    for (rtm, mu), res in recoveries:
        assert res.converged, res.stop_reason
        assert res.identifiability["identifiable"], res.identifiability["summary"]
        se = res.standard_errors
        assert math.isfinite(se["rtm"]) and math.isfinite(se["mu"])
        assert abs(res.estimates["rtm"] - rtm) < 2 * se["rtm"], (rtm, res.estimates, se)
        assert abs(res.estimates["mu"] - mu) < 2 * se["mu"], (mu, res.estimates, se)
        # chi^2/dof of a correct model with the true sigma: 1 +- sqrt(2/dof) ~ 1 +- 0.07.
        assert abs(res.chi2_per_dof - 1.0) < 0.25
        # The errors are small enough to mean something (1% noise, 3 runs of 60 samples).
        assert se["rtm"] < 0.05 and se["mu"] < 0.05


def test_multi_rn_fit_at_mu_infinity_reports_the_bound():
    # Truth on the boundary (mu = inf): the estimate must be the bound itself (reported inf),
    # r_t^m recovered within 2 standard errors.
    res = F.fit(multi_rn(0.4, math.inf, seed=99), "rtm,mu", "paper", start=START)
    assert res.estimates["mu"] == math.inf and "mu" in res.at_bounds, res.estimates
    assert abs(res.estimates["rtm"] - 0.4) < 2 * res.standard_errors["rtm"]


def test_single_run_paper_closure_is_unidentified_along_constant_rt():
    rtm, mu, rn = 0.4, 0.2, 0.95
    run = F.synthetic_run(MeanFieldParams(rn, rtm, mu), TS, sigma=SIGMA, seed=3)
    res = F.fit(run, "rtm,mu", "paper", start=START)
    verdict = res.identifiability
    assert not verdict["identifiable"]
    assert len(verdict["unidentified"]) == 1
    assert "constant <r_t>" in verdict["unidentified"][0]["description"]
    # Not two precise numbers: both standard errors are infinite ...
    assert res.standard_errors["rtm"] == math.inf and res.standard_errors["mu"] == math.inf
    # ... but the identified combination <r_t> is recovered (within 2 of its standard errors).
    truth = r_t_avg(rn, rtm, mu)
    assert abs(res.r_t_eff[0] - truth) < 2 * res.r_t_eff_se[0], (res.r_t_eff, res.r_t_eff_se, truth)
    # The paper closure's rates depend on (rtm, mu) only through <r_t>: the Fisher matrix is
    # singular to rounding (its small eigenvalue ~1e-16 of the large one, far below 1e-12).
    lam = sorted(verdict["eigenvalues"])
    assert abs(lam[0]) < 1e-12 * lam[-1]


def test_second_fit_of_the_same_shape_does_not_recompile(recoveries):
    before = F.trace_counts()
    res = F.fit(multi_rn(0.2, 0.5, seed=123), "rtm,mu", "paper", start=START)
    assert F.trace_counts() == before
    assert res.converged


def test_stopping_rule_and_reported_iterations(recoveries):
    for _, res in recoveries:
        assert 0 < res.iterations < 500
        assert res.stop_reason in ("gradient norm", "relative loss change")
        assert math.isfinite(res.gradient_norm) and res.gradient_norm < 1e-3


def test_rk4_model_matches_the_adaptive_meanfield_solver(recoveries):
    # The fit integrates with fixed-step RK4 (cheap to compile); meanfield.solve (diffrax Tsit5,
    # rtol 1e-8) is the independent reference. Agreement far below the 1% noise: 1e-5 in log T.
    from roughgas.meanfield import solve

    (rtm, mu), res = recoveries[0]
    for (t, T_tr, T_rot), run in zip(res.curves(), res.problem.runs):
        p = MeanFieldParams(run.params.normal_restitution, res.estimates["rtm"], res.estimates["mu"])
        ref = solve(p, t - t[0], T_tr0=float(run.T_tr[0]), T_rot0=float(run.T_rot[0]), closure="paper")
        np.testing.assert_allclose(np.log(T_tr), np.log(np.asarray(ref.T_tr)), atol=1e-5)
        np.testing.assert_allclose(np.log(T_rot[1:]), np.log(np.asarray(ref.T_rot)[1:]), atol=1e-5)
    assert res.integration_error < 1e-4  # the step-doubling estimate agrees in order of magnitude


def test_coulomb_closure_identifies_rtm_and_mu_from_one_run():
    # The coulomb closure's rates depend on r_t^m and mu separately (sticking probability and
    # sticking coupling), so one run identifies both, unlike the paper closure.
    run = F.synthetic_run(MeanFieldParams(0.95, 0.4, 0.3), TS, sigma=SIGMA, seed=3, closure="coulomb")
    res = F.fit(run, "rtm,mu", "coulomb", start=START)
    assert res.identifiability["identifiable"], res.identifiability["summary"]
    for name, truth in (("rtm", 0.4), ("mu", 0.3)):
        assert abs(res.estimates[name] - truth) < 2 * res.standard_errors[name], (res.estimates, res.standard_errors)


def test_estimated_log_errors_match_the_noise():
    rng = np.random.default_rng(7)
    t = np.linspace(0.0, 40.0, 801)
    T = 2.0 * np.exp(-0.01 * t) * np.exp(0.02 * rng.standard_normal(t.size))  # drift + 2% i.i.d.
    sigma, g = F.estimate_log_errors(t, T)
    # 400 steady samples: the relative error of the sigma estimate is 1/sqrt(2 * 400) = 3.5%.
    assert abs(sigma / 0.02 - 1.0) < 0.11
    # i.i.d.: the statistical inefficiency is 1 up to the noise of the autocorrelation sums.
    assert g < 1.3
    # AR(1) noise with rho = 0.8 has g = (1 + rho) / (1 - rho) = 9.
    x = np.zeros(20001)
    for i in range(1, x.size):
        x[i] = 0.8 * x[i - 1] + 0.6 * rng.standard_normal()  # stationary variance 1
    t = np.arange(x.size, dtype=float)
    sigma, g = F.estimate_log_errors(t, np.exp(0.01 * x))
    assert abs(sigma / 0.01 - 1.0) < 0.05
    # Truncated sums of a noisy autocorrelation: ~10% accuracy at 10^4 samples of tau ~ 5.
    assert abs(g / 9.0 - 1.0) < 0.2


def test_bad_input_raises_parameter_error():
    run = F.synthetic_run(MeanFieldParams(0.95, 0.4, 0.5), TS, sigma=SIGMA, seed=1)
    with pytest.raises(ParameterError, match="unknown free parameter"):
        F.make_problem(run, "rtm,nope")
    with pytest.raises(ParameterError, match="closure"):
        F.make_problem(run, "rtm", closure="nonsense")
    with pytest.raises(ParameterError, match="T_tr must be"):
        F.RunData(TS, -np.ones_like(TS), np.ones_like(TS), run.params)


def test_cli_fit_writes_json_and_plot(tmp_path, capsys, monkeypatch):
    from roughgas.cli import main
    from roughgas.io import write_csv_atomic
    from roughgas.scenes import load_scene

    scene = load_scene("paper-fig3-mu0.5").replace(**{"collision.friction": 0.2})
    run = F.synthetic_run(scene.meanfield_params, TS, sigma=SIGMA, seed=5)
    write_csv_atomic(tmp_path / "run.csv", {"t": run.t, "T_tr": run.T_tr, "T_rot": run.T_rot})
    # The scene beside the CSV: fixed parameters and starting values (here r_t^m = 0, mu = 1).
    start = scene.replace(**{"collision.max_tangential_restitution": 0.0, "collision.friction": 1.0})
    (tmp_path / "run.toml").write_text(start.to_toml())
    out = tmp_path / "fit.json"
    import roughgas.plotting

    figures = []
    real_save = roughgas.plotting.save_and_close
    monkeypatch.setattr(roughgas.plotting, "save_and_close", lambda fig, path, **kw: (figures.append(fig), real_save(fig, path, **kw))[1])
    assert main(["fit", str(tmp_path / "run.csv"), "--free", "rtm,mu", "--closure", "paper", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert set(doc["estimates"]) == {"rtm", "mu"} and set(doc["standard_errors"]) == {"rtm", "mu"}
    assert doc["data"] == [str(tmp_path / "run.csv")]
    assert doc["optimizer"]["iterations"] > 0 and doc["loss"] > 0
    assert doc["identifiability"]["identifiable"] is False and doc["identifiable"] is False  # one run, paper closure
    assert doc["optimizer"]["converged"] is True  # a minimum was reached: a separate fact, explicit field
    assert "converged" not in doc  # no bare 'converged: true' beside 'unidentifiable'
    assert doc["standard_errors"]["rtm"] == "inf"
    # theta[1] is 1/(1+mu): labelled so; the covariance is inf/null where the error is inf.
    assert doc["coordinates"]["labels"] == ["rtm", "1/(1+mu)"] and doc["coordinates"]["parameters"] == ["rtm", "mu"]
    cov = doc["coordinates"]["covariance"]
    assert cov[0][0] == "inf" and cov[1][1] == "inf" and cov[0][1] is None and cov[1][0] is None
    # The scene is named by the scene, with its file.
    assert doc["scenes"] == [{"name": "run", "file": str(tmp_path / "run.toml")}]
    assert (tmp_path / "fit.png").stat().st_size > 1000
    # Log axes with plain tick labels (matplotlib's default reads 1.1x10^0 on a narrow range).
    (fig,) = figures
    labels = [t.get_text() for ax in fig.axes for t in ax.yaxis.get_ticklabels(which="both") if t.get_text()]
    assert labels and not any("times" in x or "^" in x for x in labels), labels
    text = capsys.readouterr().out
    # The +- inf comes with the reason and the remedy.
    assert "only the effective <r_t>" in text and "--closure coulomb" in text and "several r_n" in text
    # --out f.png would have overwritten the plot with the JSON: refused before fitting.
    assert main(["fit", str(tmp_path / "run.csv"), "--out", str(tmp_path / "f.png")]) == 2
    assert "overwrite" in capsys.readouterr().err and not (tmp_path / "f.png").exists()
    # Header-only and empty CSVs: one line naming the file, no traceback, no numpy warning.
    import warnings

    for text, words in (("t,T_tr,T_rot\n", "no data rows"), ("", "empty file")):
        (tmp_path / "h.csv").write_text(text)
        (tmp_path / "h.toml").write_text(start.to_toml())
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert main(["fit", str(tmp_path / "h.csv"), "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0] and "h.csv" in err[0], err
    assert main(["fit", str(tmp_path / "missing.csv"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not found" in err[0]
    assert main(["fit", str(tmp_path / "run.csv"), "--free", "rtm,zeta", "--out", str(out)]) == 2
    assert "zeta" in capsys.readouterr().err


@pytest.mark.physics
def test_fit_to_soft_sphere_simulation_recovers_rtm(full_size):
    """Fit r_t^m (mu = inf fixed) to a real `roughgas simulate` run at r_n = 0.95, r_t^m = 0.4."""
    from roughgas import simulate
    from roughgas.scenes import load_scene

    # CI: N = 400 for 30 time units, the soft-sphere shape (N = 400, phi = 0.34, 2 samples per
    # chunk) that tests/test_simulate.py and tests/test_multistep.py compile too, so this test
    # adds no simulator compilation. The fit's information grows with N x duration (independent
    # particles, samples): 400 x 30 = 12000 against the former 1000 x 15 = 15000 particle time
    # units, so its standard error is sqrt(15000 / 12000) = 1.1 times the former 0.009.
    size = ({"particles.N": 11025, "protocol.duration": 15.0, "protocol.equilibration_time": 5.0} if full_size else
            {"particles.N": 400, "protocol.duration": 30.0, "protocol.equilibration_time": 1.0, "numerics.chunk_time": 0.5})
    scene = load_scene("paper-fig1-rtm0.4").replace(**size, **{"protocol.sample_interval": 0.25})
    sim = simulate.run(scene)
    run = F.RunData(sim.t, sim.T_tr, sim.T_rot, F.driven_params(scene), name="soft")
    res = F.fit(run, "rtm", "paper")
    assert res.converged and res.identifiability["identifiable"]
    se = res.standard_errors["rtm"]
    # Tolerance: the MF theory's Gaussian closure overestimates the steady R by 2-3% even under
    # molecular chaos (docs/physics.md#beyond-the-mean-field; DSMC shows it too), and dR/dr_t = 1.43 R at r_t = 0.4, so
    # the fitted r_t^m is biased low by up to ~0.02; plus 3 standard errors of the fit (which
    # count correlated samples via the statistical inefficiency). Measured at N = 1000 x 15
    # time units: 0.394 +- 0.009 and 0.393 +- 0.009 (seeds 0, 1); at N = 400 x 30 (CI):
    # 0.421 +- 0.013 and 0.379 +- 0.009 (seeds 0, 1; load ~9), i.e. within 1.6 and 2.4 se,
    # inside the bound 0.02 + 3 se = 0.059 and 0.046.
    assert abs(res.estimates["rtm"] - 0.4) < 0.02 + 3 * se, (res.estimates, se)
    assert se < 0.05
