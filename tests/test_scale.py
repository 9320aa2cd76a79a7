"""The field at scale, against a high-precision reference.

Worlds of up to 1000 obstacles, coordinates up to 1e5 and large ``k``, where the product
``B = H G beta0`` (and ``gamma**k``) over- or underflows double precision by thousands of
orders of magnitude: both implementations (``DipolarField``, log form; ``_kernel``, direct
products with a log-form fallback) must stay finite, keep ``V`` in ``[0, 1]``, and agree with
:class:`Reference`, which evaluates the SPEC's definition in mpmath at 50 digits (its exponent
range is unbounded) and differentiates it numerically (``mp.diff``), independently of our
formulas for the gradient and the Hessian.

Tolerances: relative, ``TOL_*`` (the measured worst errors are in their comments) plus a
multiple of eps times the conditioning of the factors ``g_i`` and ``beta0`` (large within
~1e-12 of a surface, where no double-precision evaluation does better). Where the reference is
below double precision's normal range (``V ~ 1e-2400`` in world A for ``k = 4``) the
implementations must be within ``FLOOR`` of it: zero or subnormal. ``pytest -s`` prints the
worst errors per world. The kernel's O(m) cost is measured by ``benchmarks/scale.py``, not
here (timings in a test suite are flaky).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from _worlds import HYPOTHESIS, unit
from hypothesis import given
from hypothesis import strategies as st
from mpmath import mp, mpf

from dipolarnav import DipolarField, Pose, Sphere, World
from dipolarnav.engines import _kernel

#: Relative tolerances against the reference at well-conditioned points. The worst errors
#: measured over this file's worlds (either implementation) are in the comments.
TOL_V = 1e-11  # measured 1.1e-12 (kernel, world A, k = 40: its log B ~ 2e4 is summed in order)
TOL_GRAD = 1e-10  # measured 1.5e-11 (kernel, world A, k = 1000); |grad V|-relative, in norm
TOL_CURV = 1e-10  # measured 1.8e-11 (kernel, world A, k = 1000); relative to Reference's scale
#: On top, multiples of eps times the factors' condition (see factor_condition and check_field):
#: near a surface no double-precision algorithm does better. Measured at most 2.8.
COND_V = 16.0
COND_GRAD = 16.0
COND_CURV = 16.0
EPS = float(np.finfo(float).eps)
#: Below this the reference is not representable with full precision in double (normal range
#: ends at 2.2e-308); agreement is then checked absolutely.
FLOOR = 1e-300


# -- reference -------------------------------------------------------------------------------


class Reference:
    """``V``, ``grad V`` and ``h^T Hess V h`` in mpmath from the definition alone.

    ``V = gamma / (gamma^k + B)^(1/k) = (1 + B / gamma^k)^(-1/k) = exp(-f / k)`` with
    ``f = log1p(B / gamma^k)`` and ``B = H G beta0`` formed as a plain product (no logarithms,
    no scaling). Derivatives come from ``mp.diff`` of ``f`` along lines ``p + t u``, on which every
    factor is an exact quadratic in ``t``: ``grad V = -(V / k) grad f`` and
    ``d^2 V / dt^2 = V ((f' / k)^2 - f'' / k)``. Differentiating ``f`` rather than ``V`` keeps the
    differences well scaled where ``V = 1 - 1e-1000``. Inputs are the doubles the implementations
    see, converted exactly; ``r + r_i`` and ``R - r`` are formed in mpmath.
    """

    def __init__(self, field: DipolarField, dps: int = 50):
        self.dps = dps
        r = mpf(field.vehicle_radius)
        with mp.workdps(dps):
            self.centres = [[mpf(float(x)) for x in o.center] for o in field.world.obstacles]
            self.grown_sq = [(mpf(o.radius) + r) ** 2 for o in field.world.obstacles]
            self.inner_sq = (mpf(field.world.radius) - r) ** 2
            self.k = mpf(field.k)
            self.eps = mpf(field.eps)
            self.goal = [mpf(float(x)) for x in field.goal.position]
            self.normal = [mpf(float(x)) for x in field.normal]

    def evaluate(self, p: np.ndarray, h: np.ndarray):
        """``(V, grad V, h^T Hess V h, curvature scale, free)`` as mpf.

        The curvature scale is ``V ((f' / k)^2 + |f''| / k)``, the size of the two terms whose
        difference the curvature is (it may pass through zero); ``free``: every factor of B and
        ``gamma`` positive.
        """
        with mp.workdps(self.dps):
            P = [mpf(float(x)) for x in p]
            E = [(P[0] - c[0], P[1] - c[1], P[2] - c[2]) for c in self.centres]
            g0 = [e[0] * e[0] + e[1] * e[1] + e[2] * e[2] - s for e, s in zip(E, self.grown_sq, strict=True)]
            d = [P[j] - self.goal[j] for j in range(3)]
            gamma0 = d[0] ** 2 + d[1] ** 2 + d[2] ** 2
            xn0 = sum(self.normal[j] * d[j] for j in range(3))
            beta0 = self.inner_sq - (P[0] ** 2 + P[1] ** 2 + P[2] ** 2)
            k, eps = self.k, self.eps
            free = min([*g0, beta0]) > 0 and gamma0 > 0

            def along(U):
                """f(t) on the line p + t U; each factor a + b t + c t^2 exactly."""
                uu = U[0] ** 2 + U[1] ** 2 + U[2] ** 2
                g1 = [2 * (e[0] * U[0] + e[1] * U[1] + e[2] * U[2]) for e in E]
                gamma1 = 2 * sum(d[j] * U[j] for j in range(3))
                xn1 = sum(self.normal[j] * U[j] for j in range(3))
                beta1 = -2 * sum(P[j] * U[j] for j in range(3))

                def f(t):
                    t2 = t * t * uu
                    G = mpf(1)
                    for a, b in zip(g0, g1, strict=True):
                        G *= a + t * b + t2
                    xn = xn0 + t * xn1
                    B = (eps + xn * xn) * G * (beta0 + t * beta1 - t2)
                    return mp.log1p(B / (gamma0 + t * gamma1 + t2) ** k)

                return f

            # The step: 2^-(prec + 10) of the shortest length on which a factor changes (the
            # distance to the goal or f / |grad f| for a factor f), so that it resolves f there.
            lengths = [g / (2 * mp.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2))
                       for g, e in zip(g0, E, strict=True)]
            ell = min([mp.sqrt(gamma0), beta0 / (2 * mp.sqrt(sum(x * x for x in P)) + mp.sqrt(self.inner_sq)),
                       *lengths])
            step = ell * mpf(2) ** -(mp.prec + 10)
            f0, f1, f2 = mp.diffs(along([mpf(float(x)) for x in h]), 0, 2, h=step)
            V = mp.exp(-f0 / k)
            axes = ([mpf(1), 0, 0], [0, mpf(1), 0], [0, 0, mpf(1)])
            grad = [-V / k * mp.diff(along(u), 0, h=step) for u in axes]
            return V, grad, V * ((f1 / k) ** 2 - f2 / k), V * ((f1 / k) ** 2 + abs(f2) / k), free


# -- worlds and points -----------------------------------------------------------------------


def lattice_world(rng: np.random.Generator, R: float, m: int, r: float,
                  radii: tuple[float, float] = (0.05, 0.2)) -> tuple[World, float]:
    """``m`` disjoint obstacles on a jittered cubic grid filling the workspace; ``(world, spacing)``.

    The cell centres nearest the origin, jittered by up to 0.1 spacing per axis, with radii in
    ``radii`` (fractions of the spacing): centres at least 0.65 spacing apart, so every gap is at
    least 0.25 spacing. The grid's vertices (integer multiples of the spacing) are at least
    0.49 spacing from every obstacle: free goals. Linear in ``m`` (no rejection sampling).
    """
    s = 0.85 * R * (4 * math.pi / 3 / m) ** (1 / 3)
    while True:  # shrink the grid until the m cells nearest the origin fit, with the jitter
        n = int(R / s) + 2
        axis = (np.arange(-n, n) + 0.5) * s
        centres = np.array(np.meshgrid(axis, axis, axis, indexing="ij")).reshape(3, -1).T
        centres = centres[np.argsort(np.linalg.norm(centres, axis=1), kind="stable")[:m]]
        if np.linalg.norm(centres[-1]) + 0.4 * s + 2 * r < R:
            break
        s *= 0.95
    centres = centres + rng.uniform(-0.1, 0.1, centres.shape) * s
    rad = rng.uniform(*radii, m) * s
    assert np.all(np.linalg.norm(centres, axis=1) + rad + 2 * r < R) and 2 * r < 0.25 * s
    assert radii[1] <= 0.2
    return World(R, [Sphere(c, q) for c, q in zip(centres, rad, strict=True)]), s


def sample_points(rng: np.random.Generator, field: DipolarField, n_each: int,
                  goal_decades: tuple[float, float], spacing: float) -> dict[str, np.ndarray]:
    """Free points by kind: uniform in the workspace, within 1e-1 .. 1e-12 (relative) of an
    obstacle surface or the boundary, at distances ``spacing * 10**-u`` from the goal for ``u``
    in ``goal_decades``, and far from the goal (beyond the workspace's centre from it)."""
    world, r = field.world, field.vehicle_radius
    centres, grown = world.centers, world.radii + r
    inner = world.radius - r
    goal = field.goal.position

    def free(p):
        return bool(world.distances(p, r).min() > 0)

    def kind(make):
        out = []
        while len(out) < n_each:
            p = make()
            if free(p):
                out.append(p)
        return np.array(out)

    def uniform():
        return unit(rng) * inner * rng.uniform(0, 1) ** (1 / 3)

    def near_surface():
        i = rng.integers(len(centres))
        return centres[i] + grown[i] * (1 + 10 ** -rng.uniform(1, 12)) * unit(rng)

    def near_boundary():
        return inner * (1 - 10 ** -rng.uniform(1, 12)) * unit(rng)

    def near_goal():
        return goal + spacing * 10 ** -rng.uniform(*goal_decades) * unit(rng)

    def far():
        away = -goal / np.linalg.norm(goal) if np.linalg.norm(goal) > 0 else unit(rng)
        return inner * rng.uniform(0.5, 0.999) * unit_near(away)

    def unit_near(v):
        w = v + 0.3 * unit(rng)
        return w / np.linalg.norm(w)

    points = {"uniform": kind(uniform), "near goal": kind(near_goal), "far": kind(far),
              "near boundary": kind(near_boundary)}
    if len(centres):
        points["near surface"] = kind(near_surface)
    return points


# -- comparison ------------------------------------------------------------------------------


def factor_condition(field: DipolarField, p: np.ndarray) -> float:
    """The largest condition number of the factors of B at ``p`` in double precision.

    ``g_i = |p - c_i|^2 - (r + r_i)^2`` is a difference: computed from doubles (and from the
    double ``r + r_i``) it carries a relative error up to ~eps (|p - c_i|^2 + (r + r_i)^2) / g_i,
    whatever the algorithm, and so does ``beta0``. Near a surface that is ~1 / clearance.
    """
    r = field.vehicle_radius
    e2 = np.sum((p - field.world.centers) ** 2, axis=1)
    grown2 = (field.world.radii + r) ** 2
    inner2 = (field.world.radius - r) ** 2
    kappa = [*(e2 + grown2) / (e2 - grown2), (inner2 + p @ p) / (inner2 - p @ p)]
    return float(max(kappa))


@dataclass
class Errors:
    """The worst errors of one implementation: relative, over the well-conditioned points
    (factor condition below 1e4), and relative to the allowed error, over all points."""

    V: float = 0.0
    grad: float = 0.0
    curv: float = 0.0
    worst_share: float = 0.0  # max of error / allowed error
    per_condition: float = 0.0  # max of error / (eps * condition) where ill-conditioned (V: times k)
    checked: int = 0

    def update(self, which: str, err: float, allowed: float, conditioned: bool, cond_term: float) -> None:
        if conditioned:
            setattr(self, which, max(getattr(self, which), err))
        else:
            self.per_condition = max(self.per_condition, err / cond_term)
        self.worst_share = max(self.worst_share, err / allowed)


def relative(value, ref, scale) -> float:
    """|value - ref| / scale, or 0 if it is within FLOOR (both below double's normal range)."""
    diff = abs(mpf(value) - ref) if np.ndim(value) == 0 else mp.sqrt(
        sum((mpf(float(a)) - b) ** 2 for a, b in zip(value, ref, strict=True)))
    if diff <= FLOOR:
        return 0.0
    return float(diff / scale) if scale > 0 else math.inf


def kernel_values(points, hs, params, obstacles):
    """The kernel's (V, grad V, h^T Hess V h) at each point, as arrays like the field's."""
    out = np.array([(*_kernel.potential_gradient(p[0], p[1], p[2], params, obstacles),
                     _kernel.curvature_along(p[0], p[1], p[2], h[0], h[1], h[2], params, obstacles))
                    for p, h in zip(points, hs, strict=True)])
    return out[:, 0], out[:, 1:4], out[:, 4]


def check_field(field: DipolarField, points: np.ndarray, rng: np.random.Generator,
                reference: Reference | None = None) -> dict[str, Errors]:
    """Evaluate both implementations at ``points`` (random unit h each), assert finite values,
    V in [0, 1] and agreement with the reference; return the worst errors.

    Allowed relative errors: ``TOL_*`` plus the factors' conditioning (:func:`factor_condition`)
    times eps times ``COND_*``; V depends on log B, so its share is divided by k.
    """
    reference = reference or Reference(field)
    params, obstacles = _kernel.pack(field.goal.position, field.normal,
                                     field.world.radius - field.vehicle_radius, field.k, field.eps,
                                     1.0, 1.0, (1.0, 1.0, 1.0), field.world.centers,
                                     field.world.radii + field.vehicle_radius)
    hs = np.array([unit(rng) for _ in points])
    with np.errstate(over="ignore", under="ignore"):
        ours = {
            "field": (field.value(points), field.gradient(points),
                      np.einsum("ni,nij,nj->n", hs, field.hessian(points), hs)),
            "kernel": kernel_values(points, hs, params, obstacles),
        }
    errors = {name: Errors() for name in ours}
    for name, (V, G, C) in ours.items():
        assert np.all(np.isfinite(V)) and np.all(np.isfinite(G)) and np.all(np.isfinite(C)), name
        assert np.all((V >= 0) & (V <= 1)), name
    for j, (p, h) in enumerate(zip(points, hs, strict=True)):
        V_ref, grad_ref, curv_ref, c_scale, free = reference.evaluate(p, h)
        assert free, p
        norm_grad = mp.sqrt(sum(x * x for x in grad_ref))
        kappa = EPS * factor_condition(field, p)
        for name, (V, G, C) in ours.items():
            e = errors[name]
            checks = (("V", relative(V[j], V_ref, V_ref), TOL_V, COND_V, kappa / field.k),
                      ("grad", relative(G[j], grad_ref, norm_grad), TOL_GRAD, COND_GRAD, kappa),
                      ("curv", relative(C[j], curv_ref, c_scale), TOL_CURV, COND_CURV, kappa))
            for which, err, tol, cond, cond_term in checks:
                allowed = tol + cond * cond_term
                assert err <= allowed, (name, which, p.tolist(), err, allowed)
                e.update(which, err, allowed, kappa < 1e4 * EPS, cond_term)
            e.checked += 1
    return errors


def assert_within(errors: dict[str, Errors]) -> None:
    """Check that every point was compared; print the worst errors (shown with ``pytest -s``)."""
    for name, e in errors.items():
        print(f"{name:>6}: {e.checked} points; worst relative error where well-conditioned: "
              f"V {e.V:.1e}, grad {e.grad:.1e}, curvature {e.curv:.1e}; "
              f"worst error / allowed {e.worst_share:.2g}; where ill-conditioned, worst error / "
              f"(eps condition) {e.per_condition:.2g}")
        assert e.checked > 0


# -- worlds ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def world_a():
    """1000 obstacles in a workspace of radius 1e5: log B ~ 2e4 (B ~ 1e9700)."""
    rng = np.random.default_rng(100)
    world, s = lattice_world(rng, 1e5, 1000, r=10.0)
    return world, s


@pytest.mark.parametrize("k", [4.0, 40.0, 1000.0])
def test_world_a_1000_obstacles_at_1e5(world_a, k):
    """k = 4: V ~ 1e-2400 everywhere (both must give 0 or subnormal, never NaN); k = 40: V ~ 1e-236;
    k = 1000: V spans (0, 1). The goal is a grid vertex at ~4e4 with a general heading."""
    world, s = world_a
    goal = Pose(np.array([3.0, -2.0, 1.0]) * s, (0.3, -0.2, 0.5))
    field = DipolarField(world, goal, vehicle_radius=10.0, k=k, eps=0.1)
    rng = np.random.default_rng(int(k))
    # Near the goal down to 1e-9 spacing (~1e-5, a few hundred ulps of the goal's coordinates).
    pts = sample_points(rng, field, 3, (0.5, 9.0), s)
    P = np.concatenate(list(pts.values()))
    errors = check_field(field, P, rng)
    assert_within(errors)
    assert all(e.checked == len(P) for e in errors.values())
    if k == 4.0:
        assert np.all(field.value(P) < 1e-300)


def test_world_b_underflowing_product():
    """1000 small obstacles in a workspace of radius 0.5: B ~ 1e-1000 at the goal, so V = 1 - tiny
    except within ~1e-130 of the goal (where gamma^k ~ B); points down there too."""
    rng = np.random.default_rng(200)
    world, s = lattice_world(rng, 0.5, 1000, r=1e-4, radii=(0.02, 0.08))
    field = DipolarField(world, Pose((0.0, 0.0, 0.0), (0.1, 0.4, -0.3)), vehicle_radius=1e-4, k=4.0,
                         eps=0.1)
    pts = sample_points(rng, field, 3, (0.5, 10.0), s)
    # The transition shell gamma^k ~ B: |p - p_d| = B(p_d)^(1/2k) (here ~1e-130), and around it.
    ref = Reference(field)
    V0 = ref.evaluate(np.array([1e-200, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))[0]
    # V(rho) = rho^2 B^(-1/k) near the goal: B^(1/2k) = rho / sqrt(V).
    rho_t = float(1e-200 / mp.sqrt(V0))
    assert 1e-200 < rho_t < 1e-60
    shell = np.array([rho_t * 10 ** rng.uniform(-1.5, 1.5) * unit(rng) for _ in range(6)])
    P = np.concatenate([*pts.values(), shell])
    errors = check_field(field, P, rng, ref)
    assert_within(errors)
    V = field.value(shell)
    assert np.any((V > 1e-3) & (V < 0.999))  # the shell samples the transition


@pytest.mark.parametrize(("m", "k"), [(10, 40.0), (100, 64.5)])
def test_world_c_large_k_at_1e5(m, k):
    """gamma^k overflows (gamma > 1e300^(1/k) ~ 3e7 for k = 40) in most of the workspace: with 10
    obstacles B ~ 1e115 is in range and V = 1 - 1e-250 far away (its gradient ~1e-250 still
    representable), with 100 both overflow (V ~ 1e-6). Points on both sides of the kernel's switch."""
    rng = np.random.default_rng(300 + m)
    world, s = lattice_world(rng, 1e5, m, r=1.0)
    field = DipolarField(world, Pose(np.array([1.0, 0.0, -1.0]) * s, (0.0, 0.7, 2.0)),
                         vehicle_radius=1.0, k=k, eps=0.1)
    pts = sample_points(rng, field, 4, (0.5, 9.0), s)
    P = np.concatenate(list(pts.values()))
    gamma = np.sum((P - field.goal.position) ** 2, axis=1)
    assert np.any(gamma < 1e300 ** (1 / k)) and np.any(gamma > 1e300 ** (1 / k))
    assert_within(check_field(field, P, rng))


def test_subnormal_running_product():
    """Regression (kernel): a cluster of 100 small obstacles (radius 0.03) in a workspace of radius
    1e12. Along a ray out of the cluster G = g_1 g_2 ... falls through the subnormal range
    (1e-323 .. 2.2e-308, few digits left) while H beta0 ~ 1e23 lifts B back into [1e-300, 1e300]:
    the kernel took its direct products there and its gradient was off by up to 3 % at these
    points (18 % in a cluster of 1000). The goal is
    the cluster's centre, so that the gradient (~1e-290) is representable."""
    rng = np.random.default_rng(400)
    cluster, s = lattice_world(rng, 0.03, 100, r=0.0)
    world = World(1e12, cluster.obstacles)
    field = DipolarField(world, Pose(), vehicle_radius=0.0, k=4.0, eps=0.1)
    u = np.array([0.3, 0.8, -0.5]) / np.linalg.norm([0.3, 0.8, -0.5])
    band = []
    for t in np.linspace(0.0, 0.03, 2000):
        p = t * u
        g = np.sum((p - world.centers) ** 2, axis=1) - world.radii**2
        if g.min() <= 0:
            continue
        log_G = np.cumsum(np.log(g))  # the kernel's running product, in logarithms
        log_B = log_G[-1] + math.log(0.1 + p[0] ** 2) + math.log(1e24 - p @ p)
        if math.log(1e-323) < log_G.min() < math.log(2.2e-308) and log_B > math.log(1e-300):
            band.append(p)
    assert len(band) >= 100
    P = np.array(band)[np.linspace(0, len(band) - 1, 12).astype(int)]
    assert_within(check_field(field, P, rng))


def test_curvature_near_surfaces():
    """Regression (kernel and field): h^T Hess V h within 1e-6 .. 1e-13 (relative) of an obstacle
    surface and of the boundary, where V changes in a thin layer. Summed as hS^2 minus the
    squares, the curvature's error grew like 1 / clearance (9e-9 at 1e-13)."""
    world = World(150.0, [Sphere((-33, 91, 23), 10), Sphere((-26, 8, 7), 7), Sphere((-81, -67, -25), 19)])
    field = DipolarField(world, Pose((5.0, 3.0, -2.0), (0.2, -0.3, 0.4)), vehicle_radius=1.0, k=4.0,
                         eps=0.1)
    rng = np.random.default_rng(500)
    P = []
    for u in np.linspace(6, 13, 15):
        o = world.obstacles[rng.integers(3)]
        P.append(o.center + (o.radius + 1.0) * (1 + 10**-u) * unit(rng))
        P.append(149.0 * (1 - 10**-u) * unit(rng))
    P = np.array([p for p in P if world.distances(p, 1.0).min() > 0])
    assert len(P) >= 25
    assert_within(check_field(field, P, rng))


@HYPOTHESIS
@given(st.floats(-2.0, 5.0), st.integers(1, 40), st.floats(1.0, 64.0), st.floats(1e-3, 1.0),
       st.integers(0, 2**32 - 1))
def test_random_worlds_at_any_scale(log_R, m, k, eps, seed):
    """Random lattice worlds of radius 1e-2 .. 1e5 with up to 40 obstacles, k in [1, 64], a random
    free goal and heading; points of every kind."""
    rng = np.random.default_rng(seed)
    R = 10.0**log_R
    world, s = lattice_world(rng, R, m, r=1e-3 * R)
    # A grid vertex (free, see lattice_world), or the origin if it is outside the workspace.
    vertex = np.round(rng.uniform(-0.4, 0.4, 3) * R / s) * s
    if world.distances(vertex, 1e-3 * R).min() <= 0:
        vertex = np.zeros(3)
    goal = Pose(vertex, rng.uniform(-np.pi, np.pi, 3))
    field = DipolarField(world, goal, vehicle_radius=1e-3 * R, k=k, eps=eps)
    pts = sample_points(rng, field, 1, (0.5, 8.0), s)
    assert_within(check_field(field, np.concatenate(list(pts.values())), rng))


def test_kernel_value_never_above_one():
    """Regression (kernel): where B << gamma^k (near the boundary and the obstacles),
    gamma / (gamma^k + B)^(1/k) rounded up to 1 + 2^-52 in the direct products (found by
    test_random_worlds_at_any_scale). SPEC: 0 <= V < 1 in free space, so 1 is the closest double."""
    world = World(10.0, [Sphere((2.0, 3.0, -1.0), 1.5)])
    field = DipolarField(world, Pose((0.0, 0.0, 0.0), (0.3, 0.2, 0.1)), vehicle_radius=0.01, k=6.0,
                         eps=1.0)
    params, obstacles = _kernel.pack(field.goal.position, field.normal, 9.99, 6.0, 1.0, 1.0, 1.0,
                                     (1.0, 1.0, 1.0), world.centers, world.radii + 0.01)
    rng = np.random.default_rng(600)
    P = np.concatenate(list(sample_points(rng, field, 100, (0.5, 3.0), 1.0).values()))
    V = np.array([_kernel.potential_gradient(*p, params, obstacles)[0] for p in P])
    assert np.all((V >= 0) & (V <= 1))
    assert np.any(V == 1.0)  # the rounding-prone region is sampled
    assert np.all(field.value(P) <= 1)


def reference_logit(field: DipolarField, p: np.ndarray, dps: int = 50):
    """``log(V / (1 - V))`` in mpmath from the definition (plain products, no logarithms)."""
    with mp.workdps(dps):
        P = [mpf(float(x)) for x in p]
        r = mpf(field.vehicle_radius)
        B = mpf(field.eps) + sum(mpf(float(n)) * (P[j] - mpf(float(field.goal.position[j])))
                                 for j, n in enumerate(field.normal)) ** 2
        for o in field.world.obstacles:
            B *= sum((P[j] - mpf(float(o.center[j]))) ** 2 for j in range(3)) - (mpf(o.radius) + r) ** 2
        B *= (mpf(field.world.radius) - r) ** 2 - sum(x * x for x in P)
        gamma = sum((P[j] - mpf(float(field.goal.position[j]))) ** 2 for j in range(3))
        # V = exp(-a), a = log1p(B / gamma^k) / k: 1 - V stays resolved where V = 1 - 1e-1000.
        a = mp.log1p(B / gamma ** mpf(field.k)) / mpf(field.k)
        return -mp.log(mp.expm1(a))


@HYPOTHESIS
@given(st.floats(-2.0, 5.0), st.integers(1, 40), st.floats(1.0, 64.0), st.floats(1e-3, 1.0),
       st.integers(0, 2**32 - 1))
def test_potential_logit_where_v_rounds_to_one(log_R, m, k, eps, seed):
    """The stall test's logit of V (kernel) against mpmath, also where V is 1.0 in double
    (large k far from the goal: the logit is then hundreds, V's fall invisible)."""
    rng = np.random.default_rng(seed)
    R = 10.0**log_R
    world, s = lattice_world(rng, R, m, r=1e-3 * R)
    field = DipolarField(world, Pose(), vehicle_radius=1e-3 * R, k=k, eps=eps)
    params, obstacles = _kernel.pack(field.goal.position, field.normal,
                                     field.world.radius - field.vehicle_radius, field.k, field.eps,
                                     1.0, 1.0, (1.0, 1.0, 1.0), field.world.centers,
                                     field.world.radii + field.vehicle_radius)
    pts = np.concatenate(list(sample_points(rng, field, 1, (0.5, 8.0), s).values()))
    for p in pts:
        if world.distances(p, field.vehicle_radius).min() <= 1e-6 * R or np.linalg.norm(p) == 0:
            continue
        ours = _kernel.potential_logit(*p, params, obstacles)
        ref = float(reference_logit(field, p))
        # log B sums m + 2 logarithms: rounding of ~1e-12 relative, plus each factor's own
        # conditioning near a surface (eps kappa, absolute in the logit, as for V). The stall
        # test compares falls of 1e-6 and more; a wrong formula is off by O(1).
        allowed = 1e-11 * max(abs(ref), 1.0) + COND_V * (m + 2) * EPS * factor_condition(field, p)
        assert abs(ours - ref) <= allowed, (p, ours, ref)
