r"""Direct simulation Monte Carlo (DSMC) of the homogeneous, driven Enskog-Boltzmann equation.

The engine keeps only the N velocities v_i (2D) and spins w_i; there are no positions. It
simulates the Markov process whose mean-field limit is the homogeneous Enskog-Boltzmann
equation with the three-parameter collision rule (``roughgas.collision.collide``) and the
momentum-conserving Gaussian driving, so it is exact (up to the O(h^2) saw-tooth error of the
kicks, O(1/N) and statistical errors, and for the NTC method an O(dt) time-step error) for the
homogeneous, molecularly chaotic state the MF theory assumes.

Two methods simulate this process (``run(..., method=...)``):

* ``"sequential"`` (default): one candidate pair at a time in a compiled scalar loop
  (``roughgas.dsmc_sequential``, numba): the uniformised Markov process itself, with no time
  step; for one N = 11025 scene on this project's 2-core CPU a median 6.2e6 collisions/s
  (1.0e7 at the host's quiet moments), a batch of 8 1.35e7 summed (benchmarks/engines/
  throughput.md, results/throughput_goal_methods.json); batches run their scenes in parallel
  threads.
* ``"ntc"``: this module's JAX engine, described below: disjoint blocks of candidate pairs per
  step, vectorised, jit/vmap-able (a batch is one vmapped computation), with an O(dt_factor)
  time-step error; 2.4e6 collisions/s for the same scene in the same run (one scene or a
  batch of 8).

Both share the scene handling, the driving, the sampling, the outputs and the checkpoints of
``run`` and ``run_batch``; their trajectories differ (other random streams), their statistics
agree (tests/test_dsmc_sequential.py).

Collision rate. A pair (i, j) with relative velocity g collides with normal n at the rate

    chi sigma (g . n)^+ dn / L^2   (per unit angle of n)  =>  2 chi sigma |g| / L^2 per pair,

so each particle collides at the Enskog frequency nu = 2 n sigma chi <|g|> = 2 n sigma chi
sqrt(pi T_tr / m) for Maxwellian velocities (n = N / L^2 = 4 phi / (pi sigma^2), chi the
Verlet-Levesque contact value). Given a collision, the impact parameter b = sin(angle(n, g))
is uniform on (-1, 1).

NTC step (Bird's no-time-counter scheme with an exact, tracked majorant):
  1. Pairing: the particles are split into halves A, B (M / 2 each); a step draws a block of
     n_c = round(dt_factor M / 2) candidate pairs: particles sa + j of A and sb + j of B
     (indices mod M / 2, j < n_c, sa and sb uniform), so the candidates are disjoint and each
     A-B pair is a candidate with the same probability; at dt_factor = 1 every particle is
     tested once per step (B rotated against A; no gathers). A and B are re-mixed by a random
     rotation of the whole array every sample interval. (Pairs never straddle the halves
     between re-mixes; both halves are samples of the same distribution, so the collision
     integral is unchanged.) An odd N carries one inert ghost particle (v = w = 0, never
     kicked, never collides): a candidate pair containing it is rejected.
  2. Majorant: G = 2 sqrt(B), B >= max_i |v_i|^2, bounds every |v_i - v_j| exactly. B is
     recomputed after every kick and only raised (by the new speeds of the colliding pairs)
     between kicks, so it stays a bound without an O(N) reduction per step.
  3. dt = 2 n_c q / (N c G), c = 2 n sigma chi, q = 1 - (M - N) / (M / 2) the fraction of
     candidates without the ghost; each candidate collides with probability P = |g| / G <= 1
     (one uniform U: collide if U < P, and then b = 2 U / P - 1 is the impact parameter,
     uniform given acceptance). The last step of a sample interval is shortened to land on
     the sample time (P scaled by the same factor). A particle collides with probability
     ~ dt_factor <|g|> / G ~ 0.2 dt_factor per step (at most once); default dt_factor
     ``DEFAULT_DT_FACTOR``.
  4. Driving: each sample interval delta is tiled by n_k = ceil(delta / s_max) equal spans
     s = delta / n_k, m xi0^2 s_max = ``kick_sawtooth`` x T_tr (T_tr at the interval's start;
     default ``KICK_SAWTOOTH``); collision steps are shortened to land on each k s, and then
     v_i += xi0 sqrt(s) (z_i - mean z), z_i ~ N(0, 1) per component (Box-Muller). This injects
     exactly the power of kicks every step, m xi0^2 (1 - 1/N) per particle, with momentum
     conserved; T_tr becomes a saw-tooth of relative height h <= kick_sawtooth. Since the
     cooling rate ~ T_tr^{3/2} is smooth, the steady state moves only at O(h^2) (~ h^2 / 48);
     measured: kick_sawtooth 0.01, 0.1 and 0.2 agree within 0.05% in T_tr and 0.25% in R
     (benchmarks/engines/throughput.md, tests/test_dsmc.py).

Sampling. Each sample interval ends with a kick; samples report the saw-tooth's mean,
T_tr(after the last kick) - m xi0^2 (1 - 1/N) s / 2 (the expected value of T_tr half-way
through the last span; the spans being equal, this is the mean over the teeth). In a
transient the samples thus lag by s / 2 (s <= sample_interval); T_rot is sampled as is.
The time-step error (per-step collision probability ~ 0.2 dt_factor) dominates: at the old
default (probability ~ 0.1) steady T_tr was 0.3-0.9% low; at dt_factor 0.05 it is below the
0.05-0.1% statistical errors of the benchmark.

Protocol (the paper's, as in ``roughgas.simulate``): velocities Gaussian at the scene's
initial_temperature (mean removed, rescaled to it exactly), spins Gaussian at
initial_spin_temperature; equilibrate for equilibration_time with r_n = 1, r_t^m = -1 and no
driving; at t = 0 switch the scene's collision rule and driving on; sample every
sample_interval up to duration.

Random numbers (NTC; the sequential kernel's stream is described there): counter-based
SplitMix64 streams, u_k = mix(base + k * 0x9E3779B97F4A7C15)
with base = mix(seed) (collision steps; kicks and re-mixes use base xor a constant) and
k = (step, slot), so a run is a pure function of (scene, seed), a
resumed run continues the identical trajectory, and vmapped scenes draw independent streams.

Scene fields used: all of [particles], [collision], [driving], [protocol]; of [numerics] only
``chunk_time`` (simulated time per jitted call, default 20 sample intervals),
``checkpoint_interval`` (default: every chunk when a checkpoint_dir is given) and ``dtype``
(float64 default; float32 stores velocities and spins in single precision). The soft-sphere
fields contact_time, steps_per_contact, skin, neighbor_capacity and stepping are meaningless
here and ignored (those set away from their defaults are recorded in info["ignored_numerics"]).

Units: the scene's (diameter, mass, k_B = 1 by default); temperatures are energies per degree
of freedom, T_tr = m <|v - V_cm|^2> / 2, T_rot = I <w^2>, I = q m (sigma/2)^2.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from ._rng import _GOLDEN, mix64
from ._validate import ParameterError
from .collision import CollisionRule, collide
from .meanfield import pair_correlation
from .output import RunResult

__all__ = ["run", "run_batch", "DSMCState", "Constants", "trace_count", "DEFAULT_DT_FACTOR", "KICK_SAWTOOTH", "METHODS",
           # the kernel's pieces (the engine roughgas.engines.DSMC and the tests use them)
           "initial_state", "constants", "n_candidates", "collide_step", "kick", "speed2_bound", "numpy_state",
           "sequential_constants", "advance_sequential"]

#: fraction of the M / 2 A-B pairs drawn as NTC candidates per step (see the module docstring).
DEFAULT_DT_FACTOR = 0.05

#: relative height of the driving saw-tooth: kicks come every span with m xi0^2 span = this x T_tr.
KICK_SAWTOOTH = 0.1

#: the two implementations: "sequential" (default, roughgas.dsmc_sequential) and "ntc" (this module's JAX engine).
METHODS = ("sequential", "ntc")

_KICK_STREAM = np.uint64(0x3C6EF372FE94F82B)


_mix = mix64  # SplitMix64 finaliser (uint64 -> uint64)


def _seed_base(seed: int) -> np.uint64:
    with np.errstate(over="ignore"):
        return mix64(np.uint64(seed) * _GOLDEN + np.uint64(0x5DEECE66D))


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
    collisions: collisions since the counter was reset; last_dt: the time span the last kick
    covered [time];
    ghost: for odd N, the index of an inert extra particle (v = w = 0) that keeps the arrays
    even (None for even N).
    """

    v: jnp.ndarray
    w: jnp.ndarray
    step: jnp.ndarray
    collisions: jnp.ndarray
    last_dt: jnp.ndarray
    ghost: jnp.ndarray | None = None


