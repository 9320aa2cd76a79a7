"""Strict validation of scenarios, one test per rule: the library raises ScenarioError with a
line naming the key path, and `dipolarnav validate` prints that line and exits 2 (no
traceback). Also `--set`, random mutations (Hypothesis), and the manual's table of keys."""

from __future__ import annotations

import copy
import json
import math
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import dipolarnav as dn
from dipolarnav import Scenario, ScenarioError, load_scenario
from dipolarnav.cli import main
from dipolarnav.scenarios._file import parse_scenario
from dipolarnav.scenarios._format import _REQUIRED, FORMAT, OBSTACLE_FORMAT

ROOT = Path(__file__).resolve().parents[1]
PAPER_TOML = ROOT / "examples" / "paper.toml"
PAPER = tomllib.loads(PAPER_TOML.read_text())
SOURCE = "s.toml"


# -- helpers ------------------------------------------------------------------------------
def toml_value(v) -> str:
    """Any value (including bools, NaN, tables, odd keys) as an inline TOML value."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(k)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(v)


def to_toml(data: dict) -> str:
    return "".join(f"{json.dumps(k)} = {toml_value(v)}\n" for k, v in data.items())


def edit(changes: dict | None = None, delete: tuple[str, ...] = (), base: dict = PAPER) -> dict:
    """paper.toml's data with some values set (``"table.key"`` or ``"key"``) or deleted."""
    data = copy.deepcopy(base)
    for path, value in (changes or {}).items():
        *tables, key = re.split(r"\.(?![^\[]*\])", path)
        target = data
        for t in tables:
            m = re.fullmatch(r"(\w+)\[(\d+)\]", t)
            target = target[m.group(1)][int(m.group(2))] if m else target.setdefault(t, {})
        target[key] = value
    for path in delete:
        *tables, key = path.split(".")
        target = data
        for t in tables:
            target = target[t]
        del target[key]
    return data


def rejected(tmp_path: Path, capsys, data: dict, key: str, text: str = "", *, alone: bool = True):
    """Check that ``data`` is rejected naming ``key`` (and containing ``text``) by the library
    (``parse_scenario``, and ``load_scenario`` of its TOML file) and by ``dipolarnav validate``;
    with ``alone``, that this is the only problem. Returns the library's lines."""
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data, source=SOURCE)
    problems = info.value.problems
    hits = [p for p in problems if p.startswith(f"{SOURCE}: {key}:") and text in p]
    assert hits, (key, text, problems)
    if alone:
        assert len(problems) == 1, problems
    path = tmp_path / SOURCE
    path.write_text(to_toml(data))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert [p.removeprefix(f"{path}: ") for p in info.value.problems] == \
        [p.removeprefix(f"{SOURCE}: ") for p in problems]
    code = main(["validate", str(path)])
    out, err = capsys.readouterr()
    assert code == 2
    assert out == "" and "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == len(problems)
    assert any(line.startswith(f"dipolarnav: error: {path}: {key}:") and text in line for line in lines)
    return problems


def accepted(data: dict) -> Scenario:
    return parse_scenario(data, source=SOURCE)


# -- one test per rule --------------------------------------------------------------------
def test_paper_example_is_valid_and_the_cli_says_so(capsys):
    assert accepted(PAPER) == dn.scenarios.paper()
    assert main(["validate", str(PAPER_TOML), "paper"]) == 0
    out, err = capsys.readouterr()
    assert err == ""
    assert out.splitlines() == [
        f"{PAPER_TOML}: valid (name 'paper', 3 obstacles, dipolar field k = 4, eps = 0.1, "
        "25000 steps of 0.01 s; recording every step takes 3.1 MB)",
        "paper: valid (name 'paper', 3 obstacles, dipolar field k = 4, eps = 0.1, "
        "25000 steps of 0.01 s; recording every step takes 3.1 MB)"]


