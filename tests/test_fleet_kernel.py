"""The compiled fleet kernel against the plain NumPy fleet reference, and ``simulate_fleet``.

Independent references: :mod:`dipolarnav.engines._fleet_reference` (the field, the law and whole
RK4 runs, O(N^2) NumPy), the single-vehicle kernel (a fleet of one), brute-force pair
enumeration (the neighbour lists), the rotation symmetry of a symmetric swap.
"""

from __future__ import annotations

import math
import re

import numba
import numpy as np
import pytest
from _worlds import PAPER_LAW
from hypothesis import given, settings
from hypothesis import strategies as st
from test_fleet_reference import clustered_fleet, two_vehicle_fleet

import dipolarnav as dn
from dipolarnav import Pose, Scenario, Sphere, Status, Vehicle, World, fleet
from dipolarnav.engines import _fleet_engine as E
from dipolarnav.engines import _fleet_kernel as K
from dipolarnav.engines._fleet_engine import fleet_tag
from dipolarnav.engines._fleet_reference import _commands, _evaluate, _FleetConstants
from dipolarnav.fleet import FleetOutcome, simulate_fleet

FAST = settings(max_examples=25, deadline=None)


def observed(f: Scenario, S: np.ndarray | None = None, *, mask: int | None = None,
             skin: np.ndarray | None = None):
    """The kernel's observation pass at the states ``S`` (default: the starts): ``(obs, K1,
    loop)``, the lists built from the hashed grid (``mask`` forces a small hash table,
    ``skin`` sets the vehicles' skins)."""
    loop = E._FleetLoop(f, 1, False, False)
    if S is not None:
        loop.S[:] = S
    if skin is not None:
        loop.skin[:] = skin
    if mask is not None:
        loop.fl[K.F_MASK] = mask
    head, cursor = loop.grid
    loop.nbr = K.build_lists(loop.S, loop.active, loop.skin, loop.radii, loop.fl, head, cursor,
                             loop.items, loop.cells, loop.nbr_start, loop.nbr, False)
    K1 = np.zeros((f.n, 6))
    K.observe_serial(loop.S, loop.active, K1, loop.P, loop.obstacles, loop.radii, loop.fl,
                     loop.nbr_start, loop.nbr, loop.obs, loop.bits, loop.lanes, loop.law)
    return loop.obs, K1, loop


def random_states(rng: np.random.Generator, f: Scenario, P: np.ndarray) -> np.ndarray:
    return np.concatenate([P, rng.uniform(-1.2, 1.2, (f.n, 3))], axis=1)


# -- the field, the law, the lists --------------------------------------------------------------


@FAST
@given(st.integers(0, 2**32 - 1), st.integers(2, 9), st.sampled_from(["paper", "settling_bank",
                                                                     "body_rate"]))
def test_field_and_law_match_the_reference(seed, n, law):
    """V_i, grad V_i (through the derivative) and the commands of every vehicle, clustered
    so that most pairs are within d_s, with obstacles, random radii and attitudes."""
    rng = np.random.default_rng(seed)
    f, P = clustered_fleet(rng, n, law=law, k=float(rng.uniform(2, 6)))
    S = random_states(rng, f, P)
    obs, K1, _ = observed(f, S)
    c = _FleetConstants(f)
    values, _ = _evaluate(c, P, np.ones(n, dtype=bool))
    commands = _commands(c, S, values.gradient)
    np.testing.assert_allclose(obs[:, K.O_U + 4], values.value, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(obs[:, K.O_U:K.O_U + 4], commands, rtol=1e-9, atol=1e-9)
    derivative = fleet.fleet_derivative(f, S)
    np.testing.assert_allclose(K1, derivative, rtol=1e-9, atol=1e-9)


def test_field_matches_the_reference_at_contact_range_and_at_the_sensing_sphere():
    """Two vehicles 1e-6 from contact, and exactly on each other's sensing sphere."""
    for gap in (1e-6, 20.0 - 2.0):
        f = two_vehicle_fleet((0.0, 0, 0), (2.0 + gap, 0, 0))
        S = np.array([v.start.state for v in f.vehicles])
        obs, _, _ = observed(f, S)
        values = fleet.fleet_field(f, S[:, :3])
        np.testing.assert_allclose(obs[:, K.O_U + 4], values.value, rtol=1e-10)
        assert obs[0, K.O_GAP] == pytest.approx(gap, rel=1e-9) or gap >= 18.0


def brute_force_gaps(f: Scenario, S: np.ndarray) -> tuple[np.ndarray, np.ndarray, set]:
    """Every vehicle's smallest gap to another within ``d_s`` (inf if none), that vehicle
    (the lowest index of a tie, -1 if none), and the pairs ``i < j`` within ``d_s``: all
    pairs, the operations of the kernel's (squared distance, its root less both radii)."""
    r = f.radii
    ds2 = f.sensing_radius ** 2
    gap = np.full(f.n, math.inf)
    to = np.full(f.n, -1)
    pairs = set()
    for i in range(f.n):
        e = S[i, :3] - S[:, :3]
        d2 = e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2]
        for j in range(f.n):
            if j != i and d2[j] < ds2:
                pairs.add((min(i, j), max(i, j)))
                g = math.sqrt(d2[j]) - r[i] - r[j]
                if g < gap[i]:
                    gap[i], to[i] = g, j
    return gap, to, pairs


@FAST
@given(st.integers(0, 2**32 - 1), st.integers(2, 90), st.sampled_from([6.5, 12.0, 25.0]),
       st.booleans())
def test_closest_neighbours_and_conflicts_are_brute_force_bit_for_bit(seed, n, spread, fast):
    """The observation's gap to the closest vehicle within d_s, that vehicle and the pairs
    it counts as conflicts, against all pairs: lists longer than a lane block (up to 89
    entries: 90 vehicles within 6.5 of a point), entries beyond d_s (in the skin), fast
    vehicles (inserted into the lists)."""
    rng = np.random.default_rng(seed)
    f, P = clustered_fleet(rng, n, spread=spread, R=80.0, m=0)
    skin = (rng.choice([0.05, 1.0, 3.0], n) * f.sensing_radius if fast else None)
    obs, _, loop = observed(f, random_states(rng, f, P), skin=skin)
    gap, to, pairs = brute_force_gaps(f, loop.S)
    np.testing.assert_array_equal(obs[:, K.O_GAP], gap)
    np.testing.assert_array_equal(obs[:, K.O_GAP_J], to)
    counted = {(i, j) for i in range(n) for j in range(i + 1, n)
               if int(loop.bits[i, j >> 6]) >> (j & 63) & 1}
    assert counted == pairs


