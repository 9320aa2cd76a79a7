"""Small fleets shared by the fleet figure, viewer and animation tests (fast: reference engine)."""

from __future__ import annotations

import math

from _worlds import PAPER_LAW

from dipolarnav import Pose, Scenario, Sphere, Vehicle, World
from dipolarnav.fleet import antipodal


def mixed_fleet() -> Scenario:
    """Four vehicles, ignoring each other: 0 and 1 fly head-on into each other (a collision
    at about 3.3 s); 2 and 3, too fast for their clearance, leave through the boundary."""
    world = World(60.0, [Sphere((-25.0, 15.0, 0.0), 6.0)])
    east, west = (0.0, 0.0, math.pi / 2), (0.0, 0.0, -math.pi / 2)
    vehicles = [
        Vehicle(Pose((0.0, -12.0, 0.0), east), Pose((0.0, 20.0, 0.0), east)),
        Vehicle(Pose((0.0, 12.0, 0.0), west), Pose((0.0, -20.0, 0.0), west)),
        Vehicle(Pose((55.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
                     Pose((20.0, 0.0, -20.0), (0.0, 0.0, math.pi)), k_u=0.05, k_z=2e5),
        Vehicle(Pose((-25.0, 5.0, 0.0), east), Pose((-25.0, 30.0, 0.0), east),
                     k_u=0.05, k_z=2e5),
    ]
    return Scenario(world, vehicles, coordination="none", duration=3.5,
                         sensing_radius=10.0, name="mixed", **PAPER_LAW)


def swap_fleet(n: int = 4, duration: float = 2.0, **kw) -> Scenario:
    """An antipodal swap on a sphere of radius 30 (decentralized), cut short."""
    return antipodal(n, 30.0, duration=duration, name=f"swap-{n}", **kw)


def straight_fleet(n: int, samples: int, rho: float = 60.0):
    """A synthetic fleet's Trajectory of ``n`` vehicles flying straight from their starts to
    their goals (an antipodal swap on a ring spiral) in ``samples`` samples, every array and
    metric filled as :func:`~dipolarnav.fleet.simulate_fleet` fills them: big enough to size
    the viewer and the animation without simulating (only geometry is meant)."""
    import numpy as np
    from scipy.spatial import cKDTree

    from dipolarnav import Status, Trajectory

    sc = antipodal(n, rho, sensing_radius=3.0, name=f"straight-{n}")
    t = np.linspace(0.0, 10.0, samples)
    s = (t / t[-1])[:, None, None]
    starts = np.array([v.start.state for v in sc.vehicles])
    goals = np.array([v.goal.state for v in sc.vehicles])
    # A slight twist so that the vehicles do not all meet at the centre.
    states = (1 - s) * starts + s * goals
    states[..., 2] += 5.0 * np.sin(np.pi * s[..., 0]) * np.linspace(-1, 1, n)[None, :]
    separation = np.empty(samples)
    pair = np.empty((samples, 2), dtype=int)
    for k in range(samples):
        d, j = cKDTree(states[k, :, :3]).query(states[k, :, :3], k=2)
        i = int(np.argmin(d[:, 1]))
        separation[k] = d[i, 1] - 2.0
        pair[k] = sorted((i, int(j[i, 1])))
    k = int(np.argmin(separation))
    vehicles = tuple({"status": "reached", "contact": None, "time_to_goal": 10.0,
                      "end_time": None} for _ in range(n))
    metrics = {"n": n, "outcome": "all_reached", "message": "synthetic", "reached": n,
               "min_separation": float(separation[k]), "min_separation_pair": pair[k].tolist(),
               "min_separation_time": float(t[k]), "collisions": [], "n_collisions": 0,
               "conflicts": 0}
    return Trajectory(t=t, states=states, commands=np.zeros((samples, n, 4)),
                           potential=np.zeros((samples, n)), active=np.ones((samples, n), bool),
                           separation=separation, separation_pair=pair,
                           status=(Status.REACHED,) * n, vehicles=vehicles, metrics=metrics,
                           scenario=sc)
