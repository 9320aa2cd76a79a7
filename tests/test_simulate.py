"""Simulation tests: the paper's scenario end to end, accuracy (step refinement, SciPy), statuses.

Measured numbers are printed (``pytest -s``) so that a reader can check them against SPEC.
"""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from _worlds import PAPER_LAW
from scipy.integrate import solve_ivp

import dipolarnav as dn
from dipolarnav import (
    Pose,
    Scenario,
    ScenarioError,
    Sphere,
    Status,
    World,
    kinematics,
    scenarios,
)
from dipolarnav.engines import _simulate
from dipolarnav.laws._controller import wrap

ROUND_OFF = 1e-12  # bound on a step-to-step increase of V that still counts as round-off


@pytest.fixture(scope="module")
def paper_scenario() -> Scenario:
    return scenarios.paper()


@pytest.fixture(scope="module")
def paper_run(paper_scenario):
    """The paper's scenario simulated once with the defaults (about 1 s)."""
    return dn.simulate(paper_scenario)


def _u_sign_changes(u: np.ndarray) -> np.ndarray:
    """Indices i where sgn(u[i+1]) != sgn(u[i]), with the paper's sgn(0) = +1."""
    positive = u >= 0
    return np.flatnonzero(positive[1:] != positive[:-1])


def _assert_stopped_at_contact(traj) -> None:
    """The run ended at the first recorded contact: last clearance <= 0, all earlier > 0."""
    assert traj.clearance[-1] <= 0.0
    assert np.all(traj.clearance[:-1] > 0.0)
    assert traj.metrics["min_clearance"] == pytest.approx(traj.clearance[-1])


def _assert_status(traj, status: Status, words: tuple[str, ...]) -> None:
    assert traj.status is status, traj.message
    assert traj.metrics["status"] == status.value
    for word in words:
        assert word in traj.message, traj.message
    # The message gives the time at which the run ended.
    assert f"t = {traj.metrics['final_time']:.2f} s" in traj.message
    assert traj.t[-1] == pytest.approx(traj.metrics["final_time"])


