"""Counter-based random numbers for the engines' hot loops (SplitMix64 + Box-Muller).

``jax.random.normal`` (threefry + inverse erf) costs ~1 ms for the 2N = 22050 normals of one
driving kick at N = 11025 on this CPU, more than a multistep window's own work; a SplitMix64
hash of a counter (Steele, Lea & Flood, OOPSLA 2014: the finaliser passes BigCrush) and the
Box-Muller transform give the same law for ~1/10 of that. Streams are pure functions of a
jax key and a counter, so runs stay reproducible from their seed and resumable.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


def mix64(z):
    """SplitMix64 finaliser (uint64 -> uint64, a bijection)."""
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    return z ^ (z >> np.uint64(31))


def stream_base(key):
    """uint64 stream base from a raw jax key (uint32[2], e.g. ``jax.random.PRNGKey``)."""
    data = jax.random.key_data(key) if jnp.issubdtype(key.dtype, jax.dtypes.prng_key) else key
    data = data.astype(jnp.uint64)
    return mix64((data[0] << np.uint64(32)) | data[1])


def uniforms(base, n: int):
    """n uniforms on the open interval (0, 1) (float64, 53 random bits) from slots 0 .. n - 1."""
    z = mix64(base + jnp.arange(1, n + 1, dtype=jnp.uint64) * _GOLDEN)
    return ((z >> np.uint64(11)).astype(jnp.float64) + 0.5) * (2.0**-53)


def normals(key, shape):
    """Independent N(0, 1) variates of ``shape`` from the stream of ``key`` (float32 values).

    Box-Muller in float32 (~3x cheaper than float64 here): each variate is exact to ~1e-7
    relative, far below anything a driving kick resolves; the tail reaches |z| ~ 5.6 (the
    24-bit uniforms' resolution), beyond 1e8 draws per kick.
    """
    size = int(np.prod(shape))
    half = (size + 1) // 2
    z = mix64(stream_base(key) + jnp.arange(1, half + 1, dtype=jnp.uint64) * _GOLDEN)
    scale = np.float32(2.0**-24)
    u1 = ((z >> np.uint64(40)).astype(jnp.float32) + np.float32(0.5)) * scale
    u2 = (((z >> np.uint64(8)) & np.uint64(0xFFFFFF)).astype(jnp.float32) + np.float32(0.5)) * scale
    r = jnp.sqrt(np.float32(-2.0) * jnp.log(u1))
    angle = np.float32(2.0 * np.pi) * u2
    # the cosines then the sines, as rows of one (2, half) array: the same values as concatenating
    # them, but XLA CPU then evaluates cos and sin in straight loops (a fused concatenate picks
    # one per element: ~1.5x the kick's cost at N = 11025)
    return (r[None, :] * jnp.stack([jnp.cos(angle), jnp.sin(angle)])).reshape(-1)[:size].reshape(shape)
