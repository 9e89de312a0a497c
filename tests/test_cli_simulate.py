"""Tests of ``roughgas simulate``: the run directory it writes, its arguments, its errors.

The plumbing is tested against a stand-in engine defined here (it records its call and
returns a synthetic RunResult); the real soft-sphere engine runs once per session on a small
scene (N = 400 at phi = 0.34, 2 samples per chunk: the compiled shape tests/test_simulate.py,
tests/test_multistep.py and tests/test_fit.py share, so the suite compiles it once) and its
files are checked for the required columns and keys.
"""

import importlib.util
import json
import math

import numpy as np
import pytest

from roughgas.cli import main
from roughgas.cli import simulate as cli_simulate
from roughgas.io import read_csv
from roughgas.output import RunResult

REQUIRED_META = ("scene", "contact", "seed", "version", "wall_s", "compile_s", "steady", "theory")
STEADY_KEYS = ("T_tr", "T_tr_err", "T_rot", "T_rot_err", "R", "R_err")


class StandIn:
    """Records the engine call; returns a synthetic run (relaxation to 2 and 0.5 plus noise)."""

    def __init__(self):
        self.calls = []

    def __call__(self, scene, *, progress=False, checkpoint_dir=None, resume=False, allow_large=False):
        self.calls.append(dict(scene=scene, progress=progress, checkpoint_dir=checkpoint_dir, resume=resume))
        pr = scene.protocol
        t = np.arange(0.0, pr.duration + 0.5 * pr.sample_interval, pr.sample_interval)
        rng = np.random.default_rng(pr.seed)
        T_tr = 2.0 - np.exp(-t) + 0.01 * rng.standard_normal(t.size)
        T_rot = 0.5 * (1 - np.exp(-t)) + 0.01 * rng.standard_normal(t.size)
        info = {"engine": "stand-in", "seed": pr.seed, "wall_s": 0.1, "compile_s": 0.0,
                "particle_steps_per_s": 1.0, "N": scene.particles.N}
        return RunResult(t, T_tr, T_rot, np.arange(t.size) * 10.0, info)


@pytest.fixture
def stand_in(monkeypatch):
    engine = StandIn()
    monkeypatch.setattr(cli_simulate, "engine_run", lambda name: engine)
    return engine


def test_overrides_and_engine_arguments(tmp_path, stand_in):
    out = tmp_path / "run"
    assert main(["simulate", "dilute", "--out", str(out), "--N", "100", "--duration", "3", "--seed", "11",
                 "--no-progress", "--resume"]) == 0
    (call,) = stand_in.calls
    s = call["scene"]
    assert (s.particles.N, s.protocol.duration, s.protocol.seed) == (100, 3.0, 11)
    assert s.numerics.stepping == "windowed"  # the default
    assert s.particles.area_fraction == 0.05  # the rest of the packaged scene is kept
    assert call["checkpoint_dir"] == str(out) and call["resume"] is True and call["progress"].enabled is False
    meta = json.loads((out / "meta.json").read_text())
    assert meta["scene"]["particles"]["N"] == 100 and meta["seed"] == 11
    # steady window: t >= 1.5, where 2 - exp(-t) has relaxed to within 0.22 of 2: mean over the
    # window is 2 - (exp(-1.5) - exp(-3))/1.5 = 1.884 within noise 0.01/sqrt(16).
    assert meta["steady"]["T_tr"] == pytest.approx(2 - (math.exp(-1.5) - math.exp(-3)) / 1.5, abs=0.02)


def test_stepping_override(tmp_path, stand_in):
    assert main(["simulate", "demo", "--out", str(tmp_path / "r"), "--stepping", "uniform", "--no-progress"]) == 0
    assert stand_in.calls[0]["scene"].numerics.stepping == "uniform"


def test_progress_defaults_to_off_when_stderr_is_not_a_terminal(tmp_path, stand_in):
    assert main(["simulate", "demo", "--out", str(tmp_path / "r"), "--duration", "1"]) == 0
    assert stand_in.calls[0]["progress"].enabled is False and stand_in.calls[0]["resume"] is False
    assert main(["simulate", "demo", "--out", str(tmp_path / "r"), "--duration", "1", "--progress"]) == 0
    assert stand_in.calls[1]["progress"].enabled is True


