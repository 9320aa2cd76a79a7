"""One result type: one vehicle's run and a fleet's are both a ``dn.Trajectory``.

One vehicle's run has no vehicle axis (``states`` ``(T, 6)``, one ``Status``), a fleet
engine's has one (``(T, N, 6)``, a ``Status`` per vehicle), and each answers what the other
does: a single run its ``outcome`` as a fleet of one, ``active``, ``separation`` and
``vehicles``; a fleet run its ``clearance``, ``nearest`` and ``yaw_rate``, computed from the
samples when first read, as its vehicles' views compute them."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import dipolarnav as dn
from dipolarnav import DipolarNavError, Scenario, Status
from dipolarnav.fleet import FleetOutcome, simulate_fleet


@pytest.fixture(scope="module")
def single():
    return dn.simulate(dn.scenarios.paper(), duration=3.0, progress=False)


@pytest.fixture(scope="module")
def swap():
    return dn.simulate(dn.fleet.antipodal(3, 20.0, duration=3.0), progress=False)


def test_one_vehicle_and_a_fleet_are_one_result_type(single, swap):
    assert type(single) is type(swap) is dn.Trajectory
    assert dn.FleetTrajectory is dn.fleet.FleetTrajectory is dn.Trajectory  # the old name
    assert not single.is_fleet and single.n == 1 and single.states.shape == (len(single), 6)
    assert swap.is_fleet and swap.n == 3 and swap.states.shape == (len(swap), 3, 6)
    assert repr(single).startswith("Trajectory(status=") and "n=3" in repr(swap)
    # a fleet engine's run of one vehicle keeps its vehicle axis
    one = dn.simulate(dn.scenarios.paper(), engine="fleet", duration=1.0, progress=False)
    assert one.is_fleet and one.n == 1 and one.states.shape[1:] == (1, 6)


def test_one_vehicles_run_answers_what_a_fleets_run_does(single):
    T = len(single)
    assert single.outcome is FleetOutcome.TIMEOUT and single.status is Status.TIMEOUT
    assert single.active.shape == (T,) and single.active.all()
    assert single.separation.shape == (T,) and np.isinf(single.separation).all()
    assert single.separation_pair.shape == (T, 2) and (single.separation_pair == -1).all()
    assert single.vehicles == (single.metrics,)
    assert single.vehicle(0) is single and single.attitudes.shape == (T, 3)


@pytest.mark.parametrize("changes, status", [
    ({}, Status.REACHED),
    ({"duration": 2.0}, Status.TIMEOUT),
    ({"k": 1000.0}, Status.LEFT_WORKSPACE),
])
def test_a_run_of_one_has_the_outcome_of_its_fleet_of_one(changes, status):
    """``outcome`` of one vehicle's run is what the fleet engine gives its fleet of one
    (the body-rate law, whose runs the two engines fly alike)."""
    sc = dn.scenarios.paper().replace(law="body_rate", **changes)
    with pytest.warns() if "k" in changes else _nothing():
        one = dn.simulate(sc, refine_steps=False, locate_switches=False, progress=False)
        fleet = simulate_fleet(Scenario.of_one(sc), refine_steps=False, progress=False)
    assert one.status is status and fleet.status == (status,)
    assert one.outcome is fleet.outcome
    assert one.success == fleet.success == (status is Status.REACHED)


class _nothing:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


def test_every_status_has_an_outcome_of_a_fleet_of_one(single):
    expected = {Status.REACHED: "all_reached", Status.LEFT_GOAL: "left_goal",
                Status.COLLIDED: "collision", Status.LEFT_WORKSPACE: "collision",
                Status.STALLED: "deadlock", Status.TIMEOUT: "timeout",
                Status.DIVERGED: "diverged", Status.STEP_LIMIT: "step_limit"}
    assert set(expected) == set(Status)
    for status, outcome in expected.items():
        run = dn.Trajectory(single.t, single.states, single.commands, single.potential,
                            status=status, scenario=single.scenario)
        assert run.outcome is FleetOutcome(outcome)


def test_a_fleets_run_answers_what_one_vehicles_run_does(swap):
    """Its clearance, nearest obstacle and yaw rate at every sample: computed only when
    read, each vehicle's equal to its view's on the view's samples and to a brute-force
    distance to every sphere and the boundary."""
    assert swap.__dict__["clearance"] is None  # not computed by the run
    T, N = swap.potential.shape
    assert swap.clearance.shape == swap.nearest.shape == swap.yaw_rate.shape == (T, N)
    assert swap.nearest.dtype == np.int64 and swap.attitudes.shape == (T, N, 3)
    world = swap.scenario.world
    for i in range(N):
        view = swap.vehicle(i)
        rows = len(view.t)
        np.testing.assert_array_equal(swap.clearance[:rows, i], view.clearance)
        np.testing.assert_array_equal(swap.nearest[:rows, i], view.nearest)
        np.testing.assert_array_equal(swap.yaw_rate[:rows, i], view.yaw_rate)
        p = swap.positions[:, i]
        r = swap.scenario.vehicles[i].radius
        gaps = [np.linalg.norm(p - o.center, axis=1) - o.radius - r for o in world.obstacles]
        gaps.append(world.radius - r - np.linalg.norm(p, axis=1))
        gaps = np.stack(gaps, axis=1)
        np.testing.assert_allclose(swap.clearance[:, i], gaps.min(axis=1), rtol=0, atol=1e-12)
        nearest = gaps.argmin(axis=1)
        np.testing.assert_array_equal(swap.nearest[:, i],
                                      np.where(nearest == len(world.obstacles), -1, nearest))
        s1, c1, c2 = (np.sin(swap.states[:, i, 3]), np.cos(swap.states[:, i, 3]),
                      np.cos(swap.states[:, i, 4]))
        w2, w3 = swap.commands[:, i, 2], swap.commands[:, i, 3]
        np.testing.assert_allclose(swap.yaw_rate[:, i], -s1 * w2 + c2 * c1 * w3, atol=1e-12)


def test_one_vehicles_clearance_computed_is_the_kernels_recorded(single):
    """Left out, one vehicle's clearance and yaw rate are computed from its samples: what
    the per-run kernel recorded, to round-off."""
    bare = dn.Trajectory(single.t, single.states, single.commands, single.potential,
                         status=single.status, metrics=single.metrics,
                         scenario=single.scenario)
    np.testing.assert_allclose(bare.clearance, single.clearance, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(bare.nearest, single.nearest)
    np.testing.assert_allclose(bare.yaw_rate, single.yaw_rate, rtol=0, atol=1e-12)
    assert np.isnan(dn.Trajectory(single.t, single.states, single.commands, single.potential,
                                  status=single.status).clearance).all()  # no world


def test_the_status_must_say_what_the_samples_are(single, swap):
    with pytest.raises(DipolarNavError, match=r"^status: one vehicle's run .* takes one Status"):
        dn.Trajectory(single.t, single.states, single.commands, single.potential,
                      status=(single.status,))
    with pytest.raises(DipolarNavError, match=r"^status: a fleet's run of 3 vehicles"):
        dn.Trajectory(swap.t, swap.states, swap.commands, swap.potential,
                      status=swap.status[:2])
    with pytest.raises(DipolarNavError, match=r"^status: a fleet's run"):
        dn.Trajectory(swap.t, swap.states, swap.commands, swap.potential,
                      status=Status.TIMEOUT)
    with pytest.raises(DipolarNavError, match=r"^status: one vehicle's run"):
        dn.Trajectory(single.t, single.states, single.commands, single.potential)
    assert issubclass(DipolarNavError, ValueError)


def test_the_metrics_are_described_for_each_kind(single, swap):
    flat = dn.Trajectory.describe_metrics()
    assert single.describe_metrics() == flat and set(single.metrics) == set(flat)
    nested = swap.describe_metrics()
    assert set(nested) == {"fleet", "vehicle"}
    assert set(nested["fleet"]) <= set(swap.metrics) | {"vehicles"}
    assert set(swap.vehicles[0]) == set(nested["vehicle"])


def test_every_key_of_every_views_metrics_is_described(single, swap):
    """One vehicle's run, a fleet's, each fleet vehicle's view (of a fleet, of a fleet of
    one), every run's fleet table: each key of the metrics is described, and nothing that
    is not a key. Fails for the view's contact, end_time, min_separation, step_check and
    vehicle, which its description (one vehicle's run's) lacked."""
    one_fleet = dn.simulate(dn.scenarios.paper(), engine="fleet", duration=1.0, progress=False)
    for run in (single, swap, one_fleet):
        described = run.describe_metrics()
        if run.is_fleet:
            assert set(described["fleet"]) == set(run.metrics)
            for row in run.vehicles:
                assert set(described["vehicle"]) == set(row)
            for i in range(run.n):
                view = run.vehicle(i)
                assert set(view.describe_metrics()) == set(view.metrics), i
                assert set(described["fleet"]) == set(view.fleet_metrics)
        else:
            assert set(described) == set(run.metrics) == set(run.vehicles[0])
        assert set(swap.describe_metrics()["fleet"]) == set(run.fleet_metrics)
    for run in (single, swap, swap.vehicle(0)):
        described = run.describe_metrics()
        texts = ([*described["fleet"].values(), *described["vehicle"].values()]
                 if run.is_fleet else list(described.values()))
        assert all(isinstance(text, str) and text for text in texts)


def test_min_separations_description_says_the_value_it_has(single):
    """No other vehicle within d_s is ``inf`` in a run's metrics (null only in summary.json
    and a sweep's rows): each description of ``min_separation`` says so, one vehicle's, a
    fleet vehicle's and the fleet's. Fails with the fleet's texts, which said null."""
    apart = dn.simulate(dn.fleet.antipodal(2, 20.0, duration=0.5), progress=False)
    assert apart.metrics["min_separation"] == apart.vehicles[0]["min_separation"] == math.inf
    assert single.metrics["min_separation"] == math.inf
    described = apart.describe_metrics()
    for text in (described["fleet"]["min_separation"], described["vehicle"]["min_separation"],
                 apart.vehicle(0).describe_metrics()["min_separation"],
                 single.describe_metrics()["min_separation"]):
        assert "inf" in text and "null in summary.json" in text, text


