"""Crossing streams with the defaults that arrive, and with the first design's X = 0.5.

``fleet.crossing(streams, per_stream)`` (streams of vehicles 10 apart, one behind the other,
whose straight paths cross at the origin; R = 150, no obstacles) with the
:class:`~dipolarnav.Scenario` defaults, flown for the whole 250 s
(``until_all_arrived=False``, so that ``reached`` means "at its goal at the end"), once with
``X = "auto"`` (the default) and once with ``X = 0.5``. The goals of a stream are 10 apart,
within each other's sensing radius (20): with ``X = 0.5`` the parked vehicles push each
other.

Usage: python benchmarks/fleet_crossing_defaults.py
Results in docs/fleet.md ("A parked fleet stays parked").
"""

from __future__ import annotations

import time
import warnings

from dipolarnav import fleet

CASES = ((2, 4), (3, 4), (4, 8), (6, 8))


def main() -> None:
    warnings.simplefilter("ignore")  # flat-field notes of far starts
    print("| streams x vehicles | X | X flown | outcome | reached and stayed | left goal | "
          "collisions | closest approach | wall |")
    print("|---|---|---|---|---|---|---|---|---|")
    for streams, per in CASES:
        for X in ("auto", 0.5):
            f = fleet.crossing(streams, per, X=X, duration=250.0)
            wall = time.perf_counter()
            run = fleet.simulate_fleet(f, progress=False, until_all_arrived=False,
                                       record_every=1000)
            wall = time.perf_counter() - wall
            m = run.metrics
            shown = f'"{X}"' if isinstance(X, str) else f"{X:g}"
            print(f"| {streams} x {per} | {shown} | {f.cooperation_threshold:.3g} | "
                  f"{m['outcome']} | {m['reached']} | {m['left_goal']} | {m['n_collisions']} | "
                  f"{m['min_separation']:.2f} | {wall:.1f} s |", flush=True)


if __name__ == "__main__":
    main()
