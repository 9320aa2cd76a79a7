"""An animation of a fleet run: every vehicle moving in 3D with its trail and its heading.

:func:`animate_fleet` writes a GIF (Pillow) or an MP4 (ffmpeg on ``PATH``), as
:func:`dipolarnav.plotting.animate` does for one vehicle (the same path checks, frame count
and timing). Each frame shows the obstacles near the fleet, every goal (a star in its
vehicle's colour), each vehicle's whole path faintly, and each vehicle as a dot with a short
heading tick and a trail of where it was over the last ``trail`` seconds; a vehicle that has
left the world is a cross where it left. The title gives the time, the vehicles still in the
world and the closest pair's gap.

Examples
--------
>>> from dipolarnav import fleet
>>> from dipolarnav.fleet._animation import fleet_frame_times
>>> traj = fleet.simulate_fleet(fleet.antipodal(2, 20.0), duration=1.0, engine="reference")
>>> fleet_frame_times(traj, 3, timing="time").tolist()
[0.0, 0.5, 1.0]
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
from matplotlib import animation
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from .. import _style
from .._animation import ANIMATION_FORMATS, TIMINGS, check_animation_path, times_along
from .._errors import DipolarNavError
from .._progress import ProgressBar
from .._scene import sphere as _sphere
from ..kinematics import heading
from ._figures import _check, _fleet_box, _line_width, _marker_area, vehicle_paths

__all__ = ["animate_fleet", "fleet_frame_times"]


def fleet_frame_times(traj, n_frames: int, *, timing: str = "path") -> np.ndarray:
    """The simulated times shown by ``n_frames`` frames, first and last sample included.

    Parameters
    ----------
    traj : FleetTrajectory
    n_frames : int
        At least 2.
    timing : {"path", "time"}
        ``"path"``: frames evenly spaced in the distance flown by the whole fleet (the sum
        over the vehicles in the world; evenly in time when nothing moves); ``"time"``:
        evenly spaced in time.

    Returns
    -------
    ndarray, shape (n_frames,)
        Non-decreasing times from ``traj.t[0]`` to ``traj.t[-1]``.

    Raises
    ------
    DipolarNavError
        For an unknown ``timing`` or fewer than 2 frames.
    """
    if timing not in TIMINGS:
        raise DipolarNavError(f"timing must be one of {', '.join(TIMINGS)}, got {timing!r}")
    if n_frames < 2:
        raise DipolarNavError(f"an animation needs at least 2 frames, got {n_frames}")
    t = np.asarray(traj.t, dtype=float)
    if timing == "time":
        return times_along(t, np.zeros_like(t), n_frames)
    p = np.asarray(traj.positions, dtype=float)
    steps = np.linalg.norm(np.diff(p, axis=0), axis=2)
    flown = np.where(np.isfinite(steps), steps, 0.0).sum(axis=1)
    return times_along(t, np.concatenate([[0.0], np.cumsum(flown)]), n_frames)


def _fleet_at(traj, time: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Every vehicle's state at ``time`` (linear between samples), in the world, sample index."""
    t = np.asarray(traj.t, dtype=float)
    k = int(np.clip(np.searchsorted(t, time, side="right"), 1, max(len(t) - 1, 1)))
    if len(t) == 1:
        return np.asarray(traj.states[0], dtype=float), np.asarray(traj.active[0]), 0
    span = t[k] - t[k - 1]
    frac = float(np.clip((time - t[k - 1]) / span, 0.0, 1.0)) if span > 0 else 1.0
    states = (1.0 - frac) * traj.states[k - 1] + frac * traj.states[k]
    before = k - 1 if frac < 1.0 else k
    return states, np.asarray(traj.active[before], dtype=bool), before


