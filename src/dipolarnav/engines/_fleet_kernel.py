r"""The fleet's hot path, compiled: every vehicle's field and law, RK4 of all vehicles, checks.

The plain NumPy definitions in :mod:`dipolarnav.engines._fleet_reference` are the readable
reference; the tests hold this kernel against them. The single-vehicle kernel's pieces are
reused where they apply (the laws through their compile-time tag, the powers and roots of
the field, its log form), so a fleet flies exactly the single vehicle's law.

Lane blocks
-----------
A stage (and the observation) takes the vehicles 64 at a time, in the layout of the block
batch engine (:mod:`dipolarnav.engines._block`: one row of 64 doubles per quantity, rows at constant
offsets of one flat buffer, :func:`lane_blocks`, one per thread's chunk):

1. each vehicle's neighbour terms, one vehicle at a time (:func:`_vehicle_terms`: its list's
   offsets gathered into rows, every entry's term in a vectorised loop, the product and sums
   in list order);
2. for ``k`` = 1, 2, 4, 8, the rest of the field (dipole, obstacles, boundary, the direct
   form) and the speed law over the block, vectorised, by the operations of
   :func:`field_gradient` (the same bits; a lane in contact, out of the normal range or in
   the log form is taken by :func:`field_gradient` itself);
3. for the paper's law and the settling bank, the law over the block with the vector atan2,
   sin and cos (:mod:`dipolarnav.laws._vector`; within 2 ulps of the C library's, so states
   differ from the per-vehicle law at round-off); other laws one vehicle at a time.

A lane's results do not depend on the block or the thread it is computed in (tested).

Neighbours
----------
When the lists are built the vehicles are put in a uniform grid of cubic cells whose side
is the sensing radius :math:`d_s` and twice the largest skin, and each vehicle's neighbour
list is read off the cells around its own: every vehicle within :math:`d_s + skin_i +
skin_j`, where a vehicle's skin is the distance it would cover in a few steps at its last
step's pace. Where the fleet's box of cells is small (at most :data:`DENSE_CELLS` cells a
bucket of the hash table) and no vehicle is fast, the grid is dense over that box, its
vehicles' positions and skins copied in cell order, a column's cells one range, and each
candidate kept without a branch (:func:`_dense_scan`); otherwise the cells are hashed into
a table of a power of two buckets (no size of workspace is too large for it), and an item
of a bucket is taken only if its own cell is the cell asked for, so a bucket that two cells
share is never counted twice. Both give the same lists, in index order.
The four RK4 stages, the observation and the contact checks use the lists; a step in which
a vehicle moved further than its skin is taken again with longer lists. A step costs
:math:`O(N \times \text{neighbours})`. The observation takes each vehicle's closest
neighbour from the offsets its vehicle terms just left in the lane block (the same state),
and the contact check of a step's first sub-step passes over a vehicle whose closest
neighbour (the observation's) is further than its own and the largest move, and :math:`d_s`
further than both radii and moves: no entry of its list could be reached.

Layout
------
``P`` (N, ``N_PARAMS``)
    Each vehicle's packed constants, as :func:`dipolarnav.engines._kernel.pack` makes them (goal,
    normal, ``R - r_i``, ``k``, ``eps``, its gains, the law's slots).
``obstacles`` (m, 4)
    Centre and radius :math:`\rho_l` of each static obstacle (not grown: vehicle ``i``
    adds its own radius).
``fleet`` (``N_FLEET``)
    :math:`d_s^2`, ``Y``, ``X``, coordination (1 decentralized, 0 none), ``1 / d_s``, the
    hash table's mask, ``k`` where the field is taken in lane blocks (0: one vehicle at a
    time).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import prange
from numba.extending import overload

from .._jit import allocating, compiled, inlined, parallel, tag_code
from ..laws._dispatch import attitude_rates
from ..laws._layout import (
    P_APPROACH_RATE,
    P_K_L,
    P_K_U,
    P_K_Z,
    P_MAX_SPEED,
)
from ..laws._speed import speed, speed_bound
from ..laws._vector import VECTOR_LAWS, lay_gains, rates_in_lanes
from ..model._vector_math import _pow2, vsincos
from ._kernel import (
    _RESCALE,
    body_rates,
    direct_form,
    field_value,
    gradient_of,
    heading_vector,
    static_terms,
    times_factor,
)
from ._lanes import (
    F_BIG_ROOT,
    F_KK,
    LANES,
    N_F,
    N_S,
    S_FLAG,
    S_G,
    S_GE,
    dipole_lanes,
    lay_field,
    obstacle_lanes,
    point_in_lane,
)

# Fleet constants.
F_DS2 = 0
F_Y = 1
F_X = 2
F_COORDINATED = 3
F_INV_CELL = 4
F_MASK = 5
F_VECTOR_K = 6  # k if every vehicle's is one of VECTOR_K (the field in lane blocks), else 0
N_FLEET = 7

# Contact kinds.
NO_CONTACT = 0
HIT_OBSTACLE = 1
HIT_BOUNDARY = 2
HIT_VEHICLE = 3

# Per-vehicle accumulators (acc[i, ...]).
A_PATH = 0
A_MIN_CLEAR = 1
A_MIN_CLEAR_TO = 2  # obstacle index, -1 the boundary
A_MIN_SEP = 3
A_SUM_W1 = 4  # 4 slots: w1^2, w2^2, w3^2, r^2
A_SAMPLES = 8
A_PEAK_U = 9
A_BEST = 10  # closest approach to the goal so far
A_ARRIVAL = 11  # first arrival time, NaN
A_END = 12  # time it left the world, NaN
A_KIND = 13  # contact kind
A_WHAT = 14  # obstacle or vehicle index
A_STALLED = 15  # 1.0 while stalled (at the last check)
A_STEP_LIMIT = 16  # 1.0: its step was too long at the integrator's floor
A_ARRIVAL_ATTITUDE = 17  # 3 slots: its attitude at its first arrival (NaN: never)
N_ACC = 20

# Fleet accumulators (facc[...]).
G_MIN_GAP = 0
G_PAIR_I = 1
G_PAIR_J = 2
G_GAP_TIME = 3
G_REFINED = 4
G_MAX_RATIO = 5
G_DEADLOCK = 6
G_COLLISIONS = 7  # count of rows used in the collisions buffer
G_RING = 8  # checkpoints stored in the stall ring
G_TIME = 9  # simulated time of the current state
G_BUILDS = 10  # neighbour lists built
G_REDONE = 11  # (sub-)steps taken again because a vehicle outran its list's skin
G_JAM = 12  # first time every vehicle on its way was stalled at once (NaN: never)
G_JAMMED = 13  # 1.0 while they are (at the last check)
G_REBUILD = 14  # 1.0: a chunk ended with the lists due to be built again (a vehicle left)
G_JUMPS = 15  # vehicles whose step left free space inside it and touched (an RK4 stage point)
N_FACC = 16

# Per-vehicle scratch of a pass at the current state (obs[i, ...]).
O_CLEAR = 0  # static clearance
O_CLEAR_TO = 1
O_GAP = 2  # smallest gap to a vehicle within d_s
O_GAP_J = 3
O_U = 4  # u, w1, w2, w3, V at the state
O_YAW = 9
O_ROOM = 10  # its static clearance, at the start of a (sub-)step
O_MOVE = 11  # how far it moved in its last step (its next skin)
O_VROOM = 12  # half its gap to the nearest vehicle within d_s (coordinated fleets; else inf)
O_LENGTH = 13  # the length of its (sub-)step being tried
O_STOPPED = 14  # 1.0: it stopped (step_limit, diverged) and stands still in the world
N_OBS = 15

# Run end codes.
RUNNING = 0
ALL_ARRIVED = 1
TIMEOUT = 2
DEADLOCK = 3
STEP_LIMIT = 4  # (no longer returned: a vehicle at the floor stops alone, see run)
NO_VEHICLE = 5  # no vehicle flies any more (each left the world or stopped)

#: Largest fraction of its clearance (to the static world, and half the gap to the nearest
#: vehicle: both may move) a vehicle may move in one step before the step is halved.
GUARD = 0.5
#: A vehicle's neighbour list reaches this many of its last steps' moves beyond d_s (its
#: skin; with the other vehicle's, a pair is listed while within d_s + both skins), and at
#: least MIN_SKIN d_s: the lists are built again when a vehicle has gone further.
SKIN_STEPS = 6.0
MIN_SKIN = 0.1
#: The stall check: progress below this fraction of the closest approach is no progress.
STALL_PROGRESS = 0.01


def table_size(n: int) -> int:
    """Buckets of the hash grid: the power of two at least ``2 n`` (at least 64)."""
    size = 64
    while size < 2 * n:
        size *= 2
    return size


@compiled
def _hash(ix, iy, iz, mask):
    h = (ix * 73856093) ^ (iy * 19349663) ^ (iz * 83492791)
    return h & mask


@compiled
def build_grid(Q, active, inv_cell, mask, head, cursor, items, cells):
    """Bucket every active vehicle with a finite position by its cell (a stable counting
    sort: vehicles of a bucket in index order). ``head`` has ``mask + 2`` entries."""
    n = Q.shape[0]
    for b in range(mask + 2):
        head[b] = 0
    for i in range(n):
        x = Q[i, 0]
        y = Q[i, 1]
        z = Q[i, 2]
        if active[i] and math.isfinite(x) and math.isfinite(y) and math.isfinite(z):
            ix = np.int64(math.floor(x * inv_cell))
            iy = np.int64(math.floor(y * inv_cell))
            iz = np.int64(math.floor(z * inv_cell))
            cells[i, 0] = ix
            cells[i, 1] = iy
            cells[i, 2] = iz
            cells[i, 3] = 1
            head[_hash(ix, iy, iz, mask) + 1] += 1
        else:
            cells[i, 3] = 0
    for b in range(mask + 1):
        head[b + 1] += head[b]
        cursor[b] = head[b]
    for i in range(n):
        if cells[i, 3]:
            b = _hash(cells[i, 0], cells[i, 1], cells[i, 2], mask)
            items[cursor[b]] = i
            cursor[b] += 1


#: Columns of a neighbour list's entry (see :func:`_list_entry`).
N_NBR = 4


@compiled
def _list_entry(i, j, radii, fl, nbr, at, count):
    """Insert ``j`` into vehicle ``i``'s list ``nbr[at:at + count]`` (kept in index order:
    the sums over the neighbours run in the reference's order) as
    ``(j, (r_i + r_j)^2, 1 / S_ij, 0)`` (the last: whether the pair's conflict has been
    counted since the list was built)."""
    k = at + count
    while k > at and nbr[k - 1, 0] > j:
        for c in range(N_NBR):
            nbr[k, c] = nbr[k - 1, c]
        k -= 1
    nbr[k, 0] = j
    _entry_constants(i, j, radii, fl, nbr, k)


@inlined
def _entry_constants(i, j, radii, fl, nbr, k):
    """Row ``k`` of ``i``'s list, for neighbour ``j``: ``(r_i + r_j)^2``, ``1 / S_ij`` and 0
    (its conflict not counted yet); the one definition both grids' lists are written by."""
    contact = radii[i] + radii[j]
    nbr[k, 1] = contact * contact
    nbr[k, 2] = 1.0 / (fl[F_DS2] - contact * contact)
    nbr[k, 3] = 0.0


#: :func:`_list_scan`'s ``at`` for its two passes over a fast vehicle's slow neighbours: to
#: count the slots each needs, and to insert the fast vehicle into their lists.
COUNT_FAST = -1
INSERT_FAST = -2


@compiled
def _list_scan(i, S, active, skin, max_skin, cap, inv_cell, radii, fl, head, items, cells, nbr,
               at, extra, limit, nbr_start):
    """Vehicle ``i``'s neighbours: the active vehicles ``j`` with
    ``|p_i - p_j| < d_s + skin_i + skin_j``, from the grid. A vehicle whose skin is at most
    ``cap`` (slow) looks within a cell's side of it (cells of ``d_s + 2`` the largest slow
    skin: the 27 cells about its own, more within a rounding of their faces) for the slow
    ones; a fast one looks as far as its skin needs, for all. Written from ``nbr[at]``
    when ``at >= 0``, below row ``limit`` (found beyond it, counted only). For a fast ``i``,
    each slow neighbour ``j`` gets one more in ``extra[j]`` when ``at`` is
    :data:`COUNT_FAST`; when it is :data:`INSERT_FAST`, ``i`` is also put into ``j``'s list
    (from ``nbr[nbr_start[j]]``, ``extra[j]`` entries so far, kept in index order): the one
    scan of the grid for every pass. Returns how many it found."""
    if not active[i] or cells[i, 3] == 0:
        return 0
    x = S[i, 0]
    y = S[i, 1]
    z = S[i, 2]
    ds = math.sqrt(fl[F_DS2])
    mask = np.int64(fl[F_MASK])
    fast = skin[i] > cap
    # The cells within reach along each axis: a slow vehicle's slow neighbours within a
    # cell's side (d_s + 2 largest slow skin, at least their reach), a fast one's within its
    # reach, in cell units with a margin of 1e-9 of the cell's coordinates (as _dense_scan).
    # Not the cells next to its own (or the span of whole cells about it): at a face, the
    # x * inv_cell of a neighbour within reach can round into the cell after them, and the
    # pair was missed (test_the_hashed_grid_lists_pairs_whose_cells_round_apart). At most
    # one cell of margin: a vehicle far out does not scan a huge range.
    u = x * inv_cell
    v = y * inv_cell
    w = z * inv_cell
    ru = (ds + skin[i] + max_skin) * inv_cell if fast else 1.0
    ru += min(1e-9 * (ru + abs(u) + abs(v) + abs(w) + 1.0), 1.0)
    count = 0
    for qx in range(np.int64(math.floor(u - ru)), np.int64(math.floor(u + ru)) + 1):
        for qy in range(np.int64(math.floor(v - ru)), np.int64(math.floor(v + ru)) + 1):
            for qz in range(np.int64(math.floor(w - ru)), np.int64(math.floor(w + ru)) + 1):
                b = _hash(qx, qy, qz, mask)
                for t in range(head[b], head[b + 1]):
                    j = items[t]
                    if j == i or cells[j, 0] != qx or cells[j, 1] != qy or cells[j, 2] != qz:
                        continue
                    if not fast and skin[j] > cap:
                        continue  # a fast vehicle puts itself into this list
                    ex = x - S[j, 0]
                    ey = y - S[j, 1]
                    ez = z - S[j, 2]
                    reach = ds + skin[i] + skin[j]
                    if ex * ex + ey * ey + ez * ez < reach * reach:
                        if at >= 0:
                            if at + count < limit:
                                _list_entry(i, j, radii, fl, nbr, at, count)
                        elif fast and skin[j] <= cap:
                            if at == INSERT_FAST:
                                _list_entry(j, i, radii, fl, nbr, nbr_start[j], extra[j])
                            extra[j] += 1
                        count += 1
    return count


