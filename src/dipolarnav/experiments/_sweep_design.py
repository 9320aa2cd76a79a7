"""Sweep designs: the SWEEP.toml file, read strictly, and the runs it describes.

A sweep is a base scenario, fixed overrides (``[set]``), a full-factorial grid (``[grid]``),
per-run random draws (``[random]``) and optionally a random world and start per replicate
(``[random_world]``, ``[random_start]``), run ``replicates`` times. Every run's scenario is a
pure function of the design and the run id, so any process on any machine builds the same one.

Numbering (shared with the summary, see the project's sweep contract):

- design points: the grid's combinations in row-major order over the grid keys in file order;
- ``run = replicate * n_points + point``; chunk ``c`` holds runs ``c * chunk_size ...``;
- the replicate's seed ``int(SeedSequence([seed, replicate]).generate_state(1)[0])`` seeds the
  world (:func:`~dipolarnav.worlds.random_world`) and the start
  (:func:`~dipolarnav.worlds.random_start`), the same for every point (common random numbers);
- ``[random]`` draws come from ``numpy.random.default_rng([seed, replicate, point, 2])``, one
  draw per key in file order: ``uniform`` ``rng.uniform(lo, hi)``; ``log_uniform``
  ``exp(rng.uniform(log lo, log hi))``; ``integers`` ``rng.integers(lo, hi, endpoint=True)``;
  ``choice`` ``values[rng.integers(len(values))]``.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import ScenarioError
from .._progress import ProgressBar
from ..model._limits import check_path, describe
from ..scenarios import _builtin as scenarios
from ..scenarios import worlds
from ..scenarios._file import (
    apply_overrides,
    check_key_path,
    load_scenario,
    parse_scenario,
    scenario_to_data,
)
from ..scenarios._format import FORMAT, _describe, _is_number, _key_text, parse_toml
from ..scenarios._scenario import FLEET_SETTINGS, Scenario
from ._sweep_folder import plain

__all__ = ["RunInfo", "SweepDesign", "DISTRIBUTIONS", "SWEEP_KEYS"]

#: Why a fleet's setting (``sensing_radius``, ``coordination``, ``X``, ``Y``) is not swept
#: over a base of one vehicle.
_IDLE_FLEET_SETTING = ("a setting of fleets, which changes nothing for the base scenario's "
                       "one vehicle (every value would fly the same run); sweep it over a "
                       "fleet of two or more vehicles")

#: Top-level keys of a sweep file and their meaning.
SWEEP_KEYS = {
    "name": "required: the sweep's name, used in messages and run names",
    "description": "free text",
    "scenario": "base scenario: a built-in name or a .toml path relative to the sweep file "
                "(default \"paper\")",
    "seed": "master seed, a non-negative integer (default 0)",
    "replicates": "runs per design point (default 1)",
    "chunk_size": "runs per task and per results file (default 25)",
    "set": "table: fixed overrides by key path",
    "grid": "table: key path = [values]; every combination is a design point",
    "random": "table: key path = {distribution = ...}; one draw per run",
    "random_world": "table: keywords of dipolarnav.worlds.random_world",
    "random_start": "table: keywords of dipolarnav.worlds.random_start",
    "random_fleet": "table (empty): with a fleet base of [fleet] generator = \"random\", each "
                    "replicate draws its own fleet (fleet.seed = the replicate's seed)",
}

#: The distributions of ``[random]``.
DISTRIBUTIONS = ("uniform", "log_uniform", "integers", "choice")

# Keywords of the generators a sweep may give, and their kinds.
_WORLD_KEYWORDS = {"workspace_radius": "float", "n_obstacles": "int", "obstacle_radius": "range",
                   "gap": "float", "goal_clearance": "float"}
_START_KEYWORDS = {"clearance": "float", "min_goal_distance": "float", "bank": "range",
                   "elevation": "range", "azimuth": "range"}
_GENERATORS = {"random_world": _WORLD_KEYWORDS, "random_start": _START_KEYWORDS}
# Keys whose own rule involves another key's value (time_step within the duration, the
# number of steps they make).
_RELATED = {"simulation.time_step": "simulation.duration",
            "simulation.duration": "simulation.time_step"}
#: check_runs shows a progress bar (on a terminal) for sweeps of more runs than this.
_PROGRESS_RUNS = 1_000
#: check_runs builds at most this many runs up front (about a second); the others are built
#: chunk by chunk as the sweep runs them (a run that cannot be built stops it, named).
_CHECKED_RUNS = 2_000
#: A grid key of more values than this has its scenario rules checked at its least and
#: greatest value (every value's type is checked; the rules of a number key are ranges).
_CHECKED_VALUES = 64
#: Most runs a sweep may have: its runs are ids of one results table and its chunks one
#: Parquet file each; beyond a billion runs (days of a large cluster at a millisecond a run)
#: split it into sweeps of other seeds.
MAX_RUNS = 10**9
#: check_runs keeps the scenarios it builds for sweeps of up to this many runs.
_CACHED_RUNS = 20_000
_MAX_REPORTED = 10  # failing runs listed before "... and n more"


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _hashable(v: Any) -> Any:
    """A value as a hashable key that is equal where the values are (lists as tuples)."""
    if isinstance(v, list | tuple):
        return tuple(_hashable(x) for x in v)
    if isinstance(v, dict):
        return tuple(sorted((str(k), _hashable(x)) for k, x in v.items()))
    return v


def _checked_indices(values: list) -> list[int]:
    """The indices of the values whose scenario rules are checked: all of them, or of more
    than :data:`_CHECKED_VALUES` numbers the least and the greatest (a number key's rules are
    ranges: positive, at most a bound)."""
    if len(values) <= _CHECKED_VALUES or not all(_is_number(v) for v in values):
        return list(range(len(values)))
    return sorted({min(range(len(values)), key=values.__getitem__),
                   max(range(len(values)), key=values.__getitem__)})


def _finite(v: Any) -> bool:
    """A finite real number (an integer of 400 digits is not: no float holds it)."""
    if not _is_number(v):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


# The fleet format's kinds as the sweep's kinds.
_FLEET_KINDS = {"number": "float", "number_or_auto": "number_or_auto", "integer": "int",
                "bound": "float", "bound_or_auto": "number_or_auto",
                "string": "string", "boolean": "bool", "vector3": "vector",
                "number_or_vector3": "number_or_vector", "vector2": "range",
                "obstacles": "table"}


def _fleet_key_kind(path: str) -> str:
    """The kind of a fleet file's key path (checked by ``check_key_path`` first)."""
    from ..scenarios._format import FLEET_FORMAT, GENERATOR_FORMATS, POSE_FORMATS, VEHICLE_FORMAT

    if path.startswith("vehicles["):
        item = path.partition("].")[2]
        if not item:
            return "table"
        first, _, sub = item.partition(".")
        if sub:
            return _FLEET_KINDS[POSE_FORMATS[first][sub].kind]
        return _FLEET_KINDS[VEHICLE_FORMAT[first].kind] if first in VEHICLE_FORMAT else "table"
    if path.startswith("world.obstacles["):
        item = path.rpartition("].")[2] if "]." in path else ""
        return {"center": "vector", "radius": "float"}.get(item, "table")
    table, _, key = path.partition(".")
    if not key:
        table, key = "", table
    if table == "fleet":
        if key == "generator":
            return "string"
        kinds = {GENERATOR_FORMATS[g][key].kind for g in GENERATOR_FORMATS
                 if key in GENERATOR_FORMATS[g]}
        return _FLEET_KINDS[kinds.pop()]
    return _FLEET_KINDS[FLEET_FORMAT[table][key].kind]


