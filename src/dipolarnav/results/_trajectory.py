"""The result of a simulation, of one vehicle or of a fleet: its samples, how it ended, its
metrics, and the views of each vehicle."""

from __future__ import annotations

import csv
import enum
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..model._limits import check_index
from ..scenarios._scenario import Scenario
from ._run_folder import FLEET_TRAJECTORY_COLUMNS, TRAJECTORY_COLUMNS, RunLayout

__all__ = ["RUN_LAYOUT", "FleetOutcome", "Status", "Trajectory", "fleet_separations",
           "fleet_table"]


class Ending(enum.Enum):
    """How a run ended (:class:`Status`, :class:`~dipolarnav.fleet.FleetOutcome`): printed
    as its value; a success only as its first member."""

    @property
    def success(self) -> bool:
        """True for the first member only: ``Status.REACHED``, ``FleetOutcome.ALL_REACHED``."""
        return self is next(iter(type(self)))

    def __str__(self) -> str:
        return self.value


class Status(Ending):
    """How a simulation ended."""

    REACHED = "reached"  # first: the success (Ending.success)
    """Within ``position_tolerance`` of the goal (and ``heading_tolerance``, if set): where
    the run stopped (``stop_at_goal``), or at the end of a run that flew on after arriving
    and stayed."""
    COLLIDED = "collided"
    """The vehicle's sphere touched an obstacle."""
    LEFT_WORKSPACE = "left_workspace"
    """The vehicle's sphere touched the workspace boundary."""
    STALLED = "stalled"
    """Away from the goal, over ``stall_window``: ``V`` stopped decreasing, or the run made
    no progress (the distance to the goal fell by at most 1% of the path, mostly sliding)."""
    TIMEOUT = "timeout"
    """``duration`` ran out first."""
    DIVERGED = "diverged"
    """A state or command became NaN or infinite."""
    STEP_LIMIT = "step_limit"
    """Guarded stepping's shortest step (``time_step / 2**20``) still moved too far: the
    field needs shorter steps than the integrator allows, and the step was not taken."""
    LEFT_GOAL = "left_goal"
    """It arrived (``time_to_goal`` says when) and was not within ``position_tolerance`` of
    the goal at the end of the run: pushed away, or drifted out. Only a run that flies on
    after arriving can end so (every fleet vehicle; a single run with ``stop_at_goal``
    off)."""


class FleetOutcome(Ending):
    """How a fleet run ended, as a whole (each vehicle has its own :class:`~dipolarnav.Status`).

    The first that applies, in this order: ``DIVERGED``, ``COLLISION``, ``DEADLOCK``,
    ``STEP_LIMIT``, ``TIMEOUT``, ``LEFT_GOAL``, ``ALL_REACHED``.
    """

    ALL_REACHED = "all_reached"  # first: the success (Ending.success)
    """Every vehicle arrived at its goal and was within ``position_tolerance`` of it at the
    end of the run (status ``reached``), and none touched anything."""
    LEFT_GOAL = "left_goal"
    """Every vehicle arrived, but some were not within ``position_tolerance`` of their goals
    at the end of the run (status ``left_goal``: pushed away, or drifted out)."""
    COLLISION = "collision"
    """A vehicle touched another vehicle, an obstacle or the boundary."""
    DEADLOCK = "deadlock"
    """Every vehicle still in the world that had not arrived was stalled when the run ended
    (at ``duration``, or at the first jam with ``stop_on_deadlock``)."""
    DIVERGED = "diverged"
    """A vehicle's state or command became NaN or infinite (it stopped there; the others
    flew on)."""
    STEP_LIMIT = "step_limit"
    """Guarded stepping's shortest step still moved a vehicle too far for its clearance (it
    stopped there; the others flew on)."""
    TIMEOUT = "timeout"
    """The run ended (``duration``) with some vehicle that never arrived."""


_METRIC_DOC = {
    "status": "how the run ended",
    "message": "the ending, in words",
    "contact": ("what it touched: 'obstacle l' or 'boundary' (null: nothing), as a fleet "
                "vehicle's row says it"),
    "field": "the navigation field: dipolar (the paper's) or classic (Koditschek-Rimon)",
    "k": "the field exponent k the run used",
    "k_source": ("'given' (field.k a number) or 'auto' (field.k = \"auto\": the smallest k of "
                 "the grid that the critical-point search certified)"),
    "k_certificate": ("for k_source 'auto', the certificate's summary line (a numerical "
                      "search, not a proof); null for a given k"),
    "law": "the control law: paper, settling_bank or body_rate (dipolarnav.laws)",
    "time_to_goal": ("time of the first arrival within the tolerances [s] (null if it never "
                     "arrived)"),
    "final_time": "simulated time at the end [s]",
    "end_time": ("when a contact or a stop (diverged, step_limit) ended the run [s], as a "
                 "fleet vehicle's row says it (null: it ended otherwise)"),
    "final_position_error": "distance from the goal position at the end",
    "final_bank_error": "goal bank minus final bank, wrapped to (-pi, pi] [rad]",
    "final_elevation_error": "goal elevation minus final elevation, wrapped [rad]",
    "final_azimuth_error": "goal azimuth minus final azimuth, wrapped [rad]",
    "final_heading_error": "angle between the final heading and the goal heading [rad]",
    "arrival_heading_error": ("angle between the heading and the goal heading at the first "
                              "arrival [rad] (null if it never arrived)"),
    "arrival_bank_error": ("goal bank minus bank at the first arrival, wrapped to (-pi, pi] "
                           "[rad] (null if it never arrived)"),
    "min_clearance": "smallest signed distance of the vehicle's sphere to anything",
    "min_clearance_to": "what that was: 'obstacle i' or 'boundary'",
    "min_separation": ("smallest gap of its sphere to another vehicle's, as a fleet vehicle's "
                       "row says it: inf (null in summary.json), there is no other vehicle"),
    "path_length": "length of the travelled path",
    "max_potential_increase": ("largest step-to-step increase of V (negative: V fell at every "
                               "step; null: no step compared)"),
    "lyapunov_check": ("'passed' when that increase is at most 1e-9, no step was longer than "
                       "the clearance it started from nor covered half its distance to the "
                       "goal, and the run did not touch anything, diverge or reach the step "
                       "limit; else why it FAILED"),
    "max_step_length": "longest distance moved in one step",
    "max_step_to_clearance": ("largest ratio of a step's length to the clearance it started "
                              "from; above 1 the Lyapunov check fails (the path between two "
                              "samples may cross an obstacle)"),
    "max_step_to_goal_distance": ("largest ratio of a step's length to the distance from the "
                                  "goal it started from; above 0.5 the Lyapunov check fails "
                                  "(the time step is too coarse near the goal)"),
    "u_sign_changes": "number of sign changes of u from one step to the next",
    "switching_events": "mode switches of the law located inside steps by the integrator",
    "refined_steps": "steps retaken as shorter sub-steps, too long for their clearance or "
                     "distance to the goal (refine_steps)",
    "shortest_step": "shortest (sub-)step taken, in seconds",
    "sliding_time": ("time the law chattered and the state slid on h . grad V = 0 "
                     "(Filippov's solution, integrated with the equivalent control) [s]"),
    "rms_yaw_rate": "RMS body yaw rate r [rad/s]",
    "rms_w1": "RMS bank rate w1 [rad/s]",
    "rms_w2": "RMS elevation rate w2 [rad/s]",
    "rms_w3": "RMS azimuth rate w3 [rad/s]",
    "peak_speed": "largest |u| at the samples [length/s]",
    "peak_w1": "largest |w1| at the samples [rad/s]",
    "peak_w2": "largest |w2| at the samples [rad/s]",
    "peak_w3": "largest |w3| at the samples [rad/s]",
    "peak_p": "largest body roll rate |p| at the samples [rad/s]",
    "peak_q": "largest body pitch rate |q| at the samples [rad/s]",
    "peak_yaw_rate": "largest body yaw rate |r| at the samples [rad/s]",
    "steps": "number of RK4 steps taken",
    "time_step": "RK4 step [s]",
    "wall_time": "wall-clock time of the simulation [s]",
}


