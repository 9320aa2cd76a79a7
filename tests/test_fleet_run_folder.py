"""A fleet's run folder read back: ``dipolarnav.load_run`` on the folder ``run FLEET.toml``
writes gives the fleet's Trajectory that was written (arrays exactly, metrics and per-vehicle rows
from summary.json, the fleet of scenario.toml); malformed files are one-line errors naming the
file; ``dipolarnav view`` rebuilds the fleet's viewer page. Reference engine, short runs."""

from __future__ import annotations

import csv
import dataclasses
import doctest
import json
import math
from pathlib import Path

import numpy as np
import pytest
from _fleets import mixed_fleet, swap_fleet

import dipolarnav as dn
from dipolarnav import fleet
from dipolarnav._errors import DipolarNavError
from dipolarnav.cli import main
from dipolarnav.experiments._fleet_sweep import fleet_row
from dipolarnav.results import _run_folder
from dipolarnav.results._run_folder import FLEET_TRAJECTORY_COLUMNS
from dipolarnav.results._trajectory import fleet_separations

ARRAYS = ("t", "states", "commands", "potential", "active", "separation", "separation_pair")


@pytest.fixture(scope="module")
def mixed() -> dn.Trajectory:
    """Collisions, vehicles leaving the world (NaN commands after), and vehicles that never
    came within d_s of another (their min_separation is inf, null in summary.json)."""
    return fleet.simulate_fleet(mixed_fleet(), engine="reference")


def write_fleet_folder(traj: dn.Trajectory, folder: Path) -> Path:
    """The four files, as ``run FLEET.toml`` writes them."""
    folder.mkdir(parents=True, exist_ok=True)
    traj.to_csv(folder / "trajectory.csv")
    traj.to_parquet(folder / "trajectory.parquet")
    traj.to_json(folder / "summary.json")
    (folder / "scenario.toml").write_text(dn.scenario_to_toml(traj.scenario))
    return folder


def assert_same(again: dn.Trajectory, traj: dn.Trajectory) -> None:
    for name in ARRAYS:
        a, b = getattr(again, name), getattr(traj, name)
        assert a.shape == b.shape and a.dtype.kind == b.dtype.kind, name
        np.testing.assert_array_equal(a, b, err_msg=name)  # NaN where NaN, the rest exactly
    assert again.status == traj.status
    assert again.vehicles == traj.vehicles
    assert again.metrics == traj.metrics
    assert again.scenario == traj.scenario
    assert again.summary() == traj.summary()


# -- the round trip -----------------------------------------------------------------------
def test_load_run_gives_back_a_fleet_exactly(mixed, tmp_path):
    assert {s.value for s in mixed.status} == {"collided", "left_workspace"}
    assert not mixed.active[-1].any() and np.isnan(mixed.commands[-1]).all()
    assert math.isinf(mixed.vehicles[2]["min_separation"])  # written as null
    again = dn.load_run(write_fleet_folder(mixed, tmp_path / "run"))
    assert again.is_fleet
    assert_same(again, mixed)
    assert again.outcome is mixed.outcome and again.message == mixed.message
    assert again.table() == mixed.table()
    assert fleet_row(again, "x") == fleet_row(mixed, "x")


def test_load_run_of_the_folder_the_command_line_writes(tmp_path, capsys):
    path = tmp_path / "swap.toml"
    path.write_text(dn.scenario_to_toml(swap_fleet(4, duration=1.0)))
    out = tmp_path / "tmp" / "swap"
    code = main(["run", str(path), "--out", str(out), "--no-figures", "--engine", "reference",
                 "--quiet"])
    capsys.readouterr()
    assert code == 1  # a timeout, as asked
    again = dn.load_run(out)
    # The reference engine is deterministic: the same run again, but for its wall time.
    fresh = fleet.simulate_fleet(dn.load_scenario(path), engine="reference")
    fresh = dataclasses.replace(fresh, metrics={**fresh.metrics,
                                                "wall_time": again.metrics["wall_time"]})
    assert_same(again, fresh)
    assert again.summary() == json.loads((out / "summary.json").read_text())
    assert again.scenario == dn.load_scenario(out / "scenario.toml")


def test_separations_are_the_reference_engines(mixed):
    gap, pair = fleet_separations(mixed.scenario, mixed.positions, mixed.active)
    np.testing.assert_array_equal(gap, mixed.separation)
    np.testing.assert_array_equal(pair, mixed.separation_pair)
    assert np.isinf(gap).any() and np.isfinite(gap).any()  # pairs within d_s, and none
    none = fleet_separations(mixed.scenario, mixed.positions, np.zeros_like(mixed.active))
    assert np.isinf(none[0]).all() and (none[1] == -1).all()


