r"""Attitude kinematics and the vehicle model (docs/mathematics.md, "State, frames and model").

The state is :math:`\eta = [x, y, z, \phi_1, \phi_2, \phi_3]`: position in an earth-fixed
NED frame and the Euler angles bank :math:`\phi_1`, elevation :math:`\phi_2` and azimuth
:math:`\phi_3`. The body-to-earth rotation is

.. math::

    J_1(\phi) = R_z(\phi_3)\, R_y(\phi_2)\, R_x(\phi_1),

whose first column :math:`h(\phi) = [c_3 c_2,\; s_3 c_2,\; -s_2]` is the heading. The inputs are
the forward body speed :math:`u` and the Euler-angle rates :math:`w = \dot\phi` (eq. 2):

.. math::

    \dot p = h(\phi)\, u, \qquad \dot\phi = w.

Every function accepts a single attitude/state (last axis) or a stack of them (leading axes).

Examples
--------
>>> import numpy as np
>>> from dipolarnav import kinematics
>>> kinematics.heading([0.0, 0.0, np.pi / 2]).round(12)
array([0., 1., 0.])
>>> kinematics.body_rates([0.0, 0.0, 0.0], [0.1, 0.2, 0.3])
array([0.1, 0.2, 0.3])
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .._errors import DipolarNavError

__all__ = [
    "J1",
    "J2",
    "J2_inverse",
    "heading",
    "body_rates",
    "state_derivative",
]


def _angles(attitude: ArrayLike) -> tuple[np.ndarray, ...]:
    a = np.asarray(attitude, dtype=float)
    if a.shape[-1:] != (3,):
        raise DipolarNavError(f"attitude must have last axis of length 3, got shape {a.shape}")
    phi1, phi2, phi3 = a[..., 0], a[..., 1], a[..., 2]
    return np.sin(phi1), np.cos(phi1), np.sin(phi2), np.cos(phi2), np.sin(phi3), np.cos(phi3)


def _stack(rows: list[list[np.ndarray]]) -> np.ndarray:
    return np.stack([np.stack(np.broadcast_arrays(*r), axis=-1) for r in rows], axis=-2)


def J1(attitude: ArrayLike) -> np.ndarray:
    r"""Body-to-earth rotation :math:`R_z(\phi_3) R_y(\phi_2) R_x(\phi_1)` (Fossen).

    .. math::

        J_1 = \begin{bmatrix}
            c_3 c_2 & -s_3 c_1 + c_3 s_2 s_1 & s_3 s_1 + c_3 c_1 s_2 \\
            s_3 c_2 & c_3 c_1 + s_1 s_2 s_3 & -c_3 s_1 + s_2 s_3 c_1 \\
            -s_2 & c_2 s_1 & c_2 c_1
        \end{bmatrix}

    Parameters
    ----------
    attitude : array_like, shape (..., 3)
        ``(bank, elevation, azimuth)`` in radians.

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    s1, c1, s2, c2, s3, c3 = _angles(attitude)
    return _stack([
        [c3 * c2, -s3 * c1 + c3 * s2 * s1, s3 * s1 + c3 * c1 * s2],
        [s3 * c2, c3 * c1 + s1 * s2 * s3, -c3 * s1 + s2 * s3 * c1],
        [-s2, c2 * s1, c2 * c1],
    ])


