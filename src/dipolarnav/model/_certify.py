r"""``field.k = "auto"``: the smallest ``k`` of a grid for which a fast, compiled search finds
the goal as the only minimum of :math:`V` (issue 29).

:func:`dipolarnav.find_k` answers the same question with the vectorised NumPy search of
:mod:`dipolarnav.model._critical` (seconds per world). This module needs only the *minima*, so it
runs a descent, compiled, on a function with the same critical points as :math:`V` and
none of its numerical flatness:

.. math::

    \Phi(p) = k \log\gamma - \log B
            = k \log\gamma - \log H - \sum_i \log g_i - \log\beta_0,
    \qquad V = \left(1 + e^{-\Phi}\right)^{-1/k},

so :math:`V` is an increasing function of :math:`\Phi`: both have the same critical points,
and at a critical point :math:`\nabla^2 V = \frac{1}{k} V \rho\, \nabla^2\Phi` with
:math:`\rho = B / (\gamma^k + B) > 0`, so the same Morse index. :math:`\Phi` is a sum of
logarithms: where :math:`V` rounds to 1 (large ``k``, far from the goal) :math:`\Phi` and its
derivatives keep their full relative accuracy, and :math:`\Phi \to +\infty` on every obstacle
and on the boundary (a barrier). Its gradient and Hessian are

.. math::

    \nabla\Phi = \frac{2k\,d}{\gamma} - \sum_f a_f, \qquad
    \nabla^2\Phi = \frac{2k}{\gamma} I - \frac{4k\,d d^T}{\gamma^2}
        - \sum_f \left(\frac{\nabla^2 f}{f} - a_f a_f^T\right),
    \qquad a_f = \frac{\nabla f}{f},

over the factors :math:`f \in \{H, g_1, \dots, g_m, \beta_0\}` of :math:`B`
(:math:`d = p - p_d`, :math:`\nabla^2 g_i = 2I`, :math:`\nabla^2\beta_0 = -2I`,
:math:`\nabla^2 H = 2 n n^T`).

The search
----------
From every start: saddle-free Newton steps on :math:`\Phi` (the Hessian's eigenvalues
replaced by their magnitudes, from a 3x3 Jacobi decomposition), cut to a trust length of
``R / 2`` and to 0.9 of the clearance (a straight step shorter than the clearance cannot
cross an obstacle), then halved until :math:`\Phi` falls (so every run is a descent and stays
in free space; where the changes of :math:`\Phi` fall below its round-off, until
:math:`|\nabla\Phi|` falls). A run ends

- *at the goal* once it enters the **goal ball**: the ball about :math:`p_d` of the largest
  radius :math:`t^*` with :math:`2(k - 1)/t > \sum_i \max|\nabla g_i / g_i| +
  \max|\nabla\beta_0/\beta_0|` for every :math:`t \le t^*` (maxima over the ball of radius
  :math:`t`; :math:`2k/t` for the classic field). Inside it the radial derivative of
  :math:`\Phi` is positive (:math:`u \cdot \nabla\Phi \ge 2(k-1)/t - \sum |a_f|`, :math:`u`
  the unit vector from the goal, because :math:`u \cdot (2k\,d/\gamma - a_H) = 2k/t - 2 t
  c^2/H \ge 2(k-1)/t`), so it holds no other critical point and the gradient flow from any
  point of it reaches the goal. 0.9 of that radius is used;
- *at a critical point* when the Newton step is shorter than ``1e-9 R`` (or no halving
  lowers :math:`\Phi` any more). A point whose :math:`\nabla^2\Phi` has no eigenvalue below
  ``-1e-6`` of the largest is a candidate minimum, and is *confirmed* as
  :func:`dipolarnav.critical_points` would report it: the relative-gradient (flat region)
  test and the classification by the eigenvalues of :math:`\nabla^2 V` with their error bound
  (:func:`dipolarnav.model._critical_search._verify`, :func:`~dipolarnav.model._critical_search._classify`): a
  ``minimum``, or a ``degenerate`` or ``unresolved`` point without a negative eigenvalue, is a
  spurious minimum;
- *unconverged* after 200 steps (counted).

The starts are those of :func:`dipolarnav.critical_points`: shells around each obstacle,
densest on its far side from the goal, run first, then ``random_starts`` seeded random
points of free space. For each ``k`` of the grid in ascending order the search stops at the
first confirmed spurious minimum; the first ``k`` with none is the certified one. It is a
numerical search, not a proof: a minimum that no start descends to is not found.
"""