def test_contacts_left_out_far_from_all_others_change_no_hit():
    """In a step's first sub-step the contact check leaves out the vehicles whose closest
    neighbour within d_s (the observation's gap) is further than their own and the largest
    move, and d_s further than both radii and moves: every hit is the full check's. Each
    state has movers heading for their closest neighbours by 0.3 to 0.7 of the gap (pairs
    head-on touch though neither alone could), a few long moves (towards vehicles beyond
    d_s), the rest nearly still, so that both checks see contacts and vehicles left out; and
    a pair beyond d_s that touches."""
    left_out = touched = 0
    for seed in range(40):
        rng = np.random.default_rng(seed)
        n = int(rng.integers(2, 40))
        f, P = clustered_fleet(rng, n, spread=float(rng.choice([6.5, 25.0, 60.0])), R=120.0,
                               m=0)
        obs, _, loop = observed(f, random_states(rng, f, P))
        S = loop.S
        gap, to = obs[:, K.O_GAP], obs[:, K.O_GAP_J].astype(int)
        NEW = S.copy()
        for i in range(n):
            kind = rng.random()
            if kind < 0.4 and to[i] >= 0:  # towards its closest neighbour
                d = S[to[i], :3] - S[i, :3]
                NEW[i, :3] += d / np.linalg.norm(d) * gap[i] * rng.uniform(0.3, 0.7)
            elif kind < 0.5:  # far, in any direction
                d = rng.normal(size=3)
                NEW[i, :3] += d / np.linalg.norm(d) * rng.uniform(0.0, 25.0)
            else:
                NEW[i, :3] += rng.normal(size=3) * 1e-3
        moves = np.linalg.norm(NEW[:, :3] - S[:, :3], axis=1)
        r = f.radii
        lim = moves + moves.max()
        left_out += int(np.sum((gap > lim) & (f.sensing_radius > r + r.max() + lim)))
        hits = []
        # The full check (no gaps at S, no largest radius), then with its shortcut.
        for move_max, r_max in ((math.nan, math.inf), (moves.max(), r.max())):
            loop.hits[:] = -1.0
            K.contacts_serial(S, NEW, loop.finite, loop.active, loop.present, r, loop.P,
                              loop.obstacles, loop.nbr_start, loop.nbr, loop.fl, loop.hits,
                              moves, obs, S, S, S, 0.01, move_max, r_max)
            hits.append(loop.hits.copy())
        np.testing.assert_array_equal(hits[0], hits[1])
        touched += int(np.sum(hits[0][:, 0] == K.HIT_VEHICLE))
    assert left_out > 20 and touched > 10, (left_out, touched)
    # Two vehicles 0.1 beyond d_s = 20 (radii 1.2), each moving 9 towards the other: they
    # touch, though each alone with both moves (18) stays within d_s of its radius.
    world = World(100.0, ())
    pair = Scenario(world, tuple(Vehicle(Pose((x, 0.0, 0.0), (0.0, 0.0, 0.0)),
                                         Pose((x, 50.0, 0.0), (0.0, 0.0, 0.0)), radius=1.2)
                                 for x in (0.0, 20.1)), sensing_radius=20.0)
    obs, _, loop = observed(pair)
    assert np.isinf(obs[:, K.O_GAP]).all()
    NEW = loop.S.copy()
    NEW[:, 0] += [9.0, -9.0]
    moves = np.full(2, 9.0)
    K.contacts_serial(loop.S, NEW, loop.finite, loop.active, loop.present, pair.radii, loop.P,
                      loop.obstacles, loop.nbr_start, loop.nbr, loop.fl, loop.hits, moves, obs,
                      NEW, NEW, NEW, 0.01, 9.0, 1.2)
    assert loop.hits[:, 0].tolist() == [K.HIT_VEHICLE] * 2


def test_closest_neighbour_of_a_tie_is_the_lowest_index():
    """Four vehicles of one radius, three at the same distance from the first: its closest
    is the lowest of the three (the order of the lists), and each of those three's is 0."""
    world = World(100.0, ())
    at = [(0.0, 0.0, 0.0), (0.0, 8.0, 0.0), (-8.0, 0.0, 0.0), (8.0, 0.0, 0.0)]
    vehicles = tuple(Vehicle(Pose(p, (0.0, 0.0, 0.0)), Pose((50.0 - 10 * i, 40.0, 0.0),
                                                                  (0.0, 0.0, 0.0)), radius=1.0)
                     for i, p in enumerate(at))
    obs, _, _ = observed(Scenario(world, vehicles))
    np.testing.assert_array_equal(obs[:, K.O_GAP], [6.0, 6.0, 6.0, 6.0])
    np.testing.assert_array_equal(obs[:, K.O_GAP_J], [1, 0, 0, 0])


@FAST
@given(st.integers(0, 2**32 - 1), st.integers(2, 40), st.integers(0, 6), st.booleans())
def test_neighbour_lists_hold_every_pair_within_reach_in_index_order(seed, n, log_mask, fast):
    """Against brute force, also with a hash table of 1 to 64 buckets (every cell shares a
    bucket), and with skins up to 3 d_s (fast vehicles, which look for their own neighbours
    and put themselves into theirs): each list is exactly the vehicles within
    d_s + skin_i + skin_j, sorted."""
    rng = np.random.default_rng(seed)
    f, P = clustered_fleet(rng, n, spread=25.0, R=80.0, m=0)
    skin = (rng.choice([0.05, 0.3, 1.0, 3.0], n) * f.sensing_radius if fast else None)
    _, _, loop = observed(f, mask=2**log_mask - 1, skin=skin)
    ds = f.sensing_radius
    for i in range(n):
        want = [j for j in range(n) if j != i and np.linalg.norm(P[i] - P[j])
                < ds + loop.skin[i] + loop.skin[j]]
        got = loop.nbr[loop.nbr_start[i]:loop.nbr_start[i + 1], 0].astype(int).tolist()
        assert got == want


@pytest.mark.parametrize("n, spread", [(40, 25.0), (100, 6.5)])
def test_lists_built_on_threads_are_the_lists_built_on_one(n, spread):
    """The threads' build (each chunk of vehicles into a buffer of its own, gathered) gives
    the one-thread lists; 100 vehicles all within reach overflow the chunks' first buffers,
    which are made longer and filled again."""
    rng = np.random.default_rng(n)
    f, _ = clustered_fleet(rng, n, spread=spread, R=80.0, m=0)
    loops = []
    for par in (False, True):
        loop = E._FleetLoop(f, 1, False, par)
        head, cursor = loop.grid
        loop.nbr = K.build_lists(loop.S, loop.active, loop.skin, loop.radii, loop.fl, head,
                                 cursor, loop.items, loop.cells, loop.nbr_start, loop.nbr, par)
        loops.append(loop)
    one, two = loops
    np.testing.assert_array_equal(one.nbr_start, two.nbr_start)
    total = one.nbr_start[-1]
    np.testing.assert_array_equal(one.nbr[:total], two.nbr[:total])
    if n == 100:
        assert total == n * (n - 1)  # everyone within reach: more than the first buffers hold


def brute_force_lists(S, active, skin, radii, ds2):
    """Every vehicle's list from all pairs, by the kernel's operations (Python's floats are
    the same doubles): ``(nbr_start, rows)``, rows ``(j, (r_i + r_j)^2, 1 / S_ij, 0)`` in
    index order for every active ``j`` with a finite position within
    ``d_s + skin_i + skin_j``."""
    n = len(S)
    ds = math.sqrt(ds2)
    here = [bool(active[i]) and all(math.isfinite(float(c)) for c in S[i, :3]) for i in range(n)]
    start, rows = [0], []
    for i in range(n):
        for j in range(n):
            if not (here[i] and here[j]) or j == i:
                continue
            ex = float(S[i, 0]) - float(S[j, 0])
            ey = float(S[i, 1]) - float(S[j, 1])
            ez = float(S[i, 2]) - float(S[j, 2])
            reach = ds + float(skin[i]) + float(skin[j])
            if ex * ex + ey * ey + ez * ez < reach * reach:
                contact = float(radii[i]) + float(radii[j])
                rows.append((j, contact * contact, 1.0 / (ds2 - contact * contact), 0.0))
        start.append(len(rows))
    return np.array(start), np.array(rows).reshape(-1, K.N_NBR)


def lists_of(S, active, skin, radii, ds2, par, mask=None):
    """``build_lists`` at ``S``: ``(nbr_start, rows, dense)``, ``dense`` whether the fleet's
    box was small enough for the dense grid (no fast vehicle, :func:`K._dense_box`)."""
    n = len(S)
    fl = np.zeros(K.N_FLEET)
    fl[K.F_DS2] = ds2
    fl[K.F_MASK] = K.table_size(n) - 1 if mask is None else mask
    grid = np.zeros((2, K.table_size(n) + 1), dtype=np.int64)
    cells = np.zeros((n, 4), dtype=np.int64)
    nbr_start = np.zeros(n + 1, dtype=np.int64)
    nbr = K.build_lists(S, active, skin, radii, fl, grid[0], grid[1], np.zeros(n, np.int64),
                        cells, nbr_start, np.zeros((4, K.N_NBR)), par)
    ds = math.sqrt(ds2)
    cap = K.FAST_SKIN * ds
    slow = max([s for s, a in zip(skin, active, strict=True) if a and s <= cap], default=0.0)
    fast = any(a and s > cap for s, a in zip(skin, active, strict=True))
    dense = not fast and K._dense_box(S, active, 1.0 / (ds + 2.0 * slow),
                                      K.DENSE_CELLS * (int(fl[K.F_MASK]) + 1), cells.copy(),
                                      np.zeros(6, np.int64)) > 0
    return nbr_start, nbr[:nbr_start[-1]], dense


