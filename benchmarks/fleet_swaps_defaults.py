"""The antipodal swap, N = 2 ... 256, with the defaults that arrive.

``fleet.antipodal(n, 60, sensing_radius=d_s, duration=250)`` in ``R = 150`` without
obstacles, each vehicle with the :class:`~dipolarnav.Scenario` defaults
(``k = "auto"``, ``max_speed = "auto"``, ``k_l = 0.05``, ``approach_rate = 0.5``), flown for
the whole 250 s (``until_all_arrived=False``), so that ``reached`` means "at its goal at the
end". Printed per swap: the outcome, how many reached and stayed, left their goal, collided;
the makespan, the closest approach, the largest final position error, the peak speed, the
guard-halved steps and the wall time (guarded steps, all threads).

Usage: python benchmarks/fleet_swaps_defaults.py [N:d_s ...]
       (default 2:20 8:20 16:20 32:20 32:8 64:10 64:20 128:20 256:20)
Results in docs/fleet.md ("The antipodal swap with the defaults that arrive").
"""

from __future__ import annotations

import sys
import time
import warnings

from dipolarnav import fleet

DEFAULT = ("2:20", "8:20", "16:20", "32:20", "32:8", "64:10", "64:20", "128:20", "256:20")


def row(n: int, sensing_radius: float) -> str:
    """One swap's line of the table."""
    f = fleet.antipodal(n, 60.0, sensing_radius=sensing_radius, duration=250.0)
    wall = time.perf_counter()
    run = fleet.simulate_fleet(f, record_every=100, progress=False, until_all_arrived=False)
    wall = time.perf_counter() - wall
    m = run.metrics
    errors = [v["final_position_error"] for v in run.vehicles]
    peak = max(v["peak_speed"] for v in run.vehicles)
    last = "-" if m["makespan"] is None else f"{m['makespan']:.1f} s"
    return (f"| {n} | {sensing_radius:g} | {m['outcome']} | {m['reached']} | {m['left_goal']} | "
            f"{m['n_collisions']} | {last} | {m['min_separation']:.2f} | {max(errors):.3g} | "
            f"{peak:.3g} | {m['refined_steps']} | {wall:.1f} s |")


def main(argv: list[str]) -> None:
    warnings.simplefilter("ignore")  # flat-field notes of far starts
    print("| N | d_s | outcome | reached and stayed | left goal | collisions | last arrival | "
          "closest approach | largest final error | peak speed | guard-halved steps | wall |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for spec in argv or DEFAULT:
        n, ds = spec.split(":")
        print(row(int(n), float(ds)), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
