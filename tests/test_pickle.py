"""Pickles name the public classes by their public paths (``dipolarnav.Scenario``, not
``dipolarnav.scenarios._scenario.Scenario``; dipolarnav._public), so a class moved between
private modules still unpickles: every exported class is published, an instance of each
pickles with public paths only and round-trips, and a fresh interpreter loads the pickles."""

from __future__ import annotations

import io
import math
import pickle
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import dipolarnav as dn
from dipolarnav import fleet
from dipolarnav._public import HOMES

ROOT = Path(__file__).resolve().parents[1]
NAMESPACES = (dn, fleet)


def exported_classes() -> dict[str, type]:
    """``{public path: class}`` of every class the public namespaces export (a class
    exported by both is ``dipolarnav``'s)."""
    out = {}
    for namespace in NAMESPACES:
        for name in namespace.__all__:
            if name in getattr(namespace, "_ALIASES", ()):  # an old name (FleetScenario)
                continue
            cls = getattr(namespace, name)
            if isinstance(cls, type) and cls.__module__.startswith("dipolarnav") \
                    and cls not in out.values():
                out[f"{namespace.__name__}.{name}"] = cls
    return out


def test_every_exported_class_names_its_public_namespace():
    """Fails for a class left with its private module as ``__module__`` (pickle would
    record the private path), or one whose public path does not find it."""
    classes = exported_classes()
    assert len(classes) == 28  # 25 of dipolarnav, 3 more of dipolarnav.fleet
    for path, cls in classes.items():
        assert f"{cls.__module__}.{cls.__qualname__}" == path
        assert getattr(sys.modules[cls.__module__], cls.__qualname__) is cls
        # Its defining module still holds it, and lists it for doctest (its examples run).
        home = sys.modules[HOMES[cls]]
        assert "._" in HOMES[cls] and getattr(home, cls.__name__) is cls
        assert home.__test__[cls.__name__] is cls
    assert repr(dn.Scenario) == "<class 'dipolarnav.Scenario'>"
    assert repr(dn.Status.REACHED) == "<Status.REACHED: 'reached'>"
    assert repr(fleet.FleetOutcome) == "<enum 'FleetOutcome'>"
    assert fleet.FleetOutcome.__module__ == "dipolarnav.fleet"


SWEEP = """\
name = "tiny"
scenario = "paper"
seed = 3
replicates = 2
chunk_size = 2

[set]
"simulation.duration" = 1.0
"""

FLEET_SWEEP = """\
name = "tiny-fleets"
scenario = "fleet.toml"
replicates = 2
chunk_size = 2

[grid]
coordination = ["decentralized", "none"]
"""


@pytest.fixture(scope="module")
def instances(tmp_path_factory) -> dict[str, object]:
    """An instance of every exported class (an enum: one of its members)."""
    sc = dn.scenarios.paper()
    swap = fleet.antipodal(2, 20.0, duration=0.2)
    search = dn.critical_points(sc, starts=20)
    folder = tmp_path_factory.mktemp("sweeps")
    design = dn.SweepDesign.from_text(SWEEP, source="sweep.toml", base_dir=folder)
    result = dn.run_sweep(design, folder / "one", progress=False)
    (folder / "fleet.toml").write_text(dn.scenario_to_toml(swap))
    fleet_design = dn.SweepDesign.from_text(FLEET_SWEEP, source="sweep.toml", base_dir=folder)
    dn.run_sweep(fleet_design, folder / "fleets", progress=False)
    objects = [
        sc, sc.world, sc.goal, sc.world.obstacles[0], sc.world.clearance([0.0, 0.0, 0.0], 1.0),
        sc.field(), sc.replace(field_kind="classic").field(), sc.controller(),
        search, search.points[0], dn.find_k(sc, grid=[4.0], starts=20),
        dn.certify_k(sc.world, sc.goal, sc.vehicle_radius, sc.eps, grid=[4.0]),
        dn.simulate(sc, duration=0.5), dn.Status.REACHED,
        dn.simulate_batch([sc], duration=0.1, progress=False),
        dn.DipolarNavError("bad"), dn.FreeSpaceError("inside obstacle 0"),
        dn.ScenarioError(["a: bad", "b: worse"]), dn.FlatFieldWarning("flat"),
        design, result, dn.SweepInterrupted(result, "dipolarnav sweep --resume x"),
        dn.summarize(dn.load_results(folder / "one"), []),
        swap, swap.vehicles[0], dn.simulate(swap, engine="reference"),
        fleet.FleetOutcome.ALL_REACHED,
        fleet.fleet_field(swap, [v.start.position for v in swap.vehicles]),
        fleet.reference_fleet_run(swap),
        dn.summarize(dn.load_results(folder / "fleets"), ["coordination"]),
    ]
    # One result type: a fleet's run is a Trajectory too, kept beside one vehicle's.
    fleet_run = objects.pop(objects.index(swap) + 2)
    out = {f"{type(o).__module__}.{type(o).__qualname__}": o for o in objects}
    out[FLEET_RUN] = fleet_run
    assert out[FLEET_RUN].is_fleet and not out["dipolarnav.Trajectory"].is_fleet
    return out


