"""Fleet files: [[vehicles]] tables and [fleet] generators, read strictly (one line per
problem naming the key path), written back exactly, --set on fleet key paths, the schema."""

from __future__ import annotations

import copy
import inspect
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

import dipolarnav as dn
from dipolarnav import Pose, Scenario, ScenarioError, Sphere, Vehicle, World, fleet
from dipolarnav.fleet import (
    apply_fleet_overrides,
    fleet_key_paths,
    fleet_to_data,
    parse_fleet,
    parse_fleet_with_settings,
)
from dipolarnav.scenarios._format import FLEET_FORMAT, GENERATOR_FORMATS, POSE_FORMATS, VEHICLE_FORMAT

ROOT = Path(__file__).resolve().parents[1]
ANTIPODAL = ROOT / "examples" / "fleet_antipodal.toml"
RANDOM = ROOT / "examples" / "fleet_random.toml"

TWO = """
name = "two"
sensing_radius = 10.0

[world]
radius = 60.0

[[world.obstacles]]
center = [0.0, 30.0, 0.0]
radius = 5.0

[simulation]
duration = 0.5

[[vehicles]]
start.position = [-20.0, 0.0, 0.0]
goal.position = [20.0, 0.0, 0.0]

[[vehicles]]
radius = 1.5
k_u = 0.01
k_phi = [4.0, 5.0, 6.0]
[vehicles.start]
position = [20.0, 0.0, 0.0]
attitude_deg = [0.0, 0.0, 180.0]
[vehicles.goal]
position = [-20.0, 0.0, 0.0]
attitude = [0.0, 0.0, 3.0]
"""


def two() -> dict:
    return tomllib.loads(TWO)


def problems(data: dict, settings=()) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        parse_fleet_with_settings(data, settings, source="f.toml")
    return info.value.problems


def edit(path: str, value=None, *, delete: bool = False, data: dict | None = None) -> dict:
    """A copy of ``data`` (default TWO) with one value set or deleted; ``a.0.b`` indexes."""
    data = copy.deepcopy(two() if data is None else data)
    *tables, key = path.split(".")
    target = data
    for t in tables:
        target = target[int(t)] if t.isdigit() else target.setdefault(t, {})
    index = int(key) if key.isdigit() else key
    if delete:
        del target[index]
    else:
        target[index] = value
    return data


# -- reading ----------------------------------------------------------------------------
def test_a_vehicles_file_gives_its_fleet():
    f = parse_fleet(two())
    assert f == Scenario(
        World(60.0, [Sphere((0, 30, 0), 5.0)]),
        (Vehicle(Pose((-20, 0, 0)), Pose((20, 0, 0))),
         Vehicle(Pose((20, 0, 0), (0, 0, math.pi)), Pose((-20, 0, 0), (0, 0, 3.0)),
                      radius=1.5, k_u=0.01, k_phi=(4.0, 5.0, 6.0))),
        sensing_radius=10.0, duration=0.5, name="two")
    assert f.gains(1) == (0.01, f.k_z, (4.0, 5.0, 6.0)) and f.gains(0)[0] == f.k_u
    assert f.Y == 100.0  # d_s^2 by default


def test_load_scenario_is_the_one_entry_point(tmp_path):
    path = tmp_path / "two.toml"
    path.write_text(TWO)
    assert dn.load_scenario(path) == parse_fleet(two())
    assert isinstance(dn.load_scenario(ROOT / "examples" / "paper.toml"), dn.Scenario)


def test_the_antipodal_example_has_the_defaults_that_arrive():
    f = dn.load_scenario(ANTIPODAL)
    assert f == fleet.antipodal(8, 60.0, sensing_radius=20.0, X="auto", k="auto", eps=0.1,
                                k_u=5e-3, k_z=2e4, k_phi=8.0, duration=120.0,
                                time_step=0.01, position_tolerance=1.0,
                                name="fleet-antipodal", description=f.description)
    assert (f.n, f.world.radius, len(f.world.obstacles), f.Y) == (8, 150.0, 0, 400.0)
    assert set(f.radii) == {1.0}


