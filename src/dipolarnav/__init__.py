"""dipolarnav: dipolar navigation of a 3D nonholonomic vehicle.

Reproduces Roussos, Dimarogonas & Kyriakopoulos, "3D Navigation and Collision Avoidance for
a Non-Holonomic Vehicle" (ACC 2008): a dipolar navigation function, the discontinuous
feedback law that follows it, and the closed loop simulated and checked.

Examples
--------
>>> import dipolarnav as dn
>>> traj = dn.simulate(dn.scenarios.paper())
>>> traj.status
<Status.REACHED: 'reached'>

The figure modules :mod:`dipolarnav.plotting` (Matplotlib) and :mod:`dipolarnav.viewer`
(Plotly) are imported on first use, ``dn.plotting`` or ``from dipolarnav import viewer``, so
that ``import dipolarnav`` stays fast for runs without figures.
"""

import importlib as _importlib

from . import fleet, laws, scenarios
from ._errors import DipolarNavError, FlatFieldWarning, FreeSpaceError, ScenarioError
from ._files import load_run
from ._public import publish as _publish
from .engines._batch import BatchResult, simulate_batch
from .engines._simulation import simulate
from .experiments._sweep import SweepInterrupted, SweepResult, load_results, run_sweep, summarize
from .experiments._sweep_design import SweepDesign
from .experiments._sweep_summary import SweepSummary
from .fleet import FleetTrajectory, simulate_fleet
from .laws._controller import DipolarController
from .model import kinematics
from .model._certify import KCertificate, certify_k
from .model._critical import CriticalPoint, CriticalPointSearch, KSearch, critical_points, find_k
from .model._field import ClassicField, DipolarField
from .model._world import Clearance, Pose, Sphere, World
from .results._trajectory import Status, Trajectory
from .scenarios import worlds
from .scenarios._file import json_schema, load_scenario, scenario_to_toml
from .scenarios._scenario import FleetScenario, FleetVehicle, Scenario, Vehicle

__version__ = "0.1.0"

__all__ = [
    "BatchResult",
    "ClassicField",
    "Clearance",
    "CriticalPoint",
    "CriticalPointSearch",
    "DipolarController",
    "DipolarField",
    "DipolarNavError",
    "FlatFieldWarning",
    "FleetScenario",
    "FleetTrajectory",
    "FleetVehicle",
    "FreeSpaceError",
    "KCertificate",
    "KSearch",
    "Pose",
    "Scenario",
    "ScenarioError",
    "Sphere",
    "Status",
    "SweepDesign",
    "SweepInterrupted",
    "SweepResult",
    "SweepSummary",
    "Trajectory",
    "Vehicle",
    "World",
    "certify_k",
    "critical_points",
    "find_k",
    "fleet",
    "json_schema",
    "kinematics",
    "laws",
    "load_results",
    "load_run",
    "load_scenario",
    "scenario_to_toml",
    "scenarios",
    "run_sweep",
    "simulate",
    "simulate_batch",
    "simulate_fleet",
    "summarize",
    "worlds",
]

# Pickle and show the classes by their public path (dipolarnav._public).
_ALIASES = ("FleetScenario", "FleetTrajectory", "FleetVehicle")  # old names of Scenario, ...
_publish(globals())

#: Submodules imported on first attribute access (they import Matplotlib or Plotly).
_LAZY_SUBMODULES = ("plotting", "viewer")


def __getattr__(name: str):
    if name in _LAZY_SUBMODULES:
        return _importlib.import_module(f".{name}", __name__)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY_SUBMODULES])
