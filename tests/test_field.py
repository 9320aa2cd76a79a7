"""The dipolar navigation function (SPEC eq. 3): values, derivatives, errors, dipole shape.

Independent references: the SPEC formula typed out here (with the obstacle and workspace
factors written in cancellation-free form where it matters), central finite differences for
the gradient and the Hessian, a closed form for the Hessian at the goal, and integral lines
of ``-grad V`` computed with SciPy's ``solve_ivp``.
"""

from __future__ import annotations

import numpy as np
import pytest
from _worlds import EPS, HYPOTHESIS, free_points, make_world, unit
from hypothesis import given
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from dipolarnav import DipolarField, FreeSpaceError, Pose, Sphere, World
from dipolarnav.kinematics import heading

# -- random worlds ---------------------------------------------------------------------------








def make_field(rng: np.random.Generator, R: float, m: int, k: float, eps: float,
               r: float | None = None, general_goal: bool = True) -> DipolarField:
    r = 0.02 * R * rng.uniform(0, 1) if r is None else r
    world = make_world(rng, R, m, r, keep_origin_free=not general_goal)
    if general_goal:
        position = free_points(rng, world, r, 1, min_clearance=0.05 * R)[0]
        attitude = rng.uniform(-np.pi, np.pi, 3)
        goal = Pose(position, attitude)
    else:
        goal = Pose()
        assert world.distances(np.zeros(3), r).min() > 0
    return DipolarField(world, goal, vehicle_radius=r, k=k, eps=eps)


@st.composite
def fields(draw, general_goal=None):
    """Random valid field: workspace radius, 0-5 obstacles, goal, k in [1, 6], eps in [0.01, 1]."""
    R = draw(st.floats(2.0, 200.0))
    m = draw(st.integers(0, 5))
    k = draw(st.floats(1.0, 6.0))
    eps = draw(st.floats(0.01, 1.0))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    general = draw(st.booleans()) if general_goal is None else general_goal
    return make_field(rng, R, m, k, eps, general_goal=general), rng


def reference_terms(field: DipolarField, p: np.ndarray) -> tuple[float, float]:
    """``(gamma, B)`` from the SPEC definitions, computed here independently."""
    world, r = field.world, field.vehicle_radius
    d = p - field.goal.position
    n = heading(field.goal.attitude)
    gamma = float(d @ d)
    H = field.eps + float(n @ d) ** 2
    G = 1.0
    for o in world.obstacles:
        e = p - o.center
        G *= float(e @ e) - (r + o.radius) ** 2
    beta0 = (world.radius - r) ** 2 - float(p @ p)
    return gamma, H * G * beta0


def reference_value(field: DipolarField, p: np.ndarray) -> float:
    gamma, B = reference_terms(field, p)
    return gamma / (gamma**field.k + B) ** (1 / field.k)


# -- the goal ---------------------------------------------------------------------------------


@pytest.mark.parametrize("general_goal", [False, True])
@pytest.mark.parametrize("k", [1.2, 1.5, 2.0, 4.0, 6.0])
def test_goal_value_gradient_hessian(general_goal, k):
    rng = np.random.default_rng(int(10 * k) + general_goal)
    field = make_field(rng, 40.0, 3, k, 0.1, r=1.0, general_goal=general_goal)
    pd = field.goal.position
    assert field.value(pd) == 0.0
    np.testing.assert_array_equal(field.gradient(pd), np.zeros(3))
    # Near the goal V ~ gamma / B(p_d)^(1/k): the Hessian there is isotropic. B at the goal is
    # H G beta0 with H = eps (n . (p - p_d) = 0).
    G = np.prod([(pd - o.center) @ (pd - o.center) - (1.0 + o.radius) ** 2 for o in field.world.obstacles])
    beta0 = (field.world.radius - 1.0) ** 2 - pd @ pd
    expected = 2 * np.eye(3) / (field.eps * G * beta0) ** (1 / k)
    np.testing.assert_allclose(field.hessian(pd), expected, rtol=1e-12, atol=0)
    # And the quadratic model holds nearby: V(p_d + t u) = t^2 / B^(1/k) (1 + O(t)).
    u = unit(rng)
    for t in [1e-3, 1e-4, 1e-5]:
        assert field.value(pd + t * u) == pytest.approx(t**2 * expected[0, 0] / 2, rel=50 * t)


