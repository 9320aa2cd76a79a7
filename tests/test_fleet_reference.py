"""The plain NumPy fleet reference: every vehicle's field, the law, the RK4 run, the scenario.

Independent references: central finite differences; the field typed out again in mpmath at 50
digits (the plain formula, no logarithms) and differentiated there; the single-vehicle
:class:`DipolarField` and the single-vehicle RK4 reference for a vehicle alone; the rotation
symmetry of a symmetric swap.
"""

from __future__ import annotations

import math

import mpmath as mp
import numpy as np
import pytest
from _worlds import EPS, HYPOTHESIS, PAPER_LAW, free_points, make_world
from hypothesis import assume, given
from hypothesis import strategies as st

from dipolarnav import (
    DipolarController,
    DipolarField,
    FreeSpaceError,
    Pose,
    Scenario,
    ScenarioError,
    Sphere,
    Status,
    Vehicle,
    World,
    fleet,
    worlds,
)
from dipolarnav.engines._reference import reference_states
from dipolarnav.fleet import fleet_field
from dipolarnav.kinematics import heading

# -- fleets for the tests -----------------------------------------------------------------------


def clustered_fleet(rng: np.random.Generator, n: int, *, R: float = 60.0, m: int = 2,
                    spread: float = 12.0, **options) -> tuple[Scenario, np.ndarray]:
    """``n`` vehicles of random radii within ``spread`` of one point (so most pairs are within
    the sensing radius 20), goals elsewhere; returns the fleet and the positions."""
    r = rng.uniform(0.3, 1.5, n)
    world = make_world(rng, R, m, float(r.max()))
    centre = free_points(rng, world, 2.0, 1, min_clearance=spread)[0]
    pts: list[np.ndarray] = []
    while len(pts) < n:
        p = centre + rng.uniform(-spread, spread, 3)
        i = len(pts)
        if world.distances(p, r[i]).min() > 0.05 and all(
                np.linalg.norm(p - q) > r[i] + r[j] + 0.05 for j, q in enumerate(pts)):
            pts.append(p)
    goals: list[np.ndarray] = []
    while len(goals) < n:
        i = len(goals)
        g = free_points(rng, world, r[i], 1, min_clearance=0.1)[0]
        if all(np.linalg.norm(g - q) > r[i] + r[j] for j, q in enumerate(goals)):
            goals.append(g)
    vehicles = tuple(Vehicle(Pose(pts[i], rng.uniform(-1, 1, 3)),
                                  Pose(goals[i], rng.uniform(-np.pi, np.pi, 3)), radius=r[i])
                     for i in range(n))
    return Scenario(world, vehicles, **options), np.array(pts)


@st.composite
def clustered_fleets(draw):
    n = draw(st.integers(2, 6))
    k = draw(st.floats(2.0, 6.0))
    seed = draw(st.integers(0, 2**32 - 1))
    return clustered_fleet(np.random.default_rng(seed), n, k=k)


def with_position(P: np.ndarray, i: int, p: np.ndarray) -> np.ndarray:
    Q = P.copy()
    Q[i] = p
    return Q


# -- mpmath: the field typed out again at 50 digits ---------------------------------------------

mp.mp.dps = 50


def mp_value(f: Scenario, P: list[list], i: int) -> mp.mpf:
    """``V_i`` from the plain formula (no logarithms), every vehicle but ``i`` a neighbour;
    ``P`` holds floats or mpf (converted exactly)."""
    v = f.vehicles[i]
    p = [mp.mpf(c) for c in P[i]]
    d = [a - mp.mpf(float(b)) for a, b in zip(p, v.goal.position, strict=True)]
    n = [mp.mpf(float(c)) for c in heading(v.goal.attitude)]
    gamma = mp.fsum(c * c for c in d)
    H = mp.mpf(f.eps) + mp.fsum(a * b for a, b in zip(n, d, strict=True)) ** 2
    G = mp.mpf(1)
    for o in f.world.obstacles:
        G *= mp.fsum((a - mp.mpf(float(c))) ** 2 for a, c in zip(p, o.center, strict=True)) \
            - (mp.mpf(v.radius) + mp.mpf(o.radius)) ** 2
    b0 = (mp.mpf(f.world.radius) - mp.mpf(v.radius)) ** 2 - mp.fsum(c * c for c in p)
    C = mp.mpf(1)
    for j, w in enumerate(f.vehicles):
        if j == i:
            continue
        reach2 = (mp.mpf(v.radius) + mp.mpf(w.radius)) ** 2
        x = (mp.fsum((a - mp.mpf(b)) ** 2 for a, b in zip(p, P[j], strict=True)) - reach2) \
            / (mp.mpf(f.sensing_radius) ** 2 - reach2)
        C *= 1 - (1 - x) ** 3 if x < 1 else mp.mpf(1)
    y = C / mp.mpf(f.cooperation_threshold)
    coop = mp.mpf(f.Y) * (1 - 3 * y**2 + 2 * y**3) if y < 1 else mp.mpf(0)
    A = gamma + coop
    k = mp.mpf(f.k)
    return A / (A**k + H * G * C * b0) ** (1 / k)


