"""One reader and one writer of scenario files, whatever way a file gives its vehicles.

A file gives one vehicle the short way (``[start]``, ``[goal]``, ``[vehicle]``) or its
vehicles listed (``[[vehicles]]``) or generated (``[fleet] generator``); one function reads
each (``parse_scenario``), one edits each by key path (``apply_overrides``,
``parse_with_settings``), one writes each (``scenario_to_data``)."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

import pytest

import dipolarnav as dn
from dipolarnav import ScenarioError
from dipolarnav.scenarios._file import (
    apply_overrides,
    fleet_to_data,
    is_fleet_data,
    parse_scenario,
    parse_with_settings,
    scenario_to_data,
)
from dipolarnav.scenarios._scenario import MAX_VEHICLES

ROOT = Path(__file__).resolve().parents[1]
ANTIPODAL = tomllib.loads((ROOT / "examples" / "fleet_antipodal.toml").read_text())
PAPER = scenario_to_data(dn.scenarios.paper())
TWO = {"world": {"radius": 100.0}, "vehicles": [
    {"start": {"position": [30.0, 0.0, 0.0]}, "goal": {"position": [-30.0, 0.0, 0.0]}},
    {"start": {"position": [-30.0, 10.0, 0.0]}, "goal": {"position": [30.0, 10.0, 0.0]}}]}


@pytest.mark.parametrize("data", [PAPER, TWO, ANTIPODAL], ids=["short", "listed", "generated"])
def test_one_reader_and_one_editor_take_every_way_of_giving_the_vehicles(data):
    scenario = parse_scenario(data, source="f.toml")
    assert scenario == parse_with_settings(data, [], source="f.toml")
    edited = parse_scenario(apply_overrides(data, {"field.eps": 0.2}), source="f.toml")
    assert edited.eps == 0.2 and edited == parse_with_settings(data, ["field.eps=0.2"])
    # The written scenario reads back as itself, its vehicles listed for more than one.
    written = scenario_to_data(scenario)
    assert is_fleet_data(written) == (scenario.n > 1)
    assert parse_scenario(written) == scenario
    assert dn.scenario_to_toml(scenario) == dn.scenario_to_toml(parse_scenario(written))


def test_each_way_has_its_own_key_paths():
    with pytest.raises(ScenarioError, match="vehicles\\[0\\].radius: unknown key path"):
        apply_overrides(PAPER, {"vehicles[0].radius": 2.0})
    with pytest.raises(ScenarioError, match="start.position: unknown key path of a fleet file"):
        apply_overrides(TWO, {"start.position": [0.0, 0.0, 0.0]})
    assert parse_scenario(apply_overrides(TWO, {"vehicles[1].radius": 2.0})).vehicles[1].radius \
        == 2.0


def test_a_listed_file_without_a_name_is_named_fleet():
    """As docs/architecture.md says (a scenario built in code is named "scenario", a
    generated fleet by its generator)."""
    assert parse_scenario(TWO).name == "fleet"
    assert parse_scenario({**TWO, "name": "two"}).name == "two"
    assert parse_scenario(PAPER | {"name": "p"}).name == "p"
    assert parse_scenario({"fleet": {"generator": "antipodal", "n": 3}}).name == "antipodal-3"


def test_a_generator_in_a_file_makes_at_most_what_a_scenario_holds():
    """The file's count check and the scenario's are one limit: a count beyond it is
    refused before any vehicle is made, with the file's key."""
    with pytest.raises(ScenarioError) as info:
        parse_scenario({"fleet": {"generator": "antipodal", "n": MAX_VEHICLES + 1}},
                       source="f.toml")
    assert info.value.problems == [
        f"f.toml: fleet.n: must make at most {MAX_VEHICLES:,} vehicles (each is checked and "
        f"held as a Python object), got {MAX_VEHICLES + 1}"]


