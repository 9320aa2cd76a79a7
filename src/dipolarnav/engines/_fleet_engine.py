"""The compiled fleet engine: packs a fleet for :mod:`dipolarnav.engines._fleet_kernel`, runs it,
and hands its arrays to :func:`~dipolarnav.results._fleet_run.build_trajectory`."""

from __future__ import annotations

import math
import sys
import threading

import numba
import numpy as np
from numba.core import event

from .._jit import compile_lock
from .._progress import ProgressBar
from ..laws import law_code
from ..laws._dispatch import law_tag
from ..model.kinematics import heading
from ..results._trajectory import Status
from ..scenarios._scenario import Scenario
from . import _fleet_kernel as K
from . import _kernel as _single
from ._fleet_reference import stall_check_steps
from ._simulate import MAX_HALVINGS, _Chunked, _CompileNotice

__all__ = ["FLEET_THREADS_MIN", "compile_fleet_kernel", "compiled_raw", "pack_fleet"]

#: Fleets of at least this many vehicles run on all of Numba's threads by default (below it
#: a parallel region costs more than it saves: measured in benchmarks/fleet.py).
FLEET_THREADS_MIN = 512
#: Said once per install and law variant when the fleet kernel compiles (measured: 46 s of
#: CPU time for the paper's law, one and several threads together).
COMPILE_NOTICE = "compiling the fleet kernel once, about 45 s"

#: Pairs that came within d_s are tracked in a bit matrix up to this many vehicles
#: (N^2 / 8 bytes: 50 MB at 20 000); beyond it ``conflicts`` is not counted (None).
MAX_TRACKED_CONFLICTS = 20_000
#: Steps per call of the kernel (at least) with a progress bar, which moves at each.
_CHUNK_STEPS = 2000
#: Vehicle-steps per call of the kernel without a progress bar (about a second's work).
_CHUNK_VEHICLE_STEPS = 500_000
#: A progress bar by default (on a terminal) for runs of more vehicle-steps than this.
_PROGRESS_MIN_VEHICLE_STEPS = 5_000_000

_ready: set[tuple] = set()
_lock = threading.Lock()


def fleet_tag(fleet: Scenario) -> tuple:
    """The law tag the fleet's kernel is compiled for (as for one vehicle)."""
    return law_tag(law_code(fleet.law))


