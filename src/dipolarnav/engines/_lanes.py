"""The field's lane loops: one implementation for the block engine's lanes and the fleet's.

A *lane block* is one flat array ``Z`` of rows of :data:`LANES` doubles, a vehicle a lane
(:mod:`dipolarnav.engines._block`: 64 vehicles of one scenario; :mod:`dipolarnav.engines._fleet_kernel`:
64 vehicles of a fleet, each with its own goal and radius). The field's constants are laid
into rows of every lane (:func:`lay_field`: the block engine once per block, its scenario's in
every lane; the fleet each vehicle's own at each stage), so that the same loops serve both:
:func:`dipole_lanes` (the dipole's term of ``S = grad B / B`` and the empty product),
:func:`obstacle_lanes` (the obstacles' factors and terms) and :func:`point_in_lane` (the goal's
and the boundary's terms at a lane's point, the start of each engine's last loop: the block
engine's direct and log forms, the fleet's vehicle terms and direct form).

Each takes the offsets of its rows in ``Z``: ``X`` the position's x row (y and z one and two
rows on), ``F`` the first of the constants' rows (``F_*`` rows on), ``S`` the first of the
sums' rows (``S_*`` rows on). They are inlined into the callers, which pass their layouts'
constants, so that LLVM sees constant offsets and vectorises without alias checks (as
:func:`dipolarnav.laws._vector.rates_in_lanes`). The per-point formulas are
:mod:`dipolarnav.engines._kernel`'s (:func:`~dipolarnav.engines._kernel.goal_terms`,
:func:`~dipolarnav.engines._kernel.obstacle_term`, :func:`~dipolarnav.engines._kernel.boundary_term`):
the same operations in the same order, so the same bits in both engines.
"""

from __future__ import annotations

from .._jit import inlined
from ._kernel import boundary_term, goal_terms, obstacle_term

#: Lanes of a block: the vehicles whose field is computed together (a multiple of every
#: vector width).
LANES = 64

#: The constants' rows, from ``F``: the goal's position, the dipole's normal, ``R - r``,
#: ``k``, ``eps``, ``w``, ``BIG**(1/k)`` and the radius the obstacles are grown by.
F_QX, F_QY, F_QZ, F_NX, F_NY, F_NZ, F_RI, F_KK, F_EPS, F_WD, F_BIG_ROOT, F_RADIUS = range(12)
N_F = 12

#: The sums' rows, from ``S``: ``S = grad B / B``, the product ``G * 2**GE`` and the flag of
#: the lanes that leave the lane loops' ranges.
S_SX, S_SY, S_SZ, S_G, S_GE, S_FLAG = range(6)
N_S = 6


@inlined
def lay_field(Z, v, params, radius, F):
    """The field's constants of lane ``v`` from the packed parameters ``params`` and the
    radius the obstacles are grown by (``-0.0`` where they were grown when packed: it adds
    nothing to any radius)."""
    Z[F + F_QX * LANES + v] = params[0]
    Z[F + F_QY * LANES + v] = params[1]
    Z[F + F_QZ * LANES + v] = params[2]
    Z[F + F_NX * LANES + v] = params[3]
    Z[F + F_NY * LANES + v] = params[4]
    Z[F + F_NZ * LANES + v] = params[5]
    Z[F + F_RI * LANES + v] = params[6]
    Z[F + F_KK * LANES + v] = params[7]
    Z[F + F_EPS * LANES + v] = params[8]
    Z[F + F_BIG_ROOT * LANES + v] = params[14]
    Z[F + F_WD * LANES + v] = params[17]
    Z[F + F_RADIUS * LANES + v] = radius


