"""TOML fleet files: strict reading and writing of :class:`Scenario`.

A fleet file mirrors the single-vehicle scenario file (:mod:`dipolarnav.scenarios._file`):
the same ``[world]``, ``[field]``, ``[controller]`` and ``[simulation]`` tables, the fleet's
parameters (``sensing_radius``, ``Y``, ``X``, ``coordination``) beside ``name`` at the top,
and its vehicles either listed, one ``[[vehicles]]`` table each (start, goal, radius, own
gains), or made by a generator, ``[fleet] generator = "antipodal"`` with the generator's
arguments (``n``, ``rho``...). The format is defined once, in :data:`FLEET_FORMAT`,
:data:`VEHICLE_FORMAT`, :data:`POSE_FORMATS` and :data:`GENERATOR_FORMATS`; the reader
refuses unknown keys, wrong types and non-finite numbers with one line per problem naming
the key path, and the :class:`Scenario` then checks the values (free space, overlaps,
the sensing radius), its lines named by the file's keys. The machinery (type checks, unknown
keys, ``--set``, writing, the schema) is the single-vehicle format's, given these tables.
"""

from __future__ import annotations

import math
from typing import Any

from .._errors import ScenarioError
from ..laws import LAWS
from ..model._limits import describe
from ..model._world import Pose, World
from ._file import (
    _REQUIRED,
    FORMAT,
    OBSTACLE_FORMAT,
    Key,
    _attitude,
    _check,
    _check_radians,
    _coordinates,
    _describe,
    _file_key,
    _is_fleet_data,
    _key_text,
    _read_table,
    _table,
    _table_schema,
    _unknown,
    _world,
    bound_value,
    check_path,
    data_to_toml,
    field_data,
    format_schema,
    override,
    paths_of,
    pose_data,
    with_settings,
    world_data,
)
from ._fleet_generators import LAYOUTS, antipodal, crossing, random_fleet
from ._scenario import FIELD_KINDS, STALL_TOLERANCE, Scenario, Vehicle

__all__ = [
    "FLEET_FORMAT", "GENERATORS", "MAX_VEHICLES", "GENERATOR_FORMATS", "POSE_FORMATS", "VEHICLE_FORMAT",
    "apply_fleet_overrides", "fleet_key_paths", "fleet_schema", "fleet_to_data",
    "fleet_to_toml", "is_fleet_data", "parse_fleet", "parse_fleet_with_settings",
]

#: The tables and keys of a fleet file other than ``[[vehicles]]`` and ``[fleet]``
#: (``""``: the top level). Defaults are :class:`Scenario`'s; the keys that mean what
#: they mean for one vehicle are :data:`~dipolarnav.scenarios._file.FORMAT`'s.
FLEET_FORMAT: dict[str, dict[str, Key]] = {
    "": {
        "name": Key("string", "fleet", "", "short name, used in file names and summaries "
                    "(default: the generator's, such as antipodal-8)", bound="non-empty"),
        "description": FORMAT[""]["description"],
        **{key: FORMAT[""][key] for key in ("sensing_radius", "Y", "X", "coordination")},
    },
    "world": {
        "radius": Key("number", _REQUIRED, "length",
                      "workspace radius R (centred at the origin); with a generator the table "
                      "may be left out (its default world)", bound="positive"),
        "obstacles": FORMAT["world"]["obstacles"],
    },
    "field": {
        "kind": Key("string", "dipolar", "",
                    '"dipolar" (the paper\'s) or "classic" (H = 1, the same vehicle terms: '
                    'the baseline)', choices=FIELD_KINDS),
        "k": Key("number_or_auto", "auto", "",
                 'navigation-function exponent k, or "auto": each vehicle its own smallest k '
                 'of a grid certified for its goal in the static world', bound="positive"),
        "eps": Key("number", 0.1, "length^2", "dipole constant eps in H_i", bound="positive"),
    },
    "controller": {
        "k_u": Key("number", 5e-3, "1/(length s)", "speed gain on |p_i - p_di|^2 of the "
                   "vehicles that do not set their own", bound="positive"),
        "k_z": Key("number", 2e4, "length^3/s", "speed gain on |grad_i V_i|^2 of the "
                   "vehicles that do not set their own", bound="positive"),
        "k_phi": Key("number_or_vector3", [8.0, 8.0, 8.0], "1/s",
                     "attitude gains (one number or three) of the vehicles that do not set "
                     "their own", bound="positive"),
        "law": Key("string", "paper", "",
                   '"paper" (eq. 4), "settling_bank" or "body_rate": the law every vehicle '
                   'flies (docs/laws.md)', choices=tuple(LAWS)),
        "level_angle": FORMAT["controller"]["level_angle"],
        "k_l": Key("number", 0.05, "1/s",
                   "speed gain on |p_i - p_di| (0: the paper's speed; > 0: exponential "
                   "approach)", bound="non-negative"),
        "max_speed": Key("bound_or_auto", "auto", "length/s", "bound on every vehicle's speed "
                         '|u|: a number, "auto" (R / 7.5) or inf (none)', bound="positive"),
        "approach_rate": Key("bound", 0.5, "1/s",
                             "bound on every vehicle's speed over its distance to its goal, "
                             "|u_i| <= approach_rate |p_i - p_di| (inf: none)",
                             bound="non-negative"),
        "max_rates": Key("number_or_vector3", None, "rad/s",
                         "bounds on the law's rates, one number or three (default: none)",
                         bound="positive"),
    },
    "simulation": {
        "duration": FORMAT["simulation"]["duration"],
        "time_step": FORMAT["simulation"]["time_step"],
        "position_tolerance": Key("number", 1.0, "length",
                                  "a vehicle has reached its goal within this of it",
                                  bound="positive"),
        "stop_at_goal": Key("boolean", True, "",
                            "end the run when every vehicle has arrived (false: fly on to the "
                            "duration; a vehicle has reached its goal if it is still within "
                            "the tolerance then, else left_goal)"),
        "stall_window": Key("number", 20.0, "s",
                            "a vehicle is stalled when its closest approach to its goal "
                            "improved by less than 1% over this window; all stalled: deadlock "
                            "(0 disables the check)", bound="non-negative"),
    },
}

