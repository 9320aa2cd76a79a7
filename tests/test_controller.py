"""The discontinuous control law (SPEC eq. 4) and its helpers sgn, wrap and atan2.

What is checked is what the law is for: the desired heading is s grad V / |grad V|, the bank
command makes the body yaw rate zero, and dV/dt = -|h . grad V| F1 <= 0, plus the SPEC's
conventions sgn(0) = +1, atan2(0, 0) = 0 and angle errors wrapped to (-pi, pi].
"""

from __future__ import annotations

import numpy as np
import pytest
from _worlds import EPS, HYPOTHESIS, controllers, random_states
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from dipolarnav import DipolarController, DipolarField, FreeSpaceError, Pose, Sphere, World
from dipolarnav.kinematics import J1, body_rates, heading
from dipolarnav.laws._controller import atan2, sgn, wrap
from dipolarnav.model._angles import wrap_angle

# -- random worlds and states -----------------------------------------------------------------------








def paper_controller(goal: Pose | None = None) -> DipolarController:
    world = World(150.0, [Sphere((-33, 91, 23), 10), Sphere((-26, 8, 7), 7), Sphere((-81, -67, -25), 19)])
    field = DipolarField(world, goal or Pose(), vehicle_radius=1.0, k=4, eps=0.1)
    return DipolarController(field, k_u=2e-3, k_z=2e4, k_phi=(2.0, 2.0, 2.0))


def side_of(field: DipolarField, p: np.ndarray) -> np.ndarray:
    return np.where((p - field.goal.position) @ field.normal >= 0, 1.0, -1.0)


# -- the law's purposes -------------------------------------------------------------------------------


@HYPOTHESIS
@given(controllers())
def test_desired_heading_is_signed_normalised_gradient(case):
    ctrl, rng = case
    field = ctrl.field
    X = random_states(rng, field, 30)
    desired = ctrl.desired_attitude(X)
    assert desired.shape == (30, 3)
    g = field.gradient(X[:, :3])
    norm = np.linalg.norm(g, axis=1)
    ok = norm > 0  # |grad V| underflows only where V is flat to the last bit
    expected = side_of(field, X[:, :3])[:, None] * g / np.where(ok, norm, 1.0)[:, None]
    # heading() uses elevation and azimuth only: desired[..., 1:] with any bank.
    got = heading(desired)
    np.testing.assert_allclose(got[ok], expected[ok], rtol=0, atol=1e-12)
    # Desired angles are in the principal ranges of atan2.
    assert np.all(np.abs(desired[:, 1]) <= np.pi / 2)
    assert np.all(np.abs(desired) <= np.pi)


@HYPOTHESIS
@given(controllers())
def test_bank_command_zeroes_body_yaw_rate(case):
    ctrl, rng = case
    X = random_states(rng, ctrl.field, 30)
    cmd = ctrl.command(X)
    phi1d = ctrl.desired_attitude(X)[:, 0]
    # w2 and w3 do not depend on phi1, so setting the bank to phi1d keeps them ...
    Y = X.copy()
    Y[:, 3] = phi1d
    cmd_y = ctrl.command(Y)
    np.testing.assert_array_equal(cmd_y[:, 2:], cmd[:, 2:])
    np.testing.assert_array_equal(ctrl.desired_attitude(Y)[:, 0], phi1d)
    assert np.all(cmd_y[:, 1] == 0.0)  # ... and the bank error is zero
    # ... and at that bank the body yaw rate r = -s1 w2 + c2 c1 w3 vanishes to round-off.
    r = body_rates(Y[:, 3:], cmd_y[:, 1:])[:, 2]
    scale = np.abs(cmd_y[:, 2]) + np.abs(cmd_y[:, 3])
    assert np.all(np.abs(r) <= 4 * EPS * scale)
    # With any other bank it does not in general: the test is not vacuous.
    r_x = body_rates(X[:, 3:], cmd[:, 1:])[:, 2]
    assert np.any(np.abs(r_x) > 1e-3 * scale)