def test_one_vehicle_is_the_n_1_case_of_the_one_reader_and_writer(tmp_path, monkeypatch):
    """One vehicle's folder and a fleet of one's are written by the same writer and read by
    the same reader, the layout the only difference; the numbers they share are the same
    text in trajectory.csv and the same arrays read back."""
    single = dn.simulate(dn.scenarios.paper(), duration=2.0)
    T = len(single)
    # A fleet of one flying the single vehicle's samples (a fleet's engine flies otherwise).
    one = dn.Trajectory(
        t=single.t, states=single.states[:, None], commands=single.commands[:, None],
        potential=single.potential[:, None], active=np.ones((T, 1), dtype=bool),
        separation=np.full(T, np.inf), separation_pair=np.full((T, 2), -1),
        status=(single.status,), vehicles=({"status": "timeout", "min_separation": math.inf},),
        metrics={"n": 1, "outcome": "timeout", "min_separation": math.inf, "wall_time": 0.0},
        scenario=fleet.antipodal(1, 30.0, duration=2.0))
    read = []

    def spy(path, layout, n=1):
        read.append((layout, n, columns := read_samples(path, layout, n)))
        return columns

    read_samples = _run_folder.read_samples
    monkeypatch.setattr(_run_folder, "read_samples", spy)
    folders = []
    for name, traj in (("single", single), ("one", one)):
        folder = tmp_path / name
        folder.mkdir()
        wrote = _run_folder.write_run_folder(traj, folder, dn.scenario_to_toml(traj.scenario))
        assert sorted(wrote) == sorted(p.name for p in folder.iterdir())
        folders.append(folder)
    again = [dn.load_run(f) for f in folders]
    assert [(layout.columns, n) for layout, n, _ in read] == [
        (_run_folder.TRAJECTORY_COLUMNS, 1), (FLEET_TRAJECTORY_COLUMNS, 1)]
    shared = [c for c in FLEET_TRAJECTORY_COLUMNS if c in _run_folder.TRAJECTORY_COLUMNS]
    assert len(shared) == 12  # t, the state, the command, the potential
    for c in shared:
        np.testing.assert_array_equal(read[0][2][c], read[1][2][c], err_msg=c)
    texts = [list(csv.DictReader((f / "trajectory.csv").open())) for f in folders]
    assert [[row[c] for c in shared] for row in texts[0]] == \
        [[row[c] for c in shared] for row in texts[1]]
    np.testing.assert_array_equal(again[0].positions, again[1].positions[:, 0])
    np.testing.assert_array_equal(again[0].states, single.states)
    assert_same(again[1], one)
    assert len(again[0]) == len(again[1]) == T and again[0].trusted and again[1].trusted


@pytest.mark.parametrize("module", [_run_folder, dn.results._trajectory])
def test_docstring_examples_run(module):
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0


# -- malformed files ----------------------------------------------------------------------
def _lines(path: Path) -> list[str]:
    return path.read_text().splitlines()


def _write(path: Path, lines: list[str]) -> None:
    path.write_text("\n".join(lines) + "\n")


def _set(path: Path, line: int, column: str, value: str) -> None:
    """Put ``value`` into field ``column`` of (1-based) ``line``."""
    lines = _lines(path)
    fields = lines[line - 1].split(",")
    fields[FLEET_TRAJECTORY_COLUMNS.index(column)] = value
    lines[line - 1] = ",".join(fields)
    _write(path, lines)


def _swap_rows(path: Path, a: int, b: int) -> None:
    lines = _lines(path)
    lines[a - 1], lines[b - 1] = lines[b - 1], lines[a - 1]
    _write(path, lines)


@pytest.mark.parametrize(("damage", "expected"), [
    (lambda f: f.write_text("t,x\n0,1\n"), "header must be t,vehicle,active,x,y,z,bank,"),
    (lambda f: f.write_text("t,x,y,z,bank,elevation,azimuth,u,w1,w2,w3,potential,clearance,"
                            "nearest,yaw_rate\n"), "header must be t,vehicle,active,"),
    (lambda f: f.write_text(""), "got an empty file"),
    (lambda f: _write(f, _lines(f)[:1]), "no samples after the header"),
    (lambda f: _write(f, _lines(f)[:-1]),
     "1327 rows after the header, not a whole number of samples of 4 vehicles"),
    (lambda f: _write(f, _lines(f)[:3] + ["1,2,3"] + _lines(f)[3:]),
     "line 4: 3 fields, expected 14"),
    (lambda f: _swap_rows(f, 6, 7), "line 6: vehicle 1, expected 0 (the rows of a sample "
                                    "hold vehicles 0 to 3, in order)"),
    (lambda f: _set(f, 9, "vehicle", "7"), "line 9: vehicle 7, expected 3"),
    (lambda f: _set(f, 5, "x", "east"), "line 5: x 'east' is not a number"),
    (lambda f: _set(f, 3, "active", "2"), "line 3: active must be 0 or 1, got 2"),
    (lambda f: _set(f, 8, "t", "0.5"), "line 8: t 0.5 differs from its sample's t 0.01 "
                                       "(line 6)"),
])
def test_a_malformed_trajectory_csv_is_one_line(mixed, tmp_path, damage, expected):
    folder = write_fleet_folder(mixed, tmp_path / "run")
    path = folder / "trajectory.csv"
    damage(path)
    with pytest.raises(DipolarNavError) as err:
        dn.load_run(folder)
    message = str(err.value)
    assert message.startswith(f"{path}: ") and expected in message, message
    assert "\n" not in message


