"""Bad input through the library API: one rule per parameter, shared by the classes and the
scenario reader; non-finite states; the wrong type of object; the documented limits, checked
before anything is allocated (and through the CLI with the same lines)."""

from __future__ import annotations

import functools
import math
import re

import numpy as np
import pytest

import dipolarnav as dn
from dipolarnav import DipolarController, DipolarField, DipolarNavError, Pose, ScenarioError, Sphere, World
from dipolarnav.cli import main
from dipolarnav.model._limits import (
    BYTES_PER_SAMPLE,
    K_MAX,
    K_MIN,
    MAX_LENGTH,
    MAX_RECORDED_SAMPLES,
    MAX_STEPS,
)
from dipolarnav.scenarios._file import parse_scenario, scenario_to_data

PAPER = dn.scenarios.paper()


def field(**changes):
    options = dict(vehicle_radius=1.0, k=4.0, eps=0.1) | changes
    return DipolarField(PAPER.world, PAPER.goal, **options)


# -- 1. non-finite states -------------------------------------------------------------------
@pytest.mark.parametrize("entry", range(6))
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_command_refuses_a_non_finite_state_entry_naming_it(entry, bad):
    ctrl = PAPER.controller()
    state = [10.0, 10.0, 10.0, 0.1, 0.2, 0.3]
    state[entry] = bad
    with pytest.raises(DipolarNavError, match=rf"^state\[{entry}\] \(.*\): must be finite"):
        ctrl.command(state)
    with pytest.raises(DipolarNavError, match=rf"^state\[{entry}\]"):
        ctrl.desired_attitude(state)


def test_command_names_the_row_of_a_batch():
    ctrl = PAPER.controller()
    states = np.tile([10.0, 10.0, 10.0, 0.0, 0.0, 0.0], (5, 1))
    states[3, 4] = math.nan
    with pytest.raises(DipolarNavError, match=r"^state\[3, 4\] \(row 3: phi2, elevation\): "
                                              r"must be finite, got nan"):
        ctrl.command(states)


# -- 2. one set of rules ----------------------------------------------------------------------
@pytest.mark.parametrize("value, text", [
    ("4", "must be a number, got the string '4'"),
    (True, "must be a number, got the boolean true"),
    (1e-320, re.escape(f"must be between {K_MIN:g} and {K_MAX:g}")),
    (1e-300, re.escape(f"must be between {K_MIN:g} and {K_MAX:g}")),
    (1e7, re.escape(f"must be between {K_MIN:g} and {K_MAX:g}")),
    (-1.0, "must be positive"),
    (math.nan, "must be finite"),
])
def test_k_has_one_rule_in_the_field_the_scenario_and_the_file(value, text):
    with pytest.raises(DipolarNavError, match=f"^k: {text}"):
        field(k=value)
    if isinstance(value, str):  # a scenario's k may also be "auto" (docs/critical-points.md)
        text = text.replace("a number", 'a positive number or "auto"')
    with pytest.raises(ScenarioError, match=f"(^|\n)k: {text}"):
        PAPER.replace(k=value)
    data = scenario_to_data(PAPER)
    data["field"]["k"] = value
    if isinstance(value, float):  # the file reader sees only numbers of TOML's own types
        with pytest.raises(ScenarioError, match=f"s.toml: field.k: {text}"):
            parse_scenario(data, source="s.toml")


@pytest.mark.parametrize("value, text", [
    ("4", "must be a number, got the string '4'"),
    (True, "must be a number, got the boolean true"),
    (-1.0, "must be non-negative"),
    (1e200, ".* is beyond the largest length"),
])
def test_vehicle_radius_has_one_rule(value, text):
    with pytest.raises(DipolarNavError, match=f"^vehicle_radius: {text}"):
        field(vehicle_radius=value)
    with pytest.raises(ScenarioError, match=f"(^|\n)vehicle_radius: {text}"):
        PAPER.replace(vehicle_radius=value)


