"""An interactive 3D viewer of a run: one self-contained HTML file (Plotly, embedded).

The page shows the 3D path, the obstacles and the (translucent) workspace boundary, the start
and goal poses with heading arrows, small aircraft glyphs giving the attitude at intervals
along the path, and a vehicle glyph that a time slider (or the play button) moves along the
path; next to it, V, the clearance, u and the rates (w1, w2, w3 and the body yaw rate r) over
time, with a cursor that the same slider moves. Plotly's JavaScript is embedded: the file
opens offline and fetches nothing.

The frame is NED (x north, y east, z down). The 3D scene puts east on its first axis, north on
its second and ``z`` on its third, drawn reversed: "up" on screen is ``-z``, the view is a true
(right-handed) picture of the NED world, not a mirror image, and every axis shows its NED
values, so banks and turns look the way they are.

A run records ~17 500 samples; the page keeps at most ``max_samples`` of them, chosen so that
every plotted quantity changes by about the same small share of its total variation between
two kept samples (dense in the fast initial turn, sparse in the slow final approach), plus
the first, the last and each quantity's extremes. The slider steps through the kept samples.

Examples
--------
>>> import tempfile
>>> import dipolarnav as dn
>>> from dipolarnav import viewer
>>> traj = dn.simulate(dn.scenarios.paper(), duration=2.0)
>>> path = viewer.write_html(traj, Path(tempfile.mkdtemp()) / "viewer.html")
>>> "plotly.js" in path.read_text()[:5000]
True
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
from plotly.offline import get_plotlyjs
from plotly.subplots import make_subplots

from . import _style
from ._controller import wrap
from ._errors import DipolarNavError
from ._scenario import Scenario
from ._trajectory import Trajectory
from .kinematics import J1, heading

__all__ = ["GLYPH_FACES", "GLYPH_VERTICES", "aircraft_glyph", "keep_indices", "plots_figure",
           "scene_figure", "viewer_html", "write_html"]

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
# Room above the plots for the toolbar (Plotly's modebar) and, in the plots pane, the legend.
TOP_MARGIN = 34
PLOTS_TOP_MARGIN = 82

SCENE_DIV = "dipolarnav-scene"
PLOTS_DIV = "dipolarnav-plots"
SLIDER_ID = "dipolarnav-time"

_RATE_SERIES = (("w1", "w1 (bank rate)"), ("w2", "w2 (elevation rate)"),
                ("w3", "w3 (azimuth rate)"), ("r", "r (body yaw rate)"))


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


def _sphere_surface(center, radius: float, n_u: int = 36, n_v: int = 18):
    u = np.linspace(0.0, 2.0 * np.pi, n_u)
    v = np.linspace(0.0, np.pi, n_v)
    x = center[0] + radius * np.outer(np.cos(u), np.sin(v))
    y = center[1] + radius * np.outer(np.sin(u), np.sin(v))
    z = center[2] + radius * np.outer(np.ones_like(u), np.cos(v))
    return x, y, z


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


def _series(traj: Trajectory) -> dict[str, np.ndarray]:
    c = traj.commands
    return {"x": traj.states[:, 0], "y": traj.states[:, 1], "z": traj.states[:, 2],
            "bank": traj.states[:, 3], "elevation": traj.states[:, 4],
            "azimuth": traj.states[:, 5], "V": traj.potential, "clearance": traj.clearance,
            "u": c[:, 0], "w1": c[:, 1], "w2": c[:, 2], "w3": c[:, 3], "r": traj.yaw_rate}


def _finite_positions(traj: Trajectory) -> np.ndarray:
    p = traj.positions
    return p[np.all(np.isfinite(p), axis=1)]


def _boxes(traj: Trajectory, scenario: Scenario) -> dict[str, tuple[np.ndarray, float]]:
    """Cubes (centre, half side) for the two views: the whole workspace, and the path."""
    core = np.concatenate([_finite_positions(traj), scenario.start.position[None],
                           scenario.goal.position[None]])
    lo, hi = core.min(axis=0), core.max(axis=0)
    span = max(float((hi - lo).max()), 1e-6 * scenario.world.radius, 1e-9)
    near_lo, near_hi = lo - 0.25 * span, hi + 0.25 * span
    for o in scenario.world.obstacles:
        if np.all(o.center + o.radius >= near_lo) and np.all(o.center - o.radius <= near_hi):
            lo = np.minimum(lo, o.center - o.radius)
            hi = np.maximum(hi, o.center + o.radius)
    path_box = ((lo + hi) / 2, float((hi - lo).max()) / 2 * 1.1)
    return {"workspace": (np.zeros(3), scenario.world.radius * 1.02), "path": path_box}


def _glyph_size(traj: Trajectory, scenario: Scenario) -> float:
    p = np.concatenate([_finite_positions(traj), scenario.start.position[None],
                        scenario.goal.position[None]])
    span = float((p.max(axis=0) - p.min(axis=0)).max())
    return max(0.045 * span, 2.0 * scenario.vehicle_radius, 1e-3 * scenario.world.radius)


def _on_screen(points, *, as_lists: bool = False) -> dict:
    """NED points as the scene's coordinates: east, north, down (the last axis drawn reversed).

    ``as_lists`` gives plain lists (not typed arrays) for the traces the page's script moves.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    xyz = {"x": p[:, 1], "y": p[:, 0], "z": p[:, 2]}
    return {k: v.tolist() for k, v in xyz.items()} if as_lists else xyz


