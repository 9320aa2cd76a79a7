"""Figures of a fleet run (Matplotlib, no display needed): every path, and the closest gap.

:func:`fleet_figures` draws the two figures a fleet run writes (:data:`FLEET_FIGURES`):

- ``"paths"``: every vehicle's path, one colour each (:func:`dipolarnav._style.vehicle_colors`),
  in the three fixed views of the single-vehicle trajectory figure (a perspective of the
  whole workspace, then flat views from above and from the east zoomed on the fleet), with the
  starts (dots), the goals (stars) and their headings (arrows), the obstacles (numbered), each
  collision between two vehicles (a black cross, labelled with the pair) and the place where a
  vehicle left the world otherwise (the boundary, an obstacle, a diverged state: a cross in its
  colour).
- ``"separation"``: the gap ``|p_i - p_j| - r_i - r_j`` of the closest pair over time, with
  the contact line (gap 0), the gap at which that pair comes within the sensing radius
  (``d_s - r_i - r_j``), the minimum annotated with its pair and time, the collisions; below
  it, how many vehicles are still in the world and how many have reached their goals.

Both stay readable and quick for hundreds of vehicles: thin lines drawn as one collection,
paths decimated to a bounded number of points, a per-vehicle legend only for a few vehicles,
and a bounded number of collision labels. :func:`save_fleet_figures` writes them as PNG, PDF
or SVG.

Examples
--------
>>> from dipolarnav import fleet
>>> from dipolarnav.fleet._figures import fleet_figures, fleet_summary
>>> traj = fleet.simulate_fleet(fleet.antipodal(4, 30.0), duration=1.0, engine="reference")
>>> sorted(fleet_figures(traj))
['paths', 'separation']
>>> fleet_summary(traj)
'timeout: 0 of 4 reached, 0 collisions'
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch
from matplotlib.ticker import MaxNLocator
from mpl_toolkits.mplot3d import proj3d
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from .. import _style
from .._errors import DipolarNavError
from .._field_figure import _AXES, _AXIS_NAMES
from .._run_folder import IMAGE_FORMATS
from ..kinematics import heading
from ..plotting import (
    _FLAT_VIEWS,
    _LABEL_OFFSETS,
    PERSPECTIVE,
    _heading_proxy,
    _obstacle_label,
    _place_labels,
    _sphere,
)

__all__ = ["FLEET_FIGURES", "LEGEND_VEHICLES", "LABELLED_COLLISIONS", "collision_points",
           "fleet_figures", "fleet_summary", "paths_figure", "reached_by", "save_fleet_figures",
           "separation_figure", "vehicle_paths"]

#: The figures a fleet run writes (``NAME.png``, or ``.pdf``/``.svg``).
FLEET_FIGURES = ("paths", "separation")
#: Up to this many vehicles, the paths figure names each vehicle (and its status) in a legend.
LEGEND_VEHICLES = 12
#: At most this many collisions are labelled with their pair (all are marked).
LABELLED_COLLISIONS = 12
# The paths are drawn with at most this many points in all (each vehicle's path decimated
# evenly in samples, its first and last points kept), and each with at least _MIN_POINTS.
_POINT_BUDGET = 300_000
_MIN_POINTS = 200
_MAX_POINTS = 4000
# A pair's label goes beside its collision mark, never on it.
_BESIDE = [offset for offset in _LABEL_OFFSETS if math.hypot(*offset) >= 16]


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
    traj : FleetTrajectory
    max_points : int, optional
        Most points per vehicle (default: a share of a fixed budget over all vehicles,
        between 200 and 4000). The first and the last point are always kept.

    Returns
    -------
    list of ndarray, each shape (m_i, 3)
        Finite positions only.
    """
    p = np.asarray(traj.positions, dtype=float)
    n = p.shape[1]
    if max_points is None:
        max_points = int(np.clip(_POINT_BUDGET // max(n, 1), _MIN_POINTS, _MAX_POINTS))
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
    traj : FleetTrajectory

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


def reached_by(traj, times) -> np.ndarray:
    """How many vehicles had arrived at their goals (first arrival) by each of ``times``.

    Parameters
    ----------
    traj : FleetTrajectory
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


def _exits(traj) -> list[tuple[int, np.ndarray, str]]:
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


def _fleet_box(traj, paths: list[np.ndarray]) -> tuple[np.ndarray, float]:
    """A cube around every path, start and goal, grown to hold the obstacles near them."""
    sc = traj.scenario
    core = np.concatenate([*paths, *(v.start.position[None] for v in sc.vehicles),
                           *(v.goal.position[None] for v in sc.vehicles)])
    lo, hi = core.min(axis=0), core.max(axis=0)
    span = max(float((hi - lo).max()), 1.0)
    near_lo, near_hi = lo - 0.5 * span, hi + 0.5 * span
    for o in sc.world.obstacles:
        if np.all(o.center + o.radius >= near_lo) and np.all(o.center - o.radius <= near_hi):
            lo = np.minimum(lo, o.center - o.radius)
            hi = np.maximum(hi, o.center + o.radius)
    return (lo + hi) / 2, float((hi - lo).max()) / 2 * 1.08


def _pair_label(ax, text: str, anchor, gid: str):
    label = ax.annotate(text, xy=anchor, xycoords="data", xytext=(0, 0),
                        textcoords="offset points", ha="center", va="center", fontsize=7,
                        gid=gid, zorder=7, color=_style.CONTACT,
                        bbox=dict(boxstyle="round,pad=0.15", fc="#ffffcc", ec="0.4", lw=0.4,
                                  alpha=0.85))
    label.set_in_layout(False)
    return label


def _perspective(fig: Figure, spec, traj, paths, colors, view, arrow: float) -> tuple:
    sc = traj.scenario
    n = len(paths)
    radius = sc.world.radius
    ax = fig.add_subplot(spec, projection="3d")
    _sphere(ax, np.zeros(3), radius, _style.WORKSPACE, 0.06).set_gid("workspace boundary")
    ring = np.linspace(0.0, 2.0 * np.pi, 121)
    for circle in ((radius * np.cos(ring), radius * np.sin(ring), 0.0 * ring),
                   (radius * np.cos(ring), 0.0 * ring, radius * np.sin(ring)),
                   (0.0 * ring, radius * np.cos(ring), radius * np.sin(ring))):
        ax.plot(*circle, color=_style.WORKSPACE, lw=0.6, alpha=0.7)
    for j, o in enumerate(sc.world.obstacles):
        _sphere(ax, o.center, o.radius, _style.obstacle_color(j), 0.45).set_gid(f"obstacle {j}")
    lines = Line3DCollection([q for q in paths if len(q) > 1], colors=[c for q, c in
                             zip(paths, colors, strict=True) if len(q) > 1],
                             linewidths=_line_width(n), gid="paths")
    ax.add_collection3d(lines)
    starts = np.array([v.start.position for v in sc.vehicles])
    goals = np.array([v.goal.position for v in sc.vehicles])
    ax.scatter(*starts.T, c=colors, s=_marker_area(n, 22), depthshade=False, gid="starts",
               edgecolors="none")
    ax.scatter(*goals.T, c=colors, s=_marker_area(n, 70), marker="*", depthshade=False,
               gid="goals", edgecolors="k", linewidths=0.3)
    big = max(arrow, 0.05 * radius)
    heads = np.array([heading(v.goal.attitude) for v in sc.vehicles]) * big
    ax.quiver(*goals.T, *heads.T, colors=colors, lw=0.9 if n > 10 else 1.3,
              arrow_length_ratio=0.3, gid="goal headings")
    crashes = collision_points(traj)
    if crashes:
        pts = np.array([c[3] for c in crashes])
        ax.scatter(*pts.T, c=_style.CONTACT, marker="X", s=60, depthshade=False,
                   gid="collisions", zorder=8)
    exits = _exits(traj)
    if exits:
        pts = np.array([e[1] for e in exits])
        ax.scatter(*pts.T, c=[colors[e[0]] for e in exits], marker="x", s=45, linewidths=1.6,
                   depthshade=False, gid="exits")
    ax.set_xlim(-radius, radius)
    ax.set_ylim(radius, -radius)  # NED: y and z inverted (a rotation, not a mirror)
    ax.set_zlim(radius, -radius)
    ax.set_box_aspect((1, 1, 1), zoom=0.95)
    ax.set_xlabel("x (north)")
    ax.set_ylabel("y (east)")
    ax.set_zlabel("z (down)")
    ax.view_init(elev=view[0], azim=view[1])
    ax.set_title(f"perspective: the whole workspace (radius {radius:g})", fontsize=10)
    proj = ax.get_proj()
    labels = []
    for j, o in enumerate(sc.world.obstacles):
        xs, ys, _ = proj3d.proj_transform(*o.center, proj)
        labels.append(_obstacle_label(ax, j, (xs, ys)))
    return ax, labels


def _flat(fig: Figure, spec, traj, paths, colors, plane, name: str, box, arrow: float) -> tuple:
    sc = traj.scenario
    n = len(paths)
    h, v, down = plane.screen
    ax = fig.add_subplot(spec)
    for j, o in enumerate(sc.world.obstacles):
        ax.add_patch(Circle((o.center[h], o.center[v]), o.radius, fc=_style.obstacle_color(j),
                            ec="none", alpha=0.45, gid=f"obstacle {j}"))
    ax.add_patch(Circle((0.0, 0.0), sc.world.radius, fill=False, ec=_style.WORKSPACE, lw=1.2,
                        gid="workspace boundary"))
    drawn = [(q[:, [h, v]], c) for q, c in zip(paths, colors, strict=True) if len(q) > 1]
    ax.add_collection(LineCollection([d[0] for d in drawn], colors=[d[1] for d in drawn],
                                     linewidths=_line_width(n), zorder=3, gid="paths"))
    starts = np.array([veh.start.position for veh in sc.vehicles])
    goals = np.array([veh.goal.position for veh in sc.vehicles])
    ax.scatter(starts[:, h], starts[:, v], c=colors, s=_marker_area(n, 22), zorder=4,
               gid="starts", edgecolors="none")
    ax.scatter(goals[:, h], goals[:, v], c=colors, s=_marker_area(n, 80), marker="*", zorder=4,
               gid="goals", edgecolors="k", linewidths=0.3)
    heads = np.array([heading(veh.goal.attitude) for veh in sc.vehicles])[:, [h, v]] * arrow
    ax.quiver(goals[:, h], goals[:, v], heads[:, 0], heads[:, 1], color=colors,
              angles="xy", scale_units="xy", scale=1.0, width=0.004 if n <= 10 else 0.0025,
              zorder=5, gid="goal headings")
    labels = [_obstacle_label(ax, j, (o.center[h], o.center[v]))
              for j, o in enumerate(sc.world.obstacles)]
    crashes = collision_points(traj)
    if crashes:
        pts = np.array([c[3] for c in crashes])
        ax.scatter(pts[:, h], pts[:, v], c=_style.CONTACT, marker="X", s=60, zorder=8,
                   gid="collisions")
        labels += [_pair_label(ax, f"{i}-{j}", (pt[h], pt[v]), f"collision {i}-{j}")
                   for i, j, _, pt in crashes[:LABELLED_COLLISIONS]]
    exits = _exits(traj)
    if exits:
        pts = np.array([e[1] for e in exits])
        ax.scatter(pts[:, h], pts[:, v], c=[colors[e[0]] for e in exits], marker="x", s=45,
                   linewidths=1.6, zorder=8, gid="exits")
    mid, half = box
    ax.dataLim.set_points(np.array([[mid[h] - half, mid[v] - half],
                                    [mid[h] + half, mid[v] + half]]))
    ax.ignore_existing_data_limits = False
    ax.margins(0.0)
    ax.set_aspect("equal", adjustable="datalim")
    ax.autoscale_view()
    ax.yaxis.set_inverted(down)
    ax.set_xlabel(_AXIS_NAMES[_AXES[h]])
    ax.set_ylabel(_AXIS_NAMES[_AXES[v]])
    ax.grid(alpha=0.3)
    ax.set_title(f"{name}, zoomed on the fleet", fontsize=10)
    return ax, labels


def _check(traj) -> None:
    for key in ("t", "positions", "active", "separation", "separation_pair", "vehicles",
                "metrics", "scenario"):
        if not hasattr(traj, key):
            raise DipolarNavError(f"traj: expected a FleetTrajectory, got {type(traj).__name__} "
                                  f"(no {key!r})")


def paths_figure(traj, *, perspective: tuple[float, float] = PERSPECTIVE) -> Figure:
    """Every vehicle's path in the whole workspace (3D) and seen from above and the east (2D).

    Parameters
    ----------
    traj : FleetTrajectory
    perspective : (elevation, azimuth)
        Viewpoint of the 3D panel, in degrees.

    Returns
    -------
    Figure
        Three axes: the 3D panel and the two flat views. Artists carry ids (``get_gid()``):
        ``"paths"`` (one collection, a line per vehicle), ``"starts"``, ``"goals"``,
        ``"goal headings"``, ``"collisions"`` (if any), ``"exits"`` (vehicles that left the
        world other than by a collision, if any), ``"collision i-j"`` (the pair's label in the
        flat views), ``"obstacle i"``, ``"obstacle i label"``, ``"workspace boundary"``.

    Raises
    ------
    DipolarNavError
        If ``traj`` is not a fleet trajectory.
    """
    _check(traj)
    sc = traj.scenario
    n = len(sc.vehicles)
    colors = list(_style.vehicle_colors(n))
    paths = vehicle_paths(traj)
    fig = Figure(figsize=(15.6, 6.4), layout="constrained")
    FigureCanvasAgg(fig)
    specs = fig.add_gridspec(1, 3, width_ratios=(1.15, 1, 1))
    box = _fleet_box(traj, paths)
    arrow = max(box[1] * 0.12, 1e-9)
    _, labels = _perspective(fig, specs[0], traj, paths, colors, perspective, arrow)
    groups = [labels]
    for i, (plane, name) in enumerate(_FLAT_VIEWS):
        _, labels = _flat(fig, specs[i + 1], traj, paths, colors, plane, name, box, arrow)
        groups.append(labels)
    crashes = collision_points(traj)
    handles = [Line2D([], [], color=colors[0], lw=1.4,
                      label="path (one colour per vehicle)" if n > 1 else "path"),
               Line2D([], [], color="0.3", marker="o", ls="none", ms=5, label="start"),
               Line2D([], [], color="0.3", marker="*", ms=10, ls="none", mec="k", mew=0.3,
                      label="goal"),
               _heading_proxy("0.3", "goal heading")]
    if crashes:
        handles.append(Line2D([], [], color=_style.CONTACT, marker="X", ls="none", ms=8,
                              label="collision (pair labelled)"))
    if _exits(traj):
        handles.append(Line2D([], [], color="0.3", marker="x", ls="none", ms=8, mew=1.6,
                              label="left the world (boundary, obstacle...)"))
    handles += [Patch(fc=_style.obstacle_color(0), alpha=0.45, label="obstacle (numbered)"),
                Patch(fc="none", ec=_style.WORKSPACE, label="workspace boundary")]
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize=9)
    if 1 < n <= LEGEND_VEHICLES:
        names = [Line2D([], [], color=c, lw=2.0, label=f"{i}: {_status_text(v)}")
                 for i, (c, v) in enumerate(zip(colors, traj.vehicles, strict=True))]
        fig.legend(handles=names, loc="outside right upper", fontsize=8, title="vehicle",
                   title_fontsize=8)
    more = f"; {len(crashes)} collisions, {LABELLED_COLLISIONS} labelled" \
        if len(crashes) > LABELLED_COLLISIONS else ""
    fig.suptitle(f"{sc.name}: {n} vehicle{'s' if n != 1 else ''}, {fleet_summary(traj)}{more}",
                 fontsize=10)
    fig.canvas.draw()
    for labels in groups:
        _place_labels(fig, labels, {label: _BESIDE for label in labels
                                    if str(label.get_gid()).startswith("collision")})
    return fig


def _status_text(vehicle: dict) -> str:
    status = str(vehicle.get("status", ""))
    contact = vehicle.get("contact")
    return f"{status} ({contact})" if contact else status


def fleet_summary(traj) -> str:
    """One short line on a fleet run: its outcome, arrivals, collisions and closest approach.

    Parameters
    ----------
    traj : FleetTrajectory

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


def separation_figure(traj) -> Figure:
    """The closest pair's gap over time, and the vehicles in the world and arrived.

    The gap is ``|p_i - p_j| - r_i - r_j`` of the closest pair of vehicles in the world and
    within the sensing radius of each other at each sample (``traj.separation``; the line
    breaks where no pair is within ``d_s``). The axis is linear, or, when the closest
    approach is below a hundredth of the sensing gap ``d_s - r_i - r_j``, linear up to the
    decade of that approach and logarithmic above (the contact line at 0 stays on it, and
    a near miss shows its decades).

    Parameters
    ----------
    traj : FleetTrajectory

    Returns
    -------
    Figure
        Two axes sharing the time axis, ids (``ax.get_gid()``) ``"separation"`` and
        ``"counts"``. On the first, artists with ids ``"separation"`` (the line),
        ``"contact"`` (gap 0), ``"sensing"`` (``d_s - r_i - r_j`` of the closest pair),
        ``"minimum"`` (a marker at ``traj.metrics``' minimum; its annotation
        ``"minimum label"``) and ``"collisions"`` (if any).

    Raises
    ------
    DipolarNavError
        If ``traj`` is not a fleet trajectory.
    """
    _check(traj)
    sc = traj.scenario
    m = traj.metrics
    t = np.asarray(traj.t, dtype=float)
    gap = np.asarray(traj.separation, dtype=float)
    gap = np.where(np.isfinite(gap), gap, np.nan)
    pair = np.asarray(traj.separation_pair, dtype=int)
    radii = np.array([v.radius for v in sc.vehicles])
    has_pair = pair[:, 0] >= 0
    sensing = np.full(len(t), np.nan)
    sensing[has_pair] = sc.sensing_radius - radii[pair[has_pair, 0]] - radii[pair[has_pair, 1]]
    if np.all(radii == radii[0]) and len(radii) > 1:  # one sensing gap for every pair
        sensing[:] = sc.sensing_radius - 2.0 * radii[0]

    fig = Figure(figsize=(10, 6.4), layout="constrained")
    ax, ax_n = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1))
    ax.set_gid("separation")
    ax_n.set_gid("counts")
    ax.plot(t, gap, color=_style.PATH, lw=1.3, label="closest pair's gap (pairs within d_s)",
            gid="separation")
    ax.plot(t, sensing, color="0.35", lw=1.0, ls="--", gid="sensing",
            label="d_s - r_i - r_j (below: the pair within sensing radius)")
    ax.axhline(0.0, color=_style.CONTACT, lw=1.2, label="contact (gap 0)", gid="contact")
    low = _finite(m.get("min_separation"))
    finite = gap[np.isfinite(gap)]
    if low is not None:
        when = float(m.get("min_separation_time"))
        i, j = (m.get("min_separation_pair") or (-1, -1))
        ax.plot([when], [low], "o", color=_style.GOAL, mfc="none", mew=1.8, ms=11, zorder=8,
                gid="minimum", label="minimum")
        late = when > 0.5 * (float(t[0]) + float(t[-1]))
        note = ax.annotate(f"min {low:.3g}: vehicles {i} and {j}, t = {when:.3g} s",
                           xy=(when, low), xytext=(-10 if late else 10, 16),
                           textcoords="offset points", ha="right" if late else "left",
                           fontsize=9, color=_style.GOAL, gid="minimum label",
                           arrowprops=dict(arrowstyle="-", color=_style.GOAL, lw=0.8),
                           bbox=dict(fc="white", ec="none", alpha=0.8, pad=1.0))
        note.set_in_layout(False)
    crashes = m.get("collisions") or []
    if crashes:
        ct = np.array([float(c[2]) for c in crashes])
        ax.plot(ct, np.zeros_like(ct), "X", color=_style.CONTACT, ms=9, zorder=7,
                gid="collisions", label="collision")
        for i, j, tc in crashes[:LABELLED_COLLISIONS]:
            ax.annotate(f"{int(i)}-{int(j)}", xy=(float(tc), 0.0), xytext=(0, -13),
                        textcoords="offset points", ha="center", va="top", fontsize=7,
                        color=_style.CONTACT).set_in_layout(False)
    threshold = float(np.nanmax(sensing)) if np.isfinite(sensing).any() else sc.sensing_radius
    top = max(float(finite.max()) if finite.size else threshold, threshold)
    positive = finite[finite > 0]
    if positive.size and threshold > 0 and positive.min() < 0.01 * threshold:
        linthresh = 10.0 ** math.floor(math.log10(positive.min()))
        ax.set_yscale("symlog", linthresh=linthresh, linscale=0.5)
        scale = f"linear up to {linthresh:.3g}, then log"
        ax.set_ylim(min(-0.5 * linthresh, 1.3 * (low or 0.0)), top * 1.5)
    else:
        scale = "linear"
        bottom = min(0.0, float(finite.min()) if finite.size else 0.0, low or 0.0)
        ax.set_ylim(bottom - 0.1 * (top - bottom), top + 0.06 * (top - bottom))
    if not finite.size:
        ax.text(0.5, 0.5, "no two vehicles in the world within the sensing radius d_s",
                transform=ax.transAxes, ha="center", va="center", fontsize=10, color="0.3")
    ax.set_ylabel(f"gap |p_i - p_j| - r_i - r_j [units] ({scale})")
    ax.grid(alpha=0.3, which="major")
    n_coll = len(crashes)
    conflicts = m.get("conflicts")
    pairs = "n/a pairs" if conflicts is None else \
        f"{conflicts} pair{'s' if conflicts != 1 else ''}"
    ax.set_title(f"{sc.name}: closest pair of vehicles within d_s over time ({n_coll} collision"
                 f"{'s' if n_coll != 1 else ''}, {pairs} within d_s = {sc.sensing_radius:g})",
                 fontsize=10)
    active = np.asarray(traj.active, dtype=bool)
    reached = reached_by(traj, t)
    ax_n.step(t, active.sum(axis=1), where="post", color=_style.SERIES["clearance"], lw=1.2,
              label="in the world")
    ax_n.step(t, reached, where="post", color=_style.START, lw=1.2, label="reached (first arrival)")
    ax_n.set_ylim(-0.05 * len(radii), len(radii) * 1.1)
    ax_n.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax_n.set_ylabel("vehicles")
    ax_n.set_xlabel("t [s]")
    ax_n.grid(alpha=0.3)
    handles, labels = ax.get_legend_handles_labels()
    more_handles, more_labels = ax_n.get_legend_handles_labels()
    fig.legend(handles + more_handles, labels + more_labels, loc="outside lower center",
               ncols=min(4, len(labels) + len(more_labels)), fontsize=8)
    span = float(t[-1] - t[0]) if t[-1] > t[0] else 1.0
    ax_n.set_xlim(t[0], t[0] + 1.02 * span)  # room for the marks at the last sample
    return fig