def test_the_random_example_is_a_random_fleet_among_obstacles():
    f = dn.load_scenario(RANDOM)
    assert f.n == 12 and len(f.world.obstacles) == 4 and f.world.radius == 100.0
    assert f == fleet.random_fleet(2, 12, elevation=(-math.pi / 6, math.pi / 6),
                                   workspace_radius=100.0, n_obstacles=4,
                                   obstacle_radius=(5.0, 15.0), sensing_radius=15.0,
                                   duration=120.0, name="fleet-random",
                                   description=f.description)


@pytest.mark.parametrize(("table", "expected"), [
    ({"generator": "antipodal", "n": 5, "rho": 40.0, "layout": "circle"},
     lambda world, **kw: fleet.antipodal(5, 40.0, layout="circle", world=world, **kw)),
    ({"generator": "crossing", "streams": 3, "per_stream": 2, "spacing": 12.0},
     lambda world, **kw: fleet.crossing(3, 2, spacing=12.0, world=world, **kw)),
    ({"generator": "random", "seed": 4, "n": 6, "min_spacing": 3.0},
     lambda world, **kw: fleet.random_fleet(4, 6, min_spacing=3.0, world=world, **kw)),
])
@pytest.mark.parametrize("with_world", [False, True])
def test_generator_files_are_the_generators(table, expected, with_world):
    data = {"fleet": table, "sensing_radius": 12.0, "controller": {"law": "settling_bank"}}
    world = None
    if with_world:
        data["world"] = {"radius": 120.0,
                         "obstacles": [{"center": [0.0, 0.0, 100.0], "radius": 8.0}]}
        world = World(120.0, [Sphere((0, 0, 100.0), 8.0)])
    assert parse_fleet(data) == expected(world, sensing_radius=12.0, law="settling_bank")


def test_a_file_name_replaces_the_generator_name():
    data = {"name": "mine", "fleet": {"generator": "antipodal", "n": 3}}
    assert parse_fleet(data).name == "mine"
    assert parse_fleet({"fleet": {"generator": "antipodal", "n": 3}}).name == "antipodal-3"


def test_format_defaults_are_the_classes_and_generators_defaults():
    defaults = {key: p.default for key, p in inspect.signature(Scenario).parameters.items()}
    attributes = {"field": {"kind": "field_kind"}}
    for table, keys in FLEET_FORMAT.items():
        for key, spec in keys.items():
            attr = attributes.get(table, {}).get(key, key)
            # A fleet file without a name is named "fleet" (a scenario built in code, and a
            # file of one vehicle, "scenario").
            if attr in defaults and spec.default is not None and not isinstance(
                    spec.default, list) and table != "world" and attr != "name":
                assert spec.default == defaults[attr], (table, key)
    assert FLEET_FORMAT[""]["name"].default == "fleet"
    assert FLEET_FORMAT["controller"]["k_phi"].default == list(defaults["k_phi"])
    vehicle = {f.name: f.default for f in Vehicle.__dataclass_fields__.values()}
    for key, spec in VEHICLE_FORMAT.items():
        assert spec.default == vehicle[key], key
    functions = {"antipodal": fleet.antipodal, "crossing": fleet.crossing,
                 "random": fleet.random_fleet}
    for name, keys in GENERATOR_FORMATS.items():
        signature = inspect.signature(functions[name]).parameters
        for key, spec in keys.items():
            if key == "elevation_deg":
                assert [math.radians(x) for x in spec.default] == list(
                    signature["elevation"].default)
            elif spec.default is not dn.scenarios._file._REQUIRED:
                assert spec.default == (list(signature[key].default)
                                        if isinstance(spec.default, list)
                                        else signature[key].default), (name, key)


