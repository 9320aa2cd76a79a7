"""The closed loop in plain NumPy: the oracle that the tests and benchmarks hold the kernel to.

Not an engine: no checks, no switch location, no recording beyond the states. It composes
the readable definitions (:class:`DipolarController` on :class:`DipolarField`, and
:func:`kinematics.state_derivative`) with classical RK4, the law evaluated at every stage,
which is what :func:`simulate` computes with ``locate_switches=False``.
"""

from __future__ import annotations

import numpy as np

from ..model.kinematics import state_derivative
from ..scenarios._scenario import Scenario


def reference_states(scenario: Scenario, n_steps: int) -> np.ndarray:
    """``n_steps`` plain RK4 steps of the closed loop from the scenario's start.

    Returns
    -------
    ndarray, shape (n_steps + 1, 6)
        The state before every step and after the last.
    """
    controller = scenario.controller()
    dt = scenario.time_step

    def f(s: np.ndarray) -> np.ndarray:
        return state_derivative(s, controller.command(s))

    states = np.empty((n_steps + 1, 6))
    s = np.array(scenario.start.state, dtype=float)
    states[0] = s
    for i in range(n_steps):
        k1 = f(s)
        k2 = f(s + 0.5 * dt * k1)
        k3 = f(s + 0.5 * dt * k2)
        k4 = f(s + dt * k3)
        s = s + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        states[i + 1] = s
    return states
