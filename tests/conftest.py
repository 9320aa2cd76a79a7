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
import os
import tempfile
from pathlib import Path

if os.environ.get("PYTEST_XDIST_WORKER") and not os.environ.get("NUMBA_CACHE_DIR"):
    _root = Path(tempfile.gettempdir()) / f"dipolarnav-test-numba-{getpass.getuser()}"
    os.environ["NUMBA_CACHE_DIR"] = str(_root / "shared")
