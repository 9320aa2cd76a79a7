"""How the compiled hot path is compiled, and the one angle helper every compiled part shares.

Shared by :mod:`dipolarnav.engines._kernel` and the control laws in :mod:`dipolarnav.laws`, so that
a law module can be compiled without importing the kernel (no import circle).
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import threading
import warnings
from pathlib import Path

from numba import njit
from numba.core.caching import IndexDataCacheFile


def _cache_folders(package: Path, cache_dir: str) -> list[Path]:
    """Where Numba keeps the compiled modules' machine code: each source folder's
    ``__pycache__``, or under ``NUMBA_CACHE_DIR`` (``cache_dir``) when that is set, in the
    folders Numba's own locator names."""
    sources = [package, package / "model", package / "engines", package / "laws"]
    if not cache_dir:
        return [folder / "__pycache__" for folder in sources]
    from numba.core.caching import UserProvidedCacheLocator

    return [Path(cache_dir) / UserProvidedCacheLocator.get_suitable_cache_subpath(
        str(folder / "_kernel.py")) for folder in sources]


def _sources_digest(package: Path) -> str:
    """A hash of every compiled module's source (``package``: the package folder)."""
    sources = [package / "_jit.py", package / "engines" / "_kernel.py",
               package / "model" / "_vector_math.py", package / "engines" / "_block.py",
               package / "engines" / "_lanes.py",
               *sorted((package / "laws").glob("*.py")),
               *sorted((package / "engines").glob("_fleet_kernel*.py"))]
    return hashlib.sha256(b"".join(p.read_bytes() for p in sources)).hexdigest()


def _drop_stale_cache(package: Path | None = None, cache_dir: str | None = None) -> None:
    """Drop Numba's cached machine code of the compiled modules when any of their sources changed.

    Numba keys a cached function by its own file's timestamp alone, so a kernel function
    compiled with a law from another file would keep running the old law after that file
    was edited. A hash of every compiled module's source is kept beside the cache; when it
    differs, the cache is cleared (and refilled on first use). (Entries that a process still
    running the old sources writes afterwards are ignored all the same: every entry carries
    the hash, :func:`_locked_cache`.) ``cache_dir``: Numba's ``NUMBA_CACHE_DIR`` (default: as
    configured; empty, the folders beside the sources). An installed package never changes in
    place, and a cache that cannot be written is left to Numba.
    """
    # This package's hash was taken at import (:data:`_SOURCES`): the sources it loaded.
    digest = None if package is not None else _SOURCES
    package = Path(__file__).parent if package is None else package
    if cache_dir is None:
        from numba.core import config

        cache_dir = config.CACHE_DIR
    folders = _cache_folders(package, cache_dir)
    try:
        digest = digest or _sources_digest(package)
        stamp = folders[0] / "compiled-sources.sha256"
        if stamp.is_file() and stamp.read_text() == digest:
            return
        # Under each folder's cache lock (in this order, the only place that takes more than
        # one): another process may be reading or writing the cache (a shared cache).
        with contextlib.ExitStack() as locks:
            for folder in folders:
                locks.enter_context(_file_lock(folder / CACHE_LOCK, create_folder=True))
            if stamp.is_file() and stamp.read_text() == digest:
                return  # another process dropped it meanwhile
            for folder in folders:
                for cached in folder.glob("*.nb[ci]"):
                    cached.unlink(missing_ok=True)
            stamp.parent.mkdir(parents=True, exist_ok=True)
            tmp = stamp.with_name(f"{stamp.name}.{os.getpid()}")
            tmp.write_text(digest)
            os.replace(tmp, stamp)
    except OSError:
        pass


_compile_guard = threading.RLock()
_compile_depth = 0

#: The lock file in each of Numba's cache folders: held while one function's index and
#: machine code there are read or written (:class:`_LockedCacheFile`), and while a stale
#: cache is dropped.
CACHE_LOCK = "cache.lock"