# -- writing: file -> Scenario -> file -----------------------------------------------
@pytest.mark.parametrize("make", [
    lambda: parse_fleet(two()),
    lambda: fleet.antipodal(6, 50.0, coordination="none", field_kind="classic", Y=10.0),
    lambda: fleet.random_fleet(2, 7, law="body_rate", max_rates=2.0, max_speed=40.0, k_l=0.1,
                               level_angle=0.2, stall_window=0.0, description="d",
                               approach_rate=0.5),
])
def test_round_trip(make, tmp_path):
    f = make()
    assert parse_fleet(fleet_to_data(f)) == f
    path = tmp_path / "f.toml"
    path.write_text(dn.scenario_to_toml(f))
    assert dn.load_scenario(path) == f
    # The text itself is stable: written again from what was read, it is the same.
    assert dn.scenario_to_toml(dn.load_scenario(path)) == path.read_text()


@pytest.mark.parametrize("example", [ANTIPODAL, RANDOM])
def test_generator_files_written_back_read_the_same(example):
    # A [fleet] table's counts (n, seed) are integers: written as floats they are refused.
    from dipolarnav.scenarios._format import data_to_toml

    data = tomllib.loads(example.read_text())
    text = data_to_toml(data, FLEET_FORMAT)
    assert tomllib.loads(text) == data
    assert parse_fleet(tomllib.loads(text)) == parse_fleet(data)


def test_scenario_to_toml_refuses_other_objects():
    with pytest.raises(TypeError, match="takes a Scenario, got str"):
        dn.scenario_to_toml("fleet")


# -- validation: one line per problem, naming the key --------------------------------------
def test_two_vehicles_overlapping_at_the_start():
    assert problems(two(), ["vehicles[1].start.position=[-18, 1, 0]"]) == [
        "--set vehicles[1].start.position: overlaps vehicles[0] at the start (gap "
        "-0.263932 between the spheres of radii 1.5 and 1)"]
    data = edit("vehicles.1.start.position", [-18.0, 1.0, 0.0])
    assert problems(data)[0].startswith("f.toml: vehicles[1].start.position: overlaps "
                                        "vehicles[0] at the start")


def test_two_goals_closer_than_the_sum_of_the_radii():
    data = edit("vehicles.1.goal.position", [19.0, 0.5, 0.0])
    assert problems(data) == [
        "f.toml: vehicles[1].goal.position: 1.11803 from the goal of vehicles[0], not more "
        "than the sum of their radii 2.5: both can never be at their goals"]


def test_a_goal_inside_an_obstacle():
    data = edit("vehicles.0.goal.position", [0.0, 28.0, 0.0])
    (line,) = problems(data)
    assert line.startswith("f.toml: vehicles[0].goal.position: [0.0, 28.0, 0.0] is inside "
                           "world.obstacles[0] for a vehicle of radius 1")


def test_a_sensing_radius_not_larger_than_the_vehicles():
    assert problems(two(), ["sensing_radius=2"]) == [
        "--set sensing_radius: 2 is not larger than the sum of the radii of vehicles[0] and "
        "vehicles[1] (2.5); a vehicle must sense another before they touch"]


