"""Statuses that are true: an orbit is a stall, no step jumps, a contact or a divergence never
passes the Lyapunov check, a start at the goal says what it is; and compile time is not the
simulation's wall time."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import dipolarnav as dn
from dipolarnav import Pose, Scenario, Status, SweepDesign, Vehicle, World, fleet
from dipolarnav.engines import _kernel, _simulate
from dipolarnav.fleet import FleetOutcome, simulate_fleet
from dipolarnav.model._angles import wrap_angle
from dipolarnav.model._limits import K_MIN
from dipolarnav.worlds import random_scenario

ROOT = Path(__file__).resolve().parents[1]
SWEEPS = ROOT / "benchmarks" / "sweeps"


def benchmark_run(k: float, replicate: int) -> dn.Scenario:
    """A run of benchmarks/sweeps/paper_random_worlds.toml (its worlds and starts)."""
    text = (SWEEPS / "paper_random_worlds.toml").read_text()
    text = re.sub(r"(?m)^replicates = \d+", f"replicates = {replicate + 1}", text)
    text = re.sub(r'(?m)^"field.k" = .*$', f'"field.k" = [{k!r}]', text)
    design = SweepDesign.from_text(text, source="paper_random_worlds.toml", base_dir=SWEEPS)
    return design.scenario_for(replicate)


def logit(traj: dn.Trajectory, i: int) -> float:
    sc = traj.scenario
    params, obstacles = _simulate._pack(sc)
    return float(_kernel.potential_logit(*traj.positions[i], params, obstacles))


# --------------------------------------------------------------------------------------------
# Orbits are stalls
# --------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def orbit():
    """k = 2 in a random world of the benchmark sweep: it timed out 114 from the goal after
    250 s, circling (u flipping ~9000 times, sliding 246 s, a 5578-unit path)."""
    return dn.simulate(benchmark_run(2.0, 2))


def test_an_orbit_about_a_spurious_minimum_is_a_stall_with_its_reason(orbit):
    sc = orbit.scenario
    assert orbit.status is Status.STALLED, orbit.message
    assert orbit.metrics["final_time"] < sc.duration
    assert "no progress over the last 20 s" in orbit.message, orbit.message
    assert f"t = {orbit.metrics['final_time']:.2f} s" in orbit.message
    # Not the stall test on V: its logit still fell by more than the tolerance over the window.
    i = int(np.searchsorted(orbit.t, orbit.t[-1] - sc.stall_window - 1e-9))
    assert logit(orbit, i) - logit(orbit, -1) > sc.stall_tolerance
    # The criterion, from the samples: the distance to the goal did not fall by 1% of the path.
    d = np.linalg.norm(orbit.positions - sc.goal.position, axis=1)
    path = np.sum(np.linalg.norm(np.diff(orbit.positions[i:], axis=0), axis=1))
    assert d[i] - d[-1] <= 0.01 * path
    assert orbit.metrics["sliding_time"] >= 0.5 * sc.stall_window


def test_the_orbit_would_time_out_without_the_stall_test(orbit):
    sc = orbit.scenario.replace(stall_window=0.0)
    traj = dn.simulate(sc, duration=60.0)
    assert traj.status is Status.TIMEOUT
    # Circling: a path many times the distance it gained, mostly sliding.
    assert traj.metrics["sliding_time"] > 0.9 * 60.0
    assert traj.metrics["path_length"] > 10 * orbit.metrics["final_position_error"]


def test_no_progress_spares_the_paper_run_and_benchmark_successes():
    """The paper's run crawls to the goal like 1/t and is still reached at 175.28 s; random
    worlds at k = 4 (all reached in the benchmark) are untouched."""
    traj = dn.simulate(dn.scenarios.paper())
    assert traj.status is Status.REACHED and traj.metrics["time_to_goal"] == 175.28
    for replicate in range(6):
        run = dn.simulate(benchmark_run(4.0, replicate))
        assert run.status is Status.REACHED, run.message


# --------------------------------------------------------------------------------------------
# No step may jump
# --------------------------------------------------------------------------------------------
def steep_world() -> dn.Scenario:
    """19 obstacles in R = 35.3 at k = 26: the guard halves down to its floor, where the last
    sub-step still moved too far (before: taken, then 'reached' with a step of 9 clearances)."""
    base = dn.scenarios.paper().replace(k=26.0)
    return random_scenario(15, base, n_obstacles=19, workspace_radius=35.3,
                           obstacle_radius=(2.0, 5.0), goal_clearance=2.0)


def test_the_guard_floor_stops_the_run_instead_of_jumping():
    traj = dn.simulate(steep_world())
    assert traj.status is Status.STEP_LIMIT, traj.message
    assert "shorter than the integrator allows" in traj.message
    assert "the step was not taken" in traj.message
    assert traj.metrics["shortest_step"] == traj.scenario.time_step / 2**20
    assert traj.metrics["lyapunov_check"].startswith("FAILED") and not traj.success
    # No (sub-)step taken moved further than the guard allows, and the run ends in free space
    # with the law defined there.
    assert traj.metrics["max_step_to_clearance"] <= _kernel.GUARD_CLEARANCE
    assert traj.clearance[-1] > 0 and np.isfinite(traj.commands[-1]).all()
    assert traj.t[-1] == pytest.approx(traj.metrics["final_time"])


@pytest.mark.parametrize("halvings", [1, 3, 8])
def test_no_accepted_step_is_too_long_whatever_the_floor(monkeypatch, halvings):
    monkeypatch.setattr(_simulate, "MAX_HALVINGS", halvings)
    traj = dn.simulate(steep_world())
    assert traj.status in (Status.STEP_LIMIT, Status.REACHED), traj.message
    assert traj.metrics["max_step_to_clearance"] <= _kernel.GUARD_CLEARANCE
    assert traj.metrics["max_step_to_goal_distance"] <= _kernel.GUARD_GOAL
    if traj.status is Status.STEP_LIMIT:
        assert f"2**{halvings}" in traj.message


def test_step_limit_is_a_status_of_the_cli(tmp_path):
    path = tmp_path / "steep.toml"
    path.write_text(dn.scenario_to_toml(steep_world()))
    proc = subprocess.run([sys.executable, "-m", "dipolarnav", "run", str(path), "--out",
                           str(tmp_path / "out"), "--no-figures"], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 1, proc.stderr
    assert "step_limit" in proc.stdout
    assert json.loads((tmp_path / "out" / "summary.json").read_text())["status"] == "step_limit"


# --------------------------------------------------------------------------------------------
# A contact or a divergence never passes the check
# --------------------------------------------------------------------------------------------
def test_a_diverged_run_never_passes_the_check():
    traj = dn.simulate(dn.scenarios.paper().replace(k_u=1.7e308))
    assert traj.status is Status.DIVERGED
    assert traj.metrics["lyapunov_check"].startswith("FAILED: the run diverged")
    assert not traj.trusted


def test_a_degenerate_k_never_passes_the_check():
    """k = 1e-300 ended 'diverged' with the check 'passed'. It is now refused (beyond
    K_MIN); the smallest k accepted, flat at the start, still never passes the check."""
    with pytest.raises(dn.ScenarioError, match="k: must be between"):
        dn.scenarios.paper().replace(k=1e-300)
    with pytest.warns(dn.FlatFieldWarning):
        traj = dn.simulate(dn.scenarios.paper().replace(k=K_MIN))
    assert traj.status is not Status.REACHED
    assert traj.metrics["lyapunov_check"].startswith("FAILED")


@pytest.mark.parametrize("status", [Status.COLLIDED, Status.LEFT_WORKSPACE])
def test_a_contact_fails_the_check_whatever_v_did(status):
    """A contact with V falling at every step and no step too long (the end of k = 1000 in a
    flat field): still not the exact solution, which never touches anything."""
    sc = dn.scenarios.paper()
    m = np.zeros(_kernel.N_METRICS)
    m[_kernel.M_MAX_V_INCREASE] = 0.0  # V never rose
    m[_kernel.M_MIN_CLEARANCE] = -7e-8
    m[_kernel.M_MIN_CLEARANCE_TO] = 0 if status is Status.COLLIDED else -1
    m[_kernel.M_LAST_STEP] = 1e-8  # shorter than the clearance it started from
    m[_kernel.M_LAST_CLEARANCE] = 1e-6
    m[_kernel.M_REACHED_TIME] = -1.0
    m[_kernel.M_MIN_SUBSTEP] = sc.time_step
    states = np.array([sc.start.state])
    code = _kernel.COLLIDED if status is Status.COLLIDED else _kernel.LEFT_WORKSPACE
    metrics = _simulate._metrics(sc, status, states, m, 100, sc.time_step, 0.0, code, 20)
    assert metrics["lyapunov_check"].startswith("FAILED: the run touched")
    touched = "obstacle 0" if status is Status.COLLIDED else "the boundary"
    assert touched in metrics["lyapunov_check"]


def test_every_metric_reads_its_own_slot_of_the_kernels_metrics():
    """Each number of a run's metrics is the kernel's slot of that name (distinct values in
    every slot, so reading a neighbour's slot fails)."""
    sc = dn.scenarios.paper()
    m = 1.0 + np.arange(_kernel.N_METRICS) / 64.0
    m[_kernel.M_MIN_SUBSTEP] = sc.time_step / 8.0  # below the step, so that it is the one read
    states = np.array([sc.start.state])
    metrics = _simulate._metrics(sc, Status.TIMEOUT, states, m, 100, sc.time_step, 0.0,
                                 _kernel.TIMEOUT, 20)
    slots = {"min_clearance": _kernel.M_MIN_CLEARANCE, "path_length": _kernel.M_PATH_LENGTH,
             "max_potential_increase": _kernel.M_MAX_V_INCREASE,
             "time_to_goal": _kernel.M_REACHED_TIME, "sliding_time": _kernel.M_SLIDING_TIME,
             "max_step_length": _kernel.M_MAX_STEP,
             "max_step_to_clearance": _kernel.M_MAX_STEP_RATIO,
             "max_step_to_goal_distance": _kernel.M_MAX_GOAL_RATIO,
             "peak_speed": _kernel.M_PEAK_SPEED, "peak_w1": _kernel.M_PEAK_W,
             "peak_w2": _kernel.M_PEAK_W + 1, "peak_w3": _kernel.M_PEAK_W + 2,
             "peak_p": _kernel.M_PEAK_BODY, "peak_q": _kernel.M_PEAK_BODY + 1,
             "peak_yaw_rate": _kernel.M_PEAK_BODY + 2}
    for key, slot in slots.items():
        assert metrics[key] == m[slot] and type(metrics[key]) is float, key
    counts = {"u_sign_changes": _kernel.M_U_SIGN_CHANGES, "switching_events": _kernel.M_EVENTS,
              "refined_steps": _kernel.M_REFINED_STEPS}
    for key, slot in counts.items():
        assert metrics[key] == int(m[slot]) and type(metrics[key]) is int, key
    # The attitude at the first arrival (time_to_goal >= 0 here): bank, elevation, azimuth.
    goal = sc.goal.attitude.tolist()
    bank, elevation, azimuth = m[_kernel.M_ARRIVAL_ATTITUDE:_kernel.M_ARRIVAL_ATTITUDE + 3]
    assert metrics["arrival_bank_error"] == wrap_angle(goal[0] - bank)
    assert metrics["arrival_heading_error"] == _simulate._heading_error(elevation, azimuth, goal)
    assert metrics["arrival_heading_error"] != metrics["final_heading_error"]
    n = m[_kernel.M_SAMPLES]
    for key, slot in {"rms_yaw_rate": _kernel.M_SUM_R2, "rms_w1": _kernel.M_SUM_W1_2,
                      "rms_w2": _kernel.M_SUM_W2_2, "rms_w3": _kernel.M_SUM_W3_2}.items():
        assert metrics[key] == np.sqrt(m[slot] / n), key
    assert metrics["shortest_step"] == m[_kernel.M_MIN_SUBSTEP]
    # Plain Python numbers (JSON, tables), not NumPy scalars.
    assert all(type(v) in (float, int, str, type(None)) for v in metrics.values())
    assert metrics["min_clearance_to"] == f"obstacle {int(m[_kernel.M_MIN_CLEARANCE_TO])}"
    # The slots of the failure messages: a step too long for its clearance, then one too long
    # for its distance to the goal, then the no-progress window.
    m[_kernel.M_MAX_V_INCREASE] = -1.0
    check = _simulate._metrics(sc, Status.TIMEOUT, states, m, 100, sc.time_step, 0.0,
                               _kernel.TIMEOUT, 20)["lyapunov_check"]
    assert f"moved {m[_kernel.M_RATIO_STEP]:.3g} from a clearance of " \
           f"{m[_kernel.M_RATIO_CLEARANCE]:.3g}" in check
    m[_kernel.M_MAX_STEP_RATIO] = 0.5
    check = _simulate._metrics(sc, Status.TIMEOUT, states, m, 100, sc.time_step, 0.0,
                               _kernel.TIMEOUT, 20)["lyapunov_check"]
    assert f"moved {m[_kernel.M_GOAL_RATIO_STEP]:.3g} from " \
           f"{m[_kernel.M_GOAL_RATIO_DISTANCE]:.3g} off the goal" in check
    message = _simulate._metrics(sc, Status.STALLED, states, m, 100, sc.time_step, 0.0,
                                 _kernel.NO_PROGRESS, 20)["message"]
    assert f"changed by {-m[_kernel.M_WINDOW_PROGRESS]:+.3g} along a path of " \
           f"{m[_kernel.M_WINDOW_PATH]:.3g}, sliding {m[_kernel.M_WINDOW_SLIDING]:.3g} s" \
           in message
    m[_kernel.M_LAST_STEP], m[_kernel.M_LAST_CLEARANCE] = 0.75, 0.5
    message = _simulate._metrics(sc, Status.COLLIDED, states, m, 100, sc.time_step, 0.0,
                                 _kernel.COLLIDED, 20)["message"]
    assert "the last step moved 0.75 from a clearance of 0.5" in message


def test_contacts_of_plain_steps_fail_the_check():
    for k in (1000.0, K_MIN):
        with pytest.warns(dn.FlatFieldWarning):
            traj = dn.simulate(dn.scenarios.paper().replace(k=k), refine_steps=False)
        assert traj.status in (Status.COLLIDED, Status.LEFT_WORKSPACE)
        assert not traj.trusted


# --------------------------------------------------------------------------------------------
# Start at the goal
# --------------------------------------------------------------------------------------------
def test_a_start_at_the_goal_says_so_and_passes(tmp_path):
    sc = dn.scenarios.paper()
    sc = sc._with_start(Pose(sc.goal.position + 0.5, sc.goal.attitude))
    traj = dn.simulate(sc)
    assert traj.status is Status.REACHED and traj.metrics["steps"] == 0
    assert traj.metrics["lyapunov_check"].startswith("passed")
    assert "no step" in traj.metrics["lyapunov_check"] and traj.success
    assert "at the start" in traj.message and "no step taken" in traj.message
    path = tmp_path / "at-goal.toml"
    path.write_text(dn.scenario_to_toml(sc))
    proc = subprocess.run([sys.executable, "-m", "dipolarnav", "run", str(path), "--out",
                           str(tmp_path / "out"), "--no-figures"], capture_output=True,
                          text=True, timeout=300)
    # Exit 0 means reached and passed the check, and says so.
    assert proc.returncode == 0, proc.stderr
    assert "not checked" not in proc.stdout
    assert "Lyapunov check: passed (no step to check" in proc.stdout


# --------------------------------------------------------------------------------------------
# Compile time is not wall time
# --------------------------------------------------------------------------------------------
def test_the_first_run_says_it_compiles_and_keeps_that_out_of_wall_time(tmp_path):
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}

    def run(out: str) -> tuple[subprocess.CompletedProcess, float, float]:
        start = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "dipolarnav", "run", "paper", "--duration",
                               "1", "--no-figures", "--out", str(tmp_path / out)],
                              capture_output=True, text=True, timeout=600, env=env)
        elapsed = time.perf_counter() - start
        assert proc.returncode == 1, proc.stderr  # a timeout after 1 s
        wall = json.loads((tmp_path / out / "summary.json").read_text())["wall_time"]
        return proc, wall, elapsed

    cold, cold_wall, cold_elapsed = run("cold")
    assert cold.stderr.splitlines() == [_simulate.COMPILE_NOTICE]
    warm, _, _ = run("warm")  # the same cache: loaded, not compiled
    assert warm.stderr == ""
    # 100 steps take a fraction of a millisecond; compiling, most of the process's time.
    assert cold_wall < 0.05 * cold_elapsed, (cold_wall, cold_elapsed)


