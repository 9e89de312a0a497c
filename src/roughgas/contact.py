r"""Soft-sphere contact law: clipped linear spring-dashpot normal force, two tangential laws.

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

Tangential, ``tangential_model = "impulse_ratio"`` (the default; ``TANGENTIAL_MODELS``): each
contact delivers the tangential impulse of the hard-sphere rule, in proportion to the normal force:

    J_t* = lambda (1 + r_n) m_eff g_n0,    lambda = -2 eta g_ct0 / ((1 + r_n) g_n0),

fixed at first touch from the approach velocities (g_n0 > 0, g_ct0, resolved on the normal at
touch, ``_impulse_ratio``), with the rule's r_t = min(r_t^C, r_t^m),
eta = q (1 + r_t) / (2 (1 + q)) (``roughgas.collision``); at mu = inf J_t* = -(1 + r_t^m) m_t g_ct0
whatever g_n0, on the Coulomb branch (r_t = r_t^C) |J_t*| = mu (1 + r_n) m_eff g_n0. The history
slot holds what is left of it, R (R = J_t* at touch), and each step applies

    F_t = s lambda_k F_n,    lambda_k = clip(R / max((1 - DELIVERY_MARGIN)(J_rem + F_n dt / 2), F_n dt), -mu, mu),

J_rem the normal impulse the pulse still delivers from the present (delta, g_n), in closed form
for the free spring-dashpot (``_remaining_normal_impulse``; exact here, see the co-rotation force
below). A sample exceeding the denominator is the last and delivers all of R; the margin (0.1)
delivers R slightly ahead of the pulse, so that where the Coulomb cap binds (lambda = +-mu)
J_t = mu J_n holds step by step instead of losing impulse to the clip; |F_t| <= mu F_n at every
step. R = 0 for mu = 0, r_t = -1 or a contact that starts without approach (g_n0 <= 0).

The co-rotation force (``_co_rotation_force``). A pair in contact orbits, at the rate
Omega = -g_t / |r| (g_t = g . t, the centres' tangential relative velocity). In the pair's
co-rotating frame its relative motion feels the centrifugal acceleration g_t^2 / |r|, which
shortens the spring-dashpot's pulse at grazing incidence so that it dissipates less than the rule
(r_n' = r_n + 0.045 at 85 deg, r_n = 0.5, g t_n / d = 0.02; +0.11 at 88: the pulse ends early), and
the Coriolis acceleration, which turns the slip by -Omega g_n (the rule resolved at any one normal
misses it by ~ g_n g_t t_n / d). The impulse_ratio law adds, on the relative coordinate r = r_j - r_i
(velocity u = -g), the force

    F_co = m_eff Omega z x u:   m_eff g_t^2 / |r| attracting along n,   m_eff g_t g_n / |r| along t,

acting on the centres (no torque) while the discs overlap, weighted at touch and separation as the
dashpot's onset. It cancels both terms: the overlap follows the head-on oscillator at every impact
angle (the pulse lasts t_n, J_n = (1 + r_n) m_eff g_n0 up to the time step's error, J_rem is the
free oscillator's), and the slip changes only by the tangential law's force. A binary collision
is then the rule's collision at the touch normal, carried round by the angle the pair orbits
during the contact: in the pair's frame (incoming on the touch normal, outgoing on the separation
normal) g_n' = -r_n g_n and g_ct' = -r_t g_ct. F_co . u = 0: it does no work, in any
configuration, so it changes none of the energy statements below. Its t component has a torque
|r| F about the pair's centre, so it changes the orbital angular momentum during a contact; the
outcome in the pair's frame is the rule's, which conserves the total (a rotation by the orbit angle
preserves r x u), and the net change of the total angular momentum (orbital + spins) per binary
collision is the time step's error: on the rt_grid cases at most 1.4e-4 m_eff |g| d at the default
numerics, 8e-6 with 80 steps per contact (the law's previous form: 5.0e-3, at 80 steps too). It is not a contact force: the
friction cap and the impulse ratio refer to the spring-dashpot's F_n >= 0. (The frame: -g_n' / g_n
in the pair's frame is the ratio of d|r|/dt at separation and at touch, the two instants at which
the discs touch, with no choice of normal; for a smooth pair it equals the energy restitution
sqrt(1 - dE / (m_eff g_n0^2 / 2)) exactly. The law's previous form resolved the rule at the apse
normal, raised the normal force of sliding contacts to make up the pulse's shortfall and had no
co-rotation force: r_n off by 0.065 at 85 deg in this frame, slip by 0.074; an orbit attraction
alone, without the Coriolis term, does work when the tangential force changes g_t and made
near-elastic rough grazing collisions gain up to 1e-3 of their energy.) Binary collisions
(benchmarks/contact/rt_grid, pair's frame, default numerics): slip within 0.0097 of the rule and
r_n within 0.0055 at every angle 0-80 deg (0.0090 at 85), both the spring-dashpot's time-step
error (velocity Verlet: r_n' 0.0054 low head-on at r_n = 0.5, 20 steps), which the Coulomb branch
carries through J_t = mu J_n; with 80 steps at the same t_n 0.0004 and 0.0010.

s < 1 only in contacts that are not binary (three discs, enduring contacts, slip changed by
another contact). The kick I = F_t dt of one step changes the pair's kinetic energy by
dW = I g_ct + I^2 / (2 m_t) (exact for that kick: g_ct the slip before it, the half-step one
of velocity Verlet, m_t = q m_eff / (1 + q) the effective mass of the slip). Each contact
carries a work budget H, started at the rule's own work W* = -(1 - r_t^2) m_t g_ct0^2 / 2
(times 1 - BUDGET_SLACK) and lowered by every dW (H = W* - W, W the tangential work done so
far). With p the slip along the kick before it (p < 0: it brakes) and
L = sqrt(2 max(H, 0) / m_t), the kick is scaled down (s) so that the slip it leaves along its
direction is at most (1 - BRAKE_FRACTION) p + L when braking and sqrt(p^2 + L^2) otherwise:
beyond zero the slip energy m_t p^2 / 2 grows only out of the budget, and a contact whose
budget is spent brakes at most a quarter of its slip per step.
Hence

- an isolated contact is never cut in the limit dt -> 0 (its work reaches W* exactly when
  the slip reaches -r_t g_ct0, the rule's target), and the budget does not depend on F_n;
- E* = kinetic + k_n delta^2 / 2 + sum over contacts of max(H, 0) never increases through
  the tangential forces (max(H, 0) is the energy a contact has taken from the slip and may
  return, up to r_t^2 of the approach slip energy; when a contact opens its leftover budget is
  dissipated), and no contact ever does net positive tangential work (W <= 0), in any
  configuration. Two approximations remain, both of order 1 / (steps per contact): dW counts
  a contact's own kick, not the cross terms with other kicks on the same disc in the same
  step; and at a full step velocity Verlet's velocities hold half of the last kick while H is
  charged for all of it, so E* sampled there carries an offset of up to one kick's work
  (measured: an undriven elastic rough gas at phi = 0.6 never rises above its start by more
  than 3.8e-3 and keeps E* within 1.23e-2, ending at -1.06e-2 (a loss: the budget's cuts in
  contacts that are not binary), where the Cundall-Strack law loses 2.3e-2; with r_n = 0.9 E*
  never rises between samples; a hand-built three-disc event never rises above its start;
  ``tests/test_impulse_ratio.py``). ``integrator.energy`` reports max(H, 0) as the
  tangential part of the elastic energy.

Tangential, ``tangential_model = "cundall_strack"`` (LAMMPS/DEM codes' spring, kept for
comparisons): a scalar spring displacement xi along t per contact, started at
contact onset, integrated as xi' = g_ct, with force on i ``F_t t``, ``F_t = -k_t xi``, capped at
|F_t| <= mu F_n; when the cap binds (sliding) xi is reset to the cap, xi = -F_t / k_t. The
torque on both particles is ``a F_t`` (about z). In 2D the tangent is one-dimensional, so the
spring needs no rotation when the normal turns. The tangential force acts only while F_n > 0
(for every mu, inf included: the cap is 0 once F_n = 0), so mu = 1e7 and mu = inf agree; with
damping the force pulse ends at t_f = Theta / w0, before the overlap does. A contact that
sticks throughout obeys m_t xi'' = -k_t xi with m_t = q m_eff / (1 + q) (effective mass of the
slip), giving g_ct' = -cos(w_t t_f) g_ct with w_t = sqrt(k_t / m_t); hence

    k_t = m_t (arccos(-r_t^m) / t_f)^2        (r_t^m = -1: k_t = 0; r_t^m = 1: w_t t_f = pi)

(t_f = t_n for r_n = 1). Its departures from the hard-sphere rule (benchmarks/contact/):

- finite mu: the cap reproduces the Coulomb branch r_t^C only approximately (stick-slip
  inside one contact); at r_n = 0.9, r_t^m = 0.4, mu = 0.5 the largest deviation is 0.32 at
  the branch kink and the impact-averaged <r_t> is 0.277 instead of 0.362.
- mu = inf: near-grazing contacts end early (the centripetal g_t^2 / d shortens the normal
  pulse by ~ (g t_n / d) tan gamma), so r_t < r_t^m there; <r_t> = 0.386 for r_t^m = 0.4 at
  g t_n / d = 0.01. Both vanish only as t_n -> 0.

Both laws share the per-pair history slots of ``integrator.State``: ``xi`` holds the spring
displacement (cundall_strack) or the tangential impulse still to deliver, R (impulse_ratio),
``budget`` holds H (impulse_ratio; 0 for cundall_strack). Which law a compiled program contains
is static (``ContactLaw.compiled_model``, derived from the concrete ``tangential_model`` when
the law is built): a scene, or a vmapped batch whose scenes all use one law, compiles only that
law; a batch that mixes the laws (``roughgas._pytree.stack`` marks it ``MIXED_MODELS``)
compiles both and selects one per pair by the traced ``tangential_model`` (same values, the
cost of both).

Units: any consistent set (package default: diameter, particle mass, k_B = 1). Stiffnesses are
force / length, damping force / velocity, times in time units.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._validate import ParameterError, check_range

__all__ = [
    "TANGENTIAL_MODELS",
    "DEFAULT_TANGENTIAL_MODEL",
    "tangential_model_code",
    "MIXED_MODELS",
    "ContactLaw",
    "PairForces",
    "pair_forces",
    "damping_ratio_from_restitution",
    "restitution_from_damping_ratio",
    "contact_duration_factor",
]

#: Tangential laws, by name; ``ContactLaw.tangential_model`` holds the index (traced).
TANGENTIAL_MODELS = ("cundall_strack", "impulse_ratio")
DEFAULT_TANGENTIAL_MODEL = "impulse_ratio"
_IMPULSE_RATIO = TANGENTIAL_MODELS.index("impulse_ratio")
#: ``ContactLaw.compiled_model`` of a batch whose elements use different tangential laws.
MIXED_MODELS = "mixed"


def tangential_model_code(name: str) -> int:
    """Index of a tangential model name in ``TANGENTIAL_MODELS`` (ParameterError otherwise)."""
    if name not in TANGENTIAL_MODELS:
        raise ParameterError(f"tangential_model = {name!r} is not one of {list(TANGENTIAL_MODELS)}")
    return TANGENTIAL_MODELS.index(name)


#: impulse_ratio: a contact's tangential work may reach (1 - BUDGET_SLACK) W* instead of the rule's W*
#: (module docstring). The slack absorbs the work the turning frame moves between normal and
#: slip (~ g t_n / d of the slip energy): without it the cap cut binary contacts whose r_t is near
#: 0 (measured: r_t -0.002 instead of 0.09 at 31 deg, mu = 0.1); a contact still never does net
#: positive tangential work.
BUDGET_SLACK = 0.1
#: impulse_ratio: the largest share of a contact's slip that one step's kick may brake away beyond
#: what its budget pays for. A binary contact never needs more (its kicks are ~0.08 (1 + r_t)
#: g_ct0 per step at 20 steps per contact; its slip stays >= |r_t| g_ct0 or the budget is
#: positive). A guard against contacts that share a disc braking each other's slips past zero;
#: the tests measured no difference from braking fully (the known cross-term limitation of the
#: module docstring is not cured by it).
BRAKE_FRACTION = 0.25
#: impulse_ratio: R is divided over (1 - DELIVERY_MARGIN) of the normal impulse still to come, so it is
#: delivered slightly ahead of the normal pulse (the last samples deliver what is left). Where the
#: Coulomb cap binds (|J_t*| = mu J_n*: lambda = +-mu at touch) exact proportional delivery lost
#: impulse to every step's fluctuation of the predicted J_rem above the time-stepped one (clipped at
#: mu, never recovered: slip error 0.018 at mu = 0.5, 35 deg); with the margin the cap binds
#: throughout, J_t = mu J_n step by step (measured 0.010; 0.05 gave the same, 0.02 0.015).
DELIVERY_MARGIN = 0.1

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


def _models_used(code):
    """The model name every element of ``code`` selects, ``MIXED_MODELS`` when they differ, None
    when ``code`` is traced (unknown until run time)."""
    if isinstance(code, jax.core.Tracer):
        return None
    codes = np.unique(np.asarray(code))
    if codes.size != 1 or not 0 <= int(codes[0]) < len(TANGENTIAL_MODELS):
        return MIXED_MODELS  # (out-of-range codes are refused by __check_init__'s check_range)
    return TANGENTIAL_MODELS[int(codes[0])]


class ContactLaw(eqx.Module):
    """Parameters of the soft-sphere contact law (a pytree; stack instances to vmap).

    Attributes:
        normal_stiffness: k_n [force / length].
        normal_damping: gamma_n [force / velocity].
        tangential_stiffness: k_t [force / length].
        friction: Coulomb coefficient mu (inf: no cap; 0: no tangential force).
        mass: particle mass m (m_eff = m/2) [mass].
        inertia_factor: q = I / (m a^2).
        tangential_model: index into ``TANGENTIAL_MODELS`` (0 cundall_strack, the default of
            this raw-stiffness constructor; 1 impulse_ratio, the default of
            ``from_restitution``). Traced, so a batch may mix models.
        rule_normal_restitution, rule_max_tangential_restitution: r_n and r_t^m of the
            hard-sphere rule that impulse_ratio reproduces (unused by cundall_strack, whose
            stiffnesses encode them).
        compiled_model: static (part of the pytree structure, so of the compilation key): the
            name of the one law every element uses, which is then the only law compiled, or
            ``MIXED_MODELS`` (both compiled, selected per element by ``tangential_model``).
            Left None it is derived from ``tangential_model`` (``MIXED_MODELS`` if that is
            traced or not all equal); given, it must agree with a concrete
            ``tangential_model``.
        no_tangential_force: static: True for an impulse_ratio law (compiled_model) whose every
            element has r_t^m = -1 or mu = 0. Its tangential impulse J_t* is then zero at every
            touch, so R, F_t and H stay exact zeros: ``pair_forces`` skips the tangential law and
            applies only the normal and co-rotation forces (same results up to round-off, the
            forces' last bit where XLA contracts the sums differently; the smooth peer scene paid
            1.48x the spring for the full law).
            Left None it is derived from concrete fields (False when traced); given True, the
            fields must allow it. The spring keeps its force-free displacement xi, so it is
            never set there.
    """

    normal_stiffness: jnp.ndarray = eqx.field(converter=jnp.asarray)
    normal_damping: jnp.ndarray = eqx.field(converter=jnp.asarray)
    tangential_stiffness: jnp.ndarray = eqx.field(converter=jnp.asarray)
    friction: jnp.ndarray = eqx.field(converter=jnp.asarray)
    mass: jnp.ndarray = eqx.field(converter=jnp.asarray, default=1.0)
    inertia_factor: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0.4)
    tangential_model: jnp.ndarray = eqx.field(converter=jnp.asarray, default=0)
    rule_normal_restitution: jnp.ndarray = eqx.field(converter=jnp.asarray, default=1.0)
    rule_max_tangential_restitution: jnp.ndarray = eqx.field(converter=jnp.asarray, default=-1.0)
    compiled_model: str | None = eqx.field(static=True, default=None)
    no_tangential_force: bool | None = eqx.field(static=True, default=None)

    def __post_init__(self):
        if self.compiled_model is None:
            used = _models_used(self.tangential_model)
            self.compiled_model = MIXED_MODELS if used is None else used
        if self.no_tangential_force is None:
            self.no_tangential_force = self._force_free() is True

    def _force_free(self) -> bool | None:
        """Every element an impulse_ratio law with r_t^m = -1 or mu = 0; None where that cannot be
        known (traced fields of an impulse_ratio law)."""
        if self.compiled_model != "impulse_ratio":
            return False
        fields = (self.friction, self.rule_max_tangential_restitution)
        if any(isinstance(x, jax.core.Tracer) for x in fields):
            return None
        mu, rtm = (np.asarray(x) for x in fields)
        return bool(np.all((mu == 0) | (rtm == -1)))

    def __check_init__(self):
        used = _models_used(self.tangential_model)
        allowed = TANGENTIAL_MODELS + (MIXED_MODELS,)
        if self.compiled_model not in allowed or (
                self.compiled_model != MIXED_MODELS and used not in (None, self.compiled_model)):
            raise ParameterError(f"compiled_model = {self.compiled_model!r} does not match tangential_model "
                                 f"(which uses {used!r}); allowed {list(allowed)}")
        if self.no_tangential_force and self._force_free() is False:
            raise ParameterError("no_tangential_force = True needs an impulse_ratio law with r_t^m = -1 or mu = 0 "
                                 f"in every element (compiled_model = {self.compiled_model!r})")
        check_range("normal_stiffness (k_n)", self.normal_stiffness, 0.0, math.inf, low_open=True, high_open=True)
        check_range("normal_damping (gamma_n)", self.normal_damping, 0.0, math.inf, high_open=True)
        check_range("tangential_stiffness (k_t)", self.tangential_stiffness, 0.0, math.inf, high_open=True)
        check_range("friction (mu)", self.friction, 0.0, math.inf, high_open=True, allow_inf=True)
        check_range("mass", self.mass, 0.0, math.inf, low_open=True, high_open=True)
        check_range("inertia_factor (q)", self.inertia_factor, 0.0, math.inf, low_open=True, high_open=True)
        check_range("tangential_model", self.tangential_model, 0, len(TANGENTIAL_MODELS) - 1)
        check_range("rule_normal_restitution (r_n)", self.rule_normal_restitution, 0.0, 1.0)
        check_range("rule_max_tangential_restitution (r_t^m)", self.rule_max_tangential_restitution, -1.0, 1.0)

    @classmethod
    def batch_compatible(cls, laws):
        """The laws of a batch with one static structure (``roughgas._pytree.stack`` calls this
        before stacking): unchanged when they agree; else all ``MIXED_MODELS`` when the compiled
        models differ, and ``no_tangential_force`` False unless every law has it."""
        laws = list(laws)
        if len({law.compiled_model for law in laws}) > 1:
            laws = [dataclasses.replace(law, compiled_model=MIXED_MODELS, no_tangential_force=False) for law in laws]
        if len({law.no_tangential_force for law in laws}) > 1:
            laws = [dataclasses.replace(law, no_tangential_force=False) for law in laws]
        return laws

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
        tangential_model: str = DEFAULT_TANGENTIAL_MODEL,
    ) -> "ContactLaw":
        """The law whose binary collisions give r_n, and r_t^m when sticking, lasting t_n.

        Args:
            normal_restitution: r_n in [1e-3, 1].
            max_tangential_restitution: r_t^m in [-1, 1].
            friction: mu >= 0 or inf.
            contact_time: t_n > 0, duration of a contact (overlap > 0) [time].
            mass: particle mass m; inertia_factor: q.
            tangential_model: a name in ``TANGENTIAL_MODELS`` (module docstring).

        Returns k_n = m_eff w0^2, gamma_n = 2 m_eff zeta w0 with zeta from r_n (module
        docstring) and w0 = (Theta + 2 zeta) / t_n; k_t = m_t (arccos(-r_t^m) / t_f)^2 with the
        force-pulse duration t_f = Theta / w0.
        Concrete (host) values only: the mapping is solved by bisection in numpy.
        """
        code = tangential_model_code(tangential_model)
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
        return cls(k_n, gamma_n, k_t, np.asarray(friction, dtype=float), m, q, code, r_n, rtm)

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
            "tangential_model": TANGENTIAL_MODELS[int(self.tangential_model)],
        }


class PairForces(eqx.Module):
    """Per-pair result of ``pair_forces`` (arrays of the pair batch shape).

    Attributes:
        force: force on particle i [force], shape (..., 2) (minus it on j).
        torque: torque on each of i and j about z [force length].
        xi: tangential history after this step (0 outside contact): spring displacement
            [length] (cundall_strack) or the tangential impulse still to deliver, R [impulse]
            (impulse_ratio).
        budget: work budget H after this step [energy] (impulse_ratio; 0 otherwise).
        overlap: delta = 2a - |r_ij| [length] (<= 0 when apart; exactly 0 for padding).
        normal_trial: k_n delta + gamma_n g_n before clipping [force] (its sign change locates
            the end of the force pulse).
        new_contact: in contact now, not at the previous step (a collision starts).
    """

    force: jnp.ndarray
    torque: jnp.ndarray
    xi: jnp.ndarray
    budget: jnp.ndarray
    overlap: jnp.ndarray
    normal_trial: jnp.ndarray
    new_contact: jnp.ndarray


def _remaining_normal_impulse(law: ContactLaw, overlap, g_n, f_n):
    """Normal impulse the clipped spring-dashpot still delivers from (delta, delta' = g_n) [impulse].

    The radial motion of an impulse_ratio contact is the free damped oscillator
    m_eff delta'' = -k_n delta - gamma_n delta' (the co-rotation force cancels the orbiting pair's
    centrifugal acceleration, ``_co_rotation_force``), which runs until F_n = k_n delta + gamma_n delta' = 0,
    at s_e from now; the impulse is m_eff (g_n - delta'(s_e)). With w0^2 = k_n / m_eff,
    beta = gamma_n / (2 m_eff), w^2 = w0^2 - beta^2, c = cos(w s), e = sin(w s) / w (cosh, sinh for
    w^2 < 0; 1, s at w = 0): delta'(s) = exp(-beta s) (g_n c - (beta g_n + w0^2 delta) e), and
    F_n(s) / m_eff = exp(-beta s) (T c + S e) with T = w0^2 delta + 2 beta g_n,
    S = (w0^2 - 2 beta^2) g_n - beta w0^2 delta, so s_e solves e / c = -T / S in closed form. From
    first touch (delta = 0, g_n = v0) it gives (1 + r_n) m_eff v0. 0 where F_n = 0.
    """
    m_eff = 0.5 * law.mass
    w0sq = law.normal_stiffness / m_eff
    beta = law.normal_damping / (2.0 * m_eff)
    wsq = w0sq - beta**2
    tt = w0sq * overlap + 2.0 * beta * g_n
    ss = (w0sq - 2.0 * beta**2) * g_n - beta * w0sq * overlap
    scale = 1e-9 * w0sq
    under = wsq > scale
    over = wsq < -scale
    w = jnp.sqrt(jnp.where(under, wsq, 1.0))
    kap = jnp.sqrt(jnp.where(over, -wsq, 1.0))
    # underdamped: w s = atan2(T w, -S), in (0, pi) while T > 0
    s_u = jnp.arctan2(tt * w, -ss) / w
    # overdamped: tanh(kappa s) / kappa = -T / S (S < 0 once T > 0 along the slow mode)
    x = jnp.where(ss < 0, -tt * kap / jnp.where(ss < 0, ss, -1.0), 1.0)
    s_o = jnp.arctanh(jnp.clip(x, 0.0, 1.0 - 1e-15)) / kap
    s_c = jnp.where(ss < 0, -tt / jnp.where(ss < 0, ss, -1.0), 0.0)
    s_e = jnp.where(under, s_u, jnp.where(over, s_o, s_c))
    c = jnp.where(under, jnp.cos(w * s_e), jnp.where(over, jnp.cosh(kap * s_e), 1.0))
    e = jnp.where(under, jnp.sin(w * s_e) / w, jnp.where(over, jnp.sinh(kap * s_e) / kap, s_e))
    v_end = jnp.exp(-beta * s_e) * (g_n * c - (beta * g_n + w0sq * overlap) * e)
    return jnp.where(f_n > 0, jnp.maximum(m_eff * (g_n - v_end), 0.0), 0.0)


def _co_rotation_force(law: ContactLaw, g_t, g_n, dist, overlap, weight, contact, dt):
    """The impulse_ratio contact's co-rotation force on i, (along n, along t) [force] (module docstring).

    On the relative coordinate r = r_j - r_i (velocity u = -g) it is F = m_eff Omega z x u with
    Omega = -g_t / |r| the rate at which the pair orbits: along n the attraction m_eff g_t^2 / |r|,
    which cancels the orbiting pair's centrifugal acceleration in its radial motion, along t
    m_eff g_t g_n / |r|, which cancels the Coriolis term of its tangential motion. F . u = 0: it does no
    work. It jumps at touch and at separation, so the first sample is weighted as the dashpot's
    (``weight``, u + 1/2) and a sample after which the overlap ends within the step (s = delta /
    (-g_n dt) < 1, on the straight line) by s + 1/2; both components by the same factor, so each
    sample stays work-free.
    """
    s = jnp.where(g_n < 0, overlap / jnp.where(g_n < 0, -g_n * dt, 1.0), 2.0)
    w = weight * jnp.where(s < 1.0, s + 0.5, 1.0)
    c = jnp.where(contact, w * 0.5 * law.mass * g_t / dist, 0.0)
    return c * g_t, -c * g_n


def _impulse_ratio(law: ContactLaw, f_n, r_ij, g_half, w_sum_half, radius, u, g_ct_half, new, contact, lam_prev, h_prev,
                   dt, overlap, g_n):
    """F_t, R (tangential impulse still to deliver) and H of the impulse_ratio law for one step
    (module docstring).

    R = J_t* and H are set at first touch from the half-step (pre-contact) velocities, resolved
    on the normal at touch (u dt before this step, on the straight line): with the co-rotation
    force (``_co_rotation_force``) the contact is the rule's collision at that normal, carried
    round by the orbit. The kick I = lambda_k F_n dt is scaled by s in [0, 1] so that its work
    dW = I g_ct + I^2 / (2 m_t) stays within max(H, 0).
    """
    from .collision import CollisionRule, tangential_coupling, tangential_restitution

    q = law.inertia_factor
    r_n = law.rule_normal_restitution
    m_t = q * 0.5 * law.mass / (1.0 + q)
    rule = CollisionRule(r_n, law.rule_max_tangential_restitution, law.friction, q)
    # relative position at touch, u dt ago on the straight line
    r_a = r_ij + g_half * (u * dt)[..., None]
    d_a = jnp.sqrt(jnp.maximum(jnp.sum(r_a * r_a, axis=-1), 1e-300))
    n_a = r_a / d_a[..., None]
    t_a = jnp.stack([-n_a[..., 1], n_a[..., 0]], axis=-1)
    g_n_a = jnp.sum(g_half * n_a, axis=-1)
    g_ct_a = jnp.sum(g_half * t_a, axis=-1) + radius * w_sum_half
    approach = new & (g_n_a > 0)
    # A contact found already deeper than one step of approach (overlap > g_n dt: present at the
    # start, or after a skipped detection) was not a binary first touch: its g_n says nothing about
    # the impact. Floor g_n0 at w0 x overlap, the approach speed of a binary collision that reaches
    # this overlap (delta_max ~ g_n0 / w0), so lambda is one such a collision could produce. A
    # genuine first touch has overlap <= g_n dt << g_n / w0 (dt ~ t_n / 20) and is unchanged.
    w0 = jnp.sqrt(law.normal_stiffness / (0.5 * law.mass))
    g_n0 = jnp.where(approach, jnp.maximum(g_n_a, w0 * overlap), 1.0)
    r_t = tangential_restitution(rule, g_n0, g_ct_a)
    eta = tangential_coupling(r_t, q)
    lam0 = -2.0 * eta * g_ct_a / ((1.0 + r_n) * g_n0)
    # |lambda| <= mu holds analytically (r_t >= r_t^C); the clip removes round-off above mu
    lam0 = jnp.where(approach, jnp.clip(lam0, -law.friction, law.friction), 0.0)
    h0 = jnp.where(approach, -(1.0 - BUDGET_SLACK) * (1.0 - r_t**2) * 0.5 * m_t * g_ct_a**2, 0.0)
    m_eff = 0.5 * law.mass
    # the rule's tangential impulse J_t* = lambda (1 + r_n) m_eff g_n0 (at mu = inf -(1 + r_t) m_t g_ct0,
    # whatever g_n0): the history slot holds what is left of it, R
    j_t = lam0 * (1.0 + r_n) * m_eff * g_n0
    rest = jnp.where(new, jnp.where(approach, j_t, 0.0), lam_prev)
    # this step's ratio: what is left over (1 - DELIVERY_MARGIN) x the normal impulse still to come,
    # J_rem (``_remaining_normal_impulse``) plus half of this sample (velocity Verlet applies it for
    # dt centred on now); a sample that exceeds it is the last and delivers all of R
    j_rem = _remaining_normal_impulse(law, overlap, g_n, f_n)
    lam = rest / jnp.maximum((1.0 - DELIVERY_MARGIN) * (j_rem + 0.5 * f_n * dt), jnp.maximum(f_n * dt, 1e-300))
    lam = jnp.clip(lam, -law.friction, law.friction)
    h = jnp.where(new, h0, h_prev)
    kick = lam * f_n * dt
    # slip along the kick before it (p < 0: the kick brakes) and the largest slip it may leave:
    # braking to zero is free; beyond zero, or along a slip that already follows the kick, the
    # slip energy m_t p^2 / 2 may grow only out of the budget. (Not "the largest kick whose own
    # work fits": a kick reversing g_ct -> -g_ct costs nothing for the pair, but such flips,
    # repeated every step, couple through the discs' other contacts and injected energy.)
    sigma = jnp.sign(kick)
    p = sigma * g_ct_half
    room = jnp.maximum(h, 0.0)
    # a braking kick removes at most BRAKE_FRACTION of the slip per step beyond what the budget
    # pays for: contacts that share a disc each brake their own slip, and full brakes overshoot
    # together
    lift = jnp.sqrt(2.0 * room / m_t)
    p_max = jnp.where(p < 0, (1.0 - BRAKE_FRACTION) * p + lift, jnp.sqrt(p**2 + lift**2))
    dp = jnp.abs(kick) / m_t
    s = jnp.where(dp > 0, jnp.clip((p_max - p) / jnp.where(dp > 0, dp, 1.0), 0.0, 1.0), 1.0)
    a = kick**2 / (2.0 * m_t)
    b = kick * g_ct_half
    work = s * b + s * s * a
    f_t = s * lam * f_n
    rest = jnp.where(contact, rest - f_t * dt, 0.0)
    h = jnp.where(contact, h - work, 0.0)
    return f_t, rest, h


def _cundall_strack(law: ContactLaw, f_n, trial, u, g_ct_half, new, contact, contact_prev, safe, xi_prev, trial_prev,
                    dt):
    """F_t and the spring xi of the Cundall-Strack law for one step (module docstring; the onset
    and end corrections of ``pair_forces``)."""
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
    return f_t, xi


def pair_forces(law: ContactLaw, r_ij, g, g_half, w_sum_half, xi_prev, overlap_prev, trial_prev, radius, dt, valid=True,
                budget_prev=0.0) -> PairForces:
    """Contact forces for a batch of candidate pairs at one time step (pure, jit/vmap-safe).

    Args:
        law: the ContactLaw (scalar fields, or broadcastable to the pair batch).
        r_ij: r_j - r_i (minimum image) at the new time, shape (P, 2).
        g: v_i - v_j at the new time (predicted), shape (P, 2), for the dashpot.
        g_half, w_sum_half: v_i - v_j (P, 2) and w_i + w_j (P,) at the half step (velocity
            Verlet), whose contact slip g_ct = g . t + a (w_i + w_j) integrates xi and is the
            slip this step's tangential kick acts on.
        xi_prev, overlap_prev, trial_prev, budget_prev: the pair's tangential history, overlap,
            unclipped normal force and work budget at the previous step.
        radius: a; dt: the time step; valid: mask of real (not padding) pairs.

    Velocity Verlet applies each force sample for dt in total, so the impulse of a contact is
    the sum of its samples times dt. Forces that jump when a contact starts or ends make that
    sum first-order accurate; two corrections restore second order:

    - onset: a contact that started between steps began u dt ago, u = delta / (g_n dt) in
      [0, 1]; the spring starts at xi = g_ct u dt and the dashpot force of the first sample is
      weighted by (u + 1/2) (the part of the sample's interval inside the contact). The
      impulse_ratio force is proportional to that same weighted F_n.
    - end (Cundall-Strack spring; the clipped normal force, and so the impulse_ratio force,
      is already continuous there): when the force pulse has ended since the previous step
      (F_n > 0 then, 0 now), at fraction u_e = T_prev / (T_prev - T) of the step
      (T: unclipped normal force), the last sample's tangential force should have acted for
      (u_e + 1/2) dt instead of dt; the difference (u_e - 1/2) F_t,prev is added now.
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
    model = law.compiled_model
    if model != "cundall_strack":
        # the co-rotation force (impulse_ratio): g_t is the centres' tangential relative velocity at the
        # new time (the dashpot's)
        g_t = jnp.where(safe, (r_ij[..., 0] * g[..., 1] - r_ij[..., 1] * g[..., 0]) / dist, 0.0)
        co_n, co_t = _co_rotation_force(law, g_t, g_n, dist, overlap, weight, contact, dt)
    if law.no_tangential_force:  # impulse_ratio with J_t* = 0 in every element (ContactLaw): exact zeros
        zeros = jnp.zeros_like(overlap)
        force = (co_n - f_n)[..., None] * n + co_t[..., None] * t
        return PairForces(force=force, torque=zeros, xi=zeros, budget=zeros, overlap=overlap, normal_trial=trial,
                          new_contact=new)
    if model != "impulse_ratio":
        f_t_cs, xi_cs = _cundall_strack(law, f_n, trial, u, g_ct_half, new, contact, contact_prev, safe, xi_prev,
                                        trial_prev, dt)
    if model != "cundall_strack":
        f_t_ir, rest, h = _impulse_ratio(law, f_n, r_ij, g_half, w_sum_half, radius, u, g_ct_half, new, contact,
                                         xi_prev, budget_prev, dt, overlap, g_n)
    if model == "cundall_strack":
        force = -f_n[..., None] * n + f_t_cs[..., None] * t
        return PairForces(force=force, torque=radius * f_t_cs, xi=xi_cs, budget=jnp.zeros_like(overlap), overlap=overlap,
                          normal_trial=trial, new_contact=new)
    if model == "impulse_ratio":
        f_t, xi, budget = f_t_ir, rest, h
    else:  # MIXED_MODELS: both laws evaluated, one selected per pair
        ratio = law.tangential_model == _IMPULSE_RATIO
        f_t = jnp.where(ratio, f_t_ir, f_t_cs)
        xi = jnp.where(ratio, rest, xi_cs)
        budget = jnp.where(ratio, h, 0.0)
        co_n = jnp.where(ratio, co_n, 0.0)
        co_t = jnp.where(ratio, co_t, 0.0)
    # the torque is the tangential contact force's alone: the co-rotation force acts on the centres
    force = (co_n - f_n)[..., None] * n + (f_t + co_t)[..., None] * t
    torque = radius * f_t
    return PairForces(force=force, torque=torque, xi=xi, budget=budget, overlap=overlap, normal_trial=trial,
                      new_contact=new)
