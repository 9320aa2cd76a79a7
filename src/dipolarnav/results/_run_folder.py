"""A finished run's folder, one vehicle's or a fleet's: ``trajectory.csv``, ``summary.json``,
``scenario.toml`` (and ``trajectory.parquet``, figures, a viewer).

``dipolarnav run`` writes the data files (:func:`write_run_folder`, from the result's
:meth:`~dipolarnav.Trajectory.to_csv`, ``to_parquet`` and ``to_json`` and
:func:`~dipolarnav.scenario_to_toml`); :func:`read_run` turns them back into the result, so
that anything drawn from a run in memory (figures, the HTML viewer) can be drawn again from
the folder. One reader for N vehicles, one vehicle the N = 1 case: what tells a fleet's
files from one vehicle's (the columns of ``trajectory.csv``, the keys of ``summary.json``,
the result built) is data, a :class:`RunLayout`, that each result's module defines
(:data:`dipolarnav.results._trajectory.RUN_LAYOUT`, :data:`dipolarnav.results._fleet_run.RUN_LAYOUT`);
:func:`dipolarnav.load_run` picks it by the kind of ``scenario.toml``. This module imports no
result (nothing of fleets): it holds the folder's names, columns, checks and readers.
"""

from __future__ import annotations

import csv
import enum
import json
import math
import tomllib
from collections.abc import Callable
from dataclasses import dataclass
from dataclasses import field as _field
from pathlib import Path
from typing import Any

import numpy as np

from .._errors import DipolarNavError
from ..figures._scene import FLEET_FIGURES, IMAGE_FORMATS, RUN_FIGURES

__all__ = ["FLEET_FIGURES", "FLEET_TRAJECTORY_COLUMNS", "IMAGE_FORMATS", "RUN_FIGURES",
           "RUN_FILES", "RUN_OUTPUTS", "TRAJECTORY_COLUMNS", "RunLayout", "check_run_folder",
           "clear_run_outputs", "prepare_run_folder", "read_csv_rows", "read_run",
           "read_samples", "read_summary", "write_run_folder"]

#: The files of a run folder that :func:`load_run` needs (a fleet's as well; its
#: ``trajectory.parquet`` is not read).
RUN_FILES = ("trajectory.csv", "summary.json", "scenario.toml")

#: The data files :func:`write_run_folder` writes, in the order ``run`` names them.
_DATA_FILES = ("trajectory.csv", "trajectory.parquet", "summary.json", "scenario.toml")

#: Every file ``dipolarnav run`` may write into its folder (for one vehicle or a fleet): a new
#: run clears them all first, so that none of a previous run's is left beside the new ones (a
#: viewer of another run).
RUN_OUTPUTS = (*RUN_FILES, "viewer.html", "trajectory.parquet",
               *(f"{name}.{ext}" for name in (*RUN_FIGURES, *FLEET_FIGURES)
                 for ext in IMAGE_FORMATS))

#: The columns of one vehicle's ``trajectory.csv``, in order (as :meth:`Trajectory.to_csv`
#: writes them): one row per sample.
TRAJECTORY_COLUMNS = ("t", "x", "y", "z", "bank", "elevation", "azimuth", "u", "w1", "w2", "w3",
                      "potential", "clearance", "nearest", "yaw_rate")
#: The columns of a fleet's ``trajectory.csv``, in order (as :meth:`Trajectory.to_csv` of a fleet
#: writes them): one row per sample and vehicle, the vehicles of a sample in order.
FLEET_TRAJECTORY_COLUMNS = ("t", "vehicle", "active", "x", "y", "z", "bank", "elevation",
                            "azimuth", "u", "w1", "w2", "w3", "potential")


@dataclass(frozen=True)
class RunLayout:
    """How one kind of result lies in its run folder: what the one reader (:func:`read_run`)
    needs to know of it, as data.

    Attributes
    ----------
    columns : tuple of str
        The header of ``trajectory.csv``. With a ``vehicle`` column, one row per sample and
        vehicle (the vehicles of a sample in order, ``0`` to ``n - 1``); one vehicle's has none.
    integers, flags : tuple of str
        The columns read as integers, and as booleans (written 0 or 1); the others are floats.
    ending : tuple of (str, type of Enum)
        The key of ``summary.json`` that says how the run ended, and the enum of its values.
    vehicle_status : type of Enum, optional
        A fleet's: ``summary.json`` also says ``n`` and lists ``vehicles``, one object per
        vehicle with a ``status`` of this enum.
    infinite_if_null : dict of str to float
        Metrics (the run's and each vehicle's) that are an infinity in memory and null in
        JSON, and which infinity: ``min_separation`` inf when no pair came within the
        sensing radius, ``max_potential_increase`` -inf when no step was compared.
    build : callable
        ``build(columns, summary, scenario)``: the result, from :func:`read_samples`'s
        columns, :func:`read_summary`'s checked summary and the scenario.
    """

    columns: tuple[str, ...]
    ending: tuple[str, type[enum.Enum]]
    build: Callable[[dict[str, np.ndarray], dict[str, Any], Any], Any]
    integers: tuple[str, ...] = ()
    flags: tuple[str, ...] = ()
    vehicle_status: type[enum.Enum] | None = None
    infinite_if_null: dict[str, float] = _field(default_factory=dict)


