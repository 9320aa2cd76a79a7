r"""A scenario: everything that defines one closed-loop run, of one vehicle or of a fleet.

One type for both: a world, shared settings and a list of vehicles (start, goal, radius,
own gains). A single-vehicle scenario is the :math:`N = 1` case, built the short way
(``Scenario(world, start, goal)``); a fleet lists its vehicles (``Scenario(world,
vehicles)``). For a fleet, every vehicle flies its own decentralized dipolar navigation
function (:mod:`dipolarnav.engines._fleet_reference`), in which the other vehicles within
its sensing radius :math:`d_s` are moving obstacles; the scenario refuses, besides what a
single vehicle's refuses, two vehicles overlapping at the start, two goals closer than the
sum of the radii (both vehicles can never be at their goals at once) and a sensing radius
that does not exceed :math:`r_i + r_j` for every pair (the vehicle terms
:math:`S_{ij} = d_s^2 - (r_i + r_j)^2` must be positive).
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._errors import DipolarNavError, ScenarioError
from ..laws import LAWS, LEVEL_ANGLE
from ..laws._controller import DipolarController
from ..model._field import ClassicField, DipolarField, flat_field_problem
from ..model._limits import (
    MAX_STEPS,
    check_exponent,
    check_gains,
    check_index,
    check_length,
    check_number,
    check_steps,
    describe,
    shown,
)
from ..model._world import Pose, World

#: The fields a scenario can use.
FIELD_KINDS = ("dipolar", "classic")
#: ``k = "auto"``: the smallest certified ``k`` of a grid (:meth:`Scenario.k_certificate`).
AUTO = "auto"
#: One vehicle's default stall tolerance (the fleet engines' stall test has none).
STALL_TOLERANCE = 1e-6
#: ``max_speed = "auto"`` is the workspace's radius covered in this many seconds.
AUTO_SPEED_TIME = 7.5

#: Most vehicles in one scenario (each is an object checked on construction; the fleet
#: kernel is measured to 10 000).
MAX_VEHICLES = 100_000
#: Problems of one kind (vehicles out of free space, overlapping pairs) listed before a count.
_MAX_LISTED = 10
#: How the vehicles of a fleet take each other into account: ``"decentralized"`` (each
#: vehicle's field has the others within its sensing radius as moving obstacles) or
#: ``"none"`` (each vehicle flies the single-vehicle field and ignores the others: the
#: baseline).
COORDINATIONS = ("decentralized", "none")
#: With ``k = "auto"``, a vehicle of a coordinated fleet of two or more flies at least this
#: ``k``. Its certificate is about the static world; the other vehicles are obstacles it
#: does not see, and a vehicle parked at its goal can hold another at a minimum of the
#: other's field (measured on the 1000 random fleets of docs/fleet.md: the certified ``k``
#: alone leaves 14.4% of the fleets with a vehicle held so, at least 6 leaves 0.2%, at
#: least 8 none).
FLEET_AUTO_K = 8.0
#: With ``X = "auto"``, the cooperation threshold is this fraction of the smallest product
#: of vehicle terms :math:`C_i` with every vehicle at its goal, and at most
#: :data:`AUTO_X_MAX`: the cooperation term is then zero at every goal of the parked
#: fleet, so the parked fleet is at rest (each :math:`V_i = 0` at its goal).
AUTO_X_FRACTION = 0.5
AUTO_X_MAX = 0.5

__all__ = ["AUTO", "COORDINATIONS", "FIELD_KINDS", "FLEET_AUTO_K", "FLEET_SETTINGS", "MAX_VEHICLES",
           "Scenario", "Vehicle"]


class _NotGiven:
    """The default of the short way's ``start``, ``goal`` and ``vehicle_radius``: not given
    (so that ``None``, given, is refused as before, not taken for "keep")."""

    def __repr__(self) -> str:
        return "<not given>"


#: The short way's "not given" (``Scenario(world, start)``: the goal at the origin, radius 1).
NOT_GIVEN = _NotGiven()


class FieldwiseEquality:
    """Equality and hash of a frozen dataclass by its fields, each compared with ``==``.

    For the dataclasses that hold :class:`World` and :class:`Pose` (whose ``==`` compares
    their arrays): declare them ``@dataclass(frozen=True, eq=False)`` and inherit this.
    """

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, type(self)):
            return NotImplemented
        return all(getattr(self, f.name) == getattr(other, f.name)
                   for f in dataclasses.fields(self))

    def __hash__(self) -> int:
        return hash(tuple(getattr(self, f.name) for f in dataclasses.fields(self)))


def _rule(problems: list[str], rule, value: object, key: str, **options) -> object:
    """Apply one of the shared rules (:mod:`dipolarnav.model._limits`); its line appended on
    failure, the checked value (or ``None``) returned."""
    try:
        return rule(value, key, **options)
    except DipolarNavError as err:
        problems.append(str(err))
        return None


def _touching_pairs(points: np.ndarray, radii: np.ndarray,
                    limit: int | None = None) -> list[tuple[int, int, float]]:
    """The pairs ``(j, i, distance)``, ``j > i``, of spheres that touch or overlap
    (``|p_i - p_j| <= r_i + r_j``), ordered by ``j`` then ``i`` (the first ``limit``, and
    ``(-1, -1, count)`` last when there are more: their number).

    Candidates come from a k-d tree within the largest possible reach, so that checking
    10 000 vehicles costs O(N log N) and no N x N matrix.
    """
    if len(points) < 2:
        return []
    from scipy.spatial import cKDTree  # only when a fleet is checked

    two_largest = np.sort(radii)[-2:].sum()
    candidates = cKDTree(points).query_pairs(two_largest * (1 + 1e-9), output_type="ndarray")
    if not len(candidates):
        return []
    i, j = candidates[:, 0], candidates[:, 1]  # i < j
    dist = np.linalg.norm(points[j] - points[i], axis=-1)
    touch = dist <= radii[i] + radii[j]
    i, j, dist = i[touch], j[touch], dist[touch]
    order = np.lexsort((i, j))
    more = len(order) - limit if limit is not None and len(order) > limit else 0
    if more:
        order = order[:limit]
    return ([(int(j[k]), int(i[k]), float(dist[k])) for k in order]
            + ([(-1, -1, float(more))] if more else []))


@dataclass(frozen=True, eq=False)
class Vehicle(FieldwiseEquality):
    r"""One vehicle of a scenario: its start, goal, radius and, optionally, its own gains.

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

    def _problems(self, prefix: str, radius_name: str = "radius") -> list[str]:
        """Check and normalise the values (floats, ``k_phi`` as 3 floats); problems returned,
        each line starting with ``prefix`` and the name of the value (``radius_name`` for
        the radius: ``vehicle_radius`` in a scenario written the short way)."""
        problems: list[str] = []
        for key in ("start", "goal"):
            if not isinstance(getattr(self, key), Pose):
                problems.append(f"{prefix}{key}: must be a Pose, got "
                                f"{type(getattr(self, key)).__name__}")
        radius = _rule(problems, check_length, self.radius, f"{prefix}{radius_name}",
                       bound="non-negative")
        gains = {key: _rule(problems, check_number, getattr(self, key), f"{prefix}{key}")
                 for key in ("k_u", "k_z") if getattr(self, key) is not None}
        if self.k_phi is not None:
            gains["k_phi"] = _rule(problems, check_gains, self.k_phi, f"{prefix}k_phi")
        if not problems:
            object.__setattr__(self, "radius", radius)
            for key, value in gains.items():
                object.__setattr__(self, key, value)
        return problems


