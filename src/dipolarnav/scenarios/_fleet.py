r"""A fleet scenario: many vehicles in one world, each with its own goal, radius and gains.

Every vehicle flies its own decentralized dipolar navigation function (see
:mod:`dipolarnav.engines._fleet_reference` for the mathematics), in which the other vehicles within
its sensing radius :math:`d_s` are moving obstacles. The scenario holds what defines such a
run and checks, on construction, everything that would make it meaningless: besides the
checks of a single-vehicle :class:`~dipolarnav.Scenario`, two vehicles overlapping at the
start, two goals closer than the sum of the radii (both vehicles can never be at their goals
at once) and a sensing radius that does not exceed :math:`r_i + r_j` for every pair (the
vehicle terms :math:`S_{ij} = d_s^2 - (r_i + r_j)^2` must be positive).
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._errors import DipolarNavError, ScenarioError
from ..laws import LAWS, LEVEL_ANGLE
from ..model._limits import (
    MAX_STEPS,
    check_exponent,
    check_gains,
    check_length,
    check_number,
    check_steps,
    shown,
)
from ..model._world import Pose, World
from ._scenario import (
    AUTO_SPEED_TIME,
    FIELD_KINDS,
    FieldwiseEquality,
    Scenario,
    _check_label,
    check_speed_bound,
)

__all__ = ["COORDINATIONS", "FleetScenario", "FleetVehicle", "MAX_VEHICLES"]

#: Most vehicles in one fleet (each is an object checked on construction; the fleet kernel
#: is measured to 10 000).
MAX_VEHICLES = 100_000
#: Problems of one kind (vehicles out of free space, overlapping pairs) listed before a count.
_MAX_LISTED = 10

#: How the vehicles take each other into account: ``"decentralized"`` (each vehicle's field
#: has the others within its sensing radius as moving obstacles) or ``"none"`` (each vehicle
#: flies the single-vehicle field and ignores the others: the baseline).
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
        radius = _rule(problems, check_length, self.radius, f"{prefix}radius",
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
    k : float or "auto"
        Field exponent, or ``"auto"`` (the default): each vehicle's goal is certified against
        the static world with the vehicle's own radius (:func:`dipolarnav.model._certify.certify_k`,
        a numerical search, not a proof) and each vehicle flies its own certified ``k``
        (:meth:`vehicle_k`; the fleet kernel takes ``k`` per vehicle), in a coordinated
        fleet of two or more at least :data:`FLEET_AUTO_K` (8). The other vehicles' terms
        are not in the certificate: they can still make minima, and the floor is what
        removes those measured in random fleets (docs/fleet.md).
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
    X : float or "auto"
        Threshold of the cooperation term, in :math:`(0, 1]`: the term acts while the
        product of the vehicle terms :math:`C_i` is below :math:`X`. ``"auto"`` (the
        default; :attr:`cooperation_threshold`): half the smallest :math:`C_i` with every
        vehicle at its goal, at most 0.5, so that no vehicle is pushed off its goal by
        neighbours parked at theirs (with :math:`X = 0.5` a crowd of goals closer than
        :math:`d_s` pushes every vehicle off its own).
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
        ``"paper"``), with ``max_speed``, ``max_rates``, ``level_angle``, ``k_l`` and
        ``approach_rate`` as for one vehicle (:class:`~dipolarnav.Scenario`).
    stall_window : float
        A vehicle that has not arrived is stalled when its closest approach to its goal
        improved by less than 1% over the last ``stall_window`` seconds (default 20; 0
        switches the check off). When every vehicle flying that has not arrived is
        stalled at once the fleet is jammed (``jam_time``, the first); the run goes on (jams
        can clear), and the fleet is deadlocked if it is still jammed when the run ends,
        unless :func:`~dipolarnav.fleet.simulate_fleet` is given ``stop_on_deadlock=True``:
        then the run ends at the first jam, a deadlock.
    duration : float
        Simulated time limit in seconds (default 250).
    time_step : float
        RK4 step in seconds (default 0.01).
    position_tolerance : float
        A vehicle has arrived once it is this close to its goal (default 1); it has reached
        it if it is still this close at the end of the run (else ``left_goal``).
    stop_at_goal : bool
        End the run when every vehicle in the world has arrived (default True); False: fly
        on to ``duration``, so that ``reached`` means at its goal at the end of the whole
        run (:func:`~dipolarnav.fleet.simulate_fleet`'s ``until_all_arrived`` overrides it).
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
    k: float | str = "auto"
    eps: float = 0.1
    k_u: float = 5e-3
    k_z: float = 2e4
    k_phi: tuple[float, float, float] = (8.0, 8.0, 8.0)
    sensing_radius: float = 20.0
    Y: float | None = None
    X: float | str = "auto"
    coordination: str = "decentralized"
    field_kind: str = "dipolar"
    law: str = "paper"
    max_speed: float | str | None = "auto"
    max_rates: tuple[float, float, float] | None = None
    level_angle: float = LEVEL_ANGLE
    k_l: float = 0.05
    approach_rate: float | None = 0.5
    stall_window: float = 20.0
    duration: float = 250.0
    time_step: float = 0.01
    position_tolerance: float = 1.0
    stop_at_goal: bool = True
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
        if len(vehicles) > MAX_VEHICLES:
            raise ScenarioError(f"vehicles: {len(vehicles)} vehicles; a fleet has at most "
                                f"{MAX_VEHICLES} (each vehicle is an object checked on "
                                f"construction; the fleet kernel is measured to 10 000)")
        for i, v in enumerate(vehicles):
            if not isinstance(v, FleetVehicle):
                problems.append(f"vehicles[{i}]: must be a FleetVehicle, got "
                                f"{type(v).__name__}")
        kp = _rule(problems, check_gains, self.k_phi, "k_phi")
        object.__setattr__(self, "k_phi", kp if kp is not None else (1.0, 1.0, 1.0))
        rules = {"k": check_exponent, "sensing_radius": check_length}
        positive = ["k", "eps", "k_u", "k_z", "sensing_radius", "duration", "time_step",
                    "position_tolerance", "X"]
        if isinstance(self.X, str):
            if self.X != "auto":
                problems.append(f'X: must be a number in (0, 1] or "auto", got the string '
                                f'{self.X!r}')
            positive.remove("X")
        if isinstance(self.k, str):
            if self.k != "auto":
                problems.append(f'k: must be a positive number or "auto", got the string '
                                f'{self.k!r}')
            positive.remove("k")  # "auto" stays as it is
        checked = {key: _rule(problems, rules.get(key, check_number), getattr(self, key), key)
                   for key in positive}
        if self.Y is not None:
            checked["Y"] = _rule(problems, check_number, self.Y, "Y", bound="non-negative")
        if not isinstance(self.coordination, str) or self.coordination not in COORDINATIONS:
            problems.append(f"coordination: must be one of "
                            f"{', '.join(map(repr, COORDINATIONS))}, got {shown(self.coordination)}")
        if not isinstance(self.field_kind, str) or self.field_kind not in FIELD_KINDS:
            problems.append(f"field_kind: must be one of {', '.join(map(repr, FIELD_KINDS))}, "
                            f"got {shown(self.field_kind)}")
        if not isinstance(self.law, str) or self.law not in LAWS:
            problems.append(f"law: must be one of {', '.join(map(repr, LAWS))}, got {shown(self.law)}")
        if check_speed_bound(self, problems):
            checked["max_speed"] = _rule(problems, check_number, self.max_speed, "max_speed")
        if self.max_rates is not None:
            checked["max_rates"] = _rule(problems, check_gains, self.max_rates, "max_rates")
        checked["level_angle"] = _rule(problems, check_number, self.level_angle, "level_angle")
        if self.approach_rate is not None:
            checked["approach_rate"] = _rule(problems, check_number, self.approach_rate,
                                             "approach_rate", bound="non-negative")
        for key in ("k_l", "stall_window"):
            checked[key] = _rule(problems, check_number, getattr(self, key), key,
                                 bound="non-negative")
        _check_label(problems, self.name, self.description)
        if not isinstance(self.stop_at_goal, bool | np.bool_):
            problems.append(f"stop_at_goal: must be true or false, got "
                            f"{shown(self.stop_at_goal)}")
        else:
            object.__setattr__(self, "stop_at_goal", bool(self.stop_at_goal))
        if problems:
            raise ScenarioError(problems)
        for key, value in checked.items():
            object.__setattr__(self, key, value)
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
            steps = _rule(problems, lambda v, key: check_steps(v, self.time_step, key),
                          self.duration, "duration")
            if steps is not None and steps * len(vehicles) > MAX_STEPS:
                problems.append(
                    f"duration: {len(vehicles)} vehicles x {steps:.3g} steps of "
                    f"{self.time_step:g} s = {steps * len(vehicles):.3g} vehicle-steps; a fleet "
                    f"run takes at most {MAX_STEPS:.3g} (about a day at 1.5 us a vehicle-step): "
                    f"shorten the duration, lengthen the time step or fly fewer vehicles")
        problems += self._geometry_problems()
        if problems:
            raise ScenarioError(problems)

    def _geometry_problems(self) -> list[str]:
        """The world, free space, and the pairs of vehicles (starts, goals, sensing radius)."""
        problems: list[str] = []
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
                        problems.append(
                            f"vehicles[{i}].{key}.position: {points[key][i].tolist()} {what} "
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
        return "auto" if isinstance(self.k, str) else "given"

    def k_certificate(self, i: int):
        """The certificate of vehicle ``i``'s goal against the static world, with its radius
        (:func:`dipolarnav.model._certify.certify_k`; cached), whatever ``k`` the fleet gives."""
        from ..model._certify import certify_k

        v = self.vehicles[i]
        return certify_k(self.world, v.goal, v.radius, self.eps, field_kind=self.field_kind)

    def vehicle_k(self, i: int) -> float:
        """The ``k`` vehicle ``i`` flies: ``k``, or for ``k = "auto"`` its certified one (the
        grid's largest when none is), in a coordinated fleet of two or more at least
        :data:`FLEET_AUTO_K`."""
        if not isinstance(self.k, str):
            return self.k
        cert = self.k_certificate(i)
        k = cert.k if cert.k is not None else max(cert.grid)
        return max(k, FLEET_AUTO_K) if self.raises_auto_k else k

    def k_summary(self) -> str | None:
        """For ``k = "auto"``, one line: the vehicles' certified ``k``, the fleet's floor, and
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
        """The bound on every vehicle's :math:`|u|`: ``max_speed``, or for ``max_speed =
        "auto"`` the workspace's radius over 7.5 s (``None``: no bound)."""
        if isinstance(self.max_speed, str):
            return self.world.radius / AUTO_SPEED_TIME
        return self.max_speed

    @property
    def resolved_ks(self) -> np.ndarray:
        """Every vehicle's :meth:`vehicle_k`, shape ``(N,)``."""
        return np.array([self.vehicle_k(i) for i in range(self.n)], dtype=float)

    def gains(self, i: int) -> tuple[float, float, tuple[float, float, float]]:
        """``(k_u, k_z, k_phi)`` of vehicle ``i``: its own where set, else the fleet's."""
        v = self.vehicles[i]
        return (self.k_u if v.k_u is None else v.k_u, self.k_z if v.k_z is None else v.k_z,
                self.k_phi if v.k_phi is None else v.k_phi)

    @classmethod
    def of_one(cls, scenario: Scenario) -> FleetScenario:
        """A single-vehicle scenario as a fleet of one, the ``N = 1`` case of this type.

        Every setting carries over; the fleet's stall rule (closest approach, not the
        logit of ``V``) replaces ``stall_tolerance``. A fleet of one flies what
        :func:`dipolarnav.simulate` flies, bit for bit for a law without a vector form
        (tests/test_fleet_kernel.py).

        Raises
        ------
        ScenarioError
            For a ``heading_tolerance``, which a fleet has not.
        """
        if not isinstance(scenario, Scenario):
            raise TypeError(f"FleetScenario.of_one() takes a Scenario, got "
                            f"{type(scenario).__name__}")
        if scenario.heading_tolerance is not None:
            raise ScenarioError("heading_tolerance: a fleet has none (arrival is by position)"
                                "; set it to None to fly this scenario as a fleet of one")
        shared = {f.name: getattr(scenario, f.name) for f in dataclasses.fields(cls)
                  if f.name not in ("world", "vehicles") and hasattr(scenario, f.name)}
        vehicle = FleetVehicle(scenario.start, scenario.goal, scenario.vehicle_radius)
        return cls(scenario.world, (vehicle,), **shared)

    def vehicle_scenario(self, i: int) -> Scenario:
        """Vehicle ``i`` alone in the static world, with its own gains and the ``k`` it
        flies (:meth:`vehicle_k`): the single-vehicle scenario of its static field, which
        for a fleet of one is the fleet itself (:meth:`of_one` undoes it)."""
        v = self.vehicles[i]
        k_u, k_z, k_phi = self.gains(i)
        shared = {f.name: getattr(self, f.name) for f in dataclasses.fields(Scenario)
                  if f.name not in ("world", "start", "goal", "vehicle_radius", "k", "k_u",
                                    "k_z", "k_phi") and hasattr(self, f.name)}
        k = self.k if self.n == 1 else self.vehicle_k(i)
        return Scenario(self.world, v.start, v.goal, v.radius, k=k, k_u=k_u, k_z=k_z,
                        k_phi=k_phi, **shared)

    def replace(self, **changes) -> FleetScenario:
        """A copy with some fields changed (validated again).

        ``Y`` follows a new ``sensing_radius`` unless it is given too or was set apart from
        the default :math:`d_s^2`.
        """
        if "sensing_radius" in changes and "Y" not in changes \
                and self.Y == self.sensing_radius**2:
            changes["Y"] = None
        return dataclasses.replace(self, **changes)

