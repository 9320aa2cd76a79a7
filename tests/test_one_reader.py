"""One reader and one writer of scenario files, whatever way a file gives its vehicles.

A file gives one vehicle the short way (``[start]``, ``[goal]``, ``[vehicle]``) or its
vehicles listed (``[[vehicles]]``) or generated (``[fleet] generator``); one function reads
each (``parse_scenario``), one edits each by key path (``apply_overrides``,
``parse_with_settings``), one writes each (``scenario_to_data``)."""

from __future__ import annotations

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
