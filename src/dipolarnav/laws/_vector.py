"""The paper's law and the settling bank in vector form: the body of a loop over many vehicles.

:func:`rates` is what :func:`dipolarnav.laws._paper.rates` and
:func:`dipolarnav.laws._settling_bank.rates` compute, written with the branch-free functions
of :mod:`dipolarnav._vector_math` (atan2, wrap) and with the gains as scalars, so that a loop
that calls it for many vehicles at once compiles to SIMD code. The block batch engine
(:mod:`dipolarnav._block`) and the fleet kernel (:mod:`dipolarnav.fleet._kernel`) call it;
the per-run kernel keeps the C library's functions. The results differ from the scalar
law's by the vector functions' 1-2 ulps.
"""

from __future__ import annotations

import math

from .._jit import inlined
from .._vector_math import _bits, _float, vatan2, vwrap

#: Law codes that have a vector form (the paper's, the settling bank); others run per vehicle.
VECTOR_LAWS = (0, 1)


@inlined
def has_vector_form(law):
    """Whether the law tag ``law`` is one of :data:`VECTOR_LAWS` (known while compiling)."""
    return (len(law) - 1) // 4 <= 1


@inlined
def rates(a1, a2, a3, c2, gx, gy, gz, side, kp1, kp2, kp3, mr1, mr2, mr3, level, goal_bank,
          law):
    """``(w1, w2, w3)`` of the paper's law or the settling bank (the law tag ``law``), the
    gains ``kp*``, the rate bounds ``mr*`` (used if the tag says bounded), the settling
    bank's ``level`` and ``goal_bank`` as scalars."""
    n = len(law) - 1
    bounded = (n & 1) != 0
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
    if bounded:
        w2 = min(max(w2, -mr2), mr2)
        w3 = min(max(w3, -mr3), mr3)
    bank = vatan2(side * c2 * w3 + 0.0, side * w2 + 0.0)
    if n // 4 == 1:
        d2 = e2 * e2 + (c2 * e3) * (c2 * e3)
        lam = d2 / (d2 + level * level)
        lam = lam if d2 > 0.0 else 0.0
        bank = goal_bank + lam * vwrap(bank - goal_bank)
    w1 = kp1 * vwrap(bank - a1)
    if bounded:
        w1 = min(max(w1, -mr1), mr1)
    return w1, w2, w3