def test_compile_kernel_is_once_per_process():
    sc = dn.scenarios.paper()
    dn.simulate(sc, duration=0.1)
    assert _simulate.compile_kernel(sc) is False


def test_the_sweep_summary_lists_stalls_and_step_limits_among_its_alarms(orbit):
    from dipolarnav.experiments._sweep_summary import rows_from_trajectories, summarize

    runs = [orbit, dn.simulate(steep_world()), dn.simulate(dn.scenarios.paper(), duration=1.0)]
    table = rows_from_trajectories(runs, parameters={"field.k": [2.0, 26.0, 4.0]})
    text = summarize(table, ["field.k"]).text()
    assert "stalled: 1 run(s), V no longer falling or no progress (likely held" in text
    assert "!! STEP LIMIT: 1 run(s) needed a step shorter than the integrator allows" in text
    assert "timeout 1, diverged 0, step_limit 1" in text.splitlines()[1]


# --------------------------------------------------------------------------------------------
# Decision thresholds, tested at their boundaries
# --------------------------------------------------------------------------------------------
def test_the_stall_tolerance_decides_at_its_boundary():
    """The stall test compares the logit's drop over the window, from checkpoint to
    checkpoint, with ``stall_tolerance``. Measured on a run that stalls (the spurious minimum
    of examples/spurious_minimum.toml: its drop is 3e-10 at the checkpoint where it stalled,
    9e-4 at the one before), a tolerance equal to that drop or just above it stalls the run
    there by that test; one just below does not (the no-progress test then stops it). A
    kernel that compared with twice the tolerance, or with ``<`` for ``<=``, fails here; an
    orbit far from the threshold would not."""
    sc = dn.load_scenario(ROOT / "examples" / "spurious_minimum.toml")
    stalled = dn.simulate(sc, record_every=1)
    assert stalled.status is Status.STALLED and "log(V/(1-V)) fell" in stalled.message
    steps = stalled.metrics["steps"]
    checks, every = _kernel.stall_checkpoints(int(round(sc.stall_window / sc.time_step)))
    assert steps % every == 0  # it stalled at a checkpoint; rows are steps (record_every=1)
    c = steps // every
    drop = logit(stalled, (c - checks) * every) - logit(stalled, c * every)
    before = logit(stalled, (c - 1 - checks) * every) - logit(stalled, (c - 1) * every)
    assert 0.0 < drop <= sc.stall_tolerance < before
    at = dn.simulate(sc.replace(stall_tolerance=drop))  # equal: still a stall ("at most")
    assert at.status is Status.STALLED and at.metrics["steps"] == steps
    above = dn.simulate(sc.replace(stall_tolerance=drop * (1 + 1e-9)))
    assert above.status is Status.STALLED and above.metrics["steps"] == steps
    # Just below, the logit's test passes; here the vehicle also made no progress over the
    # window, so the other test stops it at that checkpoint, for its own reason.
    below = dn.simulate(sc.replace(stall_tolerance=drop * (1 - 1e-9)))
    assert "log(V/(1-V)) fell" not in below.message
    assert "no progress over the last 20 s" in below.message
    assert "log(V/(1-V)) fell" in above.message and "log(V/(1-V)) fell" in at.message


