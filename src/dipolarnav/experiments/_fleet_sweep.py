"""Fleet sweeps: one row per simulated fleet, and the summary of a fleet sweep's rows.

A sweep whose base scenario is a fleet file (docs/sweeps.md, "Fleet sweeps") runs each of its
runs as one fleet on the compiled kernel, on one thread (the sweep runs fleets in parallel,
across threads or Dask workers, as it runs single vehicles). :func:`fleet_chunk_table` makes a
chunk's rows (:data:`FLEET_COLUMNS`, after the ids and parameters every sweep's rows start
with: :func:`dipolarnav.experiments._sweep.chunk_table`); :func:`summarize_fleets` turns a
fleet sweep's rows into a :class:`FleetSweepSummary`: collision, deadlock and all-reached
rates with 95% Wilson intervals, the minimum separation and the makespan as quantiles, side by side for each
``coordination`` (the baseline ``"none"`` beside ``"decentralized"``), the same per value of
every swept parameter, the runs paired on the same fleets, and every failed run with the
command that reproduces it.
"""

from __future__ import annotations

import json
import math
import shlex
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ._sweep_summary import (
    JSON_FAILURES,
    TEXT_FAILURES,
    _aligned,
    _by_parameter,
    _checked,
    _columns,
    _distribution,
    _failed_run,
    _failures_data,
    _opt,
    _proportion,
    _rate_ci,
    _Summary,
)

__all__ = ["FLEET_COLUMNS", "FleetSweepSummary", "fleet_columns", "fleet_row",
           "summarize_fleets"]

#: The columns of a fleet sweep's row after the run's ids and parameters, and their Arrow
#: types (``"string"``, ``"int"``, ``"float"``, ``"bool"``); null where a value is undefined.
FLEET_COLUMNS: dict[str, str] = {
    "n_obstacles": "int",
    "n": "int",
    "outcome": "string",
    "success": "bool",
    "trusted": "bool",
    "message": "string",
    "reached": "int",
    "left_goal": "int",
    "collided": "int",
    "left_workspace": "int",
    "stalled": "int",
    "timeout": "int",
    "diverged": "int",
    "step_limit": "int",
    "vehicles_touched": "int",
    "all_reached": "bool",
    "min_separation": "float",
    "min_separation_pair": "string",
    "min_separation_time": "float",
    "min_clearance": "float",
    "arrival_heading_error_median": "float",
    "final_heading_error_median": "float",
    "arrival_bank_error_median": "float",
    "final_bank_error_median": "float",
    "conflicts": "int",
    "n_collisions": "int",
    "collisions": "string",
    "makespan": "float",
    "sum_of_arrival_times": "float",
    "deadlock": "bool",
    "jam_time": "float",
    "coordination": "string",
    "field": "string",
    "k": "float",
    "k_source": "string",
    "k_certificate": "string",
    "law": "string",
    "sensing_radius": "float",
    "refined_steps": "int",
    "max_step_to_clearance": "float",
    "step_check": "string",
    "steps": "int",
    "time_step": "float",
    "engine": "string",
    "threads": "int",
    "wall_time": "float",
    "command": "string",
}


def _pair_text(pair) -> str | None:
    return None if pair is None else f"[{int(pair[0])}, {int(pair[1])}]"


