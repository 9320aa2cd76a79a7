"""The interactive 3D viewer of a run, one vehicle's or a fleet's: one self-contained HTML file.

The page shows the world (the obstacles and the translucent workspace boundary), the starts
and the goals, the paths, and what a time slider (or the play button) moves along them; beside
the scene, plots over time with a cursor that the same slider moves, and above, a readout of
the sample shown. Plotly's JavaScript is embedded: the file opens offline and fetches nothing.
The HTML page, the scene's world, axes and views, the plots' time axis and cursor, and the
page's script (slider, play, resizing) are one code path; one vehicle is a fleet of one
(its states of shape ``(T, 6)`` are read as ``(T, 1, 6)``), with its own details:

* one vehicle: the start and goal poses with heading arrows, small aircraft glyphs giving the
  attitude at intervals along the path, an aircraft glyph moving along it; the plots are V,
  the clearance, u and the rates (w1, w2, w3 and the body yaw rate r);
* a fleet: every vehicle's whole path (faint, one colour per vehicle, as in
  :func:`dipolarnav.figures._fleet.paths_figure`), the goals' headings and the collisions; a
  marker per vehicle with a trail of its last positions (a vehicle that has left the world
  stays where it left as a cross); the plots are the closest pair's gap with the contact and
  sensing lines, and the number of vehicles in the world and arrived.

The frame is NED (x north, y east, z down). The 3D scene puts east on its first axis, north on
its second and ``z`` on its third, drawn reversed: "up" on screen is ``-z``, the view is a true
(right-handed) picture of the NED world, not a mirror image, and every axis shows its NED
values, so banks and turns look the way they are.

A run records ~17 500 samples; the page keeps at most ``max_samples`` of them, chosen so that
every plotted quantity changes by about the same small share of its total variation between
two kept samples (dense in the fast initial turn, sparse in the slow final approach), plus
the first, the last and each quantity's extremes (:func:`keep_indices`). A fleet keeps fewer
for many vehicles (at most :data:`POSITION_BUDGET` vehicle positions in all,
:func:`fleet_keep_indices`), and its positions travel as base64 float32, so the page of a few
hundred vehicles stays a few megabytes beside Plotly's. The slider steps through the kept
samples.

Examples
--------
>>> import tempfile
>>> import dipolarnav as dn
>>> from dipolarnav import fleet, viewer
>>> traj = dn.simulate(dn.scenarios.paper(), duration=2.0)
>>> path = viewer.write_html(traj, Path(tempfile.mkdtemp()) / "viewer.html")
>>> "plotly.js" in path.read_text()[:5000]
True
>>> swap = fleet.simulate_fleet(fleet.antipodal(3, 20.0), duration=0.5, engine="reference")
>>> page = viewer.write_fleet_html(swap, Path(tempfile.mkdtemp()) / "fleet.html")
>>> "plotly.js" in page.read_text()[:5000]
True
"""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
from plotly.offline import get_plotlyjs
from plotly.subplots import make_subplots

from .._errors import DipolarNavError
from ..laws._controller import wrap
from ..model.kinematics import J1, heading
from ..scenarios._scenario import Scenario
from . import _style
from ._scene import (
    _box,
    _check,
    _finite,
    _last_sample,
    collision_points,
    fleet_summary,
    one_vehicle_only,
    reached_by,
    sphere_mesh,
)

# The fleet's facts (fleet_summary, reached_by, ...) come from dipolarnav.figures._fleet,
# imported inside the functions that draw a fleet: one vehicle's page needs no Matplotlib.

#: A run (:class:`dipolarnav.Trajectory` or a fleet's), read by its attributes: the viewer
#: imports no result module (the result draws itself with it; tests/test_imports.py).
Trajectory = Any

__all__ = ["GLYPH_FACES", "GLYPH_VERTICES", "POSITION_BUDGET", "aircraft_glyph",
           "fleet_keep_indices", "fleet_scene_figure", "fleet_viewer_html", "keep_indices",
           "plots_figure", "scene_figure", "viewer_html", "write_fleet_html", "write_html"]

#: The aircraft glyph in the body frame (x forward, y starboard, z down), length 1:
#: nose, port and starboard wing tips, tail notch, fin top (up is -z), fin root.
GLYPH_VERTICES = np.array([
    [0.6, 0.0, 0.0],
    [-0.4, -0.55, 0.0],
    [-0.4, 0.55, 0.0],
    [-0.25, 0.0, 0.0],
    [-0.4, 0.0, -0.3],
    [0.05, 0.0, 0.0],
])
#: Triangles of the glyph (vertex indices): port wing, starboard wing, fin.
GLYPH_FACES = np.array([[0, 1, 3], [0, 3, 2], [5, 3, 4]])
#: Face colours: port red, starboard green (as navigation lights), fin grey; the moving vehicle's
#: are saturated, with a yellow fin.
_FACE_COLORS = ("#d98c8c", "#8cc48c", "#c8c8c8")
_VEHICLE_COLORS = ("#e00000", "#00b000", "#ffc800")

#: The moving vehicle's glyph is this many times the attitude glyphs along the path.
VEHICLE_SCALE = 2.0

#: Lengths have no unit of their own: the scenario's (the README's "units").
LENGTH_UNIT = "[units]"
#: The share of the scene pane the 3D scene takes at first; its legend has the rest (the page
#: resizes the scene to the legend's drawn width).
SCENE_WIDTH = 0.8
# Room above the plots for the toolbar (Plotly's modebar) and, in the plots pane, the legend
# (one vehicle's has two rows of series names, a fleet's one).
TOP_MARGIN = 34
PLOTS_TOP_MARGIN = 82
_FLEET_PLOTS_TOP_MARGIN = 60

SCENE_DIV = "dipolarnav-scene"
PLOTS_DIV = "dipolarnav-plots"
SLIDER_ID = "dipolarnav-time"

#: A fleet's page holds at most this many vehicle positions (kept samples times vehicles).
POSITION_BUDGET = 150_000
#: Whatever the budget, at least this many samples of a fleet are kept (if the run has them).
MIN_SAMPLES = 60
#: The colour of a legend entry that stands for traces coloured vehicle by vehicle.
LEGEND_COLOR = "#555555"

_RATE_SERIES = (("w1", "w1 (bank rate)"), ("w2", "w2 (elevation rate)"),
                ("w3", "w3 (azimuth rate)"), ("r", "r (body yaw rate)"))
_VIEWS = ("path", "workspace")


# -- geometry ---------------------------------------------------------------------------------
def aircraft_glyph(position, attitude, size: float) -> np.ndarray:
    """The vertices of the aircraft glyph placed at ``position`` with ``attitude``.

    Parameters
    ----------
    position : array_like, shape (..., 3)
        Positions (NED).
    attitude : array_like, shape (..., 3)
        ``(bank, elevation, azimuth)`` in radians; the glyph is turned by
        :func:`dipolarnav.kinematics.J1`.
    size : float
        Length of the glyph, nose to tail.

    Returns
    -------
    ndarray, shape (..., 6, 3)
        ``position + size * J1(attitude) @ v`` for each vertex ``v`` of :data:`GLYPH_VERTICES`.
    """
    rotation = J1(attitude)
    body = size * GLYPH_VERTICES
    return np.asarray(position, dtype=float)[..., None, :] + np.einsum("...ij,vj->...vi",
                                                                       rotation, body)


