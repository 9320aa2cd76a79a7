"""The field's lane loops (:mod:`dipolarnav.engines._lanes`), the one implementation of the block
engine's and the fleet kernel's, against the per-point field of the per-run kernel
(:func:`dipolarnav.engines._kernel.static_terms`), bit for bit: obstacles grown when packed (the
block engine's) and grown by each lane's own radius (the fleet's)."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from dipolarnav.engines import _kernel, _lanes

LANES = _lanes.LANES
# A lane block of this test's own layout: other offsets than either engine's.
_X = 2 * LANES
_F = _X + 3 * LANES
_S = _F + _lanes.N_F * LANES
N_Z = _S + _lanes.N_S * LANES + LANES


@njit(cache=False)
def _in_lanes(n, Z, params, radii, obstacles, grow, out):
    for v in range(n):
        _lanes.lay_field(Z, v, params, radii[v], _F)
    _lanes.dipole_lanes(n, Z, _X, _F, _S)
    if grow:
        _lanes.obstacle_lanes(n, Z, obstacles, _X, _F, _S, True)
    else:
        _lanes.obstacle_lanes(n, Z, obstacles, _X, _F, _S, False)
    for v in range(n):
        x, y, z, dx, dy, dz, gamma, xn, H, b0, sx, sy, sz = _lanes.point_in_lane(Z, v, _X, _F,
                                                                                 _S)
        G = Z[_S + _lanes.S_G * LANES + v]
        G_exp = Z[_S + _lanes.S_GE * LANES + v]
        row = (dx, dy, dz, gamma, xn, H, G, G_exp, b0, sx, sy, sz)
        for j in range(12):
            out[v, j] = row[j]


@njit(cache=False)
def _per_point(points, params, radii, obstacles, grow, out):
    for v in range(points.shape[0]):
        dx, dy, dz, gamma, xn, H, G, G_exp, b0, sx, sy, sz = _kernel.static_terms(
            points[v, 0], points[v, 1], points[v, 2], params, obstacles,
            radii[v] if grow else -0.0)
        row = (dx, dy, dz, gamma, xn, H, G, float(G_exp), b0, sx, sy, sz)
        for j in range(12):
            out[v, j] = row[j]


@pytest.mark.parametrize("grow", [False, True])
@pytest.mark.parametrize("m", [0, 3, 60])
def test_the_lane_loops_are_the_per_point_field_bit_for_bit(grow, m):
    rng = np.random.default_rng(7 + m + 100 * grow)
    centres = rng.uniform(-60, 60, (m, 3))
    obstacles = np.c_[centres, rng.uniform(1.0, 3.0, m)]
    params, _ = _kernel.pack(rng.uniform(-5, 5, 3), (0.0, 0.6, 0.8), 145.0, 4.0, 0.1, 0.01,
                             1e3, (1.0, 1.5, 2.0), centres, obstacles[:, 3])
    n = LANES - 3  # a remainder after the vector loop
    # Each lane's own radius (the fleet's); without growing, NaN: the loop must not read it.
    radii = rng.uniform(0.1, 1.0, LANES) if grow else np.full(LANES, np.nan)
    points = []
    while len(points) < n:
        p = rng.uniform(-100, 100, 3)
        reach = obstacles[:, 3] + (radii[len(points)] if grow else 0.0)
        if (m == 0 or (np.linalg.norm(p - centres, axis=1) - reach).min() > 0.5) and \
                np.linalg.norm(p) < 140:
            points.append(p)
    points = np.array(points)
    Z = np.zeros(N_Z)
    Z[_X:_X + 3 * LANES].reshape(3, LANES)[:, :n] = points.T
    got = np.empty((n, 12))
    _in_lanes(n, Z, params, radii, obstacles, grow, got)
    want = np.empty((n, 12))
    _per_point(points, params, radii, obstacles, grow, want)
    assert np.isfinite(want).all()
    np.testing.assert_array_equal(got, want)
    assert not Z[_S + _lanes.S_FLAG * LANES:][:n].any()  # nothing odd in free space
    if m == 60:
        assert (got[:, 7] != 0.0).any()  # the product was renormalised
