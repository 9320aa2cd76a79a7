r"""The fleet in plain NumPy: every vehicle's field, its law, and the closed loop (the oracle).

Readable, :math:`O(N^2)` per evaluation, no compiled code: the definition that later,
faster implementations are tested against.

The field of vehicle :math:`i`
------------------------------
Vehicle :math:`i` (position :math:`p_i`, goal :math:`p_{di}`, goal heading :math:`n_i`,
radius :math:`r_i`) flies

.. math::

    V_i = \frac{A_i}{\left(A_i^k + H_i\, G_i\, C_i\, \beta_{0i}\right)^{1/k}}, \qquad
    A_i = \gamma_i + f_i,

where, as for one vehicle, :math:`\gamma_i = |p_i - p_{di}|^2`,
:math:`H_i = \varepsilon + (n_i \cdot (p_i - p_{di}))^2`,
:math:`G_i = \prod_l \left(|p_i - c_l|^2 - (r_i + \rho_l)^2\right)` over the static obstacles
and :math:`\beta_{0i} = (R - r_i)^2 - |p_i|^2`. The other vehicles enter through

.. math::

    s_{ij} = |p_i - p_j|^2 - (r_i + r_j)^2, \qquad S_{ij} = d_s^2 - (r_i + r_j)^2, \qquad
    b_{ij} = \sigma\!\left(\frac{s_{ij}}{S_{ij}}\right), \qquad C_i = \prod_{j \ne i} b_{ij},

with the saturation :math:`\sigma(x) = 1 - (1 - x)^3 = x\,(3 - 3x + x^2)` for
:math:`0 \le x < 1` and :math:`\sigma(x) = 1` for :math:`x \ge 1`: zero at contact, one (and
flat to second order) at the sensing sphere :math:`|p_i - p_j| = d_s`, so a vehicle farther
than :math:`d_s` has no influence at all and the field is twice differentiable there. The
cooperation term

.. math::

    f_i = Y\,\phi(C_i / X), \qquad \phi(y) = 1 - 3y^2 + 2y^3 = (1 - y)^2 (1 + 2y)
    \ \ (y < 1), \qquad \phi(y) = 0\ \ (y \ge 1),

keeps :math:`V_i` away from zero while a neighbour is close, so that a vehicle sitting at
its goal still gives way (:math:`V_i \to 1` at every contact, also at the goal). With no
vehicle within :math:`d_s`, :math:`C_i = 1`, :math:`f_i = 0` and :math:`V_i` is the
single-vehicle field.

The gradient with respect to :math:`p_i` (the others held where they are) has the closed
form of the single field with :math:`A` in place of :math:`\gamma`: with
:math:`B = H G C \beta_0` and :math:`D = A^k + B`,

.. math::

    \nabla_i V_i = B\,D^{-1/k-1}\left(\nabla A - \frac{A}{k}\,\frac{\nabla B}{B}\right),
    \qquad
    \frac{\nabla B}{B} = \frac{2 (n\cdot(p - p_d))\, n}{H}
      + \sum_l \frac{2 (p - c_l)}{g_l} - \frac{2 p}{\beta_0} + T,

.. math::

    T = \frac{\nabla C}{C} = \sum_j \frac{\sigma'(x_{ij})}{\sigma(x_{ij})}
        \frac{2 (p_i - p_j)}{S_{ij}}, \qquad
    \nabla A = 2 (p - p_d) + Y\, 6 y^2 (y - 1)\, T \quad (y = C / X < 1),

and :math:`\sigma'(x) = 3 (1 - x)^2`. :math:`B`, :math:`C`, :math:`D` and :math:`A^k` are
handled through their logarithms, so the products neither over- nor underflow.
:math:`\sigma` is evaluated in its factored form, exact to round-off near contact; and the
sums over the neighbours run in index order (a sequential sum), so that a vehicle beyond
:math:`d_s`, whose terms are exact zeros, leaves every other vehicle's field bit-identical.

The law and the run
-------------------
Each vehicle applies the single-vehicle law to :math:`\nabla_i V_i` with its own goal,
dipole normal and gains. :func:`reference_fleet_run` integrates all vehicles together with
classical RK4, the law evaluated at every stage. A contact between two vehicles ends both
vehicles' runs (they leave the world); a vehicle that has reached its goal keeps flying its
law, and counts as reached from its first arrival.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from .._errors import DipolarNavError, FreeSpaceError
from ..laws import LAWS, LawGains
from ..laws._controller import sgn
from ..laws._speed import speed_bound_reference
from ..model.kinematics import heading, state_derivative
from ..results._trajectory import Status
from ..scenarios._scenario import Scenario

__all__ = [
    "FleetFieldValues",
    "FleetReferenceRun",
    "fleet_commands",
    "fleet_derivative",
    "fleet_field",
    "reference_fleet_run",
]


@dataclass(frozen=True)
class FleetFieldValues:
    r"""Every vehicle's field at one configuration of the fleet.

    Attributes
    ----------
    value : ndarray, shape (N,)
        :math:`V_i(p_i)`.
    gradient : ndarray, shape (N, 3)
        :math:`\nabla_i V_i`, with respect to vehicle :math:`i`'s own position.
    C : ndarray, shape (N,)
        The product of the vehicle terms :math:`C_i` (1 with no vehicle within :math:`d_s`).
    f : ndarray, shape (N,)
        The cooperation term :math:`f_i`.
    """

    value: np.ndarray
    gradient: np.ndarray
    C: np.ndarray
    f: np.ndarray


class _FleetConstants:
    """The per-vehicle arrays of a fleet scenario, computed once."""

    def __init__(self, fleet: Scenario):
        if not isinstance(fleet, Scenario):
            raise TypeError(f"fleet must be a Scenario, got {type(fleet).__name__}")
        self.fleet = fleet
        n = fleet.n
        self.n = n
        self.goals = np.array([v.goal.position for v in fleet.vehicles], dtype=float)
        self.normals = heading(np.array([v.goal.attitude for v in fleet.vehicles], dtype=float))
        self.radii = fleet.radii
        world = fleet.world
        self.centers = world.centers
        self.grown_sq = (self.radii[:, None] + world.radii[None, :]) ** 2  # (N, m)
        self.inner_sq = (world.radius - self.radii) ** 2
        reach = self.radii[:, None] + self.radii[None, :]
        self.contact_sq = reach**2
        self.sense_span = fleet.sensing_radius**2 - reach**2  # S_ij, positive off the diagonal
        self.others = ~np.eye(n, dtype=bool)
        self.coordinated = fleet.coordination == "decentralized"
        # Each vehicle's k and the cooperation threshold, resolved once (k = "auto" asks a
        # certificate per vehicle) rather than at every evaluation.
        self.k = fleet.k if fleet.k_source == "given" else fleet.resolved_ks
        self.log_X = math.log(fleet.cooperation_threshold)
        gains = [fleet.gains(i) for i in range(n)]
        self.k_u = np.array([g[0] for g in gains])
        self.k_z = np.array([g[1] for g in gains])
        self.k_phi = np.array([g[2] for g in gains])  # (N, 3)
        self.law = LAWS[fleet.law]
        self.max_speed = math.inf if fleet.speed_bound is None else fleet.speed_bound
        self.approach_rate = math.inf if fleet.approach_rate is None else fleet.approach_rate
        self.max_rates = np.full(3, math.inf) if fleet.max_rates is None \
            else np.array(fleet.max_rates)
        self.goal_bank = np.array([v.goal.attitude[0] for v in fleet.vehicles], dtype=float)
        # The classic field: H = 1 (eps = 1 and no dipole term), the vehicle terms unchanged.
        self.classic = fleet.field_kind == "classic"
        self.eps = 1.0 if self.classic else fleet.eps
        self.dipole = 0.0 if self.classic else 1.0


def _sequential_sum(a: np.ndarray) -> np.ndarray:
    """Sum over axis 1 strictly in index order: inserting exact zeros changes nothing.

    (``np.sum`` sums pairwise, whose association depends on the number of terms.)
    """
    if a.shape[1] == 0:
        return np.zeros(a.shape[:1] + a.shape[2:])
    return np.cumsum(a, axis=1)[:, -1]


def _evaluate(c: _FleetConstants, positions: np.ndarray,
              active: np.ndarray) -> tuple[FleetFieldValues, dict[str, np.ndarray]]:
    """The field of every vehicle; NaN for a vehicle outside free space. Also the
    free-space functions, for the caller's checks."""
    fleet = c.fleet
    p = positions
    k = c.k  # one per vehicle, or the fleet's
    d = p - c.goals
    gamma = np.einsum("ij,ij->i", d, d)
    xn = np.einsum("ij,ij->i", d, c.normals)
    H = c.eps + c.dipole * xn**2
    dc = p[:, None, :] - c.centers[None, :, :]  # (N, m, 3)
    g = np.einsum("ijk,ijk->ij", dc, dc) - c.grown_sq  # (N, m)
    b0 = c.inner_sq - np.einsum("ij,ij->i", p, p)

    # Vehicle terms: x_ij = s_ij / S_ij; only active neighbours within d_s (x < 1) count.
    dp = p[:, None, :] - p[None, :, :]  # (N, N, 3), p_i - p_j
    s = np.einsum("ijk,ijk->ij", dp, dp) - c.contact_sq
    with np.errstate(divide="ignore", invalid="ignore"):
        x = s / c.sense_span
    near = c.others & active[None, :] & (x < 1.0)
    if not c.coordinated:
        near[:] = False
    xs = np.where(near, x, 0.5)  # a harmless stand-in where the term is 1
    q = 3.0 - 3.0 * xs + xs * xs  # sigma(x) = x q(x), q in [1, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        # log sigma: log(x) + log(q) near contact; log1p(-(1 - x)^3) near the sensing sphere,
        # where x q would round above 1 (1 - x is exact there).
        log_b = np.where(near, np.where(xs < 0.5, np.log(xs) + np.log(q),
                                        np.log1p(-(1.0 - xs) ** 3)), 0.0)
        ratio = np.where(near, 3.0 * (1.0 - xs) ** 2 / (xs * q) / c.sense_span, 0.0)
    # grad C / C, (N, 3); masked after the product: a neighbour's position may be NaN (a
    # stage point of a step that left free space), and 0 * NaN is NaN.
    T = _sequential_sum(np.where(near[:, :, None], ratio[:, :, None] * 2.0 * dp, 0.0))
    log_C = _sequential_sum(log_b)
    C = np.exp(log_C)
    y = np.exp(log_C - c.log_X)  # C / X
    coop = y < 1.0
    f = np.where(coop, fleet.Y * (1.0 - y) ** 2 * (1.0 + 2.0 * y), 0.0)
    grad_A = 2.0 * d + np.where(coop, fleet.Y * 6.0 * y * y * (y - 1.0), 0.0)[:, None] * T
    A = gamma + f

    with np.errstate(divide="ignore", invalid="ignore"):
        log_A = np.log(A)  # -inf at the goal with f = 0: V = 0 there
        log_B = np.log(H) + np.sum(np.log(g), axis=-1) + np.log(b0) + log_C
        S = ((2.0 * c.dipole * xn / H)[:, None] * c.normals
             + np.einsum("ijk,ij->ik", 2.0 * dc, 1.0 / g)
             - (2.0 / b0)[:, None] * p + T)
        log_Ak = k * log_A
        log_D = np.logaddexp(log_Ak, log_B)
        rho = np.exp(log_B - log_D)  # B / D
        Da = np.exp(-log_D / k)  # D^(-1/k)
        # V = (1 + B / A^k)^(-1/k), through softplus: never above 1 by rounding.
        V = np.exp(-np.logaddexp(0.0, log_B - log_Ak) / k)
        grad = (Da * rho)[:, None] * (grad_A - (A / k)[:, None] * S)
    # Outside free space (contact with an obstacle, the boundary or a neighbour) the field
    # is not defined: NaN, never a number from logs of negatives taken as zero.
    free = (np.all(g > 0, axis=-1) & (b0 > 0)
            & ~np.any(c.others & active[None, :] & (s <= 0) & c.coordinated, axis=1))
    V = np.where(free, V, np.nan)
    grad = np.where(free[:, None], grad, np.nan)
    return (FleetFieldValues(V, grad, C, f),
            dict(g=g, b0=b0, s=s))