# --------------------------------------------------------------------------------------------
# 1. The paper's scenario
# --------------------------------------------------------------------------------------------
class TestPaperScenario:
    def test_reached_collision_free(self, paper_run, paper_scenario):
        traj = paper_run
        _assert_status(traj, Status.REACHED, ("reached the goal",))
        assert traj.success
        m = traj.metrics
        assert m["final_time"] < paper_scenario.duration
        assert m["min_clearance"] > 0
        assert np.all(traj.clearance > 0)
        # Every step is recorded, so the metric is the recorded minimum.
        assert m["min_clearance"] == pytest.approx(traj.clearance.min(), abs=1e-12)
        assert m["min_clearance_to"] == f"obstacle {traj.nearest[np.argmin(traj.clearance)]}"
        assert np.all(np.isfinite(traj.states)) and np.all(np.isfinite(traj.commands))

    def test_lyapunov_non_increasing(self, paper_run):
        traj = paper_run
        inc = traj.metrics["max_potential_increase"]
        print(f"\npaper: max step-to-step increase of V = {inc:.3e}")
        assert inc <= ROUND_OFF
        assert np.max(np.diff(traj.potential)) <= ROUND_OFF
        assert np.max(np.diff(traj.potential)) == pytest.approx(inc, rel=1e-9, abs=1e-15)
        assert np.all((traj.potential >= 0) & (traj.potential < 1))

    def test_path_bends_around_an_obstacle(self, paper_run, paper_scenario):
        """At least one obstacle passes within its own radius of the path (to its surface)."""
        world = paper_scenario.world
        p = paper_run.positions
        to_surface = np.linalg.norm(p[:, None, :] - world.centers[None], axis=-1) - world.radii
        closest = to_surface.min(axis=0)
        print("\npaper: closest approach of the path to each obstacle surface:",
              np.round(closest, 3).tolist(), "radii", world.radii.tolist())
        assert np.all(closest > paper_scenario.vehicle_radius)  # no contact
        assert np.any(closest < world.radii)

    def test_u_changes_sign_exactly_once_near_the_start(self, paper_run):
        traj = paper_run
        flips = _u_sign_changes(traj.commands[:, 0])
        assert traj.metrics["u_sign_changes"] == 1
        assert len(flips) == 1
        assert traj.t[flips[0]] < 1.0
        # The single switch of u is the one switching event the integrator located.
        assert traj.metrics["switching_events"] == 1

    def test_metrics(self, paper_run, paper_scenario):
        traj = paper_run
        m = traj.metrics
        assert set(m) == set(dn.Trajectory.describe_metrics())
        assert m["time_to_goal"] == pytest.approx(m["final_time"])
        assert m["final_time"] == pytest.approx(traj.t[-1])
        assert m["steps"] == round(traj.t[-1] / paper_scenario.time_step)
        assert len(traj) == m["steps"] + 1
        assert m["time_step"] == paper_scenario.time_step
        goal = paper_scenario.goal
        err = float(np.linalg.norm(traj.positions[-1] - goal.position))
        assert m["final_position_error"] == pytest.approx(err, rel=1e-12)
        assert m["final_position_error"] <= paper_scenario.position_tolerance
        # Just reached: the previous sample was still outside the tolerance.
        assert np.linalg.norm(traj.positions[-2] - goal.position) > paper_scenario.position_tolerance
        np.testing.assert_allclose(
            [m["final_bank_error"], m["final_elevation_error"], m["final_azimuth_error"]],
            wrap(goal.attitude - traj.attitudes[-1]), rtol=0, atol=1e-12)
        steps = np.diff(traj.positions, axis=0)
        assert m["path_length"] == pytest.approx(np.linalg.norm(steps, axis=1).sum(), rel=1e-9)
        w = traj.commands[:, 1:]
        for key, series in (("rms_yaw_rate", traj.yaw_rate), ("rms_w1", w[:, 0]),
                            ("rms_w2", w[:, 1]), ("rms_w3", w[:, 2])):
            assert m[key] == pytest.approx(np.sqrt(np.mean(series**2)), rel=1e-9)
        r = kinematics.body_rates(traj.attitudes, w)[:, 2]
        np.testing.assert_allclose(traj.yaw_rate, r, rtol=0, atol=1e-12)
        print("\npaper metrics:\n" + traj.table())

    def test_csv_round_trip(self, paper_run, tmp_path):
        traj = paper_run
        path = traj.to_csv(tmp_path / "trajectory.csv")
        with path.open(newline="") as f:
            rows = list(csv.reader(f))
        header = rows[0]
        assert header[:7] == ["t", "x", "y", "z", "bank", "elevation", "azimuth"]
        assert len(rows) == len(traj) + 1
        data = np.loadtxt(path, delimiter=",", skiprows=1)
        assert data.shape == (len(traj), len(header))
        expected = np.column_stack([traj.t, traj.states, traj.commands, traj.potential,
                                    traj.clearance, traj.nearest, traj.yaw_rate])
        # repr() of a float round-trips exactly.
        np.testing.assert_array_equal(data, expected)
        col = {name: i for i, name in enumerate(header)}
        np.testing.assert_array_equal(data[:, col["potential"]], traj.potential)
        np.testing.assert_array_equal(data[:, col["yaw_rate"]], traj.yaw_rate)

    def test_json(self, paper_run, tmp_path):
        traj = paper_run
        path = traj.to_json(tmp_path / "summary.json")
        summary = json.loads(path.read_text())
        assert set(summary) == set(traj.metrics)
        assert summary["status"] == "reached"
        assert traj.metrics["min_separation"] == math.inf  # no other vehicle: null, as a
        assert summary["min_separation"] is None  # fleet's summary.json says inf
        for key, value in traj.metrics.items():
            if key != "min_separation":
                assert summary[key] == value, key  # floats round-trip exactly through JSON


# --------------------------------------------------------------------------------------------
# 2. Step refinement
# --------------------------------------------------------------------------------------------
REFINE_DURATION = 60.0
REFINE_STEPS = (0.02, 0.01, 0.005)


@pytest.fixture(scope="module")
def refinement(paper_scenario):
    """The paper's scenario over 60 s at dt = 0.02, 0.01, 0.005, with and without switch location."""
    out = {}
    for locate in (True, False):
        for dt in REFINE_STEPS:
            out[locate, dt] = dn.simulate(paper_scenario, duration=REFINE_DURATION, time_step=dt,
                                          locate_switches=locate)
    return out


def _at_common_times(runs: dict, locate: bool) -> list[np.ndarray]:
    """States of each run at the coarsest run's times (every 0.02 s)."""
    coarse = REFINE_STEPS[0]
    t = runs[locate, coarse].t
    states = []
    for dt in REFINE_STEPS:
        stride = round(coarse / dt)
        traj = runs[locate, dt]
        np.testing.assert_allclose(traj.t[::stride], t, rtol=0, atol=1e-9)
        states.append(traj.states[::stride])
    return states