from __future__ import annotations

import copy
import math
import threading
import time
from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._errors import DipolarNavError
from .._jit import allocating, compile_lock, compiled
from . import _critical_search as crit
from ._critical_search import _k_grid, _random_free_points, _structured_starts
from ._limits import check_length, check_number, shown
from ._world import Pose, World
from .kinematics import heading

__all__ = ["AUTO_K_GRID", "KCertificate", "certify_k", "spurious_minima_count", "uncertified_goals"]

#: The ``k`` values ``field.k = "auto"`` tries, in this order. It starts at 2 (below it the
#: dipolar field has spurious minima behind almost any obstacle) and stops at 16: a larger
#: ``k`` makes :math:`V` numerically flat far from the goal (docs/mathematics.md, "Known
#: behaviours of the law").
AUTO_K_GRID: tuple[float, ...] = (2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 16.0)
#: Seeded random starts on top of the structured ones (per k).
RANDOM_STARTS = 300
#: Descent steps per start at most.
MAX_STEPS = 200
#: A run has converged when its Newton step is shorter than this times the workspace radius.
STEP_TOLERANCE = 1e-9
#: A converged point is a candidate minimum unless an eigenvalue of the Hessian of Phi is
#: below minus this times the largest magnitude.
NEGATIVE_EIGENVALUE = 1e-6
#: Converged points closer than this times the workspace radius are the same point.
MERGE_DISTANCE = 1e-5
#: Certificates kept in the in-process cache.
CACHE_SIZE = 4096

# Outcomes of one start.
_GOAL, _CRITICAL, _CANDIDATE, _UNCONVERGED, _STUCK = 0, 1, 2, 3, 4


# -- compiled ---------------------------------------------------------------------------------
@compiled
def _phi(x, y, z, goal, normal, dipole, eps, k, centers, grown, inner_sq):
    """:math:`\\Phi` at one point; ``inf`` outside free space (and at the goal, ``-inf``)."""
    dx, dy, dz = x - goal[0], y - goal[1], z - goal[2]
    gamma = dx * dx + dy * dy + dz * dz
    xn = dx * normal[0] + dy * normal[1] + dz * normal[2]
    h = eps + dipole * xn * xn
    b0 = inner_sq - (x * x + y * y + z * z)
    if b0 <= 0.0:
        return math.inf
    total = k * math.log(gamma) - math.log(h) - math.log(b0)
    for i in range(centers.shape[0]):
        cx, cy, cz = x - centers[i, 0], y - centers[i, 1], z - centers[i, 2]
        g = cx * cx + cy * cy + cz * cz - grown[i] * grown[i]
        if g <= 0.0:
            return math.inf
        total -= math.log(g)
    return total


@compiled
def gamma_of(x, y, z, goal):
    r""":math:`\gamma = |p - p_d|^2`."""
    return (x - goal[0]) ** 2 + (y - goal[1]) ** 2 + (z - goal[2]) ** 2


