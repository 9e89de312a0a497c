"""roughgas.sweep: vmapped MF grids against closed forms and single solves, device sharding, CLI."""

import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from scipy import integrate

from roughgas import ParameterError
from roughgas import sweep as S
from roughgas.meanfield import MeanFieldParams, solve

RN = np.array([0.5, 0.95])
RTM = np.linspace(-1.0, 1.0, 5)
MU = np.array([0.1, 0.5, np.inf])


def impact_average_by_quadrature(rn, rtm, mu, q=0.4):
    """<r_t> = int_0^1 min(r_t^m, r_t^C(s)) ds over the impact parameter s = b/sigma (uniform
    under molecular chaos), r_t^C(s) = -1 + mu (1 + r_n)(1 + 1/q) sqrt(1 - s^2)/s: the rule
    itself with rotation ignored in the sliding test (|g_n|/|g_ct| = cot gamma, sin gamma = s),
    integrated numerically (not the closed form the code uses)."""
    if mu == math.inf:
        return rtm
    K = mu * (1 + rn) * (1 + 1 / q)
    f = lambda s: min(rtm, -1 + K * math.sqrt(1 - s * s) / s) if s > 0 else rtm  # noqa: E731
    kink = 1 / math.sqrt(1 + ((1 + rtm) / K) ** 2)  # r_t^C(kink) = r_t^m
    val, err = integrate.quad(f, 0.0, 1.0, points=[kink], epsabs=1e-14, epsrel=1e-13, limit=200)
    assert err < 1e-12
    return val


@pytest.fixture(scope="module")
def small():
    return S.theory_grid(RN, RTM, MU, ts=np.linspace(0.0, 10.0, 11))


def test_grid_matches_closed_forms(small):
    # Independent of meanfield.steady_state and of collision.py: the paper's <r_t> by
    # quadrature of the rule over impact parameter, R = q(1+r_t)/(1+2q-r_t), the 2D gamma in the paper's printed style, and T_tr^eq = (xi0^2/(4 sqrt(pi) sigma n chi gamma))^(2/3).
    phi, q = 0.34, 0.4
    n = 4 * phi / math.pi
    chi = (1 - 7 * phi / 16) / (1 - phi) ** 2
    for i, rn in enumerate(RN):
        for j, rtm in enumerate(RTM):
            for k, mu in enumerate(MU):
                rt = impact_average_by_quadrature(rn, rtm, mu)
                R = q * (1 + rt) / (1 + 2 * q - rt)
                gamma = (1 - rn**2) / 4 + (1 + rt) * (6 - rt) / 98 - 5 * (1 + rt) ** 3 / (98 * (9 - 5 * rt))
                T_eq = (1.0 / (4 * math.sqrt(math.pi) * n * chi * gamma)) ** (2 / 3)
                # Quadrature to ~1e-13 absolute (its error estimate is asserted < 1e-12), closed
                # forms in float64: agreement to 1e-11 (r_t, R) and 1e-10 (T_tr^eq).
                assert small["r_t_eff"][i, j, k] == pytest.approx(rt, rel=1e-11, abs=1e-11)
                assert small["R"][i, j, k] == pytest.approx(R, rel=1e-11, abs=1e-11)
                assert small["T_tr_eq"][i, j, k] == pytest.approx(T_eq, rel=1e-10)


def test_grid_curves_equal_single_solves(small):
    ts = small["t"]
    for i, j, k in [(0, 0, 0), (1, 3, 2), (1, 4, 1)]:
        p = MeanFieldParams(RN[i], RTM[j], MU[k])
        c = solve(p, ts, T_tr0=1.0, T_rot0=0.0, closure="paper")
        # Same solver and tolerances; vmap steps every point with its own step sizes, so the
        # results agree to the solver's rounding, far below rtol = 1e-8.
        np.testing.assert_allclose(small["T_tr"][i, j, k], np.asarray(c.T_tr), rtol=1e-10)
        np.testing.assert_allclose(small["T_rot"][i, j, k], np.asarray(c.T_rot), rtol=1e-10, atol=1e-14)


def test_ten_thousand_points_in_seconds_without_retrace():
    rtm = np.linspace(-1, 1, 41)
    mu = np.concatenate([np.logspace(-2, 2, 40), [np.inf]])
    rn = np.linspace(0.5, 1.0, 6)  # 6 x 41 x 41 = 10086 points
    S.theory_grid(rn, rtm, mu)
    before = S.trace_counts()
    t0 = time.perf_counter()
    res = S.theory_grid(rn, rtm[::-1], mu)
    wall = time.perf_counter() - t0
    assert S.trace_counts() == before
    assert res["R"].size == 10086 and np.all(np.isfinite(res["R"]))
    # Measured ~0.01 s on 2 shared cores (closed forms under one vmap); 5 s leaves room for load.
    assert wall < 5.0