def mp_gradient(f: Scenario, P: np.ndarray, i: int) -> np.ndarray:
    """The gradient of :func:`mp_value` in ``p_i``, by mpmath's numerical differentiation
    at 50 digits (the function is C2 at the sensing sphere, so central steps are fine)."""
    rows = P.tolist()
    out = []
    for axis in range(3):
        def along(t, axis=axis):
            Q = [list(row) for row in rows]
            Q[i][axis] = mp.mpf(Q[i][axis]) + t
            return mp_value(f, Q, i)
        out.append(float(mp.diff(along, mp.mpf(0))))
    return np.array(out)


def assert_matches_mpmath(f: Scenario, P: np.ndarray, i: int, rtol: float = 1e-11):
    values = fleet_field(f, P)
    V, g = float(values.value[i]), values.gradient[i]
    V_mp = mp_value(f, P.tolist(), i)
    g_mp = mp_gradient(f, P, i)
    assert abs(V - float(V_mp)) <= rtol * float(V_mp) + 4 * EPS, (V, V_mp)
    assert np.linalg.norm(g - g_mp) <= rtol * np.linalg.norm(g_mp) + 1e-30, (g, g_mp)
    return values


OBSTACLES = (Sphere((0.0, 40.0, 10.0), 8.0),)


def two_vehicle_fleet(p0, p1, *, goal0=(40.0, 0.0, 0.0), goal1=(-40.0, 10.0, 0.0),
                      obstacles=OBSTACLES, **options) -> Scenario:
    vehicles = (Vehicle(Pose(p0, (0.1, 0.2, 0.3)), Pose(goal0, (0.0, 0.3, 1.0))),
                Vehicle(Pose(p1, (0.0, -0.2, 2.0)), Pose(goal1, (0.0, -0.1, -2.0))))
    return Scenario(World(100.0, obstacles), vehicles, **options)


# -- the field against mpmath and finite differences --------------------------------------------


def test_field_matches_mpmath_at_random_clusters():
    rng = np.random.default_rng(11)
    for _ in range(3):
        f, P = clustered_fleet(rng, 4, **PAPER_LAW)
        for i in range(f.n):
            assert_matches_mpmath(f, P, i)


@pytest.mark.parametrize("offset", [0.0, -1e-9, 1e-9, -1e-4, 1e-4],
                         ids=["on", "inside-1e-9", "outside-1e-9", "inside-1e-4", "outside-1e-4"])
def test_field_matches_mpmath_at_the_sensing_sphere(offset):
    """``|p_0 - p_1| = d_s`` exactly (``s/S = 1`` to the last bit), and just either side."""
    p0 = np.array([3.0, 4.0, 5.0])
    f = two_vehicle_fleet(p0, p0 + [20.0, 0.0, 0.0], **PAPER_LAW)
    P = np.array([p0, p0 + [20.0 + offset, 0.0, 0.0]])
    if offset == 0.0:
        s = float(np.sum((P[0] - P[1]) ** 2)) - 4.0
        assert s / (f.sensing_radius**2 - 4.0) == 1.0
    values = assert_matches_mpmath(f, P, 0)
    if offset >= 0:  # on or beyond the sphere: no influence at all
        assert values.C[0] == 1.0 and values.f[0] == 0.0
    else:  # inside: 1 - C = (1 - x)^3, below the rounding of 1 for 1e-9
        assert values.C[0] <= 1.0 and (offset > -1e-6 or values.C[0] < 1.0)


@pytest.mark.parametrize("gap", [1e-1, 1e-3, 1e-6])
def test_field_matches_mpmath_near_contact(gap):
    p0 = np.array([3.0, 4.0, 5.0])
    direction = np.array([2.0, -1.0, 2.0]) / 3.0
    P = np.array([p0, p0 + (2.0 + gap) * direction])
    f = two_vehicle_fleet(*P, **PAPER_LAW)
    # The relative accuracy is that of s_ij = |p_i - p_j|^2 - (r_i + r_j)^2 itself.
    values = assert_matches_mpmath(f, P, 0, rtol=1e-11 + 8 * EPS * 4 / (4 * gap))
    assert 1 - values.value[0] < 2 * gap  # V -> 1 at contact
    assert values.gradient[0] @ direction > 0  # uphill toward the neighbour


@pytest.mark.parametrize("distance", [2.5, 4.0, 6.0])
def test_field_matches_mpmath_at_the_goal_with_a_neighbour_close(distance):
    r"""At the goal :math:`\gamma = 0`: only the cooperation term makes the vehicle move
    (it acts while :math:`C_i < X`: here the neighbour is within 6.6 of the goal)."""
    goal = np.array([10.0, -5.0, 2.0])
    P = np.array([goal, goal + distance * np.array([0.0, 0.6, 0.8])])
    f = two_vehicle_fleet(*P, goal0=goal, **PAPER_LAW)
    values = assert_matches_mpmath(f, P, 0)
    assert values.f[0] > 0 and values.value[0] > 0
    assert np.linalg.norm(values.gradient[0]) > 0
    # Alone there, the vehicle would have V = 0 and no gradient.
    alone = f.replace(coordination="none")
    assert fleet_field(alone, P).value[0] == 0.0
    assert np.all(fleet_field(alone, P).gradient[0] == 0.0)
    # Farther away (C > X) the neighbour does not move the vehicle from its goal either.
    far = P.copy()
    far[1] = goal + 10.0 * np.array([0.0, 0.6, 0.8])
    values = fleet_field(f, far)
    assert values.C[0] > f.cooperation_threshold and values.f[0] == 0.0 and np.all(values.gradient[0] == 0.0)


