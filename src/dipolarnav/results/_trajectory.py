"""The result of a simulation: a recorded trajectory, its status and its metrics."""

from __future__ import annotations

import csv
import enum
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..scenarios._scenario import Scenario
from ._run_folder import TRAJECTORY_COLUMNS, RunLayout

__all__ = ["RUN_LAYOUT", "Status", "Trajectory"]


class Ending(enum.Enum):
    """How a run ended (:class:`Status`, :class:`~dipolarnav.fleet.FleetOutcome`): printed
    as its value; a success only as its first member."""

    @property
    def success(self) -> bool:
        """True for the first member only: ``Status.REACHED``, ``FleetOutcome.ALL_REACHED``."""
        return self is next(iter(type(self)))

    def __str__(self) -> str:
        return self.value


class Status(Ending):
    """How a simulation ended."""

    REACHED = "reached"  # first: the success (Ending.success)
    """Within ``position_tolerance`` of the goal (and ``heading_tolerance``, if set): where
    the run stopped (``stop_at_goal``), or at the end of a run that flew on after arriving
    and stayed."""
    COLLIDED = "collided"
    """The vehicle's sphere touched an obstacle."""
    LEFT_WORKSPACE = "left_workspace"
    """The vehicle's sphere touched the workspace boundary."""
    STALLED = "stalled"
    """Away from the goal, over ``stall_window``: ``V`` stopped decreasing, or the run made
    no progress (the distance to the goal fell by at most 1% of the path, mostly sliding)."""
    TIMEOUT = "timeout"
    """``duration`` ran out first."""
    DIVERGED = "diverged"
    """A state or command became NaN or infinite."""
    STEP_LIMIT = "step_limit"
    """Guarded stepping's shortest step (``time_step / 2**20``) still moved too far: the
    field needs shorter steps than the integrator allows, and the step was not taken."""
    LEFT_GOAL = "left_goal"
    """It arrived (``time_to_goal`` says when) and was not within ``position_tolerance`` of
    the goal at the end of the run: pushed away, or drifted out. Only a run that flies on
    after arriving can end so (every fleet vehicle; a single run with ``stop_at_goal``
    off)."""


_METRIC_DOC = {
    "status": "how the run ended",
    "message": "the ending, in words",
    "field": "the navigation field: dipolar (the paper's) or classic (Koditschek-Rimon)",
    "k": "the field exponent k the run used",
    "k_source": ("'given' (field.k a number) or 'auto' (field.k = \"auto\": the smallest k of "
                 "the grid that the critical-point search certified)"),
    "k_certificate": ("for k_source 'auto', the certificate's summary line (a numerical "
                      "search, not a proof); null for a given k"),
    "law": "the control law: paper, settling_bank or body_rate (dipolarnav.laws)",
    "time_to_goal": ("time of the first arrival within the tolerances [s] (null if it never "
                     "arrived)"),
    "final_time": "simulated time at the end [s]",
    "final_position_error": "distance from the goal position at the end",
    "final_bank_error": "goal bank minus final bank, wrapped to (-pi, pi] [rad]",
    "final_elevation_error": "goal elevation minus final elevation, wrapped [rad]",
    "final_azimuth_error": "goal azimuth minus final azimuth, wrapped [rad]",
    "final_heading_error": "angle between the final heading and the goal heading [rad]",
    "arrival_heading_error": ("angle between the heading and the goal heading at the first "
                              "arrival [rad] (null if it never arrived)"),
    "arrival_bank_error": ("goal bank minus bank at the first arrival, wrapped to (-pi, pi] "
                           "[rad] (null if it never arrived)"),
    "min_clearance": "smallest signed distance of the vehicle's sphere to anything",
    "min_clearance_to": "what that was: 'obstacle i' or 'boundary'",
    "path_length": "length of the travelled path",
    "max_potential_increase": ("largest step-to-step increase of V (negative: V fell at every "
                               "step; null: no step compared)"),
    "lyapunov_check": ("'passed' when that increase is at most 1e-9, no step was longer than "
                       "the clearance it started from nor covered half its distance to the "
                       "goal, and the run did not touch anything, diverge or reach the step "
                       "limit; else why it FAILED"),
    "max_step_length": "longest distance moved in one step",
    "max_step_to_clearance": ("largest ratio of a step's length to the clearance it started "
                              "from; above 1 the Lyapunov check fails (the path between two "
                              "samples may cross an obstacle)"),
    "max_step_to_goal_distance": ("largest ratio of a step's length to the distance from the "
                                  "goal it started from; above 0.5 the Lyapunov check fails "
                                  "(the time step is too coarse near the goal)"),
    "u_sign_changes": "number of sign changes of u from one step to the next",
    "switching_events": "mode switches of the law located inside steps by the integrator",
    "refined_steps": "steps retaken as shorter sub-steps, too long for their clearance or "
                     "distance to the goal (refine_steps)",
    "shortest_step": "shortest (sub-)step taken, in seconds",
    "sliding_time": ("time the law chattered and the state slid on h . grad V = 0 "
                     "(Filippov's solution, integrated with the equivalent control) [s]"),
    "rms_yaw_rate": "RMS body yaw rate r [rad/s]",
    "rms_w1": "RMS bank rate w1 [rad/s]",
    "rms_w2": "RMS elevation rate w2 [rad/s]",
    "rms_w3": "RMS azimuth rate w3 [rad/s]",
    "peak_speed": "largest |u| at the samples [length/s]",
    "peak_w1": "largest |w1| at the samples [rad/s]",
    "peak_w2": "largest |w2| at the samples [rad/s]",
    "peak_w3": "largest |w3| at the samples [rad/s]",
    "peak_p": "largest body roll rate |p| at the samples [rad/s]",
    "peak_q": "largest body pitch rate |q| at the samples [rad/s]",
    "peak_yaw_rate": "largest body yaw rate |r| at the samples [rad/s]",
    "steps": "number of RK4 steps taken",
    "time_step": "RK4 step [s]",
    "wall_time": "wall-clock time of the simulation [s]",
}


