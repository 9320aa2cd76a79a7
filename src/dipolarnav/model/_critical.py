r"""Critical points of the dipolar navigation function: a numerical search for spurious minima.

The field has no spurious local minima only for ``k`` large enough (docs/mathematics.md,
"Known behaviours of the law"); how large depends on the world. This module looks for the critical points of
:math:`V` in free space with safeguarded Newton iterations on :math:`\nabla V = 0` from many
starts, classifies each by the eigenvalues of the analytic Hessian, and tries ``k`` over a
grid. It is a search, not a proof: a critical point that no start reaches is not found.

Each start is run twice, vectorised over all starts at once: a *descent* run (the
saddle-free Newton step, the Hessian's eigenvalues replaced by their magnitudes: a descent
direction of :math:`V`, so it ends at a minimum) and a *Newton* run (Levenberg-Marquardt on
:math:`|\nabla V|^2`, which is the Newton step when that lowers :math:`|\nabla V|`; it
converges to critical points of any kind, saddles included). Steps are cut to a trust length
and to half the clearance, so no iterate leaves free space.

How a critical point is told from a numerically flat region
-----------------------------------------------------------
Far from the goal, for large ``k``, :math:`V` is within round-off of 1 and
:math:`|\nabla V|` can be 1e-14 or less without the point being critical (the gradient
itself is accurate there: it is computed with its scale factored out). The Hessian there is
dominated by cancellation error, so Newton steps computed from it can be tiny too. So a
point where the Newton step fell below ``1e-9 R`` is accepted only if its gradient is small
*relative to the gradient around it*: :math:`|\nabla V(p)|` at most ``1e-6`` times the mean of
:math:`|\nabla V(p \pm \delta e_j)|` over six probes at
:math:`\delta = \min(10^{-6} R, \text{clearance}/100)`. At a true critical point the probes
see about :math:`|\nabla^2 V|\,\delta`, so the ratio is round-off small (1e-10 or less in
practice); in a flat region the gradient changes on the scale of the world and the ratio is
about 1. A Newton run that fails this is counted in ``rejected_flat`` and not reported; a
descent run goes on along the normalised gradient (which stays accurate) until the Hessian
predicts the gradient's change again.

The analytic Hessian is then compared with central differences of the gradient over the
same probes; the Frobenius norm of the difference bounds the eigenvalues' numerical error.
A point with a non-zero eigenvalue smaller than twice that bound is reported as
``unresolved`` instead of being classified.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .._errors import DipolarNavError
from .._progress import ProgressBar
from ._critical_search import (
    MERGE_DISTANCE,
    RELATIVE_GRADIENT_TOLERANCE,
    STEP_TOLERANCE,
    CriticalPoint,
    _classify,
    _k_grid,
    _merge_critical_sets,
    _random_free_points,
    _structured_starts,
    _verify,
)
from ._field import DipolarField
from ._limits import check_flag, describe

__all__ = ["DEFAULT_K_GRID", "CriticalPoint", "CriticalPointSearch", "KSearch",
           "critical_points", "find_k"]

#: The ``k`` values :func:`find_k` tries by default, in this order.
DEFAULT_K_GRID: tuple[float, ...] = (1, 1.5, 2, 2.5, 3, 4, 5, 6, 8, 10, 12, 16, 20)

#: Most random starts of one search (each is followed in arrays of a few hundred bytes).
MAX_STARTS = 10**6
#: Most Newton iterations of one search (or the default for its k, if more): a start that
#: never converges is followed that long.
MAX_ITERATIONS = 10**6

@dataclass(frozen=True, eq=False)
class CriticalPointSearch:
    """What :func:`critical_points` found.

    Attributes
    ----------
    field : DipolarField
    points : tuple of CriticalPoint
        The goal first (if found), then the others by increasing :math:`V`.
    starts : int
        Starting points in all: ``random_starts`` seeded random ones, plus structured ones
        (the goal, and shells around each obstacle, densest on its far side from the goal).
        Each start is run twice: a descent run (saddle-free Newton, ends at minima) and a
        Newton run (converges to critical points of any kind).
    random_starts : int
    seed : int
    max_iterations : int
    descent_converged, newton_converged : int
        Descent and Newton runs that converged to a point that passed the critical-point
        test. Newton runs often do not converge (Newton's method is attracted to where the
        Hessian is singular); descent runs nearly always do.
    rejected_flat : int
        Newton runs whose step became tiny where the gradient is not small relative to the
        gradient around the point (numerically flat V, or a non-zero minimum of
        :math:`|\nabla V|`): rejected, not reported.
    followed_gradient : int
        Descent runs that met numerically flat V and followed the normalised gradient there.
    not_converged : int
        Runs still moving after ``max_iterations``, or that came within round-off of an
        obstacle or the boundary (where no critical point lies).
    """

    field: DipolarField
    points: tuple[CriticalPoint, ...]
    starts: int
    random_starts: int
    seed: int
    max_iterations: int
    descent_converged: int
    newton_converged: int
    rejected_flat: int
    followed_gradient: int
    not_converged: int

    @property
    def runs(self) -> int:
        """Runs: two per start."""
        return 2 * self.starts

    @property
    def converged(self) -> int:
        """Runs that converged (both kinds)."""
        return self.descent_converged + self.newton_converged

    def _kind(self, kind: str) -> tuple[CriticalPoint, ...]:
        return tuple(p for p in self.points if p.kind == kind and not p.is_goal)

    @property
    def goal(self) -> CriticalPoint | None:
        """The goal, as found (``None`` if no start converged to it)."""
        return next((p for p in self.points if p.is_goal), None)

    @property
    def minima(self) -> tuple[CriticalPoint, ...]:
        """Every strict local minimum found, the goal included."""
        return tuple(p for p in self.points if p.kind == "minimum")

    @property
    def spurious_minima(self) -> tuple[CriticalPoint, ...]:
        """Local minima other than the goal, and degenerate or unresolved points without a
        negative eigenvalue (which may be minima, see :attr:`CriticalPoint.may_be_minimum`)."""
        return tuple(p for p in self.points if p.may_be_minimum and not p.is_goal)

    @property
    def saddles(self) -> tuple[CriticalPoint, ...]:
        return self._kind("saddle")

    @property
    def maxima(self) -> tuple[CriticalPoint, ...]:
        return self._kind("maximum")

    @property
    def degenerate(self) -> tuple[CriticalPoint, ...]:
        return self._kind("degenerate")

    @property
    def unresolved(self) -> tuple[CriticalPoint, ...]:
        return self._kind("unresolved")

    @property
    def goal_is_only_minimum(self) -> bool:
        """True when the goal was found as a minimum and no spurious minimum was found."""
        goal = self.goal
        return goal is not None and goal.kind == "minimum" and not self.spurious_minima

    def summary(self) -> str:
        """One line: what was found, and with how many starts."""
        f = self.field
        counts = [_count_of(len(self.spurious_minima), "spurious minimum", "spurious minima"),
                  _count_of(len(self.saddles), "saddle", "saddles")]
        for name, one in (("maxima", "maximum"), ("degenerate", "degenerate"),
                          ("unresolved", "unresolved")):
            n = len(getattr(self, name))
            if n:
                counts.append(_count_of(n, one, name))
        goal = ("goal is a minimum" if self.goal is not None and self.goal.kind == "minimum"
                else "goal NOT found as a minimum")
        return (f"k = {f.k:g}: {goal}; {', '.join(counts)} ({self.starts} starts, seed "
                f"{self.seed}; converged: {self.descent_converged}/{self.starts} descent and "
                f"{self.newton_converged}/{self.starts} Newton runs, {self.rejected_flat} "
                f"rejected as numerically flat)")

    def table(self) -> str:
        """The critical points as an aligned text table, after :meth:`summary`."""
        header = (f"{'kind':<12} {'x':>10} {'y':>10} {'z':>10} {'V':>11} {'|grad V|':>9} "
                  f"{'rel':>8} {'eigenvalues of the Hessian':>33} {'clear':>7} {'hits':>5}")
        lines = [self.summary(), header]
        for p in self.points:
            kind = "goal" if p.is_goal else (f"saddle-{p.index}" if p.kind == "saddle" else p.kind)
            if p.members > 1:
                kind += f" x{p.members}"
            eig = " ".join(f"{v:+10.3e}" for v in p.eigenvalues)
            lines.append(
                f"{kind:<12} {p.position[0]:10.4f} {p.position[1]:10.4f} {p.position[2]:10.4f} "
                f"{p.value:11.5g} {p.gradient_norm:9.2e} {p.relative_gradient:8.1e} {eig:>33} "
                f"{p.clearance:7.3f} {p.hits:5d}")
        lines.append("(saddle-i: i negative eigenvalues; xN: a critical set of N points merged; rel: "
                     "|grad V| over |grad V| at probes 1e-6 R away; clear: clearance; hits: runs "
                     "that converged there)")
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        """Everything as JSON-able built-in types."""
        f = self.field
        return {
            "k": f.k, "eps": f.eps, "vehicle_radius": f.vehicle_radius,
            "starts": self.starts, "random_starts": self.random_starts, "seed": self.seed,
            "max_iterations": self.max_iterations, "runs": self.runs,
            "descent_converged": self.descent_converged,
            "newton_converged": self.newton_converged, "rejected_flat": self.rejected_flat,
            "followed_gradient": self.followed_gradient, "not_converged": self.not_converged,
            "goal_is_only_minimum": self.goal_is_only_minimum,
            "spurious_minima": len(self.spurious_minima), "saddles": len(self.saddles),
            "points": [p.to_dict() for p in self.points],
        }


@dataclass(frozen=True, eq=False)
class KSearch:
    """What :func:`find_k` found.

    Attributes
    ----------
    scenario : Scenario
        The scenario whose ``k`` was varied.
    grid : tuple of float
        The ``k`` values to try, ascending.
    results : tuple of CriticalPointSearch
        One per ``k`` tried, in order; the search stops at the first ``k`` that works.
    k : float or None
        The smallest ``k`` of the grid for which the goal was the only minimum found, or
        ``None`` if none worked.
    """

    scenario: Scenario  # noqa: F821 (read by its attributes: scenarios sit above)
    grid: tuple[float, ...]
    results: tuple[CriticalPointSearch, ...] = dataclasses.field(default_factory=tuple)
    k: float | None = None

    def summary(self) -> str:
        """One line: the recommended ``k`` and what it rests on."""
        starts = self.results[0].starts if self.results else 0
        grid = ", ".join(f"{k:g}" for k in self.grid)
        if self.k is None:
            return (f"no k of the grid ({grid}) leaves the goal as the only minimum found "
                    f"({starts} starts each)")
        return (f"smallest k of the grid for which the goal is the only minimum found: "
                f"k = {self.k:g} (a numerical search from {starts} starts per k, not a "
                f"proof; grid {grid})")

    def table(self) -> str:
        """One line per ``k`` tried, then :meth:`summary`."""
        return "\n".join([r.summary() for r in self.results] + [self.summary()])

    def to_dict(self) -> dict[str, Any]:
        """Everything as JSON-able built-in types."""
        return {"k": self.k, "grid": list(self.grid),
                "results": [r.to_dict() for r in self.results]}


# -- the search ------------------------------------------------------------------------------
def default_iterations(k: float) -> int:
    """Newton iterations allowed by default for exponent ``k``: ``max(100, 25 k)``."""
    return max(100, int(math.ceil(25 * k)))


def critical_points(field: DipolarField | Scenario,  # noqa: F821
                    *, starts: int = 1000, seed: int = 0,
                    max_iterations: int | None = None, progress: bool | None = None
                    ) -> CriticalPointSearch:
    r"""Search free space for the critical points of :math:`V` and classify them.

    ``starts`` seeded random points uniform in free space, plus the goal and shells of
    points around each obstacle (densest on its far side from the goal, where spurious
    minima form), each run twice at once (vectorised): a descent run (saddle-free Newton
    steps, ending at minima) and a Newton run (ending at critical points of any kind). See
    the module notes for the steps and for how numerically flat regions are told apart.
    Converged points closer than ``1e-5 R`` are merged, points of one degenerate critical
    set (a circle, in a symmetric world) are merged into one entry, and each point is
    classified by the eigenvalues of the analytic Hessian.

    Parameters
    ----------
    field : DipolarField or Scenario
        The field searched, or a scenario whose field (:meth:`Scenario.field`) is searched.
    starts : int
        Number of random starts (positive); the structured ones come on top.
    seed : int
        Seed of the random starts (non-negative): the search is deterministic.
    max_iterations : int, optional
        Newton iterations at most (positive). Default ``max(100, 25 k)``: far from the goal
        ``V`` is ``1`` minus a power ``~|p|^(-2k)`` of the distance, on which Newton steps
        shrink the distance by only about ``1/(2k + 1)`` each, so a larger ``k`` needs more.
    progress : bool, optional
        Show a progress bar on stderr (default: when stderr is a terminal and there are at
        least 5000 random starts).

    Returns
    -------
    CriticalPointSearch

    Raises
    ------
    DipolarNavError
        If ``starts``, ``seed`` or ``max_iterations`` is invalid.

    Examples
    --------
    >>> import dipolarnav as dn
    >>> world = dn.World(50.0, [dn.Sphere((-20, 1.5, 1), 8)])
    >>> field = dn.DipolarField(world, dn.Pose(), vehicle_radius=1.0, k=1.5, eps=0.1)
    >>> found = dn.critical_points(field, starts=200, seed=1)
    >>> found.goal.kind, [p.kind for p in found.spurious_minima]
    ('minimum', ['minimum'])
    >>> found.spurious_minima[0].position.round(2)
    array([-21.94, -18.12, -12.08])
    >>> larger_k = dn.DipolarField(world, dn.Pose(), vehicle_radius=1.0, k=2.0, eps=0.1)
    >>> dn.critical_points(larger_k, starts=200, seed=1).goal_is_only_minimum
    True
    """
    if not isinstance(field, DipolarField) and callable(getattr(field, "field", None)):
        field = field.field()  # a Scenario (read by its attributes: scenarios sit above)
    if not isinstance(field, DipolarField):
        raise TypeError(f"field must be a DipolarField or a Scenario, got {type(field).__name__}")
    starts = _count(starts, "starts", minimum=1, maximum=MAX_STARTS)
    seed = _count(seed, "seed", minimum=0)
    if max_iterations is None:
        max_iterations = default_iterations(field.k)
    max_iterations = _count(max_iterations, "max_iterations", minimum=1,
                            maximum=max(MAX_ITERATIONS, default_iterations(field.k)))
    progress = check_flag(progress, "progress", allow_none=True)
    world, r = field.world, field.vehicle_radius
    R = world.radius
    rng = np.random.default_rng(seed)
    P0 = np.concatenate([_random_free_points(field, starts, rng), _structured_starts(field)])

    show = progress if progress is not None else (sys.stderr.isatty() and starts >= 5000)
    bar = ProgressBar(max_iterations, f"critical points, k = {field.k:g}",
                      unit="iterations") if show else None
    # Every start twice: a descent run (ends at minima) and a plain Newton run (any kind).
    X0 = np.concatenate([P0, P0])
    descent = np.arange(len(X0)) < len(P0)
    P, state, was_flat = _newton(field, X0, descent, max_iterations, bar.update if bar else None)
    if bar:
        bar.close(max_iterations)

    done = np.flatnonzero(state == _CONVERGED)
    rel, error, H = _verify(field, P[done])

    # Merge points that converged to the same place (the first start keeps the position).
    reps: list[int] = []
    hits: list[int] = []
    for j, p in enumerate(P[done]):
        if reps:
            dist = np.linalg.norm(P[done][reps] - p, axis=1)
            near = int(np.argmin(dist))
            if dist[near] <= MERGE_DISTANCE * R:
                hits[near] += 1
                continue
        reps.append(j)
        hits.append(1)
    Q = P[done][reps]
    g = field.gradient(Q) if len(Q) else np.zeros((0, 3))
    values = field.value(Q) if len(Q) else np.zeros(0)
    clear = world.distances(Q, r).min(axis=1) if len(Q) else np.zeros(0)
    goal = field.goal.position
    points = []
    for i, j in enumerate(reps):
        lam = np.linalg.eigvalsh(H[j])
        kind, index, zeros = _classify(lam, error[j])
        points.append(CriticalPoint(
            position=Q[i].copy(), value=float(values[i]), gradient_norm=float(np.linalg.norm(g[i])),
            relative_gradient=float(rel[j]), eigenvalues=lam, hessian_error=float(error[j]),
            kind=kind, index=index, zero_eigenvalues=zeros,
            is_goal=bool(np.linalg.norm(Q[i] - goal) <= MERGE_DISTANCE * R),
            clearance=float(clear[i]), hits=hits[i]))
    points = _merge_critical_sets(points)
    points.sort(key=lambda p: (not p.is_goal, p.value))
    return CriticalPointSearch(
        field=field, points=tuple(points), starts=len(P0), random_starts=starts, seed=seed,
        max_iterations=max_iterations,
        descent_converged=int(np.count_nonzero(descent[done])),
        newton_converged=int(np.count_nonzero(~descent[done])),
        rejected_flat=int(np.count_nonzero(state == _FLAT)),
        followed_gradient=int(np.count_nonzero(was_flat)),
        not_converged=int(np.count_nonzero((state == _RUNNING) | (state == _STUCK))))


def find_k(scenario: Scenario,  # noqa: F821
           *, grid: Iterable[float] = DEFAULT_K_GRID, starts: int = 1000,
           seed: int = 0, max_iterations: int | None = None, progress: bool | None = None) -> KSearch:
    """The smallest ``k`` of a grid for which the goal is the only minimum found.

    Runs :func:`critical_points` on the scenario's world, goal, vehicle radius and ``eps``
    for each ``k`` of the grid in ascending order, with the same starts and seed, and stops
    at the first ``k`` whose search finds no spurious minimum. A search, not a proof: it
    finds the critical points its starts converge to.

    Parameters
    ----------
    scenario : Scenario
        Its ``k`` is ignored.
    grid : iterable of float
        Positive, finite values of ``k`` (sorted and deduplicated here).
    starts, seed, max_iterations
        As for :func:`critical_points`.
    progress : bool, optional
        Show a progress bar over the grid on stderr (default: when stderr is a terminal).

    Returns
    -------
    KSearch

    Raises
    ------
    DipolarNavError
        If the grid is empty or holds a value that is not a positive finite number.
    """
    if not (callable(getattr(scenario, "field", None)) and hasattr(scenario, "start")):
        raise TypeError(f"scenario must be a Scenario, got {type(scenario).__name__}")
    ks = _k_grid(grid)
    progress = check_flag(progress, "progress", allow_none=True)
    show = progress if progress is not None else sys.stderr.isatty()
    bar = ProgressBar(len(ks), "finding k", unit="k values") if show else None
    results = []
    best = None
    for i, k in enumerate(ks):
        if bar:
            bar.label = f"finding k, trying {k:g}"
            bar.update(i, force=True)
        field = scenario.replace(k=k).field()
        found = critical_points(field, starts=starts, seed=seed, max_iterations=max_iterations,
                                progress=False)
        results.append(found)
        if found.goal_is_only_minimum:
            best = k
            break
    if bar:
        bar.close(len(ks) if best is None else len(results))
    return KSearch(scenario=scenario, grid=ks, results=tuple(results), k=best)


# -- pieces ----------------------------------------------------------------------------------
_RUNNING, _CONVERGED, _STUCK, _FLAT = 0, 1, 2, 3


def _newton(field: DipolarField, P: np.ndarray, descent: np.ndarray, max_iterations: int,
            update: Callable[[int], None] | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Safeguarded Newton iterations on grad V = 0 from every row of ``P`` at once.

    Rows with ``descent`` set take the saddle-free Newton step (the Hessian's eigenvalues
    replaced by their magnitudes: a descent direction of V, so these runs end at minima);
    where the Hessian proves to be numerical noise (V numerically flat) they follow the
    normalised gradient instead, until the Hessian predicts the gradient's change again.
    The other rows take Levenberg-Marquardt steps on |grad V|^2 (the plain Newton step when
    it lowers |grad V|; they converge to critical points of every kind). Every step is cut
    to a per-row trust length (at most R / 10) and to half the clearance, so no iterate
    leaves free space. A run converges when its Newton step is shorter than ``1e-9 R`` and
    the point passes :func:`_verify`.

    Returns the final points, each row's state, and which rows were flagged as flat.
    """
    with np.errstate(all="ignore"):  # non-finite values are caught and their runs stopped
        return _newton_iterations(field, P, descent, max_iterations, update)


