"""The scenario file format: its tables and keys, defined once, and the machinery that reads,
writes and edits them.

Each key, its type, unit and default is a :class:`Key`; the keys of a scenario file are one
table, :data:`KEYS`, whose :class:`Entry` says where each form has the key: one vehicle
written the short way (``[vehicle]``, ``[start]``, ``[goal]``), or any number listed
(``[[vehicles]]``) or made by a generator (``[fleet]``). A key one form lacks is ``None``
there. The forms' tables are views of it: :data:`FORMAT`, the short way's;
:data:`FLEET_FORMAT`, the shared tables of a file that lists its vehicles
(:data:`VEHICLE_FORMAT`, :data:`POSE_FORMATS`, each vehicle's) or makes them by a generator
(:data:`GENERATOR_FORMATS`); :data:`OBSTACLE_FORMAT` is an obstacle's. The machinery knows no
scenario: the type checks (:func:`_check`), the tables and their unknown keys
(:func:`_table`, :func:`_read_table`), the TOML text in (:func:`parse_toml`) and out
(:func:`data_to_toml`), the key paths of ``--set`` (:data:`PATHS`, :func:`check_path`,
:func:`override`, :func:`with_settings`) and the JSON Schema (:func:`format_schema`). The one
reader and writer of :class:`~dipolarnav.Scenario` is :mod:`dipolarnav.scenarios._file`.
"""

from __future__ import annotations

import copy
import json
import math
import re
import sys
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from .._errors import DipolarNavError, ScenarioError
from ..laws import LAWS, LEVEL_ANGLE
from ..model._limits import check_number, check_strings, describe
from ._fleet_generators import LAYOUTS
from ._scenario import AUTO, COORDINATIONS, FIELD_KINDS, FLEET_AUTO_K, _rule

__all__ = [
    "FLEET_FORMAT", "FORMAT", "GENERATORS", "GENERATOR_FORMATS", "KEYS", "OBSTACLE_FORMAT",
    "POSE_FORMATS", "VEHICLE_FORMAT", "data_to_toml", "parse_toml",
]


@dataclass(frozen=True)
class Key:
    """One key of the scenario format.

    ``kind`` is ``"number"``, ``"integer"``, ``"vector2"`` (a range ``[low, high]``),
    ``"vector3"``, ``"number_or_vector3"``, ``"number_or_auto"`` (a number or the string
    ``"auto"``), ``"bound"`` (a number, or ``inf`` for none), ``"bound_or_auto"``,
    ``"string"``, ``"boolean"`` or ``"obstacles"``; ``default`` is
    the value taken when the key is absent (``_REQUIRED``
    when it must be given, ``None`` when absence means "not set"); ``bound`` is the rule on
    the value alone (``"positive"``, ``"non-negative"``, ``"non-empty"`` or ``""``), and
    ``choices`` the allowed values of a string. :func:`dipolarnav.json_schema` is generated
    from these;
    the values themselves are checked by :class:`Scenario`.
    """

    kind: str
    default: Any
    unit: str
    doc: str
    bound: str = ""
    choices: tuple[str, ...] = ()


_REQUIRED = object()
_MAX_RADIANS = 4 * math.pi  # larger attitude angles are taken for degrees in the wrong key

# -- the keys, once ---------------------------------------------------------------------------
# A file gives its vehicles in one of two forms: one vehicle written the short way
# ([vehicle], [start], [goal]), or any number listed ([[vehicles]]) or generated ([fleet]
# generator). Each form's tables are a view of the one table of keys, KEYS.
#: The listed form's table of one vehicle (its poses: ``vehicles[i].start`` and ``.goal``).
VEHICLE_TABLE = "vehicles[i]"
_SAME = object()  # an Entry's listed table or default: the short way's


@dataclass(frozen=True)
class Entry:
    """One key of the scenario format, and where each form has it.

    ``short`` is the key's table in one vehicle written the short way and ``listed`` in a
    file that lists or generates its vehicles (by default the same; ``""``: the top level,
    ``None``: not a key of that form); the listed form keeps a vehicle's own keys in
    :data:`VEHICLE_TABLE` and its poses in ``vehicles[i].start`` and ``vehicles[i].goal``.
    ``attribute`` is the :class:`Scenario` attribute the key sets where it is not the key's
    name; ``listed_default`` the listed form's default where it is not the key's.
    """

    short: str | None
    name: str
    key: Key
    listed: Any = _SAME
    attribute: str = ""
    listed_default: Any = _SAME

    def __post_init__(self) -> None:
        if self.listed is _SAME:
            object.__setattr__(self, "listed", self.short)

    def table(self, form: str) -> str | None:
        """The key's table in ``form`` (``"short"`` or ``"listed"``), ``None`` if absent."""
        return self.short if form == "short" else self.listed

    def spec(self, form: str) -> Key:
        """The key as ``form`` has it (its default there)."""
        if form == "listed" and self.listed_default is not _SAME:
            return replace(self.key, default=self.listed_default)
        return self.key


_OWN = " of every vehicle that does not set its own"