@FAST
@given(st.integers(0, 2**32 - 1), st.integers(2, 120),
       st.sampled_from(["cluster", "cells", "spread", "far"]),
       st.sampled_from(["same", "mixed", "fast"]), st.booleans())
def test_lists_from_the_dense_grid_are_every_pair_bit_for_bit(seed, n, layout, skins, par):
    """The lists (the dense grid where the fleet's box is small, else the hashed grid)
    against all pairs, bit for bit, entries' constants included: clustered fleets (every
    pair within reach), vehicles on the cells' faces and one rounding either side of them,
    pairs exactly at their reach, fleets spread over many cells, a vehicle far away (the
    box too large: the hashed grid), slow skins of different lengths and fast vehicles,
    inactive vehicles and one with no finite position, on one thread and on two."""
    rng = np.random.default_rng(seed)
    ds2 = 400.0
    ds = 20.0
    skin = {"same": np.full(n, 2.0), "mixed": rng.choice([0.1, 0.7, 2.0, 9.5], n),
            "fast": rng.choice([0.5, 2.0, 14.0, 45.0], n)}[skins]
    cell = ds + 2.0 * max(s for s in skin if s <= 10.0)
    if layout == "cluster":
        S = rng.uniform(-8.0, 8.0, (n, 6))
    elif layout == "cells":  # on the faces of the cells, and next to them
        S = rng.integers(-3, 4, (n, 6)) * cell
        S = S + rng.choice([0.0, 0.0, 1.0, -1.0], (n, 6)) * np.spacing(np.abs(S) + cell)
    else:
        S = rng.uniform(-70.0, 70.0, (n, 6))
    if layout == "far":
        S[n - 1, :3] = [3e4, -2e4, 5e4]
    radii = rng.uniform(0.3, 1.5, n)
    active = rng.random(n) > 0.1
    if n > 3:
        S[2, 1] = np.nan  # not in any list, its own empty
        active[3] = True
    if layout == "far":
        active[n - 1] = True
    start, rows, dense = lists_of(S, active, skin, radii, ds2, par)
    want_start, want = brute_force_lists(S, active, skin, radii, ds2)
    np.testing.assert_array_equal(start, want_start)
    np.testing.assert_array_equal(rows.view(np.uint64), want.view(np.uint64))
    here = active & np.isfinite(S[:, :3]).all(axis=1)
    # The far vehicle makes the box too large only beside another active one (alone, its
    # box is one cell).
    far = layout == "far" and here[:-1].any()
    assert dense == (not (active & (skin > 10.0)).any() and not far and here.any())


def test_the_dense_grid_is_taken_where_it_fits_and_lists_pairs_at_their_reach():
    """The dense grid is used without fast vehicles while the box is small (and not with a
    vehicle far away); a pair exactly at its reach is not listed, one rounding nearer is."""
    n = 5
    ds2 = 400.0
    skin = np.full(n, 2.0)
    radii = np.full(n, 1.0)
    active = np.ones(n, dtype=bool)
    S = np.zeros((n, 6))
    S[1, 0] = 24.0  # exactly d_s + both skins: not within
    S[2, 0] = -np.nextafter(24.0, 0.0)  # one rounding nearer: within
    S[3, 1] = 48.0
    S[4, 2] = 23.999
    for par in (False, True):
        start, rows, dense = lists_of(S, active, skin, radii, ds2, par)
        assert dense
        assert rows[start[0]:start[1], 0].tolist() == [2, 4]
        assert rows[start[1]:start[2], 0].tolist() == []
        want_start, want = brute_force_lists(S, active, skin, radii, ds2)
        np.testing.assert_array_equal(start, want_start)
        np.testing.assert_array_equal(rows, want)
    S[4, :3] = [1e5, 0.0, 0.0]
    assert not lists_of(S, active, skin, radii, ds2, False)[2]


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 50), st.sampled_from([0.7, 20.0, 333.3]),
       st.sampled_from([0.0, -1e6, 3.3e9, -7e13]),
       st.sampled_from(["cluster", "coincident", "faces", "line"]),
       st.sampled_from(["all", "none", "one", "some"]),
       st.sampled_from(["none", "nan", "inf", "nan_inactive"]), st.booleans(), st.booleans())
def test_the_lists_are_every_pair_far_out_coincident_and_with_few_active(
        seed, n, ds, offset, layout, present, bad, fast, par):
    """The lists against all pairs, bit for bit, where the grids' cells are odd: a fleet far
    from the origin (the margin of the candidates' range grows with the coordinates),
    negative coordinates, vehicles at one point, on the cells' faces or one rounding off
    them, spread along a line (the box long and thin), skins up to the slow cap exactly;
    one vehicle, none active or one, a position not a number or infinite."""
    rng = np.random.default_rng(seed)
    cap = K.FAST_SKIN * ds
    skin = cap * rng.choice([0.0, 0.01, 0.5, 1.0], n)
    if fast:
        skin[rng.integers(n)] = cap * 3.0
    cell = ds + 2.0 * skin[skin <= cap].max(initial=0.0)
    if layout == "cluster":
        S = rng.uniform(-1.5, 1.5, (n, 6)) * ds
    elif layout == "coincident":
        S = np.tile(rng.uniform(-ds, ds, 6), (n, 1))
        S[n // 2:, :3] += rng.choice([0.0, ds / 4], (n - n // 2, 3))
    elif layout == "faces":
        S = rng.integers(-3, 4, (n, 6)) * cell
    else:
        S = np.zeros((n, 6))
        S[:, rng.integers(3)] = rng.uniform(-30.0, 30.0, n) * ds
    S[:, :3] += offset
    if layout == "faces":
        S = S + rng.choice([0.0, 1.0, -1.0], (n, 6)) * np.spacing(np.abs(S) + cell)
    active = {"all": np.ones(n, bool), "none": np.zeros(n, bool),
              "one": np.arange(n) == rng.integers(n), "some": rng.random(n) > 0.5}[present]
    if bad != "none":
        k = rng.integers(n)
        S[k, rng.integers(3)] = math.inf if bad == "inf" else math.nan
        if bad == "nan_inactive":
            active[k] = False
    radii = rng.uniform(0.01, 0.3, n) * ds
    start, rows, _ = lists_of(S, active, skin, radii, ds * ds, par)
    want_start, want = brute_force_lists(S, active, skin, radii, ds * ds)
    np.testing.assert_array_equal(start, want_start)
    np.testing.assert_array_equal(rows.view(np.uint64), want.view(np.uint64))


#: Pairs within reach whose cells (``floor(x / cell)``) round two apart, found by search:
#: ``(d_s, slow skin, skin of the pair, x_i, x_j)``, the pair on an axis. Two slow pairs
#: (reach the cell's side: the 27 cells about a vehicle's own missed the other) and a fast
#: one (reach 2 cells less a rounding: the span of 2 whole cells about its own missed it).
ROUNDING_PAIRS = [
    (8.286752240035044, 3.1100036319001343, 3.1100036319001343, 72.53379751917656,
     58.02703801534125),
    (21.16205437315364, 1.6203720423958703, 1.6203720423958703, 48.80559691589076,
     73.20839537383614),
    (14.786837532741226, 2.9190566092755206, 13.231531984921657, 20.624950751292268,
     61.8748522538768),
]


@pytest.mark.parametrize("case", ROUNDING_PAIRS)
@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("far", [False, True])
@pytest.mark.parametrize("par", [False, True])
def test_the_hashed_grid_lists_pairs_whose_cells_round_apart(case, axis, far, par):
    """A pair within reach is listed though its cells round two apart: on the dense grid
    and on the hashed one (``far``: a vehicle far away makes the box too large; a fast
    pair always takes it), as all pairs list it. A third vehicle with the slow skin sets
    the cells' side."""
    ds, slow, pair_skin, xi, xj = case
    S = np.zeros((3, 6))
    S[0, axis] = xi
    S[1, axis] = xj
    S[2, axis] = 1e6 if far else -200.0
    skin = np.array([pair_skin, pair_skin, slow])
    radii = np.full(3, 0.5)
    active = np.ones(3, dtype=bool)
    e = xi - xj
    reach = ds + pair_skin + pair_skin
    cell = ds + 2.0 * slow
    assert e * e < reach * reach
    apart = abs(math.floor(xi * (1.0 / cell)) - math.floor(xj * (1.0 / cell)))
    assert apart == (3 if pair_skin > slow else 2)
    start, rows, dense = lists_of(S, active, skin, radii, ds * ds, par)
    assert dense == (not far and pair_skin == slow)
    assert rows[:, 0].tolist() == [1.0, 0.0] and start.tolist() == [0, 1, 2, 2]
    want_start, want = brute_force_lists(S, active, skin, radii, ds * ds)
    np.testing.assert_array_equal(start, want_start)
    np.testing.assert_array_equal(rows.view(np.uint64), want.view(np.uint64))


def test_the_displacement_the_skin_is_held_against_is_the_farthest_stage_point():
    """A stage point's displacement (``_displaced``, also the step's end's in ``run``): the
    largest squared distance so far of each active vehicle from where its list was built,
    in all three axes, a NaN point left out; an inactive vehicle stays where it is."""
    rng = np.random.default_rng(5)
    n = 9
    S = rng.normal(size=(n, 6))
    D = rng.normal(size=(n, 6))
    LB = S[:, :3] + rng.normal(scale=0.1, size=(n, 3))
    D[2, 1] = np.nan  # a stage point that is not finite
    D[6] = [0.0, 0.0, 3.0, 0.0, 0.0, 0.0]  # along z alone
    LB[6] = S[6, :3]
    active = np.ones(n, dtype=bool)
    active[4] = False
    disp = np.zeros(n)
    disp[5] = 100.0  # further before
    out = np.empty((n, 6))
    K._stage_point(S, D, 0.5, active, out, LB, disp)
    moved = S + 0.5 * D
    np.testing.assert_array_equal(out, np.where(active[:, None], moved, S))
    e = moved[:, :3] - LB
    d2 = e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2]
    expected = np.where(active & (d2 > 0.0), d2, 0.0)
    expected[5] = 100.0
    np.testing.assert_array_equal(disp, expected)
    assert disp[6] == 2.25 and disp[2] == 0.0 and disp[4] == 0.0