def read_run(folder: str | Path, scenario: Any, layout: RunLayout) -> Any:
    """The result of a finished run from its folder and its scenario (``scenario.toml``'s):
    ``trajectory.csv`` by :func:`read_samples`, ``summary.json`` by :func:`read_summary`,
    built by ``layout.build``.

    A scenario with ``n`` vehicles (a fleet) gives ``n`` per sample; one without, one.

    Raises
    ------
    DipolarNavError
        One line naming the file and the problem, as :func:`read_samples` and
        :func:`read_summary` say.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from dipolarnav import fleet
    >>> from dipolarnav.results._fleet_run import RUN_LAYOUT
    >>> traj = fleet.simulate_fleet(fleet.antipodal(4, 30.0), duration=0.5, engine="reference")
    >>> folder = Path(tempfile.mkdtemp())
    >>> _ = traj.to_csv(folder / "trajectory.csv"), traj.to_json(folder / "summary.json")
    >>> again = read_run(folder, traj.scenario, RUN_LAYOUT)
    >>> bool((again.states == traj.states).all()), again.outcome, again.n
    (True, <FleetOutcome.TIMEOUT: 'timeout'>, 4)
    """
    folder = Path(folder)
    n = getattr(scenario, "n", 1)  # one vehicle: the N = 1 case
    columns = read_samples(folder / "trajectory.csv", layout, n)
    summary = read_summary(folder / "summary.json", layout, n)
    return layout.build(columns, summary, scenario)


def read_csv_rows(path: Path, columns: tuple[str, ...]) -> list[list[str]]:
    """The rows of ``path`` after its header, each with one field per column.

    Raises
    ------
    DipolarNavError
        One line naming the file: it does not exist or cannot be read, its header is not
        ``columns``, it has no rows after the header, or a row has the wrong number of fields.
    """
    try:
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise DipolarNavError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise DipolarNavError(f"{path}: cannot be read ({err})") from None
    if not rows or tuple(rows[0]) != columns:
        got = ",".join(rows[0]) if rows else "an empty file"
        raise DipolarNavError(f"{path}: header must be {','.join(columns)}, got {got}")
    body = rows[1:]
    if not body:
        raise DipolarNavError(f"{path}: no samples after the header")
    for r, row in enumerate(body):
        if len(row) != len(columns):
            raise DipolarNavError(f"{path}: line {r + 2}: {len(row)} fields, expected "
                                  f"{len(columns)}")
    return body


