"""A finished run read back from its folder: ``trajectory.csv``, ``summary.json``, ``scenario.toml``.

``dipolarnav run`` writes these three files (see :meth:`Trajectory.to_csv`,
:meth:`Trajectory.to_json` and :func:`scenario_to_toml`); :func:`load_run` turns them back into a
:class:`Trajectory`, so that anything drawn from a run in memory (figures, the HTML viewer) can
be drawn again from the folder.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from ._errors import DipolarNavError
from ._scenario_file import load_scenario
from ._trajectory import Status, Trajectory

__all__ = ["RUN_FILES", "RUN_FIGURES", "IMAGE_FORMATS", "TRAJECTORY_COLUMNS", "load_run",
           "read_trajectory_csv"]

#: The files of a run folder that :func:`load_run` needs.
RUN_FILES = ("trajectory.csv", "summary.json", "scenario.toml")
#: The figures ``run`` writes beside them (``NAME.png``, or ``.pdf``/``.svg`` with ``--format``;
#: drawn by :func:`dipolarnav.plotting.run_figures`).
RUN_FIGURES = ("trajectory", "history", "rates", "potential")
#: The image formats of those figures (``run --format``).
IMAGE_FORMATS = ("png", "pdf", "svg")

#: The columns of ``trajectory.csv``, in order (as :meth:`Trajectory.to_csv` writes them).
TRAJECTORY_COLUMNS = ("t", "x", "y", "z", "bank", "elevation", "azimuth", "u", "w1", "w2", "w3",
                      "potential", "clearance", "nearest", "yaw_rate")


def read_trajectory_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a ``trajectory.csv`` into one array per column.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    dict
        ``{column: ndarray of shape (n,)}`` for every name of :data:`TRAJECTORY_COLUMNS`
        (``nearest`` as integers, the others as floats).

    Raises
    ------
    DipolarNavError
        If the file cannot be read, its header is not the expected one, a row has the wrong
        number of fields or a field is not a number, or it has no rows.
    """
    path = Path(path)
    try:
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise DipolarNavError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise DipolarNavError(f"{path}: cannot be read ({err})") from None
    if not rows or tuple(rows[0]) != TRAJECTORY_COLUMNS:
        got = ",".join(rows[0]) if rows else "an empty file"
        raise DipolarNavError(f"{path}: header must be {','.join(TRAJECTORY_COLUMNS)}, got {got}")
    if len(rows) < 2:
        raise DipolarNavError(f"{path}: no samples after the header")
    values = np.empty((len(rows) - 1, len(TRAJECTORY_COLUMNS)))
    for n, row in enumerate(rows[1:]):
        if len(row) != len(TRAJECTORY_COLUMNS):
            raise DipolarNavError(f"{path}: line {n + 2}: {len(row)} fields, expected "
                                  f"{len(TRAJECTORY_COLUMNS)}")
        try:
            values[n] = [float(v) for v in row]
        except ValueError:
            raise DipolarNavError(f"{path}: line {n + 2}: a field is not a number") from None
    columns = {name: values[:, i] for i, name in enumerate(TRAJECTORY_COLUMNS)}
    columns["nearest"] = columns["nearest"].astype(int)
    return columns


def load_run(directory: str | Path) -> Trajectory:
    """The :class:`Trajectory` of a finished run, rebuilt from the folder ``run`` wrote.

    Parameters
    ----------
    directory : str or Path
        A folder holding ``trajectory.csv``, ``summary.json`` and ``scenario.toml``.

    Returns
    -------
    Trajectory
        The recorded samples (as many as the run recorded), the status and metrics of
        ``summary.json`` (non-finite numbers there are ``None``) and the scenario of
        ``scenario.toml``.

    Raises
    ------
    DipolarNavError
        If the folder does not exist, lacks one of :data:`RUN_FILES`, or one of them is
        malformed (one line naming the file and the problem; a bad ``scenario.toml`` raises
        :class:`ScenarioError`, one line per problem).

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
    """
    folder = Path(directory)
    if not folder.is_dir():
        raise DipolarNavError(f"{folder}: no such folder (expected the output folder of "
                              f"'dipolarnav run')")
    missing = [name for name in RUN_FILES if not (folder / name).is_file()]
    if missing:
        raise DipolarNavError(f"{folder}: not a complete run folder: missing {', '.join(missing)} "
                              f"(written by 'dipolarnav run')")
    columns = read_trajectory_csv(folder / "trajectory.csv")
    summary_path = folder / "summary.json"
    try:
        metrics = json.loads(summary_path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as err:
        raise DipolarNavError(f"{summary_path}: cannot be read ({err})") from None
    except json.JSONDecodeError as err:
        raise DipolarNavError(f"{summary_path}: not valid JSON: {err}") from None
    if not isinstance(metrics, dict):
        raise DipolarNavError(f"{summary_path}: must hold a JSON object of metrics")
    try:
        status = Status(metrics.get("status"))
    except ValueError:
        names = ", ".join(s.value for s in Status)
        raise DipolarNavError(f"{summary_path}: status must be one of {names}, got "
                              f"{metrics.get('status')!r}") from None
    scenario = load_scenario(folder / "scenario.toml")
    return Trajectory(
        t=columns["t"],
        states=np.column_stack([columns[k] for k in TRAJECTORY_COLUMNS[1:7]]),
        commands=np.column_stack([columns[k] for k in ("u", "w1", "w2", "w3")]),
        potential=columns["potential"],
        clearance=columns["clearance"],
        nearest=columns["nearest"],
        yaw_rate=columns["yaw_rate"],
        status=status,
        metrics={k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                 for k, v in metrics.items()},
        scenario=scenario,
    )