#: Every key of a scenario file, once, in the order the files and the schema give them (a
#: form's tables come in the order of their first keys here).
KEYS: tuple[Entry, ...] = (
    Entry("", "name", Key("string", "scenario", "", "short name, used in file names and "
                          'summaries (by default "scenario" for one vehicle written the short '
                          'way, "fleet" for vehicles listed, the generator\'s, such as '
                          "antipodal-8, for vehicles generated)", bound="non-empty"),
          listed_default="fleet"),
    Entry("", "description", Key("string", "", "", "free text")),
    # A fleet's settings: one vehicle's file may hold them too (they change nothing for one
    # vehicle, which has no other to sense), so that the short way writes every scenario of
    # one vehicle.
    Entry("", "sensing_radius", Key("number", 20.0, "length",
                                    "d_s: a vehicle sees the others closer than this; it must "
                                    "exceed the sum of any two vehicles' radii",
                                    bound="positive")),
    Entry("", "Y", Key("number", None, "length^2",
                       "height of the cooperation term f_i = Y phi(C_i / X) (default d_s^2; 0 "
                       "switches it off)", bound="non-negative")),
    Entry("", "X", Key("number_or_auto", "auto", "",
                       'threshold of the cooperation term, in (0, 1], or "auto": half the '
                       'smallest product of vehicle terms with every vehicle at its goal, at '
                       'most 0.5 (no vehicle is pushed off its goal by parked neighbours)',
                       bound="positive")),
    Entry("", "coordination", Key("string", "decentralized", "",
                                  '"decentralized" (the others are moving obstacles of each '
                                  'vehicle\'s field) or "none" (each ignores the others: the '
                                  'baseline)', choices=COORDINATIONS)),
    Entry("world", "radius", Key("number", _REQUIRED, "length",
                                 "workspace radius R (centred at the origin); with a generator "
                                 "the table may be left out (its default world)",
                                 bound="positive")),
    Entry("world", "obstacles", Key("obstacles", [], "",
                                    "array of tables {center = [x, y, z], radius}")),
    Entry("vehicle", "radius", Key("number", 1.0, "length",
                                   "radius r of the vehicle's bounding sphere",
                                   bound="non-negative"),
          listed=VEHICLE_TABLE, attribute="vehicle_radius"),
    *(entry for pose, what in (("start", "initial"), ("goal", "goal")) for entry in (
        # The short way's goal may be left out (the origin, level, facing north); each listed
        # vehicle's is given.
        Entry(pose, "position", Key("vector3", [0.0, 0.0, 0.0] if pose == "goal" else _REQUIRED,
                                    "length", f"{what} position [x, y, z] (NED)"),
              listed=f"{VEHICLE_TABLE}.{pose}", listed_default=_REQUIRED),
        Entry(pose, "attitude", Key("vector3", [0.0, 0.0, 0.0], "rad",
                                    f"{what} [bank, elevation, azimuth]"),
              listed=f"{VEHICLE_TABLE}.{pose}"),
        Entry(pose, "attitude_deg", Key("vector3", None, "deg",
                                        "the same in degrees (give one of the two)"),
              listed=f"{VEHICLE_TABLE}.{pose}"))),
    Entry("field", "kind", Key("string", "dipolar", "",
                               '"dipolar" (the paper\'s) or "classic" (Koditschek-Rimon: H = 1 '
                               'with the same vehicle terms, no dipole: the baseline)',
                               choices=FIELD_KINDS), attribute="field_kind"),
    Entry("field", "k", Key("number_or_auto", "auto", "",
                            'navigation-function exponent k, or "auto": each vehicle the '
                            'smallest k of a grid that a critical-point search certifies for '
                            "its goal in the static world (the grid's largest if none is; at "
                            f"least {FLEET_AUTO_K:g} in a coordinated fleet of two or more)",
                            bound="positive")),
    Entry("field", "eps", Key("number", 0.1, "length^2",
                              "dipole constant eps in every vehicle's H = eps + (n.(p - "
                              "p_d))^2", bound="positive")),
    # The fleet's gains, and a listed vehicle's own (one vehicle's are the fleet's).
    Entry("controller", "k_u", Key("number", 5e-3, "1/(length s)",
                                   f"speed gain on |p - p_d|^2{_OWN}", bound="positive")),
    Entry(None, "k_u", Key("number", None, "1/(length s)",
                           "the vehicle's own k_u (default the fleet's)", bound="positive"),
          listed=VEHICLE_TABLE),
    Entry("controller", "k_z", Key("number", 2e4, "length^3/s",
                                   f"speed gain on |grad V|^2{_OWN}", bound="positive")),
    Entry(None, "k_z", Key("number", None, "length^3/s",
                           "the vehicle's own k_z (default the fleet's)", bound="positive"),
          listed=VEHICLE_TABLE),
    Entry("controller", "k_phi", Key("number_or_vector3", [8.0, 8.0, 8.0], "1/s",
                                     f"attitude gains (one number or three; body_rate: roll, "
                                     f"pitch, unused){_OWN}", bound="positive")),
    Entry(None, "k_phi", Key("number_or_vector3", None, "1/s",
                             "the vehicle's own attitude gains (default the fleet's)",
                             bound="positive"), listed=VEHICLE_TABLE),
    Entry("controller", "law", Key("string", "paper", "",
                                   'the law every vehicle flies: "paper" (eq. 4), '
                                   '"settling_bank" (bank settles to the goal\'s) or '
                                   '"body_rate" (roll and pitch rates, body yaw rate r = 0); '
                                   'docs/laws.md', choices=tuple(LAWS))),
    Entry("controller", "level_angle", Key("number", LEVEL_ANGLE, "rad",
                                           "heading error at which settling_bank and body_rate "
                                           "are half-way to the goal's bank",
                                           bound="positive")),
    Entry("controller", "k_l", Key("number", 0.05, "1/s",
                                   "speed gain on |p - p_d| (0: the paper's speed; > 0: "
                                   "exponential approach)", bound="non-negative")),
    # One vehicle's bounds sit with it in [vehicle] the short way, every vehicle's in
    # [controller] when they are listed or generated.
    Entry("vehicle", "max_speed", Key("bound_or_auto", "auto", "length/s",
                                      "bound on every vehicle's speed |u|: a number, \"auto\" "
                                      "(R / 7.5) or inf (none)", bound="positive"),
          listed="controller"),
    Entry("controller", "approach_rate", Key("bound", 0.5, "1/s",
                                             "bound on every vehicle's speed over its distance "
                                             "to its goal, |u| <= approach_rate |p - p_d|: it "
                                             "settles at its goal (inf: none)",
                                             bound="non-negative")),
    Entry("vehicle", "max_rates", Key("number_or_vector3", None, "rad/s",
                                      "bounds on the rates of every vehicle's law: Euler rates "
                                      "w1, w2, w3, or body rates p, q, r for the body_rate law "
                                      "(one number or three; default: none)", bound="positive"),
          listed="controller"),
    Entry("simulation", "duration", Key("number", 250.0, "s", "simulated time limit",
                                        bound="positive")),
    Entry("simulation", "time_step", Key("number", 0.01, "s", "RK4 step", bound="positive")),
    Entry("simulation", "position_tolerance", Key("number", 1.0, "length",
                                                  "a vehicle has reached its goal within this "
                                                  "of it", bound="positive")),
    # The arrival's heading and the stall test's tolerance are one vehicle's: the fleet
    # engines have neither, and a file that lists its vehicles no key for them.
    Entry("simulation", "heading_tolerance_deg", Key("number", None, "deg",
                                                     "if set, reached also needs the heading "
                                                     "within this", bound="positive"),
          listed=None),
    Entry("simulation", "heading_tolerance", Key("number", None, "rad",
                                                 "the same in radians (give one of the two; "
                                                 "written where the degrees would not read "
                                                 "back exactly)", bound="positive"),
          listed=None),
    Entry("simulation", "stop_at_goal", Key("boolean", True, "",
                                            "end the run when every vehicle has arrived "
                                            "(false: fly on to the duration; a vehicle has "
                                            "reached its goal if it is still within the "
                                            "tolerance then, else left_goal)")),
    Entry("simulation", "stall_window", Key("number", 20.0, "s",
                                            "window of the stall test, 0 disables it (one "
                                            "vehicle's engines: stalled when log(V/(1-V)) fell "
                                            "by at most stall_tolerance over it; the fleet "
                                            "engines: a vehicle on its way whose closest "
                                            "approach to its goal improved by less than 1% "
                                            "over it is stalled, all of them at once a jam, "
                                            "still jammed at the end a deadlock)",
                                            bound="non-negative")),
    Entry("simulation", "stall_tolerance", Key("number", 1e-6, "",
                                               "fall of log(V/(1-V)) over the window that "
                                               "counts as a stall (about V's relative fall)",
                                               bound="non-negative"), listed=None),
)

