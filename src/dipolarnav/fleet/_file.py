"""TOML fleet files: strict reading and writing of :class:`FleetScenario`.

A fleet file mirrors the single-vehicle scenario file (:mod:`dipolarnav._scenario_file`):
the same ``[world]``, ``[field]``, ``[controller]`` and ``[simulation]`` tables, the fleet's
parameters (``sensing_radius``, ``Y``, ``X``, ``coordination``) beside ``name`` at the top,
and its vehicles either listed, one ``[[vehicles]]`` table each (start, goal, radius, own
gains), or made by a generator, ``[fleet] generator = "antipodal"`` with the generator's
arguments (``n``, ``rho``...). The format is defined once, in :data:`FLEET_FORMAT`,
:data:`VEHICLE_FORMAT`, :data:`POSE_FORMATS` and :data:`GENERATOR_FORMATS`; the reader
refuses unknown keys, wrong types and non-finite numbers with one line per problem naming
the key path, and the :class:`FleetScenario` then checks the values (free space, overlaps,
the sensing radius), its lines named by the file's keys.
"""

from __future__ import annotations

import copy
import math
import re
from typing import Any

from .._errors import DipolarNavError, ScenarioError
from .._limits import check_length, check_strings, describe
from .._scenario import FIELD_KINDS
from .._scenario_file import (
    _MAX_RADIANS,
    _REQUIRED,
    OBSTACLE_FORMAT,
    Key,
    _check,
    _describe,
    _is_fleet_data,
    _key_text,
    _obstacles,
    _rule,
    _table_schema,
    _unknown,
    _value,
    bound_value,
)
from .._world import Pose, Sphere, World
from ..laws import LAWS, LEVEL_ANGLE
from ._generators import LAYOUTS, antipodal, crossing, random_fleet
from ._scenario import COORDINATIONS, FleetScenario, FleetVehicle

__all__ = [
    "FLEET_FORMAT", "GENERATORS", "MAX_VEHICLES", "GENERATOR_FORMATS", "POSE_FORMATS", "VEHICLE_FORMAT",
    "apply_fleet_overrides", "fleet_key_paths", "fleet_schema", "fleet_to_data",
    "fleet_to_toml", "is_fleet_data", "parse_fleet", "parse_fleet_with_settings",
]

