"""The command line on fleet files: validate, run (outputs, the summary, exit codes), --set,
and one-line errors with exit code 2. Runs are short and on the reference engine."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

import dipolarnav as dn
from dipolarnav.cli import main

ROOT = Path(__file__).resolve().parents[1]
ANTIPODAL = ROOT / "examples" / "fleet_antipodal.toml"
RANDOM = ROOT / "examples" / "fleet_random.toml"

# Two vehicles side by side, 10 from their goals, far from each other, mirror images of
# each other: both arrive in the same step (k_u = 0.5), and are at their goals at the end
# (a vehicle that arrives first overshoots its goal by 4 before the other arrives: left_goal).
ARRIVE = """
name = "pair"
sensing_radius = 10.0

[world]
radius = 60.0

[controller]
k_u = 0.5

[simulation]
duration = 5.0

[[vehicles]]
start.position = [-5.0, -10.0, 0.0]
goal.position = [5.0, -10.0, 0.0]

[[vehicles]]
start.position = [-5.0, 10.0, 0.0]
goal.position = [5.0, 10.0, 0.0]
"""

# Two vehicles head-on, ignoring each other: they collide in the middle.
HEAD_ON = """
name = "head-on"
sensing_radius = 10.0
coordination = "none"

[world]
radius = 60.0

[controller]
k_u = 0.5

[simulation]
duration = 5.0

[[vehicles]]
start.position = [-5.0, 0.0, 0.0]
goal.position = [5.0, 0.0, 0.0]

