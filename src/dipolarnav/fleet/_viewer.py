"""An interactive 3D viewer of a fleet run: one self-contained HTML file (Plotly, embedded).

The page shows the world (obstacles, the translucent workspace boundary), every vehicle's
whole path (faint, one colour per vehicle, as in :func:`dipolarnav.fleet._figures.paths_figure`),
the starts, the goals with their headings and the collisions; a time slider (or the play
button) moves every vehicle at once (a marker each, with a trail of its last positions; a
vehicle that has left the world stays where it left as a cross). Beside it, the closest
pair's gap over time with the contact and sensing lines and the number of vehicles in the
world and arrived, with a cursor that the same slider moves; above, a readout of the time and
the closest pair. Plotly's JavaScript is embedded: the file opens offline and fetches nothing.

Big runs are thinned: the page keeps at most ``max_samples`` samples, and fewer for many
vehicles (at most :data:`POSITION_BUDGET` vehicle positions in all), chosen by
:func:`dipolarnav.viewer.keep_indices` so that the fleet moves by about the same distance
between two kept samples and the closest approach is kept. The positions travel as base64
float32, so the page of a few hundred vehicles stays a few megabytes beside Plotly's.

Examples
--------
>>> import tempfile
>>> from pathlib import Path
>>> from dipolarnav import fleet
>>> from dipolarnav.fleet import write_fleet_html
>>> traj = fleet.simulate_fleet(fleet.antipodal(3, 20.0), duration=0.5, engine="reference")
>>> page = write_fleet_html(traj, Path(tempfile.mkdtemp()) / "fleet.html")
>>> "plotly.js" in page.read_text()[:5000]
True
"""

from __future__ import annotations

import base64
import html
import json
import math
from pathlib import Path

import numpy as np
import plotly.graph_objects as go
import plotly.io as pio
from plotly.offline import get_plotlyjs
from plotly.subplots import make_subplots

from .. import _style
from .._errors import DipolarNavError
from ..kinematics import heading
from ..viewer import LENGTH_UNIT, PLOTS_DIV, SCENE_DIV, SLIDER_ID, TOP_MARGIN, _sphere_surface, keep_indices
from ._figures import _check, _last_sample, collision_points, fleet_summary, reached_by

__all__ = ["POSITION_BUDGET", "fleet_keep_indices", "fleet_scene_figure", "fleet_viewer_html",
           "write_fleet_html"]

#: The page holds at most this many vehicle positions (kept samples times vehicles).
POSITION_BUDGET = 150_000
#: Whatever the budget, at least this many samples are kept (if the run has them).
MIN_SAMPLES = 60
_PLOTS_TOP_MARGIN = 60


def _b64(values: np.ndarray, dtype: str) -> str:
    return base64.b64encode(np.ascontiguousarray(values, dtype=dtype).tobytes()).decode("ascii")


def fleet_keep_indices(traj, max_samples: int = 1000) -> np.ndarray:
    """The samples the viewer keeps: at most ``max_samples``, and fewer for many vehicles.

    The number kept is ``min(max_samples, max(MIN_SAMPLES, POSITION_BUDGET // N))``. They are
    spaced (:func:`dipolarnav.viewer.keep_indices`) evenly in the distance flown by the whole
    fleet, the elapsed time, the closest pair's gap and the number of vehicles in the world;
    the first, the last and the closest approach are kept.

    Parameters
    ----------
    traj : FleetTrajectory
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


def _on_screen(points: np.ndarray) -> dict[str, np.ndarray]:
    """NED points (..., 3) as the scene's coordinates: east, north, down (drawn reversed)."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    return {"x": p[:, 1], "y": p[:, 0], "z": p[:, 2]}