def _view(form: str, vehicle: bool = False) -> dict[str, dict[str, Key]]:
    """``form``'s tables of keys, in the order of :data:`KEYS`: the shared tables and the
    short way's (``vehicle`` false), or the listed form's tables of one vehicle (true)."""
    tables: dict[str, dict[str, Key]] = {}
    for entry in KEYS:
        table = entry.table(form)
        if table is not None and table.startswith(VEHICLE_TABLE) == vehicle:
            tables.setdefault(table, {})[entry.name] = entry.spec(form)
    return tables


#: The tables and keys of a file of one vehicle written the short way (``""``: the top level).
FORMAT: dict[str, dict[str, Key]] = _view("short")

#: The tables and keys of a file that lists or generates its vehicles, other than
#: ``[[vehicles]]`` and ``[fleet]`` (``""``: the top level). Defaults are :class:`Scenario`'s.
FLEET_FORMAT: dict[str, dict[str, Key]] = _view("listed")

_VEHICLE_TABLES = _view("listed", vehicle=True)
#: The keys of one ``[[vehicles]]`` table besides its ``start`` and ``goal`` tables.
VEHICLE_FORMAT: dict[str, Key] = _VEHICLE_TABLES[VEHICLE_TABLE]
#: The keys of a listed vehicle's ``start`` and ``goal`` tables (both need a position; the
#: short way's are :data:`FORMAT`'s, whose goal may be left out).
POSE_FORMATS: dict[str, dict[str, Key]] = {
    pose: _VEHICLE_TABLES[f"{VEHICLE_TABLE}.{pose}"] for pose in ("start", "goal")}

