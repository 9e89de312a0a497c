r"""Direct simulation Monte Carlo (DSMC) of the homogeneous, driven Enskog-Boltzmann equation.

The engine keeps only the N velocities v_i (2D) and spins w_i; there are no positions. It
simulates the Markov process whose mean-field limit is the homogeneous Enskog-Boltzmann
equation with the three-parameter collision rule (``roughgas.collision.collide``) and the
momentum-conserving Gaussian driving, so it is exact (up to O(dt) splitting, O(1/N) and
statistical errors) for the homogeneous, molecularly chaotic state the MF theory assumes.

Collision rate. A pair (i, j) with relative velocity g collides with normal n at the rate

    chi sigma (g . n)^+ dn / L^2   (per unit angle of n)  =>  2 chi sigma |g| / L^2 per pair,

so each particle collides at the Enskog frequency nu = 2 n sigma chi <|g|> = 2 n sigma chi
sqrt(pi T_tr / m) for Maxwellian velocities (n = N / L^2 = 4 phi / (pi sigma^2), chi the
Verlet-Levesque contact value). Given a collision, the impact parameter b = sin(angle(n, g))
is uniform on (-1, 1).

Step (time step dt, no-time-counter scheme with a state-dependent majorant):
  1. g_max = 2 max_i |v_i| bounds every |v_i - v_j|; dt = k f / (c g_max), c = 2 n sigma chi,
     k = ``dt_factor`` (default ``DEFAULT_DT_FACTOR`` = 0.5: at k = 1 the fastest particles,
     which collide with probability ~k per step but at most once, bias T_tr by ~1%),
     f = 2 floor(N/2) / N (the fraction of particles tested per step); the last step of a
     sample interval is shortened to land on the sample time.
  2. Pairing: the particles are split into halves A, B; B is rotated by a random offset and
     particle k of A is paired with particle k of B. Every particle is thus tested once per
     step, and a given pair with probability 2/N; A and B are re-mixed by a random rotation
     of the whole array every sample interval. (Pairs never straddle the halves within a
     step; both halves are samples of the same distribution, so the collision integral is
     unchanged.) An odd N carries one inert ghost particle (v = w = 0, never kicked, never
     collides): its partner, a random particle of the other half, sits the step out.
  3. Each pair collides with probability P = c |g| dt / f <= k (one uniform U: collide if
     U < P, and then b = 2 U / P - 1 is the impact parameter, uniform given acceptance).
  4. Driving: v_i += xi0 sqrt(dt) (z_i - mean z), z_i ~ N(0, 1) per component (Box-Muller).
     Momentum is conserved; the energy input is m xi0^2 (1 - 1/N) per particle per time.

Sampling. Collisions then kick (Lie splitting) makes T_tr a saw-tooth of height m xi0^2 dt;
samples report its mid-point, T_tr(after the last kick) - m xi0^2 (1 - 1/N) dt_last / 2
(the expected value of T_tr half-way through the last kick: the Strang-splitting sample).

Protocol (the paper's, as in ``roughgas.simulate``): velocities Gaussian at the scene's
initial_temperature (mean removed, rescaled to it exactly), spins Gaussian at
initial_spin_temperature; equilibrate for equilibration_time with r_n = 1, r_t^m = -1 and no
driving; at t = 0 switch the scene's collision rule and driving on; sample every
sample_interval up to duration.

Random numbers: a counter-based SplitMix64 stream, u_k = mix(base + k * 0x9E3779B97F4A7C15)
with base = mix(seed) and k = (step, slot), so a run is a pure function of (scene, seed), a
resumed run continues the identical trajectory, and vmapped scenes draw independent streams.

Scene fields used: all of [particles], [collision], [driving], [protocol]; of [numerics] only
``chunk_time`` (simulated time per jitted call, default 20 sample intervals),
``checkpoint_interval`` (default: every chunk when a checkpoint_dir is given) and ``dtype``
(float64 default; float32 stores velocities and spins in single precision). The soft-sphere
fields contact_time, steps_per_contact, skin and neighbor_capacity are meaningless here and
ignored (recorded in info["ignored_numerics"]).

Units: the scene's (diameter, mass, k_B = 1 by default); temperatures are energies per degree
of freedom, T_tr = m <|v - V_cm|^2> / 2, T_rot = I <w^2>, I = q m (sigma/2)^2.
"""