def test_a_replaced_run_computes_what_its_kind_does_not_record_from_its_own_samples(single,
                                                                                    swap):
    """``dataclasses.replace`` passes every field, read from the run it copies: what that run
    computed from its samples (one vehicle's ``vehicles``, ``active``; a fleet's clearance)
    was carried into the copy as if given, describing the old samples and metrics. Fails
    with the computed fields taken from the caller."""
    import dataclasses

    new = {**single.metrics, "lyapunov_check": "FAILED: planted"}
    failed = dataclasses.replace(single, metrics=new)
    assert failed.vehicles == (new,) and failed.vehicles[0] is failed.metrics
    np.testing.assert_array_equal(failed.clearance, single.clearance)  # recorded: carried
    cut = dataclasses.replace(single, t=single.t[:10], states=single.states[:10],
                              commands=single.commands[:10], potential=single.potential[:10],
                              clearance=single.clearance[:10], nearest=single.nearest[:10],
                              yaw_rate=single.yaw_rate[:10])
    assert cut.active.shape == cut.separation.shape == (10,)
    assert cut.separation_pair.shape == (10, 2)
    moved = swap.states.copy()
    moved[..., :3] += 5.0
    shifted = dataclasses.replace(swap, states=moved)
    np.testing.assert_array_equal(shifted.active, swap.active)  # recorded: carried
    for i in range(swap.n):
        np.testing.assert_array_equal(shifted.clearance[:len(shifted.vehicle(i).t), i],
                                      shifted.vehicle(i).clearance)
    assert not np.array_equal(shifted.clearance, swap.clearance)


