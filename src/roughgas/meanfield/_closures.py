r"""Closures: how a collision-averaged energy change follows from (T_tr, T_rot).

A closure supplies the collision-weighted averages, over Gaussian velocities and spins at
(T_tr, T_rot), of the change of the colliding pair's translational and rotational kinetic
energy in one collision, <dE_tr> and <dE_rot> [energy]. The solver only ever calls
``energy_changes``; a new closure is a new subclass, nothing else changes:

    dT_tr/dt  = (nu / 2) <dE_tr> + m xi0^2,      dT_rot/dt = nu <dE_rot>.

For a constant r_t (eta = q (1 + r_t) / (2 (1 + q))) the averages are linear:

    <dE_tr>  = -4 A T_tr + 4 B T_rot,      <dE_rot> = 4 B T_tr - 4 C T_rot,
    A = (1 - r_n^2)/4 + eta (1 - eta)/2,   B = eta^2 / (2q),   C = eta/(2q) (1 - eta/q),

which is the paper's eq. (1) for D = 2. Closures:

``ConstantRestitution`` ("constant")  r_t = r_t^m: exact for mu = inf (Huthmann-Zippelius).
``ImpactAveragedRestitution`` ("paper")  r_t -> <r_t>(r_n, mu, r_t^m), the paper's average over
    impact parameter. The theory then depends on (mu, r_t^m) only through <r_t>.
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp

from ..collision import impact_averaged_tangential_restitution, tangential_coupling
from ._params import MeanFieldParams


class Closure(eqx.Module):
    """Base class of mean-field closures (a pytree; pass instances through jit freely)."""

    name = "abstract"

    @abc.abstractmethod
    def energy_changes(self, params: MeanFieldParams, T_tr, T_rot):
        """Return (<dE_tr>, <dE_rot>) per collision [energy], homogeneous of degree 1 in T."""

    @abc.abstractmethod
    def steady_ratio(self, params: MeanFieldParams):
        """Steady R = T_rot / T_tr: the root of <dE_rot>(1, R) = 0 (dimensionless)."""

    @abc.abstractmethod
    def effective_tangential_restitution(self, params: MeanFieldParams, T_tr=1.0, T_rot=None):
        """The r_t a constant-r_t theory would need to give the same rates (dimensionless)."""


def linear_coefficients(r_n, r_t, q):
    """(A, B, C) of the constant-r_t theory (dimensionless)."""
    eta = tangential_coupling(r_t, q)
    A = (1.0 - r_n**2) / 4.0 + eta * (1.0 - eta) / 2.0
    B = eta**2 / (2.0 * q)
    C = eta / (2.0 * q) * (1.0 - eta / q)
    return A, B, C


class _ConstantRtClosure(Closure):
    """A closure whose rates are those of a constant effective r_t."""

    def coefficients(self, params: MeanFieldParams):
        r_t = self.effective_tangential_restitution(params)
        return linear_coefficients(params.normal_restitution, r_t, params.inertia_factor)

    def energy_changes(self, params, T_tr, T_rot):
        A, B, C = self.coefficients(params)
        return -4.0 * A * T_tr + 4.0 * B * T_rot, 4.0 * B * T_tr - 4.0 * C * T_rot

    def steady_ratio(self, params):
        # B / C with the common factor eta cancelled, so that r_t = -1 (eta = 0) gives R = 0
        # instead of 0/0; equals q (1 + r_t) / (1 + 2q - r_t).
        q = params.inertia_factor
        eta = tangential_coupling(self.effective_tangential_restitution(params), q)
        return eta / (1.0 - eta / q)


class ConstantRestitution(_ConstantRtClosure):
    """r_t = r_t^m in every collision: the mu -> infinity theory (friction is ignored)."""

    name = "constant"

    def effective_tangential_restitution(self, params, T_tr=1.0, T_rot=None):
        return jnp.asarray(params.max_tangential_restitution)


class ImpactAveragedRestitution(_ConstantRtClosure):
    """The paper's closure: r_t replaced by its average over impact parameter <r_t>."""

    name = "paper"

    def effective_tangential_restitution(self, params, T_tr=1.0, T_rot=None):
        return impact_averaged_tangential_restitution(params.collision_rule)


_CLOSURES = {"constant": ConstantRestitution, "paper": ImpactAveragedRestitution}


def register_closure(name: str, cls) -> None:
    """Make ``get_closure(name)`` (and the CLI's ``--closure name``) return ``cls()``."""
    _CLOSURES[name] = cls


def closure_names():
    return sorted(_CLOSURES)


def get_closure(closure) -> Closure:
    """A Closure instance from an instance or a name ("constant", "paper", ...)."""
    if isinstance(closure, Closure):
        return closure
    try:
        return _CLOSURES[closure]()
    except (KeyError, TypeError):
        from .._validate import ParameterError

        raise ParameterError(f"closure = {closure!r} is unknown; allowed: {', '.join(closure_names())}") from None