def test_the_old_fleet_names_are_the_one_readers():
    assert dn.fleet.parse_fleet is parse_scenario
    assert dn.fleet.parse_fleet_with_settings is parse_with_settings
    assert dn.fleet.apply_fleet_overrides is apply_overrides
    assert dn.fleet.fleet_to_data is fleet_to_data
    assert parse_scenario(fleet_to_data(dn.scenarios.paper())) == dn.scenarios.paper()


def _edit(data, **tables):
    """A copy of ``data`` with keys of its tables replaced (``None``: removed)."""
    out = {k: dict(v) if isinstance(v, dict) else v for k, v in data.items()}
    for table, keys in tables.items():
        for key, value in keys.items():
            if value is None:
                out[table].pop(key, None)
            else:
                out.setdefault(table, {})[key] = value
    return out


K_BAD = "f.toml: field.k: must be positive, got -1"
IN_OBSTACLE = ("f.toml: start.position: [-33.0, 91.0, 23.0] is inside world.obstacles[0] for a "
               "vehicle of radius 1 (clearance -11); it must be in free space")
HEADING = "f.toml: simulation.heading_tolerance_deg: must be positive, got 0"
RADIANS = ("f.toml: start.attitude: [0.0, 0.0, 100.0] has an angle beyond 4 pi radians; if "
           "these are degrees, write attitude_deg")


@pytest.mark.parametrize("edits, lines", [
    (dict(simulation={"heading_tolerance_deg": 0.0}, field={"k": -1.0}), [HEADING, K_BAD]),
    (dict(simulation={"heading_tolerance_deg": 0.0},
          start={"position": [-33.0, 91.0, 23.0]}), [HEADING, IN_OBSTACLE]),
    (dict(start={"attitude": [0.0, 0.0, 100.0], "attitude_deg": None}, field={"k": -1.0}),
     [RADIANS, K_BAD]),
    (dict(vehicle={"radius": -1.0}, field={"k": -1.0}),
     ["f.toml: vehicle.radius: must be non-negative, got -1", K_BAD]),
    (dict(vehicle={"radius": -1.0}, simulation={"heading_tolerance_deg": 0.0}),
     [HEADING, "f.toml: vehicle.radius: must be non-negative, got -1"]),
], ids=["heading", "heading-obstacle", "radians", "vehicle-radius", "vehicle-radius-heading"])
def test_the_short_ways_own_rules_do_not_hide_the_scenarios_lines(edits, lines):
    """A heading tolerance not above 0, an angle beyond 4 pi radians and a vehicle radius
    below 0 (in a valid world) leave a scenario that can still be checked: its own lines
    follow, as before the one reader (every line of a bad file at once)."""
    with pytest.raises(ScenarioError) as info:
        parse_scenario(_edit(PAPER, **edits), source="f.toml")
    assert info.value.problems == lines
    settings = [f"{table}.{key}={dn.scenarios._format._value(value)}"
                for table, keys in edits.items() for key, value in keys.items()
                if value is not None]
    data = _edit(PAPER, **{t: {k: None for k, v in keys.items() if v is None}
                           for t, keys in edits.items()})
    with pytest.raises(ScenarioError) as info:
        parse_with_settings(data, settings, source="f.toml")
    assert info.value.problems == [p.replace("f.toml: ", "--set ", 1) for p in lines]


def test_a_listed_vehicles_angle_beyond_4_pi_stops_the_reading_as_before():
    """A listed vehicle with a problem is not built (no Vehicle to check the fleet with)."""
    bad = {**TWO, "field": {"k": -1.0}, "vehicles": [
        {**TWO["vehicles"][0], "start": {"position": [30.0, 0.0, 0.0],
                                         "attitude": [0.0, 0.0, 100.0]}}, TWO["vehicles"][1]]}
    with pytest.raises(ScenarioError) as info:
        parse_scenario(bad, source="f.toml")
    assert info.value.problems == [RADIANS.replace("start.", "vehicles[0].start.")]


