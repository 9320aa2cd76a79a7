"""Fleet sweeps: a fleet file as the base of a sweep, random fleets by seed, the rows, the
summary (checked against the rows), resume after Ctrl-C, the coordination baseline on the
same fleets, and the command that reproduces a run."""

from __future__ import annotations

import math
import shlex
import tomllib
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest

import dipolarnav as dn
from dipolarnav import cli
from dipolarnav._errors import ScenarioError
from dipolarnav.experiments._fleet_sweep import FLEET_COLUMNS, summarize_fleets
from dipolarnav.experiments._sweep import _dask_chunk, chunk_table, run_sweep
from dipolarnav.experiments._sweep_design import SweepDesign, data_to_toml_text
from dipolarnav.experiments._sweep_summary import wilson_interval
from dipolarnav.fleet import parse_fleet, parse_fleet_with_settings

ROOT = Path(__file__).resolve().parents[1]

# Three vehicles in a small random world: short runs (a few thousand vehicle-steps each).
FLEET = """\
name = "tiny-random"
sensing_radius = 10.0

[fleet]
generator = "random"
seed = 0
n = 3
min_spacing = 3.0
min_goal_distance = 10.0
workspace_radius = 30.0
n_obstacles = 1
obstacle_radius = [3.0, 5.0]

[simulation]
duration = 15.0
"""

SWEEP = """\
name = "tiny-fleets"
scenario = "fleet.toml"
seed = 7
replicates = 3
chunk_size = 2

[grid]
coordination = ["decentralized", "none"]

[random_fleet]
"""


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    (tmp_path / "fleet.toml").write_text(FLEET)
    (tmp_path / "sweep.toml").write_text(SWEEP)
    return tmp_path


def design_of(folder: Path, text: str = SWEEP) -> SweepDesign:
    return SweepDesign.from_text(text, source="sweep.toml", base_dir=folder)


def without_wall_time(table: pa.Table) -> pa.Table:
    return table.drop_columns(["wall_time"])


@pytest.fixture
def finished(folder: Path):
    """The tiny sweep run once: (design, output folder, its rows)."""
    design = design_of(folder)
    out = folder / "out"
    result = run_sweep(design, out, workers=2, progress=False)
    assert result.completed and result.runs_written == 6
    return design, out, dn.load_results(out)


# -- the design -------------------------------------------------------------------------------
def test_a_fleet_base_takes_the_fleet_key_paths(folder):
    design = design_of(folder, SWEEP.replace("[grid]", '[grid]\n"fleet.n" = [2, 3]\n'
                                                       'sensing_radius = [8.0, 12]'))
    assert design.is_fleet and design.n_points == 8 and design.n_runs == 24
    assert design.column_kinds() == {"coordination": "string", "fleet.n": "int",
                                     "sensing_radius": "float"}
    fleet = design.scenario_for(5)
    info = design.run_info(5)
    assert fleet.n == info.values["fleet.n"]
    assert fleet.sensing_radius == info.values["sensing_radius"]
    assert fleet.coordination == info.values["coordination"]
    assert fleet.name == "tiny-fleets-run5"