@HYPOTHESIS
@given(clustered_fleets())
def test_gradient_against_central_finite_differences(case):
    f, P = case
    values = fleet_field(f, P)
    eye = np.eye(3)
    for i in range(f.n):
        gaps = [np.linalg.norm(P[i] - P[j]) - f.radii[i] - f.radii[j]
                for j in range(f.n) if j != i]
        L = min(min(gaps), f.world.distances(P[i], f.radii[i]).min(), 1.0)
        h = 1e-5 * L
        vp = np.array([fleet_field(f, with_position(P, i, P[i] + h * e)).value[i] for e in eye])
        vm = np.array([fleet_field(f, with_position(P, i, P[i] - h * e)).value[i] for e in eye])
        fd = (vp - vm) / (2 * h)
        g = values.gradient[i]
        floor = 8 * EPS / h
        assert np.linalg.norm(fd - g) <= 1e-6 * np.linalg.norm(g) + floor, (i, fd, g)


@HYPOTHESIS
@given(clustered_fleets())
def test_values_lie_in_the_unit_interval_and_the_parts_in_range(case):
    f, P = case
    values = fleet_field(f, P)
    assert np.all((values.value >= 0) & (values.value <= 1))
    assert np.all((values.C > 0) & (values.C <= 1))
    assert np.all((values.f >= 0) & (values.f <= f.Y))


# -- what a far vehicle, or no neighbour, changes ------------------------------------------------


@HYPOTHESIS
@given(clustered_fleets(), st.integers(0, 6))
def test_a_vehicle_beyond_the_sensing_radius_changes_nothing(case, where):
    """Bit-identical fields for the others, with and without a far vehicle (wherever it is
    in the order; X given: with X = "auto" the far vehicle's goal may change it)."""
    f, P = case
    f = f.replace(X=0.5)
    far = None
    rng = np.random.default_rng(where)
    for p in free_points(rng, f.world, 1.0, 200, min_clearance=0.5):
        if np.all(np.linalg.norm(P - p, axis=1) >= f.sensing_radius) and np.all(
                np.linalg.norm([v.goal.position for v in f.vehicles] - p, axis=1) > 3):
            far = p
            break
    assume(far is not None)  # else the cluster fills the world: nothing to place
    j = min(where, f.n)
    extra = Vehicle(Pose(far), Pose(far), radius=1.0)
    bigger = f.replace(vehicles=f.vehicles[:j] + (extra,) + f.vehicles[j:])
    with_far = fleet_field(bigger, np.insert(P, j, far, axis=0))
    without = fleet_field(f, P)
    keep = np.arange(bigger.n) != j
    assert np.array_equal(with_far.value[keep], without.value)
    assert np.array_equal(with_far.gradient[keep], without.gradient)
    assert with_far.C[j] == 1.0


@HYPOTHESIS
@given(st.integers(0, 2**32 - 1), st.floats(2.0, 6.0))
def test_with_no_neighbour_within_the_sensing_radius_the_field_is_the_single_vehicle_one(
        seed, k):
    rng = np.random.default_rng(seed)
    world = make_world(rng, 120.0, 3, 1.0)
    n = 4
    pts: list[np.ndarray] = []
    while len(pts) < n:  # spread out: every pair farther apart than d_s = 20
        p = free_points(rng, world, 1.0, 1, min_clearance=0.01)[0]
        if all(np.linalg.norm(p - q) >= 20.0 for q in pts):
            pts.append(p)
    goals = free_points(rng, world, 1.0, 40, min_clearance=0.1)
    goals = [g for g in goals if all(np.linalg.norm(g - q) > 2.0 for q in pts)]
    chosen: list[np.ndarray] = []
    for g in goals:
        if all(np.linalg.norm(g - q) > 2.0 for q in chosen):
            chosen.append(g)
    assume(len(chosen) >= n)
    vehicles = tuple(Vehicle(Pose(pts[i], (0, 0, 0)),
                                  Pose(chosen[i], rng.uniform(-np.pi, np.pi, 3)))
                     for i in range(n))
    f = Scenario(world, vehicles, k=k)
    values = fleet_field(f, np.array(pts))
    assert np.all(values.C == 1.0) and np.all(values.f == 0.0)
    for i, v in enumerate(vehicles):
        single = DipolarField(world, v.goal, vehicle_radius=v.radius, k=k, eps=f.eps)
        np.testing.assert_allclose(values.value[i], single.value(pts[i]), rtol=1e-13, atol=0)
        np.testing.assert_allclose(values.gradient[i], single.gradient(pts[i]), rtol=1e-12,
                                   atol=1e-14 * np.linalg.norm(single.gradient(pts[i])))


def test_coordination_none_ignores_every_other_vehicle():
    rng = np.random.default_rng(5)
    f, P = clustered_fleet(rng, 5, **PAPER_LAW)
    none = fleet_field(f.replace(coordination="none"), P)
    assert np.all(none.C == 1.0)
    for i, v in enumerate(f.vehicles):
        single = DipolarField(f.world, v.goal, vehicle_radius=v.radius, k=f.k, eps=f.eps)
        np.testing.assert_allclose(none.gradient[i], single.gradient(P[i]), rtol=1e-12)