def _joined(paths: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Paths as one polyline broken by NaN rows, and each point's vehicle number."""
    pieces, owners = [], []
    for i, q in enumerate(paths):
        pieces += [q, np.full((1, 3), np.nan)]
        owners += [np.full(len(q) + 1, i)]
    return np.concatenate(pieces), np.concatenate(owners)


#: The colour of a legend entry that stands for traces coloured vehicle by vehicle.
LEGEND_COLOR = "#555555"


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


def _colorscale(colors: list[str]) -> list:
    """A stepped colorscale: value ``i`` (with ``cmin=-0.5, cmax=N-0.5``) is ``colors[i]``."""
    n = len(colors)
    scale = []
    for i, c in enumerate(colors):
        scale += [[i / n, c], [(i + 1) / n, c]]
    return scale


def _nulls(a: np.ndarray) -> list:
    return [None if not math.isfinite(v) else round(float(v), 6) for v in a]


def _boxes(traj) -> dict[str, tuple[np.ndarray, float]]:
    sc = traj.scenario
    p = np.asarray(traj.positions, dtype=float).reshape(-1, 3)
    core = np.concatenate([p[np.all(np.isfinite(p), axis=1)],
                           [v.start.position for v in sc.vehicles],
                           [v.goal.position for v in sc.vehicles]])
    lo, hi = core.min(axis=0), core.max(axis=0)
    span = max(float((hi - lo).max()), 1e-6 * sc.world.radius, 1e-9)
    near_lo, near_hi = lo - 0.25 * span, hi + 0.25 * span
    for o in sc.world.obstacles:
        if np.all(o.center + o.radius >= near_lo) and np.all(o.center - o.radius <= near_hi):
            lo = np.minimum(lo, o.center - o.radius)
            hi = np.maximum(hi, o.center + o.radius)
    return {"fleet": ((lo + hi) / 2, float((hi - lo).max()) / 2 * 1.1),
            "workspace": (np.zeros(3), sc.world.radius * 1.02)}


def fleet_scene_figure(traj, keep: np.ndarray, *, trail: int = 25) -> go.Figure:
    """The 3D scene: the world, the paths, starts, goals, collisions, and the moving fleet.

    Parameters
    ----------
    traj : FleetTrajectory
    keep : ndarray of int
        The kept samples (:func:`fleet_keep_indices`); the paths are drawn through them.
    trail : int
        Kept samples in each vehicle's trail.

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
    for i, o in enumerate(sc.world.obstacles):
        x, y, z = _sphere_surface(o.center, o.radius)
        c = _style.obstacle_color(i)
        fig.add_trace(go.Surface(
            x=y, y=x, z=z, colorscale=[[0, c], [1, c]], showscale=False, opacity=0.85,
            name=f"obstacle {i}", showlegend=True,
            hovertemplate=(f"obstacle {i}: centre {np.round(o.center, 4).tolist()}, "
                           f"radius {o.radius:g}<extra></extra>"),
            lighting=dict(ambient=0.6, diffuse=0.6, specular=0.05)))
    x, y, z = _sphere_surface(np.zeros(3), sc.world.radius, 48, 24)
    fig.add_trace(go.Surface(x=y, y=x, z=z, colorscale=[[0, _style.WORKSPACE], [1, _style.WORKSPACE]],
                             showscale=False, opacity=0.10, name="workspace boundary",
                             showlegend=True, hoverinfo="skip"))
    last = _last_sample(traj)
    p = np.asarray(traj.positions, dtype=float)
    paths = []
    for i in range(n):
        idx = np.unique(np.append(keep[keep <= last[i]], last[i]))
        q = p[idx, i]
        paths.append(q[np.all(np.isfinite(q), axis=1)])
    joined, owner = _joined(paths)
    width = 4 if n <= 10 else 2
    fig.add_trace(go.Scatter3d(**_on_screen(joined), mode="lines", name="paths", opacity=0.45,
                               line=dict(color=owner, width=width, **scale), hoverinfo="skip"))
    starts = np.array([v.start.position for v in sc.vehicles])
    goals = np.array([v.goal.position for v in sc.vehicles])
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
    box = _boxes(traj)
    length = 0.08 * box["fleet"][1]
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

    _legend_proxies(fig)

    def ranges(b) -> dict[str, list[float]]:  # scene axes: east, north, down (reversed)
        mid, half = b
        return {"scene.xaxis.range": [float(mid[1] - half), float(mid[1] + half)],
                "scene.yaxis.range": [float(mid[0] - half), float(mid[0] + half)],
                "scene.zaxis.range": [float(mid[2] + half), float(mid[2] - half)]}

    initial = ranges(box["fleet"])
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
            domain=dict(x=[0.0, 0.82], y=[0.0, 1.0]), aspectmode="cube",
            camera=dict(up=dict(x=0, y=0, z=1), eye=dict(x=-0.7, y=2.3, z=0.9))),
        uirevision="dipolarnav", margin=dict(l=0, r=0, t=TOP_MARGIN, b=0),
        legend=dict(orientation="v", x=1.0, xanchor="right", y=0.5, yanchor="middle",
                    font=dict(size=11), bgcolor="rgba(255,255,255,0.7)"),
        updatemenus=[dict(type="buttons", direction="left", x=0.0, xanchor="left", y=1.0,
                          yanchor="top", showactive=True, active=0,
                          buttons=[dict(label="zoom on the fleet", method="relayout",
                                        args=[ranges(box["fleet"])]),
                                   dict(label="whole workspace", method="relayout",
                                        args=[ranges(box["workspace"])])])])
    return fig


def _plots_figure(traj, keep: np.ndarray) -> go.Figure:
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
    reached = reached_by(traj, t)
    fig = make_subplots(rows=2, cols=1, shared_xaxes=True, vertical_spacing=0.06,
                        row_heights=[0.72, 0.28])
    text = [f"{i}-{j}" if i >= 0 else "none" for i, j in pair]
    fig.add_trace(go.Scatter(x=t, y=_nulls(gap), mode="lines", name="closest pair's gap",
                             line=dict(color=_style.PATH, width=1.5), text=text,
                             hovertemplate="gap %{y:.4g} (pair %{text})<extra>t %{x:.3f} s"
                                           "</extra>"), row=1, col=1)
    fig.add_trace(go.Scatter(x=t, y=_nulls(sensing), mode="lines", name="d_s - r_i - r_j",
                             line=dict(color="#555555", width=1, dash="dash"),
                             hoverinfo="skip"), row=1, col=1)
    fig.add_trace(go.Scatter(x=t, y=active.sum(axis=1).tolist(), mode="lines",
                             line=dict(color=_style.SERIES["clearance"], width=1.5, shape="hv"),
                             name="in the world"), row=2, col=1)
    fig.add_trace(go.Scatter(x=t, y=reached.tolist(), mode="lines", name="reached",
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
    fig.add_trace(go.Scatter(x=[float(t[0])], y=[_nulls(gap[:1])[0]], mode="markers",
                             marker=dict(size=8, color=_style.PATH), name="now",
                             showlegend=False, hoverinfo="skip"), row=1, col=1)
    fig.update_yaxes(title_text=f"closest gap<br>{LENGTH_UNIT}", title_font_size=12, row=1,
                     col=1)
    fig.update_yaxes(title_text="vehicles", title_font_size=12, row=2, col=1)
    fig.update_xaxes(title_text="t [s]", row=2, col=1)
    t0 = float(t[0])
    cursor = dict(type="line", xref="x", yref="paper", x0=t0, x1=t0, y0=0, y1=1,
                  line=dict(color="#444444", width=1.5, dash="dash"))
    fig.update_layout(shapes=[cursor, *fig.layout.shapes], uirevision="dipolarnav",
                      margin=dict(l=60, r=10, t=_PLOTS_TOP_MARGIN, b=40),
                      legend=dict(orientation="h", x=0.0, xanchor="left", y=1.0,
                                  yanchor="bottom", font=dict(size=11)))
    return fig


def _frames(traj, keep: np.ndarray, trail: int) -> dict:
    """What the page's script needs per slider position (positions as base64 float32)."""
    p = np.asarray(traj.positions, dtype=float)[keep]  # (K, N, 3), NED
    screen = p[..., [1, 0, 2]]  # east, north, down
    gap = np.asarray(traj.separation, dtype=float)[keep]
    pair = np.asarray(traj.separation_pair, dtype=int)[keep]
    t = np.asarray(traj.t, dtype=float)[keep]
    return {
        "n": len(keep), "vehicles": p.shape[1], "trail": int(trail),
        "t": [round(float(v), 6) for v in t],
        "positions": _b64(screen, "<f4"),
        "active": _b64(np.asarray(traj.active)[keep], "u1"),
        "gap": _nulls(gap), "pair": pair.tolist(),
        "reached": reached_by(traj, t).tolist(),
    }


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
                      line-height: 16px; height: 16px; overflow: hidden; flex: none;
                      padding: 0 12px 4px 12px; color: #222; }
#dipolarnav-panes { flex: 1; display: flex; min-height: 360px; overflow: hidden; }
#dipolarnav-scene { flex: 3; min-width: 0; }
#dipolarnav-plots { flex: 2; min-width: 0; }
"""

# The slider picks a kept sample; the vehicles and their trails (restyle), the cursor and
# the "now" marker of the plots (relayout/restyle) and the readout follow, once a frame.
_SCRIPT = """
(function () {
  const D = DIPOLARNAV_DATA;
  const scene = document.getElementById(D.sceneDiv);
  const plots = document.getElementById(D.plotsDiv);
  const slider = document.getElementById(D.sliderId);
  const play = document.getElementById("dipolarnav-play");
  const readout = document.getElementById("dipolarnav-readout");
  const F = D.frames, N = F.vehicles;
  function bytes(b64) {
    const s = atob(b64), u = new Uint8Array(s.length);
    for (let i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
    return u;
  }
  const P = new Float32Array(bytes(F.positions).buffer);  // (n, N, 3): east, north, down
  const A = bytes(F.active);  // (n, N): 1 in the world
  const fmt = (v, d) => (v === null ? "n/a" : Number(v).toPrecision(d));
  let wanted = 0, shown = -1, timer = null, pending = false;
  const viewer = { n: F.n, vehicles: N, index: 0, ready: false };
  window.dipolarnavViewer = viewer;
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
  function trails(k) {
    const x = [], y = [], z = [], c = [], k0 = Math.max(0, k - F.trail);
    for (let i = 0; i < N; i++) {
      for (let j = k0; j <= k; j++) {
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
      "closest pair " + pair[0] + "-" + pair[1] + ": gap " + fmt(F.gap[k], 4);
    return "t = " + F.t[k].toFixed(3) + " s   sample " + (k + 1) + "/" + F.n +
      "   in the world " + inWorld + "/" + N + "   reached " + F.reached[k] + "   " + closest;
  }
  function show(k) {
    const m = markers(k), tr = trails(k);
    const promises = [
      Plotly.restyle(scene, { x: [tr.x], y: [tr.y], z: [tr.z], "line.color": [tr.c] },
                     [D.trailTrace]),
      Plotly.restyle(scene, { x: [m.x], y: [m.y], z: [m.z], "marker.symbol": [m.symbol] },
                     [D.vehicleTrace]),
      Plotly.relayout(plots, { "shapes[0].x0": F.t[k], "shapes[0].x1": F.t[k] }),
      Plotly.restyle(plots, { x: [[F.t[k]]], y: [[F.gap[k]]] }, [D.nowTrace]),
    ];
    readout.textContent = text(k);
    viewer.index = k;
    return Promise.all(promises);
  }
  function tick() {
    pending = false;
    if (wanted !== shown) {
      shown = wanted;
      const k = shown;
      show(k).then(() => { viewer.shown = k; });
    }
  }
  function want(k) {
    wanted = Math.max(0, Math.min(F.n - 1, k | 0));
    if (String(slider.value) !== String(wanted)) slider.value = wanted;
    if (!pending) { pending = true; requestAnimationFrame(tick); }
  }
  viewer.setIndex = (k) => { want(k); return new Promise((r) => requestAnimationFrame(() =>
    requestAnimationFrame(r))); };
  slider.addEventListener("input", () => want(Number(slider.value)));
  const step = Math.max(1, Math.round(F.n / 600));
  function stop() { clearInterval(timer); timer = null; play.textContent = "\\u25b6 play"; }
  play.addEventListener("click", () => {
    if (timer !== null) { stop(); return; }
    if (wanted >= F.n - 1) want(0);
    play.textContent = "\\u275a\\u275a pause";
    timer = setInterval(() => { if (wanted >= F.n - 1) stop(); else want(wanted + step); }, 40);
  });
  // Every vehicle's path through the kept samples (it stays put once it has left).
  (function () {
    const x = [], y = [], z = [], c = [];
    for (let i = 0; i < N; i++) {
      for (let k = 0; k < F.n; k++) {
        x.push(at(k, i, 0)); y.push(at(k, i, 1)); z.push(at(k, i, 2)); c.push(i);
      }
      x.push(null); y.push(null); z.push(null); c.push(i);
    }
    const paths = D.scene.data[D.pathsTrace];
    paths.x = x; paths.y = y; paths.z = z; paths.line.color = c;
  })();
  const config = { responsive: true, displaylogo: false, displayModeBar: true };
  Promise.all([Plotly.newPlot(scene, D.scene.data, D.scene.layout, config),
               Plotly.newPlot(plots, D.plots.data, D.plots.layout, config)])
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


def fleet_viewer_html(traj, *, max_samples: int = 1000, trail: int = 25) -> str:
    """The fleet viewer page as one self-contained HTML document (Plotly embedded).

    Parameters
    ----------
    traj : FleetTrajectory
    max_samples : int
        Most samples kept for the slider (fewer for many vehicles: see
        :func:`fleet_keep_indices`).
    trail : int
        Kept samples in each vehicle's trail (non-negative).

    Returns
    -------
    str

    Raises
    ------
    DipolarNavError
        If ``traj`` is not a fleet trajectory, or an option is invalid.
    """
    _check(traj)
    if isinstance(trail, bool) or not isinstance(trail, int | np.integer) or trail < 0:
        raise DipolarNavError(f"trail: must be a non-negative integer, got {trail!r}")
    keep = fleet_keep_indices(traj, max_samples)
    scene = fleet_scene_figure(traj, keep, trail=trail)
    plots = _plots_figure(traj, keep)
    names = [tr.name for tr in scene.data]
    # The paths go through the kept samples, which the frames hold already: the page draws
    # them from there (half the file for a big fleet).
    scene.data[names.index("paths")].update(x=[], y=[], z=[], line_color=[])
    data = {
        "sceneDiv": SCENE_DIV, "plotsDiv": PLOTS_DIV, "sliderId": SLIDER_ID,
        "pathsTrace": names.index("paths"),
        "trailTrace": names.index("trails"), "vehicleTrace": names.index("vehicles"),
        "nowTrace": len(plots.data) - 1,
        "frames": _frames(traj, keep, trail),
        "scene": json.loads(pio.to_json(scene, validate=False)),
        "plots": json.loads(pio.to_json(plots, validate=False)),
    }
    payload = json.dumps(data, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    sc = traj.scenario
    n = len(sc.vehicles)
    title = f"{sc.name}: {n} vehicle{'s' if n != 1 else ''}, {fleet_summary(traj)}"
    message = str(traj.metrics.get("message", "")).rstrip(".")
    facts = (f"{message}. {len(keep)} of {len(traj.t)} recorded samples "
             f"shown (denser where the fleet moves fast). Sensing radius "
             f"{sc.sensing_radius:g}, coordination {getattr(sc, 'coordination', 'n/a')}. A "
             f"vehicle that has left the world stays as a cross where it left. Frame NED "
             f"(z down), drawn with up on screen along -z.")
    return "\n".join([
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>dipolarnav fleet viewer: {html.escape(sc.name)}</title>",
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


def write_fleet_html(traj, path: str | Path, *, max_samples: int = 1000, trail: int = 25) -> Path:
    """Write the fleet viewer page (see :func:`fleet_viewer_html`) to ``path``.

    Parameters
    ----------
    traj : FleetTrajectory
    path : str or Path
        The HTML file to write (its folder must exist).
    max_samples, trail
        As for :func:`fleet_viewer_html`.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    DipolarNavError
        As for :func:`fleet_viewer_html`.
    OSError
        If the file cannot be written.
    """
    path = Path(path)
    path.write_text(fleet_viewer_html(traj, max_samples=max_samples, trail=trail),
                    encoding="utf-8")
    return path