@HYPOTHESIS
@given(controllers())
def test_potential_never_increases(case):
    ctrl, rng = case
    field = ctrl.field
    X = random_states(rng, field, 30)
    cmd = ctrl.command(X)
    u = cmd[:, 0]
    g = field.gradient(X[:, :3])
    h = heading(X[:, 3:])
    hg = np.einsum("ni,ni->n", h, g)
    dV = hg * u  # dV/dt = grad V . p_dot, p_dot = h u
    d = X[:, :3] - field.goal.position
    F1 = ctrl.k_u * np.einsum("ni,ni->n", d, d) + ctrl.k_z * np.einsum("ni,ni->n", g, g)
    assert np.all(dV <= 0.0)
    np.testing.assert_allclose(dV, -np.abs(hg) * F1, rtol=1e-14, atol=0)
    np.testing.assert_allclose(u, -sgn(hg) * F1, rtol=1e-14, atol=0)
    # And the attitude rates are the wrapped errors to the desired angles.
    desired = ctrl.desired_attitude(X)
    np.testing.assert_allclose(cmd[:, 1:], ctrl.k_phi * wrap(desired - X[:, 3:]), rtol=0, atol=1e-15)


# -- conventions: sgn(0) = +1, atan2(0, 0) = 0, wrap ------------------------------------------------------


def test_sgn():
    np.testing.assert_array_equal(sgn([0.0, -0.0, 1e-300, -1e-300, 3.0, -2.0]), [1, 1, 1, -1, 1, -1])
    assert sgn(0.0) == 1.0


def test_sgn_zero_in_the_law():
    """Heading exactly perpendicular to grad V (h . grad V = 0 in floating point): u = -F1.

    Goal at the origin with zero attitude (n = e_x), the point on the dipole plane x = 0 and
    the obstacle centred on it: then dV/dx is exactly 0 and the heading e_x is exactly
    perpendicular to grad V. The point also lies exactly on the plane, where s = sgn(0) = +1.
    """
    world = World(50.0, [Sphere((0.0, 20.0, 5.0), 6.0)])
    field = DipolarField(world, Pose(), vehicle_radius=1.0, k=4, eps=0.1)
    ctrl = DipolarController(field, k_u=2e-3, k_z=2e4, k_phi=2.0)
    for p in [(0.0, 7.0, -3.0), (0.0, -12.0, 4.0), (0.0, 30.0, 20.0)]:
        p = np.array(p)
        g = field.gradient(p)
        assert g[0] == 0.0 and np.linalg.norm(g) > 0
        state = np.concatenate([p, [0.3, 0.0, 0.0]])  # heading e_x, any bank
        assert heading(state[3:]) @ g == 0.0
        F1 = ctrl.k_u * (p @ p) + ctrl.k_z * (g @ g)
        u = ctrl.command(state)[0]
        assert u == -F1
        # s = +1 on the plane: the desired heading is +grad V / |grad V|, not -grad V / |grad V|.
        np.testing.assert_allclose(heading(ctrl.desired_attitude(state)), g / np.linalg.norm(g), atol=1e-15)


def test_dipole_side_uses_goal_normal():
    """For a general goal, s = sgn(n . (p - p_d)), not sgn(x)."""
    goal = Pose((5.0, -4.0, 2.0), (0.0, 0.0, np.pi / 2))  # n = e_y
    ctrl = paper_controller(goal)
    field = ctrl.field
    np.testing.assert_allclose(field.normal, [0, 1, 0], atol=1e-15)
    # x < x_d but in front of the plane (y > y_d): s = +1; and the reverse.
    for p, s in [((-20.0, 10.0, 0.0), 1.0), ((30.0, -30.0, 0.0), -1.0), ((5.0, -4.0, 9.0), 1.0)]:
        p = np.array(p)
        g = field.gradient(p)
        state = np.concatenate([p, [0.0, 0.2, 0.1]])
        np.testing.assert_allclose(heading(ctrl.desired_attitude(state)), s * g / np.linalg.norm(g),
                                   atol=1e-14)


