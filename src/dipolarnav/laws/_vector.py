"""The paper's law and the settling bank in vector form: the body of a loop over many vehicles.

:func:`turn_rates` then :func:`bank_rate` compute what :func:`dipolarnav.laws._paper.rates`
and :func:`dipolarnav.laws._settling_bank.rates` compute, written with the branch-free
functions of :mod:`dipolarnav._vector_math` (atan2, wrap) and with the gains as scalars, so
that a loop that calls them for many vehicles at once compiles to SIMD code. The block batch
engine (:mod:`dipolarnav._block`) and the fleet kernel (:mod:`dipolarnav.fleet._kernel`) call
them, each in a loop of its own over the lanes, their values passed in rows: one loop's body
is too long for the CPU to overlap two vehicles' chains of atan2, wrap, atan2, and two short
ones it overlaps (the same operations, so the same bits). The per-run kernel keeps the C
library's functions. The results differ from the scalar law's by the vector functions' 1-2
ulps.
"""

from __future__ import annotations

import math

from .._jit import inlined
from .._vector_math import _bits, _float, vatan2, vwrap
from . import _settling_bank

#: Law codes that have a vector form (the paper's, the settling bank); others run per vehicle.
VECTOR_LAWS = (0, 1)


@inlined
def turn_rates(a2, a3, gx, gy, gz, side, kp2, kp3, mr2, mr3):
    """``(e2, e3, w2, w3)``: the elevation and azimuth errors to ``side * grad V`` and their
    rates clipped to ``mr2``, ``mr3`` (``inf`` for a run without bounds), as scalars."""
    # The angles of grad V do not change when it is scaled by a power of two: scaled to a
    # largest component in [1, 2), sqrt(gx^2 + gy^2) is C's hypot to an ulp, for any size of
    # the gradient (the field's log form has gradients of 1e-250 and less).
    ga = max(abs(gx), max(abs(gy), abs(gz)))
    to_one = _float((2046 - ((_bits(ga) >> 52) & 0x7FF)) << 52)
    gx = gx * to_one
    gy = gy * to_one
    gz = gz * to_one
    phi3d = vatan2(side * gy + 0.0, side * gx + 0.0)
    phi2d = vatan2(-side * gz + 0.0, math.sqrt(gx * gx + gy * gy))
    e2 = vwrap(phi2d - a2)
    e3 = vwrap(phi3d - a3)
    w2 = kp2 * e2
    w3 = kp3 * e3
    w2 = min(max(w2, -mr2), mr2)
    w3 = min(max(w3, -mr3), mr3)
    return e2, e3, w2, w3


@inlined
def bank_rate(a1, c2, e2, e3, w2, w3, side, kp1, mr1, level, goal_bank, law):
    """``w1``: the bank rate toward the bank command that makes the body yaw rate zero (the
    settling bank's blend toward ``goal_bank`` for its tag), given :func:`turn_rates`."""
    bank = vatan2(side * c2 * w3 + 0.0, side * w2 + 0.0)
    if len(law) - 1 == _settling_bank.CODE:
        d2 = e2 * e2 + (c2 * e3) * (c2 * e3)
        lam = d2 / (d2 + level * level)
        lam = lam if d2 > 0.0 else 0.0
        bank = goal_bank + lam * vwrap(bank - goal_bank)
    return min(max(kp1 * vwrap(bank - a1), -mr1), mr1)