def test_the_old_fleet_names_keep_their_default_source():
    """Without a source, a listed or generated file's lines start ``fleet:`` (the old
    ``parse_fleet``'s and ``parse_fleet_with_settings``' default), one vehicle's
    ``scenario:``."""
    listed = {**TWO, "sensing_radius": -1.0}
    short = _edit(PAPER, field={"k": -1.0})
    for parse in (dn.fleet.parse_fleet, lambda data: parse_with_settings(data, [])):
        with pytest.raises(ScenarioError) as info:
            parse(listed)
        assert info.value.problems[0].startswith("fleet: sensing_radius: ")
        with pytest.raises(ScenarioError) as info:
            parse(short)
        assert info.value.problems == ["scenario: field.k: must be positive, got -1"]
    with pytest.raises(ScenarioError) as info:
        parse_with_settings(TWO, ["sensing_radius=-1"])
    assert info.value.problems[0].startswith("--set sensing_radius: ")


def test_a_heading_tolerance_reads_back_exactly():
    """The short way writes the tolerance in degrees where they read back to the same
    radians, else in radians (``0.1`` rad came back as ``0.10000000000000002`` through its
    degrees); a tolerance given in degrees is written as given."""
    import dataclasses
    import math
    import random

    paper = dn.scenarios.paper()
    rng = random.Random(1)
    for h in [0.1, 0.2, 0.3, math.radians(30.0), *(rng.uniform(1e-6, 3.0) for _ in range(2000))]:
        s = dataclasses.replace(paper, heading_tolerance=h)
        assert parse_scenario(scenario_to_data(s)) == s, h
    for deg in (10.0, 2.5, 45.0):
        s = dataclasses.replace(paper, heading_tolerance=math.radians(deg))
        assert scenario_to_data(s)["simulation"]["heading_tolerance_deg"] == deg
    simulation = scenario_to_data(dataclasses.replace(paper, heading_tolerance=0.1))["simulation"]
    assert simulation["heading_tolerance"] == 0.1 and "heading_tolerance_deg" not in simulation
    with pytest.raises(ScenarioError, match="heading_tolerance_deg: given together with"):
        parse_scenario(apply_overrides(PAPER, {"simulation.heading_tolerance": 0.1})
                       | {"simulation": {**PAPER["simulation"], "heading_tolerance": 0.1,
                                         "heading_tolerance_deg": 5.0}})
    # Setting one by key path removes the other.
    one = apply_overrides(scenario_to_data(dataclasses.replace(paper, heading_tolerance=0.1)),
                          {"simulation.heading_tolerance_deg": 5.0})
    assert parse_scenario(one).heading_tolerance == math.radians(5.0)


@pytest.mark.parametrize("pose", ["start", "goal"])
def test_one_listed_vehicle_outside_free_space_is_named_by_its_files_key(pose):
    """A file that lists one vehicle names it ``vehicles[0]``, as a file of more does, and a
    ``--set`` that put it there is named (the scenario's line names one vehicle the short
    way, ``start.position``, a key that such a file refuses)."""
    one = {"world": {"radius": 60.0, "obstacles": [{"center": [0.0, 5.0, 0.0], "radius": 6.0}]},
           "vehicles": [{"start": {"position": [-25.0, 0.0, 0.0]},
                         "goal": {"position": [25.0, 0.0, 0.0]}}]}
    inside = f"{pose}.position: [0.0, 3.0, 0.0] is inside world.obstacles[0]"
    edited = {**one, "vehicles": [{**one["vehicles"][0], pose: {"position": [0.0, 3.0, 0.0]}}]}
    with pytest.raises(ScenarioError) as err:
        parse_scenario(edited, source="one.toml")
    assert [p.partition(" for ")[0] for p in err.value.problems] == [
        f"one.toml: vehicles[0].{inside}"]
    with pytest.raises(ScenarioError) as err:
        parse_with_settings(one, [f"vehicles[0].{pose}.position=[0,3,0]"], source="one.toml")
    assert [p.partition(" for ")[0] for p in err.value.problems] == [
        f"--set vehicles[0].{inside}"]
    short = {"world": one["world"], "start": {"position": [-25.0, 0.0, 0.0]},
             "goal": {"position": [25.0, 0.0, 0.0]}, pose: {"position": [0.0, 3.0, 0.0]}}
    with pytest.raises(ScenarioError, match="^" + re.escape(f"short.toml: {inside}")):
        parse_scenario(short, source="short.toml")  # the short way's key, as before