def test_atan2_signed_zeros():
    for y in (0.0, -0.0):
        for x in (0.0, -0.0):
            got = atan2(y, x)
            assert got == 0.0 and not np.signbit(got), (y, x)
    assert np.arctan2(-0.0, -0.0) == -np.pi  # what the helper protects against
    rng = np.random.default_rng(20)
    y, x = rng.normal(size=(2, 100))
    np.testing.assert_array_equal(atan2(y, x), np.arctan2(y, x))
    assert atan2(1.0, -0.0) == np.pi / 2
    assert atan2(0.0, -1.0) == np.pi
    assert atan2(-0.0, -1.0) == np.pi  # signed zero made positive: the branch cut is +pi


def test_atan2_zero_zero_in_the_law():
    """Behind the plane on the goal axis, aligned: every s * 0 product is a negative zero.

    At p = (x, 0, 0), x < 0, the gradient is (V_x, 0, 0) and s = -1; with zero attitude the
    errors w2, w3 are zero, so phi1d = atan2(s cos(phi2) w3, s w2) = atan2(-0, -0), which IEEE
    atan2 makes -pi (a bank command of -pi and w1 = -k pi). The SPEC's atan2(0, 0) = 0 gives 0.
    """
    world = World(50.0, [Sphere((-30.0, 0.0, 0.0), 6.0)])
    ctrl = DipolarController(DipolarField(world, Pose(), vehicle_radius=1.0, k=4, eps=0.1),
                             k_u=2e-3, k_z=2e4, k_phi=2.0)
    for x in (-5.0, -15.0, 3.0, 30.0):
        state = np.array([x, 0.0, 0.0, 0.0, 0.0, 0.0])
        g = ctrl.field.gradient(state[:3])
        assert g[1] == 0.0 and g[2] == 0.0
        cmd = ctrl.command(state)
        np.testing.assert_array_equal(ctrl.desired_attitude(state), [0.0, 0.0, 0.0])
        np.testing.assert_array_equal(cmd[1:], [0.0, 0.0, 0.0])
        # Flying forward (u > 0) along n from behind, backwards in front; either way V decreases.
        assert np.sign(cmd[0]) == -np.sign(x)


def test_wrap_special_values():
    assert wrap(np.pi) == np.pi
    assert wrap(-np.pi) == np.pi
    assert wrap(3 * np.pi) == np.pi
    assert wrap(-3 * np.pi) == np.pi
    assert wrap(0.0) == 0.0
    np.testing.assert_allclose(wrap(-3 * np.pi / 2), np.pi / 2, atol=1e-15)
    np.testing.assert_allclose(wrap(2 * np.pi + 0.5), 0.5, atol=1e-15)
    np.testing.assert_allclose(wrap([7.0, -7.0]), [7.0 - 2 * np.pi, -7.0 + 2 * np.pi], atol=1e-15)


@settings(max_examples=300, deadline=None)
@given(st.floats(-1e4, 1e4))
def test_wrap_range_and_equivalence(a):
    w = float(wrap(a))
    assert -np.pi < w <= np.pi
    # wrap(a) differs from a by a multiple of 2 pi (to the rounding of a).
    turns = (a - w) / (2 * np.pi)
    assert abs(turns - round(turns)) <= 4 * EPS * (1 + abs(a))
    if -np.pi < a <= np.pi and abs(abs(a) - np.pi) > 1e-12:
        assert abs(w - a) <= 4 * EPS * np.pi  # absolute accuracy: wrap(1e-60) is 0.0


def test_wrap_at_the_ulps_around_pi():
    # Regression: wrap(nextafter(pi, inf)) was -pi (np.mod(-4.4e-16, 2 pi) rounds to 2 pi),
    # outside (-pi, pi]; fixed in 14ca363. Both ends, and odd multiples of pi.
    for centre in (np.pi, -np.pi, 3 * np.pi, -5 * np.pi):
        a = centre
        for _ in range(4):
            a = np.nextafter(a, np.inf)
            for b in (a, 2 * centre - a):
                w = float(wrap(b))
                assert -np.pi < w <= np.pi, (b, w)
                assert abs(np.cos(w) - np.cos(b)) <= 1e-14 and abs(np.sin(w) - np.sin(b)) <= 1e-14