@pytest.mark.parametrize("limits", [{}, dict(approach_rate=0.05, k_l=0.01, max_speed=5.0)])
def test_the_law_is_the_single_vehicle_law_on_each_vehicles_field(limits):
    """Spread-out vehicles (no neighbour within d_s): each vehicle's command is what
    DipolarController gives with its own field and gains (and the fleet's speed bounds)."""
    rng = np.random.default_rng(3)
    world = World(150.0)
    starts = np.array([[-60.0, 0, 0], [60.0, 0, 0], [0, 60.0, 0], [0, 0, 60.0]])
    vehicles = tuple(
        Vehicle(Pose(s, rng.uniform(-2, 2, 3)), Pose(-0.5 * s, rng.uniform(-2, 2, 3)),
                     k_u=[1e-3, None, 3e-3, None][i], k_phi=[None, 2.0, (1, 2, 3), None][i])
        for i, s in enumerate(starts))
    f = Scenario(world, vehicles, k_z=1e4, **{**PAPER_LAW, **limits})
    states = np.array([v.start.state for v in vehicles])
    commands = fleet.fleet_commands(f, states)
    for i, v in enumerate(vehicles):
        k_u, k_z, k_phi = f.gains(i)
        ctrl = DipolarController(DipolarField(world, v.goal, vehicle_radius=1.0, k=f.k,
                                              eps=f.eps), k_u=k_u, k_z=k_z, k_phi=k_phi,
                                 **limits)
        np.testing.assert_allclose(commands[i], ctrl.command(states[i]), rtol=1e-12,
                                   atol=1e-15)
    deriv = fleet.fleet_derivative(f, states, active=[True, False, True, True])
    assert np.all(deriv[1] == 0.0) and np.any(deriv[0] != 0.0)


def test_fleet_field_refuses_a_vehicle_outside_free_space():
    p0 = np.array([3.0, 4.0, 5.0])
    f = two_vehicle_fleet(p0, p0 + [5.0, 0, 0])
    with pytest.raises(FreeSpaceError, match=r"vehicles\[0\] .* touches vehicle 1"):
        fleet_field(f, np.array([p0, p0 + [1.5, 0, 0]]))
    with pytest.raises(FreeSpaceError, match=r"vehicles\[1\] .* touches obstacle 0"):
        fleet_field(f, np.array([p0, [0.0, 40.0, 3.0]]))
    # An inactive vehicle is no neighbour: the contact is not one.
    values = fleet_field(f, np.array([p0, p0 + [1.5, 0, 0]]), active=[True, False])
    assert values.C[0] == 1.0


# -- runs -----------------------------------------------------------------------------------------


def test_a_fleet_of_one_is_the_single_vehicle_reference():
    world = worlds.random_world(4)
    start = worlds.random_start(4, world)
    goal = Pose((5.0, -3.0, 2.0), (0.0, 0.2, 0.7))
    options = dict(k=4.0, eps=0.1, k_u=5e-3, k_z=2e4, k_phi=(8.0, 6.0, 4.0), time_step=0.01)
    single = Scenario(world, start, goal, vehicle_radius=1.5, **options)
    alone = Scenario(world, (Vehicle(start, goal, radius=1.5),), **options)
    expected = reference_states(single, 400)
    run = fleet.reference_fleet_run(alone, 400, until_all_arrived=False)
    assert run.states.shape == (401, 1, 6)
    np.testing.assert_allclose(run.states[:, 0], expected, rtol=1e-12, atol=1e-10)
    assert run.min_gap == math.inf and run.min_gap_pair is None and not run.conflicts


def test_a_symmetric_swap_stays_symmetric():
    """Six vehicles on a horizontal circle: rotating vehicle i's states by 60 degrees about
    the vertical gives vehicle i + 1's, while they close in on the centre (within the sensing
    radius of each other from 0.7 s on).

    Only to round-off, and only until the first switch of the discontinuous law (about 1.5 s
    here): there the vehicles, identical up to round-off, switch at different steps and the
    symmetry is lost by a jump of order ``dt`` times the jump of the law, not by growth of
    round-off. The bank is left out: its command is the angle of ``(w2, cos(phi2) w3)``,
    ill-conditioned while the heading is aligned (both rates round-off: a known behaviour of
    the law), and it feeds back into nothing else.
    """
    n = 6
    f = fleet.antipodal(n, 30.0, layout="circle", **PAPER_LAW)
    run = fleet.reference_fleet_run(f, 130, until_all_arrived=False)
    states = run.states
    assert len(run.conflicts) == n  # every neighbouring pair within d_s
    assert run.min_gap < 16
    assert np.all(states[:, :, 2] == 0.0)  # in the plane
    a = 2 * math.pi / n
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    for i in range(n):
        j = (i + 1) % n
        np.testing.assert_allclose(states[:, i, :2] @ rot.T, states[:, j, :2], rtol=0,
                                   atol=1e-12)
        azimuth_step = np.angle(np.exp(1j * (states[:, j, 5] - states[:, i, 5] - a)))
        np.testing.assert_allclose(azimuth_step, 0.0, atol=1e-12)
        np.testing.assert_allclose(states[:, j, 4], states[:, i, 4], rtol=0, atol=1e-12)


