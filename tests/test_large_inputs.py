"""Designs, fleets and options far too large to build or run are counted, checked once and
capped, in seconds: never a hang, never millions of lines (issue 30).

Each command runs in a subprocess with a ``timeout``: a regression fails, it does not hang.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
FLEET = ROOT / "examples" / "fleet_antipodal.toml"


def cli(*args, timeout: float = 60, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """``dipolarnav ARGS`` in a subprocess; fails (does not hang) beyond ``timeout`` s."""
    env = os.environ | {"PYTHONPATH": str(ROOT / "src")}
    try:
        return subprocess.run([sys.executable, "-m", "dipolarnav", *map(str, args)],
                              capture_output=True, text=True, timeout=timeout, env=env, cwd=cwd)
    except subprocess.TimeoutExpired:
        pytest.fail(f"dipolarnav {' '.join(map(str, args))}: still running after {timeout} s")


def sweep_file(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "big.toml"
    path.write_text('name = "big"\n' + body)
    return path


RANDOM = '\n[set]\n"simulation.duration" = 2.0\n[random_world]\nn_obstacles = 1\n[random_start]\n'


@pytest.mark.parametrize("body", [
    "replicates = 100000\n" + RANDOM,
    "replicates = 10000000\n" + RANDOM,
    "replicates = 1000000000\n" + RANDOM,
    '[grid]\n"field.k" = [' + ", ".join(str(1 + i / 1000) for i in range(200_000)) + "]\n",
    '[grid]\n"field.k" = [2.0, 4.0]\n"field.eps" = ['
    + ", ".join(str(0.05 + i / 1e5) for i in range(1000)) + ']\n"controller.k_u" = ['
    + ", ".join(str(1 + i / 1000) for i in range(1000)) + "]\n",
])
def test_validate_counts_a_huge_design_without_building_every_run(tmp_path, body):
    result = cli("validate", sweep_file(tmp_path, body), timeout=40)
    assert result.returncode == 0, result.stderr
    [line] = result.stdout.splitlines()
    assert "valid sweep" in line and "the first 2000 of" in line  # not every run built


def test_a_random_range_too_large_for_the_world_is_one_line(tmp_path):
    path = sweep_file(tmp_path, 'replicates = 4\n[random]\n"random_world.n_obstacles" = '
                                '{integers = [1, 1000000000000]}\n[random_world]\n')
    result = cli("validate", path, timeout=30)
    assert result.returncode == 2
    [line] = result.stderr.splitlines()
    assert 'random."random_world.n_obstacles".integers[1]' in line and "fit" in line


def test_a_design_of_more_runs_than_a_sweep_holds_is_refused_saying_why(tmp_path):
    path = sweep_file(tmp_path, "replicates = 1000000000000\n" + RANDOM)
    result = cli("validate", path, timeout=30)
    assert result.returncode == 2
    [line] = result.stderr.splitlines()
    assert "replicates" in line and "at most" in line


def test_a_huge_sweep_starts_at_once_and_stops_on_ctrl_c(tmp_path):
    """The first chunk is written within seconds (the runs are built chunk by chunk)."""
    path = sweep_file(tmp_path, "replicates = 10000000\nchunk_size = 2\n" + RANDOM)
    script = f"""
import sys
from dipolarnav.experiments._sweep import SweepInterrupted, run_sweep
def stop(done, todo):
    raise KeyboardInterrupt
try:
    run_sweep({str(path)!r}, {str(tmp_path / "out")!r}, workers=1, progress=stop,
              summarize=False)
except SweepInterrupted as err:
    print(err.result.runs_written, err.result.n_runs)
"""
    env = os.environ | {"PYTHONPATH": str(ROOT / "src")}
    try:
        result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                                timeout=120, env=env)
    except subprocess.TimeoutExpired:
        pytest.fail("a sweep of 1e7 runs wrote no chunk within 120 s")
    written, n_runs = map(int, result.stdout.split())
    assert n_runs == 10_000_000 and 2 <= written < 100, result.stderr


def test_overlapping_vehicles_are_the_first_few_and_a_count(tmp_path):
    result = cli("validate", FLEET, "--set", "fleet.n=100000", timeout=90)
    assert result.returncode == 2
    lines = result.stderr.splitlines()
    assert len(lines) <= 2 * 10 + 4, f"{len(lines)} lines"
    assert any("more pairs that overlap at the start" in line for line in lines)


def test_a_fleet_of_a_million_vehicles_is_one_line():
    result = cli("validate", FLEET, "--set", "fleet.n=1000000", timeout=30)
    assert result.returncode == 2
    [line] = result.stderr.splitlines()
    assert "fleet.n" in line and "at most 100,000" in line


def test_a_fleet_run_of_too_many_vehicle_steps_is_refused_naming_the_keys():
    result = cli("validate", FLEET, "--set", "fleet.n=1000", "--set", "simulation.duration=1e7",
                 timeout=60)
    assert result.returncode == 2
    [line] = result.stderr.splitlines()
    assert "simulation.duration" in line and "vehicle-steps" in line and "fewer vehicles" in line


def test_a_local_cluster_larger_than_the_machine_is_one_line(tmp_path):
    path = sweep_file(tmp_path, '[grid]\n"field.k" = [2.0]\n')
    result = cli("sweep", path, "--out", tmp_path / "out", "--local-cluster", 100000, timeout=30)
    assert result.returncode == 2
    [line] = result.stderr.splitlines()
    assert "--local-cluster 100000: this machine holds at most" in line
    assert not (tmp_path / "out").exists()


# -- tracebacks: huge integers, allocations before the size check, devices ------------------
BIG = "1" * 5000  # more digits than Python converts (4300)


@pytest.mark.parametrize("args, named", [
    (["validate", "paper", "--set", f"field.k={BIG}"], "--set field.k"),
    (["validate", FLEET, "--set", f"fleet.n={BIG}"], "--set fleet.n"),
    (["validate", "{seed}"], "seed"),
    (["validate", "{scenario}"], "k"),
    (["field", "paper", "--resolution", 1_000_000, "--out", "{tmp}/f.png"], "--resolution"),
    (["field", "paper", "--dpi", 100_000, "--out", "{tmp}/f.png"], "--dpi"),
    (["check", "paper", "--starts", 10**12], "--starts"),
    (["validate", "/dev/zero"], "not a regular file"),
])
def test_huge_values_and_devices_are_one_line_and_exit_2(tmp_path, args, named):
    (tmp_path / "seed.toml").write_text(f'name = "x"\nseed = {BIG}\n')
    (tmp_path / "scenario.toml").write_text(
        (ROOT / "examples" / "paper.toml").read_text().replace("\nk = 4.0", f"\nk = {BIG}"))
    args = [str(a).format(seed=tmp_path / "seed.toml", scenario=tmp_path / "scenario.toml",
                          tmp=tmp_path) for a in args]
    result = cli(*args, timeout=60)
    assert result.returncode == 2, result.stderr[-500:]
    [line] = result.stderr.splitlines()
    assert named in line and "Traceback" not in line
    assert not (tmp_path / "f.png").exists()


def test_a_file_with_a_byte_order_mark_is_read(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + (ROOT / "examples" / "paper.toml").read_bytes())
    result = cli("validate", path, timeout=60)
    assert result.returncode == 0, result.stderr
