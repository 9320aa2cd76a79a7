"""A sweep's output folder: made atomically, written by one process at a time, and holding
exactly the part files its commit log names (each with its SHA-256).

The folder (manifest format 2)::

    DIR/sweep.toml          the sweep file as given
    DIR/base.toml           the base scenario, resolved
    DIR/manifest.json       format 2, name, n_runs, n_points, chunk_size, design_hash,
                            resolved_hash, parameters, dipolarnav_version, parts_log
    DIR/parts.jsonl         the commit log: one JSON line per committed part file,
                            {"chunk", "file", "bytes", "sha256", "first_run", "n_runs"}
                            (beside the manifest: DIR/results holds Parquet files only)
    DIR/results/part-NNNNNN.parquet   one file per chunk, written atomically
    DIR/.lock               held (``flock``) by the process writing the folder

``manifest.json`` is written last, atomically: a folder without it is an unfinished creation
that the next ``sweep`` (with or without ``--resume``) starts again. A part counts only once
its line is in the commit log, so a file the log does not name (a copy, a stray, a part whose
writer was killed before it committed) is never read as a result. The log is appended to
(one line per part, not a rewrite of the manifest per part) and compacted on every resume.
"""

from __future__ import annotations

import contextlib
import datetime
import errno
import hashlib
import inspect
import json
import math
import os
import socket
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from .._errors import DipolarNavError

__all__ = ["MANIFEST_FORMAT", "Part", "FolderLock", "atomic_write", "cannot_write",
           "plain", "resolved_design_hash", "read_manifest", "read_log", "write_log", "append_log",
           "file_sha256", "check_part", "chunk_problem", "manifest_problem", "PART", "PARTS_LOG"]

MANIFEST_FORMAT = 2
#: Formats an older dipolarnav wrote that a resume migrates (format 1: no checksums).
MIGRATED_FORMATS = (1,)
PART = "part-{:06d}.parquet"
PARTS_LOG = "parts.jsonl"
LOCK = ".lock"
#: What an unfinished creation may have left in DIR (besides temporary files).
CREATION_FILES = frozenset({LOCK, "sweep.toml", "base.toml", "results", PARTS_LOG})


# -- writing files ---------------------------------------------------------------------------
def cannot_write(path: Path, err: OSError) -> str:
    """One line for a failed write: the file and the system's reason (disk full, read-only)."""
    reason = err.strerror or str(err)
    if err.errno == errno.ENOSPC:
        reason = "no space left on the device"
    elif err.errno in (errno.EROFS,):
        reason = "the file system is read-only"
    elif isinstance(err, PermissionError):
        reason = "permission denied (a read-only folder?)"
    return f"{path}: cannot write it ({reason})"


def _umask() -> int:
    """The process's umask, read without changing it (``/proc/self/status`` on Linux; else
    set and restored at once)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write(path: str | os.PathLike, write: Callable[[Path], Any] | str | bytes) -> Path:
    """Write ``path`` all or nothing: into a temporary file beside it, flushed to disk, then
    renamed over ``path``. ``write`` is the contents (text or bytes) or a function that writes
    the temporary file it is given. On any error the temporary file is removed and ``path`` is
    as it was."""
    path = Path(path)
    fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    tmp = Path(name)
    try:
        if isinstance(write, str | bytes):
            data = write.encode("utf-8") if isinstance(write, str) else write
            with os.fdopen(fd, "wb") as fh:
                fh.write(data)
                fh.flush()
                os.fsync(fh.fileno())
        else:
            os.close(fd)
            write(tmp)
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
        # mkstemp makes the file 0600: give it the mode any new file gets (0644 under the
        # usual umask 022), as the files of 'dipolarnav run' have.
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


def file_sha256(path: Path) -> tuple[int, str]:
    """Size and SHA-256 (hex) of a file."""
    digest = hashlib.sha256()
    size = 0
    with open(path, "rb") as fh:
        while block := fh.read(1 << 20):
            digest.update(block)
            size += len(block)
    return size, digest.hexdigest()


# -- the design's identity -------------------------------------------------------------------
def _generator_defaults(generator: Callable) -> dict[str, Any]:
    """The keywords a sweep may give a generator, with the generator's own defaults."""
    fixed = {"vehicle_radius", "goal"}  # taken from the scenario, not from the sweep
    return {name: p.default for name, p in inspect.signature(generator).parameters.items()
            if p.kind is p.KEYWORD_ONLY and p.default is not p.empty and name not in fixed}