#: Keys that sit in another table of the short way than listed (a bound given where the
#: other form keeps it): the listed key path -> the short way's.
_ELSEWHERE = {f"{e.listed}.{e.name}": f"{e.short}.{e.name}" for e in KEYS
              if None not in (e.short, e.listed) and e.short != e.listed
              and not e.listed.startswith(VEHICLE_TABLE)}
#: The key paths of the short way's keys that a file listing its vehicles has not.
_SHORT_ONLY = {f"{e.short}.{e.name}" for e in KEYS if e.listed is None and e.short is not None}
#: The short way's table of what a listed vehicle keeps in its own table (its radius):
#: ``"vehicle"``.
(_ONE_VEHICLE_TABLE,) = {e.short for e in KEYS if e.listed == VEHICLE_TABLE and e.short}


def _where_it_goes() -> dict[str, str]:
    """For a key path unknown where it was written that the format has in another place:
    the hint that says where (:func:`_other_form`), all read from :data:`KEYS`. Each path is
    unknown in one form only, or means the same in both, so the path tells the hint."""
    hints = {path: f"; one vehicle written the short way has it as {short}"
             for path, short in _ELSEWHERE.items()}
    hints |= {short: f"; a file that lists or generates its vehicles has it as {path}"
              for path, short in _ELSEWHERE.items()}
    hints |= {path: "; only one vehicle written the short way has it (the fleet engines do not "
                    "use it)" for path in _SHORT_ONLY}
    for e in KEYS:
        if e.short == _ONE_VEHICLE_TABLE and e.listed and e.listed != VEHICLE_TABLE:
            # One vehicle's key of [vehicle] that is every listed vehicle's (its bounds).
            hints[f"{VEHICLE_TABLE}.{e.name}"] = (f"; every vehicle's is {e.listed}.{e.name} "
                                                  f"(a listed vehicle has no {e.name} of its own)")
        elif e.short is None and e.listed == VEHICLE_TABLE:
            # A listed vehicle's own value of a key every vehicle has (its gains).
            (shared,) = (f for f in KEYS if f.name == e.name and f.short and f.listed)
            hints[f"{_ONE_VEHICLE_TABLE}.{e.name}"] = (
                f"; every vehicle's is {shared.listed}.{e.name} (only a listed vehicle sets "
                f"its own: {VEHICLE_TABLE}.{e.name})")
    return hints


#: :func:`_where_it_goes`: a key path (a listed vehicle's as ``vehicles[i]``) -> its hint.
_WHERE_IT_GOES = _where_it_goes()
#: The tables whose values are :class:`Scenario` attributes by name (the others: the world,
#: the poses, a vehicle's).
_ATTRIBUTE_TABLES = ("vehicle", "field", "controller", "simulation")


def file_keys(form: str) -> dict[str, str]:
    """The file's key path in ``form`` of each :class:`Scenario` attribute set by a key of
    its tables (so that the class's lines name what was written)."""
    return {e.attribute or e.name: f"{table}.{e.name}" for e in KEYS
            if (table := e.table(form)) in _ATTRIBUTE_TABLES}


