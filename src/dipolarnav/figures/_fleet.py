"""Figures of a fleet run (Matplotlib, no display needed): every path, and the closest gap.

:func:`fleet_figures` draws the two figures a fleet run writes (:data:`FLEET_FIGURES`):

- ``"paths"``: every vehicle's path, one colour each: :func:`dipolarnav.plotting.trajectory_figure`,
  the single vehicle's figure, which draws ``N`` vehicles (one vehicle's run is its fleet of
  one): the perspective of the whole workspace and the flat views from above and from the
  east zoomed on the fleet, the starts, goals, goal headings, obstacles, collisions and exits.
- ``"separation"``, the one figure of a fleet alone: the gap ``|p_i - p_j| - r_i - r_j`` of
  the closest pair over time, with the contact line (gap 0), the gap at which that pair comes
  within the sensing radius (``d_s - r_i - r_j``), the minimum annotated with its pair and
  time, the collisions; below it, how many vehicles are still in the world and how many have
  reached their goals.

:func:`save_fleet_figures` writes them as PNG, PDF or SVG. What the fleet's figures, viewer and
animation read of a run (``vehicle_paths``, ``collision_points``, ``reached_by``,
``fleet_summary``...) lives in :mod:`dipolarnav.figures._scene`, below them all.

Examples
--------
>>> from dipolarnav import fleet
>>> from dipolarnav.figures._fleet import fleet_figures
>>> from dipolarnav.figures._scene import fleet_summary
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
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from .._errors import DipolarNavError
from . import _style
from ._scene import FLEET_FIGURES, IMAGE_FORMATS, _check, _finite, reached_by
from .plotting import LABELLED_COLLISIONS, LEGEND_VEHICLES, PERSPECTIVE, _write_figures, trajectory_figure

__all__ = ["FLEET_FIGURES", "LEGEND_VEHICLES", "LABELLED_COLLISIONS", "fleet_figures",
           "paths_figure", "save_fleet_figures", "separation_figure"]


def paths_figure(traj, *, perspective: tuple[float, float] = PERSPECTIVE) -> Figure:
    """Every vehicle's path in the whole workspace (3D) and seen from above and the east (2D):
    :func:`dipolarnav.plotting.trajectory_figure` of a fleet's run (its ids are listed there).

    Parameters
    ----------
    traj : Trajectory of a fleet
    perspective : (elevation, azimuth)
        Viewpoint of the 3D panel, in degrees.

    Returns
    -------
    Figure

    Raises
    ------
    DipolarNavError
        If ``traj`` is not a fleet trajectory.
    """
    _check(traj)
    return trajectory_figure(traj, perspective=perspective)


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
    traj : Trajectory of a fleet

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
    traj : Trajectory of a fleet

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
    traj : Trajectory of a fleet
    out_dir, dpi
        As :func:`dipolarnav.plotting.save_figures`'s.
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
    return _write_figures(fleet_figures(traj), out_dir, int(dpi), formats)
