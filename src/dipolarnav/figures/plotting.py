"""Figures of a simulated trajectory (Matplotlib, no display needed).

Each function returns a :class:`matplotlib.figure.Figure`. :func:`trajectory_figure` draws
one vehicle's run or a fleet's (one vehicle is the fleet of one, drawn by the same code; the
fleet's own figures are in :mod:`dipolarnav.figures._fleet`). :func:`save_figures` writes the
four a run writes (:data:`RUN_FIGURES`: ``trajectory``, ``history``, ``rates``,
``potential``) as PNG, PDF or SVG. :func:`history_figure` draws the state over time of one
run or of several side by side (to compare laws, fields or gains). :func:`field_figure` draws
the field on a plane (level sets of ``V``, streamlines of ``-grad V``) and :func:`animate`
writes a GIF or MP4 of a flight.

Every flat view is drawn as a map of the NED frame: seen from above, north (x) points up and
east (y) to the right; in a vertical plane, down (z) points down.

Examples
--------
>>> import dipolarnav as dn
>>> from dipolarnav import plotting
>>> traj = dn.simulate(dn.scenarios.paper(), duration=10.0)
>>> fig = plotting.trajectory_figure(traj)
>>> [ax.name for ax in fig.axes]
['3d', 'rectilinear', 'rectilinear']
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch
from mpl_toolkits.mplot3d import proj3d
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from .._errors import DipolarNavError
from ..laws._controller import wrap
from ..model.kinematics import heading
from . import _scene, _style
from ._animation import (
    ANIMATION_FORMATS,
    TIMINGS,
    Trajectory,
    aircraft_glyph,
    animate,
    check_animation_path,
    frame_times,
)
from ._field_figure import (
    _AXES,
    _AXIS_NAMES,
    ANCHOR_LEVELS,
    FieldSlice,
    Plane,
    default_levels,
    field_figure,
    field_slice,
)
from ._scene import IMAGE_FORMATS, RUN_FIGURES, one_vehicle_only

__all__ = ["trajectory_figure", "history_figure", "heading_errors", "rates_figure",
           "potential_figure", "run_figures", "save_figures", "PERSPECTIVE", "RUN_FIGURES",
           "IMAGE_FORMATS", "Plane", "FieldSlice", "field_slice", "field_figure",
           "default_levels", "ANCHOR_LEVELS", "animate", "frame_times", "aircraft_glyph",
           "check_animation_path", "ANIMATION_FORMATS", "TIMINGS"]

#: The viewpoint (elevation, azimuth in degrees) of the perspective panel (the paper's fig. 3).
PERSPECTIVE = (25.0, -60.0)

# The two flat views of trajectory.png: the plane they look at (its normal), and their names.
_FLAT_VIEWS = ((Plane("z", 0.0), "top view (seen from above)"),
               (Plane("y", 0.0), "side view (seen from the east)"))
# Candidate offsets (points) of an obstacle's label from its anchor, tried in turn until the
# label overlaps no label placed before it.
_LABEL_OFFSETS = [(0, 0)] + [(round(d * math.cos(a)), round(d * math.sin(a)))
                             for d in (9, 16, 24, 34) for a in np.linspace(0, 2 * np.pi, 12,
                                                                            endpoint=False)]
# A collision's label goes beside its mark, never on it.
_BESIDE = [offset for offset in _LABEL_OFFSETS if math.hypot(*offset) >= 16]
#: Up to this many vehicles, the trajectory figure of a fleet names each vehicle (and its
#: status) in a legend.
LEGEND_VEHICLES = 12
#: At most this many collisions are labelled with their pair (all are marked).
LABELLED_COLLISIONS = 12


def _place_labels(fig: Figure, labels: list, offsets: dict | None = None) -> None:
    """Move each label to the first candidate offset where it overlaps none placed before it.

    ``labels`` are annotations (offset in points from their anchors), in order of priority.
    The renderer's bounding boxes decide; labels are kept out of the layout so that placing
    them does not move the axes they were placed in. ``offsets`` maps a label to its own
    candidate offsets (default: :data:`_LABEL_OFFSETS`, starting on the anchor).
    """
    renderer = fig.canvas.get_renderer()
    placed = []
    offsets = offsets or {}
    for label in labels:
        anchor = label.axes.transData.transform(label.xy)
        if not (label.get_visible() and label.axes.bbox.contains(*anchor)):
            continue
        best, best_overlap = None, None
        for offset in offsets.get(label, _LABEL_OFFSETS):
            label.xyann = offset
            box = label.get_window_extent(renderer).expanded(1.15, 1.15)
            overlap = sum(max(0.0, min(box.x1, b.x1) - max(box.x0, b.x0))
                          * max(0.0, min(box.y1, b.y1) - max(box.y0, b.y0)) for b in placed)
            if best_overlap is None or overlap < best_overlap:
                best, best_overlap = offset, overlap
            if overlap == 0.0:
                break
        label.xyann = best
        placed.append(label.get_window_extent(renderer).expanded(1.15, 1.15))


def _obstacle_label(ax, j: int, anchor) -> object:
    return _label_at(ax, str(j), anchor, f"obstacle {j} label", 8, dict(
        boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.75), zorder=6)


def _label_at(ax, text: str, anchor, gid: str, fontsize: float, bbox: dict, **kw) -> object:
    label = ax.annotate(text, xy=anchor, xycoords="data", xytext=(0, 0),
                        textcoords="offset points", ha="center", va="center",
                        fontsize=fontsize, gid=gid, bbox=bbox, **kw)
    label.set_in_layout(False)
    return label


def _heading_proxy(color: str, label: str) -> Line2D:
    return Line2D([], [], color=color, ls="none", marker=r"$\rightarrow$", markersize=15,
                  label=label)


@dataclass(frozen=True)
class _Scene:
    """What the three panels of :func:`trajectory_figure` draw, for ``n`` vehicles."""

    run: object  # the run as a fleet's (:func:`dipolarnav.figures._scene.as_fleet`)
    n: int
    paths: list
    colors: list  # one per vehicle: its path's
    starts: np.ndarray  # (n, 3)
    goals: np.ndarray
    start_colors: list
    goal_colors: list
    headings: list  # (gid, positions (k, 3), unit headings (k, 3), colours)
    crashes: list  # collision_points
    exits: list
    box: tuple
    arrow: float


def _scene_of(traj) -> _Scene:
    """One vehicle's run is the fleet of one: its path in the path colour, its start and goal
    in theirs, and its start and final headings beside the goal's (a fleet's vehicles each
    take their colour, and only their goal headings, which stay readable for hundreds)."""
    run = _scene.as_fleet(traj)
    vehicles = run.scenario.vehicles
    n = len(vehicles)
    paths = _scene.vehicle_paths(run)
    starts = np.array([v.start.position for v in vehicles])
    goals = np.array([v.goal.position for v in vehicles])
    colors = [_style.PATH] if n == 1 else list(_style.vehicle_colors(n))
    start_colors, goal_colors = ([_style.START], [_style.GOAL]) if n == 1 else (colors, colors)
    headings = [("goal headings", goals, heading(np.array([v.goal.attitude for v in vehicles])),
                 goal_colors)]
    if n == 1:
        final = run.states[_scene._last_sample(run)[0], 0]
        headings.insert(0, ("start headings", starts, heading(vehicles[0].start.attitude)[None],
                            start_colors))
        if np.all(np.isfinite(final)):
            headings.append(("final headings", final[None, :3], heading(final[3:])[None],
                             [_style.FINAL]))
    box = _scene._fleet_box(run, paths)
    return _Scene(run, n, paths, colors, starts, goals, start_colors, goal_colors, headings,
                  _scene.collision_points(run), _scene.exits(run), box, max(box[1] * 0.12, 1e-9))


def _draw_points(ax, s: _Scene, at, goal_size: float, **kw) -> None:
    """Starts, goals, collisions and exits, at ``at(points)`` (the panel's coordinates)."""
    ax.scatter(*at(s.starts), c=s.start_colors, s=_scene._marker_area(s.n, 22), gid="starts",
               edgecolors="none", zorder=4, **kw)
    ax.scatter(*at(s.goals), c=s.goal_colors, s=_scene._marker_area(s.n, goal_size), marker="*",
               gid="goals", edgecolors="k", linewidths=0.3, zorder=4, **kw)
    if s.crashes:
        ax.scatter(*at(np.array([c[3] for c in s.crashes])), c=_style.CONTACT, marker="X", s=60,
                   gid="collisions", zorder=8, **kw)
    if s.exits:
        ax.scatter(*at(np.array([e[1] for e in s.exits])), c=[s.colors[e[0]] for e in s.exits],
                   marker="x", s=45, linewidths=1.6, gid="exits", zorder=8, **kw)


def _drawn_paths(s: _Scene, at) -> tuple[list, list]:
    drawn = [(at(q), c) for q, c in zip(s.paths, s.colors, strict=True) if len(q) > 1]
    return [d[0] for d in drawn], [d[1] for d in drawn]


def _perspective_panel(fig: Figure, spec, s: _Scene, view) -> tuple:
    """The whole workspace in 3D: its boundary sphere, every obstacle (numbered), the paths."""
    world = s.run.scenario.world
    radius = world.radius
    ax = fig.add_subplot(spec, projection="3d")
    _scene.sphere(ax, np.zeros(3), radius, _style.WORKSPACE, 0.06).set_gid("workspace boundary")
    ring = np.linspace(0.0, 2.0 * np.pi, 121)
    for circle in ((radius * np.cos(ring), radius * np.sin(ring), 0.0 * ring),
                   (radius * np.cos(ring), 0.0 * ring, radius * np.sin(ring)),
                   (0.0 * ring, radius * np.cos(ring), radius * np.sin(ring))):
        ax.plot(*circle, color=_style.WORKSPACE, lw=0.6, alpha=0.7)
    for j, o in enumerate(world.obstacles):
        _scene.sphere(ax, o.center, o.radius, _style.obstacle_color(j), 0.45).set_gid(f"obstacle {j}")
    lines, colors = _drawn_paths(s, lambda q: q)
    if lines:  # (none when every run is a single sample; an empty one fails to autoscale)
        ax.add_collection3d(Line3DCollection(lines, colors=colors, linewidths=_scene._line_width(s.n),
                                             gid="paths"))
    _draw_points(ax, s, lambda pts: pts.T, 70, depthshade=False)
    big = max(s.arrow, (0.08 if s.n == 1 else 0.05) * radius)
    for gid, at, d, colors in s.headings:
        ax.quiver(*at.T, *(d * big).T, colors=colors, lw=0.9 if s.n > 10 else 1.3,
                  arrow_length_ratio=0.3, gid=gid)
    # NED is right-handed with z down: draw z inverted so that up is up, and y (east)
    # inverted too. Two flipped axes are a rotation; one alone would mirror the picture.
    ax.set_xlim(-radius, radius)
    ax.set_ylim(radius, -radius)
    ax.set_zlim(radius, -radius)
    ax.set_box_aspect((1, 1, 1), zoom=0.95)
    ax.set_xlabel("x (north)")
    ax.set_ylabel("y (east)")
    ax.set_zlabel("z (down)")
    ax.view_init(elev=view[0], azim=view[1])
    ax.set_title(f"perspective: the whole workspace (radius {radius:g})", fontsize=10)
    proj = ax.get_proj()
    labels = []
    for j, o in enumerate(world.obstacles):
        xs, ys, _ = proj3d.proj_transform(*o.center, proj)
        labels.append(_obstacle_label(ax, j, (xs, ys)))
    return ax, labels


def _flat_panel(fig: Figure, spec, s: _Scene, plane: Plane, name: str) -> tuple:
    """The paths seen along one axis (2D, NED drawn as a map: see :attr:`Plane.screen`)."""
    world = s.run.scenario.world
    h, v, down = plane.screen
    ax = fig.add_subplot(spec)
    for j, o in enumerate(world.obstacles):
        ax.add_patch(Circle((o.center[h], o.center[v]), o.radius, fc=_style.obstacle_color(j),
                            ec="none", alpha=0.45, gid=f"obstacle {j}"))
    ax.add_patch(Circle((0.0, 0.0), world.radius, fill=False, ec=_style.WORKSPACE, lw=1.2,
                        gid="workspace boundary"))
    lines, colors = _drawn_paths(s, lambda q: q[:, [h, v]])
    ax.add_collection(LineCollection(lines, colors=colors, linewidths=_scene._line_width(s.n),
                                     zorder=3, gid="paths"))
    _draw_points(ax, s, lambda pts: (pts[:, h], pts[:, v]), 80)
    for gid, at, d, colors in s.headings:
        d = d[:, [h, v]] * s.arrow
        ax.quiver(at[:, h], at[:, v], d[:, 0], d[:, 1], color=colors, angles="xy",
                  scale_units="xy", scale=1.0, width=0.004 if s.n <= 10 else 0.0025, zorder=5,
                  gid=gid)
    labels = [_obstacle_label(ax, j, (o.center[h], o.center[v]))
              for j, o in enumerate(world.obstacles)]
    labels += [_label_at(ax, f"{i}-{j}", (pt[h], pt[v]), f"collision {i}-{j}", 7, dict(
        boxstyle="round,pad=0.15", fc="#ffffcc", ec="0.4", lw=0.4, alpha=0.85), zorder=7,
        color=_style.CONTACT) for i, j, _, pt in s.crashes[:LABELLED_COLLISIONS]]
    mid, half = s.box
    # The square around the paths as the data limits, equal scales, and the limits (not the
    # box) give way: the panel fills its place and shows at least that square.
    ax.dataLim.set_points(np.array([[mid[h] - half, mid[v] - half], [mid[h] + half, mid[v] + half]]))
    ax.ignore_existing_data_limits = False
    ax.margins(0.0)
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.yaxis.set_inverted(down)
    ax.set_xlabel(_AXIS_NAMES[_AXES[h]])
    ax.set_ylabel(_AXIS_NAMES[_AXES[v]])
    ax.grid(alpha=0.3)
    ax.set_title(f"{name}, zoomed on the {'path' if s.n == 1 else 'fleet'}", fontsize=10)
    return ax, labels


def _legend_handles(s: _Scene) -> list:
    start, goal = (_style.START, _style.GOAL) if s.n == 1 else ("0.3", "0.3")
    handles = [Line2D([], [], color=s.colors[0], lw=1.4,
                      label="path" if s.n == 1 else "path (one colour per vehicle)"),
               Line2D([], [], color=start, marker="o", ls="none", ms=5, label="start"),
               Line2D([], [], color=goal, marker="*", ms=10, ls="none", mec="k", mew=0.3,
                      label="goal")]
    handles += [_heading_proxy(c[0] if s.n == 1 else "0.3", gid[:-1])
                for gid, _, _, c in s.headings]
    if s.crashes:
        handles.append(Line2D([], [], color=_style.CONTACT, marker="X", ls="none", ms=8,
                              label="collision (pair labelled)"))
    if s.exits:
        handles.append(Line2D([], [], color="0.3", marker="x", ls="none", ms=8, mew=1.6,
                              label="left the world (boundary, obstacle...)"))
    return handles + [Patch(fc=_style.obstacle_color(0), alpha=0.45, label="obstacle (numbered)"),
                      Patch(fc="none", ec=_style.WORKSPACE, label="workspace boundary")]


def _status_text(vehicle: dict) -> str:
    status = str(vehicle.get("status", ""))
    contact = vehicle.get("contact")
    return f"{status} ({contact})" if contact else status


def trajectory_figure(traj: Trajectory, *, perspective: tuple[float, float] = PERSPECTIVE) -> Figure:
    """The paths in the whole workspace (3D) and seen from above and from the side (2D).

    The first panel is a perspective of the whole workspace: its boundary sphere, every
    obstacle (numbered) and the paths. The other two are flat views zoomed on the paths and
    the obstacles near them (discs of the obstacles' radii): from above, north up and east to
    the right, as a map (the same orientation as :func:`field_figure` on a plane ``z = c``);
    and from the east, north to the right and up (``-z``) up. The frame is NED (z down); no
    view is a mirror image.

    One vehicle's run is drawn as a fleet of one, by the same code: its path, start and goal
    in their colours, arrows at its start, goal and final headings. A fleet's vehicles each
    take a colour (:func:`dipolarnav.figures._style.vehicle_colors`), with their starts, goals and
    goal headings, each collision between two vehicles (a black cross, labelled with the
    pair, up to :data:`LABELLED_COLLISIONS`), the place where a vehicle left the world
    otherwise (a cross in its colour), and up to :data:`LEGEND_VEHICLES` vehicles, a legend
    naming each and its status. Thin lines drawn as one collection and paths decimated to a
    bounded number of points keep hundreds of vehicles quick.

    Parameters
    ----------
    traj : Trajectory
    perspective : (elevation, azimuth)
        Viewpoint of the first panel, in degrees.

    Returns
    -------
    Figure
        Three axes: the 3D panel and the two flat views (2D). Artists carry ids
        (``get_gid()``): ``"paths"`` (one collection, a line per vehicle), ``"starts"``,
        ``"goals"``, ``"goal headings"`` (and, for one vehicle, ``"start headings"``,
        ``"final headings"``), ``"collisions"`` and ``"exits"`` (if any), ``"collision
        i-j"`` (the pair's label in the flat views), ``"workspace boundary"``,
        ``"obstacle i"``, ``"obstacle i label"``.
    """
    s = _scene_of(traj)
    fig = Figure(figsize=(15.6, 6.4), layout="constrained")
    FigureCanvasAgg(fig)  # a renderer, to place the labels by their drawn size
    specs = fig.add_gridspec(1, 3, width_ratios=(1.15, 1, 1))
    groups = [_perspective_panel(fig, specs[0], s, perspective)[1]]
    groups += [_flat_panel(fig, specs[i + 1], s, plane, name)[1]
               for i, (plane, name) in enumerate(_FLAT_VIEWS)]
    handles = _legend_handles(s)
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=9)
    if 1 < s.n <= LEGEND_VEHICLES:
        names = [Line2D([], [], color=c, lw=2.0, label=f"{i}: {_status_text(v)}")
                 for i, (c, v) in enumerate(zip(s.colors, s.run.vehicles, strict=True))]
        fig.legend(handles=names, loc="outside right upper", fontsize=8, title="vehicle",
                   title_fontsize=8)
    if _scene.is_single_run(traj):
        fig.suptitle(f"{_label(traj.scenario)}: {traj.message}", fontsize=10)
    else:
        more = f"; {len(s.crashes)} collisions, {LABELLED_COLLISIONS} labelled" \
            if len(s.crashes) > LABELLED_COLLISIONS else ""
        fig.suptitle(f"{traj.scenario.name}: {s.n} vehicle{'s' if s.n != 1 else ''}, "
                     f"{_scene.fleet_summary(traj)}{more}", fontsize=10)
    fig.canvas.draw()  # the layout first, then the labels where they fit
    for labels in groups:
        _place_labels(fig, labels, {label: _BESIDE for label in labels
                                    if str(label.get_gid()).startswith("collision")})
    return fig


