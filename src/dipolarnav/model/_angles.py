"""Angle helpers of the NumPy definitions: the paper's sign, a sign-safe atan2, wrapping."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["atan2", "heading_of", "sgn", "wrap", "wrap_angle"]

_TWO_PI = 2 * math.pi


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


def wrap_angle(angle: float) -> float:
    """:func:`wrap` of one float, without NumPy (the same bits: Python's float ``%`` is
    NumPy's ``mod``): for code that wraps a few angles at a time, where NumPy's overhead on
    small arrays would be most of the cost."""
    w = math.pi - (math.pi - angle) % _TWO_PI
    return w + _TWO_PI if w <= -math.pi else w


def heading_of(elevation: float, azimuth: float) -> tuple[float, float, float]:
    """The unit body x axis in the earth frame, ``(c3 c2, s3 c2, -s2)``, of one attitude's
    elevation and azimuth, as floats (:attr:`dipolarnav.Pose.heading` is its array)."""
    c2 = math.cos(elevation)
    return math.cos(azimuth) * c2, math.sin(azimuth) * c2, -math.sin(elevation)