def test_goal_hessian_k_equal_one():
    # Regression: this was NaN (gamma**(k-1) was replaced by inf at the goal for k <= 1, but it
    # is 1 for k = 1); fixed in 14ca363.
    field = DipolarField(World(50.0, [Sphere((-20, 0, 0), 8)]), Pose(), vehicle_radius=1.0, k=1.0, eps=0.1)
    B = 0.1 * ((20.0**2) - 9.0**2) * 49.0**2
    np.testing.assert_allclose(field.hessian([0.0, 0.0, 0.0]), 2 * np.eye(3) / B, rtol=1e-12)


def test_goal_hessian_k_equal_one_near_goal_is_finite():
    # Right next to the goal (gamma > 0) the k = 1 Hessian is fine and tends to 2 I / B.
    field = DipolarField(World(50.0, [Sphere((-20, 0, 0), 8)]), Pose(), vehicle_radius=1.0, k=1.0, eps=0.1)
    B = 0.1 * ((20.0**2) - 9.0**2) * 49.0**2
    # Off-diagonal terms are O(|p - p_d|) relative.
    np.testing.assert_allclose(field.hessian([1e-7, 2e-7, -1e-7]), 2 * np.eye(3) / B, rtol=1e-5,
                               atol=1e-5 * 2 / B)


# -- values in free space ------------------------------------------------------------------------


@HYPOTHESIS
@given(fields())
def test_value_in_unit_interval(case):
    field, rng = case
    P = free_points(rng, field.world, field.vehicle_radius, 50)
    V = field.value(P)
    assert V.shape == (50,)
    for p, v in zip(P, V, strict=True):
        gamma, B = reference_terms(field, p)
        assert B > 0  # every factor of B is positive in free space
        # The factors g_i = |p - c_i|^2 - (r + r_i)^2 and beta0 lose |p - c_i|^2 / g_i (resp.
        # |p|^2 / beta0) in relative accuracy to cancellation, whichever order they are summed in.
        cond = 1 + sum(float((p - o.center) @ (p - o.center))
                       / ((p - o.center) @ (p - o.center) - (field.vehicle_radius + o.radius) ** 2)
                       for o in field.world.obstacles)
        cond += float(p @ p) / ((field.world.radius - field.vehicle_radius) ** 2 - float(p @ p))
        assert v == pytest.approx(reference_value(field, p), rel=1e-13 * cond, abs=1e-300)
        # Mathematically 0 <= V < 1 (B > 0). Where the field is numerically flat the gap
        # 1 - V = 1 - (1 + B/gamma^k)^(-1/k) is below the rounding of 1 and V rounds to 1. (The
        # first version, gamma / D^(1/k), came out up to 4 ulps above 1 there; the log form
        # exp(-log1p(B/gamma^k)/k) cannot exceed 1.) Demand V < 1 wherever the gap, computed
        # stably, exceeds the rounding.
        assert 0.0 <= v <= 1.0
        gap = -np.expm1(-np.log1p(B / gamma**field.k) / field.k)
        if gap > 16 * EPS:
            assert v < 1.0
            assert 1.0 - v == pytest.approx(gap, rel=1e-6, abs=16 * EPS)


@HYPOTHESIS
@given(fields())
def test_value_tends_to_one_at_obstacles_and_boundary(case):
    """At distance delta from a grown surface, 1 - V = (1/k) B / gamma^k (1 + O(B / gamma^k)).

    The obstacle factor there is g_i = delta (2 (r + r_i) + delta) and the workspace factor
    beta0 = delta (2 (R - r) - delta), written without cancellation. The relative tolerance 1e-3
    covers the cancellation in the code's g_i = |p - c_i|^2 - (r + r_i)^2 (relative error about
    eps (r + r_i) / delta <= 1e-5 here) and the rounding of the constructed point (eps R / delta).
    """
    field, rng = case
    world, r, k = field.world, field.vehicle_radius, field.k
    R = world.radius

    def check(p, delta, factor_index):
        gamma = float((p - field.goal.position) @ (p - field.goal.position))
        n = field.normal
        H = field.eps + float(n @ (p - field.goal.position)) ** 2
        factors = []
        for i, o in enumerate(world.obstacles):
            rho = r + o.radius
            factors.append(delta * (2 * rho + delta) if i == factor_index else
                           float((p - o.center) @ (p - o.center)) - rho**2)
        rr = R - r
        factors.append(delta * (2 * rr - delta) if factor_index == -1 else rr**2 - float(p @ p))
        x = H * np.prod(factors) / gamma**k
        expected = -np.expm1(-np.log1p(x) / k)  # 1 - V, exactly as in the definition
        v = float(field.value(p))
        assert v <= 1.0
        assert abs((1.0 - v) - expected) <= 1e-3 * expected + 8 * EPS
        # 1 - V <= x / k, and x is proportional to delta (2 rho + delta): V -> 1 linearly.
        assert 1.0 - v <= (1 + 1e-3) * x / k + 8 * EPS
        return 1.0 - v, x / delta

    deltas = [1e-6, 1e-7, 1e-8, 1e-9]
    lines = []
    for i, o in enumerate(world.obstacles):
        # Any direction from the centre is free: the grown obstacles are disjoint and inside.
        u = unit(rng)
        lines.append([check(o.center + (r + o.radius + d) * u, d, i) for d in deltas])
    u = unit(rng)
    lines.append([check((R - r - d) * u, d, -1) for d in deltas])
    for line in lines:
        gaps, slopes = np.array(line).T
        assert np.all(np.diff(gaps) <= 16 * EPS)  # V increases towards the surface
        np.testing.assert_allclose(slopes, slopes[0], rtol=1e-3)  # x / delta -> constant


