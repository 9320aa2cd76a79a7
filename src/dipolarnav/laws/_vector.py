"""The paper's law and the settling bank in vector form: the body of a loop over many vehicles.

:func:`turn_rates` then :func:`bank_rate` compute what :func:`dipolarnav.laws._paper.rates`
and :func:`dipolarnav.laws._settling_bank.rates` compute, written with the branch-free
functions of :mod:`dipolarnav.model._vector_math` (atan2, wrap) and with the gains as scalars, so
that a loop that calls them for many vehicles at once compiles to SIMD code. The block batch
engine (:mod:`dipolarnav.engines._block`) and the fleet kernel (:mod:`dipolarnav.engines._fleet_kernel`) call
them, each in a loop of its own over the lanes, their values passed in rows: one loop's body
is too long for the CPU to overlap two vehicles' chains of atan2, wrap, atan2, and two short
ones it overlaps (the same operations, so the same bits). The per-run kernel keeps the C
library's functions and ``wrap(atan2(...) - phi)``; here the heading's errors are the angles
of the desired direction in the attitude's frame (one atan2 each, no wrap, see
:func:`turn_rates`): the same angles within a few ulps (``tests/test_vector_law.py``), so the
results differ from the scalar law's at round-off.
"""

from __future__ import annotations

import math

from .._jit import inlined
from ..model._vector_math import to_unit, vatan2_normal, vwrap
from . import _settling_bank
from ._layout import P_GOAL_BANK, P_K_PHI, P_LEVEL_ANGLE, P_MAX_RATES

#: Law codes that have a vector form (the paper's, the settling bank); others run per vehicle.
VECTOR_LAWS = (0, 1)


@inlined
def turn_rates(s2, c2, s3, c3, gx, gy, gz, side, kp2, kp3, mr2, mr3):
    r"""``(e2, e3, w2, w3)``: the elevation and azimuth errors to ``side * grad V`` and their
    rates clipped to ``mr2``, ``mr3`` (``inf`` for a run without bounds), as scalars, from the
    sines and cosines of the attitude's ``phi2``, ``phi3``.

    Each error is the angle of the desired direction in the frame turned by the attitude's
    angle, one ``atan2`` and no wrap:

    .. math::

        e_3 = \operatorname{atan2}(c_3 G_y - s_3 G_x,\; c_3 G_x + s_3 G_y), \qquad
        e_2 = \operatorname{atan2}(c_2 G_z - s_2 h,\; c_2 h + s_2 G_z),

    with :math:`G = s (V_x, V_y, -V_z)` and :math:`h = \sqrt{G_x^2 + G_y^2}`: the same
    angles as :func:`dipolarnav.laws._paper.heading_errors`'
    :math:`\operatorname{wrap}(\phi_{3d} - \phi_3)`, :math:`\operatorname{wrap}(\phi_{2d} -
    \phi_2)`, in :math:`(-\pi, \pi]`, within a few ulps of :math:`|\phi| + \pi` for every
    gradient with a normal component (both are exact to round-off; this one does not lose
    the digits of :math:`|\phi|` when the error is small, and for a gradient wholly
    subnormal it is the closer one: the scalar law's ``hypot`` rounds to a subnormal there).
    An error within round-off of :math:`\pm\pi` (the heading straight away from the
    direction) can come out on the other side of the cut than the scalar law's. With the
    bank's atan2 in the same range, the law is 15% faster than with two atan2 and two wraps
    (26 -> 22 ns a lane, measured alone). Where the desired angle is
    :math:`\operatorname{atan2}(0, 0) = 0` (a gradient that vanishes, or its horizontal
    part), the direction is taken as angle 0, as there.
    """
    # The angles do not change when a vector is scaled by a power of two: grad V scaled to a
    # largest component in [1, 2) (the field's log form has gradients of 1e-250 and less),
    # sqrt(gx^2 + gy^2) is C's hypot to an ulp, and its horizontal part scaled on its own
    # (it is tiny beside a vertical gradient) keeps the azimuth's digits; the rotated
    # vectors' larger components are then in [0.7, 3) (2**-51 and more for a gradient
    # wholly subnormal), in vatan2_normal's range.
    to_one = to_unit(max(abs(gx), max(abs(gy), abs(gz))))
    Gx = side * (gx * to_one) + 0.0
    Gy = side * (gy * to_one) + 0.0
    Gz = -side * (gz * to_one) + 0.0
    h = math.sqrt(Gx * Gx + Gy * Gy)
    to_h = to_unit(max(abs(gx), abs(gy)))
    Hx = side * (gx * to_h) + 0.0
    Hy = side * (gy * to_h) + 0.0
    flat = (Hx == 0.0) & (Hy == 0.0)  # the heading's angle is atan2(0, 0) = 0
    Hx = 1.0 if flat else Hx
    none = flat & (Gz == 0.0)  # and the elevation's too
    h = 1.0 if none else h
    # "+ 0.0": a -0.0 would make atan2(-0.0, x < 0) = -pi; and the one double that rounds
    # to -pi (the error a half turn, the attitude's sine rounded) is pi, as wrap's.
    e3 = vatan2_normal(c3 * Hy - s3 * Hx + 0.0, c3 * Hx + s3 * Hy)
    e3 = math.pi if e3 == -math.pi else e3
    e2 = vatan2_normal(c2 * Gz - s2 * h + 0.0, c2 * h + s2 * Gz)
    e2 = math.pi if e2 == -math.pi else e2
    w2 = kp2 * e2
    w3 = kp3 * e3
    w2 = min(max(w2, -mr2), mr2)
    w3 = min(max(w3, -mr3), mr3)
    return e2, e3, w2, w3