class Constants(NamedTuple):
    rule: CollisionRule
    xi0: jnp.ndarray
    rate: jnp.ndarray  # c = 2 n sigma chi [1 / length]: a tested pair collides with P = c |g| dt / f
    kick_sawtooth: jnp.ndarray  # kick span: m xi0^2 span = kick_sawtooth T_tr
    radius: jnp.ndarray
    mass: jnp.ndarray
    inertia: jnp.ndarray
    base: jnp.ndarray  # uint64 RNG stream base


_TRACES = {"advance": 0}


def trace_count() -> int:
    """How many times the chunk function has been traced (compiled) in this process."""
    return _TRACES["advance"]


def n_candidates(M: int, dt_factor: float) -> int:
    """Candidate pairs per collision step: a fraction ``dt_factor`` of the M / 2 A-B pairs."""
    half = M // 2
    return max(1, min(half, int(round(dt_factor * half))))


def _n_real(state: DSMCState) -> int:
    """Number of real particles (the arrays carry one extra, inert ghost when N is odd)."""
    return state.v.shape[-2] - (0 if state.ghost is None else 1)


def speed2_bound(v):
    """max_i |v_i|^2 (float64) [velocity^2]: G = 2 sqrt(bound) majorises every |v_i - v_j|."""
    return jnp.max(jnp.sum(v.astype(jnp.float64) ** 2, axis=-1))


