r"""The paper's law with a bank command that settles: Euler rates, bank levelled near alignment.

The elevation and azimuth rates are the paper's (:mod:`~dipolarnav.laws._paper`). The bank
command blends the paper's turn bank toward the goal's bank :math:`\phi_{1g}` as the turn
demand vanishes:

.. math::

    \delta^2 = e_2^2 + (\cos\phi_2\, e_3)^2, \qquad
    \lambda = \frac{\delta^2}{\delta^2 + \delta_0^2}, \qquad
    \phi_{1d} = \phi_{1g} + \lambda\, \operatorname{wrap}\big(
        \operatorname{atan2}(s \cos\phi_2\, w_3, s\, w_2) - \phi_{1g}\big),

with :math:`e_{2,3}` the wrapped elevation and azimuth errors (:math:`\delta` is the heading
error to first order) and :math:`\delta_0` = ``controller.level_angle``. Far from alignment
(:math:`\delta \gg \delta_0`) this is the paper's command, and :math:`r \to 0`; as the heading
aligns, :math:`\lambda \to 0` and the bank converges to the goal's, at the cost of a body yaw
rate :math:`r \ne 0` for the small turns left (measured: see the docs/laws.md).
The ill-conditioned angle is weighted by :math:`\lambda`, which vanishes exactly where it is.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import clip, compiled, wrap
from ..model._angles import atan2 as np_atan2
from ..model._angles import wrap as np_wrap
from ._layout import P_GOAL_BANK, P_K_PHI, P_LEVEL_ANGLE, P_MAX_RATES
from ._paper import turn_rates, turn_reference

NAME = "settling_bank"
CODE = 1


@compiled
def rates(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params, law):
    """``(w1, w2, w3)`` at one state."""
    e2, e3, w2, w3 = turn_rates(a2, a3, gx, gy, gz, side, params)
    turn_bank = math.atan2(side * c2 * w3 + 0.0, side * w2 + 0.0)
    d2 = e2 * e2 + (c2 * e3) * (c2 * e3)
    level = params[P_LEVEL_ANGLE]
    lam = d2 / (d2 + level * level) if d2 > 0.0 else 0.0
    goal_bank = params[P_GOAL_BANK]
    phi1d = goal_bank + lam * wrap(turn_bank - goal_bank)
    return clip(params[P_K_PHI] * wrap(phi1d - a1), params[P_MAX_RATES]), w2, w3


def reference(phi, grad, side, gains):
    """NumPy form of :func:`rates`: ``(rates (..., 3), desired attitude (..., 3))``."""
    phi2d, phi3d, e2, e3, w2, w3 = turn_reference(phi, grad, side, gains.k_phi, gains.max_rates)
    c2 = np.cos(phi[..., 1])
    turn_bank = np_atan2(side * c2 * w3, side * w2)
    d2 = e2**2 + (c2 * e3) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = np.where(d2 > 0, d2 / (d2 + gains.level_angle**2), 0.0)
    phi1d = gains.goal_bank + lam * np_wrap(turn_bank - gains.goal_bank)
    w1 = np.clip(gains.k_phi[0] * np_wrap(phi1d - phi[..., 0]), -gains.max_rates[0],
                 gains.max_rates[0])
    return (np.stack(np.broadcast_arrays(w1, w2, w3), axis=-1),
            np.stack(np.broadcast_arrays(phi1d, phi2d, phi3d), axis=-1))