def _wrapped_line(values: np.ndarray) -> np.ndarray:
    """Angles wrapped to (-pi, pi], with NaN where they jump by a turn (no vertical lines)."""
    w = wrap(values)
    jumps = np.flatnonzero(np.abs(np.diff(w)) > np.pi)
    return np.insert(w, jumps + 1, np.nan), jumps


def _broken(t: np.ndarray, jumps: np.ndarray) -> np.ndarray:
    return np.insert(t, jumps + 1, np.nan)


def heading_errors(traj: Trajectory) -> np.ndarray:
    """The angle between the heading and the goal heading at each sample [rad].

    Parameters
    ----------
    traj : Trajectory
        Must carry its scenario (for the goal).

    Returns
    -------
    ndarray, shape (n,)
        In ``[0, pi]``; the last value is the run's ``final_heading_error``.
    """
    one_vehicle_only(traj, "heading_errors")
    goal = traj.scenario.goal
    cos = heading(traj.attitudes) @ heading(goal.attitude)
    return np.arccos(np.clip(cos, -1.0, 1.0))


_ANGLES = (("bank", "bank phi1"), ("elevation", "elevation phi2"), ("azimuth", "azimuth phi3"))


def history_figure(trajectories: Trajectory | Sequence[Trajectory], labels: Sequence[str] | None = None,
                   *, time_axis: str = "symlog", linear_time: float | None = None) -> Figure:
    """The state over time: distance to the goal, the Euler angles, the heading error and ``u``.

    Six panels sharing the time axis: the distance ``|p - p_d|`` to the goal (log scale); bank,
    elevation and azimuth wrapped to ``(-pi, pi]``, each against its goal value (dashed); the
    angle between the heading and the goal heading (degrees); and the speed command ``u``
    (symmetric log scale). The value at the end of each run is written beside its last
    point. By default time runs linearly up to ``linear_time`` and logarithmically after it,
    so that the fast initial turn (the first seconds) and the slow final approach (hundreds
    of seconds) are both readable.

    Several trajectories (runs of different laws, fields or gains) can share the figure,
    one colour each, named by ``labels`` in the legend.

    Parameters
    ----------
    trajectories : Trajectory or sequence of Trajectory
        Each must carry its scenario (for the goal).
    labels : sequence of str, optional
        One per trajectory (default: the scenario names, with the field when it is not the
        dipolar one; no legend entry for a single run).
    time_axis : {"symlog", "linear"}
        The time scale: linear up to ``linear_time`` then logarithmic, or linear throughout.
    linear_time : float, optional
        Where the symmetric-log time axis turns logarithmic [s] (default: 0.1 s, or a tenth
        of the shortest run if that is shorter).

    Returns
    -------
    Figure
        Its axes carry ids (``ax.get_gid()``): ``"distance"``, ``"bank"``, ``"elevation"``,
        ``"azimuth"``, ``"heading error"``, ``"u"``.

    Raises
    ------
    DipolarNavError
        For no trajectories, a trajectory without its scenario, ``labels`` of another length,
        or an unknown ``time_axis``.

    Examples
    --------
    >>> import dipolarnav as dn
    >>> from dipolarnav.plotting import history_figure
    >>> paper = dn.simulate(dn.scenarios.paper(), duration=5.0)
    >>> classic = dn.simulate(dn.scenarios.paper().replace(field_kind="classic"), duration=5.0)
    >>> fig = history_figure([paper, classic], labels=["dipolar", "classic"])
    >>> [ax.get_gid() for ax in fig.axes]
    ['distance', 'heading error', 'bank', 'elevation', 'azimuth', 'u']
    """
    one_vehicle_only(trajectories, "history_figure")
    runs = [trajectories] if _scene.is_single_run(trajectories) else list(trajectories)
    if not runs:
        raise DipolarNavError("history_figure: no trajectories given")
    for i, traj in enumerate(runs):
        one_vehicle_only(traj, f"trajectories[{i}]")
        if not _scene.is_single_run(traj):
            raise DipolarNavError(f"trajectories[{i}]: expected a Trajectory, got "
                                  f"{type(traj).__name__}")
        if traj.scenario is None:
            raise DipolarNavError(f"trajectories[{i}]: carries no scenario (the goal is needed)")
    if labels is None:
        names = [_label(traj.scenario) for traj in runs]
        show_legend = len(runs) > 1
    else:
        names = [str(n) for n in labels]
        if len(names) != len(runs):
            raise DipolarNavError(f"labels: {len(names)} given for {len(runs)} trajectories")
        show_legend = True
    if time_axis not in ("symlog", "linear"):
        raise DipolarNavError(f"time_axis: must be 'symlog' or 'linear', got {time_axis!r}")
    span = min(float(traj.t[-1] - traj.t[0]) for traj in runs)
    if linear_time is None:
        linear_time = min(0.1, span / 10) if span > 0 else 0.1
    if not (math.isfinite(linear_time) and linear_time > 0):
        raise DipolarNavError(f"linear_time: must be a positive number, got {linear_time!r}")

    fig = Figure(figsize=(11, 8.2), layout="constrained")
    grid = fig.subplots(3, 2, sharex=True)
    ax_dist, ax_head = grid[0]
    ax_angles = (grid[1, 0], grid[1, 1], grid[2, 0])
    ax_u = grid[2, 1]
    several = len(runs) > 1

    def color(i: int, key: str) -> str:
        return _style.RUNS[i % len(_style.RUNS)] if several else _style.SERIES[key]

    def end_note(ax, t, y, text, c):
        if np.isfinite(y):
            ax.annotate(text, xy=(t, y), xytext=(-3, 5), textcoords="offset points",
                        ha="right", va="bottom", fontsize=8, color=c,
                        bbox=dict(fc="white", ec="none", alpha=0.7, pad=0.5))

    u_floor, u_top = np.inf, 0.0
    for i, (traj, name) in enumerate(zip(runs, names, strict=True)):
        t = traj.t
        goal = traj.scenario.goal
        dist = np.linalg.norm(traj.positions - goal.position, axis=1)
        c = color(i, "distance")
        ax_dist.plot(t, np.where(dist > 0, dist, np.nan), color=c, lw=1.3, label=name)
        end_note(ax_dist, t[-1], dist[-1], f"{dist[-1]:.3g}", c)
        tol = traj.scenario.position_tolerance
        if i == 0 or tol != runs[0].scenario.position_tolerance:
            ax_dist.axhline(tol, color="0.4", lw=0.8, ls=":",
                            label="position tolerance" if i == 0 else None)
        err = np.degrees(heading_errors(traj))
        c = color(i, "heading")
        ax_head.plot(t, err, color=c, lw=1.3, label=name)
        end_note(ax_head, t[-1], err[-1], f"{err[-1]:.1f} deg", c)
        for j, (ax, (key, _)) in enumerate(zip(ax_angles, _ANGLES, strict=True)):
            y, jumps = _wrapped_line(traj.attitudes[:, j])
            c = color(i, key)
            ax.plot(_broken(t, jumps), y, color=c, lw=1.3, label=name)
            target = float(wrap(goal.attitude[j]))
            ax.axhline(target, color="0.3" if several else c, lw=1.0, ls="--", alpha=0.8,
                       label="goal" if i == 0 else None)
            end_note(ax, t[-1], y[-1], f"{y[-1]:+.3f} rad", c)
        u = traj.commands[:, 0]
        c = color(i, "u")
        ax_u.plot(t, u, color=c, lw=1.3, label=name)
        if np.isfinite(u[-1]):
            end_note(ax_u, t[-1], u[-1], f"{u[-1]:.3g}", c)
        finite = np.abs(u[np.isfinite(u) & (u != 0)])
        if finite.size:
            u_floor = min(u_floor, float(finite.min()), float(np.abs(finite[-1])))
            u_top = max(u_top, float(finite.max()))

    ax_dist.set_yscale("log")
    ax_dist.set_ylabel("|p - p_d| [units]")
    ax_dist.set_title("distance to the goal (log scale; dotted: the position tolerance)",
                      fontsize=10)
    ax_head.set_ylabel("heading error [deg]")
    ax_head.set_ylim(bottom=0.0)
    ax_head.set_title("angle between the heading and the goal heading", fontsize=10)
    for ax, (key, title) in zip(ax_angles, _ANGLES, strict=True):
        ax.set_ylim(-np.pi * 1.05, np.pi * 1.05)
        ax.set_yticks(np.linspace(-np.pi, np.pi, 5),
                      ["-pi", "-pi/2", "0", "pi/2", "pi"])
        ax.set_ylabel(f"{title} [rad]")
        ax.set_title(f"{title}, wrapped to (-pi, pi] (dashed: the goal's)", fontsize=10)
        ax.set_gid(key)
    if np.isfinite(u_floor):
        ax_u.set_yscale("symlog", linthresh=10.0 ** math.floor(math.log10(u_floor)))
        ax_u.set_ylim(-3.0 * u_top, 3.0 * u_top)  # half a decade clear of the largest
    ax_u.axhline(0.0, color="0.5", lw=0.5)
    ax_u.set_ylabel("u [units/s]")
    ax_u.set_title("speed command u (symmetric log scale)", fontsize=10)
    ax_dist.set_gid("distance")
    ax_head.set_gid("heading error")
    ax_u.set_gid("u")
    t_end = max(float(traj.t[-1]) for traj in runs)
    t_start = min(float(traj.t[0]) for traj in runs)
    for ax in grid.ravel():
        ax.grid(alpha=0.3, which="major")
        if time_axis == "symlog":
            ax.set_xscale("symlog", linthresh=linear_time, linscale=0.6)
        ax.set_xlim(t_start, t_end if t_end > t_start else t_start + 1.0)
    for ax in grid[-1]:
        ax.set_xlabel("t [s]" + (f" (linear up to {linear_time:g} s, then log)"
                                  if time_axis == "symlog" else ""))
    found = {}
    for ax in (ax_dist, ax_angles[0]):
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            found.setdefault(lab, h)
    shown = (names if show_legend else []) + ["position tolerance", "goal"]
    handles = [found[lab] for lab in shown if lab in found]
    legend_labels = [lab if lab != "goal" else "goal value" for lab in shown if lab in found]
    fig.legend(handles, legend_labels, loc="outside lower center", ncols=min(len(handles), 6),
               fontsize=8)
    title = names[0] if not several else ", ".join(names)
    ends = "; ".join(traj.message for traj in runs) if not several else f"{len(runs)} runs"
    fig.suptitle(f"{title}: state over time ({ends})", fontsize=10)
    return fig