#: The keys of one table of ``world.obstacles``.
OBSTACLE_FORMAT: dict[str, Key] = {
    "center": Key("vector3", _REQUIRED, "length", "obstacle centre [x, y, z]"),
    "radius": Key("number", _REQUIRED, "length", "obstacle radius", bound="positive"),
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

#: The generators' names.
GENERATORS = tuple(GENERATOR_FORMATS)
_GENERATOR_KEY = Key("string", _REQUIRED, "", "the generator that makes the vehicles",
                     choices=GENERATORS)


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _angle_hint(path: str, v: Any) -> str:
    """For an angle written as text ("45deg"): how to write it instead."""
    if not (isinstance(v, str) or isinstance(v, list) and any(isinstance(x, str) for x in v)):
        return ""
    key = path.split(".")[-1].split("[")[0]
    if key in ("attitude", "attitude_deg", "heading_tolerance_deg"):
        return ("; angles are plain numbers, in radians under attitude and in degrees under "
                "the keys ending in _deg")
    return ""


def _check(kind: str, path: str, v: Any, problems: list[str]) -> Any:
    """``v`` checked for the type of ``kind`` (a :class:`Key`'s), ``None`` on a problem."""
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
    if kind == "boolean":
        if not isinstance(v, bool):
            problems.append(f"{path}: must be true or false, got {_describe(v)}")
            return None
        return v
    if kind in ("bound", "bound_or_auto"):
        # A bound: a number, inf for none (a file cannot write None), or "auto".
        if kind == "bound_or_auto" and v == AUTO:
            return v
        if _is_number(v) and v == math.inf:
            return v
        if not _is_number(v):
            auto = ', "auto"' if kind == "bound_or_auto" else ""
            problems.append(f"{path}: must be a number{auto} or inf (no bound), got "
                            f"{_describe(v)}")
            return None
        return _check("number", path, v, problems)
    if kind == "number_or_auto":
        if v == AUTO:
            return v
        if not _is_number(v):
            problems.append(f'{path}: must be a positive number or "auto", got {_describe(v)}')
            return None
        return _check("number", path, v, problems)
    if kind == "string":
        if not isinstance(v, str):
            problems.append(f"{path}: must be a string, got {_describe(v)}")
        return v
    if kind == "number":
        if not _is_number(v):
            problems.append(f"{path}: must be a number, got {_describe(v)}{_angle_hint(path, v)}")
            return None
        # None, and its line, for an infinite, NaN, or an integer beyond any float
        return _rule(problems, check_number, v, path, bound="")
    if kind == "vector3" or (kind == "number_or_vector3" and not _is_number(v)):
        if isinstance(v, list) and len(v) == 3 and not all(_is_number(x) for x in v):
            i = next(i for i, x in enumerate(v) if not _is_number(x))
            problems.append(f"{path}[{i}]: must be a number, got {_describe(v[i])}"
                            f"{_angle_hint(path, v)}")
            return None
        if not isinstance(v, list) or len(v) != 3:
            what = "a number or an array of 3 numbers" if kind == "number_or_vector3" else \
                "an array of 3 numbers"
            problems.append(f"{path}: must be {what}, got {_describe(v)}{_angle_hint(path, v)}")
            return None
        try:
            return [check_number(x, path, bound="") for x in v]
        except DipolarNavError:
            problems.append(f"{path}: must be finite, got {[describe(x) for x in v]}")
            return None
    if kind == "number_or_vector3":
        return _check("number", path, v, problems)
    raise AssertionError(kind)


def _describe(v: Any) -> str:
    """A TOML value as a message shows it: an array by its length, a table as a table, any
    other value as :func:`~dipolarnav.model._limits.describe` shows it."""
    if isinstance(v, list):
        return f"an array of {len(v)}"
    if isinstance(v, dict):
        return "a table"
    return describe(v)


def _key_text(key: str) -> str:
    """A key as TOML writes it: bare when it can be, else quoted (never a raw newline)."""
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else json.dumps(key)


def _other_form(path: str) -> str:
    """For a key path unknown in its form that the format has in another place: where
    (:data:`_WHERE_IT_GOES`; ``""`` for any other)."""
    return _WHERE_IT_GOES.get(re.sub(r"^vehicles\[\d+\]", VEHICLE_TABLE, path), "")


def _unknown(table: dict, allowed, prefix: str, problems: list[str]) -> None:
    for key in table:
        if key not in allowed:
            where = f"{prefix}{_key_text(key)}"
            known = ", ".join(sorted(allowed))
            problems.append(f"{where}: unknown key (allowed here: {known}){_other_form(where)}")


# -- tables and their values --------------------------------------------------------------
def _prefix(table: str) -> str:
    """The key-path prefix of a table's keys (none at the top level)."""
    return f"{table}." if table else ""


def _table(data: dict, name: str, keys: dict[str, Key], problems: list[str]) -> dict | None:
    """``data[name]`` with its unknown keys reported; ``None`` if absent or not a table."""
    if name not in data:
        return None
    table = data[name]
    if not isinstance(table, dict):
        problems.append(f"{name}: must be a table, got {_describe(table)}")
        return None
    _unknown(table, keys, f"{name}.", problems)
    return table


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
            values[key] = _check(spec.kind, f"{prefix}{key}", table[key], problems)
    return values


def _file_key(problem: str, file_keys: dict[str, str]) -> str:
    """A class's line (``k_u: must be ...``) named by the file's key path
    (``controller.k_u: must be ...``), by ``file_keys``: attribute -> key path."""
    key, sep, rest = problem.partition(":")
    base, bracket, index = key.partition("[")
    if base in file_keys:
        return f"{file_keys[base]}{bracket}{index}{sep}{rest}"
    return problem


def _obstacles(v: Any, path: str, problems: list[str]) -> list[tuple[list[float], float]]:
    if not isinstance(v, list):
        problems.append(f"{path}: must be an array of tables, got {_describe(v)}")
        return []
    out = []
    for i, item in enumerate(v):
        where = f"{path}[{i}]"
        if not isinstance(item, dict):
            problems.append(f"{where}: must be a table {{center = [x, y, z], radius = r}}, "
                            f"got {_describe(item)}")
            continue
        _unknown(item, OBSTACLE_FORMAT, f"{where}.", problems)
        n = len(problems)
        for key in OBSTACLE_FORMAT:
            if key not in item:
                problems.append(f"{where}.{key}: missing (required)")
        if len(problems) > n:
            continue
        c = _check("vector3", f"{where}.center", item["center"], problems)
        r = _check("number", f"{where}.radius", item["radius"], problems)
        if c is not None and r is not None:
            out.append((c, r))
    return out


#: Largest scenario, fleet or sweep file read (a fleet of 100 000 vehicles listed is ~30 MB).
MAX_FILE_BYTES = 256 * 2**20


def read_text_file(path: Path) -> str:
    """The text of a scenario, fleet or sweep file: a regular file (not a device such as
    ``/dev/zero``, nor a folder) of at most :data:`MAX_FILE_BYTES`, in UTF-8 (a byte-order
    mark is allowed and dropped).

    Raises
    ------
    ScenarioError
        One line: no such file, not a regular file, too large, or not readable as UTF-8.
    """
    path = Path(path)
    try:
        info = path.stat()
    except FileNotFoundError:
        raise ScenarioError(f"{path}: no such file") from None
    except (OSError, ValueError) as err:
        raise ScenarioError(f"{path}: cannot be read ({getattr(err, 'strerror', None) or err})") \
            from None
    import stat

    if not stat.S_ISREG(info.st_mode):
        what = "a folder" if stat.S_ISDIR(info.st_mode) else "a device, pipe or socket"
        raise ScenarioError(f"{path}: not a regular file ({what}); give a .toml file")
    if info.st_size > MAX_FILE_BYTES:
        raise ScenarioError(f"{path}: {info.st_size / 2**20:.0f} MiB, larger than a scenario, "
                            f"fleet or sweep file may be ({MAX_FILE_BYTES // 2**20} MiB)")
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
        if len(data) > MAX_FILE_BYTES:
            raise ScenarioError(f"{path}: larger than a scenario, fleet or sweep file may be "
                                f"({MAX_FILE_BYTES // 2**20} MiB)")
        return data.decode("utf-8-sig")
    except (OSError, UnicodeDecodeError) as err:
        raise ScenarioError(f"{path}: cannot be read ({err})") from None


#: Deepest nesting of tables and arrays a scenario or sweep file may have (a scenario needs
#: four: world, obstacles, obstacles[i], center); deeper data is refused before anything
#: recurses on it.
MAX_TOML_DEPTH = 16


def parse_toml(text: str, *, source: str) -> dict[str, Any]:
    """``tomllib.loads(text)``, with every failure one :class:`ScenarioError` line.

    Besides invalid TOML, that is data nested deeper than :data:`MAX_TOML_DEPTH` (or so deep
    that the TOML reader itself runs out of recursion).
    """
    try:
        data = tomllib.loads(text.removeprefix("\ufeff"))
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{source}: not valid TOML: {err}") from None
    except ValueError:  # an integer of more digits than Python converts (4300)
        raise ScenarioError(_huge_integer(text, source)) from None
    except RecursionError:
        raise ScenarioError(f"{source}: not valid TOML here: tables or arrays nested too deeply "
                            f"(at most {MAX_TOML_DEPTH} levels)") from None
    _check_depth(data, source)
    return data


def _huge_integer(text: str, source: str) -> str:
    """The line for a TOML integer of more digits than Python converts, naming its key."""
    limit = sys.get_int_max_str_digits() if hasattr(sys, "get_int_max_str_digits") else 4300
    for number, line in enumerate(text.splitlines(), 1):
        match = re.search(r"[0-9_]{" + str(limit + 1) + ",}", line)
        if match:
            key = line[:match.start()].rstrip(" \t=[{,+-").strip()
            key = key.rsplit(",", 1)[-1].rsplit("{", 1)[-1].strip() or "a value"
            digits = sum(c.isdigit() for c in match.group())
            where = source if source.startswith("--set") else f"{source}: line {number}: {key}"
            return (f"{where}: an integer of {digits} digits, more than the {limit} that "
                    f"Python converts (no key takes a number so large)")
    return f"{source}: an integer of more than {limit} digits (no key takes a number so large)"


def _check_depth(data: Any, source: str) -> None:
    """Refuse nesting deeper than MAX_TOML_DEPTH, without recursing."""
    level = [data]
    for _ in range(MAX_TOML_DEPTH + 1):
        level = [v for item in level
                 for v in (item.values() if isinstance(item, dict) else item)
                 if isinstance(v, dict | list)]
        if not level:
            return
    raise ScenarioError(f"{source}: tables or arrays nested more than {MAX_TOML_DEPTH} levels "
                        f"deep (a scenario needs 4)")


def _string(text: str) -> str:
    """A TOML basic string (JSON's escapes are valid TOML)."""
    return json.dumps(text, ensure_ascii=False)


def _value(v: Any) -> str:
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):  # counts (fleet.n, seeds) stay integers: a float there is refused
        return str(v)
    return repr(float(v))


