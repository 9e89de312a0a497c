r"""Soft-sphere contact law: linear spring-dashpot normal force, Cundall-Strack tangential spring.

Two discs of radius a, mass m (pair reduced mass m_eff = m/2), moment of inertia I = q m a^2.
Pair (i, j), unit normal n from i to j, tangent t = z x n, overlap delta = 2a - |r_j - r_i|,
relative velocity g = v_i - v_j, normal approach speed g_n = g . n = d(delta)/dt, contact slip
g_ct = g . t + a (w_i + w_j) (the convention of ``roughgas.collision``).

Normal force on j (minus it on i), **clipped at zero** (no attraction, LAMMPS's
``limit_damping``)::

    F_n = max(0, k_n delta + gamma_n g_n)          while delta > 0

Clipping makes the force continuous at the end of a contact (the dashpot would otherwise pull
the pair together and jump to zero at delta = 0), which keeps the time-stepped restitution
second-order accurate. The restitution matching below is derived *for the clipped law*
(Schwager & Poeschel, Phys. Rev. E 2008, give the same result): with w0 = sqrt(k_n / m_eff),
beta = gamma_n / (2 m_eff) and the damping ratio zeta = beta / w0, the solution of
m_eff delta'' = -k_n delta - gamma_n delta' from delta = 0, delta' = v0 > 0 reaches F_n = 0 at

    w0 t_f = Theta(zeta) = 2 arctan(sqrt(1 - zeta^2) / zeta) / sqrt(1 - zeta^2)     zeta < 1
                         = 2                                                           zeta = 1
                         = 2 artanh(sqrt(zeta^2 - 1) / zeta) / sqrt(zeta^2 - 1)        zeta > 1

with delta'(t_f) = -v0 exp(-zeta Theta) and delta(t_f) = 2 zeta r_n v0 / w0; the pair then
separates freely, so

    r_n = exp(-zeta Theta(zeta)),        contact duration t_n = (Theta(zeta) + 2 zeta) / w0.

For small damping r_n = exp(-pi zeta) = exp(-beta t_n) as in the unclipped law; unlike the
unclipped law, every r_n in (0, 1] is reached (overdamped for r_n < exp(-2) = 0.135; r_n -> 0
needs zeta -> inf). ``test_contact.py`` checks this against an independent ODE solution.

Tangential (Cundall-Strack): a scalar spring displacement xi along t per contact, started at
contact onset, integrated as xi' = g_ct, with force on i ``F_t t``, ``F_t = -k_t xi``, capped at
|F_t| <= mu F_n; when the cap binds (sliding) xi is reset to the cap, xi = -F_t / k_t. The
torque on both particles is ``a F_t`` (about z). In 2D the tangent is one-dimensional, so the
spring needs no rotation when the normal turns. The tangential force acts only while F_n > 0
(for every mu, inf included: the cap is 0 once F_n = 0), so mu = 1e7 and mu = inf agree; with
damping the force pulse ends at t_f = Theta / w0, before the overlap does. A contact that
sticks throughout obeys m_t xi'' = -k_t xi with m_t = q m_eff / (1 + q) (effective mass of the
slip), giving g_ct' = -cos(w_t t_f) g_ct with w_t = sqrt(k_t / m_t); hence

    k_t = m_t (arccos(-r_t^m) / t_f)^2        (r_t^m = -1: k_t = 0; r_t^m = 1: w_t t_f = pi)

(t_f = t_n for r_n = 1).

Known departures from the hard-sphere rule (measured in benchmarks/contact/):

- finite mu: the cap reproduces the Coulomb branch r_t^C only approximately (stick-slip
  inside one contact); at r_n = 0.9, r_t^m = 0.4, mu = 0.5 the largest deviation is 0.32 at
  the branch kink and the impact-averaged <r_t> is 0.277 instead of 0.362.
- mu = inf: near-grazing contacts end early (the centripetal g_t^2 / d shortens the normal
  pulse by ~ (g t_n / d) tan gamma), so r_t < r_t^m there; <r_t> = 0.386 for r_t^m = 0.4 at
  g t_n / d = 0.01. Both vanish only as t_n -> 0.

Units: any consistent set (package default: diameter, particle mass, k_B = 1). Stiffnesses are
force / length, damping force / velocity, times in time units.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._validate import ParameterError, check_range

__all__ = [
    "ContactLaw",
    "PairForces",
    "pair_forces",
    "damping_ratio_from_restitution",
    "restitution_from_damping_ratio",
    "contact_duration_factor",
]

#: Smallest normal restitution accepted: r_n -> 0 needs infinite damping (zeta ~ 1 / (2 sqrt(r_n))).
MIN_NORMAL_RESTITUTION = 1e-3


def _theta(zeta):
    """Theta(zeta) = w0 t_f (force-pulse duration in units of 1/w0), numpy, any zeta >= 0."""
    zeta = np.asarray(zeta, dtype=float)
    out = np.empty_like(zeta)
    u = 1.0 - zeta**2
    under = u > 1e-12
    over = u < -1e-12
    crit = ~(under | over)
    s = np.sqrt(np.where(under, u, 1.0))
    out[under] = (2.0 * np.arctan2(s, zeta) / s)[under]
    so = np.sqrt(np.where(over, -u, 1.0))
    zo = np.where(over, zeta, 2.0)
    out[over] = (2.0 * np.arctanh(np.minimum(so / zo, 1.0 - 1e-16)) / so)[over]
    out[crit] = 2.0 - (2.0 / 3.0) * u[crit]  # series about zeta = 1
    return out


def restitution_from_damping_ratio(zeta):
    """r_n = exp(-zeta Theta(zeta)) of the clipped spring-dashpot (dimensionless)."""
    zeta = np.asarray(zeta, dtype=float)
    return np.exp(-zeta * _theta(zeta))


def contact_duration_factor(zeta):
    """w0 t_n = Theta(zeta) + 2 zeta: contact duration (overlap > 0) in units of 1/w0."""
    zeta = np.asarray(zeta, dtype=float)
    return _theta(zeta) + 2.0 * zeta


def damping_ratio_from_restitution(normal_restitution):
    """The damping ratio zeta = beta / w0 giving r_n for the clipped law (bisection, host-side).

    Monotone: zeta * Theta(zeta) increases from 0 (zeta = 0, r_n = 1) to infinity.
    """
    r = np.asarray(normal_restitution, dtype=float)
    target = -np.log(r)
    lo = np.zeros_like(r)
    hi = np.full_like(r, 1e4)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        val = mid * _theta(mid)
        big = val > target
        hi = np.where(big, mid, hi)
        lo = np.where(big, lo, mid)
    return np.where(r >= 1.0, 0.0, 0.5 * (lo + hi))


class ContactLaw(eqx.Module):
    """Parameters of the soft-sphere contact law (a pytree; stack instances to vmap).

    Attributes:
        normal_stiffness: k_n [force / length].
        normal_damping: gamma_n [force / velocity].
        tangential_stiffness: k_t [force / length].
        friction: Coulomb coefficient mu (inf: no cap; 0: no tangential force).
        mass: particle mass m (m_eff = m/2) [mass].
        inertia_factor: q = I / (m a^2).
    """

    normal_stiffness: jnp.ndarray = eqx.field(converter=jnp.asarray)
    normal_damping: jnp.ndarray = eqx.field(converter=jnp.asarray)
    tangential_stiffness: jnp.ndarray = eqx.field(converter=jnp.asarray)
    friction: jnp.ndarray = eqx.field(converter=jnp.asarray)
    mass: jnp.ndarray = eqx.field(converter=jnp.asarray, default=1.0)
    inertia_factor: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.4)

    def __check_init__(self):
        check_range("normal_stiffness (k_n)", self.normal_stiffness, 0.0, math.inf, low_open=True, high_open=True)
        check_range("normal_damping (gamma_n)", self.normal_damping, 0.0, math.inf, high_open=True)
        check_range("tangential_stiffness (k_t)", self.tangential_stiffness, 0.0, math.inf, high_open=True)
        check_range("friction (mu)", self.friction, 0.0, math.inf, high_open=True, allow_inf=True)
        check_range("mass", self.mass, 0.0, math.inf, low_open=True, high_open=True)
        check_range("inertia_factor (q)", self.inertia_factor, 0.0, math.inf, low_open=True, high_open=True)

    # short names for formulas
    @property
    def k_n(self):
        return self.normal_stiffness

    @property
    def gamma_n(self):
        return self.normal_damping

    @property
    def k_t(self):
        return self.tangential_stiffness

    @property
    def mu(self):
        return self.friction

    @classmethod
    def from_restitution(
        cls,
        normal_restitution,
        max_tangential_restitution,
        friction,
        contact_time,
        mass=1.0,
        inertia_factor=0.4,
    ) -> "ContactLaw":
        """The law whose binary collisions give r_n, and r_t^m when sticking, lasting t_n.

        Args:
            normal_restitution: r_n in [1e-3, 1].
            max_tangential_restitution: r_t^m in [-1, 1].
            friction: mu >= 0 or inf.
            contact_time: t_n > 0, duration of a contact (overlap > 0) [time].
            mass: particle mass m; inertia_factor: q.

        Returns k_n = m_eff w0^2, gamma_n = 2 m_eff zeta w0 with zeta from r_n (module
        docstring) and w0 = (Theta + 2 zeta) / t_n; k_t = m_t (arccos(-r_t^m) / t_f)^2 with the
        force-pulse duration t_f = Theta / w0.
        Concrete (host) values only: the mapping is solved by bisection in numpy.
        """
        check_range("normal_restitution (r_n)", normal_restitution, MIN_NORMAL_RESTITUTION, 1.0)
        check_range("max_tangential_restitution (r_t^m)", max_tangential_restitution, -1.0, 1.0)
        check_range("friction (mu)", friction, 0.0, math.inf, high_open=True, allow_inf=True)
        check_range("contact_time (t_n)", contact_time, 0.0, math.inf, low_open=True, high_open=True)
        check_range("mass", mass, 0.0, math.inf, low_open=True, high_open=True)
        check_range("inertia_factor (q)", inertia_factor, 0.0, math.inf, low_open=True, high_open=True)
        r_n = np.asarray(normal_restitution, dtype=float)
        rtm = np.asarray(max_tangential_restitution, dtype=float)
        t_n = np.asarray(contact_time, dtype=float)
        m = np.asarray(mass, dtype=float)
        q = np.asarray(inertia_factor, dtype=float)
        m_eff = 0.5 * m
        zeta = damping_ratio_from_restitution(r_n)
        w0 = contact_duration_factor(zeta) / t_n
        k_n = m_eff * w0**2
        gamma_n = 2.0 * m_eff * zeta * w0
        m_t = q * m_eff / (1.0 + q)
        t_f = _theta(zeta) / w0
        k_t = m_t * (np.arccos(-np.clip(rtm, -1.0, 1.0)) / t_f) ** 2
        return cls(k_n, gamma_n, k_t, np.asarray(friction, dtype=float), m, q)

    # ----- inverses (host-side, concrete values) -----
    def damping_ratio(self):
        """zeta = gamma_n / (2 sqrt(k_n m_eff))."""
        m_eff = 0.5 * np.asarray(self.mass)
        return np.asarray(self.normal_damping) / (2.0 * np.sqrt(np.asarray(self.normal_stiffness) * m_eff))

    def contact_time(self):
        """t_n = (Theta(zeta) + 2 zeta) / w0: duration of a binary contact [time]."""
        w0 = np.sqrt(np.asarray(self.normal_stiffness) / (0.5 * np.asarray(self.mass)))
        return contact_duration_factor(self.damping_ratio()) / w0

    def force_time(self):
        """t_f = Theta(zeta) / w0: duration of the normal force pulse (F_n > 0) [time]."""
        w0 = np.sqrt(np.asarray(self.normal_stiffness) / (0.5 * np.asarray(self.mass)))
        return _theta(self.damping_ratio()) / w0

    def normal_restitution(self):
        """r_n = exp(-zeta Theta(zeta)) of an isolated binary collision (exact dynamics)."""
        return restitution_from_damping_ratio(self.damping_ratio())

    def max_tangential_restitution(self):
        """r_t^m = -cos(w_t t_f), w_t = sqrt(k_t / m_t): r_t of a contact that sticks throughout."""
        q = np.asarray(self.inertia_factor)
        m_t = q * 0.5 * np.asarray(self.mass) / (1.0 + q)
        return -np.cos(np.sqrt(np.asarray(self.tangential_stiffness) / m_t) * self.force_time())

    def describe(self) -> dict:
        """Plain floats for meta.json: k_n, gamma_n, k_t, mu, t_n, zeta (unbatched laws)."""
        return {
            "k_n": float(self.normal_stiffness),
            "gamma_n": float(self.normal_damping),
            "k_t": float(self.tangential_stiffness),
            "mu": float(self.friction),
            "t_n": float(self.contact_time()),
            "t_f": float(self.force_time()),
            "damping_ratio": float(self.damping_ratio()),
        }


class PairForces(eqx.Module):
    """Per-pair result of ``pair_forces`` (arrays of the pair batch shape).

    Attributes:
        force: force on particle i [force], shape (..., 2) (minus it on j).
        torque: torque on each of i and j about z [force length].
        xi: tangential spring displacement after this step [length] (0 outside contact).
        overlap: delta = 2a - |r_ij| [length] (<= 0 when apart; exactly 0 for padding).
        normal_trial: k_n delta + gamma_n g_n before clipping [force] (its sign change locates
            the end of the force pulse).
        new_contact: in contact now, not at the previous step (a collision starts).
    """

    force: jnp.ndarray
    torque: jnp.ndarray
    xi: jnp.ndarray
    overlap: jnp.ndarray
    normal_trial: jnp.ndarray
    new_contact: jnp.ndarray


def pair_forces(law: ContactLaw, r_ij, g, g_half, w_sum_half, xi_prev, overlap_prev, trial_prev, radius, dt, valid=True) -> PairForces:
    """Contact forces for a batch of candidate pairs at one time step (pure, jit/vmap-safe).

    Args:
        law: the ContactLaw (scalar fields, or broadcastable to the pair batch).
        r_ij: r_j - r_i (minimum image) at the new time, shape (P, 2).
        g: v_i - v_j at the new time (predicted), shape (P, 2), for the dashpot.
        g_half, w_sum_half: v_i - v_j (P, 2) and w_i + w_j (P,) at the half step (velocity
            Verlet), whose contact slip g_ct = g . t + a (w_i + w_j) integrates xi.
        xi_prev, overlap_prev, trial_prev: the pair's spring, overlap and unclipped normal
            force at the previous step.
        radius: a; dt: the time step; valid: mask of real (not padding) pairs.

    Velocity Verlet applies each force sample for dt in total, so the impulse of a contact is
    the sum of its samples times dt. Forces that jump when a contact starts or ends make that
    sum first-order accurate; two corrections restore second order:

    - onset: a contact that started between steps began u dt ago, u = delta / (g_n dt) in
      [0, 1]; the spring starts at xi = g_ct u dt and the dashpot force of the first sample is
      weighted by (u + 1/2) (the part of the sample's interval inside the contact).
    - end (tangential spring; the clipped normal force is already continuous there): when the
      force pulse has ended since the previous step (F_n > 0 then, 0 now), at fraction
      u_e = T_prev / (T_prev - T) of the step (T: unclipped normal force), the last sample's
      tangential force should have acted for (u_e + 1/2) dt instead of dt; the difference
      (u_e - 1/2) F_t,prev is added now.
    """
    dist2 = jnp.sum(r_ij * r_ij, axis=-1)
    safe = valid & (dist2 > 0)
    dist = jnp.sqrt(jnp.where(safe, dist2, 1.0))
    n = r_ij / dist[..., None]
    t = jnp.stack([-n[..., 1], n[..., 0]], axis=-1)
    overlap = jnp.where(safe, 2.0 * radius - dist, 0.0)
    contact = overlap > 0
    contact_prev = overlap_prev > 0
    g_n = jnp.sum(g * n, axis=-1)
    g_ct_half = jnp.sum(g_half * t, axis=-1) + radius * w_sum_half
    new = contact & ~contact_prev
    u = jnp.where(g_n > 0, jnp.clip(overlap / jnp.where(g_n > 0, g_n * dt, 1.0), 0.0, 1.0), 1.0)
    weight = jnp.where(new, u + 0.5, 1.0)
    trial = law.normal_stiffness * overlap + weight * law.normal_damping * g_n
    f_n = jnp.where(contact, jnp.maximum(trial, 0.0), 0.0)
    trial = jnp.where(safe, trial, 0.0)
    xi = jnp.where(new, g_ct_half * u * dt, xi_prev + g_ct_half * dt)
    xi = jnp.where(contact, xi, 0.0)
    k_t = law.tangential_stiffness
    f_t_trial = -k_t * xi
    mu = law.friction
    # cap mu F_n, with mu = inf giving inf while F_n > 0 and 0 once F_n = 0 (never inf * 0)
    cap = jnp.where(f_n > 0, jnp.where(jnp.isinf(mu), jnp.inf, jnp.where(jnp.isinf(mu), 0.0, mu) * f_n), 0.0)
    sliding = jnp.abs(f_t_trial) > cap
    f_t = jnp.where(sliding, jnp.sign(f_t_trial) * cap, f_t_trial)
    k_pos = k_t > 0
    xi = jnp.where(sliding, -f_t / jnp.where(k_pos, k_t, 1.0), xi)
    pulse_prev = contact_prev & (trial_prev > 0)
    ended = pulse_prev & (f_n <= 0) & safe
    u_e = jnp.clip(trial_prev / jnp.where(ended, trial_prev - trial, 1.0), 0.0, 1.0)
    f_t = f_t + jnp.where(ended, (u_e - 0.5) * (-k_t * xi_prev), 0.0)
    force = -f_n[..., None] * n + f_t[..., None] * t
    torque = radius * f_t
    return PairForces(force=force, torque=torque, xi=xi, overlap=overlap, normal_trial=trial, new_contact=new)
