"""Figures of a simulated trajectory (Matplotlib, no display needed).

Each function returns a :class:`matplotlib.figure.Figure`; :func:`save_figures` writes the
three standard ones (``trajectory.png``, ``rates.png``, ``potential.png``).
:func:`field_figure` draws the field on a plane (level sets of ``V``, streamlines of
``-grad V``) and :func:`animate` writes a GIF or MP4 of a flight.

Examples
--------
>>> import dipolarnav as dn
>>> from dipolarnav import plotting
>>> traj = dn.simulate(dn.scenarios.paper(), duration=10.0)
>>> fig = plotting.trajectory_figure(traj)
>>> len(fig.axes)
3
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ._animation import ANIMATION_FORMATS, TIMINGS, aircraft_glyph, animate, check_animation_path, frame_times
from ._field_figure import ANCHOR_LEVELS, FieldSlice, Plane, default_levels, field_figure, field_slice
from ._trajectory import Trajectory
from .kinematics import heading

__all__ = ["trajectory_figure", "rates_figure", "potential_figure", "save_figures", "VIEWS",
           "Plane", "FieldSlice", "field_slice", "field_figure", "default_levels", "ANCHOR_LEVELS",
           "animate", "frame_times", "aircraft_glyph", "check_animation_path", "ANIMATION_FORMATS",
           "TIMINGS"]

#: The three viewpoints (elevation, azimuth in degrees) of the paper's figures 3-5.
VIEWS = ((25.0, -60.0), (90.0, -90.0), (0.0, -90.0))
_VIEW_NAMES = ("perspective", "top (x-y)", "side (x-z)")


def _sphere(ax, center, radius, color, alpha):
    u = np.linspace(0, 2 * np.pi, 28)
    v = np.linspace(0, np.pi, 16)
    x = center[0] + radius * np.outer(np.cos(u), np.sin(v))
    y = center[1] + radius * np.outer(np.sin(u), np.sin(v))
    z = center[2] + radius * np.outer(np.ones_like(u), np.cos(v))
    kw = dict(color=color, alpha=alpha, linewidth=0, shade=True)
    try:  # Matplotlib >= 3.10 clips surfaces to the axes box.
        ax.plot_surface(x, y, z, axlim_clip=True, **kw)
    except (TypeError, AttributeError):
        ax.plot_surface(x, y, z, **kw)


def _bounds(traj: Trajectory, everything: bool = False) -> tuple[np.ndarray, float]:
    """A cube around the path, start and goal, grown to hold the obstacles near them (or all)."""
    sc = traj.scenario
    core = np.concatenate([traj.positions, sc.start.position[None], sc.goal.position[None]])
    core = core[np.all(np.isfinite(core), axis=1)]
    lo, hi = core.min(axis=0), core.max(axis=0)
    span = max(float((hi - lo).max()), 1.0)
    near_lo, near_hi = lo - 0.5 * span, hi + 0.5 * span
    for o in sc.world.obstacles:
        if everything or (np.all(o.center + o.radius >= near_lo)
                          and np.all(o.center - o.radius <= near_hi)):
            lo = np.minimum(lo, o.center - o.radius)
            hi = np.maximum(hi, o.center + o.radius)
    return (lo + hi) / 2, float((hi - lo).max()) / 2 * 1.08


def trajectory_figure(traj: Trajectory, *, views=VIEWS, show_workspace: bool = False) -> Figure:
    """The 3D path from three viewpoints, obstacles as spheres, start and goal marked.

    The first panel shows the whole world (every obstacle, numbered); the others are zoomed
    on the path and the obstacles near it. Arrows give the start, goal and final headings.
    The frame is NED (z down); the z and y axes are drawn inverted so that "up" is up and the
    picture is not mirrored (seen from above, east lies clockwise of north).

    Parameters
    ----------
    traj : Trajectory
    views : sequence of (elevation, azimuth)
        Viewpoints in degrees, one panel each.
    show_workspace : bool
        Also draw the workspace boundary sphere (it dwarfs the path in the paper's world).

    Returns
    -------
    Figure
    """
    sc = traj.scenario
    p = traj.positions
    fig = Figure(figsize=(5.2 * len(views), 5.4), layout="constrained")
    start, goal = sc.start, sc.goal
    zoomed = _bounds(traj)
    for i, (elev, azim) in enumerate(views):
        mid, half = _bounds(traj, everything=True) if i == 0 else zoomed
        arrow = max(zoomed[1] * 0.12, 1e-9)
        ax = fig.add_subplot(1, len(views), i + 1, projection="3d")
        for j, o in enumerate(sc.world.obstacles):
            _sphere(ax, o.center, o.radius, f"C{(j % 7) + 3}", 0.35)
            if i == 0:
                ax.text(*(o.center + [0.0, 0.0, -1.15 * o.radius]), str(j), fontsize=8,
                        ha="center")
        if show_workspace:
            _sphere(ax, np.zeros(3), sc.world.radius, "0.6", 0.05)
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color="C0", lw=1.6, label="path")
        ax.scatter(*start.position, color="C2", s=40, label="start", depthshade=False)
        ax.scatter(*goal.position, color="C3", s=60, marker="*", label="goal", depthshade=False)
        for pose, color in ((start, "C2"), (goal, "C3")):
            h = heading(pose.attitude) * arrow
            ax.quiver(*pose.position, *h, color=color, lw=1.5, arrow_length_ratio=0.3)
        hf = heading(traj.attitudes[-1]) * arrow
        if np.all(np.isfinite(hf)):
            ax.quiver(*p[-1], *hf, color="k", lw=1.2, arrow_length_ratio=0.3)
            ax.plot([], [], color="k", lw=1.2, label="final heading")
        # NED is right-handed with z down: draw z inverted so that up is up, and y (east)
        # inverted too. Two flipped axes are a rotation; one alone would mirror the picture
        # (east on the wrong side of north seen from above, turns drawn the wrong way).
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] + half, mid[1] - half)
        ax.set_zlim(mid[2] + half, mid[2] - half)
        ax.set_box_aspect((1, 1, 1))
        ax.set_xlabel("x (north)")
        ax.set_ylabel("y (east)")
        ax.set_zlabel("z (down)")
        ax.view_init(elev=elev, azim=azim)
        if elev in (0.0, 90.0):
            ax.set_proj_type("ortho")
            hidden = ax.zaxis if elev == 90.0 else ax.yaxis
            hidden.set_ticklabels([])
            hidden.label.set_visible(False)
        name = _VIEW_NAMES[i] if views is VIEWS else f"elev {elev:g}, azim {azim:g}"
        ax.set_title(f"{name}, {'whole world' if i == 0 else 'zoomed on the path'}", fontsize=10)
        if i == 0:
            ax.legend(loc="upper left", fontsize=8)
    fig.suptitle(f"{_label(sc)}: {traj.message}", fontsize=10)
    return fig


def rates_figure(traj: Trajectory) -> Figure:
    """Body yaw rate ``r`` against the Euler rates ``w1, w2, w3`` over time (paper, fig. 6)."""
    fig = Figure(figsize=(9, 7), layout="constrained")
    axes = fig.subplots(2, 1, sharex=True)
    c = traj.commands
    m = traj.metrics
    for ax in axes:
        for j, name in enumerate(("w1 (bank rate)", "w2 (elevation rate)", "w3 (azimuth rate)")):
            ax.plot(traj.t, c[:, j + 1], lw=0.9, label=f"{name}, RMS {m[f'rms_w{j + 1}']:.3g}")
        ax.plot(traj.t, traj.yaw_rate, color="k", lw=1.4,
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
    fig = Figure(figsize=(9, 6), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    V = np.where(traj.potential > 0, traj.potential, np.nan)
    ax1.semilogy(traj.t, V, color="C0")
    ax1.set_ylabel("V")
    inc = traj.metrics["max_potential_increase"]
    ax1.set_title(f"{_label(traj.scenario)}: potential (largest step-to-step increase {inc:.3g})")
    ax1.grid(alpha=0.3, which="both")
    ax2.plot(traj.t, traj.clearance, color="C1")
    ax2.axhline(0.0, color="C3", lw=0.8)
    ax2.set_ylabel("clearance")
    ax2.set_xlabel("t [s]")
    m = traj.metrics
    ax2.set_title(f"clearance to the nearest obstacle or boundary "
                  f"(min {m['min_clearance']:.3g}, to {m['min_clearance_to']})", fontsize=10)
    ax2.grid(alpha=0.3)
    return fig


def save_figures(traj: Trajectory, out_dir: str | Path, *, dpi: int = 110) -> dict[str, Path]:
    """Write ``trajectory.png``, ``rates.png`` and ``potential.png`` into ``out_dir``.

    Returns
    -------
    dict
        Figure name to path.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, fig in traj.plot().items():
        path = out / f"{name}.png"
        fig.savefig(path, dpi=dpi)
        paths[name] = path
    return paths


def _label(scenario) -> str:
    """The scenario's name, and the field when it is not the paper's dipolar one."""
    if scenario.field_kind == "dipolar":
        return scenario.name
    return f"{scenario.name} ({scenario.field_kind} field)"