def _collide_candidates(consts: Constants, va, vb, wa, wb, U, g_eff, real):
    """The NTC test and the collision of one scene's candidate pairs (arrays (n_c, 2) and (n_c,)).

    A pair with |g| = |va - vb| collides iff x = U g_eff < |g| (and ``real``: no ghost); then
    b = 2 x / |g| - 1 is uniform on (-1, 1) and the normal is n = sqrt(1 - b^2) g^ + b z x g^.
    Returns (va', vb', wa', wb', accept), unchanged where not accepted.
    """
    dtype = va.dtype
    g = va - vb
    gabs = jnp.sqrt(jnp.sum(g * g, axis=-1))
    x = U * g_eff  # accept iff U < |g| / g_eff; then b = 2 U g_eff / |g| - 1
    accept = (x < gabs) & real
    ok = gabs > 0
    gs = jnp.where(ok, gabs, 1.0)
    b = jnp.where(accept, 2.0 * x / gs - 1.0, 0.0)
    ghat = g / gs[:, None]
    cb = jnp.sqrt(jnp.maximum(1.0 - b * b, 0.0))
    normal = cb[:, None] * ghat + b[:, None] * jnp.stack([-ghat[:, 1], ghat[:, 0]], axis=-1)
    rule = jax.tree_util.tree_map(lambda y: y.astype(dtype), consts.rule)
    va2, vb2, wa2, wb2, _ = collide(rule, va, vb, wa, wb, normal, radius=consts.radius.astype(dtype),
                                    mass=consts.mass.astype(dtype))
    acc2 = accept[:, None]
    return (jnp.where(acc2, va2, va), jnp.where(acc2, vb2, vb), jnp.where(accept, wa2, wa),
            jnp.where(accept, wb2, wb), accept)


