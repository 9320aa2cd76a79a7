"""Sweep folders that survive anything: damaged, stray and inconsistent parts, a default
written out, two writers, a kill at any instant, a full disk, a read-only folder."""

from __future__ import annotations

import errno
import json
import os
import random
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from _sweeps import read_results
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import dipolarnav.experiments._sweep as sweep_module
from dipolarnav import cli
from dipolarnav.experiments._sweep import load_results, run_sweep
from dipolarnav.experiments._sweep_design import SweepDesign

TINY = """\
name = "tiny"
replicates = 8
chunk_size = 2

[set]
"simulation.duration" = 5.0

[grid]
"field.k" = [3, 5]

[random_world]
n_obstacles = 1

[random_start]
"""
N_RUNS, N_CHUNKS = 16, 8


def no_wall_time(table):
    return table.drop_columns(["wall_time"])


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The tiny sweep, complete and untouched (copy it, do not change it)."""
    root = tmp_path_factory.mktemp("tiny")
    (root / "tiny.toml").write_text(TINY)
    run_sweep(root / "tiny.toml", root / "out", workers=2, progress=False, summarize=False)
    return root / "out", no_wall_time(read_results(root / "out"))


@pytest.fixture
def folder(tmp_path, reference):
    """A copy of the complete tiny sweep, and its sweep file."""
    out = tmp_path / "out"
    shutil.copytree(reference[0], out)
    (tmp_path / "tiny.toml").write_text(TINY)
    return tmp_path / "tiny.toml", out


def part(out: Path, chunk: int) -> Path:
    return out / "results" / f"part-{chunk:06d}.parquet"


def sweep(*args) -> list[str]:
    return ["sweep", *map(str, args)]


def error_lines(err: str) -> list[str]:
    return [line for line in err.splitlines() if line.strip()]


# -- integrity -----------------------------------------------------------------------------
def test_damaged_parts_are_named_at_once_and_recomputed_on_resume(folder, reference, capsys):
    path, out = folder
    data = part(out, 0).read_bytes()
    part(out, 0).write_bytes(data[: len(data) // 2])                 # truncated
    part(out, 1).write_bytes(bytes(part(out, 1).stat().st_size))     # zeroed
    part(out, 2).write_bytes(b"")                                    # empty
    flipped = bytearray(part(out, 3).read_bytes())
    flipped[len(flipped) // 3] ^= 0x10                               # one bit
    part(out, 3).write_bytes(bytes(flipped))
    assert cli.main(sweep(path, "--out", out, "--resume")) == 0
    captured = capsys.readouterr()
    warnings = [line for line in captured.err.splitlines() if "warning" in line]
    assert len(warnings) == 4, captured.err
    for chunk, word in enumerate(["truncated", "changed since", "empty", "changed since"]):
        [line] = [w for w in warnings if f"part-{chunk:06d}.parquet" in w]
        assert word in line and "computed again" in line
    assert "Traceback" not in captured.err
    assert "ran 8 runs" in captured.out and "8 were already written" in captured.out
    assert no_wall_time(read_results(out)).equals(reference[1])


def test_a_sample_of_single_bit_flips_is_always_detected(folder, reference):
    path, out = folder
    original = part(out, 4).read_bytes()
    rng = random.Random(20261215)
    for bit in rng.sample(range(8 * len(original)), 12):
        damaged = bytearray(original)
        damaged[bit // 8] ^= 1 << (bit % 8)
        part(out, 4).write_bytes(bytes(damaged))
        result = run_sweep(path, out, resume=True, progress=False, summarize=False)
        assert result.runs_computed == 2, f"bit {bit} was not detected"
        assert len(result.notes) == 1 and "part-000004.parquet" in result.notes[0]
        original = part(out, 4).read_bytes()  # recomputed (its wall_time differs)
    assert no_wall_time(read_results(out)).equals(reference[1])


def test_the_summary_names_every_unreadable_part_at_once(folder):
    _, out = folder
    for chunk in (1, 5, 6):
        part(out, chunk).write_bytes(b"not parquet at all")
    with pytest.raises(sweep_module.DipolarNavError) as caught:
        load_results(out)
    lines = str(caught.value).splitlines()
    assert [n for n in (1, 5, 6) if any(f"part-{n:06d}" in line for line in lines)] == [1, 5, 6]
    assert "runs 2-3, 10-13 cannot be read" in lines[-1]
    assert f"dipolarnav sweep --out {out} --resume" in lines[-1]


# -- only its own parts ------------------------------------------------------------------
def test_stray_and_copied_parts_are_ignored_and_named_once(folder, reference, capsys):
    path, out = folder
    shutil.copy(part(out, 6), out / "results" / "part-000006 (copy).parquet")
    shutil.copy(part(out, 0), out / "results" / "part-000999.parquet")
    shutil.copy(part(out, 0), out / "results" / "part-000009.parquet")  # beyond the design
    assert cli.main(sweep(path, "--out", out, "--resume")) == 0
    captured = capsys.readouterr()
    strays = [line for line in captured.err.splitlines() if "did not write are ignored" in line]
    assert len(strays) == 1 and "3 file(s)" in strays[0]
    assert "part-000006 (copy).parquet" in strays[0] and "part-000999.parquet" in strays[0]
    assert "ran 0 runs" in captured.out and f"{N_RUNS} were already written" in captured.out
    assert json.loads((out / "summary.json").read_text())["runs"] == N_RUNS
    table = load_results(out)
    assert table["run"].to_pylist() == list(range(N_RUNS))
    assert no_wall_time(table).equals(reference[1])


def test_a_part_copied_over_another_is_recomputed(folder, reference):
    path, out = folder
    shutil.copy(part(out, 1), part(out, 2))  # runs 2-3 where runs 4-5 belong
    result = run_sweep(path, out, resume=True, progress=False, summarize=False)
    assert result.runs_computed == 2 and result.chunks_written == [2]
    assert no_wall_time(read_results(out)).equals(reference[1])


def _as_format_1(out: Path) -> None:
    """What dipolarnav wrote before checksums: manifest format 1, no commit log."""
    manifest = json.loads((out / "manifest.json").read_text())
    del manifest["resolved_hash"], manifest["parts_log"]
    manifest["format"] = 1
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    (out / "parts.jsonl").unlink()
    (out / ".lock").unlink(missing_ok=True)


def test_a_folder_of_format_1_is_migrated_and_its_bad_parts_recomputed(folder, reference, capsys):
    path, out = folder
    _as_format_1(out)
    shutil.copy(part(out, 1), part(out, 2))            # the wrong runs for its chunk
    part(out, 5).write_bytes(b"")                      # unreadable
    shutil.copy(part(out, 0), out / "results" / "part-000999.parquet")
    assert cli.main(sweep("--out", out, "--resume")) == 0
    err = capsys.readouterr().err
    assert "format 1 (no checksums), migrated to format 2: 6 part files verified" in err
    assert "part-000002.parquet: holds runs 2-3, not those of chunk 2 (4-5)" in err
    assert "part-000005.parquet: cannot be read as Parquet" in err
    assert "part-000999.parquet" in err and "Traceback" not in err
    assert json.loads((out / "manifest.json").read_text())["format"] == 2
    assert no_wall_time(load_results(out)).equals(reference[1])
    [note] = run_sweep(None, out, resume=True, progress=False, summarize=False).notes
    assert "part-000999.parquet" in note  # nothing else to say any more


def test_a_manifest_of_an_unknown_format_is_refused_in_one_line(folder, capsys):
    path, out = folder
    manifest = json.loads((out / "manifest.json").read_text())
    manifest["format"] = 7
    (out / "manifest.json").write_text(json.dumps(manifest))
    assert cli.main(sweep(path, "--out", out, "--resume")) == 2
    [line] = error_lines(capsys.readouterr().err)
    assert "manifest of format 7, which this dipolarnav does not read" in line


# -- the design compared resolved --------------------------------------------------------
def test_defaults_written_out_are_the_same_design(folder, capsys):
    path, out = folder
    spelled = TINY.replace("[random_start]\n", "[random_start]\nmin_goal_distance = 20.0\n"
                           "clearance = 2\n").replace("n_obstacles = 1\n",
                                                      "n_obstacles = 1\nworkspace_radius = 150\n")
    spelled = spelled.replace('"simulation.duration" = 5.0', '"simulation.duration" = 5\n'
                              '"field.eps" = 0.1')  # the paper's eps
    assert SweepDesign.from_text(spelled).design_hash != SweepDesign.from_text(TINY).design_hash
    (path.parent / "spelled.toml").write_text(spelled)
    assert cli.main(sweep(path.parent / "spelled.toml", "--out", out, "--resume")) == 0
    assert "ran 0 runs" in capsys.readouterr().out
    other = TINY.replace("[random_start]\n", "[random_start]\nmin_goal_distance = 25.0\n")
    (path.parent / "other.toml").write_text(other)
    assert cli.main(sweep(path.parent / "other.toml", "--out", out, "--resume")) == 2
    assert "holds a different sweep" in capsys.readouterr().err


def test_an_edited_folder_design_is_refused_in_one_line(folder, capsys):
    _, out = folder
    (out / "sweep.toml").write_text(TINY.replace("[3, 5]", "[3, 6]"))
    assert cli.main(sweep("--out", out, "--resume")) == 2
    [line] = error_lines(capsys.readouterr().err)
    assert "sweep.toml" in line and "is not what the sweep was made with" in line


# -- one writer ----------------------------------------------------------------------------
SLOW = TINY.replace("replicates = 8", "replicates = 100").replace("5.0", "60.0")


def test_a_second_writer_is_refused_and_a_dead_writers_lock_recovered(tmp_path, capsys):
    path = tmp_path / "slow.toml"
    path.write_text(SLOW)
    out = tmp_path / "out"
    first = subprocess.Popen([sys.executable, "-m", "dipolarnav", "sweep", str(path), "--out",
                              str(out), "--workers", "1", "--quiet"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        for _ in range(600):  # until the first chunk is committed
            log = out / "parts.jsonl"
            if log.exists() and log.read_text():
                break
            assert first.poll() is None, first.stderr.read()
            time.sleep(0.05)
        assert cli.main(sweep(path, "--out", out, "--resume")) == 2
        [line] = error_lines(capsys.readouterr().err)
        assert "another 'dipolarnav sweep' is writing this folder" in line
        assert f"pid {first.pid}" in line
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=30)
    assert f"pid {first.pid}" in (out / ".lock").read_text()  # the dead writer's lock file
    result = run_sweep(path, out, resume=True, progress=False, summarize=False)
    assert result.completed and 0 < result.runs_computed < result.n_runs
    assert load_results(out)["run"].to_pylist() == list(range(result.n_runs))


# -- killed at any instant ---------------------------------------------------------------
KILLER = """\
import os, signal, sys
import dipolarnav.experiments._sweep as s, dipolarnav.experiments._sweep_folder as f
target, when, nth = sys.argv[1], sys.argv[2], int(sys.argv[3])
calls = []
def die():
    os.kill(os.getpid(), signal.SIGKILL)