[[vehicles]]
start.position = [5.0, 0.0, 0.0]
start.attitude_deg = [0.0, 0.0, 180.0]
goal.position = [-5.0, 0.0, 0.0]
goal.attitude_deg = [0.0, 0.0, 180.0]
"""


@pytest.fixture
def arrive(tmp_path) -> Path:
    path = tmp_path / "pair.toml"
    path.write_text(ARRIVE)
    return path


def run(*args, capsys) -> tuple[int, str, str]:
    code = main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


REF = ("--engine", "reference")


# -- validate ---------------------------------------------------------------------------
def test_validate_fleet_files(arrive, capsys):
    code, out, err = run("validate", ANTIPODAL, RANDOM, arrive, capsys=capsys)
    assert code == 0, err
    lines = out.splitlines()
    assert lines[0].startswith(f"{ANTIPODAL}: valid fleet (name 'fleet-antipodal', 8 vehicles, "
                               f"0 obstacles, dipolar field k = auto (8), eps = 0.1, sensing "
                               f"radius 20, coordination decentralized; 12000 steps of 0.01 s")
    # k = "auto": the certificate's line after each file's
    assert lines[1] == (f"{ANTIPODAL}: each vehicle's k certified for its goal in the static "
                        f"world: 2 for 8 of 8 (a numerical search, not a proof); flown at least "
                        f"8, since the other vehicles are not in the certificate")
    assert "12 vehicles, 4 obstacles" in lines[2]
    assert "2 vehicles" in lines[4] and err == ""


def test_a_given_fleet_k_that_is_not_certified_is_warned_about(capsys):
    """One line on stderr naming the vehicles whose static fields have spurious minima at
    the given k, and what "auto" would fly; a certified k, or "auto", gives none."""
    code, out, err = run("validate", RANDOM, "--set", "field.k=2", capsys=capsys)
    assert code == 0 and "k = 2," in out
    assert err.splitlines() == [
        f"dipolarnav: warning: {RANDOM}: field.k = 2 is not certified for the goals of vehicles "
        f"1, 2, 8, 11 (the search found spurious minima of their static fields, a numerical "
        f'search, not a proof); field.k = "auto" would fly k = 8 for them']
    code, out, err = run("validate", RANDOM, "--set", "field.k=2", "--set",
                         'coordination="none"', capsys=capsys)
    assert err.endswith('field.k = "auto" would fly k = 2.5 to 3 for them\n')
    for k in ("3", '"auto"'):
        code, out, err = run("validate", RANDOM, "--set", f"field.k={k}", capsys=capsys)
        assert code == 0 and err == ""


def test_validate_with_settings_on_a_generator_file(capsys):
    code, out, _ = run("validate", ANTIPODAL, "--set", "fleet.n=64", "--set",
                       "sensing_radius=10", capsys=capsys)
    assert code == 0 and "64 vehicles" in out and "sensing radius 10" in out


@pytest.mark.parametrize(("settings", "line"), [
    (["vehicles[1].start.position=[-4, -9.5, 0]"],
     "--set vehicles[1].start.position: overlaps vehicles[0] at the start"),
    (["vehicles[1].goal.position=[5, -9, 0]"],
     "--set vehicles[1].goal.position: 1 from the goal of vehicles[0]"),
    (["vehicles[0].goal.position=[100, 0, 0]"],
     "--set vehicles[0].goal.position: [100.0, 0.0, 0.0] is outside the workspace"),
    (["sensing_radius=2"], "--set sensing_radius: 2 is not larger than the sum of the radii"),
    (["vehicles[4].radius=2"], "--set vehicles[4].radius: no vehicle 4 (the file lists 2)"),
    (["fleet.n=64"], "fleet: give the vehicles as [[vehicles]] tables or by a [fleet] "
                     "generator, not both"),
])
def test_validate_names_the_key_exit_2(arrive, settings, line, capsys):
    args = [a for s in settings for a in ("--set", s)]
    code, out, err = run("validate", arrive, *args, capsys=capsys)
    assert code == 2 and out == ""
    lines = err.splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith(f"dipolarnav: error: {arrive}: {line}"), lines[0]


def test_validate_a_fleet_with_an_obstacle_at_a_goal(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(ARRIVE.replace("radius = 60.0", "radius = 60.0\n\n[[world.obstacles]]\n"
                                   "center = [5.0, 10.0, 2.0]\nradius = 2.0"))
    code, _, err = run("validate", path, capsys=capsys)
    assert code == 2
    assert err.splitlines() == [
        f"dipolarnav: error: {path}: vehicles[1].goal.position: [5.0, 10.0, 0.0] is inside "
        f"world.obstacles[0] for a vehicle of radius 1 (clearance -1); it must be in free space"]


# -- run --------------------------------------------------------------------------------
def test_run_a_fleet_that_arrives_exit_0(arrive, tmp_path, capsys):
    out = tmp_path / "out"
    code, text, err = run("run", arrive, "--out", out, *REF, capsys=capsys)
    assert code == 0, err
    head, *rest = text.splitlines()
    assert head.startswith("pair (2 vehicles, dipolar field, coordination decentralized, "
                           "sensing radius 10): all_reached - all 2 vehicles reached")
    assert rest[0].split() == ["vehicle", "status", "time_to_goal", "path_length",
                               "final_error", "min_clearance", "min_separation", "contact"]
    assert rest[1].split()[:2] == ["0", "reached"] and rest[2].split()[:2] == ["1", "reached"]
    assert rest[-1] == (f"  wrote trajectory.csv, trajectory.parquet, summary.json, "
                        f"scenario.toml, paths.png, separation.png to {out}")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "all_reached" and summary["all_reached"] is True
    assert [v["status"] for v in summary["vehicles"]] == ["reached", "reached"]
    assert summary["engine"] == "reference" and summary["n"] == 2
    with (out / "trajectory.csv").open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["t", "vehicle", "active", "x", "y", "z", "bank", "elevation", "azimuth",
                       "u", "w1", "w2", "w3", "potential"]
    assert len(rows) - 1 == 2 * (summary["steps"] + 1)
    pq = pytest.importorskip("pyarrow.parquet")
    table = pq.read_table(out / "trajectory.parquet")
    assert table.column_names == rows[0] and table.num_rows == len(rows) - 1
    assert dn.load_scenario(out / "scenario.toml") == dn.load_scenario(arrive)
    for name in ("paths.png", "separation.png"):
        assert (out / name).stat().st_size > 0


def test_run_a_collision_exit_1_says_so(tmp_path, capsys):
    path = tmp_path / "head_on.toml"
    path.write_text(HEAD_ON)
    code, text, err = run("run", path, "--out", tmp_path / "o", "--no-figures", *REF,
                          capsys=capsys)
    assert code == 1 and err == ""
    assert text.splitlines()[0].startswith("head-on (2 vehicles, dipolar field, coordination "
                                           "none, sensing radius 10): collision - 1 "
                                           "collision(s) between vehicles")
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["n_collisions"] == 1 and summary["collisions"][0][:2] == [0, 1]
    assert [v["contact"] for v in summary["vehicles"]] == ["vehicle 1", "vehicle 0"]


def test_run_a_timeout_exit_1(arrive, tmp_path, capsys):
    code, text, _ = run("run", arrive, "--out", tmp_path / "o", "--duration", "0.05",
                        "--no-figures", "--quiet", *REF, capsys=capsys)
    assert code == 1 and text == ""
    assert json.loads((tmp_path / "o" / "summary.json").read_text())["outcome"] == "timeout"


THREE = """
name = "three"
sensing_radius = 10.0
[world]
radius = 60.0
[[world.obstacles]]
center = [0.0, 5.0, 0.0]
radius = 6.0
[simulation]
duration = 60.0
[[vehicles]]
start.position = [-25.0, 0.0, 0.0]
goal.position = [25.0, 0.0, 0.0]
[[vehicles]]
start.position = [25.0, -10.0, 0.0]
start.attitude_deg = [0.0, 0.0, 180.0]
goal.position = [-25.0, -10.0, 0.0]
goal.attitude_deg = [0.0, 0.0, 180.0]
[[vehicles]]
radius = 1.5
start.position = [0.0, -30.0, 0.0]
start.attitude_deg = [0.0, 0.0, 90.0]
goal.position = [0.0, 30.0, 0.0]
goal.attitude_deg = [0.0, 0.0, 90.0]
"""


@pytest.mark.parametrize("quiet", [False, True])
def test_a_fleet_that_arrives_but_fails_its_step_check_says_why_exit_1(tmp_path, capsys, quiet):
    """Every vehicle arrives with steps too coarse for the room they start from: the table
    shows the failed check and one line on stderr says the outcome is not trusted (it said
    nothing, and ``--quiet`` gave only 'all_reached', with exit code 1)."""
    path = tmp_path / "three.toml"
    path.write_text(THREE)
    code, text, err = run("run", path, "--out", tmp_path / "o", "--no-figures",
                          "--time-step", "0.2", "--no-refine-steps",
                          *(["--quiet"] if quiet else []), capsys=capsys)
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["outcome"] == "all_reached" and summary["step_check"].startswith("FAILED")
    assert code == 1
    assert err.count("\n") == 1 and err.startswith("dipolarnav: warning: step check FAILED: ")
    assert err.rstrip().endswith("its outcome all_reached is not trusted (exit code 1)")
    if quiet:
        assert text == ""
    else:
        assert any(line.startswith("  step_check ") and "FAILED" in line
                   for line in text.splitlines())


def test_run_with_settings_and_options(tmp_path, capsys):
    out = tmp_path / "o"
    code, text, err = run("run", ANTIPODAL, "--out", out, "--set", "fleet.n=3", "--set",
                          "sensing_radius=10", "--set", "coordination=none", "--field",
                          "classic", "--time-step", "0.02", "--duration", "0.1",
                          "--record-every", "2", "--format", "svg", *REF, capsys=capsys)
    assert code == 1, err
    ran = dn.load_scenario(out / "scenario.toml")
    assert (ran.n, ran.sensing_radius, ran.coordination, ran.field_kind, ran.time_step,
            ran.duration) == (3, 10.0, "none", "classic", 0.02, 0.1)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["field"] == "classic" and summary["steps"] == 5
    assert (out / "paths.svg").is_file() and not (out / "paths.png").exists()
    with (out / "trajectory.csv").open() as f:
        assert sum(1 for _ in f) - 1 == 3 * 4  # samples 0, 2, 4 and the last, 5


def test_a_new_run_replaces_the_previous_one_of_the_same_fleet(arrive, tmp_path, capsys):
    out = tmp_path / "o"
    assert run("run", arrive, "--out", out, "--format", "svg", *REF, capsys=capsys)[0] == 0
    assert run("run", arrive, "--out", out, "--no-figures", *REF, capsys=capsys)[0] == 0
    assert not (out / "paths.svg").exists()  # nothing of the previous run is left
    code, _, err = run("run", ANTIPODAL, "--out", out, "--duration", "0.02", *REF,
                       capsys=capsys)
    assert code == 2 and "holds the results of another run (scenario 'pair')" in err


@pytest.mark.parametrize(("args", "line"), [
    (["--no-locate-switches"], "--no-locate-switches: only for one vehicle"),
    (["--set", "fleet.bogus=1"], "--set fleet.bogus: unknown key path of a fleet file"),
    (["--set", "vehicles[0].k_z=-1"], "--set vehicles[0].k_z: must be positive, got -1"),
    (["--duration", "1e12"], "duration: 1e+12 s in steps of 0.01 s"),
])
def test_run_bad_input_exit_2_one_line(arrive, tmp_path, args, line, capsys):
    code, out, err = run("run", arrive, "--out", tmp_path / "o", *REF, *args, capsys=capsys)
    assert code == 2 and out == ""
    lines = err.splitlines()
    assert len(lines) == 1 and line in lines[0], lines


# One vehicle 20 from its goal at k_u = 20, uncapped: its first RK4 step of 0.01 s would
# carry it 8 beyond the boundary at R = 30; a second one parked 25 away.
JUMP = """
name = "jump"
sensing_radius = 10.0

