"""Random worlds and starts: valid, reproducible from the seed, clear start and goal."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dipolarnav as dn
from dipolarnav import ScenarioError, worlds

seeds = st.integers(min_value=0, max_value=2**63)


@settings(max_examples=60, deadline=None)
@given(seed=seeds, n=st.integers(0, 8), lo=st.floats(0.5, 10.0), span=st.floats(0.0, 10.0),
       vehicle=st.floats(0.0, 3.0), gap=st.floats(0.0, 3.0))
def test_random_world_is_valid_with_room_to_spare(seed, n, lo, span, vehicle, gap):
    world = worlds.random_world(seed, n_obstacles=n, obstacle_radius=(lo, lo + span),
                                vehicle_radius=vehicle, gap=gap)
    assert len(world.obstacles) == n
    assert world.validate(vehicle) == []
    c, r = world.centers, world.radii
    assert np.all((r >= lo) & (r <= lo + span))
    # The documented margins, checked independently of World.validate.
    for i in range(n):
        assert world.radius - np.linalg.norm(c[i]) - r[i] > 2 * vehicle + gap
        assert np.linalg.norm(c[i]) - r[i] - vehicle >= 5.0  # goal clearance (goal at origin)
        for j in range(i):
            assert np.linalg.norm(c[i] - c[j]) - r[i] - r[j] > 2 * vehicle + gap


@settings(max_examples=40, deadline=None)
@given(seed=seeds, n=st.integers(0, 6))
def test_random_start_is_clear_and_far_from_the_goal(seed, n):
    world = worlds.random_world(seed, n_obstacles=n)
    start = worlds.random_start(seed, world)
    assert world.clearance(start.position, 1.0).distance >= 2.0
    assert np.linalg.norm(start.position) >= 20.0
    bank, elevation, _ = start.attitude
    assert abs(bank) <= math.pi / 6 + 1e-12 and abs(elevation) <= math.pi / 3 + 1e-12


def test_same_seed_same_world_other_seed_other_world():
    assert worlds.random_world(11) == worlds.random_world(11)
    assert worlds.random_world(11) != worlds.random_world(12)
    w = worlds.random_world(11)
    assert worlds.random_start(3, w) == worlds.random_start(3, w)
    assert worlds.random_scenario(5) == worlds.random_scenario(5)


def test_the_start_is_drawn_from_its_own_stream():
    # Recomputed from the documented draw: stream [seed, 1], candidates uniform in the ball
    # (normal directions, radius R u^(1/3)), the first one clear enough; then the angles.
    rng = np.random.default_rng([9, 1])
    direction = rng.normal(size=(100, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    points = direction * (150.0 * rng.random(100) ** (1 / 3))[:, None]
    expected = points[0]
    start = worlds.random_start(9, dn.World(150.0), clearance=0.0, min_goal_distance=0.0)
    np.testing.assert_array_equal(start.position, expected)
    np.testing.assert_array_equal(start.attitude, [rng.uniform(-math.pi / 6, math.pi / 6),
                                                   rng.uniform(-math.pi / 3, math.pi / 3),
                                                   rng.uniform(-math.pi, math.pi)])
    # The world's draws (stream [seed, 0]) do not move it.
    assert worlds.random_world(9, n_obstacles=0) == dn.World(150.0)


def test_pinned_world_does_not_drift():
    # Guards reproducibility across releases: a sweep's seeds must keep meaning the same world.
    # The first obstacle's radius is the first draw of stream [seed, 0].
    world = worlds.random_world(0)
    assert world.obstacles[0].radius == np.random.default_rng([0, 0]).uniform(5.0, 20.0)


def test_random_scenario_takes_the_base_settings():
    base = dn.scenarios.paper().replace(k=2.0, k_phi=4.0)
    s = worlds.random_scenario(4, base, n_obstacles=5)
    assert s.k == 2.0 and s.k_phi == (4.0, 4.0, 4.0) and len(s.world.obstacles) == 5
    assert s.name == "random-4"
    assert worlds.random_scenario(4, base, start_seed=8).start != s.start


@pytest.mark.parametrize(("call", "message"), [
    (lambda: worlds.random_world(-1), "seed: must be a non-negative integer"),
    (lambda: worlds.random_world(1.5), "seed: must be a non-negative integer"),
    (lambda: worlds.random_world(0, n_obstacles=-2), "n_obstacles: must be a non-negative"),
    (lambda: worlds.random_world(0, obstacle_radius=(5, 2)), "obstacle_radius: must be two"),
    (lambda: worlds.random_world(0, obstacle_radius=(0, 2)), "obstacle_radius: must be two"),
    (lambda: worlds.random_world(0, workspace_radius=math.nan), "workspace_radius: must be"),
    (lambda: worlds.random_world(0, n_obstacles=100, obstacle_radius=(20, 30)),
     "n_obstacles: could not place obstacle"),
    (lambda: worlds.random_world(0, n_obstacles=500, obstacle_radius=(20, 30)),
     "n_obstacles: 500 obstacles of radius at least 20 do not fit"),  # before any draw
    (lambda: worlds.random_world(0, n_obstacles=10**12), "their volumes alone exceed it"),
    (lambda: worlds.random_start(0, dn.World(150.0), elevation=(-2, 1)), "elevation: must lie"),
    (lambda: worlds.random_start(0, dn.World(30.0), min_goal_distance=100.0),
     "clearance: no start point"),
])
def test_bad_arguments_are_scenario_errors(call, message):
    with pytest.raises(ScenarioError, match=message):
        call()


def test_random_worlds_at_the_paper_settings_are_flown_without_collision():
    # A small version of the benchmark sweep (benchmarks/, docs/random-worlds.md): the
    # theory says no collision, whatever the world.
    scenarios = [worlds.random_scenario(seed) for seed in range(40)]
    batch = dn.simulate_batch(scenarios, progress=False)
    counts = batch.counts()
    assert counts["collided"] == 0 and counts["left_workspace"] == 0
    assert counts["diverged"] == 0
    assert counts["reached"] >= 38, batch.table()


def test_random_goal_poses_are_reproducible_in_range_and_clear():
    import math

    import numpy as np

    from dipolarnav import ScenarioError, worlds

    for seed in range(20):
        goal = worlds.random_goal(seed, workspace_radius=100.0, reach=0.5)
        assert goal == worlds.random_goal(seed, workspace_radius=100.0, reach=0.5)
        assert np.linalg.norm(goal.position) <= 50.0
        bank, elevation, _ = goal.attitude
        assert abs(bank) <= math.pi / 6 and abs(elevation) <= math.pi / 4
        sc = worlds.random_scenario(seed, random_goal=True, n_obstacles=8)
        assert sc.goal == worlds.random_goal(seed)
        clear = sc.world.distances(sc.goal.position, sc.vehicle_radius)
        assert np.min(clear) >= 5.0  # random_world's goal_clearance, around the drawn goal
    # The goal has its own stream: the default scenario (the base's goal) is unchanged.
    assert worlds.random_scenario(4).goal == worlds.random_scenario(4, random_goal=False).goal
    assert worlds.random_goal(1) != worlds.random_goal(2)
    for bad in (0, 1, -0.5, float("nan"), "half"):
        with pytest.raises(ScenarioError, match="reach"):
            worlds.random_goal(0, reach=bad)