@compiled
def _phi_derivatives(x, y, z, goal, normal, dipole, eps, k, centers, grown, inner_sq,
                     grad, hess):
    """:math:`\\Phi`, its gradient (into ``grad``) and Hessian (into ``hess``) at one point;
    returns ``(Phi, clearance)`` (``Phi = inf`` outside free space)."""
    dx, dy, dz = x - goal[0], y - goal[1], z - goal[2]
    gamma = dx * dx + dy * dy + dz * dz
    xn = dx * normal[0] + dy * normal[1] + dz * normal[2]
    h = eps + dipole * xn * xn
    pp = x * x + y * y + z * z
    b0 = inner_sq - pp
    clear = math.sqrt(inner_sq) - math.sqrt(pp)
    if b0 <= 0.0:
        return math.inf, clear
    phi = k * math.log(gamma) - math.log(h) - math.log(b0)
    # Goal term: k log(gamma).
    c1 = 2.0 * k / gamma
    c2 = 4.0 * k / (gamma * gamma)
    d = (dx, dy, dz)
    for a in range(3):
        grad[a] = c1 * d[a]
        for b in range(3):
            hess[a, b] = -c2 * d[a] * d[b]
        hess[a, a] += c1
    # -log H: a_H = 2 w xn n / H, Hess H / H = 2 w n n^T / H.
    aH = 2.0 * dipole * xn / h
    for a in range(3):
        grad[a] -= aH * normal[a]
        for b in range(3):
            hess[a, b] -= (2.0 * dipole / h - aH * aH) * normal[a] * normal[b]
    # -log beta0: a = -2 p / beta0, Hess beta0 / beta0 = -2 I / beta0.
    p = (x, y, z)
    for a in range(3):
        ab = -2.0 * p[a] / b0
        grad[a] -= ab
        for b in range(3):
            hess[a, b] += (-2.0 * p[a] / b0) * (-2.0 * p[b] / b0)
        hess[a, a] += 2.0 / b0
    # -log g_i: a = 2 (p - c_i) / g_i, Hess g_i / g_i = 2 I / g_i.
    for i in range(centers.shape[0]):
        cx, cy, cz = x - centers[i, 0], y - centers[i, 1], z - centers[i, 2]
        dist2 = cx * cx + cy * cy + cz * cz
        g = dist2 - grown[i] * grown[i]
        clear = min(clear, math.sqrt(dist2) - grown[i])
        if g <= 0.0:
            return math.inf, clear
        phi -= math.log(g)
        c = (cx, cy, cz)
        inv = 1.0 / g
        for a in range(3):
            grad[a] -= 2.0 * c[a] * inv
            for b in range(3):
                hess[a, b] += 4.0 * c[a] * c[b] * inv * inv
            hess[a, a] -= 2.0 * inv
    for a in range(3):  # exactly symmetric (the products above may round differently)
        for b in range(a + 1, 3):
            hess[b, a] = hess[a, b]
    return phi, clear


@compiled
def _jacobi3(A, U):
    """Eigen-decompose the symmetric 3x3 ``A`` in place (cyclic Jacobi): afterwards its
    diagonal holds the eigenvalues and the columns of ``U`` the eigenvectors."""
    for a in range(3):
        for b in range(3):
            U[a, b] = 1.0 if a == b else 0.0
    for _sweep in range(20):
        off = abs(A[0, 1]) + abs(A[0, 2]) + abs(A[1, 2])
        scale = abs(A[0, 0]) + abs(A[1, 1]) + abs(A[2, 2])
        if off <= 1e-300 or off <= 1e-17 * scale:
            return
        for p in range(2):
            for q in range(p + 1, 3):
                apq = A[p, q]
                if abs(apq) <= 1e-300 or abs(apq) <= 1e-19 * (abs(A[p, p]) + abs(A[q, q])):
                    A[p, q] = 0.0
                    A[q, p] = 0.0
                    continue
                theta = (A[q, q] - A[p, p]) / (2.0 * apq)
                if abs(theta) > 1e150:
                    t = 0.5 / theta
                else:
                    t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                    if theta < 0.0:
                        t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for r in range(3):
                    arp, arq = A[r, p], A[r, q]
                    A[r, p] = c * arp - s * arq
                    A[r, q] = s * arp + c * arq
                for r in range(3):
                    apr, aqr = A[p, r], A[q, r]
                    A[p, r] = c * apr - s * aqr
                    A[q, r] = s * apr + c * aqr
                for r in range(3):
                    urp, urq = U[r, p], U[r, q]
                    U[r, p] = c * urp - s * urq
                    U[r, q] = s * urp + c * urq


@compiled
def _goal_ball(goal, dipole, k, centers, grown, inner_sq):
    """Radius of the goal ball (module notes): 0.9 of the largest ``t`` with
    ``2 (k - w) / t`` above the bound on the obstacles' and boundary's log-gradients over the
    ball of radius ``t`` (``w``: 1 for the dipolar field, 0 for the classic); 0 if none."""
    lead = 2.0 * (k - dipole)
    if lead <= 0.0:
        return 0.0
    inner = math.sqrt(inner_sq)
    pg = math.sqrt(goal[0] ** 2 + goal[1] ** 2 + goal[2] ** 2)
    t_max = inner - pg
    for i in range(centers.shape[0]):
        dist = math.sqrt((goal[0] - centers[i, 0]) ** 2 + (goal[1] - centers[i, 1]) ** 2
                         + (goal[2] - centers[i, 2]) ** 2)
        t_max = min(t_max, dist - grown[i])
    if t_max <= 0.0:
        return 0.0
    lo, hi = 0.0, t_max
    for _ in range(60):
        t = 0.5 * (lo + hi)
        bound = 2.0 * (pg + t) / (inner_sq - (pg + t) ** 2)
        for i in range(centers.shape[0]):
            dist = math.sqrt((goal[0] - centers[i, 0]) ** 2 + (goal[1] - centers[i, 1]) ** 2
                             + (goal[2] - centers[i, 2]) ** 2) - t
            bound += 2.0 * dist / (dist * dist - grown[i] * grown[i])
        if lead / t > bound:
            lo = t
        else:
            hi = t
    return 0.9 * lo