def _cone_mesh(tip, direction, length: float, radius: float, n: int = 16):
    """Vertices and triangles of a cone with its tip at ``tip`` pointing along ``direction``."""
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    helper = np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    e1 = np.cross(d, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    base = np.asarray(tip, dtype=float) - length * d
    angles = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    ring = base + radius * (np.cos(angles)[:, None] * e1 + np.sin(angles)[:, None] * e2)
    vertices = np.vstack([tip, base, ring])
    k = np.arange(n)
    side = np.column_stack([np.zeros(n, int), 2 + k, 2 + (k + 1) % n])
    bottom = np.column_stack([np.ones(n, int), 2 + (k + 1) % n, 2 + k])
    return vertices, np.vstack([side, bottom])


# -- decimation -------------------------------------------------------------------------------
def keep_indices(t, series, max_samples: int) -> np.ndarray:
    """Indices of the samples to keep, at most ``max_samples``, sorted.

    The samples are spaced evenly in a "progress" that adds up, from one sample to the next,
    the elapsed share of the time span and, for each series, the share of its total variation
    (the sum of ``|change|``): a series that moves fast gets dense samples where it moves.
    The first and last samples and each series' smallest and largest (finite) values are
    always kept.

    Parameters
    ----------
    t : array_like, shape (n,)
        Sample times.
    series : sequence of array_like, each shape (n,)
        The quantities to follow (non-finite values are skipped).
    max_samples : int
        Upper bound on the number of indices (at least 2).

    Returns
    -------
    ndarray of int
        All of ``range(n)`` when ``n <= max_samples``.

    Raises
    ------
    ValueError
        If ``max_samples < 2`` or a series has not the length of ``t``.
    """
    t = np.asarray(t, dtype=float)
    n = len(t)
    if max_samples < 2:
        raise DipolarNavError(f"max_samples: must be at least 2, got {max_samples}")
    arrays = [np.asarray(s, dtype=float) for s in series]
    for i, s in enumerate(arrays):
        if s.shape != t.shape:
            raise DipolarNavError(f"series[{i}]: shape {s.shape}, expected {t.shape}")
    if n <= max_samples:
        return np.arange(n)
    steps = np.zeros(n - 1)
    dt = np.diff(t)
    span = np.nansum(np.abs(dt))
    if span > 0:
        steps += np.nan_to_num(np.abs(dt)) / span
    extremes = []
    for s in arrays:
        change = np.abs(np.diff(s))
        change[~np.isfinite(change)] = 0.0
        total = change.sum()
        if total > 0:
            steps += change / total
        finite = np.flatnonzero(np.isfinite(s))
        if len(finite):
            extremes += [finite[np.argmin(s[finite])], finite[np.argmax(s[finite])]]
    progress = np.concatenate([[0.0], np.cumsum(steps)])
    extremes = np.unique(np.array(extremes, dtype=int))
    budget = max_samples - 2 - len(extremes)
    if budget < 1:  # more extremes than room: even steps in progress only
        budget, extremes = max_samples - 2, np.array([], dtype=int)
    fixed = np.concatenate([[0, n - 1], extremes])

    def pick(count: int) -> np.ndarray:
        targets = np.linspace(0.0, progress[-1], count + 2)[1:-1]
        even = np.searchsorted(progress, targets).clip(0, n - 1)
        return np.unique(np.concatenate([fixed, even])).astype(int)

    # Several targets fall on one sample where a series jumps: ask for more targets, as many
    # as still fit (bisection on their number).
    lo, hi = budget, max(budget, n)
    best = pick(lo)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        chosen = pick(mid)
        if len(chosen) <= max_samples:
            lo, best = mid, chosen
        else:
            hi = mid
    return best


def fleet_keep_indices(traj, max_samples: int = 1000) -> np.ndarray:
    """The samples the viewer keeps: at most ``max_samples``, and fewer for many vehicles.

    The number kept is ``min(max_samples, max(MIN_SAMPLES, POSITION_BUDGET // N))``. They are
    spaced (:func:`dipolarnav.viewer.keep_indices`) evenly in the distance flown by the whole
    fleet, the elapsed time, the closest pair's gap and the number of vehicles in the world;
    the first, the last and the closest approach are kept.

    Parameters
    ----------
    traj : Trajectory of a fleet
    max_samples : int
        At least 2.

    Returns
    -------
    ndarray of int
        Sorted sample indices.

    Raises
    ------
    DipolarNavError
        If ``max_samples`` is not an integer of at least 2.
    """
    if isinstance(max_samples, bool) or not isinstance(max_samples, int | np.integer) \
            or max_samples < 2:
        raise DipolarNavError(f"max_samples: must be an integer of at least 2, got {max_samples!r}")
    n = len(traj.vehicles)
    count = int(min(max_samples, max(MIN_SAMPLES, POSITION_BUDGET // max(n, 1))))
    p = np.asarray(traj.positions, dtype=float)
    steps = np.linalg.norm(np.diff(p, axis=0), axis=2)
    steps = np.where(np.isfinite(steps), steps, 0.0).sum(axis=1)
    flown = np.concatenate([[0.0], np.cumsum(steps)])
    gap = np.asarray(traj.separation, dtype=float)
    gap = np.where(np.isfinite(gap), gap, np.nan)
    in_world = np.asarray(traj.active, dtype=float).sum(axis=1)
    return keep_indices(traj.t, [flown, gap, in_world], count)


# -- the scene of N vehicles --------------------------------------------------------------------
def _is_fleet(traj) -> bool:
    """A fleet's states are ``(T, N, 6)``, one vehicle's ``(T, 6)``."""
    return np.ndim(getattr(traj, "states", None)) == 3


def _vehicles(traj, scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The run as N vehicles: positions ``(T, N, 3)``, starts and goals ``(N, 3)`` (NED); one
    vehicle is N = 1."""
    if not _is_fleet(traj):
        return (np.asarray(traj.positions, dtype=float)[:, None], scenario.start.position[None],
                scenario.goal.position[None])
    return (np.asarray(traj.positions, dtype=float),
            np.array([v.start.position for v in scenario.vehicles]),
            np.array([v.goal.position for v in scenario.vehicles]))


def _core(traj, scenario) -> np.ndarray:
    """Every finite position of the run, and the starts and goals: what the views must hold."""
    p, starts, goals = _vehicles(traj, scenario)
    p = p.reshape(-1, 3)
    return np.concatenate([p[np.all(np.isfinite(p), axis=1)], starts, goals])


def _boxes(traj, scenario) -> dict[str, tuple[np.ndarray, float]]:
    """Cubes (centre, half side) for the two views: the paths and the obstacles near them, and
    the whole workspace."""
    path_box = _box(_core(traj, scenario), scenario.world.obstacles, near=0.25,
                    least_span=max(1e-6 * scenario.world.radius, 1e-9), margin=1.1)
    return {"path": path_box, "workspace": (np.zeros(3), scenario.world.radius * 1.02)}


def _on_screen(points, *, as_lists: bool = False) -> dict:
    """NED points as the scene's coordinates: east, north, down (the last axis drawn reversed).

    ``as_lists`` gives plain lists (not typed arrays) for the traces the page's script moves.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    xyz = {"x": p[:, 1], "y": p[:, 0], "z": p[:, 2]}
    return {k: v.tolist() for k, v in xyz.items()} if as_lists else xyz


_NED_HOVER = "x %{y:.4g}, y %{x:.4g}, z %{z:.4g}"


def _world(fig: go.Figure, world) -> None:
    """The obstacles (opaque, the figures' colours) and the translucent workspace boundary."""
    for i, o in enumerate(world.obstacles):
        x, y, z = sphere_mesh(o.center, o.radius, 36, 18)
        color = _style.obstacle_color(i)
        fig.add_trace(go.Surface(
            x=y, y=x, z=z, colorscale=[[0, color], [1, color]], showscale=False, opacity=0.85,
            name=f"obstacle {i}", showlegend=True,
            hovertemplate=(f"obstacle {i}: centre {np.round(o.center, 4).tolist()}, "
                           f"radius {o.radius:g}<extra></extra>"),
            lighting=dict(ambient=0.6, diffuse=0.6, specular=0.05)))
    x, y, z = sphere_mesh(np.zeros(3), world.radius, 48, 24)
    fig.add_trace(go.Surface(x=y, y=x, z=z, colorscale=[[0, _style.WORKSPACE], [1, _style.WORKSPACE]],
                             showscale=False, opacity=0.12, name="workspace boundary",
                             showlegend=True, hoverinfo="skip"))


def _legend_proxies(fig: go.Figure) -> None:
    """Give the legend one colour string per entry: every trace coloured per vehicle (an
    array of colours or of vehicle numbers) leaves the legend to a point-less proxy of the
    same name, mode and group, drawn in :data:`LEGEND_COLOR`, appended after every trace
    (the page finds the traces by the first index of their names). Plotly's legend takes a
    trace's colour as one colour: given an array, Chromium's console logged "Invalid color
    specifier: Array(3)" at every legend redraw. Clicking the entry still toggles the traces
    (the legend group)."""
    for trace in list(fig.data):
        if trace.type != "scatter3d" or trace.showlegend is False:
            continue
        marker_color, line_color = trace.marker.color, trace.line.color
        if isinstance(marker_color, str | type(None)) and isinstance(line_color, str | type(None)):
            continue
        trace.update(showlegend=False, legendgroup=trace.name)
        marker = dict(color=LEGEND_COLOR,
                      size=trace.marker.size if np.isscalar(trace.marker.size) else 5,
                      symbol=trace.marker.symbol if isinstance(trace.marker.symbol, str)
                      else "circle")
        line = dict(color=LEGEND_COLOR, width=trace.line.width or 2)
        fig.add_trace(go.Scatter3d(x=[None], y=[None], z=[None], mode=trace.mode,
                                   name=trace.name, legendgroup=trace.name, showlegend=True,
                                   opacity=trace.opacity, marker=marker, line=line,
                                   hoverinfo="skip"))


def _scene_layout(fig: go.Figure, boxes: dict, view: str, zoom_label: str) -> go.Figure:
    """The scene's axes, camera and legend, and the buttons between the two views (``view``
    first); the legend gets one colour per entry (:func:`_legend_proxies`)."""
    if view not in _VIEWS:
        raise DipolarNavError(f"view: must be 'path' or 'workspace', got {view!r}")
    _legend_proxies(fig)

    def ranges(box) -> dict[str, list[float]]:  # scene axes: east, north, down (reversed)
        mid, half = box
        return {"scene.xaxis.range": [float(mid[1] - half), float(mid[1] + half)],
                "scene.yaxis.range": [float(mid[0] - half), float(mid[0] + half)],
                "scene.zaxis.range": [float(mid[2] + half), float(mid[2] - half)]}

    initial = ranges(boxes[view])
    axis = dict(showbackground=True, backgroundcolor="#f4f6fa", gridcolor="#d0d6e0",
                zerolinecolor="#b0b8c8")
    fig.update_layout(
        scene=dict(
            xaxis=dict(title=dict(text=f"y (east) {LENGTH_UNIT}"),
                       range=initial["scene.xaxis.range"], **axis),
            yaxis=dict(title=dict(text=f"x (north) {LENGTH_UNIT}"),
                       range=initial["scene.yaxis.range"], **axis),
            zaxis=dict(title=dict(text=f"z (down) {LENGTH_UNIT}"),
                       range=initial["scene.zaxis.range"], **axis),
            # The legend has the right-hand strip to itself: never over an axis title.
            domain=dict(x=[0.0, SCENE_WIDTH], y=[0.0, 1.0]),
            aspectmode="cube",
            camera=dict(up=dict(x=0, y=0, z=1), eye=dict(x=-0.7, y=2.3, z=0.9)),
        ),
        uirevision="dipolarnav", margin=dict(l=0, r=0, t=TOP_MARGIN, b=0),
        legend=dict(orientation="v", x=1.0, xanchor="right", y=0.5,
                    yanchor="middle", font=dict(size=11), bgcolor="rgba(255,255,255,0.7)"),
        updatemenus=[dict(type="buttons", direction="left", x=0.0, xanchor="left", y=1.0,
                          yanchor="top", showactive=True, active=_VIEWS.index(view),
                          buttons=[dict(label=zoom_label, method="relayout",
                                        args=[ranges(boxes["path"])]),
                                   dict(label="whole workspace", method="relayout",
                                        args=[ranges(boxes["workspace"])])])],
    )
    return fig


def _time_axis(fig: go.Figure, rows: int, t0: float, top: int, **layout) -> go.Figure:
    """The plots' shared time axis, the cursor the slider moves (``shapes[0]``) and the legend
    above the first row (below the toolbar: over no axis title)."""
    fig.update_xaxes(title_text="t [s]", row=rows, col=1)
    cursor = dict(type="line", xref="x", yref="paper", x0=t0, x1=t0, y0=0, y1=1,
                  line=dict(color="#444444", width=1.5, dash="dash"))
    # Assigned, not given to update_layout: that would update the shapes there element by
    # element (the first, a zero line, twice) and drop the cursor.
    fig.layout.shapes = [cursor, *fig.layout.shapes]
    fig.update_layout(uirevision="dipolarnav", margin=dict(l=60, r=10, t=top, b=40),
                      legend=dict(orientation="h", x=0.0, xanchor="left", y=1.0,
                                  yanchor="bottom", font=dict(size=11)), **layout)
    return fig


def _rounded(values, decimals: int) -> list:
    """Values rounded for the page, ``None`` where not finite (JSON has no NaN)."""
    a = np.round(np.asarray(values, dtype=float), decimals)
    return [float(v) if math.isfinite(v) else None for v in a.ravel()]


def _b64(values: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(values, dtype=dtype).tobytes()).decode("ascii")


# -- one vehicle ----------------------------------------------------------------------------------
def _series(traj: Trajectory) -> dict[str, np.ndarray]:
    c = traj.commands
    return {"x": traj.states[:, 0], "y": traj.states[:, 1], "z": traj.states[:, 2],
            "bank": traj.states[:, 3], "elevation": traj.states[:, 4],
            "azimuth": traj.states[:, 5], "V": traj.potential, "clearance": traj.clearance,
            "u": c[:, 0], "w1": c[:, 1], "w2": c[:, 2], "w3": c[:, 3], "r": traj.yaw_rate}


def _glyph_size(traj: Trajectory, scenario: Scenario) -> float:
    p = _core(traj, scenario)
    span = float((p.max(axis=0) - p.min(axis=0)).max())
    return max(0.045 * span, 2.0 * scenario.vehicle_radius, 1e-3 * scenario.world.radius)


def _glyph_mesh(vertices: np.ndarray, name: str, colors=_FACE_COLORS, as_lists: bool = False,
                **kwargs) -> go.Mesh3d:
    """One Mesh3d trace of one or more glyphs, ``vertices`` of shape (m, 6, 3)."""
    m = len(vertices)
    nv = len(GLYPH_VERTICES)
    faces = (GLYPH_FACES[None] + nv * np.arange(m)[:, None, None]).reshape(-1, 3)
    return go.Mesh3d(**_on_screen(vertices, as_lists=as_lists), i=faces[:, 0], j=faces[:, 1],
                     k=faces[:, 2], facecolor=list(colors) * m, flatshading=True,
                     lighting=dict(ambient=0.7, diffuse=0.5, specular=0.1), name=name,
                     showlegend=True, **kwargs)


def _pose_traces(position, attitude, length: float, color: str, name: str) -> list:
    h = heading(attitude)
    tip = position + length * h
    vertices, faces = _cone_mesh(tip, h, 0.3 * length, 0.12 * length)
    shaft = np.array([position, tip - 0.25 * length * h])
    return [
        go.Scatter3d(**_on_screen(position), mode="markers",
                     marker=dict(size=6, color=color, symbol="diamond"), name=name,
                     legendgroup=name, hovertemplate=f"{name}<br>{_NED_HOVER}<extra></extra>"),
        go.Scatter3d(**_on_screen(shaft), mode="lines",
                     line=dict(color=color, width=6), legendgroup=name, showlegend=False,
                     hoverinfo="skip"),
        go.Mesh3d(**_on_screen(vertices), i=faces[:, 0],
                  j=faces[:, 1], k=faces[:, 2], color=color, flatshading=True,
                  legendgroup=name, showlegend=False, name=f"{name} heading", hoverinfo="name"),
    ]


def _resolve(traj: Trajectory, scenario: Scenario | None) -> Scenario:
    scenario = scenario if scenario is not None else traj.scenario
    if scenario is None:
        raise DipolarNavError("scenario: the trajectory carries none; pass scenario=")
    return scenario


def scene_figure(traj: Trajectory, scenario: Scenario | None = None, *, max_samples: int = 2000,
                 n_glyphs: int = 16, view: str = "path") -> go.Figure:
    """One vehicle's 3D scene: path, obstacles, boundary, start and goal, attitude glyphs, the
    vehicle.

    Parameters
    ----------
    traj : Trajectory
    scenario : Scenario, optional
        Default: ``traj.scenario``.
    max_samples : int
        Most samples of the path kept (see :func:`keep_indices`).
    n_glyphs : int
        Number of attitude glyphs, evenly spaced along the path's length.
    view : {"path", "workspace"}
        The initial axis ranges: a cube around the path and the obstacles near it, or the
        whole workspace. Buttons on the figure switch between them.

    Returns
    -------
    plotly.graph_objects.Figure
        The vehicle glyph (trace named ``"vehicle"``) sits at the first sample.
    """
    one_vehicle_only(traj, "scene_figure")
    scenario = _resolve(traj, scenario)
    keep = keep_indices(traj.t, list(_series(traj).values()), max_samples)
    p = traj.positions
    size = _glyph_size(traj, scenario)
    fig = go.Figure()
    _world(fig, scenario.world)
    fig.add_trace(go.Scatter3d(
        **_on_screen(p[keep]), mode="lines", name="path",
        line=dict(color=_style.PATH, width=5), customdata=traj.t[keep],
        hovertemplate=f"t %{{customdata:.3f}} s<br>{_NED_HOVER}<extra>path</extra>"))

    start, goal = scenario.start, scenario.goal
    fig.add_traces(_pose_traces(start.position, start.attitude, 2.2 * size, _style.START, "start"))
    fig.add_traces(_pose_traces(goal.position, goal.attitude, 2.2 * size, _style.GOAL, "goal"))

    finite = np.flatnonzero(np.all(np.isfinite(traj.states), axis=1))
    if len(finite) and n_glyphs > 0:
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p[finite], axis=0),
                                                              axis=1))])
        if arc[-1] > 0:
            at = finite[np.searchsorted(arc, np.linspace(0.0, arc[-1], n_glyphs))
                        .clip(0, len(finite) - 1)]
        else:
            at = finite[np.linspace(0, len(finite) - 1, n_glyphs).round().astype(int)]
        at = np.unique(at)
        fig.add_trace(_glyph_mesh(aircraft_glyph(p[at], traj.attitudes[at], size),
                                  "attitude", hoverinfo="name"))

    first = finite[0] if len(finite) else 0
    fig.add_trace(_glyph_mesh(aircraft_glyph(p[first], traj.attitudes[first],
                                             VEHICLE_SCALE * size)[None], "vehicle",
                              colors=_VEHICLE_COLORS, as_lists=True, hoverinfo="name"))
    fig.add_trace(go.Scatter3d(**_on_screen(p[first], as_lists=True), mode="markers",
                               marker=dict(size=5, color="#ffd400",
                                           line=dict(color="black", width=1)),
                               name="vehicle position", showlegend=False, hoverinfo="skip"))
    return _scene_layout(fig, _boxes(traj, scenario), view, "zoom on path")


