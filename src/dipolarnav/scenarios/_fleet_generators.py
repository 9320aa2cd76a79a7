r"""The standard fleet scenarios: antipodal swap, crossing streams, random fleets.

Each generator returns a validated :class:`Scenario`; keywords that are not the
generator's own (``k``, ``sensing_radius``, ``time_step``...) are passed to it.

- :func:`antipodal`: :math:`N` starts spread evenly on a sphere of radius :math:`\rho`
  (a golden spiral; or a circle in the horizontal plane), each goal at the antipode, start
  and goal headings along the chord, so every path crosses the centre.
- :func:`crossing`: streams of vehicles, one behind the other, whose straight paths cross
  at the origin.
- :func:`random_fleet`: random starts and goals, with a minimum spacing, in a random world
  of :func:`dipolarnav.worlds.random_world`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .._errors import ScenarioError
from ..model._limits import as_points, describe, shown
from ..model._world import Pose, World
from ._scenario import MAX_VEHICLES, Scenario, Vehicle
from .worlds import _in_ball, _rng, random_world

__all__ = ["LAYOUTS", "antipodal", "chord_attitude", "crossing", "random_fleet"]

#: Where :func:`antipodal` puts its starts.
LAYOUTS = ("sphere", "circle")

#: The random stream of :func:`random_fleet` (the world uses the stream of
#: :func:`random_world`, the single-vehicle start another one).
_FLEET_STREAM = 2
_MAX_TRIES = 2000


def _count(name: str, value: object, least: int = 1, *, most: int | None = MAX_VEHICLES) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < least:
        raise ScenarioError(f"{name}: must be an integer of at least {least}, got "
                            f"{describe(value)}")
    if most is not None and value > most:
        raise ScenarioError(f"{name}: {describe(int(value))} vehicles; a fleet has at most "
                            f"{most} (each vehicle is an object checked on construction; "
                            f"the fleet kernel is measured to 10 000)")
    return int(value)


def _positive(name: str, value: object) -> float:
    try:
        x = float(value) if not isinstance(value, bool | str) else math.nan
    except (TypeError, ValueError, OverflowError):
        x = math.nan
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating) \
            or not math.isfinite(x) or x <= 0:
        raise ScenarioError(f"{name}: must be a finite positive number, got {describe(value)}")
    return x


def chord_attitude(direction: Sequence[float]) -> np.ndarray:
    r"""The attitude ``(0, phi2, phi3)`` whose heading is ``direction`` (bank zero).

    With :math:`h = (\cos\phi_3\cos\phi_2, \sin\phi_3\cos\phi_2, -\sin\phi_2)`:
    :math:`\phi_3 = \operatorname{atan2}(h_y, h_x)`,
    :math:`\phi_2 = \operatorname{atan2}(-h_z, \sqrt{h_x^2 + h_y^2})`.

    Parameters
    ----------
    direction : array_like, shape (3,)
        Any non-zero vector.

    Returns
    -------
    ndarray, shape (3,)
    """
    d = as_points(direction, "direction", max_ndim=1)
    if not (np.all(np.isfinite(d)) and np.any(d != 0)):
        raise ScenarioError(f"direction: must be a finite non-zero vector, got {d.tolist()}")
    return np.array([0.0, math.atan2(-d[2], math.hypot(d[0], d[1])),
                     math.atan2(d[1], d[0]) + 0.0])


def _sphere_points(n: int) -> np.ndarray:
    """``n`` unit vectors spread evenly on the sphere: the golden (Fibonacci) spiral."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    ring = np.sqrt(1.0 - z * z)
    theta = math.pi * (3.0 - math.sqrt(5.0)) * np.arange(n)
    return np.stack([ring * np.cos(theta), ring * np.sin(theta), z], axis=1)


def _circle_points(n: int) -> np.ndarray:
    """``n`` unit vectors evenly spaced on the horizontal circle (``z = 0``)."""
    theta = 2.0 * math.pi * np.arange(n) / n
    return np.stack([np.cos(theta), np.sin(theta), np.zeros(n)], axis=1)


