"""The compiled closed loop's one entry into the control laws.

The kernel (:mod:`dipolarnav._kernel`) calls :func:`attitude_rates` wherever it needs the
law's rates, and :func:`~dipolarnav.laws._speed.speed_bound` for its speed; nothing else in
the kernel knows which law runs. Adding a law (see :mod:`dipolarnav.laws`) adds one branch
here and one entry in ``dipolarnav.laws.LAWS``; the branch is taken on a constant of the run
(``params[P_LAW]``), so the laws that do not run cost a predicted compare.
"""

from __future__ import annotations

from .._jit import compiled
from .._layout import P_LAW
from . import _body_rate, _paper, _settling_bank


@compiled
def attitude_rates(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params):
    """``(w1, w2, w3)``: the Euler-angle rates of the run's law at one state.

    ``c2, s2, c3, s3`` are the cosines and sines of ``a2`` and ``a3`` (shared with the
    model); ``(gx, gy, gz) = grad V``; ``side`` the dipole side ``s``.
    """
    law = params[P_LAW]
    if law == _paper.CODE:
        return _paper.rates(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params)
    if law == _settling_bank.CODE:
        return _settling_bank.rates(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params)
    return _body_rate.rates(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params)
