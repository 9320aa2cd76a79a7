"""The compiled closed loop's one entry into the control laws.

The kernel (:mod:`dipolarnav.engines._kernel`) calls :func:`attitude_rates` wherever it needs the
law's rates, and :func:`~dipolarnav.laws._speed.speed_bound` for its speed; nothing else in
the kernel knows which law runs. Every kernel function takes the law as its last argument,
``law``: a *tag*, the tuple :func:`law_tag` makes, whose length (a property of its type) is
the law's code plus one. Numba compiles the closed loop once per tag type (and caches each
on disk), and :func:`attitude_rates` resolves to the law's own ``rates`` while compiling: no
branch on the law is left in the machine code, so a law that does not run costs nothing. (A
branch on a run-time code measured 4-5% on the paper's run; ``numba.literally`` on the code
cost 15x, re-dispatching every call.) The speed and rate bounds and the linear speed term
are run-time inputs (``inf`` and ``0`` when a run has none), not variants: one kernel per
law.

Adding a law (see :mod:`dipolarnav.laws`) adds one entry to :data:`LAW_MODULES`.
"""

from __future__ import annotations

import numpy as np
from numba.extending import overload

from .._jit import tag_code
from . import _body_rate, _paper, _settling_bank
from ._layout import P_LAW

#: The law modules, by code (``module.CODE`` is the index).
LAW_MODULES = (_paper, _settling_bank, _body_rate)
assert all(module.CODE == code for code, module in enumerate(LAW_MODULES))


def law_tag(code: int) -> tuple[float, ...]:
    """The kernel's ``law`` argument for the law ``code``: a tuple of ``1 + code`` zeros
    (:func:`dipolarnav._jit.tag_code` reads it back)."""
    return (0.0,) * (1 + int(code))


def tag_for(params: np.ndarray) -> tuple[float, ...]:
    """The law tag of a run from its packed parameters (``_kernel.pack``)."""
    return law_tag(int(params[P_LAW]))


def attitude_rates(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params, law):
    """``(w1, w2, w3)``: the Euler-angle rates of the law tagged ``law`` at one state.

    ``c2, s2, c3, s3`` are the cosines and sines of ``a2`` and ``a3`` (shared with the
    model); ``(gx, gy, gz) = grad V``; ``side`` the dipole side ``s``. In compiled code the
    law is chosen while compiling (below); called from Python, at run time.
    """
    return LAW_MODULES[tag_code(len(law))].rates(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz,
                                                      side, params, law)


@overload(attitude_rates)
def _attitude_rates_compiled(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params, law):
    rates = LAW_MODULES[tag_code(law.count)].rates

    def implementation(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params, law):
        return rates(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params, law)

    return implementation