def _positions(fleet: Scenario, positions: ArrayLike) -> np.ndarray:
    p = np.asarray(positions, dtype=float)
    if p.shape != (fleet.n, 3):
        raise DipolarNavError(f"positions must have shape ({fleet.n}, 3), got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise DipolarNavError(f"positions must be finite, got {p.tolist()}")
    return p


def _active(fleet: Scenario, active: ArrayLike | None) -> np.ndarray:
    if active is None:
        return np.ones(fleet.n, dtype=bool)
    a = np.asarray(active, dtype=bool)
    if a.shape != (fleet.n,):
        raise DipolarNavError(f"active must have shape ({fleet.n},), got {a.shape}")
    return a


def fleet_field(fleet: Scenario, positions: ArrayLike,
                active: ArrayLike | None = None) -> FleetFieldValues:
    r"""Every vehicle's field :math:`V_i` and gradient :math:`\nabla_i V_i` at once.

    Parameters
    ----------
    fleet : Scenario
    positions : array_like, shape (N, 3)
        The vehicles' positions :math:`p_i`.
    active : array_like of bool, shape (N,), optional
        The vehicles still in the world (default: all). An inactive vehicle is no
        neighbour of anyone; its own values are computed all the same.

    Returns
    -------
    FleetFieldValues

    Raises
    ------
    FreeSpaceError
        If an active vehicle is not in free space: it touches an obstacle, the boundary or
        (with ``coordination = "decentralized"``) another active vehicle. The message names
        both.
    """
    return _checked_field(_FleetConstants(fleet), positions, active)


def _checked_field(c: _FleetConstants, positions: ArrayLike,
                   active: ArrayLike | None) -> FleetFieldValues:
    p = _positions(c.fleet, positions)
    act = _active(c.fleet, active)
    values, parts = _evaluate(c, p, act)
    problem = _first_contact(c, parts, act)
    if problem is not None:
        i, what, gap = problem
        raise FreeSpaceError(f"vehicles[{i}] at {p[i].tolist()} is not in free space: it "
                             f"touches {what} (gap {gap:.6g})")
    return values


def _closest_on_segments(d0: np.ndarray, d1: np.ndarray) -> np.ndarray:
    """``min over tau in [0, 1] of |d0 + tau (d1 - d0)|``, elementwise over leading axes."""
    dd = d1 - d0
    den = np.einsum("...k,...k->...", dd, dd)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.clip(-np.einsum("...k,...k->...", d0, dd) / den, 0.0, 1.0)
    tau = np.where(den > 0, tau, 0.0)
    return np.linalg.norm(d0 + tau[..., None] * dd, axis=-1)


def _contacts(c: _FleetConstants, start: np.ndarray, end: np.ndarray,
              active: np.ndarray, movers: np.ndarray | None = None,
              ) -> list[tuple[int, str, float, tuple[float, int] | None]]:
    """Every vehicle of ``movers`` (default: ``active``) whose sphere touched something
    while it moved in a straight line from ``start`` to ``end`` (both vehicles of a pair
    moving together; the others are the ``active`` vehicles): ``(i, what, gap, world)``,
    ``what`` being ``"obstacle l"``, ``"boundary"`` or ``"vehicle j"``, with the smallest gap
    for each vehicle (a tie between the world and a vehicle goes to the vehicle, between
    vehicles to the lowest index), in index order; ``world`` the ``(gap, index)`` of the
    static world (the obstacle's index, -1 the boundary) where it touched that too (its
    clearance, also beside a vehicle's smaller gap), else None. The straight lines catch a
    step that jumps through an obstacle or another vehicle with both ends in free space."""
    world = c.fleet.world
    m = len(world.obstacles)
    dist_world = np.empty((c.n, m + 1))
    dist_world[:, :m] = (_closest_on_segments(start[:, None, :] - c.centers[None],
                                              end[:, None, :] - c.centers[None])
                         - c.radii[:, None] - world.radii[None, :])
    # The farthest point of a segment from the centre is an end.
    dist_world[:, m] = world.radius - c.radii - np.maximum(np.linalg.norm(start, axis=1),
                                                           np.linalg.norm(end, axis=1))
    gaps = (_closest_on_segments(start[:, None, :] - start[None, :, :],
                                 end[:, None, :] - end[None, :, :])
            - c.radii[:, None] - c.radii[None, :])
    gaps = np.where(c.others & active[None, :], gaps, np.inf)
    j_world = np.argmin(dist_world, axis=1)
    gw = dist_world[np.arange(c.n), j_world]
    j_vehicle = np.argmin(gaps, axis=1)
    gv = gaps[np.arange(c.n), j_vehicle]
    out = []
    movers = active if movers is None else movers
    for i in np.flatnonzero(movers & (np.minimum(gw, gv) <= 0)):
        to = -1 if j_world[i] == m else int(j_world[i])
        world = (float(gw[i]), to) if gw[i] <= 0 else None
        if gv[i] <= gw[i]:
            out.append((int(i), f"vehicle {j_vehicle[i]}", float(gv[i]), world))
        else:
            what = "boundary" if to < 0 else f"obstacle {to}"
            out.append((int(i), what, float(gw[i]), world))
    return out


def _first_contact(c: _FleetConstants, parts: dict[str, np.ndarray],
                   active: np.ndarray) -> tuple[int, str, float] | None:
    bad = ((np.any(parts["g"] <= 0, axis=-1) | (parts["b0"] <= 0)
            | np.any(c.others & active[None, :] & (parts["s"] <= 0), axis=1)) & active)
    if not bad.any():
        return None
    return _contact_named(c, parts, int(np.flatnonzero(bad)[0]))


def _contact_named(c: _FleetConstants, parts: dict[str, np.ndarray],
                   i: int) -> tuple[int, str, float]:
    g, b0, s = parts["g"][i], parts["b0"][i], parts["s"][i]
    if np.any(g <= 0):
        j = int(np.argmin(g))
        return i, f"obstacle {j}", float(g[j])
    if b0 <= 0:
        return i, "boundary", float(b0)
    s = np.where(c.others[i], s, np.inf)
    j = int(np.argmin(s))
    return i, f"vehicle {j}", float(s[j])


def _commands(c: _FleetConstants, states: np.ndarray, grad: np.ndarray) -> np.ndarray:
    """Each vehicle's ``[u, w1, w2, w3]``: the fleet's law (:data:`dipolarnav.laws.LAWS`,
    its NumPy reference) on the vehicle's gradient, with its own goal, side and gains."""
    p, phi = states[:, :3], states[:, 3:]
    d = p - c.goals
    side = sgn(np.einsum("ij,ij->i", d, c.normals))
    h = heading(phi)
    gamma = np.einsum("ij,ij->i", d, d)
    grad_sq = np.einsum("ij,ij->i", grad, grad)
    rates = np.empty((c.n, 3))
    F1 = np.empty(c.n)
    for i in range(c.n):  # per vehicle: each its own gains and goal bank
        F1[i] = speed_bound_reference(gamma[i], grad_sq[i], k_u=c.k_u[i], k_z=c.k_z[i],
                                      k_l=c.fleet.k_l, max_speed=c.max_speed,
                                      approach_rate=c.approach_rate)
        gains = LawGains(c.k_phi[i], c.max_rates, float(c.goal_bank[i]), c.fleet.level_angle)
        rates[i] = c.law.reference(phi[i], grad[i], side[i], gains)[0]
    u = -sgn(np.einsum("ij,ij->i", h, grad)) * F1
    return np.concatenate([u[:, None], rates], axis=1)


def fleet_commands(fleet: Scenario, states: ArrayLike,
                   active: ArrayLike | None = None) -> np.ndarray:
    r"""Every vehicle's inputs ``[u, w1, w2, w3]``: the single-vehicle law on its own field.

    .. math::

        u_i = -\operatorname{sgn}(h(\phi_i)\cdot\nabla_i V_i)\,
              \left(k_{u,i} |p_i - p_{di}|^2 + k_{z,i} |\nabla_i V_i|^2\right),

    (with the fleet's speed bound and linear term, if set) and the attitude rates of the
    fleet's law from :math:`\nabla_i V_i`, with
    :math:`s_i = \operatorname{sgn}(n_i\cdot(p_i - p_{di}))` and the vehicle's
    :math:`k_{\phi,i}`.

    Parameters
    ----------
    fleet : Scenario
    states : array_like, shape (N, 6)
    active : array_like of bool, shape (N,), optional
        As for :func:`fleet_field`.

    Returns
    -------
    ndarray, shape (N, 4)

    Raises
    ------
    FreeSpaceError
        If an active vehicle is not in free space.
    """
    s = np.asarray(states, dtype=float)
    if s.shape != (fleet.n, 6):
        raise DipolarNavError(f"states must have shape ({fleet.n}, 6), got {s.shape}")
    c = _FleetConstants(fleet)
    return _commands(c, s, _checked_field(c, s[:, :3], active).gradient)


def fleet_derivative(fleet: Scenario, states: ArrayLike,
                     active: ArrayLike | None = None) -> np.ndarray:
    r"""The fleet's state derivative: each vehicle's model
    :math:`\dot p_i = h(\phi_i) u_i`, :math:`\dot\phi_i = w_i` under its law.

    Parameters
    ----------
    fleet : Scenario
    states : array_like, shape (N, 6)
    active : array_like of bool, shape (N,), optional
        As for :func:`fleet_field`; inactive vehicles get a zero derivative (they stay
        where they left the world).

    Returns
    -------
    ndarray, shape (N, 6)
    """
    s = np.asarray(states, dtype=float)
    act = _active(fleet, active)
    out = state_derivative(s, fleet_commands(fleet, s, act))
    out[~act] = 0.0
    return out


@dataclass
class FleetReferenceRun:
    r"""A fleet run of :func:`reference_fleet_run`.

    Attributes
    ----------
    times : ndarray, shape (T,)
        ``step * time_step`` for every recorded state.
    states : ndarray, shape (T, N, 6)
        Every vehicle's state; a vehicle that has left the world keeps its last state in
        free space (the state at the start of the step in which it touched something).
    status : list of Status
        Per vehicle: ``COLLIDED`` (an obstacle or another vehicle: see ``contact``),
        ``LEFT_WORKSPACE`` (the boundary), ``DIVERGED`` (a non-finite state or command
        away from any contact), else ``REACHED`` if it ever came within
        ``position_tolerance`` of its goal, else ``TIMEOUT``. A contact outranks an
        earlier arrival.
    contact : list of str or None
        What the vehicle touched: ``"obstacle l"``, ``"boundary"``, ``"vehicle j"``.
    arrival_time : ndarray, shape (N,)
        First time within ``position_tolerance`` of the goal; NaN if never.
    end_time : ndarray, shape (N,)
        When the vehicle left the world, or stopped (``stopped``); NaN while it flies.
    min_gap : float
        Smallest gap :math:`|p_i - p_j| - r_i - r_j` between two vehicles in the world, over
        the recorded states (inf for one vehicle).
    min_gap_pair : tuple of int or None
        The pair ``(i, j)``, ``i < j``, and ``min_gap_time`` the time.
    min_gap_time : float
    conflicts : set of tuple of int
        The pairs ``(i, j)`` that came within the sensing radius of each other.
    collisions : list of tuple
        ``(i, j, time)`` for every contact between two vehicles.
    deadlock : bool
        Every vehicle in the world that had not arrived was stalled when the run ended
        (``STALLED``; see :func:`stall_check_steps`), or the run stopped there
        (``stop_on_deadlock``).
    jam_time : float
        The first time every vehicle on its way was stalled at once (NaN: never): a jam,
        which may still clear (the antipodal swaps show jams of up to 180 s that do).
    stopped : ndarray of bool, shape (N,)
        The vehicles that stopped (``DIVERGED``) at ``end_time`` and stood still in the
        world from then on, seen by the others; the others left it.
    arrival_attitude : ndarray, shape (N, 3)
        The attitude at the first arrival (NaN: never arrived).
    contact_gap : ndarray, shape (N,)
        Each vehicle's smallest gap to another vehicle at a contact found inside a step
        (inf: none), beside the recorded states' gaps in its ``min_separation``.
    contact_clearance : ndarray, shape (N,)
        Each vehicle's gap to the static world at a contact with it found inside a step
        (inf: none; also where a vehicle's gap was smaller, and is its contact), beside the
        recorded states' clearances in its ``min_clearance``.
    contact_clearance_to : ndarray of int, shape (N,)
        What it met: the obstacle's index, -1 the boundary.
    jumps : int
        Vehicles whose contact was found inside a step whose stage points left free space
        (a step of the integrator, not of the flow: the step check fails).
    """

    times: np.ndarray
    states: np.ndarray
    status: list[Status]
    contact: list[str | None]
    arrival_time: np.ndarray
    end_time: np.ndarray
    min_gap: float = math.inf
    min_gap_pair: tuple[int, int] | None = None
    min_gap_time: float = math.nan
    conflicts: set[tuple[int, int]] = field(default_factory=set)
    collisions: list[tuple[int, int, float]] = field(default_factory=list)
    deadlock: bool = False
    jam_time: float = math.nan
    stopped: np.ndarray | None = None
    arrival_attitude: np.ndarray | None = None
    contact_gap: np.ndarray | None = None
    contact_clearance: np.ndarray | None = None
    contact_clearance_to: np.ndarray | None = None
    jumps: int = 0

    @property
    def all_reached(self) -> bool:
        """Every vehicle ``REACHED``."""
        return all(s is Status.REACHED for s in self.status)

    @property
    def makespan(self) -> float:
        """The last first-arrival time, NaN unless every vehicle reached."""
        return float(np.max(self.arrival_time)) if self.all_reached else math.nan

    @property
    def sum_of_arrival_times(self) -> float:
        """The sum of first-arrival times, NaN unless every vehicle reached."""
        return float(np.sum(self.arrival_time)) if self.all_reached else math.nan


#: A vehicle is stalled when its closest approach to its goal improved by less than this
#: fraction over the stall window.
STALL_PROGRESS = 0.01
#: The stall window is checked at this many checkpoints.
STALL_CHECKPOINTS = 10


def stall_check_steps(fleet: Scenario) -> tuple[int, int]:
    """``(every, window)``: the stall check looks at the closest approaches every ``every``
    steps and compares them with those ``window`` checkpoints earlier (``(0, 0)``: no check).

    ``every * window`` is ``stall_window`` in steps, rounded; a window longer than the run
    never closes.
    """
    if fleet.stall_window <= 0:
        return 0, 0
    steps = min(fleet.stall_window / fleet.time_step, fleet.n_steps + 1.0)
    every = max(1, int(round(steps / STALL_CHECKPOINTS)))
    return every, STALL_CHECKPOINTS


def reference_fleet_run(fleet: Scenario, n_steps: int | None = None, *,
                        until_all_arrived: bool | None = None,
                        stop_on_deadlock: bool = False) -> FleetReferenceRun:
    r"""Plain RK4 of the whole fleet, the law evaluated at every stage.

    All vehicles in the world step together. After every step, each vehicle's motion over
    the step is taken as the straight line between its two states: a vehicle whose sphere
    touched an obstacle or the boundary on it leaves the world; two vehicles whose spheres
    touched (moving together along their lines) both leave it. So does a step that came out
    non-finite because a stage point left free space: it is checked along the velocity at
    the step's start, then at the stage points, and what was met first is named. A vehicle
    whose state or command became non-finite otherwise has ``DIVERGED``: it stops at the
    start of that step and stands still in the world, in the others' fields and contacts
    (one that touches it leaves the world; it keeps its status and place). The vehicles that
    reached their goals fly on. A vehicle that has not arrived is stalled while its closest
    approach to its goal improved by less than 1% (:data:`STALL_PROGRESS`) over the last
    ``fleet.stall_window`` seconds (checked every tenth of it); every such vehicle in the
    world stalled at once is a jam (``jam_time``), and a deadlock if it lasts to the end of
    the run, or ends the run with ``stop_on_deadlock``. At the end, a vehicle stalled at the
    last check is ``STALLED``, not ``TIMEOUT``.
    The minimum gap is measured at the states, and at a contact found inside a step.

    Parameters
    ----------
    fleet : Scenario
    n_steps : int, optional
        Number of steps (default: ``fleet.n_steps``, the whole duration).
    until_all_arrived : bool, optional
        Stop as soon as every vehicle still in the world has arrived at least once (the
        statuses, arrival times and makespan are then settled); ``False`` runs all
        ``n_steps``. Default: the fleet's ``stop_at_goal``.
    stop_on_deadlock : bool
        Stop at the first jam (default False: jams may clear).

    Returns
    -------
    FleetReferenceRun
    """
    if until_all_arrived is None:
        until_all_arrived = fleet.stop_at_goal
    c = _FleetConstants(fleet)
    n = c.n
    dt = fleet.time_step
    n_steps = fleet.n_steps if n_steps is None else int(n_steps)
    active = np.ones(n, dtype=bool)  # flying
    present = np.ones(n, dtype=bool)  # in the world: flying, or standing still
    stopped = np.zeros(n, dtype=bool)  # stopped (diverged) and standing still
    status: list[Status | None] = [None] * n
    contact: list[str | None] = [None] * n
    arrival = np.full(n, np.nan)
    end_time = np.full(n, np.nan)
    arrival_attitude = np.full((n, 3), np.nan)
    run = FleetReferenceRun(np.empty(0), np.empty((0, n, 6)), [], [], arrival, end_time,
                            contact_gap=np.full(n, np.inf),
                            contact_clearance=np.full(n, np.inf),
                            contact_clearance_to=np.full(n, -1))
    upper = np.triu(c.others, k=1)

    def f(state: np.ndarray) -> np.ndarray:
        values, _ = _evaluate(c, state[:, :3], present)
        out = state_derivative(state, _commands(c, state, values.gradient))
        out[~active] = 0.0
        return out

    def observe(step: int, state: np.ndarray) -> None:
        t = step * dt
        p = state[:, :3]
        gap = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1) \
            - c.radii[:, None] - c.radii[None, :]
        # The pairs in the world of which one flies (a vehicle standing still observes
        # nobody: as in the compiled kernel).
        pair_ok = (upper & present[:, None] & present[None, :]
                   & (active[:, None] | active[None, :]))
        if pair_ok.any():
            masked = np.where(pair_ok, gap, np.inf)
            i, j = np.unravel_index(int(np.argmin(masked)), masked.shape)
            if masked[i, j] < run.min_gap:
                run.min_gap, run.min_gap_pair, run.min_gap_time = float(masked[i, j]), \
                    (int(i), int(j)), t
            centre = gap + c.radii[:, None] + c.radii[None, :]
            for i, j in zip(*np.nonzero(pair_ok & (centre < fleet.sensing_radius)),
                            strict=True):
                run.conflicts.add((int(i), int(j)))
        goal_distance = np.linalg.norm(p - c.goals, axis=1)
        new = active & np.isnan(arrival) & (goal_distance <= fleet.position_tolerance)
        arrival[new] = t
        arrival_attitude[new] = state[new, 3:]

    def leave(i: int, what: str, t: float) -> None:
        active[i] = False
        present[i] = False
        end_time[i] = t
        contact[i] = what
        status[i] = Status.LEFT_WORKSPACE if what == "boundary" else Status.COLLIDED

    state = np.array([v.start.state for v in fleet.vehicles], dtype=float)
    states = [state.copy()]
    observe(0, state)
    every, window = stall_check_steps(fleet)
    best = np.linalg.norm(state[:, :3] - c.goals, axis=1)  # closest approach so far
    ring = [best.copy()]  # best at the last window + 1 checkpoints
    stalled = np.zeros(n, dtype=bool)
    step = 0
    while step < n_steps and active.any():
        if until_all_arrived and not np.isnan(arrival[active]).any():
            break
        if every and step > 0 and step % every == 0:
            ring.append(best.copy())
            if len(ring) > window + 1:
                ring.pop(0)
            if len(ring) == window + 1:
                then = ring[0]
                stalled = then - best < STALL_PROGRESS * then
            waiting = active & np.isnan(arrival)
            jammed = len(ring) == window + 1 and waiting.any() and np.all(stalled[waiting])
            if jammed and math.isnan(run.jam_time):
                run.jam_time = step * dt
            if jammed and stop_on_deadlock:
                run.deadlock = True
                break
        k1 = f(state)
        k2 = f(state + 0.5 * dt * k1)
        k3 = f(state + 0.5 * dt * k2)
        k4 = f(state + dt * k3)
        new = state + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        step += 1
        t = step * dt
        finite = np.all(np.isfinite(new), axis=1)
        # Contacts along the straight lines of the finite steps, the others in the world at
        # their ends of the step (a vehicle whose step is not finite at its start). A
        # non-finite step: where did it leave free space? At the points along the straight
        # line of the velocity at the step's start (where the vehicle was heading), then at
        # the stage points, in order, the first that touches; the other non-finite steps at
        # their points of the same order (their starts where these are not finite).
        stage_points = [state + frac * dt * k1 for frac in np.arange(1, 33) / 32] + [
            state + 0.5 * dt * k2, state + dt * k3]
        candidate = np.where(finite[:, None], new, state)
        hits = _contacts(c, state[:, :3], candidate[:, :3], present, active & finite)
        broken = active & ~finite  # not yet found
        for stage in stage_points:
            if not broken.any():
                break
            pts = np.where((active & ~finite)[:, None], stage[:, :3], candidate[:, :3])
            ok = np.all(np.isfinite(pts), axis=1)
            pts = np.where(ok[:, None], pts, candidate[:, :3])
            found = _contacts(c, pts, pts, present, broken & ok)
            hits += found
            broken = broken & ~np.isin(np.arange(n), [h[0] for h in found])
        hits.sort(key=lambda h: h[0])  # each vehicle's own contact, in index order
        gone = {}
        for i, what, _, _ in hits:
            if active[i] and i not in gone:
                gone[i] = what
            if what.startswith("vehicle "):
                j = int(what.split()[1])
                if active[j]:  # one standing still keeps its own status and place
                    gone.setdefault(j, f"vehicle {i}")
                pair = (min(i, j), max(i, j))
                if not any(cl[:2] == pair for cl in run.collisions if cl[2] == t):
                    run.collisions.append((*pair, t))
        new = np.where(finite[:, None], new, state)
        for i in np.flatnonzero(active & ~finite):
            if int(i) not in gone:  # it stops where it was, and stands still in the world
                active[i] = False
                stopped[i] = True
                end_time[i] = t
                status[i] = Status.DIVERGED
        # Observe with the vehicles that touched still in (the contact is the minimum gap).
        observe(step, new)
        for i, what, gap, world in hits:
            # The world, inside the step (also beside a vehicle's smaller gap).
            if world is not None and active[i] and world[0] < run.contact_clearance[i]:
                run.contact_clearance[i], run.contact_clearance_to[i] = world
            if not what.startswith("vehicle "):
                continue
            j = int(what.split()[1])
            # Both vehicles' own smallest gap, as the fleet's (met inside the step).
            run.contact_gap[[i, j]] = np.minimum(run.contact_gap[[i, j]], gap)
            if gap < run.min_gap:
                run.min_gap, run.min_gap_pair, run.min_gap_time = gap, (min(i, j), max(i, j)), t
        for i, what in gone.items():
            if not finite[i]:
                run.jumps += 1
            leave(i, what, t)
            new[i] = state[i]  # its last state in free space
        state = new
        states.append(state.copy())
        best = np.where(active, np.minimum(best, np.linalg.norm(state[:, :3] - c.goals, axis=1)),
                        best)
    run.times = np.arange(len(states)) * dt
    waiting = active & np.isnan(arrival)
    for i in np.flatnonzero(waiting & stalled):
        status[i] = Status.STALLED
    if not run.deadlock and step >= n_steps and waiting.any() and np.all(stalled[waiting]):
        run.deadlock = True  # still jammed when the duration ran out
    run.states = np.array(states)
    run.status = [s if s is not None else
                  (Status.REACHED if not np.isnan(arrival[i]) else Status.TIMEOUT)
                  for i, s in enumerate(status)]
    run.contact = contact
    run.stopped = stopped
    run.arrival_attitude = arrival_attitude
    return run
