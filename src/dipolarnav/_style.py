"""The colours every figure of a run uses: the PNG figures, the animation and the HTML viewer.

Plain hex strings (no Matplotlib, no Plotly), so that both renderers share them and a path,
an obstacle or a series has one colour wherever it is drawn.
"""

from __future__ import annotations

__all__ = ["PATH", "START", "GOAL", "FINAL", "WORKSPACE", "OBSTACLES", "SERIES", "RUNS",
           "obstacle_color"]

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