@pytest.mark.parametrize(("data", "line"), [
    (edit("colour", "red"), "colour: unknown key"),
    (edit("vehicles.0.colour", "red"), "vehicles[0].colour: unknown key"),
    (edit("vehicles.1.start.heading", 1.0), "vehicles[1].start.heading: unknown key"),
    (edit("start", {"position": [0, 0, 0]}), "start: not a key of a fleet file"),
    (edit("vehicle", {"radius": 1.0}), "vehicle: not a key of a fleet file"),
    (edit("vehicles.0.goal", delete=True), "vehicles[0].goal: missing (required"),
    (edit("vehicles.0.start.position", delete=True),
     "vehicles[0].start.position: missing (required)"),
    (edit("vehicles.0.radius", "big"), "vehicles[0].radius: must be a number, got the string"),
    (edit("vehicles.0.radius", -1.0), "vehicles[0].radius: must be non-negative, got -1"),
    (edit("vehicles.1.k_u", 0.0), "vehicles[1].k_u: must be positive, got 0"),
    (edit("vehicles.1.k_phi", [1.0, 2.0]), "vehicles[1].k_phi: must be a number or an array"),
    (edit("vehicles.1.start.attitude", [0.0, 0.0, 1.0]),
     "vehicles[1].start.attitude_deg: given together with vehicles[1].start.attitude"),
    (edit("vehicles.1.goal.attitude", [0.0, 0.0, 90.0]),
     "vehicles[1].goal.attitude: [0.0, 0.0, 90.0] has an angle beyond 4 pi radians"),
    (edit("vehicles.0.start.position", [1e200, 0.0, 0.0]),
     "vehicles[0].start.position[0]: 1e+200 is beyond the largest length"),
    (edit("vehicles.0", 3), "vehicles[0]: must be a table"),
    (edit("vehicles", {"radius": 1.0}), "vehicles: must be an array of tables"),
    (edit("vehicles", []), "vehicles: a fleet needs at least one vehicle"),
    (edit("world", delete=True), "world.radius: missing (required)"),
    (edit("world.radius", 0.0), "world.radius: must be positive, got 0"),
    (edit("world.obstacles.0.radius", 100.0), "world.obstacles[0]: "),
    (edit("field.k", 1e9), "field.k: must be between 1e-06 and 1e+06"),
    (edit("field.kind", "koditschek"), "field.kind: must be one of 'dipolar', 'classic'"),
    (edit("controller.law", "pid"), "controller.law: must be one of"),
    (edit("controller.k_phi", 0.0), "controller.k_phi: must be positive, got 0"),
    (edit("controller.max_speed", -3.0), "controller.max_speed: must be positive, got -3"),
    (edit("controller.approach_rate", -3.0),
     "controller.approach_rate: must be non-negative, got -3"),
    (edit("simulation.duration", 1e12), "simulation.duration: 1e+12 s in steps of 0.01 s"),
    (edit("simulation.time_step", 2.0), "simulation.time_step: 2 s is longer than the "
                                        "duration 0.5 s"),
    (edit("simulation.stall_window", -1.0), "simulation.stall_window: must be non-negative"),
    (edit("coordination", "central"), "coordination: must be one of 'decentralized', 'none'"),
    (edit("X", 2.0), "X: must be at most 1"),
    (edit("Y", -1.0), "Y: must be non-negative, got -1"),
    (edit("name", ""), "name: must be a non-empty string"),
    (edit("fleet", {"generator": "antipodal", "n": 2}),
     "fleet: give the vehicles as [[vehicles]] tables or by a [fleet] generator, not both"),
    # Without its vehicles a file is read the short way, whose one vehicle has no start.
    (edit("vehicles", delete=True), "start.position: missing (required)"),
])
def test_every_rule_names_its_key(data, line):
    found = problems(data)
    assert any(p.startswith(f"f.toml: {line}") for p in found), found


GEN = {"fleet": {"generator": "antipodal", "n": 4}}