@allocating
def _descend(starts, first, goal, normal, dipole, eps, k, centers, grown, inner_sq, radius,
             found, found_count, hits, outcome, stop_on_candidate):
    """Run the descent from ``starts[first:]`` in order, writing each start's outcome.

    ``found`` (rows ``0 .. found_count - 1``) holds the distinct critical points met so far,
    ``hits`` how many runs ended at each. A run that ends at a new critical point appends it
    with its kind (column 3 of ``found``: ``_CANDIDATE`` or ``_CRITICAL``, the latter a
    saddle or maximum). Returns ``(next start, found_count, steps taken)``; with
    ``stop_on_candidate`` it returns right after a new candidate minimum."""
    grad = np.empty(3)
    hess = np.empty((3, 3))
    grad_t = np.empty(3)
    hess_t = np.empty((3, 3))
    U = np.empty((3, 3))
    step = np.empty(3)
    ball = _goal_ball(goal, dipole, k, centers, grown, inner_sq)
    ball_sq = max(ball, 1e-6 * radius) ** 2
    trust_max = 0.5 * radius
    tol = STEP_TOLERANCE * radius
    merge_sq = (MERGE_DISTANCE * radius) ** 2
    steps = 0
    for s in range(first, starts.shape[0]):
        x, y, z = starts[s, 0], starts[s, 1], starts[s, 2]
        result = _UNCONVERGED
        lam_min_rel = 0.0
        for _it in range(MAX_STEPS):
            steps += 1
            dgx, dgy, dgz = x - goal[0], y - goal[1], z - goal[2]
            if dgx * dgx + dgy * dgy + dgz * dgz <= ball_sq:
                result = _GOAL
                break
            phi, clear = _phi_derivatives(x, y, z, goal, normal, dipole, eps, k, centers, grown,
                                          inner_sq, grad, hess)
            if not (math.isfinite(phi) and math.isfinite(grad[0]) and math.isfinite(grad[1])
                    and math.isfinite(grad[2])):
                result = _STUCK
                break
            ok = True
            for a in range(3):
                for b in range(3):
                    if not math.isfinite(hess[a, b]):
                        ok = False
            if not ok:
                result = _STUCK
                break
            _jacobi3(hess, U)
            top = max(abs(hess[0, 0]), abs(hess[1, 1]), abs(hess[2, 2]))
            if not top > 0.0:
                result = _STUCK
                break
            floor = max(1e-12 * top, 1e-300)
            lam_min_rel = min(hess[0, 0], hess[1, 1], hess[2, 2]) / top
            for a in range(3):
                step[a] = 0.0
            for j in range(3):
                lam = max(abs(hess[j, j]), floor)
                proj = (U[0, j] * grad[0] + U[1, j] * grad[1] + U[2, j] * grad[2]) / lam
                for a in range(3):
                    step[a] -= U[a, j] * proj
            length = math.sqrt(step[0] ** 2 + step[1] ** 2 + step[2] ** 2)
            if not math.isfinite(length):
                result = _STUCK
                break
            if length <= tol:
                x += step[0]
                y += step[1]
                z += step[2]
                result = _CRITICAL
                break
            cap = min(trust_max, 0.9 * clear)
            scale = cap / length if length > cap else 1.0
            gnorm = math.sqrt(grad[0] ** 2 + grad[1] ** 2 + grad[2] ** 2)
            # Phi is a sum of logarithms: near a minimum its changes fall below its round-off
            # (about 1e-16 of the terms' magnitude) long before the gradient does, so there a
            # step is taken when it lowers |grad Phi| (accurate to the last digits).
            flat_phi = 1e-13 * (abs(phi) + k * abs(math.log(gamma_of(x, y, z, goal))))
            moved = False
            for _half in range(60):
                tx = x + scale * step[0]
                ty = y + scale * step[1]
                tz = z + scale * step[2]
                phi_t = _phi(tx, ty, tz, goal, normal, dipole, eps, k, centers, grown, inner_sq)
                if phi_t < phi:
                    moved = True
                    break
                if phi_t <= phi + flat_phi:
                    _phi_derivatives(tx, ty, tz, goal, normal, dipole, eps, k, centers, grown,
                                     inner_sq, grad_t, hess_t)
                    if math.sqrt(grad_t[0] ** 2 + grad_t[1] ** 2 + grad_t[2] ** 2) < gnorm:
                        moved = True
                        break
                scale *= 0.5
                if scale * length <= 1e-3 * tol:
                    break
            if not moved:  # no step lowers Phi: a minimum of Phi to round-off
                result = _CRITICAL
                break
            x, y, z = tx, ty, tz
        outcome[s] = result
        # An unconverged run (stalled on a degenerate, flat-bottomed set) has its last point
        # checked too.
        kind = result
        if kind == _UNCONVERGED:
            kind = _CRITICAL
        if kind == _CRITICAL and lam_min_rel >= -NEGATIVE_EIGENVALUE:
            kind = _CANDIDATE
        if kind == _CRITICAL or kind == _CANDIDATE:
            near = -1
            for j in range(found_count):
                ex, ey, ez = x - found[j, 0], y - found[j, 1], z - found[j, 2]
                if ex * ex + ey * ey + ez * ez <= merge_sq:
                    near = j
                    break
            if near >= 0:
                hits[near] += 1
            elif found_count < found.shape[0]:
                found[found_count, 0] = x
                found[found_count, 1] = y
                found[found_count, 2] = z
                found[found_count, 3] = kind
                hits[found_count] = 1
                found_count += 1
                if kind == _CANDIDATE and stop_on_candidate:
                    return s + 1, found_count, steps
    return starts.shape[0], found_count, steps


