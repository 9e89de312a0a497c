"""Pair list: same pairs as a brute-force O(N^2) search (an independent method), overflow flags,
history carried by key, the skin/2 rebuild criterion."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from roughgas import neighbors as nb


def _brute(pos, box, cutoff):
    n = len(pos)
    d = pos[None, :, :] - pos[:, None, :]
    d -= box * np.round(d / box)
    r2 = np.sum(d * d, axis=-1)
    i, j = np.nonzero(np.triu(r2 < cutoff**2, k=1))
    return set(zip(i.tolist(), j.tolist()))


@pytest.mark.parametrize("n, box", [(300, 20.0), (60, 3.7), (40, 2.5)])
def test_pairs_equal_brute_force(n, box):
    """Cell search (n_cells >= 3, incl. exactly 3) and the all-pairs fallback (box < 3 cutoffs)."""
    rng = np.random.default_rng(n)
    pos = rng.uniform(0, box, (n, 2))
    spec, pairs = nb.allocate(jnp.asarray(pos), box, 1.0, 0.2, cell_capacity=n)
    assert spec.n_cells == int(box // 1.2) if box // 1.2 >= 3 else spec.n_cells == 0
    valid = np.asarray(pairs.valid)
    i, j = np.asarray(pairs.i)[valid], np.asarray(pairs.j)[valid]
    got = set(zip(np.minimum(i, j).tolist(), np.maximum(i, j).tolist()))
    assert got == _brute(pos, box, 1.2)
    assert len(got) == int(valid.sum())  # each pair once
    key = np.asarray(pairs.key)
    np.testing.assert_array_equal(key[valid], np.minimum(i, j) * n + np.maximum(i, j))
    assert np.all(key[~valid] == n * n)
    assert np.all(np.diff(np.asarray(pairs.i)) >= 0)  # sorted i (sorted scatter)
    assert not bool(pairs.overflow)


def test_overflow_flags():
    rng = np.random.default_rng(1)
    box = 12.0
    pos = jnp.asarray(rng.uniform(0, box, (200, 2)))
    spec, pairs = nb.allocate(pos, box, 1.0, 0.2)
    n_true = int(pairs.n_pairs)
    small = nb.NeighborSpec(spec.n_particles, spec.box, spec.cutoff, spec.n_cells, spec.cell_capacity, n_true - 1)
    cut = nb._jit_build(small, pos)
    assert bool(cut.overflow)
    # allocate's host-side truncation of its probe list agrees with a build at that capacity
    spec_x, exact = nb.allocate(pos, box, 1.0, 0.2, pair_capacity=n_true)
    assert not bool(exact.overflow)
    np.testing.assert_array_equal(np.asarray(exact.key), np.asarray(nb._jit_build(spec_x, pos).key))
    cells = nb.NeighborSpec(spec.n_particles, spec.box, spec.cutoff, spec.n_cells, 1, spec.pair_capacity)
    assert bool(nb._jit_build(cells, pos).overflow)  # ~2 random points per cell: some hold more than 1


def test_cell_bound_holds_for_dense_packing():
    """A hexagonal packing at 5% overlap never exceeds the default cell capacity."""
    d = 0.95
    nx = 40
    ny = int(nx * 2 / np.sqrt(3))
    box_x = nx * d
    xs = np.array([((k % nx) + 0.5 * ((k // nx) % 2)) * d for k in range(nx * ny)])
    ys = np.array([(k // nx) * d * np.sqrt(3) / 2 for k in range(nx * ny)])
    pos = np.stack([xs, ys], 1)
    box = max(box_x, ys.max() + d * np.sqrt(3) / 2)
    pos = pos[(pos[:, 0] < box) & (pos[:, 1] < box)]
    spec, pairs = nb.allocate(jnp.asarray(pos), box, 1.0, 0.3)
    assert not bool(pairs.overflow)


def test_carry_by_key():
    """Unsorted keys; only pairs with history carry; the buffer's overflow is reported."""
    old = jnp.asarray([100, 7, 3, 12, 25], jnp.int64)
    new = jnp.asarray([12, 1, 100, 50, 7, 25], jnp.int64)
    xi_old = jnp.asarray([10.0, 0.7, 0.3, 1.2, 0.0])
    ov_old = jnp.asarray([0.0, 0.0, 0.0, 0.0, 0.0])
    for cap in (None, 4):
        xi, ov, lost = nb.carry(old, new, xi_old, ov_old, capacity=cap)
        np.testing.assert_array_equal(np.asarray(xi), [1.2, 0.0, 10.0, 0.0, 0.7, 0.0])
        assert not bool(lost) and np.all(np.asarray(ov) == 0.0)
    xi, _, lost = nb.carry(old, new, xi_old, ov_old, capacity=3)  # 4 pairs with history
    assert bool(lost)


def test_rebuild_criterion_is_half_skin():
    pos = jnp.asarray([[1.0, 1.0], [5.0, 5.0], [9.9, 3.0]])
    pairs = nb.PairList(i=None, j=None, key=None, reference=pos, n_pairs=None, overflow=None)
    check = jax.jit(nb.needs_rebuild, static_argnums=(2, 3))
    assert not bool(check(pairs, pos.at[2, 0].set(0.09), 10.0, 0.4))  # 0.19 through the boundary
    assert bool(check(pairs, pos.at[2, 0].set(0.11), 10.0, 0.4))
    assert bool(check(pairs, pos.at[0, 1].add(0.21), 10.0, 0.4))
