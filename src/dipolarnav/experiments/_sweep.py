"""Running a sweep: chunks of runs through :func:`simulate_batch`, locally or on Dask, each
finished chunk written once as ``DIR/results/part-NNNNNN.parquet``; resumable.

The output folder::

    DIR/sweep.toml       the sweep file as given
    DIR/base.toml        the base scenario, resolved (DIR alone reproduces every run)
    DIR/manifest.json    format 2, name, n_runs, n_points, chunk_size, design_hash,
                         resolved_hash, parameters, dipolarnav_version, parts_log
    DIR/parts.jsonl      the commit log: each committed part and its SHA-256
    DIR/results/part-NNNNNN.parquet   one file per chunk, written atomically

(see :mod:`dipolarnav.experiments._sweep_folder`: the folder is made atomically, locked while a sweep
writes it, and only the parts its log commits are read; a resume verifies each of them.)

Local execution runs chunks in a pool of threads (the kernel releases the GIL). With Dask,
one task per unfinished chunk; the client process writes the part files, each once.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import functools
import json
import logging
import os
import re
import shlex
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from .._errors import DipolarNavError, ScenarioError
from .._progress import ProgressBar
from ..engines._batch import simulate_batch
from ..model._limits import check_flag, check_path, check_strings, describe
from ..scenarios._file import scenario_to_toml  # noqa: F401 (callers take it from here)
from ..scenarios._k_warning import uncertified_k_warning
from ._fleet_sweep import summarize_fleets
from ._sweep_design import SweepDesign
from ._sweep_folder import (
    CREATION_FILES,
    LOCK,
    MANIFEST_FORMAT,
    MIGRATED_FORMATS,
    PART,
    PARTS_LOG,
    FolderLock,
    Part,
    append_log,
    atomic_write,
    cannot_write,
    check_part,
    chunk_problem,
    describe_runs,
    file_sha256,
    manifest_problem,
    read_committed,
    read_log,
    read_manifest,
    resolved_design_hash,
    write_log,
)
from ._sweep_summary import REPRODUCE, metric_column
from ._sweep_summary import summarize as summarize_runs

__all__ = ["SweepInterrupted", "SweepResult", "SweepStopped", "load_results", "run_sweep"]

_PART = PART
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
    chunks_written : list of int
        The chunks this call committed.
    notes : list of str
        What was found wrong in the folder and repaired or ignored (one line each).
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
    notes: list[str] = field(default_factory=list)


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`run_sweep`: the finished chunks are written; ``result`` says how
    many runs, and ``resume_command`` how to continue."""

    def __init__(self, result: SweepResult, resume_command: str):
        super().__init__(f"{result.runs_written} of {result.n_runs} runs written")
        self.result = result
        self.resume_command = resume_command

    def __reduce__(self):
        # The default rebuilds an exception from its message alone, which __init__ refuses;
        # the instance's dict goes along as the default's does (notes: add_note).
        return type(self), (self.result, self.resume_command), self.__dict__


# -- the results table -------------------------------------------------------------------
#: The attribute of a log record that says the result may be wrong (a given ``k`` that is
#: not certified): ``dipolarnav sweep --quiet`` prints such warnings, and errors.
RESULT_WARNING = "dipolarnav_result_warning"

_warned_worlds: set[tuple] = set()
_warned_lock = threading.Lock()


def uncertified_k_note(scenario) -> str | None:
    """For a given ``k`` that is not certified for the scenario's world and goal, the line
    ``run`` and ``validate`` print, after the scenario's name (the one criterion,
    :func:`~dipolarnav.scenarios._k_warning.uncertified_k_warning`: the search finds spurious
    minima at that ``k``); else ``None``."""
    warning = uncertified_k_warning(scenario)
    return None if warning is None else f"{scenario.name}: {warning}"


def _warn_uncertified(scenarios) -> None:
    """Log :func:`uncertified_k_note` once per distinct world, goal (a fleet's: goals) and
    field in the process (the ``dipolarnav.sweep`` logger: ``dipolarnav sweep`` prints it on
    stderr), for the scenarios of a sweep of one vehicle or the fleets of a fleet sweep."""
    from ..model._certify import _key
    from ..scenarios._k_warning import FLEET_K_CHECKS

    log = logging.getLogger("dipolarnav.sweep")
    for s in scenarios:
        if s.k_source == "auto":
            continue
        if s.n > 1:  # the goals uncertified_k_warning checks
            key = (tuple(_key(s.world, v.goal, v.radius, s.eps, (), s.field_kind, 0, 0)
                         for v in s.vehicles[:FLEET_K_CHECKS]), s.k)
        else:
            key = (_key(s.world, s.goal, s.vehicle_radius, s.eps, (), s.field_kind, 0, 0), s.k)
        with _warned_lock:
            if key in _warned_worlds:
                continue
            _warned_worlds.add(key)
        note = uncertified_k_note(s)
        if note is not None:  # said under --quiet too: the runs may be held by the minima
            log.warning("%s", note, extra={RESULT_WARNING: True})


def chunk_table(design: SweepDesign, chunk: int, *, workers: int = 1) -> pa.Table:
    """Simulate the runs of one chunk and return their rows (the results table's columns).

    Both kinds of sweep: every row starts with the run's ids and parameters, then come the
    metrics of its vehicle (:func:`_vehicle_columns`) or of its fleet
    (:func:`dipolarnav.experiments._fleet_sweep.fleet_columns`, which runs each fleet on one thread).
    Deterministic given the design and the chunk: only ``wall_time`` may differ between
    two calls.
    """
    infos = [design.run_info(run) for run in design.chunk_runs(chunk)]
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
    if design.is_fleet:
        from ._fleet_sweep import fleet_columns

        fleet_columns(design, infos, columns, warn=_warn_uncertified)
    else:
        _vehicle_columns(design, infos, columns, workers)
    return pa.table(columns)


