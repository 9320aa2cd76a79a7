"""Sweeps: the design file (strict), run ids and seeds, execution locally and on Dask, resume
after Ctrl-C, and reproducing one run from the output folder."""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from _sweeps import read_results

import dipolarnav as dn
from dipolarnav import cli, worlds
from dipolarnav.experiments import _sweep as dn_sweep
from dipolarnav.experiments._sweep import run_sweep
from dipolarnav.experiments._sweep_design import SweepDesign

ROOT = Path(__file__).resolve().parents[1]

SMALL = """\
name = "small"
scenario = "paper"
seed = 3
replicates = 6
chunk_size = 5

[set]
"simulation.duration" = 40.0

[grid]
"field.k" = [3, 5]

[random]
"field.eps" = { uniform = [0.05, 0.2] }

[random_world]
n_obstacles = 2

[random_start]
"""

# Long enough that Ctrl-C and a killed worker land mid-sweep (about 2 s on 2 cores).
LONGER = """\
name = "longer"
replicates = 50
chunk_size = 10

[set]
"simulation.duration" = 150.0

[grid]
"field.k" = [3, 4]

[random_world]

[random_start]
"""


def write(tmp_path: Path, text: str, name: str = "sweep.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def without_wall_time(table):
    return table.drop_columns(["wall_time"])


@pytest.fixture(scope="module")
def small_reference(tmp_path_factory):
    """The small sweep, run once in-process on 2 threads."""
    folder = tmp_path_factory.mktemp("small")
    design = SweepDesign.from_text(SMALL, source="small.toml")
    run_sweep(design, folder / "out", workers=2, progress=False)
    return design, read_results(folder / "out")


# -- the design ----------------------------------------------------------------------------
def test_points_runs_and_seeds_follow_the_contract():
    text = SMALL.replace('"field.k" = [3, 5]', '"field.k" = [3, 5]\n"controller.k_u" = [1e-3, 2e-3, 5e-3]')
    design = SweepDesign.from_text(text)
    assert (design.n_points, design.n_runs, design.n_chunks) == (6, 36, 8)
    assert design.parameters == ["field.k", "controller.k_u", "field.eps"]
    combos = [(k, ku) for k in (3.0, 5.0) for ku in (1e-3, 2e-3, 5e-3)]  # row-major, file order
    for run in range(design.n_runs):
        info = design.run_info(run)
        replicate, point = run // 6, run % 6
        assert (info.point, info.replicate) == (point, replicate)
        assert (info.values["field.k"], info.values["controller.k_u"]) == combos[point]
        seed = int(np.random.SeedSequence([3, replicate]).generate_state(1)[0])
        assert info.seed == seed and 0 <= seed < 2**32
        eps = np.random.default_rng([3, replicate, point, 2]).uniform(0.05, 0.2)
        assert info.values["field.eps"] == eps
    assert list(design.chunk_runs(7)) == [35]
    # Common random numbers: every point of a replicate meets the same world and start.
    a, b = design.scenario_for(6), design.scenario_for(11)
    assert a.world == b.world and a.start == b.start and a.k == 3.0 and b.k == 5.0
    assert a.world == worlds.random_world(design.run_info(6).seed, n_obstacles=2)
    assert a.start == worlds.random_start(design.run_info(6).seed, a.world)
    assert a.name == "small-run6" and a.duration == 40.0
    assert design.scenario_for(6) == a  # a pure function of the run id


def test_draws_of_every_distribution_are_reproduced_independently():
    design = SweepDesign.from_text("""
name = "d"
seed = 11
replicates = 20
[random]
"controller.k_z" = { log_uniform = [1e3, 1e5] }
"field.kind" = { choice = ["dipolar", "classic"] }
"random_world.n_obstacles" = { integers = [1, 6] }
"controller.k_phi" = { choice = [4.0, [4, 4, 8]] }
[random_world]
""")
    kinds = design.column_kinds()
    assert kinds == {"controller.k_z": "float", "field.kind": "string",
                     "random_world.n_obstacles": "int", "controller.k_phi": "toml"}
    seen = set()
    for run in range(20):
        rng = np.random.default_rng([11, run, 0, 2])
        k_z = math.exp(rng.uniform(math.log(1e3), math.log(1e5)))
        kind = ["dipolar", "classic"][rng.integers(2)]
        n = int(rng.integers(1, 6, endpoint=True))
        phi = [4.0, [4.0, 4.0, 8.0]][rng.integers(2)]
        values = design.run_info(run).values
        assert values == {"controller.k_z": k_z, "field.kind": kind,
                          "random_world.n_obstacles": n, "controller.k_phi": phi}
        scenario = design.scenario_for(run)
        assert len(scenario.world.obstacles) == n and scenario.field_kind == kind
        assert 1e3 <= scenario.k_z <= 1e5
        seen.add(n)
    assert len(seen) > 2
    assert design.column_value("controller.k_phi", [4.0, 4.0, 8.0]) == "[4.0, 4.0, 8.0]"


BAD_DESIGNS = [
    ("", "name: missing (required)"),
    ('name = "x"\ncolour = 1', "colour: unknown key"),
    ('name = "x"\nseed = -1', "seed: must be a non-negative integer, got -1"),
    ('name = "x"\nreplicates = 0', "replicates: must be a positive integer, got 0"),
    ('name = "x"\nchunk_size = 2.5', "chunk_size: must be a positive integer, got 2.5"),
    ('name = "x"\nscenario = "nowhere"', "scenario: 'nowhere' is not a built-in scenario"),
    ('name = "x"\nscenario = "missing.toml"', "scenario: "),
    ('name = "x"\n[grid]\n"field.k" = []', 'grid."field.k": must be a non-empty array'),
    ('name = "x"\n[grid]\n"field.k" = 4', 'grid."field.k": must be a non-empty array'),
    ('name = "x"\n[grid]\n"field.k" = [1, "a"]', 'grid."field.k"[1]: must be a finite number'),
    ('name = "x"\n[grid]\n"field.q" = [1]', 'grid."field.q": unknown key path'),
    ('name = "x"\n[set]\n"field.k" = 4\n[grid]\n"field.k" = [1]', 'grid."field.k": also in [set]'),
    ('name = "x"\n[random]\n"field.eps" = { normal = [0, 1] }', 'random."field.eps": must be a table '
                                                                 'with one distribution'),
    ('name = "x"\n[random]\n"field.eps" = { uniform = [2, 1] }', 'random."field.eps".uniform: must be '
                                                                  'two finite numbers'),
    ('name = "x"\n[random]\n"controller.k_z" = { log_uniform = [0, 1] }',
     'random."controller.k_z".log_uniform: must be positive'),
    ('name = "x"\n[random]\n"field.kind" = { uniform = [0, 1] }',
     'random."field.kind".uniform: field.kind takes string values; use choice'),
    ('name = "x"\n[random_world]\n[random]\n"random_world.n_obstacles" = { uniform = [1, 3] }',
     "use integers or choice"),
    ('name = "x"\n[grid]\n"random_world.n_obstacles" = [1, 2]', "needs a [random_world] table"),
    ('name = "x"\n[random_world]\nsize = 3', "random_world.size: unknown key"),
    ('name = "x"\n[random_world]\nn_obstacles = -2', "random_world.n_obstacles: must be a non-negative"),
    ('name = "x"\n[random_start]\nclearance = "far"', "random_start.clearance: must be a finite number"),
    ('name = "x"\n[random_world]\n[grid]\n"world.radius" = [100.0]', 'grid."world.radius": the world '
                                                                      'is random'),
    ('name = "x"\n[random_world]\n[set]\n"world.radius" = 100.0',
     'set."world.radius": the world is random ([random_world]); use the random_world.* keywords'),
    ('name = "x"\n[random_start]\n[grid]\n"start.position" = [[1.0, 2.0, 3.0]]',
     'grid."start.position": the start is random ([random_start]); use the random_start.* '
     'keywords'),
    ('name = "x"\n[grid]\n"field.k" = [4, -1]', 'grid."field.k"[1]: must be positive, got -1'),
    ('name = "x"\n[random]\n"field.k" = {uniform = [-2.0, -1.0]}',
     'random."field.k".uniform[0]: must be positive, got -2'),
    ('name = "x"\n[random_world]\nn_obstacles = 5\nobstacle_radius = [60.0, 70.0]',
     "random_world.n_obstacles: could not place"),
    ('name = "x"\nset = 3', "set: must be a table"),
    ('name = = "x"', "not valid TOML"),
    # Found by a fresh-eyes review:
    ('name = "x"\n[grid]\n"field.k" = [2, 2.0]', 'grid."field.k": 2.0 is given twice'),
    ('name = "x"\n[random]\n"random_world.n_obstacles" = {integers = [1, 4]}\n'
     '[random_world]\nn_obstacles = 3', 'random."random_world.n_obstacles": also given in '
     '[random_world]'),
    ('name = "x"\n[random_world]\n[random_start]\nclearance = -1.0',
     "random_start.clearance: must be a finite non-negative number"),
    # A fleet's setting varied over one vehicle: every point would fly the same run.
    ('name = "x"\n[grid]\nsensing_radius = [10.0, 20.0]',
     'grid."sensing_radius": a setting of fleets, which changes nothing for the base '
     "scenario's one vehicle"),
    ('name = "x"\n[random]\ncoordination = {choice = ["none", "decentralized"]}',
     'random."coordination": a setting of fleets'),
]


@pytest.mark.parametrize(("text", "expected"), BAD_DESIGNS)
def test_bad_designs_are_one_line_naming_the_key_and_exit_2(tmp_path, capsys, text, expected):
    path = write(tmp_path, text)
    with pytest.raises(dn.ScenarioError) as err:
        SweepDesign.from_file(path).check_runs()
    assert expected in str(err.value)
    assert str(err.value).startswith(str(path))
    code = cli.main(["sweep", str(path), "--out", str(tmp_path / "out")])
    stderr = capsys.readouterr().err
    assert code == 2 and expected in stderr and "Traceback" not in stderr
    assert not (tmp_path / "out").exists()  # nothing started


ONE_LISTED = """
[world]
radius = 60.0
[[vehicles]]
start.position = [-25.0, 0.0, 0.0]
goal.position = [25.0, 0.0, 0.0]
"""


@pytest.mark.parametrize("swept", ['[grid]\nsensing_radius = [5.0, 10.0]',
                                   '[random]\ncoordination = {choice = ["none", "decentralized"]}',
                                   '[grid]\nX = [0.2, 0.4]\n"Y" = [10.0, 20.0]'])
def test_a_fleets_setting_over_one_listed_vehicle_is_refused_as_over_the_short_way(
        tmp_path, capsys, swept):
    """A base file that lists one vehicle (no generator) is a fleet sweep's base, but a
    fleet's setting changes nothing there either: every point flew the same run (exit 0).
    Now the short way's line, one per swept key."""
    (tmp_path / "one.toml").write_text(ONE_LISTED)
    path = write(tmp_path, f'name = "x"\nscenario = "one.toml"\n{swept}')
    with pytest.raises(dn.ScenarioError) as err:
        SweepDesign.from_file(path)
    table = swept[1:swept.index("]")]
    assert [line.split(": ")[1].partition(".")[0] for line in err.value.problems] == (
        [table] * (len(swept.splitlines()) - 1))
    for line in err.value.problems:
        assert line.startswith(f"{path}: ") and line.endswith(
            "a setting of fleets, which changes nothing for the base scenario's one vehicle "
            "(every value would fly the same run); sweep it over a fleet of two or more "
            "vehicles")
    assert len(err.value.problems) == len(swept.splitlines()) - 1
    code = cli.main(["sweep", str(path), "--out", str(tmp_path / "out")])
    assert code == 2 and "a setting of fleets" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    # A generator of one vehicle, its count not swept: one vehicle at every point too.
    (tmp_path / "gen.toml").write_text('[fleet]\ngenerator = "antipodal"\nn = 1\n')
    path = write(tmp_path, f'name = "x"\nscenario = "gen.toml"\n{swept}')
    with pytest.raises(dn.ScenarioError, match="a setting of fleets"):
        SweepDesign.from_file(path)
    # Its count swept or set (a generator's keyword): the fleets may have more vehicles.
    grid_n = (f'{swept}\n"fleet.n" = [1, 4]' if swept.startswith("[grid]")
              else f'[grid]\n"fleet.n" = [1, 4]\n{swept}')
    for text in (f'[set]\n"fleet.n" = 4\n{swept}', grid_n):
        path = write(tmp_path, f'name = "x"\nscenario = "gen.toml"\n{text}')
        assert SweepDesign.from_file(path).n_runs >= 1


def test_a_run_that_cannot_be_built_is_named_before_any_work(tmp_path):
    # A fixed start in random worlds: some worlds put an obstacle on it.
    text = 'name = "x"\nreplicates = 60\n[random_world]\nn_obstacles = 12\nobstacle_radius = [15.0, 25.0]\n'
    design = SweepDesign.from_text(text, source="s.toml")
    bad = []
    for run in range(design.n_runs):
        try:
            design.scenario_for(run)
        except dn.ScenarioError as err:
            bad.append((run, str(err)))
    assert bad, "expected some random worlds to cover the paper's start"
    run, message = bad[0]
    assert message.startswith(f"s.toml: run {run} (point 0, replicate {run}): start")
    with pytest.raises(dn.ScenarioError) as err:
        run_sweep(design, tmp_path / "out", progress=False)
    # One line for the runs alike (the others' ids listed), with the first one's message.
    where, _, text = message.splitlines()[0].partition("): ")
    first = str(err.value).splitlines()[0]
    others = ", ".join(str(r) for r, _ in bad[1:])
    assert first == f"{where}) and run{'s' if len(bad) > 2 else ''} {others} like it: {text}"
    assert not (tmp_path / "out").exists()


def test_design_hash_tracks_what_decides_the_runs(tmp_path):
    h = SweepDesign.from_text(SMALL).design_hash
    assert SweepDesign.from_text("# a comment\n" + SMALL.replace('name = "small"',
                                 'name = "small"\ndescription = "words"')).design_hash == h
    assert SweepDesign.from_text(SMALL.replace("[3, 5]", "[3.0, 5.0]")).design_hash == h
    for change in (("[3, 5]", "[3, 6]"), ("seed = 3", "seed = 4"), ("chunk_size = 5", "chunk_size = 4"),
                   ("n_obstacles = 2", "n_obstacles = 3")):
        assert SweepDesign.from_text(SMALL.replace(*change)).design_hash != h, change
    base = write(tmp_path, dn.scenario_to_toml(dn.scenarios.paper()), "base.toml")
    with_file = SMALL.replace('scenario = "paper"', 'scenario = "base.toml"')
    assert SweepDesign.from_text(with_file, base_dir=tmp_path).design_hash == h
    base.write_text(dn.scenario_to_toml(dn.scenarios.paper().replace(k_u=1e-3)))
    assert SweepDesign.from_text(with_file, base_dir=tmp_path).design_hash != h


# -- execution -----------------------------------------------------------------------------
def test_small_sweep_end_to_end_via_the_cli(tmp_path, small_reference):
    design, reference = small_reference
    path = write(tmp_path, SMALL)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "dipolarnav", "sweep", str(path), "--out", str(out),
                           "--workers", "2"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "12 runs (2 points x 6 replicates) in 3 chunks of 5" in proc.stdout
    assert (out / "sweep.toml").read_text() == SMALL
    assert dn.load_scenario(out / "base.toml") == dn.scenarios.paper()
    from dipolarnav.experiments._sweep_folder import resolved_design_hash

    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest == {"format": 2, "name": "small", "n_runs": 12, "n_points": 2, "chunk_size": 5,
                        "design_hash": design.design_hash,
                        "resolved_hash": resolved_design_hash(design),
                        "parameters": ["field.k", "field.eps"],
                        "dipolarnav_version": dn.__version__, "parts_log": "parts.jsonl"}
    parts = sorted(p.name for p in (out / "results").iterdir())
    assert parts == ["part-000000.parquet", "part-000001.parquet", "part-000002.parquet"]
    log = [json.loads(line) for line in (out / "parts.jsonl").read_text().splitlines()]
    assert sorted(e["chunk"] for e in log) == [0, 1, 2]
    for entry in log:
        part = out / "results" / entry["file"]
        assert entry["bytes"] == part.stat().st_size
        assert entry["sha256"] == hashlib.sha256(part.read_bytes()).hexdigest()
        assert (entry["first_run"], entry["n_runs"]) == (5 * entry["chunk"], (5, 5, 2)[entry["chunk"]])
    assert [pq.read_metadata(out / "results" / p).num_rows for p in parts] == [5, 5, 2]
    table = read_results(out)
    assert table["run"].to_pylist() == list(range(12))  # one row per run, none twice
    metrics = list(dn.simulate(design.scenario_for(0)).metrics)
    assert table.column_names == ["run", "point", "replicate", "seed", "field.k", "field.eps",
                                  "n_obstacles", "status", "success",
                                  *[m for m in metrics if m != "status"]]
    assert str(table.schema.field("seed").type) == "int64"
    assert str(table.schema.field("field.k").type) == "double"
    assert str(table.schema.field("success").type) == "bool"
    assert without_wall_time(table).equals(without_wall_time(reference))
    # Each row is what simulate() gives for that run's scenario.
    rows = table.to_pylist()
    for run in (0, 7, 11):
        traj = dn.simulate(design.scenario_for(run))
        row = rows[run]
        assert row["status"] == traj.status.value and row["success"] == traj.success
        assert row["n_obstacles"] == 2 and row["field.k"] == (3.0, 5.0)[run % 2]
        assert traj.metrics["min_separation"] == math.inf  # no other vehicle: null in a
        assert row["min_separation"] is None  # row, as in summary.json and a fleet's rows
        for name, value in traj.metrics.items():
            if name not in ("status", "wall_time", "min_separation"):
                assert row[name] == value, name


def test_an_existing_sweep_needs_resume_and_the_same_design(tmp_path, capsys):
    path = write(tmp_path, SMALL)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(path), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert cli.main(["sweep", str(path), "--out", str(out)]) == 2
    assert "already holds a sweep; pass --resume" in capsys.readouterr().err
    other = write(tmp_path, SMALL.replace("[3, 5]", "[3, 6]"), "other.toml")
    assert cli.main(["sweep", str(other), "--out", str(out), "--resume"]) == 2
    assert "--resume: " in (err := capsys.readouterr().err) and "holds a different sweep" in err
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "file").write_text("x")
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "junk")]) == 2
    assert "is not a sweep folder" in capsys.readouterr().err
    assert cli.main(["sweep", "--out", str(tmp_path / "new")]) == 2
    assert "SWEEP.toml: required" in capsys.readouterr().err