def J2(attitude: ArrayLike) -> np.ndarray:
    r"""Body rates :math:`[p, q, r]` to Euler-angle rates.

    .. math::

        J_2 = \begin{bmatrix}
            1 & s_1 t_2 & c_1 t_2 \\ 0 & c_1 & -s_1 \\ 0 & s_1 / c_2 & c_1 / c_2
        \end{bmatrix}

    Singular at elevation :math:`\pm\pi/2` (gimbal lock), where its entries grow without bound;
    :func:`J2_inverse` is defined everywhere.

    Parameters
    ----------
    attitude : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    s1, c1, s2, c2, _, _ = _angles(attitude)
    t2 = s2 / c2
    zero, one = np.zeros_like(s1), np.ones_like(s1)
    return _stack([
        [one, s1 * t2, c1 * t2],
        [zero, c1, -s1],
        [zero, s1 / c2, c1 / c2],
    ])


def J2_inverse(attitude: ArrayLike) -> np.ndarray:
    r"""Euler-angle rates to body rates :math:`[p, q, r]`.

    .. math::

        J_2^{-1} = \begin{bmatrix}
            1 & 0 & -s_2 \\ 0 & c_1 & c_2 s_1 \\ 0 & -s_1 & c_2 c_1
        \end{bmatrix}

    Parameters
    ----------
    attitude : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)
    """
    s1, c1, s2, c2, _, _ = _angles(attitude)
    zero, one = np.zeros_like(s1), np.ones_like(s1)
    return _stack([
        [one, zero, -s2],
        [zero, c1, c2 * s1],
        [zero, -s1, c2 * c1],
    ])


def heading(attitude: ArrayLike) -> np.ndarray:
    r"""The heading (body x axis in the earth frame) :math:`h = [c_3 c_2, s_3 c_2, -s_2]`.

    Parameters
    ----------
    attitude : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3)
    """
    _, _, s2, c2, s3, c3 = _angles(attitude)
    return np.stack([c3 * c2, s3 * c2, 0.0 - s2], axis=-1)  # 0.0 - s2: no -0.0


def body_rates(attitude: ArrayLike, euler_rates: ArrayLike) -> np.ndarray:
    r"""Body angular rates :math:`(p, q, r)` from the Euler-angle rates :math:`(w_1, w_2, w_3)`.

    .. math::

        p = w_1 - s_2 w_3, \qquad q = c_1 w_2 + c_2 s_1 w_3, \qquad r = -s_1 w_2 + c_2 c_1 w_3

    ``r`` is the body yaw rate; the control law makes it zero through its bank command.

    Parameters
    ----------
    attitude : array_like, shape (..., 3)
    euler_rates : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3)
        ``(p, q, r)``.
    """
    s1, c1, s2, c2, _, _ = _angles(attitude)
    w = np.asarray(euler_rates, dtype=float)
    if w.shape[-1:] != (3,):
        raise DipolarNavError(f"euler_rates must have last axis of length 3, got shape {w.shape}")
    w1, w2, w3 = w[..., 0], w[..., 1], w[..., 2]
    return np.stack(np.broadcast_arrays(w1 - s2 * w3, c1 * w2 + c2 * s1 * w3,
                                        -s1 * w2 + c2 * c1 * w3), axis=-1)


def state_derivative(state: ArrayLike, command: ArrayLike) -> np.ndarray:
    r"""The model (eq. 2): :math:`\dot p = h(\phi) u`, :math:`\dot\phi = (w_1, w_2, w_3)`.

    Parameters
    ----------
    state : array_like, shape (..., 6)
        ``[x, y, z, phi1, phi2, phi3]``.
    command : array_like, shape (..., 4)
        ``[u, w1, w2, w3]``: forward body speed and Euler-angle rates.

    Returns
    -------
    ndarray, shape (..., 6)

    Examples
    --------
    >>> from dipolarnav.kinematics import state_derivative
    >>> state_derivative([0, 0, 0, 0, 0, 0], [2.0, 0.1, 0.2, 0.3])
    array([2. , 0. , 0. , 0.1, 0.2, 0.3])
    """
    s = np.asarray(state, dtype=float)
    c = np.asarray(command, dtype=float)
    if s.shape[-1:] != (6,):
        raise DipolarNavError(f"state must have last axis of length 6, got shape {s.shape}")
    if c.shape[-1:] != (4,):
        raise DipolarNavError(f"command must have last axis of length 4, got shape {c.shape}")
    velocity = heading(s[..., 3:]) * c[..., :1]
    return np.concatenate(np.broadcast_arrays(velocity, c[..., 1:]), axis=-1)
