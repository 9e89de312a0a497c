"""Tests of the engine contract and the protocol driver (``roughgas.engines``).

The driver is tested with a toy engine defined here (an AR(1) "temperature" drawn from a
counter-based stream of the seed, no physics: the driver must not care), and the checkpoint
refusals with the real engines on tiny scenes (a refusal happens before any compilation).
"""

import json

import numpy as np
import pytest

from roughgas import ParameterError
from roughgas.engines import CHECKPOINT_NAME, DSMC, Engine, Plan, SoftSphere, engine_names, get_engine, run
from roughgas.scenes import load_scene


def _noise(seed: int, k: int) -> float:
    return np.random.default_rng([seed, k]).standard_normal()


class Toy(Engine):
    """x_{k+1} = a x_k + (1 - a) + 0.1 z_k per sample interval, z_k from (seed, k): a pure
    function of the scene, so a resumed run must reproduce the uninterrupted one exactly."""

    name = "toy"

    def __init__(self, a: float = 0.9):
        self.a = a

    def prepare(self, scenes):
        pr = scenes[0].protocol
        S = int(round(pr.duration / pr.sample_interval))
        n_eq = 3
        return Plan(sample_times=np.arange(S + 1) * pr.sample_interval, samples_per_chunk=4,
                    equilibration_chunks=[pr.equilibration_time / n_eq] * n_eq, checkpoint_every=1,
                    memory_bytes=8 * scenes[0].particles.N, scenes=list(scenes))

    def initial_state(self, plan):
        return {"x": np.ones(len(plan.scenes)), "k": 0, "coll": np.zeros(len(plan.scenes))}

    def _step(self, plan, st):
        z = np.array([_noise(s.protocol.seed, st["k"]) for s in plan.scenes])
        st["x"] = self.a * st["x"] + (1 - self.a) + 0.1 * z
        st["k"] += 1
        st["coll"] = st["coll"] + 1
        return st

    def equilibrate(self, plan, st, duration):
        return self._step(plan, st)

    def switch_on(self, plan, st):
        st["coll"] = np.zeros_like(st["coll"])
        return st

    def observe(self, plan, st):
        return {"T_tr": st["x"].copy(), "T_rot": 0.5 * st["x"], "collisions": st["coll"].copy()}

    def drive(self, plan, st, n):
        out = []
        for _ in range(n):
            st = self._step(plan, st)
            out.append(self.observe(plan, st))
        return st, {k: np.stack([o[k] for o in out], axis=1) for k in out[0]}

    def state_arrays(self, plan, st):
        return {"x": st["x"], "coll": st["coll"]}, {"k": st["k"]}

    def state_from_arrays(self, plan, arrays, meta):
        return {"x": np.array(arrays["x"]), "k": meta["k"], "coll": np.array(arrays["coll"])}

    def describe(self, plan, st):
        return [{"engine": "toy", "seed": s.protocol.seed, "compile_s": 0.0} for s in plan.scenes]


def _scene(seed=1, **over):
    base = {"particles.N": 64, "protocol.duration": 3.0, "protocol.sample_interval": 0.1,
            "protocol.equilibration_time": 0.3, "protocol.seed": seed}
    base.update(over)
    return load_scene("demo").replace(**base)


class _Stop(Exception):
    pass


def _stop_after(k):
    def hook(path, chunks_done):
        if chunks_done >= k:
            raise _Stop

    return hook


def test_toy_run_follows_the_protocol():
    (r,) = run(Toy(), [_scene()])
    # 3 equilibration steps from x = 1 then 30 driven samples: t_k = 0.1 k, k = 0..30
    np.testing.assert_allclose(r.t, 0.1 * np.arange(31), rtol=0, atol=1e-12)
    x = 1.0
    ref = []
    for k in range(33):
        x = 0.9 * x + (1 - 0.9) + 0.1 * _noise(1, k)
        ref.append(x)
    # the t = 0 sample is the state after the 3 equilibration steps; same operations, same order
    np.testing.assert_array_equal(r.T_tr, ref[2:])
    np.testing.assert_array_equal(r.collisions, np.arange(31))  # counter reset at switch-on
    assert r.info["resumed"] is False and len(r.info["legs"]) == 1
    # every engine's Python run carries the measured steady state (meta.json's "steady"): the
    # mean over the second half (t >= 1.5: 16 samples) with a positive, finite blocking error
    assert r.steady["T_tr"] == pytest.approx(np.mean(r.T_tr[r.t >= 1.5 - 1e-12]), rel=1e-13)
    assert r.steady["R"] == pytest.approx(0.5, rel=1e-13)  # T_rot = x / 2 exactly
    assert 0 < r.steady["T_tr_err"] < np.inf and r.steady["window"] == [pytest.approx(1.5), pytest.approx(3.0)]