# -- derivatives against finite differences -------------------------------------------------------


def local_scale(field: DipolarField, p: np.ndarray) -> float:
    """Length over which V varies near p: distance to the goal, clearance, sqrt(H), capped at 1."""
    d = p - field.goal.position
    H = field.eps + float(field.normal @ d) ** 2
    clearance = field.world.distances(p, field.vehicle_radius).min()
    return min(float(np.linalg.norm(d)), float(clearance), float(np.sqrt(H)), 1.0)


def special_points(field: DipolarField, rng: np.random.Generator, n: int) -> dict[str, np.ndarray]:
    world, r = field.world, field.vehicle_radius
    pd, nrm = field.goal.position, field.normal
    pts: dict[str, list] = {"random": list(free_points(rng, world, r, n, min_clearance=1e-3)),
                            "goal": [], "plane": [], "obstacle": []}
    while len(pts["goal"]) < n:  # distance 1e-3 .. 1e-1 from the goal
        pts["goal"].append(pd + 10 ** rng.uniform(-3, -1) * unit(rng))
    e1 = np.cross(nrm, unit(rng))
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(nrm, e1)
    while len(pts["plane"]) < n:  # n . (p - p_d) = +-1e-6, anywhere in the plane
        a, b = rng.uniform(-1, 1, 2) * world.radius
        p = pd + a * e1 + b * e2 + rng.choice([-1e-6, 1e-6]) * nrm
        if world.distances(p, r).min() > 1e-3:
            pts["plane"].append(p)
    while len(pts["obstacle"]) < n:  # clearance ~ 1e-2 from an obstacle or the boundary
        i = rng.integers(len(world.obstacles) + 1)
        c = 10 ** rng.uniform(-2.3, -1.7)
        if i == len(world.obstacles):
            p = (world.radius - r - c) * unit(rng)
        else:
            o = world.obstacles[i]
            p = o.center + (r + o.radius + c) * unit(rng)
        if world.distances(p, r).min() > 0:
            pts["obstacle"].append(p)
    return {key: np.array(v) for key, v in pts.items()}


def fd_fields():
    out = []
    for k in [1.5, 2.0, 4.0, 6.0]:
        for R, eps, general in [(10.0, 0.1, False), (40.0, 0.01, True)]:
            name = f"k{k:g}-R{R:g}-eps{eps:g}-{'gen' if general else 'zero'}"
            out.append(pytest.param(k, R, eps, general, id=name))
    return out