@inlined
def dipole_lanes(n, Z, X, F, S):
    """The dipole's term of ``S = grad B / B`` and the empty product, in lanes ``0 .. n - 1``."""
    for v in range(n):
        dx = Z[X + v] - Z[F + F_QX * LANES + v]
        dy = Z[X + LANES + v] - Z[F + F_QY * LANES + v]
        dz = Z[X + 2 * LANES + v] - Z[F + F_QZ * LANES + v]
        nx = Z[F + F_NX * LANES + v]
        ny = Z[F + F_NY * LANES + v]
        nz = Z[F + F_NZ * LANES + v]
        _, _, f = goal_terms(dx, dy, dz, nx, ny, nz, Z[F + F_EPS * LANES + v],
                             Z[F + F_WD * LANES + v])
        Z[S + S_SX * LANES + v] = f * nx
        Z[S + S_SY * LANES + v] = f * ny
        Z[S + S_SZ * LANES + v] = f * nz
        Z[S + S_G * LANES + v] = 1.0
        Z[S + S_GE * LANES + v] = 0.0


@inlined
def obstacle_lanes(n, Z, obstacles, X, F, S, grow):
    """Every obstacle's factor into the product and its term into ``S``, in lanes
    ``0 .. n - 1``, renormalising the product as
    :func:`dipolarnav.engines._kernel.potential_gradient` does (a branch-free ``frexp``);
    the flag set where that cannot be followed (a factor <= 0: outside free space; a product
    that left the normal range): such a lane is taken again one vehicle at a time.

    ``grow`` (a constant of the caller's): the radii are grown by each lane's ``F_RADIUS``
    (the fleet's); else they were grown when packed (the block engine's), and the loop reads
    no radius row (with it, the block engine's held-mode step with 63 obstacles was 2.6%
    slower, median of 15 pairs in alternation; without it, as fast as before)."""
    for o in range(obstacles.shape[0]):
        ox = obstacles[o, 0]
        oy = obstacles[o, 1]
        oz = obstacles[o, 2]
        rho = obstacles[o, 3]
        for v in range(n):
            rr = rho + Z[F + F_RADIUS * LANES + v] if grow else rho
            G, G_exp, odd, sx, sy, sz = obstacle_term(
                Z[X + v] - ox, Z[X + LANES + v] - oy, Z[X + 2 * LANES + v] - oz, rr,
                Z[S + S_G * LANES + v], Z[S + S_GE * LANES + v], Z[S + S_SX * LANES + v],
                Z[S + S_SY * LANES + v], Z[S + S_SZ * LANES + v])
            Z[S + S_G * LANES + v] = G
            Z[S + S_GE * LANES + v] = G_exp
            Z[S + S_FLAG * LANES + v] = 1.0 if odd else Z[S + S_FLAG * LANES + v]
            Z[S + S_SX * LANES + v] = sx
            Z[S + S_SY * LANES + v] = sy
            Z[S + S_SZ * LANES + v] = sz


@inlined
def point_in_lane(Z, v, X, F, S):
    """``(x, y, z, dx, dy, dz, gamma, xn, H, b0, sx, sy, sz)`` at lane ``v``'s point: its
    position, its offset from the goal and ``gamma = |p - p_d|^2``, the dipole's ``xn`` and
    ``H``, the boundary's factor ``b0`` and ``S`` with the boundary's term."""
    x = Z[X + v]
    y = Z[X + LANES + v]
    z = Z[X + 2 * LANES + v]
    dx = x - Z[F + F_QX * LANES + v]
    dy = y - Z[F + F_QY * LANES + v]
    dz = z - Z[F + F_QZ * LANES + v]
    gamma = dx * dx + dy * dy + dz * dz
    xn, H, _ = goal_terms(dx, dy, dz, Z[F + F_NX * LANES + v], Z[F + F_NY * LANES + v],
                          Z[F + F_NZ * LANES + v], Z[F + F_EPS * LANES + v],
                          Z[F + F_WD * LANES + v])
    b0, sx, sy, sz = boundary_term(x, y, z, Z[F + F_RI * LANES + v], Z[S + S_SX * LANES + v],
                                   Z[S + S_SY * LANES + v], Z[S + S_SZ * LANES + v])
    return x, y, z, dx, dy, dz, gamma, xn, H, b0, sx, sy, sz