@dataclass(frozen=True, eq=False, init=False)
class Scenario(FieldwiseEquality):
    r"""A closed-loop run of one vehicle or of a fleet: world, vehicles, field, gains and
    integration settings.

    One vehicle is the :math:`N = 1` case, built the short way: ``Scenario(world, start,
    goal, vehicle_radius, ...)``, and read back through :attr:`start`, :attr:`goal` and
    :attr:`vehicle_radius`. A fleet lists its vehicles: ``Scenario(world, vehicles, ...)``
    (or ``vehicles=``), each a :class:`Vehicle` with its start, goal, radius and, optionally,
    its own gains. ``dataclasses.replace(scenario, start=...)`` and :meth:`replace` take the
    short-way names for a scenario of one vehicle.

    Every value is validated on construction; all problems are reported together in one
    :class:`~dipolarnav.ScenarioError` (one line each, naming the field: ``start.position``
    for one vehicle, ``vehicles[3].start.position`` in a fleet).

    The defaults arrive: a world, a start and a goal are enough for the vehicle to reach its
    goal and stay there (``k = "auto"``, ``k_l = 0.05``, ``max_speed = "auto"``,
    ``approach_rate = 0.5``; measured in docs/laws.md, "Defaults that arrive"). The paper's
    own law is :func:`dipolarnav.scenarios.paper`'s: ``k = 4``, no bound, ``k_l = 0``, no
    settling approach.

    Parameters
    ----------
    world : World
        Workspace and obstacles, shared by every vehicle.
    start : Pose
        One vehicle's initial position and attitude :math:`\eta_0` (the short way); or, in
        this place, the sequence of :class:`Vehicle` of a fleet.
    goal : Pose, optional
        One vehicle's goal pose (default: origin, zero attitude).
    vehicle_radius : float
        Radius :math:`r` of one vehicle's bounding sphere (default 1).
    vehicles : sequence of Vehicle, keyword-only
        The vehicles, at least one (stored as a tuple); instead of ``start``, ``goal`` and
        ``vehicle_radius``. A scenario of one vehicle keeps its gains as the scenario's.
        Given with the short way's values (as ``dataclasses.replace`` passes them), these
        replace those of its one vehicle (a :class:`~dipolarnav.ScenarioError` for more).
    field_kind : {"dipolar", "classic"}
        The paper's dipolar field (default), or the classic Koditschek-Rimon navigation
        function (:class:`ClassicField`, :math:`H = 1`) under the same law, for comparison
        (in a fleet with the same vehicle and cooperation terms).
    k : float or "auto"
        Field exponent, or ``"auto"`` (the default): for each vehicle, the smallest ``k`` of
        :data:`~dipolarnav.model._certify.AUTO_K_GRID` for which a numerical search finds its
        goal as the only minimum of its field in the static world, with its radius
        (:meth:`k_certificate`, :meth:`vehicle_k`; docs/critical-points.md), in a
        coordinated fleet of two or more at least :data:`FLEET_AUTO_K` (8): the other
        vehicles are not in the certificate, and the floor is what removes the minima they
        make in random fleets (docs/fleet.md). The scenario keeps ``"auto"`` (so its file
        says so); the closed loop uses :attr:`resolved_k` (:attr:`resolved_ks`).
    eps : float
        The dipole constant in :math:`H` (default 0.1; unused by the classic field).
    k_u : float
        Speed gain of the law on :math:`|p - p_d|^2` (default 5e-3), for the vehicles that
        do not set their own.
    k_z : float
        Speed gain of the law on :math:`|\nabla V|^2` (default 2e4), likewise.
    k_phi : float or 3 floats
        Attitude gains (default 8 each), likewise. The body-rate law uses the first two, as
        its roll and pitch gains.
    law : str
        The control law (:data:`dipolarnav.laws.LAWS`): ``"paper"`` (eq. 4, default),
        ``"settling_bank"`` (the paper's with a bank command that converges to the goal's
        bank) or ``"body_rate"`` (roll and pitch rates, body yaw rate zero by construction).
    max_speed : float, "auto" or None
        Bound on the speed :math:`|u|`: a positive number, ``"auto"`` (scaled to the world:
        :math:`R / 7.5`, the workspace's radius in 7.5 s; 20 for :math:`R = 150`;
        :attr:`speed_bound` gives the number; the default) or ``None`` (or ``inf``) for no
        bound (the paper's law).
    max_rates : float or 3 floats, optional
        Bounds on the law's rates (rad/s): the Euler rates :math:`w_1, w_2, w_3`, or the body
        rates :math:`p, q, r` for the body-rate law (default: none). One number bounds all three.
    level_angle : float
        Heading error (rad) below which the settling-bank and body-rate laws level the bank
        to the goal's (half-way at this error; default 0.1).
    k_l : float
        Speed gain on :math:`|p - p_d|` (default 0.05; 0 is the paper's speed law): a positive
        value makes the final approach exponential instead of like :math:`1/t`.
    approach_rate : float, optional
        Bound on the speed over the distance to the goal, in 1/s (default 0.5; ``None`` or
        ``inf``: none, the paper's law):
        :math:`|u| \le a |p - p_d|`, so that the turning radius shrinks with the distance
        and a vehicle that arrives from the side comes to rest at its goal instead of
        circling it. A non-negative number; ``u`` keeps its sign (:math:`\dot V \le 0`).
    duration : float
        Simulated time limit in seconds (default 250), rounded up to a whole number of steps.
    time_step : float
        RK4 step in seconds (default 0.01).
    position_tolerance : float
        A vehicle has arrived once it is this close to its goal (default 1).
    heading_tolerance : float or None
        One vehicle only: if set (radians), ``reached`` also needs the angle between the
        heading and the goal heading to be at most this (a fleet's arrival is by position).
    stop_at_goal : bool
        End the run when it first reaches the goal (default True); for a fleet, when every
        vehicle in the world has arrived. False: fly on until ``duration``; ``time_to_goal``
        is the first arrival, and a vehicle ends ``reached`` if it is within the tolerances
        at the end, ``left_goal`` if it arrived and is not, else as it would have
        (``timeout``, ``stalled``, ...). The stall tests stop once it has arrived.
    stall_window : float
        One vehicle: ``stalled`` when, over this many seconds, :math:`\log(V / (1 - V))`
        has decreased by at most ``stall_tolerance``, or the run made no progress (the
        distance to the goal fell by at most 1% of the path, sliding at least half the time:
        an orbit about a spurious minimum) (default 20). A fleet's vehicle that has not
        arrived is stalled when its closest approach to its goal improved by less than 1%
        over the window; when every vehicle flying that has not arrived is stalled at once
        the fleet is jammed, and deadlocked if it is still jammed when the run ends
        (:func:`~dipolarnav.fleet.simulate_fleet`). ``0`` disables the tests.
    stall_tolerance : float
        One vehicle's decrease of :math:`\log(V / (1 - V))` below which the run counts as
        stalled (default 1e-6): for :math:`V` well below 1, the relative decrease of
        :math:`V`. Unlike :math:`V`, the logit keeps falling where :math:`V` rounds to 1.0 (a
        large ``k``, far from the goal), so a flight there is not taken for a stall. The
        fleet engines do not use it.
    sensing_radius : float
        A fleet's :math:`d_s` (default 20): vehicle :math:`i` sees vehicle :math:`j` while
        :math:`|p_i - p_j| < d_s`. It must exceed :math:`r_i + r_j` for every pair.
    Y : float, optional
        Height of a fleet's cooperation term :math:`f_i = Y \phi(C_i / X)`, non-negative
        (default :math:`d_s^2`; ``0`` switches the term off).
    X : float or "auto"
        Threshold of the cooperation term, in :math:`(0, 1]`: the term acts while the
        product of the vehicle terms :math:`C_i` is below :math:`X`. ``"auto"`` (the
        default; :attr:`cooperation_threshold`): half the smallest :math:`C_i` with every
        vehicle at its goal, at most 0.5, so that no vehicle is pushed off its goal by
        neighbours parked at theirs.
    coordination : {"decentralized", "none"}
        ``"decentralized"`` (default): each vehicle's field has the others as moving
        obstacles. ``"none"``: each vehicle flies the single-vehicle field (the baseline
        that counts the conflicts coordination resolves). This and the three above change
        nothing for one vehicle, which has no other to sense.
    name : str
        A short name, used in file names and summaries (default ``"scenario"``).
    description : str
        Free text, kept with the scenario (and in its TOML file).

    Raises
    ------
    ScenarioError
        If any value is invalid, the world is not a valid navigation world (overlapping
        obstacles, an obstacle not inside the workspace), a start or goal is not in free
        space; for a fleet also two vehicles overlapping at the start, two goals closer than
        the sum of the radii, a sensing radius not larger than :math:`r_i + r_j` for some
        pair.
    TypeError
        For an argument this type does not have, or neither a start nor ``vehicles``.
    """

    world: World
    vehicles: tuple[Vehicle, ...]
    field_kind: str
    k: float | str
    eps: float
    k_u: float
    k_z: float
    k_phi: tuple[float, float, float]
    law: str
    max_speed: float | str | None
    max_rates: tuple[float, float, float] | None
    level_angle: float
    k_l: float
    approach_rate: float | None
    duration: float
    time_step: float
    position_tolerance: float
    heading_tolerance: float | None
    stop_at_goal: bool
    stall_window: float
    stall_tolerance: float
    sensing_radius: float
    Y: float | None
    X: float | str
    coordination: str
    name: str
    description: str

    def __init__(self, world: World, start: Pose | Sequence[Vehicle] = NOT_GIVEN,
                 goal: Pose = NOT_GIVEN, vehicle_radius: float = NOT_GIVEN, *,
                 vehicles: Sequence[Vehicle] | None = None, field_kind: str = "dipolar",
                 k: float | str = AUTO, eps: float = 0.1, k_u: float = 5e-3,
                 k_z: float = 2e4, k_phi: float | tuple[float, float, float] = (8.0, 8.0, 8.0),
                 law: str = "paper", max_speed: float | str | None = AUTO,
                 max_rates: float | tuple[float, float, float] | None = None,
                 level_angle: float = LEVEL_ANGLE, k_l: float = 0.05,
                 approach_rate: float | None = 0.5, duration: float = 250.0,
                 time_step: float = 0.01, position_tolerance: float = 1.0,
                 heading_tolerance: float | None = None, stop_at_goal: bool = True,
                 stall_window: float = 20.0, stall_tolerance: float = STALL_TOLERANCE,
                 sensing_radius: float = 20.0, Y: float | None = None, X: float | str = AUTO,
                 coordination: str = "decentralized", name: str = "scenario",
                 description: str = "") -> None:
        settings = {key: value for key, value in locals().items() if key in _SETTINGS}
        # Scenario(world, vehicles): the fleet's way, for a sequence that is empty or holds a
        # vehicle (a tuple of three numbers is a start that is not a Pose).
        listed = start is not NOT_GIVEN and not isinstance(start, Pose) and vehicles is None \
            and (isinstance(start, Vehicle) or _is_sequence(start) and (
                not start or any(isinstance(v, Vehicle) for v in start)))
        if listed and (goal is not NOT_GIVEN or vehicle_radius is not NOT_GIVEN):
            # FleetScenario(world, vehicles, k) was the old order: say what to write now.
            key, value = ("goal", goal) if goal is not NOT_GIVEN else ("vehicle_radius",
                                                                       vehicle_radius)
            raise ScenarioError(f"{key}: a scenario whose vehicles are listed "
                                f"(Scenario(world, vehicles)) has none of its own (each "
                                f"vehicle has its {key.removeprefix('vehicle_')}); its settings "
                                f"are keywords (k=..., name=...), got {key} = {value!r}")
        if listed:
            start, vehicles = NOT_GIVEN, start
        object.__setattr__(self, "world", world)
        for key, value in settings.items():
            object.__setattr__(self, key, value)
        short = {key: value for key, value in
                 (("start", start), ("goal", goal), ("vehicle_radius", vehicle_radius))
                 if value is not NOT_GIVEN}
        problems: list[str] = []
        if vehicles is None:
            if "start" not in short:
                raise TypeError("Scenario() needs a start (one vehicle) or vehicles (a fleet)")
            vehicle = _unchecked_vehicle(start, short.get("goal", Pose()),
                                         short.get("vehicle_radius", 1.0))
            problems += vehicle._problems("", "vehicle_radius")
            vehicles = (vehicle,)
        elif short:
            vehicles = self._one_changed(vehicles, short)
            problems += vehicles[0]._problems("", "vehicle_radius")
        object.__setattr__(self, "vehicles", vehicles)
        self._validate(problems)

    @staticmethod
    def _one_changed(vehicles: object, short: dict[str, object]) -> tuple[Vehicle, ...]:
        """``vehicles`` (of one) with the short way's changes: what ``dataclasses.replace(
        scenario, start=...)`` passes."""
        if not _is_sequence(vehicles) or len(vehicles) != 1 \
                or not isinstance(vehicles[0], Vehicle):
            n = len(vehicles) if _is_sequence(vehicles) else "no"
            raise ScenarioError(f"{next(iter(short))}: a scenario of {n} vehicles has no "
                                f"single one; change vehicles[i] instead")
        v = vehicles[0]
        one = _unchecked_vehicle(short.get("start", v.start), short.get("goal", v.goal),
                                 short.get("vehicle_radius", v.radius))
        for key in ("k_u", "k_z", "k_phi"):
            object.__setattr__(one, key, getattr(v, key))
        return (one,)

    def _validate(self, problems: list[str]) -> None:
        if not isinstance(self.world, World):
            problems.append(f"world: must be a World, got {type(self.world).__name__}")
        vehicles = self.vehicles
        if isinstance(vehicles, Vehicle) or not _is_sequence(vehicles):
            problems.append(f"vehicles: must be a sequence of Vehicle, got "
                            f"{type(vehicles).__name__}")
            vehicles = ()
        vehicles = tuple(vehicles)
        if not vehicles and not problems:
            problems.append("vehicles: a scenario needs at least one vehicle")
        if len(vehicles) > MAX_VEHICLES:
            raise ScenarioError(f"vehicles: {len(vehicles)} vehicles; a scenario has at most "
                                f"{MAX_VEHICLES} (each vehicle is an object checked on "
                                f"construction; the fleet kernel is measured to 10 000)")
        for i, v in enumerate(vehicles):
            if not isinstance(v, Vehicle):
                problems.append(f"vehicles[{i}]: must be a Vehicle, got {type(v).__name__}")
        vehicles, gains = _own_gains_of_one(vehicles)
        for key, value in gains.items():
            object.__setattr__(self, key, value)
        object.__setattr__(self, "vehicles", vehicles)

        object.__setattr__(self, "k_phi",
                           _rule(problems, check_gains, self.k_phi, "k_phi") or (1.0, 1.0, 1.0))
        if self.max_rates is not None:
            rates = _rule(problems, check_gains, self.max_rates, "max_rates")
            object.__setattr__(self, "max_rates", self.max_rates if rates is None else rates)
        if not isinstance(self.law, str) or self.law not in LAWS:
            problems.append(f"law: must be one of {', '.join(map(repr, LAWS))}, got {shown(self.law)}")
        if check_speed_bound(self, problems):
            _rule(problems, check_number, self.max_speed, "max_speed")
        if self.approach_rate is not None:
            _rule(problems, _non_negative, self.approach_rate, "approach_rate")
        if not isinstance(self.stop_at_goal, bool | np.bool_):
            problems.append(f"stop_at_goal: must be true or false, got {describe(self.stop_at_goal)}")
        positive = ["k", "eps", "k_u", "k_z", "duration", "time_step", "position_tolerance",
                    "level_angle", "sensing_radius", "X"]
        for key, number in (("k", "a positive number"), ("X", "a number in (0, 1]")):
            value = getattr(self, key)
            if isinstance(value, str):
                if value != AUTO:
                    problems.append(f'{key}: must be {number} or "auto", got the string '
                                    f'{value!r}')
                positive.remove(key)  # "auto" stays as it is
        rules = {"k": check_exponent, "sensing_radius": check_length}
        for key in positive:
            _rule(problems, rules.get(key, check_number), getattr(self, key), key)
        non_negative = ["stall_window", "stall_tolerance", "k_l"]
        if self.Y is not None:
            non_negative.append("Y")
        for key in non_negative:
            _rule(problems, _non_negative, getattr(self, key), key)
        if self.heading_tolerance is not None:
            _rule(problems, check_number, self.heading_tolerance, "heading_tolerance")
            if len(vehicles) > 1:
                problems.append("heading_tolerance: a fleet has none (a fleet's arrival is by "
                                "position)")
        for key, choices in (("field_kind", FIELD_KINDS), ("coordination", COORDINATIONS)):
            value = getattr(self, key)
            if not isinstance(value, str) or value not in choices:
                problems.append(f"{key}: must be one of {', '.join(map(repr, choices))}, got "
                                f"{shown(value)}")
        _check_label(problems, self.name, self.description)
        if problems:
            raise ScenarioError(problems)
        for key in positive + non_negative:
            object.__setattr__(self, key, float(getattr(self, key)))
        if self.max_speed is not None and not isinstance(self.max_speed, str):
            object.__setattr__(self, "max_speed", float(self.max_speed))
        if self.approach_rate is not None:
            object.__setattr__(self, "approach_rate", float(self.approach_rate))
        if self.heading_tolerance is not None:
            object.__setattr__(self, "heading_tolerance", float(self.heading_tolerance))
        object.__setattr__(self, "stop_at_goal", bool(self.stop_at_goal))
        if not isinstance(self.X, str) and self.X > 1:
            problems.append(f"X: must be at most 1 (the product of the vehicle terms is at most "
                            f"1, and X > 1 would change the field of a vehicle alone), got "
                            f"{self.X:g}")
        if self.Y is None:
            object.__setattr__(self, "Y", self.sensing_radius**2)
        if self.time_step > self.duration:
            problems.append(
                f"time_step: {self.time_step:g} s is longer than the duration {self.duration:g} s"
            )
        else:
            try:
                steps = check_steps(self.duration, self.time_step, "duration")
            except DipolarNavError as err:
                problems.append(str(err))
            else:
                if steps * len(vehicles) > MAX_STEPS:
                    problems.append(
                        f"duration: {len(vehicles)} vehicles x {steps:.3g} steps of "
                        f"{self.time_step:g} s = {steps * len(vehicles):.3g} vehicle-steps; a "
                        f"fleet run takes at most {MAX_STEPS:.3g} (about a day at 1.5 us a "
                        f"vehicle-step): shorten the duration, lengthen the time step or fly "
                        f"fewer vehicles")
        problems += self._geometry_problems()
        if problems:
            raise ScenarioError(problems)

    def _geometry_problems(self) -> list[str]:
        """The world, free space, and the pairs of vehicles (starts, goals, sensing radius);
        one vehicle's lines name its start and goal the short way (``start.position``)."""
        problems: list[str] = []
        short = len(self.vehicles) == 1
        radii = self.radii
        # The world must leave room for the largest vehicle (the strictest test).
        problems += self.world.validate(float(radii.max()), prefix="world.")
        world = self.world
        m = len(world.obstacles)
        points = {key: np.array([getattr(v, key).position for v in self.vehicles])
                  for key in ("start", "goal")}
        with np.errstate(over="ignore", invalid="ignore"):  # huge coordinates: inf distances
            # World.distances of every vehicle at once, each with its own radius (the same
            # operations in the same order).
            clearance = {}
            for key, p in points.items():
                d = np.empty((len(p), m + 1))
                d[:, :m] = (np.linalg.norm(p[:, None, :] - world.centers, axis=-1)
                            - world.radii - radii[:, None])
                d[:, m] = world.radius - radii - np.linalg.norm(p, axis=-1)
                clearance[key] = d
            outside = np.any(clearance["start"] <= 0, axis=1) | np.any(clearance["goal"] <= 0,
                                                                       axis=1)
            bad = np.flatnonzero(outside)
            for i in bad[:_MAX_LISTED]:
                for key in ("start", "goal"):
                    d = clearance[key][i]
                    if np.any(d <= 0):
                        j = int(np.argmin(d))
                        what = ("is outside the workspace" if j == m
                                else f"is inside world.obstacles[{j}]")
                        where = "" if short else f"vehicles[{i}]."
                        problems.append(
                            f"{where}{key}.position: {points[key][i].tolist()} {what} "
                            f"for a vehicle of radius {radii[i]:g} (clearance {d[j]:.6g}); it "
                            f"must be in free space")
            if len(bad) > _MAX_LISTED:
                problems.append(f"vehicles: ... and {len(bad) - _MAX_LISTED} more vehicles "
                                f"that start or end outside free space")
            for key, p in points.items():
                for j, i, dist in _touching_pairs(p, radii, _MAX_LISTED):
                    reach = radii[j] + radii[i]
                    if j < 0:
                        what = ("overlap at the start" if key == "start"
                                else "have goals closer than the sum of their radii")
                        problems.append(f"vehicles: ... and {int(dist)} more pairs that {what}")
                    elif key == "start":
                        problems.append(
                            f"vehicles[{j}].start.position: overlaps vehicles[{i}] at the start "
                            f"(gap {dist - reach:.6g} between the spheres of radii "
                            f"{radii[j]:g} and {radii[i]:g})")
                    else:
                        problems.append(
                            f"vehicles[{j}].goal.position: {dist:.6g} from the goal of "
                            f"vehicles[{i}], not more than the sum of their radii "
                            f"{reach:g}: both can never be at their goals")
        if len(self.vehicles) > 1:
            order = np.argsort(radii)
            largest = radii[order[-1]] + radii[order[-2]]
            if self.sensing_radius <= largest:
                problems.append(
                    f"sensing_radius: {self.sensing_radius:g} is not larger than the sum of the "
                    f"radii of vehicles[{order[-2]}] and vehicles[{order[-1]}] ({largest:g}); "
                    f"a vehicle must sense another before they touch")
        return problems

    def __setstate__(self, state: dict) -> None:
        """Unpickle, also a pickle of the two types before they were one: a single
        scenario's (``start``, ``goal``, ``vehicle_radius``) or a fleet's (no
        ``heading_tolerance``, ``stall_tolerance``)."""
        state = dict(state)
        if "vehicles" not in state:
            state["vehicles"] = (_unchecked_vehicle(state.pop("start"), state.pop("goal"),
                                                    state.pop("vehicle_radius")),)
        else:
            state["vehicles"] = tuple(state["vehicles"])
        for key, default in _SETTINGS.items():
            state.setdefault(key, default)
        # An old fleet of one may hold its vehicle's own gains: the scenario's, as built.
        state["vehicles"], gains = _own_gains_of_one(state["vehicles"])
        state.update(gains)
        if state["Y"] is None:
            state["Y"] = float(state["sensing_radius"]) ** 2
        self.__dict__.update(state)

    # -- one vehicle, the short way -------------------------------------------------------
    @property
    def start(self) -> Pose:
        """The start of a scenario's one vehicle (``AttributeError`` for a fleet)."""
        return self._one().start

    @property
    def goal(self) -> Pose:
        """The goal of a scenario's one vehicle (``AttributeError`` for a fleet)."""
        return self._one().goal

    @property
    def vehicle_radius(self) -> float:
        """The radius of a scenario's one vehicle (``AttributeError`` for a fleet)."""
        return self._one().radius

    def _one(self) -> Vehicle:
        if len(self.vehicles) != 1:
            raise AttributeError(f"a scenario of {len(self.vehicles)} vehicles has no single "
                                 f"start, goal or vehicle_radius: see vehicles[i]")
        return self.vehicles[0]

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
        return check_steps(self.duration, self.time_step)

    @property
    def k_source(self) -> str:
        """``"auto"`` when ``k = "auto"``, else ``"given"``."""
        return AUTO if isinstance(self.k, str) else "given"

    def k_certificate(self, i: int = 0, *, grid=None):
        r"""The certificate of vehicle ``i``'s goal in the static world, with its radius:
        the smallest ``k`` of the grid for which the search of
        :func:`dipolarnav.model._certify.certify_k` finds the goal as the only minimum of
        :math:`V` (a numerical search, not a proof). Computed whatever ``k`` the scenario
        gives (so that a given ``k`` can be checked against it), and cached in the process
        by world, goal, vehicle radius, ``eps`` and field kind.

        Parameters
        ----------
        i : int
            The vehicle (default the first, the one of a single-vehicle scenario).
        grid : iterable of float, optional
            The ``k`` values to try (default :data:`dipolarnav.model._certify.AUTO_K_GRID`).

        Returns
        -------
        KCertificate
        """
        from ..model._certify import AUTO_K_GRID, certify_k

        v = self.vehicles[self._vehicle_index(i)]
        return certify_k(self.world, v.goal, v.radius, self.eps,
                         grid=AUTO_K_GRID if grid is None else grid, field_kind=self.field_kind)

    def vehicle_k(self, i: int) -> float:
        """The ``k`` vehicle ``i`` flies: ``k``, or for ``k = "auto"`` its certified one (the
        grid's largest when none is, as the certificate's summary says), in a coordinated
        fleet of two or more at least :data:`FLEET_AUTO_K`."""
        i = self._vehicle_index(i)
        if not isinstance(self.k, str):
            return self.k
        cert = self.k_certificate(i)
        k = cert.k if cert.k is not None else max(cert.grid)
        return max(k, FLEET_AUTO_K) if self.raises_auto_k else k

    @property
    def resolved_k(self) -> float:
        """The ``k`` a scenario of one vehicle flies (:meth:`vehicle_k`; a fleet's are
        :attr:`resolved_ks`)."""
        return self.vehicle_k(self._index_of_one("resolved_k"))

    @property
    def resolved_ks(self) -> np.ndarray:
        """Every vehicle's :meth:`vehicle_k`, shape ``(N,)``."""
        return np.array([self.vehicle_k(i) for i in range(self.n)], dtype=float)

    def k_summary(self) -> str | None:
        """For ``k = "auto"``, one line: the vehicles' certified ``k``, a fleet's floor, and
        that it is a numerical search, not a proof (``None`` for a given ``k``)."""
        if not isinstance(self.k, str):
            return None
        certified: dict[float | None, int] = {}
        for i in range(self.n):
            k = self.k_certificate(i).k
            certified[k] = certified.get(k, 0) + 1
        parts = [f"{k:g} for {n}" if k is not None else f"none of the grid for {n}"
                 for k, n in sorted(certified.items(), key=lambda kn: (kn[0] is None, kn[0]))]
        line = (f"each vehicle's k certified for its goal in the static world: "
                f"{', '.join(parts)} of {self.n} (a numerical search, not a proof)")
        if self.raises_auto_k:
            line += (f"; flown at least {FLEET_AUTO_K:g}, since the other vehicles are not in "
                     f"the certificate")
        return line

    @property
    def raises_auto_k(self) -> bool:
        """Whether ``k = "auto"`` is raised to :data:`FLEET_AUTO_K` (a coordinated fleet of
        two or more vehicles)."""
        return self.coordination == "decentralized" and self.n >= 2

    @property
    def parked_products(self) -> np.ndarray:
        r"""Every vehicle's product of vehicle terms :math:`C_i` with every vehicle at its
        goal, shape ``(N,)`` (1 for a vehicle with no goal within :math:`d_s` of its own).

        .. math::
            C_i = \prod_{j \ne i} \sigma\Big(\frac{|p_{di} - p_{dj}|^2 - (r_i + r_j)^2}
            {d_s^2 - (r_i + r_j)^2}\Big)
        """
        goals = np.array([v.goal.position for v in self.vehicles], dtype=float)
        log_c = np.zeros(self.n)
        if self.n >= 2:
            from scipy.spatial import cKDTree  # pairs within d_s only: no N x N matrix

            pairs = cKDTree(goals).query_pairs(self.sensing_radius, output_type="ndarray")
            if len(pairs):
                i, j = pairs[:, 0], pairs[:, 1]
                r = self.radii
                reach = (r[i] + r[j]) ** 2
                gap = ((goals[i] - goals[j]) ** 2).sum(axis=-1) - reach
                x = np.clip(gap / (self.sensing_radius**2 - reach), 0.0, 1.0)
                with np.errstate(divide="ignore"):
                    log_b = np.log1p(-((1.0 - x) ** 3))
                np.add.at(log_c, i, log_b)
                np.add.at(log_c, j, log_b)
        return np.exp(log_c)

    @functools.cached_property
    def cooperation_threshold(self) -> float:
        """The ``X`` the fleet flies: ``X``, or for ``X = "auto"``
        :data:`AUTO_X_FRACTION` of the smallest :attr:`parked_products`, at most
        :data:`AUTO_X_MAX`."""
        if not isinstance(self.X, str):
            return self.X
        # Goals never touch (refused), so C_i > 0; the floor only guards an underflow.
        return max(min(AUTO_X_MAX, AUTO_X_FRACTION * float(self.parked_products.min())),
                   np.finfo(float).tiny)

    @property
    def speed_bound(self) -> float | None:
        """The bound on :math:`|u|` the closed loop uses: ``max_speed``, or for
        ``max_speed = "auto"`` the workspace's radius over :data:`AUTO_SPEED_TIME`
        (``None``: no bound)."""
        if isinstance(self.max_speed, str):
            return self.world.radius / AUTO_SPEED_TIME
        return self.max_speed

    def gains(self, i: int) -> tuple[float, float, tuple[float, float, float]]:
        """``(k_u, k_z, k_phi)`` of vehicle ``i``: its own where set, else the scenario's."""
        v = self.vehicles[self._vehicle_index(i)]
        return (self.k_u if v.k_u is None else v.k_u, self.k_z if v.k_z is None else v.k_z,
                self.k_phi if v.k_phi is None else v.k_phi)

    def _vehicle_index(self, i: int) -> int:
        """``i`` as a vehicle's index, or one :class:`ScenarioError` line
        (:func:`~dipolarnav.model._limits.check_index`)."""
        return check_index(i, self.n, "this scenario of", ScenarioError)

    def _index_of_one(self, what: str) -> int:
        if self.n != 1:
            raise ScenarioError(f"{what}: a scenario of {self.n} vehicles has one per vehicle; "
                                f"use vehicle_scenario(i).{what}")
        return 0

    # -- building the closed loop ---------------------------------------------------------
    def field(self) -> DipolarField:
        """A scenario of one vehicle's field: a :class:`DipolarField`, or a
        :class:`ClassicField` (with :attr:`resolved_k`). A fleet's vehicle ``i``'s static
        field is ``vehicle_scenario(i).field()``."""
        self._index_of_one("field()")
        k = self.resolved_k
        if self.field_kind == "classic":
            return ClassicField(self.world, self.goal, vehicle_radius=self.vehicle_radius, k=k)
        return DipolarField(self.world, self.goal, vehicle_radius=self.vehicle_radius, k=k,
                            eps=self.eps)

    def controller(self) -> DipolarController:
        """A scenario of one vehicle's :class:`DipolarController` (its law, gains and
        bounds)."""
        return DipolarController(self.field(), k_u=self.k_u, k_z=self.k_z, k_phi=self.k_phi,
                                 law=self.law, max_speed=self.speed_bound,
                                 max_rates=self.max_rates, level_angle=self.level_angle,
                                 k_l=self.k_l, approach_rate=self.approach_rate)

    def flat_field_warning(self) -> str | None:
        r"""Why the field is numerically flat at the start, or ``None`` if it is not.

        Flat: in double precision :math:`V` rounds to 0 or to 1 at the start, or
        :math:`|\nabla V|` underflows there, or :math:`V` changes by less than its own
        resolution over the whole way to the goal. Then the law has no direction to follow
        (the vehicle flies straight on), or the Lyapunov check cannot see :math:`V` change.
        The message names ``field.k`` and the range of ``k`` that is representable at the
        start. ``dipolarnav validate`` prints it as a warning, and :func:`simulate` warns
        with it (:class:`~dipolarnav.FlatFieldWarning`). One vehicle's (a fleet's vehicle
        ``i``: ``vehicle_scenario(i).flat_field_warning()``).

        Examples
        --------
        >>> import dipolarnav as dn
        >>> dn.scenarios.paper().flat_field_warning() is None
        True
        >>> flat = dn.scenarios.paper().replace(k=1000).flat_field_warning()
        >>> flat.partition(" at ")[0]
        'field.k = 1000: the field is numerically flat'
        >>> flat.rpartition("; ")[2]
        'k from 0.056 to 7.9 is representable there'
        """
        return flat_field_problem(self.field(), self.start.position, name="field.k")

    def replace(self, **changes) -> Scenario:
        """A copy with some fields changed (validated again); for one vehicle also ``start``,
        ``goal`` and ``vehicle_radius``.

        ``Y`` follows a new ``sensing_radius`` unless it is given too or was set apart from
        the default :math:`d_s^2`.
        """
        if "sensing_radius" in changes and "Y" not in changes \
                and self.Y == self.sensing_radius**2:
            changes["Y"] = None
        return dataclasses.replace(self, **changes)

    def _with_start(self, start: Pose) -> Scenario:
        """A copy of a scenario of one vehicle with another start, not validated again: the
        caller has checked that ``start`` is in free space (batches of many vehicles in one
        world)."""
        v = self._one()
        new = object.__new__(Scenario)
        new.__dict__.update(self.__dict__)
        new.__dict__.pop("cooperation_threshold", None)
        object.__setattr__(new, "vehicles", (_unchecked_vehicle(start, v.goal, v.radius),))
        return new

    @classmethod
    def of_one(cls, scenario: Scenario) -> Scenario:
        """The scenario itself: one vehicle is the ``N = 1`` case of this type (kept for code
        written when a fleet was a type of its own).

        Raises
        ------
        TypeError
            If ``scenario`` is not a :class:`Scenario`.
        """
        if not isinstance(scenario, Scenario):
            raise TypeError(f"Scenario.of_one() takes a Scenario, got "
                            f"{type(scenario).__name__}")
        return scenario

    def vehicle_scenario(self, i: int) -> Scenario:
        """Vehicle ``i`` alone in the static world, with its own gains and the ``k`` it
        flies (:meth:`vehicle_k`): the single-vehicle scenario of its static field; for a
        scenario of one vehicle, the scenario itself.

        Raises
        ------
        ScenarioError
            ``i`` is not an integer or not a vehicle of this scenario (negative indices count
            from the end).
        """
        i = self._vehicle_index(i)
        if self.n == 1:
            return self
        v = self.vehicles[i]
        k_u, k_z, k_phi = self.gains(i)
        shared = {key: getattr(self, key) for key in _SETTINGS
                  if key not in ("k", "k_u", "k_z", "k_phi", *FLEET_SETTINGS)}
        return Scenario(self.world, v.start, v.goal, v.radius, k=self.vehicle_k(i), k_u=k_u,
                        k_z=k_z, k_phi=k_phi, **shared)


