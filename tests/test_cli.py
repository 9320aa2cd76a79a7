"""The command line, end to end in subprocesses: outputs, exit codes, one-line errors."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from dipolarnav import load_scenario
from dipolarnav.engines._simulate import COMPILE_NOTICE

ROOT = Path(__file__).resolve().parents[1]


def cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dipolarnav", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    proc = cli("run", "paper", "--out", str(out))
    return proc, out


def test_run_paper_writes_everything(paper_run):
    proc, out = paper_run
    assert proc.returncode == 0, proc.stderr
    # Nothing on stderr but, on a cold Numba cache, the one-line compile notice.
    assert proc.stderr in ("", COMPILE_NOTICE + "\n"), proc.stderr
    for name in ("trajectory.csv", "summary.json", "scenario.toml", "trajectory.png",
                 "rates.png", "potential.png"):
        assert (out / name).stat().st_size > 0, name
    for name in ("trajectory.png", "rates.png", "potential.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "reached"
    assert summary["min_clearance"] > 0
    assert summary["max_potential_increase"] <= 1e-12
    assert "reached" in proc.stdout and str(out) in proc.stdout
    with (out / "trajectory.csv").open() as f:
        rows = list(csv.reader(f))
    assert rows[0][:7] == ["t", "x", "y", "z", "bank", "elevation", "azimuth"]
    assert len(rows) - 1 == summary["steps"] + 1
    last = np.array(rows[-1][1:4], dtype=float)
    assert np.linalg.norm(last) == pytest.approx(summary["final_position_error"])


def test_scenario_toml_reproduces_the_run(paper_run, tmp_path):
    _, out = paper_run
    assert load_scenario(out / "scenario.toml").name == "paper"
    proc = cli("run", str(out / "scenario.toml"), "--out", str(tmp_path), "--no-figures",
               "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""
    a = json.loads((out / "summary.json").read_text())
    b = json.loads((tmp_path / "summary.json").read_text())
    a.pop("wall_time"), b.pop("wall_time")
    assert a == b


def test_overrides_and_not_reached_exit_code(tmp_path):
    proc = cli("run", "paper", "--out", str(tmp_path), "--duration", "3", "--time-step", "0.02",
               "--record-every", "10", "--no-figures")
    assert proc.returncode == 1, proc.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "timeout" and summary["time_step"] == 0.02
    assert summary["steps"] == 150
    assert "timeout" in proc.stdout
    assert not (tmp_path / "trajectory.png").exists()


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (["run", "nonesuch"], "not a built-in scenario"),
        (["run", "missing.toml"], "no such file"),
        (["run", "paper", "--time-step", "-1"], "--time-step: must be a positive number"),
        (["run", "paper", "--duration", "nan"], "--duration: must be a positive number"),
        (["run", "paper", "--record-every", "0"], "--record-every: must be a positive integer"),
        (["run", "paper", "--bogus"], "unrecognized arguments: --bogus"),
        (["fly"], "invalid choice: 'fly'"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path, args, expected):
    proc = cli(*args, cwd=tmp_path)
    assert proc.returncode == 2
    assert expected in proc.stderr
    assert "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1 or "usage" in proc.stderr


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("[world]\nradius = 50.0\n[start]\nposition = [0.0, 0.0, 60.0]\n",
         "start.position: [0.0, 0.0, 60.0] is outside the workspace"),
        ("[world]\nradius = -5.0\n[start]\nposition = [1.0, 0.0, 0.0]\n",
         "world.radius: must be positive"),
        ("[world]\nradius = 50.0\nflavour = 1\n[start]\nposition = [1.0, 0.0, 0.0]\n",
         "world.flavour: unknown key"),
        ("[world\n", "not valid TOML"),
    ],
)
def test_bad_scenario_file_is_one_line_and_exit_2(tmp_path, text, expected):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    proc = cli("run", str(path), "--out", str(tmp_path / "out"))
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert expected in lines[0] and lines[0].startswith("dipolarnav: error: ")
    assert not (tmp_path / "out" / "summary.json").exists()


def test_help_explains_every_option():
    top = cli("--help")
    assert top.returncode == 0 and "run" in top.stdout and "exit codes" in top.stdout
    run = cli("run", "--help")
    assert run.returncode == 0
    for option in ("--out", "--duration", "--time-step", "--record-every", "--no-figures",
                   "--no-locate-switches", "--quiet", "--progress", "trajectory.csv", "rates.png"):
        assert option in run.stdout


def test_scenario_command_prints_loadable_toml(tmp_path):
    proc = cli("scenario", "paper")
    assert proc.returncode == 0
    path = tmp_path / "p.toml"
    path.write_text(proc.stdout)
    assert load_scenario(path).world.radius == 150.0


def test_progress_bar_on_request(tmp_path):
    proc = cli("run", "paper", "--out", str(tmp_path), "--duration", "30", "--no-figures",
               "--progress")
    assert proc.returncode == 1
    assert "simulating paper [" in proc.stderr and "steps/s" in proc.stderr
    assert "100%" in proc.stderr


def test_unwritable_output_is_one_line_before_simulating(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    proc = cli("run", "paper", "--out", str(blocker / "out"))
    assert proc.returncode == 2
    assert proc.stderr.startswith("dipolarnav: error: --out") and "cannot write" in proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""


def test_names_with_quotes_round_trip_and_make_safe_folders(tmp_path):
    path = tmp_path / "q.toml"
    path.write_text('name = "my \\"q\\" ../run"\ndescription = "a \\\\ b"\n'
                    "[world]\nradius = 50.0\n[start]\nposition = [-40.0, 5.0, 0.0]\n")
    proc = cli("run", str(path), "--duration", "1", "--no-figures", cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr
    folders = list((tmp_path / "dipolarnav-out").iterdir())
    assert [f.name for f in folders] == ["my_q_.._run"]
    again = load_scenario(folders[0] / "scenario.toml")
    assert again.name == 'my "q" ../run' and again.description == "a \\ b"


def test_small_k_runs_without_traceback(tmp_path):
    path = tmp_path / "k.toml"
    path.write_text("[world]\nradius = 50.0\n[start]\nposition = [-40.0, 5.0, 0.0]\n"
                    "[field]\nk = 0.9\n[simulation]\nduration = 2.0\n")
    proc = cli("run", str(path), "--out", str(tmp_path / "o"), "--no-figures")
    assert proc.returncode in (0, 1), proc.stderr
    assert "Traceback" not in proc.stderr


def test_failed_lyapunov_check_is_stated_plainly(tmp_path):
    path = tmp_path / "coarse.toml"
    # The paper's law (the defaults' bounds keep V falling even with plain steps).
    path.write_text("[world]\nradius = 50.0\n[start]\nposition = [-30.0, 10.0, 5.0]\n"
                    "[field]\nk = 4.0\n[vehicle]\nmax_speed = inf\n"
                    "[controller]\nk_l = 0.0\napproach_rate = inf\n"
                    "[simulation]\nduration = 30.0\n")
    proc = cli("run", str(path), "--out", str(tmp_path / "o"), "--no-figures",
               "--no-locate-switches")
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["lyapunov_check"].startswith("FAILED")
    assert "Lyapunov check: FAILED" in proc.stdout
    assert "dipolarnav: warning: Lyapunov check FAILED" in proc.stderr


def test_a_closed_pipe_ends_quietly():
    """`dipolarnav scenario paper | head -0`: the reader is gone before the first write."""
    import subprocess
    import sys

    proc = subprocess.Popen([sys.executable, "-m", "dipolarnav", "scenario", "paper"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    proc.wait(timeout=60)
    assert "Traceback" not in err and "BrokenPipeError" not in err
    assert proc.returncode == 141
