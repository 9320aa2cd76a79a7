"""One format: a single vehicle's file is a fleet file of one vehicle written the short way.

Every key of a scenario file is one entry of ``scenarios/_format.KEYS``, which says where each
form has it: one vehicle written the short way, or vehicles listed or generated. The forms'
tables (``FORMAT``, ``FLEET_FORMAT``, ``VEHICLE_FORMAT``, ``POSE_FORMATS``), the Scenario
attribute of each key (``file_keys``) and the hint for a bound given where the other form
keeps it (``_ELSEWHERE``) are views of it; the text written is the same as before."""

from __future__ import annotations

import hashlib
import math

import pytest

import dipolarnav as dn
from dipolarnav import ScenarioError, fleet
from dipolarnav.scenarios import _format
from dipolarnav.scenarios._file import LISTED, SHORT, parse_scenario
from dipolarnav.scenarios._format import (
    _ELSEWHERE,
    _REQUIRED,
    FLEET_FORMAT,
    FORMAT,
    KEYS,
    POSE_FORMATS,
    VEHICLE_FORMAT,
    file_keys,
)

TWO = {"world": {"radius": 100.0}, "vehicles": [
    {"start": {"position": [30.0, 0.0, 0.0]}, "goal": {"position": [-30.0, 0.0, 0.0]}},
    {"start": {"position": [-30.0, 10.0, 0.0]}, "goal": {"position": [30.0, 10.0, 0.0]}}]}


def _short_paths() -> dict[str, object]:
    return {f"{t}.{k}" if t else k: spec for t, keys in FORMAT.items() for k, spec in keys.items()}


def _listed_paths() -> dict[str, object]:
    paths = {f"{t}.{k}" if t else k: spec for t, keys in FLEET_FORMAT.items()
             for k, spec in keys.items()}
    paths |= {f"vehicles[i].{k}": spec for k, spec in VEHICLE_FORMAT.items()}
    paths |= {f"vehicles[i].{pose}.{k}": spec for pose, keys in POSE_FORMATS.items()
              for k, spec in keys.items()}
    return paths


def test_each_forms_tables_are_a_view_of_the_one_table():
    """Every key of either form is an entry's, and a key both forms have in the same table
    is one object (one description), its default apart only where the entry says so."""
    for form, paths in (("short", _short_paths()), ("listed", _listed_paths())):
        placed = {f"{e.table(form)}.{e.name}".lstrip("."): e for e in KEYS
                  if e.table(form) is not None}
        assert len(placed) == sum(e.table(form) is not None for e in KEYS), form  # no clash
        assert set(placed) == set(paths), form
        for path, spec in paths.items():
            assert spec == placed[path].spec(form), path
    short, listed = _short_paths(), _listed_paths()
    for path in set(short) & set(listed):
        if path == "name":  # the listed form's default name is "fleet"
            assert short[path].default == "scenario" and listed[path].default == "fleet"
            assert short[path].doc == listed[path].doc
        else:
            assert short[path] is listed[path], path
    # The listed vehicles' goal needs its position; the short way's goal is the origin.
    assert FORMAT["goal"]["position"].default == [0.0, 0.0, 0.0]
    assert POSE_FORMATS["goal"]["position"].default is _REQUIRED
    assert FORMAT["goal"]["position"].doc == POSE_FORMATS["goal"]["position"].doc


