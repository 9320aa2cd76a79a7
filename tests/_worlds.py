"""Random valid worlds and free points shared by the property tests."""

from __future__ import annotations

import os

import numpy as np
from hypothesis import HealthCheck, settings

from dipolarnav import Sphere, World

EPS = np.finfo(float).eps
#: Hypothesis settings of the property tests; DIPOLARNAV_HYPOTHESIS_EXAMPLES raises the count.
HYPOTHESIS = settings(max_examples=int(os.environ.get("DIPOLARNAV_HYPOTHESIS_EXAMPLES", 40)),
                      deadline=None, suppress_health_check=[HealthCheck.too_slow])


def unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def make_world(rng: np.random.Generator, R: float, m: int, r: float, room: float = 0.05,
               keep_origin_free: bool = False) -> World:
    """``m`` disjoint obstacles inside a workspace of radius ``R``, by rejection.

    Every candidate must pass ``World.validate`` for a vehicle ``room * R`` larger than
    ``r``, so that free space is not a thin shell anywhere; optionally the origin keeps a
    clearance of ``room * R`` (for a goal there).
    """
    obstacles: list[Sphere] = []
    for _ in range(2000):
        if len(obstacles) == m:
            break
        ri = rng.uniform(0.04, 0.2) * R
        reach = R - ri - 2 * r - 2 * room * R
        if reach <= 0:
            continue
        c = unit(rng) * reach * rng.uniform(0, 1) ** (1 / 3)
        if keep_origin_free and np.linalg.norm(c) - ri - r <= room * R:
            continue
        candidate = [*obstacles, Sphere(c, ri)]
        if not World(R, candidate).validate(r + room * R):
            obstacles = candidate
    world = World(R, obstacles)
    assert world.validate(r) == []
    return world


def free_points(rng: np.random.Generator, world: World, r: float, n: int,
                min_clearance: float = 0.0) -> np.ndarray:
    """``n`` points uniform in the workspace ball with clearance above ``min_clearance``."""
    out = []
    while len(out) < n:
        p = unit(rng) * (world.radius - r) * rng.uniform(0, 1) ** (1 / 3)
        if world.distances(p, r).min() > min_clearance:
            out.append(p)
    return np.array(out)
