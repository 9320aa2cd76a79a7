"""Simulating a fleet: the entry point, over the compiled kernel or the NumPy reference."""

from __future__ import annotations

import math
import time

import numpy as np

from .._errors import ScenarioError
from ..model._limits import check_flag, describe
from ..model.kinematics import body_rates
from ..results._fleet_run import build_trajectory
from ..results._trajectory import Trajectory
from ..scenarios._scenario import STALL_TOLERANCE, Scenario
from ._fleet_reference import (
    _active,
    _commands,
    _evaluate,
    _FleetConstants,
    reference_fleet_run,
)
from ._simulate import run_options

__all__ = ["ENGINES", "simulate_fleet"]

#: The engines :func:`simulate_fleet` runs on.
ENGINES = ("compiled", "reference")


def simulate_fleet(fleet: Scenario, *, duration: float | None = None,
                   time_step: float | None = None, record_every: int = 1,
                   until_all_arrived: bool | None = None, engine: str = "compiled",
                   threads: int | None = None, refine_steps: bool = True,
                   stop_on_deadlock: bool = False,
                   progress: bool | None = None) -> Trajectory:
    r"""Simulate every vehicle of a fleet together.

    Each vehicle flies the fleet's law on its own field :math:`V_i`, in which the vehicles
    within its sensing radius are moving obstacles (:mod:`dipolarnav.fleet`). All vehicles
    step together with classical RK4, the law evaluated at every stage (the law's switches
    are not located, unlike :func:`~dipolarnav.simulate`: the fields are coupled, so a
    switch of one vehicle would cut every vehicle's step). After every step:

    - a vehicle whose sphere touched an obstacle or another vehicle on the straight line of
      its step is ``collided`` (both vehicles of a pair), the boundary ``left_workspace``;
      it leaves the world, the others fly on;
    - a non-finite state or command away from any contact: ``diverged``; the vehicle stops
      at the start of that step and stands still in the world to the end (the others see
      it in their fields and can touch it; one that does leaves the world, the standing
      vehicle keeps its status); the others fly on;
    - within ``position_tolerance`` of its goal: it has arrived (``time_to_goal``, the first
      arrival); it keeps flying its law, and can be pushed aside and return; at the end of
      the run it is ``reached`` if it is within ``position_tolerance`` of its goal then, else
      ``left_goal``;
    - a vehicle still on its way whose closest approach to its goal improved by less than
      1% over ``stall_window`` is stalled; when all of them are, the fleet is jammed
      (``jam_time``: jams do clear, after up to 180 s in the antipodal swaps); still jammed
      when the run ends, it is deadlocked (those vehicles ``stalled``);
    - the run ends when every vehicle in the world has arrived (``until_all_arrived``), or
      at ``duration`` (those still on their way: ``timeout``, or ``stalled``).

    Nothing is guaranteed for a fleet: the metrics say what happened (minimum separation
    and the pair, conflicts, collisions, makespan, deadlock).

    Parameters
    ----------
    fleet : Scenario
        Of any number of vehicles (one flies as a fleet of one), with no
        ``heading_tolerance`` and the default ``stall_tolerance``: the fleet engines' arrival
        is by position and their stall test has no tolerance.
    duration, time_step : float, optional
        Override the scenario's values (validated the same way).
    record_every : int
        Record every n-th step (the first and the last state are always recorded). The
        metrics are measured at every step whatever this is.
    until_all_arrived : bool, optional
        End the run as soon as every vehicle in the world has arrived once; ``False`` flies
        on until ``duration`` (``reached`` then means at its goal at the end). Default: the
        fleet's ``stop_at_goal`` (True unless the file sets ``simulation.stop_at_goal =
        false``).
    engine : {"compiled", "reference"}
        The compiled kernel (default), or the plain NumPy reference (slow: for checks).
    threads : int, optional
        Threads of the compiled kernel (the reference engine takes only 1; default: all of
        Numba's threads for fleets large enough to gain from them, else one).
    refine_steps : bool
        Guarded steps (compiled engine, default): a step in which some vehicle would move
        further than half its room (its clearance to the static world, and half its gap to
        the nearest vehicle within :math:`d_s`) is retaken, for the whole fleet, as halves,
        down to ``time_step / 2**20``; a vehicle whose step is still too long there for
        its static clearance stops where it is (``step_limit``) and stands still in the
        world, and the others fly on. ``False`` (and the reference engine): every step is
        one RK4 step.
    progress : bool, optional
        Show a progress bar on stderr (default: on a terminal, for long runs).

    Returns
    -------
    Trajectory

    Raises
    ------
    TypeError
        If ``fleet`` is not a :class:`Scenario`.
    ScenarioError
        For an invalid override, engine or ``record_every``, a ``heading_tolerance`` or
        ``stall_tolerance`` the fleet engines do not have, or a recording that would not fit
        in memory.
    """
    if not isinstance(fleet, Scenario):
        raise TypeError(f"simulate_fleet() takes a Scenario, got {type(fleet).__name__}")
    if fleet.heading_tolerance is not None:
        raise ScenarioError("heading_tolerance: a fleet has none (arrival is by position); set "
                            "it to None to fly this scenario on the fleet engines, or fly it on "
                            "the per-run kernel")
    if fleet.stall_tolerance != STALL_TOLERANCE:
        raise ScenarioError(f"stall_tolerance: the fleet engines' stall test is a vehicle's "
                            f"closest approach over stall_window, which has no tolerance; "
                            f"leave it at {STALL_TOLERANCE:g}, or fly this scenario on the "
                            f"per-run kernel")
    fleet = run_options(fleet, duration, time_step, record_every)
    if not isinstance(engine, str) or engine not in ENGINES:
        raise ScenarioError(f"engine: must be one of {', '.join(map(repr, ENGINES))}, "
                            f"got {describe(engine)}")
    if threads is not None and (isinstance(threads, bool) or not isinstance(threads, int)
                                or threads < 1):
        raise ScenarioError(f"threads: must be a positive integer, got {describe(threads)}")
    if engine == "reference" and threads not in (None, 1):
        raise ScenarioError(f"threads: the reference engine runs on one thread, got {threads} "
                            f"(threads are the compiled kernel's)")
    until_all_arrived = check_flag(until_all_arrived, "until_all_arrived", allow_none=True)
    if until_all_arrived is None:
        until_all_arrived = fleet.stop_at_goal
    refine_steps = check_flag(refine_steps, "refine_steps")
    stop_on_deadlock = check_flag(stop_on_deadlock, "stop_on_deadlock")
    progress = check_flag(progress, "progress", allow_none=True)
    if engine == "reference":
        raw = _reference_raw(fleet, record_every, until_all_arrived, stop_on_deadlock)
    else:
        from ._fleet_engine import compiled_raw  # the kernel only when it runs

        raw = compiled_raw(fleet, record_every=record_every,
                           until_all_arrived=until_all_arrived, threads=threads,
                           progress=progress, refine_steps=refine_steps,
                           stop_on_deadlock=stop_on_deadlock)
    return build_trajectory(fleet, raw)


