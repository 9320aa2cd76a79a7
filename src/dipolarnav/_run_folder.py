"""A finished run's folder: ``trajectory.csv``, ``summary.json``, ``scenario.toml``.

``dipolarnav run`` writes these three files (see :meth:`Trajectory.to_csv`,
:meth:`Trajectory.to_json` and :func:`scenario_to_toml`); :func:`load_single_run` turns one
vehicle's back into a :class:`Trajectory`, so that anything drawn from a run in memory
(figures, the HTML viewer) can be drawn again from the folder. :func:`dipolarnav.load_run`
(:mod:`dipolarnav._files`, with :func:`~dipolarnav._files.load_single_run`) reads either kind
of folder: a fleet's (its ``scenario.toml`` a fleet file) by
:func:`dipolarnav.fleet._run_folder.load_fleet_run`. This module holds the folder's names,
columns and checks; it knows nothing of fleets beyond the names of their files.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from ._csv_file import read_csv_rows
from ._errors import DipolarNavError

__all__ = ["FLEET_FIGURES", "IMAGE_FORMATS", "RUN_FIGURES", "RUN_FILES", "RUN_OUTPUTS", "TRAJECTORY_COLUMNS",
           "check_run_folder", "clear_run_outputs", "prepare_run_folder",
           "read_trajectory_csv"]

#: The files of a run folder that :func:`load_run` needs (a fleet's as well; its
#: ``trajectory.parquet`` is not read).
RUN_FILES = ("trajectory.csv", "summary.json", "scenario.toml")
#: The figures ``run`` writes beside them (``NAME.png``, or ``.pdf``/``.svg`` with ``--format``;
#: drawn by :func:`dipolarnav.plotting.run_figures`).
RUN_FIGURES = ("trajectory", "history", "rates", "potential")
#: The image formats of those figures (``run --format``).
IMAGE_FORMATS = ("png", "pdf", "svg")

#: The figures ``run`` writes for a fleet (drawn by
#: :func:`dipolarnav.fleet._figures.fleet_figures`), beside ``trajectory.parquet``.
FLEET_FIGURES = ("paths", "separation")

#: Every file ``dipolarnav run`` may write into its folder (for one vehicle or a fleet): a new
#: run clears them all first, so that none of a previous run's is left beside the new ones (a
#: viewer of another run).
RUN_OUTPUTS = (*RUN_FILES, "viewer.html", "trajectory.parquet",
               *(f"{name}.{ext}" for name in (*RUN_FIGURES, *FLEET_FIGURES)
                 for ext in IMAGE_FORMATS))

#: Also at home in a run folder, and kept: ``dipolarnav field``'s pictures (its default folder
#: is the run's) and animations (``run --animate``).
_KEPT_SUFFIXES = (".png", ".pdf", ".svg", ".gif", ".mp4")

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
    body = read_csv_rows(path, TRAJECTORY_COLUMNS)
    values = np.empty((len(body), len(TRAJECTORY_COLUMNS)))
    for n, row in enumerate(body):
        try:
            values[n] = [float(v) for v in row]
        except ValueError:
            raise DipolarNavError(f"{path}: line {n + 2}: a field is not a number") from None
    columns = {name: values[:, i] for i, name in enumerate(TRAJECTORY_COLUMNS)}
    columns["nearest"] = columns["nearest"].astype(int)
    return columns


def check_run_folder(directory: str | Path) -> Path:
    """``directory`` as a :class:`~pathlib.Path`, if it is a folder holding every one of
    :data:`RUN_FILES`.

    Raises
    ------
    DipolarNavError
        One line naming the folder and what is missing.
    """
    from ._limits import check_path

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