def collide_step(state: DSMCState, consts: Constants, vmax2, remaining, n_cand: int):
    """One NTC collision step of length min(dt_ntc, remaining) for a batch; returns (state, vmax2, dt).

    Every leaf of ``state`` and ``consts`` and ``vmax2``, ``remaining`` carry a leading batch
    axis B (B = 1 for a single scene). The candidates of all scenes are gathered from and
    scattered back into the arrays flattened to (B M, ...) with row indices b M + i (plain row
    gathers and scatters; a ``vmap`` of a one-scene step gives batched gathers, which XLA's CPU
    backend runs more slowly: the engine's chunk was ~6% faster for one scene and 5-13% for a
    batch of 8, benchmarks/engines/throughput.md); the per-pair arithmetic
    (``_collide_candidates``) is vmapped. Results are bitwise those of the one-scene step.

    ``vmax2`` >= max_i |v_i|^2 on entry (a tracked bound, exact: it only grows between the
    O(N) recomputations after each kick) and on exit.
    """
    v, w = state.v, state.w
    dtype = v.dtype
    B, M = v.shape[0], v.shape[1]  # M even: N, or N + 1 with a ghost (v = w = 0, never collides, never kicked)
    N = _n_real(state)
    half = M // 2
    # fraction of candidate pairs without the ghost (the ghost is in one half: 1 / half of them)
    q = 1.0 - (M - N) / half
    u = jax.vmap(lambda base, k: _bits(base, k, n_cand + 2))(consts.base, state.step * np.uint64(n_cand + 2))
    sa = ((u[:, 0] >> np.uint64(11)).astype(jnp.float64) * (2.0**-53) * half).astype(jnp.int32)
    sb = ((u[:, 1] >> np.uint64(11)).astype(jnp.float64) * (2.0**-53) * half).astype(jnp.int32)
    U = ((u[:, 2:] >> np.uint64(11)).astype(jnp.float64) + 0.5) * (2.0**-53)

    g_max = 2.0 * jnp.sqrt(vmax2)
    safe_g = jnp.where(g_max > 0, g_max, 1.0)
    dt_full = jnp.where(g_max > 0, 2.0 * n_cand * q / (N * consts.rate * safe_g), jnp.inf)
    dt = jnp.minimum(dt_full, remaining)
    # a candidate collides with probability P = (dt / dt_full) |g| / g_max <= 1
    g_eff = (safe_g * jnp.where(dt > 0, dt_full / jnp.where(dt > 0, dt, 1.0), jnp.inf)).astype(dtype)

    j = jnp.arange(n_cand, dtype=jnp.int32)[None, :]
    if n_cand == half:  # every A-B pair of a random rotation of B against A
        ia = jnp.broadcast_to(j, (B, n_cand))
        ib = half + (j + ((sb - sa) % half)[:, None]) % half
    else:
        ia = (sa[:, None] + j) % half
        ib = half + (sb[:, None] + j) % half
    row = (M * jnp.arange(B, dtype=jnp.int32))[:, None]
    fa, fb = ia + row, ib + row  # rows of the flattened (B M) arrays
    vf, wf = v.reshape(B * M, 2), w.reshape(B * M)
    va, vb, wa, wb = vf[fa], vf[fb], wf[fa], wf[fb]  # (B, n_c, 2), (B, n_c)
    if state.ghost is not None:
        real = (ia != state.ghost[:, None]) & (ib != state.ghost[:, None])
    else:
        real = jnp.ones(ia.shape, bool)
    va2, vb2, wa2, wb2, accept = jax.vmap(_collide_candidates)(consts, va, vb, wa, wb, U.astype(dtype), g_eff, real)
    vf = vf.at[fa].set(va2, unique_indices=True).at[fb].set(vb2, unique_indices=True)
    wf = wf.at[fa].set(wa2, unique_indices=True).at[fb].set(wb2, unique_indices=True)
    sp2 = jnp.maximum(jnp.sum(va2.astype(jnp.float64) ** 2, axis=-1), jnp.sum(vb2.astype(jnp.float64) ** 2, axis=-1))
    vmax2 = jnp.maximum(vmax2, jnp.max(sp2, axis=-1))
    new = state._replace(v=vf.reshape(B, M, 2), w=wf.reshape(B, M),
                         step=state.step + jnp.where(dt > 0, np.uint64(1), np.uint64(0)),
                         collisions=state.collisions + jnp.sum(accept, axis=-1, dtype=jnp.int64))
    return new, vmax2, dt


