"""Closed-loop simulation: fixed-step RK4 with the law's switches located, checked every step."""

from __future__ import annotations

import math
import operator
import sys
import threading
import time
import warnings
from typing import TextIO

import numpy as np
from numba.core import event

from .._errors import DipolarNavError, FlatFieldWarning, ScenarioError, outside_stacklevel
from .._jit import compile_lock
from .._progress import ProgressBar
from ..laws import law_code
from ..laws._dispatch import law_tag, tag_for
from ..model._angles import heading_of, wrap_angle
from ..model._limits import check_flag, check_recording, describe
from ..model.kinematics import heading
from ..results._trajectory import JUMPED_CHECK, STOPPED_CHECK, Status, Trajectory
from ..scenarios._scenario import Scenario
from . import _kernel

__all__ = ["compile_kernel", "simulate"]

_STATUS = {
    _kernel.REACHED: Status.REACHED,
    _kernel.COLLIDED: Status.COLLIDED,
    _kernel.LEFT_WORKSPACE: Status.LEFT_WORKSPACE,
    _kernel.STALLED: Status.STALLED,
    _kernel.NO_PROGRESS: Status.STALLED,
    _kernel.STEP_LIMIT: Status.STEP_LIMIT,
    _kernel.DIVERGED: Status.DIVERGED,
    _kernel.TIMEOUT: Status.TIMEOUT,
    _kernel.LEFT_GOAL: Status.LEFT_GOAL,
}


#: Largest step-to-step increase of V that the Lyapunov check accepts. V lies in [0, 1]; the
#: exact (Filippov) solution never rises, and the integrator's rises are at round-off or
#: truncation level (below 1e-10 on the paper's scenario, also with gains that make the law chatter).
LYAPUNOV_TOLERANCE = 1e-9

#: Largest fraction of its remaining distance to the goal that one step may cover.
GOAL_STEP_LIMIT = 0.5

_CHUNK_STEPS = 2000
#: Steps per call of the kernel without a progress bar (about a second's work).
_QUIET_CHUNK_STEPS = 1_000_000
_PROGRESS_MIN_STEPS = 50_000
#: Guarded steps are halved at most this often: down to time_step / 2**20 (about 1e-8 s at 0.01).
MAX_HALVINGS = 20


#: Printed (once, on stderr) when the kernel is compiled rather than loaded from Numba's cache.
COMPILE_NOTICE = "compiling the simulation kernel once, about 30 s"

_kernel_ready: set[tuple] = set()  # the law tags whose kernel is compiled or loaded
_kernel_lock = threading.Lock()


class _CompileNotice(event.Listener):
    """Says once that Numba compiles (a cache hit raises no ``numba:compile`` event)."""

    def __init__(self, stream: TextIO | None, message: str = COMPILE_NOTICE):
        self.stream = stream
        self.message = message
        self.compiled = False

    def on_start(self, ev) -> None:
        if not self.compiled and self.stream is not None:
            print(self.message, file=self.stream, flush=True)
        self.compiled = True

    def on_end(self, ev) -> None:
        pass


def kernel_tag(scenario: Scenario) -> tuple:
    """The kernel variant a scenario runs on, one per law:
    :func:`~dipolarnav.laws._dispatch.tag_for` of its packed parameters, read off the
    scenario without packing it (batches ask per run)."""
    return law_tag(law_code(scenario.law))


