"""The world: a spherical workspace with spherical obstacles, and poses in it."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from .._errors import DipolarNavError, FreeSpaceError
from ._angles import heading_of
from ._limits import MAX_LENGTH, as_points, check_length, check_number, describe

__all__ = ["Sphere", "World", "Pose", "Clearance"]


def _finite_vector(value: Iterable[float], name: str, size: int = 3, *,
                   length: bool = False) -> np.ndarray:
    """``size`` finite real numbers (not strings, not booleans); with ``length``, each a
    coordinate within :data:`~dipolarnav.model._limits.MAX_LENGTH`."""
    if isinstance(value, np.ndarray) and value.dtype == np.float64 and value.shape == (size,):
        # The common case (a batch's starts, rows of an array): three checks in Python, not
        # a dozen small NumPy calls; anything wrong goes on to the checks that name it.
        items = value.tolist()
        if all(math.isfinite(v) for v in items) and (
                not length or all(abs(v) <= MAX_LENGTH for v in items)):
            return value.copy()
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError, OverflowError):
        raise DipolarNavError(f"{name}: must be {size} numbers, got {describe(value)}") from None
    if raw.shape != (size,):
        raise DipolarNavError(f"{name}: must be {size} numbers, got shape {raw.shape}")
    if raw.dtype.kind not in "iuf" or not isinstance(value, np.ndarray):
        # Strings, booleans (NumPy makes [True, 0, 0] integers), objects: each one checked.
        items = raw.tolist() if isinstance(value, np.ndarray) else list(value)
        for i, v in enumerate(items):
            check_number(v, f"{name}[{i}]", bound="")
    try:
        arr = raw.astype(float)
    except OverflowError:  # integers of hundreds of digits
        arr = np.array([check_number(v, f"{name}[{i}]", bound="")
                        for i, v in enumerate(raw.tolist())])
    if not np.all(np.isfinite(arr)):
        raise DipolarNavError(f"{name}: must be finite, got {arr.tolist()}")
    if length and not np.all(np.abs(arr) <= MAX_LENGTH):  # the loop names the coordinate
        for i, v in enumerate(arr.tolist()):
            check_length(v, f"{name}[{i}]", bound="")
    return arr


@dataclass(frozen=True, eq=False)
class Sphere:
    """A spherical obstacle.

    Parameters
    ----------
    center : array_like, shape (3,)
        Centre in the earth-fixed NED frame.
    radius : float
        Radius, positive.

    Raises
    ------
    ValueError
        If the centre is not three finite numbers or the radius is not positive.
    """

    center: np.ndarray
    radius: float

    def __init__(self, center: Sequence[float], radius: float):
        c = _finite_vector(center, "obstacle center", length=True)
        c.setflags(write=False)
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "radius", check_length(radius, "obstacle radius"))

    def __repr__(self) -> str:
        return f"Sphere(center={self.center.tolist()}, radius={self.radius:g})"

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Sphere)
            and bool(np.array_equal(self.center, other.center))
            and self.radius == other.radius
        )

    def __hash__(self) -> int:
        return hash((tuple(self.center.tolist()), self.radius))


@dataclass(frozen=True)
class Clearance:
    """Signed distance of the vehicle's sphere to the nearest obstacle or the boundary.

    ``distance`` is positive in free space, zero on contact, negative when overlapping.
    ``nearest`` is the index of the obstacle, or ``None`` for the workspace boundary.
    """

    distance: float
    nearest: int | None

    @property
    def nearest_name(self) -> str:
        """``"obstacle i"`` or ``"boundary"``."""
        return "boundary" if self.nearest is None else f"obstacle {self.nearest}"


@dataclass(frozen=True, eq=False)
class World:
    r"""A spherical workspace of radius ``radius`` centred at the origin, with obstacles.

    Free space for a vehicle of radius :math:`r` is where every obstacle function
    :math:`g_i(p) = |p - c_i|^2 - (r + r_i)^2` and the workspace function
    :math:`\beta_0(p) = (R - r)^2 - |p|^2` are positive.

    Parameters
    ----------
    radius : float
        Workspace radius :math:`R`, positive.
    obstacles : iterable of Sphere, optional
        The obstacles (any number, including none).

    Examples
    --------
    >>> from dipolarnav import World, Sphere
    >>> world = World(150.0, [Sphere((-33, 91, 23), 10)])
    >>> round(world.clearance((0, 0, 0), vehicle_radius=1.0).distance, 3)
    88.494
    """

    radius: float
    obstacles: tuple[Sphere, ...] = field(default=())

    def __init__(self, radius: float, obstacles: Iterable[Sphere] = ()):
        object.__setattr__(self, "radius", check_length(radius, "workspace radius"))
        try:
            obs = tuple(obstacles)
        except TypeError:
            raise TypeError(f"obstacles must be an iterable of Sphere, got "
                            f"{type(obstacles).__name__}") from None
        for i, o in enumerate(obs):
            if not isinstance(o, Sphere):
                raise TypeError(f"obstacle {i} must be a Sphere, got {type(o).__name__}")
        object.__setattr__(self, "obstacles", obs)

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, World)
            and self.radius == other.radius
            and self.obstacles == other.obstacles
        )

    def __hash__(self) -> int:
        return hash((self.radius, self.obstacles))

    @property
    def centers(self) -> np.ndarray:
        """Obstacle centres, shape ``(m, 3)``."""
        if not self.obstacles:
            return np.zeros((0, 3))
        return np.array([o.center for o in self.obstacles])

    @property
    def radii(self) -> np.ndarray:
        """Obstacle radii, shape ``(m,)``."""
        return np.array([o.radius for o in self.obstacles], dtype=float)

    def distances(self, p: np.ndarray, vehicle_radius: float) -> np.ndarray:
        """Signed distances of the vehicle's sphere at ``p`` to each obstacle and the boundary.

        Parameters
        ----------
        p : array_like, shape (..., 3)
        vehicle_radius : float

        Returns
        -------
        ndarray, shape (..., m + 1)
            Columns ``0..m-1`` are the obstacles, the last column is the boundary.
        """
        p = as_points(p, "p", max_ndim=None)
        vehicle_radius = check_length(vehicle_radius, "vehicle_radius", bound="non-negative")
        d_obs = (
            np.linalg.norm(p[..., None, :] - self.centers, axis=-1) - self.radii - vehicle_radius
        )
        d_bnd = self.radius - vehicle_radius - np.linalg.norm(p, axis=-1)
        return np.concatenate([d_obs, np.asarray(d_bnd)[..., None]], axis=-1)

    def clearance(self, p: Sequence[float], vehicle_radius: float) -> Clearance:
        """Signed distance of the vehicle's sphere at ``p`` to the nearest obstacle or boundary.

        Parameters
        ----------
        p : array_like, shape (3,)
            Vehicle centre.
        vehicle_radius : float
            Radius of the vehicle's bounding sphere.

        Returns
        -------
        Clearance
            ``distance`` (positive in free space) and ``nearest`` (obstacle index or
            ``None`` for the boundary).
        """
        d = self.distances(_finite_vector(p, "position"), vehicle_radius)
        i = int(np.argmin(d))
        return Clearance(float(d[i]), None if i == len(self.obstacles) else i)

    def check_free(self, p: Sequence[float], vehicle_radius: float, what: str = "point") -> None:
        """Raise :class:`FreeSpaceError` unless ``p`` is in free space.

        Parameters
        ----------
        p : array_like, shape (3,)
        vehicle_radius : float
        what : str
            How to call the point in the message (e.g. ``"start position"``).

        Raises
        ------
        FreeSpaceError
            Naming the obstacle the vehicle's sphere overlaps, or the boundary.
        """
        p = _finite_vector(p, what)
        d = self.distances(p, vehicle_radius)
        bad = np.flatnonzero(d <= 0)
        if bad.size:
            i = int(bad[np.argmin(d[bad])])
            where = _where(self, i)
            raise FreeSpaceError(
                f"{what} {p.tolist()} is not in free space: the vehicle's sphere "
                f"(radius {vehicle_radius:g}) {where} (clearance {d[i]:.6g})"
            )

    def validate(self, vehicle_radius: float, *, prefix: str = "") -> list[str]:
        """Problems with this world for a vehicle of the given radius (empty when valid).

        Navigation-function theory needs obstacles that are disjoint even when grown by
        the vehicle's radius, and that lie strictly inside the workspace shrunk by it. Here
        the gap between two obstacle surfaces, and between an obstacle and the boundary,
        must exceed the vehicle's diameter, so that the vehicle can pass.

        Parameters
        ----------
        vehicle_radius : float
        prefix : str
            Put before the names of the world's parts in the messages: with ``"world."``
            an obstacle is ``world.obstacles[i]``, the key path of a scenario file.

        Returns
        -------
        list of str
            One line per problem, each starting with the part it is about
            (``obstacles[i]``, or ``radius`` when the vehicle does not fit).
        """
        problems = []
        c, rad = self.centers, self.radii
        vehicle = check_length(vehicle_radius, "vehicle_radius", bound="non-negative")
        room = 2 * vehicle
        inner = self.radius - vehicle
        if inner <= 0:
            problems.append(
                f"{prefix}radius: the workspace (radius {self.radius:g}) has no room for a "
                f"vehicle of radius {vehicle_radius:g}"
            )
        # Each comparison is made in floating point where the rounding error cannot change
        # its outcome, and else exactly (the inputs are floats: fractions.Fraction holds
        # them exactly), so that large coordinates cannot hide an overlap.
        norms = np.linalg.norm(c, axis=1)
        wall_gaps = self.radius - norms - rad
        wall_bounds = _ROUNDING * (self.radius + norms + rad + room)
        for i in range(len(rad)):
            wall_gap = wall_gaps[i]
            if not _exceeds(wall_gap - room, wall_bounds[i],
                            lambda i=i: _inside_exactly(c[i], rad[i], self.radius, vehicle)):
                problems.append(
                    f"{prefix}obstacles[{i}]: the obstacle (center {c[i].tolist()}, radius "
                    f"{rad[i]:g}) does not lie inside the workspace of radius {self.radius:g} "
                    f"(gap {wall_gap:.6g} to the boundary, the vehicle needs more than "
                    f"{room:g})"
                )
            # One vectorised pass per obstacle (1000 obstacles validate in ~0.05 s).
            dist = np.linalg.norm(c[i + 1:] - c[i], axis=1)
            gaps = dist - rad[i] - rad[i + 1:]
            bounds = _ROUNDING * (dist + rad[i] + rad[i + 1:] + room)
            close = np.abs(gaps - room) <= bounds
            bad = gaps - room <= 0
            for j in np.flatnonzero(close | bad) + i + 1:
                gap = gaps[j - i - 1]
                if close[j - i - 1]:
                    exact = _pair_margin_exactly(c[i], rad[i], c[j], rad[j], vehicle)
                    if exact > 0:
                        continue
                    # gap - room = (d^2 - S^2) / (d + S): the numerator exact, so the gap
                    # is right to a few digits even where the float difference cancels.
                    gap = room + float(exact) / (dist[j - i - 1] + rad[i] + rad[j] + room)
                problems.append(
                    f"{prefix}obstacles[{j}]: overlaps {prefix}obstacles[{i}] (gap {gap:.6g} "
                    f"between surfaces, the vehicle needs more than {room:g})"
                )
        return problems


#: Bound on the relative rounding error of a float gap |c_i - c_j| - r_i - r_j - 2r (a few
#: ulps, with a wide margin): outcomes within it are decided exactly.
_ROUNDING = 16 * float(np.finfo(float).eps)


def _exceeds(margin: float, bound: float, exact) -> bool:
    """``margin > 0``, from the float value where its error ``bound`` cannot matter."""
    if margin > bound:
        return True
    if margin < -bound:
        return False
    return exact()


def _pair_margin_exactly(ci, ri, cj, rj, vehicle) -> Fraction:
    """``|c_i - c_j|^2 - (r_i + r_j + 2r)^2``, exactly: positive when the vehicle passes."""
    d2 = sum((Fraction(a) - Fraction(b)) ** 2 for a, b in zip(ci.tolist(), cj.tolist(),
                                                               strict=True))
    reach = Fraction(ri) + Fraction(rj) + 2 * Fraction(vehicle)
    return d2 - reach * reach


def _inside_exactly(ci, ri, radius, vehicle) -> bool:
    """``R - |c_i| - r_i > 2r``, exactly."""
    room = Fraction(radius) - Fraction(ri) - 2 * Fraction(vehicle)
    return room > 0 and sum(Fraction(a) ** 2 for a in ci.tolist()) < room * room


def _where(world: World, i: int) -> str:
    if i == len(world.obstacles):
        return f"reaches the workspace boundary (radius {world.radius:g})"
    o = world.obstacles[i]
    return f"touches obstacle {i} (center {o.center.tolist()}, radius {o.radius:g})"


@dataclass(frozen=True, eq=False)
class Pose:
    """A position and an attitude.

    Parameters
    ----------
    position : array_like, shape (3,)
        ``(x, y, z)`` in the earth-fixed NED frame (x North, y East, z Down).
    attitude : array_like, shape (3,)
        Euler angles ``(bank, elevation, azimuth)`` = ``(phi1, phi2, phi3)`` in radians.
    """

    position: np.ndarray
    attitude: np.ndarray

    def __init__(self, position: Sequence[float] = (0.0, 0.0, 0.0),
                 attitude: Sequence[float] = (0.0, 0.0, 0.0)):
        p = _finite_vector(position, "pose position", length=True)
        a = _finite_vector(attitude, "pose attitude")
        p.setflags(write=False)
        a.setflags(write=False)
        object.__setattr__(self, "position", p)
        object.__setattr__(self, "attitude", a)

    @classmethod
    def _of_checked_rows(cls, states: np.ndarray) -> list[Pose]:
        """The poses of the rows of ``states`` (n, 6): float64, finite, each coordinate
        within ``MAX_LENGTH`` (the caller has checked). They are views of one read-only
        copy: a batch of thousands of starts, without validating each row again."""
        rows = np.array(states, dtype=np.float64)
        rows.setflags(write=False)
        poses = []
        for row in rows:
            pose = object.__new__(cls)
            object.__setattr__(pose, "position", row[:3])
            object.__setattr__(pose, "attitude", row[3:])
            poses.append(pose)
        return poses

    @classmethod
    def from_state(cls, state: Sequence[float]) -> Pose:
        """The pose of a state ``[x, y, z, phi1, phi2, phi3]``.

        Parameters
        ----------
        state : array_like, shape (6,)

        Returns
        -------
        Pose
        """
        s = _finite_vector(state, "state", 6)
        return cls(s[:3], s[3:])

    @property
    def state(self) -> np.ndarray:
        """The state ``[x, y, z, phi1, phi2, phi3]``, shape ``(6,)``."""
        return np.concatenate([self.position, self.attitude])

    @property
    def heading(self) -> np.ndarray:
        """Unit body x axis in the earth frame, ``[c3 c2, s3 c2, -s2]``."""
        _, e, a = self.attitude.tolist()
        return np.array(heading_of(e, a))

    def __repr__(self) -> str:
        return f"Pose(position={self.position.tolist()}, attitude={self.attitude.tolist()})"

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Pose)
            and bool(np.array_equal(self.position, other.position))
            and bool(np.array_equal(self.attitude, other.attitude))
        )

    def __hash__(self) -> int:
        return hash((tuple(self.position.tolist()), tuple(self.attitude.tolist())))