def bound_value(v: float | str | None) -> float | str:
    """A bound as a file writes it: the number, ``"auto"``, or ``inf`` for none."""
    if v is None:
        return math.inf
    return v if isinstance(v, str) else float(v)


def data_to_toml(data: dict[str, Any], tables: dict[str, dict[str, Key]] | None = None) -> str:
    """Scenario-file contents (as :func:`~dipolarnav.scenarios._file.scenario_to_data` or
    :func:`~dipolarnav.scenarios._file.fleet_to_data` gives them) as a TOML document.

    ``tables`` is the format whose tables are written in order (default :data:`FORMAT`;
    :data:`FLEET_FORMAT` for the vehicles listed or generated); a ``[fleet]`` table and
    ``[[vehicles]]`` tables follow them.
    """
    tables = FORMAT if tables is None else tables
    lines = [f"{key} = {_value(data[key])}" for key in tables[""]
             if key in data and data[key] is not None]
    for table in tables:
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


# -- overrides: --set key.path=value, and the parameters of a sweep ------------------------
# Of both formats: [table.]key, or an item of an array of tables, [table.]key[i], and its
# key (and a key of one of its tables: vehicles[i].start.position).
_PATH = re.compile(r"^(?:(?P<table>[a-z_]+)\.)?(?P<key>[A-Za-z_]+)"
                   r"(?:\[(?P<index>\d+)\](?:\.(?P<item>[a-z_]+)(?:\.(?P<sub>[a-z_]+))?)?)?$")