def _vehicle_columns(design: SweepDesign, infos, columns: dict[str, pa.Array],
                     workers: int) -> None:
    """Simulate the single-vehicle runs ``infos`` as one batch and add their columns to
    ``columns``: ``n_obstacles``, ``status``, ``success`` and every metric."""
    scenarios = [design.scenario_for(info) for info in infos]
    _warn_uncertified(scenarios)
    batch = simulate_batch(scenarios, workers=workers, progress=False)
    columns["n_obstacles"] = pa.array([len(s.world.obstacles) for s in scenarios], pa.int64())
    columns["status"] = pa.array([t.status.value for t in batch.runs], pa.string())
    columns["success"] = pa.array([bool(t.success) for t in batch.runs], pa.bool_())
    for name in batch.runs[0].metrics:
        if name == "status":
            continue
        columns[name] = metric_column(name, [t.metrics[name] for t in batch.runs])


@functools.lru_cache(maxsize=8)
def _design_from_texts(text: str, base_toml: str, source: str) -> SweepDesign:
    import tomllib

    from ..scenarios._file import is_fleet_data, parse_scenario

    data = tomllib.loads(base_toml)
    base = data if is_fleet_data(data) else parse_scenario(data, source=f"{source} (base)")
    return SweepDesign.from_text(text, source=source, base=base)


def _dask_chunk(payload: tuple[str, str, str], chunk: int) -> pa.Table:
    """A Dask task: rebuild the design from its texts (cached per process) and run one chunk."""
    return chunk_table(_design_from_texts(*payload), chunk, workers=1)


def _null_columns_typed(tables: list[pa.Table]) -> list[pa.Table]:
    """The parts with each column of nulls typed as the parts that have values in it give
    it: a part written before text metrics were string in every part (a chunk where every
    run's ``k_certificate`` was null wrote float64) joins the others. A column of nulls says
    nothing its type could contradict; columns with values are left as written."""
    types: dict[str, pa.DataType] = {}
    for table in tables:
        for entry, column in zip(table.schema, table.columns, strict=True):
            if column.null_count < len(column):
                types.setdefault(entry.name, entry.type)
    out = []
    for table in tables:
        for i, entry in enumerate(table.schema):
            want = types.get(entry.name)
            if want is not None and entry.type != want and \
                    table.column(i).null_count == len(table):
                table = table.set_column(i, entry.name, pa.nulls(len(table), want))
        out.append(table)
    return out


# -- the output folder -------------------------------------------------------------------
def _manifest(design: SweepDesign) -> dict[str, Any]:
    from .. import __version__

    return {"format": MANIFEST_FORMAT, "name": design.name, "n_runs": design.n_runs,
            "n_points": design.n_points, "chunk_size": design.chunk_size,
            "design_hash": design.design_hash, "resolved_hash": resolved_design_hash(design),
            "parameters": design.parameters, "dipolarnav_version": __version__,
            "parts_log": PARTS_LOG}


def _read_manifest(directory: Path) -> dict[str, Any]:
    return read_manifest(Path(directory), migrate=True)


def checked_design(directory: Path, manifest: dict[str, Any] | None = None) -> SweepDesign:
    """The design of the sweep folder ``directory`` (its ``sweep.toml`` and ``base.toml``),
    its manifest checked against it: an edited ``manifest.json`` (another ``n_runs``,
    ``chunk_size``, ``design_hash``, ``parameters``, ...) is refused, never trusted.

    Raises
    ------
    DipolarNavError
        One line naming the manifest's entry that the folder's design contradicts.
    """
    directory = Path(directory)
    if manifest is None:
        manifest = _read_manifest(directory)
    design = SweepDesign.from_directory(directory)
    expected = _manifest(design)
    mine = expected["resolved_hash"]
    if manifest.get("resolved_hash", mine) != mine:  # format 1 has none
        raise DipolarNavError(f"{directory / 'sweep.toml'} or {directory / 'base.toml'} is not "
                              f"what the sweep was made with (the design they give differs "
                              f"from manifest.json's); restore them, or choose another --out")
    problem = manifest_problem(directory / "manifest.json", manifest, expected)
    if problem is not None:
        raise DipolarNavError(problem)
    return design