#: One vehicle's metrics that are text or null (a run with no contact, a given ``k``): text
#: where every run's is null too (:meth:`BatchResult.metric <dipolarnav.BatchResult.metric>`'s
#: objects; a sweep's string column, so that its parts, written a chunk at a time, read as one
#: table: a float64 column of nulls does not join a string one).
TEXT_METRICS = ("message", "contact", "k_certificate", "min_clearance_to", "lyapunov_check")

_VEHICLE_DOC = {
    "status": ("how the vehicle's run ended: reached (it arrived and was within "
               "position_tolerance of its goal at the end), left_goal (it arrived and was not), "
               "collided, left_workspace, stalled, timeout, diverged, step_limit"),
    "message": "the ending, in words",
    "contact": "what it touched: 'obstacle l', 'boundary', 'vehicle j' (null: nothing)",
    "time_to_goal": "first arrival within position_tolerance of its goal [s] (null: never)",
    "end_time": ("when its run ended [s]: it left the world (a contact), or stopped where it "
                 "was and stood still in the world (diverged, step_limit) (null: it flew on)"),
    "path_length": "length of its path",
    "final_position_error": "distance from its goal at the end",
    "final_heading_error": "angle between its final heading and its goal heading [rad]",
    "final_bank_error": "goal bank minus final bank, wrapped to (-pi, pi] [rad]",
    "arrival_heading_error": ("angle between its heading and its goal heading at its first "
                              "arrival [rad] (null: never arrived)"),
    "arrival_bank_error": ("goal bank minus its bank at its first arrival, wrapped to "
                           "(-pi, pi] [rad] (null: never arrived)"),
    "min_clearance": ("smallest gap of its sphere to an obstacle or the boundary, a contact "
                      "found inside a step included (<= 0 if it touched either)"),
    "min_clearance_to": "what that was: 'obstacle l' or 'boundary'",
    "min_separation": ("smallest gap of its sphere to another vehicle's within d_s, a "
                       "contact found inside a step included (inf, null in summary.json: no "
                       "vehicle came within d_s of it)"),
    "rms_w1": "RMS bank rate w1 [rad/s]",
    "rms_w2": "RMS elevation rate w2 [rad/s]",
    "rms_w3": "RMS azimuth rate w3 [rad/s]",
    "rms_yaw_rate": "RMS body yaw rate r [rad/s]",
    "peak_speed": "largest |u| [length/s]",
}

#: What a fleet vehicle's view (:meth:`Trajectory.vehicle`) adds to the vehicle's row.
_VIEW_DOC = {
    "final_time": "simulated time at the end of its samples [s] (its end_time, or the fleet's end)",
    "vehicle": "its index in the fleet",
    "step_check": ("the fleet's step check, failed too when the vehicle stopped (diverged, "
                   "step_limit): 'passed', or why it FAILED (the view is then not trusted)"),
    "max_potential_increase": ("largest increase of its V between its recorded samples "
                               "(negative: V fell at every one)"),
}

_FLEET_DOC = {
    "n": "number of vehicles",
    "outcome": "how the run ended as a whole (FleetOutcome)",
    "message": "the ending, in words",
    "reached": ("vehicles that arrived at their goals and were within position_tolerance of "
                "them at the end"),
    "left_goal": ("vehicles that arrived and were not within position_tolerance of their "
                  "goals at the end (pushed away, or drifted out)"),
    "collided": "vehicles that touched an obstacle or another vehicle",
    "left_workspace": "vehicles that touched the boundary",
    "stalled": "vehicles stalled at the end (no progress over stall_window)",
    "timeout": "vehicles still on their way when duration ran out",
    "diverged": ("vehicles whose state or command became non-finite (each stopped there, "
                 "standing still in the world; the others flew on)"),
    "step_limit": ("vehicles stopped by guarded stepping's floor (each stood still where it "
                   "was; the others flew on)"),
    "all_reached": "every vehicle reached: arrived, and at its goal at the end",
    "min_separation": ("smallest gap between two vehicles' spheres over the run, among the "
                       "pairs within d_s of each other (inf, null in summary.json: no pair "
                       "came within d_s; every gap exceeded d_s - r_i - r_j)"),
    "min_separation_pair": "that pair [i, j]",
    "min_separation_time": "and when [s]",
    "conflicts": "distinct pairs that came within the sensing radius of each other",
    "n_collisions": "contacts between two vehicles",
    "collisions": "each contact between two vehicles: [i, j, time]",
    "makespan": "the last first arrival [s] (null unless every vehicle arrived)",
    "sum_of_arrival_times": "sum of first arrivals [s] (null unless every vehicle arrived)",
    "deadlock": ("every vehicle still on its way was stalled when the run ended (or the run "
                 "stopped at the first jam, stop_on_deadlock)"),
    "jam_time": ("the first time every vehicle on its way was stalled at once [s] (null: "
                 "never); a jam may clear"),
    "coordination": "decentralized (each vehicle avoids the others) or none (the baseline)",
    "field": "dipolar (the paper's) or classic (H = 1)",
    "k": ("the field exponent k flown: one number, or one per vehicle when field.k = \"auto\" "
          "certified different ones"),
    "k_source": "'given' (field.k a number) or 'auto' (each vehicle's certified k)",
    "k_certificate": "for k = 'auto': the vehicles' certified k and the fleet's floor, one "
                     "line (a numerical search, not a proof)",
    "law": "the control law every vehicle flies",
    "sensing_radius": "d_s",
    "cooperation_threshold": "the X flown (X = \"auto\": half the smallest product of "
                             "vehicle terms with every vehicle at its goal, at most 0.5)",
    "refined_steps": "fleet steps retaken as shorter sub-steps (a step too long for a "
                     "vehicle's clearance)",
    "max_step_to_clearance": "largest ratio of a vehicle's step to the room it started from "
                             "(its clearance to the static world, half its gap to the nearest "
                             "vehicle within d_s); above 1 a step may have jumped through "
                             "something",
    "step_check": "'passed' when that ratio is at most 1, else why it FAILED (the run is not "
                  "trusted)",
    "steps": "number of fleet steps taken",
    "time_step": "RK4 step [s]",
    "engine": ("simulate_fleet's name of the fleet engine that flew it: compiled (the fleet "
               "kernel, dn.simulate's and run's engine 'fleet') or reference (plain NumPy); "
               "null in one vehicle's fleet_metrics (its run does not record which engine "
               "flew it)"),
    "threads": "threads the compiled kernel used",
    "wall_time": "wall-clock time of the simulation [s]",
}


#: The numerical check of a run that stopped, as one vehicle's Lyapunov check says it
#: (:mod:`dipolarnav.engines._simulate`, the step limit's line then naming the shortest step)
#: and a stopped fleet vehicle's view (:meth:`Trajectory.vehicle`).
STOPPED_CHECK = {
    Status.DIVERGED: "FAILED: the run diverged (a non-finite state or command)",
    Status.STEP_LIMIT: "FAILED: the field needs a step shorter than the integrator's shortest",
}