def test_the_step_end_is_rk4_with_its_length_and_displacement():
    """The step's end (``_step_range``, written by the last stage's region): RK4's sum for
    the active vehicles, ``finite`` where all six are, and for those the step's length (what
    the guard holds against the room) and its displacement from where the lists were built
    (taken into ``disp`` beside the stage points'); an inactive vehicle stays where it is,
    and a step that is not finite writes neither."""
    rng = np.random.default_rng(6)
    n = 9
    S, K1, K2, K3, K4 = (rng.normal(size=(n, 6)) for _ in range(5))
    K3[2, 4] = np.nan  # a step that is not finite
    LB = S[:, :3] + rng.normal(scale=0.1, size=(n, 3))
    active = np.ones(n, dtype=bool)
    active[4] = False
    disp = rng.uniform(0.0, 1e-6, n)  # the stage points' so far, nearer than the end
    disp[7] = 100.0  # a stage point further before
    before = disp.copy()
    obs = np.full((n, K.N_OBS), -1.0)
    NEW = np.empty((n, 6))
    finite = np.zeros(n, dtype=bool)
    h = 0.01
    K._step_range(0, n, S, K1, K2, K3, K4, h, active, NEW, finite, obs, LB, disp)
    rk4 = S + h / 6.0 * (K1 + 2.0 * K2 + 2.0 * K3 + K4)
    np.testing.assert_array_equal(NEW[active], rk4[active])
    np.testing.assert_array_equal(NEW[4], S[4])
    assert finite.tolist() == [i != 2 for i in range(n)]
    took = active & finite
    e = rk4[:, :3] - S[:, :3]
    np.testing.assert_array_equal(obs[took, K.O_LENGTH],
                                  np.sqrt(e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1]
                                          + e[:, 2] * e[:, 2])[took])
    assert obs[2, K.O_LENGTH] == -1.0 and obs[4, K.O_LENGTH] == -1.0
    e = rk4[:, :3] - LB
    d2 = e[:, 0] * e[:, 0] + e[:, 1] * e[:, 1] + e[:, 2] * e[:, 2]
    np.testing.assert_array_equal(disp, np.where(took, np.maximum(before, d2), before))
    assert disp[7] == 100.0 and disp[2] == before[2] and disp[4] == before[4]
    assert (disp[took] > before[took]).sum() == took.sum() - 1  # all but vehicle 7's grew
    # A range is its vehicles alone (the chunks of the parallel region).
    again = np.full(n, 0.0)
    NEW2 = np.full((n, 6), 7.0)
    K._step_range(3, 6, S, K1, K2, K3, K4, h, active, NEW2, finite, obs, LB, again)
    np.testing.assert_array_equal(NEW2[3:6], NEW[3:6])
    assert (NEW2[:3] == 7.0).all() and (NEW2[6:] == 7.0).all()
    assert (again[:3] == 0.0).all() and (again[6:] == 0.0).all()


def test_coordination_none_is_the_single_vehicle_field_bit_for_bit():
    rng = np.random.default_rng(4)
    f, P = clustered_fleet(rng, 5, coordination="none")
    S = random_states(rng, f, P)
    obs, _, _ = observed(f, S)
    for i, v in enumerate(f.vehicles):
        sc = dn.Scenario(f.world, Pose(S[i, :3], S[i, 3:]), v.goal, vehicle_radius=v.radius,
                         k=f.k, eps=f.eps, k_u=f.k_u, k_z=f.k_z, k_phi=f.k_phi)
        from dipolarnav.engines._simulate import _pack
        params, obstacles = _pack(sc)
        V = dn.engines._kernel.potential_gradient(*S[i, :3], params, obstacles)[0]
        assert obs[i, K.O_U + 4] == V


@pytest.mark.parametrize("law", ["paper", "settling_bank"])
def test_the_law_of_a_lane_block_is_vectorised_and_each_lane_its_own(law):
    """The law's loop over a lane block compiles to packed (SIMD) arithmetic, and a lane's
    results are the same bits in a block of 64 as alone (so neither the blocks nor the
    threads' chunks change a run)."""
    rng = np.random.default_rng(5)
    f, _ = clustered_fleet(rng, 3, law=law, max_rates=(0.9, 0.8, 0.7))
    tag = fleet_tag(f)
    Z = np.zeros(K.N_W * K.LANES)
    rows = Z.reshape(K.N_W, K.LANES)
    rows[K.W_A1:K.W_A3 + 1] = rng.uniform(-7.0, 7.0, (3, K.LANES))
    rows[K.W_GX:K.W_GZ + 1] = rng.normal(size=(3, K.LANES)) * 10.0 ** rng.uniform(-8, 3, K.LANES)
    rows[K.W_SIDE] = rng.choice([-1.0, 1.0], K.LANES)
    rows[K.W_F1] = rng.uniform(0.0, 5.0, K.LANES)
    rows[K.W_KP1:K.W_KP3 + 1] = rng.uniform(0.5, 3.0, (3, K.LANES))
    rows[K.W_MR1:K.W_MR3 + 1] = rng.uniform(0.2, 2.0, (3, K.LANES))
    rows[K.W_LEVEL] = 0.1
    rows[K.W_GOAL_BANK] = rng.uniform(-1.0, 1.0, K.LANES)
    rows[K.W_GX, 7] = math.nan  # a lane outside free space
    block = Z.copy()
    K._law_lanes(K.LANES, block, tag)
    K._yaw_lanes(K.LANES, block)
    out = block.reshape(K.N_W, K.LANES)
    assert np.isnan(out[K.W_D:K.W_D + 3, 7]).all()
    assert np.isfinite(np.delete(out[K.W_D:], 7, axis=1)).all()
    for v in (0, 7, 33, 63):
        alone = np.zeros_like(Z).reshape(K.N_W, K.LANES)
        alone[:, 0] = rows[:, v]
        alone = alone.ravel()
        K._law_lanes(1, alone, tag)
        K._yaw_lanes(1, alone)
        np.testing.assert_array_equal(alone.reshape(K.N_W, K.LANES)[:, 0], out[:, v])
    fresh = numba.njit(error_model="numpy")(K._law_lanes.py_func)
    fresh(K.LANES, Z.copy(), tag)
    asm = "\n".join(fresh.inspect_asm().values())
    packed = re.findall(r"\bv(?:mul|add|sub|div)pd\s[^\n]*%[yz]mm", asm)
    assert len(packed) >= 50, f"{len(packed)} packed operations"


