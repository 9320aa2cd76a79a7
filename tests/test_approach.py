"""The settling approach (``approach_rate``: ``|u| <= a |p - p_d|``) and runs that fly on after
arriving (``stop_at_goal=False``): the bound against its NumPy reference, off = the paper's bits,
a vehicle that arrives from any direction comes to rest and stays (and without the bound
circles), ``left_goal``, the arrival's pose, and the per-run kernel against the block engine."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from _worlds import HYPOTHESIS
from hypothesis import assume, given
from hypothesis import strategies as st

import dipolarnav as dn
from dipolarnav.cli import main
from dipolarnav.laws._layout import N_PARAMS, P_APPROACH_RATE, P_K_L, P_K_U, P_K_Z, P_MAX_SPEED
from dipolarnav.laws._speed import speed_bound, speed_bound_reference
from dipolarnav.model._angles import heading_of

#: An empty world of R = 150, the goal at the origin; k = 8 and the exponential approach term,
#: as in the study of docs/laws.md; no speed bound and no approach unless a test sets them
#: (the defaults have both).
OPEN = dict(world=dn.World(150.0), k=8.0, k_l=0.05, stop_at_goal=False, max_speed=None,
            approach_rate=None)


def _open(start: dn.Pose, goal: dn.Pose | None = None, **changes) -> dn.Scenario:
    return dn.Scenario(start=start, goal=goal or dn.Pose(), **(OPEN | changes))


def _quiet_simulate(sc: dn.Scenario, **options) -> dn.Trajectory:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", dn.FlatFieldWarning)  # k = 8 is flat far out
        return dn.simulate(sc, **options)


def test_the_compiled_bound_against_its_numpy_reference():
    rng = np.random.default_rng(29)
    params = np.zeros(N_PARAMS)
    for _ in range(2000):
        gamma = float(10.0 ** rng.uniform(-12, 5)) * rng.choice([1.0, 1.0, 0.0])
        grad_sq = float(10.0 ** rng.uniform(-12, 2))
        k_u, k_z = float(rng.uniform(1e-4, 1.0)), float(rng.uniform(1.0, 1e5))
        k_l = float(rng.choice([0.0, rng.uniform(0.0, 1.0)]))
        max_speed = float(rng.choice([math.inf, rng.uniform(0.1, 50.0)]))
        rate = float(rng.choice([math.inf, rng.uniform(0.0, 5.0), 0.0]))
        params[[P_K_U, P_K_Z, P_K_L, P_MAX_SPEED, P_APPROACH_RATE]] = (k_u, k_z, k_l, max_speed,
                                                                         rate)
        got = speed_bound(gamma, grad_sq, params)
        want = float(speed_bound_reference(gamma, grad_sq, k_u=k_u, k_z=k_z, k_l=k_l,
                                           max_speed=max_speed, approach_rate=rate))
        assert got == pytest.approx(want, rel=1e-15, abs=0.0)
        assert got <= rate * math.sqrt(gamma) * (1 + 1e-15) or rate == math.inf
        assert got <= max_speed


def test_off_is_the_paper_bit_for_bit():
    """``approach_rate=None`` is the paper's run (reached at 175.28 s, the bits of every test
    that compares them); a rate that never binds (1e300 |e|) takes the bound's branch and
    leaves every state as it is; ``stop_at_goal`` on: the arrival is the end."""
    sc = dn.scenarios.paper()
    assert sc.approach_rate is None and sc.stop_at_goal
    a = dn.simulate(sc)
    b = dn.simulate(sc.replace(approach_rate=1e300))
    np.testing.assert_array_equal(a.states, b.states)
    np.testing.assert_array_equal(a.commands, b.commands)
    assert a.metrics["time_to_goal"] == pytest.approx(175.28)
    assert a.metrics["final_time"] == a.metrics["time_to_goal"]
    assert a.metrics["arrival_heading_error"] == a.metrics["final_heading_error"]
    assert a.metrics["arrival_bank_error"] == a.metrics["final_bank_error"]
    assert a.message.startswith("reached the goal at t = 175.28 s (position error")


def test_off_is_the_same_bits_in_the_block_engine():
    sc = dn.scenarios.paper().replace(duration=20.0)
    starts = np.array([dn.worlds.random_start(s, sc.world).state for s in range(8)])
    a = dn.simulate_batch(sc, starts=starts, engine="block", record_every=50)
    b = dn.simulate_batch(sc.replace(approach_rate=1e300), starts=starts, engine="block",
                          record_every=50)
    for x, y in zip(a.runs, b.runs, strict=True):
        np.testing.assert_array_equal(x.states, y.states)


@HYPOTHESIS
@given(direction=st.tuples(*[st.floats(-1.0, 1.0)] * 3).filter(
           lambda v: 0.1 < math.hypot(*v) <= 1.0),
       distance=st.floats(10.0, 80.0),
       start_attitude=st.tuples(st.floats(-0.5, 0.5), st.floats(-1.0, 1.0),
                                st.floats(-math.pi, math.pi)),
       goal_attitude=st.tuples(st.floats(-0.5, 0.5), st.floats(-1.0, 1.0),
                               st.floats(-math.pi, math.pi)),
       k=st.sampled_from([4.0, 8.0]))
def test_a_vehicle_that_arrives_from_any_direction_settles_and_stays(
        direction, distance, start_attitude, goal_attitude, k):
    """From any direction around the goal, any goal heading: at rest within the tolerance at
    the end (reached: arrived and stayed), and no stall test fired at rest (60 s flown on)."""
    d = np.array(direction) / math.hypot(*direction)
    # Not on the dipole plane itself, where the law's side sgn(n . (p - p_d)) is undefined
    # (test_a_start_on_the_dipole_plane_settles_but_its_first_step_raises_v).
    assume(abs(d @ np.array(heading_of(goal_attitude[1], goal_attitude[2]))) > 1e-6)
    sc = _open(dn.Pose(distance * d, start_attitude), dn.Pose([0.0, 0.0, 0.0], goal_attitude),
               k=k, approach_rate=0.5, duration=150.0)
    traj = _quiet_simulate(sc)
    m = traj.metrics
    assert traj.status is dn.Status.REACHED, traj.message
    assert m["final_position_error"] <= sc.position_tolerance
    assert m["final_time"] == pytest.approx(150.0)
    assert m["time_to_goal"] is not None and m["time_to_goal"] < 90.0
    assert m["final_position_error"] < 1e-3  # at rest, not circling within the tolerance
    assert abs(traj.commands[-1, 0]) < 1e-3
    assert m["lyapunov_check"] == "passed"


def test_a_start_on_the_dipole_plane_settles_but_its_first_step_raises_v():
    """Found by the property test above: a start exactly on the goal's dipole plane
    (``n . (p - p_d) = 0``, here straight above the goal with a level goal heading), where
    ``V`` is within 6e-6 of 1 and the law's side is undefined. The vehicle arrives and comes
    to rest, but its first step raises ``V`` by 1.4e-9, more than the Lyapunov check's 1e-9,
    and the check says so (measured, not hidden). Exactly on the plane (``[0, 0, 10]``, the
    side taken as +1) the check passes."""
    goal = dn.Pose([0.0, 0.0, 0.0], (0.0, 0.0, 1.0))
    start = dn.Pose([0.0, 1.2426762727563664e-94, 10.0])  # n . (p - p_d) = 1.0e-94
    traj = _quiet_simulate(_open(start, goal, k=4.0, approach_rate=0.5, duration=150.0))
    assert traj.status is dn.Status.REACHED
    assert traj.metrics["final_position_error"] < 1e-3
    assert traj.metrics["lyapunov_check"].startswith("FAILED: V rose by 1.38e-09 in one step")
    assert int(np.argmax(np.diff(traj.potential))) == 0  # the first step


def test_without_the_bound_the_vehicle_circles_with_it_it_comes_to_rest():
    """The issue's circling, in one case: arriving off the dipole's axis, the paper's speed
    keeps the vehicle going round its goal at hundreds of units/s (inside the tolerance of 1,
    so still "reached"); with the bound it comes to rest there."""
    start = dn.Pose([29.083, 69.144, 27.808], [2.819, -0.473, -0.482])
    goal = dn.Pose([0.0, 0.0, 0.0], [0.0, 0.0, 1.966])
    free = _quiet_simulate(_open(start, goal, duration=60.0), record_every=10)
    settled = _quiet_simulate(_open(start, goal, duration=60.0, approach_rate=0.5),
                              record_every=10)
    late = free.t >= free.metrics["time_to_goal"] + 5.0
    assert np.min(np.abs(free.commands[late, 0])) > 50.0  # still flying fast, round the goal
    assert free.metrics["final_position_error"] > 0.05
    assert settled.status is dn.Status.REACHED
    # At rest: the distance falls like exp(-0.5 t) once the bound holds.
    assert settled.metrics["final_position_error"] < 1e-4
    assert abs(settled.commands[-1, 0]) < 1e-4
    assert settled.metrics["peak_speed"] < free.metrics["peak_speed"] / 5


def _left_goal_case() -> dn.Scenario:
    """Started inside a tolerance of 0.4525 (0.45 off the goal, across the dipole's axis), no
    bound: the speed there is hundreds of units/s, and the vehicle oscillates between 0.449 and
    0.456 from the goal; at t = 0.15 s it is 0.456 away, outside."""
    return _open(dn.Pose([0.0, 0.45, 0.0]), k=4.0, k_l=0.0, position_tolerance=0.4525,
                 duration=0.15)


def test_a_vehicle_pushed_out_after_arriving_left_the_goal():
    traj = dn.simulate(_left_goal_case(), record_every=1)
    m = traj.metrics
    assert traj.status is dn.Status.LEFT_GOAL, traj.message
    assert m["time_to_goal"] == 0.0  # arrived at the start, then flew on
    assert m["final_position_error"] > 0.4525
    assert traj.message.startswith("left the goal after arriving at t = 0.00 s: 0.45")
    assert not traj.success
    # Stopping at the goal, the same run ends at once, reached.
    stop = dn.simulate(_left_goal_case().replace(stop_at_goal=True))
    assert stop.status is dn.Status.REACHED and stop.metrics["steps"] == 0


@pytest.mark.parametrize("engine", ["runs", "block"])
def test_no_stall_test_at_rest_at_the_goal(engine):
    """``approach_rate = 0`` holds the vehicle where it starts, inside the tolerance: V does
    not change for 30 s, which the stall test (window 20 s) would call a stall, but the
    vehicle has arrived: reached."""
    sc = _open(dn.Pose([0.3, 0.2, 0.0]), approach_rate=0.0, duration=30.0)
    runs = dn.simulate_batch(sc, starts=np.array([sc.start.state] * 4), engine=engine).runs
    for traj in runs:
        assert traj.status is dn.Status.REACHED, traj.message
        assert traj.metrics["final_time"] == pytest.approx(30.0)
        np.testing.assert_array_equal(traj.states[-1, :3], sc.start.position)


def test_flying_on_without_arriving_is_a_timeout_and_the_arrival_pose_is_null():
    sc = _open(dn.Pose([60.0, 0.0, 0.0]), duration=2.0, approach_rate=0.5)
    traj = _quiet_simulate(sc)
    assert traj.status is dn.Status.TIMEOUT
    assert traj.metrics["time_to_goal"] is None
    assert traj.metrics["arrival_heading_error"] is None
    assert traj.metrics["arrival_bank_error"] is None


def test_the_arrival_pose_is_the_first_arrival():
    """Flying on, ``time_to_goal`` and the errors at arrival are those of the run that stops
    at the goal (the same states up to the arrival), the final ones are later."""
    start = dn.Pose([29.083, 69.144, 27.808], [2.819, -0.473, -0.482])
    goal = dn.Pose([0.0, 0.0, 0.0], [0.3, 0.2, 1.966])
    on = _quiet_simulate(_open(start, goal, duration=60.0, approach_rate=0.5))
    stop = _quiet_simulate(_open(start, goal, duration=60.0, approach_rate=0.5,
                                 stop_at_goal=True))
    assert on.metrics["time_to_goal"] == stop.metrics["time_to_goal"]
    for key in ("heading", "bank"):
        assert on.metrics[f"arrival_{key}_error"] == stop.metrics[f"final_{key}_error"]
        assert stop.metrics[f"arrival_{key}_error"] == stop.metrics[f"final_{key}_error"]
    assert on.metrics["final_time"] == pytest.approx(60.0)
    assert on.message.startswith(f"reached the goal at t = {stop.metrics['time_to_goal']:.2f} s "
                                 f"and stayed")


def _compare_engines(sc: dn.Scenario, starts: np.ndarray) -> list[str]:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", dn.FlatFieldWarning)
        runs = dn.simulate_batch(sc, starts=starts, engine="runs").runs
        block = dn.simulate_batch(sc, starts=starts, engine="block").runs
    for a, b in zip(runs, block, strict=True):
        assert a.status is b.status, (a.message, b.message)
        for key in ("time_to_goal", "arrival_heading_error", "arrival_bank_error",
                    "final_position_error", "final_heading_error", "steps"):
            x, y = a.metrics[key], b.metrics[key]
            if x is None or y is None:
                assert x is y, key
            else:
                assert y == pytest.approx(x, rel=1e-6, abs=1e-9), key
    return [t.status.value for t in runs]


def test_the_block_engine_agrees_on_left_goal_reached_and_timeout():
    sc = _left_goal_case()
    starts = np.array([sc.start.state, [0.0, 0.0, 0.1, 0.0, 0.0, 0.0],
                       [20.0, 5.0, 0.0, 0.0, 0.0, 0.0], sc.start.state, [0.0, 0.3, 0.2, 0.0, 0.0, 0.5]])
    statuses = _compare_engines(sc, starts)
    assert statuses[:4] == ["left_goal", "reached", "timeout", "left_goal"]


def test_the_block_engine_agrees_on_settling_runs():
    sc = _open(dn.Pose([50.0, 0.0, 0.0]), dn.Pose([0.0, 0.0, 0.0], [0.2, 0.3, 1.0]),
               approach_rate=0.5, duration=60.0)
    rng = np.random.default_rng(5)
    starts = []
    for _ in range(6):
        d = rng.normal(size=3)
        starts.append(np.concatenate([40.0 * d / np.linalg.norm(d),
                                      rng.uniform(-0.5, 0.5, 3) * [1.0, 1.0, 6.0]]))
    statuses = _compare_engines(sc, np.array(starts))
    assert statuses == ["reached"] * 6


@pytest.mark.parametrize(("setting", "key", "value"), [
    ("controller.approach_rate=0.5", "approach_rate", 0.5),
    ("simulation.stop_at_goal=false", "stop_at_goal", False),
])
def test_the_keys_from_the_command_line(tmp_path, capsys, setting, key, value):
    out = tmp_path / "s.toml"
    assert main(["validate", "examples/paper.toml", "--set", setting]) == 0
    sc = dn.load_scenario("examples/paper.toml")
    from dipolarnav.scenarios._file import apply_overrides, parse_assignment, parse_scenario, scenario_to_data

    data = apply_overrides(scenario_to_data(sc), [parse_assignment(setting)])
    out.write_text(dn.scenario_to_toml(parse_scenario(data)))
    assert getattr(dn.load_scenario(out), key) == value
    capsys.readouterr()


def test_the_fleet_takes_the_approach_rate(tmp_path):
    from dipolarnav import Scenario, Vehicle
    from dipolarnav.fleet import fleet_to_toml

    vehicles = (Vehicle(dn.Pose([-30.0, 0.0, 0.0]), dn.Pose([30.0, 0.0, 0.0])),
                Vehicle(dn.Pose([30.0, 5.0, 0.0]), dn.Pose([-30.0, 5.0, 0.0])))
    fleet = Scenario(dn.World(100.0), vehicles, approach_rate=0.5)
    path = tmp_path / "f.toml"
    path.write_text(fleet_to_toml(fleet))
    assert dn.load_scenario(path).approach_rate == 0.5
    with pytest.raises(dn.ScenarioError, match="approach_rate: must be non-negative, got -1"):
        Scenario(dn.World(100.0), vehicles, approach_rate=-1.0)


def test_a_sweep_takes_both_keys():
    from dipolarnav.experiments._sweep_design import SweepDesign

    design = SweepDesign.from_text(
        'name = "s"\nscenario = "paper"\nreplicates = 1\n[grid]\n'
        '"controller.approach_rate" = [0.5, 2.0]\n"simulation.stop_at_goal" = [true, false]\n',
        source="s.toml")
    got = {(design.scenario_for(i).approach_rate, design.scenario_for(i).stop_at_goal)
           for i in range(4)}
    assert got == {(0.5, True), (0.5, False), (2.0, True), (2.0, False)}
    with pytest.raises(dn.ScenarioError, match="must be true or false"):
        SweepDesign.from_text('name = "s"\nscenario = "paper"\n[grid]\n'
                              '"simulation.stop_at_goal" = [1, 0]\n', source="s.toml")