def antipodal(n: int, rho: float = 60.0, *, layout: str = "sphere",
              world: World | None = None, radius: float = 1.0, **fleet) -> Scenario:
    r"""The antipodal swap: :math:`N` vehicles on a sphere, each bound for its antipode.

    Vehicle :math:`i` starts at :math:`\rho\, u_i` and its goal is :math:`-\rho\, u_i`, with
    start and goal headings along the chord :math:`-u_i` (bank zero). With
    ``layout="sphere"`` the :math:`u_i` follow the golden spiral,
    :math:`z_i = 1 - (2i + 1)/N`, azimuth :math:`i\,\pi (3 - \sqrt 5)`; with
    ``layout="circle"`` they are evenly spaced on the horizontal circle, azimuth
    :math:`2\pi i / N` (a fleet symmetric under rotation by :math:`2\pi/N` about the
    vertical).

    Parameters
    ----------
    n : int
        Number of vehicles, at least 1.
    rho : float
        Radius of the sphere of starts (default 60).
    layout : {"sphere", "circle"}
        Where the starts lie (default the golden spiral on the sphere).
    world : World, optional
        Default: a workspace of radius 150 without obstacles.
    radius : float
        Every vehicle's radius (default 1).
    **fleet
        Further :class:`Scenario` fields (``k``, ``sensing_radius``...).

    Returns
    -------
    Scenario
        Named ``antipodal-<n>``.

    Raises
    ------
    ScenarioError
        For an invalid argument, or a fleet that does not validate (vehicles too close on a
        small sphere, starts outside the workspace...).
    """
    n = _count("n", n)
    rho = _positive("rho", rho)
    if not isinstance(layout, str) or layout not in LAYOUTS:
        raise ScenarioError(f"layout: must be one of {', '.join(map(repr, LAYOUTS))}, "
                            f"got {shown(layout)}")
    u = _sphere_points(n) if layout == "sphere" else _circle_points(n)
    vehicles = []
    for ui in u:
        attitude = chord_attitude(-ui)
        vehicles.append(Vehicle(Pose(rho * ui, attitude), Pose(-rho * ui, attitude),
                                     radius=radius))
    fleet.setdefault("name", f"antipodal-{n}")
    fleet.setdefault("description", f"dipolarnav.fleet.antipodal({n}, rho={rho:g}, "
                                    f"layout={layout!r})")
    return Scenario(world if world is not None else World(150.0), tuple(vehicles), **fleet)


def crossing(streams: int, per_stream: int, *, rho: float = 60.0, spacing: float = 10.0,
             world: World | None = None, radius: float = 1.0, **fleet) -> Scenario:
    r"""Streams of vehicles whose straight paths cross at the origin.

    Stream :math:`s` (of ``streams``) flies along the horizontal direction
    :math:`d_s = (\cos\theta_s, \sin\theta_s, 0)`, :math:`\theta_s = \pi s / \text{streams}`,
    so neighbouring streams cross at :math:`\pi / \text{streams}`. Its :math:`m`-th vehicle
    (:math:`m = 0` leads) starts at :math:`-(\rho + m\,\delta)\, d_s` and is bound for
    :math:`(\rho + (P - 1 - m)\,\delta)\, d_s`, :math:`P` = ``per_stream``,
    :math:`\delta` = ``spacing``: the stream keeps its order and its spacing, start and goal
    headings along :math:`d_s`.

    Parameters
    ----------
    streams : int
        Number of streams, at least 1.
    per_stream : int
        Vehicles per stream, at least 1.
    rho : float
        Distance of each stream's leader from the crossing (default 60).
    spacing : float
        Distance between consecutive vehicles of a stream (default 10).
    world : World, optional
        Default: a workspace of radius 150 without obstacles.
    radius : float
        Every vehicle's radius (default 1).
    **fleet
        Further :class:`Scenario` fields.

    Returns
    -------
    Scenario
        Named ``crossing-<streams>x<per_stream>``; vehicle ``s * per_stream + m``.

    Raises
    ------
    ScenarioError
        For an invalid argument or a fleet that does not validate.
    """
    streams = _count("streams", streams)
    per_stream = _count("per_stream", per_stream)
    _count("streams x per_stream", streams * per_stream)
    rho = _positive("rho", rho)
    spacing = _positive("spacing", spacing)
    vehicles = []
    for s in range(streams):
        theta = math.pi * s / streams
        d = np.array([math.cos(theta), math.sin(theta), 0.0])
        attitude = chord_attitude(d)
        for m in range(per_stream):
            start = -(rho + m * spacing) * d + 0.0  # + 0.0: no -0.0 in the coordinates
            goal = (rho + (per_stream - 1 - m) * spacing) * d
            vehicles.append(Vehicle(Pose(start, attitude), Pose(goal, attitude),
                                         radius=radius))
    fleet.setdefault("name", f"crossing-{streams}x{per_stream}")
    fleet.setdefault("description", f"dipolarnav.fleet.crossing({streams}, {per_stream}, "
                                    f"rho={rho:g}, spacing={spacing:g})")
    return Scenario(world if world is not None else World(150.0), tuple(vehicles), **fleet)


