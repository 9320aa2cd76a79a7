r"""The discontinuous feedback law (the paper's eq. 4, docs/mathematics.md), vectorised NumPy."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from ._errors import DipolarNavError
from ._field import DipolarField
from ._limits import as_points, check_gains, check_number
from .kinematics import heading

__all__ = ["DipolarController", "atan2", "sgn", "wrap"]

_STATE_NAMES = ("x", "y", "z", "phi1, bank", "phi2, elevation", "phi3, azimuth")


def sgn(a: ArrayLike) -> np.ndarray:
    """The paper's sign: ``+1`` for ``a >= 0`` (so ``sgn(0) = +1``), ``-1`` for ``a < 0``."""
    return np.where(np.asarray(a) >= 0, 1.0, -1.0)


def atan2(y: ArrayLike, x: ArrayLike) -> np.ndarray:
    """``arctan2`` with signed zeros made positive, so that ``atan2(0, 0) = 0`` always.

    IEEE ``atan2(-0.0, -0.0)`` is ``-pi``; the law's ``s * 0`` products produce such zeros.
    """
    return np.arctan2(np.asarray(y, dtype=float) + 0.0, np.asarray(x, dtype=float) + 0.0)


def wrap(angle: ArrayLike) -> np.ndarray:
    r"""Wrap angles to :math:`(-\pi, \pi]`."""
    a = np.asarray(angle, dtype=float)
    w = np.pi - np.mod(np.pi - a, 2 * np.pi)
    # np.mod can round up to exactly 2 pi (for a just above pi): that -pi is pi.
    return np.where(w <= -np.pi, w + 2 * np.pi, w)


class DipolarController:
    r"""The paper's discontinuous control law for the dipolar field.

    .. math::

        u = -\operatorname{sgn}(h(\phi)\cdot\nabla V)\, F_1, \qquad
        F_1 = k_u |p - p_d|^2 + k_z |\nabla V|^2, \qquad
        w_i = k_{\phi_i}\, \operatorname{wrap}(\phi_{id} - \phi_i),

    with :math:`s = \operatorname{sgn}(n\cdot(p - p_d))` and

    .. math::

        \phi_{3d} = \operatorname{atan2}(s V_y, s V_x), \quad
        \phi_{2d} = \operatorname{atan2}(-s V_z, \sqrt{V_x^2 + V_y^2}), \quad
        \phi_{1d} = \operatorname{atan2}(s \cos\phi_2\, w_3,\; s\, w_2).

    The heading is steered to :math:`s\nabla V/|\nabla V|`; the sign of :math:`u` keeps
    :math:`\dot V = -|h\cdot\nabla V| F_1 \le 0`, and :math:`\phi_{1d}` makes the body yaw rate
    :math:`r` zero. ``sgn(0) = +1`` and ``atan2(0, 0) = 0``.

    Parameters
    ----------
    field : DipolarField
    k_u, k_z : float
        Positive speed gains.
    k_phi : float or sequence of 3 floats
        Positive attitude gains :math:`(k_{\phi_1}, k_{\phi_2}, k_{\phi_3})`.

    Examples
    --------
    >>> import numpy as np
    >>> from dipolarnav import DipolarController, DipolarField, Pose, World
    >>> field = DipolarField(World(50.0), Pose(), vehicle_radius=1.0, k=4, eps=0.1)
    >>> ctrl = DipolarController(field, k_u=2e-3, k_z=2e4, k_phi=2.0)
    >>> ctrl.command([-10, 5, 0, 0, 0, 0]).shape
    (4,)
    """

    def __init__(self, field: DipolarField, *, k_u: float, k_z: float,
                 k_phi: float | Sequence[float]):
        if not isinstance(field, DipolarField):
            raise TypeError(f"field must be a DipolarField, got {type(field).__name__}")
        self.field = field
        self.k_u = check_number(k_u, "k_u")
        self.k_z = check_number(k_z, "k_z")
        self.k_phi = np.array(check_gains(k_phi, "k_phi"))

    def __repr__(self) -> str:
        return (f"DipolarController(field={self.field!r}, k_u={self.k_u:g}, k_z={self.k_z:g}, "
                f"k_phi={self.k_phi.tolist()})")

    def desired_attitude(self, state: ArrayLike) -> np.ndarray:
        """Desired ``(phi1d, phi2d, phi3d)`` for a state ``(6,)`` or ``(N, 6)``."""
        return self._evaluate(state)[1]

    def command(self, state: ArrayLike) -> np.ndarray:
        """The inputs ``[u, w1, w2, w3]``.

        Parameters
        ----------
        state : array_like, shape (6,) or (N, 6)
            ``[x, y, z, phi1, phi2, phi3]`` with the position in free space.

        Returns
        -------
        ndarray, shape (4,) or (N, 4)

        Raises
        ------
        DipolarNavError
            If an entry of the state is not finite (naming the entry, and the row of a batch).
        FreeSpaceError
            If a position is not in free space.
        """
        return self._evaluate(state)[0]

    def _evaluate(self, state: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
        s = as_points(state, "state", 6)
        finite = np.isfinite(s)
        if not finite.all():  # a NaN attitude would give a NaN command without a word
            rows = np.atleast_2d(finite)
            row = int(np.flatnonzero(~rows.all(axis=1))[0])
            col = int(np.flatnonzero(~rows[row])[0])
            where = (f"state[{col}] ({_STATE_NAMES[col]})" if s.ndim == 1
                     else f"state[{row}, {col}] (row {row}: {_STATE_NAMES[col]})")
            raise DipolarNavError(f"{where}: must be finite, got {np.atleast_2d(s)[row, col]}")
        p, phi = s[..., :3], s[..., 3:]
        field = self.field
        gv = field.gradient(p)
        d = p - field._goal_position
        side = sgn(d @ field._normal)
        vx, vy, vz = gv[..., 0], gv[..., 1], gv[..., 2]
        h = heading(phi)
        F1 = self.k_u * np.einsum("...i,...i->...", d, d) + self.k_z * np.einsum(
            "...i,...i->...", gv, gv)
        u = -sgn(np.einsum("...i,...i->...", h, gv)) * F1
        phi3d = atan2(side * vy, side * vx)
        phi2d = atan2(-side * vz, np.hypot(vx, vy))
        w2 = self.k_phi[1] * wrap(phi2d - phi[..., 1])
        w3 = self.k_phi[2] * wrap(phi3d - phi[..., 2])
        phi1d = atan2(side * np.cos(phi[..., 1]) * w3, side * w2)
        w1 = self.k_phi[0] * wrap(phi1d - phi[..., 0])
        return (np.stack(np.broadcast_arrays(u, w1, w2, w3), axis=-1),
                np.stack(np.broadcast_arrays(phi1d, phi2d, phi3d), axis=-1))