def test_the_no_progress_test_decides_at_its_boundaries(orbit):
    """``made_no_progress``, the one test both engines apply to a window: the distance gained
    at most 1% of the path (equal counts), and sliding at least half the window. A kernel
    comparing with 2% (or with ``<``) fails here; the orbit's recorded window is within both
    bounds, as the status says."""
    window = 20.0
    at = 0.01 * 100.0
    assert _kernel.made_no_progress(at, 100.0, 10.0, window)
    assert not _kernel.made_no_progress(np.nextafter(at, np.inf), 100.0, 10.0, window)
    assert not _kernel.made_no_progress(0.015 * 100.0, 100.0, 10.0, window)
    assert _kernel.made_no_progress(-5.0, 100.0, 10.0, window)  # moved away: no progress
    assert not _kernel.made_no_progress(0.0, 100.0, np.nextafter(10.0, 0.0), window)
    found = re.search(r"changed by ([-+0-9.e]+) along a path of ([0-9.e+]+), sliding "
                      r"([0-9.e+]+) s", orbit.message)
    changed, path, slid = map(float, found.groups())
    assert -changed <= 0.01 * path and slid >= 0.5 * orbit.scenario.stall_window


@pytest.mark.parametrize("engine", ["compiled", "reference"])
def test_the_fleet_stall_test_decides_at_its_boundary(engine):
    """A vehicle alone on its dipole's axis, heading at its goal, with the speed k_u |e|^2
    only: its distance is d0 / (1 + k_u d0 t), so over a window W its closest approach
    improves by the fraction k_u d0 W / (1 + k_u d0 t). With k_u d0 = 0.1 and W = 1 s that
    fraction falls below the fleet's 1% at t = 90 s, and the fleet jams there (to the
    checkpoint); with 2% it would at 40 s."""
    east = fleet.chord_attitude([1.0, 0, 0])
    v = Vehicle(Pose((-100.0, 0, 0), east), Pose((0.0, 0, 0), east))
    f = Scenario(World(1000.0), (v,), k=4.0, k_u=1e-3, k_z=1e-9, k_l=0.0,
                      max_speed=None, approach_rate=None, stall_window=1.0, duration=150.0,
                      position_tolerance=0.1)
    options = {} if engine == "reference" else {"progress": False}
    run = simulate_fleet(f, stop_on_deadlock=True, engine=engine, **options)
    assert run.outcome is FleetOutcome.DEADLOCK and run.status == (Status.STALLED,)
    assert 90.0 <= run.metrics["jam_time"] <= 90.2, run.metrics["jam_time"]
    # Its distance then: d0 / (1 + 9) = 10, as the speed law says.
    assert abs(run.vehicles[0]["final_position_error"] - 10.0) < 0.02