@contextlib.contextmanager
def compile_lock(variant: str):
    """Hold an exclusive lock, across processes, while one kernel variant is compiled or loaded.

    Every compiled entry point (:func:`dipolarnav.compile_kernel`, the block engine's and the
    fleet's) takes the lock of its variant (``variant``, e.g. ``"run-1"``) first, so that
    processes that need the same variant at the same time (Dask workers, parallel test runs)
    compile it once, in turn, and the later ones load what the first wrote; different
    variants compile side by side. What they share (the field, the law's pieces) is safe in
    the one cache because every function's index and machine code are read and written under
    the cache's own lock (:class:`_LockedCacheFile`). Re-entrant within a process: a compile
    inside another (threads wait for each other) runs under the outer one's lock, so that a
    process holds at most one variant's lock. The locks are always taken in one order (the
    variant's, Numba's compiler lock, the cache's), and whoever holds the cache's lock only
    reads or writes files: no cycle. Where the cache folder cannot hold a lock file
    (read-only, or no ``fcntl``), it locks only within the process; where Numba's cache could
    not be wrapped (a Numba that builds it otherwise: :func:`_locked_cache` warns), one lock
    serves every variant, and the cache is as safe as Numba's own."""
    global _compile_depth
    with _compile_guard:
        if _compile_depth:
            _compile_depth += 1
            try:
                yield
            finally:
                _compile_depth -= 1
            return
        _compile_depth = 1
        try:
            lock = compile_lock_path(variant if _cache_locked else "all")
            with _file_lock(lock, create_folder=True):
                yield
        finally:
            _compile_depth = 0


def compile_lock_path(variant: str) -> Path:
    """The lock file of one variant (:func:`compile_lock`), in the folder where Numba keeps
    the package's own cache (where the package's folder is read-only, Numba's fallback)."""
    name = "".join(c if c.isalnum() or c in "-_" else "_" for c in variant)
    return _package_cache_folder() / f"compile-{name}.lock"


def _package_cache_folder() -> Path:
    """The folder that Numba caches this module's functions in (as it chose it, at import)."""
    folder = getattr(getattr(wrap, "_cache", None), "cache_path", None)
    if folder is None:  # a Numba whose cache is built otherwise
        return _cache_folders(Path(__file__).parent, _numba_cache_dir())[0]
    return Path(folder)


@contextlib.contextmanager
def _file_lock(path: Path, *, create_folder: bool = False):
    """An exclusive ``flock`` of ``path`` while the block runs; no lock (and no error) where
    the file cannot be opened or locked (a read-only cache, no ``fcntl``): Numba then works as
    it does alone."""
    handle = None
    try:
        import fcntl

        if create_folder:
            path.parent.mkdir(parents=True, exist_ok=True)
        handle = open(path, "a+b")
        fcntl.flock(handle, fcntl.LOCK_EX)
    except (ImportError, OSError):
        if handle is not None:
            handle.close()
        handle = None
    try:
        yield
    finally:
        if handle is not None:
            handle.close()  # closing the file releases its lock


class _LockedCacheFile(IndexDataCacheFile):
    """Numba's index and machine-code files of one function, read and written under the lock
    of the folder they are in (:data:`CACHE_LOCK`).

    Numba writes a function's index, then the machine code it names, choosing the file's
    number from the index as it read it: two processes saving the same function at once can
    leave an index that names the other's machine code, or that lost the other's entry
    (numba/numba#10128, #4807), and a process that loads a mismatched pair crashes. Under one
    lock, the read-choose-write is atomic and a load reads an index and its machine code
    together. The lock is held for file operations only, never while compiling."""

    def save(self, key, data):
        with _file_lock(Path(self._cache_path) / CACHE_LOCK, create_folder=True):
            super().save(key, data)

    def load(self, key):
        with _file_lock(Path(self._cache_path) / CACHE_LOCK):
            return super().load(key)

    def flush(self):
        with _file_lock(Path(self._cache_path) / CACHE_LOCK, create_folder=True):
            super().flush()


#: Whether every compiled function's cache is a :class:`_LockedCacheFile`. A Numba whose cache
#: is built otherwise leaves it false (with a warning): then :func:`compile_lock` takes one
#: lock for all variants.
_cache_locked = True

#: The hash of the compiled modules' sources, part of every cache entry's stamp.
_SOURCES = _sources_digest(Path(__file__).parent)