#: Each setting of a :class:`Scenario` (every field but the world and the vehicles) and its
#: default, as ``Scenario.__init__`` gives them.
_SETTINGS = {key: p.default for key, p in inspect.signature(Scenario.__init__).parameters.items()
             if p.kind is inspect.Parameter.KEYWORD_ONLY and key != "vehicles"}
#: The settings only a fleet uses: one vehicle has no other to sense, so they change nothing
#: for it.
FLEET_SETTINGS = ("sensing_radius", "Y", "X", "coordination")


def set_fleet_settings(scenario: Scenario) -> dict[str, object]:
    """The settings only a fleet uses (``sensing_radius``, ``Y``, ``X``, ``coordination``)
    that a scenario sets apart from their defaults (``Y``'s: :math:`d_s^2`), in that order."""
    return {key: getattr(scenario, key) for key in FLEET_SETTINGS
            if getattr(scenario, key) != (scenario.sensing_radius**2 if key == "Y"
                                          else _SETTINGS[key])}


def _is_sequence(value: object) -> bool:
    return isinstance(value, Sequence) and not isinstance(value, str)


def _own_gains_of_one(vehicles: tuple) -> tuple[tuple, dict[str, object]]:
    """One vehicle's own gains are the scenario's (one way to write them, the short way's:
    the ``N = 1`` case has nothing to share): the vehicles without them and the gains it
    sets (``vehicles`` as they are, and none, for a fleet or no own gains)."""
    if len(vehicles) != 1:
        return vehicles, {}
    v = vehicles[0]
    gains = {key: getattr(v, key, None) for key in ("k_u", "k_z", "k_phi")}
    gains = {key: value for key, value in gains.items() if value is not None}
    if not gains:
        return vehicles, {}
    # type(v), not the module's name: an unpickled class may have left its module.
    one = object.__new__(type(v))
    for key in ("start", "goal", "radius", "k_u", "k_z", "k_phi"):
        object.__setattr__(one, key, getattr(v, key) if key not in gains else None)
    return (one,), gains


