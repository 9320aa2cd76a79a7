"""Numba's disk cache is keyed by each function's own file: the guard in dipolarnav._jit drops it
whenever any compiled module changes (a kernel compiled with an edited law kept the old law)."""

from __future__ import annotations

import shutil
from pathlib import Path

import dipolarnav
from dipolarnav._jit import _drop_stale_cache

PACKAGE = Path(dipolarnav.__file__).parent


def fake_package(tmp_path: Path) -> Path:
    root = tmp_path / "pkg"
    (root / "laws").mkdir(parents=True)
    for name in ("_jit.py", "engines/_kernel.py", "model/_vector_math.py", "engines/_block.py",
                 "engines/_lanes.py"):
        (root / name).parent.mkdir(exist_ok=True)
        shutil.copy(PACKAGE / name, root / name)
    for law in (PACKAGE / "laws").glob("*.py"):
        shutil.copy(law, root / "laws" / law.name)
    return root


def cached(root: Path) -> list[str]:
    return sorted(p.name for p in root.rglob("*.nb[ci]"))


def plant(root: Path) -> None:
    for folder in (root / "__pycache__", root / "laws" / "__pycache__"):
        folder.mkdir(exist_ok=True)
        (folder / "f-1.py311.nbi").write_bytes(b"index")
        (folder / "f-1.py311.1.nbc").write_bytes(b"code")


def test_cache_is_dropped_when_a_law_changes_and_kept_otherwise(tmp_path):
    root = fake_package(tmp_path)
    plant(root)
    _drop_stale_cache(root, "")  # no stamp yet: unknown sources, dropped
    assert cached(root) == []
    plant(root)
    _drop_stale_cache(root, "")  # the same sources: kept
    assert len(cached(root)) == 4
    law = root / "laws" / "_paper.py"
    law.write_text(law.read_text() + "\n# edited\n")
    _drop_stale_cache(root, "")  # a law edited: every compiled module's cache goes
    assert cached(root) == []


def test_an_unwritable_cache_is_left_to_numba(tmp_path):
    root = fake_package(tmp_path)
    (root / "__pycache__").write_text("not a folder")  # mkdir and the stamp must fail
    _drop_stale_cache(root, "")  # no exception


def test_a_cache_under_numba_cache_dir_is_dropped_too(tmp_path):
    """With NUMBA_CACHE_DIR set, the machine code is in Numba's folders under it (one per
    source folder): the same check drops it there."""
    from dipolarnav._jit import _cache_folders

    root = fake_package(tmp_path)
    cache_dir = str(tmp_path / "numba-cache")
    folders = _cache_folders(root, cache_dir)
    assert all(str(f).startswith(cache_dir) for f in folders)
    for folder in folders:
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "f-1.py311.nbi").write_bytes(b"index")
    _drop_stale_cache(root, cache_dir)  # no stamp yet: dropped
    assert not any(list(f.glob("*.nbi")) for f in folders)
    (folders[1] / "f-1.py311.nbi").write_bytes(b"index")
    _drop_stale_cache(root, cache_dir)  # the same sources: kept
    assert (folders[1] / "f-1.py311.nbi").exists()
    law = root / "laws" / "_paper.py"
    law.write_text(law.read_text() + "\n# edited\n")
    _drop_stale_cache(root, cache_dir)
    assert not (folders[1] / "f-1.py311.nbi").exists()


def test_the_compile_lock_excludes_another_process_from_its_variant_only():
    """While one process holds a variant's compile lock (taken twice: it is re-entrant),
    another cannot take it, but can take another variant's; once released, it can."""
    import os
    import subprocess
    import sys

    from dipolarnav._jit import compile_lock

    probe = ("import fcntl, sys; from dipolarnav import _jit; "
             "h = open(_jit.compile_lock_path(sys.argv[1]), 'a+b'); "
             "sys.exit(0 if fcntl.flock(h, fcntl.LOCK_EX | fcntl.LOCK_NB) is None else 1)")
    env = dict(os.environ)

    def probe_lock(variant):
        return subprocess.run([sys.executable, "-c", probe, variant], env=env,
                              capture_output=True, text=True)

    with compile_lock("probe-1"), compile_lock("probe-2"):
        held = probe_lock("probe-1")
        inner = probe_lock("probe-2")  # taken inside the first: under the first's lock only
        other = probe_lock("probe-3")
    free = probe_lock("probe-1")
    assert held.returncode != 0 and "BlockingIOError" in held.stderr
    assert inner.returncode == 0, inner.stderr
    assert other.returncode == 0, other.stderr
    assert free.returncode == 0, free.stderr


_RACE_MODULE = """
from dipolarnav._jit import compiled

@compiled
def add(x, y):
    return x + y
"""
_RACE_TYPES = ("int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64",
               "float32", "float64", "complex64", "complex128")