#: The keys of one ``[[vehicles]]`` table besides its ``start`` and ``goal`` tables.
VEHICLE_FORMAT: dict[str, Key] = {
    "radius": Key("number", 1.0, "length", "radius r_i of the vehicle's bounding sphere",
                  bound="non-negative"),
    "k_u": Key("number", None, "1/(length s)", "the vehicle's own k_u (default the fleet's)",
               bound="positive"),
    "k_z": Key("number", None, "length^3/s", "the vehicle's own k_z (default the fleet's)",
               bound="positive"),
    "k_phi": Key("number_or_vector3", None, "1/s",
                 "the vehicle's own attitude gains (default the fleet's)", bound="positive"),
}

#: The keys of a vehicle's ``start`` and ``goal`` tables (both need a position).
POSE_FORMATS: dict[str, dict[str, Key]] = {
    pose: {
        "position": Key("vector3", _REQUIRED, "length", f"{what} position [x, y, z] (NED)"),
        "attitude": Key("vector3", [0.0, 0.0, 0.0], "rad", f"{what} [bank, elevation, "
                        f"azimuth]"),
        "attitude_deg": Key("vector3", None, "deg", "the same in degrees (give one of the "
                            "two)"),
    }
    for pose, what in (("start", "initial"), ("goal", "goal"))
}

_RADIUS = Key("number", 1.0, "length", "every vehicle's radius", bound="non-negative")
_RHO = Key("number", 60.0, "length", "distance of the starts from the centre",
           bound="positive")

#: The generators of ``[fleet] generator = ...`` and their keys (their defaults are the
#: functions' of :mod:`dipolarnav.fleet`).
GENERATOR_FORMATS: dict[str, dict[str, Key]] = {
    "antipodal": {
        "n": Key("integer", _REQUIRED, "", "number of vehicles", bound="positive"),
        "rho": _RHO,
        "layout": Key("string", "sphere", "",
                      '"sphere" (golden spiral) or "circle" (horizontal ring)',
                      choices=LAYOUTS),
        "radius": _RADIUS,
    },
    "crossing": {
        "streams": Key("integer", _REQUIRED, "", "number of streams", bound="positive"),
        "per_stream": Key("integer", _REQUIRED, "", "vehicles per stream", bound="positive"),
        "rho": _RHO,
        "spacing": Key("number", 10.0, "length", "distance between the vehicles of a stream",
                       bound="positive"),
        "radius": _RADIUS,
    },
    "random": {
        "seed": Key("integer", _REQUIRED, "", "seed of the draws", bound="non-negative"),
        "n": Key("integer", _REQUIRED, "", "number of vehicles", bound="positive"),
        "min_spacing": Key("number", 5.0, "length", "least gap between two vehicles' spheres "
                           "at the start and at the goals", bound="non-negative"),
        "clearance": Key("number", 2.0, "length", "least clearance of a start or goal to the "
                         "static world", bound="non-negative"),
        "min_goal_distance": Key("number", 20.0, "length", "least distance from a start to "
                                 "its goal", bound="non-negative"),
        "radius": _RADIUS,
        "elevation_deg": Key("vector2", [-30.0, 30.0], "deg",
                             "range [low, high] of the start and goal elevations"),
        "workspace_radius": Key("number", 150.0, "length",
                                "radius of the random world (without [world])", bound="positive"),
        "n_obstacles": Key("integer", 3, "", "obstacles of the random world (without [world])",
                           bound="non-negative"),
        "obstacle_radius": Key("vector2", [5.0, 20.0], "length",
                               "range [low, high] of the random world's obstacle radii "
                               "(without [world])", bound="positive"),
    },
}
#: Most vehicles a generator of a fleet file makes (a million vehicles take about a minute
#: to make and check, and a gigabyte).
MAX_VEHICLES = 1_000_000