class _SpacingGrid:
    """Points (rows of ``points`` as they are added) in cells a little wider than ``reach``,
    so that only the 27 cells about a point can hold one closer than ``reach``."""

    def __init__(self, reach: float, points: np.ndarray):
        self.cell = reach * (1.0 + 1e-9)
        self.reach = reach
        self.points = points
        self.cells: dict[tuple[int, int, int], list[int]] = {}

    def _key(self, p: np.ndarray) -> tuple[int, int, int]:
        return tuple(int(c) for c in np.floor(p / self.cell))

    def add(self, i: int) -> None:
        if self.reach > 0:
            self.cells.setdefault(self._key(self.points[i]), []).append(i)

    def clear(self, p: np.ndarray) -> bool:
        """Whether ``p`` is at least ``reach`` from every point added."""
        if self.reach <= 0:
            return True
        kx, ky, kz = self._key(p)
        near = [j for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)
                for j in self.cells.get((kx + dx, ky + dy, kz + dz), ())]
        if not near:
            return True
        return bool(np.all(np.linalg.norm(p[None] - self.points[near], axis=-1) >= self.reach))


def random_fleet(seed: int, n: int, *, min_spacing: float = 5.0, clearance: float = 2.0,
                 min_goal_distance: float = 20.0, radius: float = 1.0,
                 elevation: Sequence[float] = (-math.pi / 6, math.pi / 6),
                 world: World | None = None, workspace_radius: float = 150.0,
                 n_obstacles: int = 3, obstacle_radius: Sequence[float] = (5.0, 20.0),
                 **fleet) -> Scenario:
    r"""Random starts and goals, with a minimum spacing, in a random world.

    The world is :func:`dipolarnav.worlds.random_world` ``(seed, ...)`` unless given. Each
    vehicle's start and goal are drawn uniformly in the workspace, rejected until their
    clearance to the static world is at least ``clearance``, they are at least
    ``min_goal_distance`` apart, and the gap between this vehicle's sphere and every earlier
    vehicle's is at least ``min_spacing`` (starts among starts, goals among goals). Start
    and goal attitudes have bank zero, azimuth uniform in :math:`(-\pi, \pi]` and elevation
    uniform in ``elevation``. The draws come from their own stream
    ``numpy.random.default_rng([seed, 2])``, so the same arguments give the same fleet on
    any machine.

    Parameters
    ----------
    seed : int
        Non-negative.
    n : int
        Number of vehicles, at least 1.
    min_spacing : float
        Least gap between two vehicles' spheres at the start, and at the goals (default 5).
    clearance : float
        Least clearance of a start or goal to the obstacles and the boundary (default 2).
    min_goal_distance : float
        Least distance from a vehicle's start to its goal (default 20).
    radius : float
        Every vehicle's radius (default 1).
    elevation : (float, float)
        Range of the start and goal elevations (default ±30°).
    world : World, optional
        The world; default a random one.
    workspace_radius, n_obstacles, obstacle_radius
        The random world's (defaults 150, 3, (5, 20)).
    **fleet
        Further :class:`Scenario` fields.

    Returns
    -------
    Scenario
        Named ``random-fleet-<seed>-<n>``.

    Raises
    ------
    ScenarioError
        For an invalid argument, or when 2000 draws found no place for a vehicle.
    """
    rng = _rng(seed, _FLEET_STREAM)
    n = _count("n", n)
    for name, v in (("min_spacing", min_spacing), ("clearance", clearance),
                    ("min_goal_distance", min_goal_distance)):
        try:
            x = float(v) if isinstance(v, int | float | np.integer | np.floating) else math.nan
        except OverflowError:
            x = math.nan
        if isinstance(v, bool) or not math.isfinite(x) or x < 0:
            raise ScenarioError(f"{name}: must be a finite non-negative number, got "
                                f"{describe(v)}")
    try:
        lo, hi = (float(v) for v in elevation)
    except (TypeError, ValueError, OverflowError):
        raise ScenarioError(f"elevation: must be two numbers [low, high], got "
                            f"{describe(elevation)}") from None
    if not -math.pi / 2 < lo <= hi < math.pi / 2:
        raise ScenarioError(f"elevation: must lie strictly between -pi/2 and pi/2 with "
                            f"low <= high, got {[lo, hi]}")
    if world is not None and not isinstance(world, World):
        raise TypeError(f"world: must be a World (or None: a random world), got "
                        f"{type(world).__name__}")
    if world is None:
        world = random_world(seed, workspace_radius=workspace_radius, n_obstacles=n_obstacles,
                             obstacle_radius=obstacle_radius, vehicle_radius=radius)
    reach = 2 * radius + min_spacing  # least distance between two centres
    starts = np.empty((n, 3))
    goals = np.empty((n, 3))
    placed = (_SpacingGrid(reach, starts), _SpacingGrid(reach, goals))
    for i in range(n):
        for _ in range(_MAX_TRIES // 100):
            pts = _in_ball(rng, world.radius, 200).reshape(100, 2, 3)
            ok = np.all(np.min(world.distances(pts, radius), axis=-1) >= clearance, axis=1)
            ok &= np.linalg.norm(pts[:, 0] - pts[:, 1], axis=1) >= min_goal_distance
            # The first of the draws far enough from every earlier start and goal (a grid
            # finds the earlier ones that can be near: linear in n, the same draws taken).
            chosen = next((int(k) for k in np.flatnonzero(ok)
                           if placed[0].clear(pts[k, 0]) and placed[1].clear(pts[k, 1])), None)
            if chosen is not None:
                starts[i], goals[i] = pts[chosen]
                placed[0].add(i)
                placed[1].add(i)
                break
        else:
            raise ScenarioError(
                f"n: no place for vehicle {i} of {n} (spacing {min_spacing:g}, clearance "
                f"{clearance:g}) after {_MAX_TRIES} draws; use fewer vehicles or less spacing")
    angles = rng.uniform([lo, -math.pi, lo, -math.pi], [hi, math.pi, hi, math.pi], size=(n, 4))
    vehicles = tuple(
        Vehicle(Pose(starts[i], (0.0, angles[i, 0], angles[i, 1])),
                     Pose(goals[i], (0.0, angles[i, 2], angles[i, 3])), radius=radius)
        for i in range(n))
    fleet.setdefault("name", f"random-fleet-{seed}-{n}")
    fleet.setdefault("description", f"dipolarnav.fleet.random_fleet({seed}, {n})")
    return Scenario(world, vehicles, **fleet)
