"""An animation of a run: its vehicles moving in 3D, one vehicle's or a fleet's.

:func:`animate` writes a GIF (Pillow, which ships with Matplotlib) or an MP4 (ffmpeg, when it
is on ``PATH``) of a :class:`dipolarnav.Trajectory` (one vehicle's or a fleet's)
(:func:`animate_fleet` is the same function). One code draws N vehicles: it reads the run by its
attributes, and a single vehicle's run (``states`` of shape (T, 6)) is the fleet of one. Each
frame shows the obstacles near the paths, every goal, each vehicle's whole path faintly and the
path it has flown, and the title gives the simulated time. What stands for a vehicle depends on
how many there are:

- one vehicle: a small aircraft glyph posed by :func:`dipolarnav.kinematics.J1`: the fuselage
  along the heading (body x), the wings along body y (port wing red, starboard wing green, as
  an aircraft's navigation lights) and a fin on top (body -z), so that bank, elevation and
  azimuth all show; its start, the whole path flown so far, and in the title the distance to
  the goal;
- more: each vehicle a dot in its colour with a short heading tick and a trail of where it was
  over the last ``trail`` seconds, a cross where it left the world; the goals in the vehicles'
  colours; in the title the vehicles still in the world and the closest pair's gap (glyphs of
  that size would hide one another where vehicles meet, which is what a fleet's video is for).

Examples
--------
>>> from dipolarnav.plotting import frame_times
>>> import dipolarnav as dn
>>> traj = dn.simulate(dn.scenarios.paper(), duration=2.0)
>>> frame_times(traj, 5, timing="time").tolist()
[0.0, 0.5, 1.0, 1.5, 2.0]
>>> from dipolarnav import fleet
>>> swap = fleet.simulate_fleet(fleet.antipodal(2, 20.0), duration=1.0, engine="reference")
>>> frame_times(swap, 3, timing="time").tolist()
[0.0, 0.5, 1.0]
"""
from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib import animation
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from mpl_toolkits.mplot3d.art3d import Line3DCollection, Poly3DCollection

from .._errors import DipolarNavError
from .._progress import ProgressBar
from ..model.kinematics import J1, heading
from . import _style
from ._scene import _line_width, _marker_area, bounds, require_attributes, sphere

__all__ = ["ANIMATION_FORMATS", "TIMINGS", "check_animation_path", "frame_times", "animate",
           "aircraft_glyph", "times_along", "animate_fleet", "fleet_frame_times"]

#: A run, a :class:`dipolarnav.Trajectory` (or here also a fleet's), in annotations. The figures
#: read a run by its attributes and do not import its module: the result draws itself with them
#: (``Trajectory.plot()``), so the result stays one layer below the figures
#: (tests/test_imports.py).
Trajectory = Any

#: File extensions :func:`animate` writes, and the Matplotlib writer of each.
ANIMATION_FORMATS = {".gif": "pillow", ".mp4": "ffmpeg"}
#: How frames are spaced: evenly along the path (the vehicle moves at a steady pace on
#: screen) or evenly in time (true to the clock; most of a run's motion happens early).
TIMINGS = ("path", "time")
# The whole paths, drawn faintly again in every frame, are thinned to about this many points
# in all (evenly in samples, the last one kept): a long fleet run stays quick to render.
_FAINT_POINTS = 300_000


def check_animation_path(path: str | Path) -> Path:
    """Check that an animation can be written to ``path``: a known extension and its writer.

    Parameters
    ----------
    path : str or Path
        Ends in ``.gif`` or ``.mp4``.

    Returns
    -------
    Path

    Raises
    ------
    DipolarNavError
        For another extension, or ``.mp4`` without ffmpeg on ``PATH``.
    """
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in ANIMATION_FORMATS:
        raise DipolarNavError(f"{path}: unknown animation format {ext or '(no extension)'!r} "
                              f"(use {' or '.join(ANIMATION_FORMATS)})")
    if not animation.writers.is_available(ANIMATION_FORMATS[ext]):
        raise DipolarNavError(f"{path}: writing {ext} needs ffmpeg on PATH, and it was not found "
                              f"(install ffmpeg, or write a .gif)")
    return path


