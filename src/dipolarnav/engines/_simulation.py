"""The one entry of a simulation: :func:`simulate` takes one vehicle or a fleet and picks
the engine by the shape of the work.

Above both engines' entry points (:mod:`dipolarnav.engines._simulate` for the per-run kernel,
:mod:`dipolarnav.engines._fleet_simulate` for the fleet kernel and its NumPy reference), which
know nothing of each other.
"""

from __future__ import annotations

from .._errors import ScenarioError
from ..model._limits import check_flag
from ..results._fleet_trajectory import FleetTrajectory
from ..results._trajectory import Trajectory
from ..scenarios._scenario import Scenario
from ._fleet_simulate import simulate_fleet
from ._simulate import simulate as _simulate_one

__all__ = ["ENGINES", "simulate"]

#: ``"auto"``: the per-run kernel for a scenario of one vehicle, the fleet kernel for a
#: fleet. ``"kernel"``: the per-run kernel (one vehicle). ``"fleet"``: the fleet kernel (one
#: vehicle is flown as a fleet of one). ``"reference"``: the fleet kernel's plain NumPy twin
#: (slow: for checks).
ENGINES = ("auto", "kernel", "fleet", "reference")

_KERNEL_ONLY = ("locate_switches",)
_FLEET_ONLY = ("until_all_arrived", "threads", "stop_on_deadlock")


def simulate(scenario: Scenario, *, engine: str = "auto",
             duration: float | None = None, time_step: float | None = None,
             record_every: int = 1, refine_steps: bool = True, progress: bool | None = None,
             locate_switches: bool | None = None, until_all_arrived: bool | None = None,
             threads: int | None = None,
             stop_on_deadlock: bool | None = None) -> Trajectory | FleetTrajectory:
    r"""Simulate the closed loop of one vehicle or of a fleet.

    A single vehicle is the :math:`N = 1` case of a fleet: ``engine`` names which
    implementation flies it, and ``"auto"`` picks by the shape of the work.

    Parameters
    ----------
    scenario : Scenario
    engine : {"auto", "kernel", "fleet", "reference"}
        See :data:`ENGINES`. The per-run kernel locates the law's switches and returns a
        :class:`Trajectory` (:func:`dipolarnav.engines._simulate.simulate`, whose docstring lists
        the checks and statuses); the fleet engines step plain RK4 with the law at every
        stage and return a :class:`FleetTrajectory`
        (:func:`dipolarnav.fleet.simulate_fleet`).
    duration, time_step : float, optional
        Override the scenario's values (validated the same way).
    record_every : int
        Record every n-th step (the first and the last state are always recorded).
    refine_steps : bool
        Retake steps too long for their clearance as shorter sub-steps (default).
    progress : bool, optional
        A progress bar on stderr (default: on a terminal, for long runs).
    locate_switches : bool, optional
        Per-run kernel only: locate the law's switches inside steps (default True).
    until_all_arrived, threads, stop_on_deadlock : optional
        Fleet engines only (:func:`dipolarnav.fleet.simulate_fleet`).

    Returns
    -------
    Trajectory or FleetTrajectory
        A :class:`Trajectory` from the per-run kernel, a :class:`FleetTrajectory` from the
        fleet engines.

    Raises
    ------
    TypeError
        If ``scenario`` is not a :class:`Scenario`.
    ScenarioError
        For an unknown engine, an option the chosen engine does not take, a fleet of more
        than one for the per-run kernel, or anything the engine refuses.
    DipolarNavError
        For a ``locate_switches`` that is not true, false or None.

    Examples
    --------
    >>> import dipolarnav as dn
    >>> dn.simulate(dn.scenarios.paper()).status
    <Status.REACHED: 'reached'>
    >>> dn.simulate(dn.fleet.antipodal(2, 20.0), duration=2.0).states.shape
    (201, 2, 6)
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"simulate() takes a Scenario, got "
                        f"{type(scenario).__name__}; for the built-in one use "
                        f"dn.scenarios.paper(), for a file dn.load_scenario(path)")
    if not isinstance(engine, str) or engine not in ENGINES:
        raise ScenarioError(f"engine: must be one of {', '.join(ENGINES)}, got {engine!r}")
    if engine == "auto":
        engine = "kernel" if scenario.n == 1 else "fleet"
    locate_switches = check_flag(locate_switches, "locate_switches", allow_none=True)
    common = dict(duration=duration, time_step=time_step, record_every=record_every,
                  refine_steps=refine_steps, progress=progress)
    fleet_options = dict(until_all_arrived=until_all_arrived, threads=threads,
                         stop_on_deadlock=stop_on_deadlock)
    if engine == "kernel":
        _refuse(engine, {k: v for k, v in fleet_options.items() if v is not None})
        if scenario.n != 1:
            raise ScenarioError(f"engine: 'kernel' flies one vehicle; this fleet has "
                                f"{scenario.n} (use 'fleet')")
        return _simulate_one(scenario, locate_switches=locate_switches is not False, **common)
    if locate_switches is True:  # False is what the fleet engines do anyway
        _refuse(engine, {"locate_switches": locate_switches})
    if stop_on_deadlock is None:
        fleet_options["stop_on_deadlock"] = False
    return simulate_fleet(scenario, engine="compiled" if engine == "fleet" else "reference",
                          **common, **fleet_options)


def _refuse(engine: str, given: dict) -> None:
    for key in given:
        owner = ("the per-run kernel ('kernel') takes" if key in _KERNEL_ONLY
                 else "the fleet engines ('fleet', 'reference') take")
        raise ScenarioError(f"{key}: only {owner} it, not engine {engine!r}")