@pytest.mark.parametrize(("data", "key"), [
    (edit({"colour": "red"}), "colour"),
    (edit({"field.kk": 3}), "field.kk"),
    (edit({"wind": {"speed": 3.0}}), "wind"),
    (edit({"world.obstacles[1].mass": 2.0}), "world.obstacles[1].mass"),
])
def test_unknown_keys(tmp_path, capsys, data, key):
    problems = rejected(tmp_path, capsys, data, key, "unknown key (allowed here:")
    assert "(allowed here:" in problems[0]


@pytest.mark.parametrize(("data", "key", "text"), [
    (edit({"field.k": True}), "field.k", 'must be a positive number or "auto", got the boolean true'),
    (edit({"field.k": "4"}), "field.k", 'must be a positive number or "auto", got the string \'4\''),
    (edit({"name": 3}), "name", "must be a string, got 3"),
    (edit({"field.kind": "koditschek"}), "field.kind", "must be one of 'dipolar', 'classic'"),
    (edit({"world.radius": [150.0]}), "world.radius", "must be a number, got an array of 1"),
    (edit({"goal.position": [1.0, 2.0]}), "goal.position", "must be an array of 3 numbers"),
    (edit({"start.position": [1.0, False, 3.0]}), "start.position[1]", "got the boolean false"),
    (edit({"world.obstacles[0].center": {"x": 1}}), "world.obstacles[0].center", "got a table"),
    (edit({"controller.k_phi": [1.0, 2.0]}), "controller.k_phi",
     "must be a number or an array of 3 numbers"),
    (edit({"world": 150.0}), "world", "must be a table"),
    (edit({"world.obstacles": {"center": [0, 0, 0]}}), "world.obstacles", "must be an array of tables"),
])
def test_wrong_types(tmp_path, capsys, data, key, text):
    rejected(tmp_path, capsys, data, key, text, alone=key != "world")
    # An integer where a float is expected is fine (TOML tells 150 from 150.0; we do not).
    ints = edit({"world.radius": 150, "field.k": 4, "controller.k_phi": 8,
                 "start.position": [-9, 90, 30], "simulation.duration": 250})
    assert accepted(ints) == dn.scenarios.paper()


@pytest.mark.parametrize(("key", "value"), [
    ("field.k", math.nan), ("field.eps", math.inf), ("simulation.duration", -math.inf),
    ("world.radius", math.nan), ("world.obstacles[2].radius", math.inf),
    ("start.position", [0.0, math.nan, 0.0]), ("controller.k_phi", [8.0, 8.0, math.inf]),
    ("simulation.heading_tolerance_deg", math.nan),
])
def test_nan_and_infinite_numbers(tmp_path, capsys, key, value):
    rejected(tmp_path, capsys, edit({key: value}), key, "must be finite")


@pytest.mark.parametrize(("key", "value", "text"), [
    ("world.radius", 0.0, "must be positive, got 0"),
    ("world.radius", -150, "must be positive, got -150"),
    ("world.obstacles[1].radius", 0.0, "must be positive, got 0"),
    ("world.obstacles[0].radius", -10.0, "must be positive, got -10"),
    ("vehicle.radius", -1.0, "must be non-negative, got -1"),
])
def test_radii(tmp_path, capsys, key, value, text):
    rejected(tmp_path, capsys, edit({key: value}), key, text)
    assert accepted(edit({"vehicle.radius": 0.0})).vehicle_radius == 0.0  # a point vehicle


@pytest.mark.parametrize("key", ["field.k", "field.eps", "controller.k_u", "controller.k_z",
                                 "simulation.time_step", "simulation.duration"])
@pytest.mark.parametrize("value", [0, -0.5])
def test_field_constants_gains_and_times_must_be_positive(tmp_path, capsys, key, value):
    rejected(tmp_path, capsys, edit({key: value}), key, f"must be positive, got {value:g}")