def test_a_collision_ends_both_runs_and_names_the_pair():
    """Head-on without coordination: the two vehicles touch and both leave the world; a
    third, far away, flies on to its goal."""
    heading_x = fleet.chord_attitude([1.0, 0, 0])
    back = fleet.chord_attitude([-1.0, 0, 0])
    vehicles = (Vehicle(Pose((-30.0, 0, 0), heading_x), Pose((30.0, 0, 0), heading_x)),
                Vehicle(Pose((30.0, 0, 0), back), Pose((-30.0, 0, 0), back)),
                Vehicle(Pose((0, 80.0, 0), fleet.chord_attitude([0, 1.0, 0])),
                             Pose((0, 100.0, 0), fleet.chord_attitude([0, 1.0, 0]))))
    f = Scenario(World(150.0), vehicles, coordination="none", duration=6.0)
    run = fleet.reference_fleet_run(f)
    assert run.status[:2] == [Status.COLLIDED, Status.COLLIDED]
    assert run.contact[:2] == ["vehicle 1", "vehicle 0"]
    assert len(run.collisions) == 1 and run.collisions[0][:2] == (0, 1)
    assert run.end_time[0] == run.end_time[1] == run.collisions[0][2]
    assert run.min_gap <= 0 and run.min_gap_pair == (0, 1)
    assert run.status[2] is Status.TIMEOUT and run.contact[2] is None  # it flew on
    assert math.isnan(run.end_time[2]) and run.states[-1, 2, 1] > 81.0
    assert math.isnan(run.makespan) and math.isnan(run.sum_of_arrival_times)
    # The vehicles that left keep their last state in free space (before the contact step).
    end = int(round(run.end_time[0] / f.time_step))
    assert np.all(run.states[end - 1:, :2] == run.states[end - 1, :2])
    gap = np.linalg.norm(run.states[end - 1, 0, :3] - run.states[end - 1, 1, :3]) - 2.0
    assert 0 < gap < 1 and run.states[end, 2, 1] != run.states[end - 1, 2, 1]

    # With coordination the same pair passes.
    coordinated = fleet.reference_fleet_run(f.replace(coordination="decentralized"), 300)
    assert not coordinated.collisions and coordinated.min_gap > 5
    assert (0, 1) in coordinated.conflicts


@pytest.mark.parametrize(("obstacles", "start", "goal", "k_u", "status", "contact"), [
    ((), (0.0, 0, 0), (20.0, 0, 0), 20.0, Status.LEFT_WORKSPACE, "boundary"),
    ((Sphere((0.0, 0.0, 0.0), 3.0),), (15.0, 0, 0), (-15.0, 0, 0), 5.0, Status.COLLIDED,
     "obstacle 0"),
])
def test_a_step_out_of_free_space_is_a_contact_with_what_it_hit(obstacles, start, goal, k_u,
                                                                status, contact):
    """A step far too long for the field (the first stage point 40 or 22 units away, in a
    workspace of radius 30) leaves free space inside the step: the field is not defined at
    the later stages, and the run names what the vehicle met on its way (the boundary
    beyond its goal; the obstacle between start and goal). The other vehicle, at its goal
    out of reach, is unaffected."""
    direction = np.subtract(goal, start)
    attitude = fleet.chord_attitude(direction)
    vehicles = (Vehicle(Pose(start, attitude), Pose(goal, attitude)),
                Vehicle(Pose((0, 25.0, 0)), Pose((0, 25.0, 0))))
    f = Scenario(World(30.0, obstacles), vehicles, k_u=k_u, duration=0.05, **PAPER_LAW)
    run = fleet.reference_fleet_run(f, until_all_arrived=False)
    assert run.status[0] is status and run.contact[0] == contact
    assert run.end_time[0] == 0.01 and np.all(np.isfinite(run.states))
    assert run.status[1] is Status.REACHED and not run.collisions
    np.testing.assert_array_equal(run.states[-1, 0], vehicles[0].start.state)


# -- validation -----------------------------------------------------------------------------------


def swap_fleet(**changes) -> Scenario:
    base = dict(world=World(100.0, [Sphere((0.0, 50.0, 0.0), 10.0)]),
                vehicles=(Vehicle(Pose((-30.0, 0, 0)), Pose((30.0, 0, 0))),
                          Vehicle(Pose((30.0, 0, 0)), Pose((-30.0, 0, 0))),
                          Vehicle(Pose((0, -30.0, 0)), Pose((0, 30.0, 0)))))
    base.update(changes)
    return Scenario(**base)


def problems_of(**changes) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        swap_fleet(**changes)
    return info.value.problems


def test_a_valid_fleet_and_its_defaults():
    f = swap_fleet()
    assert f.n == 3 and f.Y == 400.0 and f.X == "auto" and f.coordination == "decentralized"
    assert f.k_phi == (8.0, 8.0, 8.0) and f.sensing_radius == 20.0
    assert f.replace(sensing_radius=30.0).Y == 900.0  # Y follows d_s unless set
    assert f.replace(Y=10.0).replace(sensing_radius=30.0).Y == 10.0
    assert f == swap_fleet() and hash(f) == hash(swap_fleet())
    assert f.gains(0) == (5e-3, 2e4, (8.0, 8.0, 8.0))


