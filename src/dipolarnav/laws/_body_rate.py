r"""Body-rate law: bank to turn with roll and pitch rates only, body yaw rate zero by construction.

The paper's first item of future work: command the body rates :math:`(p, q, r)` with
:math:`r = 0`, so that the vehicle turns as an aircraft does (roll the turn into the pitch
plane, then pitch), and map them to the model's Euler rates by
:math:`(w_1, w_2, w_3) = J_2(\phi)\,(p, q, 0)`:

.. math::

    w_1 = p + \sin\phi_1 \tan\phi_2\, q, \qquad w_2 = \cos\phi_1\, q, \qquad
    w_3 = \frac{\sin\phi_1}{\cos\phi_2}\, q,

so :math:`r = -\sin\phi_1 w_2 + \cos\phi_2\cos\phi_1 w_3 = 0` identically. With
:math:`d = s \nabla V / |\nabla V|` the desired direction (as in the paper) and
:math:`(d_x, d_y, d_z) = J_1^T d` its body-frame components:

.. math::

    \delta = \operatorname{atan2}\big(\sqrt{d_y^2 + d_z^2},\, d_x\big), \qquad
    \lambda = \frac{\delta^2}{\delta^2 + \delta_0^2}, \qquad
    \phi_{1d} = \phi_{1g} + \lambda\, \operatorname{wrap}(b - \phi_{1g}),

    p = k_{\phi_1} \operatorname{wrap}(\phi_{1d} - \phi_1),
    \qquad q = k_{\phi_2} \operatorname{atan2}(-d_z, d_x),

where :math:`b` is the bank that brings :math:`d` into the body x-z plane: above the nose,
:math:`b_+ = \phi_1 + \operatorname{atan2}(d_y, -d_z)`, or below it, :math:`b_+ - \pi`; of
the two, the one with the smaller :math:`|\operatorname{wrap}(b - \phi_{1g})| +
|\operatorname{wrap}(b - \phi_1)|`. Near the goal's bank :math:`\phi_{1g}` that is the one
nearer it; while rolling, the roll itself favours its target, so that bounded roll rates do not
make the choice chatter (choosing by the goal's bank alone did: 31% of bounded runs reached
the goal in the benchmark worlds). :math:`q` pitches toward :math:`d`'s component in the x-z
plane. As the heading aligns (:math:`\delta \ll \delta_0` = ``controller.level_angle``) the
bank command goes to the goal's bank instead of chasing the ill-conditioned turn direction.
With :math:`r = 0` a lateral heading error can only be removed by rolling, so bank and heading
compete near alignment (measured for several :math:`\delta_0`: docs/laws.md).
``k_phi[2]`` is not used. Rate bounds (``vehicle.max_rates``) clip :math:`p` and :math:`q`
(the bound on :math:`r` holds trivially).
The speed law is the paper's, so :math:`\dot V \le 0` holds exactly as for the paper's law;
the heading's convergence is not proved: it is measured (docs/laws.md).
"""

from __future__ import annotations

import math

import numpy as np

from .._jit import clip, compiled, wrap
from ..model._angles import atan2 as np_atan2
from ..model._angles import wrap as np_wrap
from ._layout import P_GOAL_BANK, P_K_PHI, P_LEVEL_ANGLE, P_MAX_RATES

NAME = "body_rate"
CODE = 2