def _counted(monkeypatch, name: str) -> list:
    """The calls of ``results._trajectory.<name>`` from now on (one entry each)."""
    from dipolarnav.results import _trajectory

    calls: list = []
    function = getattr(_trajectory, name)
    monkeypatch.setattr(_trajectory, name, lambda *a: calls.append(1) or function(*a))
    return calls


def test_a_fleets_clearance_nearest_and_yaw_rate_are_computed_once(swap, monkeypatch):
    """The three come from one pass over the vehicles (``_measured``, each vehicle's): the
    first read kept only the one asked for, so reading all three (as ``dataclasses.replace``
    does) paid three passes. Fails with the other two left uncomputed."""
    import dataclasses

    calls = _counted(monkeypatch, "_measured")
    fresh = dn.Trajectory(t=swap.t, states=swap.states, commands=swap.commands,
                          potential=swap.potential, status=swap.status, metrics=swap.metrics,
                          scenario=swap.scenario, active=swap.active, vehicles=swap.vehicles,
                          separation=swap.separation, separation_pair=swap.separation_pair)
    run = dataclasses.replace(fresh)  # reads every field
    assert len(calls) == swap.n
    np.testing.assert_array_equal(run.clearance, fresh.clearance)
    assert run.nearest.dtype == np.int64 and run.yaw_rate.shape == run.clearance.shape
    assert len(calls) == 2 * swap.n  # the copy's own, once
    bare = dn.Trajectory(swap.t[:5], swap.states[:5, 0], swap.commands[:5, 0],
                         swap.potential[:5, 0], nearest=np.zeros(5, dtype=np.int32),
                         status=Status.TIMEOUT, scenario=swap.scenario.vehicle_scenario(0))
    assert bare.yaw_rate.shape == (5,) and bare.nearest.dtype == np.int32  # given: kept
    np.testing.assert_array_equal(bare.clearance, swap.vehicle(0).clearance[:5])


