"""The antipodal swap with the plain NumPy fleet reference (slow: minutes for N = 32).

Settings of the project's fleet reference table: workspace radius 150 without obstacles,
vehicles of radius 1, k = 4, eps = 0.1, k_u = 5e-3, k_z = 2e4, k_phi = 8, starts on a
golden spiral of radius 60, goals at the antipodes, RK4 with dt = 0.01. Prints one row per
(N, sensing radius): all reached?, collisions, last arrival, minimum gap between two
vehicles' spheres (with the pair and the time), conflicts, wall time.

Usage: python benchmarks/fleet_reference.py [N:d_s[:dt] ...]   (default 2:20 8:20 16:20 32:20)

Read the arrival times with care: with these gains the speed near a goal reaches thousands
of units per second (``k_z |grad V|^2``), so a plain RK4 step of 0.01 s moves up to ~20
units there, far more than the arrival tolerance of 1. Whether a pass lands within the
tolerance is then decided by round-off: the last arrival changes by tens of seconds with dt
(N = 8: 53.6 s at dt = 0.01, 22.4 s at 0.005, 21.8 s at 0.0025) and even with a last-bit
change of one term. The closest approaches happen mid-flight and reproduce at equal dt.
"""

from __future__ import annotations

import sys
import time

from dipolarnav import fleet

DEFAULT = ("2:20", "8:20", "16:20", "32:20")


def row(n: int, sensing_radius: float, time_step: float = 0.01) -> str:
    scenario = fleet.antipodal(n, 60.0, sensing_radius=sensing_radius, k=4.0, eps=0.1,
                               k_u=5e-3, k_z=2e4, k_phi=8.0, time_step=time_step,
                               duration=250.0)
    t0 = time.perf_counter()
    run = fleet.reference_fleet_run(scenario)
    wall = time.perf_counter() - t0
    reached = sum(s.value == "reached" for s in run.status)
    last = max(run.arrival_time) if reached == n else float("nan")
    return (f"| {n} | {sensing_radius:g} | {time_step:g} | {'yes' if reached == n else f'{reached}/{n}'} | "
            f"{len(run.collisions)} | {last:.2f} s | {run.min_gap:.2f} "
            f"(pair {run.min_gap_pair}, t = {run.min_gap_time:.2f} s) | {len(run.conflicts)} | "
            f"{wall:.0f} s |")


def main(argv: list[str]) -> None:
    print("| N | d_s | dt | all reached | collisions | last arrival | minimum gap | conflicts "
          "| wall |")
    print("|---|---|---|---|---|---|---|---|---|")
    for spec in argv or DEFAULT:
        n, ds, *dt = spec.split(":")
        print(row(int(n), float(ds), *map(float, dt)), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