def test_a_bound_given_where_the_other_form_has_it_says_where_it_goes():
    """One vehicle's ``max_speed`` and ``max_rates`` sit in ``[vehicle]``, a fleet's in
    ``[controller]``: each form's line for the other's place says where they go (the listed
    form's spoke of the radius only, the short way's of nothing)."""
    for key in ("max_speed", "max_rates"):
        short = {"world": {"radius": 60.0}, "start": {"position": [-25.0, 0.0, 0.0]},
                 "controller": {key: 3.0}}
        with pytest.raises(ScenarioError) as err:
            parse_scenario(short, source="s.toml")
        assert err.value.problems == [
            f"s.toml: controller.{key}: unknown key (allowed here: approach_rate, k_l, k_phi, "
            f"k_u, k_z, law, level_angle); one vehicle written the short way has it as "
            f"vehicle.{key}"]
        listed = {**TWO, "vehicle": {key: 3.0}}
        with pytest.raises(ScenarioError) as err:
            parse_scenario(listed, source="l.toml")
        assert err.value.problems == [
            "l.toml: vehicle: not a key of a fleet file: each vehicle's radius goes in its "
            "[[vehicles]] table (vehicles[i].radius), the bounds max_speed and max_rates in "
            "[controller]"]


def _problem(data, settings=None, source="f.toml") -> str:
    """The one line a file (or its --set) gets."""
    with pytest.raises(ScenarioError) as err:
        if settings is None:
            parse_scenario(data, source=source)
        else:
            parse_with_settings(data, settings, source=source)
    (problem,) = err.value.problems
    return problem


def test_a_key_in_the_other_forms_vehicle_table_says_where_it_goes():
    """A listed vehicle's own gains (vehicles[i].k_u) have no place in one vehicle's
    [vehicle] table, nor a vehicle's bounds (the short way's vehicle.max_speed) in a listed
    vehicle's: each line says where the key goes, as the bounds' lines do for [controller].
    Without the hints derived from KEYS the lines said only which keys are allowed there."""
    short = {"world": {"radius": 60.0}, "start": {"position": [-25.0, 0.0, 0.0]}}
    for key in ("k_u", "k_z", "k_phi"):
        hint = (f"; every vehicle's is controller.{key} (only a listed vehicle sets its own: "
                f"vehicles[i].{key})")
        assert _problem({**short, "vehicle": {key: 1.0}}, source="s.toml") == (
            f"s.toml: vehicle.{key}: unknown key (allowed here: max_rates, max_speed, "
            f"radius){hint}")
        for data in (short, TWO):  # --set: a fleet file has no [vehicle] either
            line = _problem(data, [f"vehicle.{key}=1.0"])
            assert line.startswith(f"--set vehicle.{key}: unknown key path") and \
                line.endswith(hint), line
    for key in ("max_speed", "max_rates"):
        hint = f"; every vehicle's is controller.{key} (a listed vehicle has no {key} of its own)"
        listed = {**TWO, "vehicles": [{**TWO["vehicles"][0], key: 3.0}, TWO["vehicles"][1]]}
        assert _problem(listed, source="l.toml") == (
            f"l.toml: vehicles[0].{key}: unknown key (allowed here: goal, k_phi, k_u, k_z, "
            f"radius, start){hint}")
        line = _problem(TWO, [f"vehicles[1].{key}=3.0"])
        assert line.startswith(f"--set vehicles[1].{key}: unknown key path") and \
            line.endswith(hint), line
        for data in (TWO, ANTIPODAL):  # the short way's place, on a fleet file
            line = _problem(data, [f"vehicle.{key}=3.0"])
            assert line.startswith(f"--set vehicle.{key}: unknown key path of a fleet file") \
                and line.endswith(f"; a file that lists or generates its vehicles has it as "
                                  f"controller.{key}"), line