# Keys that name the same value in two forms: setting one removes the other.
_ALTERNATIVES = {"attitude": "attitude_deg", "attitude_deg": "attitude",
                 "heading_tolerance": "heading_tolerance_deg",
                 "heading_tolerance_deg": "heading_tolerance"}

#: The key paths of a file of one vehicle written the short way, by table (``""``: the top
#: level; ``[i]``: an item of an array of tables).
PATHS: dict[str, dict[str, Any]] = {**FORMAT, "world.obstacles[i]": OBSTACLE_FORMAT}

# Every generator's keys.
_ARGUMENTS = {key: spec for keys in GENERATOR_FORMATS.values() for key, spec in keys.items()}

#: The key paths of a file that lists or generates its vehicles: the generators' keys as one
#: ``fleet`` table, and each vehicle's keys and pose tables (a dict of keys in place of a
#: :class:`Key`).
FLEET_PATHS: dict[str, dict[str, Any]] = {
    **FLEET_FORMAT, "world.obstacles[i]": OBSTACLE_FORMAT,
    "fleet": {"generator": _GENERATOR_KEY} | {key: _ARGUMENTS[key] for key in sorted(_ARGUMENTS)},
    "vehicles[i]": {**VEHICLE_FORMAT, **POSE_FORMATS},
}


def paths_of(paths: dict[str, dict[str, Any]]) -> list[str]:
    """Every key path of ``paths`` (:data:`PATHS` or the fleet's), in order."""
    out = []
    for table, keys in paths.items():
        for key, spec in keys.items():
            path = f"{_prefix(table)}{key}"
            out += [f"{path}.{k}" for k in spec] if isinstance(spec, dict) else [path]
    return out


def check_path(path: str, paths: dict[str, dict[str, Any]], what: str = "") -> None:
    """Raise :class:`ScenarioError` unless ``path`` names a key of ``paths`` (``what``:
    the format, in the message)."""
    m = _PATH.match(path)
    ok = False
    if m is not None:
        table, key, index = m.group("table") or "", m.group("key"), m.group("index")
        item, sub = m.group("item"), m.group("sub")
        items = paths.get(f"{_prefix(table)}{key}[i]")
        if index is None:
            ok = key in paths.get(table, ())
        elif items is not None:
            spec = items.get(item)
            ok = item is None or (isinstance(spec, dict) and (sub is None or sub in spec)) \
                or (spec is not None and sub is None)
    if not ok:
        raise ScenarioError(f"{path}: unknown key path{what} (key paths are "
                            f"{', '.join(paths_of(paths))}){_other_form(path)}")


def override(data: dict[str, Any], overrides, check) -> dict[str, Any]:
    """:func:`~dipolarnav.scenarios._file.apply_overrides` with the key paths checked by
    ``check`` (of the way the file gives its vehicles: :data:`PATHS` or :data:`FLEET_PATHS`)."""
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
            check(path)
        except ScenarioError as err:
            problems += err.problems
            continue
        m = _PATH.match(path)
        table, key, index = m.group("table") or "", m.group("key"), m.group("index")
        item, sub = m.group("item"), m.group("sub")
        target = out if not table else out.setdefault(table, {})
        if not isinstance(target, dict):
            problems.append(f"{table}: must be a table, got {_describe(target)}")
            continue
        if index is not None:
            entries = target.get(key, [])
            i = int(index)
            if not isinstance(entries, list) or i >= len(entries):
                n = len(entries) if isinstance(entries, list) else 0
                what = "the world has" if key == "obstacles" else "the file lists"
                hint = ("; its vehicles come from [fleet] generator" if key == "vehicles"
                        and "fleet" in out else "")
                problems.append(f"{path}: no {key[:-1]} {i} ({what} {n}{hint})")
                continue
            if item is None:
                entries[i] = copy.deepcopy(value)
                continue
            if not isinstance(entries[i], dict):
                continue  # the parser names it
            target, key = entries[i], item
            if sub is not None:
                target, key = target.setdefault(item, {}), sub
                if not isinstance(target, dict):
                    continue  # the parser names it
        target[key] = copy.deepcopy(value)
        if key in _ALTERNATIVES:
            target.pop(_ALTERNATIVES[key], None)
    if problems:
        raise ScenarioError(problems)
    return out


