"""Tests of ``roughgas theory`` (src/roughgas/cli/theory.py).

Two runs go through the installed console script in a subprocess (the real entry point:
exit status, stdout/stderr, no traceback); the rest call ``roughgas.cli.main`` in-process,
which is the same code without paying a JAX start-up per case. Reference values are the
closed forms of docs/physics.md#steady-state-and-relaxation written out here and an independent scipy integration of the
rate equations.
"""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from roughgas.cli import main
from roughgas.io import read_csv

ROUGHGAS = str(Path(sys.executable).with_name("roughgas"))
REQUIRED_KEYS = {"r_t_eff", "R", "gamma", "T_tr_eq", "T_rot_eq", "omega", "t_c", "chi"}


def closed_form(r_n=0.95, rtm=0.4, mu=0.5, phi=0.34, xi0=1.0, q=0.4):
    """The steady state of docs/physics.md#steady-state-and-relaxation at sigma = m = 1 (paper closure)."""
    if math.isinf(mu):
        r_t = rtm
    else:
        k = mu * (1 + r_n) * (1 + 1 / q)
        r_t = -1 + k * math.asinh((1 + rtm) / k)
    eta = q * (1 + r_t) / (2 * (1 + q))
    A = (1 - r_n**2) / 4 + eta * (1 - eta) / 2
    B, C = eta**2 / (2 * q), eta / (2 * q) * (1 - eta / q)
    R = q * (1 + r_t) / (1 + 2 * q - r_t)
    gamma = A - B * R
    chi = (1 - 7 * phi / 16) / (1 - phi) ** 2
    n = 4 * phi / math.pi
    T = (xi0**2 / (4 * math.sqrt(math.pi) * n * chi * gamma)) ** (2 / 3)
    omega = 2 * n * chi * math.sqrt(math.pi * T)
    return dict(r_t_eff=r_t, R=R, gamma=gamma, T_tr_eq=T, T_rot_eq=R * T, chi=chi, omega=omega,
                t_c=1 / (3 * gamma * omega), A=A, B=B, C=C, G=4 * n * chi * math.sqrt(math.pi))