def _calls(function, *args) -> set[str]:
    """The functions a fresh compile of ``function`` (its Python source, nothing cached) calls
    at ``args``, by their Numba-mangled names."""
    fresh = numba.njit(error_model="numpy")(function.py_func)
    fresh(*args)
    ir = "\n".join(fresh.inspect_llvm().values())
    return set(re.findall(r"call [^\n]*?@\"?([A-Za-z0-9_.$]+)", ir))


def test_the_per_vehicle_pieces_of_the_passes_are_inlined_into_their_loops():
    """A stage's lane, the observation's rest and closest neighbours and a vehicle's contacts
    are no calls in their loops (as calls each passed its arrays and results through memory:
    13% of a fleet step, docs/speed.md), and the lists' scan is (inlined, it was no
    faster)."""
    rng = np.random.default_rng(3)
    f, _ = clustered_fleet(rng, 6)
    obs, K1, loop = observed(f)
    n = f.n
    Z = loop.lanes[0]

    def named(calls, name):  # Numba mangles a name as its length and the name
        return any(f"{len(name)}{name}" in c for c in calls)

    field = _calls(K._field_block, 0, n, loop.S, loop.active, loop.P, loop.obstacles,
                   loop.radii, loop.fl, loop.nbr_start, loop.nbr, Z, None, None)
    assert named(field, "_gradient_lane")  # (the check sees calls)
    assert not named(field, "_terms_lane") and not named(field, "_vehicle_terms")
    # The observation's (its closest neighbours taken while the terms' rows are at hand).
    field = _calls(K._field_block, 0, n, loop.S, loop.active, loop.P, loop.obstacles,
                   loop.radii, loop.fl, loop.nbr_start, loop.nbr, Z, obs, loop.bits)
    assert named(field, "_gradient_lane")
    assert not named(field, "_terms_lane") and not named(field, "_vehicle_terms")
    assert not named(field, "_closest_in_rows") and not named(field, "_closest")
    observe = _calls(K._observe_lanes, 0, n, loop.S, loop.active, K1, loop.P, loop.obstacles,
                     loop.radii, loop.fl, loop.nbr_start, loop.nbr, obs, loop.bits, Z,
                     loop.law)
    assert named(observe, "_field_block")
    assert not named(observe, "_observe_rest") and not named(observe, "static_clearance")
    NEW = loop.S.copy()
    contacts = _calls(K._contacts_range, 0, n, loop.S, NEW, loop.finite, loop.active,
                      loop.present, loop.radii, loop.P, loop.obstacles, loop.nbr_start,
                      loop.nbr, loop.fl, loop.hits, loop.disp, obs, K1, K1, K1, 0.01, 0.0,
                      1.0)
    assert named(contacts, "_broken_contact")
    assert not named(contacts, "_contacts_of") and not named(contacts, "_contact_one")
    assert not named(contacts, "_segment_gap")
    lists = _calls(K._fill_lists_once, loop.S, loop.active, loop.skin, 0.0, 10.0, 0.05,
                   loop.radii, loop.fl, loop.grid[0], loop.items, loop.cells,
                   loop.nbr_start.copy(), loop.nbr.copy(), loop.grid[1].copy(),
                   np.zeros(n + 1, dtype=np.int64))
    assert named(lists, "_list_scan")


@FAST
@given(st.integers(0, 2**32 - 1), st.integers(2, 70), st.sampled_from([1.0, 2.0, 4.0, 8.0]),
       st.sampled_from(["paper", "settling_bank"]), st.booleans(), st.booleans())
def test_the_field_in_lane_blocks_is_the_field_of_one_vehicle_bit_for_bit(seed, n, k, law,
                                                                          coordinated, bounded):
    """For k = 1, 2, 4, 8 the static field is taken in lane blocks (vectorised) and the lanes
    it cannot take (contact, the log form, products out of range) by field_gradient: every
    value the observation gives is the per-vehicle path's, bit for bit. Clustered fleets
    with obstacles, some vehicles inactive, some in contact or near the sensing sphere; free,
    or with speed and rate bounds, the linear speed term and the approach rate (run-time
    inputs of the lanes)."""
    rng = np.random.default_rng(seed)
    limits = (dict(max_speed=2.0, max_rates=(0.9, 0.8, 0.7), k_l=0.3, approach_rate=0.4)
              if bounded else {})
    f, P = clustered_fleet(rng, n, law=law, k=k, m=3, spread=6.0 + n / 4,
                           coordination="decentralized" if coordinated else "none", **limits)
    S = random_states(rng, f, P)
    if n > 3:  # two vehicles in contact, one on the other's sensing sphere
        S[1, :3] = S[0, :3] + [f.radii[0] + f.radii[1] - 1e-9, 0.0, 0.0]
        S[3, :3] = S[2, :3] + [0.0, f.sensing_radius, 0.0]
    obs, K1, loop = observed(f, S)
    assert loop.fl[K.F_VECTOR_K] == k
    loop.active[rng.random(n) < 0.2] = False
    results = []
    for vector_k in (k, 0.0):
        loop.fl[K.F_VECTOR_K] = vector_k
        K1 = np.full((n, 6), -1.0)
        loop.obs[:] = 0.0
        K.observe_serial(loop.S, loop.active, K1, loop.P, loop.obstacles, loop.radii, loop.fl,
                         loop.nbr_start, loop.nbr, loop.obs, loop.bits, loop.lanes, loop.law)
        K2 = np.full((n, 6), -1.0)
        K.stage_serial(loop.S, loop.active, K2, loop.P, loop.obstacles, loop.radii, loop.fl,
                       loop.nbr_start, loop.nbr, loop.lanes, loop.law)
        results.append((K1, K2, loop.obs.copy()))
    for a, b in zip(*results, strict=True):
        np.testing.assert_array_equal(a, b)


# -- whole runs ---------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "limits"), [
    (1, {}), (2, {}), (3, {}),
    (4, dict(approach_rate=0.3, k_l=0.1, max_speed=8.0)),
])
def test_short_runs_match_the_reference(seed, limits):
    """150 plain RK4 steps of a clustered fleet (conflicts from the start): every state to
    round-off, the same statuses, gaps and conflicts; also with the speed bound, the linear
    term and the approach rate."""
    rng = np.random.default_rng(seed)
    f, P = clustered_fleet(rng, 5, duration=1.5, k_u=0.05, **limits)
    a = simulate_fleet(f, refine_steps=False, until_all_arrived=False, progress=False)
    b = simulate_fleet(f, engine="reference", until_all_arrived=False)
    assert a.status == b.status
    np.testing.assert_allclose(a.states, b.states, rtol=1e-8, atol=1e-8)
    np.testing.assert_array_equal(a.active, b.active)
    assert a.metrics["conflicts"] == b.metrics["conflicts"]
    assert a.metrics["min_separation"] == pytest.approx(b.metrics["min_separation"], rel=1e-9)
    assert a.metrics["min_separation_pair"] == b.metrics["min_separation_pair"]
    for va, vb in zip(a.vehicles, b.vehicles, strict=True):
        assert va["path_length"] == pytest.approx(vb["path_length"], rel=1e-8)
        assert va["min_clearance"] == pytest.approx(vb["min_clearance"], rel=1e-9)
        assert va["rms_w2"] == pytest.approx(vb["rms_w2"], rel=1e-6, abs=1e-12)
    np.testing.assert_allclose(a.separation, b.separation, rtol=1e-9)