_SHARDED = r"""
import json, sys, numpy as np, jax
import roughgas
from roughgas import sweep as S
assert jax.device_count() == 2, jax.devices()
rn, rtm, mu = np.array([0.7, 0.95]), np.linspace(-1, 1, 7), np.array([0.2, np.inf])  # 28 points
ts = np.linspace(0.0, 5.0, 6)
two = S.theory_grid(rn, rtm, mu, ts=ts, n_devices=2)
one = S.theory_grid(rn, rtm, mu, ts=ts, n_devices=1)
odd = S.theory_grid(rn, rtm[:5], mu[:1], n_devices=2)  # 10 points: even; and 5 x 1 x 1 below
odd2 = S.theory_grid(rn[:1], rtm[:5], mu[:1], n_devices=2)  # 5 points: padded to 6
keys = list(S.STEADY_COLUMNS) + ["T_tr", "T_rot"]
diff = max(float(np.max(np.abs(two[k] - one[k]) / np.maximum(np.abs(one[k]), 1e-300))) for k in keys)
diff_odd = max(float(np.max(np.abs(odd2[k] - odd[k][0]) / np.maximum(np.abs(odd[k][0]), 1e-300))) for k in S.STEADY_COLUMNS)
print(json.dumps({"devices": [two["devices"], one["devices"]], "diff": diff, "diff_odd": diff_odd}))
"""


def test_sharded_over_two_cpu_devices_equals_single_device():
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    out = subprocess.run([sys.executable, "-c", _SHARDED], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["devices"] == [2, 1]
    # Each point's computation is the same on either device layout: equal to rounding.
    assert res["diff"] < 1e-12 and res["diff_odd"] < 1e-12


def test_parse_grid_and_errors():
    np.testing.assert_allclose(S.parse_grid("0:1:3", "rtm"), [0.0, 0.5, 1.0])
    np.testing.assert_allclose(S.parse_grid("0.1:10:3:log", "mu"), [0.1, 1.0, 10.0])
    assert np.isinf(S.parse_grid("0.5,inf", "mu")[1])
    with pytest.raises(ParameterError, match="--rtm"):
        S.parse_grid("0:1", "rtm")
    with pytest.raises(ParameterError, match="max_tangential_restitution"):
        S.theory_grid([0.9], [1.5], [1.0])


def test_cli_sweep_writes_tidy_csv_and_heatmap(tmp_path, capsys):
    from roughgas.cli import main
    from roughgas.io import read_csv

    out = tmp_path / "sweep.csv"
    assert main(["sweep", "--rn", "0.5,0.95", "--rtm=-1:1:5", "--mu", "0.1,0.5,inf", "--out", str(out)]) == 0
    cols = read_csv(out)
    assert len(cols["rn"]) == 2 * 5 * 3
    assert {"rn", "rtm", "mu", "R", "T_tr_eq", "t_c", "r_t_eff"} <= set(cols)
    # Tidy rows: the row (rn = 0.95, rtm = 0.5, mu = inf) has R = q(1+r)/(1+2q-r) = 2*1.5/6.5.
    row = (cols["rn"] == 0.95) & (cols["rtm"] == 0.5) & np.isinf(cols["mu"])
    assert cols["R"][row][0] == pytest.approx(3.0 / 6.5, rel=1e-12)
    assert (tmp_path / "sweep.png").stat().st_size > 1000
    capsys.readouterr()
    assert main(["sweep", "--rtm", "0:3:4", "--out", str(out)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


@pytest.mark.parametrize("argv, words", [
    (["--mu", "0:1:5:log"], "log grid needs start, stop > 0"),
    (["--mu", ","], "no values"),
    (["--rtm=0:1:0"], ">= 1"),
    (["--rn", "0.5:1.2:5"], "1.025, 1.2"),
    (["--rtm", "0:1:x"], "integer"),
])
def test_cli_grid_errors_are_specific(argv, words, tmp_path, capsys):
    from roughgas.cli import main

    assert main(["sweep", *argv, "--out", str(tmp_path / "s.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and words in err[0], err
    assert list(tmp_path.iterdir()) == []


def test_huge_grid_is_refused_before_allocating(tmp_path, capsys):
    from roughgas.cli import main

    import resource

    # 4e8 points at >= 1100 bytes each is ~410 GiB: refused in one line naming the override,
    # without building even one 3.2 GB meshgrid array (the peak RSS grows by far less).
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    assert main(["sweep", "--rtm=-1:1:20000", "--mu", "0.01:100:20000:log", "--out", str(tmp_path / "s.csv")]) == 2
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - peak < 1e6  # < 1 GiB
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "GiB" in err[0] and "--max-memory" in err[0] and "20000 x 20000" in err[0], err
    # The same request with a limit below the fixed cost is refused through the library too.
    with pytest.raises(ParameterError, match="GiB given"):
        S.theory_grid([0.9], [0.0], [1.0], max_memory=1e6)


def test_sweep_csv_records_closure_parameters_and_units(tmp_path, capsys):
    from roughgas.cli import main
    from roughgas.io import read_csv_header

    out = tmp_path / "s.csv"
    assert main(["sweep", "--rn", "0.9", "--rtm", "0,0.5", "--mu", "inf", "--phi", "0.2", "--xi0", "2",
                 "--out", str(out)]) == 0
    cols, header = read_csv_header(out)
    assert header["closure"] == "paper" and header["parameters"]["phi"] == 0.2 and header["parameters"]["xi0"] == 2.0
    assert header["units"]["T_tr_eq"] == "energy" and header["units"]["t_c"] == "time"
    assert list(cols["rtm"]) == [0.0, 0.5]