@settings(max_examples=500, deadline=None)
@given(st.one_of(st.floats(-50.0, 50.0), st.floats(allow_nan=True, allow_infinity=True),
                 st.sampled_from([np.pi, -np.pi, np.nextafter(np.pi, 4.0),
                                  np.nextafter(-np.pi, -4.0), 3 * np.pi, -3 * np.pi, -0.0])))
def test_wrap_of_one_float_is_wraps_bits(a):
    """The metrics wrap their three angles with wrap_angle, without NumPy: the same bits."""
    with np.errstate(invalid="ignore"):
        ref = float(wrap(a))
    got = wrap_angle(a)
    assert np.float64(got).tobytes() == np.float64(ref).tobytes() or (np.isnan(got)
                                                                      and np.isnan(ref))


def test_unwrapped_start_gives_identical_commands():
    """SPEC Decision: angle errors are wrapped, so phi3 = -3 pi / 2 is the same as pi / 2."""
    ctrl = paper_controller()
    start = np.array([-9.0, 90.0, 30.0, 0.0, np.pi / 4, -3 * np.pi / 2])  # the paper's start
    same = start.copy()
    same[5] = np.pi / 2
    phi3d = ctrl.desired_attitude(start)[2]
    # phi3d = -2.60 here: from -3 pi / 2 the plain difference is +2.11, from pi / 2 it is -4.17,
    # more than half a turn. Only with wrapped errors do the two starts give the same command.
    assert abs(phi3d - same[5]) > np.pi
    np.testing.assert_allclose(ctrl.command(start), ctrl.command(same), rtol=1e-13, atol=1e-13)
    np.testing.assert_allclose(ctrl.command(start)[3], ctrl.k_phi[2] * wrap(phi3d - np.pi / 2), atol=1e-14)
    # Whole turns on every angle change nothing either.
    rng = np.random.default_rng(21)
    X = random_states(rng, ctrl.field, 20)
    turns = rng.integers(-3, 4, size=(20, 3)) * 2 * np.pi
    Y = X.copy()
    Y[:, 3:] += turns
    np.testing.assert_allclose(ctrl.command(Y), ctrl.command(X), rtol=1e-11, atol=1e-11)


# -- general goal pose ---------------------------------------------------------------------------------------


def test_rotating_the_whole_scene_about_the_workspace_centre():
    """The workspace is centred at the origin, so translations are not symmetries of the problem,
    but rotations Q about the origin are: rotating obstacles, goal position and goal attitude
    (J1(phi_d') = Q J1(phi_d)) maps V to V o Q^T. The law's frame-free parts must follow: V and
    u are invariant, grad V and the desired heading rotate with Q. Starting from a goal with zero
    attitude, this checks the general-goal law (n != e_x, p_d != 0) against the paper's case.
    """
    rng = np.random.default_rng(22)
    base = paper_controller(Pose((10.0, -5.0, 3.0)))
    fb = base.field
    for _ in range(5):
        Q = Rotation.random(random_state=rng).as_matrix()
        world = World(150.0, [Sphere(Q @ o.center, o.radius) for o in fb.world.obstacles])
        att = Rotation.from_matrix(Q @ J1(fb.goal.attitude)).as_euler("ZYX")[::-1]
        goal = Pose(Q @ fb.goal.position, att)
        field = DipolarField(world, goal, vehicle_radius=1.0, k=4, eps=0.1)
        ctrl = DipolarController(field, k_u=base.k_u, k_z=base.k_z, k_phi=base.k_phi)
        np.testing.assert_allclose(field.normal, Q @ fb.normal, atol=1e-14)
        X = random_states(rng, fb, 20)
        P = X[:, :3] @ Q.T
        att_rot = Rotation.from_matrix(Q @ J1(X[:, 3:])).as_euler("ZYX")[:, ::-1]
        Y = np.concatenate([P, att_rot], axis=1)
        np.testing.assert_allclose(heading(Y[:, 3:]), heading(X[:, 3:]) @ Q.T, atol=1e-13)
        np.testing.assert_allclose(field.value(P), fb.value(X[:, :3]), rtol=1e-11)
        np.testing.assert_allclose(field.gradient(P), fb.gradient(X[:, :3]) @ Q.T, rtol=1e-9,
                                   atol=1e-10 * np.abs(fb.gradient(X[:, :3])).max())
        np.testing.assert_allclose(ctrl.command(Y)[:, 0], base.command(X)[:, 0], rtol=1e-9)
        np.testing.assert_allclose(heading(ctrl.desired_attitude(Y)),
                                   heading(base.desired_attitude(X)) @ Q.T, atol=1e-9)