def test_overlapping_starts_are_one_line_naming_both():
    v = swap_fleet().vehicles
    extra = Vehicle(Pose((-29.0, 0.5, 0)), Pose((0, 0, 40.0)))
    problems = problems_of(vehicles=(*v, extra))
    assert problems == [problems[0]] and problems[0].startswith(
        "vehicles[3].start.position: overlaps vehicles[0] at the start (gap ")


def test_goals_closer_than_the_sum_of_the_radii_are_one_line():
    v = swap_fleet().vehicles
    extra = Vehicle(Pose((0, 0, 40.0)), Pose((31.0, 1.0, 0.0)), radius=0.5)
    problems = problems_of(vehicles=(*v, extra))
    assert len(problems) == 1 and problems[0].startswith(
        "vehicles[3].goal.position: 1.41421 from the goal of vehicles[0], not more than the "
        "sum of their radii 1.5")


@pytest.mark.parametrize(("key", "position", "what"), [
    ("start", (0.0, 45.0, 0.0), "is inside world.obstacles[0]"),
    ("goal", (0.0, 55.0, 5.0), "is inside world.obstacles[0]"),
    ("start", (0.0, 0.0, 99.5), "is outside the workspace"),
    ("goal", (99.2, 0.0, 0.0), "is outside the workspace"),
])
def test_a_start_or_goal_not_in_free_space_is_one_line(key, position, what):
    v = swap_fleet().vehicles
    poses = {"start": Pose((0, 0, 40.0)), "goal": Pose((0, 0, -40.0)), key: Pose(position)}
    problems = problems_of(vehicles=(*v, Vehicle(poses["start"], poses["goal"])))
    assert len(problems) == 1 and problems[0].startswith(
        f"vehicles[3].{key}.position: {list(position)} {what} for a vehicle of radius 1")


def test_a_sensing_radius_not_larger_than_two_vehicles_is_one_line():
    v = swap_fleet().vehicles
    big = Vehicle(Pose((0, 0, 40.0)), Pose((0, 0, -40.0)), radius=3.0)
    problems = problems_of(vehicles=(*v, big), sensing_radius=4.0)
    assert problems == ["sensing_radius: 4 is not larger than the sum of the radii of "
                        "vehicles[2] and vehicles[3] (4); a vehicle must sense another "
                        "before they touch"]
    swap_fleet(vehicles=(*v, big), sensing_radius=4.01)
    swap_fleet(vehicles=v[:1], sensing_radius=0.5)  # one vehicle: no pair to sense


@pytest.mark.parametrize(("changes", "line"), [
    (dict(vehicles=()), "vehicles: a scenario needs at least one vehicle"),
    (dict(vehicles=Vehicle(Pose(), Pose((5.0, 0, 0)))),
     "vehicles: must be a sequence of Vehicle, got Vehicle"),
    (dict(vehicles=(Pose(),)), "vehicles[0]: must be a Vehicle, got Pose"),
    (dict(world="big"), "world: must be a World, got str"),
    (dict(X=1.5), "X: must be at most 1"),
    (dict(X=0.0), "X: must be positive, got 0"),
    (dict(Y=-1.0), "Y: must be non-negative, got -1"),
    (dict(coordination="central"), "coordination: must be one of 'decentralized', 'none', "
                                   "got 'central'"),
    (dict(sensing_radius=-3), "sensing_radius: must be positive, got -3"),
    (dict(k_phi=(1.0, 2.0)), "k_phi: must be 1 or 3 positive numbers, got 2"),
    (dict(time_step=2.0, duration=1.0), "time_step: 2 s is longer than the duration 1 s"),
    (dict(world=World(100.0, [Sphere((0, 0, 0), 5), Sphere((6, 0, 0), 5)])),
     "world.obstacles[1]: overlaps world.obstacles[0]"),
    (dict(name=""), "name: must be a non-empty string"),
])
def test_every_other_value_is_checked_with_its_key(changes, line):
    problems = problems_of(**changes)
    assert any(p.startswith(line) for p in problems), problems


def test_all_problems_come_together_one_line_each():
    problems = problems_of(k=-1.0, eps=0.0, X=0.0, coordination="x")
    assert [p.split(":")[0] for p in problems] == ["k", "eps", "X", "coordination"]


@pytest.mark.parametrize(("kwargs", "line"), [
    (dict(radius=-1.0), "radius: must be non-negative, got -1"),
    (dict(k_u=0.0), "k_u: must be positive, got 0"),
    (dict(k_phi=(1, 2, 3, 4)), "k_phi: must be 1 or 3 positive numbers, got 4"),
    (dict(k_phi=(1, -2, 3)), "k_phi[1]: must be positive, got -2"),
    (dict(start=(0, 0, 0)), "start: must be a Pose, got tuple"),
])
def test_a_vehicle_checks_its_own_values(kwargs, line):
    options = {"start": Pose(), "goal": Pose((5.0, 0, 0)), **kwargs}
    with pytest.raises(ScenarioError) as info:
        Vehicle(**options)
    assert info.value.problems == [line]
    vehicle = Vehicle(Pose(), Pose((5.0, 0, 0)), k_u=1, k_phi=2)
    assert vehicle.k_u == 1.0 and vehicle.k_phi == (2.0, 2.0, 2.0)


