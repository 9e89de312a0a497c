r"""Candidate-pair list for discs in a periodic square box: cell list + Verlet skin.

The list holds every pair with centre distance below ``cutoff = diameter + skin`` at the time
it was built, once each, with ``i`` ascending (rows of a particle-major list: sorted scatters)
and the canonical key ``min(i, j) N + max(i, j)`` (padding: the sentinel ``N^2``); keys are
not sorted (sorting them cost ~25% of a rebuild), ``carry`` matches them.
If no particle has moved more than ``skin / 2`` since (minimum image), every pair now closer
than the diameter is in the list, so contacts are never missed; ``needs_rebuild`` tests that.

Building is O(N): particles are binned into an ``n_cells x n_cells`` grid of cells of side
``box / n_cells >= cutoff`` holding at most ``cell_capacity`` particles each, and only a
half shell of neighbouring cells (own + 4 of 8) is searched. Small boxes (fewer than 3 cells per side) use all N(N-1)/2
pairs instead. Capacities are explicit: ``build`` never grows arrays (it runs under jit) but
sets ``overflow`` when a cell or the pair list is full; the caller must then ``allocate``
anew with larger capacities and repeat the work done since the last good state.

The split follows jax-md's ``partition``: ``allocate`` (host, concrete values) chooses the
static sizes, ``build`` / ``needs_rebuild`` / ``carry`` are pure and jittable.

Units: lengths in the units of ``box`` (package default: particle diameters).
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ._validate import ParameterError

__all__ = ["NeighborSpec", "PairList", "allocate", "build", "needs_rebuild", "carry", "minimum_image"]

#: Smallest centre distance a cell must accommodate when bounding its occupancy: the engine
#: stops a run once an overlap exceeds 5% of the diameter.
_MIN_SEPARATION = 0.95


class NeighborSpec(eqx.Module):
    """Static sizes of a pair list (hashable: part of the compiled function's identity).

    Attributes:
        n_particles: N.
        box: side L of the periodic box [length].
        cutoff: diameter + skin [length].
        n_cells: cells per side (0: all-pairs search for small boxes).
        cell_capacity: particles a cell may hold.
        pair_capacity: P, pairs the list may hold.
    """

    n_particles: int = eqx.field(static=True)
    box: float = eqx.field(static=True)
    cutoff: float = eqx.field(static=True)
    n_cells: int = eqx.field(static=True)
    cell_capacity: int = eqx.field(static=True)
    pair_capacity: int = eqx.field(static=True)


class PairList(eqx.Module):
    """Candidate pairs (arrays of length P) and the positions they were built from.

    Attributes:
        i, j: particle indices, N - 1 for padding (int32); i is sorted.
        key: min(i, j) N + max(i, j), unique per pair (not sorted); padding N^2 (int64).
        reference: positions at build time, shape (N, 2) [length].
        n_pairs: number of real pairs found (may exceed P when overflowing).
        overflow: a cell or the list was too small; the list is then incomplete.
    """

    i: jnp.ndarray
    j: jnp.ndarray
    key: jnp.ndarray
    reference: jnp.ndarray
    n_pairs: jnp.ndarray
    overflow: jnp.ndarray

    @property
    def valid(self):
        """Mask of real pairs."""
        return self.key < self.sentinel

    @property
    def sentinel(self):
        n = self.reference.shape[0]
        return jnp.asarray(n, jnp.int64) * n


def minimum_image(dr, box):
    """dr - L round(dr / L): the periodic image nearest to zero [length]."""
    return dr - box * jnp.round(dr / box)


def _cell_layout(box: float, cutoff: float) -> tuple[int, float]:
    n_cells = int(math.floor(box / cutoff))
    return (n_cells if n_cells >= 3 else 0), (box / n_cells if n_cells >= 3 else box)


def _cell_bound(side: float, diameter: float) -> int:
    """Most particles a square of side ``side`` holds with centres >= 0.95 d apart.

    Discs of diameter 0.95 d centred in the square lie in a square of side ``side + 0.95 d``;
    their area fraction there cannot exceed hexagonal packing pi / (2 sqrt 3).
    """
    dm = _MIN_SEPARATION * diameter
    return max(1, int(math.floor((side + dm) ** 2 / (dm * dm * math.sqrt(3.0) / 2.0))))


def compact_indices(mask, size: int):
    """Ascending indices of the True entries of ``mask``, padded with len(mask) to ``size``.

    Same result as ``jnp.nonzero(mask, size=size, fill_value=len(mask))``; a log-depth prefix sum
    (``associative_scan``) and one scatter are ~2x faster than nonzero's cumsum on XLA CPU.
    Entries beyond ``size`` are dropped (the caller flags the overflow).
    """
    n = mask.shape[0]
    rank = jax.lax.associative_scan(jnp.add, mask.astype(jnp.int32)) - 1
    target = jnp.where(mask, rank, size)
    return jnp.full((size,), n, jnp.int32).at[target].set(jnp.arange(n, dtype=jnp.int32), mode="drop")


def _compact(mask, i_of, j_of, n, capacity):
    """Sorted keys of the True entries of ``mask`` (pairs i_of, j_of), padded to ``capacity``."""
    flat = mask.ravel()
    n_pairs = jnp.sum(flat, dtype=jnp.int32)
    idx = compact_indices(flat, capacity)
    real = idx < flat.shape[0]
    idx_c = jnp.where(real, idx, 0)
    sentinel = jnp.asarray(n, jnp.int64) * n
    key = jnp.where(real, i_of.ravel()[idx_c].astype(jnp.int64) * n + j_of.ravel()[idx_c], sentinel)
    return jnp.sort(key), n_pairs


def build(spec: NeighborSpec, position) -> PairList:
    """All pairs with centre distance < cutoff at ``position`` (pure, jittable).

    Args:
        spec: static sizes (``allocate``).
        position: (N, 2) positions in [0, L) [length].
    """
    n = spec.n_particles
    box = spec.box
    cut2 = spec.cutoff**2
    if spec.n_cells == 0:
        ii, jj = np.triu_indices(n, k=1)
        ii = jnp.asarray(ii, jnp.int32)
        jj = jnp.asarray(jj, jnp.int32)
        dr = minimum_image(position[jj] - position[ii], box)
        mask = jnp.sum(dr * dr, axis=-1) < cut2
        key, n_pairs = _compact(mask, ii, jj, n, spec.pair_capacity)
        cell_overflow = jnp.asarray(False)
    else:
        nc = spec.n_cells
        cap = spec.cell_capacity
        side = box / nc
        c = jnp.clip(jnp.floor(position / side).astype(jnp.int32), 0, nc - 1)
        cid = c[:, 0] * nc + c[:, 1]
        me1 = jnp.arange(n, dtype=jnp.int32)
        # the stable argsort of cid as one sort of the distinct integers cid N + index: XLA CPU
        # sorts plain integer keys ~5x faster than (key, index) pairs with a comparator
        order = (jnp.sort(cid.astype(jnp.int64) * n + me1) % n).astype(jnp.int32)
        count = jnp.zeros((nc * nc,), jnp.int32).at[cid].add(1)
        start = jax.lax.associative_scan(jnp.add, count) - count  # the first of each cell in ``order``
        cell_overflow = jnp.max(count) > cap
        slot = jnp.arange(cap, dtype=jnp.int32)
        table = jnp.where(slot < count[:, None], order[jnp.clip(start[:, None] + slot, 0, n - 1)], n)
        # half-shell stencil: the own cell (pairs j > i) and 4 of the 8 neighbours, so every
        # pair of distinct cells is searched once (distinct for n_cells >= 3)
        off = jnp.asarray([(0, 0), (1, -1), (1, 0), (1, 1), (0, 1)], jnp.int32)
        nb_ = (c[:, None, :] + off[None]) % nc
        width = 5 * cap
        cand = table[nb_[..., 0] * nc + nb_[..., 1]].reshape(n, width)
        me = me1[:, None]
        own = (jnp.arange(width) < cap)[None, :]
        real = (cand < n) & jnp.where(own, cand > me, True)
        dr = minimum_image(position[jnp.where(real, cand, 0)] - position[:, None, :], box)
        mask = real & (jnp.sum(dr * dr, axis=-1) < cut2)
        # particle-major compaction: row r's pairs fill slots row_start[r] ... in column order,
        # which keeps i = r ascending without sorting P keys
        row_count = jnp.sum(mask, axis=1, dtype=jnp.int32)
        n_pairs = jnp.sum(row_count)
        row_start = jax.lax.associative_scan(jnp.add, row_count) - row_count  # cumsum: ~3x slower on CPU
        pcap = spec.pair_capacity
        k = jnp.arange(pcap, dtype=jnp.int32)
        valid = k < n_pairs
        # i[k]: the row whose slots hold k = the number of rows r >= 1 starting at or before k
        # (rows are contiguous and row_start ascends; padding slots get N - 1)
        marks = jnp.zeros((pcap,), jnp.int32).at[row_start[1:]].add(1, mode="drop")
        i = jax.lax.associative_scan(jnp.add, marks)
        if width <= 64:
            # j[k]: the m-th (m = k - row_start[i]) candidate of row i inside the cutoff, found in
            # the row's mask as a 64-bit word (clear the m lowest set bits, take the lowest): O(P)
            # elementwise work instead of a scatter of all N x width candidates (2x the build)
            bits = jnp.sum(jnp.where(mask, jnp.left_shift(jnp.uint64(1), jnp.arange(width, dtype=jnp.uint64)),
                                     jnp.uint64(0)), axis=1, dtype=jnp.uint64)
            word = bits[i]
            m = k - row_start[i]
            for t in range(width - 1):
                word = jnp.where(t < m, word & (word - jnp.uint64(1)), word)
            lowest = word & (~word + jnp.uint64(1))
            col = jax.lax.population_count(lowest - jnp.uint64(1)).astype(jnp.int32)
            j = jnp.where(valid, cand.reshape(-1)[i * width + col], n - 1)
        else:
            rank = jax.lax.associative_scan(jnp.add, mask.astype(jnp.int32), axis=1) - 1
            target = jnp.where(mask, row_start[:, None] + rank, pcap)
            j = jnp.full((pcap,), n - 1, jnp.int32).at[target.ravel()].set(cand.ravel(), mode="drop")
        sentinel = jnp.asarray(n, jnp.int64) * n
        key = jnp.where(valid, jnp.minimum(i, j).astype(jnp.int64) * n + jnp.maximum(i, j), sentinel)
    if spec.n_cells == 0:
        sentinel = jnp.asarray(n, jnp.int64) * n
        valid = key < sentinel
        # padding points at particle N-1 so that i stays sorted (keys are) for sorted scatters
        i = jnp.where(valid, key // n, n - 1).astype(jnp.int32)
        j = jnp.where(valid, key % n, n - 1).astype(jnp.int32)
    overflow = cell_overflow | (n_pairs > spec.pair_capacity)
    return PairList(i=i, j=j, key=key, reference=position, n_pairs=n_pairs, overflow=overflow)


def needs_rebuild(pairs: PairList, position, box: float, skin: float):
    """True when some particle moved more than skin / 2 since the list was built."""
    d = minimum_image(position - pairs.reference, box)
    return jnp.max(jnp.sum(d * d, axis=-1)) > (0.5 * skin) ** 2


def carry(old_key, new_key, *history, capacity: int | None = None):
    """Per-pair history (arrays aligned with ``old_key``) moved onto ``new_key``'s pairs.

    Pairs are matched by key (keys need not be sorted). Only pairs with some non-zero history
    can carry anything: they are compacted into a buffer of ``capacity`` (default: all), whose
    keys are sorted and searched; pairs new to the list get zeros (False).
    Returns ``(history aligned with new_key..., overflow)``; overflow: more than ``capacity``
    pairs had history (the excess was dropped; the caller must re-allocate and repeat).
    """
    p = old_key.shape[0]
    cap = p if capacity is None else min(int(capacity), p)
    has = jnp.zeros((p,), bool)
    for h in history:
        has = has | (h != 0)
    idx = compact_indices(has, cap)
    overflow = jnp.sum(has) > cap
    sentinel = jnp.iinfo(old_key.dtype).max
    small = jnp.where(idx < p, old_key[jnp.minimum(idx, p - 1)], sentinel)
    order = jnp.argsort(small)
    keys = small[order]
    src = jnp.minimum(idx[order], p - 1)
    pos = jnp.clip(jnp.searchsorted(keys, new_key), 0, cap - 1)
    found = (keys[pos] == new_key) & (keys[pos] != sentinel)
    take = src[pos]
    out = tuple(jnp.where(found, h[take], jnp.zeros((), h.dtype)) for h in history)
    return out + (overflow,)


def allocate(position, box: float, diameter: float, skin: float, *, pair_capacity: int | None = None,
             cell_capacity: int | None = None, min_pairs_per_particle: float = 0.0) -> tuple[NeighborSpec, PairList]:
    """Choose capacities for ``position`` (host-side, not jittable) and build the list.

    Args:
        position: (N, 2) concrete positions [length].
        box, diameter, skin: the box side, particle diameter and skin [length].
        pair_capacity: P; default 1.5 x (pairs found now) + 16, at least
            ``min_pairs_per_particle * N``.
        cell_capacity: default the packing bound of a cell at 5% overlap (``_cell_bound``).

    Returns ``(spec, pairs)``; raises ParameterError if the given capacities overflow.
    """
    position = jnp.asarray(position)
    n = int(position.shape[0])
    cutoff = float(diameter + skin)
    n_cells, side = _cell_layout(float(box), cutoff)
    if cell_capacity is None:
        cell_capacity = _cell_bound(side, float(diameter)) if n_cells else n
    max_pairs = n * (n - 1) // 2 if n_cells == 0 else n * 5 * cell_capacity
    probe = NeighborSpec(n, float(box), cutoff, n_cells, int(cell_capacity), int(max(max_pairs, 1)))
    found = _jit_build(probe, position)
    if bool(found.overflow):
        raise ParameterError(
            f"neighbour cells overflow at allocation (cell capacity {cell_capacity}); "
            "particles overlap far more than the contact law allows"
        )
    n_found = int(found.n_pairs)
    if pair_capacity is None:
        pair_capacity = max(int(1.5 * n_found) + 16, int(math.ceil(min_pairs_per_particle * n)))
    spec = NeighborSpec(n, float(box), cutoff, n_cells, int(cell_capacity), int(pair_capacity))
    return spec, _truncate(found, spec)


def _truncate(found: PairList, spec: NeighborSpec) -> PairList:
    """The list ``build(spec, ...)`` would return, cut from a larger one (keys sorted, padding last)."""
    p = spec.pair_capacity
    m = found.key.shape[0]
    n = spec.n_particles
    if p <= m:
        key, i, j = found.key[:p], found.i[:p], found.j[:p]
    else:
        extra = p - m
        key = jnp.concatenate([found.key, jnp.full((extra,), n * n, found.key.dtype)])
        i = jnp.concatenate([found.i, jnp.full((extra,), n - 1, found.i.dtype)])
        j = jnp.concatenate([found.j, jnp.full((extra,), n - 1, found.j.dtype)])
    overflow = found.overflow | (found.n_pairs > p)
    return PairList(i=i, j=j, key=key, reference=found.reference, n_pairs=found.n_pairs, overflow=overflow)


_jit_build = jax.jit(build, static_argnums=0)