#: How one vehicle's Lyapunov check begins when its run ended by a contact made inside a
#: step longer than its clearance (:mod:`dipolarnav.engines._simulate`): the fleet's
#: ``jumps``, in the fleet table of a run of one (:attr:`Trajectory.fleet_metrics`).
JUMPED_CHECK = "FAILED: the run ended by a step that jumped out of free space"


class _FromSamples:
    """A field of :class:`Trajectory` that an engine may leave out: the array given, else
    computed from the samples when first read, and kept (``Trajectory._derive``).

    One vehicle's run records its clearance, nearest obstacle and yaw rate per sample, a
    fleet engine's does not (they are computed for it on first use, as its vehicles' views
    compute theirs); a fleet engine records which vehicles are in the world and the closest
    pair's gap, one vehicle's run has none (every sample in the world, no pair). A data
    descriptor that keeps the value in the instance's ``__dict__`` under its own name, so a
    pickle holds what was given or computed, and a pickle without it computes it."""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, run: Trajectory | None, owner: type | None = None) -> Any:
        if run is None:
            return None  # the field's default, as dataclasses reads it from the class
        value = run.__dict__.get(self.name)
        if value is None:
            value = run.__dict__[self.name] = run._derive(self.name)
        return value

    def __set__(self, run: Trajectory, value: Any) -> None:
        run.__dict__[self.name] = value


#: One vehicle's ending as a fleet's outcome (:attr:`Trajectory.outcome` of a run of one): a
#: stalled vehicle is a fleet of one in deadlock, a contact a collision.
_OUTCOME_OF_STATUS = {
    Status.REACHED: FleetOutcome.ALL_REACHED,
    Status.LEFT_GOAL: FleetOutcome.LEFT_GOAL,
    Status.COLLIDED: FleetOutcome.COLLISION,
    Status.LEFT_WORKSPACE: FleetOutcome.COLLISION,
    Status.STALLED: FleetOutcome.DEADLOCK,
    Status.TIMEOUT: FleetOutcome.TIMEOUT,
    Status.DIVERGED: FleetOutcome.DIVERGED,
    Status.STEP_LIMIT: FleetOutcome.STEP_LIMIT,
}


