"""What a newcomer meets first (issue 30): the license and citation files, sweep outputs
with the umask's modes and no lock left behind, one line for a quiet run that failed."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
from pathlib import Path

import dipolarnav as dn

ROOT = Path(__file__).resolve().parents[1]


def test_the_license_citation_and_changelog_are_there():
    assert "MIT License" in (ROOT / "LICENSE").read_text()
    assert "dipolarnav developers" in (ROOT / "LICENSE").read_text()
    citation = (ROOT / "CITATION.cff").read_text()
    assert citation.startswith("cff-version: 1.2.0") and "\nlicense: MIT\n" in citation
    paper = citation.partition("preferred-citation:")[2]
    assert "year: 2008" in paper and "Collision Avoidance for a Non-Holonomic Vehicle" in paper
    assert [line.split('"')[1] for line in paper.splitlines() if "family-names" in line] == [
        "Roussos", "Dimarogonas", "Kyriakopoulos"]
    assert "## Unreleased" in (ROOT / "CHANGELOG.md").read_text()


def test_a_finished_sweep_writes_with_the_umask_and_leaves_no_lock(tmp_path):
    (tmp_path / "s.toml").write_text('name = "s"\nchunk_size = 1\n[set]\n'
                                     '"simulation.duration" = 0.5\n[grid]\n"field.k" = [3.0, 5.0]\n')
    old = os.umask(0o022)
    try:
        dn.run_sweep(tmp_path / "s.toml", tmp_path / "out", progress=False, summarize=False)
    finally:
        os.umask(old)
    out = tmp_path / "out"
    files = [out / "manifest.json", out / "sweep.toml", out / "base.toml", out / "parts.jsonl",
             *sorted((out / "results").glob("part-*.parquet"))]
    assert {oct(stat.S_IMODE(f.stat().st_mode)) for f in files} == {oct(0o644)}
    assert not (out / ".lock").exists()


def test_a_quiet_run_that_fails_says_so_in_one_line(tmp_path):
    env = os.environ | {"PYTHONPATH": str(ROOT / "src")}
    proc = subprocess.run([sys.executable, "-m", "dipolarnav", "run", "paper", "--duration", "1",
                           "--no-figures", "--quiet", "--out", str(tmp_path / "o")],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 1 and proc.stdout == ""
    [line] = proc.stderr.splitlines()
    assert "timeout" in line and "exit code 1" in line
