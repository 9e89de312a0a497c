"""Multiple time stepping (``roughgas.multistep``) against uniform velocity-Verlet stepping.

A window is defined to equal n uniform steps: the reference is the uniform integrator itself
(an independent code path: every disc, every step), compared on a gas at phi = 0.34 and on
hand-built collision chains that defeat the window's bounds and must trigger the uniform redo.
"""

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from roughgas import integrator as ig
from roughgas import multistep as ms
from roughgas import neighbors as nb
from roughgas import simulate as sim
from roughgas.contact import ContactLaw

K = 20  # steps per window (the engine's kick interval at default numerics)


def _setup(position, velocity, spin, box, law, dt, capacity, pair_capacity=None):
    spec, _ = nb.allocate(jnp.asarray(position), box, 1.0, 0.3, pair_capacity=pair_capacity, min_pairs_per_particle=2.0)
    cfg = ig.Config(spec=spec, radius=0.5, mass=1.0, inertia_factor=0.4, skin=0.3,
                    window_particles=capacity, window_pairs=capacity)
    params = ig.Params(law, 0.0, dt, K * dt)
    init, _ = ig.make_stepper(cfg)
    return cfg, params, jax.jit(init)(jnp.asarray(position), jnp.asarray(velocity), jnp.asarray(spin), params)


#: The run-level tests: N = 400 of the demo scene at phi = 0.34 with 2 samples per chunk, the
#: windowed shape tests/test_simulate.py and tests/test_fit.py compile too (chunk functions are
#: cached per shape for the session; each compilation costs ~20 s of CPU, the runs ~1 s).
RUN_BASE = {"particles.N": 400, "protocol.duration": 1.0, "protocol.equilibration_time": 0.5,
            "protocol.sample_interval": 0.1, "protocol.initial_temperature": 1.5, "numerics.chunk_time": 0.2}


def _batch(x):
    return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *x)


@pytest.fixture(scope="module")
def gas():
    """N = 400 at phi = 0.34, T ~ 1.6, spins at T_rot ~ 0.5, r_n = 0.9, r_t^m = 0.4, mu = 0.5,
    stirred by 4000 uniform steps (1 time unit, ~4 collisions per disc) so that contacts of
    every phase are present."""
    n, phi = 400, 0.34
    box = math.sqrt(n * math.pi / (4 * phi))
    rng = np.random.default_rng(7)
    x = sim.lattice(n, box, 1.0)
    v = rng.normal(0.0, math.sqrt(1.6), (n, 2))
    v -= v.mean(axis=0)
    w = rng.normal(0.0, math.sqrt(0.5 / 0.1), n)
    t_n = 0.005
    law = ContactLaw.from_restitution(0.9, 0.4, 0.5, t_n, 1.0, 0.4)
    cfg, params, s = _setup(x, v, w, box, law, t_n / 20, 96)
    step = ig.make_stepper(cfg)[1]
    s = jax.jit(lambda z: jax.lax.fori_loop(0, 4000, lambda _, y: step(y, params), z))(s)
    return cfg, params, _batch([s])


@pytest.fixture(scope="module")
def compiled(gas):
    cfg, params, _ = gas
    pb = _batch([params])
    windows = jax.jit(lambda z, m: jax.lax.fori_loop(0, m, lambda _, y: ms.batched_window(cfg, y, pb, K), z))
    uniform = jax.jit(lambda z, m: jax.lax.fori_loop(0, m, lambda _, y: ig.batched_step(cfg, y, pb), z))
    return windows, uniform


def test_windows_equal_uniform_steps(gas, compiled):
    """10 windows = 200 uniform steps (~0.6 collisions per disc): the same trajectory.

    Both integrate the touching discs with identical arithmetic; the ballistic discs differ by
    the order of summation (x + 20 v dt against x + v dt + ... ), ~1e-15, amplified by the
    collisions' chaos (Lyapunov growth ~ e per collision): measured 2e-13 in positions; bound
    1e-9. Collision counts must agree exactly, and the windows must have run without a redo
    while keeping fewer than a third of the discs in fine steps.
    """
    cfg, params, s = gas
    windows, uniform = compiled
    a = windows(s, 10)
    b = uniform(s, 10 * K)
    dx = nb.minimum_image(a.position - b.position, cfg.box)
    assert float(jnp.max(jnp.abs(dx))) < 1e-9
    assert float(jnp.max(jnp.abs(a.velocity - b.velocity))) < 1e-8
    assert float(jnp.max(jnp.abs(a.spin - b.spin))) < 1e-7
    assert int(a.collisions[0]) == int(b.collisions[0]) > 0
    assert int(a.fallbacks[0]) == 0
    assert 0 < int(a.active_peak[0, 0]) < cfg.n // 3
    assert int(a.step[0]) == int(b.step[0])