@pytest.mark.parametrize("law", ["paper", "body_rate"])
def test_a_fleet_of_one_is_simulate(law):
    """The paper's scenario as a fleet of one against simulate() with plain RK4 steps: bit
    for bit for a law without a vector form (the fleet's field, law and loop are the single
    vehicle's), to round-off for one with it (the fleet takes the law in lane blocks with
    the vector atan2, sin and cos, within 2 ulps of the C library's)."""
    sc = dn.scenarios.paper().replace(duration=60.0, law=law)
    one = Scenario.of_one(sc)
    exact = law == "body_rate"
    for every in (1, 7):
        a = simulate_fleet(one, refine_steps=False, record_every=every, progress=False)
        b = dn.simulate(sc, locate_switches=False, refine_steps=False, record_every=every,
                        progress=False)
        np.testing.assert_array_equal(a.t, b.t)
        if exact:
            np.testing.assert_array_equal(a.states[:, 0], b.states)
            np.testing.assert_array_equal(a.commands[:, 0], b.commands)
            np.testing.assert_array_equal(a.potential[:, 0], b.potential)
        else:  # measured: 3e-13 in the states, 6e-12 in the commands after 60 s
            np.testing.assert_allclose(a.states[:, 0], b.states, rtol=0, atol=1e-10)
            np.testing.assert_allclose(a.commands[:, 0], b.commands, rtol=0, atol=1e-9)
            np.testing.assert_allclose(a.potential[:, 0], b.potential, rtol=0, atol=1e-14)
    v = a.vehicles[0]
    if exact:
        assert v["path_length"] == b.metrics["path_length"]
        assert v["min_clearance"] == b.metrics["min_clearance"]
    else:
        assert v["path_length"] == pytest.approx(b.metrics["path_length"], rel=1e-12)
        assert v["min_clearance"] == pytest.approx(b.metrics["min_clearance"], rel=1e-12)
    assert a.status[0].value == b.status.value == "timeout"


def test_a_vehicle_beyond_the_sensing_radius_changes_nothing():
    """Adding a vehicle that never comes within d_s of the others: their runs are
    bit-identical."""
    rng = np.random.default_rng(7)
    f, _ = clustered_fleet(rng, 4, duration=1.0, R=200.0, m=0)
    far = Vehicle(Pose((150.0, 0, 0), (0, 0, math.pi / 2)),
                       Pose((150.0, 30.0, 0), (0, 0, math.pi / 2)))
    g = f.replace(vehicles=f.vehicles + (far,))
    a = simulate_fleet(f, until_all_arrived=False, progress=False)
    b = simulate_fleet(g, until_all_arrived=False, progress=False)
    assert b.vehicles[4]["min_separation"] == math.inf
    np.testing.assert_array_equal(a.states, b.states[:, :4])
    np.testing.assert_array_equal(a.commands, b.commands[:, :4])


def test_two_threads_give_the_same_run_bit_for_bit():
    f = fleet.antipodal(70, 60.0, duration=1.0)
    one = simulate_fleet(f, threads=1, until_all_arrived=False, progress=False)
    two = simulate_fleet(f, threads=2, until_all_arrived=False, progress=False)
    assert one.metrics["threads"] == 1 and two.metrics["threads"] == min(
        2, __import__("numba").config.NUMBA_NUM_THREADS)
    np.testing.assert_array_equal(one.states, two.states)
    assert one.metrics["conflicts"] == two.metrics["conflicts"]
    # Everything else the engine hands over too: each vehicle's metrics are taken in the
    # observation's parallel region, the fleet's in index order after it.
    raws = [E.compiled_raw(f, threads=t, until_all_arrived=False, progress=False)
            for t in (1, 2)]
    for key, a in raws[0].items():
        b = raws[1][key]
        if key in ("wall_time", "threads"):
            continue
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b, err_msg=key)
        else:
            assert a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b)), key


def test_a_symmetric_swap_stays_symmetric():
    """Six vehicles on a circle (see the reference's test of the same name: to round-off,
    until the first switch of the law; the bank left out)."""
    n = 6
    f = fleet.antipodal(n, 30.0, layout="circle", duration=1.3, **PAPER_LAW)
    run = simulate_fleet(f, refine_steps=False, until_all_arrived=False, progress=False)
    states = run.states
    assert run.metrics["conflicts"] == n
    a = 2 * math.pi / n
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    for i in range(n):
        j = (i + 1) % n
        np.testing.assert_allclose(states[:, i, :2] @ rot.T, states[:, j, :2], rtol=0,
                                   atol=1e-12)
        np.testing.assert_allclose(states[:, j, 4], states[:, i, 4], rtol=0, atol=1e-12)


# -- statuses -----------------------------------------------------------------------------------


def head_on(**options) -> Scenario:
    x, back = fleet.chord_attitude([1.0, 0, 0]), fleet.chord_attitude([-1.0, 0, 0])
    vehicles = (Vehicle(Pose((-30.0, 0, 0), x), Pose((30.0, 0, 0), x)),
                Vehicle(Pose((30.0, 0, 0), back), Pose((-30.0, 0, 0), back)),
                Vehicle(Pose((0, 80.0, 0), fleet.chord_attitude([0, 1.0, 0])),
                             Pose((0, 100.0, 0), fleet.chord_attitude([0, 1.0, 0]))))
    return Scenario(World(150.0), vehicles, **options)


def test_a_collision_ends_both_runs_names_the_pair_and_is_the_outcome():
    f = head_on(coordination="none", duration=6.0)
    run = simulate_fleet(f, progress=False)
    ref = simulate_fleet(f, engine="reference")
    assert run.status[:2] == (Status.COLLIDED, Status.COLLIDED) == ref.status[:2]
    assert [v["contact"] for v in run.vehicles[:2]] == ["vehicle 1", "vehicle 0"]
    assert run.metrics["collisions"][0][:2] == [0, 1] and run.metrics["n_collisions"] == 1
    assert run.outcome is FleetOutcome.COLLISION and not run.success
    assert run.metrics["min_separation"] <= 0 and run.metrics["min_separation_pair"] == [0, 1]
    assert run.status[2] is Status.TIMEOUT and run.vehicles[2]["contact"] is None
    assert run.vehicles[0]["end_time"] == run.metrics["collisions"][0][2]
    assert not run.active[-1, 0] and run.active[-1, 2]
    assert np.isnan(run.commands[-1, 0]).all() and np.isfinite(run.commands[-1, 2]).all()
    assert "collision" in run.message and "vehicles: 2 collided, 1 timeout" in run.message
    # Coordinated, the same pair passes.
    passed = simulate_fleet(f.replace(coordination="decentralized", duration=3.0),
                            progress=False)
    assert not passed.metrics["collisions"] and passed.metrics["min_separation"] > 5


@pytest.mark.parametrize(("obstacles", "start", "goal", "k_u", "status", "contact"), [
    ((), (0.0, 0, 0), (20.0, 0, 0), 20.0, Status.LEFT_WORKSPACE, "boundary"),
    ((Sphere((0.0, 0.0, 0.0), 3.0),), (15.0, 0, 0), (-15.0, 0, 0), 5.0, Status.COLLIDED,
     "obstacle 0"),
])
def test_a_step_out_of_free_space_is_a_contact_as_in_the_reference(obstacles, start, goal, k_u,
                                                                  status, contact):
    attitude = fleet.chord_attitude(np.subtract(goal, start))
    vehicles = (Vehicle(Pose(start, attitude), Pose(goal, attitude)),
                Vehicle(Pose((0, 25.0, 0)), Pose((0, 25.0, 0))))
    f = Scenario(World(30.0, obstacles), vehicles, k_u=k_u, duration=0.05, **PAPER_LAW)
    run = simulate_fleet(f, refine_steps=False, until_all_arrived=False, progress=False)
    assert run.status[0] is status and run.vehicles[0]["contact"] == contact
    assert run.vehicles[0]["end_time"] == 0.01 and np.all(np.isfinite(run.states))
    assert run.status[1] is Status.REACHED
    # Its smallest clearance is the contact's (<= 0), to what it touched, on both engines
    # (it stops at its step's start, in free space: the states' clearances are all > 0).
    ref = simulate_fleet(f, engine="reference", until_all_arrived=False)
    for one in (run.vehicles[0], ref.vehicles[0]):
        assert one["min_clearance"] <= 0 and one["min_clearance_to"] == contact
    assert run.vehicles[0]["min_clearance"] == pytest.approx(ref.vehicles[0]["min_clearance"],
                                                             rel=1e-12)
    # Guarded steps shorten those steps instead: the vehicle does not jump out.
    guarded = simulate_fleet(f, until_all_arrived=False, progress=False)
    assert guarded.metrics["refined_steps"] > 0
    assert guarded.status[0] not in (Status.COLLIDED, Status.LEFT_WORKSPACE)