#: The numerical check of a run that stopped, as one vehicle's Lyapunov check says it
#: (:mod:`dipolarnav.engines._simulate`, the step limit's line then naming the shortest step)
#: and a stopped fleet vehicle's view (:meth:`~dipolarnav.fleet.FleetTrajectory.vehicle`).
STOPPED_CHECK = {
    Status.DIVERGED: "FAILED: the run diverged (a non-finite state or command)",
    Status.STEP_LIMIT: "FAILED: the field needs a step shorter than the integrator's shortest",
}


class RunOutput:
    """What one vehicle's result and a fleet's share: unpacking into ``(t, states)``, the
    numerical check, and the files of a run folder, written from :meth:`columns` and
    :meth:`summary` (:class:`Trajectory`, :class:`~dipolarnav.fleet.FleetTrajectory`)."""

    #: Every metric that holds a numerical check (one fleet vehicle's view carries the
    #: fleet's step check: :meth:`~dipolarnav.fleet.FleetTrajectory.vehicle`).
    _CHECKS = ("lyapunov_check", "step_check")

    def __iter__(self):
        return iter((self.t, self.states))

    def _vehicle_index(self, i: int) -> int:
        """``i`` as an index ``0 <= i < n`` (negative ones from the end), or a one-line
        :class:`~dipolarnav.DipolarNavError` naming what is wrong with it."""
        from .._errors import DipolarNavError

        if isinstance(i, bool) or not isinstance(i, int | np.integer):
            raise DipolarNavError(f"vehicle: an index must be an integer, got {i!r}")
        if not -self.n <= i < self.n:
            what = "this fleet of" if self.n > 1 else "this run of"
            raise DipolarNavError(f"vehicle: {i} is not a vehicle of {what} {self.n} "
                                  f"(0 to {self.n - 1})")
        return int(i) % self.n

    def __len__(self) -> int:
        return len(self.t)

    @property
    def trusted(self) -> bool:
        """False when the run's numerical check failed, whatever its ending: one vehicle's
        Lyapunov check (``V`` rose by more than round-off in a step; the exact, Filippov,
        solution never lets it rise, so such a run is an artefact of a time step too coarse
        for the speed or the switching), a fleet's step check (a step moved a vehicle
        further than the room it started from: its clearance to the static world, half its
        gap to the nearest vehicle; the path between two states may then cross what it
        should not)."""
        return not any(str(self.metrics.get(check, "passed")).startswith("FAILED")
                       for check in self._CHECKS)

    @property
    def positions(self) -> np.ndarray:
        """``states[..., :3]``: positions ``(x, y, z)``, shape ``(n, 3)`` (one vehicle) or
        ``(T, N, 3)`` (a fleet)."""
        return self.states[..., :3]

    def to_csv(self, path: str | Path) -> Path:
        """Write :meth:`columns` as CSV (``trajectory.csv``): a header naming them, then one
        row per sample (a fleet's: per sample and vehicle); floats as Python's ``repr`` (read
        back exactly), integers and flags as integers (``active`` 1 or 0)."""
        path = Path(path)
        columns = self.columns()
        cells = [c.astype(np.int64).tolist() if c.dtype.kind in "biu"
                 else [repr(v) for v in c.tolist()] for c in columns.values()]
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(list(columns))
            w.writerows(zip(*cells, strict=True))
        return path

    def to_parquet(self, path: str | Path) -> Path:
        """Write the samples as a Parquet table with the columns and values of
        :meth:`to_csv` (``trajectory.parquet``; as sweeps write theirs, with pyarrow).

        Parameters
        ----------
        path : str or Path

        Returns
        -------
        Path
        """
        import pyarrow as pa
        import pyarrow.parquet as pq

        path = Path(path)
        pq.write_table(pa.table(self.columns()), path)
        return path

    def to_json(self, path: str | Path) -> Path:
        """Write :meth:`summary` as JSON (``summary.json``)."""
        path = Path(path)
        path.write_text(json.dumps(self.summary(), indent=2) + "\n")
        return path