@pytest.mark.parametrize(("k", "R", "eps", "general"), fd_fields())
def test_gradient_and_hessian_against_finite_differences(k, R, eps, general):
    """Central differences with a step relative to the local length scale L.

    Gradient: step h = 1e-5 L. Truncation error (h^2/6) |V'''| ~ 1e-10 |grad V| relative,
    rounding 8 eps max|V| / h absolute (V itself is computed to a few ulps). We assert
    |fd - grad| <= 1e-6 |grad| + 8 eps max|V| / h. The rounding floor matters where the field is
    numerically flat (V ~ 1 - 1e-12, large k; SPEC "Known behaviour"); the test checks below
    that most points are not in that regime, so the 1e-6 relative bound does bite.

    Hessian: differences of the analytic gradient with h = 1e-4 L: truncation ~ 1e-8 relative.
    The gradient is a difference of terms of size ~ V / L, so its rounding is ~ eps V / L and
    the floor is 8 eps (|grad V| + V / L) / h. We assert 1e-4 relative (Frobenius) plus floor.
    """
    rng = np.random.default_rng(int(100 * k + R))
    field = make_field(rng, R, 3, k, eps, r=0.02 * R, general_goal=general)
    eye = np.eye(3)
    meaningful = total = 0
    for kind, P in special_points(field, rng, 12).items():
        for p in P:
            L = local_scale(field, p)
            h = 1e-5 * L
            g = field.gradient(p)
            vp = field.value(p + h * eye)
            vm = field.value(p - h * eye)
            fd = (vp - vm) / (2 * h)
            floor = 8 * EPS * max(np.abs(vp).max(), np.abs(vm).max()) / h
            err = np.linalg.norm(fd - g)
            assert err <= 1e-6 * np.linalg.norm(g) + floor, (kind, p, fd, g)
            total += 1
            meaningful += bool(floor <= 1e-6 * np.linalg.norm(g))
            if kind == "goal":  # never flat near the goal: the relative bound always bites there
                assert floor <= 1e-7 * np.linalg.norm(g)

            h2 = 1e-4 * L
            Hs = field.hessian(p)
            fdh = (field.gradient(p + h2 * eye) - field.gradient(p - h2 * eye)) / (2 * h2)  # rows: d/dx_j
            floor2 = 8 * EPS * (np.linalg.norm(g) + float(field.value(p)) / L) / h2
            assert np.linalg.norm(fdh.T - Hs) <= 1e-4 * np.linalg.norm(Hs) + floor2, (kind, p)
            np.testing.assert_allclose(Hs, Hs.T, rtol=1e-12, atol=1e-14 * np.abs(Hs).max())
    # Points where the 1e-6 relative bound is not swamped by the rounding floor: all of them for
    # k <= 2, ~85% for k = 4 (~50% of the near-plane points for R = 40), but for k = 6 the field
    # is numerically flat away from the goal and only the near-goal quarter is checked tightly.
    assert meaningful >= (0.25 if k > 4 else 0.6) * total


@HYPOTHESIS
@given(fields())
def test_gradient_and_hessian_batches_match_single_points(case):
    field, rng = case
    P = free_points(rng, field.world, field.vehicle_radius, 8)
    V, G, Hs = field.value(P), field.gradient(P), field.hessian(P)
    assert V.shape == (8,) and G.shape == (8, 3) and Hs.shape == (8, 3, 3)
    for p, v, g, hs in zip(P, V, G, Hs, strict=True):
        assert field.value(p).shape == ()
        assert field.gradient(p).shape == (3,)
        assert field.hessian(p).shape == (3, 3)
        np.testing.assert_allclose(field.value(p), v, rtol=1e-13, atol=0)
        np.testing.assert_allclose(field.gradient(p), g, rtol=1e-12, atol=1e-13 * np.linalg.norm(g))
        # The Hessian sums terms of either sign, the largest being 2 D^(-1/k) I = 2 V / gamma I;
        # batch and single calls round differently, so compare on that scale.
        gamma = float((p - field.goal.position) @ (p - field.goal.position))
        scale = max(np.abs(hs).max(), 2 * v / gamma)
        np.testing.assert_allclose(field.hessian(p), hs, rtol=1e-10, atol=1e-12 * scale)
        # Symmetric Hessian.
        np.testing.assert_allclose(hs, hs.T, rtol=1e-12, atol=1e-14 * np.abs(hs).max())


def test_shapes_and_bad_input():
    field = DipolarField(World(50.0, [Sphere((-20, 0, 0), 8)]), Pose(), vehicle_radius=1.0, k=4, eps=0.1)
    assert field.value(np.zeros((0, 3))).shape == (0,)
    assert field.gradient([[1.0, 2.0, 3.0]]).shape == (1, 3)
    assert field.hessian([[1.0, 2.0, 3.0], [3.0, 2.0, 1.0]]).shape == (2, 3, 3)
    for bad in [np.zeros(2), np.zeros((2, 2)), np.zeros((2, 2, 3)), [np.nan, 0, 0], [np.inf, 0, 0]]:
        with pytest.raises(ValueError):
            field.value(bad)
        with pytest.raises(ValueError):
            field.gradient(bad)


# -- free space errors and invalid worlds ----------------------------------------------------------