def test_second_call_does_not_recompile(gas, compiled):
    windows, _ = compiled
    _, _, s = gas
    windows(s, 1)
    before = windows._cache_size()
    windows(s, 3)
    assert windows._cache_size() == before


def _cradle(gap_cd):
    """Newton's cradle in a line: A (speed 1) hits B, B hits C, C hits D, gaps 1e-3 d.

    With a window of 100 steps (5 contact times) the chain completes inside one window. C
    joins as halo of B (a seed) but carries no velocity bound of its own, so D is left out:
    the window's check must catch C's deviation and redo the window uniformly.
    ``gap_cd`` large: D is out of reach and the window is exact without a redo.
    """
    box = 40.0
    x = np.array([[10.0, 20.0], [11.0, 20.0], [12.001, 20.0], [13.001 + gap_cd, 20.0], [30.0, 30.0]])
    v = np.zeros_like(x)
    v[0, 0] = 1.0
    law = ContactLaw.from_restitution(1.0, -1.0, math.inf, 0.01, 1.0, 0.4)
    # one pair capacity for both gaps (allocate sizes 19 and 20 from the positions), so both
    # share one shape and compile once; padding pairs add exact zeros
    return _setup(x, v, np.zeros(len(x)), box, law, 0.01 / 20, 5, pair_capacity=20)


@functools.lru_cache(maxsize=None)
def _cradle_fns(cfg, n_steps):
    """(window_try, window, n_steps uniform steps) of one Config, compiled once for both gaps
    (same shapes; the parameters are arguments, not constants)."""
    step = ig.make_stepper(cfg)[1]
    return (jax.jit(lambda z, q: ms.window_try(cfg, z, q, n_steps)),
            jax.jit(lambda z, q: ms.window(cfg, z, q, n_steps)),
            jax.jit(lambda z, q: jax.lax.fori_loop(0, n_steps, lambda _, y: step(y, q), z)))


@pytest.mark.parametrize("gap_cd, redo", [(0.001, True), (0.5, False)])
def test_collision_chain_is_caught_and_redone(gap_cd, redo):
    """The uniform redo makes the window exact when the bounds fail; D's final velocity is the
    cradle's (~1, elastic smooth discs) only if it was hit. Tolerance as above (1e-9)."""
    cfg, params, s = _cradle(gap_cd)
    n_steps = 100
    window_try, window, uniform = _cradle_fns(cfg, n_steps)
    _, ok = window_try(s, params)
    assert bool(ok) is (not redo)
    a = window(s, params)
    b = uniform(s, params)
    assert float(jnp.max(jnp.abs(a.position - b.position))) < 1e-9
    assert float(jnp.max(jnp.abs(a.velocity - b.velocity))) < 1e-9
    assert int(a.fallbacks) == int(redo)
    if redo:
        assert float(b.velocity[3, 0]) > 0.9  # D was hit: the chain went through
        assert float(b.velocity[2, 0]) < 0.1
    else:
        assert float(b.velocity[3, 0]) == 0.0


def test_overflowing_capacity_is_redone_exactly(gas):
    """A subsystem capacity below the active count: every window is redone uniformly (exact),
    counted, and the peak records what the capacity should have been."""
    cfg, params, s = gas
    small = dataclasses.replace(cfg, window_particles=4, window_pairs=4)
    pb = _batch([params])
    a = jax.jit(lambda z: ms.batched_window(small, z, pb, K))(s)
    b = jax.jit(lambda z: jax.lax.fori_loop(0, K, lambda _, y: ig.batched_step(small, y, pb), z))(s)
    assert int(a.fallbacks[0]) == 1
    assert int(a.active_peak[0, 0]) > 4
    assert float(jnp.max(jnp.abs(a.velocity - b.velocity))) == 0.0


def test_run_level_windowed_equals_uniform():
    """The whole protocol (equilibration, switch-on, kicks, sampling, rebuilds) with windows and
    with uniform steps: the same T_tr, T_rot and collision counts. N = 400, phi = 0.34, r_n =
    0.9, mu = 0.5, 1.5 time units (~6 collisions per disc): chaos amplifies the ~1e-15
    differences to 1.2e-7 by the last sample (measured; independent trajectories differ by
    ~1e-2, the run's noise); rtol 1e-5. The windows kept < 1/4 of the discs in fine steps and
    were redone at most once (the lattice start)."""
    from roughgas.scenes import load_scene

    runs = {st: sim.run(load_scene("demo").replace(**RUN_BASE, **{"numerics.stepping": st})) for st in ("windowed", "uniform")}
    w, u = runs["windowed"], runs["uniform"]
    np.testing.assert_allclose(w.T_tr, u.T_tr, rtol=1e-5)
    np.testing.assert_allclose(w.T_rot, u.T_rot, rtol=1e-5)
    np.testing.assert_array_equal(w.collisions, u.collisions)
    assert w.info["stepping"] == "windowed" and u.info["stepping"] == "uniform"
    assert w.info["window_peak"][0] < 100
    assert w.info["window_fallbacks"] <= 1