_RACE_SECONDS = ("int16", "float32", "uint32", "float64")
_RACE_WORKER = f"""
import sys, time
from pathlib import Path
import numpy as np
folder = Path(sys.argv[1])
sys.path.insert(0, str(folder))
import racemod
(folder / ("ready-" + sys.argv[2])).touch()
while not (folder / "go").exists():
    time.sleep(0.001)
second = getattr(np, sys.argv[2])(1)
for t in {_RACE_TYPES!r}:
    racemod.add(getattr(np, t)(2), second)
"""
_RACE_CHECK = f"""
import sys
import numpy as np
sys.path.insert(0, sys.argv[1])
import racemod
wrong = []
for second in {_RACE_SECONDS!r}:
    for t in {_RACE_TYPES!r}:
        x, y = getattr(np, t)(2), getattr(np, second)(1)
        z = racemod.add(x, y)
        if z != x + y:  # (Numba's integer promotion is not NumPy's: values, not dtypes)
            wrong.append((t, second))
print(sum(racemod.add.stats.cache_misses.values()), wrong)
"""


def test_processes_writing_one_cache_at_once_lose_and_mix_up_nothing(tmp_path):
    """Four processes compile different signatures of one function into one Numba cache at
    the same moment; a fifth then loads every signature, compiles none, and each gives its own
    result. Without the cache's lock (plain ``njit(cache=True)``), entries were lost in every
    such run (7 of 7, 1 to 4 of the 48), the failure of numba/numba#10128 that the lock
    prevents (which can also leave an index naming another signature's machine code)."""
    import os
    import subprocess
    import sys
    import time

    (tmp_path / "racemod.py").write_text(_RACE_MODULE)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    procs = [subprocess.Popen([sys.executable, "-c", _RACE_WORKER, str(tmp_path), second],
                              env=env) for second in _RACE_SECONDS]
    deadline = time.monotonic() + 120
    while (not all((tmp_path / f"ready-{s}").exists() for s in _RACE_SECONDS)
           and time.monotonic() < deadline and all(p.poll() is None for p in procs)):
        time.sleep(0.01)
    (tmp_path / "go").touch()
    assert [p.wait(timeout=300) for p in procs] == [0] * len(procs)
    check = subprocess.run([sys.executable, "-W", "error", "-c", _RACE_CHECK, str(tmp_path)],
                           env=env, capture_output=True, text=True, timeout=300)
    assert check.returncode == 0, check.stderr[-2000:]
    assert check.stdout.split(None, 1) == ["0", "[]\n"], check.stdout


_STAMP_RUN = """
import sys
sys.path.insert(0, sys.argv[1])
from dipolarnav import _jit
if sys.argv[2] == "other":
    _jit._SOURCES = "the sources of another version"
import racemod
assert racemod.add(2, 3) == 5
print(sum(racemod.add.stats.cache_misses.values()), sum(racemod.add.stats.cache_hits.values()))
"""


def test_an_entry_written_by_other_sources_is_never_loaded(tmp_path):
    """Every entry carries the hash of the compiled modules' sources: one that a process
    running other sources wrote (still running while a law was edited, after the new sources
    dropped the cache) is compiled anew, then loaded."""
    import os
    import subprocess
    import sys

    (tmp_path / "racemod.py").write_text(_RACE_MODULE)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))

    def misses_and_hits(sources):
        proc = subprocess.run([sys.executable, "-c", _STAMP_RUN, str(tmp_path), sources],
                              env=env, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr[-2000:]
        return proc.stdout.split()

    assert misses_and_hits("other") == ["1", "0"]  # compiled, saved with the other hash
    assert misses_and_hits("these") == ["1", "0"]  # not loaded: compiled again
    assert misses_and_hits("these") == ["0", "1"]  # loaded


def test_the_test_workers_share_one_cache_that_every_kernel_function_locks():
    """Under pytest-xdist, the workers share one Numba cache (tests/conftest.py): safe because
    every compiled function of the package reads and writes its cache under the lock."""
    import importlib
    import os
    import pkgutil

    import pytest
    from numba.core import config
    from numba.core.registry import CPUDispatcher

    from dipolarnav import _jit
    from dipolarnav._jit import _LockedCacheFile

    dispatchers = []
    for info in pkgutil.walk_packages(dipolarnav.__path__, "dipolarnav."):
        if info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        dispatchers += [v for v in vars(module).values() if isinstance(v, CPUDispatcher)
                        and v.py_func.__module__ == info.name]
    assert len(dispatchers) > 50
    unlocked = [d.py_func.__qualname__ for d in dispatchers
                if type(d._cache._cache_file) is not _LockedCacheFile]
    assert unlocked == [] and _jit._cache_locked
    if not os.environ.get("PYTEST_XDIST_WORKER"):
        pytest.skip("not under pytest-xdist")
    assert Path(config.CACHE_DIR).name == "shared"
