r"""A fleet scenario: many vehicles in one world, each with its own goal, radius and gains.

Every vehicle flies its own decentralized dipolar navigation function (see
:mod:`dipolarnav.fleet._reference` for the mathematics), in which the other vehicles within
its sensing radius :math:`d_s` are moving obstacles. The scenario holds what defines such a
run and checks, on construction, everything that would make it meaningless: besides the
checks of a single-vehicle :class:`~dipolarnav.Scenario`, two vehicles overlapping at the
start, two goals closer than the sum of the radii (both vehicles can never be at their goals
at once) and a sensing radius that does not exceed :math:`r_i + r_j` for every pair (the
vehicle terms :math:`S_{ij} = d_s^2 - (r_i + r_j)^2` must be positive).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from .._errors import ScenarioError
from .._scenario import FIELD_KINDS, FieldwiseEquality, _check_label, _check_number
from .._world import Pose, World
from ..laws import LAWS, LEVEL_ANGLE

__all__ = ["COORDINATIONS", "FleetScenario", "FleetVehicle"]

#: How the vehicles take each other into account: ``"decentralized"`` (each vehicle's field
#: has the others within its sensing radius as moving obstacles) or ``"none"`` (each vehicle
#: flies the single-vehicle field and ignores the others: the baseline).
COORDINATIONS = ("decentralized", "none")


def _gains_k_phi(problems: list[str], key: str, value: object) -> tuple[float, float, float]:
    """``k_phi`` as 3 floats (one number stands for all three); problems appended."""
    if isinstance(value, int | float | np.floating | np.integer) and not isinstance(value, bool):
        _check_number(problems, key, value, positive=True)
        return (float(value),) * 3
    try:
        kp = tuple(float(v) for v in value)  # type: ignore[union-attr]
    except (TypeError, ValueError):
        problems.append(f"{key}: must be a number or 3 numbers, got {value!r}")
        return (1.0, 1.0, 1.0)
    if len(kp) != 3:
        problems.append(f"{key}: must be a number or 3 numbers, got {len(kp)} numbers")
        return (1.0, 1.0, 1.0)
    for i, v in enumerate(kp):
        _check_number(problems, f"{key}[{i}]", v, positive=True)
    return kp


def _close_pairs(points: np.ndarray, radii: np.ndarray) -> list[tuple[int, int, float]]:
    """The pairs ``(j, i, gap)``, ``i < j``, whose spheres touch or overlap
    (``|p_i - p_j| <= r_i + r_j``), ordered by ``(j, i)``: a k-d tree finds the candidates,
    so a fleet of many thousands is checked without an N x N matrix."""
    finite = np.all(np.isfinite(points), axis=1)
    if len(points) < 2 or not finite.all():
        return []  # non-finite positions are reported by the free-space check
    tree = cKDTree(points)
    out = []
    for i, j in sorted(tree.query_pairs(float(2.0 * radii.max()) * (1 + 1e-12) + 1e-300)):
        gap = float(np.linalg.norm(points[i] - points[j])) - (radii[i] + radii[j])
        if gap <= 0.0:
            out.append((j, i, gap))
    return sorted(out)


@dataclass(frozen=True, eq=False)
class FleetVehicle(FieldwiseEquality):
    r"""One vehicle of a fleet: its start, goal, radius and, optionally, its own gains.

    Parameters
    ----------
    start : Pose
        Initial pose :math:`\eta_{i,0}`.
    goal : Pose
        Goal pose: position :math:`p_{di}` and attitude, whose heading
        :math:`n_i = h(\phi_{di})` is the normal of the vehicle's dipole plane.
    radius : float
        Radius :math:`r_i` of the vehicle's bounding sphere (default 1), non-negative.
    k_u, k_z : float, optional
        The vehicle's speed gains; ``None`` (default) takes the fleet's.
    k_phi : float or 3 floats, optional
        The vehicle's attitude gains; ``None`` (default) takes the fleet's.

    Raises
    ------
    ScenarioError
        One line per invalid value, naming it (``radius``, ``k_u``...).
    """

    start: Pose
    goal: Pose
    radius: float = 1.0
    k_u: float | None = None
    k_z: float | None = None
    k_phi: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        problems = self._problems("")
        if problems:
            raise ScenarioError(problems)

    def _problems(self, prefix: str) -> list[str]:
        """Check and normalise the values (floats, ``k_phi`` as 3 floats); problems returned,
        each line starting with ``prefix`` and the name of the value."""
        problems: list[str] = []
        for key in ("start", "goal"):
            if not isinstance(getattr(self, key), Pose):
                problems.append(f"{prefix}{key}: must be a Pose, got "
                                f"{type(getattr(self, key)).__name__}")
        _check_number(problems, f"{prefix}radius", self.radius, positive=False)
        for key in ("k_u", "k_z"):
            if getattr(self, key) is not None:
                _check_number(problems, f"{prefix}{key}", getattr(self, key), positive=True)
        if self.k_phi is not None:
            object.__setattr__(self, "k_phi", _gains_k_phi(problems, f"{prefix}k_phi",
                                                           self.k_phi))
        if not problems:
            object.__setattr__(self, "radius", float(self.radius))
            for key in ("k_u", "k_z"):
                if getattr(self, key) is not None:
                    object.__setattr__(self, key, float(getattr(self, key)))
        return problems


@dataclass(frozen=True, eq=False)
class FleetScenario(FieldwiseEquality):
    r"""A fleet run: the shared world, the vehicles, the fleet's field and law, integration.

    Every value is validated on construction; all problems are reported together in one
    :class:`~dipolarnav.ScenarioError`, one line each, starting with the key it is about
    (``vehicles[3].start.position``, ``sensing_radius``...).

    Parameters
    ----------
    world : World
        Workspace and static obstacles, shared by every vehicle.
    vehicles : sequence of FleetVehicle
        At least one vehicle; stored as a tuple.
    k : float
        Field exponent (default 4).
    eps : float
        The dipole constant in :math:`H_i` (default 0.1).
    k_u, k_z : float
        Speed gains (defaults 5e-3 and 2e4), for the vehicles that do not set their own.
    k_phi : float or 3 floats
        Attitude gains (default 8 each), for the vehicles that do not set their own.
    sensing_radius : float
        :math:`d_s` (default 20): vehicle :math:`i` sees vehicle :math:`j` while
        :math:`|p_i - p_j| < d_s`. It must exceed :math:`r_i + r_j` for every pair.
    Y : float, optional
        Height of the cooperation term :math:`f_i = Y \phi(C_i / X)`, non-negative
        (default :math:`d_s^2`; ``0`` switches the term off).
    X : float
        Threshold of the cooperation term, in :math:`(0, 1]` (default 0.5): the term acts
        while the product of the vehicle terms :math:`C_i` is below :math:`X`.
    coordination : {"decentralized", "none"}
        ``"decentralized"`` (default): each vehicle's field has the others as moving
        obstacles. ``"none"``: each vehicle flies the single-vehicle field (the baseline
        that counts the conflicts coordination resolves).
    field_kind : {"dipolar", "classic"}
        ``"dipolar"`` (default): the paper's field. ``"classic"``: :math:`H_i = 1` (the
        Koditschek-Rimon field) with the same vehicle and cooperation terms, the baseline
        without the dipole.
    law : str
        The control law every vehicle flies (:data:`dipolarnav.laws.LAWS`; default
        ``"paper"``), with ``max_speed``, ``max_rates``, ``level_angle`` and ``k_l`` as for
        one vehicle (:class:`~dipolarnav.Scenario`).
    stall_window : float
        A vehicle that has not arrived is stalled when its closest approach to its goal
        improved by less than 1% over the last ``stall_window`` seconds (default 20; 0
        switches the check off). The fleet is deadlocked when every vehicle in the world
        that has not arrived is stalled: the run ends there.
    duration : float
        Simulated time limit in seconds (default 250).
    time_step : float
        RK4 step in seconds (default 0.01).
    position_tolerance : float
        A vehicle has reached its goal once it is this close to it (default 1).
    name : str
        A short name.
    description : str
        Free text.

    Raises
    ------
    ScenarioError
        For any invalid value; an invalid world; a start or goal not in free space; two
        vehicles overlapping at the start; two goals closer than the sum of the radii; a
        sensing radius not larger than :math:`r_i + r_j` for some pair.
    """

    world: World
    vehicles: tuple[FleetVehicle, ...]
    k: float = 4.0
    eps: float = 0.1
    k_u: float = 5e-3
    k_z: float = 2e4
    k_phi: tuple[float, float, float] = (8.0, 8.0, 8.0)
    sensing_radius: float = 20.0
    Y: float | None = None
    X: float = 0.5
    coordination: str = "decentralized"
    field_kind: str = "dipolar"
    law: str = "paper"
    max_speed: float | None = None
    max_rates: tuple[float, float, float] | None = None
    level_angle: float = LEVEL_ANGLE
    k_l: float = 0.0
    stall_window: float = 20.0
    duration: float = 250.0
    time_step: float = 0.01
    position_tolerance: float = 1.0
    name: str = "fleet"
    description: str = ""

    def __post_init__(self) -> None:
        problems: list[str] = []
        if not isinstance(self.world, World):
            problems.append(f"world: must be a World, got {type(self.world).__name__}")
        vehicles = self.vehicles
        if isinstance(vehicles, FleetVehicle) or not isinstance(vehicles, Sequence):
            problems.append(f"vehicles: must be a sequence of FleetVehicle, got "
                            f"{type(vehicles).__name__}")
            vehicles = ()
        vehicles = tuple(vehicles)
        object.__setattr__(self, "vehicles", vehicles)
        if not vehicles and not problems:
            problems.append("vehicles: a fleet needs at least one vehicle")
        for i, v in enumerate(vehicles):
            if not isinstance(v, FleetVehicle):
                problems.append(f"vehicles[{i}]: must be a FleetVehicle, got "
                                f"{type(v).__name__}")
        object.__setattr__(self, "k_phi", _gains_k_phi(problems, "k_phi", self.k_phi))
        positive = ["k", "eps", "k_u", "k_z", "sensing_radius", "duration", "time_step",
                    "position_tolerance"]
        for key in positive:
            _check_number(problems, key, getattr(self, key), positive=True)
        _check_number(problems, "X", self.X, positive=True)
        if self.Y is not None:
            _check_number(problems, "Y", self.Y, positive=False)
        if self.coordination not in COORDINATIONS:
            problems.append(f"coordination: must be one of "
                            f"{', '.join(map(repr, COORDINATIONS))}, got {self.coordination!r}")
        if not isinstance(self.field_kind, str) or self.field_kind not in FIELD_KINDS:
            problems.append(f"field_kind: must be one of {', '.join(map(repr, FIELD_KINDS))}, "
                            f"got {self.field_kind!r}")
        if not isinstance(self.law, str) or self.law not in LAWS:
            problems.append(f"law: must be one of {', '.join(map(repr, LAWS))}, got {self.law!r}")
        if self.max_speed is not None:
            _check_number(problems, "max_speed", self.max_speed, positive=True)
        if self.max_rates is not None:
            object.__setattr__(self, "max_rates",
                               _gains_k_phi(problems, "max_rates", self.max_rates))
        _check_number(problems, "level_angle", self.level_angle, positive=True)
        for key in ("k_l", "stall_window"):
            _check_number(problems, key, getattr(self, key), positive=False)
        _check_label(problems, self.name, self.description)
        if problems:
            raise ScenarioError(problems)
        for key in ("level_angle", "k_l", "stall_window"):
            object.__setattr__(self, key, float(getattr(self, key)))
        if self.max_speed is not None:
            object.__setattr__(self, "max_speed", float(self.max_speed))
        for key in positive + ["X"]:
            object.__setattr__(self, key, float(getattr(self, key)))
        if self.X > 1:
            problems.append(f"X: must be at most 1 (the product of the vehicle terms is at most "
                            f"1, and X > 1 would change the field of a vehicle alone), got "
                            f"{self.X:g}")
        object.__setattr__(self, "Y", self.sensing_radius**2 if self.Y is None
                           else float(self.Y))
        if self.time_step > self.duration:
            problems.append(
                f"time_step: {self.time_step:g} s is longer than the duration {self.duration:g} s"
            )
        problems += self._geometry_problems()
        if problems:
            raise ScenarioError(problems)

    def _geometry_problems(self) -> list[str]:
        """The world, free space, and the pairs of vehicles (starts, goals, sensing radius)."""
        problems: list[str] = []
        radii = self.radii
        # The world must leave room for the largest vehicle (the strictest test).
        problems += self.world.validate(float(radii.max()), prefix="world.")
        with np.errstate(over="ignore", invalid="ignore"):  # huge coordinates: inf distances
            for i, v in enumerate(self.vehicles):
                for key in ("start", "goal"):
                    p = getattr(v, key).position
                    d = self.world.distances(p, v.radius)
                    if np.any(d <= 0):
                        j = int(np.argmin(d))
                        what = ("is outside the workspace" if j == len(self.world.obstacles)
                                else f"is inside world.obstacles[{j}]")
                        problems.append(
                            f"vehicles[{i}].{key}.position: {p.tolist()} {what} for a vehicle "
                            f"of radius {v.radius:g} (clearance {d[j]:.6g}); it must be in "
                            f"free space")
            for key in ("start", "goal"):
                p = np.array([getattr(v, key).position for v in self.vehicles])
                for j, i, gap in _close_pairs(p, radii):
                    if key == "start":
                        problems.append(
                            f"vehicles[{j}].start.position: overlaps vehicles[{i}] at the start "
                            f"(gap {gap:.6g} between the spheres of radii "
                            f"{radii[j]:g} and {radii[i]:g})")
                    else:
                        problems.append(
                            f"vehicles[{j}].goal.position: {gap + radii[i] + radii[j]:.6g} from "
                            f"the goal of vehicles[{i}], not more than the sum of their radii "
                            f"{radii[i] + radii[j]:g}: both can never be at their goals")
        if len(self.vehicles) > 1:
            order = np.argsort(radii)
            largest = radii[order[-1]] + radii[order[-2]]
            if self.sensing_radius <= largest:
                problems.append(
                    f"sensing_radius: {self.sensing_radius:g} is not larger than the sum of the "
                    f"radii of vehicles[{order[-2]}] and vehicles[{order[-1]}] ({largest:g}); "
                    f"a vehicle must sense another before they touch")
        return problems

    # -- derived values -------------------------------------------------------------------
    @property
    def n(self) -> int:
        """Number of vehicles."""
        return len(self.vehicles)

    @property
    def radii(self) -> np.ndarray:
        """The vehicles' radii :math:`r_i`, shape ``(N,)``."""
        return np.array([v.radius for v in self.vehicles], dtype=float)

    @property
    def n_steps(self) -> int:
        """Number of RK4 steps in ``duration``."""
        return int(math.ceil(self.duration / self.time_step - 1e-9))

    def gains(self, i: int) -> tuple[float, float, tuple[float, float, float]]:
        """``(k_u, k_z, k_phi)`` of vehicle ``i``: its own where set, else the fleet's."""
        v = self.vehicles[i]
        return (self.k_u if v.k_u is None else v.k_u, self.k_z if v.k_z is None else v.k_z,
                self.k_phi if v.k_phi is None else v.k_phi)

    def replace(self, **changes) -> FleetScenario:
        """A copy with some fields changed (validated again).

        ``Y`` follows a new ``sensing_radius`` unless it is given too or was set apart from
        the default :math:`d_s^2`.
        """
        if "sensing_radius" in changes and "Y" not in changes \
                and self.Y == self.sensing_radius**2:
            changes["Y"] = None
        return dataclasses.replace(self, **changes)