def plots_figure(traj: Trajectory, *, max_samples: int = 2000) -> go.Figure:
    """V, the clearance, u and the rates against time, with a time cursor (``shapes[0]``).

    Parameters
    ----------
    traj : Trajectory
    max_samples : int
        Most samples kept (see :func:`keep_indices`).

    Returns
    -------
    plotly.graph_objects.Figure
        Four rows sharing the time axis; the last traces, one per plotted series, are the
        single-point markers of the current sample ("now"), at the first sample.
    """
    one_vehicle_only(traj, "plots_figure")
    s = _series(traj)
    keep = keep_indices(traj.t, list(s.values()), max_samples)
    t = traj.t[keep].astype(np.float32)
    rows = [("V<br>[-]", [("V", "V (potential)")]),
            (f"clearance<br>{LENGTH_UNIT}", [("clearance", "clearance")]),
            (f"u<br>{LENGTH_UNIT[:-1]}/s]", [("u", "u (speed)")]),
            ("rates<br>[rad/s]", list(_RATE_SERIES))]
    fig = make_subplots(rows=len(rows), cols=1, shared_xaxes=True, vertical_spacing=0.03)
    colors = _style.SERIES
    for row, (title, members) in enumerate(rows, start=1):
        for key, label in members:
            fig.add_trace(go.Scatter(x=t, y=s[key][keep].astype(np.float32), mode="lines",
                                     name=label, line=dict(color=colors[key], width=1.5),
                                     showlegend=row == len(rows),
                                     hovertemplate=f"{label}: %{{y:.4g}}<extra>t %{{x:.3f}} s"
                                                   f"</extra>"),
                          row=row, col=1)
        fig.update_yaxes(title_text=title, title_font_size=12, title_standoff=4, row=row, col=1)
    fig.add_hline(y=0.0, line=dict(color="#999999", width=1, dash="dot"), row=2, col=1)
    for row, (_, members) in enumerate(rows, start=1):
        for key, _ in members:
            fig.add_trace(go.Scatter(x=[float(traj.t[0])], y=[_finite(s[key][0])],
                                     mode="markers", marker=dict(size=7, color=colors[key]),
                                     name="now", showlegend=False, hoverinfo="skip"),
                          row=row, col=1)
    return _time_axis(fig, len(rows), float(traj.t[0]), PLOTS_TOP_MARGIN, hovermode="x unified")


