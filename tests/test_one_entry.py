"""One entry, ``dn.simulate``, for one vehicle and for fleets: a single vehicle is the N = 1
case of a fleet (``Scenario.of_one`` / ``vehicle_scenario``), the engine is chosen by
the shape of the work or named, and each engine gives what its own entry gives."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from _worlds import HYPOTHESIS, free_points, make_world
from hypothesis import given
from hypothesis import strategies as st

import dipolarnav as dn
from dipolarnav import DipolarNavError, Scenario, ScenarioError, Vehicle
from dipolarnav.engines._simulate import simulate as simulate_one
from dipolarnav.fleet import simulate_fleet


def _short(law: str = "paper", **changes) -> dn.Scenario:
    return dn.scenarios.paper().replace(duration=6.0, law=law, **changes)


def test_auto_picks_the_kernel_for_one_vehicle_and_the_fleet_kernel_for_a_fleet():
    sc = _short()
    one = dn.simulate(sc, progress=False)
    assert isinstance(one, dn.Trajectory) and not one.is_fleet
    ref = simulate_one(sc, progress=False)
    np.testing.assert_array_equal(one.states, ref.states)
    f = dn.fleet.antipodal(2, 20.0, duration=2.0)
    many = dn.simulate(f, progress=False)
    assert many.is_fleet
    np.testing.assert_array_equal(many.states, simulate_fleet(f, progress=False).states)


@pytest.mark.parametrize("law", ["paper", "body_rate"])
def test_a_scenario_on_the_fleet_engine_is_its_fleet_of_one(law):
    sc = _short(law)
    a = dn.simulate(sc, engine="fleet", progress=False)
    b = simulate_fleet(Scenario.of_one(sc), progress=False)
    assert a.n == 1
    np.testing.assert_array_equal(a.states, b.states)
    assert a.status == b.status
    r = dn.simulate(sc, engine="reference", record_every=50, progress=False)
    np.testing.assert_allclose(r.states, a.states[::50], rtol=0, atol=1e-9)


def test_the_kernel_flies_a_fleet_of_one_as_its_vehicle_scenario():
    sc = _short("body_rate")
    f = Scenario.of_one(sc)
    a = dn.simulate(f, engine="kernel", progress=False)
    b = simulate_one(sc, progress=False)
    assert isinstance(a, dn.Trajectory) and not a.is_fleet
    np.testing.assert_array_equal(a.states, b.states)
    # plain RK4 on both engines: the same bits for a law without a vector form
    c = dn.simulate(f, engine="kernel", locate_switches=False, refine_steps=False,
                    progress=False)
    d = dn.simulate(sc, engine="fleet", refine_steps=False, progress=False)
    np.testing.assert_array_equal(c.states, d.states[:, 0])


@HYPOTHESIS
@given(seed=st.integers(0, 2**32 - 1), law=st.sampled_from(sorted(dn.laws.LAWS)),
       stop=st.booleans())
def test_of_one_and_vehicle_scenario_undo_each_other(seed, law, stop):
    rng = np.random.default_rng(seed)
    r = float(rng.uniform(0.2, 1.5))
    world = make_world(rng, 60.0, int(rng.integers(0, 4)), r)
    p = free_points(rng, world, r, 2)
    sc = dn.Scenario(world, dn.Pose(p[0], tuple(rng.uniform(-1, 1, 3))),
                     dn.Pose(p[1], (0.0, 0.0, float(rng.uniform(-3, 3)))),
                     vehicle_radius=r, law=law,
                     k=float(rng.choice([2.0, 4.0, 6.0])), k_u=float(rng.uniform(1e-3, 1e-2)),
                     k_z=float(rng.uniform(1e3, 3e4)), k_phi=tuple(rng.uniform(1, 9, 3)),
                     eps=float(rng.uniform(0.05, 0.2)), k_l=float(rng.uniform(0.01, 0.1)),
                     approach_rate=float(rng.uniform(0.1, 1.0)),
                     max_rates=tuple(rng.uniform(0.5, 2.0, 3)) if stop else None,
                     position_tolerance=float(rng.uniform(0.5, 2.0)),
                     stall_window=float(rng.uniform(0, 30)), time_step=0.02,
                     duration=float(rng.uniform(5, 50)), stop_at_goal=stop, name="x",
                     description="y")
    f = Scenario.of_one(sc)
    assert f.n == 1 and f.vehicles[0].start == sc.start and f.vehicles[0].goal == sc.goal
    back = f.vehicle_scenario(0)
    diff = [x.name for x in dataclasses.fields(sc) if getattr(sc, x.name) != getattr(back, x.name)]
    assert diff == []


def test_a_fleet_vehicle_scenario_flies_its_own_gains_and_k():
    f = dn.fleet.antipodal(3, 20.0, k="auto")
    v = f.vehicles[1]
    f = f.replace(vehicles=(f.vehicles[0], dataclasses.replace(v, k_u=7e-3, k_phi=(2.0, 3.0, 4.0)),
                            f.vehicles[2]))
    sc = f.vehicle_scenario(1)
    assert (sc.k_u, sc.k_phi, sc.k) == (7e-3, (2.0, 3.0, 4.0), f.vehicle_k(1))
    assert sc.vehicle_radius == v.radius and sc.goal == v.goal and sc.world == f.world


@pytest.mark.parametrize("kwargs, message", [
    (dict(engine="kernel", threads=2), "threads: only the fleet engines"),
    (dict(engine="kernel", until_all_arrived=False), "until_all_arrived: only the fleet"),
    (dict(stop_on_deadlock=True), "stop_on_deadlock: only the fleet engines"),
    (dict(engine="fleet", locate_switches=True), "locate_switches: only the per-run kernel"),
    (dict(engine="compiled"), "engine: must be one of auto, kernel, block, fleet, reference"),
    (dict(engine=None), "engine: must be one of"),
    (dict(locate_switches="no"), r"locate_switches: must be true or false \(or None\), got the string 'no'"),
    (dict(engine="fleet", locate_switches=[True]), "locate_switches: must be true or false"),
])
def test_options_the_engine_does_not_take_are_refused_in_one_line(kwargs, message):
    with pytest.raises(DipolarNavError, match=message) as err:
        dn.simulate(_short(), **kwargs)
    assert "\n" not in str(err.value)


def test_refusals_of_the_shape_of_the_work():
    with pytest.raises(ScenarioError, match=r"engine: 'kernel' flies one vehicle; this fleet "
                                            r"has 2 \(use 'fleet'\)"):
        dn.simulate(dn.fleet.antipodal(2, 20.0), engine="kernel")
    with pytest.raises(ScenarioError, match="heading_tolerance: a fleet has none"):
        dn.simulate(_short(heading_tolerance=math.radians(10)), engine="fleet")
    with pytest.raises(TypeError, match="takes a Scenario, got str"):
        dn.simulate("paper.toml")
    # a NumPy boolean is a boolean (the engines' own check_flag)
    sc = _short().replace(duration=20.0)
    np.testing.assert_array_equal(dn.simulate(sc, locate_switches=np.False_).states,
                                  dn.simulate(sc, locate_switches=False).states)
    # locate_switches=False is what the fleet engines do: accepted
    assert dn.simulate(_short(), engine="fleet", locate_switches=False, duration=0.1,
                       progress=False).n == 1


# -- one vehicle's view of a fleet run -------------------------------------------------------

def test_a_fleet_vehicle_view_is_the_single_run_of_its_fleet_of_one():
    # body_rate, plain RK4 on both engines: the same states bit for bit; what the fleet does
    # not record (clearance, nearest, yaw rate) is computed from them, to round-off.
    sc = dn.scenarios.paper().replace(law="body_rate", duration=250.0)
    single = dn.simulate(sc, engine="kernel", locate_switches=False, refine_steps=False,
                         progress=False)
    run = dn.simulate(sc, engine="fleet", refine_steps=False, progress=False)
    view = run.vehicle(0)
    assert isinstance(view, dn.Trajectory)
    assert view.status is single.status is dn.Status.REACHED
    np.testing.assert_array_equal(view.t, single.t)
    np.testing.assert_array_equal(view.states, single.states)
    np.testing.assert_array_equal(view.commands, single.commands)
    np.testing.assert_array_equal(view.potential, single.potential)
    np.testing.assert_allclose(view.clearance, single.clearance, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(view.nearest, single.nearest)
    np.testing.assert_allclose(view.yaw_rate, single.yaw_rate, rtol=0, atol=1e-12)
    assert view.metrics["min_clearance"] == pytest.approx(single.metrics["min_clearance"],
                                                          abs=1e-12)
    assert view.metrics["final_time"] == single.metrics["final_time"]
    assert view.scenario == sc and view.trusted and view.success
    # it is a single run for everything downstream
    assert set(view.columns()) == set(single.columns())
    assert "time_to_goal" in view.table()
    assert view.metrics["max_potential_increase"] == pytest.approx(
        single.metrics["max_potential_increase"], rel=1e-9)
    assert sorted(view.plot()) == sorted(single.plot())
    assert run.vehicle(-1).metrics["vehicle"] == 0


def test_a_fleet_vehicle_view_ends_where_its_run_ended_and_carries_the_step_check():
    run = dn.simulate(dn.fleet.antipodal(3, 20.0, duration=1.0), progress=False)
    t = run.t
    vehicles = list(run.vehicles)
    vehicles[1] = {**vehicles[1], "end_time": float(t[50])}
    vehicles[2] = {**vehicles[2], "end_time": float(t[50]) + 1e-3}
    cut = dataclasses.replace(run, vehicles=tuple(vehicles))
    assert len(cut.vehicle(0).t) == len(t)
    assert len(cut.vehicle(1).t) == 51 and cut.vehicle(1).t[-1] == t[50]
    assert len(cut.vehicle(2).t) == 52
    assert cut.vehicle(2).clearance.shape == (52,) and cut.vehicle(2).yaw_rate.shape == (52,)
    assert run.vehicle(1).trusted
    failed = dataclasses.replace(run, metrics={**run.metrics, "step_check": "FAILED: planted"})
    assert not failed.trusted and not failed.vehicle(1).trusted
    assert not failed.vehicle(1).success


@pytest.mark.parametrize("index, message", [
    (3, r"vehicle: 3 is not a vehicle of this fleet of 3 \(0 to 2\)"),
    (-4, "vehicle: -4 is not a vehicle"),
    (1.0, "vehicle: an index must be an integer, got 1.0"),
    (True, "vehicle: an index must be an integer, got True"),
])
def test_a_vehicle_view_of_no_vehicle_is_refused_in_one_line(index, message):
    run = dn.simulate(dn.fleet.antipodal(3, 20.0, duration=0.1), progress=False)
    with pytest.raises(DipolarNavError, match=message):
        run.vehicle(index)


def test_a_single_run_is_a_run_of_one_vehicle():
    run = dn.simulate(_short(), duration=0.5, progress=False)
    assert run.n == 1 and run.vehicle(0) is run and run.vehicle(-1) is run
    with pytest.raises(DipolarNavError, match=r"vehicle: 1 is not a vehicle of this run of 1 "
                                              r"\(0 to 0\)"):
        run.vehicle(1)
    with pytest.raises(DipolarNavError, match="an index must be an integer, got '0'"):
        run.vehicle("0")


def _failing_vehicle(k_u: float) -> dn.Scenario:
    """Beside an obstacle (2 from it), with ``k_u = 1e308`` (its speed is infinite:
    ``diverged``) or ``1e6`` (10 units in the shortest step: ``step_limit``; plain steps:
    a jump out of free space), as tests/test_fleet_failures.py's vehicle 2."""
    from _worlds import PAPER_LAW

    world = dn.World(150.0, (dn.Sphere((80.0, 0, 0), 5.0),))
    up = dn.fleet.chord_attitude([0, 1.0, 0])
    return dn.Scenario(world, dn.Pose((80.0, 8.0, 0), (0.3, 0.2, 1.2)),
                       dn.Pose((80.0, 40.0, 0), up), k_u=k_u, duration=5.0, **PAPER_LAW)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize(("k_u", "status"), [(1e308, dn.Status.DIVERGED),
                                              (1e6, dn.Status.STEP_LIMIT)])
