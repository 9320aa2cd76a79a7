"""The public API against adversarial values: every function and class of
``dipolarnav.__all__`` and the public functions of ``dipolarnav.fleet``, each keyword option
given one bad value at a time (huge integers, NaN, infinities, strings, arrays, ``None``,
negative numbers, a folder or a missing path where a path or anything else is expected), the
others valid. Only the project's errors may come out: a :class:`dipolarnav.DipolarNavError`
(a ``ValueError``), or a ``TypeError`` that the project raised saying what it takes (the
convention of ``tests/test_api_inputs.py``). Anything else (``OverflowError``, NumPy's "truth
value of an array is ambiguous", ``os.fspath``'s ``TypeError``, ``IsADirectoryError``...) is
a foreign exception and fails the test (issue 30).

Hypothesis draws (option, value) pairs per target, ``max_examples`` modest, so that the
whole file runs in well under a minute once the kernels are compiled.
"""

from __future__ import annotations

import math
import re
import shutil
import traceback
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import dipolarnav as dn
from dipolarnav import fleet

SRC = Path(dn.__file__).resolve().parent
PAPER = dn.scenarios.paper()
SHORT = PAPER.replace(duration=1.0)
FIELD = PAPER.field()
WORLD = dn.World(150.0)
FLEET = fleet.antipodal(2, duration=0.5)
FLEET_DATA = fleet.fleet_to_data(FLEET)
TINY_SWEEP = """\
name = "fuzz"
replicates = 2
chunk_size = 2
[set]
"simulation.duration" = 0.5
[grid]
"field.k" = [3.0, 5.0]
"""


#: Placeholders filled in per test: a folder, a missing path, a sweep folder whose commit
#: log is a folder.
DIR, MISSING, FILE_DIR = object(), object(), object()

BAD_VALUES = [10**5000, 10**20, -10**20, -1, 0, 2.5, math.nan, math.inf, -math.inf, "abc", "",
              None, True, np.array([1.0, 2.0]), np.zeros((2, 3)), np.array([]), [], {},
              object(), DIR, MISSING, FILE_DIR]


def _states(f):
    return np.array([np.concatenate([v.start.position, v.start.attitude]) for v in f.vehicles])