# -- generators -----------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2, 7, 32])
def test_antipodal_starts_on_the_sphere_goals_at_the_antipodes_headings_along_the_chord(n):
    f = fleet.antipodal(n, 60.0)
    starts = np.array([v.start.position for v in f.vehicles])
    goals = np.array([v.goal.position for v in f.vehicles])
    np.testing.assert_allclose(np.linalg.norm(starts, axis=1), 60.0, rtol=1e-14)
    np.testing.assert_array_equal(goals, -starts)
    for v in f.vehicles:
        chord = (v.goal.position - v.start.position) / 120.0
        np.testing.assert_allclose(v.start.heading, chord, atol=1e-15)
        np.testing.assert_allclose(v.goal.heading, chord, atol=1e-15)
        assert v.start.attitude[0] == 0.0
    if n > 1:  # evenly spread: the nearest neighbours about as far apart as a uniform cover
        d = np.linalg.norm(starts[:, None] - starts[None], axis=-1) + np.eye(n) * 1e9
        nearest = d.min(axis=1)
        assert nearest.max() < 1.6 * nearest.min() or n < 4
    assert f.name == f"antipodal-{n}" and f.world == World(150.0)


def test_antipodal_options_and_errors():
    f = fleet.antipodal(4, 30.0, layout="circle", sensing_radius=8.0, k=6.0, radius=2.0)
    assert f.sensing_radius == 8.0 and f.Y == 64.0 and f.k == 6.0 and set(f.radii) == {2.0}
    np.testing.assert_allclose([v.start.position[2] for v in f.vehicles], 0.0)
    for bad, line in [(dict(n=0), "n: must be an integer of at least 1, got 0"),
                      (dict(n=3, rho=-1.0), "rho: must be a finite positive number"),
                      (dict(n=3, layout="cube"), "layout: must be one of 'sphere', 'circle'"),
                      (dict(n=400, rho=10.0), "vehicles[")]:
        with pytest.raises(ScenarioError) as info:
            fleet.antipodal(**bad)
        assert str(info.value).startswith(line), str(info.value)


def test_crossing_streams_cross_at_the_origin_in_order():
    f = fleet.crossing(3, 4, rho=40.0, spacing=8.0)
    assert f.n == 12 and f.name == "crossing-3x4"
    for s in range(3):
        stream = f.vehicles[4 * s:4 * s + 4]
        d = stream[0].goal.position / np.linalg.norm(stream[0].goal.position)
        for m, v in enumerate(stream):
            # Start and goal on one line through the origin, on either side of it.
            np.testing.assert_allclose(v.start.position, -(40.0 + 8.0 * m) * d, atol=1e-12)
            np.testing.assert_allclose(v.goal.position, (40.0 + 8.0 * (3 - m)) * d, atol=1e-12)
            np.testing.assert_allclose(v.start.heading, d, atol=1e-15)
        if s:
            previous = f.vehicles[4 * (s - 1)].goal.position
            cos = previous @ d / np.linalg.norm(previous)
            assert cos == pytest.approx(math.cos(math.pi / 3))
    with pytest.raises(ScenarioError, match="^spacing: must be a finite positive number"):
        fleet.crossing(2, 2, spacing=0.0)
    with pytest.raises(ScenarioError, match=r"^vehicles\[\d+\]\.goal\.position: .* outside"):
        fleet.crossing(2, 20, rho=60.0, spacing=10.0)


@HYPOTHESIS
@given(st.integers(0, 10_000), st.integers(1, 24))
def test_random_fleets_are_valid_spaced_and_reproducible(seed, n):
    f = fleet.random_fleet(seed, n, min_spacing=4.0)
    assert f.n == n and f == fleet.random_fleet(seed, n, min_spacing=4.0)
    assert f.world == worlds.random_world(seed)
    for key in ("start", "goal"):
        p = np.array([getattr(v, key).position for v in f.vehicles])
        gaps = np.linalg.norm(p[:, None] - p[None], axis=-1) - 2.0 + np.eye(n) * 1e9
        assert gaps.min() >= 4.0
        assert np.all(f.world.distances(p, 1.0).min(axis=1) >= 2.0)
    for v in f.vehicles:
        assert np.linalg.norm(v.goal.position - v.start.position) >= 20.0