def test_a_vehicle_that_touched_a_vehicle_and_the_world_in_one_step_has_the_worlds_gap():
    """Vehicle 0's straight step goes through vehicle 1 (gap -3.5) and obstacle 0 (gap -2):
    its contact is the vehicle (the smaller gap), and its min_clearance the obstacle's gap
    (<= 0, as the row's description says of a vehicle that touched the world), in the
    kernel's contacts and resolve and in the reference's contacts."""
    from dipolarnav.engines._fleet_reference import _contacts

    world = World(60.0, (Sphere((0.0, 0.0, 0.0), 1.0),))
    f = Scenario(world, (Vehicle(Pose((15.0, 0.0, 0.0)), Pose((-15.0, 0.0, 0.0))),
                         Vehicle(Pose((7.0, 0.0, 0.0)), Pose((7.0, 20.0, 0.0)), radius=2.5)),
                 coordination="none")
    obs, _, loop = observed(f)
    NEW = loop.S.copy()
    NEW[0, 0] = -10.0
    end = NEW[:, :3].copy()  # (_resolve puts a vehicle that touched back at its start)
    moves = np.linalg.norm(NEW[:, :3] - loop.S[:, :3], axis=1)
    K.contacts_serial(loop.S, NEW, loop.finite, loop.active, loop.present, f.radii, loop.P,
                      loop.obstacles, loop.nbr_start, loop.nbr, loop.fl, loop.hits, moves, obs,
                      NEW, NEW, NEW, 0.01, math.nan, math.inf)
    assert loop.hits[:, :3].tolist() == [[K.HIT_VEHICLE, 1, -3.5], [K.HIT_VEHICLE, 0, -3.5]]
    K._resolve(f.n, loop.S, NEW, loop.finite, loop.active, loop.present, obs, loop.acc,
               loop.facc, loop.hits, loop.collisions, 0.01)
    assert loop.acc[:, K.A_KIND].tolist() == [K.HIT_VEHICLE] * 2
    assert loop.acc[:, K.A_MIN_SEP].tolist() == [-3.5, -3.5]
    assert loop.acc[0, K.A_MIN_CLEAR] == pytest.approx(-2.0, abs=1e-12)
    assert loop.acc[0, K.A_MIN_CLEAR_TO] == 0
    assert loop.acc[1, K.A_MIN_CLEAR] == math.inf  # it met no obstacle: its states' say
    # The reference: the vehicle's contact, and the world's beside it.
    hits = _contacts(_FleetConstants(f), loop.S[:, :3], end, np.ones(2, dtype=bool))
    assert [h[:3] for h in hits] == [(0, "vehicle 1", -3.5), (1, "vehicle 0", -3.5)]
    assert hits[0][3] == (pytest.approx(-2.0, abs=1e-12), 0)
    assert hits[1][3] is None


def test_a_step_out_of_free_space_into_a_vehicle_and_the_boundary_takes_both_gaps():
    """Vehicle 0's step leaves free space; the first point along its velocity that touches
    (29.4, spaced 4.9) is 1.5 into vehicle 1 (hovering at its goal, 0.1 from the boundary)
    and 0.4 beyond the boundary: on both engines it collided with vehicle 1 and its
    min_clearance is the boundary's -0.4 (it read 29, its start's, before)."""
    attitude = fleet.chord_attitude((20.0, 0.0, 0.0))
    vehicles = (Vehicle(Pose((0.0, 0, 0), attitude), Pose((20.0, 0, 0), attitude)),
                Vehicle(Pose((28.0, 0, 0)), Pose((28.0, 0, 0)), radius=1.9))
    f = Scenario(World(30.0, ()), vehicles, k_u=39.2, duration=0.05, coordination="none",
                 **PAPER_LAW)
    run = simulate_fleet(f, refine_steps=False, until_all_arrived=False, progress=False)
    ref = simulate_fleet(f, engine="reference", until_all_arrived=False)
    for one in (run, ref):
        assert one.status == (Status.COLLIDED, Status.COLLIDED)
        first = one.vehicles[0]
        assert first["contact"] == "vehicle 1" and first["end_time"] == 0.01
        assert first["min_separation"] == pytest.approx(-1.5, abs=1e-9)
        assert first["min_clearance"] == pytest.approx(-0.4, abs=1e-9)
        assert first["min_clearance_to"] == "boundary"
        # Vehicle 1 touched no boundary: its states' clearance.
        assert one.vehicles[1]["min_clearance"] == pytest.approx(0.1, abs=1e-12)
    assert run.vehicles[0]["min_clearance"] == ref.vehicles[0]["min_clearance"]


def test_all_reached_is_the_outcome_with_makespan_and_sum_of_arrival_times():
    """Both arrive in the same step, symmetrically, and are at their goals at the end (with
    the default tolerance of 1 the first to arrive is pushed off: ``left_goal``)."""
    run = simulate_fleet(fleet.antipodal(2, 20.0, position_tolerance=3.0), progress=False)
    assert run.outcome is FleetOutcome.ALL_REACHED and run.success
    arrivals = [v["time_to_goal"] for v in run.vehicles]
    assert run.metrics["makespan"] == max(arrivals) == run.t[-1]
    assert run.metrics["sum_of_arrival_times"] == pytest.approx(sum(arrivals))


def test_timeout_and_a_stalled_vehicle():
    run = simulate_fleet(fleet.antipodal(2, 60.0), duration=2.0, progress=False)
    assert run.outcome is FleetOutcome.TIMEOUT and run.status == (Status.TIMEOUT,) * 2
    assert run.metrics["makespan"] is None


def test_deadlock_ends_the_run_with_the_stalled_vehicles():
    """Vehicle 0's goal lies 3 beyond vehicle 1's, and vehicle 1 sits at its own goal: 1
    gives way only so far (its goal pulls it back), 0 hovers 13 short of its goal, and
    with nobody else on its way the fleet jams after one stall window (5 s) of no progress;
    with ``stop_on_deadlock`` the run ends there, a deadlock. The reference engine finds the same."""
    a = fleet.chord_attitude([1.0, 0, 0])
    vehicles = (Vehicle(Pose((-40.0, 0, 0), a), Pose((3.0, 0, 0), a)),
                Vehicle(Pose((0.5, 0.0, 0), a), Pose((0.0, 0, 0), a)))
    # X = 0.5 (the first design's): with X = "auto" vehicle 1 would not give way to a neighbour
    # parked 3 from its goal.
    f = Scenario(World(150.0), vehicles, stall_window=5.0, duration=100.0,
                      position_tolerance=0.5, X=0.5, **PAPER_LAW)
    stopped = simulate_fleet(f, stop_on_deadlock=True, progress=False)
    assert stopped.outcome is FleetOutcome.DEADLOCK and stopped.metrics["deadlock"]
    # Vehicle 1 arrived at the start and was pushed off its goal: left_goal.
    assert stopped.status == (Status.STALLED, Status.LEFT_GOAL)
    assert stopped.vehicles[1]["time_to_goal"] == 0.0
    assert stopped.vehicles[1]["final_position_error"] > 0.5
    assert 10.0 < stopped.t[-1] == stopped.metrics["jam_time"] < 30.0
    assert "deadlock" in stopped.message
    assert stopped.vehicles[0]["final_position_error"] > 5.0
    # Flown on, vehicle 0 never gets there; whether the last window showed progress (its
    # hovering is chaotic: round-off decides) says deadlock or timeout, and the statuses agree.
    run = simulate_fleet(f, progress=False)
    assert run.t[-1] == 100.0 and run.metrics["jam_time"] == stopped.metrics["jam_time"]
    assert run.status[0] in (Status.STALLED, Status.TIMEOUT)
    assert run.metrics["deadlock"] == (run.outcome is FleetOutcome.DEADLOCK) \
        == (run.status[0] is Status.STALLED)
    assert run.trusted and run.metrics["max_step_to_clearance"] <= 0.5
    # Plain RK4 steps (the reference's, or the kernel's unguarded) jump: one step covers
    # 9 times the room it started from, vehicle 0 gets through, and the run is not trusted.
    for plain in (simulate_fleet(f, engine="reference"),
                  simulate_fleet(f, refine_steps=False, progress=False)):
        # (both arrive; vehicle 1, pushed aside on the way, may be off its goal at the end)
        assert plain.outcome in (FleetOutcome.ALL_REACHED, FleetOutcome.LEFT_GOAL)
        assert plain.metrics["reached"] + plain.metrics["left_goal"] == 2
        assert not plain.trusted
        assert plain.metrics["max_step_to_clearance"] > 5
        assert plain.metrics["step_check"].startswith("FAILED")


