"""How the compiled field kernel's cost grows with the number of obstacles.

Times ``_kernel.potential_gradient`` (V and its gradient) and ``_kernel.curvature_along``
(h^T Hess V h) per call, inside one compiled loop over 64 fixed random free points, for worlds
of m = 10 ... 10000 obstacles on a jittered grid in a workspace of radius 1e5. One pass over
the obstacles per call means the time per call grows like m: the last column divides each
row's gradient time by the previous row's of the same form (10x fewer obstacles); O(m^2) would
show ~100. Two forms are timed: "log" at coordinates 1e5, where B = H G beta0 overflows for
m >~ 30 and the kernel takes the log form (one logarithm of the running product, kept as a
mantissa and a power of two), and "direct", the same world
shrunk by the factor that puts the most points' B, and every running product G, inside
[1e-300, 1e300] (only those points are timed: few remain for m = 10000, where the running
product mostly leaves the range on the way). At m = 10 and coordinates 1e5 B is in range, so
there is no "log" row. curvature_along always takes logarithms.

Run: ``python benchmarks/scale.py`` (the first run compiles the kernel, about 10 s).
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from dipolarnav.engines import _kernel


def lattice(m: int, R: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``m`` disjoint obstacles (centres, radii) on a jittered cubic grid filling the workspace."""
    s = 0.85 * R * (4 * math.pi / 3 / m) ** (1 / 3) * 0.97
    n = int(0.85 * R / s) + 2
    axis = (np.arange(-n, n) + 0.5) * s
    centres = np.array(np.meshgrid(axis, axis, axis, indexing="ij")).reshape(3, -1).T
    centres = centres[np.argsort(np.linalg.norm(centres, axis=1), kind="stable")[:m]]
    centres = centres + rng.uniform(-0.1, 0.1, centres.shape) * s
    return centres, rng.uniform(0.05, 0.2, m) * s


@njit(cache=False)
def _gradient_loop(points, params, obstacles, repeats):
    acc = 0.0
    for _ in range(repeats):
        for j in range(points.shape[0]):
            V, gx, gy, gz = _kernel.potential_gradient(points[j, 0], points[j, 1], points[j, 2],
                                                        params, obstacles)
            acc += V + gx + gy + gz
    return acc


@njit(cache=False)
def _curvature_loop(points, params, obstacles, repeats):
    acc = 0.0
    for _ in range(repeats):
        for j in range(points.shape[0]):
            acc += _kernel.curvature_along(points[j, 0], points[j, 1], points[j, 2], 0.6, 0.0, 0.8,
                                           params, obstacles)
    return acc


def per_call(loop, points, params, obstacles, budget: float = 0.2) -> float:
    """Seconds per call: the best of 5 timed runs of about ``budget`` seconds each."""
    loop(points[:1], params, obstacles, 1)  # compile
    t = time.perf_counter()
    loop(points, params, obstacles, 1)
    repeats = max(1, int(budget / max(time.perf_counter() - t, 1e-9)))
    best = math.inf
    for _ in range(5):
        t = time.perf_counter()
        loop(points, params, obstacles, repeats)
        best = min(best, time.perf_counter() - t)
    return best / (repeats * len(points))


def free_points(rng, centres, radii, R, r, n):
    points = []
    while len(points) < n:
        p = rng.uniform(-0.9 * R, 0.9 * R, 3)
        if np.linalg.norm(p) < 0.9 * R and np.all(np.linalg.norm(p - centres, axis=1) > radii + r):
            points.append(p)
    return np.array(points)


def log_B(points, centres, radii, R, r, eps=0.1):
    """log(H G beta0) at each point (goal at the origin, n = x), or inf where the kernel's
    running product G = g_1 g_2 ... leaves [1e-300, 1e300] on the way (then it takes logarithms
    even if B ends in range)."""
    g = np.sum((points[:, None, :] - centres) ** 2, axis=-1) - (radii + r) ** 2
    partial = np.cumsum(np.log(g), axis=1)
    out = (np.log(eps + points[:, 0] ** 2) + partial[:, -1]
           + np.log((R - r) ** 2 - np.sum(points**2, axis=1)))
    return np.where(np.abs(partial).max(axis=1) < 690, out, np.inf)


def main() -> None:
    rng = np.random.default_rng(0)
    R, r, k = 1e5, 1.0, 4.0
    rows = []
    for m in (10, 100, 1000, 10000):
        centres, radii = lattice(m, R, rng)
        points = free_points(rng, centres, radii, R, r, 64)
        lb = log_B(points, centres, radii, R, r)
        scales = 10.0 ** np.linspace(-6, 0, 121)
        f = max(scales, key=lambda f: np.sum(np.abs(log_B(points * f, centres * f, radii * f, R * f,
                                                          r * f)) < 600))
        shrunk = log_B(points * f, centres * f, radii * f, R * f, r * f)
        inside = np.abs(shrunk) < 600
        for form, fs, P in (("log", 1.0, points[np.abs(lb) > 700]), ("direct", f, points[inside] * f)):
            if len(P) == 0:
                continue
            params, obstacles = _kernel.pack(np.zeros(3), (1.0, 0.0, 0.0), (R - r) * fs, k, 0.1,
                                             1.0, 1.0, (1.0, 1.0, 1.0), centres * fs, (radii + r) * fs)
            tg = per_call(_gradient_loop, P, params, obstacles)
            tc = per_call(_curvature_loop, P, params, obstacles)
            rows.append((m, form, len(P), tg, tc))
    print(f"{'m':>6} {'form':>6} {'points':>6} {'gradient [us]':>14} {'ns/obstacle':>12} "
          f"{'curvature [us]':>15} {'ns/obstacle':>12} {'t(m)/t(m/10)':>13}")
    prev = {}
    for m, form, n, tg, tc in rows:
        ratio = f"{tg / prev[form]:.1f}" if form in prev else ""
        prev[form] = tg
        print(f"{m:>6} {form:>6} {n:>6} {tg * 1e6:>14.3f} {tg / m * 1e9:>12.2f} {tc * 1e6:>15.3f} "
              f"{tc / m * 1e9:>12.2f} {ratio:>13}")


if __name__ == "__main__":
    import argparse

    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()  # --help
    main()