def rates_figure(traj: Trajectory) -> Figure:
    """Body yaw rate ``r`` against the Euler rates ``w1, w2, w3`` over time (paper, fig. 6)."""
    one_vehicle_only(traj, "rates_figure")
    fig = Figure(figsize=(9, 7), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    c = traj.commands
    m = traj.metrics
    for ax in axes:
        for j, name in enumerate(("w1 (bank rate)", "w2 (elevation rate)", "w3 (azimuth rate)")):
            ax.plot(traj.t, c[:, j + 1], lw=0.9, color=_style.SERIES[f"w{j + 1}"],
                    label=f"{name}, RMS {m[f'rms_w{j + 1}']:.3g}")
        ax.plot(traj.t, traj.yaw_rate, color=_style.SERIES["r"], lw=1.4,
                label=f"r (body yaw rate), RMS {m['rms_yaw_rate']:.3g}")
        ax.axhline(0.0, color="0.5", lw=0.5)
        ax.set_ylabel("rate [rad/s]")
        ax.grid(alpha=0.3)
    axes[0].set_title(f"{_label(traj.scenario)}: body yaw rate and Euler-angle rates")
    axes[0].legend(fontsize=8)
    axes[1].set_yscale("symlog", linthresh=1e-4)
    axes[1].set_title("the same on a symmetric log scale (linear within 1e-4)", fontsize=10)
    axes[1].set_xlabel("t [s]")
    return fig


def potential_figure(traj: Trajectory) -> Figure:
    """The potential ``V`` (log scale) and the clearance over time."""
    one_vehicle_only(traj, "potential_figure")
    fig = Figure(figsize=(9, 6), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    V = np.where(traj.potential > 0, traj.potential, np.nan)
    ax1.semilogy(traj.t, V, color=_style.SERIES["V"])
    ax1.set_ylabel("V (dimensionless)")
    inc = traj.metrics["max_potential_increase"]
    ax1.set_title(f"{_label(traj.scenario)}: potential (largest step-to-step increase {inc:.3g})")
    ax1.grid(alpha=0.3, which="both")
    ax2.plot(traj.t, traj.clearance, color=_style.SERIES["clearance"])
    ax2.axhline(0.0, color="C3", lw=0.8)
    ax2.set_ylabel("clearance [units]")
    ax2.set_xlabel("t [s]")
    m = traj.metrics
    ax2.set_title(f"clearance to the nearest obstacle or boundary "
                  f"(min {m['min_clearance']:.3g}, to {m['min_clearance_to']})", fontsize=10)
    ax2.grid(alpha=0.3)
    return fig


def run_figures(traj: Trajectory) -> dict[str, Figure]:
    """The figures a run writes, by name (:data:`RUN_FIGURES`).

    Returns
    -------
    dict
        ``{"trajectory": Figure, "history": Figure, "rates": Figure, "potential": Figure}``.
    """
    one_vehicle_only(traj, "run_figures")
    draw = {"trajectory": trajectory_figure, "history": history_figure,
            "rates": rates_figure, "potential": potential_figure}
    return {name: draw[name](traj) for name in RUN_FIGURES}


def save_figures(traj: Trajectory, out_dir: str | Path, *, dpi: int = 110,
                 image_format: str = "png") -> dict[str, Path]:
    """Write the figures of :func:`run_figures` into ``out_dir``, one file each.

    Parameters
    ----------
    traj : Trajectory
    out_dir : str or Path
        Made if missing.
    dpi : int
        Resolution of PNG images (and of the raster parts of PDF and SVG ones).
    image_format : {"png", "pdf", "svg"}
        The file type: ``trajectory.png``, ``trajectory.pdf``, ...

    Returns
    -------
    dict
        Figure name to path.

    Raises
    ------
    DipolarNavError
        For another ``image_format``.
    OSError
        If a file cannot be written.
    """
    one_vehicle_only(traj, "save_figures")
    if image_format not in IMAGE_FORMATS:
        raise DipolarNavError(f"image format must be one of {', '.join(IMAGE_FORMATS)}, got "
                              f"{image_format!r}")
    return dict(zip(RUN_FIGURES, _write_figures(run_figures(traj), out_dir, dpi, (image_format,)),
                    strict=True))


def _write_figures(figures: dict[str, Figure], out_dir: str | Path, dpi: int,
                   formats: Sequence[str]) -> list[Path]:
    """Write each figure into ``out_dir`` (made if missing) as ``NAME.FORMAT``, in each of
    ``formats`` (checked by the caller): the files, figure by figure, format by format."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, fig in figures.items():
        for f in dict.fromkeys(formats):
            written.append(out / f"{name}.{f}")
            fig.savefig(written[-1], dpi=dpi, format=f)
    return written


def _label(scenario) -> str:
    """The scenario's name, and the field when it is not the paper's dipolar one."""
    if scenario.field_kind == "dipolar":
        return scenario.name
    return f"{scenario.name} ({scenario.field_kind} field)"