def fleet_figures(traj) -> dict[str, Figure]:
    """The figures of a fleet run, by name (:data:`FLEET_FIGURES`).

    Parameters
    ----------
    traj : FleetTrajectory

    Returns
    -------
    dict
        ``{"paths": Figure, "separation": Figure}`` (see :func:`paths_figure` and
        :func:`separation_figure`).

    Raises
    ------
    DipolarNavError
        If ``traj`` is not a fleet trajectory.
    """
    return {"paths": paths_figure(traj), "separation": separation_figure(traj)}


def save_fleet_figures(traj, out_dir: str | Path, *, dpi: int = 110,
                       formats: Sequence[str] = ("png",)) -> list[Path]:
    """Write the figures of :func:`fleet_figures` into ``out_dir``, one file per format.

    Parameters
    ----------
    traj : FleetTrajectory
    out_dir : str or Path
        Made if missing.
    dpi : int
        Resolution of PNG images (and of the raster parts of PDF and SVG ones).
    formats : sequence of {"png", "pdf", "svg"}
        The file types: ``paths.png``, ``paths.pdf``... (a single string is one format).

    Returns
    -------
    list of Path
        The files written, figure by figure, format by format.

    Raises
    ------
    DipolarNavError
        For an unknown format, no format, or a ``dpi`` that is not a positive integer.
    OSError
        If a file cannot be written.
    """
    formats = (formats,) if isinstance(formats, str) else tuple(formats)
    if not formats:
        raise DipolarNavError("formats: give at least one of " + ", ".join(IMAGE_FORMATS))
    for f in formats:
        if f not in IMAGE_FORMATS:
            raise DipolarNavError(f"formats: each must be one of {', '.join(IMAGE_FORMATS)}, "
                                  f"got {f!r}")
    if isinstance(dpi, bool) or not isinstance(dpi, int | np.integer) or dpi <= 0:
        raise DipolarNavError(f"dpi: must be a positive integer, got {dpi!r}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, fig in fleet_figures(traj).items():
        for f in dict.fromkeys(formats):
            path = out / f"{name}.{f}"
            fig.savefig(path, dpi=int(dpi), format=f)
            written.append(path)
    return written

