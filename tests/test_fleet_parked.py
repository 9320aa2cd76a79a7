"""A parked fleet stays parked, and crowds of vehicles arrive (issue 29).

``X = "auto"`` puts the cooperation threshold below every vehicle's product of vehicle
terms with the whole fleet at its goals, so that no vehicle is pushed off its goal by
neighbours parked at theirs; ``k = "auto"`` in a coordinated fleet is at least
``FLEET_AUTO_K``. Without them the 128-vehicle swap deadlocks (the certified ``k = 2`` of
the empty world) and, with ``X = 0.5``, its vehicles at their goals are pushed by their
neighbours.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dipolarnav import ScenarioError, fleet, load_scenario
from dipolarnav.fleet import FleetOutcome, fleet_field, simulate_fleet
from dipolarnav.scenarios._scenario import AUTO_X_FRACTION, AUTO_X_MAX


def goals_of(f) -> np.ndarray:
    return np.array([v.goal.position for v in f.vehicles])


def test_auto_X_is_half_the_smallest_parked_product():
    f = fleet.antipodal(256, 60.0, sensing_radius=20.0)
    g = goals_of(f)
    reach = (f.radii[:, None] + f.radii[None, :]) ** 2
    x = np.clip((((g[:, None] - g[None]) ** 2).sum(-1) - reach) / (400.0 - reach), 0, 1)
    b = 1.0 - (1.0 - x) ** 3
    np.fill_diagonal(b, 1.0)  # the plain N x N product, against the k-d tree's pairs
    np.testing.assert_allclose(f.parked_products, b.prod(axis=1), rtol=1e-12)
    assert f.X == "auto"
    assert f.cooperation_threshold == pytest.approx(AUTO_X_FRACTION * b.prod(axis=1).min())
    assert f.cooperation_threshold < 0.5  # goals about 13 apart: the crowd is within d_s
    # Goals far apart (nobody within d_s of another's goal): the threshold is at its cap.
    assert fleet.antipodal(4, 60.0).cooperation_threshold == AUTO_X_MAX
    assert f.replace(X=0.3).cooperation_threshold == 0.3


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 10**6), st.sampled_from([8, 24, 48]))
def test_a_parked_fleet_is_at_rest(seed, n):
    """Every vehicle at its goal: with X = "auto" each V_i is 0 with a zero gradient (no
    cooperation term anywhere), whatever the neighbours' distances."""
    f = fleet.random_fleet(seed, n, workspace_radius=40.0, min_spacing=3.0, n_obstacles=2,
                           sensing_radius=15.0)
    parked = fleet_field(f, goals_of(f))
    assert np.all(parked.f == 0.0) and np.all(parked.value == 0.0)
    assert np.all(parked.gradient == 0.0)


def test_X_half_a_crowd_pushes_parked_vehicles_off_their_goals():
    """The reason for "auto": with the first design's X = 0.5, the 256 swap's parked vehicles
    have a cooperation term, and a gradient, at their own goals."""
    f = fleet.antipodal(256, 60.0, sensing_radius=20.0, X=0.5)
    parked = fleet_field(f, goals_of(f))
    pushed = np.linalg.norm(parked.gradient, axis=1) > 0
    assert pushed.sum() > 100 and np.all(parked.f[pushed] > 0)


@pytest.mark.parametrize("value, message", [
    ("automatic", 'X: must be a number in (0, 1] or "auto"'),
    (0.0, "X: must be"),
    (1.5, "X: must be at most 1"),
])
def test_an_invalid_X_is_refused_in_one_line(value, message):
    with pytest.raises(ScenarioError) as info:
        fleet.antipodal(4, 60.0, X=value)
    assert len(info.value.problems) == 1 and info.value.problems[0].startswith(message)


def test_X_auto_in_a_file(tmp_path):
    path = tmp_path / "swap.toml"
    path.write_text('X = "auto"\n[fleet]\ngenerator = "antipodal"\nn = 8\nrho = 60.0\n')
    f = load_scenario(path)
    assert f.X == "auto"
    from dipolarnav import scenario_to_toml

    assert 'X = "auto"' in scenario_to_toml(f)
    path.write_text('X = "half"\n[fleet]\ngenerator = "antipodal"\nn = 8\nrho = 60.0\n')
    with pytest.raises(ScenarioError, match=r'X: must be a positive number or "auto"'):
        load_scenario(path)


@pytest.mark.parametrize("changes, outcome", [
    ({}, FleetOutcome.ALL_REACHED),
    ({"k": 2.0}, FleetOutcome.DEADLOCK),  # the empty world's certified k, without the floor
])
def test_the_128_swap_arrives_and_stays(changes, outcome):
    """The 128 swap (d_s = 20, goals about 19 apart) with the defaults: every vehicle at its
    goal at the end of 250 s; with the certified k = 2 alone ten vehicles jam at the centre
    (measured: 118 of 128 reached)."""
    f = fleet.antipodal(128, 60.0, sensing_radius=20.0, duration=250.0, **changes)
    run = simulate_fleet(f, until_all_arrived=False, record_every=1000, progress=False)
    assert run.outcome is outcome
    if outcome is FleetOutcome.ALL_REACHED:
        errors = [v["final_position_error"] for v in run.vehicles]
        assert max(errors) < 1e-6 and run.metrics["n_collisions"] == 0


def test_a_fleet_file_can_fly_on_after_arriving(tmp_path, capsys):
    """``simulation.stop_at_goal = false``, the key of one vehicle's files: the run goes on
    to the duration and every vehicle is at rest at its goal at the end; simulate_fleet's
    until_all_arrived follows it unless given. A value that is not a boolean: one line,
    exit 2."""
    import json

    from dipolarnav.cli import main

    example = "examples/fleet_antipodal.toml"
    out = tmp_path / "out"
    args = ["run", example, "--set", "fleet.n=4", "--set", "simulation.duration=60",
            "--no-figures", "--quiet", "--out", str(out)]
    assert main(args + ["--set", "simulation.stop_at_goal=false"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 6000 and summary["outcome"] == "all_reached"
    assert max(v["final_position_error"] for v in summary["vehicles"]) < 1e-4
    f = load_scenario(out / "scenario.toml")
    assert f.stop_at_goal is False
    stopped = simulate_fleet(f.replace(stop_at_goal=True), progress=False, record_every=100)
    assert stopped.t[-1] < 60.0  # the default: the run ends when the last has arrived
    assert simulate_fleet(f, until_all_arrived=True, progress=False).t[-1] == stopped.t[-1]
    capsys.readouterr()
    assert main(args + ["--set", "simulation.stop_at_goal=1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "simulation.stop_at_goal: must be true or false" in err[0], err
