r"""Event-driven hard discs: the compiled event loop (numba) behind ``roughgas.ed``.

N hard discs (diameter sigma, mass m, I = q m (sigma/2)^2) in a periodic square box of side L
move in straight lines between instantaneous collisions; spins change only in collisions.

Neighbour lists with skins (Donev, Torquato & Stillinger, J. Comput. Phys. 202, 737 (2005),
with discs for their bounding boxes): each disc i has an anchor a_i, a point it stays within
the skin radius s of, and a list of the discs whose anchors lie within rl = sigma + 2 s of a_i
(symmetric). Discs not in each other's lists are > sigma apart while both stay in their skins,
so a disc's collisions are predicted only against its list (~5 discs at phi = 0.34); when it
reaches the rim of its skin it takes its present position as anchor and its lists are found
again from a grid of anchors (cells of side >= rl, searched 3 x 3).
A list that would outgrow its room (``LIST_ROOM``) makes every disc re-anchored and every list
rebuilt with twice the room (counted in full_rebuilds; not seen at the default room).

Events. Each disc i has exactly one pending event, the earliest of
  * a collision with a disc j of its list, at the smallest root of
    |r + v t| = sigma (r = r_i - r_j minimum image, v = v_i - v_j, b = r . v < 0):
        t = (r^2 - sigma^2) / (-b + sqrt(b^2 - v^2 (r^2 - sigma^2)))
    (the conjugate of (-b - sqrt(.)) / v^2: no cancellation for grazing or near pairs; an
    overlapping, approaching pair (r^2 < sigma^2 from round-off) gets t = 0: it collides now);
  * the rim of its skin, |r_i - a_i| = s (``skin_radius``: SKIN mean spacings, 0.61 sigma at
    phi = 0.34), where it is re-anchored (a list rebuild).
The pending events sit in a calendar of time buckets (Paul, J. Comput. Phys. 221, 615 (2007)):
O(1) per update, the next event the earliest of the first non-empty bucket.
Software prefetches fetch the data of the next kick's two discs while the events before it
run; they change no result.
Positions are lazy: disc i stores r_i at its own time t_i; r_i(t) = r_i + v_i (t - t_i).
Disc indices in the lists, the anchor grid and the calendar are int16 where they fit (N up to
~16000), int32 beyond: the smaller arrays keep more of the kernel's data in a core's cache.
Every collision and kick bumps the disc's event counter; a predicted collision records the
partner's counter and is discarded as stale (and its disc re-predicted) when that changed.
A collision re-predicts its two discs; a list rebuild one (its velocity is unchanged, so the
others' predictions with it stay valid).

Collision rule: ``roughgas.collision.collide`` operation by operation (unit normal from i to
j at contact), with the TC model of Luding & McNamara (Granular Matter 1, 113 (1998)) against
inelastic collapse: a collision in which one of the discs collided less than t_c before is
elastic in the normal direction (r_n = 1, also inside the Coulomb limit), counted as guarded.

Overlaps: contact times carry round-off, so discs meet at |r| = sigma (1 +- ~1e-15). A
collision always leaves the pair separating (g_n' = -r_n g_n <= 0), so a round-off overlap
never persists; a collision found at an overlap beyond OVERLAP_TOL sigma (a missed contact,
corrected by colliding at once) is counted, and the largest overlap met is reported.

Driving (``kick_mode`` 0, the default): momentum-conserving pair kicks at the times of a
Poisson process of rate Lambda: a uniform pair (i, j) gets v_i += s z, v_j -= s z, z ~ N(0, 1)^2.
With Lambda s^2 = xi0^2 (N - 1) / 2 the velocity increments have per unit time the covariance
xi0^2 (delta_ij - 1/N) per component: exactly that of white noise with the mean kick removed
(``roughgas.integrator.kick``), so the injected power is m xi0^2 (1 - 1/N) per particle. A kick
re-predicts only its two discs. ``kick_mode`` 1 (the fixed-interval reference, O(N) per kick):
every disc is kicked every ``kick_dt`` by xi0 sqrt(kick_dt) (z_i - mean z) and the whole
calendar is predicted again.

A call starts from positions at one common time (t = 0 of the call), sorts the discs by cell
(memory locality; kicks and the log use the discs' labels, so the order changes no trajectory),
anchors every disc at its position and rebuilds lists, counters and the calendar from them, and ends with every disc moved to the last
target time; so a run cut into calls (checkpoint / resume) executes the same operations as one cut the same way.

Random numbers: the SplitMix64 stream of ``roughgas._rng`` (word k = mix(base + k golden));
normals by the ziggurat of ``roughgas.dsmc_sequential``; the counter advances by every word
used and is part of the state.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.core import cgutils
from numba.extending import intrinsic

from .dsmc_sequential import _ZIG_F, _ZIG_K, _ZIG_R, _ZIG_W, _normal, _uniform, _word

__all__ = ["advance", "observe", "min_distance", "compiled_signatures", "COUNT_NAMES", "PROFILE_NAMES", "OVERLAP_TOL",
           "LOG_COLUMNS"]

#: overlap / sigma beyond which a collision counts as an overlap correction
OVERLAP_TOL = 1e-9

#: cell side in mean spacings n^(-1/2) (at least sigma) of the sort that orders the discs in memory
CELL_SIDE = 0.65

#: names of the int64 counters the kernel accumulates (``counts`` array)
COUNT_NAMES = ("collisions", "list_rebuilds", "kicks", "stale_events", "guarded_collisions",
               "overlap_corrections", "predictions", "full_rebuilds")
_C_COLL, _C_LIST, _C_KICK, _C_STALE, _C_GUARD, _C_CORR, _C_PRED, _C_REBUILD = range(8)

#: rows of the optional profile (``advance(profile=...)``, int64 (len, 2): cycles, events): the
#: time of each event type from its pop to its last calendar update (predictions included), the
#: calendar updates alone (a part of the four before), and the samples at the targets
PROFILE_NAMES = ("collisions", "kicks", "list_rebuilds", "stale_events", "calendar_updates", "samples")
_P_COLL, _P_KICK, _P_LIST, _P_STALE, _P_CAL, _P_SAMPLE = range(6)

#: columns of the optional collision log: i, j, n_x, n_y, v_i (2), v_j (2), w_i, w_j before,
#: v_i (2), v_j (2), w_i, w_j after, r_n used
LOG_COLUMNS = 19

_JIT = dict(cache=True, nogil=True, error_model="numpy")


@intrinsic
def _cycles(typingctx):
    """The CPU's time-stamp counter (LLVM readcyclecounter) [cycles]: the profile's clock (~20 cycles a read)."""
    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.readcyclecounter", fnty=ir.FunctionType(ir.IntType(64), []))
        return builder.call(fn, [])
    return types.int64(), codegen


@intrinsic
def _prefetch(typingctx, arr, i, j):
    """Ask the CPU to fetch the cache line of arr[i, j] (2-d) or arr[i] (1-d, j ignored) ahead of
    use (LLVM prefetch, read, keep in all caches); changes no result."""
    def codegen(context, builder, signature, args):
        aryty = signature.args[0]
        ary = context.make_array(aryty)(context, builder, args[0])
        idx = [args[1]] if aryty.ndim == 1 else [args[1], args[2]]
        ptr = cgutils.get_item_pointer(context, builder, aryty, ary, idx, wraparound=False)
        i8p = builder.bitcast(ptr, ir.IntType(8).as_pointer())
        i32 = ir.IntType(32)
        fn = builder.module.declare_intrinsic("llvm.prefetch", fnty=ir.FunctionType(ir.VoidType(), [i8p.type, i32, i32, i32]))
        builder.call(fn, [i8p, ir.Constant(i32, 0), ir.Constant(i32, 3), ir.Constant(i32, 1)])
        return context.get_dummy_value()
    return types.void(arr, i, j), codegen


@njit(**_JIT)
def _normal_pair(base, counter, zk, zw, zf, zr):
    """Two N(0, 1) variates (the ziggurat of ``roughgas.dsmc_sequential``); returns (x, y, counter)."""
    x, counter = _normal(base, counter, zk, zw, zf, zr)
    y, counter = _normal(base, counter, zk, zw, zf, zr)
    return x, y, counter


# ------------------------------------------------------------------------------ cells


# The anchor grid's cells are doubly linked lists of discs in two integer arrays of N + cells + 1
# slots: nxt[p] / prv[p] follow disc p, slot N + c stands for cell c (nxt[N + c] is its first
# disc; the first disc's predecessor is N + c) and the last slot takes the writes meant for the
# predecessor of no disc (-1). So insertion and removal have no branch: a helper whose array
# arguments die on one branch only makes numba keep reference counts (atomic increments and
# calls) on every call of it in the event loop.


@njit(inline="always")
def _cell_insert(nxt, prv, h, i):
    """Disc i becomes the first disc of the cell of slot h (N + cell)."""
    f = nxt[h]
    nxt[i] = f
    prv[i] = h
    prv[f if f >= 0 else prv.shape[0] - 1] = i
    nxt[h] = i


@njit(inline="always")
def _cell_remove(nxt, prv, i):
    """Disc i leaves its cell."""
    a = prv[i]
    b = nxt[i]
    nxt[a] = b
    prv[b if b >= 0 else prv.shape[0] - 1] = a


# ------------------------------------------------------------------------------ event calendar


# A calendar of time buckets (Paul, J. Comput. Phys. 221, 615 (2007)) holding each disc's one
# pending event: bucket b covers times [b w, (b + 1) w). The nb buckets of the present lap (nb a
# power of two) are the slots b & (nb - 1) of a ring, each an unsorted doubly linked list; events
# beyond the lap wait in an overflow list, sorted into the ring when the next lap starts. An
# update is O(1) (unlink, link at the head of its bucket); the next event is the earliest of the
# first non-empty bucket (~1-2 events at the width chosen). An event earlier than the present
# bucket (the clock moved past empty buckets to a kick or a sample) joins the present bucket.
# The lists live in two integer arrays of N + nb + 2 slots: slot N + s stands for bucket s (N + nb:
# the overflow; its successor is the bucket's first disc, the first disc's predecessor is the
# slot) and the last slot takes the writes meant for the predecessor of no disc (-1), so linking
# and unlinking have no branch (see the cells). cal (int64): [present bucket, first bucket of the
# next lap].


@njit(inline="always")
def _cal_slot(te, cal, inv_w, N, nb):
    """The list slot of an event at te: its bucket's in this lap, else the overflow's."""
    b = max(np.int64(min(te * inv_w, 4e18)), cal[0])
    return N + (b & (nb - 1)) if b < cal[1] else N + nb


@njit(inline="always")
def _cal_put(cnx, cpv, cal, inv_w, key, N, nb, i):
    """Disc i's event (at key[i]) into its bucket (after an unlink, or when building)."""
    h = _cal_slot(key[i], cal, inv_w, N, nb)
    _cell_insert(cnx, cpv, h, i)


