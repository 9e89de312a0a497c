r"""Sequential DSMC kernel: one candidate pair at a time, no time-step error (compiled with numba).

``roughgas.dsmc`` (method ``"sequential"``, the default) runs the homogeneous Enskog-Boltzmann
gas with this kernel; the vectorised JAX engine there (method ``"ntc"``) tests disjoint blocks
of pairs in parallel steps instead, which costs a time-step error and, on a CPU, ~3x the time.

The process (Kac's master equation for the N velocities and spins, with the Enskog rate):
each unordered pair (i, j) collides at the rate c |g_ij| / (N - 1), c = 2 n sigma chi, so that
every particle collides at the Enskog frequency nu = c <|g|> for any N; the impact parameter
b = sin(angle(n, g)) of a collision is uniform on (-1, 1). It is simulated exactly by
uniformisation: with a majorant G >= max |g_ij|, candidate pairs (i, j), uniform over the
N (N - 1) / 2 pairs, come at the total rate N c G / 2 (one every dt_c = 2 / (N c G) in time;
the deterministic spacing, rather than exponential waiting times, changes only the O(1/sqrt(n))
jitter of the number of candidates n in a span, not the law of the sequence), and a candidate
collides with probability |g| / G. The accepted uniform U < |g| / G also gives the impact
parameter, b = 2 U G / |g| - 1. Each candidate sees the velocities left by all earlier
collisions: a particle may collide any number of times per unit time, and there is no step.
G = 2 sqrt(B), B >= max_i |v_i|^2 an exact bound: recomputed after each kick and raised by
each collision's new speeds. A candidate cut by the next kick time counts as the fraction of
dt_c it covers (its acceptance is scaled by that fraction). Per collision ~5 candidates
(acceptance <|g|> / G ~ 0.2 for a Maxwellian of N ~ 1e4).

Driving, sampling and protocol are those of the NTC engine (see ``roughgas.dsmc``): each
sample interval is tiled by equal kick spans s (m xi0^2 s = kick_sawtooth T_tr at the interval's
start), and at each k s every particle gets v_i += xi0 sqrt(s) (z_i - mean z) with z_i ~ N(0, 1)
per component (exact injected power, momentum conserved); samples report the saw-tooth's mean.
The normals come from the ziggurat method (Marsaglia & Tsang 2000, 256 layers; exact: the
rejection steps make the law the normal one), two from each 64-bit word (23-bit abscissae;
a draw outside its layer's core finishes with 52-bit ones): ~1.5 ns each against ~18 ns for a
libm Box-Muller, which made the kicks cost more than the collisions at r_n = 0.95.

Random numbers: one counter-based SplitMix64 stream per scene, word k = mix(base + k golden);
the counter (``DSMCState.step``) advances by every word used (2 per candidate, ~2 per normal),
so a run is a pure function of (scene, seed) and a resumed run is the identical trajectory.

Cost (2-core Xeon, N = 11025, phi = 0.34; benchmarks/engines/throughput.md): ~10 ns per
candidate, ~50 ns per collision in the candidate loop, plus ~3 ns per particle and kick.
Arithmetic in float64; float32 storage rounds v and w after each update.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit

from ._rng import _GOLDEN, _M1, _M2  # the package's SplitMix64 constants

__all__ = ["advance", "standard_normals", "collide_pair", "_ZIG_R"]

_MASK32 = np.uint64(0xFFFFFFFF)
_MASK52 = np.uint64((1 << 52) - 1)
_INV53 = 2.0**-53

# numba compiles on first use and caches the machine code next to this file (__pycache__);
# error_model="numpy": float division by zero gives inf (a zero-length last candidate) instead
# of raising; nogil: batches run scenes in threads.
_JIT = dict(cache=True, nogil=True, error_model="numpy")


def _ziggurat_tables(bits: int, layers: int = 256, r: float = 3.6541528853610088, area: float = 4.92867323399e-3):
    """Marsaglia-Tsang ziggurat tables for f(x) = exp(-x^2 / 2) with ``bits``-bit integer abscissae.

    Layer 0 is the base strip (rectangle of width area / f(r) holding the tail beyond r);
    layer i >= 1 has width x_i (x_1 the narrowest, x_255 = r) and spans f in [f_i, f_{i-1}].
    A draw x = u w[i] (0 <= u < 2^bits) lies in the layer's core, under the curve for sure,
    when u < k[i] (x < x_{i-1}); otherwise the wedge (or tail) test decides.
    Returns (k, w, f, r).
    """
    m = 2.0**bits
    k = np.zeros(layers, np.int64)
    w = np.zeros(layers)
    f = np.zeros(layers)
    dn = tn = r
    q = area / math.exp(-0.5 * dn * dn)
    k[0] = int(dn / q * m)
    k[1] = 0
    w[0] = q / m
    w[layers - 1] = dn / m
    f[0] = 1.0
    f[layers - 1] = math.exp(-0.5 * dn * dn)
    for i in range(layers - 2, 0, -1):
        dn = math.sqrt(-2.0 * math.log(area / dn + math.exp(-0.5 * dn * dn)))
        k[i + 1] = int(dn / tn * m)
        tn = dn
        f[i] = math.exp(-0.5 * dn * dn)
        w[i] = dn / m
    return k, w, f, r


_ZIG_K, _ZIG_W, _ZIG_F, _ZIG_R = _ziggurat_tables(52)  # one normal from a 64-bit word
_ZIG_K23, _ZIG_W23, _, _ = _ziggurat_tables(23)  # two from a word, 32 bits each (kicks)
#: the ziggurat tables as the kernels take them (separate arguments: a tuple of arrays costs
#: reference counting in every inlined call, 20x the cost of a normal)
_ZIG = (_ZIG_K, _ZIG_W, _ZIG_K23, _ZIG_W23, _ZIG_F, _ZIG_R)
#: the ziggurat's tail start r (a normal beyond it comes from the exact tail sampler)
ZIGGURAT_R = _ZIG_R


@njit(inline="always")
def _word(base, counter):
    """SplitMix64 word number ``counter`` of the stream ``base`` (uint64)."""
    z = base + counter * _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


@njit(inline="always")
def _uniform(z):
    """A uniform on the open interval (0, 1) from the top 53 bits of a word."""
    return (np.float64(z >> np.uint64(11)) + 0.5) * _INV53


@njit(inline="always", error_model="numpy")
def _outside_core(x, layer, base, counter, zf, zr):
    """The ziggurat's test for a draw x beyond its layer's core: (accepted, value, counter).

    Layer 0: a sample of the tail beyond r (Marsaglia 1964; always accepted); else x is kept
    when a uniform height in the layer's wedge falls under the curve.
    """
    if layer == 0:
        while True:
            xx = -math.log(_uniform(_word(base, counter))) / zr
            yy = -math.log(_uniform(_word(base, counter + np.uint64(1))))
            counter += np.uint64(2)
            if yy + yy > xx * xx:
                return True, (zr + xx if x >= 0 else -(zr + xx)), counter
    y = zf[layer] + (zf[layer - 1] - zf[layer]) * _uniform(_word(base, counter))
    return y < math.exp(-0.5 * x * x), x, counter + np.uint64(1)


@njit(inline="always", error_model="numpy")
def _normal(base, counter, zk, zw, zf, zr):
    """One N(0, 1) variate by the ziggurat method (52-bit abscissa); returns (x, counter)."""
    while True:
        z = _word(base, counter)
        counter += np.uint64(1)
        layer = np.int64(z & np.uint64(0xFF))
        u = np.int64((z >> np.uint64(9)) & _MASK52)  # int64: one instruction to float64 (uint64 is not)
        x = np.float64(u) * zw[layer]
        if (z >> np.uint64(8)) & np.uint64(1):
            x = -x
        if u < zk[layer]:
            return x, counter
        ok, x, counter = _outside_core(x, layer, base, counter, zf, zr)
        if ok:
            return x, counter


@njit(inline="always")
def _half_core(h, zk23, zw23):
    """The ziggurat draw from the 32-bit half h of a word (8 bits layer, 1 sign, 23 abscissa).

    Returns (x, layer, in_core); a draw outside its core goes to ``_half_rest``.
    """
    layer = np.int64(h & np.uint64(0xFF))
    u = np.int64(h >> np.uint64(9))
    x = np.float64(u) * zw23[layer]
    if (h >> np.uint64(8)) & np.uint64(1):
        x = -x
    return x, layer, u < zk23[layer]


@njit(**_JIT)
def _half_rest(x, layer, base, counter, zk, zw, zf, zr):
    """Finish a half-word draw outside its core (~1.5% of them): the wedge or tail test, and
    after a rejection an independent 52-bit ``_normal`` draw (a rejection sampler's retry
    need not use the same precision). Returns (x, counter)."""
    ok, x, counter = _outside_core(x, layer, base, counter, zf, zr)
    if ok:
        return x, counter
    return _normal(base, counter, zk, zw, zf, zr)


@njit(**_JIT)
def _fill_normal_pairs(out, base, counter, zk, zw, zk23, zw23, zf, zr):
    """out[:] = N(0, 1) variates, two per word as in the kicks (len(out) even); returns counter."""
    for i in range(out.shape[0] // 2):
        z = _word(base, counter)
        counter += np.uint64(1)
        x, layer, core = _half_core(z & _MASK32, zk23, zw23)
        if not core:
            x, counter = _half_rest(x, layer, base, counter, zk, zw, zf, zr)
        y, layer, core = _half_core(z >> np.uint64(32), zk23, zw23)
        if not core:
            y, counter = _half_rest(y, layer, base, counter, zk, zw, zf, zr)
        out[2 * i] = x
        out[2 * i + 1] = y
    return counter


@njit(**_JIT)
def _fill_normals(out, base, counter, zk, zw, zf, zr):
    """out[:] = N(0, 1) variates, one per 64-bit word (52-bit abscissae); returns counter."""
    for i in range(out.shape[0]):
        x, counter = _normal(base, counter, zk, zw, zf, zr)
        out[i] = x
    return counter


def standard_normals(n: int, seed: int = 0, counter: int = 0, pairs: bool = True):
    """n N(0, 1) variates of the kernel's ziggurat from stream ``seed`` (for tests and checks).

    ``pairs``: two variates per word as in the kicks (n even), else one per word (52-bit).
    Returns (values, counter after the words used).
    """
    if pairs and n % 2:
        raise ValueError(f"n = {n}: pairs need an even n")
    out = np.empty(n)
    if pairs:
        end = _fill_normal_pairs(out, np.uint64(seed), np.uint64(counter), *_ZIG)
    else:
        end = _fill_normals(out, np.uint64(seed), np.uint64(counter), _ZIG_K, _ZIG_W, _ZIG_F, _ZIG_R)
    return out, int(end)


@njit(**_JIT)
def _shift_and_sums(v, w, shift_x, shift_y):
    """v -= shift in place; returns (max_i |v_i|^2, sum v_x, sum v_y, sum |v|^2, sum w^2) in float64."""
    vmax2 = 0.0
    sx = 0.0
    sy = 0.0
    s2 = 0.0
    srot = 0.0
    for p in range(v.shape[0]):
        v[p, 0] -= shift_x
        v[p, 1] -= shift_y
        vx = np.float64(v[p, 0])
        vy = np.float64(v[p, 1])
        e = vx * vx + vy * vy
        vmax2 = max(vmax2, e)
        sx += vx
        sy += vy
        s2 += e
        srot += np.float64(w[p]) ** 2
    return vmax2, sx, sy, s2, srot


@njit(inline="always", error_model="numpy")
def collide_pair(v, w, i, j, gx, gy, gabs, b, r_n, rtm, kcoul, finite_mu, q, a):
    """The collision rule of ``roughgas.collision.collide`` for pair (i, j) in place (m = 1 units of J / m).

    With g = v_i - v_j = |g| g^ and n = sqrt(1 - b^2) g^ + b z x g^: g_n = sqrt(1 - b^2) |g|,
    g . t = -b |g| (t = z x n), g_ct = g . t + a (w_i + w_j); r_t = min(r_t^m, r_t^C).
    """
    cb = math.sqrt(max(1.0 - b * b, 0.0))
    inv = 1.0 / gabs
    hx = gx * inv
    hy = gy * inv
    nx = cb * hx - b * hy
    ny = cb * hy + b * hx
    gn = cb * gabs
    gct = -b * gabs + a * (np.float64(w[i]) + np.float64(w[j]))
    rt = rtm
    if finite_mu:
        agct = abs(gct)
        if agct > 0.0:
            rc = -1.0 + kcoul * gn / agct
            if rc < rt:
                rt = rc
    jn = -0.5 * (1.0 + r_n) * gn  # J_n / m
    jt = -(0.5 * q / (1.0 + q)) * (1.0 + rt) * gct  # J_t / m (the constant factor is hoisted out of the loop)
    dvx = jn * nx - jt * ny
    dvy = jn * ny + jt * nx
    v[i, 0] += dvx
    v[i, 1] += dvy
    v[j, 0] -= dvx
    v[j, 1] -= dvy
    dw = jt * (1.0 / (q * a))
    w[i] += dw
    w[j] += dw


@njit(**_JIT)
def _advance_scene(v, w, base, counter, collisions, last_dt, deltas, r_n, rtm, mu, q, xi0, rate,
                   kick_sawtooth, a, mass, out_T_tr, out_T_rot, out_collisions, out_candidates,
                   zk, zw, zk23, zw23, zf, zr):
    """Advance one scene through the sample intervals ``deltas`` (in place on v, w).

    Returns (counter, collisions, last_dt). Fills per interval: T_tr (saw-tooth mean), T_rot,
    cumulative collisions and the number of candidates.
    """
    N = v.shape[0]
    n_u = np.uint64(N)
    n1_u = np.uint64(N - 1)
    s32 = np.uint64(32)
    kcoul = mu * (1.0 + r_n) * (1.0 + 1.0 / q) if math.isfinite(mu) else 0.0
    finite_mu = math.isfinite(mu)
    power = mass * xi0 * xi0
    inertia = q * mass * a * a
    vmax2, sx, sy, s2, _ = _shift_and_sums(v, w, 0.0, 0.0)
    T_now = 0.5 * mass * (s2 / N - (sx / N) ** 2 - (sy / N) ** 2)
    shift_x = 0.0
    shift_y = 0.0
    for k in range(deltas.shape[0]):
        delta = deltas[k]
        n_cand = 0
        if delta > 0.0:
            span = kick_sawtooth * T_now / power if power > 0.0 else math.inf
            n_k = max(1.0, math.ceil(delta / span - 1e-9))
            s_k = delta / n_k
            t = 0.0
            for kk in range(int(n_k)):
                t_kick = delta if kk + 1 >= n_k else (kk + 1) * s_k
                G = 2.0 * math.sqrt(vmax2)
                dtc = 2.0 / (N * rate * G)
                while G > 0.0:
                    thr = G
                    last = t + dtc >= t_kick
                    if last:  # the cut candidate: acceptance scaled by the fraction of dt_c it covers
                        thr = G * dtc / (t_kick - t)
                    else:
                        t += dtc
                    z1 = _word(base, counter)
                    z2 = _word(base, counter + np.uint64(1))
                    counter += np.uint64(2)
                    n_cand += 1
                    i = np.int64(((z1 >> s32) * n_u) >> s32)
                    j = np.int64(((z1 & _MASK32) * n1_u) >> s32)
                    if j >= i:
                        j += 1
                    gx = np.float64(v[i, 0]) - np.float64(v[j, 0])
                    gy = np.float64(v[i, 1]) - np.float64(v[j, 1])
                    g2 = gx * gx + gy * gy
                    x = _uniform(z2) * thr  # collide iff x < |g|
                    if x * x < g2:
                        gabs = math.sqrt(g2)
                        collide_pair(v, w, i, j, gx, gy, gabs, 2.0 * x / gabs - 1.0, r_n, rtm, kcoul,
                                      finite_mu, q, a)
                        collisions += 1
                        e = max(np.float64(v[i, 0]) ** 2 + np.float64(v[i, 1]) ** 2,
                                np.float64(v[j, 0]) ** 2 + np.float64(v[j, 1]) ** 2)
                        if e > vmax2:
                            vmax2 = e
                            G = 2.0 * math.sqrt(vmax2)
                            dtc = 2.0 / (N * rate * G)
                    if last:
                        break
                t = t_kick
                last_dt = s_k
                if power > 0.0:
                    # v_i += amp z_i and the new max |v|^2 in one pass; the mean kick amp <z> is
                    # removed at the interval's end (below): collisions see only differences
                    # v_i - v_j and G bounds them from the stored velocities, so deferring the
                    # uniform shift changes nothing but the stored frame in between.
                    amp = xi0 * math.sqrt(s_k)
                    zsx = 0.0
                    zsy = 0.0
                    vmax2 = 0.0
                    for p in range(N):
                        # two normals from one word (the ziggurat's core: ~98.5%); written out as in
                        # _fill_normal_pairs: an inlined helper returning (x, y, counter) made the
                        # whole kernel 3x slower with numba 0.68 (2.15e6 against 6.6e6 collisions/s,
                        # same process; measured, not understood)
                        z = _word(base, counter)
                        counter += np.uint64(1)
                        zx, layer, core = _half_core(z & _MASK32, zk23, zw23)
                        if not core:
                            zx, counter = _half_rest(zx, layer, base, counter, zk, zw, zf, zr)
                        zy, layer, core = _half_core(z >> np.uint64(32), zk23, zw23)
                        if not core:
                            zy, counter = _half_rest(zy, layer, base, counter, zk, zw, zf, zr)
                        zsx += zx
                        zsy += zy
                        v[p, 0] += amp * zx
                        v[p, 1] += amp * zy
                        vmax2 = max(vmax2, np.float64(v[p, 0]) ** 2 + np.float64(v[p, 1]) ** 2)
                    shift_x += amp * zsx / N
                    shift_y += amp * zsy / N
        # the interval's end: remove the kicks' mean (momentum conserved), sums for the samples
        vmax2, sx, sy, s2, srot = _shift_and_sums(v, w, shift_x, shift_y)
        shift_x = 0.0
        shift_y = 0.0
        T_now = 0.5 * mass * (s2 / N - (sx / N) ** 2 - (sy / N) ** 2)
        out_T_tr[k] = T_now - 0.5 * power * (1.0 - 1.0 / N) * last_dt
        out_T_rot[k] = inertia * srot / N
        out_collisions[k] = collisions
        out_candidates[k] = n_cand
    return counter, collisions, last_dt


def _advance_one(v, w, step, collisions, last_dt, consts, rule, deltas):
    K = deltas.shape[0]
    out = {"T_tr": np.empty(K), "T_rot": np.empty(K), "collisions": np.empty(K, np.int64),
           "steps": np.empty(K, np.int64)}
    c = consts
    r_n, rtm, mu, q = rule
    counter, coll, last = _advance_scene(
        v, w, np.uint64(c["base"]), np.uint64(step), np.int64(collisions), float(last_dt),
        np.ascontiguousarray(deltas, np.float64), r_n, rtm, mu, q,
        float(c["xi0"]), float(c["rate"]), float(c["kick_sawtooth"]), float(c["radius"]), float(c["mass"]),
        out["T_tr"], out["T_rot"], out["collisions"], out["steps"], *_ZIG)
    return int(counter), int(coll), float(last), out


def compiled_signatures() -> int:
    """How many type signatures of the kernel this process has compiled or loaded from the cache."""
    return len(_advance_scene.signatures)


def advance(v, w, step, collisions, last_dt, consts, deltas, *, threads: int | None = None):
    """Advance a batch of scenes through their sample intervals (NumPy in, NumPy out; v, w in place).

    Args:
        v: velocities (B, N, 2), w: spins (B, N) [float64 or float32, C-contiguous; updated in place].
        step, collisions: (B,) RNG counters and collision counts; last_dt: (B,) the span of each
            scene's last kick [time].
        consts: dict: "rule" (a ``roughgas.collision.CollisionRule`` with (B,) leaves: r_n, r_t^m,
            mu, q) and (B,) arrays base (uint64 stream base), xi0, rate (c = 2 n sigma chi),
            kick_sawtooth, radius, mass.
        deltas: (B, K) sample intervals [time] (0 = an empty interval: sampled, not advanced).
        threads: scenes run in this many threads (default: one per CPU, at most B).

    Returns (step, collisions, last_dt, samples) with samples a dict of (B, K) arrays T_tr,
    T_rot [energy], collisions (cumulative), steps (candidates per interval).
    """
    B = v.shape[0]
    rule = consts["rule"]  # the one carrier of (r_n, r_t^m, mu, q): read once per call, as floats per scene
    fields = [np.atleast_1d(np.asarray(x, np.float64)) for x in (rule.normal_restitution, rule.max_tangential_restitution,
                                                                rule.friction, rule.inertia_factor)]
    jobs = [(v[b], w[b], step[b], collisions[b], last_dt[b], {k: x[b] for k, x in consts.items() if k != "rule"},
             tuple(float(f[b]) for f in fields), deltas[b]) for b in range(B)]
    workers = max(1, min(B, threads or os.cpu_count() or 1))
    if workers == 1:
        res = [_advance_one(*job) for job in jobs]
    else:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            res = list(pool.map(lambda job: _advance_one(*job), jobs))
    step = np.array([r[0] for r in res], np.uint64)
    coll = np.array([r[1] for r in res], np.int64)
    last = np.array([r[2] for r in res])
    samples = {k: np.stack([r[3][k] for r in res]) for k in res[0][3]}
    return step, coll, last, samples