def _reference_raw(fleet: Scenario, record_every: int, until_all_arrived: bool,
                   stop_on_deadlock: bool) -> dict:
    """Run :func:`reference_fleet_run` and measure, at every step, what the compiled kernel
    measures (the per-vehicle metrics of :data:`~dipolarnav.results._fleet_run.RAW_KEYS`)."""
    wall = time.perf_counter()
    run = reference_fleet_run(fleet, until_all_arrived=until_all_arrived,
                              stop_on_deadlock=stop_on_deadlock)
    wall = time.perf_counter() - wall
    c = _FleetConstants(fleet)
    n, dt = fleet.n, fleet.time_step
    T = len(run.times)
    end_step = np.where(np.isnan(run.end_time), T, np.round(run.end_time / dt)).astype(int)
    # A vehicle flies at sample k while k < its end step (it left or stopped at that step);
    # one that stopped stands still in the world from then on (commands zero).
    active = np.arange(T)[:, None] < end_step[None, :]
    stopped = np.zeros(n, dtype=bool) if run.stopped is None else run.stopped
    present = active | stopped[None, :]
    commands = np.full((T, n, 4), np.nan)
    potential = np.full((T, n), np.nan)
    for k in range(T):
        act = _active(fleet, active[k])
        values, _ = _evaluate(c, run.states[k, :, :3], present[k])
        with np.errstate(invalid="ignore"):
            cmd = _commands(c, run.states[k], values.gradient)
        commands[k][act] = cmd[act]
        potential[k][act] = values.value[act]
        commands[k][present[k] & ~act] = 0.0
    world = fleet.world
    p = run.states[..., :3]
    # Per vehicle, over the states at which it was in the world.
    steps = np.linalg.norm(np.diff(p, axis=0), axis=-1)  # (T-1, N)
    path_length = np.sum(np.where(active[1:], steps, 0.0), axis=0)
    m = len(world.obstacles)
    clear = np.empty((T, n, m + 1))
    clear[..., :m] = (np.linalg.norm(p[:, :, None, :] - world.centers[None, None], axis=-1)
                      - c.radii[None, :, None] - world.radii[None, None, :])
    clear[..., m] = world.radius - c.radii[None, :] - np.linalg.norm(p, axis=-1)
    clear = np.where(active[..., None], clear, np.inf)
    to = np.argmin(clear.min(axis=0), axis=1)
    min_clearance = clear.min(axis=(0, 2))
    # A contact with the world found inside a step: its gap there (<= 0), as the kernel's.
    met = run.contact_clearance < min_clearance
    min_clearance = np.where(met, run.contact_clearance, min_clearance)
    to = np.where(met, np.where(run.contact_clearance_to < 0, m, run.contact_clearance_to), to)
    centre = np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=-1)
    gap = centre - c.radii[None, :, None] - c.radii[None, None, :]
    # Separations are those of the pairs within d_s of each other (as the kernel sees them:
    # a vehicle flying, the other in the world; one standing still observes nobody).
    sees = (active[:, :, None] & present[:, None, :] & c.others[None]
            & (centre < fleet.sensing_radius))
    both = sees | np.swapaxes(sees, 1, 2)
    min_separation = np.where(sees, gap, np.inf).min(axis=(0, 2)) if T else np.full(n, np.inf)
    min_separation = np.minimum(min_separation, run.contact_gap)  # contacts inside a step
    gap = np.where(both, gap, np.inf)
    separation = np.empty(T)
    separation_pair = np.full((T, 2), -1, dtype=np.int64)
    for k in range(T):
        flat_gap = np.where(np.triu(both[k], 1), gap[k], np.inf)
        i, j = np.unravel_index(int(np.argmin(flat_gap)), flat_gap.shape)
        separation[k] = flat_gap[i, j]
        if math.isfinite(flat_gap[i, j]):
            separation_pair[k] = (i, j)
    # Rates at the states at which the vehicle was in the world.
    rates = np.zeros((T, n, 4))
    rates[..., :3] = np.where(active[..., None], commands[..., 1:], 0.0)
    with np.errstate(invalid="ignore"):
        body = body_rates(run.states[..., 3:], np.nan_to_num(commands[..., 1:]))
    rates[..., 3] = np.where(active, body[..., 2], 0.0)
    sum_rates_sq = np.sum(rates**2, axis=0)
    peak_speed = np.max(np.where(active, np.abs(np.nan_to_num(commands[..., 0])), 0.0), axis=0)
    keep = np.unique(np.r_[np.arange(0, T, record_every), T - 1])
    k_min = int(np.argmin(separation)) if T else 0
    min_gap, min_pair, min_time = math.inf, None, math.nan
    if T and math.isfinite(separation[k_min]):
        min_gap, min_pair = float(separation[k_min]), tuple(int(v) for v in
                                                            separation_pair[k_min])
        min_time = float(run.times[k_min])
    if run.min_gap < min_gap and run.min_gap <= 0:  # a contact met inside a step
        min_gap, min_pair, min_time = run.min_gap, run.min_gap_pair, run.min_gap_time
    return {
        "t": run.times[keep], "states": run.states[keep], "commands": commands[keep],
        "potential": potential[keep], "active": present[keep],
        "separation": separation[keep],
        "separation_pair": separation_pair[keep], "status": run.status,
        "contact": run.contact, "arrival_time": run.arrival_time, "end_time": run.end_time,
        "arrival_attitude": (np.full((n, 3), np.nan) if run.arrival_attitude is None
                             else run.arrival_attitude),
        "path_length": path_length, "min_clearance": min_clearance,
        "min_clearance_to": np.where(to == m, -1, to), "min_separation": min_separation,
        "sum_rates_sq": sum_rates_sq, "rate_samples": active.sum(axis=0),
        "peak_speed": peak_speed, "min_gap": min_gap, "min_gap_pair": min_pair,
        "min_gap_time": min_time, "conflicts": len(run.conflicts),
        "collisions": run.collisions, "deadlock": run.deadlock, "jam_time": run.jam_time,
        "steps": T - 1,
        "refined_steps": 0, "max_step_to_clearance": _step_ratio(c, run, active, present),
        "jumps": run.jumps,
        "wall_time": wall, "engine": "reference", "threads": 1,
    }


