"""Many closed-loop runs at once, in parallel threads running the compiled kernel."""

from __future__ import annotations

import csv
import math
import os
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._errors import DipolarNavError, ScenarioError
from .._progress import ProgressBar
from ..model._limits import MAX_LENGTH, check_flag, check_recording, describe
from ..model._world import Pose
from ..results._trajectory import TEXT_METRICS, Status, Trajectory
from ..scenarios._scenario import Scenario
from . import _block
from ._simulate import (
    _check_record_every,
    _check_scenario,
    _Loop,
    _pack,
    _with_overrides,
    compile_kernel,
    kernel_tag,
)
from ._threads import take_in_turn

__all__ = ["BatchResult", "simulate_batch"]

_PROGRESS_MIN_RUNS = 20


@dataclass(frozen=True)
class BatchResult:
    """The runs of :func:`simulate_batch`, in the order they were given.

    Attributes
    ----------
    runs : list of Trajectory
        One per run. Without ``record_every`` each holds only its start and final sample;
        its ``status`` and ``metrics`` are complete either way.
    wall_time : float
        Seconds for the whole batch.
    workers : int
        Threads used.

    Examples
    --------
    >>> import numpy as np, dipolarnav as dn
    >>> paper = dn.scenarios.paper()
    >>> starts = np.tile(paper.start.state, (4, 1))
    >>> starts[:, 2] += [0.0, 2.0, 4.0, 6.0]          # four vehicles, higher and higher
    >>> batch = dn.simulate_batch(paper, starts=starts)
    >>> [s.value for s in batch.status]
    ['reached', 'reached', 'reached', 'reached']
    >>> batch.success_rate
    1.0
    """

    runs: list[Trajectory]
    wall_time: float
    workers: int

    def __len__(self) -> int:
        return len(self.runs)

    def __iter__(self) -> Iterator[Trajectory]:
        return iter(self.runs)

    def __getitem__(self, index: int) -> Trajectory:
        return self.runs[index]

    @property
    def status(self) -> list[Status]:
        """Each run's :class:`Status`."""
        return [run.status for run in self.runs]

    @property
    def success_rate(self) -> float:
        """Fraction of runs that reached the goal with the Lyapunov check passed (NaN if none)."""
        if not self.runs:
            return math.nan
        return sum(run.success for run in self.runs) / len(self.runs)

    def counts(self) -> dict[str, int]:
        """Number of runs per status (every status listed, zeros included)."""
        counts = {status.value: 0 for status in Status}
        for run in self.runs:
            counts[run.status.value] += 1
        return counts

    def metric(self, name: str) -> np.ndarray:
        """One metric of every run as an array: of floats (``None`` becomes NaN), or of
        objects for a text metric (``None`` kept: ``contact``, ``k_certificate``).

        Raises
        ------
        KeyError
            If ``name`` is not a metric (see :meth:`Trajectory.describe_metrics`).
        """
        if self.runs and name not in self.runs[0].metrics:
            raise KeyError(f"no metric {name!r}; metrics are {', '.join(self.runs[0].metrics)}")
        values = [run.metrics[name] for run in self.runs]
        if name in TEXT_METRICS or any(isinstance(v, str) for v in values):  # null: none
            return np.array(values, dtype=object)
        return np.array([math.nan if v is None else v for v in values], dtype=float)

    def table(self) -> str:
        """A short text summary: runs per status, success rate, wall time."""
        if not self.runs:
            return "0 runs"
        counts = ", ".join(f"{k} {v}" for k, v in self.counts().items() if v)
        steps = sum(run.metrics["steps"] for run in self.runs)
        return (f"{len(self.runs)} runs ({counts}); success rate {self.success_rate:.1%}; "
                f"{steps} steps in {self.wall_time:.2f} s on {self.workers} thread(s)")

    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write one row per run: its index, start state and every metric."""
        path = Path(path)
        names = list(self.runs[0].metrics) if self.runs else []
        with path.open("w", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(["run", "x0", "y0", "z0", "phi1_0", "phi2_0", "phi3_0", *names])
            for i, run in enumerate(self.runs):
                writer.writerow([i, *(repr(float(v)) for v in run.states[0]),
                                 *(run.metrics[n] for n in names)])
        return path


def simulate_batch(scenarios: Scenario | Sequence[Scenario], *, starts=None,
                   duration: float | None = None, time_step: float | None = None,
                   record_every: int | None = None, locate_switches: bool = True,
                   refine_steps: bool = True,
                   workers: int | None = None, progress: bool | None = None,
                   engine: str = "auto") -> BatchResult:
    r"""Simulate many runs in parallel: many vehicles in one world, or unrelated scenarios.

    Each run is what :func:`simulate` computes for it (the same integrator, the same checks).
    Runs execute in ``workers`` threads, which run compiled code without Python's global
    lock, so they use that many cores. A run that collides, stalls or diverges ends with that
    status and does not affect the others.

    Many vehicles in one world go through the *block engine* (``engine="auto"``, from
    4 runs): vehicles in blocks of 64, each RK4 step vectorised across a block with the
    law's modes held, and every vehicle-step in which a mode switched, a step was too long
    for its clearance, or anything else happened redone by the per-run kernel. Its runs
    equal the per-run kernel's (same statuses, states to round-off: its atan2, sin and cos
    are within 2 ulps of the C library's); docs/speed.md has the details and the speed.

    Parameters
    ----------
    scenarios : Scenario or sequence of Scenario
        One scenario (with ``starts``: one run per start state) or one scenario per run.
    starts : array_like, shape (n, 6), optional
        Start states ``[x, y, z, phi1, phi2, phi3]``; with one scenario, ``n`` runs in its
        world, and with a sequence, one start per scenario (``n`` must match).
    duration, time_step : float, optional
        Override every scenario's values.
    record_every : int, optional
        Record each run's trajectory every n-th step. By default only each run's start and
        final state are kept (memory stays small for large batches).
    locate_switches, refine_steps : bool
        As for :func:`simulate`.
    workers : int, optional
        Threads (default: the number of CPUs this process may use). Each takes the next run
        (or block of 64 runs) in turn; Ctrl-C, or an error in one of them, stops them all
        after the runs they are on, and is raised.
    progress : bool, optional
        A progress bar on stderr (default: when stderr is a terminal and there are more
        than 20 runs).
    engine : {"auto", "block", "kernel"}
        ``"kernel"`` (or ``"runs"``, its old name): each run by the per-run kernel, the
        engine :func:`dipolarnav.simulate` calls ``"kernel"``; ``"block"``: the block engine (one
        scenario with ``starts``, ``locate_switches=True``, the ``paper`` or
        ``settling_bank`` law, ``k`` in 1, 2, 4, 8); ``"auto"``: the block engine where it
        applies to 4 runs or more, else per run (per run, each run equals :func:`simulate`'s
        to the bit).

    Returns
    -------
    BatchResult

    Raises
    ------
    ScenarioError
        If an argument is invalid or a start state is not in free space (naming its index),
        or ``engine="block"`` for runs it does not apply to (saying why).
    """
    if isinstance(scenarios, Scenario):
        _check_scenario(scenarios, "simulate_batch()")
        if starts is None:
            raise ScenarioError("starts: required with a single scenario (an array of "
                                "shape (n, 6)); or pass a list of scenarios")
        base = [scenarios]
    else:
        if isinstance(scenarios, str) or not hasattr(scenarios, "__iter__"):
            _check_scenario(scenarios, "simulate_batch()")
        base = list(scenarios)
        for i, sc in enumerate(base):
            if not isinstance(sc, Scenario):
                raise ScenarioError(f"scenarios[{i}]: must be a Scenario, got "
                                    f"{type(sc).__name__}")
            if sc.n != 1:
                raise ScenarioError(f"scenarios[{i}]: a batch runs scenarios of one vehicle; "
                                    f"this one has {sc.n} (fly a fleet on its own: "
                                    f"dn.simulate(fleet))")
    _check_record_every(record_every, optional=True)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ScenarioError(f"workers: must be a positive integer, got {workers!r}")
    if not isinstance(engine, str) or engine not in ("auto", "block", "kernel", "runs"):
        raise ScenarioError(f"engine: must be 'auto', 'block' or 'kernel', got "
                            f"{describe(engine)}")
    locate_switches = check_flag(locate_switches, "locate_switches")
    refine_steps = check_flag(refine_steps, "refine_steps")
    progress = check_flag(progress, "progress", allow_none=True)
    base = [_with_overrides(sc, duration, time_step) for sc in base]
    single = isinstance(scenarios, Scenario)
    why_not = (_block.unsupported(base[0], locate_switches) if single
               else "a list of scenarios (it runs the vehicles of one world)")
    if engine == "block" and why_not is not None:
        raise ScenarioError(f"engine: 'block' does not apply to {why_not}; use 'auto' or 'kernel'")
    runs = _runs(base, starts, single)
    try:  # before anything is allocated
        check_recording(max((sc.n_steps for sc in base), default=0), record_every,
                        runs=len(runs))
    except DipolarNavError as err:
        raise ScenarioError(str(err)) from None
    n_workers = min(workers or _cpu_count(), max(len(runs), 1))

    show = (progress if progress is not None
            else len(runs) > _PROGRESS_MIN_RUNS and _stderr_is_terminal())
    bar = ProgressBar(len(runs), "simulating batch", unit="runs") if show else None
    done = [0]
    lock = threading.Lock()

    packed = _pack(base[0]) if single else None
    # Not in the runs' wall times: the kernel of every law the batch uses (one compilation each).
    for first in {kernel_tag(scenario): scenario for scenario in reversed(base)}.values():
        compile_kernel(first, notice=progress is not False)
    block = why_not is None and (engine == "block" or (
        engine == "auto" and len(runs) >= _block.BLOCK_MIN_RUNS))
    if block:
        _block.compile_block(base[0], notice=progress is not False)
        wall = time.perf_counter()

        def advanced(count: int) -> None:
            done[0] = count
            if bar is not None:
                bar.update(count)

        try:
            results = _block.simulate_block(base[0], runs, record_every, refine_steps,
                                            n_workers, advanced, packed)
        finally:
            if bar is not None:
                bar.close(done[0])
        return BatchResult(runs=results, wall_time=time.perf_counter() - wall,
                           workers=n_workers)

    def one(scenario: Scenario) -> Trajectory:
        loop = _Loop(scenario, record_every, locate_switches, packed, refine=refine_steps)
        loop.advance(loop.n_steps + 1)
        traj = loop.trajectory()
        if bar is not None:
            with lock:
                done[0] += 1
                bar.update(done[0])
        return traj

    wall = time.perf_counter()
    results: list[Trajectory | None] = [None] * len(runs)

    def run(i: int) -> None:
        results[i] = one(runs[i])

    try:
        # Each thread takes the next run in turn: no future per run, so little Python
        # between the kernels.
        take_in_turn(len(runs), run, n_workers)
    finally:
        if bar is not None:
            bar.close(done[0])
    return BatchResult(runs=results, wall_time=time.perf_counter() - wall, workers=n_workers)


def _runs(base: list[Scenario], starts, single: bool) -> list[Scenario]:
    if starts is None:
        return base
    try:
        arr = np.asarray(starts, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ScenarioError("starts: must be an array of numbers of shape (n, 6)") from None
    if arr.ndim != 2 or arr.shape[1] != 6:
        raise ScenarioError(f"starts: must have shape (n, 6), got {arr.shape}")
    if not single and len(arr) != len(base):
        raise ScenarioError(f"starts: {len(arr)} start states for {len(base)} scenarios")
    bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
    if bad.size:
        raise ScenarioError(f"starts[{bad[0]}]: must be finite, got {arr[bad[0]].tolist()}")
    far = np.flatnonzero(~np.all(np.abs(arr[:, :3]) <= MAX_LENGTH, axis=1))
    if far.size:
        i = int(far[0])
        try:
            Pose(arr[i, :3], arr[i, 3:])
        except DipolarNavError as err:  # it does: its line names the coordinate
            raise ScenarioError(f"starts[{i}]: {err}") from None
    # Free space, for all starts at once (one world) or each against its own scenario.
    if single:
        distances = base[0].world.distances(arr[:, :3], base[0].vehicle_radius)
        nearest = np.argmin(distances, axis=1)
        clearance = distances[np.arange(len(arr)), nearest]
    else:
        each = [np.asarray(sc.world.distances(state[:3], sc.vehicle_radius), dtype=float)
                for sc, state in zip(base, arr, strict=True)]
        nearest = np.array([int(np.argmin(d)) for d in each], dtype=np.int64)
        clearance = np.array([d[j] for d, j in zip(each, nearest, strict=True)], dtype=float)
    touching = np.flatnonzero(~(clearance > 0))
    if touching.size:
        i = int(touching[0])
        j = int(nearest[i])
        sc = base[0] if single else base[i]
        what = "the workspace boundary" if j == len(sc.world.obstacles) else f"obstacle {j}"
        raise ScenarioError(f"starts[{i}]: not in free space (the vehicle touches {what}; "
                            f"clearance {clearance[i]:.3g})")
    # Checked here (naming the index), so neither the poses nor the copies of the scenario
    # need validating again.
    poses = Pose._of_checked_rows(arr)
    if single:
        return [base[0]._with_start(pose) for pose in poses]
    return [sc._with_start(pose) for sc, pose in zip(base, poses, strict=True)]


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _stderr_is_terminal() -> bool:
    return sys.stderr.isatty()
