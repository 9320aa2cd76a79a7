"""``run --out``: a folder never ends up holding files of two runs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

import dipolarnav as dn
from dipolarnav._errors import DipolarNavError
from dipolarnav.results._run_folder import RUN_OUTPUTS, clear_run_outputs, prepare_run_folder


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dipolarnav", *args], capture_output=True,
                          text=True, timeout=300)


def other_scenario(tmp_path: Path) -> Path:
    path = tmp_path / "inputs" / "other.toml"
    path.parent.mkdir(exist_ok=True)
    path.write_text(dn.scenario_to_toml(dn.scenarios.paper().replace(name="other")))
    return path


def test_another_runs_folder_is_refused_in_one_line(tmp_path):
    out = tmp_path / "out"
    assert cli("run", "paper", "--duration", "1", "--no-figures", "--html", "--out",
               str(out)).returncode == 1
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    proc = cli("run", str(other_scenario(tmp_path)), "--duration", "1", "--no-figures",
               "--out", str(out))
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and proc.stdout == ""
    assert "another run (scenario 'paper')" in proc.stderr and "--force" in proc.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # nothing touched


def test_force_replaces_the_other_runs_files(tmp_path):
    out = tmp_path / "out"
    cli("run", "paper", "--duration", "1", "--no-figures", "--html", "--out", str(out))
    assert (out / "viewer.html").exists()
    proc = cli("run", str(other_scenario(tmp_path)), "--duration", "1", "--no-figures",
               "--out", str(out), "--force")
    assert proc.returncode == 1, proc.stderr  # a timeout: ran and wrote
    assert not (out / "viewer.html").exists()  # the viewer titled 'paper' is gone
    assert sorted(p.name for p in out.iterdir()) == ["scenario.toml", "summary.json",
                                                     "trajectory.csv", "trajectory.parquet"]
    assert dn.load_run(out).scenario.name == "other"


def test_the_same_scenario_replaces_its_previous_run(tmp_path):
    out = tmp_path / "out"
    cli("run", "paper", "--duration", "1", "--no-figures", "--html", "--out", str(out))
    proc = cli("run", "paper", "--duration", "2", "--no-figures", "--out", str(out))
    assert proc.returncode == 1, proc.stderr
    assert not (out / "viewer.html").exists()  # not a stale viewer of the 1 s run
    assert json.loads((out / "summary.json").read_text())["final_time"] == 2.0


def test_a_folder_of_other_files_is_refused_and_force_keeps_them(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "figure2.csv").write_text("x\n1\n")
    proc = cli("run", "paper", "--duration", "1", "--no-figures", "--out", str(out))
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1
    assert "'figure2.csv'" in proc.stderr and "--force" in proc.stderr
    assert [p.name for p in out.iterdir()] == ["figure2.csv"]
    proc = cli("run", "paper", "--duration", "1", "--no-figures", "--out", str(out), "--force")
    assert proc.returncode == 1, proc.stderr
    assert (out / "figure2.csv").read_text() == "x\n1\n" and (out / "summary.json").exists()


def test_field_pictures_and_animations_may_share_the_folder(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "field-z0.png").write_bytes(b"png")
    (out / "flight.gif").write_bytes(b"gif")
    prepare_run_folder(out, "paper")  # no error
    (out / "scenario.toml").write_text(dn.scenario_to_toml(dn.scenarios.paper()))
    (out / "rates.svg").write_text("<svg/>")
    prepare_run_folder(out, "paper")
    assert sorted(clear_run_outputs(out)) == ["rates.svg", "scenario.toml"]
    assert sorted(p.name for p in out.iterdir()) == ["field-z0.png", "flight.gif"]


def test_hidden_files_beside_a_committed_run_are_kept(tmp_path):
    """docs/paper holds a .gitignore beside the committed run: rerunning there is no error."""
    out = tmp_path / "out"
    out.mkdir()
    (out / ".gitignore").write_text("*.csv\n")
    prepare_run_folder(out, "paper")  # no error
    (out / "scenario.toml").write_text(dn.scenario_to_toml(dn.scenarios.paper()))
    prepare_run_folder(out, "paper")
    clear_run_outputs(out)
    assert [p.name for p in out.iterdir()] == [".gitignore"]


def test_an_unreadable_previous_run_is_another_run(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "summary.json").write_text("{}")
    with pytest.raises(DipolarNavError, match="no readable scenario.toml says which"):
        prepare_run_folder(out, "paper")
    prepare_run_folder(out, "paper", force=True)


def test_a_file_as_out_is_one_line(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(DipolarNavError, match="exists and is not a folder"):
        prepare_run_folder(blocker, "paper")


def test_run_outputs_name_every_file_run_writes(tmp_path):
    out = tmp_path / "out"
    proc = cli("run", "paper", "--duration", "1", "--html", "--out", str(out))
    assert proc.returncode == 1, proc.stderr
    assert {p.name for p in out.iterdir()} <= set(RUN_OUTPUTS)


def test_a_single_run_writes_the_trajectory_as_parquet_too(tmp_path):
    """trajectory.parquet holds the columns of trajectory.csv, in order, with the same values
    (the CSV's repr floats are exact), ``nearest`` as integers."""
    import csv

    import numpy as np
    import pyarrow.parquet as pq

    out = tmp_path / "out"
    proc = cli("run", "paper", "--duration", "1", "--no-figures", "--out", str(out))
    assert proc.returncode == 1, proc.stderr  # a timeout: ran and wrote
    assert "wrote trajectory.csv, trajectory.parquet, summary.json" in proc.stdout
    with (out / "trajectory.csv").open() as f:
        rows = list(csv.reader(f))
    table = pq.read_table(out / "trajectory.parquet")
    assert table.column_names == rows[0]
    assert table.num_rows == len(rows) - 1 == json.loads(
        (out / "summary.json").read_text())["steps"] + 1
    values = np.array(rows[1:], dtype=float)
    for i, name in enumerate(rows[0]):
        column = table.column(name).to_numpy()
        assert column.dtype == (np.int64 if name == "nearest" else np.float64), name
        assert np.array_equal(column, values[:, i]), name
    assert dn.load_run(out).t.size == table.num_rows  # load_run reads the CSV, as before


def test_a_run_read_back_has_the_infinities_it_had(tmp_path):
    """summary.json holds no infinity: ``min_separation`` (inf: no other vehicle) and
    ``max_potential_increase`` (-inf: no step compared, a run that starts at its goal) are
    written as null and read back as the infinities they were, not ``None``."""
    from dipolarnav.results._run_folder import write_run_folder

    scenario = dn.scenarios.paper().replace(start=dn.Pose((0.3, 0, 0), (0, 0, 0)))
    traj = dn.simulate(scenario, progress=False)
    assert traj.metrics["max_potential_increase"] == -float("inf")
    write_run_folder(traj, tmp_path, dn.scenario_to_toml(scenario))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["max_potential_increase"] is None and summary["min_separation"] is None
    back = dn.load_run(tmp_path)
    assert back.metrics["max_potential_increase"] == -float("inf")
    assert back.metrics["min_separation"] == float("inf")
    assert {k: v for k, v in back.metrics.items() if k != "wall_time"} == {
        k: v for k, v in traj.metrics.items() if k != "wall_time"}