_NED_HOVER = "x %{y:.4g}, y %{x:.4g}, z %{z:.4g}"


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


# -- the figures ------------------------------------------------------------------------------
def _resolve(traj: Trajectory, scenario: Scenario | None) -> Scenario:
    scenario = scenario if scenario is not None else traj.scenario
    if scenario is None:
        raise DipolarNavError("scenario: the trajectory carries none; pass scenario=")
    return scenario


def scene_figure(traj: Trajectory, scenario: Scenario | None = None, *, max_samples: int = 2000,
                 n_glyphs: int = 16, view: str = "path") -> go.Figure:
    """The 3D scene: path, obstacles, boundary, start and goal, attitude glyphs, the vehicle.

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
    scenario = _resolve(traj, scenario)
    if view not in ("path", "workspace"):
        raise DipolarNavError(f"view: must be 'path' or 'workspace', got {view!r}")
    s = _series(traj)
    keep = keep_indices(traj.t, list(s.values()), max_samples)
    p = traj.positions
    size = _glyph_size(traj, scenario)
    fig = go.Figure()

    for i, o in enumerate(scenario.world.obstacles):
        x, y, z = _sphere_surface(o.center, o.radius)
        color = _style.obstacle_color(i)
        fig.add_trace(go.Surface(
            x=y, y=x, z=z, colorscale=[[0, color], [1, color]], showscale=False, opacity=0.85,
            name=f"obstacle {i}", showlegend=True,
            hovertemplate=(f"obstacle {i}: centre {np.round(o.center, 4).tolist()}, "
                           f"radius {o.radius:g}<extra></extra>"),
            lighting=dict(ambient=0.6, diffuse=0.6, specular=0.05)))
    x, y, z = _sphere_surface(np.zeros(3), scenario.world.radius, 48, 24)
    fig.add_trace(go.Surface(x=y, y=x, z=z, colorscale=[[0, _style.WORKSPACE], [1, _style.WORKSPACE]],
                             showscale=False, opacity=0.12, name="workspace boundary",
                             showlegend=True, hoverinfo="skip"))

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

    boxes = _boxes(traj, scenario)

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
                          yanchor="top", showactive=True, active=0 if view == "path" else 1,
                          buttons=[dict(label="zoom on path", method="relayout",
                                        args=[ranges(boxes["path"])]),
                                   dict(label="whole workspace", method="relayout",
                                        args=[ranges(boxes["workspace"])])])],
    )
    return fig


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
            fig.add_trace(go.Scatter(x=[float(traj.t[0])], y=[_finite_or_none(s[key][0])],
                                     mode="markers", marker=dict(size=7, color=colors[key]),
                                     name="now", showlegend=False, hoverinfo="skip"),
                          row=row, col=1)
    fig.update_xaxes(title_text="t [s]", row=len(rows), col=1)
    t0 = float(traj.t[0])
    cursor = dict(type="line", xref="x", yref="paper", x0=t0, x1=t0, y0=0, y1=1,
                  line=dict(color="#444444", width=1.5, dash="dash"))
    fig.update_layout(shapes=[cursor, *fig.layout.shapes], uirevision="dipolarnav",
                      margin=dict(l=60, r=10, t=PLOTS_TOP_MARGIN, b=40), hovermode="x unified",
                      # Above the first row, below the toolbar: over no axis title.
                      legend=dict(orientation="h", x=0.0, xanchor="left", y=1.0,
                                  yanchor="bottom", font=dict(size=11)))
    return fig


# -- the page ---------------------------------------------------------------------------------
def _finite_or_none(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


def _rounded(values: np.ndarray, decimals: int) -> list:
    a = np.round(np.asarray(values, dtype=float), decimals)
    return [float(v) if math.isfinite(v) else None for v in a.ravel()]


def _frames(traj: Trajectory, scenario: Scenario, keep: np.ndarray) -> dict:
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
                      line-height: 16px; height: 32px; overflow: hidden; flex: none;
                      padding: 0 12px 4px 12px; color: #222; }
#dipolarnav-panes { flex: 1; display: flex; min-height: 360px; overflow: hidden; }
#dipolarnav-scene { flex: 3; min-width: 0; }
#dipolarnav-plots { flex: 2; min-width: 0; }
"""