#: The generators' names.
GENERATORS = tuple(GENERATOR_FORMATS)
_GENERATOR_KEY = Key("string", _REQUIRED, "", "the generator that makes the vehicles",
                     choices=GENERATORS)
#: Keys of a random fleet's own world: only without a [world] table.
_RANDOM_WORLD_KEYS = ("workspace_radius", "n_obstacles", "obstacle_radius")

# Scenario attribute -> the file's key path, so that messages name what the user wrote.
_FILE_KEYS = {
    "k": "field.k", "eps": "field.eps", "field_kind": "field.kind",
    "k_u": "controller.k_u", "k_z": "controller.k_z", "k_phi": "controller.k_phi",
    "law": "controller.law", "level_angle": "controller.level_angle", "k_l": "controller.k_l",
    "max_speed": "controller.max_speed", "max_rates": "controller.max_rates",
    "approach_rate": "controller.approach_rate",
    "duration": "simulation.duration", "time_step": "simulation.time_step",
    "position_tolerance": "simulation.position_tolerance",
    "stall_window": "simulation.stall_window", "stop_at_goal": "simulation.stop_at_goal",
}
# The same (table, key) -> Scenario attribute.
_ATTRIBUTES = {tuple(path.split(".")): attr for attr, path in _FILE_KEYS.items()} | {
    ("", key): key for key in ("name", "description", "sensing_radius", "Y", "X",
                               "coordination")}


def is_fleet_data(data: Any) -> bool:
    """Whether parsed TOML contents are a fleet file (``[[vehicles]]`` or ``[fleet]``)."""
    return _is_fleet_data(data)


def _bound(spec: Key, path: str, v: Any, problems: list[str]) -> None:
    """The rule on a generator's value alone (its own function checks the rest)."""
    if v is None or spec.kind not in ("integer", "number"):
        return
    if spec.bound == "positive" and v <= 0:
        problems.append(f"{path}: must be positive, got {v:g}")
    elif spec.bound == "non-negative" and v < 0:
        problems.append(f"{path}: must be non-negative, got {v:g}")


def _pose(table: Any, path: str, problems: list[str]) -> Pose | None:
    """A vehicle's ``start`` or ``goal`` table as a :class:`Pose` (``None`` on problems)."""
    if not isinstance(table, dict):
        problems.append(f"{path}: must be a table {{position = [x, y, z], attitude = [...]}}, "
                        f"got {_describe(table)}")
        return None
    keys = POSE_FORMATS[path.rpartition(".")[2]]
    n = len(problems)
    _unknown(table, keys, f"{path}.", problems)
    values = _read_table(table, keys, f"{path}.", problems)
    attitude = _attitude(table, values, path, problems)
    _check_radians(values.get("attitude"), path, problems)
    _coordinates(values.get("position"), f"{path}.position", problems)
    if len(problems) > n:
        return None
    return Pose(values["position"], attitude)


def _vehicles(items: Any, problems: list[str]) -> list[Vehicle | None]:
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
                poses[pose] = _pose(item[pose], f"{where}.{pose}", problems)
        if len(problems) > n:
            out.append(None)
            continue
        try:
            out.append(Vehicle(poses["start"], poses["goal"], **values))
        except ScenarioError as err:
            problems += [f"{where}.{p}" for p in err.problems]
            out.append(None)
    return out