@pytest.mark.parametrize(("table", "line"), [
    ({"n": 4}, "fleet.generator: missing (required: one of 'antipodal', 'crossing', "
               "'random')"),
    ({"generator": "grid", "n": 4}, "fleet.generator: must be one of"),
    ({"generator": "antipodal"}, "fleet.n: missing (required)"),
    ({"generator": "antipodal", "n": 4.0}, "fleet.n: must be an integer, got 4.0"),
    ({"generator": "antipodal", "n": 0}, "fleet.n: must be positive, got 0"),
    ({"generator": "antipodal", "n": 4, "spacing": 3.0},
     "fleet.spacing: unknown key for generator 'antipodal' (allowed here: generator, layout, "
     "n, radius, rho)"),
    ({"generator": "antipodal", "n": 4, "layout": "cube"}, "fleet.layout: must be one of "
                                                           "'sphere', 'circle'"),
    ({"generator": "antipodal", "n": 4, "rho": 200.0},
     "vehicles[0].start.position: [132.28756555322954, 0.0, 150.0] is outside the "
     "workspace"),
    ({"generator": "antipodal", "n": 4, "radius": -1.0}, "fleet.radius: must be "
                                                         "non-negative"),
    ({"generator": "crossing", "streams": 2}, "fleet.per_stream: missing (required)"),
    ({"generator": "random", "n": 4}, "fleet.seed: missing (required)"),
    ({"generator": "random", "seed": 1, "n": 4, "elevation_deg": [-95.0, 0.0]},
     "fleet.elevation_deg: must lie strictly between -90 and 90 degrees"),
    ({"generator": "random", "seed": 1, "n": 4, "elevation_deg": [10.0]},
     "fleet.elevation_deg: must be an array of 2 numbers"),
    ({"generator": "random", "seed": 1, "n": 400, "min_spacing": 30.0},
     "fleet.n: no place for vehicle"),
    ({"generator": "random", "seed": 1, "n": 4, "obstacle_radius": [5.0, 1.0]},
     "fleet.obstacle_radius: "),
    ({"generator": "antipodal", "n": 10**30},
     "fleet.n: must make at most 100,000 vehicles (each is checked and held as a Python "
     "object), got an integer of 31 digits"),
    ({"generator": "crossing", "streams": 2000, "per_stream": 1000},
     "fleet.per_stream: must make at most 100,000 vehicles (with fleet.streams)"),
])
def test_generator_rules_name_their_key(table, line):
    found = problems({"fleet": table})
    assert any(p.startswith(f"f.toml: {line}") for p in found), found


def test_a_random_fleet_in_a_given_world_takes_no_world_keys():
    data = {"fleet": {"generator": "random", "seed": 1, "n": 3, "n_obstacles": 2},
            "world": {"radius": 100.0}}
    assert problems(data) == ["f.toml: fleet.n_obstacles: only without a [world] table (the "
                              "random fleet is drawn in the world given)"]


def test_every_problem_comes_at_once_one_line_each():
    data = edit("colour", 1, data=edit("vehicles.0.radius", "x",
                                       data=edit("field.k", "four")))
    found = problems(data)
    assert [p.split(": ")[1] for p in found] == ["colour", "field.k", "vehicles[0].radius"]
    assert all("\n" not in p for p in found)


# -- --set on fleet files ------------------------------------------------------------------
def test_set_paths_of_fleet_files():
    f = parse_fleet_with_settings(two(), [
        "vehicles[1].start.position=[18, 2, 1]", "vehicles[0].radius=0.5",
        "vehicles[1].goal.attitude_deg=[0, 10, 180]", "sensing_radius=12", "coordination=none",
        "field.kind=classic", "controller.law=body_rate", "world.obstacles[0].radius=4",
        "Y=3", "simulation.duration=2"])
    assert f.vehicles[1].start.position.tolist() == [18.0, 2.0, 1.0]
    assert f.vehicles[0].radius == 0.5
    assert np.allclose(f.vehicles[1].goal.attitude, np.radians([0, 10, 180]))
    assert (f.sensing_radius, f.coordination, f.field_kind, f.law, f.Y, f.duration) == (
        12.0, "none", "classic", "body_rate", 3.0, 2.0)
    assert f.world.obstacles[0].radius == 4.0


def test_set_on_a_generator_file():
    data = tomllib.loads(ANTIPODAL.read_text())
    f = parse_fleet_with_settings(data, ["fleet.n=64", "sensing_radius=10", "fleet.rho=70"])
    assert (f.n, f.sensing_radius, f.Y) == (64, 10.0, 100.0)
    assert np.isclose(np.linalg.norm(f.vehicles[0].start.position), 70.0)
    crossing = tomllib.loads(ANTIPODAL.read_text().replace("n = 8", "streams = 2\nper_stream = 3")
                             .replace('layout = "sphere"\n', ""))
    f = parse_fleet_with_settings(crossing, ["fleet.generator=crossing", "fleet.spacing=12"])
    assert f.n == 6 and f.name == "fleet-antipodal"
    assert problems(data, ["fleet.generator=crossing"])[0].startswith("f.toml: fleet.n: "
                                                                      "unknown key for "
                                                                      "generator 'crossing'")


