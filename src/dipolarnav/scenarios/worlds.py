r"""Random worlds and start poses, reproducible from a seed.

The defaults are the paper's settings: a workspace of radius 150 with three spherical
obstacles of radius 5 to 20, the goal at the origin, a vehicle of radius 1.

Each function draws from its own stream, ``numpy.random.default_rng([seed, stream])``
(PCG64), so a world depends only on its seed and its arguments, on any machine; and the
start drawn for world seed 7 does not change when the world's settings do.

Examples
--------
>>> from dipolarnav import worlds
>>> world = worlds.random_world(7)
>>> len(world.obstacles), world.validate(vehicle_radius=1.0)
(3, [])
>>> worlds.random_world(7) == world
True
>>> scenario = worlds.random_scenario(7)
>>> scenario.world == world
True
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .._errors import DipolarNavError, ScenarioError
from ..model._limits import check_length, describe
from ..model._world import Pose, Sphere, World
from ._scenario import Scenario

__all__ = ["random_world", "random_start", "random_goal", "random_scenario"]

_WORLD_STREAM = 0
_START_STREAM = 1
_GOAL_STREAM = 2
_MAX_TRIES = 2000


def _rng(seed: int, stream: int) -> np.random.Generator:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or not 0 <= seed < 2**128:
        raise ScenarioError(f"seed: must be a non-negative integer below 2**128, got "
                            f"{describe(seed)}")
    return np.random.default_rng([int(seed), stream])


def _range(name: str, value: Sequence[float], *, positive: bool = True) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError, OverflowError):
        raise ScenarioError(f"{name}: must be two numbers [low, high], got {describe(value)}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi or (positive and lo <= 0):
        kind = "positive " if positive else ""
        raise ScenarioError(f"{name}: must be two finite {kind}numbers with low <= high, "
                            f"got {[lo, hi]}")
    return lo, hi


def _is_number(v) -> bool:
    """A real number of finite size (an integer of 400 digits is not one)."""
    if not isinstance(v, int | float | np.integer | np.floating) or isinstance(v, bool):
        return False
    try:
        float(v)
    except OverflowError:
        return False
    return True


def _non_negative(name: str, v) -> None:
    if not (_is_number(v) and math.isfinite(float(v)) and v >= 0):
        raise ScenarioError(f"{name}: must be a finite non-negative number, got {describe(v)}")


def _goal(goal) -> Pose:
    if goal is not None and not isinstance(goal, Pose):
        raise TypeError(f"goal must be a Pose, got {type(goal).__name__}")
    return goal or Pose()


def _in_ball(rng: np.random.Generator, radius: float, n: int) -> np.ndarray:
    """``n`` points uniform in the ball of ``radius`` about the origin."""
    direction = rng.normal(size=(n, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    return direction * (radius * rng.random(n) ** (1 / 3))[:, None]


def _world_options(workspace_radius=150.0, n_obstacles=3, obstacle_radius=(5.0, 20.0),
                   vehicle_radius=1.0, gap=1.0, goal_clearance=5.0) -> tuple[float, float]:
    """Check :func:`random_world`'s keywords (the first problem, naming the keyword); returns
    the radius range."""
    lo, hi = _range("obstacle_radius", obstacle_radius)
    if isinstance(n_obstacles, bool) or not isinstance(n_obstacles, int | np.integer) \
            or n_obstacles < 0:
        raise ScenarioError(f"n_obstacles: must be a non-negative integer, got {describe(n_obstacles)}")
    for name, v in (("vehicle_radius", vehicle_radius), ("gap", gap),
                    ("goal_clearance", goal_clearance)):
        _non_negative(name, v)
    if not (_is_number(workspace_radius) and math.isfinite(float(workspace_radius))
            and workspace_radius > 0):
        raise ScenarioError(f"workspace_radius: must be a finite positive number, got "
                            f"{describe(workspace_radius)}")
    try:  # before any draw: a radius whose squares overflow would only warn on the way
        check_length(workspace_radius, "workspace_radius")
    except DipolarNavError as err:
        raise ScenarioError(str(err)) from None
    # Balls of radius r_i + gap/2 are disjoint and inside the ball of radius R - gap/2: their
    # volumes bound the count (before any draw: 10^12 obstacles would be drawn for ever).
    half = float(gap) / 2
    most = math.floor(max(workspace_radius - half, 0.0) ** 3 / (lo + half) ** 3)
    if n_obstacles > most:
        raise ScenarioError(f"n_obstacles: {describe(int(n_obstacles))} obstacles of radius at "
                            f"least {lo:g} do not fit in a workspace of radius "
                            f"{workspace_radius:g} (their volumes alone exceed it: at most "
                            f"{most})")
    return lo, hi


def _start_options(vehicle_radius=1.0, clearance=2.0, min_goal_distance=20.0,
                   bank=(-math.pi / 6, math.pi / 6), elevation=(-math.pi / 3, math.pi / 3),
                   azimuth=(-math.pi, math.pi)) -> list[tuple[float, float]]:
    """Check :func:`random_start`'s keywords (the first problem, naming the keyword); returns
    the angle ranges."""
    for name, v in (("vehicle_radius", vehicle_radius), ("clearance", clearance),
                    ("min_goal_distance", min_goal_distance)):
        _non_negative(name, v)
    ranges = [_range(name, v, positive=False)
              for name, v in (("bank", bank), ("elevation", elevation), ("azimuth", azimuth))]
    if not -math.pi / 2 < ranges[1][0] <= ranges[1][1] < math.pi / 2:
        raise ScenarioError(f"elevation: must lie strictly between -pi/2 and pi/2, "
                            f"got {list(ranges[1])}")
    return ranges


def random_world(seed: int, *, workspace_radius: float = 150.0, n_obstacles: int = 3,
                 obstacle_radius: Sequence[float] = (5.0, 20.0), vehicle_radius: float = 1.0,
                 gap: float = 1.0, goal: Pose | None = None,
                 goal_clearance: float = 5.0) -> World:
    r"""A valid random world: disjoint spherical obstacles inside a spherical workspace.

    Radii are uniform in ``obstacle_radius``; centres uniform in the ball where an obstacle
    of that radius fits. A draw is rejected (and drawn again) unless, for a vehicle of
    radius :math:`r`:

    .. math::
        |c_i - c_j| - r_i - r_j > 2r + \text{gap}, \qquad
        R - |c_i| - r_i > 2r + \text{gap}, \qquad
        |c_i - p_d| - r_i - r \ge \text{goal\_clearance},

    so the world passes :meth:`World.validate` with room to spare and the goal is clear.

    Parameters
    ----------
    seed : int
        Non-negative; the same seed and arguments give the same world.
    workspace_radius : float
        :math:`R` (default 150, the paper's).
    n_obstacles : int
        Number of obstacles (default 3).
    obstacle_radius : (float, float)
        Range of the radii (default 5 to 20).
    vehicle_radius : float
        :math:`r` (default 1).
    gap : float
        Room between obstacles, and between an obstacle and the boundary, beyond the
        vehicle's diameter (default 1).
    goal : Pose, optional
        Goal (default: the origin).
    goal_clearance : float
        Least clearance of the goal (default 5).

    Returns
    -------
    World

    Raises
    ------
    ScenarioError
        For an invalid argument, or when the obstacles cannot be placed (too many or too
        large for the workspace): after 2000 rejected draws for one obstacle.
    """
    rng = _rng(seed, _WORLD_STREAM)
    lo, hi = _world_options(workspace_radius, n_obstacles, obstacle_radius, vehicle_radius, gap,
                            goal_clearance)
    goal_p = _goal(goal).position
    room = 2 * vehicle_radius + gap
    centers: list[np.ndarray] = []
    radii: list[float] = []
    for i in range(int(n_obstacles)):
        for _ in range(_MAX_TRIES):
            r = float(rng.uniform(lo, hi))
            reach = workspace_radius - r - room
            if reach <= 0:
                continue
            c = _in_ball(rng, reach, 1)[0]
            if np.linalg.norm(c - goal_p) - r - vehicle_radius < goal_clearance:
                continue
            if centers:
                gaps = np.linalg.norm(np.array(centers) - c, axis=1) - np.array(radii) - r
                if np.any(gaps <= room):
                    continue
            centers.append(c)
            radii.append(r)
            break
        else:
            raise ScenarioError(
                f"n_obstacles: could not place obstacle {i} of {n_obstacles} (radius "
                f"{lo:g} to {hi:g}) in a workspace of radius {workspace_radius:g} after "
                f"{_MAX_TRIES} draws; use fewer or smaller obstacles")
    return World(workspace_radius, [Sphere(c, r) for c, r in zip(centers, radii, strict=True)])


def random_start(seed: int, world: World, *, vehicle_radius: float = 1.0,
                 goal: Pose | None = None, clearance: float = 2.0,
                 min_goal_distance: float = 20.0,
                 bank: Sequence[float] = (-math.pi / 6, math.pi / 6),
                 elevation: Sequence[float] = (-math.pi / 3, math.pi / 3),
                 azimuth: Sequence[float] = (-math.pi, math.pi)) -> Pose:
    r"""A random start pose in the free space of ``world``.

    The position is uniform in the workspace, rejected until its clearance (for a vehicle
    of radius ``vehicle_radius``) is at least ``clearance`` and it lies at least
    ``min_goal_distance`` from the goal. The angles are uniform in their ranges (radians;
    elevation away from :math:`\pm\pi/2`, where the Euler angles are singular).

    Parameters
    ----------
    seed : int
        Non-negative; the same seed, world and arguments give the same pose.
    world : World
    vehicle_radius : float
        Default 1.
    clearance : float
        Smallest clearance of the start (default 2).
    min_goal_distance : float
        Smallest distance of the start to the goal (default 20).
    goal : Pose, optional
        Goal (default: the origin).
    bank : (float, float)
        Range of the bank angle (default ±30°).
    elevation : (float, float)
        Range of the elevation (default ±60°).
    azimuth : (float, float)
        Range of the azimuth (default: all headings).

    Returns
    -------
    Pose

    Raises
    ------
    TypeError
        If ``world`` is not a :class:`World`.
    ScenarioError
        For an invalid argument, or if 2000 draws found no such point.
    """
    if not isinstance(world, World):
        raise TypeError(f"random_start() takes a World, got {type(world).__name__}; for a "
                        f"random one use worlds.random_world(seed)")
    rng = _rng(seed, _START_STREAM)
    ranges = _start_options(vehicle_radius, clearance, min_goal_distance, bank, elevation, azimuth)
    goal_p = _goal(goal).position
    # Candidates in blocks: one vectorised clearance test per block.
    for _ in range(_MAX_TRIES // 100):
        points = _in_ball(rng, world.radius, 100)
        d = world.distances(points, vehicle_radius)
        ok = (np.min(d, axis=-1) >= clearance) & (
            np.linalg.norm(points - goal_p, axis=1) >= min_goal_distance)
        if np.any(ok):
            p = points[int(np.argmax(ok))]
            angles = [rng.uniform(lo, hi) for lo, hi in ranges]
            return Pose(p, angles)
    raise ScenarioError(f"clearance: no start point with clearance {clearance:g} at least "
                        f"{min_goal_distance:g} from the goal in {_MAX_TRIES} draws")


def random_goal(seed: int, *, workspace_radius: float = 150.0, reach: float = 0.6,
                bank: Sequence[float] = (-math.pi / 6, math.pi / 6),
                elevation: Sequence[float] = (-math.pi / 4, math.pi / 4),
                azimuth: Sequence[float] = (-math.pi, math.pi)) -> Pose:
    r"""A random goal pose: a position uniform in the ball of radius ``reach * workspace_radius``
    about the centre, angles uniform in their ranges (radians).

    Draw it before the world (:func:`random_world` takes it as ``goal`` and keeps its
    obstacles ``goal_clearance`` away from it); :func:`random_scenario` does so with
    ``random_goal=True``.

    Parameters
    ----------
    seed : int
        Non-negative; its own stream, so the goal of seed 7 does not change the world or the
        start of seed 7 (both are drawn from their own streams).
    workspace_radius : float
        :math:`R` (default 150).
    reach : float
        The goal lies within ``reach * R`` of the centre (default 0.6), in ``(0, 1)``.
    bank, elevation, azimuth : (float, float)
        Ranges of the goal's angles (default ±30°, ±45°, all headings); the elevation strictly
        between :math:`-\pi/2` and :math:`\pi/2`.

    Returns
    -------
    Pose

    Raises
    ------
    ScenarioError
        For an invalid argument.

    Examples
    --------
    >>> from dipolarnav import worlds
    >>> goal = worlds.random_goal(3)
    >>> bool(np.linalg.norm(goal.position) <= 0.6 * 150)
    True
    >>> worlds.random_goal(3) == goal
    True
    """
    rng = _rng(seed, _GOAL_STREAM)
    ranges = _start_options(bank=bank, elevation=elevation, azimuth=azimuth)
    _world_options(workspace_radius)
    if not (_is_number(reach) and 0 < reach < 1):
        raise ScenarioError(f"reach: must be a number between 0 and 1, got {reach!r}")
    p = _in_ball(rng, float(reach) * float(workspace_radius), 1)[0]
    return Pose(p, [rng.uniform(lo, hi) for lo, hi in ranges])


_draw_goal = random_goal  # random_scenario's keyword of the same name hides the function


def random_scenario(seed: int, base: Scenario | None = None, *, start_seed: int | None = None,
                    random_goal: bool = False, **world_options) -> Scenario:
    """``base`` (default: the paper's scenario) with a random world and start.

    Parameters
    ----------
    seed : int
        Seed of the world (:func:`random_world`) and, unless ``start_seed`` is given, of
        the start (:func:`random_start`).
    base : Scenario, optional
        Gains, field, vehicle, goal and integration settings (default: :class:`Scenario`'s
        defaults, which arrive; :func:`dipolarnav.scenarios.paper` for the paper's law).
    start_seed : int, optional
        Seed of the start, if it should differ from the world's.
    random_goal : bool
        Draw the goal too (:func:`random_goal`, from the world's seed, before the world);
        default: ``base``'s goal.
    **world_options
        Passed to :func:`random_world` (``n_obstacles``, ``obstacle_radius``,
        ``workspace_radius``, ``gap``, ``goal_clearance``).

    Returns
    -------
    Scenario
        Named ``random-<seed>``.
    """
    if base is None:
        # The defaults that arrive (k = "auto", the bounds, the settling approach), with the
        # paper's gains; scenarios.paper() as the base gives the paper's own law.
        base = Scenario(world=World(150.0), start=Pose((100.0, 0.0, 0.0)))
    elif not isinstance(base, Scenario):
        raise TypeError(f"random_scenario() takes a Scenario as base, got {type(base).__name__}; "
                        f"for the built-in one use dn.scenarios.paper()")
    goal = base.goal
    if random_goal:
        goal = _draw_goal(seed, workspace_radius=world_options.get("workspace_radius", 150.0))
    world = random_world(seed, vehicle_radius=base.vehicle_radius, goal=goal, **world_options)
    start = random_start(seed if start_seed is None else start_seed, world,
                         vehicle_radius=base.vehicle_radius, goal=goal)
    return base.replace(world=world, start=start, goal=goal, name=f"random-{seed}",
                        description=f"dipolarnav.worlds.random_scenario({seed})")