#: The key of a fleet's run among the instances (its class is dipolarnav.Trajectory).
FLEET_RUN = "dipolarnav.Trajectory[fleet]"


#: The classes whose ``==`` compares values (the others': identity, or their parts').
BY_VALUE = ("dipolarnav.Scenario", "dipolarnav.World", "dipolarnav.Pose", "dipolarnav.Sphere",
            "dipolarnav.Vehicle", "dipolarnav.Status",
            "dipolarnav.fleet.FleetOutcome")


def same(a, b) -> bool:
    """The same state: the same types, arrays equal elementwise (NaN equal to NaN), objects
    by their attributes (pickling again is no test: the arrays' dtypes, one object before,
    come back as one each)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind in "fc")
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(map(same, a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same(a[k], b[k]) for k in a)
    if isinstance(a, float):
        return a == b or (math.isnan(a) and math.isnan(b))
    if hasattr(a, "__dict__") and not isinstance(a, type):
        return same(vars(a), vars(b)) and (not isinstance(a, BaseException)
                                           or same(a.args, b.args))
    equal = a == b
    return equal if isinstance(equal, bool) else bool(np.all(equal))


class _Recorder(pickle.Unpickler):
    """Unpickles and records the ``module.name`` of every global the pickle names."""

    def __init__(self, data: bytes):
        super().__init__(io.BytesIO(data))
        self.paths: set[str] = set()

    def find_class(self, module: str, name: str):
        self.paths.add(f"{module}.{name}")
        return super().find_class(module, name)


def test_each_class_pickles_by_public_paths_and_round_trips(instances):
    # one instance of each exported class, and a fleet's run
    assert set(instances) == {*exported_classes(), FLEET_RUN}
    for key, obj in instances.items():
        path = key.split("[")[0]
        data = pickle.dumps(obj)
        recorder = _Recorder(data)
        back = recorder.load()
        assert path in recorder.paths
        ours = {p for p in recorder.paths if p.split(".")[0] == "dipolarnav"}
        # Nothing of ours by a private path, the classes inside the object's included.
        assert all(p.startswith(("dipolarnav.fleet.", "dipolarnav.")) and "._" not in p
                   and p.count(".") <= (2 if p.startswith("dipolarnav.fleet.") else 1)
                   for p in ours), (path, ours)
        assert type(back) is type(obj)
        assert same(back, obj), path
        if isinstance(obj, BaseException):
            assert back.args == obj.args and str(back) == str(obj)
        elif path in BY_VALUE:
            assert back == obj and hash(back) == hash(obj), path
    assert instances["dipolarnav.ScenarioError"].problems == \
        pickle.loads(pickle.dumps(instances["dipolarnav.ScenarioError"])).problems


def test_a_fresh_interpreter_unpickles_the_public_paths(instances, tmp_path):
    """Loading imports the package from its top (``dipolarnav``, then what it imports): no
    circle, and nothing imported before."""
    path = tmp_path / "objects.pickle"
    names = ["dipolarnav.Scenario", "dipolarnav.Trajectory", FLEET_RUN,
             "dipolarnav.fleet.FleetOutcome", "dipolarnav.SweepSummary"]
    path.write_bytes(pickle.dumps([instances[n] for n in names]))
    code = ("import pickle, sys; assert 'dipolarnav' not in sys.modules; "
            f"objs = pickle.load(open({str(path)!r}, 'rb')); "
            "print(' '.join(f'{type(o).__module__}.{type(o).__qualname__}' for o in objs)); "
            "print(objs[1].status.value, objs[0].name)")
    env_path = str(ROOT / "src")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env={**_env(), "PYTHONPATH": env_path}, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.splitlines() == [" ".join(n.split("[")[0] for n in names),
                                        f"{instances[names[1]].status.value} "
                                        f"{instances[names[0]].name}"]


def _env() -> dict[str, str]:
    import os

    return dict(os.environ)


def test_a_pickle_survives_its_class_leaving_its_private_module(instances, monkeypatch):
    """What a private move does to an old pickle, played out: the classes are gone from the
    modules that defined them, and the pickles load all the same."""
    data = {path: pickle.dumps(obj) for path, obj in instances.items()}
    for cls in exported_classes().values():
        monkeypatch.delattr(sys.modules[HOMES[cls]], cls.__name__)
    for path, blob in data.items():
        assert type(pickle.loads(blob)) is type(instances[path]), path


def _old_pickle(monkeypatch, module: str, name: str, state: dict) -> bytes:
    """A pickle as an earlier version wrote it: the class ``module.name`` and ``state``, its
    instance's ``__dict__`` (a dataclass pickles so)."""
    old = type(name, (), {"__module__": module, "__qualname__": name})
    obj = object.__new__(old)
    obj.__dict__.update(state)
    with monkeypatch.context() as m:  # pickle finds the class by its path
        m.setattr(sys.modules[module], name, old)
        return pickle.dumps(obj)


