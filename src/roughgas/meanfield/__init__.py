"""Mean-field theory of a randomly driven 2D layer of rough spheres (Cafiero & Luding).

Public namespace (curated; implementation in private modules):

    MeanFieldParams, pair_correlation, rate_prefactor, collision_frequency     (_params)
    Closure, ConstantRestitution ("constant"), ImpactAveragedRestitution ("paper"),
        get_closure, register_closure, closure_names, linear_coefficients       (_closures)
    temperature_rates, steady_state, SteadyState, jacobian, linearised_rates,
        printed_gamma, two_dimensional_gamma                                     (_steady)
    solve, solve_batch (N sets, stiffness-sorted vmapped chunks), TemperatureCurves (_solve)
    solve_fixed_step: the curves of several closures by fixed-step RK4, cheap to compile (_fixed_step)
    CoulombClosure ("coulomb"): Gaussian averages with per-collision Coulomb r_t  (_coulomb)
    homogeneous_cooling_state, haff_temperature: free cooling, Haff's law        (_cooling)
"""

from ._params import MAX_AREA_FRACTION, MeanFieldParams, collision_frequency, pair_correlation, rate_prefactor
from ._closures import (
    Closure,
    ConstantRestitution,
    ImpactAveragedRestitution,
    closure_names,
    get_closure,
    linear_coefficients,
    register_closure,
)
from ._steady import (
    SteadyState,
    dissipation_coefficient,
    jacobian,
    linearised_rates,
    printed_gamma,
    steady_state,
    temperature_rates,
    two_dimensional_gamma,
)
from ._solve import TemperatureCurves, solve, solve_batch
from ._fixed_step import solve_fixed_step
from ._coulomb import CoulombClosure  # registers "coulomb"
from ._cooling import haff_temperature, homogeneous_cooling_state

__all__ = [
    "MAX_AREA_FRACTION",
    "MeanFieldParams",
    "collision_frequency",
    "pair_correlation",
    "rate_prefactor",
    "Closure",
    "ConstantRestitution",
    "ImpactAveragedRestitution",
    "closure_names",
    "get_closure",
    "linear_coefficients",
    "register_closure",
    "SteadyState",
    "dissipation_coefficient",
    "jacobian",
    "linearised_rates",
    "printed_gamma",
    "steady_state",
    "temperature_rates",
    "two_dimensional_gamma",
    "TemperatureCurves",
    "solve",
    "solve_batch",
    "solve_fixed_step",
    "homogeneous_cooling_state",
    "haff_temperature",
    "CoulombClosure",
]
