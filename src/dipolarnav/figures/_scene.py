"""What every picture of a run reads and draws: a sphere (an obstacle, the workspace), the cube
around the paths, each vehicle's path as drawn, its collisions and exits, the fleet's summary
line. Below the figures (:mod:`dipolarnav.plotting`, :mod:`dipolarnav.figures._animation`, the fleet's
figures, viewer and animation), which all use it: it reads a run by its attributes and imports
none of them, so any of them can import it without a circle.

One vehicle's run (:class:`dipolarnav.Trajectory`, states of shape ``(T, 6)``) is read as a
fleet of one (:func:`as_fleet`: states ``(T, 1, 6)``, every sample in the world), so that one
code path draws one vehicle and ``N``.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from .._errors import DipolarNavError

__all__ = ["FLEET_FIGURES", "IMAGE_FORMATS", "RUN_FIGURES", "as_fleet", "bounds",
           "collision_points", "exits", "fleet_summary", "is_single_run",
           "reached_by", "require_attributes", "sphere", "sphere_mesh", "vehicle_paths"]

#: The figures ``run`` writes for one vehicle (``NAME.png``, or ``.pdf``/``.svg`` with
#: ``--format``; drawn by :func:`dipolarnav.plotting.run_figures`).
RUN_FIGURES = ("trajectory", "history", "rates", "potential")
#: The figures ``run`` writes for a fleet (:func:`dipolarnav.figures._fleet.fleet_figures`).
FLEET_FIGURES = ("paths", "separation")
#: The image formats of those figures (``run --format``).
IMAGE_FORMATS = ("png", "pdf", "svg")

# The paths are drawn with at most this many points in all (each vehicle's path decimated
# evenly in samples, its first and last points kept), and each with at least _MIN_POINTS.
_POINT_BUDGET = 300_000
_MIN_POINTS = 200
_MAX_POINTS = 4000


def sphere_mesh(center, radius: float, n_u: int, n_v: int):
    """The grids ``x, y, z`` (``n_u`` by ``n_v``) of a sphere's surface, by longitude and
    colatitude: what Matplotlib's and Plotly's surfaces draw."""
    u = np.linspace(0, 2 * np.pi, n_u)
    v = np.linspace(0, np.pi, n_v)
    x = center[0] + radius * np.outer(np.cos(u), np.sin(v))
    y = center[1] + radius * np.outer(np.sin(u), np.sin(v))
    z = center[2] + radius * np.outer(np.ones_like(u), np.cos(v))
    return x, y, z


def sphere(ax, center, radius, color, alpha):
    """A shaded sphere on the 3D axes ``ax`` (an obstacle, the workspace), clipped to the
    axes box where Matplotlib can."""
    x, y, z = sphere_mesh(center, radius, 28, 16)
    kw = dict(color=color, alpha=alpha, linewidth=0, shade=True)
    try:  # Matplotlib >= 3.10 clips surfaces to the axes box.
        return ax.plot_surface(x, y, z, axlim_clip=True, **kw)
    except (TypeError, AttributeError):
        return ax.plot_surface(x, y, z, **kw)


def one_vehicle_only(traj, what: str) -> None:
    """A fleet's run given where one vehicle's is drawn: one line saying what to draw."""
    states = getattr(traj, "states", None)
    if isinstance(states, np.ndarray) and states.ndim == 3:
        raise DipolarNavError(f"{what}: draws one vehicle's run, got a fleet's of "
                              f"{states.shape[1]}; draw one of its vehicles (traj.vehicle(i)) "
                              f"or the fleet's figures (traj.plot())")


def is_single_run(x) -> bool:
    """Whether ``x`` is one vehicle's run (a :class:`dipolarnav.Trajectory`: recorded states
    of shape ``(samples, 6)``; a fleet's are ``(samples, N, 6)``), read by its attributes."""
    states = getattr(x, "states", None)
    return isinstance(states, np.ndarray) and states.ndim == 2 and hasattr(x, "scenario")


def as_fleet(traj):
    """A run as a fleet's: a fleet's run itself, one vehicle's as a fleet of one.

    The fleet of one has ``states`` and ``positions`` of shape ``(T, 1, ...)``, every sample
    in the world (``active``), the scenario as its one vehicle (its ``start`` and ``goal``),
    and no collision: what the pictures of a fleet read.
    """
    if not is_single_run(traj):
        return traj
    sc = traj.scenario
    states = traj.states[:, None]
    return SimpleNamespace(t=traj.t, states=states, positions=states[..., :3],
                           active=np.ones(states.shape[:2], dtype=bool),
                           scenario=SimpleNamespace(vehicles=(sc,), world=sc.world, name=sc.name),
                           vehicles=({"status": traj.status.value},), metrics={})


