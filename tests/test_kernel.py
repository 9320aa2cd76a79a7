"""The scalar hot-path kernel against the vectorised NumPy reference (the oracle).

``_kernel`` re-implements the field, the law and the model point by point (so that it can be
compiled later); here every piece is held against ``DipolarField``, ``DipolarController``,
``World.clearance`` and ``kinematics.state_derivative``, and its switch-locating RK4 step
against an independent high-accuracy integration of the two smooth modes (SciPy's DOP853 with
an event at the switching surface, restarted in the new mode).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _worlds import (
    HYPOTHESIS,
    assert_matches_the_numpy_reference,
    controllers,
    free_points,
    make_world,
    pack,
    random_states,
)
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

import dipolarnav as dn
from dipolarnav import DipolarController, DipolarField, Pose, Scenario, Sphere, World, _jit
from dipolarnav.engines import _kernel
from dipolarnav.engines._simulate import _pack
from dipolarnav.kinematics import body_rates, heading, state_derivative
from dipolarnav.laws._controller import atan2, wrap
from dipolarnav.laws._dispatch import law_tag

# -- worlds, packing ---------------------------------------------------------------------------------------








PAPER = law_tag(0)  # the kernel's law argument for the paper's law


def cancellation(field: DipolarField, p: np.ndarray) -> float:
    """Relative condition of B: g_i = |p - c_i|^2 - (r + r_i)^2 and beta0 = (R - r)^2 - |p|^2
    lose |p - c_i|^2 / g_i (resp. |p|^2 / beta0) in relative accuracy, in any summation order."""
    r = field.vehicle_radius
    c = 1.0
    for o in field.world.obstacles:
        e2 = float((p - o.center) @ (p - o.center))
        c += e2 / (e2 - (r + o.radius) ** 2)
    return c + float(p @ p) / ((field.world.radius - r) ** 2 - float(p @ p))


def test_pack_matches_simulate_pack():
    world = World(150.0, [Sphere((-33, 91, 23), 10), Sphere((-26, 8, 7), 7)])
    goal = Pose((3.0, -2.0, 1.0), (0.1, 0.2, 0.3))
    sc = Scenario(world=world, start=Pose((-9, 90, 30), (0, np.pi / 4, -3 * np.pi / 2)), goal=goal,
                  vehicle_radius=1.5, k=3.0, eps=0.2, k_u=1e-3, k_z=1e4, k_phi=(1.0, 2.0, 3.0))
    params, obstacles = _pack(sc)
    mine, mine_obs = pack(sc.controller())
    np.testing.assert_array_equal(params, mine)
    np.testing.assert_array_equal(obstacles, mine_obs)
    assert params.shape == (_kernel.N_PARAMS,) and obstacles.shape == (2, 4)
    np.testing.assert_array_equal(obstacles[:, 3], [11.5, 8.5])
    assert params[6] == 148.5
    # No obstacles: an empty (0, 4) table, and the loops over it are skipped.
    p0, o0 = _pack(sc.replace(world=World(150.0)))
    assert o0.shape == (0, 4)
    assert _kernel.potential_gradient(1.0, 2.0, 3.0, p0, o0)[0] > 0


# -- point evaluations -----------------------------------------------------------------------------


@HYPOTHESIS
@given(controllers(general_goal=True))
def test_potential_gradient_matches_field(case):
    """Same formulas, different summation order: agreement to ~1e-12 relative.

    Both lose accuracy to the same cancellation in g_i and beta0 (see ``cancellation``), and
    the gradient's components are differences of terms of size up to V (2 / |p - p_d| + |S| / k),
    so the gradient is compared in norm with that scale.
    """
    ctrl, rng = case
    field = ctrl.field
    params, obstacles = pack(ctrl)
    for p in free_points(rng, field.world, field.vehicle_radius, 25):
        V, gx, gy, gz = _kernel.potential_gradient(p[0], p[1], p[2], params, obstacles)
        cond = cancellation(field, p)
        v_ref = float(field.value(p))
        g_ref = field.gradient(p)
        assert V == pytest.approx(v_ref, rel=1e-13 * cond, abs=1e-300)
        d = p - field.goal.position
        S = (2 * abs(field.normal @ d) / (field.eps + (field.normal @ d) ** 2)
             + sum(2 * np.linalg.norm(p - o.center) / ((p - o.center) @ (p - o.center)
                                                      - (field.vehicle_radius + o.radius) ** 2)
                   for o in field.world.obstacles)
             + 2 * np.linalg.norm(p) / ((field.world.radius - field.vehicle_radius) ** 2 - p @ p))
        scale = max(np.linalg.norm(g_ref), v_ref * (2 / np.linalg.norm(d) + S / field.k))
        assert np.linalg.norm(np.array([gx, gy, gz]) - g_ref) <= 1e-13 * cond * scale


def log_form_reference(field: DipolarField, p: np.ndarray) -> tuple[float, np.ndarray]:
    """V and grad V from logarithms: V = exp(-softplus(delta) / k), delta = log(B / gamma^k), and
    grad V = V (B / D) (2 d / gamma - S / k) with B / D = exp(-softplus(-delta)); no products that
    over- or underflow."""
    r, k = field.vehicle_radius, field.k
    d = p - field.goal.position
    n = field.normal
    gamma = float(d @ d)
    H = field.eps + float(n @ d) ** 2
    S = 2 * float(n @ d) / H * n
    log_B = math.log(H)
    for o in field.world.obstacles:
        e = p - o.center
        g = float(e @ e) - (r + o.radius) ** 2
        log_B += math.log(g)
        S = S + 2 * e / g
    beta0 = (field.world.radius - r) ** 2 - float(p @ p)
    log_B += math.log(beta0)
    S = S - 2 * p / beta0
    delta = log_B - k * math.log(gamma)
    V = math.exp(-np.logaddexp(0.0, delta) / k)
    return V, V * math.exp(-np.logaddexp(0.0, -delta)) * (2 * d / gamma - S / k)


@pytest.mark.parametrize(("scale", "k"), [(1e-60, 6.0), (1e-60, 4.0), (1e40, 2.0), (1e30, 2.0), (1.0, 4.0)])
def test_extreme_scales_log_form(scale, k):
    """B = H G beta0 underflows below 1e-300 in a world of size 1e-60 and overflows in one of
    size 1e40; the kernel then switches to logarithms and the field always uses them. Both must
    match the log-form reference. Scale 1 exercises the kernel's direct branch. At 1e30, B ~ 1e243
    is in range but D^(1 + 1/k) overflows: regression for the kernel bug where the direct branch
    then returned a zero gradient (fixed in 4fb56db)."""
    world = World(50.0 * scale, [Sphere(np.array([-20.0, 0, 0]) * scale, 8 * scale),
                                 Sphere(np.array([10.0, 25, 0]) * scale, 5 * scale)])
    field = DipolarField(world, Pose(np.array([1.0, -2.0, 0.5]) * scale, (0.1, 0.2, 0.3)),
                         vehicle_radius=scale, k=k, eps=0.1)
    ctrl = DipolarController(field, k_u=1.0, k_z=1.0, k_phi=1.0)
    params, obstacles = pack(ctrl)
    rng = np.random.default_rng(34)
    for p in free_points(rng, world, scale, 20):
        # The kernel forms G = prod g_i before choosing its branch; with NumPy scalars an overflow
        # there warns (it is the intended signal to switch to logarithms).
        with np.errstate(over="ignore"):
            V, gx, gy, gz = _kernel.potential_gradient(p[0], p[1], p[2], params, obstacles)
        v_ref, g_ref = log_form_reference(field, p)
        assert 0.0 < v_ref < 1.0 and np.all(np.isfinite(g_ref)) and np.linalg.norm(g_ref) > 0
        cond = cancellation(field, p)
        # log B is ~ +-800 here: its rounding (~1e-13 absolute) moves V by ~1e-13 relative.
        assert V == pytest.approx(v_ref, rel=1e-12 * cond)
        assert float(field.value(p)) == pytest.approx(v_ref, rel=1e-12 * cond)
        tol = 1e-11 * cond * np.linalg.norm(g_ref)
        np.testing.assert_allclose([gx, gy, gz], g_ref, rtol=0, atol=tol)
        np.testing.assert_allclose(field.gradient(p), g_ref, rtol=0, atol=tol)


def grid_world() -> World:
    """74 obstacles of radius 4 on a 40-unit grid in the paper's workspace (R = 150, r = 1)."""
    centres = [np.array([i, j, m]) * 40.0 + 10.0 for i in range(-2, 3) for j in range(-2, 3)
               for m in range(-1, 2)]
    world = World(150.0, [Sphere(c, 4.0) for c in centres if np.linalg.norm(c) + 5 < 140])
    assert len(world.obstacles) == 74 and world.validate(1.0) == []
    return world