#: The tables and keys of a fleet file other than ``[[vehicles]]`` and ``[fleet]``
#: (``""``: the top level). Defaults are :class:`FleetScenario`'s.
FLEET_FORMAT: dict[str, dict[str, Key]] = {
    "": {
        "name": Key("string", "fleet", "", "short name, used in file names and summaries "
                    "(default: the generator's, such as antipodal-8)", bound="non-empty"),
        "description": Key("string", "", "", "free text"),
        "sensing_radius": Key("number", 20.0, "length",
                              "d_s: a vehicle sees the others closer than this; it must exceed "
                              "the sum of any two vehicles' radii", bound="positive"),
        "Y": Key("number", None, "length^2",
                 "height of the cooperation term f_i = Y phi(C_i / X) (default d_s^2; 0 "
                 "switches it off)", bound="non-negative"),
        "X": Key("number_or_auto", "auto", "",
                 'threshold of the cooperation term, in (0, 1], or "auto": half the '
                 'smallest product of vehicle terms with every vehicle at its goal, at most '
                 '0.5 (no vehicle is pushed off its goal by parked neighbours)',
                 bound="positive"),
        "coordination": Key("string", "decentralized", "",
                            '"decentralized" (the others are moving obstacles of each '
                            'vehicle\'s field) or "none" (each ignores the others: the '
                            'baseline)', choices=COORDINATIONS),
    },
    "world": {
        "radius": Key("number", _REQUIRED, "length",
                      "workspace radius R (centred at the origin); with a generator the table "
                      "may be left out (its default world)", bound="positive"),
        "obstacles": Key("obstacles", [], "", "array of tables {center = [x, y, z], radius}"),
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
        "level_angle": Key("number", LEVEL_ANGLE, "rad",
                           "heading error at which settling_bank and body_rate are half-way "
                           "to the goal's bank", bound="positive"),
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
        "duration": Key("number", 250.0, "s", "simulated time limit", bound="positive"),
        "time_step": Key("number", 0.01, "s", "RK4 step", bound="positive"),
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

# FleetScenario attribute -> the file's key path, so that messages name what the user wrote.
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
# The same (table, key) -> FleetScenario attribute.
_ATTRIBUTES = {tuple(path.split(".")): attr for attr, path in _FILE_KEYS.items()} | {
    ("", key): key for key in ("name", "description", "sensing_radius", "Y", "X",
                               "coordination")}


def is_fleet_data(data: Any) -> bool:
    """Whether parsed TOML contents are a fleet file (``[[vehicles]]`` or ``[fleet]``)."""
    return _is_fleet_data(data)


def _check_value(kind: str, path: str, v: Any, problems: list[str]) -> Any:
    """:func:`dipolarnav._scenario_file._check`, plus integers and pairs of numbers."""
    if kind == "integer":
        if isinstance(v, bool) or not isinstance(v, int):
            problems.append(f"{path}: must be an integer, got {_describe(v)}")
            return None
        return v
    if kind == "vector2":
        if not isinstance(v, list) or len(v) != 2:
            problems.append(f"{path}: must be an array of 2 numbers [low, high], got "
                            f"{_describe(v)}")
            return None
        out = [_check("number", f"{path}[{i}]", x, problems) for i, x in enumerate(v)]
        return None if None in out else out
    return _check(kind, path, v, problems)


def _bound(spec: Key, path: str, v: Any, problems: list[str]) -> None:
    """The rule on a generator's value alone (its own function checks the rest)."""
    if v is None or spec.kind not in ("integer", "number"):
        return
    if spec.bound == "positive" and v <= 0:
        problems.append(f"{path}: must be positive, got {v:g}")
    elif spec.bound == "non-negative" and v < 0:
        problems.append(f"{path}: must be non-negative, got {v:g}")


def _read_table(table: dict, keys: dict[str, Key], prefix: str,
                problems: list[str]) -> dict[str, Any]:
    """The values of the keys present in ``table`` (checked for type), and the required
    ones reported missing. Absent keys are left out (the classes' defaults apply)."""
    values = {}
    for key, spec in keys.items():
        if key not in table:
            if spec.default is _REQUIRED:
                problems.append(f"{prefix}{key}: missing (required)")
            continue
        if spec.kind == "obstacles":
            values[key] = _obstacles(table[key], f"{prefix}{key}", problems)
        else:
            values[key] = _check_value(spec.kind, f"{prefix}{key}", table[key], problems)
    return values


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
    if "attitude" in table and "attitude_deg" in table:
        problems.append(f"{path}.attitude_deg: given together with {path}.attitude; give the "
                        f"angles once, in radians (attitude) or in degrees (attitude_deg)")
    rad = values.get("attitude")
    if rad is not None and max(abs(a) for a in rad) > _MAX_RADIANS:
        problems.append(f"{path}.attitude: {rad} has an angle beyond 4 pi radians; if these "
                        f"are degrees, write attitude_deg")
    for j, x in enumerate(values.get("position") or ()):
        _rule(problems, check_length, x, f"{path}.position[{j}]", bound="")
    if len(problems) > n:
        return None
    deg = values.get("attitude_deg")
    attitude = [math.radians(a) for a in deg] if deg is not None else \
        values.get("attitude", [0.0, 0.0, 0.0])
    return Pose(values["position"], attitude)


def _vehicles(items: Any, problems: list[str]) -> list[FleetVehicle | None]:
    if not isinstance(items, list):
        problems.append(f"vehicles: must be an array of tables ([[vehicles]]), got "
                        f"{_describe(items)}")
        return []
    if not items:
        problems.append("vehicles: a fleet needs at least one vehicle")
    out: list[FleetVehicle | None] = []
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
            out.append(FleetVehicle(poses["start"], poses["goal"], **values))
        except ScenarioError as err:
            problems += [f"{where}.{p}" for p in err.problems]
            out.append(None)
    return out


def _world(values: dict[str, Any], problems: list[str]) -> World | None:
    """The World of the ``[world]`` values, its radii and centres checked by the shared
    length rule (named by key path)."""
    n = len(problems)
    obstacles = []
    for i, (c, r) in enumerate(values.get("obstacles", [])):
        m = len(problems)
        _rule(problems, check_length, r, f"world.obstacles[{i}].radius")
        for j, x in enumerate(c):
            _rule(problems, check_length, x, f"world.obstacles[{i}].center[{j}]", bound="")
        if len(problems) == m:
            obstacles.append(Sphere(c, r))
    if values.get("radius") is not None:
        _rule(problems, check_length, values["radius"], "world.radius")
    if len(problems) > n or values.get("radius") is None:
        return None
    return World(values["radius"], obstacles)


def _file_key(problem: str, generator: dict[str, Key] | None) -> str:
    """A FleetScenario's (or generator's) line, named by the file's key path."""
    key, sep, rest = problem.partition(":")
    base, bracket, index = key.partition("[")
    if base in _FILE_KEYS:
        return f"{_FILE_KEYS[base]}{bracket}{index}{sep}{rest}"
    if generator is not None and base in ("n", "seed", "rho", "layout", "radius", "streams",
                                          "per_stream", "spacing", "min_spacing",
                                          "clearance", "min_goal_distance",
                                          "workspace_radius", "n_obstacles",
                                          "obstacle_radius"):
        return f"fleet.{key}{sep}{rest}"
    if generator is not None and base == "elevation":
        return f"fleet.elevation_deg{sep}{rest}"
    return problem


def parse_fleet(data: dict[str, Any], *, source: str = "fleet") -> FleetScenario:
    """Build a :class:`FleetScenario` from the parsed contents of a fleet file.

    Parameters
    ----------
    data : dict
        Contents of a fleet file (``tomllib.load``, or :func:`fleet_to_data`).
    source : str
        What to call ``data`` in the messages (a file name).

    Returns
    -------
    FleetScenario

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
        if name not in data:
            continue
        table = data[name]
        if not isinstance(table, dict):
            problems.append(f"{name}: must be a table, got {_describe(table)}")
            continue
        _unknown(table, FLEET_FORMAT[name], f"{name}.", problems)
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
            gen_name = _check_value("string", "fleet.generator", table["generator"], problems)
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
            fleet = FleetScenario(world, tuple(vehicles), **kwargs)
        else:
            fleet = _generate(gen_name, gen_values, world, kwargs)
    except ScenarioError as err:
        raise ScenarioError([f"{source}: {_file_key(p, generator)}"
                             for p in err.problems]) from None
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
              fleet: dict[str, Any]) -> FleetScenario:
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
def fleet_to_data(fleet: FleetScenario) -> dict[str, Any]:
    """The fleet as the contents of a fleet file, every vehicle listed (nested dicts of
    plain values): ``parse_fleet(fleet_to_data(f)) == f``.

    A generated fleet is written as its vehicles, so the file says exactly what was run.
    """
    if not isinstance(fleet, FleetScenario):
        raise TypeError(f"fleet_to_data() takes a FleetScenario, got {type(fleet).__name__}")
    f = fleet
    data: dict[str, Any] = {"name": f.name}
    if f.description:
        data["description"] = f.description
    data |= {"sensing_radius": float(f.sensing_radius), "Y": float(f.Y),
             "X": f.X if isinstance(f.X, str) else float(f.X),
             "coordination": f.coordination}
    data["world"] = {"radius": float(f.world.radius), "obstacles": [
        {"center": [float(x) for x in o.center], "radius": float(o.radius)}
        for o in f.world.obstacles]}
    data["field"] = {"kind": f.field_kind, "k": f.k if f.k == "auto" else float(f.k),
                     "eps": float(f.eps)}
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
        for name in ("start", "goal"):
            pose = getattr(v, name)
            item[name] = {"position": [float(x) for x in pose.position],
                          "attitude": [float(x) for x in pose.attitude]}
        vehicles.append(item)
    data["vehicles"] = vehicles
    return data


def fleet_to_toml(fleet: FleetScenario) -> str:
    """The fleet as a TOML document that :func:`dipolarnav.load_scenario` reads back exactly.

    Parameters
    ----------
    fleet : FleetScenario

    Returns
    -------
    str
        Every vehicle as a ``[[vehicles]]`` table (``start.position = [...]``...).

    Raises
    ------
    TypeError
        For anything but a :class:`FleetScenario`.
    """
    return fleet_data_to_toml(fleet_to_data(fleet))


def fleet_data_to_toml(data: dict[str, Any]) -> str:
    """Fleet-file contents (as :func:`fleet_to_data` gives them) as a TOML document."""
    lines = [f"{key} = {_value(data[key])}" for key in FLEET_FORMAT[""]
             if key in data and data[key] is not None]
    for table in FLEET_FORMAT:
        if not table or table not in data:
            continue
        lines += ["", f"[{table}]"]
        lines += [f"{key} = {_value(v)}" for key, v in data[table].items() if key != "obstacles"]
        for o in data[table].get("obstacles", []) if table == "world" else []:
            lines += ["", "[[world.obstacles]]"]
            lines += [f"{key} = {_value(v)}" for key, v in o.items()]
    if "fleet" in data:
        lines += ["", "[fleet]"] + [f"{key} = {_value(v)}" for key, v in data["fleet"].items()]
    for item in data.get("vehicles", []):
        lines += ["", "[[vehicles]]"]
        for key, v in item.items():  # start and goal as dotted keys: start.position = ...
            pairs = [(f"{key}.{k}", x) for k, x in v.items()] if isinstance(v, dict) \
                else [(key, v)]
            lines += [f"{k} = {_value(x)}" for k, x in pairs]
    return "\n".join(lines) + "\n"


# -- overrides: --set KEY.PATH=VALUE on fleet files ------------------------------------------
_FLEET_PATH = re.compile(
    r"^(?:(?P<table>[a-z_]+)\.)?(?P<key>[A-Za-z_]+)"
    r"(?:\[(?P<index>\d+)\](?:\.(?P<item>[a-z_]+)(?:\.(?P<sub>[a-z_]+))?)?)?$")


def fleet_key_paths() -> list[str]:
    """Every key path of the fleet format (``sensing_radius``, ``fleet.n``,
    ``vehicles[i].start.position`` ...)."""
    paths = [f"{t}.{k}" if t else k for t, keys in FLEET_FORMAT.items() for k in keys]
    paths += ["world.obstacles[i].center", "world.obstacles[i].radius"]
    paths += ["fleet.generator"] + sorted({f"fleet.{k}" for keys in GENERATOR_FORMATS.values()
                                          for k in keys})
    paths += [f"vehicles[i].{k}" for k in VEHICLE_FORMAT]
    paths += [f"vehicles[i].{pose}.{k}" for pose, keys in POSE_FORMATS.items() for k in keys]
    return paths


def check_fleet_key_path(path: str) -> None:
    """Raise :class:`ScenarioError` unless ``path`` names a key of the fleet format."""
    m = _FLEET_PATH.match(path)
    ok = False
    if m is not None:
        table, key, index = m.group("table") or "", m.group("key"), m.group("index")
        item, sub = m.group("item"), m.group("sub")
        if index is None:
            ok = (table in FLEET_FORMAT and key in FLEET_FORMAT[table]) or (
                table == "fleet" and (key == "generator" or any(
                    key in keys for keys in GENERATOR_FORMATS.values())))
        elif table == "world" and key == "obstacles":
            ok = sub is None and item in (None, *OBSTACLE_FORMAT)
        elif table == "" and key == "vehicles":
            ok = (item is None or (sub is None and item in (*VEHICLE_FORMAT, "start", "goal"))
                  or (item in POSE_FORMATS and sub in POSE_FORMATS[item]))
    if not ok:
        raise ScenarioError(f"{path}: unknown key path of a fleet file (key paths are "
                            f"{', '.join(fleet_key_paths())})")


_ALTERNATIVES = {"attitude": "attitude_deg", "attitude_deg": "attitude"}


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
    out = copy.deepcopy(data)
    items = overrides.items() if hasattr(overrides, "items") else overrides
    if isinstance(items, str) or not hasattr(items, "__iter__"):
        raise DipolarNavError(f"overrides: must be (key path, value) pairs, got {describe(items)}")
    items = list(items)
    if not all(isinstance(i, tuple | list) and len(i) == 2 and isinstance(i[0], str)
               for i in items):
        raise DipolarNavError("overrides: must be (key path, value) pairs, such as "
                              "[(\"field.k\", 6.0)]")
    problems = []
    for path, value in items:
        try:
            check_fleet_key_path(path)
        except ScenarioError as err:
            problems += err.problems
            continue
        m = _FLEET_PATH.match(path)
        table, key, index = m.group("table") or "", m.group("key"), m.group("index")
        item, sub = m.group("item"), m.group("sub")
        target = out if not table else out.setdefault(table, {})
        if not isinstance(target, dict):
            problems.append(f"{table}: must be a table, got {_describe(target)}")
            continue
        if index is None:
            target[key] = copy.deepcopy(value)
            continue
        entries = target.get(key, [])
        i = int(index)
        if not isinstance(entries, list) or i >= len(entries):
            n = len(entries) if isinstance(entries, list) else 0
            what = ("the world has" if key == "obstacles" else "the file lists")
            hint = ("; its vehicles come from [fleet] generator" if key == "vehicles"
                    and "fleet" in out else "")
            problems.append(f"{path}: no {key[:-1]} {i} ({what} {n}{hint})")
            continue
        if item is None:
            entries[i] = copy.deepcopy(value)
            continue
        entry = entries[i]
        if not isinstance(entry, dict):
            continue  # the parser names it
        if sub is None:
            entry[item] = copy.deepcopy(value)
            continue
        pose = entry.setdefault(item, {})
        if isinstance(pose, dict):
            pose[sub] = copy.deepcopy(value)
            if sub in _ALTERNATIVES:
                pose.pop(_ALTERNATIVES[sub], None)
    if problems:
        raise ScenarioError(problems)
    return out


def parse_fleet_with_settings(data: dict[str, Any], settings, *,
                              source: str = "fleet") -> FleetScenario:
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
    FleetScenario

    Raises
    ------
    ScenarioError
        One line per problem: a bad assignment, and a problem with a value that an
        assignment set, named ``--set KEY``; the file's own ``SOURCE: KEY``.
    """
    from .._scenario_file import _assignment, _name_setting

    overrides, problems = [], []
    for text in check_strings(settings, "settings"):
        try:
            overrides.append(_assignment(text, check_fleet_key_path))
        except ScenarioError as err:
            problems += [p if p.startswith("--set ") else f"--set {p}" for p in err.problems]
    if problems:
        raise ScenarioError(problems)
    try:
        data = apply_fleet_overrides(data, overrides)
    except ScenarioError as err:
        raise ScenarioError([f"--set {p}" for p in err.problems]) from None
    try:
        return parse_fleet(data, source=source)
    except ScenarioError as err:
        paths = [path for path, _ in overrides]
        raise ScenarioError([_name_setting(p, source, paths) for p in err.problems]) from None


# -- JSON Schema ----------------------------------------------------------------------------
def fleet_schema() -> dict[str, Any]:
    """The JSON Schema of a fleet file (structure and types; see
    :func:`dipolarnav.json_schema`, which holds it beside the single-vehicle one)."""
    schema = _table_schema({**FLEET_FORMAT[""]})
    for name, keys in FLEET_FORMAT.items():
        if name:
            schema["properties"][name] = _table_schema(keys)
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