@pytest.mark.parametrize("make, name", [
    (lambda r: Sphere((0, 0, 0), r), "obstacle radius"),
    (lambda r: World(r), "workspace radius"),
])
@pytest.mark.parametrize("value, text", [
    ("4", "must be a number, got the string '4'"),
    (True, "must be a number, got the boolean true"),
    (np.bool_(True), "must be a number, got the boolean true"),
    (10**400, "must be finite .*an integer of 401 digits"),
    (1e308, ".* is beyond the largest length the field represents"),
    (1e-200, ".* is below the smallest radius"),
    (0.0, "must be positive"),
])
def test_radii_are_numbers_within_the_representable_lengths(make, name, value, text):
    with pytest.raises(DipolarNavError, match=f"^{name}: {text}"):
        make(value)


@pytest.mark.parametrize("center, text", [
    (("1", 0, 0), r"obstacle center\[0\]: must be a number, got the string '1'"),
    ((True, 0, 0), r"obstacle center\[0\]: must be a number, got the boolean true"),
    ((0, 10**400, 0), r"obstacle center\[1\]: must be finite .*401 digits"),
    ((0, 0, 1e200), r"obstacle center\[2\]: 1e\+200 is beyond the largest length"),
])
def test_centres_are_numbers_within_the_representable_lengths(center, text):
    with pytest.raises(DipolarNavError, match=text):
        Sphere(center, 1.0)


def test_k_phi_takes_one_or_three_positive_numbers():
    f = field()
    with pytest.raises(DipolarNavError, match=r"^k_phi: must be 1 or 3 positive numbers, got 2$"):
        DipolarController(f, k_u=1.0, k_z=1.0, k_phi=[1, 2])
    with pytest.raises(DipolarNavError, match=r"^k_phi\[1\]: must be a number, got the string"):
        DipolarController(f, k_u=1.0, k_z=1.0, k_phi=[1, "2", 3])
    with pytest.raises(DipolarNavError, match=r"^k_phi: must be 1 or 3 positive numbers, got "
                                              r"the string"):
        DipolarController(f, k_u=1.0, k_z=1.0, k_phi="888")
    with pytest.raises(DipolarNavError, match=r"^k_u: must be a number, got the boolean true"):
        DipolarController(f, k_u=True, k_z=1.0, k_phi=1.0)
    assert DipolarController(f, k_u=1, k_z=1, k_phi=[2]).k_phi.tolist() == [2.0, 2.0, 2.0]
    with pytest.raises(ScenarioError, match=r"^k_phi: must be 1 or 3 positive numbers, got 2$"):
        PAPER.replace(k_phi=(1.0, 2.0))


# -- 3. the wrong kind of object --------------------------------------------------------------
@pytest.mark.parametrize("call, text", [
    (lambda: dn.simulate(None), r"simulate\(\) takes a Scenario, got NoneType; for the "
                                r"built-in one use dn.scenarios.paper\(\)"),
    (lambda: dn.simulate("paper"), r"simulate\(\) takes a Scenario, got str"),
    (lambda: dn.simulate_batch(None), r"simulate_batch\(\) takes a Scenario, got NoneType"),
    (lambda: dn.simulate_batch("paper"), r"simulate_batch\(\) takes a Scenario, got str"),
    (lambda: dn.worlds.random_start(0, None), r"random_start\(\) takes a World, got NoneType"),
    (lambda: dn.worlds.random_start(0, PAPER.world, goal=(0, 0, 0)),
     "goal must be a Pose, got tuple"),
    (lambda: dn.worlds.random_scenario(0, "paper"),
     r"random_scenario\(\) takes a Scenario as base, got str"),
])
def test_the_wrong_object_is_a_type_error_saying_what_was_expected(call, text):
    with pytest.raises(TypeError, match=text):
        call()


# -- 4. documented limits, before anything is allocated ---------------------------------------
def test_record_every_beyond_the_run_records_start_and_end():
    traj = dn.simulate(PAPER, duration=2.0, record_every=10**30)
    assert len(traj.t) == 2 and traj.t[-1] == pytest.approx(2.0)
    batch = dn.simulate_batch([PAPER.replace(duration=2.0)], record_every=10**30)
    assert len(batch[0].t) == 2


