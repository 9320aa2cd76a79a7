"""A small text progress bar on stderr (no dependency), with rate and time left."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ProgressBar:
    """``label [#####.....]  45%  12000/26000 steps  9.1k steps/s  1.5 s left``.

    Redrawn in place at most every ``interval`` seconds; :meth:`close` ends the line.
    """

    def __init__(self, total: int, label: str = "", *, unit: str = "steps",
                 stream: TextIO | None = None, width: int = 28, interval: float = 0.1):
        self.total = max(int(total), 1)
        self.label = label
        self.unit = unit
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.interval = interval
        self.start = time.perf_counter()
        self._last = -1.0
        self.done = 0

    def update(self, done: int, *, force: bool = False) -> None:
        self.done = min(int(done), self.total)
        now = time.perf_counter()
        if not force and now - self._last < self.interval:
            return
        self._last = now
        frac = self.done / self.total
        filled = int(round(frac * self.width))
        elapsed = now - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        left_text = f"{left:.1f} s left" if left != float("inf") else "-- s left"
        rate_text = f"{rate / 1000:.1f}k" if rate >= 1000 else f"{rate:.0f}"
        self.stream.write(
            f"\r{self.label} [{'#' * filled}{'.' * (self.width - filled)}] {frac:4.0%}  "
            f"{self.done}/{self.total} {self.unit}  {rate_text} {self.unit}/s  {left_text}  ")
        self.stream.flush()

    def close(self, done: int | None = None) -> None:
        self.update(self.done if done is None else done, force=True)
        self.stream.write("\n")
        self.stream.flush()