def kick(state: DSMCState, consts: Constants, span):
    """Momentum-conserving Gaussian kicks for the time ``span`` since the last kick.

    v_i += xi0 sqrt(span) (z_i - mean z), z_i ~ N(0, 1) per component (Box-Muller; deviates
    drawn in float32: 24-bit uniforms, |z| < 5.9; the kick is added in the state's precision).
    The stream slots are keyed by the collision-step counter (at least one step separates two
    kicks). Returns the state with last_dt = span.
    """
    v = state.v
    dtype = v.dtype
    M = v.shape[0]
    N = _n_real(state)
    u1, u2 = _uniform_pairs32(consts.base ^ _KICK_STREAM, state.step * np.uint64(M), M)
    z1, z2 = _normals(u1, u2)
    z = jnp.stack([z1, z2], axis=-1).astype(dtype)  # mean removed in the state's precision
    if state.ghost is not None:
        z = jnp.where((jnp.arange(M) == state.ghost)[:, None], 0.0, z)
        z = z - jnp.sum(z, axis=0) / N
        z = jnp.where((jnp.arange(M) == state.ghost)[:, None], 0.0, z)
    else:
        z = z - jnp.mean(z, axis=0)
    amp = consts.xi0 * jnp.sqrt(span)
    return state._replace(v=v + amp.astype(dtype) * z, last_dt=span)


def _kick_span(state: DSMCState, consts: Constants, T_tr=None):
    """Time between kicks: m xi0^2 span = kick_sawtooth x T_tr (inf without driving) [time].

    ``T_tr``: the state's m <|v - V|^2> / 2 if already known (``temperatures``' third value).
    """
    if T_tr is None:
        v = state.v.astype(jnp.float64)
        N = _n_real(state)
        mean_v = jnp.sum(v, axis=0) / N
        T_tr = 0.5 * consts.mass * (jnp.sum(v * v) / N - jnp.sum(mean_v**2))
    power = consts.mass * consts.xi0**2
    return jnp.where(power > 0, consts.kick_sawtooth * T_tr / jnp.where(power > 0, power, 1.0), jnp.inf)


def temperatures(state: DSMCState, consts: Constants):
    """(T_tr at the saw-tooth mid-point, T_rot, T_tr now) [energy] (the ghost, at rest, adds nothing)."""
    v = state.v.astype(jnp.float64)
    N = _n_real(state)
    mean_v = jnp.sum(v, axis=0) / N
    T_now = 0.5 * consts.mass * (jnp.sum(v * v) / N - jnp.sum(mean_v**2))
    T_tr = T_now - 0.5 * consts.mass * consts.xi0**2 * (1.0 - 1.0 / N) * state.last_dt
    T_rot = consts.inertia * jnp.sum(state.w.astype(jnp.float64) ** 2) / N
    return T_tr, T_rot, T_now