def _vehicle_frames(traj: Trajectory, scenario: Scenario, keep: np.ndarray) -> dict:
    """What the page's script needs per slider position: glyph vertices and the readout."""
    size = VEHICLE_SCALE * _glyph_size(traj, scenario)
    decimals = max(0, 6 - math.ceil(math.log10(max(scenario.world.radius, 1e-12))))
    p, a = traj.positions[keep], traj.attitudes[keep]
    glyph = aircraft_glyph(p, a, size)  # (n, 6, 3), NED
    c = traj.commands[keep]
    return {  # gx, gy, gz: the scene's axes (east, north, down)
        "n": len(keep), "nverts": len(GLYPH_VERTICES),
        "t": _rounded(traj.t[keep], 6),
        "gx": _rounded(glyph[..., 1], decimals), "gy": _rounded(glyph[..., 0], decimals),
        "gz": _rounded(glyph[..., 2], decimals),
        "x": _rounded(p[:, 0], decimals), "y": _rounded(p[:, 1], decimals),
        "z": _rounded(p[:, 2], decimals),
        "attitude_deg": [_rounded(np.degrees(wrap(a[:, i])), 2) for i in range(3)],
        "values": [_rounded(v, 10) for v in (traj.potential[keep], traj.clearance[keep], c[:, 0],
                                             c[:, 1], c[:, 2], c[:, 3], traj.yaw_rate[keep])],
    }


