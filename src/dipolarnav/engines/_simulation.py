"""The one entry of a simulation: :func:`simulate` takes one vehicle, a fleet, or a batch of
independent runs, and picks the engine by the shape of the work.

Above the engines' entry points (:mod:`dipolarnav.engines._simulate` for the per-run kernel,
:mod:`dipolarnav.engines._batch` for batches on the block engine or run by run,
:mod:`dipolarnav.engines._fleet_simulate` for the fleet kernel and its NumPy reference), which
know nothing of each other.
"""

from __future__ import annotations

from collections.abc import Sequence

from .._errors import ScenarioError
from ..model._limits import check_flag
from ..results._trajectory import Trajectory
from ..scenarios._scenario import Scenario
from ._batch import BatchResult, simulate_batch
from ._fleet_simulate import simulate_fleet
from ._simulate import simulate as _simulate_one

__all__ = ["ENGINES", "simulate"]

#: ``"auto"``: the per-run kernel for a scenario of one vehicle, the fleet kernel for a
#: fleet, and for a batch (``starts``, or a sequence of scenarios) the block engine where it
#: applies, else run by run. ``"kernel"``: the per-run kernel (one vehicle; a batch run by
#: run). ``"block"``: a batch on the block engine. ``"fleet"``: the fleet kernel (one vehicle
#: is flown as a fleet of one). ``"reference"``: the fleet kernel's plain NumPy twin (slow:
#: for checks).
ENGINES = ("auto", "kernel", "block", "fleet", "reference")

_KERNEL_ONLY = ("locate_switches",)
_FLEET_ONLY = ("until_all_arrived", "threads", "stop_on_deadlock")
_BATCH_ONLY = ("workers",)


def simulate(scenario: Scenario | Sequence[Scenario], *, engine: str = "auto",
             starts=None, duration: float | None = None, time_step: float | None = None,
             record_every: int | None = None, refine_steps: bool = True,
             progress: bool | None = None, locate_switches: bool | None = None,
             until_all_arrived: bool | None = None, threads: int | None = None,
             stop_on_deadlock: bool | None = None,
             workers: int | None = None) -> Trajectory | BatchResult:
    r"""Simulate the closed loop of one vehicle, of a fleet, or of a batch of independent runs.

    A single vehicle is the :math:`N = 1` case of a fleet, and a batch is many runs of one
    vehicle each: ``engine`` names which implementation flies them, and ``"auto"`` picks by
    the shape of the work.

    Parameters
    ----------
    scenario : Scenario or sequence of Scenario
        One vehicle or a fleet; a sequence of scenarios of one vehicle each is a batch (one
        run per scenario, :func:`dipolarnav.simulate_batch`).
    engine : {"auto", "kernel", "block", "fleet", "reference"}
        See :data:`ENGINES`. The per-run kernel locates the law's switches and returns a
        :class:`Trajectory` (:func:`dipolarnav.engines._simulate.simulate`, whose docstring lists
        the checks and statuses); the fleet engines step plain RK4 with the law at every
        stage and return a fleet's :class:`Trajectory` (:attr:`Trajectory.is_fleet`,
        :func:`dipolarnav.fleet.simulate_fleet`).
    starts : array_like, shape (n, 6), optional
        A batch: ``n`` runs of the scenario (of one vehicle) from these start states, as
        :func:`dipolarnav.simulate_batch` takes them.
    duration, time_step : float, optional
        Override the scenario's values (validated the same way).
    record_every : int, optional
        Record every n-th step (the first and the last state are always recorded). Default:
        every step for one run or a fleet; for a batch only each run's start and end.
    refine_steps : bool
        Retake steps too long for their clearance as shorter sub-steps (default).
    progress : bool, optional
        A progress bar on stderr (default: on a terminal, for long runs).
    locate_switches : bool, optional
        Per-run kernel only: locate the law's switches inside steps (default True).
    until_all_arrived, threads, stop_on_deadlock : optional
        Fleet engines only (:func:`dipolarnav.fleet.simulate_fleet`).
    workers : int, optional
        A batch only: threads (:func:`dipolarnav.simulate_batch`).

    Returns
    -------
    Trajectory or BatchResult
        A :class:`Trajectory`: one vehicle's from the per-run kernel, a fleet's from the
        fleet engines (:attr:`Trajectory.is_fleet`); a :class:`BatchResult` for a batch.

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
    >>> sc = dn.scenarios.paper()
    >>> batch = dn.simulate(sc, starts=[sc.start.state] * 8, duration=1.0, progress=False)
    >>> type(batch).__name__, len(batch), batch[0].status
    ('BatchResult', 8, <Status.TIMEOUT: 'timeout'>)
    """
    if not isinstance(engine, str) or engine not in ENGINES:
        raise ScenarioError(f"engine: must be one of {', '.join(ENGINES)}, got {engine!r}")
    if starts is not None or (isinstance(scenario, Sequence) and not isinstance(scenario, str)):
        return _batch(scenario, engine, starts, locate_switches,
                      dict(duration=duration, time_step=time_step, record_every=record_every,
                           refine_steps=refine_steps, progress=progress, workers=workers),
                      dict(until_all_arrived=until_all_arrived, threads=threads,
                           stop_on_deadlock=stop_on_deadlock))
    if not isinstance(scenario, Scenario):
        raise TypeError(f"simulate() takes a Scenario, got {type(scenario).__name__}; for "
                        f"the built-in one use dn.scenarios.paper(), for a file "
                        f"dn.load_scenario(path) (a list of scenarios is a batch)")
    if engine == "block":
        raise ScenarioError("engine: 'block' flies a batch (starts, or a sequence of "
                            "scenarios); one run flies on 'kernel', a fleet on 'fleet'")
    _refuse(engine, {"workers": workers} if workers is not None else {})
    if record_every is None:
        record_every = 1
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


def _batch(scenarios, engine: str, starts, locate_switches, options: dict,
           fleet_options: dict) -> BatchResult:
    """A batch of independent runs of one vehicle each, on the block engine or run by run
    (:func:`dipolarnav.simulate_batch`)."""
    if engine in ("fleet", "reference"):
        raise ScenarioError(f"engine: {engine!r} flies a fleet (one Scenario with its vehicles "
                            f"listed); a batch of independent runs flies on 'auto', 'block' or "
                            f"'kernel'")
    _refuse(engine, {k: v for k, v in fleet_options.items() if v is not None})
    locate_switches = check_flag(locate_switches, "locate_switches", allow_none=True)
    return simulate_batch(scenarios, starts=starts,
                          engine=engine,
                          locate_switches=locate_switches is not False, **options)


def _refuse(engine: str, given: dict) -> None:
    for key in given:
        owner = ("the per-run kernel ('kernel') takes" if key in _KERNEL_ONLY
                 else "a batch (starts, or a sequence of scenarios) takes" if key in _BATCH_ONLY
                 else "the fleet engines ('fleet', 'reference') take")
        raise ScenarioError(f"{key}: only {owner} it, not engine {engine!r}")