def _targets(folder: Path, sweep_dir: Path, run_dir: Path, table) -> dict:
    """name -> (callable, baseline keywords, options fuzzed)."""
    sweep_file = folder / "sweep.toml"
    states = _states(FLEET)
    positions = states[:, :3]
    t = {
        "simulate": (dn.simulate, dict(scenario=SHORT),
                     ["scenario", "duration", "time_step", "record_every", "locate_switches",
                      "refine_steps", "progress"]),
        "simulate_batch": (dn.simulate_batch, dict(scenarios=SHORT),
                           ["scenarios", "starts", "duration", "time_step", "record_every",
                            "locate_switches", "refine_steps", "workers", "progress", "engine"]),
        "simulate_fleet": (dn.simulate_fleet, dict(fleet=FLEET),
                           ["fleet", "duration", "time_step", "record_every",
                            "until_all_arrived", "engine", "threads", "refine_steps",
                            "stop_on_deadlock", "progress"]),
        "critical_points": (dn.critical_points, dict(field=FIELD, starts=20, max_iterations=20),
                            ["field", "starts", "seed", "max_iterations", "progress"]),
        "find_k": (dn.find_k, dict(scenario=PAPER, grid=(4.0,), starts=10, max_iterations=10),
                   ["scenario", "grid", "starts", "seed", "max_iterations", "progress"]),
        "certify_k": (dn.certify_k, dict(world=PAPER.world, goal=PAPER.goal, vehicle_radius=1.0,
                                         eps=0.1, grid=(4.0,), random_starts=10),
                      ["world", "goal", "vehicle_radius", "eps", "grid", "field_kind",
                       "random_starts", "seed"]),
        "load_results": (dn.load_results, dict(directory=sweep_dir), ["directory"]),
        "load_run": (dn.load_run, dict(directory=run_dir), ["directory"]),
        "load_scenario": (dn.load_scenario, dict(path=folder / "paper.toml"), ["path"]),
        "scenario_to_toml": (dn.scenario_to_toml, dict(scenario=PAPER), ["scenario"]),
        "run_sweep": (dn.run_sweep, dict(design_or_path=sweep_file, out_dir=folder / "new",
                                         summarize=False, progress=False),
                      ["design_or_path", "out_dir", "resume", "workers", "scheduler",
                       "local_cluster", "progress", "summarize"]),
        "summarize": (dn.summarize, dict(table=table, parameters=["field.k"]),
                      ["table", "parameters", "directory", "reproduce"]),
        "World": (dn.World, dict(radius=150.0, obstacles=()), ["radius", "obstacles"]),
        "Sphere": (dn.Sphere, dict(center=(0.0, 0.0, 0.0), radius=1.0), ["center", "radius"]),
        "Pose": (dn.Pose, dict(position=(0.0, 0.0, 0.0), attitude=(0.0, 0.0, 0.0)),
                 ["position", "attitude"]),
        "Scenario": (PAPER.replace, {}, ["world", "start", "goal", "vehicle_radius", "field_kind",
                                          "k", "eps", "k_u", "k_z", "k_phi", "law", "max_speed",
                                          "max_rates", "level_angle", "k_l", "duration",
                                          "time_step", "position_tolerance",
                                          "heading_tolerance", "stall_window",
                                          "stall_tolerance", "name", "description",
                                          "vehicles", "sensing_radius", "Y", "X",
                                          "coordination"]),
        "DipolarField": (dn.DipolarField, dict(world=PAPER.world, goal=PAPER.goal,
                                               vehicle_radius=1.0, k=4.0, eps=0.1),
                         ["world", "goal", "vehicle_radius", "k", "eps"]),
        "ClassicField": (dn.ClassicField, dict(world=PAPER.world, goal=PAPER.goal,
                                               vehicle_radius=1.0, k=4.0),
                         ["world", "goal", "vehicle_radius", "k"]),
        "DipolarController": (dn.DipolarController, dict(field=FIELD, k_u=5e-3, k_z=2e4,
                                                         k_phi=8.0),
                              ["field", "k_u", "k_z", "k_phi", "law", "max_speed", "max_rates",
                               "level_angle", "k_l"]),
        "FleetScenario": (FLEET.replace, {}, ["world", "vehicles", "k", "eps", "k_u", "k_z",
                                              "k_phi", "sensing_radius", "Y", "X",
                                              "coordination", "field_kind", "law", "max_speed",
                                              "max_rates", "level_angle", "k_l",
                                              "stall_window", "duration", "time_step",
                                              "position_tolerance", "name", "description"]),
        "Vehicle": (dn.Vehicle, dict(start=FLEET.vehicles[0].start,
                                               goal=FLEET.vehicles[0].goal),
                         ["start", "goal", "radius", "k_u", "k_z", "k_phi"]),
        "SweepDesign.from_text": (dn.SweepDesign.from_text, dict(text=TINY_SWEEP),
                                  ["text", "source", "base_dir", "base"]),
        "fleet.antipodal": (fleet.antipodal, dict(n=2, duration=0.5),
                            ["n", "rho", "layout", "world", "radius", "k", "sensing_radius"]),
        "fleet.crossing": (fleet.crossing, dict(streams=2, per_stream=1, duration=0.5),
                           ["streams", "per_stream", "rho", "spacing", "world", "radius"]),
        "fleet.random_fleet": (fleet.random_fleet, dict(seed=0, n=2, duration=0.5),
                               ["seed", "n", "min_spacing", "clearance", "min_goal_distance",
                                "radius", "elevation", "world", "workspace_radius",
                                "n_obstacles", "obstacle_radius"]),
        "fleet.chord_attitude": (fleet.chord_attitude, dict(direction=(1.0, 0.0, 0.0)),
                                 ["direction"]),
        "fleet.fleet_commands": (fleet.fleet_commands, dict(fleet=FLEET, states=states),
                                 ["fleet", "states", "active"]),
        "fleet.fleet_derivative": (fleet.fleet_derivative, dict(fleet=FLEET, states=states),
                                   ["fleet", "states", "active"]),
        "fleet.fleet_field": (fleet.fleet_field, dict(fleet=FLEET, positions=positions),
                              ["fleet", "positions", "active"]),
        "fleet.fleet_to_data": (fleet.fleet_to_data, dict(fleet=FLEET), ["fleet"]),
        "fleet.fleet_to_toml": (fleet.fleet_to_toml, dict(fleet=FLEET), ["fleet"]),
        "fleet.parse_fleet": (fleet.parse_fleet, dict(data=FLEET_DATA), ["data", "source"]),
        "fleet.parse_fleet_with_settings": (fleet.parse_fleet_with_settings,
                                            dict(data=FLEET_DATA, settings=[]),
                                            ["data", "settings", "source"]),
        "fleet.apply_fleet_overrides": (fleet.apply_fleet_overrides,
                                        dict(data=FLEET_DATA, overrides=[]),
                                        ["data", "overrides"]),
        "fleet.reference_fleet_run": (fleet.reference_fleet_run, dict(fleet=FLEET, n_steps=5),
                                      ["fleet", "n_steps", "until_all_arrived",
                                       "stop_on_deadlock"]),
        "fleet.summarize_fleets": (fleet.summarize_fleets, dict(table=table, parameters=[]),
                                   ["table", "parameters", "directory"]),
    }
    return t