# Every generator's keys; and a generator's arguments -> its keys in the file (fleet.KEY).
_ARGUMENTS = {key: spec for keys in GENERATOR_FORMATS.values() for key, spec in keys.items()}
_GENERATOR_KEYS = {key: f"fleet.{key}" for key in _ARGUMENTS} | {"elevation": "fleet.elevation_deg"}


def parse_fleet(data: dict[str, Any], *, source: str = "fleet") -> Scenario:
    """Build a :class:`Scenario` from the parsed contents of a fleet file.

    Parameters
    ----------
    data : dict
        Contents of a fleet file (``tomllib.load``, or :func:`fleet_to_data`).
    source : str
        What to call ``data`` in the messages (a file name).

    Returns
    -------
    Scenario
        The fleet: its vehicles as listed, or as the ``[fleet]`` generator makes them (a
        file of one vehicle gives the scenario of one vehicle).

    Raises
    ------
    ScenarioError
        One line per problem, each ``SOURCE: KEY.PATH: ...``.
    """
    problems: list[str] = []
    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: must be a table of keys, got {_describe(data)}")
    tables = [name for name in FLEET_FORMAT if name]
    _unknown(data, {*FLEET_FORMAT[""], *tables, "vehicles", "fleet", "start", "goal",
                    "vehicle"}, "",
             problems)
    for key in ("start", "goal", "vehicle"):
        if key in data:
            problems.append(f"{key}: not a key of a fleet file: each vehicle's start, goal and "
                            f"radius go in its [[vehicles]] table (vehicles[i].{key})"
                            if key != "vehicle" else
                            "vehicle: not a key of a fleet file: each vehicle's radius goes in "
                            "its [[vehicles]] table (vehicles[i].radius)")
    kwargs = _read_table(data, FLEET_FORMAT[""], "", problems)
    world_values: dict[str, Any] | None = None
    for name in tables:
        table = _table(data, name, FLEET_FORMAT[name], problems)
        if table is None:
            continue
        values = _read_table(table, FLEET_FORMAT[name], f"{name}.", problems)
        if name == "world":
            world_values = values
        else:
            kwargs |= {_ATTRIBUTES[(name, key)]: v for key, v in values.items()}

    generator: dict[str, Key] | None = None
    gen_values: dict[str, Any] = {}
    gen_name = None
    if "vehicles" in data and "fleet" in data:
        problems.append("fleet: give the vehicles as [[vehicles]] tables or by a [fleet] "
                        "generator, not both")
    elif "fleet" in data:
        table = data["fleet"]
        if not isinstance(table, dict):
            problems.append(f"fleet: must be a table (generator = ..., and its keys), got "
                            f"{_describe(table)}")
        elif "generator" not in table:
            problems.append(f"fleet.generator: missing (required: one of "
                            f"{', '.join(map(repr, GENERATORS))})")
        else:
            gen_name = _check("string", "fleet.generator", table["generator"], problems)
            if gen_name is not None and gen_name not in GENERATORS:
                problems.append(f"fleet.generator: must be one of "
                                f"{', '.join(map(repr, GENERATORS))}, got {gen_name!r}")
            elif gen_name is not None:
                generator = GENERATOR_FORMATS[gen_name]
                allowed = {"generator", *generator}
                for key in table:
                    if key not in allowed:
                        problems.append(
                            f"fleet.{_key_text(key)}: unknown key for generator {gen_name!r} "
                            f"(allowed here: {', '.join(sorted(allowed))})")
                gen_values = _read_table({k: v for k, v in table.items() if k != "generator"},
                                         generator, "fleet.", problems)
                for key, v in gen_values.items():
                    _bound(generator[key], f"fleet.{key}", v, problems)
                _check_size(gen_values, problems)
                if gen_name == "random" and "world" in data:
                    for key in _RANDOM_WORLD_KEYS:
                        if key in table:
                            problems.append(f"fleet.{key}: only without a [world] table (the "
                                            f"random fleet is drawn in the world given)")
                _check_choice(generator, gen_values, problems)
    elif "vehicles" not in data:
        problems.append("vehicles: missing (a fleet file lists its vehicles as [[vehicles]] "
                        "tables, or makes them with [fleet] generator = ...)")
    vehicles = _vehicles(data["vehicles"], problems) if "vehicles" in data else []
    if "vehicles" in data and world_values is None and "world" not in data:
        problems.append("world.radius: missing (required)")
    if problems:
        raise ScenarioError([f"{source}: {p}" for p in problems])
    world = _world(world_values, problems) if world_values is not None else None
    if problems or any(v is None for v in vehicles):
        raise ScenarioError([f"{source}: {p}" for p in problems])
    try:
        if generator is None:
            fleet = Scenario(world, tuple(vehicles), **kwargs)
        else:
            fleet = _generate(gen_name, gen_values, world, kwargs)
    except ScenarioError as err:
        keys = _FILE_KEYS if generator is None else _GENERATOR_KEYS | _FILE_KEYS
        raise ScenarioError([f"{source}: {_file_key(p, keys)}" for p in err.problems]) from None
    return fleet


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


