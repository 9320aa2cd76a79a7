"""Each pytest-xdist worker compiles into a Numba cache of its own.

Numba's disk cache is not safe for processes that compile the same functions at the same time
(numba/numba#10128, #4807): two workers compiling kernel variants together left an index and
machine code that disagreed, and a later process that loaded them crashed (seen once in CI).
The tests call compiled functions directly, outside the entry points that take
:func:`dipolarnav._jit.compile_lock`, so each worker gets ``NUMBA_CACHE_DIR`` of its own
(subprocesses such as the CLI's inherit it). It is kept between runs, and dropped by the
package's own check when a compiled module changes. Set before anything imports Numba.
"""

from __future__ import annotations

import getpass
import os
import tempfile
from pathlib import Path

_worker = os.environ.get("PYTEST_XDIST_WORKER")
if _worker and not os.environ.get("NUMBA_CACHE_DIR"):
    _root = Path(tempfile.gettempdir()) / f"dipolarnav-test-numba-{getpass.getuser()}"
    os.environ["NUMBA_CACHE_DIR"] = str(_root / _worker)
