r"""The dipolar navigation function (the paper's eq. 3, docs/mathematics.md), vectorised NumPy.

This is the readable, analytic definition of the field. The simulator's hot path
(:mod:`dipolarnav._kernel`) evaluates the same formulas point by point, and the tests hold
the two against each other and against finite differences.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._errors import DipolarNavError, FreeSpaceError
from ._world import Pose, World, _positive, _where
from .kinematics import heading

__all__ = ["ClassicField", "DipolarField"]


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
        self.vehicle_radius = _positive(vehicle_radius, "vehicle_radius", allow_zero=True)
        self.k = _positive(k, "k")
        self.eps = _positive(eps, "eps")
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
        p = np.asarray(p, dtype=float)
        if p.shape[-1:] != (3,) or p.ndim > 2:
            raise DipolarNavError(f"p must have shape (3,) or (N, 3), got {p.shape}")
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

    def _terms(self, p: np.ndarray) -> dict[str, np.ndarray]:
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
        log_gk = self.k * log_gamma
        log_D = np.logaddexp(log_gk, log_B)
        # S = grad(B) / B, one pass over the obstacles.
        S = (2 * self._dipole * xn / H)[..., None] * self._normal
        S = S + np.einsum("...ij,...i->...j", 2 * dc, 1 / g) - (2 / b0)[..., None] * p
        return dict(d=d, gamma=gamma, xn=xn, H=H, dc=dc, g=g, b0=b0, S=S,
                    log_gamma=log_gamma, log_D=log_D, log_ratio=log_B - log_gk,
                    rho=np.exp(log_B - log_D),  # B / D
                    q=np.exp(log_gk - log_D),  # gamma^k / D
                    Da=np.exp(-log_D / self.k))  # D^(-1/k)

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
