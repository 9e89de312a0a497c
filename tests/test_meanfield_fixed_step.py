"""meanfield.solve_fixed_step (the plotted MF curves) against the adaptive diffrax ``solve``."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

from roughgas import output
from roughgas._validate import ParameterError
from roughgas.meanfield import solve, solve_fixed_step
from roughgas.scenes import load_scene

# ``solve`` (Tsit5, rtol 1e-8, atol 1e-10 on log T_tr and T_rot/T_tr) is an independent
# integrator; fixed-step RK4 at h lambda <= 0.05 has a local error ~ (h lambda)^5 / 120: both
# are far below 1e-6 relative over a few thousand steps, so 1e-6 leaves room for round-off and
# a wrong vector field or stage weight (a first-order method) misses it by orders of magnitude.
TOL = 1e-6


@pytest.fixture(scope="module")
def driven():
    return output.driven_meanfield_params(load_scene("demo"))


def _check(params, ts, T_tr0, T_rot0, closures):
    fixed = solve_fixed_step(params, ts, T_tr0=T_tr0, T_rot0=T_rot0, closures=closures)
    for name, curve in zip(closures, fixed):
        ref = solve(params, ts, T_tr0=T_tr0, T_rot0=T_rot0, closure=name)
        np.testing.assert_allclose(curve.T_tr, ref.T_tr, rtol=TOL, err_msg=name)
        # T_rot starts at 0: compare it on the scale of T_tr
        np.testing.assert_array_less(np.abs(curve.T_rot - ref.T_rot) / ref.T_tr, TOL, err_msg=name)


def test_driven_curves_match_adaptive_solve(driven):
    """The demo's three closures from a cold, spinless start to past their steady state."""
    _check(driven, np.linspace(0.0, 10.0, 400), 0.2, 0.0, tuple(output.theory_closures()))


def test_free_cooling_curve_matches_adaptive_solve(driven):
    """xi0 = 0 from T_tr = 100 over several decades of cooling (Haff's law regime)."""
    cooling = eqx.tree_at(lambda p: p.driving_amplitude, driven, jnp.asarray(0.0))
    _check(cooling, np.linspace(0.0, 50.0, 400), 100.0, 10.0, ("paper",))


def test_rejects_nonpositive_temperature(driven):
    with pytest.raises(ParameterError, match="T_tr0"):
        solve_fixed_step(driven, np.linspace(0.0, 1.0, 4), T_tr0=0.0)
