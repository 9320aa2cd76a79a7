"""TOML scenario files and Scenario validation: every problem is one line naming the key."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import dipolarnav as dn
from dipolarnav import ScenarioError, load_scenario, scenario_to_toml
from dipolarnav.scenarios._format import FORMAT

ROOT = Path(__file__).resolve().parents[1]
PAPER_TOML = ROOT / "examples" / "paper.toml"

MINIMAL = """
[world]
radius = 50.0
[[world.obstacles]]
center = [-20.0, 0.0, 0.0]
radius = 8.0
[start]
position = [-40.0, 5.0, 0.0]
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "s.toml"
    path.write_text(text)
    return path


def problems_of(tmp_path: Path, text: str) -> list[str]:
    with pytest.raises(ScenarioError) as info:
        load_scenario(write(tmp_path, text))
    assert isinstance(info.value, ValueError)
    return info.value.problems


def test_example_file_is_the_paper_scenario():
    assert load_scenario(PAPER_TOML) == dn.scenarios.paper()


def test_minimal_file_takes_documented_defaults(tmp_path):
    s = load_scenario(write(tmp_path, MINIMAL))
    defaults = {key: spec.default for table in FORMAT.values() for key, spec in table.items()}
    assert s.k == defaults["k"] and s.eps == defaults["eps"]
    assert s.k_phi == tuple(FORMAT["controller"]["k_phi"].default)
    assert s.duration == FORMAT["simulation"]["duration"].default
    assert s.vehicle_radius == FORMAT["vehicle"]["radius"].default
    np.testing.assert_array_equal(s.goal.position, [0, 0, 0])
    np.testing.assert_array_equal(s.start.attitude, [0, 0, 0])
    assert s.heading_tolerance is None


def test_round_trip_through_toml(tmp_path):
    s = dn.scenarios.paper().replace(heading_tolerance=0.25, k_phi=(1.0, 2.0, 3.0))
    assert load_scenario(write(tmp_path, scenario_to_toml(s))) == s


def test_angles_in_radians_or_degrees(tmp_path):
    rad = load_scenario(write(tmp_path, MINIMAL + "attitude = [0.1, 0.2, 0.3]\n"))
    np.testing.assert_allclose(rad.start.attitude, [0.1, 0.2, 0.3])
    deg = load_scenario(write(tmp_path, MINIMAL + "attitude_deg = [0.0, 90.0, -180.0]\n"))
    np.testing.assert_allclose(deg.start.attitude, [0.0, math.pi / 2, -math.pi])
    both = problems_of(tmp_path, MINIMAL + "attitude = [0, 0, 0]\nattitude_deg = [0, 0, 0]\n")
    assert any("start.attitude_deg: given together with start.attitude" in p for p in both)


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        ("[field]\nkk = 3\n", "field.kk: unknown key"),
        ("colour = 'red'\n", "colour: unknown key"),
        ("[field]\nk = 'four'\n", "field.k: must be a positive number or \"auto\", got the string 'four'"),
        ("[field]\nk = nan\n", "field.k: must be finite"),
        ("[field]\neps = inf\n", "field.eps: must be finite"),
        ("[field]\nk = -1.0\n", "field.k: must be positive"),
        ("[field]\neps = 0.0\n", "field.eps: must be positive"),
        ("[controller]\nk_u = 0\n", "controller.k_u: must be positive"),
        ("[controller]\nk_phi = [1.0, -2.0, 1.0]\n", "controller.k_phi[1]: must be positive"),
        ("[controller]\nk_phi = [1.0, 2.0]\n", "controller.k_phi: must be a number or an array of 3 numbers"),
        ("[simulation]\ntime_step = -0.01\n", "simulation.time_step: must be positive"),
        ("[simulation]\nduration = 0\n", "simulation.duration: must be positive"),
        ("[simulation]\nheading_tolerance_deg = true\n", "heading_tolerance_deg: must be a number"),
        ("[vehicle]\nradius = -1.0\n", "vehicle.radius: must be non-negative"),
        ("[goal]\nposition = [1.0, 2.0]\n", "goal.position: must be an array of 3 numbers"),
    ],
)
def test_each_bad_value_is_named(tmp_path, extra, expected):
    problems = problems_of(tmp_path, MINIMAL + extra)
    assert any(expected in p for p in problems), problems
    assert all("\n" not in p for p in problems)