def test_a_fleet_vehicle_view_that_stopped_is_no_more_trusted_than_its_single_run(k_u, status):
    """A single run that diverged or reached the step limit is not trusted (its Lyapunov
    check FAILED); the view of the same vehicle flown as a fleet (of one, or beside others)
    said trusted: the fleet's step check passed, as it measures only the steps taken. Fails
    without the view's own step check (Trajectory.vehicle)."""
    sc = _failing_vehicle(k_u)
    single = dn.simulate(sc, engine="kernel", progress=False)
    run = dn.simulate(sc, engine="fleet", progress=False)
    view = run.vehicle(0)
    assert single.status is view.status is status
    assert not single.trusted and not view.trusted and not view.success
    # one vehicle's line (the step limit's without its time_step / 2**20)
    assert view.metrics["step_check"] == single.metrics["lyapunov_check"].split(",")[0]
    assert run.metrics["step_check"] == "passed"  # the fleet's own check is the steps'


def test_a_fleet_vehicle_that_jumped_out_of_free_space_is_not_trusted():
    """Plain steps: the single run's first step jumps 10 units from a clearance of 2 into
    the obstacle, and its Lyapunov check FAILED ("a step that jumped out of free space");
    the fleet of one flies the same step and finds the contact where a stage point left free
    space: its step check (and the view's) FAILED too, on both fleet engines (it passed
    before: the contact was reported as a trusted collision). Beside a second vehicle far
    away, the same."""
    sc = _failing_vehicle(1e6)
    single = dn.simulate(sc, engine="kernel", locate_switches=False, refine_steps=False,
                         progress=False)
    assert not single.trusted
    far = Vehicle(dn.Pose((-80.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
                       dn.Pose((-80.0, 30.0, 0.0), (0.0, 0.0, 0.0)), k_u=5e-3)
    one = Scenario.of_one(sc)
    for fleet in (one, one.replace(vehicles=(*one.vehicles, far))):
        for engine in ("compiled", "reference"):
            run = simulate_fleet(fleet, refine_steps=False, engine=engine, progress=False)
            assert run.status[0] is single.status  # a contact (here: the boundary)
            assert single.status in (dn.Status.COLLIDED, dn.Status.LEFT_WORKSPACE)
            assert run.metrics["step_check"].startswith(
                "FAILED: a vehicle touched something inside a step whose RK4 stage points "
                "left free space"), (engine, run.metrics["step_check"])
            assert not run.trusted and not run.vehicle(0).trusted
    # a contact made by a step of the flow stays a trusted collision: tests/test_fleet_failures.py


def test_a_batch_is_the_same_entry_and_the_same_runs_as_simulate_batch():
    """``dn.simulate`` of starts or of a sequence of scenarios is a batch: what
    ``simulate_batch`` gives, bit for bit, on the engine the shape of the work picks or the
    one named (``kernel``: run by run, ``block``: the block engine)."""
    sc = _short()
    rng = np.random.default_rng(5)
    starts = np.tile(sc.start.state, (6, 1))
    starts[:, :3] += rng.uniform(-2.0, 2.0, (6, 3))
    for engine, batch_engine in (("auto", "auto"), ("block", "block"), ("kernel", "runs")):
        ours = dn.simulate(sc, starts=starts, engine=engine, progress=False)
        ref = dn.simulate_batch(sc, starts=starts, engine=batch_engine, progress=False)
        assert isinstance(ours, dn.BatchResult) and len(ours) == 6
        for a, b in zip(ours, ref, strict=True):
            np.testing.assert_array_equal(a.states, b.states)
            assert a.status == b.status and a.states.shape == (2, 6)  # start and end only
    both = [sc, sc.replace(k=2.0)]
    ours, ref = dn.simulate(both, progress=False), dn.simulate_batch(both, progress=False)
    assert [r.metrics["steps"] for r in ours] == [r.metrics["steps"] for r in ref]
    assert dn.simulate(sc, starts=starts[:2], record_every=10, progress=False)[0].states.shape \
        == dn.simulate_batch(sc, starts=starts[:2], record_every=10)[0].states.shape


@pytest.mark.parametrize("kwargs, message", [
    (dict(engine="fleet", starts=[[0.0] * 6]), "engine: 'fleet' flies a fleet"),
    (dict(engine="block"), "engine: 'block' flies a batch"),
    (dict(workers=2), "workers: only a batch"),
    (dict(starts=[[0.0] * 6], threads=2), "threads: only the fleet engines"),
])
def test_what_a_batch_or_one_run_does_not_take_is_refused_in_one_line(kwargs, message):
    with pytest.raises(ScenarioError, match=f"^{message}"):
        dn.simulate(_short(), **kwargs)


@pytest.mark.parametrize("record_every", [0, -3, 1.5, True, "2"])
def test_both_entries_refuse_a_bad_record_every_in_the_same_line(record_every):
    one, swap = dn.scenarios.paper(), dn.fleet.antipodal(3, 20.0)
    lines = []
    for entry, scenario in ((simulate_one, one), (simulate_fleet, swap), (simulate_fleet, one)):
        with pytest.raises(ScenarioError) as info:
            entry(scenario, record_every=record_every, progress=False)
        lines.append(info.value.problems)
    assert lines[0] == lines[1] == lines[2]
    assert lines[0][0].startswith("record_every: must be a positive integer, got ")


def test_both_entries_refuse_a_recording_too_large_before_flying():
    """The run options are checked by one function (its overrides applied first): a
    recording beyond the limit is one line naming the vehicles of a fleet."""
    for entry, scenario, vehicles in ((simulate_one, dn.scenarios.paper(), ""),
                                      (simulate_fleet, dn.fleet.antipodal(3, 20.0),
                                       " of 3 vehicles")):
        with pytest.raises(ScenarioError) as info:
            entry(scenario, duration=1e7, progress=False)
        [line] = info.value.problems
        assert line.startswith(f"record_every: recording every step of 1e+09 steps{vehicles} ")