def _step_ratio(c: _FleetConstants, run, active: np.ndarray, present: np.ndarray) -> float:
    """Largest ratio of a vehicle's step to the room it started from (as the kernel's
    guard measures it)."""
    p = run.states[..., :3]
    T = len(p)
    if T < 2:
        return 0.0
    world = c.fleet.world
    step = np.linalg.norm(np.diff(p, axis=0), axis=-1)  # (T-1, N)
    q = p[:-1]
    d_obs = (np.linalg.norm(q[:, :, None, :] - world.centers[None, None], axis=-1)
             - c.radii[None, :, None] - world.radii[None, None, :])
    d_bnd = world.radius - c.radii[None, :] - np.linalg.norm(q, axis=-1)
    centre = np.linalg.norm(q[:, :, None, :] - q[:, None, :, :], axis=-1)
    gap = centre - c.radii[None, :, None] - c.radii[None, None, :]
    both = (active[:-1, :, None] & present[:-1, None, :] & c.others[None]
            & (centre < c.fleet.sensing_radius))
    # The room the kernel's guard gives: the static clearance, and half the gap to the
    # nearest vehicle within d_s when the fleet is coordinated.
    half = 0.5 * np.where(both, gap, np.inf).min(axis=2) if c.coordinated else np.inf
    clearance = np.minimum(d_bnd, half)
    if d_obs.shape[2]:
        clearance = np.minimum(clearance, d_obs.min(axis=2))
    moved = active[1:]  # the steps a vehicle took in the world
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(moved & (clearance > 0), step / clearance, 0.0)
    return float(ratio.max())

