"""Running a sweep: chunks of runs through :func:`simulate_batch`, locally or on Dask, each
finished chunk written once as ``DIR/results/part-NNNNNN.parquet``; resumable.

The output folder::

    DIR/sweep.toml       the sweep file as given
    DIR/base.toml        the base scenario, resolved (DIR alone reproduces every run)
    DIR/manifest.json    format, name, n_runs, n_points, chunk_size, design_hash, parameters,
                         dipolarnav_version
    DIR/results/part-NNNNNN.parquet   one file per chunk, written atomically

Local execution runs chunks in a pool of threads (the kernel releases the GIL). With Dask,
one task per unfinished chunk; the client process writes the part files, each once.
"""

from __future__ import annotations

import concurrent.futures
import functools
import json
import os
import shlex
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from ._batch import simulate_batch
from ._errors import DipolarNavError
from ._progress import ProgressBar
from ._scenario_file import scenario_to_toml
from ._sweep_design import SweepDesign

__all__ = ["SweepInterrupted", "SweepResult", "run_sweep"]

MANIFEST_FORMAT = 1
_PART = "part-{:06d}.parquet"
_CLUSTER_HINT = "pip install 'dipolarnav[cluster]'"


@dataclass
class SweepResult:
    """What :func:`run_sweep` did.

    Attributes
    ----------
    directory : Path
    design : SweepDesign
    n_runs : int
        Runs of the sweep.
    runs_written : int
        Runs with a results file in ``directory/results`` (all of them when ``completed``).
    runs_computed : int
        Runs simulated by this call (the others were already there: ``resume``).
    wall_time : float
        Seconds this call took.
    completed : bool
    summary : str or None
        The printed report of the summary, if it was made.
    """

    directory: Path
    design: SweepDesign
    n_runs: int
    runs_written: int = 0
    runs_computed: int = 0
    wall_time: float = 0.0
    completed: bool = False
    summary: str | None = None
    chunks_written: list[int] = field(default_factory=list)


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_sweep`: the finished chunks are written; ``result`` says how
    many runs, and ``resume_command`` how to continue."""

    def __init__(self, result: SweepResult, resume_command: str):
        super().__init__(f"{result.runs_written} of {result.n_runs} runs written")
        self.result = result
        self.resume_command = resume_command


# -- the results table -------------------------------------------------------------------
def _metric_type(values: list) -> pa.DataType:
    present = [v for v in values if v is not None]
    if any(isinstance(v, str) for v in present):
        return pa.string()
    if any(isinstance(v, bool) for v in present):
        return pa.bool_()
    if present and all(isinstance(v, int) for v in present):
        return pa.int64()
    return pa.float64()


def chunk_table(design: SweepDesign, chunk: int, *, workers: int = 1) -> pa.Table:
    """Simulate the runs of one chunk and return their rows (the results table's columns).

    Deterministic given the design and the chunk: only ``wall_time`` may differ between
    two calls.
    """
    infos = [design.run_info(run) for run in design.chunk_runs(chunk)]
    scenarios = [design.scenario_for(info) for info in infos]
    batch = simulate_batch(scenarios, workers=workers, progress=False)
    columns: dict[str, pa.Array] = {
        "run": pa.array([i.run for i in infos], pa.int64()),
        "point": pa.array([i.point for i in infos], pa.int64()),
        "replicate": pa.array([i.replicate for i in infos], pa.int64()),
        "seed": pa.array([i.seed for i in infos], pa.int64()),
    }
    types = {"float": pa.float64(), "int": pa.int64(), "string": pa.string(), "toml": pa.string()}
    for name, kind in design.column_kinds().items():
        columns[name] = pa.array([design.column_value(name, i.values[name]) for i in infos],
                                 types[kind])
    columns["n_obstacles"] = pa.array([len(s.world.obstacles) for s in scenarios], pa.int64())
    columns["status"] = pa.array([t.status.value for t in batch.runs], pa.string())
    columns["success"] = pa.array([bool(t.success) for t in batch.runs], pa.bool_())
    for name in batch.runs[0].metrics:
        if name == "status":
            continue
        values = [t.metrics[name] for t in batch.runs]
        columns[name] = pa.array(values, _metric_type(values))
    return pa.table(columns)


@functools.lru_cache(maxsize=8)
def _design_from_texts(text: str, base_toml: str, source: str) -> SweepDesign:
    import tomllib

    from ._scenario_file import parse_scenario

    base = parse_scenario(tomllib.loads(base_toml), source=f"{source} (base)")
    return SweepDesign.from_text(text, source=source, base=base)


def _dask_chunk(payload: tuple[str, str, str], chunk: int) -> pa.Table:
    """A Dask task: rebuild the design from its texts (cached per process) and run one chunk."""
    return chunk_table(_design_from_texts(*payload), chunk, workers=1)


def _read_results(directory: str | Path) -> pa.Table:
    """All part files of ``directory/results``, concatenated and sorted by run."""
    parts = sorted((Path(directory) / "results").glob("part-*.parquet"))
    if not parts:
        return pa.table({})
    table = pa.concat_tables([pq.read_table(p) for p in parts])
    return table.sort_by("run")


# -- the output folder -------------------------------------------------------------------
def _manifest(design: SweepDesign) -> dict[str, Any]:
    from . import __version__

    return {"format": MANIFEST_FORMAT, "name": design.name, "n_runs": design.n_runs,
            "n_points": design.n_points, "chunk_size": design.chunk_size,
            "design_hash": design.design_hash, "parameters": design.parameters,
            "dipolarnav_version": __version__}


def _read_manifest(directory: Path) -> dict[str, Any]:
    path = directory / "manifest.json"
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DipolarNavError(f"{path}: cannot be read as a sweep manifest ({err})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        raise DipolarNavError(f"{path}: not a sweep manifest of format {MANIFEST_FORMAT}")
    return manifest


def load_design(directory: str | Path) -> SweepDesign:
    """The design of a sweep folder (``sweep.toml`` with ``base.toml`` as the base).

    Raises
    ------
    DipolarNavError
        If ``directory`` is not a sweep folder.
    """
    directory = Path(directory)
    if not (directory / "manifest.json").is_file():
        raise DipolarNavError(f"{directory}: not a sweep folder (no manifest.json; written by "
                              f"'dipolarnav sweep')")
    _read_manifest(directory)
    return SweepDesign.from_directory(directory)


def _prepare(design: SweepDesign, out: Path, resume: bool) -> set[int]:
    """Create or check the output folder; return the chunks already written."""
    has_manifest = (out / "manifest.json").is_file()
    non_empty = out.is_dir() and any(out.iterdir())
    if out.exists() and not out.is_dir():
        raise DipolarNavError(f"--out {out}: exists and is not a folder")
    if has_manifest and not resume:
        raise DipolarNavError(f"--out {out}: already holds a sweep; pass --resume to continue it, "
                              f"or choose another --out")
    if non_empty and not has_manifest:
        raise DipolarNavError(f"--out {out}: exists, is not empty and is not a sweep folder; "
                              f"choose another --out")
    results = out / "results"
    if has_manifest:
        manifest = _read_manifest(out)
        if manifest.get("design_hash") != design.design_hash:
            raise DipolarNavError(
                f"--resume: {out} holds a different sweep ({manifest.get('name')!r}, design "
                f"{str(manifest.get('design_hash'))[:12]}; this design is {design.design_hash[:12]}); "
                f"choose another --out")
        for stale in results.glob(".part-*.tmp"):  # left by an interrupted write
            stale.unlink(missing_ok=True)
        done = set()
        for path in results.glob("part-*.parquet"):
            try:
                chunk = int(path.name[5:11])
            except ValueError:
                continue
            if 0 <= chunk < design.n_chunks:
                done.add(chunk)
        return done
    try:
        results.mkdir(parents=True, exist_ok=True)
        (out / "sweep.toml").write_text(design.text, encoding="utf-8")
        (out / "base.toml").write_text(scenario_to_toml(design.base), encoding="utf-8")
        (out / "manifest.json").write_text(json.dumps(_manifest(design), indent=2) + "\n")
    except OSError as err:
        raise DipolarNavError(f"--out {out}: cannot write there ({err.strerror})") from None
    return set()


def _write_part(results: Path, chunk: int, table: pa.Table) -> bool:
    """Write a chunk's rows atomically; ``False`` (and nothing written) if it already is."""
    final = results / _PART.format(chunk)
    if final.exists():
        return False
    tmp = results / f".part-{chunk:06d}.{os.getpid()}.tmp"
    pq.write_table(table, tmp)
    os.replace(tmp, final)
    return True


def _runs_written(design: SweepDesign, out: Path) -> int:
    results = out / "results"
    return sum(len(design.chunk_runs(c)) for c in range(design.n_chunks)
               if (results / _PART.format(c)).exists())


# -- execution ---------------------------------------------------------------------------
def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _local(design: SweepDesign, chunks: list[int], workers: int, write: Callable) -> None:
    pool_size = max(1, min(workers, len(chunks)))
    per_chunk = max(1, workers // pool_size)
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=pool_size)
    futures = {pool.submit(chunk_table, design, c, workers=per_chunk): c for c in chunks}
    try:
        for future in concurrent.futures.as_completed(futures):
            write(futures.pop(future), future.result())
    except BaseException:
        # Ctrl-C (or an error): no new chunks; those running finish (a chunk takes well
        # under a second or so) and are written, so no finished work is lost.
        for future in futures:
            future.cancel()
        pool.shutdown(wait=True)
        for future, chunk in futures.items():
            if future.done() and not future.cancelled() and future.exception() is None:
                write(chunk, future.result())
        raise
    pool.shutdown(wait=True)


def _dask_client(scheduler: str | None, local_cluster: int | None):
    option = f"--scheduler {scheduler}" if scheduler is not None else "--local-cluster"
    try:
        import distributed
    except ImportError:
        raise DipolarNavError(f"{option}: Dask is not installed; {_CLUSTER_HINT}") from None
    if scheduler is not None:
        try:
            return distributed.Client(scheduler, timeout="10s"), None
        except (OSError, TimeoutError, ValueError, TypeError) as err:
            # ValueError: an address Dask cannot parse ("missing port number", "").
            raise DipolarNavError(f"{option}: cannot connect to the scheduler ({err})") from None
    cluster = distributed.LocalCluster(n_workers=local_cluster, threads_per_worker=1,
                                       processes=True, dashboard_address=":0")
    return distributed.Client(cluster), cluster


def _dask(design: SweepDesign, chunks: list[int], client, write: Callable) -> None:
    import distributed

    payload = (design.text, scenario_to_toml(design.base), design.source)
    prefix = f"dipolarnav-{design.design_hash[:12]}"
    futures = {client.submit(_dask_chunk, payload, c, key=f"{prefix}-chunk-{c:06d}", pure=False): c
               for c in chunks}
    try:
        # with_results: the results are gathered as part of the stream (a result lost with
        # its worker before it was fetched is computed again, not an error).
        for future, table in distributed.as_completed(list(futures), with_results=True):
            write(futures[future], table)
            future.release()
    finally:
        client.cancel([f for f in futures if not f.done()])


def run_sweep(design_or_path: SweepDesign | str | os.PathLike | None, out_dir: str | os.PathLike, *,
              resume: bool = False, workers: int | None = None, scheduler: str | None = None,
              local_cluster: int | None = None,
              progress: bool | Callable[[int, int], None] | None = None,
              summarize: bool = True, stream=None) -> SweepResult:
    """Run a sweep into ``out_dir``: every run once, one Parquet file per chunk.

    Parameters
    ----------
    design_or_path : SweepDesign, path of a SWEEP.toml, or None
        The design. ``None`` with ``resume``: the design of ``out_dir`` itself.
    out_dir : str or Path
        The output folder. Without ``resume`` it must not exist or be empty.
    resume : bool
        Continue the sweep in ``out_dir``: chunks already written are kept and not run
        again. Refused if ``out_dir`` holds a different design.
    workers : int, optional
        Threads for local execution (default: every CPU this process may use).
    scheduler : str, optional
        Address of a Dask scheduler (``tcp://host:8786``): one task per chunk there.
    local_cluster : int, optional
        Start a Dask ``LocalCluster`` of this many single-threaded worker processes.
    progress : bool or callable, optional
        A progress bar on stderr (default: when stderr is a terminal), or a function called
        as ``progress(runs_done, runs_to_do)`` after each chunk is written.
    summarize : bool
        Write and keep the summary (``summary.json``, figures, failures) at the end.
    stream : file, optional
        Where the progress bar goes (default stderr).

    Returns
    -------
    SweepResult

    Raises
    ------
    ScenarioError
        If the design is invalid or a run's scenario cannot be built (checked for every run
        before any simulation).
    DipolarNavError
        For an unusable output folder, a different design on ``resume``, or Dask missing.
    SweepInterrupted
        On Ctrl-C, after the finished chunks are written (a ``KeyboardInterrupt``).
    """
    start = time.perf_counter()
    out = Path(out_dir)
    if scheduler is not None and local_cluster is not None:
        raise DipolarNavError("--scheduler and --local-cluster: give one of the two")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise DipolarNavError(f"--workers: must be a positive integer, got {workers!r}")
    if local_cluster is not None and (isinstance(local_cluster, bool)
                                      or not isinstance(local_cluster, int) or local_cluster < 1):
        raise DipolarNavError(f"--local-cluster: must be a positive integer, got {local_cluster!r}")
    if workers is not None and (scheduler is not None or local_cluster is not None):
        raise DipolarNavError("--workers: only for local execution (with Dask, each worker "
                              "thread runs one chunk at a time)")
    if design_or_path is None:
        if not resume:
            raise DipolarNavError("SWEEP.toml: required (it may be left out only with --resume, "
                                  "which then reads DIR/sweep.toml)")
        design = load_design(out)
    elif isinstance(design_or_path, SweepDesign):
        design = design_or_path
    else:
        design = SweepDesign.from_file(design_or_path)
    design.check_runs()
    use_dask = scheduler is not None or local_cluster is not None
    client = cluster = None
    try:
        if use_dask:  # before the folder is made, so that a bad address leaves nothing behind
            client, cluster = _dask_client(scheduler, local_cluster)
        done = _prepare(design, out, resume)
        todo = [c for c in range(design.n_chunks) if c not in done]
        result = SweepResult(directory=out, design=design, n_runs=design.n_runs)
        n_todo = sum(len(design.chunk_runs(c)) for c in todo)
        bar = None
        callback = progress if callable(progress) else None
        show = progress if isinstance(progress, bool) else (progress is None
                                                            and sys.stderr.isatty())
        if show and n_todo:
            label = f"sweep {design.name}" + (f" ({design.n_runs - n_todo} done before)"
                                              if n_todo < design.n_runs else "")
            bar = ProgressBar(n_todo, label, unit="runs", stream=stream)
        results_dir = out / "results"

        def write(chunk: int, table: pa.Table) -> None:
            if _write_part(results_dir, chunk, table):  # a second result is ignored
                result.runs_computed += table.num_rows
                result.chunks_written.append(chunk)
                if bar is not None:
                    bar.update(result.runs_computed)
                if callback is not None:
                    callback(result.runs_computed, n_todo)

        try:
            if todo and use_dask:
                _dask(design, todo, client, write)
            elif todo:
                _local(design, todo, workers or _cpu_count(), write)
        except KeyboardInterrupt:
            _finish(result, bar, start, summarize)
            raise SweepInterrupted(result, resume_command(design_or_path, out)) from None
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    result.completed = True
    try:
        _finish(result, bar, start, summarize)
    except KeyboardInterrupt:  # while the summary is written: --resume writes it again
        raise SweepInterrupted(result, resume_command(design_or_path, out)) from None
    return result


def _finish(result: SweepResult, bar, start: float, summarize: bool) -> None:
    if bar is not None:
        bar.close()
    result.runs_written = _runs_written(result.design, result.directory)
    result.wall_time = time.perf_counter() - start
    if summarize and result.runs_written:
        result.summary = _summarize(result.directory)


def resume_command(design_or_path, out: Path) -> str:
    """The command that continues the sweep in ``out``."""
    args = ["dipolarnav", "sweep"]
    if design_or_path is not None and not isinstance(design_or_path, SweepDesign):
        args.append(str(design_or_path))
    return shlex.join([*args, "--out", str(out), "--resume"])


def _summarize(directory: Path) -> str | None:
    """Write the summary of what ``directory`` holds (summary.json, failures.csv, figures) and
    return its report; ``None`` where the summary module is not available."""
    try:
        from ._sweep_summary import load_results, summarize
    except ImportError:
        return None
    manifest = _read_manifest(Path(directory))
    summary = summarize(load_results(directory), manifest["parameters"], directory=str(directory))
    summary.write(directory)
    return summary.text()


def run_recorded(directory: str | Path, run: int) -> tuple[Any, dict[str, Any] | None]:
    """The scenario of run ``run`` of the sweep in ``directory`` (rebuilt from the folder
    alone) and the row the sweep recorded for it (``None`` if its chunk is not written).

    Raises
    ------
    DipolarNavError
        If ``directory`` is not a sweep folder or ``run`` is not one of its runs.
    """
    directory = Path(directory)
    design = load_design(directory)
    if isinstance(run, bool) or not isinstance(run, int) or not 0 <= run < design.n_runs:
        raise DipolarNavError(f"--run {run}: the sweep {design.name!r} has runs 0 to "
                              f"{design.n_runs - 1}")
    scenario = design.scenario_for(run)
    part = directory / "results" / _PART.format(run // design.chunk_size)
    row = None
    if part.exists():
        try:
            table = pq.read_table(part)
        except (OSError, pa.ArrowException) as err:
            raise DipolarNavError(f"{part}: cannot be read as a results file ({err}); delete it "
                                  f"and run the sweep again with --resume") from None
        rows = table.filter(pc.equal(table["run"], run)).to_pylist()
        row = rows[0] if rows else None
    return scenario, row