[world]
radius = 30.0

[field]
k = 4.0

[controller]
k_u = 20.0
k_l = 0.0
max_speed = inf
approach_rate = inf

[simulation]
duration = 0.05
stop_at_goal = false

[[vehicles]]
start.position = [0.0, 0.0, 0.0]
goal.position = [20.0, 0.0, 0.0]

[[vehicles]]
start.position = [0.0, 25.0, 0.0]
goal.position = [0.0, 25.0, 0.0]
"""


def test_no_refine_steps_reaches_the_fleet_kernel(tmp_path, capsys):
    """``--no-refine-steps`` is ``simulate_fleet(refine_steps=False)``: the guarded steps
    (the default) halve the first step and the vehicle arrives; plain steps jump out of the
    workspace, as the reference engine (which never refines) does with or without it."""
    path = tmp_path / "jump.toml"
    path.write_text(JUMP)

    def summary(*args):
        out = tmp_path / "o"
        code, _, err = run("run", path, "--out", out, "--no-figures", "--quiet", *args,
                           capsys=capsys)
        data = json.loads((out / "summary.json").read_text())
        return code, data["refined_steps"], [v["status"] for v in data["vehicles"]], err

    code, refined, status, err = summary()
    assert (code, status, err) == (0, ["reached", "reached"], "") and refined > 0
    for args in (["--no-refine-steps"], ["--no-refine-steps", *REF], REF):
        code, refined, status, err = summary(*args)
        assert (code, refined, status) == (1, 0, ["left_workspace", "reached"]), args
        # The jump out of the workspace fails the step check: one warning line says so.
        assert err.startswith("dipolarnav: warning: step check FAILED: a vehicle touched "
                              "something inside a step"), err
        assert err.rstrip().endswith("its outcome collision is not trusted (exit code 1)")


def test_engine_is_for_fleets_and_field_check_are_for_one_vehicle(arrive, tmp_path, capsys):
    # One vehicle on the reference engine is flown as a fleet of one, and written so.
    code, _, err = run("run", "paper", "--engine", "reference", "--duration", "0.1",
                       "--no-figures", "--quiet", "--out", tmp_path / "p", capsys=capsys)
    assert code == 1 and err.startswith("dipolarnav: timeout: "), err
    assert dn.load_run(tmp_path / "p").is_fleet
    code, _, err = run("run", "paper", "--engine", "reference", "--no-locate-switches",
                       "--out", tmp_path / "q", capsys=capsys)
    assert code == 2 and "--no-locate-switches: only for one vehicle on the per-run kernel" in err
    for command in ("field", "check"):
        code, _, err = run(command, arrive, capsys=capsys)
        assert code == 2
        assert err.splitlines() == [
            f"dipolarnav: error: {arrive}: a fleet file (2 vehicles); 'dipolarnav {command}' "
            f"takes one vehicle's scenario (a fleet runs with 'dipolarnav run', checks with "
            f"'dipolarnav validate')"]


def test_run_takes_the_librarys_engine_names(arrive, tmp_path, monkeypatch, capsys):
    """``run --engine`` takes ``dn.simulate``'s names (``auto``, ``kernel``, ``fleet``,
    ``reference``) and ``compiled``, ``auto``'s old name; ``block`` (a batch's) and a
    fleet on ``kernel`` are one line and exit code 2, before anything is flown or written.
    Fails with the old choices (compiled, fleet, reference)."""
    import dipolarnav.cli as cli

    simulated = []
    simulate = cli.simulate

    def spy(scenario, **options):
        simulated.append((scenario.n, options["engine"]))
        return simulate(scenario, **options)

    monkeypatch.setattr(cli, "simulate", spy)
    short = ("--duration", "0.1", "--no-figures", "--quiet")
    for engine, fleet in (("auto", False), ("kernel", False), ("fleet", True),
                          ("reference", True), ("compiled", False)):
        code, _, err = run("run", "paper", "--engine", engine, "--out", tmp_path / engine,
                           *short, capsys=capsys)
        assert code == 1 and err.startswith("dipolarnav: timeout: "), (engine, err)
        assert dn.load_run(tmp_path / engine).is_fleet is fleet, engine
    for engine in ("auto", "compiled", "fleet"):
        code, _, err = run("run", arrive, "--engine", engine, "--out", tmp_path / f"pair-{engine}",
                           *short, capsys=capsys)
        assert code == 1 and dn.load_run(tmp_path / f"pair-{engine}").n == 2, err
    # dn.simulate is given the library's name (compiled is auto)
    assert simulated == [(1, "auto"), (1, "kernel"), (1, "fleet"), (1, "reference"),
                         (1, "auto"), (2, "auto"), (2, "auto"), (2, "fleet")]
    simulated.clear()
    for args, expected in (
            (("paper", "--engine", "block"),
             "dipolarnav run: error: argument --engine: 'block' flies a batch of independent "
             "runs (dn.simulate with starts, or 'dipolarnav sweep'); 'run' flies one run: "
             "auto, kernel, fleet or reference"),
            (("paper", "--engine", "numba"),
             "dipolarnav run: error: argument --engine: invalid choice: 'numba' (choose from "
             "auto, kernel, fleet, reference; compiled is auto's old name)"),
            ((arrive, "--engine", "kernel"),
             "dipolarnav: error: --engine kernel: flies one vehicle; this fleet has 2 (use "
             "--engine fleet, or auto)")):
        try:
            code, _, err = run("run", *args, "--out", tmp_path / "refused", *short,
                               capsys=capsys)
        except SystemExit as stop:  # the parser's: one line, exit code 2
            code, err = stop.code, capsys.readouterr().err
        assert code == 2 and err.splitlines() == [expected], err
    assert simulated == [] and not (tmp_path / "refused").exists()
    help_text = subprocess.run([sys.executable, "-m", "dipolarnav", "run", "--help"],
                               capture_output=True, text=True, timeout=120).stdout
    assert "--engine {auto,kernel,fleet,reference}" in help_text
    assert "compiled: auto's old name" in " ".join(help_text.split())


def test_quiet_keeps_the_warning_that_k_is_not_certified(tmp_path, capsys):
    """``run --quiet`` prints nothing but errors and what says the result may be wrong: a
    given ``k`` not certified for the world is one line on stderr (the run may be held by
    the spurious minimum), then the ending's one line; stdout is empty. With ``k`` certified
    ("auto"), only the ending's line."""
    example = ROOT / "examples" / "spurious_minimum.toml"
    code, out, err = run("run", example, "--duration", "1", "--no-figures", "--quiet",
                         "--out", tmp_path / "given", capsys=capsys)
    lines = err.splitlines()
    assert code == 1 and out == "" and len(lines) == 2, err
    assert lines[0].startswith("dipolarnav: warning: spurious_minimum: field.k = 1.5 is not "
                               "certified for this world")
    assert lines[1].startswith("dipolarnav: timeout: ")
    code, out, err = run("run", example, "--set", "field.k=auto", "--duration", "1",
                         "--no-figures", "--quiet", "--out", tmp_path / "auto", capsys=capsys)
    assert code == 1 and out == "" and len(err.splitlines()) == 1, err
    assert "not certified" not in err