def test_step_refinement_converges(refinement):
    for dt in REFINE_STEPS:
        traj = refinement[True, dt]
        assert traj.status is Status.TIMEOUT
        assert traj.metrics["u_sign_changes"] == 1
        assert traj.metrics["max_potential_increase"] <= ROUND_OFF
    s02, s01, s005 = _at_common_times(refinement, True)
    e02 = np.linalg.norm(s02[:, :3] - s005[:, :3], axis=1).max()
    e01 = np.linalg.norm(s01[:, :3] - s005[:, :3], axis=1).max()
    order = math.log2(e02 / e01)
    # Richardson-style estimate from successive differences.
    d1 = np.linalg.norm(s02[:, :3] - s01[:, :3], axis=1).max()
    d2 = np.linalg.norm(s01[:, :3] - s005[:, :3], axis=1).max()
    order_r = math.log2(d1 / d2)
    print(f"\nrefinement (switches located), max position error over {REFINE_DURATION:g} s vs "
          f"dt=0.005: dt=0.02 {e02:.3e}, dt=0.01 {e01:.3e}; ratio {e02 / e01:.1f}, observed order "
          f"{order:.2f} (successive differences: {order_r:.2f})")
    for name, j in (("bank", 3), ("elevation", 4), ("azimuth", 5)):
        a02 = np.abs(s02[:, j] - s005[:, j]).max()
        a01 = np.abs(s01[:, j] - s005[:, j]).max()
        print(f"  {name}: {a02:.3e}, {a01:.3e}, order {math.log2(a02 / a01):.2f}")
    # RK4 with the switches located is fourth order here (measured about 4.1); SPEC's 8x per
    # halving (order 3) is the floor we hold it to, with margin.
    assert order >= 2.5
    assert order_r >= 2.5
    assert e01 < e02


def test_half_step_agrees(refinement):
    """dt = 0.01 (the default) and dt = 0.005 agree over the whole 60 s."""
    _, s01, s005 = _at_common_times(refinement, True)
    full01 = refinement[True, 0.01].states
    full005 = refinement[True, 0.005].states[::2]
    pos = np.abs(full01[:, :3] - full005[:, :3]).max()
    ang = np.abs(full01[:, 4:] - full005[:, 4:]).max()
    print(f"\ndt=0.01 vs dt=0.005 over {REFINE_DURATION:g} s: max |position diff| {pos:.3e}, "
          f"max |elevation/azimuth diff| {ang:.3e}")
    assert pos < 1e-4
    assert ang < 1e-4
    np.testing.assert_allclose(s01[-1, :3], s005[-1, :3], rtol=0, atol=1e-6)


def test_switch_location_matters(refinement):
    """Without switch location the jump of u (about +-49 at t = 0.03 s) costs O(dt) accuracy.

    SPEC says the error shrinks about 8x per halving "without switch location"; with this
    scenario's gains that does not hold (see the printed numbers): plain RK4 across the jump of
    u is first order at best, and irregular with the switch's position inside the step.
    """
    ref = _at_common_times(refinement, True)[-1]
    plain = _at_common_times(refinement, False)
    located = _at_common_times(refinement, True)
    errs_plain = [np.linalg.norm(s[:, :3] - ref[:, :3], axis=1).max() for s in plain]
    errs_loc = [np.linalg.norm(s[:, :3] - ref[:, :3], axis=1).max() for s in located[:-1]]
    print("\nmax position error vs located dt=0.005 reference, dt = 0.02, 0.01, 0.005:")
    print("  plain RK4 (locate_switches=False):", [f"{e:.3e}" for e in errs_plain])
    print("  switches located:                 ", [f"{e:.3e}" for e in errs_loc] + ["(ref)"])
    for e_plain, e_loc in zip(errs_plain[:2], errs_loc, strict=True):
        assert e_loc < 1e-2 * e_plain


# --------------------------------------------------------------------------------------------
# 3. SciPy cross-check on a stretch where the law does not switch
# --------------------------------------------------------------------------------------------
STRETCH = (5.0, 25.0)