@pytest.mark.parametrize(("setting", "line"), [
    ("vehicles[5].radius=1", "--set vehicles[5].radius: no vehicle 5 (the file lists 2)"),
    ("world.obstacles[3].radius=1", "--set world.obstacles[3].radius: no obstacle 3 (the "
                                    "world has 1)"),
    ("vehicles[0].colour=1", "--set vehicles[0].colour: unknown key path of a fleet file"),
    ("vehicles[0].start.heading=1", "--set vehicles[0].start.heading: unknown key path"),
    ("fleet.bogus=1", "--set fleet.bogus: unknown key path of a fleet file"),
    ("start.position=[1, 2, 3]", "--set start.position: unknown key path of a fleet file"),
    ("sensing_radius", "--set sensing_radius: must be KEY.PATH=VALUE"),
    ("vehicles[0].radius=-2", "--set vehicles[0].radius: must be non-negative, got -2"),
])
def test_bad_settings_are_named(setting, line):
    found = problems(two(), [setting])
    assert any(p.startswith(line) for p in found), found


def test_set_vehicles_on_a_generator_file_says_where_they_come_from():
    data = tomllib.loads(ANTIPODAL.read_text())
    assert problems(data, ["vehicles[3].radius=2"]) == [
        "--set vehicles[3].radius: no vehicle 3 (the file lists 0; its vehicles come from "
        "[fleet] generator)"]


def test_attitude_and_attitude_deg_replace_each_other():
    out = apply_fleet_overrides(two(), [("vehicles[1].start.attitude", [0.0, 0.0, 1.0])])
    assert "attitude_deg" not in out["vehicles"][1]["start"]
    assert out["vehicles"][1]["start"]["attitude"] == [0.0, 0.0, 1.0]
    assert "attitude_deg" in two()["vehicles"][1]["start"]  # the input is left alone


def test_pose_formats_are_the_single_vehicle_ones():
    single = dn.scenarios._file.FORMAT
    for pose, keys in POSE_FORMATS.items():
        assert set(keys) == set(single[pose])


# -- the schema covers fleet files -------------------------------------------------------
jsonschema = pytest.importorskip("jsonschema")


def validator():
    return jsonschema.Draft202012Validator(dn.json_schema())


@pytest.mark.parametrize("path", [ANTIPODAL, RANDOM], ids=lambda p: p.name)
def test_the_fleet_examples_match_the_schema(path):
    validator().validate(tomllib.loads(path.read_text()))


def test_written_fleets_match_the_schema():
    validator().validate(tomllib.loads(dn.scenario_to_toml(fleet.random_fleet(1, 3))))
    validator().validate(two())


@pytest.mark.parametrize(("data", "why"), [
    (edit("colour", "red"), "unknown top-level key"),
    (edit("vehicles.0.colour", "red"), "unknown vehicle key"),
    (edit("vehicles.0.goal", delete=True), "a vehicle without a goal"),
    (edit("vehicles.0.start.position", [1.0, 2.0]), "2 numbers for 3"),
    (edit("vehicles", []), "no vehicle"),
    (edit("world", delete=True), "[[vehicles]] without [world]"),
    (edit("fleet", {"generator": "antipodal", "n": 2}), "both vehicles and a generator"),
    (edit("coordination", "central"), "coordination not a choice"),
    (edit("vehicles.1.start.attitude", [0.0, 0.0, 0.0]), "attitude and attitude_deg both"),
    ({"fleet": {"generator": "antipodal"}}, "generator without its n"),
    ({"fleet": {"generator": "antipodal", "n": 2.5}}, "a float for an integer"),
    ({"fleet": {"generator": "antipodal", "n": 2, "spacing": 1.0}}, "another generator's key"),
    ({"fleet": {"generator": "random", "seed": 1, "n": 2, "elevation_deg": [1.0]}},
     "1 number for a range"),
    ({"fleet": {"n": 2}}, "no generator"),
])
def test_schema_and_reader_reject_bad_fleet_documents(data, why):
    assert not validator().is_valid(data), why
    with pytest.raises(ScenarioError):
        parse_fleet(data)


