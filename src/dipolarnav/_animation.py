"""An animation of a flight: the vehicle in 3D with its attitude, the path drawn so far.

:func:`animate` writes a GIF (Pillow, which ships with Matplotlib) or an MP4 (ffmpeg, when it
is on ``PATH``). Each frame shows the obstacles, the goal, the path flown so far and a small
aircraft glyph posed by :func:`dipolarnav.kinematics.J1`: the fuselage along the heading (body
x), the wings along body y (port wing red, starboard wing green, as an aircraft's navigation
lights) and a fin on top (body -z), so that bank, elevation and azimuth all show.

Examples
--------
>>> from dipolarnav.plotting import frame_times
>>> import dipolarnav as dn
>>> traj = dn.simulate(dn.scenarios.paper(), duration=2.0)
>>> frame_times(traj, 5, timing="time").tolist()
[0.0, 0.5, 1.0, 1.5, 2.0]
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
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from . import _style
from ._errors import DipolarNavError
from ._progress import ProgressBar
from ._scene import bounds, sphere
from .kinematics import J1

__all__ = ["ANIMATION_FORMATS", "TIMINGS", "check_animation_path", "frame_times", "animate",
           "aircraft_glyph", "times_along"]

#: One vehicle's run, a :class:`dipolarnav.Trajectory`, in annotations. The figures read a run
#: by its attributes and do not import its module: the result draws itself with them
#: (``Trajectory.plot()``), so the result stays one layer below the figures
#: (tests/test_imports.py).
Trajectory = Any

#: File extensions :func:`animate` writes, and the Matplotlib writer of each.
ANIMATION_FORMATS = {".gif": "pillow", ".mp4": "ffmpeg"}
#: How frames are spaced: evenly along the path (the vehicle moves at a steady pace on
#: screen) or evenly in time (true to the clock; most of a run's motion happens early).
TIMINGS = ("path", "time")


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


def frame_times(traj: Trajectory, n_frames: int, *, timing: str = "path") -> np.ndarray:
    """The simulated times shown by ``n_frames`` frames, first and last sample included.

    Parameters
    ----------
    traj : Trajectory
    n_frames : int
        At least 2.
    timing : {"path", "time"}
        ``"path"``: frames evenly spaced along the path length (falls back to time when the
        vehicle does not move); ``"time"``: evenly spaced in time.

    Returns
    -------
    ndarray, shape (n_frames,)
        Non-decreasing times from ``traj.t[0]`` to ``traj.t[-1]``.
    """
    if timing not in TIMINGS:
        raise DipolarNavError(f"timing must be one of {', '.join(TIMINGS)}, got {timing!r}")
    if n_frames < 2:
        raise DipolarNavError(f"an animation needs at least 2 frames, got {n_frames}")
    p = traj.positions
    steps = np.linalg.norm(np.diff(p, axis=0), axis=1)
    steps = np.where(np.isfinite(steps), steps, 0.0)
    s = np.concatenate([[0.0], np.cumsum(steps)])
    return times_along(traj.t, s if timing == "path" else np.zeros_like(traj.t), n_frames)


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


def _state_at(traj: Trajectory, time: float) -> np.ndarray:
    """The state at ``time``, linearly interpolated between samples (angles are not wrapped)."""
    return np.array([np.interp(time, traj.t, traj.states[:, j]) for j in range(6)])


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


def _animation_figure(traj: Trajectory, *, size: tuple[int, int] = (480, 360), dpi: int = 80,
                      elevation: float = 25.0, azimuth: float = -60.0):
    """The figure of the animation and the function that poses it at a time.

    Returns
    -------
    (Figure, callable)
        ``draw(time)`` moves the vehicle, the flown path and the title to ``time``.
    """
    sc = traj.scenario
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    # Room below for the tick labels and axis titles of the lower edges of the box: they
    # stand out below the axes' own box in this view.
    ax = fig.add_axes((0.04, 0.08, 0.92, 0.82), projection="3d")
    mid, half = bounds(traj)
    for j, o in enumerate(sc.world.obstacles):
        if np.all(np.abs(o.center - mid) - o.radius <= half):
            sphere(ax, o.center, o.radius, _style.obstacle_color(j), 0.45)
    p = traj.positions
    ax.plot(p[:, 0], p[:, 1], p[:, 2], color="0.6", lw=0.6, ls=":")  # the whole path, faint
    ax.scatter(*sc.start.position, color=_style.START, s=20, depthshade=False)
    ax.scatter(*sc.goal.position, color=_style.GOAL, s=50, marker="*", depthshade=False)
    flown, = ax.plot([], [], [], color=_style.PATH, lw=1.4)
    glyph_len = 0.25 * half
    fuselage, = ax.plot([], [], [], color="k", lw=2.0)
    fin, = ax.plot([], [], [], color="k", lw=1.5)
    port = Poly3DCollection([np.zeros((3, 3))], facecolor=_style.GOAL, edgecolor="k",
                            linewidth=0.4)
    starboard = Poly3DCollection([np.zeros((3, 3))], facecolor=_style.START, edgecolor="k",
                                 linewidth=0.4)
    ax.add_collection3d(port)
    ax.add_collection3d(starboard)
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

    def draw(time: float) -> None:
        state = _state_at(traj, time)
        k = int(np.searchsorted(traj.t, time, side="right"))
        done = np.vstack([p[:k], state[None, :3]])
        flown.set_data_3d(done[:, 0], done[:, 1], done[:, 2])
        g = aircraft_glyph(state, glyph_len)
        fuselage.set_data_3d(*g["fuselage"].T)
        fin.set_data_3d(*g["fin"].T)
        port.set_verts([g["port"]])
        starboard.set_verts([g["starboard"]])
        title.set_text(f"{sc.name}   t = {time:7.2f} s of {traj.t[-1]:.2f} s   "
                       f"|p - p_d| = {np.linalg.norm(state[:3] - sc.goal.position):.3g}")

    return fig, draw


def animate(traj: Trajectory, path: str | Path, *, fps: float = 20.0, length: float = 10.0,
            timing: str = "path", size: tuple[int, int] = (480, 360), dpi: int = 80,
            elevation: float = 25.0, azimuth: float = -60.0,
            progress: bool | None = None) -> Path:
    """Render the flight in 3D and write it as a GIF or an MP4.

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
        Frames evenly spaced along the path (default) or in time.
    size : (int, int)
        Frame size in pixels.
    dpi : int
        Dots per inch (sets the size of the text relative to the frame).
    elevation : float
        Viewpoint elevation in degrees (default 25).
    azimuth : float
        Viewpoint azimuth in degrees (default -60).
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
        For an unknown extension, a missing ffmpeg, a non-positive ``fps`` or ``length``,
        or a file that cannot be written.
    """
    path = check_animation_path(path)
    for name, value in (("fps", fps), ("length", length)):
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise DipolarNavError(f"{name} must be a positive number, got {value!r}")
    n_frames = max(2, int(round(fps * length)))
    times = frame_times(traj, n_frames, timing=timing)
    fig, draw = _animation_figure(traj, size=size, dpi=dpi, elevation=elevation, azimuth=azimuth)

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
