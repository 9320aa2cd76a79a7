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
    for name in ("_jit.py", "_layout.py", "_kernel.py", "_vector_math.py", "_block.py"):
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


def test_the_compile_lock_excludes_another_process(tmp_path):
    """While one process holds the compile lock (taken twice: it is re-entrant), another
    cannot take it; once released, it can."""
    import os
    import subprocess
    import sys

    from dipolarnav._jit import compile_lock

    probe = ("import fcntl, sys; from pathlib import Path; from dipolarnav import _jit; "
             "f = _jit._cache_folders(Path(_jit.__file__).parent, _jit._numba_cache_dir())[0]; "
             "h = open(f / 'compile.lock', 'a+b'); "
             "sys.exit(0 if fcntl.flock(h, fcntl.LOCK_EX | fcntl.LOCK_NB) is None else 1)")
    env = dict(os.environ)
    with compile_lock(), compile_lock():
        held = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True,
                              text=True)
    free = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True)
    assert held.returncode != 0 and "BlockingIOError" in held.stderr
    assert free.returncode == 0, free.stderr


def test_each_test_worker_has_a_numba_cache_of_its_own():
    """Under pytest-xdist, the workers do not share Numba's disk cache (tests/conftest.py)."""
    import os

    import pytest
    from numba.core import config

    worker = os.environ.get("PYTEST_XDIST_WORKER")
    if not worker:
        pytest.skip("not under pytest-xdist")
    assert config.CACHE_DIR.endswith(worker)
