r"""Fleets: many vehicles, each flying its own decentralized dipolar navigation function.

Vehicle :math:`i` flies the dipolar field of its own goal in which the other vehicles within
its sensing radius :math:`d_s` are moving obstacles, with a cooperation term that makes a
vehicle sitting at its goal still give way (the mathematics: :mod:`dipolarnav.engines._fleet_reference`).
Nothing is guaranteed for a fleet: the others move, so :math:`\dot V_i` has no sign;
collisions, deadlocks and vehicles pushed off their goals are what a run measures.

A fleet is a :class:`dipolarnav.Scenario` of several :class:`dipolarnav.Vehicle`
(``FleetScenario`` and ``FleetVehicle`` are their old names, kept as thin aliases). This
subpackage holds the
simulation (:func:`simulate_fleet`, returning a :class:`dipolarnav.Trajectory`; ``FleetTrajectory``
is its old name, a thin alias), the
plain NumPy reference of the closed loop (:func:`fleet_field`, :func:`fleet_commands`,
:func:`reference_fleet_run`), the standard scenarios (:func:`antipodal`,
:func:`crossing`, :func:`random_fleet`) and fleet files (:func:`fleet_to_toml`; read one
with :func:`dipolarnav.load_scenario`; ``parse_fleet``, ``parse_fleet_with_settings`` and
``apply_fleet_overrides`` are old names of the one reader's functions, which take every
scenario file), and the fleet's
figures, viewer page and animation (:func:`save_fleet_figures`, :func:`write_fleet_html`,
:func:`animate_fleet`: imported on first use, as they import Matplotlib or Plotly).

Examples
--------
>>> from dipolarnav import fleet
>>> swap = fleet.antipodal(4, rho=30.0)
>>> swap.n, swap.sensing_radius, swap.Y
(4, 20.0, 400.0)
>>> values = fleet.fleet_field(swap, [v.start.position for v in swap.vehicles])
>>> values.gradient.shape
(4, 3)
"""

from .._public import publish as _publish
from ..engines._fleet_checked import fleet_commands, fleet_derivative, fleet_field, reference_fleet_run
from ..engines._fleet_reference import FleetFieldValues, FleetReferenceRun
from ..engines._fleet_simulate import ENGINES, simulate_fleet
from ..experiments._fleet_sweep import FleetSweepSummary, summarize_fleets
from ..results._trajectory import FleetOutcome
from ..results._trajectory import Trajectory as FleetTrajectory
from ..scenarios._file import apply_overrides as apply_fleet_overrides
from ..scenarios._file import fleet_key_paths, fleet_to_data, fleet_to_toml
from ..scenarios._file import parse_scenario as parse_fleet
from ..scenarios._file import parse_with_settings as parse_fleet_with_settings
from ..scenarios._fleet_generators import LAYOUTS, antipodal, chord_attitude, crossing, random_fleet
from ..scenarios._format import FLEET_FORMAT, GENERATOR_FORMATS, GENERATORS
from ..scenarios._scenario import COORDINATIONS, FleetScenario, FleetVehicle

__all__ = [
    "COORDINATIONS",
    "ENGINES",
    "FLEET_FORMAT",
    "FleetOutcome",
    "FleetSweepSummary",
    "FleetTrajectory",
    "GENERATORS",
    "GENERATOR_FORMATS",
    "LAYOUTS",
    "FleetFieldValues",
    "FleetReferenceRun",
    "FleetScenario",
    "FleetVehicle",
    "animate_fleet",
    "antipodal",
    "apply_fleet_overrides",
    "chord_attitude",
    "crossing",
    "fleet_commands",
    "fleet_derivative",
    "fleet_field",
    "fleet_key_paths",
    "fleet_to_data",
    "fleet_to_toml",
    "parse_fleet",
    "parse_fleet_with_settings",
    "random_fleet",
    "reference_fleet_run",
    "save_fleet_figures",
    "simulate_fleet",
    "summarize_fleets",
    "write_fleet_html",
]

# Pickle and show the classes by their public path (dipolarnav._public).
# Old names of dipolarnav.Scenario, .Vehicle and .Trajectory.
_ALIASES = ("FleetScenario", "FleetTrajectory", "FleetVehicle")
_publish(globals())

#: Public functions imported on first use (their modules import Plotly or Matplotlib, which
#: a run without figures does not need).
_LAZY = {"write_fleet_html": "..viewer", "animate_fleet": "..figures._animation",
         "fleet_frame_times": "..figures._animation", "save_fleet_figures": "..figures._fleet"}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])