# -- writing ----------------------------------------------------------------------------
def fleet_to_data(fleet: Scenario) -> dict[str, Any]:
    """The fleet as the contents of a fleet file, every vehicle listed (nested dicts of
    plain values): ``parse_fleet(fleet_to_data(f)) == f``.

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


def fleet_to_toml(fleet: Scenario) -> str:
    """The fleet as a TOML document that :func:`dipolarnav.load_scenario` reads back exactly.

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
    return fleet_data_to_toml(fleet_to_data(fleet))


def fleet_data_to_toml(data: dict[str, Any]) -> str:
    """Fleet-file contents (as :func:`fleet_to_data` gives them) as a TOML document."""
    return data_to_toml(data, FLEET_FORMAT)


# -- overrides: --set KEY.PATH=VALUE on fleet files ------------------------------------------
#: The key paths of a fleet file, by table (as :data:`dipolarnav.scenarios._file.PATHS`):
#: the generators' keys as one ``fleet`` table, and each vehicle's keys and pose tables.
FLEET_PATHS: dict[str, dict[str, Any]] = {
    **FLEET_FORMAT, "world.obstacles[i]": OBSTACLE_FORMAT,
    "fleet": {"generator": _GENERATOR_KEY} | {key: _ARGUMENTS[key] for key in sorted(_ARGUMENTS)},
    "vehicles[i]": {**VEHICLE_FORMAT, **POSE_FORMATS},
}


def fleet_key_paths() -> list[str]:
    """Every key path of the fleet format (``sensing_radius``, ``fleet.n``,
    ``vehicles[i].start.position`` ...)."""
    return paths_of(FLEET_PATHS)


def check_fleet_key_path(path: str) -> None:
    """Raise :class:`ScenarioError` unless ``path`` names a key of the fleet format."""
    check_path(path, FLEET_PATHS, " of a fleet file")


def apply_fleet_overrides(data: dict[str, Any], overrides) -> dict[str, Any]:
    """A copy of fleet-file contents with some values replaced, by key path.

    Parameters
    ----------
    data : dict
        Contents of a fleet file.
    overrides : mapping or iterable of (str, value)
        Key paths such as ``"sensing_radius"``, ``"fleet.n"``, ``"field.k"``,
        ``"vehicles[3].start.position"`` or ``"world.obstacles[1].radius"``, and their new
        values. Setting one of ``attitude`` and ``attitude_deg`` removes the other. Values
        are checked when the result is parsed (:func:`parse_fleet`), as a file's are.

    Returns
    -------
    dict

    Raises
    ------
    ScenarioError
        For a key path the format does not have, or a vehicle or obstacle index that the
        file does not have.
    """
    return override(data, overrides, check_fleet_key_path)


def parse_fleet_with_settings(data: dict[str, Any], settings, *,
                              source: str = "fleet") -> Scenario:
    """:func:`parse_fleet` of ``data`` with ``--set`` assignments applied first.

    Parameters
    ----------
    data : dict
        Contents of a fleet file.
    settings : iterable of str
        Assignments ``KEY.PATH=VALUE``, applied in order (values read as TOML values, or
        else taken as bare strings: ``coordination=none``).
    source : str
        What to call ``data`` in the messages.

    Returns
    -------
    Scenario
        :func:`parse_fleet`'s, of the file's contents as the assignments leave them.

    Raises
    ------
    ScenarioError
        One line per problem: a bad assignment, and a problem with a value that an
        assignment set, named ``--set KEY``; the file's own ``SOURCE: KEY``.
    """
    return with_settings(data, settings, source, check_fleet_key_path, parse_fleet)


# -- JSON Schema ----------------------------------------------------------------------------
def fleet_schema() -> dict[str, Any]:
    """The JSON Schema of a fleet file (structure and types; see
    :func:`dipolarnav.json_schema`, which holds it beside the single-vehicle one)."""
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