@pytest.mark.parametrize(
    "args, named",
    [
        (["simulate", "no-such-scene", "--out", "X"], "no-such-scene"),
        (["simulate", "demo", "--out", "X", "--N", "1"], "N"),
        (["simulate", "demo", "--out", "X", "--duration", "-1"], "duration"),
        (["simulate", "demo", "--out", "X", "--seed", "-3"], "seed"),
        (["simulate", "missing.toml", "--out", "X"], "missing.toml"),
    ],
)
def test_bad_input_exits_2_with_one_line(args, named, tmp_path, capsys, stand_in):
    args = [str(tmp_path / "X") if a == "X" else a for a in args]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and named in err[0], err
    assert not stand_in.calls


def test_bad_scene_file_names_the_key(tmp_path, capsys, stand_in):
    path = tmp_path / "bad.toml"
    path.write_text("[particles]\nN = 64\narea_fraction = 0.3\n[collision]\nnormal_restitution = 2\n"
                    "max_tangential_restitution = 0\n")
    assert main(["simulate", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "normal_restitution" in capsys.readouterr().err


def test_unknown_engine_is_one_line_with_a_suggestion(tmp_path, capsys):
    assert main(["simulate", "demo", "--out", str(tmp_path / "o"), "--engine", "dsmcc"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "'dsmc'" in err[0] and "soft" in err[0], err
    assert not (tmp_path / "o").exists()


# ------------------------------------------------------------------------------------------
# The real soft-sphere engine, once per session on a tiny scene
# ------------------------------------------------------------------------------------------

HAVE_ENGINE = importlib.util.find_spec("roughgas.simulate") is not None
SCENE = """
[particles]
N = {N}
area_fraction = {phi}
[collision]
normal_restitution = 0.9
max_tangential_restitution = 0.4
friction = 0.5
[protocol]
equilibration_time = 0.5
duration = 2.0
sample_interval = 0.05
seed = 3
[numerics]
steps_per_contact = 10
"""
# duration 2 / 20 chunks = 0.1 per chunk: 2 samples of 0.05, the shared shape (module docstring)
TINY = SCENE.format(N=400, phi=0.34)


@pytest.fixture(scope="session")
def soft_run(tmp_path_factory):
    if not HAVE_ENGINE:
        pytest.skip("roughgas.simulate (the soft-sphere engine) is not installed")
    base = tmp_path_factory.mktemp("cli_soft")
    (base / "tiny.toml").write_text(TINY)
    out = base / "run"
    rc = main(["simulate", str(base / "tiny.toml"), "--out", str(out), "--no-progress"])
    return rc, out


def test_soft_engine_run_directory(soft_run):
    rc, out = soft_run
    assert rc == 0
    cols = read_csv(out / "temperatures.csv")
    assert list(cols)[:4] == ["t", "T_tr", "T_rot", "collisions"]
    assert cols["t"][0] == pytest.approx(0.0, abs=1e-12)  # t = 0 when driving starts
    assert cols["t"][-1] == pytest.approx(2.0, abs=0.05 + 1e-9)
    assert np.all(np.diff(cols["collisions"]) >= 0)  # cumulative
    assert np.all(cols["T_tr"] > 0) and np.all(cols["T_rot"] >= 0)
    meta = json.loads((out / "meta.json").read_text())
    for key in REQUIRED_META:
        assert key in meta, key
    assert "particle_steps_per_s" in meta and meta["particle_steps_per_s"] > 0
    for key in STEADY_KEYS:
        assert math.isfinite(meta["steady"][key]), key
    assert meta["seed"] == 3 and meta["scene"]["particles"]["N"] == 400
    assert {"constant", "paper"} <= set(meta["theory"])
    for key in ("dt", "k_n", "gamma_n", "k_t"):
        assert meta["contact"][key] > 0 if key != "k_t" else meta["contact"][key] >= 0, key
    assert (out / "temperatures.png").read_bytes()[:4] == b"\x89PNG"


def _cut_after(monkeypatch, chunks):
    """Make the CLI's engine stop (as Ctrl-C would) once a checkpoint after ``chunks`` chunks is written."""
    real = cli_simulate.engine_run

    def stop(path, done):
        if done >= chunks:
            raise KeyboardInterrupt

    def patched(name):
        f = real(name)
        return lambda scene, **kw: f(scene, on_checkpoint=stop, **kw)

    monkeypatch.setattr(cli_simulate, "engine_run", patched)


def test_soft_engine_resume_of_a_run_cut_mid_run(soft_run, tmp_path, monkeypatch, capsys):
    # TINY: 20 equilibration chunks, then 20 chunks of 2 samples with a checkpoint after each;
    # cut after chunk 30 (mid-drive), resume: the samples equal the uninterrupted run's exactly
    # (same operations on the same state), and meta.json records both legs.
    rc, out = soft_run
    cut = tmp_path / "cut"
    args = ["simulate", str(out.parent / "tiny.toml"), "--out", str(cut), "--no-progress"]
    _cut_after(monkeypatch, 30)
    assert main(args) == 130
    assert "--resume" in capsys.readouterr().err
    assert not (cut / "temperatures.csv").exists() and (cut / "checkpoint.npz").is_file()
    monkeypatch.undo()
    assert main(args + ["--resume"]) == 0
    before, after = read_csv(out / "temperatures.csv"), read_csv(cut / "temperatures.csv")
    for key in ("t", "T_tr", "T_rot", "collisions", "T_tr_local"):
        np.testing.assert_array_equal(after[key], before[key], err_msg=key)
    meta = json.loads((cut / "meta.json").read_text())
    assert meta["resumed"] is True and [leg["to_chunk"] for leg in meta["legs"]] == [30, 40]
    assert meta["legs"][1]["from_chunk"] == 30 and all(leg["wall_s"] > 0 for leg in meta["legs"])
    assert meta["wall_s"] == pytest.approx(sum(leg["wall_s"] for leg in meta["legs"]))
    first = json.loads((out / "meta.json").read_text())
    assert first["resumed"] is False and len(first["legs"]) == 1


def test_resume_refusals_are_one_line_naming_out(soft_run, tmp_path, capsys):
    rc, out = soft_run
    tiny = str(out.parent / "tiny.toml")
    cases = [
        (["--resume", "--out", str(tmp_path / "empty")], "no checkpoint.npz"),
        (["--resume", "--out", str(out), "--engine", "dsmc"], "engine engine is 'soft' there, 'dsmc' now"),
        # a longer --duration is another scene (it was a broadcast traceback for DSMC)
        (["--resume", "--out", str(out), "--duration", "3"], "protocol.duration is 2.0 there, 3.0 now"),
    ]
    for extra, why in cases:
        assert main(["simulate", tiny, "--no-progress"] + extra) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and why in err[0] and "--out" in err[0], err


def test_size_guard_is_one_line_naming_the_override(tmp_path, capsys):
    # 1e12 discs: terabytes by either engine's estimate; refused before anything is allocated
    for engine in ("soft", "dsmc"):
        assert main(["simulate", "demo", "--out", str(tmp_path / "big"), "--N", str(10**12), "--engine", engine]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "GiB" in err[0] and "--force-memory" in err[0], err


def test_out_is_checked_before_the_engine_runs(tmp_path, capsys, stand_in):
    (tmp_path / "file").write_text("x")
    for out, words in ((tmp_path / "file", "existing file"), (tmp_path / "file" / "run", "not a directory")):
        assert main(["simulate", "demo", "--out", str(out)]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--out" in err[0] and words in err[0], err
    assert not stand_in.calls  # refused before compiling or running anything


HAVE_DSMC = importlib.util.find_spec("roughgas.dsmc") is not None


@pytest.mark.skipif(not HAVE_DSMC, reason="roughgas.dsmc is not installed")
def test_free_cooling_run_with_dsmc_writes_haff_law(tmp_path, capsys):
    # xi0 = 0 is a valid scene; it used to crash after the whole run (T_tr / T^eq with T^eq = 0).
    cool = SCENE.format(N=64, phi=0.2)  # DSMC: a scene of its own (N = 64, phi = 0.2)
    (tmp_path / "cool.toml").write_text(cool.replace("[protocol]", "[driving]\nxi0 = 0.0\n[protocol]"))
    out = tmp_path / "run"
    assert main(["simulate", str(tmp_path / "cool.toml"), "--out", str(out), "--engine", "dsmc", "--no-progress"]) == 0
    meta = json.loads((out / "meta.json").read_text())
    assert meta["steady"] is None and "Haff" in meta["steady_note"]
    hc = meta["theory"]["paper"]
    cols = read_csv(out / "temperatures.csv")
    # DSMC is exact for the homogeneous gas the MF theory describes; over 2 time units from
    # T = 1 the gas cools by ~(1 + t/t_0)^-2 and the measured T_tr follows the MF curve to the
    # noise of 64 particles (relative sd ~ 1/sqrt(64) = 12% per sample, ~2% over 20 samples)
    # plus the closure's known few-% offset at finite mu: 15%.
    assert cols["T_tr"][-1] < 0.8 * cols["T_tr"][0]
    assert hc["sim_over_theory"]["T_tr"] == pytest.approx(1.0, abs=0.15)
    assert 0 < hc["R_hcs"] < 1 and hc["t_0"] > 0
    assert "no steady state" in capsys.readouterr().out
    assert (out / "temperatures.png").read_bytes()[:4] == b"\x89PNG"
