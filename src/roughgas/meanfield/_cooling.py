r"""Free cooling (xi0 = 0): the homogeneous cooling state of the MF theory and Haff's law.

Without driving the rates are homogeneous of degree 3/2 in the temperatures, so the ratio
rho = T_rot / T_tr relaxes to the fixed point rho_hcs of

    d rho / dt = (nu / T_tr) [<dE_rot>(1, rho) - (rho / 2) <dE_tr>(1, rho)] = 0,

(for a constant r_t: B rho^2 + (2C - A) rho - 2B = 0), after which T_tr obeys Haff's law

    dT_tr/dt = -k T_tr^{3/2},   k = G gamma_hcs,   gamma_hcs = -<dE_tr>(1, rho_hcs) / 4,
    T_tr(t)  = T_tr(0) / (1 + t / t_0)^2,   t_0 = 2 / (k sqrt(T_tr(0))),
    T_tr(t)  -> 4 / (k^2 t^2)   for t >> t_0   (independent of T_tr(0)).

Units: k [1 / (time sqrt(energy))], t_0 [time], temperatures [energy]. Derivation:
docs/physics.md#free-cooling.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from ._closures import Closure, get_closure
from ._params import MeanFieldParams, rate_prefactor
from ._steady import dissipation_coefficient


@eqx.filter_jit
def _ratio_rates(params, closure, rho):
    """<dE_rot>(1, rho) - (rho / 2) <dE_tr>(1, rho) at each rho: zero at the cooling state's ratio."""
    dE_tr, dE_rot = closure.energy_changes(params, 1.0, rho)
    return dE_rot - 0.5 * rho * dE_tr


def _ratio_rate(params, closure, rho):
    return float(_ratio_rates(params, closure, jnp.asarray(rho, dtype=float)))


def homogeneous_cooling_state(params: MeanFieldParams, closure: Closure | str = "paper") -> dict:
    """rho_hcs, gamma_hcs and Haff's coefficient k for concrete, unbatched params (plain floats).

    Returns {"R": rho_hcs, "gamma": gamma_hcs, "k": k} (see the module doc). The root is found
    by bisection on [0, rho_max] (the bracket doubles until the rate is negative there: at
    rho = 0 it is <dE_rot>(1, 0) >= 0, and it falls as -rho^2 for large rho), to 1e-14.
    """
    closure = get_closure(closure)
    lo, hi = 0.0, 1.0
    if _ratio_rate(params, closure, 0.0) <= 0.0:  # no spin coupling (r_t = -1 or mu = 0)
        rho = 0.0
    else:
        while _ratio_rate(params, closure, hi) > 0.0 and hi < 1e6:
            lo, hi = hi, 2.0 * hi
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            if _ratio_rate(params, closure, mid) > 0.0:
                lo = mid
            else:
                hi = mid
            if hi - lo <= 1e-14 * max(hi, 1.0):
                break
        rho = 0.5 * (lo + hi)
    gamma = float(dissipation_coefficient(params, rho, closure))
    k = float(rate_prefactor(params)) * gamma
    return {"R": rho, "gamma": gamma, "k": k}


def haff_temperature(t, T_tr0: float, k: float):
    """Haff's law T_tr(t) = T_tr0 / (1 + k sqrt(T_tr0) t / 2)^2 [energy] (k from above)."""
    t = np.asarray(t, dtype=float)
    return T_tr0 / (1.0 + 0.5 * k * math.sqrt(T_tr0) * t) ** 2