def fleet_row(traj, command: str) -> dict[str, Any]:
    """The values of :data:`FLEET_COLUMNS` for one simulated fleet.

    Parameters
    ----------
    traj : Trajectory
        A fleet's run (its ``scenario`` is the fleet that ran).
    command : str
        The command that reproduces it.

    Returns
    -------
    dict
        ``min_separation`` is null when no two vehicles came within the sensing radius
        (the trajectory's infinity), ``collisions`` the TOML text of ``[[i, j, t], ...]``;
        ``k`` the field exponent every vehicle flew (null when ``field.k = "auto"``
        certified different ones: ``k_certificate`` says which), ``k_source`` and
        ``k_certificate`` the fleet's (:attr:`~dipolarnav.Trajectory.fleet_metrics`);
        the heading and bank errors are the medians over the vehicles (of the bank's
        magnitude; at arrival, over the vehicles that arrived; null if none did).
    """
    m = traj.metrics
    separation = m["min_separation"]
    clearances = [v["min_clearance"] for v in traj.vehicles]
    row = {
        "n_obstacles": len(traj.scenario.world.obstacles),
        "n": m["n"], "outcome": m["outcome"], "success": bool(traj.success),
        "trusted": bool(traj.trusted), "message": m["message"],
        **{k: m[k] for k in ("reached", "left_goal", "collided", "left_workspace", "stalled",
                             "timeout", "diverged", "step_limit")},
        "vehicles_touched": m["collided"] + m["left_workspace"],
        "all_reached": bool(m["all_reached"]),
        "min_separation": separation if math.isfinite(separation) else None,
        "min_separation_pair": _pair_text(m["min_separation_pair"]),
        "min_separation_time": m["min_separation_time"],
        "min_clearance": float(min(clearances)) if clearances else None,
        **{f"{key}_median": _median(traj.vehicles, key) for key in (
            "arrival_heading_error", "final_heading_error", "arrival_bank_error",
            "final_bank_error")},
        "conflicts": m["conflicts"], "n_collisions": m["n_collisions"],
        "collisions": "[" + ", ".join(f"[{i}, {j}, {t!r}]" for i, j, t in m["collisions"]) + "]",
        **{k: m[k] for k in ("makespan", "sum_of_arrival_times", "deadlock", "jam_time",
                             "coordination", "field")},
        # One number a row, for grouping and filtering: a list (vehicles flying different
        # certified k) has none; its certificate line says what they flew.
        "k": float(m["k"]) if isinstance(m["k"], float | int) else None,
        "k_source": m["k_source"], "k_certificate": m["k_certificate"],
        **{k: m[k] for k in ("law", "sensing_radius", "refined_steps",
                             "max_step_to_clearance", "step_check", "steps", "time_step",
                             "engine", "threads", "wall_time")},
        "command": command,
    }
    row["deadlock"] = bool(row["deadlock"])
    return row


def _median(vehicles, key: str) -> float | None:
    """The median over the vehicles of ``|v[key]|`` (those where it is not null)."""
    values = [abs(v[key]) for v in vehicles if v.get(key) is not None]
    return float(np.median(values)) if values else None


def fleet_columns(design, infos, columns: dict[str, Any], *, warn=None) -> None:
    """Simulate the fleets of the runs ``infos`` of a fleet sweep and add their
    :data:`FLEET_COLUMNS` to ``columns`` (the rows' ids and parameters, which
    :func:`dipolarnav.experiments._sweep.chunk_table` makes alike for both kinds of sweep).

    Each run is one fleet on the compiled kernel with one thread, recorded sparsely (the
    metrics are measured at every step whatever the recording): deterministic given the
    runs, but for ``wall_time``.

    Parameters
    ----------
    design : SweepDesign
        A fleet sweep (``design.is_fleet``).
    infos : list of RunInfo
        The runs (of one chunk).
    columns : dict
        Column name -> pyarrow array; a swept key of a metric's name (``coordination``)
        stays, the metric is it.
    warn : callable, optional
        Called with the chunk's fleets before they fly (the sweep's warning about a given
        ``k`` that is not certified, :func:`dipolarnav.experiments._sweep._warn_uncertified`).
    """
    import pyarrow as pa

    from ..engines._fleet_simulate import simulate_fleet

    fleets = [design.scenario_for(info) for info in infos]
    if warn is not None:
        warn(fleets)
    rows = []
    for info, fleet in zip(infos, fleets, strict=True):
        traj = simulate_fleet(fleet, record_every=max(1, fleet.n_steps), threads=1,
                              progress=False)
        rows.append(fleet_row(traj, design.reproduce_command(info, one_vehicle=fleet.n == 1)))
    types = {"string": pa.string(), "int": pa.int64(), "float": pa.float64(), "bool": pa.bool_()}
    for name, kind in FLEET_COLUMNS.items():
        if name not in columns:
            columns[name] = pa.array([r[name] for r in rows], types[kind])