# The page's script: the slider picks a kept sample; the vehicle glyph (restyle of its trace),
# the 2D cursor and markers (relayout/restyle) and the readout follow, at most once a frame.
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
  function show(i) {
    const g = glyph(i);
    const promises = [
      Plotly.restyle(scene, { x: [g[0], [F.y[i]]], y: [g[1], [F.x[i]]], z: [g[2], [F.z[i]]] },
                     [D.vehicleTrace, D.vehicleTrace + 1]),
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
      show(shown).then(() => { viewer.shown = shown; });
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
    timer = setInterval(() => { if (wanted >= F.n - 1) stop(); else want(wanted + step); }, 33);
  });
  const config = { responsive: true, displaylogo: false, displayModeBar: true };
  Promise.all([Plotly.newPlot(scene, D.scene.data, D.scene.layout, config),
               Plotly.newPlot(plots, D.plots.data, D.plots.layout, config)])
    .then(() => {
      readout.textContent = text(0);
      // Fit the plots to their panes as laid out now (fonts and the readout are in place).
      return Promise.all([Plotly.Plots.resize(scene), Plotly.Plots.resize(plots)]);
    })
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


def viewer_html(traj: Trajectory, scenario: Scenario | None = None, *, max_samples: int = 2000,
                n_glyphs: int = 16, view: str = "path") -> str:
    """The viewer page as one self-contained HTML document (Plotly's JavaScript embedded).

    Parameters
    ----------
    traj : Trajectory
        A simulated run, or one read back with :func:`dipolarnav.load_run`.
    scenario : Scenario, optional
        Default: ``traj.scenario``.
    max_samples : int
        Most samples kept for the path, the plots and the slider (see :func:`keep_indices`).
    n_glyphs : int
        Attitude glyphs along the path.
    view : {"path", "workspace"}
        Initial 3D view (see :func:`scene_figure`).

    Returns
    -------
    str

    Raises
    ------
    ValueError
        If there is no scenario, or an option is invalid.
    """
    scenario = _resolve(traj, scenario)
    scene = scene_figure(traj, scenario, max_samples=max_samples, n_glyphs=n_glyphs, view=view)
    plots = plots_figure(traj, max_samples=max_samples)
    keep = keep_indices(traj.t, list(_series(traj).values()), max_samples)
    names = [tr.name for tr in scene.data]
    n_markers = sum(1 for tr in plots.data if tr.name == "now")
    data = {
        "sceneDiv": SCENE_DIV, "plotsDiv": PLOTS_DIV, "sliderId": SLIDER_ID,
        "vehicleTrace": names.index("vehicle"),
        "markerTraces": list(range(len(plots.data) - n_markers, len(plots.data))),
        "frames": _frames(traj, scenario, keep),
        "scene": json.loads(pio.to_json(scene, validate=False)),
        "plots": json.loads(pio.to_json(plots, validate=False)),
    }
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    m = traj.metrics
    title = f"{scenario.name}: {traj.status.value}"
    facts = (f"{traj.message}. Minimum clearance {_metric_text(m, 'min_clearance', '.4g')} "
             f"(to {m.get('min_clearance_to', 'n/a')}), path length "
             f"{_metric_text(m, 'path_length', '.4g')}, Lyapunov check "
             f"{m.get('lyapunov_check', 'n/a')}. {len(keep)} of {len(traj.t)} recorded samples "
             f"shown (denser where the state changes fast); glyphs: port wing red, starboard "
             f"green, fin up. Frame NED (z down), drawn with up on screen along -z.")
    return "\n".join([
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>dipolarnav viewer: {html.escape(scenario.name)}</title>",
        f"<style>{_STYLE}</style>",
        f"<script>{get_plotlyjs()}</script>",
        "</head>",
        "<body>",
        f"<header><h1>{html.escape(title)}</h1><p>{html.escape(facts)}</p></header>",
        '<div id="dipolarnav-controls"><button id="dipolarnav-play" type="button">'
        "&#9654; play</button>"
        f'<input id="{SLIDER_ID}" type="range" min="0" max="{len(keep) - 1}" step="1" value="0" '
        'aria-label="time (recorded sample)"></div>',
        '<div id="dipolarnav-readout"></div>',
        f'<div id="dipolarnav-panes"><div id="{SCENE_DIV}"></div><div id="{PLOTS_DIV}"></div>'
        "</div>",
        f"<script>const DIPOLARNAV_DATA = {payload};</script>",
        f"<script>{_SCRIPT}</script>",
        "</body>",
        "</html>",
        "",
    ])


def write_html(traj: Trajectory, path: str | Path, scenario: Scenario | None = None, *,
               max_samples: int = 2000, n_glyphs: int = 16, view: str = "path") -> Path:
    """Write the viewer page (see :func:`viewer_html`) to ``path``.

    Parameters
    ----------
    traj : Trajectory
    path : str or Path
        The HTML file to write (its folder must exist).
    scenario : Scenario, optional
        Default: ``traj.scenario``.
    max_samples, n_glyphs, view
        As for :func:`viewer_html`.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    OSError
        If the file cannot be written.
    ValueError
        As for :func:`viewer_html`.
    """
    path = Path(path)
    text = viewer_html(traj, scenario, max_samples=max_samples, n_glyphs=n_glyphs, view=view)
    path.write_text(text, encoding="utf-8")
    return path