def test_a_fleets_separation_and_its_pair_are_computed_once(swap, monkeypatch):
    """A fleet's run built without its closest pair's gap (as one read back from its folder)
    computes the gap and the pair in one pass (``fleet_separations``): reading both pays it
    once. Fails with the other left uncomputed."""
    calls = _counted(monkeypatch, "fleet_separations")
    bare = dn.Trajectory(t=swap.t, states=swap.states, commands=swap.commands,
                         potential=swap.potential, status=swap.status, metrics=swap.metrics,
                         scenario=swap.scenario, active=swap.active, vehicles=swap.vehicles)
    np.testing.assert_array_equal(bare.separation, swap.separation)
    np.testing.assert_array_equal(bare.separation_pair, swap.separation_pair)
    assert len(calls) == 1


# -- one fleet table for every run ------------------------------------------------------------

#: What differs between one vehicle's fleet table and the fleet engine's of its fleet of one,
#: and why: the wall clock, and the engine (one vehicle's run does not record which of its
#: engines flew it: None).
_NOT_COMPARED = {"wall_time", "engine"}
#: Times, and the ratio of a step to its clearance: equal here (the body-rate law, which the
#: two engines fly bit for bit), compared to round-off.
_CLOSE = {"makespan", "sum_of_arrival_times", "min_separation_time", "jam_time",
          "max_step_to_clearance"}


def _agree(one: dict, fleet: dict, skip: set = frozenset()) -> None:
    assert list(one) == list(fleet)  # the same keys, in the same order
    for key in set(one) - _NOT_COMPARED - skip:
        a, b = one[key], fleet[key]
        if key in _CLOSE and a is not None and b is not None:
            assert a == pytest.approx(b, rel=1e-12, abs=1e-12), key
        else:
            assert a == b, (key, a, b)


@pytest.mark.parametrize("changes, status", [
    ({}, Status.REACHED),
    ({"duration": 2.0}, Status.TIMEOUT),
    ({"k": 1000.0}, Status.LEFT_WORKSPACE),
])
def test_a_run_of_one_has_the_fleet_table_of_its_fleet_of_one(changes, status):
    """``fleet_metrics`` of one vehicle's run (the per-run kernel's) is the fleet engine's
    ``metrics`` for the scenario's fleet of one: the same keys, the same counts, outcome,
    message, settings and step check (failed for the contact a step jumped into), the same
    times. Fails with a count or a fact taken from the wrong place."""
    sc = dn.scenarios.paper().replace(law="body_rate", **changes)
    with pytest.warns() if "k" in changes else _nothing():
        one = dn.simulate(sc, refine_steps=False, locate_switches=False, progress=False)
        fleet = simulate_fleet(sc, refine_steps=False, progress=False)
    assert one.status is status and fleet.status == (status,)
    table = one.fleet_metrics
    _agree(table, fleet.metrics)
    assert table["outcome"] == one.outcome.value and table["engine"] is None
    assert table["step_check"].startswith("FAILED") is (status is Status.LEFT_WORKSPACE)
    assert fleet.fleet_metrics is fleet.metrics  # a fleet's is its metrics


