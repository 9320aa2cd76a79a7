"""A fleet engine's run as a :class:`~dipolarnav.Trajectory`: the vehicles' statuses, their
metrics and the fleet's, from the engine's raw arrays (:func:`build_trajectory`; the fleet's
table by :func:`~dipolarnav.results._trajectory.fleet_table`, which builds every run's), and
the fleet's run folder (:data:`RUN_LAYOUT`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..scenarios._scenario import Scenario
from ._run_folder import FLEET_TRAJECTORY_COLUMNS, RunLayout
from ._trajectory import FleetOutcome, Status, Trajectory, fleet_table

__all__ = ["RAW_KEYS", "RUN_LAYOUT", "build_trajectory"]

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


def build_trajectory(fleet: Scenario, raw: dict[str, Any]) -> Trajectory:
    """A fleet engine's :class:`~dipolarnav.Trajectory` from its raw arrays (:data:`RAW_KEYS`).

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
    metrics = fleet_table(
        fleet, status, vehicles, final_time=final_time, min_gap=raw["min_gap"],
        min_gap_pair=raw["min_gap_pair"], min_gap_time=raw["min_gap_time"],
        conflicts=raw["conflicts"], collisions=raw["collisions"], deadlock=raw["deadlock"],
        jam_time=raw["jam_time"], refined_steps=raw["refined_steps"],
        max_step_to_clearance=raw["max_step_to_clearance"], jumps=raw.get("jumps", 0),
        steps=raw["steps"], engine=raw["engine"], threads=raw["threads"],
        wall_time=raw["wall_time"])
    return Trajectory(
        t=raw["t"], states=raw["states"], commands=raw["commands"], potential=raw["potential"],
        active=raw["active"], separation=raw["separation"],
        separation_pair=raw["separation_pair"], status=status, vehicles=tuple(vehicles),
        metrics=metrics, scenario=fleet,
    )


# -- a run read back from its folder --------------------------------------------------------

def _from_folder(columns: dict[str, np.ndarray], summary: dict[str, Any],
                 fleet: Scenario) -> Trajectory:
    """A fleet's :class:`~dipolarnav.Trajectory` from its run folder's columns and checked
    summary (:func:`dipolarnav.results._run_folder.read_run`): the times, states, commands,
    potentials and active flags exactly as recorded, statuses, per-vehicle rows and metrics
    as written; the closest pair's gap at each sample is computed from them when first read
    (:func:`~dipolarnav.results._trajectory.fleet_separations`)."""
    states = np.stack([columns[name] for name in FLEET_TRAJECTORY_COLUMNS[3:9]], axis=-1)
    vehicles = tuple(summary["vehicles"])
    return Trajectory(
        t=columns["t"][:, 0].copy(),
        states=states,
        commands=np.stack([columns[name] for name in FLEET_TRAJECTORY_COLUMNS[9:13]], axis=-1),
        potential=columns["potential"].copy(),
        active=columns["active"],
        status=tuple(Status(v["status"]) for v in vehicles),
        vehicles=vehicles,
        metrics={k: v for k, v in summary.items() if k != "vehicles"},
        scenario=fleet,
    )


#: A fleet's run folder: one row per sample and vehicle, per-vehicle rows in ``summary.json``
#: whose ``min_separation`` (and the fleet's) is null for inf (no vehicle came within d_s).
RUN_LAYOUT = RunLayout(columns=FLEET_TRAJECTORY_COLUMNS, ending=("outcome", FleetOutcome),
                       build=_from_folder, integers=("vehicle",), flags=("active",),
                       vehicle_status=Status, infinite_if_null={"min_separation": math.inf})
