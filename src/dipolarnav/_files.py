"""Scenario files and run folders of one vehicle or of a fleet: the entry points that tell
the two apart.

:func:`load_scenario`, :func:`scenario_to_toml`, :func:`json_schema` and :func:`load_run`
take either kind and hand it to its format: :mod:`dipolarnav.scenarios._file` for one
vehicle, :mod:`dipolarnav.scenarios._fleet_file` for a fleet; one reader of run folders,
:mod:`dipolarnav.results._run_folder`, with the layout of the result's kind. This module sits above
both, so that neither imports the other's (the single-vehicle formats know nothing of
fleets; the fleet's build on the single vehicle's).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .results._fleet_run import RUN_LAYOUT as FLEET_RUN_LAYOUT
from .results._run_folder import check_run_folder, read_run
from .results._trajectory import RUN_LAYOUT, Trajectory
from .scenarios._file import (
    SCHEMA_DIALECT,
    _is_fleet_data,
    data_to_toml,
    parse_scenario,
    read_scenario_data,
    scenario_schema,
    scenario_to_data,
)
from .scenarios._fleet_file import fleet_schema, fleet_to_toml, parse_fleet
from .scenarios._scenario import Scenario

__all__ = ["json_schema", "json_schema_text", "load_run", "load_scenario", "scenario_to_toml"]


def load_scenario(path: str | Path) -> Scenario:
    """Read a TOML scenario file: one vehicle, or a fleet.

    The format (every table and key, its unit and default) is documented in
    docs/scenario-files.md and defined in :data:`dipolarnav.scenarios._file.FORMAT`;
    ``examples/paper.toml`` is the paper's scenario. A file with ``[[vehicles]]`` tables or
    a ``[fleet]`` generator is a fleet file (docs/fleet.md,
    :data:`dipolarnav.fleet.FLEET_FORMAT`; ``examples/fleet_antipodal.toml``) and gives a
    :class:`~dipolarnav.Scenario`.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    Scenario
        One vehicle's (written the short way), or a fleet's (its vehicles listed or
        generated).

    Raises
    ------
    ScenarioError
        If the file cannot be read, is not valid TOML, or describes an invalid scenario
        (one line per problem, each naming the key path).

    Examples
    --------
    >>> import dipolarnav as dn
    >>> dn.load_scenario("examples/paper.toml").name
    'paper'
    >>> swap = dn.load_scenario("examples/fleet_antipodal.toml")
    >>> type(swap).__name__, swap.n
    ('Scenario', 8)
    """
    if not isinstance(path, str | Path):
        raise TypeError(f"load_scenario() takes the path of a TOML file, got "
                        f"{type(path).__name__}; for the built-in scenario use "
                        f"dn.scenarios.paper()")
    data = read_scenario_data(path)
    if _is_fleet_data(data):
        return parse_fleet(data, source=str(path))
    return parse_scenario(data, source=str(path))


def scenario_to_toml(scenario: Scenario) -> str:
    """The scenario as a TOML document that :func:`load_scenario` reads back exactly: one
    vehicle the short way (``[start]``, ``[goal]``, ``[vehicle]``; a fleet's settings such as
    ``sensing_radius`` at the top, only where they are not their defaults), a fleet with
    every vehicle listed (:func:`dipolarnav.fleet.fleet_to_toml`)."""
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario_to_toml() takes a Scenario, got "
                        f"{type(scenario).__name__}")
    if scenario.n > 1:
        return fleet_to_toml(scenario)
    return data_to_toml(scenario_to_data(scenario))


def json_schema() -> dict[str, Any]:
    """A JSON Schema (draft 2020-12) of the scenario format, generated from
    :data:`dipolarnav.scenarios._file.FORMAT` and, for fleet files, from
    :data:`dipolarnav.fleet.FLEET_FORMAT` (a document is one of the two: ``$defs/scenario``
    or ``$defs/fleet``).

    It checks structure and types: no unknown keys, required keys, arrays of 3 numbers,
    positive or non-negative numbers, the field kinds, attitude angles within 4 pi radians,
    and not both ``attitude`` and ``attitude_deg``. Rules that relate several values
    (obstacles disjoint and inside the workspace, start and goal in free space, the time step
    within the duration) and finiteness (JSON has no NaN) are beyond JSON Schema;
    :func:`load_scenario` checks everything. ``docs/scenario.schema.json`` is this,
    written by ``dipolarnav schema --out docs/scenario.schema.json``.

    Returns
    -------
    dict
        The schema, ready for ``json.dumps``.
    """
    schema: dict[str, Any] = {
        "$schema": SCHEMA_DIALECT,
        "title": "dipolarnav scenario file",
        "description": (
            "A dipolarnav scenario (TOML, read as JSON-like data): workspace, obstacles, "
            "vehicle, start and goal poses, field, controller gains and simulation settings; "
            "or a fleet: the same world, field, controller and simulation tables, the fleet's "
            "sensing_radius, Y, X and coordination, and [[vehicles]] tables (start, goal, "
            "radius, own gains) or a [fleet] generator (antipodal, crossing, random). "
            "Lengths are in any one unit; angles in radians (attitude) or degrees (keys ending "
            "in _deg). This schema covers structure and types only: the rules that relate "
            "several values (obstacles disjoint and inside the workspace with room for the "
            "vehicle, start and goal in free space, time_step within duration; for a fleet "
            "also vehicles overlapping at the start, goals closer than the sum of the radii, a "
            "sensing radius not larger than two vehicles) and finite "
            "numbers are beyond JSON Schema; 'dipolarnav validate FILE' checks them all. "
            "Generated from dipolarnav's FORMAT by 'dipolarnav schema'."),
    }
    single, fleet = scenario_schema(), fleet_schema()
    single["title"], fleet["title"] = "one vehicle", "a fleet"
    schema["oneOf"] = [{"$ref": "#/$defs/scenario"}, {"$ref": "#/$defs/fleet"}]
    schema["$defs"] = {"scenario": single, "fleet": fleet}
    return schema


def json_schema_text() -> str:
    """:func:`json_schema` as the text of ``docs/scenario.schema.json`` (indented JSON)."""
    return json.dumps(json_schema(), indent=2, ensure_ascii=False) + "\n"


def load_run(directory: str | Path) -> Trajectory:
    """The :class:`Trajectory` of a finished run, rebuilt from the folder ``run`` wrote: one
    vehicle's run, or a fleet's (:attr:`Trajectory.is_fleet`).

    Parameters
    ----------
    directory : str or Path
        A folder holding ``trajectory.csv``, ``summary.json`` and ``scenario.toml``.

    Returns
    -------
    Trajectory
        One vehicle's: the recorded samples (as many as the run recorded), the status and
        metrics of ``summary.json`` (non-finite numbers there are ``None``) and the scenario
        of ``scenario.toml``. A fleet's, when ``scenario.toml`` is a fleet file
        (:func:`load_scenario` gives a :class:`~dipolarnav.Scenario`): the times,
        states, commands, potentials and active flags of ``trajectory.csv`` exactly as
        recorded, the closest pair's gap computed from them when read, the statuses, per-vehicle rows
        and metrics of ``summary.json`` and the fleet of ``scenario.toml``. One reader for
        both (:func:`dipolarnav.results._run_folder.read_run`), one vehicle the N = 1 case.

    Raises
    ------
    DipolarNavError
        If the folder does not exist, lacks one of
        :data:`dipolarnav.results._run_folder.RUN_FILES`, or one of them is malformed (one
        line naming the file and the problem; a bad ``scenario.toml`` raises
        :class:`ScenarioError`, one line per problem). For a fleet, also a ``trajectory.csv``
        whose rows are not one per sample and vehicle, in order, or a ``summary.json`` that
        does not describe that many vehicles.

    Examples
    --------
    >>> import tempfile, dipolarnav as dn
    >>> traj = dn.simulate(dn.scenarios.paper(), duration=1.0)
    >>> folder = Path(tempfile.mkdtemp())
    >>> _ = traj.to_csv(folder / "trajectory.csv"), traj.to_json(folder / "summary.json")
    >>> _ = (folder / "scenario.toml").write_text(dn.scenario_to_toml(traj.scenario))
    >>> again = dn.load_run(folder)
    >>> bool((again.states == traj.states).all()), again.status
    (True, <Status.TIMEOUT: 'timeout'>)

    A fleet's folder, as ``dipolarnav run FLEET.toml`` writes it:

    >>> swap = dn.fleet.simulate_fleet(dn.fleet.antipodal(4, 30.0), duration=0.5,
    ...                                engine="reference")
    >>> folder = Path(tempfile.mkdtemp())
    >>> _ = swap.to_csv(folder / "trajectory.csv"), swap.to_json(folder / "summary.json")
    >>> _ = (folder / "scenario.toml").write_text(dn.scenario_to_toml(swap.scenario))
    >>> again = dn.load_run(folder)
    >>> again.is_fleet, bool((again.states == swap.states).all()), again.outcome
    (True, True, <FleetOutcome.TIMEOUT: 'timeout'>)
    """
    folder = check_run_folder(directory)
    scenario = load_scenario(folder / "scenario.toml")
    fleet = scenario.n > 1 or _fleet_engine_folder(folder)
    return read_run(folder, scenario, FLEET_RUN_LAYOUT if fleet else RUN_LAYOUT)


def _fleet_engine_folder(folder: Path) -> bool:
    """Whether the run folder of one vehicle holds a fleet engine's run (a fleet of one):
    its ``trajectory.csv`` has a ``vehicle`` column."""
    try:
        with open(folder / "trajectory.csv", encoding="utf-8", newline="") as f:
            header = f.readline()
    except (OSError, UnicodeDecodeError):
        return False  # read_run says what is wrong with the file
    return "vehicle" in header.strip().split(",")