from __future__ import annotations

import io as _io
import math
import sys
import time
from pathlib import Path
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ._validate import ParameterError, check_range
from .collision import CollisionRule, collide
from .meanfield import pair_correlation
from .output import RunResult

__all__ = ["run", "run_batch", "DSMCState", "trace_count", "CHECKPOINT_NAME", "DEFAULT_DT_FACTOR"]

#: dt = DEFAULT_DT_FACTOR x the majorant limit f / (c g_max). Measured (8 seeds x 90 time
#: units, N = 2000, paper Fig. 1/2 sets at r_t^m = 0.4): at factor 1 the steady T_tr is 0.7-1.0%
#: low and R 0.9% high; factors 0.5 and 0.25 agree within 0.1% (T_tr) and 0.3% (R).
DEFAULT_DT_FACTOR = 0.5

#: file name of the checkpoint written into ``checkpoint_dir``.
CHECKPOINT_NAME = "dsmc_checkpoint.npz"

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_IGNORED_NUMERICS = ("contact_time", "steps_per_contact", "skin", "neighbor_capacity")


def _mix(z):
    """SplitMix64 finaliser (uint64 -> uint64)."""
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


def _seed_base(seed: int) -> np.uint64:
    with np.errstate(over="ignore"):
        z = np.uint64(seed) * _GOLDEN + np.uint64(0x5DEECE66D)
        z = (z ^ (z >> np.uint64(30))) * _M1
        z = (z ^ (z >> np.uint64(27))) * _M2
        return z ^ (z >> np.uint64(31))


def _bits(base, first, n):
    """n uint64 words from stream slots first .. first + n - 1."""
    k = first + jnp.arange(n, dtype=jnp.uint64)
    return _mix(base + k * _GOLDEN)


def _uniforms(base, first, n):
    """n uniforms in the open interval (0, 1) from stream slots first .. first + n - 1 (float64)."""
    z = _bits(base, first, n)
    return ((z >> np.uint64(11)).astype(jnp.float64) + 0.5) * (2.0**-53)


def _uniform_pairs32(base, first, n):
    """2 x n float32 uniforms in (0, 1): the high and low 24-bit halves of n uint64 words."""
    z = _bits(base, first, n)
    scale = np.float32(2.0**-24)
    hi = ((z >> np.uint64(40)).astype(jnp.float32) + np.float32(0.5)) * scale
    lo = (((z >> np.uint64(8)) & np.uint64(0xFFFFFF)).astype(jnp.float32) + np.float32(0.5)) * scale
    return hi, lo


def _unit_circle(u):
    """(cos, sin) of a uniform angle from one uniform u (polynomials; |error| < 1e-7 in float32)."""
    x = 4.0 * u
    quadrant = jnp.floor(x)
    phi = (x - quadrant - 0.5) * (0.5 * math.pi)  # uniform on [-pi/4, pi/4)
    p2 = phi * phi
    s = phi * (1.0 + p2 * (-1.0 / 6 + p2 * (1.0 / 120 + p2 * (-1.0 / 5040 + p2 * (1.0 / 362880)))))
    c = 1.0 + p2 * (-0.5 + p2 * (1.0 / 24 + p2 * (-1.0 / 720 + p2 * (1.0 / 40320 + p2 * (-1.0 / 3628800)))))
    # rotate (c, s) by quadrant * 90 degrees: the angle quadrant pi/2 + phi is uniform on the circle
    q = quadrant.astype(jnp.int32) & 3
    cos = jnp.where(q == 0, c, jnp.where(q == 1, -s, jnp.where(q == 2, -c, s)))
    sin = jnp.where(q == 0, s, jnp.where(q == 1, c, jnp.where(q == 2, -s, -c)))
    return cos, sin


def _normals(u1, u2):
    """Box-Muller: two independent N(0, 1) arrays from two uniform arrays on (0, 1)."""
    r = jnp.sqrt(-2.0 * jnp.log(u1))
    c, s = _unit_circle(u2)
    return r * c, r * s