def load_results(directory: str | Path):
    """All results of a sweep folder as one table, sorted by run id.

    Parameters
    ----------
    directory : str or Path
        The sweep's output folder. Of a sweep's folder (one with a manifest), exactly the
        part files its commit log names are read, each checked against its SHA-256 and
        against the folder's design as ``--resume`` checks them (a line naming a chunk the
        sweep does not have, or other runs than its chunk's, is a bad part); other files in
        ``results/`` are ignored. Without a manifest, every ``results/part-*.parquet``.

    Returns
    -------
    pyarrow.Table

    Raises
    ------
    ScenarioError
        If the folder holds no results, or part files cannot be read or do not fit the others
        (one line per bad file, all at once, and the command that computes their runs again).
    DipolarNavError
        If ``manifest.json`` contradicts the folder's ``sweep.toml`` and ``base.toml`` (an
        edited ``n_runs``, ``chunk_size``, ``design_hash``, ``parameters``...): one line
        naming the entry.
    """
    directory = check_path(directory, "directory")
    results = directory / "results"
    problems: list[str] = []
    unread: list[int] = []
    tables = []
    if (directory / "manifest.json").is_file() and \
            (manifest := read_manifest(directory, migrate=True))["format"] == MANIFEST_FORMAT:
        # The manifest checked against the folder's design, and only the parts the sweep
        # committed, each as committed and of one of its chunks (as --resume checks them).
        design = checked_design(directory, manifest)
        tables, problems, unread = read_committed(results, design)
        if not tables and not problems:
            raise ScenarioError(f"{directory}: no sweep results yet (no part committed in "
                                f"parts.jsonl)")
    else:
        files = sorted(results.glob("part-*.parquet")) if results.is_dir() else []
        if not files:
            raise ScenarioError(f"{directory}: no sweep results (no results/part-*.parquet "
                                f"files); is it a sweep's output folder, and has a chunk finished?")
        for path in files:
            try:
                tables.append(pq.read_table(path))
            except (OSError, pa.ArrowException) as err:
                problems.append(f"{path}: not a readable Parquet file ({str(err).splitlines()[0]})")
    if problems:  # every bad file at once, not one per attempt
        command = shlex.join(["dipolarnav", "sweep", "--out", str(directory), "--resume"])
        hint = (f"runs {describe_runs(unread)} cannot be read; " if unread else "")
        raise ScenarioError([*problems, f"{directory}: {hint}{command} computes them again"])
    try:
        table = pa.concat_tables(_null_columns_typed(tables), promote_options="permissive")
    except pa.ArrowException as err:
        raise ScenarioError(f"{results}: the part files do not have the same columns ({err})") from err
    if "run" not in table.column_names:
        raise ScenarioError(f"{results}: the results have no 'run' column")
    return table.sort_by("run")


def load_design(directory: str | Path) -> SweepDesign:
    """The design of a sweep folder (``sweep.toml`` with ``base.toml`` as the base).

    Raises
    ------
    DipolarNavError
        If ``directory`` is not a sweep folder, or its manifest contradicts its design.
    """
    directory = Path(directory)
    if not (directory / "manifest.json").is_file():
        if _unfinished_creation(directory) and (directory / "sweep.toml").is_file() \
                and (directory / "base.toml").is_file():
            return SweepDesign.from_directory(directory)  # both are written atomically
        raise DipolarNavError(f"{directory}: not a sweep folder (no manifest.json; written by "
                              f"'dipolarnav sweep')")
    return checked_design(directory)


def _is_temporary(name: str) -> bool:
    return name.startswith(".") and name.endswith(".tmp")


def _unfinished_creation(out: Path) -> bool:
    """``out`` holds nothing but what the making of a sweep folder writes before its manifest
    (a sweep killed while it made the folder)."""
    try:
        names = [p.name for p in out.iterdir()]
        inside = [p.name for p in (out / "results").iterdir()] if (out / "results").is_dir() else []
    except OSError:
        return False
    return (all(n in CREATION_FILES or _is_temporary(n) for n in names)
            and all(_is_temporary(n) for n in inside))


def _write_folder_file(out: Path, name: str, contents: str) -> None:
    try:
        atomic_write(out / name, contents)
    except OSError as err:
        raise DipolarNavError(f"--out {out}: {cannot_write(out / name, err)}") from None


def _create(design: SweepDesign, out: Path) -> None:
    """Make the folder's files, the manifest last: until it is there, the folder is an
    unfinished creation that the next sweep makes again."""
    results = out / "results"
    try:
        results.mkdir(exist_ok=True)
        for stale in results.iterdir():
            stale.unlink()
    except OSError as err:
        raise DipolarNavError(f"--out {out}: {cannot_write(results, err)}") from None
    _write_folder_file(out, "sweep.toml", design.text)
    _write_folder_file(out, "base.toml", design.base_toml())
    _write_folder_file(out, PARTS_LOG, "")
    _write_folder_file(out, "manifest.json", json.dumps(_manifest(design), indent=2) + "\n")


_PART_NAME = re.compile(r"part-(\d{6})\.parquet")


def _migrate(design: SweepDesign, out: Path, notes: list[str], folder: SweepDesign) -> dict[int, Part]:
    """A folder of manifest format 1 (no checksums): adopt every part that reads back with
    exactly its chunk's runs, record its checksum, and write the manifest of format 2."""
    results = out / "results"
    good: dict[int, Part] = {}
    bad = []
    for path in sorted(results.glob("part-*.parquet")):
        match = _PART_NAME.fullmatch(path.name)
        if match is None or not 0 <= int(match[1]) < design.n_chunks:
            continue  # a stray: named by the caller
        chunk = int(match[1])
        runs = design.chunk_runs(chunk)
        try:
            found = pq.read_table(path, columns=["run"])["run"].to_pylist()
        except (OSError, pa.ArrowException, KeyError) as err:
            bad.append(f"{path}: cannot be read as Parquet ({str(err).splitlines()[0]}); its runs "
                       f"{describe_runs(list(runs))} are computed again")
            continue
        if found != list(runs):
            bad.append(f"{path}: holds runs {describe_runs(found)}, not those of chunk {chunk} "
                       f"({describe_runs(list(runs))}); they are computed again")
            continue
        size, digest = file_sha256(path)
        good[chunk] = Part(chunk, path.name, size, digest, runs.start, len(runs))
    write_log(results, good.values())
    # The manifest of the folder's own files (the design given may spell them otherwise).
    atomic_write(out / "manifest.json", json.dumps(_manifest(folder), indent=2) + "\n")
    notes.append(f"{out}: a sweep folder of manifest format 1 (no checksums), migrated to format "
                 f"{MANIFEST_FORMAT}: {len(good)} part files verified by reading them back")
    notes.extend(bad)
    return good


