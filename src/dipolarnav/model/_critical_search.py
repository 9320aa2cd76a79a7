"""The field-level pieces of the critical-point search, below the scenario layer.

The tolerances, :class:`CriticalPoint`, the verification of a candidate (its gradient against
the gradient around it, the Hessian against differences of the gradient), its classification
by the Hessian's eigenvalues, the merging of degenerate sets, the starts, and the check of a
``k`` grid. :mod:`dipolarnav.model._critical` (the search from a field or a scenario, and
``find_k``) and :mod:`dipolarnav.model._certify` (the compiled certificate of ``k = "auto"``, which
:class:`~dipolarnav.Scenario` uses) both build on them; the notes on flat regions and on the
Hessian's error bound are in :mod:`dipolarnav.model._critical`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._errors import DipolarNavError
from ._field import DipolarField
from ._limits import shown

#: Newton has converged when its step is shorter than this times the workspace radius.
STEP_TOLERANCE = 1e-9
#: Accepted as critical when |grad V| is at most this times the gradient around the point.
RELATIVE_GRADIENT_TOLERANCE = 1e-6
#: Probes for those tests lie this far (times the workspace radius) from the point.
PROBE_DISTANCE = 1e-6
#: An eigenvalue is zero when its magnitude is at most this times the largest one's.
ZERO_EIGENVALUE = 1e-6
#: Two converged points closer than this times the workspace radius are the same point.
MERGE_DISTANCE = 1e-5

@dataclass(frozen=True, eq=False)
class CriticalPoint:
    """One critical point of :math:`V` (or one critical set, for ``degenerate`` points).

    Attributes
    ----------
    position : ndarray, shape (3,)
    value : float
        :math:`V` there.
    gradient_norm : float
        :math:`|\\nabla V|` there (the field's own gradient).
    relative_gradient : float
        ``gradient_norm`` over the mean gradient norm at six probes around the point (the
        scale-aware residual, see the module notes).
    eigenvalues : ndarray, shape (3,)
        Of the analytic Hessian, ascending.
    hessian_error : float
        Frobenius norm of the difference between the analytic Hessian and central
        differences of the gradient: a bound on the eigenvalues' numerical error (an
        eigenvalue smaller than twice this has no reliable sign).
    kind : str
        ``"minimum"`` (all eigenvalues positive), ``"saddle"`` (mixed signs),
        ``"maximum"`` (all negative), ``"degenerate"`` (an eigenvalue is zero relative to the
        largest: the second-order test cannot decide; symmetric worlds have whole circles of
        such points) or ``"unresolved"`` (the Hessian is numerical noise there).
    index : int
        Number of negative (non-zero) eigenvalues: 0 minimum, 1 or 2 saddle, 3 maximum
        (for ``unresolved`` points: those negative beyond the error bound).
    zero_eigenvalues : int
        Number of eigenvalues counted as zero.
    is_goal : bool
        This is the goal position.
    clearance : float
        Distance of the vehicle's sphere there to the nearest obstacle or the boundary.
    hits : int
        How many starts converged to this point (or set).
    members : int
        Distinct converged points merged into this one as one critical set (1 for an
        isolated point; more for a circle of degenerate points, with equal value and
        eigenvalues).
    """

    position: np.ndarray
    value: float
    gradient_norm: float
    relative_gradient: float
    eigenvalues: np.ndarray
    hessian_error: float
    kind: str
    index: int
    zero_eigenvalues: int
    is_goal: bool
    clearance: float
    hits: int = 1
    members: int = 1

    @property
    def may_be_minimum(self) -> bool:
        """A minimum, or a degenerate or unresolved point without a (certainly) negative
        eigenvalue: the second-order test does not rule a minimum out, and such a point can
        trap a descent just the same."""
        return self.kind == "minimum" or (self.kind in ("degenerate", "unresolved")
                                          and self.index == 0)

    def to_dict(self) -> dict[str, Any]:
        """The point as JSON-able built-in types."""
        return {
            "position": [float(v) for v in self.position],
            "value": float(self.value),
            "gradient_norm": float(self.gradient_norm),
            "relative_gradient": float(self.relative_gradient),
            "eigenvalues": [float(v) for v in self.eigenvalues],
            "hessian_error": float(self.hessian_error),
            "kind": self.kind,
            "index": int(self.index),
            "zero_eigenvalues": int(self.zero_eigenvalues),
            "is_goal": bool(self.is_goal),
            "clearance": float(self.clearance),
            "hits": int(self.hits),
            "members": int(self.members),
        }


def _verify(field: DipolarField, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Relative gradient, Hessian error estimate and analytic Hessian at candidate points."""
    if len(X) == 0:
        return np.zeros(0), np.zeros(0), np.zeros((0, 3, 3))
    world, r = field.world, field.vehicle_radius
    clear = world.distances(X, r).min(axis=1)
    delta = np.minimum(PROBE_DISTANCE * world.radius, 0.01 * clear)  # (N,)
    E = np.eye(3)
    plus = X[:, None, :] + delta[:, None, None] * E  # (N, 3, 3): probe j along e_j
    minus = X[:, None, :] - delta[:, None, None] * E
    with np.errstate(all="ignore"):
        gp = field.gradient(plus.reshape(-1, 3)).reshape(-1, 3, 3)
        gm = field.gradient(minus.reshape(-1, 3)).reshape(-1, 3, 3)
        g = field.gradient(X)
        H = field.hessian(X)
        around = 0.5 * (np.linalg.norm(gp, axis=2).mean(axis=1)
                        + np.linalg.norm(gm, axis=2).mean(axis=1))
        gnorm = np.linalg.norm(g, axis=1)
        rel = np.where(gnorm == 0, 0.0, gnorm / around)
        fd = np.swapaxes((gp - gm) / (2 * delta[:, None, None]), 1, 2)  # column j: dg / dx_j
        fd = 0.5 * (fd + np.swapaxes(fd, 1, 2))
        error = np.linalg.norm(H - fd, axis=(1, 2))
    rel = np.where(np.isnan(rel), np.inf, rel)
    error = np.where(np.isfinite(error), error, np.inf)
    return rel, error, H


