"""Fleet cost per vehicle-step at a fixed density, against the naive NumPy reference, and
on one and two threads.

    python benchmarks/fleet.py            # N = 1 ... 10 000
    python benchmarks/fleet.py --quick    # N = 1 ... 1 000, fewer repeats

The fleet: vehicles on a jittered cubic lattice whose spacing gives about ``--neighbours``
vehicles within the sensing radius of each (d_s = 20), each goal the opposite corner of the
vehicle's 2 x 2 x 2 block of the lattice (local crossings at the same speeds for every N),
no obstacles, the paper's gains; plain RK4 steps
of 0.01 s with the guard on. Every time is the best of ``--repeats`` in this process, the
first step of a run left out (see ``per_vehicle_step``); each row's ratios are against
numbers measured in the same run (never absolute targets).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
from pathlib import Path

import numba
import numpy as np

from dipolarnav import Scenario, Vehicle, World
from dipolarnav.fleet import chord_attitude, simulate_fleet
from dipolarnav.model._world import Pose

#: Steps timed per run: the first second of every fleet, before any vehicle arrives (at its
#: goal a vehicle hovers at thousands of units per second among the others' goals, and the
#: guard halves the fleet's steps: that is measured by benchmarks/fleet_antipodal.py).
STEPS = 100


def lattice_fleet(n: int, *, neighbours: float = 10.0, sensing_radius: float = 20.0,
                  seed: int = 0) -> Scenario:
    """``n`` vehicles at a density of ``neighbours`` per sensing sphere."""
    rng = np.random.default_rng(seed)
    spacing = (4.0 / 3.0 * math.pi * sensing_radius**3 / neighbours) ** (1.0 / 3.0)
    side = math.ceil(n ** (1.0 / 3.0))
    grid = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)
    grid = (grid[:n] - (side - 1) / 2.0) * spacing
    starts = grid + rng.uniform(-0.2, 0.2, grid.shape) * spacing
    # Goals: each vehicle flies to the opposite corner of its 4 x 4 x 4 block of the lattice
    # (it swaps with the vehicle there, through the block's centre, as in a small antipodal
    # swap); where that corner is not in the fleet (a partial block at the edge), 3.5
    # spacings on along x, off the lattice. No vehicle is near its goal in the second timed
    # (at its goal a vehicle among others hovers at thousands of units per second, which the
    # antipodal benchmark measures), and the speeds are those of a crossing, whatever N.
    index = np.rint(grid / spacing + (side - 1) / 2.0).astype(int)
    key = {tuple(v): k for k, v in enumerate(index.tolist())}
    goals = grid + np.array([3.5, 0.5, 0.5]) * spacing
    for k, v in enumerate(index.tolist()):
        opposite = tuple(4 * (c // 4) + 3 - c % 4 for c in v)
        if opposite in key:
            goals[k] = grid[key[opposite]]
    goals = goals + rng.uniform(-0.2, 0.2, grid.shape) * spacing
    radius = float(np.abs(np.r_[starts, goals]).max()) * math.sqrt(3) + 3 * spacing
    vehicles = []
    for p, q in zip(starts, goals, strict=True):
        d = q - p if np.linalg.norm(q - p) > 0 else np.array([1.0, 0.0, 0.0])
        att = chord_attitude(d)
        vehicles.append(Vehicle(Pose(p, att), Pose(q, att)))
    return Scenario(World(radius, []), tuple(vehicles), sensing_radius=sensing_radius,
                         name=f"lattice-{n}")


def vector_width() -> str:
    """The CPU's widest vector extension among its flags (AVX-512, AVX2, else SSE) and its
    width in bits: what the lane blocks' packed arithmetic runs on, beside every figure."""
    flags: set[str] = set()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "flags":
                flags = set(value.split())
                break
    except OSError:
        return "unknown (no /proc/cpuinfo)"
    if "avx512f" in flags:
        return "AVX-512 (512 bits)"
    return "AVX2 (256 bits)" if "avx2" in flags else "SSE (128 bits)"


def per_vehicle_step(fleet: Scenario, steps: int, repeats: int, **options) -> float:
    """Wall time per vehicle-step [s] of ``steps`` steps after the first: the best of
    ``repeats`` runs of ``steps + 1`` steps, less the best of ``repeats`` runs of one step.
    The first step of a run allocates and first touches its buffers and builds the first
    lists, once per run; it is left out so that the figure is the cost of a step (it
    weighs most with two threads: at N = 10 000 it is about 3 us per vehicle)."""

    def best(k: int) -> tuple[float, int]:
        wall, taken = math.inf, k
        for _ in range(repeats):
            traj = simulate_fleet(fleet, duration=k * fleet.time_step, until_all_arrived=False,
                                  record_every=k, progress=False, **options)
            wall = min(wall, traj.metrics["wall_time"])
            taken = traj.metrics["steps"]
        return wall, taken

    long, taken = best(steps + 1)
    short, _ = best(1)
    return (long - short) / (max(taken - 1, 1) * fleet.n)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--neighbours", type=float, default=10.0)
    parser.add_argument("--coordination", choices=("decentralized", "none"),
                        default="decentralized",
                        help="none: no vehicle terms (lists, contacts, separations still kept)")
    args = parser.parse_args()
    sizes = [1, 10, 100, 1000] if args.quick else [1, 10, 100, 1000, 10_000]
    repeats = 2 if args.quick else args.repeats
    threads = numba.config.NUMBA_NUM_THREADS
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"vector width {vector_width()}, numba {numba.__version__}, {threads} threads")
    simulate_fleet(lattice_fleet(8), duration=0.02, progress=False)  # compile
    simulate_fleet(lattice_fleet(8), duration=0.02, threads=2, progress=False)
    # The yardstick of this machine, now: the single-vehicle kernel's step on the paper's run.
    import dipolarnav as dn

    single = min(dn.simulate(dn.scenarios.paper(), duration=50.0, progress=False)
                 .metrics["wall_time"] / 5000 for _ in range(repeats))
    print(f"single vehicle, paper's run: {single * 1e9:.0f} ns per step (this machine, now)")
    rows = []
    for n in sizes:
        fleet = lattice_fleet(n, neighbours=args.neighbours).replace(
            coordination=args.coordination)
        steps = STEPS  # the same first second of flight for every N (the crossings begin)
        one = per_vehicle_step(fleet, steps, repeats, threads=1)
        two = per_vehicle_step(fleet, steps, repeats, threads=2) if threads >= 2 else math.nan
        traj = simulate_fleet(fleet, duration=0.01, progress=False)
        near = traj.metrics["conflicts"] * 2 / n if traj.metrics["conflicts"] is not None \
            else math.nan
        if n <= 300:
            ref_steps = max(2, min(20, 2000 // n))
            ref = per_vehicle_step(fleet, ref_steps, 1, engine="reference")
        else:
            ref = math.nan
        rows.append((n, near, one, two, ref))
        print(f"N = {n:>6}: {near:5.1f} neighbours within d_s, {one * 1e9:7.0f} ns per "
              f"vehicle-step on one thread ({one / single:4.2f} single-vehicle steps), "
              f"{two * 1e9:7.0f} on two ({one / two:4.2f}x), NumPy O(N^2) reference "
              f"{ref * 1e9:10.0f} ns ({ref / one:6.0f}x slower)", flush=True)
    base = rows[min(2, len(rows) - 1)][2]
    print("\ncost per vehicle-step against N = 100 (flat means linear total cost):")
    for n, _, one, _, _ in rows:
        print(f"  N = {n:>6}: {one / base:5.2f}")


if __name__ == "__main__":
    main()