def _advance_interval(state: DSMCState, consts: Constants, delta, n_cand: int, vmax2, span):
    """Advance a batch (leading axis on every leaf) by exactly ``delta`` (B,) [time].

    ``vmax2`` (B,) = max_i |v_i|^2 and ``span`` (B,) = ``_kick_span`` of the state (carried from
    the previous interval: the re-mix permutes the particles, which leaves both unchanged).
    Returns (state, steps (B,), vmax2). Each scene's interval is tiled by n_k = ceil(delta / span)
    equal kick spans s = delta / n_k (span from ``_kick_span`` at the interval's start);
    collision steps are shortened to land on each kick time k s, and a kick for s follows.
    Equal spans make the sample taken after the interval's last kick, minus half its expected
    energy, the saw-tooth's mean (a shorter last tooth would sit above it by (1 - s'/s) h / 2).

    The loops run over the whole batch with unbatched conditions (any scene still active):
    a scene that has reached its kick time takes no-op steps (dt = 0: no collision, no RNG
    slot used) until the others catch up, so every scene follows exactly the trajectory it
    has alone, and no step costs O(N) (a vmapped while loop would select whole states).
    """
    step = collide_step
    kick_batch = jax.vmap(kick)
    n_k = jnp.where(delta > 0, jnp.maximum(1.0, jnp.ceil(delta / span - 1e-9)), 1.0)
    s_k = delta / n_k
    bound = jax.vmap(speed2_bound)

    def inner_cond(c):
        return jnp.any(c[2] < c[3])

    def inner_body(c):
        s, vmax2, tau, t_kick, k, n = c
        rem = jnp.maximum(t_kick - tau, 0.0)
        s, vmax2, dt = step(s, consts, vmax2, rem, n_cand)
        active = rem > 0
        tau = jnp.where(active & (dt >= rem), t_kick, tau + dt)
        return s, vmax2, tau, t_kick, k, n + active

    def outer_cond(c):
        return jnp.any(c[2] < delta)

    def outer_body(c):
        s, vmax2, tau, t_kick, k, n = c
        running = tau < delta
        t_kick = jnp.where(running, jnp.where(k + 1 >= n_k, delta, (k + 1) * s_k), tau)
        t0 = tau
        s, vmax2, tau, t_kick, k, n = jax.lax.while_loop(inner_cond, inner_body, (s, vmax2, tau, t_kick, k, n))
        # scenes already done get a zero-amplitude kick (v + 0 z = v exactly) and keep last_dt;
        # selecting between whole kicked and unkicked states would cost O(N) copies
        last_dt = s.last_dt
        s = kick_batch(s, consts, jnp.where(running, tau - t0, 0.0))
        s = s._replace(last_dt=jnp.where(running, s.last_dt, last_dt))
        return s, jnp.where(running, bound(s.v), vmax2), tau, t_kick, k + running, n

    z = jnp.zeros_like(delta)
    init = (state, vmax2, z, z, z, jnp.zeros(delta.shape, jnp.int64))
    state, vmax2, _, _, _, n = jax.lax.while_loop(outer_cond, outer_body, init)
    return state, n, vmax2


def _remix(state: DSMCState, consts: Constants):
    """Rotate the whole particle array by a random offset (re-mixes the halves A and B)."""
    M = state.v.shape[0]
    u = _uniforms(consts.base ^ np.uint64(0xA5A5A5A5A5A5A5A5), state.step, 1)
    r = jnp.minimum((u[0] * M).astype(jnp.int32), M - 1)
    ghost = None if state.ghost is None else (state.ghost + r) % M
    # the rotation as one gather (new[i] = old[(i - r) mod M]): no doubled copies of v and w
    src = jnp.arange(M, dtype=jnp.int32) - r
    src = jnp.where(src < 0, src + M, src)
    return state._replace(v=state.v[src], w=state.w[src], ghost=ghost)


def _advance(state: DSMCState, consts: Constants, deltas, n_cand: int):
    """Advance a batch (leading axis B on every leaf) through the sample intervals ``deltas``
    (B, K), returning (state, samples).

    samples: dict of (B, K) arrays T_tr, T_rot [energy], collisions (cumulative), steps.
    """
    _TRACES["advance"] += 1

    def one(carry, delta):
        s, vmax2, span = carry
        s = jax.vmap(_remix)(s, consts)
        s, n, vmax2 = _advance_interval(s, consts, delta, n_cand, vmax2, span)
        T_tr, T_rot, T_now = jax.vmap(temperatures)(s, consts)
        span = jax.vmap(_kick_span)(s, consts, T_now)
        return (s, vmax2, span), {"T_tr": T_tr, "T_rot": T_rot, "collisions": s.collisions, "steps": n}

    init = (state, jax.vmap(speed2_bound)(state.v), jax.vmap(_kick_span)(state, consts))
    (state, _, _), out = jax.lax.scan(one, init, deltas.T)
    return state, {k: x.T for k, x in out.items()}


def _advance_single(state: DSMCState, consts: Constants, deltas, n_cand: int):
    """``_advance`` for one scene (no leading axis): a batch of one."""
    add = lambda t: jax.tree_util.tree_map(lambda a: a[None], t)  # noqa: E731
    state, out = _advance(add(state), add(consts), deltas[None], n_cand)
    return jax.tree_util.tree_map(lambda a: a[0], state), {k: x[0] for k, x in out.items()}


def numpy_state(state: DSMCState) -> DSMCState:
    """The batched state as writable NumPy arrays (the sequential kernel updates v, w in place)."""
    return DSMCState(np.array(state.v), np.array(state.w), np.array(state.step, np.uint64),
                     np.array(state.collisions, np.int64), np.array(state.last_dt, np.float64), None)