def test_many_obstacles_gradient_matches_field():
    """A valid world with many obstacles: B = H G beta0 ~ 1e293 is below 1e300 but D^(1 + 1/k)
    overflows. Regression: the kernel's direct branch returned an exactly zero gradient here (so
    the law's desired heading was atan2(0, 0) = 0) while the field's log form gives ~1e-144
    (V ~ 5e-144 for k = 2); fixed in 4fb56db."""
    for k in (2.0, 4.0):
        field = DipolarField(grid_world(), Pose(), vehicle_radius=1.0, k=k, eps=0.1)
        ctrl = DipolarController(field, k_u=2e-3, k_z=2e4, k_phi=2.0)
        params, obstacles = pack(ctrl)
        p = np.array([-30.0, 25.0, -12.0])
        with np.errstate(over="ignore"):
            V, gx, gy, gz = _kernel.potential_gradient(*p, params, obstacles)
        assert V == pytest.approx(float(field.value(p)), rel=1e-10)
        g = field.gradient(p)
        assert np.linalg.norm(g) > 0
        np.testing.assert_allclose([gx, gy, gz], g, rtol=1e-10)


@HYPOTHESIS
@given(controllers(general_goal=True))
def test_control_matches_controller(case):
    ctrl, rng = case
    field = ctrl.field
    params, obstacles = pack(ctrl)
    X = random_states(rng, field, 25)
    ref = ctrl.command(X)
    for x, c in zip(X, ref, strict=True):
        u, w1, w2, w3, V, hg, xn = _kernel.control(*x, params, obstacles, 0.0, 0.0, PAPER)
        cond = cancellation(field, x[:3])
        g = field.gradient(x[:3])
        h = heading(x[3:])
        assert V == pytest.approx(float(field.value(x[:3])), rel=1e-13 * cond, abs=1e-300)
        assert xn == pytest.approx((x[:3] - field.goal.position) @ field.normal, rel=1e-12, abs=1e-12)
        # hg = h . grad V: compared on the scale of |grad V| (it may cancel to zero).
        assert abs(hg - h @ g) <= 1e-12 * cond * np.linalg.norm(g)
        if abs(h @ g) > 1e-9 * np.linalg.norm(g):  # away from u's switching surface
            assert u == pytest.approx(c[0], rel=1e-12 * cond)
        # Angle rates: the desired angles come from the gradient's direction (errors ~1e-15 rad
        # times the cancellation); w = k wrap(err). Skip a component whose error is within 1e-9 of
        # the wrap's cut at +-pi, where the two implementations may legitimately pick opposite ends.
        kp = ctrl.k_phi
        for i, (wk, wr) in enumerate(zip((w1, w2, w3), c[1:], strict=True)):
            if abs(abs(wr) - kp[i] * np.pi) < 1e-9 * kp[i]:
                continue
            if i == 0:
                # phi1d = atan2(s c2 w3, s w2) is ill-conditioned when (w2, c2 w3) is small
                # (SPEC "Known behaviour"); its error is ~ (error of w2, w3) / |(w2, c2 w3)|.
                size = math.hypot(c[2], math.cos(x[4]) * c[3])
                tol = kp[0] * 1e-12 * cond * (1 + kp.max() / max(size, 1e-300))
            else:
                tol = kp[i] * 1e-12 * cond
            assert abs(wk - wr) <= tol, (i, wk, wr)