def compile_kernel(scenario: Scenario, *, notice: bool = True,
                   stream: TextIO | None = None) -> bool:
    """Compile the simulation kernel, or load it from Numba's disk cache, before a run is timed.

    :func:`simulate` and :func:`simulate_batch` call this first, so that their ``wall_time``
    is the simulation's alone. The first use after installing compiles for about 30 s; later
    processes load the cached machine code. Once per process and kernel variant (the kernel is
    compiled for each law, :func:`kernel_tag`; bounds and the linear speed term are run-time
    inputs); thread-safe.

    Parameters
    ----------
    scenario : Scenario
        Any scenario: one step of it is taken, into scratch buffers.
    notice : bool
        Print :data:`COMPILE_NOTICE` on ``stream`` (default stderr) when compiling.
    stream : file, optional

    Returns
    -------
    bool
        True if this call compiled something (False: loaded from the cache, or done before).
    """
    with _kernel_lock:
        tag = kernel_tag(scenario)
        if tag in _kernel_ready:
            return False
        listener = _CompileNotice((stream or sys.stderr) if notice else None)
        with compile_lock(f"run-{len(tag)}"), event.install_listener("numba:compile", listener):
            # The argument types, hence the machine code, are those of every run.
            _Loop(scenario, None, True).advance(1)
        _kernel_ready.add(tag)
        return listener.compiled


def _show_progress(progress: bool | None, n_steps: int) -> bool:
    if progress is None:
        return n_steps > _PROGRESS_MIN_STEPS and sys.stderr.isatty()
    return bool(progress)