@pytest.mark.parametrize("sweep, expected", [
    ('[grid]\n"fleet.nn" = [3]', 'sweep.toml: grid."fleet.nn": unknown key path of a fleet file'),
    ('[grid]\n"controller.k" = [1.0]', 'sweep.toml: grid."controller.k": unknown key path'),
    ('[grid]\n"fleet.seed" = [1, 2]',
     'sweep.toml: grid."fleet.seed": the fleet is random ([random_fleet])'),
    ('[grid]\ncoordination = ["decentralized", "nope"]',
     "sweep.toml: grid.\"coordination\"[1]: must be one of 'decentralized', 'none', got 'nope'"),
    ('[grid]\n"fleet.n" = [0, 3]', 'sweep.toml: grid."fleet.n"[0]: must be positive, got 0'),
    ('[grid]\n"fleet.n" = [2.5]', 'sweep.toml: grid."fleet.n"[0]: must be a non-negative integer'),
    ('[random]\ncoordination = {uniform = [0, 1]}',
     'sweep.toml: random."coordination".uniform: coordination takes string values; use choice'),
    ("[random_world]", "sweep.toml: random_world: not for a fleet base"),
    ("[random_fleet]\nn = 3", "sweep.toml: random_fleet.n: unknown key ([random_fleet] takes none"),
])
def test_bad_fleet_sweeps_are_one_line_naming_the_key(folder, sweep, expected):
    text = SWEEP.replace("[grid]\ncoordination = [\"decentralized\", \"none\"]\n", sweep + "\n")
    if sweep.startswith("[random_fleet]"):
        text = text[:text.rindex("[random_fleet]")]  # the sweep's own, at the end
    with pytest.raises(ScenarioError) as err:
        design_of(folder, text)
    assert len(err.value.problems) == 1, err.value.problems
    assert err.value.problems[0].startswith(expected), err.value.problems


def test_random_fleet_needs_a_random_generator_and_a_fleet_base(folder):
    (folder / "antipodal.toml").write_text('[fleet]\ngenerator = "antipodal"\nn = 4\n')
    with pytest.raises(ScenarioError, match='random_fleet: the base fleet antipodal.toml is not '
                                            'made by'):
        design_of(folder, SWEEP.replace("fleet.toml", "antipodal.toml"))
    with pytest.raises(ScenarioError, match="random_fleet: only with a fleet base"):
        design_of(folder, SWEEP.replace('"fleet.toml"', '"paper"'))


def test_validate_and_sweep_exit_2_with_one_line(folder, capsys):
    assert cli.main(["validate", str(folder / "sweep.toml")]) == 0
    assert "sweep.toml: valid fleet sweep (name 'tiny-fleets', 6 runs: 2 points x 3 " \
        "replicates" in capsys.readouterr().out
    bad = folder / "bad.toml"
    bad.write_text(SWEEP.replace("coordination = ", '"fleet.nn" = [1]\ncoordination = '))
    assert cli.main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'grid."fleet.nn": unknown key path of a fleet file' in err[0]
    assert cli.main(["sweep", str(bad), "--out", str(folder / "o"), "--quiet"]) == 2
    assert not (folder / "o").exists()


def test_each_replicate_its_own_random_fleet_shared_by_the_coordinations(folder):
    design = design_of(folder)
    fleets = [design.scenario_for(run) for run in range(design.n_runs)]
    for replicate in range(3):
        a, b = fleets[2 * replicate], fleets[2 * replicate + 1]
        assert (a.coordination, b.coordination) == ("decentralized", "none")
        assert a.vehicles == b.vehicles and a.world == b.world  # the same fleet
        seed = design.replicate_seed(replicate)
        drawn = dn.fleet.random_fleet(seed, 3, min_spacing=3.0, min_goal_distance=10.0,
                                      workspace_radius=30.0, n_obstacles=1,
                                      obstacle_radius=(3.0, 5.0))
        assert a.vehicles == drawn.vehicles and a.world == drawn.world
    assert fleets[0].vehicles != fleets[2].vehicles  # replicates differ


def test_base_toml_keeps_the_generator_and_reads_back(folder):
    design = design_of(folder)
    text = design.base_toml()
    assert tomllib.loads(text) == tomllib.loads(FLEET)
    assert 'generator = "random"' in text and "n = 3\n" in text  # integers stay integers


@pytest.mark.parametrize("data", [
    {"name": "x", "n": 3, "flag": True, "world": {"radius": 5, "obstacles": [
        {"center": [1.0, 2, 3], "radius": 1.5}, {"center": [0, 0, 0], "radius": 1}]},
     "vehicles": [{"radius": 1.0, "start": {"position": [1, 2, 3]},
                   "goal": {"position": [4.0, 5, 6], "attitude_deg": [0, 0, 90]}}]},
    {"fleet": {"generator": "antipodal", "n": 4, "rho": 30.0}, "sensing_radius": 12},
    {"a key": {"b.c": [1, 2]}, "e": []},
])
def test_data_to_toml_text_reads_back(data):
    assert tomllib.loads(data_to_toml_text(data)) == data