def test_free_space_errors_name_the_obstacle_or_boundary():
    world = World(50.0, [Sphere((-20, 0, 0), 8), Sphere((10, 25, 0), 5)])
    field = DipolarField(world, Pose(), vehicle_radius=1.0, k=4, eps=0.1)
    inside = {
        "obstacle 0": [[-20, 0, 0], [-20 + 9 - 1e-6, 0, 0], [-20, 8.5, 0]],
        "obstacle 1": [[10, 25, 0], [10, 25, 6 - 1e-6]],
        "boundary": [[49 + 1e-6, 0, 0], [0, 0, -60], [30, 30, 30]],
    }
    for what, points in inside.items():
        for p in points:
            for method in (field.value, field.gradient, field.hessian):
                with pytest.raises(FreeSpaceError, match=what) as info:
                    method(p)
                assert isinstance(info.value, ValueError)
    # A batch names the first offending row.
    P = np.array([[1.0, 1.0, 1.0], [2.0, 0.0, 0.0], [-20.0, 0.0, 1.0], [0.0, 0.0, 55.0]])
    with pytest.raises(FreeSpaceError, match=r"point 2 .*obstacle 0"):
        field.gradient(P)
    with pytest.raises(FreeSpaceError, match=r"point 1 .*boundary"):
        field.value(P[[0, 3]])
    # Exactly on the grown surface is not free space either (g_i = 0 there).
    with pytest.raises(FreeSpaceError, match="obstacle 0"):
        field.value([-11.0, 0.0, 0.0])
    with pytest.raises(FreeSpaceError, match="boundary"):
        field.value([0.0, 49.0, 0.0])


def test_invalid_worlds_and_goals_are_rejected():
    ok = dict(vehicle_radius=1.0, k=4, eps=0.1)
    overlapping = World(50.0, [Sphere((-20, 0, 0), 8), Sphere((-5, 0, 0), 8)])
    with pytest.raises(ValueError, match="overlap"):
        DipolarField(overlapping, Pose(), **ok)
    # Disjoint, but with less than the vehicle's diameter between them.
    tight = World(50.0, [Sphere((-20, 0, 0), 8), Sphere((-2.5, 0, 0), 7.5)])
    with pytest.raises(ValueError, match="overlap"):
        DipolarField(tight, Pose(), **ok)
    poking_out = World(50.0, [Sphere((40, 0, 0), 9)])
    with pytest.raises(ValueError, match="inside the workspace"):
        DipolarField(poking_out, Pose(), **ok)
    world = World(50.0, [Sphere((-20, 0, 0), 8)])
    for goal in [Pose((-20, 0, 0)), Pose((-11.5, 0, 0)), Pose((0, 0, 49.5)), Pose((0, 80, 0))]:
        with pytest.raises(ValueError, match="goal"):
            DipolarField(world, goal, **ok)
    with pytest.raises(FreeSpaceError):
        DipolarField(world, Pose((-20, 0, 0)), **ok)
    for bad in [dict(k=0), dict(k=-1), dict(eps=0), dict(eps=np.nan), dict(vehicle_radius=-1),
                dict(vehicle_radius=60)]:
        with pytest.raises(ValueError):
            DipolarField(world, Pose(), **{**ok, **bad})
    with pytest.raises(TypeError):
        DipolarField(world, (0, 0, 0), **ok)


# -- the dipole: integral lines of -grad V near the goal ---------------------------------------------


def descent_line(field: DipolarField, p0: np.ndarray, radii: list[float]) -> list[np.ndarray]:
    """Points where the integral line of -grad V from p0 crosses |p - p_d| = rho, for each rho."""
    pd = field.goal.position

    def rhs(_, p):
        g = field.gradient(p)
        # Unit speed in log(|p - p_d|): the line is traced at a rate independent of the scale.
        return -np.linalg.norm(p - pd) * g / np.linalg.norm(g)

    events = []
    for rho in radii:
        def ev(_, p, rho=rho):
            return np.linalg.norm(p - pd) - rho
        ev.terminal = rho == radii[-1]
        events.append(ev)
    sol = solve_ivp(rhs, (0.0, 200.0), p0, method="DOP853", rtol=1e-10, atol=1e-14, events=events)
    assert sol.status == 1
    return [ye[0] for ye in sol.y_events]


def misalignment(field: DipolarField, p: np.ndarray) -> float:
    """sin of the angle between the law's desired heading s grad V / |grad V| and n."""
    g = field.gradient(p)
    n = field.normal
    s = 1.0 if n @ (p - field.goal.position) >= 0 else -1.0
    c = s * (g @ n) / np.linalg.norm(g)
    return float(np.sqrt(max(0.0, 1.0 - c * c)))