def test_html_and_animation(arrive, tmp_path, capsys):
    out = tmp_path / "o"
    gif = tmp_path / "fleet.gif"
    code, text, err = run("run", arrive, "--out", out, "--no-figures", "--html", "--animate",
                          gif, "--fps", "4", "--animation-length", "1", *REF, capsys=capsys)
    assert code == 0, err
    assert (out / "viewer.html").stat().st_size > 0 and gif.stat().st_size > 0
    assert "viewer.html" in text and f"wrote the animation {gif}" in text


def test_the_command_exits_with_the_codes(arrive, tmp_path):
    """End to end in a subprocess: exit 0, and 2 with one line for a bad file."""
    proc = subprocess.run([sys.executable, "-m", "dipolarnav", "run", str(arrive), "--out",
                           str(tmp_path / "o"), "--no-figures", *REF], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text(ARRIVE.replace("sensing_radius = 10.0", "sensing_radius = 1.0"))
    proc = subprocess.run([sys.executable, "-m", "dipolarnav", "run", str(bad), *REF],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.splitlines() == [
        f"dipolarnav: error: {bad}: sensing_radius: 1 is not larger than the sum of the radii "
        f"of vehicles[0] and vehicles[1] (2); a vehicle must sense another before they touch"]


def test_a_sweep_takes_a_fleet_base(tmp_path):
    """A fleet file as a sweep's base: its key paths (tests/test_fleet_sweep.py runs them)."""
    (tmp_path / "pair.toml").write_text(ARRIVE)
    sweep = tmp_path / "sweep.toml"
    sweep.write_text('name = "s"\nscenario = "pair.toml"\n\n[grid]\n"field.k" = [2, 4]\n'
                     '"vehicles[1].radius" = [1.0, 1.5]\n')
    design = dn.SweepDesign.from_file(sweep)
    assert design.is_fleet and design.n_runs == 4
    fleet = design.scenario_for(3)
    assert (fleet.k, fleet.vehicles[1].radius, fleet.n) == (4.0, 1.5, 2)


def test_math_of_the_pair_is_what_the_summary_says(arrive, tmp_path, capsys):
    """The summary's numbers are the trajectory's (time to goal within the run)."""
    run("run", arrive, "--out", tmp_path / "o", "--no-figures", *REF, capsys=capsys)
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    times = [v["time_to_goal"] for v in summary["vehicles"]]
    assert summary["makespan"] == max(times)
    assert math.isclose(summary["sum_of_arrival_times"], sum(times))


def test_one_vehicle_and_a_fleet_of_one_take_the_same_path(arrive, tmp_path, monkeypatch,
                                                          capsys):
    """``run`` and ``view`` are one code path for one vehicle and fleets: both kinds are
    simulated by ``dn.simulate`` (which picks the engine by kind; ``--engine`` names one of
    its engines) and their viewer page is ``viewer.write_html``'s."""
    import dipolarnav.cli as cli
    import dipolarnav.viewer as viewer

    simulated, pages = [], []
    simulate, write_html = cli.simulate, viewer.write_html

    def spy_simulate(scenario, **options):
        simulated.append((type(scenario).__name__, options["engine"]))
        return simulate(scenario, **options)

    def spy_write_html(traj, path, **options):
        pages.append((type(traj).__name__, traj.is_fleet))
        return write_html(traj, path, **options)

    monkeypatch.setattr(cli, "simulate", spy_simulate)
    monkeypatch.setattr(viewer, "write_html", spy_write_html)
    one = tmp_path / "one.toml"
    one.write_text(ARRIVE.rsplit("[[vehicles]]", 1)[0])  # the pair's first vehicle alone
    short = ("--duration", "0.2", "--no-figures", "--html")
    for name, spec, engine in (("paper", "paper", ()), ("one", one, ()),
                               ("one-ref", one, REF), ("pair", arrive, REF)):
        code, text, err = run("run", spec, "--out", tmp_path / name, *short, *engine,
                              capsys=capsys)
        assert code == 1 and "viewer.html" in text, err
        assert run("view", tmp_path / name, capsys=capsys)[0] == 0
    # A fleet file of one vehicle is a scenario of one: the per-run kernel flies it unless
    # an engine of the fleet's is named.
    assert simulated == [("Scenario", "auto"), ("Scenario", "auto"),
                         ("Scenario", "reference"), ("Scenario", "reference")]
    # One result type; the fleet engines' runs (of one vehicle too) are fleets' runs.
    assert pages == [("Trajectory", False)] * 4 + [("Trajectory", True)] * 4
    # the fleet of one's run, read back, draws the page the run wrote
    assert (tmp_path / "one" / "viewer.html").read_text() == viewer.viewer_html(
        dn.load_run(tmp_path / "one"))


def test_run_on_the_default_compiled_engine(arrive, tmp_path, capsys):
    """Without --engine a fleet runs on the compiled kernel, with the reference's outcome."""
    out = {}
    for engine in ("compiled", "reference"):
        args = () if engine == "compiled" else REF
        code, _, err = run("run", arrive, "--out", tmp_path / engine, "--no-figures", *args,
                           capsys=capsys)
        assert code == 0, err
        out[engine] = json.loads((tmp_path / engine / "summary.json").read_text())
    assert out["compiled"]["engine"] == "compiled"
    for key in ("outcome", "reached", "steps"):
        assert out["compiled"][key] == out["reference"][key], key