def test_k_phi_must_be_positive_one_line_for_one_number(tmp_path, capsys):
    problems = rejected(tmp_path, capsys, edit({"controller.k_phi": 0}), "controller.k_phi",
                        "must be positive, got 0")
    assert problems == [f"{SOURCE}: controller.k_phi: must be positive, got 0"]
    # Three numbers: the bad one is named by its index.
    rejected(tmp_path, capsys, edit({"controller.k_phi": [8.0, -1.0, 8.0]}),
             "controller.k_phi[1]", "must be positive, got -1")


def test_overlapping_obstacles_count_the_vehicle_radius(tmp_path, capsys):
    # Obstacles 0 and 1 of a small world, 1.5 apart surface to surface (independent check).
    world = {"radius": 50.0, "obstacles": [{"center": [-20.0, 20.0, 0.0], "radius": 8.0},
                                           {"center": [-2.5, 20.0, 0.0], "radius": 8.0}]}
    gap = np.linalg.norm(np.subtract([-20.0, 20, 0], [-2.5, 20, 0])) - 16.0
    assert gap == pytest.approx(1.5)
    base = edit({"world": world, "start.position": [-40.0, 5.0, 0.0]})
    # A vehicle of radius 0.7 passes through the gap (1.5 > 1.4); one of radius 0.8 does not.
    assert len(accepted(edit({"vehicle.radius": 0.7}, base=base)).world.obstacles) == 2
    rejected(tmp_path, capsys, edit({"vehicle.radius": 0.8}, base=base), "world.obstacles[1]",
             "overlaps world.obstacles[0] (gap 1.5 between surfaces, the vehicle needs more than 1.6)")
    # Obstacles that really intersect, in the paper's world.
    rejected(tmp_path, capsys, edit({"world.obstacles[2].center": [-30.0, 10.0, 10.0]}),
             "world.obstacles[2]", "overlaps world.obstacles[1]")


def test_obstacles_must_lie_inside_the_workspace(tmp_path, capsys):
    # The boundary is at 150: an obstacle of radius 10 centred at 137 leaves a gap of 3,
    # enough for a vehicle of radius 1 (needs > 2), not for one of radius 1.6 (needs > 3.2).
    moved = edit({"world.obstacles[0].center": [0.0, 0.0, 137.0]})
    assert accepted(moved).world.obstacles[0].center.tolist() == [0.0, 0.0, 137.0]
    rejected(tmp_path, capsys, edit({"vehicle.radius": 1.6}, base=moved), "world.obstacles[0]",
             "does not lie inside the workspace of radius 150 (gap 3 to the boundary")
    rejected(tmp_path, capsys, edit({"world.obstacles[1].center": [0.0, 200.0, 0.0]}),
             "world.obstacles[1]", "does not lie inside the workspace")


@pytest.mark.parametrize(("pose", "position", "text"), [
    ("start", [-33.0, 91.0, 23.0], "is inside world.obstacles[0]"),
    ("start", [0.0, 0.0, 149.5], "is outside the workspace"),
    ("goal", [-26.0, 8.0, 14.5], "is inside world.obstacles[1]"),  # 7.5 from a radius-7 centre
    ("goal", [200.0, 0.0, 0.0], "is outside the workspace"),
])
def test_start_and_goal_must_be_in_free_space(tmp_path, capsys, pose, position, text):
    rejected(tmp_path, capsys, edit({f"{pose}.position": position}), f"{pose}.position", text)
    if pose == "goal" and position[2] == 14.5:  # free for a point vehicle
        assert accepted(edit({"goal.position": position, "vehicle.radius": 0.4})).goal.position[2] == 14.5


@pytest.mark.parametrize("pose", ["start", "goal"])
def test_attitude_and_attitude_deg_together(tmp_path, capsys, pose):
    data = edit({f"{pose}.attitude": [0.0, 0.0, 0.0], f"{pose}.attitude_deg": [0.0, 0.0, 0.0]})
    rejected(tmp_path, capsys, data, f"{pose}.attitude_deg", f"given together with {pose}.attitude")


