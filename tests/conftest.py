"""The pytest-xdist workers share one Numba cache, kept between runs.

A kernel variant compiled by one worker (or by a command-line subprocess, which inherits
``NUMBA_CACHE_DIR``) is loaded by the others instead of compiled again: the suite is mostly
Numba compiling. Sharing is safe because every compiled function of the package reads and
writes its cache entries under the cache's lock (:class:`dipolarnav._jit._LockedCacheFile`;
Numba's own cache is not safe for processes writing it at once, numba/numba#10128), and the
entry points compile a variant under that variant's lock
(:func:`dipolarnav._jit.compile_lock`), so that two workers needing it together compile it
once. The package's own check drops the cache when a compiled module changes. Set before
anything imports Numba. (A folder of the system's temporary folder, named for the user.)
"""

from __future__ import annotations

import getpass
import importlib.util
import os
import tempfile
from pathlib import Path


def _numba_cache_can_be_locked() -> bool:
    """Whether :mod:`dipolarnav._jit` can lock this Numba's cache files (read off Numba's
    source: importing Numba here would read ``NUMBA_CACHE_DIR`` before it is set). If not,
    each worker keeps a cache of its own, as Numba's cache alone is not safe to share."""
    spec = importlib.util.find_spec("numba")
    try:
        text = (Path(spec.origin).parent / "core" / "caching.py").read_text()
    except (AttributeError, TypeError, OSError):
        return False
    return "class IndexDataCacheFile" in text and "self._cache_file = IndexDataCacheFile(" in text


_worker = os.environ.get("PYTEST_XDIST_WORKER")
if _worker and not os.environ.get("NUMBA_CACHE_DIR"):
    _root = Path(tempfile.gettempdir()) / f"dipolarnav-test-numba-{getpass.getuser()}"
    os.environ["NUMBA_CACHE_DIR"] = str(_root / ("shared" if _numba_cache_can_be_locked()
                                                 else _worker))