@compiled
def body_command(a1, c1, s1, c2, s2, c3, s3, gx, gy, gz, side, params):
    """``(p, q)``: the roll and pitch rates at one state (clipped to their bounds)."""
    norm = math.sqrt(gx * gx + gy * gy + gz * gz)
    f = side / norm if norm > 0.0 else 0.0
    ex = f * gx
    ey = f * gy
    ez = f * gz
    # The desired direction in the body frame: J1^T d.
    bx = c3 * c2 * ex + s3 * c2 * ey - s2 * ez
    by = (-s3 * c1 + c3 * s2 * s1) * ex + (c3 * c1 + s1 * s2 * s3) * ey + c2 * s1 * ez
    bz = (s3 * s1 + c3 * c1 * s2) * ex + (-c3 * s1 + s2 * s3 * c1) * ey + c2 * c1 * ez
    delta = math.atan2(math.hypot(by, bz), bx)
    # The banks that put d in the body x-z plane: above the nose (up) or below it (up - pi).
    # Of the two, the one nearer the goal's bank and the current bank together: near the
    # goal's bank when levelled, and stable while rolling (the roll itself favours its target,
    # so bounded roll rates do not make the choice chatter).
    goal_bank = params[P_GOAL_BANK]
    up = a1 + math.atan2(by + 0.0, -bz + 0.0)
    off_up = wrap(up - goal_bank)
    off_down = wrap(up - math.pi - goal_bank)
    if abs(off_up) + abs(wrap(up - a1)) <= abs(off_down) + abs(wrap(up - math.pi - a1)):
        off = off_up
    else:
        off = off_down
    level = params[P_LEVEL_ANGLE]
    d2 = delta * delta
    lam = d2 / (d2 + level * level) if d2 > 0.0 else 0.0
    roll = wrap(goal_bank + lam * off - a1)
    p = clip(params[P_K_PHI] * roll, params[P_MAX_RATES])
    q = clip(params[P_K_PHI + 1] * math.atan2(-bz + 0.0, bx), params[P_MAX_RATES + 1])
    return p, q


@compiled
def rates(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params, law):
    """``(w1, w2, w3) = J2 (p, q, 0)`` at one state."""
    c1 = math.cos(a1)
    s1 = math.sin(a1)
    p, q = body_command(a1, c1, s1, c2, s2, c3, s3, gx, gy, gz, side, params)
    return p + s1 * (s2 / c2) * q, c1 * q, (s1 / c2) * q


def reference(phi, grad, side, gains):
    """NumPy form of :func:`rates`: ``(rates (..., 3), desired attitude (..., 3))``.

    Built from :func:`dipolarnav.kinematics.J1` and :func:`~dipolarnav.kinematics.J2`
    (matrices, not the expanded sums above). The desired attitude is the bank the roll
    command steers to (``phi1 + roll``) and the elevation and azimuth of ``d``.
    """
    from ..model.kinematics import J1, J2

    phi = np.asarray(phi, dtype=float)
    g = np.asarray(grad, dtype=float)
    norm = np.linalg.norm(g, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        d = np.where(norm > 0, np.asarray(side)[..., None] * g / norm, 0.0)
    b = np.einsum("...ji,...j->...i", J1(phi), d)  # J1^T d
    bx, by, bz = b[..., 0], b[..., 1], b[..., 2]
    delta = np.arctan2(np.hypot(by, bz), bx)
    up = phi[..., 0] + np_atan2(by, -bz)
    cost_up = np.abs(np_wrap(up - gains.goal_bank)) + np.abs(np_wrap(up - phi[..., 0]))
    down = up - np.pi
    cost_down = np.abs(np_wrap(down - gains.goal_bank)) + np.abs(np_wrap(down - phi[..., 0]))
    off = np_wrap(np.where(cost_up <= cost_down, up, down) - gains.goal_bank)
    with np.errstate(invalid="ignore", divide="ignore"):
        lam = np.where(delta > 0, delta**2 / (delta**2 + gains.level_angle**2), 0.0)
    roll = np_wrap(gains.goal_bank + lam * off - phi[..., 0])
    p = np.clip(gains.k_phi[0] * roll, -gains.max_rates[0], gains.max_rates[0])
    q = np.clip(gains.k_phi[1] * np_atan2(-bz, bx), -gains.max_rates[1], gains.max_rates[1])
    body = np.stack(np.broadcast_arrays(p, q, np.zeros_like(p)), axis=-1)
    w = np.einsum("...ij,...j->...i", J2(phi), body)
    desired = np.stack(np.broadcast_arrays(
        phi[..., 0] + roll, np_atan2(-d[..., 2], np.hypot(d[..., 0], d[..., 1])),
        np_atan2(d[..., 1], d[..., 0])), axis=-1)
    return w, desired
