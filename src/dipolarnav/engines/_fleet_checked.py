"""The public entry points of the fleet's NumPy reference, their arguments checked first.

:mod:`dipolarnav.engines._fleet_reference` computes; these check what a caller gives them (a fleet,
arrays of the fleet's shape, yes-or-no options) and refuse anything else with one line of
the project's errors, not NumPy's ("could not convert string to float", "truth value of an
array is ambiguous") or an ``AttributeError``.
"""

from __future__ import annotations

import functools
import inspect

import numpy as np

from .._errors import DipolarNavError
from ..model._limits import MAX_STEPS, as_points, check_flag, describe
from ..scenarios._scenario import Scenario
from ._fleet_reference import fleet_commands as _fleet_commands
from ._fleet_reference import fleet_derivative as _fleet_derivative
from ._fleet_reference import fleet_field as _fleet_field
from ._fleet_reference import reference_fleet_run as _reference_fleet_run

__all__ = ["fleet_commands", "fleet_derivative", "fleet_field", "reference_fleet_run"]


def _fleet(fleet, function: str) -> Scenario:
    if not isinstance(fleet, Scenario):
        raise TypeError(f"{function}() takes a Scenario, got {type(fleet).__name__}")
    return fleet


def _rows(value, name: str, fleet: Scenario, width: int) -> np.ndarray:
    arr = as_points(value, name, width)
    if arr.shape != (fleet.n, width):
        raise DipolarNavError(f"{name}: must have shape ({fleet.n}, {width}) (a row per vehicle), "
                              f"got {arr.shape}")
    return arr


def _active(value, fleet: Scenario) -> np.ndarray | None:
    if value is None:
        return None
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError, OverflowError):
        arr = None
    if arr is None or arr.shape != (fleet.n,) or arr.dtype.kind not in "biu" \
            or (arr.dtype.kind != "b" and not np.isin(arr, (0, 1)).all()):
        raise DipolarNavError(f"active: must be {fleet.n} booleans (a vehicle still in the world "
                              f"or not), got {describe(value)}")
    return arr.astype(bool)


def _checked(function, name: str, argument: str, width: int):
    """``function(fleet, <argument>, active=None)`` with its arguments checked first (by
    position or by name, as the function's own signature takes them)."""
    signature = inspect.signature(function)

    @functools.wraps(function)
    def checked(*args, **kwargs):
        given = signature.bind(*args, **kwargs).arguments
        fleet = _fleet(given["fleet"], name)
        return function(fleet, _rows(given[argument], argument, fleet, width),
                        _active(given.get("active"), fleet))
    return checked


fleet_field = _checked(_fleet_field, "fleet_field", "positions", 3)
fleet_commands = _checked(_fleet_commands, "fleet_commands", "states", 6)
fleet_derivative = _checked(_fleet_derivative, "fleet_derivative", "states", 6)


@functools.wraps(_reference_fleet_run)
def reference_fleet_run(fleet, n_steps=None, *, until_all_arrived=None, stop_on_deadlock=False):
    fleet = _fleet(fleet, "reference_fleet_run")
    if n_steps is not None and (isinstance(n_steps, bool) or not isinstance(n_steps, int | np.integer)
                                or not 0 <= n_steps <= MAX_STEPS):
        raise DipolarNavError(f"n_steps: must be an integer from 0 to {MAX_STEPS:.0e}, got "
                              f"{describe(n_steps)}")
    return _reference_fleet_run(
        fleet, n_steps, until_all_arrived=fleet.stop_at_goal if until_all_arrived is None
        else check_flag(until_all_arrived, "until_all_arrived"),
        stop_on_deadlock=check_flag(stop_on_deadlock, "stop_on_deadlock"))
