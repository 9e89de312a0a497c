"""Integrator internals: the active-pair compaction equals jnp.nonzero (an independent method),
including the overflowing case where only the first ``size`` indices are kept."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from roughgas.neighbors import compact_indices as _compact_indices


@pytest.mark.parametrize("n, size, p", [(1000, 50, 0.01), (1000, 50, 0.2), (17, 5, 0.5), (19339, 505, 0.005), (8, 8, 0.0)])
def test_compaction_equals_nonzero(n, size, p):
    mask = jnp.asarray(np.random.default_rng(n + size).random(n) < p)
    got = jax.jit(_compact_indices, static_argnums=1)(mask, size)
    want = jnp.nonzero(mask, size=size, fill_value=n)[0]
    np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