def test_a_stalled_run_of_one_is_a_fleet_of_one_in_deadlock():
    """A stall ends one vehicle's run: its fleet table is the deadlock the fleet engine
    gives its fleet of one with ``stop_on_deadlock``. The two stall tests differ (the
    per-run kernel's on ``log(V/(1-V))`` and progress, the fleet's on the closest approach
    to the goal, each at its own checkpoints), so when the run stopped does too: both
    after a full ``stall_window``."""
    sc = dn.load_scenario("examples/spurious_minimum.toml").replace(law="body_rate")
    one = dn.simulate(sc, refine_steps=False, locate_switches=False, progress=False)
    fleet = simulate_fleet(sc, refine_steps=False, progress=False, stop_on_deadlock=True)
    assert one.status is Status.STALLED and fleet.status == (Status.STALLED,)
    table = one.fleet_metrics
    _agree(table, fleet.metrics, skip={"jam_time", "steps", "message"})
    assert table["outcome"] == "deadlock" and table["deadlock"] and table["stalled"] == 1
    for run in (table, fleet.metrics):
        assert run["jam_time"] >= sc.stall_window
        assert run["message"].startswith(f"deadlock at t = {run['jam_time']:.2f} s")
    assert table["steps"] == one.metrics["steps"]


def test_every_status_has_the_fleet_table_of_its_outcome(single):
    """The table's ``outcome`` is ``outcome`` (the status as a fleet of one's), and its
    counts say the one vehicle's status, for every status; a run whose metrics lack the
    counts (built bare) has None there. Fails with the stall not taken as a deadlock."""
    for status in Status:
        run = dn.Trajectory(single.t, single.states, single.commands, single.potential,
                            status=status, scenario=single.scenario)
        table = run.fleet_metrics
        assert table["outcome"] == run.outcome.value, status
        assert table[status.value] == 1 and table["n"] == 1
        assert sum(table[s.value] for s in Status) == 1
        assert table["all_reached"] is (status is Status.REACHED)
        assert table["steps"] is table["step_check"] is table["makespan"] is None
    bare = dn.Trajectory(single.t, single.states, single.commands, single.potential,
                         status=single.status)
    with pytest.raises(DipolarNavError, match=r"^fleet_metrics: this run of one vehicle has "
                                              r"no scenario"):
        _ = bare.fleet_metrics


def test_one_vehicles_fleet_table_is_built_when_read(single):
    """Not at construction (a batch builds a run per vehicle), not kept: each read builds
    it from the run as it is (a copy with other metrics has their table)."""
    import dataclasses
    import pickle

    assert "fleet_metrics" not in single.__dict__
    assert single.fleet_metrics == single.fleet_metrics
    assert single.fleet_metrics is not single.fleet_metrics
    assert "fleet_metrics" not in single.__dict__
    assert set(pickle.loads(pickle.dumps(single)).__dict__) == set(single.__dict__)
    failed = dataclasses.replace(single, metrics={**single.metrics,
                                                  "max_step_to_clearance": 2.0})
    assert failed.fleet_metrics["step_check"].startswith("FAILED: a step moved a vehicle 2")
    assert single.fleet_metrics["step_check"] == "passed"


def test_a_run_of_one_whose_v_rose_has_a_failed_step_check_in_its_fleet_table():
    """Steps too coarse: one covers more than half the way left to the goal, and the
    vehicle still arrives. The run's Lyapunov check fails, so it is not trusted, and its
    fleet table must not say the check passed (it did: the fleet's rule, on the step's
    length against the room, passes, and the fleet engines do not test that)."""
    s = Scenario(dn.World(60.0), dn.Pose([-25.0, 0.0, 0.0]), dn.Pose([25.0, 0.0, 0.0]))
    run = dn.simulate(s, time_step=1.5, refine_steps=False, duration=60.0, progress=False)
    assert run.status is Status.REACHED and not run.trusted and not run.success
    assert run.metrics["lyapunov_check"].startswith("FAILED: a step moved")
    table = run.fleet_metrics
    assert table["all_reached"] and table["step_check"] == run.metrics["lyapunov_check"]


def test_a_fleet_vehicles_view_has_a_fleet_table_of_one(swap):
    """A fleet vehicle's view is one vehicle's run: its table is its own as a fleet of one,
    with the view's step check and None for the counts a view does not carry."""
    view = swap.vehicle(1)
    table = view.fleet_metrics
    assert table["n"] == 1 and table["outcome"] == view.outcome.value
    assert table["step_check"] == view.metrics["step_check"]
    assert table["steps"] is table["wall_time"] is table["max_step_to_clearance"] is None