def plain(v: Any) -> Any:
    """``v`` as JSON holds it, for a design's hash: keys as strings, sequences as lists (a
    generator's default ``(5.0, 20.0)`` is the file's ``[5, 20]``, which the design converts
    to ``[5.0, 20.0]``: numbers are already of their key's kind), and an infinite or NaN
    float (the paper's ``max_speed = inf``) as the string ``"float:inf"`` (no string of a
    scenario file looks like that); finite values unchanged, so that the hashes of finite
    designs stay what they were."""
    if isinstance(v, dict):
        return {str(k): plain(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [plain(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return f"float:{v!r}"
    return v


def _floats(v):
    """Fleet-file contents with every number a float."""
    if isinstance(v, dict):
        return {k: _floats(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_floats(x) for x in v]
    if isinstance(v, int) and not isinstance(v, bool):
        return float(v)
    return v


def resolved_design_hash(design) -> str:
    """SHA-256 of what decides a sweep's runs, however the file spells it: the generators'
    keywords with their defaults filled in, ``[set]`` applied to the base scenario (a value
    equal to the base's changes nothing), numbers of a number key as floats (``20`` is
    ``20.0``). Two designs with the same
    resolved hash give the same runs under the same ids."""
    from ..scenarios import worlds
    prefixes = ("random_world.", "random_start.")
    scenario_set = [(p, v) for p, v in design.set.items() if not p.startswith(prefixes)]
    base = design.base_data_with(scenario_set)
    if getattr(design, "is_fleet", False):
        # A fleet's base is its file's contents (its generator kept): numbers as floats, so
        # that 20 and 20.0 are one value (no integer key takes a non-integral number).
        base = _floats(base)
    base.pop("name", None)  # each run is renamed after the sweep
    base.pop("description", None)
    generators = {}
    for table, function in (("random_world", worlds.random_world),
                            ("random_start", worlds.random_start)):
        given = getattr(design, table)
        if given is None:
            generators[table] = None
            continue
        options = {**_generator_defaults(function), **given}
        options.update({p.partition(".")[2]: v for p, v in design.set.items()
                        if p.startswith(f"{table}.")})
        generators[table] = options
    if getattr(design, "is_fleet", False):
        generators["random_fleet"] = design.random_fleet
    canonical = {"name": design.name, "seed": design.seed, "replicates": design.replicates,
                 "chunk_size": design.chunk_size, "base": base,
                 "grid": [[k, v] for k, v in design.grid.items()],
                 "random": [[k, d, a] for k, (d, a) in design.random.items()], **generators}
    text = json.dumps(plain(canonical), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()


# -- the manifest and the commit log ---------------------------------------------------------
def read_manifest(directory: Path, *, migrate: bool = False) -> dict[str, Any]:
    """The manifest of a sweep folder (format 2; format 1 too if ``migrate``).

    Raises
    ------
    DipolarNavError
        If it cannot be read or is of another format (one line).
    """
    path = directory / "manifest.json"
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise DipolarNavError(f"{path}: cannot be read as a sweep manifest ({err})") from None
    formats = (MANIFEST_FORMAT, *MIGRATED_FORMATS) if migrate else (MANIFEST_FORMAT,)
    if not isinstance(manifest, dict) or manifest.get("format") not in formats:
        found = manifest.get("format") if isinstance(manifest, dict) else None
        raise DipolarNavError(f"{path}: a sweep manifest of format {found!r}, which this "
                              f"dipolarnav does not read (it reads format {MANIFEST_FORMAT}"
                              + (", and migrates format 1 on --resume)" if not migrate else ")"))
    return manifest


@dataclass(frozen=True)
class Part:
    """One committed part file: its chunk, name, size, SHA-256 and the runs it holds."""

    chunk: int
    file: str
    bytes: int
    sha256: str
    first_run: int
    n_runs: int


def _part_from(line: str) -> Part | None:
    try:
        fields = json.loads(line)
        part = Part(**fields)
    except (ValueError, TypeError):
        return None
    ok = (all(isinstance(getattr(part, k), int) and not isinstance(getattr(part, k), bool)
              for k in ("chunk", "bytes", "first_run", "n_runs"))
          and isinstance(part.sha256, str) and part.file == PART.format(part.chunk))
    return part if ok else None


def read_log(results: Path) -> tuple[dict[int, Part], int]:
    """The committed parts (by chunk; a later line of a chunk wins) and the number of lines
    that are not a part (a line torn by a kill while it was written)."""
    path = log_path(results)
    try:
        text = path.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        return {}, 0
    except OSError as err:  # a folder, unreadable: say so (it is not a write that failed)
        raise DipolarNavError(f"{path}: cannot be read as the sweep's commit log "
                              f"({err.strerror or err})") from None
    parts: dict[int, Part] = {}
    torn = 0
    for line in text.splitlines():
        if not line.strip():
            continue
        part = _part_from(line)
        if part is None:
            torn += 1
        else:
            parts[part.chunk] = part
    return parts, torn


def log_path(results: Path) -> Path:
    """The commit log of the parts in ``results`` (``DIR/results`` -> ``DIR/parts.jsonl``)."""
    return results.parent / PARTS_LOG


def _line(part: Part) -> str:
    return json.dumps(asdict(part), separators=(",", ":")) + "\n"


def write_log(results: Path, parts: Iterable[Part]) -> None:
    """Replace the commit log (atomically) by these parts."""
    atomic_write(log_path(results), "".join(_line(p) for p in sorted(parts, key=lambda p: p.chunk)))


def append_log(results: Path, part: Part) -> None:
    """Commit a part: append its line (one write, flushed to disk)."""
    path = log_path(results)
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        data = _line(part).encode()
        if os.fstat(fd).st_size and not _ends_with_newline(path):
            data = b"\n" + data  # after a torn line: start a line of our own
        os.write(fd, data)
        os.fsync(fd)
    finally:
        os.close(fd)


def _ends_with_newline(path: Path) -> bool:
    with open(path, "rb") as fh:
        fh.seek(-1, os.SEEK_END)
        return fh.read(1) == b"\n"


def check_part(results: Path, part: Part) -> str | None:
    """Why a committed part file is not the one committed (``None`` if it is)."""
    path = results / part.file
    try:
        size, digest = file_sha256(path)
    except FileNotFoundError:
        return "missing"
    except OSError as err:
        return f"cannot be read ({err.strerror or err})"
    if size == 0:
        return f"empty (0 of {part.bytes} bytes)"
    if size < part.bytes:
        return f"truncated ({size} of {part.bytes} bytes)"
    if size != part.bytes:
        return f"{size} bytes, not the {part.bytes} committed"
    if digest != part.sha256:
        return "changed since it was written (its SHA-256 differs from the commit log's)"
    return None


def chunk_problem(part: Part, design) -> str | None:
    """Why a commit-log line does not fit the sweep ``design`` (``None`` if it does): a chunk
    that is not one of the design's, or runs other than its chunk's. The one check of a
    committed part against the design, shared by ``--resume`` and by reading the results."""
    if not 0 <= part.chunk < design.n_chunks:
        return f"chunk {part.chunk} is not one of this sweep's (0 to {design.n_chunks - 1})"
    runs = design.chunk_runs(part.chunk)
    if (part.first_run, part.n_runs) != (runs.start, len(runs)):
        return (f"committed with runs {part.first_run} to {part.first_run + part.n_runs - 1}, "
                f"not those of chunk {part.chunk} ({describe_runs(list(runs))})")
    return None


#: The manifest's entries that its folder's design decides (checked on every read).
_MANIFEST_CHECKED = ("name", "n_runs", "n_points", "chunk_size", "design_hash", "resolved_hash",
                     "parameters", "parts_log")


def _short(v: Any) -> str:
    text = json.dumps(v) if not isinstance(v, str) else repr(v)
    return text if len(text) <= 70 else text[:67] + "..."


def manifest_problem(path: Path, manifest: dict[str, Any], expected: dict[str, Any]) -> str | None:
    """One line naming the first entry of ``manifest`` (read from ``path``) that differs from
    ``expected`` (the manifest the folder's own ``sweep.toml`` and ``base.toml`` give), or
    ``None``. An entry a format-1 manifest lacks is not a difference."""
    for key in _MANIFEST_CHECKED:
        if key not in expected:
            continue
        if key not in manifest:
            if manifest.get("format") in MIGRATED_FORMATS:
                continue
            return (f"{path}: {key}: missing (the folder's sweep.toml and base.toml give "
                    f"{_short(expected[key])}); manifest.json was edited: restore it, or run "
                    f"the sweep again into another --out")
        if manifest[key] != expected[key] or type(manifest[key]) is not type(expected[key]):
            return (f"{path}: {key}: is {_short(manifest[key])}, but the folder's sweep.toml and "
                    f"base.toml give {_short(expected[key])}; manifest.json was edited: restore "
                    f"it, or run the sweep again into another --out")
    return None


def read_committed(results: Path, design=None) -> tuple[list, list[str], list[int]]:
    """The tables of the committed parts of ``results`` that are as committed, one line per
    part that is not, and the runs of those parts. With ``design`` (the folder's), each
    line of the commit log is first checked against it (:func:`chunk_problem`), as a resume
    checks it: a line naming another chunk or other runs is a problem, not rows."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables, problems, unread = [], [], []
    for part in sorted(read_log(results)[0].values(), key=lambda p: p.chunk):
        path = results / part.file
        expected = list(range(part.first_run, part.first_run + part.n_runs))
        why = chunk_problem(part, design) if design is not None else None
        if why is not None:
            problems.append(f"{path}: {why}")
            if 0 <= part.chunk < design.n_chunks:
                unread += list(design.chunk_runs(part.chunk))
            continue
        why = check_part(results, part)
        if why is None:
            try:
                table = pq.read_table(path)
                if table.column("run").to_pylist() != expected:
                    why = "holds other runs than its chunk's"
                else:
                    tables.append(table)
            except (OSError, pa.ArrowException, KeyError) as err:
                why = f"not a readable Parquet file ({str(err).splitlines()[0]})"
        if why is not None:
            problems.append(f"{path}: {why}")
            unread += expected
    return tables, problems, unread


def describe_runs(runs: list[int]) -> str:
    """Run ids as ranges: ``0-9, 15, 20-24``."""
    out = []
    start = prev = None
    for r in sorted(runs):
        if prev is not None and r == prev + 1:
            prev = r
            continue
        if start is not None:
            out.append(f"{start}" if start == prev else f"{start}-{prev}")
        start = prev = r
    if start is not None:
        out.append(f"{start}" if start == prev else f"{start}-{prev}")
    return ", ".join(out)


# -- the lock --------------------------------------------------------------------------------
class FolderLock:
    """An exclusive lock on a sweep folder: ``flock`` on ``DIR/.lock``, which holds the pid,
    host and start time of its holder (for the message a second writer gets). The kernel
    drops the lock when its holder dies, however it dies, so a lock is never stale: a lock
    file left by a dead process is simply taken over."""

    def __init__(self, directory: Path):
        self.path = directory / LOCK
        self._fd: int | None = None

    def acquire(self) -> None:
        """Take the lock, or raise :class:`DipolarNavError` naming its holder (one line)."""
        try:
            import fcntl
        except ImportError:  # not POSIX: no lock (one writer is then the user's business)
            return
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as err:
            raise DipolarNavError(f"--out {self.path.parent}: {cannot_write(self.path, err)}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            if not self._still_the_file(fd):  # removed by a holder that just finished
                os.close(fd)
                return self.acquire()
        except OSError as err:
            holder = os.pread(fd, 300, 0).decode("utf-8", "replace").strip() or "another process"
            os.close(fd)
            if err.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise DipolarNavError(
                    f"--out {self.path.parent}: another 'dipolarnav sweep' is writing this folder "
                    f"({holder}); wait for it to finish or stop it, then --resume") from None
            raise DipolarNavError(f"--out {self.path.parent}: cannot lock it ({err.strerror})") from None
        started = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()} since {started}\n".encode(), 0)
        except OSError:  # the holder's name is only for the message
            pass
        self._fd = fd

    def _still_the_file(self, fd: int) -> bool:
        """Whether ``fd`` is still the file at :attr:`path` (a holder removes it as it
        releases: a lock taken on the removed file would lock nothing)."""
        try:
            return os.fstat(fd).st_ino == os.stat(self.path).st_ino
        except OSError:
            return False

    def release(self) -> None:
        """Drop the lock and remove the lock file (a finished sweep leaves no ``.lock``; a
        writer that opened the old file sees that it was removed and takes a new one)."""
        if self._fd is not None:
            with contextlib.suppress(OSError):
                if self._still_the_file(self._fd):
                    self.path.unlink()
            os.close(self._fd)  # closing drops the flock
            self._fd = None

    def __enter__(self) -> FolderLock:
        self.acquire()
        return self

    def __exit__(self, *exc) -> None:
        self.release()