def require_attributes(traj, keys, expected: str = "a fleet's Trajectory") -> None:
    """Refuse ``traj`` if it lacks one of the attributes ``keys`` that a picture reads: one
    line naming the first missing."""
    for key in keys:
        if not hasattr(traj, key):
            raise DipolarNavError(f"traj: expected {expected}, got {type(traj).__name__} "
                                  f"(no {key!r})")


def _check(traj) -> None:
    """Refuse anything but a fleet's run (by the attributes its pictures read; one
    vehicle's run has them too, without a vehicle axis)."""
    require_attributes(traj, ("t", "positions", "active", "separation", "separation_pair",
                              "vehicles", "metrics", "scenario"))
    if np.ndim(traj.positions) != 3:
        raise DipolarNavError(f"traj: expected a fleet's Trajectory (positions of shape "
                              f"(T, N, 3)), got one of shape {np.shape(traj.positions)}: one "
                              f"vehicle's run has its own figures (plotting.run_figures)")


def _line_width(n: int) -> float:
    """Thinner lines for more vehicles: 1.4 up to 10, down to 0.35 for hundreds."""
    return float(np.clip(1.4 * math.sqrt(10.0 / max(n, 1)), 0.35, 1.4))


def _marker_area(n: int, base: float) -> float:
    """Marker area (points^2) shrinking with the number of vehicles."""
    return float(np.clip(base * math.sqrt(10.0 / max(n, 1)), base / 6.0, base))


def _last_sample(traj) -> np.ndarray:
    """Per vehicle, the index of its last sample in the world (its last state after it left)."""
    active = np.asarray(traj.active, dtype=bool)
    n_samples = active.shape[0]
    gone = ~active
    first_gone = np.where(gone.any(axis=0), gone.argmax(axis=0), n_samples - 1)
    return np.minimum(first_gone, n_samples - 1)


