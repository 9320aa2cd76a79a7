r"""The speed law: the magnitude of :math:`u`, with its optional linear term and bounds.

.. math::

    F_1 = \min\big(k_u |e|^2 + k_l |e| + k_z |\nabla V|^2,\; u_{max},\; a |e|\big),
    \qquad u = -\operatorname{sgn}(h \cdot \nabla V)\, F_1, \qquad e = p - p_d .

The paper's law is :math:`k_l = 0`, :math:`u_{max} = \infty`, :math:`a = \infty`.

Whatever the bounds, :math:`u` keeps its sign: :math:`F_1` is the paper's (or the linear
term's) magnitude times a factor :math:`\sigma \in [0, 1]`, and

.. math::

    \dot V = \nabla V \cdot \dot p = (h \cdot \nabla V)\, u
           = -|h \cdot \nabla V|\, F_1 \le 0 ,

since :math:`V` depends on the position only and :math:`\dot p = u\, h`. The bounds cost
time, never the Lyapunov property.

Near the goal the paper's speed falls like :math:`|e|^2` and the distance like
:math:`1/t`; the linear term makes the final approach exponential,
:math:`|e| \sim e^{-k_l t}`. But :math:`k_z |\nabla V|^2` does not vanish off the dipole's
axis, so a vehicle that arrives from the side keeps a speed whose turning radius
:math:`|u| / |\omega|` is larger than its distance to the goal: it circles. The *approach
rate* :math:`a` (1/s) bounds the speed by :math:`a |e|`, so that the turning radius shrinks
with the distance and the vehicle comes to rest at its goal (the distance falls at most
like :math:`e^{-a t}`).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import compiled, inlined
from ._layout import P_APPROACH_RATE, P_K_L, P_K_U, P_K_Z, P_MAX_SPEED


@inlined
def speed(gamma, grad_sq, k_u, k_z, k_l, max_speed, approach_rate):
    """``F1`` from ``gamma = |p - p_d|^2`` and ``grad_sq = |grad V|^2``, the gains as scalars:
    the form that the loops over many vehicles (the block engine, the fleet's lanes) inline.

    Parameters
    ----------
    gamma, grad_sq : float
        :math:`|p - p_d|^2` and :math:`|\\nabla V|^2`.
    k_u, k_z, k_l : float
        The speed gains; ``k_l = 0`` skips the linear term (and its square root).
    max_speed : float
        Bound on ``F1`` (``inf``: none, which leaves ``F1`` as it is, NaN too).
    approach_rate : float
        Bound on ``F1 / |p - p_d|`` in 1/s (``inf``: none; then the square root is taken
        only for ``k_l``, and the value is the paper's to the bit).

    Returns
    -------
    float
        ``F1 >= 0`` (or NaN where the inputs are).
    """
    F1 = k_u * gamma + k_z * grad_sq
    if k_l != 0.0 or approach_rate != math.inf:
        distance = math.sqrt(gamma)
        if k_l != 0.0:
            F1 += k_l * distance
        # inf * 0 is NaN, and NaN compares false: no bound then, as for inf.
        near = approach_rate * distance
        if F1 > near:
            F1 = near
    return max_speed if F1 > max_speed else F1


@compiled
def speed_bound(gamma, grad_sq, params):
    """:func:`speed` with the gains of the packed parameters ``params``.

    Parameters
    ----------
    gamma, grad_sq : float
        As for :func:`speed`.
    params : ndarray
        The packed parameters (:mod:`dipolarnav.laws._layout`).

    Returns
    -------
    float
        ``F1``.
    """
    return speed(gamma, grad_sq, params[P_K_U], params[P_K_Z], params[P_K_L],
                 params[P_MAX_SPEED], params[P_APPROACH_RATE])


def speed_bound_reference(gamma, grad_sq, *, k_u, k_z, k_l=0.0, max_speed=math.inf,
                          approach_rate=math.inf):
    """NumPy form of :func:`speed` (the oracle of the tests).

    Parameters
    ----------
    gamma, grad_sq : array_like
        :math:`|p - p_d|^2` and :math:`|\\nabla V|^2`.
    k_u, k_z : float
        The paper's speed gains.
    k_l : float, optional
        Gain on :math:`|p - p_d|` (default 0).
    max_speed : float, optional
        Bound on the speed (default: none).
    approach_rate : float, optional
        Bound on the speed over :math:`|p - p_d|`, 1/s (default: none).

    Returns
    -------
    ndarray
        ``F1``, elementwise.
    """
    gamma = np.asarray(gamma, dtype=float)
    F1 = k_u * gamma + k_z * np.asarray(grad_sq, dtype=float)
    if k_l != 0.0:
        F1 = F1 + k_l * np.sqrt(gamma)
    if approach_rate != math.inf:
        F1 = np.minimum(F1, approach_rate * np.sqrt(gamma))
    return np.minimum(F1, max_speed)