def _pack(scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    world = scenario.world
    classic = scenario.field_kind == "classic"  # H = 1: eps = 1 and no dipole term
    return _kernel.pack(
        # The dipole's normal is the goal heading (as DipolarField computes it).
        scenario.goal.position, heading(scenario.goal.attitude),
        world.radius - scenario.vehicle_radius,
        scenario.resolved_k, 1.0 if classic else scenario.eps, scenario.k_u, scenario.k_z,
        scenario.k_phi, world.centers, world.radii + scenario.vehicle_radius,
        # A sliding state drifts off h . grad V = 0 by truncation; pull it back in ~10 steps.
        sliding_gain=0.1 / scenario.time_step, dipole=0.0 if classic else 1.0,
        law=law_code(scenario.law),
        max_speed=math.inf if scenario.speed_bound is None else scenario.speed_bound,
        max_rates=math.inf if scenario.max_rates is None else scenario.max_rates,
        goal_bank=float(scenario.goal.attitude[0]), level_angle=scenario.level_angle,
        k_l=scenario.k_l,
        approach_rate=math.inf if scenario.approach_rate is None else scenario.approach_rate,
    )


def simulate(scenario: Scenario, *, duration: float | None = None,
             time_step: float | None = None, record_every: int = 1,
             locate_switches: bool = True, refine_steps: bool = True,
             progress: bool | None = None) -> Trajectory:
    r"""Simulate the closed loop of a scenario.

    The model (eq. 2) under the law (eq. 4) is integrated with fixed-step classical RK4.
    The law is discontinuous (the sign of :math:`u` and the dipole side :math:`s` switch);
    with ``locate_switches`` (the default) those two modes are held within each step and a
    step in which one switches is cut at the switching time (located to round-off), so that
    each RK4 stage sees one smooth vector field. With ``refine_steps`` (the default) a step
    that would move further than half its clearance, or a quarter of its distance to the
    goal, is retaken as two halves (each under the same rule, down to ``time_step / 2**20``):
    the law's speed :math:`k_u |p - p_d|^2 + k_z |\nabla V|^2` has no bound, and where
    :math:`V` rises steeply (large ``k``) one step of 0.01 s can carry the vehicle through
    an obstacle. Samples stay on the ``time_step`` grid. After every step the run is checked:

    - the vehicle's sphere touches an obstacle: ``collided``; the boundary:
      ``left_workspace``;
    - a state or command is not finite: ``diverged``;
    - within ``position_tolerance`` of the goal (and ``heading_tolerance`` if set):
      ``reached``;
    - :math:`\log(V / (1 - V))` decreased by at most ``stall_tolerance`` over
      ``stall_window`` seconds: ``stalled`` (for :math:`V` well below 1 that is the relative
      decrease of :math:`V`; the logit keeps falling where :math:`V` rounds to 1.0, far
      from the goal with a large ``k``); or, over that window, the distance to the goal fell
      by at most 1% of the path travelled while the law slid at least half of the time (an
      orbit about a spurious minimum, where the logit still creeps down): ``stalled``, no
      progress;
    - a sub-step of ``time_step / 2**20`` is still too long: ``step_limit`` (it is not
      taken; the field needs a shorter step than the integrator allows);
    - otherwise, at ``duration``: ``timeout``.

    The Lyapunov check (``metrics["lyapunov_check"]``) fails on any rise of :math:`V` beyond
    round-off, on a step longer than its clearance or than half its distance to the goal,
    and on every contact, divergence or ``step_limit``: the exact solution has none.

    Parameters
    ----------
    scenario : Scenario
        Of one vehicle (a fleet flies on :func:`~dipolarnav.fleet.simulate_fleet`).
    duration, time_step : float, optional
        Override the scenario's values (validated the same way).
    record_every : int
        Record every n-th step (the first and the last state are always recorded).
    locate_switches : bool
        Locate the law's switches inside steps (default). ``False`` gives plain RK4 with
        the law evaluated at every stage, as a naive implementation would.
    refine_steps : bool
        Retake steps that are too long for their clearance or distance to the goal as
        shorter sub-steps (default). ``False``: every step is one RK4 step of ``time_step``
        (the trust checks then catch such steps, and the run is not trusted).
    progress : bool, optional
        Show a progress bar on stderr. Default: when stderr is a terminal and the run has
        more than 50 000 steps. Unless False, the first run of a fresh install also says on
        stderr that it compiles the kernel (:func:`compile_kernel`; not in ``wall_time``).

    Returns
    -------
    Trajectory
        Samples, status and metrics.

    Warns
    -----
    FlatFieldWarning
        If the field is numerically flat at the start (:meth:`Scenario.flat_field_warning`).

    Raises
    ------
    TypeError
        If ``scenario`` is not a :class:`Scenario`.
    ScenarioError
        If the scenario has more than one vehicle, an override is invalid, or the recording
        would not fit in memory (more than ``MAX_RECORDED_SAMPLES`` samples; the message says
        how many GB it would take).

    Examples
    --------
    >>> import dipolarnav as dn
    >>> traj = dn.simulate(dn.scenarios.paper())
    >>> traj.status.value, round(traj.metrics["time_to_goal"], 1)
    ('reached', 175.3)
    """
    _check_scenario(scenario, "simulate()")
    locate_switches = check_flag(locate_switches, "locate_switches")
    refine_steps = check_flag(refine_steps, "refine_steps")
    progress = check_flag(progress, "progress", allow_none=True)
    scenario = run_options(scenario, duration, time_step, record_every)
    compile_kernel(scenario, notice=progress is not False)
    loop = _Loop(scenario, record_every, locate_switches, refine=refine_steps)
    flat = None if _clearly_not_flat(loop) else scenario.flat_field_warning()
    if flat is not None:
        warnings.warn(flat, FlatFieldWarning, stacklevel=outside_stacklevel())
    show = _show_progress(progress, loop.n_steps)
    bar = ProgressBar(loop.n_steps, f"simulating {scenario.name}") if show else None
    # In chunks: a compiled call cannot be interrupted, so Ctrl-C is answered between two
    # (after at most about a second's work without a bar); the bar moves at each. The
    # result is the same as in one call.
    chunk = max(_CHUNK_STEPS, loop.n_steps // 200) if show else _QUIET_CHUNK_STEPS
    loop.chunks(chunk, bar)
    return loop.trajectory()


def _clearly_not_flat(loop: _Loop) -> bool:
    """Whether the compiled field at the start shows that :meth:`Scenario.flat_field_warning`
    finds nothing, with margins far beyond the two forms' differences (1e-11 relative):
    ``1e-300 < V < 1 - 1e-10``, ``|grad V| > 1e-280`` and ``|grad V|`` times the distance to
    the goal above 1e-9, where ``V``'s resolution is at most 1.1e-16. Then the NumPy form's
    check (0.3-0.6 ms, most of what a run costs outside the kernel) is not needed; otherwise
    it decides, and words the warning."""
    x, y, z = loop.state[0], loop.state[1], loop.state[2]
    V, gx, gy, gz = _kernel.potential_gradient(x, y, z, loop.params, loop.obstacles)
    slope = math.sqrt(gx * gx + gy * gy + gz * gz)
    length = math.dist((x, y, z), (loop.params[0], loop.params[1], loop.params[2]))
    return 1e-300 < V < 1.0 - 1e-10 and slope > 1e-280 and slope * length > 1e-9


def run_options(scenario: Scenario, duration: float | None, time_step: float | None,
                record_every: int) -> Scenario:
    """The scenario a run flies (its ``duration`` and ``time_step`` overridden where given),
    ``record_every`` checked, and the recording's size checked before anything is allocated:
    the options every engine's entry takes alike (:func:`simulate`,
    :func:`~dipolarnav.engines._fleet_simulate.simulate_fleet`).

    Raises
    ------
    ScenarioError
        For a ``record_every`` that is not a positive integer, an override the scenario
        refuses, or a recording beyond the memory limit (its line says how many GB)."""
    scenario = _with_overrides(scenario, duration, time_step)
    _check_record_every(record_every)
    try:
        check_recording(scenario.n_steps, record_every, runs=scenario.n, noun="vehicles")
    except DipolarNavError as err:
        raise ScenarioError(str(err)) from None
    return scenario


def _with_overrides(scenario: Scenario, duration: float | None,
                    time_step: float | None) -> Scenario:
    changes = {}
    if duration is not None:
        changes["duration"] = duration
    if time_step is not None:
        changes["time_step"] = time_step
    return scenario.replace(**changes) if changes else scenario


def _check_scenario(scenario: object, caller: str) -> None:
    if not isinstance(scenario, Scenario):
        raise TypeError(f"{caller} takes a Scenario, got {type(scenario).__name__}; for the "
                        f"built-in one use dn.scenarios.paper(), for a file "
                        f"dn.load_scenario(path)")
    if scenario.n != 1:
        raise ScenarioError(f"vehicles: {caller} flies one vehicle; this scenario has "
                            f"{scenario.n} (fly a fleet with dn.simulate or "
                            f"dn.fleet.simulate_fleet)")


def _check_record_every(record_every: int | None, *, optional: bool = False) -> None:
    if optional and record_every is None:
        return
    if isinstance(record_every, bool) or not isinstance(record_every, int) or record_every < 1:
        raise ScenarioError(f"record_every: must be a positive integer, got "
                            f"{describe(record_every)}")


class _Chunked:
    """A compiled run advanced a chunk of steps at a time: its kernel's status code
    (:attr:`RUNNING` while it runs), the steps taken, the rows recorded and the wall time
    spent in the kernel. One driver for the per-run loop and the fleet's; a subclass runs
    its kernel in :meth:`_run`."""

    #: The kernel's status code of a run still running.
    RUNNING = _kernel.RUNNING

    def _begin(self) -> None:
        self.code, self.steps, self.rows = self.RUNNING, 0, 0
        self.wall = 0.0

    @property
    def running(self) -> bool:
        return self.code == self.RUNNING

    def advance(self, step_end: int) -> None:
        """Run until the run ends or step ``step_end`` (releases the GIL while it runs)."""
        if self.code != self.RUNNING:
            return  # ended: the kernel would record its final state again
        wall = time.perf_counter()
        self._run(step_end)
        self.wall += time.perf_counter() - wall

    def _run(self, step_end: int) -> None:
        raise NotImplementedError

    def chunks(self, chunk: int, bar: ProgressBar | None) -> None:
        """Advance ``chunk`` steps at a time until the run ends, moving ``bar`` at each.

        A compiled call cannot be interrupted, so Ctrl-C is answered between two chunks;
        a run in chunks is the run in one call, bit for bit."""
        try:
            while self.running:
                self.advance(self.steps + chunk)
                if bar is not None:
                    bar.update(self.steps)
        finally:
            if bar is not None:
                bar.close(self.steps)


class _Loop(_Chunked):
    """One run's packed inputs, buffers and carried state, advanced by the compiled kernel.

    ``record_every=None`` records only the start and the final state.
    """

    def __init__(self, scenario: Scenario, record_every: int | None, locate: bool,
                 packed: tuple[np.ndarray, np.ndarray] | None = None, *, refine: bool = True):
        self.scenario = scenario
        self.max_halvings = MAX_HALVINGS if refine else 0
        self.dt = scenario.time_step
        self.n_steps = scenario.n_steps
        # Beyond the run's length, every record_every records the start and the end alone.
        self.record_every = (self.n_steps + 1 if record_every is None
                             else min(record_every, self.n_steps + 1))
        self.locate = bool(locate)
        # Runs in one world can share the packed (read-only) field and gains.
        self.params, self.obstacles = _pack(scenario) if packed is None else packed
        # The law's tag: the kernel is compiled once per law (see laws._dispatch).
        self.law = tag_for(self.params)
        rows = self.n_steps // self.record_every + 2
        self.states = np.empty((rows, 6))
        self.commands = np.empty((rows, 4))
        self.samples = np.empty((rows, 4))
        self.metrics = np.zeros(_kernel.N_METRICS)
        dt = self.dt
        # A window longer than the run never closes (and must fit the kernel's integers).
        self.stall_steps = (int(round(min(scenario.stall_window / dt, self.n_steps + 1)))
                            if scenario.stall_window > 0 else 0)
        self.heading_tol = (-1.0 if scenario.heading_tolerance is None
                            else scenario.heading_tolerance)
        self.state = np.array(scenario.start.state, dtype=float)
        self.ring = np.empty((4, _kernel.stall_checkpoints(self.stall_steps)[0] + 1))
        _kernel.start_metrics(self.state, self.params, self.obstacles, self.metrics)
        self._begin()

    def _run(self, step_end: int) -> None:
        sc = self.scenario
        self.code, self.steps, self.rows = _kernel.run(
            self.state, self.steps, step_end, self.dt, self.n_steps, sc.position_tolerance,
            self.heading_tol, sc.stop_at_goal, self.stall_steps, sc.stall_tolerance, self.locate,
            self.max_halvings, self.params, self.obstacles, self.record_every, self.rows,
            self.states, self.commands, self.samples, self.metrics, self.ring, self.law,
        )

    def trajectory(self) -> Trajectory:
        n, dt = self.rows, self.dt
        status = _STATUS[self.code]
        # The buffers were sized for the whole duration. A run that used most of them keeps
        # views (no second copy of a long recording); one that ended early keeps copies, so
        # that the unused rest is freed.
        keep = (lambda a: a[:n]) if 2 * n >= len(self.states) else (lambda a: a[:n].copy())
        states, commands, samples = keep(self.states), keep(self.commands), keep(self.samples)
        # Sample times: every record_every-th step, then the final step.
        # i * record_every exactly (integers below 2**53), then times dt in place: one array
        # of fresh memory, and one NumPy call fewer (each costs about a microsecond, most of
        # a short run's recording).
        t = np.arange(0.0, n * self.record_every, self.record_every)
        t *= dt
        t[-1] = self.steps * dt
        metrics = _metrics(self.scenario, status, states, self.metrics, self.steps, dt,
                           self.wall, self.code, self.max_halvings)
        return Trajectory(
            t=t, states=states, commands=commands, potential=samples[:, 0],
            clearance=samples[:, 1], nearest=samples[:, 2].astype(np.int32),
            yaw_rate=samples[:, 3], status=status, metrics=metrics, scenario=self.scenario,
        )


#: The statuses bound once: a member's lookup on an Enum class and its ``value`` are slow
#: attribute lookups, and a batch makes thousands of metrics.
_REACHED, _COLLIDED, _LEFT, _STALLED, _TIMEOUT, _DIVERGED, _STEP_LIMIT, _LEFT_GOAL = (
    Status.REACHED, Status.COLLIDED, Status.LEFT_WORKSPACE, Status.STALLED, Status.TIMEOUT,
    Status.DIVERGED, Status.STEP_LIMIT, Status.LEFT_GOAL)
_VALUE = {status: status.value for status in Status}
#: The kernel's metric slots that :func:`_metrics` reads, taken from the list in one call.
_SLOTS = operator.itemgetter(
    _kernel.M_MIN_CLEARANCE, _kernel.M_MIN_CLEARANCE_TO, _kernel.M_PATH_LENGTH,
    _kernel.M_MAX_V_INCREASE, _kernel.M_U_SIGN_CHANGES, _kernel.M_SUM_R2, _kernel.M_SUM_W1_2,
    _kernel.M_SUM_W2_2, _kernel.M_SUM_W3_2, _kernel.M_SAMPLES, _kernel.M_REACHED_TIME,
    _kernel.M_EVENTS, _kernel.M_SLIDING_TIME, _kernel.M_MAX_STEP, _kernel.M_LAST_STEP,
    _kernel.M_LAST_CLEARANCE, _kernel.M_MAX_STEP_RATIO, _kernel.M_RATIO_STEP,
    _kernel.M_RATIO_CLEARANCE, _kernel.M_MAX_GOAL_RATIO, _kernel.M_GOAL_RATIO_STEP,
    _kernel.M_GOAL_RATIO_DISTANCE, _kernel.M_REFINED_STEPS, _kernel.M_MIN_SUBSTEP,
    _kernel.M_WINDOW_PROGRESS, _kernel.M_WINDOW_PATH, _kernel.M_WINDOW_SLIDING,
    _kernel.M_PEAK_SPEED, _kernel.M_PEAK_W, _kernel.M_PEAK_W + 1, _kernel.M_PEAK_W + 2,
    _kernel.M_PEAK_BODY, _kernel.M_PEAK_BODY + 1, _kernel.M_PEAK_BODY + 2,
    _kernel.M_ARRIVAL_ATTITUDE, _kernel.M_ARRIVAL_ATTITUDE + 1, _kernel.M_ARRIVAL_ATTITUDE + 2)


def _heading_error(elevation: float, azimuth: float, goal_attitude: list[float]) -> float:
    """The angle between the heading of ``(elevation, azimuth)`` and the goal's.

    Parameters
    ----------
    elevation, azimuth : float
        The vehicle's elevation and azimuth [rad].
    goal_attitude : list of 3 floats
        The goal's ``[bank, elevation, azimuth]`` [rad].

    Returns
    -------
    float
        The angle in ``[0, pi]`` [rad] (``final_heading_error``, ``arrival_heading_error``).
    """
    h = heading_of(elevation, azimuth)
    hd = heading_of(goal_attitude[1], goal_attitude[2])
    cos_heading = h[0] * hd[0] + h[1] * hd[1] + h[2] * hd[2]
    return math.acos(max(-1.0, min(1.0, cos_heading)))


def _metrics(scenario: Scenario, status: Status, states: np.ndarray, m: np.ndarray,
             steps: int, dt: float, wall: float, code: int, max_halvings: int) -> dict:
    # Plain floats throughout (NumPy's per-call overhead on 3-vectors would dominate), every
    # slot read at once, only this ending's message formatted: batches build thousands.
    (min_clear, to, path, max_inc, flips, sum_r2, sum_w1, sum_w2, sum_w3, n, reached_time,
     events, sliding_time, longest, last_step, last_clear, ratio, ratio_step, ratio_clear,
     goal_ratio, goal_ratio_step, goal_ratio_distance, refined, min_substep, window_progress,
     window_path, window_sliding, peak_speed, peak_w1, peak_w2, peak_w3, peak_p, peak_q,
     peak_r, arrival_bank, arrival_elevation, arrival_azimuth) = _SLOTS(m.tolist())
    final = states[-1].tolist()
    goal = scenario.goal
    goal_attitude = goal.attitude.tolist()
    n = max(n, 1.0)
    heading_error = _heading_error(final[4], final[5], goal_attitude)
    arrived = reached_time >= 0
    if arrived:
        arrival_heading_error = _heading_error(arrival_elevation, arrival_azimuth,
                                               goal_attitude)
        arrival_bank_error = wrap_angle(goal_attitude[0] - arrival_bank)
    else:
        arrival_heading_error = arrival_bank_error = None
    to = int(to)
    end = steps * dt
    pos_err = math.dist(final[:3], goal.position.tolist())
    what = "boundary" if to < 0 else f"obstacle {to}"
    contact = status is _COLLIDED or status is _LEFT
    # V < 1 in free space and the exact solution never raises it, so it cannot reach an
    # obstacle or the boundary (V = 1): a contact made by a step longer than the clearance
    # it started from is the integrator jumping, not the law failing.
    jumped = ""
    if contact and last_step > last_clear > 0:
        jumped = (f"; the last step moved {last_step:.3g} from a clearance of {last_clear:.3g}: "
                  f"the time step is too coarse for this speed")
    # The first failure found, in this order: a contact made by a jump, V rising, a step
    # longer than its clearance, a step covering half the way to the goal.
    if jumped:
        lyapunov = f"{JUMPED_CHECK} (longest step {longest:.3g} units)"
    elif math.isfinite(max_inc) and max_inc > LYAPUNOV_TOLERANCE:
        lyapunov = (f"FAILED: V rose by {max_inc:.3g} in one step (more than "
                    f"{LYAPUNOV_TOLERANCE:g}); the time step is too coarse for these gains "
                    f"(longest step {longest:.3g} units)")
    elif ratio > 1.0:
        lyapunov = (f"FAILED: a step moved {ratio_step:.3g} from a clearance of "
                    f"{ratio_clear:.3g}, so the path between samples may cross "
                    f"an obstacle; the time step is too coarse for this speed")
    elif goal_ratio > GOAL_STEP_LIMIT:
        # The exact approach slows down like the distance squared: no step of it covers
        # half the distance left (the paper's run: at most 0.5%).
        lyapunov = (f"FAILED: a step moved {goal_ratio_step:.3g} from "
                    f"{goal_ratio_distance:.3g} off the goal, more than half the "
                    f"way there in one step; the time step is too coarse for this speed")
    elif contact:
        # V < 1 in free space and never rises along the exact solution, which therefore never
        # touches anything: whatever V did between the samples, a contact is not that solution.
        lyapunov = (f"FAILED: the run touched {'the boundary' if to < 0 else f'obstacle {to}'}, "
                    f"which a run along which V does not rise cannot do (V = 1 there)")
    elif status is _DIVERGED:
        lyapunov = STOPPED_CHECK[_DIVERGED]
    elif status is _STEP_LIMIT:
        lyapunov = f"{STOPPED_CHECK[_STEP_LIMIT]}, time_step / 2**{max_halvings}"
    elif steps == 0:
        # Only a start already at the goal ends before its first step without failing above.
        lyapunov = "passed (no step to check: the run started at the goal)"
    else:
        lyapunov = "passed"
    if status is _REACHED and steps == 0:
        message = (f"reached the goal at the start: it is within the position tolerance "
                   f"{scenario.position_tolerance:g} (position error {pos_err:.3f}), no step taken")
    elif status is _REACHED and not scenario.stop_at_goal:
        message = (f"reached the goal at t = {reached_time:.2f} s and stayed (position error "
                   f"{pos_err:.3f} at t = {end:.2f} s)")
    elif status is _REACHED:
        message = f"reached the goal at t = {end:.2f} s (position error {pos_err:.3f})"
    elif status is _LEFT_GOAL:
        message = (f"left the goal after arriving at t = {reached_time:.2f} s: {pos_err:.3f} "
                   f"from it at t = {end:.2f} s (tolerance {scenario.position_tolerance:g})")
    elif status is _COLLIDED:
        message = f"collided with {what} at t = {end:.2f} s{jumped}"
    elif status is _LEFT:
        message = f"left the workspace (touched the boundary) at t = {end:.2f} s{jumped}"
    elif status is _STALLED and code == _kernel.NO_PROGRESS:
        message = (f"stalled at t = {end:.2f} s, {pos_err:.3f} from the goal: no progress over "
                   f"the last {scenario.stall_window:g} s (the distance to the goal changed by "
                   f"{-window_progress:+.3g} along a path of {window_path:.3g}, sliding "
                   f"{window_sliding:.3g} s of it): likely held by a spurious minimum of V "
                   f"(dipolarnav check finds them)")
    elif status is _STALLED:
        message = (f"stalled at t = {end:.2f} s, {pos_err:.3f} from the goal: log(V/(1-V)) fell "
                   f"by at most {scenario.stall_tolerance:g} over the last "
                   f"{scenario.stall_window:g} s")
    elif status is _STEP_LIMIT:
        message = (f"stopped at t = {end:.2f} s, {pos_err:.3f} from the goal: the step the field "
                   f"needs here is shorter than the integrator allows (time_step / "
                   f"2**{max_halvings} = {dt * 2.0 ** -max_halvings:.3g} s still moved too far "
                   f"for its clearance or distance to the goal); the step was not taken")
    elif status is _TIMEOUT:
        message = (f"timed out at t = {end:.2f} s, {pos_err:.3f} from the goal "
                   f"(tolerance {scenario.position_tolerance:g})")
    else:
        message = f"diverged (a non-finite state or command) at t = {end:.2f} s"
    # A fleet vehicle's row's keys, with a fleet of one's values (Trajectory.vehicles): what
    # it touched, when a contact or a stop ended it (null: it flew on), no other vehicle.
    return {
        "status": _VALUE[status],
        "message": message,
        "contact": ("boundary" if status is _LEFT else what) if contact else None,
        "field": scenario.field_kind,
        "k": scenario.resolved_k,
        "k_source": scenario.k_source,
        "k_certificate": (scenario.k_certificate().summary() if scenario.k_source == "auto"
                          else None),
        "law": scenario.law,
        "time_to_goal": reached_time if reached_time >= 0 else None,
        "final_time": end,
        "end_time": end if contact or status is _DIVERGED or status is _STEP_LIMIT else None,
        "final_position_error": pos_err,
        "final_bank_error": wrap_angle(goal_attitude[0] - final[3]),
        "final_elevation_error": wrap_angle(goal_attitude[1] - final[4]),
        "final_azimuth_error": wrap_angle(goal_attitude[2] - final[5]),
        "final_heading_error": heading_error,
        "arrival_heading_error": arrival_heading_error,
        "arrival_bank_error": arrival_bank_error,
        "min_clearance": min_clear,
        "min_clearance_to": what,
        "min_separation": math.inf,
        "path_length": path,
        "max_potential_increase": max_inc,
        "lyapunov_check": lyapunov,
        "max_step_length": longest,
        "max_step_to_clearance": ratio,
        "max_step_to_goal_distance": goal_ratio,
        "u_sign_changes": int(flips),
        "switching_events": int(events),
        "refined_steps": int(refined),
        "shortest_step": min(min_substep, dt),
        "sliding_time": sliding_time,
        "rms_yaw_rate": math.sqrt(sum_r2 / n),
        "rms_w1": math.sqrt(sum_w1 / n),
        "rms_w2": math.sqrt(sum_w2 / n),
        "rms_w3": math.sqrt(sum_w3 / n),
        "peak_speed": peak_speed,
        "peak_w1": peak_w1,
        "peak_w2": peak_w2,
        "peak_w3": peak_w3,
        "peak_p": peak_p,
        "peak_q": peak_q,
        "peak_yaw_rate": peak_r,
        "steps": int(steps),
        "time_step": dt,
        "wall_time": wall,
    }