# -- what counts as the project's error ---------------------------------------------------
def _raised_by_us(err: BaseException) -> bool:
    """The exception was raised by a frame of the dipolarnav package."""
    frames = traceback.extract_tb(err.__traceback__)
    return bool(frames) and Path(frames[-1].filename).resolve().is_relative_to(SRC)


def foreign(err: BaseException) -> bool:
    """An exception that is not one of the project's (see the module's docstring)."""
    if isinstance(err, dn.DipolarNavError):
        return False
    if type(err) is TypeError and _raised_by_us(err) and re.search(r"must be|takes", str(err)):
        return False
    return True


@pytest.fixture(scope="module")
def places(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fuzz")
    (folder / "sweep.toml").write_text(TINY_SWEEP)
    shutil.copy(Path(__file__).parents[1] / "examples" / "paper.toml", folder / "paper.toml")
    sweep_dir = folder / "sweep-out"
    dn.run_sweep(folder / "sweep.toml", sweep_dir, progress=False, summarize=False)
    table = dn.load_results(sweep_dir)
    run_dir = folder / "run-out"
    from dipolarnav.cli import main

    assert main(["run", str(folder / "paper.toml"), "--set", "simulation.duration=1.0",
                 "--no-figures", "--quiet", "--out", str(run_dir)]) in (0, 1)
    (folder / "a-folder").mkdir()
    (folder / "log-is-a-folder").mkdir()
    shutil.copytree(sweep_dir, folder / "log-is-a-folder", dirs_exist_ok=True)
    (folder / "log-is-a-folder" / "parts.jsonl").unlink()
    (folder / "log-is-a-folder" / "parts.jsonl").mkdir()
    return folder, sweep_dir, run_dir, table


def _fill(value, folder: Path):
    if value is DIR:
        return folder / "a-folder"
    if value is MISSING:
        return folder / "no-such-thing"
    if value is FILE_DIR:
        return folder / "log-is-a-folder"
    return value


def call_once(targets: dict, name: str, option: str, value, folder: Path):
    """Call target ``name`` with ``option`` set to ``value`` (the others valid); the foreign
    exception it raised, or ``None``."""
    function, baseline, _ = targets[name]
    kwargs = dict(baseline) | {option: _fill(value, folder)}
    if name == "run_sweep":
        out = folder / "outs"
        out.mkdir(exist_ok=True)
        kwargs.setdefault("out_dir", None)
        if option != "out_dir":
            kwargs["out_dir"] = out / f"o{len(list(out.iterdir()))}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            function(**kwargs)
        except KeyboardInterrupt:
            raise
        except BaseException as err:  # noqa: BLE001 (the point of the test)
            return err if foreign(err) else None
    return None


NAMES = ["simulate", "simulate_batch", "simulate_fleet", "critical_points", "find_k", "certify_k",
         "load_results", "load_run", "load_scenario", "scenario_to_toml", "run_sweep",
         "summarize", "World", "Sphere", "Pose", "Scenario", "DipolarField", "ClassicField",
         "DipolarController", "FleetScenario", "Vehicle", "SweepDesign.from_text",
         "fleet.antipodal", "fleet.crossing", "fleet.random_fleet", "fleet.chord_attitude",
         "fleet.fleet_commands", "fleet.fleet_derivative", "fleet.fleet_field",
         "fleet.fleet_to_data", "fleet.fleet_to_toml", "fleet.parse_fleet",
         "fleet.parse_fleet_with_settings", "fleet.apply_fleet_overrides",
         "fleet.reference_fleet_run", "fleet.summarize_fleets"]


def test_every_public_function_and_class_is_a_target():
    """A public name that is neither a target nor a result/constant type fails here, so a new
    function is fuzzed too."""
    results = {"BatchResult", "Clearance", "CriticalPoint", "CriticalPointSearch", "KSearch",
               "KCertificate",
               "Status", "SweepInterrupted", "SweepResult", "SweepSummary", "Trajectory",
               "FleetTrajectory", "DipolarNavError", "FlatFieldWarning", "FreeSpaceError",
               "ScenarioError", "json_schema", "SweepDesign",
               "FleetVehicle"}  # the old name of Vehicle, a thin alias
    modules = {"fleet", "kinematics", "laws", "scenarios", "worlds"}
    untested = [n for n in dn.__all__ if n not in NAMES and n not in results | modules]
    assert untested == []
    fleet_results = {"COORDINATIONS", "ENGINES", "FLEET_FORMAT", "FleetOutcome",
                     "FleetSweepSummary", "FleetTrajectory", "GENERATORS", "GENERATOR_FORMATS",
                     "LAYOUTS", "FleetFieldValues", "FleetReferenceRun", "FleetScenario",
                     "FleetVehicle", "simulate_fleet", "fleet_key_paths",
                     # figures of a finished run (slow; their options in test_fleet_figures)
                     "animate_fleet", "save_fleet_figures", "write_fleet_html"}
    untested = [n for n in fleet.__all__ if f"fleet.{n}" not in NAMES and n not in fleet_results]
    assert untested == []


@pytest.mark.parametrize("name", NAMES)
def test_adversarial_options_raise_only_the_projects_errors(places, name):
    folder, sweep_dir, run_dir, table = places
    targets = _targets(folder, sweep_dir, run_dir, table)
    options = targets[name][2]

    @settings(max_examples=60, deadline=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(option=st.sampled_from(options), index=st.integers(0, len(BAD_VALUES) - 1))
    def check(option, index):
        err = call_once(targets, name, option, BAD_VALUES[index], folder)
        assert err is None, (f"{name}({option}={_show(BAD_VALUES[index])}): "
                             f"{type(err).__name__}: {str(err)[:200]}")

    check()


def _show(value) -> str:
    if isinstance(value, int) and abs(value) > 10**30:
        return "<an integer of more than 30 digits>"
    if value is DIR:
        return "<a folder>"
    if value is MISSING:
        return "<a missing path>"
    if value is FILE_DIR:
        return "<a sweep folder whose parts.jsonl is a folder>"
    return repr(value)[:60]