def pack_fleet(fleet: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(P, obstacles, radii, fleet constants)`` of :mod:`dipolarnav.engines._fleet_kernel`."""
    n = fleet.n
    world = fleet.world
    classic = fleet.field_kind == "classic"
    P = np.empty((n, _single.N_PARAMS))
    for i, v in enumerate(fleet.vehicles):
        k_u, k_z, k_phi = fleet.gains(i)
        P[i], _ = _single.pack(
            v.goal.position, heading(v.goal.attitude), world.radius - v.radius,
            fleet.vehicle_k(i),
            1.0 if classic else fleet.eps, k_u, k_z, k_phi, world.centers, world.radii,
            dipole=0.0 if classic else 1.0, law=law_code(fleet.law),
            max_speed=math.inf if fleet.speed_bound is None else fleet.speed_bound,
            max_rates=math.inf if fleet.max_rates is None else fleet.max_rates,
            goal_bank=float(v.goal.attitude[0]), level_angle=fleet.level_angle, k_l=fleet.k_l,
            approach_rate=math.inf if fleet.approach_rate is None else fleet.approach_rate)
    obstacles = np.empty((len(world.obstacles), 4))
    if len(world.obstacles):
        obstacles[:, :3] = world.centers
        obstacles[:, 3] = world.radii
    fl = np.empty(K.N_FLEET)
    fl[K.F_DS2] = fleet.sensing_radius**2
    fl[K.F_Y] = fleet.Y
    fl[K.F_X] = fleet.cooperation_threshold
    fl[K.F_COORDINATED] = 1.0 if fleet.coordination == "decentralized" else 0.0
    fl[K.F_INV_CELL] = 1.0 / fleet.sensing_radius
    fl[K.F_MASK] = K.table_size(n) - 1
    ik = P[:, 16]
    fl[K.F_VECTOR_K] = ik[0] if ik.size and (ik == ik[0]).all() and ik[0] in _single.VECTOR_K else 0.0
    return P, obstacles, fleet.radii.copy(), fl


class _FleetLoop(_Chunked):
    """One fleet run's packed inputs, buffers and carried state, advanced by the kernel."""

    RUNNING = K.RUNNING

    def __init__(self, fleet: Scenario, record_every: int, until_all_arrived: bool,
                 parallel: bool, refine: bool = True, stop_on_deadlock: bool = False):
        self.fleet = fleet
        n = fleet.n
        self.n = n
        self.dt = fleet.time_step
        self.n_steps = fleet.n_steps
        self.record_every = min(record_every, self.n_steps + 1)
        self.until_all_arrived = bool(until_all_arrived)
        self.stop_on_deadlock = bool(stop_on_deadlock)
        self.parallel = bool(parallel)
        self.max_halvings = MAX_HALVINGS if refine else 0
        self.P, self.obstacles, self.radii, self.fl = pack_fleet(fleet)
        self.law = fleet_tag(fleet)
        self.S = np.array([v.start.state for v in fleet.vehicles], dtype=float)
        self.active = np.ones(n, dtype=np.bool_)  # flying
        self.present = np.ones(n, dtype=np.bool_)  # in the world (flying or standing still)
        self.acc = np.zeros((n, K.N_ACC))
        self.acc[:, K.A_MIN_CLEAR] = np.inf
        self.acc[:, K.A_MIN_CLEAR_TO] = -1
        self.acc[:, K.A_MIN_SEP] = np.inf
        self.acc[:, K.A_BEST] = np.linalg.norm(self.S[:, :3] - self.P[:, :3], axis=1)
        self.acc[:, K.A_ARRIVAL] = np.nan
        self.acc[:, K.A_END] = np.nan
        self.acc[:, K.A_ARRIVAL_ATTITUDE:K.A_ARRIVAL_ATTITUDE + 3] = np.nan
        self.facc = np.zeros(K.N_FACC)
        self.facc[K.G_MIN_GAP] = np.inf
        self.facc[K.G_PAIR_I] = -1
        self.facc[K.G_PAIR_J] = -1
        self.facc[K.G_GAP_TIME] = np.nan
        self.facc[K.G_JAM] = np.nan
        self.every, self.window = stall_check_steps(fleet)
        self.ring = np.empty((self.window + 1, n))
        self.ring[0] = self.acc[:, K.A_BEST]
        self.facc[K.G_RING] = 1.0
        self.track_conflicts = n <= MAX_TRACKED_CONFLICTS
        self.bits = (np.zeros((n, (n + 63) // 64), dtype=np.uint64) if self.track_conflicts
                     else np.zeros((0, 1), dtype=np.uint64))
        self.collisions = np.zeros((n, 3))
        rows = self.n_steps // self.record_every + 2
        self.rec_states = np.empty((rows, n, 6))
        self.rec_commands = np.empty((rows, n, 4))
        self.rec_potential = np.empty((rows, n))
        self.rec_active = np.empty((rows, n), dtype=np.bool_)
        self.rec_separation = np.empty(rows)
        self.rec_pair = np.empty((rows, 2), dtype=np.int64)
        self.work = np.zeros((8, n, 6))
        size = K.table_size(n)
        self.grid = np.zeros((2, size + 1), dtype=np.int64)
        self.cells = np.zeros((n, 4), dtype=np.int64)
        self.items = np.zeros(n, dtype=np.int64)
        self.nbr_start = np.zeros(n + 1, dtype=np.int64)
        self.nbr = np.zeros((max(32 * n, 64), K.N_NBR))
        self.skin = np.full(n, K.MIN_SKIN * fleet.sensing_radius)
        self.disp = np.zeros(n)
        self.obs = np.zeros((n, K.N_OBS))
        self.hits = np.zeros((n, 5))  # kind, index, gap; the static world's gap, index
        self.finite = np.ones(n, dtype=np.bool_)
        self.lanes = K.lane_blocks()
        self._begin()

    def _run(self, step_end: int) -> None:
        f = self.fleet
        try:
            self.code, self.steps, self.rows, self.nbr = K.run(
                self.S, self.steps, step_end, self.n_steps, self.dt, f.position_tolerance,
                self.every, self.window, self.max_halvings, self.until_all_arrived,
                self.stop_on_deadlock, self.P,
                self.obstacles, self.radii, self.fl, self.active, self.present, self.acc,
                self.facc,
                self.ring, self.bits, self.collisions, self.record_every, self.rows,
                self.rec_states, self.rec_commands, self.rec_potential, self.rec_active,
                self.rec_separation, self.rec_pair, self.work, self.grid, self.cells,
                self.items, self.nbr_start, self.nbr, self.skin, self.disp, self.obs,
                self.hits, self.finite, self.lanes, self.law, self.parallel)
        except SystemError as err:
            # A Ctrl-C during the call fires when Numba hands back the lists' array (its
            # first Python code): the interrupt, not an error of the kernel.
            if isinstance(err.__cause__, KeyboardInterrupt):
                raise KeyboardInterrupt from None
            raise

    def raw(self, threads: int) -> dict:
        n, rows = self.n, self.rows
        acc = self.acc
        t = np.arange(rows, dtype=float) * self.record_every * self.dt
        t[-1] = self.steps * self.dt
        status, contact = [], []
        for i in range(n):
            kind, what = int(acc[i, K.A_KIND]), int(acc[i, K.A_WHAT])
            if kind == K.HIT_VEHICLE:
                status.append(Status.COLLIDED)
                contact.append(f"vehicle {what}")
            elif kind == K.HIT_OBSTACLE:
                status.append(Status.COLLIDED)
                contact.append(f"obstacle {what}")
            elif kind == K.HIT_BOUNDARY:
                status.append(Status.LEFT_WORKSPACE)
                contact.append("boundary")
            elif kind < 0:
                status.append(Status.DIVERGED)
                contact.append(None)
            elif acc[i, K.A_STEP_LIMIT]:
                status.append(Status.STEP_LIMIT)
                contact.append(None)
            elif not math.isnan(acc[i, K.A_ARRIVAL]):
                status.append(Status.REACHED)
                contact.append(None)
            elif acc[i, K.A_STALLED]:
                status.append(Status.STALLED)
                contact.append(None)
            else:
                status.append(Status.TIMEOUT)
                contact.append(None)
        pair = (None if self.facc[K.G_PAIR_I] < 0
                else (int(self.facc[K.G_PAIR_I]), int(self.facc[K.G_PAIR_J])))
        used = int(self.facc[K.G_COLLISIONS])
        conflicts = (int(sum(int(w).bit_count() for w in self.bits.ravel()))
                     if self.track_conflicts else None)
        return {
            "t": t, "states": self.rec_states[:rows].copy(),
            "commands": self.rec_commands[:rows].copy(),
            "potential": self.rec_potential[:rows].copy(),
            "active": self.rec_active[:rows].copy(),
            "separation": self.rec_separation[:rows].copy(),
            "separation_pair": self.rec_pair[:rows].copy(),
            "status": status, "contact": contact,
            "arrival_time": acc[:, K.A_ARRIVAL].copy(), "end_time": acc[:, K.A_END].copy(),
            "arrival_attitude": acc[:, K.A_ARRIVAL_ATTITUDE:K.A_ARRIVAL_ATTITUDE + 3].copy(),
            "path_length": acc[:, K.A_PATH].copy(),
            "min_clearance": acc[:, K.A_MIN_CLEAR].copy(),
            "min_clearance_to": acc[:, K.A_MIN_CLEAR_TO].astype(int),
            "min_separation": acc[:, K.A_MIN_SEP].copy(),
            "sum_rates_sq": acc[:, K.A_SUM_W1:K.A_SUM_W1 + 4].copy(),
            "rate_samples": acc[:, K.A_SAMPLES].copy(),
            "peak_speed": acc[:, K.A_PEAK_U].copy(),
            "min_gap": float(self.facc[K.G_MIN_GAP]), "min_gap_pair": pair,
            "min_gap_time": float(self.facc[K.G_GAP_TIME]), "conflicts": conflicts,
            "collisions": [tuple(r) for r in self.collisions[:used].tolist()],
            # Deadlocked: stopped there, or still jammed when the run ended.
            "deadlock": bool(self.facc[K.G_DEADLOCK] or (self.facc[K.G_JAMMED]
                                                         and self.code == K.TIMEOUT)),
            "jam_time": float(self.facc[K.G_JAM]), "steps": self.steps,
            "refined_steps": int(self.facc[K.G_REFINED]),
            "list_builds": int(self.facc[K.G_BUILDS]),
            "redone_steps": int(self.facc[K.G_REDONE]),
            "max_step_to_clearance": float(self.facc[K.G_MAX_RATIO]),
            "jumps": int(self.facc[K.G_JUMPS]),
            "wall_time": self.wall, "engine": "compiled", "threads": threads,
        }


def _threads(n: int, threads: int | None) -> int:
    available = numba.config.NUMBA_NUM_THREADS
    if threads is None:
        return available if n >= FLEET_THREADS_MIN else 1
    return min(threads, available)


def compile_fleet_kernel(fleet: Scenario, *, parallel: bool = False, notice: bool = True,
                         stream=None) -> bool:
    """Compile the fleet kernel for the fleet's law, on one thread or on several
    (``parallel``), or load it from Numba's cache, before a run is timed; once per process
    and variant. Returns True if it compiled."""
    with _lock:
        key = (fleet_tag(fleet), bool(parallel))
        if key in _ready:
            return False
        listener = _CompileNotice((stream or sys.stderr) if notice else None, COMPILE_NOTICE)
        variant = f"fleet-{len(key[0])}-{'threads' if parallel else 'serial'}"
        with compile_lock(variant), event.install_listener("numba:compile", listener):
            probe = _FleetLoop(fleet.replace(duration=fleet.time_step), 1, False, parallel)
            probe.advance(1)
        _ready.add(key)
        return listener.compiled


def compiled_raw(fleet: Scenario, *, record_every: int = 1, until_all_arrived: bool = True,
                 threads: int | None = None, progress: bool | None = None,
                 refine_steps: bool = True, stop_on_deadlock: bool = False) -> dict:
    """Run the fleet on the compiled kernel; the raw arrays of
    :data:`~dipolarnav.results._fleet_run.RAW_KEYS`."""
    used = _threads(fleet.n, threads)
    compile_fleet_kernel(fleet, parallel=used > 1, notice=progress is not False)
    loop = _FleetLoop(fleet, record_every, until_all_arrived, used > 1, refine_steps,
                      stop_on_deadlock)
    work = loop.n_steps * fleet.n
    show = (progress if progress is not None
            else work > _PROGRESS_MIN_VEHICLE_STEPS and sys.stderr.isatty())
    bar = ProgressBar(loop.n_steps, f"simulating {fleet.name}") if show else None
    # In chunks: a compiled call cannot be interrupted, so Ctrl-C is answered between two
    # (after about a second's work without a bar); the bar moves at each. A run in chunks is
    # the run in one call, bit for bit.
    chunk = (max(_CHUNK_STEPS, loop.n_steps // 200) if show
             else max(1, _CHUNK_VEHICLE_STEPS // fleet.n))
    previous = numba.get_num_threads()
    numba.set_num_threads(max(used, 1))
    try:
        loop.chunks(chunk, bar)
    finally:
        numba.set_num_threads(previous)
    return loop.raw(used)

