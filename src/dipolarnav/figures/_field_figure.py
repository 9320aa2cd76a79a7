r"""Pictures of the field: level sets of ``V`` and streamlines of ``-grad V`` on a plane.

A :class:`Plane` is an axis-aligned plane (``x = c``, ``y = c`` or ``z = c``).
:func:`field_slice` samples a :class:`~dipolarnav.DipolarField` on a grid over the plane's
section of the workspace (points outside free space are masked, not evaluated), and
:func:`field_figure` draws it: filled level sets of ``V``, streamlines of the in-plane part of
``-grad V`` (direction only: ``|grad V|`` spans many orders of magnitude), the sections of the
obstacles and of the workspace boundary, the goal and the in-plane part of the dipole axis
``n``.

Examples
--------
>>> import dipolarnav as dn
>>> from dipolarnav.plotting import Plane, field_slice
>>> plane = Plane.parse("y=-3.5")
>>> plane.axis, plane.offset, plane.in_plane
('y', -3.5, ('x', 'z'))
>>> s = field_slice(dn.scenarios.paper(), plane, resolution=21)
>>> s.value.shape, bool(s.free.any())
((21, 21), True)
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from matplotlib.colors import BoundaryNorm
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle

from .._errors import DipolarNavError
from ..model._field import DipolarField
from ..model._limits import describe
from ..scenarios._scenario import Scenario

__all__ = ["Plane", "FieldSlice", "field_slice", "field_figure", "default_levels", "ANCHOR_LEVELS"]

_AXES = ("x", "y", "z")
#: Most grid points along each axis of a slice (16 M points, about 6 GB of field arrays).
MAX_RESOLUTION = 4000
_AXIS_NAMES = {"x": "x (north)", "y": "y (east)", "z": "z (down)"}


@dataclass(frozen=True)
class Plane:
    """An axis-aligned plane ``axis = offset``.

    Parameters
    ----------
    axis : {"x", "y", "z"}
        The axis normal to the plane.
    offset : float
        Where the plane cuts that axis.

    Raises
    ------
    DipolarNavError
        For an unknown axis or an offset that is not a finite number.
    """

    axis: str
    offset: float

    def __post_init__(self) -> None:
        if self.axis not in _AXES:
            raise DipolarNavError(f"unknown axis {self.axis!r} (use x, y or z, as in z=0)")
        try:
            offset = float(self.offset)
        except (TypeError, ValueError):
            raise DipolarNavError(f"{self.axis}={self.offset!r}: the offset must be a number") from None
        if not math.isfinite(offset):
            raise DipolarNavError(f"{self.axis}={self.offset}: the offset must be finite")
        object.__setattr__(self, "offset", offset)

    @classmethod
    def parse(cls, text: str) -> Plane:
        """A plane from text such as ``"z=0"``, ``"x=5"`` or ``"y=-3.5"``.

        Raises
        ------
        DipolarNavError
            One line saying what is wrong with ``text``.
        """
        axis, sep, number = str(text).partition("=")
        axis = axis.strip().lower()
        if not sep:
            raise DipolarNavError(f"{text!r}: expected AXIS=VALUE, such as z=0")
        if axis not in _AXES:
            raise DipolarNavError(f"{text!r}: unknown axis {axis!r} (use x, y or z, as in z=0)")
        try:
            offset = float(number)
        except ValueError:
            raise DipolarNavError(f"{text!r}: {number.strip()!r} is not a number") from None
        if not math.isfinite(offset):
            raise DipolarNavError(f"{text!r}: the offset must be finite")
        return cls(axis, offset)

    @classmethod
    def of(cls, plane: Plane | str | tuple[str, float]) -> Plane:
        """A :class:`Plane` from a plane, a string ``"z=0"`` or a pair ``("z", 0.0)``."""
        if isinstance(plane, Plane):
            return plane
        if isinstance(plane, str):
            return cls.parse(plane)
        try:
            axis, offset = plane
        except (TypeError, ValueError):
            raise DipolarNavError(f"plane must be 'AXIS=VALUE' or (axis, offset), got {plane!r}") from None
        return cls(str(axis).strip().lower(), offset)

    @property
    def index(self) -> int:
        """Index (0, 1, 2) of the normal axis."""
        return _AXES.index(self.axis)

    @property
    def in_plane(self) -> tuple[str, str]:
        """The two in-plane axes, in order (a slice's ``a`` and ``b``; see :attr:`screen`)."""
        return tuple(a for a in _AXES if a != self.axis)

    @property
    def in_plane_index(self) -> tuple[int, int]:
        """Indices of the two in-plane axes."""
        return tuple(i for i in range(3) if i != self.index)

    @property
    def screen(self) -> tuple[int, int, bool]:
        """How a figure draws the plane: ``(horizontal axis, vertical axis, vertical drawn down)``.

        NED drawn as a map, never mirrored: on ``z = c`` (seen from above) north (x) points
        up and east (y) to the right; on ``y = c`` (seen from the east) north points right and
        z (down) down; on ``x = c`` (seen from the south) east points right and z down.

        Examples
        --------
        >>> Plane("z", 0.0).screen, Plane("y", 0.0).screen
        ((1, 0, False), (0, 2, True))
        """
        if self.axis == "z":
            return 1, 0, False
        ia, ib = self.in_plane_index
        return ia, ib, True

    def __str__(self) -> str:
        return f"{self.axis}={self.offset:g}"

    def check(self, scenario: Scenario | DipolarField) -> None:
        """Raise unless the plane cuts the free workspace of the scenario or field.

        Raises
        ------
        DipolarNavError
            If ``|offset|`` is not below ``R - r`` (workspace radius less the vehicle radius).
        """
        if not isinstance(scenario, Scenario | DipolarField):
            raise TypeError(f"expected a Scenario or a DipolarField, got {type(scenario).__name__}")
        radius, vehicle = scenario.world.radius, float(scenario.vehicle_radius)
        if abs(self.offset) >= radius - vehicle:
            raise DipolarNavError(
                f"the plane {self} misses the workspace: |{self.axis}| must be below "
                f"{radius - vehicle:g} (radius {radius:g} less the vehicle radius {vehicle:g})")


def _field_of(source: Scenario | DipolarField) -> DipolarField:
    if isinstance(source, DipolarField):
        return source
    if isinstance(source, Scenario):
        return source.field()
    raise TypeError(f"expected a Scenario or a DipolarField, got {type(source).__name__}")


@dataclass(frozen=True)
class FieldSlice:
    """The field sampled on a regular grid over a plane.

    Attributes
    ----------
    field : DipolarField
    plane : Plane
    a, b : ndarray, shape (na,), (nb,)
        Grid coordinates along the two in-plane axes (``plane.in_plane``).
    points : ndarray, shape (nb, na, 3)
        The grid points in 3D: ``points[j, i]`` has ``a[i]``, ``b[j]`` on the in-plane axes.
    free : ndarray of bool, shape (nb, na)
        Whether each point is in free space (the field is defined only there).
    value : ndarray, shape (nb, na)
        ``V`` at the free points, NaN elsewhere.
    direction : ndarray, shape (nb, na, 2)
        Unit vector of the in-plane components of ``-grad V`` (NaN where not free, or where
        the in-plane part vanishes).
    slope : ndarray, shape (nb, na)
        Length of the in-plane part of ``grad V`` (NaN where not free).
    """

    field: DipolarField
    plane: Plane
    a: np.ndarray
    b: np.ndarray
    points: np.ndarray
    free: np.ndarray
    value: np.ndarray
    direction: np.ndarray
    slope: np.ndarray

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(a_min, a_max, b_min, b_max)``."""
        return float(self.a[0]), float(self.a[-1]), float(self.b[0]), float(self.b[-1])


def field_slice(source: Scenario | DipolarField, plane: Plane | str | tuple[str, float] = ("z", 0.0),
                *, resolution: int = 200,
                extent: Sequence[float] | None = None) -> FieldSlice:
    """Sample ``V`` and the direction of ``-grad V`` on a grid over a plane.

    Parameters
    ----------
    source : Scenario or DipolarField
    plane : Plane, str or (axis, offset)
        ``"z=0"``, ``("x", 5.0)``, ...
    resolution : int
        Grid points along each in-plane axis (at least 3).
    extent : (a_min, a_max, b_min, b_max), optional
        The window on the plane. Default: the square around the plane's section of the
        workspace sphere, with a small margin.

    Returns
    -------
    FieldSlice

    Raises
    ------
    DipolarNavError
        For a bad plane (see :meth:`Plane.check`), resolution or extent.
    """
    plane = Plane.of(plane)
    plane.check(source)
    field = _field_of(source)
    world = field.world
    if isinstance(resolution, bool) or not isinstance(resolution, int | np.integer) or resolution < 3:
        raise DipolarNavError(f"resolution: must be an integer of at least 3 (grid points along "
                              f"each axis), got {describe(resolution)}")
    if resolution > MAX_RESOLUTION:  # before anything is allocated
        raise DipolarNavError(
            f"resolution: {describe(int(resolution))} grid points along each axis make "
            f"{float(resolution)**2:.3g} points, about {float(resolution)**2 * 400 / 1e9:.3g} "
            f"GB of field arrays; at most {MAX_RESOLUTION} along each axis")
    if extent is None:
        half = math.sqrt(world.radius**2 - plane.offset**2) * 1.03
        extent = (-half, half, -half, half)
    ext = np.asarray(extent, dtype=float)
    if ext.shape != (4,) or not np.all(np.isfinite(ext)) or ext[0] >= ext[1] or ext[2] >= ext[3]:
        raise DipolarNavError(f"extent: must be 4 finite numbers a_min < a_max, b_min < b_max, "
                              f"got {extent!r}")
    a = np.linspace(ext[0], ext[1], resolution)
    b = np.linspace(ext[2], ext[3], resolution)
    ia, ib = plane.in_plane_index
    points = np.empty((resolution, resolution, 3))
    points[..., plane.index] = plane.offset
    points[..., ia] = a[None, :]
    points[..., ib] = b[:, None]
    flat = points.reshape(-1, 3)
    free = np.all(world.distances(flat, field.vehicle_radius) > 0, axis=1)
    if not free.any():  # the picture would be empty
        ia_name, ib_name = plane.in_plane
        section = math.sqrt(max(world.radius**2 - plane.offset**2, 0.0))
        raise DipolarNavError(
            f"extent: [{ext[0]:g}, {ext[1]:g}] x [{ext[2]:g}, {ext[3]:g}] ({ia_name}, {ib_name}) "
            f"has no point in free space on the plane {plane}: the workspace meets it in the "
            f"disk of radius {section:.6g} about the origin")
    value = np.full(flat.shape[0], np.nan)
    direction = np.full((flat.shape[0], 2), np.nan)
    slope = np.full(flat.shape[0], np.nan)
    if free.any():
        value[free] = field.value(flat[free])
        grad = field.gradient(flat[free])[:, [ia, ib]]
        norm = np.linalg.norm(grad, axis=1)
        slope[free] = norm
        with np.errstate(invalid="ignore", divide="ignore"):
            direction[free] = np.where(norm[:, None] > 0, -grad / norm[:, None], np.nan)
    shape = (resolution, resolution)
    return FieldSlice(field=field, plane=plane, a=a, b=b, points=points, free=free.reshape(shape),
                      value=value.reshape(shape), direction=direction.reshape(shape + (2,)),
                      slope=slope.reshape(shape))


# Round candidate levels: a 1-2-3-5-7 series of small values, steps of 0.05, and values ever
# closer to 1 (V is 1 on the obstacles and the boundary, and saturates near 1 far from the
# goal in a world without obstacles).
_SMALL = np.outer([1.0, 2.0, 3.0, 5.0, 7.0], 10.0 ** -np.arange(2, 7)).ravel()
_NEAR_ONE = 1 - np.outer([1.0, 2.0, 5.0], 10.0 ** -np.arange(2, 15)).ravel()
_CANDIDATES = np.unique(np.round(np.concatenate([
    _SMALL, np.arange(0.1, 0.951, 0.05), [0.97, 0.98, 0.99], _NEAR_ONE]), 15))
#: Levels always drawn when they fall inside the sampled range: they show the structure near
#: the goal (small V) and the rings around obstacles and the boundary (V near 1).
ANCHOR_LEVELS = (0.01, 0.1, 0.5, 0.9, 0.99)


def default_levels(values: np.ndarray, count: int = 14) -> np.ndarray:
    """Round levels of ``V``: fixed anchors plus levels spaced by area.

    The anchors :data:`ANCHOR_LEVELS` (0.01, 0.1, 0.5, 0.9, 0.99) that fall inside the range
    of ``values`` are always taken, so that the structure near the goal and the rings around
    the obstacles show. The rest are picked from a fixed set of round numbers (``2e-3``,
    ``0.05``, ``0.35``, ``1 - 1e-6``, ...), each the nearest in share of the area to one of
    evenly spaced quantiles of ``values``, so that each band holds about the same share of
    the plane, also where ``V`` saturates near 1.

    Parameters
    ----------
    values : array_like
        The sampled values of ``V`` (NaNs ignored).
    count : int
        How many levels at most.

    Returns
    -------
    ndarray
        Increasing levels strictly inside the range of ``values``.

    Examples
    --------
    >>> default_levels(np.linspace(0.0, 1.0, 1001), count=9).tolist()  # 0.9 twice: 8 levels
    [0.01, 0.1, 0.15, 0.4, 0.5, 0.65, 0.9, 0.99]
    """
    v = np.asarray(values, dtype=float)
    v = np.sort(v[np.isfinite(v)])
    if v.size < 2 or count < 1:
        return np.array([])
    inside = _CANDIDATES[(_CANDIDATES > v[0]) & (_CANDIDATES < v[-1])]
    anchors = [a for a in ANCHOR_LEVELS if v[0] < a < v[-1]][:count]
    chosen = set(anchors)
    rest = count - len(chosen)
    if rest > 0 and inside.size:
        share = np.searchsorted(v, inside) / v.size
        for q in (np.arange(rest) + 0.5) / rest:
            chosen.add(float(inside[int(np.argmin(np.abs(share - q)))]))
    return np.array(sorted(chosen))


def _level_label(level: float) -> str:
    if level >= 0.995 and level < 1:
        return f"1 - {1 - level:.0e}".replace("e-0", "e-")
    if level < 0.01:
        return f"{level:.0e}".replace("e-0", "e-")
    return f"{level:g}"


def field_figure(source: Scenario | DipolarField, plane: Plane | str | tuple[str, float] = ("z", 0.0),
                 *, resolution: int = 200, levels: int | Sequence[float] = 14,
                 extent: Sequence[float] | None = None, density: float = 1.4,
                 cmap: str = "viridis") -> Figure:
    """Level sets of ``V`` and streamlines of ``-grad V`` on an axis-aligned plane.

    Drawn: filled level sets of ``V`` with their contour lines; streamlines of the in-plane
    components of ``-grad V``, normalised (only the direction is drawn, since ``|grad V|``
    varies by many orders of magnitude); where the plane cuts them, each obstacle (filled)
    and the obstacle grown by the vehicle radius (dashed: the vehicle's centre stays
    outside it), the workspace boundary (solid) and the boundary shrunk by the vehicle radius
    (dashed); the goal (a star, hollow when the goal is off the plane) and the in-plane part
    of the dipole axis ``n`` (an arrow from the goal, of length proportional to that part),
    with the trace of the dipole plane ``n . (p - p_d) = 0`` (dotted). Points outside free
    space are grey. The plane is drawn as :attr:`Plane.screen` says (NED as a map: on
    ``z = c`` north up and east to the right, as in :func:`trajectory_figure`'s top view;
    ``z``, down, drawn pointing down).

    Artists carry ids for inspection (``artist.get_gid()``): ``"level sets"``,
    ``"level lines"``, ``"streamlines"``, ``"obstacle i"``, ``"obstacle i grown"``,
    ``"workspace boundary"``, ``"free workspace boundary"``, ``"goal"``, ``"dipole n"``,
    ``"dipole plane"``.

    Parameters
    ----------
    source : Scenario or DipolarField
    plane : Plane, str or (axis, offset)
        The plane, e.g. ``"z=0"`` or ``("y", -3.5)``.
    resolution : int
        Grid points along each in-plane axis.
    levels : int or sequence of float
        How many level sets (picked by :func:`default_levels`), or the levels themselves.
    extent : (a_min, a_max, b_min, b_max), optional
        The window on the plane along ``plane.in_plane`` (x then y on ``z = c``, whichever
        way they are drawn) (default: the plane's section of the workspace).
    density : float
        Streamline density (Matplotlib's ``streamplot``).
    cmap : str
        Colour map of the level sets.

    Returns
    -------
    Figure
        With one map axes and a colour bar; ``fig.field_slice`` holds the sampled
        :class:`FieldSlice`.

    Raises
    ------
    DipolarNavError
        For a plane that misses the workspace, or a bad resolution, extent or levels.
    """
    s = field_slice(source, plane, resolution=resolution, extent=extent)
    plane, field = s.plane, s.field
    world, goal = field.world, field.goal
    ia, ib = plane.in_plane_index
    finite = s.value[s.free]
    if isinstance(levels, int | np.integer) and not isinstance(levels, bool):
        if levels < 1:
            raise DipolarNavError(f"levels must be at least 1, got {levels}")
        chosen = default_levels(finite, int(levels))
    else:
        chosen = np.unique(np.asarray(levels, dtype=float))
        if chosen.size == 0 or not np.all((chosen > 0) & (chosen < 1)):
            raise DipolarNavError(f"levels must lie strictly between 0 and 1, got {levels!r}")

    fig = Figure(figsize=(7.6, 6.4), layout="constrained")
    ax = fig.add_subplot()
    ax.set_facecolor("0.82")  # outside free space
    # The slice is sampled on (a, b) = plane.in_plane; the figure draws plane.screen: on z = c,
    # b (east) across and a (north) up, as a map.
    swap = plane.screen[0] == ib

    def hv(a, b):
        return (b, a) if swap else (a, b)

    A, B = hv(*np.meshgrid(s.a, s.b))
    bounds = np.concatenate([[0.0], chosen, [1.0]])
    if chosen.size:
        norm = BoundaryNorm(bounds, ncolors=256)
        filled = ax.contourf(A, B, s.value, levels=bounds, cmap=cmap, norm=norm, alpha=0.9)
        filled.set_gid("level sets")
        lines = ax.contour(A, B, s.value, levels=chosen, colors="k", linewidths=0.5, alpha=0.45)
        lines.set_gid("level lines")
        bar = fig.colorbar(filled, ax=ax, shrink=0.92, pad=0.02)
        bar.set_ticks(chosen)
        bar.set_ticklabels([_level_label(v) for v in chosen])
        bar.ax.tick_params(labelsize=7)
        bar.set_label("V (0 at the goal, 1 on the obstacles and the boundary)",
                      fontsize=8)

    U = np.ma.masked_invalid(s.direction[..., 0])
    W = np.ma.masked_invalid(s.direction[..., 1])
    if swap:
        stream_args = (s.b, s.a, W.T, U.T)
    else:
        stream_args = (s.a, s.b, U, W)
    stream = ax.streamplot(*stream_args, density=density, color="white", linewidth=0.7,
                           arrowsize=0.8, broken_streamlines=True)
    stream.lines.set_gid("streamlines")
    stream.lines.set_alpha(0.9)

    # Sections of the obstacles and the workspace boundary.
    for i, o in enumerate(world.obstacles):
        d = o.center[plane.index] - plane.offset
        centre = hv(o.center[ia], o.center[ib])
        grown = o.radius + field.vehicle_radius
        if abs(d) < grown:
            ax.add_patch(Circle(centre, math.sqrt(grown**2 - d**2), fill=False, ec="k", lw=0.9,
                                ls="--", gid=f"obstacle {i} grown", zorder=4))
        if abs(d) < o.radius:
            ax.add_patch(Circle(centre, math.sqrt(o.radius**2 - d**2), fc="0.45", ec="k", lw=0.9,
                                gid=f"obstacle {i}", zorder=4))
            ax.text(*centre, str(i), ha="center", va="center", color="white", fontsize=8, zorder=5)
    rho = math.sqrt(world.radius**2 - plane.offset**2)
    ax.add_patch(Circle((0.0, 0.0), rho, fill=False, ec="k", lw=1.2, gid="workspace boundary",
                        zorder=4))
    inner = world.radius - field.vehicle_radius
    if inner > abs(plane.offset):
        ax.add_patch(Circle((0.0, 0.0), math.sqrt(inner**2 - plane.offset**2), fill=False,
                            ec="k", lw=0.7, ls="--", gid="free workspace boundary", zorder=4))

    # Goal, dipole axis and the trace of the dipole plane.
    g = goal.position
    off = g[plane.index] - plane.offset
    on_plane = abs(off) <= 1e-9 * max(world.radius, 1.0)
    ax.plot(*hv(g[ia], g[ib]), marker="*", ms=15, mfc="C3" if on_plane else "none", mec="k",
            mew=0.8, ls="none", gid="goal", zorder=6)
    n = field.normal
    n_in = np.array([n[ia], n[ib]])
    e = s.extent
    arrow = 0.09 * max(e[1] - e[0], e[3] - e[2])
    if np.linalg.norm(n_in) > 1e-9:
        ax.annotate("", xy=hv(g[ia] + arrow * n_in[0], g[ib] + arrow * n_in[1]),
                    xytext=hv(g[ia], g[ib]),
                    arrowprops=dict(arrowstyle="-|>", color="C3", lw=2.0, mutation_scale=14),
                    zorder=6).set_gid("dipole n")
        # n . (p - p_d) = 0 on the plane: n_a (a - g_a) + n_b (b - g_b) = -n_axis (c - g_axis).
        foot = np.array([g[ia], g[ib]]) + (n[plane.index] * off) * n_in / (n_in @ n_in)
        along = np.array([-n_in[1], n_in[0]]) / np.linalg.norm(n_in)
        reach = 2 * (np.abs(e).max() + np.abs(foot).max())
        t = np.array([-reach, reach])
        ax.plot(*hv(foot[0] + t * along[0], foot[1] + t * along[1]), color="C3", lw=0.9, ls=":",
                gid="dipole plane", zorder=3)
    else:
        ax.text(*hv(g[ia], g[ib]), "   n is normal to the plane", color="C3", fontsize=8, va="center",
                gid="dipole n", zorder=6, bbox=dict(fc="white", ec="none", alpha=0.7, pad=1))

    (h0, h1), (v0, v1) = hv((e[0], e[1]), (e[2], e[3]))
    ax.set_xlim(h0, h1)
    ax.set_ylim((v1, v0) if plane.screen[2] else (v0, v1))  # z (down) drawn downwards
    ax.set_aspect("equal")
    ax.set_xlabel(_AXIS_NAMES[_AXES[plane.screen[0]]])
    ax.set_ylabel(_AXIS_NAMES[_AXES[plane.screen[1]]])
    cut = [i for i, o in enumerate(world.obstacles)
           if abs(o.center[plane.index] - plane.offset) < o.radius + field.vehicle_radius]
    cut_text = (f"cuts obstacle{'s' if len(cut) > 1 else ''} {', '.join(map(str, cut))}"
                if cut else "cuts no obstacle")
    goal_text = "" if on_plane else f"; goal {abs(off):.3g} off the plane"
    ax.set_title(f"V and streamlines of -grad V on the plane {plane.axis} = {plane.offset:g}\n"
                 f"({cut_text}{goal_text}; k = {field.k:g}, eps = {field.eps:g})", fontsize=10)
    handles = [
        Line2D([], [], color="white", lw=1.2, label="-grad V (direction)"),
        Line2D([], [], marker="*", ms=11, mfc="C3", mec="k", ls="none", label="goal"),
        Line2D([], [], color="C3", lw=2.0, label="dipole axis n (in-plane part)"),
        Line2D([], [], color="C3", lw=0.9, ls=":", label="dipole plane n.(p - p_d) = 0"),
        Line2D([], [], color="k", lw=0.9, ls="--", label="grown by the vehicle radius"),
    ]
    leg = ax.legend(handles=handles, loc="lower left", fontsize=7, framealpha=0.85)
    leg.get_frame().set_facecolor("0.7")
    fig.field_slice = s
    return fig