def test_run_switches_to_uniform_when_windows_would_hold_most_discs(monkeypatch):
    """With the threshold lowered below the measured need (~5% of the discs), the first chunk's
    peak exceeds it: the run continues with uniform steps, says so, and stays exact (elastic
    smooth gas: energy within the velocity-Verlet bound 1e-3 of test_simulate). No
    equilibration (the scene is the equilibration's elastic smooth gas): the first chunk is a
    driven one of the shared windowed shape, and only the uniform continuation compiles."""
    from roughgas.scenes import load_scene

    monkeypatch.setattr(sim, "MAX_WINDOW_FRACTION", 0.01)
    scene = load_scene("demo").replace(**{
        **RUN_BASE, "protocol.equilibration_time": 0.0, "protocol.initial_temperature": 1.0,
        "collision.normal_restitution": 1.0, "collision.max_tangential_restitution": -1.0,
        "collision.friction": "inf", "driving.xi0": 0.0})
    r = sim.run(scene)
    assert r.info["stepping"].startswith("uniform (windows stopped")
    assert r.info["window_capacity"] == [0, 0]
    e = r.T_tr + 0.5 * r.T_rot + r.info["observables"]["E_elastic"]
    assert np.max(np.abs(e / e[0] - 1.0)) < 1e-3
    assert r.collisions[-1] > 0


def test_window_capacity_grows_after_overflow(monkeypatch):
    """A subsystem capacity of 8 discs (below the ~20-40 a window needs at N = 400): the
    overflowing windows are redone uniformly, the capacity grows after the first chunk, and the
    run equals the uniform one (same tolerance as test_run_level_windowed_equals_uniform: with
    no equilibration here chaos has 1 time unit instead of 1.5 to amplify round-off). The
    uniform run is test_run_level_windowed_equals_uniform's compiled shape."""
    from roughgas.scenes import load_scene

    base = {**RUN_BASE, "protocol.equilibration_time": 0.0}
    monkeypatch.setattr(sim, "DEFAULT_WINDOW_FRACTION", -56 / 400)  # ceil(-56) + 64 = 8 discs
    w = sim.run(load_scene("demo").replace(**base))
    u = sim.run(load_scene("demo").replace(**base, **{"numerics.stepping": "uniform"}))
    assert w.info["window_reallocations"] >= 1 and w.info["window_capacity"][0] > 8
    assert w.info["window_fallbacks"] > 0 and w.info["stepping"] == "windowed"
    np.testing.assert_allclose(w.T_tr, u.T_tr, rtol=1e-5)
    np.testing.assert_array_equal(w.collisions, u.collisions)


def test_fast_disc_takes_sub_windows_without_a_redo():
    """A disc fast enough to cross skin / 2 within one window (v = 10, 100 steps of 5e-4: 0.5 d
    against 0.15 d) hits a resting one inside it. Before sub-windows this window always failed
    its skin check and was redone uniformly (the phi = 0.05 gas: every window); now it is split
    (m = floor(0.8 x 0.15 / (10 x 5e-4)) = 24 steps) and equals the uniform steps (bound 1e-9 as
    above), with no redo; B was hit (elastic smooth head-on: it leaves at ~A's speed)."""
    box = 40.0
    x = np.array([[10.0, 20.0], [11.3, 20.0], [20.0, 10.0], [30.0, 30.0], [5.0, 35.0]])
    v = np.zeros_like(x)
    v[0, 0] = 10.0
    law = ContactLaw.from_restitution(1.0, -1.0, math.inf, 0.01, 1.0, 0.4)
    cfg, params, s = _setup(x, v, np.zeros(len(x)), box, law, 0.01 / 20, 5)
    window_try, window, uniform = _cradle_fns(cfg, 100)
    assert not bool(window_try(s, params)[1])  # one undivided window cannot hold
    a, b = window(s, params), uniform(s, params)
    assert float(jnp.max(jnp.abs(a.position - b.position))) < 1e-9
    assert float(jnp.max(jnp.abs(a.velocity - b.velocity))) < 1e-9
    assert int(a.fallbacks) == 0 and int(a.step) == int(b.step) == 100
    assert float(b.velocity[1, 0]) > 9.0
