"""Attitude kinematics (SPEC "State, frames, kinematics") against independent references.

References used here: SciPy's ``Rotation`` (Euler sequences), the defining identity of the
body angular velocity ``skew(omega_body) = J1^T dJ1/dt`` evaluated by central finite
differences, and the relative rotation ``J1(t-h)^T J1(t+h)`` converted to a rotation vector.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dipolarnav import kinematics
from dipolarnav.kinematics import J1, J2, J2_inverse, body_rates, heading, state_derivative

EPS = np.finfo(float).eps


def random_attitudes(rng: np.random.Generator, n: int, span: float = 2 * np.pi) -> np.ndarray:
    """Attitudes (bank, elevation, azimuth) drawn over [-span, span] in every angle.

    The span covers unwrapped angles too: nothing in the kinematics assumes wrapped input.
    """
    return rng.uniform(-span, span, size=(n, 3))


def skew_to_vector(m: np.ndarray) -> np.ndarray:
    return np.array([m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]]) / 2


# -- J1 --------------------------------------------------------------------------------------


def test_J1_matches_scipy_intrinsic_ZYX_and_extrinsic_xyz():
    rng = np.random.default_rng(1)
    att = random_attitudes(rng, 500)
    got = J1(att)
    assert got.shape == (500, 3, 3)
    # Rz(phi3) Ry(phi2) Rx(phi1): intrinsic Z-Y-X with [phi3, phi2, phi1] ...
    intrinsic = Rotation.from_euler("ZYX", att[:, ::-1]).as_matrix()
    # ... which is the same rotation as extrinsic x-y-z with [phi1, phi2, phi3].
    extrinsic = Rotation.from_euler("xyz", att).as_matrix()
    np.testing.assert_allclose(got, intrinsic, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got, extrinsic, rtol=0, atol=1e-12)
    # Single attitudes give the same matrix as the batch rows.
    for a, m in zip(att[:20], got[:20], strict=True):
        single = J1(a)
        assert single.shape == (3, 3)
        np.testing.assert_array_equal(single, m)


def test_J1_matches_spec_matrix_entries():
    # The SPEC's printed matrix, typed out independently.
    rng = np.random.default_rng(2)
    for p1, p2, p3 in random_attitudes(rng, 50):
        c1, s1, c2, s2, c3, s3 = np.cos(p1), np.sin(p1), np.cos(p2), np.sin(p2), np.cos(p3), np.sin(p3)
        expected = np.array([
            [c3 * c2, -s3 * c1 + c3 * s2 * s1, s3 * s1 + c3 * c1 * s2],
            [s3 * c2, c3 * c1 + s1 * s2 * s3, -c3 * s1 + s2 * s3 * c1],
            [-s2, c2 * s1, c2 * c1],
        ])
        np.testing.assert_allclose(J1([p1, p2, p3]), expected, rtol=0, atol=1e-15)


def test_J1_is_a_rotation():
    rng = np.random.default_rng(3)
    R = J1(random_attitudes(rng, 1000, span=10.0))
    eye = np.broadcast_to(np.eye(3), R.shape)
    np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, eye, rtol=0, atol=1e-14)
    np.testing.assert_allclose(R @ np.swapaxes(R, -1, -2), eye, rtol=0, atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, rtol=0, atol=1e-14)


def test_J1_elementary_rotations():
    a = 0.7
    c, s = np.cos(a), np.sin(a)
    Rx = np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    Ry = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    np.testing.assert_allclose(J1([a, 0, 0]), Rx, atol=1e-15)
    np.testing.assert_allclose(J1([0, a, 0]), Ry, atol=1e-15)
    np.testing.assert_allclose(J1([0, 0, a]), Rz, atol=1e-15)
    b, e = -1.1, 0.4
    np.testing.assert_allclose(J1([a, e, b]), J1([0, 0, b]) @ J1([0, e, 0]) @ J1([a, 0, 0]), atol=1e-15)


def test_J1_batch_shapes():
    rng = np.random.default_rng(4)
    att = random_attitudes(rng, 24).reshape(2, 3, 4, 3)
    R = J1(att)
    assert R.shape == (2, 3, 4, 3, 3)
    np.testing.assert_allclose(R[1, 2, 3], J1(att[1, 2, 3]), atol=0)
    with pytest.raises(ValueError):
        J1([0.0, 1.0])


# -- heading ------------------------------------------------------------------------------------


def test_heading_is_first_column_of_J1():
    rng = np.random.default_rng(5)
    att = random_attitudes(rng, 500)
    h = heading(att)
    assert h.shape == (500, 3)
    np.testing.assert_allclose(h, J1(att)[..., :, 0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(h, axis=-1), 1.0, atol=1e-15)
    # The heading is independent of the bank angle.
    att2 = att.copy()
    att2[:, 0] = rng.uniform(-np.pi, np.pi, 500)
    np.testing.assert_array_equal(heading(att2), h)
    # Body x axis from SciPy.
    np.testing.assert_allclose(h, Rotation.from_euler("xyz", att).apply([1.0, 0.0, 0.0]), atol=1e-12)
    assert heading([0.3, 0.2, 0.1]).shape == (3,)


def test_heading_NED_conventions():
    # Positive elevation points the nose up, i.e. towards -z (z is Down); azimuth pi/2 is East.
    np.testing.assert_allclose(heading([0, 0, 0]), [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(heading([0, np.pi / 2, 0]), [0, 0, -1], atol=1e-15)
    np.testing.assert_allclose(heading([0, 0, np.pi / 2]), [0, 1, 0], atol=1e-15)


# -- J2 and its inverse --------------------------------------------------------------------------


def test_J2_times_inverse_is_identity():
    rng = np.random.default_rng(6)
    att = random_attitudes(rng, 500)
    # Stay a little away from gimbal lock here; that regime has its own test below.
    att[:, 1] = rng.uniform(-1.4, 1.4, 500)
    A, Ainv = J2(att), J2_inverse(att)
    eye = np.broadcast_to(np.eye(3), A.shape)
    np.testing.assert_allclose(A @ Ainv, eye, atol=1e-14)
    np.testing.assert_allclose(Ainv @ A, eye, atol=1e-13)
    np.testing.assert_allclose(np.linalg.inv(Ainv), A, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("offset", [1e-2, 1e-4, 1e-6, 1e-8])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_J2_near_gimbal_lock(offset, sign):
    rng = np.random.default_rng(7)
    n = 50
    att = random_attitudes(rng, n)
    att[:, 1] = sign * (np.pi / 2 - offset)
    A, Ainv = J2(att), J2_inverse(att)
    # J2 has entries ~ 1/cos(phi2) ~ 1/offset: it blows up ...
    big = np.max(np.abs(A), axis=(-1, -2))
    assert np.all(big > 0.5 / offset)
    # ... while J2_inverse stays bounded (its entries are sines and cosines).
    assert np.all(np.abs(Ainv) <= 1.0 + 1e-15)
    # The products are still the identity. Rounding in an entry of J2 (size ~ 1/offset) is
    # ~ eps/offset in absolute terms and is multiplied by entries <= 1 of the inverse, so
    # the error bound scales like eps * |J2|; a factor 16 covers the few terms summed.
    tol = 16 * EPS * big[:, None, None]
    eye = np.eye(3)
    assert np.all(np.abs(A @ Ainv - eye) <= tol)
    assert np.all(np.abs(Ainv @ A - eye) <= tol)


def test_J2_inverse_rows_match_spec_body_rates():
    att = np.array([0.3, -0.4, 1.2])
    s1, c1, s2, c2 = np.sin(0.3), np.cos(0.3), np.sin(-0.4), np.cos(-0.4)
    expected = np.array([[1, 0, -s2], [0, c1, c2 * s1], [0, -s1, c2 * c1]])
    np.testing.assert_allclose(J2_inverse(att), expected, atol=1e-16)
    assert J2(np.zeros((5, 3))).shape == (5, 3, 3)
    assert J2_inverse(np.zeros((2, 5, 3))).shape == (2, 5, 3, 3)


# -- body rates ---------------------------------------------------------------------------------


def test_body_rates_equals_J2_inverse_times_w():
    rng = np.random.default_rng(8)
    att = random_attitudes(rng, 300)
    w = rng.normal(size=(300, 3))
    got = body_rates(att, w)
    assert got.shape == (300, 3)
    np.testing.assert_allclose(got, np.einsum("nij,nj->ni", J2_inverse(att), w), rtol=0, atol=1e-14)
    # And J2 maps them back to the Euler rates (away from gimbal lock).
    ok = np.abs(np.cos(att[:, 1])) > 0.1
    back = np.einsum("nij,nj->ni", J2(att[ok]), got[ok])
    np.testing.assert_allclose(back, w[ok], rtol=0, atol=1e-12)


def test_body_rates_match_angular_velocity_of_J1_path():
    """skew(omega_body) = J1^T dJ1/dt along phi(t) = phi0 + w t, by central differences."""
    rng = np.random.default_rng(9)
    h = 1e-5
    for _ in range(100):
        phi0 = rng.uniform(-np.pi, np.pi, 3)
        phi0[1] = rng.uniform(-1.5, 1.5)
        w = rng.normal(size=3)
        expected = body_rates(phi0, w)
        # Finite difference of J1: truncation ~ h^2 |w|^3, rounding ~ eps / h, both << 1e-8.
        dJ = (J1(phi0 + w * h) - J1(phi0 - w * h)) / (2 * h)
        omega_skew = J1(phi0).T @ dJ
        np.testing.assert_allclose(omega_skew, -omega_skew.T, atol=1e-8)  # skew-symmetric
        np.testing.assert_allclose(skew_to_vector(omega_skew), expected, rtol=0, atol=1e-8)
        # Same quantity through SciPy: the relative rotation over [t-h, t+h] in the body frame.
        rel = Rotation.from_matrix(J1(phi0 - w * h).T @ J1(phi0 + w * h))
        np.testing.assert_allclose(rel.as_rotvec() / (2 * h), expected, rtol=0, atol=1e-6)


def test_body_rates_broadcasting_and_examples():
    rng = np.random.default_rng(10)
    att = random_attitudes(rng, 7)
    w = np.array([0.1, -0.2, 0.3])
    got = body_rates(att, w)  # (7, 3) with (3,)
    assert got.shape == (7, 3)
    for a, g in zip(att, got, strict=True):
        np.testing.assert_allclose(body_rates(a, w), g, atol=0)
    got2 = body_rates(att[0], rng.normal(size=(4, 3)))  # (3,) with (4, 3)
    assert got2.shape == (4, 3)
    np.testing.assert_allclose(body_rates([0, 0, 0], [0.1, 0.2, 0.3]), [0.1, 0.2, 0.3], atol=0)
    # At zero bank, q = w2 and r = cos(phi2) w3.
    np.testing.assert_allclose(body_rates([0, 0.5, 0], [0, 0.2, 0.3]),
                               [-np.sin(0.5) * 0.3, 0.2, np.cos(0.5) * 0.3], atol=1e-16)
    with pytest.raises(ValueError):
        body_rates([0, 0, 0], [1.0, 2.0])


# -- the model -----------------------------------------------------------------------------------


def test_state_derivative_values():
    rng = np.random.default_rng(11)
    states = rng.normal(size=(200, 6)) * [10, 10, 10, 3, 3, 3]
    commands = rng.normal(size=(200, 4))
    got = state_derivative(states, commands)
    assert got.shape == (200, 6)
    np.testing.assert_allclose(got[:, :3], heading(states[:, 3:]) * commands[:, :1], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(got[:, 3:], commands[:, 1:])
    # Forward speed along the body x axis, none along body y and z (no sideslip or heave).
    body_velocity = np.einsum("nji,nj->ni", J1(states[:, 3:]), got[:, :3])
    np.testing.assert_allclose(body_velocity[:, 0], commands[:, 0], atol=1e-14)
    np.testing.assert_allclose(body_velocity[:, 1:], 0.0, atol=1e-14)
    # Position and Euler angles do not enter except through the heading.
    for s, c, g in zip(states[:10], commands[:10], got[:10], strict=True):
        np.testing.assert_array_equal(state_derivative(s, c), g)
    np.testing.assert_allclose(state_derivative([0, 0, 0, 0, 0, 0], [2.0, 0.1, 0.2, 0.3]),
                               [2.0, 0, 0, 0.1, 0.2, 0.3], atol=0)


def test_state_derivative_broadcasting():
    rng = np.random.default_rng(12)
    states = rng.normal(size=(5, 6))
    command = rng.normal(size=4)
    got = state_derivative(states, command)  # (5, 6) with (4,)
    assert got.shape == (5, 6)
    for s, g in zip(states, got, strict=True):
        np.testing.assert_array_equal(state_derivative(s, command), g)
    commands = rng.normal(size=(5, 4))
    got = state_derivative(states[0], commands)  # (6,) with (5, 4)
    assert got.shape == (5, 6)
    np.testing.assert_array_equal(got[3], state_derivative(states[0], commands[3]))
    assert state_derivative(np.zeros((2, 3, 6)), np.zeros((2, 3, 4))).shape == (2, 3, 6)
    assert state_derivative(np.zeros((2, 1, 6)), np.zeros((3, 4))).shape == (2, 3, 6)
    with pytest.raises(ValueError):
        state_derivative(np.zeros(5), np.zeros(4))
    with pytest.raises(ValueError):
        state_derivative(np.zeros(6), np.zeros(3))


def test_module_exports():
    assert set(kinematics.__all__) == {"J1", "J2", "J2_inverse", "heading", "body_rates",
                                       "state_derivative"}