@pytest.mark.parametrize("window", [1e20, 1e300])
def test_a_stall_window_longer_than_the_run_never_closes(window):
    short = PAPER.replace(duration=2.0)
    off = dn.simulate(short.replace(stall_window=0.0))
    huge = dn.simulate(short.replace(stall_window=window))
    assert huge.status == off.status and np.array_equal(huge.states, off.states)


@pytest.mark.parametrize("changes", [dict(duration=1e308), dict(duration=1e20),
                                     dict(duration=1e12), dict(time_step=1e-300)])
def test_too_many_steps_are_refused_by_the_scenario(changes):
    with pytest.raises(ScenarioError, match=r"^duration: .* steps; a run takes at most "
                                            + re.escape(f"{MAX_STEPS:.3g}")):
        PAPER.replace(**changes)


def test_a_recording_that_does_not_fit_says_how_much_it_would_take(monkeypatch):
    allocated = []
    monkeypatch.setattr(dn.engines._simulate, "_Loop",
                        lambda *a, **k: allocated.append(1) or pytest.fail("allocated"))
    long = PAPER.replace(duration=1e8)  # 1e10 steps
    with pytest.raises(ScenarioError) as info:
        dn.simulate(long)
    gb = (1e10 + 2) * BYTES_PER_SAMPLE / 1e9
    assert f"({gb:.3g} GB)" in str(info.value)
    assert "use record_every 101 or more (--record-every in the CLI)" in str(info.value)
    assert str(info.value).startswith("record_every: recording every step of 1e+10 steps")
    with pytest.raises(ScenarioError, match="^record_every: "):
        dn.simulate(PAPER, duration=1e8)
    with pytest.raises(ScenarioError, match=r"of 2 runs takes .* GB"):
        dn.simulate_batch([long, long], record_every=1)
    assert not allocated
    # What fits runs (here only the check: the limit is on samples, not steps).
    dn.model._limits.check_recording(long.n_steps, 10**3)
    assert MAX_RECORDED_SAMPLES * BYTES_PER_SAMPLE < 2e10  # the documented ~12 GB


@pytest.mark.parametrize("key, value, text", [
    ("simulation.duration", 1e308, r"simulation.duration: 1e\+308 s"),
    ("simulation.duration", 1e20, "a run takes at most"),
    ("simulation.time_step", 1e-300, "simulation.duration: 250 s in steps of 1e-300 s"),
    ("world.radius", 1e308, r"world.radius: 1e\+308 is beyond the largest length"),
    ("world.radius", 10**400, "world.radius: must be finite .*401 digits"),
    ("world.obstacles[0].radius", 10**400, r"world.obstacles\[0\].radius: must be finite"),
    ("start.position", [10**400, 0, 0], r"start.position: must be finite"),
    ("start.position", [1e200, 0, 0], r"start.position\[0\]: 1e\+200 is beyond"),
    ("goal.position", [0, 0, -1e151], r"goal.position\[2\]: -1e\+151 is beyond"),
    ("field.k", 1e-300, "field.k: must be between"),
])
def test_limits_in_a_scenario_file_are_one_line_exit_2(tmp_path, capsys, key, value, text):
    from test_validation import PAPER as PAPER_DATA
    from test_validation import edit, to_toml

    path = tmp_path / "s.toml"
    path.write_text(to_toml(edit({key: value}, base=PAPER_DATA)))
    for command in (["validate", str(path)], ["run", str(path), "--out", str(tmp_path / "o"),
                                              "--no-figures"]):
        capsys.readouterr()
        assert main(command) == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err
        lines = err.strip().splitlines()
        assert len(lines) == 1, lines
        assert re.search(text, lines[0]), lines[0]