_compiled_once = threading.Lock()
_ready = False


def _ensure_compiled() -> None:
    """Compile (or load from the disk cache) the descent once per process, under the
    project's compile lock."""
    global _ready
    if _ready:
        return
    with _compiled_once, compile_lock("certify"):
        if not _ready:
            starts = np.array([[1.0, 0.0, 0.0]])
            _descend(starts, 0, np.zeros(3), np.array([1.0, 0.0, 0.0]), 1.0, 0.1, 4.0,
                     np.array([[5.0, 5.0, 5.0]]), np.array([2.0]), 400.0, 20.0,
                     np.zeros((4, 4)), 0, np.zeros(4, dtype=np.int64),
                     np.zeros(1, dtype=np.int64), True)
            _ready = True


# -- the certificate --------------------------------------------------------------------------
@dataclass(frozen=True)
class KCertificate:
    """What :func:`certify_k` found: the smallest ``k`` of the grid for which the search
    finds the goal as the only minimum of :math:`V`.

    Attributes
    ----------
    k : float or None
        The certified ``k``, or ``None`` when every ``k`` of the grid left a spurious minimum.
    grid : tuple of float
        The ``k`` values that could be tried, ascending.
    tried : tuple of (float, int)
        The ``k`` values searched, in order, each with the number of spurious minima found
        (the search of a ``k`` stops at its first confirmed one, so a ``k`` that failed shows 1).
    seconds : float
        Time the search took (0 when it came from the cache: see :attr:`cached`).
    starts : int
        Starts per ``k`` (structured ones plus ``random_starts``).
    random_starts, seed : int
        The seeded random starts among them.
    field_kind : str
        ``"dipolar"`` or ``"classic"``.
    not_converged : int
        Runs, over every ``k`` tried, that had not converged after their last step (their
        last point is checked as a critical point all the same).
    """

    k: float | None
    grid: tuple[float, ...]
    tried: tuple[tuple[float, int], ...]
    seconds: float
    starts: int
    random_starts: int = RANDOM_STARTS
    seed: int = 0
    field_kind: str = "dipolar"
    not_converged: int = 0

    @property
    def certified(self) -> bool:
        """A ``k`` of the grid was certified."""
        return self.k is not None

    def spurious_minima(self, k: float) -> int | None:
        """Spurious minima found for ``k`` (``None``: ``k`` was not searched)."""
        for value, count in self.tried:
            if value == float(k):
                return count
        return None

    def summary(self) -> str:
        """One line: the ``k`` certified, what failed below it, and that it is a numerical
        search, not a proof."""
        failed = ", ".join(f"{k:g}" for k, n in self.tried if n)
        below = f"; spurious minima found for k = {failed}" if failed else ""
        what = (f"k = {self.k:g} certified: the goal is the only minimum found"
                if self.k is not None else
                f"no k of the grid ({', '.join(f'{k:g}' for k in self.grid)}) certified")
        return (f"{what}{below} (a numerical search from {self.starts} starts per k, "
                f"not a proof)")

    def to_dict(self) -> dict[str, Any]:
        """Everything as JSON-able built-in types."""
        return {"k": self.k, "grid": list(self.grid),
                "tried": [{"k": k, "spurious_minima": n} for k, n in self.tried],
                "seconds": self.seconds, "starts": self.starts,
                "random_starts": self.random_starts, "seed": self.seed,
                "field_kind": self.field_kind, "not_converged": self.not_converged,
                "summary": self.summary()}