def _locked_cache(decorator):
    """``decorator`` (an ``njit(cache=True, ...)``) whose dispatchers keep their disk cache
    through :class:`_LockedCacheFile`, stamped with the hash of every compiled module's
    source as well as Numba's stamp of the function's own file: an entry written by a
    process that runs other sources (still running while a law was edited) is never loaded
    by this one."""
    def compile_cached(func):
        global _cache_locked
        dispatcher = decorator(func)
        cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
        if type(cache_file) is IndexDataCacheFile and hasattr(cache_file, "_source_stamp"):
            cache_file.__class__ = _LockedCacheFile
            cache_file._source_stamp = (cache_file._source_stamp, _SOURCES)
        elif _cache_locked:
            _cache_locked = False
            warnings.warn("dipolarnav: this Numba's disk cache could not be locked; processes "
                          "that compile at the same time will compile in turn", RuntimeWarning,
                          stacklevel=2)
        return dispatcher
    return compile_cached


def _numba_cache_dir() -> str:
    from numba.core import config

    return config.CACHE_DIR


_drop_stale_cache()

#: Every kernel function is compiled to machine code on first use and cached on disk.
#: ``error_model="numpy"``: a division by zero gives inf/NaN (which the loop's checks catch)
#: instead of raising; ``nogil``: batch runs execute in parallel threads. ``_nrt=False`` for
#: the functions that allocate nothing: without it every call that passes an array
#: increments and decrements its reference count atomically, which measured nearly half of
#: the step's time (1.6 us against 0.65 us per RK4 step on the paper's scenario).
compiled = _locked_cache(njit(cache=True, error_model="numpy", nogil=True, _nrt=False))
#: The hot path's pieces (field gradient, law, closed loop) and the small functions that
#: vectorised loops call (:mod:`dipolarnav.model._vector_math`): inlined into every compiled caller
#: (Numba's IR inlining), so that an RK4 stage is one function whose values stay in registers
#: and a vectorised loop has no call left in it. Left to LLVM, the calls stayed calls and
#: their arguments and results went through memory (measured 10-15% of the paper run's
#: step), and a call stops a loop from being vectorised.
inlined = _locked_cache(njit(cache=True, error_model="numpy", nogil=True, _nrt=False, inline="always"))
#: For functions that allocate their work buffers: they keep Numba's runtime.
allocating = _locked_cache(njit(cache=True, error_model="numpy", nogil=True))
#: For loops over independent items run on Numba's threads (``prange``).
parallel = _locked_cache(njit(cache=True, error_model="numpy", nogil=True, parallel=True))

TWO_PI = 2.0 * math.pi


@compiled
def wrap(a):
    """Wrap an angle to (-pi, pi]."""
    if -math.pi < a <= math.pi:
        return a  # the common case, exact and without a division
    # One turn off (an attitude just past +-pi, as the paper's start heading -3 pi / 2 is):
    # a -+ 2 pi is exact there (Sterbenz), and cheaper than the modulo, which the paper's run
    # took at every stage.
    if a > math.pi:
        w = a - TWO_PI
        if w <= math.pi:
            return w
    else:
        w = a + TWO_PI
        if w > -math.pi:
            return w
    w = math.pi - (math.pi - a) % TWO_PI
    # The modulo can round up to exactly 2 pi (for a just above pi): that -pi is pi.
    return w + TWO_PI if w <= -math.pi else w


@compiled
def hypot(x, y):
    """``sqrt(x^2 + y^2)`` by one square root; libm's ``hypot`` where the squares would over- or
    underflow (or are not finite).

    Within 1 ulp of libm's (correctly rounded to within 1 ulp itself), and about 70 ns a step
    faster on the paper's run: libm's scaling makes ``hypot`` slow, and it sits on the loop's
    critical path (gradient, elevation angle, turn rate, next stage).
    """
    q = x * x + y * y
    if 1e-290 < q < 1e290:
        return math.sqrt(q)
    return math.hypot(x, y)


def tag_code(count: int) -> int:
    """The law code of a law tag of ``count`` entries (the inverse of
    :func:`dipolarnav.laws._dispatch.law_tag`)."""
    return count - 1


@compiled
def clip(x, bound):
    """``x`` limited to ``[-bound, bound]``; NaN stays NaN. A run without bounds has
    ``bound = inf``, which leaves every ``x`` as it is: bounds are a run-time input, not a
    variant of the compiled kernel (about 1.5% of the paper run's step, measured: see
    docs/laws.md)."""
    if x > bound:
        return bound
    if x < -bound:
        return -bound
    return x
