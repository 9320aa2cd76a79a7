"""One vehicle's failure is its own, and arriving means arriving and staying (issue 29).

A vehicle whose step cannot be shortened enough (``step_limit``) or whose state became
non-finite (``diverged``) stops where it is and stands still in the world: the others fly on,
see it in their fields and can touch it. A vehicle that arrived is ``reached`` only if it is
within ``position_tolerance`` of its goal at the end of the run, else ``left_goal``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from _worlds import PAPER_LAW

from dipolarnav import Pose, Scenario, Sphere, Status, Vehicle, World, fleet
from dipolarnav.fleet import FleetOutcome, simulate_fleet

UP = fleet.chord_attitude([0, 1.0, 0])
EAST = fleet.chord_attitude([1.0, 0, 0])
WEST = fleet.chord_attitude([-1.0, 0, 0])


def three(failing: dict, **options) -> Scenario:
    """Two vehicles swapping 40 apart about the origin (a little off each other's axis),
    and vehicle 2 beside an obstacle (2 from it) with ``failing`` gains: ``k_u = 1e6``
    moves it 10 units in the integrator's shortest step (``step_limit``), ``k_u = 1e308``
    makes its speed infinite (``diverged``)."""
    vehicles = [Vehicle(Pose((-20.0, 0, 0), EAST), Pose((20.0, 0, 0), EAST)),
                Vehicle(Pose((20.0, 4.0, 2.0), WEST), Pose((-20.0, 4.0, 2.0), WEST)),
                Vehicle(Pose((80.0, 8.0, 0), (0.3, 0.2, 1.2)), Pose((80.0, 40.0, 0), UP),
                             **failing)]
    return Scenario(World(150.0, (Sphere((80.0, 0, 0), 5.0),)), tuple(vehicles),
                         **{**PAPER_LAW, **options})


def stands_still(run, i: int) -> None:
    """Vehicle ``i`` stopped at its ``end_time`` and stood there, in the world, to the end."""
    end = run.vehicles[i]["end_time"]
    assert end is not None and run.vehicles[i]["contact"] is None
    after = run.t > end
    assert run.active[:, i].all()
    assert (run.states[after, i] == run.states[-1, i]).all()
    assert (run.commands[after, i] == 0.0).all()


def test_a_vehicle_at_the_step_limit_stops_alone_and_the_others_fly_on():
    """Until 2026-12-24 a vehicle at guarded stepping's floor ended the whole fleet's run at
    t = 0 and the two others were reported ``timeout``; now it stands still where it was,
    and they arrive."""
    run = simulate_fleet(three({"k_u": 1e6}), progress=False)
    assert run.status[2] is Status.STEP_LIMIT and run.vehicles[2]["end_time"] == 0.0
    stands_still(run, 2)
    assert (run.states[-1, 2] == run.scenario.vehicles[2].start.state).all()
    for i in (0, 1):
        assert run.status[i] in (Status.REACHED, Status.LEFT_GOAL)
        assert run.vehicles[i]["time_to_goal"] is not None
    assert run.t[-1] == max(v["time_to_goal"] for v in run.vehicles[:2])
    assert run.outcome is FleetOutcome.STEP_LIMIT and run.metrics["step_limit"] == 1
    assert run.metrics["timeout"] == 0
    assert "stood still there to the end" in run.vehicles[2]["message"]


@pytest.mark.parametrize("coordination", ["none", "decentralized"])
def test_a_vehicle_standing_still_is_seen_and_can_be_touched(coordination):
    """Vehicle 0 diverges at its first step (``k_u = 1e308``) and stands at (0, 60, 0);
    vehicle 1 flies straight through that place. Ignoring the others (``coordination =
    "none"``) it touches it and leaves the world, and vehicle 0 keeps its own status and
    place; coordinated, it flies round it (vehicle 0 is in its field) and arrives. Both
    engines."""
    vehicles = (Vehicle(Pose((0, 60.0, 0), (0.3, 0.2, 1.2)), Pose((0, 90.0, 0), UP),
                             k_u=1e308),
                Vehicle(Pose((-40.0, 60.0, 0), EAST), Pose((40.0, 60.0, 0), EAST)))
    f = Scenario(World(150.0), vehicles, coordination=coordination, duration=30.0,
                      **PAPER_LAW)
    for run in (simulate_fleet(f, progress=False), simulate_fleet(f, engine="reference")):
        assert run.status[0] is Status.DIVERGED
        stands_still(run, 0)
        if coordination == "none":
            assert run.status[1] is Status.COLLIDED
            assert run.vehicles[1]["contact"] == "vehicle 0"
            assert [c[:2] for c in run.metrics["collisions"]] == [[0, 1]]
            assert run.metrics["min_separation_pair"] == [0, 1]
            assert run.metrics["min_separation"] <= 0.0
        else:
            assert run.status[1] in (Status.REACHED, Status.LEFT_GOAL)
            assert 0.0 < run.vehicles[1]["min_separation"] < 10.0  # it passed close by
            assert run.metrics["conflicts"] == 1
            assert run.metrics["min_separation_pair"] == [0, 1]


def test_a_diverged_vehicle_stops_alone_in_both_engines():
    """``k_u = 1e308``: vehicle 2's speed is infinite at the first step. Both engines
    stop it there (its last finite state, standing still, in the world) and fly the others
    to their goals; plain RK4 steps of the compiled kernel are the reference's to
    round-off."""
    f = three({"k_u": 1e308}, duration=30.0)
    a = simulate_fleet(f, refine_steps=False, progress=False)
    b = simulate_fleet(f, engine="reference")
    for run in (a, b, simulate_fleet(f, progress=False)):
        assert run.status[2] is Status.DIVERGED and run.outcome is FleetOutcome.DIVERGED
        assert 0.0 < run.vehicles[2]["end_time"] <= 0.01  # (guarded: in the shortest step)
        stands_still(run, 2)
        assert all(run.vehicles[i]["time_to_goal"] is not None for i in (0, 1))
        assert run.metrics["timeout"] == 0
    assert a.status == b.status
    np.testing.assert_array_equal(a.active, b.active)
    np.testing.assert_allclose(a.states, b.states, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(a.commands[:, 2], b.commands[:, 2])


def test_arrival_means_arriving_and_staying():
    """The swap of 4 (``examples/fleet_antipodal.toml --set fleet.n=4``): vehicles 0 and 3
    arrive and stay; 1 and 2 arrive first, at 20.93 s, and are pushed 9-13 off their goals
    by the time the last arrives (until 2026-12-24 all four were "reached"). The heading
    and bank errors at the first arrival and at the end."""
    f = fleet.antipodal(4, 60.0, **PAPER_LAW)
    for run in (simulate_fleet(f, progress=False), simulate_fleet(f, engine="reference")):
        tol = f.position_tolerance
        for v, s in zip(run.vehicles, run.status, strict=True):
            assert v["time_to_goal"] is not None
            assert (s is Status.REACHED) == (v["final_position_error"] <= tol)
            assert (s is Status.LEFT_GOAL) == (v["final_position_error"] > tol)
            for key in ("arrival_heading_error", "final_heading_error"):
                assert 0.0 <= v[key] <= math.pi
            for key in ("arrival_bank_error", "final_bank_error"):
                assert -math.pi < v[key] <= math.pi
        counts = run.metrics["reached"], run.metrics["left_goal"]
        assert sum(counts) == 4
        assert run.metrics["all_reached"] == (counts == (4, 0))
    run = simulate_fleet(f, progress=False)
    assert run.status == (Status.REACHED, Status.LEFT_GOAL, Status.LEFT_GOAL, Status.REACHED)
    assert run.outcome is FleetOutcome.LEFT_GOAL and not run.success
    assert run.metrics["makespan"] is None
    assert "and left it" in run.vehicles[1]["message"]
    assert "2 were not at their goals" in run.message
    # The heading at the end against an independent computation from the states.
    from dipolarnav.kinematics import heading

    goal = heading(np.array(f.vehicles[1].goal.attitude))
    final = heading(run.states[-1, 1, 3:])
    assert run.vehicles[1]["final_heading_error"] == pytest.approx(
        math.acos(np.clip(final @ goal, -1, 1)))
    k = int(np.flatnonzero(np.isclose(run.t, run.vehicles[1]["time_to_goal"]))[0])
    at = heading(run.states[k, 1, 3:])
    assert run.vehicles[1]["arrival_heading_error"] == pytest.approx(
        math.acos(np.clip(at @ goal, -1, 1)))


def test_a_vehicle_that_never_arrived_is_not_left_goal():
    run = simulate_fleet(fleet.antipodal(2, 60.0), duration=2.0, progress=False)
    assert run.status == (Status.TIMEOUT,) * 2 and run.outcome is FleetOutcome.TIMEOUT
    assert all(v["arrival_heading_error"] is None for v in run.vehicles)
    assert run.metrics["left_goal"] == 0