def test_console_script_json_has_the_required_keys_and_values():
    proc = subprocess.run([ROUGHGAS, "theory", "--rn", "0.95", "--rtm", "0.4", "--mu", "0.5", "--phi", "0.34",
                           "--xi0", "1.0", "--json"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    out = json.loads(proc.stdout)  # one JSON object, nothing else on stdout
    assert REQUIRED_KEYS <= set(out)
    ref = closed_form()
    for k in REQUIRED_KEYS:
        # closed forms evaluated in two codes: agreement to round-off (1e-12)
        assert out[k] == pytest.approx(ref[k], rel=1e-12), k
    assert out["r_t_eff"] == pytest.approx(0.363, abs=5e-4)  # the paper's value, 3 digits


def test_console_script_bad_input_one_line_exit_2():
    proc = subprocess.run([ROUGHGAS, "theory", "--rn", "1.5"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert "normal_restitution" in lines[0] and "[0, 1]" in lines[0]
    assert "Traceback" not in proc.stderr and proc.stdout == ""


@pytest.mark.parametrize(
    "argv,words",
    [
        (["--rn", "-0.1"], ["normal_restitution", "[0, 1]"]),
        (["--rn", "nan"], ["normal_restitution", "NaN"]),
        (["--rtm", "1.2"], ["max_tangential_restitution", "[-1, 1]"]),
        (["--mu", "-1"], ["friction", "inf allowed"]),
        (["--mu", "nan"], ["friction"]),
        (["--phi", "0.95"], ["area_fraction", "0.9069"]),
        (["--phi", "0"], ["area_fraction"]),
        (["--xi0", "-1"], ["driving_amplitude"]),
        (["--xi0", "inf"], ["driving_amplitude", "not finite"]),
        (["--diameter", "0"], ["diameter"]),
        (["--mass", "-2"], ["mass"]),
        (["--q", "0"], ["inertia_factor"]),
        (["--t-end", "1", "--T0", "0"], ["T_tr0"]),
        (["--t-end", "1", "--Trot0", "-1"], ["T_rot0"]),
        (["--t-end", "-1"], ["--t-end"]),
        (["--out", "x.csv"], ["--t-end"]),
        (["--t-end", "1", "--samples", "1"], ["--samples"]),
        (["--rn", "1", "--rtm", "-1", "--t-end", "1", "--plot", "x.png"], ["--plot", "steady state"]),
        (["--xi0", "0", "--rn", "1", "--rtm", "-1", "--t-end", "1", "--plot", "x.png"], ["--plot", "Haff"]),
    ],
)
def test_bad_input_names_the_parameter(argv, words, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["theory", *argv]) == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    for w in words:
        assert w in lines[0]
    assert captured.out == "" and list(tmp_path.iterdir()) == []  # nothing written


def test_infinite_friction_and_constant_closure(capsys):
    assert main(["theory", "--mu", "inf", "--rtm", "0.3", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    ref = closed_form(rtm=0.3, mu=math.inf)
    assert out["r_t_eff"] == 0.3
    assert out["T_tr_eq"] == pytest.approx(ref["T_tr_eq"], rel=1e-12)
    # --closure constant ignores mu: the same numbers at mu = 0.5
    assert main(["theory", "--mu", "0.5", "--rtm", "0.3", "--closure", "constant", "--json"]) == 0
    out2 = json.loads(capsys.readouterr().out)
    assert out2["T_tr_eq"] == pytest.approx(ref["T_tr_eq"], rel=1e-12)


def test_text_output_lists_the_steady_state(capsys):
    assert main(["theory"]) == 0
    text = capsys.readouterr().out
    ref = closed_form()
    line = next(ln for ln in text.splitlines() if ln.split() and ln.split()[0] == "T_tr_eq")
    assert float(line.split()[1]) == pytest.approx(ref["T_tr_eq"], rel=1e-9)  # printed to 10 digits
    assert "energy" in line


def test_curves_csv_and_png(tmp_path, capsys):
    csv, png = tmp_path / "sub" / "curve.csv", tmp_path / "curve.png"
    argv = ["theory", "--rn", "0.9", "--rtm", "0.2", "--mu", "0.3", "--xi0", "0.8", "--t-end", "6",
            "--T0", "2.0", "--Trot0", "0.1", "--samples", "61", "--out", str(csv), "--plot", str(png), "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["curves"] == str(csv) and out["plot"] == str(png)
    with open(csv) as fh:
        assert fh.readline().strip() == "t,T_tr,T_rot"
    data = read_csv(csv)
    assert data["t"].shape == (61,) and data["t"][0] == 0 and data["t"][-1] == 6.0
    assert data["T_tr"][0] == pytest.approx(2.0, rel=1e-14) and data["T_rot"][0] == pytest.approx(0.1, rel=1e-13)
    # Independent engine: scipy's DOP853 on the rate equations written out here.
    ref = closed_form(0.9, 0.2, 0.3, 0.34, 0.8)
    G, A, B, C = ref["G"], ref["A"], ref["B"], ref["C"]

    def rhs(t, y):
        T, Tr = y
        return [G * (-A * T**1.5 + B * T**0.5 * Tr) + 0.64, 2 * G * (B * T**1.5 - C * T**0.5 * Tr)]

    sol = solve_ivp(rhs, (0, 6), [2.0, 0.1], method="DOP853", t_eval=data["t"], rtol=1e-12, atol=1e-14)
    # the CLI solves at the library's default rtol 1e-8: agreement to 1e-7 (global error)
    np.testing.assert_allclose(data["T_tr"], sol.y[0], rtol=1e-7)
    np.testing.assert_allclose(data["T_rot"], sol.y[1], rtol=1e-7)
    # a real PNG of the two-panel figure
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image

    img = matplotlib.image.imread(png)
    assert img.shape[0] > 100 and img.shape[1] > 200
    assert float(np.std(img[..., :3])) > 0.01  # not blank
    # atomic writes leave no temporary files behind
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == ["curve.csv", "curve.png"]


def test_free_cooling_curve_without_plot(tmp_path, capsys):
    csv = tmp_path / "cool.csv"
    assert main(["theory", "--xi0", "0", "--t-end", "50", "--samples", "61", "--out", str(csv)]) == 0  # 61: compiled above
    capsys.readouterr()
    data = read_csv(csv)
    assert np.all(np.isfinite(data["T_tr"])) and np.all(np.diff(data["T_tr"]) < 0)


def test_free_cooling_plot_follows_haffs_law(tmp_path, capsys):
    """--plot at xi0 = 0: the free-cooling figure (as of a run directory) and Haff's law."""
    csv, png = tmp_path / "cool.csv", tmp_path / "cool.png"
    assert main(["theory", "--xi0", "0", "--t-end", "500", "--samples", "61", "--out", str(csv), "--plot", str(png),
                 "--json"]) == 0
    haff = json.loads(capsys.readouterr().out)["haff"]
    data = read_csv(csv)
    t, T_tr, T_rot = data["t"], data["T_tr"], data["T_rot"]
    assert haff["t_0"] == pytest.approx(2.0 / haff["k"], rel=1e-12)  # t_0 = 2 / (k sqrt(T0)), T0 = 1
    # The integrated curve relaxes to the cooling state's ratio (a root found by bisection,
    # independently of the integration): to the solver's rtol 1e-8 (1e-6 leaves room).
    assert T_rot[-1] / T_tr[-1] == pytest.approx(haff["R_hcs"], rel=1e-6)
    # ... and then follows Haff's law: the ~2 t_0 transient while T_rot/T_tr rises from 0
    # shifts the time origin by less than t_0, i.e. by < 2 t_0 / t ~ 2% of T_tr at t = 500
    # = 115 t_0; the law itself (its k) wrong by a few % would already fail.
    assert T_tr[-1] * (1.0 + t[-1] / haff["t_0"]) ** 2 == pytest.approx(1.0, rel=0.02)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    import matplotlib.image

    assert float(np.std(matplotlib.image.imread(png)[..., :3])) > 0.01  # not blank


def test_help_states_units_and_defaults(capsys):
    with pytest.raises(SystemExit) as info:
        main(["theory", "--help"])
    assert info.value.code == 0
    text = capsys.readouterr().out
    for w in ["velocity/sqrt(time)", "default 0.95", "default 0.4", "default 0.5", "default 0.34",
              "default 2/5", "'inf' allowed", "T_rot(0) >= 0 (default 0)", "t,T_tr,T_rot", "diameter"]:
        assert w in text, w


@pytest.mark.parametrize("argv", [["theory", "--rn", "abc"], ["theory", "--closure", "nonsense"], ["simulate"]])
def test_usage_errors_are_one_line_exit_2(argv, capsys):
    # argparse's own errors (unparsable number, unknown choice, missing argument) follow the
    # same contract as ParameterError: exit status 2 and exactly one line on stderr.
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "error" in err


@pytest.mark.parametrize("t_end", ["inf", "nan"])
def test_infinite_t_end_is_one_line_without_warnings(t_end, capsys, tmp_path):
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy RuntimeWarnings (linspace to inf) would fail here
        assert main(["theory", "--t-end", t_end, "--out", str(tmp_path / "c.csv")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--t-end" in err[0] and "(0, inf)" in err[0] and "ts" not in err[0].split()


def test_output_paths_are_checked_before_any_work(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    for argv, words in [
        (["--out", str(tmp_path)], "--out"),  # a directory where a file is needed
        (["--plot", str(tmp_path / "file" / "p.png")], "--plot"),  # under a file
        (["--out", str(tmp_path / "c.csv"), "--plot", str(tmp_path / "c.csv")], "same file"),
    ]:
        assert main(["theory", "--t-end", "1", *argv]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err


def test_curve_csv_records_parameters_closure_and_units(tmp_path, capsys):
    from roughgas.io import read_csv_header

    csv = tmp_path / "c.csv"
    # 61 samples with the paper closure: the solve compiled by test_curves_csv_and_png is reused.
    assert main(["theory", "--rn", "0.9", "--xi0", "0.5", "--t-end", "6", "--samples", "61", "--out", str(csv)]) == 0
    cols, header = read_csv_header(csv)
    assert header["closure"] == "paper"
    assert header["parameters"]["rn"] == 0.9 and header["parameters"]["xi0"] == 0.5 and header["parameters"]["phi"] == 0.34
    assert header["units"] == {"t": "time", "T_tr": "energy", "T_rot": "energy"}
    assert "0.5," in csv.read_text()  # t = 0.5 written shortest, not 0.50000000000000000
