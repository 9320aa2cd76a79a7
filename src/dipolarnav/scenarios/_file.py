"""Scenario files: the one reader and writer of :class:`Scenario`, for one vehicle or many.

A file holds the shared tables (the name and a fleet's settings at the top, ``[world]``,
``[field]``, ``[controller]``, ``[simulation]``) and its vehicles in one of three ways: one
vehicle *the short way* (``[vehicle]``, ``[start]``, ``[goal]``), any number *listed*
(``[[vehicles]]`` tables) or *generated* (``[fleet] generator = ...``). The keys are defined
once, in :mod:`dipolarnav.scenarios._format` (:data:`FORMAT` for the short way,
:data:`FLEET_FORMAT` for the others). :func:`parse_scenario` reads every way: it refuses
unknown keys, wrong types and non-finite numbers with one line per problem naming the key
path, and the :class:`Scenario` then checks the values (free space, overlaps, the sensing
radius), its lines named by the file's keys. :func:`scenario_to_data` writes a scenario of one
vehicle the short way, :func:`fleet_to_data` any scenario with its vehicles listed;
:func:`apply_overrides` and :func:`parse_with_settings` edit either by key path.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._errors import ScenarioError
from ..laws import LEVEL_ANGLE
from ..model._limits import check_length, describe
from ..model._world import Pose, Sphere, World
from ._fleet_generators import antipodal, crossing, random_fleet
from ._format import (
    _ARGUMENTS,
    _GENERATOR_KEY,
    _MAX_RADIANS,
    _REQUIRED,
    FLEET_FORMAT,
    FLEET_PATHS,
    FORMAT,
    GENERATOR_FORMATS,
    GENERATORS,
    PATHS,
    POSE_FORMATS,
    SCHEMA_DIALECT,
    VEHICLE_FORMAT,
    Key,
    _assignment,
    _check,
    _describe,
    _file_key,
    _key_text,
    _read_table,
    _table,
    _table_schema,
    _unknown,
    bound_value,
    check_path,
    data_to_toml,
    file_keys,
    format_schema,
    override,
    parse_toml,
    paths_of,
    read_text_file,
    with_settings,
)
from ._scenario import AUTO, MAX_VEHICLES, STALL_TOLERANCE, Scenario, Vehicle, _rule, set_fleet_settings

__all__ = [
    "apply_overrides", "check_key_path", "fleet_key_paths", "fleet_to_data", "fleet_to_toml",
    "is_fleet_data", "json_schema", "json_schema_text", "key_paths", "load_scenario",
    "parse_assignment", "parse_scenario", "parse_with_settings", "read_scenario_data",
    "scenario_to_data", "scenario_to_toml",
]


@dataclass(frozen=True)
class _Form:
    """One way a file gives its vehicles: its tables, its key paths, and the file's key path
    of each :class:`Scenario` attribute (so that the class's lines name what was written)."""

    tables: dict[str, dict[str, Key]]
    paths: dict[str, dict[str, Any]]
    file_keys: dict[str, str]
    what: str  # the form in a line about an unknown key path

    def attribute(self, table: str, key: str) -> str:
        """The :class:`Scenario` attribute of the file's ``table.key``."""
        return self._attributes.get((table, key), key)

    @functools.cached_property
    def _attributes(self) -> dict[tuple[str, str], str]:
        return {tuple(path.split(".")): attr for attr, path in self.file_keys.items()}


#: One vehicle written the short way: its radius and bounds in ``[vehicle]``, its poses in
#: ``[start]`` and ``[goal]``, and the two tolerances only one vehicle's runs use.
SHORT = _Form(FORMAT, PATHS, file_keys("short"), "")
#: The vehicles listed or generated: every vehicle's bounds in ``[controller]``.
LISTED = _Form(FLEET_FORMAT, FLEET_PATHS, file_keys("listed"), " of a fleet file")
#: Keys at the top of a listed file besides its tables'.
_LISTED_KEYS = ("vehicles", "fleet")
#: The tables of the short way: in a listed file, each vehicle's.
_SHORT_TABLES = ("start", "goal", "vehicle")
#: Keys of a random fleet's own world: only without a [world] table.
_RANDOM_WORLD_KEYS = ("workspace_radius", "n_obstacles", "obstacle_radius")
# A generator's arguments -> its keys in the file (fleet.KEY).
_GENERATOR_KEYS = {key: f"fleet.{key}" for key in _ARGUMENTS} | {"elevation": "fleet.elevation_deg"}


def is_fleet_data(data: Any) -> bool:
    """Whether parsed TOML contents list or generate their vehicles (``[[vehicles]]`` or
    ``[fleet]``) rather than give one the short way."""
    return isinstance(data, dict) and any(key in data for key in _LISTED_KEYS)


def form_of(data: Any) -> _Form:
    """The way ``data`` gives its vehicles: :data:`LISTED` or :data:`SHORT`."""
    return LISTED if is_fleet_data(data) else SHORT


# -- reading -----------------------------------------------------------------------------
def parse_scenario(data: dict[str, Any], *, source: str | None = None) -> Scenario:
    """Build a :class:`Scenario` from the parsed contents of a scenario file, its vehicle
    written the short way or its vehicles listed or generated.

    Parameters
    ----------
    data : dict
        Contents of a scenario file (:func:`read_scenario_data`, :func:`scenario_to_data` or
        :func:`fleet_to_data`).
    source : str, optional
        What to call ``data`` in the messages (a file name; by default ``"scenario"``, or
        ``"fleet"`` for contents that list or generate their vehicles, as
        ``dipolarnav.fleet.parse_fleet`` called them).

    Returns
    -------
    Scenario
        Its vehicles as written, or as the ``[fleet]`` generator makes them.

    Raises
    ------
    ScenarioError
        One line per problem, each ``SOURCE: KEY.PATH: ...``.
    """
    source = _default_source(data) if source is None else source
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: must be a table of keys, got {_describe(data)}")
    form = form_of(data)
    listed = form is LISTED
    # ``problems`` stop the reading before the Scenario is built; ``notes`` (the short way's
    # rules on a value the Scenario takes as it is) do not, so that its lines follow them.
    problems: list[str] = []
    notes: list[str] = []
    names = [name for name in form.tables if name]
    _unknown(data, {*form.tables[""], *names, *(_LISTED_KEYS if listed else ()),
                    *(_SHORT_TABLES if listed else ())}, "", problems)
    if listed:
        _misplaced(data, problems)
    kwargs = _read_table(data, form.tables[""], "", problems)
    world = None
    for name in names:
        table = _table(data, name, form.tables[name], problems)
        if table is None and listed:  # the classes' defaults (a generator's world)
            continue
        values = _read_table(table or {}, form.tables[name], f"{name}.", problems)
        if name == "world":
            world = _world(values, problems)
        elif name in ("start", "goal"):
            kwargs[name] = _pose(table or {}, values, form.tables[name], name, problems,
                                 notes=notes)
        else:
            kwargs |= {form.attribute(name, key): v for key, v in values.items()}
    if listed:
        vehicles, generator = _listed(data, problems)
    else:
        _one_vehicle(kwargs, world, problems, notes)
    if problems:
        raise ScenarioError([f"{source}: {p}" for p in problems + notes])
    keys = form.file_keys if not listed or generator is None else \
        _GENERATOR_KEYS | form.file_keys
    if listed:  # the scenario names one vehicle's start and goal the short way
        keys = keys | _FIRST_VEHICLE
    try:
        if not listed:
            scenario = Scenario(world, **kwargs)
        elif generator is None:
            kwargs.setdefault("name", FLEET_FORMAT[""]["name"].default)
            scenario = Scenario(world, vehicles, **kwargs)
        else:
            scenario = _generate(*generator, world, kwargs)
    except ScenarioError as err:
        raise ScenarioError([f"{source}: {p}" for p in notes] +
                            [f"{source}: {_file_key(p, keys)}" for p in err.problems]) from None
    if notes:
        raise ScenarioError([f"{source}: {p}" for p in notes])
    return scenario


#: The short way's names of one vehicle's start and goal (a scenario's lines) as the keys of
#: a file that lists it.
_FIRST_VEHICLE = {f"{pose}.position": f"vehicles[0].{pose}.position" for pose in ("start", "goal")}


def _default_source(data: Any) -> str:
    """What :func:`parse_scenario` calls ``data`` when not told: ``"fleet"`` for contents
    that list or generate their vehicles, else ``"scenario"``."""
    return "fleet" if is_fleet_data(data) else "scenario"


def _misplaced(data: dict, problems: list[str]) -> None:
    """A listed file's short-way tables: where each vehicle's go instead."""
    for key in _SHORT_TABLES:
        if key in data:
            problems.append(f"{key}: not a key of a fleet file: each vehicle's start, goal and "
                            f"radius go in its [[vehicles]] table (vehicles[i].{key})"
                            if key != "vehicle" else
                            "vehicle: not a key of a fleet file: each vehicle's radius goes in "
                            "its [[vehicles]] table (vehicles[i].radius), the bounds max_speed "
                            "and max_rates in [controller]")


def _one_vehicle(kwargs: dict[str, Any], world: World | None, problems: list[str],
                 notes: list[str]) -> None:
    """The short way's vehicle settings as :class:`Scenario` takes them: the heading
    tolerance in radians (one not above 0 a note: the scenario is checked without it), the
    radius checked here only without a world (else the scenario checks it, with the rest)."""
    if world is None and kwargs.get("vehicle_radius") is not None:
        _rule(problems, check_length, kwargs["vehicle_radius"], "vehicle.radius",
              bound="non-negative")
    deg = kwargs.pop("heading_tolerance_deg", None)
    if deg is not None and "heading_tolerance" in kwargs:
        problems.append("simulation.heading_tolerance_deg: given together with "
                        "simulation.heading_tolerance; give it once, in degrees or in radians")
    elif deg is not None and deg <= 0:
        notes.append(f"simulation.heading_tolerance_deg: must be positive, got {deg:g}")
    elif deg is not None:
        kwargs["heading_tolerance"] = math.radians(deg)


def _listed(data: dict, problems: list[str]) -> tuple[tuple, tuple | None]:
    """A listed file's vehicles, or its generator's name and arguments (``None``)."""
    if "vehicles" in data and "fleet" in data:
        problems.append("fleet: give the vehicles as [[vehicles]] tables or by a [fleet] "
                        "generator, not both")
        return (), None
    if "fleet" in data:
        return (), _generator(data, problems)
    vehicles = _vehicles(data["vehicles"], problems)
    if "world" not in data:
        problems.append("world.radius: missing (required)")
    return tuple(vehicles), None


def _generator(data: dict, problems: list[str]) -> tuple[str, dict[str, Any]] | None:
    """The ``[fleet]`` table's generator and its arguments (``None`` on a problem)."""
    table = data["fleet"]
    if not isinstance(table, dict):
        problems.append(f"fleet: must be a table (generator = ..., and its keys), got "
                        f"{_describe(table)}")
        return None
    if "generator" not in table:
        problems.append(f"fleet.generator: missing (required: one of "
                        f"{', '.join(map(repr, GENERATORS))})")
        return None
    name = _check("string", "fleet.generator", table["generator"], problems)
    if name is None:
        return None
    if name not in GENERATORS:
        problems.append(f"fleet.generator: must be one of {', '.join(map(repr, GENERATORS))}, "
                        f"got {name!r}")
        return None
    keys = GENERATOR_FORMATS[name]
    allowed = {"generator", *keys}
    for key in table:
        if key not in allowed:
            problems.append(f"fleet.{_key_text(key)}: unknown key for generator {name!r} "
                            f"(allowed here: {', '.join(sorted(allowed))})")
    values = _read_table({k: v for k, v in table.items() if k != "generator"}, keys, "fleet.",
                         problems)
    for key, v in values.items():
        _bound(keys[key], f"fleet.{key}", v, problems)
    _check_size(values, problems)
    if name == "random" and "world" in data:
        for key in _RANDOM_WORLD_KEYS:
            if key in table:
                problems.append(f"fleet.{key}: only without a [world] table (the random fleet "
                                f"is drawn in the world given)")
    _check_choice(keys, values, problems)
    return name, values


def _vehicles(items: Any, problems: list[str]) -> list[Vehicle | None]:
    """The ``[[vehicles]]`` tables as :class:`Vehicle` (``None`` for one with problems)."""
    if not isinstance(items, list):
        problems.append(f"vehicles: must be an array of tables ([[vehicles]]), got "
                        f"{_describe(items)}")
        return []
    if not items:
        problems.append("vehicles: a fleet needs at least one vehicle")
    out: list[Vehicle | None] = []
    for i, item in enumerate(items):
        where = f"vehicles[{i}]"
        if not isinstance(item, dict):
            problems.append(f"{where}: must be a table (start, goal, radius...), got "
                            f"{_describe(item)}")
            out.append(None)
            continue
        n = len(problems)
        _unknown(item, {*VEHICLE_FORMAT, "start", "goal"}, f"{where}.", problems)
        values = _read_table(item, VEHICLE_FORMAT, f"{where}.", problems)
        poses = {}
        for pose in ("start", "goal"):
            if pose not in item:
                problems.append(f"{where}.{pose}: missing (required: a table with a position)")
            else:
                poses[pose] = _vehicle_pose(item[pose], f"{where}.{pose}", problems)
        if len(problems) > n:
            out.append(None)
            continue
        try:
            out.append(Vehicle(poses["start"], poses["goal"], **values))
        except ScenarioError as err:
            problems += [f"{where}.{p}" for p in err.problems]
            out.append(None)
    return out


def _vehicle_pose(table: Any, path: str, problems: list[str]) -> Pose | None:
    """A listed vehicle's ``start`` or ``goal`` table as a :class:`Pose` (``None`` on
    problems)."""
    if not isinstance(table, dict):
        problems.append(f"{path}: must be a table {{position = [x, y, z], attitude = [...]}}, "
                        f"got {_describe(table)}")
        return None
    keys = POSE_FORMATS[path.rpartition(".")[2]]
    n = len(problems)
    _unknown(table, keys, f"{path}.", problems)
    values = _read_table(table, keys, f"{path}.", problems)
    return _pose(table, values, keys, path, problems, n)


def _pose(table: dict, values: dict[str, Any], keys: dict[str, Key], path: str,
          problems: list[str], n: int | None = None, *,
          notes: list[str] | None = None) -> Pose | None:
    """A pose table's :class:`Pose`, from its values (read by ``keys``): the attitude in
    radians (``attitude``, or ``attitude_deg`` converted; not both), angles beyond 4 pi
    taken for degrees in the wrong key (a line in ``notes``, default ``problems``), the
    coordinates within the field's lengths. ``None`` on a problem since ``n`` problems
    (default: now), or without a position."""
    n = len(problems) if n is None else n
    if "attitude" in table and "attitude_deg" in table:
        problems.append(f"{path}.attitude_deg: given together with {path}.attitude; give the "
                        f"angles once, in radians (attitude) or in degrees (attitude_deg)")
    deg, rad = values.get("attitude_deg"), values.get("attitude")
    if rad is not None and max(abs(a) for a in rad) > _MAX_RADIANS:
        (problems if notes is None else notes).append(
            f"{path}.attitude: {rad} has an angle beyond 4 pi radians; if these are degrees, "
            f"write attitude_deg")
    position = values.get("position", keys["position"].default)
    if position is None or position is _REQUIRED:  # reported: of a wrong type, or missing
        return None
    _coordinates(position, f"{path}.position", problems)
    if len(problems) > n:
        return None
    attitude = [math.radians(a) for a in deg] if deg is not None else \
        rad if rad is not None else [0.0, 0.0, 0.0]
    return Pose(position, attitude)


def _coordinates(xs: list[float] | None, path: str, problems: list[str]) -> None:
    """The shared length rule on each coordinate of a point (any sign)."""
    for j, x in enumerate(xs or ()):
        _rule(problems, check_length, x, f"{path}[{j}]", bound="")


def _world(values: dict[str, Any], problems: list[str]) -> World | None:
    """The World of the ``[world]`` values, its radii and centres checked by the shared
    length rule (named by key path); ``None`` on problems or without a radius."""
    n = len(problems)
    obstacles = []
    for i, (c, r) in enumerate(values.get("obstacles", [])):
        m = len(problems)
        _rule(problems, check_length, r, f"world.obstacles[{i}].radius")
        _coordinates(c, f"world.obstacles[{i}].center", problems)
        if len(problems) == m:
            obstacles.append(Sphere(c, r))
    if values.get("radius") is not None:
        _rule(problems, check_length, values["radius"], "world.radius")
    if len(problems) > n or values.get("radius") is None:
        return None
    return World(values["radius"], obstacles)


def _bound(spec: Key, path: str, v: Any, problems: list[str]) -> None:
    """The rule on a generator's value alone (its own function checks the rest)."""
    if v is None or spec.kind not in ("integer", "number"):
        return
    if spec.bound == "positive" and v <= 0:
        problems.append(f"{path}: must be positive, got {v:g}")
    elif spec.bound == "non-negative" and v < 0:
        problems.append(f"{path}: must be non-negative, got {v:g}")


def _check_size(values: dict[str, Any], problems: list[str]) -> None:
    """A generator's number of vehicles within :data:`MAX_VEHICLES` (before any is made)."""
    counts = [values.get(key) for key in ("n", "streams", "per_stream")]
    if any(not isinstance(c, int) for c in counts if c is not None):
        return
    if values.get("n") is not None:
        total, what = values["n"], "fleet.n"
    elif values.get("streams") is not None and values.get("per_stream") is not None:
        total, what = values["streams"] * values["per_stream"], "fleet.per_stream"
    else:
        return
    if total > MAX_VEHICLES:
        product = " (with fleet.streams)" if what == "fleet.per_stream" else ""
        problems.append(f"{what}: must make at most {MAX_VEHICLES:,} vehicles{product} (each is "
                        f"checked and held as a Python object), got {describe(total)}")


def _check_choice(keys: dict[str, Key], values: dict[str, Any], problems: list[str]) -> None:
    for key, v in values.items():
        choices = keys[key].choices
        if choices and v is not None and v not in choices:
            problems.append(f"fleet.{key}: must be one of {', '.join(map(repr, choices))}, "
                            f"got {v!r}")


def _generate(name: str, values: dict[str, Any], world: World | None,
              fleet: dict[str, Any]) -> Scenario:
    """The generator's fleet (its own defaults for the keys the file leaves out)."""
    args = dict(values)
    if name == "antipodal":
        return antipodal(args.pop("n"), world=world, **args, **fleet)
    if name == "crossing":
        return crossing(args.pop("streams"), args.pop("per_stream"), world=world, **args,
                        **fleet)
    if "elevation_deg" in args:
        lo, hi = args.pop("elevation_deg")
        if not -90.0 < lo <= hi < 90.0:
            raise ScenarioError(f"elevation: must lie strictly between -90 and 90 degrees "
                                f"with low <= high, got {[lo, hi]}")
        args["elevation"] = (math.radians(lo), math.radians(hi))
    return random_fleet(args.pop("seed"), args.pop("n"), world=world, **args, **fleet)


def read_scenario_data(path: str | Path) -> dict[str, Any]:
    """The contents of a TOML scenario file, parsed but not checked (for
    :func:`apply_overrides` and then :func:`parse_scenario`).

    Raises
    ------
    ScenarioError
        If the file cannot be read or is not valid TOML.
    """
    path = Path(path)
    return parse_toml(read_text_file(path), source=str(path))


def load_scenario(path: str | Path) -> Scenario:
    """Read a TOML scenario file: one vehicle, or a fleet.

    The format (every table and key, its unit and default) is documented in
    docs/scenario-files.md and defined in :mod:`dipolarnav.scenarios._format`;
    ``examples/paper.toml`` is the paper's scenario. A file with ``[[vehicles]]`` tables or
    a ``[fleet]`` generator lists or makes its vehicles (docs/fleet.md,
    :data:`dipolarnav.fleet.FLEET_FORMAT`; ``examples/fleet_antipodal.toml``).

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
    return parse_scenario(read_scenario_data(path), source=str(path))


# -- writing ---------------------------------------------------------------------------


def scenario_to_data(scenario: Scenario) -> dict[str, Any]:
    """The scenario as the contents of a scenario file (nested dicts of plain values): one
    vehicle the short way, more listed (:func:`fleet_to_data`).

    ``parse_scenario(scenario_to_data(s)) == s``; :func:`apply_overrides` edits it.
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario_to_data() takes a Scenario, got {type(scenario).__name__}")
    return fleet_to_data(scenario) if scenario.n > 1 else _short_data(scenario)


def _short_data(scenario: Scenario) -> dict[str, Any]:
    """One vehicle's scenario the short way."""
    s = scenario
    data: dict[str, Any] = {"name": s.name}
    if s.description:
        data["description"] = s.description
    # Only those apart from their defaults, so that the files of one vehicle stay as they were.
    for key, value in set_fleet_settings(s).items():
        data[key] = value if isinstance(value, str) else float(value)
    data["world"] = world_data(s.world)
    data["vehicle"] = {"radius": float(s.vehicle_radius)}
    # The law's keys only where they differ from the paper's law, so that the files of
    # scenarios that do not use them stay as they were.
    if s.max_speed != FORMAT["vehicle"]["max_speed"].default:
        data["vehicle"]["max_speed"] = bound_value(s.max_speed)
    if s.max_rates is not None:
        data["vehicle"]["max_rates"] = [float(x) for x in s.max_rates]
    data["start"], data["goal"] = pose_data(s.start), pose_data(s.goal)
    data["field"] = field_data(s)
    data["controller"] = {"k_u": float(s.k_u), "k_z": float(s.k_z),
                          "k_phi": [float(x) for x in s.k_phi]}
    if s.law != "paper":
        data["controller"]["law"] = s.law
    if s.level_angle != LEVEL_ANGLE:
        data["controller"]["level_angle"] = float(s.level_angle)
    if s.k_l != FORMAT["controller"]["k_l"].default:
        data["controller"]["k_l"] = float(s.k_l)
    if s.approach_rate != FORMAT["controller"]["approach_rate"].default:
        data["controller"]["approach_rate"] = bound_value(s.approach_rate)
    sim = {"duration": float(s.duration), "time_step": float(s.time_step),
           "position_tolerance": float(s.position_tolerance)}
    if s.heading_tolerance is not None:
        # In degrees, as people write it, where they read back exactly (most angles).
        deg = math.degrees(s.heading_tolerance)
        exact = math.radians(deg) == s.heading_tolerance
        sim["heading_tolerance_deg" if exact else "heading_tolerance"] = \
            deg if exact else s.heading_tolerance
    if not s.stop_at_goal:
        sim["stop_at_goal"] = False
    sim["stall_window"] = float(s.stall_window)
    sim["stall_tolerance"] = float(s.stall_tolerance)
    data["simulation"] = sim
    return data


# -- writing ----------------------------------------------------------------------------

def fleet_to_data(fleet: Scenario) -> dict[str, Any]:
    """The fleet as the contents of a fleet file, every vehicle listed (nested dicts of
    plain values): ``parse_scenario(fleet_to_data(f)) == f``.

    A generated fleet is written as its vehicles, so the file says exactly what was run.
    """
    if not isinstance(fleet, Scenario):
        raise TypeError(f"fleet_to_data() takes a Scenario, got {type(fleet).__name__}")
    unwritten = [f"{key} = {getattr(fleet, key)!r}" for key, default in
                 (("heading_tolerance", None), ("stall_tolerance", STALL_TOLERANCE))
                 if getattr(fleet, key) != default]
    if unwritten:
        raise ScenarioError(f"{unwritten[0].partition(' ')[0]}: a fleet file has no key for it "
                            f"(one vehicle's; the fleet engines do not use it), so "
                            f"{unwritten[0]} cannot be written as a fleet file")
    f = fleet
    data: dict[str, Any] = {"name": f.name}
    if f.description:
        data["description"] = f.description
    data |= {"sensing_radius": float(f.sensing_radius), "Y": float(f.Y),
             "X": f.X if isinstance(f.X, str) else float(f.X),
             "coordination": f.coordination}
    data["world"], data["field"] = world_data(f.world), field_data(f)
    data["controller"] = {"k_u": float(f.k_u), "k_z": float(f.k_z),
                          "k_phi": [float(x) for x in f.k_phi], "law": f.law,
                          "level_angle": float(f.level_angle), "k_l": float(f.k_l)}
    if f.max_speed != FLEET_FORMAT["controller"]["max_speed"].default:
        data["controller"]["max_speed"] = bound_value(f.max_speed)
    if f.approach_rate != FLEET_FORMAT["controller"]["approach_rate"].default:
        data["controller"]["approach_rate"] = bound_value(f.approach_rate)
    if f.max_rates is not None:
        data["controller"]["max_rates"] = [float(x) for x in f.max_rates]
    data["simulation"] = {"duration": float(f.duration), "time_step": float(f.time_step),
                          "position_tolerance": float(f.position_tolerance),
                          "stall_window": float(f.stall_window)}
    if not f.stop_at_goal:
        data["simulation"]["stop_at_goal"] = False
    vehicles = []
    for v in f.vehicles:
        item: dict[str, Any] = {"radius": float(v.radius)}
        for key in ("k_u", "k_z"):
            if getattr(v, key) is not None:
                item[key] = float(getattr(v, key))
        if v.k_phi is not None:
            item["k_phi"] = [float(x) for x in v.k_phi]
        item["start"], item["goal"] = pose_data(v.start), pose_data(v.goal)
        vehicles.append(item)
    data["vehicles"] = vehicles
    return data


def world_data(world: World) -> dict[str, Any]:
    """The ``[world]`` table of a world (of either format)."""
    return {"radius": float(world.radius), "obstacles": [
        {"center": [float(x) for x in o.center], "radius": float(o.radius)}
        for o in world.obstacles]}


def pose_data(pose: Pose) -> dict[str, Any]:
    """A ``start`` or ``goal`` table (of either format)."""
    return {"position": [float(x) for x in pose.position],
            "attitude": [float(x) for x in pose.attitude]}


def field_data(scenario) -> dict[str, Any]:
    """The ``[field]`` table of a scenario or a fleet."""
    k = scenario.k
    return {"kind": scenario.field_kind, "k": k if k == AUTO else float(k),
            "eps": float(scenario.eps)}


def scenario_to_toml(scenario: Scenario) -> str:
    """The scenario as a TOML document that :func:`load_scenario` reads back exactly: one
    vehicle the short way (``[start]``, ``[goal]``, ``[vehicle]``; a fleet's settings such as
    ``sensing_radius`` at the top, only where they are not their defaults), more with every
    vehicle listed (:func:`fleet_to_toml`)."""
    if not isinstance(scenario, Scenario):
        raise TypeError(f"scenario_to_toml() takes a Scenario, got "
                        f"{type(scenario).__name__}")
    data = scenario_to_data(scenario)
    return data_to_toml(data, form_of(data).tables)


def fleet_to_toml(fleet: Scenario) -> str:
    """The scenario as a TOML document that :func:`load_scenario` reads back exactly, every
    vehicle listed (one vehicle too).

    Parameters
    ----------
    fleet : Scenario

    Returns
    -------
    str
        Every vehicle as a ``[[vehicles]]`` table (``start.position = [...]``...).

    Raises
    ------
    TypeError
        For anything but a :class:`Scenario`.
    """
    return data_to_toml(fleet_to_data(fleet), FLEET_FORMAT)


# -- key paths and overrides: --set KEY.PATH=VALUE, and the parameters of a sweep ------------
def key_paths(*, listed: bool = False) -> list[str]:
    """Every key path of a scenario file (``field.k``, ``world.obstacles[i].radius`` ...):
    of one vehicle written the short way, or of the vehicles ``listed`` or generated
    (``sensing_radius``, ``fleet.n``, ``vehicles[i].start.position`` ...)."""
    return paths_of((LISTED if listed else SHORT).paths)


def fleet_key_paths() -> list[str]:
    """Every key path of a file that lists or generates its vehicles
    (:func:`key_paths` with ``listed=True``)."""
    return key_paths(listed=True)


def check_key_path(path: str, *, listed: bool = False) -> None:
    """Raise :class:`ScenarioError` unless ``path`` names a key of the form
    (:func:`key_paths`)."""
    form = LISTED if listed else SHORT
    check_path(path, form.paths, form.what)


def apply_overrides(data: dict[str, Any], overrides) -> dict[str, Any]:
    """A copy of scenario-file contents with some values replaced, by key path.

    Parameters
    ----------
    data : dict
        Contents of a scenario file (:func:`read_scenario_data`, :func:`scenario_to_data`).
    overrides : mapping or iterable of (str, value)
        Key paths of the file's form (:func:`key_paths`) such as ``"field.k"``,
        ``"start.attitude_deg"``, ``"world.obstacles[1].radius"``, ``"fleet.n"`` or
        ``"vehicles[3].start.position"``, and their new values. Setting one of ``attitude``
        and ``attitude_deg`` removes the other. Values are checked when the result is parsed
        (:func:`parse_scenario`), as a file's are.

    Returns
    -------
    dict

    Raises
    ------
    ScenarioError
        For a key path that the file's form does not have, or an obstacle or vehicle index
        that the file does not have.
    """
    return override(data, overrides, _checker(data))


def parse_with_settings(data: dict[str, Any], settings, *,
                        source: str | None = None) -> Scenario:
    """:func:`parse_scenario` of ``data`` with ``--set`` assignments applied first.

    Parameters
    ----------
    data : dict
        Contents of a scenario file (:func:`read_scenario_data`, or :func:`scenario_to_data`).
    settings : iterable of str
        Assignments ``KEY.PATH=VALUE``, applied in order (values read as TOML values, or
        else taken as bare strings: ``coordination=none``).
    source : str, optional
        What to call ``data`` in the messages (a file name; by default
        :func:`parse_scenario`'s).

    Returns
    -------
    Scenario
        :func:`parse_scenario`'s, of the file's contents as the assignments leave them.

    Raises
    ------
    ScenarioError
        One line per problem. A bad assignment, and a problem with a value that an
        assignment set, is named ``--set KEY``; the file's own problems are named
        ``SOURCE: KEY``.
    """
    source = _default_source(data) if source is None else source
    return with_settings(data, settings, source, _checker(data), parse_scenario)


def _checker(data: Any):
    """The key-path check of ``data``'s form."""
    listed = is_fleet_data(data)
    return lambda path: check_key_path(path, listed=listed)


def parse_assignment(text: str) -> tuple[str, Any]:
    """``"field.k=6"`` -> ``("field.k", 6)``: the value is read as a TOML value, or else
    taken as a bare string (``field.kind=classic``).

    Raises
    ------
    ScenarioError
        Without ``=``, or for a key path that the short way does not have.
    """
    return _assignment(text, check_key_path)


# -- JSON Schema ------------------------------------------------------------------------------
def json_schema() -> dict[str, Any]:
    """A JSON Schema (draft 2020-12) of the scenario format, generated from its tables
    (:data:`~dipolarnav.scenarios._format.FORMAT` for one vehicle written the short way,
    :data:`dipolarnav.fleet.FLEET_FORMAT` for the vehicles listed or generated: a document
    is one of the two, ``$defs/scenario`` or ``$defs/fleet``).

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
    single, fleet = _short_schema(), _listed_schema()
    single["title"], fleet["title"] = "one vehicle", "a fleet"
    schema["oneOf"] = [{"$ref": "#/$defs/scenario"}, {"$ref": "#/$defs/fleet"}]
    schema["$defs"] = {"scenario": single, "fleet": fleet}
    return schema


def json_schema_text() -> str:
    """:func:`json_schema` as the text of ``docs/scenario.schema.json`` (indented JSON)."""
    return json.dumps(json_schema(), indent=2, ensure_ascii=False) + "\n"


def _short_schema() -> dict[str, Any]:
    """The schema of a file of one vehicle written the short way."""
    schema = format_schema(FORMAT)
    schema["required"] = [name for name, keys in FORMAT.items()
                          if name and any(spec.default is _REQUIRED for spec in keys.values())]
    return schema


def _listed_schema() -> dict[str, Any]:
    """The schema of a file that lists or generates its vehicles."""
    schema = format_schema(FLEET_FORMAT)
    pose = {name: _table_schema(keys) for name, keys in POSE_FORMATS.items()}
    vehicle = _table_schema(VEHICLE_FORMAT)
    vehicle["properties"] |= pose
    vehicle["required"] = ["start", "goal"]
    schema["properties"]["vehicles"] = {
        "description": "the vehicles, one [[vehicles]] table each", "type": "array",
        "items": vehicle, "minItems": 1}
    generators = []
    for name, keys in GENERATOR_FORMATS.items():
        table = _table_schema(keys)
        table["properties"]["generator"] = {"description": _GENERATOR_KEY.doc, "const": name}
        table["required"] = ["generator", *table.get("required", [])]
        generators.append(table)
    schema["properties"]["fleet"] = {
        "description": "a generator that makes the vehicles, and its keys", "oneOf": generators}
    schema["oneOf"] = [{"required": ["vehicles", "world"]}, {"required": ["fleet"]}]
    return schema