def wrap(module, name):
    real = getattr(module, name)
    def wrapped(*args, **kwargs):
        calls.append(name)
        if len(calls) == nth and when == "before":
            die()
        if len(calls) == nth and when == "half":  # half a line of the commit log
            fd = os.open(args[0].parent / "parts.jsonl", os.O_WRONLY | os.O_APPEND)
            os.write(fd, b'{"chunk": 3, "file": "part-0')
            die()
        out = real(*args, **kwargs)
        if len(calls) == nth:
            die()
        return out
    setattr(module, name, wrapped)
wrap(s, target)
s.run_sweep(sys.argv[4], sys.argv[5], workers=1, progress=False)
"""

#: (function, before/after/half, its n-th call): the folder's files are written (by
#: atomic_write) sweep.toml, base.toml, the empty log, manifest.json; then each part.
#: The last item: is the sweep file given to --resume (or is DIR/sweep.toml used)?
KILL_POINTS = [("atomic_write", "before", 1, True), ("atomic_write", "after", 1, True),
               ("atomic_write", "after", 3, False), ("atomic_write", "before", 4, True),
               ("atomic_write", "after", 4, False), ("atomic_write", "after", 7, False),
               ("append_log", "before", 2, True), ("append_log", "half", 3, False)]


@pytest.mark.parametrize("kill", KILL_POINTS, ids=["-".join(map(str, k[:3])) for k in KILL_POINTS])
def test_killed_at_any_instant_the_folder_resumes(tmp_path, reference, kill, capsys):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    out = tmp_path / "out"
    script = tmp_path / "killer.py"
    script.write_text(KILLER)
    proc = subprocess.run([sys.executable, str(script), *map(str, kill[:3]), str(path), str(out)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    # with the sweep file, and (once the manifest may be there) without it
    args = sweep(path, "--out", out, "--resume") if kill[3] else sweep("--out", out, "--resume")
    assert cli.main(args) == 0, capsys.readouterr().err
    assert "Traceback" not in capsys.readouterr().err
    assert no_wall_time(load_results(out)).equals(reference[1])
    assert not list(out.rglob("*.tmp"))


def test_a_folder_killed_while_made_resumes_without_the_sweep_file(tmp_path, reference):
    out = tmp_path / "out"
    (out / "results").mkdir(parents=True)
    (out / "sweep.toml").write_text(TINY)
    (out / "base.toml").write_text(sweep_module.scenario_to_toml(
        SweepDesign.from_text(TINY).base))
    (out / ".sweep.toml.x1.tmp").write_text("half")
    result = run_sweep(None, out, resume=True, progress=False, summarize=False)
    assert result.completed and "made again" in result.notes[0]
    assert no_wall_time(load_results(out)).equals(reference[1])


# -- disk full, read-only folders --------------------------------------------------------
def _enospc(*_args, **_kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))


def test_a_full_disk_during_the_runs_is_one_line_and_resumes(tmp_path, reference, monkeypatch,
                                                              capsys):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY)
    out = tmp_path / "out"
    real, calls = pq.write_table, []

    def fill_up(table, where, *args, **kwargs):
        calls.append(where)
        if len(calls) >= 3:
            Path(where).write_bytes(b"PAR1 half a file")  # the disk fills mid-write
            _enospc()
        return real(table, where, *args, **kwargs)

    monkeypatch.setattr(sweep_module.pq, "write_table", fill_up)
    assert cli.main(sweep(path, "--out", out, "--workers", "1")) == 1
    err = capsys.readouterr().err
    [line] = error_lines(err)
    assert "part-000002.parquet: cannot write it (no space left on the device)" in line
    lost = re.search(r"the sweep stopped: (\d+) computed runs are lost \(not written\); 4 of 16 "
                     r"runs are written", line)
    assert lost and 2 <= int(lost[1]) <= 12, line  # the failed chunk and any finished since
    assert line.endswith(f"continue with: dipolarnav sweep {path} --out {out} --resume")
    assert not list(out.rglob("*.tmp")) and not part(out, 2).exists()
    monkeypatch.undo()
    assert cli.main(sweep(path, "--out", out, "--resume", "--quiet")) == 0
    assert no_wall_time(load_results(out)).equals(reference[1])


def test_a_full_disk_while_the_summary_is_written_keeps_the_old_files(folder, monkeypatch, capsys):
    path, out = folder
    assert cli.main(sweep(path, "--out", out, "--resume", "--quiet")) == 0
    before = {name: (out / name).read_bytes() for name in ("summary.json", "failures.csv")}
    import dipolarnav.experiments._sweep_folder as folder_module

    real = folder_module.atomic_write

    def full_at_failures(where, write):
        if Path(where).name == "failures.csv":
            def half(tmp):
                tmp.write_text("run,point\n0,")
                _enospc()
            return real(where, half)
        return real(where, write)

    monkeypatch.setattr("dipolarnav.experiments._sweep_summary.atomic_write", full_at_failures)
    assert cli.main(sweep(path, "--out", out, "--resume")) == 2
    [line] = error_lines(capsys.readouterr().err)
    assert "the summary: " in line and "no space left on the device" in line
    assert "all 16 runs are written, --resume writes the summary again" in line
    assert {name: (out / name).read_bytes() for name in before} == before
    assert not list(out.rglob("*.tmp"))
    monkeypatch.undo()
    assert cli.main(sweep(path, "--out", out, "--resume", "--quiet")) == 0


def _read_only(monkeypatch, folder: Path) -> None:
    """What a read-only folder does to a process that is not root (the tests run as root,
    for whom chmod 0555 denies nothing): every os call that would write under ``folder``
    fails with EACCES."""
    def deny(real, writes):
        def call(path, *args, **kwargs):
            if str(os.fspath(path)).startswith(str(folder)) and writes(*args):
                raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), os.fspath(path))
            return real(path, *args, **kwargs)
        return call

    write_flags = os.O_WRONLY | os.O_RDWR | os.O_CREAT
    monkeypatch.setattr(os, "open", deny(os.open, lambda flags=0, *a: flags & write_flags))
    for name in ("mkdir", "unlink", "replace", "rename", "rmdir"):
        monkeypatch.setattr(os, name, deny(getattr(os, name), lambda *a: True))


def test_a_read_only_folder_is_one_line(folder, tmp_path, monkeypatch, capsys):
    path, out = folder
    (out / ".lock").unlink(missing_ok=True)
    part(out, 3).unlink()  # something to do
    os.chmod(out, 0o555)
    try:
        _read_only(monkeypatch, out)
        assert cli.main(sweep(path, "--out", out, "--resume")) == 2
        [line] = error_lines(capsys.readouterr().err)
        assert "cannot write it (permission denied (a read-only folder?))" in line
        assert cli.main(sweep(path, "--out", out / "new")) == 2
        [line] = error_lines(capsys.readouterr().err)
        assert f"--out {out / 'new'}" in line and "permission denied" in line
    finally:
        monkeypatch.undo()
        os.chmod(out, 0o755)
    assert cli.main(sweep(path, "--out", out, "--resume", "--quiet")) == 0


def test_atomic_write_leaves_the_old_file_when_the_writer_fails(tmp_path):
    from dipolarnav.experiments._sweep_folder import atomic_write

    target = tmp_path / "f.txt"
    target.write_text("old")

    def half(tmp):
        tmp.write_text("new, half")
        _enospc()

    with pytest.raises(OSError):
        atomic_write(target, half)
    assert target.read_text() == "old" and os.listdir(tmp_path) == ["f.txt"]
    atomic_write(target, "new")
    assert target.read_text() == "new"


def test_the_help_describes_the_exit_codes_of_a_stopped_sweep(capsys):
    with pytest.raises(SystemExit):
        cli.main(["sweep", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "1 the sweep stopped and computed runs were lost" in text
    assert textwrap.shorten("--resume verifies every part against its checksum", 200) in text


# -- the checks themselves, on any damage ----------------------------------------------------
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_flip_truncation_or_extension_of_a_committed_part_is_detected(reference, data):
    from dipolarnav.experiments._sweep_folder import check_part, read_log

    out = reference[0]
    results = out / "results"
    committed = read_log(results)[0][3]
    original = (results / committed.file).read_bytes()
    assert check_part(results, committed) is None
    kind = data.draw(st.sampled_from(["flip", "truncate", "extend", "zero"]))
    if kind == "flip":
        bit = data.draw(st.integers(0, 8 * len(original) - 1))
        damaged = bytearray(original)
        damaged[bit // 8] ^= 1 << (bit % 8)
    elif kind == "truncate":
        damaged = original[: data.draw(st.integers(0, len(original) - 1))]
    elif kind == "extend":
        damaged = original + data.draw(st.binary(min_size=1, max_size=64))
    else:
        damaged = bytes(len(original))
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        (Path(tmp) / committed.file).write_bytes(bytes(damaged))
        assert check_part(Path(tmp), committed) is not None


@given(st.sets(st.integers(0, 200)))
def test_runs_are_described_as_ranges_that_give_them_back(runs):
    from dipolarnav.experiments._sweep_folder import describe_runs

    text = describe_runs(sorted(runs))
    back = set()
    for item in filter(None, text.split(", ")):
        first, _, last = item.partition("-")
        back |= set(range(int(first), int(last or first) + 1))
    assert back == runs


# -- a doctored commit log or manifest (issue 30) -------------------------------------------
def _commit_copy_of_part_0(out: Path, chunk: int) -> None:
    """A commit-log line naming ``chunk`` whose file is a copy of part 0 (size and SHA-256
    right for the copy, runs those of part 0)."""
    from dipolarnav.experiments._sweep_folder import PART, Part, append_log, file_sha256

    name = PART.format(chunk)
    shutil.copy(part(out, 0), out / "results" / name)
    size, digest = file_sha256(out / "results" / name)
    append_log(out / "results", Part(chunk, name, size, digest, 0, 2))


@pytest.mark.parametrize("chunk, why", [(5, "not those of chunk 5"),
                                        (99, "chunk 99 is not one of this sweep's"),
                                        (-1, "chunk -1 is not one of this sweep's")])
def test_load_results_refuses_a_doctored_commit_log_as_resume_does(folder, chunk, why):
    _, out = folder
    _commit_copy_of_part_0(out, chunk)
    with pytest.raises(sweep_module.DipolarNavError) as caught:
        load_results(out)
    assert why in str(caught.value)
    with pytest.raises(sweep_module.DipolarNavError):
        read_results(out)


@pytest.mark.parametrize("key, value", [("n_runs", 200), ("n_runs", 10**12), ("chunk_size", 10),
                                        ("design_hash", "0" * 64), ("parameters", []),
                                        ("n_points", 1), ("name", "other")])
def test_an_edited_manifest_is_refused_in_one_line(folder, key, value, capsys):
    path, out = folder
    manifest = json.loads((out / "manifest.json").read_text())
    manifest[key] = value
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2))
    assert cli.main(sweep(path, "--out", out, "--resume")) == 2
    [line] = error_lines(capsys.readouterr().err)
    assert "manifest.json" in line and f"{key}:" in line and "Traceback" not in line
    assert json.loads((out / "manifest.json").read_text())[key] == value  # not rewritten
    with pytest.raises(sweep_module.DipolarNavError) as caught:
        load_results(out)
    assert len(str(caught.value).splitlines()) == 1 and f"{key}:" in str(caught.value)