def test_docstring_examples_run(monkeypatch):
    """load_scenario's examples (they read examples/, relative to the repository)."""
    import doctest

    monkeypatch.chdir(ROOT)
    result = doctest.testmod(dn._files, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 4 and result.failed == 0


@pytest.mark.parametrize("seed", range(20))
def test_touching_pairs_are_the_brute_force_ones(seed):
    """The k-d tree check of overlaps against every pair, with exact contacts included."""
    from dipolarnav.scenarios._scenario import _touching_pairs

    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 60))
    points = rng.uniform(-10, 10, (n, 3))
    radii = rng.choice([0.0, 0.5, 1.0, 1.5], n)
    points[1] = points[0] + [radii[0] + radii[1], 0.0, 0.0]  # exactly touching
    dist = np.linalg.norm(points[:, None] - points[None], axis=-1)
    expected = [(j, i, dist[j, i]) for j in range(n) for i in range(j)
                if dist[j, i] <= radii[i] + radii[j]]
    assert _touching_pairs(points, radii) == expected
    assert (1, 0, dist[1, 0]) in expected


def test_ten_thousand_vehicles_are_checked_without_an_n_by_n_matrix():
    grid = np.stack(np.meshgrid(*[np.arange(22) * 4.0 - 42] * 3, indexing="ij"),
                    -1).reshape(-1, 3)[:10_000]
    vehicles = tuple(Vehicle(Pose(p), Pose(-1.01 * p + 0.5)) for p in grid)
    assert Scenario(World(150.0), vehicles, sensing_radius=5.0).n == 10_000
    close = vehicles[:-1] + (Vehicle(Pose(grid[0] + [0.0, 0.0, 1.5]), Pose((140, 0, 0))),)
    with pytest.raises(ScenarioError) as info:
        Scenario(World(150.0), close, sensing_radius=5.0)
    assert info.value.problems == [
        "vehicles[9999].start.position: overlaps vehicles[0] at the start (gap -0.5 between "
        "the spheres of radii 1 and 1)"]


@pytest.mark.parametrize("seed", range(5))
def test_free_space_of_every_vehicle_is_world_distances(seed):
    """The vectorised free-space check flags exactly the starts and goals whose
    World.distances (one vehicle at a time) has a non-positive entry, with its clearance."""
    rng = np.random.default_rng(seed)
    world = dn.worlds.random_world(seed, workspace_radius=50.0, n_obstacles=6,
                                   obstacle_radius=(3.0, 10.0))
    starts = rng.uniform(-45, 45, (40, 3))
    goals = starts + rng.uniform(-200, 200, (40, 3)) * 0.05
    radii = rng.choice([0.5, 1.0, 2.0], 40)
    vehicles = tuple(Vehicle(Pose(s), Pose(g), radius=r)
                     for s, g, r in zip(starts, goals, radii, strict=True))
    expected = []
    bad = 0
    for i, v in enumerate(vehicles):
        lines = []
        for key in ("start", "goal"):
            d = world.distances(getattr(v, key).position, v.radius)
            if np.any(d <= 0):
                lines.append(f"vehicles[{i}].{key}.position: ... (clearance {d.min():.6g})")
        bad += bool(lines)
        if bad <= 10:  # the first 10 vehicles listed, then a count (issue 30)
            expected += lines
    with pytest.raises(ScenarioError) as info:
        Scenario(world, vehicles, sensing_radius=50.0)
    if bad > 10:
        assert (f"vehicles: ... and {bad - 10} more vehicles that start or end outside free "
                f"space") in info.value.problems
    found = [p for p in info.value.problems if "free space" in p and "... and" not in p]
    assert [(p.split(":")[0], p.split("clearance ")[1].split(")")[0]) for p in found] == [
        (e.split(":")[0], e.split("clearance ")[1].split(")")[0]) for e in expected]
    assert expected