def test_scipy_dop853_agrees_on_smooth_stretch(paper_run, paper_scenario):
    traj = paper_run
    dt = paper_scenario.time_step
    i0, i1 = round(STRETCH[0] / dt), round(STRETCH[1] / dt)
    assert traj.t[i0] == pytest.approx(STRETCH[0]) and traj.t[i1] == pytest.approx(STRETCH[1])
    seg = slice(i0, i1 + 1)
    states = traj.states[seg]
    ctrl = paper_scenario.controller()
    field = paper_scenario.field()

    # The law does not switch over the stretch: sgn(u), the dipole side s and the wrapped
    # angle errors (no crossing of +-pi, hence no jump of w) are all smooth there.
    u = traj.commands[seg, 0]
    assert np.all(u >= 0) or np.all(u < 0)
    assert len(_u_sign_changes(traj.commands[: i0 + 1, 0])) == 1  # the single flip is before
    side = (states[:, :3] - paper_scenario.goal.position) @ field.normal
    assert np.all(side < 0)
    err = wrap(ctrl.desired_attitude(states) - states[:, 3:])
    max_err = np.abs(err).max(axis=0)
    assert np.all(max_err < math.pi - 0.5), max_err
    # Also between samples: the errors move little per step, far from the wrap at pi.
    assert np.abs(np.diff(err, axis=0)).max() < 0.1

    def rhs(_t, y):
        return kinematics.state_derivative(y, ctrl.command(y))

    t_eval = traj.t[i0:i1 + 1:100]
    sol = solve_ivp(rhs, (traj.t[i0], traj.t[i1]), states[0], method="DOP853", rtol=1e-10,
                    atol=1e-10, t_eval=t_eval)
    assert sol.success, sol.message
    ref = sol.y.T
    rk4 = traj.states[i0:i1 + 1:100]
    dpos = np.linalg.norm(ref[:, :3] - rk4[:, :3], axis=1)
    dang = np.abs(ref[:, 3:] - rk4[:, 3:]).max(axis=0)
    end = np.linalg.norm(ref[-1, :3] - traj.positions[i1])
    print(f"\nDOP853 (rtol=atol=1e-10, {sol.nfev} evaluations) vs RK4 dt={dt:g} over "
          f"t = {STRETCH[0]:g}..{STRETCH[1]:g} s: max position diff {dpos.max():.3e} "
          f"(at the end {end:.3e}); max |diff| bank {dang[0]:.3e}, elevation {dang[1]:.3e}, "
          f"azimuth {dang[2]:.3e}; max |wrapped angle error| on the stretch {max_err}")
    # Measured: about 2e-10 in position (dense-output points; 1e-12 at the end point),
    # 2e-10 / 7e-10 in elevation / azimuth. The bank agrees too on this stretch (about 1e-7):
    # it does not feed the position, and the heading is not yet aligned here, so the bank
    # command's ill-conditioning (SPEC, "Known behaviour") does not bite.
    assert dpos.max() < 1e-8
    assert dang[1] < 1e-8 and dang[2] < 1e-8
    assert dang[0] < 1e-5


# --------------------------------------------------------------------------------------------
# 4. Each status from a scenario made for it
# --------------------------------------------------------------------------------------------
def _one_obstacle_world(center=(-20.0, 0.0, 0.0), radius=8.0) -> World:
    return World(50.0, [Sphere(center, radius)])


def test_status_reached(paper_run, paper_scenario):
    _assert_status(paper_run, Status.REACHED, ("reached the goal",))
    assert paper_run.metrics["final_time"] < paper_scenario.duration


def test_status_timeout(paper_scenario):
    traj = dn.simulate(paper_scenario, duration=5.0)
    _assert_status(traj, Status.TIMEOUT, ("timed out",))
    assert traj.metrics["final_time"] == pytest.approx(5.0)
    assert traj.metrics["time_to_goal"] is None
    assert traj.metrics["final_position_error"] > paper_scenario.position_tolerance


def test_status_collided():
    """Pointed at an obstacle 9 units away with 200x the speed gain: the first step (16 units
    along the heading) jumps into it."""
    sc = Scenario(**PAPER_LAW, world=_one_obstacle_world(), start=Pose((-40.0, 1.0, 0.0), (0.0, 0.0, 0.0)),
                  k_u=1.0, time_step=0.01, duration=50.0)
    traj = dn.simulate(sc, refine_steps=False)
    _assert_status(traj, Status.COLLIDED, ("collided with obstacle 0",))
    # Guarded steps (the default) halve that step until it is short enough: no contact.
    assert dn.simulate(sc).metrics["min_clearance"] > 0
    assert traj.metrics["final_time"] < sc.duration
    _assert_stopped_at_contact(traj)
    assert traj.nearest[-1] == 0
    assert traj.metrics["min_clearance_to"] == "obstacle 0"
    # The law is not defined where the run ended.
    assert np.all(np.isnan(traj.commands[-1]))
    assert np.all(np.isfinite(traj.commands[:-1]))