# -- running ----------------------------------------------------------------------------------
def test_a_small_fleet_sweep_runs_and_its_rows_are_the_fleets(finished):
    design, out, table = finished
    rows = table.to_pylist()
    assert [r["run"] for r in rows] == list(range(6))
    assert table.column_names[:5] == ["run", "point", "replicate", "seed", "coordination"]
    assert set(FLEET_COLUMNS) <= set(table.column_names)
    for r in rows:
        fleet = design.scenario_for(r["run"])
        assert r["n"] == 3 and r["threads"] == 1 and r["engine"] == "compiled"
        assert r["k_source"] == fleet.k_source
        assert r["n_obstacles"] == len(fleet.world.obstacles) == 1
        assert r["success"] == (r["outcome"] == "all_reached" and r["trusted"])
        assert r["vehicles_touched"] == r["collided"] + r["left_workspace"]
        assert r["reached"] + r["left_goal"] + r["collided"] + r["left_workspace"] \
            + r["stalled"] + r["timeout"] + r["diverged"] + r["step_limit"] == 3
        for key in ("arrival_heading_error_median", "final_heading_error_median",
                    "arrival_bank_error_median", "final_bank_error_median"):
            assert r[key] is None or 0.0 <= r[key] <= math.pi
        assert r["command"].startswith("dipolarnav run base.toml --set ")
        assert f"fleet.seed={r['seed']}" in r["command"]
    # The same run simulated on its own gives the same row (but for the wall time).
    traj = dn.fleet.simulate_fleet(design.scenario_for(3), threads=1)
    again = dn.experiments._fleet_sweep.fleet_row(traj, rows[3]["command"])
    assert {k: v for k, v in again.items() if k != "wall_time"} == \
        {k: rows[3][k] for k in again if k != "wall_time"}


def test_the_reproducing_command_gives_the_run_again(finished, capsys):
    design, out, table = finished
    row = table.to_pylist()[1]
    words = shlex.split(row["command"])
    settings = [words[i + 1] for i, w in enumerate(words) if w == "--set"]
    data = tomllib.loads((out / "base.toml").read_text())
    fleet = parse_fleet_with_settings(data, settings, source="base.toml")
    expected = design.scenario_for(1)
    assert fleet.replace(name=expected.name, description=expected.description) == expected
    run_out = out.parent / "again"
    code = cli.main(["run", str(out / "base.toml"), *sum((["--set", s] for s in settings), []),
                     "--out", str(run_out), "--no-figures", "--quiet"])
    assert code == (0 if row["success"] else 1)
    summary = (run_out / "summary.json").read_text()
    assert f'"outcome": "{row["outcome"]}"' in summary
    code = cli.main(["run", "--from-sweep", str(out), "--run", "1", "--out",
                     str(out.parent / "from-sweep"), "--no-figures"])
    assert "run 1: the same as recorded" in capsys.readouterr().out
    assert code == (0 if row["success"] else 1)


def test_a_dask_task_gives_the_chunk_of_the_local_run(finished):
    """The Dask task rebuilds the design from its texts (base.toml as written): the same rows."""
    design, out, table = finished
    payload = ((out / "sweep.toml").read_text(), (out / "base.toml").read_text(), "sweep.toml")
    task = _dask_chunk(payload, 1)
    assert without_wall_time(task).equals(without_wall_time(chunk_table(design, 1)))
    assert without_wall_time(task).equals(without_wall_time(table.slice(2, 2)))


