"""The colours every figure of a run uses: the PNG figures, the animation and the HTML viewer.

Plain hex strings (no Matplotlib, no Plotly), so that both renderers share them and a path,
an obstacle or a series has one colour wherever it is drawn.
"""

from __future__ import annotations

import colorsys
import math

__all__ = ["PATH", "START", "GOAL", "FINAL", "WORKSPACE", "OBSTACLES", "SERIES", "RUNS",
           "CONTACT", "obstacle_color", "vehicle_colors"]

PATH = "#1f77b4"
START = "#2ca02c"
GOAL = "#d62728"
#: The final heading mark.
FINAL = "#000000"
WORKSPACE = "#7f9fbf"
#: Obstacle i is ``OBSTACLES[i % len(OBSTACLES)]``: none is the path's, the start's or the goal's.
OBSTACLES = ("#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#ff7f0e")
#: The time series of a run.
SERIES = {"V": "#1f77b4", "clearance": "#ff7f0e", "u": "#2ca02c", "w1": "#d62728",
          "w2": "#9467bd", "w3": "#8c564b", "r": "#111111", "distance": "#1f77b4",
          "heading": "#d62728", "bank": "#d62728", "elevation": "#9467bd", "azimuth": "#8c564b"}
#: One colour per run when several runs share a figure (the first is the path's).
RUNS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
        "#bcbd22", "#17becf")


def obstacle_color(i: int) -> str:
    """The colour of obstacle ``i``."""
    return OBSTACLES[i % len(OBSTACLES)]


#: Collisions between vehicles, and the contact line of the separation figure.
CONTACT = "#000000"

# Lightness and saturation levels that vehicle colours cycle through beyond len(RUNS).
_SHADES = ((0.45, 0.85), (0.62, 0.95), (0.32, 0.75))


def vehicle_colors(n: int) -> tuple[str, ...]:
    """One colour per vehicle of a fleet of ``n``, as distinct from each other as possible.

    Up to ``len(RUNS)`` vehicles get the qualitative palette :data:`RUNS` (Matplotlib's
    ``tab10``). Beyond, vehicle ``i`` gets the hue ``i`` times the golden angle around the
    colour wheel (consecutive vehicles are far apart in hue and no two hues repeat), at one
    of three lightness and saturation levels in turn: no palette keeps hundreds of colours
    apart, but neighbours in number never look alike.

    Parameters
    ----------
    n : int
        Number of vehicles (non-negative).

    Returns
    -------
    tuple of str
        ``n`` hex colours ``"#rrggbb"``, the same for the same ``n``.
    """
    if n <= len(RUNS):
        return RUNS[:n]
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    out = []
    for i in range(n):
        lightness, saturation = _SHADES[i % len(_SHADES)]
        r, g, b = colorsys.hls_to_rgb((i * golden) % 1.0, lightness, saturation)
        out.append("#{:02x}{:02x}{:02x}".format(*(round(255 * c) for c in (r, g, b))))
    return tuple(out)