def test_the_cli_refuses_a_recording_that_does_not_fit(tmp_path, capsys):
    assert main(["run", "paper", "--duration", "1e8", "--out", str(tmp_path), "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dipolarnav: error: record_every: recording "
                                               "every step of 1e+10 steps") and "GB" in err[0]


def test_lengths_at_the_limit_are_still_accepted():
    world = World(MAX_LENGTH, [Sphere((MAX_LENGTH / 2, 0, 0), MAX_LENGTH / 10)])
    assert world.validate(1.0) == []


# -- 5. deeply nested TOML ----------------------------------------------------------------------
DEEP = {
    "arrays": "[field]\nk = " + "[" * 5000 + "]" * 5000 + "\n",
    "tables": "[world]\nradius = 150.0\nx = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n",
    "arrays below the reader's limit": "[world]\nradius = 150.0\nx = " + "[" * 200 + "]" * 200
                                       + "\n",
    "dotted tables": "[" + ".".join(["a"] * 400) + "]\n",
    "sweep": "name = 'deep'\nreplicates = 2\n[grid]\n\"field.k\" = " + "[" * 4000 + "]" * 4000,
}


@pytest.mark.parametrize("name", list(DEEP))
@pytest.mark.parametrize("command", ["validate", "run", "sweep"])
def test_deeply_nested_toml_is_one_line_exit_2(tmp_path, capsys, name, command):
    path = tmp_path / "deep.toml"
    path.write_text(DEEP[name])
    args = {"validate": ["validate", str(path)],
            "run": ["run", str(path), "--out", str(tmp_path / "o"), "--no-figures"],
            "sweep": ["sweep", str(path), "--out", str(tmp_path / "s"), "--quiet"]}[command]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nested" in err[0] and str(path) in err[0], err


def test_a_deeply_nested_set_value_is_one_line(capsys):
    assert main(["validate", "paper", "--set", "field.k=" + "[" * 3000 + "]" * 3000]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--set field.k" in err[0] and "nested" in err[0], err


# -- 7. field figures that would be empty ---------------------------------------------------------
@pytest.mark.parametrize("args, text", [
    (["--resolution", "2"], "--resolution 2: must be an integer of at least 3"),
    (["--extent", "500", "600", "500", "600"], "--extent 500 600 500 600: [500, 600] x [500, 600]"
                                              " (x, y) has no point in free space on the plane z=0"),
    (["--plane", "z=100", "--extent", "-200", "-120", "-10", "10"], "has no point in free space"),
])
def test_field_refuses_an_empty_picture(tmp_path, capsys, args, text):
    out = tmp_path / "f.png"
    assert main(["field", "paper", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and text in err[0], err
    assert not out.exists()


def test_field_slice_refuses_an_extent_without_free_space():
    from dipolarnav.figures._field_figure import field_slice

    with pytest.raises(DipolarNavError, match="^extent: .* has no point in free space"):
        field_slice(PAPER, "z=23", resolution=5, extent=(-33.5, -32.5, 90.5, 91.5))  # obstacle 0
    assert field_slice(PAPER, "z=0", resolution=5, extent=(140, 160, -5, 5)).free.any()


# -- 9. a field that is numerically flat at the start ---------------------------------------------
@pytest.mark.parametrize("k, what", [(0.01, "|grad V| = 0"), (1000.0, "|grad V| = 0"),
                                     (20.0, "V = 1.0 to the last bit")])
def test_a_flat_field_at_the_start_is_named_with_the_representable_k(k, what):
    message = PAPER.replace(k=k).flat_field_warning()
    assert message.startswith(f"field.k = {k:g}: the field is numerically flat at "
                              f"[-9.0, 90.0, 30.0] (") and what in message
    assert message.endswith("k from 0.056 to 7.9 is representable there")


def test_the_representable_range_is_not_flat_and_its_outside_is():
    from dipolarnav.model._field import flat_field_problem, representable_k

    f = PAPER.field()
    lo, hi = representable_k(f, PAPER.start.position)
    assert lo < PAPER.k < hi
    for k in (lo, hi):
        assert PAPER.replace(k=k).flat_field_warning() is None
    for k in (lo / 1.2, hi * 1.2):
        assert PAPER.replace(k=k).flat_field_warning() is not None
    assert flat_field_problem(f, PAPER.goal.position) is None  # V = 0 at the goal is right
    assert PAPER.flat_field_warning() is None


def test_simulate_warns_at_the_start_of_a_flat_run():
    with pytest.warns(dn.FlatFieldWarning, match=r"field.k = 1000: the field is numerically "
                                                 r"flat") as caught:
        dn.simulate(PAPER.replace(k=1000.0, duration=0.5))
    assert caught[0].filename == __file__  # the caller's line, not the package's
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", dn.FlatFieldWarning)
        dn.simulate(PAPER.replace(duration=0.5))


def test_simulates_shortcut_never_skips_a_flat_field():
    """simulate skips the NumPy check where the compiled field at the start is clearly not
    flat; wherever it does, the check finds nothing. Random worlds, starts and k, and the
    edges of the paper's representable range."""
    from dipolarnav.engines._simulate import _clearly_not_flat, _Loop
    from dipolarnav.model._field import representable_k

    lo, hi = representable_k(PAPER.field(), PAPER.start.position)
    cases = [PAPER.replace(k=k) for k in (lo, lo / 1.01, hi, hi * 1.01, 0.01, 20.0, 1000.0)]
    rng = np.random.default_rng(5)
    for seed in range(40):
        sc = dn.worlds.random_scenario(seed)
        cases.append(sc.replace(k=float(10.0 ** rng.uniform(-1.5, 2.5))))
    skipped = 0
    for sc in cases:
        if _clearly_not_flat(_Loop(sc, None, True)):
            skipped += 1
            assert sc.flat_field_warning() is None, sc.k
    assert 0 < skipped < len(cases)  # both ways taken


def test_validate_and_run_print_the_warning_in_one_line(tmp_path, capsys):
    assert main(["validate", "paper", "--set", "field.k=1000"]) == 0
    captured = capsys.readouterr()
    assert "paper: valid" in captured.out and "recording every step takes 3.1 MB" in captured.out
    assert captured.err.strip().splitlines() == [
        f"dipolarnav: warning: paper: {PAPER.replace(k=1000.0).flat_field_warning()}"]
    main(["run", "paper", "--set", "field.k=0.01", "--duration", "1", "--out", str(tmp_path),
          "--no-figures", "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0] == f"dipolarnav: warning: {PAPER.replace(k=0.01).flat_field_warning()}"
    assert main(["validate", "paper"]) == 0 and capsys.readouterr().err == ""


@pytest.mark.parametrize("option, value", [("--duration", "1e20"), ("--duration", "1e308"),
                                           ("--time-step", "1e-300")])
def test_run_options_beyond_the_step_limit_are_one_line(tmp_path, capsys, option, value):
    assert main(["run", "paper", option, value, "--out", str(tmp_path), "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("dipolarnav: error: duration: ") \
        and "a run takes at most" in err[0], err


# -- every public entry: our error or nothing ---------------------------------------------------
BAD_VALUES = [None, "x", "4", True, [], [1, 2], {}, math.nan, math.inf, -1, 0, 10**400, 1e308,
              1e-320, [1, "a", 3], [True, 0, 0], object(), [[[1]]], ["1", "2", "3"], b"ab",
              np.array([1.0, np.nan, 0.0])]


def _entries():
    f = PAPER.field()
    c = PAPER.controller()
    w = PAPER.world
    short = PAPER.replace(duration=0.2)
    entries = {
        "DipolarField.value": f.value, "DipolarField.gradient": f.gradient,
        "DipolarField.hessian": f.hessian, "DipolarController.command": c.command,
        "Pose(position)": Pose, "Pose(attitude)": lambda b: Pose((0, 0, 0), b),
        "Pose.from_state": Pose.from_state, "Sphere(center)": lambda b: Sphere(b, 1),
        "Sphere(radius)": lambda b: Sphere((0, 0, 0), b), "World(radius)": World,
        "World(obstacles)": lambda b: World(100, b),
        "World.clearance(p)": lambda b: w.clearance(b, 1.0),
        "World.clearance(vehicle_radius)": lambda b: w.clearance((0, 0, 0), b),
        "World.check_free": lambda b: w.check_free(b, 1.0), "World.validate": w.validate,
        "World.distances(p)": lambda b: w.distances(b, 1.0),
        "World.distances(vehicle_radius)": lambda b: w.distances((0, 0, 0), b),
        "DipolarField(k)": lambda b: DipolarField(w, PAPER.goal, vehicle_radius=1, k=b, eps=.1),
        "DipolarField(eps)": lambda b: DipolarField(w, PAPER.goal, vehicle_radius=1, k=4, eps=b),
        "DipolarField(world)": lambda b: DipolarField(b, PAPER.goal, vehicle_radius=1, k=4, eps=1),
        "DipolarController(k_u)": lambda b: DipolarController(f, k_u=b, k_z=1, k_phi=1),
        "DipolarController(k_phi)": lambda b: DipolarController(f, k_u=1, k_z=1, k_phi=b),
        "simulate": dn.simulate, "simulate(duration)": lambda b: dn.simulate(short, duration=b),
        "simulate(record_every)": lambda b: dn.simulate(short, record_every=b),
        "simulate_batch(starts)": lambda b: dn.simulate_batch(short, starts=b),
        "random_world(seed)": dn.worlds.random_world,
        "random_world(workspace_radius)": lambda b: dn.worlds.random_world(0, workspace_radius=b),
        "random_world(obstacle_radius)": lambda b: dn.worlds.random_world(0, obstacle_radius=b),
        "random_start(world)": lambda b: dn.worlds.random_start(0, b),
        "random_start(clearance)": lambda b: dn.worlds.random_start(0, w, clearance=b),
        "random_scenario(base)": lambda b: dn.worlds.random_scenario(0, b),
        "load_scenario": dn.load_scenario, "scenario_to_toml": dn.scenario_to_toml,
    }
    for key in ("world", "start", "goal", "vehicle_radius", "field_kind", "k", "eps", "k_phi",
                "duration", "time_step", "heading_tolerance", "stall_window", "name"):
        entries[f"Scenario({key})"] = functools.partial(_replace, key)
    return entries


def _replace(key, value):
    return PAPER.replace(**{key: value})


@pytest.mark.parametrize("name", list(_entries()))
def test_bad_values_raise_our_errors_only(name):
    call = _entries()[name]
    for value in BAD_VALUES:
        try:
            call(value)
        except DipolarNavError:
            pass
        except TypeError as err:  # ours say what was expected
            assert re.search(r"must be|takes", str(err)), (name, value, err)
        except FileNotFoundError:
            pass


def test_a_long_duration_is_valid_but_its_recording_is_refused_by_run(tmp_path, capsys):
    from test_validation import PAPER as PAPER_DATA
    from test_validation import edit, to_toml

    path = tmp_path / "long.toml"
    path.write_text(to_toml(edit({"simulation.duration": 1e8}, base=PAPER_DATA)))
    assert main(["validate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "10000000000 steps of 0.01 s; recording every step takes 1.24 TB" in out
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--no-figures"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "GB" in err[0], err
    assert "record_every 101 or more (--record-every in the CLI)" in err[0]
    dn.model._limits.check_recording(10**10, 101)  # what it suggests fits


def test_a_huge_stall_window_in_a_file_runs(tmp_path, capsys):
    from test_validation import PAPER as PAPER_DATA
    from test_validation import edit, to_toml

    path = tmp_path / "stall.toml"
    path.write_text(to_toml(edit({"simulation.stall_window": 1e300,
                                  "simulation.duration": 1.0}, base=PAPER_DATA)))
    assert main(["run", str(path), "--out", str(tmp_path / "o"), "--no-figures", "--quiet"]) == 1
    assert "Traceback" not in capsys.readouterr().err