def _key_kind(path: str, fleet: bool = False) -> str:
    """``float``, ``int``, ``string``, ``bool``, ``vector``, ``number_or_vector``, ``range``
    or ``table`` (of a fleet file's key path when ``fleet``)."""
    if fleet:
        return _fleet_key_kind(path)
    table, _, key = path.partition(".")
    if table in _GENERATORS:
        return _GENERATORS[table][key]
    if "[" in path:
        item = path.rpartition("].")[2] if "]." in path else ""
        return {"center": "vector", "radius": "float"}.get(item, "table")
    if not key:
        table, key = "", table
    kind = FORMAT[table][key].kind
    return {"number": "float", "string": "string", "boolean": "bool", "vector3": "vector",
            "number_or_vector3": "number_or_vector", "number_or_auto": "number_or_auto",
            "bound": "float", "bound_or_auto": "number_or_auto", "obstacles": "table"}[kind]


def _value_problem(kind: str, v: Any) -> str | None:
    """Why ``v`` cannot be a value of that kind (``None`` if it can)."""
    finite = _finite(v)
    if kind == "float":
        return None if finite else f"must be a finite number, got {_describe(v)}"
    if kind == "int":
        return None if _is_int(v) and 0 <= v < 2**62 else \
            f"must be a non-negative integer, got {_describe(v)}"
    if kind == "string":
        return None if isinstance(v, str) else f"must be a string, got {_describe(v)}"
    if kind == "bool":
        return None if isinstance(v, bool) else f"must be true or false, got {_describe(v)}"
    if kind in ("vector", "range"):
        n = 3 if kind == "vector" else 2
        ok = isinstance(v, list) and len(v) == n and all(_finite(x) for x in v)
        return None if ok else f"must be an array of {n} finite numbers, got {_describe(v)}"
    if kind == "number_or_auto":
        return None if finite or v == "auto" else \
            f'must be a finite number or "auto", got {_describe(v)}'
    if kind == "number_or_vector":
        if finite:
            return None
        return _value_problem("vector", v) and (f"must be a finite number or an array of 3, "
                                                 f"got {_describe(v)}")
    return None  # tables: checked when the scenario is built


def _convert(kind: str, v: Any) -> Any:
    if kind == "float" or (kind in ("number_or_vector", "number_or_auto") and _is_number(v)):
        return float(v)
    if kind == "int":
        return int(v)
    if kind in ("vector", "range", "number_or_vector"):
        return [float(x) for x in v]
    return v


