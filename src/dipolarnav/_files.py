"""Run folders of one vehicle or of a fleet read back: :func:`load_run`.

One reader of run folders, :mod:`dipolarnav.results._run_folder`, with the layout of the
result's kind: one vehicle's (:data:`dipolarnav.results._trajectory.RUN_LAYOUT`) or a fleet
engine's (:data:`dipolarnav.results._fleet_run.RUN_LAYOUT`). This module sits above both
layouts and the scenario files, which know nothing of each other.
"""

from __future__ import annotations

from pathlib import Path

from .results._fleet_run import RUN_LAYOUT as FLEET_RUN_LAYOUT
from .results._run_folder import check_run_folder, read_run
from .results._trajectory import RUN_LAYOUT, Trajectory
from .scenarios._file import load_scenario

__all__ = ["load_run"]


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