@HYPOTHESIS
@given(controllers(general_goal=True))
def test_clearance_matches_world(case):
    ctrl, rng = case
    field = ctrl.field
    params, obstacles = pack(ctrl)
    R = field.world.radius
    # Free points, and points inside obstacles and outside the workspace (negative clearance).
    P = np.concatenate([free_points(rng, field.world, field.vehicle_radius, 20),
                        rng.uniform(-1.2 * R, 1.2 * R, (20, 3))])
    for p in P:
        dist, nearest = _kernel.clearance(p[0], p[1], p[2], params, obstacles)
        ref = field.world.clearance(p, field.vehicle_radius)
        assert dist == pytest.approx(ref.distance, rel=1e-12, abs=1e-12 * R)
        assert (None if nearest == -1 else nearest) == ref.nearest


def test_body_rates_match_the_kinematics_to_a_few_ulps():
    """The kernels' body rates (recorded yaw rate, peaks) take their sines and cosines from
    the vector sincos; beyond its range (|angle| > 2**28) from the C library."""
    rng = np.random.default_rng(12)
    att = np.concatenate([rng.uniform(-10.0, 10.0, (500, 3)), rng.uniform(-1e9, 1e9, (20, 3))])
    w = rng.normal(size=(520, 3))
    got = np.array([_kernel.body_rates(a[0], a[1], *v) for a, v in zip(att, w, strict=True)])
    ref = body_rates(att, w)
    np.testing.assert_allclose(got, ref, rtol=0, atol=8 * np.finfo(float).eps)
    assert np.all(np.isnan(_kernel.body_rates(math.nan, 0.0, 1.0, 1.0, 1.0)[1:]))