def _verify(design: SweepDesign, out: Path, notes: list[str]) -> dict[int, Part]:
    """The committed parts that are as committed; one note per part that is not (its runs are
    computed again). The log is rewritten with the good ones."""
    results = out / "results"
    committed, torn = read_log(results)
    good: dict[int, Part] = {}
    for chunk, part in sorted(committed.items()):
        path = results / part.file
        why = chunk_problem(part, design)
        if not 0 <= chunk < design.n_chunks:
            notes.append(f"{path}: {why}; ignored")
            continue
        runs = design.chunk_runs(chunk)
        if why is not None:
            notes.append(f"{path}: {why}; they are computed again")
        elif (why := check_part(results, part)) is not None:
            notes.append(f"{path}: {why}; its runs {describe_runs(list(runs))} are computed again")
        else:
            good[chunk] = part
    if torn:
        notes.append(f"{out / PARTS_LOG}: {torn} torn line(s) ignored (a commit was killed "
                     f"while it was written)")
    if torn or len(good) != len(committed):
        write_log(results, good.values())
    return good


def _prepare(design: SweepDesign, out: Path, resume: bool, lock: FolderLock,
             notes: list[str]) -> set[int]:
    """Create or check the output folder (under ``lock``); return the chunks already written
    and verified. What was found wrong (and is repaired) is appended to ``notes``."""
    if out.exists() and not out.is_dir():
        raise DipolarNavError(f"--out {out}: exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise DipolarNavError(f"--out {out}: {cannot_write(out, err)}") from None
    lock.acquire()
    has_manifest = (out / "manifest.json").is_file()
    if has_manifest and not resume:
        raise DipolarNavError(f"--out {out}: already holds a sweep; pass --resume to continue it, "
                              f"or choose another --out")
    if not has_manifest:
        if not _unfinished_creation(out):
            raise DipolarNavError(f"--out {out}: exists, is not empty and is not a sweep folder; "
                                  f"choose another --out")
        if any(p.name != LOCK for p in out.iterdir()):
            notes.append(f"{out}: its making was interrupted (no manifest.json yet); made again")
        _create(design, out)
        return set()
    manifest = _read_manifest(out)
    try:
        folder = checked_design(out, manifest)
    except DipolarNavError as err:
        raise DipolarNavError(f"--resume: {err}") from None
    mine = resolved_design_hash(folder)
    if mine != resolved_design_hash(design):
        raise DipolarNavError(
            f"--resume: {out} holds a different sweep ({manifest.get('name')!r}, design "
            f"{str(manifest.get('design_hash'))[:12]}; this design is {design.design_hash[:12]}); "
            f"choose another --out")
    results = out / "results"
    try:
        results.mkdir(exist_ok=True)
        for place in (out, results):  # left by an interrupted write (we hold the lock)
            for stale in place.iterdir():
                if _is_temporary(stale.name):
                    stale.unlink()
        if manifest["format"] in MIGRATED_FORMATS:
            good = _migrate(design, out, notes, folder)
        else:
            good = _verify(design, out, notes)
    except OSError as err:
        raise DipolarNavError(f"--resume {out}: {cannot_write(results, err)}") from None
    committed_files = {p.file for p in good.values()}
    strays = sorted(p.name for p in results.iterdir()
                    if p.name not in committed_files
                    and not (_PART_NAME.fullmatch(p.name)
                             and int(p.name[5:11]) < design.n_chunks))
    if strays:
        shown = ", ".join(repr(s) for s in strays[:5]) + (f" and {len(strays) - 5} more"
                                                          if len(strays) > 5 else "")
        notes.append(f"{results}: {len(strays)} file(s) this sweep did not write are ignored: "
                     f"{shown}")
    return set(good)


def _write_part(results: Path, chunk: int, table: pa.Table) -> Part:
    """Write a chunk's rows atomically and commit them (the file, then its line in the log)."""
    final = results / _PART.format(chunk)
    written: list[tuple[int, str]] = []

    def parquet(tmp: Path) -> None:
        pq.write_table(table, tmp)
        written.append(file_sha256(tmp))

    atomic_write(final, parquet)
    size, digest = written[0]
    part = Part(chunk, final.name, size, digest, int(table["run"][0].as_py()), table.num_rows)
    append_log(results, part)
    return part


def _runs_written(design: SweepDesign, out: Path) -> int:
    committed = read_log(out / "results")[0]
    return sum(p.n_runs for c, p in committed.items() if 0 <= c < design.n_chunks)


# -- execution ---------------------------------------------------------------------------
#: Worker processes of a local Dask cluster per core, and the memory each takes (a Python
#: process with NumPy, PyArrow and the compiled kernels loaded).
_WORKERS_PER_CORE = 4
_WORKER_BYTES = 250e6


def _memory_bytes() -> float:
    """The machine's physical memory (``inf`` where the system does not say)."""
    try:
        return float(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (AttributeError, ValueError, OSError):
        return float("inf")


def _most_local_workers() -> int:
    """The most worker processes a local cluster may start on this machine."""
    by_memory = _memory_bytes() / _WORKER_BYTES
    return max(1, int(min(_cpu_count() * _WORKERS_PER_CORE, by_memory)))


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


class _Stop(Exception):
    """Raised by ``write`` (or the Dask loop) to stop the sweep: ``message`` says why, ``lost``
    how many computed runs could not be written."""

    def __init__(self, message: str, lost: int = 0):
        super().__init__(message)
        self.lost = lost


@contextlib.contextmanager
def _interrupt_after():
    """Ctrl-C in the block takes effect when it ends, so that what it writes and what it
    counts agree (the interrupted sweep says how many runs are written: it must be what the
    folder holds). Only in the main thread, the one Python's SIGINT handler interrupts."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if caught:
            signal.raise_signal(signal.SIGINT)  # as the handler before would have had it


class _Todo:
    """The chunks still to run, in order, without a list of them (a sweep may have 10^7)."""

    def __init__(self, n_chunks: int, done: set[int]):
        self.n_chunks, self.done = n_chunks, done

    def __len__(self) -> int:
        return self.n_chunks - sum(1 for c in self.done if 0 <= c < self.n_chunks)

    def __iter__(self):
        return (c for c in range(self.n_chunks) if c not in self.done)


def _local(design: SweepDesign, chunks, workers: int, write: Callable) -> None:
    pool_size = max(1, min(workers, len(chunks)))
    per_chunk = max(1, workers // pool_size)
    pool = concurrent.futures.ThreadPoolExecutor(max_workers=pool_size)
    waiting = iter(chunks)
    futures: dict[concurrent.futures.Future, int] = {}

    def top_up() -> None:  # a few chunks queued per thread, not every chunk at once
        while len(futures) < 2 * pool_size and (chunk := next(waiting, None)) is not None:
            futures[pool.submit(chunk_table, design, chunk, workers=per_chunk)] = chunk

    try:
        top_up()
        while futures:
            done, _ = concurrent.futures.wait(futures,
                                              return_when=concurrent.futures.FIRST_COMPLETED)
            for future in done:
                write(futures.pop(future), future.result())
            top_up()
    except BaseException as err:
        # Ctrl-C (or an error): no new chunks; those running finish (a chunk takes well
        # under a second or so) and are written, so no finished work is lost. After a failed
        # write (a full disk) nothing more is written, and the runs lost are counted.
        for future in futures:
            future.cancel()
        pool.shutdown(wait=True)
        finished = [(c, f) for f, c in futures.items()
                    if f.done() and not f.cancelled() and f.exception() is None]
        if isinstance(err, _Stop):
            err.lost += sum(f.result().num_rows for _, f in finished)
        else:
            for chunk, future in finished:
                write(chunk, future.result())
        raise
    pool.shutdown(wait=True)


#: Seconds the probe of a ``--scheduler`` address waits for the Dask handshake (the same
#: timeout the client is given).
SCHEDULER_TIMEOUT = 10.0
#: A Dask cluster with no worker for this many seconds is taken as dead: the sweep stops.
NO_WORKER_TIMEOUT = 60.0
# The largest first frame-length a Dask handshake can plausibly announce (it is a few KiB).
_MAX_HANDSHAKE = 1 << 26


def _probe_scheduler(address: str, timeout: float) -> None:
    """Raise :class:`DipolarNavError` unless something at ``address`` (``tcp://host:port``)
    speaks first as a Dask server does (it sends its handshake on connection, a message of a
    few KiB): the Dask client itself waits forever on a server that says nothing and tries to
    allocate what an HTTP error page's first 8 bytes say."""
    import socket

    from distributed.comm import parse_address, parse_host_port

    scheme, location = parse_address(address)
    if scheme != "tcp":
        return  # tls://, ws://, inproc://: the client's own checks
    host, port = parse_host_port(location)
    prefix = f"no Dask scheduler answered at {address}"
    try:
        with socket.create_connection((host, port), timeout=timeout) as sock:
            sock.settimeout(timeout)
            header = b""
            deadline = time.monotonic() + timeout
            while len(header) < 8:
                sock.settimeout(max(0.01, deadline - time.monotonic()))
                data = sock.recv(8 - len(header))
                if not data:
                    raise DipolarNavError(f"{prefix}: the connection was closed without a word")
                header += data
            sock.settimeout(0.2)
            with contextlib.suppress(OSError):
                header += sock.recv(72)
    except TimeoutError:
        raise DipolarNavError(f"{prefix}: nothing came back within {timeout:g} s (a Dask "
                              f"scheduler greets first; is it another kind of server?)") from None
    except OSError as err:
        raise DipolarNavError(f"{prefix}: {err.strerror or err}") from None
    if int.from_bytes(header[:8], "little") > _MAX_HANDSHAKE:
        said = header.decode("ascii", "replace").splitlines()[0][:60]
        raise DipolarNavError(f"{prefix}: it answered {said!r}, which is not the Dask protocol")


def _dask_client(scheduler: str | None, local_cluster: int | None):
    option = f"--scheduler {scheduler}" if scheduler is not None else "--local-cluster"
    try:
        import distributed
    except ImportError:
        raise DipolarNavError(f"{option}: Dask is not installed; {_CLUSTER_HINT}") from None
    _route_dask_logs()
    if scheduler is not None:
        try:
            _probe_scheduler(scheduler, SCHEDULER_TIMEOUT)
            return distributed.Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT:g}s"), None
        except DipolarNavError as err:
            raise DipolarNavError(f"--scheduler: {err}") from None
        except (OSError, TimeoutError, ValueError, TypeError) as err:
            # ValueError: an address Dask cannot parse ("missing port number", "").
            raise DipolarNavError(f"{option}: cannot connect to the scheduler ({err})") from None
        except Exception as err:  # MemoryError and the like: what answered is not Dask
            raise DipolarNavError(f"--scheduler: no Dask scheduler answered at {scheduler}: "
                                  f"{type(err).__name__}: {_first_line(err)}") from None
    try:
        cluster = distributed.LocalCluster(n_workers=local_cluster, threads_per_worker=1,
                                           processes=True, dashboard_address=":0")
    except Exception as err:  # e.g. "Nanny failed to start" (a worker killed while starting)
        raise DipolarNavError(f"--local-cluster {local_cluster}: the Dask cluster did not start "
                              f"({type(err).__name__}: {_first_line(err)})") from None
    try:
        return distributed.Client(cluster), cluster
    except Exception as err:
        cluster.close()
        raise DipolarNavError(f"--local-cluster {local_cluster}: cannot connect to the cluster "
                              f"it started ({_first_line(err)})") from None


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


class _ToProjectLog(logging.Handler):
    """Hands Dask's log records to the ``dipolarnav.dask`` logger, one line each (no
    tracebacks) and at most as warnings: what Dask reports while it recovers (a worker
    restarted, a result gathered again) is not an error of the sweep, which reports its own.
    ``--quiet`` (or the application's logging set-up) then decides what is shown. A record
    with no text (a killed worker's nanny logs several) is dropped, unless it carries an
    exception: then that exception's first line, named after the logger, is the line."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            message = record.getMessage().strip()
        except Exception:
            message = str(record.msg).strip()
        if not message:
            exc = record.exc_info[1] if record.exc_info else None
            if exc is None:
                return  # an empty line says nothing ("dipolarnav: warning: distributed.nanny")
            message = f"{record.name}: {type(exc).__name__}: {_first_line(exc)}"
        logging.getLogger("dipolarnav.dask").log(
            min(record.levelno, logging.WARNING), "%s", message.splitlines()[0])


_DASK_LOGGERS = ("distributed", "bokeh", "tornado")


def _route_dask_logs() -> None:
    """Dask's loggers (``distributed`` and every ``distributed.*`` that Dask's logging
    configuration gave a handler of its own, ``bokeh``, ``tornado``) log through the
    project's."""
    handler = _ToProjectLog()
    names = [name for name in logging.root.manager.loggerDict
             if name.split(".")[0] in _DASK_LOGGERS]
    for name in {*names, *_DASK_LOGGERS}:
        logger = logging.getLogger(name)
        for old in list(logger.handlers):
            logger.removeHandler(old)
        if name in _DASK_LOGGERS:
            logger.addHandler(handler)
            logger.propagate = False
        else:
            logger.propagate = True  # to its top-level logger, hence to the handler
    asyncio_log = logging.getLogger("asyncio")
    if not any(isinstance(f, _DaskLeftovers) for f in asyncio_log.filters):
        asyncio_log.addFilter(_DaskLeftovers())


class _DaskLeftovers(logging.Filter):
    """Drops asyncio's "Task exception was never retrieved" about Dask's own tasks (a gather
    given up when the cluster died, reported by the garbage collector as the process ends),
    and nothing else."""

    def filter(self, record: logging.LogRecord) -> bool:
        exc = record.exc_info[1] if record.exc_info else None
        if exc is None and isinstance(record.args, dict):  # asyncio puts it in the context
            exc = record.args.get("exception")
        return not (exc is not None and type(exc).__module__.startswith("distributed"))


def _dask(design: SweepDesign, chunks, client, write: Callable,
          runs_left: Callable[[], str]) -> None:
    import distributed

    payload = (design.text, design.base_toml(), design.source)
    prefix = f"dipolarnav-{design.design_hash[:12]}"
    try:
        window = max(64, 4 * sum(client.nthreads().values()))
    except Exception:
        window = 64
    waiting = iter(chunks)
    futures: dict[Any, int] = {}
    pending: set = set()

    def top_up() -> None:  # a window of tasks on the cluster, not one per chunk at once
        while len(pending) < window and (c := next(waiting, None)) is not None:
            future = client.submit(_dask_chunk, payload, c, key=f"{prefix}-chunk-{c:06d}",
                                   pure=False)
            futures[future] = c
            pending.add(future)

    failed: dict[int, str] = {}
    alone_since: float | None = None
    try:
        top_up()
        while pending:
            try:
                done, _ = distributed.wait(list(pending), timeout=1.0,
                                           return_when="FIRST_COMPLETED")
            except TimeoutError:  # nothing finished within the second
                done = set()
            for future in done:
                chunk = futures[future]
                if future.status == "finished":
                    try:
                        table = future.result(timeout=10)
                    except Exception:  # lost with its worker before it was fetched: the
                        continue       # scheduler computes it again
                    pending.discard(future)
                    write(chunk, table)
                    future.release()
                elif future.status == "lost":  # its result died with a worker: the
                    continue                   # scheduler computes it again
                else:  # "error" (KilledWorker: its workers died) or "cancelled"
                    pending.discard(future)
                    err = future.exception() if future.status == "error" else None
                    failed[chunk] = (type(err).__name__ if err is not None else future.status)
            if not failed:
                top_up()
            if not pending:
                break
            try:
                n_workers = len(client.nthreads())
            except Exception:  # the scheduler is gone too
                n_workers = 0
            now = time.monotonic()
            if n_workers:
                alone_since = None
            elif alone_since is None:
                alone_since = now
            elif now - alone_since > NO_WORKER_TIMEOUT:
                raise _Stop(f"the Dask cluster has had no worker for {NO_WORKER_TIMEOUT:g} s "
                            f"(killed?); the sweep stopped: {runs_left()}")
        if failed:
            kinds = ", ".join(kind + (": the workers running them died" if kind == "KilledWorker"
                                      else "") for kind in sorted(set(failed.values())))
            raise _Stop(f"{len(failed)} chunk(s) failed on the Dask cluster ({kinds}); the sweep "
                        f"stopped: {runs_left()}")
    finally:
        with contextlib.suppress(Exception):
            client.cancel([f for f in pending if not f.done()])


class SweepStopped(DipolarNavError):
    """The sweep stopped before it completed (a full disk, a read-only folder, a Dask cluster
    that died): the chunks written are kept; ``resume_command`` continues. ``runs_lost`` runs
    were computed but could not be written; ``exit_code`` is 1 if any were, else 2."""

    def __init__(self, message: str, result: SweepResult, resume_command: str, runs_lost: int):
        super().__init__(f"{message}; continue with: {resume_command}")
        self.reason = message
        self.result = result
        self.resume_command = resume_command
        self.runs_lost = runs_lost
        self.exit_code = 1 if runs_lost else 2

    def __reduce__(self):
        # As SweepInterrupted's: the default rebuilds from the message alone, which __init__
        # refuses (a sweep on Dask sends its errors between processes by pickle).
        return (type(self), (self.reason, self.result, self.resume_command, self.runs_lost),
                self.__dict__)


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
        Continue the sweep in ``out_dir``: the parts already committed are verified against
        their checksums and kept; the runs of the others (missing, damaged) are computed.
        Refused if ``out_dir`` holds a different design (compared resolved: defaults written
        out or left out are the same design).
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
        ``notes`` lists what was found wrong in the folder and repaired (also logged as
        warnings of the ``dipolarnav.sweep`` logger).

    Raises
    ------
    ScenarioError
        If the design is invalid or a run's scenario cannot be built (checked for every run
        before any simulation).
    DipolarNavError
        For an unusable output folder (or one another sweep is writing), a different design
        on ``resume``, Dask missing, or a scheduler address where no Dask scheduler answers.
    SweepStopped
        If a file cannot be written (full disk, read-only folder) or the Dask cluster died:
        the chunks written are kept (a ``DipolarNavError``).
    SweepInterrupted
        On Ctrl-C, after the finished chunks are written (a ``KeyboardInterrupt``).
    """
    start = time.perf_counter()
    out = check_path(out_dir, "out_dir")
    if design_or_path is not None and not isinstance(design_or_path, SweepDesign):
        design_or_path = check_path(design_or_path, "design_or_path")
    if scheduler is not None and not isinstance(scheduler, str):
        raise DipolarNavError(f"--scheduler: must be an address such as tcp://host:8786, got "
                              f"{describe(scheduler)}")
    resume = check_flag(resume, "resume")
    summarize = check_flag(summarize, "summarize")
    if scheduler is not None and local_cluster is not None:
        raise DipolarNavError("--scheduler and --local-cluster: give one of the two")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise DipolarNavError(f"--workers: must be a positive integer, got {workers!r}")
    if local_cluster is not None and (isinstance(local_cluster, bool)
                                      or not isinstance(local_cluster, int) or local_cluster < 1):
        raise DipolarNavError(f"--local-cluster: must be a positive integer, got "
                              f"{describe(local_cluster)}")
    if local_cluster is not None and local_cluster > (most := _most_local_workers()):
        raise DipolarNavError(
            f"--local-cluster {describe(local_cluster)}: this machine holds at most {most} "
            f"worker processes ({_cpu_count()} cores x {_WORKERS_PER_CORE}, and "
            f"{_memory_bytes() / 1e9:.3g} GB of memory at about {_WORKER_BYTES / 1e6:.0f} MB "
            f"a worker); use fewer, or --scheduler for a cluster of machines")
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
    lock = FolderLock(out)
    resume_cmd = resume_command(design_or_path, out)
    log = logging.getLogger("dipolarnav.sweep")
    try:
        if use_dask:  # before the folder is made, so that a bad address leaves nothing behind
            client, cluster = _dask_client(scheduler, local_cluster)
        notes: list[str] = []
        done = _prepare(design, out, resume, lock, notes)
        for note in notes:
            log.warning("%s", note)
        todo = _Todo(design.n_chunks, done)
        result = SweepResult(directory=out, design=design, n_runs=design.n_runs, notes=notes)
        n_todo = design.n_runs - sum(len(design.chunk_runs(c)) for c in done)
        n_before = design.n_runs - n_todo
        bar = None
        callback = progress if callable(progress) else None
        show = progress if isinstance(progress, bool) else (progress is None
                                                            and sys.stderr.isatty())
        if show and n_todo:
            label = f"sweep {design.name}" + (f" ({n_before} done before)" if n_before else "")
            bar = ProgressBar(n_todo, label, unit="runs", stream=stream)
        results_dir = out / "results"
        committed = set(done)

        def runs_left() -> str:
            return (f"{n_before + result.runs_computed} of {design.n_runs} runs are written in "
                    f"{results_dir}")

        def write(chunk: int, table: pa.Table) -> None:
            if chunk in committed:  # a second result of a chunk is ignored
                return
            expected = design.chunk_runs(chunk)
            if table["run"].to_pylist() != list(expected):  # never commit a wrong part
                raise _Stop(f"chunk {chunk}: its result holds runs other than "
                            f"{describe_runs(list(expected))} (a bug: please report it)")
            with _interrupt_after():  # a part is written and counted, or neither
                try:
                    _write_part(results_dir, chunk, table)
                except OSError as err:
                    raise _Stop(f"{cannot_write(results_dir / _PART.format(chunk), err)}; the "
                                f"sweep stopped", lost=table.num_rows) from None
                committed.add(chunk)
                result.runs_computed += table.num_rows
                result.chunks_written.append(chunk)
            if bar is not None:
                bar.update(result.runs_computed)
            if callback is not None:
                callback(result.runs_computed, n_todo)

        try:
            if len(todo) and use_dask:
                _dask(design, todo, client, write, runs_left)
            elif len(todo):
                if not design.is_fleet and progress is not False:  # as 'run' says it
                    from ..engines._simulate import compile_kernel

                    compile_kernel(design.scenario_for(design.chunk_runs(next(iter(todo)))[0]),
                                   notice=True, stream=stream)
                _local(design, todo, workers or _cpu_count(), write)
        except KeyboardInterrupt:
            _finish(result, bar, start, summarize)
            raise SweepInterrupted(result, resume_cmd) from None
        except _Stop as stop:
            _finish(result, bar, start, False)
            message = str(stop)
            if stop.lost:
                message += (f": {stop.lost} computed runs are lost (not written); "
                            f"{runs_left()}")
            raise SweepStopped(message, result, resume_cmd, stop.lost) from None
        result.completed = True
        try:
            _finish(result, bar, start, summarize)
        except KeyboardInterrupt:  # while the summary is written: --resume writes it again
            raise SweepInterrupted(result, resume_cmd) from None
        except OSError as err:
            where = Path(err.filename) if err.filename else out
            raise SweepStopped(f"the summary: {cannot_write(where, err)}; all "
                               f"{design.n_runs} runs are written, --resume writes the "
                               f"summary again", result, resume_cmd, 0) from None
    finally:
        lock.release()
        if client is not None:
            with contextlib.suppress(Exception):
                client.close(timeout=10)
        if cluster is not None:
            with contextlib.suppress(Exception):
                cluster.close(timeout=10)
    return result


def summarize(table, parameters, *, directory: str | Path | None = None,
              reproduce: str = REPRODUCE):
    """Summarize a sweep's results table, of single vehicles or of fleets.

    Parameters
    ----------
    table : pyarrow.Table
        One row per run, with the contract's columns (as :func:`load_results` returns).
    parameters : sequence of str
        The swept key paths (columns of ``table``), in the order to report them;
        ``n_obstacles`` is always added.
    directory : str or Path, optional
        The sweep folder, used in the reproducing commands (``DIR`` if not given).
    reproduce : str
        The reproducing command, formatted with ``directory`` (shell-quoted) and ``run``.

    Returns
    -------
    SweepSummary or FleetSweepSummary
        A single-vehicle sweep's by :func:`dipolarnav.experiments._sweep_summary.summarize`; the rows of a
        fleet sweep (an ``outcome`` column, no ``status``) by
        :func:`dipolarnav.fleet.summarize_fleets` (``reproduce`` is then not used: each row
        holds its command).

    Raises
    ------
    DipolarNavError
        If the table lacks a required column or a parameter's column, or ``reproduce`` has
        a placeholder other than ``{directory}`` and ``{run}``.
    """
    if isinstance(table, pa.Table) and "outcome" in table.column_names \
            and "status" not in table.column_names:
        return summarize_fleets(table, check_strings(parameters, "parameters"),
                                directory=None if directory is None
                                else check_path(directory, "directory"))
    return summarize_runs(table, parameters, directory=directory, reproduce=reproduce)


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
    return its report."""
    manifest = _read_manifest(Path(directory))
    summary = summarize(load_results(directory), manifest["parameters"],
                        directory=str(directory))  # a fleet sweep's rows: summarize_fleets
    summary.write(directory)
    return summary.text()


def run_recorded(directory: str | Path,
                 run: int) -> tuple[Any, dict[str, Any] | None, bool]:
    """The scenario of run ``run`` of the sweep in ``directory`` (rebuilt from the folder
    alone), the row the sweep recorded for it (``None`` if its chunk is not written) and
    whether the sweep is a fleet sweep (whose runs, a fleet of one too, flew on the fleet
    kernel).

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
    chunk = run // design.chunk_size
    results = directory / "results"
    part = results / _PART.format(chunk)
    committed = read_log(results)[0].get(chunk)
    row = None
    legacy = _read_manifest(directory)["format"] in MIGRATED_FORMATS
    if committed is not None or (legacy and part.exists()):
        why = check_part(results, committed) if committed is not None else None
        try:
            if why is not None:
                raise OSError(why)
            table = pq.read_table(part)
        except (OSError, pa.ArrowException) as err:
            raise DipolarNavError(f"{part}: cannot be read as a results file ({err}); run the "
                                  f"sweep again with --resume, which recomputes it") from None
        rows = table.filter(pc.equal(table["run"], run)).to_pylist()
        row = rows[0] if rows else None
    return scenario, row, design.is_fleet
