r"""The three-parameter hard-sphere collision rule (Walton; Luding) for rough discs/spheres.

Particles 1 and 2, unit normal ``n`` pointing from 1 to 2, tangent ``t = z x n``,
relative velocity ``g = v1 - v2``. With radius ``a`` and moment of inertia ``I = q m a^2``:

    g_n  = g . n                      (> 0 when the pair approaches)
    g_ct = g . t + a (w1 + w2)        (slip velocity of the contact point)

    g_n'  = -r_n g_n                  0 <= r_n <= 1
    g_ct' = -r_t g_ct                 r_t = min(r_t^C, r_t^m),   -1 <= r_t^m <= 1
    r_t^C = -1 + mu (1 + r_n) (1 + 1/q) |g_n| / |g_ct|        (Coulomb: |J_t| = mu |J_n|)

Impulse on particle 1 (minus it on 2): ``J = J_n n + J_t t`` with

    J_n = -(m/2) (1 + r_n) g_n,    J_t = -m eta g_ct,    eta = q (1 + r_t) / (2 (1 + q)),
    w1 += J_t / (q m a),   w2 += J_t / (q m a).

``mu = inf`` is the constant-r_t model of Huthmann & Zippelius (r_t = r_t^m always);
``mu = 0`` gives r_t = -1 (frictionless: spins never change); so does ``r_t^m = -1``.

Units: any consistent set (lengths in diameters, masses in particle masses is the package
default). All functions are pure, broadcast over leading axes and are jit/vmap/grad-safe.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp

from .parameters import BY_SHORT

__all__ = [
    "CollisionRule",
    "coulomb_tangential_restitution",
    "tangential_restitution",
    "tangential_coupling",
    "collide",
    "impact_averaged_tangential_restitution",
]


class CollisionRule(eqx.Module):
    """Parameters of the collision rule (dimensionless).

    Attributes:
        normal_restitution: r_n in [0, 1].
        max_tangential_restitution: r_t^m in [-1, 1].
        friction: Coulomb coefficient mu >= 0; ``inf`` allowed.
        inertia_factor: q = I / (m a^2) > 0 (2/5 for solid spheres).
    """

    normal_restitution: jnp.ndarray = eqx.field(converter=jnp.asarray)
    max_tangential_restitution: jnp.ndarray = eqx.field(converter=jnp.asarray)
    friction: jnp.ndarray = eqx.field(converter=jnp.asarray, default=jnp.inf)
    inertia_factor: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.4)

    def __check_init__(self):
        validate_collision_parameters(
            self.normal_restitution, self.max_tangential_restitution, self.friction, self.inertia_factor
        )


def validate_collision_parameters(r_n, rtm, mu, q):
    """Raise ParameterError naming the first parameter outside its range (concrete values only)."""
    for short, value in (("rn", r_n), ("rtm", rtm), ("mu", mu), ("q", q)):
        BY_SHORT[short].check(value)


def _safe_divide(num, den):
    """num / den with den == 0 mapped to +inf, without NaN in the value or its gradient."""
    ok = den > 0
    return jnp.where(ok, num / jnp.where(ok, den, 1.0), jnp.inf)


def coulomb_tangential_restitution(rule: CollisionRule, g_n, g_ct):
    """r_t^C = -1 + mu (1 + r_n)(1 + 1/q) |g_n| / |g_ct| (dimensionless; +inf when g_ct = 0).

    With ``mu = inf`` this is +inf for every collision (never the binding branch).
    """
    mu = rule.friction
    k = (1.0 + rule.normal_restitution) * (1.0 + 1.0 / rule.inertia_factor)
    ratio = _safe_divide(jnp.abs(g_n), jnp.abs(g_ct))
    # mu = inf or g_ct = 0 (with mu > 0) never binds: +inf; never form inf * 0 = NaN.
    mu_f = jnp.where(jnp.isfinite(mu), mu, 1.0)
    ratio_f = jnp.where(jnp.isfinite(ratio), ratio, 1.0)
    sliding = jnp.where(jnp.isinf(mu) | (jnp.isinf(ratio) & (mu > 0)), jnp.inf, mu_f * k * ratio_f)
    return -1.0 + sliding


def tangential_restitution(rule: CollisionRule, g_n, g_ct):
    """Per-collision r_t = min(r_t^C, r_t^m) in [-1, r_t^m] (dimensionless)."""
    return jnp.minimum(coulomb_tangential_restitution(rule, g_n, g_ct), rule.max_tangential_restitution)


def tangential_coupling(r_t, q):
    """eta = q (1 + r_t) / (2 (1 + q)): J_t = -m eta g_ct."""
    return q * (1.0 + r_t) / (2.0 * (1.0 + q))


def collide(rule: CollisionRule, v1, v2, w1, w2, normal, *, radius=0.5, mass=1.0):
    """Apply one collision; returns ``(v1', v2', w1', w2', r_t)``.

    Args:
        v1, v2: velocities, shape (..., 2).
        w1, w2: spins about z (rad per time unit), shape (...).
        normal: unit vector from particle 1 to particle 2, shape (..., 2).
        radius: particle radius a (length units); mass: particle mass m.

    The rule is applied whatever the sign of g_n; callers decide whether the pair approaches.
    """
    q = rule.inertia_factor
    r_n = rule.normal_restitution
    tangent = jnp.stack([-normal[..., 1], normal[..., 0]], axis=-1)
    g = v1 - v2
    g_n = jnp.sum(g * normal, axis=-1)
    g_ct = jnp.sum(g * tangent, axis=-1) + radius * (w1 + w2)
    r_t = tangential_restitution(rule, g_n, g_ct)
    j_n = -0.5 * mass * (1.0 + r_n) * g_n
    j_t = -mass * tangential_coupling(r_t, q) * g_ct
    impulse = j_n[..., None] * normal + j_t[..., None] * tangent
    dw = j_t / (q * mass * radius)
    return v1 + impulse / mass, v2 - impulse / mass, w1 + dw, w2 + dw, r_t


def impact_averaged_tangential_restitution(rule: CollisionRule):
    r"""The paper's molecular-chaos average <r_t> over impact parameter s = b/(2a) ~ U[0, 1].

    Using the impact angle for the collision angle (rotation ignored in the sliding test):

        r_t(s) = min(r_t^m, -1 + K sqrt(1 - s^2) / s),   K = mu (1 + r_n)(1 + 1/q)
        <r_t>  = -1 + K asinh(c),   c = (1 + r_t^m) / K

    written as ``-1 + (1 + r_t^m) asinh(c)/c`` so that mu = inf (c = 0) gives r_t^m and
    mu = 0 gives -1, with finite gradients everywhere (dimensionless). At mu = 0 the exact
    derivative d<r_t>/dmu diverges (like -ln mu); the gradient returned there is 0.
    """
    rtm = rule.max_tangential_restitution
    mu = rule.friction
    k0 = (1.0 + rule.normal_restitution) * (1.0 + 1.0 / rule.inertia_factor)  # K / mu > 0
    # c = (1 + r_t^m) / (mu k0), with mu = inf -> c = 0 and mu = 0 -> the branch -1, both
    # written so that no inf * 0 reaches the value or the gradient (d/dr_n at mu = inf is 0).
    finite_pos = jnp.isfinite(mu) & (mu > 0)
    c = jnp.where(finite_pos, (1.0 + rtm) / (jnp.where(finite_pos, mu, 1.0) * k0), 0.0)
    small = c < 1e-4
    c_safe = jnp.where(small, 1.0, c)
    # asinh(c)/c - 1, with its series -c^2/6 + 3 c^4/40 near c = 0 (mu -> inf); written as
    # r_t^m + (1 + r_t^m)(asinh(c)/c - 1) so that mu = inf returns r_t^m exactly.
    ratio_m1 = jnp.where(small, -(c**2) / 6.0 + 3.0 * c**4 / 40.0, jnp.arcsinh(c_safe) / c_safe - 1.0)
    return jnp.where(mu > 0, rtm + (1.0 + rtm) * ratio_m1, -1.0)