def _snapshot(results: Path) -> dict[str, tuple[int, bytes]]:
    return {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in results.glob("part-*.parquet")}


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_just_after_a_part_is_written_is_counted_with_it(tmp_path, monkeypatch):
    """Ctrl-C that lands between writing a chunk's part file and committing it to the log
    takes effect after the commit: the part files are the committed ones, and what the
    interrupted sweep says is written is what the folder holds. (It said 30 of 100 with 40
    in part files once, in CI.)"""
    real = dn_sweep.append_log
    calls = []

    def append_log(results, part):
        calls.append(part.chunk)
        if len(calls) == 2:
            signal.raise_signal(signal.SIGINT)  # the part file is on disk, not yet committed
        real(results, part)

    monkeypatch.setattr(dn_sweep, "append_log", append_log)
    with pytest.raises(dn.SweepInterrupted) as err:
        run_sweep(write(tmp_path, SMALL), tmp_path / "out", workers=1, progress=False)
    parts = list((tmp_path / "out" / "results").glob("part-*.parquet"))
    on_disk = sum(pq.read_metadata(p).num_rows for p in parts)
    assert err.value.result.runs_written == on_disk >= 10  # the chunks running finish too


def test_resume_after_ctrl_c_recomputes_and_duplicates_nothing(tmp_path):
    path = write(tmp_path, LONGER)
    out = tmp_path / "out"
    # SIGINT as a terminal delivers it, also where this runs in the background (a shell
    # without job control starts background jobs with SIGINT ignored, and Python then
    # leaves it ignored: the sweep ran to its end).
    proc = subprocess.Popen([sys.executable, "-m", "dipolarnav", "sweep", str(path), "--out", str(out),
                             "--workers", "2"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=_default_sigint)
    deadline = time.monotonic() + 60
    while len(list((out / "results").glob("part-*.parquet"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    before = _snapshot(out / "results")
    assert 2 <= len(before) < 10, "the interrupt should land mid-sweep"
    written = sum(pq.read_metadata(out / "results" / n).num_rows for n in before)
    assert f"{written} of 100 runs are written" in stderr
    command = f"dipolarnav sweep {path} --out {out} --resume"
    assert command in stderr
    assert not list((out / "results").glob(".part-*"))
    resumed = subprocess.run([sys.executable, "-m", *shlex.split(command), "--workers", "2"],
                             capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    assert f"ran {100 - written} runs" in resumed.stdout
    after = _snapshot(out / "results")
    assert {n: after[n] for n in before} == before  # finished chunks untouched
    assert len(after) == 10
    table = read_results(out)
    assert table["run"].to_pylist() == list(range(100))
    reference = tmp_path / "reference"
    run_sweep(SweepDesign.from_file(path), reference, workers=2, progress=False)
    assert without_wall_time(table).equals(without_wall_time(read_results(reference)))


def test_resume_reruns_only_missing_parts_and_may_omit_the_file(tmp_path, small_reference):
    design, reference = small_reference
    out = tmp_path / "out"
    run_sweep(design, out, progress=False)
    (out / "results" / "part-000001.parquet").unlink()
    (out / "results" / ".part-000001.123.tmp").write_text("a write that never finished")
    before = _snapshot(out / "results")
    counts = []
    result = run_sweep(None, out, resume=True, progress=lambda done, total: counts.append((done, total)))
    assert result.completed and result.runs_computed == 5 and result.runs_written == 12
    assert result.chunks_written == [1] and counts == [(5, 5)]
    assert {n: v for n, v in _snapshot(out / "results").items() if n in before} == before
    assert not (out / "results" / ".part-000001.123.tmp").exists()
    assert without_wall_time(read_results(out)).equals(without_wall_time(reference))


def test_text_metrics_are_text_in_every_part(tmp_path):
    """A chunk where every run's ``contact`` (or ``k_certificate``: a given ``k``) is null
    writes a string column, as a chunk with one does: the parts read as one table. Fails
    with a column of nulls typed as numbers (float64 does not join string)."""
    text = SMALL.replace('"field.k" = [3, 5]', '"field.k" = ["auto", 3]').replace(
        "replicates = 6", "replicates = 2").replace("chunk_size = 5", "chunk_size = 1")
    out = tmp_path / "out"
    run_sweep(SweepDesign.from_text(text, source="sweep.toml"), out, workers=1, progress=False)
    for part in sorted((out / "results").glob("part-*.parquet")):
        schema = pq.read_schema(part)
        for name in ("contact", "k_certificate", "message", "lyapunov_check"):
            assert str(schema.field(name).type) == "string", (part.name, name)
        assert str(schema.field("end_time").type) == str(schema.field("min_separation").type) \
            == "double"
    table = dn.load_results(out)
    certificates = table["k_certificate"].to_pylist()
    assert [c is None for c in certificates] == [k != "auto" for k in table["field.k"].to_pylist()]
    # inf (no other vehicle) is null, as in summary.json and a fleet sweep's rows
    assert table["min_separation"].to_pylist() == [None] * 4
    dn.summarize(table, ["field.k", "field.eps"])


def test_a_folder_written_with_null_text_columns_as_numbers_reads_as_one_table(tmp_path,
                                                                              monkeypatch):
    """A folder written before text metrics were string in every part (a chunk whose runs
    all had a null ``k_certificate`` wrote float64) is read as one table and resumes: a
    column of nulls takes the type the other parts give it. Fails as such folders did
    ("the part files do not have the same columns"), with the fix of the writer alone."""
    import pyarrow as pa

    text = SMALL.replace('"field.k" = [3, 5]', '"field.k" = ["auto", 3]').replace(
        "replicates = 6", "replicates = 2").replace("chunk_size = 5", "chunk_size = 1")
    metric_column = dn_sweep.metric_column

    def old_column(name, values):  # the writer before: a column of nulls is float64
        if all(v is None for v in values):
            return pa.nulls(len(values), pa.float64())
        return metric_column(name, values)

    monkeypatch.setattr(dn_sweep, "metric_column", old_column)
    out = tmp_path / "out"
    design = SweepDesign.from_text(text, source="sweep.toml")
    with contextlib.suppress(dn.ScenarioError):  # its own summary may refuse the parts
        run_sweep(design, out, workers=1, progress=False)
    kinds = {str(pq.read_schema(p).field("k_certificate").type)
             for p in (out / "results").glob("part-*.parquet")}
    assert kinds == {"string", "double"}  # the folder of the old writer
    monkeypatch.setattr(dn_sweep, "metric_column", metric_column)
    table = dn.load_results(out)
    assert str(table.schema.field("k_certificate").type) == "string"
    assert [c is None for c in table["k_certificate"].to_pylist()] == [
        k != "auto" for k in table["field.k"].to_pylist()]
    result = run_sweep(None, out, resume=True, progress=False)
    assert result.completed and (out / "summary.json").is_file()
    dn.summarize(table, ["field.k", "field.eps"])


def test_a_folder_written_before_the_row_keys_resumes_and_summarizes(tmp_path, monkeypatch,
                                                                     small_reference):
    """A sweep of one vehicle whose first parts were written without ``contact``,
    ``end_time`` and ``min_separation`` (by a version before them: the columns dropped from
    the chunks while those parts are written) resumes with them, reads as one table (null
    where the old parts say nothing) and summarizes as the finished sweep does."""
    design, reference = small_reference
    new = ("contact", "end_time", "min_separation")
    vehicle_columns = dn_sweep._vehicle_columns

    def old_columns(design, infos, columns, workers):
        vehicle_columns(design, infos, columns, workers)
        for name in new:
            del columns[name]

    monkeypatch.setattr(dn_sweep, "_vehicle_columns", old_columns)
    out = tmp_path / "out"

    def stop(done, total):
        raise KeyboardInterrupt

    with pytest.raises(dn.SweepInterrupted) as err:
        run_sweep(design, out, workers=1, progress=stop)
    written = err.value.result.runs_written
    assert 5 <= written < 12 and "contact" not in read_results(out).column_names
    monkeypatch.setattr(dn_sweep, "_vehicle_columns", vehicle_columns)
    result = run_sweep(None, out, resume=True, progress=False)
    assert result.completed and result.runs_computed == 12 - written
    table = dn.load_results(out)
    assert table["contact"].to_pylist()[:written] == [None] * written
    assert without_wall_time(table.drop_columns(list(new))).equals(
        without_wall_time(reference.drop_columns(list(new))))
    assert table.slice(written).select(new).equals(reference.slice(written).select(new))
    assert str(table.schema.field("contact").type) == "string"
    summary = dn.summarize(table, design.parameters, directory=out)
    assert summary.to_dict() == dn.summarize(reference, design.parameters,
                                             directory=out).to_dict()
    assert (out / "summary.json").is_file()


@pytest.mark.parametrize("quiet", [False, True])
def test_sweep_warns_of_an_uncertified_k_under_quiet_too(tmp_path, monkeypatch, capsys, quiet):
    """A given ``k`` not certified for a run's world is one line on stderr, with
    ``--quiet`` too (as ``run --quiet`` says it: the runs may be held by the minimum); the
    other notes are not said under ``--quiet``. Fails with --quiet silencing every warning."""
    monkeypatch.setattr(dn_sweep, "_warned_worlds", set())  # once per world in the process
    (tmp_path / "base.toml").write_text((ROOT / "examples" / "spurious_minimum.toml").read_text())
    path = write(tmp_path, 'name = "held"\nscenario = "base.toml"\nreplicates = 2\n\n'
                           '[set]\n"simulation.duration" = 1.0\n')
    args = ["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "1",
            "--no-progress"]
    assert cli.main([*args, *(["--quiet"] if quiet else [])]) == 0
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert lines == ["dipolarnav: warning: held-run0: field.k = 1.5 is not certified for this "
                     "world (the search found 1 spurious minimum, a numerical search, not a "
                     'proof); field.k = "auto" would use k = 2'], captured.err
    assert (captured.out == "") is quiet


def test_the_summary_is_written_with_the_manifest_parameters(tmp_path, monkeypatch, capsys):
    calls = []

    class Summary:
        def write(self, directory):
            calls.append(("write", Path(directory)))

        def text(self):
            return "SUMMARY REPORT"

    # load_results and summarize (which tells a fleet sweep's rows from one vehicle's) are
    # the sweep module's own.
    monkeypatch.setattr(dn_sweep, "load_results",
                        lambda directory: calls.append(("load", Path(directory)))
                        or read_results(directory))

    def summarize(table, parameters, *, directory=None):
        calls.append(("summarize", table.num_rows, parameters, directory))
        return Summary()

    monkeypatch.setattr(dn_sweep, "summarize", summarize)
    out = tmp_path / "out"
    assert cli.main(["sweep", str(write(tmp_path, SMALL)), "--out", str(out), "--workers", "2"]) == 0
    assert calls == [("load", out), ("summarize", 12, ["field.k", "field.eps"], str(out)),
                     ("write", out)]
    assert "SUMMARY REPORT" in capsys.readouterr().out


def test_run_from_sweep_reproduces_a_recorded_run_from_the_folder_alone(tmp_path, capsys):
    base = dn.scenarios.paper().replace(k_u=4e-3)
    write(tmp_path, dn.scenario_to_toml(base), "base.toml")
    path = write(tmp_path, SMALL.replace('scenario = "paper"', 'scenario = "base.toml"'))
    out = tmp_path / "sweep-out"
    assert cli.main(["sweep", str(path), "--out", str(out), "--quiet"]) == 0
    recorded = read_results(out).to_pylist()[9]
    path.unlink()
    (tmp_path / "base.toml").unlink()  # DIR alone must suffice
    run_dir = tmp_path / "run9"
    capsys.readouterr()
    code = cli.main(["run", "--from-sweep", str(out), "--run", "9", "--out", str(run_dir),
                     "--no-figures"])
    printed = capsys.readouterr().out
    assert code == (0 if recorded["success"] else 1)
    assert f"sweep {out} run 9: the same as recorded" in printed
    summary = json.loads((run_dir / "summary.json").read_text())
    scenario = dn.load_scenario(run_dir / "scenario.toml")
    assert scenario.name == "small-run9" and scenario.k_u == 4e-3
    for name, value in summary.items():
        if name != "wall_time":
            assert recorded[name] == (None if value is None else value), name
    assert cli.main(["run", "--from-sweep", str(out), "--run", "12"]) == 2
    assert "--run 12: the sweep 'small' has runs 0 to 11" in capsys.readouterr().err
    assert cli.main(["run", "--from-sweep", str(out)]) == 2
    assert "--from-sweep: needs --run ID" in capsys.readouterr().err
    assert cli.main(["run", "paper", "--from-sweep", str(out), "--run", "1"]) == 2
    capsys.readouterr()
    for engine in ("fleet", "reference", "compiled"):  # compared with another kind's record
        assert cli.main(["run", "--from-sweep", str(out), "--run", "1", "--engine", engine,
                         "--out", str(tmp_path / "e")]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"--engine {engine}: not with --from-sweep" in err
    assert not (tmp_path / "e").exists()
    assert cli.main(["run"]) == 2
    assert "SCENARIO: required" in capsys.readouterr().err


def test_without_dask_the_scheduler_option_says_what_to_install(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    path = write(tmp_path, SMALL)
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "o"), "--scheduler",
                     "tcp://127.0.0.1:8786"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "pip install 'dipolarnav[cluster]'" in err
    assert not (tmp_path / "o").exists()
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "o"), "--local-cluster", "2",
                     "--workers", "2"]) == 2
    assert "--workers: only for local execution" in capsys.readouterr().err


def test_the_example_sweep_is_valid():
    design = SweepDesign.from_file(ROOT / "examples" / "sweep.toml")
    design.check_runs()
    assert design.n_runs <= 200 and design.parameters


# -- Dask ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed", reason="Dask is not installed "
                                      "(pip install 'dipolarnav[cluster]')")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=":0") as local, \
            distributed.Client(local) as client:
        yield local, client


def test_dask_results_equal_the_local_run(tmp_path, cluster, small_reference):
    local, _ = cluster
    design, reference = small_reference
    result = run_sweep(design, tmp_path / "out", scheduler=local.scheduler_address, progress=False)
    assert result.completed and result.runs_computed == 12
    assert without_wall_time(read_results(tmp_path / "out")).equals(without_wall_time(reference))


def test_a_killed_dask_worker_loses_and_duplicates_nothing(tmp_path, cluster):
    local, client = cluster
    design = SweepDesign.from_text(LONGER, source="longer.toml")
    killed = []
    victim = sorted(client.run(os.getpid).values())[0]  # a worker process

    def kill_one_worker(done, total):
        if not killed:
            os.kill(victim, signal.SIGKILL)
            killed.append((victim, done))

    result = run_sweep(design, tmp_path / "dask", scheduler=local.scheduler_address,
                       progress=kill_one_worker)
    assert killed and killed[0][1] < 100, "the worker should die mid-sweep"
    assert result.completed and result.runs_computed == 100
    table = read_results(tmp_path / "dask")
    assert table["run"].to_pylist() == list(range(100))
    run_sweep(design, tmp_path / "local", workers=2, progress=False)
    assert without_wall_time(table).equals(without_wall_time(read_results(tmp_path / "local")))
    client.wait_for_workers(2, timeout=30)  # the nanny restarted it


def test_local_cluster_option_via_the_cli(tmp_path, small_reference):
    pytest.importorskip("distributed", reason="Dask is not installed (pip install 'dipolarnav[cluster]')")
    _, reference = small_reference
    path = write(tmp_path, SMALL)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "dipolarnav", "sweep", str(path), "--out", str(out),
                           "--local-cluster", "2", "--quiet"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""
    assert without_wall_time(read_results(out)).equals(without_wall_time(reference))



def test_manual_documents_every_sweep_key_and_distribution():
    from dipolarnav.experiments._sweep_design import (
        _START_KEYWORDS,
        _WORLD_KEYWORDS,
        DISTRIBUTIONS,
        SWEEP_KEYS,
    )

    section = (ROOT / "docs" / "sweeps.md").read_text()
    for key in [*SWEEP_KEYS, *DISTRIBUTIONS, *_WORLD_KEYWORDS, *_START_KEYWORDS]:
        assert key in section, key
    assert "dipolarnav sweep examples/sweep.toml --out sweep-out --resume" in section


def test_validate_checks_sweep_files_too(tmp_path, capsys):
    good = ROOT / "examples" / "sweep.toml"
    assert cli.main(["validate", str(good), "paper"]) == 0
    out = capsys.readouterr().out
    assert f"{good}: valid sweep (name 'k-small', 24 runs: 2 points x 12 replicates" in out
    bad = write(tmp_path, 'name = "x"\nreplicates = 2\n[grid]\n"field.k" = [4, -1]')
    assert cli.main(["validate", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == [f'dipolarnav: error: {bad}: grid."field.k"[1]: must be '
                                        f'positive, got -1']
    assert "Traceback" not in err
    assert cli.main(["validate", str(good), "--set", "field.k=2"]) == 2
    assert "--set applies to scenario files" in capsys.readouterr().err


def test_an_address_dask_cannot_parse_is_one_line(tmp_path, capsys):
    pytest.importorskip("distributed")
    for address in ("notaurl", ""):
        code = cli.main(["sweep", str(ROOT / "examples" / "sweep.toml"), "--out",
                         str(tmp_path / "out"), "--scheduler", address])
        err = capsys.readouterr().err
        assert code == 2 and "--scheduler" in err and "Traceback" not in err
        assert len(err.strip().splitlines()) == 1
        assert not (tmp_path / "out").exists()


def test_a_damaged_results_file_is_named_by_run_from_sweep(tmp_path, capsys):
    run_sweep(SweepDesign.from_text(SMALL, source="small.toml"), tmp_path / "out", progress=False,
              summarize=False)
    part = sorted((tmp_path / "out" / "results").glob("part-*.parquet"))[0]
    part.write_bytes(b"not parquet")
    code = cli.main(["run", "--from-sweep", str(tmp_path / "out"), "--run", "0", "--out",
                     str(tmp_path / "run0"), "--no-figures", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and f"{part}: cannot be read as a results file" in err
    assert "Traceback" not in err


# -- Dask under fire -----------------------------------------------------------------------
def _loopback_server(answer):
    """A TCP server on 127.0.0.1 (a free port) calling ``answer(connection)`` per client, in
    a daemon thread; stop it with the returned function."""
    import socket
    import threading

    server = socket.create_server(("127.0.0.1", 0))
    server.settimeout(0.2)
    stop = threading.Event()

    def serve():
        while not stop.is_set():
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            with conn:
                answer(conn)
        server.close()

    threading.Thread(target=serve, daemon=True).start()
    return server.getsockname()[1], stop.set


def _answer_400(conn):
    conn.settimeout(0.5)
    try:
        conn.recv(65536)  # whatever the client says, or nothing
    except OSError:
        pass
    conn.sendall(b"HTTP/1.1 400 Bad Request\r\nContent-Length: 0\r\nConnection: close\r\n\r\n")


def _http_server():
    import http.server
    import threading

    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    return httpd.server_address[1], httpd.shutdown


def _main_within(argv, seconds):
    """cli.main(argv) in a thread: its exit code, or None if it has not ended in ``seconds``."""
    import threading

    codes = []
    thread = threading.Thread(target=lambda: codes.append(cli.main(argv)), daemon=True)
    thread.start()
    thread.join(seconds)
    return codes[0] if codes else None


@pytest.mark.parametrize("server", ["http-400", "http.server"])
def test_a_scheduler_that_is_not_dask_is_one_line_within_the_timeout(tmp_path, capsys, monkeypatch,
                                                                    server):
    pytest.importorskip("distributed")
    import dipolarnav.experiments._sweep as sweep_module

    monkeypatch.setattr(sweep_module, "SCHEDULER_TIMEOUT", 2.0)
    port, stop = _loopback_server(_answer_400) if server == "http-400" else _http_server()
    address = f"tcp://127.0.0.1:{port}"
    try:
        code = _main_within(["sweep", str(write(tmp_path, SMALL)), "--out", str(tmp_path / "out"),
                             "--scheduler", address], 60)
    finally:
        stop()
    assert code is not None, "the sweep hung on a server that is not a Dask scheduler"
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err, err
    [line] = err.strip().splitlines()
    assert f"no Dask scheduler answered at {address}: " in line
    assert ("'HTTP/1.1 400 Bad Request', which is not the Dask protocol" in line
            if server == "http-400" else "nothing came back within 2 s" in line)
    assert not (tmp_path / "out").exists()


KILLED_SWEEP = """\
import sys
import dipolarnav.experiments._sweep as s
from dipolarnav import cli
if __name__ == "__main__":  # not in the worker processes (they import this file again)
    s.NO_WORKER_TIMEOUT = 3.0
    sys.exit(cli.main(sys.argv[1:]))
"""


def _sweep_under_fire(tmp_path, text, *, kill_from, every, quiet=False, kills=None):
    """Run ``dipolarnav sweep --local-cluster 2`` in a subprocess and SIGKILL its Dask
    workers every ``every`` seconds, from the start (``kill_from = "start"``) or once the
    first part is committed (``"commit"``); with ``kills``, that many workers once (default:
    all of them, until the sweep ends). Returns (exit code, stdout, stderr, kills made)."""
    psutil = pytest.importorskip("psutil")
    pytest.importorskip("distributed")
    path = write(tmp_path, text)
    out = tmp_path / "out"
    script = write(tmp_path, KILLED_SWEEP, "killed_sweep.py")
    args = [sys.executable, str(script), "sweep", str(path), "--out", str(out),
            "--local-cluster", "2", *(["--quiet"] if quiet else [])]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    made = 0
    deadline = time.monotonic() + 90
    try:
        parent = psutil.Process(proc.pid)
        while proc.poll() is None and time.monotonic() < deadline:
            if kill_from == "commit" and not any((out / "results").glob("part-*.parquet")):
                time.sleep(0.05)
                continue
            if kills is None or made < kills:
                try:  # the worker processes (not multiprocessing's resource tracker)
                    children = [c for c in parent.children(recursive=True)
                                if "spawn_main" in " ".join(c.cmdline())]
                except psutil.Error:
                    children = []
                for child in children[:kills]:
                    with contextlib.suppress(psutil.Error):
                        child.send_signal(signal.SIGKILL)
                        made += 1
            time.sleep(every)
        assert proc.poll() is not None, "the sweep hung"
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return proc.returncode, stdout, stderr, made


def test_a_dask_cluster_killed_again_and_again_stops_with_one_line(tmp_path):
    code, _, err, made = _sweep_under_fire(tmp_path, LONGER, kill_from="commit", every=0.3)
    assert made
    assert "Traceback" not in err and "KilledWorker(" not in err, err
    errors = [line for line in err.splitlines() if line.startswith("dipolarnav: error")]
    assert code in (1, 2) and len(errors) == 1, err
    assert "the sweep stopped" in errors[0] or "failed on the Dask cluster" in errors[0]
    assert errors[0].endswith(f"--out {tmp_path / 'out'} --resume")
    result = run_sweep(None, tmp_path / "out", resume=True, workers=2, progress=False,
                       summarize=False)
    assert result.completed
    assert read_results(tmp_path / "out")["run"].to_pylist() == list(range(100))


def test_a_worker_killed_while_the_cluster_starts_is_one_line(tmp_path):
    code, _, err, made = _sweep_under_fire(tmp_path, SMALL, kill_from="start", every=0.02)
    assert made
    assert "Traceback" not in err, err
    errors = [line for line in err.splitlines() if line.startswith("dipolarnav: error")]
    assert len(errors) == 1 and code in (1, 2), err
    assert "--local-cluster 2: the Dask cluster did not start" in errors[0] \
        or "the sweep stopped" in errors[0] or "failed on the Dask cluster" in errors[0], err


def test_dask_warnings_are_quiet_under_quiet(tmp_path, small_reference):
    shorter = LONGER.replace("replicates = 50", "replicates = 20")
    code, stdout, err, made = _sweep_under_fire(tmp_path, shorter, kill_from="commit", every=0.5,
                                                quiet=True, kills=1)
    assert made and code == 0, err
    assert stdout == "" and err == "", err
    assert read_results(tmp_path / "out")["run"].to_pylist() == list(range(40))


@pytest.mark.parametrize("quiet", [False, True])
def test_a_sweep_says_it_compiles_as_run_does(tmp_path, capsys, monkeypatch, quiet):
    """A first sweep, stderr not a terminal: the kernel is compiled (or loaded) before the
    runs with run's one-line notice on stderr, not silently inside the first chunk; --quiet
    keeps it silent. (A fake compile_kernel stands for a cold cache, whose compile takes
    30 s.)"""
    from dipolarnav.engines import _simulate

    calls = []

    def cold_compile(scenario, *, notice=True, stream=None):
        calls.append(notice)
        if notice:
            print(_simulate.COMPILE_NOTICE, file=stream or sys.stderr)
        return True

    monkeypatch.setattr(_simulate, "compile_kernel", cold_compile)
    path = write(tmp_path, SMALL.replace("replicates = 6", "replicates = 1"))
    args = ["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "1"]
    assert cli.main(args + (["--quiet"] if quiet else [])) == 0
    err = capsys.readouterr().err
    assert calls == ([] if quiet else [True])
    assert (_simulate.COMPILE_NOTICE in err) is not quiet, err
