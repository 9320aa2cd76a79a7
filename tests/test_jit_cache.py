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
    _drop_stale_cache(root)  # no stamp yet: unknown sources, dropped
    assert cached(root) == []
    plant(root)
    _drop_stale_cache(root)  # the same sources: kept
    assert len(cached(root)) == 4
    law = root / "laws" / "_paper.py"
    law.write_text(law.read_text() + "\n# edited\n")
    _drop_stale_cache(root)  # a law edited: every compiled module's cache goes
    assert cached(root) == []


def test_an_unwritable_cache_is_left_to_numba(tmp_path):
    root = fake_package(tmp_path)
    (root / "__pycache__").write_text("not a folder")  # mkdir and the stamp must fail
    _drop_stale_cache(root)  # no exception