def _stopped_beside_an_obstacle(k_u: float) -> Scenario:
    """tests/test_one_entry.py's vehicle 2 from an obstacle: ``k_u = 1e308`` diverges at
    the first step, ``1e6`` reaches guarded stepping's floor there (``step_limit``)."""
    from _worlds import PAPER_LAW

    world = dn.World(150.0, (dn.Sphere((80.0, 0, 0), 5.0),))
    up = dn.fleet.chord_attitude([0, 1.0, 0])
    return Scenario(world, dn.Pose((80.0, 8.0, 0), (0.3, 0.2, 1.2)),
                    dn.Pose((80.0, 40.0, 0), up), k_u=k_u, duration=5.0, **PAPER_LAW)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.parametrize("case", ["left_goal", "diverged", "step_limit"])
def test_the_other_statuses_have_the_fleet_table_of_their_fleet_of_one(case):
    """The statuses the test above does not fly: a vehicle that arrived and was pushed out
    (``left_goal``: its counts, makespan None, message), one that diverged and one at the
    step limit (their counts, outcome, message, step check). The two engines count a step
    that stopped a vehicle differently (the fleet's loop took it, the per-run kernel did
    not), so ``steps`` and ``refined_steps`` are not compared there; guarded stepping only
    where a status needs it (the two engines retake a step each its own way). Fails with a status's
    count or outcome taken from the wrong place."""
    if case == "left_goal":
        # tests/test_approach.py's: started inside the tolerance, flown out of it.
        sc = Scenario(start=dn.Pose([0.0, 0.45, 0.0]), world=dn.World(150.0), k=4.0,
                      k_l=0.0, stop_at_goal=False, max_speed=None, approach_rate=None,
                      position_tolerance=0.4525, duration=0.15, law="body_rate")
        skip = set()
    else:
        sc = _stopped_beside_an_obstacle(1e308 if case == "diverged" else 1e6)
        skip = {"steps", "refined_steps"}
    refine = case == "step_limit"  # guarded stepping retakes steps each its own way
    one = dn.simulate(sc, refine_steps=refine, locate_switches=False, progress=False)
    fleet = simulate_fleet(sc, refine_steps=refine, progress=False)
    assert one.status.value == case and fleet.status == (one.status,)
    table = one.fleet_metrics
    # The fleet engines do not test V's rises: a failed Lyapunov check is the table's step
    # check, where the fleet of one's says passed (the outcome says it did not succeed).
    _agree(table, fleet.metrics, skip=skip | {"step_check"})
    check = one.metrics["lyapunov_check"]
    assert table["step_check"] == (check if check.startswith("FAILED")
                                   else fleet.metrics["step_check"])
    assert table[case] == 1 and table["outcome"] == one.outcome.value
    assert table["makespan"] is table["sum_of_arrival_times"] is None


def test_a_fleet_of_ones_message_speaks_of_one_vehicle(single):
    """'all 1 vehicles reached their goals; the last at ...; no two vehicles came within
    the sensing radius' was the message of a fleet of one; now it speaks of the vehicle."""
    whole = dn.simulate(dn.scenarios.paper(), progress=False)
    assert whole.fleet_metrics["message"] == (
        f"the vehicle reached its goal at t = {whole.metrics['time_to_goal']:.2f} s; no other "
        f"vehicle")
    assert single.fleet_metrics["message"] == "timed out at t = 3.00 s; vehicles: 1 timeout; no other vehicle"
    two = dn.simulate(dn.fleet.antipodal(2, 20.0, duration=60.0), progress=False)
    assert two.metrics["message"].startswith("all 2 vehicles reached their goals; the last at")