class DSMCState(NamedTuple):
    """Engine state (a pytree; a leading axis under ``run_batch``).

    v: velocities (N, 2); w: spins (N,); step: steps taken (uint64, the RNG counter);
    collisions: collisions since the counter was reset; last_dt: the last step's dt;
    ghost: for odd N, the index of an inert extra particle (v = w = 0) that keeps the arrays
    even (None for even N).
    """

    v: jnp.ndarray
    w: jnp.ndarray
    step: jnp.ndarray
    collisions: jnp.ndarray
    last_dt: jnp.ndarray
    ghost: jnp.ndarray | None = None


class _Consts(NamedTuple):
    rule: CollisionRule
    xi0: jnp.ndarray
    rate: jnp.ndarray  # c = 2 n sigma chi [1 / length]: a tested pair collides with P = c |g| dt / f
    dt_factor: jnp.ndarray  # dt = dt_factor f / (c g_max), so P <= dt_factor <= 1
    radius: jnp.ndarray
    mass: jnp.ndarray
    inertia: jnp.ndarray
    base: jnp.ndarray  # uint64 RNG stream base


_TRACES = {"advance": 0}


def trace_count() -> int:
    """How many times the chunk function has been traced (compiled) in this process."""
    return _TRACES["advance"]


def _stride(N: int) -> int:
    """RNG slots per step: shift, swap, spare x2, N//2 acceptance uniforms, N kick words."""
    return N + N // 2 + 4


def _n_real(state: DSMCState) -> int:
    """Number of real particles (the arrays carry one extra, inert ghost when N is odd)."""
    return state.v.shape[0] - (0 if state.ghost is None else 1)


def _step(state: DSMCState, consts: _Consts, remaining):
    """One DSMC step of length min(dt_majorant, remaining); returns (state, dt)."""
    v, w = state.v, state.w
    dtype = v.dtype
    M = v.shape[0]  # even: N, or N + 1 with a ghost (v = w = 0, never collides, never kicked)
    N = _n_real(state)
    half = M // 2
    frac = (N - (M - N)) / N  # fraction of real particles tested per step (the ghost's partner sits out)
    rng_first = state.step * np.uint64(_stride(M))
    u = _uniforms(consts.base, rng_first, 4 + half)

    vmax = jnp.sqrt(jnp.max(jnp.sum(v.astype(jnp.float64) ** 2, axis=-1)))
    g_max = 2.0 * vmax
    dt_full = jnp.where(g_max > 0, consts.dt_factor * frac / (consts.rate * jnp.where(g_max > 0, g_max, 1.0)), jnp.inf)
    dt = jnp.minimum(dt_full, remaining)

    # rotate half B by a random offset; particle k of A meets particle k of B (the halves are
    # re-mixed by a random rotation of the whole array once per sample interval, ``_remix``)
    shift = jnp.minimum((u[0] * half).astype(jnp.int32), half - 1)
    va, wa = v[:half], w[:half]
    vb = jnp.roll(v[half:], shift, axis=0)
    wb = jnp.roll(w[half:], shift)
    ghost = None
    if state.ghost is not None:
        gi = state.ghost
        ghost = jnp.where(gi < half, gi, half + (gi - half + shift) % half)
        ghost_pair = jnp.where(gi < half, gi, ghost - half)

    g = va - vb
    gabs = jnp.sqrt(jnp.sum(g * g, axis=-1))
    prob = (consts.rate * dt / frac).astype(dtype) * gabs
    U = u[4 : 4 + half].astype(dtype)
    accept = U < prob
    if ghost is not None:
        accept = accept & (jnp.arange(half) != ghost_pair)
    b = jnp.where(accept, 2.0 * U / jnp.where(accept, prob, 1.0) - 1.0, 0.0).astype(dtype)
    ok = gabs > 0
    ghat = g / jnp.where(ok, gabs, 1.0)[:, None]
    cb = jnp.sqrt(jnp.maximum(1.0 - b * b, 0.0))
    normal = cb[:, None] * ghat + b[:, None] * jnp.stack([-ghat[:, 1], ghat[:, 0]], axis=-1)
    rule = jax.tree_util.tree_map(lambda x: x.astype(dtype), consts.rule)
    va2, vb2, wa2, wb2, _ = collide(rule, va, vb, wa, wb, normal, radius=consts.radius.astype(dtype),
                                    mass=consts.mass.astype(dtype))
    acc2 = accept[:, None]
    va = jnp.where(acc2, va2, va)
    vb = jnp.where(acc2, vb2, vb)
    wa = jnp.where(accept, wa2, wa)
    wb = jnp.where(accept, wb2, wb)
    v = jnp.concatenate([va, vb], axis=0)
    w = jnp.concatenate([wa, wb])

    # momentum-conserving Gaussian kicks, variance xi0^2 dt per component (deviates drawn in
    # float32: 24-bit uniforms, |z| < 5.9; the kick is added in the state's precision)
    u1, u2 = _uniform_pairs32(consts.base, rng_first + np.uint64(4 + half), M)
    z1, z2 = _normals(u1, u2)
    z = jnp.stack([z1, z2], axis=-1).astype(dtype)  # mean removed in the state's precision
    if ghost is not None:
        z = jnp.where((jnp.arange(M) == ghost)[:, None], 0.0, z)
        z = z - jnp.sum(z, axis=0) / N
        z = jnp.where((jnp.arange(M) == ghost)[:, None], 0.0, z)
    else:
        z = z - jnp.mean(z, axis=0)
    amp = consts.xi0 * jnp.sqrt(dt)
    v = v + amp.astype(dtype) * z

    new = DSMCState(v, w, state.step + np.uint64(1), state.collisions + jnp.sum(accept, dtype=jnp.int64), dt, ghost)
    return new, dt


