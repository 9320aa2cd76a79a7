"""A finished fleet run read back from its folder: ``trajectory.csv``, ``summary.json``, and
the fleet of ``scenario.toml``.

``dipolarnav run FLEET.toml`` writes these files (:meth:`FleetTrajectory.to_csv`,
:meth:`FleetTrajectory.to_json`, :func:`~dipolarnav.scenario_to_toml`); :func:`load_fleet_run`
turns them back into a :class:`FleetTrajectory`. :func:`dipolarnav.load_run` calls it for a
folder whose ``scenario.toml`` is a fleet file (it reads the scenario, this module the rest:
nothing here imports the single-vehicle reader).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from .._csv_file import read_csv_rows
from .._errors import DipolarNavError
from .._trajectory import Status
from ._scenario import FleetScenario
from ._trajectory import FleetOutcome, FleetTrajectory

__all__ = ["FLEET_TRAJECTORY_COLUMNS", "fleet_separations", "load_fleet_run", "read_fleet_csv"]

#: The columns of a fleet's ``trajectory.csv``, in order (as :meth:`FleetTrajectory.to_csv`
#: writes them): one row per sample and vehicle, the vehicles of a sample in order.
FLEET_TRAJECTORY_COLUMNS = FleetTrajectory._COLUMNS

_STATE = FLEET_TRAJECTORY_COLUMNS[3:9]
_COMMAND = FLEET_TRAJECTORY_COLUMNS[9:13]


def read_fleet_csv(path: str | Path, n: int) -> dict[str, np.ndarray]:
    """Read a fleet's ``trajectory.csv`` of ``n`` vehicles into one array per column.

    Parameters
    ----------
    path : str or Path
    n : int
        The number of vehicles (its scenario's).

    Returns
    -------
    dict
        ``{column: ndarray of shape (T, n)}`` for every name of
        :data:`FLEET_TRAJECTORY_COLUMNS` (``vehicle`` as integers, ``active`` as booleans, the
        others as floats), ``T`` the number of samples.

    Raises
    ------
    DipolarNavError
        One line naming the file and the problem: it cannot be read; its header is not the
        expected one; it has no rows; a row has the wrong number of fields or a field that is
        not a number; the number of rows is not a multiple of ``n``; a ``vehicle`` is out of
        order (the rows of a sample hold vehicles ``0`` to ``n - 1``, in order); an
        ``active`` is not 0 or 1; the rows of a sample do not share its time.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from dipolarnav import fleet
    >>> traj = fleet.simulate_fleet(fleet.antipodal(4, 30.0), duration=0.5, engine="reference")
    >>> path = traj.to_csv(Path(tempfile.mkdtemp()) / "trajectory.csv")
    >>> columns = read_fleet_csv(path, 4)
    >>> columns["x"].shape, bool((columns["x"] == traj.states[..., 0]).all())
    ((51, 4), True)
    """
    path = Path(path)
    body = read_csv_rows(path, FLEET_TRAJECTORY_COLUMNS)
    if len(body) % n:
        raise DipolarNavError(f"{path}: {len(body)} rows after the header, not a whole number "
                              f"of samples of {n} vehicles (one row per sample and vehicle; "
                              f"scenario.toml has {n})")
    try:
        values = np.array(body, dtype=float)
    except ValueError:
        for r, row in enumerate(body):
            for name, field in zip(FLEET_TRAJECTORY_COLUMNS, row, strict=True):
                try:
                    float(field)
                except ValueError:
                    raise DipolarNavError(f"{path}: line {r + 2}: {name} {field!r} is not a "
                                          f"number") from None
        raise  # pragma: no cover (numpy refused what float() reads)
    samples = len(body) // n
    vehicle = values[:, 1]
    expected = np.tile(np.arange(n), samples)
    wrong = np.flatnonzero(vehicle != expected)
    if len(wrong):
        r = int(wrong[0])
        raise DipolarNavError(f"{path}: line {r + 2}: vehicle {_number(vehicle[r])}, expected "
                              f"{expected[r]} (the rows of a sample hold vehicles 0 to {n - 1}, "
                              f"in order)")
    active = values[:, 2]
    wrong = np.flatnonzero((active != 0) & (active != 1))
    if len(wrong):
        r = int(wrong[0])
        raise DipolarNavError(f"{path}: line {r + 2}: active must be 0 or 1, got "
                              f"{_number(active[r])}")
    t = values[:, 0].reshape(samples, n)
    wrong = np.flatnonzero(t != t[:, :1])
    if len(wrong):
        r = int(wrong[0])
        first = r - r % n
        raise DipolarNavError(f"{path}: line {r + 2}: t {float(t.flat[r])!r} differs from its "
                              f"sample's t {float(t.flat[first])!r} (line {first + 2})")
    columns = {name: values[:, i].reshape(samples, n)
               for i, name in enumerate(FLEET_TRAJECTORY_COLUMNS)}
    columns["vehicle"] = columns["vehicle"].astype(np.int64)
    columns["active"] = columns["active"] == 1
    return columns


def _number(value: float) -> str:
    return str(int(value)) if math.isfinite(value) and value == int(value) else repr(float(value))


def fleet_separations(fleet: FleetScenario, positions: np.ndarray,
                      active: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The closest pair's gap at each sample, as :attr:`FleetTrajectory.separation` holds it.

    The smallest :math:`|p_i - p_j| - r_i - r_j` over the pairs in the world within the
    sensing radius of each other, :math:`|p_i - p_j| < d_s`, and that pair (``i < j``; the
    first in order among equal gaps), computed as the reference engine computes it; the
    compiled kernel computes the same expression, and may differ only in a pair at exactly
    :math:`d_s` or in the pair among equal gaps.

    Parameters
    ----------
    fleet : FleetScenario
    positions : ndarray, shape (T, N, 3)
    active : ndarray of bool, shape (T, N)

    Returns
    -------
    separation : ndarray, shape (T,)
        inf at a sample with no such pair.
    separation_pair : ndarray of int, shape (T, 2)
        ``-1, -1`` at a sample with no such pair.

    Examples
    --------
    >>> from dipolarnav import fleet
    >>> traj = fleet.simulate_fleet(fleet.antipodal(4, 30.0), duration=0.5, engine="reference")
    >>> gap, pair = fleet_separations(traj.scenario, traj.positions, traj.active)
    >>> bool((gap == traj.separation).all() and (pair == traj.separation_pair).all())
    True
    """
    from scipy.spatial import cKDTree  # only when a fleet run is read back

    positions = np.asarray(positions, dtype=float)
    active = np.asarray(active, dtype=bool)
    radii = np.asarray(fleet.radii, dtype=float)
    d_s = float(fleet.sensing_radius)
    T = positions.shape[0]
    separation = np.full(T, np.inf)
    pair = np.full((T, 2), -1, dtype=np.int64)
    for k in range(T):
        present = np.flatnonzero(active[k] & np.isfinite(positions[k]).all(axis=1))
        if len(present) < 2:
            continue
        # Candidates with a margin for the tree's rounding; the test is the reference's.
        local = cKDTree(positions[k, present]).query_pairs(d_s * (1 + 1e-9),
                                                           output_type="ndarray")
        if not len(local):
            continue
        i, j = present[local[:, 0]], present[local[:, 1]]  # i < j: present is sorted
        centre = np.linalg.norm(positions[k, i] - positions[k, j], axis=-1)
        within = centre < d_s
        if not within.any():
            continue
        i, j = i[within], j[within]
        gap = centre[within] - radii[i] - radii[j]
        best = np.lexsort((j, i, gap))[0]
        separation[k] = gap[best]
        pair[k] = (i[best], j[best])
    return separation, pair


def _read_summary(path: Path, n: int) -> dict:
    try:
        summary = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DipolarNavError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise DipolarNavError(f"{path}: cannot be read ({err})") from None
    except json.JSONDecodeError as err:
        raise DipolarNavError(f"{path}: not valid JSON: {err}") from None
    if not isinstance(summary, dict):
        raise DipolarNavError(f"{path}: must hold a JSON object of the fleet's metrics")
    try:
        FleetOutcome(summary.get("outcome"))
    except ValueError:
        names = ", ".join(o.value for o in FleetOutcome)
        raise DipolarNavError(f"{path}: outcome must be one of {names}, got "
                              f"{summary.get('outcome')!r}") from None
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
        try:
            Status(v.get("status"))
        except ValueError:
            names = ", ".join(s.value for s in Status)
            raise DipolarNavError(f"{path}: vehicles[{i}].status must be one of {names}, got "
                                  f"{v.get('status')!r}") from None
    return summary


def _restore(metrics: dict) -> dict:
    """``min_separation``'s null is inf in memory (no pair came within d_s): as written."""
    if "min_separation" in metrics and metrics["min_separation"] is None:
        return {**metrics, "min_separation": math.inf}
    return metrics


def load_fleet_run(directory: str | Path, fleet: FleetScenario) -> FleetTrajectory:
    """The :class:`FleetTrajectory` of a finished fleet run, from the folder ``run`` wrote.

    :func:`dipolarnav.load_run` calls this for a folder whose ``scenario.toml`` is a fleet
    file, with the fleet it read there.

    Parameters
    ----------
    directory : str or Path
        A folder holding ``trajectory.csv`` and ``summary.json``.
    fleet : FleetScenario
        The fleet that was run (``scenario.toml``'s).

    Returns
    -------
    FleetTrajectory
        Times, states, commands, potentials and active flags of ``trajectory.csv``, exactly
        as recorded; the closest pair's gap at each sample recomputed from them
        (:func:`fleet_separations`); statuses, per-vehicle rows and metrics from
        ``summary.json`` (nulls stay ``None``, but ``min_separation``'s, the fleet's and each
        vehicle's, is inf again, as in the trajectory written); ``fleet`` as its scenario.

    Raises
    ------
    DipolarNavError
        One line naming the file and the problem: ``trajectory.csv`` as for
        :func:`read_fleet_csv`; ``summary.json`` cannot be read, is not a JSON object, has an
        unknown ``outcome``, an ``n`` other than the fleet's, or not one ``vehicles`` entry
        with a known ``status`` per vehicle.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> from dipolarnav import fleet
    >>> traj = fleet.simulate_fleet(fleet.antipodal(4, 30.0), duration=0.5, engine="reference")
    >>> folder = Path(tempfile.mkdtemp())
    >>> _ = traj.to_csv(folder / "trajectory.csv"), traj.to_json(folder / "summary.json")
    >>> again = load_fleet_run(folder, traj.scenario)
    >>> bool((again.states == traj.states).all()), again.outcome, again.n
    (True, <FleetOutcome.TIMEOUT: 'timeout'>, 4)
    """
    folder = Path(directory)
    n = fleet.n
    columns = read_fleet_csv(folder / "trajectory.csv", n)
    summary = _read_summary(folder / "summary.json", n)
    states = np.stack([columns[name] for name in _STATE], axis=-1)
    active = columns["active"]
    separation, separation_pair = fleet_separations(fleet, states[..., :3], active)
    vehicles = tuple(_restore(v) for v in summary["vehicles"])
    metrics = _restore({k: v for k, v in summary.items() if k != "vehicles"})
    return FleetTrajectory(
        t=columns["t"][:, 0].copy(),
        states=states,
        commands=np.stack([columns[name] for name in _COMMAND], axis=-1),
        potential=columns["potential"].copy(),
        active=active,
        separation=separation,
        separation_pair=separation_pair,
        status=tuple(Status(v["status"]) for v in vehicles),
        vehicles=vehicles,
        metrics=metrics,
        scenario=fleet,
    )
