r"""The dipolar navigation function (the paper's eq. 3, docs/mathematics.md), vectorised NumPy.

This is the readable, analytic definition of the field. The simulator's hot path
(:mod:`dipolarnav.engines._kernel`) evaluates the same formulas point by point, and the tests hold
the two against each other and against finite differences.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .._errors import DipolarNavError, FreeSpaceError
from ._limits import as_points, check_exponent, check_length, check_number
from ._world import Pose, World, _where
from .kinematics import heading

__all__ = ["ClassicField", "DipolarField", "flat_field_problem", "representable_k"]


class DipolarField:
    r"""The dipolar navigation function of a world and a goal pose.

    .. math::

        V(p) = \frac{\gamma}{\left(\gamma^k + H\,G\,\beta_0\right)^{1/k}}, \qquad
        \gamma = |p - p_d|^2, \quad H = \varepsilon + (n \cdot (p - p_d))^2,

    with :math:`G = \prod_i g_i`, :math:`g_i = |p - c_i|^2 - (r + r_i)^2`,
    :math:`\beta_0 = (R - r)^2 - |p|^2` and :math:`n = h(\phi_d)` the goal heading.
    :math:`V = 0` at the goal, :math:`V = 1` on the obstacles and the boundary, and the
    integral lines of :math:`-\nabla V` reach the goal tangent to :math:`n`.

    With :math:`B = H G \beta_0` and :math:`D = \gamma^k + B` the gradient is

    .. math::

        \nabla V = B\, D^{-1/k - 1} \left(\nabla\gamma - \frac{\gamma}{k}\, S\right), \qquad
        S = \frac{\nabla B}{B} = \frac{\nabla H}{H} + \sum_i \frac{\nabla g_i}{g_i}
            + \frac{\nabla \beta_0}{\beta_0},

    which costs one pass over the obstacles. :math:`B`, :math:`D` and :math:`\gamma^k` are
    handled through their logarithms (:math:`\log B = \log H + \sum_i \log g_i + \log\beta_0`),
    so the field stays finite for many obstacles, large coordinates and large :math:`k`.

    Parameters
    ----------
    world : World
        Workspace and obstacles. Obstacles must be disjoint and inside the workspace with
        room for the vehicle (see :meth:`World.validate`).
    goal : Pose
        Goal position :math:`p_d` and attitude :math:`\phi_d` (only its heading :math:`n`
        enters the field).
    vehicle_radius : float
        Radius :math:`r` of the vehicle's bounding sphere, non-negative.
    k : float
        Tuning exponent, positive; it must be large enough for the field to have no
        spurious minima (docs/mathematics.md, "Known behaviours of the law").
    eps : float
        The small positive constant in :math:`H`.

    Raises
    ------
    ValueError
        If a parameter is not positive and finite, the world is invalid, or the goal is not
        in free space (:class:`~dipolarnav.FreeSpaceError`).

    Examples
    --------
    >>> from dipolarnav import DipolarField, Pose, Sphere, World
    >>> world = World(50.0, [Sphere((-20, 0, 0), 8)])
    >>> field = DipolarField(world, Pose(), vehicle_radius=1.0, k=4, eps=0.1)
    >>> float(field.value([0, 0, 0]))
    0.0
    >>> field.gradient([[-5, 1, 0], [3, 0, 2]]).shape
    (2, 3)
    """

    def __init__(self, world: World, goal: Pose, *, vehicle_radius: float, k: float,
                 eps: float):
        if not isinstance(world, World):
            raise TypeError(f"world must be a World, got {type(world).__name__}")
        if not isinstance(goal, Pose):
            raise TypeError(f"goal must be a Pose, got {type(goal).__name__}")
        self.world = world
        self.goal = goal
        self.vehicle_radius = check_length(vehicle_radius, "vehicle_radius", bound="non-negative")
        self.k = check_exponent(k, "k")
        self.eps = check_number(eps, "eps")
        problems = world.validate(self.vehicle_radius)
        if problems:
            raise DipolarNavError("invalid world: " + "; ".join(problems))
        world.check_free(goal.position, self.vehicle_radius, "goal position")
        self._goal_position = np.array(goal.position, dtype=float)
        self._normal = heading(goal.attitude)
        self._centers = world.centers
        self._grown_sq = (world.radii + self.vehicle_radius) ** 2
        self._inner_sq = (world.radius - self.vehicle_radius) ** 2
        self._dipole = 1.0  # weight of (n . (p - p_d))^2 in H; ClassicField sets 0

    @property
    def normal(self) -> np.ndarray:
        """The goal heading :math:`n = h(\\phi_d)`, normal of the dipole plane."""
        return self._normal.copy()

    def __repr__(self) -> str:
        return (f"DipolarField(world=World(radius={self.world.radius:g}, "
                f"{len(self.world.obstacles)} obstacles), goal={self.goal!r}, "
                f"vehicle_radius={self.vehicle_radius:g}, k={self.k:g}, eps={self.eps:g})")

    # -- pieces -----------------------------------------------------------------------
    def _points(self, p: ArrayLike) -> np.ndarray:
        p = as_points(p, "p")
        if not np.all(np.isfinite(p)):
            raise DipolarNavError(f"p must be finite, got {p.tolist()}")
        return p

    def _check_free(self, p: np.ndarray, g: np.ndarray, b0: np.ndarray) -> None:
        """Raise FreeSpaceError naming the obstacle or the boundary of the first bad point."""
        bad = np.concatenate([g, b0[..., None]], axis=-1) <= 0
        if not bad.any():
            return
        pts = np.atleast_2d(p)
        bad2 = np.atleast_2d(bad)
        row = int(np.flatnonzero(bad2.any(axis=1))[0])
        col = int(np.flatnonzero(bad2[row])[0])
        label = "point" if p.ndim == 1 else f"point {row}"
        raise FreeSpaceError(
            f"{label} {pts[row].tolist()} is not in free space: the vehicle's sphere "
            f"(radius {self.vehicle_radius:g}) {_where(self.world, col)}"
        )

    def _k_free_terms(self, p: np.ndarray) -> dict[str, np.ndarray]:
        """The pieces of the field that do not depend on ``k``."""
        d = p - self._goal_position
        gamma = np.einsum("...i,...i->...", d, d)
        xn = d @ self._normal
        H = self.eps + self._dipole * xn**2
        dc = p[..., None, :] - self._centers  # (..., m, 3)
        g = np.einsum("...ij,...ij->...i", dc, dc) - self._grown_sq  # (..., m)
        b0 = self._inner_sq - np.einsum("...i,...i->...", p, p)
        self._check_free(p, g, b0)
        # Work with logarithms: G and gamma**k over- or underflow for many obstacles, large
        # coordinates or large k, while the ratios below stay in [0, 1].
        with np.errstate(divide="ignore"):
            log_gamma = np.log(gamma)
        log_B = np.log(H) + np.sum(np.log(g), axis=-1) + np.log(b0)
        # S = grad(B) / B, one pass over the obstacles.
        S = (2 * self._dipole * xn / H)[..., None] * self._normal
        S = S + np.einsum("...ij,...i->...j", 2 * dc, 1 / g) - (2 / b0)[..., None] * p
        return dict(d=d, gamma=gamma, xn=xn, H=H, dc=dc, g=g, b0=b0, S=S,
                    log_gamma=log_gamma, log_B=log_B)

    def _terms(self, p: np.ndarray, k: float | np.ndarray | None = None) -> dict[str, np.ndarray]:
        t = self._k_free_terms(p)
        k = self.k if k is None else k
        log_gk = k * t["log_gamma"]
        log_D = np.logaddexp(log_gk, t["log_B"])
        return t | dict(log_D=log_D, log_ratio=t["log_B"] - log_gk,
                        rho=np.exp(t["log_B"] - log_D),  # B / D
                        q=np.exp(log_gk - log_D),  # gamma^k / D
                        Da=np.exp(-log_D / k))  # D^(-1/k)

    # -- public -----------------------------------------------------------------------
    def value(self, p: ArrayLike) -> np.ndarray:
        """The potential :math:`V(p)`.

        Parameters
        ----------
        p : array_like, shape (3,) or (N, 3)
            Points in free space.

        Returns
        -------
        ndarray, shape () or (N,)

        Raises
        ------
        FreeSpaceError
            If a point is not in free space (the message names the obstacle or boundary).
        """
        t = self._terms(self._points(p))
        # V = (1 + B / gamma^k)^(-1/k), through log1p(exp(.)): never above 1 by rounding.
        return np.exp(-np.logaddexp(0.0, t["log_ratio"]) / self.k)

    def gradient(self, p: ArrayLike) -> np.ndarray:
        r"""The gradient :math:`\nabla V(p)`.

        Parameters
        ----------
        p : array_like, shape (3,) or (N, 3)

        Returns
        -------
        ndarray, shape (3,) or (N, 3)

        Raises
        ------
        FreeSpaceError
            If a point is not in free space.
        """
        t = self._terms(self._points(p))
        scale = t["Da"] * t["rho"]  # B D^(-1/k - 1)
        return scale[..., None] * (2 * t["d"] - (t["gamma"] / self.k)[..., None] * t["S"])

    def hessian(self, p: ArrayLike) -> np.ndarray:
        r"""The Hessian :math:`\nabla^2 V(p)`, analytic.

        With :math:`a = 1/k`, :math:`r = B / \gamma^k` (so :math:`V = (1 + r)^{-a}`),
        :math:`\rho = B / D = r / (1 + r)` and :math:`\ell = \nabla \log r = S - k \nabla\gamma / \gamma`,

        .. math::

            \nabla^2 V = -a V \rho \left[\frac{\nabla^2 r}{r} - (1 + a)\,\rho\,\ell\,\ell^T\right],
            \qquad
            \frac{\nabla^2 r}{r} = \frac{\nabla^2 B}{B}
              - \frac{k}{\gamma}(S\,\nabla\gamma^T + \nabla\gamma\,S^T)
              + \frac{k(k+1)}{\gamma^2}\nabla\gamma\,\nabla\gamma^T - \frac{2k}{\gamma} I,

        .. math::

            \frac{\nabla^2 B}{B} = \sum_f \frac{\nabla^2 f}{f}
              + \sum_{f \ne f'} \frac{\nabla f\,\nabla f'^T}{f f'},

        the sums running over the factors :math:`f \in \{H, g_1, \dots, g_m, \beta_0\}` of
        :math:`B`; :math:`\nabla^2 V = 2 B^{-a} I` at the goal. Every term carries
        :math:`\rho`, so the Hessian keeps its relative accuracy where :math:`B \ll \gamma^k`
        (:math:`V = 1 - \rho / k` to first order), and the pairs :math:`f \ne f'` avoid the
        cancellation of :math:`S S^T` against the squares near a surface.

        Parameters
        ----------
        p : array_like, shape (3,) or (N, 3)

        Returns
        -------
        ndarray, shape (3, 3) or (N, 3, 3)

        Raises
        ------
        FreeSpaceError
            If a point is not in free space.
        """
        t = self._terms(self._points(p))
        k, a = self.k, 1 / self.k
        n = self._normal
        eye = np.eye(3)
        gamma, S, rho, Da = t["gamma"], t["S"], t["rho"], t["Da"]
        gg = 2 * t["d"]

        def outer(u, v):
            return u[..., :, None] * v[..., None, :]

        # Hess B / B, the pairs a_f a_f'^T (a_f = grad f / f) from exclusive prefix sums.
        w = self._dipole  # 0 for the classic field: H = 1
        aH = (2 * w * t["xn"] / t["H"])[..., None] * n
        ag = 2 * t["dc"] / t["g"][..., None]  # (..., m, 3)
        a0 = -2 * self._points(p) / t["b0"][..., None]
        a_f = np.concatenate([aH[..., None, :], ag, a0[..., None, :]], axis=-2)
        earlier = np.zeros_like(a_f)
        earlier[..., 1:, :] = np.cumsum(a_f[..., :-1, :], axis=-2)
        pairs = np.einsum("...mi,...mj->...ij", a_f, earlier)
        hess_B = (pairs + np.swapaxes(pairs, -1, -2)
                  + (2 * w / t["H"])[..., None, None] * outer(n, n)
                  + (2 * np.sum(1 / t["g"], axis=-1) - 2 / t["b0"])[..., None, None] * eye)

        # Everything times gamma: T1 = gamma Hess r / r, T2 = gamma ell ell^T.
        g_safe = np.where(gamma > 0, gamma, 1.0)[..., None]
        T1 = (gamma[..., None, None] * hess_B - k * (outer(S, gg) + outer(gg, S))
              + k * (k + 1) * outer(gg, gg / g_safe) - 2 * k * eye)
        w = gamma[..., None] * S - k * gg
        T2 = outer(w, w / g_safe)
        hess = -(a * Da * rho)[..., None, None] * (T1 - ((1 + a) * rho)[..., None, None] * T2)
        return np.where((gamma > 0)[..., None, None], hess, 2 * Da[..., None, None] * eye)


class ClassicField(DipolarField):
    r"""The Koditschek-Rimon navigation function: the dipolar field without the dipole.

    .. math::

        V(p) = \frac{\gamma}{\left(\gamma^k + G\,\beta_0\right)^{1/k}},

    that is :class:`DipolarField` with :math:`H = 1`. Its integral lines reach the goal from
    every direction, so a vehicle that follows it arrives with whatever heading its path
    ends with; it is here to show what the dipole term buys.

    Parameters
    ----------
    world, goal, vehicle_radius, k
        As for :class:`DipolarField` (the goal's attitude still sets :math:`n`, which the
        law's dipole side :math:`s = \mathrm{sgn}(n \cdot (p - p_d))` uses).

    Examples
    --------
    >>> from dipolarnav import ClassicField, DipolarField, Pose, World
    >>> classic = ClassicField(World(50.0), Pose(), vehicle_radius=1.0, k=4)
    >>> dipolar = DipolarField(World(50.0), Pose(), vehicle_radius=1.0, k=4, eps=0.1)
    >>> p = [[0, 2, 0], [2, 0, 0]]                  # across the dipole axis, on it
    >>> classic.value(p).round(4).tolist()          # the same in every direction
    [0.5573, 0.5573]
    >>> dipolar.value(p).round(4).tolist()          # high across the axis, low along it
    [0.8477, 0.3992]
    """

    def __init__(self, world: World, goal: Pose, *, vehicle_radius: float, k: float):
        super().__init__(world, goal, vehicle_radius=vehicle_radius, k=k, eps=1.0)
        self._dipole = 0.0

    def __repr__(self) -> str:
        return (f"ClassicField(world=World(radius={self.world.radius:g}, "
                f"{len(self.world.obstacles)} obstacles), goal={self.goal!r}, "
                f"vehicle_radius={self.vehicle_radius:g}, k={self.k:g})")


def _value_and_slope(field: DipolarField, point: np.ndarray, k: np.ndarray):
    """V and |grad V| at one point for many exponents ``k`` at once (the same formulas as
    :meth:`DipolarField.value` and :meth:`DipolarField.gradient`)."""
    with np.errstate(over="ignore", under="ignore"):
        t = field._terms(point, np.asarray(k, dtype=float)[:, None])
        value = np.exp(-np.logaddexp(0.0, t["log_ratio"]) / k[:, None])[:, 0]
        scale = (t["Da"] * t["rho"])[:, 0]
        direction = 2 * t["d"] - (t["gamma"] / k)[:, None] * t["S"]
        slope = scale * np.linalg.norm(direction, axis=-1)
    return value, slope


def _flat(value: np.ndarray, slope: np.ndarray, length: float) -> np.ndarray:
    """Where V cannot resolve the way to the goal: V rounds to 0 or 1, |grad V| is zero or
    subnormal, or V changes by less than its own resolution over the whole distance."""
    tiny = np.finfo(float).tiny
    return ((value <= 0) | (value >= 1) | ~(slope >= tiny)
            | (slope * length < np.spacing(np.maximum(value, tiny))))


def representable_k(field: DipolarField, point: ArrayLike) -> tuple[float, float] | None:
    """The range of ``k`` (within the documented limits) for which the field is not
    numerically flat at ``point`` (see :func:`flat_field_problem`), or ``None`` if none is.

    Sampled on a grid of 40 values per decade, so its ends are good to about 6%.
    """
    from ._limits import K_MAX, K_MIN

    p = field._points(point)
    ks = np.logspace(np.log10(K_MIN), np.log10(K_MAX), 40 * 12 + 1)
    value, slope = _value_and_slope(field, p, ks)
    ok = ~_flat(value, slope, float(np.linalg.norm(p - field._goal_position)))
    if not ok.any():
        return None
    return float(ks[ok][0]), float(ks[ok][-1])


def flat_field_problem(field: DipolarField, point: ArrayLike, *, name: str = "k") -> str | None:
    """Why the field is numerically flat at ``point`` in double precision, or ``None``.

    Flat means: :math:`V` rounds to 0 or to 1 there, or :math:`|\nabla V|` underflows, or
    :math:`V` changes by less than its own resolution over the whole distance to the goal.
    Then the law has no direction to follow (the vehicle flies straight on), or the
    Lyapunov check cannot see :math:`V` change. The message says which ``k`` would be
    representable there (:func:`representable_k`).

    Parameters
    ----------
    field : DipolarField
    point : array_like, shape (3,)
        A point in free space (the start of a run).
    name : str
        What to call ``k`` in the message (``"field.k"`` for a scenario file).

    Returns
    -------
    str or None
    """
    p = field._points(point)
    length = float(np.linalg.norm(p - field._goal_position))
    if length == 0:
        return None  # at the goal V = 0 exactly, as it should be
    k = np.array([field.k])
    value, slope = _value_and_slope(field, p, k)
    if not _flat(value, slope, length)[0]:
        return None
    v, g = float(value[0]), float(slope[0])
    if g == 0:
        what = ("|grad V| = 0 in double precision, so the law has no direction to follow and "
                "the vehicle flies straight on")
    elif not g >= np.finfo(float).tiny:
        what = (f"|grad V| = {g:.3g} is subnormal in double precision: the law's speed term "
                f"k_z |grad V|^2 is 0 and its direction is imprecise")
    elif v >= 1:  # the law still follows grad V; only what is measured on V is blind
        what = ("V = 1.0 to the last bit, so the Lyapunov check cannot see V change until it "
                "falls below 1 - 1.1e-16; the law still follows grad V")
    elif v <= 0:
        what = "V = 0.0 as at the goal, so the Lyapunov check cannot see V change"
    else:
        what = (f"|grad V| = {g:.3g} changes V = {v:.17g} by less than its resolution over the "
                f"{length:.3g} to the goal")
    span = representable_k(field, p)
    fix = (f"k from {span[0]:.2g} to {span[1]:.2g} is representable there" if span is not None
           else "no k is: rescale the world (lengths nearer 1 to 1000)")
    return (f"{name} = {field.k:g}: the field is numerically flat at {p.tolist()} "
            f"({what}); {fix}")
