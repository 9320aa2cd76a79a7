"""A scenario: everything that defines one closed-loop run."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .._errors import DipolarNavError, ScenarioError
from ..laws import LAWS, LEVEL_ANGLE
from ..laws._controller import DipolarController
from ..model._field import ClassicField, DipolarField, flat_field_problem
from ..model._limits import (
    check_exponent,
    check_gains,
    check_length,
    check_number,
    check_steps,
    describe,
    shown,
)
from ..model._world import Pose, World

#: The fields a scenario can use.
FIELD_KINDS = ("dipolar", "classic")
#: ``k = "auto"``: the smallest certified ``k`` of a grid (:meth:`Scenario.k_certificate`).
AUTO = "auto"
#: ``max_speed = "auto"`` is the workspace's radius covered in this many seconds.
AUTO_SPEED_TIME = 7.5

__all__ = ["Scenario"]


class FieldwiseEquality:
    """Equality and hash of a frozen dataclass by its fields, each compared with ``==``.

    For the dataclasses that hold :class:`World` and :class:`Pose` (whose ``==`` compares
    their arrays): declare them ``@dataclass(frozen=True, eq=False)`` and inherit this.
    """

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, type(self)):
            return NotImplemented
        return all(getattr(self, f.name) == getattr(other, f.name)
                   for f in dataclasses.fields(self))

    def __hash__(self) -> int:
        return hash(tuple(getattr(self, f.name) for f in dataclasses.fields(self)))


@dataclass(frozen=True, eq=False)
class Scenario(FieldwiseEquality):
    r"""One closed-loop run: world, goal, start, vehicle, field, gains and integration settings.

    Every value is validated on construction; all problems are reported together in one
    :class:`~dipolarnav.ScenarioError` (one line each, naming the field).

    The defaults arrive: a world, a start and a goal are enough for the vehicle to reach its
    goal and stay there (``k = "auto"``, ``k_l = 0.05``, ``max_speed = "auto"``,
    ``approach_rate = 0.5``; measured in docs/laws.md, "Defaults that arrive"). The paper's
    own law is :func:`dipolarnav.scenarios.paper`'s: ``k = 4``, no bound, ``k_l = 0``, no
    settling approach.

    Parameters
    ----------
    world : World
        Workspace and obstacles.
    start : Pose
        Initial position and attitude :math:`\eta_0`.
    goal : Pose, optional
        Goal pose (default: origin, zero attitude).
    vehicle_radius : float
        Radius :math:`r` of the vehicle's bounding sphere (default 1).
    field_kind : {"dipolar", "classic"}
        The paper's dipolar field (default), or the classic Koditschek-Rimon navigation
        function (:class:`ClassicField`, :math:`H = 1`) under the same law, for comparison.
    k : float or "auto"
        Field exponent, or ``"auto"`` (the default): the smallest ``k`` of
        :data:`~dipolarnav.model._certify.AUTO_K_GRID` for which a numerical search finds the goal
        as the only minimum of this world's field (:meth:`k_certificate`,
        :attr:`resolved_k`; docs/critical-points.md). The scenario keeps ``"auto"`` (so its
        file says so); the closed loop uses :attr:`resolved_k`.
    eps : float
        The dipole constant in :math:`H` (default 0.1; unused by the classic field).
    k_u : float
        Speed gain of the law on :math:`|p - p_d|^2` (default 5e-3).
    k_z : float
        Speed gain of the law on :math:`|\nabla V|^2` (default 2e4).
    k_phi : float or 3 floats
        Attitude gains (default 8 each). The body-rate law uses the first two, as its roll
        and pitch gains.
    law : str
        The control law (:data:`dipolarnav.laws.LAWS`): ``"paper"`` (eq. 4, default),
        ``"settling_bank"`` (the paper's with a bank command that converges to the goal's
        bank) or ``"body_rate"`` (roll and pitch rates, body yaw rate zero by construction).
    max_speed : float, "auto" or None
        Bound on the speed :math:`|u|`: a positive number, ``"auto"`` (scaled to the world:
        :math:`R / 7.5`, the workspace's radius in 7.5 s; 20 for :math:`R = 150`;
        :attr:`speed_bound` gives the number; the default) or ``None`` (or ``inf``) for no
        bound (the paper's law).
    max_rates : float or 3 floats, optional
        Bounds on the law's rates (rad/s): the Euler rates :math:`w_1, w_2, w_3`, or the body
        rates :math:`p, q, r` for the body-rate law (default: none). One number bounds all three.
    level_angle : float
        Heading error (rad) below which the settling-bank and body-rate laws level the bank
        to the goal's (half-way at this error; default 0.1).
    k_l : float
        Speed gain on :math:`|p - p_d|` (default 0.05; 0 is the paper's speed law): a positive
        value makes the final approach exponential instead of like :math:`1/t`.
    approach_rate : float, optional
        Bound on the speed over the distance to the goal, in 1/s (default 0.5; ``None`` or
        ``inf``: none, the paper's law):
        :math:`|u| \le a |p - p_d|`, so that the turning radius shrinks with the distance
        and a vehicle that arrives from the side comes to rest at its goal instead of
        circling it. A non-negative number; ``u`` keeps its sign (:math:`\dot V \le 0`).
    duration : float
        Simulated time limit in seconds (default 250), rounded up to a whole number of steps.
    time_step : float
        RK4 step in seconds (default 0.01).
    position_tolerance : float
        The run is ``reached`` once the vehicle is this close to the goal (default 1).
    heading_tolerance : float or None
        If set (radians), ``reached`` also needs the angle between the heading and the
        goal heading to be at most this.
    stop_at_goal : bool
        End the run when it first reaches the goal (default True). False: fly on until
        ``duration``; ``time_to_goal`` is the first arrival, and the run ends ``reached`` if
        it is within the tolerances at the end, ``left_goal`` if it arrived and is not,
        else as it would have (``timeout``, ``stalled``, ...). The stall tests stop once
        it has arrived.
    stall_window : float
        ``stalled`` when, over this many seconds, :math:`\log(V / (1 - V))` has decreased
        by at most ``stall_tolerance``, or the run made no progress (the distance to the goal
        fell by at most 1% of the path, sliding at least half the time: an orbit about a
        spurious minimum) (default 20). ``0`` disables both tests.
    stall_tolerance : float
        Decrease of :math:`\log(V / (1 - V))` below which the run counts as stalled (default
        1e-6): for :math:`V` well below 1, the relative decrease of :math:`V`. Unlike
        :math:`V`, the logit keeps falling where :math:`V` rounds to 1.0 (a large ``k``, far
        from the goal), so a flight there is not taken for a stall.
    name : str
        A short name, used in file names and summaries.
    description : str
        Free text, kept with the scenario (and in its TOML file).

    Raises
    ------
    ScenarioError
        If any value is invalid, the world is not a valid navigation world (overlapping
        obstacles, an obstacle not inside the workspace), or the start or goal is not in
        free space.
    """

    world: World
    start: Pose
    goal: Pose = dataclasses.field(default_factory=Pose)
    vehicle_radius: float = 1.0
    field_kind: str = "dipolar"
    k: float | str = "auto"
    eps: float = 0.1
    k_u: float = 5e-3
    k_z: float = 2e4
    k_phi: tuple[float, float, float] = (8.0, 8.0, 8.0)
    law: str = "paper"
    max_speed: float | str | None = "auto"
    max_rates: tuple[float, float, float] | None = None
    level_angle: float = LEVEL_ANGLE
    k_l: float = 0.05
    approach_rate: float | None = 0.5
    duration: float = 250.0
    time_step: float = 0.01
    position_tolerance: float = 1.0
    heading_tolerance: float | None = None
    stop_at_goal: bool = True
    stall_window: float = 20.0
    stall_tolerance: float = 1e-6
    name: str = "scenario"
    description: str = ""

    def __post_init__(self) -> None:
        problems: list[str] = []
        if not isinstance(self.world, World):
            problems.append(f"world: must be a World, got {type(self.world).__name__}")
        for key in ("start", "goal"):
            if not isinstance(getattr(self, key), Pose):
                problems.append(f"{key}: must be a Pose, got {type(getattr(self, key)).__name__}")
        try:
            kp = check_gains(self.k_phi, "k_phi")
        except DipolarNavError as err:
            problems.append(str(err))
            kp = (1.0, 1.0, 1.0)
        object.__setattr__(self, "k_phi", kp)

        if self.max_rates is not None:
            try:
                object.__setattr__(self, "max_rates", check_gains(self.max_rates, "max_rates"))
            except DipolarNavError as err:
                problems.append(str(err))
        if not isinstance(self.law, str) or self.law not in LAWS:
            problems.append(f"law: must be one of {', '.join(map(repr, LAWS))}, got {shown(self.law)}")
        if check_speed_bound(self, problems):
            _check(problems, "max_speed", self.max_speed, check_number)
        if self.approach_rate is not None:
            _check(problems, "approach_rate", self.approach_rate, _non_negative)
        if not isinstance(self.stop_at_goal, bool | np.bool_):
            problems.append(f"stop_at_goal: must be true or false, got {describe(self.stop_at_goal)}")
        positive = ["k", "eps", "k_u", "k_z", "duration", "time_step", "position_tolerance",
                    "level_angle"]
        if isinstance(self.k, str):
            if self.k != AUTO:
                problems.append(f'k: must be a positive number or "auto", got the string '
                                f'{self.k!r}')
            positive.remove("k")  # "auto" stays as it is
        rules = {"k": check_exponent, "vehicle_radius": _non_negative_length}
        for key in positive:
            _check(problems, key, getattr(self, key), rules.get(key, check_number))
        for key in ("vehicle_radius", "stall_window", "stall_tolerance", "k_l"):
            _check(problems, key, getattr(self, key), rules.get(key, _non_negative))
        if self.heading_tolerance is not None:
            _check(problems, "heading_tolerance", self.heading_tolerance, check_number)
        if not isinstance(self.field_kind, str) or self.field_kind not in FIELD_KINDS:
            problems.append(f"field_kind: must be one of {', '.join(map(repr, FIELD_KINDS))}, "
                            f"got {shown(self.field_kind)}")
        _check_label(problems, self.name, self.description)
        if problems:
            raise ScenarioError(problems)
        for key in positive + ["vehicle_radius", "stall_window", "stall_tolerance", "k_l"]:
            object.__setattr__(self, key, float(getattr(self, key)))
        if self.max_speed is not None and not isinstance(self.max_speed, str):
            object.__setattr__(self, "max_speed", float(self.max_speed))
        if self.approach_rate is not None:
            object.__setattr__(self, "approach_rate", float(self.approach_rate))
        object.__setattr__(self, "stop_at_goal", bool(self.stop_at_goal))
        if self.time_step > self.duration:
            problems.append(
                f"time_step: {self.time_step:g} s is longer than the duration {self.duration:g} s"
            )
        else:
            _check(problems, "duration", self.duration,
                   lambda v, name: check_steps(v, self.time_step, name))

        # Huge coordinates (1e200) overflow to inf distances, which the checks below report;
        # numpy's overflow warning would only add noise.
        with np.errstate(over="ignore", invalid="ignore"):
            problems += self.world.validate(self.vehicle_radius, prefix="world.")
            distances = {key: self.world.distances(getattr(self, key).position, self.vehicle_radius)
                         for key in ("start", "goal")}
        for key in ("start", "goal"):
            pose = getattr(self, key)
            d = distances[key]
            if np.any(d <= 0):
                i = int(np.argmin(d))
                what = ("is outside the workspace" if i == len(self.world.obstacles)
                        else f"is inside world.obstacles[{i}]")
                problems.append(
                    f"{key}.position: {pose.position.tolist()} {what} for a vehicle of radius "
                    f"{self.vehicle_radius:g} (clearance {d[i]:.6g}); it must be in free space"
                )
        if problems:
            raise ScenarioError(problems)

    # -- k = "auto" -----------------------------------------------------------------------
    def k_certificate(self, *, grid=None):
        r"""The certificate of this world and goal: the smallest ``k`` of the grid for which
        the search of :func:`dipolarnav.model._certify.certify_k` finds the goal as the only
        minimum of :math:`V` (a numerical search, not a proof). Computed whatever ``k`` the
        scenario gives (so that a given ``k`` can be checked against it), and cached in the
        process by world, goal, vehicle radius, ``eps`` and field kind.

        Parameters
        ----------
        grid : iterable of float, optional
            The ``k`` values to try (default :data:`dipolarnav.model._certify.AUTO_K_GRID`).

        Returns
        -------
        KCertificate
        """
        from ..model._certify import AUTO_K_GRID, certify_k

        return certify_k(self.world, self.goal, self.vehicle_radius, self.eps,
                         grid=AUTO_K_GRID if grid is None else grid, field_kind=self.field_kind)

    @property
    def k_source(self) -> str:
        """``"auto"`` when ``k = "auto"``, else ``"given"``."""
        return AUTO if isinstance(self.k, str) else "given"

    @property
    def resolved_k(self) -> float:
        """The ``k`` the closed loop uses: ``k`` itself, or for ``k = "auto"`` the certified
        one (:meth:`k_certificate`); when no ``k`` of the grid is certified, its largest
        (the certificate's summary says so)."""
        if not isinstance(self.k, str):
            return self.k
        cert = self.k_certificate()
        return cert.k if cert.k is not None else max(cert.grid)

    @property
    def speed_bound(self) -> float | None:
        """The bound on :math:`|u|` the closed loop uses: ``max_speed``, or for
        ``max_speed = "auto"`` the workspace's radius over :data:`AUTO_SPEED_TIME`
        (``None``: no bound)."""
        if isinstance(self.max_speed, str):
            return self.world.radius / AUTO_SPEED_TIME
        return self.max_speed

    # -- building the closed loop ---------------------------------------------------------
    def field(self) -> DipolarField:
        """The scenario's field: a :class:`DipolarField`, or a :class:`ClassicField`
        (with :attr:`resolved_k`)."""
        k = self.resolved_k
        if self.field_kind == "classic":
            return ClassicField(self.world, self.goal, vehicle_radius=self.vehicle_radius, k=k)
        return DipolarField(self.world, self.goal, vehicle_radius=self.vehicle_radius, k=k,
                            eps=self.eps)

    def controller(self) -> DipolarController:
        """The scenario's :class:`DipolarController` (its law, gains and bounds)."""
        return DipolarController(self.field(), k_u=self.k_u, k_z=self.k_z, k_phi=self.k_phi,
                                 law=self.law, max_speed=self.speed_bound,
                                 max_rates=self.max_rates, level_angle=self.level_angle,
                                 k_l=self.k_l, approach_rate=self.approach_rate)

    def flat_field_warning(self) -> str | None:
        """Why the field is numerically flat at the start, or ``None`` if it is not.

        Flat: in double precision :math:`V` rounds to 0 or to 1 at the start, or
        :math:`|\nabla V|` underflows there, or :math:`V` changes by less than its own
        resolution over the whole way to the goal. Then the law has no direction to follow
        (the vehicle flies straight on), or the Lyapunov check cannot see :math:`V` change.
        The message names ``field.k`` and the range of ``k`` that is representable at the
        start. ``dipolarnav validate`` prints it as a warning, and :func:`simulate` warns
        with it (:class:`~dipolarnav.FlatFieldWarning`).

        Examples
        --------
        >>> import dipolarnav as dn
        >>> dn.scenarios.paper().flat_field_warning() is None
        True
        >>> flat = dn.scenarios.paper().replace(k=1000).flat_field_warning()
        >>> flat.partition(" at ")[0]
        'field.k = 1000: the field is numerically flat'
        >>> flat.rpartition("; ")[2]
        'k from 0.056 to 7.9 is representable there'
        """
        return flat_field_problem(self.field(), self.start.position, name="field.k")

    def replace(self, **changes) -> Scenario:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)

    def _with_start(self, start: Pose) -> Scenario:
        """A copy with another start, not validated again: the caller has checked that
        ``start`` is in free space (batches of many vehicles in one world)."""
        new = object.__new__(Scenario)
        new.__dict__.update(self.__dict__)
        object.__setattr__(new, "start", start)
        return new

    @property
    def n_steps(self) -> int:
        """Number of RK4 steps in ``duration``."""
        return check_steps(self.duration, self.time_step)


def check_speed_bound(scenario: object, problems: list[str]) -> bool:
    """The bounds of ``scenario`` (a frozen :class:`Scenario` or ``FleetScenario``) as both
    take them: ``inf`` is "no bound" for ``max_speed`` and ``approach_rate`` (a scenario file
    cannot write ``None``) and becomes ``None``; a string ``max_speed`` must be ``"auto"``.

    Returns whether ``max_speed`` is a value still to be checked as a number.
    """
    for key in ("max_speed", "approach_rate"):
        value = getattr(scenario, key)
        if isinstance(value, float | int) and value == math.inf:
            object.__setattr__(scenario, key, None)
    if isinstance(scenario.max_speed, str):
        if scenario.max_speed != AUTO:
            problems.append(f'max_speed: must be a positive number, "auto" or none, got the '
                            f'string {shown(scenario.max_speed)}')
        return False
    return scenario.max_speed is not None


def _check(problems: list[str], key: str, value: object, rule) -> None:
    """Apply one of the shared rules (:mod:`dipolarnav.model._limits`), collecting its line."""
    try:
        rule(value, key)
    except DipolarNavError as err:
        problems.append(str(err))


def _check_label(problems: list[str], name: object, description: object) -> None:
    """A scenario's ``name`` (a non-empty string) and ``description`` (a string)."""
    if not isinstance(name, str) or not name:
        problems.append(f"name: must be a non-empty string, got {shown(name)}")
    if not isinstance(description, str):
        problems.append(f"description: must be a string, got {shown(description)}")


def _non_negative(value: object, name: str) -> float:
    return check_number(value, name, bound="non-negative")


def _non_negative_length(value: object, name: str) -> float:
    return check_length(value, name, bound="non-negative")
