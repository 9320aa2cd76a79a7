"""The law in vector form (dipolarnav.laws._vector) against the scalar law of the per-run kernel.

The vector form takes the heading's errors as the angle of the desired direction in the frame
turned by the attitude (one atan2 each, no wrap); the scalar law as ``wrap(atan2(...) - phi)``.
Both are the same angle in ``(-pi, pi]`` to round-off, for every size of the gradient, and
where it vanishes (wholly, or in the horizontal plane) both follow ``atan2(0, 0) = 0``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit

from dipolarnav.laws._paper import heading_errors
from dipolarnav.laws._vector import turn_rates
from dipolarnav.model._vector_math import vsincos

RNG = np.random.default_rng(20261223)


@njit(error_model="numpy")
def _vector(a2, a3, g, side, bound, out):
    for i in range(a2.size):
        s2, c2 = vsincos(a2[i])
        s3, c3 = vsincos(a3[i])
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = turn_rates(
            s2, c2, s3, c3, g[i, 0], g[i, 1], g[i, 2], side[i], 2.0, 3.0, bound, bound)


def _scalar(a2, a3, g, side):
    return np.array([heading_errors(a2[i], a3[i], *g[i], side[i]) for i in range(a2.size)])


def _angle_gap(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """|a - b| as angles (a pi and a -pi + tiny are tiny apart)."""
    d = np.abs(a - b)
    return np.minimum(d, 2.0 * math.pi - d)


def _check(a2, a3, g, side, ulps=8.0):
    out = np.empty((a2.size, 4))
    _vector(a2, a3, g, side, math.inf, out)
    ref = _scalar(a2, a3, g, side)
    assert np.all((out[:, :2] > -math.pi) & (out[:, :2] <= math.pi))
    # The scalar law's own rounding is an ulp of |phi| (the subtraction) plus its atan2's.
    for col, angle in ((0, a2), (1, a3)):
        tol = ulps * np.spacing(np.abs(angle) + math.pi)
        gap = _angle_gap(out[:, col], ref[:, col])
        assert np.all(gap <= tol), (gap / tol).max()
    np.testing.assert_array_equal(out[:, 2], 2.0 * out[:, 0])
    np.testing.assert_array_equal(out[:, 3], 3.0 * out[:, 1])
    return out, ref


def test_random_attitudes_and_gradients_of_every_size():
    n = 20000
    a2 = RNG.uniform(-20.0, 20.0, n)
    a3 = RNG.uniform(-20.0, 20.0, n)
    # Each component's size on its own: one dominates, or two, over the whole range.
    g = 10.0 ** RNG.uniform(-300, 300, (n, 3)) * RNG.choice([-1.0, 1.0], (n, 3))
    g[: n // 4] = RNG.normal(size=(n // 4, 3))
    side = RNG.choice([-1.0, 1.0], n)
    _check(a2, a3, g, side)


def test_errors_near_zero_and_near_a_half_turn():
    """Aligned headings (the error round-off) and opposite ones (the cut at +-pi)."""
    n = 4000
    a2 = RNG.uniform(-1.5, 1.5, n)
    a3 = RNG.uniform(-10.0, 10.0, n)
    flip = np.where(np.arange(n) < n // 2, 0.0, math.pi)  # aligned, then opposite azimuths
    az = a3 + flip + RNG.normal(0, 1e-12, n)
    el = a2 + RNG.normal(0, 1e-12, n)
    g = np.c_[np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)]
    _check(a2, a3, g, np.ones(n))


@pytest.mark.parametrize("g", [(0.0, 0.0, 0.0), (-0.0, 0.0, -0.0), (0.0, -0.0, 3.0),
                               (-0.0, -0.0, -2e-300), (5e-324, 0.0, 1.0), (0.0, -1e-200, 1.0),
                               (-1.0, 0.0, 0.0), (-1.0, -0.0, 0.0), (0.0, 1e300, -1e300),
                               (0.0, 1e308, 0.0), (1e308, -1e308, 1.7e308)])
@pytest.mark.parametrize("side", [1.0, -1.0])
def test_vanishing_and_axis_gradients_follow_the_scalar_convention(g, side):
    """A zero gradient (both errors to the angle 0), a vertical one (the azimuth's), signed
    zeros, the smallest and the largest components, and a direction straight behind the
    heading."""
    n = 64
    a2 = np.r_[0.0, -0.0, RNG.uniform(-12.0, 12.0, n - 2)]
    a3 = np.r_[0.0, math.pi, RNG.uniform(-12.0, 12.0, n - 2)]
    _check(a2, a3, np.tile(g, (n, 1)), np.full(n, side))


def test_rates_are_clipped_and_nan_stays_nan():
    a = np.array([0.3, 0.3])
    g = np.array([[-1.0, 0.2, 0.5], [math.nan, 1.0, 0.0]])
    out = np.empty((2, 4))
    _vector(a, a, g, np.ones(2), 0.25, out)
    assert out[0, 2] == -0.25 or out[0, 2] == 0.25
    assert abs(out[0, 3]) == 0.25
    assert np.isnan(out[1]).all()
