r"""The paper's attitude law (eq. 4): Euler-angle rates toward the field's direction.

.. math::

    \phi_{3d} = \operatorname{atan2}(s V_y, s V_x), \quad
    \phi_{2d} = \operatorname{atan2}(-s V_z, \sqrt{V_x^2 + V_y^2}), \quad
    w_{2,3} = k_{\phi_{2,3}} \operatorname{wrap}(\phi_{2,3\,d} - \phi_{2,3}),

    \phi_{1d} = \operatorname{atan2}(s \cos\phi_2\, w_3,\; s\, w_2), \qquad
    w_1 = k_{\phi_1} \operatorname{wrap}(\phi_{1d} - \phi_1).

The heading is steered to :math:`s \nabla V / |\nabla V|` and the bank command makes the body
yaw rate :math:`r = -\sin\phi_1 w_2 + \cos\phi_2 \cos\phi_1 w_3` zero. With rate bounds
(``vehicle.max_rates``) each Euler rate is clipped, and :math:`\phi_{1d}` is taken from the
clipped :math:`w_2, w_3`, the turn actually flown, so that :math:`r` still vanishes when the
bank follows its command. Where both rates vanish (straight flight, the goal) the bank
command is the angle of a vanishing vector: ill-conditioned, so the bank does not settle
(:mod:`~dipolarnav.laws._settling_bank` is the variant that does).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import clip, compiled, hypot, wrap
from ..model._angles import atan2 as np_atan2
from ..model._angles import wrap as np_wrap
from ._layout import P_K_PHI, P_MAX_RATES

NAME = "paper"
CODE = 0


@compiled
def heading_errors(a2, a3, gx, gy, gz, side):
    """``(e2, e3)``: wrapped elevation and azimuth errors to the direction ``side * grad V``."""
    # "+ 0.0" turns -0.0 into +0.0 so that atan2(0, 0) = 0 whatever the signs.
    phi3d = math.atan2(side * gy + 0.0, side * gx + 0.0)
    phi2d = math.atan2(-side * gz + 0.0, hypot(gx, gy))
    return wrap(phi2d - a2), wrap(phi3d - a3)


@compiled
def turn_rates(a2, a3, gx, gy, gz, side, params):
    """``(e2, e3, w2, w3)``: the elevation and azimuth errors, and their rates clipped to
    their bounds."""
    e2, e3 = heading_errors(a2, a3, gx, gy, gz, side)
    return (e2, e3, clip(params[P_K_PHI + 1] * e2, params[P_MAX_RATES + 1]),
            clip(params[P_K_PHI + 2] * e3, params[P_MAX_RATES + 2]))


@compiled
def rates(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params, law):
    """``(w1, w2, w3)``: the paper's Euler-angle rates at one state."""
    _, _, w2, w3 = turn_rates(a2, a3, gx, gy, gz, side, params)
    phi1d = math.atan2(side * c2 * w3 + 0.0, side * w2 + 0.0)
    return clip(params[P_K_PHI] * wrap(phi1d - a1), params[P_MAX_RATES]), w2, w3


def turn_reference(phi, grad, side, k_phi, max_rates):
    """NumPy ``(e2, e3, w2, w3)``: heading errors and clipped turn rates."""
    vx, vy, vz = grad[..., 0], grad[..., 1], grad[..., 2]
    phi3d = np_atan2(side * vy, side * vx)
    phi2d = np_atan2(-side * vz, np.hypot(vx, vy))
    e2 = np_wrap(phi2d - phi[..., 1])
    e3 = np_wrap(phi3d - phi[..., 2])
    w2 = np.clip(k_phi[1] * e2, -max_rates[1], max_rates[1])
    w3 = np.clip(k_phi[2] * e3, -max_rates[2], max_rates[2])
    return phi2d, phi3d, e2, e3, w2, w3


def reference(phi, grad, side, gains):
    """NumPy form of :func:`rates`: ``(rates (..., 3), desired attitude (..., 3))``."""
    phi2d, phi3d, _, _, w2, w3 = turn_reference(phi, grad, side, gains.k_phi, gains.max_rates)
    phi1d = np_atan2(side * np.cos(phi[..., 1]) * w3, side * w2)
    w1 = np.clip(gains.k_phi[0] * np_wrap(phi1d - phi[..., 0]), -gains.max_rates[0],
                 gains.max_rates[0])
    return _stack(w1, w2, w3), _stack(phi1d, phi2d, phi3d)


def _stack(*columns):
    return np.stack(np.broadcast_arrays(*columns), axis=-1)