def _summary(folder: Path, change) -> None:
    path = folder / "summary.json"
    data = json.loads(path.read_text())
    change(data)
    path.write_text(json.dumps(data))


@pytest.mark.parametrize(("damage", "expected"), [
    (lambda f: (f / "summary.json").write_text("{"), "not valid JSON"),
    (lambda f: (f / "summary.json").write_text("[1, 2]"),
     "must hold a JSON object of the fleet's metrics"),
    (lambda f: _summary(f, lambda d: d.update(outcome="won")),
     "outcome must be one of all_reached, left_goal, collision, deadlock"),
    (lambda f: _summary(f, lambda d: d.update(n=5)), "n is 5, but scenario.toml has 4 vehicles"),
    (lambda f: _summary(f, lambda d: d["vehicles"].pop()),
     "vehicles must be a list of 4 objects (one per vehicle of scenario.toml), got a list of 3"),
    (lambda f: _summary(f, lambda d: d.pop("vehicles")), "vehicles must be a list of 4 objects"),
    (lambda f: _summary(f, lambda d: d["vehicles"][2].update(status="lost")),
     "vehicles[2].status must be one of reached, "),
])
def test_a_malformed_summary_is_one_line(mixed, tmp_path, damage, expected):
    folder = write_fleet_folder(mixed, tmp_path / "run")
    damage(folder)
    with pytest.raises(DipolarNavError) as err:
        dn.load_run(folder)
    message = str(err.value)
    assert message.startswith(f"{folder / 'summary.json'}: ") and expected in message, message
    assert "\n" not in message


def test_a_fleet_folder_read_with_another_fleets_scenario_is_refused(mixed, tmp_path):
    folder = write_fleet_folder(mixed, tmp_path / "run")
    (folder / "scenario.toml").write_text(dn.scenario_to_toml(swap_fleet(3)))
    with pytest.raises(DipolarNavError, match="not a whole number of samples of 3 vehicles"):
        dn.load_run(folder)


# -- dipolarnav view ------------------------------------------------------------------------
def run(*args, capsys) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_view_rebuilds_the_fleets_viewer_exactly(tmp_path, capsys):
    path = tmp_path / "swap.toml"
    path.write_text(dn.scenario_to_toml(swap_fleet(4, duration=1.0)))
    out = tmp_path / "o"
    code, _, err = run("run", path, "--out", out, "--no-figures", "--html", "--engine",
                       "reference", "--quiet", capsys=capsys)
    assert code == 1, err
    page = (out / "viewer.html").read_text()
    assert "dipolarnav fleet viewer" in page
    code, printed, err = run("view", out, "--out", tmp_path / "again.html", capsys=capsys)
    assert code == 0 and err == "" and "again.html" in printed and "opens offline" in printed
    assert (tmp_path / "again.html").read_text() == page
    (out / "viewer.html").unlink()
    assert run("view", out, capsys=capsys)[0] == 0
    assert (out / "viewer.html").read_text() == page


def test_view_of_a_malformed_fleet_folder_is_one_line_exit_2(mixed, tmp_path, capsys):
    folder = write_fleet_folder(mixed, tmp_path / "run")
    _swap_rows(folder / "trajectory.csv", 2, 3)
    code, _, err = run("view", folder, capsys=capsys)
    assert code == 2 and err.splitlines() == [
        f"dipolarnav: error: {folder / 'trajectory.csv'}: line 2: vehicle 1, expected 0 (the "
        f"rows of a sample hold vehicles 0 to 3, in order)"]
    assert not (folder / "viewer.html").exists()
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    folder = write_fleet_folder(mixed, tmp_path / "good")
    code, _, err = run("view", folder, "--out", blocker / "v.html", capsys=capsys)
    assert code == 2 and len(err.splitlines()) == 1 and "cannot write there" in err
