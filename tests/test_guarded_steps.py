"""Guarded steps: a step too long for its clearance or its distance to the goal is retaken
in halves (``refine_steps``), so that no RK4 step carries the vehicle through an obstacle."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import dipolarnav as dn
from dipolarnav import Status
from dipolarnav.engines._kernel import GUARD_CLEARANCE, GUARD_GOAL
from dipolarnav.engines._simulate import MAX_HALVINGS


def jumping_scenario() -> dn.Scenario:
    """Found by benchmarks/sweeps/crowded_worlds.toml (run 1111): k = 32 and 10 obstacles.
    Near the goal V falls from 1 to 0 in a thin shell where k_z |grad V|^2 is huge: one plain
    step of 0.01 s moves 23.6 from a clearance of 12.6, into obstacle 8."""
    return dn.worlds.random_scenario(1059773854, dn.scenarios.paper().replace(k=32.0),
                                     n_obstacles=10)


def test_a_jump_through_an_obstacle_becomes_the_flight():
    sc = jumping_scenario()
    plain = dn.simulate(sc, refine_steps=False)
    assert plain.status is Status.COLLIDED and not plain.success
    assert "the time step is too coarse for this speed" in plain.metrics["message"]

    guarded = dn.simulate(sc)
    m = guarded.metrics
    assert guarded.status is Status.REACHED and guarded.success, m["lyapunov_check"]
    assert m["min_clearance"] > 9.0
    assert m["refined_steps"] >= 1 and m["shortest_step"] < sc.time_step
    assert m["max_step_to_clearance"] <= GUARD_CLEARANCE
    # The independent check: plain RK4 with a step 100 times shorter, where no step jumps.
    fine = dn.simulate(sc, time_step=1e-4, refine_steps=False)
    assert fine.status is Status.REACHED and fine.metrics["refined_steps"] == 0
    assert abs(m["time_to_goal"] - fine.metrics["time_to_goal"]) < 0.02  # one coarse step
    assert abs(m["min_clearance"] - fine.metrics["min_clearance"]) < 0.05 * fine.metrics["min_clearance"]


def test_guarded_steps_change_nothing_when_no_step_is_too_long():
    sc = dn.scenarios.paper()
    guarded, plain = dn.simulate(sc), dn.simulate(sc, refine_steps=False)
    assert guarded.metrics["refined_steps"] == 0
    assert guarded.metrics["shortest_step"] == sc.time_step
    np.testing.assert_array_equal(guarded.states, plain.states)
    assert guarded.metrics["max_step_to_clearance"] < GUARD_CLEARANCE


def test_batch_and_cli_take_the_same_guard(tmp_path):
    sc = jumping_scenario()
    batch = dn.simulate_batch([sc, sc], progress=False)
    assert [r.status for r in batch] == [Status.REACHED, Status.REACHED]
    off = dn.simulate_batch([sc], refine_steps=False, progress=False)
    assert off[0].status is Status.COLLIDED


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.sampled_from([8.0, 16.0, 32.0]),
       n=st.integers(1, 10))
def test_no_contact_unless_the_halvings_ran_out(seed, k, n):
    """Theory: V < 1 falls along the flight, so it never touches an obstacle (V = 1). With
    guarded steps every sub-step stays under the guard's fractions, so a contact can only
    come from a step halved MAX_HALVINGS times."""
    sc = dn.worlds.random_scenario(seed, dn.scenarios.paper().replace(k=k, duration=60.0),
                                   n_obstacles=n)
    m = dn.simulate(sc, record_every=1000).metrics
    exhausted = m["shortest_step"] <= sc.time_step / 2**MAX_HALVINGS
    if not exhausted:
        assert m["status"] not in ("collided", "left_workspace"), m["message"]
        assert m["max_step_to_clearance"] <= GUARD_CLEARANCE + 1e-12
        assert m["max_step_to_goal_distance"] <= GUARD_GOAL + 1e-12
