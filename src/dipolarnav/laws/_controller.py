r"""The discontinuous feedback law (the paper's eq. 4, docs/mathematics.md, and its variants in
:mod:`dipolarnav.laws`), vectorised NumPy."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from .._errors import DipolarNavError
from ..model._angles import atan2, sgn, wrap
from ..model._field import DipolarField
from ..model._limits import as_points, check_gains, check_number, shown
from ..model.kinematics import heading
from . import LAWS, LEVEL_ANGLE, LawGains
from ._speed import speed_bound_reference

__all__ = ["DipolarController", "atan2", "sgn", "wrap"]

_STATE_NAMES = ("x", "y", "z", "phi1, bank", "phi2, elevation", "phi3, azimuth")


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
    law : str
        The attitude law, a name in :data:`dipolarnav.laws.LAWS`: ``"paper"`` (above, the
        default), ``"settling_bank"`` or ``"body_rate"``.
    max_speed : float, optional
        Bound on :math:`|u|`: :math:`F_1` is replaced by :math:`\min(F_1, u_{max})`, so
        :math:`u` keeps its sign and :math:`\dot V \le 0` still holds.
    max_rates : float or sequence of 3 floats, optional
        Bounds on the law's rates: the Euler rates, or :math:`p, q, r` for ``"body_rate"``.
    level_angle : float
        Heading error (rad) at which the levelling laws are half-way to the goal's bank.
    k_l : float
        Speed gain on :math:`|p - p_d|` (0: the paper's :math:`F_1`).
    approach_rate : float, optional
        Bound on :math:`F_1 / |p - p_d|` in 1/s (default: none): :math:`F_1` is replaced by
        :math:`\min(F_1, a |p - p_d|)`, so that the speed, and with it the turning radius,
        shrinks with the distance to the goal; :math:`u` keeps its sign.

    Raises
    ------
    DipolarNavError
        If a gain or bound is invalid.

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
                 k_phi: float | Sequence[float], law: str = "paper",
                 max_speed: float | None = None,
                 max_rates: float | Sequence[float] | None = None,
                 level_angle: float = LEVEL_ANGLE, k_l: float = 0.0,
                 approach_rate: float | None = None):
        if not isinstance(field, DipolarField):
            raise TypeError(f"field must be a DipolarField, got {type(field).__name__}")
        self.field = field
        self.k_u = check_number(k_u, "k_u")
        self.k_z = check_number(k_z, "k_z")
        self.k_phi = np.array(check_gains(k_phi, "k_phi"))
        if not isinstance(law, str) or law not in LAWS:
            raise DipolarNavError(f"law must be one of {', '.join(map(repr, LAWS))}, got {shown(law)}")
        self.law = law
        self.max_speed = math.inf if max_speed is None else check_number(max_speed, "max_speed")
        # No bound on a rate is inf; any other bound is a positive number.
        bounds = (math.inf,) * 3 if max_rates is None else check_gains(
            max_rates, "max_rates", allow_infinite=True)
        self.max_rates = np.array(bounds, dtype=float)
        self.level_angle = check_number(level_angle, "level_angle")
        self.k_l = check_number(k_l, "k_l", bound="non-negative")
        self.approach_rate = (math.inf if approach_rate is None
                              else check_number(approach_rate, "approach_rate",
                                                bound="non-negative"))

    def __repr__(self) -> str:
        extra = "" if self.law == "paper" else f", law={self.law!r}"
        if self.max_speed != math.inf:
            extra += f", max_speed={self.max_speed:g}"
        if np.any(self.max_rates != math.inf):
            extra += f", max_rates={self.max_rates.tolist()}"
        if self.k_l:
            extra += f", k_l={self.k_l:g}"
        if self.approach_rate != math.inf:
            extra += f", approach_rate={self.approach_rate:g}"
        return (f"DipolarController(field={self.field!r}, k_u={self.k_u:g}, k_z={self.k_z:g}, "
                f"k_phi={self.k_phi.tolist()}{extra})")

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
        h = heading(phi)
        F1 = speed_bound_reference(np.einsum("...i,...i->...", d, d),
                                   np.einsum("...i,...i->...", gv, gv), k_u=self.k_u,
                                   k_z=self.k_z, k_l=self.k_l, max_speed=self.max_speed,
                                   approach_rate=self.approach_rate)
        u = -sgn(np.einsum("...i,...i->...", h, gv)) * F1
        gains = LawGains(self.k_phi, self.max_rates, float(field.goal.attitude[0]),
                         self.level_angle)
        rates, desired = LAWS[self.law].reference(phi, gv, side, gains)
        return np.concatenate([u[..., None], rates], axis=-1), desired