def test_which_form_has_which_key_is_the_tables_data():
    """The keys one form has and the other has not, and those that sit elsewhere."""
    only = {form: sorted(f"{e.table(form)}.{e.name}" for e in KEYS
                         if e.table(form) is not None
                         and e.table("listed" if form == "short" else "short") is None)
            for form in ("short", "listed")}
    assert only == {
        # One vehicle's arrival heading and stall tolerance: the fleet engines have neither.
        "short": ["simulation.heading_tolerance", "simulation.heading_tolerance_deg",
                  "simulation.stall_tolerance"],
        # A listed vehicle's own gains (one vehicle's are [controller]'s).
        "listed": ["vehicles[i].k_phi", "vehicles[i].k_u", "vehicles[i].k_z"]}
    moved = sorted((f"{e.short}.{e.name}", f"{e.listed}.{e.name}") for e in KEYS
                   if None not in (e.short, e.listed) and e.short != e.listed)
    assert moved == [
        ("goal.attitude", "vehicles[i].goal.attitude"),
        ("goal.attitude_deg", "vehicles[i].goal.attitude_deg"),
        ("goal.position", "vehicles[i].goal.position"),
        ("start.attitude", "vehicles[i].start.attitude"),
        ("start.attitude_deg", "vehicles[i].start.attitude_deg"),
        ("start.position", "vehicles[i].start.position"),
        ("vehicle.max_rates", "controller.max_rates"),
        ("vehicle.max_speed", "controller.max_speed"),
        ("vehicle.radius", "vehicles[i].radius")]
    # The hint for a bound given where the other form keeps it is that data.
    assert _ELSEWHERE == {"controller.max_speed": "vehicle.max_speed",
                          "controller.max_rates": "vehicle.max_rates"}
    # The tables come in the order the files have always been written in.
    assert list(FORMAT) == ["", "world", "vehicle", "start", "goal", "field", "controller",
                            "simulation"]
    assert list(FLEET_FORMAT) == ["", "world", "field", "controller", "simulation"]
    assert list(FLEET_FORMAT["controller"]) == ["k_u", "k_z", "k_phi", "law", "level_angle",
                                                "k_l", "max_speed", "approach_rate",
                                                "max_rates"]


def test_the_scenario_attributes_of_the_keys_are_the_tables_too():
    """The file's key path of each Scenario attribute, as the two forms spelled it by hand."""
    shared = {"k": "field.k", "eps": "field.eps", "field_kind": "field.kind",
              "k_u": "controller.k_u", "k_z": "controller.k_z", "k_phi": "controller.k_phi",
              "law": "controller.law", "level_angle": "controller.level_angle",
              "k_l": "controller.k_l", "approach_rate": "controller.approach_rate",
              "stop_at_goal": "simulation.stop_at_goal", "duration": "simulation.duration",
              "time_step": "simulation.time_step",
              "position_tolerance": "simulation.position_tolerance",
              "stall_window": "simulation.stall_window"}
    assert file_keys("short") == SHORT.file_keys == shared | {
        "vehicle_radius": "vehicle.radius", "max_speed": "vehicle.max_speed",
        "max_rates": "vehicle.max_rates", "heading_tolerance": "simulation.heading_tolerance",
        "heading_tolerance_deg": "simulation.heading_tolerance_deg",
        "stall_tolerance": "simulation.stall_tolerance"}
    assert file_keys("listed") == LISTED.file_keys == shared | {
        "max_speed": "controller.max_speed", "max_rates": "controller.max_rates"}


@pytest.mark.parametrize("key", ["heading_tolerance", "heading_tolerance_deg", "stall_tolerance"])
def test_a_listed_file_given_one_vehicles_key_says_only_the_short_way_has_it(key):
    with pytest.raises(ScenarioError) as err:
        parse_scenario({**TWO, "simulation": {key: 1.0}}, source="l.toml")
    assert err.value.problems == [
        f"l.toml: simulation.{key}: unknown key (allowed here: duration, position_tolerance, "
        f"stall_window, stop_at_goal, time_step); only one vehicle written the short way has "
        f"it (the fleet engines do not use it)"]
    # The short way reads it.
    short = {"world": {"radius": 60.0}, "start": {"position": [-25.0, 0.0, 0.0]},
             "simulation": {key: 1.0}}
    assert parse_scenario(short).n == 1


def _paper(**changes):
    return dn.scenarios.paper().replace(**changes)


