r"""Control laws: how the vehicle's inputs follow the field.

Every law shares the paper's speed law (:mod:`~dipolarnav.laws._speed`: :math:`u =
-\operatorname{sgn}(h \cdot \nabla V) F_1`, optionally with a linear term, a bound and an
approach rate that bounds it by :math:`a |p - p_d|`) and
differs in how it turns the heading toward :math:`s \nabla V / |\nabla V|`:

``"paper"`` (default)
    The paper's Euler-rate law, eq. 4 (:mod:`~dipolarnav.laws._paper`).
``"settling_bank"``
    The paper's law with a bank command that converges to the goal's bank as the heading
    aligns (:mod:`~dipolarnav.laws._settling_bank`).
``"body_rate"``
    Bank-to-turn with body rates :math:`p, q` and :math:`r = 0` by construction
    (:mod:`~dipolarnav.laws._body_rate`).

Since :math:`V` depends on the position only and every law keeps :math:`u`'s sign,
:math:`\dot V = -|h \cdot \nabla V| F_1 \le 0` holds for every law, with or without bounds
on the speed and rates.

Adding a law
------------
1. Write ``laws/_<name>.py`` with ``NAME``, the next integer ``CODE``, a compiled
   ``rates(a1, a2, a3, c2, s2, c3, s3, gx, gy, gz, side, params, law) -> (w1, w2, w3)``
   (Euler rates; read gains and bounds from ``params`` through :mod:`dipolarnav.laws._layout`;
   bound each rate with ``clip(rate, params[P_MAX_RATES + i])`` from
   :mod:`dipolarnav._jit`; a run without bounds has infinite ones) and a NumPy
   ``reference(phi, grad, side, gains) -> (rates, desired attitude)`` written independently
   of ``rates`` (it is the tests' oracle).
2. Append the module to ``LAW_MODULES`` in :mod:`dipolarnav.laws._dispatch` and to
   :data:`LAWS` below.
3. Add its tests (``tests/test_laws.py`` runs every law in :data:`LAWS` against its
   reference, the bounds and :math:`\dot V \le 0` on random worlds; add what is particular
   to the law).

The kernel, the simulator, the scenario files (``controller.law``) and the CLI pick it up;
nothing else changes. The kernel is compiled once per law
(:func:`~dipolarnav.laws._dispatch.law_tag`), so a law that a run does not use costs it
nothing. The bounds, the approach rate and the linear speed term are run-time inputs
(infinite bounds and rate, ``k_l = 0`` when a run has none), so adding them compiles
nothing; unused, they cost the
paper's run about 1.5% of its step (measured, docs/laws.md), with the same result bit for bit.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from . import _body_rate, _paper, _settling_bank

__all__ = ["LAWS", "LawGains", "law_code"]

#: The laws, by the name that ``controller.law`` and ``Scenario(law=...)`` take.
LAWS = {module.NAME: module for module in (_paper, _settling_bank, _body_rate)}

#: Default of ``controller.level_angle`` (rad): the heading error below which the laws that
#: level the bank bring it to the goal's bank (half-way at this error).
LEVEL_ANGLE = 0.1


class LawGains(NamedTuple):
    """The attitude law's constants, as the NumPy references take them."""

    k_phi: np.ndarray
    max_rates: np.ndarray
    goal_bank: float
    level_angle: float = LEVEL_ANGLE


def law_code(name: str) -> int:
    """The kernel's code of the law ``name``.

    Raises
    ------
    ValueError
        If there is no such law.
    """
    try:
        return LAWS[name].CODE
    except (KeyError, TypeError):
        raise ValueError(f"no control law {name!r} (known: {', '.join(map(repr, LAWS))})") \
            from None