def test_radians_beyond_4_pi_are_taken_for_degrees(tmp_path, capsys):
    just_inside = 4 * math.pi - 1e-9
    ok = accepted(edit({"start.attitude": [0.0, 0.0, just_inside]}, delete=("start.attitude_deg",)))
    assert ok.start.attitude[2] == just_inside
    data = edit({"start.attitude": [0.0, 45.0, -270.0]}, delete=("start.attitude_deg",))
    rejected(tmp_path, capsys, data, "start.attitude", "beyond 4 pi radians; if these are degrees, "
                                                      "write attitude_deg")


@pytest.mark.parametrize(("key", "value", "named"), [
    ("start.attitude_deg", "45deg", "start.attitude_deg"),
    ("start.attitude_deg", [0.0, "45deg", -270.0], "start.attitude_deg[1]"),
    ("goal.attitude_deg", ["0 deg", 0, 0], "goal.attitude_deg[0]"),
    ("simulation.heading_tolerance_deg", "5deg", "simulation.heading_tolerance_deg"),
])
def test_angles_given_as_text(tmp_path, capsys, key, value, named):
    problems = rejected(tmp_path, capsys, edit({key: value}), named, "got the string")
    assert "angles are plain numbers" in problems[0]


@pytest.mark.parametrize(("delete", "key"), [
    (("world.radius",), "world.radius"), (("start.position",), "start.position"),
    (("start",), "start.position"), (("world.obstacles.0.radius",), "world.obstacles[0].radius"),
])
def test_missing_required_keys(tmp_path, capsys, delete, key):
    if delete[0].startswith("world.obstacles"):
        data = copy.deepcopy(PAPER)
        del data["world"]["obstacles"][0]["radius"]
    else:
        data = edit(delete=delete)
    rejected(tmp_path, capsys, data, key, "missing (required)")


def test_bounds_declared_in_format_are_the_ones_enforced():
    """FORMAT's bounds (from which the JSON Schema is generated) match the checks."""
    checked = 0
    for table, keys in FORMAT.items():
        for key, spec in keys.items():
            path = f"{table}.{key}" if table else key
            if spec.bound == "positive":
                for bad in (0.0, -1.0):
                    with pytest.raises(ScenarioError, match=re.escape(f"{SOURCE}: {path}:")):
                        parse_scenario(edit({path: bad}), source=SOURCE)
                checked += 1
            elif spec.bound == "non-negative":
                with pytest.raises(ScenarioError, match=re.escape(f"{SOURCE}: {path}: must be non-neg")):
                    parse_scenario(edit({path: -1.0}), source=SOURCE)
                assert isinstance(parse_scenario(edit({path: 0.0})), Scenario)
                checked += 1
    assert checked == 22  # 16 positive, 6 non-negative (a fleet's sensing_radius, X and Y too)
    assert OBSTACLE_FORMAT["radius"].bound == "positive"