@pytest.mark.parametrize("cut", [2, 6])  # in the equilibration (3 chunks) and mid-drive
def test_resume_after_a_cut_equals_the_uninterrupted_run(tmp_path, cut):
    (full,) = run(Toy(), [_scene()])
    with pytest.raises(_Stop):
        run(Toy(), [_scene()], checkpoint_dir=tmp_path, on_checkpoint=_stop_after(cut))
    (res,) = run(Toy(), [_scene()], checkpoint_dir=tmp_path, resume=True)
    for key in ("t", "T_tr", "T_rot", "collisions"):
        np.testing.assert_array_equal(getattr(res, key), getattr(full, key), err_msg=key)
    legs = res.info["legs"]
    assert res.info["resumed"] is True and len(legs) == 2
    assert legs[0]["to_chunk"] == cut and legs[1]["from_chunk"] == cut
    assert all(leg["wall_s"] >= 0 for leg in legs) and res.info["wall_s"] == pytest.approx(sum(x["wall_s"] for x in legs))


def test_resume_without_a_checkpoint_says_so(tmp_path):
    with pytest.raises(ParameterError, match=f"no {CHECKPOINT_NAME}.*without --resume") as exc:
        run(Toy(), [_scene()], checkpoint_dir=tmp_path, resume=True)
    assert str(tmp_path) in str(exc.value) and "--out" in str(exc.value)
    (tmp_path / "dsmc_checkpoint.npz").write_bytes(b"old")
    with pytest.raises(ParameterError, match="older roughgas"):
        run(Toy(), [_scene()], checkpoint_dir=tmp_path, resume=True)


def test_resume_of_another_scene_knob_or_engine_is_refused(tmp_path):
    run(Toy(), [_scene()], checkpoint_dir=tmp_path)
    cases = [
        (Toy(), _scene(seed=2), "protocol.seed is 1 there, 2 now"),
        (Toy(), _scene(**{"protocol.duration": 4.0}), "protocol.duration is 3.0 there, 4.0 now"),
        (Toy(a=0.5), _scene(), "engine a is 0.9 there, 0.5 now"),
        (SoftSphere(), _scene(), "engine engine is 'toy' there, 'soft' now"),
        (DSMC(method="ntc"), _scene(), "engine engine is 'toy' there, 'dsmc' now"),
    ]
    for engine, scene, why in cases:
        with pytest.raises(ParameterError, match="another run") as exc:
            run(engine, [scene], checkpoint_dir=tmp_path, resume=True)
        msg = str(exc.value)
        assert why in msg and "--out" in msg and str(tmp_path) in msg and "\n" not in msg, msg


def test_resume_with_another_dsmc_method_is_refused(tmp_path):
    sc = _scene(**{"protocol.duration": 0.2, "protocol.equilibration_time": 0.1})
    run(DSMC(), [sc], checkpoint_dir=tmp_path)
    with pytest.raises(ParameterError, match="engine method is 'sequential' there, 'ntc' now"):
        run(DSMC(method="ntc"), [sc], checkpoint_dir=tmp_path, resume=True)
    meta = json.loads(str(np.load(tmp_path / CHECKPOINT_NAME)["meta"]))
    assert meta["engine"] == {"engine": "dsmc", "dt_factor": None, "kick_sawtooth": 0.1, "method": "sequential"}
    assert meta["scenes"] == [sc.to_dict()] and len(meta["scene_hash"]) == 64 and meta["version"]


@pytest.mark.parametrize("engine", ["soft", "dsmc"])
def test_size_guard_refuses_before_allocating(engine):
    # 1e12 particles need terabytes by either engine's estimate (>= 24 bytes per particle):
    # refused in prepare's aftermath, before any O(N) array exists
    with pytest.raises(ParameterError, match="GiB of memory.*GiB is available.*--N.*--force-memory"):
        run(get_engine(engine), [_scene(**{"particles.N": 10**12})])


def test_progress_names_the_phases_with_rate_and_eta(capsys):
    run(Toy(), [_scene()], progress=True)
    err = capsys.readouterr().err
    for label in ("preparing", "equilibrating", "driving", "collecting results"):
        assert label in err, err
    assert "time/s" in err and "3.0/3.0" in err  # rate in simulated time per second; all 3 time units done
    run(Toy(), [_scene()], progress=False)
    assert capsys.readouterr().err == ""


def test_registry():
    assert {"soft", "dsmc"} <= set(engine_names())
    with pytest.raises(ParameterError, match="did you mean 'soft'"):
        get_engine("sotf")
