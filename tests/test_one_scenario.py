"""One scenario type: one vehicle is the N = 1 case of :class:`dipolarnav.Scenario`, built the
short way (``Scenario(world, start, goal)``) or with its vehicle listed; a fleet is the same
type with more vehicles, and ``FleetScenario`` / ``FleetVehicle`` are thin aliases."""

from __future__ import annotations

import dataclasses
import inspect
import pickle
import re

import numpy as np
import pytest
from _worlds import HYPOTHESIS, free_points, make_world
from hypothesis import given
from hypothesis import strategies as st

import dipolarnav as dn
from dipolarnav import Pose, Scenario, ScenarioError, Vehicle
from dipolarnav.scenarios._scenario import _SETTINGS, FLEET_AUTO_K, set_fleet_settings


def test_the_old_names_are_the_one_type():
    assert dn.FleetScenario is Scenario is dn.fleet.FleetScenario
    assert dn.FleetVehicle is Vehicle is dn.fleet.FleetVehicle
    swap = dn.fleet.antipodal(4, 30.0)
    assert type(swap) is Scenario and isinstance(dn.scenarios.paper(), dn.FleetScenario)


@HYPOTHESIS
@given(seed=st.integers(0, 2**32 - 1), radius=st.sampled_from([0.0, 0.5, 2.0]))
def test_the_short_way_is_the_vehicles_way_of_one(seed, radius):
    """Over random worlds: the two ways of writing one vehicle give one scenario (equal, the
    same hash, the same short-way attributes, the same TOML)."""
    rng = np.random.default_rng(seed)
    world = make_world(rng, 60.0, 3, max(radius, 0.5))
    start, goal = (Pose(p, tuple(rng.uniform(-1, 1, 3)))
                   for p in free_points(rng, world, max(radius, 0.5), 2))
    short = Scenario(world, start, goal, radius, k=3.0, k_u=0.01)
    listed = Scenario(world, vehicles=[Vehicle(start, goal, radius, k_u=0.01)], k=3.0)
    positional = Scenario(world, (Vehicle(start, goal, radius),), k=3.0, k_u=0.01)
    assert short == listed == positional and hash(short) == hash(listed)
    assert (short.n, short.start, short.goal, short.vehicle_radius) == (1, start, goal, radius)
    # One vehicle's own gains are the scenario's: one way to hold them.
    assert listed.k_u == 0.01 and listed.vehicles[0].k_u is None
    assert dn.scenario_to_toml(listed) == dn.scenario_to_toml(short)
    assert short.gains(0) == (0.01, short.k_z, short.k_phi)


def test_replace_takes_the_short_way_names_for_one_vehicle():
    sc = dn.scenarios.paper()
    moved = dataclasses.replace(sc, start=Pose((10.0, 0.0, 0.0)))
    assert moved.start == Pose((10.0, 0.0, 0.0)) and moved.goal == sc.goal
    assert sc.replace(vehicle_radius=2.0).vehicles[0].radius == 2.0
    with pytest.raises(ScenarioError, match=r"^vehicle_radius: must be non-negative"):
        sc.replace(vehicle_radius=-1.0)
    with pytest.raises(ScenarioError, match=r"(^|\n)start.position: \[.*\] is inside "
                                            r"world.obstacles\[0\]"):
        sc.replace(start=Pose(sc.world.obstacles[0].center))


@pytest.mark.parametrize("key, message", [
    ("start", "start: must be a Pose, got NoneType"),
    ("goal", "goal: must be a Pose, got NoneType"),
    ("vehicle_radius", "vehicle_radius: must be a number, got None")])
def test_none_given_the_short_way_is_refused_not_taken_for_keep(key, message):
    """``None`` is a value, refused in one line as before the types were one; it is not the
    "not given" of the short way, which would keep the old value silently."""
    sc = dn.scenarios.paper()
    with pytest.raises(ScenarioError, match=f"^{message}$"):
        sc.replace(**{key: None})
    with pytest.raises(ScenarioError, match=f"^{message}$"):
        Scenario(sc.world, **{"start": sc.start, key: None})
    assert Scenario(sc.world, Pose((10.0, 0.0, 0.0))).goal == Pose()  # not given: the origin