def _classify(lam: np.ndarray, error: float) -> tuple[str, int, int]:
    """Kind, index and number of zero eigenvalues, from the eigenvalues and their error bound.

    An eigenvalue is zero when it is at most ``ZERO_EIGENVALUE`` times the largest one; a
    non-zero eigenvalue whose magnitude is within twice the error bound has no reliable
    sign, and the point is ``unresolved``.
    """
    if not np.all(np.isfinite(lam)) or not np.isfinite(error):
        return "unresolved", 0, 0
    zero = np.abs(lam) <= ZERO_EIGENVALUE * np.abs(lam).max()
    if np.any(~zero & (np.abs(lam) <= 2 * error)):
        return "unresolved", int(np.count_nonzero(lam < -2 * error)), int(np.count_nonzero(zero))
    index = int(np.count_nonzero((lam < 0) & ~zero))
    zeros = int(np.count_nonzero(zero))
    if zeros:
        return "degenerate", index, zeros
    return ("minimum", "saddle", "saddle", "maximum")[index], index, 0


def _merge_critical_sets(points: list[CriticalPoint]) -> list[CriticalPoint]:
    """Merge degenerate points of one critical set (equal kind, value and eigenvalues)."""
    out: list[CriticalPoint] = []
    for p in points:
        if p.kind == "degenerate":
            for i, q in enumerate(out):
                if (q.kind == p.kind and q.index == p.index
                        and abs(q.value - p.value) <= 1e-7 * max(abs(q.value), 1e-300)
                        and np.allclose(q.eigenvalues, p.eigenvalues, rtol=1e-3,
                                        atol=1e-3 * np.abs(q.eigenvalues).max())):
                    out[i] = dataclasses.replace(q, hits=q.hits + p.hits,
                                                 members=q.members + p.members)
                    break
            else:
                out.append(p)
        else:
            out.append(p)
    return out


def _random_free_points(field: DipolarField, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` points uniform in free space (rejection from the workspace ball)."""
    world, r = field.world, field.vehicle_radius
    out: list[np.ndarray] = []
    have = 0
    for _ in range(1000):
        m = max(2 * (n - have), 64)
        v = rng.normal(size=(m, 3))
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        P = v * ((world.radius - r) * rng.uniform(0, 1, (m, 1)) ** (1 / 3))
        P = P[world.distances(P, r).min(axis=1) > 1e-6 * world.radius]
        out.append(P)
        have += len(P)
        if have >= n:
            break
    if have < n:  # pragma: no cover - free space is a tiny part of the ball
        raise DipolarNavError("free space is too small to sample starts in")
    return np.concatenate(out)[:n]


def _structured_starts(field: DipolarField) -> np.ndarray:
    """The goal, and shells around each obstacle, densest on its far side from the goal."""
    world, r = field.world, field.vehicle_radius
    goal = field.goal.position
    cube = np.array([(i, j, k) for i in (-1, 0, 1) for j in (-1, 0, 1) for k in (-1, 0, 1)
                     if abs(i) + abs(j) + abs(k) in (1, 3)], dtype=float)  # faces and corners
    cube /= np.linalg.norm(cube, axis=1, keepdims=True)
    pts = [goal[None, :]]
    for o in world.obstacles:
        away = o.center - goal
        norm = np.linalg.norm(away)
        away = away / norm if norm > 0 else field.normal
        reach = o.radius + r
        # A cone of directions around the far side, and the 14 face and corner directions.
        side = np.cross(away, [1.0, 0.0, 0.0])
        if np.linalg.norm(side) < 1e-6:
            side = np.cross(away, [0.0, 1.0, 0.0])
        side /= np.linalg.norm(side)
        other = np.cross(away, side)
        cone = [away]
        for tilt in (0.3, 0.7):
            for a in np.linspace(0, 2 * np.pi, 8, endpoint=False):
                d = away + tilt * (np.cos(a) * side + np.sin(a) * other)
                cone.append(d / np.linalg.norm(d))
        dirs = np.concatenate([np.array(cone), cube])
        for gap in (0.05, 0.3, 1.0):
            pts.append(o.center + dirs * reach * (1 + gap))
        pts.append(o.center + away * reach * np.array([[2.0], [3.0]]))
    P = np.concatenate(pts)
    return P[world.distances(P, r).min(axis=1) > 1e-6 * world.radius]



def _k_grid(grid: Iterable[float] | Sequence[float]) -> tuple[float, ...]:
    try:
        values = [float(k) for k in grid]
    except (TypeError, ValueError, OverflowError):
        raise DipolarNavError(f"k grid: must be numbers, got {shown(grid)}") from None
    if not values:
        raise DipolarNavError("k grid: must hold at least one value")
    for k in values:
        if not math.isfinite(k) or k <= 0:
            raise DipolarNavError(f"k grid: every k must be a positive number, got {k:g}")
    return tuple(sorted(set(values)))