def _newton_iterations(field: DipolarField, P: np.ndarray, descent: np.ndarray,
                       max_iterations: int, update: Callable[[int], None] | None
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    world, r = field.world, field.vehicle_radius
    R = world.radius
    P = P.copy()
    n = len(P)
    state = np.full(n, _RUNNING)
    trust = np.full(n, 0.02 * R)
    damping = np.zeros(n)
    flat = np.zeros(n, dtype=bool)  # descent rows following the gradient
    was_flat = np.zeros(n, dtype=bool)
    for it in range(max_iterations + 1):
        if update:
            update(it)
        idx = np.flatnonzero(state == _RUNNING)
        if idx.size == 0:
            break
        X = P[idx]
        clear = world.distances(X, r).min(axis=1)
        with np.errstate(all="ignore"):
            g = field.gradient(X)
            H = field.hessian(X)
        ok = np.isfinite(g).all(axis=1) & np.isfinite(H).all(axis=(1, 2))
        g, H = np.where(ok[:, None], g, 0.0), np.where(ok[:, None, None], H, np.eye(3))
        lam, U = np.linalg.eigh(H)
        top = np.abs(lam).max(axis=1, keepdims=True)
        ok &= top[:, 0] > 0
        floor = np.maximum(1e-12 * top, np.finfo(float).tiny)
        down = descent[idx]
        lam = np.where(down[:, None], np.abs(lam), lam)
        lam = np.where(np.abs(lam) < floor, np.where(lam < 0, -floor, floor), lam)
        gu = np.einsum("nji,nj->ni", U, g)
        newton = -np.einsum("nij,nj->ni", U, gu / lam)
        length = np.linalg.norm(newton, axis=1)
        ok &= np.isfinite(length)

        # Converged? A tiny Newton step, checked against the gradient around the point.
        small = np.flatnonzero(ok & (length <= STEP_TOLERANCE * R))
        if small.size:
            rel, _, _ = _verify(field, X[small] + newton[small])
            good = rel <= RELATIVE_GRADIENT_TOLERANCE
            P[idx[small[good]]] = X[small[good]] + newton[small[good]]
            state[idx[small[good]]] = _CONVERGED
            # A tiny step where the gradient is not small: flat V (or a non-zero minimum of
            # |grad V| for the Newton rows). Descent rows go on along the gradient.
            bad = small[~good]
            flat[idx[bad[down[bad]]]] = True
            state[idx[bad[~down[bad]]]] = _FLAT
        if it == max_iterations:
            break
        live = ok & (state[idx] == _RUNNING)
        follow = flat[idx] & down

        gnorm = np.linalg.norm(g, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            gradient_step = -g / gnorm[:, None]
        # Newton rows: Levenberg-Marquardt, lam / (lam^2 + mu) per eigenvalue (mu = 0 is
        # the Newton step), so a step still lowers |grad V| near a singular Hessian.
        mu = damping[idx, None] * top**2
        with np.errstate(all="ignore"):
            lm = -np.einsum("nij,nj->ni", U, gu * lam / (lam**2 + mu))
        step = np.where(down[:, None], np.where(follow[:, None], gradient_step, newton), lm)
        length = np.linalg.norm(step, axis=1)
        cap = np.minimum(trust[idx], 0.5 * clear)
        with np.errstate(invalid="ignore", divide="ignore"):
            shrink = np.where(follow, cap, np.where(length > cap, cap / length, 1.0))
        step = np.where(live[:, None], shrink[:, None] * step, 0.0)
        live &= np.isfinite(step).all(axis=1)
        step = np.where(live[:, None], step, 0.0)
        trial = X + step
        with np.errstate(all="ignore"):
            g_trial = field.gradient(trial)
        # Descent rows: halve the trust length when the gradient turns back along the step,
        # grow it otherwise. Newton rows: accept a step only if |grad V| falls (meaningful
        # where V is flat too: the gradient is computed with its scale factored out).
        turned = np.einsum("ni,ni->n", g_trial, step) > 0
        worse = np.linalg.norm(g_trial, axis=1) > gnorm
        accept = live & (down | ~worse)
        grow = np.where(down, np.where(turned, 0.5, 1.5), np.where(accept, 2.0, 0.5))
        trust[idx] = np.clip(grow * trust[idx], 1e-12 * R, 0.1 * R)
        damping[idx] = np.where(down | accept, damping[idx] / 4, np.maximum(damping[idx] * 8, 1e-8))
        # A gradient-following row returns to Newton once the Hessian predicts the change of
        # the gradient over the step to 10 %.
        predicted = np.einsum("nij,nj->ni", H, step)
        actual = g_trial - g
        trusted = np.linalg.norm(actual - predicted, axis=1) <= 0.1 * np.linalg.norm(actual, axis=1)
        was_flat[idx[follow]] = True
        flat[idx[follow & trusted]] = False
        P[idx[accept]] = trial[accept]
        new_clear = world.distances(P[idx], r).min(axis=1)
        state[idx[~ok | (new_clear <= 1e-9 * R)]] = _STUCK
    return P, state, was_flat


def _count_of(n: int, one: str, many: str) -> str:
    return f"{n} {one if n == 1 else many}"


def _count(value: Any, name: str, *, minimum: int, maximum: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        kind = "a positive" if minimum == 1 else "a non-negative"
        raise DipolarNavError(f"{name}: must be {kind} integer, got {describe(value)}")
    if maximum is not None and value > maximum:  # before anything is allocated
        why = ("this search holds in memory (each start is followed in arrays of a few "
               "hundred bytes)" if name == "starts" else "this search allows (a start that "
               "never converges is followed that long)")
        raise DipolarNavError(f"{name}: {describe(int(value))} is more than the {maximum} {why}")
    return int(value)