@dataclass(frozen=True, eq=False)
class Trajectory(RunOutput):
    """A simulated closed-loop trajectory.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Sample times [s].
    states : ndarray, shape (n, 6)
        ``[x, y, z, phi1, phi2, phi3]`` at each sample.
    commands : ndarray, shape (n, 4)
        ``[u, w1, w2, w3]`` the law gives at each sample (NaN at a final state outside
        free space, where the law is not defined).
    potential : ndarray, shape (n,)
        :math:`V` at each sample.
    clearance : ndarray, shape (n,)
        Signed clearance of the vehicle's sphere to the nearest obstacle or boundary.
    nearest : ndarray of int, shape (n,)
        Index of that obstacle, ``-1`` for the boundary.
    yaw_rate : ndarray, shape (n,)
        Body yaw rate :math:`r = -s_1 w_2 + c_2 c_1 w_3`.
    status : Status
    metrics : dict
        Summary numbers (see :meth:`describe_metrics`).
    scenario : Scenario

    Examples
    --------
    >>> import dipolarnav as dn
    >>> traj = dn.simulate(dn.scenarios.paper(), duration=5.0)
    >>> t, states = traj            # unpacks like python-control's responses
    >>> traj.status
    <Status.TIMEOUT: 'timeout'>
    """

    t: np.ndarray
    states: np.ndarray
    commands: np.ndarray
    potential: np.ndarray
    clearance: np.ndarray
    nearest: np.ndarray
    yaw_rate: np.ndarray
    status: Status
    metrics: dict[str, Any] = field(default_factory=dict)
    scenario: Scenario | None = None

    @property
    def n(self) -> int:
        """Number of vehicles: 1 (code written for fleets, ``for i in range(run.n):
        run.vehicle(i)``, takes a single run too)."""
        return 1

    def vehicle(self, i: int) -> Trajectory:
        """This run, as vehicle ``i = 0`` (or ``-1``) of a run of one: what
        :meth:`FleetTrajectory.vehicle <dipolarnav.fleet.FleetTrajectory.vehicle>` gives for
        a fleet's vehicle.

        Raises
        ------
        DipolarNavError
            ``i`` is not 0 or -1.
        """
        self._vehicle_index(i)
        return self

    @property
    def success(self) -> bool:
        """True when the run ended ``reached`` and passed the Lyapunov check (:attr:`trusted`)."""
        return self.status.success and self.trusted

    @property
    def message(self) -> str:
        """How the run ended, in one sentence."""
        return str(self.metrics.get("message", self.status.value))

    @property
    def attitudes(self) -> np.ndarray:
        """``states[:, 3:]``: ``(bank, elevation, azimuth)``, shape ``(n, 3)``."""
        return self.states[:, 3:]

    @staticmethod
    def describe_metrics() -> dict[str, str]:
        """What each entry of :attr:`metrics` means."""
        return dict(_METRIC_DOC)

    def columns(self) -> dict[str, np.ndarray]:
        """The samples as named columns, in the order of ``trajectory.csv``.

        Returns
        -------
        dict of str to numpy.ndarray
            ``t, x, y, z, bank, elevation, azimuth, u, w1, w2, w3, potential, clearance`` as
            float64, ``nearest`` as int64 (-1: the boundary), ``yaw_rate`` as float64.
        """
        data = np.column_stack([self.t, self.states, self.commands, self.potential,
                                self.clearance, self.nearest, self.yaw_rate])
        return {name: (data[:, i].astype(np.int64) if name == "nearest"
                       else np.ascontiguousarray(data[:, i], dtype=np.float64))
                for i, name in enumerate(TRAJECTORY_COLUMNS)}

    def summary(self) -> dict[str, Any]:
        """:attr:`metrics` as JSON-able data, as ``summary.json`` holds them (non-finite
        numbers ``None``, statuses their values)."""
        return _jsonable(self.metrics)

    def plot(self, out_dir: str | Path | None = None) -> dict:
        """The figures a run writes (see :func:`dipolarnav.plotting.run_figures`).

        Parameters
        ----------
        out_dir : str or Path, optional
            If given, also write them there as ``trajectory.png``, ``history.png``,
            ``rates.png`` and ``potential.png``.

        Returns
        -------
        dict
            ``{"trajectory": Figure, "history": Figure, "rates": Figure, "potential": Figure}``.
        """
        from ..figures import plotting  # Matplotlib only when figures are wanted

        return _saved(plotting.run_figures(self), out_dir)

    def table(self) -> str:
        """The metrics as an aligned two-column text table."""
        return "\n".join(key_lines(self.metrics, self.metrics))

    def __repr__(self) -> str:
        return (f"Trajectory(status={self.status.value!r}, samples={len(self.t)}, "
                f"final_time={self.metrics.get('final_time')})")