def test_validate_several_files_in_a_subprocess(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(to_toml(edit({"field.k": -1.0, "controller.k_phi": 0, "zeta": 1})))
    proc = subprocess.run([sys.executable, "-m", "dipolarnav", "validate", str(PAPER_TOML),
                           str(bad), "paper"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stdout.splitlines()[0].startswith(f"{PAPER_TOML}: valid (name 'paper'")
    assert proc.stdout.splitlines()[1].startswith("paper: valid (name 'paper'")
    allowed = ", ".join(sorted(set(FORMAT[""]) | (set(FORMAT) - {""})))
    assert proc.stderr.splitlines() == [
        f"dipolarnav: error: {bad}: zeta: unknown key (allowed here: {allowed})"]
    # Once the form is right, every problem of value is reported, each on its own line.
    bad.write_text(to_toml(edit({"field.k": -1.0, "controller.k_phi": 0})))
    proc = subprocess.run([sys.executable, "-m", "dipolarnav", "validate", str(bad)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ""
    assert sorted(proc.stderr.splitlines()) == [
        f"dipolarnav: error: {bad}: controller.k_phi: must be positive, got 0",
        f"dipolarnav: error: {bad}: field.k: must be positive, got -1"]


# -- random mutations ---------------------------------------------------------------------
_scalars = st.one_of(
    st.booleans(), st.integers(-2**63, 2**63 - 1), st.floats(), st.text(max_size=6),
    st.sampled_from([0, -1, 0.0, -0.0, 1e308, -1e308, 5e-324, math.nan, math.inf, -math.inf,
                     "45deg", "dipolar", "classic", [0.0, 0.0, 0.0], [1.0, 2.0]]).map(copy.deepcopy))
_values = st.recursive(_scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=8)


def _locations(node, at=()):
    yield at
    children = node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()
    for key, child in children:
        yield from _locations(child, (*at, key))


@st.composite
def mutated_paper(draw):
    data = copy.deepcopy(PAPER)
    for _ in range(draw(st.integers(1, 4))):
        where = draw(st.sampled_from([loc for loc in _locations(data) if loc]))
        parent = data
        for key in where[:-1]:
            parent = parent[key]
        action = draw(st.sampled_from(["delete", "insert", "replace", "non-finite"]))
        if action == "delete":
            del parent[where[-1]]
        elif action == "insert" and isinstance(parent[where[-1]], dict):
            parent[where[-1]][draw(st.text(min_size=1, max_size=8))] = draw(_values)
        elif action == "non-finite":
            parent[where[-1]] = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
        else:
            parent[where[-1]] = draw(_values)
    return data


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_paper())
def test_random_mutations_give_a_scenario_or_a_scenario_error(data):
    jsonschema = pytest.importorskip("jsonschema")
    try:
        scenario = parse_scenario(data, source=SOURCE)
    except ScenarioError as err:
        assert err.problems and all(p.startswith(f"{SOURCE}: ") and "\n" not in p
                                    for p in err.problems)
        return
    assert isinstance(scenario, Scenario)
    # The schema is never stricter than the reader.
    jsonschema.validate(data, dn.json_schema(), cls=jsonschema.Draft202012Validator)


# -- --set --------------------------------------------------------------------------------
def test_set_overrides_land_in_the_run_scenario_toml(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["run", "paper", "--out", str(out), "--no-figures", "--quiet",
                 "--set", "field.k=2", "--set", "controller.k_phi=4",
                 "--set", "simulation.duration=100", "--duration", "0.5",
                 "--set", "start.attitude_deg=[0, 30, 90]"])
    assert code == 1, capsys.readouterr().err  # 0.5 s: a timeout
    ran = load_scenario(out / "scenario.toml")
    assert ran.k == 2.0 and ran.k_phi == (4.0, 4.0, 4.0)
    assert ran.duration == 0.5  # --duration applies after --set, and wins
    np.testing.assert_allclose(ran.start.attitude, np.radians([0.0, 30.0, 90.0]))
    np.testing.assert_array_equal(ran.start.position, [-9.0, 90.0, 30.0])
    assert ran == dn.scenarios.paper().replace(k=2.0, k_phi=4.0, duration=0.5, start=ran.start)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "timeout"


def test_set_on_a_file_and_on_a_built_in(tmp_path, capsys):
    assert main(["validate", str(PAPER_TOML), "paper", "--set", "field.k=6",
                 "--set", "field.kind=classic"]) == 0
    out, _ = capsys.readouterr()
    assert out.count("valid (name 'paper', 3 obstacles, classic field k = 6, 25000 steps") == 2
    # An obstacle by index: grown until it pokes out of the workspace and swallows the start.
    # Those problems are the obstacle's and the start's, named as such (not as the --set).
    assert main(["validate", "paper", "--set", "world.obstacles[0].radius=60"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert [line.split(":")[3].strip() for line in lines] == ["world.obstacles[0]", "start.position"]
    assert "(center [-33.0, 91.0, 23.0], radius 60) does not lie inside the workspace" in lines[0]
    assert main(["validate", "paper", "--set", "world.obstacles[0].radius=9"]) == 0
    assert "valid (name 'paper', 3 obstacles" in capsys.readouterr().out


@pytest.mark.parametrize(("argv", "line"), [
    (["validate", "paper", "--set", "field.kk=2"], "paper: --set field.kk: unknown key path"),
    (["validate", "paper", "--set", "k=2"], "paper: --set k: unknown key path"),
    (["validate", "paper", "--set", "field.k"], "paper: --set field.k: must be KEY.PATH=VALUE"),
    (["validate", "paper", "--set", "world.obstacles[7].radius=2"],
     "paper: --set world.obstacles[7].radius: no obstacle 7 (the world has 3)"),
    (["run", "paper", "--set", "field.k=-1"], "--set field.k: must be positive, got -1"),
    (["field", "paper", "--set", "field.eps=nan"], "--set field.eps: must be finite"),
    (["check", "paper", "--set", "controller.k_phi=[1, 2]"],
     "--set controller.k_phi: must be a number or an array of 3 numbers"),
    (["run", str(PAPER_TOML), "--set", "field.kind=koditschek"], "--set field.kind: must be one of"),
    (["run", str(PAPER_TOML), "--set", "start.position=[-33, 91, 23]"],
     "--set start.position: [-33.0, 91.0, 23.0] is inside world.obstacles[0]"),
])
def test_bad_set_is_one_line_and_exit_2(tmp_path, capsys, monkeypatch, argv, line):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    out, err = capsys.readouterr()
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"dipolarnav: error: {line}"), lines
    assert out == "" and not (tmp_path / "dipolarnav-out").exists()


# -- the manual's table -------------------------------------------------------------------
_KIND_WORDS = {"number": "number", "vector3": "3 numbers", "number_or_vector3": "number or 3 numbers",
               "number_or_auto": 'number or `"auto"`', "bound": "number or `inf`",
               "bound_or_auto": 'number, `"auto"` or `inf`', "boolean": "boolean",
               "string": "string", "obstacles": "array of tables"}


def test_manual_table_lists_every_key_with_its_type_unit_and_default():
    page = (ROOT / "docs" / "scenario-files.md").read_text()
    section = page.split("## The keys", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]
        if len(cells) == 5 and cells[0].startswith("`"):
            rows[cells[0].strip("`")] = cells
    keys = {f"{t}.{k}" if t else k: spec for t, ks in FORMAT.items() for k, spec in ks.items()}
    keys |= {f"world.obstacles[i].{k}": spec for k, spec in OBSTACLE_FORMAT.items()}
    assert set(rows) == set(keys)
    for path, spec in keys.items():
        _, kind, unit, default, _ = rows[path]
        assert kind == _KIND_WORDS[spec.kind], path
        assert unit == (spec.unit or "-"), path
        default = default.strip("`")
        if spec.default is _REQUIRED:
            assert default == "required", path
        elif spec.default is None:
            assert default == "none", path
        else:
            assert tomllib.loads(f"v = {default}")["v"] == spec.default, path


def test_odd_unknown_keys_are_quoted_on_their_one_line(tmp_path, capsys):
    """Found by the mutation test: a TOML key may hold a newline ("\\n" quoted)."""
    problems = rejected(tmp_path, capsys, edit({"world.\n": []}), 'world."\\n"', "unknown key")
    assert problems == [f'{SOURCE}: world."\\n": unknown key (allowed here: obstacles, radius)']
    rejected(tmp_path, capsys, edit({"field.k 2": 1}), 'field."k 2"', "unknown key")