#: The parallel loops hand each thread whole chunks of vehicles, one call each: a call per
#: vehicle from a parallel loop counts references to the shared arrays atomically, and two
#: threads doing so on the same counters were 16 times slower than one thread.
CHUNKS = 16


@compiled
def _fill_chunk(c, lo, hi, S, active, skin, max_skin, cap, inv_cell, radii, fl, head, items,
                cells, buf, used, counts, extra, nbr_start):
    """The lists of vehicles ``lo ... hi - 1``, one after the other, into ``buf[c]`` (with
    ``extra[i]`` free slots after vehicle ``i``'s entries); ``nbr_start[i]`` their offsets
    in it, ``used[c]`` its rows used, or -1 if ``buf[c]`` was too short."""
    rows = buf[c]
    limit = rows.shape[0]
    none = extra[:0]
    at = 0
    for i in range(lo, hi):
        nbr_start[i] = at
        k = _list_scan(i, S, active, skin, max_skin, cap, inv_cell, radii, fl, head, items,
                       cells, rows, at, none, limit, nbr_start)
        counts[i] = k
        at += k + extra[i]
        if at > limit:
            used[c] = -1
            return
    used[c] = at


@parallel
def fill_chunks_parallel(S, active, skin, max_skin, cap, inv_cell, radii, fl, head, items,
                         cells, buf, used, counts, extra, nbr_start):
    """:func:`_fill_chunk` for every chunk, on Numba's threads."""
    n = S.shape[0]
    size = (n + CHUNKS - 1) // CHUNKS
    for c in prange(CHUNKS):
        _fill_chunk(c, min(n, c * size), min(n, (c + 1) * size), S, active, skin, max_skin, cap,
                    inv_cell, radii, fl, head, items, cells, buf, used, counts, extra,
                    nbr_start)


@parallel
def gather_chunks_parallel(buf, used, offsets, nbr, nbr_start, n):
    """The chunks' lists into ``nbr`` from ``offsets[c]`` on, ``nbr_start`` made global."""
    size = (n + CHUNKS - 1) // CHUNKS
    for c in prange(CHUNKS):
        base = offsets[c]
        for r in range(used[c]):
            for k in range(N_NBR):
                nbr[base + r, k] = buf[c, r, k]
        for i in range(min(n, c * size), min(n, (c + 1) * size)):
            nbr_start[i] += base


@allocating
def _gathered(buf, used, nbr, nbr_start, n):
    """The chunks' lists (``buf[c, :used[c]]``, each chunk's ``nbr_start`` from 0) into
    ``nbr`` one after the other, ``nbr_start`` made global (``nbr_start[n]`` the total).
    Returns ``nbr``, replaced by a longer one if it was too short."""
    offsets = np.empty(CHUNKS, dtype=np.int64)
    total = 0
    for c in range(CHUNKS):
        offsets[c] = total
        total += used[c]
    nbr_start[n] = total
    if total > nbr.shape[0]:
        nbr = np.empty((2 * total, N_NBR))
    gather_chunks_parallel(buf, used, offsets, nbr, nbr_start, n)
    return nbr


#: A vehicle whose skin is longer than this many d_s is fast: it looks for its own
#: neighbours as far as it needs and puts itself into theirs, so that it does not widen the
#: grid's cells for everyone (a vehicle hovering at its goal can move tens of units a step).
FAST_SKIN = 0.5