def _unchecked_vehicle(start: object, goal: object, radius: object) -> Vehicle:
    """A :class:`Vehicle` not validated yet (the scenario checks it, naming its values the
    short way)."""
    v = object.__new__(Vehicle)
    for key, value in (("start", start), ("goal", goal), ("radius", radius), ("k_u", None),
                       ("k_z", None), ("k_phi", None)):
        object.__setattr__(v, key, value)
    return v


#: The old names of the two types (a fleet was a type of its own): thin aliases.
FleetScenario = Scenario
FleetVehicle = Vehicle


def check_speed_bound(scenario: object, problems: list[str]) -> bool:
    """The bounds of a frozen :class:`Scenario` as it takes them: ``inf`` is "no bound" for
    ``max_speed`` and ``approach_rate`` (a scenario file cannot write ``None``) and becomes
    ``None``; a string ``max_speed`` must be ``"auto"``.

    Returns whether ``max_speed`` is a value still to be checked as a number.
    """
    for key in ("max_speed", "approach_rate"):
        value = getattr(scenario, key)
        if isinstance(value, float | int) and value == math.inf:
            object.__setattr__(scenario, key, None)
    if isinstance(scenario.max_speed, str):
        if scenario.max_speed != AUTO:
            problems.append(f'max_speed: must be a positive number, "auto" or none, got the '
                            f'string {shown(scenario.max_speed)}')
        return False
    return scenario.max_speed is not None


def _check_label(problems: list[str], name: object, description: object) -> None:
    """A scenario's ``name`` (a non-empty string) and ``description`` (a string)."""
    if not isinstance(name, str) or not name:
        problems.append(f"name: must be a non-empty string, got {shown(name)}")
    if not isinstance(description, str):
        problems.append(f"description: must be a string, got {shown(description)}")


def _non_negative(value: object, name: str) -> float:
    return check_number(value, name, bound="non-negative")