def test_a_fleet_has_no_single_start_and_says_so():
    swap = dn.fleet.antipodal(4, 30.0)
    with pytest.raises(AttributeError, match="a scenario of 4 vehicles has no single start"):
        _ = swap.start
    assert not hasattr(swap, "vehicle_radius")
    with pytest.raises(ScenarioError, match=r"^start: a scenario of 4 vehicles has no single "
                                            r"one; change vehicles\[i\] instead"):
        swap.replace(start=Pose())
    with pytest.raises(ScenarioError, match=r"^resolved_k: a scenario of 4 vehicles has one "
                                            r"per vehicle"):
        _ = swap.resolved_k
    with pytest.raises(ScenarioError, match=r"(^|\n)heading_tolerance: a fleet has none"):
        swap.replace(heading_tolerance=0.1)
    with pytest.raises(TypeError, match="unexpected keyword argument 'sensing'"):
        Scenario(swap.world, vehicles=swap.vehicles, sensing=3.0)
    with pytest.raises(TypeError, match="needs a start"):
        Scenario(swap.world)


def test_the_signature_shows_every_setting():
    parameters = inspect.signature(Scenario).parameters
    assert list(parameters)[:5] == ["world", "start", "goal", "vehicle_radius", "vehicles"]
    assert {k: parameters[k].default for k in _SETTINGS} == _SETTINGS
    # Every field but the world and the vehicles is a setting, in the same order.
    assert list(_SETTINGS) == [f.name for f in dataclasses.fields(Scenario)][2:]
    assert parameters["k"].default == "auto" and parameters["name"].default == "scenario"


def test_one_k_auto_rule_with_a_fleets_floor_for_two_or_more():
    sc = dn.scenarios.paper().replace(k="auto")
    cert = sc.k_certificate()
    assert sc.resolved_k == sc.vehicle_k(0) == cert.k
    assert list(sc.resolved_ks) == [cert.k] and not sc.raises_auto_k
    pair = Scenario(sc.world, vehicles=[Vehicle(sc.start, sc.goal),
                                        Vehicle(Pose((-9.0, 60.0, 30.0)), Pose((30.0, 0.0, 0.0)))])
    assert pair.raises_auto_k and pair.vehicle_k(0) == max(cert.k, FLEET_AUTO_K)
    assert pair.replace(coordination="none").vehicle_k(0) == cert.k


def test_a_fleet_of_one_runs_on_the_kernel_by_default_and_on_the_fleet_engine_when_named():
    one = dn.fleet.antipodal(1, 30.0, duration=3.0)
    assert one.n == 1
    traj = dn.simulate(one, progress=False)
    assert isinstance(traj, dn.Trajectory) and traj.scenario is one
    flown = dn.simulate(one, engine="fleet", progress=False)
    assert flown.is_fleet
    with pytest.raises(ScenarioError, match="heading_tolerance: a fleet has none"):
        dn.simulate(one.replace(heading_tolerance=0.1), engine="fleet")
    # The fleet's stall test has no tolerance: a given one is refused, not ignored.
    with pytest.raises(ScenarioError, match=r"^stall_tolerance: the fleet engines' stall test"):
        dn.simulate(one.replace(stall_tolerance=1e-3), engine="fleet")
    with pytest.raises(ScenarioError, match=r"^stall_tolerance: the fleet engines' stall test"):
        dn.simulate(dn.fleet.antipodal(2, 30.0, duration=0.1, stall_tolerance=1e-3))