def test_resume_after_ctrl_c_computes_only_the_rest(folder, finished):
    design, _, reference = finished
    out = folder / "interrupted"
    calls = []

    def stop_after_first(done, total):
        calls.append(done)
        raise KeyboardInterrupt

    with pytest.raises(dn.SweepInterrupted) as err:
        run_sweep(design, out, workers=1, progress=stop_after_first)
    written = err.value.result.runs_written
    assert 2 <= written < 6 and "--resume" in err.value.resume_command
    with pytest.raises(dn.DipolarNavError, match="already holds a sweep"):
        run_sweep(design, out, progress=False)
    result = run_sweep(None, out, resume=True, progress=False)
    assert result.completed and result.runs_computed == 6 - written
    table = dn.load_results(out)
    assert without_wall_time(table).equals(without_wall_time(reference))
    assert (out / "summary.json").is_file() and (out / "failures.csv").is_file()
    # A design that differs is refused.
    other = design_of(folder, SWEEP.replace("seed = 7", "seed = 8"))
    with pytest.raises(dn.DipolarNavError, match="holds a different sweep"):
        run_sweep(other, out, resume=True, progress=False)


def test_each_row_records_the_k_its_fleet_flew(folder):
    """``k``, ``k_source`` and ``k_certificate`` of each row are its fleet's (a sweep of
    ``field.k`` over ``"auto"`` and a number, one run a chunk: some parts' certificates all
    null, the others' text, read as one table). Fails without the columns."""
    text = SWEEP.replace("replicates = 3", "replicates = 1").replace("chunk_size = 2",
                                                                     "chunk_size = 1")
    text = text.replace('coordination = ["decentralized", "none"]',
                        'coordination = ["decentralized", "none"]\n"field.k" = ["auto", 3.0]')
    design = design_of(folder, text)
    out = folder / "out"
    run_sweep(design, out, workers=1, progress=False)
    table = dn.load_results(out)
    assert table.schema.field("k").type == pa.float64()
    assert table.schema.field("k_source").type == table.schema.field("k_certificate").type \
        == pa.string()
    for row in table.to_pylist():
        flown = dn.fleet.simulate_fleet(design.scenario_for(row["run"]), threads=1,
                                        duration=0.05).fleet_metrics
        assert row["k_source"] == flown["k_source"] == (
            "auto" if row["field.k"] == "auto" else "given")
        assert row["k_certificate"] == flown["k_certificate"]
        # One number, or null where the vehicles flew different certified k.
        assert row["k"] == (None if isinstance(flown["k"], list) else flown["k"])
        if row["k_source"] == "given":
            assert row["k"] == 3.0 and row["k_certificate"] is None
        else:
            assert row["k_certificate"].startswith("each vehicle's k certified")


def test_a_folder_written_before_the_k_columns_resumes_and_summarizes(folder, finished,
                                                                        monkeypatch, capsys):
    """A sweep folder whose first parts were written without ``k``, ``k_source`` and
    ``k_certificate`` (by a version before them: the columns left out of FLEET_COLUMNS while
    those parts are written) resumes: the rest is written with them, the table reads as one
    (null where the old parts say nothing), it summarizes, and an old run is reproduced as
    recorded. Fails with the parts concatenated without promote_options="permissive"."""
    from dipolarnav.experiments import _fleet_sweep

    design, _, reference = finished
    out = folder / "old"
    old_columns = {k: v for k, v in FLEET_COLUMNS.items()
                   if k not in ("k", "k_source", "k_certificate")}
    monkeypatch.setattr(_fleet_sweep, "FLEET_COLUMNS", old_columns)

    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(dn.SweepInterrupted) as err:
        run_sweep(design, out, workers=1, progress=stop)
    written = err.value.result.runs_written
    assert 2 <= written < 6
    old = dn.load_results(out)
    assert "k" not in old.column_names and old.num_rows == written
    monkeypatch.setattr(_fleet_sweep, "FLEET_COLUMNS", FLEET_COLUMNS)
    result = run_sweep(None, out, resume=True, progress=False)
    assert result.completed and result.runs_computed == 6 - written
    table = dn.load_results(out)
    assert table["run"].to_pylist() == list(range(6))
    assert table["k"].to_pylist()[:written] == [None] * written
    assert None not in table["k_source"].to_pylist()[written:]
    # The rows are the finished sweep's, but for what the old parts did not record.
    assert without_wall_time(table.drop_columns(["k", "k_source", "k_certificate"])).equals(
        without_wall_time(reference.drop_columns(["k", "k_source", "k_certificate"])))
    assert table.slice(written).select(["k", "k_source", "k_certificate"]).equals(
        reference.slice(written).select(["k", "k_source", "k_certificate"]))
    summary = dn.summarize(table, ["coordination"], directory=out)
    assert summary.to_dict() == dn.summarize(reference, ["coordination"],
                                             directory=out).to_dict()
    assert (out / "summary.json").is_file() and (out / "failures.csv").is_file()
    cli.main(["run", "--from-sweep", str(out), "--run", "0", "--out", str(folder / "again"),
              "--no-figures"])
    assert "run 0: the same as recorded" in capsys.readouterr().out