def test_the_step_limit_stops_the_vehicle():
    """4 from the boundary, a first step of 6.25: with the integrator's floor at one
    halving, 3.1 is still longer than half the clearance and the vehicle stops there, the
    step not taken (it stands still; with no vehicle flying any more, the run ends); with
    the default floor the step is halved and the run goes on. (A fleet whose other vehicles
    fly on: tests/test_fleet_failures.py.)"""
    attitude = fleet.chord_attitude([-1.0, 0, 0])
    vehicles = (Vehicle(Pose((25.0, 0, 0), attitude), Pose((0.0, 0, 0), attitude)),)
    f = Scenario(World(30.0), vehicles, k_u=1.0, duration=0.05, **PAPER_LAW)
    loop = E._FleetLoop(f, 1, False, False)
    loop.max_halvings = 1
    loop.advance(10)
    assert loop.code == K.NO_VEHICLE and loop.steps == 1 and not loop.active[0]
    traj = dn.results._fleet_run.build_trajectory(f, loop.raw(1))
    assert traj.status == (Status.STEP_LIMIT,) and traj.outcome is FleetOutcome.STEP_LIMIT
    np.testing.assert_array_equal(traj.states[-1, 0], vehicles[0].start.state)
    guarded = simulate_fleet(f, progress=False)
    assert guarded.metrics["refined_steps"] >= 1 and guarded.status == (Status.TIMEOUT,)


# -- the result --------------------------------------------------------------------------------


def test_the_result_table_files_and_repr(tmp_path):
    run = simulate_fleet(fleet.antipodal(3, 20.0, **PAPER_LAW), record_every=10, progress=False)
    table = run.table()
    assert table.splitlines()[0].split()[:2] == ["vehicle", "status"]
    assert "outcome" in table and len(table.splitlines()) > 3 + 3
    csv = run.to_csv(tmp_path / "fleet.csv").read_text().splitlines()
    assert csv[0] == "t,vehicle,active,x,y,z,bank,elevation,azimuth,u,w1,w2,w3,potential"
    assert len(csv) == 1 + len(run.t) * 3
    import pyarrow.parquet as pq

    table_pq = pq.read_table(run.to_parquet(tmp_path / "fleet.parquet"))
    assert table_pq.num_rows == len(run.t) * 3
    np.testing.assert_array_equal(table_pq.column("x").to_numpy(),
                                  run.states[..., 0].reshape(-1))
    import json

    summary = json.loads(run.to_json(tmp_path / "summary.json").read_text())
    # (Two of the three arrive first and are pushed off their goals by the last.)
    assert summary["outcome"] == "left_goal" and len(summary["vehicles"]) == 3
    assert set(summary) >= set(run.describe_metrics()["fleet"])
    assert set(summary["vehicles"][0]) == set(run.describe_metrics()["vehicle"])
    t, states = run
    assert states.shape == (len(t), 3, 6) and "left_goal" in repr(run)


def test_inputs_are_checked():
    f = fleet.antipodal(2, 20.0)
    with pytest.raises(TypeError, match="takes a Scenario, got str"):
        simulate_fleet("paper")
    for kwargs, key in [({"record_every": 0}, "record_every"), ({"engine": "gpu"}, "engine"),
                        ({"threads": 0}, "threads"), ({"duration": -1.0}, "duration")]:
        with pytest.raises(dn.ScenarioError, match=key):
            simulate_fleet(f, **kwargs)


def test_compiling_happens_before_the_timed_run():
    from numba.core import event

    f = fleet.antipodal(2, 20.0, duration=0.05)
    simulate_fleet(f, progress=False)

    class Count(event.Listener):
        n = 0

        def on_start(self, ev):
            Count.n += 1

        def on_end(self, ev):
            pass

    with event.install_listener("numba:compile", Count()):
        simulate_fleet(f, progress=False)
    assert Count.n == 0


def _same_fleet_runs(a, b) -> None:
    """Every array, status and metric of two fleet runs equal (NaN to NaN), wall times apart."""
    for name in ("t", "states", "commands", "potential", "active", "separation",
                 "separation_pair"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert a.status == b.status

    def assert_same(da, db, where):
        assert da.keys() == db.keys(), where
        for key in da:
            if "wall" in key:
                continue
            x, y = da[key], db[key]
            if isinstance(x, dict):
                assert_same(x, y, f"{where}.{key}")
            elif isinstance(x, list) and x and isinstance(x[0], dict):
                for k, (xa, ya) in enumerate(zip(x, y, strict=True)):
                    assert_same(xa, ya, f"{where}.{key}[{k}]")
            else:
                assert x == y or (isinstance(x, float) and math.isnan(x) and math.isnan(y)), \
                    (f"{where}.{key}", x, y)

    for k, (va, vb) in enumerate(zip(a.vehicles, b.vehicles, strict=True)):
        assert_same(va, vb, f"vehicles[{k}]")
    assert_same(a.metrics, b.metrics, "metrics")


def _crash_beside_a_neighbour() -> Scenario:
    """Vehicle 0 flies into an obstacle at its first step (unguarded), 13 units from
    vehicle 1, which holds it in its list: when it has left, the lists are built again."""
    x = fleet.chord_attitude([-1.0, 0, 0])
    vehicles = (Vehicle(Pose((15.0, 0, 0), x), Pose((-15.0, 0, 0), x)),
                Vehicle(Pose((8.0, 12.0, 0)), Pose((12.0, 16.0, 0))))
    return Scenario(World(30.0, (Sphere((0.0, 0.0, 0.0), 3.0),)), vehicles, k_u=5.0,
                         duration=0.5, **PAPER_LAW)


@pytest.mark.parametrize("steps", [1, 7, 64])
@pytest.mark.parametrize("case", ["collision", "crossing", "hover", "crash"])
def test_a_fleet_run_in_chunks_is_the_run_in_one_call(monkeypatch, case, steps):
    """A run advanced a few steps per call of the kernel (as for a progress bar, or to answer
    Ctrl-C) is the run in one call, bit for bit: each call stops right after a step and the
    next observes that state once (a call that stopped after observing it observed it twice,
    recorded it twice and wrote past the recording's end), with the same lists, also when a
    vehicle has just left the world."""
    fleets = {"collision": head_on(coordination="none", duration=6.0),
              "crossing": head_on(duration=4.0),
              # Both start next to their goals: they arrive and hover (guarded steps).
              "hover": two_vehicle_fleet((38.0, 0.0, 0.0), (-38.0, 10.0, 0.0),
                                         duration=3.0),
              "crash": _crash_beside_a_neighbour()}
    f = fleets[case]
    options = {"progress": False, "until_all_arrived": False, "refine_steps": case != "crash"}
    one = simulate_fleet(f, **options)
    monkeypatch.setattr(E, "_CHUNK_VEHICLE_STEPS", steps * f.n)
    chunked = simulate_fleet(f, **options)
    _same_fleet_runs(one, chunked)
    if case == "collision":
        assert chunked.metrics["n_collisions"] == 1
    if case == "crash":
        assert chunked.status[0] is Status.COLLIDED and chunked.status[1] is not Status.COLLIDED
        assert chunked.vehicles[0]["end_time"] == 0.01