def _run(traj) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A run seen as N vehicles: times (T,), states (T, N, 6), in the world (T, N).

    A single vehicle's run (``states`` of shape (T, 6), no ``active``) is the fleet of one,
    in the world throughout.

    Raises
    ------
    DipolarNavError
        If ``traj`` lacks what the animation reads.
    """
    require_attributes(traj, ("t", "states", "scenario"), "a Trajectory")
    t = np.asarray(traj.t, dtype=float)
    states = np.asarray(traj.states, dtype=float)
    if states.ndim == 2:
        return t, states[:, None, :], np.ones((len(t), 1), dtype=bool)
    require_attributes(traj, ("active", "separation"))
    return t, states, np.asarray(traj.active, dtype=bool)


def frame_times(traj: Trajectory, n_frames: int, *, timing: str = "path") -> np.ndarray:
    """The simulated times shown by ``n_frames`` frames, first and last sample included.

    Parameters
    ----------
    traj : Trajectory
    n_frames : int
        At least 2.
    timing : {"path", "time"}
        ``"path"``: frames evenly spaced in the distance flown (by a fleet: the sum over its
        vehicles; evenly in time when nothing moves); ``"time"``: evenly spaced in time.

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
    t, states, _ = _run(traj)
    if timing == "time":
        return times_along(t, np.zeros_like(t), n_frames)
    steps = np.linalg.norm(np.diff(states[..., :3], axis=0), axis=2)
    flown = np.where(np.isfinite(steps), steps, 0.0).sum(axis=1)
    return times_along(t, np.concatenate([[0.0], np.cumsum(flown)]), n_frames)


#: The fleet's name of :func:`frame_times` (the same function).
fleet_frame_times = frame_times


def times_along(t: np.ndarray, s: np.ndarray, n_frames: int) -> np.ndarray:
    """``n_frames`` times from ``t[0]`` to ``t[-1]`` evenly spaced in the progress ``s(t)``.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Sample times.
    s : ndarray, shape (n,)
        A non-decreasing progress at the samples (such as the distance flown); evenly in time
        when it does not grow.
    n_frames : int
        At least 2.

    Returns
    -------
    ndarray, shape (n_frames,)
        Non-decreasing; between two samples, linear in time.
    """
    t = np.asarray(t, dtype=float)
    s = np.asarray(s, dtype=float)
    if s[-1] <= 0:
        return np.linspace(t[0], t[-1], n_frames)
    # Invert s(t): s is non-decreasing, so take for each target the first time it is reached.
    targets = np.linspace(0.0, s[-1], n_frames)
    i = np.clip(np.searchsorted(s, targets, side="left"), 1, len(s) - 1)
    ds = s[i] - s[i - 1]
    frac = np.where(ds > 0, (targets - s[i - 1]) / np.where(ds > 0, ds, 1.0), 1.0)
    times = t[i - 1] + np.clip(frac, 0.0, 1.0) * (t[i] - t[i - 1])
    times[0], times[-1] = t[0], t[-1]
    return np.maximum.accumulate(times)


