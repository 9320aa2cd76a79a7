"""Random valid worlds and free points shared by the property tests."""

from __future__ import annotations

import os

import numpy as np
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

from dipolarnav import DipolarController, DipolarField, Pose, Sphere, World
from dipolarnav.engines import _kernel
from dipolarnav.laws import law_code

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


def random_states(rng: np.random.Generator, field: DipolarField, n: int) -> np.ndarray:
    """``n`` states at free points; attitudes unwrapped on purpose (the law wraps its errors)."""
    P = free_points(rng, field.world, field.vehicle_radius, n)
    return np.concatenate([P, rng.uniform(-2 * np.pi, 2 * np.pi, (n, 3))], axis=1)


@st.composite
def controllers(draw, general_goal: bool | None = None):
    """A random valid world (0-5 obstacles), goal pose, k in [1, 6], eps in [0.01, 1], gains.

    Returns ``(controller, rng)``. ``general_goal``: a goal off the origin with a random
    attitude (True), the origin when it is free (False), or either, drawn (None).
    """
    R = draw(st.floats(2.0, 200.0))
    m = draw(st.integers(0, 5))
    k = draw(st.floats(1.0, 6.0))
    eps = draw(st.floats(0.01, 1.0))
    general = draw(st.booleans()) if general_goal is None else general_goal
    k_u = draw(st.floats(1e-4, 1.0))
    k_z = draw(st.floats(1.0, 1e5))
    k_phi = draw(st.tuples(*[st.floats(0.1, 10.0)] * 3))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    r = 0.02 * R * rng.uniform(0, 1)
    world = make_world(rng, R, m, r)
    if general:
        goal = Pose(free_points(rng, world, r, 1, min_clearance=0.05 * R)[0], rng.uniform(-np.pi, np.pi, 3))
    else:
        free = world.distances(np.zeros(3), r).min() > 0
        goal = Pose() if free else Pose(free_points(rng, world, r, 1, 0.05 * R)[0])
    field = DipolarField(world, goal, vehicle_radius=r, k=k, eps=eps)
    return DipolarController(field, k_u=k_u, k_z=k_z, k_phi=k_phi), rng


def pack(ctrl: DipolarController, time_step: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's arrays for a controller, laid out as ``_simulate._pack`` does for a Scenario."""
    f = ctrl.field
    return _kernel.pack(f.goal.position, f.normal, f.world.radius - f.vehicle_radius, f.k, f.eps,
                        ctrl.k_u, ctrl.k_z, ctrl.k_phi, f.world.centers, f.world.radii + f.vehicle_radius,
                        sliding_gain=0.1 / time_step, law=law_code(ctrl.law), max_speed=ctrl.max_speed,
                        max_rates=ctrl.max_rates, goal_bank=f.goal.attitude[0],
                        level_angle=ctrl.level_angle, k_l=ctrl.k_l,
                        approach_rate=ctrl.approach_rate)


def assert_matches_the_numpy_reference(scenario, n: int = 600) -> None:
    """The compiled closed loop (plain RK4, as with ``locate_switches=False``) against the same
    RK4 composed from DipolarField / DipolarController / state_derivative in NumPy, ``n``
    steps, to round-off."""
    import dipolarnav as dn
    from dipolarnav.engines._reference import reference_states

    ref = reference_states(scenario, n)
    traj = dn.simulate(scenario.replace(duration=n * scenario.time_step, position_tolerance=1e-9,
                                        stall_window=0.0), locate_switches=False)
    assert traj.states.shape == (n + 1, 6)
    scale = np.array([scenario.world.radius] * 3 + [1.0] * 3)
    assert np.all(np.abs(traj.states - ref) <= 1e-11 * scale + 1e-12)

#: The paper's law, for tests written against it: the scenario defaults arrive (``k =
#: "auto"``, a speed bound, ``k_l = 0.05``, the settling approach), the paper's law does not
#: (it collides, stalls and circles where a test wants it to).
PAPER_LAW = {"k": 4.0, "k_l": 0.0, "max_speed": None, "approach_rate": None}