class _Search:
    """The field's constants, the starts and the confirmation of candidates, for one world
    and goal (every ``k``)."""

    def __init__(self, world: World, goal: Pose, vehicle_radius: float, eps: float,
                 field_kind: str, random_starts: int, seed: int):
        from ._field import ClassicField, DipolarField

        if field_kind == "classic":
            self.field = ClassicField(world, goal, vehicle_radius=vehicle_radius, k=4.0)
        else:
            self.field = DipolarField(world, goal, vehicle_radius=vehicle_radius, k=4.0,
                                      eps=eps)
        f = self.field
        self.dipole = 0.0 if field_kind == "classic" else 1.0
        self.eps = 1.0 if field_kind == "classic" else float(eps)
        self.goal = np.array(goal.position, dtype=float)
        self.normal = np.ascontiguousarray(heading(goal.attitude), dtype=float)
        self.centers = np.ascontiguousarray(world.centers.reshape(-1, 3), dtype=float)
        self.grown = np.ascontiguousarray(world.radii + f.vehicle_radius, dtype=float)
        self.inner_sq = float((world.radius - f.vehicle_radius) ** 2)
        self.radius = float(world.radius)
        structured = _structured_starts(f)[1:]  # not the goal itself
        rng = np.random.default_rng(seed)
        random = (_random_free_points(f, random_starts, rng) if random_starts
                  else np.zeros((0, 3)))
        self.starts = np.ascontiguousarray(np.concatenate([structured, random]))

    def spurious(self, k: float, *, stop_at_first: bool) -> tuple[int, int]:
        """Spurious minima found for ``k`` (distinct, degenerate sets merged), and the runs
        that did not converge."""

        field = copy.copy(self.field)
        field.k = float(k)
        n = len(self.starts)
        found = np.zeros((min(n, 4096), 4))
        hits = np.zeros(len(found), dtype=np.int64)
        outcome = np.zeros(n, dtype=np.int64)
        first, count, checked = 0, 0, 0
        minima: list[crit.CriticalPoint] = []
        while first < n:
            first, count, _ = _descend(
                self.starts, first, self.goal, self.normal, self.dipole, self.eps, float(k),
                self.centers, self.grown, self.inner_sq, self.radius, found, count, hits,
                outcome, True)
            new = [j for j in range(checked, count) if found[j, 3] == _CANDIDATE]
            checked = count
            if not new:
                continue
            X = found[new, :3]
            with np.errstate(all="ignore"):
                rel, error, H = crit._verify(field, X)
                values = field.value(X)
            for i in range(len(new)):
                if not rel[i] <= crit.RELATIVE_GRADIENT_TOLERANCE:
                    continue
                if np.linalg.norm(X[i] - self.goal) <= crit.MERGE_DISTANCE * self.radius:
                    continue
                lam = np.linalg.eigvalsh(H[i])
                kind, index, zeros = crit._classify(lam, error[i])
                point = crit.CriticalPoint(
                    position=X[i].copy(), value=float(values[i]), gradient_norm=0.0,
                    relative_gradient=float(rel[i]), eigenvalues=lam,
                    hessian_error=float(error[i]), kind=kind, index=index,
                    zero_eigenvalues=zeros, is_goal=False, clearance=0.0)
                if point.may_be_minimum:
                    minima.append(point)
            if minima and stop_at_first:
                break
        minima = crit._merge_critical_sets(minima)
        return len(minima), int(np.count_nonzero(outcome[:first] == _UNCONVERGED))