def test_general_goal_law_properties():
    goal = Pose((20.0, -30.0, 10.0), (0.7, -0.5, 2.5))
    ctrl = paper_controller(goal)
    field = ctrl.field
    rng = np.random.default_rng(23)
    X = random_states(rng, field, 200)
    cmd = ctrl.command(X)
    g = field.gradient(X[:, :3])
    hg = np.einsum("ni,ni->n", heading(X[:, 3:]), g)
    assert np.all(hg * cmd[:, 0] <= 0)
    expected = side_of(field, X[:, :3])[:, None] * g / np.linalg.norm(g, axis=1)[:, None]
    np.testing.assert_allclose(heading(ctrl.desired_attitude(X)), expected, atol=1e-12)
    Y = X.copy()
    Y[:, 3] = ctrl.desired_attitude(X)[:, 0]
    cy = ctrl.command(Y)
    r = body_rates(Y[:, 3:], cy[:, 1:])[:, 2]
    assert np.all(np.abs(r) <= 4 * EPS * (np.abs(cy[:, 2]) + np.abs(cy[:, 3])))
    # Both sides of the dipole plane are represented.
    assert set(side_of(field, X[:, :3])) == {-1.0, 1.0}
    # At the goal: u = 0 (F1 = 0) and, with the goal attitude, all rates vanish.
    at_goal = ctrl.command(goal.state)
    np.testing.assert_allclose(at_goal[0], 0.0, atol=0)


# -- shapes ----------------------------------------------------------------------------------------------


def test_shapes_rows_and_errors():
    ctrl = paper_controller(Pose((3.0, 1.0, -2.0), (0.1, 0.2, 0.3)))
    rng = np.random.default_rng(24)
    X = random_states(rng, ctrl.field, 25)
    batch = ctrl.command(X)
    assert batch.shape == (25, 4)
    assert ctrl.desired_attitude(X).shape == (25, 3)
    for x, row in zip(X, batch, strict=True):
        single = ctrl.command(x)
        assert single.shape == (4,)
        assert ctrl.desired_attitude(x).shape == (3,)
        np.testing.assert_allclose(single, row, rtol=1e-12, atol=1e-14)
    assert ctrl.command(X[:1]).shape == (1, 4)
    for bad in [np.zeros(5), np.zeros((2, 7)), np.zeros((2, 2, 6))]:
        with pytest.raises(ValueError):
            ctrl.command(bad)
    with pytest.raises(FreeSpaceError, match="obstacle 1"):
        ctrl.command([-26.0, 8.0, 7.0, 0.0, 0.0, 0.0])
    with pytest.raises(FreeSpaceError, match="boundary"):
        ctrl.command([[0.0, 0.0, 0.0, 0, 0, 0], [0.0, 0.0, 160.0, 0, 0, 0]])
    field = ctrl.field
    for bad in [dict(k_u=0.0), dict(k_z=-1.0), dict(k_phi=(1.0, 0.0, 1.0)), dict(k_phi=np.nan)]:
        with pytest.raises(ValueError):
            DipolarController(field, **{**dict(k_u=1.0, k_z=1.0, k_phi=1.0), **bad})
    with pytest.raises(TypeError):
        DipolarController(None, k_u=1.0, k_z=1.0, k_phi=1.0)