def vehicle_paths(traj, max_points: int | None = None) -> list[np.ndarray]:
    """Each vehicle's path as drawn: its positions up to when it left the world, decimated.

    Parameters
    ----------
    traj : Trajectory of a fleet
        Or anything with ``positions`` ``(T, N, 3)`` and ``active`` ``(T, N)``
        (:func:`as_fleet` of one vehicle's run).
    max_points : int, optional
        Most points per vehicle (default: a share of a fixed budget over all vehicles,
        between 200 and 4000; a lone vehicle's path is drawn whole). The first and the last
        point are always kept.

    Returns
    -------
    list of ndarray, each shape (m_i, 3)
        Finite positions only.
    """
    p = np.asarray(traj.positions, dtype=float)
    n = p.shape[1]
    if max_points is None:  # the budget keeps hundreds of paths light; one costs nothing
        max_points = p.shape[0] if n == 1 else \
            int(np.clip(_POINT_BUDGET // max(n, 1), _MIN_POINTS, _MAX_POINTS))
    last = _last_sample(traj)
    out = []
    for i in range(n):
        k = int(last[i]) + 1
        stride = max(1, math.ceil(k / max_points))
        idx = np.unique(np.append(np.arange(0, k, stride), k - 1))
        path = p[idx, i]
        out.append(path[np.all(np.isfinite(path), axis=1)])
    return out


def collision_points(traj) -> list[tuple[int, int, float, np.ndarray]]:
    """Where each collision between two vehicles happened.

    Parameters
    ----------
    traj : Trajectory of a fleet

    Returns
    -------
    list of (i, j, t, point)
        One per entry of ``traj.metrics["collisions"]``: the pair, the time and the midpoint
        of the two vehicles' last positions in the world (the contact is between them).
    """
    last = _last_sample(traj)
    p = np.asarray(traj.positions, dtype=float)
    out = []
    for i, j, t in traj.metrics.get("collisions") or []:
        i, j = int(i), int(j)
        point = 0.5 * (p[last[i], i] + p[last[j], j])
        out.append((i, j, float(t), point))
    return out


def exits(traj) -> list[tuple[int, np.ndarray, str]]:
    """The vehicles that left the world other than by touching another vehicle: (i, where, why)."""
    last = _last_sample(traj)
    active = np.asarray(traj.active, dtype=bool)
    p = np.asarray(traj.positions, dtype=float)
    out = []
    for i, v in enumerate(traj.vehicles):
        contact = v.get("contact")
        if active[-1, i] or (contact is not None and str(contact).startswith("vehicle")):
            continue
        out.append((i, p[last[i], i], str(contact or v.get("status", "left"))))
    return out


def reached_by(traj, times) -> np.ndarray:
    """How many vehicles had arrived at their goals (first arrival) by each of ``times``.

    Parameters
    ----------
    traj : Trajectory of a fleet
    times : array_like, shape (k,)

    Returns
    -------
    ndarray of int, shape (k,)
        Arrivals within half a time step after a time count at it (the arrival times are
        step times, as the samples are).
    """
    times = np.asarray(times, dtype=float)
    arrived = np.array([np.inf if v.get("time_to_goal") is None else float(v["time_to_goal"])
                        for v in traj.vehicles])
    slack = 0.5 * float(traj.scenario.time_step)
    return (arrived[None, :] <= times[:, None] + slack).sum(axis=1)


def fleet_summary(traj) -> str:
    """One short line on a fleet run: its outcome, arrivals, collisions and closest approach.

    Parameters
    ----------
    traj : Trajectory of a fleet

    Returns
    -------
    str
        Such as ``"collision: 2 of 4 reached, 1 collision, closest 0.00 (0-1, t = 3.31 s)"``.
    """
    m = traj.metrics
    n = int(m.get("n", len(traj.vehicles)))
    reached = m.get("reached", sum(v.get("time_to_goal") is not None for v in traj.vehicles))
    k = int(m.get("n_collisions", len(m.get("collisions") or [])))
    text = f"{m.get('outcome', 'n/a')}: {reached} of {n} reached, {k} collision{'s' if k != 1 else ''}"
    low = _finite(m.get("min_separation"))
    if low is not None and m.get("min_separation_pair"):
        i, j = m["min_separation_pair"]
        text += f", closest {low:.3g} ({i}-{j}, t = {float(m['min_separation_time']):.3g} s)"
    return text


def _finite(value) -> float | None:
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _box(core: np.ndarray, obstacles, everything: bool = False, *, near: float = 0.5,
         least_span: float = 1.0, margin: float = 1.08) -> tuple[np.ndarray, float]:
    """A cube around the points ``core``, grown to hold the obstacles near them (or all):
    those within ``near`` times the points' span (at least ``least_span``) of their box;
    ``(centre, half side)``, the half side ``margin`` times the box's."""
    lo, hi = core.min(axis=0), core.max(axis=0)
    span = max(float((hi - lo).max()), least_span)
    near_lo, near_hi = lo - near * span, hi + near * span
    for o in obstacles:
        if everything or (np.all(o.center + o.radius >= near_lo)
                          and np.all(o.center - o.radius <= near_hi)):
            lo = np.minimum(lo, o.center - o.radius)
            hi = np.maximum(hi, o.center + o.radius)
    return (lo + hi) / 2, float((hi - lo).max()) / 2 * margin


def bounds(traj, everything: bool = False) -> tuple[np.ndarray, float]:
    """A cube around a run's paths (one vehicle's, positions (T, 3), or a fleet's, (T, N, 3)),
    starts and goals, grown to hold the obstacles near them (or all): ``(centre, half side)``."""
    sc = traj.scenario
    # A fleet's vehicles, or the one vehicle's scenario: each has a start and a goal.
    ends = [(v.start.position, v.goal.position) for v in getattr(sc, "vehicles", (sc,))]
    core = np.concatenate([np.reshape(traj.positions, (-1, 3)), np.reshape(ends, (-1, 3))])
    return _box(core[np.all(np.isfinite(core), axis=1)], sc.world.obstacles, everything)


def _fleet_box(traj, paths: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """A cube around every path (:func:`vehicle_paths`), start and goal, grown to hold the
    obstacles near them. For a fleet of one (:func:`as_fleet`) it is :func:`bounds`."""
    sc = traj.scenario
    core = np.concatenate([*paths, *(v.start.position[None] for v in sc.vehicles),
                           *(v.goal.position[None] for v in sc.vehicles)])
    return _box(core, sc.world.obstacles)