def sequential_constants(consts: Constants) -> dict:
    """The constants as the sequential kernel takes them: "rule" (the batch's CollisionRule, (B,)
    leaves) and a dict of (B,) NumPy arrays for the rest."""
    cd = {"base": consts.base, "xi0": consts.xi0, "rate": consts.rate, "kick_sawtooth": consts.kick_sawtooth,
          "radius": consts.radius, "mass": consts.mass}
    out = {k: np.atleast_1d(np.asarray(x)) for k, x in cd.items()}
    out["rule"] = consts.rule
    return out


def advance_sequential(state: DSMCState, consts: dict, deltas, n_cand: int = 0):
    """``_advance`` with the sequential kernel (``roughgas.dsmc_sequential``) for a batch.

    ``consts``: from ``sequential_constants``; ``n_cand`` is unused (the NTC chunk's signature).
    Same state and samples as the NTC chunk (``steps``: candidates per interval).
    A numba compilation (first call in a process without the on-disk cache) counts in ``trace_count``.
    """
    from . import dsmc_sequential

    compiled = dsmc_sequential.compiled_signatures()
    v, w = state.v, state.w
    step, coll, last, out = dsmc_sequential.advance(v, w, np.asarray(state.step, np.uint64),
                                                    np.asarray(state.collisions, np.int64),
                                                    np.asarray(state.last_dt, np.float64), consts, np.asarray(deltas, np.float64))
    _TRACES["advance"] += dsmc_sequential.compiled_signatures() - compiled
    return DSMCState(v, w, step, coll, last, None), out


def _compiler_options() -> dict:
    """XLA options for the chunk functions: no YNNPACK fusions on the CPU backend.

    The engine's per-interval O(N) reductions (max |v|^2 for the majorant, the sums in the
    kick's mean, the kick span and the temperatures) are lowered to YNNPACK fusions by default,
    which cost ~40-85 us each at N = 11025 in float64 against ~10-30 us for XLA's own loops:
    ~100-130 us of the ~390 us fixed cost per sample interval (benchmarks/engines/throughput.md).
    Scoped to these two jits (not a process-wide flag); the option is dropped if this jaxlib does
    not know it. It changes the summation order, hence the trajectory's last bits, not its law.
    """
    opts = {"xla_cpu_experimental_ynn_fusion_type": ""}
    try:
        jax.jit(lambda x: x + 1.0, compiler_options=opts).lower(1.0).compile()
    except Exception:  # a jax / XLA without the option (or jit's compiler_options): default lowering
        return {}
    return opts


_COMPILER_OPTIONS = _compiler_options()
_JIT_OPTIONS = {"compiler_options": _COMPILER_OPTIONS} if _COMPILER_OPTIONS else {}
advance_jit = jax.jit(_advance_single, static_argnums=3, **_JIT_OPTIONS)
advance_batch_jit = jax.jit(_advance, static_argnums=3, **_JIT_OPTIONS)


# ----------------------------------------------------------------------------------------------
# Host side: scenes, protocol, checkpoints
# ----------------------------------------------------------------------------------------------


def constants(scene, *, equilibrate: bool, kick_sawtooth: float = None) -> Constants:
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
    return Constants(
        rule=CollisionRule(*(jnp.asarray(x, f) for x in (rule.normal_restitution, rule.max_tangential_restitution,
                                                          rule.friction, rule.inertia_factor))),
        xi0=jnp.asarray(xi0, f), rate=jnp.asarray(rate, f), kick_sawtooth=jnp.asarray(KICK_SAWTOOTH if kick_sawtooth is None else kick_sawtooth, f), radius=jnp.asarray(a, f),
        mass=jnp.asarray(p.mass, f), inertia=jnp.asarray(p.inertia_factor * p.mass * a * a, f),
        base=jnp.asarray(_seed_base(scene.protocol.seed), jnp.uint64),
    )


def dtype_of(scene):
    return jnp.float32 if scene.numerics.dtype == "float32" else jnp.float64