def _saved(figures: dict, out_dir: str | Path | None) -> dict:
    """``figures``, also written to ``out_dir`` as ``NAME.png`` if it is given (``plot()``)."""
    if out_dir is not None:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        for name, fig in figures.items():
            fig.savefig(out / f"{name}.png", dpi=110)
    return figures


def _text(value: Any) -> str:
    """A value in a table: a float to 6 significant digits."""
    return f"{value:.6g}" if isinstance(value, float) else str(value)


def key_lines(metrics: dict[str, Any], keys, text=_text) -> list[str]:
    """``key  value`` lines of ``metrics[key]`` (``text`` of it), the values aligned."""
    width = max(len(k) for k in keys)
    return [f"{k:<{width}}  {text(metrics.get(k))}" for k in keys]


def _from_folder(columns: dict[str, np.ndarray], metrics: dict[str, Any],
                 scenario: Scenario) -> Trajectory:
    """One vehicle's :class:`Trajectory` from its run folder's columns (of shape ``(T, 1)``)
    and checked summary (:func:`dipolarnav.results._run_folder.read_run`)."""
    one = {name: values[:, 0] for name, values in columns.items()}
    return Trajectory(
        t=one["t"],
        states=np.column_stack([one[k] for k in TRAJECTORY_COLUMNS[1:7]]),
        commands=np.column_stack([one[k] for k in TRAJECTORY_COLUMNS[7:11]]),
        potential=one["potential"],
        clearance=one["clearance"],
        nearest=one["nearest"],
        yaw_rate=one["yaw_rate"],
        status=Status(metrics["status"]),
        metrics=metrics,
        scenario=scenario,
    )


#: One vehicle's run folder: one row per sample (:func:`dipolarnav.results._run_folder.read_run`).
RUN_LAYOUT = RunLayout(columns=TRAJECTORY_COLUMNS, ending=("status", Status),
                       build=_from_folder, integers=("nearest",))


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, Status):
        return value.value
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        v = float(value)
        return v if math.isfinite(v) else None
    return value