def _metric_text(metrics: dict, key: str, fmt: str) -> str:
    v = metrics.get(key)
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    return format(v, fmt)


def _vehicle_page(traj: Trajectory, scenario: Scenario, max_samples: int, n_glyphs: int,
                  view: str) -> str:
    scene = scene_figure(traj, scenario, max_samples=max_samples, n_glyphs=n_glyphs, view=view)
    plots = plots_figure(traj, max_samples=max_samples)
    keep = keep_indices(traj.t, list(_series(traj).values()), max_samples)
    m = traj.metrics
    facts = (f"{traj.message}. Minimum clearance {_metric_text(m, 'min_clearance', '.4g')} "
             f"(to {m.get('min_clearance_to', 'n/a')}), path length "
             f"{_metric_text(m, 'path_length', '.4g')}, Lyapunov check "
             f"{m.get('lyapunov_check', 'n/a')}. {len(keep)} of {len(traj.t)} recorded samples "
             f"shown (denser where the state changes fast); glyphs: port wing red, starboard "
             f"green, fin up. Frame NED (z down), drawn with up on screen along -z.")
    return _page(f"dipolarnav viewer: {scenario.name}", f"{scenario.name}: {traj.status.value}",
                 facts, scene, plots, _vehicle_frames(traj, scenario, keep), _VEHICLE_SCRIPT,
                 readout_lines=2, play_ms=33,
                 vehicleTrace=[tr.name for tr in scene.data].index("vehicle"))


