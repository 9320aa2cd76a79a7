"""A fleet engine's run as a :class:`~dipolarnav.Trajectory`: the vehicles' statuses, their
metrics and the fleet's, from the engine's raw arrays (:func:`build_trajectory`), and the
fleet's run folder (:data:`RUN_LAYOUT`)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..scenarios._scenario import Scenario
from ._run_folder import FLEET_TRAJECTORY_COLUMNS, RunLayout
from ._trajectory import FleetOutcome, Status, Trajectory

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
                       vehicle_status=Status, infinite_if_null=("min_separation",))