def _animation_figure(traj, *, size: tuple[int, int] = (640, 480), dpi: int = 80,
                      elevation: float = 25.0, azimuth: float = -60.0, trail: float | None = None):
    """The figure of the animation and the function that poses it at a time."""
    sc = traj.scenario
    n = len(sc.vehicles)
    colors = np.array([_style.vehicle_colors(n)]).reshape(-1)
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.04, 0.08, 0.92, 0.82), projection="3d")
    paths = vehicle_paths(traj)
    mid, half = _fleet_box(traj, paths)
    for j, o in enumerate(sc.world.obstacles):
        if np.all(np.abs(o.center - mid) - o.radius <= half):
            _sphere(ax, o.center, o.radius, _style.obstacle_color(j), 0.45)
    ax.add_collection3d(Line3DCollection([q for q in paths if len(q) > 1],
                                         colors=[c for q, c in zip(paths, colors, strict=True)
                                                 if len(q) > 1],
                                         linewidths=0.7 * _line_width(n), alpha=0.35),
                        autolim=False)
    goals = np.array([v.goal.position for v in sc.vehicles])
    ax.scatter(*goals.T, c=list(colors), s=_marker_area(n, 50), marker="*", depthshade=False,
               edgecolors="k", linewidths=0.3)
    trails = Line3DCollection([], linewidths=_line_width(n) + 0.4)
    ticks = Line3DCollection([], linewidths=_line_width(n) + 0.6)
    ax.add_collection3d(trails, autolim=False)
    ax.add_collection3d(ticks, autolim=False)
    flying = ax.scatter([], [], [], s=_marker_area(n, 30), depthshade=False, edgecolors="k",
                        linewidths=0.4)
    gone = ax.scatter([], [], [], s=_marker_area(n, 40), marker="x", depthshade=False,
                      linewidths=1.5)
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] + half, mid[1] - half)  # NED: y and z inverted (a rotation)
    ax.set_zlim(mid[2] + half, mid[2] - half)
    ax.set_box_aspect((1, 1, 1), zoom=1.0)
    ax.view_init(elev=elevation, azim=azimuth)
    ax.set_xlabel("x (north)", fontsize=7, labelpad=-6)
    ax.set_ylabel("y (east)", fontsize=7, labelpad=-6)
    ax.set_zlabel("z (down)", fontsize=7, labelpad=-6)
    ax.tick_params(labelsize=6, pad=-2)
    title = fig.text(0.5, 0.96, "", ha="center", va="center", fontsize=9)
    t = np.asarray(traj.t, dtype=float)
    p = np.asarray(traj.positions, dtype=float)
    window = 0.1 * float(t[-1] - t[0]) if trail is None else float(trail)
    tick = 0.06 * half
    none = np.zeros((0, 3))

    def draw(time: float) -> None:
        states, active, k = _fleet_at(traj, time)
        here = states[:, :3]
        lo = int(np.searchsorted(t, time - window, side="left"))
        segments = [np.vstack([p[lo:k + 1, i], here[i]]) for i in range(n)]
        trails.set_segments(segments)
        trails.set_color(list(colors))
        heads = heading(states[:, 3:]) * tick
        ticks.set_segments([np.array([here[i], here[i] + heads[i]]) for i in np.flatnonzero(active)])
        ticks.set_color(list(colors[active]))
        on, off = here[active], here[~active]
        flying._offsets3d = tuple((on if len(on) else none).T)
        flying.set_facecolors(list(colors[active]) if active.any() else [])
        gone._offsets3d = tuple((off if len(off) else none).T)
        gone.set_color(list(colors[~active]) if (~active).any() else [])
        gap = float(traj.separation[k])
        closest = f"closest gap {gap:.3g}" if math.isfinite(gap) else "no pair within d_s"
        title.set_text(f"{sc.name}   t = {time:7.2f} s of {t[-1]:.2f} s   in the world "
                       f"{int(active.sum())}/{n}   {closest}")

    return fig, draw


def animate_fleet(traj, path: str | Path, *, fps: float = 20.0, length: float = 10.0,
                  timing: str = "path", size: tuple[int, int] = (640, 480), dpi: int = 80,
                  elevation: float = 25.0, azimuth: float = -60.0, trail: float | None = None,
                  progress: bool | None = None) -> Path:
    """Render the fleet's flight in 3D and write it as a GIF or an MP4.

    The video has ``round(fps * length)`` frames (at least 2), from the first sample to the
    last; see :func:`fleet_frame_times` for how they are spaced.

    Parameters
    ----------
    traj : FleetTrajectory
    path : str or Path
        Ends in ``.gif`` (Pillow) or ``.mp4`` (ffmpeg on ``PATH``). Parent folders are made.
    fps : float
        Frames per second of the video.
    length : float
        Length of the video in seconds.
    timing : {"path", "time"}
        Frames evenly spaced in the distance the fleet flies (default) or in time.
    size : (int, int)
        Frame size in pixels.
    dpi : int
        Dots per inch (sets the size of the text relative to the frame).
    elevation, azimuth : float
        Viewpoint in degrees (default 25, -60: the figures' perspective).
    trail : float, optional
        Seconds of simulated time each vehicle's trail covers (default: a tenth of the run).
    progress : bool, optional
        A progress bar on stderr while the frames are rendered (default: when stderr is a
        terminal).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    DipolarNavError
        If ``traj`` is not a fleet trajectory; for an unknown extension, a missing ffmpeg, a
        non-positive ``fps`` or ``length``, a negative ``trail``, or a file that cannot be
        written.
    """
    _check(traj)
    path = check_animation_path(path)
    for name, value in (("fps", fps), ("length", length)):
        if isinstance(value, bool) or not (isinstance(value, int | float) and math.isfinite(value)
                                           and value > 0):
            raise DipolarNavError(f"{name} must be a positive number, got {value!r}")
    if trail is not None and (isinstance(trail, bool) or not isinstance(trail, int | float)
                              or not math.isfinite(trail) or trail < 0):
        raise DipolarNavError(f"trail must be a non-negative number of seconds, got {trail!r}")
    n_frames = max(2, int(round(fps * length)))
    times = fleet_frame_times(traj, n_frames, timing=timing)
    fig, draw = _animation_figure(traj, size=size, dpi=dpi, elevation=elevation,
                                  azimuth=azimuth, trail=trail)
    writer = animation.writers[ANIMATION_FORMATS[path.suffix.lower()]](fps=fps)
    show = sys.stderr.isatty() if progress is None else bool(progress)
    bar = ProgressBar(n_frames, f"rendering {path.name}", unit="frames") if show else None
    done = 0
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with writer.saving(fig, str(path), dpi):
            for time in times:
                draw(float(time))
                writer.grab_frame()
                done += 1
                if bar is not None:
                    bar.update(done)
    except OSError as err:
        raise DipolarNavError(f"{path}: cannot write the animation ({err.strerror or err})") from None
    finally:
        if bar is not None:
            bar.close(done)
    return path