def test_old_pickles_of_both_result_types_load_as_the_one(instances, monkeypatch):
    """A FleetTrajectory pickled before the two result types were one loads as a fleet's
    Trajectory, and one vehicle's Trajectory as one vehicle's: what the old type did not
    hold (a fleet's clearance, one vehicle's active flags and pair gaps) is computed from
    the samples when read. Fails without the alias FleetTrajectory or without the fields
    computed on first use."""
    run, one = instances[FLEET_RUN], instances["dipolarnav.Trajectory"]
    fleet_state = {k: getattr(run, k) for k in (
        "t", "states", "commands", "potential", "active", "separation", "separation_pair",
        "status", "vehicles", "metrics", "scenario")}
    back = pickle.loads(_old_pickle(monkeypatch, "dipolarnav.fleet", "FleetTrajectory",
                                    fleet_state))
    assert type(back) is dn.Trajectory and back.is_fleet and back.n == run.n
    assert back.outcome is run.outcome and back.status == run.status
    np.testing.assert_array_equal(back.states, run.states)
    view = back.vehicle(1)
    np.testing.assert_array_equal(back.clearance[:len(view.t), 1], view.clearance)
    np.testing.assert_array_equal(back.yaw_rate, run.yaw_rate)
    single_state = {k: getattr(one, k) for k in (
        "t", "states", "commands", "potential", "clearance", "nearest", "yaw_rate", "status",
        "metrics", "scenario")}
    single_state["clearance"] = one.clearance + 1.0  # a marker: what was pickled, not computed
    back = pickle.loads(_old_pickle(monkeypatch, "dipolarnav", "Trajectory", single_state))
    assert type(back) is dn.Trajectory and not back.is_fleet and back.status is one.status
    np.testing.assert_array_equal(back.clearance, one.clearance + 1.0)
    assert back.active.all() and np.isinf(back.separation).all()
    assert (back.separation_pair == -1).all() and back.vehicles == (one.metrics,)


def test_the_type_hints_of_a_published_class_resolve():
    """``typing.get_type_hints`` evaluates a class's string annotations in the module its
    ``__module__`` names: once published (``dipolarnav``), ``"np.ndarray"`` or ``"Any"`` were
    looked up there and raised ``NameError`` (Pose, Sphere, FleetTrajectory, SweepResult,
    ...). Fails without dipolarnav._public._resolve_annotations. (KSearch's ``"Scenario"``,
    a name its home does not import, is left as written and found in ``dipolarnav``.)"""
    import typing

    failed = []
    for path, cls in exported_classes().items():
        try:
            hints = typing.get_type_hints(cls)
        except NameError:
            failed.append(path)
            continue
        assert all(not isinstance(h, str) for h in hints.values()), path
    assert failed == []
    assert typing.get_type_hints(dn.KSearch)["scenario"] is dn.Scenario
    assert typing.get_type_hints(dn.Pose)["position"] is np.ndarray
    assert typing.get_type_hints(fleet.FleetTrajectory)["scenario"] == \
        fleet.FleetScenario | None
    assert dataclasses_fields_unchanged()


def dataclasses_fields_unchanged() -> bool:
    """The dataclasses' own field types stay as written (dataclasses read them once)."""
    import dataclasses

    return all(isinstance(f.type, str) for f in dataclasses.fields(dn.Scenario))


def test_an_interrupted_sweep_keeps_its_notes_through_a_pickle(instances):
    """``SweepInterrupted.__reduce__`` rebuilt the exception from its arguments alone: a note
    added to it (``add_note``, in ``__dict__``, which the default reduce carries) was lost.
    Fails with the reduce's state left out."""
    import copy

    err = instances["dipolarnav.SweepInterrupted"]
    err = type(err)(err.result, err.resume_command)
    err.add_note("while sweeping chunk 3")
    for back in (pickle.loads(pickle.dumps(err)), copy.copy(err), copy.deepcopy(err)):
        assert back.__notes__ == ["while sweeping chunk 3"]
        assert back.resume_command == err.resume_command and str(back) == str(err)


def test_a_stopped_sweep_unpickles_with_what_it_says(instances):
    """A sweep's stop (a full disk, a dead Dask cluster) crosses processes by pickle; it was
    rebuilt from its message alone, which its ``__init__`` refuses (TypeError on load)."""
    from dipolarnav.experiments._sweep import SweepStopped

    result = instances["dipolarnav.SweepResult"]
    err = SweepStopped("disk full", result, "dipolarnav sweep --resume x", runs_lost=3)
    err.add_note("chunk 4 lost")
    back = pickle.loads(pickle.dumps(err))
    assert (str(back), back.reason, back.resume_command, back.runs_lost, back.exit_code) == (
        str(err), "disk full", "dipolarnav sweep --resume x", 3, 1)
    assert back.__notes__ == ["chunk 4 lost"] and same(back.result, result)