# -- a fleet --------------------------------------------------------------------------------------
def _joined(paths: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Paths as one polyline broken by NaN rows, and each point's vehicle number."""
    pieces, owners = [], []
    for i, q in enumerate(paths):
        pieces += [q, np.full((1, 3), np.nan)]
        owners += [np.full(len(q) + 1, i)]
    return np.concatenate(pieces), np.concatenate(owners)


def _colorscale(colors: list[str]) -> list:
    """A stepped colorscale: value ``i`` (with ``cmin=-0.5, cmax=N-0.5``) is ``colors[i]``."""
    n = len(colors)
    scale = []
    for i, c in enumerate(colors):
        scale += [[i / n, c], [(i + 1) / n, c]]
    return scale


def fleet_scene_figure(traj, keep: np.ndarray, *, trail: int = 25,
                       view: str = "path") -> go.Figure:
    """A fleet's 3D scene: the world, the paths, starts, goals, collisions, and the moving fleet.

    Parameters
    ----------
    traj : Trajectory of a fleet
    keep : ndarray of int
        The kept samples (:func:`fleet_keep_indices`); the paths are drawn through them.
    trail : int
        Kept samples in each vehicle's trail.
    view : {"path", "workspace"}
        As for :func:`scene_figure` (the cube holds every path).

    Returns
    -------
    plotly.graph_objects.Figure
        Traces named ``"trails"`` and ``"vehicles"`` (one marker per vehicle, at the first
        kept sample) are the ones the page moves.
    """

    sc = traj.scenario
    n = len(sc.vehicles)
    colors = list(_style.vehicle_colors(n))
    scale = dict(colorscale=_colorscale(colors), cmin=-0.5, cmax=n - 0.5)
    fig = go.Figure()
    _world(fig, sc.world)
    last = _last_sample(traj)
    p, starts, goals = _vehicles(traj, sc)
    paths = []
    for i in range(n):
        idx = np.unique(np.append(keep[keep <= last[i]], last[i]))
        q = p[idx, i]
        paths.append(q[np.all(np.isfinite(q), axis=1)])
    joined, owner = _joined(paths)
    width = 4 if n <= 10 else 2
    fig.add_trace(go.Scatter3d(**_on_screen(joined), mode="lines", name="paths", opacity=0.45,
                               line=dict(color=owner, width=width, **scale), hoverinfo="skip"))
    labels = [f"vehicle {i}: {v.get('status', '')}" for i, v in enumerate(traj.vehicles)]
    small = n <= 30
    fig.add_trace(go.Scatter3d(**_on_screen(starts), mode="markers", name="starts",
                               marker=dict(size=4 if small else 2.5, color=colors,
                                           symbol="circle"),
                               text=labels, hovertemplate="%{text} start<extra></extra>"))
    fig.add_trace(go.Scatter3d(**_on_screen(goals), mode="markers", name="goals",
                               marker=dict(size=5 if small else 3, color=colors, symbol="diamond",
                                           line=dict(color="black", width=1)),
                               text=labels, hovertemplate="%{text} goal<extra></extra>"))
    boxes = _boxes(traj, sc)
    length = 0.08 * boxes["path"][1]
    tips = goals + length * np.array([heading(v.goal.attitude) for v in sc.vehicles])
    arrows, arrow_owner = _joined([np.array([g, t]) for g, t in zip(goals, tips, strict=True)])
    fig.add_trace(go.Scatter3d(**_on_screen(arrows), mode="lines", name="goal headings",
                               line=dict(color=arrow_owner, width=5 if small else 3, **scale),
                               hoverinfo="skip"))
    crashes = collision_points(traj)
    if crashes:
        pts = np.array([c[3] for c in crashes])
        fig.add_trace(go.Scatter3d(
            **_on_screen(pts), mode="markers", name="collisions",
            marker=dict(size=7, color=_style.CONTACT, symbol="x"),
            text=[f"collision {i}-{j} at t = {t:.4g} s" for i, j, t, _ in crashes],
            hovertemplate="%{text}<extra></extra>"))
    first = int(keep[0])
    start_trail, start_owner = _joined([p[first:first + 1, i] for i in range(n)])
    fig.add_trace(go.Scatter3d(**_on_screen(start_trail), mode="lines", name="trails",
                               showlegend=False, line=dict(color=start_owner, width=width + 2,
                                                           **scale), hoverinfo="skip"))
    fig.add_trace(go.Scatter3d(
        **_on_screen(p[first]), mode="markers", name="vehicles",
        marker=dict(size=6 if small else 3.5, color=colors,
                    symbol=["circle" if a else "x" for a in traj.active[first]],
                    line=dict(color="black", width=1)),
        text=[f"vehicle {i}" for i in range(n)], hovertemplate="%{text}<extra></extra>"))
    return _scene_layout(fig, boxes, view, "zoom on the fleet")


def _fleet_plots_figure(traj, keep: np.ndarray) -> go.Figure:
    """The closest gap and the vehicle counts against time, with a cursor (``shapes[0]``)."""

    sc = traj.scenario
    t = np.asarray(traj.t, dtype=float)[keep]
    gap = np.asarray(traj.separation, dtype=float)[keep]
    pair = np.asarray(traj.separation_pair, dtype=int)[keep]
    radii = np.array([v.radius for v in sc.vehicles])
    sensing = np.full(len(keep), np.nan)
    has = pair[:, 0] >= 0
    sensing[has] = sc.sensing_radius - radii[pair[has, 0]] - radii[pair[has, 1]]
    active = np.asarray(traj.active)[keep]
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.06,
                        row_heights=[0.72, 0.28])
    text = [f"{i}-{j}" if i >= 0 else "none" for i, j in pair]
    fig.add_trace(go.Scatter(x=t, y=_rounded(gap, 6), mode="lines", name="closest pair's gap",
                             line=dict(color=_style.PATH, width=1.5), text=text,
                             hovertemplate="gap %{y:.4g} (pair %{text})<extra>t %{x:.3f} s"
                                           "</extra>"), row=1, col=1)
    fig.add_trace(go.Scatter(x=t, y=_rounded(sensing, 6), mode="lines", name="d_s - r_i - r_j",
                             line=dict(color="#555555", width=1, dash="dash"),
                             hoverinfo="skip"), row=1, col=1)
    fig.add_trace(go.Scatter(x=t, y=active.sum(axis=1).tolist(), mode="lines",
                             line=dict(color=_style.SERIES["clearance"], width=1.5, shape="hv"),
                             name="in the world"), row=2, col=1)
    fig.add_trace(go.Scatter(x=t, y=reached_by(traj, t).tolist(), mode="lines", name="reached",
                             line=dict(color=_style.START, width=1.5, shape="hv")), row=2, col=1)
    fig.add_hline(y=0.0, line=dict(color=_style.CONTACT, width=1.2), row=1, col=1)
    crashes = traj.metrics.get("collisions") or []
    if crashes:
        fig.add_trace(go.Scatter(x=[float(c[2]) for c in crashes], y=[0.0] * len(crashes),
                                 mode="markers", name="collisions",
                                 marker=dict(symbol="x", size=9, color=_style.CONTACT),
                                 text=[f"{int(c[0])}-{int(c[1])}" for c in crashes],
                                 hovertemplate="collision %{text}<extra>t %{x:.3f} s</extra>"),
                      row=1, col=1)
    fig.add_trace(go.Scatter(x=[float(t[0])], y=_rounded(gap[:1], 6), mode="markers",
                             marker=dict(size=8, color=_style.PATH), name="now",
                             showlegend=False, hoverinfo="skip"), row=1, col=1)
    fig.update_yaxes(title_text=f"closest gap<br>{LENGTH_UNIT}", title_font_size=12, row=1,
                     col=1)
    fig.update_yaxes(title_text="vehicles", title_font_size=12, row=2, col=1)
    return _time_axis(fig, 2, float(t[0]), _FLEET_PLOTS_TOP_MARGIN)


def _fleet_frames(traj, keep: np.ndarray, trail: int) -> dict:
    """What the page's script needs per slider position (positions as base64 float32); the
    one plotted value of the "now" marker is the closest pair's gap."""

    p = np.asarray(traj.positions, dtype=float)[keep]  # (K, N, 3), NED
    t = np.asarray(traj.t, dtype=float)[keep]
    return {
        "n": len(keep), "vehicles": p.shape[1], "trail": int(trail),
        "t": _rounded(t, 6),
        "positions": _b64(p[..., [1, 0, 2]], "<f4"),  # east, north, down
        "active": _b64(np.asarray(traj.active)[keep], "u1"),
        "values": [_rounded(np.asarray(traj.separation, dtype=float)[keep], 6)],
        "pair": np.asarray(traj.separation_pair, dtype=int)[keep].tolist(),
        "reached": reached_by(traj, t).tolist(),
    }


def _fleet_page(traj, max_samples: int, trail: int, view: str) -> str:

    if isinstance(trail, bool) or not isinstance(trail, int | np.integer) or trail < 0:
        raise DipolarNavError(f"trail: must be a non-negative integer, got {trail!r}")
    keep = fleet_keep_indices(traj, max_samples)
    scene = fleet_scene_figure(traj, keep, trail=trail, view=view)
    plots = _fleet_plots_figure(traj, keep)
    names = [tr.name for tr in scene.data]
    # The paths go through the kept samples, which the frames hold already: the page draws
    # them from there (half the file for a big fleet).
    scene.data[names.index("paths")].update(x=[], y=[], z=[], line_color=[])
    sc = traj.scenario
    n = len(sc.vehicles)
    message = str(traj.metrics.get("message", "")).rstrip(".")
    facts = (f"{message}. {len(keep)} of {len(traj.t)} recorded samples "
             f"shown (denser where the fleet moves fast). Sensing radius "
             f"{sc.sensing_radius:g}, coordination {getattr(sc, 'coordination', 'n/a')}. A "
             f"vehicle that has left the world stays as a cross where it left. Frame NED "
             f"(z down), drawn with up on screen along -z.")
    return _page(f"dipolarnav fleet viewer: {sc.name}",
                 f"{sc.name}: {n} vehicle{'s' if n != 1 else ''}, {fleet_summary(traj)}", facts,
                 scene, plots, _fleet_frames(traj, keep, trail), _FLEET_SCRIPT, readout_lines=1,
                 play_ms=40, pathsTrace=names.index("paths"), trailTrace=names.index("trails"),
                 vehicleTrace=names.index("vehicles"))


