"""The antipodal swap on the compiled fleet kernel, N = 2 ... 256, beside the project's
reference table (the plain NumPy prototype of docs/fleet.md).

Settings of that table: workspace radius 150 without obstacles, vehicles of radius 1, k = 4,
eps = 0.1, k_u = 5e-3, k_z = 2e4, k_phi = 8, starts on a golden spiral of radius 60, goals at
the antipodes, dt = 0.01, 250 s at most. Each (N, d_s) is run twice: with plain RK4 steps
(as the prototype) and with guarded steps (the default: a step that would move a vehicle
further than half its room is halved). Printed: all reached, collisions, last arrival,
minimum gap between two vehicles' spheres (pair, time), conflicts, the step check, how the
run ended, with the first jam (no vehicle on its way 1% closer to its goal in 20 s), wall
time.

Usage: python benchmarks/fleet_antipodal.py [N:d_s ...]
       (default 2:20 8:20 16:20 32:20 32:8 64:10 64:20 128:20 256:20)
"""

from __future__ import annotations

import sys

import dipolarnav as dn
from dipolarnav import fleet

DEFAULT = ("2:20", "8:20", "16:20", "32:20", "32:8", "64:10", "64:20", "128:20", "256:20")
#: The prototype's numbers (all reached, last arrival [s], minimum gap) by (N, d_s).
PROTOTYPE = {(2, 20.0): (True, 20.7, 8.9), (8, 20.0): (True, 22.5, 9.7),
             (16, 20.0): (True, 53.8, 8.0), (32, 20.0): (True, 90.6, 7.6),
             (32, 8.0): (True, 34.5, 3.0), (64, 10.0): (True, 137.4, 3.3)}


MODES = {"plain": False, "guarded": True}


def swap(n: int, sensing_radius: float) -> dn.Scenario:
    return fleet.antipodal(n, 60.0, sensing_radius=sensing_radius, k=4.0, eps=0.1, k_u=5e-3,
                           k_z=2e4, k_phi=8.0, time_step=0.01, duration=250.0)


def row(n: int, sensing_radius: float, mode: str) -> str:
    run = fleet.simulate_fleet(swap(n, sensing_radius), refine_steps=MODES[mode],
                               record_every=100, progress=False)
    m = run.metrics
    last = "-" if m["makespan"] is None else f"{m['makespan']:.1f} s"
    reached = "yes" if m["all_reached"] else f"{m['reached']}/{n}"
    pair = m["min_separation_pair"]
    gap = (f"{m['min_separation']:.2f} ({pair[0]}-{pair[1]}, {m['min_separation_time']:.2f} s)"
           if pair else "-")
    proto = PROTOTYPE.get((n, sensing_radius))
    proto_text = (f"{'yes' if proto[0] else 'no'}, {proto[1]} s, {proto[2]}" if proto else "-")
    check = "passed" if run.trusted else f"FAILED ({m['max_step_to_clearance']:.2g}x)"
    ended = m["outcome"] + ("" if m["jam_time"] is None else f", jam at {m['jam_time']:.0f} s")
    return (f"| {n} | {sensing_radius:g} | {mode} | {reached} | "
            f"{m['n_collisions']} | {last} | {gap} | {m['conflicts']} | {check} | "
            f"{ended} | {m['wall_time']:.1f} s | {proto_text} |")


def main(argv: list[str]) -> None:
    print("| N | d_s | run | all reached | collisions | last arrival | minimum gap (pair, "
          "time) | conflicts | step check | ended | wall | prototype (reached, last, gap) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for spec in argv or DEFAULT:
        n, ds = spec.split(":")
        for mode in MODES:
            print(row(int(n), float(ds), mode), flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])