# -- the summary ------------------------------------------------------------------------------
_REQUIRED = ("run", "point", "replicate", "seed", "n", "outcome", "success", "trusted",
             "vehicles_touched", "n_collisions", "all_reached", "deadlock", "min_separation",
             "makespan", "coordination", "command")


@dataclass
class FleetSweepSummary(_Summary):
    """What a fleet sweep found, computed by :func:`summarize_fleets`.

    Attributes
    ----------
    data : dict
        JSON-able: ``runs``, ``by_coordination`` (each coordination's rates and
        distributions), ``by_parameter`` (the same per value of each parameter, per
        coordination), ``pairs`` (runs on the same fleet with each coordination), ``failures``.
    failures : list of dict
        Every run that did not succeed (not every vehicle arrived, or a step check failed),
        in run order, with its reproducing ``command``.
    parameters : list of str
    directory : str or None
    """

    def headline(self) -> str:
        """One line per coordination: runs, collision, deadlock and all-reached rates."""
        lines = []
        for name, g in self.data["by_coordination"].items():
            lines.append(f"{name}: {g['runs']} fleets ({g['vehicles']} vehicles): collision "
                         f"{_rate_ci(g['collision'], True)}, deadlock "
                         f"{_rate_ci(g['deadlock'], True)}, all reached "
                         f"{_rate_ci(g['all_reached'], True)} (95% Wilson CI)")
        return "\n".join(lines)

    def text(self) -> str:
        """The report for a terminal: the coordinations side by side, the parameters, the
        pairs, the failures."""
        d = self.data
        out = [f"fleet sweep {self.directory}" if self.directory else "fleet sweep summary",
               f"{d['runs']} runs", self.headline(), ""]
        groups = d["by_coordination"]
        names = list(groups)
        rows = [["", *names]]
        for label, key in (("fleets", "runs"), ("vehicles", "vehicles")):
            rows.append([label, *(str(groups[c][key]) for c in names)])
        for label, key in (("collision (fleets with a contact)", "collision"),
                           ("vehicle-vehicle collision (fleets)", "vehicle_collision"),
                           ("collided (per vehicle)", "vehicle_collided"),
                           ("deadlock (jammed at the end)", "deadlock"),
                           ("jammed at some time", "jammed"),
                           ("left goal (fleets with a vehicle off its goal at the end)",
                            "left_goal"),
                           ("left goal (per vehicle)", "vehicle_left_goal"),
                           ("all reached (every vehicle at its goal at the end)",
                            "all_reached"),
                           ("success (all reached, trusted)", "success"),
                           ("untrusted (step check failed)", "untrusted")):
            rows.append([label, *(_rate_ci(groups[c][key], True) for c in names)])
        for label, key in (("min separation", "min_separation"), ("makespan [s]", "makespan")):
            for q in ("min", "q05", "median", "q95", "max"):
                rows.append([f"{label} {q}", *(_opt(groups[c][key][q]) for c in names)])
        rows.append(["min separation: no pair within d_s",
                     *(str(groups[c]["no_pair_within_sensing"]) for c in names)])
        rows.append(["conflicts (median pairs within d_s)",
                     *(_opt(groups[c]["conflicts_median"]) for c in names)])
        rows.append(["outcomes", *(", ".join(f"{k} {v}" for k, v in groups[c]["outcomes"].items()
                                             if v) for c in names)])
        out += _aligned(rows)
        for name, entry in d["by_parameter"].items():
            out += ["", f"by {name}" + (" (quantile bins)" if entry["binned"] else "")]
            table = [[name, "coordination", "fleets", "collision", "deadlock", "all reached",
                      "min sep q05", "min sep median", "makespan median"]]
            for value in entry["values"]:
                for c, g in value["by_coordination"].items():
                    table.append([value["label"], c, str(g["runs"]),
                                  _rate_ci(g["collision"], True), _rate_ci(g["deadlock"], True),
                                  _rate_ci(g["all_reached"], True),
                                  _opt(g["min_separation"]["q05"]),
                                  _opt(g["min_separation"]["median"]),
                                  _opt(g["makespan"]["median"])])
            out += _aligned(table)
        pairs = d["pairs"]
        if pairs is not None and pairs["n"]:
            a, b = pairs["coordinations"]
            out += ["", f"paired on the same fleets ({pairs['n']} fleets run with both {a} "
                        f"and {b}): collision in both {pairs['collision_both']}, only {a} "
                        f"{pairs['collision_only'][a]}, only {b} {pairs['collision_only'][b]}, "
                        f"neither {pairs['collision_neither']}; deadlock only {a} "
                        f"{pairs['deadlock_only'][a]}, only {b} {pairs['deadlock_only'][b]}"]
        # The worst first: contacts, then what the integrator could not do, then the rest.
        order = {"collision": 0, "diverged": 1, "step_limit": 1}
        fails = sorted(self.failures, key=lambda f: (f["trusted"], order.get(f["outcome"], 2)))
        if fails:
            out += ["", f"failed runs: {len(fails)} (not every vehicle arrived, or not trusted; "
                        f"all in failures.csv), {min(len(fails), TEXT_FAILURES)} of them, "
                        f"untrusted and collisions first:"]
            for f in fails[:TEXT_FAILURES]:
                out.append(f"  run {f['run']} ({f['coordination']}, n {f['n']}): "
                           f"{f['outcome']}: {f['message']}")
                out.append(f"    {f['command']}")
        return "\n".join(out)

    def _failure_fields(self) -> list[str]:
        swept = "coordination" in self.parameters  # then its column is the parameter's
        return [*([] if swept else ["coordination"]), "n", "n_obstacles", "outcome", "trusted",
                "message", "command"]


