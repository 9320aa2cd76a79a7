"""The result of a fleet simulation: every vehicle's recorded run, its status, the fleet's metrics."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..scenarios._scenario import Scenario
from ._run_folder import FLEET_TRAJECTORY_COLUMNS, RunLayout
from ._trajectory import (
    STOPPED_CHECK,
    Ending,
    RunOutput,
    Status,
    Trajectory,
    _jsonable,
    _saved,
    _text,
    key_lines,
)

__all__ = ["RUN_LAYOUT", "FleetOutcome", "FleetTrajectory", "fleet_separations"]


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
    "min_clearance": "smallest gap of its sphere to an obstacle or the boundary",
    "min_clearance_to": "what that was: 'obstacle l' or 'boundary'",
    "min_separation": ("smallest gap of its sphere to another vehicle's within d_s (null: "
                       "no vehicle came within d_s of it)"),
    "rms_w1": "RMS bank rate w1 [rad/s]",
    "rms_w2": "RMS elevation rate w2 [rad/s]",
    "rms_w3": "RMS azimuth rate w3 [rad/s]",
    "rms_yaw_rate": "RMS body yaw rate r [rad/s]",
    "peak_speed": "largest |u| [length/s]",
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
                       "pairs within d_s of each other (null: no pair came within d_s; every "
                       "gap exceeded d_s - r_i - r_j)"),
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
    "engine": "compiled (the kernel) or reference (plain NumPy)",
    "threads": "threads the compiled kernel used",
    "wall_time": "wall-clock time of the simulation [s]",
}


@dataclass(frozen=True, eq=False)
class FleetTrajectory(RunOutput):
    """A simulated fleet: every vehicle's samples, statuses and the fleet's metrics.

    ``N`` vehicles, ``T`` samples (every ``record_every``-th step, the first and the last).

    Attributes
    ----------
    t : ndarray, shape (T,)
        Sample times [s].
    states : ndarray, shape (T, N, 6)
        ``[x, y, z, bank, elevation, azimuth]`` of every vehicle; a vehicle that left the
        world keeps its last state in free space.
    commands : ndarray, shape (T, N, 4)
        ``[u, w1, w2, w3]`` (NaN for a vehicle not in the world).
    potential : ndarray, shape (T, N)
        :math:`V_i` (NaN for a vehicle not in the world).
    active : ndarray of bool, shape (T, N)
        The vehicle is in the world: flying, or standing still where it stopped
        (``diverged``, ``step_limit``: its commands are then zeros, its potential NaN).
    separation : ndarray, shape (T,)
        Smallest gap :math:`|p_i - p_j| - r_i - r_j` over the pairs in the world within the
        sensing radius of each other, :math:`|p_i - p_j| < d_s` (inf when there is none).
    separation_pair : ndarray of int, shape (T, 2)
        That pair, ``i < j`` (``-1, -1`` with none).
    status : tuple of Status
        Per vehicle.
    vehicles : tuple of dict
        Per-vehicle metrics (:meth:`describe_metrics`).
    metrics : dict
        The fleet's metrics (:meth:`describe_metrics`).
    scenario : Scenario

    Examples
    --------
    >>> from dipolarnav import fleet
    >>> traj = fleet.simulate_fleet(fleet.antipodal(2, 20.0), duration=2.0)
    >>> traj.outcome, traj.states.shape
    (<FleetOutcome.TIMEOUT: 'timeout'>, (201, 2, 6))
    """

    t: np.ndarray
    states: np.ndarray
    commands: np.ndarray
    potential: np.ndarray
    active: np.ndarray
    separation: np.ndarray
    separation_pair: np.ndarray
    status: tuple[Status, ...]
    vehicles: tuple[dict[str, Any], ...]
    metrics: dict[str, Any] = field(default_factory=dict)
    scenario: Scenario | None = None

    @property
    def n(self) -> int:
        """Number of vehicles."""
        return self.states.shape[1]

    @property
    def outcome(self) -> FleetOutcome:
        """How the run ended as a whole."""
        return FleetOutcome(self.metrics["outcome"])

    @property
    def success(self) -> bool:
        """Every vehicle arrived, nothing touched anything, and the run is :attr:`trusted`."""
        return self.outcome.success and self.trusted

    @property
    def message(self) -> str:
        """How the run ended, in one sentence."""
        return str(self.metrics.get("message", self.metrics.get("outcome")))

    def vehicle(self, i: int) -> Trajectory:
        """Vehicle ``i``'s run as one vehicle's :class:`~dipolarnav.Trajectory`: its samples
        to where its run ended, its status, its metrics and its scenario alone in the
        static world (:meth:`Scenario.vehicle_scenario`), so that it plots, tabulates
        and writes as a single run does (``fleet.vehicle(3).plot()``).

        What the fleet engines do not record per sample is computed from the samples, by
        the formulas the per-run kernel records them with: the clearance of the vehicle's
        sphere to the static world and what it is to (:meth:`World.distances`; ``-1``: the
        boundary), and the body yaw rate :math:`r = -s_1 w_2 + c_2 c_1 w_3`
        (:func:`dipolarnav.kinematics.body_rates`). The clearance is to obstacles and
        boundary only; the gaps to the other vehicles are the fleet's
        (:attr:`separation`, the view's ``min_separation``). A vehicle whose run ended
        before the fleet's (a contact, a stop) has its samples up to the first one at or
        after its ``end_time``.

        The view's :attr:`~dipolarnav.Trajectory.metrics` are the vehicle's own
        (:meth:`describe_metrics`, ``"vehicle"``) with ``final_time``, ``vehicle`` (its
        index), ``max_potential_increase`` (between its recorded samples: every step's
        when ``record_every`` is 1) and the fleet's ``step_check``: a fleet run whose step
        check failed gives views that are not :attr:`~dipolarnav.Trajectory.trusted` either,
        nor is the view of a vehicle that stopped (``diverged``, ``step_limit``), as one
        vehicle's run that ended so is not.

        Parameters
        ----------
        i : int
            The vehicle, ``0 <= i < n`` (negative indices count from the end).

        Returns
        -------
        Trajectory

        Raises
        ------
        DipolarNavError
            ``i`` is not an integer or not a vehicle of this fleet.

        Examples
        --------
        >>> from dipolarnav import fleet
        >>> run = fleet.simulate_fleet(fleet.antipodal(2, 20.0), duration=2.0)
        >>> one = run.vehicle(1)
        >>> one.states.shape, one.status
        ((201, 6), <Status.TIMEOUT: 'timeout'>)
        """
        from ..model.kinematics import body_rates

        i = self._vehicle_index(i)
        metrics = dict(self.vehicles[i])
        end = metrics.get("end_time")
        rows = len(self.t)
        if end is not None and math.isfinite(end):
            rows = min(rows, int(np.searchsorted(self.t, end, side="left")) + 1)
        states = self.states[:rows, i]
        commands = self.commands[:rows, i]
        scenario = self.scenario.vehicle_scenario(i) if self.scenario is not None else None
        if scenario is not None:
            radius = scenario.vehicle_radius
            d = scenario.world.distances(states[:, :3], radius)
            nearest = np.argmin(d, axis=1)
            clearance = d[np.arange(rows), nearest]
            nearest = np.where(nearest == d.shape[1] - 1, -1, nearest).astype(np.int64)
        else:  # a run built without its scenario: no world to measure against
            clearance = np.full(rows, math.nan)
            nearest = np.full(rows, -1, dtype=np.int64)
        yaw_rate = body_rates(states[:, 3:], commands[:, 1:4])[:, 2]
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

    def _vehicle_check(self, i: int) -> str:
        """The step check of vehicle ``i``'s view: the fleet's, failed also when the vehicle
        stopped (``diverged``, ``step_limit``), as one vehicle's Lyapunov check fails then
        (the fleet's measures only the steps taken, and passes)."""
        check = str(self.metrics.get("step_check", "passed"))
        if check.startswith("FAILED"):
            return check
        return STOPPED_CHECK.get(self.status[i], check)

    @staticmethod
    def describe_metrics() -> dict[str, dict[str, str]]:
        """What each entry of :attr:`metrics` (``"fleet"``) and of :attr:`vehicles`
        (``"vehicle"``) means."""
        return {"fleet": dict(_FLEET_DOC), "vehicle": dict(_VEHICLE_DOC)}

    # -- tables and files -----------------------------------------------------------------
    def columns(self) -> dict[str, np.ndarray]:
        """The samples in long form, one row per (sample, vehicle), as named columns
        (:data:`~dipolarnav.results._run_folder.FLEET_TRAJECTORY_COLUMNS`: ``t, vehicle, active, x,
        y, z, bank, elevation, azimuth, u, w1, w2, w3, potential``)."""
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

    def summary(self) -> dict[str, Any]:
        """The fleet's metrics with the per-vehicle list under ``"vehicles"`` (JSON-able)."""
        return _jsonable({**self.metrics, "vehicles": list(self.vehicles)})

    def plot(self, out_dir: str | Path | None = None) -> dict:
        """The fleet's figures (see :mod:`dipolarnav.figures._fleet`), written as PNG to
        ``out_dir`` if given.

        Returns
        -------
        dict
            ``{"paths": Figure, "separation": Figure}``.
        """
        from ..figures._fleet import fleet_figures  # Matplotlib only when figures are wanted

        return _saved(fleet_figures(self), out_dir)

    def table(self) -> str:
        """The per-vehicle table, then the fleet's lines, as aligned text."""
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
                "sum_of_arrival_times", "deadlock", "jam_time", "steps", "wall_time"]
        return "\n".join([*lines, "", *key_lines(self.metrics, keys, _fmt)])

    def __repr__(self) -> str:
        return (f"FleetTrajectory(n={self.n}, outcome={self.metrics.get('outcome')!r}, "
                f"samples={len(self.t)}, final_time={float(self.t[-1]) if len(self.t) else 0.0})")


def _fmt(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, list | tuple):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return _text(value)


# -- building a trajectory from an engine's raw arrays -------------------------------------

#: What an engine hands over (:func:`build_trajectory`).
RAW_KEYS = (
    "t", "states", "commands", "potential", "active", "separation", "separation_pair",
    "status",          # (N,) Status
    "contact",         # list of str or None
    "arrival_time",    # (N,) first arrival, NaN if never
    "arrival_attitude",  # (N, 3) the attitude at it, NaN if never
    "end_time",        # (N,) when it left the world, NaN if it flew on
    "path_length", "min_clearance", "min_clearance_to",  # (N,), min_clearance_to -1: boundary
    "min_separation",  # (N,)
    "sum_rates_sq",    # (N, 4): w1^2, w2^2, w3^2, r^2 summed over the samples counted
    "rate_samples",    # (N,) how many
    "peak_speed",      # (N,)
    "min_gap", "min_gap_pair", "min_gap_time", "conflicts", "collisions", "deadlock", "jam_time",
    "steps", "refined_steps", "max_step_to_clearance",
    "jumps",           # vehicles whose contact was found where a stage point left free space
    "wall_time", "engine", "threads",
)


def _flown_k(fleet) -> float | list[float]:
    """The fleet's ``k``, or its vehicles' when ``k = "auto"`` gave them different ones."""
    if fleet.k_source == "given":
        return float(fleet.k)
    ks = [float(k) for k in fleet.resolved_ks]
    return ks[0] if len(set(ks)) == 1 else ks


#: A vehicle's ending in words, by status (:func:`_vehicle_message`; any other: a timeout).
_VEHICLE_MESSAGES = {
    Status.REACHED: "reached its goal at t = {arrival:.2f} s (position error at the end "
                    "{error:.3f})",
    Status.LEFT_GOAL: "reached its goal at t = {arrival:.2f} s and left it: {error:.3f} from "
                      "it at the end (t = {final_time:.2f} s)",
    Status.COLLIDED: "collided with {contact} at t = {end:.2f} s",
    Status.LEFT_WORKSPACE: "left the workspace (touched the boundary) at t = {end:.2f} s",
    Status.DIVERGED: "diverged (a non-finite state or command) at t = {end:.2f} s; it stood "
                     "still there, {error:.3f} from its goal, to the end",
    Status.STALLED: "stalled at t = {final_time:.2f} s, {error:.3f} from its goal",
    Status.STEP_LIMIT: "stopped at t = {end:.2f} s, {error:.3f} from its goal: the step it "
                       "needs is shorter than the integrator allows; it stood still there to "
                       "the end",
}


def _vehicle_message(status: Status, contact: str | None, arrival: float, end: float,
                     final_time: float, error: float) -> str:
    template = _VEHICLE_MESSAGES.get(status, "timed out at t = {final_time:.2f} s, "
                                             "{error:.3f} from its goal")
    return template.format(contact=contact, arrival=arrival, end=end, final_time=final_time,
                           error=error)


def _step_check(raw: dict[str, Any]) -> str:
    """The fleet's step check (``step_check``) from an engine's raw arrays: failed by a
    contact found where an RK4 stage point left free space (``jumps``: a step of the
    integrator, which the flow, along which ``V < 1`` does not rise, never takes; as one
    vehicle's Lyapunov check fails for a contact made by a jump), else by a step longer
    than the room it started from."""
    jumps = int(raw.get("jumps", 0))
    if jumps:
        who = "a vehicle" if jumps == 1 else f"{jumps} vehicles"
        return (f"FAILED: {who} touched something inside a step whose RK4 stage points left "
                f"free space: the integrator jumped there, the flow (V < 1, never rising) "
                f"cannot; the time step is too coarse for these speeds")
    ratio = raw["max_step_to_clearance"]
    if ratio <= 1.0:
        return "passed"
    return (f"FAILED: a step moved a vehicle {ratio:.3g} times the room it started from (its "
            f"clearance, half its gap to the nearest vehicle), so its path between two states "
            f"may cross an obstacle or another vehicle; the time step is too coarse for these "
            f"speeds")


def build_trajectory(fleet: Scenario, raw: dict[str, Any]) -> FleetTrajectory:
    """A :class:`FleetTrajectory` from an engine's raw arrays (:data:`RAW_KEYS`).

    An engine reports ``REACHED`` for a vehicle that arrived once; here it becomes
    ``LEFT_GOAL`` if the vehicle is not within ``position_tolerance`` of its goal at the end
    of the run (both engines alike)."""
    from ..model._angles import wrap_angle
    from ..model.kinematics import heading

    n = fleet.n
    final = raw["states"][-1]
    final_time = float(raw["t"][-1])
    goals = np.array([v.goal.position for v in fleet.vehicles], dtype=float)
    goal_attitude = np.array([v.goal.attitude for v in fleet.vehicles], dtype=float)
    goal_heading = heading(goal_attitude)
    errors = np.linalg.norm(final[:, :3] - goals, axis=1)
    status = tuple(Status.LEFT_GOAL if s is Status.REACHED and errors[i] > fleet.position_tolerance
                   else s for i, s in enumerate(raw["status"]))

    def heading_error(attitude: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore"):
            cos = np.clip(np.einsum("ij,ij->i", heading(attitude), goal_heading), -1, 1)
        return np.arccos(cos)

    heading_errors = heading_error(final[:, 3:])
    arrived_attitude = np.asarray(raw.get("arrival_attitude", np.full((n, 3), np.nan)),
                                  dtype=float)
    arrival_heading = heading_error(arrived_attitude)
    samples = np.maximum(raw["rate_samples"], 1)
    rms = np.sqrt(raw["sum_rates_sq"] / samples[:, None])
    vehicles = []
    for i in range(n):
        arrival, end = float(raw["arrival_time"][i]), float(raw["end_time"][i])
        to = int(raw["min_clearance_to"][i])
        vehicles.append({
            "status": status[i].value,
            "message": _vehicle_message(status[i], raw["contact"][i], arrival, end, final_time,
                                        float(errors[i])),
            "contact": raw["contact"][i],
            "time_to_goal": None if math.isnan(arrival) else arrival,
            "end_time": None if math.isnan(end) else end,
            "path_length": float(raw["path_length"][i]),
            "final_position_error": float(errors[i]),
            "final_heading_error": float(heading_errors[i]),
            "final_bank_error": float(wrap_angle(goal_attitude[i, 0] - final[i, 3])),
            "arrival_heading_error": (None if math.isnan(arrival_heading[i])
                                      else float(arrival_heading[i])),
            "arrival_bank_error": (None if math.isnan(arrived_attitude[i, 0]) else float(
                wrap_angle(goal_attitude[i, 0] - arrived_attitude[i, 0]))),
            "min_clearance": float(raw["min_clearance"][i]),
            "min_clearance_to": "boundary" if to < 0 else f"obstacle {to}",
            "min_separation": float(raw["min_separation"][i]),
            "rms_w1": float(rms[i, 0]),
            "rms_w2": float(rms[i, 1]),
            "rms_w3": float(rms[i, 2]),
            "rms_yaw_rate": float(rms[i, 3]),
            "peak_speed": float(raw["peak_speed"][i]),
        })
    counts = {s: sum(1 for x in status if x is s) for s in Status}
    all_reached = counts[Status.REACHED] == n
    collisions = [[int(i), int(j), float(t)] for i, j, t in raw["collisions"]]
    touched = counts[Status.COLLIDED] + counts[Status.LEFT_WORKSPACE]
    if counts[Status.DIVERGED]:
        outcome = FleetOutcome.DIVERGED
    elif touched:
        outcome = FleetOutcome.COLLISION
    elif raw["deadlock"]:
        outcome = FleetOutcome.DEADLOCK
    elif counts[Status.STEP_LIMIT]:
        outcome = FleetOutcome.STEP_LIMIT
    elif all_reached:
        outcome = FleetOutcome.ALL_REACHED
    elif counts[Status.LEFT_GOAL] and not (counts[Status.TIMEOUT] or counts[Status.STALLED]):
        outcome = FleetOutcome.LEFT_GOAL
    else:
        outcome = FleetOutcome.TIMEOUT
    arrival = np.asarray(raw["arrival_time"], dtype=float)
    makespan = float(np.max(arrival)) if all_reached else None
    pair = raw["min_gap_pair"]
    min_gap = float(raw["min_gap"])
    gap_text = (f"closest approach {min_gap:.3g} between vehicles {pair[0]} and {pair[1]} at "
                f"t = {float(raw['min_gap_time']):.2f} s" if pair is not None
                else f"no two vehicles came within the sensing radius {fleet.sensing_radius:g}")
    if outcome is FleetOutcome.ALL_REACHED:
        message = (f"all {n} vehicles reached their goals; the last at t = {makespan:.2f} s; "
                   f"{gap_text}")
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
    metrics = {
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
        "min_separation_time": None if pair is None else float(raw["min_gap_time"]),
        "conflicts": int(raw["conflicts"]),
        "n_collisions": len(collisions),
        "collisions": collisions,
        "makespan": makespan,
        "sum_of_arrival_times": float(np.sum(arrival)) if all_reached else None,
        "deadlock": bool(raw["deadlock"]),
        "jam_time": None if math.isnan(raw["jam_time"]) else float(raw["jam_time"]),
        "coordination": fleet.coordination,
        "field": fleet.field_kind,
        "k": _flown_k(fleet),
        "k_source": fleet.k_source,
        "k_certificate": fleet.k_summary(),
        "law": fleet.law,
        "sensing_radius": fleet.sensing_radius,
        "cooperation_threshold": fleet.cooperation_threshold,
        "refined_steps": int(raw["refined_steps"]),
        "max_step_to_clearance": float(raw["max_step_to_clearance"]),
        "step_check": _step_check(raw),
        "steps": int(raw["steps"]),
        "time_step": fleet.time_step,
        "engine": raw["engine"],
        "threads": int(raw["threads"]),
        "wall_time": float(raw["wall_time"]),
    }
    return FleetTrajectory(
        t=raw["t"], states=raw["states"], commands=raw["commands"], potential=raw["potential"],
        active=raw["active"], separation=raw["separation"],
        separation_pair=raw["separation_pair"], status=status, vehicles=tuple(vehicles),
        metrics=metrics, scenario=fleet,
    )


# -- a run read back from its folder --------------------------------------------------------

def fleet_separations(fleet: Scenario, positions: np.ndarray,
                      active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The closest pair's gap at each sample, as :attr:`FleetTrajectory.separation` holds it.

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


def _from_folder(columns: dict[str, np.ndarray], summary: dict[str, Any],
                 fleet: Scenario) -> FleetTrajectory:
    """A fleet's :class:`FleetTrajectory` from its run folder's columns and checked summary
    (:func:`dipolarnav.results._run_folder.read_run`): the times, states, commands, potentials and
    active flags exactly as recorded, the closest pair's gap at each sample recomputed from
    them (:func:`fleet_separations`), statuses, per-vehicle rows and metrics as written."""
    states = np.stack([columns[name] for name in FLEET_TRAJECTORY_COLUMNS[3:9]], axis=-1)
    active = columns["active"]
    separation, separation_pair = fleet_separations(fleet, states[..., :3], active)
    vehicles = tuple(summary["vehicles"])
    return FleetTrajectory(
        t=columns["t"][:, 0].copy(),
        states=states,
        commands=np.stack([columns[name] for name in FLEET_TRAJECTORY_COLUMNS[9:13]], axis=-1),
        potential=columns["potential"].copy(),
        active=active,
        separation=separation,
        separation_pair=separation_pair,
        status=tuple(Status(v["status"]) for v in vehicles),
        vehicles=vehicles,
        metrics={k: v for k, v in summary.items() if k != "vehicles"},
        scenario=fleet,
    )


#: A fleet's run folder: one row per sample and vehicle, per-vehicle rows in ``summary.json``
#: whose ``min_separation`` (and the fleet's) is null for inf (no vehicle came within d_s).
RUN_LAYOUT = RunLayout(columns=FLEET_TRAJECTORY_COLUMNS, ending=("outcome", FleetOutcome),
                       build=_from_folder, integers=("vehicle",), flags=("active",),
                       vehicle_status=Status, infinite_if_null=("min_separation",))