def _temperatures(state: DSMCState, consts: _Consts):
    """(T_tr at the saw-tooth mid-point, T_rot) [energy] (the ghost, at rest, adds nothing)."""
    v = state.v.astype(jnp.float64)
    N = _n_real(state)
    mean_v = jnp.sum(v, axis=0) / N
    T_tr = 0.5 * consts.mass * (jnp.sum(v * v) / N - jnp.sum(mean_v**2))
    T_tr = T_tr - 0.5 * consts.mass * consts.xi0**2 * (1.0 - 1.0 / N) * state.last_dt
    T_rot = consts.inertia * jnp.sum(state.w.astype(jnp.float64) ** 2) / N
    return T_tr, T_rot


def _advance_interval(state: DSMCState, consts: _Consts, delta):
    """Advance by exactly ``delta`` [time] (zero steps if delta == 0); returns (state, steps)."""

    def cond(c):
        return c[1] < delta

    def body(c):
        s, tau, n = c
        s, dt = _step(s, consts, delta - tau)
        tau = jnp.where(dt >= delta - tau, delta, tau + dt)
        return s, tau, n + 1

    state, _, n = jax.lax.while_loop(cond, body, (state, jnp.zeros((), jnp.float64), jnp.zeros((), jnp.int64)))
    return state, n


def _remix(state: DSMCState, consts: _Consts):
    """Rotate the whole particle array by a random offset (re-mixes the halves A and B)."""
    M = state.v.shape[0]
    u = _uniforms(consts.base ^ np.uint64(0xA5A5A5A5A5A5A5A5), state.step, 1)
    r = jnp.minimum((u[0] * M).astype(jnp.int32), M - 1)
    ghost = None if state.ghost is None else (state.ghost + r) % M
    return state._replace(v=jnp.roll(state.v, r, axis=0), w=jnp.roll(state.w, r), ghost=ghost)


def _advance(state: DSMCState, consts: _Consts, deltas):
    """Advance through the sample intervals ``deltas`` (K,), returning (state, samples).

    samples: dict of (K,) arrays T_tr, T_rot [energy], collisions (cumulative), steps.
    """
    _TRACES["advance"] += 1

    def one(s, delta):
        s = _remix(s, consts)
        s, n = _advance_interval(s, consts, delta)
        T_tr, T_rot = _temperatures(s, consts)
        return s, {"T_tr": T_tr, "T_rot": T_rot, "collisions": s.collisions, "steps": n}

    return jax.lax.scan(one, state, deltas)


_advance_jit = jax.jit(_advance)
_advance_batch_jit = jax.jit(jax.vmap(_advance))


# ----------------------------------------------------------------------------------------------
# Host side: scenes, protocol, checkpoints
# ----------------------------------------------------------------------------------------------