# -- the summary ------------------------------------------------------------------------------
def _rate(count, n):
    lo, hi = wilson_interval(count, n)
    return {"count": count, "n": n, "rate": count / n, "ci95": [lo, hi]}


def test_the_summary_numbers_are_those_of_the_rows(finished):
    design, out, table = finished
    rows = table.to_pylist()
    summary = dn.summarize(table, ["coordination"], directory=out)
    assert summary.data["kind"] == "fleet" and summary.data["runs"] == 6
    for name, group in summary.data["by_coordination"].items():
        mine = [r for r in rows if r["coordination"] == name]
        n = len(mine)
        assert group["runs"] == n == 3
        assert group["collision"] == _rate(sum(r["vehicles_touched"] > 0 for r in mine), n)
        assert group["vehicle_collision"] == _rate(sum(r["n_collisions"] > 0 for r in mine), n)
        assert group["vehicle_collided"] == _rate(sum(r["vehicles_touched"] for r in mine),
                                                  sum(r["n"] for r in mine))
        assert group["deadlock"] == _rate(sum(r["deadlock"] for r in mine), n)
        assert group["jammed"] == _rate(sum(r["jam_time"] is not None for r in mine), n)
        assert group["all_reached"] == _rate(sum(r["all_reached"] for r in mine), n)
        seps = [r["min_separation"] for r in mine if r["min_separation"] is not None]
        assert group["no_pair_within_sensing"] == n - len(seps)
        for key, q in (("min", 0.0), ("median", 0.5), ("max", 1.0)):
            got = group["min_separation"][key]
            assert got == (float(np.quantile(seps, q)) if seps else None)
        spans = [r["makespan"] for r in mine if r["all_reached"]]
        assert group["makespan"]["n"] == len(spans)
        assert group["makespan"]["median"] == (float(np.median(spans)) if spans else None)
    failed = [r["run"] for r in rows if not r["success"]]
    assert summary.data["failures"]["runs"] == failed
    for f in summary.failures:
        assert f["command"].startswith(f"dipolarnav run {out / 'base.toml'} --set ")
    text = summary.text()
    header = [line.split() for line in text.splitlines() if "collision (fleets" in line]
    assert len(header[0]) == 5 + 2 * 3  # the label, then each coordination's rate [interval]
    assert ["decentralized", "none"] in [line.split() for line in text.splitlines()]
    assert "paired on the same fleets (3 fleets" in text
    import csv

    with open(out / "failures.csv", newline="") as file:
        written = list(csv.DictReader(file))
    assert [int(w["run"]) for w in written] == failed
    header = (out / "failures.csv").read_text().splitlines()[0].split(",")
    assert header.count("coordination") == 1 and header[-1] == "command"
    for w in written:
        assert w["command"].startswith(f"dipolarnav run {out / 'base.toml'} --set ")
        assert w["coordination"] == rows[int(w["run"])]["coordination"]