def test_obstacle_problems_name_the_obstacle(tmp_path):
    base = "[world]\nradius = 50.0\n[start]\nposition = [-40.0, 5.0, 0.0]\n"
    neg = base + "[[world.obstacles]]\ncenter = [0.0, 20.0, 0.0]\nradius = -3.0\n"
    assert any("world.obstacles[0].radius: must be positive" in p for p in problems_of(tmp_path, neg))
    missing = base + "[[world.obstacles]]\ncenter = [0.0, 20.0, 0.0]\n"
    assert any("world.obstacles[0].radius: missing" in p for p in problems_of(tmp_path, missing))
    extra = base + "[[world.obstacles]]\ncenter = [0.0, 20.0, 0.0]\nradius = 3.0\nmass = 1\n"
    assert any("world.obstacles[0].mass: unknown key" in p for p in problems_of(tmp_path, extra))
    overlap = base + ("[[world.obstacles]]\ncenter = [0.0, 20.0, 0.0]\nradius = 5.0\n"
                      "[[world.obstacles]]\ncenter = [0.0, 29.0, 0.0]\nradius = 5.0\n")
    assert any("world.obstacles[1]: overlaps world.obstacles[0]" in p
               for p in problems_of(tmp_path, overlap))
    outside = base + "[[world.obstacles]]\ncenter = [0.0, 45.0, 0.0]\nradius = 4.0\n"
    assert any("world.obstacles[0]:" in p and "inside the workspace" in p
               for p in problems_of(tmp_path, outside))


def test_start_and_goal_must_be_in_free_space(tmp_path):
    inside = MINIMAL.replace("position = [-40.0, 5.0, 0.0]", "position = [-20.0, 3.0, 0.0]")
    assert any("start.position" in p and "inside world.obstacles[0]" in p
               for p in problems_of(tmp_path, inside))
    out = MINIMAL.replace("position = [-40.0, 5.0, 0.0]", "position = [60.0, 0.0, 0.0]")
    assert any("start.position" in p and "outside the workspace" in p
               for p in problems_of(tmp_path, out))
    goal = MINIMAL + "[goal]\nposition = [-20.0, 0.0, 8.5]\n"
    assert any("goal.position" in p and "inside world.obstacles[0]" in p
               for p in problems_of(tmp_path, goal))


def test_missing_required_keys_and_bad_files(tmp_path):
    problems = problems_of(tmp_path, "[world]\n")
    assert any("world.radius: missing (required)" in p for p in problems)
    assert any("start.position: missing (required)" in p for p in problems)
    assert any("not valid TOML" in p for p in problems_of(tmp_path, "[world\nradius = 1"))
    with pytest.raises(ScenarioError, match="no such file"):
        load_scenario(tmp_path / "nope.toml")


def test_several_problems_reported_together(tmp_path):
    # Problems of form (unknown keys, types, non-finite numbers) are reported together...
    problems = problems_of(tmp_path, MINIMAL + "[field]\nk = 'x'\neps = nan\nzeta = 1\n")
    assert len(problems) == 3
    # ...and so are problems of value, once the form is right.
    problems = problems_of(tmp_path, MINIMAL + "[field]\nk = -1.0\neps = 0.0\n[controller]\nk_u = -3.0\n")
    assert len(problems) == 3


def test_scenario_object_validation():
    paper = dn.scenarios.paper()
    with pytest.raises(ScenarioError, match="time_step: must be positive"):
        paper.replace(time_step=0.0)
    with pytest.raises(ScenarioError, match="k: must be finite"):
        paper.replace(k=float("nan"))
    with pytest.raises(ScenarioError, match="start.position"):
        paper.replace(start=dn.Pose((-33.0, 91.0, 23.0)))
    with pytest.raises(ScenarioError, match="k_phi: must be 1 or 3 positive numbers, got 2"):
        paper.replace(k_phi=(1.0, 2.0))
    assert paper.replace(k_phi=3.0).k_phi == (3.0, 3.0, 3.0)


def test_heading_tolerance_error_is_in_degrees(tmp_path):
    problems = problems_of(tmp_path, MINIMAL + "[simulation]\nheading_tolerance_deg = -5.0\n")
    assert any("simulation.heading_tolerance_deg: must be positive, got -5" in p for p in problems)


def test_degrees_in_the_radians_key_are_caught(tmp_path):
    problems = problems_of(tmp_path, MINIMAL + "attitude = [0.0, 45.0, -270.0]\n")
    assert any("start.attitude" in p and "attitude_deg" in p for p in problems)