def initial_state(scene, ghost: bool = True) -> DSMCState:
    """Gaussian velocities at T0 (zero mean, rescaled to T0 exactly), Gaussian spins at T_rot0.

    ``ghost``: append the NTC engine's inert ghost particle when N is odd.
    """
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
    if N % 2 and ghost:  # append the inert ghost at rest
        v = np.concatenate([v, np.zeros((1, 2))])
        w = np.concatenate([w, np.zeros(1)])
        ghost = jnp.asarray(N, jnp.int32)
    else:
        ghost = None
    dt = dtype_of(scene)
    return DSMCState(jnp.asarray(v, dt), jnp.asarray(w, dt), jnp.asarray(0, jnp.uint64),
                     jnp.asarray(0, jnp.int64), jnp.asarray(0.0, jnp.float64), ghost)


def schedule(scene):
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


def check_batch(scenes: Sequence) -> None:
    if not scenes:
        raise ParameterError("run_batch needs at least one scene")
    N = {s.particles.N for s in scenes}
    if len(N) > 1:
        raise ParameterError(f"run_batch: all scenes need the same [particles] N; got {sorted(N)}")
    S = {len(schedule(s)[0]) for s in scenes}
    if len(S) > 1:
        raise ParameterError("run_batch: all scenes need the same number of samples (duration / sample_interval)")
    dts = {dtype_of(s) for s in scenes}
    if len(dts) > 1:
        raise ParameterError("run_batch: all scenes need the same [numerics] dtype")


def run_batch(scenes: Sequence, *, progress: bool = False, checkpoint_dir=None, resume: bool = False,
              method: str = "sequential", dt_factor: float = None, kick_sawtooth: float = None,
              **kwargs) -> list[RunResult]:
    """Run several scenes with the same N (and number of samples) as one batch.

    Returns one ``RunResult`` per scene (see ``run``). Scenes may differ in every physical
    and protocol value; each keeps its own seed and random stream. ``method="sequential"``
    runs the scenes in parallel threads (one per core), ``"ntc"`` as one vmapped computation.
    The engine is ``roughgas.engines.DSMC`` under the protocol driver ``roughgas.engines.run``
    (``kwargs``: its allow_large, on_checkpoint).
    """
    from .engines import DSMC, run as drive  # the engine lives above this module (roughgas.engines)

    engine = DSMC(method=method, dt_factor=dt_factor, kick_sawtooth=kick_sawtooth)
    return drive(engine, list(scenes), progress=progress, checkpoint_dir=checkpoint_dir, resume=resume, **kwargs)


def run(scene, *, progress: bool = False, checkpoint_dir=None, resume: bool = False, method: str = "sequential",
        dt_factor: float = None, kick_sawtooth: float = None, **kwargs) -> RunResult:
    """Simulate one scene with DSMC; returns a ``roughgas.output.RunResult``.

    Samples t = 0, sample_interval, ... duration [time] (t = 0 when driving starts): T_tr, T_rot
    [energy] and cumulative collisions since t = 0. info: engine, seed, N, wall_s, compile_s
    (wall time of the chunks that compiled, including running them), collisions_per_s (over
    chunks that did not compile), dt (mean time step) and steps, ignored_numerics, dtype.
    With ``checkpoint_dir`` a checkpoint is written there (atomically); ``resume=True``
    continues from it on the identical trajectory. ``method``: ``"sequential"`` (default; one
    candidate pair at a time, no time step, ``roughgas.dsmc_sequential``) or ``"ntc"`` (the
    vectorised JAX engine of this module: jit/vmap-able, O(dt_factor) time-step error).
    ``dt_factor`` in (0, 1], ntc only: the fraction of the N / 2 pairs drawn as candidates per
    step (dt is proportional to it; default ``DEFAULT_DT_FACTOR``); ``kick_sawtooth`` in (0, 1]:
    the driving saw-tooth's relative height (default ``KICK_SAWTOOTH``). Both are convergence
    knobs (smaller is more accurate and slower).
    """
    return run_batch([scene], progress=progress, checkpoint_dir=checkpoint_dir, resume=resume, method=method,
                     dt_factor=dt_factor, kick_sawtooth=kick_sawtooth, **kwargs)[0]