def test_the_pairs_count_each_fleet_with_both_coordinations():
    """Made-up rows: the paired counts are those of the fleets (replicate, other values)."""
    base = {name: None for name in FLEET_COLUMNS}
    rows = []
    outcomes = [  # (replicate, n, coordination, vehicles touched, deadlock)
        (0, 4, "decentralized", 0, False), (0, 4, "none", 2, False),
        (1, 4, "decentralized", 2, False), (1, 4, "none", 2, False),
        (0, 8, "decentralized", 0, True), (0, 8, "none", 0, False),
        (1, 8, "none", 2, False),  # its decentralized run is missing: no pair
    ]
    for run, (rep, n, coord, touched, deadlock) in enumerate(outcomes):
        rows.append({**base, "run": run, "point": 0, "replicate": rep, "seed": rep, "fleet.n": n,
                     "coordination": coord, "n": n, "outcome": "collision" if touched else
                     ("deadlock" if deadlock else "all_reached"), "success": not touched and
                     not deadlock, "trusted": True, "vehicles_touched": touched,
                     "n_collisions": touched // 2, "all_reached": not touched and not deadlock,
                     "deadlock": deadlock, "min_separation": 1.0 + run, "makespan": 10.0 + run,
                     "command": "dipolarnav run base.toml --set fleet.seed=0"})
    summary = summarize_fleets(pa.Table.from_pylist(rows), ["fleet.n", "coordination"])
    pairs = summary.data["pairs"]
    assert pairs["n"] == 3 and pairs["coordinations"] == ["decentralized", "none"]
    assert pairs["collision_both"] == 1 and pairs["collision_neither"] == 1
    assert pairs["collision_only"] == {"decentralized": 0, "none": 1}
    assert pairs["deadlock_only"] == {"decentralized": 1, "none": 0}
    by_n = summary.data["by_parameter"]["fleet.n"]["values"]
    assert [v["value"] for v in by_n] == [4, 8]
    assert by_n[1]["by_coordination"]["none"]["collision"]["count"] == 1
    assert by_n[1]["by_coordination"]["none"]["runs"] == 2
    assert summary.data["by_coordination"]["decentralized"]["makespan"]["median"] == 10.0
    assert [f["run"] for f in summary.failures] == [1, 2, 3, 4, 6]


def test_the_benchmark_fleet_sweep_is_valid():
    design = SweepDesign.from_file(ROOT / "benchmarks" / "sweeps" / "fleets_random_1000.toml")
    assert design.is_fleet and design.random_fleet
    assert design.n_runs >= 2000 and design.grid["coordination"] == ["decentralized", "none"]
    sizes = design.grid["fleet.n"]
    assert min(sizes) == 4 and max(sizes) == 64
    assert design.replicates * len(sizes) >= 1000  # fleets, each flown both ways
    fleet = design.scenario_for(0)
    assert fleet.world.obstacles and not math.isnan(fleet.duration)
    assert parse_fleet(tomllib.loads(design.base_toml())).n == 16