def test_the_single_entries_refuse_a_fleet_in_one_line():
    swap = dn.fleet.antipodal(2, 30.0)
    with pytest.raises(ScenarioError, match=r"^scenarios\[0\]: a batch runs scenarios of one "
                                            r"vehicle; this one has 2"):
        dn.simulate_batch([swap])
    with pytest.raises(ScenarioError, match=r"^vehicles: simulate_batch\(\) flies one vehicle"):
        dn.simulate_batch(swap, starts=np.zeros((1, 6)))
    with pytest.raises(ScenarioError, match=r"^field\(\): a scenario of 2 vehicles"):
        swap.field()


def test_one_vehicle_is_written_the_short_way_with_a_fleets_settings_at_the_top():
    """Every scenario of one vehicle is written the short way; a fleet's settings appear only
    where they are not their defaults (so the files written before are unchanged)."""
    import tomllib

    from dipolarnav.scenarios._file import parse_scenario

    sc = dn.scenarios.paper()
    assert set_fleet_settings(sc) == {}
    text = dn.scenario_to_toml(sc)
    assert "[[vehicles]]" not in text and "sensing_radius" not in text
    wide = sc.replace(sensing_radius=30.0, X=0.25)
    assert set_fleet_settings(wide) == {"sensing_radius": 30.0, "X": 0.25} and wide.Y == 900.0
    text = dn.scenario_to_toml(wide)
    assert "[[vehicles]]" not in text and "[start]" in text
    assert "sensing_radius = 30.0\nX = 0.25\n" in text and "Y =" not in text  # Y follows d_s
    assert parse_scenario(tomllib.loads(text)) == wide
    # The fleet format has no key for one vehicle's heading or stall tolerance.
    with pytest.raises(ScenarioError, match=r"^heading_tolerance: a fleet file has no key"):
        dn.fleet.fleet_to_toml(sc.replace(heading_tolerance=0.1))


def test_pickles_of_the_two_old_types_load_as_the_one():
    """The state a pickle written before the merge holds: a single scenario's (start, goal,
    vehicle_radius; no fleet settings) and a fleet's (no heading or stall tolerance)."""
    sc = dn.scenarios.paper()
    old_single = {k: v for k, v in vars(sc).items() if k not in
                  ("vehicles", "sensing_radius", "Y", "X", "coordination")}
    old_single |= {"start": sc.start, "goal": sc.goal, "vehicle_radius": sc.vehicle_radius}
    back = object.__new__(Scenario)
    back.__setstate__(old_single)
    assert back == sc and back.Y == 400.0
    swap = dn.fleet.antipodal(3, 30.0)
    old_fleet = {k: v for k, v in vars(swap).items()
                 if k not in ("heading_tolerance", "stall_tolerance")}
    back = object.__new__(Scenario)
    back.__setstate__(old_fleet)
    assert back == swap
    assert pickle.loads(pickle.dumps(swap)) == swap


def test_a_fleet_engines_run_folder_of_one_vehicle_reads_back_as_a_fleet_run(tmp_path):
    one = dn.fleet.antipodal(1, 30.0, duration=0.5)
    run = dn.simulate(one, engine="reference")
    _ = run.to_csv(tmp_path / "trajectory.csv"), run.to_json(tmp_path / "summary.json")
    (tmp_path / "scenario.toml").write_text(dn.scenario_to_toml(one))
    again = dn.load_run(tmp_path)
    assert again.is_fleet
    np.testing.assert_array_equal(again.states, run.states)


def test_an_old_pickle_of_a_fleet_of_one_with_its_own_gains_keeps_them_as_the_scenarios():
    """A fleet of one pickled before the merge may hold its vehicle's own gains; loaded, they
    are the scenario's (what the per-run kernel and the short-way file take), as built."""
    sc = dn.scenarios.paper()
    built = Scenario(sc.world, vehicles=[Vehicle(sc.start, sc.goal, 2.0, k_u=0.02, k_phi=3.0)])
    old = {k: v for k, v in vars(built).items()
           if k not in ("heading_tolerance", "stall_tolerance")}
    old["vehicles"] = (dataclasses.replace(built.vehicles[0], k_u=0.02, k_phi=3.0),)
    old["k_u"], old["k_phi"] = 5e-3, (8.0, 8.0, 8.0)  # the fleet's defaults
    back = pickle.loads(pickle.dumps(built))
    back.__setstate__(old)
    assert back.k_u == 0.02 and back.k_phi == (3.0, 3.0, 3.0)
    assert back.vehicles[0].k_u is None and back == built
    assert dn.scenario_to_toml(back) == dn.scenario_to_toml(built)


