r"""The speed law: the magnitude of :math:`u`, with its optional linear term and bound.

.. math::

    F_1 = \min\big(k_u |p - p_d|^2 + k_l |p - p_d| + k_z |\nabla V|^2,\; u_{max}\big),
    \qquad u = -\operatorname{sgn}(h \cdot \nabla V)\, F_1 .

The paper's law is :math:`k_l = 0`, :math:`u_{max} = \infty`. Whatever the bound, :math:`u`
keeps its sign, so :math:`\dot V = (h \cdot \nabla V)\, u = -|h \cdot \nabla V| F_1 \le 0`.
Near the goal the paper's speed falls like :math:`|p - p_d|^2` and the distance like
:math:`1/t`; the linear term makes the final approach exponential,
:math:`|p - p_d| \sim e^{-k_l t}`.
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import compiled, inlined
from .._layout import P_K_L, P_K_U, P_K_Z, P_MAX_SPEED


@inlined
def speed(gamma, grad_sq, k_u, k_z, k_l, max_speed):
    """``F1`` from ``gamma = |p - p_d|^2`` and ``grad_sq = |grad V|^2``, the gains as scalars:
    the form that the loops over many vehicles (the block engine, the fleet's lanes) inline.

    A run without the linear term has ``k_l = 0`` (skipped: no square root) and one without
    a bound ``u_max = inf``, which leaves ``F1`` as it is (NaN too).
    """
    F1 = k_u * gamma + k_z * grad_sq
    if k_l != 0.0:
        F1 += k_l * math.sqrt(gamma)
    return max_speed if F1 > max_speed else F1


@compiled
def speed_bound(gamma, grad_sq, params):
    """:func:`speed` with the gains of the packed parameters ``params``."""
    return speed(gamma, grad_sq, params[P_K_U], params[P_K_Z], params[P_K_L],
                 params[P_MAX_SPEED])


def speed_bound_reference(gamma, grad_sq, *, k_u, k_z, k_l=0.0, max_speed=math.inf):
    """NumPy form of :func:`speed` (the oracle of the tests)."""
    F1 = k_u * np.asarray(gamma, dtype=float) + k_z * np.asarray(grad_sq, dtype=float)
    if k_l != 0.0:
        F1 = F1 + k_l * np.sqrt(gamma)
    return np.minimum(F1, max_speed)