def test_a_sweep_of_one_vehicle_and_of_a_fleet_of_one_take_the_same_path(tmp_path: Path):
    """One sweep path with a different vehicle count: the paper's scenario swept alone and as a
    fleet of one gives the same ids and parameter columns, the same groups by parameter, the
    same failed runs, and failures.csv the same columns before each kind's own."""
    from dipolarnav.experiments._sweep_summary import _Summary
    from dipolarnav.fleet import fleet_to_toml

    paper = dn.scenarios.paper()
    (tmp_path / "one.toml").write_text(dn.scenario_to_toml(paper))
    (tmp_path / "fleet.toml").write_text(fleet_to_toml(paper))  # its vehicle listed
    text = ('name = "{}"\nscenario = "{}.toml"\nseed = 1\nreplicates = 1\nchunk_size = 4\n\n'
            '[grid]\n"simulation.duration" = [5.0, 250.0]\n"field.eps" = [0.05, 0.1]\n')
    tables, summaries = [], []
    for name in ("one", "fleet"):
        design = SweepDesign.from_text(text.format(name, name), source=f"{name}.toml",
                                       base_dir=tmp_path)
        assert design.is_fleet == (name == "fleet")
        run_sweep(design, tmp_path / f"{name}-out", workers=1, progress=False)
        tables.append(dn.load_results(tmp_path / f"{name}-out"))
        summaries.append(dn.summarize(tables[-1], design.parameters,
                                      directory=tmp_path / f"{name}-out"))
    one, fleet = tables
    shared = ["run", "point", "replicate", "seed", "simulation.duration", "field.eps",
              "n_obstacles", "success"]
    assert one.select(shared).equals(fleet.select(shared))
    assert one["success"].to_pylist() == [False, False, True, True]  # 5 s: a timeout
    assert fleet["n"].to_pylist() == [1] * 4
    single, of_one = summaries
    assert isinstance(single, dn.SweepSummary) and isinstance(of_one, dn.fleet.FleetSweepSummary)
    assert isinstance(single, _Summary) and isinstance(of_one, _Summary)
    assert [f["run"] for f in single.failures] == [f["run"] for f in of_one.failures] == [0, 1]
    for key in ("count", "runs", "all_in"):
        assert single.to_dict()["failures"][key] == of_one.to_dict()["failures"][key]
    for p in design.parameters:
        a, b = single.data["by_parameter"][p], of_one.data["by_parameter"][p]
        assert a["binned"] == b["binned"]
        assert [(g["label"], g["n"]) for g in a["values"]] == [(g["label"], g["n"])
                                                               for g in b["values"]]
    heads = [(tmp_path / f"{name}-out" / "failures.csv").read_text().splitlines()[0].split(",")
             for name in ("one", "fleet")]
    assert heads[0][:6] == heads[1][:6] == ["run", "point", "replicate", "seed",
                                            "simulation.duration", "field.eps"]


def test_a_fleet_sweeps_run_of_one_vehicle_is_reproduced_as_recorded(folder, capsys):
    """A fleet sweep flies a fleet of one on the fleet kernel; ``run --from-sweep`` flies it
    there too, and compares it with the fleet's row (not one vehicle's metrics)."""
    (folder / "fleet.toml").write_text(FLEET.replace("n = 3", "n = 1")
                                       .replace("duration = 15.0", "duration = 2.0"))
    # (Its coordination swept would fly one run twice: refused. A gain instead.)
    design = design_of(folder, SWEEP.replace("replicates = 3", "replicates = 1").replace(
        'coordination = ["decentralized", "none"]', '"controller.k_u" = [4e-3, 5e-3]'))
    out = folder / "out"
    run_sweep(design, out, workers=1, progress=False)
    assert dn.load_results(out)["n"].to_pylist() == [1, 1]
    code = cli.main(["run", "--from-sweep", str(out), "--run", "0", "--out",
                     str(folder / "from-sweep"), "--no-figures"])
    text = capsys.readouterr().out
    assert "run 0: the same as recorded" in text, text
    assert dn.load_run(folder / "from-sweep").is_fleet
    assert code == 1  # 2 s: not arrived
    # Its recorded command names the fleet kernel (run would fly one vehicle on the per-run
    # kernel), and gives the recorded run again.
    command = dn.load_results(out)["command"][0].as_py()
    assert command.startswith("dipolarnav run base.toml --engine fleet --set "), command
    words = shlex.split(command)[1:]
    words[1] = str(out / "base.toml")
    assert cli.main([*words, "--out", str(folder / "again"), "--no-figures", "--quiet"]) == 1
    again, recorded = dn.load_run(folder / "again"), dn.load_run(folder / "from-sweep")
    assert again.is_fleet
    np.testing.assert_array_equal(again.states, recorded.states)
