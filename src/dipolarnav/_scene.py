"""What every 3D picture of a run draws: a sphere (an obstacle, the workspace) and the cube
around a run's paths. Below the figures (:mod:`dipolarnav.plotting`, :mod:`dipolarnav._animation`,
the fleet's), which all use it; it reads a run by its attributes and imports none of them.
"""

from __future__ import annotations

import numpy as np

__all__ = ["bounds", "sphere"]


def sphere(ax, center, radius, color, alpha):
    """A shaded sphere on the 3D axes ``ax`` (an obstacle, the workspace), clipped to the
    axes box where Matplotlib can."""
    u = np.linspace(0, 2 * np.pi, 28)
    v = np.linspace(0, np.pi, 16)
    x = center[0] + radius * np.outer(np.cos(u), np.sin(v))
    y = center[1] + radius * np.outer(np.sin(u), np.sin(v))
    z = center[2] + radius * np.outer(np.ones_like(u), np.cos(v))
    kw = dict(color=color, alpha=alpha, linewidth=0, shade=True)
    try:  # Matplotlib >= 3.10 clips surfaces to the axes box.
        return ax.plot_surface(x, y, z, axlim_clip=True, **kw)
    except (TypeError, AttributeError):
        return ax.plot_surface(x, y, z, **kw)


def bounds(traj, everything: bool = False) -> tuple[np.ndarray, float]:
    """A cube around a run's paths (one vehicle's, positions (T, 3), or a fleet's, (T, N, 3)),
    starts and goals, grown to hold the obstacles near them (or all): ``(centre, half side)``."""
    sc = traj.scenario
    # A fleet's vehicles, or the one vehicle's scenario: each has a start and a goal.
    ends = [(v.start.position, v.goal.position) for v in getattr(sc, "vehicles", (sc,))]
    core = np.concatenate([np.reshape(traj.positions, (-1, 3)), np.reshape(ends, (-1, 3))])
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