def read_samples(path: str | Path, layout: RunLayout, n: int = 1) -> dict[str, np.ndarray]:
    """Read a ``trajectory.csv`` of ``n`` vehicles into one array per column.

    Parameters
    ----------
    path : str or Path
    layout : RunLayout
        Its columns, and which are integers and flags.
    n : int
        The number of vehicles (its scenario's; 1 for one vehicle).

    Returns
    -------
    dict
        ``{column: ndarray of shape (T, n)}`` for every column of the layout (its
        ``integers`` as int64, its ``flags`` as booleans, the others as floats), ``T`` the
        number of samples.

    Raises
    ------
    DipolarNavError
        One line naming the file and the problem: it cannot be read; its header is not the
        expected one; it has no rows; a row has the wrong number of fields or a field that is
        not a number; the number of rows is not a multiple of ``n``; a ``vehicle`` is out of
        order (the rows of a sample hold vehicles ``0`` to ``n - 1``, in order); a flag is
        not 0 or 1; the rows of a sample do not share its time.
    """
    path = Path(path)
    names = layout.columns
    body = read_csv_rows(path, names)
    if len(body) % n:
        raise DipolarNavError(f"{path}: {len(body)} rows after the header, not a whole number "
                              f"of samples of {n} vehicles (one row per sample and vehicle; "
                              f"scenario.toml has {n})")
    try:
        values = np.array(body, dtype=float)
    except ValueError:
        for r, row in enumerate(body):
            for name, field in zip(names, row, strict=True):
                try:
                    float(field)
                except ValueError:
                    raise DipolarNavError(f"{path}: line {r + 2}: {name} {field!r} is not a "
                                          f"number") from None
        raise  # pragma: no cover (numpy refused what float() reads)
    samples = len(body) // n
    if "vehicle" in names:
        vehicle = values[:, names.index("vehicle")]
        expected = np.tile(np.arange(n), samples)
        wrong = np.flatnonzero(vehicle != expected)
        if len(wrong):
            r = int(wrong[0])
            raise DipolarNavError(f"{path}: line {r + 2}: vehicle {_number(vehicle[r])}, "
                                  f"expected {expected[r]} (the rows of a sample hold vehicles "
                                  f"0 to {n - 1}, in order)")
    for name in layout.flags:
        flag = values[:, names.index(name)]
        wrong = np.flatnonzero((flag != 0) & (flag != 1))
        if len(wrong):
            r = int(wrong[0])
            raise DipolarNavError(f"{path}: line {r + 2}: {name} must be 0 or 1, got "
                                  f"{_number(flag[r])}")
    t = values[:, 0].reshape(samples, n)
    differs = t != t[:, :1]
    differs[:, 0] = False  # a sample's first row sets its time (even NaN)
    wrong = np.flatnonzero(differs)
    if len(wrong):
        r = int(wrong[0])
        first = r - r % n
        raise DipolarNavError(f"{path}: line {r + 2}: t {float(t.flat[r])!r} differs from its "
                              f"sample's t {float(t.flat[first])!r} (line {first + 2})")
    columns = {name: values[:, i].reshape(samples, n) for i, name in enumerate(names)}
    for name in layout.integers:
        columns[name] = columns[name].astype(np.int64)
    for name in layout.flags:
        columns[name] = columns[name] == 1
    return columns


def _number(value: float) -> str:
    return str(int(value)) if math.isfinite(value) and value == int(value) else repr(float(value))


def read_summary(path: str | Path, layout: RunLayout, n: int = 1) -> dict[str, Any]:
    """Read and check a ``summary.json`` of ``n`` vehicles.

    Returns
    -------
    dict
        Its metrics, non-finite numbers as ``None`` and then the layout's
        ``infinite_if_null`` nulls as their infinities (for a fleet, in each of its
        ``vehicles`` too).

    Raises
    ------
    DipolarNavError
        One line naming the file and the problem: it cannot be read, is not a JSON object,
        or its ending (one vehicle's ``status``, a fleet's ``outcome``) is not one of the
        layout's; for a fleet, an ``n`` other than ``n``, or not one ``vehicles`` entry with
        a known ``status`` per vehicle.
    """
    path = Path(path)
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DipolarNavError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise DipolarNavError(f"{path}: cannot be read ({err})") from None
    except json.JSONDecodeError as err:
        raise DipolarNavError(f"{path}: not valid JSON: {err}") from None
    fleet = layout.vehicle_status is not None
    if not isinstance(summary, dict):
        what = "the fleet's metrics" if fleet else "metrics"
        raise DipolarNavError(f"{path}: must hold a JSON object of {what}")
    _check_value(path, layout.ending[0], summary.get(layout.ending[0]), layout.ending[1])
    if not fleet:
        return _restore(summary, layout.infinite_if_null)
    if "n" in summary and summary["n"] != n:
        raise DipolarNavError(f"{path}: n is {summary['n']!r}, but scenario.toml has {n} "
                              f"vehicles")
    vehicles = summary.get("vehicles")
    if not isinstance(vehicles, list) or len(vehicles) != n \
            or not all(isinstance(v, dict) for v in vehicles):
        got = (f"a list of {len(vehicles)}" if isinstance(vehicles, list)
               else "none" if vehicles is None else type(vehicles).__name__)
        raise DipolarNavError(f"{path}: vehicles must be a list of {n} objects (one per vehicle "
                              f"of scenario.toml), got {got}")
    for i, v in enumerate(vehicles):
        _check_value(path, f"vehicles[{i}].status", v.get("status"), layout.vehicle_status)
    return {**_restore(summary, layout.infinite_if_null),
            "vehicles": [_restore(v, layout.infinite_if_null) for v in vehicles]}


def _check_value(path: Path, key: str, value: Any, kind: type[enum.Enum]) -> None:
    try:
        kind(value)
    except ValueError:
        names = ", ".join(str(e.value) for e in kind)
        raise DipolarNavError(f"{path}: {key} must be one of {names}, got {value!r}") from None


def _restore(metrics: dict[str, Any], infinite_if_null: dict[str, float]) -> dict[str, Any]:
    """The metrics in memory: JSON holds no non-finite number (a hand-edited NaN is ``None``,
    as the writer writes it), and a null of ``infinite_if_null`` is its infinity, as it was
    before it was written."""
    out = {k: (None if isinstance(v, float) and not math.isfinite(v) else v)
           for k, v in metrics.items()}
    for key, infinity in infinite_if_null.items():
        if key in out and out[key] is None:
            out[key] = infinity
    return out