def toml_value(v: Any) -> str:
    """A value in TOML's inline form (``[4.0, 4.0, 8.0]``, ``{center = [...], radius = 5.0}``)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, int | np.integer):
        return str(int(v))
    if isinstance(v, float | np.floating):
        return repr(float(v))
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML form for {type(v).__name__}")


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def data_to_toml_text(data: dict[str, Any]) -> str:
    """Parsed TOML contents (nested dicts of plain values) as a TOML document that reads back
    to the same contents, integers as integers: top-level values, then each table, its
    arrays of tables as ``[[table.key]]``, then the top-level arrays of tables."""
    def entries(table: dict[str, Any], inline: bool = True) -> list[str]:
        return [f"{_key_text(k)} = {toml_value(v)}" for k, v in table.items()
                if not _is_table_array(v) and (inline or not isinstance(v, dict))]

    def table_arrays(prefix: str, table: dict[str, Any]) -> list[str]:
        out = []
        for key, items in table.items():
            if _is_table_array(items):
                for item in items:
                    out += ["", f"[[{prefix}{_key_text(key)}]]", *entries(item)]
        return out

    lines = entries(data, inline=False)
    for key, table in data.items():
        if isinstance(table, dict):
            lines += ["", f"[{_key_text(key)}]", *entries(table)]
            lines += table_arrays(f"{_key_text(key)}.", table)
    lines += table_arrays("", data)
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class RunInfo:
    """Where a run sits in its sweep: ids, seed and the values of the swept parameters.

    ``values`` maps each parameter (the key paths of ``[grid]`` and ``[random]``, in file
    order) to the value this run uses.
    """

    run: int
    point: int
    replicate: int
    seed: int
    values: dict[str, Any]


class SweepDesign:
    """A parsed and checked sweep file. Build it with :meth:`from_file`, :meth:`from_text` or
    :meth:`from_directory` (a sweep's output folder).

    Attributes
    ----------
    name, description : str
    base : Scenario
        The base scenario, resolved.
    seed, replicates, chunk_size : int
    set, grid : dict
        ``{key path: value}`` and ``{key path: [values]}`` in file order (values converted:
        numbers of number keys as floats).
    random : dict
        ``{key path: (distribution, arguments)}`` in file order.
    random_world, random_start : dict or None
        The generators' keywords, or ``None`` when the table is absent.
    text : str
        The sweep file as given.
    """

    def __init__(self, data: dict[str, Any], *, text: str, source: str = "sweep",
                 base_dir: Path | None = None, base: Scenario | dict | None = None):
        self.text = text
        self.source = source
        problems: list[str] = []
        for key in data:
            if key not in SWEEP_KEYS:
                problems.append(f"{key}: unknown key (allowed: {', '.join(SWEEP_KEYS)})")
        name = data.get("name")
        if name is None:
            problems.append("name: missing (required)")
        elif not isinstance(name, str) or not name.strip():
            problems.append(f"name: must be a non-empty string, got {_describe(name)}")
        self.name = name if isinstance(name, str) else "sweep"
        self.description = data.get("description", "")
        if not isinstance(self.description, str):
            problems.append(f"description: must be a string, got {_describe(self.description)}")
        self.scenario_spec = data.get("scenario", "paper")
        if not isinstance(self.scenario_spec, str):
            problems.append(f"scenario: must be a built-in name ({', '.join(scenarios.NAMES)}) "
                            f"or a .toml path, got {_describe(self.scenario_spec)}")
            self.scenario_spec = "paper"
        self.seed = self._integer(data, "seed", 0, 0, problems)
        self.replicates = self._integer(data, "replicates", 1, 1, problems)
        self.chunk_size = self._integer(data, "chunk_size", 25, 1, problems)

        # A fleet base (a fleet file, or fleet-file data as ``base``): key paths are the
        # fleet format's (those of --set on fleet files).
        self.is_fleet = isinstance(base, dict) or (base is None and self._peek_fleet(base_dir))
        tables = {}
        for key in ("set", "grid", "random", "random_world", "random_start", "random_fleet"):
            value = data.get(key)
            if value is not None and not isinstance(value, dict):
                problems.append(f"{key}: must be a table, got {_describe(value)}")
                value = None
            tables[key] = value
        self.random_world = self._generator("random_world", tables["random_world"], problems)
        self.random_start = self._generator("random_start", tables["random_start"], problems)
        self.random_fleet = tables["random_fleet"] is not None
        if self.random_fleet:
            if not self.is_fleet:
                problems.append("random_fleet: only with a fleet base (scenario = a fleet file "
                                "with [fleet] generator = \"random\")")
            for key in tables["random_fleet"]:
                problems.append(f"random_fleet.{key}: unknown key ([random_fleet] takes none: "
                                f"set the generator's keys as fleet.{key} in [set], [grid] or "
                                f"[random])")
        if self.is_fleet:
            for table in _GENERATORS:
                if tables[table] is not None:
                    problems.append(f"{table}: not for a fleet base (a random fleet draws its "
                                    f"own world and starts: [random_fleet])")
                    setattr(self, table, None)

        seen: dict[str, str] = {}
        self.set: dict[str, Any] = {}
        for path, value in (tables["set"] or {}).items():
            where = f'set."{path}"'
            if self._path_ok(path, where, seen, problems):
                kind = _key_kind(path, self.is_fleet)
                problem = _value_problem(kind, value)
                if problem:
                    problems.append(f"{where}: {problem}")
                else:
                    self.set[path] = _convert(kind, value)
        self.grid: dict[str, list] = {}
        for path, values in (tables["grid"] or {}).items():
            where = f'grid."{path}"'
            if not self._path_ok(path, where, seen, problems):
                continue
            if not isinstance(values, list) or not values:
                problems.append(f"{where}: must be a non-empty array of values, got "
                                f"{_describe(values)}")
                continue
            kind = _key_kind(path, self.is_fleet)
            bad = [(i, p) for i, v in enumerate(values) if (p := _value_problem(kind, v))]
            problems += [f"{where}[{i}]: {p}" for i, p in bad]
            if not bad:
                converted = [_convert(kind, v) for v in values]
                repeats, given = [], set()
                for v in converted:  # one pass (a grid may hold 10^5 values)
                    if (h := _hashable(v)) in given:
                        repeats.append(v)
                    given.add(h)
                if repeats:
                    problems.append(f"{where}: {_describe(repeats[0])} is given twice (each "
                                    f"value is one design point)")
                else:
                    self.grid[path] = converted
        self.random: dict[str, tuple[str, Any]] = {}
        for path, spec in (tables["random"] or {}).items():
            where = f'random."{path}"'
            if self._path_ok(path, where, seen, problems):
                dist = self._distribution(path, where, spec, problems)
                if dist is not None:
                    self.random[path] = dist
        if problems:
            raise ScenarioError([f"{source}: {p}" for p in problems])

        if isinstance(base, dict):
            base_data = base
            base = self._parse_base(base_data, f"{source}: scenario")
        elif base is None:
            base, base_data = self._load_base(base_dir)
        else:
            base_data = None
        if self.random_fleet and base_data.get("fleet", {}).get("generator") != "random":
            raise ScenarioError(f"{source}: random_fleet: the base fleet {self.scenario_spec} "
                                f"is not made by [fleet] generator = \"random\"")
        self.base = base
        self._base_data = scenario_to_data(base) if base_data is None else base_data
        made = [p for where in ("set", "grid", "random") for p in tables[where] or {}
                if p.startswith("fleet.")]  # a generator's keywords: perhaps more vehicles
        if self.is_fleet and base.n == 1 and not ("fleet" in self._base_data and made):
            # One vehicle at every point (listed, or generated and no keyword changed): as
            # the short way's.
            idle = [f'{where}."{path}"' for where in ("grid", "random")
                    for path in tables[where] or {} if path in FLEET_SETTINGS]
            if idle:
                raise ScenarioError([f"{source}: {where}: {_IDLE_FLEET_SETTING}"
                                     for where in idle])
        self._check_values(source)
        self.parameters: list[str] = [*self.grid, *self.random]
        self._kinds = {p: self._column_kind(p) for p in self.parameters}
        self.points = GridPoints(self.grid)
        self.n_points = len(self.points)
        self.n_runs = self.replicates * self.n_points
        if self.n_runs > MAX_RUNS:
            shape = " x ".join(f"{len(v)} ({k})" for k, v in self.grid.items())
            raise ScenarioError(
                f"{source}: replicates: {self.replicates} x {self.n_points} design point"
                f"{'s' if self.n_points != 1 else ''}{f' = {shape}' if shape else ''} make "
                f"{self.n_runs:.3g} runs; a sweep has at most {MAX_RUNS:.0e} (one results "
                f"table, a Parquet file per chunk): split it into sweeps of other seeds")
        self.n_chunks = -(-self.n_runs // self.chunk_size)
        self._random_scenario_keys = any(not p.startswith(tuple(_GENERATORS)) for p in self.random)
        self._point_cache: dict[int, Scenario] = {}
        # Scenarios built by check_runs, handed out once by scenario_for (the sweep then
        # builds each run once, not twice); only for sweeps of up to _CACHED_RUNS runs.
        self._built: dict[int, Scenario] = {}

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_text(cls, text: str, *, source: str = "sweep", base_dir: str | Path | None = None,
                  base: Scenario | dict | None = None) -> SweepDesign:
        """Parse the text of a sweep file.

        Parameters
        ----------
        text : str
        source : str
            Named at the start of every error line (the file's path).
        base_dir : str or Path, optional
            Folder that a relative ``scenario`` path is relative to (default: the current one).
        base : Scenario or dict, optional
            Use this base scenario instead of resolving ``scenario`` (a sweep folder's
            ``base.toml``); a dict: the contents of a fleet file (a fleet sweep).

        Raises
        ------
        ScenarioError
            One line per problem, each naming the key (``grid."field.k": ...``).
        """
        if not isinstance(text, str):
            raise ScenarioError(f"text: must be the text of a sweep file (a str), got "
                                f"{describe(text)}")
        if not isinstance(source, str):
            raise ScenarioError(f"source: must be a str, got {describe(source)}")
        if base_dir is not None:
            base_dir = check_path(base_dir, "base_dir")
        if base is not None and not isinstance(base, Scenario | dict):
            raise ScenarioError(f"base: must be a Scenario or a fleet file's contents (a dict), "
                                f"got {describe(base)}")
        data = parse_toml(text, source=source)
        return cls(data, text=text, source=source,
                   base_dir=Path(base_dir) if base_dir is not None else None, base=base)

    @classmethod
    def from_file(cls, path: str | Path) -> SweepDesign:
        """Read a SWEEP.toml file (a relative ``scenario`` path is relative to its folder).

        Raises
        ------
        ScenarioError
            If the file cannot be read or the design is invalid.
        """
        path = Path(path)
        return cls.from_text(_read(path), source=str(path), base_dir=path.parent)

    @classmethod
    def from_directory(cls, directory: str | Path) -> SweepDesign:
        """The design of a sweep's output folder: ``DIR/sweep.toml`` with the base scenario of
        ``DIR/base.toml`` (so the folder alone suffices, wherever the original files went).

        Raises
        ------
        ScenarioError
            If a file is missing or invalid.
        """
        from ..scenarios._file import is_fleet_data, read_scenario_data

        directory = Path(directory)
        data = read_scenario_data(directory / "base.toml")
        # A fleet's base is its file's contents (its generator kept), one vehicle's a Scenario.
        base = data if is_fleet_data(data) else load_scenario(directory / "base.toml")
        path = directory / "sweep.toml"
        return cls.from_text(_read(path), source=str(path), base=base)

    def _integer(self, data, key, default, minimum, problems) -> int:
        v = data.get(key, default)
        if not _is_int(v) or v < minimum:
            what = "a non-negative" if minimum == 0 else "a positive"
            problems.append(f"{key}: must be {what} integer, got {_describe(v)}")
            return default
        return v

    def _generator(self, table: str, values: dict | None, problems: list[str]) -> dict | None:
        if values is None:
            return None
        allowed = _GENERATORS[table]
        out = {}
        for key, v in values.items():
            if key not in allowed:
                problems.append(f"{table}.{key}: unknown key (allowed: {', '.join(allowed)})")
            elif problem := _value_problem(allowed[key], v):
                problems.append(f"{table}.{key}: {problem}")
            else:
                out[key] = _convert(allowed[key], v)
        # The generator's own checks of its fixed keywords: one line here, not one per run.
        check = worlds._world_options if table == "random_world" else worlds._start_options
        try:
            check(**out)
        except ScenarioError as err:
            problems += [f"{table}.{p}" for p in err.problems]
        return out

    def _check_values(self, source: str) -> None:
        """Each value of [set] and [grid] checked once, on its own, by the rules of its key:
        a bad grid value is one line naming ``grid."KEY"[i]``, not one line per run."""
        problems: list[str] = []
        fixed = [(p, v) for p, v in self.set.items() if not p.startswith(tuple(_GENERATORS))]
        options = {table: dict(getattr(self, table) or {}) for table in _GENERATORS}
        for p, v in self.set.items():
            if p.startswith(tuple(_GENERATORS)):
                table, _, key = p.partition(".")
                options[table][key] = v
        swept = {*self.grid, *self.random}
        entries = [(f'set."{p}"', p, v) for p, v in self.set.items()]
        entries += [(f'grid."{p}"[{i}]', p, values[i]) for p, values in self.grid.items()
                    for i in _checked_indices(values)]
        for p, (dist, args) in self.random.items():  # a range at its ends, a choice each
            entries += [(f'random."{p}".{dist}[{i}]', p, args[i]) for i in _checked_indices(args)]
        for where, path, value in entries:
            table, _, key = path.partition(".")
            try:
                if table in _GENERATORS:
                    if getattr(self, table) is None:
                        continue  # reported by _path_ok
                    check = (worlds._world_options if table == "random_world"
                             else worlds._start_options)
                    check(**(options[table] | {key: value}))
                else:
                    others = [(p, v) for p, v in fixed if p != path]
                    self._build([*others, (path, value)])
            except ScenarioError as err:
                for problem in err.problems:
                    named, _, rest = problem.removeprefix(": ").partition(": ")
                    if table in _GENERATORS and named == key:
                        problems.append(f"{where}: {rest}")
                    elif named in _RELATED and _RELATED[named] in swept:
                        continue  # bad only with the partner's value, which the sweep varies
                    elif named == path or named.startswith((f"{path}[", f"{path}.")):
                        problems.append(f"{where}{named[len(path):]}: {rest}")
        if problems:
            raise ScenarioError([f"{source}: {p}" for p in problems])

    def _path_ok(self, path: str, where: str, seen: dict[str, str], problems: list[str]) -> bool:
        table, _, key = path.partition(".")
        if table in _GENERATORS and not self.is_fleet:
            if key not in _GENERATORS[table]:
                problems.append(f"{where}: unknown key path (the keywords of [{table}] are "
                                f"{', '.join(_GENERATORS[table])})")
                return False
            if getattr(self, table) is None:
                problems.append(f"{where}: needs a [{table}] table (it may be empty)")
                return False
            if key in getattr(self, table):
                problems.append(f"{where}: also given in [{table}] as {key} = "
                                f"{_describe(getattr(self, table)[key])}; give it in one place")
                return False
        else:
            try:
                check_key_path(path, listed=self.is_fleet)
            except ScenarioError as err:
                problems.append(f"{where}: {err.problems[0].partition(': ')[2]}")
                return False
            if self.is_fleet and path == "fleet.seed" and self.random_fleet:
                problems.append(f"{where}: the fleet is random ([random_fleet]): each "
                                f"replicate's fleet.seed is the replicate's seed")
                return False
            if not self.is_fleet and path in FLEET_SETTINGS and not where.startswith("set."):
                problems.append(f"{where}: {_IDLE_FLEET_SETTING}")
                return False
            random = f"random_{table}"
            if not self.is_fleet and table in ("world", "start") and getattr(self, random) is not None:
                problems.append(f"{where}: the {table} is random ([{random}]); use the "
                                f"{random}.* keywords")
                return False
        if path in seen:
            problems.append(f"{where}: also in [{seen[path]}]; a key path may appear in only one "
                            f"of [set], [grid], [random]")
            return False
        seen[path] = where.partition(".")[0]
        return True

    def _distribution(self, path, where, spec, problems) -> tuple[str, Any] | None:
        if not isinstance(spec, dict) or len(spec) != 1 or next(iter(spec)) not in DISTRIBUTIONS:
            problems.append(f"{where}: must be a table with one distribution, such as "
                            f"{{uniform = [low, high]}} (distributions: {', '.join(DISTRIBUTIONS)}), "
                            f"got {toml_value(spec) if isinstance(spec, dict) else _describe(spec)}")
            return None
        (dist, args), = spec.items()
        where = f"{where}.{dist}"
        kind = _key_kind(path, self.is_fleet)
        if dist == "choice":
            if not isinstance(args, list) or not args:
                problems.append(f"{where}: must be a non-empty array of values, got {_describe(args)}")
                return None
            bad = [(i, p) for i, v in enumerate(args) if (p := _value_problem(kind, v))]
            problems += [f"{where}[{i}]: {p}" for i, p in bad]
            return None if bad else (dist, [_convert(kind, v) for v in args])
        numeric = {"float", "number_or_vector", "number_or_auto"} | ({"int"} if dist == "integers"
                                                                  else set())
        if kind not in numeric:
            what = {"int": "integer", "toml": "table", "vector": "3-number", "range": "[low, high]"}
            use = "integers or choice" if kind == "int" else "choice"
            problems.append(f"{where}: {path} takes {what.get(kind, kind)} values; use {use}")
            return None
        two = isinstance(args, list) and len(args) == 2
        if dist == "integers":
            if (not two or not all(_is_int(v) and abs(v) < 2**62 for v in args)
                    or args[0] > args[1]):
                got = (f"[{', '.join(_describe(v) for v in args)}]" if two else _describe(args))
                problems.append(f"{where}: must be two integers [low, high] with low <= high "
                                f"(both included), got {got}")
                return None
            if kind == "int" and args[0] < 0:
                problems.append(f"{where}: must be non-negative, got {toml_value(args)}")
                return None
            return dist, [int(v) for v in args]
        if not two or not all(_finite(v) for v in args) or args[0] > args[1]:
            problems.append(f"{where}: must be two finite numbers [low, high] with low <= high, got "
                            f"{toml_value(args) if isinstance(args, list) else _describe(args)}")
            return None
        if dist == "log_uniform" and args[0] <= 0:
            problems.append(f"{where}: must be positive (a log-uniform range), got {toml_value(args)}")
            return None
        return dist, [float(v) for v in args]

    def _base_path(self, base_dir: Path | None) -> Path:
        path = Path(self.scenario_spec)
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        return path

    def _peek_fleet(self, base_dir: Path | None) -> bool:
        """Whether the base scenario is a fleet file (``False`` if it cannot be read: the
        base's own loading reports that)."""
        spec = self.scenario_spec if isinstance(self.scenario_spec, str) else "paper"
        if spec in scenarios.NAMES:
            return False
        from ..scenarios._file import is_fleet_data, read_scenario_data

        try:
            return is_fleet_data(read_scenario_data(self._base_path(base_dir)))
        except ScenarioError:
            return False

    @staticmethod
    def _parse_base(data: dict[str, Any], where: str):
        try:
            return parse_scenario(data, source="")
        except ScenarioError as err:
            raise ScenarioError([f"{where}: {p.removeprefix(': ')}"
                                 for p in err.problems]) from None

    def _build(self, overrides: list[tuple[str, Any]]):
        """The base with ``overrides`` applied, parsed (messages start ``": KEY: ..."``)."""
        return parse_scenario(apply_overrides(self._base_data, overrides), source="")

    def base_toml(self) -> str:
        """The base scenario as ``base.toml`` holds it (a fleet as its file's contents, its
        generator kept, so that the sweep's keys such as ``fleet.n`` still apply)."""
        if self.is_fleet:
            return data_to_toml_text(self._base_data)
        from ..scenarios._file import scenario_to_toml

        return scenario_to_toml(self.base)

    def fleet_settings(self, info: RunInfo) -> list[tuple[str, Any]]:
        """The key paths and values a fleet run sets on the base (``[set]``, its grid point,
        its draws, and ``fleet.seed`` of a random fleet), in that order."""
        values = [*self.set.items(), *info.values.items()]
        if self.random_fleet:
            values.append(("fleet.seed", info.seed))
        return values

    def reproduce_command(self, info: RunInfo, base: str = "base.toml", *,
                          one_vehicle: bool = False) -> str:
        """The command that runs one fleet run again: ``dipolarnav run BASE --set ...``
        (``base``: the path of the sweep folder's base.toml), with ``--engine fleet`` for a
        fleet of ``one_vehicle``, which ``run`` would fly on the per-run kernel."""
        import shlex

        args = ["dipolarnav", "run", base, *(["--engine", "fleet"] if one_vehicle else [])]
        for path, value in self.fleet_settings(info):
            args += ["--set", f"{path}={toml_value(value)}"]
        return shlex.join(args)

    def _load_base(self, base_dir: Path | None) -> tuple[Scenario, dict | None]:
        spec = self.scenario_spec
        if spec in scenarios.NAMES:
            return scenarios.by_name(spec), None
        if self.is_fleet:
            from ..scenarios._file import read_scenario_data

            data = read_scenario_data(self._base_path(base_dir))
            return self._parse_base(data, f"{self.source}: scenario"), data
        path = self._base_path(base_dir)
        if path.suffix.lower() != ".toml" and not path.exists():
            raise ScenarioError(f"{self.source}: scenario: {spec!r} is not a built-in scenario "
                                f"({', '.join(scenarios.NAMES)}) nor a .toml file")
        try:
            base = load_scenario(path)
        except ScenarioError as err:
            raise ScenarioError([f"{self.source}: scenario: {p}" for p in err.problems]) from None
        return base, None

    def _column_kind(self, path: str) -> str:
        """The results column's type: ``float``, ``int`` or ``string`` (vectors as TOML text)."""
        kind = _key_kind(path, self.is_fleet)
        if kind in ("float", "int", "string"):
            return kind
        if kind in ("number_or_vector", "number_or_auto"):
            values = (self.grid[path] if path in self.grid else
                      self.random[path][1] if self.random[path][0] == "choice" else [0.0])
            if all(_is_number(v) for v in values):
                return "float"
            return "string" if kind == "number_or_auto" else "toml"
        return "toml"

    def base_data_with(self, settings) -> dict[str, Any]:
        """The base scenario's file contents with ``settings`` (``(key path, value)`` pairs)
        applied, not checked: a fleet's as its file gives them (its generator kept), one
        vehicle's as :func:`~dipolarnav.scenarios._file.scenario_to_data` writes them (for
        :func:`~dipolarnav.experiments._sweep_folder.resolved_design_hash`)."""
        return apply_overrides(self._base_data, settings)

    def __getstate__(self) -> dict[str, Any]:
        # The grid's points are rebuilt from the grid when unpickled: a pickle of a design
        # names no private class (dipolarnav._public).
        return {k: v for k, v in self.__dict__.items() if k != "points"}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self.points = GridPoints(self.grid)

    # -- the runs -----------------------------------------------------------------------
    @property
    def design_hash(self) -> str:
        """SHA-256 of the canonical design (everything that decides the runs' scenarios and
        their numbering, the base scenario included; not the description or comments)."""
        canonical = {
            "format": 1, "name": self.name, "seed": self.seed, "replicates": self.replicates,
            "chunk_size": self.chunk_size, "set": list(self.set.items()),
            "grid": list(self.grid.items()),
            "random": [[k, d, a] for k, (d, a) in self.random.items()],
            "random_world": None if self.random_world is None else sorted(self.random_world.items()),
            "random_start": None if self.random_start is None else sorted(self.random_start.items()),
            "base": self._base_data,
        }
        if self.is_fleet:  # only then: the hashes of one vehicle's sweeps stay what they were
            canonical["random_fleet"] = self.random_fleet
        text = json.dumps(plain(canonical), separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(text.encode()).hexdigest()

    def column_kinds(self) -> dict[str, str]:
        """``{parameter: "float" | "int" | "string" | "toml"}`` (``toml``: a string column
        holding the value's TOML form)."""
        return dict(self._kinds)

    def chunk_runs(self, chunk: int) -> range:
        """The run ids of chunk ``chunk``."""
        return range(chunk * self.chunk_size, min((chunk + 1) * self.chunk_size, self.n_runs))

    def replicate_seed(self, replicate: int) -> int:
        """The seed of a replicate's world and start (a uint32)."""
        return int(np.random.SeedSequence([self.seed, replicate]).generate_state(1)[0])

    def run_info(self, run: int) -> RunInfo:
        """Point, replicate, seed and parameter values of run ``run``.

        Raises
        ------
        ScenarioError
            If ``run`` is not a run of this sweep.
        """
        if not _is_int(run) or not 0 <= run < self.n_runs:
            raise ScenarioError(f"run {run!r}: the sweep {self.name!r} has runs 0 to "
                                f"{self.n_runs - 1}")
        replicate, point = divmod(run, self.n_points)
        values = dict(self.points[point])
        if self.random:
            rng = np.random.default_rng([self.seed, replicate, point, 2])
            for path, (dist, args) in self.random.items():
                if dist == "uniform":
                    v = float(rng.uniform(args[0], args[1]))
                elif dist == "log_uniform":
                    v = float(math.exp(rng.uniform(math.log(args[0]), math.log(args[1]))))
                elif dist == "integers":
                    v = int(rng.integers(args[0], args[1], endpoint=True))
                else:
                    v = args[int(rng.integers(len(args)))]
                values[path] = (_convert(_key_kind(path, self.is_fleet), v) if dist != "choice"
                                else v)
        return RunInfo(run, point, replicate, self.replicate_seed(replicate), values)

    def scenario_for(self, run: int | RunInfo) -> Scenario:
        """The scenario of a run, named ``f"{name}-run{run}"``.

        Raises
        ------
        ScenarioError
            If it cannot be built (an invalid value, a world whose obstacles do not fit, a
            start not in free space): one line per problem naming the run and the key.
        """
        built = self._built.pop(run.run if isinstance(run, RunInfo) else run, None)
        if built is not None:
            return built
        info = run if isinstance(run, RunInfo) else self.run_info(run)
        where = f"{self.source}: run {info.run} (point {info.point}, replicate {info.replicate})"
        if self.is_fleet:
            return self._fleet_for(info, where)
        values = {**self.set, **info.values}
        try:
            if self._random_scenario_keys or info.point not in self._point_cache:
                overrides = [(p, v) for p, v in values.items()
                             if not p.startswith(tuple(_GENERATORS))]
                scenario = self._build(overrides)
                if not self._random_scenario_keys:
                    self._point_cache[info.point] = scenario
            else:
                scenario = self._point_cache[info.point]
        except ScenarioError as err:
            raise ScenarioError([f"{where}: {p.removeprefix(': ')}" for p in err.problems]) from None
        changes: dict[str, Any] = {}
        for table in _GENERATORS:
            if getattr(self, table) is None:
                continue
            options = dict(getattr(self, table))
            options.update({p.partition(".")[2]: v for p, v in values.items()
                            if p.startswith(f"{table}.")})
            try:
                if table == "random_world":
                    changes["world"] = worlds.random_world(
                        info.seed, vehicle_radius=scenario.vehicle_radius, goal=scenario.goal,
                        **options)
                else:
                    changes["start"] = worlds.random_start(
                        info.seed, changes.get("world", scenario.world),
                        vehicle_radius=scenario.vehicle_radius, goal=scenario.goal, **options)
            except ScenarioError as err:
                raise ScenarioError([f"{where}: {table}.{p}" for p in err.problems]) from None
        try:
            return scenario.replace(
                name=f"{self.name}-run{info.run}",
                description=(f"sweep {self.name}: run {info.run}, point {info.point}, "
                             f"replicate {info.replicate}, seed {info.seed}"), **changes)
        except ScenarioError as err:
            raise ScenarioError([f"{where}: {p}" for p in err.problems]) from None

    def _fleet_for(self, info: RunInfo, where: str):
        """The fleet of a run: the base fleet file with the run's settings applied."""
        named = [("name", f"{self.name}-run{info.run}"),
                 ("description", f"sweep {self.name}: run {info.run}, point {info.point}, "
                                 f"replicate {info.replicate}, seed {info.seed}")]
        try:  # named in the data, not by replace(): a fleet is checked once
            return self._build([*self.fleet_settings(info), *named])
        except ScenarioError as err:
            raise ScenarioError([f"{where}: {p.removeprefix(': ')}" for p in err.problems]) from None

    @property
    def replicates_differ(self) -> bool:
        """Whether the replicates of a design point have different scenarios (a random world,
        start or [random] value); if not, they differ only by name and seed."""
        return (bool(self.random) or self.random_world is not None
                or self.random_start is not None or self.random_fleet)

    def check_runs(self, runs=None, *, progress: bool | None = None) -> None:
        """Build the runs' scenarios (those of ``runs``, or the first
        :data:`_CHECKED_RUNS`), so that a bad value fails before any simulation.

        When the replicates of a point do not differ (:attr:`replicates_differ` is false),
        one replicate of each point is built: the others are the same scenario under another
        name. Otherwise the runs in order. Of a larger design the first 2000 are built (about
        a second): every value and range was checked once as the design was read, and the
        other runs are built chunk by chunk as the sweep runs them (a run that cannot be
        built then stops the sweep, naming it). A progress bar on stderr for more than
        1000 runs (``progress``: ``None`` on a terminal, or ``True``/``False``).
        :attr:`runs_checked` is the number of runs built, :attr:`runs_to_check` of them all.

        Raises
        ------
        ScenarioError
            Naming every run that cannot be built (the first few lines, then a count).
        """
        # Problems by their text without the run: one that every failing run shares (a
        # generator that cannot place its obstacles, say) is one line with a count.
        by_text: dict[str, list[tuple[str, str]]] = {}
        failed = 0
        if runs is None:
            self.runs_to_check = self.n_runs if self.replicates_differ else self.n_points
            runs = range(min(self.runs_to_check, _CHECKED_RUNS))
        else:
            self.runs_to_check = len(runs)
        self.runs_checked = len(runs)
        keep = len(runs) <= _CACHED_RUNS
        show = (len(runs) > _PROGRESS_RUNS and sys.stderr.isatty()) if progress is None \
            else bool(progress)
        bar = (ProgressBar(len(runs), f"sweep {self.name}: building the scenarios of "
                                      f"{len(runs)} runs", unit="runs") if show else None)
        try:
            for n, run in enumerate(runs):
                try:
                    scenario = self.scenario_for(run)
                    if keep:
                        self._built[int(run)] = scenario
                except ScenarioError as err:
                    failed += 1
                    for problem in err.problems:
                        where, _, text = problem.partition("): ")
                        # Alike: the same but for its numbers ("obstacle 3 of 5", "2 of 5").
                        alike = re.sub(r"[-+]?\d[\d.e+-]*", "#", text)
                        by_text.setdefault(alike, []).append((where + ")", text))
                if bar is not None and n % 256 == 0:
                    bar.update(n)
        finally:
            if bar is not None:
                bar.close(len(runs))
        if not failed:
            return
        problems: list[str] = []
        for found in itertools.islice(by_text.values(), _MAX_REPORTED):
            where, text = found[0]
            others = [re.search(r"run (\d+) \(", w).group(1) for w, _ in found[1:]]
            if not others:
                more = ""
            elif len(found) == len(runs):
                more = f" and {len(others)} more runs like it (every run)"
            elif len(others) <= _MAX_REPORTED:
                more = f" and run{'s' if len(others) > 1 else ''} {', '.join(others)} like it"
            else:
                more = (f" and {len(others)} more runs like it ({', '.join(others[:5])}, ..., "
                        f"{others[-1]})")
            problems.append(f"{where}{more}: {text}")
        if len(by_text) > _MAX_REPORTED:
            problems.append(f"{self.source}: ... and {len(by_text) - _MAX_REPORTED} more "
                            f"problems; {failed} of {len(runs)} runs cannot be built")
        raise ScenarioError(problems)

    def column_value(self, parameter: str, value: Any) -> Any:
        """A parameter value as stored in the results table (vectors as TOML text)."""
        kind = self._kinds[parameter]
        if kind == "float":
            return float(value)
        if kind == "int":
            return int(value)
        if kind == "string":
            return str(value)
        return toml_value(value)


class GridPoints(Sequence):
    """The design points of a grid, in ``itertools.product`` order (the last key varies
    fastest), computed from their index: a grid of many keys is never materialised."""

    def __init__(self, grid: dict[str, list]):
        self._keys = list(grid)
        self._values = [list(v) for v in grid.values()]
        self._len = math.prod(len(v) for v in self._values)

    def __len__(self) -> int:
        return self._len

    def __getitem__(self, index):
        if isinstance(index, slice):
            return [self[i] for i in range(*index.indices(self._len))]
        if index < 0:
            index += self._len
        if not 0 <= index < self._len:
            raise IndexError(index)
        point = {}
        for key, values in zip(reversed(self._keys), reversed(self._values), strict=True):
            index, i = divmod(index, len(values))
            point[key] = values[i]
        return {key: point[key] for key in self._keys}


def _read(path: Path) -> str:
    from ..scenarios._format import read_text_file  # a regular file, of a bounded size

    return read_text_file(path)