def test_wrap_matches_reference():
    rng = np.random.default_rng(30)
    edges = [np.pi, -np.pi, 3 * np.pi, 0.0, -3 * np.pi / 2, np.nextafter(np.pi, 4), np.nextafter(-np.pi, -4),
             np.nextafter(np.pi, 0), np.nextafter(-np.pi, 0)]
    for a in np.concatenate([rng.uniform(-20, 20, 200), edges]):
        w = _jit.wrap(float(a))
        # The kernel returns an angle already in (-pi, pi] unchanged; the reference's modulo
        # may move one just above -pi to +pi (rounding): the same angle.
        assert abs(w - wrap(a)) <= 1e-15 or abs(abs(w - wrap(a)) - 2 * np.pi) <= 1e-15
        assert -np.pi < w <= np.pi
        if -np.pi < a <= np.pi:
            assert w == a


def test_wrap_one_turn_off_is_exact():
    """Within one turn of (-pi, pi] the kernel's wrap is the exact a -+ 2 pi (Sterbenz)."""
    rng = np.random.default_rng(31)
    two_pi = 2 * np.pi
    for a in np.concatenate([rng.uniform(np.pi, 3 * np.pi, 300), rng.uniform(-3 * np.pi, -np.pi, 300),
                             [np.nextafter(np.pi, 4), np.nextafter(-np.pi, -4), -3 * np.pi / 2]]):
        w = _jit.wrap(float(a))
        assert -np.pi < w <= np.pi
        expected = a - two_pi if a > 0 else a + two_pi
        if -np.pi < expected <= np.pi:
            assert w == expected
            # a -+ 2 pi is exact there: the rounding-free difference of a and the double 2 pi.
            assert math.fsum([a, -two_pi if a > 0 else two_pi, -w]) == 0.0


@HYPOTHESIS
@given(st.floats(-1e200, 1e200), st.floats(-1e200, 1e200))
def test_hypot_within_an_ulp_of_the_exact_value(x, y):
    """_jit.hypot (one square root, libm's hypot where the squares leave the range) against
    the exact value, from mpmath at 60 digits."""
    mpmath = pytest.importorskip("mpmath")
    with mpmath.workdps(60):
        exact = mpmath.sqrt(mpmath.mpf(x) ** 2 + mpmath.mpf(y) ** 2)
        got = _jit.hypot(x, y)
        if exact == 0:
            assert got == 0.0
        else:
            assert abs(mpmath.mpf(got) - exact) <= math.ulp(float(exact))


def test_hypot_ulps_over_the_law_range():
    """Where the law calls it (gradients of any size in the squares' range): at most 1 ulp from
    the exact value, as libm's hypot; the worst case seen is stated here."""
    mpmath = pytest.importorskip("mpmath")
    rng = np.random.default_rng(32)
    xs = rng.standard_normal(3000) * 10.0 ** rng.uniform(-140, 140, 3000)
    ys = rng.standard_normal(3000) * 10.0 ** rng.uniform(-140, 140, 3000)
    worst = 0.0
    with mpmath.workdps(60):
        for x, y in zip(xs, ys, strict=True):
            exact = mpmath.sqrt(mpmath.mpf(x) ** 2 + mpmath.mpf(y) ** 2)
            err = float(abs(mpmath.mpf(_jit.hypot(x, y)) - exact) / math.ulp(float(exact)))
            worst = max(worst, err)
    assert worst <= 1.0


# -- integration steps -----------------------------------------------------------------------------


def paper_controller(goal: Pose | None = None, k_phi=2.0) -> DipolarController:
    world = World(150.0, [Sphere((-33, 91, 23), 10), Sphere((-26, 8, 7), 7), Sphere((-81, -67, -25), 19)])
    field = DipolarField(world, goal or Pose(), vehicle_radius=1.0, k=4, eps=0.1)
    return DipolarController(field, k_u=2e-3, k_z=2e4, k_phi=k_phi)


def held_rhs(ctrl: DipolarController, x: np.ndarray, sig: float, side: float) -> np.ndarray:
    """The law with its two modes held (u = -sig F1, dipole side s = side), from the SPEC formulas
    and the NumPy field; checked against ``DipolarController.command`` below."""
    field = ctrl.field
    g = field.gradient(x[:3])
    d = x[:3] - field.goal.position
    F1 = ctrl.k_u * (d @ d) + ctrl.k_z * (g @ g)
    phi3d = atan2(side * g[1], side * g[0])
    phi2d = atan2(-side * g[2], math.hypot(g[0], g[1]))
    kp = ctrl.k_phi
    w2 = kp[1] * wrap(phi2d - x[4])
    w3 = kp[2] * wrap(phi3d - x[5])
    phi1d = atan2(side * math.cos(x[4]) * w3, side * w2)
    w1 = kp[0] * wrap(phi1d - x[3])
    return state_derivative(x, [-sig * F1, w1, w2, w3])