def test_a_second_argument_with_no_vehicle_is_a_start_in_one_line():
    """``Scenario(world, (x, y, z))`` is a start that is not a Pose (one line, as before the
    merge), not a list of three vehicles that are floats; an empty list or a list holding a
    vehicle is the fleet's way."""
    w = dn.World(150.0)
    for start in ((1.0, 2.0, 3.0), [Pose(), Pose((5.0, 0.0, 0.0))], np.zeros(3)):
        with pytest.raises(ScenarioError) as err:
            Scenario(w, start)
        assert err.value.problems == [f"start: must be a Pose, got {type(start).__name__}"]
    with pytest.raises(ScenarioError, match=r"^vehicles: a scenario needs at least one vehicle$"):
        Scenario(w, [])
    with pytest.raises(ScenarioError, match=r"^vehicles\[1\]: must be a Vehicle, got int$"):
        Scenario(w, [Vehicle(Pose((5.0, 0.0, 0.0)), Pose()), 3])


def test_the_old_positional_order_of_a_fleet_says_what_to_write():
    """``FleetScenario(world, vehicles, k)`` was the old order: the third argument is now the
    short way's goal, which a scenario with its vehicles listed has none of; one line says
    so and that the settings are keywords (it said that the start is not a Pose)."""
    swap = dn.fleet.antipodal(2, 30.0)
    with pytest.raises(ScenarioError) as err:
        dn.fleet.FleetScenario(swap.world, swap.vehicles, 4.0)
    assert err.value.problems == [
        "goal: a scenario whose vehicles are listed (Scenario(world, vehicles)) has none of "
        "its own (each vehicle has its goal); its settings are keywords (k=..., name=...), got "
        "goal = 4.0"]
    with pytest.raises(ScenarioError, match=r"^vehicle_radius: .* \(each vehicle has its radius\)"):
        Scenario(swap.world, list(swap.vehicles), vehicle_radius=2.0)
    assert Scenario(swap.world, swap.vehicles, k=4.0).k == 4.0


def test_a_vehicles_scenario_of_a_bad_index_is_one_line():
    """``vehicle_scenario``, ``gains``, ``vehicle_k`` and ``k_certificate`` of an index that
    is not a vehicle: a ScenarioError (a ValueError) naming it, as ``Trajectory.vehicle``
    does (it was an IndexError, a TypeError, or for ``vehicle_k`` of a given k no error)."""
    fleet = dn.fleet.antipodal(3, 20.0)
    one = dn.scenarios.paper()
    for scenario, bad, line in ((fleet, 3, "3 is not a vehicle of this scenario of 3 (0 to 2)"),
                                (fleet, -4, "-4 is not a vehicle of this scenario of 3"),
                                (one, 1, "1 is not a vehicle of this scenario of 1 (0 to 0)"),
                                (fleet, 1.0, "an index must be an integer, got 1.0"),
                                (one, True, "an index must be an integer, got True")):
        for method in ("vehicle_scenario", "gains", "vehicle_k", "k_certificate"):
            with pytest.raises(dn.ScenarioError, match=f"^vehicle: {re.escape(line)}"):
                getattr(scenario, method)(bad)  # (vehicle_k of a given k returned it)
    assert one.vehicle_scenario(-1) is one
    assert fleet.vehicle_scenario(-1) == fleet.vehicle_scenario(2)