def _flown_both_ways(case: str) -> tuple[dn.Trajectory, dn.Trajectory]:
    """One vehicle's run of a status on the per-run kernel, and its fleet of one on the
    fleet kernel (the cases of the tests above)."""
    paper = dn.scenarios.paper().replace(law="body_rate")
    refine, fleet_options = False, {}
    if case in ("reached", "timeout", "left_workspace"):
        sc = paper.replace(**{"reached": {}, "timeout": {"duration": 2.0},
                              "left_workspace": {"k": 1000.0}}[case])
    elif case == "collided":  # tests/test_simulate.py's: the first step jumps into it
        from _worlds import PAPER_LAW

        world = dn.World(50.0, [dn.Sphere((-20.0, 0.0, 0.0), 8.0)])
        sc = Scenario(world=world, start=dn.Pose((-40.0, 1.0, 0.0)), k_u=1.0, duration=50.0,
                      law="body_rate", **PAPER_LAW)
    elif case == "stalled":
        sc = dn.load_scenario("examples/spurious_minimum.toml").replace(law="body_rate")
        fleet_options = {"stop_on_deadlock": True}
    elif case == "left_goal":
        sc = Scenario(start=dn.Pose([0.0, 0.45, 0.0]), world=dn.World(150.0), k=4.0,
                      k_l=0.0, stop_at_goal=False, max_speed=None, approach_rate=None,
                      position_tolerance=0.4525, duration=0.15, law="body_rate")
    else:
        sc = _stopped_beside_an_obstacle(1e308 if case == "diverged" else 1e6)
        refine = case == "step_limit"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # k = 1000 is not certified; 1e308 overflows
        one = dn.simulate(sc, refine_steps=refine, locate_switches=False, progress=False)
        fleet = simulate_fleet(sc, refine_steps=refine, progress=False, **fleet_options)
    assert one.status.value == case and fleet.status == (one.status,)
    return one, fleet


@pytest.mark.parametrize("case", ["reached", "timeout", "left_workspace", "collided",
                                  "stalled", "left_goal", "diverged", "step_limit"])
def test_one_vehicles_row_is_a_fleet_vehicles_row(case):
    """``vehicles[0]`` of one vehicle's run is its metrics, with every key of the fleet
    engine's row of its fleet of one (what is only the per-run kernel's besides), and
    ``contact``, ``end_time`` and ``min_separation`` mean what they mean there: code written
    for a fleet's rows (``for v in run.vehicles: v["contact"]``) takes one vehicle's run.
    Fails without them (the keys), or with a contact or a stop's time left out."""
    one, fleet = _flown_both_ways(case)
    row, theirs = one.vehicles[0], fleet.vehicles[0]
    assert row is one.metrics
    assert set(theirs) <= set(row), set(theirs) - set(row)
    assert row["contact"] == theirs["contact"]
    assert row["min_separation"] == theirs["min_separation"] == math.inf
    if theirs["end_time"] is None:
        assert row["end_time"] is None
    else:  # where each engine stopped it: at its step, the fleet's inside it
        assert row["end_time"] == one.metrics["final_time"]
        assert row["end_time"] == pytest.approx(theirs["end_time"], abs=one.scenario.time_step)
    assert row["contact"] == {"left_workspace": "boundary", "collided": "obstacle 0"}.get(case)
    assert (row["end_time"] is not None) is (case in ("left_workspace", "collided", "diverged",
                                                      "step_limit"))
    for v in (*one.vehicles, *fleet.vehicles):  # code written for a fleet's rows
        assert {"contact", "end_time", "min_separation"} <= set(v)


def test_one_vehicles_row_keys_are_written_and_read_back(single, tmp_path):
    """summary.json holds them (``min_separation`` inf as null, read back as inf), the
    table prints them, and a folder written before one vehicle's metrics had them reads
    back with them, as the engine makes them. Fails with the null read back as None."""
    import json

    from dipolarnav.results._run_folder import write_run_folder

    (tmp_path / "run").mkdir()
    write_run_folder(single, tmp_path / "run", dn.scenario_to_toml(single.scenario))
    written = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert written["contact"] is written["end_time"] is written["min_separation"] is None
    back = dn.load_run(tmp_path / "run")
    assert back.metrics == single.metrics and back.metrics["min_separation"] == math.inf
    assert list(back.metrics) == list(single.metrics)
    assert "min_separation             inf" in single.table()
    for key in ("contact", "end_time", "min_separation"):
        del written[key]
    (tmp_path / "run" / "summary.json").write_text(json.dumps(written))
    old = dn.load_run(tmp_path / "run")
    assert old.metrics == single.metrics and list(old.metrics) == list(single.metrics)