def write_run_folder(traj: Any, directory: str | Path, scenario_toml: str) -> list[str]:
    """Write a finished run's data files into ``directory`` (checked by
    :func:`prepare_run_folder`), after clearing every file of :data:`RUN_OUTPUTS` there, so
    that none of a previous run's is left beside these.

    Parameters
    ----------
    traj : Trajectory
        Writes ``trajectory.csv``, ``trajectory.parquet`` and ``summary.json`` (its
        ``to_csv``, ``to_parquet`` and ``to_json``).
    directory : str or Path
    scenario_toml : str
        The text of ``scenario.toml`` (:func:`~dipolarnav.scenario_to_toml` of its scenario).

    Returns
    -------
    list of str
        The names of the files written.
    """
    folder = Path(directory)
    clear_run_outputs(folder)
    traj.to_csv(folder / "trajectory.csv")
    traj.to_parquet(folder / "trajectory.parquet")
    traj.to_json(folder / "summary.json")
    (folder / "scenario.toml").write_text(scenario_toml)
    return list(_DATA_FILES)


def check_run_folder(directory: str | Path) -> Path:
    """``directory`` as a :class:`~pathlib.Path`, if it is a folder holding every one of
    :data:`RUN_FILES`.

    Raises
    ------
    DipolarNavError
        One line naming the folder and what is missing.
    """
    from ..model._limits import check_path

    folder = check_path(directory, "directory")
    if not folder.is_dir():
        raise DipolarNavError(f"{folder}: no such folder (expected the output folder of "
                              f"'dipolarnav run')")
    missing = [name for name in RUN_FILES if not (folder / name).is_file()]
    if missing:
        raise DipolarNavError(f"{folder}: not a complete run folder: missing {', '.join(missing)} "
                              f"(written by 'dipolarnav run')")
    return folder


def _belongs(name: str) -> bool:
    """A file that a run folder may hold: a run's output, a field picture, an animation, or
    a hidden file (``.gitignore`` beside a committed run, ``.DS_Store``): never a result."""
    if name in RUN_OUTPUTS or name.startswith("."):
        return True
    return name.startswith("field-") or name.endswith((".gif", ".mp4"))


def prepare_run_folder(directory: str | Path, scenario_name: str, *, force: bool = False) -> Path:
    """Make sure a run of ``scenario_name`` may write into ``directory`` (created if missing).

    A folder is accepted when it is new or empty, or holds a run of the same scenario (its
    ``scenario.toml`` has that name) and nothing but what runs, ``dipolarnav field`` and
    animations write; then the run replaces it (:func:`clear_run_outputs`). Anything else is
    refused, unless ``force``: then the run's own files are replaced and the others kept.

    Raises
    ------
    DipolarNavError
        One line: the folder holds another run's results or other files (``--force`` to write
        there anyway), is not a folder, or cannot be created.
    """
    folder = Path(directory)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        names = sorted(p.name for p in folder.iterdir())
    except FileExistsError:
        raise DipolarNavError(f"--out {folder}: exists and is not a folder") from None
    except OSError as err:
        raise DipolarNavError(f"--out {folder}: cannot write there ({err.strerror})") from None
    if force or not names:
        return folder
    foreign = [n for n in names if not _belongs(n)]
    if foreign:
        more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
        raise DipolarNavError(f"--out {folder}: holds files that 'dipolarnav run' does not write "
                              f"({foreign[0]!r}{more}); choose another folder, or pass --force "
                              f"to write there anyway")
    if not any(n in RUN_OUTPUTS for n in names):
        return folder  # only field pictures or animations
    previous = _scenario_name(folder / "scenario.toml")
    if previous != scenario_name:
        which = (f"scenario {previous!r}" if previous is not None
                 else "no readable scenario.toml says which")
        raise DipolarNavError(f"--out {folder}: holds the results of another run ({which}); "
                              f"choose another folder, or pass --force to replace them")
    return folder


def _scenario_name(path: Path) -> str | None:
    try:
        name = tomllib.loads(path.read_text(encoding="utf-8")).get("name")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return None
    return name if isinstance(name, str) else None


def clear_run_outputs(directory: str | Path) -> list[str]:
    """Delete the files of :data:`RUN_OUTPUTS` in ``directory``, and no other; their names."""
    folder = Path(directory)
    removed = []
    for name in RUN_OUTPUTS:
        path = folder / name
        if path.is_file():
            path.unlink()
            removed.append(name)
    return removed
