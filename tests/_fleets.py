"""Small fleets shared by the fleet figure, viewer and animation tests (fast: reference engine)."""

from __future__ import annotations

import math

from dipolarnav import Pose, Sphere, World
from dipolarnav.fleet import FleetScenario, FleetVehicle, antipodal


def mixed_fleet() -> FleetScenario:
    """Four vehicles, ignoring each other: 0 and 1 fly head-on into each other (a collision
    at about 3.3 s); 2 and 3, too fast for their clearance, leave through the boundary."""
    world = World(60.0, [Sphere((-25.0, 15.0, 0.0), 6.0)])
    east, west = (0.0, 0.0, math.pi / 2), (0.0, 0.0, -math.pi / 2)
    vehicles = [
        FleetVehicle(Pose((0.0, -12.0, 0.0), east), Pose((0.0, 20.0, 0.0), east)),
        FleetVehicle(Pose((0.0, 12.0, 0.0), west), Pose((0.0, -20.0, 0.0), west)),
        FleetVehicle(Pose((55.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
                     Pose((20.0, 0.0, -20.0), (0.0, 0.0, math.pi)), k_u=0.05, k_z=2e5),
        FleetVehicle(Pose((-25.0, 5.0, 0.0), east), Pose((-25.0, 30.0, 0.0), east),
                     k_u=0.05, k_z=2e5),
    ]
    return FleetScenario(world, vehicles, coordination="none", duration=3.5,
                         sensing_radius=10.0, name="mixed")


def swap_fleet(n: int = 4, duration: float = 2.0, **kw) -> FleetScenario:
    """An antipodal swap on a sphere of radius 30 (decentralized), cut short."""
    return antipodal(n, 30.0, duration=duration, name=f"swap-{n}", **kw)