def _consts(scene, *, equilibrate: bool, dt_factor: float = 1.0) -> _Consts:
    p, c = scene.particles, scene.collision
    phi = p.area_fraction
    n = 4.0 * phi / (math.pi * p.diameter**2)
    rate = 2.0 * n * p.diameter * float(pair_correlation(phi))
    if equilibrate:
        rule = CollisionRule(1.0, -1.0, math.inf, p.inertia_factor)
        xi0 = 0.0
    else:
        rule = CollisionRule(c.normal_restitution, c.max_tangential_restitution, c.friction, p.inertia_factor)
        xi0 = scene.driving.xi0
    a = 0.5 * p.diameter
    f = jnp.float64
    return _Consts(
        rule=CollisionRule(*(jnp.asarray(x, f) for x in (rule.normal_restitution, rule.max_tangential_restitution,
                                                          rule.friction, rule.inertia_factor))),
        xi0=jnp.asarray(xi0, f), rate=jnp.asarray(rate, f), dt_factor=jnp.asarray(dt_factor, f), radius=jnp.asarray(a, f),
        mass=jnp.asarray(p.mass, f), inertia=jnp.asarray(p.inertia_factor * p.mass * a * a, f),
        base=jnp.asarray(_seed_base(scene.protocol.seed), jnp.uint64),
    )


def _dtype(scene):
    return jnp.float32 if scene.numerics.dtype == "float32" else jnp.float64


def _initial_state(scene) -> DSMCState:
    """Gaussian velocities at T0 (zero mean, rescaled to T0 exactly), Gaussian spins at T_rot0."""
    p, pr = scene.particles, scene.protocol
    N = p.N
    rng = np.random.default_rng(np.random.SeedSequence([pr.seed, 0x44534D43]))
    v = rng.standard_normal((N, 2))
    v -= v.mean(axis=0)
    v *= math.sqrt(pr.initial_temperature / (p.mass * np.mean(np.sum(v * v, axis=-1)) / 2.0))
    inertia = p.inertia_factor * p.mass * (0.5 * p.diameter) ** 2
    w = rng.standard_normal(N)
    if pr.initial_spin_temperature > 0:
        w *= math.sqrt(pr.initial_spin_temperature / (inertia * np.mean(w * w)))
    else:
        w[:] = 0.0
    ghost = None
    if N % 2:  # append the inert ghost at rest
        v = np.concatenate([v, np.zeros((1, 2))])
        w = np.concatenate([w, np.zeros(1)])
        ghost = jnp.asarray(N, jnp.int32)
    dt = _dtype(scene)
    return DSMCState(jnp.asarray(v, dt), jnp.asarray(w, dt), jnp.asarray(0, jnp.uint64),
                     jnp.asarray(0, jnp.int64), jnp.asarray(0.0, jnp.float64), ghost)


def _schedule(scene):
    """(sample times t_k = k dt_s for k = 0..S, chunk length K in samples, equilibration intervals)."""
    pr = scene.protocol
    S = int(math.floor(pr.duration / pr.sample_interval + 1e-9))
    chunk_time = scene.numerics.chunk_time or 20 * pr.sample_interval
    K = max(1, int(round(chunk_time / pr.sample_interval)))
    eq = []
    left = pr.equilibration_time
    while left > 1e-12:
        d = min(pr.sample_interval, left)
        eq.append(d)
        left -= d
    return np.arange(S + 1) * pr.sample_interval, K, np.asarray(eq, float)


def _check_batch(scenes: Sequence) -> None:
    if not scenes:
        raise ParameterError("run_batch needs at least one scene")
    N = {s.particles.N for s in scenes}
    if len(N) > 1:
        raise ParameterError(f"run_batch: all scenes need the same [particles] N; got {sorted(N)}")
    S = {len(_schedule(s)[0]) for s in scenes}
    if len(S) > 1:
        raise ParameterError("run_batch: all scenes need the same number of samples (duration / sample_interval)")
    dts = {_dtype(s) for s in scenes}
    if len(dts) > 1:
        raise ParameterError("run_batch: all scenes need the same [numerics] dtype")


def _stack(trees):
    return jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *trees)


def _save_checkpoint(path: Path, payload: dict) -> None:
    from .io import write_bytes_atomic

    buf = _io.BytesIO()
    np.savez(buf, **payload)
    write_bytes_atomic(path, buf.getvalue())


