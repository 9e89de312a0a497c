"""Batched Jacobian and linearised rates: each element of a batched call equals its own call.

The reference for every element is the unbatched call (an independent code path: no vmap),
and for the Jacobian also a central finite difference of ``temperature_rates``.
"""

import jax
import numpy as np
import pytest

import roughgas  # noqa: F401  (float64)
from roughgas import meanfield as mf

# jitted once per closure and shape (batched, scalar): op-by-op dispatch of jacfwd is slow
jacobian = jax.jit(mf.jacobian, static_argnums=3)
rates = jax.jit(mf.temperature_rates, static_argnums=3)
linearised_rates = jax.jit(mf.linearised_rates, static_argnums=3)

R_N = np.array([0.5, 0.9, 0.95])
MU = np.array([0.1, 0.5, np.inf])


@pytest.fixture(scope="module")
def batch():
    # a (3,) batch of parameter sets, evaluated at a (3,) batch of temperatures
    return mf.MeanFieldParams(R_N, 0.4, MU, 0.34, 1.0), np.array([1.0, 1.7, 2.3]), np.array([0.2, 0.5, 0.7])


@pytest.mark.parametrize("closure", ["paper", "coulomb"])
def test_batched_jacobian_equals_each_set(batch, closure):
    params, T_tr, T_rot = batch
    J = np.asarray(jacobian(params, T_tr, T_rot, closure))
    assert J.shape == (3, 2, 2)
    for k in range(3):
        one = mf.MeanFieldParams(R_N[k], 0.4, MU[k], 0.34, 1.0)
        Jk = np.asarray(jacobian(one, T_tr[k], T_rot[k], closure))
        # same arithmetic, vmapped or not: equal to round-off (1e-12 relative)
        np.testing.assert_allclose(J[k], Jk, rtol=1e-12, atol=1e-14)
        if k != 1:
            continue
        # independent check (one set): central differences, error O(h^2) ~ 1e-10 at h = 1e-5
        h = 1e-5
        for col, (dtr, drot) in enumerate([(h, 0.0), (0.0, h)]):
            up = np.array(rates(one, T_tr[k] + dtr, T_rot[k] + drot, closure))
            dn = np.array(rates(one, T_tr[k] - dtr, T_rot[k] - drot, closure))
            np.testing.assert_allclose(J[k][:, col], (up - dn) / (2 * h), rtol=1e-6, atol=1e-9)


def test_batched_linearised_rates_broadcast_and_equal_each_set(batch):
    params, T_tr, T_rot = batch
    slow, fast = linearised_rates(params, T_tr, T_rot, "paper")
    assert np.shape(slow) == (3,) and np.shape(fast) == (3,)
    for k in range(3):
        one = mf.MeanFieldParams(R_N[k], 0.4, MU[k], 0.34, 1.0)
        s, f = linearised_rates(one, T_tr[k], T_rot[k], "paper")
        np.testing.assert_allclose([slow[k], fast[k]], [s, f], rtol=1e-12)
        # the rates are minus the eigenvalues of the Jacobian (numpy's, an independent solver)
        eig = np.sort(-np.linalg.eigvals(np.asarray(jacobian(one, T_tr[k], T_rot[k], "paper"))).real)
        np.testing.assert_allclose([s, f], eig, rtol=1e-10)
    # a scalar temperature broadcasts against the parameter batch
    s_b, _ = linearised_rates(params, 1.0, 0.5, "paper")
    assert np.shape(s_b) == (3,)