ONE = """
[world]
radius = 60.0

[start]
position = [-20.0, 0.0, 0.0]

[goal]
position = [20.0, 0.0, 0.0]
"""


@pytest.mark.parametrize("path, value", [
    ("world.radius", "60"), ("world.obstacles", 3), ("world.obstacles.0.center", [0, "a", 0]),
    ("world.obstacles.0.bogus", 1), ("field.k", "six"), ("field.kind", 3),
    ("controller.k_phi", [1.0, 2.0]), ("field.bogus", 1), ("simulation.duration", True),
    ("simulation.time_step", math.inf), ("field", 3), ("start.attitude", [20.0, 0.0, 0.0]),
    ("start.attitude_deg", [1.0, 2.0, "x"]), ("start.position", [1.0e200, 0.0, 0.0]),
])
def test_a_scenario_file_and_a_fleet_of_one_are_read_by_the_same_checks(path, value):
    """A file of one vehicle written the short way and a fleet file are read by one reader
    (dipolarnav.scenarios._file.parse_scenario): a mistake in a table they share, or in a
    start pose (a fleet vehicle's vehicles[0].start), is the same line in both."""
    single = tomllib.loads(ONE)
    fleet = tomllib.loads(ONE.replace("[start]", "[[vehicles]]\n[vehicles.start]")
                          .replace("[goal]", "[vehicles.goal]"))
    single["world"]["obstacles"] = [{"center": [0.0, 30.0, 0.0], "radius": 5.0}]
    fleet["world"]["obstacles"] = [{"center": [0.0, 30.0, 0.0], "radius": 5.0}]
    lines = []
    for data, prefix in ((single, ""), (fleet, "vehicles.0." if path.startswith("start") else "")):
        edited = edit(prefix + path, value, data=data)
        with pytest.raises(ScenarioError) as info:
            dn.scenarios._file.parse_scenario(edited, source="f.toml")
        lines.append([p.replace("vehicles[0].", "") for p in info.value.problems])
    assert lines[0] == lines[1] and len(lines[0]) == 1
    # --set on a key path of both: one override and one naming of its lines (--set KEY).
    setting = f"{path}={dn.scenarios._format._value(value)}"
    if path in fleet_key_paths() and path in dn.scenarios._file.key_paths():
        lines = []
        for parse, data in ((dn.scenarios._file.parse_with_settings, tomllib.loads(ONE)),
                            (parse_fleet_with_settings, fleet)):
            data["world"]["obstacles"] = [{"center": [0.0, 30.0, 0.0], "radius": 5.0}]
            with pytest.raises(ScenarioError) as info:
                parse(data, [setting], source="f.toml")
            lines.append(info.value.problems)
        assert lines[0] == lines[1]


def test_both_formats_write_through_one_writer():
    """scenario_to_toml of a fleet and of one vehicle: one writer, the format as data."""
    from dipolarnav.scenarios._file import scenario_to_data
    from dipolarnav.scenarios._format import data_to_toml

    one = dn.scenarios.paper()
    fleet = dn.fleet.antipodal(3, 30.0)
    assert dn.scenario_to_toml(one) == data_to_toml(scenario_to_data(one))
    assert dn.scenario_to_toml(fleet) == data_to_toml(fleet_to_data(fleet), FLEET_FORMAT)
    assert dn.load_scenario.__module__ == "dipolarnav.scenarios._file"