def _group(cols: dict[str, list], rows: np.ndarray) -> dict[str, Any]:
    """The rates and distributions of the runs ``rows``."""
    def count(name, test=bool) -> int:
        return int(sum(1 for i in rows if test(cols[name][i])))

    n = int(rows.size)
    vehicles = int(sum(cols["n"][i] for i in rows))
    touched = int(sum(cols["vehicles_touched"][i] for i in rows))
    outcomes: dict[str, int] = {}
    for i in rows:
        outcomes[cols["outcome"][i]] = outcomes.get(cols["outcome"][i], 0) + 1
    separations = [cols["min_separation"][i] for i in rows]
    conflicts = [cols["conflicts"][i] for i in rows if cols["conflicts"][i] is not None]
    left = int(sum(cols["left_goal"][i] or 0 for i in rows)) if "left_goal" in cols else 0
    return {
        "runs": n, "vehicles": vehicles,
        "left_goal": _proportion(count("left_goal", lambda v: bool(v)), n)
        if "left_goal" in cols else _proportion(0, n),
        "vehicle_left_goal": _proportion(left, vehicles),
        "collision": _proportion(count("vehicles_touched", lambda v: v > 0), n),
        "vehicle_collision": _proportion(count("n_collisions", lambda v: v > 0), n),
        "vehicle_collided": _proportion(touched, vehicles),
        "deadlock": _proportion(count("deadlock"), n),
        "jammed": _proportion(count("jam_time", lambda v: v is not None), n),
        "all_reached": _proportion(count("all_reached"), n),
        "success": _proportion(count("success"), n),
        "untrusted": _proportion(count("trusted", lambda v: not v), n),
        "outcomes": dict(sorted(outcomes.items())),
        "min_separation": _distribution(separations),
        "no_pair_within_sensing": int(sum(1 for v in separations if v is None)),
        "makespan": _distribution([cols["makespan"][i] for i in rows
                                   if cols["all_reached"][i]]),
        "conflicts_median": float(np.median(conflicts)) if conflicts else None,
    }