@dataclass(frozen=True, eq=False, init=False)
class Trajectory:
    """A simulated closed-loop run: of one vehicle, or of a fleet.

    One type for both. A run of one vehicle (the per-run kernel's, or the reference's) has
    no vehicle axis: ``states`` is ``(T, 6)``, ``status`` one :class:`Status`, ``metrics``
    the run's. A fleet engine's run (``dn.simulate`` of several vehicles, or
    ``engine="fleet"``) has one: ``states`` is ``(T, N, 6)``, ``status`` one
    :class:`Status` per vehicle, ``metrics`` the fleet's and ``vehicles`` each vehicle's
    (:attr:`is_fleet`). Either answers what the other does: ``n``, ``vehicle(i)`` (a
    vehicle's run as a run of one), ``outcome``, ``fleet_metrics`` (the fleet's table),
    ``clearance``, ``separation``, ``active``.

    Attributes
    ----------
    t : ndarray, shape (T,)
        Sample times [s].
    states : ndarray, shape (T, 6) or (T, N, 6)
        ``[x, y, z, phi1, phi2, phi3]`` (bank, elevation, azimuth) at each sample; a fleet
        vehicle that left the world keeps its last state in free space.
    commands : ndarray, shape (T, 4) or (T, N, 4)
        ``[u, w1, w2, w3]`` the law gives at each sample (NaN at a final state outside
        free space, where the law is not defined; for a vehicle not in the world).
    potential : ndarray, shape (T,) or (T, N)
        :math:`V` at each sample (NaN for a vehicle not in the world).
    clearance : ndarray, shape (T,) or (T, N)
        Signed clearance of the vehicle's sphere to the nearest obstacle or boundary (the
        static world's; the gaps between vehicles are :attr:`separation`). Recorded by one
        vehicle's run; computed from the samples for a fleet's on first use (where a
        vehicle is not in the world, at the last state it kept; its yaw rate is NaN there).
    nearest : ndarray of int, shape (T,) or (T, N)
        Index of that obstacle, ``-1`` for the boundary (computed as ``clearance`` is).
    yaw_rate : ndarray, shape (T,) or (T, N)
        Body yaw rate :math:`r = -s_1 w_2 + c_2 c_1 w_3` (computed as ``clearance`` is).
    status : Status, or tuple of Status
        How the run ended; a fleet's, per vehicle (:attr:`outcome`: the fleet's as a whole).
    metrics : dict
        Summary numbers: the run's, or the fleet's (see :meth:`describe_metrics`).
    scenario : Scenario
    active : ndarray of bool, shape (T,) or (T, N)
        The vehicle is in the world: flying, or standing still where it stopped
        (``diverged``, ``step_limit``: its commands are then zeros, its potential NaN).
        Every sample of one vehicle's run.
    separation : ndarray, shape (T,)
        Smallest gap :math:`|p_i - p_j| - r_i - r_j` over the pairs in the world within the
        sensing radius of each other, :math:`|p_i - p_j| < d_s` (inf when there is none:
        always, for one vehicle).
    separation_pair : ndarray of int, shape (T, 2)
        That pair, ``i < j`` (``-1, -1`` with none).
    vehicles : tuple of dict
        Per-vehicle metrics (:meth:`describe_metrics`); one vehicle's run: its metrics
        (the same dict), which have a fleet vehicle's keys with a fleet of one's values
        (``contact``, ``end_time``, ``min_separation`` inf: no other vehicle), so that
        ``for v in run.vehicles: v["contact"]`` takes either kind.

    Examples
    --------
    >>> import dipolarnav as dn
    >>> traj = dn.simulate(dn.scenarios.paper(), duration=5.0)
    >>> t, states = traj            # unpacks like python-control's responses
    >>> traj.status
    <Status.TIMEOUT: 'timeout'>
    >>> swap = dn.simulate(dn.fleet.antipodal(2, 20.0), duration=2.0)
    >>> swap.outcome, swap.states.shape, swap.vehicle(1).states.shape
    (<FleetOutcome.TIMEOUT: 'timeout'>, (201, 2, 6), (201, 6))
    """

    t: np.ndarray
    states: np.ndarray
    commands: np.ndarray
    potential: np.ndarray
    clearance: np.ndarray = _FromSamples()
    nearest: np.ndarray = _FromSamples()
    yaw_rate: np.ndarray = _FromSamples()
    status: Status | tuple[Status, ...] = None
    metrics: dict[str, Any] = field(default_factory=dict)
    scenario: Scenario | None = None
    active: np.ndarray = _FromSamples()
    separation: np.ndarray = _FromSamples()
    separation_pair: np.ndarray = _FromSamples()
    vehicles: tuple[dict[str, Any], ...] = _FromSamples()

    def __init__(self, t: np.ndarray, states: np.ndarray, commands: np.ndarray,
                 potential: np.ndarray, clearance: np.ndarray | None = None,
                 nearest: np.ndarray | None = None, yaw_rate: np.ndarray | None = None,
                 status: Status | tuple[Status, ...] | None = None,
                 metrics: dict[str, Any] | None = None, scenario: Scenario | None = None, *,
                 active: np.ndarray | None = None, separation: np.ndarray | None = None,
                 separation_pair: np.ndarray | None = None,
                 vehicles: tuple[dict[str, Any], ...] | None = None) -> None:
        """One vehicle's run: ``Trajectory(t, states, commands, potential, clearance,
        nearest, yaw_rate, status, metrics, scenario)`` with ``states`` of shape ``(T, 6)``
        and one :class:`Status`. A fleet's: ``states`` of shape ``(T, N, 6)``, ``status``
        one per vehicle, and the fleet's fields by keyword (``active``, ``separation``,
        ``separation_pair``, ``vehicles``). A field not given (``None``) is computed from
        the samples when first read (``clearance`` and ``separation`` need ``scenario``:
        NaN without it; a fleet's ``active`` not given is every sample, its ``vehicles``
        each vehicle's status alone), and so is, always, what the kind does not record
        (one vehicle's ``active``, ``separation``, ``separation_pair`` and ``vehicles``; a
        fleet's ``clearance``, ``nearest`` and ``yaw_rate``): a value given for one is not
        taken. So ``dataclasses.replace``, which reads every field of the run it copies
        (and so computes a fleet's clearance there, if it was not yet), carries what was
        recorded and computes the rest from the copy's own samples. A fleet's
        ``separation`` computed for a run read back from its folder is carried as given.

        Raises
        ------
        DipolarNavError
            ``status`` is missing, or not what ``states`` says: one :class:`Status` for
            ``(T, 6)``, one per vehicle for ``(T, N, 6)``.
        """
        # Lean: a batch builds one per run.
        fleet = (states.ndim if isinstance(states, np.ndarray) else np.ndim(states)) == 3
        if fleet:
            n = np.shape(states)[1]
            status = tuple(status) if isinstance(status, list | tuple) else status
            if not (isinstance(status, tuple) and len(status) == n
                    and all(isinstance(s, Status) for s in status)):
                from .._errors import DipolarNavError

                raise DipolarNavError(f"status: a fleet's run of {n} vehicles (states of "
                                      f"shape {np.shape(states)}) takes one Status per "
                                      f"vehicle, got {status!r}")
        elif not isinstance(status, Status):
            from .._errors import DipolarNavError

            raise DipolarNavError(f"status: one vehicle's run (states of shape "
                                  f"{np.shape(states)}) takes one Status, got {status!r}")
        # What a kind does not record is always computed from its own samples, never taken:
        # dataclasses.replace passes every field, read from the run it copies, so a value
        # given for one is what that run computed, from its samples and metrics, not these.
        if fleet:
            clearance = nearest = yaw_rate = None
        else:
            active = separation = separation_pair = vehicles = None
        # Straight into __dict__, where the dataclass's frozen __setattr__ and the fields'
        # descriptors (_FromSamples.__set__) would put them, in one call: a batch makes a
        # Trajectory per run (docs/speed.md, each run's result).
        self.__dict__.update(
            t=t, states=states, commands=commands, potential=potential, clearance=clearance,
            nearest=nearest, yaw_rate=yaw_rate, status=status,
            metrics={} if metrics is None else metrics, scenario=scenario, active=active,
            separation=separation, separation_pair=separation_pair,
            vehicles=None if vehicles is None else tuple(vehicles))

    # -- what a run is -----------------------------------------------------------------------
    @property
    def is_fleet(self) -> bool:
        """True for a fleet engine's run, of any ``N``: its arrays have a vehicle axis
        (``states`` ``(T, N, 6)``), its ``status`` is one per vehicle and its ``metrics``
        are the fleet's. False for one vehicle's run (``states`` ``(T, 6)``)."""
        return self.states.ndim == 3

    @property
    def n(self) -> int:
        """Number of vehicles (1 for one vehicle's run: code written for fleets, ``for i in
        range(run.n): run.vehicle(i)``, takes it too)."""
        return self.states.shape[1] if self.is_fleet else 1

    @property
    def outcome(self) -> FleetOutcome:
        """How the run ended as a whole: a fleet's outcome; for one vehicle's run, its
        status as a fleet of one's (``reached`` is ``all_reached``, ``stalled`` a
        ``deadlock``, a contact a ``collision``)."""
        if self.is_fleet:
            return FleetOutcome(self.metrics["outcome"])
        return _OUTCOME_OF_STATUS[self.status]

    @property
    def success(self) -> bool:
        """True when every vehicle arrived and stayed (one vehicle: it ended ``reached``),
        nothing touched anything, and the run passed its numerical check (:attr:`trusted`)."""
        return self.outcome.success and self.trusted

    @property
    def trusted(self) -> bool:
        """False when the run's numerical check failed, whatever its ending: one vehicle's
        Lyapunov check (``V`` rose by more than round-off in a step; the exact, Filippov,
        solution never lets it rise, so such a run is an artefact of a time step too coarse
        for the speed or the switching), a fleet's step check (a step moved a vehicle
        further than the room it started from: its clearance to the static world, half its
        gap to the nearest vehicle; the path between two states may then cross what it
        should not)."""
        return not any(str(self.metrics.get(check, "passed")).startswith("FAILED")
                       for check in _CHECKS)

    @property
    def message(self) -> str:
        """How the run ended, in one sentence."""
        ending = self.metrics.get("outcome") if self.is_fleet else self.status.value
        return str(self.metrics.get("message", ending))

    @property
    def fleet_metrics(self) -> dict[str, Any]:
        """The fleet's metrics of this run (:meth:`describe_metrics`, ``"fleet"``): a
        fleet's run's :attr:`metrics`; for one vehicle's run, its run as a fleet of one's,
        built from its status and metrics by the function that builds a fleet engine's
        (:func:`fleet_table`), so that it has the keys of the fleet engine's table of that
        scenario's fleet of one, and values that agree (``tests/test_one_result.py``).

        Built when read (a new dict at each read: one vehicle's run, and a batch of them,
        pay nothing for it until then). What one vehicle's run has no record of is what a
        fleet of one has: no other vehicle, so no closest pair (``min_separation`` inf,
        its pair and time ``None``), no ``conflicts`` (0) and no ``collisions`` between
        vehicles (a contact with an obstacle or the boundary counts as ``collided`` or
        ``left_workspace``). A stall ends the run there: ``deadlock`` is its status being
        ``stalled``, and ``jam_time`` the run's end (``None`` otherwise), as the fleet
        engine gives with ``stop_on_deadlock``. The step check is the fleet's rule on the
        run's ``max_step_to_clearance``, failed too by a contact that its Lyapunov check
        says a step jumped into (the fleet's ``jumps``), and by any other failed Lyapunov
        check (``V`` rose in a step, or a step covered more than half the way left to the
        goal: the fleet engines test neither, so the table has the run's
        ``lyapunov_check`` there, where a fleet of one's says passed). ``engine`` is
        ``None`` (one vehicle's run does not record whether the per-run kernel or the
        block engine flew it), ``threads`` 1 (each run of one vehicle is flown on one thread). A run whose
        metrics lack a count (a fleet vehicle's view: ``steps``, ``refined_steps``,
        ``max_step_to_clearance``, ``wall_time``) has ``None`` there, and its own
        ``step_check``.

        Raises
        ------
        DipolarNavError
            One vehicle's run without its scenario (the fleet's settings are read there).

        Examples
        --------
        >>> import dipolarnav as dn
        >>> run = dn.simulate(dn.scenarios.paper(), duration=5.0)
        >>> table = run.fleet_metrics
        >>> table["outcome"], table["n"], table["timeout"], table["min_separation"]
        ('timeout', 1, 1, inf)
        """
        if self.is_fleet:
            return self.metrics
        if self.scenario is None:
            from .._errors import DipolarNavError

            raise DipolarNavError("fleet_metrics: this run of one vehicle has no scenario to "
                                  "read the fleet's settings from")
        m = self.metrics
        stalled = self.status is Status.STALLED
        final_time = float(self.t[-1])
        check = str(m.get("lyapunov_check", ""))
        table = fleet_table(
            self.scenario, (self.status,), (m,), final_time=final_time, min_gap=math.inf,
            min_gap_pair=None, min_gap_time=math.nan, conflicts=0, collisions=(),
            deadlock=stalled, jam_time=final_time if stalled else math.nan,
            refined_steps=m.get("refined_steps"),
            max_step_to_clearance=m.get("max_step_to_clearance"),
            jumps=int(check.startswith(JUMPED_CHECK)), steps=m.get("steps"), engine=None,
            threads=1, wall_time=m.get("wall_time"),
            step_check=None if "max_step_to_clearance" in m else m.get("step_check"))
        if check.startswith("FAILED") and not str(table["step_check"]).startswith("FAILED"):
            # The Lyapunov check failed (V rose, or a step overshot), which the fleet engines
            # do not test (the others' motion may raise a vehicle's V): the table must not
            # call an artefact passed.
            table["step_check"] = check
        return table

    @property
    def positions(self) -> np.ndarray:
        """``states[..., :3]``: positions ``(x, y, z)``, shape ``(T, 3)`` or ``(T, N, 3)``."""
        return self.states[..., :3]

    @property
    def attitudes(self) -> np.ndarray:
        """``states[..., 3:]``: ``(bank, elevation, azimuth)``, shape ``(T, 3)`` or
        ``(T, N, 3)``."""
        return self.states[..., 3:]

    def __iter__(self):
        return iter((self.t, self.states))

    def __len__(self) -> int:
        return len(self.t)

    # -- one vehicle's run -----------------------------------------------------------------
    def vehicle(self, i: int) -> Trajectory:
        """Vehicle ``i``'s run as a run of one vehicle: for one vehicle's run, itself
        (``i`` = 0 or -1); for a fleet's, its samples to where its run ended, its status,
        its metrics and its scenario alone in the static world
        (:meth:`Scenario.vehicle_scenario`), so that it plots, tabulates and writes as a
        single run does (``fleet.vehicle(3).plot()``).

        What the fleet engines do not record per sample is computed from the samples, by
        the formulas the per-run kernel records them with: the clearance of the vehicle's
        sphere to the static world and what it is to (:meth:`World.distances`; ``-1``: the
        boundary), and the body yaw rate :math:`r = -s_1 w_2 + c_2 c_1 w_3`
        (:func:`dipolarnav.kinematics.body_rates`). The clearance is to obstacles and
        boundary only; the gaps to the other vehicles are the fleet's
        (:attr:`separation`, the view's ``min_separation``). A vehicle whose run ended
        before the fleet's (a contact, a stop) has its samples up to the first one at or
        after its ``end_time``.

        A fleet vehicle's view has as :attr:`metrics` the vehicle's own
        (:meth:`describe_metrics`, ``"vehicle"``) with ``final_time``, ``vehicle`` (its
        index), ``max_potential_increase`` (between its recorded samples: every step's
        when ``record_every`` is 1) and the fleet's ``step_check``: a fleet run whose step
        check failed gives views that are not :attr:`trusted` either, nor is the view of a
        vehicle that stopped (``diverged``, ``step_limit``), as one vehicle's run that ended
        so is not.

        Parameters
        ----------
        i : int
            The vehicle, ``0 <= i < n`` (negative indices count from the end).

        Returns
        -------
        Trajectory
            One vehicle's run (no vehicle axis).

        Raises
        ------
        DipolarNavError
            ``i`` is not an integer or not a vehicle of this run.

        Examples
        --------
        >>> from dipolarnav import fleet
        >>> run = fleet.simulate_fleet(fleet.antipodal(2, 20.0), duration=2.0)
        >>> one = run.vehicle(1)
        >>> one.states.shape, one.status
        ((201, 6), <Status.TIMEOUT: 'timeout'>)
        """
        i = self._vehicle_index(i)
        if not self.is_fleet:
            return self
        metrics = dict(self.vehicles[i])
        end = metrics.get("end_time")
        rows = len(self.t)
        if end is not None and math.isfinite(end):
            rows = min(rows, int(np.searchsorted(self.t, end, side="left")) + 1)
        states = self.states[:rows, i]
        commands = self.commands[:rows, i]
        scenario = self.scenario.vehicle_scenario(i) if self.scenario is not None else None
        clearance, nearest, yaw_rate = _measured(scenario, self._radius(i), states, commands)
        V = self.potential[:rows, i]
        rises = np.diff(V)
        rises = rises[np.isfinite(rises)]
        metrics.update(final_time=float(self.t[rows - 1]), vehicle=i,
                       step_check=self._vehicle_check(i),
                       max_potential_increase=float(rises.max()) if rises.size else -math.inf)
        return Trajectory(t=self.t[:rows], states=states, commands=commands,
                          potential=V, clearance=clearance,
                          nearest=nearest, yaw_rate=yaw_rate, status=self.status[i],
                          metrics=metrics, scenario=scenario)

    def _vehicle_index(self, i: int) -> int:
        """``i`` as an index, or a one-line :class:`~dipolarnav.DipolarNavError`
        (:func:`~dipolarnav.model._limits.check_index`)."""
        return check_index(i, self.n, "this fleet of" if self.n > 1 else "this run of")

    def _vehicle_check(self, i: int) -> str:
        """The step check of vehicle ``i``'s view: the fleet's, failed also when the vehicle
        stopped (``diverged``, ``step_limit``), as one vehicle's Lyapunov check fails then
        (the fleet's measures only the steps taken, and passes)."""
        check = str(self.metrics.get("step_check", "passed"))
        if check.startswith("FAILED"):
            return check
        return STOPPED_CHECK.get(self.status[i], check)

    def _radius(self, i: int) -> float:
        """Vehicle ``i``'s radius (NaN without a scenario)."""
        return math.nan if self.scenario is None else float(self.scenario.vehicles[i].radius)

    def _derive(self, name: str) -> Any:
        """A field not given (:class:`_FromSamples`), from the samples."""
        if name in ("clearance", "nearest", "yaw_rate"):
            if not self.is_fleet:
                measured = _measured(self.scenario, self._radius(0), self.states, self.commands)
            else:  # vehicle by vehicle, each with its own radius (as its view computes it)
                measured = [np.stack(column, axis=1) for column in zip(
                    *(_measured(self.scenario, self._radius(i), self.states[:, i],
                                self.commands[:, i]) for i in range(self.n)), strict=True)]
            return self._kept(("clearance", "nearest", "yaw_rate"), measured, name)
        if name == "active":
            return np.ones(self.potential.shape, dtype=bool)
        if name == "vehicles":
            return (tuple({"status": s.value} for s in self.status) if self.is_fleet
                    else (self.metrics,))
        if not self.is_fleet or self.n < 2:  # separation, separation_pair: no pair
            gaps = (np.full(len(self.t), np.inf), np.full((len(self.t), 2), -1, dtype=np.int64))
        elif self.scenario is None:  # no radii to measure with
            gaps = (np.full(len(self.t), np.nan), np.full((len(self.t), 2), -1, dtype=np.int64))
        else:
            gaps = fleet_separations(self.scenario, self.positions, self.active)
        return self._kept(("separation", "separation_pair"), gaps, name)

    def _kept(self, names: tuple[str, ...], values, name: str) -> Any:
        """``name``'s value of ``values``, computed in one pass with the others of
        ``names``: those not given are kept too, so that reading them (``columns``,
        ``dataclasses.replace``) does not pay the pass again."""
        for key, value in zip(names, values, strict=True):
            if self.__dict__.get(key) is None:
                self.__dict__[key] = value
        return self.__dict__[name]

    # -- tables, figures and files ---------------------------------------------------------
    def describe_metrics(self=None) -> dict:  # noqa: N805 - on the class or on a run
        """What each entry of :attr:`metrics` means.

        Called on the class (``Trajectory.describe_metrics()``) or on one vehicle's run:
        ``{metric: meaning}`` of one vehicle's run (its :attr:`vehicles` entry is its
        metrics). On a fleet vehicle's view (:meth:`vehicle`): ``{metric: meaning}`` of its
        metrics, the vehicle's row and what the view adds. On a fleet's run:
        ``{"fleet": {...}, "vehicle": {...}}``, the fleet's metrics and each entry of
        :attr:`vehicles`. :attr:`fleet_metrics`, of either kind, has the keys of
        ``"fleet"``.
        """
        if isinstance(self, Trajectory) and self.is_fleet:
            return {"fleet": dict(_FLEET_DOC), "vehicle": dict(_VEHICLE_DOC)}
        if isinstance(self, Trajectory) and "vehicle" in self.metrics:  # a fleet vehicle's view
            return {**_VEHICLE_DOC, **_VIEW_DOC}
        return dict(_METRIC_DOC)

    def columns(self) -> dict[str, np.ndarray]:
        """The samples as named columns, in the order of ``trajectory.csv``.

        Returns
        -------
        dict of str to numpy.ndarray
            One vehicle's run, one row per sample: ``t, x, y, z, bank, elevation, azimuth,
            u, w1, w2, w3, potential, clearance`` as float64, ``nearest`` as int64 (-1: the
            boundary), ``yaw_rate`` as float64. A fleet's, one row per (sample, vehicle)
            (``FLEET_TRAJECTORY_COLUMNS``): ``t, vehicle, active, x, y, z, bank, elevation,
            azimuth, u, w1, w2, w3, potential``.
        """
        if self.is_fleet:
            T, N = self.potential.shape
            out: dict[str, np.ndarray] = {
                "t": np.repeat(self.t, N),
                "vehicle": np.tile(np.arange(N, dtype=np.int64), T),
                "active": self.active.reshape(-1),
            }
            for k, name in enumerate(FLEET_TRAJECTORY_COLUMNS[3:9]):
                out[name] = self.states[..., k].reshape(-1)
            for k, name in enumerate(FLEET_TRAJECTORY_COLUMNS[9:13]):
                out[name] = self.commands[..., k].reshape(-1)
            out["potential"] = self.potential.reshape(-1)
            return out
        data = np.column_stack([self.t, self.states, self.commands, self.potential,
                                self.clearance, self.nearest, self.yaw_rate])
        return {name: (data[:, i].astype(np.int64) if name == "nearest"
                       else np.ascontiguousarray(data[:, i], dtype=np.float64))
                for i, name in enumerate(TRAJECTORY_COLUMNS)}

    def summary(self) -> dict[str, Any]:
        """:attr:`metrics` as JSON-able data, as ``summary.json`` holds them (non-finite
        numbers ``None``, statuses their values); a fleet's with the per-vehicle list under
        ``"vehicles"``."""
        if self.is_fleet:
            return jsonable({**self.metrics, "vehicles": list(self.vehicles)})
        return jsonable(self.metrics)

    def to_csv(self, path: str | Path) -> Path:
        """Write :meth:`columns` as CSV (``trajectory.csv``): a header naming them, then one
        row per sample (a fleet's: per sample and vehicle); floats as Python's ``repr`` (read
        back exactly), integers and flags as integers (``active`` 1 or 0)."""
        path = Path(path)
        columns = self.columns()
        cells = [c.astype(np.int64).tolist() if c.dtype.kind in "biu"
                 else [repr(v) for v in c.tolist()] for c in columns.values()]
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(list(columns))
            w.writerows(zip(*cells, strict=True))
        return path

    def to_parquet(self, path: str | Path) -> Path:
        """Write the samples as a Parquet table with the columns and values of
        :meth:`to_csv` (``trajectory.parquet``; as sweeps write theirs, with pyarrow).

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        path = Path(path)
        pq.write_table(pa.table(self.columns()), path)
        return path

    def to_json(self, path: str | Path) -> Path:
        """Write :meth:`summary` as JSON (``summary.json``)."""
        path = Path(path)
        path.write_text(json.dumps(self.summary(), indent=2) + "\n")
        return path

    def plot(self, out_dir: str | Path | None = None) -> dict:
        """The figures a run writes, also written to ``out_dir`` as ``NAME.png`` if given.

        Parameters
        ----------
        out_dir : str or Path, optional

        Returns
        -------
        dict
            One vehicle's run (:func:`dipolarnav.plotting.run_figures`): ``{"trajectory":
            Figure, "history": Figure, "rates": Figure, "potential": Figure}``. A fleet's
            (:mod:`dipolarnav.figures._fleet`): ``{"paths": Figure, "separation": Figure}``.
        """
        # Matplotlib only when figures are wanted
        if self.is_fleet:
            from ..figures._fleet import fleet_figures

            return _saved(fleet_figures(self), out_dir)
        from ..figures import plotting

        return _saved(plotting.run_figures(self), out_dir)

    def table(self) -> str:
        """The metrics as aligned text: one vehicle's as two columns; a fleet's as the
        per-vehicle table, then the fleet's lines."""
        if not self.is_fleet:
            return "\n".join(key_lines(self.metrics, self.metrics))
        head = ["vehicle", "status", "time_to_goal", "path_length", "final_error",
                "min_clearance", "min_separation", "contact"]
        rows = [head]
        for i, v in enumerate(self.vehicles):
            rows.append([str(i), v["status"], _fmt(v["time_to_goal"]), _fmt(v["path_length"]),
                         _fmt(v["final_position_error"]), _fmt(v["min_clearance"]),
                         _fmt(v["min_separation"]), v["contact"] or "-"])
        widths = [max(len(r[c]) for r in rows) for c in range(len(head))]
        lines = ["  ".join(cell.ljust(w) for cell, w in zip(r, widths, strict=True)).rstrip()
                 for r in rows]
        keys = ["outcome", "message", "reached", "left_goal", "n_collisions", "min_separation",
                "min_separation_pair", "min_separation_time", "conflicts", "makespan",
                "sum_of_arrival_times", "deadlock", "jam_time", "step_check", "steps",
                "wall_time"]
        return "\n".join([*lines, "", *key_lines(self.metrics, keys, _fmt)])

    def __repr__(self) -> str:
        if self.is_fleet:
            return (f"Trajectory(n={self.n}, outcome={self.metrics.get('outcome')!r}, "
                    f"samples={len(self.t)}, "
                    f"final_time={float(self.t[-1]) if len(self.t) else 0.0})")
        return (f"Trajectory(status={self.status.value!r}, samples={len(self.t)}, "
                f"final_time={self.metrics.get('final_time')})")