# -- the page -------------------------------------------------------------------------------------
_STYLE = """
html, body { margin: 0; height: 100%; font-family: system-ui, sans-serif; font-size: 14px; }
body { display: flex; flex-direction: column; }
header { padding: 6px 12px; border-bottom: 1px solid #ddd; flex: none; }
header h1 { font-size: 16px; margin: 0 0 2px 0; }
header p { margin: 0; color: #444; }
#dipolarnav-controls { display: flex; align-items: center; gap: 10px; padding: 6px 12px;
                       flex: none; }
#dipolarnav-time { flex: 1; }
#dipolarnav-readout { font-family: ui-monospace, monospace; font-size: 12px; white-space: pre;
                      line-height: 16px; height: READOUT_HEIGHT; overflow: hidden; flex: none;
                      padding: 0 12px 4px 12px; color: #222; }
#dipolarnav-panes { flex: 1; display: flex; min-height: 360px; overflow: hidden; }
#dipolarnav-scene { flex: 3; min-width: 0; }
#dipolarnav-plots { flex: 2; min-width: 0; }
"""

# The page's script: the slider picks a kept sample; what moves in the scene (the vehicles'
# part, KIND below: it defines text(i), the readout, and moves(i), the scene's restyles), the
# plots' cursor and "now" markers (relayout/restyle) and the readout follow, once a frame.
_SCRIPT = """
(function () {
  const D = DIPOLARNAV_DATA;
  const scene = document.getElementById(D.sceneDiv);
  const plots = document.getElementById(D.plotsDiv);
  const slider = document.getElementById(D.sliderId);
  const play = document.getElementById("dipolarnav-play");
  const readout = document.getElementById("dipolarnav-readout");
  const F = D.frames;
  const fmt = (v, d) => (v === null ? "n/a" : Number(v).toPrecision(d));
  let wanted = 0, shown = -1, timer = null, pending = false;
  const viewer = { n: F.n, index: 0, ready: false };
  window.dipolarnavViewer = viewer;
KIND
  function show(i) {
    const promises = [
      ...moves(i),
      Plotly.relayout(plots, { "shapes[0].x0": F.t[i], "shapes[0].x1": F.t[i] }),
      Plotly.restyle(plots, { x: D.markerTraces.map(() => [F.t[i]]),
                              y: D.markerTraces.map((_, k) => [F.values[k][i]]) },
                     D.markerTraces),
    ];
    readout.textContent = text(i);
    viewer.index = i;
    return Promise.all(promises);
  }
  function tick() {
    pending = false;
    if (wanted !== shown) {
      shown = wanted;
      const i = shown;
      show(i).then(() => { viewer.shown = i; });
    }
  }
  function want(i) {
    wanted = Math.max(0, Math.min(F.n - 1, i | 0));
    if (String(slider.value) !== String(wanted)) slider.value = wanted;
    if (!pending) { pending = true; requestAnimationFrame(tick); }
  }
  viewer.setIndex = (i) => { want(i); return new Promise((r) => requestAnimationFrame(() =>
    requestAnimationFrame(r))); };
  slider.addEventListener("input", () => want(Number(slider.value)));
  const step = Math.max(1, Math.round(F.n / 600));
  function stop() { clearInterval(timer); timer = null; play.textContent = "\\u25b6 play"; }
  play.addEventListener("click", () => {
    if (timer !== null) { stop(); return; }
    if (wanted >= F.n - 1) want(0);
    play.textContent = "\\u275a\\u275a pause";
    timer = setInterval(() => { if (wanted >= F.n - 1) stop(); else want(wanted + step); },
                        D.playMs);
  });
  const config = { responsive: true, displaylogo: false, displayModeBar: true };
  Promise.all([Plotly.newPlot(scene, D.scene.data, D.scene.layout, config),
               Plotly.newPlot(plots, D.plots.data, D.plots.layout, config)])
    // Fit the plots to their panes as laid out now (fonts in place).
    .then(() => Promise.all([Plotly.Plots.resize(scene), Plotly.Plots.resize(plots)]))
    .then(() => show(0))
    .then(fitScene)
    .then(() => { shown = 0; viewer.shown = 0; viewer.ready = true; });
  // The scene's legend gets a strip of its own on the right, as wide as it is: it never
  // covers the 3D axes' titles (drawn by WebGL, under it).
  function fitScene() {
    const legend = scene.querySelector(".legend");
    const width = scene.getBoundingClientRect().width;
    if (!legend || !width) return null;
    const share = Math.max(0.5, 1 - (legend.getBoundingClientRect().width + 12) / width);
    return Plotly.relayout(scene, { "scene.domain.x": [0, share], "legend.x": 1,
                                    "legend.xanchor": "right" });
  }
  let refit = null;
  window.addEventListener("resize", () => { clearTimeout(refit); refit = setTimeout(fitScene, 200); });
})();
"""

# One vehicle: its aircraft glyph and position marker move; the readout has two lines.
_VEHICLE_SCRIPT = """
  function glyph(i) {
    const a = i * F.nverts, b = a + F.nverts;
    return [F.gx.slice(a, b), F.gy.slice(a, b), F.gz.slice(a, b)];
  }
  function text(i) {
    const v = F.values, att = F.attitude_deg;
    return "t = " + F.t[i].toFixed(3) + " s   sample " + (i + 1) + "/" + F.n +
      "   position (" + fmt(F.x[i], 5) + ", " + fmt(F.y[i], 5) + ", " + fmt(F.z[i], 5) + ")" +
      "   bank " + fmt(att[0][i], 4) + "\\u00b0, elevation " + fmt(att[1][i], 4) +
      "\\u00b0, azimuth " + fmt(att[2][i], 4) + "\\u00b0\\n" +
      "V = " + fmt(v[0][i], 4) + "   clearance = " + fmt(v[1][i], 4) + "   u = " +
      fmt(v[2][i], 4) + "   w = (" + fmt(v[3][i], 3) + ", " + fmt(v[4][i], 3) + ", " +
      fmt(v[5][i], 3) + ")   r = " + fmt(v[6][i], 3) + " rad/s";
  }
  function moves(i) {
    const g = glyph(i);
    return [Plotly.restyle(scene, { x: [g[0], [F.y[i]]], y: [g[1], [F.x[i]]],
                                    z: [g[2], [F.z[i]]] }, [D.vehicleTrace, D.vehicleTrace + 1])];
  }
"""