@njit(inline="always")
def _cal_update(cnx, cpv, cal, inv_w, key, N, nb, i):
    """Disc i's event moved to key[i]."""
    _cell_remove(cnx, cpv, i)
    _cal_put(cnx, cpv, cal, inv_w, key, N, nb, i)


@njit(**_JIT)
def _cal_build(cnx, cpv, cal, inv_w, key, t):
    """Every disc's event in the calendar; the present bucket that of time t."""
    N = key.shape[0]
    nb = cnx.shape[0] - N - 2
    cnx[N:] = -1
    cal[0] = np.int64(t * inv_w)
    cal[1] = (cal[0] // nb + 1) * nb
    for i in range(N):
        _cal_put(cnx, cpv, cal, inv_w, key, N, nb, i)


@njit(**_JIT)
def _cal_new_lap(cnx, cpv, cal, inv_w, key):
    """The next lap (the ring is empty): the overflow's events of it go to their buckets; where
    none is that early, the lap of the earliest one. Returns False where every event is at t = inf."""
    N = key.shape[0]
    nb = cnx.shape[0] - N - 2
    cal[0] = cal[1]
    cal[1] += nb
    while True:
        moved = 0
        tmin = math.inf
        j = cnx[N + nb]
        while j >= 0:
            jn = cnx[j]
            tmin = min(tmin, key[j])
            if _cal_slot(key[j], cal, inv_w, N, nb) != N + nb:
                _cal_update(cnx, cpv, cal, inv_w, key, N, nb, j)
                moved += 1
            j = jn
        if moved > 0 or not tmin < math.inf:
            return moved > 0
        cal[0] = np.int64(tmin * inv_w)
        cal[1] = (cal[0] // nb + 1) * nb


@njit(inline="always")
def _cal_first(cnx, cal, key, N, nb):
    """(disc, time, True) of the earliest pending event, the present bucket moved on past empty
    ones; (0, inf, False) where the ring is empty up to the lap's end (``_cal_new_lap`` next).
    No call inside: an inlined helper that calls out keeps reference counts (see the cells)."""
    while cnx[N + (cal[0] & (nb - 1))] < 0 and cal[0] + 1 < cal[1]:
        cal[0] += 1
    i = cnx[N + (cal[0] & (nb - 1))]
    found = i >= 0
    i = max(i, 0)
    best = key[i] if found else math.inf
    j = cnx[i] if found else -1
    while j >= 0:
        kj = key[j]
        take = kj < best
        best = kj if take else best
        i = j if take else i
        j = cnx[j]
    return i, best, found


# ------------------------------------------------------------------------------ prediction


@njit(inline="always")
def _nearest_image(d, box, half):
    """The periodic image of a coordinate difference d within [-box/2, box/2] (|d| < 1.5 box)."""
    if d > half:
        return d - box
    if d < -half:
        return d + box
    return d


@njit(inline="always")
def _skin_exit(i, pos, vel, anc, s2):
    """Time until disc i (at its own time) reaches the rim |r_i - a_i| = s of its skin (s2 = s^2):
    the positive root of |d + v t|^2 = s^2, d = r_i - a_i, in the form without cancellation."""
    dx = pos[i, 0] - anc[i, 0]
    dy = pos[i, 1] - anc[i, 1]
    vx = vel[i, 0]
    vy = vel[i, 1]
    c = max(s2 - (dx * dx + dy * dy), 0.0)
    b = dx * vx + dy * vy
    v2 = vx * vx + vy * vy
    q = math.sqrt(b * b + v2 * c)
    den = b + q
    t1 = c / den
    t1 = t1 if den > 0.0 else 0.0
    t2 = (q - b) / v2
    te = t1 if b >= 0.0 else t2
    return te if v2 > 0.0 else math.inf


@njit(inline="always")
def _predict(i, t, pos, vel, tl, anc, nl, nn, count, col_partner, col_pcount, ev_time, ev_kind, box, sig2, s2):
    """Next event of disc i (moved to t): ev_time[i], ev_kind[i] (0 collision with col_partner[i],
    1 the rim of its skin). Only the discs of i's neighbour list can touch i before it leaves its skin."""
    half = 0.5 * box
    xi = pos[i, 0]
    yi = pos[i, 1]
    vxi = vel[i, 0]
    vyi = vel[i, 1]
    best = math.inf
    partner = -1
    for k in range(nn[i]):
        j = nl[i, k]
        dtj = t - tl[j]
        dx = xi - (pos[j, 0] + vel[j, 0] * dtj)
        dy = yi - (pos[j, 1] + vel[j, 1] * dtj)
        dx = _nearest_image(dx, box, half)
        dy = _nearest_image(dy, box, half)
        dvx = vxi - vel[j, 0]
        dvy = vyi - vel[j, 1]
        b = dx * dvx + dy * dvy
        v2 = dvx * dvx + dvy * dvy
        r2s = dx * dx + dy * dy - sig2
        disc = b * b - v2 * r2s
        # branch-free: the root is computed for every pair and kept only where it exists
        # (approaching, b < 0, and touching, disc >= 0) and beats the best so far
        tc = max(r2s / (math.sqrt(max(disc, 0.0)) - b), 0.0)
        take = (b < 0.0) & (disc >= 0.0) & (tc < best)
        best = tc if take else best
        partner = j if take else partner
    col_pcount[i] = count[partner]  # count[-1] when none: read and never used
    col_partner[i] = partner
    tw = _skin_exit(i, pos, vel, anc, s2)
    coll = (partner >= 0) & (best <= tw)
    ev_time[i] = t + (best if coll else tw)
    ev_kind[i] = 0 if coll else 1


@njit(**_JIT)
def _predict_all(t, pos, vel, tl, anc, nl, nn, count, col_partner, col_pcount, ev_time, ev_kind, box, sig2, s2):
    """Every disc's next event (all at time t)."""
    for p in range(pos.shape[0]):
        _predict(p, t, pos, vel, tl, anc, nl, nn, count, col_partner, col_pcount, ev_time, ev_kind, box, sig2, s2)


@njit(inline="always")
def _anchor_cell(x, y, Ma, aell):
    gx = min(max(int(math.floor(x / aell)), 0), Ma - 1)
    gy = min(max(int(math.floor(y / aell)), 0), Ma - 1)
    return gx, gy


@njit(inline="always")
def _list_neighbours(i, anc, nl, nn, anxt, Ma, aell, box, rl2, both):
    """Append to i's list every other disc whose anchor lies within rl of i's (and, ``both``, i
    to theirs); returns False where a list would exceed its room (nl has room + 1 columns, the
    last a spill slot: the caller then rebuilds every list with more room).

    By stores that are always made and kept by advancing the count (the slots past a count are
    free): the distance test is a coin toss that a branch would lose."""
    half = 0.5 * box
    x = anc[i, 0]
    y = anc[i, 1]
    cgx, cgy = _anchor_cell(x, y, Ma, aell)
    r = 1 if Ma >= 3 else 0
    room = nl.shape[1] - 1
    N = anc.shape[0]
    n = nn[i]
    fits = True
    for ox in range(-r, r + 1):
        gx = cgx + ox
        gx = gx + Ma if gx < 0 else (gx - Ma if gx >= Ma else gx)
        for oy in range(-r, r + 1):
            gy = cgy + oy
            gy = gy + Ma if gy < 0 else (gy - Ma if gy >= Ma else gy)
            j = anxt[N + gx * Ma + gy]
            while j >= 0:
                dx = _nearest_image(x - anc[j, 0], box, half)
                dy = _nearest_image(y - anc[j, 1], box, half)
                take = (dx * dx + dy * dy < rl2) & (j != i)
                nl[i, min(n, room)] = j
                n += 1 if take else 0
                j = anxt[j]
    # ``both``: i joins the lists of the discs it took, after the search (which so reads only the
    # anchors' coordinates, not the lists of the ~3x more anchors it rejects); a count, not a
    # branch (see the cells above)
    for k in range(min(n, room) if both else 0):
        j = nl[i, k]
        mj = nn[j]
        nl[j, min(mj, room)] = i
        nn[j] = mj + 1
        fits &= mj + 1 <= room
    nn[i] = n
    return fits & (n <= room)


@njit(inline="always")
def _rebuild(i, pos, anc, nl, nn, anxt, aprv, Ma, aell, box, rl2):
    """Disc i (moved to the rim of its skin) takes its present position, brought into the box, as
    its anchor; it leaves its old neighbours' lists and joins its new neighbours'. Returns False
    where a list overflowed (``_list_neighbours``)."""
    x = pos[i, 0]
    y = pos[i, 1]
    x = x - box if x >= box else (x + box if x < 0.0 else x)
    y = y - box if y >= box else (y + box if y < 0.0 else y)
    pos[i, 0] = x
    pos[i, 1] = y
    width = nl.shape[1]
    for k in range(nn[i]):
        # i leaves j's list: the last entry takes its slot, by selects over the whole row (the
        # slots past the count are free: a loop of constant length, vectorised, no exit to guess)
        j = nl[i, k]
        last = nn[j] - 1
        lj = nl[j, last]
        for u in range(width):
            nl[j, u] = lj if nl[j, u] == i else nl[j, u]
        nn[j] = last
    nn[i] = 0
    anc[i, 0] = x
    anc[i, 1] = y
    gx, gy = _anchor_cell(x, y, Ma, aell)
    # i becomes the first disc of its (maybe unchanged) cell: no branch (see the cells above)
    _cell_remove(anxt, aprv, i)
    _cell_insert(anxt, aprv, anc.shape[0] + gx * Ma + gy, i)
    return _list_neighbours(i, anc, nl, nn, anxt, Ma, aell, box, rl2, True)


@njit(**_JIT)
def _build_lists(pos, anc, nl, nn, anxt, aprv, Ma, aell, box, rl2):
    """Every disc anchored at its position (all at one time, in the box), the anchor grid and the
    lists built; returns False where a list would exceed its room."""
    N = pos.shape[0]
    anxt[N:] = -1
    fits = True
    for p in range(N):
        anc[p, 0] = pos[p, 0]
        anc[p, 1] = pos[p, 1]
        gx, gy = _anchor_cell(pos[p, 0], pos[p, 1], Ma, aell)
        _cell_insert(anxt, aprv, N + gx * Ma + gy, p)
    for p in range(N):
        nn[p] = 0
        fits &= _list_neighbours(p, anc, nl, nn, anxt, Ma, aell, box, rl2, False)
    return fits


@njit(inline="always")
def _move(i, t, pos, vel, tl):
    dt = t - tl[i]
    pos[i, 0] += vel[i, 0] * dt
    pos[i, 1] += vel[i, 1] * dt
    tl[i] = t


@njit(inline="always")
def _move_into_box(i, t, pos, vel, tl, box):
    """Disc i moved to t and wrapped into [0, box) (the floor can round x / box up to 1: x >= box
    is folded back once more)."""
    _move(i, t, pos, vel, tl)
    for d in range(2):
        x = pos[i, d] - box * math.floor(pos[i, d] / box)
        if x >= box:
            x -= box
        pos[i, d] = x


@njit(**_JIT)
def _relist_all(t, pos, vel, tl, anc, nl, nn, anxt, aprv, Ma, aell, box, rl2):
    """Every disc moved to t and into the box and anchored there, the lists built, their room
    doubled until they fit; returns the lists (nl itself where it had room)."""
    N = pos.shape[0]
    for p in range(N):
        _move_into_box(p, t, pos, vel, tl, box)
    room = nl.shape[1] - 1
    while not _build_lists(pos, anc, nl, nn, anxt, aprv, Ma, aell, box, rl2):
        room *= 2
        nl = np.empty((N, room + 1), nl.dtype)
    return nl


# ------------------------------------------------------------------------------ the rule


@njit(inline="always")
def _collide(i, j, nx, ny, vel, w, r_n, rtm, mu, q, a, m):
    """``roughgas.collision.collide`` for discs i (1) and j (2), normal n from i to j, in place."""
    tx = -ny
    ty = nx
    gx = vel[i, 0] - vel[j, 0]
    gy = vel[i, 1] - vel[j, 1]
    gn = gx * nx + gy * ny
    gct = (gx * tx + gy * ty) + a * (w[i] + w[j])
    rt = rtm
    if math.isfinite(mu):
        k = (1.0 + r_n) * (1.0 + 1.0 / q)
        agct = abs(gct)
        if agct > 0.0:
            rc = -1.0 + mu * k * (abs(gn) / agct)
        elif mu > 0.0:
            rc = math.inf
        else:
            rc = -1.0
        rt = rc if rc < rt else rt
    jn = -0.5 * m * (1.0 + r_n) * gn
    jt = -m * (q * (1.0 + rt) / (2.0 * (1.0 + q))) * gct
    ix = jn * nx + jt * tx
    iy = jn * ny + jt * ty
    vel[i, 0] += ix / m
    vel[i, 1] += iy / m
    vel[j, 0] -= ix / m
    vel[j, 1] -= iy / m
    dw = jt / (q * m * a)
    w[i] += dw
    w[j] += dw


@njit(inline="always")
def _collision(i, j, t, pos, vel, w, tl, tlast, count, counts, stats, log, n_log, box, sigma, r_n, rtm, mu, tc, q, a, m):
    """Discs i and j (predicted to touch at t) collide: the rule with the TC guard, counters, and
    log row min(n_log, len(log) - 1) (the last row a scratch row that takes the unlogged ones).

    Straight-line code (counters and the largest overlap by selects, the log always written): an
    array argument of an inlined helper whose last use sits on one branch makes numba keep
    reference counts (atomic increments and calls) on every collision."""
    _move(i, t, pos, vel, tl)
    _move(j, t, pos, vel, tl)
    half = 0.5 * box
    dx = pos[j, 0] - pos[i, 0]
    dy = pos[j, 1] - pos[i, 1]
    dx = _nearest_image(dx, box, half)
    dy = _nearest_image(dy, box, half)
    dist = math.sqrt(dx * dx + dy * dy)
    overlap = 1.0 - dist / sigma
    stats[0] = overlap if overlap > stats[0] else stats[0]
    counts[_C_CORR] += 1 if overlap > OVERLAP_TOL else 0
    nx = dx / dist
    ny = dy / dist
    guard = (r_n < 1.0) & ((t - tlast[i] < tc) | (t - tlast[j] < tc))
    rn_eff = 1.0 if guard else r_n
    counts[_C_GUARD] += 1 if guard else 0
    k = min(n_log, log.shape[0] - 1)
    log[k, 0] = i
    log[k, 1] = j
    log[k, 2] = nx
    log[k, 3] = ny
    log[k, 4] = vel[i, 0]
    log[k, 5] = vel[i, 1]
    log[k, 6] = vel[j, 0]
    log[k, 7] = vel[j, 1]
    log[k, 8] = w[i]
    log[k, 9] = w[j]
    _collide(i, j, nx, ny, vel, w, rn_eff, rtm, mu, q, a, m)
    log[k, 10] = vel[i, 0]
    log[k, 11] = vel[i, 1]
    log[k, 12] = vel[j, 0]
    log[k, 13] = vel[j, 1]
    log[k, 14] = w[i]
    log[k, 15] = w[j]
    log[k, 16] = rn_eff
    log[k, 17] = t
    log[k, 18] = overlap
    tlast[i] = t
    tlast[j] = t
    count[i] += 1
    count[j] += 1
    counts[_C_COLL] += 1


# ------------------------------------------------------------------------------ samples


@njit(**_JIT)
def _sample(t, pos, vel, w, tl, box, lc, m, inertia, cnt, us, cell_of, out_tr, out_rot, out_loc, k):
    """T_tr = m <|v - V|^2>/2, T_rot = I <w^2>, and T_tr relative to the mean flow of an lc x lc
    grid, m sum |v - u_cell|^2 / (2 (N - occupied cells)) (``roughgas.integrator.observables``).
    cell_of (N,) int32 scratch: each disc's grid cell, found once for both passes."""
    N = vel.shape[0]
    sx = 0.0
    sy = 0.0
    s2 = 0.0
    sr = 0.0
    for c in range(lc * lc):
        cnt[c] = 0.0
        us[c, 0] = 0.0
        us[c, 1] = 0.0
    side = box / lc
    for p in range(N):
        vx = vel[p, 0]
        vy = vel[p, 1]
        sx += vx
        sy += vy
        s2 += vx * vx + vy * vy
        sr += w[p] * w[p]
        dt = t - tl[p]
        x = pos[p, 0] + vx * dt
        y = pos[p, 1] + vy * dt
        x -= box * math.floor(x / box)
        y -= box * math.floor(y / box)
        gx = min(max(int(math.floor(x / side)), 0), lc - 1)
        gy = min(max(int(math.floor(y / side)), 0), lc - 1)
        c = gx * lc + gy
        cell_of[p] = c
        cnt[c] += 1.0
        us[c, 0] += vx
        us[c, 1] += vy
    out_tr[k] = 0.5 * m * (s2 / N - (sx / N) ** 2 - (sy / N) ** 2)
    out_rot[k] = inertia * sr / N
    occupied = 0
    for c in range(lc * lc):
        if cnt[c] > 0.0:
            occupied += 1
            us[c, 0] /= cnt[c]
            us[c, 1] /= cnt[c]
    sl = 0.0
    for p in range(N):
        c = cell_of[p]
        rx = vel[p, 0] - us[c, 0]
        ry = vel[p, 1] - us[c, 1]
        sl += rx * rx + ry * ry
    out_loc[k] = 0.5 * m * sl / max(N - occupied, 1)


# ------------------------------------------------------------------------------ the event loop


@njit(**_JIT)
def _anchor_cells(box, rl):
    """Cells per side of the anchor grid: cells of side >= rl (lists' range), searched 3 x 3 (1
    cell where fewer than 3 fit)."""
    Ma = max(int(math.floor(box / rl)), 1)
    return Ma if Ma >= 3 else 1


@njit(**_JIT)
def _buckets(N):
    """Buckets of the event calendar: a power of two, ~1 per disc (at least 16)."""
    return 1 << max(int(math.ceil(math.log2(N))), 4)


def _index_type(N: int, box: float, sigma: float, skin: float):
    """The integer type of the lists, the anchor grid's and the calendar's links: int16 where
    their slots (discs + cells + sentinels) fit, which halves those arrays (at N = 11025 the
    kernel's data then ~1.7 MB instead of ~2.3, against a core's 1.25 MB of L2 on the benchmark
    host; 1.06-1.14x faster than int32, benchmarks/ed/README.md), else int32."""
    rl = sigma + 2.0 * skin + 1e-9 * sigma
    slots = N + max(_anchor_cells(float(box), rl) ** 2 + 1, _buckets(N) + 2)
    return np.int16 if slots <= np.iinfo(np.int16).max else np.int32



@njit(**_JIT)
def _advance(pos_io, vel_io, w, age, inv, targets, box, sigma, skin, cap, m, q, r_n, rtm, mu, tc, xi0, kick_rate, kick_mode, kick_dt,
             base, counter, next_kick, lc, counts, stats, out_tr, out_rot, out_loc, out_coll, log, prof,
             zk, zw, zf, zr, idx):
    """Advance one system through the target times ``targets`` (increasing, from t = 0 of the call).

    In place: pos (N, 2) in [0, L) at t = 0 -> at targets[-1]; vel, w; age (N,) time since each
    disc's last collision (TC model; updated). skin: the skin radius s [length]; cap: a neighbour
    list's first room (``LIST_ROOM``). counts
    (int64, COUNT_NAMES) and stats[0] (largest overlap / sigma) accumulate; prof (int64 (len(PROFILE_NAMES), 2), or (0, 2): off) accumulates
    cycles and events per event type. idx: an empty array of the integer type of the lists, the
    anchor grid and the calendar (``_index_type``). Returns (counter, time from targets[-1] to the next kick).
    """
    N = pos_io.shape[0]
    sig2 = sigma * sigma
    s2 = skin * skin
    # lists of the anchors within rl; the margin covers the round-off of a disc's distance from
    # its anchor at its skin's rim (~1e-16 sigma), so that pairs outside stay > sigma apart
    rl = sigma + 2.0 * skin + 1e-9 * sigma
    rl2 = rl * rl
    Ma = _anchor_cells(box, rl)
    aell = box / Ma
    a = 0.5 * sigma
    inertia = q * m * a * a
    # each disc's x, y, v_x, v_y and own time in one 40-byte row (a prediction reads them for
    # each disc of a list)
    rows = np.empty((N, 5))
    for p in range(N):
        rows[p, 0] = pos_io[p, 0]
        rows[p, 1] = pos_io[p, 1]
        rows[p, 2] = vel_io[p, 0]
        rows[p, 3] = vel_io[p, 1]
        rows[p, 4] = 0.0
    pos = rows[:, 0:2]
    vel = rows[:, 2:4]
    tl = rows[:, 4]
    tlast = np.empty(N)
    for p in range(N):
        tlast[p] = -age[p]
    anc = np.empty((N, 2))
    ity = idx.dtype
    anxt = np.empty(N + Ma * Ma + 1, ity)  # the anchor grid's linked lists (see the cells)
    aprv = np.empty(N + Ma * Ma + 1, ity)
    nn = np.zeros(N, ity)
    nl = _relist_all(0.0, pos, vel, tl, anc, np.empty((N, cap + 1), ity), nn, anxt, aprv, Ma, aell, box, rl2)
    count = np.zeros(N, np.int32)
    ev_time = np.empty(N)
    ev_kind = np.empty(N, np.int8)
    col_partner = np.full(N, -1, ity)
    col_pcount = np.zeros(N, np.int32)
    nb = _buckets(N)
    cnx = np.empty(N + nb + 2, ity)
    cpv = np.empty(N + nb + 2, ity)
    cal = np.zeros(2, np.int64)
    cnt = np.empty(lc * lc)
    us = np.empty((lc * lc, 2))
    cell_of = np.empty(N, np.int32)
    zbuf = np.empty((N, 2))
    _predict_all(0.0, pos, vel, tl, anc, nl, nn, count, col_partner, col_pcount, ev_time, ev_kind, box, sig2, s2)
    counts[_C_PRED] += N
    # bucket width: a lap of nb buckets spans twice the mean time to the discs' next events (~1
    # pending event per bucket near the present, most events within the lap)
    horizon = 0.0
    nf = 0
    for p in range(N):
        finite = math.isfinite(ev_time[p])
        horizon += ev_time[p] if finite else 0.0
        nf += 1 if finite else 0
    horizon = horizon / nf if horizon > 0.0 else 1.0
    inv_w = nb / (2.0 * horizon)
    _cal_build(cnx, cpv, cal, inv_w, ev_time, 0.0)
    kicks_on = xi0 > 0.0 and (kick_rate > 0.0 or kick_mode == 1)
    if not kicks_on:
        next_kick = math.inf
    n_log = 0
    cap_log = log.shape[0] - 1  # the last row: scratch (``_collision``)
    on = prof.shape[0] > 0
    c0 = np.int64(0)
    c1 = np.int64(0)
    ptype = 0
    t = 0.0
    for k in range(targets.shape[0]):
        t_target = targets[k]
        while True:
            if on:
                c0 = _cycles()
            i, te, found = _cal_first(cnx, cal, ev_time, N, nb)
            while not found:
                if _cal_new_lap(cnx, cpv, cal, inv_w, ev_time):
                    i, te, found = _cal_first(cnx, cal, ev_time, N, nb)
                else:
                    i, te, found = 0, math.inf, True  # no event before t = inf
            p1 = -1
            p2 = -1
            if next_kick <= te and next_kick < t_target:
                t = next_kick
                if kick_mode == 0:
                    z1 = _word(base, counter)
                    counter += np.uint64(1)
                    ki = np.int64(((z1 >> np.uint64(32)) * np.uint64(N)) >> np.uint64(32))
                    kj = np.int64(((z1 & np.uint64(0xFFFFFFFF)) * np.uint64(N - 1)) >> np.uint64(32))
                    if kj >= ki:
                        kj += 1
                    ki = np.int64(inv[ki])  # the discs' labels -> the call's cell-sorted order
                    kj = np.int64(inv[kj])
                    zx, zy, counter = _normal_pair(base, counter, zk, zw, zf, zr)
                    s = xi0 * math.sqrt(0.5 * (N - 1) / kick_rate)
                    _move(ki, t, pos, vel, tl)
                    _move(kj, t, pos, vel, tl)
                    vel[ki, 0] += s * zx
                    vel[ki, 1] += s * zy
                    vel[kj, 0] -= s * zx
                    vel[kj, 1] -= s * zy
                    count[ki] += 1
                    count[kj] += 1
                    p1 = ki
                    p2 = kj
                    u = _uniform(_word(base, counter))
                    counter += np.uint64(1)
                    next_kick = t - math.log(u) / kick_rate
                    counts[_C_KICK] += 1
                    ptype = _P_KICK
                    # the next kick's pair is known now (the stream's next word): fetch its discs'
                    # rows, lists and calendar links while the events before it run
                    z2 = _word(base, counter)
                    qi = np.int64(((z2 >> np.uint64(32)) * np.uint64(N)) >> np.uint64(32))
                    qj = np.int64(((z2 & np.uint64(0xFFFFFFFF)) * np.uint64(N - 1)) >> np.uint64(32))
                    qj = qj + 1 if qj >= qi else qj
                    for dq in (np.int64(inv[qi]), np.int64(inv[qj])):
                        _prefetch(rows, dq, 0)
                        _prefetch(rows, dq, 4)
                        _prefetch(nl, dq, 0)
                        _prefetch(nn, dq, 0)
                        _prefetch(cpv, dq, 0)
                        _prefetch(count, dq, 0)
                        _prefetch(anc, dq, 0)
                else:
                    amp = xi0 * math.sqrt(kick_dt)
                    mx = 0.0
                    my = 0.0
                    for lab in range(N):
                        p = inv[lab]
                        _move(p, t, pos, vel, tl)
                        zx, zy, counter = _normal_pair(base, counter, zk, zw, zf, zr)
                        zbuf[p, 0] = zx
                        zbuf[p, 1] = zy
                        mx += zx
                        my += zy
                    mx /= N
                    my /= N
                    for p in range(N):
                        vel[p, 0] += amp * (zbuf[p, 0] - mx)
                        vel[p, 1] += amp * (zbuf[p, 1] - my)
                        count[p] += 1
                    _predict_all(t, pos, vel, tl, anc, nl, nn, count, col_partner, col_pcount, ev_time, ev_kind, box, sig2, s2)
                    _cal_build(cnx, cpv, cal, inv_w, ev_time, t)
                    counts[_C_PRED] += N
                    counts[_C_REBUILD] += 1
                    counts[_C_KICK] += N
                    next_kick = t + kick_dt
                    ptype = _P_KICK
            elif te >= t_target:
                break
            elif ev_kind[i] == 0:
                t = te
                j = col_partner[i]
                if count[j] != col_pcount[i]:
                    counts[_C_STALE] += 1
                    _move(i, t, pos, vel, tl)
                    p1 = i
                    ptype = _P_STALE
                else:
                    _collision(i, j, t, pos, vel, w, tl, tlast, count, counts, stats, log, n_log, box, sigma, r_n, rtm,
                               mu, tc, q, a, m)
                    if n_log < cap_log:
                        n_log += 1
                    p1 = i
                    p2 = j
                    ptype = _P_COLL
            else:
                t = te
                _move(i, t, pos, vel, tl)
                counts[_C_LIST] += 1
                ptype = _P_LIST
                if _rebuild(i, pos, anc, nl, nn, anxt, aprv, Ma, aell, box, rl2):
                    p1 = i
                else:
                    # a list would overflow (not seen at the default room): every disc re-anchored,
                    # every list anew with twice the room (a room the lists just outgrew would
                    # fit the fresh anchors and overflow again)
                    nl = _relist_all(t, pos, vel, tl, anc, np.empty((N, 2 * (nl.shape[1] - 1) + 1), ity), nn, anxt,
                                     aprv, Ma, aell, box, rl2)
                    _predict_all(t, pos, vel, tl, anc, nl, nn, count, col_partner, col_pcount, ev_time, ev_kind, box,
                                 sig2, s2)
                    _cal_build(cnx, cpv, cal, inv_w, ev_time, t)
                    counts[_C_PRED] += N
                    counts[_C_REBUILD] += 1
            # the discs whose trajectories (or lists) changed predict their next events
            for r in range(2):
                d = p1 if r == 0 else p2
                if d >= 0:
                    _predict(d, t, pos, vel, tl, anc, nl, nn, count, col_partner, col_pcount, ev_time, ev_kind, box, sig2, s2)
                    if on:
                        c1 = _cycles()
                    _cal_update(cnx, cpv, cal, inv_w, ev_time, N, nb, d)
                    counts[_C_PRED] += 1
                    if on:
                        prof[_P_CAL, 0] += _cycles() - c1
                        prof[_P_CAL, 1] += 1
            if on:
                prof[ptype, 0] += _cycles() - c0
                prof[ptype, 1] += 1
        if on:
            c0 = _cycles()
        t = t_target
        _sample(t, pos, vel, w, tl, box, lc, m, inertia, cnt, us, cell_of, out_tr, out_rot, out_loc, k)
        if on:
            prof[_P_SAMPLE, 0] += _cycles() - c0
            prof[_P_SAMPLE, 1] += 1
        out_coll[k] = counts[_C_COLL]
    # end of the call: every disc at t, inside the box
    for p in range(N):
        _move_into_box(p, t, pos, vel, tl, box)
        age[p] = t - tlast[p]
        pos_io[p, 0] = pos[p, 0]
        pos_io[p, 1] = pos[p, 1]
        vel_io[p, 0] = vel[p, 0]
        vel_io[p, 1] = vel[p, 1]
    return counter, next_kick - t



@njit(**_JIT)
def observe(pos, vel, w, box, lc, m, inertia):
    """(T_tr, T_rot, T_tr_local) of discs at ``pos`` (one common time), as the event loop samples them."""
    N = pos.shape[0]
    tl = np.zeros(N)
    out = np.empty(3)
    _sample(0.0, pos, vel, w, tl, box, lc, m, inertia, np.empty(lc * lc), np.empty((lc * lc, 2)), np.empty(N, np.int32),
            out[0:1], out[1:2],
            out[2:3], 0)
    return out[0], out[1], out[2]


@njit(**_JIT)
def min_distance(pos, box):
    """Smallest minimum-image distance between two of the discs at ``pos`` (cell search, O(N))."""
    N = pos.shape[0]
    M = max(int(math.floor(box / 1.0)), 1)
    M = min(M, max(int(math.sqrt(N)), 1))
    if M < 3:
        M = 1
    ell = box / M
    head = np.full(M * M, -1, np.int64)
    nxt = np.empty(N, np.int64)
    cx = np.empty(N, np.int32)
    cy = np.empty(N, np.int32)
    for p in range(N):
        gx = min(max(int(math.floor(pos[p, 0] / ell)), 0), M - 1)
        gy = min(max(int(math.floor(pos[p, 1] / ell)), 0), M - 1)
        cx[p] = gx
        cy[p] = gy
        nxt[p] = head[gx * M + gy]
        head[gx * M + gy] = p
    best = math.inf
    half = 0.5 * box
    rng = 1 if M >= 3 else 0
    for i in range(N):
        for ox in range(-rng, rng + 1):
            for oy in range(-rng, rng + 1):
                gx = (cx[i] + ox) % M
                gy = (cy[i] + oy) % M
                j = head[gx * M + gy]
                while j >= 0:
                    if j > i:
                        dx = pos[i, 0] - pos[j, 0]
                        dy = pos[i, 1] - pos[j, 1]
                        dx = _nearest_image(dx, box, half)
                        dy = _nearest_image(dy, box, half)
                        d = math.sqrt(dx * dx + dy * dy)
                        if d < best:
                            best = d
                    j = nxt[j]
    return best


#: skin radius in mean spacings n^(-1/2): the cost of list rebuilds (a disc re-anchors about once
#: per collision at phi = 0.34) against the discs a prediction tests (~ n pi (sigma + 2 s)^2);
#: 0.4 (0.61 sigma at phi = 0.34) is the fastest of 0.15-0.9 sigma measured (benchmarks/ed/README.md)
SKIN = 0.4

#: first room of a neighbour list (discs); a list that would overflow makes every list rebuilt
#: with twice the room (counted as a full rebuild). At phi = 0.34 lists hold ~6 discs, at most ~12
#: (none overflowed in 20 time units at N = 11025); room + 1 int32 = 64 bytes (int16: 32), one cache line a
#: list: 1.04x faster than a room of 24 (benchmarks/ed/README.md)
LIST_ROOM = 15


def skin_radius(N: int, box: float, sigma: float) -> float:
    """Skin radius s [length]: SKIN mean spacings, at most (L/2 - sigma)/4 so that a listed pair's
    separation (< sigma + 4 s while both stay in their skins) has one nearest image."""
    s = SKIN * box / math.sqrt(N)
    return min(s, 0.999 * (0.5 * box - sigma) / 4.0)


def cell_size(N: int, box: float, sigma: float) -> float:
    """Side of the cells the discs are sorted by for memory locality [length]: max(sigma, CELL_SIDE / sqrt(n))."""
    side = max(sigma, CELL_SIDE * box / math.sqrt(N))
    return box / max(int(math.floor(box / side)), 1)


def compiled_signatures() -> int:
    """How many type signatures of the event loop this process has compiled or loaded from the cache."""
    return len(_advance.signatures)


def advance(pos, vel, w, age, targets, *, box, sigma, mass, q, r_n, rtm, mu, tc, xi0, kick_rate, kick_mode=0,
            kick_dt=0.0, base, counter, next_kick, local_cells, counts, stats, log=None, skin=None, profile=None,
            index_type=None):
    """Advance one system through ``targets`` [time, from 0 at the call's start] (NumPy, in place).

    Args: pos (N, 2) in [0, box), vel (N, 2), w (N,), age (N,) [float64, C-contiguous, updated in
    place]; box L, sigma, mass, q (I = q m (sigma/2)^2); the rule r_n, rtm (r_t^m), mu; tc: the TC
    model's time [time]; xi0 [velocity/sqrt(time)] (0: no driving); kick_rate Lambda [pair kicks
    per time] (kick_mode 0) or kick_dt (kick_mode 1: every disc every kick_dt); base, counter:
    the random stream; next_kick: time from t = 0 to the first kick; local_cells: grid of the
    local temperature; counts (int64, ``COUNT_NAMES``) and stats (float64, [max overlap / sigma])
    accumulate; log: optional (cap, LOG_COLUMNS) array filled with the first cap collisions;
    skin: the skin radius [length] (default ``skin_radius``); profile: optional int64
    (len(PROFILE_NAMES), 2) array accumulating [cycles, events] per event type (the kernel reads
    the time-stamp counter around each event only when it is given); index_type: the integer type
    of the lists' and links' entries (default ``_index_type``: int16 where they fit; the same
    trajectory with either).

    Returns (samples, counter, next_kick) with samples a dict of (K,) arrays T_tr, T_rot,
    T_tr_local [energy] and collisions (cumulative ``counts[0]``) at the targets.
    """
    N = pos.shape[0]
    K = len(targets)
    out = {"T_tr": np.empty(K), "T_rot": np.empty(K), "T_tr_local": np.empty(K), "collisions": np.empty(K, np.int64)}
    # the kernel's log has one more row, a scratch row that takes the collisions not logged
    cap = 0 if log is None else len(log)
    klog = np.zeros((cap + 1, LOG_COLUMNS))
    if profile is None:
        profile = np.zeros((0, 2), np.int64)
    s = skin_radius(N, box, sigma) if skin is None else float(skin)
    if not 0.0 < s <= 0.999 * (0.5 * box - sigma) / 4.0:
        raise ValueError(f"box = {box:g} too small for discs of diameter {sigma:g} (skin radius {s:g})")
    # The call works on the discs sorted by cell (row-major), so that neighbours are mostly
    # neighbours in memory. Kicks pick discs by label (inv: label -> sorted index), so the
    # trajectory does not depend on the order; the collision log reports labels.
    ell = cell_size(N, box, sigma)
    M = max(int(round(box / ell)), 1)
    g = np.clip(np.floor(pos / ell).astype(np.int64), 0, M - 1)
    order = np.argsort(g[:, 0] * M + g[:, 1], kind="stable")
    inv = np.empty(N, np.int32)
    inv[order] = np.arange(N, dtype=np.int32)
    ps, vs, ws, ags = (np.ascontiguousarray(x[order]) for x in (pos, vel, w, age))
    n0 = int(counts[0])
    counter, nk = _advance(ps, vs, ws, ags, inv, np.ascontiguousarray(targets, np.float64), float(box), float(sigma),
                           s, LIST_ROOM,
                           float(mass), float(q), float(r_n), float(rtm), float(mu), float(tc), float(xi0),
                           float(kick_rate), int(kick_mode), float(kick_dt), np.uint64(base), np.uint64(counter),
                           float(next_kick), int(local_cells), counts, stats, out["T_tr"], out["T_rot"],
                           out["T_tr_local"], out["collisions"], klog, profile, _ZIG_K, _ZIG_W, _ZIG_F, _ZIG_R,
                           np.empty(0, _index_type(N, box, sigma, s) if index_type is None else index_type))
    pos[order], vel[order], w[order], age[order] = ps, vs, ws, ags
    n_log = min(int(counts[0]) - n0, cap)
    if n_log > 0:
        log[:n_log] = klog[:n_log]
        log[:n_log, 0:2] = order[klog[:n_log, 0:2].astype(np.int64)]
    return out, int(counter), float(nk)