def run_batch(scenes: Sequence, *, progress: bool = False, checkpoint_dir=None, resume: bool = False,
              dt_factor: float = DEFAULT_DT_FACTOR) -> list[RunResult]:
    """Run several scenes with the same N (and number of samples) as one vmapped computation.

    Returns one ``RunResult`` per scene (see ``run``). Scenes may differ in every physical
    and protocol value; each keeps its own seed and random stream.
    """
    scenes = list(scenes)
    _check_batch(scenes)
    check_range("dt_factor", dt_factor, 0.0, 1.0, low_open=True)
    B = len(scenes)
    batched = B > 1
    advance = _advance_batch_jit if batched else _advance_jit
    N = scenes[0].particles.N
    t_samples = [_schedule(s)[0] for s in scenes]
    S1 = len(t_samples[0])
    K = _schedule(scenes[0])[1]
    eq_lists = [_schedule(s)[2] for s in scenes]
    n_eq = max(len(e) for e in eq_lists)

    def prep(x):
        return x if batched else jax.tree_util.tree_map(lambda a: a[0], x)

    # elastic smooth equilibration keeps a Maxwellian stationary at any dt (|g| is conserved by
    # each collision: detailed balance), so it runs at the majorant limit
    consts_eq = prep(_stack([_consts(s, equilibrate=True, dt_factor=1.0) for s in scenes]))
    consts_run = prep(_stack([_consts(s, equilibrate=False, dt_factor=dt_factor) for s in scenes]))
    state = prep(_stack([_initial_state(s) for s in scenes]))

    # intervals: equilibration (padded with zeros), then the driven sample intervals
    eq = np.zeros((B, n_eq))
    for i, e in enumerate(eq_lists):
        eq[i, : len(e)] = e
    run_d = np.stack([np.full(S1 - 1, s.protocol.sample_interval) for s in scenes])
    n_eq_chunks = -(-n_eq // K)
    n_run_chunks = -(-(S1 - 1) // K)
    eq = np.pad(eq, ((0, 0), (0, n_eq_chunks * K - n_eq)))
    run_d = np.pad(run_d, ((0, 0), (0, n_run_chunks * K - (S1 - 1))))

    samples = {k: np.zeros((B, S1)) for k in ("T_tr", "T_rot", "collisions", "steps")}
    ckpt = Path(checkpoint_dir) / CHECKPOINT_NAME if checkpoint_dir is not None else None
    interval = scenes[0].numerics.checkpoint_interval
    chunk_done = 0  # chunks completed, over equilibration then driven chunks
    compile_s = 0.0
    if resume and ckpt is not None and ckpt.is_file():
        data = np.load(ckpt)
        if int(data["N"]) != N or int(data["B"]) != B or not np.array_equal(data["seeds"], [s.protocol.seed for s in scenes]):
            raise ParameterError(f"checkpoint {ckpt} belongs to a different run (N, batch or seeds differ)")
        dt = _dtype(scenes[0])
        state = DSMCState(jnp.asarray(data["v"], dt), jnp.asarray(data["w"], dt), jnp.asarray(data["step"], jnp.uint64),
                          jnp.asarray(data["collisions"], jnp.int64), jnp.asarray(data["last_dt"], jnp.float64),
                          jnp.asarray(data["ghost"], jnp.int32) if N % 2 else None)
        state = state if batched else jax.tree_util.tree_map(lambda a: a[0], state)
        for k in samples:
            samples[k] = np.array(data[f"sample_{k}"])
        chunk_done = int(data["chunk_done"])

    total_chunks = n_eq_chunks + n_run_chunks
    wall0 = time.perf_counter()
    run_wall = 0.0
    timed_collisions = 0
    last_ckpt_t = -math.inf
    for chunk in range(chunk_done, total_chunks):
        driven = chunk >= n_eq_chunks
        if driven and chunk == n_eq_chunks:
            # t = 0: record the initial sample, reset the collision counter
            state = state._replace(collisions=jnp.zeros_like(state.collisions), last_dt=jnp.zeros_like(state.last_dt))
            T_tr0, T_rot0 = (jax.vmap(_temperatures) if batched else _temperatures)(state, consts_run)
            samples["T_tr"][:, 0] = np.atleast_1d(np.asarray(T_tr0))
            samples["T_rot"][:, 0] = np.atleast_1d(np.asarray(T_rot0))
        c = chunk - n_eq_chunks
        deltas = run_d[:, c * K : (c + 1) * K] if driven else eq[:, chunk * K : (chunk + 1) * K]
        consts = consts_run if driven else consts_eq
        before = trace_count()
        coll_before = int(np.sum(np.asarray(state.collisions)))
        t0 = time.perf_counter()
        state, out = advance(state, consts, jnp.asarray(deltas if batched else deltas[0]))
        jax.block_until_ready(out)
        elapsed = time.perf_counter() - t0
        if trace_count() > before:
            compile_s += elapsed  # includes running this chunk once; see info["compile_s"] doc
        elif driven:
            run_wall += elapsed
            timed_collisions += int(np.sum(np.asarray(state.collisions))) - coll_before
        if driven:
            lo = 1 + c * K
            hi = min(S1, lo + K)
            for k in samples:
                samples[k][:, lo:hi] = np.atleast_2d(np.asarray(out[k]))[:, : hi - lo] if batched else np.asarray(out[k])[None, : hi - lo]
        if progress:
            print(f"\rdsmc: chunk {chunk + 1}/{total_chunks}", end="", file=sys.stderr, flush=True)
        t_sim = (c + 1) * K * scenes[0].protocol.sample_interval if driven else 0.0
        if ckpt is not None and (interval is None or t_sim - last_ckpt_t >= interval or chunk == total_chunks - 1):
            last_ckpt_t = t_sim
            st = jax.tree_util.tree_map(lambda a: np.asarray(a) if batched else np.asarray(a)[None], state)
            _save_checkpoint(ckpt, dict(
                N=N, B=B, seeds=np.array([s.protocol.seed for s in scenes]), chunk_done=chunk + 1,
                v=st.v, w=st.w, step=st.step, collisions=st.collisions, last_dt=st.last_dt,
                ghost=st.ghost if st.ghost is not None else np.zeros(B, np.int32),
                **{f"sample_{k}": x for k, x in samples.items()}))
    if progress:
        print(file=sys.stderr)
    wall = time.perf_counter() - wall0

    # throughput over the driven chunks that did not compile (all scenes of the batch together)
    collisions_per_s = timed_collisions / run_wall if run_wall > 0 else float("nan")
    results = []
    for i, scene in enumerate(scenes):
        steps_i = samples["steps"][i, 1:].sum()
        duration_i = t_samples[i][-1]
        info = {
            "engine": "dsmc",
            "seed": scene.protocol.seed,
            "N": N,
            "wall_s": wall,
            "compile_s": compile_s,
            "collisions_per_s": collisions_per_s,
            "dt": float(duration_i / steps_i) if steps_i else float("nan"),
            "steps": int(steps_i),
            "time_step": "adaptive: dt = f / (2 n sigma chi g_max), g_max = 2 max|v| (mean dt reported as 'dt')",
            "dt_factor": dt_factor,
            "batch_size": B,
            "ignored_numerics": [k for k in _IGNORED_NUMERICS if getattr(scene.numerics, k) is not None],
            "dtype": scene.numerics.dtype,
            "sampling": "T_tr at the mid-point of the last kick's saw-tooth (see roughgas.dsmc)",
            "resumed": bool(resume and chunk_done > 0),
        }
        results.append(RunResult(
            t=t_samples[i].copy(), T_tr=samples["T_tr"][i].copy(), T_rot=samples["T_rot"][i].copy(),
            collisions=samples["collisions"][i].astype(np.int64), info=info,
        ))
    return results


def run(scene, *, progress: bool = False, checkpoint_dir=None, resume: bool = False,
        dt_factor: float = DEFAULT_DT_FACTOR) -> RunResult:
    """Simulate one scene with DSMC; returns a ``roughgas.output.RunResult``.

    Samples t = 0, sample_interval, ... duration [time] (t = 0 when driving starts): T_tr, T_rot
    [energy] and cumulative collisions since t = 0. info: engine, seed, N, wall_s, compile_s
    (wall time of the chunks that compiled, including running them), collisions_per_s (over
    chunks that did not compile), dt (mean time step) and steps, ignored_numerics, dtype.
    With ``checkpoint_dir`` a checkpoint is written there (atomically); ``resume=True``
    continues from it on the identical trajectory. ``dt_factor`` in (0, 1] shrinks the time
    step below the majorant limit (for time-step convergence checks).
    """
    return run_batch([scene], progress=progress, checkpoint_dir=checkpoint_dir, resume=resume, dt_factor=dt_factor)[0]