def summarize_fleets(table, parameters: Sequence[str], *, directory: str | Path | None = None
                     ) -> FleetSweepSummary:
    """Summarize a fleet sweep's results table.

    Parameters
    ----------
    table : pyarrow.Table
        One row per fleet (:func:`fleet_chunk_table`'s columns, as
        :func:`~dipolarnav.load_results` returns them).
    parameters : sequence of str
        The swept key paths (columns of ``table``), in the order to report them.
    directory : str or Path, optional
        The sweep folder: the reproducing commands run its ``base.toml``.

    Returns
    -------
    FleetSweepSummary
        Rates are fractions of fleets (``collision``: a vehicle touched another vehicle, an
        obstacle or the boundary; ``vehicle_collided``: of vehicles, which are not
        independent trials within a fleet, so read its interval as optimistic), each with
        its 95% Wilson interval.

    Raises
    ------
    DipolarNavError
        If the table lacks a column of a fleet sweep or a parameter's column.
    """
    parameters = _checked(table, parameters)
    cols = _columns(table, parameters, _REQUIRED, ("conflicts", "message", "n_obstacles",
                                                   "jam_time"), "not a fleet sweep's results?")
    n = table.num_rows
    coordination = cols["coordination"]
    names = sorted(set(coordination), key=lambda c: (c != "decentralized", c))
    idx = np.arange(n)

    def by_coordination(rows: np.ndarray) -> dict[str, Any]:
        return {c: _group(cols, rows[[coordination[i] == c for i in rows]])
                for c in names if any(coordination[i] == c for i in rows)}

    data: dict[str, Any] = {"format": 1, "kind": "fleet",
                            "directory": None if directory is None else str(directory),
                            "runs": n, "by_coordination": by_coordination(idx)}
    others = [p for p in parameters if p != "coordination"]
    data["by_parameter"] = _by_parameter(cols, others, lambda rows: {
        "n": int(rows.size), "by_coordination": by_coordination(rows)})
    data["pairs"] = _pairs(cols, others, names)

    base = "base.toml" if directory is None else str(Path(directory) / "base.toml")
    failures = []
    for i in np.flatnonzero([not s for s in cols["success"]]):
        command = cols["command"][i]
        if command:  # "dipolarnav run base.toml --set ...": the folder's base.toml
            words = shlex.split(command)
            words[2] = base
            command = shlex.join(words)
        failures.append({
            **_failed_run(cols, i, parameters), "coordination": coordination[i], "n": int(cols["n"][i]),
            "n_obstacles": cols["n_obstacles"][i], "outcome": cols["outcome"][i],
            "trusted": bool(cols["trusted"][i]), "message": cols["message"][i] or "",
            "command": command})
    data["failures"] = _failures_data(failures)
    return FleetSweepSummary(data=data, failures=failures, parameters=parameters,
                             directory=None if directory is None else str(directory))


def _pairs(cols: dict[str, list], others: list[str], names: list[str]) -> dict[str, Any] | None:
    """Runs of the same fleet (same replicate, same values of every other parameter) with
    each of two coordinations: how often each collided or deadlocked where the other did not."""
    if len(names) != 2:
        return None
    a, b = names
    fleets: dict[tuple, dict[str, int]] = {}
    for i, c in enumerate(cols["coordination"]):
        key = (cols["replicate"][i], *(json.dumps(cols[p][i]) for p in others))
        fleets.setdefault(key, {})[c] = i
    both = [(f[a], f[b]) for f in fleets.values() if a in f and b in f]

    def hit(name, i) -> bool:
        v = cols[name][i]
        return bool(v > 0) if name == "vehicles_touched" else bool(v)

    out: dict[str, Any] = {"coordinations": [a, b], "n": len(both),
                           "runs": [[int(cols["run"][i]), int(cols["run"][j])] for i, j in both]}
    for what, name in (("collision", "vehicles_touched"), ("deadlock", "deadlock")):
        flags = [(hit(name, i), hit(name, j)) for i, j in both]
        out[f"{what}_both"] = sum(1 for x, y in flags if x and y)
        out[f"{what}_neither"] = sum(1 for x, y in flags if not x and not y)
        out[f"{what}_only"] = {a: sum(1 for x, y in flags if x and not y),
                               b: sum(1 for x, y in flags if y and not x)}
    out["runs"] = out["runs"][:JSON_FAILURES]
    return out