def modes(ctrl: DipolarController, x: np.ndarray) -> tuple[float, float]:
    field = ctrl.field
    hg = heading(x[3:]) @ field.gradient(x[:3])
    xn = (x[:3] - field.goal.position) @ field.normal
    return (1.0 if hg >= 0 else -1.0), (1.0 if xn >= 0 else -1.0)


def moderate_states(ctrl: DipolarController, rng: np.random.Generator, n: int) -> np.ndarray:
    """Random states from which a step of up to 0.03 s stays well inside free space: the speed
    F1 = k_u |p - p_d|^2 + k_z |grad V|^2 is large near obstacles and far away."""
    out = []
    while len(out) < n:
        x = random_states(rng, ctrl.field, 1)[0]
        clearance = ctrl.field.world.clearance(x[:3], ctrl.field.vehicle_radius).distance
        if abs(ctrl.command(x)[0]) * 0.03 < 0.1 * clearance:
            out.append(x)
    return np.array(out)


def buffers(n: int = 6) -> list[np.ndarray]:
    return [np.empty(6) for _ in range(n)]


def test_held_rhs_is_the_law_in_its_own_modes():
    ctrl = paper_controller(Pose((5.0, 3.0, -2.0), (0.2, -0.3, 0.4)))
    rng = np.random.default_rng(31)
    for x in random_states(rng, ctrl.field, 50):
        sig, side = modes(ctrl, x)
        np.testing.assert_allclose(held_rhs(ctrl, x, sig, side), state_derivative(x, ctrl.command(x)),
                                   rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("general_goal", [False, True])
def test_rk4_step_with_held_modes_matches_handwritten_rk4(general_goal):
    goal = Pose((5.0, 3.0, -2.0), (0.2, -0.3, 0.4)) if general_goal else Pose()
    ctrl = paper_controller(goal)
    params, obstacles = pack(ctrl)
    rng = np.random.default_rng(32 + general_goal)
    checked = 0
    for x in moderate_states(ctrl, rng, 60):
        dt = 10 ** rng.uniform(-3, -1.5)
        sig, side = modes(ctrl, x)

        def f(y):
            return state_derivative(y, ctrl.command(y))

        # Hand-written classical RK4 with the law itself; keep the steps where the law's modes
        # stay those of the start at every stage (then holding them changes nothing).
        k1 = f(x)
        y2 = x + 0.5 * dt * k1
        k2 = f(y2)
        y3 = x + 0.5 * dt * k2
        k3 = f(y3)
        y4 = x + dt * k3
        k4 = f(y4)
        if any(modes(ctrl, y) != (sig, side) for y in (y2, y3, y4)):
            continue
        expected = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        kk1 = np.empty(6)
        _kernel.derivative(x, params, obstacles, sig, side, kk1, PAPER)
        np.testing.assert_allclose(kk1, k1, rtol=1e-12, atol=1e-12)
        out = np.empty(6)
        _kernel.rk4_step(x, dt, params, obstacles, sig, side, kk1, *buffers(4), out, PAPER)
        np.testing.assert_allclose(out, expected, rtol=1e-12, atol=1e-12)
        checked += 1
    assert checked >= 40


def test_switching_step_without_switch_is_plain_rk4():
    ctrl = paper_controller()
    params, obstacles = pack(ctrl)
    rng = np.random.default_rng(33)
    checked = 0
    for x in moderate_states(ctrl, rng, 20):
        dt = 0.01
        sig, side = modes(ctrl, x)
        k1 = np.empty(6)
        law0 = _kernel.derivative(x, params, obstacles, 0.0, 0.0, k1, PAPER)
        ref = np.empty(6)
        _kernel.rk4_step(x, dt, params, obstacles, sig, side, k1.copy(), *buffers(4), ref, PAPER)
        if modes(ctrl, ref) != (sig, side):
            continue
        out = np.empty(6)
        kk = k1.copy()
        r = _kernel.switching_step(x.copy(), dt, params, obstacles, True, np.zeros(1), 4, law0[5], law0[6],
                                   kk, *buffers(), out, PAPER)
        assert r[0] == 0
        np.testing.assert_array_equal(out, ref)
        # On return k1 holds the law's derivative at the new state, and the law's tuple is returned.
        law = np.empty(6)
        tup = _kernel.derivative(out, params, obstacles, 0.0, 0.0, law, PAPER)
        np.testing.assert_array_equal(kk, law)
        assert tuple(r[1:]) == tuple(tup)
        # locate=False: plain RK4 with the law evaluated at every stage (no held modes).
        out2 = np.empty(6)
        _kernel.switching_step(x.copy(), dt, params, obstacles, False, np.zeros(1), 4, law0[5],
                               law0[6], k1.copy(), *buffers(), out2, PAPER)
        ref2 = np.empty(6)
        _kernel.rk4_step(x, dt, params, obstacles, 0.0, 0.0, k1.copy(), *buffers(4), ref2, PAPER)
        np.testing.assert_array_equal(out2, ref2)
        checked += 1
    assert checked >= 15


def test_the_switch_is_located_by_illinois_to_the_bracket_width():
    """``locate_switch`` on held-mode steps across which u's sign switches: the bracket
    closes to ``LOCATE_WIDTH dt`` (or stops on an exact zero) in a few Illinois iterations
    (superlinear: at most 12 here; plain regula falsi, which never halves the stale end's
    value, took 19 on one of these steps), the switching function keeps its sign at ``a``
    and has left it at ``b``, and the switch time agrees with SciPy's ``brentq`` on the same
    held-mode step."""
    from scipy.optimize import brentq

    ctrl = paper_controller()
    params, obstacles = pack(ctrl)
    rng = np.random.default_rng(34)
    slot = 5  # u's switching function, h . grad V
    checked = 0
    for x in moderate_states(ctrl, rng, 400):
        dt = 0.03
        sig, side = modes(ctrl, x)
        k1 = np.empty(6)
        _kernel.derivative(x, params, obstacles, sig, side, k1, PAPER)
        out = np.empty(6)
        _kernel.rk4_step(x, dt, params, obstacles, sig, side, k1.copy(), *buffers(4), out, PAPER)
        fb = _kernel._switch_value(out, params, obstacles, sig, side, slot, PAPER)
        if _kernel._sign(fb) == sig or fb == 0.0:
            continue  # no switch of u within this step

        def value(t, x=x, sig=sig, side=side, k1=k1):
            y = np.empty(6)
            _kernel.rk4_step(x, t, params, obstacles, sig, side, k1.copy(), *buffers(4), y, PAPER)
            return _kernel._switch_value(y, params, obstacles, sig, side, slot, PAPER)

        b, a, iterations = _kernel.locate_switch(x, dt, fb, dt, params, obstacles, sig, side,
                                                 slot, sig, k1.copy(), *buffers(4), out, PAPER)
        assert 0.0 <= a < b <= dt
        at_b = value(b)
        # Closed, or stopped on an exact zero of the switching function.
        assert b - a <= _kernel.LOCATE_WIDTH * dt or at_b == 0.0, (a, b, iterations)
        assert iterations <= 12, iterations
        assert _kernel._sign(value(a)) == sig and (at_b == 0.0 or _kernel._sign(at_b) != sig)
        t = brentq(value, 0.0, dt, xtol=1e-15, rtol=4 * np.finfo(float).eps)
        assert abs(b - t) <= 2 * _kernel.LOCATE_WIDTH * dt, (b, t)
        checked += 1
    assert checked >= 10


def test_unswitched_step_is_switching_steps_step_bit_for_bit():
    """run's direct path for a step without sliding or switch (_unswitched_step) gives what
    switching_step gives, bit for bit, and says so exactly when no mode switched."""
    ctrl = paper_controller()
    params, obstacles = pack(ctrl)
    rng = np.random.default_rng(34)
    done_count = 0
    for x in moderate_states(ctrl, rng, 40):
        for locate in (True, False):
            dt = float(rng.choice([0.01, 0.03, 0.3]))  # long steps: some switch a mode
            k1 = np.empty(6)
            law0 = _kernel.derivative(x, params, obstacles, 0.0, 0.0, k1, PAPER)
            ref, kref = np.empty(6), k1.copy()
            r = _kernel.switching_step(x.copy(), dt, params, obstacles, locate, np.zeros(1), 4,
                                       law0[5], law0[6], kref, *buffers(), ref, PAPER)
            out, kk = np.empty(6), k1.copy()
            done, *tup = _kernel._unswitched_step(x, dt, params, obstacles, locate, law0[5],
                                                  law0[6], kk, out, PAPER)
            assert done == (r[0] == 0)
            if done:
                np.testing.assert_array_equal(out, ref)
                np.testing.assert_array_equal(kk, kref)
                assert tuple(tup) == tuple(r[1:])
                done_count += 1
    assert done_count >= 40


def reference_through_switch(ctrl: DipolarController, x0: np.ndarray, T: float, which: str):
    """Integrate the law over [0, T] mode by mode: DOP853 on the held-mode field until the
    switching function (h . grad V for u's sign, n . (p - p_d) for the side) crosses zero, then
    restart from the event point in the flipped mode. Returns (state, number of switches)."""
    field = ctrl.field
    sig, side = modes(ctrl, x0)

    def switching(_, y):
        if which == "u":
            return heading(y[3:]) @ field.gradient(y[:3])
        return (y[:3] - field.goal.position) @ field.normal

    t, x, events = 0.0, x0.copy(), 0
    while True:
        switching.terminal = True
        switching.direction = -(sig if which == "u" else side)  # leaving the current mode
        sol = solve_ivp(lambda _, y, sig=sig, side=side: held_rhs(ctrl, y, sig, side), (t, T), x,
                        method="DOP853", rtol=1e-13, atol=1e-13, events=switching)
        assert sol.success
        if sol.status != 1:
            return sol.y[:, -1], events
        t, x = float(sol.t_events[0][0]), sol.y_events[0][0]
        events += 1
        if which == "u":
            sig = -sig
        else:
            side = -side


def attitude_for(h: np.ndarray, bank: float) -> list[float]:
    return [bank, math.atan2(-h[2], math.hypot(h[0], h[1])), math.atan2(h[1], h[0])]


def u_switch_state(ctrl: DipolarController) -> np.ndarray:
    """Behind the plane, heading 0.02 rad off perpendicular to grad V on the +grad V side: the
    vehicle backs off (u < 0) while turning towards -grad V, so h . grad V crosses zero after
    about 6 ms, and u's sign switches."""
    p = np.array([-10.0, 10.0, 3.0])
    g = ctrl.field.gradient(p)
    g /= np.linalg.norm(g)
    e = np.cross(g, [0.0, 0.0, 1.0])
    e /= np.linalg.norm(e)
    return np.concatenate([p, attitude_for(math.cos(0.02) * e + math.sin(0.02) * g, 0.3)])


def side_switch_state(ctrl: DipolarController) -> np.ndarray:
    """2e-3 behind the dipole plane, flying forward (h . grad V < 0) with a heading that crosses
    the plane at about 0.12 units/s: n . (p - p_d) crosses zero after about 17 ms."""
    p = np.array([-2e-3, 5.0, 1.0])
    return np.concatenate([p, attitude_for(np.array([math.cos(1.0), -math.sin(1.0), 0.0]), 0.2)])


@pytest.mark.parametrize("which", ["u", "side"])
def test_switching_step_locates_the_switch(which):
    """A step across a switch, with locate=True, agrees with the mode-by-mode reference to
    ~1e-8: each piece is a smooth RK4 step (local error O(dt^5), here ~1e-10 .. 1e-8, measured
    2e-10 for u and 6e-9 for the side at dt = 0.02; halving dt divides it by ~30-50). Plain RK4
    across the discontinuity (locate=False) is off by ~1e-3: the test checks the location buys
    at least 1e4."""
    ctrl = paper_controller()
    params, obstacles = pack(ctrl)
    x0 = u_switch_state(ctrl) if which == "u" else side_switch_state(ctrl)
    sig, side = modes(ctrl, x0)
    assert (sig, side) == ((1.0, -1.0) if which == "u" else (-1.0, -1.0))
    slot = 6 if which == "u" else 7  # (events, u, w1, w2, w3, V, hg, xn)
    errors = {}
    for dt in (0.04, 0.02):
        expected, n_switch = reference_through_switch(ctrl, x0, dt, which)
        assert n_switch == 1
        # The other mode does not switch within the step.
        other = modes(ctrl, expected)[1 if which == "u" else 0]
        assert other == (side if which == "u" else sig)
        k1 = np.empty(6)
        law0 = _kernel.derivative(x0, params, obstacles, 0.0, 0.0, k1, PAPER)
        out = np.empty(6)
        r = _kernel.switching_step(x0.copy(), dt, params, obstacles, True, np.zeros(1), 4, law0[5],
                                   law0[6], k1, *buffers(), out, PAPER)
        assert r[0] >= 1
        assert math.copysign(1.0, r[slot]) == -(sig if which == "u" else side)  # switched at the end
        errors[dt] = np.abs(out - expected).max()
        k1 = np.empty(6)
        _kernel.derivative(x0, params, obstacles, 0.0, 0.0, k1, PAPER)
        plain = np.empty(6)
        _kernel.switching_step(x0.copy(), dt, params, obstacles, False, np.zeros(1), 4, law0[5],
                               law0[6], k1, *buffers(), plain, PAPER)
        plain_error = np.abs(plain - expected).max()
        assert plain_error > 1e-4
        assert errors[dt] <= 1e-4 * plain_error
    assert errors[0.02] <= 2e-8
    assert errors[0.02] <= errors[0.04] / 4  # converging (high order; the factor is 5-85 here)


@settings(max_examples=40, deadline=None)
@given(controllers(general_goal=True), st.integers(0, 2**32 - 1))
def test_curvature_along_heading_matches_hessian(case, seed):
    """``curvature_along`` (the sliding-mode denominator) equals ``h^T (Hess V) h`` of the field."""
    ctrl, _ = case
    field = ctrl.field
    params, obstacles = pack(ctrl)
    rng = np.random.default_rng(seed)
    scale = field.world.radius
    for p in free_points(rng, field.world, field.vehicle_radius, 5):
        h = heading(rng.uniform(-np.pi, np.pi, 3))
        hess = field.hessian(p)
        expected = h @ hess @ h
        got = _kernel.curvature_along(p[0], p[1], p[2], h[0], h[1], h[2], params, obstacles)
        # The Hessian is a sum of terms of size ~ D^(-1/k) = V / gamma that cancel far from
        # the goal for large k; both forms lose digits relative to that size, not to the sum.
        d = p - field.goal.position
        term = 2 * float(field.value(p)) / max(float(d @ d), 1e-300)
        assert got == pytest.approx(expected, rel=1e-8, abs=1e-8 * term + 1e-300 / scale)


def test_sliding_mode_holds_the_switching_function():
    """With the equivalent control, d(h . grad V)/dt = -gain * (h . grad V) along the flow."""
    sc = dn.scenarios.paper().replace(k_phi=2.0, k_u=2e-3)
    params, obstacles = _pack(sc)
    rng = np.random.default_rng(7)
    f = np.empty(6)
    checked = 0
    for _ in range(200):
        x = np.concatenate([rng.uniform(-60, 60, 3), rng.uniform(-np.pi, np.pi, 3)])
        if sc.world.distances(x[:3], 1.0).min() < 2.0:
            continue
        rot, curv, F1 = _kernel.sliding_terms(x, params, obstacles, -1.0, PAPER)
        pull = params[15] * _kernel.control(*x, params, obstacles, 0.0, -1.0, PAPER)[5]
        if not (curv > 0 and curv * F1 > abs(rot + pull)):
            continue  # the equivalent control would be clipped at +-F1 here
        _kernel.derivative(x, params, obstacles, _kernel.SLIDE, -1.0, f, PAPER)

        def hg(y):
            return _kernel.control(*y, params, obstacles, 0.0, -1.0, PAPER)[5]

        e = 1e-6
        rate = (hg(x + e * f) - hg(x - e * f)) / (2 * e)
        assert rate == pytest.approx(-params[15] * hg(x), rel=1e-5, abs=1e-9)
        checked += 1
    assert checked >= 5


# -- whole trajectories --------------------------------------------------------------------------


@pytest.fixture(scope="module")
def random_reference_scenarios():
    """Three random worlds and starts, found by simulating (so when a test asks, not while
    pytest collects: every xdist worker collects every file, and a simulation there compiled
    the kernel on a worker that might not run this file)."""
    # Not ones where plain RK4 chatters on h . grad V = 0 (u's sign flipping from stage to
    # stage): there a round-off difference picks the other branch of the discontinuous law,
    # and no two implementations agree to round-off.
    rng = np.random.default_rng(7)
    found = []
    while len(found) < 3:
        world = make_world(rng, 60.0, 4, 1.0, keep_origin_free=True)
        start = free_points(rng, world, 1.0, 1, min_clearance=10.0)[0]
        sc = Scenario(world=world, start=Pose(start, rng.uniform(-np.pi, np.pi, 3)), k_z=50.0,
                      k=float(rng.integers(2, 6)), time_step=0.02, duration=12.0)
        if dn.simulate(sc, locate_switches=False).metrics["u_sign_changes"] <= 2:
            found.append(sc)
    return found


def _reference_scenarios():
    paper = dn.scenarios.paper()
    yield pytest.param(paper, id="paper")
    yield pytest.param(paper.replace(field_kind="classic"), id="paper-classic")
    yield pytest.param(paper.replace(k_u=2e-3, k_phi=2.0), id="paper-spec-gains")
    # The other laws, bounds and the linear speed term: tests/test_laws.py, whose other runs
    # compile the same kernel variants.


@pytest.mark.parametrize("scenario", list(_reference_scenarios()))
def test_whole_trajectories_match_the_numpy_reference(scenario):
    assert_matches_the_numpy_reference(scenario)


@pytest.mark.parametrize("which", range(3))
def test_whole_trajectories_in_random_worlds_match_the_numpy_reference(
        random_reference_scenarios, which):
    assert_matches_the_numpy_reference(random_reference_scenarios[which])