def with_settings(data: dict[str, Any], settings, source: str, check, parse):
    """:func:`~dipolarnav.scenarios._file.parse_with_settings` with the key paths checked
    by ``check`` (as :func:`override`'s) and the result parsed by ``parse`` (the one
    reader, :func:`~dipolarnav.scenarios._file.parse_scenario`)."""
    overrides, problems = [], []
    for text in check_strings(settings, "settings"):
        try:
            overrides.append(_assignment(text, check))
        except ScenarioError as err:
            problems += [p if p.startswith("--set ") else f"--set {p}" for p in err.problems]
    if problems:
        raise ScenarioError(problems)
    try:
        data = override(data, overrides, check)
    except ScenarioError as err:
        raise ScenarioError([f"--set {p}" for p in err.problems]) from None
    try:
        return parse(data, source=source)
    except ScenarioError as err:
        paths = [path for path, _ in overrides]
        raise ScenarioError([_name_setting(p, source, paths) for p in err.problems]) from None


def _name_setting(problem: str, source: str, paths: list[str]) -> str:
    """``SOURCE: field.k: ...`` -> ``--set field.k: ...`` when --set field.k gave the value."""
    rest = problem.removeprefix(f"{source}: ")
    key = rest.partition(":")[0]
    if any(key == p or key.startswith((f"{p}[", f"{p}.")) for p in paths):
        return f"--set {rest}"
    return problem


def _assignment(text: str, check_path) -> tuple[str, Any]:
    """:func:`~dipolarnav.scenarios._file.parse_assignment` with the key paths checked by
    ``check_path`` (as :func:`override`'s)."""
    path, sep, value = text.partition("=")
    path = path.strip()
    if not sep or not path:
        raise ScenarioError(f"--set {text}: must be KEY.PATH=VALUE, such as field.k=6")
    check_path(path)
    value = value.strip()
    try:
        parsed = parse_toml(f"v = {value}", source=f"--set {path}")["v"]
    except ScenarioError as err:
        if "nested" in str(err) or "digits" in str(err):
            raise
        parsed = value
    return path, parsed


# -- JSON Schema of the format, generated from FORMAT --------------------------------------
SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


def _number_schema(spec: Key) -> dict[str, Any]:
    schema: dict[str, Any] = {"type": "number"}
    if spec.bound == "positive":
        schema["exclusiveMinimum"] = 0
    elif spec.bound == "non-negative":
        schema["minimum"] = 0
    if spec.unit == "rad" and spec.kind == "vector3":  # attitudes (the reader's 4 pi rule)
        schema |= {"minimum": -_MAX_RADIANS, "maximum": _MAX_RADIANS}
    return schema


def _key_schema(spec: Key) -> dict[str, Any]:
    unit = f" [{spec.unit}]" if spec.unit else ""
    schema: dict[str, Any] = {"description": spec.doc + unit}
    vector = {"type": "array", "items": _number_schema(spec), "minItems": 3, "maxItems": 3}
    if spec.kind == "string":
        schema["type"] = "string"
        if spec.choices:
            schema["enum"] = list(spec.choices)
        if spec.bound == "non-empty":
            schema["minLength"] = 1
    elif spec.kind == "number":
        schema |= _number_schema(spec)
    elif spec.kind == "boolean":
        schema["type"] = "boolean"
    elif spec.kind == "integer":
        schema |= _number_schema(spec) | {"type": "integer"}
    elif spec.kind == "vector2":  # a range [low, high]
        schema |= vector | {"minItems": 2, "maxItems": 2}
    elif spec.kind == "vector3":
        schema |= vector
    elif spec.kind == "number_or_vector3":
        schema["oneOf"] = [_number_schema(spec), vector]
    elif spec.kind == "number_or_auto":
        schema["oneOf"] = [_number_schema(spec), {"const": AUTO}]
    elif spec.kind == "bound":
        schema |= _number_schema(spec)  # inf (no bound) is a JSON number in TOML's reading
    elif spec.kind == "bound_or_auto":
        schema["oneOf"] = [_number_schema(spec), {"const": AUTO}]
    elif spec.kind == "obstacles":
        schema |= {"type": "array", "items": _table_schema(OBSTACLE_FORMAT)}
    else:
        raise AssertionError(spec.kind)
    if spec.default is not _REQUIRED and spec.default is not None:
        schema["default"] = spec.default
    return schema


def format_schema(tables: dict[str, dict[str, Key]]) -> dict[str, Any]:
    """The JSON Schema of a format's top-level keys and its tables (:data:`FORMAT`, or a
    fleet's)."""
    schema = _table_schema(tables[""])
    for name, keys in tables.items():
        if name:
            schema["properties"][name] = _table_schema(keys)
    return schema


def _table_schema(keys: dict[str, Key]) -> dict[str, Any]:
    schema: dict[str, Any] = {
        "type": "object", "additionalProperties": False,
        "properties": {key: _key_schema(spec) for key, spec in keys.items()}}
    required = [key for key, spec in keys.items() if spec.default is _REQUIRED]
    if required:
        schema["required"] = required
    for key, other in _ALTERNATIVES.items():
        if key < other and key in keys and other in keys:
            schema["not"] = {"required": [key, other]}
    return schema