def _states_at(t: np.ndarray, states: np.ndarray, active: np.ndarray,
               time: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Every vehicle's state at ``time`` (linear between samples; angles are not wrapped),
    which are in the world, and the index of the sample at or before ``time``."""
    if len(t) == 1:
        return states[0], active[0], 0
    k = int(np.clip(np.searchsorted(t, time, side="right"), 1, len(t) - 1))
    span = t[k] - t[k - 1]
    frac = float(np.clip((time - t[k - 1]) / span, 0.0, 1.0)) if span > 0 else 1.0
    before = k - 1 if frac < 1.0 else k
    return (1.0 - frac) * states[k - 1] + frac * states[k], active[before], before


def aircraft_glyph(state, length: float) -> dict[str, np.ndarray]:
    """The glyph of the vehicle at a state, in earth coordinates.

    Parameters
    ----------
    state : array_like, shape (6,)
        ``[x, y, z, bank, elevation, azimuth]``.
    length : float
        Fuselage length.

    Returns
    -------
    dict
        ``"fuselage"`` (2, 3) from tail to nose; ``"port"`` and ``"starboard"`` wings (3, 3),
        on body -y and +y; ``"fin"`` (2, 3), pointing along body -z (up).
    """
    state = np.asarray(state, dtype=float)
    L = float(length)
    body = {
        "fuselage": [[-0.5, 0.0, 0.0], [0.5, 0.0, 0.0]],
        "port": [[0.2, 0.0, 0.0], [-0.2, -0.5, 0.0], [-0.25, 0.0, 0.0]],
        "starboard": [[0.2, 0.0, 0.0], [-0.2, 0.5, 0.0], [-0.25, 0.0, 0.0]],
        "fin": [[-0.45, 0.0, 0.0], [-0.55, 0.0, -0.3]],
    }
    R = J1(state[3:])
    return {name: state[:3] + L * np.asarray(pts) @ R.T for name, pts in body.items()}


def _glyph(ax, length: float, goal: np.ndarray):
    """One vehicle's aircraft glyph on ``ax``; returns ``pose(states, active, k)``, which
    moves it and gives the title's distance to the goal."""
    fuselage, = ax.plot([], [], [], color="k", lw=2.0)
    fin, = ax.plot([], [], [], color="k", lw=1.5)
    port = Poly3DCollection([np.zeros((3, 3))], facecolor=_style.GOAL, edgecolor="k",
                            linewidth=0.4)
    starboard = Poly3DCollection([np.zeros((3, 3))], facecolor=_style.START, edgecolor="k",
                                 linewidth=0.4)
    ax.add_collection3d(port)
    ax.add_collection3d(starboard)

    def pose(states: np.ndarray, active: np.ndarray, k: int) -> str:
        g = aircraft_glyph(states[0], length)
        fuselage.set_data_3d(*g["fuselage"].T)
        fin.set_data_3d(*g["fin"].T)
        port.set_verts([g["port"]])
        starboard.set_verts([g["starboard"]])
        return f"|p - p_d| = {np.linalg.norm(states[0, :3] - goal):.3g}"

    return pose


def _dots(ax, colors: np.ndarray, tick: float, separation: np.ndarray):
    """A fleet's dots, heading ticks and crosses on ``ax``; returns ``pose(states, active, k)``,
    which moves them and gives the title's vehicles in the world and closest gap."""
    n = len(colors)
    ticks = Line3DCollection([], linewidths=_line_width(n) + 0.6)
    ax.add_collection3d(ticks, autolim=False)
    flying = ax.scatter([], [], [], s=_marker_area(n, 30), depthshade=False, edgecolors="k",
                        linewidths=0.4)
    gone = ax.scatter([], [], [], s=_marker_area(n, 40), marker="x", depthshade=False,
                      linewidths=1.5)
    none = np.zeros((0, 3))

    def pose(states: np.ndarray, active: np.ndarray, k: int) -> str:
        here = states[:, :3]
        heads = heading(states[:, 3:]) * tick
        ticks.set_segments([np.array([here[i], here[i] + heads[i]]) for i in np.flatnonzero(active)])
        ticks.set_color(list(colors[active]))
        on, off = here[active], here[~active]
        flying._offsets3d = tuple((on if len(on) else none).T)
        flying.set_facecolors(list(colors[active]) if active.any() else [])
        gone._offsets3d = tuple((off if len(off) else none).T)
        gone.set_color(list(colors[~active]) if (~active).any() else [])
        gap = float(separation[k])
        closest = f"closest gap {gap:.3g}" if math.isfinite(gap) else "no pair within d_s"
        return f"in the world {int(active.sum())}/{n}   {closest}"

    return pose


def _animation_figure(traj: Trajectory, *, size: tuple[int, int] | None = None, dpi: int = 80,
                      elevation: float = 25.0, azimuth: float = -60.0,
                      trail: float | None = None):
    """The figure of the animation and the function that poses it at a time.

    Returns
    -------
    (Figure, callable)
        ``draw(time)`` moves the vehicles, their flown paths and the title to ``time``.
    """
    t, states, active = _run(traj)
    sc = traj.scenario
    n = states.shape[1]
    one = n == 1
    vehicles = getattr(sc, "vehicles", (sc,))  # each has a start and a goal
    colors = np.array(_style.vehicle_colors(n))  # one vehicle: _style.PATH
    size = ((480, 360) if one else (640, 480)) if size is None else size
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    # Room below for the tick labels and axis titles of the lower edges of the box: they
    # stand out below the axes' own box in this view.
    ax = fig.add_axes((0.04, 0.08, 0.92, 0.82), projection="3d")
    mid, half = bounds(traj)
    for j, o in enumerate(sc.world.obstacles):
        if np.all(np.abs(o.center - mid) - o.radius <= half):
            sphere(ax, o.center, o.radius, _style.obstacle_color(j), 0.45)
    p = states[..., :3]
    # Every whole path, faintly. (A vehicle that left the world keeps its last state: the rest
    # of its path is that one point.)
    stride = max(1, math.ceil(len(t) * n / _FAINT_POINTS))
    every = np.unique(np.append(np.arange(0, len(t), stride), len(t) - 1))
    faint = [(q[np.all(np.isfinite(q), axis=1)], c)
             for q, c in zip(p[every].swapaxes(0, 1), colors, strict=True)]
    faint = [(q, c) for q, c in faint if len(q) > 1]
    ax.add_collection3d(Line3DCollection([q for q, _ in faint],
                                         colors="0.6" if one else [c for _, c in faint],
                                         linewidths=0.6 if one else 0.7 * _line_width(n),
                                         linestyles=":" if one else "solid",
                                         alpha=None if one else 0.35), autolim=False)
    goals = np.array([v.goal.position for v in vehicles])
    if one:
        ax.scatter(*vehicles[0].start.position, color=_style.START, s=20, depthshade=False)
        ax.scatter(*goals.T, color=_style.GOAL, s=50, marker="*", depthshade=False)
    else:
        ax.scatter(*goals.T, c=list(colors), s=_marker_area(n, 50), marker="*",
                   depthshade=False, edgecolors="k", linewidths=0.3)
    trails = Line3DCollection([], linewidths=1.4 if one else _line_width(n) + 0.4)
    ax.add_collection3d(trails, autolim=False)
    pose = _glyph(ax, 0.25 * half, goals[0]) if one else _dots(ax, colors, 0.06 * half,
                                                                 np.asarray(traj.separation))
    ax.set_xlim(mid[0] - half, mid[0] + half)
    # NED, z down: z and y both drawn inverted (a rotation; z alone would mirror the picture).
    ax.set_ylim(mid[1] + half, mid[1] - half)
    ax.set_zlim(mid[2] + half, mid[2] - half)
    ax.set_box_aspect((1, 1, 1), zoom=1.0)
    ax.view_init(elev=elevation, azim=azimuth)
    ax.set_xlabel("x (north)", fontsize=7, labelpad=-6)
    ax.set_ylabel("y (east)", fontsize=7, labelpad=-6)
    ax.set_zlabel("z (down)", fontsize=7, labelpad=-6)
    ax.tick_params(labelsize=6, pad=-2)
    title = fig.text(0.5, 0.96, "", ha="center", va="center", fontsize=9)
    # One vehicle's trail is the whole path flown; a fleet's, the last tenth of the run.
    window = (math.inf if one else 0.1 * float(t[-1] - t[0])) if trail is None else float(trail)

    def draw(time: float) -> None:
        now, here_active, k = _states_at(t, states, active, time)
        lo = int(np.searchsorted(t, time - window, side="left"))
        trails.set_segments([np.vstack([p[lo:k + 1, i], now[i, :3]]) for i in range(n)])
        trails.set_color(list(colors))
        fact = pose(now, here_active, k)
        title.set_text(f"{sc.name}   t = {time:7.2f} s of {t[-1]:.2f} s   {fact}")

    return fig, draw


def animate(traj: Trajectory, path: str | Path, *, fps: float = 20.0, length: float = 10.0,
            timing: str = "path", size: tuple[int, int] | None = None, dpi: int = 80,
            elevation: float = 25.0, azimuth: float = -60.0, trail: float | None = None,
            progress: bool | None = None) -> Path:
    """Render the flight of one vehicle or a fleet in 3D and write it as a GIF or an MP4.

    The video has ``round(fps * length)`` frames (at least 2), from the first sample to the
    last; see :func:`frame_times` for how they are spaced. The title gives the simulated time.

    Parameters
    ----------
    traj : Trajectory
    path : str or Path
        Ends in ``.gif`` (Pillow) or ``.mp4`` (ffmpeg on ``PATH``). Parent folders are made.
    fps : float
        Frames per second of the video.
    length : float
        Length of the video in seconds.
    timing : {"path", "time"}
        Frames evenly spaced in the distance flown (default) or in time.
    size : (int, int), optional
        Frame size in pixels (default: 480 x 360 for one vehicle, 640 x 480 for a fleet).
    dpi : int
        Dots per inch (sets the size of the text relative to the frame).
    elevation : float
        Viewpoint elevation in degrees (default 25).
    azimuth : float
        Viewpoint azimuth in degrees (default -60).
    trail : float, optional
        Seconds of simulated time each vehicle's flown path covers (default: the whole run for
        one vehicle, a tenth of the run for a fleet).
    progress : bool, optional
        Show a progress bar on stderr while the frames are rendered (default: when stderr
        is a terminal).

    Returns
    -------
    Path
        The file written.

    Raises
    ------
    DipolarNavError
        If ``traj`` is not a run; for an unknown extension, a missing ffmpeg, a non-positive
        ``fps`` or ``length``, a negative ``trail``, or a file that cannot be written.
    """
    _run(traj)
    path = check_animation_path(path)
    for name, value in (("fps", fps), ("length", length)):
        if isinstance(value, bool) or not (isinstance(value, int | float) and math.isfinite(value)
                                           and value > 0):
            raise DipolarNavError(f"{name} must be a positive number, got {value!r}")
    if trail is not None and (isinstance(trail, bool) or not isinstance(trail, int | float)
                              or not math.isfinite(trail) or trail < 0):
        raise DipolarNavError(f"trail must be a non-negative number of seconds, got {trail!r}")
    n_frames = max(2, int(round(fps * length)))
    times = frame_times(traj, n_frames, timing=timing)
    fig, draw = _animation_figure(traj, size=size, dpi=dpi, elevation=elevation, azimuth=azimuth,
                                  trail=trail)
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


#: The fleet's name of :func:`animate` (the same function).
animate_fleet = animate