@pytest.mark.parametrize("general_goal", [False, True])
@pytest.mark.parametrize("side", [-1.0, 1.0])
@pytest.mark.parametrize("k", [2.0, 4.0, 6.0])
def test_integral_lines_arrive_tangent_to_n_in_the_dipole_regime(k, side, general_goal):
    """SPEC: "Integral lines of -grad V reach the goal tangent to n".

    This is the statement for the pure dipole, H = (n . (p - p_d))^2 (eps -> 0). Where
    sqrt(eps) << |n . (p - p_d)| and |p - p_d| is small against the obstacles and the
    boundary, V ~ rho^(2 - 2/k) |cos theta|^(-2/k) in polar coordinates about n, whose descent
    lines satisfy sin(theta) ~ rho^(1/(k-1)): the desired heading s grad V / |grad V| turns to n
    (from both sides of the plane), its misalignment falling by 10^(-1/(k-1)) per decade of
    distance (also SPEC "Known behaviour": heading error ~ |x|^(1/(k-1))). We test exactly that
    with eps = 1e-12, from rho = 1 down to rho = 1e-4 (>> sqrt(eps)). For eps > 0 and
    |p - p_d| << sqrt(eps) the statement no longer holds: see the next test.
    """
    rng = np.random.default_rng(int(k) * 7 + int(side > 0) + 2 * general_goal)
    world = World(50.0, [Sphere((-20, 0, 0), 8), Sphere((15, 20, -5), 6)])
    goal = Pose((2.0, -3.0, 1.5), (0.4, -0.3, 2.1)) if general_goal else Pose()
    field = DipolarField(world, goal, vehicle_radius=1.0, k=k, eps=1e-12)
    n = field.normal
    # Start one unit from the goal, 60 degrees off the axis, on the given side of the plane.
    e = np.cross(n, unit(rng))
    e /= np.linalg.norm(e)
    p0 = goal.position + side * 0.5 * n + np.sqrt(0.75) * e
    radii = [1e-1, 1e-2, 1e-3, 1e-4]
    line = descent_line(field, p0, radii)
    mis = np.array([misalignment(field, p) for p in [p0, *line]])
    assert np.all(np.diff(mis) < 0)  # turning monotonically towards n
    ratios = mis[2:] / mis[1:-1]  # per decade once inside rho = 0.1
    # The obstacles and the boundary add an O(rho) tilt (the gamma S / k term of grad V, with
    # S(p_d) = grad log(G beta0) != 0). For k > 2 it is of higher order than rho^(1/(k-1)); for
    # k = 2 it is of the same order and resonates into rho log(rho) terms (seen: 0.094, 0.092,
    # 0.0916 per decade against 0.1), hence the looser tolerance there.
    np.testing.assert_allclose(ratios, 10 ** (-1 / (k - 1)), rtol=2e-2 if k > 2 else 1.2e-1)
    assert mis[-1] < 0.2
    # And the lines stay on their side of the plane (the dipole's two lobes).
    for p in line:
        assert np.sign(n @ (p - goal.position)) == side


@pytest.mark.parametrize("k", [2.0, 4.0])
def test_inside_sqrt_eps_descent_is_radial(k):
    """The well-defined statement for eps > 0: where |p - p_d| << sqrt(eps), H ~ eps is constant
    and V ~ |p - p_d|^2 / B(p_d)^(1/k) is an isotropic bowl (Hessian 2 I / B^(1/k) at the goal,
    see test_goal_value_gradient_hessian), so grad V is radial up to O(|p - p_d|) and the
    integral lines enter the goal along straight lines in whatever direction they had when
    |p - p_d| ~ sqrt(eps): tangency to n holds only in the limit eps -> 0.
    """
    rng = np.random.default_rng(3)
    field = DipolarField(World(50.0, [Sphere((-20, 0, 0), 8)]), Pose(), vehicle_radius=1.0, k=k, eps=0.1)
    for _ in range(20):
        u = unit(rng)
        for t in [1e-3, 1e-4, 1e-5]:
            g = field.gradient(t * u)
            assert np.linalg.norm(g / np.linalg.norm(g) - u) < 2 * t
    # Along an integral line from 1e-2 (45 degrees off the axis) the misalignment freezes.
    p0 = 1e-2 * np.array([np.sqrt(0.5), np.sqrt(0.5), 0.0])
    mis = [misalignment(field, p) for p in descent_line(field, p0, [1e-3, 1e-4, 1e-5])]
    np.testing.assert_allclose(mis, np.sqrt(0.5), rtol=2e-2)
