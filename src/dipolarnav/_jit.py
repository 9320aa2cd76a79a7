"""How the compiled hot path is compiled, and the one angle helper every compiled part shares.

Shared by :mod:`dipolarnav._kernel` and the control laws in :mod:`dipolarnav.laws`, so that
a law module can be compiled without importing the kernel (no import circle).
"""

from __future__ import annotations

import hashlib
import math
import os
from pathlib import Path

from numba import njit
from numba.extending import overload


def _drop_stale_cache(package: Path | None = None) -> None:
    """Drop Numba's cached machine code of the compiled modules when any of their sources changed.

    Numba keys a cached function by its own file's timestamp alone, so a kernel function
    compiled with a law from another file would keep running the old law after that file
    was edited. A hash of every compiled module's source is kept beside the cache; when it
    differs, the cache is cleared (and refilled on first use). An installed package never
    changes in place, and a cache that cannot be written is left to Numba.
    """
    package = Path(__file__).parent if package is None else package
    sources = [package / "_jit.py", package / "_layout.py", package / "_kernel.py",
               package / "_vector_math.py", package / "_block.py",
               *sorted((package / "laws").glob("*.py"))]
    try:
        digest = hashlib.sha256(b"".join(p.read_bytes() for p in sources)).hexdigest()
        stamp = package / "__pycache__" / "compiled-sources.sha256"
        if stamp.is_file() and stamp.read_text() == digest:
            return
        for folder in (package / "__pycache__", package / "laws" / "__pycache__"):
            for cached in folder.glob("*.nb[ci]"):
                cached.unlink(missing_ok=True)
        stamp.parent.mkdir(exist_ok=True)
        tmp = stamp.with_name(f"{stamp.name}.{os.getpid()}")
        tmp.write_text(digest)
        os.replace(tmp, stamp)
    except OSError:
        pass


_drop_stale_cache()

#: Every kernel function is compiled to machine code on first use and cached on disk.
#: ``error_model="numpy"``: a division by zero gives inf/NaN (which the loop's checks catch)
#: instead of raising; ``nogil``: batch runs execute in parallel threads. ``_nrt=False`` for
#: the functions that allocate nothing: without it every call that passes an array
#: increments and decrements its reference count atomically, which measured nearly half of
#: the step's time (1.6 us against 0.65 us per RK4 step on the paper's scenario).
compiled = njit(cache=True, error_model="numpy", nogil=True, _nrt=False)
#: For functions that allocate their work buffers: they keep Numba's runtime.
allocating = njit(cache=True, error_model="numpy", nogil=True)
#: For the small functions that vectorised loops call (:mod:`dipolarnav._vector_math`):
#: inlined by Numba into each caller, so that the loop has no call left in it (LLVM's own
#: inliner gives up on a loop body that calls several of them, and a call stops the loop
#: from being vectorised).
inlined = njit(cache=True, error_model="numpy", nogil=True, _nrt=False, inline="always")

TWO_PI = 2.0 * math.pi


@compiled
def wrap(a):
    """Wrap an angle to (-pi, pi]."""
    if -math.pi < a <= math.pi:
        return a  # the common case, exact and without a division
    w = math.pi - (math.pi - a) % TWO_PI
    # The modulo can round up to exactly 2 pi (for a just above pi): that -pi is pi.
    return w + TWO_PI if w <= -math.pi else w


def tag_flags(count: int) -> tuple[int, bool, bool]:
    """``(law code, bounded, linear speed term)`` from the length of a law tag (see
    :func:`dipolarnav.laws._dispatch.law_tag`)."""
    n = count - 1
    return n // 4, bool(n & 1), bool(n & 2)


def clip(x, bound, law):
    """``x`` limited to ``[-bound, bound]`` when the law tag ``law`` says the run has bounds
    (NaN stays NaN); else ``x``. Compiled, the choice is made while compiling (below), so
    that a run without bounds has no comparison left."""
    if tag_flags(len(law))[1]:
        return bound if x > bound else -bound if x < -bound else x
    return x


@overload(clip)
def _clip_compiled(x, bound, law):
    if tag_flags(law.count)[1]:
        def bounded(x, bound, law):
            if x > bound:
                return bound
            if x < -bound:
                return -bound
            return x
        return bounded

    def free(x, bound, law):
        return x
    return free