def _random_fleet_by_all_pairs(seed, n, min_spacing=5.0, workspace_radius=150.0):
    """random_fleet's rule written the direct way (each draw against every earlier vehicle,
    O(n^2)): the fleet the grid must find."""
    from dipolarnav.scenarios._fleet_generators import _FLEET_STREAM, _MAX_TRIES
    from dipolarnav.worlds import _in_ball, _rng

    rng = _rng(seed, _FLEET_STREAM)
    world = worlds.random_world(seed, workspace_radius=workspace_radius)
    reach = 2.0 + min_spacing
    starts, goals = [], []
    for _ in range(n):
        for _ in range(_MAX_TRIES // 100):
            pts = _in_ball(rng, world.radius, 200).reshape(100, 2, 3)
            ok = np.all(np.min(world.distances(pts, 1.0), axis=-1) >= 2.0, axis=1)
            ok &= np.linalg.norm(pts[:, 0] - pts[:, 1], axis=1) >= 20.0
            for placed, col in ((starts, 0), (goals, 1)):
                if placed:
                    dist = np.linalg.norm(pts[:, col, None, :] - np.array(placed)[None], axis=-1)
                    ok &= np.all(dist >= reach, axis=1)
            if ok.any():
                start, goal = pts[int(np.argmax(ok))]
                starts.append(start)
                goals.append(goal)
                break
    return np.array(starts), np.array(goals)


@pytest.mark.parametrize("seed, n, spacing, R", [(0, 60, 5.0, 150.0), (3, 120, 8.0, 90.0),
                                                 (5, 30, 0.0, 150.0)])
def test_random_fleets_are_the_all_pairs_rules_fleets(seed, n, spacing, R):
    """The spacing grid takes the same draws as checking every earlier vehicle would (same
    fleets for the same seeds as before it, so recorded sweeps still reproduce)."""
    f = fleet.random_fleet(seed, n, min_spacing=spacing, workspace_radius=R)
    starts, goals = _random_fleet_by_all_pairs(seed, n, spacing, R)
    np.testing.assert_array_equal([v.start.position for v in f.vehicles], starts)
    np.testing.assert_array_equal([v.goal.position for v in f.vehicles], goals)


def test_random_fleet_errors_are_one_line():
    with pytest.raises(ScenarioError, match="^seed: must be a non-negative integer"):
        fleet.random_fleet(-1, 3)
    with pytest.raises(ScenarioError, match="^min_spacing: must be a finite non-negative"):
        fleet.random_fleet(1, 3, min_spacing=-1.0)
    with pytest.raises(ScenarioError, match="^n: no place for vehicle"):
        fleet.random_fleet(1, 50, min_spacing=40.0, workspace_radius=60.0, n_obstacles=0)
    f = fleet.random_fleet(2, 5, world=World(80.0), sensing_radius=15.0)
    assert f.world == World(80.0) and f.sensing_radius == 15.0


def test_the_reference_swap_of_two_keeps_the_published_margin():
    """The swap of two at the reference settings, its first 3 s: the closest approach,
    8.94 at 1.43 s, the project's reference value (8.9). The whole run (arrival at 20.7 s)
    is in benchmarks/fleet_reference.py."""
    f = fleet.antipodal(2, 60.0, **PAPER_LAW)
    run = fleet.reference_fleet_run(f, 300)
    assert not run.collisions and run.conflicts == {(0, 1)}
    assert run.min_gap == pytest.approx(8.94, abs=0.01) and run.min_gap_pair == (0, 1)
    assert run.min_gap_time == pytest.approx(1.43)
    assert run.status == [Status.TIMEOUT, Status.TIMEOUT]  # not yet arrived after 300 steps
    assert math.isnan(run.makespan)


def test_the_run_stops_once_every_vehicle_has_arrived():
    """Two vehicles starting one step's flight from their goals: both arrive at once; the
    run stops there unless told to go on, and the arrived vehicles keep flying."""
    a = fleet.chord_attitude([1.0, 0, 0])
    vehicles = (Vehicle(Pose((-1.5, 0, 0), a), Pose((0.0, 0, 0), a)),
                Vehicle(Pose((-1.5, 50.0, 0), a), Pose((0.0, 50.0, 0), a)))
    f = Scenario(World(150.0), vehicles, duration=1.0)
    run = fleet.reference_fleet_run(f)
    assert run.all_reached and run.times[-1] == run.makespan
    assert run.sum_of_arrival_times == pytest.approx(run.arrival_time.sum())
    longer = fleet.reference_fleet_run(f, until_all_arrived=False)
    assert len(longer.times) == f.n_steps + 1 and longer.all_reached
    np.testing.assert_array_equal(longer.arrival_time, run.arrival_time)
    assert np.any(longer.states[-1] != longer.states[len(run.times) - 1])


def test_two_vehicles_jumping_through_each_other_in_one_step_touch():
    """Both ends of the step in free space, the straight lines crossing: a contact."""
    from dipolarnav.engines._fleet_reference import _contacts, _FleetConstants

    f = two_vehicle_fleet((0.0, 0, 0), (10.0, 0, 0))
    c = _FleetConstants(f)
    start = np.array([[0.0, 0, 0], [10.0, 0, 0]])
    end = np.array([[10.0, 0.5, 0], [0.0, 0, 0]])
    both = np.ones(2, dtype=bool)
    assert _contacts(c, start, start, both) == [] and _contacts(c, end, end, both) == []
    hits = _contacts(c, start, end, both)
    assert [h[:2] for h in hits] == [(0, "vehicle 1"), (1, "vehicle 0")]
    assert hits[0][2] == pytest.approx(5.0 / math.hypot(20.0, 0.5) - 2.0)  # closest approach
    # Moving side by side, the same distance apart: no contact.
    assert _contacts(c, start, start + [0, 30.0, 0], both) == []


def test_docstring_examples_run():
    import doctest

    result = doctest.testmod(fleet, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0 and result.attempted > 0


def test_the_reference_engine_takes_one_thread_and_says_so():
    """``threads`` other than 1 on the reference engine: one line (it was taken and ignored,
    the run recording ``threads`` 1)."""
    swap = fleet.antipodal(2, 20.0, duration=0.05)
    for threads in (2, 4):
        with pytest.raises(ScenarioError, match=rf"^threads: the reference engine runs on one "
                                                rf"thread, got {threads} "):
            fleet.simulate_fleet(swap, engine="reference", threads=threads)
    for threads in (None, 1):
        run = fleet.simulate_fleet(swap, engine="reference", threads=threads)
        assert run.metrics["threads"] == 1