# The texts the writer gave before the format was one table (sha256, first 16 digits): a
# sweep folder knows its scenario by its text, so a change here is a change of format.
_WRITTEN = {
    "paper": (lambda: _paper(), "8da518693e788541"),
    "bounds": (lambda: _paper(max_speed=30.0, max_rates=(1.0, 2.0, 3.0), law="body_rate",
                              level_angle=0.2, k_l=0.1, approach_rate=0.3), "207ae294dc572803"),
    "heading": (lambda: _paper(heading_tolerance=math.radians(5.0), stop_at_goal=False,
                               stall_window=0.0, stall_tolerance=1e-4), "67ccc7128d5c932f"),
    "fleet settings": (lambda: _paper(sensing_radius=12.0, Y=3.0, X=0.3, coordination="none",
                                      field_kind="classic", k="auto"), "c7086c33e8b93f41"),
    "antipodal": (lambda: fleet.antipodal(3, 40.0, layout="circle", coordination="none",
                                          field_kind="classic", Y=10.0, max_speed=None),
                  "cefd2e4aa007e83d"),
    "random": (lambda: fleet.random_fleet(2, 7, law="body_rate", max_rates=2.0, max_speed=40.0,
                                          k_l=0.1, level_angle=0.2, stall_window=0.0,
                                          description="d", approach_rate=0.5),
               "3b1e198131125de5"),
    "antipodal of one": (lambda: fleet.antipodal(1), "64df7c77ae153f7a"),
}


@pytest.mark.parametrize("name", list(_WRITTEN))
def test_the_text_written_is_the_same_as_before(name):
    make, digest = _WRITTEN[name]
    assert hashlib.sha256(dn.scenario_to_toml(make()).encode()).hexdigest()[:16] == digest


def test_bounds_of_a_fleet_listed_are_written_in_controller():
    text = dn.scenarios._file.fleet_to_toml(_WRITTEN["bounds"][0]())
    assert hashlib.sha256(text.encode()).hexdigest()[:16] == "c48c4d12fa7c428c"
    assert "[vehicle]" not in text and "max_speed = 30.0" in text.split("[controller]")[1]
    assert _format.FLEET_FORMAT["controller"]["max_speed"] is FORMAT["vehicle"]["max_speed"]


def test_a_key_path_of_the_other_form_says_where_this_form_has_it():
    """``--set`` (and a sweep's grid) take the same hint from the table as a file does."""
    from dipolarnav.scenarios._file import check_key_path

    with pytest.raises(ScenarioError) as err:
        check_key_path("controller.max_speed")
    assert str(err.value).startswith("controller.max_speed: unknown key path (key paths are ")
    assert str(err.value).endswith("); one vehicle written the short way has it as "
                                   "vehicle.max_speed")
    check_key_path("controller.max_speed", listed=True)
    with pytest.raises(ScenarioError) as err:
        check_key_path("simulation.stall_tolerance", listed=True)
    assert str(err.value).endswith("); only one vehicle written the short way has it (the "
                                   "fleet engines do not use it)")
    with pytest.raises(ScenarioError) as err:
        check_key_path("field.zeta", listed=True)
    assert str(err.value).endswith(")")  # no hint for a key neither form has


def test_the_auto_k_text_is_right_for_a_fleet_too():
    """``field.k = "auto"`` is one description for both forms: a coordinated fleet of two or
    more flies at least FLEET_AUTO_K, and a vehicle none of whose grid is certified the
    grid's largest (``Scenario.vehicle_k``), so the text says both."""
    from dipolarnav.scenarios._scenario import FLEET_AUTO_K

    doc = FLEET_FORMAT["field"]["k"].doc
    assert FORMAT["field"]["k"] is FLEET_FORMAT["field"]["k"]
    assert f"at least {FLEET_AUTO_K:g} in a coordinated fleet of two or more" in doc
    assert "the grid's largest if none is" in doc
    two = parse_scenario({**TWO, "field": {"k": "auto"}})
    assert two.raises_auto_k and two.resolved_ks.min() >= FLEET_AUTO_K
