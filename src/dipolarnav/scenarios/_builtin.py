"""The built-in scenarios, re-exported by :mod:`dipolarnav.scenarios`."""

from __future__ import annotations

import math

from ..model._world import Pose, Sphere, World
from ._scenario import Scenario

__all__ = ["paper", "NAMES", "by_name"]


def paper() -> Scenario:
    r"""The paper's simulation (section V), completed where the paper is silent.

    Workspace radius 150, start :math:`\eta_0 = [-9, 90, 30, 0, \pi/4, -3\pi/2]`, goal at the
    origin with zero attitude (as in the paper). The paper does not give its three
    obstacles, gains, ``k``, ``eps``, vehicle radius or duration; these are the project's
    choices (docs/paper.md): obstacles at ``(-33, 91, 23)``, ``(-26, 8, 7)``
    and ``(-81, -67, -25)`` with radii 10, 7 and 19 (the first bends the path), ``r = 1``,
    ``k = 4``, ``eps = 0.1``, ``k_u = 5e-3``, ``k_z = 2e4``, ``k_phi = 8``.

    The gains differ from the reconstruction's check values (``k_u = 2e-3``, ``k_phi = 2``): with
    ``k_phi = 2`` the heading turns slowly through the perpendicular of ``grad V`` at high
    speed just after the start and the law chatters (a sliding mode on ``h . grad V = 0``),
    where fixed-step RK4 lets ``V`` rise by about 1e-5 per step; ``k_phi = 8`` turns through
    it cleanly, and ``k_u = 5e-3`` brings the vehicle within 1 unit of the goal in about
    175 s instead of about 370 s.
    """
    return Scenario(
        name="paper",
        description=("Roussos et al. 2008, section V: R = 150, three obstacles, "
                     "start [-9, 90, 30, 0, pi/4, -3pi/2]"),
        world=World(150.0, [
            Sphere((-33.0, 91.0, 23.0), 10.0),
            Sphere((-26.0, 8.0, 7.0), 7.0),
            Sphere((-81.0, -67.0, -25.0), 19.0),
        ]),
        start=Pose((-9.0, 90.0, 30.0), (0.0, math.pi / 4, -3 * math.pi / 2)),
        goal=Pose((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
        vehicle_radius=1.0,
        k=4.0,
        eps=0.1,
        k_u=5e-3,
        k_z=2e4,
        k_phi=(8.0, 8.0, 8.0),
        duration=250.0,
        time_step=0.01,
        position_tolerance=1.0,
        # The paper's law: no bound, no linear term, no settling approach (the defaults
        # that arrive in any world are not the paper's; docs/laws.md).
        max_speed=None,
        k_l=0.0,
        approach_rate=None,
    )


NAMES = {"paper": paper}


def by_name(name: str) -> Scenario:
    """A built-in scenario by name (``"paper"``)."""
    try:
        return NAMES[name]()
    except KeyError:
        raise KeyError(f"no built-in scenario {name!r} (known: {', '.join(NAMES)})") from None