#: Every metric that holds a numerical check (one fleet vehicle's view carries the fleet's
#: step check: :meth:`Trajectory.vehicle`).
_CHECKS = ("lyapunov_check", "step_check")


def _measured(scenario: Scenario | None, radius: float, states: np.ndarray,
              commands: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The clearance of a vehicle of ``radius`` to ``scenario``'s world, its nearest obstacle
    (``-1``: the boundary) and its body yaw rate at its samples, as the per-run kernel
    records them (NaN clearance without a scenario)."""
    from ..model.kinematics import body_rates

    rows = len(states)
    if scenario is not None:
        d = scenario.world.distances(states[:, :3], radius)
        nearest = np.argmin(d, axis=1)
        clearance = d[np.arange(rows), nearest]
        nearest = np.where(nearest == d.shape[1] - 1, -1, nearest).astype(np.int64)
    else:  # a run built without its scenario: no world to measure against
        clearance = np.full(rows, math.nan)
        nearest = np.full(rows, -1, dtype=np.int64)
    yaw_rate = body_rates(states[:, 3:], commands[:, 1:4])[:, 2]
    return clearance, nearest, yaw_rate


def fleet_separations(fleet: Scenario, positions: np.ndarray,
                      active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The closest pair's gap at each sample, as a fleet's :attr:`Trajectory.separation` holds it.

    The smallest :math:`|p_i - p_j| - r_i - r_j` over the pairs in the world within the
    sensing radius of each other, :math:`|p_i - p_j| < d_s`, and that pair (``i < j``; the
    first in order among equal gaps), computed as the reference engine computes it; the
    compiled kernel computes the same expression, and may differ only in a pair at exactly
    :math:`d_s` or in the pair among equal gaps.

    Parameters
    ----------
    fleet : Scenario
    positions : ndarray, shape (T, N, 3)
    active : ndarray of bool, shape (T, N)

    Returns
    -------
    separation : ndarray, shape (T,)
        inf at a sample with no such pair.
    separation_pair : ndarray of int, shape (T, 2)
        ``-1, -1`` at a sample with no such pair.

    Examples
    --------
    >>> from dipolarnav import fleet
    >>> traj = fleet.simulate_fleet(fleet.antipodal(4, 30.0), duration=0.5, engine="reference")
    >>> gap, pair = fleet_separations(traj.scenario, traj.positions, traj.active)
    >>> bool((gap == traj.separation).all() and (pair == traj.separation_pair).all())
    True
    """
    from scipy.spatial import cKDTree  # only when a fleet run is read back

    positions = np.asarray(positions, dtype=float)
    active = np.asarray(active, dtype=bool)
    radii = np.asarray(fleet.radii, dtype=float)
    d_s = float(fleet.sensing_radius)
    T = positions.shape[0]
    separation = np.full(T, np.inf)
    pair = np.full((T, 2), -1, dtype=np.int64)
    for k in range(T):
        present = np.flatnonzero(active[k] & np.isfinite(positions[k]).all(axis=1))
        if len(present) < 2:
            continue
        # Candidates with a margin for the tree's rounding; the test is the reference's.
        local = cKDTree(positions[k, present]).query_pairs(d_s * (1 + 1e-9),
                                                           output_type="ndarray")
        if not len(local):
            continue
        i, j = present[local[:, 0]], present[local[:, 1]]  # i < j: present is sorted
        centre = np.linalg.norm(positions[k, i] - positions[k, j], axis=-1)
        within = centre < d_s
        if not within.any():
            continue
        i, j = i[within], j[within]
        gap = centre[within] - radii[i] - radii[j]
        best = np.lexsort((j, i, gap))[0]
        separation[k] = gap[best]
        pair[k] = (i[best], j[best])
    return separation, pair


def fleet_table(fleet: Scenario, status: tuple[Status, ...], vehicles: Sequence[dict[str, Any]],
                *, final_time: float, min_gap: float, min_gap_pair: Sequence[int] | None,
                min_gap_time: float, conflicts: int, collisions: Sequence[Sequence[float]],
                deadlock: bool, jam_time: float, refined_steps: int | None,
                max_step_to_clearance: float | None, jumps: int, steps: int | None,
                engine: str | None, threads: int, wall_time: float | None,
                step_check: str | None = None) -> dict[str, Any]:
    """A fleet's metrics (:meth:`Trajectory.describe_metrics`, ``"fleet"``), from its
    vehicles' statuses and rows and the facts of the fleet's run: the one function for a
    fleet engine's run (:func:`dipolarnav.results._fleet_run.build_trajectory`) and for one
    vehicle's, as a fleet of one (:attr:`Trajectory.fleet_metrics`).

    Parameters
    ----------
    fleet : Scenario
        Its settings: the field, ``k``, the law, ``d_s``, ``X``, the time step.
    status : tuple of Status
        Each vehicle's, as its row says it (``reached`` or ``left_goal`` settled).
    vehicles : sequence of dict
        Each vehicle's row; its ``time_to_goal`` (``None``: never) is read (a row without
        one, of a run built bare: no makespan).
    final_time : float
        When the run ended [s].
    min_gap, min_gap_pair, min_gap_time
        The closest approach of two vehicles over the run (inf, ``None``, NaN: none within
        ``d_s``).
    conflicts : int
        Distinct pairs that came within ``d_s``.
    collisions : sequence of (i, j, t)
        Each contact between two vehicles.
    deadlock : bool
    jam_time : float
        NaN: never jammed.
    refined_steps, max_step_to_clearance, steps, wall_time
        The integrator's counts (``None``: not recorded, written as ``None``).
    jumps : int
        Vehicles whose contact was made inside a step that left free space (fails the step
        check).
    engine : str or None
    threads : int
    step_check : str, optional
        Taken as given; by default failed by ``jumps`` or by ``max_step_to_clearance``
        above 1 (``None`` if that is not recorded either).

    Returns
    -------
    dict
        The keys and order of a fleet's ``summary.json``, less ``vehicles``.
    """
    n = fleet.n
    counts = {s: sum(1 for x in status if x is s) for s in Status}
    all_reached = counts[Status.REACHED] == n
    collisions = [[int(i), int(j), float(t)] for i, j, t in collisions]
    touched = counts[Status.COLLIDED] + counts[Status.LEFT_WORKSPACE]
    if counts[Status.DIVERGED]:
        outcome = FleetOutcome.DIVERGED
    elif touched:
        outcome = FleetOutcome.COLLISION
    elif deadlock:
        outcome = FleetOutcome.DEADLOCK
    elif counts[Status.STEP_LIMIT]:
        outcome = FleetOutcome.STEP_LIMIT
    elif all_reached:
        outcome = FleetOutcome.ALL_REACHED
    elif counts[Status.LEFT_GOAL] and not (counts[Status.TIMEOUT] or counts[Status.STALLED]):
        outcome = FleetOutcome.LEFT_GOAL
    else:
        outcome = FleetOutcome.TIMEOUT
    times = [v.get("time_to_goal") for v in vehicles]
    if all_reached and None not in times:  # a run built bare may not say when
        arrival = np.array(times, dtype=float)
        makespan = float(np.max(arrival))
        arrivals = float(np.sum(arrival))
    else:
        makespan = arrivals = None
    pair = min_gap_pair
    min_gap = float(min_gap)
    gap_text = (f"closest approach {min_gap:.3g} between vehicles {pair[0]} and {pair[1]} at "
                f"t = {float(min_gap_time):.2f} s" if pair is not None
                else f"no two vehicles came within the sensing radius {fleet.sensing_radius:g}"
                if n > 1 else "no other vehicle")
    if outcome is FleetOutcome.ALL_REACHED and n > 1:
        last = "" if makespan is None else f"the last at t = {makespan:.2f} s; "
        message = f"all {n} vehicles reached their goals; {last}{gap_text}"
    elif outcome is FleetOutcome.ALL_REACHED:  # a fleet of one
        at = "" if makespan is None else f" at t = {makespan:.2f} s"
        message = f"the vehicle reached its goal{at}; {gap_text}"
    else:
        parts = [f"{counts[s]} {s.value}" for s in Status if counts[s]]
        what = {
            FleetOutcome.DIVERGED: "a vehicle diverged",
            FleetOutcome.COLLISION: (f"{len(collisions)} collision(s) between vehicles, "
                                     f"{touched} vehicle(s) touched something"),
            FleetOutcome.DEADLOCK: (f"deadlock at t = {final_time:.2f} s: every vehicle still "
                                    f"on its way was stalled"),
            FleetOutcome.STEP_LIMIT: "a vehicle needed a step shorter than the integrator's",
            FleetOutcome.TIMEOUT: f"timed out at t = {final_time:.2f} s",
            FleetOutcome.LEFT_GOAL: (f"every vehicle arrived, but {counts[Status.LEFT_GOAL]} "
                                     f"were not at their goals at t = {final_time:.2f} s"),
        }[outcome]
        message = f"{what}; vehicles: {', '.join(parts)}; {gap_text}"
    if step_check is None and max_step_to_clearance is not None:
        step_check = _step_check(int(jumps), float(max_step_to_clearance))
    return {
        "n": n,
        "outcome": outcome.value,
        "message": message,
        "reached": counts[Status.REACHED],
        "left_goal": counts[Status.LEFT_GOAL],
        "collided": counts[Status.COLLIDED],
        "left_workspace": counts[Status.LEFT_WORKSPACE],
        "stalled": counts[Status.STALLED],
        "timeout": counts[Status.TIMEOUT],
        "diverged": counts[Status.DIVERGED],
        "step_limit": counts[Status.STEP_LIMIT],
        "all_reached": all_reached,
        "min_separation": min_gap,
        "min_separation_pair": None if pair is None else [int(pair[0]), int(pair[1])],
        "min_separation_time": None if pair is None else float(min_gap_time),
        "conflicts": int(conflicts),
        "n_collisions": len(collisions),
        "collisions": collisions,
        "makespan": makespan,
        "sum_of_arrival_times": arrivals,
        "deadlock": bool(deadlock),
        "jam_time": None if math.isnan(jam_time) else float(jam_time),
        "coordination": fleet.coordination,
        "field": fleet.field_kind,
        "k": _flown_k(fleet),
        "k_source": fleet.k_source,
        "k_certificate": fleet.k_summary(),
        "law": fleet.law,
        "sensing_radius": fleet.sensing_radius,
        "cooperation_threshold": fleet.cooperation_threshold,
        "refined_steps": _maybe(int, refined_steps),
        "max_step_to_clearance": _maybe(float, max_step_to_clearance),
        "step_check": step_check,
        "steps": _maybe(int, steps),
        "time_step": fleet.time_step,
        "engine": engine,
        "threads": int(threads),
        "wall_time": _maybe(float, wall_time),
    }


def _maybe(kind: type, value: Any) -> Any:
    """``kind(value)``, ``None`` for ``None`` (a count one vehicle's view does not carry)."""
    return None if value is None else kind(value)


def _flown_k(fleet: Scenario) -> float | list[float]:
    """The fleet's ``k``, or its vehicles' when ``k = "auto"`` gave them different ones."""
    if fleet.k_source == "given":
        return float(fleet.k)
    ks = [float(k) for k in fleet.resolved_ks]
    return ks[0] if len(set(ks)) == 1 else ks


def _step_check(jumps: int, ratio: float) -> str:
    """The fleet's step check (``step_check``): failed by a contact found where an RK4
    stage point left free space (``jumps``: a step of the integrator, which the flow, along
    which ``V < 1`` does not rise, never takes; as one vehicle's Lyapunov check fails for a
    contact made by a jump), else by a step longer than the room it started from
    (``ratio``, ``max_step_to_clearance``)."""
    if jumps:
        who = "a vehicle" if jumps == 1 else f"{jumps} vehicles"
        return (f"FAILED: {who} touched something inside a step whose RK4 stage points left "
                f"free space: the integrator jumped there, the flow (V < 1, never rising) "
                f"cannot; the time step is too coarse for these speeds")
    if ratio <= 1.0:
        return "passed"
    return (f"FAILED: a step moved a vehicle {ratio:.3g} times the room it started from (its "
            f"clearance, half its gap to the nearest vehicle), so its path between two states "
            f"may cross an obstacle or another vehicle; the time step is too coarse for these "
            f"speeds")


def _saved(figures: dict, out_dir: str | Path | None) -> dict:
    """``figures``, also written to ``out_dir`` as ``NAME.png`` if it is given (``plot()``)."""
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        for name, fig in figures.items():
            fig.savefig(out / f"{name}.png", dpi=110)
    return figures


def _text(value: Any) -> str:
    """A value in a table: a float to 6 significant digits."""
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def key_lines(metrics: dict[str, Any], keys, text=_text) -> list[str]:
    """``key  value`` lines of ``metrics[key]`` (``text`` of it), the values aligned."""
    width = max(len(k) for k in keys)
    return [f"{k:<{width}}  {text(metrics.get(k))}" for k in keys]


def _from_folder(columns: dict[str, np.ndarray], metrics: dict[str, Any],
                 scenario: Scenario) -> Trajectory:
    """One vehicle's :class:`Trajectory` from its run folder's columns (of shape ``(T, 1)``)
    and checked summary (:func:`dipolarnav.results._run_folder.read_run`)."""
    one = {name: values[:, 0] for name, values in columns.items()}
    return Trajectory(
        t=one["t"],
        states=np.column_stack([one[k] for k in TRAJECTORY_COLUMNS[1:7]]),
        commands=np.column_stack([one[k] for k in TRAJECTORY_COLUMNS[7:11]]),
        potential=one["potential"],
        clearance=one["clearance"],
        nearest=one["nearest"],
        yaw_rate=one["yaw_rate"],
        status=Status(metrics["status"]),
        metrics=_with_row_keys(metrics),
        scenario=scenario,
    )


#: Where :func:`_with_row_keys` puts each key of a fleet vehicle's row: after this metric.
_ROW_KEYS_AFTER = {"message": "contact", "final_time": "end_time",
                   "min_clearance_to": "min_separation"}


def _with_row_keys(metrics: dict[str, Any]) -> dict[str, Any]:
    """One vehicle's metrics with a fleet vehicle's ``contact``, ``end_time`` and
    ``min_separation``: as read, or, from a folder written before one vehicle's metrics had
    them, made from its status as the engine makes them (a contact is the thing its
    clearance was smallest to; a contact or a stop ends the run at ``final_time``)."""
    if "contact" in metrics or "status" not in metrics:
        return metrics
    status = Status(metrics["status"])
    touched = status in (Status.COLLIDED, Status.LEFT_WORKSPACE)
    made = {
        "contact": (("boundary" if status is Status.LEFT_WORKSPACE
                     else metrics.get("min_clearance_to")) if touched else None),
        "end_time": (metrics.get("final_time") if touched or status in STOPPED_CHECK
                     else None),
        "min_separation": math.inf,
    }
    out: dict[str, Any] = {}
    for key, value in metrics.items():
        out[key] = value
        if _ROW_KEYS_AFTER.get(key) in made:
            name = _ROW_KEYS_AFTER[key]
            out[name] = made.pop(name)
    return {**out, **made}


#: One vehicle's run folder: one row per sample (:func:`dipolarnav.results._run_folder.read_run`).
RUN_LAYOUT = RunLayout(columns=TRAJECTORY_COLUMNS, ending=("status", Status),
                       build=_from_folder, integers=("nearest",),
                       infinite_if_null={"min_separation": math.inf,
                                         "max_potential_increase": -math.inf})


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return _text(value)


def jsonable(value: Any) -> Any:
    """``value`` as JSON holds it (a run's ``summary.json``, a sweep's): dicts with string
    keys, lists, a :class:`Status` as its value, NumPy's booleans and integers as Python's,
    and a non-finite number as ``None``."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, Status):
        return value.value
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, int | np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        v = float(value)
        return v if math.isfinite(v) else None
    return value