def test_status_left_workspace():
    """Heading for the goal from 40 units out with 400x the speed gain and 10x the step: the
    first step (about 120 units) overshoots the goal and crosses the far boundary. The run says
    so, and flags the jump: the exact solution could not get there."""
    sc = Scenario(**PAPER_LAW, world=World(50.0), start=Pose((0.0, 40.0, 0.0), (0.0, 0.0, -np.pi / 2)),
                  k_u=2.0, time_step=0.05, duration=20.0)
    assert dn.simulate(sc).metrics["min_clearance"] > 0  # guarded steps: no contact
    traj = dn.simulate(sc, refine_steps=False)
    _assert_status(traj, Status.LEFT_WORKSPACE, ("left the workspace", "boundary",
                                                 "the time step is too coarse"))
    assert traj.metrics["lyapunov_check"].startswith("FAILED") and not traj.success
    assert traj.metrics["final_time"] < sc.duration
    _assert_stopped_at_contact(traj)
    assert traj.nearest[-1] == -1
    assert traj.metrics["min_clearance_to"] == "boundary"


@pytest.mark.parametrize("k", [1.0, 1.5])
def test_status_stalled_at_spurious_minimum(k):
    """SPEC's world with a spurious minimum: R = 50, one obstacle r_i = 8 at (-20, 0, 0).

    Starting behind the obstacle, on its axis, the vehicle leaves the axis (the axis' critical
    point, about (-41, 0, 0) for k = 1 and (-40, 0, 0) for k = 1.5, is a saddle: V has a
    maximum there across the axis) and stalls at the ring of spurious minima beside the
    obstacle, chattering (u flips every step at speed k_u |p|^2). The stall window is cut to
    5 s to keep the test fast.
    """
    sc = Scenario(world=_one_obstacle_world(), start=Pose((-45.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
                  k=k, eps=0.1, vehicle_radius=1.0, duration=100.0, stall_window=5.0)
    traj = dn.simulate(sc)
    _assert_status(traj, Status.STALLED, ("stalled",))
    m = traj.metrics
    assert m["final_time"] < sc.duration
    assert m["min_clearance"] > 0
    assert m["final_position_error"] > 20.0
    # The stall criterion: log(V / (1 - V)) fell by at most stall_tolerance over the last
    # window (checked every 5 steps here, the window exactly 500 steps).
    i = np.searchsorted(traj.t, traj.t[-1] - sc.stall_window - 1e-9)
    logit = np.log(traj.potential / (1 - traj.potential))
    assert logit[i] - logit[-1] <= sc.stall_tolerance
    # It stopped near a spurious (non-goal) local minimum of V: the gradient is tiny compared
    # with the start's and the Hessian has no negative curvature beyond the ring's flat one.
    field = sc.field()
    p = traj.positions[-1]
    g_ratio = np.linalg.norm(field.gradient(p)) / np.linalg.norm(field.gradient(sc.start.position))
    eig = np.linalg.eigvalsh(field.hessian(p))
    off_axis = math.hypot(p[1], p[2])
    print(f"\nstalled k={k:g} at {np.round(p, 2).tolist()} (t = {m['final_time']:.2f} s, "
          f"{off_axis:.1f} off the axis): |grad V| end/start = {g_ratio:.2e}, Hessian eigenvalues "
          f"{eig}, u sign changes {m['u_sign_changes']}")
    assert g_ratio < 1e-2
    assert eig.min() >= -1e-2 * eig.max()
    assert off_axis > 10.0
    assert m["u_sign_changes"] > 100


def test_same_world_k2_reaches():
    """The contrast in SPEC: with k = 2 the same start reaches the goal."""
    sc = Scenario(world=_one_obstacle_world(), start=Pose((-45.0, 0.0, 0.0), (0.0, 0.0, 0.0)),
                  k=2.0, eps=0.1, duration=100.0, stall_window=5.0)
    traj = dn.simulate(sc)
    _assert_status(traj, Status.REACHED, ("reached the goal",))
    assert traj.metrics["min_clearance"] > 0


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_status_diverged():
    """A speed gain so large that the command overflows: u = k_u |p|^2 = inf at the start.

    (The field itself no longer overflows: B and gamma^k are handled through logarithms,
    see test_large_k_potential_far_from_goal.)
    """
    sc = Scenario(**PAPER_LAW, world=_one_obstacle_world(), start=Pose((-40.0, 1.0, 0.0), (0.0, 0.0, 0.0)),
                  k_u=1e306, duration=60.0)
    traj = dn.simulate(sc)
    _assert_status(traj, Status.DIVERGED, ("diverged", "non-finite"))
    assert traj.metrics["final_time"] < sc.duration
    assert not np.all(np.isfinite(traj.commands[-1]))
    assert traj.clearance[-1] > 0


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_step_into_obstacle_is_collided_not_diverged():
    """A step into an obstacle is 'collided' for k = 4 and k = 2 (NaN inside it), not 'diverged'."""
    world = World(50.0, [Sphere((-25.0, 0.0, 0.0), 15.0)])
    base = Scenario(**PAPER_LAW, world=world, start=Pose((-45.0, 0.5, 0.0), (0.0, 0.0, 0.0)),
                    k_u=5e-2, time_step=0.05, duration=10.0)
    # The straight-line predictor of the first step ends inside obstacle 0.
    s0 = base.start.state
    for k in (2.0, 4.0):
        sc = base.replace(k=k)
        f0 = kinematics.state_derivative(s0, sc.controller().command(s0))
        assert world.clearance((s0 + sc.time_step * f0)[:3], 1.0).distance < 0
    # (With switch location the k = 4 step is cut where u reverses, and the run goes elsewhere.)
    assert dn.simulate(base, locate_switches=False, refine_steps=False).status is Status.COLLIDED
    traj = dn.simulate(base.replace(k=2.0), refine_steps=False)
    assert traj.status is Status.COLLIDED, traj.message


def test_large_k_potential_far_from_goal():
    """k = 100 at 40 units from the goal: V must be ~1, not 0 (it is 0.9999999999999999 at k = 50)."""
    sc = Scenario(world=_one_obstacle_world(), start=Pose((-40.0, 1.0, 0.0), (0.0, 0.0, 0.0)),
                  k=100.0, duration=5.0)
    traj = dn.simulate(sc)
    # V = (1 + B / gamma^k)^(-1/k) through logarithms: ~1 far from the goal, not 0.
    assert traj.potential[0] > 0.99
    field = sc.field()
    assert float(field.value([-40.0, 1.0, 0.0])) > 0.99
    # The field is numerically flat there (SPEC, "Known behaviour"): the run does not arrive.
    assert traj.status is not Status.REACHED


# --------------------------------------------------------------------------------------------
# 5. Options
# --------------------------------------------------------------------------------------------
def test_record_every(paper_run, paper_scenario):
    full = paper_run
    sparse = dn.simulate(paper_scenario, record_every=10)
    steps = full.metrics["steps"]
    assert sparse.status is full.status
    assert len(sparse) == steps // 10 + 1 + (steps % 10 != 0)
    assert len(sparse) == pytest.approx(len(full) / 10, rel=0.01)
    np.testing.assert_array_equal(sparse.states[-1], full.states[-1])
    np.testing.assert_array_equal(sparse.commands[-1], full.commands[-1])
    assert sparse.t[-1] == full.t[-1]
    # The samples in between are the full run's every 10th.
    np.testing.assert_array_equal(sparse.states[:-1], full.states[:-1:10])
    np.testing.assert_allclose(sparse.t[:-1], full.t[:-1:10], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(sparse.potential[:-1], full.potential[:-1:10])
    a = {k: v for k, v in sparse.metrics.items() if k != "wall_time"}
    b = {k: v for k, v in full.metrics.items() if k != "wall_time"}
    assert a == b


def test_locate_switches_false_is_close(paper_run, paper_scenario):
    plain = dn.simulate(paper_scenario, duration=30.0, locate_switches=False)
    assert plain.status is Status.TIMEOUT
    assert plain.metrics["switching_events"] == 0
    assert plain.metrics["u_sign_changes"] == 1
    n = len(plain)
    located = paper_run.states[:n]  # the same first 3000 steps of the default run
    np.testing.assert_allclose(paper_run.t[:n], plain.t, rtol=0, atol=1e-9)
    dpos = np.linalg.norm(plain.positions - located[:, :3], axis=1)
    dang = np.abs(plain.states[:, 4:] - located[:, 4:]).max()
    print(f"\nlocate_switches=False vs default over 30 s: max position diff {dpos.max():.3e} "
          f"(at 30 s {dpos[-1]:.3e}), max elevation/azimuth diff {dang:.3e}")
    # Measured: about 0.105, set by the jump of u at t = 0.03 s, then shrinking (0.02 at 30 s).
    assert dpos.max() < 0.25
    assert dpos[-1] < 0.1
    assert dang < 0.05


@pytest.mark.parametrize(("options", "field"), [
    ({"time_step": -1.0}, "time_step"),
    ({"time_step": 0.0}, "time_step"),
    ({"duration": math.nan}, "duration"),
    ({"duration": -5.0}, "duration"),
    ({"time_step": 10.0, "duration": 1.0}, "time_step"),
    ({"record_every": 0}, "record_every"),
    ({"record_every": 2.5}, "record_every"),
    ({"record_every": True}, "record_every"),
])
def test_invalid_options(paper_scenario, options, field):
    with pytest.raises(ScenarioError, match=rf"(^|\n){field}:") as info:
        dn.simulate(paper_scenario, **options)
    assert isinstance(info.value, ValueError)


def test_chunked_run_with_progress_bar_is_identical(paper_run, paper_scenario, capsys):
    """The progress bar runs the kernel in chunks; the trajectory must not change by a bit."""
    chunked = dn.simulate(paper_scenario, progress=True)
    assert "simulating paper [" in capsys.readouterr().err
    np.testing.assert_array_equal(chunked.states, paper_run.states)
    np.testing.assert_array_equal(chunked.commands, paper_run.commands)
    np.testing.assert_array_equal(chunked.potential, paper_run.potential)
    for key, value in paper_run.metrics.items():
        if key != "wall_time":
            assert chunked.metrics[key] == value, key


def test_a_run_without_a_bar_in_chunks_is_identical(paper_run, paper_scenario, monkeypatch):
    """Without a bar the kernel also runs in chunks (so that Ctrl-C is answered between
    them); chunks of 997 steps give the run of one call, bit for bit."""
    monkeypatch.setattr(_simulate, "_QUIET_CHUNK_STEPS", 997)
    chunked = dn.simulate(paper_scenario, progress=False)
    np.testing.assert_array_equal(chunked.states, paper_run.states)
    np.testing.assert_array_equal(chunked.commands, paper_run.commands)
    for key, value in paper_run.metrics.items():
        if key != "wall_time":
            assert chunked.metrics[key] == value, key


def test_sliding_mode_keeps_v_non_increasing_and_converges():
    """SPEC's check gains (k_phi = 2, k_u = 2e-3): just after the start the heading turns through
    the perpendicular of grad V slowly while the vehicle is fast, and the law chatters on
    h . grad V = 0. Filippov's solution slides there with V constant; the integrator follows it
    with the equivalent control. Plain RK4 across the chattering lets V rise by ~1e-5 per step
    (converging like dt^2); the sliding integration keeps the rise at truncation level,
    converging fast, and the positions converge too."""
    sc = dn.scenarios.paper().replace(k_phi=2.0, k_u=2e-3, duration=5.0)
    rises, finals = [], []
    for dt in (0.02, 0.01, 0.005):
        traj = dn.simulate(sc, time_step=dt)
        assert traj.metrics["sliding_time"] > 0.2
        rises.append(traj.metrics["max_potential_increase"])
        finals.append(traj.positions[-1])
    plain = dn.simulate(sc, time_step=0.01, locate_switches=False)
    print("max V rise per step, sliding:", rises, "plain RK4:",
          plain.metrics["max_potential_increase"])
    assert plain.metrics["max_potential_increase"] > 1e-6
    assert rises[1] < 1e-9 < plain.metrics["max_potential_increase"] * 1e-3
    assert rises[0] / rises[1] > 4 and rises[1] / rises[2] > 4
    assert np.linalg.norm(finals[1] - finals[2]) < 1e-6
    assert np.linalg.norm(finals[0] - finals[2]) < 1e-5


def test_plain_rk4_converges_to_the_sliding_solution():
    """An independent check of the Filippov integration: plain RK4, chattering across the
    surface, converges as dt -> 0 to what the sliding integrator computes at dt = 0.01
    (measured: 8e-2, 2e-2, 1e-3, 1e-4 at dt = 1e-2 ... 2e-5, over the first second)."""
    sc = dn.scenarios.paper().replace(k_phi=2.0, k_u=2e-3, duration=1.0)
    sliding = dn.simulate(sc, time_step=0.01)
    assert sliding.metrics["sliding_time"] > 0.2
    errors = [np.linalg.norm(dn.simulate(sc, time_step=dt, locate_switches=False).positions[-1]
                             - sliding.positions[-1]) for dt in (1e-2, 1e-3, 1e-4)]
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 2e-3 < errors[0]


def test_plot_returns_and_writes_the_run_figures(tmp_path):
    traj = dn.simulate(dn.scenarios.paper(), duration=5.0)
    figures = traj.plot(tmp_path)
    assert set(figures) == {"trajectory", "history", "rates", "potential"}
    assert len(figures["trajectory"].axes) == 3
    for name in figures:
        assert (tmp_path / f"{name}.png").read_bytes()[:4] == b"\x89PNG"


def test_reached_with_a_failed_lyapunov_check_is_not_a_success():
    """Start on the dipole plane in a small world with the paper's (fast) gains: the vehicle
    gets there, but V rose by more than round-off on some step. The status says what happened;
    ``success`` and ``trusted`` say it is not a faithful solution of the closed loop."""
    traj = dn.simulate(Scenario(**PAPER_LAW, world=World(50.0), start=Pose((0.0, 20.0, 0.0))))
    assert traj.status is Status.REACHED
    assert traj.metrics["max_potential_increase"] > 1e-9
    assert traj.metrics["lyapunov_check"].startswith("FAILED: V rose by")
    assert not traj.trusted and not traj.success
    # The paper's k_z is far too fast for this small world (u ~ 4000 near the goal); with a
    # speed gain that suits it the same run is clean.
    fine = dn.simulate(Scenario(**PAPER_LAW, world=World(50.0), start=Pose((0.0, 20.0, 0.0)), k_z=2e2))
    assert fine.status is Status.REACHED and fine.success, fine.metrics["lyapunov_check"]


def test_a_step_longer_than_its_clearance_fails_the_check():
    """At dt = 0.3 the paper's run still reaches the goal without a contact, but one step moves
    9.4 units from a clearance of 8.7: between the two samples the path could cross an
    obstacle, so the run is not trusted (at dt = 0.01 the largest ratio is 0.07)."""
    coarse = dn.simulate(dn.scenarios.paper(), time_step=0.3, refine_steps=False)
    assert coarse.status is Status.REACHED
    m = coarse.metrics
    assert m["max_step_to_clearance"] > 1.0
    assert m["lyapunov_check"].startswith("FAILED: a step moved")
    assert "the time step is too coarse" in m["lyapunov_check"]
    assert not coarse.trusted and not coarse.success
    fine = dn.simulate(dn.scenarios.paper())
    assert fine.metrics["max_step_to_clearance"] < 0.1 and fine.success
    # Guarded steps (the default) halve the long steps at dt = 0.3.
    guarded = dn.simulate(dn.scenarios.paper(), time_step=0.3).metrics
    assert guarded["refined_steps"] > 0 and guarded["max_step_to_clearance"] <= 0.5


def test_a_step_that_covers_half_the_way_to_the_goal_fails_the_check():
    """A small open world with the paper's gains: the speed is so high that one step of
    dt = 0.01 lands on the goal from 4.4 units away. 'reached', but not to be trusted."""
    sc = Scenario(**PAPER_LAW, world=World(50.0), start=Pose((20.0, 0.0, 0.0)))
    traj = dn.simulate(sc, refine_steps=False)
    assert traj.status is Status.REACHED
    assert traj.metrics["max_step_to_goal_distance"] > 0.5
    assert "more than half the way there in one step" in traj.metrics["lyapunov_check"]
    assert not traj.success
    assert dn.simulate(dn.scenarios.paper()).metrics["max_step_to_goal_distance"] < 0.01
    guarded = dn.simulate(sc).metrics  # the default: that step is taken in halves
    assert guarded["refined_steps"] > 0 and guarded["max_step_to_goal_distance"] <= 0.25


def test_flat_potential_far_from_the_goal_is_not_a_stall():
    """Found by the crowded-worlds sweep (benchmarks/sweeps): with k = 32, V is 1.0 to the
    last bit over most of the workspace, so a stall test on V's fall declared a run stalled
    at t = 20 s while it flew towards the goal at several units a second (it reaches the goal
    at t = 98.7 s). The test now watches log(V / (1 - V)), which keeps falling there."""
    sc = dn.worlds.random_scenario(206040822, dn.scenarios.paper().replace(k=32.0))
    traj = dn.simulate(sc, record_every=100)
    assert np.all(traj.potential[: np.searchsorted(traj.t, 15.0)] == 1.0)  # flat, in double
    assert np.linalg.norm(traj.positions[np.searchsorted(traj.t, 20.0)]) < 10.0  # yet it moved
    assert traj.status is Status.REACHED and traj.success
    # Near the goal V falls from 1 to 0 in a thin shell, where k_z |grad V|^2 is so large
    # that a plain step covers most of the way; guarded steps take it in pieces.
    assert traj.metrics["refined_steps"] >= 1
    plain = dn.simulate(sc, record_every=100, refine_steps=False)
    assert plain.metrics["lyapunov_check"].startswith("FAILED: a step moved")