@inlined
def bank_rate(a1, c2, e2, e3, w2, w3, side, kp1, mr1, level, goal_bank, law):
    """``w1``: the bank rate toward the bank command that makes the body yaw rate zero (the
    settling bank's blend toward ``goal_bank`` for its tag), given :func:`turn_rates`."""
    # vatan2 of the rates scaled to a largest one in [1, 2), in vatan2_normal's range: the
    # same bits (scaling by a power of two commutes with the roundings), except for a
    # subnormal angle (below 2.2e-308), whose last digit the scaling can change.
    by = side * c2 * w3 + 0.0
    bx = side * w2 + 0.0
    to_one = to_unit(max(abs(by), abs(bx)))
    bank = vatan2_normal(by * to_one, bx * to_one)
    if len(law) - 1 == _settling_bank.CODE:  # the tag (dipolarnav._jit.tag_code), known while compiling
        d2 = e2 * e2 + (c2 * e3) * (c2 * e3)
        lam = d2 / (d2 + level * level)
        lam = lam if d2 > 0.0 else 0.0
        bank = goal_bank + lam * vwrap(bank - goal_bank)
    return min(max(kp1 * vwrap(bank - a1), -mr1), mr1)



@inlined
def lay_gains(Z, v, params, KP1, KP2, KP3, MR1, MR2, MR3, LEVEL, GOAL_BANK):
    """Lane ``v``'s attitude gains, rate bounds, levelling angle and goal bank from the
    packed parameters ``params`` (:mod:`dipolarnav.laws._layout`) into the rows
    :func:`rates_in_lanes` reads (the arguments after ``params``: their offsets in ``Z``)."""
    Z[KP1 + v] = params[P_K_PHI]
    Z[KP2 + v] = params[P_K_PHI + 1]
    Z[KP3 + v] = params[P_K_PHI + 2]
    Z[MR1 + v] = params[P_MAX_RATES]
    Z[MR2 + v] = params[P_MAX_RATES + 1]
    Z[MR3 + v] = params[P_MAX_RATES + 2]
    Z[LEVEL + v] = params[P_LEVEL_ANGLE]
    Z[GOAL_BANK + v] = params[P_GOAL_BANK]


@inlined
def rates_in_lanes(n, Z, A1, S2, C2, S3, C3, GX, GY, GZ, SIDE, KP1, KP2, KP3, MR1, MR2, MR3,
                   LEVEL, GOAL_BANK, E2, E3, W1, W2, W3, OUT, stride, law):
    """The law's rates in lanes ``0 .. n - 1`` of a lane block ``Z``: :func:`turn_rates` then
    :func:`bank_rate`, each in a loop of its own, their values passed in rows. One loop for
    the block engine's lanes (:mod:`dipolarnav.engines._block`, one scenario's gains laid
    into its rows once per block) and the fleet's (:mod:`dipolarnav.engines._fleet_kernel`,
    each vehicle's own).

    Every other argument but ``law`` is the offset of a row of ``Z`` (``A1``: the bank,
    ``S2 .. GZ``: the attitude's sines and cosines and the gradient, ``SIDE`` the dipole side,
    ``KP1 .. GOAL_BANK`` the gains and bounds; written: ``E2, E3, W1 .. W3``, and the rates
    into rows ``OUT + 3 stride .. OUT + 5 stride``, the derivative's last three). The
    callers pass their layouts' constants and this is inlined into them, so that LLVM sees
    constant offsets and vectorises without alias checks.
    """
    for v in range(n):
        e2, e3, w2, w3 = turn_rates(Z[S2 + v], Z[C2 + v], Z[S3 + v], Z[C3 + v], Z[GX + v],
                                    Z[GY + v], Z[GZ + v], Z[SIDE + v], Z[KP2 + v], Z[KP3 + v],
                                    Z[MR2 + v], Z[MR3 + v])
        Z[E2 + v] = e2
        Z[E3 + v] = e3
        Z[W2 + v] = w2
        Z[W3 + v] = w3
    for v in range(n):
        w2 = Z[W2 + v]
        w3 = Z[W3 + v]
        w1 = bank_rate(Z[A1 + v], Z[C2 + v], Z[E2 + v], Z[E3 + v], w2, w3, Z[SIDE + v],
                       Z[KP1 + v], Z[MR1 + v], Z[LEVEL + v], Z[GOAL_BANK + v], law)
        Z[OUT + 3 * stride + v] = w1
        Z[OUT + 4 * stride + v] = w2
        Z[OUT + 5 * stride + v] = w3
        Z[W1 + v] = w1