@allocating
def build_lists(S, active, skin, radii, fl, head, cursor, items, cells, nbr_start, nbr, par):
    """Every vehicle's neighbour list at ``S`` (CSR: ``nbr[nbr_start[i]:nbr_start[i + 1]]``,
    in index order), valid while no vehicle moves further than its ``skin`` from ``S``.
    Returns ``nbr``, grown if it was too short. The lists are built also when the fleet is
    not coordinated (the vehicles ignore each other's fields, not their contacts). From the
    dense grid where the fleet's box allows it and no vehicle is fast (:func:`_dense_lists`),
    else from the hashed grid: the same lists."""
    n = S.shape[0]
    cap = FAST_SKIN * math.sqrt(fl[F_DS2])
    max_skin = 0.0
    slow_skin = 0.0
    any_fast = False
    for i in range(n):
        if active[i]:
            max_skin = max(max_skin, skin[i])
            if skin[i] <= cap:
                slow_skin = max(slow_skin, skin[i])
            else:
                any_fast = True
    # Cells of side d_s + 2 (largest slow skin): a slow vehicle's slow neighbours are within
    # a cell's side of it (the 27 cells about its own, but at their faces).
    inv_cell = 1.0 / (math.sqrt(fl[F_DS2]) + 2.0 * slow_skin)
    if not any_fast:  # the dense grid, where the fleet's box of cells is small enough
        box = np.empty(6, dtype=np.int64)
        cells_used = _dense_box(S, active, inv_cell, DENSE_CELLS * (np.int64(fl[F_MASK]) + 1),
                                cells, box)
        if cells_used > 0:
            start = head if cells_used < head.shape[0] else np.empty(cells_used + 1, np.int64)
            rows = np.empty((n, 4))
            _dense_fill(S, skin, cells, cells_used, start, items, rows)
            return _dense_lists(S, skin, slow_skin, inv_cell, box, start, rows, items, cells,
                                radii, fl, nbr_start, nbr, cursor, par)
    build_grid(S, active, inv_cell, np.int64(fl[F_MASK]), head, cursor, items, cells)
    counts = cursor  # the grid's cursor row is free again (at least 2 n + 1 long)
    extra = counts[n:]  # n + 1 more slots: the fast vehicles each slow one gets
    for i in range(n + 1):
        extra[i] = 0
    if any_fast:
        _scan_fast(COUNT_FAST, S, active, skin, max_skin, cap, inv_cell, radii, fl, head, items,
                   cells, nbr_start, nbr, extra, n)
    if par:  # one scan: each chunk of vehicles into a buffer of its own, then gathered
        size = (n + CHUNKS - 1) // CHUNKS
        rows = max(2 * nbr_start[n] // CHUNKS, 32 * size) + 64  # the last lists', twice
        used = np.empty(CHUNKS, dtype=np.int64)
        while True:
            buf = np.empty((CHUNKS, rows, N_NBR))
            fill_chunks_parallel(S, active, skin, max_skin, cap, inv_cell, radii, fl, head,
                                 items, cells, buf, used, counts, extra, nbr_start)
            if used.min() >= 0:
                break
            rows *= 2  # a chunk's lists did not fit (rare): all again, with room
        nbr = _gathered(buf, used, nbr, nbr_start, n)
    else:  # one pass: each list written where the last one ended (half the scans)
        nbr = _fill_lists_once(S, active, skin, max_skin, cap, inv_cell, radii, fl, head,
                               items, cells, nbr_start, nbr, counts, extra)
    if any_fast:  # the fast vehicles into their slow neighbours' lists
        _scan_fast(INSERT_FAST, S, active, skin, max_skin, cap, inv_cell, radii, fl, head,
                   items, cells, nbr_start, nbr, counts, n)
    return nbr


@allocating
def _fill_lists_once(S, active, skin, max_skin, cap, inv_cell, radii, fl, head, items, cells,
                     nbr_start, nbr, counts, extra):
    """Every list in one scan per vehicle (one thread), each after the last, with
    ``extra[i]`` free slots after vehicle ``i``'s own entries (``counts[i]``) for the fast
    vehicles. Returns ``nbr``, grown (contents kept) where a list might not fit."""
    n = S.shape[0]
    total = 0
    none = extra[:0]  # once: a view made per vehicle counts references atomically
    for i in range(n):
        nbr_start[i] = total
        need = total + n + extra[i]  # a list holds at most the n - 1 others
        if need > nbr.shape[0]:
            grown = np.empty((2 * need, N_NBR))
            grown[:total] = nbr[:total]
            nbr = grown
        c = _list_scan(i, S, active, skin, max_skin, cap, inv_cell, radii, fl, head, items,
                       cells, nbr, total, none, nbr.shape[0], nbr_start)
        counts[i] = c
        total += c + extra[i]
    nbr_start[n] = total
    return nbr


@compiled
def _scan_fast(at, S, active, skin, max_skin, cap, inv_cell, radii, fl, head, items, cells,
               nbr_start, nbr, extra, n):
    """:func:`_list_scan` of every fast vehicle, ``at`` :data:`COUNT_FAST` (``extra``: the
    slots each slow vehicle needs for them) or :data:`INSERT_FAST` (``extra``: how many
    entries each slow vehicle's list holds so far)."""
    for i in range(n):
        if active[i] and skin[i] > cap:
            _list_scan(i, S, active, skin, max_skin, cap, inv_cell, radii, fl, head, items,
                       cells, nbr, at, extra, 0, nbr_start)


#: The dense grid (:func:`_dense_box`) is used while the fleet's box holds at most this many
#: cells a bucket of the hash table (8 x 2 n): its cells' counts are cleared and summed at
#: every build.
DENSE_CELLS = 8


@compiled
def _dense_box(S, active, inv_cell, limit, cells, box):
    """Each active vehicle with a finite position, its cell in ``cells[i, :3]`` (the cells
    of :func:`build_grid`) and 1 in ``cells[i, 3]`` (else 0), and the box of those cells:
    ``box`` its lowest cell and its extent in cells along x, y, z. Returns the box's cells,
    or 0 (no dense grid) if it has more than ``limit`` or no vehicle is in it, or a cell
    coordinate is beyond 2^52."""
    n = S.shape[0]
    big = 2.0**52
    lo0 = lo1 = lo2 = np.int64(0)
    hi0 = hi1 = hi2 = np.int64(0)
    seen = False
    for i in range(n):
        u = S[i, 0] * inv_cell
        v = S[i, 1] * inv_cell
        w = S[i, 2] * inv_cell
        cells[i, 3] = 0
        if not active[i] or not (math.isfinite(u) and math.isfinite(v) and math.isfinite(w)):
            if active[i] and math.isfinite(S[i, 0]) and math.isfinite(S[i, 1]) \
                    and math.isfinite(S[i, 2]):
                return 0  # finite, but its cell is not (the hashed grid's case)
            continue
        if abs(u) > big or abs(v) > big or abs(w) > big:
            return 0
        ix = np.int64(math.floor(u))
        iy = np.int64(math.floor(v))
        iz = np.int64(math.floor(w))
        cells[i, 0] = ix
        cells[i, 1] = iy
        cells[i, 2] = iz
        cells[i, 3] = 1
        if not seen:
            lo0 = hi0 = ix
            lo1 = hi1 = iy
            lo2 = hi2 = iz
            seen = True
        else:
            lo0 = min(lo0, ix)
            hi0 = max(hi0, ix)
            lo1 = min(lo1, iy)
            hi1 = max(hi1, iy)
            lo2 = min(lo2, iz)
            hi2 = max(hi2, iz)
    if not seen:
        return 0
    nx = hi0 - lo0 + 1
    ny = hi1 - lo1 + 1
    nz = hi2 - lo2 + 1
    if nx > limit or ny > limit or nz > limit or float(nx) * float(ny) * float(nz) > limit:
        return 0
    box[0] = lo0
    box[1] = lo1
    box[2] = lo2
    box[3] = nx
    box[4] = ny
    box[5] = nz
    for i in range(n):
        if cells[i, 3]:  # from here on its cell's index in the box (z the fastest)
            cells[i, 0] = ((cells[i, 0] - lo0) * ny + cells[i, 1] - lo1) * nz + cells[i, 2] - lo2
    return nx * ny * nz


@compiled
def _dense_fill(S, skin, cells, cells_used, start, items, rows):
    """The dense grid: the vehicles of :func:`_dense_box` counting-sorted by their cell, a
    column of cells (x and y fixed) contiguous, ``items`` the vehicles in that order,
    ``rows`` their ``(x, y, z, skin)`` in the same order, ``start[c]`` cell ``c``'s first
    (``cells_used + 1`` entries)."""
    n = S.shape[0]
    for c in range(cells_used + 1):
        start[c] = 0
    for i in range(n):
        if cells[i, 3]:
            start[cells[i, 0] + 1] += 1
    for c in range(cells_used):
        start[c + 1] += start[c]
    for i in range(n):
        if cells[i, 3]:
            c = cells[i, 0]
            t = start[c]
            start[c] = t + 1
            items[t] = i
            rows[t, 0] = S[i, 0]
            rows[t, 1] = S[i, 1]
            rows[t, 2] = S[i, 2]
            rows[t, 3] = skin[i]
    for c in range(cells_used, 0, -1):  # the starts again (each was moved to its end)
        start[c] = start[c - 1]
    start[0] = 0


@compiled
def _dense_scan(i, S, skin, slow_skin, inv_cell, box, start, rows, items, cells, radii, fl,
                nbr, at, limit):
    """Vehicle ``i``'s list (no vehicle fast) from the dense grid, written from ``nbr[at]``
    in index order: the same entries as :func:`_list_scan` (every vehicle within
    ``d_s + skin_i + skin_j``, the same ``(j, (r_i + r_j)^2, 1 / S_ij, 0)``). Returns how
    many, or -1 if its candidates do not fit below row ``limit``.

    The candidates are the columns' cells within ``d_s + skin_i + max skin`` (in cell units,
    with a margin of 1e-9 of the cell's coordinates, far above their rounding: no vehicle
    within reach is left out), each column's cells one range of ``rows``. Each candidate's
    ``j`` is written and the row kept by adding the test's outcome to the count, without a
    branch (a branch on the test, taken by about one candidate in five, was mispredicted
    most of the time), then the kept ones are sorted and their constants written."""
    if cells[i, 3] == 0:
        return 0
    x = S[i, 0]
    y = S[i, 1]
    z = S[i, 2]
    ds = math.sqrt(fl[F_DS2])
    rs = ds + skin[i]
    u = x * inv_cell
    v = y * inv_cell
    w = z * inv_cell
    ru = (rs + slow_skin) * inv_cell
    ru += 1e-9 * (ru + abs(u) + abs(v) + abs(w) + 1.0)
    nx = box[3]
    ny = box[4]
    nz = box[5]
    x0 = max(np.int64(math.floor(u - ru)) - box[0], 0)
    x1 = min(np.int64(math.floor(u + ru)) - box[0], nx - 1)
    y0 = max(np.int64(math.floor(v - ru)) - box[1], 0)
    y1 = min(np.int64(math.floor(v + ru)) - box[1], ny - 1)
    z0 = max(np.int64(math.floor(w - ru)) - box[2], 0)
    z1 = min(np.int64(math.floor(w + ru)) - box[2], nz - 1)
    seen = 0
    for qx in range(x0, x1 + 1):
        for qy in range(y0, y1 + 1):
            base = (qx * ny + qy) * nz
            seen += start[base + z1 + 1] - start[base + z0]
    if at + seen > limit:
        return -1
    count = 0
    for qx in range(x0, x1 + 1):
        for qy in range(y0, y1 + 1):
            base = (qx * ny + qy) * nz
            for t in range(start[base + z0], start[base + z1 + 1]):
                ex = x - rows[t, 0]
                ey = y - rows[t, 1]
                ez = z - rows[t, 2]
                reach = rs + rows[t, 3]
                j = items[t]
                nbr[at + count, 0] = j
                count += (ex * ex + ey * ey + ez * ez < reach * reach) & (j != i)
    for k in range(at + 1, at + count):  # into index order (the scan's is nearly that)
        j = nbr[k, 0]
        m = k
        while m > at and nbr[m - 1, 0] > j:
            nbr[m, 0] = nbr[m - 1, 0]
            m -= 1
        nbr[m, 0] = j
    for k in range(at, at + count):
        _entry_constants(i, np.int64(nbr[k, 0]), radii, fl, nbr, k)
    return count


@compiled
def _dense_chunk(c, lo, hi, S, skin, slow_skin, inv_cell, box, start, rows, items, cells,
                 radii, fl, buf, used, counts, nbr_start):
    """:func:`_fill_chunk` from the dense grid (:func:`_dense_scan`)."""
    out = buf[c]
    limit = out.shape[0]
    at = 0
    for i in range(lo, hi):
        nbr_start[i] = at
        k = _dense_scan(i, S, skin, slow_skin, inv_cell, box, start, rows, items, cells, radii,
                        fl, out, at, limit)
        if k < 0:
            used[c] = -1
            return
        counts[i] = k
        at += k
    used[c] = at


@parallel
def dense_chunks_parallel(S, skin, slow_skin, inv_cell, box, start, rows, items, cells, radii,
                          fl, buf, used, counts, nbr_start):
    """:func:`_dense_chunk` for every chunk, on Numba's threads."""
    n = S.shape[0]
    size = (n + CHUNKS - 1) // CHUNKS
    for c in prange(CHUNKS):
        _dense_chunk(c, min(n, c * size), min(n, (c + 1) * size), S, skin, slow_skin, inv_cell,
                     box, start, rows, items, cells, radii, fl, buf, used, counts, nbr_start)


@allocating
def _dense_lists(S, skin, slow_skin, inv_cell, box, start, rows, items, cells, radii, fl,
                 nbr_start, nbr, counts, par):
    """Every list from the dense grid (no vehicle fast), as :func:`build_lists` writes them
    from the hashed one: on threads each chunk into a buffer of its own, then gathered; on
    one, each list where the last one ended. Returns ``nbr``, grown if it was too short."""
    n = S.shape[0]
    if par:
        size = (n + CHUNKS - 1) // CHUNKS
        # the last lists', twice, and room for a vehicle's candidates (each written before
        # its test: a chunk whose next vehicle's candidates do not fit is filled again)
        rows_c = max(2 * nbr_start[n] // CHUNKS, 32 * size) + 256
        used = np.empty(CHUNKS, dtype=np.int64)
        while True:
            buf = np.empty((CHUNKS, rows_c, N_NBR))
            dense_chunks_parallel(S, skin, slow_skin, inv_cell, box, start, rows, items, cells,
                                  radii, fl, buf, used, counts, nbr_start)
            if used.min() >= 0:
                break
            rows_c *= 2  # a chunk's lists did not fit (rare): all again, with room
        return _gathered(buf, used, nbr, nbr_start, n)
    total = 0
    for i in range(n):
        nbr_start[i] = total
        need = total + n  # a vehicle's candidates are at most the n vehicles
        if need > nbr.shape[0]:
            grown = np.empty((2 * need, N_NBR))
            grown[:total] = nbr[:total]
            nbr = grown
        c = _dense_scan(i, S, skin, slow_skin, inv_cell, box, start, rows, items, cells, radii,
                        fl, nbr, total, nbr.shape[0])
        counts[i] = c
        total += c
    nbr_start[n] = total
    return nbr


#: :func:`_vehicle_terms` of an empty list: the empty product (``C = 1 * 2**0``), no ``T``,
#: and an ``x_min`` above every entry's (each is at most 1).
NO_TERMS = (1.0, 0, 0.0, 0.0, 0.0, 2.0)


# The per-lane and per-vehicle pieces of the passes (the vehicle terms, a lane's terms, the
# observation's rest, the contacts of a vehicle and what they call) are inlined (Numba's IR
# inlining) into their loops: as calls, each passed its arrays (seven words each) and results
# through memory, which cost more than the work of a short list (measured in docs/speed.md).
# The lists' scan stays a call: inlined (it and its entry and hash), it was no faster.
@inlined
def _vehicle_terms(x, y, z, Q, first, last, nbr, Z):
    r"""``(C, C_exp, T_x, T_y, T_z, x_min)``: the vehicle terms' product
    :math:`C = \prod_j \sigma(x_j)` (as ``C * 2**C_exp``), :math:`T = \nabla C / C` and the
    smallest :math:`x_j` (NaN left out) of the list entries ``first .. last - 1`` at
    ``(x, y, z)``, the others at ``Q``.

    Up to :data:`LANES` entries at a time: their offsets gathered into rows of ``Z``, each
    entry's term computed on its own (a loop LLVM vectorises: 9.8 against 7.8 ns an entry,
    measured alone), then the product and the sums in list order, the operations one loop
    would take, so the result is the same bit for bit.
    """
    C, C_exp, tx, ty, tz, lowest = NO_TERMS
    for b in range(first, last, LANES):
        m = min(LANES, last - b)
        for k in range(m):
            t = b + k
            j = np.int64(nbr[t, 0])
            Z[_EX + k] = x - Q[j, 0]
            Z[_EY + k] = y - Q[j, 1]
            Z[_EZ + k] = z - Q[j, 2]
            Z[_CONTACT2 + k] = nbr[t, 1]
            Z[_INV_S + k] = nbr[t, 2]
        for k in range(m):
            ex = Z[_EX + k]
            ey = Z[_EY + k]
            ez = Z[_EZ + k]
            inv_s = Z[_INV_S + k]
            xs = (ex * ex + ey * ey + ez * ez - Z[_CONTACT2 + k]) * inv_s
            Z[_XS + k] = xs
            # Beyond d_s (and for a NaN position) x = 1: sigma = 1 and sigma' = 0 exactly, so
            # the term multiplies C by 1 and adds zeros: no branch, and a vehicle beyond d_s
            # still changes nothing, bit for bit.
            xs = xs if xs < 1.0 else 1.0
            om = 1.0 - xs
            # sigma(x) = x (3 - 3x + x^2) = 1 - (1 - x)^3: the factored form near contact,
            # the other near the sensing sphere (both exact there). Both are computed and
            # one is chosen (a select: a branch on x was mispredicted for half the entries).
            near_contact = xs * (3.0 - 3.0 * xs + xs * xs)
            near_sphere = 1.0 - om * om * om
            sig = near_contact if xs < 0.5 else near_sphere
            f = 6.0 * om * om * inv_s / sig
            Z[_SIG + k] = sig
            Z[_FX + k] = f * ex
            Z[_FY + k] = f * ey
            Z[_FZ + k] = f * ez
        for k in range(m):
            C *= Z[_SIG + k]
            if C < 1.0 / _RESCALE:
                C, e = math.frexp(C)
                C_exp += e
            tx += Z[_FX + k]
            ty += Z[_FY + k]
            tz += Z[_FZ + k]
            xs = Z[_XS + k]
            lowest = xs if xs < lowest else lowest
    return C, C_exp, tx, ty, tz, lowest


@compiled
def field_gradient(i, x, y, z, P, obstacles, radii, Q, fl, nbr_start, nbr, Z):
    r"""``(V, dV/dx, dV/dy, dV/dz)`` of vehicle ``i`` at ``(x, y, z)``, the others at ``Q``.

    The single field of :func:`dipolarnav.engines._kernel.potential_gradient` with
    :math:`A = \gamma + f` in place of :math:`\gamma`, the vehicle terms' product
    :math:`C` in :math:`B = H G C \beta_0` and :math:`T = \nabla C / C` in
    :math:`\nabla B / B`. NaN outside free space (also in contact with a neighbour).
    ``Z``: a lane block (:func:`lane_blocks`), for :func:`_vehicle_terms`.
    """
    params = P[i]
    dx, dy, dz, gamma, xn, H, G, G_exp, b0, sx, sy, sz = static_terms(x, y, z, params,
                                                                      obstacles, radii[i])
    # The vehicle terms: C = prod b_ij (kept as C * 2**C_exp), T = grad C / C.
    ax = 2.0 * dx
    ay = 2.0 * dy
    az = 2.0 * dz
    A = gamma
    if fl[F_COORDINATED] != 0.0:
        C, C_exp, tx, ty, tz, lowest = _vehicle_terms(x, y, z, Q, nbr_start[i],
                                                      nbr_start[i + 1], nbr, Z)
        contact = lowest <= 0.0
        near = lowest < 1.0
        if contact:
            return math.nan, math.nan, math.nan, math.nan
        if near:
            y_c = math.ldexp(C, C_exp) / fl[F_X]  # C / X (0 if C underflows)
            if y_c < 1.0:
                Y = fl[F_Y]
                A = gamma + Y * (1.0 - y_c) * (1.0 - y_c) * (1.0 + 2.0 * y_c)
                fa = Y * 6.0 * y_c * y_c * (y_c - 1.0)
                ax += fa * tx
                ay += fa * ty
                az += fa * tz
            sx += tx
            sy += ty
            sz += tz
            G *= C
            G_exp += C_exp
            if G > _RESCALE or G < 1.0 / _RESCALE:
                G, e = math.frexp(G)
                G_exp += e
    V, scale = field_value(A, H, G, G_exp, b0, params)
    gx, gy, gz = gradient_of(scale, ax, ay, az, A / params[7], sx, sy, sz)
    return V, gx, gy, gz


@compiled
def vehicle_derivative(i, s, P, obstacles, radii, Q, fl, nbr_start, nbr, out, Z, law):
    """Write vehicle ``i``'s state derivative at its state ``s`` (the others at ``Q``) into
    ``out``; return ``(u, w1, w2, w3, V)``. The law of the single-vehicle kernel, its modes
    taken at the point (no mode is held)."""
    x = s[0]
    y = s[1]
    z = s[2]
    c2 = math.cos(s[4])
    s2 = math.sin(s[4])
    c3 = math.cos(s[5])
    s3 = math.sin(s[5])
    params = P[i]
    V, gx, gy, gz = field_gradient(i, x, y, z, P, obstacles, radii, Q, fl, nbr_start, nbr, Z)
    dx = x - params[0]
    dy = y - params[1]
    dz = z - params[2]
    xn = params[3] * dx + params[4] * dy + params[5] * dz
    side = 1.0 if xn >= 0.0 else -1.0
    F1 = speed_bound(dx * dx + dy * dy + dz * dz, gx * gx + gy * gy + gz * gz, params)
    hx, hy, hz = heading_vector(c2, s2, c3, s3)
    hg = hx * gx + hy * gy + hz * gz
    w1, w2, w3 = attitude_rates(s[3], s[4], s[5], c2, s2, c3, s3, gx, gy, gz, side, params, law)
    if hg >= 0.0:
        u = -F1
    elif hg < 0.0:
        u = F1
    else:
        u = math.nan  # hg NaN: outside free space
    out[0] = hx * u
    out[1] = hy * u
    out[2] = hz * u
    out[3] = w1
    out[4] = w2
    out[5] = w3
    return u, w1, w2, w3, V


# -- the law of many vehicles at once ------------------------------------------------------
#
# For the laws with a vector form (VECTOR_LAWS), a stage is taken in blocks of LANES vehicles:
# each vehicle's field gradient (its own obstacles and neighbours: one vehicle at a time),
# then the law of the whole block through the vector units (dipolarnav.laws._vector: the
# C library's atan2, sin and cos were two thirds of a vehicle's law, one value at a time),
# then the derivatives into K. The block's values are rows of LANES doubles in one flat
# buffer at constant offsets, so that LLVM vectorises the law's loop without alias checks.

# LANES (dipolarnav.engines._lanes): the vehicles whose law is computed together.
(W_A1, W_A2, W_A3, W_GX, W_GY, W_GZ, W_SIDE, W_F1, W_V, W_KP1, W_KP2, W_KP3, W_MR1, W_MR2,
 W_MR3, W_LEVEL, W_GOAL_BANK, W_D) = range(18)  # W_D: 6 rows, the derivative
W_U = W_D + 6  # u, w1, w2, w3
W_C2 = W_U + 4
W_YAW = W_C2 + 1
W_E = W_YAW + 1  # e2, e3, sin phi2, sin phi3, cos phi3: passed between the law's loops
W_NBR = W_E + 5  # 10 rows: one vehicle's neighbours at a time (_vehicle_terms)
W_FIELD = W_NBR + 10  # N_FIELD rows: the field in lane blocks (_field_lanes)
N_FIELD = 32
#: Rows of a lane block.
N_W = W_FIELD + N_FIELD

_A1, _A2, _A3, _GX, _GY, _GZ, _SIDE, _F1, _V = (r * LANES for r in range(9))
_KP1, _KP2, _KP3, _MR1, _MR2, _MR3, _LEVEL, _GOAL_BANK = (r * LANES for r in range(9, 17))
_D, _U, _W1, _W2, _W3, _C2, _YAW = (r * LANES for r in (W_D, W_U, W_U + 1, W_U + 2, W_U + 3,
                                                        W_C2, W_YAW))
_E2, _E3, _S2, _S3, _C3 = ((W_E + r) * LANES for r in range(5))
_EX, _EY, _EZ, _CONTACT2, _INV_S, _XS, _SIG, _FX, _FY, _FZ = ((W_NBR + r) * LANES
                                                              for r in range(10))
# The field's rows: position; the field's constants (dipolarnav.engines._lanes' F_* rows:
# goal, normal, R - r_i, k, eps, w, BIG**(1/k), r_i); the speed law's gains and bounds; the
# vehicle terms (C, its exponent, T, the smallest x); the sums (the S_* rows: S, G, its
# exponent, and a flag: the lanes whose field is taken again one vehicle at a time).
_PX, _PY, _PZ = ((W_FIELD + r) * LANES for r in range(3))
_F = _PX + 3 * LANES
_KU, _KZ, _KL, _MAX_SPEED, _APPROACH_RATE, _CV, _CEXP, _TX, _TY, _TZ, _LOWEST = (
    _F + (N_F + r) * LANES for r in range(11))
_SUMS = _LOWEST + LANES
_G, _GE, _FLAG = (_SUMS + r * LANES for r in (S_G, S_GE, S_FLAG))
_KK, _BIG_ROOT = _F + F_KK * LANES, _F + F_BIG_ROOT * LANES
assert _SUMS + N_S * LANES == (W_FIELD + N_FIELD) * LANES


def lane_blocks() -> np.ndarray:
    """The lane blocks of a fleet run: one per thread (the first is :func:`stage_serial`'s).
    One per thread, not per chunk: a thread's block stays in its core's caches from one
    chunk to the next, and 16 blocks of 40 KB are not allocated (measured: the same speed
    within this host's noise)."""
    return np.zeros((max(1, numba.config.NUMBA_NUM_THREADS), N_W * LANES))


@compiled
def _law_inputs(v, s, params, Z):
    """The attitude of the state ``s`` and the law's gains and bounds into lane ``v``."""
    Z[_A1 + v] = s[3]
    Z[_A2 + v] = s[4]
    Z[_A3 + v] = s[5]
    lay_gains(Z, v, params, _KP1, _KP2, _KP3, _MR1, _MR2, _MR3, _LEVEL, _GOAL_BANK)


@compiled
def _gradient_lane(i, v, s, P, obstacles, radii, Q, fl, nbr_start, nbr, Z):
    """Vehicle ``i``'s gradient, dipole side, speed and gains into lane ``v`` of ``Z``."""
    params = P[i]
    x = s[0]
    y = s[1]
    z = s[2]
    V, gx, gy, gz = field_gradient(i, x, y, z, P, obstacles, radii, Q, fl, nbr_start, nbr, Z)
    dx = x - params[0]
    dy = y - params[1]
    dz = z - params[2]
    xn = params[3] * dx + params[4] * dy + params[5] * dz
    Z[_SIDE + v] = 1.0 if xn >= 0.0 else -1.0
    Z[_F1 + v] = speed_bound(dx * dx + dy * dy + dz * dz, gx * gx + gy * gy + gz * gz, params)
    Z[_V + v] = V
    Z[_GX + v] = gx
    Z[_GY + v] = gy
    Z[_GZ + v] = gz
    _law_inputs(v, s, params, Z)


@compiled
def _gradient_lanes(b, m, S, active, P, obstacles, radii, fl, nbr_start, nbr, Z):
    """Lanes ``0 .. m - 1`` of ``Z``: vehicles ``b .. b + m - 1`` (an inactive one: zeros)."""
    Q = S[:, :3]
    for v in range(m):
        i = b + v
        if active[i]:
            _gradient_lane(i, v, S[i], P, obstacles, radii, Q, fl, nbr_start, nbr, Z)
        else:
            for r in range(W_D):
                Z[r * LANES + v] = 0.0


@inlined
def _terms_lane(i, v, s, P, radii, Q, fl, nbr_start, nbr, Z):
    """Vehicle ``i``'s position, constants, attitude, gains and vehicle terms (its
    neighbours, one at a time) into lane ``v`` of ``Z``, for :func:`_field_lanes`."""
    params = P[i]
    x = s[0]
    y = s[1]
    z = s[2]
    Z[_PX + v] = x
    Z[_PY + v] = y
    Z[_PZ + v] = z
    lay_field(Z, v, params, radii[i], _F)
    Z[_KU + v] = params[P_K_U]
    Z[_KZ + v] = params[P_K_Z]
    Z[_KL + v] = params[P_K_L]
    Z[_MAX_SPEED + v] = params[P_MAX_SPEED]
    Z[_APPROACH_RATE + v] = params[P_APPROACH_RATE]
    _law_inputs(v, s, params, Z)
    flag = 0.0
    if fl[F_COORDINATED] != 0.0:
        C, C_exp, tx, ty, tz, lowest = _vehicle_terms(x, y, z, Q, nbr_start[i],
                                                      nbr_start[i + 1], nbr, Z)
        # In contact (a NaN field), or a product of the terms below 2**-1000 (where ldexp
        # would round to a subnormal): left to field_gradient.
        if lowest <= 0.0 or C_exp < -1000:
            flag = 1.0
    else:  # not coordinated: no neighbour's term
        C, C_exp, tx, ty, tz, lowest = NO_TERMS
    Z[_CV + v] = C
    Z[_CEXP + v] = C_exp
    Z[_TX + v] = tx
    Z[_TY + v] = ty
    Z[_TZ + v] = tz
    Z[_LOWEST + v] = lowest
    Z[_FLAG + v] = flag


@compiled
def _field_lanes(m, Z, obstacles, ik, Y, X):
    """The field of :func:`field_gradient` in lanes ``0 .. m - 1`` from their vehicle terms
    (:func:`_terms_lane`), vectorised: the same operations in the same order (the product's
    ``frexp`` from its bits, ``ldexp`` as a product by a power of two), so the same bits,
    for ``k = ik`` in ``VECTOR_K``; the gradient, ``V``, the dipole side and the speed law
    into the lane rows. ``_FLAG`` marks the lanes this cannot take (outside free space, a
    product out of the normal range, the log form, contact): for ``field_gradient``."""
    dipole_lanes(m, Z, _PX, _F, _SUMS)  # the dipole's term of S, the empty product
    obstacle_lanes(m, Z, obstacles, _PX, _F, _SUMS, True)
    for v in range(m):
        _, _, _, dx, dy, dz, gamma, xn, H, b0, sx, sy, sz = point_in_lane(Z, v, _PX, _F, _SUMS)
        ax = 2.0 * dx
        ay = 2.0 * dy
        az = 2.0 * dz
        # The vehicle terms, where a neighbour is within d_s.
        near = Z[_LOWEST + v] < 1.0
        C = Z[_CV + v]
        C_exp = Z[_CEXP + v]
        y_c = (C * _pow2(max(C_exp, -1000.0))) / X  # ldexp(C, C_exp) / X (flagged below)
        inner = near & (y_c < 1.0)
        A_near = gamma + Y * (1.0 - y_c) * (1.0 - y_c) * (1.0 + 2.0 * y_c)
        fa = Y * 6.0 * y_c * y_c * (y_c - 1.0)
        A = A_near if inner else gamma
        ax = ax + fa * Z[_TX + v] if inner else ax
        ay = ay + fa * Z[_TY + v] if inner else ay
        az = az + fa * Z[_TZ + v] if inner else az
        sx = sx + Z[_TX + v] if near else sx
        sy = sy + Z[_TY + v] if near else sy
        sz = sz + Z[_TZ + v] if near else sz
        G_near, G_exp_near, odd = times_factor(Z[_G + v], Z[_GE + v] + C_exp, C)
        odd = near & odd
        G = G_near if near else Z[_G + v]
        G_exp = G_exp_near if near else Z[_GE + v]
        # The direct form (the log form's lanes are flagged).
        HG = H * G
        V, scale, direct = direct_form(A, HG, HG * b0, G_exp, Z[_BIG_ROOT + v], ik)
        gx, gy, gz = gradient_of(scale, ax, ay, az, A / Z[_KK + v], sx, sy, sz)
        flag = (Z[_FLAG + v] != 0.0) | odd | ~direct
        Z[_FLAG + v] = 1.0 if flag else 0.0
        Z[_V + v] = V
        Z[_GX + v] = gx
        Z[_GY + v] = gy
        Z[_GZ + v] = gz
        Z[_SIDE + v] = 1.0 if xn >= 0.0 else -1.0
        Z[_F1 + v] = speed(gamma, gx * gx + gy * gy + gz * gz, Z[_KU + v], Z[_KZ + v],
                           Z[_KL + v], Z[_MAX_SPEED + v], Z[_APPROACH_RATE + v])


@compiled
def _field_lanes_k4(m, Z, obstacles, Y, X):
    _field_lanes(m, Z, obstacles, 4.0, Y, X)  # the common k: no selects between roots


@compiled
def _field_block(b, m, S, active, P, obstacles, radii, fl, nbr_start, nbr, Z, obs, bits):
    """Lanes ``0 .. m - 1``: vehicles ``b .. b + m - 1``'s gradient, dipole side, speed and
    gains. Where ``fl[F_VECTOR_K]`` is set, the neighbours one vehicle at a time
    (:func:`_terms_lane`), the rest of the field in lane blocks (:func:`_field_lanes`), and
    the lanes it flags by :func:`field_gradient`; else all by :func:`_gradient_lanes`."""
    ik = fl[F_VECTOR_K]
    if ik == 0.0:
        if obs is not None:
            for i in range(b, b + m):
                if active[i]:
                    _closest(i, S, radii, fl, nbr_start, nbr, obs, bits)
        _gradient_lanes(b, m, S, active, P, obstacles, radii, fl, nbr_start, nbr, Z)
        return
    Q = S[:, :3]
    for v in range(m):
        i = b + v
        if active[i]:
            _terms_lane(i, v, S[i], P, radii, Q, fl, nbr_start, nbr, Z)
            if obs is not None:  # the observation: the closest neighbour, while in the rows
                first = nbr_start[i]
                last = nbr_start[i + 1]
                if fl[F_COORDINATED] != 0.0 and last - first <= LANES:
                    _closest_in_rows(i, first, last, radii, fl, nbr, obs, bits, Z)
                else:  # (no terms, or only the list's last LANES entries in the rows)
                    _closest(i, S, radii, fl, nbr_start, nbr, obs, bits)
        else:
            for r in range(W_D):
                Z[r * LANES + v] = 0.0
            for r in range(N_FIELD):
                Z[(W_FIELD + r) * LANES + v] = 0.0
    if ik == 4.0:
        _field_lanes_k4(m, Z, obstacles, fl[F_Y], fl[F_X])
    else:
        _field_lanes(m, Z, obstacles, ik, fl[F_Y], fl[F_X])
    for v in range(m):
        i = b + v
        if Z[_FLAG + v] != 0.0 and active[i]:
            _gradient_lane(i, v, S[i], P, obstacles, radii, Q, fl, nbr_start, nbr, Z)


@compiled
def _law_lanes(m, Z, law):
    """The law (:mod:`dipolarnav.laws._vector`) and the model's derivative in lanes
    ``0 .. m - 1``, vectorised: what :func:`vehicle_derivative` computes from the gradient.
    Three loops, as :func:`dipolarnav.engines._block._law_block` (the same bits, faster)."""
    for v in range(m):
        gx = Z[_GX + v]
        gy = Z[_GY + v]
        gz = Z[_GZ + v]
        F1 = Z[_F1 + v]
        s2, c2 = vsincos(Z[_A2 + v])
        s3, c3 = vsincos(Z[_A3 + v])
        hx, hy, hz = heading_vector(c2, s2, c3, s3)
        hg = hx * gx + hy * gy + hz * gz
        u = -F1 if hg >= 0.0 else F1
        u = math.nan if hg != hg else u  # hg NaN: outside free space
        Z[_D + v] = hx * u
        Z[_D + LANES + v] = hy * u
        Z[_D + 2 * LANES + v] = hz * u
        Z[_U + v] = u
        Z[_C2 + v] = c2
        Z[_S2 + v] = s2
        Z[_S3 + v] = s3
        Z[_C3 + v] = c3
    rates_in_lanes(m, Z, _A1, _S2, _C2, _S3, _C3, _GX, _GY, _GZ, _SIDE, _KP1, _KP2, _KP3, _MR1,
                   _MR2, _MR3, _LEVEL, _GOAL_BANK, _E2, _E3, _W1, _W2, _W3, _D, LANES, law)


@compiled
def _yaw_lanes(m, Z):
    """The body yaw rate ``r = -sin(phi1) w2 + cos(phi2) cos(phi1) w3`` in lanes ``0 .. m - 1``."""
    for v in range(m):
        s1, c1 = vsincos(Z[_A1 + v])
        Z[_YAW + v] = -s1 * Z[_W2 + v] + Z[_C2 + v] * c1 * Z[_W3 + v]


@compiled
def _derivatives_out(b, m, active, K, Z):
    for v in range(m):
        i = b + v
        if active[i]:
            for j in range(6):
                K[i, j] = Z[_D + j * LANES + v]


@compiled
def _stage_lanes(lo, hi, S, active, K, P, obstacles, radii, fl, nbr_start, nbr, Z, law):
    for b in range(lo, hi, LANES):
        m = min(LANES, hi - b)
        _field_block(b, m, S, active, P, obstacles, radii, fl, nbr_start, nbr, Z, None, None)
        _law_lanes(m, Z, law)
        _derivatives_out(b, m, active, K, Z)


@compiled
def _stage_one(i, S, K, P, obstacles, radii, fl, nbr_start, nbr, Z, law):
    vehicle_derivative(i, S[i], P, obstacles, radii, S[:, :3], fl, nbr_start, nbr, K[i], Z,
                       law)


@compiled
def _stage_each(lo, hi, S, active, K, P, obstacles, radii, fl, nbr_start, nbr, Z, law):
    for i in range(lo, hi):
        if active[i]:
            _stage_one(i, S, K, P, obstacles, radii, fl, nbr_start, nbr, Z, law)


def _stage_range(lo, hi, S, active, K, P, obstacles, radii, fl, nbr_start, nbr, Z, law):
    """``K[i]`` for the active vehicles ``lo .. hi - 1``: in lane blocks for a law with a
    vector form, else one vehicle at a time (chosen while compiling)."""
    if tag_code(len(law)) in VECTOR_LAWS:
        return _stage_lanes.py_func(lo, hi, S, active, K, P, obstacles, radii, fl, nbr_start,
                                    nbr, Z, law)
    return _stage_each.py_func(lo, hi, S, active, K, P, obstacles, radii, fl, nbr_start, nbr,
                               Z, law)


@overload(_stage_range)
def _stage_range_compiled(lo, hi, S, active, K, P, obstacles, radii, fl, nbr_start, nbr, Z,
                          law):
    stage = _stage_lanes if tag_code(law.count) in VECTOR_LAWS else _stage_each

    def implementation(lo, hi, S, active, K, P, obstacles, radii, fl, nbr_start, nbr, Z, law):
        stage(lo, hi, S, active, K, P, obstacles, radii, fl, nbr_start, nbr, Z, law)

    return implementation


@compiled
def stage_serial(S, active, K, P, obstacles, radii, fl, nbr_start, nbr, lanes, law):
    """``K[i]`` = vehicle ``i``'s derivative at ``S[i]`` for every active vehicle, the
    others at ``S`` (one thread; ``lanes``: :func:`lane_blocks`)."""
    _stage_range(0, S.shape[0], S, active, K, P, obstacles, radii, fl, nbr_start, nbr,
                 lanes[0], law)


@parallel
def stage_parallel(S, active, K, P, obstacles, radii, fl, nbr_start, nbr, lanes, law):
    """:func:`stage_serial` on Numba's threads, in chunks (each thread with its lane
    block)."""
    n = S.shape[0]
    size = (n + CHUNKS - 1) // CHUNKS
    for c in prange(CHUNKS):
        _stage_range(min(n, c * size), min(n, (c + 1) * size), S, active, K, P, obstacles,
                     radii, fl, nbr_start, nbr, lanes[numba.get_thread_id()], law)


@inlined
def static_clearance(i, x, y, z, P, obstacles, radii):
    """``(gap, what)``: the smallest gap of vehicle ``i``'s sphere at ``(x, y, z)`` to the
    static world, and what it is to (an obstacle's index, -1 the boundary)."""
    best = P[i, 6] - math.sqrt(x * x + y * y + z * z)  # (R - r_i) - |p|
    to = -1
    r_i = radii[i]
    for m in range(obstacles.shape[0]):
        ex = x - obstacles[m, 0]
        ey = y - obstacles[m, 1]
        ez = z - obstacles[m, 2]
        d = math.sqrt(ex * ex + ey * ey + ez * ez) - obstacles[m, 3] - r_i
        if d < best:
            best = d
            to = m
    return best, to


@compiled
def _observe_one(i, S, K, P, obstacles, radii, fl, nbr_start, nbr, obs, bits, Z, law):
    """Vehicle ``i`` at the state: its derivative (into ``K[i]``), commands, and
    :func:`_observe_rest` (one vehicle at a time: the laws without a vector form)."""
    s = S[i]
    u, w1, w2, w3, V = vehicle_derivative(i, s, P, obstacles, radii, S[:, :3], fl, nbr_start,
                                          nbr, K[i], Z, law)
    o = obs[i]
    o[O_U] = u
    o[O_U + 1] = w1
    o[O_U + 2] = w2
    o[O_U + 3] = w3
    o[O_U + 4] = V
    o[O_YAW] = body_rates(s[3], s[4], w1, w2, w3)[2]
    _closest(i, S, radii, fl, nbr_start, nbr, obs, bits)
    _observe_rest(i, S, P, obstacles, radii, fl, obs)


@inlined
def _neighbour(t, x, y, z, S, nbr):
    """``(j, d2)``: the vehicle of entry ``t`` of a neighbour list and its squared centre
    distance from ``(x, y, z)`` (its position in ``S``). One definition for the observation,
    the room and the contact checks."""
    j = np.int64(nbr[t, 0])
    ex = x - S[j, 0]
    ey = y - S[j, 1]
    ez = z - S[j, 2]
    return j, ex * ex + ey * ey + ez * ez


@inlined
def _observe_rest(i, S, P, obstacles, radii, fl, obs):
    """Vehicle ``i``'s static clearance, and its room from its closest neighbour within
    ``d_s`` (written before by :func:`_closest` or :func:`_closest_in_rows`)."""
    o = obs[i]
    best, to = static_clearance(i, S[i, 0], S[i, 1], S[i, 2], P, obstacles, radii)
    o[O_CLEAR] = best
    o[O_CLEAR_TO] = to
    o[O_ROOM] = best
    o[O_VROOM] = 0.5 * o[O_GAP] if fl[F_COORDINATED] != 0.0 else math.inf


@inlined
def _conflict(i, j, t, nbr, bits):
    """The pair of vehicle ``i`` and its list entry ``t`` (vehicle ``j``, within ``d_s``,
    entry not counted yet) into the conflicts' bits: in row ``i`` if ``j > i``, else (``j``
    stands still: it observes nobody) unless it was in row ``j`` before ``j`` stopped."""
    if j > i:
        # Once per list: the table of bits is N^2 / 8 bytes (12 MB at N = 10 000),
        # and touching it at every step cost 100 ns a vehicle in cache misses.
        bits[i, j >> 6] |= np.uint64(1) << np.uint64(j & 63)
    elif (bits[j, i >> 6] >> np.uint64(i & 63)) & np.uint64(1) == 0:
        # Row j is written by nobody any more, so reading it here is no race.
        bits[i, j >> 6] |= np.uint64(1) << np.uint64(j & 63)
    nbr[t, 3] = 1.0


@inlined
def _entry_within(i, t, j, d2, r_i, radii, nbr, obs, bits, track, gap, gap_j):
    """Entry ``t`` of vehicle ``i``'s list, vehicle ``j`` at the squared centre distance
    ``d2 < d_s^2``: its conflict counted (once per list), and ``(gap, gap_j)``, the closest
    so far, with it (a tie to the lower index)."""
    if track and nbr[t, 3] == 0.0 and (j > i or obs[j, O_STOPPED] != 0.0):
        _conflict(i, j, t, nbr, bits)
    # The gap's root only where it can be the closest: the centre distance within the
    # closest one's gap plus the pair's radii (a margin for rounding).
    reach = gap + (r_i + radii[j])
    if reach < 0.0 or d2 <= reach * reach * (1.0 + 1e-12):
        g = math.sqrt(d2) - r_i - radii[j]
        if g < gap or (g == gap and j < gap_j):
            return g, j
    return gap, gap_j


@inlined
def _closest(i, S, radii, fl, nbr_start, nbr, obs, bits):
    """Vehicle ``i``'s closest neighbour within ``d_s`` (``obs[i, O_GAP]``, ``O_GAP_J``;
    a tie to the lower index) and the pairs within ``d_s`` (bits of row ``i``), from its
    list and the positions ``S``."""
    x = S[i, 0]
    y = S[i, 1]
    z = S[i, 2]
    r_i = radii[i]
    gap = math.inf
    gap_j = -1
    ds2 = fl[F_DS2]
    track = bits.shape[0] > 0
    for t in range(nbr_start[i], nbr_start[i + 1]):
        j, d2 = _neighbour(t, x, y, z, S, nbr)
        if d2 < ds2:
            gap, gap_j = _entry_within(i, t, j, d2, r_i, radii, nbr, obs, bits, track, gap,
                                       gap_j)
    obs[i, O_GAP] = gap
    obs[i, O_GAP_J] = gap_j


@inlined
def _closest_in_rows(i, first, last, radii, fl, nbr, obs, bits, Z):
    """:func:`_closest` at the state where :func:`_vehicle_terms` just took vehicle ``i``'s
    list ``first .. last - 1`` (at most :data:`LANES` entries), from the offsets to its
    neighbours it left in ``Z``'s rows: the same values, without gathering the neighbours'
    positions again."""
    r_i = radii[i]
    gap = math.inf
    gap_j = -1
    ds2 = fl[F_DS2]
    track = bits.shape[0] > 0
    for t in range(first, last):
        k = t - first
        ex = Z[_EX + k]
        ey = Z[_EY + k]
        ez = Z[_EZ + k]
        d2 = ex * ex + ey * ey + ez * ez
        if d2 < ds2:
            gap, gap_j = _entry_within(i, t, np.int64(nbr[t, 0]), d2, r_i, radii, nbr, obs,
                                       bits, track, gap, gap_j)
    obs[i, O_GAP] = gap
    obs[i, O_GAP_J] = gap_j


@compiled
def _room(i, S, P, obstacles, radii, fl, nbr_start, nbr, obs):
    """Vehicle ``i``'s static clearance and half its gap to the nearest vehicle within
    ``d_s`` (if the fleet is coordinated) into ``obs[i, O_ROOM]`` and ``obs[i, O_VROOM]``."""
    x = S[i, 0]
    y = S[i, 1]
    z = S[i, 2]
    r_i = radii[i]
    obs[i, O_ROOM] = static_clearance(i, x, y, z, P, obstacles, radii)[0]
    ds2 = fl[F_DS2]
    half = math.inf
    if fl[F_COORDINATED] != 0.0:
        for t in range(nbr_start[i], nbr_start[i + 1]):
            j, d2 = _neighbour(t, x, y, z, S, nbr)
            if d2 < ds2:
                g = 0.5 * (math.sqrt(d2) - r_i - radii[j])
                if g < half:
                    half = g
    obs[i, O_VROOM] = half


@compiled
def _observe_each(lo, hi, S, active, K, P, obstacles, radii, fl, nbr_start, nbr, obs, bits, Z,
                  law):
    for i in range(lo, hi):
        if active[i]:
            _observe_one(i, S, K, P, obstacles, radii, fl, nbr_start, nbr, obs, bits, Z, law)


@compiled
def _observe_lanes(lo, hi, S, active, K, P, obstacles, radii, fl, nbr_start, nbr, obs, bits, Z,
                   law):
    for b in range(lo, hi, LANES):
        m = min(LANES, hi - b)
        _field_block(b, m, S, active, P, obstacles, radii, fl, nbr_start, nbr, Z, obs, bits)
        _law_lanes(m, Z, law)
        _yaw_lanes(m, Z)
        _derivatives_out(b, m, active, K, Z)
        for v in range(m):
            i = b + v
            if active[i]:
                o = obs[i]
                o[O_U] = Z[_U + v]
                o[O_U + 1] = Z[_W1 + v]
                o[O_U + 2] = Z[_W2 + v]
                o[O_U + 3] = Z[_W3 + v]
                o[O_U + 4] = Z[_V + v]
                o[O_YAW] = Z[_YAW + v]
                _observe_rest(i, S, P, obstacles, radii, fl, obs)


def _observe_range(lo, hi, S, active, K, P, obstacles, radii, fl, nbr_start, nbr, obs, bits, Z,
                   law):
    """The observation of the active vehicles ``lo .. hi - 1``: their derivatives (into
    ``K``), commands, clearances and closest neighbours; in lane blocks for a law with a
    vector form, else one vehicle at a time (chosen while compiling)."""
    if tag_code(len(law)) in VECTOR_LAWS:
        return _observe_lanes.py_func(lo, hi, S, active, K, P, obstacles, radii, fl,
                                      nbr_start, nbr, obs, bits, Z, law)
    return _observe_each.py_func(lo, hi, S, active, K, P, obstacles, radii, fl, nbr_start,
                                 nbr, obs, bits, Z, law)


@overload(_observe_range)
def _observe_range_compiled(lo, hi, S, active, K, P, obstacles, radii, fl, nbr_start, nbr, obs,
                            bits, Z, law):
    observe = _observe_lanes if tag_code(law.count) in VECTOR_LAWS else _observe_each

    def implementation(lo, hi, S, active, K, P, obstacles, radii, fl, nbr_start, nbr, obs,
                       bits, Z, law):
        observe(lo, hi, S, active, K, P, obstacles, radii, fl, nbr_start, nbr, obs, bits, Z,
                law)

    return implementation


@compiled
def observe_serial(S, active, K, P, obstacles, radii, fl, nbr_start, nbr, obs, bits, lanes,
                   law):
    """:func:`_observe_range` for every active vehicle (one thread; ``lanes``:
    :func:`lane_blocks`)."""
    _observe_range(0, S.shape[0], S, active, K, P, obstacles, radii, fl, nbr_start, nbr, obs,
                   bits, lanes[0], law)


@compiled
def _accumulate_range(lo, hi, S, active, P, obs, acc, t, position_tolerance):
    """Each active vehicle of ``lo .. hi - 1``'s own metrics at the state just observed: its
    smallest clearance and separation, its rates' sums of squares and peak speed, its best
    distance to its goal and its arrival. Per vehicle (its own row of ``acc``), so in the
    observation's region; what the fleet takes over all vehicles is :func:`run`'s, in index
    order."""
    for i in range(lo, hi):
        if not active[i]:
            continue
        if obs[i, O_CLEAR] < acc[i, A_MIN_CLEAR]:
            acc[i, A_MIN_CLEAR] = obs[i, O_CLEAR]
            acc[i, A_MIN_CLEAR_TO] = obs[i, O_CLEAR_TO]
        if obs[i, O_GAP] < acc[i, A_MIN_SEP]:
            acc[i, A_MIN_SEP] = obs[i, O_GAP]
        if math.isfinite(obs[i, O_U]):
            acc[i, A_SUM_W1] += obs[i, O_U + 1] * obs[i, O_U + 1]
            acc[i, A_SUM_W1 + 1] += obs[i, O_U + 2] * obs[i, O_U + 2]
            acc[i, A_SUM_W1 + 2] += obs[i, O_U + 3] * obs[i, O_U + 3]
            acc[i, A_SUM_W1 + 3] += obs[i, O_YAW] * obs[i, O_YAW]
            acc[i, A_SAMPLES] += 1.0
            if abs(obs[i, O_U]) > acc[i, A_PEAK_U]:
                acc[i, A_PEAK_U] = abs(obs[i, O_U])
        ex = S[i, 0] - P[i, 0]
        ey = S[i, 1] - P[i, 1]
        ez = S[i, 2] - P[i, 2]
        dist = math.sqrt(ex * ex + ey * ey + ez * ez)
        if dist < acc[i, A_BEST]:
            acc[i, A_BEST] = dist
        if math.isnan(acc[i, A_ARRIVAL]) and dist <= position_tolerance:
            acc[i, A_ARRIVAL] = t
            for jj in range(3):
                acc[i, A_ARRIVAL_ATTITUDE + jj] = S[i, 3 + jj]


@compiled
def observe_accumulate_serial(S, active, K, P, obstacles, radii, fl, nbr_start, nbr, obs, bits,
                              lanes, law, acc, t, position_tolerance):
    """:func:`observe_serial`, then each vehicle's metrics (:func:`_accumulate_range`)."""
    n = S.shape[0]
    _observe_range(0, n, S, active, K, P, obstacles, radii, fl, nbr_start, nbr, obs, bits,
                   lanes[0], law)
    _accumulate_range(0, n, S, active, P, obs, acc, t, position_tolerance)


@parallel
def observe_accumulate_parallel(S, active, K, P, obstacles, radii, fl, nbr_start, nbr, obs,
                                bits, lanes, law, acc, t, position_tolerance):
    """:func:`observe_accumulate_serial` on Numba's threads, in chunks (each chunk's
    vehicles observed, then their metrics taken, in one region)."""
    n = S.shape[0]
    size = (n + CHUNKS - 1) // CHUNKS
    for c in prange(CHUNKS):
        lo = min(n, c * size)
        hi = min(n, (c + 1) * size)
        _observe_range(lo, hi, S, active, K, P, obstacles, radii, fl, nbr_start, nbr, obs,
                       bits, lanes[numba.get_thread_id()], law)
        _accumulate_range(lo, hi, S, active, P, obs, acc, t, position_tolerance)


@inlined
def _segment_gap(d0x, d0y, d0z, d1x, d1y, d1z):
    """``min over tau in [0, 1] of |d0 + tau (d1 - d0)|``."""
    ex = d1x - d0x
    ey = d1y - d0y
    ez = d1z - d0z
    den = ex * ex + ey * ey + ez * ez
    tau = 0.0
    if den > 0.0:
        tau = -(d0x * ex + d0y * ey + d0z * ez) / den
        tau = 0.0 if tau < 0.0 else (1.0 if tau > 1.0 else tau)
    px = d0x + tau * ex
    py = d0y + tau * ey
    pz = d0z + tau * ez
    return math.sqrt(px * px + py * py + pz * pz)


@inlined
def _contact_one(i, S, NEW, finite, active, radii, P, obstacles, nbr_start, nbr, fl, hits,
                 moves, obs, move_max, r_max):
    """What vehicle ``i`` touched moving straight from ``S[i]`` to ``NEW[i]`` (the others
    along theirs; a vehicle whose step is not finite stays at its start): the smallest gap
    among the obstacles, the boundary and the vehicles it met, in ``hits[i]``
    ``(kind, index, gap)``; kind 0 when nothing; where something was touched, also the
    static world's ``(gap, index)`` in ``hits[i, 3:5]`` (its clearance even where a vehicle's
    gap was smaller; inf where the world is out of reach). ``moves`` holds each vehicle's
    step length and ``obs[:, O_ROOM]`` its static clearance at the start: what cannot be
    reached with them is not looked at (exactly: only contacts are reported). ``move_max``
    is the largest of ``moves`` when ``obs[:, O_GAP]`` holds each vehicle's gap to its
    closest neighbour within ``d_s`` at ``S`` (the observation's, in a step's first
    sub-step), else NaN; ``r_max`` the largest radius: with them a vehicle whose neighbours
    are all beyond reach is not looked at either."""
    r_i = radii[i]
    move = moves[i]
    x0 = S[i, 0]
    y0 = S[i, 1]
    z0 = S[i, 2]
    if finite[i]:
        x1 = NEW[i, 0]
        y1 = NEW[i, 1]
        z1 = NEW[i, 2]
    else:
        x1 = x0
        y1 = y0
        z1 = z0
    best_world = math.inf
    world_to = -1
    static = obs[i, O_ROOM] - move <= 0.0  # else no point of the step meets the world
    for m in range(obstacles.shape[0] if static else 0):
        cxm = obstacles[m, 0]
        cym = obstacles[m, 1]
        czm = obstacles[m, 2]
        d = (_segment_gap(x0 - cxm, y0 - cym, z0 - czm, x1 - cxm, y1 - cym, z1 - czm)
             - r_i - obstacles[m, 3])
        if d < best_world:
            best_world = d
            world_to = m
    if static:
        far = max(math.sqrt(x0 * x0 + y0 * y0 + z0 * z0),
                  math.sqrt(x1 * x1 + y1 * y1 + z1 * z1))
        d = P[i, 6] - far
        if d < best_world:
            best_world = d
            world_to = -1
    best_vehicle = math.inf
    vehicle_to = -1
    # No entry of its list is within reach (the loop's test below, d2 > reach^2, holds for
    # each) when its closest neighbour within d_s is further than both moves (the
    # neighbours within d_s), and d_s further than both radii and moves (those beyond): with
    # margins far above the rounding of those tests, so that no entry the loop would look
    # at is left out. (NaN move_max: the gaps are not at S.)
    lim = move + move_max
    far = r_i + r_max + lim
    beyond = (obs[i, O_GAP] * (1.0 - 1e-9) > lim * (1.0 + 1e-9) + 1e-9 * (r_i + r_max)
              and far * far * (1.0 + 1e-8) < fl[F_DS2])
    # Every pair, coordinated or not: contacts are what a baseline counts.
    for t in range(nbr_start[i], nbr_start[i] if beyond else nbr_start[i + 1]):
        j, d2 = _neighbour(t, x0, y0, z0, S, nbr)
        reach = r_i + radii[j] + move + moves[j]
        if d2 > reach * reach:
            continue  # farther apart than both steps together can close
        if finite[j]:
            ex1 = NEW[j, 0]
            ey1 = NEW[j, 1]
            ez1 = NEW[j, 2]
        else:
            ex1 = S[j, 0]
            ey1 = S[j, 1]
            ez1 = S[j, 2]
        g = (_segment_gap(x0 - S[j, 0], y0 - S[j, 1], z0 - S[j, 2],
                          x1 - ex1, y1 - ey1, z1 - ez1) - r_i - radii[j])
        if g < best_vehicle or (g == best_vehicle and j < vehicle_to):
            best_vehicle = g
            vehicle_to = j
    if min(best_world, best_vehicle) > 0.0:
        hits[i, 0] = NO_CONTACT
        return
    hits[i, 3] = best_world
    hits[i, 4] = world_to
    if best_vehicle <= best_world:
        hits[i, 0] = HIT_VEHICLE
        hits[i, 1] = vehicle_to
        hits[i, 2] = best_vehicle
    else:
        hits[i, 0] = HIT_BOUNDARY if world_to < 0 else HIT_OBSTACLE
        hits[i, 1] = world_to
        hits[i, 2] = best_world


@compiled
def _stage_position(j, q, S, K1, K2, K3, h):
    """Vehicle ``j``'s ``q``-th point of a step that came out non-finite (as the reference
    looks: ``q`` = 1 .. 32 along the straight line of its velocity at the step's start, 33
    and 34 its second and third stages' points)."""
    if q <= 32:
        frac = q / 32.0 * h
        return S[j, 0] + frac * K1[j, 0], S[j, 1] + frac * K1[j, 1], S[j, 2] + frac * K1[j, 2]
    if q == 33:
        return (S[j, 0] + 0.5 * h * K2[j, 0], S[j, 1] + 0.5 * h * K2[j, 1],
                S[j, 2] + 0.5 * h * K2[j, 2])
    return S[j, 0] + h * K3[j, 0], S[j, 1] + h * K3[j, 1], S[j, 2] + h * K3[j, 2]


@compiled
def _broken_contact(i, S, K1, K2, K3, h, NEW, finite, present, radii, P, obstacles, hits):
    """Vehicle ``i``'s step is not finite: a stage point left free space. Where? At its
    points of :func:`_stage_position`, in order, the first that touches an obstacle, the
    boundary or another vehicle: a vehicle whose step is finite at its end of the step, one
    whose step is not at its own point of the same order (its start where that is not
    finite), as the NumPy reference looks. Every vehicle in the world is looked at, not only
    the listed ones: the points along the velocity reach further than the lists' skins
    (a step out of free space is rare; this costs ``34 N`` a time)."""
    r_i = radii[i]
    n = S.shape[0]
    for q in range(1, 35):
        x, y, z = _stage_position(i, q, S, K1, K2, K3, h)
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            continue
        best, to = static_clearance(i, x, y, z, P, obstacles, radii)
        world = best
        world_to = to
        kind = HIT_BOUNDARY if to < 0 else HIT_OBSTACLE
        best_vehicle = math.inf
        vehicle_to = -1
        for j in range(n):
            if j == i or not present[j]:
                continue
            if finite[j]:  # (also a vehicle standing still: its NEW is its state)
                px = NEW[j, 0]
                py = NEW[j, 1]
                pz = NEW[j, 2]
            else:
                px, py, pz = _stage_position(j, q, S, K1, K2, K3, h)
                if not (math.isfinite(px) and math.isfinite(py) and math.isfinite(pz)):
                    px = S[j, 0]
                    py = S[j, 1]
                    pz = S[j, 2]
            ex = x - px
            ey = y - py
            ez = z - pz
            g = math.sqrt(ex * ex + ey * ey + ez * ez) - r_i - radii[j]
            if g < best_vehicle:
                best_vehicle = g
                vehicle_to = j
        if best_vehicle <= best:  # a tie goes to the vehicle, as in the reference
            best = best_vehicle
            to = vehicle_to
            kind = HIT_VEHICLE
        if best <= 0.0:
            hits[i, 0] = kind
            hits[i, 1] = to
            hits[i, 2] = best
            hits[i, 3] = world
            hits[i, 4] = world_to
            return


@inlined
def _contacts_of(i, S, NEW, finite, active, present, radii, P, obstacles, nbr_start, nbr, fl,
                 hits, moves, obs, K1, K2, K3, h, move_max, r_max):
    if finite[i]:
        _contact_one(i, S, NEW, finite, active, radii, P, obstacles, nbr_start, nbr, fl, hits,
                     moves, obs, move_max, r_max)
    else:
        hits[i, 0] = NO_CONTACT
        _broken_contact(i, S, K1, K2, K3, h, NEW, finite, present, radii, P, obstacles, hits)


@compiled
def _contacts_range(lo, hi, S, NEW, finite, active, present, radii, P, obstacles, nbr_start,
                    nbr, fl, hits, moves, obs, K1, K2, K3, h, move_max, r_max):
    for i in range(lo, hi):
        if active[i]:
            _contacts_of(i, S, NEW, finite, active, present, radii, P, obstacles, nbr_start,
                         nbr, fl, hits, moves, obs, K1, K2, K3, h, move_max, r_max)


@compiled
def contacts_serial(S, NEW, finite, active, present, radii, P, obstacles, nbr_start, nbr, fl,
                    hits, moves, obs, K1, K2, K3, h, move_max, r_max):
    """What every active vehicle touched in the step (``hits``; one thread; ``move_max``,
    ``r_max``: see :func:`_contact_one`)."""
    _contacts_range(0, S.shape[0], S, NEW, finite, active, present, radii, P, obstacles,
                    nbr_start, nbr, fl, hits, moves, obs, K1, K2, K3, h, move_max, r_max)


@parallel
def contacts_parallel(S, NEW, finite, active, present, radii, P, obstacles, nbr_start, nbr, fl,
                      hits, moves, obs, K1, K2, K3, h, move_max, r_max):
    """:func:`contacts_serial` on Numba's threads, in chunks (each vehicle writes its own
    row)."""
    n = S.shape[0]
    size = (n + CHUNKS - 1) // CHUNKS
    for c in prange(CHUNKS):
        _contacts_range(min(n, c * size), min(n, (c + 1) * size), S, NEW, finite, active,
                        present, radii, P, obstacles, nbr_start, nbr, fl, hits, moves, obs, K1,
                        K2, K3, h, move_max, r_max)


@compiled
def _step_range(lo, hi, S, K1, K2, K3, K4, h, active, NEW, finite, obs, LB, disp):
    """RK4's combination of the stages into ``NEW`` for vehicles ``lo .. hi - 1``;
    ``finite[i]`` if vehicle ``i``'s is, and then (if it is active) its step's length
    (``obs[i, O_LENGTH]``, what the guard holds against its room) and the step's end's
    displacement (:func:`_displaced`, what the lists' skin is held against)."""
    c = h / 6.0
    for i in range(lo, hi):
        if not active[i]:
            for j in range(6):
                NEW[i, j] = S[i, j]
            finite[i] = True
            continue
        ok = True
        for j in range(6):
            v = S[i, j] + c * (K1[i, j] + 2.0 * K2[i, j] + 2.0 * K3[i, j] + K4[i, j])
            NEW[i, j] = v
            if not math.isfinite(v):
                ok = False
        finite[i] = ok
        if ok:
            ex = NEW[i, 0] - S[i, 0]
            ey = NEW[i, 1] - S[i, 1]
            ez = NEW[i, 2] - S[i, 2]
            obs[i, O_LENGTH] = math.sqrt(ex * ex + ey * ey + ez * ez)
            _displaced(i, NEW, LB, disp)


@inlined
def _displaced(i, Q, LB, disp):
    """``disp[i]``: the largest squared distance of vehicle ``i``'s points so far (now
    ``Q[i]``) from where its list was built (``LB[i]``); NaN stays out. What the lists' skin
    is held against, at the stage points and at the step's end."""
    ex = Q[i, 0] - LB[i, 0]
    ey = Q[i, 1] - LB[i, 1]
    ez = Q[i, 2] - LB[i, 2]
    d2 = ex * ex + ey * ey + ez * ez
    if d2 > disp[i]:
        disp[i] = d2


@compiled
def _point_range(lo, hi, S, K, h, active, out, LB, disp):
    """``out = S + h K`` for the active vehicles of ``lo .. hi - 1``, and their
    displacements (:func:`_displaced`); the others' ``out`` is their ``S``."""
    for i in range(lo, hi):
        if active[i]:
            for j in range(6):
                out[i, j] = S[i, j] + h * K[i, j]
            _displaced(i, out, LB, disp)
        else:
            for j in range(6):
                out[i, j] = S[i, j]


@compiled
def _stage_point(S, K, h, active, out, LB, disp):
    """``out = S + h K`` for the active vehicles, and their displacements
    (:func:`_displaced`)."""
    _point_range(0, S.shape[0], S, K, h, active, out, LB, disp)


@compiled
def _stage_then(lo, hi, X, active, K, P, obstacles, radii, fl, nbr_start, nbr, Z, law, S, K1,
                K2, K3, hp, h, out, finite, obs, LB, disp, last):
    """The stage at ``X`` into ``K`` for vehicles ``lo .. hi - 1`` (:func:`_stage_range`),
    then, for the same vehicles, the next stage point ``out = S + hp K``
    (:func:`_point_range`) or, after the last stage (``last``), the step's end into ``out``
    (:func:`_step_range`). ``out`` is not ``X``: the other chunks still read ``X``."""
    _stage_range(lo, hi, X, active, K, P, obstacles, radii, fl, nbr_start, nbr, Z, law)
    if last:
        _step_range(lo, hi, S, K1, K2, K3, K, h, active, out, finite, obs, LB, disp)
    else:
        _point_range(lo, hi, S, K, hp, active, out, LB, disp)


@compiled
def stage_then_serial(X, active, K, P, obstacles, radii, fl, nbr_start, nbr, lanes, law, S, K1,
                      K2, K3, hp, h, out, finite, obs, LB, disp, last):
    """:func:`_stage_then` for every vehicle (one thread)."""
    _stage_then(0, X.shape[0], X, active, K, P, obstacles, radii, fl, nbr_start, nbr, lanes[0],
                law, S, K1, K2, K3, hp, h, out, finite, obs, LB, disp, last)


@parallel
def stage_then_parallel(X, active, K, P, obstacles, radii, fl, nbr_start, nbr, lanes, law, S,
                        K1, K2, K3, hp, h, out, finite, obs, LB, disp, last):
    """:func:`_stage_then` on Numba's threads, in chunks: each chunk writes the next point
    (or the step's end) of its own vehicles, in the same region as their stage, so that
    the stage points and the RK4 sum are not passes of one thread between the regions."""
    n = X.shape[0]
    size = (n + CHUNKS - 1) // CHUNKS
    for c in prange(CHUNKS):
        _stage_then(min(n, c * size), min(n, (c + 1) * size), X, active, K, P, obstacles,
                    radii, fl, nbr_start, nbr, lanes[numba.get_thread_id()], law, S, K1, K2,
                    K3, hp, h, out, finite, obs, LB, disp, last)


@compiled
def _outrun(S, LB, skin, obs, active, fl):
    """Whether a vehicle would outrun its list's skin in the next step at twice its last
    step's pace: then the lists are built again before the step, and a step is rarely
    taken twice."""
    for i in range(S.shape[0]):
        if active[i]:
            ex = S[i, 0] - LB[i, 0]
            ey = S[i, 1] - LB[i, 1]
            ez = S[i, 2] - LB[i, 2]
            # |S - LB| + 2 move > skin, without the root (sooner by a rounding margin: the
            # lists' being built changes no result, only the cost).
            left = skin[i] - 2.0 * obs[i, O_MOVE]
            if left < 0.0 or ex * ex + ey * ey + ez * ez > left * left * (1.0 - 1e-12):
                return True
    return False


@allocating
def _rebuild(S, active, skin, min_skin, obs, radii, fl, head, cursor, items, cells, nbr_start,
             nbr, LB, facc, par):
    """New neighbour lists at ``S``: each vehicle's skin is the distance it would cover in
    ``SKIN_STEPS`` steps at its last step's pace (at least ``min_skin``)."""
    facc[G_BUILDS] += 1.0
    for i in range(S.shape[0]):
        move = obs[i, O_MOVE]
        skin[i] = max(min_skin, SKIN_STEPS * move) if math.isfinite(move) else min_skin
        for jj in range(3):
            LB[i, jj] = S[i, jj]
    return build_lists(S, active, skin, radii, fl, head, cursor, items, cells, nbr_start, nbr,
                       par)


@allocating
def _stage(S, active, K, P, obstacles, radii, fl, nbr_start, nbr, lanes, law, par):
    if par:
        stage_parallel(S, active, K, P, obstacles, radii, fl, nbr_start, nbr, lanes, law)
    else:
        stage_serial(S, active, K, P, obstacles, radii, fl, nbr_start, nbr, lanes, law)


@allocating
def _stage_then_any(X, active, K, P, obstacles, radii, fl, nbr_start, nbr, lanes, law, S, K1,
                    K2, K3, hp, h, out, finite, obs, LB, disp, last, par):
    if par:
        stage_then_parallel(X, active, K, P, obstacles, radii, fl, nbr_start, nbr, lanes, law,
                            S, K1, K2, K3, hp, h, out, finite, obs, LB, disp, last)
    else:
        stage_then_serial(X, active, K, P, obstacles, radii, fl, nbr_start, nbr, lanes, law, S,
                          K1, K2, K3, hp, h, out, finite, obs, LB, disp, last)


@allocating
def run(S, step, step_end, n_steps, dt, position_tolerance, stall_every, stall_window,
        max_halvings, until_all_arrived, stop_on_deadlock, P, obstacles, radii, fl, active,
        present, acc, facc, ring,
        bits, collisions, record_every, rows, rec_states, rec_commands, rec_potential,
        rec_active, rec_separation, rec_pair, work, grid, cells, items, nbr_start, nbr, skin,
        disp, obs, hits, finite, lanes, law, par):
    """Advance the fleet from ``step`` until the run ends or ``step_end``.

    Returns ``(code, step, rows, nbr)``: a run end code (``RUNNING`` while it goes on), the
    step reached, the rows recorded and the lists' array (grown if it had to be). A call
    that reaches ``step_end`` returns right after that step, before its state is observed:
    the next call starts there, with the same lists, so that a run in chunks (for a
    progress bar, or to answer Ctrl-C) is the run in one call, bit for bit.

    ``work`` holds 8 arrays of shape (N, 6) (the stages and states), ``grid`` the hash
    table's ``head`` and ``cursor`` rows, ``nbr_start`` and ``nbr`` the neighbour lists
    (grown here if too short), ``skin`` each vehicle's margin of its list (adapted to its
    speed), ``disp`` scratch, ``lanes`` the lane blocks (:func:`lane_blocks`).

    The neighbour lists are built once per (sub-)step, at its start, with every pair within
    :math:`d_s + skin_i + skin_j`; after the step, a vehicle whose stage points went further
    than its skin gets twice that skin, and the step is taken again with new lists. So each
    stage sees every neighbour within :math:`d_s` exactly, as the grid would.
    """
    n = S.shape[0]
    K1 = work[0]
    K2 = work[1]
    K3 = work[2]
    K4 = work[3]
    TMP = work[4]
    NEW = work[5]
    LB = work[6]  # where the vehicles were when the lists were built
    K1S = work[7]
    head = grid[0]
    cursor = grid[1]
    min_skin = MIN_SKIN * math.sqrt(fl[F_DS2])
    r_max = 0.0
    for i in range(n):
        r_max = max(r_max, radii[i])
    rebuild = facc[G_BUILDS] == 0.0 or facc[G_REBUILD] != 0.0
    code = RUNNING
    while True:
        t = step * dt
        facc[G_TIME] = t
        # -- the state: observe it ------------------------------------------------------
        if rebuild or _outrun(S, LB, skin, obs, active, fl):
            nbr = _rebuild(S, present, skin, min_skin, obs, radii, fl, head, cursor, items, cells,
                           nbr_start, nbr, LB, facc, par)
            rebuild = False
        if par:
            observe_accumulate_parallel(S, active, K1, P, obstacles, radii, fl, nbr_start, nbr,
                                        obs, bits, lanes, law, acc, t, position_tolerance)
        else:
            observe_accumulate_serial(S, active, K1, P, obstacles, radii, fl, nbr_start, nbr,
                                      obs, bits, lanes, law, acc, t, position_tolerance)
        # What the fleet takes over its vehicles, in index order (its smallest gap, whether
        # anyone flies, whether all arrived); each vehicle's own metrics were taken in the
        # observation's region (_accumulate_range).
        any_active = False
        all_arrived = True
        for i in range(n):
            if not active[i]:
                continue
            any_active = True
            j = np.int64(obs[i, O_GAP_J])
            # A pair is counted by its lower vehicle, or by the one flying when the other
            # stands still (it observes nobody).
            if (j > i or (j >= 0 and obs[j, O_STOPPED] != 0.0)) and obs[i, O_GAP] < facc[G_MIN_GAP]:
                facc[G_MIN_GAP] = obs[i, O_GAP]
                facc[G_PAIR_I] = min(i, j)
                facc[G_PAIR_J] = max(i, j)
                facc[G_GAP_TIME] = t
            if math.isnan(acc[i, A_ARRIVAL]):
                all_arrived = False
        if step % record_every == 0:
            rows = _record(rows, S, active, present, obs, n, rec_states, rec_commands, rec_potential,
                           rec_active, rec_separation, rec_pair)
        # -- does the run end here? -----------------------------------------------------
        if not any_active:
            code = NO_VEHICLE
        elif until_all_arrived and all_arrived:
            code = ALL_ARRIVED
        elif step >= n_steps:
            code = TIMEOUT
        elif stall_every > 0 and step > 0 and step % stall_every == 0:
            slot = np.int64(facc[G_RING]) % (stall_window + 1)
            for i in range(n):
                ring[slot, i] = acc[i, A_BEST]
            facc[G_RING] += 1.0
            if facc[G_RING] >= stall_window + 1:
                oldest = np.int64(facc[G_RING] - stall_window - 1) % (stall_window + 1)
                waiting = False
                every_stalled = True
                for i in range(n):
                    then = ring[oldest, i]
                    stalled = then - acc[i, A_BEST] < STALL_PROGRESS * then
                    acc[i, A_STALLED] = 1.0 if stalled else 0.0
                    if active[i] and math.isnan(acc[i, A_ARRIVAL]):
                        waiting = True
                        if not stalled:
                            every_stalled = False
                jammed = waiting and every_stalled
                facc[G_JAMMED] = 1.0 if jammed else 0.0
                if jammed and math.isnan(facc[G_JAM]):
                    facc[G_JAM] = t
                if jammed and stop_on_deadlock:
                    facc[G_DEADLOCK] = 1.0
                    code = DEADLOCK
        if code != RUNNING:
            if step % record_every != 0:
                rows = _record(rows, S, active, present, obs, n, rec_states, rec_commands,
                               rec_potential, rec_active, rec_separation, rec_pair)
            return code, step, rows, nbr
        # -- one step of dt, as sub-steps where a vehicle would move too far ----------------
        remaining = dt
        h = dt
        halvings = 0
        first = True
        while remaining > 0.0:
            if h > remaining:
                h = remaining
            if first:
                KS = K1  # the stage at the state is the observation's
            else:
                KS = K1S
                if rebuild or _outrun(S, LB, skin, obs, active, fl):
                    nbr = _rebuild(S, present, skin, min_skin, obs, radii, fl, head, cursor, items,
                                   cells, nbr_start, nbr, LB, facc, par)
                    rebuild = False
                _stage(S, active, K1S, P, obstacles, radii, fl, nbr_start, nbr, lanes, law, par)
                for i in range(n):  # each vehicle's room from here
                    if active[i]:
                        _room(i, S, P, obstacles, radii, fl, nbr_start, nbr, obs)
            while True:
                for i in range(n):
                    disp[i] = 0.0
                _stage_point(S, KS, 0.5 * h, active, TMP, LB, disp)
                # Each stage's region also writes its vehicles' next stage point (into the
                # other buffer: TMP and NEW in turn), and the last one the step's end into
                # NEW, with each step's length and displacement.
                _stage_then_any(TMP, active, K2, P, obstacles, radii, fl, nbr_start, nbr, lanes,
                                law, S, KS, K2, K3, 0.5 * h, h, NEW, finite, obs, LB, disp,
                                False, par)
                _stage_then_any(NEW, active, K3, P, obstacles, radii, fl, nbr_start, nbr, lanes,
                                law, S, KS, K2, K3, h, h, TMP, finite, obs, LB, disp, False, par)
                _stage_then_any(TMP, active, K4, P, obstacles, radii, fl, nbr_start, nbr, lanes,
                                law, S, KS, K2, K3, h, h, NEW, finite, obs, LB, disp, True, par)
                # The guard: no vehicle moves further than GUARD of its room.
                too_long = False
                worst = 0.0
                for i in range(n):
                    if not active[i]:
                        continue
                    if not finite[i]:  # a stage point left free space: shorter steps
                        if max_halvings > 0 and halvings < max_halvings:
                            too_long = True
                        continue
                    length = obs[i, O_LENGTH]  # (the step's end's region wrote it)
                    room = min(obs[i, O_ROOM], obs[i, O_VROOM])
                    if room > 0.0 and length / room > worst:
                        worst = length / room
                    if max_halvings > 0 and length > GUARD * room:
                        too_long = True
                if too_long:
                    if halvings >= max_halvings:
                        # At the floor. A step too long for a vehicle's static clearance is
                        # not taken: the field needs shorter steps (step_limit). Two vehicles
                        # closing in on each other are not held back: whether they touch is
                        # for the contact check to say (nothing keeps them apart).
                        limited = False
                        for i in range(n):
                            if active[i] and finite[i]:
                                ex = NEW[i, 0] - S[i, 0]
                                ey = NEW[i, 1] - S[i, 1]
                                ez = NEW[i, 2] - S[i, 2]
                                length = math.sqrt(ex * ex + ey * ey + ez * ez)
                                if length > GUARD * obs[i, O_ROOM]:
                                    acc[i, A_STEP_LIMIT] = 1.0
                                    limited = True
                        if not limited:
                            too_long = False
                    if too_long and halvings >= max_halvings:
                        # Those vehicles stop where they are, at the start of this sub-step
                        # (step_limit), and stand still in the world, seen by the others
                        # (in their fields, their rooms, their contacts); the others' sub-step
                        # is taken again without them.
                        for i in range(n):
                            if active[i] and acc[i, A_STEP_LIMIT] != 0.0:
                                active[i] = False
                                obs[i, O_STOPPED] = 1.0
                                obs[i, O_MOVE] = 0.0
                                acc[i, A_END] = t + (dt - remaining)
                        continue
                if too_long:
                    if halvings == 0:
                        facc[G_REFINED] += 1.0
                    h *= 0.5
                    halvings += 1
                    continue
                # The lists hold while no vehicle is further than its skin from where they
                # were built; else build them here, with longer skins, and take it again.
                # (Squared distances, stale sooner by a rounding margin: a step taken again
                # with new lists gives the same state, bit for bit.)
                stale = False
                for i in range(n):
                    # (A step that is not finite is looked at by the contacts against every
                    # vehicle, not its list: its stage points, perhaps infinite, stay out.
                    # The step's end's region took its displacement into disp.)
                    if active[i] and finite[i]:
                        if disp[i] > skin[i] * skin[i] * (1.0 - 1e-12):
                            obs[i, O_MOVE] = max(obs[i, O_MOVE], math.sqrt(disp[i]))
                            stale = True
                if stale:
                    facc[G_REDONE] += 1.0
                    nbr = _rebuild(S, present, skin, min_skin, obs, radii, fl, head, cursor,
                                   items, cells, nbr_start, nbr, LB, facc, par)
                    continue
                break
            if worst > facc[G_MAX_RATIO]:
                facc[G_MAX_RATIO] = worst
            # Contacts along the straight lines of the (sub-)step (the lists hold every pair
            # that came within d_s). disp: each vehicle's step length, from here on.
            # In the first sub-step the observation's gaps are at S: with the largest step,
            # a vehicle far from all others is not looked at (_contact_one).
            move_max = 0.0
            for i in range(n):
                disp[i] = obs[i, O_LENGTH] if active[i] and finite[i] else 0.0
                move_max = max(move_max, disp[i])
            if not first:
                move_max = math.nan
            if par:
                contacts_parallel(S, NEW, finite, active, present, radii, P, obstacles,
                                  nbr_start, nbr, fl, hits, disp, obs, KS, K2, K3, h, move_max,
                                  r_max)
            else:
                contacts_serial(S, NEW, finite, active, present, radii, P, obstacles,
                                nbr_start, nbr, fl, hits, disp, obs, KS, K2, K3, h, move_max,
                                r_max)
            t_end = t + (dt - remaining) + h
            if _resolve(n, S, NEW, finite, active, present, obs, acc, facc, hits, collisions,
                        t_end):
                rebuild = True  # a vehicle left the world: it is nobody's neighbour any more
            for i in range(n):
                if active[i]:  # (still active: its step was finite)
                    move = disp[i]
                    acc[i, A_PATH] += move
                    obs[i, O_MOVE] = move
                for jj in range(6):
                    S[i, jj] = NEW[i, jj]
            remaining -= h
            if remaining < 1e-12 * dt:
                remaining = 0.0
            first = False
            if halvings > 0:
                h *= 2.0  # try the longer step again
                halvings -= 1
        step += 1
        if step >= step_end:
            facc[G_REBUILD] = 1.0 if rebuild else 0.0
            return RUNNING, step, rows, nbr


@compiled
def _resolve(n, S, NEW, finite, active, present, obs, acc, facc, hits, collisions, t):
    """Take the vehicles that touched something out of the world (in index order; a pair of
    flying vehicles that touched ends both; one that touched a vehicle standing still ends
    alone, the other keeps its own status and place); record the collisions. A vehicle
    whose step is not finite away from any contact has diverged: it stops at the start of
    its step and stands still in the world. Returns whether a vehicle left the world."""
    left = False
    for i in range(n):
        if not active[i] or hits[i, 0] == NO_CONTACT:
            continue
        if acc[i, A_KIND] == NO_CONTACT:
            acc[i, A_KIND] = hits[i, 0]
            acc[i, A_WHAT] = hits[i, 1]
        if hits[i, 0] == HIT_VEHICLE:
            j = np.int64(hits[i, 1])
            if acc[j, A_KIND] == NO_CONTACT and active[j]:
                acc[j, A_KIND] = HIT_VEHICLE
                acc[j, A_WHAT] = i
            a = min(i, j)
            b = max(i, j)
            seen = False
            for r in range(np.int64(facc[G_COLLISIONS])):
                if collisions[r, 0] == a and collisions[r, 1] == b and collisions[r, 2] == t:
                    seen = True
            if not seen and facc[G_COLLISIONS] < collisions.shape[0]:
                r = np.int64(facc[G_COLLISIONS])
                collisions[r, 0] = a
                collisions[r, 1] = b
                collisions[r, 2] = t
                facc[G_COLLISIONS] += 1.0
            # Both vehicles' own smallest gap, as the fleet's (met inside the step).
            acc[i, A_MIN_SEP] = min(acc[i, A_MIN_SEP], hits[i, 2])
            acc[j, A_MIN_SEP] = min(acc[j, A_MIN_SEP], hits[i, 2])
            if hits[i, 2] < facc[G_MIN_GAP]:
                facc[G_MIN_GAP] = hits[i, 2]
                facc[G_PAIR_I] = a
                facc[G_PAIR_J] = b
                facc[G_GAP_TIME] = t
        if hits[i, 3] <= 0.0 and hits[i, 3] < acc[i, A_MIN_CLEAR]:
            # The world met inside the step (also where a vehicle's gap was smaller, and
            # that is the contact): its gap there is the vehicle's smallest clearance
            # (<= 0), as the states' clearances are before it.
            acc[i, A_MIN_CLEAR] = hits[i, 3]
            acc[i, A_MIN_CLEAR_TO] = hits[i, 4]
    for i in range(n):
        if not active[i]:
            continue
        gone = acc[i, A_KIND] != NO_CONTACT and math.isnan(acc[i, A_END])
        if gone or not finite[i]:
            if gone:
                present[i] = False
                left = True
                if not finite[i]:
                    # Its contact was found where a stage point left free space (V = 1):
                    # a step of the integrator, not of the flow, which never gets there.
                    facc[G_JUMPS] += 1.0
            else:
                acc[i, A_KIND] = -1.0  # diverged: a non-finite step away from any contact
                obs[i, O_STOPPED] = 1.0
                obs[i, O_MOVE] = 0.0
            acc[i, A_END] = t
            active[i] = False
            for jj in range(6):
                NEW[i, jj] = S[i, jj]  # its last state in free space
    return left


@compiled
def _record(rows, S, active, present, obs, n, rec_states, rec_commands, rec_potential,
            rec_active, rec_separation, rec_pair):
    """Record the state: every vehicle in the world (``present``) as active, its commands
    (zeros for a vehicle standing still, NaN for one that left), potential, the closest
    pair."""
    gap = math.inf
    pi = -1
    pj = -1
    for i in range(n):
        for jj in range(6):
            rec_states[rows, i, jj] = S[i, jj]
        rec_active[rows, i] = present[i]
        if active[i]:
            for jj in range(4):
                rec_commands[rows, i, jj] = obs[i, O_U + jj]
            rec_potential[rows, i] = obs[i, O_U + 4]
            j = np.int64(obs[i, O_GAP_J])
            if (j > i or (j >= 0 and obs[j, O_STOPPED] != 0.0)) and obs[i, O_GAP] < gap:
                gap = obs[i, O_GAP]
                pi = min(i, j)
                pj = max(i, j)
        elif present[i]:  # standing still
            for jj in range(4):
                rec_commands[rows, i, jj] = 0.0
            rec_potential[rows, i] = math.nan
        else:
            for jj in range(4):
                rec_commands[rows, i, jj] = math.nan
            rec_potential[rows, i] = math.nan
    rec_separation[rows] = gap
    rec_pair[rows, 0] = pi
    rec_pair[rows, 1] = pj
    return rows + 1