# A fleet: a marker per vehicle (a cross once it has left) and its trail move; every path is
# drawn from the frames (the positions, base64 float32) before the first plot.
_FLEET_SCRIPT = """
  const N = F.vehicles;
  function bytes(b64) {
    const s = atob(b64), u = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
    return u;
  }
  const P = new Float32Array(bytes(F.positions).buffer);  // (n, N, 3): east, north, down
  const A = bytes(F.active);  // (n, N): 1 in the world
  viewer.vehicles = N;
  function at(k, i, c) { return P[(k * N + i) * 3 + c]; }
  viewer.position = (k, i) => [at(k, i, 0), at(k, i, 1), at(k, i, 2)];
  function markers(k) {
    const x = [], y = [], z = [], symbol = [];
    for (let i = 0; i < N; i++) {
      x.push(at(k, i, 0)); y.push(at(k, i, 1)); z.push(at(k, i, 2));
      symbol.push(A[k * N + i] ? "circle" : "x");
    }
    return { x: x, y: y, z: z, symbol: symbol };
  }
  function lines(k0, k1) {  // every vehicle's positions k0 .. k1, each followed by a break
    const x = [], y = [], z = [], c = [];
    for (let i = 0; i < N; i++) {
      for (let j = k0; j <= k1; j++) {
        x.push(at(j, i, 0)); y.push(at(j, i, 1)); z.push(at(j, i, 2)); c.push(i);
      }
      x.push(null); y.push(null); z.push(null); c.push(i);
    }
    return { x: x, y: y, z: z, c: c };
  }
  function text(k) {
    let inWorld = 0;
    for (let i = 0; i < N; i++) inWorld += A[k * N + i];
    const pair = F.pair[k];
    const closest = pair[0] < 0 ? "no pair within the sensing radius" :
      "closest pair " + pair[0] + "-" + pair[1] + ": gap " + fmt(F.values[0][k], 4);
    return "t = " + F.t[k].toFixed(3) + " s   sample " + (k + 1) + "/" + F.n +
      "   in the world " + inWorld + "/" + N + "   reached " + F.reached[k] + "   " + closest;
  }
  function moves(k) {
    const m = markers(k), tr = lines(Math.max(0, k - F.trail), k);
    return [
      Plotly.restyle(scene, { x: [tr.x], y: [tr.y], z: [tr.z], "line.color": [tr.c] },
                     [D.trailTrace]),
      Plotly.restyle(scene, { x: [m.x], y: [m.y], z: [m.z], "marker.symbol": [m.symbol] },
                     [D.vehicleTrace]),
    ];
  }
  // Every vehicle's path through the kept samples (it stays put once it has left).
  const paths = D.scene.data[D.pathsTrace], whole = lines(0, F.n - 1);
  paths.x = whole.x; paths.y = whole.y; paths.z = whole.z; paths.line.color = whole.c;
"""


def _page(title: str, heading: str, facts: str, scene: go.Figure, plots: go.Figure,
          frames: dict, script: str, *, readout_lines: int, play_ms: int, **traces) -> str:
    """The page of either: the header, the controls, the two panes, the data and the script
    (the common part with the vehicles' ``script`` in it); ``traces`` name the scene's traces
    the script moves."""
    data = {
        "sceneDiv": SCENE_DIV, "plotsDiv": PLOTS_DIV, "sliderId": SLIDER_ID, "playMs": play_ms,
        **traces, "markerTraces": [i for i, tr in enumerate(plots.data) if tr.name == "now"],
        "frames": frames,
        "scene": json.loads(pio.to_json(scene, validate=False)),
        "plots": json.loads(pio.to_json(plots, validate=False)),
    }
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    return "\n".join([
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{_STYLE.replace('READOUT_HEIGHT', f'{16 * readout_lines}px')}</style>",
        f"<script>{get_plotlyjs()}</script>",
        "</head>",
        "<body>",
        f"<header><h1>{html.escape(heading)}</h1><p>{html.escape(facts)}</p></header>",
        '<div id="dipolarnav-controls"><button id="dipolarnav-play" type="button">'
        "&#9654; play</button>"
        f'<input id="{SLIDER_ID}" type="range" min="0" max="{frames["n"] - 1}" step="1" '
        'value="0" aria-label="time (recorded sample)"></div>',
        '<div id="dipolarnav-readout"></div>',
        f'<div id="dipolarnav-panes"><div id="{SCENE_DIV}"></div><div id="{PLOTS_DIV}"></div>'
        "</div>",
        f"<script>const DIPOLARNAV_DATA = {payload};</script>",
        f"<script>{_SCRIPT.replace('KIND', script.strip(chr(10)))}</script>",
        "</body>",
        "</html>",
        "",
    ])


def viewer_html(traj, scenario: Scenario | None = None, *, max_samples: int | None = None,
                n_glyphs: int = 16, view: str = "path", trail: int = 25) -> str:
    """The viewer page of a run, one vehicle's or a fleet's, as one self-contained HTML
    document (Plotly's JavaScript embedded).

    Parameters
    ----------
    traj : Trajectory
        A simulated run, or one read back with :func:`dipolarnav.load_run` (a fleet's has
        states of shape ``(T, N, 6)``).
    scenario : Scenario, optional
        One vehicle's: default ``traj.scenario`` (a fleet's run carries its own).
    max_samples : int, optional
        Most samples kept for the paths, the plots and the slider: 2000 for one vehicle (see
        :func:`keep_indices`), 1000 for a fleet, fewer for many vehicles (see
        :func:`fleet_keep_indices`).
    n_glyphs : int
        One vehicle's attitude glyphs along the path.
    view : {"path", "workspace"}
        Initial 3D view (see :func:`scene_figure`).
    trail : int
        A fleet's: kept samples in each vehicle's trail (non-negative).

    Returns
    -------
    str

    Raises
    ------
    DipolarNavError
        If there is no scenario (or one is passed with a fleet's run), or an option is invalid.
    """
    if _is_fleet(traj):
        if scenario is not None:
            raise DipolarNavError("scenario: a fleet's run carries its own; pass none")
        return _fleet_page(traj, 1000 if max_samples is None else max_samples, trail, view)
    return _vehicle_page(traj, _resolve(traj, scenario), 2000 if max_samples is None
                         else max_samples, n_glyphs, view)


def write_html(traj, path: str | Path, scenario: Scenario | None = None, *,
               max_samples: int | None = None, n_glyphs: int = 16, view: str = "path",
               trail: int = 25) -> Path:
    """Write the viewer page (see :func:`viewer_html`) of one vehicle or a fleet to ``path``.

    Parameters
    ----------
    traj : Trajectory
    path : str or Path
        The HTML file to write (its folder must exist).
    scenario : Scenario, optional
        One vehicle's: default ``traj.scenario``.
    max_samples, n_glyphs, view, trail
        As for :func:`viewer_html`.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OSError
        If the file cannot be written.
    DipolarNavError
        As for :func:`viewer_html`.
    """
    path = Path(path)
    text = viewer_html(traj, scenario, max_samples=max_samples, n_glyphs=n_glyphs, view=view,
                       trail=trail)
    path.write_text(text, encoding="utf-8")
    return path


def fleet_viewer_html(traj, *, max_samples: int = 1000, trail: int = 25) -> str:
    """A fleet's viewer page: :func:`viewer_html` of a run checked to be a fleet's.

    Parameters
    ----------
    traj : Trajectory of a fleet
        Checked: :class:`~dipolarnav.DipolarNavError` if it is not a fleet's.
    max_samples, trail
        As for :func:`viewer_html`, which gives the page back and raises what it raises.
    """

    _check(traj)
    return _fleet_page(traj, max_samples, trail, "path")


def write_fleet_html(traj, path: str | Path, *, max_samples: int = 1000, trail: int = 25) -> Path:
    """Write a fleet's viewer page (see :func:`fleet_viewer_html`) to ``path``.

    Parameters
    ----------
    traj : Trajectory of a fleet
        Checked to be a fleet's before anything is written.
    path, max_samples, trail
        As for :func:`write_html`, which gives the path back and raises what it raises.
    """
    path = Path(path)
    path.write_text(fleet_viewer_html(traj, max_samples=max_samples, trail=trail),
                    encoding="utf-8")
    return path