def _grid(grid: Iterable[float]) -> tuple[float, ...]:

    return _k_grid(grid)


#: At most this many random starts (each is a descent of up to a few hundred steps).
MAX_RANDOM_STARTS = 10**6


def _check_count(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 0:
        raise DipolarNavError(f"{name}: must be a non-negative integer, got {shown(value)}")
    if name == "random_starts" and value > MAX_RANDOM_STARTS:
        raise DipolarNavError(f"{name}: at most {MAX_RANDOM_STARTS}, got {shown(value)}")
    if name == "seed" and value >= 2**63:
        raise DipolarNavError(f"{name}: must be below 2**63, got {shown(value)}")
    return int(value)


def _field_kind(value: Any) -> str:
    if not isinstance(value, str) or value not in ("dipolar", "classic"):
        raise DipolarNavError(f"field_kind: must be 'dipolar' or 'classic', got {shown(value)}")
    return value


def _key(world: World, goal: Pose, vehicle_radius: float, eps: float, grid: tuple[float, ...],
         field_kind: str, random_starts: int, seed: int) -> tuple:
    return (np.ascontiguousarray(world.centers, dtype=float).tobytes(),
            np.ascontiguousarray(world.radii, dtype=float).tobytes(),
            float(world.radius), np.asarray(goal.position, dtype=float).tobytes(),
            np.asarray(goal.attitude, dtype=float).tobytes(), float(vehicle_radius),
            1.0 if field_kind == "classic" else float(eps), grid, field_kind, random_starts,
            seed)


_cache: OrderedDict[tuple, KCertificate] = OrderedDict()
_cache_lock = threading.Lock()
_cache_counts = {"hits": 0, "misses": 0}


def certify_k(world: World, goal: Pose, vehicle_radius: float, eps: float, *,
              grid: Iterable[float] = AUTO_K_GRID, field_kind: str = "dipolar",
              random_starts: int = RANDOM_STARTS, seed: int = 0) -> KCertificate:
    r"""The smallest ``k`` of ``grid`` for which the search finds the goal as the only
    minimum of :math:`V` (the value of ``field.k = "auto"``).

    For each ``k`` in ascending order, a compiled descent on
    :math:`\Phi = k\log\gamma - \log B` (same critical points and Morse indices as
    :math:`V`, see the module notes) from every start; the ``k`` fails at the first
    spurious minimum confirmed by :func:`dipolarnav.critical_points`' tests, and the first
    ``k`` without one is certified. A numerical search, not a proof.

    Cached in the process (an LRU of :data:`CACHE_SIZE` certificates) by the world's
    obstacle centres and radii and workspace radius, the goal's position and attitude, the
    vehicle radius, ``eps``, the grid, the field kind and the starts: the runs of a sweep in
    one world pay once. ``certify_k.cache_clear()`` empties the cache, and
    ``certify_k.cache_info()`` gives ``(hits, misses, size)``.

    Parameters
    ----------
    world : World
    goal : Pose
        Its position and heading enter the field.
    vehicle_radius : float
    eps : float
        The dipole constant (ignored by the classic field).
    grid : iterable of float
        Positive ``k`` values (sorted and deduplicated; default :data:`AUTO_K_GRID`).
    field_kind : {"dipolar", "classic"}
    random_starts : int
        Seeded random starts on top of the structured ones (default 300).
    seed : int
        Seed of the random starts.

    Returns
    -------
    KCertificate
        The same object for the same inputs while it is in the cache.

    Raises
    ------
    DipolarNavError
        If the grid, ``field_kind``, ``random_starts`` or ``seed`` is invalid, the world is
        invalid or the goal is not in free space.

    Examples
    --------
    >>> import dipolarnav as dn
    >>> from dipolarnav.model._certify import certify_k
    >>> world = dn.World(50.0, [dn.Sphere((-20, 1.5, 1), 8)])
    >>> certify_k(world, dn.Pose(), 1.0, 0.1, grid=(1.5, 2, 3)).k
    2.0
    """
    ks = _grid(grid)
    field_kind = _field_kind(field_kind)
    random_starts = _check_count(random_starts, "random_starts")
    seed = _check_count(seed, "seed")
    if not isinstance(world, World):
        raise TypeError(f"world must be a World, got {type(world).__name__}")
    if not isinstance(goal, Pose):
        raise TypeError(f"goal must be a Pose, got {type(goal).__name__}")
    vehicle_radius = check_length(vehicle_radius, "vehicle_radius", bound="non-negative")
    eps = check_number(eps, "eps")
    key = _key(world, goal, vehicle_radius, eps, ks, field_kind, random_starts, seed)
    with _cache_lock:
        hit = _cache.get(key)
        if hit is not None:
            _cache.move_to_end(key)
            _cache_counts["hits"] += 1
            return hit
    _ensure_compiled()
    t0 = time.perf_counter()
    search = _Search(world, goal, vehicle_radius, eps, field_kind, random_starts, seed)
    tried = []
    best = None
    unconverged = 0
    for k in ks:
        n, bad = search.spurious(k, stop_at_first=True)
        tried.append((k, n))
        unconverged += bad
        if n == 0:
            best = k
            break
    cert = KCertificate(k=best, grid=ks, tried=tuple(tried), seconds=time.perf_counter() - t0,
                        starts=len(search.starts), random_starts=random_starts, seed=seed,
                        field_kind=field_kind, not_converged=unconverged)
    with _cache_lock:
        _cache_counts["misses"] += 1
        cert = _cache.setdefault(key, cert)
        _cache.move_to_end(key)
        while len(_cache) > CACHE_SIZE:
            _cache.popitem(last=False)
    return cert


def _cache_clear() -> None:
    with _cache_lock:
        _cache.clear()
        _cache_counts["hits"] = _cache_counts["misses"] = 0


def _cache_info() -> tuple[int, int, int]:
    with _cache_lock:
        return _cache_counts["hits"], _cache_counts["misses"], len(_cache)


certify_k.cache_clear = _cache_clear  # type: ignore[attr-defined]
certify_k.cache_info = _cache_info  # type: ignore[attr-defined]


def spurious_minima_count(world: World, goal: Pose, vehicle_radius: float, eps: float,
                          k: float, *, field_kind: str = "dipolar",
                          random_starts: int = RANDOM_STARTS, seed: int = 0) -> int:
    r"""How many spurious minima of :math:`V` the search of :func:`certify_k` finds for one
    ``k`` (from every start, not stopping at the first; degenerate critical sets, such as a
    circle in a symmetric world, count once). ``0`` means ``k`` would be certified.
    Not cached.

    Parameters
    ----------
    world, goal, vehicle_radius, eps, field_kind, random_starts, seed
        As for :func:`certify_k`.
    k : float
        Positive.

    Returns
    -------
    int

    Raises
    ------
    DipolarNavError
        As for :func:`certify_k`.
    """
    (k,) = _grid([k])
    field_kind = _field_kind(field_kind)
    random_starts = _check_count(random_starts, "random_starts")
    seed = _check_count(seed, "seed")
    _ensure_compiled()
    search = _Search(world, goal, vehicle_radius, eps, field_kind, random_starts, seed)
    return search.spurious(k, stop_at_first=False)[0]


def uncertified_goals(world: World, goals: Iterable[tuple[Pose, float]], eps: float, k: float,
                      *, field_kind: str = "dipolar") -> list[tuple[int, int]]:
    r"""The goals for which a given ``k`` is not certified: the criterion of every warning
    about a given ``k`` (one vehicle's and a fleet's, in ``run``, ``validate`` and ``sweep``).

    ``k`` is certified for a goal when the search of :func:`certify_k`, run at ``k`` itself
    (:func:`spurious_minima_count`), finds the goal as the only minimum of :math:`V`: the
    question :func:`certify_k` asks of each ``k`` of its grid, asked of this one. (Not "``k``
    is below the certified ``k`` of the grid": a ``k`` between two grid values, or above
    the grid, has not been tried by the certificate, and the search can find it clean, or
    not.) A fleet asks it of each vehicle's goal with that vehicle's radius, in the static
    world, as ``k = "auto"`` does: the other vehicles are not in it, for either.

    Parameters
    ----------
    world : World
    goals : iterable of (Pose, float)
        Each goal with the radius of the vehicle that flies to it.
    eps, k, field_kind
        As for :func:`spurious_minima_count`.

    Returns
    -------
    list of (int, int)
        ``(index in goals, spurious minima found)`` of each goal with at least one, in order;
        empty when ``k`` is certified for every goal.
    """
    found = ((i, spurious_minima_count(world, goal, radius, eps, k, field_kind=field_kind))
             for i, (goal, radius) in enumerate(goals))
    return [(i, n) for i, n in found if n]
